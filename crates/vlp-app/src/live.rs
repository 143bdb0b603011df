//! The two nodes on a live ROS 2 graph (feature `ros2`): the camera node
//! publishing its [`Frames`], the locator node driving its
//! [`LocatorNode`] state machine, and both in one process on one session.
//! The middleware is `vlp-ros`'s; what to log goes to the caller's `log`,
//! one message at a time, without the node's name.

use std::time::{Duration, Instant};

use vlp_pipeline::{LocatorConfig, TrackingConfig};
use vlp_ros::live::{ImageSubscription, LiveError, Param, PoseServer, RosContext, RosPublisher, RosSubscription};
use vlp_ros::msg::{
    CameraInfo, DiagnosticArray, Header, Image, Imu, MarkerArray, Odometry, Path, PoseWithCovarianceStamped, StringMsg,
    TfMessage, Time,
};
use vlp_ros::results::{RosFrames, camera_info_message, camera_info_topic, topics};

use crate::camera_node::{Frames, FramesError};
use vlp_core::LampMap;
use vlp_pipeline::Locator;
use vlp_registry::service::{Client, Endpoints, Keys, Presence, ServiceError, Updates};
use vlp_registry::store::MapRecord;

use crate::locator_node::{LiveParameter, LiveSettings, LocatorNode, MapVersion, NodeConfig, Output, RegistryLink};
use crate::node_settings::{
    CAMERA_NODE, CameraSettings, LOCATOR_NODE, LOCATOR_SETTABLE, LocatorSettings, RegistrySettings,
};
use crate::sequence::Sequence;

/// Why a node could not run.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// The middleware: a node, publisher or subscription not made, or a
    /// message not sent.
    #[error(transparent)]
    Live(#[from] LiveError),
    /// The camera node's frames or camera file.
    #[error(transparent)]
    Frames(#[from] FramesError),
    /// The locator's map, camera or model.
    #[error(transparent)]
    Setup(#[from] crate::AppError),
    /// The plant's registry could not be followed.
    #[error(transparent)]
    Registry(#[from] ServiceError),
    /// The camera node's thread panicked (in one process with the locator).
    #[error("the camera node panicked")]
    Panicked,
}

/// Where and how long a node runs.
#[derive(Clone, Copy)]
pub struct Run<'a> {
    /// The nodes' namespace.
    pub namespace: &'a str,
    /// Stop at this instant (`None`: when done, or never).
    pub deadline: Option<Instant>,
    /// The ROS domain id (for the log).
    pub domain_id: u16,
}

impl Run<'_> {
    fn over(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// The camera node on `ctx` until its frames are done (or the deadline):
/// it waits up to `settings.wait` for a subscriber, then publishes each
/// frame at its time, stamped from the wall clock at the start, with
/// camera_info beside it. A frame that cannot be read is logged and
/// skipped.
pub fn run_camera(
    ctx: &RosContext,
    run: Run<'_>,
    settings: &CameraSettings,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), NodeError> {
    let image_topic = settings.image_topic.as_str();
    let (mut source, camera_file) = Frames::open(settings)?;
    let node = ctx.node_with_parameters(run.namespace, CAMERA_NODE, &settings.ros_parameters(), &[])?;
    let publisher = RosPublisher::<Image>::new(&node, image_topic)?;
    let info_pub = match &camera_file {
        Some(_) => Some(RosPublisher::<CameraInfo>::new(&node, &camera_info_topic(image_topic))?),
        None => None,
    };
    let wait_until = Instant::now() + Duration::from_secs_f64(settings.wait.max(0.0));
    while node.subscribers(image_topic) == 0 && Instant::now() < wait_until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let start = Instant::now();
    let t0 = wall_time();
    let publish = |frame: &vlp_core::Frame, stamp_s: f64| -> Result<(), NodeError> {
        let header = Header {
            stamp: Time::from_secs(stamp_s),
            frame_id: settings.frame_id.clone(),
        };
        if let (Some(info_pub), Some(cam)) = (&info_pub, &camera_file)
            && let Err(e) = info_pub.publish(&camera_info_message(cam, header.clone()))
        {
            log(&e.to_string());
        }
        publisher.publish(&vlp_ros::image_from_frame(frame, header))?;
        node.spin_parameters();
        Ok(())
    };
    let mut sent = 0u64;
    if let Frames::Live(camera) = &mut source {
        log(&format!("publishing {} on {image_topic}", camera.description()));
        while !run.over() {
            match camera.next_frame().map_err(FramesError::from)? {
                Ok((frame, stamp_s)) => {
                    publish(&frame, stamp_s)?;
                    sent += 1;
                }
                // A damaged frame is skipped; the stream goes on.
                Err(why) => log(&why.to_string()),
            }
        }
    } else {
        let mut schedule = source.schedule(settings.fps, settings.repeat);
        log(&format!(
            "publishing {} frame(s) on {image_topic}, stamps from {t0:.6} s",
            schedule.len()
        ));
        while let Some(slot) = schedule.next_slot() {
            if run.over() {
                break;
            }
            let frame = match source.get(slot.index) {
                Ok(frame) => frame,
                Err(e) => {
                    // One unreadable frame is skipped, the stream goes on.
                    log(&format!("frame {}: {}", slot.index, crate::chain(&e)));
                    continue;
                }
            };
            let due = start + Duration::from_secs_f64(slot.at_s.max(0.0));
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            publish(&frame, t0 + slot.at_s)?;
            sent += 1;
        }
    }
    log(&format!(
        "{sent} frame(s) published on {image_topic} in {:.1} s",
        start.elapsed().as_secs_f64()
    ));
    Ok(())
}

/// The locator node on `ctx` until the deadline, or until `stop()`:
/// images in, poses, /tf, the path, markers, hazards and diagnostics out,
/// the location service answered, the settable parameters followed.
pub fn run_locator(
    ctx: &RosContext,
    run: Run<'_>,
    settings: &LocatorSettings,
    stop: &dyn Fn() -> bool,
    log: &(dyn Fn(&str) + Sync),
) -> Result<(), NodeError> {
    let (file_map, camera) = crate::setup::map_and_camera(&settings.map, &settings.camera)?;
    // An image claiming another size than the camera's is refused before
    // its pixels are decoded.
    let limits = vlp_io::ReadLimits::for_camera_info(&camera);
    let mut follower = settings.registry.as_ref().map(Follower::open).transpose()?;
    // The registry's map when it answers and its map is usable; the file's
    // otherwise, until it does.
    let mut start = None;
    let mut link = RegistryLink::None;
    if let Some(f) = &mut follower {
        match f.client.map() {
            Ok(record) => match usable(&record, &camera, settings) {
                Ok(taken) => {
                    log(&format!(
                        "map version {} ({} lamps, fingerprint {}) from the registry",
                        record.version, record.lamps, record.fingerprint
                    ));
                    start = Some((taken, registry_version(&record)));
                }
                Err(e) => log(&format!(
                    "the registry's version {} cannot be used ({}): locating with {}",
                    record.version,
                    crate::chain(&e),
                    settings.map.display()
                )),
            },
            Err(e) => log(&format!(
                "{e}: locating with {} until it answers",
                settings.map.display()
            )),
        }
        f.up = start.is_some();
        link = match f.up {
            true => RegistryLink::Up,
            false => RegistryLink::Lost {
                since: Instant::now(),
                why: "no usable answer at start".to_owned(),
            },
        };
    }
    let ((map, locator, cfg, warnings), version) = match start {
        Some(taken) => taken,
        None => {
            let version = MapVersion {
                version: None,
                fingerprint: file_map.fingerprint(),
                origin: settings.map.display().to_string(),
            };
            (prepared(file_map, &camera, settings)?, version)
        }
    };
    for warning in warnings {
        log(&format!("warning: {warning}"));
    }
    let live = LiveSettings {
        accel_sigma_m_s2: settings.accel_sigma,
        max_bridge_s: settings.max_bridge,
        hazard_radius_m: settings.hazard_radius,
        transform_tolerance_s: settings.transform_tolerance,
    };
    let sensors = &settings.sensors;
    let mut filter = live.filter();
    if sensors.odom_topic.is_some() {
        // The camera's offset from the odometry's reference point, in the
        // frame whose heading the filter carries: the camera's.
        let [x, y, _] = settings.mount.camera_in_base;
        let (s, c) = settings.mount.yaw_in_base.sin_cos();
        let [distance, turn, rate] = sensors.odometry_sigma;
        filter.odometry = Some(vlp_filter::OdometryConfig {
            camera_offset_m: [c * x + s * y, -s * x + c * y],
            distance_sigma_per_sqrt_m: distance,
            turn_sigma_per_sqrt_m: turn,
            turn_rate_sigma: rate,
            max_sigma_m: sensors.max_sigma_m,
        });
    }
    let mut sequence = Sequence::new(locator, &cfg, TrackingConfig::default(), filter)?;
    if sensors.odom_topic.is_some() {
        sequence = sequence.with_odometry(crate::odometry::OdometryTrack::new(Vec::new()));
    }
    if sensors.imu_topic.is_some() {
        sequence = sequence.with_imu(crate::odometry::ImuTrack::new(&[]), sensors.imu_tilt_sigma_rad);
    }
    let config = NodeConfig {
        frames: RosFrames {
            map: settings.map_frame.clone(),
            robot: settings.robot_frame.clone(),
        },
        image_topic: settings.image_topic.clone(),
        odom_frame: settings.odom_frame.clone(),
        tf: settings.tf,
        odometry_topic: sensors.odom_topic.is_some(),
        mount: settings.mount,
    };
    let mut logic = LocatorNode::new(sequence, map, config, live, Instant::now());
    logic.set_map_version(version, link);
    // With a registry, the robot reports what it sees of the lamps, under
    // its namespace's name.
    let robot = match run.namespace.trim_matches('/') {
        "" => LOCATOR_NODE,
        ns => ns,
    };
    let sightings_pub = match &follower {
        Some(f) => {
            logic.report_sightings(robot);
            Some(f.client.sightings_publisher(robot)?)
        }
        None => None,
    };

    let node = ctx.node_with_parameters(
        run.namespace,
        LOCATOR_NODE,
        &settings.ros_parameters(),
        &LOCATOR_SETTABLE,
    )?;
    let images = ImageSubscription::new(&node, &settings.image_topic)?;
    let pose_pub = RosPublisher::<PoseWithCovarianceStamped>::new(&node, topics::relative(topics::POSE))?;
    let tf_pub = RosPublisher::<TfMessage>::new(&node, topics::TF)?;
    let path_pub = RosPublisher::<Path>::new(&node, topics::relative(topics::PATH))?;
    let marker_pub = RosPublisher::<MarkerArray>::new(&node, topics::relative(topics::MARKERS))?;
    let diag_pub = RosPublisher::<DiagnosticArray>::new(&node, topics::DIAGNOSTICS)?;
    let hazard_pub = RosPublisher::<StringMsg>::new(&node, topics::relative(topics::HAZARDS))?;
    // REP 105 beside odometry: the odometry's odom -> base from /tf in,
    // the correction map -> odom out (the base keeps its one parent).
    let odometry = match logic.wants_odometry() {
        true => Some(RosSubscription::<TfMessage>::new(&node, topics::TF, 1024)?),
        false => None,
    };
    // The robot's own sensors, buffered: a second of 100 Hz messages.
    let odom_sub = match &sensors.odom_topic {
        Some(topic) => Some(RosSubscription::<Odometry>::new(&node, topic, 1024)?),
        None => None,
    };
    let imu_sub = match &sensors.imu_topic {
        Some(topic) => Some(RosSubscription::<Imu>::new(&node, topic, 1024)?),
        None => None,
    };
    let server = PoseServer::new(&node, "vlp/get_pose")?;
    // A message that could not be sent is reported; the node goes on.
    let publish = |outputs: Vec<Output>| {
        for o in outputs {
            let sent: Result<(), NodeError> = match &o {
                Output::Pose(m) => pose_pub.publish(m).map_err(NodeError::from),
                Output::Tf(m) => tf_pub.publish(m).map_err(NodeError::from),
                Output::Path(m) => path_pub.publish(m).map_err(NodeError::from),
                Output::Markers(m) => marker_pub.publish(m).map_err(NodeError::from),
                Output::Hazard(m) => hazard_pub.publish(m).map_err(NodeError::from),
                Output::Diagnostics(m) => diag_pub.publish(m).map_err(NodeError::from),
                Output::Sightings(m) => match &sightings_pub {
                    Some(p) => p.put(m).map_err(NodeError::from),
                    None => Ok(()),
                },
            };
            if let Err(e) = sent {
                log(&e.to_string());
            }
        }
    };
    let mut heard = vec![settings.image_topic.clone()];
    heard.extend(sensors.odom_topic.iter().map(|t| format!("{t} (odometry)")));
    heard.extend(sensors.imu_topic.iter().map(|t| format!("{t} (IMU)")));
    log(&format!(
        "listening on {} (domain {}); /tf: {}",
        heard.join(", "),
        run.domain_id,
        settings.tf.name()
    ));
    loop {
        if run.over() || stop() {
            break;
        }
        publish(logic.tick(Instant::now(), wall_time()));
        if let Some(f) = &mut follower {
            f.follow(&mut logic, &camera, settings, log);
        }
        node.spin_parameters();
        for p in LiveParameter::ALL {
            if let Some(Param::Double(v)) = node.parameter(p.name()) {
                match logic.set_parameter(p, v) {
                    Ok(Some(note)) => log(&note),
                    Ok(None) => {}
                    // The middleware's check refuses what the node would.
                    Err(e) => log(&format!("{}: {e}", p.name())),
                }
            }
        }
        let (_, errors) = server.serve(|| logic.get_pose(Instant::now()));
        for e in errors {
            log(&e.to_string());
        }
        if let Some(sub) = &odometry {
            loop {
                match sub.try_take() {
                    Ok(Some(tf)) => publish(logic.odometry(&tf)),
                    Ok(None) => break,
                    Err(e) => log(&e.to_string()),
                }
            }
        }
        if let Some(sub) = &imu_sub {
            loop {
                match sub.try_take() {
                    Ok(Some(m)) => logic.imu_message(&m),
                    Ok(None) => break,
                    Err(e) => log(&e.to_string()),
                }
            }
        }
        if let Some(sub) = &odom_sub {
            loop {
                match sub.try_take() {
                    Ok(Some(m)) => publish(logic.odometry_message(Instant::now(), &m)),
                    Ok(None) => break,
                    Err(e) => log(&e.to_string()),
                }
            }
        }
        // The newest image waiting: a locator that fell behind drops the
        // older ones rather than answering late.
        let mut newest = None;
        loop {
            match images.try_take() {
                Ok(Some(m)) => newest = Some(m),
                Ok(None) => break,
                Err(e) => {
                    log(&e.to_string());
                    break;
                }
            }
        }
        let Some(msg) = newest else {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        match msg.to_frame_with(&limits) {
            Ok(frame) => publish(logic.image(Instant::now(), msg.stamp_s(), frame, msg.frame_id())),
            Err(e) => logic.unreadable_image(Instant::now(), msg.stamp_s(), &e.to_string()),
        }
        for note in logic.take_log() {
            log(&note);
        }
    }
    let (received, published) = logic.counts();
    let sensors_heard = match (logic.sensor_counts(), &sensors.odom_topic, &sensors.imu_topic) {
        (_, None, None) => String::new(),
        ((odometry, imu), _, _) => format!("; {odometry} odometry and {imu} IMU message(s)"),
    };
    log(&format!(
        "{received} image(s) received, {published} pose(s) published{sensors_heard}"
    ));
    Ok(())
}

/// A registry's map checked as a map file is (its tones for the camera,
/// its bands), with the locator over it and that locator's settings; the
/// check's warnings.
type Taken = (LampMap, Locator, LocatorConfig, Vec<String>);

fn usable(
    record: &MapRecord,
    camera: &vlp_core::CameraInfo,
    settings: &LocatorSettings,
) -> Result<Taken, crate::AppError> {
    let origin = format!("the registry's map version {}", record.version);
    let map = record.map(&origin)?;
    map.check_camera(camera, std::path::Path::new(&origin))?;
    prepared(map, camera, settings)
}

/// A map whose tones suit the camera, checked for overlapping bands, and
/// the locator over it, as the settings ask: a map file's or a
/// registry's.
fn prepared(map: LampMap, camera: &vlp_core::CameraInfo, settings: &LocatorSettings) -> Result<Taken, crate::AppError> {
    let warnings = crate::setup::check_bands(&map, camera, settings.height, settings.allow_overlapping_bands)?;
    let mut cfg = LocatorConfig::new(camera, &map);
    cfg.height = settings.height;
    let locator = crate::setup::locator(map.clone(), camera, cfg, settings.model.as_deref())?;
    Ok((map, locator, cfg, warnings))
}

/// Which map a registry's record is, for the node's diagnostics.
fn registry_version(record: &MapRecord) -> MapVersion {
    MapVersion {
        version: Some(record.version),
        fingerprint: record.fingerprint.clone(),
        origin: "registry".to_owned(),
    }
}

/// The registry's lamp health on ROS 2's `/diagnostics`
/// ([`crate::health::HealthDiagnostics`]), from a node `vlp_registry` of
/// its own.
pub struct HealthPublisher {
    publisher: RosPublisher<DiagnosticArray>,
    diagnostics: crate::health::HealthDiagnostics,
    // The node lives as long as its publisher is used.
    _node: vlp_ros::live::RosNode,
}

impl HealthPublisher {
    /// A node on `connection` publishing on `/diagnostics`.
    pub fn open(connection: &vlp_ros::live::Connection) -> Result<Self, NodeError> {
        let node = connection.node("/", "vlp_registry")?;
        Ok(Self {
            publisher: RosPublisher::new(&node, topics::DIAGNOSTICS)?,
            diagnostics: crate::health::HealthDiagnostics::default(),
            _node: node,
        })
    }

    /// Publishes `report`.
    pub fn publish(&mut self, report: &vlp_registry::health::HealthReport) -> Result<(), NodeError> {
        Ok(self.publisher.publish(&self.diagnostics.message(report))?)
    }
}

/// The plant's registry as the locator follows it: its published
/// versions and its presence.
struct Follower {
    client: Client,
    updates: Updates,
    presence: Presence,
    up: bool,
}

impl Follower {
    fn open(r: &RegistrySettings) -> Result<Self, NodeError> {
        let connect = match r.connect.is_empty() {
            // rmw_zenoh's router, where a robot's Zenoh traffic goes.
            true => vec!["tcp/localhost:7447".to_owned()],
            false => r.connect.clone(),
        };
        let endpoints = Endpoints {
            connect,
            listen: Vec::new(),
            config_file: None,
        };
        let client = Client::open(&endpoints, Keys::new(&r.prefix)?, Duration::from_secs(2))?;
        // Subscribed before the first fetch: no version is missed between.
        let updates = client.updates()?;
        let presence = client.presence()?;
        Ok(Self {
            client,
            updates,
            presence,
            up: false,
        })
    }

    /// Between two images: the registry's presence, and its newest
    /// version taken if it is usable (else the map kept, and logged).
    fn follow(
        &mut self,
        logic: &mut LocatorNode,
        camera: &vlp_core::CameraInfo,
        settings: &LocatorSettings,
        log: &(dyn Fn(&str) + Sync),
    ) {
        let mut newest = None;
        match self.presence.latest() {
            Ok(Some(true)) if !self.up => {
                self.up = true;
                logic.registry_link(RegistryLink::Up);
                log("the registry is up");
                // Back (or late): what it serves now, whatever was missed.
                match self.client.map() {
                    Ok(record) => newest = Some(record),
                    Err(e) => log(&e.to_string()),
                }
            }
            Ok(Some(false)) if self.up => {
                self.up = false;
                logic.registry_link(RegistryLink::Lost {
                    since: Instant::now(),
                    why: "its liveliness token is gone".to_owned(),
                });
                log("the registry is gone: the map is kept");
            }
            Ok(_) => {}
            Err(e) => log(&e.to_string()),
        }
        match self.updates.latest() {
            Ok(Some(record)) => newest = Some(record),
            Ok(None) => {}
            Err(e) => log(&e.to_string()),
        }
        let Some(record) = newest else { return };
        match logic.map_version().version {
            Some(v) if record.version == v => return,
            // A registry restored from an older back-up: its versions are
            // not newer than the map the robot has.
            Some(v) if record.version < v => {
                log(&format!(
                    "the registry serves version {}, older than the map's {v}: the map is kept",
                    record.version
                ));
                return;
            }
            _ => {}
        }
        match usable(&record, camera, settings) {
            Ok((map, locator, _, warnings)) => {
                for w in warnings {
                    log(&format!("warning: {w}"));
                }
                log(&logic.replace_map(map, locator, registry_version(&record)));
            }
            Err(e) => log(&format!(
                "the registry's version {} cannot be used ({}): the map is kept",
                record.version,
                crate::chain(&e)
            )),
        }
    }
}

/// The camera node and the locator in one process, on one session: the
/// images go from one to the other inside the process. The locator stops
/// 2 s after the camera's last frame (or at the deadline).
pub fn run_both(
    ctx: &RosContext,
    run: Run<'_>,
    locator: &LocatorSettings,
    camera: &CameraSettings,
    log_locator: &(dyn Fn(&str) + Sync),
    log_camera: &(dyn Fn(&str) + Sync),
) -> Result<(), NodeError> {
    let done: std::sync::Mutex<Option<Instant>> = std::sync::Mutex::new(None);
    std::thread::scope(|s| {
        let camera = s.spawn(|| {
            let r = run_camera(ctx, run, camera, log_camera);
            if let Ok(mut d) = done.lock() {
                *d = Some(Instant::now());
            }
            r
        });
        let stop = || {
            done.lock()
                .map(|d| d.is_some_and(|at| at.elapsed() >= Duration::from_secs(2)))
                .unwrap_or(true)
        };
        let located = run_locator(ctx, run, locator, &stop, log_locator);
        let camera = camera.join().map_err(|_| NodeError::Panicked)?;
        located.and(camera)
    })
}
