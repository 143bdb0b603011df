//! The ROS 2 locator node's logic, as a state machine: images, odometry
//! and parameter changes in; poses, `/tf`, the path, markers, hazard
//! warnings, diagnostics and the location service's answers out. The
//! middleware (Zenoh or DDS) stays in `vlp-ros`; the node there feeds this
//! and publishes what it gives back, so everything here is tested without
//! one. The time that decides what is published and answered is passed in
//! (`now`), never read, so that a test can say what a second of silence
//! does; only the time spent on each image, for the diagnostics, is
//! measured.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use vlp_core::{Frame, LampMap};
use vlp_filter::{FilterConfig, Source};
use vlp_ros::msg::{
    DiagnosticArray, DiagnosticStatus, Header, Imu, MarkerArray, Odometry, Path, PoseStamped,
    PoseWithCovarianceStamped, StringMsg, TfMessage, Time, TransformStamped,
};
use vlp_ros::results::{CameraMount, GetPoseResponse, PoseReport, RosFrames, lamp_markers, recognised_markers};
use vlp_ros::tf::{OdomCorrection, Rigid};

use crate::AppError;
use crate::node_settings::TfMode;
use crate::sequence::{Input, Sequence};

/// The locator's parameters that may change while it runs (`ros2 param
/// set`); the others shape the node and its models and need a restart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveParameter {
    /// `accel_sigma`: the filter's acceleration, m/s^2.
    AccelSigma,
    /// `max_bridge`: longest stretch bridged by prediction, seconds.
    MaxBridge,
    /// `hazard_radius`: how near a hazard lamp warns, metres.
    HazardRadius,
    /// `transform_tolerance`: how far ahead `map -> odom` is stamped,
    /// seconds.
    TransformTolerance,
}

/// What values a live parameter takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// Finite and above 0.
    Positive,
    /// Finite, 0 or more.
    NotNegative,
}

/// A value outside a parameter's range.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{value} is not {}", match range { Range::Positive => "a positive number", Range::NotNegative => "a number, 0 or more" })]
pub struct OutOfRange {
    /// The value refused.
    pub value: f64,
    /// The range it is not in.
    pub range: Range,
}

/// Why a live parameter's new value was not taken.
#[derive(Debug, thiserror::Error)]
pub enum ParameterError {
    /// Outside the parameter's range.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
    /// The filter refused the settings it makes.
    #[error(transparent)]
    Filter(#[from] AppError),
}

impl Range {
    /// Whether `v` is in the range.
    pub fn check(self, v: f64) -> Result<(), OutOfRange> {
        let inside = match self {
            Range::Positive => v.is_finite() && v > 0.0,
            Range::NotNegative => v.is_finite() && v >= 0.0,
        };
        if inside {
            Ok(())
        } else {
            Err(OutOfRange { value: v, range: self })
        }
    }
}

impl LiveParameter {
    /// Every live parameter.
    pub const ALL: [LiveParameter; 4] = [
        LiveParameter::AccelSigma,
        LiveParameter::MaxBridge,
        LiveParameter::HazardRadius,
        LiveParameter::TransformTolerance,
    ];

    /// Its ROS 2 name.
    pub const fn name(self) -> &'static str {
        match self {
            LiveParameter::AccelSigma => "accel_sigma",
            LiveParameter::MaxBridge => "max_bridge",
            LiveParameter::HazardRadius => "hazard_radius",
            LiveParameter::TransformTolerance => "transform_tolerance",
        }
    }

    /// The values it takes.
    pub const fn range(self) -> Range {
        match self {
            LiveParameter::AccelSigma | LiveParameter::MaxBridge => Range::Positive,
            LiveParameter::HazardRadius | LiveParameter::TransformTolerance => Range::NotNegative,
        }
    }

    /// Whether the pose filter uses it.
    fn shapes_filter(self) -> bool {
        matches!(self, LiveParameter::AccelSigma | LiveParameter::MaxBridge)
    }
}

/// The locator's settings that may change while it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveSettings {
    /// The filter's acceleration standard deviation, m/s^2.
    pub accel_sigma_m_s2: f64,
    /// Longest stretch without a measured pose bridged by prediction, and
    /// how old a pose the location service still calls current, seconds.
    pub max_bridge_s: f64,
    /// Warn of a lamp's hazard note within this distance, metres (0: never).
    pub hazard_radius_m: f64,
    /// How far ahead of its image's time `map -> odom` is stamped, seconds.
    pub transform_tolerance_s: f64,
}

impl LiveSettings {
    /// The value of `p`.
    pub fn get(&self, p: LiveParameter) -> f64 {
        let mut copy = *self;
        *copy.slot(p)
    }

    fn slot(&mut self, p: LiveParameter) -> &mut f64 {
        match p {
            LiveParameter::AccelSigma => &mut self.accel_sigma_m_s2,
            LiveParameter::MaxBridge => &mut self.max_bridge_s,
            LiveParameter::HazardRadius => &mut self.hazard_radius_m,
            LiveParameter::TransformTolerance => &mut self.transform_tolerance_s,
        }
    }

    /// The pose filter these settings ask for.
    pub fn filter(&self) -> FilterConfig {
        FilterConfig {
            accel_sigma: self.accel_sigma_m_s2,
            max_bridge_s: self.max_bridge_s,
            ..FilterConfig::default()
        }
    }
}

/// The node's fixed settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeConfig {
    /// The map's and the robot's frames.
    pub frames: RosFrames,
    /// The image topic, for the diagnostics' messages.
    pub image_topic: String,
    /// The odometry's frame, for `map -> odom`.
    pub odom_frame: Option<String>,
    /// What goes on `/tf` (`map -> odom` needs `odom_frame`).
    pub tf: TfMode,
    /// The wheel odometry comes as `nav_msgs/Odometry` (the sequence built
    /// with odometry): an image waits for the odometry of its time.
    pub odometry_topic: bool,
    /// The camera in the base frame: the poses are the base's.
    pub mount: CameraMount,
}

/// A message for the node to publish.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// On `/vlp/pose`.
    Pose(Box<PoseWithCovarianceStamped>),
    /// On `/tf`.
    Tf(TfMessage),
    /// On `/vlp/path`.
    Path(Path),
    /// On `/vlp/markers`.
    Markers(MarkerArray),
    /// On `/vlp/hazards`.
    Hazard(StringMsg),
    /// On `/diagnostics`.
    Diagnostics(DiagnosticArray),
    /// To the plant's registry: what the image showed of its lamps.
    Sightings(Box<vlp_registry::health::SightingsRecord>),
}

/// A note for the node's log.
pub type LogLine = String;

/// Which map the node locates with, for the diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct MapVersion {
    /// The registry's version (`None`: a map file's, no registry).
    pub version: Option<u64>,
    /// The map's fingerprint.
    pub fingerprint: String,
    /// Where it came from (`registry`, or the file).
    pub origin: String,
}

/// How the node stands with the plant's registry.
#[derive(Debug, Clone, PartialEq)]
pub enum RegistryLink {
    /// No registry: the map file only.
    None,
    /// The registry is up and followed.
    Up,
    /// The registry is not reachable (since the given instant, or since
    /// the start): the last map is kept.
    Lost {
        /// Since when.
        since: Instant,
        /// What was seen (no answer at start, its token gone).
        why: String,
    },
}

/// The locator node's state between messages.
pub struct LocatorNode {
    sequence: Sequence,
    map: LampMap,
    config: NodeConfig,
    live: LiveSettings,
    odometry: Option<OdomCorrection>,
    health: Health,
    hardware: String,
    path: Path,
    latest: Option<(PoseWithCovarianceStamped, Instant)>,
    last_t: Option<f64>,
    last_diagnostics: Instant,
    last_path: Instant,
    last_lamps: Option<Instant>,
    warned: HashMap<u16, Instant>,
    log: Vec<LogLine>,
    /// An image waiting for the odometry of its time, and when it came.
    pending: Option<Pending>,
    /// Odometry and IMU messages taken.
    sensor_messages: (u64, u64),
    /// The map located with, and the stamp of the first image located
    /// with it (`None` until one is).
    map_version: MapVersion,
    map_since_s: Option<f64>,
    registry: RegistryLink,
    /// The robot's name in its sightings, when it reports them.
    sightings_robot: Option<String>,
}

/// An image received before the odometry of its stamp.
struct Pending {
    received: Instant,
    t_s: f64,
    frame: Frame,
    frame_id: String,
}

/// How long a `map -> odom` correction waits for odometry of its time.
const ODOMETRY_WAIT_S: f64 = 0.5;
/// The path keeps a pose every this many seconds at most ...
const PATH_STEP_S: f64 = 0.1;
/// ... up to this many, then drops the oldest minute (`PATH_TRIM`): the
/// last 10 to 11 minutes, so that a node that runs for days does not grow.
const PATH_MAX: usize = 6600;
const PATH_TRIM: usize = 600;

impl LocatorNode {
    /// A node over `sequence` (whose locator has `map`), started at `now`.
    pub fn new(sequence: Sequence, map: LampMap, config: NodeConfig, live: LiveSettings, now: Instant) -> Self {
        let odometry = match (config.tf, &config.odom_frame) {
            (TfMode::MapOdom, Some(odom)) => Some(OdomCorrection::new(odom, &config.frames.robot, ODOMETRY_WAIT_S)),
            _ => None,
        };
        let health = Health {
            odometry: odometry.as_ref().map(|_| None),
            ..Health::default()
        };
        let path = Path {
            header: Header {
                stamp: Time::default(),
                frame_id: config.frames.map.clone(),
            },
            poses: Vec::new(),
        };
        Self {
            sequence,
            map,
            config,
            live,
            odometry,
            health,
            hardware: String::new(),
            path,
            latest: None,
            last_t: None,
            last_diagnostics: now,
            last_path: now,
            last_lamps: None,
            warned: HashMap::new(),
            log: Vec::new(),
            pending: None,
            sensor_messages: (0, 0),
            map_version: MapVersion {
                version: None,
                fingerprint: String::new(),
                origin: String::new(),
            },
            map_since_s: None,
            registry: RegistryLink::None,
            sightings_robot: None,
        }
    }

    /// Reports, after every located image, what it showed of the lamps
    /// (seen, with tone and level; expected in view and not seen), as
    /// `robot`: the registry's lamp health is made of them.
    pub fn report_sightings(&mut self, robot: &str) {
        self.sightings_robot = Some(robot.to_owned());
    }

    /// Says which map the node starts with (a registry's version, or a
    /// file's), for the diagnostics.
    pub fn set_map_version(&mut self, version: MapVersion, registry: RegistryLink) {
        self.map_version = version;
        self.registry = registry;
    }

    /// Locates the next images with `map` and its `locator` (a new
    /// version from the registry): taken between two images, so that no
    /// image is located with a mix of both; the hazard warnings and the
    /// lamp markers follow it at once. A log line saying so.
    pub fn replace_map(&mut self, map: LampMap, locator: vlp_pipeline::Locator, version: MapVersion) -> LogLine {
        // An image waiting for odometry was received under the old map;
        // it is located with the new one, as every image after the change.
        self.sequence.replace_locator(locator);
        let line = format!(
            "map version {} (fingerprint {}, {} lamps) taken from {}, was {}",
            version.version.map_or_else(|| "-".to_owned(), |v| v.to_string()),
            version.fingerprint,
            map.lamps().len(),
            version.origin,
            self.map_version
                .version
                .map_or_else(|| "a map file's".to_owned(), |v| format!("version {v}")),
        );
        self.map = map;
        self.map_version = version;
        self.map_since_s = None;
        self.last_lamps = None;
        line
    }

    /// The registry's state now.
    pub fn registry_link(&mut self, link: RegistryLink) {
        self.registry = link;
    }

    /// The map located with now.
    pub fn map_version(&self) -> &MapVersion {
        &self.map_version
    }

    /// The notes for the node's log since the last call (images that did
    /// not decode, a sequence that could not start over).
    pub fn take_log(&mut self) -> Vec<LogLine> {
        std::mem::take(&mut self.log)
    }

    /// The live settings now.
    pub fn live(&self) -> LiveSettings {
        self.live
    }

    /// Images received and poses published so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.health.total_received, self.health.total_published)
    }

    /// Odometry and IMU messages taken so far.
    pub fn sensor_counts(&self) -> (u64, u64) {
        self.sensor_messages
    }

    /// Whether the node reads the odometry's `odom -> base` from `/tf`
    /// (for `map -> odom`, without an odometry topic).
    pub fn wants_odometry(&self) -> bool {
        self.odometry.is_some() && !self.config.odometry_topic
    }

    /// A live parameter's new value (already checked against its range by
    /// the middleware); a log line when it changed. An out-of-range value
    /// is refused here too.
    pub fn set_parameter(&mut self, p: LiveParameter, v: f64) -> Result<Option<LogLine>, ParameterError> {
        p.range().check(v)?;
        let was = self.live.get(p);
        if was == v {
            return Ok(None);
        }
        let mut live = self.live;
        *live.slot(p) = v;
        if p.shapes_filter() {
            self.sequence.reconfigure_filter(live.filter())?;
        }
        self.live = live;
        Ok(Some(format!("parameter {} set to {v} (was {was})", p.name())))
    }

    /// What is due at `now` (`wall_s`: the wall clock, seconds, for the
    /// stamps): the diagnostics once a second, the map's lamps every five
    /// seconds (for viewers that join late).
    pub fn tick(&mut self, now: Instant, wall_s: f64) -> Vec<Output> {
        let mut out = Vec::new();
        // An image waits for its odometry no longer than a correction does.
        if self
            .pending
            .as_ref()
            .is_some_and(|p| now.saturating_duration_since(p.received).as_secs_f64() >= ODOMETRY_WAIT_S)
        {
            out.extend(self.process_pending(now));
        }
        let period = now.saturating_duration_since(self.last_diagnostics).as_secs_f64();
        if period >= 1.0 {
            let mut status = self
                .health
                .report(&self.config.image_topic, period, &self.hardware, now);
            self.map_diagnostics(&mut status, now);
            out.push(Output::Diagnostics(DiagnosticArray {
                header: Header {
                    stamp: Time::from_secs(wall_s),
                    frame_id: String::new(),
                },
                status: vec![status],
            }));
            self.last_diagnostics = now;
        }
        if self
            .last_lamps
            .is_none_or(|t| now.saturating_duration_since(t) >= Duration::from_secs(5))
        {
            out.push(Output::Markers(lamp_markers(&self.map, &self.config.frames, wall_s)));
            self.last_lamps = Some(now);
        }
        out
    }

    /// The map's version in the diagnostics (each image's version is the
    /// one whose first image's stamp is the latest at or before its own),
    /// and a lost registry as a warning.
    fn map_diagnostics(&self, status: &mut DiagnosticStatus, now: Instant) {
        let v = &self.map_version;
        let values = [
            (
                "map version",
                v.version
                    .map_or_else(|| "none (a map file)".to_owned(), |n| n.to_string()),
            ),
            (
                "map version from stamp",
                self.map_since_s
                    .map_or_else(|| "no image yet".to_owned(), |t| format!("{t:.6}")),
            ),
            ("map fingerprint", v.fingerprint.clone()),
            ("map from", v.origin.clone()),
        ];
        status.values.extend(values.map(|(k, v)| (k.to_owned(), v)));
        let registry = match &self.registry {
            RegistryLink::None => None,
            RegistryLink::Up => Some("up".to_owned()),
            RegistryLink::Lost { since, why } => {
                let lost = format!(
                    "not reachable for {:.0} s ({why}): locating with {}",
                    now.saturating_duration_since(*since).as_secs_f64(),
                    v.version
                        .map_or_else(|| "the map file".to_owned(), |n| format!("its version {n}, kept")),
                );
                if status.level == DiagnosticStatus::OK {
                    status.level = DiagnosticStatus::WARN;
                    status.message = format!("registry {lost}");
                }
                Some(lost)
            }
        };
        if let Some(r) = registry {
            status.values.push(("registry".to_owned(), r));
        }
    }

    /// The location service's answer at `now`: the latest pose, current if
    /// it is no older than `max_bridge`.
    pub fn get_pose(&self, now: Instant) -> GetPoseResponse {
        match &self.latest {
            Some((pose, at)) => {
                let age = now.saturating_duration_since(*at).as_secs_f64();
                GetPoseResponse {
                    ok: age <= self.live.max_bridge_s,
                    pose: pose.clone(),
                    message: if age <= self.live.max_bridge_s {
                        String::new()
                    } else {
                        format!("no pose for {age:.1} s")
                    },
                }
            }
            None => GetPoseResponse {
                ok: false,
                pose: PoseReport {
                    t: 0.0,
                    position: [0.0; 3],
                    yaw: 0.0,
                    covariance_xy_yaw: [[0.0; 3]; 3],
                    z_variance: 0.0,
                    lamps: Vec::new(),
                }
                .pose_message(&self.config.frames),
                message: "no pose yet".into(),
            },
        }
    }

    /// A wheel odometry message heard (`nav_msgs/Odometry`: the base's
    /// pose in the odometry's frame at its stamp): into the sequence, by
    /// its stamp; with `map -> odom`, its pose is the odometry's `odom ->
    /// base`. What it lets out: an image that waited for it, corrections.
    pub fn odometry_message(&mut self, now: Instant, m: &Odometry) -> Vec<Output> {
        let t = m.header.stamp.as_secs();
        let [x, y, _] = m.pose.position;
        let [qx, qy, qz, qw] = m.pose.orientation;
        // The base's heading; the filter carries the camera's, turned by
        // the mount's yaw (the odometry's steps then come in its frame).
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        if ![t, x, y, yaw].iter().all(|v| v.is_finite()) {
            self.health.last = format!("odometry at {t} s: a pose that is not numbers, left out");
            self.log.push(self.health.last.clone());
            return Vec::new();
        }
        self.sensor_messages.0 += 1;
        if self.sensor_messages.0 == 1 {
            self.log.push(format!("first odometry message, stamped {t:.3} s"));
        }
        self.sequence.odometry_sample(vlp_core::sensors::OdometryRecord {
            t,
            x,
            y,
            yaw: vlp_core::normalize_angle(yaw + self.config.mount.yaw_in_base),
            vx: Some(m.twist[0][0]).filter(|v| v.is_finite()),
            wz: Some(m.twist[1][2]).filter(|v| v.is_finite()),
        });
        let mut out = Vec::new();
        if self.pending.as_ref().is_some_and(|p| p.t_s <= t) {
            out.extend(self.process_pending(now));
        }
        if let Some(correction) = &mut self.odometry {
            correction.odometry(&TfMessage {
                transforms: vec![TransformStamped {
                    header: m.header.clone(),
                    child_frame_id: m.child_frame_id.clone(),
                    transform: m.pose,
                }],
            });
            self.health.odometry = Some(correction.buffer().newest());
            out.extend(self.corrections(self.last_t));
        }
        out
    }

    /// An IMU message heard (`sensor_msgs/Imu`): its roll and pitch into
    /// the sequence, by its stamp.
    pub fn imu_message(&mut self, m: &Imu) {
        let t = m.header.stamp.as_secs();
        if !(t.is_finite() && m.orientation.iter().all(|v| v.is_finite())) {
            return;
        }
        self.sensor_messages.1 += 1;
        if self.sensor_messages.1 == 1 {
            self.log.push(format!("first IMU message, stamped {t:.3} s"));
        }
        self.sequence.imu_sample(&vlp_core::sensors::ImuRecord {
            t,
            orientation: m.orientation,
            angular_velocity: m.angular_velocity,
        });
    }

    /// A `/tf` message heard (the odometry's `odom -> base`, among
    /// others); the corrections it lets out.
    pub fn odometry(&mut self, tf: &TfMessage) -> Vec<Output> {
        let Some(correction) = &mut self.odometry else {
            return Vec::new();
        };
        correction.odometry(tf);
        self.health.odometry = Some(correction.buffer().newest());
        self.corrections(self.last_t)
    }

    /// An image that did not decode, stamped `t_s`, received at `now`:
    /// counted, and logged with `why`.
    pub fn unreadable_image(&mut self, now: Instant, t_s: f64, why: &str) {
        if self.arrived(now, t_s) {
            self.health.image_errors += 1;
            self.health.last = format!("image at {t_s:.3} s: {why}");
            self.log.push(self.health.last.clone());
        }
    }

    /// An image's arrival at `now`, stamped `t_s`: counted, and the
    /// sequence started over if time went back (a bag played again, a
    /// camera restarted). False if it could not be.
    fn arrived(&mut self, now: Instant, t_s: f64) -> bool {
        self.health.received += 1;
        self.health.total_received += 1;
        self.health.last_image = Some(now);
        if self.last_t.is_some_and(|last| t_s < last) {
            if let Err(e) = self.sequence.restart() {
                // The settings were accepted once: they cannot be refused now.
                self.health.last = format!("cannot start over: {}", crate::chain(&e));
                self.log.push(self.health.last.clone());
                return false;
            }
            self.path.poses.clear();
        }
        self.last_t = Some(t_s);
        true
    }

    /// An image, stamped `t_s`, from the camera `frame_id`, received at
    /// `now`: what to publish.
    pub fn image(&mut self, now: Instant, t_s: f64, frame: Frame, frame_id: &str) -> Vec<Output> {
        // One image waits at a time: a newer one lets the older go.
        let mut out = self.process_pending(now);
        if !self.arrived(now, t_s) {
            return out;
        }
        if self.config.odometry_topic && self.sequence.odometry_newest().is_none_or(|newest| newest < t_s) {
            self.pending = Some(Pending {
                received: now,
                t_s,
                frame,
                frame_id: frame_id.to_owned(),
            });
            return out;
        }
        out.extend(self.process(now, t_s, frame, frame_id));
        out
    }

    /// The image that waited for its odometry, whether or not it came.
    fn process_pending(&mut self, now: Instant) -> Vec<Output> {
        match self.pending.take() {
            Some(p) => self.process(now, p.t_s, p.frame, &p.frame_id),
            None => Vec::new(),
        }
    }

    /// An image located and filtered: what to publish.
    fn process(&mut self, now: Instant, t_s: f64, frame: Frame, frame_id: &str) -> Vec<Output> {
        let begun = Instant::now();
        let mut out = Vec::new();
        self.hardware = frame_id.to_owned();
        if self.config.odometry_topic {
            // An image the odometry does not reach is moved by constant
            // velocity: counted, with how far behind the odometry is (a
            // robot's drivers on another clock show as seconds).
            let newest = self.sequence.odometry_newest();
            if newest.is_none_or(|n| n < t_s) {
                self.health.without_odometry += 1;
                self.health.odometry_behind_s = newest.map(|n| t_s - n);
            }
        }
        let full_scale = match &frame {
            Frame::Gray8(_) => f64::from(u8::MAX),
            Frame::Gray16(_) => f64::from(u16::MAX),
        };
        let step = self.sequence.step(t_s, Input::Frame(frame));
        self.map_since_s.get_or_insert(t_s);
        if let (Some(robot), Ok(located)) = (&self.sightings_robot, &step.located) {
            let image = crate::sightings::Seen {
                robot,
                stamp_s: t_s,
                map_version: self.map_version.version,
                full_scale,
            };
            out.push(Output::Sightings(Box::new(crate::sightings::sightings(
                self.sequence.locator(),
                located,
                image,
            ))));
        }
        let busy = begun.elapsed().as_secs_f64();
        self.health.busy_s += busy;
        self.health.worst_s = self.health.worst_s.max(busy);
        // The camera's pose, then the base's (the contract reports the
        // optical centre; ROS wants base_link).
        let (Ok(f), Some(report)) = (
            &step.filtered,
            step.report.as_ref().map(|r| r.base_pose(&self.config.mount)),
        ) else {
            // Neither measured nor honestly predictable: nothing published.
            self.health.unlocated += 1;
            self.health.lamps = step.located.as_ref().map_or(0, |p| p.leds.len());
            self.health.last = match &step.located {
                Err(e) => format!("not located: {e}"),
                Ok(_) => "not located".into(),
            };
            return out;
        };
        match f.source {
            Source::Measured => {
                self.health.measured += 1;
                self.health.last = format!("located with {} lamp(s)", report.lamps.len());
            }
            Source::Predicted => {
                self.health.predicted += 1;
                self.health.last = "bridging by prediction: fewer than 2 lamps recognised".into();
            }
            Source::OneLamp => {
                self.health.measured += 1;
                self.health.last = "located with one lamp and the heading carried".into();
            }
            Source::Odometry => {
                self.health.predicted += 1;
                self.health.last = "dead reckoning on the wheel odometry: fewer than 2 lamps recognised".into();
            }
        }
        self.health.lamps = report.lamps.len();
        self.health.total_published += 1;
        let pose = report.pose_message(&self.config.frames);
        out.push(Output::Pose(Box::new(pose.clone())));
        match (&mut self.odometry, self.config.tf) {
            (Some(correction), _) => {
                correction.pose(t_s, Rigid::from_position_yaw(report.position, report.yaw));
                out.extend(self.corrections(Some(t_s)));
            }
            (None, TfMode::None) => {}
            (None, _) => out.push(Output::Tf(report.tf_message(&self.config.frames))),
        }
        out.push(Output::Markers(recognised_markers(
            &self.map,
            &report,
            &self.config.frames,
        )));
        if self
            .path
            .poses
            .last()
            .is_none_or(|p| t_s - p.header.stamp.as_secs() >= PATH_STEP_S)
        {
            self.path.poses.push(PoseStamped {
                header: pose.header.clone(),
                pose: pose.pose,
            });
            if self.path.poses.len() > PATH_MAX {
                self.path.poses.drain(..PATH_TRIM);
            }
        }
        self.path.header.stamp = pose.header.stamp;
        if now.saturating_duration_since(self.last_path) >= Duration::from_secs(1) {
            out.push(Output::Path(self.path.clone()));
            self.last_path = now;
        }
        out.extend(self.hazards(now, [report.position[0], report.position[1]]));
        self.latest = Some((pose, now));
        out
    }

    /// The seed's §II-B: the lamps by stairs and large equipment warn the
    /// robot as it comes near them, each once a second at most.
    fn hazards(&mut self, now: Instant, xy: [f64; 2]) -> Vec<Output> {
        self.health.hazards.clear();
        let mut out = Vec::new();
        if self.live.hazard_radius_m <= 0.0 {
            return out;
        }
        for (lamp, distance) in self.map.hazards_near(xy, self.live.hazard_radius_m) {
            let note = lamp.hazard.as_deref().unwrap_or_default();
            let text = match &lamp.name {
                Some(name) => format!("lamp {} ({name}): {note}, {distance:.2} m away", lamp.id),
                None => format!("lamp {}: {note}, {distance:.2} m away", lamp.id),
            };
            if self
                .warned
                .get(&lamp.id)
                .is_none_or(|at| now.saturating_duration_since(*at) >= Duration::from_secs(1))
            {
                out.push(Output::Hazard(StringMsg { data: text.clone() }));
                self.warned.insert(lamp.id, now);
            }
            self.health.hazards.push(text);
        }
        out
    }

    /// The `map -> odom` corrections that the odometry now answers, stamped
    /// `transform_tolerance` ahead of their time; counts the poses it gave
    /// up on.
    fn corrections(&mut self, now: Option<f64>) -> Vec<Output> {
        let (Some(correction), Some(now), Some(odom)) = (&mut self.odometry, now, &self.config.odom_frame) else {
            return Vec::new();
        };
        let before = correction.dropped();
        let ready = correction.ready(now);
        self.health.uncorrected += correction.dropped() - before;
        ready
            .into_iter()
            .map(|(t, map_from_odom)| {
                self.health.corrections += 1;
                Output::Tf(TfMessage {
                    transforms: vec![TransformStamped {
                        header: Header {
                            stamp: Time::from_secs(t + self.live.transform_tolerance_s),
                            frame_id: self.config.frames.map.clone(),
                        },
                        child_frame_id: odom.clone(),
                        transform: map_from_odom.to_pose(),
                    }],
                })
            })
            .collect()
    }
}

/// What the node saw in the current diagnostics period.
#[derive(Default)]
struct Health {
    received: u64,
    image_errors: u64,
    measured: u64,
    predicted: u64,
    unlocated: u64,
    busy_s: f64,
    worst_s: f64,
    last_image: Option<Instant>,
    last: String,
    lamps: usize,
    total_received: u64,
    total_published: u64,
    hazards: Vec<String>,
    /// With odometry: `map -> odom` corrections published, poses that got
    /// none (in the period), and the odometry's newest stamp.
    corrections: u64,
    uncorrected: u64,
    odometry: Option<Option<f64>>,
    /// With an odometry topic: images its samples did not reach (in the
    /// period), and by how much the last of them was ahead of it.
    without_odometry: u64,
    odometry_behind_s: Option<f64>,
}

impl Health {
    /// The status of the period, then a fresh period.
    fn report(&mut self, topic: &str, period_s: f64, hardware: &str, now: Instant) -> DiagnosticStatus {
        let (level, message) = match self
            .last_image
            .map(|at| now.saturating_duration_since(at).as_secs_f64())
        {
            None => (DiagnosticStatus::STALE, format!("no image on {topic} yet")),
            Some(quiet) if quiet > 2.0 => (DiagnosticStatus::STALE, format!("no image on {topic} for {quiet:.1} s")),
            Some(_) if self.image_errors > 0 && self.received == self.image_errors => (
                DiagnosticStatus::ERROR,
                format!("no image could be read: {}", self.last),
            ),
            Some(_) if self.without_odometry > 0 => (
                DiagnosticStatus::WARN,
                match self.odometry_behind_s {
                    Some(behind) => format!(
                        "{} image(s) without odometry of their time: its newest {behind:.3} s before the image (another clock?)",
                        self.without_odometry
                    ),
                    None => format!("{} image(s) and no odometry yet", self.without_odometry),
                },
            ),
            Some(_) if self.unlocated > 0 || self.predicted > 0 || self.image_errors > 0 => {
                (DiagnosticStatus::WARN, self.last.clone())
            }
            Some(_) if self.uncorrected > 0 => (
                DiagnosticStatus::WARN,
                match self.odometry {
                    Some(None) => "no odometry on /tf: map -> odom not published".to_owned(),
                    _ => format!("{} pose(s) without odometry of their time", self.uncorrected),
                },
            ),
            Some(_) => (DiagnosticStatus::OK, self.last.clone()),
        };
        let processed = (self.measured + self.predicted + self.unlocated).max(1);
        let values = [
            ("images per second", format!("{:.1}", self.received as f64 / period_s)),
            ("measured", self.measured.to_string()),
            ("predicted", self.predicted.to_string()),
            ("not located", self.unlocated.to_string()),
            ("unreadable images", self.image_errors.to_string()),
            ("lamps in view", self.lamps.to_string()),
            (
                "mean time per image, ms",
                format!("{:.2}", self.busy_s * 1e3 / processed as f64),
            ),
            ("longest time per image, ms", format!("{:.2}", self.worst_s * 1e3)),
            ("images received", self.total_received.to_string()),
            ("poses published", self.total_published.to_string()),
            ("hazards near", self.hazards.join("; ")),
        ]
        .map(|(k, v)| (k.to_owned(), v));
        let mut values = values.to_vec();
        if self.without_odometry > 0 {
            values.push(("images without odometry".into(), self.without_odometry.to_string()));
        }
        if let Some(newest) = self.odometry {
            values.push(("map -> odom published".into(), self.corrections.to_string()));
            values.push(("poses without odometry".into(), self.uncorrected.to_string()));
            values.push((
                "newest odometry, s".into(),
                newest.map_or_else(|| "none".into(), |t| format!("{t:.3}")),
            ));
        }
        *self = Self {
            last_image: self.last_image,
            last: std::mem::take(&mut self.last),
            lamps: self.lamps,
            total_received: self.total_received,
            total_published: self.total_published,
            hazards: std::mem::take(&mut self.hazards),
            odometry: self.odometry,
            ..Self::default()
        };
        DiagnosticStatus {
            level,
            name: "vlp: locator".into(),
            message,
            hardware_id: hardware.to_owned(),
            values,
        }
    }
}
