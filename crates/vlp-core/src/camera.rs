//! The camera file (contract §3): ROS `camera_info` YAML plus `line_time`
//! and `exposure_time`, and optionally `mount_rotation` and
//! `stored_rotation` (how the frame files are turned from the sensor's
//! readout: a phone's portrait photo).
//!
//! Conventions: OpenCV pinhole model, pixel (u, v) = (column, row) with the
//! centre of pixel (0, 0) at (0.0, 0.0); `camera_matrix` is authoritative and
//! `projection_matrix` is written to agree with it; times in seconds;
//! `mount_rotation` is a rotation vector (radians, camera frame) taking the
//! level camera's axes to the real camera's: `world_from_camera = Rz(yaw) * mount`.

use std::fmt::Write as _;
use std::path::Path;

use serde::Deserialize;

use crate::error::{FormatError, Origin, read_text, write_text};
use crate::num::{fmt_f64, fmt_list, plain};

/// The largest mount rotation accepted, radians: a mount is "close to identity".
pub const MAX_MOUNT_ROTATION_RAD: f64 = 0.35;

/// A validated camera description.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraInfo {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels (rows).
    pub height: u32,
    /// `camera_name`.
    pub name: String,
    /// Row-major 3x3 intrinsic matrix `[fx, s, cx, 0, fy, cy, 0, 0, 1]`.
    pub camera_matrix: [f64; 9],
    /// plumb_bob coefficients `[k1, k2, p1, p2, k3]`.
    pub distortion: [f64; 5],
    /// Row-major 3x3 rectification matrix (identity for a monocular camera).
    pub rectification: [f64; 9],
    /// Row-major 3x4 projection matrix.
    pub projection: [f64; 12],
    /// Seconds between the exposure starts of two consecutive rows.
    pub line_time_s: f64,
    /// Seconds each row integrates light.
    pub exposure_time_s: f64,
    /// Fixed camera-in-mount rotation (rotation vector, radians), if calibrated.
    pub mount_rotation: Option<[f64; 3]>,
    /// How far the frame files are turned clockwise from the sensor's
    /// readout, degrees (0, 90, 180 or 270: a phone's portrait photo is
    /// stored turned a quarter). Width, height and intrinsics are the
    /// sensor's; each frame is turned back as it is read, so that its rows
    /// are the rolling shutter's.
    pub stored_rotation_deg: u16,
}

impl CameraInfo {
    /// A camera with the given intrinsics, no rectification, and a projection
    /// matrix that agrees with the camera matrix.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: impl Into<String>,
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
        distortion: [f64; 5],
        line_time_s: f64,
        exposure_time_s: f64,
    ) -> Result<Self, FormatError> {
        let mut cam = Self {
            width,
            height,
            name: name.into(),
            camera_matrix: [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            distortion,
            rectification: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            projection: [0.0; 12],
            line_time_s,
            exposure_time_s,
            mount_rotation: None,
            stored_rotation_deg: 0,
        };
        cam.sync_projection();
        cam.validate(&Origin::file("<camera>"))?;
        Ok(cam)
    }

    /// Quarter turns clockwise of the stored frames from the sensor's
    /// readout (`stored_rotation` / 90).
    pub fn stored_quarter_turns(&self) -> u8 {
        (self.stored_rotation_deg / 90 % 4) as u8
    }

    /// Focal length along u, pixels.
    pub fn fx(&self) -> f64 {
        self.camera_matrix[0]
    }
    /// Focal length along v, pixels.
    pub fn fy(&self) -> f64 {
        self.camera_matrix[4]
    }
    /// Skew (pixels; 0 for all real sensors).
    pub fn skew(&self) -> f64 {
        self.camera_matrix[1]
    }
    /// Principal point u, pixels.
    pub fn cx(&self) -> f64 {
        self.camera_matrix[2]
    }
    /// Principal point v, pixels.
    pub fn cy(&self) -> f64 {
        self.camera_matrix[5]
    }

    /// Sets the principal point and keeps the projection matrix in agreement.
    pub fn set_principal_point(&mut self, cx: f64, cy: f64) {
        self.camera_matrix[2] = cx;
        self.camera_matrix[5] = cy;
        self.sync_projection();
    }

    /// Sets the focal lengths and keeps the projection matrix in agreement.
    pub fn set_focal_lengths(&mut self, fx: f64, fy: f64) {
        self.camera_matrix[0] = fx;
        self.camera_matrix[4] = fy;
        self.sync_projection();
    }

    /// Writes `projection_matrix = [K | 0]`, as ROS does for a monocular camera.
    pub fn sync_projection(&mut self) {
        let k = self.camera_matrix;
        self.projection = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0];
    }

    /// The highest tone frequency whose stripes are at least 4 rows wide.
    pub fn max_tone_frequency_hz(&self) -> f64 {
        1.0 / (4.0 * self.line_time_s)
    }

    /// Stripe period in rows of a tone of `frequency_hz`.
    pub fn stripe_period_rows(&self, frequency_hz: f64) -> f64 {
        1.0 / (frequency_hz * self.line_time_s)
    }

    /// Reads and validates a camera file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let path = path.as_ref();
        Self::from_yaml_str(&read_text(path)?, path)
    }

    /// Writes the camera file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), FormatError> {
        write_text(path.as_ref(), &self.to_yaml_string())
    }

    /// Parses and validates camera YAML; `file` names it in errors.
    pub fn from_yaml_str(text: &str, file: impl AsRef<Path>) -> Result<Self, FormatError> {
        let origin = Origin::file(file);
        if text.trim().is_empty() {
            return Err(FormatError::Syntax {
                origin,
                message: "the file is empty".into(),
            });
        }
        let raw: RawCamera = serde_saphyr::from_str(text).map_err(|e| {
            let text = e.to_string();
            // The parser's own "error: " would follow the file's name.
            let message = text.strip_prefix("error: ").unwrap_or(&text).trim_end().to_string();
            FormatError::Syntax {
                origin: origin.clone(),
                message,
            }
        })?;
        let cam = raw.into_camera(&origin)?;
        cam.validate(&origin)?;
        Ok(cam)
    }

    /// The camera as YAML in the layout `camera_calibration` writes.
    pub fn to_yaml_string(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "image_width: {}", self.width);
        let _ = writeln!(s, "image_height: {}", self.height);
        let _ = writeln!(s, "camera_name: {}", yaml_string(&self.name));
        write_matrix(&mut s, "camera_matrix", 3, 3, &self.camera_matrix);
        let _ = writeln!(s, "distortion_model: plumb_bob");
        write_matrix(&mut s, "distortion_coefficients", 1, 5, &self.distortion);
        write_matrix(&mut s, "rectification_matrix", 3, 3, &self.rectification);
        write_matrix(&mut s, "projection_matrix", 3, 4, &self.projection);
        let _ = writeln!(s, "line_time: {}", fmt_f64(self.line_time_s));
        let _ = writeln!(s, "exposure_time: {}", fmt_f64(self.exposure_time_s));
        if let Some(m) = self.mount_rotation {
            let _ = writeln!(s, "mount_rotation: {}", fmt_list(&m));
        }
        if self.stored_rotation_deg != 0 {
            let _ = writeln!(s, "stored_rotation: {}", self.stored_rotation_deg);
        }
        s
    }

    /// Checks every rule of the format; used by every constructor.
    pub fn validate(&self, origin: &Origin) -> Result<(), FormatError> {
        let err = |field: &str, msg: String| Err(FormatError::field(origin, field, msg));
        if self.width == 0 || self.height == 0 || self.width > 65535 || self.height > 65535 {
            let field = if self.width == 0 || self.width > 65535 {
                "image_width"
            } else {
                "image_height"
            };
            return err(
                field,
                format!("{}x{} is not a usable image size (1..=65535)", self.width, self.height),
            );
        }
        let k = &self.camera_matrix;
        if k.iter().any(|&v| !plain(v)) {
            return err(
                "camera_matrix.data",
                "values must be finite numbers (and not subnormal)".into(),
            );
        }
        if !(k[0] > 0.0 && k[4] > 0.0) {
            return err(
                "camera_matrix.data",
                format!("focal lengths fx={} fy={} must be > 0", k[0], k[4]),
            );
        }
        if k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
            return err(
                "camera_matrix.data",
                "must have the form [fx, s, cx, 0, fy, cy, 0, 0, 1]".into(),
            );
        }
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        if !(k[2] > -w && k[2] < 2.0 * w && k[5] > -h && k[5] < 2.0 * h) {
            return err(
                "camera_matrix.data",
                format!(
                    "principal point ({}, {}) is far outside the {}x{} image",
                    k[2], k[5], self.width, self.height
                ),
            );
        }
        if self.distortion.iter().any(|&v| !plain(v)) {
            return err(
                "distortion_coefficients.data",
                "values must be finite numbers (and not subnormal)".into(),
            );
        }
        if self.rectification.iter().any(|&v| !plain(v)) {
            return err(
                "rectification_matrix.data",
                "values must be finite numbers (and not subnormal)".into(),
            );
        }
        if self.projection.iter().any(|&v| !plain(v)) {
            return err(
                "projection_matrix.data",
                "values must be finite numbers (and not subnormal)".into(),
            );
        }
        if !(plain(self.line_time_s) && self.line_time_s > 0.0 && self.line_time_s <= 1e-3) {
            return err(
                "line_time",
                format!("{} s is out of range (0, 1e-3] s", self.line_time_s),
            );
        }
        if !(plain(self.exposure_time_s) && self.exposure_time_s > 0.0 && self.exposure_time_s <= 1.0) {
            return err(
                "exposure_time",
                format!("{} s is out of range (0, 1] s", self.exposure_time_s),
            );
        }
        if !STORED_ROTATIONS_DEG.contains(&self.stored_rotation_deg) {
            return err(
                "stored_rotation",
                not_a_stored_rotation(self.stored_rotation_deg.into()),
            );
        }
        if let Some(m) = self.mount_rotation {
            if m.iter().any(|&v| !plain(v)) {
                return err(
                    "mount_rotation",
                    "values must be finite numbers (and not subnormal)".into(),
                );
            }
            let angle = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
            if angle > MAX_MOUNT_ROTATION_RAD {
                return err(
                    "mount_rotation",
                    format!("{angle:.3} rad is more than the {MAX_MOUNT_ROTATION_RAD} rad a mount can be off"),
                );
            }
        }
        Ok(())
    }
}

fn write_matrix(s: &mut String, name: &str, rows: usize, cols: usize, data: &[f64]) {
    let _ = writeln!(s, "{name}:");
    let _ = writeln!(s, "  rows: {rows}");
    let _ = writeln!(s, "  cols: {cols}");
    let _ = writeln!(s, "  data: {}", fmt_list(data));
}

/// A YAML scalar for a name: plain where that is unambiguous, quoted otherwise.
fn yaml_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        && !s.starts_with('-')
        && s.parse::<f64>().is_err()
        && !matches!(
            s.to_ascii_lowercase().as_str(),
            "true" | "false" | "null" | "yes" | "no" | "on" | "off" | "y" | "n" | "~"
        );
    if plain {
        s.to_string()
    } else {
        // A JSON string is a valid double-quoted YAML scalar.
        serde_json::Value::String(s.to_string()).to_string()
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMatrix {
    rows: Option<Int>,
    cols: Option<Int>,
    data: Option<Vec<Num>>,
}

/// The turns a frame may be stored with, degrees counter-clockwise.
const STORED_ROTATIONS_DEG: [u16; 4] = [0, 90, 180, 270];

fn not_a_stored_rotation(deg: i64) -> String {
    format!("{deg} degrees: a frame is stored turned by 0, 90, 180 or 270")
}

/// A number as the file writes it: a quoted `"1100"` is text, not 1100.
#[derive(Clone, Copy)]
struct Num(f64);

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Num;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (not quoted)")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Num, E> {
                Ok(Num(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Num, E> {
                Ok(Num(v as f64))
            }
        }
        d.deserialize_any(V)
    }
}

/// A whole number as the file writes it (not quoted).
#[derive(Clone, Copy)]
struct Int(i64);

impl<'de> Deserialize<'de> for Int {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Int;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a whole number (not quoted)")
            }
            fn visit_i64<E>(self, v: i64) -> Result<Int, E> {
                Ok(Int(v))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Int, E> {
                i64::try_from(v)
                    .map(Int)
                    .map_err(|_| E::custom(format!("{v} is too large")))
            }
        }
        d.deserialize_any(V)
    }
}

fn nums(v: Option<Vec<Num>>) -> Option<Vec<f64>> {
    v.map(|v| v.into_iter().map(|n| n.0).collect())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCamera {
    image_width: Option<Int>,
    image_height: Option<Int>,
    camera_name: Option<String>,
    camera_matrix: Option<RawMatrix>,
    distortion_model: Option<String>,
    distortion_coefficients: Option<RawMatrix>,
    rectification_matrix: Option<RawMatrix>,
    projection_matrix: Option<RawMatrix>,
    line_time: Option<Num>,
    exposure_time: Option<Num>,
    mount_rotation: Option<Vec<Num>>,
    stored_rotation: Option<Int>,
}

fn required<T>(v: Option<T>, origin: &Origin, field: &str) -> Result<T, FormatError> {
    v.ok_or_else(|| FormatError::field(origin, field, "missing"))
}

fn matrix<const N: usize>(
    m: Option<RawMatrix>,
    origin: &Origin,
    field: &str,
    rows: i64,
    cols: i64,
) -> Result<[f64; N], FormatError> {
    let m = required(m, origin, field)?;
    let r = required(m.rows.map(|i| i.0), origin, &format!("{field}.rows"))?;
    let c = required(m.cols.map(|i| i.0), origin, &format!("{field}.cols"))?;
    if r != rows || c != cols {
        return Err(FormatError::field(
            origin,
            format!("{field}.rows"),
            format!("must be {rows} x {cols}, found {r} x {c}"),
        ));
    }
    let data = required(nums(m.data), origin, &format!("{field}.data"))?;
    let n = data.len();
    data.try_into().map_err(|_| {
        FormatError::field(
            origin,
            format!("{field}.data"),
            format!("expected {N} values ({rows} x {cols}), found {n}"),
        )
    })
}

fn dimension(v: Option<i64>, origin: &Origin, field: &str) -> Result<u32, FormatError> {
    let v = required(v, origin, field)?;
    u32::try_from(v)
        .ok()
        .filter(|&d| d > 0 && d <= 65535)
        .ok_or_else(|| FormatError::field(origin, field, format!("{v} is out of range 1..=65535")))
}

impl RawCamera {
    fn into_camera(self, origin: &Origin) -> Result<CameraInfo, FormatError> {
        let width = dimension(self.image_width.map(|i| i.0), origin, "image_width")?;
        let height = dimension(self.image_height.map(|i| i.0), origin, "image_height")?;
        let model = required(self.distortion_model, origin, "distortion_model")?;
        if model != "plumb_bob" {
            return Err(FormatError::field(
                origin,
                "distortion_model",
                format!("`{model}` is not supported (the contract's model is \"plumb_bob\")"),
            ));
        }
        let mount_rotation = match nums(self.mount_rotation) {
            None => None,
            Some(v) => {
                let n = v.len();
                Some(v.try_into().map_err(|_| {
                    FormatError::field(
                        origin,
                        "mount_rotation",
                        format!("expected 3 values [rx, ry, rz], found {n}"),
                    )
                })?)
            }
        };
        Ok(CameraInfo {
            width,
            height,
            name: self.camera_name.unwrap_or_default(),
            camera_matrix: matrix(self.camera_matrix, origin, "camera_matrix", 3, 3)?,
            distortion: matrix(self.distortion_coefficients, origin, "distortion_coefficients", 1, 5)?,
            rectification: matrix(self.rectification_matrix, origin, "rectification_matrix", 3, 3)?,
            projection: matrix(self.projection_matrix, origin, "projection_matrix", 3, 4)?,
            line_time_s: required(self.line_time.map(|n| n.0), origin, "line_time")?,
            exposure_time_s: required(self.exposure_time.map(|n| n.0), origin, "exposure_time")?,
            mount_rotation,
            stored_rotation_deg: match self.stored_rotation.map(|i| i.0) {
                None => 0,
                Some(d) => u16::try_from(d)
                    .ok()
                    .filter(|d| STORED_ROTATIONS_DEG.contains(d))
                    .ok_or_else(|| FormatError::field(origin, "stored_rotation", not_a_stored_rotation(d)))?,
            },
        })
    }
}
