//! Rendering cost of one frame of the seed's platform (2048 x 1536, 3
//! lamps, realistic sensor), on the calling thread.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use vlp_core::Gray16;
use vlp_sim::{Renderer, builtin};

fn render(c: &mut Criterion) {
    let mut group = c.benchmark_group("render");
    group.sample_size(20);
    for (label, no_noise) in [
        ("paper-grid frame, realistic sensor", false),
        ("paper-grid frame, noise off", true),
    ] {
        let mut spec = builtin("paper-grid").unwrap();
        if no_noise {
            spec.sensor = spec.sensor.without_noise();
        }
        let scenario = spec.resolve().unwrap();
        let mut renderer = Renderer::new(scenario.renderer.clone()).unwrap();
        let mut img = Gray16::new(0, 0);
        let frame = &scenario.frames[0];
        group.bench_function(label, |b| b.iter(|| renderer.render_into(frame, &mut img).unwrap()));
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
