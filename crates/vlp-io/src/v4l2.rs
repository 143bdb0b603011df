//! Frames from a Linux camera through V4L2 (feature `v4l2`; `linuxvideo`,
//! which calls the kernel's ioctls directly: no C library, no bindgen).
//!
//! Conventions: a frame is stamped with the host's wall clock (seconds
//! since the Unix epoch) when the driver hands it over, so the stamp is
//! late by the driver's latency (about one frame time on USB cameras):
//! `linuxvideo` does not give the driver's own timestamp. Pixel formats
//! are read as [`crate::raw`] says (grayscale keeps its depth, colour and
//! YUV become luminance); MJPEG and JPEG frames are decoded.
//!
//! Rolling-shutter positioning needs the stripes: a short, fixed exposure
//! (tens of microseconds, the seed's camera used 1/10000 s) and no
//! automatic exposure. `exposure_us` sets both; without it the camera keeps
//! what it has, and a camera on automatic exposure will wash the stripes
//! out.

use std::path::{Path, PathBuf};

use linuxvideo::controls::Cid;
use linuxvideo::format::{Format, PixFormat, PixelFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, CapabilityFlags, Device, Fract};

use crate::camera::{CameraConfig, PREFERRED_FORMATS};
use crate::raw::{PixelLayout, RawFrameError, frame_from_raw};
use crate::{Frame, ImageError};

/// How a fourcc's frames are read.
fn layout_of(fourcc: &str) -> Option<Layout> {
    let gray16 = |bits| {
        Layout::Raw(PixelLayout::Gray16 {
            big_endian: false,
            bits,
        })
    };
    Some(match fourcc {
        "GREY" => Layout::Raw(PixelLayout::Gray8),
        "Y10 " => gray16(10),
        "Y12 " => gray16(12),
        "Y16 " => gray16(16),
        "YUYV" => Layout::Raw(PixelLayout::Yuyv),
        "UYVY" => Layout::Raw(PixelLayout::Uyvy),
        "RGB3" => Layout::Raw(PixelLayout::Colour8 {
            bgr: false,
            channels: 3,
        }),
        "BGR3" => Layout::Raw(PixelLayout::Colour8 { bgr: true, channels: 3 }),
        "MJPG" | "JPEG" => Layout::Jpeg,
        _ => return None,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Raw(PixelLayout),
    Jpeg,
}

/// A camera that could not be opened or set up, or a frame that could not
/// be read. Each names the device.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// A call to the device failed. (The kernel's error is in the
    /// message, not a `source` too: a chain printed whole says it once.)
    #[error("{device}: {what}: {cause}")]
    Device {
        /// The device.
        device: PathBuf,
        /// What was being done.
        what: String,
        /// The kernel's error.
        cause: std::io::Error,
    },
    /// The device cannot give what vlp needs, or was asked for something
    /// it does not do.
    #[error("{device}: {message}")]
    Setup {
        /// The device.
        device: PathBuf,
        /// Why.
        message: String,
    },
    /// One frame could not be read (the stream goes on).
    #[error("{device}: frame {index}: {message}")]
    Frame {
        /// The device.
        device: PathBuf,
        /// The frame's number from 0.
        index: u64,
        /// Why.
        message: String,
    },
}

/// The fourcc as text (`GREY`, `Y10 `).
fn fourcc_text(f: PixelFormat) -> String {
    f.as_fourcc().iter().map(|&b| char::from(b)).collect()
}

/// An open camera, streaming.
pub struct V4l2Camera {
    device: PathBuf,
    stream: ReadStream,
    layout: Layout,
    width: u32,
    height: u32,
    stride: usize,
    fourcc: String,
    fps: Option<f64>,
    index: u64,
}

impl V4l2Camera {
    /// Opens the device, sets the format, rate and exposure asked for, and
    /// starts streaming.
    pub fn open(config: &CameraConfig) -> Result<Self, CameraError> {
        let path = config.device.clone();
        let io = |what: &str| {
            let path = path.clone();
            let what = what.to_owned();
            move |cause| CameraError::Device {
                device: path,
                what,
                cause,
            }
        };
        let setup = |message: String| CameraError::Setup {
            device: path.clone(),
            message,
        };
        let asked_format = config.check().map_err(|e| setup(e.to_string()))?;
        let mut device = Device::open(&path).map_err(io("cannot open it as a V4L2 device"))?;
        let caps = device.capabilities().map_err(io("cannot read its capabilities"))?;
        let flags = caps.device_capabilities();
        if !flags.contains(CapabilityFlags::VIDEO_CAPTURE) {
            return Err(setup(format!(
                "{} ({}) does not capture video (single-planar)",
                caps.card(),
                caps.driver()
            )));
        }
        if !flags.contains(CapabilityFlags::STREAMING) {
            return Err(setup(format!("{} ({}) does not stream", caps.card(), caps.driver())));
        }
        let mut offered = Vec::new();
        for desc in device.formats(BufType::VIDEO_CAPTURE) {
            offered.push(fourcc_text(
                desc.map_err(io("cannot list its pixel formats"))?.pixel_format(),
            ));
        }
        let wanted: &str = match asked_format {
            Some(f) => {
                if !offered.iter().any(|o| o == f) {
                    return Err(setup(format!(
                        "pixel format `{}` is not offered (the device offers {})",
                        f.trim_end(),
                        offered.join(", ")
                    )));
                }
                f
            }
            None => PREFERRED_FORMATS
                .iter()
                .find(|f| offered.iter().any(|o| o == *f))
                .copied()
                .ok_or_else(|| {
                    setup(format!(
                        "none of its pixel formats ({}) is read ({} are)",
                        offered.join(", "),
                        PREFERRED_FORMATS.map(str::trim_end).join(", ")
                    ))
                })?,
        };
        let Format::VideoCapture(current) = device
            .format(BufType::VIDEO_CAPTURE)
            .map_err(io("cannot read its format"))?
        else {
            return Err(setup("the capture format is not single-planar".into()));
        };
        if let Some(us) = config.exposure_us {
            // V4L2_EXPOSURE_MANUAL; the absolute exposure is in 100 us units.
            device
                .write_control_raw(Cid::EXPOSURE_AUTO, 1)
                .map_err(io("cannot turn automatic exposure off"))?;
            let units = (us / 100.0).round().clamp(1.0, f64::from(i32::MAX)) as i32;
            device
                .write_control_raw(Cid::EXPOSURE_ABSOLUTE, units)
                .map_err(io(&format!("cannot set the exposure to {units} x 100 us")))?;
        }
        // Each of PREFERRED_FORMATS is four ASCII characters.
        let mut code = [b' '; 4];
        for (c, b) in code.iter_mut().zip(wanted.bytes()) {
            *c = b;
        }
        let fourcc = PixelFormat::from_fourcc(code);
        let asked = PixFormat::new(
            config.width.unwrap_or(current.width()),
            config.height.unwrap_or(current.height()),
            fourcc,
        );
        let capture = device
            .video_capture(asked)
            .map_err(io(&format!("cannot set the format {wanted}")))?;
        let got = capture.format();
        let (got_width, got_height, bytes_per_line) = (got.width(), got.height(), got.bytes_per_line());
        let got_fourcc = fourcc_text(got.pixel_format());
        let layout = layout_of(&got_fourcc).ok_or_else(|| {
            setup(format!(
                "asked for {}, the driver chose {}, which is not read",
                wanted.trim_end(),
                got_fourcc.trim_end()
            ))
        })?;
        for (name, asked, given) in [
            ("width", config.width, got_width),
            ("height", config.height, got_height),
        ] {
            if asked.is_some_and(|a| a != given) {
                return Err(setup(format!(
                    "asked for a {name} of {} pixels, the driver gives {given}",
                    asked.unwrap_or(0)
                )));
            }
        }
        let fps = match config.fps {
            Some(fps) if fps.is_finite() && fps > 0.0 => {
                let interval = capture
                    .set_frame_interval(Fract::new(1000, (fps * 1000.0).round() as u32))
                    .map_err(io(&format!("cannot set {fps} frames per second")))?;
                (interval.numerator() > 0).then(|| f64::from(interval.denominator()) / f64::from(interval.numerator()))
            }
            Some(fps) => return Err(setup(format!("{fps} frames per second: must be a positive number"))),
            None => None,
        };
        let stride = match bytes_per_line {
            0 => match layout {
                Layout::Raw(l) => l.row_bytes(got_width as usize),
                Layout::Jpeg => 0,
            },
            n => n as usize,
        };
        let stream = capture.into_stream().map_err(io("cannot start streaming"))?;
        Ok(Self {
            device: config.device.clone(),
            stream,
            layout,
            width: got_width,
            height: got_height,
            stride,
            fourcc: got_fourcc,
            fps,
            index: 0,
        })
    }

    /// What the camera delivers, for logs: `2048x1536 GREY at 30 fps`.
    pub fn description(&self) -> String {
        let rate = self.fps.map_or(String::new(), |f| format!(" at {f:.3} fps"));
        format!("{}x{} {}{rate}", self.width, self.height, self.fourcc.trim_end())
    }

    /// Waits for the next frame: the frame and its wall-clock stamp
    /// (seconds since the Unix epoch). A frame the driver marks damaged,
    /// or that does not decode, is an error of its own; the next call
    /// reads the next frame. A failure of the device itself (unplugged) is
    /// [`CameraError::Device`].
    pub fn next_frame(&mut self) -> Result<(Frame, f64), CameraError> {
        let index = self.index;
        self.index += 1;
        let (layout, width, height, stride) = (self.layout, self.width, self.height, self.stride);
        let device = self.device.clone();
        let read = self.stream.dequeue(|buf| {
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            if buf.is_error() {
                return Ok(Err("the driver marked it damaged".to_owned()));
            }
            let frame = match layout {
                Layout::Raw(l) => frame_from_raw(l, width, height, stride, &buf).map_err(|RawFrameError(e)| e),
                Layout::Jpeg => crate::decode_frame(&buf, &device).map_err(|e: ImageError| e.to_string()),
            };
            Ok(frame.map(|f| (f, stamp)))
        });
        match read {
            Ok(Ok(frame)) => Ok(frame),
            Ok(Err(message)) => Err(CameraError::Frame {
                device: self.device.clone(),
                index,
                message,
            }),
            Err(cause) => Err(CameraError::Device {
                device: self.device.clone(),
                what: format!("cannot read frame {index}"),
                cause,
            }),
        }
    }

    /// The device.
    pub fn device(&self) -> &Path {
        &self.device
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn open_err(path: &str) -> String {
        match V4l2Camera::open(&CameraConfig::new(path)) {
            Ok(_) => panic!("{path} opened as a camera"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn what_is_not_a_camera_is_named_and_refused() {
        let e = open_err("/nonexistent/video9");
        assert!(
            e.starts_with("/nonexistent/video9: cannot open it as a V4L2 device"),
            "{e}"
        );
        // A character device that is not V4L2: its capability query fails.
        let e = open_err("/dev/null");
        assert!(e.starts_with("/dev/null: cannot"), "{e}");
    }

    #[test]
    fn every_preferred_format_is_read() {
        for f in PREFERRED_FORMATS {
            assert!(layout_of(f).is_some(), "{f}");
        }
        assert!(layout_of("BA81").is_none(), "Bayer is not read");
    }
}
