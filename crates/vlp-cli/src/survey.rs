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
    /// The camera's optical centre above the floor, metres (default: the located frames' median).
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
    /// The surveyed map to write (TOML).
    #[arg(short, long)]
    output: PathBuf,
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let files = vlp_app::source::all_image_files(&args.frames)?;
    let times = match (&args.times, args.fps) {
        (Some(path), _) => vlp_app::source::read_times(path, files.len())?,
        (None, Some(fps)) if fps.is_finite() && fps > 0.0 => (0..files.len()).map(|i| i as f64 / fps).collect(),
        (None, Some(fps)) => bail!("--fps {fps}: must be a positive number"),
        (None, None) => bail!("give the frames' times: --times TIMES.txt or --fps N"),
    };
    let records: Vec<vlp_core::sensors::OdometryRecord> = vlp_core::sensors::read_sensor_file(&args.odometry)?;
    let camera_offset_m = match args.camera_offset.as_deref() {
        None => [0.0; 2],
        Some([f, l]) if f.is_finite() && l.is_finite() => [*f, *l],
        Some(_) => bail!("--camera-offset: give FWD,LEFT (two numbers, metres)"),
    };
    let [distance, turn, rate] = args.odometry_sigma[..] else {
        bail!("--odometry-sigma: give DIST,TURN,RATE (three numbers)");
    };
    if ![distance, turn, rate].iter().all(|v| v.is_finite() && *v >= 0.0) {
        bail!("--odometry-sigma {distance},{turn},{rate}: standard deviations are numbers, 0 or more");
    }
    if !(args.lamp_sigma.is_finite() && args.lamp_sigma > 0.0) {
        bail!("--lamp-sigma {}: a positive number of metres", args.lamp_sigma);
    }
    if let Some(h) = args.height
        && !h.is_finite()
    {
        bail!("--height {h}: not a number");
    }
    let settings = vlp_app::survey::DriveSettings {
        camera_offset_m,
        odometry_sigma: [distance, turn, rate],
        height_m: args.height,
        survey: vlp_survey::SurveyConfig {
            lamp_sigma_m: args.lamp_sigma,
            control: args.control.clone(),
            ..vlp_survey::SurveyConfig::default()
        },
    };
    let frames: Vec<(PathBuf, f64)> = files.into_iter().zip(times).collect();
    let log = |m: &str| eprintln!("vlp survey: {m}");
    let limits = args.files.read_limits(&camera);
    let odometry = vlp_app::odometry::OdometryTrack::new(records);
    let drive = vlp_app::survey::survey_drive(&map, &camera, &limits, &frames, &odometry, &settings, &log)?;
    let s = &drive.survey;
    eprintln!(
        "vlp survey: {} frame(s) read, {} with lamps; camera at {:.3} m; odometry scale {:.4} +- {:.4}, turn-rate bias {:.2} +- {:.2} mrad/s; {} iteration(s)",
        drive.frames[0],
        drive.frames[1],
        drive.height_m,
        s.odometry_scale[0],
        s.odometry_scale[1],
        1e3 * s.turn_rate_bias[0],
        1e3 * s.turn_rate_bias[1],
        s.iterations
    );
    match args.control.as_slice() {
        [] => eprintln!(
            "vlp survey: no control lamps: the map's frame is fixed by the nominal positions (+-{} m each)",
            args.lamp_sigma
        ),
        c => eprintln!(
            "vlp survey: the map's frame is fixed by control lamps {}",
            c.iter().map(u16::to_string).collect::<Vec<_>>().join(", ")
        ),
    }
    for l in &s.lamps {
        let nominal = map.get(l.id).map_or([0.0; 3], |m| m.position);
        let d: Vec<String> = (0..3)
            .map(|k| format!("{:+.1}", 1e3 * (l.position[k] - nominal[k])))
            .collect();
        let sigma: Vec<String> = l.sigma.iter().map(|v| format!("{:.1}", 1e3 * v)).collect();
        let note = if l.control {
            " (control)".to_owned()
        } else if l.outliers > 0 {
            format!(", {} sighting(s) rejected as outliers", l.outliers)
        } else {
            String::new()
        };
        eprintln!(
            "  lamp {}: moved {:.1} mm ({}) mm, sigma ({}) mm, {} sighting(s){note}",
            l.id,
            1e3 * l.moved_m,
            d.join(", "),
            sigma.join(", "),
            l.sightings
        );
    }
    for id in &s.unseen {
        eprintln!("  lamp {id}: never seen: its position is the map's");
    }
    if let Some(l) = s
        .lamps
        .iter()
        .filter(|l| !l.control)
        .max_by(|a, b| a.moved_m.total_cmp(&b.moved_m))
        && l.moved_m > 3.0 * args.lamp_sigma
    {
        eprintln!(
            "vlp survey: lamp {} moved {:.3} m, more than 3 sigmas of the map's: its entry in the map was wrong",
            l.id, l.moved_m
        );
    }
    drive.map.save(&args.output)?;
    eprintln!("vlp survey: wrote {}", args.output.display());
    Ok(())
}
