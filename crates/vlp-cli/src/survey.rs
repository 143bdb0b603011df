//! `vlp survey`: the lamp map from a drive.

use std::path::PathBuf;

use anyhow::{Result, bail};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    /// The drive's frames, in order: image files, or folders of them (name order).
    #[arg(required = true)]
    frames: Vec<PathBuf>,
    /// A text file with one timestamp per frame (seconds, one a line, frame order).
    #[arg(long, value_name = "TIMES.txt", conflicts_with = "fps")]
    times: Option<PathBuf>,
    /// Frames per second: timestamps `i / N` from 0.
    #[arg(long, value_name = "N")]
    fps: Option<f64>,
    /// The robot's wheel odometry (JSON lines `{"t", "x", "y", "yaw"}` on the frames' clock).
    #[arg(long, value_name = "ODOM.jsonl")]
    odometry: PathBuf,
    /// The robot's IMU (JSON lines `{"t", "orientation", "angular_velocity"}` on the frames' clock): its turns join the odometry's, its yaw's drift estimated.
    #[arg(long, value_name = "IMU.jsonl")]
    imu: Option<PathBuf>,
    /// The random walk of the IMU's yaw, radians per root second.
    #[arg(long, value_name = "RAD", default_value_t = 5e-4)]
    imu_sigma: f64,
    /// With --imu, on a floor that is not level: the standard deviation of its roll and pitch, degrees; each frame's rays are levelled by them and what is left of its tilt is estimated (default: the floor is level).
    #[arg(long, value_name = "DEG", requires = "imu")]
    imu_tilt_sigma: Option<f64>,
    /// Lamps whose map positions are exact (LED-IDs): they fix the map's frame; without them the nominal positions do.
    #[arg(long, value_name = "ID,ID,...", value_delimiter = ',')]
    control: Vec<u16>,
    /// Standard deviation of the nominal map's lamp positions, metres.
    #[arg(long, value_name = "METRES", default_value_t = 0.01)]
    lamp_sigma: f64,
    /// The camera's optical centre from the odometry's reference point, metres in the robot's frame (forward, left).
    #[arg(
        long,
        value_name = "FWD,LEFT",
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1
    )]
    camera_offset: Option<Vec<f64>>,
    /// The camera's optical centre above the floor, metres, held fixed (default: estimated with the rest).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// The odometry's random errors, DIST,TURN,RATE (as `vlp track --odometry-sigma`); its scale is estimated.
    #[arg(
        long,
        value_name = "DIST,TURN,RATE",
        value_delimiter = ',',
        num_args = 1,
        default_value = "0.005,0.01,0.005"
    )]
    odometry_sigma: Vec<f64>,
    /// Estimate the camera's principal point and its mount's tilt with the rest: for a camera not calibrated on the robot; the drive must turn.
    #[arg(long)]
    vertical: bool,
    /// The surveyed map to write (TOML).
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let files = vlp_app::source::all_image_files(&args.frames)?;
    let times = crate::inputs::timestamps(args.times.as_deref(), args.fps, files.len())?;
    let records: Vec<vlp_core::sensors::OdometryRecord> = vlp_core::sensors::read_sensor_file(&args.odometry)?;
    let camera_offset_m = crate::inputs::camera_offset(args.camera_offset.as_deref())?;
    let odometry_sigma = crate::inputs::odometry_sigma(&args.odometry_sigma)?;
    if !(args.lamp_sigma.is_finite() && args.lamp_sigma > 0.0) {
        bail!("--lamp-sigma {}: a positive number of metres", args.lamp_sigma);
    }
    if let Some(h) = args.height
        && !h.is_finite()
    {
        bail!("--height {h}: not a number");
    }
    if !(args.imu_sigma.is_finite() && args.imu_sigma > 0.0) {
        bail!(
            "--imu-sigma {}: a positive number of radians per root second",
            args.imu_sigma
        );
    }
    if let Some(d) = args.imu_tilt_sigma
        && !(d.is_finite() && d > 0.0 && d < 10.0)
    {
        bail!("--imu-tilt-sigma {d}: degrees in (0, 10)");
    }
    let imu = match &args.imu {
        Some(path) => {
            let records: Vec<vlp_core::sensors::ImuRecord> = vlp_core::sensors::read_sensor_file(path)?;
            Some(vlp_app::odometry::ImuTrack::new(&records))
        }
        None => None,
    };
    let settings = vlp_app::survey::DriveSettings {
        camera_offset_m,
        odometry_sigma,
        imu_sigma_rad_per_sqrt_s: args.imu_sigma,
        imu_tilt_sigma_rad: args.imu_tilt_sigma.map(f64::to_radians),
        height_m: args.height,
        survey: vlp_survey::SurveyConfig {
            lamp_sigma_m: args.lamp_sigma,
            control: args.control.clone(),
            vertical: args.vertical,
            ..vlp_survey::SurveyConfig::default()
        },
    };
    let frames: Vec<(PathBuf, f64)> = files.into_iter().zip(times).collect();
    let log = |m: &str| eprintln!("vlp survey: {m}");
    let limits = args.files.read_limits(&camera);
    let odometry = vlp_app::odometry::OdometryTrack::new(records);
    let sensors = vlp_app::survey::DriveSensors {
        odometry: &odometry,
        imu: imu.as_ref(),
    };
    let drive = vlp_app::survey::survey_drive(&map, &camera, &limits, &frames, sensors, &settings, &log)?;
    for line in drive.report(&map, &settings.survey).lines() {
        eprintln!("vlp survey: {line}");
    }
    drive.map.save(&args.output)?;
    eprintln!("vlp survey: wrote {}", args.output.display());
    Ok(())
}
