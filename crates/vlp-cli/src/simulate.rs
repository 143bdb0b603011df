//! `vlp simulate`: writes a scenario folder.
//!
//! `DIR/map.toml` and `DIR/camera.yaml` are the nominal files a user would
//! have; `DIR/images/` the frames; `DIR/truth.jsonl` one line per frame;
//! `DIR/scenario.toml` everything needed to regenerate the folder.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use vlp_sim::{BUILTINS, Installation, ScenarioSpec, builtin};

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
    /// A lamp that fails while the recording runs (repeatable): ID:dead@T, ID:dim=FACTOR@T (or FACTOR/OVER, falling over OVER seconds), ID:drift=PER_S@T (its frequency's relative change per second); T in seconds of the recording.
    #[arg(long, value_name = "FAULT")]
    fault: Vec<vlp_sim::FaultArg>,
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
    for f in &args.fault {
        if spec.map.get(f.id).is_none() {
            bail!("--fault: no lamp {} in the scenario's map", f.id);
        }
        match spec.installation.lamps.iter_mut().find(|l| l.id == f.id) {
            Some(l) => l.fault = Some(f.fault),
            None => spec.installation.lamps.push(vlp_sim::LampInstallation {
                id: f.id,
                profile: None,
                frequency_offset: None,
                duty_offset: None,
                fault: Some(f.fault),
            }),
        }
    }
    Ok(spec)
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
    let n = scenario.frames.len();
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    vlp_app::simulate::write(&scenario, out, jobs, &crate::Bar::default())?;
    eprintln!(
        "vlp simulate: {} frames of `{}` written to {} in {:.1} s",
        n,
        scenario.spec.name,
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
