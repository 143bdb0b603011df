//! Simulator to pose: scenes rendered by `vlp-sim` (which shares no code
//! with the pipeline) are located and compared with their ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use vlp_core::{Frame, FrameTruth, normalize_angle};
use vlp_pipeline::{LocateError, Locator, LocatorConfig, Method};
use vlp_sim::{Renderer, Scenario, builtin};

fn scenario(name: &str, ideal: bool, noise: bool) -> Scenario {
    let mut spec = builtin(name).unwrap();
    if ideal {
        spec.installation = Default::default();
    }
    if !noise {
        spec.sensor = spec.sensor.without_noise();
    }
    spec.resolve().unwrap()
}

/// Renders frame `i` as the simulator writes it (8-bit) with its truth.
fn render(s: &Scenario, r: &mut Renderer, i: usize) -> (Frame, FrameTruth) {
    let f = &s.frames[i];
    let (img, leds) = r.render(f).unwrap();
    let frame = Frame::Gray8(img.to_gray8_saturating());
    let truth = f.truth(String::new(), leds);
    (frame, truth)
}

struct Score {
    frames: usize,
    located: usize,
    errors: Vec<f64>,
    max_yaw_deg: f64,
    visible: usize,
    identified: usize,
    wrong: usize,
}

fn run(s: &Scenario, step: usize, method: Method, height: Option<f64>) -> Score {
    let mut cfg = LocatorConfig::new(&s.camera, &s.spec.map);
    cfg.method = method;
    cfg.height = height;
    let mut loc = Locator::new(s.spec.map.clone(), &s.camera, cfg).unwrap();
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let mut score = Score {
        frames: 0,
        located: 0,
        errors: Vec::new(),
        max_yaw_deg: 0.0,
        visible: 0,
        identified: 0,
        wrong: 0,
    };
    for i in (0..s.frames.len()).step_by(step) {
        let (frame, truth) = render(s, &mut r, i);
        score.frames += 1;
        score.visible += truth.leds.iter().filter(|l| l.complete).count();
        let Ok(loc) = loc.locate(&frame) else { continue };
        score.located += 1;
        score
            .errors
            .push((loc.pose.position.x - truth.x).hypot(loc.pose.position.y - truth.y));
        score.max_yaw_deg = score
            .max_yaw_deg
            .max(normalize_angle(loc.pose.yaw - truth.yaw).abs().to_degrees());
        for led in &loc.leds {
            // A lamp whose centre lies outside the frame has no truth entry.
            let inside = led.centre_px.x >= -0.5
                && led.centre_px.y >= -0.5
                && led.centre_px.x < f64::from(frame.width()) - 0.5
                && led.centre_px.y < f64::from(frame.height()) - 0.5;
            match truth.leds.iter().find(|t| t.id == led.id) {
                Some(t) if (t.u - led.centre_px.x).hypot(t.v - led.centre_px.y) < 2.0 => {
                    score.identified += usize::from(t.complete)
                }
                None if !inside => {}
                _ => score.wrong += 1,
            }
        }
    }
    score
}

fn summary(label: &str, s: &Score) -> (f64, f64) {
    let mean = s.errors.iter().sum::<f64>() / s.errors.len().max(1) as f64;
    let max = s.errors.iter().copied().fold(0.0, f64::max);
    println!(
        "{label}: {}/{} located, mean {:.3} mm, max {:.3} mm, yaw max {:.4} deg, identified {}/{} complete lamps, {} wrong",
        s.located,
        s.frames,
        mean * 1e3,
        max * 1e3,
        s.max_yaw_deg,
        s.identified,
        s.visible,
        s.wrong
    );
    (mean, max)
}

#[test]
fn noise_free_paper_grid_with_a_perfect_camera() {
    let s = scenario("paper-grid", true, false);
    let score = run(&s, 6, Method::LeastSquares, None);
    let (mean, max) = summary("least squares", &score);
    assert_eq!(score.located, score.frames);
    assert_eq!(score.wrong, 0);
    assert_eq!(score.identified, score.visible, "every complete lamp identified");
    assert!(mean < 1e-3 && max < 3e-3);
    assert!(score.max_yaw_deg < 0.1);
    // The seed's pair method, and a known height.
    let pair = run(&s, 12, Method::Pair, None);
    let (mean, max) = summary("double-LED pair", &pair);
    assert_eq!(pair.located, pair.frames);
    assert!(mean < 1e-3 && max < 3e-3);
    let known = run(&s, 12, Method::LeastSquares, Some(0.25));
    let (mean, max) = summary("least squares, height given", &known);
    assert_eq!(known.located, known.frames);
    assert!(mean < 1e-3 && max < 3e-3);
}

#[test]
fn noisy_paper_grid_with_radiation_hits() {
    let s = scenario("paper-grid", true, true);
    let score = run(&s, 4, Method::LeastSquares, None);
    let (mean, _) = summary("realistic sensor", &score);
    assert_eq!(score.located, score.frames);
    assert_eq!(score.wrong, 0);
    assert!(score.identified as f64 >= 0.995 * score.visible as f64);
    assert!(mean < 3e-3);
}

#[test]
fn corridor_frames_with_fewer_than_two_lamps_say_so() {
    let s = scenario("corridor", false, true);
    let cfg = LocatorConfig::new(&s.camera, &s.spec.map);
    let mut loc = Locator::new(s.spec.map.clone(), &s.camera, cfg).unwrap();
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let (mut few, mut many) = (0, 0);
    for i in (0..s.frames.len()).step_by(3) {
        let (frame, truth) = render(&s, &mut r, i);
        let out = loc.locate(&frame);
        if truth.leds.len() < 2 {
            // Only a lamp cut by the frame's edge (its centre outside) can
            // make a second; otherwise the frame cannot be located.
            if let Err(e) = &out {
                assert!(matches!(e, LocateError::TooFewLamps { .. }), "frame {i}: {e}");
                assert!(e.to_string().contains("at least 2 needed"), "{e}");
                few += 1;
            }
        } else if truth.leds.iter().filter(|l| l.complete).count() >= 2 {
            assert!(out.is_ok(), "frame {i}: {:?}", out.err());
            many += 1;
        }
    }
    println!("{few} frames refused for too few lamps, {many} located");
    assert!(few >= 10 && many >= 80);
}

#[test]
fn locating_is_deterministic() {
    let s = scenario("paper-grid", true, true);
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let (frame, _) = render(&s, &mut r, 100);
    let cfg = LocatorConfig::new(&s.camera, &s.spec.map);
    let mut a = Locator::new(s.spec.map.clone(), &s.camera, cfg).unwrap();
    let mut b = a.clone();
    let (pa, pb) = (a.locate(&frame).unwrap(), b.locate(&frame).unwrap());
    assert_eq!(pa.pose, pb.pose);
    assert_eq!(pa.leds, pb.leds);
}

/// A wrong motion (a filter's velocity after the robot was lifted, or
/// frames of separate places in one sequence) corrects the rows' motion
/// into lamps that disagree: the frame is solved again as the camera
/// standing still, and located as if no motion had been given.
#[test]
fn a_wrong_motion_does_not_stop_a_frame_being_located() {
    let s = scenario("paper-grid", true, true);
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let (frame, truth) = render(&s, &mut r, 100);
    let cfg = LocatorConfig::new(&s.camera, &s.spec.map);
    let mut still = Locator::new(s.spec.map.clone(), &s.camera, cfg).unwrap();
    let mut moving = still.clone();
    moving.set_motion(Some(vlp_pipeline::CameraMotion {
        velocity_m_s: [40.0, -30.0],
        yaw_rate_rad_s: 25.0,
    }));
    let (a, b) = (still.locate(&frame).unwrap(), moving.locate(&frame).unwrap());
    assert_eq!(a.pose, b.pose);
    assert!((a.pose.position.x - truth.x).hypot(a.pose.position.y - truth.y) < 0.005);
}

/// A camera tilted in its mount: with the tilt in the camera file
/// (`mount_rotation`, contract §5) the pose is as accurate as for a level
/// camera; without it, the tilt shifts the position by about H * tilt.
#[test]
fn the_camera_files_mount_rotation_is_applied() {
    let mut spec = builtin("paper-grid").unwrap();
    spec.installation = Default::default();
    spec.installation.mount_rotation = [0.004, -0.003, 0.0];
    spec.sensor = spec.sensor.without_noise();
    let s = spec.resolve().unwrap();
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let mut tilted = s.camera.clone();
    tilted.mount_rotation = Some([0.004, -0.003, 0.0]);
    let mut with = Locator::new(s.spec.map.clone(), &tilted, LocatorConfig::new(&tilted, &s.spec.map)).unwrap();
    let mut without = Locator::new(
        s.spec.map.clone(),
        &s.camera,
        LocatorConfig::new(&s.camera, &s.spec.map),
    )
    .unwrap();
    let (mut worst_with, mut least_without) = (0.0f64, f64::INFINITY);
    for i in (0..s.frames.len()).step_by(36) {
        let (frame, truth) = render(&s, &mut r, i);
        let a = with.locate(&frame).unwrap().pose.position;
        worst_with = worst_with.max((a.x - truth.x).hypot(a.y - truth.y));
        if let Ok(b) = without.locate(&frame) {
            let p = b.pose.position;
            least_without = least_without.min((p.x - truth.x).hypot(p.y - truth.y));
        }
    }
    println!(
        "tilt applied: worst {:.3} mm; ignored: best {:.3} mm",
        worst_with * 1e3,
        least_without * 1e3
    );
    assert!(worst_with < 1e-3);
    assert!(least_without > 5e-3);
}

/// Away from the seed's platform (the scenario file says what differs):
/// every frame located, no lamp given another lamp's ID. Lamps showing a
/// single stripe may stay unknown; that costs identifications, not poses.
#[test]
fn another_camera_with_saturated_small_lamps() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/scenarios/other-camera-saturated-small-lamps.toml");
    let s = vlp_sim::ScenarioSpec::load(&path).unwrap().resolve().unwrap();
    let cfg = LocatorConfig::new(&s.camera, &s.spec.map);
    let mut loc = Locator::new(s.spec.map.clone(), &s.camera, cfg).unwrap();
    let mut r = Renderer::new(s.renderer.clone()).unwrap();
    let (mut frames, mut errors, mut identified, mut whole) = (0, Vec::new(), 0, 0);
    for i in (0..s.frames.len()).step_by(3) {
        let f = &s.frames[i];
        let (img, truth) = r.render(f).unwrap();
        let out = loc.locate(&Frame::Gray16(img)).unwrap();
        frames += 1;
        errors.push((out.pose.position.x - f.position.x).hypot(out.pose.position.y - f.position.y));
        whole += truth.iter().filter(|t| t.complete).count();
        for led in &out.leds {
            // The truth lamp nearest the measured point is the one seen.
            let nearest = vlp_core::nearest_led(&truth, led.centre_px.x, led.centre_px.y).filter(|(_, d)| *d < 10.0);
            if let Some((t, _)) = nearest {
                assert_eq!(t.id, led.id, "frame {i}: lamp {} read as {}", t.id, led.id);
                identified += usize::from(t.complete);
            }
        }
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let max = errors.iter().copied().fold(0.0, f64::max);
    println!(
        "{frames} frames located, mean {:.3} mm, max {:.3} mm, {identified}/{whole} whole lamps identified",
        mean * 1e3,
        max * 1e3
    );
    assert!(mean < 0.5e-3 && max < 3e-3);
    assert!(identified * 10 >= whole * 7, "most lamps identified");
}

/// A harsh radiation field on a damaged sensor: the dark level raised to
/// 12 % of full scale, twenty times the hot pixels, ten times the specks
/// and streaks (300 and 20 a frame). Every frame is still located, no lamp
/// gets another's ID, and the error stays sub-millimetre with the perfect
/// camera.
#[test]
fn damaged_sensor_in_a_strong_radiation_field() {
    let mut spec = builtin("paper-grid").unwrap();
    spec.installation = Default::default();
    spec.sensor.dark_level = 0.12;
    spec.sensor.hot_pixel_fraction *= 20.0;
    spec.sensor.speck_rate *= 10.0;
    spec.sensor.streak_rate *= 10.0;
    let s = spec.resolve().unwrap();
    let score = run(&s, 9, Method::LeastSquares, None);
    let (mean, max) = summary("damaged sensor, 10x radiation", &score);
    assert_eq!(score.located, score.frames);
    assert_eq!(score.wrong, 0);
    assert!(score.identified as f64 >= 0.98 * score.visible as f64);
    assert!(mean < 1e-3 && max < 5e-3, "mean {mean} max {max}");
}

/// A hundred times the seed's radiation (3000 specks and 200 streaks a
/// frame): specks are set aside by their size, so frames are still read,
/// and each is either located where it is or refused with its reason;
/// never a confident wrong pose. A frame crossed by thousands of streaks
/// is too damaged to trust, and says so.
#[test]
fn a_frame_too_damaged_to_trust_is_refused_not_misplaced() {
    for (factor, streaks, expect_located) in [(100.0, 100.0, true), (1.0, 1500.0, false)] {
        let mut spec = builtin("paper-grid").unwrap();
        spec.installation = Default::default();
        spec.sensor.speck_rate *= factor;
        spec.sensor.streak_rate *= streaks;
        let s = spec.resolve().unwrap();
        let mut loc = Locator::new(
            s.spec.map.clone(),
            &s.camera,
            LocatorConfig::new(&s.camera, &s.spec.map),
        )
        .unwrap();
        let mut r = Renderer::new(s.renderer.clone()).unwrap();
        let (mut located, mut refused, mut frames) = (0, Vec::new(), 0);
        for i in (0..s.frames.len()).step_by(36) {
            let (frame, truth) = render(&s, &mut r, i);
            frames += 1;
            match loc.locate(&frame) {
                Ok(l) => {
                    let e = (l.pose.position.x - truth.x).hypot(l.pose.position.y - truth.y);
                    assert!(e < 0.02, "frame {i} located {:.1} mm off", e * 1e3);
                    located += 1;
                }
                Err(e) => refused.push(e.to_string()),
            }
        }
        println!("{factor}x specks, {streaks}x streaks: {located} of {frames} located, refused: {refused:?}");
        if expect_located {
            assert!(located * 10 >= frames * 9, "{located} of {frames}");
        } else {
            assert_eq!(located, 0);
            assert!(refused.iter().all(|e| e.contains("too damaged")), "{refused:?}");
        }
    }
}
