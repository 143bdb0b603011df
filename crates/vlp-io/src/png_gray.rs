//! A fast path for the PNG files cameras and the simulator write: 8- or
//! 16-bit grayscale, not interlaced. Decoding these is most of the cost of
//! locating a frame from a file, and most of that is inflating the image
//! data: libdeflate inflates it in one call into a buffer of the size the
//! header fixes, the rows are unfiltered where they lie (Sub and Up rows
//! sixteen bytes at a time; 8-bit Average and Paeth rows sixteen rows at a
//! time, as a diagonal front: `wavefront`), and that
//! buffer becomes the 8-bit frame's; [`recycle`] gives it back for the
//! next frame decoded on the same thread. Every chunk's CRC and the zlib
//! header are checked; the inflated data's Adler-32 is not recomputed (the
//! CRCs already cover every compressed byte; the `png` crate skips it by
//! default too). A frame of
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
    // The inflated data (filter bytes and rows) go into this thread's
    // spare buffer, are unfiltered where they lie, and the buffer becomes
    // the frame's: no second 3 MB buffer, no pass zeroing one. A caller
    // that hands frames back ([`recycle`]) has the same buffer reused.
    let mut buf = SPARE.take();
    let out = inflate_and_unfilter(deflate, &mut buf, raw_len, stride, bpp);
    let result = match out {
        Err(e) => Err(e),
        Ok(()) if depth == 8 => match Image::from_vec(w, h, buf) {
            Ok(img) => return Some(Ok(Frame::Gray8(img))),
            Err(e) => return Some(Err(e.to_string())),
        },
        Ok(()) => {
            let pixels = buf.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
            Image::from_vec(w, h, pixels)
                .map(Frame::Gray16)
                .map_err(|e| e.to_string())
        }
    };
    SPARE.set(buf);
    Some(result)
}

/// Inflates `deflate` into `buf` (which must come to `raw_len` bytes) and
/// undoes the row filters in place, leaving `buf` the image's rows.
fn inflate_and_unfilter(
    deflate: &[u8],
    buf: &mut Vec<u8>,
    raw_len: usize,
    stride: usize,
    bpp: usize,
) -> Result<(), String> {
    // A recycled buffer already has its length: only a new one is zeroed.
    buf.resize(raw_len, 0);
    let mut inflater = libdeflater::Decompressor::new();
    match inflater.deflate_decompress(deflate, buf) {
        Ok(n) if n == raw_len => {}
        Ok(n) => return Err(format!("image data holds {n} bytes, the header says {raw_len}")),
        Err(e) => return Err(format!("image data cannot be inflated: {e:?}")),
    }
    unfilter(buf, stride, bpp)?;
    buf.truncate(raw_len - raw_len / (stride + 1));
    Ok(())
}

thread_local! {
    static SPARE: std::cell::Cell<Vec<u8>> = const { std::cell::Cell::new(Vec::new()) };
}

/// Gives a decoded frame's buffer back to this thread's PNG decoder, so
/// that the next frame decoded on this thread fills it instead of
/// allocating (and zeroing) one of its own. Only 8-bit frames are kept.
pub(crate) fn recycle(frame: Frame) {
    if let Frame::Gray8(img) = frame {
        let v = img.into_vec();
        // An unusually large frame does not stay resident afterwards.
        if v.capacity() <= crate::KEPT_BUFFER_MAX {
            SPARE.with(|spare| {
                let old = spare.take();
                spare.set(if v.capacity() >= old.capacity() { v } else { old });
            });
        }
    }
}

/// Undoes the PNG row filters in place: `buf` holds `(stride + 1) * h`
/// bytes (each row's filter type, then its bytes) and is left with the
/// `stride * h` image bytes at its start. Row `y` moves `y + 1` bytes
/// towards the start as it is unfiltered; each of its bytes (and each
/// 16-byte block) is read before the write of it lands, and nothing later
/// rows read is written, so one buffer serves as both.
fn unfilter(buf: &mut [u8], stride: usize, bpp: usize) -> Result<(), String> {
    let h = buf.len() / (stride + 1);
    #[cfg(target_arch = "x86_64")]
    let mut scratch: Option<crate::wavefront::Scratch> = None;
    let mut y = 0;
    while y < h {
        // Average and Paeth rows of 8-bit images: sixteen rows at once
        // (`wavefront`), whatever the filters of the others among them.
        #[cfg(target_arch = "x86_64")]
        if bpp == 1 {
            let band = crate::wavefront::BAND.min(h - y);
            let kinds = (y..y + band).map(|r| buf[r * (stride + 1)]);
            if kinds.clone().any(|k| k == 3 || k == 4) && kinds.clone().all(|k| k <= 4) {
                let s = scratch.get_or_insert_with(|| crate::wavefront::Scratch::new(stride));
                crate::wavefront::unfilter_band(buf, y, band, stride, s);
                y += band;
                continue;
            }
        }
        let dst = y * stride;
        let (done, rest) = buf.split_at_mut(dst);
        // `rest` starts with this row's destination; its source, after the
        // filter byte, starts `shift` bytes on.
        let shift = y + 1;
        let kind = rest[y];
        let prev: &[u8] = if y == 0 { &[] } else { &done[dst - stride..] };
        match (kind, prev.is_empty()) {
            (0, _) => rest.copy_within(shift..shift + stride, 0),
            (1, _) => sub_row(rest, shift, stride, bpp),
            (2, true) => rest.copy_within(shift..shift + stride, 0),
            (2, false) => up_row(rest, shift, prev),
            (3, _) => {
                for i in 0..stride {
                    let left = if i >= bpp { u16::from(rest[i - bpp]) } else { 0 };
                    let up = prev.get(i).map_or(0, |&p| u16::from(p));
                    rest[i] = rest[shift + i].wrapping_add(((left + up) / 2) as u8);
                }
            }
            (4, _) => {
                for i in 0..stride {
                    let up = prev.get(i).copied().unwrap_or(0);
                    let (a, c) = if i >= bpp {
                        (rest[i - bpp], prev.get(i - bpp).copied().unwrap_or(0))
                    } else {
                        (0, 0)
                    };
                    rest[i] = rest[shift + i].wrapping_add(paeth(a, up, c));
                }
            }
            (k, _) => return Err(format!("row {y} has filter type {k} (0 to 4 exist)")),
        }
        y += 1;
    }
    Ok(())
}

/// Undoes the Up filter of a row in place: the row's filtered bytes start
/// at `row[shift..]`, its unfiltered bytes (each plus the one above it, in
/// `prev`) go to `row[..prev.len()]`. Sixteen at a time through a copy, so
/// that the overlap of source and destination does not keep the adds
/// from being vector ones.
fn up_row(row: &mut [u8], shift: usize, prev: &[u8]) {
    let n = prev.len();
    let mut at = 0;
    while at + 16 <= n {
        let (Some(src), Some(up)) = (row.get(shift + at..shift + at + 16), prev.get(at..at + 16)) else {
            break;
        };
        let mut block = [0u8; 16];
        for ((b, &s), &u) in block.iter_mut().zip(src).zip(up) {
            *b = s.wrapping_add(u);
        }
        row[at..at + 16].copy_from_slice(&block);
        at += 16;
    }
    for i in at..n {
        row[i] = row[shift + i].wrapping_add(prev[i]);
    }
}

/// Undoes the Sub filter of a row of `bpp`-byte samples (1 or 2) in place:
/// the row's `n` filtered bytes start at `row[shift..]` and its unfiltered
/// bytes go to `row[..n]`. Each byte is itself plus the one `bpp` before
/// it, a running sum. On x86-64 sixteen bytes at a time: their prefix sum
/// in three or four shifted vector adds, plus the total of the bytes before
/// them, which is the only dependency from one block to the next (one
/// add). A byte at a time is bound at one store per byte; this takes half
/// the time on the seed's frames.
fn sub_row(row: &mut [u8], shift: usize, n: usize, bpp: usize) {
    #[cfg(target_arch = "x86_64")]
    let done = sub_row_sse2(row, shift, n, bpp);
    #[cfg(not(target_arch = "x86_64"))]
    let done = 0;
    for i in done..n {
        let left = if i >= bpp { row[i - bpp] } else { 0 };
        row[i] = row[shift + i].wrapping_add(left);
    }
}

/// The vector part of [`sub_row`]: the whole 16-byte blocks, returning how
/// many bytes it unfiltered.
#[cfg(target_arch = "x86_64")]
fn sub_row_sse2(row: &mut [u8], shift: usize, n: usize, bpp: usize) -> usize {
    use safe_arch::{
        add_i8_m128i, byte_shl_imm_u128_m128i, load_unaligned_m128i, m128i, shuffle_ai_f32_all_m128i,
        shuffle_ai_i16_h64all_m128i, store_unaligned_m128i, unpack_high_i8_m128i,
    };
    let mut carry = m128i::default();
    let blocks = n / 16;
    for k in 0..blocks {
        let at = 16 * k;
        let Some(Ok(s)) = row.get(shift + at..shift + at + 16).map(<[u8; 16]>::try_from) else {
            return at;
        };
        let mut v = load_unaligned_m128i(&s);
        if bpp == 1 {
            v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<1>(v));
        }
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<2>(v));
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<4>(v));
        v = add_i8_m128i(v, byte_shl_imm_u128_m128i::<8>(v));
        // The block's own total (its last sample) in every sample's place.
        let last = if bpp == 1 { unpack_high_i8_m128i(v, v) } else { v };
        let total = shuffle_ai_f32_all_m128i::<0xFF>(shuffle_ai_i16_h64all_m128i::<0xFF>(last));
        let mut o = [0u8; 16];
        store_unaligned_m128i(&mut o, add_i8_m128i(v, carry));
        // The source block is read: the store may overwrite it.
        row[at..at + 16].copy_from_slice(&o);
        carry = add_i8_m128i(carry, total);
    }
    blocks * 16
}

pub(crate) fn paeth(a: u8, b: u8, c: u8) -> u8 {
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
        // Rows are unfiltered in place, each moved back by its index plus
        // one: wide images (source and destination overlap), tall ones
        // (they stop overlapping), and rows not a whole number of blocks.
        for (w, h) in [(67u32, 41u32), (5, 40), (16, 3), (33, 70), (1, 1)] {
            each_filter_matches(w, h);
        }
    }

    fn each_filter_matches(w: u32, h: u32) {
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
                panic!("8-bit {filter:?}, {w}x{h}")
            };
            assert_eq!(img.as_slice(), &g8[..], "8-bit, {filter:?}, {w}x{h}");
            // A recycled buffer (of another size) gives the same pixels.
            recycle(Frame::Gray8(img));
            let Some(Ok(Frame::Gray8(again))) = decode(&png) else {
                panic!("8-bit {filter:?}, {w}x{h}, recycled")
            };
            assert_eq!(again.as_slice(), &g8[..], "8-bit, {filter:?}, {w}x{h}, recycled");
            let g16 = pattern((2 * w * h) as usize);
            let png = encode(&g16, w, h, ExtendedColorType::L16, filter);
            let Some(Ok(Frame::Gray16(img))) = decode(&png) else {
                panic!("16-bit {filter:?}")
            };
            // The encoder takes 16-bit samples in native byte order.
            let expected: Vec<u16> = g16.chunks_exact(2).map(|b| u16::from_ne_bytes([b[0], b[1]])).collect();
            assert_eq!(img.as_slice(), &expected[..], "16-bit, {filter:?}, {w}x{h}");
        }
    }

    #[test]
    fn sub_rows_of_every_length_match_a_running_sum() {
        let src = pattern(300);
        for bpp in [1, 2] {
            for n in 0..=src.len() {
                let mut expected = src[..n].to_vec();
                for i in bpp..n {
                    expected[i] = expected[i].wrapping_add(expected[i - bpp]);
                }
                // In place, the source `shift` bytes after the destination:
                // overlapping it (shifts below n) or not.
                for shift in [1, 2, 15, 16, 17, 333] {
                    let mut row = vec![0xA5u8; shift];
                    row.extend_from_slice(&src[..n]);
                    sub_row(&mut row, shift, n, bpp);
                    assert_eq!(row[..n], expected[..], "{n} bytes, {bpp} per sample, shifted {shift}");
                }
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
        // Larger and smaller images in turn, a damaged one between, each
        // split into 1 to 5 chunks: each decodes to its own pixels.
        let images: Vec<(Vec<u8>, Vec<u8>)> = [(67u32, 41u32), (9, 5), (130, 77)]
            .iter()
            .map(|&(w, h)| {
                let g8 = pattern((w * h) as usize);
                let png = encode(&g8, w, h, ExtendedColorType::L8, FilterType::Adaptive);
                (g8, png)
            })
            .collect();
        for round in 0..2 {
            for (g8, png) in &images {
                for parts in [1, 2, 5, 3] {
                    let split = rechunk(png, parts, |_| {});
                    let Some(Ok(Frame::Gray8(img))) = decode(&split) else {
                        panic!("{parts} IDAT chunks")
                    };
                    assert_eq!(img.as_slice(), &g8[..], "{parts} IDAT chunks, round {round}");
                }
                let damaged = rechunk(png, 4, |d| d.truncate(d.len() / 2));
                assert!(matches!(decode(&damaged), Some(Err(_))), "half the image data decoded");
            }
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
