//! `vlp track`: a frame sequence located and filtered over time (contract
//! §6). Frames are read and decoded on worker threads, a few at a time
//! ([`crate::stream`]), while the ones before them are tracked, solved and
//! filtered in order (the lamps' windows followed from
//! frame to frame, [`vlp_pipeline::TrackingLocator`]): memory does not grow
//! with the sequence. `--no-roi-tracking` searches every frame whole
//! instead (in parallel, as `vlp locate` does). The frames come from image
//! files or from a ROS 2 bag's image topic (`--bag`, `--topic`); the
//! results can also be written to an MCAP file (`--mcap`).

use std::cell::RefCell;
use std::io::Write as _;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use nalgebra::Vector3;
use vlp_core::Frame;
use vlp_core::record::{FrameRecord, PoseSource};
use vlp_pipeline::{CameraMotion, FrameMode, LocateError, Located, LocatorConfig, TrackingConfig, TrackingLocator};
use vlp_track::{FilterConfig, Measurement, PoseFilter, Source};

use crate::inputs::Load;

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
    camera: crate::camera::DeviceArgs,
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
    /// A trained LED-ID model (from `vlp train`) instead of the proximity recogniser.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Standard deviation of the robot's acceleration, m/s^2 (the filter's motion model).
    #[arg(long, value_name = "M/S2", default_value_t = 1.0)]
    accel_sigma: f64,
    /// Longest stretch without a measured pose that is bridged by prediction, seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    max_bridge: f64,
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

/// One timestamp per frame, from `--times` or `--fps`.
fn timestamps(args: &Args, n: usize) -> Result<Vec<f64>> {
    match (&args.times, args.fps) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
            let mut times = Vec::with_capacity(n);
            for (i, line) in text.lines().enumerate() {
                let line = line.trim();
                if line.is_empty() || line.starts_with('#') {
                    continue;
                }
                let t: f64 = line.parse().ok().filter(|t: &f64| t.is_finite()).with_context(|| {
                    format!("{}: line {}: `{line}` is not a time in seconds", path.display(), i + 1)
                })?;
                if let Some(&last) = times.last()
                    && t < last
                {
                    bail!(
                        "{}: line {}: time {t} is before the previous one ({last})",
                        path.display(),
                        i + 1
                    );
                }
                times.push(t);
            }
            if times.len() != n {
                bail!("{}: {} timestamps for {n} frames", path.display(), times.len());
            }
            Ok(times)
        }
        (None, Some(fps)) if fps.is_finite() && fps > 0.0 => Ok((0..n).map(|i| i as f64 / fps).collect()),
        (None, Some(fps)) => bail!("--fps {fps}: must be a positive number"),
        (None, None) => bail!("give the frames' times: --times TIMES.txt or --fps N"),
    }
}

/// One frame of the sequence as the output names it: its name, and its
/// time (none for a message or camera frame that could not be read).
struct Job {
    name: String,
    t: Option<f64>,
}

/// The sequence's frames, streamed: files with their timestamps, a bag's
/// image messages with their stamps, or a camera's frames as they come
/// (stamped by the host's clock; a camera that fails is put in `failed`).
fn jobs(args: &Args, failed: &Rc<RefCell<Option<anyhow::Error>>>) -> Result<Box<dyn Iterator<Item = (Job, Load)>>> {
    if let Some(live) = args.camera.live(args.fps)? {
        let mut camera: crate::camera::Camera = crate::camera::open(&live)?;
        eprintln!("vlp track: reading {}", camera.description());
        let (device, max, failed) = (live.device.display().to_string(), args.max_frames, failed.clone());
        let mut index = 0u64;
        return Ok(Box::new(std::iter::from_fn(move || {
            if max.is_some_and(|m| index >= m) {
                return None;
            }
            let name = format!("{device}#{index}");
            index += 1;
            match camera.next() {
                Ok(Ok((frame, t))) => Some((Job { name, t: Some(t) }, Load::Frame(frame))),
                // One lost frame: its line says why, the stream goes on.
                Ok(Err(why)) => Some((Job { name, t: None }, Load::Bad(why))),
                // The camera is gone: the stream ends, and the run fails.
                Err(e) => {
                    *failed.borrow_mut() = Some(e);
                    None
                }
            }
        })));
    }
    if args.max_frames.is_some() {
        bail!("--max-frames is for a camera (--device)");
    }
    if let (Some(bag), Some(topic)) = (&args.bag, &args.topic) {
        return Ok(Box::new(crate::inputs::bag_frames(bag, topic)?.map(|(name, load)| {
            let t = load.stamp_s();
            (Job { name, t }, load)
        })));
    }
    let mut frames = Vec::new();
    for p in &args.frames {
        frames.extend(crate::calibrate::image_files(p)?);
    }
    let times = timestamps(args, frames.len())?;
    Ok(Box::new(frames.into_iter().zip(times).map(|(path, t)| {
        let name = path.to_string_lossy().into_owned();
        (Job { name, t: Some(t) }, Load::File(path))
    })))
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    // A camera that fails ends the stream; its error is the run's.
    let failed = Rc::new(RefCell::new(None));
    let source = jobs(args, &failed)?;
    let mut cfg = LocatorConfig::new(&camera, &map);
    cfg.height = args.height;
    let mut reporter = Reporter::new(&cfg);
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
    let locator = crate::inputs::locator(map, &camera, cfg, args.model.as_deref())?;
    let mut tracking = TrackingLocator::new(
        locator,
        TrackingConfig {
            redetect_every: args.redetect_every,
            ..TrackingConfig::default()
        },
    )
    .context("tracking settings")?;
    let mut filter = PoseFilter::new(FilterConfig {
        accel_sigma: args.accel_sigma,
        max_bridge_s: args.max_bridge,
        ..FilterConfig::default()
    })
    .context("filter settings")?;
    let workers = crate::stream::workers(args.jobs);
    let whole = args.no_roi_tracking;
    // A worker's own locator only where it searches frames; decoding alone
    // needs none (a clone is megabytes).
    let worker_locator = whole.then(|| tracking.locator().clone());
    let mut out = std::io::stdout().lock();
    let start = Instant::now();
    let (mut frames, mut measured, mut predicted, mut tracked) = (0usize, 0usize, 0usize, 0usize);
    crate::stream::ordered(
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
        |loc, _, load| -> Result<Input, String> {
            let t0 = Instant::now();
            let frame = load.frame()?;
            match loc {
                Some(loc) => {
                    let d = loc.detect(&frame).map_err(|e| e.to_string());
                    vlp_io::recycle(frame);
                    Ok(Input::Detected(d?, t0.elapsed()))
                }
                None => Ok(Input::Frame(frame)),
            }
        },
        // Solving and filtering: in order, each frame with the motion the
        // filter predicts for it.
        |job, input| {
            frames += 1;
            let input = input.and_then(|r| r);
            let image = job.name.as_str();
            let Some(t) = job.t else {
                // No time, no pixels: reported, and the filter left alone.
                let e = input.err().unwrap_or_default();
                writeln!(out, "{}", FrameRecord::failed(image, e).to_json_line())
                    .and_then(|()| out.flush())
                    .context("cannot write to stdout")?;
                return Ok(());
            };
            tracking.locator_mut().set_motion(motion_at(&filter, t));
            let located: Result<Located, String> = match input {
                Err(e) => Err(e),
                Ok(Input::Detected(d, dt)) => tracking
                    .locator_mut()
                    .locate_detections(&d, dt)
                    .map_err(|e: LocateError| e.to_string()),
                Ok(Input::Frame(frame)) => {
                    let out = tracking.process(&frame, t);
                    tracked += usize::from(out.mode == FrameMode::Tracked);
                    out.result.map_err(|e| e.to_string())
                }
            };
            let line = match filter.process(t, measurement(&located).as_ref()) {
                Ok(f) => {
                    let xy_yaw = [f.state[0], f.state[1], f.state[2]];
                    let mut line = match &located {
                        Ok(l) => l.record(image),
                        Err(_) => FrameRecord::located(image, xy_yaw, Vec::new()),
                    };
                    [line.x, line.y, line.yaw] = xy_yaw.map(Some);
                    line.t_s = Some(t);
                    line.source = Some(match f.source {
                        Source::Measured => PoseSource::Measured,
                        Source::Predicted => PoseSource::Predicted,
                    });
                    line.covariance = Some(std::array::from_fn(|i| std::array::from_fn(|j| f.covariance[(i, j)])));
                    line.velocity_m_s = Some([f.state[3], f.state[4]]);
                    line.yaw_rate_rad_s = Some(f.state[5]);
                    if let Ok(l) = &located
                        && !f.rejected_measurement
                    {
                        line.hazards = l.hazards(tracking.locator_mut().map(), [f.state[0], f.state[1]]);
                    }
                    if f.rejected_measurement {
                        line.note = Some("this frame's pose jumped beyond what the robot can do: left out".into());
                    } else if let (Source::Predicted, Err(e)) = (f.source, &located) {
                        line.note = Some(format!("not measured: {e}"));
                    }
                    match f.source {
                        Source::Measured => measured += 1,
                        Source::Predicted => predicted += 1,
                    }
                    let report = reporter.report(t, &f, &located);
                    if let (Some(bag), Some(report)) = (results.as_mut(), report) {
                        bag.record(&report)?;
                    }
                    line
                }
                Err(e) => {
                    let error = match &located {
                        Err(why) => format!("{why}; {e}"),
                        Ok(_) => e.to_string(),
                    };
                    let mut line = FrameRecord::failed(image, error);
                    line.t_s = Some(t);
                    line
                }
            };
            let line = line.to_json_line();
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
        return Err(e.context(format!("after {frames} frame(s)")));
    }
    eprintln!(
        "vlp track: {frames} frame(s) in {:.2} s: {measured} measured, {predicted} predicted, {} without a pose; {tracked} from tracked windows",
        start.elapsed().as_secs_f64(),
        frames - measured - predicted
    );
    Ok(())
}

/// The velocity and turn rate the filter predicts at `t`: what the solver
/// needs to see each lamp from where the camera was when its row was
/// exposed.
pub(crate) fn motion_at(filter: &PoseFilter, t: f64) -> Option<CameraMotion> {
    filter.predict_at(t).map(|x| CameraMotion {
        velocity_m_s: [x[3], x[4]],
        yaw_rate_rad_s: x[5],
    })
}

/// A located frame as the filter's measurement.
pub(crate) fn measurement<E>(located: &Result<Located, E>) -> Option<Measurement> {
    located.as_ref().ok().map(|l| Measurement {
        pose: Vector3::new(l.pose.position.x, l.pose.position.y, l.pose.yaw),
        covariance: l.pose.covariance_xy_yaw(),
    })
}

/// Turns the filter's output into the ROS 2 pose report (MCAP, live
/// topics). The filter tracks x, y and yaw; the height comes from the last
/// located frame: estimated with its variance, or given, trusted to the
/// map's survey error.
pub(crate) struct Reporter {
    given_height_variance: f64,
    height: Option<(f64, f64)>,
}

impl Reporter {
    pub(crate) fn new(cfg: &LocatorConfig) -> Self {
        Self {
            given_height_variance: cfg.lamp_position_sigma_m.powi(2),
            height: None,
        }
    }

    /// The report of the frame at `t`; `None` until a frame has been located
    /// (no height yet).
    pub(crate) fn report<E>(
        &mut self,
        t: f64,
        f: &vlp_track::Filtered,
        located: &Result<Located, E>,
    ) -> Option<vlp_ros::PoseReport> {
        if let Ok(l) = located {
            let z_variance = if l.pose.z_estimated {
                l.pose.covariance[(3, 3)]
            } else {
                self.given_height_variance
            };
            self.height = Some((l.pose.position.z, z_variance));
        }
        let (z, z_variance) = self.height?;
        Some(vlp_ros::PoseReport {
            t,
            position: [f.state[0], f.state[1], z],
            yaw: f.state[2],
            covariance_xy_yaw: std::array::from_fn(|i| std::array::from_fn(|j| f.covariance[(i, j)])),
            z_variance,
            lamps: match located {
                Ok(l) if !f.rejected_measurement => l.leds.iter().map(|l| l.id).collect(),
                _ => Vec::new(),
            },
        })
    }
}

/// A frame as read by a worker.
enum Input {
    /// Decoded, for the tracker.
    Frame(Frame),
    /// Searched whole (without ROI tracking), with the time it took.
    Detected(vlp_vision::Detections, Duration),
}
