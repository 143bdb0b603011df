//! Cost of locating one decoded 2048 x 1536 frame of the seed's platform
//! (3 lamps, realistic sensor with radiation hits, 8-bit), per stage and in
//! total, on the calling thread; and the PNG decoding that precedes it.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use vlp_core::Frame;
use vlp_pipeline::{FrameMode, Locator, LocatorConfig, TrackingConfig, TrackingLocator};
use vlp_sim::{Renderer, ScenarioSpec, builtin};

fn frame() -> (Frame, Locator) {
    let mut spec = builtin("paper-grid").unwrap();
    spec.installation = Default::default();
    let scenario = spec.resolve().unwrap();
    let mut renderer = Renderer::new(scenario.renderer.clone()).unwrap();
    let (img, _) = renderer.render(&scenario.frames[200]).unwrap();
    let frame = Frame::Gray8(img.to_gray8_saturating());
    let cfg = LocatorConfig::new(&scenario.camera, &scenario.spec.map);
    let locator = Locator::new(scenario.spec.map.clone(), &scenario.camera, cfg).unwrap();
    (frame, locator)
}

fn locate(c: &mut Criterion) {
    let (frame, mut locator) = frame();
    let mut group = c.benchmark_group("locate");
    group.sample_size(30);
    group.bench_function("detection only, paper-grid frame", |b| {
        b.iter(|| locator.detect(&frame).unwrap())
    });
    group.bench_function("detection + recognition + positioning, paper-grid frame", |b| {
        b.iter(|| locator.locate(&frame).unwrap())
    });
    // Recognition and positioning alone, on the frame's detections.
    let det = locator.detect(&frame).unwrap();
    group.bench_function("recognition + positioning of its 3 lamp regions", |b| {
        b.iter(|| {
            locator
                .locate_detections(std::hint::black_box(&det), std::time::Duration::ZERO)
                .unwrap()
        })
    });
    // The physical floor: one pass over the frame's 3.1 MB (a sum of its
    // bytes, eight lanes wide so that the loop runs at memory speed).
    if let Frame::Gray8(img) = &frame {
        let bytes = img.as_slice();
        group.bench_function("floor: one pass over the frame's bytes", |b| {
            b.iter(|| {
                let mut lanes = [0u64; 8];
                for chunk in std::hint::black_box(bytes).chunks_exact(8) {
                    for (l, v) in lanes.iter_mut().zip(chunk) {
                        *l += u64::from(*v);
                    }
                }
                lanes.iter().sum::<u64>()
            })
        });
    }
    // What `vlp locate` adds per file: decoding the PNG `vlp simulate` writes.
    let Frame::Gray8(img) = &frame else { return };
    let path = std::path::Path::new("frame.png");
    let png = vlp_io::encode_png8(img, path).unwrap();
    group.bench_function("PNG decoding of that frame (vlp-io)", |b| {
        b.iter(|| vlp_io::decode_frame(&png, path).unwrap())
    });
    // As `vlp locate` decodes a sequence: each frame's buffer handed back.
    group.bench_function("the same, each frame recycled (vlp_io::recycle)", |b| {
        b.iter(|| vlp_io::recycle(vlp_io::decode_frame(&png, path).unwrap()))
    });
    // The general decoder vlp-io uses for other files, for comparison.
    group.bench_function("the same PNG through the image crate's decoder", |b| {
        b.iter(|| image::load_from_memory(&png).unwrap())
    });
    group.finish();
}

/// A tracked frame: the seed's platform driven in a loop at 0.3 m/s
/// (`examples/scenarios/paper-platform-slow-robot.toml`, 15 frames/s, three
/// lamps), its first 20 frames processed to start the tracks, then frame
/// 21 processed from that state (each iteration from a copy of it).
fn tracked(c: &mut Criterion) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/scenarios/paper-platform-slow-robot.toml"
    );
    let mut spec = ScenarioSpec::load(path).unwrap();
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let cfg = LocatorConfig::new(&sc.camera, &sc.spec.map);
    let locator = Locator::new(sc.spec.map.clone(), &sc.camera, cfg).unwrap();
    let mut tracking = TrackingLocator::new(locator, TrackingConfig::default()).unwrap();
    for f in &sc.frames[..21] {
        let (img, _) = renderer.render(f).unwrap();
        tracking.process(&Frame::Gray8(img.to_gray8_saturating()), f.t);
    }
    let next = &sc.frames[21];
    let (img, _) = renderer.render(next).unwrap();
    let frame = Frame::Gray8(img.to_gray8_saturating());
    let probe = tracking.clone().process(&frame, next.t);
    assert_eq!(probe.mode, FrameMode::Tracked, "frame 21 should be a tracked frame");
    let lamps = probe.result.as_ref().map(|l| l.leds.len()).unwrap_or(0);
    // The tracked frame's stages, from the locator's own timing (mean of
    // 200 runs): the tracking (prediction, CamShift, the windows' analysis,
    // identities confirmed) and the positioning.
    let (mut track_s, mut solve_s) = (0.0, 0.0);
    for _ in 0..200 {
        let out = tracking.clone().process(&frame, next.t);
        let timing = out.result.unwrap().timing;
        track_s += timing.detect.as_secs_f64() / 200.0;
        solve_s += timing.solve.as_secs_f64() / 200.0;
    }
    eprintln!(
        "tracked frame stages (mean of 200): tracking {:.1} us, positioning {:.1} us",
        track_s * 1e6,
        solve_s * 1e6
    );
    let mut group = c.benchmark_group("track");
    group.sample_size(50);
    group.bench_function(
        format!("tracked frame ({lamps} lamps): CamShift, windows, recognition confirmed, solve"),
        |b| {
            b.iter_batched(
                || tracking.clone(),
                |mut t| {
                    let out = t.process(std::hint::black_box(&frame), next.t);
                    (t, out)
                },
                criterion::BatchSize::LargeInput,
            )
        },
    );
    let mut fresh = tracking.clone();
    fresh.reset();
    group.bench_function("the same frame with a full detection (tracks reset)", |b| {
        b.iter_batched(
            || fresh.clone(),
            |mut t| {
                let out = t.process(std::hint::black_box(&frame), next.t);
                (t, out)
            },
            criterion::BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, locate, tracked);
criterion_main!(benches);
