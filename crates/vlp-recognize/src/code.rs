//! Coded lamps: reading an OOK-1 frame (`docs/lamp-protocol.md` §5) from
//! a lamp region's row profile. The chip rate is known from the map, so a
//! chip spans a known number of rows; only where the frame starts is not.
//! Each row integrates the light over its exposure; a row whose whole
//! exposure falls inside one chip reads that chip cleanly. For each chip
//! phase (a tenth of a row apart) the rows are averaged per chip, and the
//! phase whose chips sit farthest from the mid level is kept; every window
//! of one frame's chips must then read as a frame (preamble, Manchester
//! pairs, CRC-4) and all such windows must agree on the ID.

use vlp_vision::RowProfile;

/// A frame read from a region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// The ID the frame spells.
    pub id: u32,
    /// The weakest chip's distance from the mid level, in half-swings
    /// (1 = a clean on or off level, 0 = undecidable).
    pub margin: f64,
    /// Frames read (all agreeing).
    pub frames: usize,
}

/// Why no coded frame was read from a lamp's rows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CodeError {
    /// Too few rows to look at.
    #[error("{0} rows: too few for a coded frame")]
    TooFewRows(usize),
    /// The lamp spans fewer rows than a frame needs.
    #[error("the lamp spans {rows:.0} rows, a frame of {chips} chips needs {rows_needed:.0}")]
    TooShort {
        /// Rows the lamp spans.
        rows: f64,
        /// Chips in a frame.
        chips: usize,
        /// Rows a frame needs (with the exposure).
        rows_needed: f64,
    },
    /// The rows are all alike.
    #[error("no on/off contrast")]
    NoContrast,
    /// No chip phase could be scored.
    #[error("no chip phase")]
    NoChipPhase,
    /// Two whole frames spell different IDs.
    #[error("frames disagree: {0} and {1}")]
    FramesDisagree(u32, u32),
    /// Not one whole frame fits in the rows.
    #[error("no whole frame in the rows")]
    NoWholeFrame,
    /// Whole frames fit but none decodes; the last reason.
    #[error("no frame reads: {0}")]
    NoFrameReads(String),
}

/// Reads an OOK-1 frame of `bits` ID bits at `rows_per_chip` from a row
/// profile whose rows integrate over `exposure_rows`.
pub fn decode_profile(
    profile: &RowProfile,
    exposure_rows: f64,
    rows_per_chip: f64,
    bits: u32,
) -> Result<Decoded, CodeError> {
    let n = profile.values.len();
    let chips_per_frame = vlp_lamp::code::frame_chips(bits);
    if n < 4 || !(rows_per_chip > 0.0) {
        return Err(CodeError::TooFewRows(n));
    }
    let (first, last) = (profile.rows[0], profile.rows[n - 1]);
    let span_chips = (last - first + 1.0 - exposure_rows.max(0.0)) / rows_per_chip;
    if span_chips < chips_per_frame as f64 {
        return Err(CodeError::TooShort {
            rows: last - first + 1.0,
            chips: chips_per_frame,
            rows_needed: chips_per_frame as f64 * rows_per_chip + exposure_rows,
        });
    }
    let mut sorted = profile.values.clone();
    sorted.sort_by(f64::total_cmp);
    let (off, on) = (sorted[n / 10], sorted[n - 1 - n / 10]);
    let half = 0.5 * (on - off);
    if !(half > 0.0) {
        return Err(CodeError::NoContrast);
    }
    let mid = 0.5 * (on + off);
    let z: Vec<f64> = profile.values.iter().map(|v| (v - mid) / half).collect();
    let e = exposure_rows.max(0.0);
    let mut best: Option<(f64, f64)> = None;
    let steps = (rows_per_chip * 10.0).ceil().max(1.0) as usize;
    let mut sums: Vec<(f64, usize)> = Vec::new();
    for k in 0..steps {
        let phase = first + k as f64 * rows_per_chip / steps as f64;
        chip_means(&profile.rows, &z, phase, rows_per_chip, e, &mut sums);
        let score = sums
            .iter()
            .filter(|s| s.1 > 0)
            .map(|s| (s.0 / s.1 as f64).abs())
            .sum::<f64>();
        if best.is_none_or(|b| score > b.1) {
            best = Some((phase, score));
        }
    }
    let Some((phase, _)) = best else {
        return Err(CodeError::NoChipPhase);
    };
    chip_means(&profile.rows, &z, phase, rows_per_chip, e, &mut sums);
    let chips: Vec<Option<f64>> = sums.iter().map(|s| (s.1 > 0).then(|| s.0 / s.1 as f64)).collect();
    let mut found: Option<u32> = None;
    let (mut frames, mut margin, mut last_error) = (0, f64::INFINITY, String::new());
    // No window at all when the best phase leaves fewer whole chips than
    // a frame (the span test above allows for any phase).
    for window in chips.windows(chips_per_frame) {
        let Some(values) = window.iter().copied().collect::<Option<Vec<f64>>>() else {
            continue;
        };
        let bits_read: Vec<bool> = values.iter().map(|&v| v > 0.0).collect();
        match vlp_lamp::code::decode(&bits_read, bits) {
            Ok(id) => {
                if found.is_some_and(|f| f != id) {
                    return Err(CodeError::FramesDisagree(found.unwrap_or(id), id));
                }
                found = Some(id);
                frames += 1;
                margin = margin.min(values.iter().map(|v| v.abs()).fold(f64::INFINITY, f64::min));
            }
            Err(err) => last_error = err.to_string(),
        }
    }
    match found {
        Some(id) => Ok(Decoded {
            id,
            margin: margin.min(1.0),
            frames,
        }),
        None if last_error.is_empty() => Err(CodeError::NoWholeFrame),
        None => Err(CodeError::NoFrameReads(last_error)),
    }
}

/// Sums (and counts) of the normalized rows per chip for one chip phase:
/// the rows whose exposure lies inside a chip, or, for a chip no row sees
/// whole, the row whose exposure is centred nearest it. Only chips wholly
/// inside the rows' span are listed.
fn chip_means(rows: &[f64], z: &[f64], phase: f64, c: f64, e: f64, out: &mut Vec<(f64, usize)>) {
    out.clear();
    let (Some(&first), Some(&last)) = (rows.first(), rows.last()) else {
        return;
    };
    // Chip j spans row times [phase + j c, phase + (j + 1) c); j = 0 is
    // the first chip starting at or after the first row's exposure.
    let count = ((last + e - phase) / c).floor() as i64;
    if count <= 0 || phase < first - 1e-9 {
        return;
    }
    out.resize(count as usize, (0.0, 0));
    let mut nearest: Vec<(f64, f64)> = vec![(f64::INFINITY, 0.0); count as usize];
    for (&r, &v) in rows.iter().zip(z) {
        let centre = r + 0.5 * e;
        let j = ((centre - phase) / c).floor();
        if j < 0.0 || j >= count as f64 {
            continue;
        }
        let j = j as usize;
        let (a, b) = (phase + j as f64 * c, phase + (j as f64 + 1.0) * c);
        if r >= a - 1e-9 && r + e <= b + 1e-9 {
            out[j].0 += v;
            out[j].1 += 1;
        }
        let d = (centre - 0.5 * (a + b)).abs();
        if d < nearest[j].0 {
            nearest[j] = (d, v);
        }
    }
    for (o, n) in out.iter_mut().zip(&nearest) {
        if o.1 == 0 && n.0.is_finite() && n.0 < 0.5 * c {
            *o = (n.1, 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rows of a lamp sending `id`, as a rolling shutter integrates
    /// them: chips of `c` rows, exposure `e` rows, the frame starting
    /// `start` chips before the first row.
    fn profile(id: u32, bits: u32, c: f64, e: f64, start: f64, rows: usize) -> RowProfile {
        let frame = vlp_lamp::code::CodeFrame::new(id, bits).unwrap_or_else(|e| unreachable!("{e}"));
        let chips = frame.chips();
        let level = |t: f64| {
            let k = (t / c).floor().rem_euclid(chips.len() as f64) as usize;
            if chips[k] { 200.0 } else { 20.0 }
        };
        let mut p = RowProfile::default();
        for r in 0..rows {
            let t0 = (r as f64) + start * c;
            let samples = 50u32;
            let v = (0..samples)
                .map(|s| level(t0 + e * (f64::from(s) + 0.5) / f64::from(samples)))
                .sum::<f64>()
                / f64::from(samples);
            p.rows.push(500.0 + r as f64);
            p.values.push(v);
        }
        p
    }

    #[test]
    fn a_frame_is_read_wherever_it_starts() {
        let bits = 8;
        let chips = vlp_lamp::code::frame_chips(bits) as f64;
        for id in [0u32, 1, 77, 200, 255] {
            for start in [0.0, 0.3, 4.7, 13.2, 28.9] {
                let c = 2.5;
                let rows = (chips * c + 3.0).ceil() as usize;
                let p = profile(id, bits, c, 1.08, start, rows);
                let d = decode_profile(&p, 1.08, c, bits).unwrap_or_else(|e| panic!("id {id} start {start}: {e}"));
                assert_eq!(d.id, id, "start {start}");
                // Noise-free rows: the right chip phase reads every chip cleanly
                // (a regression: the phase search once tried only the first).
                assert!(d.margin > 0.9, "{d:?}");
            }
        }
    }

    #[test]
    fn rows_just_long_enough_for_the_span_test_never_panic() {
        // Regression: a profile whose span passes the length test but
        // whose best chip phase leaves one chip fewer than a frame
        // indexed past the chips (a crash in `vlp locate`).
        let bits = 8;
        let c = 2.574;
        let chips = vlp_lamp::code::frame_chips(bits) as f64;
        for extra in 0..12 {
            let rows = (chips * c + 1.08).ceil() as usize + extra / 4;
            for k in 0..10 {
                let p = profile(201, bits, c, 1.08, 0.37 * f64::from(k) + 0.05 * extra as f64, rows);
                let _ = decode_profile(&p, 1.08, c, bits);
            }
        }
    }

    #[test]
    fn too_few_rows_or_no_code_is_an_error_not_an_id() {
        let p = profile(9, 8, 2.5, 1.08, 0.0, 40);
        assert!(decode_profile(&p, 1.08, 2.5, 8).is_err());
        // A tone (a square wave of 6 rows) is not a frame.
        let mut t = RowProfile::default();
        for r in 0..100 {
            t.rows.push(f64::from(r));
            t.values.push(if (r / 3) % 2 == 0 { 200.0 } else { 20.0 });
        }
        assert!(decode_profile(&t, 1.08, 2.5, 8).is_err());
    }
}
