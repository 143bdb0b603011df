//! Camera images between ROS messages and vlp frames.

use vlp_core::{Frame, Image as Gray};

use crate::msg::{CompressedImage, Header, Image};

/// Why an image message is not a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImageMsgError {
    /// An encoding vlp does not read.
    #[error(
        "encoding `{0}` is not read (mono8, 8UC1, mono16, 16UC1, rgb8, bgr8, rgba8, bgra8 are; debayer the image first)"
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
/// luminance (Rec. 709 weights, as for colour image files).
pub fn frame_from_image(msg: &Image) -> Result<Frame, ImageMsgError> {
    let (w, h) = (msg.width as usize, msg.height as usize);
    let (channels, depth) = match msg.encoding.as_str() {
        "mono8" | "8UC1" => (1, 1),
        "mono16" | "16UC1" => (1, 2),
        "rgb8" | "bgr8" | "8UC3" => (3, 1),
        "rgba8" | "bgra8" | "8UC4" => (4, 1),
        other => return Err(ImageMsgError::Encoding(other.to_owned())),
    };
    if w == 0 || h == 0 {
        return Err(ImageMsgError::Size(format!("image is {w}x{h}")));
    }
    let row = w * channels * depth;
    let step = msg.step as usize;
    if step < row {
        return Err(ImageMsgError::Size(format!(
            "step {step} is shorter than a row of {w} {} pixels ({row} bytes)",
            msg.encoding
        )));
    }
    let needed = step * (h - 1) + row;
    if msg.data.len() < needed {
        return Err(ImageMsgError::Size(format!(
            "{} bytes of data for {h} rows of step {step} ({needed} needed)",
            msg.data.len()
        )));
    }
    let rows = (0..h).map(|y| &msg.data[y * step..y * step + row]);
    let size_err = |e: vlp_core::image::SizeError| ImageMsgError::Size(e.to_string());
    let frame = match (channels, depth) {
        (1, 1) => {
            let mut px = Vec::with_capacity(w * h);
            rows.for_each(|r| px.extend_from_slice(r));
            Frame::Gray8(Gray::from_vec(msg.width, msg.height, px).map_err(size_err)?)
        }
        (1, _) => {
            let big = msg.is_bigendian != 0;
            let mut px = Vec::with_capacity(w * h);
            for r in rows {
                px.extend(r.chunks_exact(2).map(|b| {
                    if big {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    }
                }));
            }
            Frame::Gray16(Gray::from_vec(msg.width, msg.height, px).map_err(size_err)?)
        }
        (c, _) => {
            let bgr = msg.encoding.starts_with("bgr");
            let mut px = Vec::with_capacity(w * h);
            for r in rows {
                px.extend(r.chunks_exact(c).map(|p| {
                    let (red, blue) = if bgr { (p[2], p[0]) } else { (p[0], p[2]) };
                    let y = 0.2126 * f32::from(red) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(blue);
                    y.round().clamp(0.0, 255.0) as u8
                }));
            }
            Frame::Gray8(Gray::from_vec(msg.width, msg.height, px).map_err(size_err)?)
        }
    };
    Ok(frame)
}

/// The frame a `CompressedImage` holds (PNG, JPEG, TIFF or PGM bytes;
/// `format` is only reported, the bytes say what they are).
pub fn frame_from_compressed(msg: &CompressedImage) -> Result<Frame, ImageMsgError> {
    vlp_io::decode_frame(&msg.data, std::path::Path::new("compressed image")).map_err(|e| ImageMsgError::Compressed {
        format: msg.format.clone(),
        message: e.to_string(),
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
    }

    #[test]
    fn frames_round_trip_through_messages() {
        let g = Gray::from_vec(3, 2, vec![10u16, 200, 3000, 4, 5, 65535]).unwrap();
        let frame = Frame::Gray16(g);
        let back = frame_from_image(&image_from_frame(&frame, Header::default())).unwrap();
        assert_eq!(back, frame);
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
