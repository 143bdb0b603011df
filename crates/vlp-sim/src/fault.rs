//! Lamps that fail while a recording runs: one that dies, one that dims,
//! one whose driver's tone drifts. What a plant's lamp monitoring has to
//! find from the robots' sightings, drawn so that it can be tested end to
//! end.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// How a lamp fails, from `at_s` seconds of the recording on (the frames'
/// timestamps).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LampFault {
    /// Dark from `at_s` (its driver or its LEDs gone).
    Dead {
        /// Seconds.
        at_s: f64,
    },
    /// Its light falls to `factor` of its own brightness, linearly over
    /// `over_s` seconds from `at_s` (at once when 0): LEDs ageing, a
    /// driver's current falling, a cover fouled.
    Dim {
        /// Seconds.
        at_s: f64,
        /// What is left of its brightness, 0..1.
        factor: f64,
        /// Seconds over which it falls.
        #[serde(default)]
        over_s: f64,
    },
    /// Its tone's frequency drifts by `frequency_per_s` of itself each
    /// second from `at_s` (an oscillator warming or ageing; coded lamps
    /// their chip rate), its duty by `duty_per_s`.
    Drift {
        /// Seconds.
        at_s: f64,
        /// Relative change of the frequency per second.
        frequency_per_s: f64,
        /// Change of the duty per second.
        #[serde(default)]
        duty_per_s: f64,
    },
}

/// A fault that makes no sense, with what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct FaultError(String);

impl LampFault {
    /// When it starts, seconds.
    pub fn at_s(&self) -> f64 {
        match *self {
            LampFault::Dead { at_s } | LampFault::Dim { at_s, .. } | LampFault::Drift { at_s, .. } => at_s,
        }
    }

    /// The lamp's brightness at `t_s` relative to its own.
    pub fn brightness_at(&self, t_s: f64) -> f64 {
        match *self {
            LampFault::Dead { at_s } if t_s >= at_s => 0.0,
            LampFault::Dim { at_s, factor, over_s } if t_s >= at_s => {
                let done = if over_s > 0.0 {
                    ((t_s - at_s) / over_s).min(1.0)
                } else {
                    1.0
                };
                1.0 - (1.0 - factor) * done
            }
            _ => 1.0,
        }
    }

    /// The lamp's tone at `t_s`: its own `(frequency, duty)` drifted.
    pub fn tone_at(&self, t_s: f64, frequency: f64, duty: f64) -> (f64, f64) {
        match *self {
            LampFault::Drift {
                at_s,
                frequency_per_s,
                duty_per_s,
            } if t_s > at_s => {
                let dt = t_s - at_s;
                // Held within what a lamp can show: a tone that drifts to
                // nothing or to a full duty is a dead lamp, given apart.
                (
                    frequency * (1.0 + frequency_per_s * dt).max(0.1),
                    (duty + duty_per_s * dt).clamp(0.01, 0.99),
                )
            }
            _ => (frequency, duty),
        }
    }

    /// Checks its numbers; the error names the bad one.
    pub fn check(&self) -> Result<(), FaultError> {
        let at_s = self.at_s();
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(FaultError(format!(
                "at_s: {at_s} must be a finite number of seconds >= 0"
            )));
        }
        match *self {
            LampFault::Dead { .. } => Ok(()),
            LampFault::Dim { factor, over_s, .. } => {
                if !(factor.is_finite() && (0.0..=1.0).contains(&factor)) {
                    return Err(FaultError(format!("factor: {factor} is out of range [0, 1]")));
                }
                if !(over_s.is_finite() && over_s >= 0.0) {
                    return Err(FaultError(format!("over_s: {over_s} must be a finite number >= 0")));
                }
                Ok(())
            }
            LampFault::Drift {
                frequency_per_s,
                duty_per_s,
                ..
            } => {
                for (name, v) in [("frequency_per_s", frequency_per_s), ("duty_per_s", duty_per_s)] {
                    if !(v.is_finite() && v.abs() <= 0.1) {
                        return Err(FaultError(format!(
                            "{name}: {v} is out of range [-0.1, 0.1] per second"
                        )));
                    }
                }
                Ok(())
            }
        }
    }
}

/// A fault given on the command line: `ID:dead@T`, `ID:dim=FACTOR@T`
/// (or `ID:dim=FACTOR/OVER@T`, falling over `OVER` seconds), or
/// `ID:drift=PER_S@T` (relative frequency change per second).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultArg {
    /// The lamp's id.
    pub id: u16,
    /// Its fault.
    pub fault: LampFault,
}

impl FromStr for FaultArg {
    type Err = FaultError;

    fn from_str(s: &str) -> Result<Self, FaultError> {
        let usage = || {
            FaultError(format!(
                "`{s}`: expected ID:dead@T, ID:dim=FACTOR[/OVER]@T or ID:drift=PER_S@T (seconds)"
            ))
        };
        let (id, rest) = s.split_once(':').ok_or_else(usage)?;
        let (what, at) = rest.rsplit_once('@').ok_or_else(usage)?;
        let id: u16 = id
            .trim()
            .parse()
            .map_err(|_| FaultError(format!("`{s}`: `{id}` is not a lamp id (0..=65535)")))?;
        let number = |v: &str, name: &str| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| FaultError(format!("`{s}`: {name} `{v}` is not a number")))
        };
        let at_s = number(at, "the time")?;
        let (kind, value) = match what.split_once('=') {
            Some((k, v)) => (k.trim(), Some(v)),
            None => (what.trim(), None),
        };
        let fault = match (kind, value) {
            ("dead", None) => LampFault::Dead { at_s },
            ("dim", Some(v)) => {
                let (factor, over_s) = match v.split_once('/') {
                    Some((f, o)) => (number(f, "the factor")?, number(o, "the duration")?),
                    None => (number(v, "the factor")?, 0.0),
                };
                LampFault::Dim { at_s, factor, over_s }
            }
            ("drift", Some(v)) => LampFault::Drift {
                at_s,
                frequency_per_s: number(v, "the drift")?,
                duty_per_s: 0.0,
            },
            _ => return Err(usage()),
        };
        fault.check().map_err(|e| FaultError(format!("`{s}`: {e}")))?;
        Ok(Self { id, fault })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dead_lamp_is_dark_from_its_time_on() {
        let f = LampFault::Dead { at_s: 2.0 };
        assert_eq!(f.brightness_at(1.999), 1.0);
        assert_eq!(f.brightness_at(2.0), 0.0);
        assert_eq!(f.tone_at(5.0, 1000.0, 0.5), (1000.0, 0.5));
    }

    #[test]
    fn a_lamp_dims_over_its_duration_and_stays_dim() {
        let f = LampFault::Dim {
            at_s: 10.0,
            factor: 0.5,
            over_s: 4.0,
        };
        assert_eq!(f.brightness_at(9.0), 1.0);
        assert!((f.brightness_at(12.0) - 0.75).abs() < 1e-12);
        assert!((f.brightness_at(14.0) - 0.5).abs() < 1e-12);
        assert!((f.brightness_at(100.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_drifting_tone_moves_linearly_from_its_time() {
        let f = LampFault::Drift {
            at_s: 10.0,
            frequency_per_s: 0.001,
            duty_per_s: -0.01,
        };
        assert_eq!(f.tone_at(10.0, 2000.0, 0.5), (2000.0, 0.5));
        let (freq, duty) = f.tone_at(40.0, 2000.0, 0.5);
        assert!((freq - 2060.0).abs() < 1e-9, "{freq}");
        assert!((duty - 0.2).abs() < 1e-12, "{duty}");
        assert_eq!(f.brightness_at(40.0), 1.0);
    }

    #[test]
    fn command_line_faults_parse_and_bad_ones_say_why() {
        assert_eq!(
            "104:dead@20".parse::<FaultArg>().unwrap(),
            FaultArg {
                id: 104,
                fault: LampFault::Dead { at_s: 20.0 }
            }
        );
        assert_eq!(
            "7:dim=0.5/10@3".parse::<FaultArg>().unwrap().fault,
            LampFault::Dim {
                at_s: 3.0,
                factor: 0.5,
                over_s: 10.0
            }
        );
        assert_eq!(
            "7:drift=0.001@0".parse::<FaultArg>().unwrap().fault,
            LampFault::Drift {
                at_s: 0.0,
                frequency_per_s: 0.001,
                duty_per_s: 0.0
            }
        );
        for (bad, says) in [
            ("104dead@20", "expected ID:dead@T"),
            ("x:dead@2", "`x` is not a lamp id"),
            ("1:dim=2@3", "factor: 2 is out of range"),
            ("1:dim@3", "expected"),
            ("1:drift=0.5@0", "frequency_per_s: 0.5 is out of range"),
            ("1:dead@-1", "at_s: -1"),
            ("1:glow@1", "expected"),
        ] {
            let e = bad.parse::<FaultArg>().unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
