//! The vlp pipeline: one frame in, the camera's pose out.
//!
//! Conventions are the contract's (`interfaces.md` §1): world frame `map`
//! (z up), OpenCV camera frame, `world_from_camera = Rz(yaw) * mount`,
//! pixels with the centre of pixel (0, 0) at (0, 0). The reported position
//! is the camera's optical centre.
//!
//! A frame flows through [`Locator::locate`]:
//! detection ([`vlp_vision::Detector`]) -> recognition (a
//! [`vlp_recognize::LedClassifier`]) -> positioning (a
//! [`vlp_geom::PositionSolver`]) -> plausibility checks. Every stage's time
//! is measured; every refusal says why.

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Vector2, Vector3};
use vlp_core::{CameraInfo, Frame, LampMap};
use vlp_geom::{
    CameraModel, DoubleLed, LampObservation, LeastSquares, PairChoice, PoseSolution, PositionSolver, SolveError,
    SolverConfig, mount_from_rotation_vector,
};
use vlp_recognize::{LedClassifier, Proximity, ProximityConfig, Recognition};
use vlp_vision::{DetectError, Detections, Detector, DetectorConfig, LampRegion};

pub mod measure;
mod record;
pub mod tracking;
pub use tracking::{FrameMode, TrackedFrame, TrackedLamp, TrackingConfig, TrackingLocator};

/// Which positioning method to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// All recognised lamps by least squares on the reprojection error
    /// (every lamp, a covariance and a consistency test; the default).
    #[default]
    LeastSquares,
    /// The seed's double-LED algorithm on the pair of recognised lamps
    /// farthest apart in the image.
    Pair,
}

/// Settings of the locator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocatorConfig {
    /// Detection.
    pub detector: DetectorConfig,
    /// Recognition gates of the proximity recogniser.
    pub proximity: ProximityConfig,
    /// Positioning method.
    pub method: Method,
    /// Height of the optical centre above the floor, metres, when known.
    pub height: Option<f64>,
    /// Chi-square gate of the least-squares consistency test (sigmas).
    pub consistency_sigma: f64,
    /// Accept a lamp's apparent radius within this factor of the radius
    /// its distance predicts (a check on recognition without redundancy).
    pub radius_tolerance: f64,
    /// Standard deviation of the map's lamp positions, metres (survey
    /// error); enters each lamp's weight and the consistency test.
    pub lamp_position_sigma_m: f64,
    /// Standard deviation of the camera model's projection, pixels (what
    /// calibration leaves: principal point, focal length, distortion).
    pub calibration_sigma_px: f64,
}

impl LocatorConfig {
    /// Defaults for a camera and map.
    pub fn new(camera: &CameraInfo, map: &LampMap) -> Self {
        Self {
            detector: DetectorConfig::for_camera(camera, Some(map)),
            proximity: ProximityConfig::default(),
            method: Method::default(),
            height: None,
            consistency_sigma: 4.0,
            radius_tolerance: 1.4,
            lamp_position_sigma_m: 0.003,
            calibration_sigma_px: 0.5,
        }
    }
}

/// A lamp that was recognised in the frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RecognisedLed {
    /// LED-ID.
    pub id: u16,
    /// Centre, distorted pixels (as measured in the frame).
    pub centre_px: Vector2<f64>,
    /// Standard deviation of the centre's measurement, pixels.
    pub centre_sigma_px: f64,
    /// Apparent radius, pixels.
    pub radius_px: f64,
    /// True when the frame's edge cuts the lamp.
    pub clipped: bool,
    /// Recognition confidence (0..1).
    pub confidence: f64,
    /// Used by the position solver (false: rejected as inconsistent).
    pub used: bool,
    /// The tone its stripes read.
    pub tone: MeasuredTone,
    /// How bright it shines lit: its stripes' on level, sample units (a
    /// resolved lamp's image is as bright near as far, so that a lamp's
    /// sightings can be compared over time).
    pub level: f64,
    /// True when it saturates the sensor: `level` is then the waveform's
    /// fit reaching past the ceiling, only a bound.
    pub saturated: bool,
}

/// A lamp's tone as its stripes read it, with its uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredTone {
    /// Hertz.
    pub frequency_hz: f64,
    /// Standard deviation, hertz.
    pub frequency_sigma_hz: f64,
    /// On fraction.
    pub duty: f64,
    /// Standard deviation of the duty.
    pub duty_sigma: f64,
}

impl MeasuredTone {
    /// The tone of a region's stripes for a camera of this line time.
    pub fn of(region: &LampRegion, line_time_s: f64) -> Self {
        let s = &region.stripes;
        Self {
            frequency_hz: s.frequency_hz(line_time_s),
            frequency_sigma_hz: s.frequency_sigma_hz(line_time_s),
            duty: s.duty,
            duty_sigma: s.duty_sigma,
        }
    }
}

impl RecognisedLed {
    /// Lamp `id` seen as `region` (not yet used by a solver), by a camera
    /// of this line time.
    pub fn from_region(id: u16, confidence: f64, region: &LampRegion, line_time_s: f64) -> Self {
        Self {
            id,
            centre_px: region.centre_px,
            centre_sigma_px: region.centre_sigma_px,
            radius_px: region.radius_px,
            clipped: region.clipped,
            confidence,
            used: false,
            tone: MeasuredTone::of(region, line_time_s),
            level: region.stripes.on_level,
            saturated: region.stripe_config.ceiling.is_finite(),
        }
    }
}

/// A lamp-like region the recogniser would not name.
#[derive(Debug, Clone, PartialEq)]
pub struct UnknownRegion {
    /// Centre, distorted pixels.
    pub centre_px: Vector2<f64>,
    /// Apparent radius, pixels.
    pub radius_px: f64,
    /// Why it is unknown.
    pub reason: String,
    /// The tone its stripes read.
    pub tone: MeasuredTone,
    /// How bright it shines lit, sample units ([`RecognisedLed::level`]).
    pub level: f64,
    /// True when it saturates the sensor.
    pub saturated: bool,
}

/// Time spent per stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTiming {
    /// Detection (coarse grid, regions, outlines, stripes).
    pub detect: Duration,
    /// Recognition.
    pub recognize: Duration,
    /// Positioning.
    pub solve: Duration,
}

/// A located frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Located {
    /// The pose and its quality.
    pub pose: PoseSolution,
    /// The recognised lamps (`used` says which the pose rests on: all of
    /// them for least squares, the pair for the double-LED method).
    pub leds: Vec<RecognisedLed>,
    /// Lamps recognised but left out as inconsistent with the others (their
    /// identity is doubtful: a misread tone, a lamp moved since the survey).
    pub rejected: Vec<RecognisedLed>,
    /// Lamp-like regions the recogniser would not name, with the reason.
    pub unknown: Vec<UnknownRegion>,
    /// Time per stage.
    pub timing: StageTiming,
}

/// The recognised lamps of a frame ([`Locator::observe`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The recognised lamps (`used` is false: nothing was solved).
    pub leds: Vec<RecognisedLed>,
    /// Why each other lamp-like region was not recognised.
    pub unknown: Vec<UnknownRegion>,
    /// Lamp-like regions found.
    pub regions: usize,
    /// Time per stage (`solve` is zero).
    pub timing: StageTiming,
}

/// Why a frame could not be located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocateError {
    /// Detection refused the frame.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// Too few lamps were recognised.
    #[error("{recognised} recognised lamp(s), at least 2 needed ({regions} lamp region(s) found{details})")]
    TooFewLamps {
        /// Lamps recognised.
        recognised: usize,
        /// Lamp-like regions found.
        regions: usize,
        /// What the other regions were.
        details: String,
        /// The one lamp recognised, as a sighting a filter that carries the
        /// heading can fix the position from.
        single: Option<Box<LampSighting>>,
    },
    /// The solver refused.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// The pose contradicts what the lamps look like.
    #[error("implausible pose: {0}")]
    Implausible(String),
    /// A setting is out of range.
    #[error("{0}")]
    Config(String),
}

/// A frame of three lamps or more whose pose, solved with the filter's
/// motion correction, misfits its lamps by more than this (pixels, RMS) is
/// solved again standing still, and the still pose kept where its
/// reprojection error is below `STILL_FITS_BETTER` of the corrected one's.
/// Both margins keep a moving robot's correction against the noise of a
/// good fit (hundredths to tenths of a pixel); a correction from a turn
/// rate learnt of a jump misfits by more (0.87 px on the seed's grid,
/// where standing still fits to 0.005 px).
const CORRECTION_MISFIT_PX: f64 = 0.3;
const STILL_FITS_BETTER: f64 = 0.5;

/// One recognised lamp seen from the camera: where it is and the level
/// ray to it. With the camera's heading and height, it fixes the
/// position: `lamp_xy = camera_xy + h * Rz(yaw) * level_ray`, `h` the
/// lamp's height above the camera.
#[derive(Debug, Clone, PartialEq)]
pub struct LampSighting {
    /// LED-ID.
    pub id: u16,
    /// The lamp's position (the map's), metres, corrected for the
    /// camera's motion while its row was exposed.
    pub lamp_in_world: Vector3<f64>,
    /// The ray in the level mount's frame, scaled to unit height.
    pub level_ray: Vector2<f64>,
    /// Standard deviation of each of the ray's components (its centre's,
    /// the lamp's survey and the calibration's, over the focal length).
    pub ray_sigma: f64,
    /// The lamp as recognised: its image point and tone.
    pub led: RecognisedLed,
}

/// What detection found besides the lamps recognised (for the refusal's
/// message).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Found {
    /// Lamp-like regions.
    pub regions: usize,
    /// Bright regions that are not lamps.
    pub rejected: usize,
}

/// How the camera moves while a frame is read out (world frame), for the
/// rolling shutter: row `r` sees the scene `(r - mid) * line_time` seconds
/// from the frame's time, from where the camera is then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraMotion {
    /// Velocity of the optical centre, m/s.
    pub velocity_m_s: [f64; 2],
    /// Turn rate about world +z, rad/s.
    pub yaw_rate_rad_s: f64,
}

/// The pipeline for one camera and map; clone it for each worker thread.
#[derive(Clone)]
pub struct Locator {
    cfg: LocatorConfig,
    detector: Detector,
    classifier: Arc<dyn LedClassifier>,
    map: LampMap,
    solver: SolverConfig,
    /// The camera's fixed mount (the solver's is this under the robot's
    /// tilt).
    mount: nalgebra::Rotation3<f64>,
    /// Standard deviation of the tilt given (roll and pitch each), radians.
    tilt_sigma_rad: f64,
    line_time_s: f64,
    middle_row: f64,
    motion: Option<CameraMotion>,
}

impl std::fmt::Debug for Locator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Locator")
            .field("cfg", &self.cfg)
            .field("classifier", &self.classifier.name())
            .finish_non_exhaustive()
    }
}

/// Whether two regions lie closer than one lamp's image allows two images
/// of one lamp to be (the gap between their outlines less than the larger
/// radius): pieces of a single image, not the lamp and its reflection.
fn pieces_of_one_image(a: &LampRegion, b: &LampRegion) -> bool {
    let gap = (a.centre_px - b.centre_px).norm() - a.extent_px() - b.extent_px();
    gap < a.radius_px.max(b.radius_px)
}

impl Locator {
    /// A locator with the proximity recogniser.
    pub fn new(map: LampMap, camera: &CameraInfo, cfg: LocatorConfig) -> Result<Self, LocateError> {
        let classifier = Proximity::new(&map, camera, cfg.proximity).map_err(|e| LocateError::Config(e.to_string()))?;
        Self::with_classifier(map, camera, cfg, Arc::new(classifier))
    }

    /// A locator with a recogniser of the caller's choice.
    pub fn with_classifier(
        map: LampMap,
        camera: &CameraInfo,
        cfg: LocatorConfig,
        classifier: Arc<dyn LedClassifier>,
    ) -> Result<Self, LocateError> {
        let model = CameraModel::from_info(camera);
        let detector = Detector::new(cfg.detector, model)?;
        if let Some(h) = cfg.height
            && !h.is_finite()
        {
            return Err(LocateError::Config(format!("height {h} is not a number")));
        }
        for (name, v) in [
            ("lamp position sigma", cfg.lamp_position_sigma_m),
            ("calibration sigma", cfg.calibration_sigma_px),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(LocateError::Config(format!("{name} {v} must be a number >= 0")));
            }
        }
        if !(cfg.radius_tolerance > 1.0) {
            return Err(LocateError::Config(format!(
                "radius tolerance {} must exceed 1",
                cfg.radius_tolerance
            )));
        }
        let mut solver = SolverConfig::new(0.5 * (model.fx + model.fy));
        solver.mount = camera
            .mount_rotation
            .map_or_else(nalgebra::Rotation3::identity, mount_from_rotation_vector);
        solver.height = cfg.height;
        solver.consistency_sigma = cfg.consistency_sigma;
        Ok(Self {
            cfg,
            detector,
            classifier,
            map,
            mount: solver.mount,
            tilt_sigma_rad: 0.0,
            solver,
            line_time_s: camera.line_time_s,
            middle_row: (f64::from(camera.height) - 1.0) / 2.0,
            motion: None,
        })
    }

    /// The camera's motion during the next frames (from a tracker), or
    /// `None` for a camera at rest: each lamp is then seen from where the
    /// camera is when its row is exposed, and the pose is that at the
    /// frame's time (the exposure midpoint of the middle row).
    pub fn set_motion(&mut self, motion: Option<CameraMotion>) {
        self.motion = motion;
    }

    /// The robot's roll and pitch for the next frames, radians (an IMU's;
    /// zero on a level floor), each known to `sigma_rad`: the camera is
    /// seen as `world_from_camera = Rz(yaw) Ry(pitch) Rx(roll) mount`, so
    /// each lamp's ray is levelled by the tilt before the pose is solved.
    /// A tilt error moves every lamp's ray alike, so the pose by the
    /// lamps' height above the camera times it: that enters the pose's
    /// covariance whole (averaging over lamps would not shrink it).
    pub fn set_tilt(&mut self, roll_rad: f64, pitch_rad: f64, sigma_rad: f64) {
        self.solver.mount = nalgebra::Rotation3::from_euler_angles(roll_rad, pitch_rad, 0.0) * self.mount;
        self.tilt_sigma_rad = sigma_rad.max(0.0);
    }

    /// The settings.
    pub fn config(&self) -> &LocatorConfig {
        &self.cfg
    }

    /// The detector.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// The recogniser.
    pub fn classifier(&self) -> &dyn LedClassifier {
        self.classifier.as_ref()
    }

    /// The camera's fixed tilt in its mount (identity without one).
    pub fn mount(&self) -> nalgebra::Rotation3<f64> {
        self.solver.mount
    }

    /// The map.
    pub fn map(&self) -> &LampMap {
        &self.map
    }

    /// The camera's line time, seconds.
    pub fn line_time_s(&self) -> f64 {
        self.line_time_s
    }

    /// Where lamp `id` appears from `pose`: its centre (distorted pixels)
    /// and apparent radius (pixels); `None` for a lamp not in the map or
    /// not in front of the camera.
    pub fn project_lamp(&self, pose: &PoseSolution, id: u16) -> Option<(Vector2<f64>, f64)> {
        let lamp = self.map.get(id)?;
        let cam = vlp_geom::CameraPose {
            position: pose.position,
            yaw: pose.yaw,
            mount: self.solver.mount,
        };
        let p = cam.world_to_camera(&Vector3::from(lamp.position));
        let px = self.detector.model().project(&p)?;
        Some((px, self.solver.focal_px * 0.5 * lamp.diameter / p.z))
    }

    /// Detection alone (for tools that look at regions).
    pub fn detect(&mut self, frame: &Frame) -> Result<Detections, DetectError> {
        match frame {
            Frame::Gray8(img) => self.detector.detect(img),
            Frame::Gray16(img) => self.detector.detect(img),
        }
    }

    /// Detection and recognition without positioning: the lamps a frame
    /// shows, for calibration (which fits its own model to them).
    pub fn observe(&mut self, frame: &Frame) -> Result<Observed, LocateError> {
        let t0 = Instant::now();
        let det = self.detect(frame)?;
        let t1 = Instant::now();
        let (leds, _, unknown) = self.recognise(&det.regions);
        Ok(Observed {
            leds,
            unknown,
            regions: det.regions.len(),
            timing: StageTiming {
                detect: t1 - t0,
                recognize: t1.elapsed(),
                solve: Duration::ZERO,
            },
        })
    }

    /// Locates one frame.
    pub fn locate(&mut self, frame: &Frame) -> Result<Located, LocateError> {
        let t0 = Instant::now();
        let det = self.detect(frame)?;
        self.locate_detections(&det, t0.elapsed())
    }

    /// Locates a frame from its detections (made by a locator with the
    /// same camera and detector settings): for tools that try several maps
    /// or solvers on one frame. `detect_time` is reported as the
    /// detection stage's time.
    pub fn locate_detections(&mut self, det: &Detections, detect_time: Duration) -> Result<Located, LocateError> {
        let t1 = Instant::now();
        let (leds, regions, unknown_reasons) = self.recognise(&det.regions);
        let recognize = t1.elapsed();
        self.locate_recognised(
            leds,
            &regions,
            unknown_reasons,
            Found {
                regions: det.regions.len(),
                rejected: det.rejected.len(),
            },
            detect_time,
            recognize,
        )
    }

    /// Positions the camera on lamps already recognised (by the tracker,
    /// [`tracking`]), each with its region.
    pub(crate) fn locate_recognised(
        &mut self,
        leds: Vec<RecognisedLed>,
        regions: &[&LampRegion],
        unknown_reasons: Vec<UnknownRegion>,
        found: Found,
        detect_time: Duration,
        recognize_time: Duration,
    ) -> Result<Located, LocateError> {
        let t2 = Instant::now();
        if leds.len() < 2 {
            let mut details = String::new();
            if !unknown_reasons.is_empty() {
                let reasons: Vec<&str> = unknown_reasons.iter().map(|u| u.reason.as_str()).collect();
                details = format!("; unrecognised: {}", reasons.join("; "));
            }
            if found.rejected > 0 {
                details.push_str(&format!("; {} bright region(s) that are not lamps", found.rejected));
            }
            let single = match leds.as_slice() {
                [_] => {
                    let (obs, _) = self.observations(&leds, regions, self.motion);
                    obs.first().zip(leds.first()).and_then(|(o, led)| {
                        let level_ray = vlp_geom::solve::level_ray(&self.solver.mount, o.ray_in_camera).ok()?;
                        Some(Box::new(LampSighting {
                            id: o.id,
                            lamp_in_world: o.lamp_in_world,
                            level_ray,
                            ray_sigma: (o.sigma_px / self.solver.focal_px).hypot(self.tilt_sigma_rad),
                            led: led.clone(),
                        }))
                    })
                }
                _ => None,
            };
            return Err(LocateError::TooFewLamps {
                recognised: leds.len(),
                regions: found.regions,
                details,
                single,
            });
        }
        let (mut observations, mut used_regions) = self.observations(&leds, regions, self.motion);
        let mut pose = match self.solve(&observations) {
            // The rows' motion correction comes from the filter; after a
            // jump (a robot lifted or bumped, frames of separate places)
            // its velocity is wrong, and corrected with it lamps that agree
            // disagree, so no frame is measured that could put it right.
            // Such a frame is solved again as the camera standing still.
            Err(LocateError::Solve(SolveError::Inconsistent { .. })) if self.motion.is_some() => {
                (observations, used_regions) = self.observations(&leds, regions, None);
                self.solve(&observations)?
            }
            // Three lamps or more can say which fits them: the correction,
            // or none (a velocity learnt from a jump fits worse than the
            // camera standing still, and would bias the pose it corrects).
            Ok(moving) if self.motion.is_some() && moving.lamps_used.len() >= 3 => {
                let (still_obs, still_regions) = self.observations(&leds, regions, None);
                match self.solve(&still_obs) {
                    Ok(still)
                        if still.lamps_used.len() >= moving.lamps_used.len()
                            && moving.reprojection_rms_px > CORRECTION_MISFIT_PX
                            && still.reprojection_rms_px < STILL_FITS_BETTER * moving.reprojection_rms_px =>
                    {
                        (observations, used_regions) = (still_obs, still_regions);
                        still
                    }
                    _ => moving,
                }
            }
            other => other?,
        };
        if let Some((k, why)) = self.radius_outlier(&pose, &observations, &used_regions) {
            // One lamp whose image size disagrees with its distance: a
            // region misread (an LED array's ragged outline, a lamp merged
            // with its neighbour) or a wrong ID. The others place the camera
            // without it, and must then agree on their own sizes.
            if observations.len() < 3 {
                return Err(LocateError::Implausible(why));
            }
            let id = observations.remove(k).id;
            used_regions.remove(k);
            pose = self.solve(&observations)?;
            if let Some((_, why)) = self.radius_outlier(&pose, &observations, &used_regions) {
                return Err(LocateError::Implausible(why));
            }
            pose.lamps_rejected.push(id);
        }
        if self.tilt_sigma_rad > 0.0 && !observations.is_empty() {
            let above = observations.iter().map(|o| o.lamp_in_world.z).sum::<f64>() / observations.len() as f64
                - pose.position.z;
            let v = (above * self.tilt_sigma_rad).powi(2);
            pose.covariance[(0, 0)] += v;
            pose.covariance[(1, 1)] += v;
        }
        let t3 = Instant::now();
        let (leds, rejected): (Vec<RecognisedLed>, Vec<RecognisedLed>) = leds
            .into_iter()
            .map(|mut l| {
                l.used = pose.lamps_used.contains(&l.id);
                l
            })
            .partition(|l| !pose.lamps_rejected.contains(&l.id));
        Ok(Located {
            pose,
            leds,
            rejected,
            unknown: unknown_reasons,
            timing: StageTiming {
                detect: detect_time,
                recognize: recognize_time,
                solve: t3 - t2,
            },
        })
    }

    /// Each recognised lamp with its observation (the map holds every
    /// recognised ID: `recognise` turned unknown IDs into unknowns), each
    /// ray corrected for the camera's `motion` while its row was exposed.
    fn observations<'r>(
        &self,
        leds: &[RecognisedLed],
        regions: &[&'r LampRegion],
        motion: Option<CameraMotion>,
    ) -> (Vec<LampObservation>, Vec<&'r LampRegion>) {
        let mut observations = Vec::with_capacity(leds.len());
        let mut used_regions = Vec::with_capacity(leds.len());
        for (led, &region) in leds.iter().zip(regions) {
            let Some(lamp) = self.map.get(led.id) else { continue };
            // The lamp's survey error seen from its distance, which the
            // apparent radius gives before any pose is known.
            let depth = self.solver.focal_px * 0.5 * lamp.diameter / region.radius_px.max(1.0);
            let survey_px = self.solver.focal_px * self.cfg.lamp_position_sigma_m / depth;
            let sigma_px =
                (region.centre_sigma_px.powi(2) + survey_px.powi(2) + self.cfg.calibration_sigma_px.powi(2)).sqrt();
            let (mut lamp_in_world, mut ray) = (Vector3::from(lamp.position), region.ray);
            if let Some(m) = motion {
                // The lamp's row was exposed `dt` from the frame's time:
                // the camera had moved by v dt (as if the lamp had moved
                // by -v dt) and turned by w dt about the vertical (its ray
                // turned by w dt in a level camera's frame).
                let dt = (region.centre_px.y - self.middle_row) * self.line_time_s;
                lamp_in_world -= Vector3::new(m.velocity_m_s[0], m.velocity_m_s[1], 0.0) * dt;
                let (sn, cs) = (m.yaw_rate_rad_s * dt).sin_cos();
                ray = Vector2::new(cs * ray.x - sn * ray.y, sn * ray.x + cs * ray.y);
            }
            observations.push(LampObservation {
                id: led.id,
                lamp_in_world,
                ray_in_camera: ray,
                sigma_px,
            });
            used_regions.push(region);
        }
        (observations, used_regions)
    }

    /// Recognises the regions; a lamp claimed by two regions keeps the
    /// clearly brighter one (a reflection is dimmer) or neither.
    pub(crate) fn recognise<'r>(
        &self,
        regions: &'r [LampRegion],
    ) -> (Vec<RecognisedLed>, Vec<&'r LampRegion>, Vec<UnknownRegion>) {
        let mut found: Vec<(RecognisedLed, &'r LampRegion)> = Vec::new();
        let mut unknown = Vec::new();
        let unknown_region = |region: &LampRegion, reason: String| UnknownRegion {
            centre_px: region.centre_px,
            radius_px: region.radius_px,
            reason,
            tone: MeasuredTone::of(region, self.line_time_s),
            level: region.stripes.on_level,
            saturated: region.stripe_config.ceiling.is_finite(),
        };
        for region in regions {
            match self.classifier.classify(region) {
                Recognition::Lamp { id, confidence } if self.map.get(id).is_some() => found.push((
                    RecognisedLed::from_region(id, confidence, region, self.line_time_s),
                    region,
                )),
                Recognition::Lamp { id, .. } => {
                    unknown.push(unknown_region(region, format!("lamp {id} is not in the map")))
                }
                Recognition::Unknown { reason } => unknown.push(unknown_region(region, reason)),
            }
        }
        let power = |r: &LampRegion| r.stripes.on_level * r.radius_px * r.radius_px;
        let mut keep = vec![true; found.len()];
        for i in 0..found.len() {
            for j in i + 1..found.len() {
                if found[i].0.id != found[j].0.id {
                    continue;
                }
                let (id, pi, pj) = (found[i].0.id, power(found[i].1), power(found[j].1));
                let neither = if pieces_of_one_image(found[i].1, found[j].1) {
                    // A lamp's image split in two (a dark band across a
                    // dim, blurred lamp): each piece's centre is that of a
                    // piece, not the lamp's, whichever is brighter.
                    format!("a piece of lamp {id}'s image, split in two")
                } else if pi >= 1.5 * pj {
                    keep[j] = false;
                    continue;
                } else if pj >= 1.5 * pi {
                    keep[i] = false;
                    continue;
                } else {
                    format!("two regions look like lamp {id}")
                };
                keep[i] = false;
                keep[j] = false;
                for k in [i, j] {
                    unknown.push(unknown_region(found[k].1, neither.clone()));
                }
            }
        }
        let (leds, regs) = found.into_iter().zip(keep).filter_map(|(f, k)| k.then_some(f)).unzip();
        (leds, regs, unknown)
    }

    /// The pose from the observations, by the configured method.
    fn solve(&self, observations: &[LampObservation]) -> Result<PoseSolution, LocateError> {
        Ok(match self.cfg.method {
            Method::LeastSquares => LeastSquares { config: self.solver }.solve(observations)?,
            Method::Pair => DoubleLed {
                config: self.solver,
                pair: PairChoice::Widest,
            }
            .solve(observations)?,
        })
    }

    /// The used lamp whose apparent radius is furthest from the radius its
    /// distance in the solved pose predicts (`f * r / Zc`, exact for a disk
    /// parallel to the image plane), beyond the tolerance: its index and
    /// why. Catches wrong identities that no redundancy can.
    fn radius_outlier(
        &self,
        pose: &PoseSolution,
        observations: &[LampObservation],
        regions: &[&LampRegion],
    ) -> Option<(usize, String)> {
        let cam = vlp_geom::CameraPose {
            position: pose.position,
            yaw: pose.yaw,
            mount: self.solver.mount,
        };
        let mut worst: Option<(usize, f64, String)> = None;
        for (k, (o, r)) in observations.iter().zip(regions).enumerate() {
            if !pose.lamps_used.contains(&o.id) || r.clipped {
                continue;
            }
            let Some(lamp) = self.map.get(o.id) else { continue };
            let depth = cam.world_to_camera(&o.lamp_in_world).z;
            let expected = self.solver.focal_px * 0.5 * lamp.diameter / depth;
            let ratio = r.radius_px / expected;
            let off = ratio.ln().abs();
            if !(ratio < self.cfg.radius_tolerance && ratio > 1.0 / self.cfg.radius_tolerance)
                && worst.as_ref().is_none_or(|(_, o, _)| off > *o)
            {
                let why = format!(
                    "lamp {} looks {:.1} px in radius, its distance in the solved pose predicts {:.1} px",
                    o.id, r.radius_px, expected
                );
                worst = Some((k, off, why));
            }
        }
        worst.map(|(k, _, why)| (k, why))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::Vector2;
    use vlp_vision::{Outline, RowProfile, StripeConfig};

    fn disk(u: f64, v: f64, radius_px: f64) -> LampRegion {
        let profile = RowProfile {
            rows: (0..8).map(f64::from).collect(),
            values: (0..8).map(|k| f64::from(k % 2) * 100.0).collect(),
            chips: false,
        };
        LampRegion {
            centre_px: Vector2::new(u, v),
            ray: Vector2::zeros(),
            centre_sigma_px: 0.1,
            radius_px,
            outline: Outline::Circle,
            outline_rms_px: 0.1,
            edge_points: 40,
            bbox: [0, 0, 1, 1],
            clipped: false,
            stripes: vlp_vision::stripes::unmeasured(&profile).unwrap(),
            profile,
            stripe_config: StripeConfig {
                exposure_rows: 1.0,
                min_period_rows: 3.0,
                max_period_rows: 40.0,
                ceiling: f64::INFINITY,
            },
        }
    }

    #[test]
    fn regions_a_radius_apart_are_pieces_of_one_image() {
        // The halves of a real photo's dim lamp, 23 px apart at their rims.
        let (top, bottom) = (disk(3650.8, 3523.5, 23.5), disk(3658.2, 3597.4, 27.4));
        assert!(pieces_of_one_image(&top, &bottom) && pieces_of_one_image(&bottom, &top));
        // Two lamps' images further apart than either's radius are not.
        assert!(!pieces_of_one_image(
            &disk(100.0, 100.0, 20.0),
            &disk(100.0, 165.0, 20.0)
        ));
    }
}
