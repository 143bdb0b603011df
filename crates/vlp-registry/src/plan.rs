//! `vlp lamps plan`: tones for a plant's lamps. Every lamp gets its own
//! tone (the map format wants them all distinct), and lamps that can be in
//! one frame get tones the camera tells apart with the widest margin the
//! band allows.
//!
//! The candidates are a grid in (frequency, duty) whose neighbours are
//! exactly separable for the smallest lamp image of the plant (see
//! [`Viewing::separation`]); two tones are apart when the camera tells
//! them apart and their tolerance bands do not overlap. Lamps are then
//! coloured greedily, the most
//! constrained first (most already-toned lamps in view, then most lamps in
//! view), each taking the free tone farthest from the tones it can be seen
//! with, and on ties the one farthest from every tone given so far.

use vlp_core::{Lamp, LampMap, Tolerance};

use crate::Viewing;
use crate::check::duty_range;

/// How to plan.
#[derive(Debug, Clone)]
pub struct PlanConfig {
    /// The camera's view.
    pub viewing: Viewing,
    /// Lamp diameter, metres.
    pub diameter_m: f64,
    /// The first LED-ID; the lamps are numbered in input order from it.
    pub first_id: u16,
    /// Lowest frequency used, Hz (at least the contract's 500 Hz).
    pub min_frequency_hz: f64,
    /// Highest frequency used as a fraction of the camera's band limit
    /// (1/(4 line_time)), below 1 to keep stripes clear of 4 rows.
    pub band_fraction: f64,
    /// How far the lamps' real tones may stray from the planned ones: lamps
    /// in one frame get tones whose tolerance bands do not overlap.
    pub tolerance: Tolerance,
}

impl PlanConfig {
    /// Defaults for a camera's view: 0.15 m lamps, IDs from 1, 1 kHz (or
    /// where two stripe periods fit a lamp, if higher) to 90 % of the band.
    pub fn new(viewing: Viewing) -> Self {
        Self {
            viewing,
            diameter_m: 0.15,
            first_id: 1,
            min_frequency_hz: 1000.0,
            band_fraction: 0.9,
            tolerance: Tolerance::DEFAULT,
        }
    }
}

/// Why no plan was made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Nothing to plan, or a value out of range.
    #[error("{0}")]
    Invalid(String),
    /// More lamps than separable tones.
    #[error(
        "{lamps} lamps but only {tones} tones this camera tells apart at {rows:.0} rows a lamp: use larger lamps, or coded lamps"
    )]
    TooManyLamps {
        /// Lamps asked for.
        lamps: usize,
        /// Candidate tones.
        tones: usize,
        /// Rows of the smallest lamp image.
        rows: f64,
    },
    /// Some lamp sees too many others at once for the tones.
    #[error(
        "lamp at ({x:.2}, {y:.2}) can be seen with {covisible} others and no free tone is told apart from all of theirs"
    )]
    TooDense {
        /// Its position.
        x: f64,
        /// Its position.
        y: f64,
        /// Lamps it can be in a frame with.
        covisible: usize,
    },
}

/// Lamp positions on a grid: `nx` by `ny` lamps `spacing_m` apart, from
/// `origin` (x, y) at height `ceiling_m`, row by row along x.
pub fn grid_positions(
    nx: usize,
    ny: usize,
    spacing_m: f64,
    ceiling_m: f64,
    origin: [f64; 2],
) -> Result<Vec<[f64; 3]>, PlanError> {
    if nx == 0 || ny == 0 || nx.saturating_mul(ny) > 65_536 {
        return Err(PlanError::Invalid(format!(
            "a grid of {nx} x {ny} lamps: between 1 and 65536 lamps"
        )));
    }
    if !(spacing_m.is_finite() && spacing_m > 0.0 && ceiling_m.is_finite()) {
        return Err(PlanError::Invalid(
            "the spacing must be positive metres and the ceiling finite".into(),
        ));
    }
    Ok((0..nx * ny)
        .map(|k| {
            [
                origin[0] + (k % nx) as f64 * spacing_m,
                origin[1] + (k / nx) as f64 * spacing_m,
                ceiling_m,
            ]
        })
        .collect())
}

/// The map with consecutive MACs from `first`, in the order of its lamps.
pub fn with_consecutive_macs(map: &LampMap, first: vlp_core::MacAddress) -> Result<LampMap, vlp_core::FormatError> {
    let base = first.0.iter().fold(0u64, |a, &b| (a << 8) | u64::from(b));
    let mut lamps = map.lamps().to_vec();
    for (i, l) in lamps.iter_mut().enumerate() {
        let m = (base + i as u64).to_be_bytes();
        l.mac = Some(vlp_core::MacAddress([m[2], m[3], m[4], m[5], m[6], m[7]]));
    }
    LampMap::new(lamps)
}

/// What the plan achieved.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Candidate tones.
    pub tones: usize,
    /// Rows spanned by the smallest lamp image.
    pub rows: f64,
    /// Most lamps any lamp can share a frame with.
    pub max_covisible: usize,
    /// The smallest separation between lamps that can share a frame (1 is
    /// the threshold of `check`).
    pub min_covisible_separation: f64,
}

/// Plans tones for lamps at `positions` (`map` x, y, z of each disk centre).
pub fn plan(positions: &[[f64; 3]], cfg: &PlanConfig) -> Result<(LampMap, PlanReport), PlanError> {
    let v = &cfg.viewing;
    if positions.is_empty() {
        return Err(PlanError::Invalid("no lamp positions".into()));
    }
    if positions.len() > usize::from(u16::MAX - cfg.first_id) + 1 {
        return Err(PlanError::Invalid("more lamps than LED-IDs".into()));
    }
    if let Some(p) = positions.iter().find(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(PlanError::Invalid(format!("position {p:?} is not finite")));
    }
    if !(cfg.diameter_m > 0.0 && cfg.diameter_m <= 10.0) {
        return Err(PlanError::Invalid(format!("diameter {} m", cfg.diameter_m)));
    }
    let rows = positions
        .iter()
        .map(|p| v.rows_spanned(cfg.diameter_m, p[2]))
        .fold(f64::INFINITY, f64::min);
    let tones = candidates(v, rows, cfg);
    if tones.len() < positions.len() {
        return Err(PlanError::TooManyLamps {
            lamps: positions.len(),
            tones: tones.len(),
            rows,
        });
    }
    let n = positions.len();
    let covisible: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| {
                    let (a, b) = (positions[i], positions[j]);
                    j != i && (a[0] - b[0]).hypot(a[1] - b[1]) <= v.covisible_distance(a[2].max(b[2]))
                })
                .collect()
        })
        .collect();
    // Told apart by the camera, and their bands apart (1 where they touch).
    let tol = cfg.tolerance;
    let separation = |a: (f64, f64), b: (f64, f64)| {
        let bands = ((a.0 - b.0).abs() / (tol.frequency * (a.0 + b.0))).max((a.1 - b.1).abs() / (2.0 * tol.duty));
        v.separation(a, b, rows).min(bands)
    };
    let mut assigned: Vec<Option<usize>> = vec![None; n];
    let mut used = vec![false; tones.len()];
    let mut min_covisible = f64::INFINITY;
    for _ in 0..n {
        // The most constrained lamp next.
        let Some(i) = (0..n).filter(|&i| assigned[i].is_none()).max_by_key(|&i| {
            let toned = covisible[i].iter().filter(|&&j| assigned[j].is_some()).count();
            (toned, covisible[i].len(), std::cmp::Reverse(i))
        }) else {
            break;
        };
        let mut best: Option<(f64, f64, usize)> = None;
        for (k, &t) in tones.iter().enumerate() {
            if used[k] {
                continue;
            }
            let near = covisible[i]
                .iter()
                .filter_map(|&j| assigned[j].map(|kj| separation(t, tones[kj])))
                .fold(f64::INFINITY, f64::min);
            let all = assigned
                .iter()
                .flatten()
                .map(|&kj| separation(t, tones[kj]))
                .fold(f64::INFINITY, f64::min);
            // Far from the lamps in view (capped: beyond 3 thresholds no
            // better), then from every tone.
            let key = (near.min(3.0), all.min(3.0));
            if best.is_none_or(|(bn, ba, _)| key > (bn, ba)) {
                best = Some((key.0, key.1, k));
            }
        }
        let Some((near, _, k)) = best else {
            return Err(PlanError::TooManyLamps {
                lamps: n,
                tones: tones.len(),
                rows,
            });
        };
        if near < 1.0 {
            return Err(PlanError::TooDense {
                x: positions[i][0],
                y: positions[i][1],
                covisible: covisible[i].len(),
            });
        }
        min_covisible = min_covisible.min(near);
        used[k] = true;
        assigned[i] = Some(k);
    }
    let lamps = positions
        .iter()
        .zip(&assigned)
        .enumerate()
        .map(|(i, (p, k))| {
            let (f, duty) = k.map_or((0.0, 0.0), |k| tones[k]);
            let mut l = Lamp::tone(cfg.first_id + i as u16, *p, cfg.diameter_m, f, duty);
            l.name = Some(format!("lamp-{:03}", i + 1));
            l
        })
        .collect();
    let map = LampMap::with_tolerance(lamps, cfg.tolerance).map_err(|e| PlanError::Invalid(e.to_string()))?;
    Ok((
        map,
        PlanReport {
            tones: tones.len(),
            rows,
            max_covisible: covisible.iter().map(Vec::len).max().unwrap_or(0),
            min_covisible_separation: min_covisible,
        },
    ))
}

/// The tone grid: frequencies half a separable step apart for lamp images
/// of `rows`, rounded to whole hertz, from where a lamp shows at least
/// [`crate::MIN_PERIODS`] stripe periods; at each, the duties (0.5 first,
/// then outwards) half a separable on-run apart. Neighbours are not
/// separable from each other: the plan gives them only to lamps that are
/// never in one frame, and spreads the rest.
fn candidates(v: &Viewing, rows: f64, cfg: &PlanConfig) -> Vec<(f64, f64)> {
    let step = 0.5 * crate::MIN_DRIFT_CYCLES / (rows * v.line_time_s);
    let lo = cfg
        .min_frequency_hz
        .max(vlp_core::map::MIN_FREQUENCY_HZ)
        .max(crate::MIN_PERIODS / (rows * v.line_time_s))
        .ceil();
    let hi = v.max_frequency_hz() * cfg.band_fraction.clamp(0.1, 1.0);
    let (dmin, dmax) = duty_range();
    let mut out = Vec::new();
    let mut f = lo;
    while f <= hi {
        let fr = f.round();
        let period_rows = 1.0 / (fr * v.line_time_s);
        let dstep = (0.5 * crate::MIN_DUTY_ROWS / period_rows).max(0.02);
        // Duties in whole basis points, as a lamp stores them.
        let bp = |d: f64| (d * 10_000.0).round() / 10_000.0;
        out.push((fr, 0.5));
        let mut k = 1.0;
        while 0.5 + k * dstep <= dmax - 0.05 && 0.5 - k * dstep >= dmin + 0.05 {
            out.push((fr, bp(0.5 - k * dstep)));
            out.push((fr, bp(0.5 + k * dstep)));
            k += 1.0;
        }
        f += step;
    }
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_grid_row_by_row_and_macs_in_lamp_order() {
        let p = grid_positions(3, 2, 1.5, 3.0, [1.0, -1.0]).unwrap();
        assert_eq!(p.len(), 6);
        assert_eq!(
            (p[0], p[2], p[3]),
            ([1.0, -1.0, 3.0], [4.0, -1.0, 3.0], [1.0, 0.5, 3.0])
        );
        assert!(grid_positions(0, 2, 1.5, 3.0, [0.0; 2]).is_err());
        assert!(grid_positions(2, 2, -1.0, 3.0, [0.0; 2]).is_err());
        let map = LampMap::new(vec![
            Lamp::tone(1, [0.0, 0.0, 3.0], 0.1, 2000.0, 0.5),
            Lamp::tone(2, [2.0, 0.0, 3.0], 0.1, 3000.0, 0.5),
        ])
        .unwrap();
        let first = "C0:4A:00:00:00:FF".parse::<vlp_core::MacAddress>().unwrap();
        let with = with_consecutive_macs(&map, first).unwrap();
        let macs: Vec<String> = with.lamps().iter().map(|l| l.mac.unwrap().to_string()).collect();
        assert_eq!(macs, ["C0:4A:00:00:00:FF", "C0:4A:00:00:01:00"]);
    }
}
