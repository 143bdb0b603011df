//! A drive surveyed (`vlp survey`, contract section 8): its frames located
//! with the nominal map, each recognised lamp's level ray, the wheel
//! odometry's steps between frames, and the lamp map `vlp_survey` makes
//! of them.

use std::path::PathBuf;

use nalgebra::Vector2;
use vlp_core::{CameraInfo, LampMap};
use vlp_pipeline::{LocateError, Locator, LocatorConfig};
use vlp_survey::{OdometryLink, Sighting, Survey, SurveyConfig, SurveyFrame};

use crate::AppError;
use crate::odometry::OdometryTrack;

/// How a drive's frames and odometry become a survey.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSettings {
    /// The camera's optical centre from the odometry's reference point,
    /// `[forward, left]` metres.
    pub camera_offset_m: [f64; 2],
    /// The odometry's random walks of distance (m per root metre) and
    /// heading (rad per root metre), and its turn rate's noise (rad/s).
    pub odometry_sigma: [f64; 3],
    /// The camera's height, metres (`None`: the located frames' median).
    pub height_m: Option<f64>,
    /// The survey's settings (its `camera_height_m` is set from the above).
    pub survey: SurveyConfig,
}

/// What a drive's survey found.
pub struct SurveyedDrive {
    /// The survey.
    pub survey: Survey,
    /// The map with every surveyed lamp moved and given its sigmas.
    pub map: LampMap,
    /// Frames read, and of them with a lamp recognised.
    pub frames: [usize; 2],
    /// The camera height used, metres.
    pub height_m: f64,
}

/// Surveys the lamps of `map` from the drive's `frames` (files with their
/// times, in order) and its wheel odometry. What happens to each frame
/// (unreadable, no lamp) goes to `log`.
pub fn survey_drive(
    map: &LampMap,
    camera: &CameraInfo,
    limits: &vlp_io::ReadLimits,
    frames: &[(PathBuf, f64)],
    odometry: &OdometryTrack,
    settings: &DriveSettings,
    log: &dyn Fn(&str),
) -> Result<SurveyedDrive, AppError> {
    let mut cfg = LocatorConfig::new(camera, map);
    cfg.height = settings.height_m;
    let mut locator = Locator::new(map.clone(), camera, cfg).map_err(AppError::Locator)?;
    let model = *locator.detector().model();
    let mount = locator.mount();
    let line_time_s = locator.line_time_s();
    let middle_row = (f64::from(camera.height) - 1.0) / 2.0;
    let [o_fwd, o_left] = settings.camera_offset_m;
    let offset = Vector2::new(o_fwd, o_left);
    let height_guess = settings.height_m;
    // A lamp's ray as if its row had been read at the frame's time: the
    // rolling shutter reads a 2048 x 1536 frame over about 28 ms, in which
    // a robot at walking speed moves some 14 mm (3 px at 2.4 m).
    let level_ray = |led: &vlp_pipeline::RecognisedLed, motion: Option<([f64; 2], f64)>, camera_z: f64| {
        let ray = model.undistort_normalized(model.from_pixel(led.centre_px))?;
        let level = vlp_geom::solve::level_ray(&mount, ray).ok()?;
        let Some((v, w)) = motion else { return Some(level) };
        let dt = (led.centre_px.y - middle_row) * line_time_s;
        let lamp_z = map.get(led.id)?.position[2];
        let rise = lamp_z - camera_z;
        if rise <= 0.0 {
            return None;
        }
        let (sn, cs) = (w * dt).sin_cos();
        Some(Vector2::new(
            cs * level.x - sn * level.y + v[0] * dt / rise,
            sn * level.x + cs * level.y + v[1] * dt / rise,
        ))
    };
    // (time, start pose or none, sightings) of each frame read.
    let mut read: Vec<(f64, Option<[f64; 3]>, Vec<Sighting>)> = Vec::new();
    let mut heights = Vec::new();
    // The last located frame's time and yaw, for the next frame's heading.
    let mut heading: Option<(f64, f64)> = None;
    for (path, t) in frames {
        let frame = match vlp_io::read_frame_with(path, limits) {
            Ok(f) => f,
            Err(e) => {
                log(&e.to_string());
                continue;
            }
        };
        let motion = camera_motion(odometry, *t, offset);
        // The locator wants the motion in the world: the heading is the
        // last located frame's, turned by the odometry since.
        let yaw = heading.and_then(|(t0, yaw)| Some(yaw + odometry.step(t0, *t)?.turn_rad));
        locator.set_motion(motion.zip(yaw).map(|((v, w), yaw)| {
            let (sn, cs) = yaw.sin_cos();
            vlp_pipeline::CameraMotion {
                velocity_m_s: [cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]],
                yaw_rate_rad_s: w,
            }
        }));
        let (pose, sightings) = match locator.locate(&frame) {
            Ok(located) => {
                let z = located.pose.position.z;
                heights.push(z);
                let camera_z = height_guess.unwrap_or(z);
                let sightings = located
                    .leds
                    .iter()
                    .filter(|l| l.used)
                    .filter_map(|l| {
                        let level = level_ray(l, motion, camera_z)?;
                        Some(Sighting {
                            lamp: l.id,
                            level_ray: [level.x, level.y],
                            ray_sigma: l.centre_sigma_px.hypot(0.1) / model.fx,
                        })
                    })
                    .collect();
                let p = located.pose;
                heading = Some((*t, p.yaw));
                (Some([p.position.x, p.position.y, p.yaw]), sightings)
            }
            Err(LocateError::TooFewLamps { single: Some(s), .. }) => {
                let camera_z = height_guess.or_else(|| median(&heights)).unwrap_or(0.0);
                let sightings = level_ray(&s.led, motion, camera_z)
                    .map(|level| Sighting {
                        lamp: s.id,
                        level_ray: [level.x, level.y],
                        ray_sigma: s.ray_sigma,
                    })
                    .into_iter()
                    .collect();
                (None, sightings)
            }
            Err(e) => {
                log(&format!("{}: {e}", path.display()));
                (None, Vec::new())
            }
        };
        read.push((*t, pose, sightings));
    }
    let frames_read = read.len();
    // The drive from its first located frame; each frame's start is its
    // own pose where located, the odometry's dead reckoning otherwise.
    let first = read
        .iter()
        .position(|r| r.1.is_some())
        .ok_or_else(|| AppError::Drive("no frame of the drive was located: nothing to start from".into()))?;
    let height_m = match settings.height_m {
        Some(h) => h,
        None => median(&heights).ok_or_else(|| AppError::Drive("no frame of the drive was located".into()))?,
    };
    let [distance_sigma, turn_sigma, rate_sigma] = settings.odometry_sigma;
    let mut survey_frames: Vec<SurveyFrame> = Vec::new();
    let mut links = Vec::new();
    let mut last: Option<(f64, [f64; 3])> = None;
    for (t, pose, sightings) in read.into_iter().skip(first) {
        let step = last.and_then(|(t0, _)| odometry.step(t0, t));
        let start = match (pose, last, step) {
            (Some(p), _, _) => p,
            (None, Some((_, prev)), Some(s)) => {
                let c = camera_step(&s, offset);
                let (sn, cs) = prev[2].sin_cos();
                [
                    prev[0] + cs * c[0] - sn * c[1],
                    prev[1] + sn * c[0] + cs * c[1],
                    prev[2] + c[2],
                ]
            }
            // Neither located nor reached by the odometry: left out.
            _ => continue,
        };
        if let (Some((t0, _)), Some(s)) = (last, step) {
            let c = camera_step(&s, offset);
            let dist = c[0].hypot(c[1]);
            let walk = distance_sigma * dist.sqrt() + 1e-4;
            links.push(OdometryLink {
                from: survey_frames.len() - 1,
                to: survey_frames.len(),
                step: c,
                sigma: [walk, walk, turn_sigma * dist.sqrt() + rate_sigma * (t - t0) + 1e-5],
                dt_s: t - t0,
            });
        }
        survey_frames.push(SurveyFrame { start, sightings });
        last = Some((t, start));
    }
    let with_lamps = survey_frames.iter().filter(|f| !f.sightings.is_empty()).count();
    let survey = vlp_survey::survey(
        map,
        &survey_frames,
        &links,
        &SurveyConfig {
            camera_height_m: height_m,
            ..settings.survey.clone()
        },
    )?;
    let lamps = map
        .lamps()
        .iter()
        .map(|l| {
            let mut l = l.clone();
            if let Some(s) = survey.lamps.iter().find(|s| s.id == l.id && !s.control) {
                l.position = s.position;
                l.position_sigma = Some(s.sigma);
            }
            l
        })
        .collect();
    let surveyed = LampMap::with_tolerance(lamps, map.tolerance())?;
    Ok(SurveyedDrive {
        survey,
        map: surveyed,
        frames: [frames_read, with_lamps],
        height_m,
    })
}

/// The median of `values`, `None` for none.
fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied()
}

/// The camera's velocity (forward and left in its heading, m/s) and turn
/// rate (rad/s) at `t`, from the odometry 20 ms either side.
fn camera_motion(odometry: &OdometryTrack, t: f64, offset: Vector2<f64>) -> Option<([f64; 2], f64)> {
    const HALF_S: f64 = 0.02;
    let c = camera_step(&odometry.step(t - HALF_S, t + HALF_S)?, offset);
    let w = c[2] / (2.0 * HALF_S);
    // The step is in the heading at `t - HALF_S`: turn it to `t`'s.
    let (sn, cs) = (-w * HALF_S).sin_cos();
    let v = [c[0] / (2.0 * HALF_S), c[1] / (2.0 * HALF_S)];
    Some(([cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]], w))
}

/// The camera's step (forward, left, turn in its heading at the start) of
/// the odometry's step of its reference point, the camera `offset` from
/// it: a robot turning on the spot moves its camera.
fn camera_step(s: &vlp_filter::OdometryStep, offset: Vector2<f64>) -> [f64; 3] {
    let (sn, cs) = s.turn_rad.sin_cos();
    let turned = Vector2::new(cs * offset.x - sn * offset.y, sn * offset.x + cs * offset.y);
    let d = Vector2::new(s.forward_m, s.left_m) + turned - offset;
    [d.x, d.y, s.turn_rad]
}
