//! PNG decoding of a 2048 x 1536 8-bit frame: vlp-io's own decoder
//! against the maintained ones (`png`, `zune-png`, and the `image` crate,
//! vlp-io's general path), on every row filter a writer may choose.
//!
//! The frame is the seed platform's first grid frame, rendered here. It is
//! written as `vlp simulate` writes it (Sub rows, libdeflate level 3) and by the
//! `png` crate with each filter forced (None, Sub, Up, Average, Paeth) and
//! adaptively (a mix per row, as libpng's default and older OpenCV
//! versions write), at its balanced compression. Files written elsewhere
//! (cv2.imwrite, libpng) are added by naming them:
//! `VLP_BENCH_PNG=a.png:b.png cargo bench -p vlp-bench --bench png`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, missing_docs)]

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use vlp_core::Frame;
use vlp_sim::{Renderer, builtin};

fn frame() -> vlp_core::Gray8 {
    let sc = builtin("paper-grid").unwrap().resolve().unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    r.render(&sc.frames[0]).unwrap().0.to_gray8_saturating()
}

fn encode(img: &vlp_core::Gray8, filter: png::Filter) -> Vec<u8> {
    let mut out = Vec::new();
    let mut e = png::Encoder::new(&mut out, img.width(), img.height());
    e.set_color(png::ColorType::Grayscale);
    e.set_depth(png::BitDepth::Eight);
    e.set_compression(png::Compression::Balanced);
    e.set_filter(filter);
    let mut w = e.write_header().unwrap();
    w.write_image_data(img.as_slice()).unwrap();
    w.finish().unwrap();
    out
}

/// The file's image data (its IDAT chunks joined) without the zlib
/// wrapper: what every decoder must inflate.
fn deflate_stream(png: &[u8]) -> Vec<u8> {
    let (mut pos, mut data) = (8, Vec::new());
    while pos + 8 <= png.len() {
        let len = u32::from_be_bytes(png[pos..pos + 4].try_into().unwrap()) as usize;
        if &png[pos + 4..pos + 8] == b"IDAT" {
            data.extend_from_slice(&png[pos + 8..pos + 8 + len]);
        }
        pos += 12 + len;
    }
    data[2..data.len() - 4].to_vec()
}

fn decoders(c: &mut Criterion) {
    let img = frame();
    let mut files: Vec<(String, Vec<u8>)> = vec![(
        "vlp simulate (Sub, libdeflate level 3)".into(),
        vlp_io::encode_png8(&img, Path::new("f.png")).unwrap(),
    )];
    for (name, f) in [
        ("None", png::Filter::NoFilter),
        ("Sub", png::Filter::Sub),
        ("Up", png::Filter::Up),
        ("Average", png::Filter::Avg),
        ("Paeth", png::Filter::Paeth),
        ("adaptive", png::Filter::Adaptive),
    ] {
        files.push((format!("png crate, {name} rows"), encode(&img, f)));
    }
    for path in std::env::var("VLP_BENCH_PNG").unwrap_or_default().split(':') {
        if !path.is_empty() {
            files.push((path.to_owned(), std::fs::read(path).unwrap()));
        }
    }
    for (name, bytes) in &files {
        // Every decoder gives the same pixels.
        let Frame::Gray8(ours) = vlp_io::decode_frame(bytes, Path::new(name)).unwrap() else {
            panic!("{name}: not 8-bit")
        };
        let theirs = zune_png::PngDecoder::new(zune_core::bytestream::ZCursor::new(bytes))
            .decode_raw()
            .unwrap();
        assert_eq!(ours.as_slice(), &theirs[..], "{name}");
        let mut group = c.benchmark_group(format!("PNG 2048x1536 8-bit: {name}"));
        group.sample_size(30);
        group.bench_function("vlp-io", |b| {
            b.iter(|| vlp_io::recycle(vlp_io::decode_frame(bytes, Path::new(name)).unwrap()))
        });
        // The floor under vlp-io: inflating alone, into a buffer kept.
        let stream = deflate_stream(bytes);
        let mut inflated = vec![0u8; ours.as_slice().len() + ours.height() as usize];
        group.bench_function("inflating alone (libdeflate)", |b| {
            b.iter(|| {
                libdeflater::Decompressor::new()
                    .deflate_decompress(&stream, &mut inflated)
                    .unwrap()
            })
        });
        group.bench_function("zune-png", |b| {
            b.iter(|| {
                zune_png::PngDecoder::new(zune_core::bytestream::ZCursor::new(bytes))
                    .decode_raw()
                    .unwrap()
            })
        });
        let mut buf = vec![0u8; ours.as_slice().len()];
        group.bench_function("png", |b| {
            b.iter(|| {
                let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
                reader.next_frame(&mut buf).unwrap();
            })
        });
        group.bench_function("image", |b| b.iter(|| image::load_from_memory(bytes).unwrap()));
        group.finish();
    }
}

criterion_group!(benches, decoders);
criterion_main!(benches);
