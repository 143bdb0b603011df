//! `vlp demo`: the seed's experiment end to end on the built-in platform.
//!
//! Simulates the calibration recordings (a robot turning on the spot at the
//! platform centre; frames at the centre at random headings) and the
//! 432-frame grid with the realistic installation (a principal point 20 px
//! off, a 0.28 degree mount tilt, lamps a few millimetres from the map,
//! noise and radiation hits), calibrates by the rotation, dispersion and
//! joint methods, locates every grid frame with the uncalibrated and the
//! three corrected cameras, and prints the seed's table beside ours. Frames
//! stay in memory (rendered, then located, then dropped); the report, the
//! plots and the corrected camera files are written to the output folder.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use rayon::prelude::*;
use vlp_calib::{DispersionConfig, FrameLamps, JointConfig, Recording, RotationConfig, Station};
use vlp_core::{CameraInfo, Frame, FrameTruth, Gray16, LampMap};
use vlp_eval::{LocatedFrame, Score};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{Renderer, Scenario, ScenarioSpec, builtin};
use vlp_vision::{DetectError, Detections};

use vlp_app::calibration::frame_lamps;
use vlp_core::record::FrameRecord;
use vlp_eval::write_report;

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

/// The seed's figures (its §V-B, 432 measurements), centimetres: mean, p90, max.
const SEED_ROTATION_CM: [f64; 3] = [1.54, 2.14, 2.64];
const SEED_DISPERSION_CM: [f64; 3] = [0.82, 1.417, 1.93];

fn scenario(name: &str, seed: Option<u64>, headings: u32) -> Result<Scenario> {
    let mut spec: ScenarioSpec = builtin(name).ok_or_else(|| anyhow!("no built-in scenario {name}"))?;
    if let vlp_sim::Trajectory::Grid { frames_per_point, .. } = &mut spec.trajectory {
        *frames_per_point = headings;
    }
    if let Some(s) = seed {
        // One plant: one installation seed for all recordings.
        spec.installation.seed = Some(s);
        spec.seed = s.wrapping_mul(3).wrapping_add(spec.seed);
    }
    Ok(spec.resolve()?)
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let b = ProgressBar::new(len as u64).with_style(
        ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len} frames, {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    b.set_message(what.to_owned());
    b
}

/// A rendered frame as the camera delivers it (8 or 16 bit).
fn deliver(img: &Gray16, eight_bit: bool) -> Frame {
    if eight_bit {
        Frame::Gray8(img.to_gray8_saturating())
    } else {
        Frame::Gray16(img.clone())
    }
}

/// Renders a recording and returns each frame's recognised lamps.
fn observe_recording(sc: &Scenario, locator: &Locator, pool: &rayon::ThreadPool) -> Result<Vec<FrameLamps>> {
    let renderer = Renderer::new(sc.renderer.clone())?;
    let eight_bit = sc.spec.sensor.bit_depth == 8;
    let b = bar(sc.frames.len(), &format!("recording {}", sc.spec.name));
    let out: Result<Vec<FrameLamps>> = pool.install(|| {
        sc.frames
            .par_iter()
            .map_init(
                || (renderer.clone_for_worker(), Gray16::new(0, 0), locator.clone()),
                |(r, img, loc), f| {
                    r.render_into(f, img)?;
                    let frame = deliver(img, eight_bit);
                    let name = format!("{}/f{:04}", sc.spec.name, f.index);
                    let lamps = match loc.observe(&frame) {
                        Ok(seen) => frame_lamps(name, &seen),
                        Err(_) => FrameLamps {
                            image: name,
                            points: vec![],
                        },
                    };
                    b.inc(1);
                    Ok(lamps)
                },
            )
            .collect()
    });
    b.finish_and_clear();
    out
}

fn cm(s: &Score) -> [f64; 3] {
    s.error_mm
        .map_or([f64::NAN; 3], |e| [e.mean / 10.0, e.p90 / 10.0, e.max / 10.0])
}

pub fn run(args: &Args) -> Result<()> {
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs.unwrap_or(0))
        .build()
        .context("cannot start worker threads")?;
    let rotation_sc = scenario("paper-rotation", args.seed, args.headings)?;
    let dispersion_sc = scenario("paper-dispersion", args.seed, args.headings)?;
    let grid = scenario("paper-grid", args.seed, args.headings)?;
    let map: LampMap = grid.spec.map.clone();
    let nominal: CameraInfo = grid.camera.clone();
    eprintln!(
        "vlp demo: the seed's platform, simulated: {} lamps, a {}x{} rolling-shutter camera; \
         installation errors the files do not know: principal point ({:+.1}, {:+.1}) px, mount tilt ({:.3}, {:.3}) deg, \
         focal length {:+.1} %, lamps {:.0} mm (sigma) from the map; {} threads",
        map.lamps().len(),
        nominal.width,
        nominal.height,
        grid.spec.installation.principal_point_offset_px[0],
        grid.spec.installation.principal_point_offset_px[1],
        grid.spec.installation.mount_rotation[0].to_degrees(),
        grid.spec.installation.mount_rotation[1].to_degrees(),
        100.0 * grid.spec.installation.focal_length_error,
        grid.spec.installation.lamp_position_sigma * 1e3,
        pool.current_num_threads()
    );

    // 1. The calibration recordings.
    let observer = Locator::new(map.clone(), &nominal, LocatorConfig::new(&nominal, &map))?;
    let turning = observe_recording(&rotation_sc, &observer, &pool)?;
    let at_centre = observe_recording(&dispersion_sc, &observer, &pool)?;
    let vlp_sim::Trajectory::Dispersion { at, .. } = dispersion_sc.spec.trajectory else {
        return Err(anyhow!("paper-dispersion is not a dispersion recording"));
    };

    // 2. The three calibrations.
    let rotation =
        vlp_calib::rotation(&nominal, &turning, RotationConfig::default()).context("rotation calibration")?;
    let dispersion = vlp_calib::dispersion(&nominal, &map, &at_centre, DispersionConfig::at(at))
        .context("dispersion calibration")?;
    let recordings = [
        Recording {
            station: Station::Turning,
            frames: turning,
        },
        Recording {
            station: Station::Known(at),
            frames: at_centre,
        },
    ];
    let joint = vlp_calib::joint(&nominal, &map, &recordings, JointConfig::default()).context("joint calibration")?;
    let surveyed = joint.corrected_map(&map).context("the joint method's lamp survey")?;
    let cameras = [
        ("uncalibrated", nominal.clone(), map.clone()),
        ("rotation", rotation.camera.clone(), map.clone()),
        ("dispersion", dispersion.camera.clone(), map.clone()),
        ("joint", joint.camera.clone(), map.clone()),
        ("joint + survey", joint.camera.clone(), surveyed.clone()),
    ];

    // 3. The grid, located with each camera.
    let locators: Vec<Locator> = cameras
        .iter()
        .map(|(_, cam, m)| Locator::new(m.clone(), cam, LocatorConfig::new(cam, m)))
        .collect::<Result<_, _>>()?;
    // Set-ups with the same camera share one detection: `firsts` holds the
    // first set-up of each camera, `group[k]` the camera of set-up k.
    let mut firsts: Vec<usize> = Vec::new();
    let group: Vec<usize> = cameras
        .iter()
        .enumerate()
        .map(|(k, (_, cam, _))| {
            firsts.iter().position(|&j| cameras[j].1 == *cam).unwrap_or_else(|| {
                firsts.push(k);
                firsts.len() - 1
            })
        })
        .collect();
    let renderer = Renderer::new(grid.renderer.clone())?;
    let eight_bit = grid.spec.sensor.bit_depth == 8;
    let b = bar(grid.frames.len(), &format!("grid, {} set-ups", cameras.len()));
    type Row = (FrameTruth, Vec<LocatedFrame>);
    let rows: Result<Vec<Row>> = pool.install(|| {
        grid.frames
            .par_iter()
            .map_init(
                || (renderer.clone_for_worker(), Gray16::new(0, 0), locators.clone()),
                |(r, img, locs), f| {
                    let leds = r.render_into(f, img)?;
                    let frame = deliver(img, eight_bit);
                    let image = format!("images/f{:04}.png", f.index);
                    let detections: Vec<(Result<Detections, DetectError>, Duration)> = firsts
                        .iter()
                        .map(|&k| {
                            let t0 = Instant::now();
                            let det = locs[k].detect(&frame);
                            (det, t0.elapsed())
                        })
                        .collect();
                    let located: Vec<LocatedFrame> = locs
                        .iter_mut()
                        .zip(&group)
                        .map(|(loc, &g)| {
                            let (det, detect_time) = &detections[g];
                            let t1 = Instant::now();
                            let outcome = match det {
                                Ok(d) => loc.locate_detections(d, *detect_time),
                                Err(e) => Err(e.clone().into()),
                            };
                            let time = *detect_time + t1.elapsed();
                            let mut record = match outcome {
                                Ok(l) => l.record(image.as_str()),
                                Err(e) => FrameRecord::failed(image.as_str(), e.to_string()),
                            };
                            record.time_s = Some(time.as_secs_f64());
                            LocatedFrame::from(record)
                        })
                        .collect();
                    b.inc(1);
                    let truth = f.truth(image, leds);
                    Ok((truth, located))
                },
            )
            .collect()
    });
    b.finish_and_clear();
    let rows = rows?;
    let truth: Vec<FrameTruth> = rows.iter().map(|(t, _)| t.clone()).collect();
    let size = Some((nominal.width, nominal.height));
    let scores: Vec<Score> = cameras
        .iter()
        .enumerate()
        .map(|(k, (label, _, _))| {
            let results: Vec<LocatedFrame> = rows.iter().map(|(_, l)| l[k].clone()).collect();
            vlp_eval::score(label, &truth, &results, size)
        })
        .collect::<Result<_, _>>()?;

    // 4. The report.
    let out = &args.output;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    map.save(out.join("map.toml"))?;
    for (label, cam, _) in &cameras[..4] {
        let name = if *label == "uncalibrated" { "camera" } else { label };
        cam.save(out.join(format!("{name}.yaml")))?;
    }
    surveyed.save(out.join("map-surveyed.toml"))?;
    write_report(out, "vlp demo: the seed's platform", &scores)?;
    let calibrated: Vec<Score> = scores[1..].to_vec();
    let dir = out.join("calibrated");
    write_report(&dir, "vlp demo, calibrated cameras", &calibrated)?;

    let vertical = grid.vertical_shift_px().unwrap_or(Vector2::new(f64::NAN, f64::NAN));
    let mut t = String::new();
    let _ = writeln!(
        t,
        "\nThe seed's experiment (its section V-B: 36 points x 12 headings), simulated with {} heading(s) a point:\n",
        args.headings
    );
    let _ = writeln!(
        t,
        "| method         | seed: mean / p90 / max (cm) | vlp: mean / p90 / max (cm) | located   | lamps identified |"
    );
    let _ = writeln!(
        t,
        "| -------------- | --------------------------- | -------------------------- | --------- | ---------------- |"
    );
    let seed_figures = [None, Some(SEED_ROTATION_CM), Some(SEED_DISPERSION_CM), None, None];
    for (sc, seed) in scores.iter().zip(seed_figures) {
        let ours = cm(sc);
        let seed = seed.map_or("-".to_string(), |s| format!("{:.2} / {:.3} / {:.2}", s[0], s[1], s[2]));
        let _ = writeln!(
            t,
            "| {:<14} | {:<27} | {:<26} | {:>3} / {:<3} | {:>5} / {:<5}    |",
            sc.label,
            seed,
            format!("{:.3} / {:.3} / {:.3}", ours[0], ours[1], ours[2]),
            sc.located,
            sc.frames,
            sc.identified,
            sc.whole_lamps
        );
    }
    let _ = writeln!(
        t,
        "\nWhat each calibration found (pixels; the simulated camera's vertical is seen at ({:+.2}, {:+.2}) px from the nominal principal point):",
        vertical.x, vertical.y
    );
    let _ = writeln!(
        t,
        "- rotation:   principal point moved by ({:+.2}, {:+.2}); it sees the robot's turning axis, which is {:.1} mm from the lens",
        rotation.shift_px.x,
        rotation.shift_px.y,
        lever_mm(&rotation_sc)
    );
    let _ = writeln!(
        t,
        "- dispersion: principal point moved by ({:+.2}, {:+.2}) +- {:.2}",
        dispersion.shift_px.x, dispersion.shift_px.y, dispersion.sigma_px
    );
    let est = |name: &str| joint.estimates.iter().find(|e| e.name == name);
    let tilt = match (est("mount tilt rx"), est("mount tilt ry")) {
        (Some(a), Some(b)) if a.determined => format!(
            "mount tilt ({:.3}, {:.3}) +- {:.3} deg (simulated ({:.3}, {:.3}))",
            a.value.to_degrees(),
            b.value.to_degrees(),
            a.sigma.max(b.sigma).to_degrees(),
            grid.spec.installation.mount_rotation[0].to_degrees(),
            grid.spec.installation.mount_rotation[1].to_degrees()
        ),
        _ => "mount tilt not determined".into(),
    };
    let _ = writeln!(
        t,
        "- joint:      principal point moved by ({:+.2}, {:+.2}) (simulated ({:+.2}, {:+.2})), {tilt}; vertical seen at ({:+.2}, {:+.2})",
        joint.shift_px.x,
        joint.shift_px.y,
        grid.spec.installation.principal_point_offset_px[0],
        grid.spec.installation.principal_point_offset_px[1],
        joint.vertical_shift_px.x,
        joint.vertical_shift_px.y
    );
    let corrections: Vec<String> = joint
        .lamp_corrections
        .iter()
        .map(|(id, d, _)| format!("lamp {id} ({:+.1}, {:+.1}) mm", d[0] * 1e3, d[1] * 1e3))
        .collect();
    let _ = writeln!(
        t,
        "- joint + survey: the joint camera with the map's lamps moved where the recordings put them: {}",
        corrections.join(", ")
    );
    let _ = writeln!(
        t,
        "\nWrote {}: report.md, report.json, error-cdf.png, error-histogram.png, positions.png (every set-up), \
         calibrated/ (the calibrated ones), map.toml, map-surveyed.toml and the camera files camera.yaml, \
         rotation.yaml, dispersion.yaml, joint.yaml. {:.1} s in all.",
        out.display(),
        start.elapsed().as_secs_f64()
    );
    crate::emit(&t)?;
    Ok(())
}

fn lever_mm(sc: &Scenario) -> f64 {
    match sc.spec.trajectory {
        vlp_sim::Trajectory::Rotation { lever_arm, .. } => lever_arm[0].hypot(lever_arm[1]) * 1e3,
        _ => 0.0,
    }
}
