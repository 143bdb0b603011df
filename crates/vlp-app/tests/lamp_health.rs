//! Lamp health end to end, without a middleware: a robot drives twice
//! round a stretch of the corridor while one lamp dies, one dims to half
//! and one drifts in tone; its locator node's sightings go to the
//! registry's monitor, which must report each (the dead lamp within 30 s
//! of the robot passing under it, the drifting one before it leaves its
//! band) and nothing of the healthy lamps.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use vlp_app::locator_node::{LiveSettings, LocatorNode, NodeConfig, Output};
use vlp_app::node_settings::TfMode;
use vlp_app::sequence::Sequence;
use vlp_core::Frame;
use vlp_pipeline::{Locator, LocatorConfig, TrackingConfig};
use vlp_registry::health::{HealthConfig, LampStatus, Monitor};
use vlp_ros::results::{CameraMount, RosFrames};
use vlp_sim::{LampFault, LampInstallation, Renderer, Trajectory, builtin};

const DEAD: u16 = 104;
const DEAD_AT_S: f64 = 12.0;
const DRIFTING: u16 = 105;
/// Relative frequency change per second: out of the corridor's 1 % band
/// after 20 s.
const DRIFT_PER_S: f64 = 5e-4;
const DIM: u16 = 106;

#[test]
fn a_dead_a_dim_and_a_drifting_lamp_are_found_and_no_other() {
    let mut spec = builtin("corridor").unwrap();
    spec.frame_rate = 5.0;
    // Twice round the corridor's lamps 102 to 108, under both sides.
    let lap = [
        [3.0, 0.8],
        [13.5, 0.8],
        [14.5, 1.2],
        [13.5, 1.6],
        [3.0, 1.6],
        [2.0, 1.2],
    ];
    let mut waypoints: Vec<[f64; 2]> = lap.iter().chain(&lap).copied().collect();
    waypoints.push(lap[0]);
    spec.trajectory = Trajectory::Path {
        waypoints,
        z: 0.25,
        speed: 1.0,
        yaw_offset: 0.0,
    };
    for (id, fault) in [
        (DEAD, LampFault::Dead { at_s: DEAD_AT_S }),
        (
            DRIFTING,
            LampFault::Drift {
                at_s: 0.0,
                frequency_per_s: DRIFT_PER_S,
                duty_per_s: 0.0,
            },
        ),
        (
            DIM,
            LampFault::Dim {
                at_s: DEAD_AT_S,
                factor: 0.5,
                over_s: 0.0,
            },
        ),
    ] {
        spec.installation.lamps.push(LampInstallation {
            id,
            profile: None,
            frequency_offset: None,
            duty_offset: None,
            fault: Some(fault),
        });
    }
    let sc = spec.resolve().unwrap();
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
    let live = LiveSettings {
        accel_sigma_m_s2: 1.0,
        max_bridge_s: 1.0,
        hazard_radius_m: 0.0,
        transform_tolerance_s: 0.1,
    };
    let sequence = Sequence::new(locator, &cfg, TrackingConfig::default(), live.filter()).unwrap();
    let config = NodeConfig {
        frames: RosFrames {
            map: "map".into(),
            robot: "base_link".into(),
        },
        image_topic: "/camera/image_raw".into(),
        odom_frame: None,
        tf: TfMode::None,
        odometry_topic: false,
        mount: CameraMount::default(),
    };
    let start = Instant::now();
    let mut node = LocatorNode::new(sequence, map.clone(), config, live, start);
    node.report_sightings("robot1");
    let mut monitor = Monitor::new(&map, HealthConfig::default()).unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    // When each lamp was first reported as what, on the recording's clock.
    let mut reported: BTreeMap<(u16, LampStatus), f64> = BTreeMap::new();
    let mut dead_first_missed = None;
    let mut located = 0;
    for f in &sc.frames {
        let (img, _) = r.render(f).unwrap();
        let now = start + Duration::from_secs_f64(f.t);
        let out = node.image(now, f.t, Frame::Gray8(img.to_gray8_saturating()), "camera");
        if !out.iter().any(|o| matches!(o, Output::Sightings(_))) {
            println!("{:6.1} s at {:.1},{:.1}: not located", f.t, f.position.x, f.position.y);
        }
        for o in out {
            let Output::Sightings(s) = o else { continue };
            located += 1;
            if f.t >= DEAD_AT_S && dead_first_missed.is_none() && s.missed.contains(&DEAD) {
                dead_first_missed = Some(f.t);
            }
            for c in monitor.sightings(&s, f.t) {
                println!(
                    "{:6.1} s  lamp {}: {:?} -> {:?} {:?}",
                    f.t, c.id, c.from, c.to, c.findings
                );
                reported.entry((c.id, c.to)).or_insert(f.t);
            }
        }
    }
    let report = monitor.report(1, sc.frames.last().unwrap().t);
    for l in &report.lamps {
        println!(
            "lamp {} {:?}: seen {} missed {} level {:?} offset {:?} band {:?}",
            l.id, l.status, l.sightings, l.misses, l.level_ratio, l.frequency_offset, l.frequency_band_used
        );
    }
    // Where the dead lamp and the drifted one leave one lamp named in
    // view, the frame is not located: a quarter of them at most.
    assert!(
        located * 4 > sc.frames.len() * 3,
        "{located} of {} frames located",
        sc.frames.len()
    );
    // Dead: within 30 s of the robot first expecting it after it died.
    let passed = dead_first_missed.expect("the robot passed under the dead lamp");
    println!("the dead lamp first expected at {passed} s after it died");
    let dead = reported.get(&(DEAD, LampStatus::Dead)).expect("the dead lamp reported");
    assert!(
        *dead - passed <= 30.0 && *dead > DEAD_AT_S,
        "dead at {dead} s, passed at {passed} s"
    );
    // Dim: reported, and not before it dimmed.
    let dim = reported
        .get(&(DIM, LampStatus::Dim))
        .expect("the dimmed lamp reported dim");
    assert!(*dim > DEAD_AT_S, "{dim}");
    // Drifting: before its tone left the band (1 % at 20 s).
    let drift = reported
        .get(&(DRIFTING, LampStatus::Drifting))
        .expect("the drifting lamp reported");
    assert!(
        DRIFT_PER_S * drift < 0.01,
        "drifting reported at {drift} s, its tone {:.2} % off",
        100.0 * DRIFT_PER_S * drift
    );
    // Nothing else, ever.
    for ((id, status), t) in &reported {
        let expected = matches!(
            (*id, *status),
            (DEAD, LampStatus::Dead) | (DIM, LampStatus::Dim) | (DRIFTING, LampStatus::Drifting) | (_, LampStatus::Ok)
        );
        assert!(expected, "lamp {id} reported {status:?} at {t} s");
    }
}
