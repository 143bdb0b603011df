//! LED-ROI extraction: from a frame to lamp regions with sub-pixel centres
//! and stripe features.
//!
//! 1. A coarse grid of block means (one pass over the frame) and its
//!    background level and noise (median and MAD). A frame whose brightest
//!    block barely rises above its background has nothing in it.
//! 2. Blocks significantly above the background, as connected components;
//!    components that are one lamp's stripes (overlapping columns, a
//!    vertical gap no longer than the longest dark stripe the map's tones
//!    make) are merged into one candidate.
//! 3. Per candidate, at full resolution: an Otsu threshold over the
//!    candidate's own window separates the lamp from its halo and the
//!    background; each lit row gives the lamp's left and right edges to a
//!    fraction of a pixel by the area of the edge profile (exact for a
//!    straight edge under box pixels, independent of where the edge falls
//!    in the pixel); the edge points are undistorted and fitted with a
//!    circle, whose centre is the image of the lamp's centre. Dark stripes
//!    give no edges and so cannot pull the centre, unlike a centroid.
//! 4. The rows inside the outline give a row profile; the fitted on-off
//!    waveform gives period, duty and the rest ([`crate::stripes`]).
//!
//! What is not a lamp is rejected with a reason: too small (hot pixels,
//! radiation specks), no circular outline (streaks, glints), no stripe
//! pattern (steady lights, reflections of daylight).

use nalgebra::Vector2;
use vlp_core::{CameraInfo, Image, LampMap};
use vlp_geom::CameraModel;

use crate::circle::{CircleFit, fit_robust};
use crate::otsu::otsu;
use crate::rectangle::{RectangleFit, fit_rectangle};
use crate::stripes::{
    RowProfile, StripeConfig, StripeError, StripeFeatures, StripeHint, fit_stripes, fit_stripes_near,
};

/// A sample type of a frame.
pub trait Sample: Copy + Default + Send + Sync + 'static {
    /// The largest value (the sensor's ceiling when saturated).
    const MAX: f64;
    /// The sample as a float.
    fn value(self) -> f32;
    /// The sample as an integer.
    fn raw(self) -> u32;
    /// The samples as bytes, for 8-bit samples (the vector paths).
    fn as_bytes(samples: &[Self]) -> Option<&[u8]> {
        let _ = samples;
        None
    }
}

impl Sample for u8 {
    const MAX: f64 = 255.0;
    fn value(self) -> f32 {
        f32::from(self)
    }
    fn raw(self) -> u32 {
        u32::from(self)
    }
    fn as_bytes(samples: &[Self]) -> Option<&[u8]> {
        Some(samples)
    }
}

impl Sample for u16 {
    const MAX: f64 = 65535.0;
    fn value(self) -> f32 {
        f32::from(self)
    }
    fn raw(self) -> u32 {
        u32::from(self)
    }
}

/// Settings of the detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectorConfig {
    /// Side of a coarse block, pixels.
    pub block_px: u32,
    /// A block is a candidate above background + this many noise sigmas...
    pub noise_sigmas: f64,
    /// ...and above background + this fraction of (brightest - background).
    pub relative_gate: f64,
    /// A frame whose brightest block is less than this fraction of full
    /// scale above the background has no lamp in it.
    pub min_signal_fraction: f64,
    /// Longest dark stripe to bridge when merging a lamp's stripes, rows.
    pub max_dark_run_rows: f64,
    /// Smallest lamp diameter accepted, pixels.
    pub min_diameter_px: f64,
    /// Largest lamp diameter accepted, pixels.
    pub max_diameter_px: f64,
    /// Most candidates analysed in one frame (a frame with more bright
    /// blobs larger than a speck than this is too damaged to trust).
    pub max_candidates: usize,
    /// Row exposure, in rows (`exposure_time / line_time`).
    pub exposure_rows: f64,
    /// Shortest stripe period searched, rows.
    pub min_period_rows: f64,
    /// Longest stripe period searched, rows.
    pub max_period_rows: f64,
    /// Keep a region with a lamp's outline whose rows fit no tone (the map
    /// has coded lamps, whose frames are not one period repeated): its
    /// features then say the period was not measured.
    pub keep_unstriped: bool,
    /// Fit rectangles as well as circles to the outlines (the map has
    /// panels or linear fixtures); the better fit is the region's outline.
    pub rectangles: bool,
}

impl DetectorConfig {
    /// Settings from the physics of a camera and (optionally) a map: the
    /// stripe periods its tones can make and the longest dark stripe.
    pub fn for_camera(camera: &CameraInfo, map: Option<&LampMap>) -> Self {
        let lt = camera.line_time_s;
        // The contract's band: 500 Hz up to 1 / (4 line_time).
        let (mut min_period, mut max_period, mut dark) = (3.0_f64, 1.0 / (500.0 * lt), 0.85 / (500.0 * lt));
        let mut keep_unstriped = false;
        let rectangles = map.is_some_and(|m| m.lamps().iter().any(|l| l.shape != vlp_core::LampShape::Disk));
        if let Some(map) = map {
            let tones: Vec<(f64, f64)> = map.lamps().iter().filter_map(|l| l.tone_params()).collect();
            if !tones.is_empty() {
                let periods = tones.iter().map(|(f, _)| 1.0 / (f * lt));
                min_period = periods.clone().fold(f64::INFINITY, f64::min) * 0.7;
                max_period = periods.fold(0.0, f64::max) * 1.4;
                dark = tones.iter().map(|(f, d)| (1.0 - d) / (f * lt)).fold(0.0, f64::max);
            }
            // A coded frame is dark for at most two chips running.
            for (rate, _) in map.lamps().iter().filter_map(|l| l.code_params()) {
                keep_unstriped = true;
                dark = dark.max(2.0 / (rate * lt));
            }
        }
        let side = f64::from(camera.width.min(camera.height));
        Self {
            block_px: 4,
            noise_sigmas: 8.0,
            relative_gate: 0.08,
            min_signal_fraction: 0.015,
            max_dark_run_rows: dark * 1.25 + 2.0,
            min_diameter_px: 8.0,
            max_diameter_px: side * 0.5,
            max_candidates: 400,
            exposure_rows: camera.exposure_time_s / lt,
            min_period_rows: min_period.max(2.5),
            max_period_rows: max_period,
            keep_unstriped,
            rectangles,
        }
    }

    fn validate(&self) -> Result<(), DetectError> {
        let bad = |field: &'static str, value: f64| DetectError::Config { field, value };
        if !(1..=64).contains(&self.block_px) {
            return Err(bad("block_px", f64::from(self.block_px)));
        }
        for (field, v) in [
            ("noise_sigmas", self.noise_sigmas),
            ("relative_gate", self.relative_gate),
            ("min_signal_fraction", self.min_signal_fraction),
            ("max_dark_run_rows", self.max_dark_run_rows),
            ("exposure_rows", self.exposure_rows),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(field, v));
            }
        }
        if !(self.min_diameter_px >= 2.0 && self.max_diameter_px > self.min_diameter_px) {
            return Err(bad("min_diameter_px", self.min_diameter_px));
        }
        if !(self.min_period_rows >= 2.0 && self.max_period_rows > self.min_period_rows) {
            return Err(bad("min_period_rows", self.min_period_rows));
        }
        Ok(())
    }
}

/// A lamp found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LampRegion {
    /// Centre of the lamp, distorted pixels (as in the frame).
    pub centre_px: Vector2<f64>,
    /// Centre, undistorted normalized coordinates (the viewing ray).
    pub ray: Vector2<f64>,
    /// Standard deviation of the centre, pixels.
    pub centre_sigma_px: f64,
    /// Radius of the outline, undistorted pixels (for a rectangle, that of
    /// the disk of the same area).
    pub radius_px: f64,
    /// The outline's shape.
    pub outline: Outline,
    /// RMS distance of the edge points from the fitted outline, pixels.
    pub outline_rms_px: f64,
    /// Edge points used in the outline fit.
    pub edge_points: usize,
    /// Bounding box `[u0, v0, u1, v1]` (inclusive) of the candidate.
    pub bbox: [u32; 4],
    /// The lamp is cut by the frame's border.
    pub clipped: bool,
    /// The lamp's waveform.
    pub stripes: StripeFeatures,
    /// The row profile the waveform was read from.
    pub profile: RowProfile,
    /// The stripe model's settings for this region (exposure, ceiling).
    pub stripe_config: StripeConfig,
}

impl LampRegion {
    /// Whether a point (distorted pixels) lies within the outline (taken
    /// about the centre at the outline's own scale: exact for a lamp away
    /// from the corners of a strongly distorted lens, and near enough there).
    pub fn covers(&self, point_px: Vector2<f64>) -> bool {
        let d = point_px - self.centre_px;
        match self.outline {
            Outline::Circle => d.norm() <= self.radius_px,
            Outline::Rectangle { half_px, angle_rad } => {
                let (s, c) = angle_rad.sin_cos();
                (d.x * c + d.y * s).abs() <= half_px[0] && (-d.x * s + d.y * c).abs() <= half_px[1]
            }
        }
    }

    /// How far the outline reaches from the centre, undistorted pixels: the
    /// radius of a circle, the half diagonal of a rectangle.
    pub fn extent_px(&self) -> f64 {
        match self.outline {
            Outline::Circle => self.radius_px,
            Outline::Rectangle { half_px, .. } => half_px[0].hypot(half_px[1]),
        }
    }
}

/// The shape of a region's outline, in the undistorted image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outline {
    /// A circle of the region's radius.
    Circle,
    /// A rectangle (a panel or a linear fixture).
    Rectangle {
        /// Half its length and half its width, pixels.
        half_px: [f64; 2],
        /// Its length axis from the image's +u towards +v, radians in
        /// (-pi/2, pi/2].
        angle_rad: f64,
    },
}

/// An outline fitted to a candidate's edge points.
#[derive(Debug, Clone, Copy)]
enum Fitted {
    Circle(CircleFit),
    Rectangle(RectangleFit),
}

impl Fitted {
    fn centre(&self) -> Vector2<f64> {
        match self {
            Fitted::Circle(c) => c.centre,
            Fitted::Rectangle(r) => r.centre,
        }
    }

    fn radius(&self) -> f64 {
        match self {
            Fitted::Circle(c) => c.radius,
            Fitted::Rectangle(r) => r.equal_area_radius(),
        }
    }

    /// `count` points on the outline, undistorted pixels.
    fn perimeter(&self, count: usize) -> Vec<Vector2<f64>> {
        match self {
            Fitted::Circle(c) => (0..count)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / count as f64;
                    c.centre + c.radius * Vector2::new(a.cos(), a.sin())
                })
                .collect(),
            Fitted::Rectangle(r) => {
                let corners = r.corners();
                let per_side = count.div_ceil(4);
                (0..4)
                    .flat_map(|k| {
                        let (p, q) = (corners[k], corners[(k + 1) % 4]);
                        (0..per_side).map(move |j| p + (q - p) * (j as f64 / per_side as f64))
                    })
                    .collect()
            }
        }
    }
}

/// Why a candidate is not a lamp.
#[derive(Debug, Clone, PartialEq)]
pub enum RejectReason {
    /// Smaller than the smallest lamp (a hot pixel, a radiation speck).
    TooSmall,
    /// Larger than the largest lamp.
    TooLarge,
    /// No circular outline (a streak, a glint, two merged blobs).
    NoOutline(String),
    /// No on-off stripe pattern.
    NoStripes(StripeError),
    /// A rectangle cut by the frame's border: its centre is not seen.
    CutByBorder,
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::TooSmall => write!(f, "too small for a lamp"),
            RejectReason::TooLarge => write!(f, "too large for a lamp"),
            RejectReason::NoOutline(s) => write!(f, "no lamp outline: {s}"),
            RejectReason::NoStripes(e) => write!(f, "{e}"),
            RejectReason::CutByBorder => write!(f, "a rectangle cut by the frame's border"),
        }
    }
}

/// A candidate that was not a lamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejected {
    /// Bounding box `[u0, v0, u1, v1]` (inclusive).
    pub bbox: [u32; 4],
    /// Why.
    pub reason: RejectReason,
}

/// Everything found in one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Detections {
    /// The lamps.
    pub regions: Vec<LampRegion>,
    /// Candidates larger than a speck that were not lamps.
    pub rejected: Vec<Rejected>,
    /// Candidates too small to be a lamp (specks, hot pixels).
    pub specks: usize,
    /// Background level of the coarse grid, sample units.
    pub background: f64,
    /// Candidate gate on the coarse grid, sample units.
    pub gate: f64,
}

/// The frame cannot be searched.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    /// The frame's size differs from the camera's.
    #[error("frame is {found_w}x{found_h}, the camera file says {expected_w}x{expected_h}")]
    Size {
        /// Camera width.
        expected_w: u32,
        /// Camera height.
        expected_h: u32,
        /// Frame width.
        found_w: u32,
        /// Frame height.
        found_h: u32,
    },
    /// Nothing brighter than the background.
    #[error(
        "nothing in the frame: the brightest area is {brightest:.1} against a background of {background:.1} (a black, flat or covered frame)"
    )]
    Empty {
        /// Brightest coarse block.
        brightest: f64,
        /// Background level.
        background: f64,
    },
    /// Too many bright blobs to trust the frame.
    #[error(
        "{found} bright candidates larger than a speck (more than {limit}): the frame is too damaged or overexposed to trust"
    )]
    TooManyCandidates {
        /// Candidates found.
        found: usize,
        /// The limit.
        limit: usize,
    },
    /// A setting is out of range.
    #[error("detector setting `{field}` = {value} is out of range")]
    Config {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
    },
}

/// Bins of the 8-bit block-mean histogram (1/16 sample units).
const HIST_BINS: usize = 4097;

/// The whole-block path of the coarse grid on x86-64: each 4 x 4 block's
/// mean (to `out`) and sum (its histogram bin), four blocks from sixteen
/// columns of the band's four `rows` at a time: the rows' bytes widened
/// and added as 16-bit lanes, then pairs of columns, then pairs of pairs.
/// One pass where the columns' sums used to be stored and read back, and
/// 30 % less time. How many blocks it did. For x86-64 builds without SSSE3
/// (a `target-cpu` below the workspace's `x86-64-v2`); see [`blocks_ssse3`].
#[cfg(all(target_arch = "x86_64", any(test, not(target_feature = "ssse3"))))]
fn blocks_sse2(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    use safe_arch::{
        add_i16_m128i, add_i32_m128i, byte_shr_imm_u128_m128i, cast_to_m128_from_m128i, cast_to_m128i_from_m128,
        load_unaligned_m128i, m128i, mul_i16_horizontal_add_m128i, set_splat_i16_m128i, shuffle_abi_f32_all_m128,
        unpack_high_i8_m128i, unpack_low_i8_m128i,
    };
    let zero = m128i::default();
    let ones = set_splat_i16_m128i(1);
    each_quad(rows, out, hist, |quad| {
        let (mut lo, mut hi) = (zero, zero);
        for bytes in quad {
            let v = load_unaligned_m128i(bytes);
            lo = add_i16_m128i(lo, unpack_low_i8_m128i(v, zero));
            hi = add_i16_m128i(hi, unpack_high_i8_m128i(v, zero));
        }
        // Pairs of columns (i32 lanes), then pairs of pairs: blocks in
        // lanes 0 and 2 of each half, gathered into one vector.
        let (lo, hi) = (
            mul_i16_horizontal_add_m128i(lo, ones),
            mul_i16_horizontal_add_m128i(hi, ones),
        );
        let lo = add_i32_m128i(lo, byte_shr_imm_u128_m128i::<4>(lo));
        let hi = add_i32_m128i(hi, byte_shr_imm_u128_m128i::<4>(hi));
        cast_to_m128i_from_m128(shuffle_abi_f32_all_m128::<0b10_00_10_00>(
            cast_to_m128_from_m128i(lo),
            cast_to_m128_from_m128i(hi),
        ))
    })
}

/// The whole-block path of the coarse grid for the instructions this build
/// may use: [`blocks_ssse3`] where SSSE3 is compiled in, [`blocks_sse2`]
/// where not.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn blocks_vector(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    #[cfg(target_feature = "ssse3")]
    let done = blocks_ssse3(rows, out, hist);
    #[cfg(not(target_feature = "ssse3"))]
    let done = blocks_sse2(rows, out, hist);
    done
}

/// The loop both vector paths share: for each sixteen columns of the
/// band's four `rows` (as long as `out` has room), `sums_of` gives the four
/// whole blocks' sums (in order, in its lanes); their means go to `out`
/// and a count to each one's histogram bin. How many blocks it did: none
/// if `hist` has fewer than [`WHOLE_BLOCK_BINS`] bins (the caller's scalar
/// path does them).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn each_quad(
    rows: [&[u8]; 4],
    out: &mut [f32],
    hist: &mut [u32],
    sums_of: impl Fn([&[u8; 16]; 4]) -> safe_arch::m128i,
) -> usize {
    use safe_arch::{convert_to_m128_from_i32_m128i, mul_m128, set_splat_m128, store_unaligned_m128};
    let Some(hist) = hist
        .get_mut(..WHOLE_BLOCK_BINS)
        .and_then(|h| <&mut [u32; WHOLE_BLOCK_BINS]>::try_from(h).ok())
    else {
        return 0;
    };
    let [r0, r1, r2, r3] = rows.map(|r| r.as_chunks::<16>().0.iter());
    let mut done = 0;
    for ((((a, b), c), d), o) in r0.zip(r1).zip(r2).zip(r3).zip(out.as_chunks_mut::<4>().0) {
        let sums = sums_of([a, b, c, d]);
        store_unaligned_m128(
            o,
            mul_m128(convert_to_m128_from_i32_m128i(sums), set_splat_m128(1.0 / 16.0)),
        );
        for sum in <[i32; 4]>::from(sums) {
            // A whole block's sum is at most 16 * 255 = 4080: the mask
            // keeps it as it is and spares a bounds check per block.
            hist[sum as usize & (WHOLE_BLOCK_BINS - 1)] += 1;
        }
        done += 4;
    }
    done
}

/// Histogram bins a whole 4 x 4 block of 8-bit samples can reach (its sum,
/// at most 4080), rounded up to a power of two so that a mask bounds them.
#[cfg(target_arch = "x86_64")]
const WHOLE_BLOCK_BINS: usize = 4096;

/// [`blocks_sse2`] where SSSE3 is enabled at compile time (the workspace's
/// `x86-64-v2` baseline, `.cargo/config.toml`): each row's adjacent
/// columns summed by one multiply-add of bytes (`pmaddubsw`), then pairs
/// of pairs by one of 16-bit lanes, which leaves the four blocks' sums in
/// order; about half the instructions of the SSE2 path.
#[cfg(all(target_arch = "x86_64", target_feature = "ssse3"))]
fn blocks_ssse3(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    use safe_arch::{
        add_i16_m128i, load_unaligned_m128i, m128i, mul_i16_horizontal_add_m128i,
        mul_u8i8_add_horizontal_saturating_m128i, set_splat_i8_m128i, set_splat_i16_m128i,
    };
    let ones8 = set_splat_i8_m128i(1);
    let ones16 = set_splat_i16_m128i(1);
    each_quad(rows, out, hist, |quad| {
        // Pair sums are at most 510 and four rows' 2040: no saturation.
        let mut pairs = m128i::default();
        for bytes in quad {
            pairs = add_i16_m128i(
                pairs,
                mul_u8i8_add_horizontal_saturating_m128i(load_unaligned_m128i(bytes), ones8),
            );
        }
        mul_i16_horizontal_add_m128i(pairs, ones16)
    })
}

/// The LED-ROI detector for one camera; buffers are reused across frames.
#[derive(Debug, Clone)]
pub struct Detector {
    cfg: DetectorConfig,
    model: CameraModel,
    coarse: Vec<f32>,
    scratch: Vec<f32>,
    /// Column sums of one band of `block_px` rows.
    band: Vec<u32>,
    /// The same for 8-bit frames.
    band16: Vec<u16>,
    /// Histogram of block means in 1/16 sample units (8-bit frames).
    hist: Vec<u32>,
    /// The brightest block of each coarse row, taken while the row is
    /// made: the gate's row scans and the frame's brightest block read
    /// these instead of the grid again.
    row_max: Vec<f32>,
    /// Component labels of the coarse blocks; valid only in rows marked
    /// in `row_lit` (other rows are not written).
    labels: Vec<u32>,
    /// Coarse rows with a block above the gate.
    row_lit: Vec<bool>,
    parent: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Component {
    bx0: u32,
    by0: u32,
    bx1: u32,
    by1: u32,
}

impl Component {
    /// Grows the box to hold `other` too.
    fn extend(&mut self, other: &Component) {
        self.bx0 = self.bx0.min(other.bx0);
        self.by0 = self.by0.min(other.by0);
        self.bx1 = self.bx1.max(other.bx1);
        self.by1 = self.by1.max(other.by1);
    }
}

/// The longer side of a pixel box `[u0, v0, u1, v1]` (inclusive), pixels.
fn box_side(b: [u32; 4]) -> f64 {
    f64::from((b[2] - b[0] + 1).max(b[3] - b[1] + 1))
}

/// The two circles that edge points of two touching lamps lie on, each
/// with the row span of its points: a deterministic RANSAC over point
/// triples (a circle through three points, its inliers within 0.7 px), the
/// best circle refined by the robust fit, its points removed, and again.
/// `None` unless both circles hold at least 12 points, fit them closely,
/// have radii in `[r_min, r_max]` and are distinct lamps.
fn two_circles(points: &[Vector2<f64>], r_min: f64, r_max: f64) -> Vec<(CircleFit, f64)> {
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

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[parent[i as usize] as usize];
        parent[i as usize] = p;
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}

impl Detector {
    /// A detector for frames of `model`'s size.
    pub fn new(cfg: DetectorConfig, model: CameraModel) -> Result<Self, DetectError> {
        cfg.validate()?;
        let b = cfg.block_px;
        let (cw, ch) = (model.width.div_ceil(b) as usize, model.height.div_ceil(b) as usize);
        Ok(Self {
            cfg,
            model,
            coarse: vec![0.0; cw * ch],
            scratch: Vec::with_capacity(cw * ch),
            band: vec![0; model.width as usize],
            band16: vec![0; model.width as usize],
            hist: Vec::new(),
            row_max: vec![0.0; ch],
            labels: vec![0; cw * ch],
            row_lit: Vec::new(),
            parent: Vec::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    /// The camera model.
    pub fn model(&self) -> &CameraModel {
        &self.model
    }

    fn coarse_dims(&self) -> (u32, u32) {
        let b = self.cfg.block_px;
        (self.model.width.div_ceil(b), self.model.height.div_ceil(b))
    }

    /// Block means of the frame: each band of `block_px` rows is summed
    /// down its columns in integers (a loop the compiler vectorises), then
    /// across each block's columns.
    fn build_coarse<T: Sample>(&mut self, img: &Image<T>) {
        let b = self.cfg.block_px as usize;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let cw = self.coarse_dims().0 as usize;
        let data = img.as_slice();
        let eight_bit = T::MAX <= 255.0;
        self.hist.clear();
        if eight_bit {
            self.hist.resize(2 * HIST_BINS, 0);
        }
        for (by, band) in data.chunks(w * b).enumerate() {
            let rows = (h - by * b).min(b);
            let out = &mut self.coarse[by * cw..(by + 1) * cw];
            if b == 4 && rows == 4 && w % 4 == 0 && eight_bit {
                // The common case, whole 4 x 4 blocks of 8-bit samples: the
                // four rows' column sums in one pass (16-bit lanes hold
                // them: at most 1020), then each block's sum, which is also
                // its histogram bin (at most 4080).
                let (r0, rest) = band.split_at(w);
                let (r1, rest) = rest.split_at(w);
                let (r2, r3) = rest.split_at(w);
                let hist = &mut self.hist[..HIST_BINS];
                // Sixteen columns (four blocks) at a time where vectors
                // exist; the rest (and other targets) below.
                #[cfg(target_arch = "x86_64")]
                let done = match (T::as_bytes(r0), T::as_bytes(r1), T::as_bytes(r2), T::as_bytes(r3)) {
                    (Some(a), Some(b1), Some(c2), Some(d)) => blocks_vector([a, b1, c2, d], out, hist),
                    _ => 0,
                };
                #[cfg(not(target_arch = "x86_64"))]
                let done = 0;
                let (r0, r1, r2, r3) = (&r0[4 * done..], &r1[4 * done..], &r2[4 * done..], &r3[4 * done..w]);
                let out = &mut out[done..];
                let cols = &mut self.band16[..w - 4 * done];
                for ((((c, a), b1), c2), d) in cols.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
                    *c = a.raw() as u16 + b1.raw() as u16 + c2.raw() as u16 + d.raw() as u16;
                }
                for (chunk, o) in cols.chunks_exact(4).zip(out.iter_mut()) {
                    let sum = chunk[0] + chunk[1] + chunk[2] + chunk[3];
                    *o = f32::from(sum) * (1.0 / 16.0);
                    hist[usize::from(sum).min(HIST_BINS - 1)] += 1;
                }
            } else {
                if eight_bit {
                    // 16-bit lanes hold up to 257 rows of 8-bit samples: twice
                    // the lanes per instruction of 32-bit ones.
                    self.band16.fill(0);
                    for row in band.chunks_exact(w) {
                        for (acc, v) in self.band16.iter_mut().zip(row) {
                            *acc += v.raw() as u16;
                        }
                    }
                    for (acc, v) in self.band.iter_mut().zip(&self.band16) {
                        *acc = u32::from(*v);
                    }
                } else {
                    self.band.fill(0);
                    for row in band.chunks_exact(w) {
                        for (acc, v) in self.band.iter_mut().zip(row) {
                            *acc += v.raw();
                        }
                    }
                }
                for (bx, (chunk, o)) in self.band.chunks(b).zip(out.iter_mut()).enumerate() {
                    // Edge blocks are partial: divide by their own pixel count.
                    let count = (rows * (w - bx * b).min(b)) as u32;
                    let sum = chunk.iter().sum::<u32>();
                    *o = sum as f32 / count as f32;
                    if eight_bit {
                        // The mean in 1/16 sample units (the sum itself for a
                        // whole 4 x 4 block).
                        let q = if count == 16 {
                            sum
                        } else {
                            (sum * 16 + count / 2) / count
                        };
                        self.hist[(q as usize).min(HIST_BINS - 1)] += 1;
                    }
                }
            }
            // Taken while the row just made is in cache.
            if let Some(m) = self.row_max.get_mut(by) {
                *m = max_non_negative(self.coarse[by * cw..(by + 1) * cw].iter().copied());
            }
        }
    }

    /// Median and robust sigma of the coarse grid, and its brightest block.
    fn background<T: Sample>(&mut self) -> (f64, f64, f64) {
        let max = max_non_negative(self.row_max.iter().copied());
        let n = self.coarse.len();
        let mid = n / 2;
        if T::MAX <= 255.0 {
            // 8-bit means are multiples of 1/16 (for 4 x 4 blocks; others
            // are rounded to that): the median and MAD come from the
            // histogram `build_coarse` made, in two passes over its bins
            // instead of two selections over all blocks.
            const Q: f32 = 16.0;
            let (hist, dev) = self.hist.split_at_mut(HIST_BINS);
            let rank = |hist: &[u32]| {
                let mut seen = 0usize;
                hist.iter()
                    .position(|&c| {
                        seen += c as usize;
                        seen > mid
                    })
                    .unwrap_or(0)
            };
            let med = rank(hist);
            for (i, &c) in hist.iter().enumerate() {
                dev[i.abs_diff(med)] += c;
            }
            let mad = rank(dev);
            return (
                f64::from(med as f32 / Q),
                1.4826 * f64::from(mad as f32 / Q),
                f64::from(max),
            );
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.coarse);
        let (_, med, _) = self.scratch.select_nth_unstable_by(mid, f32::total_cmp);
        let med = *med;
        for v in self.scratch.iter_mut() {
            *v = (*v - med).abs();
        }
        let (_, mad, _) = self.scratch.select_nth_unstable_by(mid, f32::total_cmp);
        (f64::from(med), 1.4826 * f64::from(*mad), f64::from(max))
    }

    /// Finds the lamps in a frame.
    pub fn detect<T: Sample>(&mut self, img: &Image<T>) -> Result<Detections, DetectError> {
        if img.width() != self.model.width || img.height() != self.model.height {
            return Err(DetectError::Size {
                expected_w: self.model.width,
                expected_h: self.model.height,
                found_w: img.width(),
                found_h: img.height(),
            });
        }
        self.build_coarse(img);
        let (bg, sigma, brightest) = self.background::<T>();
        // Full scale: 8-bit samples span 0..255; 16-bit files often hold a
        // 10, 12 or 14 bit sensor's values unshifted, so their scale is the
        // power of two the brightest block fits under.
        let full_scale = if T::MAX <= 255.0 {
            T::MAX
        } else {
            ((brightest.max(255.0) + 1.0).log2().ceil().exp2() - 1.0).min(T::MAX)
        };
        if brightest - bg < self.cfg.min_signal_fraction * full_scale {
            return Err(DetectError::Empty {
                brightest,
                background: bg,
            });
        }
        let gate = bg + (self.cfg.noise_sigmas * sigma).max(self.cfg.relative_gate * (brightest - bg));
        let comps = self.components(gate as f32);
        let groups = self.merge(&comps);
        let b = self.cfg.block_px;
        // Specks (radiation hits, hot pixels) are set aside by their size
        // alone; only candidates that must be analysed count against the
        // limit, so a frame peppered with thousands of hits is still read.
        let min_blocks = (self.cfg.min_diameter_px / f64::from(b)).floor() as u32;
        let analysable = groups
            .iter()
            .filter(|(g, _)| (g.bx1 - g.bx0 + 1).max(g.by1 - g.by0 + 1) > min_blocks)
            .count();
        if analysable > self.cfg.max_candidates {
            return Err(DetectError::TooManyCandidates {
                found: analysable,
                limit: self.cfg.max_candidates,
            });
        }
        let mut out = Detections {
            background: bg,
            gate,
            ..Default::default()
        };
        for (g, members) in groups {
            let bbox = self.pixel_box(&g, img);
            let size = box_side(bbox);
            if size < self.cfg.min_diameter_px {
                out.specks += 1;
                continue;
            }
            if size > self.cfg.max_diameter_px * 1.5 + f64::from(2 * b) {
                out.rejected.push(Rejected {
                    bbox,
                    reason: RejectReason::TooLarge,
                });
                continue;
            }
            let first = match self.analyze_all(img, bbox, None) {
                Ok(found) if found.len() > 1 => {
                    out.regions.extend(found);
                    continue;
                }
                Ok(mut found) => Ok(found.swap_remove(0)),
                Err(e) => Err(e),
            };
            match first {
                Ok(region)
                    if members.len() >= 2
                        && region.outline_rms_px > 0.5 + 0.05 * region.radius_px
                        && let parts = self.split_analyze(&members, img)
                        && parts.len() == 2
                        && parts.iter().all(|p| p.outline_rms_px < 0.5 * region.outline_rms_px)
                        && (parts[0].centre_px - parts[1].centre_px).norm()
                            >= 0.8 * (parts[0].radius_px + parts[1].radius_px) =>
                {
                    // A poor circle over two stacked lamps: the parts fit
                    // far better each on its own, and lie apart as two
                    // lamps' images do (the halves of one LED array, whose
                    // chips make a ragged outline, overlap).
                    out.regions.extend(parts);
                }
                Ok(region) => {
                    // Stripes merged into this candidate that lie off the
                    // lamp found in it: a second lamp just above or below
                    // (at another height, or close by), whose stripes the
                    // merge could not tell from this one's.
                    let rest = self.members_off(&members, &region, img);
                    let second = rest.and_then(|rb| self.analyze(img, rb).ok());
                    match second {
                        // What was found first is a piece of a larger lamp
                        // (an LED array's first chips): the lamp is the rest.
                        Some(second) if second.edge_points > region.edge_points && second.covers(region.centre_px) => {
                            out.regions.push(second);
                        }
                        Some(second)
                            if (second.centre_px - region.centre_px).norm()
                                > region.extent_px() + second.radius_px * 0.5 =>
                        {
                            out.regions.push(region);
                            out.regions.push(second);
                        }
                        _ => out.regions.push(region),
                    }
                }
                Err(RejectReason::TooSmall) => out.specks += 1,
                Err(reason @ (RejectReason::NoOutline(_) | RejectReason::NoStripes(_))) if members.len() >= 2 => {
                    // Two lamps stacked in one candidate fit no single
                    // circle, or no single waveform: each part on its own may.
                    let found = self.split_analyze(&members, img);
                    if found.is_empty() {
                        out.rejected.push(Rejected { bbox, reason });
                    }
                    out.regions.extend(found);
                }
                Err(reason) => out.rejected.push(Rejected { bbox, reason }),
            }
        }
        drop_fragments(&mut out.regions);
        Ok(out)
    }

    /// The pixel box of a group of coarse blocks.
    fn pixel_box<T: Sample>(&self, g: &Component, img: &Image<T>) -> [u32; 4] {
        let b = self.cfg.block_px;
        [
            g.bx0 * b,
            g.by0 * b,
            ((g.bx1 + 1) * b - 1).min(img.width() - 1),
            ((g.by1 + 1) * b - 1).min(img.height() - 1),
        ]
    }

    /// The pixel box of the members of a candidate that lie off `region`'s
    /// disk (their box centre beyond its radius plus two blocks).
    fn members_off<T: Sample>(&self, members: &[Component], region: &LampRegion, img: &Image<T>) -> Option<[u32; 4]> {
        let reach = region.extent_px() + 2.0 * f64::from(self.cfg.block_px);
        let mut rest: Option<Component> = None;
        for m in members {
            let pb = self.pixel_box(m, img);
            let c = Vector2::new(0.5 * f64::from(pb[0] + pb[2]), 0.5 * f64::from(pb[1] + pb[3]));
            if (c - region.centre_px).norm() > reach {
                rest.get_or_insert(*m).extend(m);
            }
        }
        let pb = self.pixel_box(&rest?, img);
        (box_side(pb) >= self.cfg.min_diameter_px).then_some(pb)
    }

    /// Splits a candidate's members at their widest vertical gap and
    /// analyses each part; a lamp found twice is kept once.
    fn split_analyze<T: Sample>(&self, members: &[Component], img: &Image<T>) -> Vec<LampRegion> {
        let mut sorted = members.to_vec();
        sorted.sort_by_key(|m| m.by0);
        let mut best: Option<(i64, usize)> = None;
        let mut reach = i64::from(sorted[0].by1);
        for (k, m) in sorted.iter().enumerate().skip(1) {
            let gap = i64::from(m.by0) - reach;
            if best.is_none_or(|(g, _)| gap > g) {
                best = Some((gap, k));
            }
            reach = reach.max(i64::from(m.by1));
        }
        let Some((_, k)) = best.filter(|(g, _)| *g >= 0) else {
            return Vec::new();
        };
        let part = |ms: &[Component]| {
            let mut g = ms[0];
            for m in ms {
                g.extend(m);
            }
            self.pixel_box(&g, img)
        };
        let mut found: Vec<LampRegion> = [part(&sorted[..k]), part(&sorted[k..])]
            .into_iter()
            .filter_map(|pb| self.analyze(img, pb).ok())
            .collect();
        if let [a, c] = found.as_slice()
            && (a.centre_px - c.centre_px).norm() < a.radius_px.max(c.radius_px)
        {
            let keep = usize::from(c.edge_points > a.edge_points);
            found = vec![found.swap_remove(keep)];
        }
        found
    }

    /// Connected components (8-neighbour) of coarse blocks above `gate`.
    fn components(&mut self, gate: f32) -> Vec<Component> {
        let (cw, ch) = self.coarse_dims();
        let (cw, ch) = (cw as usize, ch as usize);
        self.parent.clear();
        self.parent.push(0); // label 0: background
        self.row_lit.clear();
        self.row_lit.resize(ch, false);
        for y in 0..ch {
            // Most rows hold nothing above the gate: their brightest block
            // tells, and their labels are neither written nor read.
            if self.row_max.get(y).is_none_or(|&m| m <= gate) {
                continue;
            }
            self.row_lit[y] = true;
            let above_lit = y > 0 && self.row_lit[y - 1];
            for x in 0..cw {
                let i = y * cw + x;
                if self.coarse[i] <= gate {
                    self.labels[i] = 0;
                    continue;
                }
                let mut label = 0u32;
                let neighbours = [
                    (x > 0).then(|| i - 1),
                    (above_lit && x > 0).then(|| i - cw - 1),
                    above_lit.then(|| i - cw),
                    (above_lit && x + 1 < cw).then(|| i - cw + 1),
                ];
                for n in neighbours.into_iter().flatten() {
                    let l = self.labels[n];
                    if l != 0 {
                        if label == 0 {
                            label = l;
                        } else {
                            union(&mut self.parent, label, l);
                        }
                    }
                }
                if label == 0 {
                    label = self.parent.len() as u32;
                    self.parent.push(label);
                }
                self.labels[i] = label;
            }
        }
        // Bounding boxes per root.
        let mut boxes: Vec<Option<Component>> = vec![None; self.parent.len()];
        for y in 0..ch {
            if !self.row_lit[y] {
                continue;
            }
            for x in 0..cw {
                let l = self.labels[y * cw + x];
                if l == 0 {
                    continue;
                }
                let r = find(&mut self.parent, l) as usize;
                let (x, y) = (x as u32, y as u32);
                let block = Component {
                    bx0: x,
                    by0: y,
                    bx1: x,
                    by1: y,
                };
                boxes[r].get_or_insert(block).extend(&block);
            }
        }
        boxes.into_iter().flatten().collect()
    }

    /// Merges components that are stripes of one lamp.
    fn merge(&self, comps: &[Component]) -> Vec<(Component, Vec<Component>)> {
        let b = self.cfg.block_px;
        let max_gap_blocks = (self.cfg.max_dark_run_rows / f64::from(b)).ceil() as u32 + 1;
        let mut parent: Vec<u32> = (0..comps.len() as u32).collect();
        let mut order: Vec<usize> = (0..comps.len()).collect();
        order.sort_by_key(|&i| comps[i].by0);
        for (k, &i) in order.iter().enumerate() {
            let a = comps[i];
            for &j in &order[k + 1..] {
                let c = comps[j];
                if c.by0 > a.by1 + max_gap_blocks {
                    break;
                }
                let overlap = c.bx0 <= a.bx1 + 1 && a.bx0 <= c.bx1 + 1;
                // Stripes of one lamp overlap in columns substantially;
                // a speck beside a lamp does not join it.
                let (wa, wc) = (a.bx1 - a.bx0 + 1, c.bx1 - c.bx0 + 1);
                let common = i64::from(a.bx1.min(c.bx1)) - i64::from(a.bx0.max(c.bx0)) + 1;
                let substantial = common * 2 >= i64::from(wa.min(wc)) || wa.min(wc) <= 2;
                // An LED array's chips, side by side in one band of rows,
                // with a block of dark cover between them: a gap no two
                // lamps' images leave (they would touch).
                let rows_shared = i64::from(a.by1.min(c.by1)) - i64::from(a.by0.max(c.by0)) + 1;
                let (ha, hc) = (a.by1 - a.by0 + 1, c.by1 - c.by0 + 1);
                let beside = rows_shared * 2 >= i64::from(ha.min(hc)) && c.bx0 <= a.bx1 + 2 && a.bx0 <= c.bx1 + 2;
                if (overlap && substantial && !(wa.min(wc) <= 1 && wa.max(wc) > 4)) || beside {
                    union(&mut parent, i as u32, j as u32);
                }
            }
        }
        let mut groups: Vec<Option<(Component, Vec<Component>)>> = vec![None; comps.len()];
        for (i, &c) in comps.iter().enumerate() {
            let r = find(&mut parent, i as u32) as usize;
            let (g, members) = groups[r].get_or_insert((c, Vec::new()));
            g.extend(&c);
            members.push(c);
        }
        groups.into_iter().flatten().collect()
    }

    /// Full-resolution analysis of one candidate.
    fn analyze<T: Sample>(&self, img: &Image<T>, bbox: [u32; 4]) -> Result<LampRegion, RejectReason> {
        let mut found = self.analyze_all(img, bbox, None)?;
        Ok(found.swap_remove(0))
    }

    /// Full-resolution analysis of one window of a frame (a tracked lamp's,
    /// [`crate::track`]): the lamp in it, or the two lamps whose touching
    /// images it holds (never empty when `Ok`). With a `hint` (the lamp's
    /// waveform in the last frame) the stripe fit starts from it and falls
    /// back to the free search when it fails. Only the window's pixels (and
    /// a margin of a block and four pixels) are read. Errors are the
    /// detector's reasons for a candidate; a window outside the frame, or of
    /// another camera's frame, is [`RejectReason::NoOutline`].
    pub fn analyze_window<T: Sample>(
        &self,
        img: &Image<T>,
        bbox: [u32; 4],
        hint: Option<StripeHint>,
    ) -> Result<Vec<LampRegion>, RejectReason> {
        if img.width() != self.model.width || img.height() != self.model.height {
            return Err(RejectReason::NoOutline(format!(
                "frame is {}x{}, the camera's is {}x{}",
                img.width(),
                img.height(),
                self.model.width,
                self.model.height
            )));
        }
        if bbox[0] > bbox[2] || bbox[1] > bbox[3] || bbox[2] >= img.width() || bbox[3] >= img.height() {
            return Err(RejectReason::NoOutline(format!(
                "window {bbox:?} is not inside the frame"
            )));
        }
        self.analyze_all(img, bbox, hint)
    }

    /// Full-resolution analysis of one candidate: its lamp, or the two
    /// lamps whose touching images it holds (never empty when `Ok`).
    fn analyze_all<T: Sample>(
        &self,
        img: &Image<T>,
        bbox: [u32; 4],
        hint: Option<StripeHint>,
    ) -> Result<Vec<LampRegion>, RejectReason> {
        let (w, h) = (img.width(), img.height());
        let margin = self.cfg.block_px + 4;
        let (x0, y0) = (bbox[0].saturating_sub(margin), bbox[1].saturating_sub(margin));
        let (x1, y1) = ((bbox[2] + margin).min(w - 1), (bbox[3] + margin).min(h - 1));
        let data = img.as_slice();
        let at = |x: u32, y: u32| data[y as usize * w as usize + x as usize].value();

        // Otsu over the window's own histogram: 256 bins over the window's
        // range. 8-bit windows take one pass (a histogram of the samples
        // themselves, re-binned), others two (range, then histogram).
        let (x0u, x1u) = (x0 as usize, x1 as usize);
        let rows_of = || (y0..=y1).map(|y| &data[y as usize * w as usize..][x0u..=x1u]);
        let bins = 256usize;
        let mut hist = vec![0u32; bins];
        let (lo, hi, scale, at_max) = if T::MAX <= 255.0 {
            // Four partial counts, summed after: a lamp's window holds long
            // runs of one level (its saturated disk, the dark ceiling), and
            // increments of one counter would each wait on the last.
            let mut parts = [[0u32; 256]; 4];
            for row in rows_of() {
                let mut quads = row.chunks_exact(4);
                for q in &mut quads {
                    for (part, v) in parts.iter_mut().zip(q) {
                        part[(v.raw() as usize).min(255)] += 1;
                    }
                }
                for v in quads.remainder() {
                    parts[0][(v.raw() as usize).min(255)] += 1;
                }
            }
            let mut raw = [0u32; 256];
            for (k, c) in raw.iter_mut().enumerate() {
                *c = parts.iter().map(|p| p[k]).sum();
            }
            let lo = raw.iter().position(|&c| c > 0).unwrap_or(0);
            let hi = raw.iter().rposition(|&c| c > 0).unwrap_or(0);
            if hi <= lo {
                return Err(RejectReason::NoOutline("flat window".into()));
            }
            let (lo, hi) = (lo as f32, hi as f32);
            let scale = (bins as f32 - 1.0) / (hi - lo);
            for (v, &c) in raw.iter().enumerate().filter(|(_, c)| **c > 0) {
                hist[((v as f32 - lo) * scale) as usize] += c;
            }
            (lo, hi, scale, raw[hi as usize] as usize)
        } else {
            let (mut lo, mut hi) = (f32::MAX, f32::MIN);
            for row in rows_of() {
                for v in row {
                    lo = lo.min(v.value());
                    hi = hi.max(v.value());
                }
            }
            if hi - lo <= 0.0 {
                return Err(RejectReason::NoOutline("flat window".into()));
            }
            let scale = (bins as f32 - 1.0) / (hi - lo);
            let mut at_max = 0usize;
            for row in rows_of() {
                for v in row {
                    let v = v.value();
                    hist[((v - lo) * scale) as usize] += 1;
                    at_max += usize::from(v == hi);
                }
            }
            (lo, hi, scale, at_max)
        };
        let split = otsu(&hist).ok_or_else(|| RejectReason::NoOutline("no bright class".into()))?;
        let level = |bin: f64| f64::from(lo) + bin / f64::from(scale);
        let threshold = level(split.threshold_bin as f64 + 1.0) as f32;
        let bg = level(split.dark_mean);

        // Lit rows: the longest run above the threshold (gaps of 2 bridged;
        // an LED array's gaps between chips too, below).
        struct Row {
            y: u32,
            a: u32,
            b: u32,
            level: f64,
        }
        // A lit run's first and last column.
        type Span = (u32, u32);
        let mut runs: Vec<(u32, u32, u32)> = Vec::new();
        let mut lit_pixels = 0usize;
        for (y, row) in (y0..=y1).zip(rows_of()) {
            // Dark rows (the off stripes, the rows around the lamp) are
            // passed over by one vectorisable scan.
            if max_non_negative(row.iter().map(|v| v.value())) <= threshold {
                continue;
            }
            let mut cur: Option<Span> = None;
            let mut gap = 0;
            for (x, v) in (x0..=x1).zip(row) {
                if v.value() > threshold {
                    lit_pixels += 1;
                    cur = Some(match cur {
                        Some((a, _)) => (a, x),
                        None => (x, x),
                    });
                    gap = 0;
                } else if let Some((a, b)) = cur {
                    gap += 1;
                    if gap > 2 {
                        runs.push((y, a, b));
                        cur = None;
                        gap = 0;
                    }
                }
            }
            if let Some((a, b)) = cur {
                runs.push((y, a, b));
            }
        }
        let bridge = chip_gap(&runs);
        let mut rows = Vec::new();
        let mut k = 0;
        while k < runs.len() {
            let y = runs[k].0;
            let (mut best, mut cur): (Option<Span>, Option<Span>) = (None, None);
            while k < runs.len() && runs[k].0 == y {
                let (_, a, b) = runs[k];
                cur = match cur {
                    Some((p, q)) if a - q - 1 <= bridge => Some((p, b)),
                    Some(done) => {
                        if best.is_none_or(|(p, q)| q - p < done.1 - done.0) {
                            best = Some(done);
                        }
                        Some((a, b))
                    }
                    None => Some((a, b)),
                };
                k += 1;
            }
            if let Some((a, b)) = cur
                && best.is_none_or(|(p, q)| q - p < b - a)
            {
                best = Some((a, b));
            }
            if let Some((a, b)) = best
                && b - a + 1 >= 6
            {
                let inner = (a + 2..=b - 2).map(|x| f64::from(at(x, y)));
                let n = f64::from(b - a - 3);
                rows.push(Row {
                    y,
                    a,
                    b,
                    level: inner.sum::<f64>() / n,
                });
            }
        }
        let run_max = rows.iter().map(|r| r.b - r.a + 1).max().unwrap_or(0);
        let size = f64::from(run_max).max(rows.len() as f64 * 0.5);
        if size < self.cfg.min_diameter_px {
            return Err(RejectReason::TooSmall);
        }
        let ref_level = rows.iter().map(|r| r.level).fold(f64::MIN, f64::max);
        let min_level = bg + 0.4 * (ref_level - bg);

        // Edge points by the area of each edge's profile.
        let mut clipped = x0 == 0 || y0 == 0 || x1 == w - 1 || y1 == h - 1;
        // A lit row that runs into the border, or lit rows at its top or
        // bottom: the lamp goes on past it (`clipped` also holds a lamp
        // near the border, whose window reaches it).
        let mut runs_out = rows.iter().any(|r| r.y == 0 || r.y == h - 1);
        let mut points: Vec<Vector2<f64>> = Vec::with_capacity(rows.len() * 2);
        for r in rows.iter().filter(|r| r.level >= min_level) {
            // Each edge against the level just outside it (background, halo,
            // a neighbouring dark stripe's glow), where the row has room.
            let outside = |from: u32, to: u32| (from..=to).map(|x| f64::from(at(x, r.y))).sum::<f64>() / 3.0;
            let edge = |local: f64, range: std::ops::RangeInclusive<u32>| {
                let span = r.level - local;
                range.map(|x| (f64::from(at(x, r.y)) - local) / span).sum::<f64>()
            };
            if r.a >= 3 {
                let local = if r.a >= 6 {
                    outside(r.a - 6, r.a - 4).min(r.level - 1.0)
                } else {
                    bg
                };
                let s = edge(local, r.a - 3..=r.a + 2);
                points.push(Vector2::new(f64::from(r.a + 2) + 0.5 - s, f64::from(r.y)));
            } else {
                clipped = true;
                runs_out = true;
            }
            if r.b + 3 < w {
                let local = if r.b + 6 < w {
                    outside(r.b + 4, r.b + 6).min(r.level - 1.0)
                } else {
                    bg
                };
                let s = edge(local, r.b - 2..=r.b + 3);
                points.push(Vector2::new(f64::from(r.b - 2) - 0.5 + s, f64::from(r.y)));
            } else {
                clipped = true;
                runs_out = true;
            }
        }
        // Into the undistorted image, where the outline is a circle.
        let mut ideal: Vec<Vector2<f64>> = Vec::with_capacity(points.len());
        // Each point's Newton iteration starts from its neighbour's
        // correction (the points run down the two sides of the outline).
        let mut shift = [Vector2::zeros(); 2];
        for (k, p) in points.iter().enumerate() {
            let d = self.model.from_pixel(*p);
            let s = &mut shift[k % 2];
            if let Some(n) = self.model.undistort_normalized_from(d, d + *s) {
                *s = n - d;
                ideal.push(self.model.to_pixel(n));
            }
        }
        let finish = |fit: Fitted, span: f64| -> Result<LampRegion, RejectReason> {
            let diameter = 2.0 * fit.radius();
            if diameter < self.cfg.min_diameter_px {
                return Err(RejectReason::TooSmall);
            }
            if diameter > self.cfg.max_diameter_px {
                return Err(RejectReason::TooLarge);
            }
            // A rectangle cut by the frame's border shows nothing of where
            // its cut sides are: the fit would put its centre in the middle
            // of what is seen, confidently and wrongly. A lit row that runs
            // out of the frame says so; the border may also fall in a dark
            // stripe, where no lit row touches it: the corners tell.
            if let Fitted::Rectangle(r) = &fit
                && (runs_out
                    || r.corners().iter().any(|&q| {
                        let p = self.model.to_pixel(self.model.distort(self.model.from_pixel(q)));
                        !(p.x >= 2.0 && p.y >= 2.0 && p.x <= f64::from(w) - 3.0 && p.y <= f64::from(h) - 3.0)
                    }))
            {
                return Err(RejectReason::CutByBorder);
            }
            let ray = self.model.from_pixel(fit.centre());
            let centre_px = self.model.to_pixel(self.model.distort(ray));

            // The row profile inside the outline (in the distorted frame).
            let outline: Vec<Vector2<f64>> = fit
                .perimeter(24)
                .into_iter()
                .map(|p| self.model.to_pixel(self.model.distort(self.model.from_pixel(p))))
                .collect();
            let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for p in &outline {
                umin = umin.min(p.x);
                umax = umax.max(p.x);
                vmin = vmin.min(p.y);
                vmax = vmax.max(p.y);
            }
            let (uc, vc) = (0.5 * (umin + umax), 0.5 * (vmin + vmax));
            let (au, av) = (0.5 * (umax - umin), 0.5 * (vmax - vmin));
            // The middle of each row's chord: of the ellipse of the outline's
            // extents for a circle, of the outline's polygon for a rectangle.
            let chord = |y: f64| -> Option<(f64, f64)> {
                match fit {
                    Fitted::Circle(_) => {
                        let t = (y - vc) / av;
                        Some((uc, 0.7 * au * (1.0 - t * t).max(0.0).sqrt()))
                    }
                    Fitted::Rectangle(_) => {
                        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                        for (k, p) in outline.iter().enumerate() {
                            let q = outline[(k + 1) % outline.len()];
                            if (p.y - y) * (q.y - y) <= 0.0 && p.y != q.y {
                                let x = p.x + (q.x - p.x) * (y - p.y) / (q.y - p.y);
                                lo = lo.min(x);
                                hi = hi.max(x);
                            }
                        }
                        (hi > lo).then_some((0.5 * (lo + hi), 0.7 * 0.5 * (hi - lo)))
                    }
                }
            };
            let mut profile = RowProfile::default();
            // The samples as integers: they order as their values do, and an
            // integer comparison is cheaper than `f32::total_cmp`.
            let mut buf: Vec<u32> = Vec::with_capacity(2 * au as usize + 4);
            let r_lo = (vc - 0.92 * av).ceil().max(0.0) as u32;
            let r_hi = (vc + 0.92 * av).floor().min(f64::from(h - 1)).max(0.0) as u32;
            for y in r_lo..=r_hi {
                let Some((mid, half)) = chord(f64::from(y)) else {
                    continue;
                };
                let c0 = (mid - half).ceil().max(0.0) as u32;
                let c1 = (mid + half).floor().min(f64::from(w - 1));
                if c1 < f64::from(c0) {
                    continue;
                }
                buf.clear();
                buf.extend((c0..=c1 as u32).map(|x| data[y as usize * w as usize + x as usize].raw()));
                if buf.len() < 3 {
                    continue;
                }
                // The middle 60 %.
                let cut = buf.len() / 5;
                let Some(mean) = trimmed_mean(&mut buf, cut) else {
                    continue;
                };
                profile.rows.push(f64::from(y));
                profile.values.push(mean);
            }
            // A saturated lamp shows many pixels at exactly the sensor's
            // ceiling: the type's maximum, or a smaller sensor's (a 10, 12 or 14
            // bit sensor in 16-bit samples, or shifted up into them). A flat
            // plateau below that is a lamp that happens to be noise-free.
            let ceiling = {
                let top = f64::from(hi);
                let code = top as u32;
                let sensor_ceiling =
                    top >= 0.98 * T::MAX || [1023u32, 4095, 16383, 65472, 65520, 65532].contains(&code);
                if sensor_ceiling && at_max * 50 >= lit_pixels.max(1) {
                    top
                } else {
                    f64::INFINITY
                }
            };
            let stripe_config = StripeConfig {
                exposure_rows: self.cfg.exposure_rows,
                min_period_rows: self.cfg.min_period_rows,
                max_period_rows: self.cfg.max_period_rows,
                ceiling,
            };
            let stripes = match hint {
                Some(hint) => {
                    fit_stripes_near(&profile, &stripe_config, hint).or_else(|_| fit_stripes(&profile, &stripe_config))
                }
                None => fit_stripes(&profile, &stripe_config),
            };
            let stripes = match stripes {
                Ok(s) => s,
                Err(e) if self.cfg.keep_unstriped && !matches!(e, StripeError::TooFewRows(_)) => {
                    crate::stripes::unmeasured(&profile).ok_or(RejectReason::NoStripes(e))?
                }
                Err(e) => return Err(RejectReason::NoStripes(e)),
            };
            let (centre_sigma_px, rms, inliers, shape) = match fit {
                // An outline seen over less than the disk's radius in rows (a
                // lit stripe on the rim) fixes the centre less well than its
                // fit's scatter says: the rows next to a tangent are the least
                // exact, and there are few others. Its uncertainty is floored
                // so that the solver leans on the lamps seen whole.
                Fitted::Circle(c) => (
                    c.centre_sigma
                        .x
                        .max(c.centre_sigma.y)
                        .max(0.02)
                        .max(if span < c.radius {
                            0.25 * c.radius / span.max(1.0)
                        } else {
                            0.0
                        }),
                    c.rms,
                    c.inliers,
                    Outline::Circle,
                ),
                Fitted::Rectangle(r) => (
                    r.centre_sigma.x.max(r.centre_sigma.y).max(0.02),
                    r.rms,
                    r.inliers,
                    Outline::Rectangle {
                        half_px: r.half,
                        angle_rad: r.angle,
                    },
                ),
            };
            // An outline more than a pixel from its fit is ragged (an LED
            // array's outer chips, a glow's uneven edge): its misfit runs
            // along the outline, not as noise that averages out, and the
            // centre is known no better than the misfit.
            let centre_sigma_px = if rms > 1.0 {
                centre_sigma_px.max(rms)
            } else {
                centre_sigma_px
            };
            Ok(LampRegion {
                centre_px,
                ray,
                centre_sigma_px,
                radius_px: fit.radius(),
                outline: shape,
                outline_rms_px: rms,
                edge_points: inliers,
                bbox: [x0, y0, x1, y1],
                clipped,
                stripes,
                profile,
                stripe_config,
            })
        };
        let all = ideal.clone();
        let circle = self.fit_outline(&mut ideal);
        if self.cfg.rectangles {
            // A panel's or a linear fixture's outline: taken where it fits
            // the edges better than any circle.
            let (lo, hi) = all.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.y), hi.max(p.y))
            });
            let mut pts = all.clone();
            // A diffuser's soft edge, crossed obliquely by the rows, and an
            // LED array's outer chips lie pixels from their rectangle: the
            // misfit then widens the centre's uncertainty (below).
            let rect = fit_rectangle(&mut pts, lo, hi, self.cfg.max_dark_run_rows, 0.3)
                .filter(|r| r.rms <= 0.5 + 0.15 * r.half[1] && r.inliers * 10 >= all.len() * 8);
            if let Some(r) = rect
                && circle.as_ref().map_or(true, |(c, _)| r.rms < c.rms)
            {
                return Ok(vec![finish(Fitted::Rectangle(r), hi - lo)?]);
            }
        }
        match circle {
            Ok((fit, span)) => Ok(vec![finish(Fitted::Circle(fit), span)?]),
            Err(RejectReason::NoOutline(why)) => {
                // Two lamps whose images touch side by side make one
                // candidate whose edge points lie on two circles.
                let pair = two_circles(&all, 0.5 * self.cfg.min_diameter_px, 0.5 * self.cfg.max_diameter_px);
                let found: Vec<LampRegion> = pair
                    .into_iter()
                    .filter_map(|(fit, span)| finish(Fitted::Circle(fit), span).ok())
                    .collect();
                if found.len() == 2 {
                    Ok(found)
                } else {
                    Err(RejectReason::NoOutline(why))
                }
            }
            Err(e) => Err(e),
        }
    }

    /// The circle through the edge points, with the rows near the top and
    /// bottom tangents (where a row's edge is ill-defined) left out.
    fn fit_outline(&self, pts: &mut Vec<Vector2<f64>>) -> Result<(CircleFit, f64), RejectReason> {
        if pts.len() < 6 {
            return Err(if pts.len() < 4 {
                RejectReason::TooSmall
            } else {
                RejectReason::NoOutline(format!("{} edge points", pts.len()))
            });
        }
        let first = fit_robust(pts, 0.3).ok_or_else(|| RejectReason::NoOutline("edge points fit no circle".into()))?;
        // Rows within a few pixels of the top and bottom tangents, where a
        // row's chord is short and its ends ill-defined, are left out; the
        // band kept is the disk less 1.5 px or 5 % of the radius at each
        // end (a lamp whose lit stripes fall on its rim shows little else).
        let band = (first.radius - (0.05 * first.radius).max(1.5)).max(0.5 * first.radius);
        pts.retain(|p| (p.y - first.centre.y).abs() <= band);
        let fit = fit_robust(pts, 0.3).ok_or_else(|| RejectReason::NoOutline("edge points fit no circle".into()))?;
        let (lo, hi) = pts
            .iter()
            .fold((f64::MAX, f64::MIN), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
        // Eight points (four rows) on the outline fix a circle, with the
        // uncertainty the fit reports: a lamp of long period whose lit
        // stripe falls on its rim shows no more.
        if fit.inliers < 6 {
            return Err(RejectReason::NoOutline(format!(
                "{} edge points on the outline",
                fit.inliers
            )));
        }
        // A real lamp's edge is not a perfect circle (a diffuser's glow, a
        // chip brighter than its surround, JPEG); such outlines pass with the
        // larger centre uncertainty their misfit gives. Beyond a quarter of
        // the radius it is not a disk at all.
        if fit.rms > 0.5 + 0.25 * fit.radius {
            return Err(RejectReason::NoOutline(format!(
                "edges are {:.2} px from a circle of radius {:.1} px",
                fit.rms, fit.radius
            )));
        }
        // A lamp of long period may show a single short lit run; its
        // outline still fixes the centre (with the uncertainty the fit
        // reports), but a sliver is more likely a glint than a lamp.
        if hi - lo < 0.12 * fit.radius {
            return Err(RejectReason::NoOutline(format!(
                "edge rows span {:.1} px of a {:.1} px radius",
                hi - lo,
                fit.radius
            )));
        }
        Ok((fit, hi - lo))
    }
}

/// Drops each region whose centre lies on a larger region's outline: a
/// piece of one lamp (an LED array's chips that did not merge with the
/// rest) that no other lamp's image can hold.
fn drop_fragments(regions: &mut Vec<LampRegion>) {
    if regions.len() < 2 {
        return;
    }
    let inside: Vec<bool> = regions
        .iter()
        .enumerate()
        .map(|(i, r)| {
            regions
                .iter()
                .enumerate()
                .any(|(j, big)| j != i && big.radius_px > r.radius_px && big.covers(r.centre_px))
        })
        .collect();
    let mut k = 0;
    regions.retain(|_| {
        k += 1;
        !inside[k - 1]
    });
}

/// The gap to bridge between lit runs of one row: 2 pixels (noise), or an
/// LED array's gap between chips where most lit rows are broken into
/// three or more runs (a flat lamp, a diffuser or a panel shows one run a
/// row, and keeps the 2). `runs` are `(row, first, last)`, in row order.
fn chip_gap(runs: &[(u32, u32, u32)]) -> u32 {
    let (mut lit, mut broken) = (0usize, 0usize);
    let mut k = 0;
    while k < runs.len() {
        let y = runs[k].0;
        let start = k;
        while k < runs.len() && runs[k].0 == y {
            k += 1;
        }
        lit += 1;
        if k - start >= 3 {
            broken += 1;
        }
    }
    if lit == 0 || broken * 2 < lit {
        return 2;
    }
    // The chips' envelope: every gap inside the window bridged but those
    // wider than a third of it (no lamp of a window's own size has them).
    let (lo, hi) = runs
        .iter()
        .fold((u32::MAX, 0), |(lo, hi), r| (lo.min(r.1), hi.max(r.2)));
    ((hi - lo) / 3).max(2)
}

/// The mean of `samples` less their `cut` smallest and `cut` largest: the
/// mean of `sorted[cut..len - cut]`, whatever their order (`None` when
/// nothing is left). Samples within 256 levels of each other (a row across
/// a lamp, whose pixels share one exposure) are counted, in one pass and a
/// walk over their range; others take two selections.
fn trimmed_mean(samples: &mut [u32], cut: usize) -> Option<f64> {
    let len = samples.len();
    let kept = len.checked_sub(2 * cut).filter(|&k| k > 0)?;
    let (lo, hi) = samples
        .iter()
        .fold((u32::MAX, 0), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    if hi - lo < 256 {
        let mut counts = [0u32; 256];
        for &v in samples.iter() {
            // `v - lo` is below 256: the mask only tells the compiler so.
            counts[(v - lo) as usize & 255] += 1;
        }
        let (end, mut below, mut sum) = (cut + kept, 0usize, 0u64);
        for (level, &n) in (lo..).zip(&counts[..=(hi - lo) as usize]) {
            let take = (below + n as usize).min(end).saturating_sub(below.max(cut));
            sum += take as u64 * u64::from(level);
            below += n as usize;
            if below >= end {
                break;
            }
        }
        // Exact: a sum of integers far below 2^53, as the selection's is.
        return Some(sum as f64 / kept as f64);
    }
    if cut > 0 {
        samples.select_nth_unstable(cut);
        samples[cut..].select_nth_unstable(kept - 1);
    }
    let middle = samples.get(cut..cut + kept)?;
    Some(middle.iter().map(|&v| f64::from(v)).sum::<f64>() / kept as f64)
}

/// The largest of non-negative values (`f32::MIN` for none), by their bit
/// patterns: those of floats of one sign order as the floats do, and an
/// integer maximum vectorises where `f32::max`, which must mind NaN, does
/// not. A scan of the coarse grid's rows is one such maximum per row.
fn max_non_negative(values: impl Iterator<Item = f32>) -> f32 {
    values
        .map(|v| v.to_bits() as i32)
        .max()
        .map_or(f32::MIN, |b| f32::from_bits(b as u32))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    fn detector(width: u32, height: u32) -> Detector {
        let model = CameraModel {
            fx: 1000.0,
            fy: 1000.0,
            skew: 0.0,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            distortion: [0.0; 5],
            width,
            height,
        };
        let cfg = DetectorConfig {
            block_px: 4,
            noise_sigmas: 8.0,
            relative_gate: 0.08,
            min_signal_fraction: 0.015,
            max_dark_run_rows: 10.0,
            min_diameter_px: 8.0,
            max_diameter_px: 240.0,
            max_candidates: 400,
            exposure_rows: 3.0,
            min_period_rows: 8.0,
            max_period_rows: 40.0,
            keep_unstriped: false,
            rectangles: false,
        };
        Detector::new(cfg, model).unwrap()
    }

    /// Each block's mean and the histogram of block sums, summed plainly.
    fn plain(data: &[u8], w: usize, h: usize) -> (Vec<f32>, Vec<u32>) {
        let (cw, ch) = (w.div_ceil(4), h.div_ceil(4));
        let (mut means, mut hist) = (vec![0.0; cw * ch], vec![0u32; HIST_BINS]);
        for by in 0..ch {
            for bx in 0..cw {
                let (mut sum, mut count) = (0u32, 0u32);
                for y in 4 * by..(4 * by + 4).min(h) {
                    for x in 4 * bx..(4 * bx + 4).min(w) {
                        sum += u32::from(data[y * w + x]);
                        count += 1;
                    }
                }
                means[by * cw + bx] = sum as f32 / count as f32;
                let q = (sum * 16 + count / 2) / count;
                hist[(q as usize).min(HIST_BINS - 1)] += 1;
            }
        }
        (means, hist)
    }

    proptest::proptest! {
        /// The bit-pattern maximum the row scans use is `f32::max`'s for
        /// non-negative values: zero, subnormals, integers, the largest.
        #[test]
        fn the_bitwise_maximum_is_the_maximum_of_non_negative_values(
            values in proptest::collection::vec(
                proptest::prop_oneof![
                    proptest::strategy::Just(0.0f32),
                    proptest::strategy::Just(f32::MIN_POSITIVE / 4.0),
                    proptest::strategy::Just(f32::MAX),
                    0.0f32..70_000.0,
                ],
                0..40,
            )
        ) {
            let plain = values.iter().copied().fold(f32::MIN, f32::max);
            proptest::prop_assert_eq!(max_non_negative(values.into_iter()).to_bits(), plain.to_bits());
        }
    }

    proptest::proptest! {
        /// The trimmed mean, counted or selected, is the mean of the
        /// sorted samples less `cut` at each end: rows within 256 levels
        /// (counted), wider ones (selected), with ties and any cut.
        #[test]
        fn the_trimmed_mean_is_that_of_the_sorted_middle(
            base in 0u32..60_000,
            spread in proptest::prop_oneof![1u32..4, 4u32..256, 256u32..5_000],
            offsets in proptest::collection::vec(0u32..5_000, 1..90),
            cut_share in 0.0f64..0.5,
        ) {
            let mut samples: Vec<u32> = offsets.iter().map(|o| base + o % spread).collect();
            let cut = ((samples.len() as f64 * cut_share) as usize).min((samples.len() - 1) / 2);
            let mut sorted = samples.clone();
            sorted.sort_unstable();
            let middle = &sorted[cut..sorted.len() - cut];
            let want = middle.iter().map(|&v| f64::from(v)).sum::<f64>() / middle.len() as f64;
            let got = trimmed_mean(&mut samples, cut);
            proptest::prop_assert_eq!(got.map(f64::to_bits), Some(want.to_bits()));
        }
    }

    #[test]
    fn only_rows_broken_into_chips_bridge_wide_gaps() {
        // A flat lamp: one run a row, gaps of noise only.
        let flat: Vec<(u32, u32, u32)> = (0..10).map(|y| (y, 100, 160)).collect();
        assert_eq!(chip_gap(&flat), 2);
        // Two lamps side by side in one window: two runs a row.
        let pair: Vec<(u32, u32, u32)> = (0..10).flat_map(|y| [(y, 100, 140), (y, 150, 190)]).collect();
        assert_eq!(chip_gap(&pair), 2);
        // An LED array: chips 4 px wide every 8 px across 60 px.
        let chips: Vec<(u32, u32, u32)> = (0..10)
            .flat_map(|y| (0..8).map(move |k| (y, 100 + 8 * k, 103 + 8 * k)))
            .collect();
        assert_eq!(chip_gap(&chips), (159 - 100) / 3);
        // Nothing at all.
        assert_eq!(chip_gap(&[]), 2);
    }

    fn region(centre: [f64; 2], radius_px: f64, outline: Outline) -> LampRegion {
        LampRegion {
            centre_px: Vector2::new(centre[0], centre[1]),
            ray: Vector2::zeros(),
            centre_sigma_px: 0.1,
            radius_px,
            outline,
            outline_rms_px: 0.1,
            edge_points: 40,
            bbox: [0, 0, 1, 1],
            clipped: false,
            stripes: crate::stripes::unmeasured(&RowProfile {
                rows: (0..8).map(f64::from).collect(),
                values: (0..8).map(|k| f64::from(k % 2) * 100.0).collect(),
            })
            .unwrap(),
            profile: RowProfile::default(),
            stripe_config: StripeConfig {
                exposure_rows: 1.0,
                min_period_rows: 3.0,
                max_period_rows: 40.0,
                ceiling: f64::INFINITY,
            },
        }
    }

    #[test]
    fn a_rectangle_covers_its_own_area_and_reaches_its_corners() {
        let r = region(
            [100.0, 100.0],
            20.0,
            Outline::Rectangle {
                half_px: [40.0, 10.0],
                angle_rad: std::f64::consts::FRAC_PI_2,
            },
        );
        // Its length runs along +v.
        assert!(r.covers(Vector2::new(100.0, 138.0)) && !r.covers(Vector2::new(100.0, 142.0)));
        assert!(r.covers(Vector2::new(109.0, 100.0)) && !r.covers(Vector2::new(111.0, 100.0)));
        assert!((r.extent_px() - 40f64.hypot(10.0)).abs() < 1e-12);
        let disk = region([0.0, 0.0], 5.0, Outline::Circle);
        assert!(disk.covers(Vector2::new(3.0, 4.0)) && !disk.covers(Vector2::new(3.0, 4.1)));
    }

    #[test]
    fn a_piece_on_a_larger_lamp_is_dropped_and_neighbours_are_kept() {
        let big = region([100.0, 100.0], 30.0, Outline::Circle);
        let piece = region([110.0, 95.0], 8.0, Outline::Circle);
        let beside = region([170.0, 100.0], 30.0, Outline::Circle);
        let mut regions = vec![piece, big.clone(), beside.clone()];
        drop_fragments(&mut regions);
        assert_eq!(regions, vec![big, beside]);
    }

    #[test]
    fn a_trimmed_mean_of_nothing_left_is_none() {
        assert_eq!(trimmed_mean(&mut [], 0), None);
        assert_eq!(trimmed_mean(&mut [3, 4], 1), None);
        assert_eq!(trimmed_mean(&mut [3, 9, 4], 1), Some(4.0));
    }

    #[test]
    fn the_coarse_grid_matches_plain_sums_at_every_width() {
        // Widths whose 16-column steps leave 0 to 3 whole blocks, one with
        // a partial block, and a height with a partial band.
        for (w, h) in [(2048u32, 20u32), (2044, 16), (2040, 12), (36, 8), (12, 8), (30, 9)] {
            let mut s: u32 = w * 7 + h;
            let data: Vec<u8> = (0..w * h)
                .map(|_| {
                    s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    (s >> 24) as u8
                })
                .collect();
            let img = Image::from_vec(w, h, data.clone()).unwrap();
            let mut det = detector(w, h);
            det.build_coarse(&img);
            let (means, hist) = plain(&data, w as usize, h as usize);
            assert_eq!(det.coarse, means, "{w} x {h}");
            assert_eq!(det.hist[..HIST_BINS], hist[..], "{w} x {h}");
            let cw = w.div_ceil(4) as usize;
            let row_max: Vec<f32> = means
                .chunks(cw)
                .map(|r| r.iter().copied().fold(0.0, f32::max))
                .collect();
            assert_eq!(det.row_max, row_max, "{w} x {h}");
        }
    }

    /// Both vector paths of the whole-block grid (the SSE2 one, and the
    /// SSSE3 one where it is compiled) against plain sums, on random bytes
    /// and on saturated rows (sums of 4080, the most a 16-bit lane or a
    /// byte pair's multiply-add meets).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_block_sums_match_plain_sums() {
        let w = 2048;
        let mut s: u32 = 99;
        let mut random = || {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (s >> 24) as u8
        };
        let bands: [Vec<u8>; 3] = [(0..4 * w).map(|_| random()).collect(), vec![255; 4 * w], vec![0; 4 * w]];
        for band in &bands {
            let (means, plain_hist) = plain(band, w, 4);
            let rows: [&[u8]; 4] = std::array::from_fn(|r| &band[r * w..(r + 1) * w]);
            type Path = fn([&[u8]; 4], &mut [f32], &mut [u32]) -> usize;
            #[cfg(target_feature = "ssse3")]
            let paths: [(&str, Path); 2] = [("sse2", blocks_sse2), ("ssse3", blocks_ssse3)];
            #[cfg(not(target_feature = "ssse3"))]
            let paths: [(&str, Path); 1] = [("sse2", blocks_sse2)];
            for (name, path) in paths {
                let (mut out, mut hist) = (vec![0.0; w / 4], vec![0u32; HIST_BINS]);
                assert_eq!(path(rows, &mut out, &mut hist), w / 4, "{name}");
                assert_eq!(out, means, "{name}");
                assert_eq!(hist, plain_hist, "{name}");
            }
        }
    }
}
