//! `vlp-eval` on a hand-made truth and results with known statistics.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use vlp_core::{FrameTruth, LedTruth};
use vlp_eval::{parse_results, plot_cdf, plot_histogram, plot_positions, score};

fn truth() -> Vec<FrameTruth> {
    (0..5)
        .map(|i| FrameTruth {
            frame: i,
            image: format!("images/f{i:04}.png"),
            t: f64::from(i) * 0.1,
            x: 1.0,
            y: 2.0,
            z: 0.25,
            yaw: 3.1,
            roll: 0.0,
            pitch: 0.0,
            leds: vec![
                LedTruth {
                    id: 1,
                    u: 100.0,
                    v: 200.0,
                    radius_px: 30.0,
                    complete: true,
                },
                LedTruth {
                    id: 2,
                    u: 900.0,
                    v: 500.0,
                    radius_px: 30.0,
                    complete: true,
                },
                LedTruth {
                    id: 3,
                    u: 1.0,
                    v: 700.0,
                    radius_px: 30.0,
                    complete: false,
                },
            ],
        })
        .collect()
}

/// Errors 1, 2, 3 and 4 mm (along x or y), one frame not located; yaw
/// error 0.09 deg across the +-pi wrap; frame 3 misnames lamp 2 as lamp 3;
/// frame 1 sees lamp 3, cut by the frame's edge (counted neither way), and
/// lamp 4, whose centre is outside the frame (no truth: uncounted); frame 4
/// sees a "lamp 5" where there is none.
const RESULTS: &str = r#"{"image":"run/images/f0000.png","ok":true,"x":1.001,"y":2.0,"z":0.26,"yaw":-3.181592653589793,"leds":[{"id":1,"u":100.3,"v":200.1},{"id":2,"u":900.0,"v":500.5}]}
{"image":"run/images/f0001.png","ok":true,"x":1.0,"y":1.998,"yaw":3.1,"leds":[{"id":1,"u":100.0,"v":200.0},{"id":2,"u":900.0,"v":500.0},{"id":3,"u":1.5,"v":700.0},{"id":4,"u":-5.0,"v":1300.0}]}

{"image":"run/images/f0002.png","ok":false,"error":"1 recognised lamp(s), at least 2 needed (1 lamp region(s) found)"}
{"image":"run/images/f0003.png","ok":true,"x":0.997,"y":2.0,"yaw":3.1,"leds":[{"id":1,"u":100.0,"v":200.0},{"id":3,"u":900.0,"v":500.0}]}
{"image":"run/images/f0004.png","ok":true,"x":1.0,"y":2.004,"yaw":3.1,"leds":[{"id":1,"u":100.0,"v":200.0},{"id":2,"u":903.0,"v":500.0},{"id":5,"u":500.0,"v":500.0}]}
"#;

#[test]
fn statistics_by_hand() {
    let results = parse_results(RESULTS, Path::new("located.jsonl")).unwrap();
    assert_eq!(results.len(), 5);
    let s = score("test", &truth(), &results, Some((2048, 1536))).unwrap();
    assert_eq!((s.frames, s.results, s.located), (5, 5, 4));
    assert!((s.located_fraction - 0.8).abs() < 1e-12);
    let e = s.error_mm.unwrap();
    assert!((e.mean - 2.5).abs() < 1e-9, "{e:?}");
    assert!((e.median - 2.5).abs() < 1e-9);
    assert!((e.p90 - 4.0).abs() < 1e-9 && (e.max - 4.0).abs() < 1e-9);
    let y = s.yaw_error_deg.unwrap();
    let wrapped = (-3.181592653589793f64 - 3.1 + std::f64::consts::TAU).to_degrees().abs();
    assert!(
        (y.max - wrapped).abs() < 1e-9 && y.max < 0.1,
        "the wrap around pi is no error of 360 degrees: {y:?}"
    );
    // Heights: only frame 0 reports z, 10 mm off.
    assert!((s.z_error_mm.unwrap().mean - 10.0).abs() < 1e-9);
    // Whole lamps in the 4 located frames: 8. Identified: f0 2, f1 2, f3 1
    // (lamp 2 misnamed), f4 1 (lamp 2 3 px off: beyond the 2 px tolerance).
    assert_eq!(s.whole_lamps, 8);
    assert_eq!(s.identified, 6);
    // Wrong: f3's "lamp 3" at lamp 2's place and f4's ghost; f4's lamp 2,
    // 3 px off, has the right ID but its centre off.
    assert_eq!((s.wrong_ids, s.centre_off), (2, 1));
    assert_eq!(
        s.failures,
        vec![("N recognised lamp(s), at least N needed".to_string(), 1)]
    );
    assert!(s.time_ms.is_none());
    let md = vlp_eval::markdown("hand-made", std::slice::from_ref(&s));
    assert!(
        md.contains("| test | 4 / 5 (80.0 %) | 6 / 8 (75.0 %) | 2 | 1 | 2.50 mm | 2.50 mm | 4.00 mm | 4.00 mm |"),
        "{md}"
    );
    assert!(md.contains("1 x N recognised lamp(s), at least N needed"));
}

#[test]
fn results_that_do_not_fit_the_truth_are_refused() {
    let other = r#"{"image":"elsewhere/g0001.png","ok":false,"error":"x"}"#;
    let r = parse_results(other, Path::new("l.jsonl")).unwrap();
    let e = score("t", &truth(), &r, None).unwrap_err().to_string();
    assert!(
        e.contains("elsewhere/g0001.png") && e.contains("images/f0000.png"),
        "{e}"
    );
    let twice = "{\"image\":\"images/f0001.png\",\"ok\":false}\n{\"image\":\"x/images/f0001.png\",\"ok\":false}";
    let r = parse_results(twice, Path::new("l.jsonl")).unwrap();
    assert!(
        score("t", &truth(), &r, None)
            .unwrap_err()
            .to_string()
            .contains("two results")
    );
    // Malformed lines name the file and the line.
    for (text, what) in [
        ("{\"image\":\"a\",\"ok\":true}\n", "`x`"),
        ("\n{\"ok\":true}", "line 2"),
        ("not json", "line 1"),
        (
            "{\"image\":\"a\",\"ok\":false,\"leds\":[{\"id\":70000,\"u\":1,\"v\":2}]}",
            "`leds[0].id`",
        ),
    ] {
        let e = parse_results(text, Path::new("out/l.jsonl")).unwrap_err().to_string();
        assert!(e.contains("out/l.jsonl") && e.contains(what), "{e}");
    }
}

#[test]
fn plots_are_pngs_with_content() {
    let results = parse_results(RESULTS, Path::new("located.jsonl")).unwrap();
    let a = score("method A", &truth(), &results, None).unwrap();
    let mut b = a.clone();
    b.label = "method B".into();
    for f in &mut b.per_frame {
        f.error_m *= 2.0;
    }
    let dir = tempfile::tempdir().unwrap();
    let scores = [a, b];
    let cdf = dir.path().join("cdf.png");
    let hist = dir.path().join("hist.png");
    let pos = dir.path().join("pos.png");
    plot_cdf(&cdf, "CDF", &scores).unwrap();
    plot_histogram(&hist, "Histogram", &scores).unwrap();
    plot_positions(&pos, "Positions", &scores).unwrap();
    for p in [&cdf, &hist, &pos] {
        let img = image::open(p).unwrap().to_rgb8();
        assert!(img.width() >= 1000 && img.height() >= 700);
        // Text, axes and both series' colours are drawn.
        let dark = img.pixels().filter(|p| p.0.iter().all(|&c| c < 80)).count();
        let blue = img.pixels().filter(|p| p.0 == [31, 119, 180]).count();
        assert!(dark > 2000, "{}: {dark} dark pixels", p.display());
        assert!(blue > 50, "{}: {blue} pixels of the first series", p.display());
    }
    // An unwritable place is an error that names the file.
    let e = plot_cdf(Path::new("/nonexistent/dir/cdf.png"), "x", &scores).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/dir/cdf.png"));
}

/// The identified whole lamps' readings against the truth, by hand: lamp
/// 1 is read in every frame with a point 0.3 and 0 px right and a tone
/// 1 % high (inside 3 sigma once, outside once); lamps named wrong, cut by
/// the border or without a tone are left out of the tone figures. The
/// centre's sigma is scored over every right ID that gives one, lamp 2
/// read 3 px off too.
#[test]
fn lamp_readings_by_hand() {
    let results = parse_results(
        r#"{"image":"run/images/f0000.png","ok":true,"x":1.0,"y":2.0,"yaw":3.1,"leds":[{"id":1,"u":100.3,"v":200.0,"centre_sigma":0.05,"frequency":2020.0,"frequency_sigma":10.0,"duty":0.51,"duty_sigma":0.01},{"id":2,"u":900.0,"v":500.0}]}
{"image":"run/images/f0001.png","ok":true,"x":1.0,"y":2.0,"yaw":3.1,"leds":[{"id":1,"u":100.0,"v":200.0,"centre_sigma":0.1,"frequency":2020.0,"frequency_sigma":2.0,"duty":0.5,"duty_sigma":0.01},{"id":3,"u":900.0,"v":500.0,"frequency":3000.0,"frequency_sigma":1.0,"duty":0.5,"duty_sigma":0.01}]}
{"image":"run/images/f0002.png","ok":true,"x":1.0,"y":2.0,"yaw":3.1,"leds":[{"id":2,"u":903.0,"v":500.0,"centre_sigma":1.5}]}
"#,
        Path::new("r.jsonl"),
    )
    .unwrap();
    let tones = [(1u16, (2000.0, 0.5)), (2, (3000.0, 0.4))].into_iter().collect();
    let r = vlp_eval::lamp_readings(&truth(), &results, &tones).unwrap();
    // Lamp 1 twice and lamp 2 once (its point, without a tone); lamp 3's
    // name is wrong there.
    assert_eq!(r.lamps, 3);
    assert!((r.centre_bias_px[0] - 0.1).abs() < 1e-12 && r.centre_bias_px[1].abs() < 1e-12);
    assert_eq!(r.toned, 2);
    assert!((r.frequency_bias - 0.01).abs() < 1e-12);
    assert!((r.duty_bias - 0.005).abs() < 1e-12);
    // 20 Hz off: within 3 x 10 Hz, not within 3 x 2 Hz.
    assert!((r.frequency_within_3_sigma - 0.5).abs() < 1e-12 && (r.within_3_sigma - 0.5).abs() < 1e-12);
    assert_eq!(r.per_lamp.len(), 2);
    assert_eq!(r.per_lamp[0].0, 1);
    // 0.3 px off at 0.05 px is out; 0 at 0.1 and 3 at 1.5 px are in.
    assert_eq!(r.centre_sigmas, 3);
    assert!((r.centre_within_3_sigma.unwrap() - 2.0 / 3.0).abs() < 1e-12);
    assert_eq!(r.per_lamp[1].1.centre_sigmas, 1);
}
