//! Frames of a sequence, with the lamps tracked between them (the seed's
//! §IV-B): a full-frame detection finds and recognises the lamps, then each
//! lamp's window is followed by a [`RoiTrack`] (CamShift and a Kalman
//! filter) and only that window is analysed in the next frames.
//!
//! Identity belongs to the track: a tracked lamp is not recognised again,
//! its identity is confirmed by its stripes (the period fitted in its
//! window must agree with its lamp's tone), and re-recognised by the full
//! recogniser only when they disagree. A track whose lamp is named as
//! another lamp ends; it never takes on the other identity. A full-frame
//! detection runs at the start, when fewer
//! than two whole lamps are tracked, when a tracked frame cannot be
//! located, and at least every [`TrackingConfig::redetect_every`] frames.
//! Between detections, a lamp of the map that the last pose puts in view
//! and no track follows (one entering the frame) is looked for in a window
//! where it should appear, and tracked once its stripes show its tone: it
//! is found in the first frame that shows enough of it, and at the latest
//! at the next full detection.

use std::time::{Duration, Instant};

use nalgebra::Vector2;
use vlp_core::{Frame, Image};
use vlp_recognize::Recognition;
use vlp_vision::{LampRegion, RoiConfig, RoiTrack, Sample, StripeHint};

use crate::{Found, LocateError, Located, Locator, RecognisedLed, UnknownRegion};

/// Settings of the tracking locator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingConfig {
    /// The ROI tracker.
    pub roi: RoiConfig,
    /// A full-frame detection at least every this many frames.
    pub redetect_every: u32,
    /// A tracked lamp's frequency is confirmed within this fraction of its
    /// tone...
    pub confirm_tolerance: f64,
    /// ...plus this many standard deviations of the measured frequency.
    pub confirm_sigmas: f64,
    /// A tracked centre farther than this many sigmas from the filter's
    /// prediction is another lamp or a glint, not the tracked one.
    pub gate_sigmas: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            roi: RoiConfig::default(),
            redetect_every: 10,
            confirm_tolerance: 0.02,
            confirm_sigmas: 4.0,
            gate_sigmas: 5.0,
        }
    }
}

/// How a frame's lamps were found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameMode {
    /// A full-frame detection and recognition.
    Detected,
    /// The tracked windows alone.
    Tracked,
}

impl FrameMode {
    /// `"detected"` or `"tracked"`.
    pub fn as_str(self) -> &'static str {
        match self {
            FrameMode::Detected => "detected",
            FrameMode::Tracked => "tracked",
        }
    }
}

/// A lamp followed in this frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedLamp {
    /// Track number (unique over the sequence; a lamp lost and found
    /// again gets a new one).
    pub track: u64,
    /// LED-ID of the track.
    pub id: u16,
    /// Centre, distorted pixels.
    pub centre_px: Vector2<f64>,
    /// Bhattacharyya coefficient of this frame's CamShift window (`None`
    /// on a detected frame).
    pub bhattacharyya: Option<f64>,
    /// Frames since the track started.
    pub age: u32,
}

/// One frame of a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackedFrame {
    /// The pose, or why there is none.
    pub result: Result<Located, LocateError>,
    /// How the lamps were found.
    pub mode: FrameMode,
    /// The lamps tracked after this frame.
    pub lamps: Vec<TrackedLamp>,
    /// Tracks that ended in this frame, with the reason.
    pub ended: Vec<EndedTrack>,
}

/// A track that ended.
#[derive(Debug, Clone, PartialEq)]
pub struct EndedTrack {
    /// Track number.
    pub track: u64,
    /// Its LED-ID.
    pub id: u16,
    /// Why it ended.
    pub reason: String,
}

#[derive(Debug, Clone)]
struct Track {
    roi: RoiTrack,
    track: u64,
    id: u16,
    confidence: f64,
    hint: Option<StripeHint>,
    age: u32,
    rho: Option<f64>,
}

/// The locator for a sequence of frames of one camera.
#[derive(Debug, Clone)]
pub struct TrackingLocator {
    locator: Locator,
    cfg: TrackingConfig,
    tracks: Vec<Track>,
    next_track: u64,
    since_detect: u32,
    force_detect: bool,
    /// The last pose, for where lamps not yet tracked should appear.
    last_pose: Option<vlp_geom::PoseSolution>,
}

fn ended_track(t: &Track, reason: impl Into<String>) -> EndedTrack {
    EndedTrack {
        track: t.track,
        id: t.id,
        reason: reason.into(),
    }
}

/// The region closest to `centre_px`.
fn nearest(regions: impl IntoIterator<Item = LampRegion>, centre_px: Vector2<f64>) -> Option<LampRegion> {
    regions.into_iter().min_by(|a, b| {
        (a.centre_px - centre_px)
            .norm()
            .total_cmp(&(b.centre_px - centre_px).norm())
    })
}

fn hint_of(region: &LampRegion) -> Option<StripeHint> {
    let s = &region.stripes;
    (s.period_rows.is_finite() && s.period_rows > 2.0).then_some(StripeHint {
        period_rows: s.period_rows,
        duty: s.duty.clamp(0.05, 0.95),
        envelope: s.envelope,
    })
}

impl TrackingLocator {
    /// A tracking locator around a frame-by-frame one.
    pub fn new(locator: Locator, cfg: TrackingConfig) -> Result<Self, LocateError> {
        cfg.roi.validate().map_err(|e| LocateError::Config(e.to_string()))?;
        if cfg.redetect_every == 0 {
            return Err(LocateError::Config("redetect_every must be at least 1".into()));
        }
        for (name, v) in [
            ("confirm_tolerance", cfg.confirm_tolerance),
            ("confirm_sigmas", cfg.confirm_sigmas),
            ("gate_sigmas", cfg.gate_sigmas),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(LocateError::Config(format!(
                    "tracking setting {name} = {v} must be > 0"
                )));
            }
        }
        Ok(Self {
            locator,
            cfg,
            tracks: Vec::new(),
            next_track: 0,
            since_detect: 0,
            force_detect: true,
            last_pose: None,
        })
    }

    /// The frame-by-frame locator inside.
    pub fn locator(&self) -> &Locator {
        &self.locator
    }

    /// The frame-by-frame locator inside (to set the camera's motion).
    pub fn locator_mut(&mut self) -> &mut Locator {
        &mut self.locator
    }

    /// Locates from now on with `locator` (a new version of the map): its
    /// tracks, which name the old map's lamps, are forgotten as by
    /// [`TrackingLocator::reset`]; the settings stay.
    pub fn replace_locator(&mut self, locator: Locator) {
        self.locator = locator;
        self.reset();
    }

    /// Forgets every track and the last pose: the next frame is a full
    /// detection, as after [`TrackingLocator::new`] (track numbers go on,
    /// so that none is given twice).
    pub fn reset(&mut self) {
        self.tracks.clear();
        self.since_detect = 0;
        self.force_detect = true;
        self.last_pose = None;
    }

    /// Locates the next frame of the sequence, taken at `t_s` seconds.
    pub fn process(&mut self, frame: &Frame, t_s: f64) -> TrackedFrame {
        match frame {
            Frame::Gray8(img) => self.process_image(frame, img, t_s),
            Frame::Gray16(img) => self.process_image(frame, img, t_s),
        }
    }

    fn process_image<T: Sample>(&mut self, frame: &Frame, img: &Image<T>, t_s: f64) -> TrackedFrame {
        let due = self.since_detect + 1 >= self.cfg.redetect_every;
        if self.force_detect || due || self.tracks.len() < 2 {
            return self.detect_frame(frame, img, t_s, Vec::new());
        }
        let t0 = Instant::now();
        let (mut leds, mut regions, ended) = self.follow(img, t_s);
        self.seed(img, t_s, &mut leds, &mut regions);
        let track_time = t0.elapsed();
        // Lamps cut by the border fix the pose less well than the frame's
        // full search would: without two whole lamps the frame is searched.
        // So it is where a lamp was lost and fewer than three are left: two
        // lamps fit any motion correction exactly, and a wrong one (after a
        // jump, the robot turned on the spot) would pass unseen.
        let whole = regions.iter().filter(|r| !r.clipped).count();
        if whole < 2 || (!ended.is_empty() && regions.len() < 3) {
            return self.detect_frame(frame, img, t_s, ended);
        }
        let refs: Vec<&LampRegion> = regions.iter().collect();
        let result = self.locator.locate_recognised(
            leds,
            &refs,
            Vec::new(),
            Found {
                regions: regions.len(),
                rejected: 0,
            },
            track_time,
            Duration::ZERO,
        );
        match result {
            Ok(located) if located.rejected.is_empty() => {
                self.since_detect += 1;
                self.last_pose = Some(located.pose.clone());
                TrackedFrame {
                    result: Ok(located),
                    mode: FrameMode::Tracked,
                    lamps: self.lamps(),
                    ended,
                }
            }
            // A tracked frame that cannot be located, or whose lamps
            // disagree: the whole frame is searched again at once, so
            // that losing a track never costs a frame.
            _ => self.detect_frame(frame, img, t_s, ended),
        }
    }

    /// Follows every track into this frame: the recognised lamps with their
    /// regions, and the tracks that ended.
    fn follow<T: Sample>(
        &mut self,
        img: &Image<T>,
        t_s: f64,
    ) -> (Vec<RecognisedLed>, Vec<LampRegion>, Vec<EndedTrack>) {
        let (mut leds, mut regions, mut ended) = (Vec::new(), Vec::new(), Vec::new());
        let (w, h) = (img.width(), img.height());
        let mut kept = Vec::with_capacity(self.tracks.len());
        for mut tr in std::mem::take(&mut self.tracks) {
            tr.roi.predict(t_s);
            let Some(cs) = tr.roi.camshift(img) else {
                ended.push(ended_track(&tr, "CamShift lost the lamp (window unlike the lamp)"));
                continue;
            };
            tr.rho = Some(cs.bhattacharyya);
            let window = tr.roi.window(w, h);
            let found = match self.locator.detector().analyze_window(img, window, tr.hint) {
                Ok(found) => found,
                Err(reason) => {
                    ended.push(ended_track(&tr, format!("no lamp in its window: {reason}")));
                    continue;
                }
            };
            let Some(region) = found
                .into_iter()
                .map(|r| (tr.roi.distance(r.centre_px, r.centre_sigma_px), r))
                .filter(|(d, _)| *d <= self.cfg.gate_sigmas)
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, r)| r)
            else {
                ended.push(ended_track(&tr, "the lamp in its window is not where it was heading"));
                continue;
            };
            let mut region = region;
            if !self.confirms(&region, tr.id) {
                // The stripes disagree with the track's lamp: the window is
                // read afresh (the free stripe fit, which the recognisers
                // know), and the full recogniser decides; the track never
                // changes identity.
                let centre = region.centre_px;
                let Some(fresh) = self
                    .locator
                    .detector()
                    .analyze_window(img, window, None)
                    .ok()
                    .and_then(|f| nearest(f, centre))
                else {
                    ended.push(ended_track(&tr, "its window no longer reads as a lamp"));
                    continue;
                };
                region = fresh;
            }
            if !self.confirms(&region, tr.id) {
                match self.locator.classifier().classify(&region) {
                    Recognition::Lamp { id, .. } if id == tr.id => {}
                    Recognition::Lamp { id, .. } => {
                        ended.push(ended_track(&tr, format!("its stripes now read as lamp {id}")));
                        continue;
                    }
                    Recognition::Unknown { reason } => {
                        ended.push(ended_track(&tr, format!("its stripes no longer read as it: {reason}")));
                        continue;
                    }
                }
            }
            tr.roi.correct(&region);
            tr.hint = hint_of(&region).or(tr.hint);
            tr.age += 1;
            leds.push(RecognisedLed::from_region(
                tr.id,
                tr.confidence,
                &region,
                self.locator.line_time_s(),
            ));
            regions.push(region);
            kept.push(tr);
        }
        self.tracks = kept;
        (leds, regions, ended)
    }

    /// Looks for the map's lamps that the last pose puts in view but no
    /// track follows (a lamp entering the frame): each is searched in a
    /// window around where it should appear, with its tone as the stripe
    /// hint, and tracked when a lamp there shows that tone. A lamp is thus
    /// found in the first frame it shows enough of itself, not at the next
    /// full detection.
    fn seed<T: Sample>(
        &mut self,
        img: &Image<T>,
        t_s: f64,
        leds: &mut Vec<RecognisedLed>,
        regions: &mut Vec<LampRegion>,
    ) {
        let Some(pose) = self.last_pose.clone() else { return };
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let line_time = self.locator.line_time_s();
        // The pose is a frame old: the lamps tracked into this frame say
        // how far the image moved since (at 2 to 5 frames/s, a walking
        // robot's ceiling moves further than a lamp's radius per frame).
        let moved: Vec<Vector2<f64>> = leds
            .iter()
            .filter_map(|l| Some(l.centre_px - self.locator.project_lamp(&pose, l.id)?.0))
            .collect();
        let shift = match moved.len() {
            0 => Vector2::zeros(),
            n => moved.iter().sum::<Vector2<f64>>() / n as f64,
        };
        let ids: Vec<u16> = self.locator.map().lamps().iter().map(|l| l.id).collect();
        for id in ids {
            if self.tracks.iter().any(|t| t.id == id) {
                continue;
            }
            let Some((c, r)) = self.locator.project_lamp(&pose, id) else {
                continue;
            };
            let c = c + shift;
            // The lamp's disk must show at least half its radius inside.
            if !(r.is_finite() && r >= 2.0)
                || c.x < -0.5 * r
                || c.y < -0.5 * r
                || c.x > w - 1.0 + 0.5 * r
                || c.y > h - 1.0 + 0.5 * r
            {
                continue;
            }
            // A margin for the motion's error (a turn moves the image's
            // edges more than its centre).
            let a = 1.3 * r + 12.0;
            let clamp = |v: f64, hi: f64| v.clamp(0.0, hi - 1.0) as u32;
            let window = [
                clamp(c.x - a, w),
                clamp(c.y - a, h),
                clamp(c.x + a, w),
                clamp(c.y + a, h),
            ];
            if window[0] >= window[2] || window[1] >= window[3] {
                continue;
            }
            let Some(lamp) = self.locator.map().get(id) else {
                continue;
            };
            let hint = lamp.tone_params().map(|(tone, duty)| StripeHint {
                period_rows: 1.0 / (tone * line_time),
                duty,
                envelope: [0.0; vlp_vision::stripes::ENVELOPE_TERMS],
            });
            let Ok(found) = self.locator.detector().analyze_window(img, window, hint) else {
                continue;
            };
            let near = found
                .into_iter()
                .filter(|g| (g.centre_px - c).norm() < 0.5 * r + 12.0 && self.confirms(g, id));
            let Some(region) = nearest(near, c) else {
                continue;
            };
            let Ok(roi) = RoiTrack::new(self.cfg.roi, img, &region, t_s) else {
                continue;
            };
            self.next_track += 1;
            self.tracks.push(Track {
                roi,
                track: self.next_track,
                id,
                confidence: 1.0,
                hint: hint_of(&region),
                age: 0,
                rho: None,
            });
            leds.push(RecognisedLed::from_region(id, 1.0, &region, self.locator.line_time_s()));
            regions.push(region);
        }
    }

    /// Whether a region's stripes agree with lamp `id`'s tone.
    fn confirms(&self, region: &LampRegion, id: u16) -> bool {
        let Some(lamp) = self.locator.map().get(id) else {
            return false;
        };
        let line_time_s = self.locator.line_time_s();
        let Some((tone, _)) = lamp.tone_params() else {
            // A coded lamp is confirmed by its frame spelling its ID.
            return lamp.code_params().is_some_and(|(rate, bits)| {
                vlp_recognize::code::decode_profile(
                    &region.profile,
                    region.stripe_config.exposure_rows,
                    1.0 / (rate * line_time_s),
                    bits,
                )
                .is_ok_and(|d| d.id == u32::from(id))
            });
        };
        let f = region.stripes.frequency_hz(line_time_s);
        let sigma = region.stripes.frequency_sigma_hz(line_time_s);
        let gate = self.cfg.confirm_tolerance * tone + self.cfg.confirm_sigmas * sigma;
        f.is_finite() && (f - tone).abs() <= gate
    }

    /// A full-frame detection: the lamps are recognised afresh and the
    /// tracks restarted on them (a lamp tracked before keeps its track
    /// number and its image velocity).
    fn detect_frame<T: Sample>(
        &mut self,
        frame: &Frame,
        img: &Image<T>,
        t_s: f64,
        mut ended: Vec<EndedTrack>,
    ) -> TrackedFrame {
        self.since_detect = 0;
        self.force_detect = false;
        let t0 = Instant::now();
        let det = match self.locator.detect(frame) {
            Ok(det) => det,
            Err(e) => {
                for tr in self.tracks.drain(..) {
                    ended.push(ended_track(&tr, format!("frame refused: {e}")));
                }
                self.force_detect = true;
                return TrackedFrame {
                    result: Err(e.into()),
                    mode: FrameMode::Detected,
                    lamps: Vec::new(),
                    ended,
                };
            }
        };
        let detect_time = t0.elapsed();
        let t1 = Instant::now();
        let (leds, regions, unknown): (Vec<RecognisedLed>, Vec<&LampRegion>, Vec<UnknownRegion>) =
            self.locator.recognise(&det.regions);
        let recognize_time = t1.elapsed();
        let mut old = std::mem::take(&mut self.tracks);
        for tr in &mut old {
            tr.roi.predict(t_s);
        }
        let mut tracks = Vec::with_capacity(leds.len());
        for (led, region) in leds.iter().zip(&regions) {
            let Ok(mut roi) = RoiTrack::new(self.cfg.roi, img, region, t_s) else {
                continue;
            };
            let previous = old.iter().position(|o| o.id == led.id);
            let (track, age) = match previous {
                // The same lamp where its track was heading: the same track.
                Some(k) if old[k].roi.distance(region.centre_px, region.centre_sigma_px) <= self.cfg.gate_sigmas => {
                    let o = old.swap_remove(k);
                    roi.set_velocity_from(&o.roi);
                    (o.track, o.age + 1)
                }
                _ => {
                    self.next_track += 1;
                    (self.next_track, 0)
                }
            };
            tracks.push(Track {
                roi,
                track,
                id: led.id,
                confidence: led.confidence,
                hint: hint_of(region),
                age,
                rho: None,
            });
        }
        for o in old {
            ended.push(ended_track(&o, "not found where the full frame was searched"));
        }
        let result = self.locator.locate_recognised(
            leds,
            &regions,
            unknown,
            Found {
                regions: det.regions.len(),
                rejected: det.rejected.len(),
            },
            detect_time,
            recognize_time,
        );
        // Lamps the pose rejects as inconsistent have a doubtful identity:
        // they are not tracked.
        if let Ok(located) = &result {
            tracks.retain(|t| !located.rejected.iter().any(|r| r.id == t.id));
            self.last_pose = Some(located.pose.clone());
        } else {
            self.last_pose = None;
            // No pose: nothing confirms the identities, so the next frame is
            // searched whole again.
            self.force_detect = true;
        }
        self.tracks = tracks;
        TrackedFrame {
            result,
            mode: FrameMode::Detected,
            lamps: self.lamps(),
            ended,
        }
    }

    fn lamps(&self) -> Vec<TrackedLamp> {
        self.tracks
            .iter()
            .map(|t| TrackedLamp {
                track: t.track,
                id: t.id,
                centre_px: t.roi.centre_px(),
                bhattacharyya: t.rho,
                age: t.age,
            })
            .collect()
    }
}
