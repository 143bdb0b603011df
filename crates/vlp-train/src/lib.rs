//! Training samples for the trained LED-ID recogniser.
//!
//! Two sources, one labelling rule:
//! - [`simulate_samples`]: the simulator renders each lamp of the map over
//!   the range a plant gives: anywhere in the frame (so at every distance
//!   and field angle the robot's camera height allows), at any heading,
//!   with the lamps' tones off their nominal values within the oscillator
//!   tolerance, brighter and dimmer, with shot and read noise, a raised
//!   dark level, hot pixels, and radiation specks and streaks from none up
//!   to several times the seed's rate. Only a window of the sensor around
//!   the lamp is rendered (a crop is the same camera with its principal
//!   point moved), which makes a sample a few milliseconds, not a frame's
//!   worth of pixels.
//! - [`label_regions`]: regions of recorded frames with a truth file (the
//!   simulator's format) or of the rendered windows.
//!
//! A detected region is labelled with the lamp whose true image point is
//! nearest, within a third of its radius (at least 3 px); a region near no
//! lamp's image is "not a lamp" (radiation, glints); a region near a lamp
//! but not on its centre (a lamp cut by the frame, whose centre the truth
//! may not give) is left out rather than guessed.
//!
//! The simulator never sees the vision crates; this crate is where the two
//! meet, outside the pipeline.

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rayon::prelude::*;
use vlp_core::{CameraInfo, Gray16, LampMap, LedTruth};
use vlp_geom::{CameraModel, CameraPose};
use vlp_recognize::TrainingSample;
use vlp_recognize::trained::{ModelTone, features_for, model_tones};
use vlp_sim::{FrameSpec, RadianceProfile, Renderer, RendererConfig, SensorConfig, SimLamp, Waveform};
use vlp_vision::{Detections, Detector, DetectorConfig};

/// What the simulated samples cover.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleConfig {
    /// Rendered windows per lamp of the map.
    pub samples_per_lamp: usize,
    /// Height range of the camera's optical centre, metres.
    pub camera_height_m: [f64; 2],
    /// Each lamp's true frequency is nominal * (1 + e), |e| up to this.
    pub frequency_tolerance: f64,
    /// Each lamp's true duty is nominal + e, |e| up to this.
    pub duty_tolerance: f64,
    /// Range of the lamps' brightness relative to the sensor's nominal
    /// `lamp_level` (exposure, ageing, dimming).
    pub brightness: [f64; 2],
    /// Range of radiation specks per whole frame.
    pub speck_rate: [f64; 2],
    /// Range of radiation streaks per whole frame.
    pub streak_rate: [f64; 2],
    /// Range of the added dark level (full-scale units).
    pub extra_dark_level: [f64; 2],
    /// Range of the hot-pixel fraction.
    pub hot_pixel_fraction: [f64; 2],
    /// Standard deviation of the lamps' true positions about the map, m.
    pub lamp_position_sigma_m: f64,
    /// How the lamps may shine (one drawn per sample for all its lamps):
    /// a plant of diffusers or panels is best trained on them.
    pub profiles: Vec<RadianceProfile>,
    /// Range of the lens's defocus blur, pixels.
    pub defocus_px: [f64; 2],
    /// The sensor the variations are applied to.
    pub sensor: SensorConfig,
    /// Seed of every choice.
    pub seed: u64,
}

impl SampleConfig {
    /// Defaults for a camera at `height` metres (+-5 cm).
    pub fn at_height(height: f64) -> Self {
        Self {
            samples_per_lamp: 240,
            camera_height_m: [height - 0.05, height + 0.05],
            frequency_tolerance: 0.005,
            duty_tolerance: 0.02,
            brightness: [0.5, 2.5],
            speck_rate: [0.0, 900.0],
            streak_rate: [0.0, 60.0],
            extra_dark_level: [0.0, 0.08],
            hot_pixel_fraction: [5e-5, 5e-4],
            lamp_position_sigma_m: 0.005,
            profiles: vec![RadianceProfile::Flat],
            defocus_px: [0.0, 0.0],
            sensor: SensorConfig::realistic(),
            seed: 1,
        }
    }

    fn validate(&self) -> Result<(), TrainError> {
        let bad = |field: &'static str| Err(TrainError::Config(field));
        let range = |r: [f64; 2]| r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] && r[0] >= 0.0;
        if self.samples_per_lamp == 0 {
            return bad("samples_per_lamp");
        }
        if !(self.camera_height_m[0].is_finite() && self.camera_height_m[1].is_finite())
            || self.camera_height_m[0] > self.camera_height_m[1]
        {
            return bad("camera_height_m");
        }
        for (f, r) in [
            ("brightness", self.brightness),
            ("speck_rate", self.speck_rate),
            ("streak_rate", self.streak_rate),
            ("extra_dark_level", self.extra_dark_level),
            ("hot_pixel_fraction", self.hot_pixel_fraction),
            ("defocus_px", self.defocus_px),
        ] {
            if !range(r) {
                return bad(f);
            }
        }
        if self.profiles.is_empty() || self.defocus_px[1] > 20.0 {
            return bad(if self.profiles.is_empty() {
                "profiles"
            } else {
                "defocus_px"
            });
        }
        for (f, v) in [
            ("frequency_tolerance", self.frequency_tolerance),
            ("duty_tolerance", self.duty_tolerance),
            ("lamp_position_sigma_m", self.lamp_position_sigma_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f);
            }
        }
        Ok(())
    }
}

/// The samples could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A setting is out of range.
    #[error("training setting `{0}` is out of range")]
    Config(&'static str),
    /// The map has no lamp a camera in the height range can see.
    #[error("no lamp of the map is above the camera's height range")]
    NoLamps,
    /// The simulator refused.
    #[error(transparent)]
    Sim(#[from] vlp_sim::SimError),
    /// The detector refused its settings.
    #[error(transparent)]
    Detect(#[from] vlp_vision::DetectError),
}

/// What the sample generator saw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SampleStats {
    /// Windows rendered.
    pub windows: usize,
    /// Lamp regions labelled with their lamp.
    pub lamp_regions: usize,
    /// Regions near no lamp (labelled "not a lamp").
    pub other_regions: usize,
    /// Regions left out (near a lamp, not on its centre).
    pub left_out: usize,
    /// Windows whose detection failed (nothing found, too damaged).
    pub failed_windows: usize,
}

/// Labels the regions of one frame from its truth (see the crate docs),
/// appending a sample per labelled region. `projections` are every lamp's
/// image point and radius where known (also lamps whose centre is out of
/// view), to tell "not a lamp" from "a cut lamp".
pub fn label_regions(
    det: &Detections,
    truth: &[LedTruth],
    projections: &[(Vector2<f64>, f64)],
    line_time_s: f64,
    tones: &[ModelTone],
    out: &mut Vec<TrainingSample>,
    stats: &mut SampleStats,
) {
    for region in &det.regions {
        let c = region.centre_px;
        let nearest = truth
            .iter()
            .map(|t| ((Vector2::new(t.u, t.v) - c).norm(), t))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let lamp = match nearest {
            Some((d, t)) if d <= (t.radius_px / 3.0).max(3.0) => Some(t.id),
            _ => {
                let near_lamp = truth
                    .iter()
                    .any(|t| (Vector2::new(t.u, t.v) - c).norm() <= t.radius_px + 8.0)
                    || projections.iter().any(|(p, r)| (p - c).norm() <= r + 8.0);
                if near_lamp {
                    stats.left_out += 1;
                    continue;
                }
                None
            }
        };
        let mut features = Vec::new();
        features_for(region, line_time_s, tones, &mut features);
        if lamp.is_some() {
            stats.lamp_regions += 1;
        } else {
            stats.other_regions += 1;
        }
        out.push(TrainingSample { features, lamp });
    }
}

fn uniform<R: Rng>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[1] > r[0] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

fn gauss<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    // Box-Muller: one normal deviate.
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    sigma * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Renders windows of the map's lamps as the camera sees them and labels
/// the regions the detector finds in them. Deterministic for a seed, on
/// any number of threads.
pub fn simulate_samples(
    map: &LampMap,
    camera: &CameraInfo,
    cfg: &SampleConfig,
) -> Result<(Vec<TrainingSample>, SampleStats), TrainError> {
    cfg.validate()?;
    let tones = model_tones(map);
    let full = CameraModel::from_info(camera);
    let det_cfg = DetectorConfig::for_camera(camera, Some(map));
    // Validate the detector settings once.
    Detector::new(det_cfg, full)?;
    let lamps = map.lamps();
    let visible: Vec<usize> = (0..lamps.len())
        .filter(|&i| lamps[i].position[2] > cfg.camera_height_m[0] + 0.3)
        .collect();
    if visible.is_empty() {
        return Err(TrainError::NoLamps);
    }
    let total = cfg.samples_per_lamp * visible.len();
    let results: Vec<Result<(Vec<TrainingSample>, SampleStats), TrainError>> = (0..total)
        .into_par_iter()
        .map(|k| {
            let target = visible[k % visible.len()];
            one_window(map, camera, &full, det_cfg, &tones, cfg, target, k as u64)
        })
        .collect();
    let mut samples = Vec::new();
    let mut stats = SampleStats::default();
    for r in results {
        let (s, st) = r?;
        samples.extend(s);
        stats.windows += st.windows;
        stats.lamp_regions += st.lamp_regions;
        stats.other_regions += st.other_regions;
        stats.left_out += st.left_out;
        stats.failed_windows += st.failed_windows;
    }
    Ok((samples, stats))
}

#[allow(clippy::too_many_arguments)]
fn one_window(
    map: &LampMap,
    camera: &CameraInfo,
    full: &CameraModel,
    det_cfg: DetectorConfig,
    tones: &[ModelTone],
    cfg: &SampleConfig,
    target: usize,
    k: u64,
) -> Result<(Vec<TrainingSample>, SampleStats), TrainError> {
    let mut rng = vlp_sim::rng::stream(cfg.seed, vlp_sim::rng::Stream::Trajectory, k);
    let mut stats = SampleStats {
        windows: 1,
        ..SampleStats::default()
    };
    let lamps = map.lamps();
    let target_lamp = &lamps[target];
    let p = Vector3::from(target_lamp.position);
    let z_cam = uniform(&mut rng, cfg.camera_height_m).min(p.z - 0.3);
    // Where the target lamp is to appear, and the heading.
    let (w, h) = (camera.width, camera.height);
    let px = Vector2::new(
        rng.random_range(0.0..f64::from(w) - 1.0),
        rng.random_range(0.0..f64::from(h) - 1.0),
    );
    let yaw = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let Ok(n) = full.unproject(px) else {
        return Ok((Vec::new(), stats));
    };
    let dir = CameraPose::level(Vector3::zeros(), yaw).world_from_camera() * Vector3::new(n.x, n.y, 1.0);
    let position = p - dir * ((p.z - z_cam) / dir.z);
    let pose = CameraPose::level(position, yaw);
    // The window: about eight lamp radii, inside the sensor.
    let depth = p.z - z_cam;
    let r_px = full.fx * 0.5 * target_lamp.diameter / depth;
    let side = (8.0 * r_px).clamp(192.0, f64::from(w.min(h)));
    let jitter = 0.25 * side;
    let u0 = (px.x - side / 2.0 + rng.random_range(-jitter..=jitter))
        .clamp(0.0, f64::from(w) - side)
        .floor();
    let v0 = (px.y - side / 2.0 + rng.random_range(-jitter..=jitter))
        .clamp(0.0, f64::from(h) - side)
        .floor();
    let side_px = side as u32;
    let mut window = *full;
    window.cx -= u0;
    window.cy -= v0;
    window.width = side_px;
    window.height = side_px;
    // The sensor of this sample.
    let mut sensor = cfg.sensor.clone();
    let area = f64::from(side_px).powi(2) / (f64::from(w) * f64::from(h));
    sensor.lamp_level *= uniform(&mut rng, cfg.brightness);
    sensor.speck_rate = uniform(&mut rng, cfg.speck_rate) * area;
    sensor.streak_rate = uniform(&mut rng, cfg.streak_rate) * area;
    sensor.dark_level += uniform(&mut rng, cfg.extra_dark_level);
    sensor.hot_pixel_fraction = uniform(&mut rng, cfg.hot_pixel_fraction);
    sensor.pattern_seed = rng.random();
    let mut sim_lamps = Vec::with_capacity(lamps.len());
    let mut waveforms = Vec::with_capacity(lamps.len());
    for l in lamps {
        let mut pos = Vector3::from(l.position);
        pos.x += gauss(&mut rng, cfg.lamp_position_sigma_m);
        pos.y += gauss(&mut rng, cfg.lamp_position_sigma_m);
        sim_lamps.push(SimLamp {
            shape: l.shape,
            brightness: (1.0 + gauss(&mut rng, 0.05)).max(0.2),
            ..SimLamp::disk(l.id, pos, l.diameter / 2.0)
        });
        // The trained model knows tone lamps; a coded neighbour is drawn
        // lit, unmodulated.
        let Some((f, d)) = l.tone_params() else {
            waveforms.push(Waveform::Steady);
            continue;
        };
        let f = f * (1.0 + cfg.frequency_tolerance * rng.random_range(-1.0..=1.0));
        let d = (d + cfg.duty_tolerance * rng.random_range(-1.0..=1.0)).clamp(0.02, 0.98);
        waveforms.push(Waveform::Tone {
            frequency_hz: f,
            duty: d,
            phase_s: rng.random::<f64>() / f,
            off_level: l.off_level,
        });
    }
    // The lamps' kind and the lens's focus (drawn after the rest, so that a
    // flat, focused configuration draws what it always drew).
    let profile = cfg.profiles[rng.random_range(0..cfg.profiles.len())];
    for l in &mut sim_lamps {
        l.profile = profile;
    }
    sensor.defocus_px = uniform(&mut rng, cfg.defocus_px);
    let projections: Vec<(Vector2<f64>, f64)> = sim_lamps
        .iter()
        .filter_map(|l| {
            let pc = pose.world_to_camera(&l.position);
            let q = window.project(&pc)?;
            Some((q, window.fx * l.radius / pc.z.max(1e-6)))
        })
        .collect();
    let mut renderer = Renderer::new(RendererConfig {
        camera: window,
        line_time_s: camera.line_time_s,
        exposure_time_s: camera.exposure_time_s,
        mount: nalgebra::Rotation3::identity(),
        lamps: sim_lamps,
        sensor,
        seed: cfg.seed ^ k.wrapping_mul(0x9E37_79B9),
    })?;
    let spec = FrameSpec {
        index: k as u32,
        t: 0.0,
        position,
        yaw,
        velocity: Vector3::zeros(),
        yaw_rate: 0.0,
        roll_pitch: [0.0; 2],
        waveforms,
        brightness: Vec::new(),
    };
    let mut img = Gray16::new(0, 0);
    let truth = renderer.render_into(&spec, &mut img)?;
    let mut detector = Detector::new(det_cfg, window)?;
    let det = if cfg.sensor.bit_depth == 8 {
        detector.detect(&img.to_gray8_saturating())
    } else {
        detector.detect(&img)
    };
    let mut out = Vec::new();
    match det {
        Ok(det) => label_regions(
            &det,
            &truth,
            &projections,
            camera.line_time_s,
            tones,
            &mut out,
            &mut stats,
        ),
        Err(_) => stats.failed_windows += 1,
    }
    Ok((out, stats))
}
