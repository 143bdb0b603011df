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
    let map = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera.yaml")).unwrap();
    let named = names_no_lamp_wrong(&mut rig(), &map, &camera, &path, Layout::Checked);
    println!("small_blob.jpg: named {named:?}");
}

/// The rig's two photos stored portrait (4352 x 7712, the stripes down the
/// stored image): read as their camera file says they are stored, every
/// lamp they show is named right or left unknown.
#[test]
fn the_rig_s_portrait_photos_name_no_lamp_wrong() {
    let map = LampMap::load(root().join("examples/luxapose-test-rig/map.toml")).unwrap();
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera-portrait.yaml")).unwrap();
    let mut loc = Locator::new(map.clone(), &camera, LocatorConfig::new(&camera, &map)).unwrap();
    let mut named = 0;
    for name in ["2014-02-27--18-15-03-62.jpg", "2014-02-27--18-16-34-97.jpg"] {
        let Some(path) = photo(name) else { return };
        let ids = names_no_lamp_wrong(&mut loc, &map, &camera, &path, Layout::Checked);
        println!("{name}: named {ids:?}");
        named += ids.len();
    }
    // Read as stored, their stripes run along the columns: nothing is named.
    assert!(named >= 6, "{named} lamps named in the two photos");
}

/// The chandelier's five photos (an atrium, the lamps about 11 m up,
/// stored portrait): every lamp named right or left unknown. Some are
/// taken from the side (the source's notes: 11 m away, 2 m below), so the
/// map's plan does not fit the image by a similarity; each name is checked
/// against an independent count of its stripes alone.
#[test]
fn the_chandelier_s_photos_name_no_lamp_wrong() {
    let map = LampMap::load(root().join("examples/luxapose-chandelier/map.toml")).unwrap();
    let camera = CameraInfo::load(root().join("examples/luxapose-chandelier/camera.yaml")).unwrap();
    let mut loc = Locator::new(map.clone(), &camera, LocatorConfig::new(&camera, &map)).unwrap();
    let mut named = 0;
    for name in [
        "2013-05-11--01-25-07-75.jpg",
        "2013-05-11--01-25-40-95.jpg",
        "2013-05-11--02-08-21-25.jpg",
        "2013-05-11--02-09-59-62.jpg",
        "2013-05-11--02-23-04-38.jpg",
    ] {
        let Some(path) = photo(&format!("chandelier0/{name}")) else {
            return;
        };
        let ids = names_no_lamp_wrong(&mut loc, &map, &camera, &path, Layout::Unknown);
        println!("{name}: named {ids:?}");
        named += ids.len();
    }
    assert!(named >= 15, "{named} lamps named in the five photos");
}

/// Whether a photo looks straight up at the lamps, so that the map's plan
/// fits it by a similarity.
#[derive(Clone, Copy, PartialEq)]
enum Layout {
    Checked,
    Unknown,
}

/// The ids a photo's lamps are named (read as `camera` says they are
/// stored), after checking that none is named twice, that each lamp's
/// stripes counted on their own are nearest its named lamp's tone, and
/// (`Layout::Checked`, three or more named) that each fits the map's plan
/// with the others.
fn names_no_lamp_wrong(loc: &mut Locator, map: &LampMap, camera: &CameraInfo, path: &Path, layout: Layout) -> Vec<u16> {
    let frame = vlp_io::read_frame_with(path, &vlp_io::ReadLimits::for_camera_info(camera)).unwrap();
    let obs = loc.observe(&frame).unwrap();
    let mut ids: Vec<u16> = obs.leds.iter().map(|l| l.id).collect();
    ids.sort_unstable();
    ids.dedup();
    assert_eq!(ids.len(), obs.leds.len(), "{}: {:?}", path.display(), obs.leds);
    for l in &obs.leds {
        let Some(period) = stripe_period_by_edge_count(&frame, l.centre_px.x, l.centre_px.y, l.radius_px) else {
            continue;
        };
        let hz = 1.0 / (period * camera.line_time_s);
        let nearest = map
            .lamps()
            .iter()
            .filter_map(|m| m.tone_params().map(|(f, _)| (m.id, (hz / f).ln().abs())))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id);
        assert_eq!(
            nearest,
            Some(l.id),
            "{}: lamp {} counts {hz:.0} Hz",
            path.display(),
            l.id
        );
    }
    if layout == Layout::Checked && obs.leds.len() >= 3 {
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
            // The lamps lie 250 to 1700 px apart: a misnamed one misses by
            // hundreds.
            assert!(
                miss < 60.0,
                "{}: a lamp {miss:.0} px off the map's layout: {:?}",
                path.display(),
                obs.leds
            );
        }
    }
    ids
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
    // One photo: one reading a lamp.
    let mut survey = vlp_pipeline::measure::ToneSurvey::new(vlp_pipeline::measure::MeasureConfig {
        min_readings: 1,
        ..Default::default()
    });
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

/// An independent reading of a lamp's stripe period, rows: a plain count
/// of stripe edges. The rows' mean over the lamp's middle columns crosses
/// a tenth of its brightest row upwards at each stripe's rising edge and
/// downwards at its falling edge (interpolated between rows). The gaps
/// between stripes are near black and the edges steep (the exposure is
/// three rows), so a low level finds them where the lamp's brightness,
/// falling off inside each stripe, does not move them. Only edges in the
/// inner four fifths of the lamp's height count: nearer its rim the lamp's
/// outline, not a stripe, ends the light. The period is the span from the
/// first rising edge to the last over the stripe pairs between them, and
/// the same for falling edges, pooled. Nothing here comes from the stripe
/// fit the locator uses (only the lamp's centre and radius do).
fn stripe_period_by_edge_count(frame: &vlp_core::Frame, u: f64, v: f64, radius: f64) -> Option<f64> {
    let vlp_core::Frame::Gray8(image) = frame else {
        return None;
    };
    let half_width = (radius / 3.0).max(2.0);
    let (u0, u1) = ((u - half_width).max(0.0) as u32, (u + half_width) as u32);
    let (v0, v1) = (
        (v - radius).max(0.0) as u32,
        ((v + radius) as u32).min(image.height() - 1),
    );
    let profile: Vec<f64> = (v0..=v1)
        .map(|r| {
            let row = image.row(r).unwrap();
            let cols = &row[u0 as usize..=(u1 as usize).min(row.len() - 1)];
            cols.iter().map(|&p| f64::from(p)).sum::<f64>() / cols.len() as f64
        })
        .collect();
    let level = 0.1 * profile.iter().fold(0f64, |m, &p| m.max(p));
    let (mut rising, mut falling) = (Vec::new(), Vec::new());
    for (i, pair) in profile.windows(2).enumerate() {
        let (a, b) = (pair[0] - level, pair[1] - level);
        if (a < 0.0) == (b < 0.0) {
            continue;
        }
        let row = f64::from(v0) + i as f64 + a / (a - b);
        if (row - v).abs() < 0.8 * radius {
            if a < 0.0 { rising.push(row) } else { falling.push(row) }
        }
    }
    let span = |e: &[f64]| {
        if e.len() >= 2 {
            (e[e.len() - 1] - e[0], (e.len() - 1) as f64)
        } else {
            (0.0, 0.0)
        }
    };
    let (a, b) = (span(&rising), span(&falling));
    (a.1 + b.1 > 0.0).then(|| (a.0 + b.0) / (a.1 + b.1))
}

/// Each named lamp's tone agrees with the edge count within 2 %.
#[test]
fn the_rig_s_tones_agree_with_a_count_of_stripe_edges() {
    let Some(path) = photo("x_0_y_1.27.jpg") else { return };
    let camera = CameraInfo::load(root().join("examples/luxapose-test-rig/camera.yaml")).unwrap();
    let line_time_s = camera.line_time_s;
    let mut loc = rig();
    let frame = vlp_io::read_frame(&path).unwrap();
    let obs = loc.observe(&frame).unwrap();
    assert_eq!(obs.leds.len(), 5, "unknown: {:?}", obs.unknown);
    for l in &obs.leds {
        let period = stripe_period_by_edge_count(&frame, l.centre_px.x, l.centre_px.y, l.radius_px)
            .unwrap_or_else(|| panic!("lamp {}: too few stripe edges to count", l.id));
        let counted_hz = 1.0 / (period * line_time_s);
        let off = l.tone.frequency_hz / counted_hz - 1.0;
        println!(
            "lamp {}: fit {:.0} Hz, edge count {:.0} Hz ({:+.2} %)",
            l.id,
            l.tone.frequency_hz,
            counted_hz,
            100.0 * off
        );
        assert!(off.abs() < 0.02, "lamp {}: {off:+.4}", l.id);
    }
}
