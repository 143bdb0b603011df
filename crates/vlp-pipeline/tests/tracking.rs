//! The corridor as a sequence through the tracking locator: every frame
//! with two whole lamps located, most frames from the tracked windows
//! alone, and no track ever carrying a lamp other than the one it started
//! on (checked against the simulator's truth in every frame).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::collections::HashMap;

use vlp_core::Frame;
use vlp_pipeline::{FrameMode, Locator, LocatorConfig, TrackingConfig, TrackingLocator};
use vlp_sim::{Renderer, ScenarioSpec, Trajectory, builtin};

fn run(mut spec: ScenarioSpec, name: &str) {
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let cfg = LocatorConfig::new(&sc.camera, &sc.spec.map);
    let locator = Locator::new(sc.spec.map.clone(), &sc.camera, cfg).unwrap();
    let mut tracking = TrackingLocator::new(locator, TrackingConfig::default()).unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    let (mut tracked, mut detected, mut errors) = (0, 0, Vec::new());
    let mut track_ids: HashMap<u64, u16> = HashMap::new();
    for f in &sc.frames {
        let (img, truth) = r.render(f).unwrap();
        let frame = Frame::Gray8(img.to_gray8_saturating());
        let out = tracking.process(&frame, f.t);
        match out.mode {
            FrameMode::Tracked => tracked += 1,
            FrameMode::Detected => detected += 1,
        }
        let whole = truth.iter().filter(|l| l.complete).count();
        match &out.result {
            Ok(l) => {
                let e = (l.pose.position.x - f.position.x).hypot(l.pose.position.y - f.position.y);
                errors.push(e);
            }
            Err(e) if whole >= 2 => panic!("frame {} has {whole} whole lamps but was not located: {e}", f.index),
            Err(_) => {}
        }
        for lamp in &out.lamps {
            // A track keeps the identity it started with...
            let id = *track_ids.entry(lamp.track).or_insert(lamp.id);
            assert_eq!(id, lamp.id, "frame {}: track {} changed identity", f.index, lamp.track);
            // ...and that identity is the lamp truly under its centre. The
            // truth lists the lamps whose centre is inside the frame: a
            // tracked lamp missing from it must be one cut by the border.
            let (w, h) = (f64::from(sc.camera.width), f64::from(sc.camera.height));
            let (u, v) = (lamp.centre_px.x, lamp.centre_px.y);
            match truth.iter().find(|t| t.id == lamp.id) {
                Some(t) => {
                    let d = (t.u - u).hypot(t.v - v);
                    assert!(
                        d < 0.5 * t.radius_px,
                        "frame {}: track {} puts lamp {} at ({u:.1}, {v:.1}), {d:.1} px from where it is",
                        f.index,
                        lamp.track,
                        lamp.id
                    );
                }
                None => {
                    let edge = u.min(v).min(w - 1.0 - u).min(h - 1.0 - v);
                    let other = truth.iter().find(|t| (t.u - u).hypot(t.v - v) < t.radius_px);
                    assert!(
                        edge < 60.0 && other.is_none(),
                        "frame {}: track {} says lamp {} at ({u:.1}, {v:.1}), which is not in view there ({other:?})",
                        f.index,
                        lamp.track,
                        lamp.id
                    );
                }
            }
        }
        if let Ok(l) = &out.result {
            for led in &l.leds {
                assert!(
                    out.lamps.iter().any(|t| t.id == led.id) || out.mode == FrameMode::Detected,
                    "frame {}: lamp {} located but not tracked",
                    f.index,
                    led.id
                );
            }
        }
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let max = errors.iter().copied().fold(0.0, f64::max);
    println!(
        "{name}: {tracked} tracked and {detected} detected frames; {} located, mean {:.2} mm, max {:.2} mm; {} tracks",
        errors.len(),
        mean * 1e3,
        max * 1e3,
        track_ids.len()
    );
    assert!(tracked > detected, "most frames should come from the tracked windows");
    assert!(max < 0.02, "max error {max} m");
}

#[test]
fn corridor_is_tracked_without_identity_swaps() {
    run(builtin("corridor").unwrap(), "corridor");
}

/// The hardest case for identities: the hall's 32 lamps, whose tones are
/// only 150 Hz apart, crossed diagonally by a robot driving crabwise.
#[test]
fn hall_of_packed_tones_is_tracked_without_identity_swaps() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/scenarios/hall-32-packed-tones.toml"
    );
    let mut spec = ScenarioSpec::load(path).unwrap();
    spec.trajectory = Trajectory::Path {
        waypoints: vec![[0.5, 0.5], [10.0, 4.0]],
        z: 0.3,
        speed: 1.0,
        yaw_offset: 0.6,
    };
    run(spec, "hall");
}

/// At a few frames a second the ceiling's image moves further between two
/// frames than a lamp's radius: a lamp coming into view is still found
/// in the first frame that shows it whole (the windows for entering lamps
/// follow the image's motion since the last pose), not only at the next
/// full detection.
#[test]
fn lamps_entering_the_view_are_found_at_a_few_frames_a_second() {
    let mut spec = builtin("corridor").unwrap();
    spec.installation = Default::default();
    spec.frame_rate = 3.0;
    let sc = spec.resolve().unwrap();
    let cfg = LocatorConfig::new(&sc.camera, &sc.spec.map);
    let locator = Locator::new(sc.spec.map.clone(), &sc.camera, cfg).unwrap();
    let mut tracking = TrackingLocator::new(locator, TrackingConfig::default()).unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    let (w, h) = (f64::from(sc.camera.width), f64::from(sc.camera.height));
    let (mut whole, mut missed) = (0, Vec::new());
    for f in &sc.frames {
        let (img, truth) = r.render(f).unwrap();
        let out = tracking.process(&Frame::Gray8(img.to_gray8_saturating()), f.t);
        let (FrameMode::Tracked, Ok(located)) = (out.mode, &out.result) else {
            continue;
        };
        for t in truth.iter().filter(|t| t.complete) {
            let margin = t.radius_px + 20.0;
            if t.u < margin || t.v < margin || t.u > w - margin || t.v > h - margin {
                continue;
            }
            whole += 1;
            if !located.leds.iter().any(|l| l.id == t.id) {
                missed.push((f.index, t.id, t.u.round()));
            }
        }
    }
    println!(
        "{whole} whole lamps in tracked frames, {} not found: {missed:?}",
        missed.len()
    );
    assert!(whole > 100, "{whole}");
    assert!(
        missed.len() * 100 <= whole,
        "{} of {whole} whole lamps not found: {missed:?}",
        missed.len()
    );
}
