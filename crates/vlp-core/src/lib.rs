//! Core types and file formats of vlp.
//!
//! Conventions (the contract, `interfaces.md` §1): SI units (metres,
//! radians, seconds, hertz); world frame `map` with z up; camera frame as in
//! OpenCV (x right, y down the image, z along the optical axis, looking up);
//! pixel (u, v) = (column, row) with the centre of pixel (0, 0) at (0, 0);
//! `yaw` is the heading of the level camera mount about world +z, in (-pi, pi].
//!
//! Every loader validates what it reads and names the file, the item (a lamp
//! by index and id) and the field in its errors; what a writer writes, the
//! loader reads back identically.

pub mod camera;
pub mod error;
pub mod image;
pub mod map;
pub mod num;
pub mod record;
pub mod sensors;
pub mod truth;

pub use camera::CameraInfo;
pub use error::{FormatError, Origin};
pub use image::{Frame, Gray8, Gray16, Image};
pub use map::{Lamp, LampMap, LampShape, MacAddress, Modulation, Tolerance};
pub use truth::{FrameTruth, LedTruth, nearest_led, normalize_angle};
