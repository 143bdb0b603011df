//! The feature vector of a lamp region, as the trained recogniser sees it.
//!
//! Conventions: times in microseconds, frequencies in hertz, so that the
//! features mean the same for any camera; a feature that a region does not
//! show (no complete on-run, say) is [`MISSING`], below every real value,
//! so that a tree can split on its absence.
//!
//! The features, in order ([`FEATURE_NAMES`]):
//! - the lamp's apparent size (`ln` of its outline radius in pixels): with
//!   the robot's camera height roughly known it says how high the lamp
//!   hangs, and so which lamps it can be;
//! - the tone read from the stripes' edges (the spacing of same-direction
//!   half-level crossings), which does not depend on how flat the lamp's
//!   brightness is, or the waveform fit's where the edges do not repeat;
//!   the fit's relative period uncertainty and its duty;
//! - the run lengths between half-level crossings (complete on- and
//!   off-runs: `duty / f` and `(1 - duty) / f`), and the longest run of
//!   each kind, complete or cut by the lamp's outline: for a far lamp with
//!   less than one period in view they are all there is;
//! - the stripe count, the number of crossings, the contrast, the fit's
//!   quality, whether the frame's border cuts the lamp, how long the rows
//!   span in time;
//! - the row-profile spectrum: the normalised power at each tone of the
//!   map (a phase-independent shape of the profile), in map order.

use vlp_vision::LampRegion;

/// The value of a feature a region does not show.
pub const MISSING: f64 = -1.0;

/// Names of the fixed features (the spectrum follows, one per map tone).
pub const FEATURE_NAMES: [&str; 15] = [
    "ln_radius_px",
    "tone_hz",
    "ln_period_rel_sigma",
    "duty",
    "on_run_us",
    "off_run_us",
    "longest_on_us",
    "longest_off_us",
    "stripe_count",
    "crossings",
    "contrast",
    "quality",
    "clipped",
    "span_us",
    "edge_tone",
];

/// Number of fixed features.
pub const FIXED_FEATURES: usize = FEATURE_NAMES.len();

/// Half-level crossings of a row profile.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Crossings {
    /// Mean length of the complete on-runs, rows (0 when none).
    pub on_run_rows: Option<f64>,
    /// Mean length of the complete off-runs, rows.
    pub off_run_rows: Option<f64>,
    /// Longest on-run, complete or not, rows.
    pub longest_on_rows: f64,
    /// Longest off-run, complete or not, rows.
    pub longest_off_rows: f64,
    /// Mean spacing of consecutive same-direction crossings, rows.
    pub edge_period_rows: Option<f64>,
    /// Crossings found.
    pub count: usize,
}

/// Finds where the profile crosses half-way between the fitted on and off
/// levels, the on level following the lamp's fitted envelope (a real
/// lamp's edges are dimmer than its middle: a level fixed for the whole
/// lamp is crossed late near its rim, which shortens the edges' spacing).
/// Row `r` integrates `[r, r + E]`, so a rising edge at row time `t` is
/// crossed at `t - E / 2` and a falling one likewise: run lengths between
/// crossings are not biased by the exposure.
pub fn crossings(region: &LampRegion) -> Crossings {
    let p = &region.profile;
    let s = &region.stripes;
    let ceiling = region.stripe_config.ceiling;
    let envelope = vlp_vision::Envelope::of(p, &region.stripe_config);
    let half_level = |r: f64| {
        let on =
            (s.off_level + (s.on_level - s.off_level) * envelope.level(r, s.envelope) * s.comb.factor(r)).min(ceiling);
        s.off_level + 0.5 * (on - s.off_level)
    };
    let mut out = Crossings::default();
    // (position, rising) of each crossing, and the segment it is in.
    let mut cross: Vec<(f64, bool, usize)> = Vec::new();
    let mut segment = 0usize;
    // Start of the current run and its kind (above the threshold or not).
    let n = p.rows.len().min(p.values.len());
    if n == 0 {
        return out;
    }
    let mut run_start = p.rows[0];
    let mut run_complete_start = false;
    let mut above = p.values[0] > half_level(p.rows[0]);
    let mut on_runs = (0.0, 0usize);
    let mut off_runs = (0.0, 0usize);
    let mut close_run = |start: f64, end: f64, complete: bool, above: bool, out: &mut Crossings| {
        let len = end - start;
        if above {
            out.longest_on_rows = out.longest_on_rows.max(len);
            if complete {
                on_runs.0 += len;
                on_runs.1 += 1;
            }
        } else {
            out.longest_off_rows = out.longest_off_rows.max(len);
            if complete {
                off_runs.0 += len;
                off_runs.1 += 1;
            }
        }
    };
    for i in 1..n {
        let (r0, r1) = (p.rows[i - 1], p.rows[i]);
        let (v0, v1) = (p.values[i - 1], p.values[i]);
        if r1 - r0 > 1.5 {
            // A gap: the run is cut here and the next one starts cut.
            close_run(run_start, r0 + 1.0, false, above, &mut out);
            segment += 1;
            run_start = r1;
            run_complete_start = false;
            above = v1 > half_level(r1);
            continue;
        }
        let (t0, t1) = (half_level(r0), half_level(r1));
        let now_above = v1 > t1;
        if now_above != above {
            // Where the profile meets the (linearly varying) half level.
            let x = if t0 == t1 {
                r0 + (t0 - v0) / (v1 - v0) * (r1 - r0)
            } else {
                r0 + (t0 - v0) / ((v1 - t1) - (v0 - t0)) * (r1 - r0)
            };
            close_run(run_start, x, run_complete_start, above, &mut out);
            cross.push((x, now_above, segment));
            run_start = x;
            run_complete_start = true;
            above = now_above;
        }
    }
    close_run(run_start, p.rows[n - 1] + 1.0, false, above, &mut out);
    let (mut sum, mut k) = (0.0, 0usize);
    for w in cross.windows(3) {
        if w[0].1 == w[2].1 && w[0].2 == w[2].2 {
            sum += w[2].0 - w[0].0;
            k += 1;
        }
    }
    out.edge_period_rows = (k > 0).then(|| sum / k as f64);
    out.on_run_rows = (on_runs.1 > 0).then(|| on_runs.0 / on_runs.1 as f64);
    out.off_run_rows = (off_runs.1 > 0).then(|| off_runs.0 / off_runs.1 as f64);
    out.count = cross.len();
    out
}

/// The tone a region shows, hertz: from its edges where they repeat, else
/// from the waveform fit; and whether it came from the edges.
pub fn tone_hz(region: &LampRegion, crossings: &Crossings, line_time_s: f64) -> (f64, bool) {
    match crossings.edge_period_rows {
        Some(p) if p > 0.0 => (1.0 / (p * line_time_s), true),
        _ => (region.stripes.frequency_hz(line_time_s), false),
    }
}

/// Writes the feature vector of `region` into `out` (cleared first):
/// [`FIXED_FEATURES`] values, then the spectrum at each of `tones_hz`.
pub fn features_into(
    region: &LampRegion,
    line_time_s: f64,
    tones_hz: impl IntoIterator<Item = f64>,
    out: &mut Vec<f64>,
) {
    out.clear();
    let s = &region.stripes;
    let c = crossings(region);
    let us = line_time_s * 1e6;
    let (tone, from_edges) = tone_hz(region, &c, line_time_s);
    let rel_sigma = (s.period_sigma_rows / s.period_rows).max(1e-6);
    out.extend_from_slice(&[
        region.radius_px.max(1e-3).ln(),
        if tone.is_finite() { tone } else { MISSING },
        if rel_sigma.is_finite() { rel_sigma.ln() } else { MISSING },
        s.duty,
        c.on_run_rows.map_or(MISSING, |r| r * us),
        c.off_run_rows.map_or(MISSING, |r| r * us),
        c.longest_on_rows * us,
        c.longest_off_rows * us,
        s.stripe_count,
        c.count as f64,
        s.contrast,
        s.quality,
        if region.clipped { 1.0 } else { 0.0 },
        s.rows as f64 * us,
        if from_edges { 1.0 } else { 0.0 },
    ]);
    spectrum_into(region, line_time_s, tones_hz, out);
    for v in out.iter_mut() {
        if !v.is_finite() {
            *v = MISSING;
        }
    }
}

/// Appends the profile's normalised power at each tone: `2 |sum (v - mean)
/// e^(-2 pi i f t)|^2 / (n sum (v - mean)^2)`, about 0..=1 (1 for a pure
/// sinusoid at `f` over whole periods, 0.81 for a square wave of duty 0.5).
fn spectrum_into(region: &LampRegion, line_time_s: f64, tones_hz: impl IntoIterator<Item = f64>, out: &mut Vec<f64>) {
    let p = &region.profile;
    let n = p.rows.len().min(p.values.len());
    let mean = if n > 0 {
        p.values[..n].iter().sum::<f64>() / n as f64
    } else {
        0.0
    };
    let energy: f64 = p.values[..n].iter().map(|v| (v - mean).powi(2)).sum();
    for f in tones_hz {
        if n == 0 || energy <= 0.0 {
            out.push(0.0);
            continue;
        }
        let w = std::f64::consts::TAU * f * line_time_s;
        let (mut re, mut im) = (0.0, 0.0);
        for (r, v) in p.rows[..n].iter().zip(&p.values[..n]) {
            let (sn, cs) = (w * r).sin_cos();
            re += (v - mean) * cs;
            im -= (v - mean) * sn;
        }
        out.push(2.0 * (re * re + im * im) / (n as f64 * energy));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use vlp_vision::{RowProfile, StripeConfig, StripeFeatures};

    fn region(values: Vec<f64>) -> LampRegion {
        let rows = (0..values.len()).map(|r| r as f64 + 100.0).collect();
        LampRegion {
            centre_px: Vector2::zeros(),
            ray: Vector2::zeros(),
            centre_sigma_px: 0.1,
            radius_px: 20.0,
            outline: vlp_vision::Outline::Circle,
            outline_rms_px: 0.1,
            edge_points: 40,
            bbox: [0, 0, 1, 1],
            clipped: false,
            stripes: StripeFeatures {
                period_rows: 10.0,
                period_sigma_rows: 0.1,
                duty: 0.4,
                duty_sigma: 0.01,
                phase_rows: 0.0,
                on_level: 200.0,
                off_level: 0.0,
                contrast: 1.0,
                stripe_count: 3.0,
                rows: 30,
                rms: 1.0,
                quality: 0.99,
                envelope: [0.0; vlp_vision::stripes::ENVELOPE_TERMS],
                comb: vlp_vision::Comb::NONE,
            },
            profile: RowProfile {
                rows,
                values,
                chips: false,
            },
            stripe_config: StripeConfig {
                exposure_rows: 1.0,
                min_period_rows: 4.0,
                max_period_rows: 100.0,
                ceiling: 255.0,
            },
        }
    }

    #[test]
    fn runs_and_edge_period_of_a_square_wave() {
        // On for 4 rows, off for 6, from row 2: period 10.
        let values: Vec<f64> = (0..32).map(|r| if (r + 8) % 10 < 4 { 200.0 } else { 0.0 }).collect();
        let c = crossings(&region(values));
        assert!((c.edge_period_rows.unwrap() - 10.0).abs() < 1e-9, "{c:?}");
        assert!((c.on_run_rows.unwrap() - 4.0).abs() < 1e-9, "{c:?}");
        assert!((c.off_run_rows.unwrap() - 6.0).abs() < 1e-9, "{c:?}");
        assert_eq!(c.count, 6);
    }

    #[test]
    fn a_single_run_has_no_complete_runs() {
        let values: Vec<f64> = (0..20).map(|r| if r < 12 { 200.0 } else { 0.0 }).collect();
        let c = crossings(&region(values));
        assert_eq!(c.on_run_rows, None);
        assert_eq!(c.edge_period_rows, None);
        assert!((c.longest_on_rows - 11.5).abs() < 1e-9, "{c:?}");
    }

    #[test]
    fn features_are_finite_and_the_spectrum_peaks_at_the_tone() {
        let lt = 1e-5;
        // 10-row period = 10 kHz at 10 us per row.
        let values: Vec<f64> = (0..40).map(|r| if r % 10 < 5 { 200.0 } else { 0.0 }).collect();
        let mut f = Vec::new();
        features_into(&region(values), lt, [5000.0, 10_000.0, 12_000.0], &mut f);
        assert_eq!(f.len(), FIXED_FEATURES + 3);
        assert!(f.iter().all(|v| v.is_finite()));
        assert!((f[1] - 10_000.0).abs() < 1.0, "{}", f[1]);
        let spec = &f[FIXED_FEATURES..];
        assert!(
            spec[1] > 0.5 && spec[1] > 3.0 * spec[0] && spec[1] > 3.0 * spec[2],
            "{spec:?}"
        );
    }
}
