//! Real photos of real lamps (Luxapose's test rig, a Lumia 1020's rolling
//! shutter), read in place from the shared data folder and skipped where it
//! is absent (their licence keeps them out of the project). With the rig's
//! nominal map and the widest tolerance whose bands do not overlap, and no
//! trained model, every lamp is named right or left unknown, never wrong.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::path::{Path, PathBuf};

use vlp_core::{CameraInfo, LampMap};
use vlp_pipeline::{Locator, LocatorConfig};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn photo(name: &str) -> Option<PathBuf> {
    let path = root().join("../shared/data/lab11-luxapose-samples").join(name);
    if path.exists() {
        Some(path)
    } else {
        println!("skipped: {} not found", path.display());
        None
    }
}

fn rig() -> Locator {
    let map = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera.yaml")).unwrap();
    Locator::new(map.clone(), &camera, LocatorConfig::new(&camera, &map)).unwrap()
}

/// The ids the stripe periods give (the data's README: an FFT of each
/// blob's rows reads 2.1, 2.6, 3.1, 3.6 and 4.0 kHz), by where each lamp
/// is in the photo.
const X0_Y127: [(f64, f64, u16); 5] = [
    (4745.0, 1344.0, 1),
    (4734.0, 2982.0, 2),
    (3048.0, 2968.0, 3),
    (3056.0, 1342.0, 4),
    (3895.0, 2166.0, 5),
];

#[test]
fn the_rig_s_five_lamps_are_named_by_proximity_and_located() {
    let Some(path) = photo("x_0_y_1.27.jpg") else { return };
    let mut loc = rig();
    let frame = vlp_io::read_frame(&path).unwrap();
    let obs = loc.observe(&frame).unwrap();
    for l in &obs.leds {
        let (_, _, id) = X0_Y127
            .iter()
            .find(|(u, v, _)| (l.centre_px.x - u).hypot(l.centre_px.y - v) < 5.0)
            .unwrap_or_else(|| panic!("a lamp named at {:?} where the photo has none", l.centre_px));
        assert_eq!(l.id, *id, "{l:?}");
        println!(
            "lamp {}: {:.0} Hz +- {:.0}, duty {:.3} +- {:.3}",
            l.id, l.tone.frequency_hz, l.tone.frequency_sigma_hz, l.tone.duty, l.tone.duty_sigma
        );
    }
    assert_eq!(obs.leds.len(), 5, "unknown: {:?}", obs.unknown);
    let located = loc.locate(&frame).unwrap();
    // The rig's layout is nearly square: only the tones say which way the
    // camera faced, and a wrong name would not fit it.
    assert!(located.pose.reprojection_rms_px < 10.0, "{:?}", located.pose);
    assert!(
        (located.pose.yaw - std::f64::consts::FRAC_PI_2).abs() < 3f64.to_radians(),
        "yaw {}",
        located.pose.yaw
    );
}

/// Without positions to compare with: every lamp named in the photo must
/// fit the rig's layout with the others (a similarity from the map's x, y
/// to the image, fitted to the named lamps, puts each within a few pixels
/// of where it was seen), and no lamp is named twice.
#[test]
fn the_rig_s_other_photo_names_no_lamp_wrong() {
    let Some(path) = photo("small_blob.jpg") else { return };
    let mut loc = rig();
    let frame = vlp_io::read_frame(&path).unwrap();
    let obs = loc.observe(&frame).unwrap();
    let map = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let mut ids: Vec<u16> = obs.leds.iter().map(|l| l.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), obs.leds.len(), "{:?}", obs.leds);
    println!("named {ids:?}, unknown {:?}", obs.unknown);
    if obs.leds.len() >= 3 {
        // Least squares of image = s R (map xy) + t, as complex numbers.
        let pairs: Vec<(Point, Point)> = obs
            .leds
            .iter()
            .map(|l| {
                let p = map.get(l.id).unwrap().position;
                ((p[0], p[1]), (l.centre_px.x, l.centre_px.y))
            })
            .collect();
        let n = pairs.len() as f64;
        let mean = |f: &dyn Fn(&(Point, Point)) -> Point| {
            let s = pairs.iter().map(f).fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
            (s.0 / n, s.1 / n)
        };
        let (ma, mb) = (mean(&|p| p.0), mean(&|p| p.1));
        let (mut num, mut den) = ((0.0, 0.0), 0.0);
        for ((ax, ay), (bx, by)) in &pairs {
            let (a, b) = ((ax - ma.0, ay - ma.1), (bx - mb.0, by - mb.1));
            // b * conj(a)
            num = (num.0 + b.0 * a.0 + b.1 * a.1, num.1 + b.1 * a.0 - b.0 * a.1);
            den += a.0 * a.0 + a.1 * a.1;
        }
        let k = (num.0 / den, num.1 / den);
        for ((ax, ay), (bx, by)) in &pairs {
            let a = (ax - ma.0, ay - ma.1);
            let pred = (mb.0 + k.0 * a.0 - k.1 * a.1, mb.1 + k.0 * a.1 + k.1 * a.0);
            let miss = (pred.0 - bx).hypot(pred.1 - by);
            // Lamps 1690 px apart: a misnamed one misses by hundreds.
            assert!(miss < 60.0, "a lamp {miss:.0} px off the rig's layout: {:?}", obs.leds);
        }
    }
}

/// A point of the map (x, y) or the image (u, v).
type Point = (f64, f64);

/// Commissioning on a real photo: the rig's nominal map (its default 1 %
/// band names none of these lamps, whose drivers are 0.5 to 5 % off), the
/// camera under the rig's centre, each lamp identified by the layout; the
/// measured map then names all five.
#[test]
fn the_rig_s_real_tones_are_measured_at_a_known_place() {
    let Some(path) = photo("x_0_y_1.27.jpg") else { return };
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera.yaml")).unwrap();
    let rig = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let nominal = LampMap::new(rig.lamps().to_vec()).unwrap();
    let frame = vlp_io::read_frame(&path).unwrap();
    let mut plain = Locator::new(nominal.clone(), &camera, LocatorConfig::new(&camera, &nominal)).unwrap();
    assert!(plain.observe(&frame).unwrap().leds.len() < 2);
    let mut survey = vlp_pipeline::measure::ToneSurvey::new(Default::default());
    let place = vlp_pipeline::measure::KnownPlace {
        xy: [0.0, 0.0],
        yaw: None,
    };
    let outcome = survey.add_frame(&mut plain, &frame, Some(place)).unwrap();
    println!("{outcome:?}");
    let measured = survey.measured_map(&nominal).unwrap();
    let mut loc = Locator::new(measured.clone(), &camera, LocatorConfig::new(&camera, &measured)).unwrap();
    let obs = loc.observe(&frame).unwrap();
    for l in &obs.leds {
        let (_, _, id) = X0_Y127
            .iter()
            .find(|(u, v, _)| (l.centre_px.x - u).hypot(l.centre_px.y - v) < 5.0)
            .unwrap();
        assert_eq!(l.id, *id);
    }
    assert_eq!(obs.leds.len(), 5, "unknown: {:?}", obs.unknown);
}
