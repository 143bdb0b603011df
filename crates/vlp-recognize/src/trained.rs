//! The trained recogniser: bagged decision trees over region features.
//!
//! The learner is smartcore's CART decision tree; the ensemble is a bag of
//! them (each tree fitted to a bootstrap sample of the training regions),
//! so that the share of trees voting for a lamp is a confidence. Why this
//! model: measured against a single tree and k nearest neighbours on the
//! same simulated samples (`vlp-train`'s `compare_models` example; figures
//! in the README), the bag names more held-out lamps than a single tree
//! and none wrongly (the tree: 17 of 672), because it refuses a split
//! vote; kNN gets fewer right and has no vote share to refuse on. It needs no feature scaling (the
//! features mix hertz, microseconds and logarithms), splits on "feature
//! missing" values, and predicts in microseconds.
//!
//! A region is a lamp only when (1) the trees' majority names it, (2) at
//! least `min_votes` of the trees agree, and (3) the region's measured tone
//! passes that lamp's gate (its tolerance plus three standard deviations
//! of the measurement), wherever the stripes measure a period: a region
//! whose tone is in no lamp's gate (a foreign lamp, a damaged profile) is
//! unknown whatever the trees say. Regions that were not lamps in training
//! (radiation tracks, glints) are a class of their own.

use serde::{Deserialize, Serialize};
use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::tree::decision_tree_classifier::{DecisionTreeClassifier, DecisionTreeClassifierParameters};
use vlp_core::{CameraInfo, LampMap};
use vlp_vision::LampRegion;

use crate::features::{FEATURE_NAMES, FIXED_FEATURES, features_into};
use crate::{LedClassifier, Recognition};

/// The model file's `format` value.
pub const MODEL_FORMAT: &str = "vlp-led-model";
/// The model file version this build reads and writes.
pub const MODEL_VERSION: u32 = 1;

/// One decision tree of the bag.
pub type Tree = DecisionTreeClassifier<f64, u32, DenseMatrix<f64>, Vec<u32>>;

/// Index of a feature in the vector (see [`crate::features`]).
mod ix {
    pub const TONE: usize = 1;
    pub const PERIOD_REL_SIGMA: usize = 2;
    pub const DUTY: usize = 3;
    pub const DUTY_SIGMA: usize = super::FIXED_FEATURES;
    pub const EDGE_TONE: usize = 14;
}

/// Extra features after the fixed ones and before the spectrum.
pub const EXTRA_FEATURES: [&str; 1] = ["duty_sigma"];

/// Values the gate reads that the trees do not see, after the spectrum:
/// the waveform fit's tone and period. They are kept from the trees
/// because the edges' tone is the robust one where a real lamp's
/// brightness is not flat (the fit's then drifts), and a tree would pick
/// between the two by chance on simulated lamps, where both are right.
pub const GATE_VALUES: [&str; 2] = ["fit_tone_hz", "period_rows"];

/// The camera a model was trained for: what fixes how a tone looks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraKey {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Seconds between row starts.
    pub line_time_s: f64,
    /// Seconds each row integrates.
    pub exposure_time_s: f64,
    /// Focal length (mean of fx and fy), pixels.
    pub focal_px: f64,
}

impl CameraKey {
    /// The key of a camera file.
    pub fn of(camera: &CameraInfo) -> Self {
        Self {
            width: camera.width,
            height: camera.height,
            line_time_s: camera.line_time_s,
            exposure_time_s: camera.exposure_time_s,
            focal_px: 0.5 * (camera.fx() + camera.fy()),
        }
    }

    /// The first field in which `other` differs by more than 0.5 %
    /// (sizes exactly): `(field, this, other)`.
    fn mismatch(&self, other: &Self) -> Option<(&'static str, f64, f64)> {
        let close = |a: f64, b: f64| (a - b).abs() <= 0.005 * a.abs().max(b.abs());
        if self.width != other.width {
            return Some(("image_width", f64::from(self.width), f64::from(other.width)));
        }
        if self.height != other.height {
            return Some(("image_height", f64::from(self.height), f64::from(other.height)));
        }
        for (field, a, b) in [
            ("line_time", self.line_time_s, other.line_time_s),
            ("exposure_time", self.exposure_time_s, other.exposure_time_s),
            ("focal length", self.focal_px, other.focal_px),
        ] {
            if !close(a, b) {
                return Some((field, a, b));
            }
        }
        None
    }
}

/// A lamp as the model knows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelTone {
    /// LED-ID.
    pub id: u16,
    /// Nominal frequency, hertz.
    pub frequency_hz: f64,
    /// Nominal duty.
    pub duty: f64,
}

/// How the model decides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSettings {
    /// A lamp's frequency may be off its nominal value by this fraction.
    pub frequency_tolerance: f64,
    /// A lamp's duty may be off its nominal value by this much.
    pub duty_tolerance: f64,
    /// Least share of the trees that must name the lamp.
    pub min_votes: f64,
    /// Measurement standard deviations added to each lamp's gate.
    pub sigmas: f64,
}

impl Default for ModelSettings {
    fn default() -> Self {
        Self {
            frequency_tolerance: 0.01,
            duty_tolerance: 0.04,
            min_votes: 0.7,
            sigmas: 3.0,
        }
    }
}

/// What the training saw and how the model did on regions it was not
/// fitted to.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingReport {
    /// Where the samples came from (one line each: simulated, recordings).
    pub sources: Vec<String>,
    /// Regions used to fit the trees.
    pub fitted: usize,
    /// Regions held out.
    pub held_out: usize,
    /// Held-out lamp regions identified as their lamp.
    pub held_out_identified: usize,
    /// Held-out lamp regions.
    pub held_out_lamps: usize,
    /// Held-out regions given a wrong lamp (lamps as other lamps, and
    /// non-lamps as lamps).
    pub held_out_wrong: usize,
    /// Seconds spent fitting.
    pub fit_seconds: f64,
}

/// A trained model: what a model file holds.
#[derive(Debug, Serialize, Deserialize)]
pub struct TrainedModel {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`] when written.
    pub version: u32,
    /// The map's fingerprint ([`LampMap::fingerprint`]).
    pub map_fingerprint: String,
    /// The camera it was trained for.
    pub camera: CameraKey,
    /// The map's tone lamps, in the order of the spectrum features.
    pub tones: Vec<ModelTone>,
    /// Decision settings.
    pub settings: ModelSettings,
    /// Class of each tree label: a lamp's ID, or `None` for "not a lamp".
    pub classes: Vec<Option<u16>>,
    /// Names of the features, in order.
    pub feature_names: Vec<String>,
    /// How it was trained.
    pub training: TrainingReport,
    /// The trees.
    pub trees: Vec<Tree>,
}

/// Why a model cannot be read or used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// Not JSON of a model.
    #[error("{origin}: not a vlp model file: {message}")]
    Parse {
        /// The file.
        origin: String,
        /// The parser's message.
        message: String,
    },
    /// Another program's file.
    #[error("{origin}: `format` is {found:?}, not {MODEL_FORMAT:?}")]
    Format {
        /// The file.
        origin: String,
        /// What it says.
        found: String,
    },
    /// Written by another version.
    #[error(
        "{origin}: model version {found}; this vlp reads version {MODEL_VERSION}: train the model again with `vlp train`"
    )]
    Version {
        /// The file.
        origin: String,
        /// Its version.
        found: u32,
    },
    /// Trained for another map.
    #[error(
        "{origin}: the model was trained for another lamp map (fingerprint {model}, this map's is {map}): train it for this map with `vlp train`"
    )]
    Map {
        /// The file.
        origin: String,
        /// The model's fingerprint.
        model: String,
        /// The map's.
        map: String,
    },
    /// Trained for another camera.
    #[error(
        "{origin}: the model was trained for a camera whose {field} is {model}, this camera's is {camera}: train it for this camera with `vlp train`"
    )]
    Camera {
        /// The file.
        origin: String,
        /// The field that differs.
        field: &'static str,
        /// The model's value.
        model: f64,
        /// The camera's.
        camera: f64,
    },
    /// The file's contents do not agree with themselves.
    #[error("{origin}: {message}")]
    Invalid {
        /// The file.
        origin: String,
        /// What is wrong.
        message: String,
    },
    /// Training failed.
    #[error("training: {0}")]
    Training(String),
}

/// One training region: its features and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainingSample {
    /// The feature vector ([`features_for`]).
    pub features: Vec<f64>,
    /// The lamp it is, or `None` for a region that is no lamp.
    pub lamp: Option<u16>,
}

/// How to fit the bag.
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    /// Trees in the bag.
    pub trees: usize,
    /// Deepest a tree may grow.
    pub max_depth: u16,
    /// Fewest regions in a leaf.
    pub min_samples_leaf: usize,
    /// Share of the samples held out to measure the model.
    pub held_out: f64,
    /// Seed of the bootstrap and the split.
    pub seed: u64,
    /// Decision settings written into the model.
    pub settings: ModelSettings,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            trees: 40,
            max_depth: 24,
            min_samples_leaf: 1,
            held_out: 0.2,
            seed: 1,
            settings: ModelSettings::default(),
        }
    }
}

/// The feature vector of a region for a model of these tones: the fixed
/// features, the extras, then the spectrum.
pub fn features_for(region: &LampRegion, line_time_s: f64, tones: &[ModelTone], out: &mut Vec<f64>) {
    features_into(region, line_time_s, tones.iter().map(|t| t.frequency_hz), out);
    out.insert(FIXED_FEATURES, region.stripes.duty_sigma);
    out.push(region.stripes.frequency_hz(line_time_s));
    out.push(region.stripes.period_rows);
}

/// The map's tone lamps as a model lists them.
pub fn model_tones(map: &LampMap) -> Vec<ModelTone> {
    map.lamps()
        .iter()
        .filter_map(|l| {
            let (f, d) = l.tone_params()?;
            Some(ModelTone {
                id: l.id,
                frequency_hz: f,
                duty: d,
            })
        })
        .collect()
}

/// A small deterministic generator for the bootstrap (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

impl TrainedModel {
    /// Fits a bag of trees to the samples for this map and camera, and
    /// measures it on the held-out share.
    pub fn fit(
        map: &LampMap,
        camera: &CameraInfo,
        samples: &[TrainingSample],
        cfg: &FitConfig,
        sources: Vec<String>,
    ) -> Result<Self, ModelError> {
        let tones = model_tones(map);
        let width = FIXED_FEATURES + EXTRA_FEATURES.len() + tones.len() + GATE_VALUES.len();
        if let Some(bad) = samples.iter().find(|s| s.features.len() != width) {
            return Err(ModelError::Training(format!(
                "a sample has {} features, the map's model needs {width}",
                bad.features.len()
            )));
        }
        if !(cfg.trees > 0 && cfg.held_out >= 0.0 && cfg.held_out < 0.9) {
            return Err(ModelError::Training(
                "trees must be > 0 and held_out in [0, 0.9)".into(),
            ));
        }
        let mut classes: Vec<Option<u16>> = vec![None];
        classes.extend(tones.iter().map(|t| Some(t.id)));
        let label = |lamp: Option<u16>| classes.iter().position(|c| *c == lamp);
        // The split: every sample's fate from the seed alone.
        let mut rng = SplitMix(cfg.seed ^ 0x5EED);
        let mut fit_rows: Vec<(&[f64], u32)> = Vec::new();
        let mut held: Vec<&TrainingSample> = Vec::new();
        for s in samples {
            let Some(l) = label(s.lamp) else {
                return Err(ModelError::Training(format!(
                    "a sample is labelled lamp {:?}, not in the map",
                    s.lamp
                )));
            };
            let u = (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
            if u < cfg.held_out {
                held.push(s);
            } else {
                fit_rows.push((&s.features, l as u32));
            }
        }
        let lamps_seen = fit_rows.iter().filter(|r| r.1 != 0).count();
        if lamps_seen == 0 {
            return Err(ModelError::Training("no lamp regions to learn from".into()));
        }
        let start = std::time::Instant::now();
        let params = DecisionTreeClassifierParameters::default()
            .with_max_depth(cfg.max_depth)
            .with_min_samples_leaf(cfg.min_samples_leaf.max(1));
        let fit_one = |k: usize| -> Result<Tree, ModelError> {
            let mut r = SplitMix(cfg.seed.wrapping_mul(0x1000_0000_01B3).wrapping_add(k as u64));
            let n = fit_rows.len();
            let mut x: Vec<Vec<f64>> = Vec::with_capacity(n);
            let mut y: Vec<u32> = Vec::with_capacity(n);
            for _ in 0..n {
                let (f, l) = fit_rows[r.below(n)];
                x.push(f[..width - GATE_VALUES.len()].to_vec());
                y.push(l);
            }
            let x = DenseMatrix::from_2d_vec(&x).map_err(|e| ModelError::Training(e.to_string()))?;
            let mut p = params.clone();
            p.seed = Some(cfg.seed.wrapping_add(k as u64));
            Tree::fit(&x, &y, p).map_err(|e| ModelError::Training(e.to_string()))
        };
        use rayon::prelude::*;
        let trees = (0..cfg.trees)
            .into_par_iter()
            .map(fit_one)
            .collect::<Result<Vec<_>, _>>()?;
        let fit_seconds = start.elapsed().as_secs_f64();
        let mut feature_names: Vec<String> = FEATURE_NAMES.iter().map(|s| (*s).to_owned()).collect();
        feature_names.extend(EXTRA_FEATURES.iter().map(|s| (*s).to_owned()));
        feature_names.extend(tones.iter().map(|t| format!("power_at_{}_hz", t.frequency_hz)));
        feature_names.extend(GATE_VALUES.iter().map(|s| (*s).to_owned()));
        let mut model = Self {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            map_fingerprint: map.fingerprint(),
            camera: CameraKey::of(camera),
            tones,
            settings: cfg.settings.clone(),
            classes,
            feature_names,
            training: TrainingReport {
                sources,
                fitted: fit_rows.len(),
                held_out: held.len(),
                fit_seconds,
                ..TrainingReport::default()
            },
            trees,
        };
        let (mut identified, mut lamps, mut wrong) = (0, 0, 0);
        for s in &held {
            let verdict = model.decide(&s.features);
            if s.lamp.is_some() {
                lamps += 1;
            }
            match verdict {
                Ok((id, _)) if Some(id) == s.lamp => identified += 1,
                Ok(_) => wrong += 1,
                Err(_) => {}
            }
        }
        model.training.held_out_identified = identified;
        model.training.held_out_lamps = lamps;
        model.training.held_out_wrong = wrong;
        Ok(model)
    }

    /// The model as JSON.
    pub fn to_json(&self) -> Result<String, ModelError> {
        serde_json::to_string(self).map_err(|e| ModelError::Training(e.to_string()))
    }

    /// Reads a model from JSON (`origin` names the file in errors) and
    /// checks it against the map and camera it is to be used with.
    pub fn from_json(text: &str, origin: &str, map: &LampMap, camera: &CameraInfo) -> Result<Self, ModelError> {
        #[derive(Deserialize)]
        struct Header {
            format: String,
            version: u32,
        }
        let parse = |e: serde_json::Error| ModelError::Parse {
            origin: origin.into(),
            message: e.to_string(),
        };
        let header: Header = serde_json::from_str(text).map_err(parse)?;
        if header.format != MODEL_FORMAT {
            return Err(ModelError::Format {
                origin: origin.into(),
                found: header.format,
            });
        }
        if header.version != MODEL_VERSION {
            return Err(ModelError::Version {
                origin: origin.into(),
                found: header.version,
            });
        }
        let model: Self = serde_json::from_str(text).map_err(parse)?;
        let fp = map.fingerprint();
        if model.map_fingerprint != fp {
            return Err(ModelError::Map {
                origin: origin.into(),
                model: model.map_fingerprint,
                map: fp,
            });
        }
        if let Some((field, m, c)) = model.camera.mismatch(&CameraKey::of(camera)) {
            return Err(ModelError::Camera {
                origin: origin.into(),
                field,
                model: m,
                camera: c,
            });
        }
        let invalid = |message: String| ModelError::Invalid {
            origin: origin.into(),
            message,
        };
        if model.trees.is_empty() {
            return Err(invalid("the model has no trees".into()));
        }
        if model.classes.first() != Some(&None) || model.classes.len() != model.tones.len() + 1 {
            return Err(invalid("`classes` must be [null, then each lamp's ID]".into()));
        }
        if model.feature_names.len() != FIXED_FEATURES + EXTRA_FEATURES.len() + model.tones.len() + GATE_VALUES.len() {
            return Err(invalid("`feature_names` do not match the map's lamps".into()));
        }
        let s = &model.settings;
        if !(s.frequency_tolerance > 0.0
            && s.duty_tolerance > 0.0
            && s.sigmas > 0.0
            && (0.0..=1.0).contains(&s.min_votes))
        {
            return Err(invalid("`settings` out of range".into()));
        }
        Ok(model)
    }

    /// The trees' votes for a feature vector: the share of each class.
    pub fn votes(&self, features: &[f64]) -> Vec<f64> {
        let mut votes = vec![0usize; self.classes.len()];
        let seen = features.len().saturating_sub(GATE_VALUES.len());
        let Ok(x) = DenseMatrix::from_2d_array(&[&features[..seen]]) else {
            return vec![0.0; self.classes.len()];
        };
        for t in &self.trees {
            if let Ok(y) = t.predict(&x)
                && let Some(v) = y.first().and_then(|&l| votes.get_mut(l as usize))
            {
                *v += 1;
            }
        }
        let n = self.trees.len().max(1) as f64;
        votes.into_iter().map(|v| v as f64 / n).collect()
    }

    /// The decision on a feature vector: `(lamp, vote share)` or why not.
    pub fn decide(&self, features: &[f64]) -> Result<(u16, f64), Undecided> {
        let votes = self.votes(features);
        let mut order: Vec<usize> = (0..votes.len()).collect();
        order.sort_by(|&a, &b| votes[b].total_cmp(&votes[a]));
        let top = order.first().copied().unwrap_or(0);
        let share = votes.get(top).copied().unwrap_or(0.0);
        let runner_up = order.get(1).map(|&c| {
            (
                self.classes.get(c).copied().flatten(),
                votes.get(c).copied().unwrap_or(0.0),
            )
        });
        let Some(id) = self.classes.get(top).copied().flatten() else {
            return Err(Undecided::NotALamp { share, runner_up });
        };
        if share < self.settings.min_votes {
            return Err(Undecided::Split { id, share, runner_up });
        }
        // The gate of the named lamp, where the stripes measure a period.
        let Some(tone) = self.tones.iter().find(|t| t.id == id) else {
            return Err(Undecided::NoTone { id });
        };
        let get = |i: usize| features.get(i).copied().unwrap_or(f64::NAN);
        let rel = get(ix::PERIOD_REL_SIGMA).exp();
        let duty = get(ix::DUTY);
        let duty_sigma = get(ix::DUTY_SIGMA);
        let s = &self.settings;
        if rel < 0.25 {
            // Two readings of the tone: the waveform fit's, with its own
            // standard deviation, and the edges' (a crossing is good to a
            // fraction of a row, so their spacing to about 0.3 rows). The
            // fit is the sharper on a flat lamp, the edges on a lamp whose
            // brightness falls off across its disk; either may pass.
            let n = features.len();
            let fit_f = get(n.wrapping_sub(2));
            let edge_f = get(ix::TONE);
            let period = get(n.wrapping_sub(1));
            let edges = get(ix::EDGE_TONE) > 0.5 && period > 0.0;
            let tol_f = s.frequency_tolerance * tone.frequency_hz;
            let within = |f: f64, rel: f64| (f - tone.frequency_hz).abs() <= tol_f + s.sigmas * rel * f;
            let gate_d = s.duty_tolerance + s.sigmas * duty_sigma;
            let by_edges = edges && within(edge_f, 0.3 / period);
            if !((within(fit_f, rel) || by_edges) && (duty - tone.duty).abs() <= gate_d) {
                return Err(Undecided::OutsideGate {
                    id,
                    share,
                    frequency_hz: fit_f,
                    edge_frequency_hz: edge_f,
                    duty,
                    gate: (tone.frequency_hz, s.frequency_tolerance, tone.duty, gate_d),
                });
            }
        }
        Ok((id, share))
    }
}

/// Why the model names no lamp for a region.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Undecided {
    /// Most trees say it is not a lamp.
    #[error("model: not a lamp ({:.0} % of the trees{})", 100.0 * share, runner(runner_up))]
    NotALamp {
        /// The trees' share that says so.
        share: f64,
        /// The next class (a lamp's ID, or not a lamp) and its share.
        runner_up: Option<(Option<u16>, f64)>,
    },
    /// The trees are split: the top lamp has too few votes.
    #[error("model: votes split: lamp {id} {:.0} %{}", 100.0 * share, runner(runner_up))]
    Split {
        /// The top lamp.
        id: u16,
        /// Its share of the votes.
        share: f64,
        /// The next class and its share.
        runner_up: Option<(Option<u16>, f64)>,
    },
    /// The model names a lamp its tone list lacks (a damaged model).
    #[error("model: lamp {id} is not in its tone list")]
    NoTone {
        /// The lamp.
        id: u16,
    },
    /// The named lamp's tone gate refuses what the stripes read.
    #[error(
        "model: lamp {id} ({:.0} %) but the stripes read {frequency_hz:.0} Hz (edges {edge_frequency_hz:.0} Hz), duty {duty:.3}, outside its gate ({:.0} Hz +- {:.1} %, {:.3} +- {:.3})",
        100.0 * share, gate.0, 100.0 * gate.1, gate.2, gate.3
    )]
    OutsideGate {
        /// The lamp named.
        id: u16,
        /// Its share of the votes.
        share: f64,
        /// The frequency the waveform fit reads, hertz.
        frequency_hz: f64,
        /// The frequency the stripe edges read, hertz.
        edge_frequency_hz: f64,
        /// The duty read.
        duty: f64,
        /// The lamp's gate: frequency (Hz), relative tolerance, duty, duty
        /// half-width.
        gate: (f64, f64, f64, f64),
    },
}

/// `, then lamp 7 12 %` for the runner-up, or nothing.
fn runner(runner_up: &Option<(Option<u16>, f64)>) -> String {
    match runner_up {
        Some((Some(id), share)) => format!(", then lamp {id} {:.0} %", 100.0 * share),
        Some((None, share)) => format!(", then not a lamp {:.0} %", 100.0 * share),
        None => String::new(),
    }
}

/// The trained recogniser, ready to classify.
#[derive(Debug)]
pub struct Trained {
    model: TrainedModel,
    line_time_s: f64,
}

impl Trained {
    /// A recogniser from a model checked against this map and camera (as
    /// [`TrainedModel::from_json`] does).
    pub fn new(model: TrainedModel, camera: &CameraInfo) -> Self {
        Self {
            model,
            line_time_s: camera.line_time_s,
        }
    }

    /// The model.
    pub fn model(&self) -> &TrainedModel {
        &self.model
    }
}

impl LedClassifier for Trained {
    fn name(&self) -> &'static str {
        "trained"
    }

    fn classify(&self, region: &LampRegion) -> Recognition {
        let mut features = Vec::with_capacity(self.model.feature_names.len());
        features_for(region, self.line_time_s, &self.model.tones, &mut features);
        match self.model.decide(&features) {
            Ok((id, share)) => Recognition::Lamp { id, confidence: share },
            Err(why) => Recognition::Unknown {
                reason: why.to_string(),
            },
        }
    }
}
