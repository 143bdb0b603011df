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
            let j = jacobian_row(q, c);
            for k in 0..3 {
                out[(i, k)] = j[k];
            }
        }
    }
}

/// A point's row of the geometric fit's Jacobian (centre x, y, radius)
/// about the circle centred at `c`.
fn jacobian_row(q: &Vector2<f64>, c: Vector2<f64>) -> Vector3<f64> {
    let d = q - c;
    let n = d.norm().max(1e-12);
    Vector3::new(-d.x / n, -d.y / n, -1.0)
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

/// The spread of the centre of `fit` when each group of `points` is left
/// out in turn (a jackknife over the groups), standard deviations (x, y).
/// A group is a lit stripe, a run of points whose rows lie within `gap`
/// of the next; where there are fewer than three, a block of rows `block`
/// tall. `None` for fewer than three groups of either kind.
///
/// An outline's points are not independent: the rows of one lit stripe
/// share its exposure, its level and the lens's blur across them, and
/// their edges move together. The fit's residuals then understate the
/// centre's uncertainty; leaving out a stripe at a time measures it (a
/// block at a time, the blur's share of it). Each refit is one
/// Gauss-Newton step from `fit` without the group (the residuals are
/// small: the step is the refit to first order).
pub fn group_jackknife(points: &[Vector2<f64>], fit: &CircleFit, gap: f64, block: f64) -> Option<Vector2<f64>> {
    let mut sorted = points.to_vec();
    sorted.sort_by(|a, b| a.y.total_cmp(&b.y));
    let normal = sorted
        .iter()
        .map(|q| jacobian_row(q, fit.centre))
        .fold(Matrix3::zeros(), |m, j| m + j * j.transpose());
    jackknife(&sorted, fit, &normal, |_, prev, next| next - prev > gap)
        .or_else(|| jackknife(&sorted, fit, &normal, |start, _, next| next - start >= block))
}

/// [`group_jackknife`] over `sorted` (by row), with the fit's normal
/// matrix over all of them, a group ending before the next point where
/// `ends(group's first row, this row, next row)`.
fn jackknife(
    sorted: &[Vector2<f64>],
    fit: &CircleFit,
    normal: &Matrix3<f64>,
    ends: impl Fn(f64, f64, f64) -> bool,
) -> Option<Vector2<f64>> {
    let mut centres: Vec<Vector2<f64>> = Vec::new();
    let mut group = (Matrix3::zeros(), Vector3::zeros());
    let mut start = sorted.first()?.y;
    for (k, q) in sorted.iter().enumerate() {
        let j = jacobian_row(q, fit.centre);
        let r = (q - fit.centre).norm() - fit.radius;
        group.0 += j * j.transpose();
        group.1 += j * r;
        let next = sorted.get(k + 1);
        if next.is_none_or(|next| ends(start, q.y, next.y)) {
            // Without the group the gradient is minus its share.
            let step = (normal - group.0).try_inverse()? * group.1;
            centres.push(fit.centre + Vector2::new(step.x, step.y));
            group = (Matrix3::zeros(), Vector3::zeros());
            start = next.map_or(start, |p| p.y);
        }
    }
    let n = centres.len();
    if n < 3 {
        return None;
    }
    let mean = centres.iter().sum::<Vector2<f64>>() / n as f64;
    let spread = centres
        .iter()
        .map(|c| (c - mean).component_mul(&(c - mean)))
        .sum::<Vector2<f64>>();
    let sigma = (spread * ((n - 1) as f64 / n as f64)).map(f64::sqrt);
    (sigma.x.is_finite() && sigma.y.is_finite()).then_some(sigma)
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

    /// A disk's row ends in lit stripes of 6 rows every 12, each stripe's
    /// ends moved together by `shift(stripe)` pixels along the row.
    fn striped_outline(c: Vector2<f64>, r: f64, shift: impl Fn(usize) -> f64) -> Vec<Vector2<f64>> {
        let mut pts = Vec::new();
        for y in -29..=29 {
            let k = (y + 29) as usize;
            if k % 12 >= 6 {
                continue;
            }
            let half = (r * r - f64::from(y * y)).sqrt();
            let dx = shift(k / 12);
            pts.push(c + Vector2::new(-half + dx, f64::from(y)));
            pts.push(c + Vector2::new(half + dx, f64::from(y)));
        }
        pts
    }

    #[test]
    fn a_stripe_moved_as_a_whole_widens_the_centre_s_sigma() {
        let c = Vector2::new(100.25, 80.5);
        let mut exact = striped_outline(c, 30.0, |_| 0.0);
        let fit = fit_robust(&mut exact, 0.1).unwrap();
        let spread = group_jackknife(&exact, &fit, 1.5, 4.0).unwrap();
        assert!(spread.norm() < 1e-9, "{spread:?}");
        // Five stripes, each read off by a tenth or two of a pixel: the
        // residuals within a stripe say nothing of it, leaving a stripe
        // out does.
        let shifts = [0.2, -0.15, 0.1, -0.2, 0.25];
        let mut moved = striped_outline(c, 30.0, |g| shifts[g]);
        let fit = fit_robust(&mut moved, 0.5).unwrap();
        let spread = group_jackknife(&moved, &fit, 1.5, 4.0).unwrap();
        let err = (fit.centre - c).x.abs();
        assert!(
            spread.x > 2.0 * fit.centre_sigma.x,
            "{spread:?} against {:?}",
            fit.centre_sigma
        );
        assert!(err <= 3.0 * spread.x, "{err} off at {}", spread.x);
    }

    #[test]
    fn one_stripe_is_left_out_by_blocks_of_rows() {
        let c = Vector2::new(50.0, 50.0);
        let one: Vec<Vector2<f64>> = striped_outline(c, 30.0, |_| 0.0)
            .into_iter()
            .filter(|p| p.y < c.y - 23.0)
            .collect();
        let fit = CircleFit {
            centre: c,
            radius: 30.0,
            centre_sigma: Vector2::zeros(),
            rms: 0.0,
            inliers: one.len(),
        };
        // One stripe of 6 rows: blocks of 2, 2 and 2 rows.
        assert!(group_jackknife(&one, &fit, 1.5, 2.0).is_some());
        // Blocks of 4 rows: two, too few.
        assert!(group_jackknife(&one, &fit, 1.5, 4.0).is_none());
    }
}
