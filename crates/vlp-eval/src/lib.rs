//! Scoring of positioning results against ground truth: the statistics of
//! the seed's evaluation (mean, median, p90 and max horizontal error, the
//! error CDF and histogram, true against located positions), identification
//! accuracy and per-frame time, as a report (JSON or Markdown) and as plots.
//!
//! Conventions: errors are horizontal distances between the located and the
//! true optical centre, metres (reported in millimetres); yaw errors are
//! wrapped to (-180, 180] degrees; percentiles are nearest-rank (p90 is the
//! smallest error that at least 90 % of the located frames do not exceed).
//! A located result is matched to its truth frame by path: the result's
//! `image` ends with the truth's `image` (the truth file names images
//! relative to its scenario folder, `vlp locate` as it was given them).

mod plot;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Serialize;
use vlp_core::{FrameTruth, normalize_angle};

pub use plot::{PlotError, plot_cdf, plot_confusion, plot_histogram, plot_positions};

/// Why results could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A line of a results file is not a result.
    #[error("{file}: line {line}: {message}")]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// Results and truth do not fit together.
    #[error("{0}")]
    Mismatch(String),
}

/// One recognised lamp of a result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LedPoint {
    /// LED-ID.
    pub id: u16,
    /// Image point, distorted pixels.
    pub u: f64,
    /// Image point, distorted pixels.
    pub v: f64,
    /// The point's standard deviation, pixels, where the result gives it.
    pub centre_sigma_px: Option<f64>,
    /// The tone its stripes read, where the result gives it.
    pub tone: Option<ToneReading>,
}

/// A lamp's tone as a result reads it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ToneReading {
    /// Hertz.
    pub frequency_hz: f64,
    /// Standard deviation, hertz.
    pub frequency_sigma_hz: f64,
    /// On fraction.
    pub duty: f64,
    /// Standard deviation of the duty.
    pub duty_sigma: f64,
}

/// How well the identified lamps' own readings match the truth: their
/// image points and, where the true tones are known, their tones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LampReadings {
    /// Identified whole lamps read.
    pub lamps: usize,
    /// Mean of (measured - true) image point, pixels `[du, dv]`: the
    /// centre's bias.
    pub centre_bias_px: [f64; 2],
    /// Standard error of that mean, pixels `[u, v]`: the readings'
    /// deviation over the root of their number (a bias smaller than about
    /// twice this is not resolved by these readings).
    pub centre_bias_se_px: [f64; 2],
    /// RMS distance of the measured point from the true one, pixels.
    pub centre_rms_px: f64,
    /// Of the right IDs whose result gives the point's sigma (those more
    /// than [`ID_TOLERANCE_PX`] off too), the fraction whose true point
    /// lies within 3 of it; `None` where no result gives one.
    pub centre_within_3_sigma: Option<f64>,
    /// How many right IDs that fraction is of.
    pub centre_sigmas: usize,
    /// Lamps whose tone was compared with its true one.
    pub toned: usize,
    /// Mean relative frequency error, `(f - f_true) / f_true`.
    pub frequency_bias: f64,
    /// RMS relative frequency error.
    pub frequency_rms: f64,
    /// Mean duty error.
    pub duty_bias: f64,
    /// RMS duty error.
    pub duty_rms: f64,
    /// Fraction of lamps whose true frequency and duty are both within 3
    /// of their reported sigmas.
    pub within_3_sigma: f64,
    /// Fraction whose true frequency is within 3 of its sigmas.
    pub frequency_within_3_sigma: f64,
    /// Fraction whose true duty is within 3 of its sigmas.
    pub duty_within_3_sigma: f64,
    /// The same, lamp by lamp (by id; `per_lamp` of each is empty).
    pub per_lamp: Vec<(u16, LampReadings)>,
}

/// One frame's positioning result (a line of `vlp locate`).
#[derive(Debug, Clone, PartialEq)]
pub struct LocatedFrame {
    /// The image as given to `vlp locate`.
    pub image: String,
    /// The pose, when located: x, y (metres), yaw (radians).
    pub pose: Option<[f64; 3]>,
    /// The estimated height, metres, when reported.
    pub z: Option<f64>,
    /// The recognised lamps.
    pub leds: Vec<LedPoint>,
    /// Lamp-like regions the recogniser would not name (`unknown_leds`), `(u, v)`.
    pub unknown: Vec<(f64, f64)>,
    /// Why it was not located.
    pub error: Option<String>,
    /// Time to process the frame, seconds, when measured.
    pub time_s: Option<f64>,
}

impl From<vlp_core::record::FrameRecord> for LocatedFrame {
    /// What scoring needs of a line: a lamp's tone where the line gives
    /// all four of its numbers.
    fn from(r: vlp_core::record::FrameRecord) -> Self {
        let pose = r.xy_yaw();
        let leds = r
            .leds
            .unwrap_or_default()
            .into_iter()
            .map(|l| LedPoint {
                id: l.id,
                u: l.u,
                v: l.v,
                centre_sigma_px: l.centre_sigma_px,
                tone: match (l.frequency_hz, l.frequency_sigma_hz, l.duty, l.duty_sigma) {
                    (Some(frequency_hz), Some(frequency_sigma_hz), Some(duty), Some(duty_sigma)) => Some(ToneReading {
                        frequency_hz,
                        frequency_sigma_hz,
                        duty,
                        duty_sigma,
                    }),
                    _ => None,
                },
            })
            .collect();
        LocatedFrame {
            pose,
            z: r.z,
            leds,
            unknown: r.unknown_leds.iter().map(|u| (u.u, u.v)).collect(),
            error: r.error,
            time_s: r.time_s,
            image: r.image,
        }
    }
}

/// Writes `report.md`, `report.json` and the plots (error CDF, histogram,
/// positions, one confusion matrix per set of results) into `dir`;
/// returns the Markdown.
pub fn write_report(dir: &Path, title: &str, scores: &[Score]) -> Result<String, ReportError> {
    let io = |file: PathBuf| move |source| ReportError::Io { file, source };
    std::fs::create_dir_all(dir).map_err(io(dir.to_path_buf()))?;
    let md = markdown(title, scores);
    std::fs::write(dir.join("report.md"), &md).map_err(io(dir.join("report.md")))?;
    let json = serde_json::to_string_pretty(scores).map_err(|e| ReportError::Serialise(e.to_string()))?;
    std::fs::write(dir.join("report.json"), json + "\n").map_err(io(dir.join("report.json")))?;
    plot_cdf(&dir.join("error-cdf.png"), &format!("{title}: error CDF"), scores)?;
    plot_histogram(
        &dir.join("error-histogram.png"),
        &format!("{title}: error histogram"),
        scores,
    )?;
    plot_positions(
        &dir.join("positions.png"),
        &format!("{title}: true and located positions"),
        scores,
    )?;
    for sc in scores {
        let name: String = sc
            .label
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' })
            .collect();
        plot_confusion(
            &dir.join(format!("confusion-{name}.png")),
            &format!("{title}: LED-ID confusion, {}", sc.label),
            sc,
        )?;
    }
    Ok(md)
}

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or folder that cannot be written.
    #[error("cannot write {}: {source}", file.display())]
    Io {
        /// The file or folder.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The scores would not serialise (a bug).
    #[error("cannot serialise the report: {0}")]
    Serialise(String),
    /// A plot that cannot be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Parses `vlp locate` output (JSON lines); errors name the line.
pub fn parse_results(text: &str, file: &Path) -> Result<Vec<LocatedFrame>, EvalError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let err = |message: String| EvalError::Parse {
            file: file.to_path_buf(),
            line: i + 1,
            message,
        };
        let r = vlp_core::record::FrameRecord::parse_line(line).map_err(|e| err(e.to_string()))?;
        out.push(LocatedFrame::from(r));
    }
    Ok(out)
}

/// Summary statistics of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Count.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile (nearest rank).
    pub p90: f64,
    /// Maximum.
    pub max: f64,
    /// Root mean square.
    pub rms: f64,
}

impl Stats {
    /// The statistics of `values` (NaN-free); `None` when empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        let rank = ((0.9 * n as f64).ceil() as usize).clamp(1, n);
        Some(Self {
            n,
            mean: v.iter().sum::<f64>() / n as f64,
            median,
            p90: v[rank - 1],
            max: v[n - 1],
            rms: (v.iter().map(|x| x * x).sum::<f64>() / n as f64).sqrt(),
        })
    }

    fn scaled(self, k: f64) -> Self {
        Self {
            mean: self.mean * k,
            median: self.median * k,
            p90: self.p90 * k,
            max: self.max * k,
            rms: self.rms * k,
            ..self
        }
    }
}

/// One located frame against its truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameScore {
    /// Index of the truth frame.
    pub frame: u32,
    /// True position, metres.
    pub true_xy: [f64; 2],
    /// Located position, metres.
    pub located_xy: [f64; 2],
    /// Horizontal error, metres.
    pub error_m: f64,
    /// Yaw error, degrees.
    pub yaw_error_deg: f64,
}

/// The score of one set of results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    /// Name of the set (a method, a calibration).
    pub label: String,
    /// Frames in the truth.
    pub frames: usize,
    /// Frames with a result.
    pub results: usize,
    /// Frames located.
    pub located: usize,
    /// `located / frames`.
    pub located_fraction: f64,
    /// Whole lamps (disk inside the frame) in the located frames.
    pub whole_lamps: usize,
    /// Of them, recognised with the right ID.
    pub identified: usize,
    /// Recognised lamps whose ID is not that of the lamp at their image
    /// point (or where there is no lamp).
    pub wrong_ids: usize,
    /// Recognised lamps with the right ID whose point is more than
    /// [`ID_TOLERANCE_PX`] from the true centre (a lamp cut by the frame's
    /// edge, a centre pulled by a radiation hit).
    pub centre_off: usize,
    /// `identified / whole_lamps`.
    pub identification_rate: f64,
    /// Whole lamps whose image overlaps no other lamp's (a lower lamp
    /// would hide a higher one in a real plant; the simulator draws both).
    pub clear_lamps: usize,
    /// Of them, identified.
    pub clear_identified: usize,
    /// Clear whole lamps that the detector found as a region (recognised
    /// or not): what the recogniser was given.
    pub lamp_regions: usize,
    /// Of those regions, recognised with the right ID: the recogniser's
    /// identification accuracy is `region_identified / lamp_regions`.
    pub region_identified: usize,
    /// Regions the recogniser was given in all (recognised or unknown).
    pub regions: usize,
    /// Confusion of the clear whole lamps: `(true ID, verdict, count)`,
    /// the verdict a lamp ID, `"unknown"` or `"not found"`.
    pub confusion: Vec<(u16, String, usize)>,
    /// Horizontal error, millimetres.
    pub error_mm: Option<Stats>,
    /// Absolute yaw error, degrees.
    pub yaw_error_deg: Option<Stats>,
    /// Absolute height error, millimetres (frames that report `z`).
    pub z_error_mm: Option<Stats>,
    /// Time per frame, milliseconds (when measured).
    pub time_ms: Option<Stats>,
    /// The reasons frames were not located, with their counts, most common first.
    pub failures: Vec<(String, usize)>,
    /// The identified lamps' image points and tones against the truth
    /// ([`lamp_readings`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub readings: Option<LampReadings>,
    /// Each located frame.
    #[serde(skip)]
    pub per_frame: Vec<FrameScore>,
}

/// How far (pixels) a recognised lamp's point may be from the true point of
/// the lamp it names to count as identified.
pub const ID_TOLERANCE_PX: f64 = 2.0;

/// Scores `results` against `truth`. `frame_size` (width, height) lets a
/// lamp cut by the frame's edge, whose centre lies outside the frame and so
/// has no truth entry, go uncounted instead of wrong.
pub fn score(
    label: &str,
    truth: &[FrameTruth],
    results: &[LocatedFrame],
    frame_size: Option<(u32, u32)>,
) -> Result<Score, EvalError> {
    let by_image: HashMap<&str, usize> = truth.iter().enumerate().map(|(i, t)| (t.image.as_str(), i)).collect();
    let mut seen = vec![false; truth.len()];
    let (mut located, mut whole, mut identified, mut wrong, mut centre_off) = (0, 0, 0, 0, 0);
    let (mut errors, mut yaw_errors, mut z_errors, mut times) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut per_frame = Vec::new();
    let mut failures: HashMap<String, usize> = HashMap::new();
    let (mut clear, mut clear_identified, mut lamp_regions, mut region_identified, mut regions) = (0, 0, 0, 0, 0);
    let mut confusion: HashMap<(u16, String), usize> = HashMap::new();
    for r in results {
        let Some(i) = match_truth(&r.image, &by_image) else {
            return Err(EvalError::Mismatch(format!(
                "result for `{}` has no frame in the truth (truth images are like `{}`)",
                r.image,
                truth.first().map_or("", |t| t.image.as_str())
            )));
        };
        if seen[i] {
            return Err(EvalError::Mismatch(format!(
                "two results for the frame `{}`",
                truth[i].image
            )));
        }
        seen[i] = true;
        let t = &truth[i];
        if let Some(s) = r.time_s {
            times.push(s * 1e3);
        }
        let Some([x, y, yaw]) = r.pose else {
            let reason = r.error.as_deref().map_or("no reason given".to_string(), failure_kind);
            *failures.entry(reason).or_default() += 1;
            continue;
        };
        located += 1;
        let error = (x - t.x).hypot(y - t.y);
        let yaw_error = normalize_angle(yaw - t.yaw).to_degrees();
        errors.push(error);
        yaw_errors.push(yaw_error.abs());
        if let Some(z) = r.z {
            z_errors.push((z - t.z).abs());
        }
        per_frame.push(FrameScore {
            frame: t.frame,
            true_xy: [t.x, t.y],
            located_xy: [x, y],
            error_m: error,
            yaw_error_deg: yaw_error,
        });
        whole += t.leds.iter().filter(|l| l.complete).count();
        regions += r.leds.len() + r.unknown.len();
        for (k, l) in t.leds.iter().enumerate() {
            let overlaps = t
                .leds
                .iter()
                .enumerate()
                .any(|(j, o)| j != k && (o.u - l.u).hypot(o.v - l.v) < o.radius_px + l.radius_px);
            if !l.complete || overlaps {
                continue;
            }
            clear += 1;
            let near = |u: f64, v: f64| (u - l.u).hypot(v - l.v) <= (l.radius_px / 3.0).max(ID_TOLERANCE_PX);
            let named = r.leds.iter().find(|p| near(p.u, p.v));
            let verdict = match named {
                Some(p) => {
                    lamp_regions += 1;
                    if p.id == l.id && (p.u - l.u).hypot(p.v - l.v) < ID_TOLERANCE_PX {
                        region_identified += 1;
                        clear_identified += 1;
                    }
                    p.id.to_string()
                }
                None if r.unknown.iter().any(|&(u, v)| near(u, v)) => {
                    lamp_regions += 1;
                    "unknown".to_owned()
                }
                None => "not found".to_owned(),
            };
            *confusion.entry((l.id, verdict)).or_default() += 1;
        }
        for led in &r.leds {
            // The truth lamp whose image holds the point (the nearest centre).
            let near = vlp_core::nearest_led(&t.leds, led.u, led.v);
            let outside = frame_size.is_some_and(|(w, h)| {
                !(-0.5..f64::from(w) - 0.5).contains(&led.u) || !(-0.5..f64::from(h) - 0.5).contains(&led.v)
            });
            match near {
                Some((l, d)) if d <= l.radius_px.max(ID_TOLERANCE_PX) => {
                    if l.id != led.id {
                        wrong += 1;
                    } else if d < ID_TOLERANCE_PX {
                        identified += usize::from(l.complete);
                    } else {
                        centre_off += 1;
                    }
                }
                // A lamp cut by the frame's edge, its centre outside: no truth.
                _ if outside => {}
                _ => wrong += 1,
            }
        }
    }
    let mut failures: Vec<(String, usize)> = failures.into_iter().collect();
    failures.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    let frac = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let mut confusion: Vec<(u16, String, usize)> = confusion.into_iter().map(|((a, b), n)| (a, b, n)).collect();
    confusion.sort();
    Ok(Score {
        label: label.to_owned(),
        frames: truth.len(),
        results: results.len(),
        located,
        located_fraction: frac(located, truth.len()),
        whole_lamps: whole,
        identified,
        wrong_ids: wrong,
        centre_off,
        identification_rate: frac(identified, whole),
        clear_lamps: clear,
        clear_identified,
        lamp_regions,
        region_identified,
        regions,
        confusion,
        error_mm: Stats::of(&errors).map(|s| s.scaled(1e3)),
        yaw_error_deg: Stats::of(&yaw_errors),
        z_error_mm: Stats::of(&z_errors).map(|s| s.scaled(1e3)),
        time_ms: Stats::of(&times),
        failures,
        readings: None,
        per_frame,
    })
}

/// The readings of the whole lamps that results identified (right id, the
/// point within [`ID_TOLERANCE_PX`] of the truth's), against the truth's
/// image points and, where `true_tones` gives them (id to true frequency
/// and duty), the lamps' real tones. `None` without such a lamp.
pub fn lamp_readings(
    truth: &[FrameTruth],
    results: &[LocatedFrame],
    true_tones: &HashMap<u16, (f64, f64)>,
) -> Option<LampReadings> {
    let by_image: HashMap<&str, usize> = truth.iter().enumerate().map(|(i, t)| (t.image.as_str(), i)).collect();
    // Per lamp: (du, dv, d, tone errors (f, duty, both within 3 sigma)).
    type Reading = (f64, f64, f64, Option<(f64, f64, bool, bool)>);
    // Per lamp: its readings, and whether each right ID's true point lies
    // within 3 of its sigma.
    type Lamp = (Vec<Reading>, Vec<bool>);
    let mut by_lamp: std::collections::BTreeMap<u16, Lamp> = std::collections::BTreeMap::new();
    for r in results {
        let Some(t) = match_truth(&r.image, &by_image).map(|i| &truth[i]) else {
            continue;
        };
        for led in &r.leds {
            let Some((l, d)) = vlp_core::nearest_led(&t.leds, led.u, led.v) else {
                continue;
            };
            if l.id != led.id || !l.complete {
                continue;
            }
            let lamp = by_lamp.entry(l.id).or_default();
            if let Some(sigma) = led.centre_sigma_px {
                lamp.1.push(d <= 3.0 * sigma);
            }
            if d >= ID_TOLERANCE_PX {
                continue;
            }
            let tone = match (led.tone, true_tones.get(&l.id)) {
                (Some(tone), Some(&(f, duty))) if duty.is_finite() => {
                    let ok_f = (tone.frequency_hz - f).abs() <= 3.0 * tone.frequency_sigma_hz;
                    let ok_d = (tone.duty - duty).abs() <= 3.0 * tone.duty_sigma;
                    Some(((tone.frequency_hz - f) / f, tone.duty - duty, ok_f, ok_d))
                }
                _ => None,
            };
            lamp.0.push((led.u - l.u, led.v - l.v, d, tone));
        }
    }
    let summary = |readings: &[Reading], sigmas: &[bool], per_lamp: Vec<(u16, LampReadings)>| {
        let n = readings.len() as f64;
        let tones: Vec<(f64, f64, bool, bool)> = readings.iter().filter_map(|r| r.3).collect();
        let m = tones.len().max(1) as f64;
        let bias = [
            readings.iter().map(|r| r.0).sum::<f64>() / n,
            readings.iter().map(|r| r.1).sum::<f64>() / n,
        ];
        let se = |k: usize, mean: f64| {
            let sum: f64 = readings
                .iter()
                .map(|r| (if k == 0 { r.0 } else { r.1 } - mean).powi(2))
                .sum();
            (sum / (n - 1.0).max(1.0)).sqrt() / n.sqrt()
        };
        LampReadings {
            lamps: readings.len(),
            centre_bias_px: bias,
            centre_bias_se_px: [se(0, bias[0]), se(1, bias[1])],
            centre_rms_px: (readings.iter().map(|r| r.2 * r.2).sum::<f64>() / n).sqrt(),
            centre_within_3_sigma: (!sigmas.is_empty())
                .then(|| sigmas.iter().filter(|&&ok| ok).count() as f64 / sigmas.len() as f64),
            centre_sigmas: sigmas.len(),
            toned: tones.len(),
            frequency_bias: tones.iter().map(|t| t.0).sum::<f64>() / m,
            frequency_rms: (tones.iter().map(|t| t.0 * t.0).sum::<f64>() / m).sqrt(),
            duty_bias: tones.iter().map(|t| t.1).sum::<f64>() / m,
            duty_rms: (tones.iter().map(|t| t.1 * t.1).sum::<f64>() / m).sqrt(),
            within_3_sigma: tones.iter().filter(|t| t.2 && t.3).count() as f64 / m,
            frequency_within_3_sigma: tones.iter().filter(|t| t.2).count() as f64 / m,
            duty_within_3_sigma: tones.iter().filter(|t| t.3).count() as f64 / m,
            per_lamp,
        }
    };
    let all: Vec<Reading> = by_lamp.values().flat_map(|l| l.0.iter().copied()).collect();
    if all.is_empty() {
        return None;
    }
    let sigmas: Vec<bool> = by_lamp.values().flat_map(|l| l.1.iter().copied()).collect();
    let per_lamp = by_lamp
        .iter()
        .filter(|(_, l)| !l.0.is_empty())
        .map(|(&id, l)| (id, summary(&l.0, &l.1, Vec::new())))
        .collect();
    Some(summary(&all, &sigmas, per_lamp))
}

/// The truth frame whose image the result's path ends with.
fn match_truth(image: &str, by_image: &HashMap<&str, usize>) -> Option<usize> {
    let path = Path::new(image);
    let parts: Vec<&std::ffi::OsStr> = path.iter().collect();
    (0..parts.len()).find_map(|k| {
        let suffix: PathBuf = parts[k..].iter().collect();
        by_image.get(suffix.to_str()?).copied()
    })
}

/// A failure message without its frame-specific numbers, so that failures
/// of one kind count together.
fn failure_kind(error: &str) -> String {
    let head = error.split(" (").next().unwrap_or(error);
    head.chars()
        .map(|c| if c.is_ascii_digit() { 'N' } else { c })
        .collect::<String>()
        .replace("N.N", "N")
}

/// The scores as a Markdown report.
pub fn markdown(title: &str, scores: &[Score]) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# {title}\n");
    let _ = writeln!(
        s,
        "| results | located | lamps identified | wrong IDs | right ID, centre off | mean error | median | p90 | max | mean yaw error | max yaw error | time per frame |"
    );
    let _ = writeln!(
        s,
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for sc in scores {
        let e = |f: fn(&Stats) -> f64| sc.error_mm.as_ref().map_or("-".into(), |st| format!("{:.2} mm", f(st)));
        let y = |f: fn(&Stats) -> f64| {
            sc.yaw_error_deg
                .as_ref()
                .map_or("-".into(), |st| format!("{:.3} deg", f(st)))
        };
        let t = sc.time_ms.as_ref().map_or("not measured".into(), |st| {
            format!("{:.1} ms (p90 {:.1})", st.mean, st.p90)
        });
        let _ = writeln!(
            s,
            "| {} | {} / {} ({:.1} %) | {} / {} ({:.1} %) | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            sc.label,
            sc.located,
            sc.frames,
            100.0 * sc.located_fraction,
            sc.identified,
            sc.whole_lamps,
            100.0 * sc.identification_rate,
            sc.wrong_ids,
            sc.centre_off,
            e(|st| st.mean),
            e(|st| st.median),
            e(|st| st.p90),
            e(|st| st.max),
            y(|st| st.mean),
            y(|st| st.max),
            t
        );
    }
    let _ = writeln!(
        s,
        "\n| recogniser | clear lamps identified | lamp regions identified (recogniser accuracy) | wrong IDs per region |\n| --- | --- | --- | --- |"
    );
    for sc in scores {
        let pct = |a: usize, b: usize| if b == 0 { 0.0 } else { 100.0 * a as f64 / b as f64 };
        let _ = writeln!(
            s,
            "| {} | {} / {} ({:.1} %) | {} / {} ({:.2} %) | {} / {} ({:.2} %) |",
            sc.label,
            sc.clear_identified,
            sc.clear_lamps,
            pct(sc.clear_identified, sc.clear_lamps),
            sc.region_identified,
            sc.lamp_regions,
            pct(sc.region_identified, sc.lamp_regions),
            sc.wrong_ids,
            sc.regions,
            pct(sc.wrong_ids, sc.regions)
        );
    }
    if scores.iter().any(|sc| sc.readings.is_some()) {
        let _ = writeln!(
            s,
            "\n| readings | lamps | centre bias (u, v), +- its standard error | centre RMS | true centre within 3 sigma | lamps with true tones | frequency bias | frequency RMS | duty bias | duty RMS | true tone within 3 sigma (frequency, duty) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
        );
        let row = |s: &mut String, label: &str, r: &LampReadings| {
            let centre_within = r
                .centre_within_3_sigma
                .map_or("-".into(), |f| format!("{:.2} % of {}", 100.0 * f, r.centre_sigmas));
            let _ = writeln!(
                s,
                "| {label} | {} | ({:+.3} +-{:.3}, {:+.3} +-{:.3}) px | {:.3} px | {centre_within} | {} | {:+.3} % | {:.3} % | {:+.4} | {:.4} | {:.2} % ({:.2}, {:.2}) |",
                r.lamps,
                r.centre_bias_px[0],
                r.centre_bias_se_px[0],
                r.centre_bias_px[1],
                r.centre_bias_se_px[1],
                r.centre_rms_px,
                r.toned,
                100.0 * r.frequency_bias,
                100.0 * r.frequency_rms,
                r.duty_bias,
                r.duty_rms,
                100.0 * r.within_3_sigma,
                100.0 * r.frequency_within_3_sigma,
                100.0 * r.duty_within_3_sigma
            );
        };
        for sc in scores {
            let Some(r) = &sc.readings else { continue };
            row(&mut s, &sc.label, r);
            for (id, l) in &r.per_lamp {
                row(&mut s, &format!("lamp {id}"), l);
            }
        }
    }
    for sc in scores.iter().filter(|sc| !sc.failures.is_empty()) {
        let _ = writeln!(s, "\nNot located ({}):\n", sc.label);
        for (why, n) in &sc.failures {
            let _ = writeln!(s, "- {n} x {why}");
        }
    }
    let _ = writeln!(
        s,
        "\nErrors are horizontal distances of the optical centre from the truth; p90 is nearest-rank. \
         A whole lamp is identified when a recognised lamp of its ID lies within {ID_TOLERANCE_PX} px of its true image point; \
         a recognised lamp is a wrong ID when its point lies on another lamp's image or on none (inside the frame), \
         and \"centre off\" when its ID is right but its point is more than {ID_TOLERANCE_PX} px from the true centre. \
         A clear lamp is a whole lamp whose image overlaps no other lamp's; a lamp region is a clear lamp the detector found \
         (a recognised or unknown region within a third of its radius of its centre): the recogniser's accuracy is over those, \
         the lamps it was given; wrong IDs are counted against every region it was given (recognised or unknown)."
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_by_hand() {
        let s = Stats::of(&[4.0, 1.0, 3.0, 2.0, 10.0, 5.0, 6.0, 7.0, 8.0, 9.0]).unwrap();
        assert_eq!((s.n, s.mean, s.median, s.p90, s.max), (10, 5.5, 5.5, 9.0, 10.0));
        let s = Stats::of(&[2.0]).unwrap();
        assert_eq!((s.median, s.p90, s.max, s.rms), (2.0, 2.0, 2.0, 2.0));
        // 11 values: rank ceil(9.9) = 10.
        let v: Vec<f64> = (1..=11).map(f64::from).collect();
        assert_eq!(Stats::of(&v).unwrap().p90, 10.0);
        assert!(Stats::of(&[]).is_none());
    }

    #[test]
    fn failures_of_a_kind_count_together() {
        assert_eq!(
            failure_kind("1 recognised lamp(s), at least 2 needed (1 lamp region(s) found)"),
            "N recognised lamp(s), at least N needed"
        );
    }
}
