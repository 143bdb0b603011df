//! The plant's registry as a service keeps it: one lamp map at a version
//! that rises with every change, persisted before any change is answered
//! or published, so that a restarted registry serves the last version.
//!
//! A change is a request ([`ChangeRequest`]): a lamp's hazard note set or
//! cleared, or a whole new map (re-surveyed, re-commissioned). Each
//! resulting map passes [`crate::check()`] for the plant's camera before it
//! is taken; one with an error is refused and the version stays. The state
//! is a folder: `registry.json` (the version and the map, replaced
//! atomically) and `history.jsonl` (one line per change, for audit).
//!
//! This module knows no middleware: the Zenoh service (`service`, feature
//! `zenoh`) carries its records.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vlp_core::{FormatError, Lamp, LampMap, LampShape, Modulation};

use crate::records::FindingRecord;
use crate::{CheckConfig, Severity};

/// The file holding the version and the map.
pub const STATE_FILE: &str = "registry.json";
/// The file of past changes, one JSON line each.
pub const HISTORY_FILE: &str = "history.jsonl";
/// The lamp health gathered from the robots' sightings.
pub const HEALTH_FILE: &str = "health.json";

/// Why the registry's state cannot be opened or kept.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A state file cannot be read or written.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The state file is not the registry's.
    #[error("{}: not a registry state file: {why}", file.display())]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The map in the state file does not read.
    #[error("{}: its map: {source}", file.display())]
    Map {
        /// The file.
        file: PathBuf,
        /// Why.
        #[source]
        source: FormatError,
    },
    /// The folder holds another map than the one to start with.
    #[error(
        "{}: holds version {version} of another map (fingerprint {held}) than the one given \
         ({given}): serve it without a map, or start it and load the new map as a change",
        dir.display()
    )]
    Conflict {
        /// The state folder.
        dir: PathBuf,
        /// Its version.
        version: u64,
        /// Its map's fingerprint.
        held: String,
        /// The given map's.
        given: String,
    },
    /// A new folder and no map to start it with.
    #[error("{}: no registry state here yet: give the map to start it with", dir.display())]
    Empty {
        /// The state folder.
        dir: PathBuf,
    },
    /// The map to start with fails the check.
    #[error("the map fails the check ({} error(s)): {}", findings.len(), first_message(findings))]
    Refused {
        /// The check's errors.
        findings: Vec<FindingRecord>,
    },
}

fn first_message(findings: &[FindingRecord]) -> &str {
    findings.first().map_or("", |f| f.message.as_str())
}

/// The map a registry serves, at its version: what a robot fetches, and
/// what every change publishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapRecord {
    /// Rises by one with every change taken.
    pub version: u64,
    /// The map's fingerprint ([`LampMap::fingerprint`]: what recognition
    /// depends on; hazard notes and names do not change it).
    pub fingerprint: String,
    /// Lamps in the map.
    pub lamps: usize,
    /// When this version was taken, seconds since the Unix epoch.
    pub changed_unix_s: f64,
    /// What the change was (`start`, `hazard of lamp 12 set`, `map loaded
    /// from FILE`).
    pub change: String,
    /// The map, as a map file.
    pub map_toml: String,
}

impl MapRecord {
    /// The map, validated; `origin` names it in errors.
    pub fn map(&self, origin: &str) -> Result<LampMap, FormatError> {
        LampMap::from_toml_str(&self.map_toml, origin)
    }

    /// The version without its map.
    pub fn summary(&self) -> VersionRecord {
        VersionRecord {
            version: self.version,
            fingerprint: self.fingerprint.clone(),
            lamps: self.lamps,
            changed_unix_s: self.changed_unix_s,
            change: self.change.clone(),
        }
    }
}

/// A version of the map without the map: what a log or a watcher shows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VersionRecord {
    /// As in [`MapRecord`].
    pub version: u64,
    /// As in [`MapRecord`].
    pub fingerprint: String,
    /// As in [`MapRecord`].
    pub lamps: usize,
    /// As in [`MapRecord`].
    pub changed_unix_s: f64,
    /// As in [`MapRecord`].
    pub change: String,
}

/// One lamp's entry, at the registry's version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LampRecord {
    /// The registry's version.
    pub version: u64,
    /// LED-ID.
    pub id: u16,
    /// Its name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Its controller's BLE MAC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mac: Option<String>,
    /// Centre of the emitting surface, metres, `map` frame.
    pub position: [f64; 3],
    /// `disk` or `rectangle`.
    pub shape: String,
    /// Hz, for a tone lamp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frequency: Option<f64>,
    /// On fraction, for a tone lamp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty: Option<f64>,
    /// Chips per second, for a coded lamp.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chip_rate: Option<f64>,
    /// Its hazard note.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hazard: Option<String>,
}

impl LampRecord {
    fn of(lamp: &Lamp, version: u64) -> Self {
        let (frequency, duty, chip_rate) = match lamp.modulation {
            Modulation::Tone { frequency_hz, duty } => (Some(frequency_hz), Some(duty), None),
            Modulation::Code { chip_rate_hz, .. } => (None, None, Some(chip_rate_hz)),
        };
        Self {
            version,
            id: lamp.id,
            name: lamp.name.clone(),
            mac: lamp.mac.map(|m| m.to_string()),
            position: lamp.position,
            shape: match lamp.shape {
                LampShape::Disk => "disk",
                LampShape::Rectangle { .. } => "rectangle",
            }
            .to_owned(),
            frequency,
            duty,
            chip_rate,
            hazard: lamp.hazard.clone(),
        }
    }
}

/// Every hazard note of the map, at the registry's version.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HazardsRecord {
    /// The registry's version.
    pub version: u64,
    /// The lamps with a note, in map order.
    pub hazards: Vec<LampRecord>,
}

/// A change asked of the registry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "change", rename_all = "snake_case")]
pub enum ChangeRequest {
    /// Set (or, with `note` absent, clear) a lamp's hazard note.
    SetHazard {
        /// The lamp.
        lamp: u16,
        /// The note; `None` clears it.
        #[serde(default)]
        note: Option<String>,
        /// Taken only if the registry is at this version (a change made
        /// from what the asker last saw).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        if_version: Option<u64>,
    },
    /// Replace the map.
    Load {
        /// The new map, as a map file.
        map_toml: String,
        /// Where it came from (a file name), for the history.
        origin: String,
        /// As for [`ChangeRequest::SetHazard`].
        #[serde(default, skip_serializing_if = "Option::is_none")]
        if_version: Option<u64>,
    },
}

/// The registry's answer to a change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChangeReply {
    /// The change was taken (or changed nothing).
    pub accepted: bool,
    /// The version after it (the same when refused or when nothing
    /// changed).
    pub version: u64,
    /// The map's fingerprint after it.
    pub fingerprint: String,
    /// What happened, or why not.
    pub message: String,
    /// The check's findings on the map the change would make: its errors
    /// (which refuse it), or the warnings the current map does not have.
    #[serde(default)]
    pub findings: Vec<FindingRecord>,
}

/// The wall clock, seconds since the Unix epoch: when a change is taken.
pub fn now_unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The registry's persisted state.
#[derive(Serialize, Deserialize)]
struct StateFile {
    version: u64,
    changed_unix_s: f64,
    change: String,
    map_toml: String,
}

/// A line of the history.
#[derive(Serialize)]
struct HistoryLine<'a> {
    version: u64,
    changed_unix_s: f64,
    change: &'a str,
    fingerprint: &'a str,
}

/// The registry: the map at its version, its state folder and the check
/// every new map must pass.
pub struct Registry {
    dir: PathBuf,
    check: CheckConfig,
    map: LampMap,
    current: MapRecord,
    /// The check's warnings on the current map: a change reports only
    /// those it brings.
    warnings: Vec<FindingRecord>,
}

impl Registry {
    /// Opens the registry kept in `dir` (made if missing). A folder with
    /// no state yet starts at version 1 with `map`, which must pass the
    /// check; one with state resumes it, and `map`, if given, must be the
    /// map it holds.
    pub fn open(dir: &Path, map: Option<LampMap>, check: CheckConfig, now_unix_s: f64) -> Result<Self, StoreError> {
        let state_file = dir.join(STATE_FILE);
        let io = |file: &Path| {
            let file = file.to_owned();
            move |source| StoreError::Io { file, source }
        };
        let held = match std::fs::read_to_string(&state_file) {
            Ok(text) => Some(read_state(&state_file, &text)?),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(io(&state_file)(e)),
        };
        match (held, map) {
            (Some((record, held_map)), given) => {
                if let Some(given) = given
                    && given.to_toml_string() != record.map_toml
                {
                    return Err(StoreError::Conflict {
                        dir: dir.to_owned(),
                        version: record.version,
                        held: record.fingerprint,
                        given: given.fingerprint(),
                    });
                }
                let (_, warnings) = checked(&held_map, &check);
                Ok(Self {
                    dir: dir.to_owned(),
                    check,
                    map: held_map,
                    current: record,
                    warnings,
                })
            }
            (None, None) => Err(StoreError::Empty { dir: dir.to_owned() }),
            (None, Some(map)) => {
                let (errors, warnings) = checked(&map, &check);
                if !errors.is_empty() {
                    return Err(StoreError::Refused { findings: errors });
                }
                std::fs::create_dir_all(dir).map_err(io(dir))?;
                let current = record_of(&map, map.to_toml_string(), 1, now_unix_s, "start".to_owned());
                let registry = Self {
                    dir: dir.to_owned(),
                    check,
                    map,
                    current,
                    warnings,
                };
                registry.persist()?;
                Ok(registry)
            }
        }
    }

    /// The map at the current version.
    pub fn map_record(&self) -> &MapRecord {
        &self.current
    }

    /// The map itself.
    pub fn map(&self) -> &LampMap {
        &self.map
    }

    /// The check's warnings on the current map.
    pub fn warnings(&self) -> &[FindingRecord] {
        &self.warnings
    }

    /// One lamp's entry; `None` for an ID not in the map.
    pub fn lamp(&self, id: u16) -> Option<LampRecord> {
        self.map.get(id).map(|l| LampRecord::of(l, self.current.version))
    }

    /// Every hazard note.
    pub fn hazards(&self) -> HazardsRecord {
        HazardsRecord {
            version: self.current.version,
            hazards: self
                .map
                .lamps()
                .iter()
                .filter(|l| l.hazard.is_some())
                .map(|l| LampRecord::of(l, self.current.version))
                .collect(),
        }
    }

    /// Keeps the lamp health gathered so far (`health.json` in the state
    /// folder, replaced whole), so that a restarted registry goes on
    /// comparing each lamp with its own history.
    pub fn save_health(&self, state: &crate::health::MonitorState) -> Result<(), StoreError> {
        let text = serde_json::to_string(state).map_err(|e| StoreError::Corrupt {
            file: self.dir.join(HEALTH_FILE),
            why: e.to_string(),
        })?;
        replace_file(&self.dir, HEALTH_FILE, &text)
    }

    /// The lamp health an earlier run kept, if any.
    pub fn load_health(&self) -> Result<Option<crate::health::MonitorState>, StoreError> {
        let file = self.dir.join(HEALTH_FILE);
        match std::fs::read_to_string(&file) {
            Ok(text) => serde_json::from_str(&text).map(Some).map_err(|e| StoreError::Corrupt {
                file,
                why: e.to_string(),
            }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::Io { file, source }),
        }
    }

    /// Applies a change: the new map is checked, persisted, and only then
    /// the current one. A refused change (a failing check, an unknown
    /// lamp, a stale `if_version`, a map that does not read) is a reply
    /// with `accepted: false`; an error only when the state cannot be
    /// written, and then nothing changed.
    pub fn apply(&mut self, request: &ChangeRequest, now_unix_s: f64) -> Result<ChangeReply, StoreError> {
        let refuse = |me: &Self, message: String, findings: Vec<FindingRecord>| ChangeReply {
            accepted: false,
            version: me.current.version,
            fingerprint: me.current.fingerprint.clone(),
            message,
            findings,
        };
        let if_version = match request {
            ChangeRequest::SetHazard { if_version, .. } | ChangeRequest::Load { if_version, .. } => *if_version,
        };
        if let Some(v) = if_version
            && v != self.current.version
        {
            return Ok(refuse(
                self,
                format!(
                    "the registry is at version {}, not {v}: fetch it and make the change again",
                    self.current.version
                ),
                Vec::new(),
            ));
        }
        let (map, change) = match request {
            ChangeRequest::SetHazard { lamp, note, .. } => {
                let mut lamps = self.map.lamps().to_vec();
                let Some(entry) = lamps.iter_mut().find(|l| l.id == *lamp) else {
                    return Ok(refuse(self, format!("lamp {lamp} is not in the map"), Vec::new()));
                };
                let note = note.as_ref().map(|n| n.trim().to_owned()).filter(|n| !n.is_empty());
                if entry.hazard == note {
                    return Ok(ChangeReply {
                        accepted: true,
                        message: format!("lamp {lamp}'s hazard note is already that: nothing changed"),
                        ..refuse(self, String::new(), Vec::new())
                    });
                }
                let change = match &note {
                    Some(_) => format!("hazard of lamp {lamp} set"),
                    None => format!("hazard of lamp {lamp} cleared"),
                };
                entry.hazard = note;
                match LampMap::with_tolerance(lamps, self.map.tolerance()) {
                    Ok(map) => (map, change),
                    Err(e) => return Ok(refuse(self, e.to_string(), Vec::new())),
                }
            }
            ChangeRequest::Load { map_toml, origin, .. } => match LampMap::from_toml_str(map_toml, origin) {
                Ok(map) => (map, format!("map loaded from {origin}")),
                Err(e) => return Ok(refuse(self, e.to_string(), Vec::new())),
            },
        };
        // A change of notes alone is checked for what notes decide; the
        // rest of the map, and so its warnings, are as they were (`None`).
        let (errors, all_warnings) = match request {
            ChangeRequest::SetHazard { .. } => (split(&crate::check_notes(&map, &self.check)).0, None),
            ChangeRequest::Load { .. } => {
                let (errors, warnings) = checked(&map, &self.check);
                (errors, Some(warnings))
            }
        };
        // The warnings the current map does not have.
        let warnings: Vec<FindingRecord> = match &all_warnings {
            Some(all) => {
                let known: std::collections::HashSet<&FindingRecord> = self.warnings.iter().collect();
                all.iter().filter(|w| !known.contains(w)).cloned().collect()
            }
            None => Vec::new(),
        };
        if !errors.is_empty() {
            let message = format!("the new map fails the check: {}", first_message(&errors));
            return Ok(refuse(self, message, errors));
        }
        let map_toml = map.to_toml_string();
        if map_toml == self.current.map_toml {
            return Ok(ChangeReply {
                accepted: true,
                message: "the map is the one served: nothing changed".to_owned(),
                ..refuse(self, String::new(), warnings)
            });
        }
        let record = record_of(&map, map_toml, self.current.version + 1, now_unix_s, change);
        let previous = std::mem::replace(&mut self.current, record);
        if let Err(e) = self.persist() {
            self.current = previous;
            return Err(e);
        }
        self.map = map;
        if let Some(all) = all_warnings {
            self.warnings = all;
        }
        Ok(ChangeReply {
            accepted: true,
            version: self.current.version,
            fingerprint: self.current.fingerprint.clone(),
            message: format!("version {}: {}", self.current.version, self.current.change),
            findings: warnings,
        })
    }

    /// Writes the current record: the state file replaced atomically (a
    /// new file, synced, renamed over the old, the folder synced), then a
    /// history line.
    fn persist(&self) -> Result<(), StoreError> {
        let io = |file: PathBuf| move |source| StoreError::Io { file, source };
        let r = &self.current;
        let state = StateFile {
            version: r.version,
            changed_unix_s: r.changed_unix_s,
            change: r.change.clone(),
            map_toml: r.map_toml.clone(),
        };
        let text = serde_json::to_string_pretty(&state).map_err(|e| StoreError::Corrupt {
            file: self.dir.join(STATE_FILE),
            why: e.to_string(),
        })?;
        replace_file(&self.dir, STATE_FILE, &text)?;
        let line = HistoryLine {
            version: r.version,
            changed_unix_s: r.changed_unix_s,
            change: &r.change,
            fingerprint: &r.fingerprint,
        };
        let history = self.dir.join(HISTORY_FILE);
        let mut text = serde_json::to_string(&line).unwrap_or_default();
        text.push('\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&history)
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .map_err(io(history))
    }
}

/// Writes `dir/name` whole or not at all: written, synced, renamed.
fn replace_file(dir: &Path, name: &str, text: &str) -> Result<(), StoreError> {
    let io = |file: PathBuf| move |source| StoreError::Io { file, source };
    let tmp = dir.join(format!("{name}.new"));
    let mut f = std::fs::File::create(&tmp).map_err(io(tmp.clone()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(io(tmp.clone()))?;
    drop(f);
    let target = dir.join(name);
    std::fs::rename(&tmp, &target).map_err(io(target.clone()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        // The rename's own durability; some file systems cannot sync a
        // folder, and the file is whole either way.
        let _ = d.sync_all();
    }
    Ok(())
}

/// The check's errors and warnings on `map`, as records.
fn checked(map: &LampMap, cfg: &CheckConfig) -> (Vec<FindingRecord>, Vec<FindingRecord>) {
    split(&crate::check(map, cfg))
}

/// Findings as records: the errors, then the warnings.
fn split(findings: &[crate::Finding]) -> (Vec<FindingRecord>, Vec<FindingRecord>) {
    findings
        .iter()
        .map(FindingRecord::from)
        .partition(|f| f.severity == Severity::Error.name())
}

/// The record of `map` (whose text is `map_toml`) at `version`.
fn record_of(map: &LampMap, map_toml: String, version: u64, now_unix_s: f64, change: String) -> MapRecord {
    MapRecord {
        version,
        fingerprint: map.fingerprint(),
        lamps: map.lamps().len(),
        changed_unix_s: now_unix_s,
        change,
        map_toml,
    }
}

fn read_state(file: &Path, text: &str) -> Result<(MapRecord, LampMap), StoreError> {
    let state: StateFile = serde_json::from_str(text).map_err(|e| StoreError::Corrupt {
        file: file.to_owned(),
        why: e.to_string(),
    })?;
    if state.version == 0 {
        return Err(StoreError::Corrupt {
            file: file.to_owned(),
            why: "version 0 (versions start at 1)".to_owned(),
        });
    }
    let map = LampMap::from_toml_str(&state.map_toml, file).map_err(|source| StoreError::Map {
        file: file.to_owned(),
        source,
    })?;
    let record = record_of(&map, state.map_toml, state.version, state.changed_unix_s, state.change);
    Ok((record, map))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::Viewing;

    fn check_config() -> CheckConfig {
        let camera = vlp_core::CameraInfo::new(
            "c", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2.0e-5,
        )
        .unwrap();
        CheckConfig {
            viewing: Viewing::new(&camera, 0.0),
            timer: vlp_lamp::Timer::BLE_SOC,
            hazards: Vec::new(),
        }
    }

    fn map(tones: &[(f64, f64)]) -> LampMap {
        let lamps = tones
            .iter()
            .enumerate()
            .map(|(i, &(f, d))| Lamp::tone(i as u16 + 1, [i as f64, 0.0, 3.0], 0.15, f, d))
            .collect();
        LampMap::new(lamps).unwrap()
    }

    /// A new registry of two lamps in `dir`, at version 1.
    fn two_lamps(dir: &Path) -> Registry {
        Registry::open(dir, Some(map(&[(2000.0, 0.5), (3000.0, 0.4)])), check_config(), 0.0).unwrap()
    }

    #[test]
    fn the_lamp_health_is_kept_over_a_restart_and_a_bad_file_is_named() {
        use crate::health::{HealthConfig, Monitor, SeenLamp, SightingsRecord};
        let tmp = tempfile::tempdir().unwrap();
        let registry = two_lamps(tmp.path());
        assert!(registry.load_health().unwrap().is_none(), "nothing kept yet");
        let mut monitor = Monitor::new(registry.map(), HealthConfig::default()).unwrap();
        let seen = SeenLamp {
            id: 1,
            named: true,
            frequency_hz: 2000.0,
            frequency_sigma_hz: 2.0,
            duty: 0.5,
            duty_sigma: 0.01,
            level: 0.8,
            saturated: false,
            clipped: false,
        };
        let record = SightingsRecord {
            robot: "r1".into(),
            stamp_s: 1.0,
            map_version: Some(1),
            camera_position: [0.0, 0.0, 0.25],
            seen: vec![seen],
            missed: vec![2],
        };
        monitor.sightings(&record, 5.0);
        registry.save_health(&monitor.state()).unwrap();
        drop(registry);
        let again = Registry::open(tmp.path(), None, check_config(), 10.0).unwrap();
        let mut restored = Monitor::new(again.map(), HealthConfig::default()).unwrap();
        restored.restore(again.load_health().unwrap().unwrap());
        assert_eq!(restored.report(1, 6.0), monitor.report(1, 6.0));
        std::fs::write(tmp.path().join(HEALTH_FILE), "{ not json").unwrap();
        let e = again.load_health().unwrap_err().to_string();
        assert!(e.contains("health.json"), "{e}");
    }

    fn hazard(lamp: u16, note: Option<&str>) -> ChangeRequest {
        ChangeRequest::SetHazard {
            lamp,
            note: note.map(str::to_owned),
            if_version: None,
        }
    }

    #[test]
    fn every_change_raises_the_version_and_survives_a_restart() {
        let dir = tempfile::tempdir().unwrap();
        let start = map(&[(2000.0, 0.5), (3000.0, 0.4)]);
        let mut r = Registry::open(dir.path(), Some(start.clone()), check_config(), 10.0).unwrap();
        assert_eq!(r.map_record().version, 1);
        let reply = r.apply(&hazard(2, Some("stairs")), 11.0).unwrap();
        assert!(reply.accepted, "{reply:?}");
        assert_eq!(reply.version, 2);
        // A note changes no fingerprint: recognition does not depend on it.
        assert_eq!(reply.fingerprint, start.fingerprint());
        assert_eq!(r.hazards().hazards.len(), 1);
        drop(r);
        // Restarted without the map, or with the map it now holds.
        let r = Registry::open(dir.path(), None, check_config(), 12.0).unwrap();
        assert_eq!(r.map_record().version, 2);
        assert_eq!(r.lamp(2).unwrap().hazard.as_deref(), Some("stairs"));
        let held = r.map().clone();
        drop(r);
        assert!(Registry::open(dir.path(), Some(held), check_config(), 12.0).is_ok());
        // With the map it started from: another map, refused, nothing lost.
        let err = Registry::open(dir.path(), Some(start), check_config(), 12.0)
            .err()
            .unwrap();
        assert!(matches!(err, StoreError::Conflict { version: 2, .. }), "{err}");
        let history = std::fs::read_to_string(dir.path().join(HISTORY_FILE)).unwrap();
        assert_eq!(history.lines().count(), 2, "{history}");
    }

    #[test]
    fn a_map_that_fails_the_check_is_refused_and_the_version_stays() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = two_lamps(dir.path());
        // A tone too fast for the camera's rows (stripes under 4 rows).
        let fast = map(&[(2000.0, 0.5), (20_000.0, 0.5)]);
        let reply = r
            .apply(
                &ChangeRequest::Load {
                    map_toml: fast.to_toml_string(),
                    origin: "fast.toml".to_owned(),
                    if_version: None,
                },
                1.0,
            )
            .unwrap();
        assert!(!reply.accepted);
        assert_eq!(reply.version, 1);
        assert!(reply.findings.iter().all(|f| f.severity == "error") && !reply.findings.is_empty());
        // And a new folder is not started with it.
        let other = tempfile::tempdir().unwrap();
        let err = Registry::open(other.path(), Some(fast), check_config(), 0.0)
            .err()
            .unwrap();
        assert!(matches!(err, StoreError::Refused { .. }), "{err}");
        assert!(!other.path().join(STATE_FILE).exists());
        // A map file that does not read is refused with its reason.
        let reply = r
            .apply(
                &ChangeRequest::Load {
                    map_toml: "[[lamp]]\nid = 1\n".to_owned(),
                    origin: "bad.toml".to_owned(),
                    if_version: None,
                },
                1.0,
            )
            .unwrap();
        assert!(
            !reply.accepted && reply.message.contains("bad.toml"),
            "{}",
            reply.message
        );
        assert_eq!(r.map_record().version, 1);
    }

    #[test]
    fn an_unknown_lamp_a_stale_version_and_a_repeat_change_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = two_lamps(dir.path());
        let reply = r.apply(&hazard(9, Some("spill")), 1.0).unwrap();
        assert!(!reply.accepted && reply.message.contains("lamp 9"), "{reply:?}");
        let stale = ChangeRequest::SetHazard {
            lamp: 1,
            note: Some("spill".to_owned()),
            if_version: Some(7),
        };
        let reply = r.apply(&stale, 1.0).unwrap();
        assert!(
            !reply.accepted && reply.message.contains("version 1, not 7"),
            "{reply:?}"
        );
        assert!(r.apply(&hazard(1, Some("spill")), 1.0).unwrap().accepted);
        let again = r.apply(&hazard(1, Some(" spill ")), 2.0).unwrap();
        assert!(again.accepted && again.version == 2 && again.message.contains("nothing changed"));
        // Cleared: version 3, and no note left.
        assert_eq!(r.apply(&hazard(1, None), 3.0).unwrap().version, 3);
        assert!(r.hazards().hazards.is_empty());
        // A note longer than a lamp can store fails the check.
        let long = "x".repeat(200);
        let reply = r.apply(&hazard(1, Some(&long)), 4.0).unwrap();
        assert!(
            !reply.accepted && reply.findings.iter().any(|f| f.kind == "firmware"),
            "{reply:?}"
        );
    }

    #[test]
    fn a_declared_hazard_keeps_its_warning_lamp() {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = check_config();
        cfg.hazards.push(crate::Hazard {
            name: "stairs".to_owned(),
            position: [1.0, 0.0],
            radius_m: 0.5,
        });
        let mut lamps = map(&[(2000.0, 0.5), (3000.0, 0.4)]).lamps().to_vec();
        lamps[1].hazard = Some("stairs".to_owned());
        let start = LampMap::new(lamps).unwrap();
        let mut r = Registry::open(dir.path(), Some(start), cfg, 0.0).unwrap();
        // Clearing the one note near the stairs would leave them unmarked.
        let reply = r.apply(&hazard(2, None), 1.0).unwrap();
        assert!(
            !reply.accepted && reply.findings.iter().any(|f| f.kind == "hazard"),
            "{reply:?}"
        );
        assert_eq!(r.map_record().version, 1);
        assert!(r.apply(&hazard(2, Some("stairs, 12 steps")), 1.0).unwrap().accepted);
    }

    #[test]
    fn a_change_that_cannot_be_written_is_not_taken() {
        let dir = tempfile::tempdir().unwrap();
        let state = dir.path().join("state");
        let mut r = two_lamps(&state);
        std::fs::remove_dir_all(&state).unwrap();
        let err = r.apply(&hazard(1, Some("spill")), 1.0).err().unwrap();
        assert!(err.to_string().contains("registry.json.new"), "{err}");
        assert_eq!(r.map_record().version, 1);
        assert!(r.hazards().hazards.is_empty());
    }

    #[test]
    fn a_damaged_state_file_is_named_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join(STATE_FILE);
        std::fs::write(&file, "{\"version\": 3").unwrap();
        let err = Registry::open(dir.path(), None, check_config(), 0.0).err().unwrap();
        assert!(err.to_string().contains(STATE_FILE), "{err}");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "{\"version\": 3");
        let empty = tempfile::tempdir().unwrap();
        let err = Registry::open(empty.path(), None, check_config(), 0.0).err().unwrap();
        assert!(matches!(err, StoreError::Empty { .. }), "{err}");
    }

    #[test]
    fn the_records_read_back_as_written() {
        let r = ChangeRequest::Load {
            map_toml: "x".to_owned(),
            origin: "m.toml".to_owned(),
            if_version: Some(4),
        };
        let text = serde_json::to_string(&r).unwrap();
        assert!(text.contains("\"change\":\"load\""), "{text}");
        assert_eq!(serde_json::from_str::<ChangeRequest>(&text).unwrap(), r);
        let h: ChangeRequest = serde_json::from_str(r#"{"change":"set_hazard","lamp":3}"#).unwrap();
        assert_eq!(h, hazard(3, None));
    }
}
