//! LED-ROI tracking between frames (the seed's §IV-B): CamShift over each
//! lamp's window, steered by a Kalman filter whose measurement noise
//! follows the Bhattacharyya coefficient between the window's intensity
//! histogram and the lamp's.
//!
//! Conventions: pixels as in the crate (distorted, as in the frame), time
//! in seconds, velocities in pixels per second.
//!
//! A [`RoiTrack`] is started from a detected [`LampRegion`]: its target
//! model is the intensity histogram of the lamp's disk against that of the
//! ring around it. Per frame, [`RoiTrack::predict`] moves the window by the
//! filter's velocity, [`RoiTrack::camshift`] runs the mean shift of the
//! back-projected window on a sparse grid of pixels (about 24 samples
//! across the lamp, whatever its size: the search costs the same for near
//! and far lamps) and weighs the result by its Bhattacharyya coefficient,
//! and [`RoiTrack::correct`] takes the lamp's outline centre from the
//! full-resolution analysis of that window ([`crate::Detector::analyze_window`]).
//! Only the pixels of the windows are read.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use vlp_core::Image;

use crate::detect::{LampRegion, Sample};

/// Settings of the ROI tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoiConfig {
    /// Intensity histogram bins of the target model.
    pub bins: usize,
    /// Mean-shift iterations per frame at most.
    pub max_iterations: u32,
    /// Mean shift stops when it moves the window less than this, pixels.
    pub convergence_px: f64,
    /// Standard deviation of the CamShift centroid when the window matches
    /// the target exactly (Bhattacharyya coefficient 1), pixels.
    pub camshift_sigma_px: f64,
    /// Growth of that deviation as the match worsens: sigma =
    /// `camshift_sigma_px * exp(bhattacharyya_gain * (1 - rho))`.
    pub bhattacharyya_gain: f64,
    /// A window whose coefficient falls below this has lost its lamp.
    pub min_bhattacharyya: f64,
    /// White-acceleration noise of the image motion, pixels / s^2.
    pub accel_sigma_px_s2: f64,
}

impl Default for RoiConfig {
    fn default() -> Self {
        Self {
            bins: 12,
            max_iterations: 6,
            convergence_px: 0.5,
            camshift_sigma_px: 1.5,
            bhattacharyya_gain: 10.0,
            min_bhattacharyya: 0.6,
            // A robot braking at 1 m/s^2 under lamps 2.5 m up, seen at a
            // focal length of 1100 px, is 440 px/s^2; turning adds more at
            // the frame's edge.
            accel_sigma_px_s2: 3000.0,
        }
    }
}

impl RoiConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), RoiError> {
        let bad = |field: &'static str, value: f64| Err(RoiError::Config { field, value });
        if !(2..=256).contains(&self.bins) {
            return bad("bins", self.bins as f64);
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", 0.0);
        }
        for (field, v) in [
            ("convergence_px", self.convergence_px),
            ("camshift_sigma_px", self.camshift_sigma_px),
            ("accel_sigma_px_s2", self.accel_sigma_px_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v);
            }
        }
        if !(self.bhattacharyya_gain.is_finite() && self.bhattacharyya_gain >= 0.0) {
            return bad("bhattacharyya_gain", self.bhattacharyya_gain);
        }
        if !(0.0..1.0).contains(&self.min_bhattacharyya) {
            return bad("min_bhattacharyya", self.min_bhattacharyya);
        }
        Ok(())
    }
}

/// A tracking error.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RoiError {
    /// A setting is out of range.
    #[error("ROI tracker setting `{field}` = {value} is out of range")]
    Config {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The region cannot start a track.
    #[error("cannot track the region at ({u:.1}, {v:.1}): {why}")]
    Start {
        /// Column.
        u: f64,
        /// Row.
        v: f64,
        /// Why.
        why: &'static str,
    },
}

/// What one CamShift search found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CamShiftResult {
    /// Centroid of the back-projection, pixels.
    pub centre_px: Vector2<f64>,
    /// Lamp radius implied by the back-projection's mass, pixels.
    pub radius_px: f64,
    /// Bhattacharyya coefficient between the window's histogram and the
    /// target's (1: the same distribution).
    pub bhattacharyya: f64,
    /// Standard deviation given to the centroid as a measurement, pixels.
    pub sigma_px: f64,
    /// Mean-shift iterations run.
    pub iterations: u32,
}

/// One lamp's window, followed from frame to frame.
#[derive(Debug, Clone)]
pub struct RoiTrack {
    cfg: RoiConfig,
    /// State (u, v, du/dt, dv/dt) and its covariance.
    x: Vector4<f64>,
    p: Matrix4<f64>,
    t: f64,
    radius_px: f64,
    /// Scratch for the histogram's scale.
    samples: Vec<f32>,
    /// Back-projection per integer level.
    lut: Vec<f32>,
    /// The histogram vote ([`vote`]) per integer level.
    votes: Vec<(usize, usize, f32)>,
    /// Target histogram of the lamp's disk (normalised).
    target: Vec<f64>,
    /// Back-projection weight per bin: the part of the disk's histogram the
    /// surrounding ring does not explain.
    weight: Vec<f32>,
    /// Mean back-projection weight over the disk (to turn mass into area).
    fill: f64,
    hist: Vec<f64>,
}

/// A sample's place in the histogram: the two bins it votes for and the
/// upper one's share (linear voting, so that a level drifting across a bin
/// edge moves the histogram smoothly instead of jumping a whole bin).
fn vote(v: f32, top: f32, bins: usize) -> (usize, usize, f32) {
    let x = ((v / top) * bins as f32 - 0.5).clamp(0.0, (bins - 1) as f32);
    let lo = x as usize;
    let hi = (lo + 1).min(bins - 1);
    (lo, hi, x - lo as f32)
}

/// Adds a sample's linear vote to `hist`.
fn add_vote(hist: &mut [f64], v: f32, top: f32) {
    add_vote_at(hist, vote(v, top, hist.len()));
}

/// Adds a vote ([`vote`]) to `hist`.
fn add_vote_at(hist: &mut [f64], (lo, hi, t): (usize, usize, f32)) {
    hist[lo] += f64::from(1.0 - t);
    hist[hi] += f64::from(t);
}

/// A per-bin table read at a sample's level, with the same linear voting.
fn read_votes(table: &[f32], v: f32, top: f32) -> f32 {
    read_vote(table, vote(v, top, table.len()))
}

/// A per-bin table read at a vote ([`vote`]).
fn read_vote(table: &[f32], (lo, hi, t): (usize, usize, f32)) -> f32 {
    table[lo] * (1.0 - t) + table[hi] * t
}

/// The pixel indices from `c - a` to `c + a` that lie in `0..n`.
fn span(c: f64, a: f64, n: i64) -> std::ops::RangeInclusive<i64> {
    ((c - a).floor() as i64).max(0)..=((c + a).ceil() as i64).min(n - 1)
}

/// The level the histogram is scaled to, so that the lamp's lit stripes
/// fall in the same bins whatever its brightness in this frame (it changes
/// with the viewing angle and the exposure of the stripes' edge rows): in
/// the sampled box around `c` (half side `a`), the sample that a quarter of
/// a disk of radius `r`'s samples exceed by half (a lamp is lit over at
/// least that much of its disk, and a few radiation hits or hot pixels do
/// not set the scale).
fn scale_level<T: Sample>(img: &Image<T>, c: Vector2<f64>, a: f64, r: f64, step: usize, buf: &mut Vec<f32>) -> f32 {
    let lit = 0.25 * std::f64::consts::PI * (r / step as f64).powi(2);
    let above_of = |n: usize| ((0.5 * lit) as usize).clamp(1, n);
    if T::MAX <= 255.0 {
        // 8-bit samples: counted straight into a histogram, not selected;
        // rows in turn into two partial counts, so that a run of one level
        // does not make each increment wait on the last.
        let mut parts = [[0u32; 256]; 2];
        let mut n = 0;
        for (k, (_, row)) in sampled_rows(img, c, a, step).enumerate() {
            let part = &mut parts[k & 1];
            for v in row.iter().step_by(step) {
                part[(v.raw() as usize).min(255)] += 1;
                n += 1;
            }
        }
        let counts: [u32; 256] = std::array::from_fn(|k| parts[0][k] + parts[1][k]);
        if n == 0 {
            return 0.0;
        }
        let above = above_of(n);
        let mut seen = 0;
        for (level, &c) in counts.iter().enumerate().rev() {
            seen += c as usize;
            if seen >= above {
                return level as f32;
            }
        }
        return 0.0;
    }
    buf.clear();
    for (_, row) in sampled_rows(img, c, a, step) {
        buf.extend(row.iter().step_by(step).map(|v| v.value()));
    }
    if buf.is_empty() {
        return 0.0;
    }
    let k = buf.len() - above_of(buf.len());
    *buf.select_nth_unstable_by(k, f32::total_cmp).1
}

/// The rows of the box of half side `a` around `c` that a grid of stride
/// `step` samples, each with its row index and the box's part of the row
/// (whose first sample is the grid's first column): empty for a box
/// outside the frame.
fn sampled_rows<T: Sample>(img: &Image<T>, c: Vector2<f64>, a: f64, step: usize) -> impl Iterator<Item = (i64, &[T])> {
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    let (xs, ys) = (span(c.x, a, w), span(c.y, a, h));
    let cols = if xs.is_empty() {
        0..0
    } else {
        *xs.start() as usize..*xs.end() as usize + 1
    };
    let data = img.as_slice();
    ys.step_by(step).filter_map(move |y| {
        let row = data.get(y as usize * w as usize..)?;
        Some((y, row.get(cols.clone()).filter(|r| !r.is_empty())?))
    })
}

/// Pixel stride for a lamp of radius `r`: about 16 samples across it.
fn stride_for(r: f64) -> usize {
    ((2.0 * r / 16.0).floor() as usize).max(1)
}

impl RoiTrack {
    /// Starts a track on a detected lamp in `img` at time `t_s`.
    pub fn new<T: Sample>(cfg: RoiConfig, img: &Image<T>, region: &LampRegion, t_s: f64) -> Result<Self, RoiError> {
        cfg.validate()?;
        let c = region.centre_px;
        let r = region.radius_px;
        let start_err = |why| RoiError::Start { u: c.x, v: c.y, why };
        if !(r.is_finite() && r >= 1.0 && c.x.is_finite() && c.y.is_finite()) {
            return Err(start_err("no finite centre and radius"));
        }
        // The histogram's range: up to the lamp's lit level (a 16-bit frame
        // may hold a 10- or 12-bit sensor's values).
        let (w, h) = (i64::from(img.width()), i64::from(img.height()));
        let data = img.as_slice();
        let ring = 1.8 * r + 4.0;
        let step = stride_for(r);
        let mut samples = Vec::new();
        let top = scale_level(img, c, 1.2 * r + 2.0, r, step, &mut samples);
        if top <= 0.0 {
            return Err(start_err("its window is black"));
        }
        let bins = cfg.bins;
        let mut disk = vec![0.0; bins];
        let mut around = vec![0.0; bins];
        for y in span(c.y, ring, h).step_by(step) {
            for x in span(c.x, ring, w).step_by(step) {
                let n = (Vector2::new(x as f64, y as f64) - c).norm();
                let hist = if n <= r * 0.9 {
                    &mut disk
                } else if n >= 1.3 * r && n <= ring {
                    &mut around
                } else {
                    continue;
                };
                add_vote(hist, data[(y * w + x) as usize].value(), top);
            }
        }
        let (nd, na) = (disk.iter().sum::<f64>(), around.iter().sum::<f64>());
        if nd < 4.0 {
            return Err(start_err("too few pixels on its disk"));
        }
        for v in &mut disk {
            *v /= nd;
        }
        if na > 0.0 {
            for v in &mut around {
                *v /= na;
            }
        }
        let weight: Vec<f32> = disk
            .iter()
            .zip(&around)
            .map(|(&q, &b)| {
                if q > 0.0 {
                    (1.0 - b / q).clamp(0.0, 1.0) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let fill = disk.iter().zip(&weight).map(|(&q, &w)| q * f64::from(w)).sum::<f64>();
        if fill <= 0.05 {
            return Err(start_err("its disk looks like its surround"));
        }
        let sigma = region.centre_sigma_px.max(0.05);
        let mut p = Matrix4::zeros();
        p[(0, 0)] = sigma * sigma;
        p[(1, 1)] = sigma * sigma;
        // Unknown image velocity: up to a few hundred pixels per second.
        p[(2, 2)] = 300.0f64.powi(2);
        p[(3, 3)] = 300.0f64.powi(2);
        Ok(Self {
            cfg,
            x: Vector4::new(c.x, c.y, 0.0, 0.0),
            p,
            t: t_s,
            radius_px: r,
            samples,
            lut: Vec::new(),
            votes: Vec::new(),
            target: disk,
            weight,
            fill,
            hist: vec![0.0; bins],
        })
    }

    /// The filter's centre, pixels.
    pub fn centre_px(&self) -> Vector2<f64> {
        Vector2::new(self.x[0], self.x[1])
    }

    /// The filter's image velocity, pixels / s.
    pub fn velocity_px_s(&self) -> Vector2<f64> {
        Vector2::new(self.x[2], self.x[3])
    }

    /// Standard deviation of the centre (the larger axis), pixels.
    pub fn centre_sigma_px(&self) -> f64 {
        let m = Matrix2::new(self.p[(0, 0)], self.p[(0, 1)], self.p[(1, 0)], self.p[(1, 1)]);
        m.symmetric_eigenvalues().max().max(0.0).sqrt()
    }

    /// The lamp's radius, pixels.
    pub fn radius_px(&self) -> f64 {
        self.radius_px
    }

    /// The time of the filter's state, seconds.
    pub fn time_s(&self) -> f64 {
        self.t
    }

    /// Moves the state to `t_s` (constant velocity, white acceleration);
    /// a time before the state's is ignored.
    pub fn predict(&mut self, t_s: f64) {
        let dt = t_s - self.t;
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let mut f = Matrix4::identity();
        f[(0, 2)] = dt;
        f[(1, 3)] = dt;
        let q = self.cfg.accel_sigma_px_s2.powi(2);
        let (q11, q12, q22) = (q * dt.powi(4) / 4.0, q * dt.powi(3) / 2.0, q * dt * dt);
        let mut qm = Matrix4::zeros();
        for (i, j) in [(0, 2), (1, 3)] {
            qm[(i, i)] = q11;
            qm[(i, j)] = q12;
            qm[(j, i)] = q12;
            qm[(j, j)] = q22;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + qm;
        self.t = t_s;
    }

    /// Updates the state with a measured centre of standard deviation
    /// `sigma_px`.
    fn update(&mut self, z: Vector2<f64>, sigma_px: f64) {
        let r = sigma_px * sigma_px;
        let s = Matrix2::new(self.p[(0, 0)] + r, self.p[(0, 1)], self.p[(1, 0)], self.p[(1, 1)] + r);
        let Some(s_inv) = s.try_inverse() else { return };
        // K = P H^T S^-1 with H = [I 0].
        let pht = self.p.fixed_view::<4, 2>(0, 0).into_owned();
        let k = pht * s_inv;
        let innovation = z - Vector2::new(self.x[0], self.x[1]);
        self.x += k * innovation;
        let kh = {
            let mut m = Matrix4::zeros();
            m.fixed_view_mut::<4, 2>(0, 0).copy_from(&k);
            m
        };
        self.p = (Matrix4::identity() - kh) * self.p;
        self.p = 0.5 * (self.p + self.p.transpose());
    }

    /// The half side of the window searched this frame: the lamp, and three
    /// sigmas of the prediction around it.
    pub fn search_half_px(&self) -> f64 {
        1.2 * self.radius_px + 3.0 * self.centre_sigma_px() + 2.0
    }

    /// CamShift from the predicted centre: mean shift of the target's
    /// back-projection over the window, the lamp's size from the
    /// back-projection's mass, and the Bhattacharyya coefficient of the
    /// final window. The filter is updated with the centroid (its noise
    /// from the coefficient) unless the coefficient says the lamp is lost,
    /// in which case `None` is returned and the state is kept.
    pub fn camshift<T: Sample>(&mut self, img: &Image<T>) -> Option<CamShiftResult> {
        let (w, h) = (i64::from(img.width()), i64::from(img.height()));
        let data = img.as_slice();
        let step = stride_for(self.radius_px);
        let half = self.search_half_px();
        let top = scale_level(img, self.centre_px(), half, self.radius_px, step, &mut self.samples);
        if top <= 0.0 {
            return None;
        }
        // The back-projection of every level up to the scale's ceiling, as
        // a table for integer samples below 4096 (8- to 12-bit sensors).
        let lut_len = if T::MAX <= 4095.0 { T::MAX as usize + 1 } else { 0 };
        let bins = self.weight.len();
        self.votes.clear();
        self.votes.extend((0..lut_len).map(|v| vote(v as f32, top, bins)));
        self.lut.clear();
        self.lut
            .extend(self.votes.iter().map(|&vote| read_vote(&self.weight, vote)));
        let (lut, table) = (&self.lut, &self.weight);
        let weight = |v: T| match lut.get(v.raw() as usize) {
            Some(&w) => w,
            None => read_votes(table, v.value(), top),
        };
        let mut c = self.centre_px();
        let mut iterations = 0;
        let mut mass = 0.0;
        // The search box stays its size; the shifts move it.
        let mut a = half;
        for _ in 0..self.cfg.max_iterations {
            iterations += 1;
            let (xs, ys) = (span(c.x, a, w), span(c.y, a, h));
            if xs.is_empty() || ys.is_empty() {
                return None;
            }
            let x0 = *xs.start();
            let (mut m00, mut m10, mut m01) = (0.0f64, 0.0f64, 0.0f64);
            for (y, row) in sampled_rows(img, c, a, step) {
                let (mut s, mut sx) = (0.0f32, 0.0f32);
                for (x, &v) in (x0..).step_by(step).zip(row.iter().step_by(step)) {
                    let wt = weight(v);
                    s += wt;
                    sx += wt * x as f32;
                }
                m00 += f64::from(s);
                m10 += f64::from(sx);
                m01 += f64::from(s) * y as f64;
            }
            if m00 <= 0.0 {
                return None;
            }
            mass = m00 * (step * step) as f64;
            let next = Vector2::new(m10 / m00, m01 / m00);
            let moved = (next - c).norm();
            c = next;
            // After the first shift the lamp is centred: the box shrinks to
            // the lamp and its margin, as CamShift adapts its window.
            a = (1.2 * self.radius_px + 2.0).min(half);
            if moved < self.cfg.convergence_px {
                break;
            }
        }
        // The disk's area from the back-projection's mass.
        let radius = (mass / (std::f64::consts::PI * self.fill)).sqrt();
        // Bhattacharyya coefficient over the disk at the centroid.
        let mut hist = std::mem::take(&mut self.hist);
        hist.iter_mut().for_each(|v| *v = 0.0);
        let r = self.radius_px * 0.9;
        let mut n = 0.0;
        for y in span(c.y, r, h).step_by(step) {
            for x in span(c.x, r, w).step_by(step) {
                let d = Vector2::new(x as f64, y as f64) - c;
                if d.norm_squared() <= r * r {
                    let v = data[(y * w + x) as usize];
                    match self.votes.get(v.raw() as usize) {
                        Some(&vote) => add_vote_at(&mut hist, vote),
                        None => add_vote(&mut hist, v.value(), top),
                    }
                    n += 1.0;
                }
            }
        }
        let rho: f64 = hist.iter().zip(&self.target).map(|(&p, &q)| (p / n * q).sqrt()).sum();
        self.hist = hist;
        if n == 0.0 {
            return None;
        }
        let rho = rho.clamp(0.0, 1.0);
        if rho < self.cfg.min_bhattacharyya {
            return None;
        }
        let sigma = self.cfg.camshift_sigma_px * (self.cfg.bhattacharyya_gain * (1.0 - rho)).exp();
        self.update(c, sigma);
        Some(CamShiftResult {
            centre_px: c,
            radius_px: radius,
            bhattacharyya: rho,
            sigma_px: sigma,
            iterations,
        })
    }

    /// The pixel box `[u0, v0, u1, v1]` to analyse at full resolution: the
    /// lamp around the filter's centre, inside the frame.
    pub fn window(&self, width: u32, height: u32) -> [u32; 4] {
        let c = self.centre_px();
        let a = 1.15 * self.radius_px + 2.0 + 2.0 * self.centre_sigma_px().min(self.radius_px);
        let clamp = |v: f64, hi: u32| v.clamp(0.0, f64::from(hi.saturating_sub(1))) as u32;
        [
            clamp((c.x - a).floor(), width),
            clamp((c.y - a).floor(), height),
            clamp((c.x + a).ceil(), width),
            clamp((c.y + a).ceil(), height),
        ]
    }

    /// Carries another track's image velocity (and its uncertainty) over:
    /// a lamp found again by a full detection keeps its motion.
    pub fn set_velocity_from(&mut self, other: &RoiTrack) {
        self.x[2] = other.x[2];
        self.x[3] = other.x[3];
        for i in 2..4 {
            for j in 2..4 {
                self.p[(i, j)] = other.p[(i, j)];
            }
        }
    }

    /// Takes the lamp's outline from the full-resolution analysis: the
    /// filter is updated with its centre and the radius follows it (a
    /// clipped lamp's only upwards).
    pub fn correct(&mut self, region: &LampRegion) {
        self.update(region.centre_px, region.centre_sigma_px.max(0.05));
        // A lamp cut by the frame's border shows an arc that can fit a
        // smaller circle: its radius never shrinks the window (which would
        // cut the lamp further in the next frame).
        if !region.clipped || region.radius_px > self.radius_px {
            self.radius_px = region.radius_px;
        }
    }

    /// Mahalanobis distance of a centre from the filter's prediction.
    pub fn distance(&self, centre_px: Vector2<f64>, sigma_px: f64) -> f64 {
        let s = Matrix2::new(
            self.p[(0, 0)] + sigma_px * sigma_px,
            self.p[(0, 1)],
            self.p[(1, 0)],
            self.p[(1, 1)] + sigma_px * sigma_px,
        );
        let d = centre_px - self.centre_px();
        s.try_inverse()
            .map_or(f64::INFINITY, |inv| (d.transpose() * inv * d)[0].max(0.0).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The 8-bit scale is counted and the 16-bit one selected: the same
        /// samples give the same level either way, for boxes inside the
        /// frame, across its border and outside it, at any stride.
        #[test]
        fn the_counted_scale_is_the_selected_one(
            seed in 0u32..1000,
            cx in -30.0f64..100.0,
            cy in -30.0f64..80.0,
            a in 0.5f64..40.0,
            r in 1.0f64..30.0,
            step in 1usize..6,
            levels in 1u32..256,
        ) {
            let (w, h) = (90u32, 70u32);
            let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
            let bytes: Vec<u8> = (0..w * h)
                .map(|_| {
                    s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    ((s >> 16) % levels) as u8
                })
                .collect();
            let wide: Vec<u16> = bytes.iter().map(|&v| u16::from(v)).collect();
            let (narrow, wide) = (Image::from_vec(w, h, bytes).unwrap(), Image::from_vec(w, h, wide).unwrap());
            let c = Vector2::new(cx, cy);
            let mut buf = Vec::new();
            let counted = scale_level(&narrow, c, a, r, step, &mut buf);
            let selected = scale_level(&wide, c, a, r, step, &mut buf);
            proptest::prop_assert_eq!(counted.to_bits(), selected.to_bits());
        }
    }

    #[test]
    fn the_sampled_rows_are_the_box_inside_the_frame() {
        let img = Image::from_vec(5, 4, (0u8..20).collect()).unwrap();
        let rows: Vec<(i64, Vec<u8>)> = sampled_rows(&img, Vector2::new(3.6, 1.0), 1.2, 2)
            .map(|(y, r)| (y, r.to_vec()))
            .collect();
        // Columns 2 to 4 (5 is outside), rows 0 and 2 of 0 to 3 (step 2).
        assert_eq!(rows, vec![(0, vec![2, 3, 4]), (2, vec![12, 13, 14])]);
        assert_eq!(sampled_rows(&img, Vector2::new(-9.0, 1.0), 2.0, 1).count(), 0);
    }
}
