//! Every scenario file shipped in `examples/scenarios` loads and resolves.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use vlp_sim::ScenarioSpec;

#[test]
fn shipped_scenarios_resolve() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let spec = ScenarioSpec::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let sc = spec.resolve().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!sc.frames.is_empty(), "{}", path.display());
        n += 1;
    }
    assert!(n >= 3, "{n} scenario files in {}", dir.display());
}

#[test]
fn the_hard_recognition_case_is_as_described() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/scenarios/hall-32-packed-tones.toml");
    let spec = ScenarioSpec::load(&path).unwrap();
    let lamps = spec.map.lamps();
    assert_eq!(lamps.len(), 32);
    let mut f: Vec<f64> = lamps.iter().map(|l| l.tone_params().unwrap().0).collect();
    f.sort_by(f64::total_cmp);
    assert!(f.windows(2).all(|w| (w[1] - w[0] - 150.0).abs() < 1e-9), "{f:?}");
    assert!(lamps.iter().all(|l| (0.3..=0.7).contains(&l.tone_params().unwrap().1)));
    // 2 to 6 m above the camera.
    let z = 0.3;
    assert!(
        lamps
            .iter()
            .all(|l| (2.0 - 1e-9..=6.0 + 1e-9).contains(&(l.position[2] - z)))
    );
    assert_eq!((spec.sensor.speck_rate, spec.sensor.streak_rate), (300.0, 20.0));
}
