//! Camera images between ROS messages and vlp frames.

use vlp_core::Frame;
use vlp_io::raw::PixelLayout;

use crate::msg::{CompressedImage, Header, Image};

/// Why an image message is not a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageMsgError {
    /// An encoding vlp does not read.
    #[error(
        "encoding `{0}` is not read (mono8, 8UC1, mono16, 16UC1, rgb8, bgr8, rgba8, bgra8, yuv422, yuv422_yuy2 are; debayer the image first)"
    )]
    Encoding(String),
    /// Sizes that do not add up.
    #[error("{0}")]
    Size(String),
    /// A compressed image that does not decode.
    #[error("compressed image ({format}): {message}")]
    Compressed {
        /// Its `format` field.
        format: String,
        /// The decoder's message.
        message: String,
    },
}

/// The frame an `Image` message holds: grayscale as it is, colour as its
/// luminance (Rec. 709 weights, as for colour image files), 4:2:2 YUV as
/// its Y ([`vlp_io::raw`]).
pub fn frame_from_image(msg: &Image) -> Result<Frame, ImageMsgError> {
    frame_from_image_with(msg, &vlp_io::ReadLimits::default())
}

/// The frame an `Image` message holds, within `limits` (a camera's size:
/// a message claiming another size is refused before its pixels are
/// converted).
pub fn frame_from_image_with(msg: &Image, limits: &vlp_io::ReadLimits) -> Result<Frame, ImageMsgError> {
    limits
        .check(msg.width, msg.height, std::path::Path::new("image message"))
        .map_err(|e| ImageMsgError::Size(e.to_string()))?;
    Ok(limits.to_sensor(stored_frame(msg)?))
}

/// The frame as the message stores it.
fn stored_frame(msg: &Image) -> Result<Frame, ImageMsgError> {
    let layout = match msg.encoding.as_str() {
        "mono8" | "8UC1" => PixelLayout::Gray8,
        "mono16" | "16UC1" => PixelLayout::Gray16 {
            big_endian: msg.is_bigendian != 0,
            bits: 16,
        },
        "rgb8" | "8UC3" => PixelLayout::Colour8 {
            bgr: false,
            channels: 3,
        },
        "bgr8" => PixelLayout::Colour8 { bgr: true, channels: 3 },
        "rgba8" | "8UC4" => PixelLayout::Colour8 {
            bgr: false,
            channels: 4,
        },
        "bgra8" => PixelLayout::Colour8 { bgr: true, channels: 4 },
        // ROS's names: `yuv422` is UYVY, `yuv422_yuy2` YUYV.
        "yuv422" | "uyvy" => PixelLayout::Uyvy,
        "yuv422_yuy2" | "yuyv" => PixelLayout::Yuyv,
        other => return Err(ImageMsgError::Encoding(other.to_owned())),
    };
    vlp_io::raw::frame_from_raw(layout, msg.width, msg.height, msg.step as usize, &msg.data)
        .map_err(|e| ImageMsgError::Size(format!("{e} (step {}, encoding {})", msg.step, msg.encoding)))
}

/// The frame a `CompressedImage` holds (PNG, JPEG, TIFF or PGM bytes;
/// `format` is only reported, the bytes say what they are).
pub fn frame_from_compressed(msg: &CompressedImage) -> Result<Frame, ImageMsgError> {
    frame_from_compressed_with(msg, &vlp_io::ReadLimits::default())
}

/// The frame a `CompressedImage` holds, within `limits`: the header's
/// size is checked against them before any pixel buffer is allocated.
pub fn frame_from_compressed_with(msg: &CompressedImage, limits: &vlp_io::ReadLimits) -> Result<Frame, ImageMsgError> {
    vlp_io::decode_frame_with(&msg.data, std::path::Path::new("compressed image"), limits).map_err(|e| {
        ImageMsgError::Compressed {
            format: msg.format.clone(),
            message: e.to_string(),
        }
    })
}

/// A frame as an `Image` message (`mono8` or `mono16`, little-endian).
pub fn image_from_frame(frame: &Frame, header: Header) -> Image {
    match frame {
        Frame::Gray8(img) => Image {
            header,
            height: img.height(),
            width: img.width(),
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: img.width(),
            data: img.as_slice().to_vec(),
        },
        Frame::Gray16(img) => Image {
            header,
            height: img.height(),
            width: img.width(),
            encoding: "mono16".into(),
            is_bigendian: 0,
            step: 2 * img.width(),
            data: img.as_slice().iter().flat_map(|v| v.to_le_bytes()).collect(),
        },
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use vlp_core::Image as Gray;

    fn msg(encoding: &str, w: u32, h: u32, step: u32, data: Vec<u8>) -> Image {
        Image {
            header: Header::default(),
            height: h,
            width: w,
            encoding: encoding.into(),
            is_bigendian: 0,
            step,
            data,
        }
    }

    #[test]
    fn grey_images_keep_their_samples_and_rows_lose_their_padding() {
        let m = msg("mono8", 3, 2, 4, vec![1, 2, 3, 99, 4, 5, 6, 99]);
        let Frame::Gray8(f) = frame_from_image(&m).unwrap() else {
            panic!("not 8-bit")
        };
        assert_eq!(f.as_slice(), &[1, 2, 3, 4, 5, 6]);
        let mut m = msg("mono16", 2, 1, 4, vec![0x01, 0x02, 0x03, 0x04]);
        let Frame::Gray16(f) = frame_from_image(&m).unwrap() else {
            panic!("not 16-bit")
        };
        assert_eq!(f.as_slice(), &[0x0201, 0x0403]);
        m.is_bigendian = 1;
        let Frame::Gray16(f) = frame_from_image(&m).unwrap() else {
            panic!("not 16-bit")
        };
        assert_eq!(f.as_slice(), &[0x0102, 0x0304]);
    }

    #[test]
    fn colour_becomes_luminance_in_either_channel_order() {
        let rgb = frame_from_image(&msg("rgb8", 1, 1, 3, vec![255, 0, 0])).unwrap();
        let bgr = frame_from_image(&msg("bgr8", 1, 1, 3, vec![0, 0, 255])).unwrap();
        let (Frame::Gray8(a), Frame::Gray8(b)) = (rgb, bgr) else {
            panic!("not 8-bit")
        };
        assert_eq!(a.as_slice(), &[54]);
        assert_eq!(b.as_slice(), &[54]);
        let yuv = frame_from_image(&msg("yuv422", 2, 1, 4, vec![128, 7, 128, 9])).unwrap();
        let Frame::Gray8(y) = yuv else { panic!("not 8-bit") };
        assert_eq!(y.as_slice(), &[7, 9]);
    }

    #[test]
    fn frames_round_trip_through_messages() {
        let g = Gray::from_vec(3, 2, vec![10u16, 200, 3000, 4, 5, 65535]).unwrap();
        let frame = Frame::Gray16(g);
        let back = frame_from_image(&image_from_frame(&frame, Header::default())).unwrap();
        assert_eq!(back, frame);
    }

    #[test]
    fn a_message_claiming_another_size_than_the_camera_s_is_refused_undecoded() {
        let camera = vlp_io::ReadLimits::for_camera(2048, 1536);
        // The fuzz corpus's PNG whose header claims 30000 x 30000 (875 KB
        // of data that would take 890 MB decoded).
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/image");
        let png = std::fs::read(root.join("claims-30000x30000.png")).unwrap();
        let big = CompressedImage {
            header: Header::default(),
            format: "png".into(),
            data: png,
        };
        let e = frame_from_compressed_with(&big, &camera).unwrap_err();
        assert!(e.to_string().contains("the camera's is 2048x1536"), "{e}");
        // A raw image of another camera: refused by its fields alone.
        let other = msg("mono8", 3, 2, 3, vec![0; 6]);
        let e = frame_from_image_with(&other, &camera).unwrap_err();
        assert!(e.to_string().contains("3x2, the camera's is 2048x1536"), "{e}");
        assert!(frame_from_image(&other).is_ok());
    }

    #[test]
    fn bad_messages_say_what_is_wrong() {
        let e = frame_from_image(&msg("bayer_rggb8", 2, 2, 2, vec![0; 4])).unwrap_err();
        assert!(e.to_string().contains("bayer_rggb8"), "{e}");
        let e = frame_from_image(&msg("mono8", 4, 2, 3, vec![0; 8])).unwrap_err();
        assert!(e.to_string().contains("step 3"), "{e}");
        let e = frame_from_image(&msg("mono8", 4, 2, 4, vec![0; 7])).unwrap_err();
        assert!(e.to_string().contains("7 bytes"), "{e}");
        let e = frame_from_compressed(&CompressedImage {
            format: "png".into(),
            data: vec![1, 2, 3],
            ..CompressedImage::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("png"), "{e}");
    }
}
