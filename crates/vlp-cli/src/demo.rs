//! `vlp demo`: the seed's experiment end to end on the built-in platform
//! (`vlp_app::demo`), with a progress bar; the report, the plots and the
//! corrected camera files are written to the output folder.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use vlp_app::demo::Plan;

#[derive(clap::Args)]
pub struct Args {
    /// Where to write the report, the plots and the corrected camera files.
    #[arg(short, long, default_value = "vlp-demo")]
    output: PathBuf,
    /// Another plant and other recordings: the seed of the installation's
    /// errors, the headings, the lamps' phases and the noise (default: the
    /// built-in scenarios' own).
    #[arg(long)]
    seed: Option<u64>,
    /// Frames (headings) at each of the 36 grid points (the seed: 12).
    #[arg(long, value_name = "N", default_value_t = 12, value_parser = clap::value_parser!(u32).range(1..=1000))]
    headings: u32,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
}

pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("cannot start worker threads")?;
    let plan = Plan::new(args.seed, args.headings)?;
    eprintln!("vlp demo: {}", plan.summary(pool.current_num_threads()));
    let outcome = plan.run(&pool, &crate::Bar::default())?;
    let out = &args.output;
    outcome.write(out)?;
    let mut t = outcome.table();
    t.push_str(&format!(
        "\nWrote {}: report.md, report.json, error-cdf.png, error-histogram.png, positions.png (every set-up), \
         calibrated/ (the calibrated ones), map.toml, map-surveyed.toml, map-drive.toml and the camera files camera.yaml, \
         rotation.yaml, dispersion.yaml, joint.yaml. {:.1} s in all.\n",
        out.display(),
        start.elapsed().as_secs_f64()
    ));
    crate::emit(&t)?;
    Ok(())
}
