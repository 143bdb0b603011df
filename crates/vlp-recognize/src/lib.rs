//! LED-ID recognition: which lamp of the map a region is, or "unknown".
//!
//! Conventions: tones are (frequency in hertz, duty cycle); a region's
//! tone is read from its stripe period in rows through the camera's
//! `line_time` (`frequency = 1 / (period * line_time)`).
//!
//! The [`LedClassifier`] trait is the seam between recognisers; this crate
//! has the seed's proximity method ([`Proximity`]): the nearest lamp of the
//! map in (frequency, duty) space. Each lamp has a gate: its tolerance band
//! from the map (`[tolerance]` or the lamp's own: how far its driver's real
//! tone may be from the nominal one), shrunk where it would overlap a
//! neighbour's band (a commissioning error that `vlp lamps check` reports)
//! until the two only touch, and widened by the measurement's own
//! uncertainty. A region outside every gate, or inside two (its
//! measurement too uncertain to tell the lamps apart), is unknown: never
//! forced onto a lamp.
//!
//! [`Trained`] is the learned recogniser: bagged decision trees
//! over the features of [`features`], trained for one map and camera
//! ([`TrainedModel::fit`]), with the same refusal rules.

use vlp_core::{CameraInfo, LampMap, Tolerance};
use vlp_vision::LampRegion;

pub mod code;
pub mod features;
pub mod trained;

pub use trained::{FitConfig, ModelError, ModelSettings, Trained, TrainedModel, TrainingSample, Undecided};

/// Most lamps whose tones are tested against one region's profile.
const MAX_TESTED: usize = 16;

/// The least share of a profile's variance its waveform must explain for
/// a lamp to be named whose stripes show one run, its period unmeasured.
const MIN_QUALITY_UNMEASURED: f64 = 0.8;

/// In the profile test no row counts for more than this many sigmas.
const ROW_CAP_SIGMAS: f64 = 3.0;

/// The verdict on one region.
#[derive(Debug, Clone, PartialEq)]
pub enum Recognition {
    /// The region is this lamp.
    Lamp {
        /// LED-ID.
        id: u16,
        /// 0..1: 1 at the lamp's nominal tone, falling to 0 at its gate.
        confidence: f64,
    },
    /// The region matches no lamp with confidence.
    Unknown {
        /// Why (the nearest lamps and how far they are).
        reason: String,
    },
}

/// A recogniser of lamp regions (proximity now; a trained model later).
pub trait LedClassifier: Send + Sync {
    /// Classifies one region.
    fn classify(&self, region: &LampRegion) -> Recognition;
    /// A short name for reports.
    fn name(&self) -> &'static str;
}

/// Gate widths of the proximity recogniser (the tolerances themselves are
/// the map's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProximityConfig {
    /// Measurement standard deviations added to each gate.
    pub sigmas: f64,
    /// When the features leave two or more lamps possible, each lamp's
    /// tone is tested against the region's row profile; the best lamp is
    /// taken only if its misfit exceeds the free waveform's by at most this
    /// (chi-square units)...
    pub accept_chi2: f64,
    /// ...and every other lamp's misfit exceeds the best one's by at least
    /// this (a likelihood ratio of `exp(margin / 2)`).
    pub decision_chi2: f64,
}

impl Default for ProximityConfig {
    fn default() -> Self {
        Self {
            sigmas: 3.0,
            accept_chi2: 16.0,
            decision_chi2: 16.0,
        }
    }
}

/// A setting is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("recogniser setting `{field}` = {value} is out of range")]
pub struct ConfigError {
    /// The setting.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

/// One tone lamp's gate.
#[derive(Debug, Clone, Copy)]
struct Gate {
    id: u16,
    frequency_hz: f64,
    duty: f64,
    /// The lamp's tolerance band, shrunk where it would overlap another's.
    tolerance: Tolerance,
}

/// The seed's proximity method.
#[derive(Debug, Clone)]
pub struct Proximity {
    cfg: ProximityConfig,
    line_time_s: f64,
    /// The tone lamps and their gates.
    tones: Vec<Gate>,
    /// Coded lamps: (id, rows per chip, bits).
    codes: Vec<(u16, f64, u32)>,
}

impl Proximity {
    /// A recogniser for the map's tone lamps seen by `camera`.
    pub fn new(map: &LampMap, camera: &CameraInfo, cfg: ProximityConfig) -> Result<Self, ConfigError> {
        for (field, v) in [
            ("sigmas", cfg.sigmas),
            ("accept_chi2", cfg.accept_chi2),
            ("decision_chi2", cfg.decision_chi2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError { field, value: v });
            }
        }
        let nominal: Vec<(u16, f64, f64, Tolerance)> = map
            .lamps()
            .iter()
            .filter_map(|l| l.tone_params().map(|(f, d)| (l.id, f, d, map.tolerance_of(l))))
            .collect();
        let codes = map
            .lamps()
            .iter()
            .filter_map(|l| {
                l.code_params()
                    .map(|(rate, bits)| (l.id, 1.0 / (rate * camera.line_time_s), bits))
            })
            .collect();
        let tones = nominal
            .iter()
            .map(|&(id, f, d, t)| {
                // Two bands overlap where both their frequency and their duty
                // intervals do; scaled by `s`, they would just touch.
                let scale = nominal
                    .iter()
                    .filter(|o| o.0 != id)
                    .map(|&(_, g, e, u)| {
                        ((f - g).abs() / (t.frequency * f + u.frequency * g)).max((d - e).abs() / (t.duty + u.duty))
                    })
                    .fold(1.0, f64::min);
                Gate {
                    id,
                    frequency_hz: f,
                    duty: d,
                    tolerance: Tolerance {
                        frequency: scale * t.frequency,
                        duty: scale * t.duty,
                    },
                }
            })
            .collect();
        Ok(Self {
            cfg,
            line_time_s: camera.line_time_s,
            tones,
            codes,
        })
    }

    /// Reads a coded frame from the region for each chip rate and length
    /// the map's coded lamps use; the lamp whose ID it spells, if one does.
    fn decode(&self, region: &LampRegion) -> Result<Recognition, String> {
        let mut groups: Vec<(f64, u32)> = Vec::new();
        for &(_, c, b) in &self.codes {
            if !groups.iter().any(|g| (g.0 - c).abs() < 1e-9 && g.1 == b) {
                groups.push((c, b));
            }
        }
        let mut why = Vec::new();
        for (c, b) in groups {
            match code::decode_profile(&region.profile, region.stripe_config.exposure_rows, c, b) {
                Ok(d) => {
                    let lamp = self
                        .codes
                        .iter()
                        .find(|l| u32::from(l.0) == d.id && (l.1 - c).abs() < 1e-9 && l.2 == b);
                    match lamp {
                        Some(l) => {
                            return Ok(Recognition::Lamp {
                                id: l.0,
                                confidence: d.margin.clamp(0.0, 1.0),
                            });
                        }
                        None => why.push(format!("a frame spells {}, no coded lamp of the map", d.id)),
                    }
                }
                Err(e) => why.push(e.to_string()),
            }
        }
        Err(why.join("; "))
    }

    /// Normalized distance of a measured tone to a lamp's: 1 at the edge
    /// of the lamp's gate (its band widened by the measurement's sigmas).
    fn distance(&self, f: f64, f_sigma: f64, d: f64, d_sigma: f64, gate: &Gate) -> f64 {
        let gf = gate.tolerance.frequency * gate.frequency_hz + self.cfg.sigmas * f_sigma;
        let gd = gate.tolerance.duty + self.cfg.sigmas * d_sigma;
        ((f - gate.frequency_hz).abs() / gf).max((d - gate.duty).abs() / gd)
    }
}

impl Proximity {
    /// Decides between lamps the features cannot tell apart by testing
    /// each one's tone against the row profile itself. All costs are
    /// compared in units of the noise variance that the best fit of the
    /// profile (free, or any lamp's) leaves.
    fn test_candidates(&self, region: &LampRegion, candidates: &[u16], tone: &str) -> Recognition {
        let mut tested: Vec<(vlp_vision::ToneTest, u16)> = Vec::new();
        for &id in candidates.iter().take(MAX_TESTED) {
            let Some(gate) = self.tones.iter().find(|t| t.id == id) else {
                continue;
            };
            let period = 1.0 / (gate.frequency_hz * self.line_time_s);
            let t = vlp_vision::test_tone(
                &region.profile,
                &region.stripe_config,
                &region.stripes,
                period,
                gate.tolerance.frequency * period,
                gate.duty,
                gate.tolerance.duty,
            );
            tested.push((t, id));
        }
        if tested.is_empty() {
            return Recognition::Unknown {
                reason: format!("{tone}: no lamp to test"),
            };
        }
        let free = vlp_vision::free_residuals(&region.profile, &region.stripe_config, &region.stripes);
        // The noise level from the best fit of all (free or a lamp's).
        let sse = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>();
        let best_fit = tested
            .iter()
            .map(|t| t.0.tone_residuals.as_slice())
            .chain(std::iter::once(free.as_slice()))
            .min_by(|a, b| sse(a).total_cmp(&sse(b)))
            .unwrap_or(free.as_slice());
        let sigma = vlp_vision::ToneTest::noise_sigma(best_fit, &region.profile, region.stripe_config.ceiling);
        let chi2 = |r: &[f64]| vlp_vision::ToneTest::robust_chi2(r, sigma, ROW_CAP_SIGMAS);
        // Each lamp's chi-square: its misfit in noise units plus how far it
        // had to bend its tone.
        let mut scored: Vec<(f64, u16)> = tested
            .iter()
            .map(|(t, id)| (chi2(&t.tone_residuals) + t.prior_chi2, *id))
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ids: Vec<u16> = scored.iter().map(|t| t.1).collect();
        let (best, id) = scored[0];
        let floor = chi2(&free).min(scored.iter().map(|s| s.0).fold(f64::INFINITY, f64::min));
        // The best lamp must explain the stripes about as well as a free
        // waveform does, and clearly better than any other lamp.
        if best - floor > self.cfg.accept_chi2 {
            return Recognition::Unknown {
                reason: format!("{tone}: no lamp's tone fits the stripes (tested {ids:?})"),
            };
        }
        let margin = scored.get(1).map_or(f64::INFINITY, |(c, _)| c - best);
        if margin >= self.cfg.decision_chi2 {
            Recognition::Lamp {
                id,
                confidence: (1.0 - (-0.5 * margin).exp()).clamp(0.0, 1.0),
            }
        } else {
            Recognition::Unknown {
                reason: format!("{tone}: ambiguous between lamps {ids:?} (profile test margin {margin:.1})"),
            }
        }
    }
}

impl LedClassifier for Proximity {
    fn name(&self) -> &'static str {
        "proximity"
    }

    fn classify(&self, region: &LampRegion) -> Recognition {
        if self.codes.is_empty() {
            return self.classify_tone(region);
        }
        // Rows that fit no tone (kept only for a map with coded lamps):
        // the frame is read first, sparing the tone tests.
        let read_first = region.stripes.fits_no_tone().then(|| self.decode(region));
        if let Some(Ok(found)) = read_first {
            return found;
        }
        let by_tone = self.classify_tone(region);
        let Recognition::Unknown { reason } = by_tone else {
            return by_tone;
        };
        // Not a tone lamp of the map: perhaps a coded one.
        match read_first.unwrap_or_else(|| self.decode(region)) {
            Ok(found) => found,
            Err(why) if self.tones.is_empty() => Recognition::Unknown {
                reason: format!("coded: {why}"),
            },
            Err(why) => Recognition::Unknown {
                reason: format!("{reason}; coded: {why}"),
            },
        }
    }
}

impl Proximity {
    fn classify_tone(&self, region: &LampRegion) -> Recognition {
        let s = &region.stripes;
        let f = s.frequency_hz(self.line_time_s);
        let fs = s.frequency_sigma_hz(self.line_time_s);
        let mut ranked: Vec<(f64, u16)> = self
            .tones
            .iter()
            .map(|g| (self.distance(f, fs, s.duty, s.duty_sigma, g), g.id))
            .filter(|(d, _)| d.is_finite())
            .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let tone = format!("tone {f:.0} Hz (+-{fs:.1}), duty {:.3} (+-{:.3})", s.duty, s.duty_sigma);
        // A profile of a single on- or off-run bounds the period but does
        // not measure it: the free fit's period (and so its gate) means
        // little, and every lamp is a candidate for the profile test.
        let period_unmeasured = s.period_sigma_rows >= 0.25 * s.period_rows;
        let all: Vec<u16> = ranked.iter().map(|c| c.1).collect();
        if period_unmeasured {
            // Then the test is all there is, and a profile the waveform
            // explains poorly (a blob of glare, a reflection's smear) fits
            // one lamp's tone by chance as well as any other's.
            if s.quality < MIN_QUALITY_UNMEASURED {
                return Recognition::Unknown {
                    reason: format!(
                        "{tone}: one run of stripes, {:.0} % of it explained by a waveform",
                        100.0 * s.quality
                    ),
                };
            }
            return self.test_candidates(region, &all, &tone);
        }
        match ranked.as_slice() {
            [] => Recognition::Unknown {
                reason: format!("{tone}: the map has no tone lamps"),
            },
            [(d, id), rest @ ..] if *d <= 1.0 => match rest.first() {
                Some((d2, _)) if *d2 <= 1.0 => {
                    let candidates: Vec<u16> = ranked.iter().take_while(|(d, _)| *d <= 1.0).map(|c| c.1).collect();
                    self.test_candidates(region, &candidates, &tone)
                }
                _ => Recognition::Lamp {
                    id: *id,
                    confidence: (1.0 - d * d).clamp(0.0, 1.0),
                },
            },
            [(d, id), ..] => Recognition::Unknown {
                reason: format!("{tone}: far from every lamp (nearest: {id}, {d:.1} gates away)"),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vlp_core::Lamp;
    use vlp_vision::StripeFeatures;

    const LT: f64 = 1.85e-5;

    fn camera() -> CameraInfo {
        CameraInfo::new("test", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], LT, 2e-5).unwrap()
    }

    /// A region whose row profile is the clean waveform of (f, duty), and
    /// whose features carry the given period uncertainty.
    fn region(f: f64, duty: f64, period_sigma: f64) -> LampRegion {
        let period = 1.0 / (f * LT);
        let stripe_config = vlp_vision::StripeConfig {
            exposure_rows: 2e-5 / LT,
            min_period_rows: 4.0,
            max_period_rows: 108.0,
            ceiling: f64::INFINITY,
        };
        let rows: Vec<f64> = (0..60).map(|r| f64::from(500 + r)).collect();
        let values = rows
            .iter()
            .map(|&r| (5.0 + 200.0 * vlp_vision::stripes::on_fraction(r, period, duty, 2.0, 2e-5 / LT)).round())
            .collect();
        LampRegion {
            centre_px: nalgebra::Vector2::new(0.0, 0.0),
            ray: nalgebra::Vector2::new(0.0, 0.0),
            centre_sigma_px: 0.1,
            radius_px: 30.0,
            outline: vlp_vision::Outline::Circle,
            outline_rms_px: 0.1,
            edge_points: 100,
            bbox: [0, 0, 1, 1],
            clipped: false,
            stripes: StripeFeatures {
                period_rows: period,
                period_sigma_rows: period_sigma,
                duty,
                duty_sigma: 0.003,
                phase_rows: 0.0,
                on_level: 255.0,
                off_level: 5.0,
                contrast: 0.9,
                stripe_count: 3.0,
                rows: 60,
                rms: 0.3,
                quality: 0.99,
                envelope: [0.0; vlp_vision::stripes::ENVELOPE_TERMS],
                comb: vlp_vision::Comb::NONE,
            },
            profile: vlp_vision::RowProfile {
                rows,
                values,
                chips: false,
            },
            stripe_config,
        }
    }

    fn map() -> LampMap {
        LampMap::new(vec![
            Lamp::tone(1, [0.13, 1.59, 2.85], 0.15, 2000.0, 0.5),
            Lamp::tone(2, [1.59, 1.59, 2.85], 0.15, 3000.0, 0.35),
            Lamp::tone(3, [1.59, 0.13, 2.85], 0.15, 4500.0, 0.65),
            Lamp::tone(4, [0.13, 0.13, 2.85], 0.15, 3020.0, 0.36),
        ])
        .unwrap()
    }

    #[test]
    fn nearest_lamp_within_its_gate() {
        let p = Proximity::new(&map(), &camera(), ProximityConfig::default()).unwrap();
        match p.classify(&region(2005.0, 0.51, 0.01)) {
            Recognition::Lamp { id, confidence } => assert!(id == 1 && confidence > 0.5),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            p.classify(&region(4480.0, 0.66, 0.01)),
            Recognition::Lamp { id: 3, .. }
        ));
    }

    #[test]
    fn one_run_of_stripes_a_waveform_explains_poorly_names_no_lamp() {
        // Regression: a blob of glare whose rows a waveform explained to
        // 68 % was named by the profile test, confidently and wrongly.
        let p = Proximity::new(&map(), &camera(), ProximityConfig::default()).unwrap();
        let period = 1.0 / (2000.0 * LT);
        let mut r = region(2000.0, 0.5, 0.5 * period);
        r.stripes.quality = 0.68;
        let out = p.classify(&r);
        assert!(
            matches!(&out, Recognition::Unknown { reason } if reason.contains("explained by a waveform")),
            "{out:?}"
        );
        // The same run explained well goes to the profile test.
        r.stripes.quality = 0.99;
        let out = p.classify(&r);
        assert!(
            !matches!(&out, Recognition::Unknown { reason } if reason.contains("explained by a waveform")),
            "{out:?}"
        );
    }

    #[test]
    fn far_tones_are_unknown() {
        let p = Proximity::new(&map(), &camera(), ProximityConfig::default()).unwrap();
        let r = p.classify(&region(2600.0, 0.5, 0.01));
        assert!(
            matches!(&r, Recognition::Unknown { reason } if reason.contains("far from every lamp")),
            "{r:?}"
        );
        // Right frequency, wrong duty.
        assert!(matches!(
            p.classify(&region(2000.0, 0.7, 0.01)),
            Recognition::Unknown { .. }
        ));
    }

    #[test]
    fn close_lamps_are_told_apart_only_by_precise_measurements() {
        let p = Proximity::new(&map(), &camera(), ProximityConfig::default()).unwrap();
        // Halfway between lamps 2 (3000 Hz, 0.35) and 4 (3020 Hz, 0.36).
        let r = p.classify(&region(3010.0, 0.355, 0.01));
        assert!(
            matches!(&r, Recognition::Unknown { reason } if reason.contains("ambiguous")),
            "{r:?}"
        );
        assert!(matches!(
            p.classify(&region(3000.5, 0.35, 0.001)),
            Recognition::Lamp { id: 2, .. }
        ));
        // A measurement too uncertain to tell them apart is not forced.
        assert!(matches!(
            p.classify(&region(3000.5, 0.35, 0.5)),
            Recognition::Unknown { .. }
        ));
    }

    #[test]
    fn a_lamp_is_named_anywhere_in_its_own_band_and_only_there() {
        // A driver 5 % fast: outside the default band of 1 %, inside a
        // lamp's own 6 %; at the band's corner in frequency and duty too.
        let mut lamps = map().lamps().to_vec();
        let default = Proximity::new(&map(), &camera(), ProximityConfig::default()).unwrap();
        assert!(matches!(
            default.classify(&region(2100.0, 0.5, 0.01)),
            Recognition::Unknown { .. }
        ));
        lamps[0].frequency_tolerance = Some(0.06);
        lamps[0].duty_tolerance = Some(0.08);
        let own = Proximity::new(&LampMap::new(lamps).unwrap(), &camera(), ProximityConfig::default()).unwrap();
        for (f, d) in [(2100.0, 0.5), (1890.0, 0.43), (2110.0, 0.575)] {
            assert!(
                matches!(own.classify(&region(f, d, 0.01)), Recognition::Lamp { id: 1, .. }),
                "{f} {d}"
            );
        }
        assert!(matches!(
            own.classify(&region(2150.0, 0.5, 0.01)),
            Recognition::Unknown { .. }
        ));
    }

    #[test]
    fn overlapping_bands_are_shrunk_until_they_touch() {
        // Two lamps 2 % apart with bands of 3 % each (a commissioning
        // error): each gate is shrunk to a third, to 1 %, so that they only
        // touch, halfway.
        let wide = LampMap::with_tolerance(
            vec![
                Lamp::tone(1, [0.0; 3], 0.15, 2000.0, 0.5),
                Lamp::tone(2, [1.0, 0.0, 0.0], 0.15, 2040.0, 0.5),
            ],
            Tolerance {
                frequency: 0.03,
                duty: 0.04,
            },
        )
        .unwrap();
        let p = Proximity::new(&wide, &camera(), ProximityConfig::default()).unwrap();
        assert!(matches!(
            p.classify(&region(2003.0, 0.5, 0.001)),
            Recognition::Lamp { id: 1, .. }
        ));
        // In both unshrunk bands, in lamp 2's gate only.
        assert!(matches!(
            p.classify(&region(2030.0, 0.5, 0.001)),
            Recognition::Lamp { id: 2, .. }
        ));
        // In lamp 1's band, outside its gate.
        assert!(matches!(
            p.classify(&region(1975.0, 0.5, 0.001)),
            Recognition::Unknown { .. }
        ));
    }
}
