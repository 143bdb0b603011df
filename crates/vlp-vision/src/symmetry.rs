//! A lamp's centre as the centre of its radiance's point symmetry.
//!
//! An LED array's outline is ragged at the pitch of its chips, and a row's
//! outer chips may fall in a dark stripe: its outline places the centre to
//! a few tenths of a pixel. The chips themselves lie symmetric about the
//! centre, each with sharp sides, so the point about which the image best
//! matches its own half-turn places the centre from every chip at once.
//! The rolling shutter's stripes break that symmetry between a row and its
//! mirror row, so only pairs of samples whose rows both lie inside a lit
//! stripe are compared. A smooth change of brightness across the lamp
//! (vignetting, a tilted diffuser) is fitted with the centre, as a factor
//! `1 + g . d` on the lamp's light, so that it does not pull the centre.
//!
//! The comparison is made in undistorted pixels, where a lamp's image is
//! symmetric; the samples are read in the distorted frame.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

/// Pairs of samples in lit rows needed for a centre.
const MIN_PAIRS: usize = 64;
/// Centres of symmetry whose mismatch is within this factor of the best's
/// are plausible.
const PLAUSIBLE_RATIO: f64 = 3.0;
/// The fit's starts around the outline's centre, pixels: a quarter of an
/// LED array's pitch or so at the distances a lamp is read.
const START_STEP_PX: f64 = 2.5;
/// The fit's starts, in steps of [`START_STEP_PX`] from the outline's
/// centre: the centre, then one and two steps along each axis.
const STARTS: [[f64; 2]; 9] = [
    [0.0, 0.0],
    [1.0, 0.0],
    [-1.0, 0.0],
    [0.0, 1.0],
    [0.0, -1.0],
    [2.0, 0.0],
    [-2.0, 0.0],
    [0.0, 2.0],
    [0.0, -2.0],
];
/// Centres closer than this (pixels) are one.
const DISTINCT_PX: f64 = 0.5;
/// Gauss-Newton steps at most.
const MAX_ITERATIONS: usize = 12;
/// Choices of the pairs about the latest centre, at most.
const MAX_SELECTIONS: usize = 3;
/// A step this small (pixels) ends the iteration.
const CONVERGED_PX: f64 = 1e-3;
/// Huber's threshold, in robust standard deviations of the residuals: a
/// speck, a hot pixel or a streak on one side of a pair is down-weighted.
const HUBER_K: f64 = 2.5;
/// Neighbouring pairs share pixels through the interpolation and the
/// lens's blur: their residuals are not independent, and the centre's
/// standard deviation from the fit is widened by this factor (about the
/// square root of the pixels one blurred sample spans).
const CORRELATION_WIDENING: f64 = 2.0;

/// What [`symmetric_centre`] compares.
pub struct SymmetryProblem<S, D, R> {
    /// The frame's level at a pixel (column, row); `None` where it may
    /// not be read.
    pub level: S,
    /// An undistorted pixel's place in the distorted frame.
    pub distort: D,
    /// Whether a frame row was exposed only while the lamp was on (the
    /// stripes are the sensor's, in time: the lens does not blur them).
    pub lit_row: R,
    /// Where the lamp lies about its centre (its outline grown by the
    /// lens's blur).
    pub extent: Extent,
    /// The level the lamp's light adds to (the ceiling's, or the dark).
    pub background: f64,
}

/// A lamp's outline about its centre, undistorted pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Extent {
    /// A disk.
    Disk {
        /// Radius, pixels.
        radius_px: f64,
    },
    /// A rectangle.
    Rectangle {
        /// Half its length and half its width, pixels.
        half_px: [f64; 2],
        /// Its length axis from +x towards +y, radians.
        angle_rad: f64,
    },
}

impl Extent {
    fn contains(&self, d: Vector2<f64>) -> bool {
        match *self {
            Extent::Disk { radius_px } => d.norm() <= radius_px,
            Extent::Rectangle { half_px, angle_rad } => {
                let (c, s) = (angle_rad.cos(), angle_rad.sin());
                (c * d.x + s * d.y).abs() <= half_px[0] && (-s * d.x + c * d.y).abs() <= half_px[1]
            }
        }
    }

    /// The largest offset inside, in either axis, pixels.
    fn reach_px(&self) -> f64 {
        match *self {
            Extent::Disk { radius_px } => radius_px,
            Extent::Rectangle { half_px, .. } => half_px[0].hypot(half_px[1]),
        }
    }
}

/// The centre of symmetry [`symmetric_centre`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetricCentre {
    /// Undistorted pixels.
    pub centre: Vector2<f64>,
    /// The larger of the centre's two standard deviations, pixels.
    pub sigma_px: f64,
    /// Sample pairs compared at the end.
    pub pairs: usize,
}

/// Buffers of [`symmetric_centre`], reused from one start of its fit to the
/// next (and from lamp to lamp, where the caller keeps them).
#[derive(Debug, Default)]
pub struct SymmetryBuffers {
    offsets: Vec<Vector2<f64>>,
    residuals: Vec<f64>,
}

/// Catmull-Rom's cubic weights of the four samples around a point at
/// fraction `t` past the second, and their derivatives by `t`.
fn cubic_weights(t: f64) -> ([f64; 4], [f64; 4]) {
    let (t2, t3) = (t * t, t * t * t);
    (
        [
            0.5 * (-t3 + 2.0 * t2 - t),
            0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
            0.5 * (-3.0 * t3 + 4.0 * t2 + t),
            0.5 * (t3 - t2),
        ],
        [
            0.5 * (-3.0 * t2 + 4.0 * t - 1.0),
            0.5 * (9.0 * t2 - 10.0 * t),
            0.5 * (-9.0 * t2 + 8.0 * t + 1.0),
            0.5 * (3.0 * t2 - 2.0 * t),
        ],
    )
}

/// The level at `p` and its gradient, interpolated cubically along the
/// row and linearly between two rows (`None` where any of the 8 pixels
/// may not be read). Linear interpolation along a row errs by a few
/// percent of a chip's contrast, and not alike at a point and its mirror:
/// it would pull the centre towards a pixel. Across rows, the two rows
/// read are all that a short lit stripe may hold.
fn level_and_gradient<L: Fn(i64, i64) -> Option<f64>>(level: &L, p: Vector2<f64>) -> Option<(f64, Vector2<f64>)> {
    if !(p.x.is_finite() && p.y.is_finite()) {
        return None;
    }
    let (x0, y0) = (p.x.floor(), p.y.floor());
    let (wx, dwx) = cubic_weights(p.x - x0);
    let fy = p.y - y0;
    let (x0, y0) = (x0 as i64 - 1, y0 as i64);
    let mut rows = [(0.0, 0.0); 2];
    for (j, row) in rows.iter_mut().enumerate() {
        for (i, (&wxi, &dwxi)) in wx.iter().zip(&dwx).enumerate() {
            let s = level(x0 + i as i64, y0 + j as i64)?;
            row.0 += wxi * s;
            row.1 += dwxi * s;
        }
    }
    let v = (1.0 - fy) * rows[0].0 + fy * rows[1].0;
    let gx = (1.0 - fy) * rows[0].1 + fy * rows[1].1;
    let gy = rows[1].0 - rows[0].0;
    Some((v, Vector2::new(gx, gy)))
}

/// The normal equations of one pass over the pairs, at centre `c` and
/// brightness gradient `g`, with Huber weights at residual scale `scale`
/// (none where `None`); also the pairs used and the residuals.
struct Pass {
    jtj: Matrix4<f64>,
    jtr: Vector4<f64>,
    weighted_sq: f64,
    weights: f64,
    /// The weighted sum of the pairs' squared levels (their mean's).
    weighted_level_sq: f64,
    pairs: usize,
}

/// The centre about which the lamp's image best matches its half-turn,
/// near `start` (undistorted pixels, the outline's centre).
///
/// A lattice of chips matches its half-turn about every chip and about
/// every point halfway between two; only the outline tells the lamp's
/// centre from the others, and the mismatch does not (a point between
/// chips may match as well as the centre, where the rows that would tell
/// are dark). So the fit is started at `start` and 2.5 px and twice that
/// away along each axis; of the centres found that match plausibly
/// (within 3 times the best's mismatch), the one nearest
/// `start` is kept if it is the only one and lies within 2.5 px of
/// `start`: another that matches as plausibly is a centre the match cannot
/// tell from it, and the outline, known only to the chips' spacing,
/// cannot either. `None` otherwise, where too few pairs lie in lit rows
/// (fewer than 64), or where no fit converges.
pub fn symmetric_centre<S, D, R>(
    problem: &SymmetryProblem<S, D, R>,
    start: Vector2<f64>,
    buffers: &mut SymmetryBuffers,
) -> Option<SymmetricCentre>
where
    S: Fn(i64, i64) -> Option<f64>,
    D: Fn(Vector2<f64>) -> Vector2<f64>,
    R: Fn(i64) -> bool,
{
    let mut found: Vec<Converged> = STARTS
        .iter()
        .filter_map(|&step| problem.converge(start + START_STEP_PX * Vector2::from(step), buffers))
        .collect();
    let best = found.iter().map(|c| c.mismatch).min_by(f64::total_cmp)?;
    found.retain(|c| c.mismatch <= PLAUSIBLE_RATIO * best);
    let distance = |c: &Converged| (c.centre.centre - start).norm();
    let nearest = *found.iter().min_by(|a, b| distance(a).total_cmp(&distance(b)))?;
    // Another distinct centre that matches as plausibly (the same one,
    // found from two starts, is within a fraction of a pixel) is one the
    // match cannot tell from this one, and the outline, known only to the
    // chips' spacing, cannot either.
    let alone = found
        .iter()
        .all(|c| (c.centre.centre - nearest.centre.centre).norm() <= DISTINCT_PX);
    (alone && distance(&nearest) <= START_STEP_PX).then_some(nearest.centre)
}

/// A fit's end: its centre and its mismatch (the weighted squared
/// residuals over the pairs' weighted squared levels).
#[derive(Debug, Clone, Copy)]
struct Converged {
    centre: SymmetricCentre,
    mismatch: f64,
}

impl<S, D, R> SymmetryProblem<S, D, R>
where
    S: Fn(i64, i64) -> Option<f64>,
    D: Fn(Vector2<f64>) -> Vector2<f64>,
    R: Fn(i64) -> bool,
{
    /// Gauss-Newton from `start`, with the pairs chosen there, then again
    /// with the pairs chosen about the centre found, until choosing them
    /// again no longer moves it. Pairs chosen about a start a pixel off
    /// hold samples whose mirrors lie in dark rows about the lamp's
    /// centre: down-weighted, they still pull the fit by hundredths of a
    /// pixel.
    fn converge(&self, start: Vector2<f64>, buffers: &mut SymmetryBuffers) -> Option<Converged> {
        let mut c = start;
        let mut g = Vector2::zeros();
        let mut scale: Option<f64> = None;
        let mut settled = false;
        for _ in 0..MAX_SELECTIONS {
            let chosen_at = c;
            // Within one selection the pairs stay: were they chosen again
            // at each step, the sum would jump as rows come in and out,
            // and the steps with it.
            self.select_pairs(chosen_at, &mut buffers.offsets);
            (c, g, scale) = self.iterate(c, g, scale, buffers)?;
            if (c - chosen_at).norm() < CONVERGED_PX {
                settled = true;
                break;
            }
        }
        if !settled {
            return None;
        }
        let SymmetryBuffers { offsets, residuals } = buffers;
        // Only the pairs still in lit rows about the centre found.
        offsets.retain(|&d| self.lit_taps(c + d) && self.lit_taps(c - d));
        let pass = self.one_pass(offsets, c, g, scale, residuals)?;
        let dof = pass.pairs.checked_sub(4).filter(|&n| n > 0)? as f64;
        // The mismatch relative to the light compared: centres with other
        // pairs (more of the dark, or of a dim end) compare fairly.
        let mismatch = pass.weighted_sq / pass.weighted_level_sq.max(1e-300);
        // The weighted residual variance, per unit weight.
        let variance = pass.weighted_sq / dof * (pass.pairs as f64 / pass.weights.max(1e-9));
        let cov = pass.jtj.try_inverse()?.fixed_view::<2, 2>(0, 0).into_owned() * variance;
        let sigma_px = CORRELATION_WIDENING * cov[(0, 0)].max(cov[(1, 1)]).max(0.0).sqrt();
        (sigma_px.is_finite() && mismatch.is_finite()).then_some(Converged {
            centre: SymmetricCentre {
                centre: c,
                sigma_px,
                pairs: pass.pairs,
            },
            mismatch,
        })
    }

    /// Gauss-Newton steps over the chosen pairs from centre `c` and
    /// gradient `g` until a step is below [`CONVERGED_PX`]; `None` where
    /// it does not get there in [`MAX_ITERATIONS`].
    fn iterate(
        &self,
        mut c: Vector2<f64>,
        mut g: Vector2<f64>,
        mut scale: Option<f64>,
        buffers: &mut SymmetryBuffers,
    ) -> Option<(Vector2<f64>, Vector2<f64>, Option<f64>)> {
        let SymmetryBuffers { offsets, residuals } = buffers;
        for _ in 0..MAX_ITERATIONS {
            let pass = self.one_pass(offsets, c, g, scale, residuals)?;
            scale = Some(robust_scale(residuals)?);
            let step = pass.jtj.cholesky()?.solve(&(-pass.jtr));
            if !step.iter().all(|v| v.is_finite()) {
                return None;
            }
            c += Vector2::new(step[0], step[1]);
            g += Vector2::new(step[2], step[3]);
            if step[0].hypot(step[1]) < CONVERGED_PX {
                return Some((c, g, scale));
            }
        }
        None
    }

    /// Whether both rows the interpolation at `p`'s place in the frame
    /// reads were lit.
    fn lit_taps(&self, p: Vector2<f64>) -> bool {
        let y = (self.distort)(p).y;
        if !y.is_finite() {
            return false;
        }
        let y0 = y.floor() as i64;
        (self.lit_row)(y0) && (self.lit_row)(y0 + 1)
    }

    /// The offsets `d` (one of each pair `d`, `-d`) on the lamp whose pair
    /// of samples about `c` both lie in lit rows.
    fn select_pairs(&self, c: Vector2<f64>, offsets: &mut Vec<Vector2<f64>>) {
        offsets.clear();
        let reach = self.extent.reach_px().ceil() as i64;
        for dy in 0..=reach {
            for dx in -reach..=reach {
                if dy == 0 && dx <= 0 {
                    continue;
                }
                let d = Vector2::new(dx as f64, dy as f64);
                if self.extent.contains(d) && self.lit_taps(c + d) && self.lit_taps(c - d) {
                    offsets.push(d);
                }
            }
        }
    }

    fn one_pass(
        &self,
        offsets: &[Vector2<f64>],
        c: Vector2<f64>,
        g: Vector2<f64>,
        scale: Option<f64>,
        residuals: &mut Vec<f64>,
    ) -> Option<Pass> {
        let SymmetryProblem {
            level,
            distort,
            background,
            ..
        } = self;
        // The distortion's Jacobian at the centre: over a lamp's extent it
        // changes too little to move the fit, only its steps.
        let (ex, ey) = (Vector2::new(0.5, 0.0), Vector2::new(0.0, 0.5));
        let jac = Matrix2::from_columns(&[distort(c + ex) - distort(c - ex), distort(c + ey) - distort(c - ey)]);
        let mut pass = Pass {
            jtj: Matrix4::zeros(),
            jtr: Vector4::zeros(),
            weighted_sq: 0.0,
            weights: 0.0,
            weighted_level_sq: 0.0,
            pairs: 0,
        };
        residuals.clear();
        for &d in offsets {
            let (pa, pb) = (distort(c + d), distort(c - d));
            let (Some((ia, ga)), Some((ib, gb))) = (level_and_gradient(level, pa), level_and_gradient(level, pb))
            else {
                continue;
            };
            let (ia, ib) = (ia - background, ib - background);
            let gd = g.dot(&d);
            let r = ia * (1.0 - gd) - ib * (1.0 + gd);
            let dc = jac.transpose() * (ga * (1.0 - gd) - gb * (1.0 + gd));
            let dg = -(ia + ib) * d;
            let row = Vector4::new(dc.x, dc.y, dg.x, dg.y);
            let w = match scale {
                Some(s) if r.abs() > HUBER_K * s => HUBER_K * s / r.abs(),
                _ => 1.0,
            };
            pass.jtj += w * row * row.transpose();
            pass.jtr += w * row * r;
            pass.weighted_sq += w * r * r;
            pass.weights += w;
            pass.weighted_level_sq += w * 0.25 * (ia + ib) * (ia + ib);
            pass.pairs += 1;
            residuals.push(r);
        }
        (pass.pairs >= MIN_PAIRS).then_some(pass)
    }
}

/// 1.4826 times the median absolute residual (the residuals' order is
/// lost); `None` for a zero or empty set.
fn robust_scale(residuals: &mut [f64]) -> Option<f64> {
    if residuals.is_empty() {
        return None;
    }
    for r in residuals.iter_mut() {
        *r = r.abs();
    }
    let mid = residuals.len() / 2;
    let (_, median, _) = residuals.select_nth_unstable_by(mid, f64::total_cmp);
    let s = 1.4826 * *median;
    (s > 0.0 && s.is_finite()).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A lattice of square chips (pitch 9 px, side 4 px, each pixel's
    /// share of them exact) inside a disk of radius 30 px at `centre`,
    /// brighter to the right, and no lens distortion.
    fn chips(centre: Vector2<f64>, x: f64, y: f64) -> f64 {
        let (pitch, half_chip) = (9.0, 2.0);
        let overlap = |p: f64, c: f64| ((p + 0.5).min(c + half_chip) - (p - 0.5).max(c - half_chip)).max(0.0);
        let mut cover = 0.0;
        for i in -3..=3 {
            for j in -3..=3 {
                let node = pitch * Vector2::new(f64::from(i), f64::from(j));
                if node.norm() <= 27.0 {
                    cover += overlap(x, centre.x + node.x) * overlap(y, centre.y + node.y);
                }
            }
        }
        200.0 * (0.05 + 0.95 * cover) * (1.0 + 0.004 * (x - centre.x))
    }

    type Level = Box<dyn Fn(i64, i64) -> Option<f64>>;
    type Distort = fn(Vector2<f64>) -> Vector2<f64>;

    fn no_distortion(p: Vector2<f64>) -> Vector2<f64> {
        p
    }

    /// The stripes: rows 3 to 14 of every 24 lit.
    fn striped(y: i64) -> bool {
        (y - 3).rem_euclid(24) < 12
    }

    /// The chips blurred by the lens, then striped by the shutter, over a
    /// background of 10.
    fn problem<R: Fn(i64) -> bool + Copy>(centre: Vector2<f64>, lit_row: R) -> SymmetryProblem<Level, Distort, R> {
        let (w, h) = (128usize, 128usize);
        let sharp: Vec<f64> = (0..w * h)
            .map(|k| chips(centre, (k % w) as f64, (k / w) as f64))
            .collect();
        // The lens's blur, a Gaussian of a pixel, along rows then columns.
        let kernel: Vec<f64> = (-3i32..=3).map(|i| (-0.5 * f64::from(i * i)).exp()).collect();
        let norm: f64 = kernel.iter().sum();
        let blur = |src: &[f64], step: usize| -> Vec<f64> {
            (0..w * h)
                .map(|k| {
                    let (x, y) = (k % w, k / w);
                    let mut acc = 0.0;
                    for (i, kv) in kernel.iter().enumerate() {
                        let o = i as i64 - 3;
                        let (xx, yy) = if step == 1 {
                            (x as i64 + o, y as i64)
                        } else {
                            (x as i64, y as i64 + o)
                        };
                        let (xx, yy) = (xx.clamp(0, w as i64 - 1) as usize, yy.clamp(0, h as i64 - 1) as usize);
                        acc += kv * src[yy * w + xx];
                    }
                    acc / norm
                })
                .collect()
        };
        let blurred = blur(&blur(&sharp, 1), w);
        let pixels: Vec<f64> = blurred
            .iter()
            .enumerate()
            .map(|(k, v)| 10.0 + if lit_row((k / w) as i64) { *v } else { 0.0 })
            .collect();
        SymmetryProblem {
            level: Box::new(move |x: i64, y: i64| {
                ((0..w as i64).contains(&x) && (0..h as i64).contains(&y)).then(|| pixels[y as usize * w + x as usize])
            }),
            distort: no_distortion,
            lit_row,
            extent: Extent::Disk { radius_px: 32.0 },
            background: 10.0,
        }
    }

    #[test]
    fn a_chip_lattice_s_centre_is_found_from_an_outline_a_pixel_off() {
        // About row 56.4, the lit rows 52 to 62 mirror rows 50.8 to 60.8.
        let truth = Vector2::new(64.3, 56.4);
        let p = problem(truth, striped);
        let found =
            symmetric_centre(&p, truth + Vector2::new(0.9, -0.7), &mut SymmetryBuffers::default()).expect("converges");
        let err = (found.centre - truth).norm();
        assert!(err < 0.03, "centre {:?} off by {err:.4} px", found.centre);
        assert!(found.sigma_px > 0.0 && found.sigma_px < 0.1, "sigma {}", found.sigma_px);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        /// Wherever the lamp lies against the pixels and the stripes, and
        /// from an outline up to 1.5 px off, the centre found is the one
        /// found from the lamp's own centre, and the lamp's to within the
        /// interpolation's bias, or there is none. Interpolating between
        /// pixels moves the centre with its phase against the pixel grid
        /// (at most 0.030 px over 3,000 draws; the pipeline floors the
        /// sigma at 0.02 px). The start moves it only where it changes
        /// which rows' pairs the fit ends with (at most 0.008 px over
        /// those draws, 0.004 px at the 99th percentile).
        #[test]
        fn a_centre_found_is_the_lamp_s(
            cx in 60.0f64..68.0,
            cy in 56.0f64..72.0,
            ex in -1.5f64..1.5,
            ey in -1.5f64..1.5,
        ) {
            let truth = Vector2::new(cx, cy);
            let p = problem(truth, striped);
            let start = truth + Vector2::new(ex, ey);
            let got = symmetric_centre(&p, start, &mut SymmetryBuffers::default());
            if let Some(found) = got {
                let err = (found.centre - truth).norm();
                proptest::prop_assert!(err < 0.04, "centre {:?} off by {err:.4} px", found.centre);
                if let Some(own) = symmetric_centre(&p, truth, &mut SymmetryBuffers::default()) {
                    let moved = (found.centre - own.centre).norm();
                    proptest::prop_assert!(moved < 0.01, "centre {:?} moved {moved:.4} px by the start", found.centre);
                }
            }
        }
    }

    #[test]
    fn a_centre_whose_mirror_rows_are_dark_is_not_guessed() {
        // About row 50.4, the lit rows' mirrors (their interpolation's
        // rows too) are dark.
        let truth = Vector2::new(64.3, 50.4);
        let p = problem(truth, striped);
        assert!(symmetric_centre(&p, truth + Vector2::new(0.5, 0.5), &mut SymmetryBuffers::default()).is_none());
    }

    #[test]
    fn without_lit_rows_there_is_no_centre() {
        let truth = Vector2::new(64.0, 64.0);
        let p = problem(truth, |_| false);
        assert!(symmetric_centre(&p, truth, &mut SymmetryBuffers::default()).is_none());
    }
}
