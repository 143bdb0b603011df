//! `vlp simulate`: writes a scenario folder.
//!
//! `DIR/map.toml` and `DIR/camera.yaml` are the nominal files a user would
//! have; `DIR/images/` the frames; `DIR/truth.jsonl` one line per frame;
//! `DIR/scenario.toml` everything needed to regenerate the folder.

use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use vlp_core::{FrameTruth, Gray16};
use vlp_sim::{BUILTINS, Installation, Renderer, ScenarioSpec, builtin};

#[derive(clap::Args)]
pub struct Args {
    /// A built-in scenario (see --list) or a scenario TOML file.
    scenario: Option<String>,
    /// Output folder (created; files in it are overwritten).
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Seed of every random choice (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Turn off the random sensor effects: shot and read noise, hot pixels, radiation.
    #[arg(long)]
    no_noise: bool,
    /// A perfect installation: no principal-point offset, tilt, focal, lamp position or tone error (the lamps keep their profiles).
    #[arg(long)]
    ideal: bool,
    /// Ideal lamps: every lamp flat and the lens in focus (to compare a plant of real lamps with).
    #[arg(long)]
    flat_lamps: bool,
    /// Multiply the radiation rates (specks and streaks per frame).
    #[arg(long, value_name = "FACTOR")]
    radiation_scale: Option<f64>,
    /// Write 16-bit PNGs instead of 8-bit.
    #[arg(long)]
    sixteen_bit: bool,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
    /// List the built-in scenarios and exit.
    #[arg(long)]
    list: bool,
    /// Print the scenario as TOML (after the options above) and exit: a
    /// starting point for a scenario of your own.
    #[arg(long)]
    print: bool,
}

fn load_spec(args: &Args) -> Result<ScenarioSpec> {
    let Some(name) = &args.scenario else {
        bail!(
            "no scenario given: name a built-in ({}) or a scenario TOML file",
            builtin_names()
        );
    };
    let mut spec = match builtin(name) {
        Some(spec) => spec,
        None => {
            let path = Path::new(name);
            if !path.exists() {
                bail!(
                    "`{name}` is neither a built-in scenario ({}) nor a file",
                    builtin_names()
                );
            }
            ScenarioSpec::load(path)?
        }
    };
    if let Some(seed) = args.seed {
        spec.seed = seed;
    }
    if args.no_noise {
        spec.sensor = spec.sensor.without_noise();
    }
    if args.ideal {
        spec.installation = Installation {
            lamp_profile: spec.installation.lamp_profile,
            lamps: spec
                .installation
                .lamps
                .iter()
                .map(|l| vlp_sim::LampInstallation {
                    frequency_offset: None,
                    duty_offset: None,
                    ..l.clone()
                })
                .collect(),
            ..Installation::default()
        };
    }
    if args.flat_lamps {
        spec.installation.lamp_profile = vlp_sim::RadianceProfile::Flat;
        for l in &mut spec.installation.lamps {
            l.profile = None;
        }
        spec.sensor.defocus_px = 0.0;
    }
    if let Some(k) = args.radiation_scale {
        if !(k.is_finite() && k >= 0.0) {
            bail!("--radiation-scale: {k} must be a finite number >= 0");
        }
        spec.sensor.speck_rate *= k;
        spec.sensor.streak_rate *= k;
    }
    if args.sixteen_bit {
        spec.sensor.bit_depth = 16;
    }
    Ok(spec)
}

/// Makes `out` ready: a new or empty folder, or an earlier scenario folder
/// whose frames are removed (so that no stale frame outlives its truth).
/// Anything else is refused rather than written into.
fn prepare_output(out: &Path) -> Result<()> {
    if !out.exists() {
        return Ok(());
    }
    if !out.is_dir() {
        bail!("{} exists and is not a folder", out.display());
    }
    let mut entries = fs::read_dir(out).with_context(|| format!("cannot read {}", out.display()))?;
    if entries.next().is_none() {
        return Ok(());
    }
    if !out.join("scenario.toml").is_file() {
        bail!(
            "{} is not empty and is not a vlp scenario folder (no scenario.toml): refusing to write into it",
            out.display()
        );
    }
    let images = out.join("images");
    if images.is_dir() {
        for e in fs::read_dir(&images).with_context(|| format!("cannot read {}", images.display()))? {
            let p = e?.path();
            let ours = p.extension().is_some_and(|x| x == "png")
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with('f'));
            if ours {
                fs::remove_file(&p).with_context(|| format!("cannot remove {}", p.display()))?;
            }
        }
    }
    Ok(())
}

fn builtin_names() -> String {
    BUILTINS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

#[allow(clippy::print_stdout)]
pub fn run(args: &Args) -> Result<()> {
    if args.list {
        for (name, about) in BUILTINS {
            println!("{name:18} {about}");
        }
        return Ok(());
    }
    let spec = load_spec(args)?;
    if args.print {
        print!("{}", spec.to_toml_string());
        return Ok(());
    }
    let Some(out) = &args.output else {
        bail!("no output folder: give -o DIR");
    };
    let start = Instant::now();
    let scenario = spec.resolve()?;
    prepare_output(out)?;
    let images = out.join("images");
    fs::create_dir_all(&images).with_context(|| format!("cannot create {}", images.display()))?;
    scenario.spec.map.save(out.join("map.toml"))?;
    scenario.camera.save(out.join("camera.yaml"))?;
    let scenario_file = out.join("scenario.toml");
    fs::write(&scenario_file, scenario.spec.to_toml_string())
        .with_context(|| format!("cannot write {}", scenario_file.display()))?;

    let renderer = Renderer::new(scenario.renderer.clone())?;
    let n = scenario.frames.len();
    let digits = n.saturating_sub(1).to_string().len().max(4);
    let bar = ProgressBar::new(n as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(format!("simulating {}", scenario.spec.name));
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1))
        .clamp(1, n.max(1));
    let next = AtomicUsize::new(0);
    let truths: Mutex<Vec<FrameTruth>> = Mutex::new(Vec::with_capacity(n));
    let eight_bit = scenario.spec.sensor.bit_depth == 8;
    // Each worker owns a renderer (its buffers are reused frame to frame)
    // and takes the next frame; every frame has its own random streams, so
    // the output does not depend on the order or the number of workers.
    std::thread::scope(|s| -> Result<()> {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                let mut renderer = renderer.clone_for_worker();
                let (next, truths, bar, frames, images) = (&next, &truths, &bar, &scenario.frames, &images);
                s.spawn(move || -> Result<()> {
                    let mut img = Gray16::new(0, 0);
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(frame) = frames.get(i) else { return Ok(()) };
                        let leds = renderer.render_into(frame, &mut img)?;
                        let name = format!("f{i:0digits$}.png");
                        let path = images.join(&name);
                        let bytes = if eight_bit {
                            vlp_io::encode_png8(&img.to_gray8_saturating(), &path)?
                        } else {
                            vlp_io::encode_png16(&img, &path)?
                        };
                        vlp_io::write_file(&path, &bytes)?;
                        let truth = frame.truth(format!("images/{name}"), leds);
                        truths
                            .lock()
                            .map_err(|_| anyhow::anyhow!("a worker failed"))?
                            .push(truth);
                        bar.inc(1);
                    }
                })
            })
            .collect();
        for w in workers {
            w.join().map_err(|_| anyhow::anyhow!("a render worker panicked"))??;
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let mut truths = truths.into_inner().map_err(|_| anyhow::anyhow!("a worker failed"))?;
    truths.sort_by_key(|t| t.frame);
    let truth_path = out.join("truth.jsonl");
    let mut f = std::io::BufWriter::new(
        fs::File::create(&truth_path).with_context(|| format!("cannot create {}", truth_path.display()))?,
    );
    for t in &truths {
        writeln!(f, "{}", t.to_json_line())?;
    }
    f.flush()
        .with_context(|| format!("cannot write {}", truth_path.display()))?;
    eprintln!(
        "vlp simulate: {} frames of `{}` written to {} in {:.1} s",
        n,
        scenario.spec.name,
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
