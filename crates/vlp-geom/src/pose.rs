//! Camera poses and the contract's yaw convention.

use nalgebra::{Rotation3, Vector3};

/// Rotation about world +z by `yaw` radians.
pub fn rz(yaw: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
}

/// The mount rotation of a rotation vector (radians, camera frame).
pub fn mount_from_rotation_vector(v: [f64; 3]) -> Rotation3<f64> {
    Rotation3::new(Vector3::new(v[0], v[1], v[2]))
}

/// Where the camera is and how it is turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Optical centre C, metres, world frame.
    pub position: Vector3<f64>,
    /// Heading of the level mount, radians.
    pub yaw: f64,
    /// Fixed tilt of the camera in its mount (identity for a perfect mount).
    pub mount: Rotation3<f64>,
}

impl CameraPose {
    /// A level camera (perfect mount).
    pub fn level(position: Vector3<f64>, yaw: f64) -> Self {
        Self {
            position,
            yaw,
            mount: Rotation3::identity(),
        }
    }

    /// `Rz(yaw) * mount`.
    pub fn world_from_camera(&self) -> Rotation3<f64> {
        rz(self.yaw) * self.mount
    }

    /// A world point in the camera frame: `R^T (P - C)`.
    pub fn world_to_camera(&self, p_world: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_camera().inverse() * (p_world - self.position)
    }

    /// A camera-frame point in the world frame: `R Pc + C`.
    pub fn camera_to_world(&self, p_camera: &Vector3<f64>) -> Vector3<f64> {
        self.world_from_camera() * p_camera + self.position
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_zero_maps_world_x_to_camera_x() {
        let pose = CameraPose::level(Vector3::new(1.0, 2.0, 0.25), 0.0);
        let pc = pose.world_to_camera(&Vector3::new(2.0, 2.0, 2.85));
        assert!((pc - Vector3::new(1.0, 0.0, 2.6)).norm() < 1e-12);
    }

    #[test]
    fn yaw_turns_the_camera_counter_clockwise_seen_from_above() {
        // Camera turned by +90 deg: its x axis points along world +y, so a
        // lamp at world +y of it has Xc > 0.
        let pose = CameraPose::level(Vector3::zeros(), std::f64::consts::FRAC_PI_2);
        let pc = pose.world_to_camera(&Vector3::new(0.0, 1.0, 2.0));
        assert!((pc - Vector3::new(1.0, 0.0, 2.0)).norm() < 1e-12);
        let back = pose.camera_to_world(&pc);
        assert!((back - Vector3::new(0.0, 1.0, 2.0)).norm() < 1e-12);
    }
}
