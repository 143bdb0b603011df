//! The calibration methods on synthetic recordings with a known truth: the
//! lamps' centres projected through a camera that differs from its file.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::f64::consts::PI;

use nalgebra::{Rotation3, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use vlp_calib::{
    CalibError, Centre, DispersionConfig, FrameLamps, JointConfig, LampPoint, Recording, RotationConfig, Station,
    dispersion, joint, rotation,
};
use vlp_core::{CameraInfo, Lamp, LampMap};
use vlp_geom::{CameraModel, rz};

fn nominal() -> CameraInfo {
    CameraInfo::new(
        "test",
        2048,
        1536,
        1100.0,
        1100.0,
        1023.5,
        767.5,
        [-0.08, 0.012, 0.0, 0.0, 0.0],
        1.85e-5,
        2e-5,
    )
    .unwrap()
}

fn map() -> LampMap {
    LampMap::new(vec![
        Lamp::tone(1, [0.13, 1.59, 2.85], 0.15, 2000.0, 0.5),
        Lamp::tone(2, [1.59, 1.59, 2.85], 0.15, 3000.0, 0.35),
        Lamp::tone(3, [1.59, 0.13, 2.85], 0.15, 4500.0, 0.65),
    ])
    .unwrap()
}

/// The real camera: its principal point off, tilted in its mount.
struct Truth {
    model: CameraModel,
    mount: Rotation3<f64>,
}

const OFFSET: [f64; 2] = [17.0, -11.0];
const TILT: [f64; 3] = [0.0035, -0.0035, 0.0];

fn truth() -> Truth {
    let mut model = CameraModel::from_info(&nominal());
    model.cx += OFFSET[0];
    model.cy += OFFSET[1];
    Truth {
        model,
        mount: Rotation3::new(Vector3::from(TILT)),
    }
}

impl Truth {
    /// The pixel that sees the world vertical, minus the nominal principal point.
    fn vertical_shift(&self) -> Vector2<f64> {
        let v = self.model.project(&(self.mount.inverse() * Vector3::z())).unwrap();
        v - Vector2::new(1023.5, 767.5)
    }

    fn frame(&self, map: &LampMap, c: Vector3<f64>, yaw: f64, noise_px: f64, rng: &mut rand_pcg::Pcg64) -> FrameLamps {
        let n = Normal::new(0.0, noise_px.max(1e-12)).unwrap();
        let points = map
            .lamps()
            .iter()
            .filter_map(|l| {
                let pc = self.mount.inverse() * (rz(yaw).inverse() * (Vector3::from(l.position) - c));
                let px = self.model.project(&pc)?;
                let inside = px.x > 0.0 && px.y > 0.0 && px.x < 2047.0 && px.y < 1535.0;
                inside.then(|| LampPoint {
                    id: l.id,
                    centre_px: px + Vector2::new(n.sample(rng), n.sample(rng)),
                    sigma_px: noise_px.max(0.01),
                })
            })
            .collect();
        FrameLamps {
            image: format!("yaw{yaw:.3}"),
            points,
        }
    }
}

const CENTRE: [f64; 2] = [0.86, 0.86];
const HEIGHT: f64 = 0.25;

fn turning(t: &Truth, lever: [f64; 2], noise: f64, seed: u64) -> Vec<FrameLamps> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..12)
        .map(|k| {
            let yaw = f64::from(k) * PI / 6.0;
            let (s, c) = yaw.sin_cos();
            let pos = Vector3::new(
                CENTRE[0] + c * lever[0] - s * lever[1],
                CENTRE[1] + s * lever[0] + c * lever[1],
                HEIGHT,
            );
            t.frame(&map(), pos, yaw, noise, &mut rng)
        })
        .collect()
}

fn at_spot(t: &Truth, spot: [f64; 2], count: u32, noise: f64, seed: u64) -> Vec<FrameLamps> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..count)
        .map(|k| {
            let yaw = -PI + 2.0 * PI * (f64::from(k) + 0.37) / f64::from(count);
            t.frame(&map(), Vector3::new(spot[0], spot[1], HEIGHT), yaw, noise, &mut rng)
        })
        .collect()
}

fn pp_shift(camera: &CameraInfo) -> Vector2<f64> {
    Vector2::new(camera.cx() - 1023.5, camera.cy() - 767.5)
}

#[test]
fn rotation_finds_the_pixel_that_sees_the_vertical() {
    let t = truth();
    let cal = rotation(&nominal(), &turning(&t, [0.0, 0.0], 0.0, 1), RotationConfig::default()).unwrap();
    let err = (cal.shift_px - t.vertical_shift()).norm();
    eprintln!(
        "rotation: shift {:?}, truth {:?}, error {err:.4} px",
        cal.shift_px,
        t.vertical_shift()
    );
    // A tilted camera's circles are centred a little beyond the vertical's
    // pixel (by about f t tan^2(field angle) / 2): the tilt-equivalent
    // principal point for lamps at that field angle.
    assert!(err < 1.0, "error {err} px");
    assert_eq!(cal.circles.len(), 3);
    assert!(cal.circles.iter().all(|c| c.turn_deg > 300.0));
    assert_eq!(pp_shift(&cal.camera), cal.shift_px);
    // With noise the centre's uncertainty says how well.
    let cal = rotation(&nominal(), &turning(&t, [0.0, 0.0], 0.05, 2), RotationConfig::default()).unwrap();
    let err = (cal.shift_px - t.vertical_shift()).norm();
    let sigma = cal.covariance_px2.symmetric_eigenvalues().max().sqrt();
    assert!(err < 1.0 && sigma < 0.1 && sigma > 0.0, "error {err}, sigma {sigma}");
    // A level camera: the circles are centred on the principal point.
    let mut level = truth();
    level.mount = Rotation3::identity();
    let cal = rotation(
        &nominal(),
        &turning(&level, [0.0, 0.0], 0.0, 1),
        RotationConfig::default(),
    )
    .unwrap();
    let err = (cal.shift_px - Vector2::from(OFFSET)).norm();
    assert!(err < 0.01, "level camera: error {err} px");
}

#[test]
fn rotation_about_an_axis_off_the_lens_finds_the_axis() {
    // The documented limit: a camera 10 mm off the turning axis moves the
    // centre by f d / h px (h = 2.6 m of lamps above the camera).
    let t = truth();
    let lever = [0.010, 0.0];
    let on_axis = rotation(&nominal(), &turning(&t, [0.0, 0.0], 0.0, 1), RotationConfig::default()).unwrap();
    let cal = rotation(&nominal(), &turning(&t, lever, 0.0, 1), RotationConfig::default()).unwrap();
    let expected = on_axis.shift_px - Vector2::new(1100.0 * lever[0] / 2.6, 0.0);
    let err = (cal.shift_px - expected).norm();
    // Not exactly: the lens is undistorted about the shifted point.
    assert!(err < 0.3, "shift {:?}, expected {expected:?}", cal.shift_px);
}

#[test]
fn rotation_says_when_the_camera_did_not_turn() {
    let t = truth();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let frames: Vec<FrameLamps> = (0..12)
        .map(|_| t.frame(&map(), Vector3::new(0.86, 0.86, HEIGHT), 0.4, 0.05, &mut rng))
        .collect();
    match rotation(&nominal(), &frames, RotationConfig::default()) {
        Err(CalibError::Undetermined(m)) => assert!(m.contains("degrees"), "{m}"),
        other => panic!("expected undetermined, got {other:?}"),
    }
    // A small turn: a circle, but not a determined one.
    let frames: Vec<FrameLamps> = (0..12)
        .map(|k| {
            t.frame(
                &map(),
                Vector3::new(0.86, 0.86, HEIGHT),
                0.01 * f64::from(k),
                0.05,
                &mut rng,
            )
        })
        .collect();
    assert!(matches!(
        rotation(&nominal(), &frames, RotationConfig::default()),
        Err(CalibError::Undetermined(_))
    ));
    // Too few frames.
    let two = &turning(&t, [0.0, 0.0], 0.0, 1)[..2];
    assert!(matches!(
        rotation(&nominal(), two, RotationConfig::default()),
        Err(CalibError::NotEnoughData(_))
    ));
}

#[test]
fn rotation_ignores_a_misread_lamp() {
    let t = truth();
    let mut frames = turning(&t, [0.0, 0.0], 0.02, 4);
    // Frame 5's lamp 2 is wrongly placed (a reflection taken for it).
    frames[5].points[1].centre_px += Vector2::new(60.0, -40.0);
    let cal = rotation(&nominal(), &frames, RotationConfig::default()).unwrap();
    assert_eq!(cal.outliers.len(), 1, "{:?}", cal.outliers);
    let clean = rotation(&nominal(), &turning(&t, [0.0, 0.0], 0.02, 4), RotationConfig::default()).unwrap();
    assert!((cal.shift_px - clean.shift_px).norm() < 0.05);
}

#[test]
fn dispersion_finds_the_pixel_that_sees_the_vertical_at_any_heading() {
    let t = truth();
    for centre in [Centre::Mean, Centre::Circle] {
        let frames = at_spot(&t, CENTRE, 24, 0.0, 5);
        let mut cfg = DispersionConfig::at(CENTRE);
        cfg.centre = centre;
        let cal = dispersion(&nominal(), &map(), &frames, cfg).unwrap();
        let err = (cal.shift_px - t.vertical_shift()).norm();
        eprintln!(
            "dispersion {centre:?}: shift {:?}, truth {:?}, error {err:.3} px, before {:.1} mm, after {:.2} mm",
            cal.shift_px,
            t.vertical_shift(),
            cal.mean_error_before_m * 1e3,
            cal.mean_error_after_m * 1e3
        );
        // Not exact: at the spot the tilt's 1/cos^2 excess is corrected too.
        assert!(err < 1.0, "error {err} px");
        assert!(cal.mean_error_before_m > 0.03 && cal.mean_error_after_m < 0.002);
        assert_eq!(cal.frames_used, 24);
    }
    // Nothing locatable.
    let empty: Vec<FrameLamps> = vec![FrameLamps {
        image: "a.png".into(),
        points: vec![],
    }];
    match dispersion(&nominal(), &map(), &empty, DispersionConfig::at(CENTRE)) {
        Err(CalibError::NotEnoughData(m)) => assert!(m.contains("a.png"), "{m}"),
        other => panic!("{other:?}"),
    }
}

fn recordings(t: &Truth, lever: [f64; 2], noise: f64) -> Vec<Recording> {
    vec![
        Recording {
            station: Station::Turning,
            frames: turning(t, lever, noise, 6),
        },
        Recording {
            station: Station::Known(CENTRE),
            frames: at_spot(t, CENTRE, 24, noise, 7),
        },
    ]
}

#[test]
fn joint_separates_principal_point_and_tilt_and_finds_the_lever_arm() {
    let t = truth();
    let lever = [0.008, -0.005];
    let cal = joint(&nominal(), &map(), &recordings(&t, lever, 0.0), JointConfig::default()).unwrap();
    for e in &cal.estimates {
        eprintln!("{}: {} +- {} {} ({})", e.name, e.value, e.sigma, e.unit, e.determined);
    }
    eprintln!("notes: {:?}", cal.notes);
    let get = |name: &str| cal.estimates.iter().find(|e| e.name.contains(name)).unwrap().clone();
    assert!(
        (cal.shift_px - Vector2::from(OFFSET)).norm() < 0.5,
        "{:?}",
        cal.shift_px
    );
    assert!((cal.vertical_shift_px - t.vertical_shift()).norm() < 0.05);
    let mount = cal.camera.mount_rotation.expect("the tilt is determined");
    assert!(
        (mount[0] - TILT[0]).abs() < 3e-4 && (mount[1] - TILT[1]).abs() < 3e-4,
        "{mount:?}"
    );
    assert!((get("lever arm forward").value - lever[0]).abs() < 5e-4);
    assert!((get("lever arm left").value - lever[1]).abs() < 5e-4);
    assert!((get("camera height").value - HEIGHT).abs() < 1e-3);
    // Lamps all at one height: the focal length is not seen apart from the height.
    assert!(!get("focal length").determined);
    assert!(cal.notes.iter().any(|n| n.contains("focal length")));
    assert!(cal.rms_px < 1e-3, "rms {}", cal.rms_px);

    // With noise the estimates carry their deviations.
    let cal = joint(&nominal(), &map(), &recordings(&t, lever, 0.05), JointConfig::default()).unwrap();
    let cx = cal.estimates[0].clone();
    assert!(cx.determined && cx.sigma > 0.0 && cx.sigma < 1.0);
    assert!(
        (cal.shift_px - Vector2::from(OFFSET)).norm() < 1.5,
        "{:?}",
        cal.shift_px
    );
}

#[test]
fn joint_without_a_known_spot_folds_the_lever_arm() {
    let t = truth();
    let recs = vec![Recording {
        station: Station::Turning,
        frames: turning(&t, [0.0, 0.0], 0.0, 8),
    }];
    let cal = joint(&nominal(), &map(), &recs, JointConfig::default()).unwrap();
    assert!(cal.notes.iter().any(|n| n.contains("lever arm")), "{:?}", cal.notes);
    assert!((cal.vertical_shift_px - t.vertical_shift()).norm() < 0.2);
}

#[test]
fn joint_with_the_height_given_determines_the_focal_length() {
    let mut t = truth();
    t.model.fx *= 1.002;
    t.model.fy *= 1.002;
    let recs = vec![recordings(&t, [0.0, 0.0], 0.0).remove(1)];
    let cfg = JointConfig {
        height: Some(HEIGHT),
        lamp_position_sigma_m: 0.0,
    };
    let cal = joint(&nominal(), &map(), &recs, cfg).unwrap();
    let f = cal.estimates.iter().find(|e| e.name.contains("focal")).unwrap();
    assert!(f.determined && (f.value - 1102.2).abs() < 0.05, "{f:?}");
    let mount = cal.camera.mount_rotation.unwrap();
    assert!((mount[0] - TILT[0]).abs() < 1e-5 && (mount[1] - TILT[1]).abs() < 1e-5);
}
