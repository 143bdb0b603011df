//! `vlp calibrate rotation | dispersion | joint` (contract §5): corrected
//! camera files from calibration recordings.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use vlp_app::calibration::{dispersion_report, joint_report, observe_files, rotation_report, rotation_sigma_px};
use vlp_calib::{Centre, DispersionConfig, FrameLamps, JointConfig, Recording, RotationConfig, Station};
use vlp_core::{CameraInfo, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};

#[derive(clap::Subcommand)]
pub enum Command {
    /// The seed's rotation method: frames at one spot while the camera turns about the vertical.
    Rotation(RotationArgs),
    /// The seed's dispersion method: frames with the optical centre at a known floor position.
    Dispersion(DispersionArgs),
    /// Principal point, mount tilt and what else the recordings determine, by least squares on the reprojection error.
    Joint(JointArgs),
}

#[derive(clap::Args)]
pub struct Common {
    /// The lamp map (TOML).
    #[arg(long)]
    map: PathBuf,
    /// The camera file to correct (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    camera: PathBuf,
    /// Where to write the corrected camera file.
    #[arg(short, long, value_name = "CORRECTED.yaml")]
    output: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
}

#[derive(clap::Args)]
pub struct RotationArgs {
    #[command(flatten)]
    common: Common,
    /// The frames (image files, or folders of them).
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum CentreArg {
    /// The mean of the frames' offsets.
    Mean,
    /// The centre of their smallest enclosing circle (the seed's dispersion circle).
    Circle,
}

#[derive(clap::Args)]
pub struct DispersionArgs {
    #[command(flatten)]
    common: Common,
    /// The optical centre's known floor position, metres.
    #[arg(long, value_name = "X,Y", value_parser = parse_xy)]
    at: [f64; 2],
    /// The optical centre's height above the floor, metres (estimated when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// Which centre of the per-frame offsets to take.
    #[arg(long, value_enum, default_value = "mean")]
    centre: CentreArg,
    /// The frames (image files, or folders of them).
    #[arg(required = true)]
    images: Vec<PathBuf>,
}

#[derive(clap::Args)]
pub struct JointArgs {
    #[command(flatten)]
    common: Common,
    /// A rotation recording: frames turning on the spot at an unknown position (a folder, or an image; repeatable).
    #[arg(long, value_name = "PATH")]
    rotation: Vec<PathBuf>,
    /// A recording at a known spot: `X,Y:PATH`, the optical centre at (X, Y) metres, any headings (repeatable).
    #[arg(long, value_name = "X,Y:PATH", value_parser = parse_spot)]
    dispersion: Vec<([f64; 2], PathBuf)>,
    /// The optical centre's height above the floor, metres (estimated when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// Also write the map with each lamp moved by its survey correction (where the recordings put it).
    #[arg(long, value_name = "MAP.toml")]
    map_output: Option<PathBuf>,
}

fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y] = parts[..] else {
        return Err(format!("`{s}`: expected X,Y in metres, e.g. 0.86,0.86"));
    };
    let num = |t: &str| t.parse::<f64>().ok().filter(|v| v.is_finite());
    match (num(x), num(y)) {
        (Some(x), Some(y)) => Ok([x, y]),
        _ => Err(format!("`{s}`: expected two numbers X,Y in metres")),
    }
}

fn parse_spot(s: &str) -> Result<([f64; 2], PathBuf), String> {
    let Some((xy, path)) = s.split_once(':') else {
        return Err(format!(
            "`{s}`: expected X,Y:PATH, e.g. 0.86,0.86:recordings/dispersion"
        ));
    };
    Ok((parse_xy(xy)?, PathBuf::from(path)))
}

/// The recognised lamps of each image of `paths` (files, or folders of
/// them); an image that cannot be read or shows no lamp is left out, with
/// its reason on stderr.
fn observe(s: &Setup, paths: &[PathBuf]) -> Result<Vec<FrameLamps>> {
    let limits = vlp_io::ReadLimits::for_camera_info(&s.camera);
    let (frames, left_out) = observe_files(&s.locator, paths, &limits, &s.pool)?;
    for e in left_out {
        eprintln!("vlp calibrate: left out {e}");
    }
    Ok(frames)
}

struct Setup {
    map: LampMap,
    camera: CameraInfo,
    locator: Locator,
    pool: rayon::ThreadPool,
}

fn setup(c: &Common) -> Result<Setup> {
    let map = LampMap::load(&c.map)?;
    let camera = CameraInfo::load(&c.camera)?;
    map.check_camera(&camera, &c.map)?;
    let locator =
        Locator::new(map.clone(), &camera, LocatorConfig::new(&camera, &map)).context("cannot set up the detector")?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(c.jobs.unwrap_or(0))
        .build()
        .context("cannot start worker threads")?;
    Ok(Setup {
        map,
        camera,
        locator,
        pool,
    })
}

fn check_height(h: Option<f64>) -> Result<()> {
    if let Some(h) = h
        && !h.is_finite()
    {
        bail!("--height {h}: not a number");
    }
    Ok(())
}

fn write_camera(path: &Path, camera: &CameraInfo, header: &str) -> Result<()> {
    let mut text = String::new();
    for line in header.lines() {
        let _ = writeln!(text, "# {line}");
    }
    text.push_str(&camera.to_yaml_string());
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("vlp calibrate: wrote {}", path.display());
    Ok(())
}

pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Rotation(a) => run_rotation(a),
        Command::Dispersion(a) => run_dispersion(a),
        Command::Joint(a) => run_joint(a),
    }
}

fn run_rotation(a: &RotationArgs) -> Result<()> {
    let s = setup(&a.common)?;
    let frames = observe(&s, &a.images)?;
    let cal = vlp_calib::rotation(&s.camera, &frames, RotationConfig::default())
        .with_context(|| format!("rotation calibration from {} frame(s)", frames.len()))?;
    let sigma = rotation_sigma_px(&cal);
    let report = rotation_report(frames.len(), &cal);
    crate::emit(&report)?;
    write_camera(
        &a.common.output,
        &cal.camera,
        &format!(
            "vlp calibrate rotation: principal point moved by ({:+.3}, {:+.3}) px (+- {sigma:.3} px) from {}",
            cal.shift_px.x,
            cal.shift_px.y,
            a.common.camera.display()
        ),
    )?;
    Ok(())
}

fn run_dispersion(a: &DispersionArgs) -> Result<()> {
    check_height(a.height)?;
    let s = setup(&a.common)?;
    let frames = observe(&s, &a.images)?;
    let mut cfg = DispersionConfig::at(a.at);
    cfg.height = a.height;
    cfg.centre = match a.centre {
        CentreArg::Mean => Centre::Mean,
        CentreArg::Circle => Centre::Circle,
    };
    let cal = vlp_calib::dispersion(&s.camera, &s.map, &frames, cfg)
        .with_context(|| format!("dispersion calibration from {} frame(s)", frames.len()))?;
    let report = dispersion_report(&cal, a.at);
    crate::emit(&report)?;
    write_camera(
        &a.common.output,
        &cal.camera,
        &format!(
            "vlp calibrate dispersion at ({}, {}): principal point moved by ({:+.3}, {:+.3}) px from {}",
            a.at[0],
            a.at[1],
            cal.shift_px.x,
            cal.shift_px.y,
            a.common.camera.display()
        ),
    )?;
    Ok(())
}

fn run_joint(a: &JointArgs) -> Result<()> {
    check_height(a.height)?;
    if a.rotation.is_empty() && a.dispersion.is_empty() {
        bail!("no recordings: give --rotation PATH and/or --dispersion X,Y:PATH");
    }
    let s = setup(&a.common)?;
    let mut recordings = Vec::new();
    for path in &a.rotation {
        let frames = observe(&s, std::slice::from_ref(path))?;
        recordings.push(Recording {
            station: Station::Turning,
            frames,
        });
    }
    for (at, path) in &a.dispersion {
        let frames = observe(&s, std::slice::from_ref(path))?;
        recordings.push(Recording {
            station: Station::Known(*at),
            frames,
        });
    }
    let cfg = JointConfig {
        height: a.height,
        ..JointConfig::default()
    };
    let cal = vlp_calib::joint(&s.camera, &s.map, &recordings, cfg).context("joint calibration")?;
    let report = joint_report(&cal);
    crate::emit(&report)?;
    write_camera(
        &a.common.output,
        &cal.camera,
        &format!(
            "vlp calibrate joint: principal point moved by ({:+.3}, {:+.3}) px from {}",
            cal.shift_px.x,
            cal.shift_px.y,
            a.common.camera.display()
        ),
    )?;
    if let Some(path) = &a.map_output {
        cal.corrected_map(&s.map).context("the corrected map")?.save(path)?;
        eprintln!("vlp calibrate: wrote {}", path.display());
    }
    Ok(())
}
