//! Invariants of the camera model over random lenses and points.
#![allow(clippy::unwrap_used)]

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use vlp_geom::{CameraModel, CameraPose, mount_from_rotation_vector};

fn lens() -> impl Strategy<Value = CameraModel> {
    (
        300.0f64..3000.0,
        -0.01f64..0.01,
        prop::array::uniform2(-50.0f64..50.0),
        -0.3f64..0.1,
        -0.05f64..0.05,
        prop::array::uniform2(-1e-3f64..1e-3),
        -0.01f64..0.01,
    )
        .prop_map(|(f, aspect, pp, k1, k2, p, k3)| CameraModel {
            fx: f,
            fy: f * (1.0 + aspect),
            skew: 0.0,
            cx: 1023.5 + pp[0],
            cy: 767.5 + pp[1],
            distortion: [k1, k2, p[0], p[1], k3],
            width: 2048,
            height: 1536,
        })
}

proptest! {
    #[test]
    fn undistort_inverts_distort_inside_the_lens_field(cam in lens(), a in 0.0f64..std::f64::consts::TAU, s in 0.0f64..1.0) {
        // Points within 90 % of the monotonic field (and 60 degrees).
        let r_max = (cam.field_limit_r2().min(3.0) * 0.81).sqrt();
        let n = Vector2::new(a.cos(), a.sin()) * (s * r_max);
        let d = cam.distort(n);
        let back = cam.undistort_normalized(d).unwrap();
        // In pixels: a micropixel or better.
        prop_assert!((back - n).norm() * cam.fx < 1e-6, "{} px", (back - n).norm() * cam.fx);
    }

    #[test]
    fn world_to_camera_and_back(x in -10.0f64..10.0, y in -10.0f64..10.0, yaw in -4.0f64..4.0,
                                tilt in prop::array::uniform3(-0.05f64..0.05),
                                p in prop::array::uniform3(-20.0f64..20.0)) {
        let pose = CameraPose { position: Vector3::new(x, y, 0.3), yaw, mount: mount_from_rotation_vector(tilt) };
        let pw = Vector3::from(p);
        let back = pose.camera_to_world(&pose.world_to_camera(&pw));
        prop_assert!((back - pw).norm() < 1e-12);
        // Distances are kept: a rotation, not a scaling.
        prop_assert!(((pose.world_to_camera(&pw)).norm() - (pw - pose.position).norm()).abs() < 1e-12);
    }
}
