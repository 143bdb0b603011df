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

/// A camera pose under a ceiling, and 2 to 6 lamps it sees (within 60
/// degrees of its axis), at heights that may differ by up to 0.4 m.
fn scene() -> impl Strategy<Value = (CameraPose, Vec<Vector3<f64>>)> {
    (
        prop::array::uniform2(-20.0f64..20.0),
        -0.5f64..1.5,
        -std::f64::consts::PI..std::f64::consts::PI,
        prop::array::uniform3(-0.01f64..0.01),
        2.0f64..8.0,
        prop::collection::vec((prop::array::uniform2(-1.5f64..1.5), -0.2f64..0.2), 2..7),
    )
        .prop_map(|(xy, z, yaw, tilt, ceiling, lamps)| {
            let pose = CameraPose {
                position: Vector3::new(xy[0], xy[1], z),
                yaw,
                mount: mount_from_rotation_vector(tilt),
            };
            let lamps = lamps
                .into_iter()
                .map(|(d, dz)| {
                    let h = ceiling + dz;
                    Vector3::new(xy[0] + d[0] * h / 1.5, xy[1] + d[1] * h / 1.5, z + h)
                })
                .collect();
            (pose, lamps)
        })
}

fn observations(pose: &CameraPose, lamps: &[Vector3<f64>]) -> Vec<vlp_geom::LampObservation> {
    lamps
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let pc = pose.world_to_camera(p);
            vlp_geom::LampObservation {
                id: i as u16,
                lamp_in_world: *p,
                ray_in_camera: Vector2::new(pc.x / pc.z, pc.y / pc.z),
                sigma_px: 0.1,
            }
        })
        .collect()
}

/// Lamps farther apart than 5 cm on the floor plane, so pairs are defined.
fn separated(lamps: &[Vector3<f64>]) -> bool {
    lamps
        .iter()
        .enumerate()
        .all(|(i, a)| lamps[i + 1..].iter().all(|b| (a - b).xy().norm() > 0.05))
}

/// Whether a second camera height, below both lamps, explains the spacing
/// of lamps `a` and `b` as well as the true one: the other root of the
/// pair's quadratic (roots sum to `2 g.h / |h|^2`), computed from the pose.
fn ambiguous_pair(pose: &CameraPose, a: &vlp_geom::LampObservation, b: &vlp_geom::LampObservation) -> bool {
    let level = |o: &vlp_geom::LampObservation| {
        let d = pose.mount * Vector3::new(o.ray_in_camera.x, o.ray_in_camera.y, 1.0);
        Vector2::new(d.x / d.z, d.y / d.z)
    };
    let (ra, rb) = (level(a), level(b));
    let (pa, pb) = (a.lamp_in_world, b.lamp_in_world);
    let (g, h) = (pb.z * rb - pa.z * ra, rb - ra);
    let other = 2.0 * g.dot(&h) / h.norm_squared() - pose.position.z;
    other < pa.z.min(pb.z)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Every solver recovers the pose, or, where a pair of lamps without a
    /// known height admits a second camera height, refuses: never a wrong
    /// pose.
    #[test]
    fn solvers_recover_the_pose_from_exact_projections((pose, lamps) in scene()) {
        use vlp_geom::{DoubleLed, LeastSquares, PairChoice, PositionSolver, SolveError, SolverConfig};
        prop_assume!(separated(&lamps));
        let obs = observations(&pose, &lamps);
        let mut config = SolverConfig::new(1100.0);
        config.mount = pose.mount;
        let (i, j) = vlp_geom::solve::widest_pair(&obs);
        for height in [None, Some(pose.position.z)] {
            config.height = height;
            let refusable = |a, b| height.is_none() && ambiguous_pair(&pose, &obs[a], &obs[b]);
            match (LeastSquares { config }.solve(&obs)) {
                Ok(ls) => {
                    prop_assert!((ls.position - pose.position).norm() < 1e-6, "least squares {} vs {}", ls.position, pose.position);
                    prop_assert!(vlp_core::normalize_angle(ls.yaw - pose.yaw).abs() < 1e-8);
                    prop_assert!(ls.lamps_rejected.is_empty());
                }
                Err(e) => prop_assert!(obs.len() == 2 && refusable(0, 1) && matches!(e, SolveError::Degenerate(_)), "{e}"),
            }
            match (DoubleLed { config, pair: PairChoice::Widest }.solve(&obs)) {
                Ok(pair) => {
                    prop_assert!((pair.position - pose.position).norm() < 1e-6, "pair {} vs {}", pair.position, pose.position);
                    prop_assert!(vlp_core::normalize_angle(pair.yaw - pose.yaw).abs() < 1e-8);
                }
                Err(e) => prop_assert!(refusable(i, j) && matches!(e, SolveError::Degenerate(_)), "{e}"),
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The scene that once gave a confident pose 9 m off, nudged: two lamps
    /// at unequal heights seen nearly along one ray, no known height.
    #[test]
    fn two_lamps_nearly_along_one_ray_never_mislead(dx in -0.02f64..0.02, dy in -0.02f64..0.02, dz in 0.03f64..0.15) {
        use vlp_geom::{DoubleLed, LeastSquares, PairChoice, PositionSolver, SolverConfig};
        let pose = CameraPose::level(Vector3::zeros(), 0.0);
        let a = Vector3::new(-1.981569521024877, 0.7030403332705936, 2.0);
        let b = Vector3::new(a.x * (1.0 + dz / 2.0) + dx, a.y * (1.0 + dz / 2.0) + dy, 2.0 + dz);
        let obs = observations(&pose, &[a, b]);
        let config = SolverConfig::new(1100.0);
        let solved = [LeastSquares { config }.solve(&obs), DoubleLed { config, pair: PairChoice::Widest }.solve(&obs)];
        for sol in solved.into_iter().flatten() {
            prop_assert!(!ambiguous_pair(&pose, &obs[0], &obs[1]));
            prop_assert!(sol.position.norm() < 1e-6, "{}", sol.position);
        }
    }
}
