//! Stripe features: the lamp's on-off waveform read from its rows.
//!
//! Row `r` of a rolling-shutter frame integrates the scene over
//! `[r, r + E]` in row units (`E = exposure_time / line_time`), so a lamp
//! of period `P` rows and duty `D` gives the row profile
//! `off + A * g(r)`, with `g` the fraction of the row's exposure during
//! which the lamp is on:
//! `g(r) = P / E * (W((r + E - phi) / P) - W((r - phi) / P))`,
//! `W(y) = floor(y) D + min(frac(y), D)` (the square wave's integral).
//! Saturated pixels clip the profile at the sensor's ceiling; the model
//! clips too, so a saturated lamp's duty is not biased by its bright edges.
//! A real lamp is not a flat disk: a diffuser falls off towards its rim,
//! LED chips and a chord that shortens towards the top and bottom make the
//! rows' lit level vary, so the amplitude is an envelope over the rows,
//! `A (1 + e1 x + e2 x^2 + ..)` of up to [`ENVELOPE_TERMS`] powers, `x` the
//! row's place in the profile from -1 to 1 ([`Envelope`]); a flat model
//! reads the stripes of a short lamp whose edges are dimmer than its
//! middle a few percent off in period.
//! The fit starts from a harmonic periodogram and a grid over duty and
//! phase, and refines the parameters by Levenberg-Marquardt with the
//! model's analytic derivatives: the five of a flat lamp, then the
//! envelope's with them.

use nalgebra::{DMatrix, DVector};
use vlp_geom::lm;

/// One lamp's row profile: the mean of its interior pixels, row by row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RowProfile {
    /// Row index of each sample (increasing; may have gaps).
    pub rows: Vec<f64>,
    /// Mean level of each row (sample units).
    pub values: Vec<f64>,
    /// The lamp's light comes from chips (an LED array): rows of chips and
    /// of the gaps between them may beat with the stripes ([`Comb`]).
    pub chips: bool,
}

/// The fitted waveform of one lamp region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripeFeatures {
    /// Stripe period, rows.
    pub period_rows: f64,
    /// Standard deviation of the period, rows.
    pub period_sigma_rows: f64,
    /// Duty cycle (fraction of each period the lamp is on).
    pub duty: f64,
    /// Standard deviation of the duty cycle.
    pub duty_sigma: f64,
    /// Row at which an on-interval starts (modulo the period).
    pub phase_rows: f64,
    /// Level of the lit lamp (may exceed the sensor's ceiling when clipped).
    pub on_level: f64,
    /// Level of the dark stripes (ambient, halo and the lamp's off level).
    pub off_level: f64,
    /// `(on - off) / on`, clipped to the sensor's ceiling.
    pub contrast: f64,
    /// Periods spanned by the profile (rows / period).
    pub stripe_count: f64,
    /// Rows in the profile.
    pub rows: usize,
    /// RMS misfit of the waveform, sample units.
    pub rms: f64,
    /// Fraction of the profile's variance the waveform explains (0..1).
    pub quality: f64,
    /// The amplitude's envelope over the rows, `[e1, ..]` ([`Envelope`]);
    /// zero where not fitted (a clipped or short profile).
    pub envelope: [f64; ENVELOPE_TERMS],
    /// The rows of an LED array's chips, a periodic factor on the
    /// envelope ([`Comb::NONE`] where not fitted).
    pub comb: Comb,
}

/// Terms of a [`Comb`]: its first two harmonics' cosines and sines.
pub const COMB_TERMS: usize = 4;

/// An LED array whose rows of chips run along the image rows: its rows
/// alternate between chips and the dimmer gaps between them, a factor
/// `1 + a1 cos t + b1 sin t + a2 cos 2t + b2 sin 2t`, `t = 2 pi r / pitch`,
/// on the lamp's smooth envelope. The chips' grid turned away from the
/// rows spreads its chips over every row, and leaves no comb.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comb {
    /// The chip rows' pitch in image rows (0: no comb).
    pub pitch_rows: f64,
    /// `[a1, b1, a2, b2]`.
    pub terms: [f64; COMB_TERMS],
}

impl Comb {
    /// No comb: a factor of one.
    pub const NONE: Self = Self {
        pitch_rows: 0.0,
        terms: [0.0; COMB_TERMS],
    };

    /// The factor at row `r`.
    pub fn factor(&self, r: f64) -> f64 {
        if self.pitch_rows > 0.0 {
            1.0 + comb_basis(self.pitch_rows, r)
                .iter()
                .zip(&self.terms)
                .map(|(b, t)| b * t)
                .sum::<f64>()
        } else {
            1.0
        }
    }
}

/// `[cos t, sin t, cos 2t, sin 2t]` at row `r`, `t = 2 pi r / pitch`.
fn comb_basis(pitch: f64, r: f64) -> [f64; COMB_TERMS] {
    let (s1, c1) = (std::f64::consts::TAU * r / pitch).sin_cos();
    [c1, s1, c1 * c1 - s1 * s1, 2.0 * s1 * c1]
}

/// Where a profile's rows sit in its envelope: row `r` at
/// `x = (r - centre) / half`, from -1 at the first row to 1 at the last.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    centre: f64,
    inv_half: f64,
    /// Whether the profile's envelope is fitted at all.
    pub fitted: bool,
}

/// Powers of `x` in the envelope, from the first: a lamp's light falls
/// off towards its rim as a raised cosine or faster, which a parabola
/// alone leaves visibly out at the rim.
pub const ENVELOPE_TERMS: usize = 6;

/// Fewest rows whose envelope is fitted: below that its parameters trade
/// against the waveform's.
const ENVELOPE_MIN_ROWS: usize = 16;

impl Envelope {
    /// The envelope frame of a profile. A profile with clipped rows keeps a
    /// flat amplitude: its plateau hides the lamp's level, and so any
    /// envelope of it.
    pub fn of(profile: &RowProfile, cfg: &StripeConfig) -> Self {
        let (first, last) = (
            profile.rows.first().copied().unwrap_or(0.0),
            profile.rows.last().copied().unwrap_or(0.0),
        );
        let clipped = profile.values.iter().any(|&v| v >= cfg.ceiling * 0.999);
        Self {
            centre: 0.5 * (first + last),
            inv_half: 1.0 / (0.5 * (last - first)).max(1.0),
            fitted: profile.rows.len() >= ENVELOPE_MIN_ROWS && !clipped,
        }
    }

    /// The envelope `1 + e1 x + e2 x^2 + ..` at row `r`: the lamp's lit
    /// level there relative to the profile's middle.
    pub fn level(&self, r: f64, e: [f64; ENVELOPE_TERMS]) -> f64 {
        self.at(r, e).0
    }

    /// `1 + e1 x + e2 x^2 + ..` at row `r`, and `x`.
    fn at(&self, r: f64, e: [f64; ENVELOPE_TERMS]) -> (f64, f64) {
        let x = (r - self.centre) * self.inv_half;
        (envelope_at(x, e), x)
    }
}

fn envelope_at(x: f64, e: [f64; ENVELOPE_TERMS]) -> f64 {
    let (mut w, mut xp) = (1.0, 1.0);
    for c in e {
        xp *= x;
        w += c * xp;
    }
    w
}

impl StripeFeatures {
    /// The tone frequency, hertz, for a camera of this line time.
    pub fn frequency_hz(&self, line_time_s: f64) -> f64 {
        1.0 / (self.period_rows * line_time_s)
    }

    /// Whether these are [`unmeasured`]'s features: rows that fit no tone,
    /// their period not measured.
    pub fn fits_no_tone(&self) -> bool {
        self.quality <= 0.0 && self.period_sigma_rows >= self.period_rows
    }

    /// Standard deviation of the frequency, hertz.
    pub fn frequency_sigma_hz(&self, line_time_s: f64) -> f64 {
        self.frequency_hz(line_time_s) * self.period_sigma_rows / self.period_rows
    }
}

/// Features for a lit region whose rows fit no tone (a coded lamp's
/// frame): its levels and contrast, with the period marked as not measured
/// (its uncertainty as large as itself). `None` when the rows are not
/// modulated at all (a steady light or a glint: no contrast between them).
pub fn unmeasured(profile: &RowProfile) -> Option<StripeFeatures> {
    let n = profile.values.len();
    if n < 4 {
        return None;
    }
    let mut sorted = profile.values.clone();
    sorted.sort_by(f64::total_cmp);
    let (off, on) = (sorted[n / 10], sorted[n - 1 - n / 10]);
    let contrast = if on > 0.0 { (on - off) / on } else { 0.0 };
    if !(contrast >= 0.3) {
        return None;
    }
    let mid = 0.5 * (on + off);
    let lit = profile.values.iter().filter(|&&v| v > mid).count();
    let span = profile.rows.last().copied().unwrap_or(0.0) - profile.rows.first().copied().unwrap_or(0.0) + 1.0;
    Some(StripeFeatures {
        period_rows: span,
        period_sigma_rows: span,
        duty: lit as f64 / n as f64,
        duty_sigma: 0.5,
        phase_rows: 0.0,
        on_level: on,
        off_level: off,
        contrast,
        stripe_count: 1.0,
        rows: n,
        rms: 0.0,
        quality: 0.0,
        envelope: [0.0; ENVELOPE_TERMS],
        comb: Comb::NONE,
    })
}

/// Limits of the stripe search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripeConfig {
    /// Exposure of a row, in rows (`exposure_time / line_time`).
    pub exposure_rows: f64,
    /// Shortest period searched, rows.
    pub min_period_rows: f64,
    /// Longest period searched, rows.
    pub max_period_rows: f64,
    /// The sensor's ceiling (saturation level), sample units.
    pub ceiling: f64,
}

/// Why a region has no usable stripe pattern.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StripeError {
    /// Too few rows to see a waveform.
    #[error("{0} rows: too few to read a stripe pattern")]
    TooFewRows(usize),
    /// The rows do not vary like an on-off waveform.
    #[error("no stripe pattern (waveform explains {quality:.2} of the variance, contrast {contrast:.2})")]
    NoStripes {
        /// Explained variance.
        quality: f64,
        /// Contrast found.
        contrast: f64,
    },
    /// The best waveform is outside what the camera and the map allow.
    #[error("stripes of period {period_rows:.2} rows and duty {duty:.2} are outside the search band")]
    OutOfBand {
        /// Period found, rows.
        period_rows: f64,
        /// Duty found.
        duty: f64,
    },
}

/// `W(y)`: integral of the unit square wave of duty `d` from 0 to `y` cycles.
fn wave_integral(y: f64, d: f64) -> f64 {
    wave_integral_and_slopes(y, d).0
}

/// `W(y)`, `dW/dy` (the square wave itself: 1 on, 0 off) and `dW/dd`.
fn wave_integral_and_slopes(y: f64, d: f64) -> (f64, f64, f64) {
    let f = y.floor();
    let t = y - f;
    let on = if t < d { 1.0 } else { 0.0 };
    (f * d + t.min(d), on, f + 1.0 - on)
}

/// Fraction of the exposure `[r, r + e]` during which the lamp is on.
pub fn on_fraction(r: f64, period: f64, duty: f64, phase: f64, exposure_rows: f64) -> f64 {
    if exposure_rows <= 1e-9 {
        let y = (r - phase) / period;
        return if y - y.floor() < duty { 1.0 } else { 0.0 };
    }
    let a = wave_integral((r - phase) / period, duty);
    let b = wave_integral((r + exposure_rows - phase) / period, duty);
    period * (b - a) / exposure_rows
}

/// [`on_fraction`] and its derivatives by the period, the duty and the
/// phase. `W` is piecewise linear, so these are exact away from the
/// waveform's edges (where they are one-sided), unlike differences whose
/// step straddles an edge. An instant exposure's fraction is a step
/// function: flat, so its derivatives are zero.
fn on_fraction_gradient(r: f64, period: f64, duty: f64, phase: f64, exposure_rows: f64) -> (f64, [f64; 3]) {
    if exposure_rows <= 1e-9 {
        return (on_fraction(r, period, duty, phase, 0.0), [0.0; 3]);
    }
    let a = (r - phase) / period;
    let b = (r + exposure_rows - phase) / period;
    let ((wa, ua, da), (wb, ub, db)) = (wave_integral_and_slopes(a, duty), wave_integral_and_slopes(b, duty));
    let inv_e = 1.0 / exposure_rows;
    let rise = wb - wa;
    (
        period * rise * inv_e,
        [
            (rise - (ub * b - ua * a)) * inv_e,
            period * (db - da) * inv_e,
            (ua - ub) * inv_e,
        ],
    )
}

/// The waveform model of a profile; its parameters are
/// (off, amplitude, period, duty, phase), then the envelope's (e1, ..)
/// where `envelope.fitted` and the parameter vector has them.
#[derive(Clone, Copy)]
struct Waveform<'a> {
    profile: &'a RowProfile,
    cfg: &'a StripeConfig,
    envelope: Envelope,
    /// Rows in `[lo, hi)` left out (residual and derivatives zero): the
    /// jackknife's deleted period.
    skip: Option<(f64, f64)>,
    /// The pitch of an LED array's chip rows, whose [`Comb`] terms close
    /// the parameter vector (0: none).
    comb_pitch: f64,
}

impl<'a> Waveform<'a> {
    fn new(profile: &'a RowProfile, cfg: &'a StripeConfig) -> Self {
        Self {
            profile,
            cfg,
            envelope: Envelope::of(profile, cfg),
            skip: None,
            comb_pitch: 0.0,
        }
    }

    fn skipped(&self, r: f64) -> bool {
        self.skip.is_some_and(|(lo, hi)| (lo..hi).contains(&r))
    }

    /// (off, amplitude, period, duty, phase) of a parameter vector.
    fn unpack(p: &DVector<f64>) -> (f64, f64, f64, f64, f64) {
        (p[0], p[1], p[2], p[3], p[4])
    }

    /// The comb's terms at the end of a parameter vector.
    fn comb_len(&self) -> usize {
        if self.comb_pitch > 0.0 { COMB_TERMS } else { 0 }
    }

    /// The envelope's powers in a parameter vector.
    fn poly_len(&self, p: &DVector<f64>) -> usize {
        p.len().saturating_sub(5 + self.comb_len()).min(ENVELOPE_TERMS)
    }

    /// The envelope's parameters (zero for a flat model's vector).
    fn shape(&self, p: &DVector<f64>) -> [f64; ENVELOPE_TERMS] {
        let terms = self.poly_len(p);
        std::array::from_fn(|k| if k < terms { p[5 + k] } else { 0.0 })
    }

    /// The comb of a parameter vector.
    fn comb(&self, p: &DVector<f64>) -> Comb {
        if self.comb_pitch > 0.0 && p.len() >= 5 + COMB_TERMS {
            let at = p.len() - COMB_TERMS;
            Comb {
                pitch_rows: self.comb_pitch,
                terms: std::array::from_fn(|k| p[at + k]),
            }
        } else {
            Comb::NONE
        }
    }

    /// Each row's residual times `scale`, into `out[..rows]`.
    fn scaled_residuals(&self, p: &DVector<f64>, scale: f64, out: &mut [f64]) {
        let (off, amp, period, duty, phase) = Self::unpack(p);
        let duty = duty.clamp(0.0, 1.0);
        let (e, comb) = (self.shape(p), self.comb(p));
        let rows = self.profile.rows.iter().zip(&self.profile.values);
        for (o, (&r, &v)) in out.iter_mut().zip(rows) {
            let w = self.envelope.at(r, e).0 * comb.factor(r);
            let m = (off + amp * w * on_fraction(r, period.max(1.0), duty, phase, self.cfg.exposure_rows))
                .min(self.cfg.ceiling);
            *o = if self.skipped(r) { 0.0 } else { (m - v) * scale };
        }
    }

    /// Each row's derivatives by the parameters times `scale`, into the
    /// first rows of `out`. The period and duty are clamped as in the
    /// residuals, so beyond the clamps they have no effect; a row the
    /// ceiling clips depends on nothing.
    fn scaled_jacobian(&self, p: &DVector<f64>, scale: f64, out: &mut DMatrix<f64>) {
        let (off, amp, period, duty, phase) = Self::unpack(p);
        let (period, period_on) = if period >= 1.0 { (period, 1.0) } else { (1.0, 0.0) };
        let duty_on = if (0.0..=1.0).contains(&duty) { 1.0 } else { 0.0 };
        let duty = duty.clamp(0.0, 1.0);
        let (e, comb) = (self.shape(p), self.comb(p));
        let terms = self.poly_len(p);
        let comb_at = p.len() - self.comb_len();
        for (i, &r) in self.profile.rows.iter().enumerate() {
            let (g, [dp, dd, dphi]) = on_fraction_gradient(r, period, duty, phase, self.cfg.exposure_rows);
            let (smooth, x) = self.envelope.at(r, e);
            let c = comb.factor(r);
            let w = smooth * c;
            let live = if off + amp * w * g < self.cfg.ceiling && !self.skipped(r) {
                scale
            } else {
                0.0
            };
            let a = live * amp * w;
            let row = [live, live * w * g, a * dp * period_on, a * dd * duty_on, a * dphi];
            for (k, &d) in row.iter().enumerate() {
                out[(i, k)] = d;
            }
            let mut xp = 1.0;
            for k in 0..terms {
                xp *= x;
                out[(i, 5 + k)] = live * amp * g * xp * c;
            }
            if self.comb_pitch > 0.0 {
                for (k, b) in comb_basis(self.comb_pitch, r).iter().enumerate() {
                    out[(i, comb_at + k)] = live * amp * g * smooth * b;
                }
            }
        }
    }
}

impl lm::Problem for Waveform<'_> {
    fn residual_count(&self) -> usize {
        self.profile.rows.len()
    }
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        self.scaled_residuals(p, 1.0, out.as_mut_slice());
    }
    fn jacobian(&self, p: &DVector<f64>, out: &mut DMatrix<f64>) {
        self.scaled_jacobian(p, 1.0, out);
    }
}

/// Frequencies [`harmonic_power`] evaluates in one pass over the rows.
const FREQS: usize = 4;

/// Harmonic periodogram: power at `f`, `2f` and `3f` (cycles per row) for
/// each of [`FREQS`] frequencies at once, from the rows' deviations from the
/// mean `centred`. Rows are mostly consecutive integers, so each row's
/// phasor is the last one turned by one row's angle (a complex product,
/// not a `sin_cos`); the `3 FREQS` phasors of a row are independent, so
/// they advance side by side rather than as one long chain of products.
/// Harmonics above half a cycle per row add nothing.
fn harmonic_power(rows: &[f64], centred: &[f64], f: [f64; FREQS]) -> [f64; FREQS] {
    const LANES: usize = 3 * FREQS;
    let mut w = [0.0; LANES];
    let (mut step_s, mut step_c) = ([0.0; LANES], [1.0; LANES]);
    let mut used = [0.0; LANES];
    for (k, &fk) in f.iter().enumerate() {
        for h in 0..3 {
            let fh = fk * (h + 1) as f64;
            let lane = 3 * k + h;
            w[lane] = std::f64::consts::TAU * fh;
            (step_s[lane], step_c[lane]) = w[lane].sin_cos();
            used[lane] = if fh > 0.5 { 0.0 } else { 1.0 };
        }
    }
    let (mut s, mut c) = ([0.0; LANES], [1.0; LANES]);
    let (mut re, mut im) = ([0.0; LANES], [0.0; LANES]);
    let mut last = f64::NAN;
    for (&r, &v) in rows.iter().zip(centred) {
        if r - last == 1.0 {
            for l in 0..LANES {
                (s[l], c[l]) = (s[l] * step_c[l] + c[l] * step_s[l], c[l] * step_c[l] - s[l] * step_s[l]);
            }
        } else {
            for l in 0..LANES {
                (s[l], c[l]) = (w[l] * r).sin_cos();
            }
        }
        last = r;
        for l in 0..LANES {
            re[l] += v * c[l];
            im[l] += v * s[l];
        }
    }
    let mut out = [0.0; FREQS];
    for (k, o) in out.iter_mut().enumerate() {
        *o = (0..3)
            .map(|h| used[3 * k + h] * (re[3 * k + h] * re[3 * k + h] + im[3 * k + h] * im[3 * k + h]))
            .sum();
    }
    out
}

/// Exposure fractions of a profile's rows for one period and duty over a
/// uniform grid of phases, by table lookup: the fraction depends only on a
/// row's position in the cycle, so it is tabulated at a quarter of a phase
/// step and each (phase, row) pair is one lookup. The grid ranks start
/// points for the least-squares fit, so the table's rounding (an eighth of
/// a row at most) is harmless; the fit itself uses the exact model.
struct PhaseGrid {
    /// Phase steps over a cycle ([`phase_steps`] of the period).
    phases: u32,
    /// Table entries per cycle.
    len: usize,
    /// Each row's position in the cycle at phase 0, in table entries.
    base: Vec<usize>,
    /// Two cycles of the waveform, so that a row's entry at any phase is
    /// `base + len - shift` without a wrap-around test. On the stack (16
    /// KB): a grid is made per stripe fit, and a heap block of this size
    /// came back from the allocator as fresh pages, each faulted in again.
    table: [f64; TABLE_CAP],
    /// 1 for the rows below the ceiling (those the levels are fitted to),
    /// 0 for clipped ones.
    keep: Vec<f64>,
    /// Count, sum and sum of squares of the kept rows' values: the same at
    /// every phase and duty.
    kept: (f64, f64, f64),
}

/// Most phase steps a [`PhaseGrid`] takes ([`phase_steps`]' bound), and
/// table entries per step.
const MAX_PHASES: u32 = 160;
const SUB_STEPS: usize = 4;
/// A grid's table holds two cycles: a power of two at least that long.
const TABLE_CAP: usize = (2 * MAX_PHASES as usize * SUB_STEPS).next_power_of_two();

impl PhaseGrid {
    fn new(profile: &RowProfile, cfg: &StripeConfig, period: f64) -> Self {
        let phases = phase_steps(period);
        let len = phases as usize * SUB_STEPS;
        let scale = len as f64 / period;
        let base = profile
            .rows
            .iter()
            .map(|&r| ((r * scale).round().rem_euclid(len as f64) as usize).min(len - 1))
            .collect();
        let keep: Vec<f64> = profile
            .values
            .iter()
            .map(|&v| if v >= cfg.ceiling * 0.999 { 0.0 } else { 1.0 })
            .collect();
        let mut kept = (0.0, 0.0, 0.0);
        for (&k, &v) in keep.iter().zip(&profile.values) {
            if k > 0.0 {
                kept.0 += 1.0;
                kept.1 += v;
                kept.2 += v * v;
            }
        }
        Self {
            phases,
            len,
            base,
            table: [0.0; TABLE_CAP],
            keep,
            kept,
        }
    }

    /// Tabulates the waveform of `duty`.
    fn set_duty(&mut self, period: f64, duty: f64, exposure_rows: f64) {
        let step = period / self.len as f64;
        let (first, second) = self.table.split_at_mut(self.len);
        for (j, (t, u)) in first.iter_mut().zip(second).enumerate() {
            *t = on_fraction(j as f64 * step, period, duty, 0.0, exposure_rows);
            *u = *t;
        }
    }

    /// Best (off, amplitude) at phase step `k` by linear least squares over
    /// the rows below the ceiling, and the cost of the clipped model. The
    /// rows' exposure fractions are looked up as they are used.
    fn levels(&self, k: u32, profile: &RowProfile, cfg: &StripeConfig) -> (f64, f64, f64) {
        let at = self.len - k as usize * SUB_STEPS % self.len;
        let (n, sv, svv) = self.kept;
        // A row's fraction at this phase is entry `b + at`, below `2 len`
        // and so within the table: the mask only tells the compiler so.
        // Four rows a step in four sets of sums, so that the adds do not
        // wait on each other.
        let table = &self.table;
        let fraction = |b: usize| table[(b + at) & (TABLE_CAP - 1)];
        let (mut sg, mut sgg, mut sgv) = ([0.0; 4], [0.0; 4], [0.0; 4]);
        let (base, keep, values) = (
            self.base.chunks_exact(4),
            self.keep.chunks_exact(4),
            profile.values.chunks_exact(4),
        );
        let tail = base.remainder().iter().zip(keep.remainder()).zip(values.remainder());
        for ((b, k), v) in base.zip(keep).zip(values) {
            for l in 0..4 {
                let gi = fraction(b[l]);
                let kg = k[l] * gi;
                sg[l] += kg;
                sgg[l] += kg * gi;
                sgv[l] += kg * v[l];
            }
        }
        for ((&b, &k), &v) in tail {
            let gi = fraction(b);
            let kg = k * gi;
            sg[0] += kg;
            sgg[0] += kg * gi;
            sgv[0] += kg * v;
        }
        let total = |a: [f64; 4]| (a[0] + a[1]) + (a[2] + a[3]);
        let (sg, sgg, sgv) = (total(sg), total(sgg), total(sgv));
        let det = n * sgg - sg * sg;
        let (off, amp) = if det.abs() > 1e-9 {
            let amp = (n * sgv - sg * sv) / det;
            ((sv - amp * sg) / n, amp)
        } else {
            // Every unclipped row has the same exposure fraction: a clipped
            // lamp whose transitions were all lost; a coarse guess suffices.
            (sv / n.max(1.0), cfg.ceiling)
        };
        if cfg.ceiling.is_infinite() && det.abs() > 1e-9 {
            // Nothing clipped: the least-squares residual in closed form.
            return (off, amp, (svv - off * sv - amp * sgv).max(0.0));
        }
        let misfit = |b: usize, v: f64| {
            let m = (off + amp * fraction(b)).min(cfg.ceiling);
            (m - v) * (m - v)
        };
        let mut cost = [0.0; 4];
        let (base, values) = (self.base.chunks_exact(4), profile.values.chunks_exact(4));
        let tail = base.remainder().iter().zip(values.remainder());
        for (b, v) in base.zip(values) {
            for l in 0..4 {
                cost[l] += misfit(b[l], v[l]);
            }
        }
        for (&b, &v) in tail {
            cost[0] += misfit(b, v);
        }
        let cost = total(cost);
        (off, amp, cost)
    }
}

/// Sub-row crossings of `level` between consecutive rows, with their
/// direction (true: rising).
fn crossings(profile: &RowProfile, level: f64) -> Vec<(f64, bool)> {
    crossings_along(profile, |_| level)
}

/// Crossings of a level that varies with the row (a lamp's half level
/// along its envelope), the level taken as straight between two rows.
fn crossings_along(profile: &RowProfile, level: impl Fn(f64) -> f64) -> Vec<(f64, bool)> {
    let mut out = Vec::new();
    for (w, r) in profile.values.windows(2).zip(profile.rows.windows(2)) {
        let ((a, b), (ra, rb)) = ((w[0], w[1]), (r[0], r[1]));
        if rb - ra != 1.0 {
            continue;
        }
        let (la, lb) = (level(ra), level(rb));
        if (a < la) != (b < lb) {
            let t = if la == lb {
                (la - a) / (b - a)
            } else {
                (la - a) / ((b - lb) - (a - la))
            };
            out.push((ra + t, b > a));
        }
    }
    out
}

/// The period (rows) from crossings, with its standard deviation and the
/// number of spacings measured: crossings of one direction all sit at the
/// same offset from their edges, whatever the waveform's levels, so their
/// spacing is the period itself. `None` without a spacing.
fn crossing_period(crossings: &[(f64, bool)], period: f64) -> Option<(f64, f64, usize)> {
    let mut gaps = Vec::new();
    for dir in [true, false] {
        let times: Vec<f64> = crossings.iter().filter(|c| c.1 == dir).map(|c| c.0).collect();
        for w in times.windows(2) {
            // A crossing lost to a gap in the profile spans two periods.
            let k = ((w[1] - w[0]) / period).round().max(1.0);
            gaps.push(((w[1] - w[0]) / k, k));
        }
    }
    (!gaps.is_empty()).then(|| {
        let total: f64 = gaps.iter().map(|g| g.1).sum();
        let p = gaps.iter().map(|g| g.0 * g.1).sum::<f64>() / total;
        // Each crossing is placed to a fraction of a row (the ramp between
        // two rows is not straight): +-0.25 row, over the periods spanned.
        let spread = gaps.iter().map(|g| (g.0 - p).powi(2)).sum::<f64>() / gaps.len() as f64;
        (p, spread.sqrt().max(0.25 * 2f64.sqrt() / total.sqrt()), gaps.len())
    })
}

/// The on-time (rows) of a saturated lamp and the width of the interval it
/// lies in, from the whole on-runs (or, failing those, off-runs) of the
/// profile measured where they cross half the ceiling.
struct Saturated {
    /// On-time (rows) and the width of the interval it lies in.
    on_time: Option<(f64, f64)>,
    /// Period from the spacing of same-direction crossings, and its sd.
    period: Option<(f64, f64)>,
}

fn saturated_runs(profile: &RowProfile, cfg: &StripeConfig, off: f64, period: f64) -> Saturated {
    let half = 0.5 * (cfg.ceiling + off);
    let e = cfg.exposure_rows;
    let crossings = crossings(profile, half);
    let mut on_widths = Vec::new();
    let mut off_widths = Vec::new();
    for c in crossings.windows(2) {
        let width = c[1].0 - c[0].0;
        match (c[0].1, c[1].1) {
            (true, false) => on_widths.push(width),
            (false, true) => off_widths.push(width),
            _ => {}
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // A rising edge's crossing is late by E (1 - g*), a falling one's early
    // by E g*: an on-run of width L is an on-time in [L - E, L]; an off-run
    // of width L' leaves an on-time in [P - L' - E, P - L'].
    let on_time = if !on_widths.is_empty() {
        Some((mean(&on_widths) - 0.5 * e, e))
    } else if !off_widths.is_empty() {
        Some((period - mean(&off_widths) - 0.5 * e, e))
    } else {
        None
    };
    let period = crossing_period(&crossings, period).map(|(p, sd, _)| (p, sd));
    Saturated { on_time, period }
}

/// Phase starts for a period: every half row (at least 24, at most 160).
fn phase_steps(period: f64) -> u32 {
    ((2.0 * period).ceil() as u32).clamp(24, MAX_PHASES)
}

/// Start points for the free fit: the three strongest peaks of the
/// harmonic periodogram over the band, each with its best (duty, phase) on
/// a grid, as (cost, off, amplitude, period, duty, phase).
fn free_starts(
    profile: &RowProfile,
    cfg: &StripeConfig,
    span: f64,
    mean: f64,
    starts: &mut Vec<(f64, f64, f64, f64, f64, f64)>,
) {
    // Periodogram over the allowed band; a period longer than the profile
    // is searched up to twice the span (one on-run and one off-run seen).
    let max_period = cfg.max_period_rows.min(2.0 * span).max(cfg.min_period_rows * 1.01);
    let (f_lo, f_hi) = (1.0 / max_period, 1.0 / cfg.min_period_rows);
    let step = 0.05 / span;
    let centred: Vec<f64> = profile.values.iter().map(|v| v - mean).collect();
    let mut freqs = Vec::new();
    let mut f = f_lo;
    while f <= f_hi {
        freqs.push(f);
        f += step;
    }
    let mut spectrum = Vec::with_capacity(freqs.len());
    // A batch of frequencies a pass over the rows; the last repeats its
    // final frequency to fill the batch.
    for batch in freqs.chunks(FREQS) {
        let at = |i: usize| batch.get(i).or(batch.last()).copied().unwrap_or(f_lo);
        let power = harmonic_power(&profile.rows, &centred, std::array::from_fn(at));
        spectrum.extend(batch.iter().copied().zip(power));
    }
    let mut peaks: Vec<(f64, f64)> = (0..spectrum.len())
        .filter(|&i| {
            let p = spectrum[i].1;
            (i == 0 || spectrum[i - 1].1 <= p) && (i + 1 == spectrum.len() || spectrum[i + 1].1 < p)
        })
        .map(|i| spectrum[i])
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    peaks.truncate(3);

    // Each peak's best start on a grid over duty and phase, with the levels
    // solved linearly.
    for &(f, _) in &peaks {
        let period = 1.0 / f;
        let mut start = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0);
        // Clipped plateaus are flat: only the rows at the edges pull the
        // phase, so the grid must start within about half a row of it.
        // Coarse to fine: duties 0.1 apart and phases a row apart, then
        // the duties and half-row phases around the best of those.
        let mut grid = PhaseGrid::new(profile, cfg, period);
        let phases = grid.phases;
        let try_at = |grid: &PhaseGrid, di: u32, pi: u32, start: &mut (f64, f64, f64, f64, f64)| {
            let (off, amp, cost) = grid.levels(pi, profile, cfg);
            if amp > 0.0 && cost < start.0 {
                let phase = period * f64::from(pi) / f64::from(phases);
                *start = (cost, off, amp, 0.1 + 0.05 * f64::from(di), phase);
            }
        };
        let mut coarse_best = (0, 0);
        for di in (0..=16).step_by(2) {
            grid.set_duty(period, 0.1 + 0.05 * f64::from(di), cfg.exposure_rows);
            for pi in (0..phases).step_by(2) {
                let before = start.0;
                try_at(&grid, di, pi, &mut start);
                if start.0 < before {
                    coarse_best = (di, pi);
                }
            }
        }
        let (cd, cp) = coarse_best;
        for di in cd.saturating_sub(1)..=(cd + 1).min(16) {
            grid.set_duty(period, 0.1 + 0.05 * f64::from(di), cfg.exposure_rows);
            for dp in 0..5 {
                let pi = (cp + phases + dp - 2) % phases;
                if di != cd || pi != cp {
                    try_at(&grid, di, pi, &mut start);
                }
            }
        }
        if start.0.is_finite() {
            starts.push((start.0, start.1, start.2, period, start.3, start.4));
        }
    }
}

/// A waveform a profile is expected to show (a tracked lamp's, from the
/// last frame): the fit starts from it instead of searching the band.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripeHint {
    /// Period, rows.
    pub period_rows: f64,
    /// Duty (on fraction).
    pub duty: f64,
    /// The lamp's envelope over its rows, as the last full fit read it
    /// ([`StripeFeatures::envelope`]; zero for a flat lamp).
    pub envelope: [f64; ENVELOPE_TERMS],
}

/// Fits the on-off waveform to a row profile.
pub fn fit_stripes(profile: &RowProfile, cfg: &StripeConfig) -> Result<StripeFeatures, StripeError> {
    fit_with(profile, cfg, None)
}

/// Fits the on-off waveform starting from an expected one: a grid over the
/// phase alone, then the same free fit and checks as [`fit_stripes`]. The
/// result is the profile's own waveform, not the hint's (a wrong hint gives
/// a poor fit or a period that disagrees with it): callers that track a
/// lamp compare it with what they expect and fall back to [`fit_stripes`].
pub fn fit_stripes_near(
    profile: &RowProfile,
    cfg: &StripeConfig,
    hint: StripeHint,
) -> Result<StripeFeatures, StripeError> {
    if !(hint.period_rows.is_finite() && hint.period_rows >= 2.0 && (0.0..=1.0).contains(&hint.duty)) {
        return fit_stripes(profile, cfg);
    }
    fit_with(profile, cfg, Some(hint))
}

fn fit_with(profile: &RowProfile, cfg: &StripeConfig, hint: Option<StripeHint>) -> Result<StripeFeatures, StripeError> {
    let n = profile.rows.len();
    if n < 8 {
        return Err(StripeError::TooFewRows(n));
    }
    let span = profile.rows[n - 1] - profile.rows[0] + 1.0;
    let mean = profile.values.iter().sum::<f64>() / n as f64;
    let sst: f64 = profile.values.iter().map(|v| (v - mean) * (v - mean)).sum();
    if sst <= 0.0 {
        return Err(StripeError::NoStripes {
            quality: 0.0,
            contrast: 0.0,
        });
    }
    // The model, with the profile's envelope frame, built once.
    let mut problem = Waveform::new(profile, cfg);
    let mut starts: Vec<(f64, f64, f64, f64, f64, f64)> = Vec::with_capacity(3);
    if let Some(hint) = hint {
        let period = hint.period_rows;
        let mut grid = PhaseGrid::new(profile, cfg, period);
        let phases = grid.phases;
        grid.set_duty(period, hint.duty, cfg.exposure_rows);
        let mut start = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0);
        for pi in 0..phases {
            let (off, amp, cost) = grid.levels(pi, profile, cfg);
            if amp > 0.0 && cost < start.0 {
                let phase = period * f64::from(pi) / f64::from(phases);
                start = (cost, off, amp, period, hint.duty, phase);
            }
        }
        if start.0.is_finite() {
            // A tracked lamp: its levels and phase from the grid, its period
            // from the crossings of the half level. Where those agree with
            // the hint, the waveform is read without the iterative fit. A
            // real lamp's dimmer rim would cross a level fixed for the
            // whole lamp late, and read the period short: where the lamp's
            // envelope is known (from its last full fit) and the profile is
            // below the sensor's ceiling, the half level follows it.
            let (cost, off, amp, _, duty, phase) = start;
            let frame = problem.envelope;
            let mean_w = if frame.fitted && hint.envelope.iter().any(|&e| e != 0.0) {
                profile.rows.iter().map(|&r| frame.level(r, hint.envelope)).sum::<f64>() / n as f64
            } else {
                0.0
            };
            let shaped = mean_w > 0.05;
            let (amp, carried) = if shaped {
                (amp / mean_w, hint.envelope)
            } else {
                (amp, [0.0; ENVELOPE_TERMS])
            };
            let half_at = |r: f64| {
                let w = if shaped { frame.level(r, carried) } else { 1.0 };
                0.5 * (off + (off + amp * w).min(cfg.ceiling))
            };
            if let Some((p, sd, spacings)) = crossing_period(&crossings_along(profile, half_at), period)
                && spacings >= 2
                && (p - period).abs() <= 0.05 * period
            {
                let mut features = finish(
                    profile,
                    cfg,
                    span,
                    sst,
                    cost,
                    [off, amp, p, duty, phase],
                    Spread::Crossings(sd),
                )?;
                features.envelope = carried;
                return Ok(features);
            }
            starts.push(start);
        }
    } else {
        free_starts(profile, cfg, span, mean, &mut starts);
    }
    // Only starts that could end best are refined: the fit lowers a start's
    // cost by its misfit of period (the grid holds the periodogram's), which
    // a start more than four times as costly as the best does not make up.
    let least = starts.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
    let mut best: Option<(f64, lm::Solution)> = None;
    for &(cost, off, amp, period, duty, phase) in &starts {
        if cost > 4.0 * least + 1e-9 {
            continue;
        }
        let sol = lm::solve(
            &problem,
            DVector::from_vec(vec![off, amp, period, duty, phase]),
            // A tracked lamp's start is its last waveform, a few hundredths
            // of a row from this one's: a few steps reach it.
            lm::Options {
                max_iterations: if hint.is_some() { 8 } else { 60 },
                relative_tolerance: 1e-10,
            },
        );
        if best.as_ref().is_none_or(|(c, _)| sol.cost < *c) {
            best = Some((sol.cost, sol));
        }
    }
    let Some((mut cost, mut sol)) = best else {
        return Err(StripeError::NoStripes {
            quality: 0.0,
            contrast: 0.0,
        });
    };
    // The lamp's envelope, from the flat model's waveform: the fits nest,
    // so the period and duty move only as far as the lamp's uneven light
    // had pulled them, and their uncertainties grow by what the envelope's
    // freedom costs. The envelope with the best Bayesian information
    // criterion is taken: a short lamp's few periods cannot pay for a fine
    // envelope, which would trade against the waveform. Where the next
    // coarser or finer envelope reads another period or duty, that
    // difference is the model's own uncertainty, added to the fit's.
    let mut envelope = [0.0; ENVELOPE_TERMS];
    let mut comb = Comb::NONE;
    let mut model_spread = (0.0f64, 0.0f64);
    if problem.envelope.fitted {
        let bic = |cost: f64, params: usize| {
            let n = n as f64;
            n * (cost / n).max(1e-6).ln() + params as f64 * n.ln()
        };
        // (score, solution) of each envelope tried, coarse to fine; each
        // starts from the one before (a coarse envelope that dips below
        // zero at the rim is no lamp's, but starts the finer one well).
        let mut tried = vec![(bic(cost, 5), sol)];
        let mut start = tried[0].1.params.clone();
        for terms in (2..=ENVELOPE_TERMS).step_by(2) {
            let shaped = lm::solve(
                &problem,
                DVector::from_iterator(
                    5 + terms,
                    start.iter().copied().chain(std::iter::repeat(0.0)).take(5 + terms),
                ),
                lm::Options {
                    max_iterations: if hint.is_some() { 8 } else { 40 },
                    relative_tolerance: 1e-10,
                },
            );
            let e = problem.shape(&shaped.params);
            start = shaped.params.clone();
            if (-10..=10).all(|k| envelope_at(f64::from(k) / 10.0, e) > 0.05) && shaped.cost.is_finite() {
                tried.push((bic(shaped.cost, 5 + terms), shaped));
            }
        }
        let best = (0..tried.len())
            .min_by(|&i, &j| tried[i].0.total_cmp(&tried[j].0))
            .unwrap_or(0);
        for j in [best.wrapping_sub(1), best + 1] {
            if let Some((_, other)) = tried.get(j) {
                let (a, b) = (&tried[best].1.params, &other.params);
                model_spread.0 = model_spread.0.max((a[2] - b[2]).abs());
                model_spread.1 = model_spread.1.max((a[3] - b[3]).abs());
            }
        }
        let (score, chosen) = tried.swap_remove(best);
        envelope = problem.shape(&chosen.params);
        cost = chosen.cost;
        sol = chosen;
        // An LED array's chip rows, where they run along the image rows,
        // beat with the stripes: taken where they pay for their terms. The
        // rows of gaps in a lit stripe look dark, so the flat model may
        // have read a shorter duty; the comb is sought from every duty of
        // each start's period too.
        if profile.chips {
            let mut bases = vec![sol.params.clone()];
            if hint.is_none() {
                let (period, duty) = (sol.params[2], sol.params[3]);
                bases.extend(
                    duty_starts(&problem, period)
                        .into_iter()
                        .filter(|p| (p[3] - duty).abs() > 0.05),
                );
            }
            let table = CombTable::new(profile, span);
            // (score, period, duty) of every model tried.
            let mut scores = vec![(score, sol.params[2], sol.params[3])];
            let mut best: Option<(f64, f64, lm::Solution)> = None;
            for base in &bases {
                if let Some((pitch, combed)) = fit_comb(&problem, &table, base, hint.is_some()) {
                    let score = bic(combed.cost, combed.params.len() + 1);
                    scores.push((score, combed.params[2], combed.params[3]));
                    if best.as_ref().is_none_or(|b| score < b.0) {
                        best = Some((score, pitch, combed));
                    }
                }
            }
            if let Some((combed_score, pitch, combed)) = best
                && combed_score < score
            {
                problem.comb_pitch = pitch;
                comb = problem.comb(&combed.params);
                envelope = problem.shape(&combed.params);
                cost = combed.cost;
                sol = combed;
            }
            // A comb's gaps and the stripes' dark rows can trade: a model
            // of another duty or period that the rows do not strongly
            // reject (within 10 of the best's criterion) is a reading the
            // chosen one's uncertainty must cover.
            let least = scores.iter().map(|s| s.0).fold(f64::INFINITY, f64::min);
            for &(other, p, d) in &scores {
                if other < least + 10.0 {
                    model_spread.0 = model_spread.0.max((p - sol.params[2]).abs());
                    model_spread.1 = model_spread.1.max((d - sol.params[3]).abs());
                }
            }
        }
    }
    let params = [
        sol.params[0],
        sol.params[1],
        sol.params[2],
        sol.params[3],
        sol.params[4],
    ];
    // The rows' misfit is neither white nor even where the model leaves
    // something out (an envelope finer than a parabola, a halo, the blur
    // of the edge rows): neighbouring residuals share their sign, and the
    // fit's uncertainty, which assumes them independent and alike, is too
    // small. The period's and duty's variances are the larger of the
    // fit's and a heteroscedasticity and autocorrelation consistent
    // (Newey-West) estimate, over the correlation length of a stripe.
    let spread = Spread::Normal(sol.normal_inverse.as_ref().map(|inv| {
        // Samples are integers: their quantization (1/12 of a unit
        // squared) is the least noise there is, so a perfect fit of a
        // degenerate profile (one on-run seen, edges all at one sub-row
        // phase) still reports the uncertainty its geometry leaves.
        let var = (cost / (n as f64 - sol.params.len() as f64).max(1.0)).max(1.0 / 12.0);
        let classical = (var * inv[(2, 2)], var * inv[(3, 3)]);
        let robust = robust_variances(&problem, &sol.params, &sol.residuals, inv, sol.params[2]);
        let robust = match jackknife_variances(&problem, &sol.params, span) {
            Some((p, d)) => (robust.0.max(p), robust.1.max(d)),
            None => robust,
        };
        // A singular fit (a saturated lamp's hidden level) can leave a
        // variance that is not positive: undetermined, not certain.
        let pick = |c: f64, r: f64, model: f64| if c > 0.0 { c.max(r) + model * model } else { f64::NAN };
        (
            pick(classical.0, robust.0, model_spread.0),
            pick(classical.1, robust.1, model_spread.1),
        )
    }));
    let mut features = finish(profile, cfg, span, sst, cost, params, spread)?;
    features.envelope = envelope;
    features.comb = comb;
    Ok(features)
}

/// Flat waveforms of period `period` refitted from each duty, 0.15 to
/// 0.85, at its best phase on the grid: starts for a comb.
fn duty_starts(problem: &Waveform<'_>, period: f64) -> Vec<DVector<f64>> {
    let (profile, cfg) = (problem.profile, problem.cfg);
    let mut grid = PhaseGrid::new(profile, cfg, period);
    let phases = grid.phases;
    let mut out = Vec::new();
    for di in 0..8 {
        let duty = 0.15 + 0.1 * f64::from(di);
        grid.set_duty(period, duty, cfg.exposure_rows);
        let mut start: Option<(f64, f64, f64, f64)> = None;
        for pi in 0..phases {
            let (off, amp, cost) = grid.levels(pi, profile, cfg);
            if amp > 0.0 && start.is_none_or(|s| cost < s.0) {
                start = Some((cost, off, amp, period * f64::from(pi) / f64::from(phases)));
            }
        }
        if let Some((_, off, amp, phase)) = start {
            let sol = lm::solve(
                problem,
                DVector::from_vec(vec![off, amp, period, duty, phase]),
                lm::Options {
                    max_iterations: 40,
                    relative_tolerance: 1e-10,
                },
            );
            if sol.params.iter().all(|v| v.is_finite()) {
                out.push(sol.params);
            }
        }
    }
    out
}

/// Comb pitches a scan tries, 3 rows to a third of a profile's rows, 1 %
/// apart, with each pitch's basis at each row: built once for a profile,
/// for every waveform a comb is sought with.
struct CombTable {
    pitches: Vec<f64>,
    /// `basis[k * rows + i]`: pitch `k`'s basis at row `i`.
    basis: Vec<[f64; COMB_TERMS]>,
}

impl CombTable {
    fn new(profile: &RowProfile, span: f64) -> Self {
        let mut pitches = Vec::new();
        let mut pitch = 3.0;
        while pitch <= span / 3.0 {
            pitches.push(pitch);
            pitch *= 1.01;
        }
        let basis = pitches
            .iter()
            .flat_map(|&q| profile.rows.iter().map(move |&r| comb_basis(q, r)))
            .collect();
        Self { pitches, basis }
    }
}

/// The cost a comb's best terms remove from `residuals`, and those terms,
/// its basis at each row `basis` times the waveform it multiplies
/// `carrier`.
fn comb_gain(
    basis: impl Iterator<Item = [f64; COMB_TERMS]>,
    carrier: &[f64],
    residuals: &[f64],
) -> Option<(f64, [f64; COMB_TERMS])> {
    let mut normal = nalgebra::Matrix4::<f64>::zeros();
    let mut rhs = nalgebra::Vector4::<f64>::zeros();
    for ((b, c), r) in basis.zip(carrier).zip(residuals) {
        let b = nalgebra::Vector4::from(b) * *c;
        normal += b * b.transpose();
        rhs -= b * *r;
    }
    let terms = normal.cholesky()?.solve(&rhs);
    Some((terms.dot(&rhs), [terms[0], terms[1], terms[2], terms[3]]))
}

/// The comb of chip rows that best explains what a fitted waveform
/// `params` leaves of a profile, and the waveform refitted with it: its
/// pitch from a scan (each pitch's terms are linear, given the waveform),
/// then 0.125 % steps around the best. A pitch near a stripe harmonic
/// trades with the waveform's shape: the refit's covariance says so.
/// `None` where the refit fails or its comb is not a lamp's light.
fn fit_comb(
    problem: &Waveform<'_>,
    table: &CombTable,
    params: &DVector<f64>,
    tracked: bool,
) -> Option<(f64, lm::Solution)> {
    let (profile, n) = (problem.profile, problem.profile.rows.len());
    let mut residuals = vec![0.0; n];
    problem.scaled_residuals(params, 1.0, &mut residuals);
    // What the comb multiplies: the waveform with its smooth envelope.
    let mut jac = DMatrix::zeros(n, params.len());
    problem.scaled_jacobian(params, 1.0, &mut jac);
    let carrier: Vec<f64> = (0..n).map(|i| jac[(i, 1)] * params[1]).collect();
    let mut best: Option<(f64, f64, [f64; COMB_TERMS])> = None;
    for (k, &pitch) in table.pitches.iter().enumerate() {
        let basis = table.basis[k * n..(k + 1) * n].iter().copied();
        if let Some((gain, terms)) = comb_gain(basis, &carrier, &residuals)
            && best.is_none_or(|b| gain > b.0)
        {
            best = Some((gain, pitch, terms));
        }
    }
    let (mut gain, mut pitch, mut terms) = best?;
    let coarse = pitch;
    for k in -4..=4 {
        let q = coarse * (1.0 + 0.00125 * f64::from(k));
        let basis = profile.rows.iter().map(|&r| comb_basis(q, r));
        if let Some((g, t)) = comb_gain(basis, &carrier, &residuals)
            && g > gain
        {
            (gain, pitch, terms) = (g, q, t);
        }
    }
    let combed = Waveform {
        comb_pitch: pitch,
        ..*problem
    };
    let start = DVector::from_iterator(params.len() + COMB_TERMS, params.iter().copied().chain(terms));
    let refit = lm::solve(
        &combed,
        start,
        lm::Options {
            max_iterations: if tracked { 8 } else { 40 },
            relative_tolerance: 1e-10,
        },
    );
    // A factor below zero is no lamp's light.
    let factor = combed.comb(&refit.params);
    let positive = profile.rows.iter().all(|&r| factor.factor(r) > 0.0);
    (refit.cost.is_finite() && refit.params.iter().all(|v| v.is_finite()) && positive).then_some((pitch, refit))
}

/// The period's and duty's variances by the sandwich `H^-1 S H^-1`, `H`
/// the normal matrix (its inverse `inv`), `S` the Newey-West estimate of
/// the residuals' covariance seen through the Jacobian, with Bartlett
/// weights over lags up to two periods of rows.
fn robust_variances(
    problem: &Waveform<'_>,
    params: &DVector<f64>,
    residuals: &DVector<f64>,
    inv: &DMatrix<f64>,
    period: f64,
) -> (f64, f64) {
    let (n, m) = (problem.profile.rows.len(), params.len());
    let mut jac = DMatrix::zeros(n, m);
    lm::Problem::jacobian(problem, params, &mut jac);
    // Scores: each row's gradient times its residual.
    let mut scores = jac;
    for (i, r) in residuals.iter().take(n).enumerate() {
        scores.row_mut(i).scale_mut(*r);
    }
    // Bartlett weights 1 - k / (L + 1) are a box of L + 1 rows convolved
    // with itself: the weighted sum over all pairs of rows is the sum of
    // the outer products of the scores' sums over every window of L + 1
    // rows (partial ones at the ends), over L + 1. Prefix sums make each
    // window one subtraction: O(n) products, not O(n L).
    let lags = ((2.0 * period).ceil() as usize).clamp(1, n / 2);
    let mut prefix = DMatrix::<f64>::zeros(n + 1, m);
    for i in 0..n {
        for k in 0..m {
            prefix[(i + 1, k)] = prefix[(i, k)] + scores[(i, k)];
        }
    }
    let mut meat = DMatrix::<f64>::zeros(m, m);
    let mut window = DVector::<f64>::zeros(m);
    for start in 0..n + lags {
        let (lo, hi) = (start.saturating_sub(lags), start.min(n - 1) + 1);
        for k in 0..m {
            window[k] = prefix[(hi, k)] - prefix[(lo, k)];
        }
        meat.ger(1.0 / (lags as f64 + 1.0), &window, &window, 1.0);
    }
    let cov = inv * meat * inv;
    (cov[(2, 2)].max(0.0), cov[(3, 3)].max(0.0))
}

/// The period's and duty's variances by a delete-one-period jackknife:
/// the waveform refitted with each whole period of rows left out in turn.
/// A lamp whose light is not the smooth envelope the model allows (an LED
/// array's rows of chips and gaps, beating with the stripes) pulls the
/// period differently in each period of rows; the residuals' correlation
/// over so few periods hides that from the sandwich estimate, the
/// refits do not. `None` below three whole periods.
fn jackknife_variances(problem: &Waveform<'_>, params: &DVector<f64>, span: f64) -> Option<(f64, f64)> {
    let period = params[2];
    let blocks = (span / period).floor();
    if !(3.0..=64.0).contains(&blocks) {
        return None;
    }
    let first = problem.profile.rows.first()?;
    let k = blocks as usize;
    let mut estimates = Vec::with_capacity(k);
    for i in 0..k {
        let lo = first + i as f64 * period;
        let sub = Waveform {
            skip: Some((lo, lo + period)),
            ..*problem
        };
        let sol = lm::solve(
            &sub,
            params.clone(),
            lm::Options {
                max_iterations: 8,
                relative_tolerance: 1e-10,
            },
        );
        if !(sol.cost.is_finite() && sol.params.iter().all(|p| p.is_finite())) {
            return None;
        }
        estimates.push((sol.params[2], sol.params[3]));
    }
    let n = blocks;
    let (mp, md) = estimates
        .iter()
        .fold((0.0, 0.0), |(a, b), &(p, d)| (a + p / n, b + d / n));
    let (vp, vd) = estimates.iter().fold((0.0, 0.0), |(a, b), &(p, d)| {
        (a + (p - mp).powi(2), b + (d - md).powi(2))
    });
    Some(((n - 1.0) / n * vp, (n - 1.0) / n * vd))
}

/// Where a waveform's period and duty uncertainties come from.
#[derive(Clone, Copy)]
enum Spread {
    /// The fit's variances of period and duty, `None` where singular.
    Normal(Option<(f64, f64)>),
    /// The period's standard deviation (rows) from the crossings' spacing;
    /// the duty's is the bound a row's placing leaves.
    Crossings(f64),
}

/// The waveform's features and checks from its parameters
/// `[off, amplitude, period, duty, phase]` and cost.
fn finish(
    profile: &RowProfile,
    cfg: &StripeConfig,
    span: f64,
    sst: f64,
    cost: f64,
    params: [f64; 5],
    spread: Spread,
) -> Result<StripeFeatures, StripeError> {
    let n = profile.rows.len();
    let [off, amp, mut period, mut duty, phase] = params;
    let quality = (1.0 - cost / sst).clamp(0.0, 1.0);
    let on = off + amp;
    let contrast = if on > 0.0 {
        ((on.min(cfg.ceiling) - off) / on.min(cfg.ceiling)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let rms = (cost / n as f64).sqrt();
    let (mut period_sigma, mut duty_sigma) = match spread {
        Spread::Normal(Some((pp, dd))) => (pp.sqrt(), dd.sqrt()),
        Spread::Normal(None) => (f64::INFINITY, f64::INFINITY),
        Spread::Crossings(sd) => (sd, f64::INFINITY),
    };
    // Even a profile of bare on and off rows (no row caught mid-transition:
    // every edge at one sub-row phase, as when the period is close to a
    // whole number of rows and the lamp saturates) places each edge within
    // a row, +-0.5 row uniform; no measurement is less certain than that.
    let edge = (2.0f64 / 12.0).sqrt();
    let periods_seen = (span / period - 1.0).max(1.0);
    let floor_p = edge / periods_seen;
    let floor_d = edge / period;
    let cap = |sigma: f64, floor: f64| if sigma.is_finite() { sigma.min(floor) } else { floor };
    period_sigma = cap(period_sigma, floor_p);
    duty_sigma = cap(duty_sigma, floor_d);
    let clipped_rows = profile.values.iter().filter(|&&v| v >= cfg.ceiling * 0.999).count();
    if clipped_rows >= 2 && amp > 0.0 {
        // A saturated lamp's plateau hides its true level A, and the duty
        // read from its edge rows depends on A: the brighter the lamp, the
        // shorter the on-time its edge rows imply. Where a run crosses half
        // the ceiling, the row's exposure fraction is g* = (ceiling - off)
        // / (2 A), in (0, 1/2] for any A at or above the ceiling; a run of
        // width L at that level is an on-time of L - E + 2 E g*, anywhere in
        // [L - E, L]: that interval is the duty's uncertainty.
        let sat = saturated_runs(profile, cfg, off, period);
        if let Some((p, sd)) = sat.period
            && (p - period).abs() < 0.1 * period
        {
            // The fit's period trades against the hidden level too: keep it
            // where the crossings agree, with their uncertainty.
            if (p - period).abs() > 2.0 * sd {
                period = p;
            }
            period_sigma = period_sigma.hypot(sd);
        }
        if let Some((on_time, spread)) = sat.on_time {
            let (lo, hi) = ((on_time - 0.5 * spread) / period, (on_time + 0.5 * spread) / period);
            // The fit's duty where it lies in the interval (the edge rows'
            // sub-row phases can pin the level), its middle otherwise; the
            // uncertainty is the interval's either way, as effects the model
            // leaves out (a halo over the edge rows) can pin it wrongly.
            if !(lo..=hi).contains(&duty) {
                duty = (0.5 * (lo + hi)).clamp(0.0, 1.0);
            }
            duty_sigma = duty_sigma.hypot((hi - lo) / 12f64.sqrt());
        } else {
            // No whole run to measure: the duty is bounded only by the
            // exposure's smear on either side.
            duty_sigma = duty_sigma.hypot(cfg.exposure_rows / period / 12f64.sqrt());
        }
    }
    if span < 1.5 * period {
        // One on-run or off-run: the period is bounded, not measured, and
        // with it the duty (only the run's length in rows is).
        period_sigma = period_sigma.max(0.5 * period);
        duty_sigma = duty_sigma.max(0.25);
    }
    // A waveform must explain most of the variance and stand well above
    // the misfit, or it is noise on a steady light.
    if !(amp > 0.0) || quality < 0.6 || amp < 4.0 * rms {
        return Err(StripeError::NoStripes { quality, contrast });
    }
    let in_band = period >= cfg.min_period_rows * 0.95
        && period <= cfg.max_period_rows * 1.05
        && (0.02..=0.98).contains(&duty)
        && period_sigma.is_finite()
        && duty_sigma.is_finite();
    if !in_band {
        return Err(StripeError::OutOfBand {
            period_rows: period,
            duty,
        });
    }
    Ok(StripeFeatures {
        period_rows: period,
        period_sigma_rows: period_sigma,
        duty,
        duty_sigma,
        phase_rows: phase.rem_euclid(period),
        on_level: on,
        off_level: off,
        contrast,
        stripe_count: span / period,
        rows: n,
        rms,
        quality,
        envelope: [0.0; ENVELOPE_TERMS],
        comb: Comb::NONE,
    })
}

/// How well a lamp's nominal tone explains a profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ToneTest {
    /// Sum of squared residuals with the period and duty held near the
    /// lamp's (sample units).
    pub tone_cost: f64,
    /// How far that fit had to move the period and duty from the lamp's,
    /// in units of the lamp's tolerances, squared and summed.
    pub prior_chi2: f64,
    /// Row residuals of the lamp's fit (sample units).
    pub tone_residuals: Vec<f64>,
}

impl ToneTest {
    /// A robust noise level of a profile from the residuals of its best
    /// fit (1.4826 x their median absolute value: the fit nearest the truth
    /// is the best noise estimate, and the median ignores the rows it
    /// cannot explain), over the rows below the sensor's ceiling (clipped
    /// rows fit exactly and say nothing of the noise), never below the
    /// samples' quantization.
    pub fn noise_sigma(best_residuals: &[f64], profile: &RowProfile, ceiling: f64) -> f64 {
        let mut a: Vec<f64> = best_residuals
            .iter()
            .zip(&profile.values)
            .filter(|(_, v)| **v < 0.999 * ceiling)
            .map(|(r, _)| r.abs())
            .collect();
        let quantization = (1.0f64 / 12.0).sqrt();
        if a.is_empty() {
            return quantization;
        }
        let mid = a.len() / 2;
        a.select_nth_unstable_by(mid, f64::total_cmp);
        (1.4826 * a[mid]).max(quantization)
    }

    /// A misfit in noise units where no row counts for more than
    /// `cap^2`: one odd row (a radiation hit, a noisy edge row) cannot
    /// decide between two lamps.
    pub fn robust_chi2(residuals: &[f64], sigma: f64, cap: f64) -> f64 {
        residuals.iter().map(|r| (r / sigma).powi(2).min(cap * cap)).sum()
    }
}

struct Hypothesis<'a> {
    wave: Waveform<'a>,
    sigma: f64,
    prior: [(f64, f64); 2],
}

impl lm::Problem for Hypothesis<'_> {
    fn residual_count(&self) -> usize {
        self.wave.profile.rows.len() + 2
    }
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let n = self.wave.profile.rows.len();
        self.wave.scaled_residuals(p, 1.0 / self.sigma, out.as_mut_slice());
        out[n] = (p[2] - self.prior[0].0) / self.prior[0].1;
        out[n + 1] = (p[3] - self.prior[1].0) / self.prior[1].1;
    }
    fn jacobian(&self, p: &DVector<f64>, out: &mut DMatrix<f64>) {
        let n = self.wave.profile.rows.len();
        self.wave.scaled_jacobian(p, 1.0 / self.sigma, out);
        out.rows_mut(n, 2).fill(0.0);
        out[(n, 2)] = 1.0 / self.prior[0].1;
        out[(n + 1, 3)] = 1.0 / self.prior[1].1;
    }
}

/// Tests the hypothesis that a profile is a lamp of period `period_rows`
/// (+- `period_tolerance`, rows) and duty `duty` (+- `duty_tolerance`):
/// the waveform is refitted with those as priors, from a fine grid of
/// phases.
/// Comparing the costs of several lamps' tests reads a lamp even where the
/// free features are ambiguous: a single on- or off-run of a long period, or
/// a saturated lamp whose edges leave the duty uncertain.
pub fn test_tone(
    profile: &RowProfile,
    cfg: &StripeConfig,
    free: &StripeFeatures,
    period_rows: f64,
    period_tolerance: f64,
    duty: f64,
    duty_tolerance: f64,
) -> ToneTest {
    let n = profile.rows.len();
    // The priors are weighed against the data at the free fit's noise
    // level; the costs are returned in sample units.
    let sigma = free.rms.max((1.0f64 / 12.0).sqrt());
    // Starts on a fine phase grid, ranked by the cheap linear fit of the
    // levels; the best few are refined.
    let mut grid = PhaseGrid::new(profile, cfg, period_rows);
    let phases = grid.phases;
    grid.set_duty(period_rows, duty, cfg.exposure_rows);
    let mut starts: Vec<(f64, f64, f64, f64)> = (0..phases)
        .filter_map(|pi| {
            let phase = period_rows * f64::from(pi) / f64::from(phases);
            let (off, amp, cost) = grid.levels(pi, profile, cfg);
            (amp > 0.0).then_some((cost, off, amp, phase))
        })
        .collect();
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let wave = Waveform {
        comb_pitch: free.comb.pitch_rows,
        ..Waveform::new(profile, cfg)
    };
    let shaped = wave.envelope.fitted;
    let h = Hypothesis {
        wave,
        sigma,
        prior: [
            (period_rows, period_tolerance.max(1e-6)),
            (duty, duty_tolerance.max(1e-6)),
        ],
    };
    let (mut best, mut best_prior, mut best_residuals) = (f64::INFINITY, 0.0, Vec::new());
    for &(_, off, amp, phase) in starts.iter().take(3) {
        // The lamp's envelope is fitted with its tone, as in the free fit.
        let mut start = vec![off, amp, period_rows, duty, phase];
        if shaped {
            start.extend(free.envelope);
            if wave.comb_pitch > 0.0 {
                start.extend(free.comb.terms);
            }
        }
        let s = lm::solve(
            &h,
            DVector::from_vec(start),
            lm::Options {
                max_iterations: 40,
                relative_tolerance: 1e-8,
            },
        );
        let prior = s.residuals.rows(n, 2).norm_squared();
        let data = (s.cost - prior) * sigma * sigma;
        if data + prior * sigma * sigma < best + best_prior * sigma * sigma {
            best = data;
            best_prior = prior;
            best_residuals = s.residuals.rows(0, n).iter().map(|r| r * sigma).collect();
        }
    }
    ToneTest {
        tone_cost: best,
        prior_chi2: best_prior,
        tone_residuals: best_residuals,
    }
}

/// Row residuals (sample units) of a region's free waveform: the reference
/// every [`test_tone`] of that region is compared with.
pub fn free_residuals(profile: &RowProfile, cfg: &StripeConfig, free: &StripeFeatures) -> Vec<f64> {
    let envelope = Envelope::of(profile, cfg);
    profile
        .rows
        .iter()
        .zip(&profile.values)
        .map(|(&r, &v)| {
            let g = on_fraction(r, free.period_rows, free.duty, free.phase_rows, cfg.exposure_rows);
            let w = envelope.at(r, free.envelope).0 * free.comb.factor(r);
            (free.off_level + (free.on_level - free.off_level) * w * g).min(cfg.ceiling) - v
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synth(period: f64, duty: f64, phase: f64, e: f64, rows: usize, ceiling: f64, amp: f64) -> RowProfile {
        let rows_v: Vec<f64> = (0..rows).map(|r| 100.0 + r as f64).collect();
        let values = rows_v
            .iter()
            .map(|&r| (10.0 + amp * on_fraction(r, period, duty, phase, e)).min(ceiling))
            .collect();
        RowProfile {
            rows: rows_v,
            values,
            chips: false,
        }
    }

    fn cfg(ceiling: f64) -> StripeConfig {
        StripeConfig {
            exposure_rows: 1.08,
            min_period_rows: 3.0,
            max_period_rows: 108.0,
            ceiling,
        }
    }

    /// The row profile of an LED array's disk of radius `radius` px: 7
    /// chips across, each 45 % of the pitch, on a cover at 8 % (a
    /// simulator's array), its grid turned by `yaw`; each row the mean
    /// over its chord, 4 x 4 samples a pixel, then blurred along the
    /// rows as a lens 1.2 px out of focus blurs it.
    fn led_array_rows(radius: f64, yaw: f64) -> Vec<(f64, f64)> {
        let pitch = 2.0 * radius / 7.0;
        let half_chip = 0.5 * 0.45 * pitch;
        let (s, c) = yaw.sin_cos();
        let lit = |x: f64, y: f64| {
            if x.hypot(y) > radius {
                return None;
            }
            let (u, v) = (c * x + s * y, -s * x + c * y);
            let (nu, nv) = ((u / pitch).round() * pitch, (v / pitch).round() * pitch);
            let chip = (u - nu).abs() <= half_chip
                && (v - nv).abs() <= half_chip
                && nu.hypot(nv) <= radius - half_chip * std::f64::consts::SQRT_2;
            Some(if chip { 1.0 } else { 0.08 })
        };
        let r = radius.ceil() as i32;
        let rows: Vec<(f64, f64)> = (-r..=r)
            .filter_map(|row| {
                let (mut sum, mut n) = (0.0, 0u32);
                for col in -r..=r {
                    for k in 0..16 {
                        let (x, y) = (
                            f64::from(col) + (f64::from(k % 4) + 0.5) / 4.0 - 0.5,
                            f64::from(row) + (f64::from(k / 4) + 0.5) / 4.0 - 0.5,
                        );
                        if let Some(v) = lit(x, y) {
                            sum += v;
                            n += 1;
                        }
                    }
                }
                (n >= 64).then(|| (f64::from(row), sum / f64::from(n)))
            })
            .collect();
        // The lens's defocus, 1.2 px: along the rows, on the rows' means.
        let kernel: Vec<f64> = (-4..=4)
            .map(|d: i32| (-0.5 * (f64::from(d) / 1.2).powi(2)).exp())
            .collect();
        (0..rows.len())
            .map(|i| {
                let (mut sum, mut w) = (0.0, 0.0);
                for (k, &kw) in kernel.iter().enumerate() {
                    if let Some(&(_, g)) = (i + k).checked_sub(4).and_then(|j| rows.get(j)) {
                        sum += kw * g;
                        w += kw;
                    }
                }
                (rows[i].0, sum / w)
            })
            .collect()
    }

    #[test]
    fn an_led_arrays_rows_of_chips_widen_the_sigmas_to_cover_the_tone() {
        // An LED array's rows of chips and gaps multiply its light by a
        // ripple the smooth envelope cannot follow; where it beats with
        // the stripes, the period and duty move by more than the residuals
        // alone suggest. Arrays 24 to 34 px in radius, 3 to 5 periods tall.
        let (mut within, mut total) = (0, 0);
        for (i, period) in [13.3, 14.7, 15.9, 17.2].into_iter().enumerate() {
            for radius in [24.0, 29.0, 34.0] {
                for k in 0..6 {
                    let yaw = 0.29 * (k + 3 * i) as f64;
                    let phase = 0.37 * k as f64 * period;
                    let (rows, values): (Vec<f64>, Vec<f64>) = led_array_rows(radius, yaw)
                        .into_iter()
                        .map(|(r, g)| {
                            (
                                r + 500.0,
                                10.0 + 3000.0 * g * on_fraction(r + 500.0, period, 0.55, phase, 1.08),
                            )
                        })
                        .unzip();
                    // A grid square to the rows may leave no waveform to
                    // read: that lamp is unknown, not wrong.
                    let Ok(f) = fit_stripes(
                        &RowProfile {
                            rows,
                            values,
                            chips: true,
                        },
                        &cfg(65535.0),
                    ) else {
                        continue;
                    };
                    total += 1;
                    let z = ((f.period_rows - period) / f.period_sigma_rows)
                        .abs()
                        .max((f.duty - 0.55).abs() / f.duty_sigma);
                    if z <= 3.0 {
                        within += 1;
                    }
                }
            }
        }
        eprintln!("{within} of {total}");
        // Without the jackknife, 62 of 66; with it, 64.
        assert!(
            total >= 60 && within * 100 >= total * 95,
            "{within} of {total} within 3 sigma"
        );
    }

    #[test]
    fn an_led_array_square_to_the_rows_is_read_through_its_comb() {
        // A grid within a few degrees of the rows: its rows of chips and
        // gaps run along the image rows, a comb on the lamp's light that
        // the smooth envelope cannot follow.
        let (mut read, mut within, mut total) = ([0; 2], [0; 2], 0);
        for period in [13.3, 14.7, 15.9, 17.2] {
            for radius in [24.0, 29.0, 34.0] {
                for k in 0..5 {
                    let yaw =
                        (-2.0 + f64::from(k)).to_radians() + if k % 2 == 0 { 0.0 } else { std::f64::consts::FRAC_PI_2 };
                    let phase = 0.37 * f64::from(k) * period;
                    let (rows, values): (Vec<f64>, Vec<f64>) = led_array_rows(radius, yaw)
                        .into_iter()
                        .map(|(r, g)| {
                            (
                                r + 500.0,
                                10.0 + 3000.0 * g * on_fraction(r + 500.0, period, 0.55, phase, 1.08),
                            )
                        })
                        .unzip();
                    total += 1;
                    for (i, chips) in [false, true].into_iter().enumerate() {
                        let profile = RowProfile {
                            rows: rows.clone(),
                            values: values.clone(),
                            chips,
                        };
                        let Ok(f) = fit_stripes(&profile, &cfg(65535.0)) else {
                            continue;
                        };
                        read[i] += 1;
                        let z = ((f.period_rows - period) / f.period_sigma_rows)
                            .abs()
                            .max((f.duty - 0.55).abs() / f.duty_sigma);
                        if chips {
                            eprintln!(
                                "P {period} r {radius} k {k}: zp {:.1} ({:.3} +- {:.3}) zd {:.1} ({:.4} +- {:.4}) comb {:.2} {:?}",
                                (f.period_rows - period) / f.period_sigma_rows,
                                f.period_rows - period,
                                f.period_sigma_rows,
                                (f.duty - 0.55) / f.duty_sigma,
                                f.duty - 0.55,
                                f.duty_sigma,
                                f.comb.pitch_rows,
                                f.comb.terms.map(|t| (t * 100.0).round() / 100.0)
                            );
                        }
                        if z <= 3.0 {
                            within[i] += 1;
                        }
                    }
                }
            }
        }
        eprintln!("of {total}: read {read:?}, within 3 sigma {within:?}");
        assert!(
            read[1] > read[0] && within[1] * 100 >= read[1] * 95,
            "of {total}: read {read:?}, within 3 sigma {within:?}"
        );
    }

    #[test]
    fn batched_periodogram_matches_a_sum_of_phasors() {
        // Rows with gaps (the recurrence restarts there), and frequencies
        // whose third harmonic or second is above half a cycle per row.
        let rows: Vec<f64> = (0..70)
            .filter(|r| r % 23 != 5)
            .map(f64::from)
            .map(|r| r + 300.0)
            .collect();
        let centred: Vec<f64> = rows.iter().map(|r| (r * 0.37).sin() * 40.0 + (r * 1.3).cos()).collect();
        let f = [0.02, 0.17, 0.26, 0.49];
        let power = harmonic_power(&rows, &centred, f);
        for (k, &fk) in f.iter().enumerate() {
            let mut expected = 0.0;
            for h in 1..=3 {
                let fh = fk * f64::from(h);
                if fh > 0.5 {
                    continue;
                }
                let (re, im) = rows.iter().zip(&centred).fold((0.0, 0.0), |(re, im), (&r, &v)| {
                    let (s, c) = (std::f64::consts::TAU * fh * r).sin_cos();
                    (re + v * c, im + v * s)
                });
                expected += re * re + im * im;
            }
            assert!(
                (power[k] - expected).abs() <= 1e-9 * expected.max(1.0),
                "{fk}: {} vs {expected}",
                power[k]
            );
        }
    }

    proptest::proptest! {
        /// The analytic Jacobian the fits use is the residuals' derivative:
        /// it matches central differences at every row whose exposure's
        /// ends are clear of the waveform's edges (where the model is
        /// linear within the differences' step), clipped rows included.
        #[test]
        fn the_waveform_jacobian_matches_central_differences(
            period in 2.5f64..60.0,
            duty in 0.1f64..0.9,
            phase in 0.0f64..60.0,
            exposure in 0.2f64..8.0,
            off in 0.0f64..60.0,
            amp in 20.0f64..400.0,
            ceiling in proptest::prop_oneof![proptest::strategy::Just(f64::INFINITY), 150.0f64..255.0],
        ) {
            let profile = synth(period, duty, phase, exposure, 120, ceiling, amp);
            let cfg = StripeConfig { exposure_rows: exposure, ..cfg(ceiling) };
            let wave = Waveform::new(&profile, &cfg);
            // Evaluated off the truth, so that the residuals are not zero.
            let p = DVector::from_vec(vec![off, amp * 0.9, period * 1.01, duty * 0.97, phase + 0.3]);
            let mut analytic = DMatrix::zeros(120, 5);
            lm::Problem::jacobian(&wave, &p, &mut analytic);
            let (mut plus, mut minus) = (DVector::zeros(120), DVector::zeros(120));
            // A step large enough that the rounding of W(b) - W(a) (a
            // difference of two large numbers when the exposure is short)
            // stays well below the tolerance, small enough to stay on
            // one linear piece of W away from edges.
            let h = 1e-5;
            let mut compared = 0;
            for k in 0..5 {
                let (mut q, mut r) = (p.clone(), p.clone());
                q[k] += h;
                r[k] -= h;
                lm::Problem::residuals(&wave, &q, &mut plus);
                lm::Problem::residuals(&wave, &r, &mut minus);
                for (i, &row) in profile.rows.iter().enumerate() {
                    let (pp, dd, ph) = (p[2], p[3], p[4]);
                    let near_edge = [(row - ph) / pp, (row + exposure - ph) / pp].iter().any(|&y| {
                        let t = y - y.floor();
                        t.min(1.0 - t) < 2e-3 || (t - dd).abs() < 2e-3
                    });
                    // The ceiling's kink moves with the model, by up to the
                    // derivative times the step: a row clipped on one side
                    // of the step and not on the other has no central
                    // difference to compare with.
                    let clipped =
                        |x: &DVector<f64>| x[0] + x[1] * on_fraction(row, x[2], x[3], x[4], exposure) >= ceiling;
                    if near_edge || clipped(&q) != clipped(&p) || clipped(&r) != clipped(&p) {
                        continue;
                    }
                    let numeric = (plus[i] - minus[i]) / (2.0 * h);
                    let tol = 1e-4 * (1.0 + numeric.abs());
                    proptest::prop_assert!(
                        (analytic[(i, k)] - numeric).abs() < tol,
                        "row {row}, parameter {k}: analytic {}, numeric {numeric}",
                        analytic[(i, k)]
                    );
                    compared += 1;
                }
            }
            proptest::prop_assert!(compared > 300, "only {compared} entries compared");
        }
    }

    #[test]
    fn on_fraction_by_hand() {
        // Period 10, duty 0.3, phase 0: on during [0, 3) of each period.
        assert_eq!(on_fraction(0.0, 10.0, 0.3, 0.0, 2.0), 1.0);
        assert!((on_fraction(2.0, 10.0, 0.3, 0.0, 2.0) - 0.5).abs() < 1e-12);
        assert_eq!(on_fraction(5.0, 10.0, 0.3, 0.0, 2.0), 0.0);
        // An exposure of a whole period sees the duty.
        assert!((on_fraction(1.7, 10.0, 0.3, 0.0, 10.0) - 0.3).abs() < 1e-12);
        assert_eq!(on_fraction(12.5, 10.0, 0.3, 0.0, 0.0), 1.0);
    }

    #[test]
    fn recovers_period_and_duty_exactly_from_clean_profiles() {
        for (period, duty, rows) in [
            (27.03, 0.5, 63),
            (18.02, 0.35, 63),
            (12.01, 0.65, 63),
            (4.2, 0.3, 63),
            (54.0, 0.7, 120),
        ] {
            let p = synth(period, duty, 3.3, 1.08, rows, 1e9, 200.0);
            let f = fit_stripes(&p, &cfg(1e9)).unwrap();
            assert!((f.period_rows - period).abs() < 1e-3 * period, "{period}: {f:?}");
            assert!((f.duty - duty).abs() < 1e-3, "{duty}: {f:?}");
        }
    }

    #[test]
    fn saturated_lamps_keep_their_duty() {
        // A lamp at 1.3x the ceiling: the clipped model finds the duty.
        let p = synth(12.37, 0.35, 1.0, 1.08, 63, 255.0, 1.3 * 245.0);
        let f = fit_stripes(&p, &cfg(255.0)).unwrap();
        assert!(
            (f.duty - 0.35).abs() < 2e-3 && (f.period_rows - 12.37).abs() < 0.01,
            "{f:?}"
        );
    }

    #[test]
    fn a_single_on_run_does_not_fix_the_period() {
        // 63 rows of a 54-row period at duty 0.7: one on-run between two
        // partial off-runs; any longer period fits as well.
        let p = synth(54.0, 0.7, 3.3, 1.08, 63, 1e9, 200.0);
        let f = fit_stripes(&p, &cfg(1e9)).unwrap();
        assert!(f.period_sigma_rows > 1.0, "{f:?}");
    }

    #[test]
    fn a_steady_light_has_no_stripes() {
        let mut rng = 12345u64;
        let values = (0..60)
            .map(|_| {
                rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                200.0 + ((rng >> 33) as f64 / 2f64.powi(31) - 0.5) * 4.0
            })
            .collect();
        let p = RowProfile {
            rows: (0..60).map(f64::from).collect(),
            values,
            chips: false,
        };
        assert!(matches!(
            fit_stripes(&p, &cfg(255.0)),
            Err(StripeError::NoStripes { .. })
        ));
    }
}
