//! Tolerance bands in the check and the plan: lamps seen together whose
//! real tones could be each other's are a commissioning error; lamps never
//! in one frame may share close tones; a plan keeps its bands apart.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use vlp_core::{CameraInfo, Lamp, LampMap, Tolerance};
use vlp_lamp::Timer;
use vlp_registry::{CheckConfig, PlanConfig, Viewing, check, plan};

fn config() -> CheckConfig {
    let camera = CameraInfo::new(
        "ub300", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2.0e-5,
    )
    .unwrap();
    CheckConfig {
        viewing: Viewing::new(&camera, 0.25),
        timer: Timer::BLE_SOC,
        hazards: Vec::new(),
    }
}

fn overlaps(map: &LampMap) -> Vec<Vec<u16>> {
    check(map, &config())
        .into_iter()
        .filter(|f| f.kind == "tolerance")
        .map(|f| f.lamps)
        .collect()
}

#[test]
fn lamps_seen_together_with_overlapping_bands_are_reported() {
    // 2000 and 2050 Hz are 2.5 % apart: apart at the default 1 %, not at 2 %.
    let lamps = vec![
        Lamp::tone(1, [0.0, 0.0, 2.85], 0.15, 2000.0, 0.5),
        Lamp::tone(2, [1.0, 0.0, 2.85], 0.15, 2050.0, 0.5),
        // The same tone far away (never in one frame with lamp 1).
        Lamp::tone(3, [40.0, 0.0, 2.85], 0.15, 2010.0, 0.3),
    ];
    let narrow = LampMap::new(lamps.clone()).unwrap();
    assert!(overlaps(&narrow).is_empty(), "{:?}", overlaps(&narrow));
    let wide = LampMap::with_tolerance(
        lamps.clone(),
        Tolerance {
            frequency: 0.02,
            duty: 0.04,
        },
    )
    .unwrap();
    assert_eq!(overlaps(&wide), vec![vec![1, 2]]);
    let msg = check(&wide, &config())
        .into_iter()
        .find(|f| f.kind == "tolerance")
        .unwrap()
        .message;
    assert!(
        msg.contains("2000 Hz +-2.0 %") && msg.contains("2050 Hz +-2.0 %"),
        "{msg}"
    );
    // One lamp's own wider band is enough.
    let mut own = lamps;
    own[1].frequency_tolerance = Some(0.02);
    assert_eq!(overlaps(&LampMap::new(own).unwrap()), vec![vec![1, 2]]);
}

#[test]
fn a_plan_keeps_the_bands_of_lamps_in_one_frame_apart() {
    let positions: Vec<[f64; 3]> = (0..36)
        .map(|k| [f64::from(k % 6) * 1.5, f64::from(k / 6) * 1.5, 2.85])
        .collect();
    let mut cfg = PlanConfig::new(config().viewing);
    cfg.tolerance = Tolerance {
        frequency: 0.02,
        duty: 0.06,
    };
    let (map, _) = plan(&positions, &cfg).unwrap();
    assert_eq!(map.tolerance(), cfg.tolerance);
    assert!(overlaps(&map).is_empty(), "{:?}", overlaps(&map));
}
