//! A fast path for the PNG files cameras and the simulator write: 8- or
//! 16-bit grayscale, not interlaced. Decoding these is most of the cost of
//! locating a frame from a file, and most of that is inflating the image
//! data: libdeflate inflates it in one call into a buffer of the size the
//! header fixes (kept per thread), and the rows are unfiltered into the
//! frame, Sub rows (the common filter of noisy images) sixteen bytes at a
//! time. Every chunk's CRC and the zlib header are checked; the inflated
//! data's Adler-32 is not recomputed (the CRCs already cover every
//! compressed byte; the `png` crate skips it by default too). A frame of
//! the seed's camera decodes about 30 % faster than through the `image`
//! crate (BENCHMARKS.md). Any other PNG (colour, palette, interlaced,
//! other depths) is left to the general decoder: [`decode`] returns `None`
//! for it.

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
    // The image data: borrowed while it is one IDAT chunk (as most
    // writers make it), gathered into `joined` only if there are more.
    let mut first: Option<&[u8]> = None;
    let mut joined: Vec<u8> = Vec::new();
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
            b"IDAT" => match first {
                None => first = Some(body),
                Some(one) => {
                    if joined.is_empty() {
                        joined.extend_from_slice(one);
                    }
                    joined.extend_from_slice(body);
                }
            },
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
    let data = if joined.is_empty() {
        first.unwrap_or_default()
    } else {
        &joined[..]
    };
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
    // The zlib wrapper: deflate, no preset dictionary, a valid check.
    // Its Adler-32 of the inflated data is not recomputed (a pass over the
    // frame): the chunk CRCs above already vouch for every compressed byte,
    // and the inflated length is checked; the `png` crate skips it too.
    let deflate = match data {
        [cmf, flg, rest @ ..] if rest.len() >= 4 => {
            if cmf & 0x0f != 8 || cmf >> 4 > 7 || (u16::from(*cmf) * 256 + u16::from(*flg)) % 31 != 0 {
                return Some(Err("image data is not a zlib stream (bad header)".into()));
            }
            if flg & 0x20 != 0 {
                return Some(Err("image data asks for a preset dictionary, which PNG forbids".into()));
            }
            &rest[..rest.len() - 4]
        }
        _ => return Some(Err(format!("image data is only {} bytes", data.len()))),
    };
    // The inflated data (filter bytes and rows) in a buffer kept per
    // thread: a frame's 3 MB are not allocated and faulted in every time.
    RAW.with_borrow_mut(|raw| {
        raw.resize(raw_len, 0);
        let mut inflater = libdeflater::Decompressor::new();
        match inflater.deflate_decompress(deflate, raw) {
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
        let row = rows[y];
        out.resize((y + 1) * stride, 0);
        let (done, rest) = out.split_at_mut(y * stride);
        let prev = if y == 0 { &zeros[..] } else { &done[(y - 1) * stride..] };
        let line = &mut rest[..stride];
        let (kind, src) = (row[0], &row[1..]);
        match kind {
            0 => line.copy_from_slice(src),
            // A running sum per byte of a sample (no bounds checks).
            1 => sub_row(line, src, bpp),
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

/// Undoes the Sub filter of a row of `bpp`-byte samples (1 or 2): each
/// byte plus the one `bpp` before it, a running sum. On x86-64 sixteen
/// bytes at a time: their prefix sum in three or four shifted vector adds,
/// plus the total of the bytes before them, which is the only dependency
/// from one block to the next (one add). A byte at a time is bound at one
/// store per byte; this takes half the time on the seed's frames.
fn sub_row(line: &mut [u8], src: &[u8], bpp: usize) {
    let n = line.len().min(src.len());
    #[cfg(target_arch = "x86_64")]
    let done = sub_row_sse2(&mut line[..n], &src[..n], bpp);
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    if done == 0 {
        line[..bpp.min(n)].copy_from_slice(&src[..bpp.min(n)]);
    }
    for i in done.max(bpp)..n {
        line[i] = src[i].wrapping_add(line[i - bpp]);
    }
}

/// The vector part of [`sub_row`]: the whole 16-byte blocks, returning how
/// many bytes it unfiltered.
#[cfg(target_arch = "x86_64")]
fn sub_row_sse2(line: &mut [u8], src: &[u8], bpp: usize) -> usize {
    use safe_arch::{
        add_i8_m128i, byte_shl_imm_u128_m128i, load_unaligned_m128i, m128i, shuffle_ai_f32_all_m128i,
        shuffle_ai_i16_h64all_m128i, store_unaligned_m128i, unpack_high_i8_m128i,
    };
    let mut carry = m128i::default();
    let mut blocks = 0;
    for (o, s) in line.chunks_exact_mut(16).zip(src.chunks_exact(16)) {
        let (Ok(o), Ok(s)) = (<&mut [u8; 16]>::try_from(o), <&[u8; 16]>::try_from(s)) else {
            break;
        };
        let mut v = load_unaligned_m128i(s);
        if bpp == 1 {
            v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<1>(v));
        }
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<2>(v));
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<4>(v));
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<8>(v));
        // The block's own total (its last sample) in every sample's place.
        let last = if bpp == 1 { unpack_high_i8_m128i(v, v) } else { v };
        let total = shuffle_ai_f32_all_m128i::<0xFF>(shuffle_ai_i16_h64all_m128i::<0xFF>(last));
        store_unaligned_m128i(o, add_i8_m128i(v, carry));
        carry = add_i8_m128i(carry, total);
        blocks += 1;
    }
    blocks * 16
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
    fn sub_rows_of_every_length_match_a_running_sum() {
        let src = pattern(300);
        for bpp in [1, 2] {
            for n in 0..=src.len() {
                let mut line = vec![0u8; n];
                sub_row(&mut line, &src[..n], bpp);
                let mut expected = src[..n].to_vec();
                for i in bpp..n {
                    expected[i] = expected[i].wrapping_add(expected[i - bpp]);
                }
                assert_eq!(line, expected, "{n} bytes, {bpp} per sample");
            }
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

    /// The file's chunks rebuilt with its image data split into `parts`
    /// IDAT chunks, and `edit` applied to the data first (CRCs recomputed).
    fn rechunk(png: &[u8], parts: usize, edit: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
        let mut chunks = Vec::new();
        let mut data = Vec::new();
        let mut pos = 8;
        while pos < png.len() {
            let len = u32::from_be_bytes(png[pos..pos + 4].try_into().unwrap()) as usize;
            let kind: [u8; 4] = png[pos + 4..pos + 8].try_into().unwrap();
            let body = png[pos + 8..pos + 8 + len].to_vec();
            if &kind == b"IDAT" {
                data.extend_from_slice(&body);
            } else {
                chunks.push((kind, body));
            }
            pos += 12 + len;
        }
        edit(&mut data);
        let mut out = png[..8].to_vec();
        let mut put = |kind: &[u8; 4], body: &[u8]| {
            out.extend_from_slice(&(body.len() as u32).to_be_bytes());
            out.extend_from_slice(kind);
            out.extend_from_slice(body);
            let mut h = crc32fast::Hasher::new();
            h.update(kind);
            h.update(body);
            out.extend_from_slice(&h.finalize().to_be_bytes());
        };
        let (ihdr, rest) = chunks.split_first().unwrap();
        put(&ihdr.0, &ihdr.1);
        for part in data.chunks(data.len().div_ceil(parts)) {
            put(b"IDAT", part);
        }
        for (kind, body) in rest {
            put(kind, body);
        }
        out
    }

    #[test]
    fn image_data_split_over_several_chunks_is_joined() {
        let g8 = pattern(67 * 41);
        let png = encode(&g8, 67, 41, ExtendedColorType::L8, FilterType::Adaptive);
        for parts in [1, 2, 5] {
            let split = rechunk(&png, parts, |_| {});
            let Some(Ok(Frame::Gray8(img))) = decode(&split) else {
                panic!("{parts} IDAT chunks")
            };
            assert_eq!(img.as_slice(), &g8[..], "{parts} IDAT chunks");
        }
    }

    #[test]
    fn a_bad_zlib_header_is_named() {
        let png = encode(&pattern(40 * 30), 40, 30, ExtendedColorType::L8, FilterType::Sub);
        let not_deflate = rechunk(&png, 1, |d| d[0] = (d[0] & 0xf0) | 0x07);
        let Some(Err(e)) = decode(&not_deflate) else {
            panic!("a stream that is not deflate decoded")
        };
        assert!(e.contains("zlib"), "{e}");
        let short = rechunk(&png, 1, |d| d.truncate(3));
        let Some(Err(e)) = decode(&short) else {
            panic!("three bytes of image data decoded")
        };
        assert!(e.contains("only 3 bytes"), "{e}");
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
