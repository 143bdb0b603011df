//! What a located image shows of the plant's lamps, for the registry's
//! lamp health ([`vlp_registry::health`]): the lamps seen, with their tone
//! and level, and the lamps the pose puts in view that were not seen.

use vlp_pipeline::{Located, Locator};
use vlp_registry::health::{SeenLamp, SightingsRecord};

/// A lamp counts as expected only if its image, from the pose, lies whole
/// this many pixels inside the frame: one cut by the edge may be refused
/// for it.
const EDGE_MARGIN_PX: f64 = 3.0;
/// ... and spans at least this many stripe periods (fewer are not read).
const MIN_PERIODS: f64 = 2.5;
/// An unnamed region counts as the lamp's when its centre lies within
/// this fraction of the lamp's expected radius (plus a pixel) of where
/// the pose puts it.
const SAME_PLACE: f64 = 0.5;

/// A lamp's level, a fraction of the sensor's `full_scale`, as it would
/// read on the optical axis: the image of a lamp seen `theta` off the
/// axis is darker by the lens's natural vignetting, `cos^4 theta`.
fn level_on_axis(model: &vlp_geom::CameraModel, centre_px: nalgebra::Vector2<f64>, level: f64, full_scale: f64) -> f64 {
    match model.unproject(centre_px) {
        Ok(n) => {
            let cos2 = 1.0 / (1.0 + n.norm_squared());
            level / full_scale / (cos2 * cos2)
        }
        Err(_) => f64::NAN,
    }
}

/// The image a sighting is of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen<'a> {
    /// The robot that saw it.
    pub robot: &'a str,
    /// Its stamp, seconds.
    pub stamp_s: f64,
    /// The registry's map version it was located with.
    pub map_version: Option<u64>,
    /// Its samples' full scale (255 for 8-bit images).
    pub full_scale: f64,
}

/// The sightings of `located`, `image` as `locator` located it.
pub fn sightings(locator: &Locator, located: &Located, image: Seen<'_>) -> SightingsRecord {
    let full_scale = image.full_scale;
    let model = locator.detector().model();
    let min_diameter = locator.detector().config().min_diameter_px;
    let (w, h) = (f64::from(model.width), f64::from(model.height));
    let pose = &located.pose;
    let mut seen: Vec<SeenLamp> = located
        .leds
        .iter()
        .map(|l| SeenLamp {
            id: l.id,
            named: true,
            frequency_hz: l.tone.frequency_hz,
            frequency_sigma_hz: l.tone.frequency_sigma_hz,
            duty: l.tone.duty,
            duty_sigma: l.tone.duty_sigma,
            level: level_on_axis(model, l.centre_px, l.level, full_scale),
            saturated: l.saturated,
            clipped: l.clipped,
        })
        .collect();
    let mut missed = Vec::new();
    // Only lamps near enough to be in view are projected: the farthest a
    // lamp can be seen is its height above the camera times the half
    // diagonal over the focal length (distortion widens it a little).
    let reach = 1.5 * (w.hypot(h) / 2.0) / model.fx.min(model.fy);
    for lamp in locator.map().lamps() {
        let dz = lamp.position[2] - pose.position.z;
        let dxy = (lamp.position[0] - pose.position.x).hypot(lamp.position[1] - pose.position.y);
        if dz <= 0.0 || dxy > dz * reach + lamp.diameter {
            continue;
        }
        if seen.iter().any(|s| s.id == lamp.id) || located.rejected.iter().any(|r| r.id == lamp.id) {
            continue;
        }
        let Some((px, radius)) = locator.project_lamp(pose, lamp.id) else {
            continue;
        };
        let inside = px.x - radius >= EDGE_MARGIN_PX
            && px.y - radius >= EDGE_MARGIN_PX
            && px.x + radius <= w - 1.0 - EDGE_MARGIN_PX
            && px.y + radius <= h - 1.0 - EDGE_MARGIN_PX;
        let readable = 2.0 * radius >= min_diameter
            && lamp
                .tone_params()
                .is_none_or(|(f, _)| 2.0 * radius * f * locator.line_time_s() >= MIN_PERIODS);
        if !(inside && readable) {
            continue;
        }
        // A lit region where it should be, that the recogniser would not
        // name: the lamp, its tone off its band.
        let unnamed = located
            .unknown
            .iter()
            .filter(|u| (u.centre_px - px).norm() <= SAME_PLACE * radius + 1.0)
            .min_by(|a, b| (a.centre_px - px).norm().total_cmp(&(b.centre_px - px).norm()));
        match unnamed {
            Some(u) => seen.push(SeenLamp {
                id: lamp.id,
                named: false,
                frequency_hz: u.tone.frequency_hz,
                frequency_sigma_hz: u.tone.frequency_sigma_hz,
                duty: u.tone.duty,
                duty_sigma: u.tone.duty_sigma,
                level: level_on_axis(model, u.centre_px, u.level, full_scale),
                saturated: u.saturated,
                clipped: false,
            }),
            None => missed.push(lamp.id),
        }
    }
    SightingsRecord {
        robot: image.robot.to_owned(),
        stamp_s: image.stamp_s,
        map_version: image.map_version,
        camera_position: pose.position.into(),
        seen,
        missed,
    }
}
