//! `vlp ros locator` against a ROS 2 peer nobody here wrote: Python
//! `eclipse-zenoh` publishing `sensor_msgs/Image` frames of a simulated
//! drive in `rmw_zenoh`'s key format, and decoding the `/vlp/pose`
//! messages it gets back, which must match the simulator's truth.
//!
//! Everything runs inside a private network namespace with only loopback
//! (`unshare -n`, then `ip link set lo up`): explicit `tcp/127.0.0.1`
//! endpoints, multicast scouting and gossip off, bounded in time. Needs the
//! `ros2` feature, root (or user namespaces) for `unshare`, and a Python
//! with `eclipse-zenoh`, `rosbags`, `numpy` and `pillow` in `VLP_PYTHON`
//! (`.ci/run` provides both).

#![cfg(feature = "ros2")]

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common::{drive_scenario, json_lines, python_peer, s, vlp};
use serde_json::Value;

/// One JSON value per line (truth files, the peer's output).
/// Single-quoted for `sh`.
fn q(text: &str) -> String {
    format!("'{}'", text.replace('\'', "'\\''"))
}

/// A simulated drive with the ideal camera in `tmp/drive`: its folder,
/// truth and frames (in order).
fn ideal_drive(tmp: &Path, seed: u64) -> (PathBuf, Vec<Value>, Vec<PathBuf>) {
    let scenario = drive_scenario(tmp, seed);
    let dir = tmp.join("drive");
    let out = vlp(&["simulate", s(&scenario), "-o", s(&dir), "--ideal"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth = json_lines(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap());
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir.join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    frames.sort();
    (dir, truth, frames)
}

/// In a private network namespace: `vlp` with `locator_args` in the
/// background (connecting to the peer on `port`, its log in
/// `tmp/locator.log`), and the Python peer sending `frames` from stamp 100
/// at 15 frames/s after `peer_flags`, for at most `timeout_s`. The peer's
/// JSON lines, the index of its "full round" line, and the locator's log.
fn locator_with_peer(
    tmp: &Path,
    py: &Path,
    locator_args: &str,
    peer_flags: &str,
    port: u16,
    frames: &[PathBuf],
    timeout_s: u32,
) -> (Vec<Value>, usize, String) {
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/zenoh_peer.py");
    let python = format!(
        "{} {} {peer_flags} {port} 100 15 {}",
        q(s(py)),
        q(s(&peer)),
        frames.iter().map(|p| q(s(p))).collect::<Vec<_>>().join(" ")
    );
    run_with_peer(
        tmp,
        &format!("{locator_args} --connect tcp/127.0.0.1:{port}"),
        &python,
        timeout_s,
    )
}

/// In a private network namespace with only loopback: `vlp` with
/// `locator_args` in the background (its log in `tmp/locator.log`), and
/// the `peer` command for at most `timeout_s`. The peer's JSON lines, the
/// index of its "full round" line, and the locator's log.
fn run_with_peer(tmp: &Path, locator_args: &str, peer: &str, timeout_s: u32) -> (Vec<Value>, usize, String) {
    let log_file = tmp.join("locator.log");
    let script = format!(
        "ip link set lo up && {} {locator_args} > {} 2>&1 & locator=$!; \
         timeout {timeout_s} {peer}; status=$?; kill $locator 2>/dev/null; wait; exit $status",
        q(env!("CARGO_BIN_EXE_vlp")),
        q(s(&log_file)),
    );
    let out = Command::new("unshare")
        .args(["-n", "sh", "-c", &script])
        .output()
        .expect("run unshare");
    let log = std::fs::read_to_string(&log_file).unwrap_or_default();
    assert!(
        out.status.success(),
        "peer: {}\nlocator: {log}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines = json_lines(&String::from_utf8(out.stdout).unwrap());
    let full = lines
        .iter()
        .position(|l| l.get("round").is_some())
        .unwrap_or_else(|| panic!("the peer never got a pose: {lines:?}\nlocator: {log}"));
    (lines, full, log)
}

/// The poses of the peer's full round (from stamp `start`, 15 frames/s):
/// (nearly) every frame answered, each pose within 2 cm of the truth of
/// its frame (the ideal camera locates to about a millimetre), in `map`,
/// with real variances. The poses and the worst error.
fn full_round<'a>(lines: &'a [Value], full: usize, truth: &[Value], log: &str) -> (Vec<&'a Value>, f64) {
    let start = lines[full]["start"].as_f64().unwrap();
    // A pose of an earlier round's frame may come after the round began
    // (a loaded machine): it is not this round's.
    let poses: Vec<&Value> = lines[full + 1..]
        .iter()
        .filter(|l| l.get("t").and_then(Value::as_f64).is_some_and(|t| t >= start - 1e-6))
        .collect();
    assert!(
        poses.len() * 10 >= truth.len() * 8,
        "{} poses for {} frames\nlocator: {log}",
        poses.len(),
        truth.len()
    );
    let mut worst: f64 = 0.0;
    for p in &poses {
        let i = ((p["t"].as_f64().unwrap() - start) * 15.0).round() as usize;
        let t = &truth[i];
        let err = (p["x"].as_f64().unwrap() - t["x"].as_f64().unwrap())
            .hypot(p["y"].as_f64().unwrap() - t["y"].as_f64().unwrap());
        assert!(err < 0.02, "frame {i}: pose {p} is {err} m from the truth {t}");
        worst = worst.max(err);
        assert_eq!(p["frame"], "map");
        let v: Vec<f64> = p["variances"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(v.iter().all(|&v| v > 0.0), "a zero variance: {p}");
    }
    (poses, worst)
}

/// The location request's answer gives one of the published poses (it may
/// be answered before the last frame is processed; `ok` says whether the
/// pose is current).
fn answer_was_published(answer: &Value, poses: &[&Value]) {
    let same = poses
        .iter()
        .find(|p| (p["t"].as_f64().unwrap() - answer["t"].as_f64().unwrap()).abs() < 1e-6)
        .unwrap_or_else(|| panic!("the service's pose {answer} was never published"));
    for key in ["x", "y", "yaw"] {
        assert!(
            (answer[key].as_f64().unwrap() - same[key].as_f64().unwrap()).abs() < 1e-9,
            "{answer}\n{same}"
        );
    }
    assert!(
        answer["ok"] == true || answer["message"].as_str().unwrap().starts_with("no pose for"),
        "{answer}"
    );
}

#[test]
fn poses_from_a_python_zenoh_peer_s_images_match_the_truth() {
    let Some(py) = python_peer("eclipse-zenoh and rosbags") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (dir, truth, frames) = ideal_drive(tmp.path(), 7);
    assert_eq!(frames.len(), truth.len());

    let port = 17447;
    // Every lamp warns of stairs: the robot is always near one.
    let map_file = dir.join("map.toml");
    let map = std::fs::read_to_string(&map_file).unwrap();
    let map: String = map
        .lines()
        .flat_map(|l| {
            let hazard = l.starts_with("id = ").then_some("hazard = \"stairs ahead\"");
            std::iter::once(l).chain(hazard)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&map_file, map).unwrap();
    // The settings from a ROS 2 parameter file (paths relative to it), as
    // a launch file would give them; the command line's --max-bridge wins.
    let params = dir.join("params.yaml");
    std::fs::write(
        &params,
        "/**:\n  ros__parameters:\n    map_frame: elsewhere\n    max_bridge: 0.5\n\
         vlp_locator:\n  ros__parameters:\n    map: map.toml\n    camera: camera.yaml\n    map_frame: map\n\
         \x20   accel_sigma: 2\n    hazard_radius: 3.0\nother_node:\n  ros__parameters:\n    anything: 1\n",
    )
    .unwrap();
    let (lines, full, log) = locator_with_peer(
        tmp.path(),
        &py,
        &format!(
            "ros locator --params-file {} --max-bridge 0.9 --duration 75",
            q(s(&params))
        ),
        "",
        port,
        &frames,
        90,
    );
    let service: Vec<&Value> = lines.iter().filter_map(|l| l.get("service")).collect();
    let (poses, worst) = full_round(&lines, full, &truth, &log);
    for p in &poses {
        assert!(
            p["key"]
                .as_str()
                .unwrap()
                .starts_with("0/vlp/pose/geometry_msgs::msg::dds_::PoseWithCovarianceStamped_/"),
            "{p}"
        );
    }
    // The location request answers with the latest pose.
    let [answer] = service[..] else {
        panic!(
            "{} answers to the location request: {lines:?}\nlocator: {log}",
            service.len()
        )
    };
    assert!(
        answer["key"].as_str().unwrap().starts_with("0/vlp/get_pose/"),
        "{answer}"
    );
    answer_was_published(answer, &poses);
    // The node's parameters, through rcl_interfaces/srv/GetParameters.
    let parameters = &lines
        .iter()
        .find(|l| l.get("parameters").is_some())
        .unwrap_or_else(|| panic!("no parameters from the peer: {lines:?}\nlocator: {log}"))["parameters"];
    // The default topic, relative: in the default namespace, /camera/image_raw.
    assert_eq!(parameters["image_topic"], "camera/image_raw", "{parameters}");
    assert_eq!(parameters["map_frame"], "map", "{parameters}");
    assert_eq!(parameters["max_bridge"], 0.9, "{parameters}");
    assert_eq!(parameters["accel_sigma"], 2.0, "{parameters}");
    assert!(
        parameters["camera"].as_str().unwrap().ends_with("drive/camera.yaml"),
        "{parameters}"
    );
    // `ros2 param set`: a settable parameter takes a good value while the
    // node runs; a read-only one and a value out of range are refused, each
    // with its reason.
    let set = &lines
        .iter()
        .find(|l| l.get("set_parameters").is_some())
        .unwrap_or_else(|| panic!("no answer to set_parameters: {lines:?}"))["set_parameters"];
    assert_eq!(set[0]["name"], "hazard_radius", "{set}");
    assert_eq!(set[0]["successful"], true, "{set}");
    assert_eq!(set[1]["successful"], false, "{set}");
    assert!(set[1]["reason"].as_str().unwrap().contains("read-only"), "{set}");
    assert_eq!(set[2]["successful"], false, "{set}");
    assert!(
        set[2]["reason"].as_str().unwrap().contains("not a positive number"),
        "{set}"
    );
    let after = &lines
        .iter()
        .find(|l| l.get("parameters_after").is_some())
        .unwrap_or_else(|| panic!("no parameters after the set: {lines:?}"))["parameters_after"];
    assert_eq!(after["hazard_radius"], 0.5, "{after}");
    assert_eq!(after["map_frame"], "map", "{after}");
    assert_eq!(after["max_bridge"], 0.9, "{after}");
    // The node's loop took the new value (and only that one).
    assert!(log.contains("parameter hazard_radius set to 0.5 (was 3)"), "{log}");
    assert!(!log.contains("parameter max_bridge set"), "{log}");
    // The graph as a C++ node sees it: the peer listened only on each
    // type's exact Jazzy hash, so every topic that brought messages keyed
    // them with the right hash; the tokens put the entities in one node.
    let graph = lines
        .iter()
        .find(|l| l.get("tokens").is_some())
        .unwrap_or_else(|| panic!("no graph from the peer: {lines:?}"));
    for (topic, n) in graph["counts"].as_object().unwrap() {
        assert!(
            n.as_u64().unwrap() > 0,
            "nothing on {topic} with its Jazzy hash: {graph}"
        );
    }
    let tokens: Vec<Vec<&str>> = graph["tokens"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_str().unwrap().split('/').collect())
        .collect();
    let node = tokens
        .iter()
        .find(|t| t.len() == 9 && t[5] == "NN" && t[8] == "vlp_locator")
        .unwrap_or_else(|| panic!("no node token for vlp_locator: {graph}"));
    let of_node = |kind: &str, name: &str| {
        tokens
            .iter()
            .filter(|t| t.len() == 13 && t[5] == kind && t[9] == name && t[2] == node[2] && t[3] == node[3])
            .count()
    };
    assert_eq!(of_node("MP", "%vlp%pose"), 1, "{graph}");
    assert_eq!(of_node("SS", "%vlp%get_pose"), 1, "{graph}");
    // Image and CompressedImage.
    assert_eq!(of_node("MS", "%camera%image_raw"), 2, "{graph}");
    eprintln!(
        "{} poses for {} frames over Zenoh, at most {:.2} mm from the truth; location request: ok {}; \
         messages by exact hash: {}",
        poses.len(),
        truth.len(),
        worst * 1e3,
        answer["ok"],
        graph["counts"]
    );
}

#[test]
fn the_camera_node_renders_a_scenario_that_the_locator_locates() {
    camera_to_locator(false, false);
}

#[test]
fn camera_and_locator_in_one_process() {
    camera_to_locator(true, false);
}

/// Over DDS: `vlp ros camera` and `vlp ros locator` as two processes on
/// loopback, with the Cyclone DDS peer decoding the poses and the
/// camera_info.
#[cfg(feature = "ros2-dds")]
#[test]
fn the_camera_node_and_the_locator_over_dds() {
    camera_to_locator(false, true);
}

/// `vlp ros camera --scenario` and `vlp ros locator` as two processes, or
/// `vlp ros run` with both on one session, with a Python peer listening:
/// over Zenoh, or with `dds` over DDS (loopback only) and the Cyclone peer.
fn camera_to_locator(together: bool, dds: bool) {
    let Some(py) = python_peer("eclipse-zenoh, cyclonedds and rosbags") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let scenario = drive_scenario(tmp.path(), 11);
    // The same drive with a perfect installation, as a scenario file of its
    // own: the camera node renders it, `vlp simulate` writes its map,
    // camera file and truth.
    let out = vlp(&["simulate", s(&scenario), "--ideal", "--print"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let ideal = tmp.path().join("ideal.toml");
    std::fs::write(&ideal, &out.stdout).unwrap();
    let dir = tmp.path().join("drive");
    let out = vlp(&["simulate", s(&ideal), "-o", s(&dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth = json_lines(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap());

    let port = if together { 17450 } else { 17448 };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // Zenoh peers do not route between other peers: the camera connects to
    // the locator as well as to the Python peer (a full mesh; a router
    // would do it in a real installation).
    let locator_end = format!("tcp/127.0.0.1:{}", port + 1);
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join(if dds {
        "tests/peers/dds_peer.py"
    } else {
        "tests/peers/zenoh_peer.py"
    });
    let bin = q(env!("CARGO_BIN_EXE_vlp"));
    // DDS discovers its peers itself: every node on loopback alone.
    let dds_net = "--middleware dds --dds-interface 127.0.0.1";
    let (camera_net, locator_net, run_net) = if dds {
        (dds_net.to_owned(), dds_net.to_owned(), dds_net.to_owned())
    } else {
        (
            format!("--connect {endpoint} --connect {locator_end}"),
            format!("--connect {endpoint} --listen {locator_end}"),
            format!("--connect {endpoint}"),
        )
    };
    let camera_log = tmp.path().join("camera.log");
    let locator_log = tmp.path().join("locator.log");
    // In one process the camera also sits off the robot's base: the poses
    // are then of the base, the camera's offset turned by the heading.
    let mount = if together { [0.2, -0.1] } else { [0.0, 0.0] };
    // In one process both nodes take their settings from one parameter
    // file, as a launch file gives them (paths relative to it).
    let params = tmp.path().join("params.yaml");
    std::fs::write(
        &params,
        "/**:\n  ros__parameters:\n    wait: 5.0\n    max_bridge: 1.0\n\
         vlp_camera:\n  ros__parameters:\n    scenario: ideal.toml\n\
         vlp_locator:\n  ros__parameters:\n    map: drive/map.toml\n    camera: drive/camera.yaml\n",
    )
    .unwrap();
    let nodes = if together {
        format!(
            "timeout 40 {bin} ros run --params-file {params} {run_net} \
             --duration 30 --camera-in-base {},{},0.3 > {clog} 2>&1",
            mount[0],
            mount[1],
            params = q(s(&params)),
            clog = q(s(&camera_log)),
        )
    } else {
        format!(
            "{bin} ros locator --map {map} --camera {cam} {locator_net} --duration 28 \
             > {llog} 2>&1 & timeout 40 {bin} ros camera --scenario {ideal} {camera_net} \
             --wait 20 > {clog} 2>&1",
            map = q(s(&dir.join("map.toml"))),
            cam = q(s(&dir.join("camera.yaml"))),
            ideal = q(s(&ideal)),
            llog = q(s(&locator_log)),
            clog = q(s(&camera_log)),
        )
    };
    // The nodes start once the peer has subscribed (at most 30 s): the
    // camera node sends its first frame when the locator subscribes, and a
    // peer still importing its libraries would miss that frame's
    // camera_info.
    let ready = tmp.path().join("peer.ready");
    let script = format!(
        "ip link set lo up && (VLP_PEER_READY={ready} timeout 60 {py} {peer} --listen-only 30 {port_arg} & peer=$!; \
         for i in $(seq 300); do [ -e {ready} ] && break; sleep 0.1; done; {nodes}; \
         status=$?; wait $peer; exit $status)",
        py = q(s(&py)),
        peer = q(s(&peer)),
        ready = q(s(&ready)),
        port_arg = if dds { String::new() } else { port.to_string() },
    );
    let out = Command::new("unshare")
        .args(["-n", "sh", "-c", &script])
        .output()
        .expect("run unshare");
    let camera = std::fs::read_to_string(&camera_log).unwrap_or_default();
    let locator = std::fs::read_to_string(&locator_log).unwrap_or_default();
    assert!(
        out.status.success(),
        "peer: {}\ncamera: {camera}\nlocator: {locator}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t0: f64 = camera
        .split("stamps from ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no start stamp in the camera's log: {camera}"));
    let first_t = truth[0]["t"].as_f64().unwrap();
    let lines = json_lines(&String::from_utf8(out.stdout).unwrap());
    let poses: Vec<&Value> = lines.iter().filter(|l| l.get("t").is_some()).collect();
    assert!(
        poses.len() * 10 >= truth.len() * 8,
        "{} poses for {} frames\ncamera: {camera}\nlocator: {locator}",
        poses.len(),
        truth.len()
    );
    let mut worst: f64 = 0.0;
    for p in &poses {
        let t = p["t"].as_f64().unwrap() - t0 + first_t;
        let truth = truth
            .iter()
            .min_by(|a, b| {
                let d = |v: &Value| (v["t"].as_f64().unwrap() - t).abs();
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        assert!(
            (truth["t"].as_f64().unwrap() - t).abs() < 1e-3,
            "pose {p} at no frame's time"
        );
        let (sin, cos) = p["yaw"].as_f64().unwrap().sin_cos();
        let camera_x = p["x"].as_f64().unwrap() + cos * mount[0] - sin * mount[1];
        let camera_y = p["y"].as_f64().unwrap() + sin * mount[0] + cos * mount[1];
        let err = (camera_x - truth["x"].as_f64().unwrap()).hypot(camera_y - truth["y"].as_f64().unwrap());
        assert!(err < 0.02, "pose {p} is {err} m from the truth {truth}");
        worst = worst.max(err);
    }
    let errors: Vec<&Value> = lines.iter().filter_map(|l| l.get("error")).collect();
    assert!(errors.is_empty(), "the peer failed: {errors:?}");
    let counts = &lines.iter().find(|l| l.get("counts").is_some()).unwrap_or_else(|| {
        panic!(
            "no counts from the peer: {lines:?}\npeer: {}\ncamera: {camera}\nlocator: {locator}",
            String::from_utf8_lossy(&out.stderr)
        )
    })["counts"];
    // camera_info with each image, under sensor_msgs/CameraInfo's Jazzy hash.
    assert!(
        counts["/camera/camera_info"].as_u64().unwrap() >= truth.len() as u64,
        "{counts}"
    );
    eprintln!(
        "camera node from a scenario ({}{}): {} poses for {} frames, at most {:.2} mm from the truth; {counts}",
        if together { "one process" } else { "two processes" },
        if dds { ", DDS" } else { "" },
        poses.len(),
        truth.len(),
        worst * 1e3
    );
}

/// REP 105 beside wheel odometry: the Python peer is also the robot's
/// odometry, publishing `odom -> base_link` (the truth moved by a fixed
/// drift) between the frames; `vlp ros locator --odom-frame odom` must
/// publish `map -> odom`, the drift's inverse, and never `map -> base_link`.
#[test]
fn map_to_odom_corrects_a_peer_s_drifting_odometry() {
    let Some(py) = python_peer("eclipse-zenoh and rosbags") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (dir, truth, frames) = ideal_drive(tmp.path(), 5);
    // odom_from_map: the odometry started 0.7 m off and 0.4 rad turned.
    let (dx, dy, dyaw) = (0.7, -0.3, 0.4_f64);
    let (lines, full, log) = locator_with_peer(
        tmp.path(),
        &py,
        &format!(
            "ros locator --map {} --camera {} --odom-frame odom --transform-tolerance 0 --duration 60",
            q(s(&dir.join("map.toml"))),
            q(s(&dir.join("camera.yaml"))),
        ),
        &format!("--odom {dx},{dy},{dyaw} {}", q(s(&dir.join("truth.jsonl")))),
        17453,
        &frames,
        80,
    );
    let tfs: Vec<&Value> = lines[full + 1..].iter().filter_map(|l| l.get("tf")).collect();
    let poses = lines[full + 1..].iter().filter(|l| l.get("t").is_some()).count();
    // The base keeps its one parent: nothing but map -> odom from vlp.
    for tf in &tfs {
        assert_eq!(
            (tf["parent"].as_str(), tf["child"].as_str()),
            (Some("map"), Some("odom")),
            "{tf}"
        );
    }
    // A correction for (nearly) every pose: the odometry brackets each
    // frame's time, so none waits in vain.
    assert!(
        tfs.len() * 10 >= truth.len() * 8 && tfs.len() <= poses,
        "{} map -> odom for {} frames and {poses} poses\nlocator: {log}",
        tfs.len(),
        truth.len()
    );
    // map_from_odom = inverse(odom_from_map).
    let (sin, cos) = dyaw.sin_cos();
    let expected = [-(cos * dx + sin * dy), -(-sin * dx + cos * dy), -dyaw];
    let mut worst: f64 = 0.0;
    for tf in &tfs {
        let err = (tf["x"].as_f64().unwrap() - expected[0]).hypot(tf["y"].as_f64().unwrap() - expected[1]);
        let yaw_err = (tf["yaw"].as_f64().unwrap() - expected[2]).abs();
        // Within the locator's accuracy (a few mm on the ideal camera).
        assert!(err < 0.02 && yaw_err < 0.02, "map -> odom {tf}, expected {expected:?}");
        worst = worst.max(err);
    }
    eprintln!(
        "map -> odom: {} corrections for {} frames, at most {:.2} mm from the drift's inverse",
        tfs.len(),
        truth.len(),
        worst * 1e3
    );
}

/// The robot's own sensors from a third-party peer: it publishes the
/// drive's frames, its wheel odometry as `nav_msgs/Odometry` on /odom
/// (drifting off the map by a fixed transform) and a level IMU as
/// `sensor_msgs/Imu` on /imu, keyed as rmw_zenoh keys them. `vlp ros
/// locator --odom-topic /odom --imu-topic /imu --tf none` must locate the
/// frames as without them (within 2 cm of the truth) and put nothing on
/// /tf: a robot_localization filter owns `map -> odom` then.
#[test]
fn odometry_and_imu_topics_from_a_peer_and_nothing_on_tf_with_tf_none() {
    let Some(py) = python_peer("eclipse-zenoh and rosbags") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (dir, truth, frames) = ideal_drive(tmp.path(), 7);
    let (lines, full, log) = locator_with_peer(
        tmp.path(),
        &py,
        &format!(
            "ros locator --map {} --camera {} --odom-topic /odom --imu-topic /imu --tf none --duration 60",
            q(s(&dir.join("map.toml"))),
            q(s(&dir.join("camera.yaml"))),
        ),
        &format!("--topics --odom 0.7,-0.3,0.4 {}", q(s(&dir.join("truth.jsonl")))),
        17454,
        &frames,
        80,
    );
    let (poses, worst) = full_round(&lines, full, &truth, &log);
    let tfs: Vec<&Value> = lines.iter().filter_map(|l| l.get("tf")).collect();
    assert!(
        tfs.is_empty(),
        "vlp put {} transforms on /tf: {:?}",
        tfs.len(),
        tfs.first()
    );
    assert!(!log.contains("error"), "locator: {log}");
    assert!(
        log.contains("/odom (odometry), /imu (IMU)") && log.contains("/tf: none"),
        "locator: {log}"
    );
    // Both sensors heard.
    assert!(
        log.contains("first odometry message") && log.contains("first IMU message"),
        "locator: {log}"
    );
    eprintln!(
        "odometry and IMU topics: {} poses for {} frames, at most {:.2} mm off, nothing on /tf",
        poses.len(),
        truth.len(),
        worst * 1e3
    );
}

/// `vlp ros locator --middleware dds` against Eclipse Cyclone DDS (the DDS
/// of `rmw_cyclonedds_cpp`, from its Python binding): the peer publishes a
/// drive's frames as `sensor_msgs/Image`, decodes the `/vlp/pose` messages
/// with its own types, asks `/vlp/get_pose` as an `rmw_cyclonedds` client
/// does, and lists what DDS discovery shows. Loopback only, in a private
/// network namespace: the peer has multicast off and 127.0.0.1 as its one
/// peer; vlp uses the loopback interface alone.
#[cfg(feature = "ros2-dds")]
#[test]
fn poses_over_dds_from_a_cyclone_peer_s_images_match_the_truth() {
    let Some(py) = python_peer("cyclonedds and pillow") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let (dir, truth, frames) = ideal_drive(tmp.path(), 5);
    let peer = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/peers/dds_peer.py");
    let python = format!(
        "{} {} 100 15 {}",
        q(s(&py)),
        q(s(&peer)),
        frames.iter().map(|p| q(s(p))).collect::<Vec<_>>().join(" ")
    );
    let (lines, full, log) = run_with_peer(
        tmp.path(),
        &format!(
            "ros locator --middleware dds --dds-interface 127.0.0.1 --dds-services cyclone \
             --map {} --camera {} --duration 100",
            q(s(&dir.join("map.toml"))),
            q(s(&dir.join("camera.yaml"))),
        ),
        &python,
        110,
    );
    let (poses, worst) = full_round(&lines, full, &truth, &log);
    // The location request, matched by rmw_cyclonedds' header.
    let answer = &lines
        .iter()
        .find_map(|l| l.get("service"))
        .unwrap_or_else(|| panic!("no answer to the location request: {lines:?}\nlocator: {log}"));
    assert_eq!(answer["guid_echoed"], true, "{answer}");
    answer_was_published(answer, &poses);
    // What DDS discovery shows: vlp's topics with ROS 2's names and types.
    let endpoints = lines
        .iter()
        .find_map(|l| l.get("endpoints"))
        .unwrap_or_else(|| panic!("no endpoints from the peer: {lines:?}"));
    let has = |kind: &str, topic: &str, ty: &str| {
        endpoints
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["kind"] == kind && e["topic"] == topic && e["type"] == ty)
    };
    for (kind, topic, ty) in [
        (
            "publication",
            "rt/vlp/pose",
            "geometry_msgs::msg::dds_::PoseWithCovarianceStamped_",
        ),
        ("publication", "rt/tf", "tf2_msgs::msg::dds_::TFMessage_"),
        ("publication", "rt/vlp/path", "nav_msgs::msg::dds_::Path_"),
        (
            "publication",
            "rt/vlp/markers",
            "visualization_msgs::msg::dds_::MarkerArray_",
        ),
        (
            "publication",
            "rt/diagnostics",
            "diagnostic_msgs::msg::dds_::DiagnosticArray_",
        ),
        (
            "publication",
            "rr/vlp/get_poseReply",
            "vlp_msgs::srv::dds_::GetPose_Response_",
        ),
        ("subscription", "rt/camera/image_raw", "sensor_msgs::msg::dds_::Image_"),
        (
            "subscription",
            "rq/vlp/get_poseRequest",
            "vlp_msgs::srv::dds_::GetPose_Request_",
        ),
    ] {
        assert!(has(kind, topic, ty), "no {kind} of {topic} ({ty}): {endpoints}");
    }
    eprintln!(
        "{} poses for {} frames over DDS, at most {:.2} mm from the truth; location request: ok {}",
        poses.len(),
        truth.len(),
        worst * 1e3,
        answer["ok"],
    );
}
