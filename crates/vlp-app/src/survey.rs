//! A drive surveyed (`vlp survey`, contract section 8): its frames' lamps
//! recognised with the nominal map, each sighting's level ray, the wheel
//! odometry's steps between frames, and the lamp map `vlp_survey` makes
//! of them, with its report.

use std::fmt::Write as _;
use std::path::PathBuf;

use nalgebra::Vector2;
use vlp_core::{CameraInfo, Frame, LampMap};
use vlp_geom::CameraModel;
use vlp_pipeline::{CameraMotion, LocateError, Locator, LocatorConfig, RecognisedLed};
use vlp_survey::{HeadingLink, OdometryLink, Sighting, Survey, SurveyConfig, SurveyFrame};

use crate::AppError;
use crate::odometry::{ImuTrack, OdometryTrack};

/// How a drive's frames and odometry become a survey.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSettings {
    /// The camera's optical centre from the odometry's reference point,
    /// `[forward, left]` metres.
    pub camera_offset_m: [f64; 2],
    /// The odometry's random walks of distance (m per root metre) and
    /// heading (rad per root metre), and its turn rate's noise (rad/s).
    pub odometry_sigma: [f64; 3],
    /// The random walk of the IMU's yaw, radians per root second (its
    /// drift is estimated).
    pub imu_sigma_rad_per_sqrt_s: f64,
    /// The standard deviation of the IMU's roll and pitch, radians, where
    /// the floor is not level: each frame's rays are levelled by them (a
    /// floor that rolls the robot a degree turns every ray by 17 mrad),
    /// and what is left of each frame's tilt is an unknown of the survey
    /// with this prior. `None`: the floor is level, and the IMU gives its
    /// turns only (on a level floor, a noisy tilt is less than none).
    pub imu_tilt_sigma_rad: Option<f64>,
    /// The camera's height, metres, when known (held fixed); `None`: it is
    /// estimated, from the located frames' median.
    pub height_m: Option<f64>,
    /// The survey's settings (its `camera_height_m` and `camera_height`
    /// are set from `height_m`).
    pub survey: SurveyConfig,
}

/// The robot's own sensors over the drive, on the frames' clock.
#[derive(Debug, Clone, Copy)]
pub struct DriveSensors<'a> {
    /// Its wheel odometry.
    pub odometry: &'a OdometryTrack,
    /// Its IMU, where it has one.
    pub imu: Option<&'a ImuTrack>,
}

/// What a drive's survey found.
pub struct SurveyedDrive {
    /// The survey.
    pub survey: Survey,
    /// The map with every surveyed lamp moved and given its sigmas.
    pub map: LampMap,
    /// Frames read, and of them with a lamp recognised.
    pub frames: [usize; 2],
}

/// One frame as observed: its time, its own pose where the nominal map
/// locates it, and its lamps' rays.
struct Observation {
    t: f64,
    pose: Option<[f64; 3]>,
    sightings: Vec<Sighting>,
}

/// Takes a drive's frames one by one, in time order, and surveys them
/// with the drive's odometry ([`DriveObserver::finish`]).
pub struct DriveObserver<'a> {
    map: &'a LampMap,
    odometry: &'a OdometryTrack,
    imu: Option<&'a ImuTrack>,
    settings: DriveSettings,
    locator: Locator,
    model: CameraModel,
    mount: nalgebra::Rotation3<f64>,
    middle_row: f64,
    observed: Vec<Observation>,
    heights: Vec<f64>,
    /// The last located frame's time and yaw, for the next one's heading.
    heading: Option<(f64, f64)>,
}

impl<'a> DriveObserver<'a> {
    /// An observer for a drive under `map`'s lamps seen by `camera`, with
    /// the robot's odometry and, where it has one, its IMU.
    pub fn new(
        map: &'a LampMap,
        camera: &CameraInfo,
        sensors: DriveSensors<'a>,
        settings: &DriveSettings,
    ) -> Result<Self, AppError> {
        let mut cfg = LocatorConfig::new(camera, map);
        cfg.height = settings.height_m;
        // The nominal map is off by up to its sigma: a frame whose lamps
        // disagree by that much is the survey's input, not an outlier.
        cfg.lamp_position_sigma_m = cfg.lamp_position_sigma_m.max(settings.survey.lamp_sigma_m);
        let locator = Locator::new(map.clone(), camera, cfg).map_err(AppError::Locator)?;
        Ok(Self {
            map,
            odometry: sensors.odometry,
            imu: sensors.imu,
            settings: settings.clone(),
            model: *locator.detector().model(),
            mount: locator.mount(),
            middle_row: (f64::from(camera.height) - 1.0) / 2.0,
            locator,
            observed: Vec::new(),
            heights: Vec::new(),
            heading: None,
        })
    }

    /// A lamp's ray in the level camera's frame, scaled to unit height, as
    /// if its row had been read at the frame's time: the rolling shutter
    /// reads a 2048 x 1536 frame over about 28 ms, in which a robot at
    /// walking speed moves some 14 mm (3 px at 2.4 m).
    fn level_ray(
        &self,
        led: &RecognisedLed,
        motion: Option<([f64; 2], f64)>,
        camera_z: f64,
        tilt: Option<[f64; 2]>,
    ) -> Option<Vector2<f64>> {
        let ray = self.model.undistort_normalized(self.model.from_pixel(led.centre_px))?;
        // The robot's roll and pitch, then the camera's mount, as the
        // locator takes them (`Rz(yaw) Ry(pitch) Rx(roll) mount`).
        let mount = tilt.map_or(self.mount, |[roll, pitch]| {
            nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0) * self.mount
        });
        let level = vlp_geom::solve::level_ray(&mount, ray).ok()?;
        let Some((v, w)) = motion else { return Some(level) };
        let dt = (led.centre_px.y - self.middle_row) * self.locator.line_time_s();
        let rise = self.map.get(led.id)?.position[2] - camera_z;
        if rise <= 0.0 {
            return None;
        }
        let (sn, cs) = (w * dt).sin_cos();
        Some(Vector2::new(
            cs * level.x - sn * level.y + v[0] * dt / rise,
            sn * level.x + cs * level.y + v[1] * dt / rise,
        ))
    }

    /// The IMU's roll and pitch's standard deviation, where the frames are
    /// levelled by them (an IMU, and a floor said not to be level).
    fn tilt_sigma_rad(&self) -> Option<f64> {
        self.imu.and(self.settings.imu_tilt_sigma_rad)
    }

    /// Observes the frame taken at `t` (seconds, the odometry's clock).
    /// Returns the lamps recognised in it; a frame without any is kept
    /// for the odometry, and its reason returned.
    pub fn observe(&mut self, frame: &Frame, t: f64) -> Result<usize, LocateError> {
        let offset = Vector2::from(self.settings.camera_offset_m);
        let motion = camera_motion(self.odometry, t, offset);
        // The locator wants the motion in the world: the heading is the
        // last located frame's, turned by the odometry since.
        let yaw = self
            .heading
            .and_then(|(t0, yaw)| Some(yaw + self.odometry.step(t0, t)?.turn_rad));
        self.locator.set_motion(motion.zip(yaw).map(|((v, w), yaw)| {
            let (sn, cs) = yaw.sin_cos();
            CameraMotion {
                velocity_m_s: [cs * v[0] - sn * v[1], sn * v[0] + cs * v[1]],
                yaw_rate_rad_s: w,
            }
        }));
        let tilt_sigma = self.tilt_sigma_rad();
        let tilt = tilt_sigma.and_then(|_| self.imu?.tilt_at(t));
        if let Some(sigma) = tilt_sigma {
            // A frame the IMU does not cover is taken level.
            let [roll, pitch] = tilt.unwrap_or([0.0; 2]);
            self.locator.set_tilt(roll, pitch, sigma);
        }
        // For frames that are not located: the height so far (sorting the
        // located heights, so only where it is needed).
        let camera_z = |this: &Self| this.settings.height_m.or_else(|| median(&this.heights)).unwrap_or(0.0);
        let sight = |this: &Self, led: &RecognisedLed, sigma: f64, z: f64| {
            this.level_ray(led, motion, z, tilt).map(|level| Sighting {
                lamp: led.id,
                level_ray: [level.x, level.y],
                ray_sigma: sigma,
            })
        };
        let sigma_of = |led: &RecognisedLed| led.centre_sigma_px.hypot(0.1) / self.model.fx;
        let (pose, sightings, outcome) = match self.locator.locate(frame) {
            Ok(located) => {
                let z = located.pose.position.z;
                self.heights.push(z);
                let z = self.settings.height_m.unwrap_or(z);
                let sightings: Vec<Sighting> = located
                    .leds
                    .iter()
                    .filter(|l| l.used)
                    .filter_map(|l| sight(self, l, sigma_of(l), z))
                    .collect();
                let p = located.pose;
                self.heading = Some((t, p.yaw));
                let n = sightings.len();
                (Some([p.position.x, p.position.y, p.yaw]), sightings, Ok(n))
            }
            Err(LocateError::TooFewLamps { single: Some(s), .. }) => {
                let sightings: Vec<Sighting> = sight(self, &s.led, s.ray_sigma, camera_z(self)).into_iter().collect();
                let n = sightings.len();
                (None, sightings, Ok(n))
            }
            // Lamps the nominal map cannot fit together (it is off where the
            // survey is needed most) are recognised still: their rays are
            // sightings, the frame's start the odometry's.
            Err(e @ LocateError::Solve(_)) => match self.locator.observe(frame) {
                Ok(seen) if !seen.leds.is_empty() => {
                    let z = camera_z(self);
                    let sightings: Vec<Sighting> = seen
                        .leds
                        .iter()
                        .filter_map(|l| sight(self, l, sigma_of(l), z))
                        .collect();
                    let n = sightings.len();
                    (None, sightings, Ok(n))
                }
                _ => (None, Vec::new(), Err(e)),
            },
            Err(e) => (None, Vec::new(), Err(e)),
        };
        self.observed.push(Observation { t, pose, sightings });
        outcome
    }

    /// Surveys what was observed.
    pub fn finish(self) -> Result<SurveyedDrive, AppError> {
        let frames_read = self.observed.len();
        let frame_tilt_sigma_rad = self.tilt_sigma_rad().map(|s| s.max(1e-6));
        // The drive from its first located frame; each frame's start is its
        // own pose where located, the odometry's dead reckoning otherwise.
        let unlocated = || AppError::Drive("no frame of the drive was located: nothing to start from".into());
        let first = self
            .observed
            .iter()
            .position(|r| r.pose.is_some())
            .ok_or_else(unlocated)?;
        let height_m = match self.settings.height_m {
            Some(h) => h,
            None => median(&self.heights).ok_or_else(unlocated)?,
        };
        let offset = Vector2::from(self.settings.camera_offset_m);
        let [distance_sigma, turn_sigma, rate_sigma] = self.settings.odometry_sigma;
        let mut survey_frames: Vec<SurveyFrame> = Vec::new();
        let mut links = Vec::new();
        let mut headings = Vec::new();
        let mut last: Option<(f64, [f64; 3])> = None;
        for o in self.observed.into_iter().skip(first) {
            let t = o.t;
            let step = last
                .and_then(|(t0, _)| self.odometry.step(t0, t))
                .map(|s| camera_step(&s, offset));
            let start = match (o.pose, last, step) {
                (Some(p), _, _) => p,
                (None, Some((_, prev)), Some(c)) => {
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
            if let Some((t0, _)) = last {
                let (from, to, dt_s) = (survey_frames.len() - 1, survey_frames.len(), t - t0);
                if let Some(c) = step {
                    let dist = c[0].hypot(c[1]);
                    let walk = distance_sigma * dist.sqrt() + 1e-4;
                    links.push(OdometryLink {
                        from,
                        to,
                        step: c,
                        sigma: [walk, walk, turn_sigma * dist.sqrt() + rate_sigma * dt_s + 1e-5],
                        dt_s,
                    });
                }
                if let Some(turn) = self.imu.and_then(|imu| imu.turn(t0, t)) {
                    headings.push(HeadingLink {
                        from,
                        to,
                        turn_rad: turn,
                        sigma_rad: self.settings.imu_sigma_rad_per_sqrt_s * dt_s.sqrt() + 1e-6,
                        dt_s,
                    });
                }
            }
            survey_frames.push(SurveyFrame {
                start,
                sightings: o.sightings,
            });
            last = Some((t, start));
        }
        let with_lamps = survey_frames.iter().filter(|f| !f.sightings.is_empty()).count();
        let survey = vlp_survey::survey(
            self.map,
            &survey_frames,
            &links,
            &headings,
            &SurveyConfig {
                camera_height_m: height_m,
                camera_height: self.settings.height_m.is_none(),
                frame_tilt_sigma_rad,
                ..self.settings.survey.clone()
            },
        )?;
        let lamps = self
            .map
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
        let surveyed = LampMap::with_tolerance(lamps, self.map.tolerance())?;
        Ok(SurveyedDrive {
            survey,
            map: surveyed,
            frames: [frames_read, with_lamps],
        })
    }
}

/// Surveys the lamps of `map` from the drive's `frames` (files with their
/// times, in order) and its wheel odometry. What happens to each frame
/// (unreadable, no lamp) goes to `log`.
pub fn survey_drive(
    map: &LampMap,
    camera: &CameraInfo,
    limits: &vlp_io::ReadLimits,
    frames: &[(PathBuf, f64)],
    sensors: DriveSensors<'_>,
    settings: &DriveSettings,
    log: &dyn Fn(&str),
) -> Result<SurveyedDrive, AppError> {
    let mut observer = DriveObserver::new(map, camera, sensors, settings)?;
    for (path, t) in frames {
        match vlp_io::read_frame_with(path, limits) {
            Ok(frame) => {
                if let Err(e) = observer.observe(&frame, *t) {
                    log(&format!("{}: {e}", path.display()));
                }
            }
            Err(e) => log(&e.to_string()),
        }
    }
    observer.finish()
}

impl SurveyedDrive {
    /// The report (for stderr): the solution's figures, how the map's frame
    /// is fixed, each lamp's move, sigma and sightings, the lamps never
    /// seen, those the drive does not determine, and those whose map entry
    /// was wrong. `nominal` is the map surveyed, `cfg` its settings.
    pub fn report(&self, nominal: &LampMap, cfg: &SurveyConfig) -> String {
        let s = &self.survey;
        let mut out = String::new();
        let height = if s.camera_height_m[1] > 0.0 {
            format!("{:.4} +- {:.4} m", s.camera_height_m[0], s.camera_height_m[1])
        } else {
            format!("{:.4} m (given)", s.camera_height_m[0])
        };
        let imu = if s.imu_drift[1] > 0.0 {
            format!(
                ", IMU yaw drift {:.3} +- {:.3} mrad/s",
                1e3 * s.imu_drift[0],
                1e3 * s.imu_drift[1]
            )
        } else {
            String::new()
        };
        let vertical = if cfg.vertical {
            let v = s.vertical_rad.map(|a| 1e3 * a);
            let e = s.vertical_sigma_rad.map(|a| 1e3 * a);
            format!(
                "; principal point off by ({:+.2}, {:+.2}) +- ({:.2}, {:.2}) mrad, mount tilted ({:+.2}, {:+.2}) +- ({:.2}, {:.2}) mrad",
                v[0], v[1], e[0], e[1], v[2], v[3], e[2], e[3]
            )
        } else {
            String::new()
        };
        let _ = writeln!(
            out,
            "{} frame(s) read, {} with lamps; camera at {height}; odometry scale {:.4} +- {:.4}, turn-rate bias {:.2} +- {:.2} mrad/s{imu}{vertical}; {} iteration(s)",
            self.frames[0],
            self.frames[1],
            s.odometry_scale[0],
            s.odometry_scale[1],
            1e3 * s.turn_rate_bias[0],
            1e3 * s.turn_rate_bias[1],
            s.iterations
        );
        let free: Vec<_> = s.lamps.iter().filter(|l| !l.control).collect();
        if cfg.control.is_empty() {
            // The nominal positions as a rigid body's priors: its position
            // to sigma / sqrt(n), its heading to that over the lamps' spread.
            let n = free.len().max(1) as f64;
            let mean: Vector2<f64> = free
                .iter()
                .map(|l| Vector2::new(l.position[0], l.position[1]))
                .sum::<Vector2<f64>>()
                / n;
            let spread = (free
                .iter()
                .map(|l| (Vector2::new(l.position[0], l.position[1]) - mean).norm_squared())
                .sum::<f64>()
                / n)
                .sqrt();
            let _ = writeln!(
                out,
                "no control lamps: the map's frame is fixed by the nominal positions of {} lamp(s), to about {:.1} mm in position and {:.2} mrad in heading",
                free.len(),
                1e3 * cfg.lamp_sigma_m / n.sqrt(),
                1e3 * cfg.lamp_sigma_m / n.sqrt() / spread.max(1e-3)
            );
        } else {
            let _ = writeln!(
                out,
                "the map's frame is fixed by control lamps {}",
                cfg.control.iter().map(u16::to_string).collect::<Vec<_>>().join(", ")
            );
        }
        for l in &s.lamps {
            let at = nominal.get(l.id).map_or([0.0; 3], |m| m.position);
            let d: Vec<String> = (0..3)
                .map(|k| format!("{:+.1}", 1e3 * (l.position[k] - at[k])))
                .collect();
            let sigma: Vec<String> = l.sigma.iter().map(|v| format!("{:.1}", 1e3 * v)).collect();
            let mut note = String::new();
            if l.control {
                note.push_str(" (control)");
            }
            if l.outliers > 0 {
                let _ = write!(note, ", {} sighting(s) rejected as outliers", l.outliers);
            }
            let _ = writeln!(
                out,
                "  lamp {}: moved {:.1} mm ({}) mm, sigma ({}) mm, {} sighting(s){note}",
                l.id,
                1e3 * l.moved_m,
                d.join(", "),
                sigma.join(", "),
                l.sightings
            );
        }
        for id in &s.unseen {
            let _ = writeln!(out, "lamp {id}: never seen: its position is the map's");
        }
        for l in &free {
            let worst = l.sigma.iter().copied().fold(0.0, f64::max);
            if worst > 0.5 * cfg.lamp_sigma_m {
                let _ = writeln!(
                    out,
                    "lamp {}: not determined by the drive (seen from too few places): it stays near its map position, sigma up to {:.1} mm",
                    l.id,
                    1e3 * worst
                );
            }
        }
        for l in &free {
            if l.moved_m > 3.0 * cfg.lamp_sigma_m {
                let _ = writeln!(
                    out,
                    "lamp {} moved {:.3} m, more than 3 sigmas of the map's ({} m): its entry in the map was wrong",
                    l.id, l.moved_m, cfg.lamp_sigma_m
                );
            }
        }
        out
    }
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use vlp_core::Lamp;
    use vlp_survey::SurveyedLamp;

    fn lamp(id: u16, position: [f64; 3], sigma: f64, moved_m: f64, control: bool) -> SurveyedLamp {
        SurveyedLamp {
            id,
            position,
            sigma: [sigma; 3],
            moved_m,
            sightings: 40,
            outliers: usize::from(id == 2),
            control,
        }
    }

    #[test]
    fn the_report_names_unseen_undetermined_and_wrong_lamps() {
        let nominal = LampMap::new(
            (1..=5)
                .map(|id| Lamp::tone(id, [f64::from(id), 0.0, 3.0], 0.2, 1000.0 + 500.0 * f64::from(id), 0.5))
                .collect(),
        )
        .unwrap();
        let survey = Survey {
            lamps: vec![
                lamp(1, [1.0, 0.0, 3.0], 0.0, 0.0, true),
                lamp(2, [2.001, 0.0, 3.0], 0.0004, 0.001, false),
                lamp(3, [3.0, 0.0, 3.0], 0.008, 0.0, false),
                lamp(4, [4.3, 0.0, 3.0], 0.001, 0.3, false),
            ],
            unseen: vec![5],
            poses: vec![],
            iterations: 7,
            cost: [10.0, 1.0],
            odometry_scale: [0.99, 0.001],
            turn_rate_bias: [0.002, 0.0005],
            camera_height_m: [0.25, 0.0004],
            imu_drift: [0.0, 0.0],
            vertical_rad: [0.0; 4],
            vertical_sigma_rad: [0.0; 4],
        };
        let drive = SurveyedDrive {
            survey,
            map: nominal.clone(),
            frames: [100, 90],
        };
        let cfg = SurveyConfig {
            lamp_sigma_m: 0.01,
            control: vec![1],
            ..SurveyConfig::default()
        };
        let report = drive.report(&nominal, &cfg);
        for needle in [
            "100 frame(s) read, 90 with lamps; camera at 0.2500 +- 0.0004 m",
            "fixed by control lamps 1",
            "lamp 2: moved 1.0 mm (+1.0, +0.0, +0.0) mm, sigma (0.4, 0.4, 0.4) mm, 40 sighting(s), 1 sighting(s) rejected as outliers",
            "lamp 5: never seen",
            "lamp 3: not determined by the drive",
            "lamp 4 moved 0.300 m, more than 3 sigmas",
        ] {
            assert!(report.contains(needle), "{needle:?} not in\n{report}");
        }
        assert!(!report.contains("lamp 2: not determined"), "{report}");
        // Without controls, how well the priors fix the frame.
        let free = SurveyConfig { control: vec![], ..cfg };
        let report = drive.report(&nominal, &free);
        assert!(
            report.contains(
                "no control lamps: the map's frame is fixed by the nominal positions of 3 lamp(s), to about 5.8 mm"
            ),
            "{report}"
        );
    }
}
