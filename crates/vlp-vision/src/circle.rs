//! Circle fits to outline points.
//!
//! A lamp is a disk parallel to the ceiling; seen by a level camera, after
//! undistortion its outline is an exact circle centred on the image of the
//! disk's centre (a plane parallel to the image plane is imaged by a pure
//! scaling). A small mount tilt makes it an ellipse whose centre moves by a
//! second-order amount (below 1e-3 px for the seed's platform).

use nalgebra::{DVector, Matrix3, Vector2, Vector3};
use vlp_geom::lm;

/// A fitted circle and its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleFit {
    /// Centre, in the points' coordinates.
    pub centre: Vector2<f64>,
    /// Radius.
    pub radius: f64,
    /// Standard deviations of the centre (x, y), from the fit's residuals.
    pub centre_sigma: Vector2<f64>,
    /// RMS distance of the inliers from the circle.
    pub rms: f64,
    /// Points kept.
    pub inliers: usize,
}

/// Algebraic (Kasa) fit: `x^2 + y^2 + D x + E y + F = 0` by linear least
/// squares. Biased for short arcs, but a good start.
pub fn kasa(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    if points.len() < 3 {
        return None;
    }
    // Centre the points for conditioning.
    let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in points {
        let q = p - mean;
        let a = Vector3::new(q.x, q.y, 1.0);
        ata += a * a.transpose();
        atb += a * -(q.norm_squared());
    }
    let s = ata.try_inverse()? * atb;
    let c = Vector2::new(-s.x / 2.0, -s.y / 2.0);
    let r2 = c.norm_squared() - s.z;
    (r2 > 0.0).then(|| (c + mean, r2.sqrt()))
}

struct Geometric<'a>(&'a [Vector2<f64>]);

impl lm::Problem for Geometric<'_> {
    fn residual_count(&self) -> usize {
        self.0.len()
    }
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let c = Vector2::new(p[0], p[1]);
        for (i, q) in self.0.iter().enumerate() {
            out[i] = (q - c).norm() - p[2];
        }
    }
    fn jacobian(&self, p: &DVector<f64>, out: &mut nalgebra::DMatrix<f64>) {
        let c = Vector2::new(p[0], p[1]);
        for (i, q) in self.0.iter().enumerate() {
            let d = q - c;
            let n = d.norm().max(1e-12);
            out[(i, 0)] = -d.x / n;
            out[(i, 1)] = -d.y / n;
            out[(i, 2)] = -1.0;
        }
    }
}

/// Geometric circle fit with outlier rejection: points farther from the
/// circle than `max(4 sigma, floor)` (sigma from the median absolute
/// residual) are dropped and the fit repeated. `points` is reordered.
pub fn fit_robust(points: &mut Vec<Vector2<f64>>, floor: f64) -> Option<CircleFit> {
    let (mut c, mut r) = kasa(points)?;
    let mut last = None;
    for _round in 0..4 {
        if points.len() < 5 {
            return None;
        }
        let sol = lm::solve(
            &Geometric(points),
            DVector::from_vec(vec![c.x, c.y, r]),
            lm::Options {
                max_iterations: 50,
                relative_tolerance: 1e-14,
            },
        );
        c = Vector2::new(sol.params[0], sol.params[1]);
        r = sol.params[2];
        if !(r > 0.0) || !c.x.is_finite() || !c.y.is_finite() {
            return None;
        }
        let mut abs: Vec<f64> = sol.residuals.iter().map(|v| v.abs()).collect();
        let mid = abs.len() / 2;
        abs.select_nth_unstable_by(mid, f64::total_cmp);
        let sigma = 1.4826 * abs[mid];
        let gate = (4.0 * sigma).max(floor);
        let before = points.len();
        let mut kept = Vec::with_capacity(before);
        for (i, p) in points.iter().enumerate() {
            if sol.residuals[i].abs() <= gate {
                kept.push(*p);
            }
        }
        let n = points.len() as f64;
        let rms = (sol.cost / n).sqrt();
        let var = (sol.cost / (n - 3.0).max(1.0)).max(1e-6);
        let centre_sigma = sol
            .normal_inverse
            .as_ref()
            .map(|inv| Vector2::new((inv[(0, 0)] * var).sqrt(), (inv[(1, 1)] * var).sqrt()))
            .unwrap_or(Vector2::new(f64::INFINITY, f64::INFINITY));
        last = Some(CircleFit {
            centre: c,
            radius: r,
            centre_sigma,
            rms,
            inliers: points.len(),
        });
        if kept.len() == before {
            break;
        }
        *points = kept;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arc(c: Vector2<f64>, r: f64, from: f64, to: f64, n: usize) -> Vec<Vector2<f64>> {
        (0..n)
            .map(|i| {
                let a = from + (to - from) * i as f64 / (n - 1) as f64;
                c + r * Vector2::new(a.cos(), a.sin())
            })
            .collect()
    }

    #[test]
    fn exact_points_give_the_exact_circle() {
        let c = Vector2::new(812.3, 377.9);
        let mut pts = arc(c, 31.5, 0.0, 6.0, 40);
        let fit = fit_robust(&mut pts, 0.1).unwrap();
        assert!((fit.centre - c).norm() < 1e-9 && (fit.radius - 31.5).abs() < 1e-9);
    }

    #[test]
    fn a_half_arc_with_outliers() {
        let c = Vector2::new(10.0, -4.0);
        let mut pts = arc(c, 20.0, -1.5, 1.5, 30);
        pts.push(Vector2::new(40.0, 0.0));
        pts.push(Vector2::new(31.0, 9.0));
        let fit = fit_robust(&mut pts, 0.1).unwrap();
        assert_eq!(fit.inliers, 30);
        assert!((fit.centre - c).norm() < 1e-6, "{:?}", fit);
    }

    #[test]
    fn collinear_points_are_not_a_circle() {
        let mut pts: Vec<_> = (0..10)
            .map(|i| Vector2::new(f64::from(i), 2.0 * f64::from(i)))
            .collect();
        assert!(fit_robust(&mut pts, 0.1).is_none_or(|f| f.radius > 1e6));
    }
}
