//! The convex hull of points in the plane.

use nalgebra::Vector2;

/// The corners of the convex hull of `points`, counter-clockwise in a
/// frame with y up (clockwise in an image's, y down), from the point of
/// least x (then least y); collinear points on an edge are left out.
/// Fewer than three distinct points are returned as they are, deduplicated.
pub fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points
        .iter()
        .copied()
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .collect();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    // Andrew's monotone chain: the lower hull left to right, then the
    // upper hull right to left, each dropping points that do not turn left.
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for q in &p {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(*q);
    }
    // The upper chain keeps the lower one's corners.
    let floor = hull.len() + 1;
    for q in p.iter().rev().skip(1) {
        while hull.len() >= floor && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(*q);
    }
    // The last point is the first again.
    hull.pop();
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_with_points_inside_and_on_its_edges() {
        let mut pts = vec![
            Vector2::new(0.0, 0.0),
            Vector2::new(2.0, 0.0),
            Vector2::new(2.0, 2.0),
            Vector2::new(0.0, 2.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(0.5, 1.5),
        ];
        pts.reverse();
        let hull = convex_hull(&pts);
        assert_eq!(
            hull,
            vec![
                Vector2::new(0.0, 0.0),
                Vector2::new(2.0, 0.0),
                Vector2::new(2.0, 2.0),
                Vector2::new(0.0, 2.0)
            ]
        );
    }

    #[test]
    fn few_or_collinear_points() {
        assert!(convex_hull(&[]).is_empty());
        let two = [Vector2::new(1.0, 1.0), Vector2::new(1.0, 1.0), Vector2::new(3.0, 1.0)];
        assert_eq!(convex_hull(&two).len(), 2);
        let line: Vec<Vector2<f64>> = (0..5).map(|i| Vector2::new(f64::from(i), 2.0 * f64::from(i))).collect();
        assert_eq!(convex_hull(&line), vec![line[0], line[4]]);
    }

    #[test]
    fn every_point_lies_inside_or_on_the_hull() {
        // A deterministic scatter (a quasi-random sequence in a disk).
        let pts: Vec<Vector2<f64>> = (0..200)
            .map(|i| {
                let t = f64::from(i);
                let (r, a) = ((t * 0.618_034).fract().sqrt() * 10.0, t * 2.399_963);
                Vector2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let hull = convex_hull(&pts);
        assert!(hull.len() >= 8);
        for p in &pts {
            for k in 0..hull.len() {
                let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
                assert!((b - a).perp(&(p - a)) >= -1e-9, "{p} outside edge {a} {b}");
            }
        }
    }
}
