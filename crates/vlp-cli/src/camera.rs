//! A V4L2 camera as a frame source (feature `v4l2`): `vlp ros camera
//! --device` and `vlp track --device`. Without the feature, asking for one
//! is an error that says how to build it.

use std::path::PathBuf;

use anyhow::Result;
use vlp_app::node_settings::DeviceOptions;
pub use vlp_io::camera::CameraConfig;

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

#[cfg(all(feature = "v4l2", target_os = "linux"))]
mod device {
    use anyhow::Result;
    use vlp_io::v4l2::{CameraError, V4l2Camera};

    /// An open camera, streaming.
    pub struct Camera(V4l2Camera);

    /// Opens the camera and starts it streaming.
    pub fn open(config: &super::CameraConfig) -> Result<Camera> {
        Ok(Camera(V4l2Camera::open(config)?))
    }

    impl Camera {
        /// The device and what it delivers, for logs.
        pub fn description(&self) -> String {
            format!("{} ({})", self.0.device().display(), self.0.description())
        }

        /// Waits for the next frame: the frame and its stamp, or why this
        /// one frame is lost (the next call reads the next). A device that
        /// fails (unplugged) is an error: the stream ends.
        pub fn next(&mut self) -> Result<Result<(vlp_core::Frame, f64), String>> {
            match self.0.next_frame() {
                Ok(frame) => Ok(Ok(frame)),
                Err(e @ CameraError::Frame { .. }) => Ok(Err(e.to_string())),
                Err(e) => Err(e.into()),
            }
        }
    }
}

/// Without the `v4l2` feature there is no camera to open.
#[cfg(not(all(feature = "v4l2", target_os = "linux")))]
mod device {
    use anyhow::{Result, bail};

    /// No camera can be open: this type has no values.
    pub enum Camera {}

    /// Says how to build vlp with cameras.
    pub fn open(config: &super::CameraConfig) -> Result<Camera> {
        bail!(
            "--device {}: this vlp was built without V4L2 cameras (build it with `--features v4l2`, Linux only)",
            config.device.display()
        )
    }

    impl Camera {
        pub fn description(&self) -> String {
            match *self {}
        }

        pub fn next(&mut self) -> Result<Result<(vlp_core::Frame, f64), String>> {
            match *self {}
        }
    }
}

pub use device::{Camera, open};

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_camera_that_cannot_be_opened_is_named() {
        let d = DeviceArgs {
            device: Some("/dev/null".into()),
            ..DeviceArgs::default()
        };
        // (Without the feature a camera cannot exist: no `Ok` to match.)
        let err = open(&d.live(None).unwrap().unwrap()).map(|_| ()).unwrap_err();
        let err = format!("{err:#}");
        #[cfg(all(feature = "v4l2", target_os = "linux"))]
        assert!(err.starts_with("/dev/null: cannot"), "{err}");
        #[cfg(not(all(feature = "v4l2", target_os = "linux")))]
        assert!(
            err.starts_with("--device /dev/null: this vlp was built without V4L2"),
            "{err}"
        );
    }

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
