//! The inputs several commands share: the map and camera files, and the
//! recogniser (proximity, or a trained model).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use vlp_core::{CameraInfo, Frame, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};

/// `--map` and `--camera`.
#[derive(clap::Args)]
pub struct MapCamera {
    /// The lamp map (TOML).
    #[arg(long)]
    pub map: PathBuf,
    /// The camera (ROS camera_info YAML with line_time and exposure_time).
    #[arg(long)]
    pub camera: PathBuf,
}

impl MapCamera {
    /// Reads both files and checks that the map's tones suit the camera.
    pub fn load(&self) -> Result<(LampMap, CameraInfo)> {
        let map = LampMap::load(&self.map)?;
        let camera = CameraInfo::load(&self.camera)?;
        map.check_camera(&camera, &self.map)?;
        Ok((map, camera))
    }
}

/// A locator with the proximity recogniser, or with the trained model of
/// `model` (checked against the map and camera).
pub fn locator(map: LampMap, camera: &CameraInfo, cfg: LocatorConfig, model: Option<&Path>) -> Result<Locator> {
    match model {
        Some(path) => {
            let classifier = crate::train::load_model(path, &map, camera)?;
            Locator::with_classifier(map, camera, cfg, classifier)
        }
        None => Locator::new(map, camera, cfg),
    }
    .context("cannot set up the locator")
}

/// Where one frame of `vlp locate` or `vlp track` comes from. Made as the
/// source is read, in order; loaded on a worker ([`Load::frame`]), where the
/// reading and decoding run in parallel with the other frames'.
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

impl Load {
    /// The frame, read and decoded, or why it could not be.
    pub fn frame(self) -> Result<Frame, String> {
        match self {
            Load::File(path) => vlp_io::read_frame(&path).map_err(|e| e.to_string()),
            Load::Message(m) => m.decode().map_err(|e| e.to_string()),
            Load::Frame(frame) => Ok(frame),
            Load::Bad(why) => Err(why),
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
pub fn bag_frames(bag: &Path, topic: &str) -> Result<impl Iterator<Item = BagFrame> + use<>> {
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
