//! The plant's registry over Zenoh with a 10 000-lamp coded plant map
//! (100 x 100 lamps 0.75 m apart, 14-bit IDs): the registry opened on a
//! new state folder (the map checked for the seed's camera and written),
//! the map fetched by a client (a query, the 1.2 MB record over the link,
//! parsed and validated into a map), and a hazard note set (checked,
//! persisted, answered and published). Then the lamp health of that plant
//! after a fleet has seen each lamp 30 times: one image's sightings
//! taken, and the health report made (its size and the kept state's are
//! printed). Over loopback on explicit
//! `127.0.0.1` endpoints: run it in a private network namespace,
//! `unshare -n sh -c 'ip link set lo up && cargo bench -p vlp-bench
//! --features registry --bench registry'`.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use vlp_core::{CameraInfo, Lamp, LampMap};
use vlp_registry::health::{HealthConfig, Monitor, SeenLamp, SightingsRecord};
use vlp_registry::service::{Client, Endpoints, Keys, Server};
use vlp_registry::store::{ChangeRequest, Registry};
use vlp_registry::{CheckConfig, Viewing};

fn plant() -> LampMap {
    let mut lamps = Vec::new();
    for j in 0..100u16 {
        for i in 0..100u16 {
            let position = [0.75 * f64::from(i), 0.75 * f64::from(j), 2.85];
            lamps.push(Lamp::coded(1 + 100 * j + i, position, 0.3, 21_000.0, 14));
        }
    }
    LampMap::new(lamps).unwrap()
}

fn bench(c: &mut Criterion) {
    let camera = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper/camera.yaml");
    let camera = CameraInfo::load(camera).unwrap();
    let check = CheckConfig {
        viewing: Viewing::new(&camera, 0.25),
        timer: vlp_lamp::Timer::BLE_SOC,
        hazards: Vec::new(),
    };
    let map = plant();
    let mut group = c.benchmark_group("registry of 10 000 lamps");
    group.sample_size(10);
    group.bench_function("open a new registry (check, persist)", |b| {
        b.iter_batched(
            || tempfile::tempdir().unwrap(),
            |dir| Registry::open(dir.path(), Some(map.clone()), check.clone(), 0.0).unwrap(),
            BatchSize::PerIteration,
        );
    });

    let state = tempfile::tempdir().unwrap();
    let registry = Registry::open(state.path(), Some(map.clone()), check, 0.0).unwrap();
    let keys = Keys::new("bench/registry").unwrap();
    let endpoint = "tcp/127.0.0.1:17490".to_owned();
    let serving = Endpoints {
        listen: vec![endpoint.clone()],
        ..Endpoints::default()
    };
    let mut server = Server::open(&serving, keys.clone(), registry).unwrap();
    std::thread::spawn(move || server.run(Some(Instant::now() + Duration::from_secs(600)), &mut |_| {}));
    let asking = Endpoints {
        connect: vec![endpoint],
        ..Endpoints::default()
    };
    let client = Client::open(&asking, keys, Duration::from_secs(10)).unwrap();
    let started = Instant::now();
    while client.map().is_err() {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "the registry never answered"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    group.bench_function("fetch the map (query, transfer, parse)", |b| {
        b.iter(|| client.map().unwrap().map("the registry's map").unwrap());
    });
    let mut n = 0u64;
    group.bench_function("set a hazard note (check, persist, answer)", |b| {
        b.iter(|| {
            n += 1;
            let reply = client
                .change(&ChangeRequest::SetHazard {
                    lamp: 5000,
                    note: Some(format!("spill {n}")),
                    if_version: None,
                })
                .unwrap();
            assert!(reply.accepted, "{}", reply.message);
        });
    });
    health(&mut group, &map);
    group.finish();
}

/// The sightings of an image taken under lamp `(i, j)` of the plant's
/// grid: the lamp and its eight neighbours seen, one further lamp missed.
fn sightings(robot: &str, stamp_s: f64, i: u16, j: u16) -> SightingsRecord {
    let id = |i: u16, j: u16| 1 + 100 * j.min(99) + i.min(99);
    let mut seen = Vec::new();
    for dj in 0..3u16 {
        for di in 0..3u16 {
            let (ii, jj) = ((i + di).saturating_sub(1), (j + dj).saturating_sub(1));
            if seen.iter().any(|s: &SeenLamp| s.id == id(ii, jj)) {
                continue;
            }
            seen.push(SeenLamp {
                id: id(ii, jj),
                named: true,
                frequency_hz: 21_000.0,
                frequency_sigma_hz: 100.0,
                duty: 0.5,
                duty_sigma: 0.01,
                level: 0.6 + 0.001 * f64::from(di + dj),
                saturated: false,
                clipped: false,
            });
        }
    }
    SightingsRecord {
        robot: robot.to_owned(),
        stamp_s,
        map_version: Some(1),
        camera_position: [0.75 * f64::from(i), 0.75 * f64::from(j), 0.25],
        seen,
        missed: vec![id(i + 2, j)],
    }
}

fn health(group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>, map: &LampMap) {
    let mut monitor = Monitor::new(map, HealthConfig::default()).unwrap();
    // Ten robots over the plant, each image under one lamp: every lamp is
    // seen about 30 times, by several robots.
    let mut t = 0.0;
    for pass in 0..4u16 {
        for j in 0..100u16 {
            for i in 0..100u16 {
                let robot = format!("/fleet/robot{}", (i + j + pass) % 10);
                t += 0.01;
                monitor.sightings(&sightings(&robot, t, i, j), 1.0e9 + t);
            }
        }
    }
    let report = monitor.report(1, 1.0e9 + t);
    let report_json = serde_json::to_vec(&report).unwrap();
    let state_json = serde_json::to_vec(&monitor.state()).unwrap();
    eprintln!(
        "health of {} lamps: report {:.2} MB as JSON, kept state {:.2} MB",
        report.lamps.len(),
        report_json.len() as f64 / 1e6,
        state_json.len() as f64 / 1e6
    );
    let mut k = 0u16;
    group.bench_function("take one image's sightings (9 seen, 1 missed)", |b| {
        b.iter(|| {
            k = (k + 1) % 10_000;
            t += 0.01;
            monitor.sightings(&sightings("/fleet/robot0", t, k % 100, k / 100), 1.0e9 + t)
        });
    });
    group.bench_function("make the health report", |b| {
        b.iter(|| monitor.report(1, 1.0e9 + t));
    });
    group.bench_function("the health report as JSON", |b| {
        b.iter(|| serde_json::to_vec(&report).unwrap());
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
