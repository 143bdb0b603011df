//! `vlp eval`: scores positioning results against a scenario's truth, with
//! a report and the seed's plots.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use vlp_core::record::FrameRecord;
use vlp_core::{CameraInfo, FrameTruth};
use vlp_eval::{LocatedFrame, write_report};
use vlp_pipeline::LocatorConfig;

#[derive(clap::Args)]
pub struct Args {
    /// A scenario folder (with truth.jsonl, map.toml, camera.yaml) or its truth.jsonl.
    scenario: PathBuf,
    /// `vlp locate` output to score, `FILE` or `LABEL=FILE` (repeatable: the plots compare them).
    /// Without it, the pipeline is run on the scenario's images and timed.
    #[arg(long, value_name = "[LABEL=]FILE")]
    located: Vec<String>,
    /// The camera file to locate with when running the pipeline (default: the scenario's).
    #[arg(long)]
    camera: Option<PathBuf>,
    /// The lamp map to locate with when running the pipeline (default: the scenario's).
    #[arg(long)]
    map: Option<PathBuf>,
    /// A trained LED-ID model (from `vlp train`): the pipeline is run with the proximity recogniser and with the model, and both are scored.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Where to write report.md, report.json and the plots (default: SCENARIO/eval).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Worker threads when running the pipeline (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
}

/// Where a scenario's files are.
pub struct ScenarioFiles {
    pub dir: PathBuf,
    pub truth: Vec<FrameTruth>,
    pub frame_size: Option<(u32, u32)>,
    /// Each lamp's true tone, from the folder's `scenario.toml` (empty
    /// without one).
    pub true_tones: HashMap<u16, (f64, f64)>,
}

pub fn load_truth(path: &Path) -> Result<ScenarioFiles> {
    let (dir, truth_path) = if path.is_dir() {
        (path.to_path_buf(), path.join("truth.jsonl"))
    } else {
        (
            path.parent().unwrap_or(Path::new(".")).to_path_buf(),
            path.to_path_buf(),
        )
    };
    let text = std::fs::read_to_string(&truth_path).with_context(|| format!("cannot read {}", truth_path.display()))?;
    let truth = FrameTruth::parse_jsonl(&text, &truth_path)?;
    if truth.is_empty() {
        bail!("{}: no frames", truth_path.display());
    }
    let frame_size = CameraInfo::load(dir.join("camera.yaml"))
        .ok()
        .map(|c| (c.width, c.height));
    // The real tones are the simulator's to know: the scenario that made
    // the folder regenerates them.
    let true_tones = vlp_sim::ScenarioSpec::load(dir.join("scenario.toml"))
        .and_then(|spec| spec.resolve())
        .map(|s| {
            s.spec
                .map
                .lamps()
                .iter()
                .zip(&s.true_tones)
                .map(|(l, &t)| (l.id, t))
                .collect()
        })
        .unwrap_or_default();
    Ok(ScenarioFiles {
        dir,
        truth,
        frame_size,
        true_tones,
    })
}

pub fn run(args: &Args) -> Result<()> {
    let sc = load_truth(&args.scenario)?;
    let mut scores = Vec::new();
    for spec in &args.located {
        let (label, file) = match spec.split_once('=') {
            Some((l, f)) if !l.is_empty() => (l.to_owned(), PathBuf::from(f)),
            _ => (
                Path::new(spec)
                    .file_stem()
                    .map_or(spec.clone(), |s| s.to_string_lossy().into_owned()),
                PathBuf::from(spec),
            ),
        };
        let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
        let results = vlp_eval::parse_results(&text, &file)?;
        let mut score =
            vlp_eval::score(&label, &sc.truth, &results, sc.frame_size).with_context(|| file.display().to_string())?;
        score.readings = vlp_eval::lamp_readings(&sc.truth, &results, &sc.true_tones);
        scores.push(score);
    }
    if args.located.is_empty() {
        let map_path = args.map.clone().unwrap_or_else(|| sc.dir.join("map.toml"));
        let camera_path = args.camera.clone().unwrap_or_else(|| sc.dir.join("camera.yaml"));
        let files = crate::inputs::MapCamera {
            map: map_path,
            camera: camera_path.clone(),
            max_file_mib: 256,
        };
        let (map, camera) = files.load()?;
        let limits = files.read_limits(&camera);
        let cfg = LocatorConfig::new(&camera, &map);
        let label = camera_path
            .file_stem()
            .map_or("vlp locate".into(), |s| s.to_string_lossy().into_owned());
        let mut locators = Vec::new();
        let locator = |model| crate::inputs::locator(map.clone(), &camera, cfg, model);
        match args.model.as_deref() {
            Some(path) => {
                // The trained one first: a model that does not fit the map or camera is refused before any work.
                let trained = locator(Some(path))?;
                locators.push(("proximity".to_owned(), locator(None)?));
                locators.push(("trained".to_owned(), trained));
            }
            None => locators.push((label, locator(None)?)),
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs.unwrap_or(0))
            .build()
            .context("cannot start worker threads")?;
        for (label, locator) in &locators {
            let start = Instant::now();
            let results: Vec<LocatedFrame> = pool.install(|| {
                sc.truth
                    .par_iter()
                    .map_init(
                        || locator.clone(),
                        |loc, t| {
                            let path = sc.dir.join(&t.image);
                            let t0 = Instant::now();
                            let outcome = vlp_io::read_frame_with(&path, &limits)
                                .map_err(|e| e.to_string())
                                .and_then(|f| loc.locate(&f).map_err(|e| e.to_string()));
                            let mut record = match outcome {
                                Ok(l) => l.record(t.image.as_str()),
                                Err(e) => FrameRecord::failed(t.image.as_str(), e),
                            };
                            record.time_s = Some(t0.elapsed().as_secs_f64());
                            LocatedFrame::from(record)
                        },
                    )
                    .collect()
            });
            eprintln!(
                "vlp eval: {label}: ran the pipeline on {} frame(s) in {:.1} s ({} thread(s)); times include reading the image",
                results.len(),
                start.elapsed().as_secs_f64(),
                pool.current_num_threads()
            );
            let mut score = vlp_eval::score(label, &sc.truth, &results, sc.frame_size)?;
            score.readings = vlp_eval::lamp_readings(&sc.truth, &results, &sc.true_tones);
            scores.push(score);
        }
    } else if args.model.is_some() {
        bail!("--model is for running the pipeline; with --located the results are scored as they are");
    }
    let out = args.output.clone().unwrap_or_else(|| sc.dir.join("eval"));
    let title = sc
        .dir
        .file_name()
        .map_or("vlp eval".into(), |n| n.to_string_lossy().into_owned());
    let md = write_report(&out, &title, &scores)?;
    crate::emit(&md)?;
    eprintln!(
        "vlp eval: wrote report.md, report.json, error-cdf.png, error-histogram.png, positions.png and confusion-*.png to {}",
        out.display()
    );
    Ok(())
}
