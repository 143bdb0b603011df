//! Commissioning an installation's real tones: recordings read frame by
//! frame into a [`ToneSurvey`], and the measured map with what it found,
//! lamp by lamp.

use std::path::PathBuf;

use vlp_core::{CameraInfo, LampMap};
use vlp_pipeline::measure::{FrameOutcome, KnownPlace, LampTone, MeasureConfig, ToneSurvey};

use crate::AppError;

/// What a survey of recordings found.
pub struct Survey {
    /// Frames whose lamps were read (identified or not).
    pub frames_read: usize,
    /// Frames that could not be read or had no pose to identify lamps by.
    pub frames_skipped: usize,
    /// Each lamp's measured tone, for the lamps identified.
    pub tones: Vec<LampTone>,
    /// The map with the measured tones and the tolerances they justify.
    pub measured: LampMap,
    /// Readings a lamp needed for its tone to be written.
    pub min_readings: usize,
}

/// Reads each frame file within `limits` and surveys its lamps, identified
/// by the pose of its recognised lamps or by the layout at `place`. What
/// happens to each frame (unreadable, skipped and why, no lamp
/// identified) goes to `log`; the run goes on.
pub fn survey_files(
    map: &LampMap,
    camera: &CameraInfo,
    limits: &vlp_io::ReadLimits,
    files: &[PathBuf],
    place: Option<KnownPlace>,
    cfg: MeasureConfig,
    log: &dyn Fn(&str),
) -> Result<Survey, AppError> {
    let mut locator = vlp_pipeline::Locator::new(map.clone(), camera, vlp_pipeline::LocatorConfig::new(camera, map))
        .map_err(AppError::Locator)?;
    let mut survey = ToneSurvey::new(cfg);
    let (mut read, mut skipped) = (0usize, 0usize);
    for f in files {
        let frame = match vlp_io::read_frame_with(f, limits) {
            Ok(frame) => frame,
            Err(e) => {
                log(&e.to_string());
                skipped += 1;
                continue;
            }
        };
        let outcome = survey
            .add_frame(&mut locator, &frame, place)
            .map_err(|source| AppError::Frame {
                file: f.clone(),
                source,
            })?;
        match outcome {
            FrameOutcome::Read(ids) => {
                read += 1;
                if ids.is_empty() {
                    log(&format!("{}: no lamp identified", f.display()));
                }
            }
            FrameOutcome::Skipped(why) => {
                skipped += 1;
                log(&format!("{}: skipped: {why}", f.display()));
            }
        }
    }
    Ok(Survey {
        frames_read: read,
        frames_skipped: skipped,
        tones: survey.tones(),
        measured: survey.measured_map(map)?,
        min_readings: survey.config().min_readings.max(1),
    })
}

impl Survey {
    /// One line a lamp of `map`: its measured tone against the map's, the
    /// readings and the band written, or that it was never identified.
    pub fn lamp_lines(&self, map: &LampMap) -> Vec<String> {
        let mut lines = Vec::new();
        for l in map.lamps() {
            let Some((f0, d0)) = l.tone_params() else { continue };
            lines.push(match (self.tones.iter().find(|t| t.id == l.id), self.measured.get(l.id)) {
                (Some(t), Some(m)) => {
                    let band = self.measured.tolerance_of(m);
                    let set_aside = if t.rejected > 0 {
                        format!(" ({} set aside, off the others)", t.rejected)
                    } else {
                        String::new()
                    };
                    let outcome = if t.readings >= self.min_readings {
                        format!("band +-{:.2} %, +-{:.3}", 100.0 * band.frequency, band.duty)
                    } else {
                        format!("fewer than {}: its tone is the map's", self.min_readings)
                    };
                    format!(
                        "lamp {}: {:.1} Hz +- {:.1} ({:+.2} % off {f0} Hz), duty {:.4} +- {:.4} ({:+.4} off {d0}), {} reading(s){set_aside}; {outcome}",
                        l.id,
                        t.frequency_hz,
                        t.frequency_sigma_hz,
                        100.0 * (t.frequency_hz / f0 - 1.0),
                        t.duty,
                        t.duty_sigma,
                        t.duty - d0,
                        t.readings,
                    )
                }
                _ => format!("lamp {}: never identified: its tone is the map's", l.id),
            });
        }
        lines
    }

    /// The pairs of lamps (ids) whose measured bands overlap.
    pub fn overlapping_bands(&self) -> Vec<(u16, u16)> {
        let lamps = self.measured.lamps();
        let mut pairs = Vec::new();
        for (i, a) in lamps.iter().enumerate() {
            for b in &lamps[i + 1..] {
                if self.measured.bands_overlap(a, b) {
                    pairs.push((a.id, b.id));
                }
            }
        }
        pairs
    }
}
