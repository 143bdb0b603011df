//! Rigid transforms and the odometry buffer behind `map -> odom` (REP 105).
//!
//! A localiser that runs beside wheel odometry must not publish `map ->
//! base_link`: `base_link` already has a parent, `odom`, and a tf tree
//! gives each frame one parent. It publishes the correction instead,
//! `map_from_odom = map_from_base(t) * inverse(odom_from_base(t))`, with
//! `odom_from_base` read from the odometry's own `/tf` at the image's
//! time `t`. [`OdomBuffer`] keeps the last seconds of `odom -> base_link`
//! and answers at `t` by interpolation between the two samples around it,
//! never by extrapolation: a pose whose time the odometry has not reached
//! yet waits ([`Lookup::Later`]), one older than the buffer is dropped.
//!
//! Conventions: `a_from_b` maps coordinates in frame `b` to frame `a`
//! (translation in metres, then a unit quaternion x, y, z, w), as a ROS
//! `TransformStamped` with parent `a` and child `b` holds it.

use std::collections::VecDeque;

use crate::msg::{Pose, TfMessage};

/// A rigid transform: `p_a = rotation * p_b + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Metres.
    pub translation: [f64; 3],
    /// Unit quaternion (x, y, z, w).
    pub rotation: [f64; 4],
}

impl Default for Rigid {
    fn default() -> Self {
        Self {
            translation: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        }
    }
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl Rigid {
    /// A pose on the floor: position and yaw about +z.
    pub fn from_position_yaw(position: [f64; 3], yaw: f64) -> Self {
        let pose = Pose::from_position_yaw(position, yaw);
        Self {
            translation: pose.position,
            rotation: pose.orientation,
        }
    }

    /// From a message's pose, the quaternion normalised; `None` if it is
    /// not finite or has no length (a transform nobody can apply).
    pub fn from_pose(pose: &Pose) -> Option<Self> {
        let q = pose.orientation;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let finite = pose.position.iter().chain(&q).all(|v| v.is_finite());
        if !finite || norm < 1e-9 {
            return None;
        }
        Some(Self {
            translation: pose.position,
            rotation: q.map(|v| v / norm),
        })
    }

    /// As a message's pose.
    pub fn to_pose(&self) -> Pose {
        Pose {
            position: self.translation,
            orientation: self.rotation,
        }
    }

    /// Rotates a vector: `v + 2w (u x v) + 2 u x (u x v)`.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.rotation;
        let u = [x, y, z];
        let t = cross(u, v).map(|c| 2.0 * c);
        let ut = cross(u, t);
        [0, 1, 2].map(|i| v[i] + w * t[i] + ut[i])
    }

    /// `self * other`: first `other`, then `self`.
    pub fn then_from(&self, other: &Rigid) -> Rigid {
        let [ax, ay, az, aw] = self.rotation;
        let [bx, by, bz, bw] = other.rotation;
        let rotation = [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ];
        let moved = self.rotate(other.translation);
        Rigid {
            translation: [0, 1, 2].map(|i| self.translation[i] + moved[i]),
            rotation,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Rigid {
        let [x, y, z, w] = self.rotation;
        let conj = Rigid {
            translation: [0.0; 3],
            rotation: [-x, -y, -z, w],
        };
        let back = conj.rotate(self.translation);
        Rigid {
            translation: back.map(|v| -v),
            rotation: conj.rotation,
        }
    }

    /// Yaw about +z of the rotation (for a floor pose, its heading).
    pub fn yaw(&self) -> f64 {
        let [x, y, z, w] = self.rotation;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    /// Between `self` (s = 0) and `other` (s = 1): the translation linearly,
    /// the rotation along the shorter arc (normalised linear interpolation,
    /// which is exact enough for samples of odometry a few milliseconds
    /// apart).
    pub fn interpolate(&self, other: &Rigid, s: f64) -> Rigid {
        let dot: f64 = self.rotation.iter().zip(&other.rotation).map(|(a, b)| a * b).sum();
        let sign = if dot < 0.0 { -1.0 } else { 1.0 };
        let mut q = [0, 1, 2, 3].map(|i| (1.0 - s) * self.rotation[i] + s * sign * other.rotation[i]);
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 1e-12 {
            q = q.map(|v| v / norm);
        }
        Rigid {
            translation: [0, 1, 2].map(|i| (1.0 - s) * self.translation[i] + s * other.translation[i]),
            rotation: q,
        }
    }
}

/// What [`OdomBuffer::lookup`] found at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lookup {
    /// `odom_from_base` at that time.
    Found(Rigid),
    /// The odometry has not reached that time yet: ask again later.
    Later,
    /// The time is before the oldest sample kept (or nothing has come and
    /// the time is too old to wait for): it will never be answered.
    Never,
}

/// The last seconds of the odometry's `odom -> base_link` from `/tf`.
#[derive(Debug, Clone)]
pub struct OdomBuffer {
    parent: String,
    child: String,
    window_s: f64,
    samples: VecDeque<(f64, Rigid)>,
    rejected: u64,
}

impl OdomBuffer {
    /// Keeps `parent -> child` transforms (the odometry's frame and the
    /// robot's base) for `window_s` seconds of their stamps.
    pub fn new(parent: &str, child: &str, window_s: f64) -> Self {
        Self {
            parent: parent.trim_start_matches('/').to_owned(),
            child: child.trim_start_matches('/').to_owned(),
            window_s,
            samples: VecDeque::new(),
            rejected: 0,
        }
    }

    /// Takes this buffer's transforms from a `/tf` message (any others are
    /// ignored); returns how many it took. Unusable ones (not finite, zero
    /// quaternion) are counted in [`rejected`](Self::rejected). A stamp
    /// more than the window behind the newest (a bag played again, a robot
    /// restarted) starts the buffer over.
    pub fn insert(&mut self, msg: &TfMessage) -> usize {
        let mut taken = 0;
        for tf in &msg.transforms {
            if tf.header.frame_id.trim_start_matches('/') != self.parent
                || tf.child_frame_id.trim_start_matches('/') != self.child
            {
                continue;
            }
            let t = tf.header.stamp.as_secs();
            let Some(rigid) = Rigid::from_pose(&tf.transform).filter(|_| t.is_finite()) else {
                self.rejected += 1;
                continue;
            };
            if self.samples.back().is_some_and(|&(last, _)| t < last - self.window_s) {
                self.samples.clear();
            }
            // In order of stamps (messages from two publishers, or a late
            // one, can arrive out of order); a repeated stamp replaces.
            let at = self.samples.partition_point(|&(s, _)| s < t);
            match self.samples.get_mut(at) {
                Some(same) if same.0 == t => same.1 = rigid,
                _ => self.samples.insert(at, (t, rigid)),
            }
            taken += 1;
        }
        if let Some(&(newest, _)) = self.samples.back() {
            while self.samples.front().is_some_and(|&(s, _)| s < newest - self.window_s) {
                self.samples.pop_front();
            }
        }
        taken
    }

    /// Transforms that could not be used.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The newest sample's stamp.
    pub fn newest(&self) -> Option<f64> {
        self.samples.back().map(|&(t, _)| t)
    }

    /// `odom_from_base` at `t`, interpolated between the samples around it.
    pub fn lookup(&self, t: f64) -> Lookup {
        let (Some(&(first, _)), Some(&(last, newest))) = (self.samples.front(), self.samples.back()) else {
            return Lookup::Later;
        };
        if t > last {
            return Lookup::Later;
        }
        if t == last {
            return Lookup::Found(newest);
        }
        if t < first {
            return Lookup::Never;
        }
        let after = self.samples.partition_point(|&(s, _)| s <= t);
        match (
            after.checked_sub(1).and_then(|i| self.samples.get(i)),
            self.samples.get(after),
        ) {
            (Some(&(t0, a)), Some(&(t1, b))) if t1 > t0 => Lookup::Found(a.interpolate(&b, (t - t0) / (t1 - t0))),
            (Some(&(_, a)), _) => Lookup::Found(a),
            _ => Lookup::Never,
        }
    }
}

/// `map_from_odom` from the localiser's `map_from_base` and the
/// odometry's `odom_from_base` at the same time.
pub fn map_from_odom(map_from_base: &Rigid, odom_from_base: &Rigid) -> Rigid {
    map_from_base.then_from(&odom_from_base.inverse())
}

/// The `map -> odom` corrections of a stream of poses: each pose waits
/// until the odometry has reached its time, then gives `map_from_odom` at
/// that time. A pose the odometry cannot answer (older than its buffer, or
/// still unanswered `max_wait_s` of stream time later) is dropped and
/// counted: no correction is better than one from the wrong time.
#[derive(Debug, Clone)]
pub struct OdomCorrection {
    odometry: OdomBuffer,
    pending: VecDeque<(f64, Rigid)>,
    max_wait_s: f64,
    dropped: u64,
}

/// Poses kept waiting at most (a camera at 30 frames/s over a second).
const MAX_PENDING: usize = 64;

impl OdomCorrection {
    /// Corrections for `odom_frame -> robot_frame` odometry.
    pub fn new(odom_frame: &str, robot_frame: &str, max_wait_s: f64) -> Self {
        Self {
            // Twice the wait, so that a pose that waited can still be
            // bracketed by the samples around it.
            odometry: OdomBuffer::new(odom_frame, robot_frame, (2.0 * max_wait_s).max(1.0)),
            pending: VecDeque::new(),
            max_wait_s,
            dropped: 0,
        }
    }

    /// Takes the odometry from a `/tf` message; how many transforms it took.
    pub fn odometry(&mut self, msg: &TfMessage) -> usize {
        self.odometry.insert(msg)
    }

    /// The odometry buffer.
    pub fn buffer(&self) -> &OdomBuffer {
        &self.odometry
    }

    /// A new pose of the base in `map` at `t`.
    pub fn pose(&mut self, t: f64, map_from_base: Rigid) {
        if self.pending.back().is_some_and(|&(last, _)| t < last) {
            // Time went back: the older poses will not be answered now.
            self.dropped += self.pending.len() as u64;
            self.pending.clear();
        }
        if self.pending.len() == MAX_PENDING {
            self.pending.pop_front();
            self.dropped += 1;
        }
        self.pending.push_back((t, map_from_base));
    }

    /// The corrections now answerable, oldest first, as `(t, map_from_odom)`;
    /// `now` is the newest pose's time (the stream's clock).
    pub fn ready(&mut self, now: f64) -> Vec<(f64, Rigid)> {
        let mut out = Vec::new();
        while let Some(&(t, map_from_base)) = self.pending.front() {
            match self.odometry.lookup(t) {
                Lookup::Found(odom_from_base) => {
                    out.push((t, map_from_odom(&map_from_base, &odom_from_base)));
                }
                Lookup::Later if now - t <= self.max_wait_s => break,
                Lookup::Later | Lookup::Never => self.dropped += 1,
            }
            self.pending.pop_front();
        }
        out
    }

    /// Poses dropped without a correction.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]
    use super::*;
    use crate::msg::{Header, Time, TransformStamped};
    use proptest::prelude::*;

    fn close(a: &Rigid, b: &Rigid, tol: f64) -> bool {
        let dot: f64 = a.rotation.iter().zip(&b.rotation).map(|(x, y)| x * y).sum();
        a.translation
            .iter()
            .zip(&b.translation)
            .all(|(x, y)| (x - y).abs() < tol)
            && dot.abs() > 1.0 - tol
    }

    fn tf(parent: &str, child: &str, t: f64, pose: Rigid) -> TfMessage {
        TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: Time::from_secs(t),
                    frame_id: parent.into(),
                },
                child_frame_id: child.into(),
                transform: pose.to_pose(),
            }],
        }
    }

    #[test]
    fn a_worked_correction() {
        // The odometry has drifted: it puts the robot at (1, 0) facing +x
        // where the lamps see it at (3, 2) facing +y. Then map -> odom
        // turns by 90 degrees and moves the odometry's origin to (3, 1).
        let map_from_base = Rigid::from_position_yaw([3.0, 2.0, 0.0], std::f64::consts::FRAC_PI_2);
        let odom_from_base = Rigid::from_position_yaw([1.0, 0.0, 0.0], 0.0);
        let c = map_from_odom(&map_from_base, &odom_from_base);
        assert!((c.yaw() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!(
            (c.translation[0] - 3.0).abs() < 1e-12 && (c.translation[1] - 1.0).abs() < 1e-12,
            "{c:?}"
        );
        // And the chain gives the lamps' pose back.
        assert!(close(&c.then_from(&odom_from_base), &map_from_base, 1e-12));
    }

    #[test]
    fn lookup_interpolates_waits_and_gives_up() {
        let mut b = OdomBuffer::new("odom", "base_link", 2.0);
        let odom = |t, x, yaw| tf("odom", "base_link", t, Rigid::from_position_yaw([x, 0.0, 0.0], yaw));
        assert_eq!(b.lookup(1.0), Lookup::Later);
        b.insert(&odom(1.0, 0.0, 0.0));
        b.insert(&odom(1.1, 0.1, 0.2));
        // Others' transforms are not odometry.
        assert_eq!(b.insert(&tf("map", "odom", 1.2, Rigid::default())), 0);
        assert_eq!(b.insert(&tf("odom", "camera", 1.2, Rigid::default())), 0);
        let Lookup::Found(mid) = b.lookup(1.05) else {
            panic!("no answer between two samples")
        };
        assert!(
            (mid.translation[0] - 0.05).abs() < 1e-9 && (mid.yaw() - 0.1).abs() < 1e-9,
            "{mid:?}"
        );
        assert_eq!(b.lookup(1.15), Lookup::Later);
        assert_eq!(b.lookup(0.9), Lookup::Never);
        // A later sample answers the waiting time; the window drops the old.
        b.insert(&odom(3.5, 1.0, 0.0));
        assert_eq!(b.lookup(1.05), Lookup::Never);
        assert!(matches!(b.lookup(3.5), Lookup::Found(_)));
        // A bag played again: time far behind starts the buffer over.
        b.insert(&tf("odom", "base_link", 0.5, Rigid::default()));
        assert_eq!(b.newest(), Some(0.5));
        // A transform nobody can apply is counted, not kept.
        let mut bad = tf("odom", "base_link", 0.6, Rigid::default());
        bad.transforms[0].transform.orientation = [0.0; 4];
        assert_eq!(b.insert(&bad), 0);
        assert_eq!(b.rejected(), 1);
    }

    #[test]
    fn corrections_wait_for_their_odometry() {
        let drift = Rigid::from_position_yaw([0.5, -0.2, 0.0], 0.3);
        let truth = |t: f64| Rigid::from_position_yaw([t, 0.1 * t, 0.0], 0.05 * t);
        let mut c = OdomCorrection::new("odom", "base_link", 0.5);
        // A pose before any odometry waits; odometry a little later in
        // time brackets it, and the correction is the drift's inverse.
        c.pose(1.0, truth(1.0));
        assert!(c.ready(1.0).is_empty());
        for t in [0.98, 1.02] {
            c.odometry(&tf("odom", "base_link", t, drift.then_from(&truth(t))));
        }
        let [(t, m)] = c.ready(1.0)[..] else {
            panic!("the pose was not answered")
        };
        assert_eq!(t, 1.0);
        // Linear motion interpolates exactly; the small turn nearly so.
        assert!(close(&m, &drift.inverse(), 1e-5), "{m:?} against {:?}", drift.inverse());
        // A pose the odometry never reaches is dropped once it is too old.
        c.pose(1.5, truth(1.5));
        assert!(c.ready(1.5).is_empty());
        assert!(c.ready(2.1).is_empty());
        assert_eq!(c.dropped(), 1);
    }

    fn rigid() -> impl Strategy<Value = Rigid> {
        (
            prop::array::uniform3(-50.0..50.0f64),
            prop::array::uniform4(-1.0..1.0f64)
                .prop_filter("a rotation", |q| q.iter().map(|v| v * v).sum::<f64>() > 0.01),
        )
            .prop_map(|(translation, q)| {
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                Rigid {
                    translation,
                    rotation: q.map(|v| v / n),
                }
            })
    }

    proptest! {
        #[test]
        fn a_transform_and_its_inverse_cancel(a in rigid(), b in rigid(), p in prop::array::uniform3(-10.0..10.0f64)) {
            let back = a.inverse().then_from(&a);
            prop_assert!(close(&back, &Rigid::default(), 1e-9), "{:?}", back);
            // Composition applies right to left, as points see it.
            let apply = |r: &Rigid, p: [f64; 3]| {
                let q = r.rotate(p);
                [0, 1, 2].map(|i| q[i] + r.translation[i])
            };
            let once = apply(&a.then_from(&b), p);
            let twice = apply(&a, apply(&b, p));
            for i in 0..3 {
                prop_assert!((once[i] - twice[i]).abs() < 1e-8, "{:?} {:?}", once, twice);
            }
        }

        #[test]
        fn the_correction_chains_back_to_the_localiser_s_pose(map_base in rigid(), odom_base in rigid()) {
            let c = map_from_odom(&map_base, &odom_base);
            prop_assert!(close(&c.then_from(&odom_base), &map_base, 1e-8));
        }
    }
}
