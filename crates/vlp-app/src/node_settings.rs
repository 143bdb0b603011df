//! The ROS nodes' settings, resolved once at start: the command line over
//! the parameter file ([`NodeParameters`]) over the defaults, each value
//! checked, the first bad one named.
//!
//! The command line comes in as plain options ([`LocatorOptions`],
//! [`CameraOptions`]); how they are parsed, and how the resolved settings
//! are published as ROS parameters, is the binary's and the middleware's.

use std::path::{Path, PathBuf};

use vlp_io::camera::{CameraConfig, CameraConfigError};
use vlp_ros::param::{Param, Settable};
use vlp_ros::results::CameraMount;

use crate::locator_node::{LiveParameter, Range};
use crate::params::{NodeParameters, ParamError, three_finite};

/// The locator node's name, and its entry in a parameter file.
pub const LOCATOR_NODE: &str = "vlp_locator";
/// The keys of the locator's entry.
pub const LOCATOR_PARAMETERS: [&str; 23] = [
    "map",
    "camera",
    "image_topic",
    "height",
    "model",
    "map_frame",
    "robot_frame",
    "odom_frame",
    "transform_tolerance",
    "accel_sigma",
    "max_bridge",
    "hazard_radius",
    "camera_in_base",
    "camera_yaw_in_base",
    "allow_overlapping_bands",
    "tf",
    "odom_topic",
    "imu_topic",
    "odometry_sigma",
    "imu_tilt_sigma",
    "max_sigma",
    "registry",
    "registry_connect",
];

/// What the locator puts on `/tf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TfMode {
    /// `map -> base`: the robot's pose, for a robot with no odometry on
    /// `/tf` (the default without `odom_frame`).
    MapBase,
    /// `map -> odom`: the correction of the odometry's drift, the base
    /// keeping its one parent (REP 105; the default with `odom_frame`).
    MapOdom,
    /// Nothing: another node owns `map -> odom` (a robot_localization
    /// map-frame filter fusing `/vlp/pose`).
    None,
}

impl TfMode {
    /// Its name as a flag or parameter gives it.
    pub fn name(self) -> &'static str {
        match self {
            Self::MapBase => "map-base",
            Self::MapOdom => "map-odom",
            Self::None => "none",
        }
    }
}
/// The camera node's name, and its entry in a parameter file.
pub const CAMERA_NODE: &str = "vlp_camera";
/// The keys of the camera node's entry.
pub const CAMERA_PARAMETERS: [&str; 13] = [
    "frames",
    "scenario",
    "fps",
    "frame_id",
    "loop",
    "wait",
    "camera",
    "image_topic",
    "device",
    "image_width",
    "image_height",
    "exposure_us",
    "pixel_format",
];

/// A setting that cannot be used; the message names it.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// The parameter file, or one of its values.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A required setting given nowhere.
    #[error("no {what}: give {flag} or `{key}` in --params-file")]
    Missing {
        /// What it is.
        what: &'static str,
        /// Its flag.
        flag: &'static str,
        /// Its key in the file.
        key: &'static str,
    },
    /// `tf` not one of its modes, or one the frames given do not allow.
    #[error("tf `{given}`: {why}")]
    Tf {
        /// What was given.
        given: String,
        /// Why it cannot be.
        why: &'static str,
    },
    /// A number outside its range.
    #[error("{key} {value}: must be {range}")]
    OutOfRange {
        /// The setting.
        key: &'static str,
        /// What was given.
        value: f64,
        /// What it must be.
        range: &'static str,
    },
    /// `--camera-in-base` not three finite numbers.
    #[error("--camera-in-base: three numbers, X,Y,Z")]
    Mount,
    /// `odometry_sigma` not three numbers of 0 or more.
    #[error("odometry_sigma: three standard deviations, DIST,TURN,RATE, each 0 or more")]
    OdometrySigma,
    /// The odometry's frame is the map's or the robot's.
    #[error("odom_frame `{odom}` must differ from map_frame `{map}` and robot_frame `{robot}`")]
    OdomFrame {
        /// The odometry frame given.
        odom: String,
        /// The map's frame.
        map: String,
        /// The robot's frame.
        robot: String,
    },
    /// The camera node has no frames to publish.
    #[error(
        "no frames: give image files or folders, --scenario or --device, or `frames`, `scenario` or `device` in --params-file"
    )]
    NoFrames,
    /// More than one source of frames.
    #[error("give one of frames, a scenario and a device (the parameter file has one, the command line another)")]
    ManySources,
    /// A camera flag without a camera.
    #[error("{0} is for a V4L2 camera: give --device too")]
    NoDevice(&'static str),
    /// A V4L2 camera's settings.
    #[error(transparent)]
    Camera(#[from] CameraConfigError),
}

/// The locator's settings as given on the command line (`None`: not given).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LocatorOptions {
    /// The lamp map.
    pub map: Option<PathBuf>,
    /// The camera file.
    pub camera: Option<PathBuf>,
    /// The image topic.
    pub image_topic: Option<String>,
    /// The optical centre's height, metres.
    pub height: Option<f64>,
    /// A trained LED-ID model.
    pub model: Option<PathBuf>,
    /// The map's frame.
    pub map_frame: Option<String>,
    /// The robot's base frame.
    pub robot_frame: Option<String>,
    /// The odometry's frame.
    pub odom_frame: Option<String>,
    /// How far ahead map -> odom is stamped, seconds.
    pub transform_tolerance: Option<f64>,
    /// The robot's acceleration sigma, m/s^2.
    pub accel_sigma: Option<f64>,
    /// Longest stretch bridged by prediction, seconds.
    pub max_bridge: Option<f64>,
    /// The optical centre in the base frame, metres (three numbers).
    pub camera_in_base: Option<Vec<f64>>,
    /// The mount's yaw relative to the base, radians.
    pub camera_yaw_in_base: Option<f64>,
    /// Hazard warnings within this many metres.
    pub hazard_radius: Option<f64>,
    /// Run with a map whose lamps seen together have overlapping tolerance
    /// bands (`true` when given).
    pub allow_overlapping_bands: Option<bool>,
    /// What goes on `/tf`: `map-base`, `map-odom` or `none`.
    pub tf: Option<String>,
    /// The wheel odometry's topic (`nav_msgs/Odometry`).
    pub odom_topic: Option<String>,
    /// The IMU's topic (`sensor_msgs/Imu`).
    pub imu_topic: Option<String>,
    /// The odometry's random errors (three numbers, as `vlp track
    /// --odometry-sigma`).
    pub odometry_sigma: Option<Vec<f64>>,
    /// The IMU's roll and pitch sigma, degrees.
    pub imu_tilt_sigma: Option<f64>,
    /// The dead-reckoned position's largest sigma, metres.
    pub max_sigma: Option<f64>,
    /// The plant's registry to take the map from: its key prefix.
    pub registry: Option<String>,
    /// The registry's Zenoh endpoints.
    pub registry_connect: Option<Vec<String>>,
}

/// The plant's registry, where the locator takes its map from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegistrySettings {
    /// Its key prefix (`vlp/registry`).
    pub prefix: String,
    /// Zenoh endpoints to reach it (empty: `rmw_zenoh`'s router,
    /// `tcp/localhost:7447`).
    pub connect: Vec<String>,
}

/// The robot's own sensors as the locator takes them (`vlp track`'s
/// `--odometry`, `--imu` and their settings, from topics).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSettings {
    /// The wheel odometry's topic.
    pub odom_topic: Option<String>,
    /// The IMU's topic.
    pub imu_topic: Option<String>,
    /// The odometry's random walks of distance (m per root metre) and
    /// heading (rad per root metre), and its turn rate's noise (rad/s).
    pub odometry_sigma: [f64; 3],
    /// The IMU's roll and pitch sigma, radians.
    pub imu_tilt_sigma_rad: f64,
    /// The dead-reckoned position's largest sigma, metres.
    pub max_sigma_m: f64,
}

/// The locator's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LocatorSettings {
    /// The lamp map.
    pub map: PathBuf,
    /// The camera file.
    pub camera: PathBuf,
    /// The image topic (default `camera/image_raw`, in the node's namespace).
    pub image_topic: String,
    /// The optical centre's height (estimated when `None`).
    pub height: Option<f64>,
    /// A trained LED-ID model.
    pub model: Option<PathBuf>,
    /// The map's frame (default `map`).
    pub map_frame: String,
    /// The robot's base frame (default `base_link`).
    pub robot_frame: String,
    /// The odometry's frame (`None`: /tf carries map -> robot frame).
    pub odom_frame: Option<String>,
    /// Seconds, 0 or more (default 0.1).
    pub transform_tolerance: f64,
    /// m/s^2 (default 1).
    pub accel_sigma: f64,
    /// Seconds (default 1).
    pub max_bridge: f64,
    /// Metres, 0 or more (default 2).
    pub hazard_radius: f64,
    /// Where the camera sits on the base (default at its origin, aligned).
    pub mount: CameraMount,
    /// Run with a map whose lamps seen together have overlapping tolerance
    /// bands, a warning for each pair (default false: refused).
    pub allow_overlapping_bands: bool,
    /// What goes on `/tf`.
    pub tf: TfMode,
    /// The robot's own sensors.
    pub sensors: SensorSettings,
    /// The plant's registry (`None`: the map file alone). With one, the
    /// map file is the map until the registry answers, and if it never
    /// does.
    pub registry: Option<RegistrySettings>,
}

impl LocatorSettings {
    /// `cli` over `file` over the defaults.
    pub fn resolve(cli: &LocatorOptions, file: &NodeParameters) -> Result<Self, SettingsError> {
        let p = file;
        let text = |key: &str| p.text(key);
        let number = |key: &str| p.number(key);
        let path = |key: &str| p.path(key);
        let map = cli.map.clone().or(path("map")?).ok_or(SettingsError::Missing {
            what: "map",
            flag: "--map",
            key: "map",
        })?;
        let camera = cli.camera.clone().or(path("camera")?).ok_or(SettingsError::Missing {
            what: "camera file",
            flag: "--camera",
            key: "camera",
        })?;
        let mut settings = Self {
            map,
            camera,
            image_topic: cli
                .image_topic
                .clone()
                .or(text("image_topic")?)
                .unwrap_or_else(|| "camera/image_raw".into()),
            height: cli.height.or(number("height")?),
            model: cli.model.clone().or(path("model")?),
            map_frame: cli
                .map_frame
                .clone()
                .or(text("map_frame")?)
                .unwrap_or_else(|| "map".into()),
            robot_frame: cli
                .robot_frame
                .clone()
                .or(text("robot_frame")?)
                .unwrap_or_else(|| "base_link".into()),
            odom_frame: match cli.odom_frame.clone().or(text("odom_frame")?) {
                Some(f) if f.is_empty() => None,
                other => other,
            },
            transform_tolerance: match cli.transform_tolerance.or(number("transform_tolerance")?) {
                Some(v) if v.is_finite() && v >= 0.0 => v,
                Some(value) => {
                    return Err(SettingsError::OutOfRange {
                        key: "transform_tolerance",
                        value,
                        range: "a number of seconds, 0 or more",
                    });
                }
                None => 0.1,
            },
            accel_sigma: cli.accel_sigma.or(number("accel_sigma")?).unwrap_or(1.0),
            max_bridge: cli.max_bridge.or(number("max_bridge")?).unwrap_or(1.0),
            hazard_radius: match cli.hazard_radius.or(number("hazard_radius")?) {
                Some(v) if v.is_finite() && v >= 0.0 => v,
                Some(value) => {
                    return Err(SettingsError::OutOfRange {
                        key: "hazard_radius",
                        value,
                        range: "a number of metres, 0 (no warnings) or more",
                    });
                }
                None => 2.0,
            },
            mount: CameraMount {
                camera_in_base: match &cli.camera_in_base {
                    Some(v) => three_finite(v).ok_or(SettingsError::Mount)?,
                    None => p.three("camera_in_base")?.unwrap_or([0.0; 3]),
                },
                yaw_in_base: cli.camera_yaw_in_base.or(number("camera_yaw_in_base")?).unwrap_or(0.0),
            },
            allow_overlapping_bands: cli
                .allow_overlapping_bands
                .or(p.flag("allow_overlapping_bands")?)
                .unwrap_or(false),
            tf: TfMode::MapBase,
            sensors: SensorSettings {
                odom_topic: non_empty(cli.odom_topic.clone().or(text("odom_topic")?)),
                imu_topic: non_empty(cli.imu_topic.clone().or(text("imu_topic")?)),
                odometry_sigma: match &cli.odometry_sigma {
                    Some(v) => three_finite(v)
                        .filter(|v| v.iter().all(|x| *x >= 0.0))
                        .ok_or(SettingsError::OdometrySigma)?,
                    None => match p.three("odometry_sigma")? {
                        Some(v) if v.iter().all(|x| *x >= 0.0) => v,
                        Some(_) => return Err(SettingsError::OdometrySigma),
                        None => [0.005, 0.01, 0.005],
                    },
                },
                imu_tilt_sigma_rad: match cli.imu_tilt_sigma.or(number("imu_tilt_sigma")?) {
                    Some(v) if v.is_finite() && (0.0..10.0).contains(&v) => v.to_radians(),
                    Some(value) => {
                        return Err(SettingsError::OutOfRange {
                            key: "imu_tilt_sigma",
                            value,
                            range: "a number of degrees in [0, 10)",
                        });
                    }
                    None => 0.1f64.to_radians(),
                },
                max_sigma_m: match cli.max_sigma.or(number("max_sigma")?) {
                    Some(v) if v.is_finite() && v > 0.0 => v,
                    Some(value) => {
                        return Err(SettingsError::OutOfRange {
                            key: "max_sigma",
                            value,
                            range: "a positive number of metres",
                        });
                    }
                    None => 0.10,
                },
            },
            registry: match non_empty(cli.registry.clone().or(text("registry")?)) {
                None => None,
                Some(prefix) => Some(RegistrySettings {
                    prefix,
                    connect: match &cli.registry_connect {
                        Some(list) => list.clone(),
                        None => text("registry_connect")?
                            .map(|t| {
                                t.split(',')
                                    .map(str::trim)
                                    .filter(|e| !e.is_empty())
                                    .map(str::to_owned)
                                    .collect()
                            })
                            .unwrap_or_default(),
                    },
                }),
            },
        };
        settings.tf = match cli.tf.clone().or(text("tf")?) {
            None => match settings.odom_frame {
                Some(_) => TfMode::MapOdom,
                None => TfMode::MapBase,
            },
            Some(given) => {
                let mode = match given.as_str() {
                    "map-base" => TfMode::MapBase,
                    "map-odom" => TfMode::MapOdom,
                    "none" => TfMode::None,
                    _ => {
                        return Err(SettingsError::Tf {
                            given,
                            why: "give map-base, map-odom or none",
                        });
                    }
                };
                match (mode, &settings.odom_frame) {
                    (TfMode::MapOdom, None) => {
                        return Err(SettingsError::Tf {
                            given,
                            why: "map -> odom needs the odometry's frame (--odom-frame)",
                        });
                    }
                    (TfMode::MapBase, Some(_)) => {
                        return Err(SettingsError::Tf {
                            given,
                            why: "--odom-frame is for map -> odom: give --tf map-odom, or no --odom-frame",
                        });
                    }
                    _ => mode,
                }
            }
        };
        if let Some(odom) = &settings.odom_frame
            && (*odom == settings.robot_frame || *odom == settings.map_frame)
        {
            return Err(SettingsError::OdomFrame {
                odom: odom.clone(),
                map: settings.map_frame.clone(),
                robot: settings.robot_frame.clone(),
            });
        }
        Ok(settings)
    }
}

/// A V4L2 camera as given on the command line (`None`: not given).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DeviceOptions {
    /// The device.
    pub device: Option<PathBuf>,
    /// Its image width, pixels.
    pub image_width: Option<u32>,
    /// Its image height, pixels.
    pub image_height: Option<u32>,
    /// Its fixed exposure, microseconds.
    pub exposure_us: Option<f64>,
    /// Its pixel format's fourcc.
    pub pixel_format: Option<String>,
}

impl DeviceOptions {
    /// The camera asked for (`fps` the rate to ask of it), `None` without a
    /// device; a camera's flags without one are an error.
    pub fn live(&self, fps: Option<f64>) -> Result<Option<CameraConfig>, SettingsError> {
        let Some(device) = self.device.clone() else {
            let flags = [
                ("--image-width", self.image_width.is_some()),
                ("--image-height", self.image_height.is_some()),
                ("--exposure-us", self.exposure_us.is_some()),
                ("--pixel-format", self.pixel_format.is_some()),
            ];
            return match flags.into_iter().find_map(|(flag, given)| given.then_some(flag)) {
                Some(flag) => Err(SettingsError::NoDevice(flag)),
                None => Ok(None),
            };
        };
        let camera = CameraConfig {
            width: self.image_width,
            height: self.image_height,
            fps,
            exposure_us: self.exposure_us,
            pixel_format: self.pixel_format.clone(),
            ..CameraConfig::new(device)
        };
        camera.check()?;
        Ok(Some(camera))
    }
}

/// The camera node's settings as given on the command line.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CameraOptions {
    /// Image files or folders.
    pub frames: Vec<PathBuf>,
    /// A scenario rendered live (a built-in's name or a file).
    pub scenario: Option<String>,
    /// Frames per second.
    pub fps: Option<f64>,
    /// The image's frame id.
    pub frame_id: Option<String>,
    /// Start again after the last frame.
    pub repeat: bool,
    /// Seconds to wait for a subscriber.
    pub wait: Option<f64>,
    /// A V4L2 camera.
    pub camera: DeviceOptions,
}

/// The camera node's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSettings {
    /// Image files or folders (empty with a scenario or a device).
    pub frames: Vec<PathBuf>,
    /// A scenario rendered live.
    pub scenario: Option<String>,
    /// A V4L2 camera.
    pub device: Option<CameraConfig>,
    /// Frames per second, positive (default 15).
    pub fps: f64,
    /// The image's frame id (default `camera_optical`).
    pub frame_id: String,
    /// Start again after the last frame.
    pub repeat: bool,
    /// Seconds to wait for a subscriber, 0 or more (default 10).
    pub wait: f64,
    /// The camera file published on camera_info.
    pub camera: Option<PathBuf>,
    /// The image topic (default `camera/image_raw`, in the node's namespace).
    pub image_topic: String,
}

impl CameraSettings {
    /// `cli` over `file` over the defaults. `camera` and `image_topic` are
    /// the flags (or, in one process with the locator, the locator's
    /// settings), which win over the file's; `is_builtin` tells a built-in
    /// scenario's name from a file (taken relative to the parameter file).
    pub fn resolve(
        cli: &CameraOptions,
        file: &NodeParameters,
        camera: Option<PathBuf>,
        image_topic: Option<String>,
        is_builtin: &dyn Fn(&str) -> bool,
    ) -> Result<Self, SettingsError> {
        let p = file;
        let dir = p.dir();
        // A built-in's name, or a scenario file relative to the parameter file.
        let from_file = p.text("scenario")?.map(|name| {
            if is_builtin(&name) {
                name
            } else {
                dir.join(&name).display().to_string()
            }
        });
        let on_command_line = !cli.frames.is_empty() || cli.scenario.is_some() || cli.camera.device.is_some();
        let scenario = cli.scenario.clone().or(from_file.filter(|_| !on_command_line));
        let frames = if on_command_line {
            cli.frames.clone()
        } else {
            p.paths("frames")?
        };
        let c = &cli.camera;
        let device = match c.device.clone() {
            Some(d) => Some(d),
            None if on_command_line => None,
            // A device path is taken as it is (/dev/...), never relative to the file.
            None => p.text("device")?.map(PathBuf::from),
        };
        let sources = usize::from(!frames.is_empty()) + usize::from(scenario.is_some()) + usize::from(device.is_some());
        if sources == 0 {
            return Err(SettingsError::NoFrames);
        }
        if sources > 1 {
            return Err(SettingsError::ManySources);
        }
        let whole = |key: &str, flag: Option<u32>| -> Result<Option<u32>, SettingsError> {
            match flag {
                Some(v) => Ok(Some(v)),
                None => Ok(p.count(key, "a whole number of pixels")?),
            }
        };
        // The flags win over the file; camera flags without any device
        // (on the command line or in the file) are an error.
        let device = match device {
            Some(path) => {
                let d = CameraConfig {
                    width: whole("image_width", c.image_width)?,
                    height: whole("image_height", c.image_height)?,
                    // The camera's own rate unless one is asked for.
                    fps: cli.fps.or(p.number("fps")?),
                    exposure_us: c.exposure_us.or(p.number("exposure_us")?),
                    pixel_format: c.pixel_format.clone().or(p.text("pixel_format")?),
                    ..CameraConfig::new(path)
                };
                d.check()?;
                Some(d)
            }
            // No device anywhere: its flags are an error.
            None => c.live(None)?,
        };
        let fps = cli.fps.or(p.number("fps")?).unwrap_or(15.0);
        if !(fps.is_finite() && fps > 0.0) {
            return Err(SettingsError::OutOfRange {
                key: "fps",
                value: fps,
                range: "a positive number",
            });
        }
        let wait = cli.wait.or(p.number("wait")?).unwrap_or(10.0);
        if !(wait.is_finite() && wait >= 0.0) {
            return Err(SettingsError::OutOfRange {
                key: "wait",
                value: wait,
                range: "a number of seconds, 0 or more",
            });
        }
        Ok(Self {
            frames,
            scenario,
            device,
            fps,
            frame_id: cli
                .frame_id
                .clone()
                .or(p.text("frame_id")?)
                .unwrap_or_else(|| "camera_optical".into()),
            repeat: cli.repeat || p.flag("loop")?.unwrap_or(false),
            wait,
            camera: camera.or(p.path("camera")?),
            image_topic: image_topic
                .or(p.text("image_topic")?)
                .unwrap_or_else(|| "camera/image_raw".into()),
        })
    }
}

/// A path as a parameter shows it: absolute, so that `ros2 param get`
/// means the same file wherever it is asked from.
fn absolute_text(p: &Path) -> String {
    std::path::absolute(p)
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

impl LocatorSettings {
    /// The settings as the node's ROS 2 parameters.
    pub fn ros_parameters(&self) -> Vec<(String, Param)> {
        let path = |p: &PathBuf| Param::Text(absolute_text(p));
        let mut out = vec![
            ("map".to_owned(), path(&self.map)),
            ("camera".to_owned(), path(&self.camera)),
            ("image_topic".to_owned(), Param::Text(self.image_topic.clone())),
            ("map_frame".to_owned(), Param::Text(self.map_frame.clone())),
            ("robot_frame".to_owned(), Param::Text(self.robot_frame.clone())),
            (
                "transform_tolerance".to_owned(),
                Param::Double(self.transform_tolerance),
            ),
            ("accel_sigma".to_owned(), Param::Double(self.accel_sigma)),
            ("max_bridge".to_owned(), Param::Double(self.max_bridge)),
            ("hazard_radius".to_owned(), Param::Double(self.hazard_radius)),
            (
                "camera_in_base".to_owned(),
                Param::DoubleArray(self.mount.camera_in_base.to_vec()),
            ),
            ("camera_yaw_in_base".to_owned(), Param::Double(self.mount.yaw_in_base)),
            (
                "allow_overlapping_bands".to_owned(),
                Param::Bool(self.allow_overlapping_bands),
            ),
        ];
        if let Some(h) = self.height {
            out.push(("height".to_owned(), Param::Double(h)));
        }
        if let Some(m) = &self.model {
            out.push(("model".to_owned(), path(m)));
        }
        if let Some(r) = &self.registry {
            out.push(("registry".to_owned(), Param::Text(r.prefix.clone())));
            out.push(("registry_connect".to_owned(), Param::Text(r.connect.join(","))));
        }
        if let Some(f) = &self.odom_frame {
            out.push(("odom_frame".to_owned(), Param::Text(f.clone())));
        }
        out.push(("tf".to_owned(), Param::Text(self.tf.name().to_owned())));
        let s = &self.sensors;
        for (key, topic) in [("odom_topic", &s.odom_topic), ("imu_topic", &s.imu_topic)] {
            if let Some(t) = topic {
                out.push((key.to_owned(), Param::Text(t.clone())));
            }
        }
        out.push((
            "odometry_sigma".to_owned(),
            Param::DoubleArray(s.odometry_sigma.to_vec()),
        ));
        out.push((
            "imu_tilt_sigma".to_owned(),
            Param::Double(s.imu_tilt_sigma_rad.to_degrees()),
        ));
        out.push(("max_sigma".to_owned(), Param::Double(s.max_sigma_m)));
        out
    }
}

/// `None` for an empty name (a parameter file's way of saying none).
fn non_empty(s: Option<String>) -> Option<String> {
    s.filter(|s| !s.is_empty())
}

/// The locator's parameters that `ros2 param set` may change while it
/// runs ([`LiveParameter`]; the others need a restart: they shape the
/// nodes and the models), each with the middleware's check of its range.
pub const LOCATOR_SETTABLE: [Settable; 4] = [
    settable(LiveParameter::AccelSigma),
    settable(LiveParameter::MaxBridge),
    settable(LiveParameter::HazardRadius),
    settable(LiveParameter::TransformTolerance),
];

const fn settable(p: LiveParameter) -> Settable {
    Settable {
        name: p.name(),
        check: match p.range() {
            Range::Positive => |v| double(v).and_then(|v| Range::Positive.check(v).map_err(|e| e.to_string())),
            Range::NotNegative => |v| double(v).and_then(|v| Range::NotNegative.check(v).map_err(|e| e.to_string())),
        },
    }
}

/// A double parameter's value (the middleware's validator takes a reason
/// as text).
fn double(p: &Param) -> Result<f64, String> {
    match p {
        Param::Double(v) => Ok(*v),
        _ => Err("must be a double (write 2.0, not 2)".into()),
    }
}

impl CameraSettings {
    /// The settings as the camera node's ROS 2 parameters.
    pub fn ros_parameters(&self) -> Vec<(String, Param)> {
        let mut out = vec![
            ("fps".to_owned(), Param::Double(self.fps)),
            ("frame_id".to_owned(), Param::Text(self.frame_id.clone())),
            ("loop".to_owned(), Param::Bool(self.repeat)),
            ("wait".to_owned(), Param::Double(self.wait)),
            ("image_topic".to_owned(), Param::Text(self.image_topic.clone())),
        ];
        if let Some(s) = &self.scenario {
            out.push(("scenario".to_owned(), Param::Text(s.clone())));
        }
        if !self.frames.is_empty() {
            out.push((
                "frames".to_owned(),
                Param::TextArray(self.frames.iter().map(|p| absolute_text(p)).collect()),
            ));
        }
        if let Some(c) = &self.camera {
            out.push(("camera".to_owned(), Param::Text(absolute_text(c))));
        }
        if let Some(d) = &self.device {
            out.push(("device".to_owned(), Param::Text(d.device.display().to_string())));
            for (key, v) in [("image_width", d.width), ("image_height", d.height)] {
                if let Some(v) = v {
                    out.push((key.to_owned(), Param::Integer(i64::from(v))));
                }
            }
            if let Some(us) = d.exposure_us {
                out.push(("exposure_us".to_owned(), Param::Double(us)));
            }
            if let Some(f) = &d.pixel_format {
                out.push(("pixel_format".to_owned(), Param::Text(f.clone())));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn read(text: &str, camera: bool) -> (tempfile::TempDir, NodeParameters) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.yaml");
        std::fs::write(&path, text).unwrap();
        let p = if camera {
            NodeParameters::read(Some(&path), "/", CAMERA_NODE, &CAMERA_PARAMETERS, &LOCATOR_PARAMETERS)
        } else {
            NodeParameters::read(Some(&path), "/", LOCATOR_NODE, &LOCATOR_PARAMETERS, &CAMERA_PARAMETERS)
        };
        (dir, p.unwrap())
    }

    fn file(text: &str) -> (tempfile::TempDir, NodeParameters) {
        read(text, false)
    }

    #[test]
    fn the_command_line_wins_and_defaults_fill_the_rest() {
        let (dir, p) =
            file("vlp_locator:\n  ros__parameters:\n    map: m.toml\n    camera: c.yaml\n    hazard_radius: 3.0\n");
        let cli = LocatorOptions {
            hazard_radius: Some(0.5),
            ..LocatorOptions::default()
        };
        let s = LocatorSettings::resolve(&cli, &p).unwrap();
        assert_eq!(s.map, dir.path().join("m.toml"));
        assert_eq!((s.hazard_radius, s.transform_tolerance, s.max_bridge), (0.5, 0.1, 1.0));
        assert_eq!((s.map_frame.as_str(), s.robot_frame.as_str()), ("map", "base_link"));
    }

    #[test]
    fn tf_follows_the_odometry_s_frame_unless_told_and_sensors_come_from_the_file() {
        let (_dir, p) = file(
            "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    odom_topic: /odom\n    imu_topic: /imu\n    odometry_sigma: [0.002, 0.002, 0.0005]\n",
        );
        let plain = LocatorSettings::resolve(&LocatorOptions::default(), &p).unwrap();
        assert_eq!(plain.tf, TfMode::MapBase);
        assert_eq!(plain.sensors.odom_topic.as_deref(), Some("/odom"));
        assert_eq!(plain.sensors.odometry_sigma, [0.002, 0.002, 0.0005]);
        assert!((plain.sensors.imu_tilt_sigma_rad - 0.1f64.to_radians()).abs() < 1e-15);
        let with = |odom: Option<&str>, tf: Option<&str>| {
            LocatorSettings::resolve(
                &LocatorOptions {
                    odom_frame: odom.map(str::to_owned),
                    tf: tf.map(str::to_owned),
                    ..LocatorOptions::default()
                },
                &p,
            )
        };
        assert_eq!(with(Some("odom"), None).unwrap().tf, TfMode::MapOdom);
        assert_eq!(with(None, Some("none")).unwrap().tf, TfMode::None);
        assert_eq!(with(Some("odom"), Some("none")).unwrap().tf, TfMode::None);
        assert_eq!(
            with(None, Some("map-odom")).unwrap_err().to_string(),
            "tf `map-odom`: map -> odom needs the odometry's frame (--odom-frame)"
        );
        assert!(with(Some("odom"), Some("map-base")).is_err());
        assert!(
            with(None, Some("odom"))
                .unwrap_err()
                .to_string()
                .contains("map-base, map-odom or none")
        );
        let published = with(None, Some("none")).unwrap().ros_parameters();
        assert!(
            published
                .iter()
                .any(|(k, v)| k == "tf" && *v == Param::Text("none".into()))
        );
        assert!(published.iter().any(|(k, _)| k == "odom_topic"));
    }

    #[test]
    fn each_bad_setting_is_named() {
        let (_dir, p) = file("vlp_locator:\n  ros__parameters:\n    camera: c.yaml\n");
        let err = LocatorSettings::resolve(&LocatorOptions::default(), &p).unwrap_err();
        assert_eq!(err.to_string(), "no map: give --map or `map` in --params-file");
        let cli = LocatorOptions {
            map: Some("m".into()),
            transform_tolerance: Some(-1.0),
            ..LocatorOptions::default()
        };
        let err = LocatorSettings::resolve(&cli, &p).unwrap_err();
        assert_eq!(
            err.to_string(),
            "transform_tolerance -1: must be a number of seconds, 0 or more"
        );
        let cli = LocatorOptions {
            map: Some("m".into()),
            camera_in_base: Some(vec![0.0, f64::NAN, 1.0]),
            ..LocatorOptions::default()
        };
        assert!(matches!(LocatorSettings::resolve(&cli, &p), Err(SettingsError::Mount)));
        let cli = LocatorOptions {
            map: Some("m".into()),
            odom_frame: Some("map".into()),
            ..LocatorOptions::default()
        };
        assert!(matches!(
            LocatorSettings::resolve(&cli, &p),
            Err(SettingsError::OdomFrame { .. })
        ));
    }

    #[test]
    fn the_camera_node_has_one_source_and_device_flags_need_a_device() {
        let (_dir, p) = read("vlp_camera:\n  ros__parameters:\n    scenario: corridor\n", true);
        let builtin = |name: &str| name == "corridor";
        let s = CameraSettings::resolve(&CameraOptions::default(), &p, None, None, &builtin).unwrap();
        assert_eq!((s.scenario.as_deref(), s.fps, s.wait), (Some("corridor"), 15.0, 10.0));
        // Frames on the command line replace the file's scenario.
        let cli = CameraOptions {
            frames: vec!["a.png".into()],
            ..CameraOptions::default()
        };
        let s = CameraSettings::resolve(&cli, &p, None, None, &builtin).unwrap();
        assert_eq!((s.frames.len(), s.scenario), (1, None));
        let cli = CameraOptions {
            frames: vec!["a.png".into()],
            camera: DeviceOptions {
                image_width: Some(640),
                ..DeviceOptions::default()
            },
            ..CameraOptions::default()
        };
        let err = CameraSettings::resolve(&cli, &p, None, None, &builtin).unwrap_err();
        assert_eq!(err.to_string(), "--image-width is for a V4L2 camera: give --device too");
        let err = CameraSettings::resolve(
            &CameraOptions::default(),
            &NodeParameters::default(),
            None,
            None,
            &builtin,
        )
        .unwrap_err();
        assert!(matches!(err, SettingsError::NoFrames));
    }
    #[test]
    fn the_registry_from_the_file_or_the_flags() {
        let (_dir, p) = file(
            "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    registry: plant/a/registry\n    registry_connect: tcp/10.0.0.2:7447, tcp/10.0.0.3:7447\n",
        );
        let s = LocatorSettings::resolve(&LocatorOptions::default(), &p).unwrap();
        let r = s.registry.clone().unwrap();
        assert_eq!(r.prefix, "plant/a/registry");
        assert_eq!(r.connect, ["tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]);
        assert!(
            s.ros_parameters()
                .contains(&("registry".to_owned(), Param::Text("plant/a/registry".into())))
        );
        let cli = LocatorOptions {
            registry_connect: Some(vec!["tcp/127.0.0.1:7447".into()]),
            ..LocatorOptions::default()
        };
        let s = LocatorSettings::resolve(&cli, &p).unwrap();
        assert_eq!(s.registry.unwrap().connect, ["tcp/127.0.0.1:7447"]);
        // An empty prefix: no registry.
        let cli = LocatorOptions {
            registry: Some(String::new()),
            ..LocatorOptions::default()
        };
        assert_eq!(LocatorSettings::resolve(&cli, &p).unwrap().registry, None);
    }

    #[test]
    fn overlapping_bands_are_allowed_by_the_file_or_the_flag() {
        let (_dir, p) = read(
            "vlp_locator:\n  ros__parameters:\n    map: m.toml\n    camera: c.yaml\n",
            false,
        );
        let s = LocatorSettings::resolve(&LocatorOptions::default(), &p).unwrap();
        assert!(!s.allow_overlapping_bands);
        assert!(
            s.ros_parameters()
                .contains(&("allow_overlapping_bands".to_owned(), Param::Bool(false)))
        );
        let (_dir, p) = read(
            "vlp_locator:\n  ros__parameters:\n    map: m.toml\n    camera: c.yaml\n    allow_overlapping_bands: true\n",
            false,
        );
        assert!(
            LocatorSettings::resolve(&LocatorOptions::default(), &p)
                .unwrap()
                .allow_overlapping_bands
        );
        let (_dir, p) = read(
            "vlp_locator:\n  ros__parameters:\n    map: m.toml\n    camera: c.yaml\n",
            false,
        );
        let flag = LocatorOptions {
            allow_overlapping_bands: Some(true),
            ..LocatorOptions::default()
        };
        assert!(LocatorSettings::resolve(&flag, &p).unwrap().allow_overlapping_bands);
    }
}
