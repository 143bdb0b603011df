//! `vlp track`: a frame sequence located and filtered over time (contract
//! §6). Frames are read and decoded on worker threads, a few at a time
//! ([`vlp_app::stream`]), while the ones before them are tracked, solved and
//! filtered in order (the lamps' windows followed from
//! frame to frame, [`vlp_pipeline::TrackingLocator`]): memory does not grow
//! with the sequence. `--no-roi-tracking` searches every frame whole
//! instead (in parallel, as `vlp locate` does). The frames come from image
//! files or from a ROS 2 bag's image topic (`--bag`, `--topic`); the
//! results can also be written to an MCAP file (`--mcap`).

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use vlp_app::sequence::{Input, Sequence};
use vlp_app::source::{SequenceInput, SequenceSource};
use vlp_core::record::FrameRecord;
use vlp_filter::{FilterConfig, OdometryConfig, Source};
use vlp_pipeline::{LocatorConfig, TrackingConfig};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    /// The frames, in order: image files, or folders of them (name order).
    #[arg(required_unless_present_any = ["bag", "device"], conflicts_with_all = ["bag", "device"])]
    frames: Vec<PathBuf>,
    /// A text file with one timestamp per frame (seconds, one a line, frame order).
    #[arg(long, value_name = "TIMES.txt", conflicts_with_all = ["fps", "bag", "device"])]
    times: Option<PathBuf>,
    /// Frames per second: timestamps `i / N` from 0 (with --device, the rate asked of the camera).
    #[arg(long, value_name = "N", conflicts_with = "bag")]
    fps: Option<f64>,
    /// Read the frames from a ROS 2 bag (MCAP) instead: the images of `--topic`, timed by their header stamps.
    #[arg(long, value_name = "BAG.mcap", requires = "topic")]
    bag: Option<PathBuf>,
    /// The bag's image topic (sensor_msgs/Image or CompressedImage).
    #[arg(long, value_name = "NAME", requires = "bag")]
    topic: Option<String>,
    #[command(flatten)]
    camera: crate::device::DeviceArgs,
    /// Track with a map whose lamps seen together have overlapping tolerance bands (a commissioning error, refused by default), with a warning for each pair.
    #[arg(long)]
    allow_overlapping_bands: bool,
    /// With --device: stop after this many frames (default: run until stopped).
    #[arg(long, value_name = "N")]
    max_frames: Option<u64>,
    /// Also write the results to this MCAP file: /vlp/pose, /tf, /vlp/path, /vlp/markers (for Foxglove, rviz tools, ros2 bag play).
    #[arg(long, value_name = "OUT.mcap")]
    mcap: Option<PathBuf>,
    /// The world frame of the map in the MCAP output.
    #[arg(long, value_name = "FRAME", default_value = "map")]
    map_frame: String,
    /// The child frame of the MCAP output's /tf transform: the pose it carries is the camera's optical centre, as vlp reports it (REP 105: base_link when the camera is at the base's origin).
    #[arg(long, value_name = "FRAME", default_value = "base_link")]
    robot_frame: String,
    /// Height of the camera's optical centre above the floor, metres (estimated from the lamps when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    #[command(flatten)]
    uncertainty: crate::inputs::Uncertainty,
    /// A trained LED-ID model (from `vlp train`) instead of the proximity recogniser.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Standard deviation of the robot's acceleration, m/s^2 (the filter's motion model).
    #[arg(long, value_name = "M/S2", default_value_t = 1.0)]
    accel_sigma: f64,
    /// Longest stretch without a measured pose that is bridged by prediction, seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    max_bridge: f64,
    /// The robot's wheel odometry (JSON lines `{"t", "x", "y", "yaw"}` on the frames' clock, the base's pose in its own odom frame): the motion between frames, and dead reckoning where no lamp fixes the pose.
    #[arg(long, value_name = "ODOM.jsonl")]
    odometry: Option<PathBuf>,
    /// The robot's IMU (JSON lines `{"t", "orientation": [qx, qy, qz, qw], "angular_velocity"}` on the frames' clock): each frame is solved with its roll and pitch, and its line gives them.
    #[arg(long, value_name = "IMU.jsonl")]
    imu: Option<PathBuf>,
    /// With --imu: the standard deviation of its roll and pitch, degrees (a MEMS attitude filter's, at rest and on the move).
    #[arg(long, value_name = "DEG", default_value_t = 0.1, requires = "imu")]
    imu_tilt_sigma: f64,
    /// The camera's optical centre from the odometry's reference point, metres in the robot's frame (forward, left).
    #[arg(
        long,
        value_name = "FWD,LEFT",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1,
        requires = "odometry"
    )]
    camera_offset: Option<Vec<f64>>,
    /// With --odometry: its random errors, DIST,TURN,RATE: the distance's random walk (m per square root of a metre driven), the heading's (rad per square root of a metre) and the turn rate's noise (rad/s). Its steady scale error and turn-rate bias are estimated from the lamps.
    #[arg(
        long,
        value_name = "DIST,TURN,RATE",
        value_delimiter = ',',
        num_args = 1,
        default_value = "0.005,0.01,0.005",
        requires = "odometry"
    )]
    odometry_sigma: Vec<f64>,
    /// With --odometry: the position's standard deviation, metres, beyond which a dead-reckoned pose is not given (`ok: false`).
    #[arg(long, value_name = "M", default_value_t = 0.10)]
    max_sigma: f64,
    /// Search every frame whole instead of following the lamps' windows between full detections.
    #[arg(long)]
    no_roi_tracking: bool,
    /// With ROI tracking: a full-frame detection at least every N frames.
    #[arg(long, value_name = "N", default_value_t = 10)]
    redetect_every: u32,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
}

/// The sequence's frames: files with their timestamps, a bag's image
/// messages with their stamps, or a camera's frames as they come.
fn source(args: &Args) -> Result<SequenceSource> {
    let input = if let Some(config) = args.camera.live(args.fps)? {
        SequenceInput::Camera {
            config,
            max_frames: args.max_frames,
        }
    } else if args.max_frames.is_some() {
        bail!("--max-frames is for a camera (--device)");
    } else if let (Some(bag), Some(topic)) = (&args.bag, &args.topic) {
        SequenceInput::Bag {
            bag: bag.clone(),
            topic: topic.clone(),
        }
    } else {
        let frames = vlp_app::source::all_image_files(&args.frames)?;
        let times = crate::inputs::timestamps(args.times.as_deref(), args.fps, frames.len())?;
        SequenceInput::Files(frames.into_iter().zip(times).collect())
    };
    let source = SequenceSource::open(input)?;
    if let Some(camera) = source.description() {
        eprintln!("vlp track: reading {camera}");
    }
    Ok(source)
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let source = source(args)?;
    // A camera that fails ends the stream; its error is the run's.
    let failed = source.failure_handle();
    let mut cfg = LocatorConfig::new(&camera, &map);
    cfg.height = args.height;
    args.uncertainty.apply(&mut cfg)?;
    for warning in vlp_app::setup::check_bands(&map, &camera, args.height, args.allow_overlapping_bands)? {
        eprintln!("vlp track: warning: {warning}");
    }
    let limits = args.files.read_limits(&camera);
    let mut results = match &args.mcap {
        Some(path) => Some(vlp_ros::ResultsBag::create(
            path,
            map.clone(),
            vlp_ros::RosFrames {
                map: args.map_frame.clone(),
                robot: args.robot_frame.clone(),
            },
        )?),
        None => None,
    };
    let locator = crate::inputs::locator(map.clone(), &camera, cfg, args.model.as_deref())?;
    let tracking = TrackingConfig {
        redetect_every: args.redetect_every,
        ..TrackingConfig::default()
    };
    let odometry = match &args.odometry {
        Some(path) => Some(vlp_app::odometry::OdometryTrack::new(
            vlp_core::sensors::read_sensor_file(path)?,
        )),
        None => None,
    };
    let camera_offset_m = crate::inputs::camera_offset(args.camera_offset.as_deref())?;
    if !(args.max_sigma.is_finite() && args.max_sigma > 0.0) {
        bail!("--max-sigma {}: a positive number of metres", args.max_sigma);
    }
    let [distance, turn, rate] = crate::inputs::odometry_sigma(&args.odometry_sigma)?;
    let filter = FilterConfig {
        accel_sigma: args.accel_sigma,
        max_bridge_s: args.max_bridge,
        odometry: odometry.is_some().then_some(OdometryConfig {
            camera_offset_m,
            max_sigma_m: args.max_sigma,
            distance_sigma_per_sqrt_m: distance,
            turn_sigma_per_sqrt_m: turn,
            turn_rate_sigma: rate,
        }),
        ..FilterConfig::default()
    };
    let mut sequence = Sequence::new(locator, &cfg, tracking, filter)?;
    if let Some(track) = odometry {
        sequence = sequence.with_odometry(track);
    }
    if let Some(path) = &args.imu {
        let records: Vec<vlp_core::sensors::ImuRecord> = vlp_core::sensors::read_sensor_file(path)?;
        if !(args.imu_tilt_sigma.is_finite() && args.imu_tilt_sigma >= 0.0 && args.imu_tilt_sigma < 10.0) {
            bail!("--imu-tilt-sigma {}: degrees in [0, 10)", args.imu_tilt_sigma);
        }
        let track = vlp_app::odometry::ImuTrack::new(&records);
        sequence = sequence.with_imu(track, args.imu_tilt_sigma.to_radians());
    }
    let workers = vlp_app::stream::workers(args.jobs);
    let whole = args.no_roi_tracking;
    // A worker's own locator only where it searches frames; decoding alone
    // needs none (a clone is megabytes).
    let worker_locator = whole.then(|| sequence.locator().clone());
    let mut out = std::io::stdout().lock();
    let start = Instant::now();
    let (mut frames, mut measured, mut predicted, mut tracked) = (0usize, 0usize, 0usize, 0usize);
    vlp_app::stream::ordered(
        source,
        workers,
        // Two frames a worker: the in-order tracking takes a fraction of a
        // frame's decoding, so the workers stay busy, and each frame in
        // flight is megabytes (peak memory 23 to 30 MB over 50 and 500
        // corridor frames, against 23 to 36 MB with four; BENCHMARKS.md).
        2 * workers,
        || worker_locator.clone(),
        // Reading and decoding (and, without ROI tracking, searching) the
        // frames: independent, on the workers.
        |loc, _, load| -> Input {
            let t0 = Instant::now();
            let frame = match load.frame_with(&limits) {
                Ok(frame) => frame,
                Err(why) => return Input::Unreadable(why.to_string()),
            };
            match loc {
                Some(loc) => {
                    let d = loc.detect(&frame);
                    vlp_io::recycle(frame);
                    match d {
                        Ok(d) => Input::Detected(d, t0.elapsed()),
                        Err(e) => Input::Unreadable(e.to_string()),
                    }
                }
                None => Input::Frame(frame),
            }
        },
        // Solving and filtering: in order, each frame with the motion the
        // filter predicts for it.
        |job, input| -> Result<()> {
            frames += 1;
            let input = input.unwrap_or_else(Input::Unreadable);
            let image = job.name.as_str();
            let Some(t) = job.t_s else {
                // No time, no pixels: reported, and the filter left alone.
                let e = match input {
                    Input::Unreadable(e) => e,
                    _ => String::new(),
                };
                writeln!(out, "{}", FrameRecord::failed(image, e).to_json_line())
                    .and_then(|()| out.flush())
                    .context("cannot write to stdout")?;
                return Ok(());
            };
            let step = sequence.step(t, input);
            tracked += usize::from(step.tracked);
            match step.filtered.as_ref().map(|f| f.source) {
                Ok(Source::Measured | Source::OneLamp) => measured += 1,
                Ok(Source::Predicted | Source::Odometry) => predicted += 1,
                Err(_) => {}
            }
            if let (Some(bag), Some(report)) = (results.as_mut(), &step.report) {
                bag.record(report)?;
            }
            let line = step.record(image, &map).to_json_line();
            writeln!(out, "{line}")
                .and_then(|()| out.flush())
                .context("cannot write to stdout")?;
            Ok(())
        },
    )?;
    if let Some(bag) = results {
        bag.finish()?;
    }
    if let Some(e) = failed.take() {
        return Err(anyhow::Error::new(e).context(format!("after {frames} frame(s)")));
    }
    eprintln!(
        "vlp track: {frames} frame(s) in {:.2} s: {measured} measured, {predicted} predicted, {} without a pose; {tracked} from tracked windows",
        start.elapsed().as_secs_f64(),
        frames - measured - predicted
    );
    Ok(())
}
