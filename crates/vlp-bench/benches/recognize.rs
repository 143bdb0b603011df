//! Cost of recognising one lamp region: the proximity method and a trained
//! model, on regions of the packed hall (32 lamps) detected in simulated
//! windows.
#![allow(clippy::unwrap_used, missing_docs)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use vlp_recognize::{FitConfig, LedClassifier, Proximity, ProximityConfig, Trained, TrainedModel};
use vlp_train::{SampleConfig, simulate_samples};

fn bench(c: &mut Criterion) {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = vlp_sim::ScenarioSpec::load(root.join("examples/scenarios/hall-32-packed-tones.toml"))
        .unwrap()
        .resolve()
        .unwrap();
    let map = sc.spec.map.clone();
    let mut cfg = SampleConfig::at_height(0.3);
    cfg.samples_per_lamp = 80;
    let (samples, _) = simulate_samples(&map, &sc.camera, &cfg).unwrap();
    let model = TrainedModel::fit(&map, &sc.camera, &samples, &FitConfig::default(), vec![]).unwrap();
    let trained = Trained::new(model, &sc.camera);
    let proximity = Proximity::new(&map, &sc.camera, ProximityConfig::default()).unwrap();
    // Regions to classify: those of a few rendered hall frames.
    let mut renderer = vlp_sim::Renderer::new(sc.renderer.clone()).unwrap();
    let mut detector = vlp_vision::Detector::new(
        vlp_vision::DetectorConfig::for_camera(&sc.camera, Some(&map)),
        vlp_geom::CameraModel::from_info(&sc.camera),
    )
    .unwrap();
    let mut regions = Vec::new();
    for spec in sc.frames.iter().take(4) {
        let (img, _) = renderer.render(spec).unwrap();
        regions.extend(detector.detect(&img.to_gray8_saturating()).unwrap().regions);
    }
    let mut g = c.benchmark_group("recognise one region (hall, 32 lamps)");
    g.bench_function("trained (40 trees)", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % regions.len();
            black_box(trained.classify(black_box(&regions[k])))
        });
    });
    g.bench_function("proximity", |b| {
        let mut k = 0;
        b.iter(|| {
            k = (k + 1) % regions.len();
            black_box(proximity.classify(black_box(&regions[k])))
        });
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
