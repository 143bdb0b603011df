//! Lamp health from the robots' own sightings. Every located image says
//! which lamps a robot saw (each with the tone its stripes read and how
//! bright it shone) and which it expected in view from its pose but did
//! not see ([`SightingsRecord`]); the registry gathers them per lamp
//! ([`Monitor`]) and finds:
//!
//! - **dead**: expected in view again and again, over at least
//!   [`HealthConfig::dead_span_s`], and not once seen since;
//! - **dim**: its level fallen below [`HealthConfig::dim_ratio`] of its own
//!   history, as each robot sees it (robots' cameras may be set apart in
//!   exposure and gain: each is compared with itself);
//! - **drifting**: its tone, read over its recent sightings, more than
//!   [`HealthConfig::drift_band_fraction`] of its band away from the map's
//!   (beyond twice the reading's uncertainty), before it leaves the band
//!   and robots stop naming it; the lamp it drifts towards is named.
//!
//! A lamp commissioned at its real tone (`vlp lamps measure`) has that
//! tone in the map: a lamp steadily off its nominal tone is found by the
//! same rule, and cleared by commissioning it.

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};
use vlp_core::{Lamp, LampMap};

/// What one robot saw of the plant's lamps in one located image: what a
/// locator publishes, what the registry gathers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SightingsRecord {
    /// The robot (its ROS namespace, or the name it was given).
    pub robot: String,
    /// The image's stamp, seconds (the robot's clock).
    pub stamp_s: f64,
    /// The registry's map version it was located with (`None`: a map
    /// file's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_version: Option<u64>,
    /// The camera's position it was located at, metres, `map` frame.
    pub camera_position: [f64; 3],
    /// The lamps seen.
    pub seen: Vec<SeenLamp>,
    /// The lamps its pose put whole in view, large enough to be read, that
    /// were not seen.
    pub missed: Vec<u16>,
}

/// One lamp seen in an image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeenLamp {
    /// LED-ID.
    pub id: u16,
    /// True when the recogniser named it; false for a lit region where the
    /// pose puts the lamp that it would not name (its tone off its band).
    pub named: bool,
    /// The tone its stripes read, hertz.
    pub frequency_hz: f64,
    /// Its standard deviation, hertz.
    pub frequency_sigma_hz: f64,
    /// The duty it read.
    pub duty: f64,
    /// Its standard deviation.
    pub duty_sigma: f64,
    /// How bright it shone lit, a fraction of the sensor's full scale, as
    /// it would on the optical axis (the lens's vignetting taken out).
    pub level: f64,
    /// True when it saturated the sensor: its level is only a bound, not
    /// taken.
    #[serde(default)]
    pub saturated: bool,
    /// True when the frame's edge cut it (its level not taken).
    #[serde(default)]
    pub clipped: bool,
}

/// The rules' thresholds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HealthConfig {
    /// Misses in a row (no sighting between) that make a lamp dead ...
    pub dead_misses: u32,
    /// ... spread over at least this many seconds (a person or a crane
    /// passing under it hides it for less).
    pub dead_span_s: f64,
    /// A robot's sightings of a lamp that make its own history of the
    /// lamp's level (their median).
    pub baseline_sightings: usize,
    /// Its latest sightings whose median is compared with that history.
    pub recent_sightings: usize,
    /// Below this fraction of its history, a lamp is dim.
    pub dim_ratio: f64,
    /// The latest sightings whose tones are read together ...
    pub tone_sightings: usize,
    /// ... within this many seconds of the latest (one robot's pass under
    /// the lamp: passes far apart in time are judged each on its own, so
    /// that a drift shows undiluted by older readings).
    pub tone_window_s: f64,
    /// At least this many of them before a tone is judged.
    pub min_tone_sightings: usize,
    /// The fraction of its tolerance band a lamp's tone may stray from the
    /// map's before it is reported drifting ...
    pub drift_band_fraction: f64,
    /// ... or move from what it first read (its first
    /// `baseline_sightings` resolved readings): a drift seen early, while
    /// the lamp is still near the middle of its band.
    pub drift_change_fraction: f64,
}

impl Default for HealthConfig {
    fn default() -> Self {
        Self {
            dead_misses: 5,
            dead_span_s: 1.0,
            baseline_sightings: 20,
            recent_sightings: 10,
            dim_ratio: 0.7,
            tone_sightings: 30,
            tone_window_s: 10.0,
            min_tone_sightings: 8,
            drift_band_fraction: 0.5,
            drift_change_fraction: 0.25,
        }
    }
}

/// A setting out of range, named.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("health setting {field}: {message}")]
pub struct HealthConfigError {
    /// The setting.
    pub field: &'static str,
    /// What is wrong.
    pub message: String,
}

impl HealthConfig {
    /// Checks every setting.
    pub fn check(&self) -> Result<(), HealthConfigError> {
        let err = |field, message: String| Err(HealthConfigError { field, message });
        if self.dead_misses == 0 {
            return err("dead_misses", "must be at least 1".into());
        }
        if !(self.dead_span_s.is_finite() && self.dead_span_s >= 0.0) {
            return err(
                "dead_span_s",
                format!("{} must be a finite number >= 0", self.dead_span_s),
            );
        }
        if self.baseline_sightings == 0 || self.recent_sightings == 0 {
            return err(
                "baseline_sightings",
                "the level's sightings must be at least 1 each".into(),
            );
        }
        if !(self.dim_ratio > 0.0 && self.dim_ratio < 1.0) {
            return err("dim_ratio", format!("{} is out of range (0, 1)", self.dim_ratio));
        }
        if self.min_tone_sightings < 2 || self.tone_sightings < self.min_tone_sightings {
            return err(
                "min_tone_sightings",
                format!(
                    "{} must be at least 2 and at most tone_sightings ({})",
                    self.min_tone_sightings, self.tone_sightings
                ),
            );
        }
        if !(self.tone_window_s.is_finite() && self.tone_window_s > 0.0) {
            return err(
                "tone_window_s",
                format!("{} must be a finite number > 0", self.tone_window_s),
            );
        }
        for (field, v) in [
            ("drift_band_fraction", self.drift_band_fraction),
            ("drift_change_fraction", self.drift_change_fraction),
        ] {
            if !(v > 0.0 && v < 1.0) {
                return err(field, format!("{v} is out of range (0, 1)"));
            }
        }
        Ok(())
    }
}

/// A lamp's state, worst first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LampStatus {
    /// Expected in view and not seen.
    Dead,
    /// Its tone strays towards the edge of its band, or past it.
    Drifting,
    /// Dimmer than it was.
    Dim,
    /// Seen, and nothing found.
    Ok,
    /// Not seen nor expected yet.
    Unseen,
}

impl LampStatus {
    /// Its name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            LampStatus::Dead => "dead",
            LampStatus::Drifting => "drifting",
            LampStatus::Dim => "dim",
            LampStatus::Ok => "ok",
            LampStatus::Unseen => "unseen",
        }
    }
}

/// One lamp's health in a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LampHealth {
    /// LED-ID.
    pub id: u16,
    /// Its name in the map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The worst of what was found.
    pub status: LampStatus,
    /// Since when (the registry's clock, Unix seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub since_unix_s: Option<f64>,
    /// What was found, in words (empty when `ok`).
    pub findings: Vec<String>,
    /// Times seen.
    pub sightings: u64,
    /// Times expected and not seen.
    pub misses: u64,
    /// Misses since it was last seen.
    pub misses_since_seen: u32,
    /// When it was last seen (Unix seconds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_seen_unix_s: Option<f64>,
    /// Its latest level over its history's, the lowest of the robots'.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level_ratio: Option<f64>,
    /// Its recent tone, hertz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_hz: Option<f64>,
    /// That tone relative to the map's, minus 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_offset: Option<f64>,
    /// How much of its band that offset is (1: at its edge).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_band_used: Option<f64>,
    /// How far its tone moved since it was first read, relative to the
    /// map's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency_change: Option<f64>,
    /// Its recent duty.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty: Option<f64>,
    /// How much of its duty band its duty's offset is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty_band_used: Option<f64>,
    /// The lamp whose band it drifts towards.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub towards: Option<u16>,
}

impl LampHealth {
    /// A lamp nothing is known of yet: unseen, every figure absent.
    pub fn unseen(id: u16, name: Option<String>) -> Self {
        Self {
            id,
            name,
            status: LampStatus::Unseen,
            since_unix_s: None,
            findings: Vec::new(),
            sightings: 0,
            misses: 0,
            misses_since_seen: 0,
            last_seen_unix_s: None,
            level_ratio: None,
            frequency_hz: None,
            frequency_offset: None,
            frequency_band_used: None,
            frequency_change: None,
            duty: None,
            duty_band_used: None,
            towards: None,
        }
    }
}

/// A robot heard from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotRecord {
    /// Its name.
    pub robot: String,
    /// Images it reported.
    pub images: u64,
    /// When it last reported (Unix seconds).
    pub last_unix_s: f64,
}

/// The plant's lamp health: what `PREFIX/health` serves and publishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HealthReport {
    /// The registry's map version it is of.
    pub version: u64,
    /// When it was made (Unix seconds).
    pub unix_s: f64,
    /// Lamps in each state, by name.
    pub counts: BTreeMap<String, usize>,
    /// Every lamp of the map, worst first, then by id.
    pub lamps: Vec<LampHealth>,
    /// The robots heard from.
    pub robots: Vec<RobotRecord>,
}

impl HealthReport {
    /// The report as a table (`vlp registry report`): the counts, then
    /// one line per lamp, worst first (only those found dead, dim or
    /// drifting unless `all`), then the robots heard from.
    pub fn table(&self, all: bool) -> String {
        use std::fmt::Write;
        let counts: Vec<String> = self.counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
        let mut out = format!(
            "map version {}: {} lamps, {}\n",
            self.version,
            self.lamps.len(),
            counts.join(", ")
        );
        let shown: Vec<_> = self
            .lamps
            .iter()
            .filter(|l| all || matches!(l.status, LampStatus::Dead | LampStatus::Dim | LampStatus::Drifting))
            .collect();
        if shown.is_empty() {
            out.push_str("no lamp found dead, dim or drifting\n");
        }
        for l in shown {
            let ago = |t: Option<f64>| {
                t.map_or("never".to_owned(), |t| {
                    format!("{:.0} s ago", (self.unix_s - t).max(0.0))
                })
            };
            let _ = writeln!(
                out,
                "lamp {:>5} {:<16} {:<9} seen {:>6}, last {}, missed {} since{}",
                l.id,
                l.name.as_deref().unwrap_or("-"),
                l.status.as_str(),
                l.sightings,
                ago(l.last_seen_unix_s),
                l.misses_since_seen,
                if l.findings.is_empty() {
                    String::new()
                } else {
                    format!(": {}", l.findings.join("; "))
                }
            );
        }
        for r in &self.robots {
            let _ = writeln!(
                out,
                "robot {}: {} images, last {:.0} s ago",
                r.robot,
                r.images,
                (self.unix_s - r.last_unix_s).max(0.0)
            );
        }
        out
    }
}

/// One reading of a lamp's tone; kept as `[unix_s, frequency_hz,
/// frequency_sigma_hz, duty, duty_sigma]` (a plant's `health.json` holds
/// up to 50 of them a lamp), read in either form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "ToneReadingForm", into = "[f64; 5]")]
struct ToneReading {
    unix_s: f64,
    frequency_hz: f64,
    frequency_sigma_hz: f64,
    duty: f64,
    duty_sigma: f64,
}

/// The forms a kept tone reading is read in: the array, or the object of
/// named fields that earlier registries wrote.
#[derive(Deserialize)]
#[serde(untagged)]
enum ToneReadingForm {
    Array([f64; 5]),
    Fields {
        unix_s: f64,
        frequency_hz: f64,
        frequency_sigma_hz: f64,
        duty: f64,
        duty_sigma: f64,
    },
}

impl From<ToneReadingForm> for ToneReading {
    fn from(form: ToneReadingForm) -> Self {
        let [unix_s, frequency_hz, frequency_sigma_hz, duty, duty_sigma] = match form {
            ToneReadingForm::Array(a) => a,
            ToneReadingForm::Fields {
                unix_s,
                frequency_hz,
                frequency_sigma_hz,
                duty,
                duty_sigma,
            } => [unix_s, frequency_hz, frequency_sigma_hz, duty, duty_sigma],
        };
        Self {
            unix_s,
            frequency_hz,
            frequency_sigma_hz,
            duty,
            duty_sigma,
        }
    }
}

impl From<ToneReading> for [f64; 5] {
    fn from(r: ToneReading) -> Self {
        [r.unix_s, r.frequency_hz, r.frequency_sigma_hz, r.duty, r.duty_sigma]
    }
}

/// What one robot has seen of a lamp's level.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct LevelHistory {
    baseline: Vec<f64>,
    recent: VecDeque<f64>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct LampState {
    sightings: u64,
    misses: u64,
    misses_since_seen: u32,
    first_miss_unix_s: Option<f64>,
    last_miss_unix_s: Option<f64>,
    last_seen_unix_s: Option<f64>,
    levels: BTreeMap<String, LevelHistory>,
    /// The first resolved readings, then the latest.
    #[serde(default)]
    tone_baseline: Vec<ToneReading>,
    tones: VecDeque<ToneReading>,
    status: Option<(LampStatus, f64)>,
}

/// A change of a lamp's status, for the log.
#[derive(Debug, Clone, PartialEq)]
pub struct StatusChange {
    /// The lamp.
    pub id: u16,
    /// What it was.
    pub from: LampStatus,
    /// What it is.
    pub to: LampStatus,
    /// Why, in words.
    pub findings: Vec<String>,
}

/// The lamps' health as the sightings come: built from the map, fed
/// [`Monitor::sightings`], read as a [`HealthReport`].
#[derive(Debug, Clone)]
pub struct Monitor {
    cfg: HealthConfig,
    map: LampMap,
    lamps: BTreeMap<u16, LampState>,
    robots: BTreeMap<String, RobotRecord>,
}

/// What a monitor keeps between runs of the registry (`health.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonitorState {
    lamps: BTreeMap<u16, LampState>,
    robots: BTreeMap<String, RobotRecord>,
}

impl Monitor {
    /// A monitor of `map`'s lamps.
    pub fn new(map: &LampMap, cfg: HealthConfig) -> Result<Self, HealthConfigError> {
        cfg.check()?;
        Ok(Self {
            cfg,
            map: map.clone(),
            lamps: BTreeMap::new(),
            robots: BTreeMap::new(),
        })
    }

    /// Follows a new version of the map: a lamp gone is forgotten, a lamp
    /// whose tone changed (re-commissioned) starts its tone's history
    /// afresh; the rest keep theirs (a hazard note or a position changes
    /// nothing of how a lamp shines).
    pub fn replace_map(&mut self, map: &LampMap) {
        self.lamps.retain(|id, state| match (map.get(*id), self.map.get(*id)) {
            (Some(new), Some(old)) => {
                if new.modulation != old.modulation {
                    state.tones.clear();
                    state.tone_baseline.clear();
                    state.status = None;
                }
                true
            }
            _ => false,
        });
        self.map = map.clone();
    }

    /// What to keep between runs.
    pub fn state(&self) -> MonitorState {
        MonitorState {
            lamps: self.lamps.clone(),
            robots: self.robots.clone(),
        }
    }

    /// Takes up what an earlier run kept (lamps no longer in the map
    /// dropped).
    pub fn restore(&mut self, state: MonitorState) {
        self.lamps = state.lamps;
        self.lamps.retain(|id, _| self.map.get(*id).is_some());
        self.robots = state.robots;
    }

    /// One image's sightings, received at `now_unix_s`: the lamps whose
    /// status changed.
    pub fn sightings(&mut self, record: &SightingsRecord, now_unix_s: f64) -> Vec<StatusChange> {
        let robot = self.robots.entry(record.robot.clone()).or_insert_with(|| RobotRecord {
            robot: record.robot.clone(),
            images: 0,
            last_unix_s: now_unix_s,
        });
        robot.images += 1;
        robot.last_unix_s = now_unix_s;
        let mut touched: Vec<u16> = Vec::new();
        for seen in &record.seen {
            let Some(lamp) = self.map.get(seen.id) else { continue };
            let tol = self.map.tolerance_of(lamp);
            // A reading too uncertain to place the tone within its band
            // (a lamp showing one or two stripe periods) says nothing of a
            // drift, and a coded lamp has no tone to drift from.
            let resolves = lamp.tone_params().is_some()
                && seen.frequency_hz.is_finite()
                && seen.frequency_hz > 0.0
                && seen.frequency_sigma_hz <= tol.frequency * seen.frequency_hz
                && seen.duty.is_finite()
                && seen.duty_sigma <= tol.duty;
            let state = self.lamps.entry(seen.id).or_default();
            state.sightings += 1;
            state.misses_since_seen = 0;
            state.first_miss_unix_s = None;
            state.last_seen_unix_s = Some(now_unix_s);
            if resolves {
                let reading = ToneReading {
                    unix_s: now_unix_s,
                    frequency_hz: seen.frequency_hz,
                    frequency_sigma_hz: seen.frequency_sigma_hz,
                    duty: seen.duty,
                    duty_sigma: seen.duty_sigma,
                };
                if state.tone_baseline.len() < self.cfg.baseline_sightings {
                    state.tone_baseline.push(reading);
                }
                state.tones.push_back(reading);
                while state.tones.len() > self.cfg.tone_sightings {
                    state.tones.pop_front();
                }
            }
            if !seen.clipped && !seen.saturated && seen.level.is_finite() && seen.level > 0.0 {
                let h = state.levels.entry(record.robot.clone()).or_default();
                if h.baseline.len() < self.cfg.baseline_sightings {
                    h.baseline.push(seen.level);
                } else {
                    h.recent.push_back(seen.level);
                    while h.recent.len() > self.cfg.recent_sightings {
                        h.recent.pop_front();
                    }
                }
            }
            touched.push(seen.id);
        }
        for &id in &record.missed {
            if self.map.get(id).is_none() || record.seen.iter().any(|s| s.id == id) {
                continue;
            }
            let state = self.lamps.entry(id).or_default();
            state.misses += 1;
            state.misses_since_seen += 1;
            state.first_miss_unix_s.get_or_insert(now_unix_s);
            state.last_miss_unix_s = Some(now_unix_s);
            touched.push(id);
        }
        touched.sort_unstable();
        touched.dedup();
        let mut changes = Vec::new();
        for id in touched {
            let Some(lamp) = self.map.get(id) else { continue };
            let health = self.judge(lamp);
            let Some(state) = self.lamps.get_mut(&id) else { continue };
            let from = state.status.map_or(LampStatus::Unseen, |(s, _)| s);
            if from != health.status {
                state.status = Some((health.status, now_unix_s));
                changes.push(StatusChange {
                    id,
                    from,
                    to: health.status,
                    findings: health.findings,
                });
            }
        }
        changes
    }

    /// The report of every lamp, at map version `version`.
    pub fn report(&self, version: u64, now_unix_s: f64) -> HealthReport {
        let mut lamps: Vec<LampHealth> = self.map.lamps().iter().map(|l| self.judge(l)).collect();
        lamps.sort_by_key(|l| (l.status, l.id));
        let mut counts = BTreeMap::new();
        for l in &lamps {
            *counts.entry(l.status.as_str().to_owned()).or_insert(0) += 1;
        }
        HealthReport {
            version,
            unix_s: now_unix_s,
            counts,
            lamps,
            robots: self.robots.values().cloned().collect(),
        }
    }

    /// The lamp's health from what was gathered of it.
    fn judge(&self, lamp: &Lamp) -> LampHealth {
        let state = self.lamps.get(&lamp.id);
        let mut h = LampHealth {
            sightings: state.map_or(0, |s| s.sightings),
            misses: state.map_or(0, |s| s.misses),
            misses_since_seen: state.map_or(0, |s| s.misses_since_seen),
            last_seen_unix_s: state.and_then(|s| s.last_seen_unix_s),
            ..LampHealth::unseen(lamp.id, lamp.name.clone())
        };
        let Some(state) = state else { return h };
        let mut found: Vec<LampStatus> = Vec::new();
        if let (Some(first), Some(last)) = (state.first_miss_unix_s, state.last_miss_unix_s)
            && state.misses_since_seen >= self.cfg.dead_misses
            && last - first >= self.cfg.dead_span_s
        {
            found.push(LampStatus::Dead);
            h.findings.push(format!(
                "expected in view {} times over {:.1} s and not seen{}",
                state.misses_since_seen,
                last - first,
                match state.last_seen_unix_s {
                    Some(_) => " since it was last seen",
                    None => "",
                }
            ));
        }
        // Dim: the lowest of the robots' ratios of their recent median to
        // their history's.
        let ratio = state
            .levels
            .iter()
            .filter(|(_, l)| {
                l.baseline.len() >= self.cfg.baseline_sightings && l.recent.len() >= self.cfg.recent_sightings
            })
            .filter_map(|(robot, l)| {
                let base = median(l.baseline.iter().copied())?;
                let now = median(l.recent.iter().copied())?;
                (base > 0.0).then(|| (now / base, robot))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        // A lamp found dim or drifting stays so until its readings are
        // clearly back (halfway between its threshold and all well), so
        // that readings near a threshold do not make it come and go.
        let was = |s: LampStatus| state.status.is_some_and(|(now, _)| now == s);
        if let Some((ratio, robot)) = ratio {
            h.level_ratio = Some(ratio);
            let back = (1.0 + self.cfg.dim_ratio) / 2.0;
            if ratio < self.cfg.dim_ratio || (was(LampStatus::Dim) && ratio < back) {
                found.push(LampStatus::Dim);
                h.findings.push(format!(
                    "shines at {:.0} % of the level {robot} saw it at before (dim below {:.0} %{})",
                    100.0 * ratio,
                    100.0 * self.cfg.dim_ratio,
                    if ratio < self.cfg.dim_ratio {
                        String::new()
                    } else {
                        format!(", well again above {:.0} %", 100.0 * back)
                    }
                ));
            }
        }
        // The readings of the latest pass; if it had too few, the latest
        // that are enough (the lamp's last word until it is seen again).
        let newest = state.tones.back().map_or(f64::NEG_INFINITY, |t| t.unix_s);
        let in_window = state
            .tones
            .iter()
            .filter(|t| t.unix_s >= newest - self.cfg.tone_window_s)
            .count();
        let recent = state
            .tones
            .iter()
            .skip(state.tones.len() - in_window.max(self.cfg.min_tone_sightings).min(state.tones.len()));
        if let Some((f_map, d_map)) = lamp.tone_params()
            && recent.clone().count() >= self.cfg.min_tone_sightings
        {
            let tol = self.map.tolerance_of(lamp);
            let (f, f_sigma) = weighted_mean(
                recent.clone().map(|t| (t.frequency_hz, t.frequency_sigma_hz)),
                1e-4 * f_map,
            );
            let (d, d_sigma) = weighted_mean(recent.map(|t| (t.duty, t.duty_sigma)), 1e-3);
            let offset = f / f_map - 1.0;
            let used = offset.abs() / tol.frequency;
            let d_used = (d - d_map).abs() / tol.duty;
            h.frequency_hz = Some(f);
            h.frequency_offset = Some(offset);
            h.frequency_band_used = Some(used);
            h.duty = Some(d);
            h.duty_band_used = Some(d_used);
            let limit = self.cfg.drift_band_fraction;
            let f_off = (offset.abs() - 2.0 * f_sigma / f_map) / tol.frequency > limit;
            let d_off = ((d - d_map).abs() - 2.0 * d_sigma) / tol.duty > limit;
            // Moved since first read: the latest pass against the first
            // readings, once the latest are none of those.
            let base = &state.tone_baseline;
            let mut moved = None;
            if base.len() >= self.cfg.baseline_sightings
                && state
                    .tones
                    .iter()
                    .rev()
                    .take(self.cfg.min_tone_sightings)
                    .all(|t| t.unix_s > base[base.len() - 1].unix_s)
            {
                let (f0, f0_sigma) = weighted_mean(
                    base.iter().map(|t| (t.frequency_hz, t.frequency_sigma_hz)),
                    1e-4 * f_map,
                );
                let change = (f - f0) / f_map;
                h.frequency_change = Some(change);
                let sigma = f_sigma.hypot(f0_sigma) / f_map;
                if (change.abs() - 2.0 * sigma) / tol.frequency > self.cfg.drift_change_fraction {
                    let t0 = mean(base.iter().map(|t| t.unix_s));
                    let t1 = mean(
                        state
                            .tones
                            .iter()
                            .rev()
                            .take(in_window.max(self.cfg.min_tone_sightings))
                            .map(|t| t.unix_s),
                    );
                    moved = Some((f0, change, t1 - t0));
                }
            }
            // Back only when the latest pass reads it well inside both
            // limits, with readings enough of its own.
            let change = h.frequency_change.map_or(0.0, f64::abs);
            let back = in_window >= self.cfg.min_tone_sightings
                && (offset.abs() + 2.0 * f_sigma / f_map) / tol.frequency < 0.8 * limit
                && ((d - d_map).abs() + 2.0 * d_sigma) / tol.duty < 0.8 * limit
                && (change + 2.0 * f_sigma / f_map) / tol.frequency < 0.8 * self.cfg.drift_change_fraction;
            if !(f_off || d_off || moved.is_some()) && was(LampStatus::Drifting) && !back {
                found.push(LampStatus::Drifting);
                h.findings.push(format!(
                    "its tone reads {f:.0} Hz, {:+.2} % off the map's {f_map:.0} Hz ({:.0} % of its band): not yet read back well inside its band",
                    100.0 * offset,
                    100.0 * used
                ));
            }
            if f_off || d_off || moved.is_some() {
                found.push(LampStatus::Drifting);
                let towards = self.neighbour(
                    lamp,
                    f_map,
                    d_map,
                    if f_off || moved.is_some() { f } else { f_map },
                    if d_off { d } else { d_map },
                );
                h.towards = towards.map(|n| n.id);
                let mut words = Vec::new();
                if f_off {
                    words.push(format!(
                        "its tone reads {f:.0} Hz, {:+.2} % off the map's {f_map:.0} Hz ({:.0} % of its band{})",
                        100.0 * offset,
                        100.0 * used,
                        if used > 1.0 {
                            ": outside it, robots no longer name it"
                        } else {
                            ""
                        }
                    ));
                }
                if let Some((f0, change, dt)) = moved
                    && !f_off
                {
                    let rate = change / dt.max(1e-9);
                    let edge = tol.frequency * change.signum() - offset;
                    let left = if rate != 0.0 && edge / rate > 0.0 {
                        format!(": at that rate it leaves its band in {:.0} s", edge / rate)
                    } else {
                        String::new()
                    };
                    words.push(format!(
                        "its tone moved {:+.2} % since it was first read ({f0:.0} to {f:.0} Hz over {dt:.0} s, {:.0} % of its band){left}",
                        100.0 * change,
                        100.0 * change.abs() / tol.frequency
                    ));
                }
                if d_off {
                    words.push(format!(
                        "its duty reads {d:.3}, {:+.3} off the map's {d_map:.3} ({:.0} % of its band)",
                        d - d_map,
                        100.0 * d_used
                    ));
                }
                let mut text = words.join("; ");
                if let Some(n) = towards {
                    text.push_str(&format!(", towards lamp {}'s band", n.id));
                }
                h.findings.push(text);
            }
        }
        h.status = found.into_iter().min().unwrap_or(if state.sightings > 0 {
            LampStatus::Ok
        } else {
            LampStatus::Unseen
        });
        h.since_unix_s = state.status.filter(|(s, _)| *s == h.status).map(|(_, t)| t);
        h
    }

    /// The tone lamp nearest `lamp` in tone on the side its reading `(f,
    /// d)` strays to: the one it would be taken for if it went on.
    fn neighbour(&self, lamp: &Lamp, f_map: f64, d_map: f64, f: f64, d: f64) -> Option<&Lamp> {
        let tol = self.map.tolerance_of(lamp);
        let (df, dd) = ((f / f_map - 1.0) / tol.frequency, (d - d_map) / tol.duty);
        self.map
            .lamps()
            .iter()
            .filter(|o| o.id != lamp.id)
            .filter_map(|o| {
                let (fo, dof) = o.tone_params()?;
                let (xf, xd) = ((fo / f_map - 1.0) / tol.frequency, (dof - d_map) / tol.duty);
                // On the side it strays to.
                (xf * df + xd * dd > 0.0).then_some((o, (xf - df).hypot(xd - dd)))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(o, _)| o)
    }
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0.0), |(s, n), v| (s + v, n + 1.0));
    sum / n
}

fn median(values: impl Iterator<Item = f64>) -> Option<f64> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// The inverse-variance mean of `(value, sigma)` readings (sigmas floored
/// at `floor`) and its standard deviation: the larger of what the sigmas
/// and the readings' scatter say.
fn weighted_mean(readings: impl Iterator<Item = (f64, f64)> + Clone, floor: f64) -> (f64, f64) {
    let (mut sw, mut swx, mut n) = (0.0, 0.0, 0.0_f64);
    for (x, s) in readings.clone() {
        let w = 1.0 / s.max(floor).powi(2);
        sw += w;
        swx += w * x;
        n += 1.0;
    }
    if sw <= 0.0 {
        return (f64::NAN, f64::INFINITY);
    }
    let mean = swx / sw;
    let scatter: f64 = readings.map(|(x, _)| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, (1.0 / sw).sqrt().max((scatter / n).sqrt()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use vlp_core::Lamp;

    fn map() -> LampMap {
        let lamps = (0..4)
            .map(|k| {
                let mut l = Lamp::tone(
                    10 + k,
                    [2.0 * f64::from(k), 0.0, 3.0],
                    0.2,
                    2000.0 + 100.0 * f64::from(k),
                    0.5,
                );
                l.name = Some(format!("l{k}"));
                l
            })
            .collect();
        LampMap::new(lamps).unwrap()
    }

    fn seen(id: u16, f: f64, level: f64) -> SeenLamp {
        SeenLamp {
            id,
            named: true,
            frequency_hz: f,
            frequency_sigma_hz: 2.0,
            duty: 0.5,
            duty_sigma: 0.005,
            level,
            saturated: false,
            clipped: false,
        }
    }

    fn record(robot: &str, seen: Vec<SeenLamp>, missed: Vec<u16>) -> SightingsRecord {
        SightingsRecord {
            robot: robot.into(),
            stamp_s: 0.0,
            map_version: Some(1),
            camera_position: [0.0, 0.0, 0.25],
            seen,
            missed,
        }
    }

    fn status(m: &Monitor, id: u16) -> LampStatus {
        m.report(1, 0.0).lamps.iter().find(|l| l.id == id).unwrap().status
    }

    #[test]
    fn tone_readings_are_kept_as_arrays_and_read_in_either_form() {
        let r = ToneReading {
            unix_s: 1.5,
            frequency_hz: 2000.25,
            frequency_sigma_hz: 2.0,
            duty: 0.5,
            duty_sigma: 0.005,
        };
        let text = serde_json::to_string(&r).unwrap();
        assert_eq!(text, "[1.5,2000.25,2.0,0.5,0.005]");
        assert_eq!(serde_json::from_str::<ToneReading>(&text).unwrap(), r);
        let fields = r#"{"unix_s":1.5,"frequency_hz":2000.25,"frequency_sigma_hz":2.0,"duty":0.5,"duty_sigma":0.005}"#;
        assert_eq!(serde_json::from_str::<ToneReading>(fields).unwrap(), r);
        assert!(serde_json::from_str::<ToneReading>("[1.5,2000.25]").is_err());
    }

    #[test]
    fn a_coded_lamp_keeps_no_tone_history() {
        let coded = LampMap::new(vec![Lamp::coded(7, [0.0, 0.0, 3.0], 0.3, 21_000.0, 14)]).unwrap();
        let mut m = Monitor::new(&coded, HealthConfig::default()).unwrap();
        for k in 0..40 {
            m.sightings(&record("r1", vec![seen(7, 21_000.0, 0.8)], vec![]), f64::from(k) * 0.1);
        }
        let state = &m.lamps[&7];
        assert_eq!(state.sightings, 40);
        assert!(state.tones.is_empty() && state.tone_baseline.is_empty());
        assert_eq!(status(&m, 7), LampStatus::Ok);
    }

    #[test]
    fn a_lamp_missed_over_a_second_is_dead_and_one_sighting_revives_it() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        assert_eq!(status(&m, 10), LampStatus::Unseen);
        m.sightings(&record("r1", vec![seen(10, 2000.0, 0.8)], vec![]), 0.0);
        assert_eq!(status(&m, 10), LampStatus::Ok);
        // Five misses in 0.4 s: hidden for a moment, not dead.
        for k in 0..5 {
            m.sightings(&record("r1", vec![], vec![10]), 1.0 + 0.1 * f64::from(k));
        }
        assert_eq!(status(&m, 10), LampStatus::Ok);
        let changes = m.sightings(&record("r1", vec![], vec![10]), 2.1);
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert_eq!((changes[0].from, changes[0].to), (LampStatus::Ok, LampStatus::Dead));
        assert!(
            changes[0].findings[0].contains("6 times over 1.1 s"),
            "{:?}",
            changes[0].findings
        );
        let r = m.report(1, 3.0);
        assert_eq!(r.lamps[0].id, 10, "the worst first");
        assert_eq!(r.lamps[0].since_unix_s, Some(2.1));
        assert_eq!(r.counts["dead"], 1);
        assert_eq!(r.counts["unseen"], 3);
        m.sightings(&record("r2", vec![seen(10, 2000.0, 0.8)], vec![]), 4.0);
        assert_eq!(status(&m, 10), LampStatus::Ok);
        // A lamp seen and missed in one image (two regions) is seen.
        m.sightings(&record("r1", vec![seen(11, 2100.0, 0.8)], vec![11]), 5.0);
        assert_eq!(m.report(1, 5.0).lamps.iter().find(|l| l.id == 11).unwrap().misses, 0);
    }

    #[test]
    fn a_lamp_at_half_its_level_is_dim_and_each_robot_is_its_own_reference() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        // Robot 2's camera is set darker: its levels are half robot 1's
        // from the start, which is no dimming.
        for k in 0..30 {
            let t = f64::from(k);
            m.sightings(
                &record("r1", vec![seen(12, 2200.0, 0.9 + 0.01 * f64::from(k % 3))], vec![]),
                t,
            );
            m.sightings(&record("r2", vec![seen(12, 2200.0, 0.45)], vec![]), t);
        }
        let l = m.report(1, 30.0).lamps.into_iter().find(|l| l.id == 12).unwrap();
        assert_eq!(l.status, LampStatus::Ok);
        assert!((l.level_ratio.unwrap() - 1.0).abs() < 0.02, "{:?}", l.level_ratio);
        let mut last = Vec::new();
        for k in 0..10 {
            last = m.sightings(&record("r1", vec![seen(12, 2200.0, 0.46)], vec![]), 40.0 + f64::from(k));
            if !last.is_empty() {
                break;
            }
        }
        assert_eq!(last.first().map(|c| c.to), Some(LampStatus::Dim), "{last:?}");
        let l = m.report(1, 60.0).lamps.into_iter().find(|l| l.id == 12).unwrap();
        assert!(
            (l.level_ratio.unwrap() - 0.46 / 0.91).abs() < 0.01,
            "{:?}",
            l.level_ratio
        );
        assert!(l.findings[0].contains("r1"), "{:?}", l.findings);
        // Clipped sightings say nothing of the level.
        let mut c = seen(13, 2300.0, 0.1);
        c.clipped = true;
        for k in 0..40 {
            m.sightings(&record("r1", vec![c.clone()], vec![]), f64::from(k));
        }
        assert_eq!(
            m.report(1, 0.0).lamps.iter().find(|l| l.id == 13).unwrap().level_ratio,
            None
        );
    }

    #[test]
    fn a_drifting_tone_is_reported_inside_its_band_towards_its_neighbour() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        // Lamp 11 (2100 Hz, band 1 %: 21 Hz) drifting up, 0.2 Hz per
        // image, read with +-2 Hz.
        let mut reported = None;
        for k in 0..200 {
            let drift = 0.2 * f64::from(k);
            let f = 2100.0 + drift + if k % 2 == 0 { 1.5 } else { -1.5 };
            let changes = m.sightings(&record("r1", vec![seen(11, f, 0.8)], vec![]), f64::from(k));
            if changes.iter().any(|c| c.to == LampStatus::Drifting) {
                reported = Some(drift);
                break;
            }
        }
        let drift = reported.expect("reported");
        // Its true tone when reported: moved by a quarter of its band at
        // least (what it first read is a drift's start), inside the band.
        assert!(drift > 5.25 && drift < 21.0, "reported at {drift} Hz off");
        let l = m.report(1, 0.0).lamps.into_iter().find(|l| l.id == 11).unwrap();
        assert_eq!(l.towards, Some(12), "up, towards 2200 Hz");
        assert!(
            l.frequency_change.unwrap() > 0.0025 && l.frequency_band_used.unwrap() < 1.0,
            "{l:?}"
        );
        assert!(l.findings[0].contains("towards lamp 12"), "{:?}", l.findings);
        // A steady lamp with readings scattered over its band is not.
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        for k in 0..60 {
            let f = 2000.0 + 6.0 * (f64::from(k) * 1.3).sin();
            let mut s = seen(10, f, 0.8);
            s.frequency_sigma_hz = 6.0;
            m.sightings(&record("r1", vec![s], vec![]), f64::from(k));
        }
        assert_eq!(status(&m, 10), LampStatus::Ok);
    }

    #[test]
    fn a_tone_that_moved_since_it_was_first_read_is_drifting_inside_its_band() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        // Lamp 11 read at 2100 Hz on a first pass (20 readings), then at
        // 2108 Hz a minute later: 0.38 of its band, short of half.
        for k in 0..20 {
            let f = 2100.0 + if k % 2 == 0 { 1.5 } else { -1.5 };
            m.sightings(&record("r1", vec![seen(11, f, 0.8)], vec![]), f64::from(k) * 0.2);
        }
        assert_eq!(status(&m, 11), LampStatus::Ok);
        let mut changes = Vec::new();
        for k in 0..10 {
            let f = 2108.0 + if k % 2 == 0 { 1.5 } else { -1.5 };
            changes.extend(m.sightings(&record("r2", vec![seen(11, f, 0.8)], vec![]), 60.0 + f64::from(k) * 0.2));
        }
        let l = m.report(1, 62.0).lamps.into_iter().find(|l| l.id == 11).unwrap();
        assert_eq!(l.status, LampStatus::Drifting, "{l:?}");
        assert_eq!(
            changes.iter().filter(|c| c.to == LampStatus::Drifting).count(),
            1,
            "{changes:?}"
        );
        assert!(l.frequency_band_used.unwrap() < 0.5, "{l:?}");
        assert!((l.frequency_change.unwrap() - 8.0 / 2100.0).abs() < 1e-9, "{l:?}");
        assert_eq!(l.towards, Some(12));
        let text = &l.findings[0];
        // From the first pass's mean time (1.9 s) to the second's (60.9 s).
        assert!(
            text.contains("moved +0.38 % since it was first read (2100 to 2108 Hz over 59 s, 38 % of its band)"),
            "{text}"
        );
        // 0.62 % of the map's tone left, at 0.38 % in 59 s: 96 s.
        assert!(text.contains("leaves its band in 96 s"), "{text}");
        // Three readings back at 2100 Hz, among the drifted ones: not
        // enough to call it back; a pass of its own is.
        for k in 0..3 {
            m.sightings(
                &record("r1", vec![seen(11, 2100.0, 0.8)], vec![]),
                120.0 + f64::from(k) * 0.2,
            );
        }
        assert_eq!(status(&m, 11), LampStatus::Drifting);
        for k in 3..10 {
            m.sightings(
                &record("r1", vec![seen(11, 2100.0, 0.8)], vec![]),
                120.0 + f64::from(k) * 0.2,
            );
        }
        assert_eq!(status(&m, 11), LampStatus::Ok);
        // Lamp 12, read alike on both passes, is not.
        for k in 0..30 {
            m.sightings(
                &record("r1", vec![seen(12, 2200.0 + f64::from(k % 3) - 1.0, 0.8)], vec![]),
                f64::from(k) * 3.0,
            );
        }
        assert_eq!(status(&m, 12), LampStatus::Ok);
    }

    #[test]
    fn a_new_map_keeps_a_lamps_history_unless_its_tone_changed() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        for k in 0..10 {
            m.sightings(
                &record("r1", vec![seen(11, 2115.0, 0.8), seen(12, 2200.0, 0.8)], vec![]),
                f64::from(k),
            );
        }
        assert_eq!(status(&m, 11), LampStatus::Drifting);
        // Re-commissioned at the tone it reads; lamp 13 taken out.
        let mut lamps: Vec<Lamp> = map().lamps().iter().filter(|l| l.id != 13).cloned().collect();
        lamps[1] = Lamp::tone(11, [2.0, 0.0, 3.0], 0.2, 2115.0, 0.5);
        m.replace_map(&LampMap::new(lamps).unwrap());
        let r = m.report(2, 0.0);
        assert_eq!(r.lamps.len(), 3);
        let l11 = r.lamps.iter().find(|l| l.id == 11).unwrap();
        assert_eq!(
            (l11.status, l11.frequency_hz),
            (LampStatus::Ok, None),
            "its tone's history cleared"
        );
        assert_eq!(r.lamps.iter().find(|l| l.id == 12).unwrap().sightings, 10);
        // Kept and restored as it was.
        let mut again = Monitor::new(&map(), HealthConfig::default()).unwrap();
        again.restore(serde_json::from_str(&serde_json::to_string(&m.state()).unwrap()).unwrap());
        assert_eq!(
            again
                .report(2, 0.0)
                .lamps
                .iter()
                .find(|l| l.id == 12)
                .unwrap()
                .sightings,
            10
        );
    }

    #[test]
    fn the_report_as_a_table_shows_the_lamps_found_wrong_or_every_lamp() {
        let mut m = Monitor::new(&map(), HealthConfig::default()).unwrap();
        m.sightings(&record("r1", vec![seen(10, 2000.0, 0.8)], vec![]), 100.0);
        for k in 0..6 {
            m.sightings(
                &record("r1", vec![seen(10, 2000.0, 0.8)], vec![11]),
                101.0 + 0.5 * f64::from(k),
            );
        }
        let r = m.report(1, 113.5);
        let table = r.table(false);
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines[0], "map version 1: 4 lamps, 1 dead, 1 ok, 2 unseen", "{table}");
        assert_eq!(lines.len(), 3, "{table}");
        assert!(lines[1].starts_with("lamp    11 l1               dead      seen      0, last never, missed 6 since: expected in view 6 times over 2.5 s"), "{table}");
        assert_eq!(lines[2], "robot r1: 7 images, last 10 s ago");
        let all = r.table(true);
        assert_eq!(all.lines().filter(|l| l.starts_with("lamp ")).count(), 4, "{all}");
        assert!(
            all.contains("lamp    10 l0               ok        seen      7, last 10 s ago, missed 0 since\n"),
            "{all}"
        );
        let none = Monitor::new(&map(), HealthConfig::default())
            .unwrap()
            .report(1, 0.0)
            .table(false);
        assert_eq!(
            none,
            "map version 1: 4 lamps, 4 unseen\nno lamp found dead, dim or drifting\n"
        );
    }

    #[test]
    fn settings_out_of_range_are_named() {
        for (cfg, field) in [
            (
                HealthConfig {
                    dim_ratio: 1.5,
                    ..HealthConfig::default()
                },
                "dim_ratio",
            ),
            (
                HealthConfig {
                    dead_misses: 0,
                    ..HealthConfig::default()
                },
                "dead_misses",
            ),
            (
                HealthConfig {
                    min_tone_sightings: 40,
                    ..HealthConfig::default()
                },
                "min_tone_sightings",
            ),
        ] {
            assert_eq!(Monitor::new(&map(), cfg).unwrap_err().field, field);
        }
    }
}
