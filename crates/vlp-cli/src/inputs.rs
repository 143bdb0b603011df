//! The flags several commands share: the map and camera files.

use std::path::{Path, PathBuf};

use anyhow::Result;
use vlp_core::{CameraInfo, LampMap};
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
    /// The largest frame file read, MiB: a larger file (or a device, pipe or folder) is that frame's failure.
    #[arg(long, value_name = "MIB", default_value_t = 256)]
    pub max_file_mib: u64,
}

impl MapCamera {
    /// Reads both files and checks that the map's tones suit the camera.
    pub fn load(&self) -> Result<(LampMap, CameraInfo)> {
        Ok(vlp_app::setup::map_and_camera(&self.map, &self.camera)?)
    }
}

impl MapCamera {
    /// What a frame file may be: at most `--max-file-mib`, of the camera's
    /// size (checked in its header, before its pixels are decoded).
    pub fn read_limits(&self, camera: &CameraInfo) -> vlp_io::ReadLimits {
        vlp_io::ReadLimits {
            max_file_bytes: self.max_file_mib.saturating_mul(1 << 20),
            ..vlp_io::ReadLimits::for_camera_info(camera)
        }
    }
}

/// A locator with the proximity recogniser, or with the trained model of
/// `model` (checked against the map and camera).
pub fn locator(map: LampMap, camera: &CameraInfo, cfg: LocatorConfig, model: Option<&Path>) -> Result<Locator> {
    Ok(vlp_app::setup::locator(map, camera, cfg, model)?)
}
