//! The trained recogniser end to end: samples from the simulator, a model,
//! its file, and recognition of frames it was not trained on.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::path::Path;
use std::sync::Arc;

use vlp_core::{CameraInfo, Frame, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};
use vlp_recognize::{FitConfig, LedClassifier, ModelError, ModelSettings, Trained, TrainedModel};
use vlp_sim::{Renderer, Scenario};
use vlp_train::{SampleConfig, simulate_samples};

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

fn hall() -> Scenario {
    vlp_sim::ScenarioSpec::load(root().join("examples/scenarios/hall-32-packed-tones.toml"))
        .unwrap()
        .resolve()
        .unwrap()
}

fn train(map: &LampMap, camera: &CameraInfo, height: f64, per_lamp: usize) -> TrainedModel {
    let mut cfg = SampleConfig::at_height(height);
    cfg.samples_per_lamp = per_lamp;
    let (samples, stats) = simulate_samples(map, camera, &cfg).unwrap();
    assert!(stats.lamp_regions > per_lamp * map.lamps().len() / 2, "{stats:?}");
    TrainedModel::fit(map, camera, &samples, &FitConfig::default(), vec!["test".into()]).unwrap()
}

/// The hard hall: a model trained on simulated windows names the lamps of
/// whole frames it never saw, more of them than the proximity method, and
/// never a wrong one.
#[test]
fn trained_model_beats_proximity_on_the_packed_hall() {
    let sc = hall();
    let map = sc.spec.map.clone();
    let model = train(&map, &sc.camera, 0.3, 80);
    let t = &model.training;
    assert!(t.held_out_identified as f64 >= 0.9 * t.held_out_lamps as f64, "{t:?}");
    let trained: Arc<dyn LedClassifier> = Arc::new(Trained::new(model, &sc.camera));
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let mut with_model = Locator::with_classifier(map.clone(), &sc.camera, cfg, trained).unwrap();
    let mut proximity = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let (mut lamps, mut by_model, mut by_proximity, mut wrong) = (0usize, 0usize, 0usize, 0usize);
    for spec in sc.frames.iter().step_by(6) {
        let (img, truth) = renderer.render(spec).unwrap();
        let frame = Frame::Gray8(img.to_gray8_saturating());
        let count = |obs: &vlp_pipeline::Observed, wrong: &mut usize| {
            let mut n = 0usize;
            for led in &obs.leds {
                let (nearest, d) = vlp_core::nearest_led(&truth, led.centre_px.x, led.centre_px.y).unwrap();
                if d > nearest.radius_px {
                    continue; // a lamp cut by the border, centre out of view
                }
                if nearest.id == led.id {
                    n += 1;
                } else {
                    *wrong += 1;
                }
            }
            n
        };
        let m = with_model.observe(&frame).unwrap();
        let p = proximity.observe(&frame).unwrap();
        lamps += m.leds.len() + m.unknown.len();
        by_model += count(&m, &mut wrong);
        by_proximity += count(&p, &mut wrong);
    }
    println!("regions {lamps}: model {by_model}, proximity {by_proximity}, wrong {wrong}");
    assert_eq!(wrong, 0);
    // A third of `vlp train`'s default samples, to keep the test short (the
    // README's figures are the default's: every region the detector finds).
    assert!(by_model as f64 >= 0.92 * lamps as f64, "model {by_model} of {lamps}");
    assert!(
        by_model as f64 >= 1.1 * by_proximity as f64,
        "model {by_model}, proximity {by_proximity}"
    );
}

/// A model file names its map and camera: one trained for another map,
/// another camera, or written by another version is refused with the
/// reason; a good one reads back and decides as before.
#[test]
fn model_files_are_checked_against_map_camera_and_version() {
    let sc = vlp_sim::builtin("paper-grid").unwrap().resolve().unwrap();
    let map = sc.spec.map.clone();
    let model = train(&map, &sc.camera, 0.25, 20);
    let json = model.to_json().unwrap();
    let back = TrainedModel::from_json(&json, "m.json", &map, &sc.camera).unwrap();
    assert_eq!(back.trees.len(), model.trees.len());
    assert_eq!(back.map_fingerprint, map.fingerprint());

    let mut lamps = map.lamps().to_vec();
    lamps[0].position[0] += 0.5;
    let moved = LampMap::new(lamps).unwrap();
    let e = TrainedModel::from_json(&json, "m.json", &moved, &sc.camera).unwrap_err();
    assert!(matches!(e, ModelError::Map { .. }), "{e}");
    assert!(
        e.to_string().contains("m.json") && e.to_string().contains("another lamp map"),
        "{e}"
    );

    let mut other = sc.camera.clone();
    other.line_time_s *= 1.1;
    let e = TrainedModel::from_json(&json, "m.json", &map, &other).unwrap_err();
    assert!(matches!(e, ModelError::Camera { field: "line_time", .. }), "{e}");

    let old = json.replacen("\"version\":1", "\"version\":0", 1);
    let e = TrainedModel::from_json(&old, "m.json", &map, &sc.camera).unwrap_err();
    assert!(matches!(e, ModelError::Version { found: 0, .. }), "{e}");
    let e = TrainedModel::from_json("{\"format\":\"x\",\"version\":1}", "m.json", &map, &sc.camera).unwrap_err();
    assert!(matches!(e, ModelError::Format { .. }), "{e}");
    let e = TrainedModel::from_json("{not json", "m.json", &map, &sc.camera).unwrap_err();
    assert!(matches!(e, ModelError::Parse { .. }), "{e}");
}

/// Same seed, same samples and the same model, on any number of threads.
#[test]
fn sampling_and_fitting_are_deterministic() {
    let sc = vlp_sim::builtin("paper-grid").unwrap().resolve().unwrap();
    let map = sc.spec.map.clone();
    let mut cfg = SampleConfig::at_height(0.25);
    cfg.samples_per_lamp = 6;
    let (a, _) = simulate_samples(&map, &sc.camera, &cfg).unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let (b, _) = pool.install(|| simulate_samples(&map, &sc.camera, &cfg)).unwrap();
    assert_eq!(a, b);
    let fit = FitConfig {
        trees: 4,
        settings: ModelSettings::default(),
        ..FitConfig::default()
    };
    let ma = TrainedModel::fit(&map, &sc.camera, &a, &fit, vec![]).unwrap();
    let mb = pool
        .install(|| TrainedModel::fit(&map, &sc.camera, &b, &fit, vec![]))
        .unwrap();
    assert!(ma.trees == mb.trees);
    assert_eq!(ma.training.held_out_identified, mb.training.held_out_identified);
}

/// Real stripes: the Lumia 1020 photo of Luxapose's rig, read in place from
/// the shared data folder (skipped where it is absent; never copied). A
/// model trained for the rig's map and camera (examples/luxapose-test-rig)
/// names each of the five lamps as the stripe periods say (the data's
/// README: 2.1, 2.6, 3.1, 3.6 and 4.0 kHz by FFT), and the pose they give
/// is consistent.
#[test]
fn luxapose_photo_lamps_are_identified() {
    let path = root().join("../shared/data/lab11-luxapose-samples/x_0_y_1.27.jpg");
    if !path.exists() {
        println!("skipped: {} not found", path.display());
        return;
    }
    let map = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera.yaml")).unwrap();
    let mut cfg = SampleConfig::at_height(0.1);
    cfg.camera_height_m = [0.0, 0.2];
    cfg.frequency_tolerance = 0.1;
    cfg.duty_tolerance = 0.15;
    let (samples, _) = simulate_samples(&map, &camera, &cfg).unwrap();
    let fit = FitConfig {
        settings: ModelSettings {
            frequency_tolerance: 0.1,
            duty_tolerance: 0.15,
            ..ModelSettings::default()
        },
        ..FitConfig::default()
    };
    let model = TrainedModel::fit(&map, &camera, &samples, &fit, vec![]).unwrap();
    let trained: Arc<dyn LedClassifier> = Arc::new(Trained::new(model, &camera));
    let mut loc = Locator::with_classifier(map.clone(), &camera, LocatorConfig::new(&camera, &map), trained).unwrap();
    let frame = vlp_io::read_frame(&path).unwrap();
    let obs = loc.observe(&frame).unwrap();
    // Each lamp by where it is in the photo, its ID from its stripe period.
    let expected = [
        (4745.0, 1344.0, 1),
        (4734.0, 2982.0, 2),
        (3048.0, 2968.0, 3),
        (3056.0, 1342.0, 4),
        (3895.0, 2166.0, 5),
    ];
    let mut named = 0;
    for (u, v, id) in expected {
        let led = obs
            .leds
            .iter()
            .find(|l| (l.centre_px.x - u).hypot(l.centre_px.y - v) < 5.0);
        match led {
            Some(l) => {
                assert_eq!(l.id, id, "the lamp at ({u}, {v})");
                named += 1;
            }
            None => println!("the lamp at ({u}, {v}) was not named: {:?}", obs.unknown),
        }
    }
    assert_eq!(named, 5, "unknown: {:?}", obs.unknown);
    let located = loc.locate(&frame).unwrap();
    assert!(located.pose.reprojection_rms_px < 10.0, "{:?}", located.pose);
}
