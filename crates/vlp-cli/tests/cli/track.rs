//! `vlp track` with the robot's own sensors: the files a simulated drive
//! writes are read, each line says where its pose came from and the tilt
//! it was solved with, and a bad sensor file stops the run before any
//! frame, naming the file and the line.

use crate::common::{drive_scenario, fails, json_lines, ok, s};

#[test]
fn a_drive_with_wheels_and_an_imu_is_tracked_and_a_bad_sensor_file_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = drive_scenario(dir.path(), 3);
    let mut text = std::fs::read_to_string(&scenario).unwrap();
    text.push_str(
        "[odometry]\nscale_error = 0.01\ncamera_offset = [0.1, 0.0]\n\
         [floor]\nramps = [[0.2, 0.3, 2.0]]\nroll_deg = 0.5\n\
         [imu]\ntilt_noise_deg = 0.02\nyaw_offset_deg = 40.0\n",
    );
    std::fs::write(&scenario, text).unwrap();
    let out = dir.path().join("sc");
    ok(&["simulate", s(&scenario), "-o", s(&out)]);
    let odometry = out.join("odometry.jsonl");
    let imu = out.join("imu.jsonl");
    let (map, camera, images) = (out.join("map.toml"), out.join("camera.yaml"), out.join("images"));
    let base = [
        "track",
        "--map",
        s(&map),
        "--camera",
        s(&camera),
        "--fps",
        "15",
        "--odometry",
        s(&odometry),
        "--camera-offset",
        "0.1,0",
        "--imu",
        s(&imu),
    ];
    let mut args = base.to_vec();
    args.push(s(&images));
    let lines = json_lines(&ok(&args));
    let truth = json_lines(&std::fs::read_to_string(out.join("truth.jsonl")).unwrap());
    assert_eq!(lines.len(), truth.len());
    for (line, t) in lines.iter().zip(&truth) {
        assert_eq!(line["ok"], true, "{line}");
        let e = (line["x"].as_f64().unwrap() - t["x"].as_f64().unwrap())
            .hypot(line["y"].as_f64().unwrap() - t["y"].as_f64().unwrap());
        assert!(e < 0.08, "{e} m off: {line}");
        // The tilt each frame was solved with is the truth's, to the IMU's
        // noise (0 where the truth leaves it out).
        let pitch = t.get("pitch").and_then(|p| p.as_f64()).unwrap_or(0.0);
        assert!((line["pitch"].as_f64().unwrap() - pitch).abs() < 0.003, "{line}");
    }
    assert!(lines.iter().all(|l| l["source"] == "measured"));
    // A line with a key no odometry has, and times that go back: refused,
    // with the file and the line, and nothing located.
    let bad = dir.path().join("bad.jsonl");
    for (content, needle) in [
        ("{\"t\": 0.0, \"x\": 0, \"y\": 0, \"yaw\": 0, \"speed\": 1}\n", "line 1"),
        (
            "{\"t\": 0.5, \"x\": 0, \"y\": 0, \"yaw\": 0}\n{\"t\": 0.4, \"x\": 0, \"y\": 0, \"yaw\": 0}\n",
            "line 2",
        ),
    ] {
        std::fs::write(&bad, content).unwrap();
        let mut args = base.to_vec();
        args[8] = s(&bad);
        args.push(s(&images));
        let err = fails(&args);
        assert!(err.contains("bad.jsonl") && err.contains(needle), "{err}");
    }
    let mut args = base.to_vec();
    args[12] = s(&bad);
    args.push(s(&images));
    let err = fails(&args);
    assert!(err.contains("bad.jsonl") && err.contains("line 1"), "{err}");
}
