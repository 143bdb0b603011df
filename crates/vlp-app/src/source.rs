//! Where frames come from: image files and folders of them, a ROS 2 bag's
//! image topic, a camera's frames already in memory. A source is read in
//! order on the calling thread and yields a [`Load`] per frame; the
//! reading and decoding happen on a worker ([`Load::frame`]), in parallel
//! with the other frames' ([`crate::stream::ordered`]).

use std::path::{Path, PathBuf};

use vlp_core::Frame;

use crate::AppError;

/// One frame to be read. Made as the source is read, in order; loaded on a
/// worker ([`Load::frame`]).
pub enum Load {
    /// An image file.
    File(PathBuf),
    /// A bag's image message.
    Message(Box<vlp_ros::BagImage>),
    /// A camera's frame, already in memory.
    Frame(Frame),
    /// A frame that could not be read: reported, and the stream goes on.
    Bad(String),
}

/// Why a frame could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The image file is missing, unreadable or not an image.
    #[error(transparent)]
    File(#[from] vlp_io::ImageError),
    /// The bag's message does not hold an image vlp reads.
    #[error(transparent)]
    Message(#[from] vlp_ros::image::ImageMsgError),
    /// The source could not give the frame (a damaged bag message, a
    /// camera's lost frame), with its reason.
    #[error("{0}")]
    Source(String),
}

impl Load {
    /// The frame, read and decoded, or why it could not be.
    pub fn frame(self) -> Result<Frame, LoadError> {
        self.frame_with(&vlp_io::ReadLimits::default())
    }

    /// The frame of a file read within `limits` (the camera's size, a
    /// file size cap), or why it could not be.
    pub fn frame_with(self, limits: &vlp_io::ReadLimits) -> Result<Frame, LoadError> {
        match self {
            Load::File(path) => Ok(vlp_io::read_frame_with(&path, limits)?),
            Load::Message(m) => Ok(m.decode_with(limits)?),
            Load::Frame(frame) => Ok(frame),
            Load::Bad(why) => Err(LoadError::Source(why)),
        }
    }

    /// The stamp a bag's message carries, in seconds.
    pub fn stamp_s(&self) -> Option<f64> {
        match self {
            Load::Message(m) => Some(m.stamp_s),
            _ => None,
        }
    }
}

/// One message of a bag's image topic: its name in the output
/// (`BAG:TOPIC#INDEX`) and the message, or why it could not be read.
pub type BagFrame = (String, Load);

/// The image messages of `topic` in `bag`, streamed. A bag without that
/// topic (or not a bag at all) is an error before the first frame; a
/// message that does not decode, or later damage, is an item's error.
pub fn bag_frames(bag: &Path, topic: &str) -> Result<impl Iterator<Item = BagFrame> + use<>, AppError> {
    let mut images = vlp_ros::BagImages::open(bag, topic)?.peekable();
    if let Some(Err(e)) = images.peek()
        && !matches!(e, vlp_ros::BagError::Message { .. })
        && let Some(Err(e)) = images.next()
    {
        return Err(e.into());
    }
    let prefix = format!("{}:{topic}", bag.display());
    Ok(images.map(move |m| match m {
        Ok(m) => (format!("{prefix}#{}", m.index), Load::Message(Box::new(m))),
        Err(vlp_ros::BagError::Message { index, source, .. }) => {
            (format!("{prefix}#{index}"), Load::Bad(source.to_string()))
        }
        Err(e) => (prefix.clone(), Load::Bad(e.to_string())),
    }))
}

/// The image files `path` stands for: itself, or a folder's image files
/// (its `images/` subfolder's, when it has one: a scenario or recording
/// folder) in name order. A folder without any is an error.
pub fn image_files(path: &Path) -> Result<Vec<PathBuf>, AppError> {
    if !path.is_dir() {
        return Ok(vec![path.to_path_buf()]);
    }
    let dir = if path.join("images").is_dir() {
        path.join("images")
    } else {
        path.to_path_buf()
    };
    let entries = std::fs::read_dir(&dir).map_err(|source| AppError::Io {
        path: dir.clone(),
        source,
    })?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                matches!(
                    e.to_ascii_lowercase().as_str(),
                    "png" | "jpg" | "jpeg" | "tif" | "tiff" | "pgm"
                )
            })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(AppError::NoImages { dir });
    }
    Ok(files)
}

/// The image files of several paths, in order ([`image_files`] of each).
pub fn all_image_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, AppError> {
    let mut files = Vec::new();
    for p in paths {
        files.extend(image_files(p)?);
    }
    Ok(files)
}

/// A timestamps file: one time in seconds a line, in frame order, not
/// going back; blank lines and `#` comments are skipped. `frames` is how
/// many the sequence has.
pub fn read_times(path: &Path, frames: usize) -> Result<Vec<f64>, AppError> {
    let text = std::fs::read_to_string(path).map_err(|source| AppError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |line: usize, message: String| AppError::Times {
        file: path.to_path_buf(),
        line,
        message,
    };
    let mut times = Vec::with_capacity(frames);
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let t: f64 = line
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite())
            .ok_or_else(|| bad(i + 1, format!("`{line}` is not a time in seconds")))?;
        if let Some(&last) = times.last()
            && t < last
        {
            return Err(bad(i + 1, format!("time {t} is before the previous one ({last})")));
        }
        times.push(t);
    }
    if times.len() != frames {
        return Err(AppError::TimesCount {
            file: path.to_path_buf(),
            times: times.len(),
            frames,
        });
    }
    Ok(times)
}

/// One frame of a sequence as its output names it: its name, and its time
/// in seconds (none for a camera frame that could not be read).
pub struct SequenceFrame {
    /// The file, `BAG:TOPIC#INDEX` or `DEVICE#INDEX`.
    pub name: String,
    /// The frame's time: the file's from the sequence's times, the bag
    /// message's stamp, the camera driver's.
    pub t_s: Option<f64>,
}

/// Where a sequence's frames come from.
pub enum SequenceInput {
    /// Image files, each with its time (seconds).
    Files(Vec<(PathBuf, f64)>),
    /// A bag's image topic, timed by the messages' header stamps.
    Bag {
        /// The bag (MCAP).
        bag: PathBuf,
        /// The image topic.
        topic: String,
    },
    /// A camera's frames as they come, stamped by the host's clock.
    Camera {
        /// The camera asked for.
        config: crate::device::CameraConfig,
        /// Stop after this many frames (`None`: until it fails).
        max_frames: Option<u64>,
    },
}

/// A sequence's frames, streamed in order, whatever their source. A camera
/// that fails ends the stream; [`SequenceSource::failure_handle`] then says why.
pub struct SequenceSource {
    frames: Box<dyn Iterator<Item = (SequenceFrame, Load)>>,
    failed: std::rc::Rc<std::cell::RefCell<Option<crate::device::DeviceError>>>,
    description: Option<String>,
}

impl SequenceSource {
    /// Opens the source: a bag without the topic, or a camera that cannot
    /// be opened, is an error before the first frame.
    pub fn open(input: SequenceInput) -> Result<Self, AppError> {
        let failed = std::rc::Rc::new(std::cell::RefCell::new(None));
        let (frames, description): (Box<dyn Iterator<Item = (SequenceFrame, Load)>>, _) = match input {
            SequenceInput::Files(files) => (
                Box::new(files.into_iter().map(|(path, t)| {
                    let name = path.to_string_lossy().into_owned();
                    (SequenceFrame { name, t_s: Some(t) }, Load::File(path))
                })),
                None,
            ),
            SequenceInput::Bag { bag, topic } => (
                Box::new(bag_frames(&bag, &topic)?.map(|(name, load)| {
                    let t_s = load.stamp_s();
                    (SequenceFrame { name, t_s }, load)
                })),
                None,
            ),
            SequenceInput::Camera { config, max_frames } => {
                let mut camera = crate::device::Camera::open(&config)?;
                let description = camera.description();
                let (device, failed) = (config.device.display().to_string(), failed.clone());
                let mut index = 0u64;
                let frames = std::iter::from_fn(move || {
                    if max_frames.is_some_and(|m| index >= m) {
                        return None;
                    }
                    let name = format!("{device}#{index}");
                    index += 1;
                    match camera.next_frame() {
                        Ok(Ok((frame, t))) => Some((SequenceFrame { name, t_s: Some(t) }, Load::Frame(frame))),
                        // One lost frame: its line says why, the stream goes on.
                        Ok(Err(why)) => Some((SequenceFrame { name, t_s: None }, Load::Bad(why.to_string()))),
                        // The camera is gone: the stream ends, and the run fails.
                        Err(e) => {
                            *failed.borrow_mut() = Some(e);
                            None
                        }
                    }
                });
                (Box::new(frames), Some(description))
            }
        };
        Ok(Self {
            frames,
            failed,
            description,
        })
    }

    /// What a camera source reads, for logs (`None` for files and bags).
    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// A handle that says why the stream ended early (the camera failed),
    /// read after the stream was consumed.
    pub fn failure_handle(&self) -> SequenceFailure {
        SequenceFailure(self.failed.clone())
    }
}

/// Why a [`SequenceSource`] ended early, read after it was consumed.
pub struct SequenceFailure(std::rc::Rc<std::cell::RefCell<Option<crate::device::DeviceError>>>);

impl SequenceFailure {
    /// The camera's failure, if the stream ended on one.
    pub fn take(&self) -> Option<crate::device::DeviceError> {
        self.0.borrow_mut().take()
    }
}

impl Iterator for SequenceSource {
    type Item = (SequenceFrame, Load);

    fn next(&mut self) -> Option<Self::Item> {
        self.frames.next()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn times_are_checked_line_by_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.txt");
        std::fs::write(&path, "# stamps\n0.0\n\n0.1\n0.25\n").unwrap();
        assert_eq!(read_times(&path, 3).unwrap(), vec![0.0, 0.1, 0.25]);
        let e = read_times(&path, 4).unwrap_err().to_string();
        assert!(e.contains("3 timestamps for 4 frames"), "{e}");
        std::fs::write(&path, "0.0\n0.2\n0.1\n").unwrap();
        let e = read_times(&path, 3).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("before the previous"), "{e}");
        std::fs::write(&path, "0.0\nnan\n").unwrap();
        let e = read_times(&path, 2).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("`nan`"), "{e}");
    }

    #[test]
    fn a_folder_stands_for_its_images_in_name_order() {
        let dir = tempfile::tempdir().unwrap();
        for name in ["b.png", "a.PGM", "notes.txt", "c.jpg"] {
            std::fs::write(dir.path().join(name), b"").unwrap();
        }
        let files = image_files(dir.path()).unwrap();
        let names: Vec<_> = files.iter().map(|p| p.file_name().unwrap().to_str().unwrap()).collect();
        assert_eq!(names, ["a.PGM", "b.png", "c.jpg"]);
        let empty = tempfile::tempdir().unwrap();
        assert!(matches!(image_files(empty.path()), Err(AppError::NoImages { .. })));
    }

    #[test]
    fn a_sequence_of_files_names_and_times_each_and_a_bad_source_fails_first() {
        let files = vec![(PathBuf::from("a.png"), 0.0), (PathBuf::from("b.png"), 0.1)];
        let source = SequenceSource::open(SequenceInput::Files(files)).unwrap();
        assert!(source.description().is_none());
        let failed = source.failure_handle();
        let got: Vec<(String, Option<f64>)> = source.map(|(f, _)| (f.name, f.t_s)).collect();
        assert_eq!(got, [("a.png".to_owned(), Some(0.0)), ("b.png".to_owned(), Some(0.1))]);
        assert!(failed.take().is_none());
        let dir = tempfile::tempdir().unwrap();
        let not_a_bag = dir.path().join("x.mcap");
        std::fs::write(&not_a_bag, b"not a bag").unwrap();
        let input = SequenceInput::Bag {
            bag: not_a_bag,
            topic: "/camera/image_raw".into(),
        };
        assert!(SequenceSource::open(input).is_err());
        let camera = SequenceInput::Camera {
            config: crate::device::CameraConfig {
                device: PathBuf::from("/nonexistent/video9"),
                width: None,
                height: None,
                fps: None,
                exposure_us: None,
                pixel_format: None,
            },
            max_frames: Some(1),
        };
        let e = SequenceSource::open(camera).err().unwrap().to_string();
        assert!(e.contains("/nonexistent/video9"), "{e}");
    }
}
