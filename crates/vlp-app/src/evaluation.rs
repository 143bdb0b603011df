//! Scoring against a scenario: its truth, its lamps' true tones, and the
//! pipeline run over its frames in parallel, each frame timed.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use vlp_core::record::FrameRecord;
use vlp_core::{CameraInfo, FrameTruth};
use vlp_eval::LocatedFrame;
use vlp_pipeline::Locator;

use crate::AppError;

/// A scenario folder as `vlp eval` reads it.
pub struct ScenarioFiles {
    /// The folder (the truth file's, when a file was given).
    pub dir: PathBuf,
    /// Each frame's truth, in the file's order.
    pub truth: Vec<FrameTruth>,
    /// The frames' size from the folder's `camera.yaml`, if it reads.
    pub frame_size: Option<(u32, u32)>,
    /// Each lamp's true tone (frequency, duty) from the folder's
    /// `scenario.toml`; empty without one.
    pub true_tones: HashMap<u16, (f64, f64)>,
}

impl ScenarioFiles {
    /// Reads a scenario folder, or its `truth.jsonl`.
    pub fn load(path: &Path) -> Result<Self, AppError> {
        let (dir, truth_path) = if path.is_dir() {
            (path.to_path_buf(), path.join("truth.jsonl"))
        } else {
            (
                path.parent().unwrap_or(Path::new(".")).to_path_buf(),
                path.to_path_buf(),
            )
        };
        let text = std::fs::read_to_string(&truth_path).map_err(|source| AppError::Io {
            path: truth_path.clone(),
            source,
        })?;
        let truth = FrameTruth::parse_jsonl(&text, &truth_path)?;
        if truth.is_empty() {
            return Err(AppError::NoFrames { file: truth_path });
        }
        let frame_size = CameraInfo::load(dir.join("camera.yaml"))
            .ok()
            .map(|c| (c.width, c.height));
        // The real tones are the simulator's to know: the scenario that made
        // the folder regenerates them.
        let true_tones = vlp_sim::ScenarioSpec::load(dir.join("scenario.toml"))
            .and_then(|spec| spec.resolve())
            .map(|s| {
                s.spec
                    .map
                    .lamps()
                    .iter()
                    .zip(&s.true_tones)
                    .map(|(l, &t)| (l.id, t))
                    .collect()
            })
            .unwrap_or_default();
        Ok(Self {
            dir,
            truth,
            frame_size,
            true_tones,
        })
    }

    /// Each frame of the truth located by `locator` (a clone a worker of
    /// `pool`), in the truth's order, timed from reading its file.
    pub fn locate_all(
        &self,
        locator: &Locator,
        limits: &vlp_io::ReadLimits,
        pool: &rayon::ThreadPool,
    ) -> Vec<LocatedFrame> {
        pool.install(|| {
            self.truth
                .par_iter()
                .map_init(
                    || locator.clone(),
                    |loc, t| {
                        let path = self.dir.join(&t.image);
                        let t0 = Instant::now();
                        let outcome = vlp_io::read_frame_with(&path, limits)
                            .map_err(|e| e.to_string())
                            .and_then(|f| loc.locate(&f).map_err(|e| e.to_string()));
                        let mut record = match outcome {
                            Ok(l) => l.record(t.image.as_str()),
                            Err(e) => FrameRecord::failed(t.image.as_str(), e),
                        };
                        record.time_s = Some(t0.elapsed().as_secs_f64());
                        LocatedFrame::from(record)
                    },
                )
                .collect()
        })
    }

    /// `results` scored against the truth under `label`, with the lamps'
    /// readings against their true points and tones.
    pub fn score(&self, label: &str, results: &[LocatedFrame]) -> Result<vlp_eval::Score, vlp_eval::EvalError> {
        let mut score = vlp_eval::score(label, &self.truth, results, self.frame_size)?;
        score.readings = vlp_eval::lamp_readings(&self.truth, results, &self.true_tones);
        Ok(score)
    }
}
