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
//!    fraction of a pixel by the area of the edge profile between the
//!    levels just outside and just inside it (exact for a straight edge
//!    under box pixels, independent of where the edge falls in the pixel,
//!    and of a diffuser's radiance falling towards its rim); the edge
//!    points are undistorted and fitted with a circle, whose centre is
//!    the image of the lamp's centre. Dark stripes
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

mod coarse;
mod components;
mod pair;
mod region;

use components::Component;

use crate::circle::CircleFit;
use crate::rectangle::RectangleFit;
use crate::stripes::{RowProfile, StripeConfig, StripeError, StripeFeatures};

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
    /// A lamp cut by the frame's border whose centre is not seen: a
    /// rectangle, or an outline that is no circle's.
    CutByBorder,
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::TooSmall => write!(f, "too small for a lamp"),
            RejectReason::TooLarge => write!(f, "too large for a lamp"),
            RejectReason::NoOutline(s) => write!(f, "no lamp outline: {s}"),
            RejectReason::NoStripes(e) => write!(f, "{e}"),
            RejectReason::CutByBorder => write!(f, "cut by the frame's border, its centre not seen"),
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

/// The longer side of a pixel box `[u0, v0, u1, v1]` (inclusive), pixels.
fn box_side(b: [u32; 4]) -> f64 {
    f64::from((b[2] - b[0] + 1).max(b[3] - b[1] + 1))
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
        drop_pieces_of_cut(&mut out);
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
/// Refuses each region whose centre lies in the box of a rectangle cut
/// by the frame's border: a piece of that lamp (its far end, dimmer under
/// a diffuser, not merged with the rest) whose outline is not the lamp's.
fn drop_pieces_of_cut(found: &mut Detections) {
    if found.rejected.is_empty() {
        return;
    }
    let inside = |p: Vector2<f64>, b: &[u32; 4]| {
        p.x >= f64::from(b[0]) && p.x <= f64::from(b[2]) && p.y >= f64::from(b[1]) && p.y <= f64::from(b[3])
    };
    // A part that is not a lamp, as wide as half the region, in its columns
    // and less than its diameter above or below its outline: the rest of a
    // lamp split by a dark band (a dim, blurred lamp), whose piece this is.
    let beside = |r: &LampRegion, b: &[u32; 4]| {
        let (w, e) = (f64::from(b[2] - b[0] + 1), r.extent_px());
        let (top, bottom) = (r.centre_px.y - e, r.centre_px.y + e);
        let gap = (f64::from(b[1]) - bottom).max(top - f64::from(b[3]));
        w >= r.radius_px
            && f64::from(b[0]) <= r.centre_px.x
            && r.centre_px.x <= f64::from(b[2])
            && gap < 2.0 * r.radius_px
    };
    let piece = |r: &LampRegion| {
        found.rejected.iter().any(|j| match j.reason {
            RejectReason::CutByBorder => inside(r.centre_px, &j.bbox),
            RejectReason::NoOutline(_) | RejectReason::NoStripes(_) => beside(r, &j.bbox),
            _ => false,
        })
    };
    let (pieces, kept): (Vec<LampRegion>, Vec<LampRegion>) =
        std::mem::take(&mut found.regions).into_iter().partition(|r| piece(r));
    found.regions = kept;
    found.rejected.extend(pieces.into_iter().map(|r| Rejected {
        bbox: r.bbox,
        reason: RejectReason::CutByBorder,
    }));
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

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
                chips: false,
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
}
