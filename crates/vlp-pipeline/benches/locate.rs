//! Cost of locating one decoded 2048 x 1536 frame of the seed's platform
//! (3 lamps, realistic sensor with radiation hits, 8-bit), per stage and in
//! total, on the calling thread; and the PNG decoding that precedes it.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use vlp_core::Frame;
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_sim::{Renderer, builtin};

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
    group.finish();
}

criterion_group!(benches, locate);
criterion_main!(benches);
