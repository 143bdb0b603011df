//! The robot's own sensors as files (contract §7): wheel odometry and an
//! IMU, one JSON object a line, on the frames' clock. The records are
//! shared by the simulator that writes them and `vlp track` that reads
//! them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{FormatError, Origin};

/// One odometry sample: the robot base's pose in its own drifting `odom`
/// frame, flattened to the floor (`nav_msgs/Odometry`'s pose).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdometryRecord {
    /// Time, seconds (the frames' clock).
    pub t: f64,
    /// Position in the odometry's frame, metres.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// Heading in the odometry's frame, radians.
    pub yaw: f64,
    /// Forward speed, m/s, base frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vx: Option<f64>,
    /// Turn rate about z, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wz: Option<f64>,
}

/// One IMU sample (`sensor_msgs/Imu`'s semantics): `orientation` is
/// `world_from_base` up to an unknown, slowly drifting rotation about z
/// (its roll and pitch are absolute, its yaw is not).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuRecord {
    /// Time, seconds (the frames' clock).
    pub t: f64,
    /// Quaternion `[qx, qy, qz, qw]`.
    pub orientation: [f64; 4],
    /// Rad/s about the base's x, y and z.
    pub angular_velocity: [f64; 3],
}

/// A record of a sensor file: its time and whether its numbers hold.
pub trait SensorRecord: Sized + for<'de> Deserialize<'de> + Serialize {
    /// The record's time, seconds.
    fn time_s(&self) -> f64;

    /// What is wrong with the record's values (a field and why), if
    /// anything: the JSON parser refuses what is not a finite number, this
    /// what is not a sensor's reading.
    fn check(&self) -> Option<(&'static str, String)>;

    /// One JSON line (no trailing newline).
    fn to_json_line(&self) -> String {
        // Plain numbers cannot fail to serialise.
        serde_json::to_string(self).unwrap_or_default()
    }
}

impl SensorRecord for OdometryRecord {
    fn time_s(&self) -> f64 {
        self.t
    }

    fn check(&self) -> Option<(&'static str, String)> {
        let values = [
            ("t", Some(self.t)),
            ("x", Some(self.x)),
            ("y", Some(self.y)),
            ("yaw", Some(self.yaw)),
        ];
        let optional = [("vx", self.vx), ("wz", self.wz)];
        values.into_iter().chain(optional).find_map(|(k, v)| {
            v.filter(|v| !v.is_finite())
                .map(|v| (k, format!("{v} is not a finite number")))
        })
    }
}

impl SensorRecord for ImuRecord {
    fn time_s(&self) -> f64 {
        self.t
    }

    fn check(&self) -> Option<(&'static str, String)> {
        if !self.t.is_finite() {
            return Some(("t", format!("{} is not a finite number", self.t)));
        }
        if !self.angular_velocity.iter().all(|v| v.is_finite()) {
            return Some(("angular_velocity", "values must be finite".into()));
        }
        let norm = self.orientation.iter().map(|q| q * q).sum::<f64>().sqrt();
        if !(norm.is_finite() && (norm - 1.0).abs() <= 1e-3) {
            return Some((
                "orientation",
                format!("[qx, qy, qz, qw] of length {norm}: a rotation's quaternion has length 1"),
            ));
        }
        None
    }
}

/// Parses a sensor file's text (`file` names it in errors): one record a
/// line, blank lines and `#` comments skipped, times not going backwards.
/// An error names the file, the line and the field.
pub fn parse_sensor_jsonl<R: SensorRecord>(text: &str, file: &Path) -> Result<Vec<R>, FormatError> {
    let origin = Origin::file(file);
    let mut out: Vec<R> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let here = origin.item(format!("line {}", i + 1));
        let record: R = serde_json::from_str(trimmed).map_err(|e| FormatError::Syntax {
            origin: here.clone(),
            message: e.to_string(),
        })?;
        if let Some((field, message)) = record.check() {
            return Err(FormatError::field(&here, field, message));
        }
        if let Some(prev) = out.last()
            && record.time_s() < prev.time_s()
        {
            return Err(FormatError::field(
                &here,
                "t",
                format!(
                    "{} s is before the previous line's {} s",
                    record.time_s(),
                    prev.time_s()
                ),
            ));
        }
        out.push(record);
    }
    Ok(out)
}

/// Reads a sensor file; see [`parse_sensor_jsonl`].
pub fn read_sensor_file<R: SensorRecord>(path: &Path) -> Result<Vec<R>, FormatError> {
    let text = std::fs::read_to_string(path).map_err(|source| FormatError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_sensor_jsonl(&text, path)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn odometry_lines_are_read_strictly_and_named_when_bad() {
        let f = Path::new("odom.jsonl");
        let ok = "# t x y yaw\n{\"t\": 0.0, \"x\": 1.0, \"y\": -0.5, \"yaw\": 0.1}\n\n{\"t\": 0.02, \"x\": 1.01, \"y\": -0.5, \"yaw\": 0.1, \"vx\": 0.5, \"wz\": 0.0}\n";
        let records: Vec<OdometryRecord> = parse_sensor_jsonl(ok, f).unwrap();
        assert_eq!(records.len(), 2);
        assert_eq!(records[1].vx, Some(0.5));
        let line = records[1].to_json_line();
        assert_eq!(parse_sensor_jsonl::<OdometryRecord>(&line, f).unwrap(), records[1..]);
        for (text, needles) in [
            (
                "{\"t\": 0.0, \"x\": 1.0, \"y\": 0.0}",
                &["odom.jsonl", "line 1", "yaw"][..],
            ),
            (
                "{\"t\": 0.0, \"x\": 1.0, \"y\": 0.0, \"yaw\": 0, \"z\": 3}",
                &["line 1", "unknown field `z`"],
            ),
            (
                "{\"t\": 0.0, \"x\": \"1.0\", \"y\": 0.0, \"yaw\": 0}",
                &["line 1", "string"],
            ),
            (
                "{\"t\": 1.0, \"x\": 0, \"y\": 0, \"yaw\": 0}\n{\"t\": 0.5, \"x\": 0, \"y\": 0, \"yaw\": 0}",
                &["line 2", "`t`", "before the previous"],
            ),
            (
                "{\"t\": 1e999, \"x\": 0, \"y\": 0, \"yaw\": 0}",
                &["line 1", "out of range"],
            ),
            ("[1, 2, 3]", &["line 1"]),
        ] {
            let e = parse_sensor_jsonl::<OdometryRecord>(text, f).unwrap_err().to_string();
            for n in needles {
                assert!(e.contains(n), "{text}: {e} lacks {n}");
            }
        }
    }

    #[test]
    fn an_imu_line_holds_a_rotation() {
        let f = Path::new("imu.jsonl");
        let ok = "{\"t\": 0.0, \"orientation\": [0, 0, 0, 1], \"angular_velocity\": [0, 0, 0.1]}";
        assert_eq!(parse_sensor_jsonl::<ImuRecord>(ok, f).unwrap().len(), 1);
        let bad = "{\"t\": 0.0, \"orientation\": [0, 0, 0, 2], \"angular_velocity\": [0, 0, 0.1]}";
        let e = parse_sensor_jsonl::<ImuRecord>(bad, f).unwrap_err().to_string();
        assert!(
            e.contains("line 1") && e.contains("orientation") && e.contains("length 1"),
            "{e}"
        );
    }
}
