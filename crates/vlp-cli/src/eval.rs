//! `vlp eval`: scores positioning results against a scenario's truth, with
//! a report and the seed's plots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use vlp_app::evaluation::ScenarioFiles;
use vlp_eval::write_report;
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

pub fn run(args: &Args) -> Result<()> {
    let sc = ScenarioFiles::load(&args.scenario)?;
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
        scores.push(sc.score(&label, &results).with_context(|| file.display().to_string())?);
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
            let results = sc.locate_all(locator, &limits, &pool);
            eprintln!(
                "vlp eval: {label}: ran the pipeline on {} frame(s) in {:.1} s ({} thread(s)); times include reading the image",
                results.len(),
                start.elapsed().as_secs_f64(),
                pool.current_num_threads()
            );
            scores.push(sc.score(label, &results)?);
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
