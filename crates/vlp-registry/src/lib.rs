//! The lamp registry: what an installer does with a plant's lamps before a
//! robot relies on them.
//!
//! - [`mod@check`]: is a map usable with a camera? Tones the camera cannot
//!   resolve between lamps that can be in one frame, lamps whose images
//!   merge, tones outside the camera's band, declared hazards without a
//!   warning lamp, values the lamp firmware cannot store.
//! - [`mod@plan`]: tones for a list of lamp positions, so that lamps that can
//!   be seen together are far apart in tone.
//! - [`mod@commission`]: each lamp's signed configuration commands
//!   (`vlp-lamp`'s protocol), to send with any BLE tool.
//! - [`mod@files`]: the installer's other inputs (hazards, positions to
//!   plan, the signing key), read with errors that name file and entry.
//! - [`mod@send`]: those commands sent, each reply checked, over a
//!   [`send::LampLink`]: lamps simulated by the firmware's logic, or
//!   Bluetooth LE (`ble`, feature `ble`).
//! - [`mod@store`]: the plant's registry as a service keeps it: the map at a
//!   version that rises with every change, each new map checked and
//!   persisted before it is served; `service` (feature `zenoh`)
//!   serves it to a fleet.
//! - [`mod@health`]: lamp health from the robots' sightings: dead, dim and
//!   drifting lamps found before a robot gets lost under them.
//!
//! Conventions: SI units and the `map` frame of the contract; a lamp is
//! seen by a camera looking straight up from `camera_height_m` above the
//! floor (the lowest the robot carries it: the farthest, smallest and
//! least resolved the lamps ever look, and the widest view). Tone
//! separation is measured in what the camera sees: cycles of stripe drift
//! across a lamp's image for frequency, rows of on-run length for duty.

#[cfg(feature = "ble")]
pub mod ble;
pub mod check;
pub mod commission;
pub mod files;
pub mod health;
pub mod plan;
pub mod records;
pub mod send;
#[cfg(feature = "zenoh")]
pub mod service;
pub mod store;

pub use check::{CheckConfig, Finding, Hazard, Severity, check, check_notes};
pub use commission::{CommissionError, LampCommands, commission};
pub use plan::{PlanConfig, PlanError, plan};

use vlp_core::CameraInfo;

/// How a camera sees the ceiling: what both the check and the plan use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewing {
    /// Focal lengths, pixels.
    pub fx: f64,
    /// Focal lengths, pixels.
    pub fy: f64,
    /// Image size, pixels.
    pub width: f64,
    /// Image size, pixels.
    pub height: f64,
    /// Seconds between row starts.
    pub line_time_s: f64,
    /// Height of the optical centre above the floor, metres.
    pub camera_height_m: f64,
}

/// Two tones are told apart by frequency when their stripes drift apart by
/// at least this many cycles across the smaller lamp image (half a cycle:
/// the patterns are then in opposite phase at one end of the lamp).
pub const MIN_DRIFT_CYCLES: f64 = 0.5;
/// Two tones are told apart by duty when their on-runs differ by at least
/// this many rows at the shorter period (a row of exposure blur each side).
pub const MIN_DUTY_ROWS: f64 = 2.0;
/// A lamp image should hold at least this many stripe periods: with
/// fewer, the period is bounded rather than measured.
pub const MIN_PERIODS: f64 = 2.0;
/// Lamp images closer than this many pixels, edge to edge, merge into one
/// region for the detector.
pub const MIN_GAP_PX: f64 = 12.0;

impl Viewing {
    /// The camera's view from `camera_height_m`.
    pub fn new(camera: &CameraInfo, camera_height_m: f64) -> Self {
        Self {
            fx: camera.fx(),
            fy: camera.fy(),
            width: f64::from(camera.width),
            height: f64::from(camera.height),
            line_time_s: camera.line_time_s,
            camera_height_m,
        }
    }

    /// Vertical distance from the camera to a lamp at height `z`.
    pub fn distance(&self, z: f64) -> f64 {
        (z - self.camera_height_m).max(1e-3)
    }

    /// Rows a lamp of `diameter` at height `z` spans.
    pub fn rows_spanned(&self, diameter: f64, z: f64) -> f64 {
        self.fy * diameter / self.distance(z)
    }

    /// The largest horizontal distance between two lamps at height `z`
    /// that can both be in one frame: the diagonal of the ceiling area the
    /// frame covers.
    pub fn covisible_distance(&self, z: f64) -> f64 {
        let h = self.distance(z);
        (self.width * h / self.fx).hypot(self.height * h / self.fy)
    }

    /// The highest frequency whose stripes are at least 4 rows wide.
    pub fn max_frequency_hz(&self) -> f64 {
        1.0 / (4.0 * self.line_time_s)
    }

    /// How well two tones are told apart by a lamp image of `rows`: 1 at
    /// the threshold ([`MIN_DRIFT_CYCLES`] or [`MIN_DUTY_ROWS`], whichever
    /// is met better), more is better.
    pub fn separation(&self, a: (f64, f64), b: (f64, f64), rows: f64) -> f64 {
        let drift = (a.0 - b.0).abs() * rows * self.line_time_s;
        let shorter_period_rows = 1.0 / (a.0.max(b.0) * self.line_time_s);
        let duty_rows = (a.1 - b.1).abs() * shorter_period_rows;
        (drift / MIN_DRIFT_CYCLES).max(duty_rows / MIN_DUTY_ROWS)
    }
}

/// A map's tone as the lamp firmware stores it: millihertz and basis
/// points, rounded.
pub fn firmware_tone(frequency_hz: f64, duty: f64) -> vlp_lamp::Tone {
    vlp_lamp::Tone {
        frequency_mhz: (frequency_hz * 1000.0).round() as u32,
        duty_bp: (duty * 10_000.0).round() as u16,
    }
}

/// The share of a lamp image's rows the detector reads (the middle 92 %).
pub const PROFILE_FRACTION: f64 = 0.92;

/// Coded lamps' capacity: the most ID bits (at most 16) an OOK-1 frame
/// can carry for a lamp of `diameter_m` at `distance_m` from the camera
/// when a chip spans `rows_per_chip` rows: a whole frame (plus one row's
/// exposure) must fit the rows the detector reads of the lamp's image.
/// 0 when not even a 1-bit frame fits.
pub fn code_capacity_bits(camera: &CameraInfo, diameter_m: f64, distance_m: f64, rows_per_chip: f64) -> u32 {
    let rows = PROFILE_FRACTION * camera.fy() * diameter_m / distance_m.max(1e-6);
    let exposure_rows = camera.exposure_time_s / camera.line_time_s;
    if !(rows_per_chip > 0.0) {
        return 0;
    }
    let chips = ((rows - exposure_rows) / rows_per_chip).floor();
    // 5 preamble chips, then 2 chips for each ID and CRC bit.
    let bits = ((chips - 5.0) / 2.0).floor() - f64::from(vlp_lamp::code::CRC_BITS);
    bits.clamp(0.0, f64::from(vlp_lamp::code::MAX_BITS)) as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_coded_plant_fits_its_frame_and_a_small_far_lamp_does_not() {
        let cam = CameraInfo::new(
            "c", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2.0e-5,
        )
        .unwrap_or_else(|e| unreachable!("{e}"));
        let c = 1.0 / (21_000.0 * 1.85e-5);
        // The built-in coded plant: 0.25 m lamps 2.6 m above the camera, 8 bits.
        assert!(code_capacity_bits(&cam, 0.25, 2.6, c) >= 8);
        assert_eq!(code_capacity_bits(&cam, 0.15, 6.0, c), 0);
        // Twice the distance, half the rows: fewer bits.
        assert!(code_capacity_bits(&cam, 0.25, 5.2, c) < code_capacity_bits(&cam, 0.25, 2.6, c));
    }
}
