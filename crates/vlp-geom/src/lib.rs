//! Geometry of vlp: the camera model, the world/camera transforms, and the
//! position solvers (the seed's double-LED algorithm and least squares).
//!
//! Conventions (contract §1):
//! - world frame `map`: x, y on the floor, z up;
//! - camera frame (OpenCV): x right in the image, y down the image, z along
//!   the optical axis; a level camera looks up, its z equal to world +z;
//! - `world_from_camera = Rz(yaw) * mount`, with `mount` the fixed small
//!   tilt of the camera in its mount; a world point P is seen at
//!   `Pc = world_from_camera^T (P - C)`, C the optical centre;
//! - pixels (u, v) = (column, row), centre of pixel (0, 0) at (0.0, 0.0);
//! - "normalized" coordinates are `(Xc/Zc, Yc/Zc)`; "distorted normalized"
//!   are after plumb_bob distortion, before the intrinsic matrix.

pub mod camera;
pub mod circle;
pub mod hull;
pub mod lm;
pub mod pose;
pub mod solve;

pub use camera::{CameraModel, UndistortError};
pub use pose::{CameraPose, mount_from_rotation_vector, rz};
pub use solve::{
    DoubleLed, LampObservation, LeastSquares, PairChoice, PoseSolution, PositionSolver, SolveError, SolverConfig,
};
