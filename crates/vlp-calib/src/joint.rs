//! The joint method: every calibration recording at once, by nonlinear
//! least squares on the reprojection error.
//!
//! The model is the contract's camera: `Pc = mount^T Rz(yaw)^T (P - C)`,
//! projected through the pinhole and the file's plumb_bob distortion. Its
//! unknowns are the principal point, the mount tilt (two angles; a turn
//! about the optical axis is the heading), the focal length, the camera's
//! height above the floor, and for a robot turning on the spot the turning
//! axis and the camera's lever arm from it; and each frame's heading. Each
//! of the optional unknowns (tilt, lever arm, focal length) is estimated
//! only when the recordings determine it — when its standard deviation
//! stays below a fixed bound — and otherwise held at the camera file's value
//! and reported as undetermined: with all lamps at one height, for example,
//! only the ratio of the focal length to the lamps' height above the camera
//! is seen.

use nalgebra::{DVector, Rotation3, Vector2, Vector3};
use vlp_core::{CameraInfo, LampMap};
use vlp_geom::lm::{self, Problem};
use vlp_geom::{CameraModel, rz};

use crate::{CalibError, FrameLamps, OUTLIER_SIGMAS, PoseSettings, corrected_camera, robust_scale, solve_frame};

/// Where a recording's frames were taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Station {
    /// The optical centre at a known floor position `[x, y]`, metres, any
    /// headings (the dispersion recording; several spots may be given).
    Known([f64; 2]),
    /// Turning on the spot at an unknown position (the rotation
    /// recording): the camera may sit off the turning axis.
    Turning,
}

/// One recording: frames taken the same way.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// How.
    pub station: Station,
    /// The frames' lamps.
    pub frames: Vec<FrameLamps>,
}

/// Settings of the joint method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointConfig {
    /// The optical centre's height above the floor, metres, when known.
    pub height: Option<f64>,
    /// Standard deviation of the map's lamp positions, metres: a lamp's
    /// weight, and what a residual is measured against.
    pub lamp_position_sigma_m: f64,
}

impl Default for JointConfig {
    fn default() -> Self {
        Self {
            height: None,
            lamp_position_sigma_m: 0.003,
        }
    }
}

/// One estimated quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// What it is.
    pub name: &'static str,
    /// Its value (the camera file's when undetermined).
    pub value: f64,
    /// Its standard deviation (infinite when undetermined).
    pub sigma: f64,
    /// Its unit.
    pub unit: &'static str,
    /// False when the recordings do not determine it.
    pub determined: bool,
}

/// The result of the joint method.
#[derive(Debug, Clone, PartialEq)]
pub struct JointCalibration {
    /// The corrected camera (with `mount_rotation` when the tilt was determined).
    pub camera: CameraInfo,
    /// Every quantity with its standard deviation.
    pub estimates: Vec<Estimate>,
    /// What the recordings left undetermined, and why.
    pub notes: Vec<String>,
    /// New principal point minus the old, pixels.
    pub shift_px: Vector2<f64>,
    /// The pixel that sees the world vertical, minus the old principal
    /// point: comparable with the rotation and dispersion methods' shifts.
    pub vertical_shift_px: Vector2<f64>,
    /// Each lamp's survey correction `(id, [dx, dy], sigma)`, metres: where
    /// the recordings put it relative to the map (its common part is not
    /// separable from the principal point and stays there).
    pub lamp_corrections: Vec<(u16, [f64; 2], f64)>,
    /// RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Lamp points used.
    pub points_used: usize,
    /// Points left out as outliers: (image, LED-ID).
    pub outliers: Vec<(String, u16)>,
    /// Frames used.
    pub frames_used: usize,
    /// Frames that could not be used: (image, reason).
    pub frames_refused: Vec<(String, String)>,
}

/// What the model leaves in a measured centre besides its measurement
/// noise (the lens's distortion error, the detector's small biases), pixels.
const MODEL_SIGMA_PX: f64 = 0.05;

impl JointCalibration {
    /// The map with each lamp moved by its survey correction: where the
    /// recordings put the lamps, for a map surveyed less well than the
    /// camera sees (lamps the recordings did not show are unchanged).
    pub fn corrected_map(&self, map: &LampMap) -> Result<LampMap, vlp_core::FormatError> {
        let lamps = map
            .lamps()
            .iter()
            .map(|l| {
                let mut l = l.clone();
                if let Some((_, d, _)) = self.lamp_corrections.iter().find(|(id, _, _)| *id == l.id) {
                    l.position[0] += d[0];
                    l.position[1] += d[1];
                }
                l
            })
            .collect();
        LampMap::new(lamps)
    }
}

// Indices of the global parameters.
const CX: usize = 0;
const CY: usize = 1;
const RX: usize = 2;
const RY: usize = 3;
const FOCAL: usize = 4;
const HEIGHT: usize = 5;
const LEVER_X: usize = 6;
const LEVER_Y: usize = 7;
const GLOBALS: usize = 8;

/// One used lamp point.
#[derive(Clone)]
struct Point {
    frame: usize,
    /// Index of the lamp among the lamps seen.
    lamp: usize,
    lamp_in_world: Vector3<f64>,
    observed_px: Vector2<f64>,
    weight: f64,
}

/// One used frame: its station (None: turning, with the index of its axis).
struct UsedFrame {
    known: Option<[f64; 2]>,
    axis: usize,
}

struct Model<'a> {
    base: CameraModel,
    rz_fixed: f64,
    frames: &'a [UsedFrame],
    points: &'a [Point],
    axes: usize,
    /// Lamps seen; each has a survey correction `(dx, dy)` with a prior.
    lamps: usize,
    /// `1 / lamp_position_sigma_m` (0: no survey correction).
    lamp_prior_weight: f64,
}

/// The model with only the parameters `free` varying, the others held at
/// their values in `full`: the problem the solver sees.
struct Restricted<'m, 'a> {
    model: &'m Model<'a>,
    full: &'m DVector<f64>,
    free: &'m [usize],
}

impl Restricted<'_, '_> {
    fn expand(&self, p: &DVector<f64>) -> DVector<f64> {
        let mut full = self.full.clone();
        for (k, &i) in self.free.iter().enumerate() {
            full[i] = p[k];
        }
        full
    }
}

impl Model<'_> {
    fn yaw_index(&self, frame: usize) -> usize {
        GLOBALS + 2 * self.axes + frame
    }

    fn lamp_index(&self, lamp: usize) -> usize {
        GLOBALS + 2 * self.axes + self.frames.len() + 2 * lamp
    }

    fn camera(full: &DVector<f64>, base: &CameraModel) -> CameraModel {
        let mut m = *base;
        m.cx = full[CX];
        m.cy = full[CY];
        m.fx = base.fx * (1.0 + full[FOCAL]);
        m.fy = base.fy * (1.0 + full[FOCAL]);
        m
    }

    fn predict(
        &self,
        full: &DVector<f64>,
        camera: &CameraModel,
        mount_inv: &Rotation3<f64>,
        pt: &Point,
    ) -> Vector2<f64> {
        let f = &self.frames[pt.frame];
        let yaw = full[self.yaw_index(pt.frame)];
        let c = match f.known {
            Some([x, y]) => Vector3::new(x, y, full[HEIGHT]),
            None => {
                let (s, co) = yaw.sin_cos();
                let (lx, ly) = (full[LEVER_X], full[LEVER_Y]);
                let a = GLOBALS + 2 * f.axis;
                Vector3::new(full[a] + co * lx - s * ly, full[a + 1] + s * lx + co * ly, full[HEIGHT])
            }
        };
        let l = self.lamp_index(pt.lamp);
        let lamp = pt.lamp_in_world + Vector3::new(full[l], full[l + 1], 0.0);
        let pc = mount_inv * (rz(yaw).inverse() * (lamp - c));
        camera.project(&pc).unwrap_or(Vector2::new(1e9, 1e9))
    }
}

impl Model<'_> {
    fn residual_count(&self) -> usize {
        2 * self.points.len() + 2 * self.lamps
    }

    /// The weighted reprojection residuals, then the survey priors.
    fn residuals(&self, full: &DVector<f64>, out: &mut DVector<f64>) {
        let camera = Self::camera(full, &self.base);
        let mount_inv = Rotation3::new(Vector3::new(full[RX], full[RY], self.rz_fixed)).inverse();
        for (k, pt) in self.points.iter().enumerate() {
            let r = (self.predict(full, &camera, &mount_inv, pt) - pt.observed_px) * pt.weight;
            out[2 * k] = r.x;
            out[2 * k + 1] = r.y;
        }
        // The survey's prior: each lamp within its sigma of the map.
        let n = 2 * self.points.len();
        for i in 0..2 * self.lamps {
            out[n + i] = full[self.lamp_index(0) + i] * self.lamp_prior_weight;
        }
    }
}

impl Problem for Restricted<'_, '_> {
    fn residual_count(&self) -> usize {
        self.model.residual_count()
    }

    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
        self.model.residuals(&self.expand(p), out);
    }
}

/// Which optional unknowns are free, and the bound on each's deviation.
#[derive(Clone, Copy)]
struct Optional {
    name: &'static str,
    indices: &'static [usize],
    max_sigma: f64,
    why: &'static str,
    /// Seen only with a turning recording and a recording at a known spot.
    needs_turning_and_known: bool,
}

// Decided together by backward elimination (see `joint`); the order only
// breaks ties and sets the order of the notes.
const OPTIONAL: [Optional; 3] = [
    Optional {
        name: "lever arm",
        indices: &[LEVER_X, LEVER_Y],
        max_sigma: 2e-3,
        why: "held at zero (it needs a turning recording and a known spot)",
        needs_turning_and_known: true,
    },
    Optional {
        name: "mount tilt",
        indices: &[RX, RY],
        max_sigma: 1e-3,
        why: "folded into the principal point",
        needs_turning_and_known: false,
    },
    Optional {
        name: "focal length",
        indices: &[FOCAL],
        max_sigma: 1e-3,
        why: "held at the camera file's value (with all lamps at one height only its ratio to their height above the camera is seen)",
        needs_turning_and_known: false,
    },
];

struct Fit {
    full: DVector<f64>,
    sigma: DVector<f64>,
    residuals: DVector<f64>,
    ok: bool,
}

fn fit(model: &Model<'_>, full: &DVector<f64>, free: &[usize]) -> Fit {
    let problem = Restricted { model, full, free };
    let start = DVector::from_iterator(free.len(), free.iter().map(|&i| full[i]));
    let sol = lm::solve(&problem, start, lm::Options::default());
    let full = problem.expand(&sol.params);
    let dof = model.residual_count().saturating_sub(free.len()).max(1);
    let variance = (sol.cost / dof as f64).max(1.0);
    let mut sigma = DVector::from_element(full.len(), f64::INFINITY);
    let ok = sol.normal_inverse.is_some();
    if let Some(n) = &sol.normal_inverse {
        for (k, &i) in free.iter().enumerate() {
            sigma[i] = (n[(k, k)].max(0.0) * variance).sqrt();
        }
    }
    Fit {
        full,
        sigma,
        residuals: sol.residuals,
        ok,
    }
}

/// The joint method over the recordings.
pub fn joint(
    camera: &CameraInfo,
    map: &LampMap,
    recordings: &[Recording],
    cfg: JointConfig,
) -> Result<JointCalibration, CalibError> {
    if !(cfg.lamp_position_sigma_m >= 0.0 && cfg.height.is_none_or(f64::is_finite)) {
        return Err(CalibError::Config(format!("joint settings out of range: {cfg:?}")));
    }
    let base = CameraModel::from_info(camera);
    let input_mount = camera.mount_rotation.unwrap_or([0.0; 3]);
    let mount = vlp_geom::mount_from_rotation_vector(input_mount);
    let settings = PoseSettings {
        height: cfg.height,
        lamp_position_sigma_m: cfg.lamp_position_sigma_m,
        calibration_sigma_px: 2.0,
    };
    // Each frame's pose with the camera as it is: the starting point.
    let mut frames = Vec::new();
    let mut yaws = Vec::new();
    let mut heights = Vec::new();
    let mut points = Vec::new();
    let mut refused = Vec::new();
    let mut axes: Vec<Vector2<f64>> = Vec::new();
    let mut images = Vec::new();
    let mut lamp_ids: Vec<u16> = Vec::new();
    for rec in recordings {
        let axis = axes.len();
        let mut axis_sum = Vector2::zeros();
        let mut axis_n = 0usize;
        for f in &rec.frames {
            let pose = match solve_frame(map, &base, &mount, f, settings) {
                Ok(p) => p,
                Err(e) => {
                    refused.push((f.image.clone(), e));
                    continue;
                }
            };
            let index = frames.len();
            for p in &f.points {
                let Some(lamp) = map.get(p.id) else { continue };
                // The survey error is a parameter of its own (with its
                // prior), not noise: it repeats in every frame.
                let sigma = (p.sigma_px.powi(2) + MODEL_SIGMA_PX.powi(2)).sqrt();
                let lamp_index = match lamp_ids.iter().position(|id| *id == p.id) {
                    Some(i) => i,
                    None => {
                        lamp_ids.push(p.id);
                        lamp_ids.len() - 1
                    }
                };
                points.push(Point {
                    frame: index,
                    lamp: lamp_index,
                    lamp_in_world: Vector3::from(lamp.position),
                    observed_px: p.centre_px,
                    weight: 1.0 / sigma.max(1e-3),
                });
                images.push((f.image.clone(), p.id));
            }
            frames.push(UsedFrame {
                known: match rec.station {
                    Station::Known(at) => Some(at),
                    Station::Turning => None,
                },
                axis,
            });
            yaws.push(pose.yaw);
            heights.push(pose.position.z);
            axis_sum += pose.position.xy();
            axis_n += 1;
        }
        if matches!(rec.station, Station::Turning) && axis_n > 0 {
            axes.push(axis_sum / axis_n as f64);
        }
    }
    if frames.is_empty() {
        let why = refused
            .first()
            .map_or_else(String::new, |(i, e)| format!(" ({i}: {e})"));
        return Err(CalibError::NotEnoughData(format!(
            "none of the recordings' frames could be located{why}"
        )));
    }
    let known_frames = frames.iter().filter(|f| f.known.is_some()).count();
    let lamp_prior_weight = if cfg.lamp_position_sigma_m > 0.0 {
        1.0 / cfg.lamp_position_sigma_m
    } else {
        0.0
    };
    let lamps_start = GLOBALS + 2 * axes.len() + frames.len();
    let mut full = DVector::zeros(lamps_start + 2 * lamp_ids.len());
    full[CX] = base.cx;
    full[CY] = base.cy;
    full[RX] = input_mount[0];
    full[RY] = input_mount[1];
    full[HEIGHT] = cfg.height.unwrap_or_else(|| {
        let mut h = heights.clone();
        crate::median(&mut h)
    });
    for (i, a) in axes.iter().enumerate() {
        full[GLOBALS + 2 * i] = a.x;
        full[GLOBALS + 2 * i + 1] = a.y;
    }
    for (i, y) in yaws.iter().enumerate() {
        full[GLOBALS + 2 * axes.len() + i] = *y;
    }
    let mut base_free = vec![CX, CY];
    if cfg.height.is_none() {
        base_free.push(HEIGHT);
    }
    base_free.extend(GLOBALS..lamps_start);
    if lamp_prior_weight > 0.0 {
        base_free.extend(lamps_start..full.len());
    }
    let mut notes = Vec::new();
    if known_frames == 0 {
        notes.push(
            "no recording at a known spot: the principal point is the pixel that sees the turning axis \
             (a camera off the axis moves it), as in the rotation method"
                .to_string(),
        );
    }
    let mut kept_points: Vec<usize> = (0..points.len()).collect();
    let mut outliers = Vec::new();
    let (result, free) = loop {
        let used: Vec<Point> = kept_points.iter().map(|&k| points[k].clone()).collect();
        let model = Model {
            base,
            rz_fixed: input_mount[2],
            frames: &frames,
            points: &used,
            axes: axes.len(),
            lamps: lamp_ids.len(),
            lamp_prior_weight,
        };
        // Backward elimination: every optional unknown free, then the
        // least determined one held at its prior, until the rest are
        // determined (a forward search would let one unknown's misfit hide
        // another's signature).
        let mut round_notes = Vec::new();
        let mut candidates: Vec<Optional> = OPTIONAL
            .into_iter()
            .filter(|opt| {
                let possible = !opt.needs_turning_and_known || (!axes.is_empty() && known_frames > 0);
                if !possible {
                    round_notes.push(format!("{}: {}", opt.name, opt.why));
                }
                possible
            })
            .collect();
        let (current, free) = loop {
            let mut free = base_free.clone();
            for opt in &candidates {
                free.extend_from_slice(opt.indices);
            }
            let trial = fit(&model, &full, &free);
            // How far each candidate is from determined (> 1: not).
            let worst = candidates
                .iter()
                .enumerate()
                .map(|(k, opt)| {
                    // (Infinite where the normal matrix is singular.)
                    let ratio = opt
                        .indices
                        .iter()
                        .map(|&i| trial.sigma[i] / opt.max_sigma)
                        .fold(0.0, f64::max);
                    (k, ratio)
                })
                .max_by(|a, b| a.1.total_cmp(&b.1));
            match worst {
                Some((k, ratio)) if !(ratio < 1.0) => {
                    let opt = candidates.remove(k);
                    round_notes.push(format!("{}: not determined by these recordings, {}", opt.name, opt.why));
                }
                _ if !trial.ok => {
                    return Err(CalibError::Undetermined(
                        "the principal point and headings: the frames' lamps do not fix them".into(),
                    ));
                }
                _ => break (trial, free),
            }
        };
        // Outliers: a lamp point far off every other's agreement.
        let norms: Vec<f64> = (0..used.len())
            .map(|k| Vector2::new(current.residuals[2 * k], current.residuals[2 * k + 1]).norm())
            .collect();
        let scale = robust_scale(&norms);
        let bad: Vec<usize> = norms
            .iter()
            .enumerate()
            .filter(|(_, r)| **r > OUTLIER_SIGMAS * scale)
            .map(|(k, _)| k)
            .collect();
        if !bad.is_empty() && outliers.len() < points.len() / 4 {
            for &k in bad.iter().rev() {
                let original = kept_points.remove(k);
                outliers.push(images[original].clone());
            }
            continue;
        }
        notes.extend(round_notes);
        break (current, free);
    };
    let f = &result.full;
    let s = &result.sigma;
    let is_free = |i: usize| free.contains(&i);
    let tilt_determined = is_free(RX);
    let mount_out = tilt_determined.then_some([f[RX], f[RY], input_mount[2]]);
    let pp = Vector2::new(f[CX], f[CY]);
    let out_camera = corrected_camera(camera, pp, 1.0 + f[FOCAL], mount_out.or(camera.mount_rotation));
    let model_out = Model::camera(f, &base);
    let vertical = Rotation3::new(Vector3::new(f[RX], f[RY], input_mount[2])).inverse() * Vector3::z();
    let vertical_px = model_out.project(&vertical).unwrap_or(Vector2::new(f64::NAN, f64::NAN));
    let est = |name, i: usize, unit| Estimate {
        name,
        value: f[i],
        sigma: if is_free(i) { s[i] } else { f64::INFINITY },
        unit,
        determined: is_free(i),
    };
    let mut estimates = vec![
        est("principal point u (cx)", CX, "px"),
        est("principal point v (cy)", CY, "px"),
        est("mount tilt rx", RX, "rad"),
        est("mount tilt ry", RY, "rad"),
        Estimate {
            name: "focal length fx",
            value: base.fx * (1.0 + f[FOCAL]),
            sigma: if is_free(FOCAL) {
                s[FOCAL] * base.fx
            } else {
                f64::INFINITY
            },
            unit: "px",
            determined: is_free(FOCAL),
        },
        est("camera height", HEIGHT, "m"),
    ];
    if cfg.height.is_some() {
        if let Some(h) = estimates.last_mut() {
            h.sigma = 0.0;
            h.determined = true;
        }
        notes.push("camera height: given".into());
    }
    if !axes.is_empty() {
        estimates.push(est("lever arm forward", LEVER_X, "m"));
        estimates.push(est("lever arm left", LEVER_Y, "m"));
    }
    // Back from weighted residuals to pixels.
    let squares: f64 = kept_points
        .iter()
        .enumerate()
        .map(|(k, &original)| {
            let w = points[original].weight;
            (result.residuals[2 * k] / w).powi(2) + (result.residuals[2 * k + 1] / w).powi(2)
        })
        .sum();
    let rms_px = (squares / (2 * kept_points.len()).max(1) as f64).sqrt();
    let lamp_corrections = lamp_ids
        .iter()
        .enumerate()
        .map(|(i, id)| {
            let k = lamps_start + 2 * i;
            (*id, [f[k], f[k + 1]], s[k].max(s[k + 1]))
        })
        .collect();
    Ok(JointCalibration {
        lamp_corrections,
        camera: out_camera,
        estimates,
        notes,
        shift_px: pp - Vector2::new(camera.cx(), camera.cy()),
        vertical_shift_px: vertical_px - Vector2::new(camera.cx(), camera.cy()),
        rms_px,
        points_used: kept_points.len(),
        outliers,
        frames_used: frames.len(),
        frames_refused: refused,
    })
}
