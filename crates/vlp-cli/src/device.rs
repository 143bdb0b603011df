//! The flags of a V4L2 camera (feature `v4l2`): `vlp ros camera --device`
//! and `vlp track --device`.

use std::path::PathBuf;

use anyhow::Result;
use vlp_app::device::CameraConfig;
use vlp_app::node_settings::DeviceOptions;

/// The flags of a V4L2 camera.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct DeviceArgs {
    /// Read a V4L2 camera's frames instead, stamped as the driver hands them over (feature `v4l2`).
    #[arg(long, value_name = "/dev/videoN")]
    pub device: Option<PathBuf>,
    /// With --device: the image width in pixels [default: the camera's].
    #[arg(long, value_name = "PX")]
    pub image_width: Option<u32>,
    /// With --device: the image height in pixels [default: the camera's].
    #[arg(long, value_name = "PX")]
    pub image_height: Option<u32>,
    /// With --device: a fixed exposure in microseconds, automatic exposure off (the stripes need a short one; the seed's camera used 100) [default: the camera's setting].
    #[arg(long, value_name = "US")]
    pub exposure_us: Option<f64>,
    /// With --device: the pixel format's fourcc (GREY, Y10, Y12, Y16, YUYV, UYVY, RGB3, BGR3, MJPG, JPEG) [default: the first of these the camera offers].
    #[arg(long, value_name = "FOURCC")]
    pub pixel_format: Option<String>,
}

impl DeviceArgs {
    /// The flags as given.
    pub fn options(&self) -> DeviceOptions {
        DeviceOptions {
            device: self.device.clone(),
            image_width: self.image_width,
            image_height: self.image_height,
            exposure_us: self.exposure_us,
            pixel_format: self.pixel_format.clone(),
        }
    }

    /// The camera asked for on the command line (`fps` the rate to ask
    /// of it), `None` without `--device`; the camera's flags without it
    /// are an error.
    pub fn live(&self, fps: Option<f64>) -> Result<Option<CameraConfig>> {
        Ok(self.options().live(fps)?)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn camera_flags_need_a_device_and_sane_numbers() {
        let only_size = DeviceArgs {
            image_width: Some(640),
            ..DeviceArgs::default()
        };
        let err = only_size.live(None).unwrap_err().to_string();
        assert!(
            err.contains("--image-width is for a V4L2 camera: give --device too"),
            "{err}"
        );
        assert!(DeviceArgs::default().live(Some(30.0)).unwrap().is_none());
        let dark = DeviceArgs {
            device: Some("/dev/video0".into()),
            exposure_us: Some(-5.0),
            ..DeviceArgs::default()
        };
        assert!(dark.live(None).unwrap_err().to_string().contains("exposure_us -5"));
        let fast = DeviceArgs {
            device: Some("/dev/video0".into()),
            ..DeviceArgs::default()
        };
        assert!(fast.live(Some(f64::NAN)).is_err());
        assert_eq!(fast.live(Some(30.0)).unwrap().unwrap().fps, Some(30.0));
    }
}
