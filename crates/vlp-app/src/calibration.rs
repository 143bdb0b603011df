//! What calibration takes from the pipeline: each frame's recognised,
//! whole lamps (the calibration crate sees no image).

use vlp_calib::{FrameLamps, LampPoint};
use vlp_pipeline::Observed;

/// The recognised lamps of frame `image` that the frame's edge does not
/// cut, with their measured centres and sigmas.
pub fn frame_lamps(image: String, seen: &Observed) -> FrameLamps {
    FrameLamps {
        image,
        points: seen
            .leds
            .iter()
            .filter(|l| !l.clipped)
            .map(|l| LampPoint {
                id: l.id,
                centre_px: l.centre_px,
                sigma_px: l.centre_sigma_px,
            })
            .collect(),
    }
}
