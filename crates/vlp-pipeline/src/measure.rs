//! Commissioning real tones: each lamp's real frequency and duty, read over
//! many frames in which the lamp is identified by where it is, not by its
//! tone (a driver off its nominal tone is exactly what is being measured).
//!
//! A frame's pose comes from its recognised lamps ([`Locator`]), or, for a
//! camera at a known place, from its regions' layout: the position is given
//! and the heading and the lamps' distance are found by matching the
//! regions' viewing rays to the map's lamps. Each map lamp is then
//! projected, and the region nearest its image (within a fraction of the
//! region's own size, and no other lamp as near) is that lamp.

use std::collections::BTreeMap;

use nalgebra::{Vector2, Vector3};
use vlp_core::{Frame, Lamp, LampMap, Tolerance};
use vlp_geom::{CameraModel, CameraPose};
use vlp_vision::LampRegion;

use crate::{LocateError, Locator, MeasuredTone};

/// Where the camera was, when known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownPlace {
    /// Optical centre's floor position, metres.
    pub xy: [f64; 2],
    /// Heading, radians, when known (found from the layout otherwise).
    pub yaw: Option<f64>,
}

/// How a frame's lamps were identified.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameOutcome {
    /// The lamps identified in it, by id.
    Read(Vec<u16>),
    /// No pose to identify lamps by, and why.
    Skipped(String),
}

/// One lamp's tone, measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampTone {
    /// LED-ID.
    pub id: u16,
    /// Frames it was read in (readings kept).
    pub readings: usize,
    /// Readings set aside: too far from the others' median for their own
    /// uncertainty (an LED array's row comb misread, a neighbour's light).
    pub rejected: usize,
    /// Hertz: the readings' weighted mean.
    pub frequency_hz: f64,
    /// Standard deviation of that mean, hertz (the larger of what the
    /// readings' own sigmas and their scatter say).
    pub frequency_sigma_hz: f64,
    /// Standard deviation of one reading about the mean, hertz.
    pub frequency_scatter_hz: f64,
    /// The duty, likewise.
    pub duty: f64,
    /// Standard deviation of the mean duty.
    pub duty_sigma: f64,
    /// Standard deviation of one reading.
    pub duty_scatter: f64,
}

/// Settings of a measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasureConfig {
    /// Relative frequency drift to allow for beyond the measurement
    /// (temperature, ageing).
    pub frequency_drift: f64,
    /// Duty drift to allow for.
    pub duty_drift: f64,
    /// Sigmas of the measured mean that the written band spans.
    pub sigmas: f64,
    /// Readings less certain than this fraction of their own frequency
    /// (a lamp showing one run: its period bounded, not measured) are not
    /// taken.
    pub max_relative_sigma: f64,
    /// Readings a lamp needs for its measured tone to replace the map's:
    /// with fewer, one misread is the measurement.
    pub min_readings: usize,
}

impl Default for MeasureConfig {
    fn default() -> Self {
        Self {
            frequency_drift: 0.002,
            duty_drift: 0.01,
            sigmas: 4.0,
            max_relative_sigma: 0.02,
            min_readings: 3,
        }
    }
}

/// Readings of the lamps of one map over many frames.
#[derive(Debug, Clone)]
pub struct ToneSurvey {
    cfg: MeasureConfig,
    /// Per lamp: (frequency, sigma, duty, sigma) of each reading.
    readings: BTreeMap<u16, Vec<MeasuredTone>>,
}

impl ToneSurvey {
    /// An empty survey.
    pub fn new(cfg: MeasureConfig) -> Self {
        Self {
            cfg,
            readings: BTreeMap::new(),
        }
    }

    /// Reads one frame: its pose (from its recognised lamps, or from the
    /// layout at a known place), then each lamp that pose puts over a
    /// region.
    pub fn add_frame(
        &mut self,
        locator: &mut Locator,
        frame: &Frame,
        place: Option<KnownPlace>,
    ) -> Result<FrameOutcome, LocateError> {
        let det = locator.detect(frame)?;
        let model = *locator.detector().model();
        let line_time_s = locator.line_time_s();
        let found = match place {
            None => match locator.locate_detections(&det, std::time::Duration::ZERO) {
                Ok(loc) => {
                    let pose = CameraPose {
                        position: loc.pose.position,
                        yaw: loc.pose.yaw,
                        mount: locator.mount(),
                    };
                    identify(&det.regions, locator.map(), &model, &pose)
                }
                Err(e) => return Ok(FrameOutcome::Skipped(e.to_string())),
            },
            Some(place) => {
                let pairs = register(&det.regions, locator.map(), model.fx, line_time_s, place);
                if pairs.is_empty() {
                    return Ok(FrameOutcome::Skipped(
                        "its regions fit the map's layout from the given place nowhere".into(),
                    ));
                }
                pairs
            }
        };
        let mut read = Vec::new();
        for (lamp, region) in found {
            let tone = MeasuredTone::of(region, line_time_s);
            if !(tone.frequency_sigma_hz <= self.cfg.max_relative_sigma * tone.frequency_hz) {
                continue;
            }
            self.readings.entry(lamp.id).or_default().push(tone);
            read.push(lamp.id);
        }
        Ok(FrameOutcome::Read(read))
    }

    /// The settings this survey was made with.
    pub fn config(&self) -> &MeasureConfig {
        &self.cfg
    }

    /// Each lamp read at least once, by id. Of three or more readings,
    /// those farther from the median (frequency or duty) than 4 times
    /// their own sigma combined with the readings' robust spread are set
    /// aside.
    pub fn tones(&self) -> Vec<LampTone> {
        self.readings
            .iter()
            .map(|(&id, all)| {
                let kept = consistent(all);
                let r: Vec<&MeasuredTone> = all.iter().zip(&kept).filter(|(_, k)| **k).map(|(t, _)| t).collect();
                let (f, fs, fsc) = weighted(r.iter().map(|t| (t.frequency_hz, t.frequency_sigma_hz)));
                let (d, ds, dsc) = weighted(r.iter().map(|t| (t.duty, t.duty_sigma)));
                LampTone {
                    id,
                    readings: r.len(),
                    rejected: all.len() - r.len(),
                    frequency_hz: f,
                    frequency_sigma_hz: fs,
                    frequency_scatter_hz: fsc,
                    duty: d,
                    duty_sigma: ds,
                    duty_scatter: dsc,
                }
            })
            .collect()
    }

    /// The map with each measured lamp's tone replaced by its measurement
    /// and its own tolerance set to what the measurement justifies: the
    /// mean's uncertainty times `sigmas`, plus the drift allowed for. A
    /// lamp read fewer than `min_readings` times keeps the map's tone.
    pub fn measured_map(&self, map: &LampMap) -> Result<LampMap, vlp_core::FormatError> {
        let tones = self.tones();
        let lamps: Vec<Lamp> = map
            .lamps()
            .iter()
            .map(|l| {
                let Some(t) = tones
                    .iter()
                    .find(|t| t.id == l.id && t.readings >= self.cfg.min_readings.max(1))
                else {
                    return l.clone();
                };
                if l.tone_params().is_none() {
                    return l.clone();
                }
                let c = &self.cfg;
                let band = Tolerance {
                    frequency: (c.sigmas * t.frequency_sigma_hz / t.frequency_hz + c.frequency_drift)
                        .min(Tolerance::MAX_FREQUENCY),
                    duty: (c.sigmas * t.duty_sigma + c.duty_drift).min(Tolerance::MAX_DUTY),
                };
                let mut out = l.clone();
                out.modulation = vlp_core::Modulation::Tone {
                    frequency_hz: round_to(t.frequency_hz, 0.01),
                    duty: round_to(t.duty, 1e-4).clamp(vlp_core::map::DUTY_RANGE.0, vlp_core::map::DUTY_RANGE.1),
                };
                out.frequency_tolerance = Some(round_to(band.frequency, 1e-5));
                out.duty_tolerance = Some(round_to(band.duty, 1e-4));
                out
            })
            .collect();
        LampMap::with_tolerance(lamps, map.tolerance())
    }
}

fn round_to(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// Which readings agree with the others: of three or more, a reading
/// whose frequency or duty lies farther from the readings' median than 4
/// times its own sigma combined with their robust spread (1.4826 times
/// the median absolute deviation) is not kept.
fn consistent(readings: &[MeasuredTone]) -> Vec<bool> {
    if readings.len() < 3 {
        return vec![true; readings.len()];
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let centre_and_spread = |values: Vec<f64>| {
        let m = median(values.clone());
        let mad = median(values.iter().map(|v| (v - m).abs()).collect());
        (m, 1.4826 * mad)
    };
    let (fm, fs) = centre_and_spread(readings.iter().map(|t| t.frequency_hz).collect());
    let (dm, ds) = centre_and_spread(readings.iter().map(|t| t.duty).collect());
    readings
        .iter()
        .map(|t| {
            (t.frequency_hz - fm).abs() <= 4.0 * t.frequency_sigma_hz.hypot(fs)
                && (t.duty - dm).abs() <= 4.0 * t.duty_sigma.hypot(ds)
        })
        .collect()
}

/// Weighted mean, the standard deviation of the mean (the larger of the
/// weights' and the scatter's), and the readings' scatter.
fn weighted(readings: impl Iterator<Item = (f64, f64)>) -> (f64, f64, f64) {
    let r: Vec<(f64, f64)> = readings.collect();
    let w: Vec<f64> = r.iter().map(|(_, s)| 1.0 / s.max(1e-9).powi(2)).collect();
    let sw: f64 = w.iter().sum();
    let mean = r.iter().zip(&w).map(|((v, _), w)| v * w).sum::<f64>() / sw;
    let n = r.len() as f64;
    let scatter = if r.len() > 1 {
        (r.iter().map(|(v, _)| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    let sigma = (1.0 / sw).sqrt().max(scatter / n.sqrt());
    (mean, sigma, scatter)
}

/// The map's lamps over the frame's regions: each lamp whose image (at
/// `pose`) falls within a third of a region's radius of its centre, or 3
/// px, with no other lamp nearer than twice that.
fn identify<'a, 'r>(
    regions: &'r [LampRegion],
    map: &'a LampMap,
    model: &CameraModel,
    pose: &CameraPose,
) -> Vec<(&'a Lamp, &'r LampRegion)> {
    let images: Vec<(&Lamp, Vector2<f64>)> = map
        .lamps()
        .iter()
        .filter_map(|l| {
            let pc = pose.world_to_camera(&Vector3::from(l.position));
            (pc.z > 0.0).then(|| model.project(&pc)).flatten().map(|px| (l, px))
        })
        .collect();
    let mut out = Vec::new();
    for region in regions {
        let reach = (region.radius_px / 3.0).max(3.0);
        let mut near: Vec<(f64, &Lamp)> = images
            .iter()
            .map(|(l, px)| ((px - region.centre_px).norm(), *l))
            .filter(|(d, _)| *d <= 2.0 * reach)
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        if let [(d, l)] = near.as_slice()
            && *d <= reach
        {
            out.push((*l, region));
        }
    }
    out
}

/// The lamps over the regions of a frame taken near a known floor place:
/// the similarity (rotation, scale, offset) that maps the map's layout,
/// seen from the place, onto the regions' viewing rays. Each two pairings
/// of a region with a lamp propose one; the proposal that puts most
/// regions on lamps wins, a symmetric layout's rotations told apart by the
/// lamps' nominal tones (nearest to what each region reads) and then by
/// the smallest offset from the place (the offset takes up a tilted camera
/// and the place's error). A known heading admits only proposals within
/// 3 degrees of it.
fn register<'a, 'r>(
    regions: &'r [LampRegion],
    map: &'a LampMap,
    focal_px: f64,
    line_time_s: f64,
    place: KnownPlace,
) -> Vec<(&'a Lamp, &'r LampRegion)> {
    // A level camera sees lamp P along n = R(-yaw) (P - C) / (Pz - Cz): in
    // the plane, a complex k = e^{-i yaw} / (Pz - Cz) times the offset a.
    let mul = |k: Vector2<f64>, a: Vector2<f64>| Vector2::new(k.x * a.x - k.y * a.y, k.x * a.y + k.y * a.x);
    let div = |n: Vector2<f64>, a: Vector2<f64>| {
        let d = a.norm_squared();
        Vector2::new((n.x * a.x + n.y * a.y) / d, (n.y * a.x - n.x * a.y) / d)
    };
    // Only lamps the camera could see from the place (within the widest
    // ray seen, at the lamps' height above the floor, with a margin for the
    // place's error): a plant's map of hundreds of lamps would make the
    // pairings below too many. At most the nearest 40.
    let widest = regions.iter().map(|r| r.ray.norm()).fold(0.0, f64::max);
    let mut lamps: Vec<(&Lamp, Vector2<f64>)> = map
        .lamps()
        .iter()
        .map(|l| {
            (
                l,
                Vector2::new(l.position[0] - place.xy[0], l.position[1] - place.xy[1]),
            )
        })
        .filter(|(l, a)| a.norm() <= 1.5 * widest * l.position[2].abs() + 1.0)
        .collect();
    lamps.sort_by(|a, b| a.1.norm().total_cmp(&b.1.norm()));
    lamps.truncate(40);
    let tones: Vec<f64> = regions.iter().map(|r| r.stripes.frequency_hz(line_time_s)).collect();
    type Pairs = Vec<(usize, usize)>;
    let mut best: Option<(usize, f64, f64, Pairs)> = None;
    for (i, ri) in regions.iter().enumerate() {
        for rj in regions.iter().skip(i + 1) {
            for (ai, (_, a)) in lamps.iter().enumerate() {
                for (bi, (_, b)) in lamps.iter().enumerate() {
                    if ai == bi || (a - b).norm() < 1e-6 {
                        continue;
                    }
                    let k = div(ri.ray - rj.ray, a - b);
                    let t = ri.ray - mul(k, *a);
                    if let Some(yaw) = place.yaw
                        && vlp_core::normalize_angle(-k.y.atan2(k.x) - yaw).abs() > 3f64.to_radians()
                    {
                        continue;
                    }
                    // Each region's nearest lamp under this proposal, within
                    // half the region's radius.
                    let mut pairs = Vec::new();
                    let mut tone_cost = 0.0;
                    for (r, region) in regions.iter().enumerate() {
                        let tol = 0.5 * region.radius_px / focal_px;
                        let nearest = lamps
                            .iter()
                            .enumerate()
                            .map(|(li, (_, la))| (li, (mul(k, *la) + t - region.ray).norm()))
                            .min_by(|x, y| x.1.total_cmp(&y.1));
                        if let Some((li, d)) = nearest
                            && d <= tol
                        {
                            pairs.push((li, r));
                            if let Some((f0, _)) = lamps[li].0.tone_params() {
                                tone_cost += (tones[r] / f0).ln().powi(2);
                            }
                        }
                    }
                    let mut used: Vec<usize> = pairs.iter().map(|p| p.0).collect();
                    used.sort_unstable();
                    used.dedup();
                    if used.len() != pairs.len() || pairs.len() < 2 {
                        continue;
                    }
                    let key = (pairs.len(), tone_cost, t.norm());
                    let better = best.as_ref().is_none_or(|(n, c, o, _)| {
                        key.0 > *n || (key.0 == *n && (key.1 < c - 1e-9 || (key.1 <= c + 1e-9 && key.2 < *o)))
                    });
                    if better {
                        best = Some((key.0, key.1, key.2, pairs));
                    }
                }
            }
        }
    }
    best.map_or_else(Vec::new, |(_, _, _, pairs)| {
        pairs.into_iter().map(|(l, r)| (lamps[l].0, &regions[r])).collect()
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn tone(frequency_hz: f64, frequency_sigma_hz: f64, duty: f64) -> MeasuredTone {
        MeasuredTone {
            frequency_hz,
            frequency_sigma_hz,
            duty,
            duty_sigma: 0.002,
        }
    }

    fn map() -> LampMap {
        LampMap::new(vec![
            Lamp::tone(1, [0.0, 0.0, 3.0], 0.15, 3400.0, 0.6),
            Lamp::tone(2, [2.0, 0.0, 3.0], 0.15, 2000.0, 0.5),
        ])
        .unwrap()
    }

    #[test]
    fn a_misread_among_readings_is_set_aside() {
        // Four readings of 3390 Hz, and one 1.5 % off that claims 0.25 %.
        let mut survey = ToneSurvey::new(MeasureConfig::default());
        let mut readings: Vec<MeasuredTone> = [3389.0, 3391.5, 3390.2, 3388.8]
            .into_iter()
            .map(|f| tone(f, 2.0, 0.59))
            .collect();
        readings.push(tone(3441.0, 8.5, 0.59));
        survey.readings.insert(1, readings);
        let t = survey.tones()[0];
        assert_eq!((t.readings, t.rejected), (4, 1));
        assert!((t.frequency_hz - 3389.9).abs() < 1.0, "{t:?}");
    }

    #[test]
    fn a_lamp_read_too_few_times_keeps_the_map_s_tone() {
        let mut survey = ToneSurvey::new(MeasureConfig::default());
        survey.readings.insert(1, vec![tone(3424.0, 8.5, 0.59)]);
        survey
            .readings
            .insert(2, (0..3).map(|_| tone(2010.0, 1.0, 0.5)).collect());
        let measured = survey.measured_map(&map()).unwrap();
        assert_eq!(measured.get(1).unwrap().tone_params(), Some((3400.0, 0.6)));
        assert_eq!(measured.get(2).unwrap().tone_params(), Some((2010.0, 0.5)));
        // A single photo's survey takes its one reading.
        survey.cfg.min_readings = 1;
        let measured = survey.measured_map(&map()).unwrap();
        let (f, d) = measured.get(1).unwrap().tone_params().unwrap();
        assert!((f - 3424.0).abs() < 1e-9 && (d - 0.59).abs() < 1e-9, "{f} {d}");
    }
}
