//! The coarse grid of block means, its background and noise.

use vlp_core::Image;

use super::{Detector, Sample};

/// Bins of the 8-bit block-mean histogram (1/16 sample units).
const HIST_BINS: usize = 4097;

/// The whole-block path of the coarse grid on x86-64: each 4 x 4 block's
/// mean (to `out`) and sum (its histogram bin), four blocks from sixteen
/// columns of the band's four `rows` at a time: the rows' bytes widened
/// and added as 16-bit lanes, then pairs of columns, then pairs of pairs.
/// One pass where the columns' sums used to be stored and read back, and
/// 30 % less time. How many blocks it did. For x86-64 builds without SSSE3
/// (a `target-cpu` below the workspace's `x86-64-v2`); see [`blocks_ssse3`].
#[cfg(all(target_arch = "x86_64", any(test, not(target_feature = "ssse3"))))]
fn blocks_sse2(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    use safe_arch::{
        add_i16_m128i, add_i32_m128i, byte_shr_imm_u128_m128i, cast_to_m128_from_m128i, cast_to_m128i_from_m128,
        load_unaligned_m128i, m128i, mul_i16_horizontal_add_m128i, set_splat_i16_m128i, shuffle_abi_f32_all_m128,
        unpack_high_i8_m128i, unpack_low_i8_m128i,
    };
    let zero = m128i::default();
    let ones = set_splat_i16_m128i(1);
    each_quad(rows, out, hist, |quad| {
        let (mut lo, mut hi) = (zero, zero);
        for bytes in quad {
            let v = load_unaligned_m128i(bytes);
            lo = add_i16_m128i(lo, unpack_low_i8_m128i(v, zero));
            hi = add_i16_m128i(hi, unpack_high_i8_m128i(v, zero));
        }
        // Pairs of columns (i32 lanes), then pairs of pairs: blocks in
        // lanes 0 and 2 of each half, gathered into one vector.
        let (lo, hi) = (
            mul_i16_horizontal_add_m128i(lo, ones),
            mul_i16_horizontal_add_m128i(hi, ones),
        );
        let lo = add_i32_m128i(lo, byte_shr_imm_u128_m128i::<4>(lo));
        let hi = add_i32_m128i(hi, byte_shr_imm_u128_m128i::<4>(hi));
        cast_to_m128i_from_m128(shuffle_abi_f32_all_m128::<0b10_00_10_00>(
            cast_to_m128_from_m128i(lo),
            cast_to_m128_from_m128i(hi),
        ))
    })
}

/// The whole-block path of the coarse grid for the instructions this build
/// may use: [`blocks_ssse3`] where SSSE3 is compiled in, [`blocks_sse2`]
/// where not.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn blocks_vector(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    #[cfg(target_feature = "ssse3")]
    let done = blocks_ssse3(rows, out, hist);
    #[cfg(not(target_feature = "ssse3"))]
    let done = blocks_sse2(rows, out, hist);
    done
}

/// The loop both vector paths share: for each sixteen columns of the
/// band's four `rows` (as long as `out` has room), `sums_of` gives the four
/// whole blocks' sums (in order, in its lanes); their means go to `out`
/// and a count to each one's histogram bin. How many blocks it did: none
/// if `hist` has fewer than [`WHOLE_BLOCK_BINS`] bins (the caller's scalar
/// path does them).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn each_quad(
    rows: [&[u8]; 4],
    out: &mut [f32],
    hist: &mut [u32],
    sums_of: impl Fn([&[u8; 16]; 4]) -> safe_arch::m128i,
) -> usize {
    use safe_arch::{convert_to_m128_from_i32_m128i, mul_m128, set_splat_m128, store_unaligned_m128};
    let Some(hist) = hist
        .get_mut(..WHOLE_BLOCK_BINS)
        .and_then(|h| <&mut [u32; WHOLE_BLOCK_BINS]>::try_from(h).ok())
    else {
        return 0;
    };
    let [r0, r1, r2, r3] = rows.map(|r| r.as_chunks::<16>().0.iter());
    let mut done = 0;
    for ((((a, b), c), d), o) in r0.zip(r1).zip(r2).zip(r3).zip(out.as_chunks_mut::<4>().0) {
        let sums = sums_of([a, b, c, d]);
        store_unaligned_m128(
            o,
            mul_m128(convert_to_m128_from_i32_m128i(sums), set_splat_m128(1.0 / 16.0)),
        );
        for sum in <[i32; 4]>::from(sums) {
            // A whole block's sum is at most 16 * 255 = 4080: the mask
            // keeps it as it is and spares a bounds check per block.
            hist[sum as usize & (WHOLE_BLOCK_BINS - 1)] += 1;
        }
        done += 4;
    }
    done
}

/// Histogram bins a whole 4 x 4 block of 8-bit samples can reach (its sum,
/// at most 4080), rounded up to a power of two so that a mask bounds them.
#[cfg(target_arch = "x86_64")]
const WHOLE_BLOCK_BINS: usize = 4096;

/// [`blocks_sse2`] where SSSE3 is enabled at compile time (the workspace's
/// `x86-64-v2` baseline, `.cargo/config.toml`): each row's adjacent
/// columns summed by one multiply-add of bytes (`pmaddubsw`), then pairs
/// of pairs by one of 16-bit lanes, which leaves the four blocks' sums in
/// order; about half the instructions of the SSE2 path.
#[cfg(all(target_arch = "x86_64", target_feature = "ssse3"))]
fn blocks_ssse3(rows: [&[u8]; 4], out: &mut [f32], hist: &mut [u32]) -> usize {
    use safe_arch::{
        add_i16_m128i, load_unaligned_m128i, m128i, mul_i16_horizontal_add_m128i,
        mul_u8i8_add_horizontal_saturating_m128i, set_splat_i8_m128i, set_splat_i16_m128i,
    };
    let ones8 = set_splat_i8_m128i(1);
    let ones16 = set_splat_i16_m128i(1);
    each_quad(rows, out, hist, |quad| {
        // Pair sums are at most 510 and four rows' 2040: no saturation.
        let mut pairs = m128i::default();
        for bytes in quad {
            pairs = add_i16_m128i(
                pairs,
                mul_u8i8_add_horizontal_saturating_m128i(load_unaligned_m128i(bytes), ones8),
            );
        }
        mul_i16_horizontal_add_m128i(pairs, ones16)
    })
}
impl Detector {
    pub(super) fn coarse_dims(&self) -> (u32, u32) {
        let b = self.cfg.block_px;
        (self.model.width.div_ceil(b), self.model.height.div_ceil(b))
    }

    /// Block means of the frame: each band of `block_px` rows is summed
    /// down its columns in integers (a loop the compiler vectorises), then
    /// across each block's columns.
    pub(super) fn build_coarse<T: Sample>(&mut self, img: &Image<T>) {
        let b = self.cfg.block_px as usize;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let cw = self.coarse_dims().0 as usize;
        let data = img.as_slice();
        let eight_bit = T::MAX <= 255.0;
        self.hist.clear();
        if eight_bit {
            self.hist.resize(2 * HIST_BINS, 0);
        }
        for (by, band) in data.chunks(w * b).enumerate() {
            let rows = (h - by * b).min(b);
            let out = &mut self.coarse[by * cw..(by + 1) * cw];
            if b == 4 && rows == 4 && w % 4 == 0 && eight_bit {
                // The common case, whole 4 x 4 blocks of 8-bit samples: the
                // four rows' column sums in one pass (16-bit lanes hold
                // them: at most 1020), then each block's sum, which is also
                // its histogram bin (at most 4080).
                let (r0, rest) = band.split_at(w);
                let (r1, rest) = rest.split_at(w);
                let (r2, r3) = rest.split_at(w);
                let hist = &mut self.hist[..HIST_BINS];
                // Sixteen columns (four blocks) at a time where vectors
                // exist; the rest (and other targets) below.
                #[cfg(target_arch = "x86_64")]
                let done = match (T::as_bytes(r0), T::as_bytes(r1), T::as_bytes(r2), T::as_bytes(r3)) {
                    (Some(a), Some(b1), Some(c2), Some(d)) => blocks_vector([a, b1, c2, d], out, hist),
                    _ => 0,
                };
                #[cfg(not(target_arch = "x86_64"))]
                let done = 0;
                let (r0, r1, r2, r3) = (&r0[4 * done..], &r1[4 * done..], &r2[4 * done..], &r3[4 * done..w]);
                let out = &mut out[done..];
                let cols = &mut self.band16[..w - 4 * done];
                for ((((c, a), b1), c2), d) in cols.iter_mut().zip(r0).zip(r1).zip(r2).zip(r3) {
                    *c = a.raw() as u16 + b1.raw() as u16 + c2.raw() as u16 + d.raw() as u16;
                }
                for (chunk, o) in cols.chunks_exact(4).zip(out.iter_mut()) {
                    let sum = chunk[0] + chunk[1] + chunk[2] + chunk[3];
                    *o = f32::from(sum) * (1.0 / 16.0);
                    hist[usize::from(sum).min(HIST_BINS - 1)] += 1;
                }
            } else {
                if eight_bit {
                    // 16-bit lanes hold up to 257 rows of 8-bit samples: twice
                    // the lanes per instruction of 32-bit ones.
                    self.band16.fill(0);
                    for row in band.chunks_exact(w) {
                        for (acc, v) in self.band16.iter_mut().zip(row) {
                            *acc += v.raw() as u16;
                        }
                    }
                    for (acc, v) in self.band.iter_mut().zip(&self.band16) {
                        *acc = u32::from(*v);
                    }
                } else {
                    self.band.fill(0);
                    for row in band.chunks_exact(w) {
                        for (acc, v) in self.band.iter_mut().zip(row) {
                            *acc += v.raw();
                        }
                    }
                }
                for (bx, (chunk, o)) in self.band.chunks(b).zip(out.iter_mut()).enumerate() {
                    // Edge blocks are partial: divide by their own pixel count.
                    let count = (rows * (w - bx * b).min(b)) as u32;
                    let sum = chunk.iter().sum::<u32>();
                    *o = sum as f32 / count as f32;
                    if eight_bit {
                        // The mean in 1/16 sample units (the sum itself for a
                        // whole 4 x 4 block).
                        let q = if count == 16 {
                            sum
                        } else {
                            (sum * 16 + count / 2) / count
                        };
                        self.hist[(q as usize).min(HIST_BINS - 1)] += 1;
                    }
                }
            }
            // Taken while the row just made is in cache.
            if let Some(m) = self.row_max.get_mut(by) {
                *m = max_non_negative(self.coarse[by * cw..(by + 1) * cw].iter().copied());
            }
        }
    }

    /// Median and robust sigma of the coarse grid, and its brightest block.
    pub(super) fn background<T: Sample>(&mut self) -> (f64, f64, f64) {
        let max = max_non_negative(self.row_max.iter().copied());
        let n = self.coarse.len();
        let mid = n / 2;
        if T::MAX <= 255.0 {
            // 8-bit means are multiples of 1/16 (for 4 x 4 blocks; others
            // are rounded to that): the median and MAD come from the
            // histogram `build_coarse` made, in two passes over its bins
            // instead of two selections over all blocks.
            const Q: f32 = 16.0;
            let (hist, dev) = self.hist.split_at_mut(HIST_BINS);
            let rank = |hist: &[u32]| {
                let mut seen = 0usize;
                hist.iter()
                    .position(|&c| {
                        seen += c as usize;
                        seen > mid
                    })
                    .unwrap_or(0)
            };
            let med = rank(hist);
            for (i, &c) in hist.iter().enumerate() {
                dev[i.abs_diff(med)] += c;
            }
            let mad = rank(dev);
            return (
                f64::from(med as f32 / Q),
                1.4826 * f64::from(mad as f32 / Q),
                f64::from(max),
            );
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(&self.coarse);
        let (_, med, _) = self.scratch.select_nth_unstable_by(mid, f32::total_cmp);
        let med = *med;
        for v in self.scratch.iter_mut() {
            *v = (*v - med).abs();
        }
        let (_, mad, _) = self.scratch.select_nth_unstable_by(mid, f32::total_cmp);
        (f64::from(med), 1.4826 * f64::from(*mad), f64::from(max))
    }
}

/// The largest of non-negative values (`f32::MIN` for none), by their bit
/// patterns: those of floats of one sign order as the floats do, and an
/// integer maximum vectorises where `f32::max`, which must mind NaN, does
/// not. A scan of the coarse grid's rows is one such maximum per row.
pub(super) fn max_non_negative(values: impl Iterator<Item = f32>) -> f32 {
    values
        .map(|v| v.to_bits() as i32)
        .max()
        .map_or(f32::MIN, |b| f32::from_bits(b as u32))
}
#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::detect::DetectorConfig;
    use vlp_geom::CameraModel;

    fn detector(width: u32, height: u32) -> Detector {
        let model = CameraModel {
            fx: 1000.0,
            fy: 1000.0,
            skew: 0.0,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            distortion: [0.0; 5],
            width,
            height,
        };
        let cfg = DetectorConfig {
            block_px: 4,
            noise_sigmas: 8.0,
            relative_gate: 0.08,
            min_signal_fraction: 0.015,
            max_dark_run_rows: 10.0,
            min_diameter_px: 8.0,
            max_diameter_px: 240.0,
            max_candidates: 400,
            exposure_rows: 3.0,
            min_period_rows: 8.0,
            max_period_rows: 40.0,
            keep_unstriped: false,
            rectangles: false,
        };
        Detector::new(cfg, model).unwrap()
    }

    /// Each block's mean and the histogram of block sums, summed plainly.
    fn plain(data: &[u8], w: usize, h: usize) -> (Vec<f32>, Vec<u32>) {
        let (cw, ch) = (w.div_ceil(4), h.div_ceil(4));
        let (mut means, mut hist) = (vec![0.0; cw * ch], vec![0u32; HIST_BINS]);
        for by in 0..ch {
            for bx in 0..cw {
                let (mut sum, mut count) = (0u32, 0u32);
                for y in 4 * by..(4 * by + 4).min(h) {
                    for x in 4 * bx..(4 * bx + 4).min(w) {
                        sum += u32::from(data[y * w + x]);
                        count += 1;
                    }
                }
                means[by * cw + bx] = sum as f32 / count as f32;
                let q = (sum * 16 + count / 2) / count;
                hist[(q as usize).min(HIST_BINS - 1)] += 1;
            }
        }
        (means, hist)
    }

    proptest::proptest! {
        /// The bit-pattern maximum the row scans use is `f32::max`'s for
        /// non-negative values: zero, subnormals, integers, the largest.
        #[test]
        fn the_bitwise_maximum_is_the_maximum_of_non_negative_values(
            values in proptest::collection::vec(
                proptest::prop_oneof![
                    proptest::strategy::Just(0.0f32),
                    proptest::strategy::Just(f32::MIN_POSITIVE / 4.0),
                    proptest::strategy::Just(f32::MAX),
                    0.0f32..70_000.0,
                ],
                0..40,
            )
        ) {
            let plain = values.iter().copied().fold(f32::MIN, f32::max);
            proptest::prop_assert_eq!(max_non_negative(values.into_iter()).to_bits(), plain.to_bits());
        }
    }
    #[test]
    fn the_coarse_grid_matches_plain_sums_at_every_width() {
        // Widths whose 16-column steps leave 0 to 3 whole blocks, one with
        // a partial block, and a height with a partial band.
        for (w, h) in [(2048u32, 20u32), (2044, 16), (2040, 12), (36, 8), (12, 8), (30, 9)] {
            let mut s: u32 = w * 7 + h;
            let data: Vec<u8> = (0..w * h)
                .map(|_| {
                    s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                    (s >> 24) as u8
                })
                .collect();
            let img = Image::from_vec(w, h, data.clone()).unwrap();
            let mut det = detector(w, h);
            det.build_coarse(&img);
            let (means, hist) = plain(&data, w as usize, h as usize);
            assert_eq!(det.coarse, means, "{w} x {h}");
            assert_eq!(det.hist[..HIST_BINS], hist[..], "{w} x {h}");
            let cw = w.div_ceil(4) as usize;
            let row_max: Vec<f32> = means
                .chunks(cw)
                .map(|r| r.iter().copied().fold(0.0, f32::max))
                .collect();
            assert_eq!(det.row_max, row_max, "{w} x {h}");
        }
    }

    /// Both vector paths of the whole-block grid (the SSE2 one, and the
    /// SSSE3 one where it is compiled) against plain sums, on random bytes
    /// and on saturated rows (sums of 4080, the most a 16-bit lane or a
    /// byte pair's multiply-add meets).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_vector_block_sums_match_plain_sums() {
        let w = 2048;
        let mut s: u32 = 99;
        let mut random = || {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            (s >> 24) as u8
        };
        let bands: [Vec<u8>; 3] = [(0..4 * w).map(|_| random()).collect(), vec![255; 4 * w], vec![0; 4 * w]];
        for band in &bands {
            let (means, plain_hist) = plain(band, w, 4);
            let rows: [&[u8]; 4] = std::array::from_fn(|r| &band[r * w..(r + 1) * w]);
            type Path = fn([&[u8]; 4], &mut [f32], &mut [u32]) -> usize;
            #[cfg(target_feature = "ssse3")]
            let paths: [(&str, Path); 2] = [("sse2", blocks_sse2), ("ssse3", blocks_ssse3)];
            #[cfg(not(target_feature = "ssse3"))]
            let paths: [(&str, Path); 1] = [("sse2", blocks_sse2)];
            for (name, path) in paths {
                let (mut out, mut hist) = (vec![0.0; w / 4], vec![0u32; HIST_BINS]);
                assert_eq!(path(rows, &mut out, &mut hist), w / 4, "{name}");
                assert_eq!(out, means, "{name}");
                assert_eq!(hist, plain_hist, "{name}");
            }
        }
    }
}
