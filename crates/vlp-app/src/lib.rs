//! The application layer of vlp, between the algorithm crates and the
//! binary: where frames come from ([`source`]), the ordered parallel
//! stream that reads and decodes them ([`stream`]), the setting up of a
//! locator from its files ([`setup`]), a sequence located and filtered
//! over time ([`sequence`]), and the ROS 2 locator node's logic as a state
//! machine ([`locator_node`]): messages in, messages out, the middleware
//! left to `vlp-ros`. Nothing here knows of a terminal, and only `live`
//! (feature `ros2`: the nodes run on a `vlp-ros` session) of a
//! middleware, so the rest is tested without either.

pub mod calibration;
pub mod camera_node;
pub mod commissioning;
pub mod demo;
pub mod device;
pub mod evaluation;
pub mod health;
#[cfg(feature = "ros2")]
pub mod live;
pub mod locator_node;
pub mod node_settings;
pub mod odometry;
pub mod params;
pub mod sequence;
pub mod setup;
pub mod sightings;
pub mod simulate;
pub mod source;
pub mod stream;
pub mod survey;

use std::path::PathBuf;

/// Progress of a long stage, frame by frame (a terminal's bar, or
/// nothing): rendering, locating.
pub trait Progress: Sync {
    /// A stage of `frames` frames begins.
    fn begin(&self, what: &str, frames: usize);
    /// One more frame of it is done (from any worker thread).
    fn frame(&self);
    /// The stage is over.
    fn end(&self);
}

/// No progress shown.
pub struct Quiet;

impl Progress for Quiet {
    fn begin(&self, _: &str, _: usize) {}
    fn frame(&self) {}
    fn end(&self) {}
}

/// Why an application step could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// A map, camera or truth file that is not what its format says.
    #[error(transparent)]
    Format(#[from] vlp_core::FormatError),
    /// A file or folder that cannot be read.
    #[error("cannot read {}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A truth file without a frame.
    #[error("{}: no frames", file.display())]
    NoFrames {
        /// The file.
        file: PathBuf,
    },
    /// A folder given as frames without an image file in it.
    #[error("{}: no image files (png, jpg, tiff, pgm) in it", dir.display())]
    NoImages {
        /// The folder.
        dir: PathBuf,
    },
    /// A bad line of a timestamps file.
    #[error("{}: line {line}: {message}", file.display())]
    Times {
        /// The file.
        file: PathBuf,
        /// From 1.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A timestamps file with a time for each frame but not as many.
    #[error("{}: {times} timestamps for {frames} frames", file.display())]
    TimesCount {
        /// The file.
        file: PathBuf,
        /// Times in it.
        times: usize,
        /// Frames in the sequence.
        frames: usize,
    },
    /// A camera that cannot be opened.
    #[error(transparent)]
    Device(#[from] device::DeviceError),
    /// A bag that cannot be read.
    #[error(transparent)]
    Bag(#[from] vlp_ros::BagError),
    /// A trained model that cannot be used with the map and camera.
    #[error(transparent)]
    Model(#[from] vlp_recognize::ModelError),
    /// Lamps that can share a frame with overlapping tolerance bands.
    #[error(
        "{count} pair(s) of lamps seen together have overlapping tolerance bands, a commissioning error \
         (`vlp lamps check` lists them; --allow-overlapping-bands goes on with a warning): {first}"
    )]
    Bands {
        /// Pairs found.
        count: usize,
        /// The first, as `vlp lamps check` says it.
        first: String,
    },
    /// Settings the locator refuses.
    #[error("cannot set up the locator")]
    Locator(#[source] vlp_pipeline::LocateError),
    /// A frame whose lamps could not be read.
    #[error("{}: cannot read its lamps", file.display())]
    Frame {
        /// The frame's file.
        file: PathBuf,
        /// Why.
        #[source]
        source: vlp_pipeline::LocateError,
    },
    /// Settings the lamp tracker refuses.
    #[error("tracking settings")]
    Tracking(#[source] vlp_pipeline::LocateError),
    /// Settings the pose filter refuses.
    #[error("filter settings")]
    Filter(#[source] vlp_filter::ConfigError),
    /// A survey that cannot be solved.
    #[error(transparent)]
    Survey(#[from] vlp_survey::SurveyError),
    /// A drive that gives a survey nothing to work on.
    #[error("{0}")]
    Drive(String),
}

/// An error with its causes, `a: b: c`.
pub(crate) fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text = format!("{text}: {c}");
        cause = c.source();
    }
    text
}
