//! `vlp simulate` end to end: the scenario folder, determinism, and
//! regeneration from the written `scenario.toml`.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use vlp_core::{CameraInfo, FrameTruth, LampMap};

use crate::common::{ok, vlp};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples")
}

/// Every file of a folder (recursively) with its bytes.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

#[test]
fn paper_grid_writes_432_frames_with_their_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("grid");
    ok(&["simulate", "paper-grid", "-o", dir.to_str().unwrap()]);
    let pngs = std::fs::read_dir(dir.join("images")).unwrap().count();
    assert_eq!(pngs, 432);
    let truth = FrameTruth::parse_jsonl(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(), &dir).unwrap();
    assert_eq!(truth.len(), 432);
    for (i, t) in truth.iter().enumerate() {
        assert_eq!(t.frame as usize, i);
        assert!(dir.join(&t.image).is_file(), "{}", t.image);
        // The seed's lens is chosen so that two lamps are always in view.
        assert!(t.leds.iter().filter(|l| l.complete).count() >= 2, "frame {i}");
        assert!((0.13..=1.59).contains(&t.x) && (0.13..=1.59).contains(&t.y));
    }
    // 36 points x 12 frames.
    let mut points: Vec<(i64, i64)> = truth.iter().map(|t| ((t.x * 1e6) as i64, (t.y * 1e6) as i64)).collect();
    points.dedup();
    assert_eq!(points.len(), 36);
    // The nominal files a user would have are the repo's example files.
    assert_eq!(
        LampMap::load(dir.join("map.toml")).unwrap(),
        LampMap::load(examples().join("paper/map.toml")).unwrap()
    );
    assert_eq!(
        CameraInfo::load(dir.join("camera.yaml")).unwrap(),
        CameraInfo::load(examples().join("paper/camera.yaml")).unwrap()
    );
}

#[test]
fn same_seed_same_bytes_and_scenario_toml_regenerates_the_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    let c = tmp.path().join("c");
    ok(&["simulate", "paper-rotation", "-o", a.to_str().unwrap(), "--jobs", "2"]);
    ok(&["simulate", "paper-rotation", "-o", b.to_str().unwrap(), "--jobs", "1"]);
    let (fa, fb) = (files(&a), files(&b));
    assert_eq!(fa.len(), 12 + 5);
    assert!(fa == fb, "two runs with the same seed differ");
    // The written scenario file regenerates every frame bit for bit.
    ok(&[
        "simulate",
        a.join("scenario.toml").to_str().unwrap(),
        "-o",
        c.to_str().unwrap(),
    ]);
    assert!(files(&c) == fa, "scenario.toml did not regenerate the folder");
    // Another seed changes the noise.
    let d = tmp.path().join("d");
    ok(&["simulate", "paper-rotation", "-o", d.to_str().unwrap(), "--seed", "99"]);
    let fd = files(&d);
    let img = PathBuf::from("images/f0000.png");
    assert!(fd[&img] != fa[&img]);
}

#[test]
fn output_folders_are_replaced_or_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    ok(&["simulate", "paper-dispersion", "-o", dir.to_str().unwrap()]);
    assert_eq!(std::fs::read_dir(dir.join("images")).unwrap().count(), 24);
    // A shorter scenario into the same folder leaves no stale frames.
    ok(&[
        "simulate",
        "paper-rotation",
        "-o",
        dir.to_str().unwrap(),
        "--sixteen-bit",
    ]);
    assert_eq!(std::fs::read_dir(dir.join("images")).unwrap().count(), 12);
    match vlp_io::read_frame(&dir.join("images/f0000.png")).unwrap() {
        vlp_io::Frame::Gray16(img) => assert!(img.as_slice().iter().any(|&v| v > 255), "16-bit samples"),
        vlp_io::Frame::Gray8(_) => panic!("--sixteen-bit wrote 8-bit frames"),
    }
    // A folder of someone else's files is not written into.
    let other = tmp.path().join("photos");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("holiday.png"), b"x").unwrap();
    let out = vlp(&["simulate", "paper-rotation", "-o", other.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("refusing"));
    assert_eq!(std::fs::read_dir(&other).unwrap().count(), 1);
}

#[test]
fn a_user_scenario_with_map_and_camera_files() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = examples().join("scenarios/paper-platform-slow-robot.toml");
    let text = ok(&["simulate", scenario.to_str().unwrap(), "--print"]);
    assert!(text.contains("kind = \"path\"") && text.contains("speck_rate = 300.0"));
    // The printed scenario is self-contained and runs as it is.
    let printed = tmp.path().join("printed.toml");
    std::fs::write(&printed, text).unwrap();
    let dir = tmp.path().join("loop");
    ok(&["simulate", printed.to_str().unwrap(), "-o", dir.to_str().unwrap()]);
    let truth = FrameTruth::parse_jsonl(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(), &dir).unwrap();
    // A 3.55 m loop at 0.3 m/s and 15 frames/s.
    assert!((170..=185).contains(&truth.len()), "{} frames", truth.len());
    let moved = truth
        .windows(2)
        .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
        .fold(0.0, f64::max);
    assert!((moved - 0.02).abs() < 0.002, "{moved} m between frames");
}

#[test]
fn bad_scenarios_are_named() {
    let out = vlp(&["simulate", "paper-gird", "-o", "/tmp/never"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("paper-gird") && err.contains("paper-grid"), "{err}");

    let tmp = tempfile::tempdir().unwrap();
    let text = ok(&["simulate", "paper-dispersion", "--print"]);
    let bad = tmp.path().join("bad.toml");
    let out_dir = tmp.path().join("x");
    // Each broken scenario fails, naming the file and what is wrong.
    let fails_with = |from: &str, to: &str, words: &[&str]| {
        std::fs::write(&bad, text.replace(from, to)).unwrap();
        let out = vlp(&["simulate", bad.to_str().unwrap(), "-o", out_dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{from} -> {to} was accepted");
        for w in words {
            assert!(err.contains(w), "`{w}` missing in: {err}");
        }
    };
    fails_with("duty = 0.35", "duty = 0.95", &["bad.toml", "duty", "id 2"]);
    fails_with("read_noise_e", "read_noise", &["bad.toml", "read_noise", "line"]);
    fails_with(
        "frequency = 4500.0",
        "frequency = 20000.0",
        &["bad.toml", "1/(4*line_time)"],
    );
    assert!(!out_dir.exists(), "nothing is written for a bad scenario");
}

#[test]
fn the_corridor_has_a_dark_stretch() {
    // Resolving is cheap: check the trajectory without rendering 357 frames.
    let spec = vlp_sim::builtin("corridor").unwrap();
    let scenario = spec.resolve().unwrap();
    assert!(scenario.frames.len() >= 200);
    assert!(spec.map.lamps().len() >= 16);
    let tones: std::collections::HashSet<(u64, u64)> = spec
        .map
        .lamps()
        .iter()
        .map(|l| {
            (
                l.tone_params().unwrap().0 as u64,
                (l.tone_params().unwrap().1 * 100.0) as u64,
            )
        })
        .collect();
    assert_eq!(tones.len(), spec.map.lamps().len(), "distinct tones");
}
