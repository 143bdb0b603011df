//! The camera file: ROS camera_info YAML plus `line_time` and
//! `exposure_time`; each rule rejected with an error naming the file and
//! the field; what we write we read back.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use vlp_core::{CameraInfo, FormatError};

const GOOD: &str = "\
image_width: 2048
image_height: 1536
camera_name: ub300
camera_matrix:
  rows: 3
  cols: 3
  data: [1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.08, 0.012, 0, 0, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [1100, 0, 1023.5, 0, 0, 1100, 767.5, 0, 0, 0, 1, 0]
line_time: 1.85e-05
exposure_time: 2.0e-05
";

fn parse(text: &str) -> Result<CameraInfo, FormatError> {
    CameraInfo::from_yaml_str(text, "robot/camera.yaml")
}

#[track_caller]
fn rejects(text: &str, field: &str, words: &[&str]) {
    let err = parse(text).expect_err("must be rejected");
    let msg = err.to_string();
    assert!(msg.contains("robot/camera.yaml"), "no file in: {msg}");
    assert_eq!(err.field_name(), Some(field), "wrong field in: {msg}");
    for w in words {
        assert!(msg.contains(w), "`{w}` missing in: {msg}");
    }
}

fn without_line(prefix: &str) -> String {
    GOOD.lines()
        .filter(|l| !l.starts_with(prefix))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// Drops a whole block (`key:` and its indented lines).
fn without_block(key: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for l in GOOD.lines() {
        if l.starts_with(key) {
            skipping = true;
            continue;
        }
        if skipping && l.starts_with("  ") {
            continue;
        }
        skipping = false;
        out.push_str(l);
        out.push('\n');
    }
    out
}

#[test]
fn a_good_file_parses() {
    let cam = parse(GOOD).unwrap();
    assert_eq!((cam.width, cam.height), (2048, 1536));
    assert_eq!((cam.fx(), cam.cx(), cam.cy()), (1100.0, 1023.5, 767.5));
    assert_eq!(cam.line_time_s, 1.85e-5);
    assert!((cam.max_tone_frequency_hz() - 13513.5).abs() < 0.1);
    assert!(cam.mount_rotation.is_none());
}

#[test]
fn empty_and_garbled_files() {
    let err = parse("").unwrap_err();
    assert!(matches!(err, FormatError::Syntax { .. }) && err.to_string().contains("empty"));
    let err = parse("image_width: [1, 2\n").unwrap_err();
    assert!(err.to_string().contains("robot/camera.yaml"));
    let err = parse("image_width: wide\n").unwrap_err();
    assert!(err.to_string().contains("robot/camera.yaml"), "{err}");
}

#[test]
fn unknown_keys_are_typos() {
    let err = parse(&GOOD.replace("line_time:", "line_tim:")).unwrap_err();
    assert!(err.to_string().contains("line_tim"), "{err}");
}

#[test]
fn missing_fields() {
    for key in [
        "image_width",
        "image_height",
        "distortion_model",
        "line_time",
        "exposure_time",
    ] {
        rejects(&without_line(&format!("{key}:")), key, &["missing"]);
    }
    for key in [
        "camera_matrix",
        "distortion_coefficients",
        "rectification_matrix",
        "projection_matrix",
    ] {
        rejects(&without_block(&format!("{key}:")), key, &["missing"]);
    }
}

#[test]
fn sizes() {
    rejects(
        &GOOD.replace("image_width: 2048", "image_width: 0"),
        "image_width",
        &["1..=65535"],
    );
    rejects(
        &GOOD.replace("image_height: 1536", "image_height: -5"),
        "image_height",
        &["-5"],
    );
}

#[test]
fn matrices() {
    rejects(
        &GOOD.replacen(
            "data: [1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]",
            "data: [1100, 0, 1023.5, 0, 1100, 767.5, 0, 0]",
            1,
        ),
        "camera_matrix.data",
        &["9 values", "found 8"],
    );
    rejects(
        &GOOD.replacen(
            "  rows: 3\n  cols: 3\n  data: [1100",
            "  rows: 3\n  cols: 4\n  data: [1100",
            1,
        ),
        "camera_matrix.rows",
        &["3 x 3"],
    );
    rejects(
        &GOOD.replacen(
            "[1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]",
            "[-1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]",
            1,
        ),
        "camera_matrix.data",
        &["> 0"],
    );
    rejects(
        &GOOD.replacen(
            "[1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]",
            "[1100, 0, 1023.5, 0, 1100, 767.5, 0, 1, 1]",
            1,
        ),
        "camera_matrix.data",
        &["form"],
    );
    rejects(
        &GOOD.replacen(
            "[1100, 0, 1023.5, 0, 1100, 767.5, 0, 0, 1]",
            "[1100, 0, 9000, 0, 1100, 767.5, 0, 0, 1]",
            1,
        ),
        "camera_matrix.data",
        &["principal point"],
    );
    rejects(
        &GOOD.replace("[1, 0, 0, 0, 1, 0, 0, 0, 1]", "[1, 0, 0, 0, 1, 0, 0, 0]"),
        "rectification_matrix.data",
        &["found 8"],
    );
    rejects(
        &GOOD.replace("767.5, 0, 0, 0, 1, 0]", "767.5, 0, 0, 0, 1]"),
        "projection_matrix.data",
        &["12 values"],
    );
}

#[test]
fn distortion() {
    rejects(
        &GOOD.replace("plumb_bob", "equidistant"),
        "distortion_model",
        &["equidistant", "plumb_bob"],
    );
    rejects(
        &GOOD.replace(
            "  cols: 5\n  data: [-0.08, 0.012, 0, 0, 0]",
            "  cols: 4\n  data: [-0.08, 0.012, 0, 0]",
        ),
        "distortion_coefficients.rows",
        &["1 x 5"],
    );
    rejects(
        &GOOD.replace("data: [-0.08, 0.012, 0, 0, 0]", "data: [-0.08, 0.012, 0, 0]"),
        "distortion_coefficients.data",
        &["found 4"],
    );
    // Not a number: refused where it stands, on the first line.
    for (bad, words) in [
        (".nan", &["line 12", "non-finite"][..]),
        ("\"1100\"", &["line 12", "a number (not quoted)"][..]),
    ] {
        let err = parse(&GOOD.replace(
            "data: [-0.08, 0.012, 0, 0, 0]",
            &format!("data: [-0.08, {bad}, 0, 0, 0]"),
        ))
        .expect_err("must be rejected")
        .to_string();
        let first = err.lines().next().unwrap();
        assert!(first.starts_with("robot/camera.yaml"), "{err}");
        for w in words {
            assert!(first.contains(w), "`{w}` missing in the first line of: {err}");
        }
    }
    rejects(
        &GOOD.replace("data: [-0.08, 0.012, 0, 0, 0]", "data: [-0.08, 4e-320, 0, 0, 0]"),
        "distortion_coefficients.data",
        &["subnormal"],
    );
    let err = parse(&GOOD.replace("image_width: 2048", "image_width: \"2048\""))
        .expect_err("must be rejected")
        .to_string();
    assert!(
        err.lines().next().unwrap().contains("a whole number (not quoted)"),
        "{err}"
    );
}

#[test]
fn times() {
    rejects(
        &GOOD.replace("line_time: 1.85e-05", "line_time: 0"),
        "line_time",
        &["out of range"],
    );
    rejects(
        &GOOD.replace("line_time: 1.85e-05", "line_time: -1.0e-5"),
        "line_time",
        &["out of range"],
    );
    rejects(
        &GOOD.replace("line_time: 1.85e-05", "line_time: 0.01"),
        "line_time",
        &["1e-3"],
    );
    rejects(
        &GOOD.replace("exposure_time: 2.0e-05", "exposure_time: 0.0"),
        "exposure_time",
        &["out of range"],
    );
}

#[test]
fn mount_rotation() {
    let ok = parse(&format!("{GOOD}mount_rotation: [0.004, -0.003, 0.0]\n")).unwrap();
    assert_eq!(ok.mount_rotation, Some([0.004, -0.003, 0.0]));
    rejects(
        &format!("{GOOD}mount_rotation: [0.004, -0.003]\n"),
        "mount_rotation",
        &["3 values"],
    );
    rejects(
        &format!("{GOOD}mount_rotation: [0.4, 0.0, 0.0]\n"),
        "mount_rotation",
        &["rad"],
    );
}

#[test]
fn files_are_named_when_they_cannot_be_read() {
    let err = CameraInfo::load("/nonexistent/camera.yaml").unwrap_err();
    assert!(err.to_string().contains("/nonexistent/camera.yaml"));
}

proptest! {
    #[test]
    fn cameras_round_trip_exactly(
        w in 1u32..5000, h in 1u32..5000,
        f in prop::array::uniform2(10.0f64..10000.0),
        pp in prop::array::uniform2(0.0f64..1.0),
        d in prop::array::uniform5(-1.0f64..1.0),
        lt in 1e-7f64..1e-3, et in 1e-7f64..1.0,
        name in "[ -~]{0,16}",
        mount in prop::option::of(prop::array::uniform3(-0.2f64..0.2)),
    ) {
        let mut cam = CameraInfo::new(name, w, h, f[0], f[1], pp[0] * f64::from(w), pp[1] * f64::from(h), d, lt, et).unwrap();
        cam.mount_rotation = mount;
        let text = cam.to_yaml_string();
        let back = CameraInfo::from_yaml_str(&text, "rt.yaml").unwrap();
        prop_assert_eq!(&back, &cam);
        prop_assert_eq!(back.to_yaml_string(), text);
    }
}

#[test]
fn frames_stored_turned_say_by_how_much() {
    assert_eq!(parse(GOOD).unwrap().stored_rotation_deg, 0);
    let portrait = parse(&format!("{GOOD}stored_rotation: 90\n")).unwrap();
    assert_eq!((portrait.stored_rotation_deg, portrait.stored_quarter_turns()), (90, 1));
    // Written back as read; a camera not turned writes no line.
    let again = parse(&portrait.to_yaml_string()).unwrap();
    assert_eq!(again, portrait);
    assert!(!parse(GOOD).unwrap().to_yaml_string().contains("stored_rotation"));
    for bad in ["45", "-90", "360"] {
        rejects(
            &format!("{GOOD}stored_rotation: {bad}\n"),
            "stored_rotation",
            &["0, 90, 180 or 270"],
        );
    }
}
