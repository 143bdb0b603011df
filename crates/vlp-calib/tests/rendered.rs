//! The calibration methods on rendered frames (the simulator, then the
//! pipeline's detection and recognition): with noise-free data each finds
//! the simulated principal-point offset or its tilt-equivalent within 1 px.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::Vector2;
use vlp_calib::{
    CalibError, DispersionConfig, FrameLamps, JointConfig, LampPoint, Recording, RotationConfig, Station, dispersion,
    joint, rotation,
};
use vlp_core::Frame;
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{Installation, Renderer, Scenario, Trajectory, builtin};

/// The camera's errors only (no lamp survey error), no random sensor effects.
fn installation() -> Installation {
    Installation {
        principal_point_offset_px: [17.0, -11.0],
        mount_rotation: [0.0035, -0.0035, 0.0],
        focal_length_error: 0.002,
        distortion_error: [0.002, -0.001, 0.0, 0.0, 0.0],
        ..Installation::default()
    }
}

fn scenario(name: &str, trajectory: Option<Trajectory>) -> Scenario {
    let mut spec = builtin(name).unwrap();
    spec.installation = installation();
    spec.sensor = spec.sensor.without_noise();
    if let Some(t) = trajectory {
        spec.trajectory = t;
    }
    spec.resolve().unwrap()
}

fn observe(sc: &Scenario) -> Vec<FrameLamps> {
    let map = &sc.spec.map;
    let mut locator = Locator::new(map.clone(), &sc.camera, LocatorConfig::new(&sc.camera, map)).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    sc.frames
        .iter()
        .map(|f| {
            let (img, _) = renderer.render(f).unwrap();
            let frame = Frame::Gray8(img.to_gray8_saturating());
            let seen = locator.observe(&frame).unwrap();
            FrameLamps {
                image: format!("f{}", f.index),
                points: seen
                    .leds
                    .iter()
                    .filter(|l| !l.clipped)
                    .map(|l| LampPoint {
                        id: l.id,
                        centre_px: l.centre_px,
                        sigma_px: l.centre_sigma_px,
                    })
                    .collect(),
            }
        })
        .collect()
}

fn turning_on_the_lens() -> Trajectory {
    match builtin("paper-rotation").unwrap().trajectory {
        Trajectory::Rotation {
            at,
            z,
            yaw_start,
            yaw_step,
            count,
            ..
        } => Trajectory::Rotation {
            at,
            z,
            yaw_start,
            yaw_step,
            count,
            lever_arm: [0.0, 0.0],
        },
        _ => unreachable!(),
    }
}

#[test]
fn each_method_recovers_the_vertical_within_a_pixel() {
    let rot = scenario("paper-rotation", Some(turning_on_the_lens()));
    let disp = scenario("paper-dispersion", None);
    let truth = rot.vertical_shift_px().unwrap();
    let turning = observe(&rot);
    let at_centre = observe(&disp);
    let camera = &rot.camera;
    let map = &rot.spec.map;

    let r = rotation(camera, &turning, RotationConfig::default()).unwrap();
    let d = dispersion(camera, map, &at_centre, DispersionConfig::at([0.86, 0.86])).unwrap();
    let recordings = [
        Recording {
            station: Station::Turning,
            frames: turning,
        },
        Recording {
            station: Station::Known([0.86, 0.86]),
            frames: at_centre,
        },
    ];
    let j = joint(camera, map, &recordings, JointConfig::default()).unwrap();
    eprintln!(
        "vertical {truth:?}; rotation {:?}, dispersion {:?}, joint pp {:?} vertical {:?} mount {:?}",
        r.shift_px, d.shift_px, j.shift_px, j.vertical_shift_px, j.camera.mount_rotation
    );
    assert!((r.shift_px - truth).norm() < 1.0, "rotation {:?}", r.shift_px);
    assert!((d.shift_px - truth).norm() < 1.0, "dispersion {:?}", d.shift_px);
    assert!((j.vertical_shift_px - truth).norm() < 1.0);
    // The joint method separates the two.
    assert!(
        (j.shift_px - Vector2::new(17.0, -11.0)).norm() < 1.0,
        "joint {:?}",
        j.shift_px
    );
    let m = j.camera.mount_rotation.unwrap();
    assert!((m[0] - 0.0035).abs() < 3e-4 && (m[1] + 0.0035).abs() < 3e-4, "{m:?}");
}

#[test]
fn rotation_without_a_turn_is_undetermined() {
    let still = Trajectory::Poses {
        poses: (0..8).map(|_| [0.86, 0.86, 0.25, 0.3]).collect(),
    };
    let sc = scenario("paper-rotation", Some(still));
    match rotation(&sc.camera, &observe(&sc), RotationConfig::default()) {
        Err(CalibError::Undetermined(m)) => assert!(m.contains("turn"), "{m}"),
        other => panic!("{other:?}"),
    }
}
