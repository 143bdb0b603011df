//! Uncompressed pixel buffers as frames: what a camera driver (V4L2) or a
//! ROS 2 `sensor_msgs/Image` delivers, rows of `stride` bytes.
//!
//! Conventions: grayscale keeps its depth; samples of fewer than 16 bits in
//! 16-bit words (`Y10`, `Y12`) are scaled to the full 16-bit range, as a
//! 16-bit PNG of them would be; colour becomes luminance with Rec. 709
//! weights, as for colour image files; 4:2:2 YUV keeps its Y (the
//! luminance, at full resolution).

use vlp_core::{Frame, Image};

/// How a buffer lays out its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelLayout {
    /// One byte of luminance a pixel (`GREY`, `mono8`).
    Gray8,
    /// A 16-bit word a pixel holding `bits` significant bits, the low ones
    /// (`Y16` 16, `Y12` 12, `Y10` 10; `mono16`).
    Gray16 {
        /// Whether the words are big-endian.
        big_endian: bool,
        /// Significant bits, 1 to 16.
        bits: u8,
    },
    /// 4:2:2 YUV, `Y0 U Y1 V` (`YUYV`).
    Yuyv,
    /// 4:2:2 YUV, `U Y0 V Y1` (`UYVY`).
    Uyvy,
    /// 8-bit colour, `channels` bytes a pixel (3, or 4 with alpha last),
    /// red first or blue first.
    Colour8 {
        /// Blue first (`BGR3`, `bgr8`, `bgra8`).
        bgr: bool,
        /// 3 or 4.
        channels: u8,
    },
}

impl PixelLayout {
    /// Bytes of one row of `width` pixels.
    pub fn row_bytes(self, width: usize) -> usize {
        match self {
            Self::Gray8 => width,
            Self::Gray16 { .. } | Self::Yuyv | Self::Uyvy => 2 * width,
            Self::Colour8 { channels, .. } => usize::from(channels) * width,
        }
    }
}

/// Why a buffer is not a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct RawFrameError(pub String);

/// The frame in `data`: `height` rows of `width` pixels in `layout`, each
/// row starting `stride` bytes after the last (rows may carry padding).
pub fn frame_from_raw(
    layout: PixelLayout,
    width: u32,
    height: u32,
    stride: usize,
    data: &[u8],
) -> Result<Frame, RawFrameError> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 {
        return Err(RawFrameError(format!("the image is {w}x{h}")));
    }
    match layout {
        PixelLayout::Gray16 { bits, .. } if !(1..=16).contains(&bits) => {
            return Err(RawFrameError(format!("{bits} significant bits in a 16-bit sample")));
        }
        PixelLayout::Colour8 { channels, .. } if !(3..=4).contains(&channels) => {
            return Err(RawFrameError(format!("{channels} colour channels (3 or 4 are read)")));
        }
        PixelLayout::Yuyv | PixelLayout::Uyvy if w % 2 == 1 => {
            return Err(RawFrameError(format!("4:2:2 YUV of odd width {w}")));
        }
        _ => {}
    }
    let row = layout.row_bytes(w);
    if stride < row {
        return Err(RawFrameError(format!(
            "rows of {stride} bytes are shorter than {w} pixels ({row} bytes)"
        )));
    }
    let needed = stride * (h - 1) + row;
    if data.len() < needed {
        return Err(RawFrameError(format!(
            "{} bytes of data for {h} rows of {stride} bytes ({needed} needed)",
            data.len()
        )));
    }
    let rows = data.chunks(stride).take(h).map(|r| &r[..row]);
    let size_err = |e: vlp_core::image::SizeError| RawFrameError(e.to_string());
    let px8 = || Vec::<u8>::with_capacity(w * h);
    let frame = match layout {
        PixelLayout::Gray8 => {
            let mut px = px8();
            rows.for_each(|r| px.extend_from_slice(r));
            Frame::Gray8(Image::from_vec(width, height, px).map_err(size_err)?)
        }
        PixelLayout::Gray16 { big_endian, bits } => {
            let shift = 16 - u32::from(bits);
            let mut px = Vec::with_capacity(w * h);
            for r in rows {
                px.extend(r.chunks_exact(2).map(|b| {
                    let v = if big_endian {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    };
                    // Stray high bits would wrap: saturate instead.
                    v.min(u16::MAX >> shift) << shift
                }));
            }
            Frame::Gray16(Image::from_vec(width, height, px).map_err(size_err)?)
        }
        PixelLayout::Yuyv | PixelLayout::Uyvy => {
            let first = usize::from(layout == PixelLayout::Uyvy);
            let mut px = px8();
            for r in rows {
                px.extend(r.iter().skip(first).step_by(2));
            }
            Frame::Gray8(Image::from_vec(width, height, px).map_err(size_err)?)
        }
        PixelLayout::Colour8 { bgr, channels } => {
            let mut px = px8();
            for r in rows {
                px.extend(r.chunks_exact(usize::from(channels)).map(|p| {
                    let (red, blue) = if bgr { (p[2], p[0]) } else { (p[0], p[2]) };
                    let y = 0.2126 * f32::from(red) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(blue);
                    y.round().clamp(0.0, 255.0) as u8
                }));
            }
            Frame::Gray8(Image::from_vec(width, height, px).map_err(size_err)?)
        }
    };
    Ok(frame)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn gray8(f: Frame) -> Vec<u8> {
        match f {
            Frame::Gray8(g) => g.as_slice().to_vec(),
            Frame::Gray16(_) => panic!("16-bit frame"),
        }
    }

    fn gray16(f: Frame) -> Vec<u16> {
        match f {
            Frame::Gray16(g) => g.as_slice().to_vec(),
            Frame::Gray8(_) => panic!("8-bit frame"),
        }
    }

    #[test]
    fn padded_grey_rows_lose_their_padding() {
        let data = [1, 2, 3, 99, 4, 5, 6];
        let f = frame_from_raw(PixelLayout::Gray8, 3, 2, 4, &data).unwrap();
        assert_eq!(gray8(f), [1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn ten_and_twelve_bit_samples_fill_sixteen_bits() {
        let words = [1023u16, 512, 0, 4095];
        let data: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let y10 = PixelLayout::Gray16 {
            big_endian: false,
            bits: 10,
        };
        assert_eq!(
            gray16(frame_from_raw(y10, 4, 1, 8, &data).unwrap()),
            [65472, 32768, 0, 65472]
        );
        let y12 = PixelLayout::Gray16 {
            big_endian: false,
            bits: 12,
        };
        assert_eq!(
            gray16(frame_from_raw(y12, 4, 1, 8, &data).unwrap()),
            [16368, 8192, 0, 65520]
        );
        let be: Vec<u8> = words.iter().flat_map(|w| w.to_be_bytes()).collect();
        let y16 = PixelLayout::Gray16 {
            big_endian: true,
            bits: 16,
        };
        assert_eq!(gray16(frame_from_raw(y16, 4, 1, 8, &be).unwrap()), words);
    }

    #[test]
    fn yuv_keeps_its_luminance() {
        let yuyv = [10, 128, 20, 128, 30, 64, 40, 192];
        assert_eq!(
            gray8(frame_from_raw(PixelLayout::Yuyv, 4, 1, 8, &yuyv).unwrap()),
            [10, 20, 30, 40]
        );
        let uyvy = [128, 10, 128, 20, 64, 30, 192, 40];
        assert_eq!(
            gray8(frame_from_raw(PixelLayout::Uyvy, 4, 1, 8, &uyvy).unwrap()),
            [10, 20, 30, 40]
        );
    }

    #[test]
    fn colour_becomes_luminance_in_either_order() {
        let rgb = [255, 0, 0, 0, 255, 0];
        let bgr = [0, 0, 255, 0, 255, 0];
        let l = |bgr, channels| PixelLayout::Colour8 { bgr, channels };
        assert_eq!(gray8(frame_from_raw(l(false, 3), 2, 1, 6, &rgb).unwrap()), [54, 182]);
        assert_eq!(gray8(frame_from_raw(l(true, 3), 2, 1, 6, &bgr).unwrap()), [54, 182]);
        let rgba = [255, 0, 0, 7, 0, 255, 0, 7];
        assert_eq!(gray8(frame_from_raw(l(false, 4), 2, 1, 8, &rgba).unwrap()), [54, 182]);
    }

    #[test]
    fn buffers_that_do_not_add_up_say_why() {
        let e = |r: Result<Frame, RawFrameError>| r.unwrap_err().0;
        assert!(e(frame_from_raw(PixelLayout::Gray8, 4, 2, 3, &[0; 8])).contains("shorter than 4 pixels"));
        assert!(e(frame_from_raw(PixelLayout::Gray8, 4, 2, 4, &[0; 7])).contains("7 bytes of data"));
        assert!(e(frame_from_raw(PixelLayout::Yuyv, 3, 1, 6, &[0; 6])).contains("odd width"));
        assert!(e(frame_from_raw(PixelLayout::Gray8, 0, 2, 4, &[])).contains("0x2"));
    }
}
