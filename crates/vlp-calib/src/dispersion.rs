//! The seed's dispersion method (§IV-D, eqs 8-11), for any heading.
//!
//! The camera's optical centre stands at a known spot; each frame is located
//! with the camera as it is. A principal-point error `o` (pixels) moves every
//! located position by `-R (o h / f)`, `R` the frame's heading and `h` the
//! height of the lamps above the camera: the seed's eqs 8-11 take the mean
//! offset in the world frame, which is right only when every frame has the
//! same, axis-aligned heading. Here each frame's offset is turned back into
//! the camera frame by its own heading and scaled to pixels before the
//! centre of them all (their mean, or the centre of their smallest enclosing
//! circle) is taken. The correction is repeated with the corrected camera
//! until it no longer moves.

use nalgebra::{Matrix2, Vector2, Vector3};
use vlp_core::{CameraInfo, LampMap};
use vlp_geom::{CameraModel, rz};

use crate::{CalibError, FrameLamps, PoseSettings, corrected_camera, mount_of, smallest_enclosing_circle, solve_frame};

/// Which centre of the per-frame offsets is taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Centre {
    /// Their mean (the seed's choice "for timeliness"; the most efficient).
    #[default]
    Mean,
    /// The centre of their smallest enclosing circle (the seed's
    /// "dispersion circle"; depends on the extreme frames only).
    Circle,
}

/// Settings of the dispersion method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DispersionConfig {
    /// The known floor position of the optical centre, metres.
    pub at: [f64; 2],
    /// The optical centre's height, metres, when known (else estimated per frame).
    pub height: Option<f64>,
    /// Which centre.
    pub centre: Centre,
    /// Standard deviation of the map's lamp positions, metres (weights).
    pub lamp_position_sigma_m: f64,
}

impl DispersionConfig {
    /// Mean centre, height estimated, 3 mm survey.
    pub fn at(at: [f64; 2]) -> Self {
        Self {
            at,
            height: None,
            centre: Centre::Mean,
            lamp_position_sigma_m: 0.003,
        }
    }
}

/// The result of the dispersion method.
#[derive(Debug, Clone, PartialEq)]
pub struct DispersionCalibration {
    /// The corrected camera.
    pub camera: CameraInfo,
    /// New principal point minus the old, pixels.
    pub shift_px: Vector2<f64>,
    /// Standard deviation of the principal point (the scatter of the
    /// frames' offsets over the square root of their number), pixels.
    pub sigma_px: f64,
    /// Mean distance of the located positions from the known spot before
    /// correction, metres.
    pub mean_error_before_m: f64,
    /// The same after correction, metres.
    pub mean_error_after_m: f64,
    /// Radius of the smallest circle enclosing the corrected positions, metres.
    pub dispersion_radius_m: f64,
    /// Frames used.
    pub frames_used: usize,
    /// Frames that could not be located: (image, reason).
    pub frames_refused: Vec<(String, String)>,
    /// Corrections made.
    pub iterations: usize,
}

/// The located frames of one pass: each one's offset in camera-frame
/// pixels, position error and position; and the frames not located.
struct Pass {
    offsets: Vec<Vector2<f64>>,
    errors: Vec<f64>,
    positions: Vec<Vector2<f64>>,
    refused: Vec<(String, String)>,
}

fn locate_all(
    map: &LampMap,
    model: &CameraModel,
    mount: &nalgebra::Rotation3<f64>,
    frames: &[FrameLamps],
    cfg: &DispersionConfig,
) -> Pass {
    let settings = PoseSettings {
        height: cfg.height,
        lamp_position_sigma_m: cfg.lamp_position_sigma_m,
        calibration_sigma_px: 0.5,
    };
    let focal = Vector2::new(model.fx, model.fy);
    let mut pass = Pass {
        offsets: Vec::new(),
        errors: Vec::new(),
        positions: Vec::new(),
        refused: Vec::new(),
    };
    for f in frames {
        match solve_frame(map, model, mount, f, settings) {
            Ok(pose) => {
                let delta = Vector3::new(pose.position.x - cfg.at[0], pose.position.y - cfg.at[1], 0.0);
                let in_camera = mount.inverse() * (rz(pose.yaw).inverse() * delta);
                // Height of the lamps above the camera, over the lamps used.
                let heights: Vec<f64> = f
                    .points
                    .iter()
                    .filter_map(|p| map.get(p.id))
                    .map(|l| l.position[2] - pose.position.z)
                    .collect();
                let h = heights.iter().sum::<f64>() / heights.len().max(1) as f64;
                if !(h > 0.0) {
                    pass.refused
                        .push((f.image.clone(), "the lamps are not above the camera".into()));
                    continue;
                }
                pass.offsets.push(-in_camera.xy().component_mul(&focal) / h);
                pass.errors.push(delta.norm());
                pass.positions.push(pose.position.xy());
            }
            Err(e) => pass.refused.push((f.image.clone(), e)),
        }
    }
    pass
}

fn centre_of(points: &[Vector2<f64>], centre: Centre) -> Vector2<f64> {
    match centre {
        Centre::Mean => points.iter().sum::<Vector2<f64>>() / points.len().max(1) as f64,
        Centre::Circle => smallest_enclosing_circle(points).map_or_else(Vector2::zeros, |c| c.centre),
    }
}

/// The dispersion method: `frames` taken with the optical centre at `cfg.at`.
pub fn dispersion(
    camera: &CameraInfo,
    map: &LampMap,
    frames: &[FrameLamps],
    cfg: DispersionConfig,
) -> Result<DispersionCalibration, CalibError> {
    if !(cfg.at.iter().all(|v| v.is_finite()) && cfg.lamp_position_sigma_m >= 0.0) {
        return Err(CalibError::Config(format!("dispersion settings out of range: {cfg:?}")));
    }
    let mount = mount_of(camera);
    let mut model = CameraModel::from_info(camera);
    let mut iterations = 0;
    let mut before = None;
    loop {
        let Pass {
            offsets: offs,
            errors,
            positions,
            refused,
        } = locate_all(map, &model, &mount, frames, &cfg);
        if offs.is_empty() {
            let why = refused
                .first()
                .map_or_else(String::new, |(i, e)| format!(" ({i}: {e})"));
            return Err(CalibError::NotEnoughData(format!(
                "none of the {} frame(s) could be located{why}",
                frames.len()
            )));
        }
        let mean_error = errors.iter().sum::<f64>() / errors.len() as f64;
        let before_m = *before.get_or_insert(mean_error);
        let step = centre_of(&offs, cfg.centre);
        iterations += 1;
        if step.norm() > 1e-3 && iterations < 10 {
            model.cx += step.x;
            model.cy += step.y;
            continue;
        }
        // Converged: the offsets' scatter is the method's precision.
        let n = offs.len() as f64;
        let scatter = if offs.len() > 1 {
            let m = centre_of(&offs, Centre::Mean);
            let cov: Matrix2<f64> =
                offs.iter().map(|o| (o - m) * (o - m).transpose()).sum::<Matrix2<f64>>() / (n - 1.0);
            (cov.symmetric_eigenvalues().max().max(0.0) / n).sqrt()
        } else {
            f64::INFINITY
        };
        // The corrected positions' dispersion circle, in metres.
        let radius = smallest_enclosing_circle(&positions).map_or(0.0, |c| c.radius);
        let pp = Vector2::new(model.cx, model.cy);
        return Ok(DispersionCalibration {
            camera: corrected_camera(camera, pp, 1.0, camera.mount_rotation),
            shift_px: pp - Vector2::new(camera.cx(), camera.cy()),
            sigma_px: scatter,
            mean_error_before_m: before_m,
            mean_error_after_m: mean_error,
            dispersion_radius_m: radius,
            frames_used: offs.len(),
            frames_refused: refused,
            iterations,
        });
    }
}
