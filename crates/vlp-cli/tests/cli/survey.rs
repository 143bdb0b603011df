//! `vlp survey` on a simulated drive under the seed's platform: its wheel
//! odometry 1 % long with a turn-rate bias, the camera 0.15 m ahead of the
//! wheels; the map given with lamp 2 placed (+4, -3, +6) mm from where it
//! is, lamps 1 and 3 as controls. The surveyed map puts lamp 2 within a
//! millimetre across and two in height, with its sigmas; the controls stay.

use std::path::Path;

use crate::common::{s, vlp};

/// Saves `truth` with the lamps of `offsets` moved by theirs (metres) as
/// `path`: the map as entered by hand.
fn save_moved(truth: &vlp_core::LampMap, offsets: &[(u16, [f64; 3])], path: &Path) {
    let lamps: Vec<vlp_core::Lamp> = truth
        .lamps()
        .iter()
        .map(|l| {
            let mut l = l.clone();
            if let Some((_, d)) = offsets.iter().find(|(id, _)| *id == l.id) {
                l.position = [l.position[0] + d[0], l.position[1] + d[1], l.position[2] + d[2]];
            }
            l
        })
        .collect();
    vlp_core::LampMap::with_tolerance(lamps, truth.tolerance())
        .unwrap()
        .save(path)
        .unwrap();
}

#[test]
fn a_drive_under_the_platform_finds_its_misplaced_lamp() {
    let tmp = tempfile::tempdir().unwrap();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper");
    let scenario = tmp.path().join("survey.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"survey drive\"\nseed = 4\nframe_rate = 10.0\nmap_file = \"{}\"\ncamera_file = \"{}\"\n\
             [trajectory]\nkind = \"path\"\nwaypoints = [[0.2, 0.2], [1.3, 0.2], [1.3, 0.7], [0.2, 0.7], [0.2, 1.2], [1.3, 1.2]]\n\
             z = 0.25\nspeed = 0.5\n\
             [odometry]\nrate = 50.0\nscale_error = 0.01\nyaw_rate_bias = 0.002\ndistance_noise = 0.002\nyaw_noise = 0.002\ncamera_offset = [0.15, 0.0]\n",
            s(&examples.join("map.toml")),
            s(&examples.join("camera.yaml"))
        ),
    )
    .unwrap();
    let dir = tmp.path().join("drive");
    let out = vlp(&["simulate", s(&scenario), "-o", s(&dir), "--ideal"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // The map as surveyed by hand: lamp 2 off.
    let truth = vlp_core::LampMap::load(dir.join("map.toml")).unwrap();
    let nominal = dir.join("nominal.toml");
    save_moved(&truth, &[(2, [-0.004, 0.003, -0.006])], &nominal);
    let surveyed = tmp.path().join("surveyed.toml");
    let out = vlp(&[
        "survey",
        "--map",
        s(&nominal),
        "--camera",
        s(&dir.join("camera.yaml")),
        "--fps",
        "10",
        "--odometry",
        s(&dir.join("odometry.jsonl")),
        "--camera-offset",
        "0.15,0",
        "--odometry-sigma",
        "0.002,0.002,0.0005",
        "--control",
        "1,3",
        s(&dir.join("images")),
        "-o",
        s(&surveyed),
    ]);
    let report = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{report}");
    println!("{report}");
    assert!(report.contains("fixed by control lamps 1, 3"), "{report}");
    let map = vlp_core::LampMap::load(&surveyed).unwrap();
    let (got, want) = (map.get(2).unwrap(), truth.get(2).unwrap());
    let d: Vec<f64> = (0..3).map(|k| got.position[k] - want.position[k]).collect();
    assert!(d[0].hypot(d[1]) < 0.001 && d[2].abs() < 0.002, "lamp 2 off by {d:?}");
    let sigma = got.position_sigma.unwrap();
    assert!(sigma.iter().all(|s| *s > 0.0 && *s < 0.002), "{sigma:?}");
    for id in [1, 3] {
        assert_eq!(map.get(id).unwrap().position, truth.get(id).unwrap().position);
    }
}

/// The corridor surveyed from `corridor-survey` (out and back, 5 frames a
/// second here) with its wheels and IMU, their noise as stated: the two
/// end lamps as controls, the others entered off by centimetres and lamp
/// 111 by 0.3 m. Every lamp comes out within 3 mm across and 5 mm in
/// height, and lamp 111 is named in the report.
#[test]
fn a_corridor_drive_corrects_a_map_off_by_centimetres() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = crate::common::ok(&["simulate", "corridor-survey", "--ideal", "--print"]);
    assert!(spec.contains("frame_rate = 10.0"), "{spec}");
    let scenario = tmp.path().join("drive.toml");
    std::fs::write(&scenario, spec.replace("frame_rate = 10.0", "frame_rate = 5.0")).unwrap();
    let dir = tmp.path().join("drive");
    let out = vlp(&["simulate", s(&scenario), "-o", s(&dir)]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let truth = vlp_core::LampMap::load(dir.join("map-true.toml")).unwrap();
    let offsets: [(u16, [f64; 3]); 14] = [
        (102, [0.0234, 0.0395, -0.0151]),
        (103, [-0.0257, 0.0113, 0.0347]),
        (104, [0.0128, -0.0336, -0.0147]),
        (105, [-0.0007, 0.0289, 0.0004]),
        (106, [-0.0098, -0.0058, 0.0039]),
        (107, [-0.0210, 0.0010, 0.0058]),
        (108, [0.0491, -0.0008, 0.0196]),
        (109, [-0.0293, 0.0262, 0.0038]),
        (110, [-0.0149, 0.0002, 0.0183]),
        (111, [-0.2100, 0.2100, -0.0200]),
        (112, [0.0487, 0.0486, -0.0243]),
        (113, [0.0110, -0.0190, 0.0192]),
        (114, [0.0032, 0.0076, 0.0097]),
        (115, [-0.0164, 0.0039, -0.0134]),
    ];
    let nominal = tmp.path().join("nominal.toml");
    save_moved(&truth, &offsets, &nominal);
    let surveyed = tmp.path().join("surveyed.toml");
    let out = vlp(&[
        "survey",
        "--map",
        s(&nominal),
        "--camera",
        s(&dir.join("camera.yaml")),
        "--fps",
        "5",
        "--odometry",
        s(&dir.join("odometry.jsonl")),
        "--imu",
        s(&dir.join("imu.jsonl")),
        "--camera-offset",
        "0.15,0",
        "--odometry-sigma",
        "0.002,0.002,0.0005",
        "--imu-sigma",
        "1e-4",
        "--lamp-sigma",
        "0.03",
        "--control",
        "101,116",
        s(&dir.join("images")),
        "-o",
        s(&surveyed),
    ]);
    let report = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{report}");
    println!("{report}");
    assert!(report.contains("lamp 111 moved 0.2"), "{report}");
    let map = vlp_core::LampMap::load(&surveyed).unwrap();
    for want in truth.lamps() {
        let got = map.get(want.id).unwrap();
        let d: Vec<f64> = (0..3).map(|k| got.position[k] - want.position[k]).collect();
        println!(
            "lamp {}: off by {:.2?} mm",
            want.id,
            d.iter().map(|v| v * 1e3).collect::<Vec<_>>()
        );
        assert!(
            d[0].hypot(d[1]) < 0.003 && d[2].abs() < 0.005,
            "lamp {} off by {d:?}",
            want.id
        );
    }
}

/// `vlp survey` of a one-frame drive (a black 2 x 2 frame) in `dir`
/// under the seed's map, with `odometry` and the `extra` arguments.
fn survey_of_one_frame(dir: &Path, odometry: &Path, extra: &[&str]) -> std::process::Output {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper");
    std::fs::write(dir.join("f0.pgm"), b"P5\n2 2\n255\n\0\0\0\0").unwrap();
    let (map, camera, out) = (
        examples.join("map.toml"),
        examples.join("camera.yaml"),
        dir.join("out.toml"),
    );
    let mut args = vec![
        "survey",
        "--map",
        s(&map),
        "--camera",
        s(&camera),
        "--fps",
        "10",
        "--odometry",
        s(odometry),
    ];
    args.extend_from_slice(extra);
    args.extend([s(dir), "-o", s(&out)]);
    vlp(&args)
}

/// A missing sensor file is named, and the system's reason said once.
#[test]
fn a_missing_odometry_file_is_named_once() {
    let tmp = tempfile::tempdir().unwrap();
    let out = survey_of_one_frame(tmp.path(), &tmp.path().join("odom.jsonl"), &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("odom.jsonl"), "{err}");
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

/// An IMU tilt sigma out of range is refused by name, before any file is
/// read.
#[test]
fn an_imu_tilt_sigma_out_of_range_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let odometry = tmp.path().join("odom.jsonl");
    std::fs::write(&odometry, "{\"t\": 0.0, \"x\": 0.0, \"y\": 0.0, \"yaw\": 0.0}\n").unwrap();
    let imu = tmp.path().join("imu.jsonl");
    let out = survey_of_one_frame(tmp.path(), &odometry, &["--imu", s(&imu), "--imu-tilt-sigma", "12"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("--imu-tilt-sigma 12: degrees in (0, 10)"), "{err}");
}
