//! Camera position from recognised ceiling lamps.
//!
//! Inputs are viewing rays in the camera frame (undistorted normalized
//! coordinates `(Xc/Zc, Yc/Zc)`, see [`crate::CameraModel::unproject`]) with
//! the lamps' world positions. The camera's fixed mount tilt (if the camera
//! file gives one) is applied first: a ray `d = mount * (x, y, 1)` is then
//! a direction in the frame of the level mount, and the contract's model is
//! `P - C = (P_z - C_z) * Rz(yaw) * (d_x / d_z, d_y / d_z, 1)`.
//!
//! Two solvers share the [`PositionSolver`] seam:
//! - [`DoubleLed`], the seed paper's double-LED algorithm (eqs 1-5),
//!   generalised to any pair of lamps, any heading and unequal lamp heights,
//!   and to an unknown camera height (fixed by the pair's known spacing);
//! - [`LeastSquares`], all lamps at once by Levenberg-Marquardt on the
//!   reprojection error in pixels, with the covariance of (x, y, yaw, z)
//!   and a consistency test that drops one wrong lamp or refuses the frame.

use nalgebra::{DVector, Matrix3, Matrix4, Rotation3, Vector2, Vector3};

use crate::lm::{self, Problem as _};
use crate::pose::rz;

/// One recognised lamp: where it is in the world and where the camera saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampObservation {
    /// The lamp's LED-ID.
    pub id: u16,
    /// Centre of the lamp's disk, metres, world frame.
    pub lamp_in_world: Vector3<f64>,
    /// Undistorted normalized coordinates of the lamp's centre, camera frame.
    pub ray_in_camera: Vector2<f64>,
    /// Standard deviation of the measured centre, pixels (each axis).
    pub sigma_px: f64,
}

/// What every solver needs to know besides the observations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverConfig {
    /// Focal length, pixels: converts normalized residuals to pixels.
    pub focal_px: f64,
    /// The camera's fixed tilt in its mount (identity when unknown).
    pub mount: Rotation3<f64>,
    /// Height of the optical centre above the floor, metres, when known.
    pub height: Option<f64>,
    /// A solution whose normalized residuals fail a chi-square test at this
    /// many standard deviations (per residual, on average) is inconsistent.
    pub consistency_sigma: f64,
}

impl SolverConfig {
    /// A level camera of focal length `focal_px`, height unknown.
    pub fn new(focal_px: f64) -> Self {
        Self {
            focal_px,
            mount: Rotation3::identity(),
            height: None,
            consistency_sigma: 4.0,
        }
    }
}

/// A camera position with its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSolution {
    /// Optical centre, metres, world frame (`z` estimated or the given height).
    pub position: Vector3<f64>,
    /// True when `position.z` was estimated (no height was given).
    pub z_estimated: bool,
    /// Heading of the level mount, radians, in (-pi, pi].
    pub yaw: f64,
    /// Covariance of (x, y, yaw, z) in m, m, rad, m; the z row and column
    /// are zero when the height was given.
    pub covariance: Matrix4<f64>,
    /// Root mean square reprojection error, pixels.
    pub reprojection_rms_px: f64,
    /// The lamps used, in the order of the observations.
    pub lamps_used: Vec<u16>,
    /// Lamps left out as inconsistent with the others.
    pub lamps_rejected: Vec<u16>,
}

impl PoseSolution {
    /// Covariance of (x, y, yaw).
    pub fn covariance_xy_yaw(&self) -> Matrix3<f64> {
        self.covariance.fixed_view::<3, 3>(0, 0).into_owned()
    }
}

/// Why no position could be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Not enough lamps.
    #[error("{found} recognised lamp(s), at least {needed} needed")]
    TooFewLamps {
        /// Lamps given.
        found: usize,
        /// Lamps needed.
        needed: usize,
    },
    /// The lamps do not fix a position (coincident rays, lamps at one point,
    /// a camera that would have to be above the lamps).
    #[error("degenerate geometry: {0}")]
    Degenerate(String),
    /// The lamps disagree with each other more than their noise allows.
    #[error("the recognised lamps are inconsistent (reprojection error {rms_px:.2} px over lamps {lamps:?})")]
    Inconsistent {
        /// RMS reprojection error of the best solution, pixels.
        rms_px: f64,
        /// The lamps.
        lamps: Vec<u16>,
    },
}

/// A method that turns observations into a position (the seam between the
/// seed's pair algorithm and the least-squares solver).
pub trait PositionSolver {
    /// Solves for the camera's position and heading.
    fn solve(&self, observations: &[LampObservation]) -> Result<PoseSolution, SolveError>;
}

/// The ray in the frame of the level mount, scaled to unit height:
/// `(d_x / d_z, d_y / d_z)` with `d = mount * (x, y, 1)`; an error for a
/// ray that does not point upward.
pub fn level_ray(mount: &Rotation3<f64>, ray: Vector2<f64>) -> Result<Vector2<f64>, SolveError> {
    let d = mount * Vector3::new(ray.x, ray.y, 1.0);
    if d.z <= 1e-9 {
        return Err(SolveError::Degenerate("a lamp ray does not point upward".into()));
    }
    Ok(Vector2::new(d.x / d.z, d.y / d.z))
}

fn rot2(yaw: f64) -> nalgebra::Matrix2<f64> {
    let (s, c) = yaw.sin_cos();
    nalgebra::Matrix2::new(c, -s, s, c)
}

/// The camera height that the known spacing of two lamps gives, from
/// their level rays `ra`, `rb`.
///
/// `|(zb - c) rb - (za - c) ra| = |w|` is a quadratic in `c`. With lamps at
/// one height, one root lies below them; with unequal heights both may, and
/// then nothing in the pair says which is the camera's (two lamps seen
/// nearly along one ray): that is refused, not guessed.
fn pair_height(
    a: &LampObservation,
    b: &LampObservation,
    ra: Vector2<f64>,
    rb: Vector2<f64>,
) -> Result<f64, SolveError> {
    let (pa, pb) = (a.lamp_in_world, b.lamp_in_world);
    let w = (pb - pa).xy();
    // c^2 |h|^2 - 2 c g.h + |g|^2 - |w|^2 = 0 with g = zb rb - za ra, h = rb - ra.
    let g = pb.z * rb - pa.z * ra;
    let h = rb - ra;
    let (qa, qb, qc) = (h.norm_squared(), -2.0 * g.dot(&h), g.norm_squared() - w.norm_squared());
    if qa < 1e-18 {
        return Err(SolveError::Degenerate(format!(
            "lamps {} and {} are seen along the same ray",
            a.id, b.id
        )));
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return Err(SolveError::Degenerate(format!(
            "no camera height explains the spacing of lamps {} and {}",
            a.id, b.id
        )));
    }
    let lowest = pa.z.min(pb.z);
    let roots = [(-qb - disc.sqrt()) / (2.0 * qa), (-qb + disc.sqrt()) / (2.0 * qa)];
    match roots.map(|c| c < lowest) {
        [true, true] => Err(SolveError::Degenerate(format!(
            "two camera heights ({:.3} m and {:.3} m) explain the spacing of lamps {} and {} alike",
            roots[0], roots[1], a.id, b.id
        ))),
        [true, false] => Ok(roots[0]),
        [false, true] => Ok(roots[1]),
        [false, false] => Err(SolveError::Degenerate(format!(
            "lamps {} and {} would put the camera above the lamps",
            a.id, b.id
        ))),
    }
}

/// Which pair the double-LED method uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairChoice {
    /// The pair farthest apart in the image (the most accurate pair: the
    /// heading and scale errors fall as 1 / separation).
    Widest,
    /// The first two observations given.
    First,
}

/// The seed's double-LED algorithm (eqs 1-5), generalised.
///
/// With `H_i = P_i,z - C_z` and `q_i = H_i * level_ray_i`: the heading is
/// the angle between the world vector `P_2 - P_1` and the image vector
/// `q_2 - q_1` (eq 4 with the world vector's own direction subtracted, so
/// any pair and any heading works), and `C = mean_i(P_i - Rz(yaw) q_i)`
/// (eqs 2, 3 and 5: similar triangles through the lens, rotated into the
/// world). Without a known height, `|q_2 - q_1| = |P_2 - P_1|` fixes `C_z`.
#[derive(Debug, Clone, Copy)]
pub struct DoubleLed {
    /// Shared settings.
    pub config: SolverConfig,
    /// The pair used.
    pub pair: PairChoice,
}

impl DoubleLed {
    /// The pair algorithm on two observations.
    pub fn solve_pair(&self, a: &LampObservation, b: &LampObservation) -> Result<PoseSolution, SolveError> {
        let (position, yaw, z_estimated) = self.pair_pose(a, b)?;
        // The pair's quality is judged by the same reprojection model as the
        // least-squares solver, at the pair's own solution.
        let obs = [*a, *b];
        let height = if z_estimated { None } else { Some(position.z) };
        let problem = Reprojection::new(&obs, &self.config, height)?;
        let p = problem.params_of(&position, yaw);
        let (rms, covariance) = problem.quality(&p);
        Ok(PoseSolution {
            position,
            z_estimated,
            yaw,
            covariance,
            reprojection_rms_px: rms,
            lamps_used: vec![a.id, b.id],
            lamps_rejected: Vec::new(),
        })
    }

    /// The pair's closed form: the optical centre, the heading, and
    /// whether the height was estimated.
    fn pair_pose(&self, a: &LampObservation, b: &LampObservation) -> Result<(Vector3<f64>, f64, bool), SolveError> {
        let ra = level_ray(&self.config.mount, a.ray_in_camera)?;
        let rb = level_ray(&self.config.mount, b.ray_in_camera)?;
        let (pa, pb) = (a.lamp_in_world, b.lamp_in_world);
        let w = (pb - pa).xy();
        if w.norm() < 1e-6 {
            return Err(SolveError::Degenerate(format!(
                "lamps {} and {} are at the same floor position",
                a.id, b.id
            )));
        }
        let (cz, z_estimated) = match self.config.height {
            Some(h) => (h, false),
            None => (pair_height(a, b, ra, rb)?, true),
        };
        let (ha, hb) = (pa.z - cz, pb.z - cz);
        if ha <= 0.0 || hb <= 0.0 {
            return Err(SolveError::Degenerate(format!(
                "the camera height {cz:.3} m is not below lamps {} and {}",
                a.id, b.id
            )));
        }
        let (qa, qb) = (ha * ra, hb * rb);
        let img = qb - qa;
        if img.norm() < 1e-12 {
            return Err(SolveError::Degenerate(format!(
                "lamps {} and {} coincide in the image",
                a.id, b.id
            )));
        }
        let yaw = vlp_core::normalize_angle(w.y.atan2(w.x) - img.y.atan2(img.x));
        let r = rot2(yaw);
        let c = 0.5 * ((pa.xy() - r * qa) + (pb.xy() - r * qb));
        Ok((Vector3::new(c.x, c.y, cz), yaw, z_estimated))
    }
}

impl PositionSolver for DoubleLed {
    fn solve(&self, observations: &[LampObservation]) -> Result<PoseSolution, SolveError> {
        if observations.len() < 2 {
            return Err(SolveError::TooFewLamps {
                found: observations.len(),
                needed: 2,
            });
        }
        let (i, j) = match self.pair {
            PairChoice::First => (0, 1),
            PairChoice::Widest => widest_pair(observations),
        };
        self.solve_pair(&observations[i], &observations[j])
    }
}

/// The two observations farthest apart in the image: the pair
/// [`PairChoice::Widest`] takes.
pub fn widest_pair(obs: &[LampObservation]) -> (usize, usize) {
    let mut best = (0, 1, -1.0);
    for i in 0..obs.len() {
        for j in i + 1..obs.len() {
            let d = (obs[i].ray_in_camera - obs[j].ray_in_camera).norm_squared();
            if d > best.2 {
                best = (i, j, d);
            }
        }
    }
    (best.0, best.1)
}

/// All lamps by nonlinear least squares on the reprojection error.
#[derive(Debug, Clone, Copy)]
pub struct LeastSquares {
    /// Shared settings.
    pub config: SolverConfig,
}

/// Reprojection residuals in units of each lamp's standard deviation;
/// parameters (x, y, yaw) or (x, y, yaw, z).
struct Reprojection<'a> {
    obs: &'a [LampObservation],
    config: &'a SolverConfig,
    height: Option<f64>,
    mount_inv: Rotation3<f64>,
}

impl<'a> Reprojection<'a> {
    fn new(obs: &'a [LampObservation], config: &'a SolverConfig, height: Option<f64>) -> Result<Self, SolveError> {
        if !(config.focal_px > 0.0) {
            return Err(SolveError::Degenerate("focal length must be positive".into()));
        }
        Ok(Self {
            obs,
            config,
            height,
            mount_inv: config.mount.inverse(),
        })
    }

    fn params_of(&self, position: &Vector3<f64>, yaw: f64) -> DVector<f64> {
        match self.height {
            Some(_) => DVector::from_vec(vec![position.x, position.y, yaw]),
            None => DVector::from_vec(vec![position.x, position.y, yaw, position.z]),
        }
    }

    fn pose_of(&self, p: &DVector<f64>) -> (Vector3<f64>, f64) {
        let z = self.height.unwrap_or_else(|| p[3]);
        (Vector3::new(p[0], p[1], z), p[2])
    }

    /// Normalized residual pairs; a lamp behind the camera gets a large one.
    fn residual_of(&self, o: &LampObservation, c: &Vector3<f64>, yaw: f64) -> Vector2<f64> {
        let pc = self.mount_inv * (rz(yaw).inverse() * (o.lamp_in_world - c));
        let scale = self.config.focal_px / o.sigma_px.max(1e-6);
        if pc.z <= 1e-9 {
            return Vector2::new(1e6, 1e6);
        }
        let n = Vector2::new(pc.x / pc.z, pc.y / pc.z);
        (n - o.ray_in_camera) * scale
    }

    /// RMS reprojection error in pixels and the covariance of (x, y, yaw, z).
    fn quality(&self, p: &DVector<f64>) -> (f64, Matrix4<f64>) {
        let mut r = DVector::zeros(self.residual_count());
        self.residuals(p, &mut r);
        // The residuals are in sigmas: back to pixels, lamp by lamp.
        let px2: f64 = self
            .obs
            .iter()
            .enumerate()
            .map(|(i, o)| (r[2 * i].powi(2) + r[2 * i + 1].powi(2)) * o.sigma_px.max(1e-6).powi(2))
            .sum();
        let rms = (px2 / self.obs.len() as f64).sqrt();
        let mut jac = nalgebra::DMatrix::zeros(self.residual_count(), p.len());
        lm::Problem::jacobian(self, p, &mut jac);
        let mut cov = Matrix4::zeros();
        if let Some(inv) = jac.tr_mul(&jac).try_inverse() {
            // Residuals are in units of their standard deviation; when the
            // lamps disagree more than that, widen the covariance to match.
            let dof = r.len().saturating_sub(p.len());
            let scale = if dof > 0 {
                (r.norm_squared() / dof as f64).max(1.0)
            } else {
                1.0
            };
            for i in 0..p.len() {
                for j in 0..p.len() {
                    cov[(i, j)] = inv[(i, j)] * scale;
                }
            }
        } else {
            cov = Matrix4::from_diagonal_element(f64::INFINITY);
        }
        (rms, cov)
    }
}

impl lm::Problem for Reprojection<'_> {
    fn residual_count(&self) -> usize {
        2 * self.obs.len()
    }

    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let (c, yaw) = self.pose_of(p);
        for (i, o) in self.obs.iter().enumerate() {
            let r = self.residual_of(o, &c, yaw);
            out[2 * i] = r.x;
            out[2 * i + 1] = r.y;
        }
    }
}

impl LeastSquares {
    /// A linear start: taking every lamp at one height, `P_i,xy = C_xy +
    /// H Rz(yaw) r_i` (r_i the level ray) is linear in
    /// `(C_x, C_y, H cos yaw, H sin yaw)`: a similarity fitted by linear
    /// least squares. The refinement then uses each lamp's own height and
    /// the given camera height, if any.
    fn linear_start(&self, obs: &[LampObservation]) -> Result<(Vector3<f64>, f64), SolveError> {
        let rays: Vec<Vector2<f64>> = obs
            .iter()
            .map(|o| level_ray(&self.config.mount, o.ray_in_camera))
            .collect::<Result<_, _>>()?;
        // Unknowns (Cx, Cy, alpha, beta) with alpha = H cos, beta = H sin:
        // Px = Cx + alpha a - beta b, Py = Cy + beta a + alpha b.
        let mut ata = Matrix4::zeros();
        let mut atb = nalgebra::Vector4::zeros();
        for (o, r) in obs.iter().zip(&rays) {
            let rows = [
                (nalgebra::Vector4::new(1.0, 0.0, r.x, -r.y), o.lamp_in_world.x),
                (nalgebra::Vector4::new(0.0, 1.0, r.y, r.x), o.lamp_in_world.y),
            ];
            for (a, b) in rows {
                ata += a * a.transpose();
                atb += a * b;
            }
        }
        let x = ata
            .try_inverse()
            .ok_or_else(|| SolveError::Degenerate("the lamps' rays do not fix a position".into()))?
            * atb;
        let h = x[2].hypot(x[3]);
        let yaw = x[3].atan2(x[2]);
        let mean_z = obs.iter().map(|o| o.lamp_in_world.z).sum::<f64>() / obs.len() as f64;
        let cz = self.config.height.unwrap_or(mean_z - h);
        Ok((Vector3::new(x[0], x[1], cz), yaw))
    }

    fn solve_all(&self, obs: &[LampObservation]) -> Result<PoseSolution, SolveError> {
        let (start_c, start_yaw) = match obs {
            // Two lamps and no height: the pair's closed form is the exact
            // solution, where the linear start (one height for both) can
            // leave the refinement in a flat valley short of it.
            [a, b] if self.config.height.is_none() => {
                let (position, yaw, _) = DoubleLed {
                    config: self.config,
                    pair: PairChoice::First,
                }
                .pair_pose(a, b)?;
                (position, yaw)
            }
            _ => self.linear_start(obs)?,
        };
        let problem = Reprojection::new(obs, &self.config, self.config.height)?;
        let start = problem.params_of(&start_c, start_yaw);
        let sol = lm::solve(&problem, start, lm::Options::default());
        let (c, yaw) = problem.pose_of(&sol.params);
        let lowest = obs.iter().map(|o| o.lamp_in_world.z).fold(f64::INFINITY, f64::min);
        if !(c.z < lowest) || !c.iter().all(|v| v.is_finite()) || !yaw.is_finite() {
            return Err(SolveError::Degenerate(
                "no solution with the camera below the lamps".into(),
            ));
        }
        let (rms, covariance) = problem.quality(&sol.params);
        Ok(PoseSolution {
            position: c,
            z_estimated: self.config.height.is_none(),
            yaw: vlp_core::normalize_angle(yaw),
            covariance,
            reprojection_rms_px: rms,
            lamps_used: obs.iter().map(|o| o.id).collect(),
            lamps_rejected: Vec::new(),
        })
    }

    /// Chi-square consistency: the normalized residuals of an `n`-lamp
    /// solution (2n residuals, `dof` degrees of freedom) average at most
    /// `consistency_sigma^2` each.
    fn consistent(&self, sol: &PoseSolution, obs: &[LampObservation]) -> bool {
        // Two lamps and no height leave no degree of freedom: an exact fit is
        // expected, and a minimum that is not one (a local minimum, or noise
        // no pose explains) is held to the bound of one.
        let dof = (2 * obs.len() - if self.config.height.is_some() { 3 } else { 4 }).max(1);
        let sigma = obs.iter().map(|o| o.sigma_px).sum::<f64>() / obs.len() as f64;
        let chi2 = sol.reprojection_rms_px.powi(2) * obs.len() as f64 / sigma.max(1e-6).powi(2);
        chi2 <= self.config.consistency_sigma.powi(2) * dof as f64
    }
}

impl PositionSolver for LeastSquares {
    fn solve(&self, observations: &[LampObservation]) -> Result<PoseSolution, SolveError> {
        if observations.len() < 2 {
            return Err(SolveError::TooFewLamps {
                found: observations.len(),
                needed: 2,
            });
        }
        let all = self.solve_all(observations);
        if let Ok(sol) = &all
            && self.consistent(sol, observations)
        {
            return all;
        }
        // One wrong lamp (a misrecognised ID, a lamp moved since the map was
        // made) spoils the whole fit; with enough lamps left, find it.
        let min_left = if self.config.height.is_some() { 2 } else { 3 };
        let mut best: Option<PoseSolution> = None;
        if observations.len() > min_left {
            for skip in 0..observations.len() {
                let rest: Vec<LampObservation> = observations
                    .iter()
                    .enumerate()
                    .filter_map(|(i, o)| (i != skip).then_some(*o))
                    .collect();
                if let Ok(mut sol) = self.solve_all(&rest)
                    && self.consistent(&sol, &rest)
                    && best
                        .as_ref()
                        .is_none_or(|b| sol.reprojection_rms_px < b.reprojection_rms_px)
                {
                    sol.lamps_rejected = vec![observations[skip].id];
                    best = Some(sol);
                }
            }
        }
        match (best, all) {
            (Some(sol), _) => Ok(sol),
            (None, Ok(sol)) => Err(SolveError::Inconsistent {
                rms_px: sol.reprojection_rms_px,
                lamps: sol.lamps_used,
            }),
            (None, Err(e)) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::CameraPose;

    const F: f64 = 1100.0;

    fn observe(pose: &CameraPose, id: u16, p: Vector3<f64>) -> LampObservation {
        let pc = pose.world_to_camera(&p);
        LampObservation {
            id,
            lamp_in_world: p,
            ray_in_camera: Vector2::new(pc.x / pc.z, pc.y / pc.z),
            sigma_px: 0.1,
        }
    }

    fn paper_lamps() -> [Vector3<f64>; 3] {
        [
            Vector3::new(0.13, 1.59, 2.85),
            Vector3::new(1.59, 1.59, 2.85),
            Vector3::new(1.59, 0.13, 2.85),
        ]
    }

    /// The seed's eqs 2-4 by hand: camera level at yaw 0 below the midpoint
    /// of two lamps 1.46 m apart along x, H = 2.6 m: the lamps are seen at
    /// normalized x = -+0.73 / 2.6 and the same y.
    #[test]
    fn seed_equations_by_hand() {
        let h = 2.6;
        let (a, b) = (Vector3::new(0.13, 1.59, 2.85), Vector3::new(1.59, 1.59, 2.85));
        let mid_x = 0.86;
        let obs = [
            LampObservation {
                id: 1,
                lamp_in_world: a,
                ray_in_camera: Vector2::new(-0.73 / h, 0.2 / h),
                sigma_px: 0.1,
            },
            LampObservation {
                id: 2,
                lamp_in_world: b,
                ray_in_camera: Vector2::new(0.73 / h, 0.2 / h),
                sigma_px: 0.1,
            },
        ];
        let mut config = SolverConfig::new(F);
        config.height = Some(0.25);
        let pair = DoubleLed {
            config,
            pair: PairChoice::First,
        };
        let s = pair.solve(&obs).unwrap();
        // eq 4: the image vector A'->B' is along +x, as is the world vector.
        assert!(s.yaw.abs() < 1e-12);
        // eqs 2-3: C = midpoint - H * mean ray = (0.86, 1.59 - 0.2).
        assert!(
            (s.position.x - mid_x).abs() < 1e-12 && (s.position.y - 1.39).abs() < 1e-12,
            "{}",
            s.position
        );
        // Without the height: |q_b - q_a| = 1.46 gives H = 2.6 exactly.
        let pair = DoubleLed {
            config: SolverConfig::new(F),
            pair: PairChoice::First,
        };
        let s = pair.solve(&obs).unwrap();
        assert!(s.z_estimated && (s.position.z - 0.25).abs() < 1e-12, "{}", s.position);
    }

    /// eq 4-5: the camera turned by +90 degrees sees the world x axis along
    /// its own -y: image vector (0, -1) against world (1, 0).
    #[test]
    fn rotation_angle_by_hand() {
        let pose = CameraPose::level(Vector3::new(0.86, 0.86, 0.25), std::f64::consts::FRAC_PI_2);
        let [a, b, _] = paper_lamps();
        let (oa, ob) = (observe(&pose, 1, a), observe(&pose, 2, b));
        let d = ob.ray_in_camera - oa.ray_in_camera;
        assert!(d.x.abs() < 1e-12 && d.y < 0.0);
        let s = DoubleLed {
            config: SolverConfig::new(F),
            pair: PairChoice::First,
        }
        .solve(&[oa, ob])
        .unwrap();
        assert!((s.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((s.position - pose.position).norm() < 1e-12);
    }

    #[test]
    fn unequal_lamp_heights_and_a_tilted_mount() {
        let mount = crate::mount_from_rotation_vector([0.004, -0.003, 0.001]);
        let pose = CameraPose {
            position: Vector3::new(0.4, 0.9, 0.31),
            yaw: -2.5,
            mount,
        };
        let a = Vector3::new(0.2, 1.5, 2.9);
        let b = Vector3::new(1.3, 0.4, 2.6);
        let obs = [observe(&pose, 1, a), observe(&pose, 2, b)];
        let mut config = SolverConfig::new(F);
        config.mount = mount;
        let s = DoubleLed {
            config,
            pair: PairChoice::First,
        }
        .solve(&obs)
        .unwrap();
        assert!((s.position - pose.position).norm() < 1e-9, "{}", s.position);
        assert!((s.yaw - -2.5).abs() < 1e-9);
        let s = LeastSquares { config }.solve(&obs).unwrap();
        assert!((s.position - pose.position).norm() < 1e-9, "{}", s.position);
    }

    #[test]
    fn least_squares_drops_a_misidentified_lamp() {
        let pose = CameraPose::level(Vector3::new(0.7, 0.8, 0.25), 0.4);
        let lamps = [
            Vector3::new(0.13, 1.59, 2.85),
            Vector3::new(1.59, 1.59, 2.85),
            Vector3::new(1.59, 0.13, 2.85),
            Vector3::new(0.13, 0.13, 2.85),
        ];
        let mut obs: Vec<_> = lamps
            .iter()
            .enumerate()
            .map(|(i, p)| observe(&pose, i as u16, *p))
            .collect();
        // Lamp 3 recognised as if it were 30 cm away.
        obs[3].lamp_in_world.x += 0.3;
        let s = LeastSquares {
            config: SolverConfig::new(F),
        }
        .solve(&obs)
        .unwrap();
        assert_eq!(s.lamps_rejected, vec![3]);
        assert!((s.position - pose.position).norm() < 1e-9);
        // With only three lamps and one wrong, nothing can be trusted.
        obs.remove(0);
        let e = LeastSquares {
            config: SolverConfig::new(F),
        }
        .solve(&obs)
        .unwrap_err();
        assert!(matches!(e, SolveError::Inconsistent { .. }), "{e}");
    }

    #[test]
    fn covariance_shrinks_with_spacing_and_matches_noise() {
        let pose = CameraPose::level(Vector3::new(0.86, 0.86, 0.25), 0.0);
        let obs: Vec<_> = paper_lamps()
            .iter()
            .enumerate()
            .map(|(i, p)| observe(&pose, i as u16, *p))
            .collect();
        let s = LeastSquares {
            config: SolverConfig::new(F),
        }
        .solve(&obs)
        .unwrap();
        // 0.1 px at f = 1100 and 2.6 m is ~0.24 mm per lamp.
        let sx = s.covariance[(0, 0)].sqrt();
        assert!(sx > 5e-5 && sx < 5e-4, "{sx}");
        assert!(s.reprojection_rms_px < 1e-9);
    }

    #[test]
    fn one_lamp_is_too_few() {
        let pose = CameraPose::level(Vector3::new(0.86, 0.86, 0.25), 0.0);
        let o = observe(&pose, 1, paper_lamps()[0]);
        let e = LeastSquares {
            config: SolverConfig::new(F),
        }
        .solve(&[o])
        .unwrap_err();
        assert_eq!(e, SolveError::TooFewLamps { found: 1, needed: 2 });
    }

    #[test]
    fn two_lamps_along_one_ray_fix_no_height() {
        // Lamps 9 cm apart in height, seen 17 px apart: camera heights of 0
        // and -2.95 m both explain their spacing exactly. The least-squares
        // solver once returned a pose 9 m off with a 0.2 m sigma.
        let pose = CameraPose::level(Vector3::zeros(), 0.0);
        let obs = [
            observe(&pose, 1, Vector3::new(-1.981569521024877, 0.7030403332705936, 2.0)),
            observe(
                &pose,
                2,
                Vector3::new(-2.0417906959427135, 0.7514507630221171, 2.087013805726628),
            ),
        ];
        let mut config = SolverConfig::new(F);
        let ls = LeastSquares { config }.solve(&obs).unwrap_err();
        let pair = DoubleLed {
            config,
            pair: PairChoice::Widest,
        }
        .solve(&obs)
        .unwrap_err();
        for e in [ls, pair] {
            assert!(
                matches!(&e, SolveError::Degenerate(m) if m.contains("two camera heights")),
                "{e}"
            );
        }
        config.height = Some(0.0);
        let ls = LeastSquares { config }.solve(&obs).unwrap();
        assert!(ls.position.norm() < 1e-6, "{}", ls.position);
    }

    #[test]
    fn an_exactly_determined_fit_that_misses_is_refused() {
        // Two lamps and no height: no degree of freedom is left, so a
        // solution that does not reproduce the rays is not one.
        let config = SolverConfig::new(F);
        let solver = LeastSquares { config };
        let pose = CameraPose::level(Vector3::new(0.86, 0.86, 0.25), 0.0);
        let lamps = paper_lamps();
        let obs = [observe(&pose, 1, lamps[0]), observe(&pose, 2, lamps[1])];
        let good = solver.solve_all(&obs).unwrap();
        assert!(solver.consistent(&good, &obs));
        let mut missed = good.clone();
        missed.reprojection_rms_px = 1.4;
        assert!(!solver.consistent(&missed, &obs));
    }
}
