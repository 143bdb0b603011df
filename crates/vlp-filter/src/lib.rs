//! A pose filter over time for a robot located frame by frame.
//!
//! Conventions: the state is `[x, y, yaw, vx, vy, yaw_rate]` of the camera's
//! optical centre (metres, radians, world frame, per second); time in
//! seconds; yaw normalised to (-pi, pi]. The motion model is constant
//! velocity with white-noise acceleration (`accel_sigma`, `yaw_accel_sigma`):
//! a robot cannot change its speed faster than its drive allows.
//!
//! Each frame's solution is a measurement of `[x, y, yaw]` with its own
//! covariance. A measurement farther from the prediction than the gate
//! (chi-square, 3 degrees of freedom) is an outlier and left out, unless
//! several in a row agree with each other (the robot was moved, or the
//! filter had drifted): then the filter restarts from them. Until then a
//! frame whose measurement was left out is predicted with a covariance
//! that reaches the measurement: either may be wrong. A frame without
//! a measurement is predicted, marked so, with the covariance growing as the
//! motion model says; after `max_bridge_s` without a measurement the filter
//! says it does not know.

use nalgebra::{Matrix3, Matrix3x6, Matrix6, Matrix6x3, Vector3, Vector6};
use vlp_core::normalize_angle;

/// Settings of the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterConfig {
    /// Standard deviation of the robot's acceleration, m/s^2.
    pub accel_sigma: f64,
    /// Standard deviation of its angular acceleration, rad/s^2.
    pub yaw_accel_sigma: f64,
    /// Longest stretch bridged by prediction alone, seconds.
    pub max_bridge_s: f64,
    /// Chi-square gate of a measurement against the prediction (3 dof).
    pub gate_chi2: f64,
    /// Consecutive rejected measurements that agree with each other after
    /// which the filter restarts from them.
    pub restart_after: usize,
    /// Standard deviation of the speed at the start, m/s.
    pub initial_speed_sigma: f64,
    /// Standard deviation of the turn rate at the start, rad/s.
    pub initial_yaw_rate_sigma: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            accel_sigma: 1.0,
            yaw_accel_sigma: 2.0,
            max_bridge_s: 1.0,
            gate_chi2: 16.27, // 99.9 % for 3 degrees of freedom
            restart_after: 3,
            initial_speed_sigma: 2.0,
            initial_yaw_rate_sigma: 2.0,
        }
    }
}

/// A setting is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("filter setting `{field}` = {value} is out of range")]
pub struct ConfigError {
    /// The setting.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

/// One frame's pose from its lamps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// `[x, y, yaw]`, metres and radians.
    pub pose: Vector3<f64>,
    /// Covariance of `[x, y, yaw]`.
    pub covariance: Matrix3<f64>,
}

/// Where a filtered pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// This frame's measurement, fused with the prediction.
    Measured,
    /// Bridged from earlier frames (no measurement, or an outlier).
    Predicted,
}

impl Source {
    /// `"measured"` or `"predicted"` (the contract's `source`).
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Measured => "measured",
            Source::Predicted => "predicted",
        }
    }
}

/// The filter's pose at a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// `[x, y, yaw, vx, vy, yaw_rate]`.
    pub state: Vector6<f64>,
    /// Covariance of `[x, y, yaw]`.
    pub covariance: Matrix3<f64>,
    /// Measured or predicted.
    pub source: Source,
    /// The frame's measurement was left out as an outlier.
    pub rejected_measurement: bool,
}

/// Why the filter gives no pose for a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// No measurement yet.
    #[error("no pose yet: the track starts at the first frame with a measurement")]
    NotStarted,
    /// Too long without a measurement.
    #[error("{0:.2} s without a measured pose (at most {1:.2} s are bridged)")]
    Lost(f64, f64),
    /// Time went backwards.
    #[error("frame time {0} s is before the previous frame's {1} s")]
    TimeReversed(f64, f64),
}

/// The filter: built once, then one `process` per frame, in time order.
#[derive(Debug, Clone)]
pub struct PoseFilter {
    cfg: FilterConfig,
    state: Option<(f64, Vector6<f64>, Matrix6<f64>)>,
    last_measured_t: f64,
    /// Consecutive rejected measurements (to restart from when they agree).
    rejected: Vec<(f64, Measurement)>,
}

fn wrap_state(x: &mut Vector6<f64>) {
    x[2] = normalize_angle(x[2]);
}

impl PoseFilter {
    /// Validates the settings.
    pub fn new(cfg: FilterConfig) -> Result<Self, ConfigError> {
        Self::validate(&cfg)?;
        Ok(Self {
            cfg,
            state: None,
            last_measured_t: f64::NEG_INFINITY,
            rejected: Vec::new(),
        })
    }

    /// New settings from the next frame on (a node's parameters set while
    /// it runs), keeping the track: the state and its covariance stay, the
    /// motion model and the limits change.
    pub fn reconfigure(&mut self, cfg: FilterConfig) -> Result<(), ConfigError> {
        Self::validate(&cfg)?;
        self.cfg = cfg;
        Ok(())
    }

    /// The settings in use.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    fn validate(cfg: &FilterConfig) -> Result<(), ConfigError> {
        for (field, v) in [
            ("accel_sigma", cfg.accel_sigma),
            ("yaw_accel_sigma", cfg.yaw_accel_sigma),
            ("max_bridge_s", cfg.max_bridge_s),
            ("gate_chi2", cfg.gate_chi2),
            ("initial_speed_sigma", cfg.initial_speed_sigma),
            ("initial_yaw_rate_sigma", cfg.initial_yaw_rate_sigma),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError { field, value: v });
            }
        }
        Ok(())
    }

    /// The state predicted to `t` (without changing the filter), for
    /// motion compensation of the frame at `t`: `None` before the start or
    /// when the track is lost.
    pub fn predict_at(&self, t: f64) -> Option<Vector6<f64>> {
        let (t0, x, _) = self.state.as_ref()?;
        if t - self.last_measured_t > self.cfg.max_bridge_s {
            return None;
        }
        let (x, _) = self.predicted(*x, Matrix6::zeros(), t - t0);
        Some(x)
    }

    fn predicted(&self, x: Vector6<f64>, p: Matrix6<f64>, dt: f64) -> (Vector6<f64>, Matrix6<f64>) {
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt;
        }
        let mut x = f * x;
        wrap_state(&mut x);
        // White-noise acceleration: Q = q [dt^3/3 dt^2/2; dt^2/2 dt] per axis.
        let mut q = Matrix6::zeros();
        for (i, s) in [self.cfg.accel_sigma, self.cfg.accel_sigma, self.cfg.yaw_accel_sigma]
            .into_iter()
            .enumerate()
        {
            let s2 = s * s;
            q[(i, i)] = s2 * dt.powi(3) / 3.0;
            q[(i, i + 3)] = s2 * dt.powi(2) / 2.0;
            q[(i + 3, i)] = s2 * dt.powi(2) / 2.0;
            q[(i + 3, i + 3)] = s2 * dt;
        }
        (x, f * p * f.transpose() + q)
    }

    fn start(&mut self, t: f64, m: &Measurement) -> Filtered {
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&m.pose);
        wrap_state(&mut x);
        let mut p = Matrix6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&m.covariance);
        let (sv, sw) = (self.cfg.initial_speed_sigma, self.cfg.initial_yaw_rate_sigma);
        p[(3, 3)] = sv * sv;
        p[(4, 4)] = sv * sv;
        p[(5, 5)] = sw * sw;
        self.state = Some((t, x, p));
        self.last_measured_t = t;
        self.rejected.clear();
        Filtered {
            state: x,
            covariance: m.covariance,
            source: Source::Measured,
            rejected_measurement: false,
        }
    }

    /// The pose at `t`, from this frame's measurement if it has one.
    pub fn process(&mut self, t: f64, measurement: Option<&Measurement>) -> Result<Filtered, FilterError> {
        let Some((t0, x0, p0)) = self.state else {
            return match measurement {
                Some(m) => Ok(self.start(t, m)),
                None => Err(FilterError::NotStarted),
            };
        };
        if t < t0 {
            return Err(FilterError::TimeReversed(t, t0));
        }
        let lost = t - self.last_measured_t > self.cfg.max_bridge_s;
        if lost {
            return match measurement {
                Some(m) => Ok(self.start(t, m)),
                None => Err(FilterError::Lost(t - self.last_measured_t, self.cfg.max_bridge_s)),
            };
        }
        let (x, p) = self.predicted(x0, p0, t - t0);
        let Some(m) = measurement else {
            self.state = Some((t, x, p));
            return Ok(Filtered {
                state: x,
                covariance: p.fixed_view::<3, 3>(0, 0).into_owned(),
                source: Source::Predicted,
                rejected_measurement: false,
            });
        };
        let h = Matrix3x6::<f64>::identity();
        let mut innovation = m.pose - h * x;
        innovation[2] = normalize_angle(innovation[2]);
        let s = h * p * h.transpose() + m.covariance;
        let Some(s_inv) = s.try_inverse() else {
            return Ok(self.start(t, m));
        };
        let chi2 = (innovation.transpose() * s_inv * innovation)[(0, 0)];
        if !(chi2 <= self.cfg.gate_chi2) {
            // An outlier, unless the last few rejected ones agree with it:
            // then it is the filter that is wrong.
            self.rejected.push((t, *m));
            let agree = self.rejected.len() >= self.cfg.restart_after
                && self.rejected.windows(2).all(|w| {
                    let d = w[1].1.pose - w[0].1.pose;
                    let dt = (w[1].0 - w[0].0).max(1e-3);
                    // Consistent with a robot moving at most a few m/s.
                    d.fixed_rows::<2>(0).norm() <= 3.0 * dt + 0.05 && normalize_angle(d[2]).abs() <= 3.0 * dt + 0.05
                });
            if agree {
                return Ok(self.start(t, m));
            }
            self.state = Some((t, x, p));
            // The frame's own solution says the robot is elsewhere: the
            // prediction is reported with an uncertainty that reaches it
            // (either may be the wrong one: a lifted, bumped or slipping
            // robot, or a wrong fix), never as sure as the motion model
            // alone would make it.
            let spread = innovation * innovation.transpose();
            return Ok(Filtered {
                state: x,
                covariance: p.fixed_view::<3, 3>(0, 0).into_owned() + spread,
                source: Source::Predicted,
                rejected_measurement: true,
            });
        }
        self.rejected.clear();
        let k: Matrix6x3<f64> = p * h.transpose() * s_inv;
        let mut x = x + k * innovation;
        wrap_state(&mut x);
        // Joseph form: stays symmetric and positive.
        let i_kh = Matrix6::identity() - k * h;
        let p = i_kh * p * i_kh.transpose() + k * m.covariance * k.transpose();
        self.state = Some((t, x, p));
        self.last_measured_t = t;
        Ok(Filtered {
            state: x,
            covariance: p.fixed_view::<3, 3>(0, 0).into_owned(),
            source: Source::Measured,
            rejected_measurement: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(x: f64, y: f64, yaw: f64, sigma: f64) -> Measurement {
        Measurement {
            pose: Vector3::new(x, y, yaw),
            covariance: Matrix3::from_diagonal(&Vector3::new(sigma * sigma, sigma * sigma, 1e-6)),
        }
    }

    #[test]
    fn constant_velocity_is_followed_and_gaps_are_bridged_with_growing_covariance() {
        let mut f = PoseFilter::new(FilterConfig::default()).unwrap();
        for k in 0..20 {
            let t = f64::from(k) * 0.1;
            f.process(t, Some(&m(0.5 * t, 0.0, 0.1, 0.002))).unwrap();
        }
        // A gap of 0.5 s: predicted along the motion, covariance growing.
        let mut last = 0.0;
        for k in 20..25 {
            let t = f64::from(k) * 0.1;
            let p = f.process(t, None).unwrap();
            assert_eq!(p.source, Source::Predicted);
            assert!((p.state[0] - 0.5 * t).abs() < 0.01, "{} at {t}", p.state[0]);
            assert!(p.covariance[(0, 0)] > last);
            last = p.covariance[(0, 0)];
        }
        // Beyond the bridge the filter says it does not know.
        assert!(matches!(f.process(3.2, None), Err(FilterError::Lost(..))));
        // A measurement restarts it.
        assert_eq!(
            f.process(3.3, Some(&m(1.65, 0.0, 0.1, 0.002))).unwrap().source,
            Source::Measured
        );
    }

    #[test]
    fn a_jump_is_an_outlier_unless_it_persists() {
        let mut f = PoseFilter::new(FilterConfig::default()).unwrap();
        for k in 0..10 {
            f.process(f64::from(k) * 0.1, Some(&m(1.0, 1.0, 0.0, 0.002))).unwrap();
        }
        let out = f.process(1.0, Some(&m(1.5, 1.0, 0.0, 0.002))).unwrap();
        assert!(out.rejected_measurement && out.source == Source::Predicted);
        assert!((out.state[0] - 1.0).abs() < 0.01);
        // Reported no surer than the gap to the measurement left out: the
        // robot may be where the frame says (lifted, bumped).
        let sd_x = out.covariance[(0, 0)].sqrt();
        assert!(sd_x >= 0.5 - 0.01, "sd {sd_x} for a 0.5 m disagreement");
        // The robot was really moved: three agreeing measurements restart.
        f.process(1.1, Some(&m(1.5, 1.0, 0.0, 0.002))).unwrap();
        let out = f.process(1.2, Some(&m(1.5, 1.0, 0.0, 0.002))).unwrap();
        assert_eq!(out.source, Source::Measured);
        assert!((out.state[0] - 1.5).abs() < 1e-6);
    }

    #[test]
    fn no_pose_before_the_first_measurement_and_time_only_forward() {
        let mut f = PoseFilter::new(FilterConfig::default()).unwrap();
        assert_eq!(f.process(0.0, None), Err(FilterError::NotStarted));
        f.process(1.0, Some(&m(0.0, 0.0, 0.0, 0.01))).unwrap();
        assert!(matches!(f.process(0.5, None), Err(FilterError::TimeReversed(..))));
        assert!(
            PoseFilter::new(FilterConfig {
                accel_sigma: -1.0,
                ..FilterConfig::default()
            })
            .is_err()
        );
    }

    #[test]
    fn settings_changed_on_the_way_keep_the_track_and_take_effect() {
        let mut f = PoseFilter::new(FilterConfig::default()).unwrap();
        for k in 0..10 {
            f.process(f64::from(k) * 0.1, Some(&m(1.0, 1.0, 0.0, 0.002))).unwrap();
        }
        // A shorter bridge: 0.5 s without a measurement is now too long.
        let shorter = FilterConfig {
            max_bridge_s: 0.3,
            ..FilterConfig::default()
        };
        f.reconfigure(shorter).unwrap();
        assert_eq!(f.config(), &shorter);
        assert_eq!(f.process(1.1, None).unwrap().source, Source::Predicted);
        assert!(matches!(f.process(1.4, None), Err(FilterError::Lost(..))));
        // A bad setting is refused and the old ones stay.
        let bad = FilterConfig {
            accel_sigma: 0.0,
            ..FilterConfig::default()
        };
        assert_eq!(f.reconfigure(bad).unwrap_err().field, "accel_sigma");
        assert_eq!(f.config(), &shorter);
    }
}
