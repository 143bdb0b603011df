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

use nalgebra::{Matrix2, Matrix3, Matrix3x6, Matrix6, Matrix6x3, Vector2, Vector3, Vector6};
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
    /// The robot's wheel odometry, when it has one: its steps are then the
    /// motion model, and a stretch without a measurement is dead-reckoned
    /// until the position's uncertainty exceeds `max_sigma_m`.
    pub odometry: Option<OdometryConfig>,
}

/// How the filter takes the robot's wheel odometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryConfig {
    /// The camera's optical centre from the odometry's reference point,
    /// `[forward, left]` metres in the robot's frame.
    pub camera_offset_m: [f64; 2],
    /// The random walk of the distance driven, metres per square root of
    /// a metre (slip, an uneven floor; the wheels' steady scale error is
    /// estimated, not assumed): independent of how often the odometry is
    /// sampled.
    pub distance_sigma_per_sqrt_m: f64,
    /// Standard deviation of the turn, radians per square root of a metre
    /// driven (slip on turns, an uneven floor).
    pub turn_sigma_per_sqrt_m: f64,
    /// Standard deviation of the turn rate, rad/s (a wheel base off its
    /// nominal, a gyro's bias).
    pub turn_rate_sigma: f64,
    /// The position's standard deviation (the larger axis), metres, beyond
    /// which a dead-reckoned pose is not given.
    pub max_sigma_m: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            camera_offset_m: [0.0, 0.0],
            distance_sigma_per_sqrt_m: 0.005,
            turn_sigma_per_sqrt_m: 0.01,
            turn_rate_sigma: 0.005,
            max_sigma_m: 0.10,
        }
    }
}

/// The drift of the wheels' relative distance error, per metre driven.
const ODOMETRY_SCALE_DRIFT: f64 = 1e-4;
/// The drift of their turn rate's bias, rad/s per second.
const ODOMETRY_BIAS_DRIFT: f64 = 1e-4;
/// The wheels' errors before any lamp has shown them: a relative distance
/// error of a few percent, a turn-rate bias of a few milliradians a
/// second (1 sigma).
const ODOMETRY_SCALE_SIGMA: f64 = 0.03;
const ODOMETRY_BIAS_SIGMA: f64 = 0.005;

/// One lamp seen from the camera: with the heading the filter carries and
/// the camera's height, it fixes the position
/// (`lamp_xy = camera_xy + height_m * Rz(yaw) * level_ray`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampFix {
    /// The lamp's position on the floor plan, metres.
    pub lamp_xy: Vector2<f64>,
    /// The lamp's height above the camera's optical centre, metres.
    pub height_m: f64,
    /// Its standard deviation, metres.
    pub height_sigma_m: f64,
    /// The ray to the lamp in the level camera's frame, scaled to unit
    /// height.
    pub level_ray: Vector2<f64>,
    /// Standard deviation of each of the ray's components.
    pub ray_sigma: f64,
}

/// Chi-square gate of a one-lamp fix against the prediction (2 degrees of
/// freedom, 99.9 %).
const LAMP_GATE_CHI2: f64 = 13.82;

/// The odometry's motion between two frames: how far its reference point
/// moved, in the robot's frame at the first, and how far it turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryStep {
    /// Metres forward.
    pub forward_m: f64,
    /// Metres to the left.
    pub left_m: f64,
    /// Radians, counter-clockwise seen from above.
    pub turn_rad: f64,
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
            initial_yaw_rate_sigma: 0.5,
            odometry: None,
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
    /// Over-determined and consistent (three lamps or more agreeing): a
    /// jump such a pose shows is the robot's (lifted, bumped, kidnapped),
    /// not a misread, and the filter re-locks on it at once.
    pub redundant: bool,
}

/// Where a filtered pose comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// This frame's measurement, fused with the prediction.
    Measured,
    /// Bridged from earlier frames (no measurement, or an outlier).
    Predicted,
    /// Dead-reckoned with the wheel odometry from the last fix.
    Odometry,
    /// Fixed by a single lamp, with the heading the filter carries.
    OneLamp,
}

impl Source {
    /// `"measured"` or `"predicted"` (the contract's `source`).
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Measured => "measured",
            Source::Predicted => "predicted",
            Source::Odometry => "odometry",
            Source::OneLamp => "one-lamp",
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
    /// Dead-reckoned too far: the position is too uncertain to give.
    #[error("dead-reckoned to a position sigma of {0:.3} m (at most {1:.3} m is given)")]
    TooUncertain(f64, f64),
}

/// The filter: built once, then one `process` per frame, in time order.
#[derive(Debug, Clone)]
pub struct PoseFilter {
    cfg: FilterConfig,
    state: Option<(f64, Vector6<f64>, Matrix6<f64>)>,
    last_measured_t: f64,
    /// Consecutive rejected measurements (to restart from when they agree).
    rejected: Vec<(f64, Measurement)>,
    /// With odometry: the camera's velocity over the last step
    /// `[vx, vy, yaw_rate]` (the state holds the wheels' errors instead).
    odometry_velocity: Vector3<f64>,
}

/// The rotation by `a` in the plane, and its derivative by `a`.
fn rot2(a: f64) -> (Matrix2<f64>, Matrix2<f64>) {
    let (s, c) = a.sin_cos();
    (Matrix2::new(c, -s, s, c), Matrix2::new(-s, -c, c, -s))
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
            odometry_velocity: Vector3::zeros(),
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
        if let Some(o) = &cfg.odometry {
            for (field, v) in [
                ("odometry.camera_offset_m", o.camera_offset_m[0]),
                ("odometry.camera_offset_m", o.camera_offset_m[1]),
                ("odometry.distance_sigma_per_sqrt_m", o.distance_sigma_per_sqrt_m),
                ("odometry.turn_sigma_per_sqrt_m", o.turn_sigma_per_sqrt_m),
                ("odometry.turn_rate_sigma", o.turn_rate_sigma),
            ] {
                if !(v.is_finite() && (field == "odometry.camera_offset_m" || v >= 0.0)) {
                    return Err(ConfigError { field, value: v });
                }
            }
            if !(o.max_sigma_m.is_finite() && o.max_sigma_m > 0.0) {
                return Err(ConfigError {
                    field: "odometry.max_sigma_m",
                    value: o.max_sigma_m,
                });
            }
        }
        Ok(())
    }

    /// The state predicted to `t` (without changing the filter), for
    /// motion compensation of the frame at `t`: `None` before the start or
    /// when the track is lost.
    pub fn predict_at(&self, t: f64) -> Option<Vector6<f64>> {
        let (t0, x, p) = self.state.as_ref()?;
        if let Some(o) = self.cfg.odometry {
            // The last step's velocity carried on: the next step is not
            // known until the frame is processed.
            let sigma_ok = Self::position_sigma(p) <= o.max_sigma_m;
            let mut out = self.reported(x);
            for i in 0..3 {
                out[i] += out[i + 3] * (t - t0);
            }
            wrap_state(&mut out);
            return sigma_ok.then_some(out);
        }
        if t - self.last_measured_t > self.cfg.max_bridge_s {
            return None;
        }
        let (x, _) = self.predicted(*x, Matrix6::zeros(), t - t0);
        Some(x)
    }

    /// The state as [`Filtered`] gives it: `[x, y, yaw, vx, vy,
    /// yaw_rate]` (with odometry, the internal state's last entries are
    /// the wheels' errors, and the velocity is the last step's).
    fn reported(&self, x: &Vector6<f64>) -> Vector6<f64> {
        if self.cfg.odometry.is_none() {
            return *x;
        }
        let v = self.odometry_velocity;
        Vector6::new(x[0], x[1], x[2], v[0], v[1], v[2])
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

    /// The state moved by an odometry step over `dt` seconds. With
    /// odometry the state's last three entries are not velocities but the
    /// wheels' errors, estimated while lamps are seen: `k`, the relative
    /// error of their distance (the true step is `(1 + k)` times theirs),
    /// and `b`, their turn rate's bias (the true turn is theirs less
    /// `b dt`); the third is unused. Wheels' errors are mostly such
    /// constants (a worn tyre, a wheel base off its nominal): a random
    /// walk alone would grow the uncertainty with the square root of the
    /// distance where it grows with the distance itself. The reference
    /// point (the camera's position less its offset turned by the
    /// heading) moves by the corrected step turned by the heading, the
    /// heading turns, and the camera rides its offset at the new heading;
    /// what remains random of the step (its length, the turn) enters
    /// through its Jacobian. Returns the camera's velocity over the step
    /// too, for the frame's motion compensation.
    fn odometry_predicted(
        o: &OdometryConfig,
        x: Vector6<f64>,
        p: Matrix6<f64>,
        step: &OdometryStep,
        dt: f64,
    ) -> (Vector6<f64>, Matrix6<f64>, Vector3<f64>) {
        let (yaw, k, b) = (x[2], x[3], x[4]);
        let turn = step.turn_rad - b * dt;
        let yaw1 = yaw + turn;
        let ((r0, dr0), (r1, dr1)) = (rot2(yaw), rot2(yaw1));
        let off = Vector2::from(o.camera_offset_m);
        let reported = Vector2::new(step.forward_m, step.left_m);
        let d = reported * (1.0 + k);
        let c0 = Vector2::new(x[0], x[1]);
        let c1 = c0 + r0 * (d - off) + r1 * off;
        let mut out = x;
        out[0] = c1.x;
        out[1] = c1.y;
        out[2] = normalize_angle(yaw1);
        let dt_v = dt.max(1e-6);
        let velocity = Vector3::new((c1.x - c0.x) / dt_v, (c1.y - c0.y) / dt_v, turn / dt_v);
        let mut f = Matrix6::identity();
        let dc_dyaw = dr0 * (d - off) + dr1 * off;
        let dc_dk = r0 * reported;
        let dc_dturn = dr1 * off;
        for i in 0..2 {
            f[(i, 2)] = dc_dyaw[i];
            f[(i, 3)] = dc_dk[i];
            f[(i, 4)] = -dc_dturn[i] * dt;
        }
        f[(2, 4)] = -dt;
        // What stays random of the step, mapped to the pose.
        let dist = d.norm();
        let s_d = o.distance_sigma_per_sqrt_m * dist.sqrt();
        let s_turn = (o.turn_sigma_per_sqrt_m * dist.sqrt()).hypot(o.turn_rate_sigma * dt);
        let mut g = Matrix3::zeros();
        for i in 0..2 {
            g[(i, 0)] = r0[(i, 0)];
            g[(i, 1)] = r0[(i, 1)];
            g[(i, 2)] = dc_dturn[i];
        }
        g[(2, 2)] = 1.0;
        let n = Matrix3::from_diagonal(&Vector3::new(s_d * s_d, s_d * s_d, s_turn * s_turn));
        let mut q = Matrix6::zeros();
        q.fixed_view_mut::<3, 3>(0, 0).copy_from(&(g * n * g.transpose()));
        // The wheels' errors drift slowly (a tyre warming, a load moved).
        q[(3, 3)] = (ODOMETRY_SCALE_DRIFT * dist).powi(2);
        q[(4, 4)] = (ODOMETRY_BIAS_DRIFT * dt).powi(2);
        (out, f * p * f.transpose() + q, velocity)
    }

    /// The state `last` moved to `t`: by the wheels' step when the filter
    /// has odometry and the step is given (the odometry's settings are
    /// returned then), by constant velocity otherwise; `None` when that is
    /// too long without a measurement to bridge.
    fn prior(
        &mut self,
        t: f64,
        last: (f64, Vector6<f64>, Matrix6<f64>),
        odometry: Option<&OdometryStep>,
    ) -> Option<(Vector6<f64>, Matrix6<f64>, Option<OdometryConfig>)> {
        let (t0, x0, p0) = last;
        if let Some((o, step)) = self.cfg.odometry.zip(odometry) {
            let (x, p, v) = Self::odometry_predicted(&o, x0, p0, step, t - t0);
            self.odometry_velocity = v;
            return Some((x, p, Some(o)));
        }
        (t - self.last_measured_t <= self.cfg.max_bridge_s).then(|| {
            let (x, p) = self.predicted(x0, p0, t - t0);
            (x, p, None)
        })
    }

    /// The larger standard deviation of the position, metres.
    fn position_sigma(p: &Matrix6<f64>) -> f64 {
        let (a, b, c) = (p[(0, 0)], p[(1, 1)], p[(0, 1)]);
        let mean = 0.5 * (a + b);
        let half = (0.25 * (a - b) * (a - b) + c * c).sqrt();
        (mean + half).max(0.0).sqrt()
    }

    /// Starts again from `m` (the robot was moved), keeping what was
    /// learnt of the wheels' errors: a move the wheels did not see does not
    /// change them.
    fn relock(&mut self, t: f64, m: &Measurement) -> Filtered {
        let kept = self.cfg.odometry.and(self.state).map(|(_, x, p)| {
            (
                x.fixed_rows::<3>(3).into_owned(),
                p.fixed_view::<3, 3>(3, 3).into_owned(),
            )
        });
        let velocity = self.odometry_velocity;
        let out = self.start(t, m);
        if let (Some((wheels, wheels_cov)), Some((_, x, p))) = (kept, self.state.as_mut()) {
            x.fixed_rows_mut::<3>(3).copy_from(&wheels);
            p.fixed_view_mut::<3, 3>(3, 3).copy_from(&wheels_cov);
            self.odometry_velocity = velocity;
        }
        out
    }

    fn start(&mut self, t: f64, m: &Measurement) -> Filtered {
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&m.pose);
        wrap_state(&mut x);
        let mut p = Matrix6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&m.covariance);
        if self.cfg.odometry.is_some() {
            // The wheels' errors, unknown yet.
            p[(3, 3)] = ODOMETRY_SCALE_SIGMA * ODOMETRY_SCALE_SIGMA;
            p[(4, 4)] = ODOMETRY_BIAS_SIGMA * ODOMETRY_BIAS_SIGMA;
            p[(5, 5)] = 1.0;
            self.odometry_velocity = Vector3::zeros();
        } else {
            let (sv, sw) = (self.cfg.initial_speed_sigma, self.cfg.initial_yaw_rate_sigma);
            p[(3, 3)] = sv * sv;
            p[(4, 4)] = sv * sv;
            p[(5, 5)] = sw * sw;
        }
        self.state = Some((t, x, p));
        self.last_measured_t = t;
        self.rejected.clear();
        Filtered {
            state: self.reported(&x),
            covariance: m.covariance,
            source: Source::Measured,
            rejected_measurement: false,
        }
    }

    /// The pose at `t`, from this frame's measurement if it has one.
    pub fn process(&mut self, t: f64, measurement: Option<&Measurement>) -> Result<Filtered, FilterError> {
        self.process_with(t, None, measurement)
    }

    /// The pose at `t`, moved from the last frame's by `odometry` (the
    /// wheels' step since it) when the filter is set up for odometry and
    /// the step is given, by the constant-velocity model otherwise; then
    /// fused with this frame's measurement if it has one.
    pub fn process_with(
        &mut self,
        t: f64,
        odometry: Option<&OdometryStep>,
        measurement: Option<&Measurement>,
    ) -> Result<Filtered, FilterError> {
        let Some((t0, x0, p0)) = self.state else {
            return match measurement {
                Some(m) => Ok(self.start(t, m)),
                None => Err(FilterError::NotStarted),
            };
        };
        if t < t0 {
            return Err(FilterError::TimeReversed(t, t0));
        }
        let Some((x, p, wheels)) = self.prior(t, (t0, x0, p0), odometry) else {
            return match measurement {
                Some(m) => Ok(self.start(t, m)),
                None => Err(FilterError::Lost(t - self.last_measured_t, self.cfg.max_bridge_s)),
            };
        };
        let Some(m) = measurement else {
            self.state = Some((t, x, p));
            if let Some(o) = wheels {
                // Dead reckoning goes on (a lamp ahead is checked against
                // it), but a pose this uncertain is not given.
                let sigma = Self::position_sigma(&p);
                if sigma > o.max_sigma_m {
                    return Err(FilterError::TooUncertain(sigma, o.max_sigma_m));
                }
            }
            return Ok(Filtered {
                state: self.reported(&x),
                covariance: p.fixed_view::<3, 3>(0, 0).into_owned(),
                source: if wheels.is_some() {
                    Source::Odometry
                } else {
                    Source::Predicted
                },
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
            if m.redundant {
                // Strong on its own: the robot was moved, the filter
                // follows.
                return Ok(self.relock(t, m));
            }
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
                state: self.reported(&x),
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
            state: self.reported(&x),
            covariance: p.fixed_view::<3, 3>(0, 0).into_owned(),
            source: Source::Measured,
            rejected_measurement: false,
        })
    }

    /// The pose at `t` from a single lamp: predicted as
    /// [`PoseFilter::process_with`] does, then fused with the lamp's fix
    /// (which needs the heading the prediction carries, so a filter that
    /// has not started or is lost cannot use it). A fix beyond the gate is
    /// left out, and the prediction reported with an uncertainty that
    /// reaches it: a lamp's identity is checked against the pose.
    pub fn process_lamp(
        &mut self,
        t: f64,
        odometry: Option<&OdometryStep>,
        fix: &LampFix,
    ) -> Result<Filtered, FilterError> {
        let Some((t0, x0, p0)) = self.state else {
            return Err(FilterError::NotStarted);
        };
        if t < t0 {
            return Err(FilterError::TimeReversed(t, t0));
        }
        let Some((x, p, wheels)) = self.prior(t, (t0, x0, p0), odometry) else {
            return Err(FilterError::Lost(t - self.last_measured_t, self.cfg.max_bridge_s));
        };
        let (r, dr) = rot2(x[2]);
        let along = r * fix.level_ray;
        let predicted = Vector2::new(x[0], x[1]) + fix.height_m * along;
        let innovation = fix.lamp_xy - predicted;
        let mut h = nalgebra::Matrix2x6::<f64>::zeros();
        h[(0, 0)] = 1.0;
        h[(1, 1)] = 1.0;
        let d_yaw = fix.height_m * dr * fix.level_ray;
        h[(0, 2)] = d_yaw.x;
        h[(1, 2)] = d_yaw.y;
        let noise = Matrix2::identity() * (fix.height_m * fix.ray_sigma).powi(2)
            + along * along.transpose() * fix.height_sigma_m.powi(2);
        let innovation_cov = h * p * h.transpose() + noise;
        // A singular innovation covariance fails the gate.
        let s_inv = innovation_cov.try_inverse().unwrap_or_else(Matrix2::zeros);
        let chi2 = if s_inv == Matrix2::zeros() {
            f64::INFINITY
        } else {
            (innovation.transpose() * s_inv * innovation)[(0, 0)]
        };
        self.state = Some((t, x, p));
        if !(chi2 <= LAMP_GATE_CHI2) {
            // Not the lamp the pose expects there (a wrong ID, a
            // reflection), or the pose is wrong: either may be.
            let mut cov = p.fixed_view::<3, 3>(0, 0).into_owned();
            let spread = innovation * innovation.transpose();
            for i in 0..2 {
                for j in 0..2 {
                    cov[(i, j)] += spread[(i, j)];
                }
            }
            return Ok(Filtered {
                state: self.reported(&x),
                covariance: cov,
                source: if wheels.is_some() {
                    Source::Odometry
                } else {
                    Source::Predicted
                },
                rejected_measurement: true,
            });
        }
        let k: nalgebra::Matrix6x2<f64> = p * h.transpose() * s_inv;
        let mut x = x + k * innovation;
        wrap_state(&mut x);
        let i_kh = Matrix6::identity() - k * h;
        let p = i_kh * p * i_kh.transpose() + k * noise * k.transpose();
        self.state = Some((t, x, p));
        self.last_measured_t = t;
        self.rejected.clear();
        Ok(Filtered {
            state: self.reported(&x),
            covariance: p.fixed_view::<3, 3>(0, 0).into_owned(),
            source: Source::OneLamp,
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
            redundant: false,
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

    #[test]
    fn odometry_carries_the_pose_through_a_dark_stretch_and_gives_up_honestly() {
        // A robot driving a circle at 0.8 m/s, 0.4 rad/s, its camera 0.2 m
        // ahead of the wheels; the wheels read 1.5 % long and turn 0.003
        // rad/s too fast. Lamps for 2 s, then none.
        let o = OdometryConfig {
            camera_offset_m: [0.2, 0.0],
            ..OdometryConfig::default()
        };
        let cfg = FilterConfig {
            odometry: Some(o),
            ..FilterConfig::default()
        };
        let mut f = PoseFilter::new(cfg).unwrap();
        let (v, w, dt) = (0.8, 0.4, 0.1);
        let truth = |t: f64| {
            // The wheels' point on a circle of radius v / w about (0, v / w).
            let (yaw, r) = (w * t, v / w);
            let base = Vector2::new(r * yaw.sin(), r - r * yaw.cos());
            let cam = base + Vector2::new(yaw.cos(), yaw.sin()) * 0.2;
            (cam, yaw)
        };
        let step = |t0: f64, t1: f64| {
            // The chord in the robot's frame at t0, read by biased wheels.
            let (a0, a1) = (w * t0, w * t1);
            let r = v / w;
            let d = Vector2::new(r * (a1.sin() - a0.sin()), r * (a0.cos() - a1.cos()));
            let (s0, c0) = a0.sin_cos();
            OdometryStep {
                forward_m: 1.015 * (c0 * d.x + s0 * d.y),
                left_m: 1.015 * (-s0 * d.x + c0 * d.y),
                turn_rad: (w + 0.003) * (t1 - t0),
            }
        };
        let mut worst_z: f64 = 0.0;
        let mut given = 0;
        for k in 0..200 {
            let t = f64::from(k) * dt;
            let (cam, yaw) = truth(t);
            let m = (k < 20).then(|| Measurement {
                pose: Vector3::new(cam.x, cam.y, yaw),
                covariance: Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 1e-6)),
                redundant: false,
            });
            let odo = (k > 0).then(|| step(t - dt, t));
            match f.process_with(t, odo.as_ref(), m.as_ref()) {
                Ok(out) => {
                    assert_eq!(out.source, if k < 20 { Source::Measured } else { Source::Odometry });
                    let e = Vector2::new(out.state[0] - cam.x, out.state[1] - cam.y);
                    let c = out.covariance.fixed_view::<2, 2>(0, 0).into_owned();
                    let z = (e.transpose() * c.try_inverse().unwrap() * e)[(0, 0)].sqrt();
                    worst_z = worst_z.max(z);
                    given += 1;
                }
                Err(FilterError::TooUncertain(sigma, max)) => {
                    assert!(k > 20 && sigma > max);
                }
                Err(e) => panic!("{e}"),
            }
        }
        // Dead-reckoned for a while, never more than 3 sigma off, and then
        // refused rather than guessed.
        assert!(given > 40 && given < 200, "{given} poses given");
        assert!(worst_z < 3.0, "a dead-reckoned pose {worst_z:.1} sigma off");
    }

    #[test]
    fn one_lamp_fixes_the_position_with_the_carried_heading_and_a_wrong_one_is_refused() {
        let mut f = PoseFilter::new(FilterConfig::default()).unwrap();
        for k in 0..10 {
            f.process(f64::from(k) * 0.1, Some(&m(1.0, 2.0, 0.5, 0.002))).unwrap();
        }
        // The camera 2.5 m under a lamp at (1.6, 2.3): the ray to it in the
        // camera's frame, turned back by the heading.
        let (h, yaw) = (2.5, 0.5f64);
        let (s, c) = yaw.sin_cos();
        let offset = Vector2::new(0.6, 0.3) / h;
        let level_ray = Vector2::new(c * offset.x + s * offset.y, -s * offset.x + c * offset.y);
        let fix = |lamp_xy: Vector2<f64>| LampFix {
            lamp_xy,
            height_m: h,
            height_sigma_m: 0.005,
            level_ray,
            ray_sigma: 0.001,
        };
        // A stretch of one lamp only: fixed each frame, not drifting (the
        // robot stands still).
        for k in 10..40 {
            let out = f
                .process_lamp(f64::from(k) * 0.1, None, &fix(Vector2::new(1.6, 2.3)))
                .unwrap();
            assert_eq!(out.source, Source::OneLamp);
            assert!(
                (out.state[0] - 1.0).abs() < 0.01 && (out.state[1] - 2.0).abs() < 0.01,
                "{:?}",
                out.state
            );
            // One lamp shows the heading only weakly: without odometry its
            // uncertainty grows much as the motion model says, and the
            // position's with it (the lamp is 0.67 m off the vertical).
            assert!(out.covariance[(0, 0)].is_finite() && out.covariance[(0, 0)] > 0.0);
        }
        // A lamp 1 m from where the pose puts it: refused, and the pose
        // reported no surer than the gap.
        let out = f.process_lamp(4.0, None, &fix(Vector2::new(2.6, 2.3))).unwrap();
        assert!(out.rejected_measurement && out.source == Source::Predicted);
        assert!(out.covariance[(0, 0)].sqrt() >= 0.99);
        // Without a track there is no heading to fix from.
        let mut fresh = PoseFilter::new(FilterConfig::default()).unwrap();
        assert_eq!(
            fresh.process_lamp(0.0, None, &fix(Vector2::new(1.6, 2.3))),
            Err(FilterError::NotStarted)
        );
    }

    #[test]
    fn a_jump_three_lamps_agree_on_is_followed_at_once_and_the_wheels_errors_kept() {
        let cfg = FilterConfig {
            odometry: Some(OdometryConfig::default()),
            ..FilterConfig::default()
        };
        let mut f = PoseFilter::new(cfg).unwrap();
        let still = OdometryStep {
            forward_m: 0.0,
            left_m: 0.0,
            turn_rad: 0.0,
        };
        for k in 0..10 {
            f.process_with(f64::from(k) * 0.1, Some(&still), Some(&m(1.0, 1.0, 0.0, 0.002)))
                .unwrap();
        }
        let wheels_sd = f.state.unwrap().2[(3, 3)].sqrt();
        // Lifted and put down 2 m away, turned: the wheels saw nothing.
        let jump = Measurement {
            redundant: true,
            ..m(3.0, 1.0, 1.2, 0.002)
        };
        let out = f.process_with(1.0, Some(&still), Some(&jump)).unwrap();
        assert_eq!(out.source, Source::Measured);
        assert!((out.state[0] - 3.0).abs() < 1e-9 && (out.state[2] - 1.2).abs() < 1e-9);
        assert!(out.covariance[(0, 0)].sqrt() < 0.01);
        assert_eq!(
            f.state.unwrap().2[(3, 3)].sqrt(),
            wheels_sd,
            "what the wheels showed is kept"
        );
        // Two lamps alone do not move it: an outlier until three agree.
        let two = m(5.0, 1.0, 1.2, 0.002);
        let out = f.process_with(1.1, Some(&still), Some(&two)).unwrap();
        assert!(out.rejected_measurement && (out.state[0] - 3.0).abs() < 0.01);
    }
}
