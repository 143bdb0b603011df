//! The plant's registry over Zenoh with a 10 000-lamp coded plant map
//! (100 x 100 lamps 0.75 m apart, 14-bit IDs): the registry opened on a
//! new state folder (the map checked for the seed's camera and written),
//! the map fetched by a client (a query, the 1.2 MB record over the link,
//! parsed and validated into a map), and a hazard note set (checked,
//! persisted, answered and published). Over loopback on explicit
//! `127.0.0.1` endpoints: run it in a private network namespace,
//! `unshare -n sh -c 'ip link set lo up && cargo bench -p vlp-bench
//! --features registry --bench registry'`.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use vlp_core::{CameraInfo, Lamp, LampMap};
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
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
