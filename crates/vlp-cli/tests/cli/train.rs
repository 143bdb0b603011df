//! `vlp train`, `vlp locate --model`, `vlp eval --model` and `vlp track` end to end.
use vlp_core::LampMap;

use crate::common::{drive_scenario, fails, ok, s, vlp};

#[test]
fn a_trained_model_locates_is_scored_and_is_refused_for_another_map() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("disp");
    ok(&["simulate", "paper-dispersion", "-o", s(&dir)]);
    let (map, cam) = (dir.join("map.toml"), dir.join("camera.yaml"));
    let model = tmp.path().join("m.json");
    let out = ok(&[
        "train",
        "--map",
        s(&map),
        "--camera",
        s(&cam),
        "--height",
        "0.25",
        "--samples",
        "30",
        "-o",
        s(&model),
    ]);
    assert!(out.contains("held out:"), "{out}");

    // Located with the model, every frame, from the lamps it names.
    let images: Vec<String> = std::fs::read_dir(dir.join("images"))
        .unwrap()
        .map(|e| e.unwrap().path().to_string_lossy().into_owned())
        .collect();
    let mut args = vec!["locate", "--map", s(&map), "--camera", s(&cam), "--model", s(&model)];
    args.extend(images.iter().map(String::as_str));
    let lines = ok(&args);
    let located = lines
        .lines()
        .filter(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["ok"] == true)
        .count();
    assert_eq!(located, images.len(), "{lines}");

    // Both recognisers scored, a confusion matrix each.
    let report = tmp.path().join("eval");
    let md = ok(&["eval", s(&dir), "--model", s(&model), "-o", s(&report)]);
    assert!(md.contains("| proximity |") && md.contains("| trained |"), "{md}");
    for f in ["confusion-proximity.png", "confusion-trained.png"] {
        assert!(std::fs::metadata(report.join(f)).unwrap().len() > 1000, "{f}");
    }

    // A map whose lamp moved is another map: the model is refused, by name.
    let mut lamps = LampMap::load(&map).unwrap().lamps().to_vec();
    lamps[0].position[1] += 0.3;
    let moved = tmp.path().join("moved.toml");
    LampMap::new(lamps).unwrap().save(&moved).unwrap();
    let err = fails(&[
        "locate",
        "--map",
        s(&moved),
        "--camera",
        s(&cam),
        "--model",
        s(&model),
        &images[0],
    ]);
    assert!(err.contains("m.json") && err.contains("another lamp map"), "{err}");

    // A labelled recording alone is enough to learn from; nothing is not.
    let from_recording = tmp.path().join("r.json");
    let train = |rest: &[&str]| {
        let mut args = vec!["train", "--map", s(&map), "--camera", s(&cam), "-o", s(&from_recording)];
        args.extend_from_slice(rest);
        vlp(&args)
    };
    let out = train(&["--samples", "0", "--recording", s(&dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("held out:"));
    for (rest, message) in [
        (&["--samples", "0"][..], "nothing to learn from"),
        (&["--height", "x"][..], "--height x"),
    ] {
        let out = train(rest);
        assert!(!out.status.success(), "{rest:?} should have failed");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(message), "{err}");
    }
}

#[test]
fn track_writes_one_line_per_frame_with_time_source_and_covariance() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("disp");
    ok(&["simulate", "paper-dispersion", "-o", s(&dir)]);
    let (map, cam) = (dir.join("map.toml"), dir.join("camera.yaml"));
    // Random headings at one spot: frames 2 s apart, so that the turns
    // between them are ones a robot can make.
    let out = ok(&["track", "--map", s(&map), "--camera", s(&cam), "--fps", "0.5", s(&dir)]);
    let lines: Vec<serde_json::Value> = out.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 24);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["ok"], true, "{l}");
        assert!((l["t"].as_f64().unwrap() - i as f64 * 2.0).abs() < 1e-9);
        assert_eq!(l["source"], "measured");
        let cov = l["covariance"].as_array().unwrap();
        assert_eq!(cov.len(), 3);
        assert!(
            cov.iter()
                .flat_map(|r| r.as_array().unwrap())
                .any(|v| v.as_f64().unwrap() != 0.0)
        );
    }
    // Times from a file: a bad line is named; a count that does not match is refused.
    let times = tmp.path().join("times.txt");
    for (text, message) in [
        (Some("0.0\n0.1\nabc\n"), "times.txt: line 3"),
        (Some("0.0\n0.1\n"), "2 timestamps for 24 frames"),
        (None, "--times TIMES.txt or --fps N"),
    ] {
        let mut args = vec!["track", "--map", s(&map), "--camera", s(&cam), s(&dir)];
        if let Some(text) = text {
            std::fs::write(&times, text).unwrap();
            args.extend(["--times", s(&times)]);
        }
        let err = fails(&args);
        assert!(err.contains(message), "{err}");
    }
    // A camera that is not one is named (with or without the v4l2
    // feature, each says why); camera flags need a camera.
    let err = fails(&["track", "--map", s(&map), "--camera", s(&cam), "--device", "/dev/null"]);
    assert!(err.contains("/dev/null"), "{err}");
    for flags in [&["--max-frames", "3"], &["--exposure-us", "100"]] {
        let mut args = vec!["track", "--map", s(&map), "--camera", s(&cam), "--fps", "1", s(&dir)];
        args.extend(flags);
        let err = fails(&args);
        assert!(err.contains(flags[0]) && err.contains("--device"), "{err}");
    }
}

#[test]
fn track_follows_the_lamps_windows_of_a_moving_robot_and_matches_whole_frame_search() {
    let tmp = tempfile::tempdir().unwrap();
    // The seed's platform, the robot driving 0.6 m at 0.3 m/s (30 frames).
    let scenario = drive_scenario(tmp.path(), 3);
    let dir = tmp.path().join("drive");
    ok(&["simulate", s(&scenario), "-o", s(&dir), "--ideal"]);
    let (map, cam) = (dir.join("map.toml"), dir.join("camera.yaml"));
    let run = |extra: &[&str]| {
        let mut args = vec!["track", "--map", s(&map), "--camera", s(&cam), "--fps", "15"];
        args.extend_from_slice(extra);
        args.push(s(&dir));
        let out = vlp(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let lines: Vec<serde_json::Value> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        (lines, String::from_utf8(out.stderr).unwrap())
    };
    let (tracked, log) = run(&[]);
    let (whole, _) = run(&["--no-roi-tracking"]);
    // Most frames come from the tracked windows (the log says how many).
    let n: usize = log
        .split(';')
        .find_map(|part| part.trim().strip_suffix(" from tracked windows"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no tracked count in {log}"));
    assert!(n * 2 > tracked.len(), "{log}");
    // Every frame located both ways, with the same lamps and the same pose
    // to a fraction of a millimetre.
    assert_eq!(tracked.len(), whole.len());
    for (a, b) in tracked.iter().zip(&whole) {
        assert_eq!(a["ok"], true, "{a}");
        assert_eq!(b["ok"], true, "{b}");
        let ids = |l: &serde_json::Value| {
            let mut v: Vec<u64> = l["leds"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d["id"].as_u64().unwrap())
                .collect();
            v.sort_unstable();
            v
        };
        assert_eq!(ids(a), ids(b), "{a}\n{b}");
        let d = (a["x"].as_f64().unwrap() - b["x"].as_f64().unwrap())
            .hypot(a["y"].as_f64().unwrap() - b["y"].as_f64().unwrap());
        assert!(d < 5e-4, "tracked and whole-frame poses {d} m apart: {a}\n{b}");
    }
}
