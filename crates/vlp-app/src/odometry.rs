//! The robot's own sensors on the frames' clock: wheel odometry (contract
//! §7) interpolated at the frames' times, and the robot's step between two
//! frames as the pose filter takes it; an IMU's roll and pitch at a
//! frame's time.

use vlp_core::normalize_angle;
use vlp_core::sensors::OdometryRecord;
use vlp_filter::OdometryStep;

/// The samples around `t` in time-ordered `samples` and the fraction of
/// the way from the first to the second (a sample exactly at `t` is both,
/// at 0); `None` outside them: a sensor is interpolated, never
/// extrapolated.
fn bracket<S>(samples: &[S], t: f64, time: impl Fn(&S) -> f64) -> Option<(&S, &S, f64)> {
    let i = samples.partition_point(|s| time(s) < t);
    let b = samples.get(i)?;
    if time(b) == t {
        return Some((b, b, 0.0));
    }
    let a = samples.get(i.checked_sub(1)?)?;
    Some((a, b, (t - time(a)) / (time(b) - time(a))))
}

/// The angle the fraction `f` of the way from `a` to `b` the short way.
fn between_angles(a: f64, b: f64, f: f64) -> f64 {
    normalize_angle(a + f * normalize_angle(b - a))
}

/// The turn from `y0` at `t0` to `y1` at `t1` through the time-ordered
/// `samples` between (their yaws `yaw(s)`): each sample's turn is small,
/// and between frames the turns add up (a sum of wrapped differences, not
/// one wrapped difference: a full turn is one, not none).
fn summed_turn<S>(
    samples: &[S],
    [t0, t1]: [f64; 2],
    [y0, y1]: [f64; 2],
    time: impl Fn(&S) -> f64,
    yaw: impl Fn(&S) -> f64,
) -> f64 {
    let i0 = samples.partition_point(|s| time(s) <= t0);
    let i1 = samples.partition_point(|s| time(s) < t1);
    let mut turn = 0.0;
    let mut last = y0;
    for s in &samples[i0..i1.max(i0)] {
        turn += normalize_angle(yaw(s) - last);
        last = yaw(s);
    }
    turn + normalize_angle(y1 - last)
}

/// An odometry file's samples, time-ordered (as the reader checks).
#[derive(Debug, Clone)]
pub struct OdometryTrack {
    records: Vec<OdometryRecord>,
}

impl OdometryTrack {
    /// The samples, in time order.
    pub fn new(records: Vec<OdometryRecord>) -> Self {
        Self { records }
    }

    /// A sample heard live, put in its place by time (a sample of a time
    /// already held replaces it): samples are matched to frames by their
    /// stamps, never by the order they arrive in.
    pub fn insert(&mut self, record: OdometryRecord) {
        let i = self.records.partition_point(|r| r.t < record.t);
        match self.records.get_mut(i) {
            Some(r) if r.t == record.t => *r = record,
            _ => self.records.insert(i, record),
        }
    }

    /// Forgets the samples no frame at `t` or later needs: those before the
    /// last one at or before `t`.
    pub fn forget_before(&mut self, t: f64) {
        let keep = self.records.partition_point(|r| r.t <= t).saturating_sub(1);
        self.records.drain(..keep);
    }

    /// The newest sample's time.
    pub fn newest(&self) -> Option<f64> {
        self.records.last().map(|r| r.t)
    }

    /// The odometry's pose `[x, y, yaw]` at `t`, interpolated between the
    /// samples around it; `None` outside them (never extrapolated).
    pub fn pose_at(&self, t: f64) -> Option<[f64; 3]> {
        let (a, b, f) = bracket(&self.records, t, |r| r.t)?;
        Some([
            a.x + f * (b.x - a.x),
            a.y + f * (b.y - a.y),
            between_angles(a.yaw, b.yaw, f),
        ])
    }

    /// The robot's step from `t0` to `t1`: the displacement in its frame at
    /// `t0` and its turn. `None` where the samples do not cover both.
    pub fn step(&self, t0: f64, t1: f64) -> Option<OdometryStep> {
        let (a, b) = (self.pose_at(t0)?, self.pose_at(t1)?);
        let (s, c) = a[2].sin_cos();
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let turn = summed_turn(&self.records, [t0, t1], [a[2], b[2]], |r| r.t, |r| r.yaw);
        Some(OdometryStep {
            forward_m: c * dx + s * dy,
            left_m: -s * dx + c * dy,
            turn_rad: turn,
        })
    }
}

/// An IMU file's samples as roll and pitch, time-ordered.
#[derive(Debug, Clone)]
pub struct ImuTrack {
    /// `(t, roll, pitch, yaw)`, radians.
    tilts: Vec<(f64, f64, f64, f64)>,
}

impl ImuTrack {
    /// The samples, in time order: the roll, pitch and yaw of each
    /// orientation (its yaw is off the world's by an unknown offset that
    /// drifts: only its changes are used, by [`ImuTrack::turn`]).
    pub fn new(records: &[vlp_core::sensors::ImuRecord]) -> Self {
        let tilts = records
            .iter()
            .map(|r| {
                let [x, y, z, w] = r.orientation;
                let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                let (roll, pitch, yaw) = q.euler_angles();
                (r.t, roll, pitch, yaw)
            })
            .collect();
        Self { tilts }
    }

    /// A sample heard live, put in its place by time (as
    /// [`OdometryTrack::insert`]).
    pub fn insert(&mut self, record: &vlp_core::sensors::ImuRecord) {
        let Some(&tilt) = Self::new(std::slice::from_ref(record)).tilts.first() else {
            return;
        };
        let i = self.tilts.partition_point(|s| s.0 < tilt.0);
        match self.tilts.get_mut(i) {
            Some(s) if s.0 == tilt.0 => *s = tilt,
            _ => self.tilts.insert(i, tilt),
        }
    }

    /// Forgets the samples no frame at `t` or later needs.
    pub fn forget_before(&mut self, t: f64) {
        let keep = self.tilts.partition_point(|s| s.0 <= t).saturating_sub(1);
        self.tilts.drain(..keep);
    }

    /// Roll and pitch at `t`, radians, interpolated; `None` outside the
    /// samples.
    pub fn tilt_at(&self, t: f64) -> Option<[f64; 2]> {
        let (a, b, f) = bracket(&self.tilts, t, |s| s.0)?;
        Some([a.1 + f * (b.1 - a.1), a.2 + f * (b.2 - a.2)])
    }

    /// The IMU's turn from `t0` to `t1`, radians (its yaw's wrapped changes
    /// summed, so that a full turn is one); `None` where the samples do
    /// not cover both.
    pub fn turn(&self, t0: f64, t1: f64) -> Option<f64> {
        let yaw_at = |t: f64| {
            let (a, b, f) = bracket(&self.tilts, t, |s| s.0)?;
            Some(between_angles(a.3, b.3, f))
        };
        let ends = [yaw_at(t0)?, yaw_at(t1)?];
        Some(summed_turn(&self.tilts, [t0, t1], ends, |s| s.0, |s| s.3))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn record(t: f64, x: f64, y: f64, yaw: f64) -> OdometryRecord {
        OdometryRecord {
            t,
            x,
            y,
            yaw,
            vx: None,
            wz: None,
        }
    }

    #[test]
    fn steps_are_in_the_robot_s_frame_and_turns_add_up_across_the_wrap() {
        let track = OdometryTrack::new(vec![
            record(0.0, 0.0, 0.0, 3.0),
            record(1.0, -1.0, 0.0, 3.1),
            record(2.0, -2.0, 0.0, -3.1),
            record(3.0, -3.0, 0.0, -3.0),
        ]);
        assert!(track.pose_at(-0.1).is_none() && track.pose_at(3.1).is_none());
        let p = track.pose_at(1.5).unwrap();
        assert!((p[0] + 1.5).abs() < 1e-12);
        // Through pi: 3.05 -> -3.05 is a turn of 0.18, not of -6.1.
        let s = track.step(0.5, 2.5).unwrap();
        assert!((s.turn_rad - (2.0 * std::f64::consts::PI - 6.1)).abs() < 1e-9, "{s:?}");
        // Driving towards -x while facing about pi: forward.
        assert!(s.forward_m > 1.9 && s.left_m.abs() < 0.2, "{s:?}");
        assert!(track.step(2.5, 3.5).is_none());
    }

    #[test]
    fn samples_heard_out_of_order_are_matched_by_their_stamps() {
        let mut live = OdometryTrack::new(Vec::new());
        for r in [
            record(0.2, 0.2, 0.0, 0.0),
            record(0.0, 0.0, 0.0, 0.0),
            record(0.1, 0.1, 0.0, 0.0),
            record(0.1, 0.1, 0.0, 0.0),
        ] {
            live.insert(r);
        }
        assert_eq!(live.records.iter().map(|r| r.t).collect::<Vec<_>>(), [0.0, 0.1, 0.2]);
        assert!((live.step(0.05, 0.15).unwrap().forward_m - 0.1).abs() < 1e-12);
        // What a frame at 0.15 or later needs stays.
        live.forget_before(0.15);
        assert_eq!(live.records.len(), 2);
        assert!(live.pose_at(0.15).is_some() && live.newest() == Some(0.2));
    }

    #[test]
    fn an_imu_gives_roll_and_pitch_whatever_its_yaw() {
        let imu = |t: f64, roll: f64, pitch: f64, yaw: f64| {
            let q = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            vlp_core::sensors::ImuRecord {
                t,
                orientation: [q.i, q.j, q.k, q.w],
                angular_velocity: [0.0; 3],
            }
        };
        let track = ImuTrack::new(&[imu(0.0, 0.01, -0.05, 2.0), imu(0.1, 0.03, -0.03, -2.5)]);
        let [roll, pitch] = track.tilt_at(0.05).unwrap();
        assert!(
            (roll - 0.02).abs() < 1e-9 && (pitch + 0.04).abs() < 1e-9,
            "{roll} {pitch}"
        );
        assert!(track.tilt_at(0.2).is_none());
    }
}
