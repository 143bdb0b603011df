//! `vlp ros`: the seed's loosely coupled nodes (Fig. 6) on a live ROS 2
//! graph over Zenoh (`rmw_zenoh`'s wire format) or DDS (`--middleware dds`): `camera` publishes frames
//! as `sensor_msgs/Image`, `locator` turns an image topic into poses,
//! `/tf`, a path, markers and the location service. Built with the `ros2`
//! feature.

use std::path::PathBuf;

use anyhow::{Result, bail};
use vlp_app::live;
use vlp_app::node_settings::{
    CAMERA_NODE, CAMERA_PARAMETERS, CameraOptions, CameraSettings, LOCATOR_NODE, LOCATOR_PARAMETERS, LocatorOptions,
    LocatorSettings,
};
use vlp_app::params::NodeParameters;
use vlp_ros::live::{Connection, DdsOptions, Middleware, ServiceStyle};

#[derive(clap::Subcommand)]
pub enum Command {
    /// Locate the robot from a live image topic: publishes /vlp/pose, /tf, /vlp/path, /vlp/markers and serves /vlp/get_pose.
    Locator(LocatorArgs),
    /// Publish image files (a folder, a list), a scenario rendered live, or a V4L2 camera's frames as sensor_msgs/Image, with camera_info.
    Camera(CameraArgs),
    /// The camera node and the locator together in one process, on one middleware session.
    Run(RunArgs),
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
    /// The middleware: zenoh (rmw_zenoh_cpp's wire format) or dds (what rmw_fastrtps_cpp and rmw_cyclonedds_cpp speak; a build with the ros2-dds feature).
    #[arg(long, value_enum, default_value_t = MiddlewareArg::Zenoh)]
    middleware: MiddlewareArg,
    /// DDS: the address of a local interface to use (repeatable; default all). 127.0.0.1 keeps discovery and data on this machine, as it is when ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST or ROS_LOCALHOST_ONLY=1 and no address is given.
    #[arg(long, value_name = "IP")]
    dds_interface: Vec<std::net::IpAddr>,
    /// DDS: how service replies are matched to requests, as the peers' middleware does it: fastdds (rmw_fastrtps_cpp, ROS 2's default) or cyclone (rmw_cyclonedds_cpp). Default: cyclone when RMW_IMPLEMENTATION is rmw_cyclonedds_cpp, else fastdds.
    #[arg(long, value_enum, value_name = "STYLE")]
    dds_services: Option<ServicesArg>,
    /// Node namespace.
    #[arg(long, value_name = "NS", default_value = "/")]
    namespace: String,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MiddlewareArg {
    Zenoh,
    Dds,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ServicesArg {
    Fastdds,
    Cyclone,
}

impl Net {
    fn connection(&self) -> Result<Connection> {
        let env = |key: &str| std::env::var(key).unwrap_or_default();
        let middleware = match self.middleware {
            MiddlewareArg::Zenoh => {
                if !self.dds_interface.is_empty() || self.dds_services.is_some() {
                    bail!("--dds-interface and --dds-services are for --middleware dds");
                }
                Middleware::Zenoh
            }
            MiddlewareArg::Dds => {
                if !self.connect.is_empty() || !self.listen.is_empty() {
                    bail!(
                        "--connect and --listen are Zenoh endpoints: DDS finds its peers by discovery \
                         (--dds-interface chooses where)"
                    );
                }
                let mut interfaces = self.dds_interface.clone();
                if interfaces.is_empty()
                    && (env("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST" || env("ROS_LOCALHOST_ONLY") == "1")
                {
                    interfaces.push(std::net::Ipv4Addr::LOCALHOST.into());
                }
                let services = match self.dds_services {
                    Some(ServicesArg::Cyclone) => ServiceStyle::Cyclone,
                    Some(ServicesArg::Fastdds) => ServiceStyle::FastDds,
                    None if env("RMW_IMPLEMENTATION") == "rmw_cyclonedds_cpp" => ServiceStyle::Cyclone,
                    None => ServiceStyle::FastDds,
                };
                Middleware::Dds(DdsOptions { interfaces, services })
            }
        };
        Ok(Connection {
            domain_id: self.domain_id,
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            middleware,
        })
    }

    /// Where the nodes run, and until when.
    fn run(&self) -> Result<live::Run<'_>> {
        Ok(live::Run {
            namespace: &self.namespace,
            deadline: crate::inputs::deadline(self.duration)?,
            domain_id: self.domain_id,
        })
    }
}

#[derive(clap::Args)]
pub struct LocatorArgs {
    /// The lamp map (TOML).
    #[arg(long)]
    map: Option<PathBuf>,
    /// The camera (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    camera: Option<PathBuf>,
    #[command(flatten)]
    net: Net,
    /// A ROS 2 parameter file (YAML: `vlp_locator:` or `/**:`, then `ros__parameters:`) with any of map, camera, image_topic, height, model, map_frame, robot_frame, odom_frame, tf, odom_topic, imu_topic, odometry_sigma, imu_tilt_sigma, max_sigma, transform_tolerance, camera_in_base, camera_yaw_in_base, accel_sigma, max_bridge, hazard_radius, allow_overlapping_bands, registry, registry_connect (endpoints, comma-separated); paths in it are relative to the file; flags on the command line win.
    #[arg(long, value_name = "FILE")]
    params_file: Option<PathBuf>,
    /// The camera's image topic (sensor_msgs/Image or CompressedImage); a relative name is in the node's namespace [default: camera/image_raw].
    #[arg(long, value_name = "TOPIC")]
    image_topic: Option<String>,
    /// Height of the camera's optical centre above the floor, metres (estimated from the lamps when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// A trained LED-ID model (from `vlp train`).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// The map's frame [default: map].
    #[arg(long, value_name = "FRAME")]
    map_frame: Option<String>,
    /// The robot's base frame: /tf carries map -> this frame (REP 105's map -> base_link) unless --odom-frame is given [default: base_link].
    #[arg(long, value_name = "FRAME")]
    robot_frame: Option<String>,
    /// The odometry's frame (REP 105's odom): read the odometry's FRAME -> robot frame from /tf and publish the correction map -> FRAME on /tf instead of map -> robot frame, which would give the base a second parent. A pose waits for odometry of its time (interpolated, never extrapolated).
    #[arg(long, value_name = "FRAME")]
    odom_frame: Option<String>,
    /// What goes on /tf: map-base (the robot's pose; the default without --odom-frame), map-odom (the odometry's drift corrected; the default with it) or none (another node, such as a robot_localization map-frame filter fusing /vlp/pose, owns map -> odom).
    #[arg(long, value_name = "MODE")]
    tf: Option<String>,
    /// The wheel odometry's topic (nav_msgs/Odometry): its steps are the filter's motion model, one lamp fixes the pose with the heading it carries, and a stretch without lamps is dead-reckoned up to --max-sigma; each image waits for the odometry of its stamp (up to 0.5 s). With map-odom, its pose is the odometry's odom -> base.
    #[arg(long, value_name = "TOPIC")]
    odom_topic: Option<String>,
    /// The IMU's topic (sensor_msgs/Imu): each image is solved with the robot's roll and pitch at its stamp.
    #[arg(long, value_name = "TOPIC")]
    imu_topic: Option<String>,
    /// The odometry's random errors, DIST,TURN,RATE (as `vlp track --odometry-sigma`) [default: 0.005,0.01,0.005].
    #[arg(long, value_name = "DIST,TURN,RATE", value_delimiter = ',')]
    odometry_sigma: Option<Vec<f64>>,
    /// The standard deviation of the IMU's roll and pitch, degrees [default: 0.1].
    #[arg(long, value_name = "DEG")]
    imu_tilt_sigma: Option<f64>,
    /// With an odometry topic: the position's standard deviation, metres, beyond which a dead-reckoned pose is not published [default: 0.1].
    #[arg(long, value_name = "M")]
    max_sigma: Option<f64>,
    /// How far ahead of the image's time map -> odom is stamped, seconds, so that tf lookups at the current time find it (as AMCL and slam_toolbox do) [default: 0.1].
    #[arg(long, value_name = "S")]
    transform_tolerance: Option<f64>,
    /// Standard deviation of the robot's acceleration, m/s^2 [default: 1].
    #[arg(long, value_name = "M/S2")]
    accel_sigma: Option<f64>,
    /// Longest stretch without a measured pose bridged by prediction, seconds [default: 1].
    #[arg(long, value_name = "S")]
    max_bridge: Option<f64>,
    /// The camera's optical centre in the robot's base frame, metres (x forward, y left, z up): the poses and /tf are of the base [default: 0,0,0].
    #[arg(long, value_name = "X,Y,Z", value_delimiter = ',', allow_hyphen_values = true)]
    camera_in_base: Option<Vec<f64>>,
    /// The camera mount's yaw relative to the base, radians [default: 0].
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    camera_yaw_in_base: Option<f64>,
    /// Warn on /vlp/hazards of a lamp's hazard note while the robot is within this many metres of the point under it (0: none) [default: 2].
    #[arg(long, value_name = "M")]
    hazard_radius: Option<f64>,
    /// Run with a map whose lamps seen together have overlapping tolerance bands (a commissioning error, refused by default), with a warning for each pair.
    #[arg(long)]
    allow_overlapping_bands: bool,
    /// Take the map from the plant's registry (`vlp registry serve`) under this key prefix, follow its versions (each taken between two images) and warn on /diagnostics when it is gone; --map is the map until it answers [default prefix: vlp/registry].
    #[arg(long, value_name = "PREFIX", num_args = 0..=1, default_missing_value = "vlp/registry")]
    registry: Option<String>,
    /// The registry's Zenoh endpoint (repeatable) [default: --connect's, else tcp/localhost:7447, rmw_zenoh's router].
    #[arg(long, value_name = "ENDPOINT", requires = "registry")]
    registry_connect: Vec<String>,
}

impl LocatorArgs {
    /// The command line's settings, as given.
    fn options(&self) -> LocatorOptions {
        LocatorOptions {
            map: self.map.clone(),
            camera: self.camera.clone(),
            image_topic: self.image_topic.clone(),
            height: self.height,
            model: self.model.clone(),
            map_frame: self.map_frame.clone(),
            robot_frame: self.robot_frame.clone(),
            odom_frame: self.odom_frame.clone(),
            transform_tolerance: self.transform_tolerance,
            accel_sigma: self.accel_sigma,
            max_bridge: self.max_bridge,
            camera_in_base: self.camera_in_base.clone(),
            camera_yaw_in_base: self.camera_yaw_in_base,
            hazard_radius: self.hazard_radius,
            allow_overlapping_bands: self.allow_overlapping_bands.then_some(true),
            tf: self.tf.clone(),
            odom_topic: self.odom_topic.clone(),
            imu_topic: self.imu_topic.clone(),
            odometry_sigma: self.odometry_sigma.clone(),
            imu_tilt_sigma: self.imu_tilt_sigma,
            max_sigma: self.max_sigma,
            registry: self.registry.clone(),
            // The node's own Zenoh endpoints reach the registry too, unless
            // told otherwise.
            registry_connect: match (self.registry_connect.is_empty(), self.net.connect.is_empty()) {
                (false, _) => Some(self.registry_connect.clone()),
                (true, false) if self.net.middleware == MiddlewareArg::Zenoh => Some(self.net.connect.clone()),
                _ => None,
            },
        }
    }

    /// The locator's settings: these flags over the parameter file over
    /// the defaults.
    fn settings(&self) -> Result<LocatorSettings> {
        let file = NodeParameters::read(
            self.params_file.as_deref(),
            &self.net.namespace,
            LOCATOR_NODE,
            &LOCATOR_PARAMETERS,
            &CAMERA_PARAMETERS,
        )?;
        Ok(LocatorSettings::resolve(&self.options(), &file)?)
    }
}

/// Where the camera node's frames come from, and how they are paced.
#[derive(clap::Args)]
pub struct CameraSource {
    /// The frames: image files, or folders of them (name order); or `frames` in the parameter file.
    #[arg(conflicts_with = "scenario")]
    frames: Vec<PathBuf>,
    /// Render the frames live from a scenario instead (a built-in, see `vlp simulate --list`, or a scenario TOML file), stamped and paced at the scenario's own frame times; its camera is published on camera_info.
    #[arg(long, value_name = "SCENARIO")]
    scenario: Option<String>,
    /// Frames per second (image files; with --device, the rate asked of the camera) [default: 15; the camera's own rate].
    #[arg(long, value_name = "N")]
    fps: Option<f64>,
    /// The image's frame id [default: camera_optical].
    #[arg(long, value_name = "FRAME")]
    frame_id: Option<String>,
    /// Start again from the first frame after the last (stamps go on increasing).
    #[arg(long = "loop")]
    repeat: bool,
    /// Wait for a subscriber before the first frame, up to this many seconds [default: 10].
    #[arg(long, value_name = "S")]
    wait: Option<f64>,
    #[command(flatten)]
    camera: crate::device::DeviceArgs,
}

#[derive(clap::Args)]
pub struct CameraArgs {
    #[command(flatten)]
    net: Net,
    #[command(flatten)]
    source: CameraSource,
    /// A ROS 2 parameter file (YAML: `vlp_camera:` or `/**:`, then `ros__parameters:`) with any of frames, scenario, device, fps, frame_id, loop, wait, camera, image_topic, image_width, image_height, exposure_us, pixel_format; paths in it are relative to the file; flags on the command line win.
    #[arg(long, value_name = "FILE")]
    params_file: Option<PathBuf>,
    /// The camera file (camera_info YAML) to publish on camera_info beside the image topic.
    #[arg(long, value_name = "FILE")]
    camera: Option<PathBuf>,
    /// The topic to publish on; a relative name is in the node's namespace [default: camera/image_raw].
    #[arg(long, value_name = "TOPIC")]
    image_topic: Option<String>,
}

impl CameraSource {
    /// The command line's settings, as given.
    fn options(&self) -> CameraOptions {
        CameraOptions {
            frames: self.frames.clone(),
            scenario: self.scenario.clone(),
            fps: self.fps,
            frame_id: self.frame_id.clone(),
            repeat: self.repeat,
            wait: self.wait,
            camera: self.camera.options(),
        }
    }

    /// The camera node's settings: these flags over the parameter file over
    /// the defaults; `camera` and `image_topic` are the flags (or, in `vlp
    /// ros run`, the locator's settings), which win over the file's.
    fn settings(
        &self,
        params_file: Option<&std::path::Path>,
        namespace: &str,
        camera: Option<PathBuf>,
        image_topic: Option<String>,
    ) -> Result<CameraSettings> {
        let file = NodeParameters::read(
            params_file,
            namespace,
            CAMERA_NODE,
            &CAMERA_PARAMETERS,
            &LOCATOR_PARAMETERS,
        )?;
        let builtin = |name: &str| vlp_sim::builtin(name).is_some();
        Ok(CameraSettings::resolve(
            &self.options(),
            &file,
            camera,
            image_topic,
            &builtin,
        )?)
    }
}

#[derive(clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    locator: LocatorArgs,
    #[command(flatten)]
    source: CameraSource,
}

pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Locator(args) => {
            let settings = args.settings()?;
            let ctx = args.net.connection()?.open()?;
            live::run_locator(&ctx, args.net.run()?, &settings, &|| false, &log_locator)?;
        }
        Command::Camera(args) => {
            let settings = args.source.settings(
                args.params_file.as_deref(),
                &args.net.namespace,
                args.camera.clone(),
                args.image_topic.clone(),
            )?;
            let ctx = args.net.connection()?.open()?;
            live::run_camera(&ctx, args.net.run()?, &settings, &log_camera)?;
        }
        Command::Run(args) => {
            let net = &args.locator.net;
            let locator = args.locator.settings()?;
            // One parameter file for both nodes, as a launch file gives it;
            // the camera publishes where the locator listens, with its
            // camera file.
            let camera = args.source.settings(
                args.locator.params_file.as_deref(),
                &net.namespace,
                Some(locator.camera.clone()),
                Some(locator.image_topic.clone()),
            )?;
            let ctx = net.connection()?.open()?;
            live::run_both(&ctx, net.run()?, &locator, &camera, &log_locator, &log_camera)?;
        }
    }
    Ok(())
}

fn log_locator(message: &str) {
    eprintln!("vlp ros locator: {message}");
}

fn log_camera(message: &str) {
    eprintln!("vlp ros camera: {message}");
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use clap::Parser;
    use vlp_ros::param::Param;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        locator: LocatorArgs,
    }

    #[derive(Parser)]
    struct NetCli {
        #[command(flatten)]
        net: Net,
    }

    fn connection(args: &[&str]) -> Result<Connection> {
        NetCli::try_parse_from(std::iter::once("vlp").chain(args.iter().copied()))?
            .net
            .connection()
    }

    #[test]
    fn the_middleware_and_its_own_flags() {
        assert_eq!(connection(&[]).unwrap().middleware, Middleware::Zenoh);
        let dds = connection(&[
            "--middleware",
            "dds",
            "--dds-interface",
            "127.0.0.1",
            "--dds-services",
            "cyclone",
        ])
        .unwrap();
        assert_eq!(
            dds.middleware,
            Middleware::Dds(DdsOptions {
                interfaces: vec![std::net::Ipv4Addr::LOCALHOST.into()],
                services: ServiceStyle::Cyclone,
            })
        );
        // Each middleware's flags are refused with the other.
        let err = connection(&["--dds-interface", "127.0.0.1"]).unwrap_err().to_string();
        assert!(err.contains("--middleware dds"), "{err}");
        let err = connection(&["--middleware", "dds", "--connect", "tcp/127.0.0.1:7447"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("Zenoh endpoints"), "{err}");
        assert!(connection(&["--middleware", "dds", "--dds-interface", "lo"]).is_err());
    }

    /// The command line `--params-file FILE FLAGS...` parsed, `file`
    /// written to a folder of its own (kept while the result is).
    fn with_file<P: Parser>(file: &str, flags: &[&str]) -> (tempfile::TempDir, P) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.yaml");
        std::fs::write(&path, file).unwrap();
        let mut argv = vec!["vlp", "--params-file", path.to_str().unwrap()];
        argv.extend_from_slice(flags);
        let cli = P::try_parse_from(argv).unwrap();
        (dir, cli)
    }

    fn settings(file: &str, flags: &[&str]) -> Result<LocatorSettings> {
        let (dir, cli) = with_file::<Cli>(file, flags);
        cli.locator.settings().map(|mut s| {
            // Paths relative to the file's folder, shown from it.
            let inside = |p: PathBuf| {
                p.strip_prefix(dir.path())
                    .map(std::path::Path::to_path_buf)
                    .unwrap_or(p)
            };
            s.map = inside(s.map);
            s.camera = inside(s.camera);
            s
        })
    }

    #[test]
    fn the_node_s_entry_over_the_wildcard_and_flags_over_both() {
        let file = "/**:\n  ros__parameters:\n    max_bridge: 0.5\n    map_frame: world\n\
                    vlp_locator:\n  ros__parameters:\n    map: m.toml\n    camera: sub/c.yaml\n    map_frame: map\n    accel_sigma: 2\n\
                    other:\n  ros__parameters:\n    whatever: 1\n";
        let s = settings(file, &["--max-bridge", "0.8"]).unwrap();
        assert_eq!(s.map, PathBuf::from("m.toml"));
        assert_eq!(s.camera, PathBuf::from("sub/c.yaml"));
        assert_eq!((s.map_frame.as_str(), s.robot_frame.as_str()), ("map", "base_link"));
        assert_eq!((s.accel_sigma, s.max_bridge, s.height), (2.0, 0.8, None));
        assert_eq!(s.image_topic, "camera/image_raw");
        // A node in another namespace is not `vlp_locator` of the root.
        let ns = "/robot2/vlp_locator:\n  ros__parameters:\n    map: a.toml\n    camera: b.yaml\n";
        let err = settings(ns, &[]).unwrap_err().to_string();
        assert!(err.contains("no map"), "{err}");
        let s = settings(ns, &["--namespace", "/robot2"]).unwrap();
        assert_eq!(s.map, PathBuf::from("a.toml"));
    }

    #[test]
    fn the_camera_mount_from_the_file_or_the_flags() {
        let file = "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    camera_in_base: [0.3, 0, 0.5]\n\
                    \x20   camera_yaw_in_base: 0.1\n";
        let s = settings(file, &[]).unwrap();
        assert_eq!(s.mount.camera_in_base, [0.3, 0.0, 0.5]);
        assert_eq!(s.mount.yaw_in_base, 0.1);
        let s = settings(
            file,
            &["--camera-in-base", "-0.2,0.1,0.4", "--camera-yaw-in-base", "-0.5"],
        )
        .unwrap();
        assert_eq!(s.mount.camera_in_base, [-0.2, 0.1, 0.4]);
        assert_eq!(s.mount.yaw_in_base, -0.5);
        let bad = "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    camera_in_base: [0.3, 0]\n";
        let err = settings(bad, &[]).unwrap_err().to_string();
        assert!(err.contains("`camera_in_base`") && err.contains("[x, y, z]"), "{err}");
    }

    #[derive(Parser)]
    struct CameraCli {
        #[command(flatten)]
        source: CameraSource,
        #[arg(long)]
        params_file: Option<PathBuf>,
    }

    fn camera_settings(file: &str, flags: &[&str]) -> Result<CameraSettings> {
        let (dir, cli) = with_file::<CameraCli>(file, flags);
        cli.source
            .settings(cli.params_file.as_deref(), "/", None, None)
            .map(|mut s| {
                for f in &mut s.frames {
                    *f = f.strip_prefix(dir.path()).unwrap().to_path_buf();
                }
                s
            })
    }

    #[test]
    fn the_camera_node_s_entry_of_a_file_for_both_nodes() {
        // One file for `vlp ros run`: the wildcard's locator settings are
        // the locator's business, the camera takes its own entry.
        let file = "/**:\n  ros__parameters:\n    max_bridge: 0.5\n    fps: 10.0\n\
                    vlp_camera:\n  ros__parameters:\n    frames: [a.png, sub/b.png]\n    loop: true\n    frame_id: cam\n\
                    vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n";
        let s = camera_settings(file, &[]).unwrap();
        assert_eq!(s.frames, vec![PathBuf::from("a.png"), PathBuf::from("sub/b.png")]);
        assert_eq!(
            (s.fps, s.repeat, s.frame_id.as_str(), s.wait),
            (10.0, true, "cam", 10.0)
        );
        assert_eq!(s.image_topic, "camera/image_raw");
        // Flags win; a scenario on the command line replaces the file's frames.
        let s = camera_settings(file, &["--fps", "30", "--scenario", "corridor"]).unwrap();
        assert_eq!(
            (s.fps, s.scenario.as_deref(), s.frames.len()),
            (30.0, Some("corridor"), 0)
        );
        assert!(s.ros_parameters().iter().any(|(k, _)| k == "scenario"));
        // The locator's settings are not the camera's in its own entry, and
        // a name neither node knows is an error even under the wildcard.
        let own = "vlp_camera:\n  ros__parameters:\n    frames: a.png\n    max_bridge: 1\n";
        let err = camera_settings(own, &[]).unwrap_err().to_string();
        assert!(err.contains("unknown parameter `max_bridge` for /vlp_camera"), "{err}");
        let typo = "/**:\n  ros__parameters:\n    fsp: 10\nvlp_camera:\n  ros__parameters:\n    frames: a.png\n";
        let err = camera_settings(typo, &[]).unwrap_err().to_string();
        assert!(err.contains("unknown parameter `fsp`"), "{err}");
        let typed = "vlp_camera:\n  ros__parameters:\n    frames: a.png\n    loop: 2\n";
        let err = camera_settings(typed, &[]).unwrap_err().to_string();
        assert!(err.contains("`loop` is 2, not true or false"), "{err}");
        // A scenario file is relative to the parameter file; a built-in is a name.
        let file_scenario = "vlp_camera:\n  ros__parameters:\n    scenario: drive.toml\n";
        let s = camera_settings(file_scenario, &[]).unwrap();
        assert!(s.scenario.as_deref().unwrap().ends_with("/drive.toml"), "{s:?}");
        assert_ne!(s.scenario.as_deref(), Some("drive.toml"));
        let builtin = "vlp_camera:\n  ros__parameters:\n    scenario: corridor\n";
        assert_eq!(
            camera_settings(builtin, &[]).unwrap().scenario.as_deref(),
            Some("corridor")
        );
        let none = "vlp_camera:\n  ros__parameters:\n    fps: 5\n";
        let err = camera_settings(none, &[]).unwrap_err().to_string();
        assert!(err.contains("no frames"), "{err}");
    }

    #[test]
    fn a_v4l2_camera_from_the_file_or_the_flags() {
        let file = "vlp_camera:\n  ros__parameters:\n    device: /dev/video3\n    image_width: 1280\n\
                    \x20   image_height: 960\n    exposure_us: 100.0\n    pixel_format: GREY\n";
        let s = camera_settings(file, &[]).unwrap();
        let d = s.device.clone().unwrap();
        assert_eq!(
            d.device,
            PathBuf::from("/dev/video3"),
            "a device path is not relative to the file"
        );
        assert_eq!((d.width, d.height, d.fps), (Some(1280), Some(960), None));
        assert_eq!((d.exposure_us, d.pixel_format.as_deref()), (Some(100.0), Some("GREY")));
        let p = s.ros_parameters();
        assert!(p.contains(&("image_width".to_owned(), Param::Integer(1280))), "{p:?}");
        assert!(
            p.contains(&("device".to_owned(), Param::Text("/dev/video3".into()))),
            "{p:?}"
        );
        // Flags win, and a device on the command line replaces the file's.
        let s = camera_settings(file, &["--device", "/dev/video0", "--fps", "30", "--exposure-us", "50"]).unwrap();
        let d = s.device.unwrap();
        assert_eq!(
            (d.device, d.fps, d.exposure_us),
            (PathBuf::from("/dev/video0"), Some(30.0), Some(50.0))
        );
        // Frames and a device are one source too many; sizes are whole.
        let both = "vlp_camera:\n  ros__parameters:\n    device: /dev/video3\n    frames: a.png\n";
        let err = camera_settings(both, &[]).unwrap_err().to_string();
        assert!(err.contains("give one of frames, a scenario and a device"), "{err}");
        let half = "vlp_camera:\n  ros__parameters:\n    device: /dev/video3\n    image_width: 640.5\n";
        let err = camera_settings(half, &[]).unwrap_err().to_string();
        assert!(err.contains("`image_width` is 640.5, not a whole number"), "{err}");
        let dark = "vlp_camera:\n  ros__parameters:\n    device: /dev/video3\n    exposure_us: -1.0\n";
        let err = camera_settings(dark, &[]).unwrap_err().to_string();
        assert!(err.contains("exposure_us -1"), "{err}");
        let cli = CameraCli::try_parse_from(["vlp", "a.png", "--image-width", "640"]).unwrap();
        let err = cli.source.settings(None, "/", None, None).unwrap_err().to_string();
        assert!(
            err.contains("--image-width is for a V4L2 camera: give --device too"),
            "{err}"
        );
    }

    #[test]
    fn the_locator_leaves_the_camera_s_wildcard_settings_alone() {
        let file = "/**:\n  ros__parameters:\n    fps: 10.0\n    max_bridge: 0.5\n\
                    vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n";
        assert_eq!(settings(file, &[]).unwrap().max_bridge, 0.5);
        let own = "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    fps: 10.0\n";
        let err = settings(own, &[]).unwrap_err().to_string();
        assert!(err.contains("unknown parameter `fps`"), "{err}");
    }

    #[test]
    fn the_odometry_frame_from_the_file_and_its_checks() {
        let file = "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n    odom_frame: odom\n";
        let s = settings(file, &[]).unwrap();
        assert_eq!((s.odom_frame.as_deref(), s.transform_tolerance), (Some("odom"), 0.1));
        assert!(s.ros_parameters().iter().any(|(k, _)| k == "odom_frame"));
        let s = settings(file, &["--transform-tolerance", "0.5"]).unwrap();
        assert_eq!(s.transform_tolerance, 0.5);
        // Not a frame the tree already has, and no time going back.
        let err = settings(file, &["--robot-frame", "odom"]).unwrap_err().to_string();
        assert!(err.contains("odom_frame `odom` must differ"), "{err}");
        let err = settings(file, &["--transform-tolerance=-1"]).unwrap_err().to_string();
        assert!(err.contains("transform_tolerance -1"), "{err}");
        // Without it, map -> base_link as before.
        let plain = "vlp_locator:\n  ros__parameters:\n    map: m\n    camera: c\n";
        assert_eq!(settings(plain, &[]).unwrap().odom_frame, None);
    }

    #[test]
    fn a_bad_parameter_file_is_named_with_the_key() {
        let unknown = "vlp_locator:\n  ros__parameters:\n    max_brige: 0.5\n";
        let err = settings(unknown, &["--map", "m", "--camera", "c"])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("unknown parameter `max_brige`") && err.contains("max_bridge"),
            "{err}"
        );
        let typed = "vlp_locator:\n  ros__parameters:\n    max_bridge: soon\n";
        let err = settings(typed, &["--map", "m", "--camera", "c"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("`max_bridge`") && err.contains("not a number"), "{err}");
        let flat = "vlp_locator:\n  max_bridge: 1\n";
        let err = settings(flat, &["--map", "m", "--camera", "c"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("ros__parameters"), "{err}");
        let err = settings("[1, 2", &[]).unwrap_err().to_string();
        assert!(err.contains("params.yaml: not a ROS 2 parameter file"), "{err}");
    }
}
