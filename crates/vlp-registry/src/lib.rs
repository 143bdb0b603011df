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
//!
//! Conventions: SI units and the `map` frame of the contract; a lamp is
//! seen by a camera looking straight up from `camera_height_m` above the
//! floor (the lowest the robot carries it: the farthest, smallest and
//! least resolved the lamps ever look, and the widest view). Tone
//! separation is measured in what the camera sees: cycles of stripe drift
//! across a lamp's image for frequency, rows of on-run length for duty.

pub mod check;
pub mod commission;
pub mod plan;

pub use check::{CheckConfig, Finding, Hazard, Severity, check};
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
