//! Camera calibration for visible light positioning.
//!
//! Conventions are the contract's (`interfaces.md` §1 and §5): world frame
//! `map` (z up), OpenCV camera frame, `world_from_camera = Rz(yaw) * mount`,
//! pixels with the centre of pixel (0, 0) at (0, 0). Inputs are the lamps
//! each frame shows — LED-ID and measured centre in distorted pixels — so
//! this crate knows nothing of images; outputs are corrected camera files.
//!
//! Three methods:
//! - [`rotation()`] (the seed's eqs 6-7): frames at one spot while the camera
//!   turns about the vertical. Each lamp's image traces a circle about the
//!   pixel that sees the turning axis; their common centre, fitted by least
//!   squares, becomes the principal point.
//! - [`dispersion()`] (the seed's eqs 8-11): frames at a known spot. Each
//!   frame's position error, turned back into the camera frame by its own
//!   heading and scaled to pixels, is the principal point's error; their
//!   mean (or the centre of their smallest enclosing circle) corrects it.
//! - [`joint()`]: every recording at once, by nonlinear least squares on the
//!   reprojection error: principal point, mount tilt, and (where the
//!   recordings determine them) focal length, camera height and the
//!   camera's lever arm from the robot's turning axis, each with its
//!   standard deviation.
//!
//! What each really estimates: a principal-point error and a mount tilt
//! move the image almost alike (a tilt of `t` rad moves it by `f t` px near
//! the centre and by `f t / cos^2` of the field angle elsewhere). The
//! rotation and dispersion methods fit a yaw-only model, so they fold the
//! tilt into the principal point: they find the pixel that sees the world
//! vertical, exact near the image centre and off by `f t tan^2` towards the
//! edges. The rotation method moreover finds the pixel that sees the
//! *turning axis*: a camera that circles the axis at radius `d` (a robot
//! turning on the spot) puts it `f d / h` px from the vertical's pixel, `h`
//! the height of the lamps above the camera. The dispersion method takes in
//! whatever else is wrong at the calibration spot (lamp survey errors, the
//! lens's distortion there) and corrects it there. The joint method
//! separates principal point and tilt by the `1 / cos^2` difference, needs
//! only the recordings the seed makes, and states what they leave
//! undetermined.

mod circle;
mod dispersion;
mod joint;
mod rotation;

pub use circle::{Circle, smallest_enclosing_circle};
pub use dispersion::{Centre, DispersionCalibration, DispersionConfig, dispersion};
pub use joint::{Estimate, JointCalibration, JointConfig, Recording, Station, joint};
pub use rotation::{LampCircle, RotationCalibration, RotationConfig, rotation};

use nalgebra::{Rotation3, Vector2, Vector3};
use vlp_core::{CameraInfo, LampMap};
use vlp_geom::{CameraModel, LampObservation, LeastSquares, PoseSolution, PositionSolver, SolverConfig};

/// One recognised lamp in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LampPoint {
    /// LED-ID.
    pub id: u16,
    /// Measured centre, distorted pixels.
    pub centre_px: Vector2<f64>,
    /// Standard deviation of the measured centre, pixels.
    pub sigma_px: f64,
}

/// The lamps one frame shows.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLamps {
    /// Where the frame came from (an image path), for messages.
    pub image: String,
    /// Its recognised lamps.
    pub points: Vec<LampPoint>,
}

/// Why a calibration could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    /// Too little data.
    #[error("not enough data: {0}")]
    NotEnoughData(String),
    /// The data do not determine the quantity.
    #[error("the recordings cannot determine {0}")]
    Undetermined(String),
    /// A setting is out of range.
    #[error("{0}")]
    Config(String),
}

/// How many standard deviations make a point an outlier (after robust scaling).
const OUTLIER_SIGMAS: f64 = 5.0;

/// The camera file with a new principal point, focal length and mount.
fn corrected_camera(
    base: &CameraInfo,
    principal_point: Vector2<f64>,
    focal_scale: f64,
    mount: Option<[f64; 3]>,
) -> CameraInfo {
    let mut out = base.clone();
    // Both setters keep `projection_matrix` in agreement.
    out.set_focal_lengths(base.fx() * focal_scale, base.fy() * focal_scale);
    out.set_principal_point(principal_point.x, principal_point.y);
    out.mount_rotation = mount;
    out
}

/// The camera's tilt of a camera file (identity when it gives none).
fn mount_of(camera: &CameraInfo) -> Rotation3<f64> {
    camera
        .mount_rotation
        .map_or_else(Rotation3::identity, vlp_geom::mount_from_rotation_vector)
}

/// Settings of a single-frame pose solve inside a calibration.
#[derive(Debug, Clone, Copy)]
struct PoseSettings {
    height: Option<f64>,
    lamp_position_sigma_m: f64,
    calibration_sigma_px: f64,
}

/// Solves one frame's pose with a candidate camera: the pipeline's least
/// squares, on the lamps' measured centres re-undistorted through it.
fn solve_frame(
    map: &LampMap,
    camera: &CameraModel,
    mount: &Rotation3<f64>,
    frame: &FrameLamps,
    settings: PoseSettings,
) -> Result<PoseSolution, String> {
    let focal = 0.5 * (camera.fx + camera.fy);
    let mut obs = Vec::with_capacity(frame.points.len());
    for p in &frame.points {
        let Some(lamp) = map.get(p.id) else {
            return Err(format!("lamp {} is not in the map", p.id));
        };
        let ray = camera.unproject(p.centre_px).map_err(|e| e.to_string())?;
        // The survey error in pixels, seen from the floor (or the given
        // height): a weight, which needs no better distance than that.
        let depth = (lamp.position[2] - settings.height.unwrap_or(0.0)).max(0.5);
        let survey_px = focal * settings.lamp_position_sigma_m / depth;
        obs.push(LampObservation {
            id: p.id,
            lamp_in_world: Vector3::from(lamp.position),
            ray_in_camera: ray,
            sigma_px: (p.sigma_px.powi(2) + survey_px.powi(2) + settings.calibration_sigma_px.powi(2)).sqrt(),
        });
    }
    let mut cfg = SolverConfig::new(focal);
    cfg.mount = *mount;
    cfg.height = settings.height;
    LeastSquares { config: cfg }.solve(&obs).map_err(|e| e.to_string())
}

/// Median of a slice (NaN-free input); 0 for an empty one.
fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Robust scale of normalised residuals (1.4826 MAD about zero), at least 1:
/// points beyond `OUTLIER_SIGMAS` of it are outliers.
fn robust_scale(residuals: &[f64]) -> f64 {
    let mut a: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
    (1.4826 * median(&mut a)).max(1.0)
}
