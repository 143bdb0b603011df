//! PNG's Average and Paeth filters undone for 8-bit grayscale, sixteen
//! rows at a time. Each byte of such a row depends on the byte left of it
//! (already unfiltered), so a row cannot be done sixteen bytes at a time
//! as Sub and Up rows are: a byte at a time it is bound by that chain,
//! about 8 ms (Average) to 22 ms (Paeth) a 2048 x 1536 frame. But a byte
//! needs only its left, upper and upper-left neighbours: row `y + k` at
//! column `t - k` can be done at step `t` together with row `y` at column
//! `t`. Sixteen rows advance as one diagonal front, one vector step a
//! column: a lane's left neighbour is its own previous step, its upper one
//! the previous step of the lane above (a one-byte shift), its upper-left
//! the step before that. The rows' bytes are brought into that diagonal
//! order and back by a skewed 16 x 16 transpose. Every lane computes all
//! five filters and keeps its own row's, so one band may mix them (libpng
//! and OpenCV choose per row).

use safe_arch::{
    add_i8_m128i, add_saturating_u8_m128i, average_u8_m128i, bitand_m128i, bitandnot_m128i, bitor_m128i, bitxor_m128i,
    byte_shl_imm_u128_m128i, cmp_eq_mask_i8_m128i, load_unaligned_m128i, m128i, max_u8_m128i, min_u8_m128i,
    set_splat_i8_m128i, store_unaligned_m128i, sub_i8_m128i, unpack_high_i8_m128i, unpack_low_i8_m128i,
};

/// Rows a band holds: the vector's lanes.
pub(crate) const BAND: usize = 16;

/// Padding around each scratch row: the skewed loads and stores reach up
/// to 15 bytes before column 0 and 31 past the last column.
const PAD: usize = 16;

/// Scratch for [`unfilter_band`], made once per image.
pub(crate) struct Scratch {
    width: usize,
    rows_in: Vec<u8>,
    rows_out: Vec<u8>,
    above: Vec<u8>,
}

impl Scratch {
    pub(crate) fn new(stride: usize) -> Self {
        let width = stride + 3 * PAD;
        Self {
            width,
            rows_in: vec![0; BAND * width],
            rows_out: vec![0; BAND * width],
            above: vec![0; width],
        }
    }
}

/// 16 x 16 bytes transposed: `m[r]` byte `c` goes to `m[c]` byte `r`. Four
/// rounds of one interleave, each rotating the bits of (row, column) by
/// one.
fn transpose(m: [m128i; 16]) -> [m128i; 16] {
    let mut x = m;
    for _ in 0..4 {
        let mut y = [m128i::default(); 16];
        for i in 0..8 {
            y[2 * i] = unpack_low_i8_m128i(x[i], x[i + 8]);
            y[2 * i + 1] = unpack_high_i8_m128i(x[i], x[i + 8]);
        }
        x = y;
    }
    x
}

fn select(mask: m128i, yes: m128i, no: m128i) -> m128i {
    bitor_m128i(bitand_m128i(mask, yes), bitandnot_m128i(mask, no))
}

fn le(a: m128i, b: m128i) -> m128i {
    cmp_eq_mask_i8_m128i(min_u8_m128i(a, b), a)
}

fn abs_diff(a: m128i, b: m128i) -> m128i {
    sub_i8_m128i(max_u8_m128i(a, b), min_u8_m128i(a, b))
}

/// The Paeth predictor of each lane, in bytes: `pa = |b - c|`, `pb = |a -
/// c|`, and `pc = |a + b - 2c|`, which is `pa + pb` when `a - c` and `b - c`
/// have one sign (saturated: it is only compared with the others, which
/// are at most 255) and `|pa - pb|` when they do not.
fn paeth(a: m128i, b: m128i, c: m128i) -> m128i {
    let (pa, pb) = (abs_diff(b, c), abs_diff(a, c));
    let b_up = cmp_eq_mask_i8_m128i(max_u8_m128i(b, c), b);
    let a_up = cmp_eq_mask_i8_m128i(max_u8_m128i(a, c), a);
    let same = cmp_eq_mask_i8_m128i(b_up, a_up);
    let pc = select(same, add_saturating_u8_m128i(pa, pb), abs_diff(pa, pb));
    let take_a = bitand_m128i(le(pa, pb), le(pa, pc));
    select(take_a, a, select(le(pb, pc), b, c))
}

/// Unfilters the band of rows `y0..y0 + rows` (at most [`BAND`]) of an
/// 8-bit image in place: `buf` holds each row's filter byte and filtered
/// bytes at `y * (stride + 1)`, and each row before `y0` already
/// unfiltered at `y * stride`; the band's rows go to `y * stride`. Their
/// filter types must be 0 to 4.
pub(crate) fn unfilter_band(buf: &mut [u8], y0: usize, rows: usize, stride: usize, s: &mut Scratch) {
    let w = s.width;
    let mut kinds = [0u8; BAND];
    for (k, kind) in kinds.iter_mut().enumerate().take(rows) {
        let src = (y0 + k) * (stride + 1);
        *kind = buf[src];
        s.rows_in[k * w + PAD..k * w + PAD + stride].copy_from_slice(&buf[src + 1..src + 1 + stride]);
    }
    for k in rows..BAND {
        s.rows_in[k * w..(k + 1) * w].fill(0);
    }
    // Lane 0's upper neighbours: the row above the band, `above[1 + c]`
    // for column c (zeros above the first row and left of column 0).
    if y0 == 0 {
        s.above.fill(0);
    } else {
        let above = (y0 - 1) * stride;
        s.above[1..1 + stride].copy_from_slice(&buf[above..above + stride]);
    }
    let kinds_of_rows = kinds;
    let kinds = m128i::from(kinds);
    let kind = |k: i8| cmp_eq_mask_i8_m128i(kinds, set_splat_i8_m128i(k));
    let (is_sub, is_up, is_avg, is_paeth) = (kind(1), kind(2), kind(3), kind(4));
    let any_avg = kinds_of_rows[..rows].contains(&3);
    let any_paeth = kinds_of_rows[..rows].contains(&4);
    let one = set_splat_i8_m128i(1);
    let lane0 = |v: u8| m128i::from(u128::from(v));
    let (mut prev, mut prev2) = (m128i::default(), m128i::default());
    let mut t0 = 0;
    while t0 < stride + BAND - 1 {
        let mut raw = [m128i::default(); BAND];
        for (k, r) in raw.iter_mut().enumerate() {
            // Row k from column t0 - k: after the transpose, vector j
            // holds each row's byte of step t0 + j.
            let at = k * w + PAD + t0 - k;
            let Some(Ok(bytes)) = s.rows_in.get(at..at + 16).map(<[u8; 16]>::try_from) else {
                return;
            };
            *r = load_unaligned_m128i(&bytes);
        }
        let raw = transpose(raw);
        let mut out = [m128i::default(); BAND];
        for (j, (o, &x)) in out.iter_mut().zip(&raw).enumerate() {
            let t = t0 + j;
            let a = prev;
            let b = bitor_m128i(byte_shl_imm_u128_m128i::<1>(prev), lane0(s.above[1 + t]));
            let c = bitor_m128i(byte_shl_imm_u128_m128i::<1>(prev2), lane0(s.above[t]));
            // Each lane's predictor (the lanes' filters are disjoint masks;
            // None predicts 0), then one add: a short chain from one step
            // to the next, which bounds the speed.
            let mut pred = bitor_m128i(bitand_m128i(is_sub, a), bitand_m128i(is_up, b));
            if any_avg {
                let avg = sub_i8_m128i(average_u8_m128i(a, b), bitand_m128i(bitxor_m128i(a, b), one));
                pred = bitor_m128i(pred, bitand_m128i(is_avg, avg));
            }
            if any_paeth {
                pred = bitor_m128i(pred, bitand_m128i(is_paeth, paeth(a, b, c)));
            }
            let mut v = add_i8_m128i(x, pred);
            if t < BAND - 1 {
                // Lanes not yet at column 0 stay zero: the left and
                // upper-left neighbours of each row's first byte.
                let mut started = [0u8; BAND];
                started[..=t].fill(0xFF);
                v = bitand_m128i(v, m128i::from(started));
            }
            prev2 = prev;
            prev = v;
            *o = v;
        }
        for (k, v) in transpose(out).into_iter().enumerate().take(rows) {
            let at = k * w + PAD + t0 - k;
            let mut bytes = [0u8; 16];
            store_unaligned_m128i(&mut bytes, v);
            if let Some(dst) = s.rows_out.get_mut(at..at + 16) {
                dst.copy_from_slice(&bytes);
            }
        }
        t0 += BAND;
    }
    for k in 0..rows {
        let dst = (y0 + k) * stride;
        buf[dst..dst + stride].copy_from_slice(&s.rows_out[k * w + PAD..k * w + PAD + stride]);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_transpose_moves_row_r_column_c_to_row_c_column_r() {
        let m: [m128i; 16] =
            std::array::from_fn(|r| m128i::from(std::array::from_fn::<u8, 16, _>(|c| (16 * r + c) as u8)));
        let t = transpose(m);
        for (c, v) in t.iter().enumerate() {
            let bytes: [u8; 16] = (*v).into();
            for (r, &b) in bytes.iter().enumerate() {
                assert_eq!(b, (16 * r + c) as u8);
            }
        }
    }

    #[test]
    fn the_vector_paeth_predictor_is_the_scalar_one_for_all_inputs() {
        let scalar = crate::png_gray::paeth;
        for a in 0..=255u8 {
            for b in (0..=255u8).step_by(3) {
                let cs: [u8; 16] = std::array::from_fn(|i| (i as u8).wrapping_mul(17).wrapping_add(b));
                let got: [u8; 16] = paeth(
                    set_splat_i8_m128i(a as i8),
                    set_splat_i8_m128i(b as i8),
                    m128i::from(cs),
                )
                .into();
                for (i, &c) in cs.iter().enumerate() {
                    assert_eq!(got[i], scalar(a, b, c), "a {a} b {b} c {c}");
                }
            }
        }
    }

    /// The PNG specification's unfiltering, a byte at a time, into a
    /// separate buffer.
    fn reference(filtered: &[u8], stride: usize) -> Vec<u8> {
        let h = filtered.len() / (stride + 1);
        let mut out = vec![0u8; h * stride];
        for y in 0..h {
            let kind = filtered[y * (stride + 1)];
            for x in 0..stride {
                let raw = filtered[y * (stride + 1) + 1 + x];
                let a = if x > 0 { out[y * stride + x - 1] } else { 0 };
                let b = if y > 0 { out[(y - 1) * stride + x] } else { 0 };
                let c = if x > 0 && y > 0 {
                    out[(y - 1) * stride + x - 1]
                } else {
                    0
                };
                let pred = match kind {
                    0 => 0,
                    1 => a,
                    2 => b,
                    3 => ((u16::from(a) + u16::from(b)) / 2) as u8,
                    _ => crate::png_gray::paeth(a, b, c),
                };
                out[y * stride + x] = raw.wrapping_add(pred);
            }
        }
        out
    }

    #[test]
    fn bands_of_any_mix_of_filters_match_the_specification() {
        let mut seed: u32 = 99;
        let mut next = || {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (seed >> 16) as u8
        };
        // Widths below, at and past a tile; heights that end in a partial band.
        for (stride, h) in [(1, 17), (15, 16), (16, 33), (17, 5), (40, 40), (100, 19)] {
            let mut filtered = Vec::new();
            for _ in 0..h {
                filtered.push(next() % 5);
                filtered.extend((0..stride).map(|_| next()));
            }
            let expected = reference(&filtered, stride);
            let mut buf = filtered.clone();
            let mut scratch = Scratch::new(stride);
            let mut y = 0;
            while y < h {
                let band = BAND.min(h - y);
                unfilter_band(&mut buf, y, band, stride, &mut scratch);
                y += band;
            }
            assert_eq!(&buf[..h * stride], &expected[..], "{stride} x {h}");
        }
    }
}
