//! The ROS 2 locator node's logic, driven as the middleware would drive it
//! but without one: the corridor's simulated frames in, the messages it
//! would publish out, the clock passed in so that silence can be staged.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::time::{Duration, Instant};

use vlp_app::locator_node::{LiveParameter, LiveSettings, LocatorNode, MapVersion, NodeConfig, Output, RegistryLink};
use vlp_app::node_settings::TfMode;
use vlp_app::sequence::Sequence;
use vlp_core::Frame;
use vlp_pipeline::{Locator, LocatorConfig, TrackingConfig};
use vlp_ros::msg::{DiagnosticStatus, Header, Pose, TfMessage, Time, TransformStamped};
use vlp_ros::results::{CameraMount, RosFrames};
use vlp_sim::{Renderer, builtin};

const LIVE: LiveSettings = LiveSettings {
    accel_sigma_m_s2: 1.0,
    max_bridge_s: 1.0,
    hazard_radius_m: 2.0,
    transform_tolerance_s: 0.1,
};

/// The corridor's frames `range`, rendered: (time, true x, y, frame).
struct Corridor {
    node: LocatorNode,
    frames: Vec<(f64, [f64; 2], Frame)>,
    start: Instant,
    t_first: f64,
    /// The scenario's wheel odometry and IMU, on the frames' clock.
    odometry: Vec<vlp_core::sensors::OdometryRecord>,
    imu: Vec<vlp_core::sensors::ImuRecord>,
    /// The map and camera the node was built with.
    map: vlp_core::LampMap,
    camera: vlp_core::CameraInfo,
}

fn corridor(range: std::ops::Range<usize>, odom_frame: Option<&str>) -> Corridor {
    let tf = match odom_frame {
        Some(_) => TfMode::MapOdom,
        None => TfMode::MapBase,
    };
    node_over("corridor", range, odom_frame, tf, false)
}

/// A node over the scenario's frames `range`; with `odometry_topic`, its
/// sequence takes the wheel odometry as messages.
fn node_over(
    scenario: &str,
    range: std::ops::Range<usize>,
    odom_frame: Option<&str>,
    tf: TfMode,
    odometry_topic: bool,
) -> Corridor {
    // The plant as built: no installation errors, so that the truth is
    // what the map says.
    let mut spec = builtin(scenario).unwrap();
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
    let mut filter = LIVE.filter();
    if odometry_topic {
        filter.odometry = Some(vlp_filter::OdometryConfig {
            camera_offset_m: sc.spec.odometry.as_ref().map_or([0.0; 2], |o| o.camera_offset),
            ..Default::default()
        });
    }
    let mut sequence = Sequence::new(locator, &cfg, TrackingConfig::default(), filter).unwrap();
    if odometry_topic {
        sequence = sequence
            .with_odometry(vlp_app::odometry::OdometryTrack::new(Vec::new()))
            .with_imu(vlp_app::odometry::ImuTrack::new(&[]), 0.1f64.to_radians());
    }
    let config = NodeConfig {
        frames: RosFrames {
            map: "map".into(),
            robot: "base_link".into(),
        },
        image_topic: "/camera/image_raw".into(),
        odom_frame: odom_frame.map(str::to_owned),
        tf,
        odometry_topic,
        mount: CameraMount::default(),
    };
    let start = Instant::now();
    let node = LocatorNode::new(sequence, map.clone(), config, LIVE, start);
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    let t_first = sc.frames[range.start].t;
    let frames = sc.frames[range]
        .iter()
        .map(|f| {
            let (img, _) = r.render(f).unwrap();
            (
                f.t,
                [f.position.x, f.position.y],
                Frame::Gray8(img.to_gray8_saturating()),
            )
        })
        .collect();
    Corridor {
        node,
        frames,
        start,
        t_first,
        odometry: sc.odometry.clone(),
        imu: sc.imu.clone(),
        map,
        camera: sc.camera.clone(),
    }
}

impl Corridor {
    /// The node's clock at stream time `t` (the first frame's at 0.5 s).
    fn at(&self, t: f64) -> Instant {
        self.start + Duration::from_secs_f64(0.5 + t - self.t_first)
    }
}

fn poses(out: &[Output]) -> Vec<&Pose> {
    out.iter()
        .filter_map(|o| match o {
            Output::Pose(p) => Some(&p.pose),
            _ => None,
        })
        .collect()
}

fn tf_children(out: &[Output]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Output::Tf(m) => Some(m.transforms.iter().map(|t| t.child_frame_id.clone())),
            _ => None,
        })
        .flatten()
        .collect()
}

fn diagnostics(out: &[Output]) -> Option<&DiagnosticStatus> {
    out.iter().find_map(|o| match o {
        Output::Diagnostics(d) => d.status.first(),
        _ => None,
    })
}

#[test]
fn located_frames_give_pose_tf_markers_path_and_an_answer_that_goes_stale() {
    let mut c = corridor(0..15, None);
    let frames = std::mem::take(&mut c.frames);
    assert!(!c.node.get_pose(c.start).ok);
    assert_eq!(c.node.get_pose(c.start).message, "no pose yet");
    let (mut published, mut paths) = (0, 0);
    let mut last = c.start;
    for (t, truth, frame) in frames {
        let now = c.at(t);
        let out = c.node.image(now, t, frame, "camera");
        for p in poses(&out) {
            published += 1;
            let off = (p.position[0] - truth[0]).hypot(p.position[1] - truth[1]);
            assert!(off < 0.05, "t {t}: {off:.3} m from the truth");
        }
        if !poses(&out).is_empty() {
            assert_eq!(tf_children(&out), ["base_link"], "map -> base_link without odometry");
            assert!(out.iter().any(|o| matches!(o, Output::Markers(_))));
        }
        paths += out.iter().filter(|o| matches!(o, Output::Path(_))).count();
        last = now;
    }
    assert!(published >= 12, "{published} of 15 frames published");
    // 1.4 s of frames: the path once a second.
    assert_eq!(paths, 1);
    assert_eq!(c.node.counts(), (15, published));
    assert!(c.node.get_pose(last + Duration::from_millis(900)).ok);
    let stale = c.node.get_pose(last + Duration::from_millis(1500));
    assert!(!stale.ok);
    assert_eq!(stale.message, "no pose for 1.5 s");
}

#[test]
fn diagnostics_go_from_stale_to_ok_and_back_with_silence() {
    let mut c = corridor(0..4, None);
    let first = c.start + Duration::from_secs(1);
    let out = c.node.tick(first, 1.0);
    let d = diagnostics(&out).unwrap();
    assert_eq!(
        (d.level, d.message.as_str()),
        (DiagnosticStatus::STALE, "no image on /camera/image_raw yet")
    );
    // The map's lamps go out with the first tick, then every 5 s.
    assert!(out.iter().any(|o| matches!(o, Output::Markers(_))));
    assert!(
        !c.node
            .tick(first + Duration::from_millis(100), 1.1)
            .iter()
            .any(|o| matches!(o, Output::Markers(_)))
    );
    let frames = std::mem::take(&mut c.frames);
    let mut now = first;
    for (i, (t, _, frame)) in frames.into_iter().enumerate() {
        now = first + Duration::from_millis(100 * i as u64);
        c.node.image(now, t, frame, "camera");
    }
    let d = diagnostics(&c.node.tick(now + Duration::from_millis(800), 2.0))
        .unwrap()
        .clone();
    assert_eq!(d.level, DiagnosticStatus::OK, "{d:?}");
    assert_eq!(d.hardware_id, "camera");
    assert!(d.message.starts_with("located with"), "{}", d.message);
    let d = diagnostics(&c.node.tick(now + Duration::from_secs(3), 3.0))
        .unwrap()
        .clone();
    assert_eq!(d.level, DiagnosticStatus::STALE);
    assert_eq!(d.message, "no image on /camera/image_raw for 3.0 s");
}

#[test]
fn an_image_that_does_not_decode_is_logged_and_publishes_nothing() {
    let mut c = corridor(0..0, None);
    let now = c.start + Duration::from_millis(200);
    c.node.unreadable_image(now, 0.0, "truncated PNG");
    assert_eq!(c.node.take_log(), ["image at 0.000 s: truncated PNG"]);
    assert!(c.node.take_log().is_empty());
    let d = diagnostics(&c.node.tick(now + Duration::from_secs(1), 1.0))
        .unwrap()
        .clone();
    assert_eq!(d.level, DiagnosticStatus::ERROR);
    assert_eq!(d.message, "no image could be read: image at 0.000 s: truncated PNG");
}

#[test]
fn time_going_back_starts_the_track_and_the_path_over() {
    let mut c = corridor(0..12, None);
    let frames = std::mem::take(&mut c.frames);
    let replay: Vec<_> = frames[..3].iter().map(|(t, x, f)| (*t, *x, f.clone())).collect();
    let mut now = c.start;
    for (t, _, frame) in frames {
        now = c.at(t);
        c.node.image(now, t, frame, "camera");
    }
    // The bag played again from its start, two seconds on.
    let mut path = None;
    for (i, (t, truth, frame)) in replay.into_iter().enumerate() {
        let at = now + Duration::from_millis(2000 + 100 * i as u64);
        let out = c.node.image(at, t, frame, "camera");
        let p = poses(&out);
        assert_eq!(p.len(), 1, "frame at {t} s after the replay");
        let off = (p[0].position[0] - truth[0]).hypot(p[0].position[1] - truth[1]);
        assert!(off < 0.05, "{off}");
        path = path.or(out.into_iter().find_map(|o| match o {
            Output::Path(p) => Some(p),
            _ => None,
        }));
    }
    // The first path after the replay holds its one pose, not the run before.
    let path = path.unwrap();
    assert_eq!(path.poses.len(), 1, "{:?}", path.poses.len());
    assert!(path.poses[0].header.stamp.as_secs() < 0.05);
}

#[test]
fn live_parameters_are_checked_and_changes_logged() {
    let mut c = corridor(0..0, None);
    assert!(c.node.set_parameter(LiveParameter::MaxBridge, 0.0).is_err());
    assert!(c.node.set_parameter(LiveParameter::AccelSigma, f64::NAN).is_err());
    assert!(c.node.set_parameter(LiveParameter::TransformTolerance, -0.1).is_err());
    assert_eq!(c.node.live(), LIVE, "a refused value changes nothing");
    assert_eq!(
        c.node
            .set_parameter(LiveParameter::HazardRadius, 0.0)
            .unwrap()
            .as_deref(),
        Some("parameter hazard_radius set to 0 (was 2)")
    );
    assert_eq!(c.node.set_parameter(LiveParameter::HazardRadius, 0.0).unwrap(), None);
    c.node.set_parameter(LiveParameter::MaxBridge, 3.0).unwrap();
    assert_eq!(c.node.live().max_bridge_s, 3.0);
    let names: Vec<&str> = LiveParameter::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(
        names,
        ["accel_sigma", "max_bridge", "hazard_radius", "transform_tolerance"]
    );
}

#[test]
fn a_hazard_lamp_warns_at_most_once_a_second() {
    // Frames near lamp 108 (x = 15.4 m, "stairs ahead").
    let mut c = corridor(125..145, None);
    let frames = std::mem::take(&mut c.frames);
    let span = frames.last().unwrap().0 - frames[0].0;
    let mut warnings = Vec::new();
    for (t, _, frame) in frames {
        let now = c.at(t);
        for o in c.node.image(now, t, frame, "camera") {
            if let Output::Hazard(m) = o {
                warnings.push((t, m.data));
            }
        }
    }
    assert!(!warnings.is_empty());
    for (t, text) in &warnings {
        assert!(
            text.starts_with("lamp 108 (corridor-07): stairs ahead, "),
            "{t}: {text}"
        );
    }
    for pair in warnings.windows(2) {
        assert!(pair[1].0 - pair[0].0 >= 0.999, "{warnings:?}");
    }
    assert!(warnings.len() <= 1 + span as usize, "{warnings:?}");
}

#[test]
fn with_odometry_the_node_publishes_map_to_odom_once_the_odometry_answers() {
    let mut c = corridor(0..8, Some("odom"));
    let frames = std::mem::take(&mut c.frames);
    let (t0, t1) = (frames[0].0, frames.last().unwrap().0);
    let mut now = c.start;
    let mut out = Vec::new();
    for (t, _, frame) in frames {
        now = c.at(t);
        out.extend(c.node.image(now, t, frame, "camera"));
    }
    assert!(!poses(&out).is_empty());
    assert!(
        tf_children(&out).is_empty(),
        "no map -> base_link beside odometry, and no odometry yet"
    );
    // Odometry standing still at the origin, over the frames' times.
    let sample = |t: f64| TfMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time::from_secs(t),
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            transform: Pose {
                position: [0.0; 3],
                orientation: [0.0, 0.0, 0.0, 1.0],
            },
        }],
    };
    let mut corrections = c.node.odometry(&sample(t0 - 0.1));
    corrections.extend(c.node.odometry(&sample(t1 + 0.1)));
    let children = tf_children(&corrections);
    assert!(!children.is_empty(), "the poses that waited are answered");
    assert!(children.iter().all(|c| c == "odom"), "{children:?}");
    let d = diagnostics(&c.node.tick(now + Duration::from_secs(1), 2.0))
        .unwrap()
        .clone();
    assert!(
        d.values.iter().any(|(k, v)| k == "map -> odom published" && v != "0"),
        "{:?}",
        d.values
    );
}

#[test]
fn with_tf_none_the_poses_are_published_and_nothing_goes_on_tf() {
    let mut c = node_over("corridor", 0..6, None, TfMode::None, false);
    let frames = std::mem::take(&mut c.frames);
    let mut published = 0;
    for (t, _, frame) in frames {
        let out = c.node.image(c.at(t), t, frame, "camera");
        published += poses(&out).len();
        assert!(tf_children(&out).is_empty(), "t {t}: {:?}", tf_children(&out));
    }
    assert!(published >= 4, "{published} of 6 published");
}

/// An `Odometry` message of a record (the base's pose in `odom`).
fn odometry_message(r: &vlp_core::sensors::OdometryRecord) -> vlp_ros::msg::Odometry {
    vlp_ros::msg::Odometry {
        header: Header {
            stamp: Time::from_secs(r.t),
            frame_id: "odom".into(),
        },
        child_frame_id: "base_link".into(),
        pose: Pose::from_position_yaw([r.x, r.y, 0.0], r.yaw),
        ..Default::default()
    }
}

#[test]
fn images_wait_for_the_odometry_of_their_stamps_and_one_lamp_fixes_the_pose() {
    // The sparse corridor: one lamp in view most of the time. Its odometry
    // is heard in bursts that lag the images, out of order within each.
    let mut c = node_over("sparse-corridor", 0..40, Some("odom"), TfMode::None, true);
    let frames = std::mem::take(&mut c.frames);
    let (odometry, imu) = (std::mem::take(&mut c.odometry), std::mem::take(&mut c.imu));
    let (mut heard, mut imu_heard) = (0, 0);
    let (mut published, mut one_lamp_or_better) = (0, 0);
    for (t, truth, frame) in frames {
        let now = c.at(t);
        let out = c.node.image(now, t, frame, "camera");
        // Before its odometry, an image waits: nothing is published of it.
        assert!(
            poses(&out).iter().all(|_| heard > 0),
            "t {t}: published before any odometry"
        );
        let mut burst: Vec<_> = odometry[heard..].iter().take_while(|r| r.t <= t + 0.05).collect();
        burst.reverse();
        heard += burst.len();
        for r in burst {
            let out = c.node.odometry_message(now, &odometry_message(r));
            for p in poses(&out) {
                published += 1;
                let off = (p.position[0] - truth[0]).hypot(p.position[1] - truth[1]);
                // A pose published late is of the image that waited, a
                // frame before this one at most.
                assert!(off < 0.15, "t {t}: {off:.3} m off");
                one_lamp_or_better += usize::from(off < 0.02);
            }
            assert!(tf_children(&out).is_empty(), "tf none");
        }
        for m in imu[imu_heard..].iter().take_while(|m| m.t <= t + 0.05) {
            c.node.imu_message(&vlp_ros::msg::Imu {
                header: Header {
                    stamp: Time::from_secs(m.t),
                    frame_id: "imu_link".into(),
                },
                orientation: m.orientation,
                angular_velocity: m.angular_velocity,
                ..Default::default()
            });
            imu_heard += 1;
        }
    }
    println!(
        "{published} of 40 published ({one_lamp_or_better} within 2 cm), {heard} odometry and {imu_heard} IMU messages"
    );
    assert!(
        heard > 0 && published >= 30,
        "{published} of 40 published, {heard} odometry messages"
    );
    assert!(
        one_lamp_or_better * 10 >= published * 9,
        "{one_lamp_or_better} of {published} within 2 cm"
    );
}

#[test]
fn odometry_on_another_clock_is_reported_not_waited_for_forever() {
    // The wheels' driver stamps 5 s behind the camera's: no image is ever
    // reached by the odometry. Each is located all the same (the next
    // image lets the one waiting go), and the diagnostics say why the
    // odometry is not used.
    let mut c = node_over("sparse-corridor", 0..12, None, TfMode::None, true);
    let frames = std::mem::take(&mut c.frames);
    let odometry = std::mem::take(&mut c.odometry);
    let (mut now, mut heard) = (c.start, 0);
    let mut published = 0;
    for (t, _, frame) in frames {
        now = c.at(t);
        published += poses(&c.node.image(now, t, frame, "camera")).len();
        // The samples of the wheels' last 0.1 s, as they come, stamped on
        // the driver's clock.
        for r in odometry[heard..].iter().take_while(|r| r.t <= t) {
            let mut m = odometry_message(r);
            m.header.stamp = Time::from_secs(r.t - 5.0);
            published += poses(&c.node.odometry_message(now, &m)).len();
            heard += 1;
        }
    }
    let out = c.node.tick(now + Duration::from_secs(1), 2.0);
    published += poses(&out).len();
    let d = diagnostics(&out).unwrap().clone();
    // As many as a node that has no odometry at all publishes.
    let mut plain = node_over("sparse-corridor", 0..12, None, TfMode::None, false);
    let mut alone = 0;
    for (t, _, frame) in std::mem::take(&mut plain.frames) {
        alone += poses(&plain.node.image(plain.at(t), t, frame, "camera")).len();
    }
    println!("odometry 5 s behind: {published} of 12 published, {alone} without odometry");
    assert!(
        published >= alone && published > 0,
        "{published} of 12 published, {alone} without odometry"
    );
    assert_eq!(d.level, DiagnosticStatus::WARN, "{d:?}");
    assert!(d.message.contains("another clock?"), "{}", d.message);
}

fn value<'a>(d: &'a DiagnosticStatus, key: &str) -> &'a str {
    d.values
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
        .unwrap_or_else(|| panic!("no {key} in {d:?}"))
}

#[test]
fn a_new_map_version_is_taken_between_two_images_and_its_hazards_at_once() {
    // Frames near lamp 108 ("stairs ahead"); halfway, the registry's
    // version 2 says "wet floor" of it and has lamp 107 re-surveyed 2 mm over.
    let mut c = corridor(125..145, None);
    let fingerprint = c.map.fingerprint();
    let version = |v: u64, fingerprint: String| MapVersion {
        version: Some(v),
        fingerprint,
        origin: "registry".into(),
    };
    c.node.set_map_version(version(1, fingerprint), RegistryLink::Up);
    let mut lamps = c.map.lamps().to_vec();
    for l in &mut lamps {
        match l.id {
            108 => l.hazard = Some("wet floor".into()),
            107 => l.position[0] += 0.002,
            _ => {}
        }
    }
    let new_map = vlp_core::LampMap::with_tolerance(lamps, c.map.tolerance()).unwrap();
    let frames = std::mem::take(&mut c.frames);
    let switch_at = frames[10].0;
    let mut warnings = Vec::new();
    let mut last = c.start;
    for (i, (t, truth, frame)) in frames.into_iter().enumerate() {
        let now = c.at(t);
        if i == 10 {
            let cfg = LocatorConfig::new(&c.camera, &new_map);
            let locator = Locator::new(new_map.clone(), &c.camera, cfg).unwrap();
            let line = c
                .node
                .replace_map(new_map.clone(), locator, version(2, new_map.fingerprint()));
            assert!(line.starts_with("map version 2 "), "{line}");
            assert_eq!(c.node.map_version().version, Some(2));
        }
        let out = c.node.image(now, t, frame, "camera");
        for p in poses(&out) {
            let off = (p.position[0] - truth[0]).hypot(p.position[1] - truth[1]);
            assert!(off < 0.05, "t {t}: {off:.3} m from the truth");
        }
        for o in out {
            if let Output::Hazard(m) = o {
                warnings.push((t, m.data));
            }
        }
        last = now;
    }
    // Every warning before the switch is the old note, every one after the new.
    assert!(warnings.iter().any(|(t, _)| *t >= switch_at), "{warnings:?}");
    for (t, text) in &warnings {
        let note = if *t < switch_at { "stairs ahead" } else { "wet floor" };
        assert!(
            text.starts_with(&format!("lamp 108 (corridor-07): {note}, ")),
            "{t}: {text}"
        );
    }
    // The registry lost since the last image: the version kept, said as a
    // warning.
    c.node.registry_link(RegistryLink::Lost {
        since: last,
        why: "its token is gone".into(),
    });
    let d = diagnostics(&c.node.tick(last + Duration::from_millis(1100), 9.0))
        .unwrap()
        .clone();
    assert_eq!(value(&d, "map version"), "2");
    assert_eq!(value(&d, "map version from stamp"), format!("{switch_at:.6}"));
    assert!(value(&d, "registry").contains("its version 2, kept"), "{d:?}");
    assert_eq!(d.level, DiagnosticStatus::WARN, "{d:?}");
    assert!(d.message.starts_with("registry not reachable for 1 s"), "{}", d.message);
}
