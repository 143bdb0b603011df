//! One candidate at full resolution: its threshold, lit rows, edge
//! points, outline and row profile, and the lamp region they make.

use nalgebra::Vector2;
use vlp_core::Image;

use super::coarse::max_non_negative;
use super::pair::two_circles;
use super::{Detector, Fitted, LampRegion, Outline, RejectReason, Sample};
use crate::circle::{CircleFit, fit_robust, group_jackknife};
use crate::otsu::otsu;
use crate::rectangle::{RectangleFit, fit_rectangle};
use crate::stripes::{
    RowProfile, StripeConfig, StripeError, StripeFeatures, StripeHint, fit_stripes, fit_stripes_near, on_fraction,
};
use crate::symmetry::{Extent, SymmetricCentre, SymmetryBuffers, SymmetryProblem, symmetric_centre};

impl Detector {
    /// Full-resolution analysis of one candidate.
    pub(super) fn analyze<T: Sample>(&self, img: &Image<T>, bbox: [u32; 4]) -> Result<LampRegion, RejectReason> {
        let mut found = self.analyze_all(img, bbox, None)?;
        Ok(found.swap_remove(0))
    }

    /// Full-resolution analysis of one window of a frame (a tracked lamp's,
    /// [`crate::roi`]): the lamp in it, or the two lamps whose touching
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
    /// lamps whose touching images it holds (never empty when `Ok`). The
    /// stages: the window's threshold ([`Window::levels`]), its lit rows
    /// ([`Window::lit_rows`]) and their edges ([`Window::edges`]), the edges
    /// undistorted, an outline fitted (a circle, a rectangle, or two
    /// touching circles), and the region of each outline
    /// ([`Detector::region`]).
    pub(super) fn analyze_all<T: Sample>(
        &self,
        img: &Image<T>,
        bbox: [u32; 4],
        hint: Option<StripeHint>,
    ) -> Result<Vec<LampRegion>, RejectReason> {
        let win = Window::new(img, bbox, self.cfg.block_px + 4);
        let levels = win.levels()?;
        let LitRows {
            rows,
            lit_pixels,
            chips,
            chip_pitch_px,
        } = win.lit_rows(levels.threshold);
        let run_max = rows.iter().map(|r| r.b - r.a + 1).max().unwrap_or(0);
        let size = f64::from(run_max).max(rows.len() as f64 * 0.5);
        if size < self.cfg.min_diameter_px {
            return Err(RejectReason::TooSmall);
        }
        // An LED array's row through one chip alone (its top or bottom)
        // has that chip's peak for its mean, far above the rows across the
        // array (chips and the dark cover between them): their upper
        // quartile is its level.
        let ref_level = if chips {
            let mut levels: Vec<f64> = rows.iter().map(|r| r.level).collect();
            levels.sort_by(f64::total_cmp);
            levels.get(levels.len() * 3 / 4).copied().unwrap_or(f64::MIN)
        } else {
            rows.iter().map(|r| r.level).fold(f64::MIN, f64::max)
        };
        let min_level = levels.background + 0.4 * (ref_level - levels.background);
        // An LED array's row ends are chips, whose peaks stand far above
        // the row's mean: their edges are where they cross the threshold.
        let crossing = chips.then_some(levels.threshold);
        // Rims below the threshold are looked for past the runs' ends, but
        // not in 8-bit samples: there such a rim stands a few counts above
        // the background's noise and a JPEG's blocks, where no step can be
        // told from them (on the rig's photos the steps found were those).
        // Nor where the lamp saturates the sensor: it ends in its bloom,
        // whose light falls outwards smoothly but for the noise, in every
        // row; nor past a row that reaches the sensor's ceiling.
        let rims =
            (T::MAX > 255.0 && !levels.saturated::<T>(lit_pixels)).then(|| match at_sensor_ceiling::<T>(levels.top) {
                true => levels.top,
                false => f32::INFINITY,
            });
        let edges = win.edges(&rows, min_level, levels.background, crossing, rims);
        let ideal = self.undistorted(&edges.points);
        let candidate = Candidate {
            win,
            levels,
            lit_pixels,
            edges,
            hint,
            chips,
            chip_pitch_px,
        };
        // The outer chips bound an LED array; a row whose outer chips fall
        // in a dark stripe ends inside them. The hull of the row ends keeps
        // the bound: its corners for a circle (the chips' envelope of a
        // disk is a polygon whose flat sides would pull a circle), the row
        // ends along it for a rectangle.
        let corners = chips.then(|| vlp_geom::hull::convex_hull(&ideal));
        let all = match &corners {
            Some(hull) => on_hull(&ideal, hull, CHIP_HULL_PX),
            None => ideal.clone(),
        };
        let mut ideal = corners.clone().unwrap_or(ideal);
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
            // misfit then widens the centre's uncertainty (`region`).
            let rect = fit_rectangle(&mut pts, lo, hi, self.cfg.max_dark_run_rows, 0.3)
                .filter(|r| r.rms <= 0.5 + 0.15 * r.half[1] && r.inliers * 10 >= all.len() * 8);
            // An LED array's hull corners decide between the two (a disk's
            // chips make a polygon that a rectangle fits along its sides
            // as well as a circle does; a rectangle's make its corners).
            let better = |r: &RectangleFit, c: &CircleFit| match &corners {
                Some(k) => {
                    rms_of(k, |p| rectangle_distance(r, p)) < rms_of(k, |p| ((p - c.centre).norm() - c.radius).abs())
                }
                None => r.rms < c.rms,
            };
            if let Some(r) = rect
                && circle.as_ref().map_or(true, |(c, _)| better(&r, c))
            {
                return Ok(vec![self.region(&candidate, Fitted::Rectangle(r), hi - lo)?]);
            }
        }
        match circle {
            Ok((fit, span)) => Ok(vec![self.region(&candidate, Fitted::Circle(fit), span)?]),
            Err(RejectReason::NoOutline(why)) => {
                // Two lamps whose images touch side by side make one
                // candidate whose edge points lie on two circles.
                let pair = two_circles(&all, 0.5 * self.cfg.min_diameter_px, 0.5 * self.cfg.max_diameter_px);
                let found: Vec<LampRegion> = pair
                    .into_iter()
                    .filter_map(|(fit, span)| self.region(&candidate, Fitted::Circle(fit), span).ok())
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

    /// Edge points into the undistorted image, where the outline is a
    /// circle (or a rectangle); those whose undistortion fails are dropped.
    fn undistorted(&self, points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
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
        ideal
    }

    /// The lamp region of an outline fitted to a candidate's edges (`span`:
    /// the rows its edge points cover): its centre, the row profile inside
    /// it and the waveform fitted to that (from the hint's, where given).
    fn region<T: Sample>(
        &self,
        candidate: &Candidate<'_, T>,
        fit: Fitted,
        span: f64,
    ) -> Result<LampRegion, RejectReason> {
        let Candidate {
            win,
            levels,
            lit_pixels,
            edges,
            hint,
            chips,
            chip_pitch_px,
        } = candidate;
        let (lit_pixels, hint) = (*lit_pixels, *hint);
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
        let outside_frame = |r: &RectangleFit, [top, bottom]: [f64; 2]| {
            r.corners().iter().any(|&q| {
                let p = self.model.distort_pixel(q);
                !(p.x >= 2.0 && p.y >= top && p.x <= f64::from(win.w) - 3.0 && p.y <= f64::from(win.h) - 1.0 - bottom)
            })
        };
        if let Fitted::Rectangle(r) = &fit
            && (edges.runs_out || outside_frame(r, [2.0; 2]))
        {
            return Err(RejectReason::CutByBorder);
        }
        // What a frame's border leaves of a panel or a fixture (two sides
        // and a corner) fits a circle pixels off, and that circle's centre
        // lies where the outline's misfit takes it, tens of pixels from
        // the lamp's, beyond what the misfit says: a disk's edge, cut or
        // whole, lies within a pixel of its circle. An LED array's outline
        // is ragged by its chips, up to half their spacing, and its centre
        // is taken as known no better than that spacing (below).
        let max_cut_rms = match chip_pitch_px {
            Some(p) if *chips => MAX_CUT_CIRCLE_RMS_PX.max(0.5 * p),
            _ => MAX_CUT_CIRCLE_RMS_PX,
        };
        if let Fitted::Circle(c) = &fit
            && edges.clipped
            && c.rms > max_cut_rms
        {
            return Err(RejectReason::CutByBorder);
        }
        // The row profile inside the outline (in the distorted frame).
        let outline: Vec<Vector2<f64>> = fit
            .perimeter(24)
            .into_iter()
            .map(|p| self.model.distort_pixel(p))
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
        let top = f64::from(levels.top);
        let at_sensor_ceiling = at_sensor_ceiling::<T>(levels.top);
        let mut profile = RowProfile {
            chips: *chips,
            ..RowProfile::default()
        };
        // Each kept row's chord, where the lamp reaches the ceiling (to read
        // the rows again by their dimmer samples, below).
        let (mut partly_clipped, mut chords) = (false, Vec::new());
        let mut buf: Vec<u32> = Vec::with_capacity(2 * au as usize + 4);
        let (mut r_lo, mut r_hi) = (vc - 0.92 * av, vc + 0.92 * av);
        if let Fitted::Rectangle(_) = fit {
            // A side that falls in a dark stripe is placed by the rows'
            // bounds alone, a stripe's height either way: the rows beyond
            // the first and last lit ones may be the lamp's or the
            // ceiling's, and are left out of the profile.
            let (lo, hi) = edges
                .points
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p.y), hi.max(p.y))
                });
            (r_lo, r_hi) = (r_lo.max(lo), r_hi.min(hi));
        }
        let r_lo = r_lo.ceil().max(0.0) as u32;
        let r_hi = r_hi.floor().min(f64::from(win.h - 1)).max(0.0) as u32;
        for y in r_lo..=r_hi {
            let Some((mid, half)) = chord(f64::from(y)) else {
                continue;
            };
            let c0 = (mid - half).ceil().max(0.0) as u32;
            let c1 = (mid + half).floor().min(f64::from(win.w - 1));
            if c1 < f64::from(c0) {
                continue;
            }
            let c1 = c1 as u32;
            win.samples(y, c0, c1, &mut buf);
            if buf.len() < 3 {
                continue;
            }
            // The middle 60 %.
            let cut = buf.len() / 5;
            if at_sensor_ceiling && !partly_clipped {
                // Clipped samples inside the trimmed middle, and a dimmer
                // part well below the ceiling (a flat lamp at the ceiling
                // clips at random, by its noise, and its row is its ceiling).
                let clipped = buf.iter().filter(|&&v| f64::from(v) >= top).count();
                let n = buf.len();
                partly_clipped = clipped > cut
                    && clipped < n - cut
                    && dimmer_mean(&mut buf).is_some_and(|dim| dim < top - 0.03 * (top - levels.background));
            }
            let Some(mean) = trimmed_mean(&mut buf, cut) else {
                continue;
            };
            if at_sensor_ceiling {
                chords.push((y, c0, c1));
            }
            profile.rows.push(f64::from(y));
            profile.values.push(mean);
        }
        // A row partly at the ceiling (a diffuser's bright middle saturated,
        // its rim well below) has a trimmed mean that is neither its level
        // nor the ceiling, and the stripes' edges the model reads from it
        // move. Then every row is read by its dimmer samples, one statistic
        // for all rows so that the envelope stays smooth.
        if partly_clipped {
            let dimmer: Option<Vec<f64>> = chords
                .iter()
                .map(|&(y, c0, c1)| {
                    win.samples(y, c0, c1, &mut buf);
                    dimmer_mean(&mut buf)
                })
                .collect();
            if let Some(values) = dimmer {
                profile.values = values;
            }
        }
        let ceiling = if levels.saturated::<T>(lit_pixels) {
            top
        } else {
            f64::INFINITY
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
        // A side or a lit row within one of the lamp's dark stripes of the
        // top or bottom border: the lamp may go on past the border, in the
        // dark stripe beyond it, and the fit would take what is seen for
        // the whole (a period not measured: the longest dark stripe).
        if let Fitted::Rectangle(r) = &fit
            && edges.clipped
        {
            let dark = if stripes.period_sigma_rows < 0.25 * stripes.period_rows {
                (1.0 - stripes.duty) * stripes.period_rows + 2.0
            } else {
                self.cfg.max_dark_run_rows
            };
            // Not where the corner towards that border is where two steep
            // sides meet: their edge points place it, and it lies inside
            // the frame (checked above), whatever the dark stripe hides.
            let margin = |down: bool| if r.corner_from_edges(down) { 2.0 } else { 2.0 + dark };
            let (top, bottom) = (margin(false), margin(true));
            let near_border = edges.lit_span.is_some_and(|(first, last)| {
                (f64::from(first) < top && top > 2.0)
                    || (f64::from(last) > f64::from(win.h) - 1.0 - bottom && bottom > 2.0)
            });
            if near_border || outside_frame(r, [top, bottom]) {
                return Err(RejectReason::CutByBorder);
            }
        }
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
            // A rectangle's misfit runs along its sides (a diffuser's soft
            // edge crossed obliquely, its glow), each side off as a whole
            // rather than point by point: two sides place each axis of
            // the centre, and it is known no better than their misfit,
            // over the square root of two.
            Fitted::Rectangle(r) => (
                r.centre_sigma
                    .x
                    .max(r.centre_sigma.y)
                    .max(0.02)
                    .max(r.rms / std::f64::consts::SQRT_2),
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
        // An LED array's chips place its centre far better than its ragged
        // outline, where enough of them lie in lit rows on both sides.
        let symmetric = (*chips && centre_sigma_px <= MAX_OUTLINE_SIGMA_FOR_SYMMETRY_PX)
            .then(|| self.symmetric_centre(win, levels.background, &fit, &stripes))
            .flatten();
        let (centre, centre_sigma_px) = match symmetric {
            Some(s) => (s.centre, s.sigma_px.max(0.02)),
            // The outline of chips bounds the outermost chips in lit rows:
            // where a stripe leaves a side's outermost chips dark, that
            // side falls up to a chip's spacing short, whatever the fit's
            // scatter. Such a centre is known to a uniform spread over
            // that spacing.
            None => match chip_pitch_px {
                Some(p) if *chips => (fit.centre(), centre_sigma_px.max(p / 12f64.sqrt())),
                _ => (fit.centre(), centre_sigma_px),
            },
        };
        let ray = self.model.from_pixel(centre);
        let centre_px = self.model.to_pixel(self.model.distort(ray));
        Ok(LampRegion {
            centre_px,
            ray,
            centre_sigma_px,
            radius_px: fit.radius(),
            outline: shape,
            outline_rms_px: rms,
            edge_points: inliers,
            bbox: [win.x0, win.y0, win.x1, win.y1],
            clipped: edges.clipped,
            stripes,
            profile,
            stripe_config,
        })
    }

    /// The centre of symmetry of an LED array's chips ([`crate::symmetry`])
    /// over the outline `fit`, from the rows its measured stripes lit
    /// throughout their exposure; `None` without a measured tone, or where
    /// too few pairs of rows are lit.
    fn symmetric_centre<T: Sample>(
        &self,
        win: &Window<'_, T>,
        background: f64,
        fit: &Fitted,
        stripes: &StripeFeatures,
    ) -> Option<SymmetricCentre> {
        let (period, duty, phase) = (stripes.period_rows, stripes.duty, stripes.phase_rows);
        if !(period.is_finite()
            && period > 0.0
            && stripes.period_sigma_rows < 0.05 * period
            && stripes.duty_sigma < 0.05)
        {
            return None;
        }
        // Lit throughout its exposure and a margin either side for the
        // tone's own uncertainty.
        let exposure = self.cfg.exposure_rows.max(0.0) + 2.0 * PHASE_MARGIN_ROWS;
        let lit_row = |r: i64| on_fraction(r as f64 - PHASE_MARGIN_ROWS, period, duty, phase, exposure) >= 1.0 - 1e-9;
        let level = |x: i64, y: i64| {
            ((i64::from(win.x0)..=i64::from(win.x1)).contains(&x)
                && (i64::from(win.y0)..=i64::from(win.y1)).contains(&y))
            .then(|| f64::from(win.at(x as u32, y as u32)))
        };
        // The outline grown by the lens's blur and a pixel.
        const GROW_PX: f64 = 2.5;
        let extent = match fit {
            Fitted::Circle(c) => Extent::Disk {
                radius_px: c.radius + GROW_PX,
            },
            Fitted::Rectangle(r) => Extent::Rectangle {
                half_px: [r.half[0] + GROW_PX, r.half[1] + GROW_PX],
                angle_rad: r.angle,
            },
        };
        let problem = SymmetryProblem {
            level,
            distort: |p| self.model.distort_pixel(p),
            lit_row,
            extent,
            background,
        };
        symmetric_centre(&problem, fit.centre(), &mut SymmetryBuffers::default())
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
        // The fit's residuals take the edge points as independent; a lit
        // stripe's rows move together (`group_jackknife`).
        let mut fit = fit;
        if let Some(spread) = group_jackknife(pts, &fit, STRIPE_GAP_PX, BLOCK_ROWS_PX) {
            fit.centre_sigma = fit.centre_sigma.sup(&spread);
        }
        Ok((fit, hi - lo))
    }
}

/// A candidate's window of the frame: its box and a margin (of a block and
/// four pixels), inside the frame.
struct Window<'a, T> {
    data: &'a [T],
    w: u32,
    h: u32,
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// The levels a window's histogram gives.
struct Levels {
    /// Samples above it are lit.
    threshold: f32,
    /// The dark class's mean.
    background: f64,
    /// The brightest sample, and how many are at it.
    top: f32,
    at_top: usize,
}

impl Levels {
    /// Whether the lamp saturates the sensor: a fiftieth of its
    /// `lit_pixels` at exactly the sensor's ceiling (a flat plateau below
    /// that is a lamp that happens to be noise-free).
    fn saturated<T: Sample>(&self, lit_pixels: usize) -> bool {
        at_sensor_ceiling::<T>(self.top) && self.at_top * 50 >= lit_pixels.max(1)
    }
}

/// A lit row of a window: its run's ends and the run's mean level.
struct LitRow {
    y: u32,
    a: u32,
    b: u32,
    level: f64,
}

/// A window's lit rows.
struct LitRows {
    rows: Vec<LitRow>,
    /// Pixels above the threshold.
    lit_pixels: usize,
    /// Most lit rows are broken into separate chips (an LED array), the
    /// gaps between them bridged.
    chips: bool,
    /// The chips' spacing along the rows, pixels ([`chip_pitch`]).
    chip_pitch_px: Option<f64>,
}

/// The edge points of a window's lit rows.
struct Edges {
    points: Vec<Vector2<f64>>,
    /// The window reaches the border, or a lit row runs into it.
    clipped: bool,
    /// A lit row runs into the border, or lies on its first or last row:
    /// the lamp goes on past the frame.
    runs_out: bool,
    /// The first and last lit rows (of any level).
    lit_span: Option<(u32, u32)>,
}

/// What one candidate's analysis has found before its outline is fitted.
struct Candidate<'a, T> {
    win: Window<'a, T>,
    levels: Levels,
    lit_pixels: usize,
    edges: Edges,
    hint: Option<StripeHint>,
    /// Most lit rows are broken into chips (an LED array).
    chips: bool,
    /// Their spacing along the rows, pixels.
    chip_pitch_px: Option<f64>,
}

impl<'a, T: Sample> Window<'a, T> {
    fn new(img: &'a Image<T>, bbox: [u32; 4], margin: u32) -> Self {
        let (w, h) = (img.width(), img.height());
        Self {
            data: img.as_slice(),
            w,
            h,
            x0: bbox[0].saturating_sub(margin),
            y0: bbox[1].saturating_sub(margin),
            x1: (bbox[2] + margin).min(w - 1),
            y1: (bbox[3] + margin).min(h - 1),
        }
    }

    fn at(&self, x: u32, y: u32) -> f32 {
        self.data[y as usize * self.w as usize + x as usize].value()
    }

    /// Row `y`'s samples from column `c0` to `c1`, as integers (they order
    /// as their values do, and compare faster than `f32::total_cmp`).
    fn samples(&self, y: u32, c0: u32, c1: u32, out: &mut Vec<u32>) {
        let row = y as usize * self.w as usize;
        out.clear();
        out.extend(self.data[row + c0 as usize..=row + c1 as usize].iter().map(|v| v.raw()));
    }

    /// The window's rows, top to bottom.
    fn rows(&self) -> impl Iterator<Item = &'a [T]> + use<'a, T> {
        let (data, w, x0, x1) = (self.data, self.w as usize, self.x0 as usize, self.x1 as usize);
        (self.y0..=self.y1).map(move |y| &data[y as usize * w..][x0..=x1])
    }

    /// Otsu over the window's own histogram: 256 bins over the window's
    /// range. 8-bit windows take one pass (a histogram of the samples
    /// themselves, re-binned), others two (range, then histogram).
    fn levels(&self) -> Result<Levels, RejectReason> {
        let bins = 256usize;
        let mut hist = vec![0u32; bins];
        let (lo, hi, scale, at_max) = if T::MAX <= 255.0 {
            // Four partial counts, summed after: a lamp's window holds long
            // runs of one level (its saturated disk, the dark ceiling), and
            // increments of one counter would each wait on the last.
            let mut parts = [[0u32; 256]; 4];
            for row in self.rows() {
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
            for row in self.rows() {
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
            for row in self.rows() {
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
        Ok(Levels {
            threshold: level(split.threshold_bin as f64 + 1.0) as f32,
            background: level(split.dark_mean),
            top: hi,
            at_top: at_max,
        })
    }

    /// The lit rows: in each row the longest run above `threshold` (gaps
    /// of 2 bridged; an LED array's gaps between chips too, [`chip_gap`]),
    /// at least 6 pixels long; and how many pixels are above it.
    fn lit_rows(&self, threshold: f32) -> LitRows {
        // A lit run's first and last column.
        type Span = (u32, u32);
        let mut runs: Vec<(u32, u32, u32)> = Vec::new();
        let mut lit_pixels = 0usize;
        for (y, row) in (self.y0..=self.y1).zip(self.rows()) {
            // Dark rows (the off stripes, the rows around the lamp) are
            // passed over by one vectorisable scan.
            if max_non_negative(row.iter().map(|v| v.value())) <= threshold {
                continue;
            }
            let mut cur: Option<Span> = None;
            let mut gap = 0;
            for (x, v) in (self.x0..=self.x1).zip(row) {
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
        for row_runs in runs.chunk_by(|p, q| p.0 == q.0) {
            let y = row_runs[0].0;
            let (mut best, mut cur): (Option<Span>, Option<Span>) = (None, None);
            for &(_, a, b) in row_runs {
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
            }
            if let Some((a, b)) = cur
                && best.is_none_or(|(p, q)| q - p < b - a)
            {
                best = Some((a, b));
            }
            if let Some((a, b)) = best
                && b - a + 1 >= 6
            {
                let inner = (a + 2..=b - 2).map(|x| f64::from(self.at(x, y)));
                let n = f64::from(b - a - 3);
                rows.push(LitRow {
                    y,
                    a,
                    b,
                    level: inner.sum::<f64>() / n,
                });
            }
        }
        let chips = bridge > 2;
        LitRows {
            rows,
            lit_pixels,
            chips,
            chip_pitch_px: if chips { chip_pitch(&runs) } else { None },
        }
    }

    /// The first (or, `right`, the last) pixel inside the step that ends
    /// row `y`'s lit run at `end`. Where vignetting dims a long lamp's far
    /// end, a diffuser's rim there lies below the threshold and the run
    /// starts inside the lamp, on its rising interior: the rim is then the
    /// steepest rise within [`RIM_SEARCH_PX`] outside the run, two pixels
    /// or more past its end, if the row stays on the lamp from there to
    /// the run (no dip below the step's middle: not a speck, not a
    /// neighbour) and the rise is a step, [`RIM_STEP`] times the median
    /// rise of that interior. Else `end`: a hard edge's steepest rise is
    /// at the run's end.
    fn rim(&self, y: u32, end: u32, right: bool, background: f64, level: f64) -> u32 {
        // Columns from the run's end outwards, and the rise into the lamp
        // between each and its outer neighbour.
        let out = |k: u32| if right { end + k } else { end - k };
        let reach = if right {
            RIM_SEARCH_PX.min((self.w - 1).saturating_sub(end + 1))
        } else {
            RIM_SEARCH_PX.min(end.saturating_sub(1))
        };
        if reach < 2 {
            return end;
        }
        let rise = |k: u32| self.at(out(k), y) - self.at(out(k + 1), y);
        let Some((k, step)) = (2..=reach).map(|k| (k, rise(k))).max_by(|p, q| p.1.total_cmp(&q.1)) else {
            return end;
        };
        // A rim's step is a good part of the lamp's light, and its inner
        // side well above the background: not the background's noise.
        let height = (level - background) as f32;
        let inside = self.at(out(k), y) - background as f32;
        if !(step >= RIM_MIN_SHARE * height && inside >= 2.0 * RIM_MIN_SHARE * height) {
            return end;
        }
        let middle = self.at(out(k), y) - 0.5 * step;
        if (0..k).any(|j| self.at(out(j), y) < middle) {
            return end;
        }
        // The median rise of the interior between (k <= RIM_SEARCH_PX).
        let mut ramp = [0f32; RIM_SEARCH_PX as usize];
        let ramp = &mut ramp[..k as usize];
        for (j, r) in ramp.iter_mut().enumerate() {
            *r = rise(j as u32);
        }
        ramp.sort_unstable_by(f32::total_cmp);
        let typical = ramp[ramp.len() / 2].max(0.0);
        if step >= RIM_STEP * typical { out(k) } else { end }
    }

    /// The left and right edge of each lit row at `min_level` or above, by
    /// the area of the edge's profile against the level just outside it;
    /// with `rims`, a row whose run stays below that ceiling has its ends
    /// moved out to a rim first ([`Window::rim`]).
    fn edges(
        &self,
        rows: &[LitRow],
        min_level: f64,
        background: f64,
        crossing: Option<f32>,
        rims: Option<f32>,
    ) -> Edges {
        let (x0, y0, x1, y1, w, h) = (self.x0, self.y0, self.x1, self.y1, self.w, self.h);
        let mut clipped = x0 == 0 || y0 == 0 || x1 == w - 1 || y1 == h - 1;
        // A lit row that runs into the border, or lit rows at its top or
        // bottom: the lamp goes on past it (`clipped` also holds a lamp
        // near the border, whose window reaches it).
        let mut runs_out = rows.iter().any(|r| r.y == 0 || r.y == h - 1);
        let mut points: Vec<Vector2<f64>> = Vec::with_capacity(rows.len() * 2);
        for r in rows.iter().filter(|r| r.level >= min_level) {
            // Each edge between the levels just outside it (background,
            // halo, a neighbouring dark stripe's glow) and just inside it,
            // where the row has room. A diffuser's radiance falls towards
            // its rim: against the row's mean, the rows through its bright
            // middle put their edges inside those of the rows near its top
            // and bottom, and the circle through them moves with the
            // stripes' phase (0.5 to 1 px).
            let mean3 = |from: u32, to: u32| (from..=to).map(|x| f64::from(self.at(x, r.y))).sum::<f64>() / 3.0;
            // The lit pixels' share of the six around the edge. Where the
            // level just outside is not well below the inside's (a
            // neighbour's glow, a row brighter at its ends than in its
            // middle) the area measures no edge, and a share outside the six
            // pixels is none.
            let edge = |local: f64, inner: f64, range: std::ops::RangeInclusive<u32>| {
                let span = inner - local;
                if span < MIN_EDGE_CONTRAST * (inner - background) {
                    return None;
                }
                let s = range.map(|x| (f64::from(self.at(x, r.y)) - local) / span).sum::<f64>();
                (0.0..=6.0).contains(&s).then_some(s)
            };
            if let Some(t) = crossing {
                // Where the outer chips cross the threshold, between the
                // last pixel below it and the first above.
                let (t, at) = (f64::from(t), |x: u32| f64::from(self.at(x, r.y)));
                let frac = |below: f64, above: f64| ((t - below) / (above - below)).clamp(0.0, 1.0);
                if r.a >= 1 {
                    points.push(Vector2::new(
                        f64::from(r.a - 1) + frac(at(r.a - 1), at(r.a)),
                        f64::from(r.y),
                    ));
                } else {
                    clipped = true;
                    runs_out = true;
                }
                if r.b + 1 < self.w {
                    points.push(Vector2::new(
                        f64::from(r.b + 1) - frac(at(r.b + 1), at(r.b)),
                        f64::from(r.y),
                    ));
                } else {
                    clipped = true;
                    runs_out = true;
                }
                continue;
            }
            // The run's ends, moved out to a rim below the threshold where
            // `rims` says to look for one and the row stays below the
            // ceiling it gives.
            let (a, b) = match rims.is_some_and(|top| (r.a..=r.b).all(|x| self.at(x, r.y) < top)) {
                true => (
                    self.rim(r.y, r.a, false, background, r.level),
                    self.rim(r.y, r.b, true, background, r.level),
                ),
                false => (r.a, r.b),
            };
            if a >= 3 {
                let local = if a >= 6 {
                    mean3(a - 6, a - 4).min(r.level - 1.0)
                } else {
                    background
                };
                let inner = if b >= a + INNER_RUN {
                    mean3(a + 3, a + 5)
                } else {
                    r.level
                };
                if let Some(s) = edge(local, inner, a - 3..=a + 2) {
                    points.push(Vector2::new(f64::from(a + 2) + 0.5 - s, f64::from(r.y)));
                }
            } else {
                clipped = true;
                runs_out = true;
            }
            if b + 3 < self.w {
                let local = if b + 6 < self.w {
                    mean3(b + 4, b + 6).min(r.level - 1.0)
                } else {
                    background
                };
                let inner = if b >= a + INNER_RUN {
                    mean3(b - 5, b - 3)
                } else {
                    r.level
                };
                if let Some(s) = edge(local, inner, b - 2..=b + 3) {
                    points.push(Vector2::new(f64::from(b - 2) - 0.5 + s, f64::from(r.y)));
                }
            } else {
                clipped = true;
                runs_out = true;
            }
        }
        Edges {
            points,
            clipped,
            runs_out,
            lit_span: rows.first().zip(rows.last()).map(|(a, b)| (a.y, b.y)),
        }
    }
}

/// How far outside a lit run's end a diffuser's rim is looked for, pixels.
const RIM_SEARCH_PX: u32 = 32;

/// How many times its interior's median rise a rim's step rises.
const RIM_STEP: f32 = 2.5;

/// The least share of its row's level above the background a rim's step
/// rises by (twice that, the level inside it).
const RIM_MIN_SHARE: f32 = 0.05;

/// The least contrast of an edge, inside against outside, as a share of
/// the inside's level above the window's background.
const MIN_EDGE_CONTRAST: f64 = 0.25;

/// The shortest lit run whose edges are read against the level just inside
/// them (three pixels past each edge's six, clear of the other edge's);
/// a shorter run's against its mean.
const INNER_RUN: u32 = 10;

/// Rows at either end of a lit stripe not compared: the stripes' phase is
/// known to a fraction of a row.
const PHASE_MARGIN_ROWS: f64 = 1.0;

/// An LED array's outline that places its centre no better than this
/// (pixels) cannot tell its chips' centre from a point between them.
const MAX_OUTLINE_SIGMA_FOR_SYMMETRY_PX: f64 = 2.5;
/// Edge points whose rows lie farther apart than this (pixels) belong to
/// two lit stripes.
const STRIPE_GAP_PX: f64 = 1.5;
/// The rows of an outline left out together where it shows fewer than
/// three lit stripes (pixels): a few times the reach of the lens's blur.
const BLOCK_ROWS_PX: f64 = 4.0;
/// The most a circle through the outline of a lamp cut by the frame's
/// border may miss its points by (RMS, pixels) for its centre to be the
/// lamp's.
const MAX_CUT_CIRCLE_RMS_PX: f64 = 1.0;

/// How far inside the hull of an LED array's row ends a row end may lie
/// and still be taken for the outline, pixels: the chips' corners along a
/// side that the rows cross obliquely.
const CHIP_HULL_PX: f64 = 1.5;

/// The root mean square of `distance` over `points`.
fn rms_of(points: &[Vector2<f64>], distance: impl Fn(&Vector2<f64>) -> f64) -> f64 {
    let sum: f64 = points.iter().map(|p| distance(p).powi(2)).sum();
    (sum / points.len().max(1) as f64).sqrt()
}

/// A point's distance from a rectangle's outline.
fn rectangle_distance(r: &RectangleFit, p: &Vector2<f64>) -> f64 {
    let (c, s) = (r.angle.cos(), r.angle.sin());
    let d = p - r.centre;
    let (x, y) = (
        (c * d.x + s * d.y).abs() - r.half[0],
        (-s * d.x + c * d.y).abs() - r.half[1],
    );
    if x <= 0.0 && y <= 0.0 {
        -x.max(y)
    } else {
        x.max(0.0).hypot(y.max(0.0))
    }
}

/// The points within `tol` of the boundary of `hull`, their convex hull.
fn on_hull(points: &[Vector2<f64>], hull: &[Vector2<f64>], tol: f64) -> Vec<Vector2<f64>> {
    if hull.len() < 3 {
        return points.to_vec();
    }
    let to_edge = |p: &Vector2<f64>| {
        (0..hull.len())
            .map(|k| {
                let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
                let ab = b - a;
                let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                (p - (a + t * ab)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    points.iter().copied().filter(|p| to_edge(p) <= tol).collect()
}

/// The gap to bridge between lit runs of one row: 2 pixels (noise), or an
/// LED array's gap between chips where most lit rows are broken into
/// three or more runs (a flat lamp, a diffuser or a panel shows one run a
/// row, and keeps the 2). `runs` are `(row, first, last)`, in row order.
fn chip_gap(runs: &[(u32, u32, u32)]) -> u32 {
    let (mut lit, mut broken) = (0usize, 0usize);
    for row_runs in runs.chunk_by(|p, q| p.0 == q.0) {
        lit += 1;
        broken += usize::from(row_runs.len() >= 3);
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

/// Whether `top`, a window's brightest sample, is the sensor's ceiling:
/// the type's maximum, or a smaller sensor's (a 10, 12 or 14 bit sensor
/// in 16-bit samples, or shifted up into them).
fn at_sensor_ceiling<T: Sample>(top: f32) -> bool {
    f64::from(top) >= 0.98 * T::MAX || [1023u32, 4095, 16383, 65472, 65520, 65532].contains(&(top as u32))
}

/// The median spacing of neighbouring chips along the rows (the centres
/// of consecutive runs in rows of three runs or more), pixels; `None`
/// without such rows.
fn chip_pitch(runs: &[(u32, u32, u32)]) -> Option<f64> {
    let mut gaps: Vec<f64> = Vec::new();
    for row_runs in runs.chunk_by(|p, q| p.0 == q.0).filter(|r| r.len() >= 3) {
        for w in row_runs.windows(2) {
            gaps.push(0.5 * f64::from(w[1].1 + w[1].2) - 0.5 * f64::from(w[0].1 + w[0].2));
        }
    }
    if gaps.is_empty() {
        return None;
    }
    let mid = gaps.len() / 2;
    gaps.select_nth_unstable_by(mid, f64::total_cmp);
    Some(gaps[mid])
}

/// The mean of a row's dimmer samples, its tenth to its fortieth
/// percentile (`sorted[n / 10..2 n / 5]`), whatever their order.
fn dimmer_mean(samples: &mut [u32]) -> Option<f64> {
    let n = samples.len();
    sorted_mean(samples, n / 10, 2 * n / 5)
}

/// The mean of `sorted[lo..hi]`, whatever the samples' order (`None` for
/// an empty or impossible range).
fn sorted_mean(samples: &mut [u32], lo: usize, hi: usize) -> Option<f64> {
    if hi <= lo || hi > samples.len() {
        return None;
    }
    samples.select_nth_unstable(lo);
    let rest = &mut samples[lo..];
    rest.select_nth_unstable(hi - lo - 1);
    Some(rest[..hi - lo].iter().map(|&v| f64::from(v)).sum::<f64>() / (hi - lo) as f64)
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
#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn the_row_ends_along_the_hull_and_a_rectangle_s_distance() {
        // A square's sides with points inside: only those on the sides stay.
        let mut pts: Vec<Vector2<f64>> = (0..=10)
            .flat_map(|i| {
                let t = f64::from(i);
                [
                    Vector2::new(t, 0.0),
                    Vector2::new(t, 10.0),
                    Vector2::new(0.0, t),
                    Vector2::new(10.0, t),
                ]
            })
            .collect();
        let sides = pts.len();
        pts.extend([Vector2::new(5.0, 5.0), Vector2::new(2.0, 8.0), Vector2::new(9.0, 1.0)]);
        let kept = on_hull(&pts, &vlp_geom::hull::convex_hull(&pts), 0.5);
        assert_eq!(kept.len(), sides);
        assert!(!kept.contains(&Vector2::new(9.0, 1.0)));
        let r = RectangleFit {
            centre: Vector2::new(0.0, 0.0),
            half: [4.0, 2.0],
            angle: std::f64::consts::FRAC_PI_2,
            centre_sigma: Vector2::zeros(),
            rms: 0.0,
            inliers: 0,
            side_rows: [0.0; 4],
        };
        // Its length along v: (0, 4) on an end, (3, 0) 1 px out, (1, 0)
        // 1 px in, (5, 7) past the corner (2, 4).
        assert!(rectangle_distance(&r, &Vector2::new(0.0, 4.0)).abs() < 1e-12);
        assert!((rectangle_distance(&r, &Vector2::new(3.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((rectangle_distance(&r, &Vector2::new(1.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((rectangle_distance(&r, &Vector2::new(5.0, 7.0)) - 18f64.sqrt()).abs() < 1e-12);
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
    /// A 64-pixel row of a 16-bit frame, background 1000, the rest as given.
    fn one_row(lit: impl Fn(u32) -> u16) -> Image<u16> {
        Image::from_vec(64, 1, (0..64).map(|x| lit(x).max(1000)).collect()).unwrap()
    }

    #[test]
    fn an_edge_is_read_only_against_a_darker_outside() {
        // A plain lit run, 20..=40 at 30000: its edges at 20 and 41.
        let img = one_row(|x| if (20..=40).contains(&x) { 30_000 } else { 0 });
        let win = Window::new(&img, [0, 0, 63, 0], 0);
        let row = LitRow {
            y: 0,
            a: 20,
            b: 40,
            level: 30_000.0,
        };
        let e = win.edges(std::slice::from_ref(&row), 0.0, 1000.0, None, Some(f32::INFINITY));
        let xs: Vec<f64> = e.points.iter().map(|p| p.x).collect();
        assert!(
            xs.len() == 2 && (xs[0] - 19.5).abs() < 1e-9 && (xs[1] - 40.5).abs() < 1e-9,
            "{xs:?}"
        );
        // A diffuser's row, twice as bright in its middle as at its rim:
        // each edge is read against the level just inside it, not against
        // the row's mean (which put them a pixel inside).
        let img = one_row(|x| match x {
            20..=25 | 35..=40 => 20_000,
            26..=34 => 40_000,
            _ => 0,
        });
        let win = Window::new(&img, [0, 0, 63, 0], 0);
        let diffuse = LitRow { level: 29_000.0, ..row };
        let e = win.edges(std::slice::from_ref(&diffuse), 0.0, 1000.0, None, Some(f32::INFINITY));
        let xs: Vec<f64> = e.points.iter().map(|p| p.x).collect();
        assert!(
            xs.len() == 2 && (xs[0] - 19.5).abs() < 1e-9 && (xs[1] - 40.5).abs() < 1e-9,
            "{xs:?}"
        );
        // A run dimmer in its middle than at its ends, beside a neighbour's
        // glow brighter than its level (the rows of a diffuse fixture cut
        // obliquely): the area measures no edge. Read against the glow it
        // once put the right edge 61 000 px away.
        let img = one_row(|x| match x {
            20..=22 | 38..=40 => 60_000,
            23..=37 => 20_000,
            44..=50 | 10..=16 => 35_000,
            _ => 0,
        });
        let win = Window::new(&img, [0, 0, 63, 0], 0);
        let row = LitRow { level: 20_000.0, ..row };
        let e = win.edges(std::slice::from_ref(&row), 0.0, 1000.0, None, Some(f32::INFINITY));
        assert!(e.points.is_empty(), "{:?}", e.points);
    }

    #[test]
    fn a_rim_below_the_threshold_is_found_outside_the_run() {
        // A diffuser's far end, dimmed by vignetting: a glow, the rim's
        // step at 12, then the interior rising slowly to the right; the
        // threshold (9000) is crossed only at 24.
        let far_end = |x: u32| match x {
            0..=8 => 1000,
            9..=11 => 1300 + 100 * (x - 9) as u16,
            12..=40 => 6000 + 250 * (x - 12) as u16,
            _ => 13_000,
        };
        let img = one_row(far_end);
        let win = Window::new(&img, [0, 0, 63, 0], 0);
        assert_eq!(win.rim(0, 24, false, 1000.0, 12_000.0), 12);
        let row = LitRow {
            y: 0,
            a: 24,
            b: 63,
            level: 12_000.0,
        };
        let e = win.edges(std::slice::from_ref(&row), 0.0, 1000.0, None, Some(f32::INFINITY));
        assert!(
            e.points.first().is_some_and(|p| (p.x - 11.5).abs() < 0.75),
            "the far end read at the rim: {:?}",
            e.points
        );
        // A hard edge's run ends at it, a speck outside it or the
        // ceiling's noise move nothing.
        let hard = one_row(|x| match x {
            5 => 30_000,
            7 | 9 | 13 => 1100,
            20..=40 => 30_000,
            _ => 0,
        });
        let win = Window::new(&hard, [0, 0, 63, 0], 0);
        assert_eq!(win.rim(0, 20, false, 1000.0, 30_000.0), 20);
        assert_eq!(win.rim(0, 40, true, 1000.0, 30_000.0), 40);
    }

    #[test]
    fn chips_spacing_is_the_median_of_neighbouring_runs() {
        // Chips 4 px wide every 8 px in two rows; a row of one run says
        // nothing.
        let mut runs: Vec<(u32, u32, u32)> = (0..6).map(|k| (3, 100 + 8 * k, 103 + 8 * k)).collect();
        runs.extend((0..4).map(|k| (4, 104 + 8 * k, 107 + 8 * k)));
        runs.push((5, 100, 160));
        assert_eq!(chip_pitch(&runs), Some(8.0));
        assert_eq!(chip_pitch(&[(0, 1, 50)]), None);
    }

    #[test]
    fn a_trimmed_mean_of_nothing_left_is_none() {
        assert_eq!(trimmed_mean(&mut [], 0), None);
        assert_eq!(trimmed_mean(&mut [3, 4], 1), None);
        assert_eq!(trimmed_mean(&mut [3, 9, 4], 1), Some(4.0));
    }
}
