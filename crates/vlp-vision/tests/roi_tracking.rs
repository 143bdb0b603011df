//! The LED-ROI tracker on frames rendered by the simulator: a lamp moving
//! across the image is followed by CamShift and the Kalman filter, whose
//! image velocity converges to the lamp's; the Bhattacharyya coefficient is
//! high on the lamp and the window is lost off it; a lamp cut by the
//! border never shrinks the window.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use nalgebra::{Vector2, Vector3};
use vlp_core::Gray8;
use vlp_sim::{FrameSpec, Renderer, SensorConfig, SimLamp, Waveform};
use vlp_vision::{Detector, RoiConfig, RoiError, RoiTrack, StripeHint};

mod common;
use common::{camera, detector_config, renderer};

fn detector() -> Detector {
    Detector::new(detector_config(), camera()).unwrap()
}

fn one_lamp() -> Renderer {
    let lamp = SimLamp::disk(1, Vector3::new(0.0, 0.0, 2.85), 0.075);
    renderer(vec![lamp], SensorConfig::default(), 5)
}

/// The camera at `x` metres along world x at time `t` (the lamp moves the
/// other way in the image, about 390 px per metre at this height).
fn frame(r: &mut Renderer, index: u32, x: f64, t: f64) -> Gray8 {
    let spec = FrameSpec {
        index,
        t,
        position: Vector3::new(x, 0.0, 0.25),
        yaw: 0.0,
        velocity: Vector3::zeros(),
        yaw_rate: 0.0,
        roll_pitch: [0.0; 2],
        waveforms: vec![Waveform::Tone {
            frequency_hz: 2000.0,
            duty: 0.5,
            phase_s: 1e-4 * f64::from(index),
            off_level: 0.0,
        }],
        brightness: Vec::new(),
    };
    r.render(&spec).unwrap().0.to_gray8_saturating()
}

#[test]
fn a_moving_lamp_is_followed_and_its_image_velocity_learned() {
    let (mut r, mut det) = (one_lamp(), detector());
    let speed = 0.3; // m/s, the camera along +x
    let fps = 15.0;
    let first = frame(&mut r, 0, -0.3, 0.0);
    let found = det.detect(&first).unwrap();
    let region = &found.regions[0];
    let mut track = RoiTrack::new(RoiConfig::default(), &first, region, 0.0).unwrap();
    let mut hint = Some(StripeHint {
        period_rows: region.stripes.period_rows,
        duty: region.stripes.duty,
        envelope: region.stripes.envelope,
    });
    for k in 1..12u32 {
        let t = f64::from(k) / fps;
        let img = frame(&mut r, k, -0.3 + speed * t, t);
        let truth = det.detect(&img).unwrap().regions[0].centre_px;
        track.predict(t);
        let cs = track.camshift(&img).expect("CamShift lost a lamp in plain view");
        assert!(cs.bhattacharyya > 0.85, "frame {k}: rho {}", cs.bhattacharyya);
        assert!((cs.centre_px - truth).norm() < 0.5 * region.radius_px, "frame {k}");
        let w = track.window(img.width(), img.height());
        let regions = det.analyze_window(&img, w, hint).unwrap();
        let tracked = regions
            .iter()
            .min_by(|a, b| (a.centre_px - truth).norm().total_cmp(&(b.centre_px - truth).norm()))
            .unwrap();
        // The window's analysis gives the same centre as the full frame's.
        assert!((tracked.centre_px - truth).norm() < 0.05, "frame {k}");
        track.correct(tracked);
        hint = Some(StripeHint {
            period_rows: tracked.stripes.period_rows,
            duty: tracked.stripes.duty,
            envelope: tracked.stripes.envelope,
        });
    }
    // The lamp moves by -fx * v / Zc in u: about -126 px/s here.
    let expected = -1100.0 * speed / 2.6;
    let v = track.velocity_px_s();
    assert!(
        (v.x - expected).abs() < 15.0 && v.y.abs() < 15.0,
        "velocity {v:?}, expected ({expected:.0}, 0)"
    );
    assert!(track.centre_sigma_px() < 0.2);
}

#[test]
fn the_window_is_lost_off_the_lamp_and_the_noise_follows_the_match() {
    let (mut r, mut det) = (one_lamp(), detector());
    let img = frame(&mut r, 0, 0.0, 0.0);
    let region = det.detect(&img).unwrap().regions[0].clone();
    let cfg = RoiConfig::default();
    let mut on = RoiTrack::new(cfg, &img, &region, 0.0).unwrap();
    let cs = on.camshift(&img).unwrap();
    assert!(cs.bhattacharyya > 0.95, "rho {}", cs.bhattacharyya);
    assert!(
        (cs.sigma_px - cfg.camshift_sigma_px * (cfg.bhattacharyya_gain * (1.0 - cs.bhattacharyya)).exp()).abs() < 1e-12
    );
    // The same lamp model placed on empty background (the lamp moved far
    // away): the window does not look like the lamp.
    let mut moved = region.clone();
    moved.centre_px = Vector2::new(80.0, 80.0);
    let mut off = RoiTrack::new(cfg, &img, &region, 0.0).unwrap();
    off.correct(&moved);
    off.correct(&moved);
    off.correct(&moved);
    assert!(
        off.camshift(&img).is_none(),
        "CamShift claimed a lamp on empty background"
    );
    // A region with no disk cannot start a track.
    let mut bad = region.clone();
    bad.radius_px = f64::NAN;
    assert!(matches!(
        RoiTrack::new(cfg, &img, &bad, 0.0),
        Err(RoiError::Start { .. })
    ));
    assert!(matches!(
        RoiTrack::new(
            RoiConfig {
                min_bhattacharyya: 1.5,
                ..cfg
            },
            &img,
            &region,
            0.0
        ),
        Err(RoiError::Config {
            field: "min_bhattacharyya",
            ..
        })
    ));
}

/// Regression: a lamp cut by the frame's border fits a smaller circle to
/// its arc; taking that radius shrank the next window, which cut the lamp
/// further (a 37 px lamp tracked as 14 px in the corridor).
#[test]
fn a_clipped_lamp_never_shrinks_the_window() {
    let (mut r, mut det) = (one_lamp(), detector());
    let img = frame(&mut r, 0, 0.0, 0.0);
    let region = det.detect(&img).unwrap().regions[0].clone();
    let mut track = RoiTrack::new(RoiConfig::default(), &img, &region, 0.0).unwrap();
    let mut cut = region.clone();
    cut.clipped = true;
    cut.radius_px = 0.4 * region.radius_px;
    track.correct(&cut);
    assert_eq!(track.radius_px(), region.radius_px);
    let mut whole = region.clone();
    whole.radius_px = 0.9 * region.radius_px;
    track.correct(&whole);
    assert_eq!(track.radius_px(), whole.radius_px);
}
