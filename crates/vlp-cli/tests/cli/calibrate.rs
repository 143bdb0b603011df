//! `vlp calibrate` (contract §5), `vlp eval` and `vlp demo` end to end.
use std::path::Path;

use vlp_core::{CameraInfo, LampMap};

use crate::common::{fails, ok, refused, s, succeeds, vlp};

/// `vlp calibrate METHOD --map MAP --camera CAM REST...`.
fn calibrate(method: &str, dir: &Path, rest: &[&str]) -> std::process::Output {
    let (map, cam) = (dir.join("map.toml"), dir.join("camera.yaml"));
    let mut args = vec!["calibrate", method, "--map", s(&map), "--camera", s(&cam)];
    args.extend_from_slice(rest);
    vlp(&args)
}

/// The principal point a corrected file has, less the nominal one, is
/// `expected` within `tolerance` px.
fn assert_moved(file: &Path, nominal: &CameraInfo, expected: [f64; 2], tolerance: f64) -> CameraInfo {
    let c = CameraInfo::load(file).unwrap();
    let moved = [c.cx() - nominal.cx(), c.cy() - nominal.cy()];
    assert!(
        (moved[0] - expected[0]).abs() < tolerance && (moved[1] - expected[1]).abs() < tolerance,
        "{} moved the principal point by {moved:?}, expected {expected:?}",
        file.display()
    );
    c
}

#[test]
fn the_three_methods_write_camera_files_that_locate() {
    let tmp = tempfile::tempdir().unwrap();
    let (rot, disp) = (tmp.path().join("rot"), tmp.path().join("disp"));
    ok(&["simulate", "paper-rotation", "-o", s(&rot)]);
    ok(&["simulate", "paper-dispersion", "-o", s(&disp)]);
    let nominal = CameraInfo::load(rot.join("camera.yaml")).unwrap();

    // Rotation: the pixel that sees the robot's turning axis (the built-in
    // robot turns 9.4 mm off the lens: about 4 px from the vertical's pixel).
    let out_r = tmp.path().join("r.yaml");
    let report = succeeds(calibrate("rotation", &rot, &[s(&rot), "-o", s(&out_r)]));
    assert!(report.contains("3 lamp circle(s)"), "{report}");
    assert_moved(&out_r, &nominal, [18.0, -4.7], 1.0);

    // Dispersion: the vertical's pixel (+20.9, -7.1) with the spot's survey error folded in.
    let out_d = tmp.path().join("d.yaml");
    let images = disp.join("images");
    let report = succeeds(calibrate(
        "dispersion",
        &rot,
        &["--at", "0.86,0.86", s(&images), "-o", s(&out_d)],
    ));
    assert!(report.contains("24 frame(s) located"), "{report}");
    assert_moved(&out_d, &nominal, [20.9, -7.1], 1.0);

    // Joint: the principal point (17, -11) and the tilt apart.
    let out_j = tmp.path().join("j.yaml");
    let surveyed = tmp.path().join("surveyed.toml");
    let spot = format!("0.86,0.86:{}", s(&disp));
    let report = succeeds(calibrate(
        "joint",
        &rot,
        &[
            "--rotation",
            s(&rot),
            "--dispersion",
            &spot,
            "-o",
            s(&out_j),
            "--map-output",
            s(&surveyed),
        ],
    ));
    assert!(
        report.contains("mount tilt rx") && report.contains("lever arm forward"),
        "{report}"
    );
    assert!(
        report.contains("focal length fx") && report.contains("not determined"),
        "{report}"
    );
    let cj = assert_moved(&out_j, &nominal, [17.0, -11.0], 0.5);
    let m = cj.mount_rotation.expect("the joint method writes the tilt");
    assert!((m[0] - 0.0035).abs() < 3e-4 && (m[1] + 0.0035).abs() < 3e-4, "{m:?}");
    assert_eq!(LampMap::load(&surveyed).unwrap().lamps().len(), 3);

    // The corrected file is one `vlp locate` takes: the dispersion frames
    // are then located at their spot.
    let map = rot.join("map.toml");
    let images: Vec<String> = (0..24)
        .map(|i| s(&disp.join(format!("images/f{i:04}.png"))).to_owned())
        .collect();
    let mut args = vec!["locate", "--map", s(&map), "--camera", s(&out_j)];
    args.extend(images.iter().map(String::as_str));
    let located = ok(&args);
    for line in located.lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        let (x, y) = (v["x"].as_f64().unwrap(), v["y"].as_f64().unwrap());
        assert!((x - 0.86).hypot(y - 0.86) < 0.005, "{line}");
    }
}

#[test]
fn calibration_errors_name_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let rot = tmp.path().join("rot");
    ok(&["simulate", "paper-rotation", "--ideal", "-o", s(&rot)]);
    let out = tmp.path().join("o.yaml");
    let o = s(&out);
    assert!(refused(calibrate("dispersion", &rot, &["--at", "0.86;0.86", s(&rot), "-o", o])).contains("--at"));
    // Two frames cannot make a circle.
    let (f0, f1) = (rot.join("images/f0000.png"), rot.join("images/f0001.png"));
    let e = refused(calibrate("rotation", &rot, &[s(&f0), s(&f1), "-o", o]));
    assert!(e.contains("3 or more"), "{e}");
    // An empty folder.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    assert!(refused(calibrate("rotation", &rot, &[s(&empty), "-o", o])).contains("no image files"));
    // Joint without recordings.
    let e = refused(calibrate("joint", &rot, &["-o", o]));
    assert!(e.contains("no recordings"), "{e}");
    // An unreadable image is left out with its reason; the rest calibrate.
    std::fs::write(rot.join("images/f0003.png"), b"not a png").unwrap();
    let output = calibrate("rotation", &rot, &[s(&rot), "-o", o]);
    assert!(output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("f0003.png"));
    CameraInfo::load(&out).unwrap();
}

#[test]
fn eval_scores_results_and_runs_the_pipeline() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rot");
    ok(&["simulate", "paper-rotation", "--ideal", "-o", s(&dir)]);
    // The pipeline, timed.
    let report = ok(&["eval", s(&dir), "-o", s(&tmp.path().join("e1"))]);
    assert!(
        report.contains("| camera | 12 / 12 (100.0 %) | 36 / 36 (100.0 %) | 0 |"),
        "{report}"
    );
    assert!(report.contains(" ms (p90 "), "time per frame: {report}");
    for f in [
        "report.md",
        "report.json",
        "error-cdf.png",
        "error-histogram.png",
        "positions.png",
    ] {
        assert!(tmp.path().join("e1").join(f).is_file(), "{f}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("e1/report.json")).unwrap()).unwrap();
    assert!(json[0]["error_mm"]["max"].as_f64().unwrap() < 1.0);
    // Results from a file, two sets compared; one line shifted by 1 cm.
    let located = ok(&[
        "locate",
        "--map",
        s(&dir.join("map.toml")),
        "--camera",
        s(&dir.join("camera.yaml")),
        s(&dir.join("images/f0000.png")),
        s(&dir.join("images/f0001.png")),
    ]);
    let a = tmp.path().join("a.jsonl");
    std::fs::write(&a, &located).unwrap();
    let mut first: serde_json::Value = serde_json::from_str(located.lines().next().unwrap()).unwrap();
    first["x"] = serde_json::json!(first["x"].as_f64().unwrap() + 0.01);
    let b = tmp.path().join("b.jsonl");
    std::fs::write(&b, format!("{first}\n{}\n", located.lines().nth(1).unwrap())).unwrap();
    let report = ok(&[
        "eval",
        s(&dir.join("truth.jsonl")),
        "--located",
        &format!("as-is={}", s(&a)),
        "--located",
        &format!("shifted={}", s(&b)),
        "-o",
        s(&tmp.path().join("e2")),
    ]);
    assert!(report.contains("| as-is | 2 / 12 (16.7 %)"), "{report}");
    let shifted = report.lines().find(|l| l.starts_with("| shifted")).unwrap();
    assert!(
        shifted.contains("| 10.0") || shifted.contains("| 9.9"),
        "the max is the 1 cm shift: {shifted}"
    );
    // A results file of another scenario is refused, naming the image.
    let other = tmp.path().join("other.jsonl");
    std::fs::write(&other, "{\"image\":\"x/g.png\",\"ok\":false,\"error\":\"e\"}\n").unwrap();
    let e = fails(&["eval", s(&dir), "--located", s(&other), "-o", s(&tmp.path().join("e3"))]);
    assert!(e.contains("x/g.png"), "{e}");
}

#[test]
fn demo_runs_the_seeds_experiment_and_keeps_its_order() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let table = ok(&["demo", "--headings", "1", "-o", s(&out)]);
    let mean = |label: &str| -> f64 {
        let row = table
            .lines()
            .find(|l| l.starts_with(&format!("| {label:<14} |")))
            .unwrap_or_else(|| panic!("no row {label}: {table}"));
        let ours = row.split('|').nth(3).unwrap();
        ours.split('/').next().unwrap().trim().parse().unwrap()
    };
    let (u, r, d, j) = (
        mean("uncalibrated"),
        mean("rotation"),
        mean("dispersion"),
        mean("joint"),
    );
    assert!(u > r && r > d && d > j, "the seed's order: {table}");
    assert!(j < 0.4, "{table}");
    // The survey drive keeps what the joint fit's lamp corrections gave.
    assert!(mean("+ survey drive") < 0.5 * j, "{table}");
    assert!(
        table.contains("1.54 / 2.140 / 2.64") && table.contains("0.82 / 1.417 / 1.93"),
        "{table}"
    );
    for f in [
        "report.md",
        "error-cdf.png",
        "error-histogram.png",
        "positions.png",
        "calibrated/error-cdf.png",
        "camera.yaml",
        "rotation.yaml",
        "dispersion.yaml",
        "joint.yaml",
        "map.toml",
        "map-surveyed.toml",
        "map-drive.toml",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    CameraInfo::load(out.join("joint.yaml")).unwrap();
}
