//! A located frame as its output line ([`vlp_core::record`]).

use vlp_core::LampMap;
use vlp_core::record::{FrameRecord, HazardRecord, LedRecord, UnknownRecord};

use crate::{Located, RecognisedLed, UnknownRegion};

impl RecognisedLed {
    /// The lamp as its line lists it, with the tone its stripes read (what
    /// `vlp lamps measure` and a commissioning engineer look at).
    pub fn record(&self) -> LedRecord {
        LedRecord {
            id: self.id,
            u: self.centre_px.x,
            v: self.centre_px.y,
            centre_sigma_px: Some(self.centre_sigma_px),
            frequency_hz: Some(self.tone.frequency_hz),
            frequency_sigma_hz: Some(self.tone.frequency_sigma_hz),
            duty: Some(self.tone.duty),
            duty_sigma: Some(self.tone.duty_sigma),
        }
    }
}

impl UnknownRegion {
    /// The region as its line lists it.
    pub fn record(&self) -> UnknownRecord {
        UnknownRecord {
            u: self.centre_px.x,
            v: self.centre_px.y,
            reason: self.reason.clone(),
        }
    }
}

impl Located {
    /// The frame's line: pose, lamps, covariance, reprojection error, the
    /// lamps left out and the regions not named; `z` only when estimated.
    pub fn record(&self, image: impl Into<String>) -> FrameRecord {
        let p = &self.pose;
        let cov = p.covariance_xy_yaw();
        let mut r = FrameRecord::located(
            image,
            [p.position.x, p.position.y, p.yaw],
            self.leds.iter().map(RecognisedLed::record).collect(),
        );
        r.z = p.z_estimated.then_some(p.position.z);
        r.covariance = Some(std::array::from_fn(|i| std::array::from_fn(|j| cov[(i, j)])));
        r.reprojection_rms_px = Some(p.reprojection_rms_px);
        r.rejected_leds = self.rejected.iter().map(RecognisedLed::record).collect();
        r.unknown_leds = self.unknown.iter().map(UnknownRegion::record).collect();
        r
    }

    /// Each recognised lamp whose map entry carries a hazard note, with its
    /// note and its horizontal distance from `xy` (the reported position)
    /// to the point under it, nearest first (the seed's §II-B: lamps by
    /// stairs and large equipment warn the robot).
    pub fn hazards(&self, map: &LampMap, xy: [f64; 2]) -> Vec<HazardRecord> {
        let mut near: Vec<HazardRecord> = self
            .leds
            .iter()
            .filter_map(|l| map.get(l.id))
            .filter_map(|m| {
                Some(HazardRecord {
                    id: m.id,
                    hazard: m.hazard.clone()?,
                    distance_m: (m.position[0] - xy[0]).hypot(m.position[1] - xy[1]),
                })
            })
            .collect();
        near.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
        near
    }
}
