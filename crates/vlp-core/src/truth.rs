//! Ground truth of a simulated frame (`truth.jsonl`, one object a line).
//!
//! Conventions: the pose is that of the camera's optical centre in the world
//! frame at the frame's timestamp `t` (exposure midpoint of the middle row);
//! `yaw` follows the contract (rotation about world +z of the level mount),
//! in (-pi, pi]; lamp image points are distorted pixel coordinates.

use serde::{Deserialize, Serialize};

/// One lamp that the camera sees in a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LedTruth {
    /// LED-ID.
    pub id: u16,
    /// True image point of the lamp's centre (distorted pixels): column.
    pub u: f64,
    /// Row.
    pub v: f64,
    /// Radius of the lamp's image, pixels (mean over its outline).
    pub radius_px: f64,
    /// True when the whole disk lies inside the frame.
    pub complete: bool,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// The truth of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTruth {
    /// Frame index in the scenario, from 0.
    pub frame: u32,
    /// Image file, relative to the scenario folder.
    pub image: String,
    /// Timestamp, seconds.
    pub t: f64,
    /// Optical centre, metres, world frame.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub z: f64,
    /// Heading, radians, (-pi, pi].
    pub yaw: f64,
    /// The robot's roll, radians (0 on a level floor, and then not
    /// written).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub roll: f64,
    /// Its pitch, radians (`world_from_base = Rz(yaw) Ry(pitch) Rx(roll)`).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub pitch: f64,
    /// Lamps whose centre projects inside the frame.
    pub leds: Vec<LedTruth>,
}

impl FrameTruth {
    /// One JSON line (no trailing newline).
    pub fn to_json_line(&self) -> String {
        // Serialising plain numbers and strings cannot fail.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Parses a `truth.jsonl` text; errors name the line.
    pub fn parse_jsonl(text: &str, file: &std::path::Path) -> Result<Vec<Self>, crate::FormatError> {
        text.lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l).map_err(|e| crate::FormatError::Syntax {
                    origin: crate::Origin::file(file).item(format!("line {}", i + 1)),
                    message: e.to_string(),
                })
            })
            .collect()
    }
}

/// The lamp of `leds` whose true centre is nearest the image point
/// `(u, v)`, and its distance in pixels (the first of equals).
pub fn nearest_led(leds: &[LedTruth], u: f64, v: f64) -> Option<(&LedTruth, f64)> {
    leds.iter()
        .map(|l| (l, (l.u - u).hypot(l.v - v)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Normalises an angle to (-pi, pi].
pub fn normalize_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = a.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_land_in_half_open_interval() {
        use std::f64::consts::PI;
        assert_eq!(normalize_angle(PI), PI);
        assert_eq!(normalize_angle(-PI), PI);
        assert!((normalize_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((normalize_angle(0.1 + 4.0 * PI) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn truth_round_trips_through_json() {
        let t = FrameTruth {
            frame: 3,
            image: "images/f0003.png".into(),
            t: 0.3,
            x: 0.5,
            y: 1.25,
            z: 0.25,
            yaw: -1.0,
            roll: 0.0,
            pitch: 0.0,
            leds: vec![LedTruth {
                id: 1,
                u: 812.4,
                v: 377.9,
                radius_px: 30.0,
                complete: true,
            }],
        };
        let line = t.to_json_line();
        let back = FrameTruth::parse_jsonl(&line, std::path::Path::new("t.jsonl")).unwrap();
        assert_eq!(back, vec![t]);
    }
}
