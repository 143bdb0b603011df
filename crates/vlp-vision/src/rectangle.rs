//! Rectangle fits to edge points: the outline of a panel or a linear
//! fixture in the undistorted image.
//!
//! A lamp facing down and a camera looking up keep a rectangle a rectangle
//! (up to the mount's small tilt). Its edge points come from the ends of
//! lit rows, so a side parallel to the rows gives none: where two sides are
//! nearly horizontal, their place is bounded only by the first and last lit
//! rows, within a dark stripe. Those rows enter as weak bounds of that
//! width, and the fit's covariance says how well the centre is then known.

use nalgebra::{DVector, Vector2};
use vlp_geom::lm;

/// A rectangle fitted to edge points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RectangleFit {
    /// Centre, in the points' coordinates.
    pub centre: Vector2<f64>,
    /// Half the length and half the width (`half[0] >= half[1]`).
    pub half: [f64; 2],
    /// The length axis from +x towards +y, radians in (-pi/2, pi/2].
    pub angle: f64,
    /// Standard deviations of the centre (x, y).
    pub centre_sigma: Vector2<f64>,
    /// RMS distance of the inliers from the outline.
    pub rms: f64,
    /// Points kept.
    pub inliers: usize,
    /// Rows spanned by the points kept on each side (0 for fewer than 3
    /// points): the ends of the length axis (towards `-length`,
    /// `+length`), then the long sides (towards `-width`, `+width`), the
    /// length axis pointing along `angle`.
    pub side_rows: [f64; 4],
}

impl RectangleFit {
    /// The four corners, counter-clockwise in the points' axes.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (c, s) = (self.angle.cos(), self.angle.sin());
        let u = Vector2::new(c, s) * self.half[0];
        let w = Vector2::new(-s, c) * self.half[1];
        [
            self.centre - u - w,
            self.centre + u - w,
            self.centre + u + w,
            self.centre - u + w,
        ]
    }

    /// Whether the corner farthest along `+y` (`down`) or `-y` is placed by
    /// edge points on both its sides, each side's points spanning 4 rows
    /// or more: a corner the sides' lines meet at (at right angles, so well
    /// placed), whatever lies past it, and not one bounded only by the last
    /// lit row (whose ends, near a side cut by the frame, lie in 1 or 2
    /// rows).
    pub fn corner_from_edges(&self, down: bool) -> bool {
        let sign = if down { 1.0 } else { -1.0 };
        let (c, s) = (self.angle.cos(), self.angle.sin());
        // The corner's signs along the length and width axes: those that
        // take it farthest along `sign * y`.
        let along = usize::from(sign * s >= 0.0);
        let across = usize::from(sign * c >= 0.0);
        self.side_rows[along] >= 4.0 && self.side_rows[2 + across] >= 4.0
    }

    /// The radius of the disk of the same area.
    pub fn equal_area_radius(&self) -> f64 {
        (4.0 * self.half[0] * self.half[1] / std::f64::consts::PI).sqrt()
    }
}

/// `p` in the axes of the rectangle `(cx, cy, angle, a, b)`, less its half
/// extents: per axis, how far `|p|` lies past that side (negative inside).
fn past_sides(p: Vector2<f64>, params: &[f64]) -> Vector2<f64> {
    let (cx, cy, angle, a, b) = (params[0], params[1], params[2], params[3], params[4]);
    let (c, s) = (angle.cos(), angle.sin());
    let d = p - Vector2::new(cx, cy);
    Vector2::new(
        (c * d.x + s * d.y).abs() - a.abs(),
        (-s * d.x + c * d.y).abs() - b.abs(),
    )
}

/// Signed distance of `p` to the rectangle `(cx, cy, angle, a, b)`.
fn signed_distance(p: Vector2<f64>, params: &[f64]) -> f64 {
    let q = past_sides(p, params);
    Vector2::new(q.x.max(0.0), q.y.max(0.0)).norm() + q.x.max(q.y).min(0.0)
}

/// The lowest and highest y of the rectangle's corners.
fn y_extent(params: &[f64]) -> (f64, f64) {
    let (angle, a, b) = (params[2], params[3].abs(), params[4].abs());
    let reach = (a * angle.sin()).abs() + (b * angle.cos()).abs();
    (params[1] - reach, params[1] + reach)
}

struct Outline<'a> {
    points: &'a [Vector2<f64>],
    /// Where the outline's top and bottom are expected (half a dark stripe
    /// beyond the first and last lit rows' outer edges), and the weight of
    /// that expectation against one edge point's distance.
    rows: (f64, f64, f64),
}

impl lm::Problem for Outline<'_> {
    fn residual_count(&self) -> usize {
        self.points.len() + 2
    }
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        let params = p.as_slice();
        for (o, q) in out.iter_mut().zip(self.points) {
            *o = signed_distance(*q, params);
        }
        let (top, bottom, weight) = self.rows;
        let (lo, hi) = y_extent(params);
        let n = self.points.len();
        out[n] = (lo - top) * weight;
        out[n + 1] = (hi - bottom) * weight;
    }
}

/// Fits a rectangle to `points` (left and right ends of lit rows), the lit
/// rows spanning `first_row..=last_row`, a dark stripe at most
/// `dark_rows` tall; points more than `3 * max(rms, floor)` from the first
/// fit are dropped and the fit repeated. `None` for fewer than 8 points or
/// a fit that does not converge to a real rectangle.
pub fn fit_rectangle(
    points: &mut Vec<Vector2<f64>>,
    first_row: f64,
    last_row: f64,
    dark_rows: f64,
    floor: f64,
) -> Option<RectangleFit> {
    if points.len() < 8 {
        return None;
    }
    let start = moments_start(points)?;
    // The outline lies between the lit rows' outer edges and a dark
    // stripe beyond them: uniform over that stripe, as a Gaussian of its
    // mean and deviation, weighed against edge points of `floor` noise.
    let stripe = dark_rows.max(1.0);
    let rows_sigma = stripe / 12f64.sqrt();
    let (top, bottom) = (first_row - 0.5 - 0.5 * stripe, last_row + 0.5 + 0.5 * stripe);
    let fit = solve(points, (top, bottom, floor / rows_sigma), start)?;
    let cut = 3.0 * fit.1.max(floor);
    points.retain(|p| signed_distance(*p, fit.0.as_slice()).abs() <= cut);
    if points.len() < 8 {
        return None;
    }
    // Again, the bounds weighed against the edge points' own scatter: the
    // covariance scales both by that scatter, so that the bounds keep
    // their stripe's deviation however exact the edges are (a rectangle
    // whose ends run along the rows is placed along its length by them
    // alone).
    let weight = fit.1.max(0.02) / rows_sigma;
    let (params, rms, sigma) = solve(points, (top, bottom, weight), fit.0)?;
    // A side that no row's end falls on (one along the rows, or one past
    // the last lit row) is placed by the bounds alone, wherever the edge
    // points let it snap: the first and last lit rows end short of a
    // corner's softened light, and pull a free side to them. Its centre
    // is then known no better than those bounds.
    let (c, s) = (params[2].cos(), params[2].sin());
    let (on_side, _) = sides(
        points,
        Vector2::new(params[0], params[1]),
        params[2],
        [params[3].abs(), params[4].abs()],
    );
    let bound = rows_sigma / 2f64.sqrt();
    let sigma = sigma.map(|mut sd| {
        // Sides 0 and 1 end the first axis, 2 and 3 the second.
        for (pair, axis) in [([0, 1], Vector2::new(c, s)), ([2, 3], Vector2::new(-s, c))] {
            if pair.iter().any(|&k| on_side[k] < 3) {
                sd = sd.sup(&(axis.abs() * bound));
            }
        }
        sd
    });
    let (mut a, mut b, mut angle) = (params[3].abs(), params[4].abs(), params[2]);
    if b > a {
        std::mem::swap(&mut a, &mut b);
        angle += std::f64::consts::FRAC_PI_2;
    }
    // The length axis in (-pi/2, pi/2].
    angle = -(std::f64::consts::FRAC_PI_2 - angle).rem_euclid(std::f64::consts::PI) + std::f64::consts::FRAC_PI_2;
    if !(a.is_finite() && b > 0.5 && angle.is_finite()) {
        return None;
    }
    let centre = Vector2::new(params[0], params[1]);
    Some(RectangleFit {
        centre,
        half: [a, b],
        angle,
        centre_sigma: sigma.unwrap_or(Vector2::repeat(f64::INFINITY)),
        rms,
        inliers: points.len(),
        side_rows: sides(points, centre, angle, [a, b]).1,
    })
}

/// Points on each side of the rectangle `(centre, angle, half)`, in
/// [`RectangleFit::side_rows`]'s order, each counted for the side it lies
/// nearest to; and the rows each side's points span (0 for fewer than 3).
fn sides(points: &[Vector2<f64>], centre: Vector2<f64>, angle: f64, half: [f64; 2]) -> ([usize; 4], [f64; 4]) {
    let params = [centre.x, centre.y, angle, half[0], half[1]];
    let (c, s) = (angle.cos(), angle.sin());
    let mut on_side = [0usize; 4];
    let mut span = [(f64::INFINITY, f64::NEG_INFINITY); 4];
    for p in points {
        let d = p - centre;
        let past = past_sides(*p, &params);
        let side = if past.x > past.y {
            usize::from(c * d.x + s * d.y > 0.0)
        } else {
            2 + usize::from(-s * d.x + c * d.y > 0.0)
        };
        on_side[side] += 1;
        span[side] = (span[side].0.min(p.y), span[side].1.max(p.y));
    }
    let rows = std::array::from_fn(|k| if on_side[k] >= 3 { span[k].1 - span[k].0 } else { 0.0 });
    (on_side, rows)
}

/// Parameters, RMS edge distance and the centre's standard deviations
/// (`None` where the fit is singular).
type Solved = (DVector<f64>, f64, Option<Vector2<f64>>);

fn solve(points: &[Vector2<f64>], rows: (f64, f64, f64), start: DVector<f64>) -> Option<Solved> {
    let problem = Outline { points, rows };
    let sol = lm::solve(
        &problem,
        start,
        lm::Options {
            max_iterations: 60,
            relative_tolerance: 1e-10,
        },
    );
    if !sol.params.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = points.len();
    let sse: f64 = sol.residuals.rows(0, n).iter().map(|r| r * r).sum();
    let rms = (sse / n as f64).sqrt();
    let var = (sse / (n as f64 - 5.0).max(1.0)).max(1e-4);
    let sigma = sol
        .normal_inverse
        .map(|inv| Vector2::new((inv[(0, 0)] * var).max(0.0).sqrt(), (inv[(1, 1)] * var).max(0.0).sqrt()));
    Some((sol.params, rms, sigma))
}

/// A start from the points' second moments: their principal axis, and the
/// extents along it and across it.
fn moments_start(points: &[Vector2<f64>]) -> Option<DVector<f64>> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector2<f64>>() / n;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p - mean;
        sxx += d.x * d.x;
        sxy += d.x * d.y;
        syy += d.y * d.y;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let (c, s) = (angle.cos(), angle.sin());
    let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
    for p in points {
        let d = p - mean;
        let q = Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y);
        lo = lo.inf(&q);
        hi = hi.sup(&q);
    }
    let mid = (lo + hi) / 2.0;
    let centre = mean + Vector2::new(c * mid.x - s * mid.y, s * mid.x + c * mid.y);
    let half = (hi - lo) / 2.0;
    (half.x.is_finite() && half.y.is_finite())
        .then(|| DVector::from_vec(vec![centre.x, centre.y, angle, half.x.max(1.0), half.y.max(1.0)]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ends of the rows `rows` of a filled rectangle.
    fn row_ends(fit: &RectangleFit, rows: impl Iterator<Item = f64>) -> Vec<Vector2<f64>> {
        let corners = fit.corners();
        let mut out = Vec::new();
        for y in rows {
            let mut xs = Vec::new();
            for k in 0..4 {
                let (p, q) = (corners[k], corners[(k + 1) % 4]);
                if (p.y - y) * (q.y - y) < 0.0 {
                    xs.push(p.x + (q.x - p.x) * (y - p.y) / (q.y - p.y));
                }
            }
            if xs.len() == 2 {
                out.push(Vector2::new(xs[0].min(xs[1]), y));
                out.push(Vector2::new(xs[0].max(xs[1]), y));
            }
        }
        out
    }

    #[test]
    fn a_tilted_rectangle_is_found_from_its_lit_rows() {
        let truth = RectangleFit {
            centre: Vector2::new(400.3, 300.7),
            half: [120.0, 20.0],
            angle: 0.4,
            centre_sigma: Vector2::zeros(),
            rms: 0.0,
            inliers: 0,
            side_rows: [0.0; 4],
        };
        // Lit stripes: 10 rows on, 8 off.
        let rows = (0..800).map(f64::from).filter(|y| (y.rem_euclid(18.0)) < 10.0);
        let mut pts = row_ends(&truth, rows);
        let (lo, hi) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p.y), h.max(p.y)));
        let fit = fit_rectangle(&mut pts, lo, hi, 8.0, 0.3).unwrap();
        // Exact edge points fix it; the soft row bounds move it by little.
        assert!((fit.centre - truth.centre).norm() < 0.02, "{fit:?}");
        assert!(
            (fit.half[0] - 120.0).abs() < 0.05 && (fit.half[1] - 20.0).abs() < 0.05,
            "{fit:?}"
        );
        assert!((fit.angle - 0.4).abs() < 1e-3, "{}", fit.angle);
        assert!(fit.rms < 0.02, "{fit:?}");
        // Both corners at the ends of its rows lie where steep sides meet.
        assert!(fit.corner_from_edges(true) && fit.corner_from_edges(false), "{fit:?}");
    }

    #[test]
    fn a_corner_cut_off_by_the_last_lit_row_is_not_placed_by_edges() {
        // A rectangle at 45 degrees whose rows end 22 rows short of its
        // lowest corner (the frame's border there): that corner's sides
        // have edge points, yet a rectangle level with the rows would not.
        let diamond = RectangleFit {
            centre: Vector2::new(300.0, 200.0),
            half: [80.0, 50.0],
            angle: std::f64::consts::FRAC_PI_4,
            centre_sigma: Vector2::zeros(),
            rms: 0.0,
            inliers: 0,
            side_rows: [0.0; 4],
        };
        let mut pts = row_ends(&diamond, (109..=270).map(f64::from));
        let fit = fit_rectangle(&mut pts, 109.0, 270.0, 8.0, 0.3).unwrap();
        assert!(fit.corner_from_edges(true), "{fit:?}");
        assert!((fit.centre - diamond.centre).norm() < 0.05, "{fit:?}");
        let level = RectangleFit {
            angle: 0.0,
            half: [80.0, 40.0],
            ..diamond
        };
        let mut pts = row_ends(&level, (170..=230).map(f64::from));
        let fit = fit_rectangle(&mut pts, 170.0, 230.0, 8.0, 0.3).unwrap();
        assert!(!fit.corner_from_edges(true) && !fit.corner_from_edges(false), "{fit:?}");
    }

    #[test]
    fn a_level_rectangle_s_height_is_only_bounded_by_its_lit_rows() {
        let truth = RectangleFit {
            centre: Vector2::new(200.0, 150.0),
            half: [60.0, 30.0],
            angle: 0.0,
            centre_sigma: Vector2::zeros(),
            rms: 0.0,
            inliers: 0,
            side_rows: [0.0; 4],
        };
        let rows = (121..=179).map(f64::from);
        let mut pts = row_ends(&truth, rows);
        let fit = fit_rectangle(&mut pts, 121.0, 179.0, 12.0, 0.3).unwrap();
        assert!((fit.centre.x - 200.0).abs() < 1e-3, "{fit:?}");
        assert!((fit.centre.y - 150.0).abs() < 1.0, "{fit:?}");
        // Left and right edges fix x well; y rests on the soft bounds.
        assert!(fit.centre_sigma.y > 5.0 * fit.centre_sigma.x, "{:?}", fit.centre_sigma);
        assert!(!fit.corner_from_edges(true), "{fit:?}");
    }
}
