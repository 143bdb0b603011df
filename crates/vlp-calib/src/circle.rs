//! The smallest circle that encloses a set of points (the seed's
//! "dispersion circle").

use nalgebra::Vector2;

/// A circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre.
    pub centre: Vector2<f64>,
    /// Radius.
    pub radius: f64,
}

impl Circle {
    fn contains(&self, p: &Vector2<f64>) -> bool {
        (p - self.centre).norm() <= self.radius * (1.0 + 1e-12) + 1e-12
    }

    fn of_two(a: &Vector2<f64>, b: &Vector2<f64>) -> Self {
        let centre = 0.5 * (a + b);
        Self {
            centre,
            radius: (a - centre).norm(),
        }
    }

    /// The circle through three points; `None` when they are collinear.
    fn of_three(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>) -> Option<Self> {
        vlp_geom::circle::through_three(*a, *b, *c).map(|(centre, radius)| Self { centre, radius })
    }
}

/// The smallest enclosing circle of `points` (Welzl's algorithm in its
/// iterative form; expected linear time for points in random order, exact
/// for any order). `None` for no points.
pub fn smallest_enclosing_circle(points: &[Vector2<f64>]) -> Option<Circle> {
    let first = points.first()?;
    let mut c = Circle {
        centre: *first,
        radius: 0.0,
    };
    for i in 1..points.len() {
        if c.contains(&points[i]) {
            continue;
        }
        c = Circle {
            centre: points[i],
            radius: 0.0,
        };
        for j in 0..i {
            if c.contains(&points[j]) {
                continue;
            }
            c = Circle::of_two(&points[i], &points[j]);
            for k in 0..j {
                if c.contains(&points[k]) {
                    continue;
                }
                // Collinear: the two farthest apart span the circle.
                c = Circle::of_three(&points[i], &points[j], &points[k]).unwrap_or_else(|| {
                    let pairs = [(i, j), (i, k), (j, k)];
                    let (a, b) = pairs
                        .into_iter()
                        .max_by(|x, y| {
                            (points[x.0] - points[x.1])
                                .norm()
                                .total_cmp(&(points[y.0] - points[y.1]).norm())
                        })
                        .unwrap_or((i, j));
                    Circle::of_two(&points[a], &points[b])
                });
            }
        }
    }
    Some(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_circles() {
        let p = |x, y| Vector2::new(x, y);
        let c = smallest_enclosing_circle(&[p(0.0, 0.0), p(2.0, 0.0), p(1.0, 0.1)]).unwrap();
        assert!((c.centre - p(1.0, 0.0)).norm() < 1e-12 && (c.radius - 1.0).abs() < 1e-12);
        let c =
            smallest_enclosing_circle(&[p(1.0, 0.0), p(-1.0, 0.0), p(0.0, 1.0), p(0.0, -1.0), p(0.2, 0.3)]).unwrap();
        assert!(c.centre.norm() < 1e-12 && (c.radius - 1.0).abs() < 1e-12);
        assert!(smallest_enclosing_circle(&[]).is_none());
        let one = smallest_enclosing_circle(&[p(3.0, 4.0)]).unwrap();
        assert_eq!(one.radius, 0.0);
        // Collinear points.
        let c = smallest_enclosing_circle(&[p(0.0, 0.0), p(1.0, 1.0), p(3.0, 3.0), p(2.0, 2.0)]).unwrap();
        assert!((c.centre - p(1.5, 1.5)).norm() < 1e-12);
    }

    proptest! {
        #[test]
        fn encloses_all_and_is_minimal(pts in proptest::collection::vec((-10.0f64..10.0, -10.0f64..10.0), 1..40)) {
            let pts: Vec<Vector2<f64>> = pts.into_iter().map(|(x, y)| Vector2::new(x, y)).collect();
            let c = smallest_enclosing_circle(&pts).unwrap();
            for p in &pts {
                prop_assert!((p - c.centre).norm() <= c.radius + 1e-9);
            }
            // Minimal: no circle of a smaller radius through the hull is
            // possible, so at least two points lie on the boundary (or one
            // point only).
            let on = pts.iter().filter(|p| ((*p - c.centre).norm() - c.radius).abs() < 1e-7).count();
            prop_assert!(on >= 2 || c.radius == 0.0);
        }
    }
}
