//! A frame sequence located and filtered over time: the lamps' windows
//! followed from frame to frame ([`TrackingLocator`]), each frame solved
//! with the motion the pose filter predicts for it (a moving rolling-shutter
//! camera sees its rows from different places), the filter bridging frames
//! without a measurement, and the height carried for the ROS 2 report.
//! `vlp track`, the ROS 2 locator node and their tests drive the same
//! [`Sequence`].

use std::time::Duration;

use nalgebra::Vector3;
use vlp_core::record::{FrameRecord, PoseSource};
use vlp_core::{Frame, LampMap};
use vlp_filter::{FilterConfig, FilterError, Filtered, Measurement, PoseFilter, Source};
use vlp_pipeline::{
    CameraMotion, FrameMode, LampSighting, LocateError, Located, Locator, LocatorConfig, TrackingConfig,
    TrackingLocator,
};

use crate::AppError;

/// The tilt of a frame the IMU does not cover: level, give or take a
/// ramp's 5 degrees.
const UNKNOWN_TILT_SIGMA_RAD: f64 = 0.087;

/// One frame of a sequence, as a worker delivers it.
pub enum Input {
    /// Decoded, for the lamp tracker.
    Frame(Frame),
    /// Searched whole already (without ROI tracking), with the time it took.
    Detected(vlp_vision::Detections, Duration),
    /// Not readable: why.
    Unreadable(String),
}

/// Why a frame gave no measurement of its own.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameFailure {
    /// The frame could not be read or decoded.
    #[error("{0}")]
    Unreadable(String),
    /// The frame was read but not located.
    #[error(transparent)]
    Locate(#[from] LocateError),
}

/// What a sequence made of one frame.
#[derive(Debug)]
pub struct Step {
    /// The frame's time, seconds.
    pub t_s: f64,
    /// The frame located on its own, or why not.
    pub located: Result<Located, FrameFailure>,
    /// The filtered pose (measured or bridged), or why there is none.
    pub filtered: Result<Filtered, FilterError>,
    /// The ROS 2 report of the camera's pose (`None` until a frame has
    /// been located: no height yet, or when the filter gives no pose).
    pub report: Option<vlp_ros::PoseReport>,
    /// The lamps were found in tracked windows, not by a full search.
    pub tracked: bool,
    /// The roll and pitch the frame was solved with (from the IMU).
    pub tilt: Option<[f64; 2]>,
}

/// A sequence's locator, tracker, filter and reporter, built once.
pub struct Sequence {
    tracking: TrackingLocator,
    filter: PoseFilter,
    reporter: Reporter,
    /// The wheel odometry, and the last frame's time it was read at.
    odometry: Option<(crate::odometry::OdometryTrack, Option<f64>)>,
    /// The IMU's roll and pitch, and their standard deviation (radians).
    imu: Option<(crate::odometry::ImuTrack, f64)>,
    /// The last frame's time: live samples older than what it needs are
    /// forgotten.
    last_frame_t: Option<f64>,
}

impl Sequence {
    /// A sequence over `locator` (whose config gives the reporter the
    /// map's survey error, for a given height).
    pub fn new(
        locator: Locator,
        locator_cfg: &LocatorConfig,
        tracking_cfg: TrackingConfig,
        filter_cfg: FilterConfig,
    ) -> Result<Self, AppError> {
        Ok(Self {
            tracking: TrackingLocator::new(locator, tracking_cfg).map_err(AppError::Tracking)?,
            filter: PoseFilter::new(filter_cfg).map_err(AppError::Filter)?,
            reporter: Reporter::new(locator_cfg),
            odometry: None,
            imu: None,
            last_frame_t: None,
        })
    }

    /// The robot's IMU, on the frames' clock, its roll and pitch each
    /// good to `tilt_sigma_rad`: each frame is solved with its roll and
    /// pitch (a frame outside the IMU's samples as level, and unknown by
    /// as much as a ramp could tilt it).
    pub fn with_imu(mut self, track: crate::odometry::ImuTrack, tilt_sigma_rad: f64) -> Self {
        self.imu = Some((track, tilt_sigma_rad));
        self
    }

    /// The robot's wheel odometry, on the frames' clock: each frame's pose
    /// is moved from the last by the wheels' step between them (the filter
    /// set up for odometry, `FilterConfig::odometry`).
    pub fn with_odometry(mut self, track: crate::odometry::OdometryTrack) -> Self {
        self.odometry = Some((track, None));
        self
    }

    /// A wheel odometry sample heard live (a sequence built
    /// [`Sequence::with_odometry`]; otherwise ignored): put in its place
    /// by its stamp, and the samples no later frame needs forgotten.
    pub fn odometry_sample(&mut self, record: vlp_core::sensors::OdometryRecord) {
        if let Some((track, _)) = &mut self.odometry {
            track.insert(record);
            if let Some(t) = self.last_frame_t {
                track.forget_before(t);
            }
        }
    }

    /// The newest odometry sample's time.
    pub fn odometry_newest(&self) -> Option<f64> {
        self.odometry.as_ref().and_then(|(track, _)| track.newest())
    }

    /// An IMU sample heard live (a sequence built [`Sequence::with_imu`];
    /// otherwise ignored), as [`Sequence::odometry_sample`].
    pub fn imu_sample(&mut self, record: &vlp_core::sensors::ImuRecord) {
        if let Some((track, _)) = &mut self.imu {
            track.insert(record);
            if let Some(t) = self.last_frame_t {
                track.forget_before(t);
            }
        }
    }

    /// The locator (its map, its config).
    pub fn locator(&self) -> &Locator {
        self.tracking.locator()
    }

    /// Locates the next frames with `locator` (a new version of the map,
    /// taken between two frames): no lamp tracked, the filter's track and
    /// the sensors kept, since the robot has not moved for it.
    pub fn replace_locator(&mut self, locator: Locator) {
        self.tracking.replace_locator(locator);
    }

    /// Starts again (time went back: a bag played again, a camera
    /// restarted): no lamp tracked, no pose; the last height is kept until
    /// a frame is located.
    pub fn restart(&mut self) -> Result<(), AppError> {
        self.tracking.reset();
        self.filter = PoseFilter::new(*self.filter.config()).map_err(AppError::Filter)?;
        if let Some((_, last)) = &mut self.odometry {
            *last = None;
        }
        self.last_frame_t = None;
        Ok(())
    }

    /// New filter settings, the track kept.
    pub fn reconfigure_filter(&mut self, cfg: FilterConfig) -> Result<(), AppError> {
        self.filter.reconfigure(cfg).map_err(AppError::Filter)
    }

    /// A frame with a single recognised lamp as a fix for the filter: the
    /// lamp, its ray, and the camera's height (given, or the last located
    /// frame's, with their uncertainties). Only with wheel odometry, whose
    /// heading a lamp's fix needs (the constant-velocity model's drifts,
    /// and without the robot's sensors a sequence is what it was without
    /// them). `None` for any other frame, or before a height is known.
    fn lamp_fix(&self, located: &Result<Located, FrameFailure>) -> Option<vlp_filter::LampFix> {
        self.odometry.as_ref()?;
        let s = single_lamp(located)?;
        let (z, z_variance) = self.reporter.height?;
        Some(vlp_filter::LampFix {
            lamp_xy: nalgebra::Vector2::new(s.lamp_in_world.x, s.lamp_in_world.y),
            height_m: s.lamp_in_world.z - z,
            height_sigma_m: (z_variance + self.reporter.given_height_variance).sqrt(),
            level_ray: s.level_ray,
            ray_sigma: s.ray_sigma,
        })
    }

    /// The frame at `t_s`, in time order.
    pub fn step(&mut self, t_s: f64, input: Input) -> Step {
        self.last_frame_t = Some(t_s);
        self.tracking.locator_mut().set_motion(motion_at(&self.filter, t_s));
        let tilt = self.imu.as_ref().and_then(|(imu, _)| imu.tilt_at(t_s));
        if let Some((_, sigma)) = self.imu {
            let ([roll, pitch], sigma) = match tilt {
                Some(t) => (t, sigma),
                None => ([0.0; 2], UNKNOWN_TILT_SIGMA_RAD),
            };
            self.tracking.locator_mut().set_tilt(roll, pitch, sigma);
        }
        let mut tracked = false;
        let located = match input {
            Input::Unreadable(why) => Err(FrameFailure::Unreadable(why)),
            Input::Detected(d, dt) => self
                .tracking
                .locator_mut()
                .locate_detections(&d, dt)
                .map_err(FrameFailure::from),
            Input::Frame(frame) => {
                let out = self.tracking.process(&frame, t_s);
                tracked = out.mode == FrameMode::Tracked;
                out.result.map_err(FrameFailure::from)
            }
        };
        let step = self.odometry.as_mut().and_then(|(track, last)| {
            let step = last.and_then(|t0| track.step(t0, t_s));
            *last = Some(t_s);
            step
        });
        let fix = self.lamp_fix(&located);
        let filtered = match &fix {
            Some(fix) => self.filter.process_lamp(t_s, step.as_ref(), fix),
            None => self
                .filter
                .process_with(t_s, step.as_ref(), measurement(&located).as_ref()),
        };
        let report = filtered
            .as_ref()
            .ok()
            .and_then(|f| self.reporter.report(t_s, f, &located));
        Step {
            t_s,
            located,
            filtered,
            report,
            tracked,
            tilt,
        }
    }
}

impl Step {
    /// The frame's line (`vlp track`): the filtered pose with its
    /// covariance, velocity and turn rate, the frame's own lamps, the
    /// hazards near the filtered position (`map`'s notes), and a note when
    /// the pose is not this frame's own measurement.
    pub fn record(&self, image: &str, map: &LampMap) -> FrameRecord {
        let f = match &self.filtered {
            Ok(f) => f,
            Err(e) => {
                let error = match &self.located {
                    Err(why) => format!("{why}; {e}"),
                    Ok(_) => e.to_string(),
                };
                let mut line = FrameRecord::failed(image, error);
                line.t_s = Some(self.t_s);
                return line;
            }
        };
        let xy_yaw = [f.state[0], f.state[1], f.state[2]];
        let mut line = match &self.located {
            Ok(l) => l.record(image),
            Err(_) => FrameRecord::located(image, xy_yaw, Vec::new()),
        };
        [line.x, line.y, line.yaw] = xy_yaw.map(Some);
        line.t_s = Some(self.t_s);
        line.source = Some(match f.source {
            Source::Measured => PoseSource::Measured,
            Source::Predicted => PoseSource::Predicted,
            Source::Odometry => PoseSource::Odometry,
            Source::OneLamp => PoseSource::OneLamp,
        });
        line.covariance = Some(std::array::from_fn(|i| std::array::from_fn(|j| f.covariance[(i, j)])));
        line.velocity_m_s = Some([f.state[3], f.state[4]]);
        line.yaw_rate_rad_s = Some(f.state[5]);
        [line.roll, line.pitch] = self.tilt.map_or([None; 2], |t| t.map(Some));
        if let Ok(l) = &self.located
            && !f.rejected_measurement
        {
            line.hazards = l.hazards(map, [f.state[0], f.state[1]]);
        }
        if let (Source::OneLamp, Some(s)) = (f.source, single_lamp(&self.located)) {
            // The lamp that fixed the pose is one of the frame's lamps.
            line.leds = Some(vec![s.led.record()]);
            line.note = Some(format!(
                "fixed by lamp {} alone, with the heading the filter and the odometry carry",
                s.id
            ));
        } else if f.rejected_measurement {
            line.note = Some("this frame's pose jumped beyond what the robot can do: left out".into());
        } else if let (Source::Predicted | Source::Odometry, Err(e)) = (f.source, &self.located) {
            line.note = Some(format!("not measured: {e}"));
        }
        line
    }
}

/// The velocity and turn rate the filter predicts at `t`: what the solver
/// needs to see each lamp from where the camera was when its row was
/// exposed.
fn motion_at(filter: &PoseFilter, t: f64) -> Option<CameraMotion> {
    filter.predict_at(t).map(|x| CameraMotion {
        velocity_m_s: [x[3], x[4]],
        yaw_rate_rad_s: x[5],
    })
}

/// The one lamp of a frame refused for having only it, as the locator
/// saw it.
fn single_lamp(located: &Result<Located, FrameFailure>) -> Option<&LampSighting> {
    match located {
        Err(FrameFailure::Locate(LocateError::TooFewLamps { single: Some(s), .. })) => Some(s),
        _ => None,
    }
}

/// A located frame as the filter's measurement.
fn measurement<E>(located: &Result<Located, E>) -> Option<Measurement> {
    located.as_ref().ok().map(|l| Measurement {
        pose: Vector3::new(l.pose.position.x, l.pose.position.y, l.pose.yaw),
        covariance: l.pose.covariance_xy_yaw(),
        // The solver refuses an over-determined pose its lamps disagree on.
        redundant: l.pose.lamps_used.len() >= 3,
    })
}

/// Turns the filter's output into the ROS 2 pose report (MCAP, live
/// topics). The filter tracks x, y and yaw; the height comes from the last
/// located frame: estimated with its variance, or given, trusted to the
/// map's survey error.
struct Reporter {
    given_height_variance: f64,
    height: Option<(f64, f64)>,
}

impl Reporter {
    fn new(cfg: &LocatorConfig) -> Self {
        Self {
            given_height_variance: cfg.lamp_position_sigma_m.powi(2),
            height: None,
        }
    }

    /// The report of the frame at `t`; `None` until a frame has been located
    /// (no height yet).
    fn report<E>(&mut self, t: f64, f: &Filtered, located: &Result<Located, E>) -> Option<vlp_ros::PoseReport> {
        if let Ok(l) = located {
            let z_variance = if l.pose.z_estimated {
                l.pose.covariance[(3, 3)]
            } else {
                self.given_height_variance
            };
            self.height = Some((l.pose.position.z, z_variance));
        }
        let (z, z_variance) = self.height?;
        Some(vlp_ros::PoseReport {
            t,
            position: [f.state[0], f.state[1], z],
            yaw: f.state[2],
            covariance_xy_yaw: std::array::from_fn(|i| std::array::from_fn(|j| f.covariance[(i, j)])),
            z_variance,
            lamps: match located {
                Ok(l) if !f.rejected_measurement => l.leds.iter().map(|l| l.id).collect(),
                _ => Vec::new(),
            },
        })
    }
}
