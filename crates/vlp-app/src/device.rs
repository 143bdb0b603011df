//! A V4L2 camera as a frame source (feature `v4l2`, Linux): the camera
//! node's `device` and `vlp track --device`. Without the feature, opening
//! one is an error that says how to build it.

use std::path::PathBuf;

pub use vlp_io::camera::CameraConfig;

/// Why a camera cannot be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// This build has no V4L2 support.
    #[error(
        "{}: this vlp was built without V4L2 cameras (build it with `--features v4l2`, Linux only)",
        device.display()
    )]
    NotBuilt {
        /// The device asked for.
        device: PathBuf,
    },
    /// The camera's own error (it names the device).
    #[cfg(all(feature = "v4l2", target_os = "linux"))]
    #[error(transparent)]
    Camera(#[from] vlp_io::v4l2::CameraError),
}

/// A frame from the camera, stamped by the driver (seconds, the host's
/// clock); the inner error is one lost frame (the next call reads the
/// next), the outer one a camera that failed (unplugged): the stream ends.
pub type Next = Result<Result<(vlp_core::Frame, f64), DeviceError>, DeviceError>;

#[cfg(all(feature = "v4l2", target_os = "linux"))]
mod imp {
    use vlp_io::v4l2::{CameraError, V4l2Camera};

    use super::{CameraConfig, DeviceError, Next};

    /// An open camera, streaming.
    pub struct Camera(V4l2Camera);

    impl Camera {
        /// Opens the camera and starts it streaming.
        pub fn open(config: &CameraConfig) -> Result<Self, DeviceError> {
            Ok(Self(V4l2Camera::open(config)?))
        }

        /// The device and what it delivers, for logs.
        pub fn description(&self) -> String {
            format!("{} ({})", self.0.device().display(), self.0.description())
        }

        /// Waits for the next frame.
        pub fn next_frame(&mut self) -> Next {
            match self.0.next_frame() {
                Ok(frame) => Ok(Ok(frame)),
                Err(e @ CameraError::Frame { .. }) => Ok(Err(e.into())),
                Err(e) => Err(e.into()),
            }
        }
    }
}

#[cfg(not(all(feature = "v4l2", target_os = "linux")))]
mod imp {
    use super::{CameraConfig, DeviceError, Next};

    /// No camera can be open: this type has no values.
    pub enum Camera {}

    impl Camera {
        /// Says how to build vlp with cameras.
        pub fn open(config: &CameraConfig) -> Result<Self, DeviceError> {
            Err(DeviceError::NotBuilt {
                device: config.device.clone(),
            })
        }

        /// (No camera, no description.)
        pub fn description(&self) -> String {
            match *self {}
        }

        /// (No camera, no frames.)
        pub fn next_frame(&mut self) -> Next {
            match *self {}
        }
    }
}

pub use imp::Camera;

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_camera_that_cannot_be_opened_is_named() {
        let config = crate::node_settings::DeviceOptions {
            device: Some("/dev/null".into()),
            ..Default::default()
        }
        .live(None)
        .unwrap()
        .unwrap();
        // (Without the feature a camera cannot exist: no `Ok` to match.)
        let err = Camera::open(&config).map(|_| ()).unwrap_err().to_string();
        #[cfg(all(feature = "v4l2", target_os = "linux"))]
        assert!(err.starts_with("/dev/null: cannot"), "{err}");
        #[cfg(not(all(feature = "v4l2", target_os = "linux")))]
        assert!(err.starts_with("/dev/null: this vlp was built without V4L2"), "{err}");
    }
}
