//! Image files and cameras for vlp: decoding frames (PNG, JPEG, TIFF, PGM;
//! 8 or 16 bit; colour converted to luminance) and writing them; raw pixel
//! buffers as frames ([`raw`]); a camera's settings ([`camera`]) and, with
//! the `v4l2` feature, frames from a Linux camera (module `v4l2`).
//!
//! Conventions: a decoded frame keeps its bit depth ([`Frame`]); errors name
//! the file.

use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageReader};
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
    /// Not a regular file (a folder, a device, a pipe): frames are files.
    #[error("{file}: not a regular file but {kind}")]
    NotAFile {
        /// The path.
        file: PathBuf,
        /// What it is.
        kind: &'static str,
    },
    /// A file larger than the limit (`ReadLimits::max_file_bytes`).
    #[error("{file}: {size} bytes, more than the {limit} bytes a frame file may have")]
    TooLarge {
        /// The file.
        file: PathBuf,
        /// Its size, or at least the bytes read.
        size: u64,
        /// The limit.
        limit: u64,
    },
    /// A header that claims another size than the camera's, or more pixels
    /// than the limit: refused before any pixel is decoded.
    #[error("{file}: the image is {width}x{height}, {why}")]
    Size {
        /// The file.
        file: PathBuf,
        /// The width its header claims.
        width: u32,
        /// The height its header claims.
        height: u32,
        /// What it should be.
        why: String,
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

/// What a frame file may be and claim: files are read as what they say
/// they are, within these bounds, before a pixel buffer is allocated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// The largest file, bytes (default 256 MiB: a 16-bit, 64-megapixel
    /// frame uncompressed, twice).
    pub max_file_bytes: u64,
    /// The frame's width and height when known (the camera's): a header
    /// that claims another is refused.
    pub expect_size: Option<(u32, u32)>,
    /// The most pixels a header may claim (default 64 million).
    pub max_pixels: u64,
    /// Quarter turns clockwise of the stored frames from the sensor's
    /// readout (a phone's portrait photo): `expect_size` is the sensor's,
    /// and each frame is turned back after it is decoded.
    pub stored_quarter_turns: u8,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self {
            max_file_bytes: 256 << 20,
            expect_size: None,
            max_pixels: 64_000_000,
            stored_quarter_turns: 0,
        }
    }
}

impl ReadLimits {
    /// The default limits, and frames of the camera's `width` x `height`.
    pub fn for_camera(width: u32, height: u32) -> Self {
        Self {
            expect_size: Some((width, height)),
            ..Self::default()
        }
    }

    /// The default limits, and frames of the camera's size, stored as its
    /// file says (`stored_rotation`).
    pub fn for_camera_info(camera: &vlp_core::CameraInfo) -> Self {
        Self {
            stored_quarter_turns: camera.stored_quarter_turns(),
            ..Self::for_camera(camera.width, camera.height)
        }
    }

    /// A frame as stored turned back to the sensor's readout (as it is,
    /// without a copy, where it is not turned).
    pub fn to_sensor(&self, frame: Frame) -> Frame {
        match self.stored_quarter_turns % 4 {
            0 => frame,
            q => frame.turned_counter_clockwise(q),
        }
    }

    /// Whether a frame of `width` x `height` may be read from `path` (the
    /// camera's size, the pixel cap): checked before any pixel buffer is
    /// allocated.
    pub fn check(&self, width: u32, height: u32, path: &Path) -> Result<(), ImageError> {
        let refuse = |why: String| ImageError::Size {
            file: path.into(),
            width,
            height,
            why,
        };
        let turned = self.stored_quarter_turns % 2 == 1;
        match self.expect_size {
            Some((w, h)) if turned && (h, w) != (width, height) => Err(refuse(format!(
                "the camera's files are {h}x{w} (its {w}x{h} stored turned a quarter)"
            ))),
            Some((w, h)) if !turned && (w, h) != (width, height) => Err(refuse(format!("the camera's is {w}x{h}"))),
            _ if u64::from(width) * u64::from(height) > self.max_pixels => Err(refuse(format!(
                "more than the {} pixels a frame may have",
                self.max_pixels
            ))),
            _ if width == 0 || height == 0 => Err(refuse("no pixels".into())),
            _ => Ok(()),
        }
    }
}

/// Reads a frame file; 16-bit files stay 16-bit, colour becomes luminance.
/// The default [`ReadLimits`].
pub fn read_frame(path: &Path) -> Result<Frame, ImageError> {
    read_frame_with(path, &ReadLimits::default())
}

/// Reads a frame file within `limits`: only a regular file, at most
/// `max_file_bytes` of it, and a header that claims what the limits allow.
pub fn read_frame_with(path: &Path, limits: &ReadLimits) -> Result<Frame, ImageError> {
    let io_err = |e| ImageError::Io {
        file: path.into(),
        source: e,
    };
    // Looked at before it is opened: opening a pipe waits for a writer.
    let meta = std::fs::metadata(path).map_err(io_err)?;
    if !meta.is_file() {
        let kind = if meta.is_dir() {
            "a folder"
        } else {
            "a device, pipe or socket"
        };
        return Err(ImageError::NotAFile {
            file: path.into(),
            kind,
        });
    }
    if meta.len() > limits.max_file_bytes {
        return Err(ImageError::TooLarge {
            file: path.into(),
            size: meta.len(),
            limit: limits.max_file_bytes,
        });
    }
    // The file's bytes in a buffer kept per thread: a sequence's files are
    // about the same size, so after the first they are read without an
    // allocation (and its page faults) each.
    FILE.with_borrow_mut(|bytes| {
        let file = std::fs::File::open(path).map_err(io_err)?;
        let size = usize::try_from(meta.len()).unwrap_or(0);
        let start = aligned_start(bytes, size);
        // A file that grows while it is read stops at the limit too.
        let read = file
            .take(limits.max_file_bytes + 1)
            .read_to_end(bytes)
            .map_err(io_err)?;
        if read as u64 > limits.max_file_bytes {
            return Err(ImageError::TooLarge {
                file: path.into(),
                size: read as u64,
                limit: limits.max_file_bytes,
            });
        }
        let frame = decode_frame_with(bytes.get(start..).unwrap_or_default(), path, limits);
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
/// The default [`ReadLimits`].
pub fn decode_frame(bytes: &[u8], path: &Path) -> Result<Frame, ImageError> {
    decode_frame_with(bytes, path, &ReadLimits::default())
}

/// The width and height a PNG's header claims.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    let be = |at: usize| Some(u32::from_be_bytes(bytes.get(at..at + 4)?.try_into().ok()?));
    (bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.get(12..16) == Some(b"IHDR")).then_some(())?;
    Some((be(16)?, be(20)?))
}

/// A JPEG ends with its end-of-image marker after its last scan; a file
/// cut short does not, and decoders fill in the rest (the marker bytes
/// cannot occur inside the scans' stuffed data).
fn jpeg_is_whole(bytes: &[u8]) -> bool {
    let last_scan = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]);
    last_scan.is_some_and(|at| bytes[at..].windows(2).any(|w| w == [0xFF, 0xD9]))
}

/// Decodes frame bytes within `limits` (the size its header claims is
/// checked before any pixel is decoded).
pub fn decode_frame_with(bytes: &[u8], path: &Path, limits: &ReadLimits) -> Result<Frame, ImageError> {
    Ok(limits.to_sensor(decode_stored(bytes, path, limits)?))
}

/// The frame as its bytes store it.
fn decode_stored(bytes: &[u8], path: &Path, limits: &ReadLimits) -> Result<Frame, ImageError> {
    if bytes.is_empty() {
        return Err(ImageError::Empty { file: path.into() });
    }
    if let Some((w, h)) = png_size(bytes) {
        limits.check(w, h, path)?;
    }
    // Grayscale PNG (cameras, the simulator): the fast path.
    if let Some(found) = png_gray::decode(bytes) {
        return found.map_err(|message| ImageError::Decode {
            file: path.into(),
            message,
        });
    }
    let decode_err = |e: image::ImageError| {
        let mut message = e.to_string();
        // The decoders' words for data that stops early.
        if ["fill whole buffer", "unexpected end of file", "UnexpectedEof"]
            .iter()
            .any(|w| message.contains(w))
        {
            message.push_str(" (the file is truncated)");
        }
        ImageError::Decode {
            file: path.into(),
            message,
        }
    };
    let reader = || {
        ImageReader::new(Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| ImageError::Io {
                file: path.into(),
                source: e,
            })
    };
    let (w, h) = reader()?.into_dimensions().map_err(decode_err)?;
    limits.check(w, h, path)?;
    if reader()?.format() == Some(image::ImageFormat::Jpeg) && !jpeg_is_whole(bytes) {
        return Err(ImageError::Decode {
            file: path.into(),
            message: "no end-of-image marker after the last scan (the file is truncated)".into(),
        });
    }
    let mut reader = reader()?;
    let mut bounds = image::Limits::default();
    bounds.max_image_width = Some(w);
    bounds.max_image_height = Some(h);
    // The decoded image and a conversion of it, at 8 bytes a pixel at most.
    bounds.max_alloc = Some(u64::from(w) * u64::from(h) * 16 + (16 << 20));
    reader.limits(bounds);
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
    encode_png(img.as_slice(), img.width(), img.height(), 8, path)
}

/// Encodes a 16-bit frame as PNG bytes.
pub fn encode_png16(img: &Gray16, path: &Path) -> Result<Vec<u8>, ImageError> {
    // PNG's samples are big-endian.
    let bytes: Vec<u8> = img.as_slice().iter().flat_map(|v| v.to_be_bytes()).collect();
    encode_png(&bytes, img.width(), img.height(), 16, path)
}

/// libdeflate's level for the image data: its level 3 inflates as fast
/// as zlib's default (fewer, longer matches than a fast level's) and
/// compresses a frame in tens of milliseconds (BENCHMARKS.md).
const DEFLATE_LEVEL: i32 = 3;

/// A grayscale PNG of `bytes` (rows of `w` samples of `depth` bits, big-
/// endian): Sub-filtered rows (simulated frames are mostly dark, and their
/// steps small), deflated by libdeflate into one IDAT chunk.
fn encode_png(bytes: &[u8], w: u32, h: u32, depth: u8, path: &Path) -> Result<Vec<u8>, ImageError> {
    let fail = |message: String| ImageError::Encode {
        file: path.into(),
        message,
    };
    let bpp = usize::from(depth / 8);
    let stride = w as usize * bpp;
    if stride == 0 || h == 0 || bytes.len() != stride * h as usize {
        return Err(fail(format!(
            "{w} x {h} samples of {depth} bits, but {} bytes",
            bytes.len()
        )));
    }
    let mut filtered = Vec::with_capacity((stride + 1) * h as usize);
    for row in bytes.chunks_exact(stride) {
        filtered.push(1); // Sub
        filtered.extend_from_slice(&row[..bpp]);
        filtered.extend(row[bpp..].iter().zip(row).map(|(v, left)| v.wrapping_sub(*left)));
    }
    let level = libdeflater::CompressionLvl::new(DEFLATE_LEVEL).map_err(|e| fail(format!("{e:?}")))?;
    let mut compressor = libdeflater::Compressor::new(level);
    let mut data = vec![0; compressor.zlib_compress_bound(filtered.len())];
    let n = compressor
        .zlib_compress(&filtered, &mut data)
        .map_err(|e| fail(e.to_string()))?;
    data.truncate(n);
    let mut out = Vec::with_capacity(n + 64);
    out.extend_from_slice(&[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n']);
    let mut header = Vec::with_capacity(13);
    header.extend_from_slice(&w.to_be_bytes());
    header.extend_from_slice(&h.to_be_bytes());
    // Grayscale, deflate, adaptive filtering, not interlaced.
    header.extend_from_slice(&[depth, 0, 0, 0, 0]);
    for (kind, body) in [(b"IHDR", &header[..]), (b"IDAT", &data[..]), (b"IEND", &[][..])] {
        let len = u32::try_from(body.len()).map_err(|_| fail("image data over 4 GB".into()))?;
        out.extend_from_slice(&len.to_be_bytes());
        out.extend_from_slice(kind);
        out.extend_from_slice(body);
        let mut crc = crc32fast::Hasher::new();
        crc.update(kind);
        crc.update(body);
        out.extend_from_slice(&crc.finalize().to_be_bytes());
    }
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

    /// A file of the fuzz corpus (`fuzz/corpus/image/`).
    fn corpus(name: &str) -> Vec<u8> {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fuzz/corpus/image")
            .join(name);
        std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
    }

    #[test]
    fn only_regular_files_within_the_size_cap_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let err = read_frame(dir.path()).unwrap_err().to_string();
        assert!(err.ends_with("not a regular file but a folder"), "{err}");
        #[cfg(unix)]
        for device in ["/dev/zero", "/dev/urandom"] {
            // Refused at once: never read until memory runs out.
            let err = read_frame(Path::new(device)).unwrap_err().to_string();
            assert!(
                err.ends_with("not a regular file but a device, pipe or socket"),
                "{err}"
            );
        }
        let p = dir.path().join("a.png");
        let img = Gray8::from_vec(64, 48, vec![9; 64 * 48]).unwrap();
        write_file(&p, &encode_png8(&img, &p).unwrap()).unwrap();
        let tight = ReadLimits {
            max_file_bytes: 10,
            ..ReadLimits::default()
        };
        let err = read_frame_with(&p, &tight).unwrap_err().to_string();
        assert!(err.contains("more than the 10 bytes a frame file may have"), "{err}");
        assert!(read_frame_with(&p, &ReadLimits::for_camera(64, 48)).is_ok());
    }

    #[test]
    fn a_frame_stored_turned_is_turned_back_and_held_to_its_stored_size() {
        // The sensor's 3 x 2 frame, stored turned a quarter clockwise.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("portrait.png");
        let sensor = Gray8::from_vec(3, 2, vec![1, 2, 3, 4, 5, 6]).unwrap();
        let stored = sensor.turned_counter_clockwise(3);
        assert_eq!((stored.width(), stored.height()), (2, 3));
        write_file(&p, &encode_png8(&stored, &p).unwrap()).unwrap();
        let portrait = ReadLimits {
            stored_quarter_turns: 1,
            ..ReadLimits::for_camera(3, 2)
        };
        let Frame::Gray8(read) = read_frame_with(&p, &portrait).unwrap() else {
            panic!("not 8-bit")
        };
        assert_eq!(read, sensor);
        // Not turned, the stored file is another camera's.
        let err = read_frame_with(&p, &ReadLimits::for_camera(3, 2))
            .unwrap_err()
            .to_string();
        assert!(err.ends_with("the camera's is 3x2"), "{err}");
        // Turned, a landscape file is refused by its stored size.
        let q = dir.path().join("landscape.png");
        write_file(&q, &encode_png8(&sensor, &q).unwrap()).unwrap();
        let err = read_frame_with(&q, &portrait).unwrap_err().to_string();
        assert!(
            err.ends_with("the camera's files are 2x3 (its 3x2 stored turned a quarter)"),
            "{err}"
        );
    }

    #[test]
    fn a_header_is_held_to_the_camera_before_its_pixels_are_decoded() {
        let p = Path::new("claims.png");
        // Two billion pixels claimed in 80 bytes: refused by the header.
        let huge = corpus("claims-2147483647x1.png");
        let err = decode_frame(&huge, p).unwrap_err().to_string();
        assert!(err.contains("2147483647x1, more than the 64000000 pixels"), "{err}");
        let square = corpus("claims-30000x30000.png");
        let err = decode_frame_with(&square, p, &ReadLimits::for_camera(2048, 1536))
            .unwrap_err()
            .to_string();
        assert!(
            err.ends_with("the image is 30000x30000, the camera's is 2048x1536"),
            "{err}"
        );
        // The same check for the other decoders' formats (a JPEG here).
        let img = image::GrayImage::from_pixel(64, 48, image::Luma([100]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
            .encode_image(&img)
            .unwrap();
        let err = decode_frame_with(&jpeg, Path::new("a.jpg"), &ReadLimits::for_camera(2048, 1536))
            .unwrap_err()
            .to_string();
        assert!(err.ends_with("the image is 64x48, the camera's is 2048x1536"), "{err}");
        assert!(decode_frame_with(&jpeg, Path::new("a.jpg"), &ReadLimits::for_camera(64, 48)).is_ok());
    }

    #[test]
    fn every_format_cut_short_is_refused() {
        let gray = image::GrayImage::from_fn(96, 64, |x, y| image::Luma([((x * 5 + y * 9) % 256) as u8]));
        let rgb = DynamicImage::ImageLuma8(gray.clone()).to_rgb8();
        let mut files: Vec<(&str, Vec<u8>)> = Vec::new();
        for (name, format, img) in [
            (
                "a.tif",
                image::ImageFormat::Tiff,
                DynamicImage::ImageLuma8(gray.clone()),
            ),
            ("a.pgm", image::ImageFormat::Pnm, DynamicImage::ImageLuma8(gray.clone())),
            ("rgb.png", image::ImageFormat::Png, DynamicImage::ImageRgb8(rgb.clone())),
            (
                "gray.png",
                image::ImageFormat::Png,
                DynamicImage::ImageLuma8(gray.clone()),
            ),
        ] {
            let mut bytes = Vec::new();
            img.write_to(&mut Cursor::new(&mut bytes), format).unwrap();
            files.push((name, bytes));
        }
        for (name, bytes) in files {
            assert!(decode_frame(&bytes, Path::new(name)).is_ok(), "{name}");
            let err = decode_frame(&bytes[..bytes.len() / 2], Path::new(name))
                .unwrap_err()
                .to_string();
            assert!(err.contains("truncated") || err.contains("cut short"), "{name}: {err}");
        }
    }

    #[test]
    fn a_jpeg_cut_short_is_refused() {
        let img = image::GrayImage::from_fn(320, 240, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]));
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 95)
            .encode_image(&img)
            .unwrap();
        assert!(decode_frame(&jpeg, Path::new("whole.jpg")).is_ok());
        for keep in [0.22, 0.5, 0.9, 0.999] {
            let cut = &jpeg[..(jpeg.len() as f64 * keep) as usize];
            let err = decode_frame(cut, Path::new("cut.jpg")).unwrap_err().to_string();
            assert!(err.contains("truncated"), "{keep}: {err}");
        }
    }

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
    fn the_png_written_is_read_alike_by_the_image_crate() {
        let data8: Vec<u8> = (0..37u32 * 5).map(|i| (i * 13 % 256) as u8).collect();
        let bytes = encode_png8(&Gray8::from_vec(37, 5, data8.clone()).unwrap(), Path::new("a.png")).unwrap();
        let theirs = image::load_from_memory(&bytes).unwrap();
        assert_eq!(theirs.as_luma8().unwrap().as_raw(), &data8);

        let data16: Vec<u16> = (0..37u32 * 5).map(|i| (i * 977 % 65536) as u16).collect();
        let bytes = encode_png16(&Gray16::from_vec(37, 5, data16.clone()).unwrap(), Path::new("b.png")).unwrap();
        let theirs = image::load_from_memory(&bytes).unwrap();
        assert_eq!(theirs.as_luma16().unwrap().as_raw(), &data16);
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
