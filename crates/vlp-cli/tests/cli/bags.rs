//! ROS 2 bags against third-party peers: a bag written by the pure-Python
//! `rosbags` package is read by `vlp track --bag` and `vlp locate --bag`
//! with the poses of the same frames as PNG files, and the MCAP `vlp track
//! --mcap` writes is decoded, every message, by Python `mcap-ros2-support`.
//!
//! The peers need a Python with `rosbags`, `mcap-ros2-support`, `numpy`
//! and `pillow`, named by `VLP_PYTHON` (`.ci/run` makes one and sets
//! `VLP_REQUIRE_PEERS`, under which a missing peer fails the test).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{drive_scenario, python_peer, s, vlp};
use serde_json::Value;

fn peer(python: &Path, script: &str, args: &[&str]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers").join(script);
    let out = Command::new(python)
        .arg(path)
        .args(args)
        .output()
        .expect("run the Python peer");
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn lines(args: &[&str]) -> Vec<Value> {
    let out = vlp(args);
    assert!(
        out.status.success(),
        "vlp {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The seed's platform with the robot driving 0.6 m at 0.3 m/s (30 frames
/// at 15 frames/s, sensor noise), its frames, and a bag of them written by
/// `rosbags` with stamps from 100 s; the frames' times in a file.
struct Run {
    _tmp: tempfile::TempDir,
    dir: PathBuf,
    frames: Vec<PathBuf>,
    bag: PathBuf,
    times: PathBuf,
}

const TOPIC: &str = "/camera/image_raw";

fn simulated_run(python: &Path) -> Run {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = drive_scenario(tmp.path(), 5);
    let dir = tmp.path().join("drive");
    let out = vlp(&["simulate", s(&scenario), "-o", s(&dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir.join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    frames.sort();
    assert!(frames.len() >= 20, "{} frames", frames.len());
    let times = tmp.path().join("times.txt");
    let text: String = (0..frames.len())
        .map(|i| format!("{}\n", 100.0 + i as f64 / 15.0))
        .collect();
    std::fs::write(&times, text).unwrap();
    let bag = tmp.path().join("bag");
    let mut args = vec![s(&bag), TOPIC, "100", "15"];
    args.extend(frames.iter().map(|p| s(p)));
    peer(python, "write_bag.py", &args);
    Run {
        _tmp: tmp,
        dir,
        frames,
        bag,
        times,
    }
}

fn f(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("no {key} in {v}"))
}

fn ids(v: &Value) -> Vec<u64> {
    v["leds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["id"].as_u64().unwrap())
        .collect()
}

#[test]
fn a_rosbags_bag_gives_the_poses_of_its_frames_as_png_files() {
    let Some(py) = python_peer("rosbags and mcap-ros2-support") else {
        return;
    };
    let run = simulated_run(&py);
    let (map, cam) = (run.dir.join("map.toml"), run.dir.join("camera.yaml"));
    let common = ["--map", s(&map), "--camera", s(&cam)];
    // vlp track: the folder of PNGs with their times, and the bag (a rosbag2
    // folder, as `rosbags` and `ros2 bag record` make it).
    let mut args = vec!["track"];
    args.extend(common);
    args.extend(["--times", s(&run.times), s(&run.dir)]);
    let from_files = lines(&args);
    let mut args = vec!["track"];
    args.extend(common);
    args.extend(["--bag", s(&run.bag), "--topic", TOPIC]);
    let from_bag = lines(&args);
    assert_eq!(from_files.len(), run.frames.len());
    assert_eq!(from_bag.len(), from_files.len());
    let mut located = 0;
    for (i, (a, b)) in from_files.iter().zip(&from_bag).enumerate() {
        assert_eq!(a["ok"], b["ok"], "frame {i}: {a}\n{b}");
        assert_eq!(b["image"], format!("{}:{TOPIC}#{i}", s(&run.bag)), "{b}");
        assert!((f(a, "t") - f(b, "t")).abs() < 1e-6, "frame {i}: {a}\n{b}");
        if a["ok"] == true {
            located += 1;
            for key in ["x", "y", "yaw"] {
                assert!((f(a, key) - f(b, key)).abs() < 1e-9, "frame {i} {key}: {a}\n{b}");
            }
            assert_eq!(a["source"], b["source"], "frame {i}");
            assert_eq!(ids(a), ids(b), "frame {i}");
        }
    }
    assert!(
        located * 10 >= 9 * from_files.len(),
        "{located} of {} located",
        from_files.len()
    );
    // vlp locate, frame by frame, the same.
    let mut args = vec!["locate"];
    args.extend(common);
    args.extend(run.frames.iter().map(|p| s(p)));
    let files = lines(&args);
    let mut args = vec!["locate"];
    args.extend(common);
    args.extend(["--bag", s(&run.bag), "--topic", TOPIC]);
    let bag = lines(&args);
    assert_eq!(files.len(), bag.len());
    for (i, (a, b)) in files.iter().zip(&bag).enumerate() {
        assert_eq!(a["ok"], b["ok"], "frame {i}: {a}\n{b}");
        assert!((f(b, "t") - (100.0 + i as f64 / 15.0)).abs() < 1e-6, "{b}");
        if a["ok"] == true {
            assert!(
                (f(a, "x") - f(b, "x")).abs() < 1e-12 && (f(a, "y") - f(b, "y")).abs() < 1e-12,
                "{a}\n{b}"
            );
        }
    }
    // A topic the bag does not have: an error that lists the ones it has.
    let out = vlp(&[
        "track",
        "--map",
        s(&map),
        "--camera",
        s(&cam),
        "--bag",
        s(&run.bag),
        "--topic",
        "/cam",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/cam") && err.contains("/camera/image_raw (sensor_msgs/msg/Image)"),
        "{err}"
    );
}

#[test]
fn the_results_mcap_decodes_with_mcap_ros2_support() {
    let Some(py) = python_peer("rosbags and mcap-ros2-support") else {
        return;
    };
    let run = simulated_run(&py);
    let (map, cam) = (run.dir.join("map.toml"), run.dir.join("camera.yaml"));
    let results = run.dir.join("results.mcap");
    let track = lines(&[
        "track",
        "--map",
        s(&map),
        "--camera",
        s(&cam),
        "--bag",
        s(&run.bag),
        "--topic",
        TOPIC,
        "--mcap",
        s(&results),
    ]);
    let decoded: Value = serde_json::from_str(&peer(&py, "read_results.py", &[s(&results)])).unwrap();
    let ok: Vec<&Value> = track.iter().filter(|l| l["ok"] == true).collect();
    let count = |topic: &str| decoded["counts"][topic].as_u64().unwrap_or(0) as usize;
    assert_eq!(count("/vlp/pose"), ok.len(), "{decoded}");
    assert_eq!(count("/tf"), ok.len(), "{decoded}");
    // The map's lamps once, then each frame's recognised lamps.
    assert_eq!(count("/vlp/markers"), ok.len() + 1, "{decoded}");
    assert!(count("/vlp/path") >= 2, "{decoded}");
    let poses = decoded["poses"].as_array().unwrap();
    for (line, pose) in ok.iter().zip(poses) {
        assert_eq!(pose["frame"], "map");
        assert!((f(line, "t") - f(pose, "t")).abs() < 1e-6, "{line}\n{pose}");
        for key in ["x", "y"] {
            assert!((f(line, key) - f(pose, key)).abs() < 1e-12, "{line}\n{pose}");
        }
        assert!(
            vlp_core::normalize_angle(f(line, "yaw") - f(pose, "yaw")).abs() < 1e-9,
            "{line}\n{pose}"
        );
        assert!((f(pose, "z") - 0.25).abs() < 0.02, "{pose}");
        let cov: Vec<f64> = pose["covariance"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(cov[0], line["covariance"][0][0].as_f64().unwrap());
        assert_eq!(cov[35], line["covariance"][2][2].as_f64().unwrap());
        assert!((0..6).all(|i| cov[7 * i] > 0.0), "a zero variance: {cov:?}");
    }
}
