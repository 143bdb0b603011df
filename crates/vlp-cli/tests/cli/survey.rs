//! `vlp survey` on a simulated drive under the seed's platform: its wheel
//! odometry 1 % long with a turn-rate bias, the camera 0.15 m ahead of the
//! wheels; the map given with lamp 2 placed (+4, -3, +6) mm from where it
//! is, lamps 1 and 3 as controls. The surveyed map puts lamp 2 within a
//! millimetre across and two in height, with its sigmas; the controls stay.

use std::path::Path;

use crate::common::{s, vlp};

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
    let lamps: Vec<vlp_core::Lamp> = truth
        .lamps()
        .iter()
        .map(|l| {
            let mut l = l.clone();
            if l.id == 2 {
                l.position = [l.position[0] - 0.004, l.position[1] + 0.003, l.position[2] - 0.006];
            }
            l
        })
        .collect();
    let nominal = dir.join("nominal.toml");
    vlp_core::LampMap::with_tolerance(lamps, truth.tolerance())
        .unwrap()
        .save(&nominal)
        .unwrap();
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
