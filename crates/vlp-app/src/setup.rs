//! A locator from its files: the map and camera (checked against each
//! other) and the recogniser (proximity, or a trained model).

use std::path::Path;
use std::sync::Arc;

use vlp_core::{CameraInfo, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_recognize::{LedClassifier, Trained, TrainedModel};

use crate::AppError;

/// Reads the map and the camera and checks that the map's tones suit the
/// camera (each error names its file and field).
pub fn map_and_camera(map: &Path, camera: &Path) -> Result<(LampMap, CameraInfo), AppError> {
    let lamps = LampMap::load(map)?;
    let cam = CameraInfo::load(camera)?;
    lamps.check_camera(&cam, map)?;
    Ok((lamps, cam))
}

/// A trained LED-ID model (from `vlp train`), checked against the map and
/// camera it is to be used with.
pub fn load_model(path: &Path, map: &LampMap, camera: &CameraInfo) -> Result<Arc<dyn LedClassifier>, AppError> {
    let text = std::fs::read_to_string(path).map_err(|source| AppError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let model = TrainedModel::from_json(&text, &path.display().to_string(), map, camera)?;
    Ok(Arc::new(Trained::new(model, camera)))
}

/// A locator with the proximity recogniser, or with the trained model of
/// `model`.
pub fn locator(
    map: LampMap,
    camera: &CameraInfo,
    cfg: LocatorConfig,
    model: Option<&Path>,
) -> Result<Locator, AppError> {
    match model {
        Some(path) => {
            let classifier = load_model(path, &map, camera)?;
            Locator::with_classifier(map, camera, cfg, classifier)
        }
        None => Locator::new(map, camera, cfg),
    }
    .map_err(AppError::Locator)
}
