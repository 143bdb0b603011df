//! What to ask of a camera, in every build: the settings that `vlp ros
//! camera --device` and `vlp track --device` take, checked before any
//! device is touched. The camera itself is module `v4l2` (feature `v4l2`).
//!
//! Conventions: sizes in pixels, rates in frames per second, exposure in
//! microseconds; `None` keeps what the device has.

use std::path::PathBuf;

/// What to ask of the camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// The device, e.g. `/dev/video0`.
    pub device: PathBuf,
    /// Frame width in pixels (the device's current one when `None`).
    pub width: Option<u32>,
    /// Frame height in pixels (the device's current one when `None`).
    pub height: Option<u32>,
    /// Frames per second (the device's current rate when `None`).
    pub fps: Option<f64>,
    /// A fixed exposure in microseconds, automatic exposure off (the
    /// device's setting kept when `None`).
    pub exposure_us: Option<f64>,
    /// The pixel format's fourcc, e.g. `GREY` (the first of
    /// [`PREFERRED_FORMATS`] the device offers when `None`).
    pub pixel_format: Option<String>,
}

/// A setting no camera can be asked for. It names the setting by its
/// parameter name (`exposure_us`, `pixel_format`), as the parameter file
/// and the flags spell it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{setting} {value}: {why}")]
pub struct CameraConfigError {
    /// The setting.
    pub setting: &'static str,
    /// Its value, as given.
    pub value: String,
    /// What it must be.
    pub why: String,
}

impl CameraConfig {
    /// The device with its current size, rate and exposure.
    pub fn new(device: impl Into<PathBuf>) -> Self {
        Self {
            device: device.into(),
            width: None,
            height: None,
            fps: None,
            exposure_us: None,
            pixel_format: None,
        }
    }

    /// The settings are ones a camera can be asked for, and the pixel
    /// format (if given) is one vlp reads: that format, as its entry of
    /// [`PREFERRED_FORMATS`].
    pub fn check(&self) -> Result<Option<&'static str>, CameraConfigError> {
        let invalid = |setting, value: String, why: &str| CameraConfigError {
            setting,
            value,
            why: why.to_owned(),
        };
        if let Some(us) = self.exposure_us
            && !(us.is_finite() && us > 0.0)
        {
            return Err(invalid(
                "exposure_us",
                us.to_string(),
                "must be a positive number of microseconds",
            ));
        }
        if let Some(fps) = self.fps
            && !(fps.is_finite() && fps > 0.0)
        {
            return Err(invalid("fps", fps.to_string(), "must be a positive number"));
        }
        for (setting, size) in [("image_width", self.width), ("image_height", self.height)] {
            if size == Some(0) {
                return Err(invalid(setting, "0".into(), "must be at least 1 pixel"));
            }
        }
        let Some(text) = &self.pixel_format else {
            return Ok(None);
        };
        let Some(f) = fourcc_from_text(text) else {
            return Err(invalid("pixel_format", format!("`{text}`"), "not a fourcc"));
        };
        match PREFERRED_FORMATS.iter().find(|p| **p == f) {
            Some(p) => Ok(Some(*p)),
            None => Err(invalid(
                "pixel_format",
                format!("`{}`", f.trim_end()),
                &format!("not read ({} are)", PREFERRED_FORMATS.map(str::trim_end).join(", ")),
            )),
        }
    }
}

/// The pixel formats read, in the order they are chosen when the device
/// offers several: luminance first (no conversion, and 8-bit as the seed's
/// camera), then deeper luminance, YUV's Y, colour, and compressed last
/// (JPEG's blocks blur the stripes).
pub const PREFERRED_FORMATS: [&str; 10] = [
    "GREY", "Y10 ", "Y12 ", "Y16 ", "YUYV", "UYVY", "RGB3", "BGR3", "MJPG", "JPEG",
];

/// The fourcc a user typed (`GREY`, `Y10`, `y16`): four characters, padded
/// with spaces, upper case.
pub fn fourcc_from_text(text: &str) -> Option<String> {
    let t = text.trim().to_ascii_uppercase();
    (!t.is_empty() && t.len() <= 4 && t.is_ascii()).then(|| format!("{t:<4}"))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn typed_fourccs_are_padded_and_upper_case() {
        for f in PREFERRED_FORMATS {
            assert_eq!(
                fourcc_from_text(f.trim_end().to_ascii_lowercase().as_str()).as_deref(),
                Some(f)
            );
        }
        assert_eq!(fourcc_from_text("toolong"), None);
        assert_eq!(fourcc_from_text(""), None);
    }

    #[test]
    fn each_impossible_setting_is_named() {
        let ok = CameraConfig {
            width: Some(2048),
            height: Some(1536),
            fps: Some(30.0),
            exposure_us: Some(100.0),
            pixel_format: Some("y16".into()),
            ..CameraConfig::new("/dev/video0")
        };
        assert_eq!(ok.check(), Ok(Some("Y16 ")));
        assert_eq!(CameraConfig::new("/dev/video0").check(), Ok(None));
        let cases = [
            (
                CameraConfig {
                    exposure_us: Some(-5.0),
                    ..ok.clone()
                },
                "exposure_us -5: must be a positive number of microseconds",
            ),
            (
                CameraConfig {
                    fps: Some(f64::NAN),
                    ..ok.clone()
                },
                "fps NaN: must be a positive number",
            ),
            (
                CameraConfig {
                    height: Some(0),
                    ..ok.clone()
                },
                "image_height 0: must be at least 1 pixel",
            ),
            (
                CameraConfig {
                    pixel_format: Some("bayer8".into()),
                    ..ok.clone()
                },
                "pixel_format `bayer8`: not a fourcc",
            ),
            (
                CameraConfig {
                    pixel_format: Some("BA81".into()),
                    ..ok.clone()
                },
                "pixel_format `BA81`: not read (GREY, Y10, Y12, Y16, YUYV, UYVY, RGB3, BGR3, MJPG, JPEG are)",
            ),
        ];
        for (config, message) in cases {
            assert_eq!(config.check().unwrap_err().to_string(), message);
        }
    }
}
