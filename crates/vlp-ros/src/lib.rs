//! The ROS 2 side of vlp: the messages it reads and writes (CDR, as the
//! ROS 2 middlewares put them on the wire), ROS 2 bags in MCAP, and the
//! conversions between camera images and vlp frames.
//!
//! Conventions: REP 103 and REP 105. Poses are in `map` (x, y on the floor,
//! z up); orientations are quaternions (x, y, z, w); covariances are 6 x 6
//! row-major over (x, y, z, rotation about x, y, z). Times are
//! `builtin_interfaces/Time` from the image's header stamp, taken as the
//! exposure midpoint of the middle row (the contract's frame time).
//! Nothing here knows the command line; `vlp-cli` is the adapter.

pub mod bag;
pub mod cdr;
pub mod image;
#[cfg(feature = "zenoh")]
pub mod live;
pub mod msg;
pub mod param;
pub mod results;
pub mod tf;
pub mod typehash;

pub use bag::{BagError, BagImage, BagImages, BagWriter, ImagePayload};
pub use cdr::{CdrError, CdrReader, CdrWriter};
pub use image::{
    ImageMsgError, frame_from_compressed, frame_from_compressed_with, frame_from_image, frame_from_image_with,
    image_from_frame,
};
pub use msg::Message;
pub use results::{PoseReport, ResultsBag, RosFrames};
