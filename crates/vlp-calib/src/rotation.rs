//! The seed's rotation method (§IV-D, eqs 6-7), made robust.
//!
//! The camera turns about a vertical axis at one spot. Seen by a camera that
//! looks straight up, each lamp's image then moves on a circle about the
//! pixel that sees the turning axis. The circles of all lamps share that
//! centre: it is fitted by least squares to every image point at once (one
//! centre, one radius per lamp), after undistortion, with outliers removed,
//! and becomes the principal point. The fit is repeated with the corrected
//! camera, since undistortion depends on the principal point.

use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector3};
use vlp_core::CameraInfo;
use vlp_geom::CameraModel;
use vlp_geom::lm::{self, Problem};

use crate::{CalibError, FrameLamps, OUTLIER_SIGMAS, corrected_camera, mount_of, robust_scale};

/// Settings of the rotation method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotationConfig {
    /// The least turn, degrees, through which some lamp's image must move
    /// about the centre: less does not fix a circle.
    pub min_turn_deg: f64,
    /// The largest standard deviation of the centre, pixels, that is taken
    /// as determined.
    pub max_centre_sigma_px: f64,
}

impl Default for RotationConfig {
    fn default() -> Self {
        Self {
            min_turn_deg: 60.0,
            max_centre_sigma_px: 1.0,
        }
    }
}

/// One lamp's circle.
#[derive(Debug, Clone, PartialEq)]
pub struct LampCircle {
    /// LED-ID.
    pub id: u16,
    /// Frames that show it (outliers excluded).
    pub points: usize,
    /// Radius, pixels (undistorted).
    pub radius_px: f64,
    /// How far its image turned about the centre, degrees.
    pub turn_deg: f64,
    /// RMS distance of its points from the circle, pixels.
    pub rms_px: f64,
}

/// The result of the rotation method.
#[derive(Debug, Clone, PartialEq)]
pub struct RotationCalibration {
    /// The corrected camera.
    pub camera: CameraInfo,
    /// New principal point minus the old, pixels.
    pub shift_px: Vector2<f64>,
    /// Covariance of the principal point, pixels squared.
    pub covariance_px2: Matrix2<f64>,
    /// RMS distance of all points from their circles, pixels.
    pub rms_px: f64,
    /// The circles.
    pub circles: Vec<LampCircle>,
    /// Points left out as outliers: (image, LED-ID).
    pub outliers: Vec<(String, u16)>,
    /// Refinements with the corrected camera.
    pub iterations: usize,
}

/// Point `k` belongs to circle `lamp[k]`; parameters (cx, cy, r_0..r_n).
struct SharedCentre<'a> {
    points: &'a [Vector2<f64>],
    weights: &'a [f64],
    lamp: &'a [usize],
}

impl Problem for SharedCentre<'_> {
    fn residual_count(&self) -> usize {
        self.points.len()
    }

    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let c = Vector2::new(p[0], p[1]);
        for (k, q) in self.points.iter().enumerate() {
            out[k] = ((q - c).norm() - p[2 + self.lamp[k]]) * self.weights[k];
        }
    }

    fn jacobian(&self, p: &DVector<f64>, out: &mut DMatrix<f64>) {
        out.fill(0.0);
        let c = Vector2::new(p[0], p[1]);
        for (k, q) in self.points.iter().enumerate() {
            let d = q - c;
            let n = d.norm().max(1e-12);
            out[(k, 0)] = -d.x / n * self.weights[k];
            out[(k, 1)] = -d.y / n * self.weights[k];
            out[(k, 2 + self.lamp[k])] = -self.weights[k];
        }
    }
}

/// The algebraic (Kasa) fit of circles with one shared centre: linear in
/// (cx, cy, b_i) with `x^2 + y^2 = 2 cx x + 2 cy y + b_i`. `None` when the
/// points do not fix it.
fn kasa_shared(points: &[Vector2<f64>], lamp: &[usize], lamps: usize) -> Option<(Vector2<f64>, Vec<f64>)> {
    let n = 2 + lamps;
    let mut a = DMatrix::zeros(points.len(), n);
    let mut b = DVector::zeros(points.len());
    for (k, q) in points.iter().enumerate() {
        a[(k, 0)] = 2.0 * q.x;
        a[(k, 1)] = 2.0 * q.y;
        a[(k, 2 + lamp[k])] = 1.0;
        b[k] = q.norm_squared();
    }
    let x = (a.transpose() * &a).cholesky()?.solve(&(a.transpose() * b));
    let c = Vector2::new(x[0], x[1]);
    let radii = (0..lamps)
        .map(|i| (x[2 + i] + c.norm_squared()).max(0.0).sqrt())
        .collect();
    (c.x.is_finite() && c.y.is_finite()).then_some((c, radii))
}

/// How far a set of points turns about `centre`, degrees: 360 less the
/// largest gap between their directions.
fn turn_deg(points: &[Vector2<f64>], centre: Vector2<f64>) -> f64 {
    let mut a: Vec<f64> = points
        .iter()
        .map(|p| (p.y - centre.y).atan2(p.x - centre.x).to_degrees())
        .collect();
    if a.len() < 2 {
        return 0.0;
    }
    a.sort_by(f64::total_cmp);
    let mut gap = a[0] + 360.0 - a[a.len() - 1];
    for w in a.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    360.0 - gap
}

/// The rotation method: `frames` taken at one spot while the camera turns
/// about the vertical (the position need not be known).
pub fn rotation(
    camera: &CameraInfo,
    frames: &[FrameLamps],
    cfg: RotationConfig,
) -> Result<RotationCalibration, CalibError> {
    if !(cfg.min_turn_deg > 0.0 && cfg.min_turn_deg <= 360.0 && cfg.max_centre_sigma_px > 0.0) {
        return Err(CalibError::Config(format!("rotation settings out of range: {cfg:?}")));
    }
    // Each lamp seen in at least 3 frames gives a circle.
    let mut ids: Vec<u16> = frames.iter().flat_map(|f| f.points.iter().map(|p| p.id)).collect();
    ids.sort_unstable();
    ids.dedup();
    let ids: Vec<u16> = ids
        .into_iter()
        .filter(|id| frames.iter().filter(|f| f.points.iter().any(|p| p.id == *id)).count() >= 3)
        .collect();
    if ids.is_empty() {
        return Err(CalibError::NotEnoughData(format!(
            "no lamp is recognised in 3 or more of the {} frame(s); each lamp's circle needs 3 points",
            frames.len()
        )));
    }
    let mount = mount_of(camera);
    let vertical = mount.inverse() * Vector3::z();
    let vertical_n = Vector2::new(vertical.x / vertical.z, vertical.y / vertical.z);
    let mut model = CameraModel::from_info(camera);
    let mut excluded: Vec<(usize, usize)> = Vec::new();
    let mut iterations = 0;
    loop {
        iterations += 1;
        // Undistorted ("ideal") pixels of the current model.
        let mut points = Vec::new();
        let mut weights = Vec::new();
        let mut lamp = Vec::new();
        let mut origin = Vec::new();
        for (fi, f) in frames.iter().enumerate() {
            for (pi, p) in f.points.iter().enumerate() {
                let Some(li) = ids.iter().position(|id| *id == p.id) else {
                    continue;
                };
                if excluded.contains(&(fi, pi)) {
                    continue;
                }
                let Ok(q) = model.undistort_pixel(p.centre_px) else {
                    continue;
                };
                points.push(q);
                weights.push(1.0 / p.sigma_px.max(1e-3));
                lamp.push(li);
                origin.push((fi, pi));
            }
        }
        let start_centre = model.to_pixel(vertical_n);
        let (c0, r0) = kasa_shared(&points, &lamp, ids.len()).unwrap_or_else(|| {
            let radii = (0..ids.len())
                .map(|i| {
                    let d: Vec<f64> = points
                        .iter()
                        .zip(&lamp)
                        .filter(|(_, l)| **l == i)
                        .map(|(q, _)| (q - start_centre).norm())
                        .collect();
                    d.iter().sum::<f64>() / d.len().max(1) as f64
                })
                .collect();
            (start_centre, radii)
        });
        let mut start = DVector::zeros(2 + ids.len());
        start[0] = c0.x;
        start[1] = c0.y;
        for (i, r) in r0.iter().enumerate() {
            start[2 + i] = *r;
        }
        let problem = SharedCentre {
            points: &points,
            weights: &weights,
            lamp: &lamp,
        };
        let sol = lm::solve(&problem, start, lm::Options::default());
        // Outliers (a misread lamp, a frame taken elsewhere): out, then refit.
        let residuals: Vec<f64> = sol.residuals.iter().copied().collect();
        let scale = robust_scale(&residuals);
        let new_outliers: Vec<(usize, usize)> = residuals
            .iter()
            .zip(&origin)
            .filter(|(r, _)| r.abs() > OUTLIER_SIGMAS * scale)
            .map(|(_, o)| *o)
            .collect();
        if !new_outliers.is_empty() && iterations < 20 {
            excluded.extend(new_outliers);
            continue;
        }
        let centre = Vector2::new(sol.params[0], sol.params[1]);
        let mut circles = Vec::with_capacity(ids.len());
        let mut best_turn: f64 = 0.0;
        for (i, id) in ids.iter().enumerate() {
            let mine: Vec<Vector2<f64>> = points
                .iter()
                .zip(&lamp)
                .filter(|(_, l)| **l == i)
                .map(|(q, _)| *q)
                .collect();
            let radius = sol.params[2 + i];
            let rms = (mine.iter().map(|q| ((q - centre).norm() - radius).powi(2)).sum::<f64>()
                / mine.len().max(1) as f64)
                .sqrt();
            let turn = turn_deg(&mine, centre);
            best_turn = best_turn.max(turn);
            circles.push(LampCircle {
                id: *id,
                points: mine.len(),
                radius_px: radius,
                turn_deg: turn,
                rms_px: rms,
            });
        }
        if best_turn < cfg.min_turn_deg {
            return Err(CalibError::Undetermined(format!(
                "the principal point by rotation: the lamps' images turn through at most {best_turn:.1} degrees \
                 about the fitted centre, and a circle needs the camera turned through at least {:.0} degrees \
                 (the seed turns it through 330 degrees in 30-degree steps)",
                cfg.min_turn_deg
            )));
        }
        let dof = points.len().saturating_sub(2 + ids.len());
        let variance = if dof > 0 { sol.cost / dof as f64 } else { 1.0 };
        let covariance = sol
            .normal_inverse
            .as_ref()
            .map(|n| Matrix2::new(n[(0, 0)], n[(0, 1)], n[(1, 0)], n[(1, 1)]) * variance);
        let sigma = covariance.map_or(f64::INFINITY, |c| c.symmetric_eigenvalues().max().max(0.0).sqrt());
        if !(sigma <= cfg.max_centre_sigma_px) {
            return Err(CalibError::Undetermined(format!(
                "the principal point by rotation: the fitted centre's standard deviation is {sigma:.2} px \
                 (at most {:.2} px is taken as determined); turn the camera further or record more frames",
                cfg.max_centre_sigma_px
            )));
        }
        let covariance = covariance.unwrap_or_else(Matrix2::zeros);
        // The centre sees the turning axis: make it the pixel that the
        // camera's (tilted) vertical projects to.
        let centre_distorted = model.distort_pixel(centre);
        let vertical_offset = model.to_pixel(model.distort(vertical_n)) - Vector2::new(model.cx, model.cy);
        let new_pp = centre_distorted - vertical_offset;
        let step = new_pp - Vector2::new(model.cx, model.cy);
        model.cx = new_pp.x;
        model.cy = new_pp.y;
        if step.norm() > 1e-4 && iterations < 20 {
            continue;
        }
        let rms_px = (residuals
            .iter()
            .zip(&weights)
            .map(|(r, w)| (r / w).powi(2))
            .sum::<f64>()
            / residuals.len().max(1) as f64)
            .sqrt();
        let outliers = excluded
            .iter()
            .filter_map(|&(fi, pi)| {
                let f = frames.get(fi)?;
                Some((f.image.clone(), f.points.get(pi)?.id))
            })
            .collect();
        let camera_out = corrected_camera(camera, new_pp, 1.0, camera.mount_rotation);
        return Ok(RotationCalibration {
            shift_px: new_pp - Vector2::new(camera.cx(), camera.cy()),
            camera: camera_out,
            covariance_px2: covariance,
            rms_px,
            circles,
            outliers,
            iterations,
        });
    }
}
