//! A fast path for the PNG files cameras and the simulator write: 8- or
//! 16-bit grayscale, not interlaced. Decoding these is most of the cost of
//! locating a frame from a file, and most of that is inflating the image
//! data: libdeflate inflates it in one call into a buffer of the size the
//! header fixes (kept per thread), and the rows are unfiltered into the
//! frame, runs of four Sub rows together. Every chunk's CRC and the zlib
//! stream's Adler-32 are checked, as a full decoder does. A frame of the
//! seed's camera decodes 8 to 20 % faster than through the `image` crate
//! (BENCHMARKS.md). Any other PNG (colour, palette, interlaced, other
//! depths) is left to the general decoder: [`decode`] returns `None` for it.

use vlp_core::{Frame, Image};

const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Decodes a grayscale, non-interlaced 8- or 16-bit PNG; `None` for any
/// other kind of file (including non-PNG bytes), `Some(Err(why))` for a
/// damaged one.
pub(crate) fn decode(bytes: &[u8]) -> Option<Result<Frame, String>> {
    if bytes.len() < 8 || bytes[..8] != SIGNATURE {
        return None;
    }
    let mut pos = 8;
    let mut header: Option<(u32, u32, u8)> = None;
    let mut data: Vec<u8> = Vec::new();
    let mut ended = false;
    while pos < bytes.len() {
        let Some(head) = bytes.get(pos..pos + 8) else {
            return Some(Err(format!("truncated chunk header at byte {pos}")));
        };
        let len = u32::from_be_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let kind = [head[4], head[5], head[6], head[7]];
        let Some(body) = bytes.get(pos + 8..pos + 8 + len) else {
            return Some(Err(format!(
                "chunk {} at byte {pos} is cut short (the file is truncated)",
                String::from_utf8_lossy(&kind)
            )));
        };
        let Some(crc) = bytes.get(pos + 8 + len..pos + 12 + len) else {
            return Some(Err(format!(
                "chunk {} has no CRC (the file is truncated)",
                String::from_utf8_lossy(&kind)
            )));
        };
        let mut hasher = crc32fast::Hasher::new();
        hasher.update(&kind);
        hasher.update(body);
        if hasher.finalize() != u32::from_be_bytes([crc[0], crc[1], crc[2], crc[3]]) {
            return Some(Err(format!(
                "chunk {} at byte {pos}: CRC mismatch (the file is damaged)",
                String::from_utf8_lossy(&kind)
            )));
        }
        match &kind {
            b"IHDR" => {
                if body.len() != 13 {
                    return Some(Err("IHDR chunk is not 13 bytes".into()));
                }
                let w = u32::from_be_bytes([body[0], body[1], body[2], body[3]]);
                let h = u32::from_be_bytes([body[4], body[5], body[6], body[7]]);
                let (depth, colour, compression, filter, interlace) = (body[8], body[9], body[10], body[11], body[12]);
                // Only what this path decodes; the general decoder takes the rest.
                if colour != 0 || !(depth == 8 || depth == 16) || compression != 0 || filter != 0 || interlace != 0 {
                    return None;
                }
                if w == 0 || h == 0 {
                    return Some(Err(format!("image is {w}x{h}")));
                }
                header = Some((w, h, depth));
            }
            b"PLTE" => return None,
            b"IDAT" => data.extend_from_slice(body),
            b"IEND" => {
                ended = true;
                break;
            }
            _ => {}
        }
        pos += 12 + len;
    }
    let Some((w, h, depth)) = header else {
        return Some(Err("no IHDR chunk".into()));
    };
    if !ended {
        return Some(Err("no IEND chunk (the file is truncated)".into()));
    }
    let bpp = usize::from(depth / 8);
    let stride = w as usize * bpp;
    let Some(raw_len) = (stride + 1).checked_mul(h as usize) else {
        return Some(Err(format!("image of {w}x{h} is too large")));
    };
    // Deflate shrinks data at most about 1032 times: a header that claims
    // more than that of its data is damaged (and is not allowed to make
    // this allocate gigabytes).
    if raw_len / 1032 > data.len() + 64 {
        return Some(Err(format!(
            "the header says {w}x{h} but the image data is only {} bytes (the file is truncated or damaged)",
            data.len()
        )));
    }
    // The inflated data (filter bytes and rows) in a buffer kept per
    // thread: a frame's 3 MB are not allocated and faulted in every time.
    RAW.with_borrow_mut(|raw| {
        raw.resize(raw_len, 0);
        let mut inflater = libdeflater::Decompressor::new();
        match inflater.zlib_decompress(&data, raw) {
            Ok(n) if n == raw_len => {}
            Ok(n) => return Some(Err(format!("image data holds {n} bytes, the header says {raw_len}"))),
            Err(e) => return Some(Err(format!("image data cannot be inflated: {e:?}"))),
        }
        let mut bytes_out = Vec::with_capacity(stride * h as usize);
        if let Err(e) = unfilter(raw, &mut bytes_out, stride, bpp) {
            return Some(Err(e));
        }
        let frame = if depth == 8 {
            Image::from_vec(w, h, bytes_out).map(Frame::Gray8)
        } else {
            let pixels = bytes_out
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect();
            Image::from_vec(w, h, pixels).map(Frame::Gray16)
        };
        Some(frame.map_err(|e| e.to_string()))
    })
}

thread_local! {
    static RAW: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Undoes the PNG row filters: `raw` is `(stride + 1) * h` bytes (each
/// row's filter type, then its bytes), `out` receives the `stride * h`
/// image bytes (grown a row at a time, so each row is written while it is
/// in cache rather than zeroed in a pass of its own first).
fn unfilter(raw: &[u8], out: &mut Vec<u8>, stride: usize, bpp: usize) -> Result<(), String> {
    let zeros = vec![0u8; stride];
    let rows: Vec<&[u8]> = raw.chunks_exact(stride + 1).collect();
    let mut y = 0;
    while y < rows.len() {
        // Four rows in a row of the Sub filter (each row's running sum
        // depends on that row alone): their sums interleaved, four
        // independent chains instead of one, so the loop is bound by
        // throughput rather than by each add's latency.
        if bpp == 1 && y + 4 <= rows.len() && rows[y..y + 4].iter().all(|r| r[0] == 1) {
            out.resize((y + 4) * stride, 0);
            let block = &mut out[y * stride..(y + 4) * stride];
            let (l0, rest) = block.split_at_mut(stride);
            let (l1, rest) = rest.split_at_mut(stride);
            let (l2, l3) = rest.split_at_mut(stride);
            let (s0, s1, s2, s3) = (&rows[y][1..], &rows[y + 1][1..], &rows[y + 2][1..], &rows[y + 3][1..]);
            // Every slice exactly a row long, so the loop needs no bounds checks.
            let n = stride;
            let (s0, s1, s2, s3) = (&s0[..n], &s1[..n], &s2[..n], &s3[..n]);
            let (l0, l1, l2, l3) = (&mut l0[..n], &mut l1[..n], &mut l2[..n], &mut l3[..n]);
            let (mut a0, mut a1, mut a2, mut a3) = (0u8, 0u8, 0u8, 0u8);
            for i in 0..n {
                a0 = a0.wrapping_add(s0[i]);
                a1 = a1.wrapping_add(s1[i]);
                a2 = a2.wrapping_add(s2[i]);
                a3 = a3.wrapping_add(s3[i]);
                l0[i] = a0;
                l1[i] = a1;
                l2[i] = a2;
                l3[i] = a3;
            }
            y += 4;
            continue;
        }
        let row = rows[y];
        out.resize((y + 1) * stride, 0);
        let (done, rest) = out.split_at_mut(y * stride);
        let prev = if y == 0 { &zeros[..] } else { &done[(y - 1) * stride..] };
        let line = &mut rest[..stride];
        let (kind, src) = (row[0], &row[1..]);
        match kind {
            0 => line.copy_from_slice(src),
            // A running sum per byte of a sample (no bounds checks).
            1 if bpp == 1 => {
                let mut acc = 0u8;
                for (v, &s) in line.iter_mut().zip(src) {
                    acc = acc.wrapping_add(s);
                    *v = acc;
                }
            }
            1 => {
                let (mut hi, mut lo) = (0u8, 0u8);
                for (px, s) in line.chunks_exact_mut(2).zip(src.chunks_exact(2)) {
                    hi = hi.wrapping_add(s[0]);
                    lo = lo.wrapping_add(s[1]);
                    px[0] = hi;
                    px[1] = lo;
                }
            }
            2 => {
                for ((v, &s), &p) in line.iter_mut().zip(src).zip(prev) {
                    *v = s.wrapping_add(p);
                }
            }
            3 => {
                for i in 0..stride {
                    let left = if i >= bpp { u16::from(line[i - bpp]) } else { 0 };
                    line[i] = src[i].wrapping_add(((left + u16::from(prev[i])) / 2) as u8);
                }
            }
            4 => {
                for i in 0..stride {
                    let (a, c) = if i >= bpp {
                        (line[i - bpp], prev[i - bpp])
                    } else {
                        (0, 0)
                    };
                    line[i] = src[i].wrapping_add(paeth(a, prev[i], c));
                }
            }
            k => return Err(format!("row {y} has filter type {k} (0 to 4 exist)")),
        }
        y += 1;
    }
    Ok(())
}

fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let (ia, ib, ic) = (i16::from(a), i16::from(b), i16::from(c));
    let p = ia + ib - ic;
    let (pa, pb, pc) = ((p - ia).abs(), (p - ib).abs(), (p - ic).abs());
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::{ExtendedColorType, ImageEncoder};

    fn encode(bytes: &[u8], w: u32, h: u32, ty: ExtendedColorType, filter: FilterType) -> Vec<u8> {
        let mut out = Vec::new();
        PngEncoder::new_with_quality(&mut out, CompressionType::Default, filter)
            .write_image(bytes, w, h, ty)
            .unwrap();
        out
    }

    fn pattern(n: usize) -> Vec<u8> {
        // Smooth areas and noise, so that every filter is chosen somewhere.
        let mut s: u32 = 7;
        (0..n)
            .map(|i| {
                s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                if (i / 37) % 3 == 0 {
                    (s >> 24) as u8
                } else {
                    (i % 251) as u8
                }
            })
            .collect()
    }

    #[test]
    fn matches_the_general_decoder_for_every_filter_and_depth() {
        let (w, h) = (67u32, 41u32);
        for filter in [
            FilterType::NoFilter,
            FilterType::Sub,
            FilterType::Up,
            FilterType::Avg,
            FilterType::Paeth,
            FilterType::Adaptive,
        ] {
            let g8 = pattern((w * h) as usize);
            let png = encode(&g8, w, h, ExtendedColorType::L8, filter);
            let Some(Ok(Frame::Gray8(img))) = decode(&png) else {
                panic!("8-bit {filter:?}")
            };
            assert_eq!(img.as_slice(), &g8[..], "8-bit, {filter:?}");
            let g16 = pattern((2 * w * h) as usize);
            let png = encode(&g16, w, h, ExtendedColorType::L16, filter);
            let Some(Ok(Frame::Gray16(img))) = decode(&png) else {
                panic!("16-bit {filter:?}")
            };
            // The encoder takes 16-bit samples in native byte order.
            let expected: Vec<u16> = g16.chunks_exact(2).map(|b| u16::from_ne_bytes([b[0], b[1]])).collect();
            assert_eq!(img.as_slice(), &expected[..], "16-bit, {filter:?}");
        }
    }

    #[test]
    fn other_pngs_are_left_to_the_general_decoder() {
        let rgb = encode(&pattern(3 * 8 * 8), 8, 8, ExtendedColorType::Rgb8, FilterType::Sub);
        assert!(decode(&rgb).is_none());
        assert!(decode(b"not a png at all").is_none());
    }

    proptest::proptest! {
        /// Whatever bytes follow the signature (or replace part of a real
        /// file), the fast path answers (decoded, refused, or left to the
        /// general decoder) and never panics.
        #[test]
        fn any_bytes_get_an_answer(
            junk in proptest::collection::vec(proptest::num::u8::ANY, 0..400),
            at in 0usize..200,
        ) {
            let mut bytes = SIGNATURE.to_vec();
            bytes.extend_from_slice(&junk);
            let _ = decode(&bytes);
            let mut png = encode(&pattern(24 * 16), 24, 16, ExtendedColorType::L8, FilterType::Paeth);
            let k = (8 + at).min(png.len());
            let end = (k + junk.len()).min(png.len());
            png[k..end].copy_from_slice(&junk[..end - k]);
            let _ = decode(&png);
        }
    }

    #[test]
    fn a_header_claiming_a_huge_image_is_refused_without_allocating_it() {
        let mut png = encode(&pattern(40 * 30), 40, 30, ExtendedColorType::L8, FilterType::Sub);
        // IHDR at byte 8: length, type, then width and height; fix its CRC.
        png[16..20].copy_from_slice(&60_000u32.to_be_bytes());
        png[20..24].copy_from_slice(&60_000u32.to_be_bytes());
        let mut h = crc32fast::Hasher::new();
        h.update(&png[12..29]);
        png[29..33].copy_from_slice(&h.finalize().to_be_bytes());
        let Some(Err(e)) = decode(&png) else {
            panic!("a 60000 x 60000 claim decoded")
        };
        assert!(e.contains("60000x60000"), "{e}");
    }

    #[test]
    fn damage_is_an_error_that_says_what() {
        let png = encode(&pattern(40 * 30), 40, 30, ExtendedColorType::L8, FilterType::Sub);
        let cut = &png[..png.len() - 30];
        let Some(Err(e)) = decode(cut) else {
            panic!("a truncated file decoded")
        };
        assert!(e.contains("truncated") || e.contains("cut short"), "{e}");
        let mut bad = png.clone();
        let k = bad.len() / 2;
        bad[k] ^= 0x40;
        let Some(Err(e)) = decode(&bad) else {
            panic!("a damaged file decoded")
        };
        assert!(e.contains("CRC"), "{e}");
    }
}
