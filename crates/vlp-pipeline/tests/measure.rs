//! Commissioning real tones: drivers off their nominal tones, measured
//! over frames in which each lamp is identified by where it is; the map
//! written from them names the lamps by tones that are their own.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use vlp_core::Frame;
use vlp_pipeline::measure::{FrameOutcome, MeasureConfig, ToneSurvey};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{Renderer, builtin};

#[test]
fn real_tones_are_measured_and_the_measured_map_names_the_lamps() {
    let sc = builtin("real-lamps").unwrap().resolve().unwrap();
    let map = sc.spec.map.clone();
    let mut loc = Locator::new(map.clone(), &sc.camera, LocatorConfig::new(&sc.camera, &map)).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let mut survey = ToneSurvey::new(MeasureConfig::default());
    let mut frames = Vec::new();
    for spec in sc.frames.iter().step_by(7) {
        let (img, _) = renderer.render(spec).unwrap();
        let frame = Frame::Gray16(img);
        if let FrameOutcome::Read(ids) = survey.add_frame(&mut loc, &frame, None).unwrap() {
            println!("frame {}: {ids:?}", spec.index);
        }
        frames.push(frame);
    }
    let tones = survey.tones();
    assert!(tones.len() >= 8, "{} lamps measured", tones.len());
    for t in &tones {
        let i = map.lamps().iter().position(|l| l.id == t.id).unwrap();
        let (f, d) = sc.true_tones[i];
        println!(
            "lamp {}: {:.2} Hz +- {:.2} (true {f:.2}), duty {:.4} +- {:.4} (true {d:.4}), {} readings",
            t.id, t.frequency_hz, t.frequency_sigma_hz, t.duty, t.duty_sigma, t.readings
        );
        // Within 0.3 % and 0.01, or (an LED array read twice, whose chips
        // leave fewer rows) within three of its own sigmas.
        assert!(
            (t.frequency_hz - f).abs() < (0.003 * f).max(3.0 * t.frequency_sigma_hz),
            "lamp {}",
            t.id
        );
        assert!((t.duty - d).abs() < 0.01_f64.max(3.0 * t.duty_sigma), "lamp {}", t.id);
    }
    // The measured map: each measured lamp's band holds its true tone, and
    // no two bands overlap.
    let measured = survey.measured_map(&map).unwrap();
    for t in &tones {
        let l = measured.get(t.id).unwrap();
        let (f0, d0) = l.tone_params().unwrap();
        let band = measured.tolerance_of(l);
        let i = map.lamps().iter().position(|l| l.id == t.id).unwrap();
        let (f, d) = sc.true_tones[i];
        assert!(
            (f / f0 - 1.0).abs() <= band.frequency && (d - d0).abs() <= band.duty,
            "lamp {}",
            t.id
        );
    }
    for (i, a) in measured.lamps().iter().enumerate() {
        for b in &measured.lamps()[i + 1..] {
            assert!(!measured.bands_overlap(a, b), "lamps {} and {}", a.id, b.id);
        }
    }
    // Located with the measured map, no lamp is named wrong.
    let mut with_measured =
        Locator::new(measured.clone(), &sc.camera, LocatorConfig::new(&sc.camera, &measured)).unwrap();
    for (frame, spec) in frames.iter().zip(sc.frames.iter().step_by(7)) {
        let obs = with_measured.observe(frame).unwrap();
        let (_, truth) = renderer.render(spec).unwrap();
        for led in &obs.leds {
            let (l, dist) = vlp_core::nearest_led(&truth, led.centre_px.x, led.centre_px.y).unwrap();
            assert!(
                dist > l.radius_px || l.id == led.id,
                "frame {}: {} named {}",
                spec.index,
                l.id,
                led.id
            );
        }
    }
}
