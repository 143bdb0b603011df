//! `vlp lamps check`: everything about a map that would make a robot fail
//! to recognise its lamps, found before the robot drives.

use vlp_core::map::{DUTY_RANGE, MIN_FREQUENCY_HZ};
use vlp_core::{Lamp, LampMap};
use vlp_lamp::{Timer, ToneTiming};

use crate::{MIN_DRIFT_CYCLES, MIN_DUTY_ROWS, MIN_GAP_PX, Viewing};

/// How bad a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    /// Worth knowing; the map works.
    Warning,
    /// The map will make the robot fail somewhere: fix it.
    Error,
}

/// One problem found.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// How bad.
    pub severity: Severity,
    /// A short machine-readable kind (`confusable`, `tolerance`, `merge`,
    /// `band`, `hazard`, `firmware`, `commissioning`).
    pub kind: &'static str,
    /// The lamps concerned (ids).
    pub lamps: Vec<u16>,
    /// What is wrong, with the figures.
    pub message: String,
}

/// A hazard the plant declares (stairs, a large machine), that some lamp
/// near it must warn of.
#[derive(Debug, Clone, PartialEq)]
pub struct Hazard {
    /// What it is.
    pub name: String,
    /// Where, `map` x and y, metres.
    pub position: [f64; 2],
    /// How near a warning lamp must be, metres.
    pub radius_m: f64,
}

/// What to check against.
#[derive(Debug, Clone)]
pub struct CheckConfig {
    /// The camera's view.
    pub viewing: Viewing,
    /// The lamps' controller timer (for the firmware's tone error).
    pub timer: Timer,
    /// Declared hazards.
    pub hazards: Vec<Hazard>,
}

/// Checks a map; findings sorted errors first.
pub fn check(map: &LampMap, cfg: &CheckConfig) -> Vec<Finding> {
    let v = &cfg.viewing;
    let lamps = map.lamps();
    let max_hz = v.max_frequency_hz();
    let mut out = Vec::new();
    for l in lamps {
        note(l, &mut out);
        if l.mac.is_none() {
            out.push(Finding {
                severity: Severity::Warning,
                kind: "commissioning",
                lamps: vec![l.id],
                message: format!("lamp {}: no `mac`: it cannot be configured over BLE", l.id),
            });
        }
        if let Some((rate, bits)) = l.code_params() {
            coded(l, rate, bits, v, &mut out);
            continue;
        }
        let Some((f, duty)) = l.tone_params() else { continue };
        if f > max_hz || f < MIN_FREQUENCY_HZ {
            out.push(Finding {
                severity: Severity::Error,
                kind: "band",
                lamps: vec![l.id],
                message: format!(
                    "lamp {}: {f} Hz is outside this camera's band {MIN_FREQUENCY_HZ} to {max_hz:.0} Hz (stripes of at least 4 rows)",
                    l.id
                ),
            });
        }
        let periods = f * v.rows_spanned(l.diameter, l.position[2]) * v.line_time_s;
        if periods < crate::MIN_PERIODS {
            out.push(Finding {
                severity: Severity::Warning,
                kind: "periods",
                lamps: vec![l.id],
                message: format!(
                    "lamp {}: {f} Hz shows {periods:.1} stripe periods across its image from the lowest camera height (fewer than {}: its tone is bounded, not measured)",
                    l.id,
                    crate::MIN_PERIODS
                ),
            });
        }
        match ToneTiming::new(&cfg.timer, crate::firmware_tone(f, duty)) {
            Ok(t) if t.frequency_error_hz().abs() > 0.001 * f || t.duty_error().abs() > 0.005 => out.push(Finding {
                severity: Severity::Warning,
                kind: "firmware",
                lamps: vec![l.id],
                message: format!(
                    "lamp {}: its timer makes {:.2} Hz, duty {:.4} for {f} Hz, duty {duty} (give the map the tone the lamp really sends)",
                    l.id,
                    t.frequency_hz(),
                    t.duty()
                ),
            }),
            Ok(_) => {}
            Err(e) => out.push(Finding {
                severity: Severity::Error,
                kind: "firmware",
                lamps: vec![l.id],
                message: format!("lamp {}: its controller cannot make {f} Hz, duty {duty}: {e}", l.id),
            }),
        }
    }
    for (i, a) in lamps.iter().enumerate() {
        for b in &lamps[i + 1..] {
            pair(map, a, b, v, &mut out);
        }
    }
    declared_hazards(map, cfg, &mut out);
    out.sort_by_key(|f| std::cmp::Reverse(f.severity));
    out
}

/// The part of [`check`] that hazard notes alone decide: a note longer
/// than a lamp stores, and a declared hazard with no lamp near it that
/// carries a note. What a change of notes alone is checked with.
pub fn check_notes(map: &LampMap, cfg: &CheckConfig) -> Vec<Finding> {
    let mut out = Vec::new();
    for l in map.lamps() {
        note(l, &mut out);
    }
    declared_hazards(map, cfg, &mut out);
    out.sort_by_key(|f| std::cmp::Reverse(f.severity));
    out
}

/// A note longer than the lamp's firmware stores.
fn note(l: &Lamp, out: &mut Vec<Finding>) {
    if let Some(h) = &l.hazard
        && vlp_lamp::Hazard::new(h).is_none()
    {
        out.push(Finding {
            severity: Severity::Error,
            kind: "firmware",
            lamps: vec![l.id],
            message: format!(
                "lamp {}: hazard note of {} bytes; a lamp stores at most {}",
                l.id,
                h.len(),
                vlp_lamp::config::HAZARD_MAX
            ),
        });
    }
}

/// Each declared hazard with no lamp near it that carries a note.
fn declared_hazards(map: &LampMap, cfg: &CheckConfig, out: &mut Vec<Finding>) {
    let lamps = map.lamps();
    for h in &cfg.hazards {
        let near = map.hazards_near(h.position, h.radius_m);
        if near.is_empty() {
            let nearest = lamps
                .iter()
                .map(|l| {
                    (
                        l.id,
                        (l.position[0] - h.position[0]).hypot(l.position[1] - h.position[1]),
                    )
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            out.push(Finding {
                severity: Severity::Error,
                kind: "hazard",
                lamps: nearest.iter().map(|n| n.0).collect(),
                message: match nearest {
                    Some((id, d)) => format!(
                        "hazard `{}` at ({}, {}): no lamp within {} m carries a hazard note (nearest lamp: {id}, {d:.2} m away)",
                        h.name, h.position[0], h.position[1], h.radius_m
                    ),
                    None => format!("hazard `{}`: the map has no lamps", h.name),
                },
            });
        }
    }
}

fn pair(map: &LampMap, a: &Lamp, b: &Lamp, v: &Viewing, out: &mut Vec<Finding>) {
    let s = (a.position[0] - b.position[0]).hypot(a.position[1] - b.position[1]);
    let z = a.position[2].max(b.position[2]);
    if s > v.covisible_distance(z) {
        return;
    }
    if map.bands_overlap(a, b)
        && let (Some(ta), Some(tb)) = (a.tone_params(), b.tone_params())
    {
        let (ua, ub) = (map.tolerance_of(a), map.tolerance_of(b));
        out.push(Finding {
            severity: Severity::Error,
            kind: "tolerance",
            lamps: vec![a.id, b.id],
            message: format!(
                "lamps {} and {} can be in one frame ({s:.2} m apart) and their tolerance bands overlap: \
                 {} Hz +-{:.1} % duty {} +-{} against {} Hz +-{:.1} % duty {} +-{} \
                 (a real tone of one could be the other's: narrow the tolerances or change a tone)",
                a.id,
                b.id,
                ta.0,
                100.0 * ua.frequency,
                ta.1,
                ua.duty,
                tb.0,
                100.0 * ub.frequency,
                tb.1,
                ub.duty
            ),
        });
    }
    let rows = v
        .rows_spanned(a.diameter, a.position[2])
        .min(v.rows_spanned(b.diameter, b.position[2]));
    if let (Some(ta), Some(tb)) = (a.tone_params(), b.tone_params())
        && v.separation(ta, tb, rows) < 1.0
    {
        let drift = (ta.0 - tb.0).abs() * rows * v.line_time_s;
        let duty_rows = (ta.1 - tb.1).abs() / (ta.0.max(tb.0) * v.line_time_s);
        out.push(Finding {
            severity: Severity::Error,
            kind: "confusable",
            lamps: vec![a.id, b.id],
            message: format!(
                "lamps {} and {} can be in one frame ({s:.2} m apart) and this camera cannot tell their tones apart: \
                 {:.0} Hz apart is {drift:.2} cycles of stripe drift over a {rows:.0}-row lamp (needs {MIN_DRIFT_CYCLES}), \
                 duty {:.3} apart is {duty_rows:.1} rows of on-run (needs {MIN_DUTY_ROWS})",
                a.id,
                b.id,
                (ta.0 - tb.0).abs(),
                (ta.1 - tb.1).abs()
            ),
        });
    }
    // Edge-to-edge gap of the two images where they are smallest.
    let gap_m = s - 0.5 * (a.diameter + b.diameter);
    let gap_px = v.fx * gap_m / v.distance(z);
    if gap_m <= 0.0 || gap_px < MIN_GAP_PX {
        out.push(Finding {
            severity: Severity::Error,
            kind: "merge",
            lamps: vec![a.id, b.id],
            message: format!(
                "lamps {} and {} are {s:.3} m apart: their images are {gap_px:.1} px apart edge to edge (under {MIN_GAP_PX} px they merge into one region)",
                a.id, b.id
            ),
        });
    }
}

/// A coded lamp: its chips wide enough for the camera, and its frame short
/// enough to fit its image from the lowest camera height.
fn coded(l: &Lamp, rate: f64, bits: u32, v: &Viewing, out: &mut Vec<Finding>) {
    let rows_per_chip = 1.0 / (rate * v.line_time_s);
    if rows_per_chip < 2.0 {
        out.push(Finding {
            severity: Severity::Error,
            kind: "band",
            lamps: vec![l.id],
            message: format!(
                "lamp {}: {rate} chips/s gives chips of {rows_per_chip:.2} rows (at least 2 are needed)",
                l.id
            ),
        });
    }
    let frame_rows = vlp_lamp::code::frame_chips(bits) as f64 * rows_per_chip;
    // The detector reads the middle 92 % of a lamp's rows.
    let rows = 0.92 * v.rows_spanned(l.diameter, l.position[2]);
    if rows < frame_rows {
        out.push(Finding {
            severity: Severity::Error,
            kind: "frame",
            lamps: vec![l.id],
            message: format!(
                "lamp {}: its {}-chip frame needs {frame_rows:.0} rows, its image shows {rows:.0} from the lowest camera height (raise the chip rate, or use fewer bits)",
                l.id,
                vlp_lamp::code::frame_chips(bits)
            ),
        });
    }
}

/// The duty cycles the contract allows (for the plan's candidates).
pub(crate) fn duty_range() -> (f64, f64) {
    DUTY_RANGE
}
