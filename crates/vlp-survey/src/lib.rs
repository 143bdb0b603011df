//! The lamp map from a drive: every seen lamp's position (x, y and z)
//! estimated jointly with the camera's trajectory, by a sparse nonlinear
//! least squares (a bundle adjustment).
//!
//! The unknowns are each frame's camera pose on the floor (x, y, yaw; the
//! optical centre's height is given) and each lamp's position, but for the
//! control lamps, whose map positions are exact and fix the map's frame.
//! The measurements are:
//! - each lamp's ray in each frame, in the level camera's frame and scaled
//!   to unit height (`Rz(-yaw) (lamp_xy - camera_xy) / (lamp_z - camera_z)`,
//!   as a one-lamp fix takes it), with its own standard deviation;
//! - the odometry's step between two frames (forward, left and the turn, in
//!   the first frame's heading), with its noise;
//! - the nominal map as a prior on each free lamp (`lamp_sigma_m`), which
//!   fixes the frame where there are no control lamps.
//!
//! The odometry's scale and turn-rate bias are unknowns too (its wheels
//! read a few percent long or short, and lamps placed from its steps
//! would be off by as much of their spacing; a bias of a few mrad/s turns
//! a long drive, and lamps in a line with it).
//! Optionally, the camera's principal point (an offset of every ray) and
//! its mount's tilt (a turn of every ray) are unknowns as well: an
//! uncalibrated camera's would shift every lamp by the camera's height
//! times them, in a direction that turns with the robot. So is each
//! frame's tilt, where the rays were levelled by an IMU's roll and pitch.
//!
//! Rays and priors pass through a Huber loss: a sighting of the wrong lamp
//! or a lamp entered 0.3 m off weighs by its distance, not by its square,
//! and does not bend the rest. Levenberg-Marquardt steps solve the normal
//! equations with a sparse Cholesky factorisation (faer's, with its
//! fill-reducing ordering; its symbolic analysis done once); each lamp's
//! standard deviations are the diagonal of the inverse normal matrix's
//! block at the solution.

use std::collections::HashMap;

use faer::Side;
use faer::prelude::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};
use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};
use vlp_core::LampMap;

/// One lamp seen in a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    /// The lamp's LED-ID.
    pub lamp: u16,
    /// The ray to it in the level camera's frame, scaled to unit height.
    pub level_ray: [f64; 2],
    /// Standard deviation of each of the ray's components.
    pub ray_sigma: f64,
}

/// A frame of the drive: where the camera is thought to be at first, and
/// the lamps it sees.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyFrame {
    /// The camera's optical centre on the floor plan and its yaw (x, y in
    /// metres, yaw in radians): the start of the solution.
    pub start: [f64; 3],
    /// The lamps recognised in it.
    pub sightings: Vec<Sighting>,
}

/// The odometry's step of the camera between two frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryLink {
    /// The first frame's index.
    pub from: usize,
    /// The second frame's.
    pub to: usize,
    /// Forward and left (metres, in the first frame's heading) and the
    /// turn (radians).
    pub step: [f64; 3],
    /// Their standard deviations.
    pub sigma: [f64; 3],
    /// The time between the two frames, seconds (what a turn-rate bias
    /// turns the step by).
    pub dt_s: f64,
}

/// The IMU's turn between two frames (its yaw's change: its yaw itself is
/// off the world's by an offset that drifts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingLink {
    /// The first frame's index.
    pub from: usize,
    /// The second frame's.
    pub to: usize,
    /// The turn, radians.
    pub turn_rad: f64,
    /// Its standard deviation, radians.
    pub sigma_rad: f64,
    /// The time between the two frames, seconds (what the gyro's drift
    /// turns it by).
    pub dt_s: f64,
}

/// How a survey is solved.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyConfig {
    /// The camera's optical centre above the floor, metres.
    pub camera_height_m: f64,
    /// Standard deviation of the nominal map's lamp positions, metres (on
    /// each axis).
    pub lamp_sigma_m: f64,
    /// Lamps whose map positions are exact.
    pub control: Vec<u16>,
    /// Where the Huber loss turns linear, in standard deviations.
    pub huber: f64,
    /// Levenberg-Marquardt iterations at most.
    pub max_iterations: usize,
    /// Estimate the odometry's scale (its wheels' distance error) with the
    /// rest: a drive under well-spaced lamps determines it, and a few
    /// percent of it would otherwise place every lamp a few percent of its
    /// spacing off.
    pub odometry_scale: bool,
    /// Estimate the odometry's turn-rate bias (a wheel base off its
    /// nominal, a gyro's bias): over a long drive it turns the whole
    /// trajectory, and with it lamps in a line across their line.
    pub turn_rate_bias: bool,
    /// Estimate the camera's height (from `camera_height_m`): the control
    /// lamps, or the nominal heights, determine it, and a height a
    /// centimetre off moves every lamp a centimetre up or down.
    pub camera_height: bool,
    /// Estimate where the camera sees the vertical: its principal point's
    /// offset (of every ray) and its mount's tilt (a turn of every ray),
    /// which move a ray alike near the optical axis and differ away from
    /// it. A drive that turns (a lawnmower's lanes, out and back)
    /// determines them: they turn with the robot, lamps do not.
    pub vertical: bool,
    /// Each frame's tilt (roll and pitch) as unknowns, with a prior of
    /// this standard deviation, radians: the sightings were levelled by an
    /// IMU's roll and pitch, whose error turns all of a frame's rays
    /// alike. `None`: the frames are level (or levelled exactly).
    pub frame_tilt_sigma_rad: Option<f64>,
}

/// A ray `p` turned by a small rotation `w` about the camera's x and y
/// axes (radians), and the Jacobian of the turned ray by `w` (that of a
/// further small turn: `w` is a few mrad).
fn turned(p: Vector2<f64>, w: [f64; 2]) -> (Vector2<f64>, Matrix2<f64>) {
    let q = nalgebra::Rotation3::new(Vector3::new(w[0], w[1], 0.0)) * Vector3::new(p.x, p.y, 1.0);
    let t = Vector2::new(q.x / q.z, q.y / q.z);
    (
        t,
        Matrix2::new(-t.x * t.y, 1.0 + t.x * t.x, -(1.0 + t.y * t.y), t.x * t.y),
    )
}

/// Standard deviation of the prior on the vertical's offset, radians
/// (about 55 px at the seed's focal length): it only keeps a drive that
/// never turns from leaving the offset free.
const VERTICAL_PRIOR_RAD: f64 = 0.05;

impl Default for SurveyConfig {
    fn default() -> Self {
        Self {
            camera_height_m: 0.0,
            lamp_sigma_m: 0.01,
            control: Vec::new(),
            huber: 3.0,
            max_iterations: 50,
            odometry_scale: true,
            turn_rate_bias: true,
            camera_height: true,
            vertical: false,
            frame_tilt_sigma_rad: None,
        }
    }
}

/// A lamp as the survey found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurveyedLamp {
    /// LED-ID.
    pub id: u16,
    /// Its position, metres (a control lamp's is the map's).
    pub position: [f64; 3],
    /// Standard deviations of x, y and z (zero for a control lamp).
    pub sigma: [f64; 3],
    /// How far it moved from the nominal map, metres.
    pub moved_m: f64,
    /// Frames it was seen in.
    pub sightings: usize,
    /// Of those, sightings beyond 3 Huber widths at the solution
    /// (outliers: another lamp's light, a misread centre).
    pub outliers: usize,
    /// A control lamp.
    pub control: bool,
}

/// What a survey found.
#[derive(Debug, Clone, PartialEq)]
pub struct Survey {
    /// Every seen lamp, in map order.
    pub lamps: Vec<SurveyedLamp>,
    /// The map's lamps never seen.
    pub unseen: Vec<u16>,
    /// Each frame's camera pose at the solution (x, y, yaw).
    pub poses: Vec<[f64; 3]>,
    /// Iterations taken.
    pub iterations: usize,
    /// The robust cost at the start and at the solution.
    pub cost: [f64; 2],
    /// The odometry's scale at the solution (1 where not estimated), and its
    /// standard deviation.
    pub odometry_scale: [f64; 2],
    /// The odometry's turn-rate bias, rad/s (0 where not estimated), and
    /// its standard deviation.
    pub turn_rate_bias: [f64; 2],
    /// The camera's height, metres (the given one where not estimated),
    /// and its standard deviation.
    pub camera_height_m: [f64; 2],
    /// The IMU's yaw drift, rad/s (0 without heading links), and its
    /// standard deviation.
    pub imu_drift: [f64; 2],
    /// The camera's principal point's offset as a ray's (x, y), and its
    /// mount's tilt about its x and y axes, radians (zeros where not
    /// estimated).
    pub vertical_rad: [f64; 4],
    /// Their standard deviations (zeros where not estimated).
    pub vertical_sigma_rad: [f64; 4],
}

/// Why a survey could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurveyError {
    /// A setting out of range.
    #[error("{0}")]
    Config(String),
    /// A sighting or link names what is not there.
    #[error("{0}")]
    Input(String),
    /// The normal equations are singular (a lamp or frame nothing fixes).
    #[error("the survey is not determined: {0}")]
    Singular(String),
}

/// Where each unknown sits: frame `i`'s pose at `3 i`, then each free
/// lamp's position.
struct Layout {
    frames: usize,
    /// Map index of each free lamp, and its first unknown.
    free: HashMap<u16, usize>,
    /// The odometry's scale, where estimated.
    scale: Option<usize>,
    /// Its turn-rate bias, where estimated.
    bias: Option<usize>,
    /// The IMU's yaw drift, where there are heading links.
    drift: Option<usize>,
    /// The camera's height, where estimated.
    height: Option<usize>,
    /// The camera's principal point and mount tilt (four unknowns), where
    /// estimated.
    vertical: Option<usize>,
    /// Each frame's tilt correction (two unknowns a frame, frame `i`'s at
    /// `tilt + 2 i`), where estimated.
    tilt: Option<usize>,
    unknowns: usize,
}

/// The normal equations at a point.
struct Normal {
    triplets: Vec<Triplet<usize, usize, f64>>,
    gradient: Vec<f64>,
}

/// Huber weight of a residual of norm `r` (in sigmas) and its cost.
fn huber(r: f64, k: f64) -> (f64, f64) {
    if r <= k {
        (1.0, 0.5 * r * r)
    } else {
        (k / r, k * (r - 0.5 * k))
    }
}

fn rot(yaw: f64) -> (Matrix2<f64>, Matrix2<f64>) {
    // R(-yaw) and its derivative by yaw.
    let (s, c) = yaw.sin_cos();
    (Matrix2::new(c, s, -s, c), Matrix2::new(-s, c, -c, -s))
}

fn wrap(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Adds `jt_a^T w jt_b` for the blocks of two unknown groups.
fn add_block(
    t: &mut Vec<Triplet<usize, usize, f64>>,
    ra: usize,
    ja: &[f64],
    rb: usize,
    jb: &[f64],
    rows: usize,
    w: f64,
) {
    let (na, nb) = (ja.len() / rows, jb.len() / rows);
    for a in 0..na {
        for b in 0..nb {
            // Zeros too: every iteration's matrix has the same pattern.
            let v: f64 = (0..rows).map(|r| ja[r * na + a] * jb[r * nb + b]).sum::<f64>() * w;
            t.push(Triplet::new(ra + a, rb + b, v));
        }
    }
}

/// A sighting's residual (in sigmas) and its Jacobians by the pose, the
/// lamp's position and the camera's height.
type RayTerms = (Vector2<f64>, Matrix2x3<f64>, Matrix2x3<f64>, Vector2<f64>, CameraTerms);

/// A sighting's Jacobians (in sigmas) by its frame's tilt and by the
/// camera's principal point and mount tilt, where they are unknowns.
#[derive(Debug, Clone, Copy, Default)]
struct CameraTerms {
    tilt: Option<Matrix2<f64>>,
    vertical: Option<nalgebra::Matrix2x4<f64>>,
}

/// An odometry link's residual (in sigmas) and its Jacobians by the two
/// poses, the odometry's scale and its turn-rate bias.
type LinkTerms = (
    Vector3<f64>,
    nalgebra::Matrix3<f64>,
    nalgebra::Matrix3<f64>,
    Vector3<f64>,
    Vector3<f64>,
);

struct Problem<'a> {
    map: &'a LampMap,
    frames: &'a [SurveyFrame],
    links: &'a [OdometryLink],
    headings: &'a [HeadingLink],
    cfg: &'a SurveyConfig,
    layout: Layout,
}

impl Problem<'_> {
    fn lamp_at(&self, x: &[f64], id: u16) -> Option<Vector3<f64>> {
        match self.layout.free.get(&id) {
            Some(&k) => Some(Vector3::new(x[k], x[k + 1], x[k + 2])),
            None => self.map.get(id).map(|l| Vector3::from(l.position)),
        }
    }

    /// The unknowns with a zero-mean prior, and its standard deviation:
    /// the camera's principal point and mount tilt, each frame's tilt.
    fn zero_priors(&self) -> impl Iterator<Item = (usize, f64)> + '_ {
        let vertical = self
            .layout
            .vertical
            .into_iter()
            .flat_map(|k| (k..k + 4).map(|k| (k, VERTICAL_PRIOR_RAD)));
        let tilt = self
            .layout
            .tilt
            .zip(self.cfg.frame_tilt_sigma_rad)
            .into_iter()
            .flat_map(|(k, sigma)| (k..k + 2 * self.layout.frames).map(move |k| (k, sigma)));
        vertical.chain(tilt)
    }

    /// A sighting's residual (in sigmas) and its Jacobians by the pose, by
    /// the lamp's position and by the camera's height.
    fn ray(&self, x: &[f64], i: usize, s: &Sighting) -> Option<RayTerms> {
        let lamp = self.lamp_at(x, s.lamp)?;
        let (c, yaw) = (Vector2::new(x[3 * i], x[3 * i + 1]), x[3 * i + 2]);
        let h = lamp.z - self.layout.height.map_or(self.cfg.camera_height_m, |k| x[k]);
        if !(h > 0.05) {
            return None;
        }
        let (r, dr) = rot(yaw);
        let d = lamp.xy() - c;
        let p = r * d / h;
        let inv = 1.0 / s.ray_sigma;
        // As the camera saw it: turned by the frame's tilt error, then by
        // the mount's, and shifted by the principal point's offset. The
        // pose's, lamp's and height's Jacobians are a level camera's (the
        // turns are a few mrad: they change the steps, not the solution).
        let mut terms = CameraTerms::default();
        let mut seen = p;
        if let Some(k) = self.layout.tilt {
            let (t, j) = turned(seen, [x[k + 2 * i], x[k + 2 * i + 1]]);
            seen = t;
            terms.tilt = Some(j * inv);
        }
        if let Some(k) = self.layout.vertical {
            let (t, j) = turned(seen, [x[k + 2], x[k + 3]]);
            seen = t + Vector2::new(x[k], x[k + 1]);
            let mut jv = nalgebra::Matrix2x4::zeros();
            jv.fixed_view_mut::<2, 2>(0, 0).copy_from(&(Matrix2::identity() * inv));
            jv.fixed_view_mut::<2, 2>(0, 2).copy_from(&(j * inv));
            terms.vertical = Some(jv);
        }
        let res = (seen - Vector2::from(s.level_ray)) * inv;
        let dc = -r / h;
        let dyaw = dr * d / h;
        let j_pose = Matrix2x3::new(dc[(0, 0)], dc[(0, 1)], dyaw.x, dc[(1, 0)], dc[(1, 1)], dyaw.y) * inv;
        let dl = r / h;
        let dz = -p / h;
        let j_lamp = Matrix2x3::new(dl[(0, 0)], dl[(0, 1)], dz.x, dl[(1, 0)], dl[(1, 1)], dz.y) * inv;
        Some((res, j_pose, j_lamp, p / h * inv, terms))
    }

    /// An odometry link's residual (in sigmas) and its Jacobians by the two
    /// poses.
    fn link(&self, x: &[f64], l: &OdometryLink) -> LinkTerms {
        let (a, b) = (l.from, l.to);
        let (ca, cb) = (
            Vector2::new(x[3 * a], x[3 * a + 1]),
            Vector2::new(x[3 * b], x[3 * b + 1]),
        );
        let (r, dr) = rot(x[3 * a + 2]);
        let d = cb - ca;
        let s = r * d;
        let turn = wrap(x[3 * b + 2] - x[3 * a + 2]);
        let inv = Vector3::new(1.0 / l.sigma[0], 1.0 / l.sigma[1], 1.0 / l.sigma[2]);
        let scale = self.layout.scale.map_or(1.0, |k| x[k]);
        let bias = self.layout.bias.map_or(0.0, |k| x[k]);
        // The wheels' turn less what their bias added.
        let res = Vector3::new(
            (s.x - scale * l.step[0]) * inv.x,
            (s.y - scale * l.step[1]) * inv.y,
            wrap(turn - l.step[2] + bias * l.dt_s) * inv.z,
        );
        let d_scale = Vector3::new(-l.step[0] * inv.x, -l.step[1] * inv.y, 0.0);
        let d_bias = Vector3::new(0.0, 0.0, l.dt_s * inv.z);
        let dyaw = dr * d;
        let ja = nalgebra::Matrix3::new(
            -r[(0, 0)],
            -r[(0, 1)],
            dyaw.x,
            -r[(1, 0)],
            -r[(1, 1)],
            dyaw.y,
            0.0,
            0.0,
            -1.0,
        );
        let jb = nalgebra::Matrix3::new(r[(0, 0)], r[(0, 1)], 0.0, r[(1, 0)], r[(1, 1)], 0.0, 0.0, 0.0, 1.0);
        let weigh = nalgebra::Matrix3::from_diagonal(&inv);
        (res, weigh * ja, weigh * jb, d_scale, d_bias)
    }

    /// A heading link's residual (in sigmas): the IMU's turn, less its
    /// drift, against the two poses' (by the first pose's yaw, the
    /// second's and the drift the Jacobian is -1, +1 and `dt`, over sigma).
    fn heading(&self, x: &[f64], l: &HeadingLink) -> f64 {
        let drift = self.layout.drift.map_or(0.0, |k| x[k]);
        wrap(x[3 * l.to + 2] - x[3 * l.from + 2] - l.turn_rad + drift * l.dt_s) / l.sigma_rad
    }

    /// The gradient and normal matrix (Huber-weighted) at `x`.
    fn normal(&self, x: &[f64]) -> Normal {
        let n = self.layout.unknowns;
        let mut t = Vec::new();
        let mut g = vec![0.0; n];
        let k = self.cfg.huber;
        let push = |t: &mut Vec<Triplet<usize, usize, f64>>,
                    g: &mut Vec<f64>,
                    blocks: &[(usize, &[f64])],
                    res: &[f64],
                    w: f64| {
            let rows = res.len();
            for &(ra, ja) in blocks {
                let na = ja.len() / rows;
                for a in 0..na {
                    g[ra + a] += w * (0..rows).map(|r| ja[r * na + a] * res[r]).sum::<f64>();
                }
                for &(rb, jb) in blocks {
                    add_block(t, ra, ja, rb, jb, rows, w);
                }
            }
        };
        for (i, f) in self.frames.iter().enumerate() {
            for s in &f.sightings {
                let Some((res, jp, jl, jh, camera)) = self.ray(x, i, s) else {
                    continue;
                };
                let (w, _) = huber(res.norm(), k);
                let jp: Vec<f64> = jp.transpose().iter().copied().collect();
                let jl: Vec<f64> = jl.transpose().iter().copied().collect();
                let mut blocks: Vec<(usize, &[f64])> = vec![(3 * i, &jp)];
                if let Some(&kl) = self.layout.free.get(&s.lamp) {
                    blocks.push((kl, &jl));
                }
                if let Some(kh) = self.layout.height {
                    blocks.push((kh, jh.as_slice()));
                }
                // Row-major, as `push` takes them.
                let jt: Vec<f64> = camera
                    .tilt
                    .map_or(Vec::new(), |j| j.transpose().iter().copied().collect());
                if let Some(kt) = self.layout.tilt {
                    blocks.push((kt + 2 * i, &jt));
                }
                let jv: Vec<f64> = camera
                    .vertical
                    .map_or(Vec::new(), |j| j.transpose().iter().copied().collect());
                if let Some(kv) = self.layout.vertical {
                    blocks.push((kv, &jv));
                }
                push(&mut t, &mut g, &blocks, res.as_slice(), w);
            }
        }
        for l in self.links {
            let (res, ja, jb, js, jt) = self.link(x, l);
            let ja: Vec<f64> = ja.transpose().iter().copied().collect();
            let jb: Vec<f64> = jb.transpose().iter().copied().collect();
            let mut blocks: Vec<(usize, &[f64])> = vec![(3 * l.from, &ja), (3 * l.to, &jb)];
            if let Some(k) = self.layout.scale {
                blocks.push((k, js.as_slice()));
            }
            if let Some(k) = self.layout.bias {
                blocks.push((k, jt.as_slice()));
            }
            push(&mut t, &mut g, &blocks, res.as_slice(), 1.0);
        }
        for l in self.headings {
            let res = [self.heading(x, l)];
            let inv = 1.0 / l.sigma_rad;
            let (ja, jb, jd) = ([0.0, 0.0, -inv], [0.0, 0.0, inv], [l.dt_s * inv]);
            let mut blocks: Vec<(usize, &[f64])> = vec![(3 * l.from, &ja), (3 * l.to, &jb)];
            if let Some(k) = self.layout.drift {
                blocks.push((k, &jd));
            }
            push(&mut t, &mut g, &blocks, &res, 1.0);
        }
        for (&id, &kl) in &self.layout.free {
            let Some(nominal) = self.map.get(id) else { continue };
            let inv = 1.0 / self.cfg.lamp_sigma_m;
            let res = (Vector3::new(x[kl], x[kl + 1], x[kl + 2]) - Vector3::from(nominal.position)) * inv;
            let (w, _) = huber(res.norm(), k);
            let j = [inv, 0.0, 0.0, 0.0, inv, 0.0, 0.0, 0.0, inv];
            push(&mut t, &mut g, &[(kl, &j)], res.as_slice(), w);
        }
        for (k, sigma) in self.zero_priors() {
            let inv = 1.0 / sigma;
            push(&mut t, &mut g, &[(k, &[inv])], &[x[k] * inv], 1.0);
        }
        Normal {
            triplets: t,
            gradient: g,
        }
    }

    fn cost(&self, x: &[f64]) -> f64 {
        let k = self.cfg.huber;
        let mut cost = 0.0;
        for (i, f) in self.frames.iter().enumerate() {
            for s in &f.sightings {
                if let Some((res, ..)) = self.ray(x, i, s) {
                    cost += huber(res.norm(), k).1;
                }
            }
        }
        for l in self.links {
            cost += 0.5 * self.link(x, l).0.norm_squared();
        }
        for l in self.headings {
            cost += 0.5 * self.heading(x, l).powi(2);
        }
        for (&id, &kl) in &self.layout.free {
            if let Some(nominal) = self.map.get(id) {
                let res = (Vector3::new(x[kl], x[kl + 1], x[kl + 2]) - Vector3::from(nominal.position))
                    / self.cfg.lamp_sigma_m;
                cost += huber(res.norm(), k).1;
            }
        }
        for (k, sigma) in self.zero_priors() {
            cost += 0.5 * (x[k] / sigma).powi(2);
        }
        cost
    }
}

/// The normal matrix (with `damping` times its diagonal added) as a sparse
/// matrix, its lower triangle.
fn assemble(
    n: usize,
    triplets: &[Triplet<usize, usize, f64>],
    damping: f64,
) -> Result<SparseColMat<usize, f64>, SurveyError> {
    let mut diag = vec![0.0; n];
    let mut lower: Vec<Triplet<usize, usize, f64>> = Vec::with_capacity(triplets.len() / 2 + n);
    for t in triplets {
        if t.row == t.col {
            diag[t.row] += t.val;
        } else if t.row > t.col {
            lower.push(*t);
        }
    }
    for (i, d) in diag.iter().enumerate() {
        lower.push(Triplet::new(i, i, d * (1.0 + damping) + 1e-12));
    }
    SparseColMat::try_new_from_triplets(n, n, &lower).map_err(|e| SurveyError::Singular(format!("{e:?}")))
}

/// Surveys the lamps of `map` from `frames`, the odometry `links` between
/// them and the IMU's `headings` (none without an IMU).
pub fn survey(
    map: &LampMap,
    frames: &[SurveyFrame],
    links: &[OdometryLink],
    headings: &[HeadingLink],
    cfg: &SurveyConfig,
) -> Result<Survey, SurveyError> {
    if !(cfg.camera_height_m.is_finite() && cfg.lamp_sigma_m.is_finite() && cfg.lamp_sigma_m > 0.0) {
        return Err(SurveyError::Config(format!(
            "camera height {} m and lamp sigma {} m: finite, the sigma positive",
            cfg.camera_height_m, cfg.lamp_sigma_m
        )));
    }
    if let Some(sigma) = cfg.frame_tilt_sigma_rad
        && !(sigma.is_finite() && sigma > 0.0)
    {
        return Err(SurveyError::Config(format!("frame tilt sigma {sigma} rad: positive")));
    }
    if !(cfg.huber.is_finite() && cfg.huber > 0.0) {
        return Err(SurveyError::Config(format!("huber {}: positive", cfg.huber)));
    }
    for id in &cfg.control {
        if map.get(*id).is_none() {
            return Err(SurveyError::Input(format!("control lamp {id} is not in the map")));
        }
    }
    for (i, f) in frames.iter().enumerate() {
        if !f.start.iter().all(|v| v.is_finite()) {
            return Err(SurveyError::Input(format!("frame {i}: its start pose is not numbers")));
        }
        for s in &f.sightings {
            if map.get(s.lamp).is_none() {
                return Err(SurveyError::Input(format!(
                    "frame {i}: lamp {} is not in the map",
                    s.lamp
                )));
            }
            if !(s.ray_sigma > 0.0 && s.level_ray.iter().all(|v| v.is_finite())) {
                return Err(SurveyError::Input(format!(
                    "frame {i}: lamp {}: a ray that is not numbers",
                    s.lamp
                )));
            }
        }
    }
    let two_frames = |kind: &str, from: usize, to: usize| {
        if from >= frames.len() || to >= frames.len() || from == to {
            return Err(SurveyError::Input(format!(
                "{kind} link {from} -> {to}: not two of the {} frames",
                frames.len()
            )));
        }
        Ok(())
    };
    for l in links {
        two_frames("odometry", l.from, l.to)?;
        if !(l.step.iter().all(|v| v.is_finite()) && l.sigma.iter().all(|v| *v > 0.0) && l.dt_s.is_finite()) {
            return Err(SurveyError::Input(format!(
                "odometry link {} -> {}: a step that is not numbers, or a sigma not positive",
                l.from, l.to
            )));
        }
    }
    for l in headings {
        two_frames("heading", l.from, l.to)?;
        if !(l.turn_rad.is_finite() && l.sigma_rad > 0.0 && l.dt_s.is_finite()) {
            return Err(SurveyError::Input(format!(
                "heading link {} -> {}: a turn that is not a number, or a sigma not positive",
                l.from, l.to
            )));
        }
    }
    // The lamps seen, in map order; those not controls are unknowns.
    let mut seen: HashMap<u16, usize> = HashMap::new();
    for f in frames {
        for s in &f.sightings {
            *seen.entry(s.lamp).or_default() += 1;
        }
    }
    let mut free = HashMap::new();
    let mut next = 3 * frames.len();
    for l in map.lamps() {
        if seen.contains_key(&l.id) && !cfg.control.contains(&l.id) {
            free.insert(l.id, next);
            next += 3;
        }
    }
    // `count` more unknowns where wanted: the first one's index.
    let mut extra = |wanted: bool, count: usize| {
        let k = wanted.then_some(next);
        next += if wanted { count } else { 0 };
        k
    };
    let scale = extra(cfg.odometry_scale && !links.is_empty(), 1);
    let bias = extra(cfg.turn_rate_bias && !links.is_empty(), 1);
    let height = extra(cfg.camera_height, 1);
    let drift = extra(!headings.is_empty(), 1);
    let vertical = extra(cfg.vertical, 4);
    let tilt = extra(cfg.frame_tilt_sigma_rad.is_some(), 2 * frames.len());
    let problem = Problem {
        map,
        frames,
        links,
        headings,
        cfg,
        layout: Layout {
            frames: frames.len(),
            free,
            scale,
            bias,
            drift,
            height,
            vertical,
            tilt,
            unknowns: next,
        },
    };
    let n = problem.layout.unknowns;
    let mut x = vec![0.0; n];
    for (i, f) in frames.iter().enumerate() {
        x[3 * i..3 * i + 3].copy_from_slice(&f.start);
    }
    for (&id, &k) in &problem.layout.free {
        if let Some(l) = map.get(id) {
            x[k..k + 3].copy_from_slice(&l.position);
        }
    }
    if let Some(k) = scale {
        x[k] = 1.0;
    }
    if let Some(k) = height {
        x[k] = cfg.camera_height_m;
    }
    let start_cost = problem.cost(&x);
    let mut cost = start_cost;
    let mut lambda = 1e-4;
    let mut iterations = 0;
    for _ in 0..cfg.max_iterations {
        iterations += 1;
        let normal = problem.normal(&x);
        let mut improved = false;
        // The pattern is the iteration's (a sighting whose lamp is not above
        // the camera at a pose drops out); the damping changes values only.
        let sym = SymbolicLlt::try_new(assemble(n, &normal.triplets, 0.0)?.symbolic(), Side::Lower)
            .map_err(|e| SurveyError::Singular(format!("{e:?}")))?;
        for _ in 0..10 {
            let h = assemble(n, &normal.triplets, lambda)?;
            let llt = Llt::try_new_with_symbolic(sym.clone(), h.as_ref(), Side::Lower)
                .map_err(|e| SurveyError::Singular(format!("{e:?}")))?;
            let rhs = faer::Mat::<f64>::from_fn(n, 1, |i, _| -normal.gradient[i]);
            let step = llt.solve(&rhs);
            let trial: Vec<f64> = x.iter().enumerate().map(|(i, v)| v + step[(i, 0)]).collect();
            let c = problem.cost(&trial);
            if c.is_finite() && c < cost {
                let small = (cost - c) < 1e-10 * cost.max(1.0);
                x = trial;
                cost = c;
                lambda = (lambda * 0.3).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    // Each free lamp's covariance: its block of the inverse normal matrix
    // (undamped), column by column.
    let normal = problem.normal(&x);
    let h = assemble(n, &normal.triplets, 0.0)?;
    let sym = SymbolicLlt::try_new(h.symbolic(), Side::Lower).map_err(|e| SurveyError::Singular(format!("{e:?}")))?;
    let llt = Llt::try_new_with_symbolic(sym, h.as_ref(), Side::Lower)
        .map_err(|e| SurveyError::Singular(format!("{e:?}")))?;
    // The standard deviation of unknown `k`: the diagonal of the inverse.
    let sigma_of = |k: usize| {
        let e = faer::Mat::<f64>::from_fn(n, 1, |i, _| if i == k { 1.0 } else { 0.0 });
        llt.solve(&e)[(k, 0)].max(0.0).sqrt()
    };
    let k = cfg.huber;
    let mut lamps = Vec::new();
    let mut unseen = Vec::new();
    for l in map.lamps() {
        let Some(&count) = seen.get(&l.id) else {
            unseen.push(l.id);
            continue;
        };
        let outliers = frames
            .iter()
            .enumerate()
            .flat_map(|(i, f)| f.sightings.iter().map(move |s| (i, s)))
            .filter(|(_, s)| s.lamp == l.id)
            .filter(|(i, s)| problem.ray(&x, *i, s).is_some_and(|(r, ..)| r.norm() > 3.0 * k))
            .count();
        let (position, sigma) = match problem.layout.free.get(&l.id) {
            Some(&kl) => ([x[kl], x[kl + 1], x[kl + 2]], [0, 1, 2].map(|a| sigma_of(kl + a))),
            None => (l.position, [0.0; 3]),
        };
        let moved_m = (Vector3::from(position) - Vector3::from(l.position)).norm();
        lamps.push(SurveyedLamp {
            id: l.id,
            position,
            sigma,
            moved_m,
            sightings: count,
            outliers,
            control: cfg.control.contains(&l.id),
        });
    }
    let estimate = |k: Option<usize>, otherwise: f64| k.map_or([otherwise, 0.0], |k| [x[k], sigma_of(k)]);
    let odometry_scale = estimate(scale, 1.0);
    let turn_rate_bias = estimate(bias, 0.0);
    let camera_height_m = estimate(height, cfg.camera_height_m);
    let imu_drift = estimate(drift, 0.0);
    let (vertical_rad, vertical_sigma_rad) = match vertical {
        Some(k) => ([0, 1, 2, 3].map(|a| x[k + a]), [0, 1, 2, 3].map(|a| sigma_of(k + a))),
        None => ([0.0; 4], [0.0; 4]),
    };
    let poses = (0..problem.layout.frames)
        .map(|i| [x[3 * i], x[3 * i + 1], x[3 * i + 2]])
        .collect();
    Ok(Survey {
        lamps,
        unseen,
        poses,
        iterations,
        cost: [start_cost, cost],
        odometry_scale,
        turn_rate_bias,
        camera_height_m,
        imu_drift,
        vertical_rad,
        vertical_sigma_rad,
    })
}
