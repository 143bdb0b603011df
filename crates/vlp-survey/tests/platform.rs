//! Surveys of simulated sightings: the seed's platform (three lamps 2.6 m
//! above the camera) with lamps 1 and 3 as controls and lamp 2 placed a
//! few millimetres from where the map says; a corridor of 16 lamps in a
//! line off by centimetres, one of them by 0.3 m, its two ends controls.
//! The sightings are the exact rays plus noise of the detector's size
//! (0.1 px at 1100 px), the odometry's steps 1 % long with random walks
//! of 2 mm and 2 mrad per root metre; the starts are the odometry's dead
//! reckoning.
#![allow(clippy::unwrap_used, clippy::print_stdout)]

use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use vlp_core::{Lamp, LampMap};
use vlp_survey::{OdometryLink, Sighting, SurveyConfig, SurveyFrame, survey};

const CAMERA_HEIGHT: f64 = 0.25;

/// Frames along `path` (x, y, yaw of the camera) seeing the `truth` lamps
/// within `reach` metres horizontally; the odometry links between
/// consecutive frames; the starts dead-reckoned from the first pose.
fn drive(truth: &LampMap, path: &[[f64; 3]], reach: f64, seed: u64) -> (Vec<SurveyFrame>, Vec<OdometryLink>) {
    drive_seen_by(truth, path, reach, seed, |ray| ray)
}

/// [`drive`], each exact level ray seen through `camera` (an uncalibrated
/// one's tilt and principal point) before the noise.
fn drive_seen_by(
    truth: &LampMap,
    path: &[[f64; 3]],
    reach: f64,
    seed: u64,
    camera: impl Fn(Vector2<f64>) -> Vector2<f64>,
) -> (Vec<SurveyFrame>, Vec<OdometryLink>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let ray_noise = Normal::new(0.0, 0.1 / 1100.0).unwrap();
    let step_noise = Normal::new(0.0, 1.0).unwrap();
    let mut frames: Vec<SurveyFrame> = Vec::new();
    let mut links = Vec::new();
    let mut start = path[0];
    for (i, p) in path.iter().enumerate() {
        if i > 0 {
            let q = path[i - 1];
            let (s, c) = q[2].sin_cos();
            let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
            let dist = dx.hypot(dy);
            // 1 % long, and random walks of 2 mm and 2 mrad per root metre
            // (the simulator's sparse corridor's wheels).
            let walk = 0.002 * dist.sqrt();
            let fwd = (c * dx + s * dy) * 1.01 + walk * step_noise.sample(&mut rng);
            let left = (-s * dx + c * dy) * 1.01 + walk * step_noise.sample(&mut rng);
            let turn = (p[2] - q[2]) + walk * step_noise.sample(&mut rng);
            links.push(OdometryLink {
                from: i - 1,
                to: i,
                step: [fwd, left, turn],
                sigma: [walk, walk, walk],
                dt_s: 0.1,
            });
            let (s0, c0) = start[2].sin_cos();
            start = [
                start[0] + c0 * fwd - s0 * left,
                start[1] + s0 * fwd + c0 * left,
                start[2] + turn,
            ];
        }
        let (s, c) = p[2].sin_cos();
        let sightings = truth
            .lamps()
            .iter()
            .filter(|l| (l.position[0] - p[0]).hypot(l.position[1] - p[1]) <= reach)
            .map(|l| {
                let d = Vector2::new(l.position[0] - p[0], l.position[1] - p[1]);
                let h = l.position[2] - CAMERA_HEIGHT;
                let ray = camera(Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y) / h);
                Sighting {
                    lamp: l.id,
                    level_ray: [ray.x + ray_noise.sample(&mut rng), ray.y + ray_noise.sample(&mut rng)],
                    ray_sigma: 0.1 / 1100.0,
                }
            })
            .collect();
        frames.push(SurveyFrame { start, sightings });
    }
    (frames, links)
}

fn moved(map: &LampMap, id: u16, by: [f64; 3]) -> LampMap {
    let lamps = map
        .lamps()
        .iter()
        .map(|l| {
            let mut l = l.clone();
            if l.id == id {
                l.position = (Vector3::from(l.position) + Vector3::from(by)).into();
            }
            l
        })
        .collect();
    LampMap::new(lamps).unwrap()
}

/// The seed's platform's three lamps.
fn platform() -> LampMap {
    LampMap::new(vec![
        Lamp::tone(1, [0.13, 1.59, 2.85], 0.15, 2000.0, 0.5),
        Lamp::tone(2, [1.59, 1.59, 2.85], 0.15, 3000.0, 0.35),
        Lamp::tone(3, [1.59, 0.13, 2.85], 0.15, 4500.0, 0.65),
    ])
    .unwrap()
}

/// The platform's survey: lamps 1 and 3 controls, the others' map 1 cm
/// off (sigma).
fn platform_config() -> SurveyConfig {
    SurveyConfig {
        camera_height_m: CAMERA_HEIGHT,
        lamp_sigma_m: 0.01,
        control: vec![1, 3],
        ..SurveyConfig::default()
    }
}

/// Where a survey put lamp 2 against the truth, and its sigmas.
fn lamp_2_error(s: &vlp_survey::Survey, truth: &LampMap) -> (Vector3<f64>, [f64; 3]) {
    let l2 = s.lamps.iter().find(|l| l.id == 2).unwrap();
    (
        Vector3::from(l2.position) - Vector3::from(truth.get(2).unwrap().position),
        l2.sigma,
    )
}

/// A lawnmower over the platform: 7 lanes 0.25 m apart, 0.05 m steps.
fn lawnmower() -> Vec<[f64; 3]> {
    let mut path = Vec::new();
    for lane in 0..7 {
        let y = 0.1 + 0.25 * f64::from(lane);
        let (yaw, xs): (f64, Vec<f64>) = if lane % 2 == 0 {
            (0.0, (0..30).map(|k| 0.05 * f64::from(k)).collect())
        } else {
            (
                std::f64::consts::PI,
                (0..30).rev().map(|k| 0.05 * f64::from(k)).collect(),
            )
        };
        path.extend(xs.into_iter().map(|x| [x, y, yaw]));
    }
    path
}

#[test]
fn the_platform_s_misplaced_lamp_is_found_within_a_millimetre() {
    let truth = platform();
    // The map says lamp 2 is 4, -3 and 6 mm from where it is.
    let nominal = moved(&truth, 2, [-0.004, 0.003, -0.006]);
    let path = lawnmower();
    let (frames, links) = drive(&truth, &path, 10.0, 7);
    let cfg = platform_config();
    let s = survey(&nominal, &frames, &links, &[], &cfg).unwrap();
    let l2 = s.lamps.iter().find(|l| l.id == 2).unwrap();
    let err = Vector3::from(l2.position) - Vector3::from(truth.get(2).unwrap().position);
    println!(
        "lamp 2: {:.2} mm horizontally, {:.2} mm vertically off, sigma {:?} mm; moved {:.1} mm; {} iterations, cost {:?}",
        1e3 * err.xy().norm(),
        1e3 * err.z.abs(),
        l2.sigma.map(|s| (s * 1e4).round() / 10.0),
        1e3 * l2.moved_m,
        s.iterations,
        s.cost
    );
    assert!(err.xy().norm() < 0.001 && err.z.abs() < 0.002, "{err:?}");
    // Its sigmas cover the error, and the controls stayed.
    assert!(
        err.x.abs() < 3.0 * l2.sigma[0] + 1e-4 && err.z.abs() < 3.0 * l2.sigma[2] + 1e-4,
        "{:?}",
        l2.sigma
    );
    assert!(s.lamps.iter().filter(|l| l.control).all(|l| l.moved_m == 0.0));
}

#[test]
fn an_uncalibrated_camera_s_tilt_and_principal_point_are_surveyed_with_the_lamps() {
    let truth = platform();
    let nominal = moved(&truth, 2, [-0.004, 0.003, -0.006]);
    // A camera tilted by 4 and -3 mrad about its axes, its principal point
    // 13 and -9 px off at 1100 px.
    let tilt = nalgebra::Rotation3::new(Vector3::new(0.004, -0.003, 0.0));
    let camera = |ray: Vector2<f64>| {
        let q = tilt * Vector3::new(ray.x, ray.y, 1.0);
        Vector2::new(q.x / q.z + 13.0 / 1100.0, q.y / q.z - 9.0 / 1100.0)
    };
    let (frames, links) = drive_seen_by(&truth, &lawnmower(), 10.0, 11, camera);
    let cfg = platform_config();
    let error = |s: &vlp_survey::Survey| lamp_2_error(s, &truth).0;
    // Taken for a calibrated camera, the drive bends lamp 2.
    let plain = survey(&nominal, &frames, &links, &[], &cfg).unwrap();
    let bent = error(&plain);
    // With the camera's vertical among the unknowns, it is found.
    let with = SurveyConfig { vertical: true, ..cfg };
    let s = survey(&nominal, &frames, &links, &[], &with).unwrap();
    let err = error(&s);
    println!(
        "lamp 2 off by {:.2} mm across, {:.2} mm in height (without the camera's vertical: {:.2}, {:.2}); vertical {:?} mrad",
        1e3 * err.xy().norm(),
        1e3 * err.z.abs(),
        1e3 * bent.xy().norm(),
        1e3 * bent.z.abs(),
        s.vertical_rad.map(|v| (v * 1e5).round() / 100.0)
    );
    assert!(err.xy().norm() < 0.001 && err.z.abs() < 0.002, "{err:?}");
    assert!(bent.norm() > 3.0 * err.norm(), "{bent:?} against {err:?}");
    // The offset and the tilt as seen (they trade a little with each other).
    let seen = camera(Vector2::zeros());
    let fitted = s.vertical_rad;
    assert!(
        (fitted[0] + fitted[3] - seen.x).abs() < 5e-4 && (fitted[1] - fitted[2] - seen.y).abs() < 5e-4,
        "{fitted:?} against the axis seen at {seen:?}"
    );
}

#[test]
fn a_rolling_floor_levelled_by_a_noisy_imu_and_each_frame_s_tilt_surveyed() {
    let truth = platform();
    let nominal = moved(&truth, 2, [-0.004, 0.003, -0.006]);
    // A floor that rolls and pitches the robot by up to 17 mrad (a
    // degree), and an IMU that reads it to 2 mrad (sigma).
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let imu_noise = Normal::new(0.0, 0.002).unwrap();
    let path = lawnmower();
    let floor: Vec<[f64; 2]> = path
        .iter()
        .map(|p| [0.017 * (p[0] * 4.0).sin(), 0.017 * (p[1] * 5.0).cos()])
        .collect();
    let left: Vec<[f64; 2]> = floor
        .iter()
        .map(|_| [imu_noise.sample(&mut rng), imu_noise.sample(&mut rng)])
        .collect();
    // The drive sees every lamp from every pose: frame `k`'s rays are the
    // three calls from the `3 k`-th on.
    let turn_by = |tilts: Vec<[f64; 2]>| {
        let call = std::cell::Cell::new(0usize);
        move |ray: Vector2<f64>| {
            let [a, b] = tilts[call.get() / 3];
            call.set(call.get() + 1);
            let q = nalgebra::Rotation3::new(Vector3::new(a, b, 0.0)) * Vector3::new(ray.x, ray.y, 1.0);
            Vector2::new(q.x / q.z, q.y / q.z)
        }
    };
    let cfg = platform_config();
    let error = |s: &vlp_survey::Survey| lamp_2_error(s, &truth);
    // Taken for level, the floor's tilt bends the survey.
    let (frames, links) = drive_seen_by(&truth, &path, 10.0, 13, turn_by(floor));
    let (bent, _) = error(&survey(&nominal, &frames, &links, &[], &cfg).unwrap());
    // Levelled by the IMU, what is left of each frame's tilt surveyed.
    let (frames, links) = drive_seen_by(&truth, &path, 10.0, 13, turn_by(left));
    let with = SurveyConfig {
        frame_tilt_sigma_rad: Some(0.002),
        ..cfg
    };
    let (err, sigma) = error(&survey(&nominal, &frames, &links, &[], &with).unwrap());
    println!(
        "lamp 2 off by {:.2} mm across, {:.2} mm in height, sigma {:?} mm (the floor taken for level: {:.2}, {:.2})",
        1e3 * err.xy().norm(),
        1e3 * err.z.abs(),
        sigma.map(|v| (v * 1e5).round() / 100.0),
        1e3 * bent.xy().norm(),
        1e3 * bent.z.abs(),
    );
    assert!(err.xy().norm() < 0.001 && err.z.abs() < 0.002, "{err:?}");
    assert!(bent.norm() > 3.0 * err.norm(), "{bent:?} against {err:?}");
    assert!(
        (0..3).all(|a| err[a].abs() < 3.0 * sigma[a]),
        "{err:?} against {sigma:?}"
    );
}

#[test]
fn a_corridor_lamp_entered_0_3_m_off_is_found_and_each_lamp_within_its_sigmas() {
    // 16 lamps 3 m apart at 3 m, the ends as controls; the map off by 3 cm
    // (sigma) horizontally and 2 cm vertically, lamp 9 by 0.3 m.
    let truth = LampMap::new(
        (0..16)
            .map(|k| {
                Lamp::tone(
                    100 + k,
                    [3.0 * f64::from(k), 1.2, 3.0],
                    0.2,
                    1000.0 + 150.0 * f64::from(k),
                    0.4,
                )
            })
            .collect(),
    )
    .unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let n = Normal::new(0.0, 1.0).unwrap();
    let lamps = truth
        .lamps()
        .iter()
        .map(|l| {
            let mut l = l.clone();
            if l.id != 100 && l.id != 115 {
                l.position[0] += 0.03 * n.sample(&mut rng);
                l.position[1] += 0.03 * n.sample(&mut rng);
                l.position[2] += 0.02 * n.sample(&mut rng);
            }
            if l.id == 109 {
                l.position[0] += 0.3;
            }
            l
        })
        .collect();
    let nominal = LampMap::new(lamps).unwrap();
    // Two passes along the corridor, 0.1 m steps, 0.3 m apart.
    let mut path: Vec<[f64; 3]> = (0..451).map(|k| [0.1 * f64::from(k), 1.05, 0.0]).collect();
    path.extend((0..451).rev().map(|k| [0.1 * f64::from(k), 1.35, std::f64::consts::PI]));
    let (frames, links) = drive(&truth, &path, 2.5, 11);
    let cfg = SurveyConfig {
        camera_height_m: CAMERA_HEIGHT,
        lamp_sigma_m: 0.03,
        control: vec![100, 115],
        ..SurveyConfig::default()
    };
    let s = survey(&nominal, &frames, &links, &[], &cfg).unwrap();
    // Along the corridor and in height every lamp is placed to a
    // millimetre; across it (y), lamps in one line are placed only as well
    // as the odometry's heading carries the drive from one end to the
    // other: there the survey must say how well, within 3 of its sigmas.
    let mut worst = [0.0f64; 3];
    for l in &s.lamps {
        let t = Vector3::from(truth.get(l.id).unwrap().position);
        let e = Vector3::from(l.position) - t;
        println!(
            "  lamp {}: dx {:.2} dy {:.2} dz {:.2} mm; sigma {:?} mm; moved {:.3} m",
            l.id,
            1e3 * e.x,
            1e3 * e.y,
            1e3 * e.z,
            l.sigma.map(|s| (s * 1e4).round() / 10.0),
            l.moved_m
        );
        for k in 0..3 {
            worst[k] = worst[k].max(e[k].abs());
            assert!(
                e[k].abs() <= 3.0 * l.sigma[k] + 1e-4,
                "lamp {}: axis {k} {:.2} mm off, sigma {:.2} mm",
                l.id,
                1e3 * e[k],
                1e3 * l.sigma[k]
            );
        }
    }
    let l9 = s.lamps.iter().find(|l| l.id == 109).unwrap();
    println!(
        "corridor: worst x {:.2} mm, y {:.2} mm, z {:.2} mm; lamp 109 moved {:.3} m; odometry scale {:.4} +- {:.4}; {} iterations",
        1e3 * worst[0],
        1e3 * worst[1],
        1e3 * worst[2],
        l9.moved_m,
        s.odometry_scale[0],
        s.odometry_scale[1],
        s.iterations
    );
    assert!(worst[0] < 0.003 && worst[2] < 0.005, "{worst:?}");
    // The wheels' 1 % found.
    assert!((s.odometry_scale[0] - 1.0 / 1.01).abs() < 3.0 * s.odometry_scale[1] + 1e-4);
    // The 0.3 m lamp is the one that moved most.
    let most = s.lamps.iter().max_by(|a, b| a.moved_m.total_cmp(&b.moved_m)).unwrap();
    assert_eq!(most.id, 109);
    assert!((l9.moved_m - 0.3).abs() < 0.1, "{}", l9.moved_m);
}

/// A lamp the drive sees from one place only: one ray fixes two of its
/// three coordinates, and along the ray only its prior holds it. It keeps
/// its prior there, with a sigma near the prior's, where a lamp seen from
/// many places has one of a fraction of a millimetre.
#[test]
fn a_lamp_seen_from_one_place_keeps_its_prior_and_says_so() {
    let truth = LampMap::new(vec![
        Lamp::tone(1, [0.13, 1.59, 2.85], 0.15, 2000.0, 0.5),
        Lamp::tone(2, [1.59, 1.59, 2.85], 0.15, 3000.0, 0.35),
        Lamp::tone(3, [1.59, 0.13, 2.85], 0.15, 4500.0, 0.65),
        Lamp::tone(4, [0.8, 3.6, 2.85], 0.15, 1500.0, 0.5),
    ])
    .unwrap();
    let nominal = moved(&truth, 4, [0.004, -0.003, 0.005]);
    // Along y under the platform; only the last frame sees lamp 4.
    let path: Vec<[f64; 3]> = (0..30).map(|k| [0.8, 0.1 + 0.05 * f64::from(k), 0.0]).collect();
    let (mut frames, links) = drive(&truth, &path, 2.5, 3);
    let last = frames.len() - 1;
    for f in &mut frames[..last] {
        f.sightings.retain(|s| s.lamp != 4);
    }
    assert!(frames[last].sightings.iter().any(|s| s.lamp == 4));
    let cfg = platform_config();
    let s = survey(&nominal, &frames, &links, &[], &cfg).unwrap();
    let l4 = s.lamps.iter().find(|l| l.id == 4).unwrap();
    let l2 = s.lamps.iter().find(|l| l.id == 2).unwrap();
    println!(
        "lamp 4: sigma {:?} m, sightings {}; lamp 2: sigma {:?} m",
        l4.sigma, l4.sightings, l2.sigma
    );
    assert_eq!(l4.sightings, 1);
    let worst = l4.sigma.iter().copied().fold(0.0, f64::max);
    assert!(worst > 0.005 && worst < 0.012, "{:?}", l4.sigma);
    assert!(l2.sigma.iter().all(|s| *s < 0.001), "{:?}", l2.sigma);
    // Not pulled away from its prior by more than it is off.
    assert!(l4.moved_m < 0.01, "{}", l4.moved_m);
}
