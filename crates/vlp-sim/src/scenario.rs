//! Scenarios: a plant (lamp map), a camera, how the real installation
//! differs from the nominal files, a sensor and a trajectory; resolved into
//! the frames the renderer draws. A scenario is a TOML file (`scenario.toml`)
//! or one of the built-ins ([`crate::builtin()`]).

use std::f64::consts::{PI, TAU};
use std::path::Path;

use nalgebra::{Vector2, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use vlp_core::{CameraInfo, FormatError, LampMap, Origin};
use vlp_geom::{CameraModel, mount_from_rotation_vector};

use crate::fault::LampFault;
use crate::lamp::RadianceProfile;
use crate::render::{FrameSpec, RendererConfig, SimLamp};
use crate::rng::{Stream, stream};
use crate::sensor::SensorConfig;
use crate::waveform::Waveform;

/// The nominal camera: what the user's `camera.yaml` says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// `camera_name`.
    pub name: String,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Focal length, pixels.
    pub fx: f64,
    /// Focal length, pixels.
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    /// Principal point, pixels.
    pub cy: f64,
    /// plumb_bob `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// Seconds between row starts.
    pub line_time: f64,
    /// Seconds each row integrates.
    pub exposure_time: f64,
}

impl CameraSpec {
    /// The camera file of this spec.
    pub fn to_info(&self) -> Result<CameraInfo, FormatError> {
        CameraInfo::new(
            self.name.clone(),
            self.width,
            self.height,
            self.fx,
            self.fy,
            self.cx,
            self.cy,
            self.distortion,
            self.line_time,
            self.exposure_time,
        )
    }

    /// The spec of a camera file (its mount rotation, if any, is ignored:
    /// the scenario's installation says how the camera really sits).
    pub fn from_info(info: &CameraInfo) -> Self {
        Self {
            name: info.name.clone(),
            width: info.width,
            height: info.height,
            fx: info.fx(),
            fy: info.fy(),
            cx: info.cx(),
            cy: info.cy(),
            distortion: info.distortion,
            line_time: info.line_time_s,
            exposure_time: info.exposure_time_s,
        }
    }
}

/// How the real installation differs from the nominal files: the errors
/// that calibration has to find.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Installation {
    /// Seed of the installation's own random errors (each lamp's position,
    /// brightness and tone tolerances); the scenario's `seed` when absent.
    /// Recordings of one plant (calibration and evaluation) share it, as
    /// they share its lamps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// True principal point minus nominal, pixels `[du, dv]`.
    pub principal_point_offset_px: [f64; 2],
    /// The camera's tilt in its mount, rotation vector, radians.
    pub mount_rotation: [f64; 3],
    /// Relative error of the nominal focal length: true = nominal * (1 + e).
    pub focal_length_error: f64,
    /// True plumb_bob coefficients minus nominal `[k1, k2, p1, p2, k3]`.
    pub distortion_error: [f64; 5],
    /// Standard deviation of each lamp's true x and y about the map, metres.
    pub lamp_position_sigma: f64,
    /// Standard deviation of each lamp's true z about the map, metres.
    pub lamp_height_sigma: f64,
    /// Relative standard deviation of each lamp's brightness.
    pub lamp_brightness_sigma: f64,
    /// Relative standard deviation of each lamp's true tone frequency about
    /// the map's (its oscillator's tolerance).
    pub lamp_frequency_sigma: f64,
    /// Standard deviation of each lamp's true duty cycle about the map's
    /// (driver rise and fall times), absolute.
    pub lamp_duty_sigma: f64,
    /// The radiance profile of every lamp that `lamps` does not give one.
    #[serde(skip_serializing_if = "is_flat")]
    pub lamp_profile: RadianceProfile,
    /// Each lamp's driver is off its nominal tone by a fixed offset, drawn
    /// uniformly within this fraction of the lamp's tolerance band (the
    /// map's), in frequency and in duty: 1 reaches the band's edges.
    #[serde(skip_serializing_if = "is_zero")]
    pub lamp_tone_offset: f64,
    /// Lamps that differ from the rest.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub lamps: Vec<LampInstallation>,
}

/// One lamp's own installation: its profile and its driver's exact tone
/// offset, where given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LampInstallation {
    /// The lamp's id in the map.
    pub id: u16,
    /// Its radiance profile.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub profile: Option<RadianceProfile>,
    /// Its real frequency relative to the map's: `f * (1 + offset)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_offset: Option<f64>,
    /// Its real duty minus the map's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty_offset: Option<f64>,
    /// How it fails while the recording runs, if it does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<LampFault>,
}

fn is_flat(p: &RadianceProfile) -> bool {
    *p == RadianceProfile::Flat
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A fixed heading, or a random one per frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Heading {
    /// Radians.
    Fixed(f64),
    /// `"random"`: uniform in (-pi, pi], a new one each frame.
    Random(String),
}

/// Where the camera goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trajectory {
    /// A grid of stops, several frames at each (the seed's 6 x 6 x 12).
    Grid {
        /// First and last x, metres.
        x: [f64; 2],
        /// First and last y, metres.
        y: [f64; 2],
        /// Points along x.
        nx: u32,
        /// Points along y.
        ny: u32,
        /// Frames at each point.
        frames_per_point: u32,
        /// Height of the optical centre, metres.
        z: f64,
        /// Heading of each frame.
        yaw: Heading,
    },
    /// Turning on the spot in equal steps (the seed's rotation method).
    Rotation {
        /// Position, metres.
        at: [f64; 2],
        /// Height of the optical centre, metres.
        z: f64,
        /// First heading, radians.
        yaw_start: f64,
        /// Step, radians.
        yaw_step: f64,
        /// Frames.
        count: u32,
        /// Where the optical centre sits relative to the turning axis, in
        /// the robot's frame `[forward, left]`, metres: a robot turns about
        /// the midpoint of its wheels, which no mount puts exactly under the
        /// lens. The camera's position at heading `yaw` is
        /// `at + Rz(yaw) * lever_arm`.
        #[serde(default)]
        lever_arm: [f64; 2],
    },
    /// Frames at one known spot at random headings (the dispersion method).
    Dispersion {
        /// Position, metres.
        at: [f64; 2],
        /// Height of the optical centre, metres.
        z: f64,
        /// Frames.
        count: u32,
    },
    /// Driving along a smooth curve through waypoints at constant speed,
    /// facing the direction of travel; one frame every `1 / frame_rate` s.
    Path {
        /// Waypoints `[x, y]`, metres (at least 2).
        waypoints: Vec<[f64; 2]>,
        /// Height of the optical centre, metres.
        z: f64,
        /// Metres per second.
        speed: f64,
        /// Heading relative to the direction of travel, radians (0: the
        /// camera faces forward).
        #[serde(default)]
        yaw_offset: f64,
    },
    /// Explicit poses `[x, y, z, yaw]`, static.
    Poses {
        /// The poses.
        poses: Vec<[f64; 4]>,
    },
}

/// The wheel odometry the robot reports while it drives a `path`
/// (contract §7): its pose in its own `odom` frame, which starts where the
/// robot starts and drifts from the world as the errors add up. With it,
/// the path's waypoints are the odometry's reference point (the midpoint
/// of the wheels), and the camera rides `camera_offset` from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometrySpec {
    /// Samples per second.
    #[serde(default = "default_odometry_rate")]
    pub rate: f64,
    /// Relative error of the distance: the wheels report `1 + scale_error`
    /// times the distance driven (a tyre worn or inflated).
    #[serde(default)]
    pub scale_error: f64,
    /// A constant error of the turn rate, rad/s (wheel slip, a wheel base
    /// off its nominal).
    #[serde(default)]
    pub yaw_rate_bias: f64,
    /// Random walk of the distance, metres per square root of a metre
    /// driven.
    #[serde(default)]
    pub distance_noise: f64,
    /// Random walk of the heading, radians per square root of a metre
    /// driven.
    #[serde(default)]
    pub yaw_noise: f64,
    /// The camera's optical centre from the odometry's reference point,
    /// `[forward, left]` metres in the robot's frame (`vlp track
    /// --camera-offset`).
    #[serde(default)]
    pub camera_offset: [f64; 2],
}

fn default_odometry_rate() -> f64 {
    50.0
}

/// The floor a `path` runs over: ramps, and an unevenness that rolls the
/// robot (contract §7: `world_from_base = Rz(yaw) Ry(pitch) Rx(roll)`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorSpec {
    /// Ramps `[start, length, slope]`: where each begins along the path
    /// and how long it is, metres of path, and its slope, degrees (positive
    /// uphill, nose up).
    #[serde(default)]
    pub ramps: Vec<[f64; 3]>,
    /// Amplitude of the robot's roll, degrees: a sine along the path.
    #[serde(default)]
    pub roll_deg: f64,
    /// Its wavelength, metres of path.
    #[serde(default = "default_roll_wavelength")]
    pub roll_wavelength_m: f64,
}

/// Over how much path a ramp's slope comes and goes, metres.
const RAMP_EASING_M: f64 = 0.3;

fn default_roll_wavelength() -> f64 {
    4.0
}

impl FloorSpec {
    /// At `s` metres along the path: the floor's height, metres, the
    /// slope's angle and the robot's roll, radians.
    fn at(&self, s: f64) -> (f64, f64, f64) {
        let mut height = 0.0;
        let mut slope = 0.0;
        for &[start, length, deg] in &self.ramps {
            // A robot's wheels take a ramp's kinks over their wheelbase:
            // the slope grows over its first RAMP_EASING_M and shrinks over
            // its last (at most a third of it each), so that the floor's
            // height and the robot's pitch stay continuous.
            let ease = RAMP_EASING_M.min(length / 3.0);
            let x = s - start;
            let (w, area) = if x <= 0.0 {
                (0.0, 0.0)
            } else if x >= length {
                (0.0, length - ease)
            } else if x < ease {
                (x / ease, x * x / (2.0 * ease))
            } else if x > length - ease {
                let y = length - x;
                (y / ease, length - ease - y * y / (2.0 * ease))
            } else {
                (1.0, x - ease / 2.0)
            };
            let grade = deg.to_radians().tan();
            height += grade * area;
            if w > 0.0 {
                slope = (w * grade).atan();
            }
        }
        let roll = self.roll_deg.to_radians() * (TAU * s / self.roll_wavelength_m).sin();
        (height, slope, roll)
    }
}

/// The IMU the robot carries on a `path` (contract §7): its orientation
/// is `world_from_base` with noisy roll and pitch, and a yaw off the
/// world's by an offset that drifts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSpec {
    /// Samples per second.
    #[serde(default = "default_imu_rate")]
    pub rate: f64,
    /// Standard deviation of each roll and pitch reading, degrees.
    #[serde(default)]
    pub tilt_noise_deg: f64,
    /// The orientation's yaw offset from the world's at the start, degrees.
    #[serde(default)]
    pub yaw_offset_deg: f64,
    /// The offset's drift, degrees per second.
    #[serde(default)]
    pub yaw_drift_deg_s: f64,
    /// The yaw's random walk (a gyro's angle random walk), degrees per
    /// root second.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub yaw_walk_deg_per_sqrt_s: f64,
}

fn is_zero_f64(v: &f64) -> bool {
    *v == 0.0
}

fn default_imu_rate() -> f64 {
    100.0
}

/// A scenario as written in `scenario.toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSpec {
    /// Short name.
    pub name: String,
    /// What it is for.
    pub description: String,
    /// Seed of every random choice.
    pub seed: u64,
    /// Frames per second (timestamps `i / frame_rate`).
    pub frame_rate: f64,
    /// The nominal camera.
    pub camera: CameraSpec,
    /// The real installation's errors.
    pub installation: Installation,
    /// The sensor.
    pub sensor: SensorConfig,
    /// Where the camera goes.
    pub trajectory: Trajectory,
    /// The wheel odometry the robot reports, if any (a `path` only).
    pub odometry: Option<OdometrySpec>,
    /// The floor under the path, if not level.
    pub floor: Option<FloorSpec>,
    /// The IMU the robot carries, if any (a `path` only).
    pub imu: Option<ImuSpec>,
    /// The nominal lamp map.
    pub map: LampMap,
}

/// The serde part of a scenario file (everything but the lamps).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    name: String,
    #[serde(default)]
    description: String,
    seed: u64,
    #[serde(default = "default_frame_rate")]
    frame_rate: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    camera_file: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    map_file: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    camera: Option<CameraSpec>,
    #[serde(default)]
    installation: Installation,
    #[serde(default)]
    sensor: SensorConfig,
    trajectory: Trajectory,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    odometry: Option<OdometrySpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    floor: Option<FloorSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    imu: Option<ImuSpec>,
    /// The `[[lamp]]` tables, read by the map's own parser.
    #[serde(default, skip_serializing)]
    lamp: Option<toml::Value>,
    /// The map's `[tolerance]`, read by the map's own parser.
    #[serde(default, skip_serializing)]
    tolerance: Option<toml::Value>,
}

fn default_frame_rate() -> f64 {
    10.0
}

/// A scenario resolved into what the renderer needs.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The spec it came from.
    pub spec: ScenarioSpec,
    /// The nominal camera file.
    pub camera: CameraInfo,
    /// The true camera, lamps and sensor.
    pub renderer: RendererConfig,
    /// Each lamp's true `(frequency_hz, duty)` (the map's, with the
    /// installation's tolerances), in map order; for a coded lamp, its
    /// true chip rate and NaN.
    pub true_tones: Vec<(f64, f64)>,
    /// The frames.
    pub frames: Vec<FrameSpec>,
    /// The wheel odometry's samples (empty without `[odometry]`).
    pub odometry: Vec<vlp_core::sensors::OdometryRecord>,
    /// The IMU's samples (empty without `[imu]`).
    pub imu: Vec<vlp_core::sensors::ImuRecord>,
}

fn field_err(origin: &Origin, field: &str, msg: impl Into<String>) -> FormatError {
    FormatError::field(origin, field, msg)
}

impl Scenario {
    /// The map as the lamps are really installed: each lamp at its true
    /// position (its other fields, tones included, the map's). What a
    /// surveyed map is scored against.
    pub fn true_map(&self) -> Result<LampMap, FormatError> {
        let lamps = self
            .spec
            .map
            .lamps()
            .iter()
            .map(|lamp| {
                let mut lamp = lamp.clone();
                if let Some(real) = self.renderer.lamps.iter().find(|r| r.id == lamp.id) {
                    lamp.position = real.position.into();
                }
                lamp
            })
            .collect();
        LampMap::with_tolerance(lamps, self.spec.map.tolerance())
    }

    /// Where the true camera sees the world vertical, minus the nominal
    /// principal point, pixels: the correction a calibration that folds
    /// the mount tilt into the principal point should find. `None` for a
    /// camera tilted so far that the vertical is not in front of it.
    pub fn vertical_shift_px(&self) -> Option<Vector2<f64>> {
        let vertical = self.renderer.mount.inverse() * Vector3::z();
        let px = self.renderer.camera.project(&vertical)?;
        Some(px - Vector2::new(self.camera.cx(), self.camera.cy()))
    }
}

impl ScenarioSpec {
    /// Reads a scenario file; `camera_file` and `map_file` are relative to it.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| FormatError::Io {
            file: path.to_path_buf(),
            source: e,
        })?;
        Self::from_toml_str(&text, path, path.parent().unwrap_or(Path::new(".")))
    }

    /// Parses scenario text; `file` names it in errors, `dir` resolves the
    /// files it refers to.
    pub fn from_toml_str(text: &str, file: &Path, dir: &Path) -> Result<Self, FormatError> {
        let origin = Origin::file(file);
        // Deserialising the text itself (not a parsed table) keeps the line
        // and column of a bad value in the message.
        let mut spec: SpecFile = toml::from_str(text).map_err(|e| FormatError::Syntax {
            origin: origin.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let lamps = spec.lamp.take();
        let tolerance = spec.tolerance.take();
        if tolerance.is_some() && spec.map_file.is_some() {
            return Err(field_err(
                &origin,
                "tolerance",
                "a `map_file` has its own `[tolerance]`: give it there",
            ));
        }
        let map = match (&spec.map_file, lamps) {
            (Some(_), Some(_)) => {
                return Err(field_err(
                    &origin,
                    "map_file",
                    "give either `map_file` or `[[lamp]]` tables, not both",
                ));
            }
            (Some(f), None) => LampMap::load(dir.join(f))?,
            (None, Some(lamps)) => {
                let mut t = toml::Table::new();
                t.insert("lamp".into(), lamps);
                if let Some(tolerance) = tolerance {
                    t.insert("tolerance".into(), tolerance);
                }
                LampMap::from_toml_table(&t, &origin)?
            }
            (None, None) => {
                return Err(field_err(
                    &origin,
                    "lamp",
                    "no lamps: give `map_file` or `[[lamp]]` tables",
                ));
            }
        };
        let camera = match (&spec.camera_file, spec.camera) {
            (Some(_), Some(_)) => {
                return Err(field_err(
                    &origin,
                    "camera_file",
                    "give either `camera_file` or `[camera]`, not both",
                ));
            }
            (Some(f), None) => CameraSpec::from_info(&CameraInfo::load(dir.join(f))?),
            (None, Some(c)) => c,
            (None, None) => {
                return Err(field_err(
                    &origin,
                    "camera",
                    "missing: give `[camera]` or `camera_file`",
                ));
            }
        };
        let spec = ScenarioSpec {
            name: spec.name,
            description: spec.description,
            seed: spec.seed,
            frame_rate: spec.frame_rate,
            camera,
            installation: spec.installation,
            sensor: spec.sensor,
            trajectory: spec.trajectory,
            odometry: spec.odometry,
            floor: spec.floor,
            imu: spec.imu,
            map,
        };
        spec.validate(&origin)?;
        Ok(spec)
    }

    /// The scenario as a self-contained TOML file (camera and lamps inline).
    pub fn to_toml_string(&self) -> String {
        let file = SpecFile {
            name: self.name.clone(),
            description: self.description.clone(),
            seed: self.seed,
            frame_rate: self.frame_rate,
            camera_file: None,
            map_file: None,
            camera: Some(self.camera.clone()),
            installation: self.installation.clone(),
            sensor: self.sensor.clone(),
            trajectory: self.trajectory.clone(),
            odometry: self.odometry.clone(),
            floor: self.floor.clone(),
            imu: self.imu.clone(),
            lamp: None,
            tolerance: None,
        };
        // Plain data always serialises.
        let head = toml::to_string(&file).unwrap_or_default();
        format!("{head}\n{}", self.map.to_toml_string())
    }

    /// Checks every value; errors name the field.
    pub fn validate(&self, origin: &Origin) -> Result<(), FormatError> {
        let camera = self.camera.to_info().map_err(|e| match e {
            FormatError::Field { field, message, .. } => field_err(origin, &format!("camera.{field}"), message),
            other => other,
        })?;
        self.map.check_camera(&camera, &origin.file)?;
        if !(self.frame_rate.is_finite() && self.frame_rate > 0.0) {
            return Err(field_err(
                origin,
                "frame_rate",
                format!("{} must be > 0", self.frame_rate),
            ));
        }
        self.sensor
            .validate()
            .map_err(|(f, m)| field_err(origin, &format!("sensor.{f}"), m))?;
        let inst = &self.installation;
        let all_finite = inst
            .principal_point_offset_px
            .iter()
            .chain(&inst.mount_rotation)
            .chain(&inst.distortion_error)
            .all(|v| v.is_finite());
        if !all_finite || !inst.focal_length_error.is_finite() || inst.focal_length_error.abs() >= 0.5 {
            return Err(field_err(
                origin,
                "installation",
                "values must be finite, |focal_length_error| < 0.5",
            ));
        }
        for (name, s, unit) in [
            ("lamp_position_sigma", inst.lamp_position_sigma, " m"),
            ("lamp_height_sigma", inst.lamp_height_sigma, " m"),
            ("lamp_brightness_sigma", inst.lamp_brightness_sigma, " (relative)"),
            ("lamp_frequency_sigma", inst.lamp_frequency_sigma, " (relative)"),
            ("lamp_duty_sigma", inst.lamp_duty_sigma, ""),
        ] {
            if !(s.is_finite() && (0.0..=1.0).contains(&s)) {
                return Err(field_err(
                    origin,
                    &format!("installation.{name}"),
                    format!("{s}{unit} is out of range [0, 1]"),
                ));
            }
        }
        if !(inst.lamp_tone_offset.is_finite() && (0.0..=10.0).contains(&inst.lamp_tone_offset)) {
            return Err(field_err(
                origin,
                "installation.lamp_tone_offset",
                format!("{} is out of range [0, 10] (tolerance bands)", inst.lamp_tone_offset),
            ));
        }
        for (k, l) in inst.lamps.iter().enumerate() {
            let field = |name: &str| format!("installation.lamps[{k}].{name}");
            if self.map.get(l.id).is_none() {
                return Err(field_err(origin, &field("id"), format!("no lamp {} in the map", l.id)));
            }
            if inst.lamps[..k].iter().any(|o| o.id == l.id) {
                return Err(field_err(origin, &field("id"), format!("lamp {} listed twice", l.id)));
            }
            for (name, v) in [("frequency_offset", l.frequency_offset), ("duty_offset", l.duty_offset)] {
                if let Some(v) = v
                    && !(v.is_finite() && v.abs() < 0.5)
                {
                    return Err(field_err(
                        origin,
                        &field(name),
                        format!("{v} is out of range (-0.5, 0.5)"),
                    ));
                }
            }
            if let Some(Err(e)) = l.fault.map(|f| f.check()) {
                return Err(field_err(origin, &field("fault"), e.to_string()));
            }
        }
        let heading_ok = |h: &Heading| match h {
            Heading::Fixed(v) => v.is_finite(),
            Heading::Random(s) => s == "random",
        };
        let t = "trajectory";
        match &self.trajectory {
            Trajectory::Grid {
                x,
                y,
                nx,
                ny,
                frames_per_point,
                z,
                yaw,
            } => {
                if *nx == 0 || *ny == 0 || *frames_per_point == 0 {
                    return Err(field_err(origin, t, "nx, ny and frames_per_point must be >= 1"));
                }
                if !x.iter().chain(y).chain([z]).all(|v| v.is_finite()) || !heading_ok(yaw) {
                    return Err(field_err(
                        origin,
                        t,
                        "x, y, z must be finite numbers; yaw a number or \"random\"",
                    ));
                }
            }
            Trajectory::Rotation {
                at,
                z,
                yaw_start,
                yaw_step,
                count,
                lever_arm,
            } => {
                if *count == 0
                    || !at
                        .iter()
                        .chain(lever_arm)
                        .chain([z, yaw_start, yaw_step])
                        .all(|v| v.is_finite())
                {
                    return Err(field_err(
                        origin,
                        t,
                        "count >= 1 and finite at, z, yaw_start, yaw_step, lever_arm",
                    ));
                }
            }
            Trajectory::Dispersion { at, z, count } => {
                if *count == 0 || !at.iter().chain([z]).all(|v| v.is_finite()) {
                    return Err(field_err(origin, t, "count >= 1 and finite at, z"));
                }
            }
            Trajectory::Path {
                waypoints,
                z,
                speed,
                yaw_offset,
            } => {
                if waypoints.len() < 2 || !waypoints.iter().flatten().chain([z, yaw_offset]).all(|v| v.is_finite()) {
                    return Err(field_err(origin, "trajectory.waypoints", "at least 2 finite waypoints"));
                }
                if !(speed.is_finite() && *speed > 0.0 && *speed < 100.0) {
                    return Err(field_err(
                        origin,
                        "trajectory.speed",
                        format!("{speed} m/s is out of range (0, 100)"),
                    ));
                }
                if waypoints
                    .windows(2)
                    .any(|w| (w[0][0] - w[1][0]).hypot(w[0][1] - w[1][1]) < 1e-6)
                {
                    return Err(field_err(
                        origin,
                        "trajectory.waypoints",
                        "two consecutive waypoints coincide",
                    ));
                }
            }
            Trajectory::Poses { poses } => {
                if poses.is_empty() || !poses.iter().flatten().all(|v| v.is_finite()) {
                    return Err(field_err(
                        origin,
                        "trajectory.poses",
                        "at least one pose of 4 finite numbers",
                    ));
                }
            }
        }
        let is_path = matches!(self.trajectory, Trajectory::Path { .. });
        if let Some(f) = &self.floor {
            if !is_path {
                return Err(field_err(
                    origin,
                    "floor",
                    "a floor's ramps are for a `path` trajectory",
                ));
            }
            let ramps_ok = f
                .ramps
                .iter()
                .all(|r| r.iter().all(|v| v.is_finite()) && r[1] > 0.0 && r[2].abs() <= 15.0);
            if !ramps_ok {
                return Err(field_err(
                    origin,
                    "floor.ramps",
                    "each [start, length > 0, slope within 15 degrees], finite",
                ));
            }
            if !(f.roll_deg.is_finite()
                && f.roll_deg.abs() <= 10.0
                && f.roll_wavelength_m.is_finite()
                && f.roll_wavelength_m > 0.0)
            {
                return Err(field_err(
                    origin,
                    "floor.roll_deg",
                    "a roll within 10 degrees and a positive wavelength",
                ));
            }
        }
        if let Some(i) = &self.imu {
            if !is_path {
                return Err(field_err(origin, "imu", "an IMU is for a `path` trajectory"));
            }
            for (field, v, ok) in [
                ("imu.rate", i.rate, i.rate > 0.0 && i.rate <= 2000.0),
                (
                    "imu.tilt_noise_deg",
                    i.tilt_noise_deg,
                    (0.0..10.0).contains(&i.tilt_noise_deg),
                ),
                ("imu.yaw_offset_deg", i.yaw_offset_deg, i.yaw_offset_deg.abs() <= 360.0),
                (
                    "imu.yaw_drift_deg_s",
                    i.yaw_drift_deg_s,
                    i.yaw_drift_deg_s.abs() <= 10.0,
                ),
                (
                    "imu.yaw_walk_deg_per_sqrt_s",
                    i.yaw_walk_deg_per_sqrt_s,
                    (0.0..1.0).contains(&i.yaw_walk_deg_per_sqrt_s),
                ),
            ] {
                if !(v.is_finite() && ok) {
                    return Err(field_err(origin, field, format!("{v} is out of range")));
                }
            }
        }
        if let Some(o) = &self.odometry {
            if !matches!(self.trajectory, Trajectory::Path { .. }) {
                return Err(field_err(
                    origin,
                    "odometry",
                    "wheel odometry is for a `path` trajectory (the others jump from point to point)",
                ));
            }
            for (field, v, ok) in [
                ("odometry.rate", o.rate, o.rate > 0.0 && o.rate <= 1000.0),
                ("odometry.scale_error", o.scale_error, o.scale_error.abs() < 0.5),
                ("odometry.yaw_rate_bias", o.yaw_rate_bias, o.yaw_rate_bias.abs() < 1.0),
                (
                    "odometry.distance_noise",
                    o.distance_noise,
                    (0.0..1.0).contains(&o.distance_noise),
                ),
                ("odometry.yaw_noise", o.yaw_noise, (0.0..1.0).contains(&o.yaw_noise)),
                (
                    "odometry.camera_offset",
                    o.camera_offset[0],
                    o.camera_offset.iter().all(|v| v.abs() < 10.0),
                ),
            ] {
                if !(v.is_finite() && ok && o.camera_offset.iter().all(|c| c.is_finite())) {
                    return Err(field_err(origin, field, format!("{v} is out of range")));
                }
            }
        }
        Ok(())
    }

    /// Resolves the spec: true camera and lamps, the frames with their
    /// poses, motion and lamp phases.
    pub fn resolve(&self) -> Result<Scenario, FormatError> {
        let origin = Origin::file(format!("scenario `{}`", self.name));
        self.validate(&origin)?;
        let camera = self.camera.to_info()?;
        let inst = &self.installation;
        let mut model = CameraModel::from_info(&camera);
        model.cx += inst.principal_point_offset_px[0];
        model.cy += inst.principal_point_offset_px[1];
        model.fx *= 1.0 + inst.focal_length_error;
        model.fy *= 1.0 + inst.focal_length_error;
        for (k, e) in model.distortion.iter_mut().zip(inst.distortion_error) {
            *k += e;
        }
        let mut true_tones = Vec::with_capacity(self.map.lamps().len());
        let mut lamps = Vec::with_capacity(self.map.lamps().len());
        for (i, l) in self.map.lamps().iter().enumerate() {
            let mut rng = stream(inst.seed.unwrap_or(self.seed), Stream::Installation, i as u64);
            let mut p = Vector3::from(l.position);
            p.x += gauss(&mut rng, inst.lamp_position_sigma);
            p.y += gauss(&mut rng, inst.lamp_position_sigma);
            p.z += gauss(&mut rng, inst.lamp_height_sigma);
            let brightness = (1.0 + gauss(&mut rng, inst.lamp_brightness_sigma)).max(0.0);
            // A coded lamp's clock drifts as a tone lamp's does; its chips'
            // duty is fixed by the frame (NaN here).
            let (f, duty) = l
                .tone_params()
                .or(l.code_params().map(|(r, _)| (r, f64::NAN)))
                .unwrap_or((1.0, 0.5));
            let mut f = f * (1.0 + gauss(&mut rng, inst.lamp_frequency_sigma)).max(0.5);
            let mut duty = duty + gauss(&mut rng, inst.lamp_duty_sigma);
            // The driver's fixed offset (drawn after the draws above, so
            // that a scenario without it keeps its lamps).
            let own = inst.lamps.iter().find(|o| o.id == l.id);
            let tolerance = self.map.tolerance_of(l);
            let (mut f_off, mut d_off) = (0.0, 0.0);
            if inst.lamp_tone_offset > 0.0 {
                f_off = inst.lamp_tone_offset * tolerance.frequency * rng.random_range(-1.0..=1.0);
                d_off = inst.lamp_tone_offset * tolerance.duty * rng.random_range(-1.0..=1.0);
            }
            if let Some(o) = own {
                f_off = o.frequency_offset.unwrap_or(f_off);
                d_off = o.duty_offset.unwrap_or(d_off);
            }
            if l.tone_params().is_some() {
                f *= 1.0 + f_off;
                duty += d_off;
            }
            let duty = duty.clamp(0.01, 0.99);
            true_tones.push((f, duty));
            lamps.push(SimLamp {
                id: l.id,
                position: p,
                radius: l.diameter / 2.0,
                shape: l.shape,
                profile: own.and_then(|o| o.profile).unwrap_or(inst.lamp_profile),
                brightness,
            });
        }
        let renderer = RendererConfig {
            camera: model,
            line_time_s: camera.line_time_s,
            exposure_time_s: camera.exposure_time_s,
            mount: mount_from_rotation_vector(inst.mount_rotation),
            lamps,
            sensor: self.sensor.clone(),
            seed: self.seed,
        };
        let faults: Vec<Option<LampFault>> = self
            .map
            .lamps()
            .iter()
            .map(|l| inst.lamps.iter().find(|o| o.id == l.id).and_then(|o| o.fault))
            .collect();
        let poses = self.poses();
        let frames: Vec<FrameSpec> = poses
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let mut rng = stream(self.seed, Stream::Phases, i as u64);
                let waveforms = self
                    .map
                    .lamps()
                    .iter()
                    .zip(&true_tones)
                    .zip(&faults)
                    .map(|((l, &(f, duty)), fault)| {
                        let (f, duty) = fault.map_or((f, duty), |x| x.tone_at(p.t, f, duty));
                        (l, f, duty)
                    })
                    .map(|(l, f, duty)| match l.code_params() {
                        None => Waveform::Tone {
                            frequency_hz: f,
                            duty,
                            phase_s: rng.random::<f64>() / f,
                            off_level: l.off_level,
                        },
                        Some((_, bits)) => coded_waveform(l, bits, f, rng.random::<f64>()),
                    })
                    .collect();
                let brightness = if faults.iter().any(Option::is_some) {
                    faults.iter().map(|f| f.map_or(1.0, |f| f.brightness_at(p.t))).collect()
                } else {
                    Vec::new()
                };
                FrameSpec {
                    index: i as u32,
                    t: p.t,
                    position: p.position,
                    yaw: vlp_core::normalize_angle(p.yaw),
                    velocity: p.velocity,
                    yaw_rate: p.yaw_rate,
                    roll_pitch: p.roll_pitch,
                    waveforms,
                    brightness,
                }
            })
            .collect();
        let odometry = match &self.odometry {
            Some(o) => self.odometry_records(o, frames.last().map_or(0.0, |f: &FrameSpec| f.t)),
            None => Vec::new(),
        };
        let imu = match &self.imu {
            Some(i) => self.imu_records(i, frames.last().map_or(0.0, |f: &FrameSpec| f.t)),
            None => Vec::new(),
        };
        Ok(Scenario {
            true_tones,
            spec: self.clone(),
            camera,
            renderer,
            frames,
            odometry,
            imu,
        })
    }

    /// The path a sensor samples at `rate` up to `t_end` (one sample past
    /// it): the curve, speed and heading offset, the sample interval and
    /// the number of samples; `None` for any other trajectory.
    fn sampled_path(&self, rate: f64, t_end: f64) -> Option<(Curve, f64, f64, f64, usize)> {
        let Trajectory::Path {
            waypoints,
            speed,
            yaw_offset,
            ..
        } = &self.trajectory
        else {
            return None;
        };
        let dt = 1.0 / rate;
        Some((
            Curve::new(waypoints),
            *speed,
            *yaw_offset,
            dt,
            (t_end / dt).ceil() as usize + 2,
        ))
    }

    /// The wheel odometry along the path up to `t_end` (one sample past
    /// it): the path's true motion between samples, with the scale error,
    /// the turn-rate bias and the random walks, integrated in the
    /// odometry's own frame from zero.
    fn odometry_records(&self, spec: &OdometrySpec, t_end: f64) -> Vec<vlp_core::sensors::OdometryRecord> {
        let Some((curve, speed, yaw_offset, dt, n)) = self.sampled_path(spec.rate, t_end) else {
            return Vec::new();
        };
        let mut rng = stream(self.seed, Stream::Odometry, 0);
        let (mut prev, mut prev_yaw, ..) = path_pose(&curve, 0.0, speed, yaw_offset);
        let (mut x, mut y, mut yaw) = (0.0f64, 0.0f64, 0.0f64);
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            let t = k as f64 * dt;
            let (p, true_yaw, ..) = path_pose(&curve, t, speed, yaw_offset);
            // The step in the robot's frame at its last heading.
            let d = p - prev;
            let (sn, cs) = prev_yaw.sin_cos();
            let (fwd, left) = (cs * d.x + sn * d.y, -sn * d.x + cs * d.y);
            // The wheels roll along the floor: on a ramp, farther than the
            // floor plan's step.
            let (_, slope, _) = self.floor.as_ref().map_or((0.0, 0.0, 0.0), |f| f.at(t * speed));
            let (fwd, left) = (fwd / slope.cos(), left / slope.cos());
            let dist = fwd.hypot(left);
            let dyaw = vlp_core::normalize_angle(true_yaw - prev_yaw);
            let grow = 1.0 + spec.scale_error + gauss(&mut rng, spec.distance_noise) / dist.max(1e-9).sqrt();
            let (fwd, left) = if dist > 0.0 {
                (fwd * grow, left * grow)
            } else {
                (0.0, 0.0)
            };
            let dyaw = dyaw
                + spec.yaw_rate_bias * if k == 0 { 0.0 } else { dt }
                + gauss(&mut rng, spec.yaw_noise) * dist.sqrt();
            let (sn, cs) = yaw.sin_cos();
            x += cs * fwd - sn * left;
            y += sn * fwd + cs * left;
            yaw = vlp_core::normalize_angle(yaw + dyaw);
            out.push(vlp_core::sensors::OdometryRecord {
                t,
                x,
                y,
                yaw,
                vx: (k > 0).then(|| fwd / dt),
                wz: (k > 0).then(|| dyaw / dt),
            });
            (prev, prev_yaw) = (p, true_yaw);
        }
        out
    }

    /// The IMU's samples along the path up to `t_end` (one past it): the
    /// true roll and pitch with their noise, the heading off by the
    /// drifting offset, the turn rate.
    fn imu_records(&self, spec: &ImuSpec, t_end: f64) -> Vec<vlp_core::sensors::ImuRecord> {
        let Some((curve, speed, yaw_offset, dt, n)) = self.sampled_path(spec.rate, t_end) else {
            return Vec::new();
        };
        let mut rng = stream(self.seed, Stream::Imu, 0);
        let noise = spec.tilt_noise_deg.to_radians();
        // The walk on its own stream: a scenario without it draws the same
        // tilt noise as before.
        let mut walk_rng = stream(self.seed, Stream::Imu, 1);
        let step = spec.yaw_walk_deg_per_sqrt_s.to_radians() * dt.sqrt();
        let mut walk = 0.0;
        (0..n)
            .map(|k| {
                let t = k as f64 * dt;
                if step > 0.0 && k > 0 {
                    walk += gauss(&mut walk_rng, step);
                }
                let (_, yaw, _, yaw_rate) = path_pose(&curve, t, speed, yaw_offset);
                let s = (t * speed).min(curve.length());
                let (_, slope, roll) = self.floor.as_ref().map_or((0.0, 0.0, 0.0), |f| f.at(s));
                let offset = (spec.yaw_offset_deg + spec.yaw_drift_deg_s * t).to_radians() + walk;
                let q = nalgebra::UnitQuaternion::from_euler_angles(
                    roll + gauss(&mut rng, noise),
                    -slope + gauss(&mut rng, noise),
                    yaw + offset,
                );
                vlp_core::sensors::ImuRecord {
                    t,
                    orientation: [q.i, q.j, q.k, q.w],
                    angular_velocity: [0.0, 0.0, yaw_rate],
                }
            })
            .collect()
    }

    fn poses(&self) -> Vec<Sample> {
        let dt = 1.0 / self.frame_rate;
        let random_yaw = |i: usize| {
            let mut rng = stream(self.seed, Stream::Trajectory, i as u64);
            PI - rng.random::<f64>() * TAU
        };
        let still = |i: usize, x: f64, y: f64, z: f64, yaw: f64| Sample {
            t: i as f64 * dt,
            position: Vector3::new(x, y, z),
            yaw,
            velocity: Vector3::zeros(),
            yaw_rate: 0.0,
            roll_pitch: [0.0; 2],
        };
        match &self.trajectory {
            Trajectory::Grid {
                x,
                y,
                nx,
                ny,
                frames_per_point,
                z,
                yaw,
            } => {
                let lin = |r: &[f64; 2], n: u32, k: u32| {
                    if n == 1 {
                        (r[0] + r[1]) / 2.0
                    } else {
                        r[0] + (r[1] - r[0]) * f64::from(k) / f64::from(n - 1)
                    }
                };
                let mut out = Vec::new();
                for j in 0..*ny {
                    for i in 0..*nx {
                        for _ in 0..*frames_per_point {
                            let k = out.len();
                            let h = match yaw {
                                Heading::Fixed(v) => *v,
                                Heading::Random(_) => random_yaw(k),
                            };
                            out.push(still(k, lin(x, *nx, i), lin(y, *ny, j), *z, h));
                        }
                    }
                }
                out
            }
            Trajectory::Rotation {
                at,
                z,
                yaw_start,
                yaw_step,
                count,
                lever_arm,
            } => (0..*count as usize)
                .map(|k| {
                    let yaw = yaw_start + yaw_step * k as f64;
                    let (s, c) = yaw.sin_cos();
                    let x = at[0] + c * lever_arm[0] - s * lever_arm[1];
                    let y = at[1] + s * lever_arm[0] + c * lever_arm[1];
                    still(k, x, y, *z, yaw)
                })
                .collect(),
            Trajectory::Dispersion { at, z, count } => (0..*count as usize)
                .map(|k| still(k, at[0], at[1], *z, random_yaw(k)))
                .collect(),
            Trajectory::Poses { poses } => poses
                .iter()
                .enumerate()
                .map(|(k, p)| still(k, p[0], p[1], p[2], p[3]))
                .collect(),
            Trajectory::Path {
                waypoints,
                z,
                speed,
                yaw_offset,
            } => {
                let curve = Curve::new(waypoints);
                let n = (curve.length() / speed / dt).floor() as usize + 1;
                let offset = self.odometry.as_ref().map_or([0.0; 2], |o| o.camera_offset);
                (0..n)
                    .map(|k| {
                        let t = k as f64 * dt;
                        let (p, yaw, v, yaw_rate) = path_pose(&curve, t, *speed, *yaw_offset);
                        // The camera rides the offset from the path's point:
                        // it moves with it, and circles it as the robot turns.
                        let (sn, cs) = yaw.sin_cos();
                        let arm = Vector2::new(cs * offset[0] - sn * offset[1], sn * offset[0] + cs * offset[1]);
                        let (p, v) = (p + arm, v + yaw_rate * Vector2::new(-arm.y, arm.x));
                        // The floor lifts and tilts the robot: its camera
                        // rises with the floor under the path's point.
                        let s = (t * speed).min(curve.length());
                        let (height, slope, roll) = self.floor.as_ref().map_or((0.0, 0.0, 0.0), |f| f.at(s));
                        Sample {
                            t,
                            position: Vector3::new(p.x, p.y, z + height),
                            yaw,
                            velocity: Vector3::new(v.x, v.y, speed * slope.tan()),
                            yaw_rate,
                            roll_pitch: [roll, -slope],
                        }
                    })
                    .collect()
            }
        }
    }
}

fn gauss<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    if sigma <= 0.0 {
        return 0.0;
    }
    Normal::new(0.0, sigma).map(|n| n.sample(rng)).unwrap_or(0.0)
}

/// A pose of the trajectory with its rates.
struct Sample {
    t: f64,
    position: Vector3<f64>,
    yaw: f64,
    velocity: Vector3<f64>,
    yaw_rate: f64,
    roll_pitch: [f64; 2],
}

/// A path's point at `t` driven at `speed` from its start: position,
/// heading (travel direction plus `yaw_offset`), velocity and turn rate.
fn path_pose(curve: &Curve, t: f64, speed: f64, yaw_offset: f64) -> (Vector2<f64>, f64, Vector2<f64>, f64) {
    let s = (t * speed).min(curve.length());
    let (p, tangent, curvature) = curve.at(s);
    (
        p,
        tangent.y.atan2(tangent.x) + yaw_offset,
        tangent * speed,
        curvature * speed,
    )
}

/// A Catmull-Rom curve through waypoints, parametrised by arc length.
struct Curve {
    points: Vec<Vector2<f64>>,
    /// (arc length, segment, local parameter) samples.
    table: Vec<(f64, usize, f64)>,
}

impl Curve {
    const STEPS: usize = 200;

    fn new(waypoints: &[[f64; 2]]) -> Self {
        let points: Vec<Vector2<f64>> = waypoints.iter().map(|p| Vector2::new(p[0], p[1])).collect();
        let mut curve = Self {
            points,
            table: Vec::new(),
        };
        let mut s = 0.0;
        let mut prev = curve.eval(0, 0.0).0;
        curve.table.push((0.0, 0, 0.0));
        for seg in 0..curve.points.len() - 1 {
            for k in 1..=Self::STEPS {
                let u = k as f64 / Self::STEPS as f64;
                let p = curve.eval(seg, u).0;
                s += (p - prev).norm();
                prev = p;
                curve.table.push((s, seg, u));
            }
        }
        curve
    }

    fn length(&self) -> f64 {
        self.table.last().map(|e| e.0).unwrap_or(0.0)
    }

    fn point(&self, i: isize) -> Vector2<f64> {
        let n = self.points.len() as isize;
        // End points are mirrored so the curve starts and ends straight.
        if i < 0 {
            2.0 * self.points[0] - self.points[1]
        } else if i >= n {
            2.0 * self.points[(n - 1) as usize] - self.points[(n - 2) as usize]
        } else {
            self.points[i as usize]
        }
    }

    /// Position, first and second derivative on segment `seg` at `u`.
    fn eval(&self, seg: usize, u: f64) -> (Vector2<f64>, Vector2<f64>, Vector2<f64>) {
        let i = seg as isize;
        let (p0, p1, p2, p3) = (self.point(i - 1), self.point(i), self.point(i + 1), self.point(i + 2));
        let a = 2.0 * p1;
        let b = p2 - p0;
        let c = 2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3;
        let d = -p0 + 3.0 * p1 - 3.0 * p2 + p3;
        let pos = 0.5 * (a + b * u + c * u * u + d * u * u * u);
        let d1 = 0.5 * (b + 2.0 * c * u + 3.0 * d * u * u);
        let d2 = 0.5 * (2.0 * c + 6.0 * d * u);
        (pos, d1, d2)
    }

    /// Position, unit tangent and signed curvature at arc length `s`.
    fn at(&self, s: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        let idx = self.table.partition_point(|e| e.0 < s).clamp(1, self.table.len() - 1);
        let (s0, seg0, u0) = self.table[idx - 1];
        let (s1, seg1, u1) = self.table[idx];
        let f = if s1 > s0 { (s - s0) / (s1 - s0) } else { 0.0 };
        let (seg, u) = if seg0 == seg1 {
            (seg0, u0 + (u1 - u0) * f)
        } else {
            (seg1, u1 * f)
        };
        let (p, d1, d2) = self.eval(seg, u);
        let speed = d1.norm().max(1e-12);
        let curvature = (d1.x * d2.y - d1.y * d2.x) / (speed * speed * speed);
        (p, d1 / speed, curvature)
    }
}

/// A coded lamp's light: its OOK-1 frame (from the lamp crate, as the
/// lamp's firmware makes it) at `chip_rate` chips per second, starting at
/// `phase01` of a frame. A map's lamp always fits its bits (validated).
fn coded_waveform(l: &vlp_core::Lamp, bits: u32, chip_rate: f64, phase01: f64) -> Waveform {
    let chips = vlp_lamp::code::CodeFrame::new(u32::from(l.id), bits)
        .map(|f| f.chips().to_vec())
        .unwrap_or_default();
    let chip_s = 1.0 / chip_rate;
    let period_s = chip_s * chips.len().max(1) as f64;
    // Runs of on-chips, each one interval.
    let mut on: Vec<(f64, f64)> = Vec::new();
    for (i, &c) in chips.iter().enumerate() {
        let end = (i + 1) as f64 * chip_s;
        match on.last_mut() {
            Some(last) if c && i > 0 && chips[i - 1] => last.1 = end,
            _ if c => on.push((i as f64 * chip_s, end)),
            _ => {}
        }
    }
    Waveform::Periodic {
        period_s,
        phase_s: phase01 * period_s,
        on_s: on.into(),
        off_level: l.off_level,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::builtin::{BUILTINS, builtin};

    #[test]
    fn installation_errors_reach_the_true_camera_and_lamps_only() {
        let spec = builtin("paper-grid").unwrap();
        let s = spec.resolve().unwrap();
        let inst = &spec.installation;
        // The nominal file is untouched...
        assert_eq!((s.camera.cx(), s.camera.cy()), (1023.5, 767.5));
        // ...the true camera carries the errors.
        let cam = &s.renderer.camera;
        assert_eq!(cam.cx, 1023.5 + inst.principal_point_offset_px[0]);
        assert_eq!(cam.cy, 767.5 + inst.principal_point_offset_px[1]);
        assert!((cam.fx / 1100.0 - 1.0 - inst.focal_length_error).abs() < 1e-12);
        assert!((cam.distortion[0] - (-0.08 + inst.distortion_error[0])).abs() < 1e-15);
        let mut moved = 0.0f64;
        for (sim, nominal) in s.renderer.lamps.iter().zip(spec.map.lamps()) {
            let d = sim.position - Vector3::from(nominal.position);
            moved = moved.max(d.norm());
            assert!(d.norm() < 0.02, "a lamp {d} m off is not a few millimetres");
        }
        assert!(moved > 1e-4, "lamp position errors were not applied");
        for ((f, d), l) in s.true_tones.iter().zip(spec.map.lamps()) {
            let (f0, d0) = l.tone_params().unwrap();
            assert!(f != &f0 && (f / f0 - 1.0).abs() < 5.0 * inst.lamp_frequency_sigma);
            assert!((d - d0).abs() < 5.0 * inst.lamp_duty_sigma);
        }
        assert!(
            s.renderer
                .lamps
                .iter()
                .all(|l| (l.brightness - 1.0).abs() < 5.0 * inst.lamp_brightness_sigma)
        );
        // The same seed gives the same installation. Another scenario seed
        // is another recording of the same plant (the installation has its
        // own seed); another installation seed, another plant.
        let again = spec.resolve().unwrap();
        assert_eq!(again.renderer.lamps, s.renderer.lamps);
        let other_recording = ScenarioSpec {
            seed: 77,
            ..spec.clone()
        }
        .resolve()
        .unwrap();
        assert_eq!(other_recording.renderer.lamps, s.renderer.lamps);
        assert_ne!(other_recording.frames[0].yaw, s.frames[0].yaw);
        let mut other_plant = spec.clone();
        other_plant.installation.seed = Some(77);
        assert_ne!(other_plant.resolve().unwrap().renderer.lamps, s.renderer.lamps);
        // Without its own seed, the installation follows the scenario's.
        let mut unseeded = spec.clone();
        unseeded.installation.seed = None;
        let a = unseeded.resolve().unwrap();
        unseeded.seed = 77;
        assert_ne!(unseeded.resolve().unwrap().renderer.lamps, a.renderer.lamps);
        // The three paper recordings are of one plant.
        let rotation = builtin("paper-rotation").unwrap().resolve().unwrap();
        assert_eq!(rotation.renderer.lamps, s.renderer.lamps);
    }

    #[test]
    fn a_turning_robot_carries_the_camera_round_its_axis() {
        let spec = builtin("paper-rotation").unwrap();
        let Trajectory::Rotation { at, lever_arm, .. } = spec.trajectory else {
            panic!("paper-rotation turns")
        };
        assert!(lever_arm[0].hypot(lever_arm[1]) > 0.005);
        for f in spec.resolve().unwrap().frames {
            let (s, c) = f.yaw.sin_cos();
            let expected = [
                at[0] + c * lever_arm[0] - s * lever_arm[1],
                at[1] + s * lever_arm[0] + c * lever_arm[1],
            ];
            assert!((f.position.x - expected[0]).abs() < 1e-12 && (f.position.y - expected[1]).abs() < 1e-12);
            // The camera's distance from the axis is the lever arm's length.
            let r = (f.position.x - at[0]).hypot(f.position.y - at[1]);
            assert!((r - lever_arm[0].hypot(lever_arm[1])).abs() < 1e-12);
        }
    }

    #[test]
    fn paths_are_smooth_and_rates_match_the_poses() {
        let spec = builtin("corridor").unwrap();
        let s = spec.resolve().unwrap();
        let Trajectory::Path { speed, .. } = spec.trajectory else {
            panic!("corridor is a path")
        };
        let dt = 1.0 / spec.frame_rate;
        let mut knots = 0;
        for w in s.frames.windows(3) {
            let step = (w[2].position - w[0].position).norm() / (2.0 * dt);
            assert!((step - speed).abs() < 0.01 * speed, "speed {step}");
            // Finite-difference turn rate against the reported one.
            let dyaw = vlp_core::normalize_angle(w[2].yaw - w[0].yaw) / (2.0 * dt);
            // A Catmull-Rom curve is C1: its curvature (the turn rate) steps
            // at the waypoints, where the finite difference straddles a step.
            let at_knot = (w[0].yaw_rate - w[2].yaw_rate).abs() > 0.01;
            if at_knot {
                knots += 1;
            } else {
                assert!(
                    (dyaw - w[1].yaw_rate).abs() < 0.005,
                    "frame {}: {dyaw} vs {}",
                    w[1].index,
                    w[1].yaw_rate
                );
            }
            let v = (w[2].position - w[0].position) / (2.0 * dt);
            assert!((v - w[1].velocity).norm() < 0.02);
        }
        assert!(knots <= 2 * 7, "{knots} frames near waypoints");
    }

    #[test]
    fn scenario_files_round_trip() {
        for (name, _) in BUILTINS {
            let spec = builtin(name).unwrap();
            let text = spec.to_toml_string();
            let back = ScenarioSpec::from_toml_str(&text, Path::new("s.toml"), Path::new(".")).unwrap();
            assert_eq!(back, spec, "{name}");
        }
    }

    #[test]
    fn the_wheel_odometry_drifts_as_its_errors_say_and_the_camera_rides_its_offset() {
        let spec = builtin("sparse-corridor").unwrap();
        let o = spec.odometry.clone().unwrap();
        let s = spec.resolve().unwrap();
        let odo = &s.odometry;
        let last = s.frames.last().unwrap();
        // Samples at the odometry's rate from 0 past the last frame, from
        // the odometry's own origin.
        assert_eq!((odo[0].t, odo[0].x, odo[0].y, odo[0].yaw), (0.0, 0.0, 0.0, 0.0));
        assert!(odo.windows(2).all(|w| (w[1].t - w[0].t - 1.0 / o.rate).abs() < 1e-9));
        assert!(odo.last().unwrap().t >= last.t);
        // The distance the wheels report: the path's, 1 % long.
        let reported: f64 = odo.windows(2).map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y)).sum();
        let Trajectory::Path { speed, .. } = spec.trajectory else {
            unreachable!()
        };
        let driven = speed * odo.last().unwrap().t;
        assert!(
            (reported / driven - 1.0 - o.scale_error).abs() < 0.003,
            "{reported} m for {driven} m"
        );
        // The turn-rate bias turns the odometry's frame away from the
        // world's: the heading's drift over the drive is about bias * time.
        let start_yaw = s.frames[0].yaw;
        let drift = vlp_core::normalize_angle(odo[odo.len() - 2].yaw - (last.yaw - start_yaw));
        assert!((drift - o.yaw_rate_bias * last.t).abs() < 0.05, "{drift} rad");
        // The camera rides 0.15 m ahead of the path's point.
        let cam = s.frames[100].position;
        let (sn, cs) = s.frames[100].yaw.sin_cos();
        let wheels = Vector2::new(cam.x - cs * o.camera_offset[0], cam.y - sn * o.camera_offset[0]);
        let Trajectory::Path { waypoints, .. } = &spec.trajectory else {
            unreachable!()
        };
        let curve = Curve::new(waypoints);
        let (p, ..) = path_pose(&curve, s.frames[100].t, speed, 0.0);
        assert!((wheels - p).norm() < 1e-9);
        // Odometry is for paths only.
        let mut grid = builtin("paper-grid").unwrap();
        grid.odometry = Some(o);
        let e = grid.validate(&Origin::file("s.toml")).unwrap_err().to_string();
        assert!(e.contains("odometry") && e.contains("path"), "{e}");
    }
}
