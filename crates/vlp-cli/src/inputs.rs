//! The flags several commands share: the map and camera files, and how
//! well they are known.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use vlp_core::{CameraInfo, LampMap};
use vlp_lamp::Timer;
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_registry::{CheckConfig, Viewing};

/// `--map` and `--camera`.
#[derive(clap::Args)]
pub struct MapCamera {
    /// The lamp map (TOML).
    #[arg(long)]
    pub map: PathBuf,
    /// The camera (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    pub camera: PathBuf,
    /// The largest frame file read, MiB: a larger file (or a device, pipe or folder) is that frame's failure.
    #[arg(long, value_name = "MIB", default_value_t = 256)]
    pub max_file_mib: u64,
}

impl MapCamera {
    /// Reads both files and checks that the map's tones suit the camera.
    pub fn load(&self) -> Result<(LampMap, CameraInfo)> {
        Ok(vlp_app::setup::map_and_camera(&self.map, &self.camera)?)
    }
}

impl MapCamera {
    /// What a frame file may be: at most `--max-file-mib`, of the camera's
    /// size (checked in its header, before its pixels are decoded).
    pub fn read_limits(&self, camera: &CameraInfo) -> vlp_io::ReadLimits {
        vlp_io::ReadLimits {
            max_file_bytes: self.max_file_mib.saturating_mul(1 << 20),
            ..vlp_io::ReadLimits::for_camera_info(camera)
        }
    }
}

/// `--lamp-sigma` and `--calibration-sigma`: the uncertainty the map and
/// the camera file leave, which every pose's covariance carries.
#[derive(clap::Args)]
pub struct Uncertainty {
    /// Standard deviation of the map's lamp positions (survey error), metres.
    #[arg(long, value_name = "METRES", default_value_t = 0.003)]
    pub lamp_sigma: f64,
    /// Standard deviation the camera calibration leaves in each image point, pixels.
    #[arg(long, value_name = "PX", default_value_t = 0.5)]
    pub calibration_sigma: f64,
}

impl Uncertainty {
    /// Into a locator's settings; a negative or non-finite one is refused.
    pub fn apply(&self, cfg: &mut LocatorConfig) -> Result<()> {
        for (flag, v) in [
            ("--lamp-sigma", self.lamp_sigma),
            ("--calibration-sigma", self.calibration_sigma),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                anyhow::bail!("{flag} {v}: not a standard deviation (a number, 0 or more)");
            }
        }
        cfg.lamp_position_sigma_m = self.lamp_sigma;
        cfg.calibration_sigma_px = self.calibration_sigma;
        Ok(())
    }
}

/// One timestamp for each of `n` frames: from `--times` (a file) or
/// `--fps` (`i / fps` from 0).
pub fn timestamps(times: Option<&Path>, fps: Option<f64>, n: usize) -> Result<Vec<f64>> {
    match (times, fps) {
        (Some(path), _) => Ok(vlp_app::source::read_times(path, n)?),
        (None, Some(fps)) if fps.is_finite() && fps > 0.0 => Ok((0..n).map(|i| i as f64 / fps).collect()),
        (None, Some(fps)) => anyhow::bail!("--fps {fps}: must be a positive number"),
        (None, None) => anyhow::bail!("give the frames' times: --times TIMES.txt or --fps N"),
    }
}

/// `--camera-offset FWD,LEFT`, metres (0, 0 when absent).
pub fn camera_offset(flag: Option<&[f64]>) -> Result<[f64; 2]> {
    match flag {
        None => Ok([0.0, 0.0]),
        Some(&[fwd, left]) if fwd.is_finite() && left.is_finite() => Ok([fwd, left]),
        Some(v) => anyhow::bail!("--camera-offset {v:?}: give FWD,LEFT in metres"),
    }
}

/// `--odometry-sigma DIST,TURN,RATE`: three standard deviations.
pub fn odometry_sigma(flag: &[f64]) -> Result<[f64; 3]> {
    let &[distance, turn, rate] = flag else {
        anyhow::bail!("--odometry-sigma: give DIST,TURN,RATE (three numbers)");
    };
    if ![distance, turn, rate].iter().all(|v| v.is_finite() && *v >= 0.0) {
        anyhow::bail!("--odometry-sigma {distance},{turn},{rate}: standard deviations are numbers, 0 or more");
    }
    Ok([distance, turn, rate])
}

/// A locator with the proximity recogniser, or with the trained model of
/// `model` (checked against the map and camera).
pub fn locator(map: LampMap, camera: &CameraInfo, cfg: LocatorConfig, model: Option<&Path>) -> Result<Locator> {
    Ok(vlp_app::setup::locator(map, camera, cfg, model)?)
}

/// Where the camera is and which timer drives the lamps.
#[derive(clap::Args)]
pub struct Viewpoint {
    /// The camera (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    pub camera: PathBuf,
    /// The lowest height of the camera's optical centre above the floor, metres (lamps look smallest and the view is widest from there).
    #[arg(long, value_name = "Z", default_value_t = 0.0)]
    pub camera_height: f64,
}

impl Viewpoint {
    pub fn load(&self) -> Result<Viewing> {
        let camera = CameraInfo::load(&self.camera)?;
        if !(self.camera_height.is_finite() && self.camera_height >= 0.0) {
            bail!(
                "--camera-height {}: give a height in metres, 0 or more",
                self.camera_height
            );
        }
        Ok(Viewing::new(&camera, self.camera_height))
    }
}

/// What `vlp lamps check` checks a map with: the camera's view, the
/// declared hazards and the lamps' timer.
#[derive(clap::Args)]
pub struct CheckFlags {
    #[command(flatten)]
    pub viewpoint: Viewpoint,
    /// Declared hazards (TOML: `[[hazard]]` with `name`, `position = [x, y]`, `radius`), each needing a lamp with a hazard note within its radius.
    #[arg(long, value_name = "FILE")]
    pub hazards: Option<PathBuf>,
    /// The lamps' controller timer: CLOCK_HZ,COUNTER_BITS,MAX_PRESCALER.
    #[arg(long, value_name = "HZ,BITS,DIV", default_value = "16000000,16,128", value_parser = parse_timer)]
    pub timer: Timer,
}

impl CheckFlags {
    /// The check's configuration, its files read.
    pub fn config(&self) -> Result<CheckConfig> {
        let hazards = match &self.hazards {
            Some(p) => vlp_registry::files::read_hazards(p)?,
            None => Vec::new(),
        };
        Ok(CheckConfig {
            viewing: self.viewpoint.load()?,
            timer: self.timer,
            hazards,
        })
    }
}

pub fn parse_timer(s: &str) -> Result<Timer, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [clock, bits, div] = parts[..] else {
        return Err("give CLOCK_HZ,COUNTER_BITS,MAX_PRESCALER, e.g. 16000000,16,128".into());
    };
    let timer = Timer {
        clock_hz: clock.parse().map_err(|e| format!("clock `{clock}`: {e}"))?,
        counter_bits: bits.parse().map_err(|e| format!("counter bits `{bits}`: {e}"))?,
        max_prescaler: div.parse().map_err(|e| format!("prescaler `{div}`: {e}"))?,
    };
    if timer.clock_hz == 0 || !(2..=32).contains(&timer.counter_bits) || timer.max_prescaler == 0 {
        return Err("the clock and prescaler must be above 0 and the counter 2 to 32 bits".into());
    }
    Ok(timer)
}

/// A flag's number of seconds, which must be positive.
#[cfg(feature = "ros2")]
pub fn seconds(flag: &str, s: f64) -> Result<std::time::Duration> {
    if !(s.is_finite() && s > 0.0) {
        bail!("{flag} {s}: must be a positive number of seconds");
    }
    Ok(std::time::Duration::from_secs_f64(s))
}

/// When `--duration` seconds from now are over (`None`: never).
#[cfg(feature = "ros2")]
pub fn deadline(duration: Option<f64>) -> Result<Option<std::time::Instant>> {
    duration
        .map(|s| seconds("--duration", s).map(|d| std::time::Instant::now() + d))
        .transpose()
}
