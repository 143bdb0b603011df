//! `vlp ros`: the seed's loosely coupled nodes (Fig. 6) on a live ROS 2
//! graph over Zenoh (`rmw_zenoh`'s wire format): `camera` publishes frames
//! as `sensor_msgs/Image`, `locator` turns an image topic into poses,
//! `/tf`, a path, markers and the location service. Built with the `ros2`
//! feature.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use vlp_pipeline::{LocatorConfig, TrackingConfig, TrackingLocator};
use vlp_ros::live::{Connection, GetPoseResponse, ImageSubscription, PoseServer, RosPublisher};
use vlp_ros::msg::{Header, Image, MarkerArray, Path, PoseStamped, PoseWithCovarianceStamped, TfMessage, Time};
use vlp_ros::results::{PoseReport, RosFrames, lamp_markers, recognised_markers, topics};
use vlp_track::{FilterConfig, PoseFilter};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Locate the robot from a live image topic: publishes /vlp/pose, /tf, /vlp/path, /vlp/markers and serves /vlp/get_pose.
    Locator(LocatorArgs),
    /// Publish image files (a folder, a list) as sensor_msgs/Image at a frame rate.
    Camera(CameraArgs),
}

/// How to reach the ROS 2 graph.
#[derive(clap::Args)]
pub struct Net {
    /// ROS domain id.
    #[arg(long, value_name = "N", default_value_t = 0, env = "ROS_DOMAIN_ID")]
    domain_id: u16,
    /// Zenoh endpoint to connect to (repeatable), e.g. tcp/192.168.1.10:7447 for the robot's router. Without --connect and --listen the session is set up as rmw_zenoh's (ZENOH_SESSION_CONFIG_URI, ZENOH_CONFIG_OVERRIDE; a router at tcp/localhost:7447).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7448.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Node namespace.
    #[arg(long, value_name = "NS", default_value = "/")]
    namespace: String,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
}

impl Net {
    fn connection(&self) -> Connection {
        Connection {
            domain_id: self.domain_id,
            connect: self.connect.clone(),
            listen: self.listen.clone(),
        }
    }

    fn deadline(&self) -> Result<Option<Instant>> {
        match self.duration {
            Some(s) if s.is_finite() && s > 0.0 => Ok(Some(Instant::now() + Duration::from_secs_f64(s))),
            Some(s) => bail!("--duration {s}: must be a positive number of seconds"),
            None => Ok(None),
        }
    }
}

#[derive(clap::Args)]
pub struct LocatorArgs {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    #[command(flatten)]
    net: Net,
    /// The camera's image topic (sensor_msgs/Image).
    #[arg(long, value_name = "TOPIC", default_value = "/camera/image_raw")]
    image_topic: String,
    /// Height of the camera's optical centre above the floor, metres (estimated from the lamps when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// A trained LED-ID model (from `vlp train`).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// The map's frame.
    #[arg(long, value_name = "FRAME", default_value = "map")]
    map_frame: String,
    /// The frame /tf's transform goes to (base_link; odom under an odometry node, REP 105).
    #[arg(long, value_name = "FRAME", default_value = "base_link")]
    robot_frame: String,
    /// Standard deviation of the robot's acceleration, m/s^2.
    #[arg(long, value_name = "M/S2", default_value_t = 1.0)]
    accel_sigma: f64,
    /// Longest stretch without a measured pose bridged by prediction, seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    max_bridge: f64,
}

#[derive(clap::Args)]
pub struct CameraArgs {
    #[command(flatten)]
    net: Net,
    /// The frames: image files, or folders of them (name order).
    #[arg(required = true)]
    frames: Vec<PathBuf>,
    /// The topic to publish on.
    #[arg(long, value_name = "TOPIC", default_value = "/camera/image_raw")]
    image_topic: String,
    /// Frames per second.
    #[arg(long, value_name = "N", default_value_t = 15.0)]
    fps: f64,
    /// The image's frame id.
    #[arg(long, value_name = "FRAME", default_value = "camera_optical")]
    frame_id: String,
    /// Start again from the first frame after the last (stamps go on increasing).
    #[arg(long = "loop")]
    repeat: bool,
    /// Wait for a subscriber before the first frame, up to this many seconds.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    wait: f64,
}

pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Locator(args) => locator(args),
        Command::Camera(args) => camera(args),
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn camera(args: &CameraArgs) -> Result<()> {
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!("--fps {}: must be a positive number", args.fps);
    }
    let mut files = Vec::new();
    for p in &args.frames {
        files.extend(crate::calibrate::image_files(p)?);
    }
    let node = args.net.connection().node(&args.net.namespace, "vlp_camera")?;
    let publisher = RosPublisher::<Image>::new(&node, &args.image_topic)?;
    let deadline = args.net.deadline()?;
    let wait_until = Instant::now() + Duration::from_secs_f64(args.wait.max(0.0));
    while publisher.subscribers(&node) == 0 && Instant::now() < wait_until {
        std::thread::sleep(Duration::from_millis(50));
    }
    let period = Duration::from_secs_f64(1.0 / args.fps);
    let start = Instant::now();
    let t0 = wall_time();
    let mut sent = 0u64;
    'frames: loop {
        for path in &files {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break 'frames;
            }
            let frame = match vlp_io::read_frame(path) {
                Ok(f) => f,
                Err(e) => {
                    // One unreadable file is skipped, the stream goes on.
                    eprintln!("vlp ros camera: {e}");
                    continue;
                }
            };
            let due = start + period.mul_f64(sent as f64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let header = Header {
                stamp: Time::from_secs(t0 + sent as f64 / args.fps),
                frame_id: args.frame_id.clone(),
            };
            publisher.publish(&vlp_ros::image_from_frame(&frame, header))?;
            sent += 1;
        }
        if !args.repeat {
            break;
        }
    }
    eprintln!(
        "vlp ros camera: {sent} frame(s) published on {} in {:.1} s",
        args.image_topic,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// A message that could not be sent is reported; the node goes on.
fn warn(sent: Result<(), vlp_ros::live::LiveError>) {
    if let Err(e) = sent {
        eprintln!("vlp ros locator: {e}");
    }
}

/// The last pose published, for the location service.
struct Latest {
    pose: Option<(PoseWithCovarianceStamped, Instant)>,
}

fn locator(args: &LocatorArgs) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let mut cfg = LocatorConfig::new(&camera, &map);
    cfg.height = args.height;
    let mut reporter = crate::track::Reporter::new(&cfg);
    let frames = RosFrames {
        map: args.map_frame.clone(),
        robot: args.robot_frame.clone(),
    };
    let locator = crate::inputs::locator(map.clone(), &camera, cfg, args.model.as_deref())?;
    let new_tracker = || TrackingLocator::new(locator.clone(), TrackingConfig::default()).context("tracking settings");
    let new_filter = || {
        PoseFilter::new(FilterConfig {
            accel_sigma: args.accel_sigma,
            max_bridge_s: args.max_bridge,
            ..FilterConfig::default()
        })
        .context("filter settings")
    };
    let mut tracking = new_tracker()?;
    let mut filter = new_filter()?;

    let node = args.net.connection().node(&args.net.namespace, "vlp_locator")?;
    let images = ImageSubscription::new(&node, &args.image_topic)?;
    let pose_pub = RosPublisher::<PoseWithCovarianceStamped>::new(&node, topics::POSE)?;
    let tf_pub = RosPublisher::<TfMessage>::new(&node, topics::TF)?;
    let path_pub = RosPublisher::<Path>::new(&node, topics::PATH)?;
    let marker_pub = RosPublisher::<MarkerArray>::new(&node, topics::MARKERS)?;
    let server = PoseServer::new(&node, "/vlp/get_pose")?;
    let deadline = args.net.deadline()?;

    let mut path = Path {
        header: Header {
            stamp: Time::default(),
            frame_id: frames.map.clone(),
        },
        poses: Vec::new(),
    };
    let mut latest = Latest { pose: None };
    let mut last_t: Option<f64> = None;
    let mut last_path = Instant::now();
    let mut last_lamps: Option<Instant> = None;
    let (mut received, mut published) = (0u64, 0u64);
    eprintln!(
        "vlp ros locator: listening on {} (domain {})",
        args.image_topic, args.net.domain_id
    );
    loop {
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        // The map's lamps every few seconds, for viewers that join late.
        if last_lamps.is_none_or(|t| t.elapsed() >= Duration::from_secs(5)) {
            warn(marker_pub.publish(&lamp_markers(&map, &frames, wall_time())));
            last_lamps = Some(Instant::now());
        }
        let (_, errors) = server.serve(|| match &latest.pose {
            Some((pose, at)) if at.elapsed().as_secs_f64() <= args.max_bridge => GetPoseResponse {
                ok: true,
                pose: pose.clone(),
                message: String::new(),
            },
            Some((pose, at)) => GetPoseResponse {
                ok: false,
                pose: pose.clone(),
                message: format!("no pose for {:.1} s", at.elapsed().as_secs_f64()),
            },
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
                .pose_message(&frames),
                message: "no pose yet".into(),
            },
        });
        for e in errors {
            eprintln!("vlp ros locator: {e}");
        }
        // The newest image waiting: a locator that fell behind drops the
        // older ones rather than answering late.
        let mut newest = None;
        loop {
            match images.try_take() {
                Ok(Some(m)) => newest = Some(m),
                Ok(None) => break,
                Err(e) => {
                    eprintln!("vlp ros locator: {e}");
                    break;
                }
            }
        }
        let Some(msg) = newest else {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        received += 1;
        let t = msg.header.stamp.as_secs();
        if last_t.is_some_and(|last| t < last) {
            // Time went back (a bag played again, a camera restarted): start over.
            tracking = new_tracker()?;
            filter = new_filter()?;
            path.poses.clear();
        }
        last_t = Some(t);
        let frame = match vlp_ros::frame_from_image(&msg) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("vlp ros locator: image at {t:.3} s: {e}");
                continue;
            }
        };
        tracking.locator_mut().set_motion(crate::track::motion_at(&filter, t));
        let located = tracking.process(&frame, t).result;
        let Ok(f) = filter.process(t, crate::track::measurement(&located).as_ref()) else {
            // Neither measured nor honestly predictable: nothing published.
            continue;
        };
        let Some(report) = reporter.report(t, &f, &located) else {
            continue;
        };
        let pose = report.pose_message(&frames);
        warn(pose_pub.publish(&pose));
        warn(tf_pub.publish(&report.tf_message(&frames)));
        warn(marker_pub.publish(&recognised_markers(&map, &report, &frames)));
        // The path: a pose every 0.1 s at most, the last 10 to 11 minutes,
        // so that a node that runs for days does not grow.
        if path.poses.last().is_none_or(|p| t - p.header.stamp.as_secs() >= 0.1) {
            path.poses.push(PoseStamped {
                header: pose.header.clone(),
                pose: pose.pose,
            });
            // Trimmed a minute at a time, not a pose at a time.
            if path.poses.len() > 6600 {
                path.poses.drain(..600);
            }
        }
        path.header.stamp = pose.header.stamp;
        if last_path.elapsed() >= Duration::from_secs(1) {
            warn(path_pub.publish(&path));
            last_path = Instant::now();
        }
        latest.pose = Some((pose, Instant::now()));
        published += 1;
    }
    eprintln!("vlp ros locator: {received} image(s) received, {published} pose(s) published");
    Ok(())
}
