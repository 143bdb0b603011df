//! The seed's experiment end to end on the built-in platform: the
//! calibration recordings simulated (a robot turning on the spot at the
//! platform centre; frames at the centre at random headings) and the
//! 432-frame grid with the realistic installation (a principal point 20 px
//! off, a 0.28 degree mount tilt, lamps a few millimetres from the map,
//! noise and radiation hits); calibrated by the rotation, dispersion and
//! joint methods; every grid frame located with the uncalibrated and the
//! three corrected cameras; the seed's table beside ours. Frames stay in
//! memory (rendered, then located, then dropped).

use std::fmt::Write as _;
use std::path::Path;
use std::time::{Duration, Instant};

use nalgebra::Vector2;
use rayon::prelude::*;
use vlp_calib::{
    DispersionCalibration, DispersionConfig, FrameLamps, JointCalibration, JointConfig, Recording, RotationCalibration,
    RotationConfig, Station,
};
use vlp_core::record::FrameRecord;
use vlp_core::{CameraInfo, Frame, FrameTruth, Gray16, LampMap};
use vlp_eval::{LocatedFrame, Score};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{Renderer, Scenario, ScenarioSpec, builtin};
use vlp_vision::{DetectError, Detections};

use crate::Progress;
use crate::calibration::frame_lamps;

/// The seed's figures (its §V-B, 432 measurements), centimetres: mean, p90, max.
const SEED_ROTATION_CM: [f64; 3] = [1.54, 2.14, 2.64];
const SEED_DISPERSION_CM: [f64; 3] = [0.82, 1.417, 1.93];

/// Why the demo could not run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A built-in scenario that is missing or not what the demo needs.
    #[error("{0}")]
    Scenario(String),
    /// A scenario, map or camera that its format refuses.
    #[error(transparent)]
    Format(#[from] vlp_core::FormatError),
    /// The renderer.
    #[error(transparent)]
    Render(#[from] vlp_sim::SimError),
    /// The locator's settings.
    #[error(transparent)]
    Locate(#[from] vlp_pipeline::LocateError),
    /// A calibration method.
    #[error("{method} calibration")]
    Calibration {
        /// Which.
        method: &'static str,
        /// Why.
        #[source]
        source: vlp_calib::CalibError,
    },
    /// The joint method's lamp survey.
    #[error("the joint method's lamp survey")]
    Survey(#[source] vlp_core::FormatError),
    /// The survey drive.
    #[error("the survey drive")]
    Drive(#[source] Box<crate::AppError>),
    /// Scoring against the truth.
    #[error(transparent)]
    Score(#[from] vlp_eval::EvalError),
    /// Writing the report, plots or files.
    #[error(transparent)]
    Report(#[from] vlp_eval::ReportError),
    /// The output folder.
    #[error("cannot create {}", dir.display())]
    Folder {
        /// The folder.
        dir: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

/// The recordings, the survey drive and the grid to simulate.
pub struct Plan {
    rotation: Scenario,
    dispersion: Scenario,
    drive: Scenario,
    grid: Scenario,
    headings: u32,
}

fn scenario(name: &str, seed: Option<u64>, headings: u32) -> Result<Scenario, DemoError> {
    let mut spec: ScenarioSpec =
        builtin(name).ok_or_else(|| DemoError::Scenario(format!("no built-in scenario {name}")))?;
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

/// A rendered frame as the camera delivers it (8 or 16 bit).
fn deliver(img: &Gray16, eight_bit: bool) -> Frame {
    if eight_bit {
        Frame::Gray8(img.to_gray8_saturating())
    } else {
        Frame::Gray16(img.clone())
    }
}

/// Renders a recording and returns each frame's recognised lamps.
fn observe_recording(
    sc: &Scenario,
    locator: &Locator,
    pool: &rayon::ThreadPool,
    progress: &dyn Progress,
) -> Result<Vec<FrameLamps>, DemoError> {
    let renderer = Renderer::new(sc.renderer.clone())?;
    let eight_bit = sc.spec.sensor.bit_depth == 8;
    progress.begin(&format!("recording {}", sc.spec.name), sc.frames.len());
    let out: Result<Vec<FrameLamps>, DemoError> = pool.install(|| {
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
                    progress.frame();
                    Ok(lamps)
                },
            )
            .collect()
    });
    progress.end();
    out
}

impl Plan {
    /// The built-in platform's recordings and grid, with `headings` frames
    /// at each grid point; `seed` gives another plant and other recordings
    /// (the installation's errors, headings, phases and noise).
    pub fn new(seed: Option<u64>, headings: u32) -> Result<Self, DemoError> {
        Ok(Self {
            rotation: scenario("paper-rotation", seed, headings)?,
            dispersion: scenario("paper-dispersion", seed, headings)?,
            drive: scenario("paper-survey", seed, headings)?,
            grid: scenario("paper-grid", seed, headings)?,
            headings,
        })
    }

    /// What is simulated, in one line.
    pub fn summary(&self, threads: usize) -> String {
        let (map, nominal, inst) = (&self.grid.spec.map, &self.grid.camera, &self.grid.spec.installation);
        format!(
            "the seed's platform, simulated: {} lamps, a {}x{} rolling-shutter camera; \
             installation errors the files do not know: principal point ({:+.1}, {:+.1}) px, mount tilt ({:.3}, {:.3}) deg, \
             focal length {:+.1} %, lamps {:.0} mm (sigma) from the map; {threads} threads",
            map.lamps().len(),
            nominal.width,
            nominal.height,
            inst.principal_point_offset_px[0],
            inst.principal_point_offset_px[1],
            inst.mount_rotation[0].to_degrees(),
            inst.mount_rotation[1].to_degrees(),
            100.0 * inst.focal_length_error,
            inst.lamp_position_sigma * 1e3,
        )
    }

    /// Renders, calibrates, locates and scores.
    pub fn run(self, pool: &rayon::ThreadPool, progress: &dyn Progress) -> Result<Outcome, DemoError> {
        let map: LampMap = self.grid.spec.map.clone();
        let nominal: CameraInfo = self.grid.camera.clone();

        // 1. The calibration recordings.
        let observer = Locator::new(map.clone(), &nominal, LocatorConfig::new(&nominal, &map))?;
        let turning = observe_recording(&self.rotation, &observer, pool, progress)?;
        let at_centre = observe_recording(&self.dispersion, &observer, pool, progress)?;
        let vlp_sim::Trajectory::Dispersion { at, .. } = self.dispersion.spec.trajectory else {
            return Err(DemoError::Scenario(
                "paper-dispersion is not a dispersion recording".into(),
            ));
        };

        // 2. The three calibrations.
        let calibration = |method| move |source| DemoError::Calibration { method, source };
        let rotation =
            vlp_calib::rotation(&nominal, &turning, RotationConfig::default()).map_err(calibration("rotation"))?;
        let dispersion = vlp_calib::dispersion(&nominal, &map, &at_centre, DispersionConfig::at(at))
            .map_err(calibration("dispersion"))?;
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
        let joint =
            vlp_calib::joint(&nominal, &map, &recordings, JointConfig::default()).map_err(calibration("joint"))?;
        let surveyed = joint.corrected_map(&map).map_err(DemoError::Survey)?;

        // 3. The survey drive, with the joint camera, refining the map the
        // joint fit corrected (its frame: no lamp is a control).
        // The joint fit measured the camera's height: it fixes the drive's
        // scale, which nothing else would but the nominal heights.
        let height = joint
            .estimates
            .iter()
            .find(|e| e.name == "camera height" && e.determined)
            .map(|e| e.value);
        let drive = survey_drive(&self.drive, &surveyed, &joint.camera, height, pool, progress)?;
        let cameras = vec![
            ("uncalibrated", nominal.clone(), map.clone()),
            ("rotation", rotation.camera.clone(), map.clone()),
            ("dispersion", dispersion.camera.clone(), map.clone()),
            ("joint", joint.camera.clone(), map.clone()),
            ("joint + survey", joint.camera.clone(), surveyed.clone()),
            ("+ survey drive", joint.camera.clone(), drive.map.clone()),
        ];
        let scores = locate_grid(&self.grid, &cameras, pool, progress)?;
        Ok(Outcome {
            plan: self,
            map,
            surveyed,
            drive,
            cameras,
            rotation,
            dispersion,
            joint,
            scores,
        })
    }
}

/// The survey drive rendered (a few frames at a time, in parallel) and
/// surveyed (in order) with `camera`; no control lamps: the nominal
/// positions fix the map's frame.
fn survey_drive(
    sc: &Scenario,
    map: &LampMap,
    camera: &CameraInfo,
    height_m: Option<f64>,
    pool: &rayon::ThreadPool,
    progress: &dyn Progress,
) -> Result<crate::survey::SurveyedDrive, DemoError> {
    let odometry = crate::odometry::OdometryTrack::new(sc.odometry.clone());
    let camera_offset_m = sc.spec.odometry.as_ref().map_or([0.0; 2], |o| o.camera_offset);
    let settings = crate::survey::DriveSettings {
        camera_offset_m,
        // The wheels' noise as `vlp track` and `vlp survey` assume it.
        odometry_sigma: {
            let o = vlp_filter::OdometryConfig::default();
            [o.distance_sigma_per_sqrt_m, o.turn_sigma_per_sqrt_m, o.turn_rate_sigma]
        },
        imu_sigma_rad_per_sqrt_s: 5e-4,
        imu_tilt_sigma_rad: None,
        height_m,
        survey: vlp_survey::SurveyConfig::default(),
    };
    let sensors = crate::survey::DriveSensors {
        odometry: &odometry,
        imu: None,
    };
    let mut observer = crate::survey::DriveObserver::new(map, camera, sensors, &settings)
        .map_err(|e| DemoError::Drive(Box::new(e)))?;
    let renderer = Renderer::new(sc.renderer.clone())?;
    let eight_bit = sc.spec.sensor.bit_depth == 8;
    progress.begin(&format!("survey drive {}", sc.spec.name), sc.frames.len());
    for chunk in sc.frames.chunks(2 * pool.current_num_threads().max(1)) {
        let frames: Result<Vec<Frame>, DemoError> = pool.install(|| {
            chunk
                .par_iter()
                .map_init(
                    || (renderer.clone_for_worker(), Gray16::new(0, 0)),
                    |(r, img), f| {
                        r.render_into(f, img)?;
                        Ok(deliver(img, eight_bit))
                    },
                )
                .collect()
        });
        for (frame, spec) in frames?.iter().zip(chunk) {
            // A frame without lamps is the odometry's: nothing to report.
            let _ = observer.observe(frame, spec.t);
            progress.frame();
        }
    }
    progress.end();
    observer.finish().map_err(|e| DemoError::Drive(Box::new(e)))
}

/// The grid located with each camera, scored.
fn locate_grid(
    grid: &Scenario,
    cameras: &[(&'static str, CameraInfo, LampMap)],
    pool: &rayon::ThreadPool,
    progress: &dyn Progress,
) -> Result<Vec<Score>, DemoError> {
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
    progress.begin(&format!("grid, {} set-ups", cameras.len()), grid.frames.len());
    type Row = (FrameTruth, Vec<LocatedFrame>);
    let rows: Result<Vec<Row>, DemoError> = pool.install(|| {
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
                    progress.frame();
                    let truth = f.truth(image, leds);
                    Ok((truth, located))
                },
            )
            .collect()
    });
    progress.end();
    let rows = rows?;
    let truth: Vec<FrameTruth> = rows.iter().map(|(t, _)| t.clone()).collect();
    let size = Some((grid.camera.width, grid.camera.height));
    cameras
        .iter()
        .enumerate()
        .map(|(k, (label, _, _))| {
            let results: Vec<LocatedFrame> = rows.iter().map(|(_, l)| l[k].clone()).collect();
            Ok(vlp_eval::score(label, &truth, &results, size)?)
        })
        .collect()
}

/// What the demo found.
pub struct Outcome {
    plan: Plan,
    map: LampMap,
    surveyed: LampMap,
    drive: crate::survey::SurveyedDrive,
    cameras: Vec<(&'static str, CameraInfo, LampMap)>,
    rotation: RotationCalibration,
    dispersion: DispersionCalibration,
    joint: JointCalibration,
    /// Each set-up's score, in the order uncalibrated, rotation,
    /// dispersion, joint, joint + survey, survey drive.
    pub scores: Vec<Score>,
}

fn cm(s: &Score) -> [f64; 3] {
    s.error_mm
        .map_or([f64::NAN; 3], |e| [e.mean / 10.0, e.p90 / 10.0, e.max / 10.0])
}

impl Outcome {
    /// Writes the report, the plots, the map, the surveyed map and the
    /// camera files into `out`.
    pub fn write(&self, out: &Path) -> Result<(), DemoError> {
        std::fs::create_dir_all(out).map_err(|source| DemoError::Folder {
            dir: out.to_path_buf(),
            source,
        })?;
        self.map.save(out.join("map.toml"))?;
        for (label, cam, _) in &self.cameras[..4] {
            let name = if *label == "uncalibrated" { "camera" } else { label };
            cam.save(out.join(format!("{name}.yaml")))?;
        }
        self.surveyed.save(out.join("map-surveyed.toml"))?;
        self.drive.map.save(out.join("map-drive.toml"))?;
        vlp_eval::write_report(out, "vlp demo: the seed's platform", &self.scores)?;
        let calibrated: Vec<Score> = self.scores[1..].to_vec();
        vlp_eval::write_report(&out.join("calibrated"), "vlp demo, calibrated cameras", &calibrated)?;
        Ok(())
    }

    /// The seed's table beside ours, and what each calibration found.
    pub fn table(&self) -> String {
        let grid = &self.plan.grid;
        let (rotation, dispersion, joint) = (&self.rotation, &self.dispersion, &self.joint);
        let vertical = grid.vertical_shift_px().unwrap_or(Vector2::new(f64::NAN, f64::NAN));
        let mut t = String::new();
        let _ = writeln!(
            t,
            "\nThe seed's experiment (its section V-B: 36 points x 12 headings), simulated with {} heading(s) a point:\n",
            self.plan.headings
        );
        let _ = writeln!(
            t,
            "| method         | seed: mean / p90 / max (cm) | vlp: mean / p90 / max (cm) | located   | lamps identified |"
        );
        let _ = writeln!(
            t,
            "| -------------- | --------------------------- | -------------------------- | --------- | ---------------- |"
        );
        let seed_figures = [None, Some(SEED_ROTATION_CM), Some(SEED_DISPERSION_CM), None, None, None];
        for (sc, seed) in self.scores.iter().zip(seed_figures) {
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
            lever_mm(&self.plan.rotation)
        );
        let _ = writeln!(
            t,
            "- dispersion: principal point moved by ({:+.2}, {:+.2}) +- {:.2}",
            dispersion.shift_px.x, dispersion.shift_px.y, dispersion.sigma_px
        );
        let est = |name: &str| joint.estimates.iter().find(|e| e.name == name);
        let inst = &grid.spec.installation;
        let tilt = match (est("mount tilt rx"), est("mount tilt ry")) {
            (Some(a), Some(b)) if a.determined => format!(
                "mount tilt ({:.3}, {:.3}) +- {:.3} deg (simulated ({:.3}, {:.3}))",
                a.value.to_degrees(),
                b.value.to_degrees(),
                a.sigma.max(b.sigma).to_degrees(),
                inst.mount_rotation[0].to_degrees(),
                inst.mount_rotation[1].to_degrees()
            ),
            _ => "mount tilt not determined".into(),
        };
        let _ = writeln!(
            t,
            "- joint:      principal point moved by ({:+.2}, {:+.2}) (simulated ({:+.2}, {:+.2})), {tilt}; vertical seen at ({:+.2}, {:+.2})",
            joint.shift_px.x,
            joint.shift_px.y,
            inst.principal_point_offset_px[0],
            inst.principal_point_offset_px[1],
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
        let truth = self.plan.grid.true_map().ok();
        let moved: Vec<String> = self
            .drive
            .survey
            .lamps
            .iter()
            .map(|l| {
                let off = truth.as_ref().and_then(|m| m.get(l.id)).map(|m| {
                    (0..3)
                        .map(|k| (l.position[k] - m.position[k]) * 1e3)
                        .collect::<Vec<_>>()
                });
                match off {
                    Some(d) => format!("lamp {} off by ({:+.1}, {:+.1}, {:+.1}) mm", l.id, d[0], d[1], d[2]),
                    None => format!("lamp {}", l.id),
                }
            })
            .collect();
        let _ = writeln!(
            t,
            "- + survey drive: the joint camera with the map `vlp survey` makes of {} frames of {} from the joint + survey map (no control lamps): {}",
            self.drive.frames[0],
            self.plan.drive.spec.name,
            moved.join(", ")
        );
        t
    }
}

fn lever_mm(sc: &Scenario) -> f64 {
    match sc.spec.trajectory {
        vlp_sim::Trajectory::Rotation { lever_arm, .. } => lever_arm[0].hypot(lever_arm[1]) * 1e3,
        _ => 0.0,
    }
}
