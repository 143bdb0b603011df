//! Circles in the plane.

use nalgebra::Vector2;

/// The circle through three points: its centre and radius. `None` when the
/// points are collinear (or nearly: the triangle's doubled area is below
/// 1e-12 of its longer side from `a` squared), where no finite circle fits
/// to working precision.
///
/// Worked relative to `a`, so that points far from the origin (pixels of a
/// large frame) keep their precision.
pub fn through_three(a: Vector2<f64>, b: Vector2<f64>, c: Vector2<f64>) -> Option<(Vector2<f64>, f64)> {
    let (b, c) = (b - a, c - a);
    let d = 2.0 * (b.x * c.y - b.y * c.x);
    let (bb, cc) = (b.norm_squared(), c.norm_squared());
    if !(d.abs() > 1e-12 * bb.max(cc)) {
        return None;
    }
    let centre = Vector2::new((c.y * bb - b.y * cc) / d, (b.x * cc - c.x * bb) / d);
    Some((a + centre, centre.norm()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn collinear_and_coincident_points_have_no_circle() {
        let p = |x, y| Vector2::new(x, y);
        assert!(through_three(p(0.0, 0.0), p(1.0, 1.0), p(2.0, 2.0)).is_none());
        assert!(through_three(p(5.0, 5.0), p(5.0, 5.0), p(5.0, 5.0)).is_none());
        let (c, r) = through_three(p(1.0, 0.0), p(0.0, 1.0), p(-1.0, 0.0)).unwrap();
        assert!(c.norm() < 1e-15 && (r - 1.0).abs() < 1e-15);
    }

    proptest! {
        /// Three points on a circle anywhere in a large frame give it back.
        #[test]
        fn points_on_a_circle_give_it_back(
            cx in -3000.0..3000.0f64, cy in -3000.0..3000.0f64, r in 0.5..500.0f64,
            t in proptest::array::uniform3(0.0..std::f64::consts::TAU),
        ) {
            let on = |a: f64| Vector2::new(cx + r * a.cos(), cy + r * a.sin());
            // Angles at least 0.1 rad apart: a well-shaped triangle.
            let gap = |a: f64, b: f64| (a - b).rem_euclid(std::f64::consts::TAU).min((b - a).rem_euclid(std::f64::consts::TAU));
            prop_assume!(gap(t[0], t[1]) > 0.1 && gap(t[1], t[2]) > 0.1 && gap(t[0], t[2]) > 0.1);
            let (c, rr) = through_three(on(t[0]), on(t[1]), on(t[2])).unwrap();
            prop_assert!((c - Vector2::new(cx, cy)).norm() < 1e-6 * r.max(1.0));
            prop_assert!((rr - r).abs() < 1e-6 * r.max(1.0));
        }
    }
}
