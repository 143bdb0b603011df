//! Two touching lamps in one candidate: the two circles their edge points
//! lie on.

use nalgebra::Vector2;

use crate::circle::{CircleFit, fit_robust};

/// The two circles that edge points of two touching lamps lie on, each
/// with the row span of its points: a deterministic RANSAC over point
/// triples (a circle through three points, its inliers within 0.7 px), the
/// best circle refined by the robust fit, its points removed, and again.
/// `None` unless both circles hold at least 12 points, fit them closely,
/// have radii in `[r_min, r_max]` and are distinct lamps.
pub(super) fn two_circles(points: &[Vector2<f64>], r_min: f64, r_max: f64) -> Vec<(CircleFit, f64)> {
    let best_circle = |pts: &[Vector2<f64>]| -> Option<Vec<Vector2<f64>>> {
        let n = pts.len();
        if n < 12 {
            return None;
        }
        let mut state: u64 = 0x2545_F491_4F6C_DD1D;
        let mut pick = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 33) % n as u64) as usize
        };
        let mut best: Option<(usize, Vector2<f64>, f64)> = None;
        for _ in 0..300 {
            let (i, j, k) = (pick(), pick(), pick());
            if i == j || j == k || i == k {
                continue;
            }
            let Some((c, r)) = vlp_geom::circle::through_three(pts[i], pts[j], pts[k]) else {
                continue;
            };
            if !(r >= r_min && r <= r_max) {
                continue;
            }
            let count = pts.iter().filter(|p| ((*p - c).norm() - r).abs() < 0.7).count();
            if best.is_none_or(|(b, _, _)| count > b) {
                best = Some((count, c, r));
            }
        }
        let (count, c, r) = best?;
        (count >= 12).then(|| {
            pts.iter()
                .filter(|p| ((*p - c).norm() - r).abs() < 1.5)
                .copied()
                .collect()
        })
    };
    let span = |pts: &[Vector2<f64>]| {
        let (lo, hi) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
        hi - lo
    };
    let Some(mut first) = best_circle(points) else {
        return Vec::new();
    };
    let Some(a) = fit_robust(&mut first, 0.3) else {
        return Vec::new();
    };
    let rest: Vec<Vector2<f64>> = points
        .iter()
        .filter(|p| ((*p - a.centre).norm() - a.radius).abs() >= 1.5)
        .copied()
        .collect();
    let Some(mut second) = best_circle(&rest) else {
        return Vec::new();
    };
    let Some(b) = fit_robust(&mut second, 0.3) else {
        return Vec::new();
    };
    let good =
        |f: &CircleFit| f.inliers >= 12 && f.rms < 0.5 + 0.05 * f.radius && f.radius >= r_min && f.radius <= r_max;
    if !(good(&a) && good(&b)) || (a.centre - b.centre).norm() < a.radius.max(b.radius) {
        return Vec::new();
    }
    vec![(a, span(&first)), (b, span(&second))]
}
