//! The test camera, detector settings and renderer shared by this crate's
//! integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::Rotation3;
use vlp_geom::CameraModel;
use vlp_sim::{Renderer, RendererConfig, SensorConfig, SimLamp};
use vlp_vision::DetectorConfig;

pub const LINE_TIME: f64 = 1.85e-5;
pub const EXPOSURE: f64 = 2e-5;

/// A 640 x 480 crop of the seed platform's camera (same focal length and
/// lens), so that many frames render quickly.
pub fn camera() -> CameraModel {
    CameraModel {
        fx: 1100.0,
        fy: 1100.0,
        skew: 0.0,
        cx: 331.0,
        cy: 236.0,
        distortion: [-0.08, 0.012, 2e-4, -1e-4, 0.0],
        width: 640,
        height: 480,
    }
}

/// Detector settings for [`camera`] and tones of 2000 Hz and faster.
pub fn detector_config() -> DetectorConfig {
    DetectorConfig {
        block_px: 4,
        noise_sigmas: 8.0,
        relative_gate: 0.08,
        min_signal_fraction: 0.015,
        max_dark_run_rows: 0.65 / (2000.0 * LINE_TIME) * 1.25 + 2.0,
        min_diameter_px: 8.0,
        max_diameter_px: 240.0,
        max_candidates: 400,
        exposure_rows: EXPOSURE / LINE_TIME,
        min_period_rows: 8.0,
        max_period_rows: 40.0,
        keep_unstriped: false,
        rectangles: false,
    }
}

/// A renderer of `lamps` through [`camera`], level, with `sensor`.
pub fn renderer(lamps: Vec<SimLamp>, sensor: SensorConfig, seed: u64) -> Renderer {
    Renderer::new(RendererConfig {
        camera: camera(),
        line_time_s: LINE_TIME,
        exposure_time_s: EXPOSURE,
        mount: Rotation3::identity(),
        lamps,
        sensor,
        seed,
    })
    .unwrap()
}
