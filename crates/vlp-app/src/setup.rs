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

/// What `vlp lamps check` finds wrong in a map that the locator must not
/// guess at: lamps that can share a frame while their tolerance bands
/// overlap (a commissioning error: their real tones may be either's).
/// Refused unless `allow`, when each is a warning returned; the camera at
/// `height` (the floor when unknown, where the most lamps share a frame).
pub fn check_bands(
    map: &LampMap,
    camera: &CameraInfo,
    height: Option<f64>,
    allow: bool,
) -> Result<Vec<String>, AppError> {
    let viewing = vlp_registry::Viewing::new(camera, height.unwrap_or(0.0));
    let cfg = vlp_registry::CheckConfig {
        viewing,
        timer: vlp_lamp::Timer::BLE_SOC,
        hazards: Vec::new(),
    };
    let overlaps: Vec<String> = vlp_registry::check(map, &cfg)
        .into_iter()
        .filter(|f| f.kind == "tolerance")
        .map(|f| f.message)
        .collect();
    match overlaps.first() {
        Some(first) if !allow => Err(AppError::Bands {
            count: overlaps.len(),
            first: first.clone(),
        }),
        _ => Ok(overlaps),
    }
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
