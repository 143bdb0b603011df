//! `vlp locate`: one JSON line per image with the camera's pose (contract §4),
//! from image files or from a ROS 2 bag's image topic.

use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use vlp_pipeline::{Located, Locator, LocatorConfig, Method};

use crate::inputs::Load;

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
    /// Standard deviation of the map's lamp positions (survey error), metres.
    #[arg(long, value_name = "METRES", default_value_t = 0.003)]
    lamp_sigma: f64,
    /// Standard deviation the camera calibration leaves in each image point, pixels.
    #[arg(long, value_name = "PX", default_value_t = 0.5)]
    calibration_sigma: f64,
    /// A trained LED-ID model (from `vlp train`) instead of the proximity recogniser.
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(short, long)]
    jobs: Option<usize>,
    /// Print each frame's outcome on stderr.
    #[arg(short, long)]
    verbose: bool,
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
    cfg.lamp_position_sigma_m = args.lamp_sigma;
    cfg.calibration_sigma_px = args.calibration_sigma;
    cfg.method = match args.method {
        MethodArg::LeastSquares => Method::LeastSquares,
        MethodArg::Pair => Method::Pair,
    };
    let locator = crate::inputs::locator(map, &camera, cfg, args.model.as_deref())?;
    let Format::Jsonl = args.format;

    let workers = crate::stream::workers(args.jobs);
    let start = Instant::now();
    let mut out = std::io::stdout().lock();
    let (mut located, mut total) = (0usize, 0usize);
    crate::stream::ordered(
        sources(args)?,
        workers,
        // Four frames a worker: files decode at uneven speeds, and a
        // worker never waits for the slowest frame in flight.
        4 * workers,
        || locator.clone(),
        |locator, image: &String, src| locate_one(locator, image, src),
        |image, result| {
            total += 1;
            let (line, error) = result.unwrap_or_else(|why| {
                (
                    json!({"image": image, "ok": false, "error": why}).to_string(),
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
    Ok(Box::new(crate::inputs::bag_frames(bag, topic)?))
}

/// The JSON line of one image, and its error (if any) for diagnostics.
fn locate_one(locator: &mut Locator, image: &str, src: Load) -> (String, Option<String>) {
    let stamp = src.stamp_s();
    let outcome = src.frame().and_then(|frame| {
        let located = locator.locate(&frame).map_err(|e| e.to_string());
        // The next file this worker decodes fills this frame's buffer.
        vlp_io::recycle(frame);
        located
    });
    let mut line = match &outcome {
        Ok(loc) => {
            let mut line = success_line(image, loc);
            add_hazards(
                &mut line,
                locator.map(),
                loc,
                [loc.pose.position.x, loc.pose.position.y],
            );
            line
        }
        Err(error) => json!({"image": image, "ok": false, "error": error}),
    };
    if let Some(t) = stamp {
        line["t"] = json!(t);
    }
    match outcome {
        Ok(_) => (line.to_string(), None),
        Err(error) => (line.to_string(), Some(format!("{image}: {error}"))),
    }
}

/// Adds `hazards` to a located frame's line: each recognised lamp whose
/// map entry carries a hazard note, with its note and its horizontal
/// distance from `xy` (the reported position) to the point under it,
/// nearest first (the seed's §II-B: lamps by stairs and large equipment
/// warn the robot). Nothing is added when no recognised lamp has one.
pub(crate) fn add_hazards(line: &mut Value, map: &vlp_core::LampMap, loc: &Located, xy: [f64; 2]) {
    let mut near: Vec<(u16, &str, f64)> = loc
        .leds
        .iter()
        .filter_map(|l| map.get(l.id))
        .filter_map(|m| {
            let note = m.hazard.as_deref()?;
            Some((m.id, note, (m.position[0] - xy[0]).hypot(m.position[1] - xy[1])))
        })
        .collect();
    if near.is_empty() {
        return;
    }
    near.sort_by(|a, b| a.2.total_cmp(&b.2));
    line["hazards"] = near
        .into_iter()
        .map(|(id, note, d)| json!({"id": id, "hazard": note, "distance": d}))
        .collect();
}

pub(crate) fn success_line(image: &str, loc: &Located) -> Value {
    let p = &loc.pose;
    // The tone each lamp's stripes read: what `vlp lamps measure` and a
    // commissioning engineer look at.
    let point = |l: &vlp_pipeline::RecognisedLed| {
        json!({"id": l.id, "u": l.centre_px.x, "v": l.centre_px.y,
               "frequency": l.tone.frequency_hz, "frequency_sigma": l.tone.frequency_sigma_hz,
               "duty": l.tone.duty, "duty_sigma": l.tone.duty_sigma})
    };
    let leds: Vec<Value> = loc.leds.iter().map(point).collect();
    let cov = p.covariance_xy_yaw();
    let covariance: Vec<Vec<f64>> = (0..3).map(|i| (0..3).map(|j| cov[(i, j)]).collect()).collect();
    let mut obj = json!({
        "image": image,
        "ok": true,
        "x": p.position.x,
        "y": p.position.y,
    });
    if p.z_estimated {
        obj["z"] = json!(p.position.z);
    }
    obj["yaw"] = json!(p.yaw);
    obj["leds"] = Value::Array(leds);
    obj["covariance"] = json!(covariance);
    obj["reprojection_px"] = json!(p.reprojection_rms_px);
    if !loc.rejected.is_empty() {
        obj["rejected_leds"] = Value::Array(loc.rejected.iter().map(point).collect());
    }
    if !loc.unknown.is_empty() {
        let unknown =
            |u: &vlp_pipeline::UnknownRegion| json!({"u": u.centre_px.x, "v": u.centre_px.y, "reason": u.reason});
        obj["unknown_leds"] = Value::Array(loc.unknown.iter().map(unknown).collect());
    }
    obj
}
