//! `vlp train`: learns an LED-ID model for a map and camera, from
//! simulated lamps and/or labelled recordings, and writes the model file
//! that `vlp locate --model` uses.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use vlp_core::{CameraInfo, FrameTruth, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_recognize::trained::model_tones;
use vlp_recognize::{FitConfig, ModelSettings, TrainedModel, TrainingSample};
use vlp_train::{SampleConfig, SampleStats, label_regions, simulate_samples};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    /// The model file to write (JSON).
    #[arg(short, long)]
    output: PathBuf,
    /// Height of the camera's optical centre above the floor, metres: Z (then Z +- 0.05) or MIN,MAX.
    #[arg(long, value_name = "Z|MIN,MAX", default_value = "0,1")]
    height: String,
    /// Simulated lamp windows per lamp of the map (0: recordings only).
    #[arg(long, value_name = "N", default_value_t = 240)]
    samples: usize,
    /// Labelled recordings to learn from as well: folders with `truth.jsonl` (the simulator's format) and the images it names.
    #[arg(long, value_name = "DIR")]
    recording: Vec<PathBuf>,
    /// A lamp's frequency may be off its nominal value by this fraction (default: the map's `[tolerance]`).
    #[arg(long, value_name = "FRACTION")]
    frequency_tolerance: Option<f64>,
    /// A lamp's duty may be off its nominal value by this much (default: the map's `[tolerance]`).
    #[arg(long, value_name = "DUTY")]
    duty_tolerance: Option<f64>,
    /// How the simulated lamps shine, one drawn per window: flat, diffuse, led-array, panel (comma-separated).
    #[arg(long, value_name = "PROFILE,...", default_value = "flat", value_delimiter = ',')]
    profiles: Vec<vlp_sim::RadianceProfile>,
    /// Range of the simulated lens's defocus blur, pixels: MAX or MIN,MAX.
    #[arg(long, value_name = "[MIN,]MAX", default_value = "0")]
    defocus: String,
    /// Least share of the trees that must agree on a lamp.
    #[arg(long, value_name = "SHARE", default_value_t = 0.7)]
    min_votes: f64,
    /// Trees in the ensemble.
    #[arg(long, value_name = "N", default_value_t = 40)]
    trees: usize,
    /// Seed of every random choice (samples, bootstrap, held-out split).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
}

/// `MAX` (from 0) or `MIN,MAX` pixels.
fn parse_defocus(text: &str) -> Result<[f64; 2]> {
    let values: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0))
        .collect::<Option<_>>()
        .with_context(|| format!("--defocus {text}: not pixels >= 0"))?;
    match values.as_slice() {
        [max] => Ok([0.0, *max]),
        [min, max] if min <= max => Ok([*min, *max]),
        _ => bail!("--defocus {text}: give MAX or MIN,MAX"),
    }
}

/// `Z` (then Z +- 0.05 m) or `MIN,MAX`.
fn parse_height(text: &str) -> Result<[f64; 2]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let num = |s: &str| -> Result<f64> {
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .with_context(|| format!("--height {text}: `{s}` is not a number"))
    };
    match parts.as_slice() {
        [z] => {
            let z = num(z)?;
            Ok([z - 0.05, z + 0.05])
        }
        [a, b] => {
            let (a, b) = (num(a)?, num(b)?);
            if a > b {
                bail!("--height {text}: MIN is above MAX");
            }
            Ok([a, b])
        }
        _ => bail!("--height {text}: give Z or MIN,MAX"),
    }
}

/// Labels the regions of a recording's frames from its truth file.
fn recording_samples(
    dir: &Path,
    map: &LampMap,
    camera: &CameraInfo,
    limits: &vlp_io::ReadLimits,
    samples: &mut Vec<TrainingSample>,
    stats: &mut SampleStats,
) -> Result<usize> {
    let truth_path = if dir.is_file() {
        dir.to_path_buf()
    } else {
        dir.join("truth.jsonl")
    };
    let base = truth_path.parent().unwrap_or(Path::new("."));
    let text = std::fs::read_to_string(&truth_path)
        .with_context(|| format!("--recording {}: cannot read {}", dir.display(), truth_path.display()))?;
    let truth = FrameTruth::parse_jsonl(&text, &truth_path)?;
    let mut locator = Locator::new(map.clone(), camera, LocatorConfig::new(camera, map))?;
    let tones = model_tones(map);
    let mut used = 0;
    for frame in &truth {
        let path = base.join(&frame.image);
        let det = match vlp_io::read_frame_with(&path, limits)
            .map_err(|e| e.to_string())
            .and_then(|f| locator.detect(&f).map_err(|e| e.to_string()))
        {
            Ok(d) => d,
            Err(e) => {
                eprintln!("vlp train: {}: {e} (frame left out)", path.display());
                continue;
            }
        };
        label_regions(&det, &frame.leds, &[], camera.line_time_s, &tones, samples, stats);
        used += 1;
    }
    Ok(used)
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    let height = parse_height(&args.height)?;
    if args.samples == 0 && args.recording.is_empty() {
        bail!("nothing to learn from: --samples 0 and no --recording");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("cannot start worker threads")?;
    // The map says how far its lamps' real tones may stray: the model
    // learns that spread unless told another.
    let frequency_tolerance = args.frequency_tolerance.unwrap_or(map.tolerance().frequency);
    let duty_tolerance = args.duty_tolerance.unwrap_or(map.tolerance().duty);
    for (flag, v) in [
        ("--frequency-tolerance", frequency_tolerance),
        ("--duty-tolerance", duty_tolerance),
    ] {
        if !(v.is_finite() && (0.0..0.5).contains(&v)) {
            bail!("{flag} {v}: out of range [0, 0.5)");
        }
    }
    let start = Instant::now();
    let mut samples = Vec::new();
    let mut stats = SampleStats::default();
    let mut sources = Vec::new();
    if args.samples > 0 {
        let mut cfg = SampleConfig::at_height(0.0);
        cfg.camera_height_m = height;
        cfg.samples_per_lamp = args.samples;
        cfg.frequency_tolerance = frequency_tolerance;
        cfg.duty_tolerance = duty_tolerance;
        cfg.profiles = args.profiles.clone();
        cfg.defocus_px = parse_defocus(&args.defocus)?;
        cfg.seed = args.seed;
        eprintln!(
            "vlp train: rendering {} windows of {} lamps (camera at {:.2}-{:.2} m)...",
            args.samples * map.lamps().len(),
            map.lamps().len(),
            height[0],
            height[1]
        );
        let (s, st) = pool.install(|| simulate_samples(&map, &camera, &cfg))?;
        sources.push(format!(
            "simulated: {} windows per lamp, camera at {:.2}-{:.2} m, tones +-{} / +-{}, seed {}",
            args.samples, height[0], height[1], frequency_tolerance, duty_tolerance, args.seed
        ));
        samples.extend(s);
        stats = st;
    }
    for dir in &args.recording {
        let before = samples.len();
        let frames = recording_samples(
            dir,
            &map,
            &camera,
            &args.files.read_limits(&camera),
            &mut samples,
            &mut stats,
        )?;
        sources.push(format!(
            "recording {}: {frames} frames, {} regions",
            dir.display(),
            samples.len() - before
        ));
    }
    let sampled = start.elapsed().as_secs_f64();
    let fit = FitConfig {
        trees: args.trees,
        seed: args.seed,
        settings: ModelSettings {
            frequency_tolerance: frequency_tolerance.max(1e-4),
            duty_tolerance: duty_tolerance.max(1e-3),
            min_votes: args.min_votes,
            ..ModelSettings::default()
        },
        ..FitConfig::default()
    };
    eprintln!("vlp train: fitting {} trees to {} regions...", fit.trees, samples.len());
    let model = pool.install(|| TrainedModel::fit(&map, &camera, &samples, &fit, sources))?;
    let json = model.to_json()?;
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.output, &json).with_context(|| format!("cannot write {}", args.output.display()))?;
    let t = &model.training;
    let pct = |a: usize, b: usize| if b == 0 { 0.0 } else { 100.0 * a as f64 / b as f64 };
    let mut out = String::new();
    writeln!(
        out,
        "model: {} ({:.1} MB)",
        args.output.display(),
        json.len() as f64 / 1e6
    )?;
    writeln!(
        out,
        "samples: {} regions ({} lamp regions, {} not lamps, {} left out near cut lamps) from {} windows ({} with nothing detected)",
        samples.len(),
        stats.lamp_regions,
        stats.other_regions,
        stats.left_out,
        stats.windows,
        stats.failed_windows
    )?;
    writeln!(
        out,
        "held out: {} regions; lamps identified {} / {} ({:.2} %); wrong {} ({:.3} % of the held-out regions)",
        t.held_out,
        t.held_out_identified,
        t.held_out_lamps,
        pct(t.held_out_identified, t.held_out_lamps),
        t.held_out_wrong,
        pct(t.held_out_wrong, t.held_out)
    )?;
    writeln!(
        out,
        "time: {:.1} s (samples {:.1} s, fitting {:.1} s, {} thread(s))",
        start.elapsed().as_secs_f64(),
        sampled,
        t.fit_seconds,
        pool.current_num_threads()
    )?;
    crate::emit(&out)
}
