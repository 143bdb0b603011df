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
//! The fit starts from a harmonic periodogram and a grid over duty and
//! phase, and refines all five parameters by Levenberg-Marquardt.

use nalgebra::DVector;
use vlp_geom::lm;

/// One lamp's row profile: the mean of its interior pixels, row by row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RowProfile {
    /// Row index of each sample (increasing; may have gaps).
    pub rows: Vec<f64>,
    /// Mean level of each row (sample units).
    pub values: Vec<f64>,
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
}

impl StripeFeatures {
    /// The tone frequency, hertz, for a camera of this line time.
    pub fn frequency_hz(&self, line_time_s: f64) -> f64 {
        1.0 / (self.period_rows * line_time_s)
    }

    /// Standard deviation of the frequency, hertz.
    pub fn frequency_sigma_hz(&self, line_time_s: f64) -> f64 {
        self.frequency_hz(line_time_s) * self.period_sigma_rows / self.period_rows
    }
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
    let f = y.floor();
    f * d + (y - f).min(d)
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

struct Waveform<'a> {
    profile: &'a RowProfile,
    cfg: &'a StripeConfig,
    /// The amplitude, when held fixed (then the parameters are
    /// (off, period, duty, phase)).
    amplitude: Option<f64>,
}

impl Waveform<'_> {
    /// (off, amplitude, period, duty, phase) of a parameter vector.
    fn unpack(&self, p: &DVector<f64>) -> (f64, f64, f64, f64, f64) {
        match self.amplitude {
            Some(a) => (p[0], a, p[1], p[2], p[3]),
            None => (p[0], p[1], p[2], p[3], p[4]),
        }
    }
}

impl lm::Problem for Waveform<'_> {
    fn residual_count(&self) -> usize {
        self.profile.rows.len()
    }
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let (off, amp, period, duty, phase) = self.unpack(p);
        let duty = duty.clamp(0.0, 1.0);
        for (i, (&r, &v)) in self.profile.rows.iter().zip(&self.profile.values).enumerate() {
            let m = (off + amp * on_fraction(r, period.max(1.0), duty, phase, self.cfg.exposure_rows))
                .min(self.cfg.ceiling);
            out[i] = m - v;
        }
    }
}

/// Harmonic periodogram: power at `f`, `2f` and `3f` (cycles per row).
fn harmonic_power(profile: &RowProfile, mean: f64, f: f64) -> f64 {
    let mut total = 0.0;
    for h in 1..=3 {
        let fh = f * f64::from(h);
        if fh > 0.5 {
            break;
        }
        let w = std::f64::consts::TAU * fh;
        let (mut re, mut im) = (0.0, 0.0);
        for (&r, &v) in profile.rows.iter().zip(&profile.values) {
            let (s, c) = (w * r).sin_cos();
            re += (v - mean) * c;
            im += (v - mean) * s;
        }
        total += re * re + im * im;
    }
    total
}

/// Best (off, amplitude) for a fixed waveform, by linear least squares
/// over the rows below the ceiling, and the cost of the clipped model.
fn linear_levels(profile: &RowProfile, cfg: &StripeConfig, period: f64, duty: f64, phase: f64) -> (f64, f64, f64) {
    let (mut n, mut sg, mut sgg, mut sv, mut sgv) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (&r, &v) in profile.rows.iter().zip(&profile.values) {
        if v >= cfg.ceiling * 0.999 {
            continue;
        }
        let g = on_fraction(r, period, duty, phase, cfg.exposure_rows);
        n += 1.0;
        sg += g;
        sgg += g * g;
        sv += v;
        sgv += g * v;
    }
    let det = n * sgg - sg * sg;
    let (off, amp) = if det.abs() > 1e-9 {
        let amp = (n * sgv - sg * sv) / det;
        ((sv - amp * sg) / n, amp)
    } else {
        // Every unclipped row has the same exposure fraction: a clipped lamp
        // whose transitions were all lost; a coarse guess suffices here.
        (sv / n.max(1.0), cfg.ceiling)
    };
    let cost: f64 = profile
        .rows
        .iter()
        .zip(&profile.values)
        .map(|(&r, &v)| {
            let m = (off + amp * on_fraction(r, period, duty, phase, cfg.exposure_rows)).min(cfg.ceiling);
            (m - v) * (m - v)
        })
        .sum();
    (off, amp, cost)
}

/// Fits the on-off waveform to a row profile.
pub fn fit_stripes(profile: &RowProfile, cfg: &StripeConfig) -> Result<StripeFeatures, StripeError> {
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
    // Periodogram over the allowed band; a period longer than the profile
    // is searched up to twice the span (one on-run and one off-run seen).
    let max_period = cfg.max_period_rows.min(2.0 * span).max(cfg.min_period_rows * 1.01);
    let (f_lo, f_hi) = (1.0 / max_period, 1.0 / cfg.min_period_rows);
    let step = 0.05 / span;
    let mut spectrum = Vec::new();
    let mut f = f_lo;
    while f <= f_hi {
        spectrum.push((f, harmonic_power(profile, mean, f)));
        f += step;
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

    let mut best: Option<(f64, lm::Solution)> = None;
    for &(f, _) in &peaks {
        let period = 1.0 / f;
        // Grid over duty and phase with the levels solved linearly.
        let mut start = (f64::INFINITY, 0.0, 0.0, 0.0, 0.0);
        for di in 0..=16 {
            let duty = 0.1 + 0.05 * f64::from(di);
            for pi in 0..24 {
                let phase = period * f64::from(pi) / 24.0;
                let (off, amp, cost) = linear_levels(profile, cfg, period, duty, phase);
                if amp > 0.0 && cost < start.0 {
                    start = (cost, off, amp, duty, phase);
                }
            }
        }
        if !start.0.is_finite() {
            continue;
        }
        let problem = Waveform {
            profile,
            cfg,
            amplitude: None,
        };
        let sol = lm::solve(
            &problem,
            DVector::from_vec(vec![start.1, start.2, period, start.3, start.4]),
            lm::Options {
                max_iterations: 60,
                relative_tolerance: 1e-10,
            },
        );
        if best.as_ref().is_none_or(|(c, _)| sol.cost < *c) {
            best = Some((sol.cost, sol));
        }
    }
    let Some((cost, sol)) = best else {
        return Err(StripeError::NoStripes {
            quality: 0.0,
            contrast: 0.0,
        });
    };
    let (off, amp, mut period, mut duty, phase) = (
        sol.params[0],
        sol.params[1],
        sol.params[2],
        sol.params[3],
        sol.params[4],
    );
    let quality = (1.0 - cost / sst).clamp(0.0, 1.0);
    let on = off + amp;
    let contrast = if on > 0.0 {
        ((on.min(cfg.ceiling) - off) / on.min(cfg.ceiling)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let rms = (cost / n as f64).sqrt();
    // Samples are integers: their quantization (1/12 of a unit squared) is
    // the least noise there is, so a perfect fit of a degenerate profile
    // (one on-run seen, edges all at one sub-row phase) still reports the
    // uncertainty its geometry leaves.
    let var = (cost / (n as f64 - 5.0).max(1.0)).max(1.0 / 12.0);
    let (mut period_sigma, mut duty_sigma) = sol
        .normal_inverse
        .as_ref()
        .map(|inv| ((inv[(2, 2)] * var).sqrt(), (inv[(3, 3)] * var).sqrt()))
        .unwrap_or((f64::INFINITY, f64::INFINITY));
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
        // A saturated lamp's plateau hides its true level, and the duty
        // read from its edge rows depends on that level: the brighter the
        // lamp, the shorter the on-time its edge rows imply. Profile the
        // fit over the amplitude (from the ceiling up to 5x above it) and
        // report the duty and period that every acceptable amplitude allows.
        let base = (cfg.ceiling - off).max(1e-9);
        let mut fits = Vec::new();
        for k in [1.0, 1.15, 1.3, 1.6, 2.0, 3.0, 5.0] {
            let problem = Waveform {
                profile,
                cfg,
                amplitude: Some(k * base),
            };
            fits.push(lm::solve(
                &problem,
                DVector::from_vec(vec![off, period, duty, phase]),
                lm::Options {
                    max_iterations: 60,
                    relative_tolerance: 1e-10,
                },
            ));
        }
        let best_cost = fits.iter().map(|s| s.cost).fold(cost, f64::min);
        let var = (best_cost / (n as f64 - 4.0).max(1.0)).max(1.0 / 12.0);
        let accept = best_cost + 9.0 * var;
        let ok: Vec<&lm::Solution> = fits.iter().filter(|s| s.cost <= accept).collect();
        if let Some(tightest) = ok.iter().min_by(|a, b| a.cost.total_cmp(&b.cost)) {
            let free_fit_ok = cost <= accept;
            let (d_lo, d_hi) = ok
                .iter()
                .map(|s| s.params[2])
                .chain(free_fit_ok.then_some(duty))
                .fold((f64::MAX, f64::MIN), |(lo, hi), d| (lo.min(d), hi.max(d)));
            let (p_lo, p_hi) = ok
                .iter()
                .map(|s| s.params[1])
                .chain(free_fit_ok.then_some(period))
                .fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p), hi.max(p)));
            let (ps, ds) = tightest
                .normal_inverse
                .as_ref()
                .map(|inv| ((inv[(1, 1)] * var).sqrt(), (inv[(2, 2)] * var).sqrt()))
                .unwrap_or((f64::INFINITY, f64::INFINITY));
            // A uniform spread over the range has sd = half-range / sqrt(3).
            duty = 0.5 * (d_lo + d_hi);
            period = tightest.params[1];
            duty_sigma = cap(ds, floor_d).hypot(0.5 * (d_hi - d_lo) / 3f64.sqrt());
            period_sigma = cap(ps, floor_p).hypot(0.5 * (p_hi - p_lo) / 3f64.sqrt());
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
    })
}

/// How well a lamp's nominal tone explains a profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToneTest {
    /// Misfit of the free waveform, in units of the noise (chi-square).
    pub free_chi2: f64,
    /// Misfit with the period and duty held near the lamp's, in the same
    /// units, including the penalty for leaving the lamp's tolerance.
    pub tone_chi2: f64,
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
        let mut data = DVector::zeros(n);
        self.wave.residuals(p, &mut data);
        for i in 0..n {
            out[i] = data[i] / self.sigma;
        }
        out[n] = (p[2] - self.prior[0].0) / self.prior[0].1;
        out[n + 1] = (p[3] - self.prior[1].0) / self.prior[1].1;
    }
}

/// Tests the hypothesis that a profile is a lamp of period `period_rows`
/// (+- `period_tolerance`, rows) and duty `duty` (+- `duty_tolerance`):
/// the waveform is refitted with those as priors and its misfit compared
/// with the free fit's. This reads a lamp even where the free features are
/// ambiguous: one on-run of a long period, or a saturated lamp whose edges
/// leave the duty uncertain.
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
    let sigma = free.rms.max((1.0f64 / 12.0).sqrt()) * (n as f64 / (n as f64 - 5.0).max(1.0)).sqrt();
    let free_chi2 = (free.rms / sigma).powi(2) * n as f64;
    let mut best = f64::INFINITY;
    for pi in 0..12 {
        let phase = period_rows * f64::from(pi) / 12.0;
        let (off, amp, _) = linear_levels(profile, cfg, period_rows, duty, phase);
        if !(amp > 0.0) {
            continue;
        }
        let h = Hypothesis {
            wave: Waveform {
                profile,
                cfg,
                amplitude: None,
            },
            sigma,
            prior: [
                (period_rows, period_tolerance.max(1e-6)),
                (duty, duty_tolerance.max(1e-6)),
            ],
        };
        let s = lm::solve(
            &h,
            DVector::from_vec(vec![off, amp, period_rows, duty, phase]),
            lm::Options {
                max_iterations: 40,
                relative_tolerance: 1e-8,
            },
        );
        best = best.min(s.cost);
    }
    ToneTest {
        free_chi2,
        tone_chi2: best,
    }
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
        RowProfile { rows: rows_v, values }
    }

    fn cfg(ceiling: f64) -> StripeConfig {
        StripeConfig {
            exposure_rows: 1.08,
            min_period_rows: 3.0,
            max_period_rows: 108.0,
            ceiling,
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
        };
        assert!(matches!(
            fit_stripes(&p, &cfg(255.0)),
            Err(StripeError::NoStripes { .. })
        ));
    }
}
