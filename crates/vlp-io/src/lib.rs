//! Image files and cameras for vlp: decoding frames (PNG, JPEG, TIFF, PGM;
//! 8 or 16 bit; colour converted to luminance) and writing them; raw pixel
//! buffers as frames ([`raw`]); a camera's settings ([`camera`]) and, with
//! the `v4l2` feature, frames from a Linux camera (module `v4l2`).
//!
//! Conventions: a decoded frame keeps its bit depth ([`Frame`]); errors name
//! the file.

use std::io::{BufWriter, Cursor, Read};
use std::path::{Path, PathBuf};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{DynamicImage, ExtendedColorType, ImageEncoder, ImageReader};
use vlp_core::{Gray8, Gray16};

pub use vlp_core::Frame;

pub mod camera;
mod png_gray;
pub mod raw;
#[cfg(all(feature = "v4l2", target_os = "linux"))]
pub mod v4l2;
#[cfg(target_arch = "x86_64")]
mod wavefront;

/// A frame file that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The file could not be opened, read or written.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is empty.
    #[error("{file}: the file is empty")]
    Empty {
        /// The file.
        file: PathBuf,
    },
    /// The bytes are not an image of a supported format, or are truncated.
    #[error("{file}: cannot decode image: {message}")]
    Decode {
        /// The file.
        file: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The image could not be encoded.
    #[error("{file}: cannot encode image: {message}")]
    Encode {
        /// The file.
        file: PathBuf,
        /// The encoder's message.
        message: String,
    },
}

/// Reads a frame file; 16-bit files stay 16-bit, colour becomes luminance.
pub fn read_frame(path: &Path) -> Result<Frame, ImageError> {
    // The file's bytes in a buffer kept per thread: a sequence's files are
    // about the same size, so after the first they are read without an
    // allocation (and its page faults) each.
    FILE.with_borrow_mut(|bytes| {
        let io_err = |e| ImageError::Io {
            file: path.into(),
            source: e,
        };
        let mut file = std::fs::File::open(path).map_err(io_err)?;
        let size = file.metadata().map_or(0, |m| m.len());
        let start = aligned_start(bytes, usize::try_from(size).unwrap_or(0));
        file.read_to_end(bytes).map_err(io_err)?;
        let frame = decode_frame(bytes.get(start..).unwrap_or_default(), path);
        // An unusually large file does not stay resident afterwards.
        if bytes.capacity() > KEPT_BUFFER_MAX {
            *bytes = Vec::new();
        }
        frame
    })
}

/// Hands a frame that is no longer needed back to this thread's PNG
/// decoder: the next grayscale PNG that [`read_frame`] or [`decode_frame`]
/// decodes on this thread fills its buffer, instead of allocating and
/// zeroing one of its own (3 MB for the seed's camera). Dropping a frame
/// instead is always correct; a loop over a sequence's files that hands
/// each frame back when it is done with it saves a pass over the frame.
pub fn recycle(frame: Frame) {
    png_gray::recycle(frame);
}

/// The largest buffer a thread keeps for the next frame (a file's bytes,
/// a decoded frame's pixels): an unusually large one is let go.
const KEPT_BUFFER_MAX: usize = 64 << 20;

thread_local! {
    static FILE: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Where a file's bytes go in `bytes`: the buffer is emptied and made
/// large enough for `size` bytes (and the end-of-file probe) starting at a
/// 64-byte boundary, which is returned, with the bytes before it filled so
/// that the next read appends there. The kernel's copy of a file from the
/// page cache is a `rep movsb`, which on AMD Zen 3 runs about four times
/// slower into a destination 16 bytes off a 32-byte boundary, where the
/// allocator's blocks start (0.50 against 0.12 ms for a frame's 830 KB,
/// measured; BENCHMARKS.md).
fn aligned_start(bytes: &mut Vec<u8>, size: usize) -> usize {
    const ALIGN: usize = 64;
    bytes.clear();
    bytes.reserve(size.saturating_add(ALIGN + 64));
    let start = bytes.as_ptr().align_offset(ALIGN).min(ALIGN - 1);
    bytes.resize(start, 0);
    start
}

/// Decodes frame bytes; `path` names them in errors and hints the format.
pub fn decode_frame(bytes: &[u8], path: &Path) -> Result<Frame, ImageError> {
    if bytes.is_empty() {
        return Err(ImageError::Empty { file: path.into() });
    }
    // Grayscale PNG (cameras, the simulator): the fast path.
    if let Some(found) = png_gray::decode(bytes) {
        return found.map_err(|message| ImageError::Decode {
            file: path.into(),
            message,
        });
    }
    let decode_err = |e: image::ImageError| ImageError::Decode {
        file: path.into(),
        message: e.to_string(),
    };
    let reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| ImageError::Io {
            file: path.into(),
            source: e,
        })?;
    let img = reader.decode().map_err(decode_err)?;
    let (w, h) = (img.width(), img.height());
    let frame = match img {
        DynamicImage::ImageLuma8(b) => Frame::Gray8(to_gray(w, h, b.into_raw(), path)?),
        DynamicImage::ImageLuma16(b) => Frame::Gray16(to_gray(w, h, b.into_raw(), path)?),
        DynamicImage::ImageLumaA16(_) | DynamicImage::ImageRgb16(_) | DynamicImage::ImageRgba16(_) => {
            Frame::Gray16(to_gray(w, h, img.to_luma16().into_raw(), path)?)
        }
        other => Frame::Gray8(to_gray(w, h, other.to_luma8().into_raw(), path)?),
    };
    Ok(frame)
}

fn to_gray<T: Copy + Default>(w: u32, h: u32, data: Vec<T>, path: &Path) -> Result<vlp_core::Image<T>, ImageError> {
    vlp_core::Image::from_vec(w, h, data).map_err(|e| ImageError::Decode {
        file: path.into(),
        message: e.to_string(),
    })
}

/// Encodes an 8-bit frame as PNG bytes (deterministic for equal input).
pub fn encode_png8(img: &Gray8, path: &Path) -> Result<Vec<u8>, ImageError> {
    encode_png(img.as_slice(), img.width(), img.height(), ExtendedColorType::L8, path)
}

/// Encodes a 16-bit frame as PNG bytes.
pub fn encode_png16(img: &Gray16, path: &Path) -> Result<Vec<u8>, ImageError> {
    // The encoder takes native-endian samples and writes PNG's big-endian.
    let bytes: Vec<u8> = img.as_slice().iter().flat_map(|v| v.to_ne_bytes()).collect();
    encode_png(&bytes, img.width(), img.height(), ExtendedColorType::L16, path)
}

fn encode_png(bytes: &[u8], w: u32, h: u32, color: ExtendedColorType, path: &Path) -> Result<Vec<u8>, ImageError> {
    let mut out = Vec::new();
    // Fast compression: simulated frames are mostly dark and compress well
    // anyway; encoding time dominates a simulation run otherwise.
    PngEncoder::new_with_quality(BufWriter::new(&mut out), CompressionType::Fast, FilterType::Sub)
        .write_image(bytes, w, h, color)
        .map_err(|e| ImageError::Encode {
            file: path.into(),
            message: e.to_string(),
        })?;
    Ok(out)
}

/// Writes bytes to a file, naming it on failure.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    std::fs::write(path, bytes).map_err(|e| ImageError::Io {
        file: path.into(),
        source: e,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trips_8_and_16_bit() {
        let dir = tempfile::tempdir().unwrap();
        let data8: Vec<u8> = (0..64u32 * 48).map(|i| (i * 7 % 256) as u8).collect();
        let img8 = Gray8::from_vec(64, 48, data8).unwrap();
        let p = dir.path().join("a.png");
        write_file(&p, &encode_png8(&img8, &p).unwrap()).unwrap();
        assert!(read_frame(&p).unwrap() == Frame::Gray8(img8));

        let data16: Vec<u16> = (0..64u32 * 48).map(|i| (i * 977 % 65536) as u16).collect();
        let img16 = Gray16::from_vec(64, 48, data16).unwrap();
        write_file(&p, &encode_png16(&img16, &p).unwrap()).unwrap();
        assert!(read_frame(&p).unwrap() == Frame::Gray16(img16));
    }

    #[test]
    fn files_are_read_to_a_64_byte_boundary_whatever_the_buffer_held() {
        // Buffers of every length and capacity before, and files of sizes
        // around the reserve, smaller and larger than the one before.
        let mut bytes = Vec::new();
        for (held, size) in [(0usize, 0usize), (5, 830_000), (830_100, 17), (3, 1 << 20), (64, 65)] {
            bytes.extend(std::iter::repeat_n(7u8, held));
            let start = aligned_start(&mut bytes, size);
            assert!(start < 64);
            assert_eq!(bytes.len(), start, "held {held}, size {size}");
            assert_eq!((bytes.as_ptr() as usize + start) % 64, 0, "held {held}, size {size}");
            assert!(bytes.capacity() >= start + size + 64, "held {held}, size {size}");
        }
        // And a file read through it comes back whole, as the decoder sees it.
        let dir = tempfile::tempdir().unwrap();
        let data: Vec<u8> = (0..97u32 * 13).map(|i| (i * 31 % 256) as u8).collect();
        let img = Gray8::from_vec(97, 13, data).unwrap();
        let p = dir.path().join("odd.png");
        write_file(&p, &encode_png8(&img, &p).unwrap()).unwrap();
        for _ in 0..3 {
            assert!(read_frame(&p).unwrap() == Frame::Gray8(img.clone()));
        }
        let empty = dir.path().join("empty.png");
        write_file(&empty, &[]).unwrap();
        assert!(matches!(read_frame(&empty), Err(ImageError::Empty { .. })));
    }

    #[test]
    fn other_formats_and_colour_become_luminance() {
        let dir = tempfile::tempdir().unwrap();
        let gray = image::GrayImage::from_fn(40, 30, |x, y| image::Luma([(x * 6 + y) as u8]));
        for ext in ["pgm", "tiff", "png"] {
            let p = dir.path().join(format!("g.{ext}"));
            gray.save(&p).unwrap();
            match read_frame(&p).unwrap() {
                Frame::Gray8(img) => assert_eq!(img.as_slice(), gray.as_raw().as_slice(), "{ext}"),
                Frame::Gray16(_) => panic!("{ext}: 8-bit file read as 16-bit"),
            }
        }
        // JPEG is lossy: close, not equal.
        let p = dir.path().join("g.jpg");
        gray.save(&p).unwrap();
        let Frame::Gray8(img) = read_frame(&p).unwrap() else {
            panic!("jpeg")
        };
        let total: u32 = img
            .as_slice()
            .iter()
            .zip(gray.as_raw())
            .map(|(a, b)| u32::from(a.abs_diff(*b)))
            .sum();
        let mean_err = f64::from(total) / img.as_slice().len() as f64;
        assert!(mean_err < 3.0, "{mean_err}");
        // Colour: pure green is bright, pure blue is dark (Rec. 709 weights).
        let rgb = image::RgbImage::from_fn(4, 1, |x, _| match x {
            0 => image::Rgb([0, 255, 0]),
            1 => image::Rgb([0, 0, 255]),
            _ => image::Rgb([255, 255, 255]),
        });
        let p = dir.path().join("c.png");
        rgb.save(&p).unwrap();
        let Frame::Gray8(img) = read_frame(&p).unwrap() else {
            panic!("colour")
        };
        let l = img.as_slice();
        assert!(l[0] > 150 && l[1] < 30 && l[2] == 255, "{l:?}");
    }

    #[test]
    fn real_rolling_shutter_photos_decode() {
        let photo =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/lab11-luxapose-samples/x_0_y_1.27.jpg");
        if !photo.exists() {
            eprintln!(
                "skipped: {} is absent (the shared data folder is not beside the repo)",
                photo.display()
            );
            return;
        }
        let frame = read_frame(&photo).unwrap();
        // A Lumia 1020 photo, stored portrait or landscape.
        let (w, h) = (frame.width(), frame.height());
        assert!((w, h) == (7712, 4352) || (w, h) == (4352, 7712), "{w}x{h}");
        let Frame::Gray8(img) = frame else {
            panic!("an 8-bit JPEG")
        };
        let bright = img.as_slice().iter().filter(|&&v| v > 200).count();
        assert!(bright > 1000, "the lamps are bright: {bright} pixels");
    }

    #[test]
    fn bad_files_name_themselves() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.png");
        std::fs::write(&empty, b"").unwrap();
        let e = read_frame(&empty).unwrap_err();
        assert!(matches!(e, ImageError::Empty { .. }));
        assert!(e.to_string().contains("empty.png"));

        let text = dir.path().join("notes.png");
        std::fs::write(&text, b"this is not an image").unwrap();
        let e = read_frame(&text).unwrap_err();
        assert!(e.to_string().contains("notes.png"), "{e}");

        let img = Gray8::new(32, 32);
        let p = dir.path().join("t.png");
        let bytes = encode_png8(&img, &p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
        assert!(read_frame(&p).is_err());

        let missing = dir.path().join("missing.png");
        assert!(read_frame(&missing).unwrap_err().to_string().contains("missing.png"));
    }
}
