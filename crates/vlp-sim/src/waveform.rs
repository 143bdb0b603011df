//! Lamp waveforms and their exact integral over a row's exposure window.

use std::sync::Arc;

/// The light a lamp emits over time, relative to fully on (1.0).
#[derive(Debug, Clone, PartialEq)]
pub enum Waveform {
    /// Always on (a plain lamp).
    Steady,
    /// The contract's tone: `1` while `frac(frequency * (t - phase)) < duty`,
    /// else `off_level`.
    Tone {
        /// Hertz.
        frequency_hz: f64,
        /// Fraction of the period the lamp is on.
        duty: f64,
        /// Seconds; the start of an "on" interval.
        phase_s: f64,
        /// Level while off.
        off_level: f64,
    },
    /// Any on/off pattern repeated with a period: what a lamp's timer
    /// really drives (its edge schedule), including coded frames.
    Periodic {
        /// Seconds per repetition.
        period_s: f64,
        /// Seconds; the start of a repetition.
        phase_s: f64,
        /// The stretches of a repetition during which the lamp is on,
        /// `(start, end)` seconds from its start, in order, within
        /// `[0, period_s]`.
        on_s: Arc<[(f64, f64)]>,
        /// Level while off.
        off_level: f64,
    },
}

impl Waveform {
    /// Mean level over `[t_start, t_start + duration]`, integrated exactly
    /// (the square wave is not sampled). `duration` must be > 0.
    pub fn mean_over(&self, t_start: f64, duration: f64) -> f64 {
        match *self {
            Waveform::Steady => 1.0,
            Waveform::Tone {
                frequency_hz,
                duty,
                phase_s,
                off_level,
            } => {
                let on = on_fraction(frequency_hz, duty, phase_s, t_start, duration);
                off_level + (1.0 - off_level) * on
            }
            Waveform::Periodic {
                period_s,
                phase_s,
                ref on_s,
                off_level,
            } => {
                let on = periodic_on_fraction(period_s, phase_s, on_s, t_start, duration);
                off_level + (1.0 - off_level) * on
            }
        }
    }
}

/// Fraction of `[t0, t0 + duration]` during which a periodic pattern is
/// on (integrated exactly, like [`on_fraction`]).
pub fn periodic_on_fraction(period: f64, phase: f64, on: &[(f64, f64)], t0: f64, duration: f64) -> f64 {
    if period <= 0.0 {
        return 0.0;
    }
    let per_period: f64 = on.iter().map(|(a, b)| (b - a).max(0.0)).sum();
    // On-time from the phase up to time t.
    let cumulative = |t: f64| {
        let x = (t - phase) / period;
        let whole = x.floor();
        let r = (x - whole) * period;
        whole * per_period + on.iter().map(|&(a, b)| (r.min(b) - a).max(0.0)).sum::<f64>()
    };
    if duration <= 0.0 {
        let r = (t0 - phase).rem_euclid(period);
        return if on.iter().any(|&(a, b)| r >= a && r < b) {
            1.0
        } else {
            0.0
        };
    }
    ((cumulative(t0 + duration) - cumulative(t0)) / duration).clamp(0.0, 1.0)
}

/// Fraction of `[t0, t0 + duration]` during which the square wave of
/// `frequency` and `duty` (on at the start of each period after `phase`) is on.
pub fn on_fraction(frequency: f64, duty: f64, phase: f64, t0: f64, duration: f64) -> f64 {
    // Time in periods since the phase: the on-time up to x periods is
    // floor(x) * duty + min(frac(x), duty).
    let cumulative = |x: f64| {
        let whole = x.floor();
        whole * duty + (x - whole).min(duty)
    };
    let xa = frequency * (t0 - phase);
    let xb = frequency * (t0 + duration - phase);
    if xb <= xa {
        return if (xa - xa.floor()) < duty { 1.0 } else { 0.0 };
    }
    ((cumulative(xb) - cumulative(xa)) / (xb - xa)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sampled(f: f64, duty: f64, phase: f64, t0: f64, d: f64) -> f64 {
        let n = 200_000;
        let on = (0..n)
            .filter(|i| {
                let t = t0 + d * (f64::from(*i) + 0.5) / f64::from(n);
                (f * (t - phase)).rem_euclid(1.0) < duty
            })
            .count();
        on as f64 / f64::from(n)
    }

    #[test]
    fn exact_integral_matches_dense_sampling() {
        for &(f, duty, phase, t0, d) in &[
            (2000.0, 0.5, 0.0, 0.0, 2e-5),
            (2000.0, 0.3, 1.1e-4, 3.3e-4, 2e-5),
            (3500.0, 0.7, 0.0, 0.0123, 1e-3),
            (13000.0, 0.15, 2e-5, 1.0, 7.7e-5),
            (500.0, 0.85, 0.0, 100.0, 4e-3),
        ] {
            let exact = on_fraction(f, duty, phase, t0, d);
            let approx = sampled(f, duty, phase, t0, d);
            assert!((exact - approx).abs() < 1e-4, "{f} {duty}: {exact} vs {approx}");
        }
    }

    #[test]
    fn whole_periods_give_the_duty() {
        let f = 2500.0;
        for duty in [0.15, 0.5, 0.85] {
            let x = on_fraction(f, duty, 1.234e-4, 0.777, 7.0 / f);
            assert!((x - duty).abs() < 1e-9);
        }
    }

    #[test]
    fn a_periodic_pattern_of_one_pulse_is_the_tone() {
        for &(f, duty, phase, t0, d) in &[
            (2000.0, 0.5, 0.0, 0.0, 2e-5),
            (2000.0, 0.3, 1.1e-4, 3.3e-4, 2e-5),
            (3500.0, 0.7, 0.0, 0.0123, 1e-3),
            (13000.0, 0.15, 2e-5, 1.0, 7.7e-5),
        ] {
            let tone = on_fraction(f, duty, phase, t0, d);
            let p = periodic_on_fraction(1.0 / f, phase, &[(0.0, duty / f)], t0, d);
            assert!((tone - p).abs() < 1e-9, "{f} {duty}: {tone} vs {p}");
        }
    }

    #[test]
    fn a_periodic_pattern_integrates_exactly() {
        // Two pulses a period: on 0-1 ms and 2.5-3 ms of 4 ms.
        let on = [(0.0, 1e-3), (2.5e-3, 3e-3)];
        let n = 200_000;
        for &(t0, d) in &[(0.0, 4e-3), (0.3e-3, 0.5e-3), (2.9e-3, 1.7e-3), (-1.0, 9.1e-3)] {
            let exact = periodic_on_fraction(4e-3, 1e-4, &on, t0, d);
            let sampled = (0..n)
                .filter(|i| {
                    let t = t0 + d * (f64::from(*i) + 0.5) / f64::from(n);
                    let r = (t - 1e-4).rem_euclid(4e-3);
                    on.iter().any(|&(a, b)| r >= a && r < b)
                })
                .count() as f64
                / f64::from(n);
            assert!((exact - sampled).abs() < 1e-4, "{t0} {d}: {exact} vs {sampled}");
        }
    }

    #[test]
    fn off_level_lifts_the_dark_stripes() {
        let w = Waveform::Tone {
            frequency_hz: 1000.0,
            duty: 0.5,
            phase_s: 0.0,
            off_level: 0.2,
        };
        // Entirely inside an off half-period.
        assert!((w.mean_over(0.6e-3, 0.1e-3) - 0.2).abs() < 1e-12);
        assert!((w.mean_over(0.1e-3, 0.1e-3) - 1.0).abs() < 1e-12);
    }
}
