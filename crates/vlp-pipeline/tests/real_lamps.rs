//! Lamps as they are built, on the `real-lamps` ceiling: LED arrays (chips
//! behind a clear cover, each chip its own light), linear fixtures and
//! panels, diffusers, some lamps cut by the frame's border. Each array is
//! found as one lamp and named; no lamp is placed pixels from its true
//! image point with a confident centre (a rectangle cut by the border
//! shows nothing of its centre); the frames are located, each pose within
//! its own covariance.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use vlp_core::{Frame, nearest_led};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{RadianceProfile, Renderer, builtin};

#[test]
fn led_arrays_are_one_lamp_each_and_every_placed_lamp_is_where_it_says() {
    let sc = builtin("real-lamps").unwrap().resolve().unwrap();
    let map = sc.spec.map.clone();
    let arrays: Vec<u16> = sc
        .spec
        .installation
        .lamps
        .iter()
        .filter(|l| l.profile == Some(RadianceProfile::LedArray))
        .map(|l| l.id)
        .collect();
    assert_eq!(arrays.len(), 3, "the scenario's LED arrays");
    let mut loc = Locator::new(map.clone(), &sc.camera, LocatorConfig::new(&sc.camera, &map)).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let (mut frames, mut located) = (0, 0);
    let (mut arrays_seen, mut arrays_named) = (0, 0);
    let (mut placed, mut poses_within_3_sigma) = (0, 0);
    for spec in sc.frames.iter().step_by(3) {
        let (img, truth) = renderer.render(spec).unwrap();
        frames += 1;
        let Ok(found) = loc.locate(&Frame::Gray16(img)) else {
            continue;
        };
        located += 1;
        let (d, cov) = (found.pose.position - spec.position, found.pose.covariance_xy_yaw());
        let m = nalgebra::Vector2::new(d.x, d.y);
        let c = cov.fixed_view::<2, 2>(0, 0).into_owned();
        let mahalanobis = c
            .try_inverse()
            .map_or(f64::INFINITY, |i| (m.transpose() * i * m)[0].sqrt());
        // Two degrees of freedom: 3 sigma in one is 98.9 % in two.
        poses_within_3_sigma += usize::from(mahalanobis <= 3.0);
        for led in found.leds.iter().chain(&found.rejected) {
            let Some((t, dist)) = nearest_led(&truth, led.centre_px.x, led.centre_px.y) else {
                continue;
            };
            // Never a wrong name: a lamp on another lamp's image is that lamp.
            assert!(
                dist > t.radius_px || t.id == led.id,
                "frame {}: lamp {} named {}",
                spec.index,
                t.id,
                led.id
            );
            if t.id == led.id && led.used {
                placed += 1;
                // A confident centre pixels off pulls the pose (a cut
                // rectangle's was 10 to 26 px off at 0.1 px): none is more
                // than 5 sigma and 2 px from the truth. Below 2 px the
                // solver's own floor (the map's survey, the calibration)
                // holds it.
                let sigma = led.centre_sigma_px;
                assert!(
                    dist <= (5.0 * sigma).max(2.0),
                    "frame {}: lamp {} placed {dist:.2} px off, sigma {sigma:.3} px",
                    spec.index,
                    led.id
                );
            }
        }
        for t in truth.iter().filter(|t| t.complete && arrays.contains(&t.id)) {
            arrays_seen += 1;
            // Named once, within 3 px of its true image point.
            let near: Vec<_> = found
                .leds
                .iter()
                .filter(|l| (l.centre_px.x - t.u).hypot(l.centre_px.y - t.v) < t.radius_px)
                .collect();
            assert!(
                near.len() <= 1,
                "frame {}: lamp {} found {} times",
                spec.index,
                t.id,
                near.len()
            );
            arrays_named += usize::from(
                near.first()
                    .is_some_and(|l| l.id == t.id && (l.centre_px.x - t.u).hypot(l.centre_px.y - t.v) < 3.0),
            );
        }
    }
    println!(
        "{located} / {frames} frames located; LED arrays named {arrays_named} / {arrays_seen}; \
         poses within 3 sigma {poses_within_3_sigma} / {located}; {placed} lamps placed"
    );
    assert!(located * 100 >= frames * 95, "{located} / {frames} located");
    assert!(arrays_seen >= 30, "{arrays_seen} arrays in view");
    // Nine arrays in ten are named today (two in three while the outline
    // came from each row's ends; none before the chips were bridged); the
    // rest are refused, never misnamed.
    assert!(arrays_named * 100 >= arrays_seen * 90, "{arrays_named} / {arrays_seen}");
    assert!(
        poses_within_3_sigma * 100 >= located * 97,
        "{poses_within_3_sigma} / {located}"
    );
}

/// Frames of the `real-lamps` ceiling that once gave a confident wrong
/// point: a long diffuse fixture crossed obliquely (frame 2: a 4-row piece
/// taken for the lamp, 200 px off), a panel whose sides fall in dark
/// stripes (frame 36: its profile read past its lit rows, the stripes then
/// refused and a piece placed 20 px off) and a fixture going out of the
/// frame's top in a dark stripe (frame 53: 64 px off), the far end of a
/// long diffuse fixture dimmed by vignetting below the threshold (frame
/// 71: its rim missed, the fixture 4.2 px off at sigma 0.11) and an LED
/// array whose outline fell a chip short on one side, refined to the
/// lattice centre beside it (frame 47: 3.8 px off at sigma 0.02), and
/// panels and fixtures whose centres lie past the frame's top, cut to a
/// corner and two sides that were taken for a piece of a disk (frame 93:
/// 145 px off at sigma 7.6; frame 99: 20 px off at sigma 3.1). Every lamp
/// named is within three of its sigmas of the lamp there, and no
/// rectangle is placed that the frame cuts.
#[test]
fn fixtures_and_panels_are_placed_where_they_say_or_not_at_all() {
    let sc = builtin("real-lamps").unwrap().resolve().unwrap();
    let map = sc.spec.map.clone();
    let mut loc = Locator::new(map.clone(), &sc.camera, LocatorConfig::new(&sc.camera, &map)).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    for index in [2, 36, 47, 53, 71, 93, 99] {
        let spec = &sc.frames[index];
        let (img, truth) = renderer.render(spec).unwrap();
        let seen = loc.observe(&Frame::Gray16(img)).unwrap();
        assert!(seen.leds.len() >= 4, "frame {index}: {:?}", seen.unknown);
        for led in &seen.leds {
            let Some(t) = truth.iter().find(|t| t.id == led.id) else {
                panic!("frame {index}: lamp {} named, but its centre is out of view", led.id);
            };
            let off = (led.centre_px.x - t.u).hypot(led.centre_px.y - t.v);
            // A disk cut by the border still shows its centre by its
            // curvature; a rectangle's cut sides show nothing.
            let rectangle = map.get(led.id).unwrap().shape != vlp_core::LampShape::Disk;
            assert!(
                t.complete || !rectangle,
                "frame {index}: rectangle {} cut by the border, placed",
                led.id
            );
            assert!(
                off <= 3.0 * led.centre_sigma_px.max(0.1),
                "frame {index}: lamp {} {off:.1} px off at sigma {:.2}",
                led.id,
                led.centre_sigma_px
            );
        }
    }
}
