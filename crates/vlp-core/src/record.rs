//! The output records of `vlp locate` and `vlp track`: one JSON object a
//! line per frame (`docs/interfaces.md`, "vlp locate" and "vlp track").
//! Written and read through the same types, so what a writer puts in a
//! line is what `vlp eval` and other readers get back.
//!
//! Units: metres, radians, seconds, hertz; image points in distorted
//! pixels as measured in the frame. A value that is not a number (a sigma
//! the data cannot give) is written `null`, as JSON has no NaN; readers get
//! it back as `None` (optional fields) or NaN (the covariance).

use serde::{Deserialize, Deserializer, Serialize};

/// One frame's line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The image as given (a path, or a bag's topic and message).
    pub image: String,
    /// True when the frame has a pose.
    pub ok: bool,
    /// Why the frame has no pose (`ok` false).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Optical centre, world frame, metres (required when `ok`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    /// See `x`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    /// Height above the floor, metres, when the method determined it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<f64>,
    /// Heading of the camera mount about world +z, radians, in (-pi, pi].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<f64>,
    /// The recognised lamps that fixed the pose (absent when `ok` is false;
    /// empty for a frame bridged by the filter).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leds: Option<Vec<LedRecord>>,
    /// Covariance of (x, y, yaw), m, m, rad, row-major.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "matrix_or_null"
    )]
    pub covariance: Option<[[f64; 3]; 3]>,
    /// RMS reprojection error of the used lamps, pixels.
    #[serde(default, rename = "reprojection_px", skip_serializing_if = "Option::is_none")]
    pub reprojection_rms_px: Option<f64>,
    /// Recognised lamps the solver left out as inconsistent with the rest.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rejected_leds: Vec<LedRecord>,
    /// Lamp-like regions the recogniser would not name.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unknown_leds: Vec<UnknownRecord>,
    /// Hazard notes of the recognised lamps, nearest first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hazards: Vec<HazardRecord>,
    /// The frame's timestamp, seconds (a sequence's frames, a bag's
    /// messages).
    #[serde(default, rename = "t", skip_serializing_if = "Option::is_none")]
    pub t_s: Option<f64>,
    /// Where a tracked frame's pose came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<PoseSource>,
    /// A tracked frame's velocity in the world frame, m/s `[vx, vy]`.
    #[serde(default, rename = "velocity", skip_serializing_if = "Option::is_none")]
    pub velocity_m_s: Option<[f64; 2]>,
    /// A tracked frame's turn rate, rad/s.
    #[serde(default, rename = "yaw_rate", skip_serializing_if = "Option::is_none")]
    pub yaw_rate_rad_s: Option<f64>,
    /// The robot's roll the pose accounts for, radians (from an IMU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll: Option<f64>,
    /// Its pitch, radians (`world_from_base = Rz(yaw) Ry(pitch) Rx(roll)`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pitch: Option<f64>,
    /// Why a tracked frame's pose is not its own measurement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Time spent on the frame, seconds, when a tool measured it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_s: Option<f64>,
}

impl FrameRecord {
    /// A line with only its image: every field empty.
    fn bare(image: String, ok: bool) -> Self {
        Self {
            image,
            ok,
            error: None,
            x: None,
            y: None,
            z: None,
            yaw: None,
            leds: None,
            covariance: None,
            reprojection_rms_px: None,
            rejected_leds: Vec::new(),
            unknown_leds: Vec::new(),
            hazards: Vec::new(),
            t_s: None,
            source: None,
            velocity_m_s: None,
            yaw_rate_rad_s: None,
            roll: None,
            pitch: None,
            note: None,
            time_s: None,
        }
    }

    /// The line of a frame that has no pose.
    pub fn failed(image: impl Into<String>, error: impl Into<String>) -> Self {
        Self {
            error: Some(error.into()),
            ..Self::bare(image.into(), false)
        }
    }

    /// The line of a frame with a pose: x, y, yaw and the lamps that fixed
    /// it; the rest is left for the writer to fill.
    pub fn located(image: impl Into<String>, xy_yaw: [f64; 3], leds: Vec<LedRecord>) -> Self {
        Self {
            x: Some(xy_yaw[0]),
            y: Some(xy_yaw[1]),
            yaw: Some(xy_yaw[2]),
            leds: Some(leds),
            ..Self::bare(image.into(), true)
        }
    }

    /// x, y and yaw, when the frame has a pose.
    pub fn xy_yaw(&self) -> Option<[f64; 3]> {
        match (self.ok, self.x, self.y, self.yaw) {
            (true, Some(x), Some(y), Some(yaw)) => Some([x, y, yaw]),
            _ => None,
        }
    }

    /// Reads one line, checking what the contract requires of it: `x`,
    /// `y` and `yaw` when `ok`. The error names the field (`leds[2].id`).
    pub fn parse_line(line: &str) -> Result<Self, RecordError> {
        let de = &mut serde_json::Deserializer::from_str(line);
        let record: Self = serde_path_to_error::deserialize(de).map_err(|e| RecordError {
            field: e.path().to_string(),
            message: e.into_inner().to_string(),
        })?;
        if record.ok && record.xy_yaw().is_none() {
            return Err(RecordError {
                field: ".".into(),
                message: "`ok` is true but `x`, `y` or `yaw` is missing".into(),
            });
        }
        Ok(record)
    }

    /// The line as written: one JSON object, no newline.
    pub fn to_json_line(&self) -> String {
        // A struct of strings, numbers and arrays always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// A line that is not a frame record.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}{message}", if field == "." { String::new() } else { format!("`{field}`: ") })]
pub struct RecordError {
    /// Where in the line, as a path (`leds[2].id`; `.` for the whole).
    pub field: String,
    /// What is wrong there.
    pub message: String,
}

/// A recognised lamp in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LedRecord {
    /// LED-ID.
    pub id: u16,
    /// The image point used for it, distorted pixels: column.
    pub u: f64,
    /// Row.
    pub v: f64,
    /// The point's standard deviation, pixels (the larger of its two
    /// axes').
    #[serde(default, rename = "centre_sigma", skip_serializing_if = "Option::is_none")]
    pub centre_sigma_px: Option<f64>,
    /// The frequency its stripes read, hertz.
    #[serde(default, rename = "frequency", skip_serializing_if = "Option::is_none")]
    pub frequency_hz: Option<f64>,
    /// Its standard deviation, hertz (`null` where the stripes cannot give
    /// one).
    #[serde(default, rename = "frequency_sigma", skip_serializing_if = "Option::is_none")]
    pub frequency_sigma_hz: Option<f64>,
    /// The duty its stripes read (on fraction).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty: Option<f64>,
    /// Its standard deviation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duty_sigma: Option<f64>,
}

/// A lamp-like region that was not named.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnknownRecord {
    /// Centre, distorted pixels: column.
    pub u: f64,
    /// Row.
    pub v: f64,
    /// Why it was not named.
    #[serde(default)]
    pub reason: String,
}

/// A recognised lamp's hazard note.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HazardRecord {
    /// The lamp's LED-ID.
    pub id: u16,
    /// Its map's note.
    pub hazard: String,
    /// Horizontal distance from the reported position to the point under
    /// the lamp, metres.
    #[serde(rename = "distance")]
    pub distance_m: f64,
}

/// Where a tracked frame's pose came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PoseSource {
    /// This frame's lamps fixed it.
    Measured,
    /// Bridged from earlier frames.
    Predicted,
    /// Dead-reckoned with the wheel odometry from the last fix.
    Odometry,
    /// Fixed by a single lamp, with the heading the filter carries.
    #[serde(rename = "one-lamp")]
    OneLamp,
}

/// A 3 x 3 matrix whose entries may be `null` (not a number when written).
fn matrix_or_null<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[[f64; 3]; 3]>, D::Error> {
    let m: Option<[[Option<f64>; 3]; 3]> = Option::deserialize(d)?;
    Ok(m.map(|m| m.map(|row| row.map(|x| x.unwrap_or(f64::NAN)))))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_written_line_reads_back_the_same() {
        let mut r = FrameRecord::located(
            "f.png",
            [0.5, -1.25, 3.0],
            vec![LedRecord {
                id: 7,
                u: 10.5,
                v: 20.25,
                centre_sigma_px: Some(0.125),
                frequency_hz: Some(1000.0),
                frequency_sigma_hz: Some(0.5),
                duty: Some(0.5),
                duty_sigma: Some(0.01),
            }],
        );
        r.covariance = Some([[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-4]]);
        r.t_s = Some(1.5);
        r.source = Some(PoseSource::Predicted);
        let line = r.to_json_line();
        assert_eq!(FrameRecord::parse_line(&line).unwrap(), r);
        assert!(line.contains(r#""source":"predicted""#), "{line}");
    }

    #[test]
    fn not_a_number_is_written_null_and_read_back() {
        let mut r = FrameRecord::located("f.png", [0.0; 3], Vec::new());
        r.covariance = Some([[f64::NAN, 0.0, 0.0], [0.0; 3], [0.0; 3]]);
        let line = r.to_json_line();
        assert!(line.contains("[[null,0.0,0.0]"), "{line}");
        let back = FrameRecord::parse_line(&line).unwrap();
        assert!(back.covariance.unwrap()[0][0].is_nan());
    }

    #[test]
    fn a_located_line_without_its_pose_is_refused() {
        let e = FrameRecord::parse_line(r#"{"image":"a","ok":true,"x":1.0}"#).unwrap_err();
        assert!(e.to_string().contains("`yaw`"), "{e}");
        let e =
            FrameRecord::parse_line(r#"{"image":"a","ok":true,"leds":[{"id":7,"u":1,"v":2},{"id":-1}]}"#).unwrap_err();
        assert_eq!(e.field, "leds[1].id", "{e}");
        let failed = FrameRecord::parse_line(r#"{"image":"a","ok":false,"error":"no lamps"}"#).unwrap();
        assert_eq!(failed, FrameRecord::failed("a", "no lamps"));
    }
}
