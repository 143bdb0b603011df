//! `vlp locate`: one JSON line per image with the camera's pose (contract §4),
//! from image files or from a ROS 2 bag's image topic.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use vlp_core::record::FrameRecord;
use vlp_pipeline::{Locator, LocatorConfig, Method};

use vlp_app::source::Load;

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum Format {
    /// One JSON object per line.
    Jsonl,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub enum MethodArg {
    /// All recognised lamps by least squares, with a covariance and a consistency test (the default).
    LeastSquares,
    /// The seed's double-LED algorithm on the widest pair.
    Pair,
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    files: crate::inputs::MapCamera,
    /// Image files (PNG, JPEG, TIFF, PGM; 8 or 16 bit).
    #[arg(required_unless_present = "bag", conflicts_with = "bag")]
    images: Vec<PathBuf>,
    /// Read the images from a ROS 2 bag (MCAP) instead: the messages of `--topic`, in file order.
    #[arg(long, value_name = "BAG.mcap", requires = "topic")]
    bag: Option<PathBuf>,
    /// The bag's image topic (sensor_msgs/Image or CompressedImage).
    #[arg(long, value_name = "NAME", requires = "bag")]
    topic: Option<String>,
    /// Height of the camera's optical centre above the floor, metres (estimated from the lamps when not given).
    #[arg(long, value_name = "Z")]
    height: Option<f64>,
    /// Output format.
    #[arg(long, value_enum, default_value = "jsonl")]
    format: Format,
    /// Positioning method.
    #[arg(long, value_enum, default_value = "least-squares")]
    method: MethodArg,
    #[command(flatten)]
    uncertainty: crate::inputs::Uncertainty,
    /// A trained LED-ID model (from `vlp train`) instead of the proximity recogniser.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
    /// Print each frame's outcome on stderr.
    #[arg(short, long)]
    verbose: bool,
    /// Locate with a map whose lamps seen together have overlapping tolerance bands (a commissioning error, refused by default), with a warning for each pair.
    #[arg(long)]
    allow_overlapping_bands: bool,
}

pub fn run(args: &Args) -> Result<()> {
    let (map, camera) = args.files.load()?;
    if let Some(h) = args.height
        && !h.is_finite()
    {
        bail!("--height {h}: not a number");
    }
    let mut cfg = LocatorConfig::new(&camera, &map);
    cfg.height = args.height;
    args.uncertainty.apply(&mut cfg)?;
    cfg.method = match args.method {
        MethodArg::LeastSquares => Method::LeastSquares,
        MethodArg::Pair => Method::Pair,
    };
    for warning in vlp_app::setup::check_bands(&map, &camera, args.height, args.allow_overlapping_bands)? {
        eprintln!("vlp locate: warning: {warning}");
    }
    let limits = args.files.read_limits(&camera);
    let locator = crate::inputs::locator(map, &camera, cfg, args.model.as_deref())?;
    let Format::Jsonl = args.format;

    let workers = vlp_app::stream::workers(args.jobs);
    let start = Instant::now();
    let mut out = std::io::stdout().lock();
    let (mut located, mut total) = (0usize, 0usize);
    vlp_app::stream::ordered(
        sources(args)?,
        workers,
        // Four frames a worker: files decode at uneven speeds, and a
        // worker never waits for the slowest frame in flight.
        4 * workers,
        || locator.clone(),
        |locator, image: &String, src| locate_one(locator, image, src, &limits),
        |image, result| -> Result<()> {
            total += 1;
            let (line, error) = result.unwrap_or_else(|why| {
                (
                    FrameRecord::failed(image.as_str(), why.as_str()).to_json_line(),
                    Some(format!("{image}: {why}")),
                )
            });
            // One line at a time, so that a reader sees each frame as it is done.
            writeln!(out, "{line}")
                .and_then(|()| out.flush())
                .context("cannot write to stdout")?;
            match error {
                None => located += 1,
                Some(e) if args.verbose => eprintln!("vlp locate: {e}"),
                Some(_) => {}
            }
            Ok(())
        },
    )?;
    eprintln!(
        "vlp locate: located {located} of {total} frame(s) in {:.2} s",
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The images, each with its name in the output.
fn sources(args: &Args) -> Result<Box<dyn Iterator<Item = (String, Load)> + '_>> {
    let (Some(bag), Some(topic)) = (&args.bag, &args.topic) else {
        return Ok(Box::new(
            args.images
                .iter()
                .map(|path| (path.to_string_lossy().into_owned(), Load::File(path.clone()))),
        ));
    };
    Ok(Box::new(vlp_app::source::bag_frames(bag, topic)?))
}

/// The JSON line of one image, and its error (if any) for diagnostics.
fn locate_one(locator: &mut Locator, image: &str, src: Load, limits: &vlp_io::ReadLimits) -> (String, Option<String>) {
    let stamp = src.stamp_s();
    let outcome = src.frame_with(limits).map_err(|e| e.to_string()).and_then(|frame| {
        let located = locator.locate(&frame).map_err(|e| e.to_string());
        // The next file this worker decodes fills this frame's buffer.
        vlp_io::recycle(frame);
        located
    });
    let mut line = match &outcome {
        Ok(loc) => {
            let mut line = loc.record(image);
            line.hazards = loc.hazards(locator.map(), [loc.pose.position.x, loc.pose.position.y]);
            line
        }
        Err(error) => FrameRecord::failed(image, error.as_str()),
    };
    line.t_s = stamp;
    match outcome {
        Ok(_) => (line.to_json_line(), None),
        Err(error) => (line.to_json_line(), Some(format!("{image}: {error}"))),
    }
}
