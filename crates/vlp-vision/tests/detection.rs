//! The detector against the simulator, its independent oracle: lamp
//! centres against the true projections, stripe features against the
//! lamps' tones, and what must not be taken for a lamp.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vlp_core::{Gray8, Gray16};
use vlp_geom::CameraModel;
use vlp_sim::{FrameSpec, Renderer, SensorConfig, SimLamp, Waveform};
use vlp_vision::{DetectError, Detector, DetectorConfig};

mod common;
use common::{LINE_TIME, camera, detector_config, renderer};

fn to8(img: &Gray16) -> Gray8 {
    img.to_gray8_saturating()
}

fn frame(index: u32, position: Vector3<f64>, waveforms: Vec<Waveform>) -> FrameSpec {
    FrameSpec {
        index,
        t: 0.5,
        position,
        yaw: 0.0,
        velocity: Vector3::zeros(),
        yaw_rate: 0.0,
        roll_pitch: [0.0; 2],
        waveforms,
        brightness: Vec::new(),
    }
}

/// The contract's tone with the lamp fully off between pulses.
fn tone(frequency_hz: f64, duty: f64, phase_s: f64) -> Waveform {
    Waveform::Tone {
        frequency_hz,
        duty,
        phase_s,
        off_level: 0.0,
    }
}

fn lamp(id: u16, x: f64, y: f64) -> SimLamp {
    SimLamp::disk(id, Vector3::new(x, y, 2.85), 0.075)
}

/// Over many random stripe phases and lamp positions, the measured centre
/// of a striped, saturated, noisy lamp is unbiased: a centroid of its lit
/// pixels would be pulled by up to a stripe's width.
#[test]
fn striped_lamp_centres_are_unbiased() {
    let mut rng = Pcg64Mcg::seed_from_u64(20261214);
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let (mut du, mut dv) = (Vec::new(), Vec::new());
    for (tone_index, (freq, duty)) in [(2000.0, 0.5), (3000.0, 0.35), (4500.0, 0.65)].into_iter().enumerate() {
        let mut r = renderer(
            vec![lamp(1, 0.0, 0.0)],
            SensorConfig::realistic(),
            11 + tone_index as u64,
        );
        for i in 0..40 {
            // The camera below the lamp, the lamp anywhere in the crop.
            let c = Vector3::new(rng.random_range(-0.25..0.25), rng.random_range(-0.18..0.18), 0.25);
            let wave = tone(freq, duty, rng.random_range(0.0..1.0 / freq));
            let (img, truth) = r.render(&frame(i, c, vec![wave.clone()])).unwrap();
            let Some(t) = truth.first().filter(|t| t.complete) else {
                continue;
            };
            let d = det.detect(&to8(&img)).unwrap();
            assert_eq!(d.regions.len(), 1, "frame {i}: {:?}", d.rejected);
            let reg = &d.regions[0];
            du.push(reg.centre_px.x - t.u);
            dv.push(reg.centre_px.y - t.v);
            let period = 1.0 / (freq * LINE_TIME);
            println!(
                "DBG {tone_index} {i} {:.4} {:.4} {:.4} {:.4}",
                reg.stripes.period_rows, reg.stripes.duty, reg.stripes.duty_sigma, reg.stripes.period_sigma_rows
            );
            assert!(
                (reg.stripes.period_rows - period).abs() < 0.02 * period,
                "{:?}",
                reg.stripes
            );
            assert!(
                (reg.stripes.duty - duty).abs() < 3.0 * reg.stripes.duty_sigma.max(0.01),
                "{:?}",
                reg.stripes
            );
        }
    }
    let stats = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt();
        (m, sd)
    };
    let ((mu, su), (mv, sv)) = (stats(&du), stats(&dv));
    println!(
        "{} lamps: u error {mu:.4} +- {su:.4} px, v error {mv:.4} +- {sv:.4} px",
        du.len()
    );
    assert!(du.len() >= 100);
    assert!(mu.abs() < 0.05 && mv.abs() < 0.05, "bias u {mu} v {mv}");
    assert!(su < 0.2 && sv < 0.2, "sd u {su} v {sv}");
}

#[test]
fn black_flat_and_noise_only_frames_have_nothing_in_them() {
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    for level in [0u8, 128, 255] {
        let img = Gray8::from_vec(640, 480, vec![level; 640 * 480]).unwrap();
        assert!(
            matches!(det.detect(&img), Err(DetectError::Empty { .. })),
            "level {level}"
        );
    }
    // A sensor's noise, hot pixels and a heavy radiation dose, no lamp:
    // nothing passes for a lamp.
    let mut sensor = SensorConfig::realistic();
    sensor.speck_rate = 300.0;
    sensor.streak_rate = 20.0;
    let mut r = renderer(vec![lamp(1, 50.0, 50.0)], sensor, 3);
    let wave = tone(2000.0, 0.5, 0.0);
    for i in 0..5 {
        let (img, _) = r
            .render(&frame(i, Vector3::new(0.0, 0.0, 0.25), vec![wave.clone()]))
            .unwrap();
        match det.detect(&to8(&img)) {
            Ok(d) => assert!(d.regions.is_empty(), "frame {i}: {:?}", d.regions),
            Err(e) => assert!(matches!(e, DetectError::Empty { .. }), "{e}"),
        }
    }
}

#[test]
fn radiation_hits_do_not_disturb_a_lamp_and_sixteen_bits_work() {
    let mut sensor = SensorConfig::realistic();
    sensor.speck_rate = 300.0;
    sensor.streak_rate = 20.0;
    sensor.bit_depth = 16;
    let mut r = renderer(vec![lamp(1, 0.0, 0.0)], sensor, 5);
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let wave = tone(3000.0, 0.35, 1e-4);
    for i in 0..5 {
        let (img, truth) = r
            .render(&frame(i, Vector3::new(0.02, -0.03, 0.25), vec![wave.clone()]))
            .unwrap();
        let d = det.detect(&img).unwrap();
        assert_eq!(d.regions.len(), 1, "frame {i}: {:?}", d.rejected);
        let t = &truth[0];
        let e = (d.regions[0].centre_px - nalgebra::Vector2::new(t.u, t.v)).norm();
        assert!(e < 0.3, "frame {i}: centre off by {e} px");
        assert!(d.specks + d.rejected.len() > 10, "the hits were seen and set aside");
    }
}

/// A low-depth sensor's values in a 16-bit file (here 0..511, unshifted)
/// are not a dark frame, though they use under 1 % of the 16-bit range.
#[test]
fn low_bit_depth_values_in_sixteen_bit_frames() {
    let mut sensor = SensorConfig::realistic();
    sensor.bit_depth = 16;
    let mut r = renderer(vec![lamp(1, 0.0, 0.0)], sensor, 6);
    let wave = tone(2000.0, 0.5, 0.0);
    let (img, truth) = r
        .render(&frame(0, Vector3::new(0.01, 0.02, 0.25), vec![wave.clone()]))
        .unwrap();
    let low = Gray16::from_vec(640, 480, img.as_slice().iter().map(|&v| v >> 7).collect()).unwrap();
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let d = det.detect(&low).unwrap();
    assert_eq!(d.regions.len(), 1, "{:?}", d.rejected);
    let e = (d.regions[0].centre_px - nalgebra::Vector2::new(truth[0].u, truth[0].v)).norm();
    assert!(e < 0.3, "{e}");
}

#[test]
fn a_steady_light_is_not_a_lamp() {
    let mut r = renderer(vec![lamp(1, 0.0, 0.0)], SensorConfig::realistic().without_noise(), 9);
    let (img, _) = r
        .render(&frame(0, Vector3::new(0.0, 0.0, 0.25), vec![Waveform::Steady]))
        .unwrap();
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let d = det.detect(&to8(&img)).unwrap();
    assert!(d.regions.is_empty());
    assert_eq!(d.rejected.len(), 1, "{:?}", d.rejected);
}

#[test]
fn frames_of_the_wrong_size_are_refused() {
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let img = Gray8::new(320, 240);
    assert!(matches!(det.detect(&img), Err(DetectError::Size { .. })));
}

/// Real stripes: a Lumia 1020 photo of Luxapose's test rig (five lamps at
/// 2.0 to 4.0 kHz, 21.0 us per line, 60 us exposure), read in place from the
/// shared data folder (skipped where it is absent; never copied here).
/// Its lamps are not the contract's uniform disks (a saturated chip in a
/// dimmer glow), and the phone's line time is only nominal, so this checks
/// detection and stripe reading on real images, not identification.
#[test]
fn real_rolling_shutter_photo_of_five_lamps() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/lab11-luxapose-samples/x_0_y_1.27.jpg");
    if !path.exists() {
        println!("skipped: {} not found", path.display());
        return;
    }
    let vlp_core::Frame::Gray8(img) = vlp_io::read_frame(&path).unwrap() else {
        panic!("an 8-bit JPEG")
    };
    let cam = vlp_core::CameraInfo::new(
        "lumia_1020_back",
        7712,
        4352,
        5620.0,
        5620.0,
        3855.5,
        2175.5,
        [0.0; 5],
        2.1035e-5,
        6e-5,
    )
    .unwrap();
    let mut det = Detector::new(DetectorConfig::for_camera(&cam, None), CameraModel::from_info(&cam)).unwrap();
    let d = det.detect(&img).unwrap();
    assert_eq!(d.regions.len(), 5, "{:?}", d.rejected);
    let mut freqs: Vec<f64> = d
        .regions
        .iter()
        .map(|r| r.stripes.frequency_hz(cam.line_time_s))
        .collect();
    // The rig's centre lamp is its 4 kHz one.
    let centre = d
        .regions
        .iter()
        .min_by(|a, b| {
            let da = (a.centre_px - nalgebra::Vector2::new(3855.5, 2175.5)).norm();
            let db = (b.centre_px - nalgebra::Vector2::new(3855.5, 2175.5)).norm();
            da.total_cmp(&db)
        })
        .unwrap();
    let fc = centre.stripes.frequency_hz(cam.line_time_s);
    assert!((fc - 4000.0).abs() < 0.05 * 4000.0, "centre lamp at {fc} Hz");
    freqs.sort_by(f64::total_cmp);
    println!("lamp tones: {freqs:?}");
    assert!((fc - freqs[4]).abs() < 1e-9, "the centre lamp has the highest tone");
    for w in freqs.windows(2) {
        assert!(w[1] > 1.05 * w[0], "five distinct tones: {freqs:?}");
    }
    assert!(freqs[0] > 1800.0 && freqs[4] < 4400.0, "{freqs:?}");
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]

    /// Whatever a frame holds (blobs, bars, stripes at any level, noise),
    /// detection answers (lamps, or why not); it never panics.
    #[test]
    fn any_frame_gets_an_answer(
        seed in 0u64..1_000_000,
        background in 0u8..=255,
        blobs in 0usize..40,
        noise in 0u8..60,
    ) {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let (w, h) = (640usize, 480usize);
        let mut data = vec![background; w * h];
        for _ in 0..blobs {
            let (x0, y0) = (rng.random_range(0..w), rng.random_range(0..h));
            let (bw, bh) = (rng.random_range(1..200), rng.random_range(1..200));
            let level: u8 = rng.random();
            let period = rng.random_range(2..60);
            let duty = rng.random_range(1..=period);
            for y in y0..(y0 + bh).min(h) {
                if (y % period) >= duty {
                    continue;
                }
                for x in x0..(x0 + bw).min(w) {
                    data[y * w + x] = level;
                }
            }
        }
        for v in data.iter_mut() {
            let n = rng.random_range(0..=noise);
            *v = v.saturating_add(n);
        }
        let img = Gray8::from_vec(640, 480, data).unwrap();
        let mut det = Detector::new(detector_config(), camera()).unwrap();
        let _ = det.detect(&img);
    }
}

/// Two lamps at different heights whose images lie one above the other,
/// close enough that their stripes merge into one candidate (a regression:
/// the second lamp was lost, or both were refused as "no circle"): each is
/// found, at its own centre.
#[test]
fn stacked_lamps_in_one_candidate_are_both_found() {
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let mut found_both = 0;
    for (i, gap_px) in [6.0, 12.0, 20.0].into_iter().enumerate() {
        // A near lamp (2.6 m above the camera, radius ~32 px) and a far
        // one (5 m, ~16 px), the far one straight above in the image with
        // `gap_px` between their disks.
        let near = SimLamp::disk(1, Vector3::new(0.0, 0.0, 2.85), 0.075);
        let z_far = 5.25;
        let v_far = -(32.0 + gap_px + 16.5);
        let far = SimLamp::disk(2, Vector3::new(0.0, v_far / 1100.0 * (z_far - 0.25), z_far), 0.075);
        let mut r = renderer(vec![near, far], SensorConfig::realistic(), 40 + i as u64);
        let spec = frame(
            i as u32,
            Vector3::new(0.0, 0.02, 0.25),
            vec![tone(2000.0, 0.5, 1e-4), tone(3000.0, 0.4, 0.7e-4)],
        );
        let (img, truth) = r.render(&spec).unwrap();
        let d = det.detect(&to8(&img)).unwrap();
        let mut hits = 0;
        for t in truth.iter().filter(|t| t.complete) {
            let best = d
                .regions
                .iter()
                .map(|reg| (reg.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(best < 0.5 || best > t.radius_px, "lamp {} found {best:.2} px off", t.id);
            hits += usize::from(best < 0.5);
        }
        found_both += usize::from(hits == 2);
        println!(
            "gap {gap_px} px: {hits} of {} lamps; rejected {:?}",
            truth.len(),
            d.rejected
        );
    }
    assert_eq!(found_both, 3);
}

/// A far lamp of long period whose only lit stripe falls on the rim of its
/// disk (a cap of a few rows) is still found, with a centre uncertainty
/// that says how little of the outline it shows, and the centre within
/// that uncertainty of the truth.
#[test]
fn a_lamp_lit_only_on_its_rim_is_found_with_an_honest_uncertainty() {
    let mut cfg = detector_config();
    cfg.max_period_rows = 120.0;
    cfg.max_dark_run_rows = 60.0;
    let mut det = Detector::new(cfg, camera()).unwrap();
    let mut found = 0;
    for (i, phase) in (0..8).map(|k| f64::from(k) / 8.0).enumerate() {
        let mut r = renderer(vec![lamp(1, 0.0, 0.0)], SensorConfig::realistic(), 60 + i as u64);
        // 1000 Hz, duty 0.15: an 8-row lit stripe every 54 rows across a
        // 65-row disk; for some phases the stripes fall on the rims only.
        let (img, truth) = r
            .render(&frame(
                i as u32,
                Vector3::new(0.0, 0.0, 0.25),
                vec![tone(1000.0, 0.15, phase * 1e-3)],
            ))
            .unwrap();
        let Some(t) = truth.first() else { continue };
        let Ok(d) = det.detect(&to8(&img)) else { continue };
        for reg in &d.regions {
            let off = (reg.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm();
            assert!(
                off < 4.0 * reg.centre_sigma_px.max(0.1),
                "{off:.2} px off, sigma {:.2}",
                reg.centre_sigma_px
            );
            found += 1;
        }
    }
    assert!(found >= 7, "{found} of 8 found");
}

/// Two lamps at different heights whose images touch side by side make
/// one candidate whose edge points lie on two circles (a regression: the
/// hall's frames 9 and 11, where lamps 20 and 28 touch, were refused as
/// "no circle"): both are found, each at its own centre.
#[test]
fn touching_lamps_side_by_side_are_both_found() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/scenarios/hall-32-packed-tones.toml"
    );
    let sc = vlp_sim::ScenarioSpec::load(path).unwrap().resolve().unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    let cfg = DetectorConfig::for_camera(&sc.camera, Some(&sc.spec.map));
    let mut det = Detector::new(cfg, CameraModel::from_info(&sc.camera)).unwrap();
    for index in [9, 11] {
        let (img, truth) = r.render(&sc.frames[index]).unwrap();
        let d = det.detect(&to8(&img)).unwrap();
        for id in [20, 28] {
            let t = truth.iter().find(|t| t.id == id).unwrap();
            let best = d
                .regions
                .iter()
                .map(|reg| (reg.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                best < 0.5,
                "frame {index}: lamp {id} found {best:.2} px off; rejected {:?}",
                d.rejected
            );
        }
    }
}

/// A linear fixture cut by the frame's border shows nothing of its cut end:
/// it is refused as cut, not placed at the middle of what is seen; the
/// same fixture whole is found at its centre.
#[test]
fn a_rectangle_cut_by_the_border_is_refused_and_whole_it_is_found() {
    let fixture = SimLamp {
        shape: vlp_core::LampShape::Rectangle {
            length: 0.6,
            width: 0.15,
            yaw: 0.2,
        },
        radius: (0.6f64 * 0.15 / std::f64::consts::PI).sqrt(),
        ..SimLamp::disk(1, Vector3::new(0.0, 0.0, 2.85), 0.0)
    };
    let mut r = renderer(vec![fixture], SensorConfig::realistic(), 5);
    let cfg = DetectorConfig {
        rectangles: true,
        ..detector_config()
    };
    let mut det = Detector::new(cfg, camera()).unwrap();
    let (mut whole, mut cut) = (0, 0);
    for (i, x) in [0.0, 0.3, 0.55, -0.55, 0.7, -0.7].into_iter().enumerate() {
        let (img, truth) = r
            .render(&frame(
                i as u32,
                Vector3::new(x, 0.02, 0.25),
                vec![tone(2000.0, 0.5, 1e-4)],
            ))
            .unwrap();
        let t = &truth[0];
        let d = det.detect(&to8(&img)).unwrap();
        let near: Vec<_> = d
            .regions
            .iter()
            .filter(|g| (g.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm() < 150.0)
            .collect();
        if t.complete {
            whole += 1;
            assert_eq!(near.len(), 1, "frame {i}: {:?}", d.rejected);
            let off = (near[0].centre_px - nalgebra::Vector2::new(t.u, t.v)).norm();
            assert!(off < 0.5, "frame {i}: {off:.2} px off");
        } else {
            cut += 1;
            assert!(
                near.is_empty(),
                "frame {i}: a cut fixture placed at {:?}",
                near[0].centre_px
            );
            assert!(
                d.rejected
                    .iter()
                    .any(|j| j.reason == vlp_vision::RejectReason::CutByBorder),
                "frame {i}: {:?}",
                d.rejected
            );
        }
    }
    assert!(whole >= 1 && cut >= 2, "{whole} whole, {cut} cut");
}

/// A diffuse fixture going out of the top or bottom of the frame, the
/// border at every phase of its stripes: where the border falls in a dark
/// stripe no lit row touches it, and a fit to the rows seen would take
/// them for the whole lamp. A cut fixture is never placed; a whole one is
/// placed right or, within one of its dark stripes of the border, refused.
#[test]
fn a_rectangle_going_out_in_a_dark_stripe_is_refused() {
    let fixture = SimLamp {
        shape: vlp_core::LampShape::Rectangle {
            length: 0.9,
            width: 0.15,
            yaw: 0.3,
        },
        radius: (0.9f64 * 0.15 / std::f64::consts::PI).sqrt(),
        profile: vlp_sim::RadianceProfile::Diffuse,
        ..SimLamp::disk(1, Vector3::new(0.0, 0.0, 2.85), 0.0)
    };
    let sensor = SensorConfig {
        defocus_px: 1.2,
        bit_depth: 16,
        ..SensorConfig::realistic()
    };
    let mut r = renderer(vec![fixture], sensor, 9);
    let cfg = DetectorConfig {
        rectangles: true,
        max_diameter_px: 480.0,
        ..detector_config()
    };
    let mut det = Detector::new(cfg, camera()).unwrap();
    let (mut whole, mut cut, mut i) = (0, 0, 0);
    for k in 0..9 {
        for sign in [1.0, -1.0] {
            for quarter in 0..4 {
                let y = sign * (0.36 + 0.02 * f64::from(k));
                let wave = tone(4200.0, 0.45, f64::from(quarter) * 0.6e-4);
                let (img, truth) = r.render(&frame(i, Vector3::new(0.05, y, 0.25), vec![wave])).unwrap();
                i += 1;
                let t = &truth[0];
                let d = det.detect(&img).unwrap();
                let near: Vec<_> = d
                    .regions
                    .iter()
                    .filter(|g| (g.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm() < 200.0)
                    .collect();
                if t.complete {
                    whole += 1;
                    for g in near {
                        let off = (g.centre_px - nalgebra::Vector2::new(t.u, t.v)).norm();
                        assert!(
                            off < 3.0 * g.centre_sigma_px.max(0.3),
                            "frame {i}: a whole fixture {off:.2} px off"
                        );
                    }
                } else {
                    cut += 1;
                    assert!(
                        near.is_empty(),
                        "frame {i}: a cut fixture (true centre ({:.1}, {:.1})) placed at {:?}",
                        t.u,
                        t.v,
                        near[0].centre_px
                    );
                }
            }
        }
    }
    assert!(whole >= 4 && cut >= 8, "{whole} whole, {cut} cut");
}

/// A diffuser whose bright middle saturates while its rim does not: rows
/// partly at the ceiling are read by their dimmer samples, so the stripes'
/// edges stay put. Period and duty agree with the truth within their own
/// uncertainty (a trimmed mean of such rows read the duty 0.001 to 0.003
/// off at a 0.0003 sigma).
#[test]
fn a_partly_saturated_diffuser_reads_its_tone_within_its_sigma() {
    let mut rng = Pcg64Mcg::seed_from_u64(20261220);
    let diffuser = SimLamp {
        profile: vlp_sim::RadianceProfile::Diffuse,
        ..lamp(1, 0.0, 0.0)
    };
    let mut sensor = SensorConfig::realistic();
    sensor.bit_depth = 16;
    sensor.lamp_level = 1.1;
    sensor.defocus_px = 1.2;
    let mut r = renderer(vec![diffuser], sensor, 17);
    let mut det = Detector::new(detector_config(), camera()).unwrap();
    let (freq, duty) = (2000.0, 0.47);
    let period = 1.0 / (freq * LINE_TIME);
    let (mut n, mut within) = (0, 0);
    for i in 0..40 {
        let c = Vector3::new(rng.random_range(-0.2..0.2), rng.random_range(-0.15..0.15), 0.25);
        let wave = tone(freq, duty, rng.random_range(0.0..1.0 / freq));
        let (img, truth) = r.render(&frame(i, c, vec![wave])).unwrap();
        if !truth.first().is_some_and(|t| t.complete) {
            continue;
        }
        let d = det.detect(&img).unwrap();
        assert_eq!(d.regions.len(), 1, "frame {i}: {:?}", d.rejected);
        let s = &d.regions[0].stripes;
        n += 1;
        let zp = (s.period_rows - period) / s.period_sigma_rows;
        let zd = (s.duty - duty) / s.duty_sigma;
        within += usize::from(zp.abs() <= 3.0 && zd.abs() <= 3.0);
        assert!(zp.abs() < 6.0 && zd.abs() < 6.0, "frame {i}: {s:?}");
    }
    println!("{within} / {n} within 3 sigma");
    assert!(n >= 30 && within * 100 >= n * 90, "{within} / {n}");
}
