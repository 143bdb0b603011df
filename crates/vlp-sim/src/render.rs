//! The rolling-shutter renderer.
//!
//! Per lamp: a downward-facing disk or rectangle, uniformly bright or with
//! a real lamp's radiance profile ([`crate::lamp`]). Per row r: the
//! exposure window `[t_r, t_r + exposure_time]`, `t_r = t0 + r * line_time`,
//! over which the lamp's waveform is integrated exactly, and the camera pose
//! at the window's midpoint (a moving camera sees its rows from different
//! places). Per pixel: the fraction of the pixel's footprint on the lamp's
//! plane that lies inside the disk, found from the pixel's corner rays
//! (through the lens model, so distortion is exact) and, where the disk's
//! edge crosses the pixel, from `supersampling^2` sub-pixel rays (every
//! pixel of a lamp whose radiance has fine detail, such as LED chips). The
//! lens's defocus blurs that image before the rows are modulated: the tone
//! is in the light, the row's exposure in the sensor, so a blurred lamp
//! keeps sharp stripes. Lamps are drawn nearest first; each is hidden where
//! nearer ones already cover a pixel (the housings are opaque).

use nalgebra::{Rotation3, Vector2, Vector3};
use vlp_core::{Gray16, LampShape, LedTruth};
use vlp_geom::{CameraModel, CameraPose};

use crate::lamp::{Emitter, RadianceProfile};
use crate::rng::{Stream, stream};
use crate::sensor::{SensorConfig, add_radiation, expose, hot_pixels};
use crate::waveform::Waveform;

/// One lamp as the simulator sees it (true position, not the map's).
#[derive(Debug, Clone, PartialEq)]
pub struct SimLamp {
    /// LED-ID (reported in the truth).
    pub id: u16,
    /// True centre of the emitting surface, world frame, metres.
    pub position: Vector3<f64>,
    /// Disk radius, metres (for a rectangle, that of the disk of equal
    /// area; its outline is `shape`'s).
    pub radius: f64,
    /// Disk or rectangle.
    pub shape: LampShape,
    /// How its surface shines.
    pub profile: RadianceProfile,
    /// Brightness relative to the sensor's `lamp_level` (1 = nominal).
    pub brightness: f64,
}

impl SimLamp {
    /// A flat disk of `radius` metres at nominal brightness.
    pub fn disk(id: u16, position: Vector3<f64>, radius: f64) -> Self {
        Self {
            id,
            position,
            radius,
            shape: LampShape::Disk,
            profile: RadianceProfile::Flat,
            brightness: 1.0,
        }
    }

    /// The lamp's outline and radiance.
    pub fn emitter(&self) -> Emitter {
        Emitter::new(self.shape, self.radius, self.profile)
    }
}

/// Everything fixed for a run: the true camera, the true lamps, the sensor.
#[derive(Debug, Clone)]
pub struct RendererConfig {
    /// The true camera (with its real principal point and focal length).
    pub camera: CameraModel,
    /// Seconds between row starts.
    pub line_time_s: f64,
    /// Seconds each row integrates.
    pub exposure_time_s: f64,
    /// The camera's fixed tilt in its mount.
    pub mount: Rotation3<f64>,
    /// The lamps.
    pub lamps: Vec<SimLamp>,
    /// Sensor and light.
    pub sensor: SensorConfig,
    /// Seed of the per-frame noise streams.
    pub seed: u64,
}

/// One frame to render.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSpec {
    /// Frame index (selects its random streams).
    pub index: u32,
    /// Timestamp: the exposure midpoint of the middle row, seconds.
    pub t: f64,
    /// Optical centre at `t`, world frame.
    pub position: Vector3<f64>,
    /// Heading at `t`.
    pub yaw: f64,
    /// Velocity of the optical centre, m/s.
    pub velocity: Vector3<f64>,
    /// Turn rate about world +z, rad/s.
    pub yaw_rate: f64,
    /// The robot's roll and pitch, radians (`world_from_base = Rz(yaw)
    /// Ry(pitch) Rx(roll)`, the camera's mount on top): zero on a level
    /// floor.
    pub roll_pitch: [f64; 2],
    /// Each lamp's waveform in this frame (same order as the lamps).
    pub waveforms: Vec<Waveform>,
    /// Each lamp's brightness in this frame relative to its own (same
    /// order; a lamp that dies or dims while the recording runs), or empty:
    /// every lamp as bright as always.
    pub brightness: Vec<f64>,
}

impl FrameSpec {
    /// The frame's ground truth, with the lamps the renderer saw in it.
    pub fn truth(&self, image: impl Into<String>, leds: Vec<LedTruth>) -> vlp_core::FrameTruth {
        vlp_core::FrameTruth {
            frame: self.index,
            image: image.into(),
            t: self.t,
            x: self.position.x,
            y: self.position.y,
            z: self.position.z,
            yaw: self.yaw,
            roll: self.roll_pitch[0],
            pitch: self.roll_pitch[1],
            leds,
        }
    }
}

/// A configuration the renderer cannot use.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A value is out of range.
    #[error("simulator: `{field}`: {message}")]
    Invalid {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> SimError {
    SimError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

const BOUNDARY_POINTS: usize = 72;

/// The renderer: built once per run, buffers allocated once.
#[derive(Debug)]
pub struct Renderer {
    cfg: RendererConfig,
    /// Squared normalized radius of the lens model's valid field.
    field_r2: f64,
    /// The halo's blur kernel.
    kernel: Vec<f32>,
    /// The lens's defocus kernel (empty when in focus).
    defocus: Vec<f32>,
    hot: Vec<(usize, f32)>,
    /// Ambient light after vignetting, plus hot-pixel dark signal.
    base: Vec<f32>,
    signal: Vec<f32>,
    corners: Vec<Vector2<f64>>,
    /// Per pixel, how much of it nearer lamps already cover (their
    /// housings are opaque: a lower lamp hides a higher one behind it).
    occluded: Vec<f32>,
    coverage: Vec<f32>,
    blurred: Vec<f32>,
    scratch: Vec<f32>,
}

/// A pixel rectangle `[u0, u1) x [v0, v1)`.
#[derive(Debug, Clone, Copy)]
struct Rect {
    u0: usize,
    v0: usize,
    u1: usize,
    v1: usize,
}

impl Rect {
    fn w(&self) -> usize {
        self.u1 - self.u0
    }
    fn h(&self) -> usize {
        self.v1 - self.v0
    }
}

impl Renderer {
    /// Validates the configuration and allocates the buffers.
    pub fn new(cfg: RendererConfig) -> Result<Self, SimError> {
        cfg.sensor
            .validate()
            .map_err(|(f, m)| invalid(format!("sensor.{f}"), m))?;
        if !(cfg.line_time_s > 0.0 && cfg.exposure_time_s > 0.0) {
            return Err(invalid("camera", "line_time and exposure_time must be > 0"));
        }
        for lamp in &cfg.lamps {
            if !(lamp.radius > 0.0 && lamp.radius.is_finite()) {
                return Err(invalid(format!("lamp {}", lamp.id), "radius must be > 0"));
            }
            if !(lamp.brightness >= 0.0 && lamp.brightness.is_finite()) {
                return Err(invalid(format!("lamp {}", lamp.id), "brightness must be >= 0"));
            }
        }
        let (w, h) = (cfg.camera.width as usize, cfg.camera.height as usize);
        // The fixed pattern belongs to the sensor, not the recording.
        let mut rng = stream(cfg.sensor.pattern_seed, Stream::Sensor, 0);
        let hot = hot_pixels(&cfg.sensor, cfg.camera.width, cfg.camera.height, &mut rng);
        let mut base = vec![0f32; w * h];
        if cfg.sensor.ambient > 0.0 {
            for v in 0..h {
                for u in 0..w {
                    let vig = vignetting(&cfg, Vector2::new(u as f64, v as f64));
                    base[v * w + u] = (cfg.sensor.ambient * vig) as f32;
                }
            }
        }
        for &(i, level) in &hot {
            if let Some(p) = base.get_mut(i) {
                *p += level;
            }
        }
        Ok(Self {
            signal: vec![0f32; w * h],
            field_r2: cfg.camera.field_limit_r2(),
            kernel: if cfg.sensor.bloom_strength > 0.0 {
                gaussian_kernel(cfg.sensor.bloom_sigma_px)
            } else {
                Vec::new()
            },
            defocus: if cfg.sensor.defocus_px > 0.0 {
                gaussian_kernel(cfg.sensor.defocus_px)
            } else {
                Vec::new()
            },
            occluded: vec![0f32; w * h],
            cfg,
            hot,
            base,
            corners: Vec::new(),
            coverage: Vec::new(),
            blurred: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// A renderer with the same configuration and fixed pattern, with its
    /// own buffers (cheaper than [`Renderer::new`]: nothing is recomputed).
    pub fn clone_for_worker(&self) -> Self {
        Self {
            cfg: self.cfg.clone(),
            field_r2: self.field_r2,
            kernel: self.kernel.clone(),
            defocus: self.defocus.clone(),
            hot: self.hot.clone(),
            base: self.base.clone(),
            signal: vec![0f32; self.signal.len()],
            occluded: vec![0f32; self.signal.len()],
            corners: Vec::new(),
            coverage: Vec::new(),
            blurred: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &RendererConfig {
        &self.cfg
    }

    /// Number of hot pixels of the sensor.
    pub fn hot_pixel_count(&self) -> usize {
        self.hot.len()
    }

    /// Renders one frame into `out` (resized to the camera) and returns the
    /// truth of the lamps whose centre is in view.
    pub fn render_into(&mut self, frame: &FrameSpec, out: &mut Gray16) -> Result<Vec<LedTruth>, SimError> {
        if frame.waveforms.len() != self.cfg.lamps.len() {
            return Err(invalid(
                "waveforms",
                format!("{} waveforms for {} lamps", frame.waveforms.len(), self.cfg.lamps.len()),
            ));
        }
        if !frame.brightness.is_empty() && frame.brightness.len() != self.cfg.lamps.len() {
            return Err(invalid(
                "brightness",
                format!(
                    "{} brightnesses for {} lamps",
                    frame.brightness.len(),
                    self.cfg.lamps.len()
                ),
            ));
        }
        let (w, h) = (self.cfg.camera.width, self.cfg.camera.height);
        self.signal.copy_from_slice(&self.base);
        self.occluded.fill(0.0);
        // Nearest lamps first, so that each lamp is hidden where a nearer
        // one covers it.
        let mut order: Vec<usize> = (0..self.cfg.lamps.len()).collect();
        let depth = |l: &SimLamp| (l.position.z - frame.position.z).abs();
        order.sort_by(|&a, &b| depth(&self.cfg.lamps[a]).total_cmp(&depth(&self.cfg.lamps[b])));
        let mut hidden = vec![false; self.cfg.lamps.len()];
        for &i in &order {
            let mut lamp = self.cfg.lamps[i].clone();
            lamp.brightness *= frame.brightness.get(i).copied().unwrap_or(1.0);
            let waveform = &frame.waveforms[i];
            hidden[i] = self.render_lamp(&lamp, waveform, frame);
        }
        let mut truth = Vec::new();
        for (i, lamp) in self.cfg.lamps.iter().enumerate() {
            if let Some(mut t) = self.lamp_truth(lamp, frame) {
                // A lamp partly hidden by a nearer one is not seen whole.
                t.complete &= !hidden[i];
                truth.push(t);
            }
        }
        let mut rng = stream(self.cfg.seed, Stream::Noise, u64::from(frame.index));
        add_radiation(&self.cfg.sensor, &mut self.signal, w, h, &mut rng);
        if out.width() != w || out.height() != h {
            *out = Gray16::new(w, h);
        }
        expose(&self.cfg.sensor, &self.signal, out.as_mut_slice(), &mut rng);
        Ok(truth)
    }

    /// Renders one frame into a new image.
    pub fn render(&mut self, frame: &FrameSpec) -> Result<(Gray16, Vec<LedTruth>), SimError> {
        let mut out = Gray16::new(self.cfg.camera.width, self.cfg.camera.height);
        let truth = self.render_into(frame, &mut out)?;
        Ok((out, truth))
    }

    /// Pose of the camera at the exposure midpoint of row `row`.
    fn row_pose(&self, frame: &FrameSpec, row: f64) -> CameraPose {
        let mid = (f64::from(self.cfg.camera.height) - 1.0) / 2.0;
        let dt = (row - mid) * self.cfg.line_time_s;
        CameraPose {
            position: frame.position + frame.velocity * dt,
            yaw: frame.yaw + frame.yaw_rate * dt,
            mount: Rotation3::from_euler_angles(frame.roll_pitch[0], frame.roll_pitch[1], 0.0) * self.cfg.mount,
        }
    }

    /// Start of the exposure window of row `row`.
    fn row_start(&self, frame: &FrameSpec, row: usize) -> f64 {
        let mid = (f64::from(self.cfg.camera.height) - 1.0) / 2.0;
        frame.t + (row as f64 - mid) * self.cfg.line_time_s - self.cfg.exposure_time_s / 2.0
    }

    /// Projects a world point; `None` behind the camera or outside the lens
    /// model's valid field (where distortion would fold it back into view).
    fn project(&self, pose: &CameraPose, p_world: &Vector3<f64>) -> Option<Vector2<f64>> {
        let pc = pose.world_to_camera(p_world);
        if pc.z <= 0.0 || (pc.x * pc.x + pc.y * pc.y) > self.field_r2 * pc.z * pc.z {
            return None;
        }
        self.cfg.camera.project(&pc)
    }

    /// The outline grown by `grow` metres, projected.
    fn boundary_pixels(&self, lamp: &SimLamp, pose: &CameraPose, grow: f64) -> Option<Vec<Vector2<f64>>> {
        lamp.emitter()
            .boundary(BOUNDARY_POINTS, grow)
            .into_iter()
            .map(|q| self.project(pose, &(lamp.position + Vector3::new(q.x, q.y, 0.0))))
            .collect()
    }

    /// The pixels the lamp (and its halo) can touch during the frame.
    fn lamp_rect(&self, lamp: &SimLamp, frame: &FrameSpec) -> Option<Rect> {
        let h = f64::from(self.cfg.camera.height);
        let margin =
            2.0 + if self.cfg.sensor.bloom_strength > 0.0 {
                4.0 * self.cfg.sensor.bloom_sigma_px
            } else {
                0.0
            } + 4.0 * self.cfg.sensor.defocus_px;
        let reach = lamp.emitter().reach();
        let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
        for row in [0.0, (h - 1.0) / 2.0, h - 1.0] {
            let pts = self.boundary_pixels(lamp, &self.row_pose(frame, row), reach)?;
            for p in pts {
                lo = lo.inf(&p);
                hi = hi.sup(&p);
            }
        }
        let (w, hh) = (f64::from(self.cfg.camera.width), h);
        let u0 = (lo.x - margin).floor().max(0.0);
        let v0 = (lo.y - margin).floor().max(0.0);
        let u1 = (hi.x + margin).ceil().min(w);
        let v1 = (hi.y + margin).ceil().min(hh);
        if !(u0 < u1 && v0 < v1 && u0.is_finite() && v0.is_finite()) {
            return None;
        }
        // A lamp that would fill a huge part of the frame is a camera
        // touching it; the rectangle is still bounded by the image.
        Some(Rect {
            u0: u0 as usize,
            v0: v0 as usize,
            u1: u1 as usize,
            v1: v1 as usize,
        })
    }

    /// Renders one lamp, hidden where nearer lamps already cover the
    /// pixels; returns whether any part of it was hidden.
    fn render_lamp(&mut self, lamp: &SimLamp, waveform: &Waveform, frame: &FrameSpec) -> bool {
        let Some(rect) = self.lamp_rect(lamp, frame) else {
            return false;
        };
        let (rw, rh) = (rect.w(), rect.h());
        // Normalized (undistorted) coordinates of every pixel corner.
        self.corners.clear();
        self.corners.reserve((rw + 1) * (rh + 1));
        for j in 0..=rh {
            for i in 0..=rw {
                let px = Vector2::new((rect.u0 + i) as f64 - 0.5, (rect.v0 + j) as f64 - 0.5);
                let n = self
                    .cfg
                    .camera
                    .unproject(px)
                    .ok()
                    .filter(|n| n.norm_squared() <= self.field_r2)
                    .unwrap_or(Vector2::repeat(f64::NAN));
                self.corners.push(n);
            }
        }
        self.coverage.clear();
        self.coverage.resize(rw * rh, 0.0);
        let s = self.cfg.sensor.supersampling as usize;
        let emitter = lamp.emitter();
        let (flat, fine, reach) = (emitter.is_flat(), emitter.is_fine(), emitter.reach());
        for j in 0..rh {
            let row = rect.v0 + j;
            let pose = self.row_pose(frame, row as f64);
            let rot = pose.world_from_camera();
            let hit = |n: Vector2<f64>| -> Option<Vector2<f64>> {
                let d = rot * Vector3::new(n.x, n.y, 1.0);
                let dz = lamp.position.z - pose.position.z;
                if d.z * dz <= 0.0 || d.z.is_nan() {
                    return None;
                }
                let t = dz / d.z;
                Some(Vector2::new(
                    pose.position.x + t * d.x - lamp.position.x,
                    pose.position.y + t * d.y - lamp.position.y,
                ))
            };
            // The mean of `weight` over the pixel's sub-pixel rays.
            let supersample = |c: &[Vector2<f64>; 4], weight: &dyn Fn(Vector2<f64>) -> f64| {
                let mut sum = 0.0;
                for sj in 0..s {
                    let fy = (sj as f64 + 0.5) / s as f64;
                    let left = c[0] + (c[2] - c[0]) * fy;
                    let right = c[1] + (c[3] - c[1]) * fy;
                    for si in 0..s {
                        let fx = (si as f64 + 0.5) / s as f64;
                        if let Some(p) = hit(left + (right - left) * fx) {
                            sum += weight(p);
                        }
                    }
                }
                sum / (s * s) as f64
            };
            for i in 0..rw {
                let c = [
                    self.corners[j * (rw + 1) + i],
                    self.corners[j * (rw + 1) + i + 1],
                    self.corners[(j + 1) * (rw + 1) + i],
                    self.corners[(j + 1) * (rw + 1) + i + 1],
                ];
                let (Some(h0), Some(h1), Some(h2), Some(h3)) = (hit(c[0]), hit(c[1]), hit(c[2]), hit(c[3])) else {
                    continue;
                };
                let hits = [h0, h1, h2, h3];
                let diag = (hits[0] - hits[3]).norm().max((hits[1] - hits[2]).norm());
                let cov = {
                    let sd = hits.map(|p| emitter.signed_distance(p));
                    let nearest = sd.iter().copied().fold(f64::INFINITY, f64::min);
                    let farthest = sd.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    if nearest > diag + reach {
                        0.0
                    } else if flat {
                        // The outline is convex: all corners inside -> the
                        // pixel is. Else a count of the rays inside (sums of
                        // ones are exact).
                        if hits.iter().all(|p| emitter.contains(*p)) {
                            1.0
                        } else {
                            supersample(&c, &|p| f64::from(u8::from(emitter.contains(p))))
                        }
                    } else if !fine && (farthest < -diag || nearest > diag) {
                        // Wholly inside or wholly in the glow: the smooth
                        // radiance at the pixel's centre.
                        emitter.radiance((hits[0] + hits[1] + hits[2] + hits[3]) / 4.0)
                    } else {
                        supersample(&c, &|p| emitter.radiance(p))
                    }
                };
                self.coverage[j * rw + i] = cov as f32;
            }
        }
        if !self.defocus.is_empty() {
            // The lens's blur of the lamp's image; the rows are modulated
            // after it, in the sensor.
            gaussian_blur(
                &self.coverage,
                &mut self.blurred,
                &mut self.scratch,
                rw,
                rh,
                &self.defocus,
            );
            std::mem::swap(&mut self.coverage, &mut self.blurred);
        }
        // What nearer lamps hide of this one, and what this one hides of
        // the lamps behind it.
        let width = self.cfg.camera.width as usize;
        let mut hidden = false;
        for j in 0..rh {
            for i in 0..rw {
                let k = (rect.v0 + j) * width + rect.u0 + i;
                let (Some(cov), Some(occ)) = (self.coverage.get_mut(j * rw + i), self.occluded.get_mut(k)) else {
                    continue;
                };
                if *cov > 0.0 {
                    let visible = *cov * (1.0 - *occ).max(0.0);
                    hidden |= visible < *cov - 1e-4;
                    *occ = (*occ + visible).min(1.0);
                    *cov = visible;
                }
            }
        }
        let bloom = self.cfg.sensor.bloom_strength;
        if bloom > 0.0 {
            gaussian_blur(
                &self.coverage,
                &mut self.blurred,
                &mut self.scratch,
                rw,
                rh,
                &self.kernel,
            );
        }
        let level = self.cfg.sensor.lamp_level * lamp.brightness;
        for j in 0..rh {
            let row = rect.v0 + j;
            let on = waveform.mean_over(self.row_start(frame, row), self.cfg.exposure_time_s);
            if on <= 0.0 {
                continue;
            }
            for i in 0..rw {
                let mut light = f64::from(self.coverage[j * rw + i]);
                if bloom > 0.0 {
                    light += bloom * f64::from(self.blurred[j * rw + i]);
                }
                if light <= 0.0 {
                    continue;
                }
                let vig = if self.cfg.sensor.vignetting {
                    let n = (self.corners[j * (rw + 1) + i] + self.corners[(j + 1) * (rw + 1) + i + 1]) / 2.0;
                    cos4(n)
                } else {
                    1.0
                };
                if let Some(p) = self.signal.get_mut(row * width + rect.u0 + i) {
                    *p += (level * vig * on * light) as f32;
                }
            }
        }
        hidden
    }

    fn lamp_truth(&self, lamp: &SimLamp, frame: &FrameSpec) -> Option<LedTruth> {
        let cam = &self.cfg.camera;
        // The lamp's centre is seen by the row it falls on: iterate the row.
        let mut row = (f64::from(cam.height) - 1.0) / 2.0;
        let mut px = Vector2::zeros();
        for _ in 0..4 {
            px = self.project(&self.row_pose(frame, row), &lamp.position)?;
            row = px.y.clamp(0.0, f64::from(cam.height) - 1.0);
        }
        if !cam.contains(px) {
            return None;
        }
        let boundary = self.boundary_pixels(lamp, &self.row_pose(frame, row), 0.0)?;
        let complete = boundary.iter().all(|p| cam.contains(*p));
        let radius_px = boundary.iter().map(|p| (p - px).norm()).sum::<f64>() / boundary.len() as f64;
        Some(LedTruth {
            id: lamp.id,
            u: px.x,
            v: px.y,
            radius_px,
            complete,
        })
    }
}

fn vignetting(cfg: &RendererConfig, px: Vector2<f64>) -> f64 {
    if !cfg.sensor.vignetting {
        return 1.0;
    }
    cfg.camera.unproject(px).map(cos4).unwrap_or(0.0)
}

/// cos^4 of the angle between a ray `(x, y, 1)` and the optical axis.
fn cos4(n: Vector2<f64>) -> f64 {
    let c2 = 1.0 / (1.0 + n.norm_squared());
    c2 * c2
}

/// Separable Gaussian blur of a `w x h` buffer (zero outside).
/// A normalised Gaussian kernel of `2 * ceil(3 sigma) + 1` taps.
fn gaussian_kernel(sigma: f64) -> Vec<f32> {
    let radius = (3.0 * sigma).ceil().max(0.0) as usize;
    let k: Vec<f64> = (0..=2 * radius)
        .map(|i| {
            let x = i as f64 - radius as f64;
            (-x * x / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let sum: f64 = k.iter().sum();
    k.iter().map(|v| (v / sum) as f32).collect()
}

/// Separable blur of a `w x h` buffer with a centred kernel (zero outside).
fn gaussian_blur(src: &[f32], dst: &mut Vec<f32>, tmp: &mut Vec<f32>, w: usize, h: usize, kernel: &[f32]) {
    let radius = kernel.len() / 2;
    tmp.clear();
    tmp.resize(w * h, 0.0);
    dst.clear();
    dst.resize(w * h, 0.0);
    // Rows, then columns: the same 1-D pass with the strides swapped.
    convolve_lines(src, tmp, kernel, radius, h, w, w, 1);
    convolve_lines(tmp, dst, kernel, radius, w, h, 1, w);
}

/// Convolves `lines` lines of `len` samples (line i starts at
/// `i * line_stride`, samples `step` apart) with a centred kernel.
#[allow(clippy::too_many_arguments)]
fn convolve_lines(
    src: &[f32],
    dst: &mut [f32],
    kernel: &[f32],
    radius: usize,
    lines: usize,
    len: usize,
    line_stride: usize,
    step: usize,
) {
    for line in 0..lines {
        let base = line * line_stride;
        for i in 0..len {
            let mut acc = 0f32;
            for (k, &kv) in kernel.iter().enumerate() {
                let j = i as isize + k as isize - radius as isize;
                if j >= 0 && (j as usize) < len {
                    acc += kv * src[base + j as usize * step];
                }
            }
            dst[base + i * step] = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_the_energy_and_the_centre() {
        let (w, h) = (41, 31);
        let mut src = vec![0f32; w * h];
        src[15 * w + 20] = 1.0;
        let (mut dst, mut tmp) = (Vec::new(), Vec::new());
        let kernel = gaussian_kernel(3.0);
        assert_eq!(kernel.len(), 19);
        gaussian_blur(&src, &mut dst, &mut tmp, w, h, &kernel);
        let sum: f32 = dst.iter().sum();
        assert!((sum - 1.0).abs() < 1e-5, "{sum}");
        let (mut cx, mut cy, mut vx) = (0.0, 0.0, 0.0);
        for (i, &v) in dst.iter().enumerate() {
            cx += v * (i % w) as f32;
            cy += v * (i / w) as f32;
            vx += v * ((i % w) as f32 - 20.0).powi(2);
        }
        assert!((cx - 20.0).abs() < 1e-4 && (cy - 15.0).abs() < 1e-4);
        // A Gaussian truncated at 3 sigma keeps ~97 % of its variance.
        assert!((vx.sqrt() - 3.0).abs() < 0.1, "sigma {}", vx.sqrt());
    }
}
