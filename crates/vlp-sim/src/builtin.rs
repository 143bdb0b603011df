//! The built-in scenarios: the seed paper's platform and a plant corridor.
//!
//! The seed's platform (its Table I): a 1.46 x 1.46 m square under three
//! lamps at (0.13, 1.59, 2.85), (1.59, 1.59, 2.85) and (1.59, 0.13, 2.85) m,
//! a 2048 x 1536 rolling-shutter camera with 3.2 um pixels and a 0.02 ms
//! exposure. The seed does not give the lens, the lamp size or the tones; we
//! take a 3.5 mm lens (1100 px, about 86 x 70 degrees), wide enough that two
//! lamps are in view from every grid point at every heading, 0.15 m lamps,
//! tones far apart in frequency, and the camera's optical centre 0.25 m
//! above the floor (a TurtleBot3 with the camera on top).

use std::f64::consts::PI;

use vlp_core::{Lamp, LampMap};

use crate::lamp::RadianceProfile;
use crate::scenario::{
    CameraSpec, FloorSpec, Heading, ImuSpec, Installation, LampInstallation, OdometrySpec, ScenarioSpec, Trajectory,
};
use crate::sensor::SensorConfig;

/// The built-ins: name and one line about each.
pub const BUILTINS: &[(&str, &str)] = &[
    (
        "paper-grid",
        "the seed's 432 measurements: 6 x 6 grid, 12 random headings at each point",
    ),
    (
        "paper-rotation",
        "12 frames of the robot turning on the spot by 30 degrees at the platform centre, its camera 9.4 mm off the turning axis (rotation calibration)",
    ),
    (
        "paper-dispersion",
        "24 frames at the platform centre (0.86, 0.86) at random headings (dispersion calibration)",
    ),
    (
        "corridor",
        "a 40 m plant corridor with 16 lamps and a dark stretch; the robot drives through it (about 36 m at 1 m/s, 10 frames a second)",
    ),
    (
        "coded-plant",
        "220 coded lamps (OOK-1 frames, 8-bit IDs) 0.75 m apart over a 15 x 8 m hall, the seed's camera; 10 x 5 points, 2 random headings each",
    ),
    (
        "real-lamps",
        "a plant ceiling of real lamps, 2.6 to 6 m above the camera: diffuse, flat, LED-array and frosted disks, panels and linear fixtures, their drivers off their tones by up to 90 % of the map's tolerance, a defocused lens, 16-bit frames; 7 x 5 points, 3 random headings each",
    ),
    (
        "paper-grid-diffuse",
        "the seed's grid under diffuse lamps that glow past their rims, a lens 1.2 px out of focus, 16-bit frames, the focal length and distortion a little further off, the lamps' tones off by up to 90 % of the map's tolerance",
    ),
    (
        "sparse-corridor",
        "a 45 m corridor whose lamps are 4 m apart at 3 m, with an 8 m stretch where none is in view; the robot drives it at 0.8 m/s with its wheel odometry (1 % long, a turn-rate bias), the camera 0.15 m ahead of the wheels",
    ),
    (
        "ramps",
        "a 30 m plant passage over ramps of +3 and -2 degrees and a floor that rolls the robot by up to 1 degree; lamps 2.4 m apart at 3.2 m, driven at 0.75 m/s with wheel odometry and an IMU (roll and pitch to 0.05 degrees, its yaw 30 degrees off and drifting)",
    ),
    (
        "paper-survey",
        "a survey drive under the seed's platform: a lawnmower of 4 lanes 0.4 m apart at 0.2 m/s with wheel odometry (1 % long, a turn-rate bias), the same installation as paper-grid",
    ),
    (
        "corridor-survey",
        "a survey drive along the corridor: out and back on two lanes 0.6 m apart at 1 m/s with wheel odometry and an IMU (its yaw drifting), the same installation as corridor",
    ),
];

/// Height of the camera's optical centre in the paper scenarios, metres.
pub const PAPER_CAMERA_HEIGHT: f64 = 0.25;
/// Where the camera's optical centre sits relative to the robot's turning
/// axis, `[forward, left]`, metres: 8 mm ahead of and 5 mm to the right of
/// the midpoint of the wheels. Turning on the spot, the camera circles the
/// axis at this radius.
pub const PAPER_LEVER_ARM: [f64; 2] = [0.008, -0.005];
/// The platform centre, where the calibration recordings are made.
pub const PAPER_CENTRE: [f64; 2] = [0.86, 0.86];

/// The seed's camera as its nominal file would describe it.
pub fn paper_camera() -> CameraSpec {
    CameraSpec {
        name: "mindvision_ub300".into(),
        width: 2048,
        height: 1536,
        fx: 1100.0,
        fy: 1100.0,
        cx: 1023.5,
        cy: 767.5,
        distortion: [-0.08, 0.012, 0.0, 0.0, 0.0],
        line_time: 1.85e-5,
        exposure_time: 2.0e-5,
    }
}

/// The seed's three lamps.
pub fn paper_map() -> LampMap {
    let mut lamps = vec![
        Lamp::tone(1, [0.13, 1.59, 2.85], 0.15, 2000.0, 0.5),
        Lamp::tone(2, [1.59, 1.59, 2.85], 0.15, 3000.0, 0.35),
        Lamp::tone(3, [1.59, 0.13, 2.85], 0.15, 4500.0, 0.65),
    ];
    for (l, mac) in lamps
        .iter_mut()
        .zip(["C0:4A:00:00:00:01", "C0:4A:00:00:00:02", "C0:4A:00:00:00:03"])
    {
        l.name = Some(format!("LED{}", l.id));
        l.mac = mac.parse().ok();
    }
    // Three fixed, valid lamps: validation cannot fail.
    LampMap::new(lamps).unwrap_or_else(|_| unreachable!("the built-in map is valid"))
}

/// A real installation of the seed's platform: a principal point about
/// 20 px off, a 0.3 degree mount tilt, a 0.2 % focal-length error, a lens a
/// little less distorting than its nominal coefficients, lamps a few
/// millimetres from where the map says, 5 % apart in brightness, their
/// crystal-timed tones 0.02 % and their duty cycles 0.3 % off nominal.
/// The three paper scenarios are recordings of one installation: they share
/// its seed, so their lamps are off by the same amounts.
pub fn paper_installation() -> Installation {
    Installation {
        seed: Some(1),
        principal_point_offset_px: [17.0, -11.0],
        mount_rotation: [0.0035, -0.0035, 0.0],
        focal_length_error: 0.002,
        distortion_error: [0.002, -0.001, 0.0, 0.0, 0.0],
        lamp_position_sigma: 0.003,
        lamp_height_sigma: 0.002,
        lamp_brightness_sigma: 0.05,
        lamp_frequency_sigma: 2e-4,
        lamp_duty_sigma: 0.003,
        ..Installation::default()
    }
}

fn paper(name: &str, description: &str, seed: u64, trajectory: Trajectory) -> ScenarioSpec {
    ScenarioSpec {
        name: name.into(),
        description: description.into(),
        seed,
        frame_rate: 10.0,
        camera: paper_camera(),
        installation: paper_installation(),
        sensor: SensorConfig::realistic(),
        trajectory,
        odometry: None,
        floor: None,
        imu: None,
        map: paper_map(),
    }
}

/// A plant other than the seed's platform: the seed's camera, sensor and
/// kind of installation errors, but its own lamps' errors (drawn from the
/// scenario's seed), 10 frames a second.
fn other_plant(name: &str, description: &str, seed: u64, map: LampMap, trajectory: Trajectory) -> ScenarioSpec {
    let seed_platform = paper(name, description, seed, trajectory);
    ScenarioSpec {
        installation: Installation {
            seed: None,
            ..seed_platform.installation
        },
        map,
        ..seed_platform
    }
}

fn corridor() -> ScenarioSpec {
    // Lamps down the middle of a 2.4 m wide corridor, 2.2 m apart, with a
    // 7 m stretch without lamps (a stairwell) where fewer than two are seen.
    let mut lamps = Vec::new();
    let xs = (0..8)
        .map(|k| 2.2 * f64::from(k))
        .chain((0..8).map(|k| 22.4 + 2.2 * f64::from(k)));
    for (k, x) in xs.enumerate() {
        let id = 101 + k as u16;
        let frequency = 1000.0 + 600.0 * k as f64;
        let duty = [0.3, 0.5, 0.7][k % 3];
        let mut lamp = Lamp::tone(id, [x, 1.2, 3.2], 0.2, frequency, duty);
        lamp.name = Some(format!("corridor-{k:02}"));
        if k == 7 {
            lamp.hazard = Some("stairs ahead".into());
        }
        lamps.push(lamp);
    }
    let map = LampMap::new(lamps).unwrap_or_else(|_| unreachable!("the built-in map is valid"));
    other_plant(
        "corridor",
        BUILTINS[3].1,
        4,
        map,
        Trajectory::Path {
            waypoints: vec![
                [0.5, 1.2],
                [6.0, 0.8],
                [12.0, 1.6],
                [18.0, 1.2],
                [24.0, 0.8],
                [30.0, 1.6],
                [36.0, 1.2],
            ],
            z: PAPER_CAMERA_HEIGHT,
            speed: 1.0,
            yaw_offset: 0.0,
        },
    )
}

/// Lamps 0.2 m across along a corridor at `x` (each of `xs`), `[y, z]`,
/// ids from `first_id`, tones from 1 kHz up by `step_hz`, duty cycles 0.3,
/// 0.5 and 0.7 in turn, named `name-NN`.
fn lamps_in_a_row(first_id: u16, xs: &[f64], [y, z]: [f64; 2], step_hz: f64, name: &str) -> LampMap {
    let lamps = xs
        .iter()
        .enumerate()
        .map(|(k, &x)| {
            let frequency = 1000.0 + step_hz * k as f64;
            let mut lamp = Lamp::tone(first_id + k as u16, [x, y, z], 0.2, frequency, [0.3, 0.5, 0.7][k % 3]);
            lamp.name = Some(format!("{name}-{k:02}"));
            lamp
        })
        .collect();
    LampMap::new(lamps).unwrap_or_else(|_| unreachable!("the built-in map is valid"))
}

/// The wheels of the built-in robots with odometry: 1 % long, a turn-rate
/// bias of 2 mrad/s, small random walks, the camera 0.15 m ahead.
fn robot_wheels() -> OdometrySpec {
    OdometrySpec {
        rate: 50.0,
        scale_error: 0.01,
        yaw_rate_bias: 0.002,
        distance_noise: 0.002,
        yaw_noise: 0.002,
        camera_offset: [0.15, 0.0],
    }
}

/// A corridor lit sparsely, driven by a robot with wheel odometry: lamps
/// 4 m apart at 3 m (one in view most of the time, two at times), then a
/// 13 m gap (about 8 m of travel with no lamp in view), then four more.
fn sparse_corridor() -> ScenarioSpec {
    let xs = [0.0, 4.0, 8.0, 12.0, 16.0, 20.0, 33.0, 37.0, 41.0, 45.0];
    let map = lamps_in_a_row(201, &xs, [1.2, 3.0], 550.0, "sparse");
    let mut spec = other_plant(
        "sparse-corridor",
        BUILTINS[7].1,
        8,
        map,
        Trajectory::Path {
            waypoints: vec![[0.5, 1.2], [10.0, 0.9], [20.0, 1.5], [30.0, 1.1], [44.0, 1.2]],
            z: PAPER_CAMERA_HEIGHT,
            speed: 0.8,
            yaw_offset: 0.0,
        },
    );
    spec.odometry = Some(robot_wheels());
    spec
}

/// A passage over ramps, the robot with wheels and an IMU: lamps 2.4 m
/// apart at 3.2 m (two in view), a 6 m ramp up at 3 degrees, level, a 6 m
/// ramp down at 2 degrees, and a floor that rolls the robot by a degree
/// every 4 m. A 3 degree tilt under lamps 2.6 m above the camera moves
/// their images as a 14 cm move would.
fn ramps() -> ScenarioSpec {
    let xs: Vec<f64> = (0..14).map(|k| 2.4 * f64::from(k)).collect();
    let map = lamps_in_a_row(301, &xs, [1.0, 3.2], 450.0, "ramps");
    let mut spec = other_plant(
        "ramps",
        BUILTINS[8].1,
        9,
        map,
        Trajectory::Path {
            waypoints: vec![[0.5, 1.0], [10.0, 1.3], [20.0, 0.7], [30.5, 1.0]],
            z: PAPER_CAMERA_HEIGHT,
            speed: 0.75,
            yaw_offset: 0.0,
        },
    );
    spec.odometry = Some(robot_wheels());
    spec.floor = Some(FloorSpec {
        ramps: vec![[6.0, 6.0, 3.0], [18.0, 6.0, -2.0]],
        roll_deg: 1.0,
        roll_wavelength_m: 4.0,
    });
    spec.imu = Some(ImuSpec {
        rate: 100.0,
        tilt_noise_deg: 0.05,
        yaw_offset_deg: 30.0,
        yaw_drift_deg_s: 0.01,
        yaw_walk_deg_per_sqrt_s: 0.0,
    });
    spec
}

/// More lamps than tones: 220 lamps, each sending its ID in an OOK-1 frame
/// (8 bits, 29 chips at 21 000 chips/s, 2.6 rows a chip for the seed's
/// camera), 0.25 m across so that a lamp's image (about 105 rows from the
/// seed's camera height) holds a whole frame (75 rows).
fn coded_plant() -> ScenarioSpec {
    let mut lamps = Vec::new();
    for j in 0..11 {
        for i in 0..20 {
            let id = 1 + (20 * j + i) as u16;
            let position = [0.75 * f64::from(i), 0.75 * f64::from(j), 2.85];
            lamps.push(Lamp::coded(id, position, 0.25, 21_000.0, 8));
        }
    }
    let map = LampMap::new(lamps).unwrap_or_else(|_| unreachable!("the built-in map is valid"));
    other_plant(
        "coded-plant",
        BUILTINS[4].1,
        5,
        map,
        Trajectory::Grid {
            x: [0.5, 13.8],
            y: [0.5, 7.0],
            nx: 10,
            ny: 5,
            frames_per_point: 2,
            z: PAPER_CAMERA_HEIGHT,
            yaw: Heading::Random("random".into()),
        },
    )
}

/// Real lamps under one ceiling: every radiance profile and both shapes,
/// 2.6 to 6 m above the camera (each at least 2 stripe periods tall in its
/// image), tones spread so that no two tolerance bands overlap; the
/// installation is otherwise perfect, so that what is measured is the
/// lamps' effect.
fn real_lamps() -> ScenarioSpec {
    use RadianceProfile::{Diffuse, Flat, LedArray, Panel};
    let z = PAPER_CAMERA_HEIGHT;
    // (id, [x, y], height above the camera, shape, profile, frequency, duty)
    type Row = (
        u16,
        [f64; 2],
        f64,
        Option<([f64; 2], f64)>,
        f64,
        RadianceProfile,
        f64,
        f64,
    );
    let rows: [Row; 12] = [
        (1, [0.0, 0.0], 2.6, None, 0.15, Diffuse, 2000.0, 0.5),
        (2, [2.0, 0.0], 2.6, None, 0.15, Flat, 2600.0, 0.35),
        (3, [4.0, 0.0], 3.5, None, 0.2, LedArray, 3400.0, 0.6),
        (4, [6.0, 0.0], 4.5, Some(([0.6, 0.6], 0.0)), 0.0, Panel, 1500.0, 0.5),
        (5, [0.0, 2.0], 3.0, Some(([1.2, 0.15], 0.3)), 0.0, Diffuse, 4200.0, 0.45),
        (6, [2.0, 2.0], 6.0, Some(([0.6, 0.3], 1.0)), 0.0, LedArray, 5200.0, 0.4),
        (7, [4.0, 2.0], 4.0, None, 0.3, Panel, 3000.0, 0.7),
        (8, [6.0, 2.0], 6.0, None, 0.25, Diffuse, 6000.0, 0.5),
        (9, [0.0, 4.0], 2.6, Some(([0.6, 0.15], 1.2)), 0.0, Flat, 2300.0, 0.65),
        (10, [2.0, 4.0], 3.0, None, 0.15, Diffuse, 4800.0, 0.3),
        (11, [4.0, 4.0], 2.6, None, 0.15, LedArray, 3800.0, 0.45),
        (12, [6.0, 4.0], 5.0, Some(([1.2, 0.3], -0.5)), 0.0, Panel, 2000.0, 0.3),
    ];
    let mut lamps = Vec::new();
    let mut own = Vec::new();
    for (id, [x, y], above, rect, diameter, profile, f, duty) in rows {
        let position = [x, y, z + above];
        let mut lamp = match rect {
            Some((size, yaw)) => Lamp::rectangle(id, position, size, yaw, f, duty),
            None => Lamp::tone(id, position, diameter, f, duty),
        };
        lamp.name = Some(format!("real-{id:02}"));
        lamps.push(lamp);
        own.push(LampInstallation {
            id,
            profile: Some(profile),
            frequency_offset: None,
            duty_offset: None,
            fault: None,
        });
    }
    let map = LampMap::new(lamps).unwrap_or_else(|_| unreachable!("the built-in map is valid"));
    let mut sensor = SensorConfig::realistic();
    sensor.defocus_px = 1.2;
    sensor.bit_depth = 16;
    sensor.lamp_level = 0.9;
    ScenarioSpec {
        name: "real-lamps".into(),
        description: BUILTINS[5].1.into(),
        seed: 6,
        frame_rate: 10.0,
        camera: paper_camera(),
        installation: Installation {
            seed: Some(6),
            lamp_brightness_sigma: 0.05,
            lamp_tone_offset: 0.9,
            lamps: own,
            ..Installation::default()
        },
        sensor,
        trajectory: Trajectory::Grid {
            x: [0.0, 6.0],
            y: [0.0, 4.0],
            nx: 7,
            ny: 5,
            frames_per_point: 3,
            z,
            yaw: Heading::Random("random".into()),
        },
        odometry: None,
        floor: None,
        imu: None,
        map,
    }
}

/// The seed's grid, harder: diffuse lamps, defocus, 16 bits, and the lens
/// further from its nominal file.
fn paper_grid_diffuse() -> ScenarioSpec {
    let mut spec = builtin("paper-grid").unwrap_or_else(|| unreachable!("a built-in"));
    spec.name = "paper-grid-diffuse".into();
    spec.description = BUILTINS[6].1.into();
    spec.installation.lamp_profile = RadianceProfile::Diffuse;
    spec.installation.lamp_tone_offset = 0.9;
    spec.installation.focal_length_error = 0.004;
    spec.installation.distortion_error = [0.004, -0.002, 0.0, 0.0, 0.0];
    spec.sensor.defocus_px = 1.2;
    spec.sensor.bit_depth = 16;
    spec
}

/// A survey drive under the seed's platform: a lawnmower over the grid's
/// square, its lanes along x, at a TurtleBot's 0.2 m/s, with the wheels'
/// odometry (the camera on the platform's lever arm). It shares the
/// installation of the grid (its seed), so a map surveyed from it can be
/// scored on `paper-grid`.
fn paper_survey() -> ScenarioSpec {
    let lanes = [0.25, 0.65, 1.05, 1.45];
    let mut waypoints = Vec::new();
    for (k, y) in lanes.iter().enumerate() {
        let (a, b) = if k % 2 == 0 { (0.25, 1.45) } else { (1.45, 0.25) };
        waypoints.push([a, *y]);
        waypoints.push([b, *y]);
    }
    let mut spec = paper(
        "paper-survey",
        BUILTINS[9].1,
        10,
        Trajectory::Path {
            waypoints,
            z: PAPER_CAMERA_HEIGHT,
            speed: 0.2,
            yaw_offset: 0.0,
        },
    );
    spec.odometry = Some(OdometrySpec {
        camera_offset: PAPER_LEVER_ARM,
        ..robot_wheels()
    });
    spec
}

/// A survey drive along the corridor: out on one lane, a U-turn at the far
/// end, back on another, with the wheels' odometry; the corridor's lamps
/// and installation (its seed), so that a surveyed map can be scored on
/// `corridor`.
fn corridor_survey() -> ScenarioSpec {
    let mut spec = corridor();
    spec.name = "corridor-survey".into();
    spec.description = BUILTINS[10].1.into();
    spec.installation.seed = Some(spec.seed);
    spec.seed = 11;
    spec.trajectory = Trajectory::Path {
        waypoints: vec![
            [0.5, 0.9],
            [18.0, 0.9],
            [35.5, 0.9],
            [36.3, 1.2],
            [35.5, 1.5],
            [18.0, 1.5],
            [0.5, 1.5],
        ],
        z: PAPER_CAMERA_HEIGHT,
        speed: 1.0,
        yaw_offset: 0.0,
    };
    spec.odometry = Some(robot_wheels());
    spec.imu = Some(ImuSpec {
        rate: 100.0,
        tilt_noise_deg: 0.05,
        yaw_offset_deg: 30.0,
        yaw_drift_deg_s: 0.01,
        // A MEMS gyro's angle random walk, 0.3 degrees per root hour.
        yaw_walk_deg_per_sqrt_s: 0.005,
    });
    spec
}

/// A built-in scenario by name.
pub fn builtin(name: &str) -> Option<ScenarioSpec> {
    let half = 1.46 / 12.0;
    Some(match name {
        "paper-grid" => paper(
            name,
            BUILTINS[0].1,
            1,
            Trajectory::Grid {
                x: [0.13 + half, 1.59 - half],
                y: [0.13 + half, 1.59 - half],
                nx: 6,
                ny: 6,
                frames_per_point: 12,
                z: PAPER_CAMERA_HEIGHT,
                yaw: Heading::Random("random".into()),
            },
        ),
        "paper-rotation" => paper(
            name,
            BUILTINS[1].1,
            2,
            Trajectory::Rotation {
                at: PAPER_CENTRE,
                z: PAPER_CAMERA_HEIGHT,
                yaw_start: 0.0,
                yaw_step: PI / 6.0,
                count: 12,
                lever_arm: PAPER_LEVER_ARM,
            },
        ),
        "paper-dispersion" => paper(
            name,
            BUILTINS[2].1,
            3,
            Trajectory::Dispersion {
                at: PAPER_CENTRE,
                z: PAPER_CAMERA_HEIGHT,
                count: 24,
            },
        ),
        "corridor" => corridor(),
        "coded-plant" => coded_plant(),
        "real-lamps" => real_lamps(),
        "paper-grid-diffuse" => paper_grid_diffuse(),
        "sparse-corridor" => sparse_corridor(),
        "ramps" => ramps(),
        "paper-survey" => paper_survey(),
        "corridor-survey" => corridor_survey(),
        _ => return None,
    })
}
