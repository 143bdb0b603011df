//! The renderer proven against geometry and the physical model, not against
//! itself: centroids against projections, stripe periods against
//! `1 / (frequency * line_time)`, bright fractions against duty cycles.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use nalgebra::{Rotation3, Vector2, Vector3};
use vlp_core::Gray16;
use vlp_geom::{CameraModel, CameraPose, mount_from_rotation_vector};
use vlp_sim::{FrameSpec, Renderer, RendererConfig, SensorConfig, SimLamp, Waveform};

const LINE_TIME: f64 = 1.85e-5;

fn camera(distortion: [f64; 5]) -> CameraModel {
    CameraModel {
        fx: 1100.0,
        fy: 1100.0,
        skew: 0.0,
        cx: 1031.0,
        cy: 760.0,
        distortion,
        width: 2048,
        height: 1536,
    }
}

const LENS: [f64; 5] = [-0.08, 0.012, 2e-4, -1e-4, 0.0];

fn renderer(
    cam: CameraModel,
    lamps: Vec<SimLamp>,
    sensor: SensorConfig,
    exposure: f64,
    mount: Rotation3<f64>,
) -> Renderer {
    Renderer::new(RendererConfig {
        camera: cam,
        line_time_s: LINE_TIME,
        exposure_time_s: exposure,
        mount,
        lamps,
        sensor,
        seed: 7,
    })
    .unwrap()
}

/// A renderer with a perfect sensor, a 20 us exposure and a level mount.
fn ideal(cam: CameraModel, lamps: Vec<SimLamp>) -> Renderer {
    renderer(cam, lamps, SensorConfig::ideal(), 2e-5, Rotation3::identity())
}

fn frame(index: u32, position: Vector3<f64>, yaw: f64, waveforms: Vec<Waveform>) -> FrameSpec {
    FrameSpec {
        index,
        t: 1.0,
        position,
        yaw,
        velocity: Vector3::zeros(),
        yaw_rate: 0.0,
        roll_pitch: [0.0; 2],
        waveforms,
        brightness: Vec::new(),
    }
}

/// Intensity centroid of the pixels within `r` of `(u, v)`.
fn centroid(img: &Gray16, u: f64, v: f64, r: f64) -> Vector2<f64> {
    let (mut s, mut su, mut sv) = (0.0, 0.0, 0.0);
    let (u0, u1) = (
        (u - r).floor().max(0.0) as u32,
        ((u + r).ceil() as u32).min(img.width() - 1),
    );
    let (v0, v1) = (
        (v - r).floor().max(0.0) as u32,
        ((v + r).ceil() as u32).min(img.height() - 1),
    );
    for y in v0..=v1 {
        for x in u0..=u1 {
            let w = f64::from(img.get(x, y).unwrap());
            s += w;
            su += w * f64::from(x);
            sv += w * f64::from(y);
        }
    }
    Vector2::new(su / s, sv / s)
}

/// Centroid of the exact image region of a lamp: the polygon of 20000
/// projected boundary points (Green's theorem), independent of the renderer.
fn region_centroid(cam: &CameraModel, pose: &CameraPose, lamp: &SimLamp) -> Vector2<f64> {
    let n = 20000;
    let pts: Vec<Vector2<f64>> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / f64::from(n);
            let p = lamp.position + Vector3::new(lamp.radius * a.cos(), lamp.radius * a.sin(), 0.0);
            cam.project(&pose.world_to_camera(&p)).unwrap()
        })
        .collect();
    let (mut area, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for i in 0..pts.len() {
        let (p, q) = (pts[i], pts[(i + 1) % pts.len()]);
        let cross = p.x * q.y - q.x * p.y;
        area += cross;
        cx += (p.x + q.x) * cross;
        cy += (p.y + q.y) * cross;
    }
    Vector2::new(cx / (3.0 * area), cy / (3.0 * area))
}

fn lamp(id: u16, x: f64, y: f64, z: f64, diameter: f64) -> SimLamp {
    SimLamp::disk(id, Vector3::new(x, y, z), diameter / 2.0)
}

fn steady_lamps() -> Vec<SimLamp> {
    [
        (0.0, 0.0),
        (0.7, 0.3),
        (-0.9, 0.6),
        (1.3, -0.8),
        (-1.2, -1.0),
        (0.2, 1.05),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(x, y))| lamp(i as u16, x, y, 2.85, 0.15))
    .collect()
}

/// Renders always-on lamps (duty 1, noise off) for a level and a tilted
/// mount at two headings; calls `check(centroid, projected centre, exact
/// region centroid)` for each lamp.
fn for_each_steady_lamp(lens: [f64; 5], mut check: impl FnMut(u16, Vector2<f64>, Vector2<f64>, Vector2<f64>)) {
    let lamps = steady_lamps();
    let n = lamps.len();
    for mount in [Rotation3::identity(), mount_from_rotation_vector([0.005, -0.004, 0.01])] {
        for yaw in [0.0, 0.9] {
            let mut r = renderer(camera(lens), lamps.clone(), SensorConfig::ideal(), 2e-5, mount);
            let f = frame(0, Vector3::new(0.0, 0.0, 0.25), yaw, vec![Waveform::Steady; n]);
            let (img, truth) = r.render(&f).unwrap();
            assert_eq!(truth.len(), n, "every lamp in view");
            for t in &truth {
                assert!(t.complete);
                let pose = CameraPose {
                    position: f.position,
                    yaw,
                    mount,
                };
                let lamp = &lamps[usize::from(t.id)];
                // The truth is the projection of the lamp's centre.
                let px = camera(lens).project(&pose.world_to_camera(&lamp.position)).unwrap();
                assert!((px - Vector2::new(t.u, t.v)).norm() < 1e-9);
                let c = centroid(&img, t.u, t.v, t.radius_px + 3.0);
                check(t.id, c, px, region_centroid(&camera(lens), &pose, lamp));
            }
        }
    }
}

#[test]
fn steady_lamp_centroid_is_its_projected_centre() {
    // A distortion-free lens maps the lamp's (parallel, or nearly so) disk
    // to a disk centred on the projected centre.
    let mut worst: f64 = 0.0;
    for_each_steady_lamp([0.0; 5], |id, c, px, _| {
        let err = (c - px).norm();
        worst = worst.max(err);
        assert!(err < 0.05, "lamp {id} at {px}: centroid off by {err:.4} px");
    });
    println!("no distortion: worst centroid - projected centre {worst:.4} px");
}

#[test]
fn steady_lamp_centroid_is_the_centroid_of_its_exact_image() {
    // With distortion the image of a disk is not centred on the image of
    // the disk's centre (a second-order effect of the lens, about
    // 3 k1 (r / Z)^2 x_n pixels): compare with the exact region instead,
    // computed from 20000 projected outline points.
    let (mut worst, mut worst_geometry): (f64, f64) = (0.0, 0.0);
    for_each_steady_lamp(LENS, |id, c, px, region| {
        let err = (c - region).norm();
        worst = worst.max(err);
        worst_geometry = worst_geometry.max((region - px).norm());
        assert!(
            err < 0.01,
            "lamp {id} at {px}: centroid off the exact region's by {err:.4} px"
        );
    });
    println!(
        "distorting lens: worst centroid - region centroid {worst:.4} px; region centroid - projected centre up to {worst_geometry:.3} px"
    );
}

/// Row profile of a lamp: mean over a few central columns, per row.
fn row_profile(img: &Gray16, u: f64, rows: std::ops::Range<u32>) -> Vec<f64> {
    let u = u.round() as u32;
    rows.map(|y| (u - 3..=u + 3).map(|x| f64::from(img.get(x, y).unwrap())).sum::<f64>() / 7.0)
        .collect()
}

/// Sub-row positions where the profile crosses `level` upward / downward.
fn crossings(p: &[f64], level: f64) -> (Vec<f64>, Vec<f64>) {
    let (mut up, mut down) = (Vec::new(), Vec::new());
    for i in 1..p.len() {
        let (a, b) = (p[i - 1] - level, p[i] - level);
        if (a < 0.0) != (b < 0.0) {
            let x = (i - 1) as f64 + a / (a - b);
            if b > a { up.push(x) } else { down.push(x) }
        }
    }
    (up, down)
}

fn big_lamp_frame(frequency: f64, duty: f64, exposure: f64) -> (Gray16, f64, f64, f64) {
    // A 1 m lamp 2.6 m above the camera: a disk ~420 px across.
    let lamps = vec![lamp(1, 0.0, 0.0, 2.85, 1.0)];
    let mut r = renderer(
        camera([0.0; 5]),
        lamps,
        SensorConfig::ideal(),
        exposure,
        Rotation3::identity(),
    );
    let w = Waveform::Tone {
        frequency_hz: frequency,
        duty,
        phase_s: 1.234e-4,
        off_level: 0.0,
    };
    let (img, truth) = r.render(&frame(0, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![w])).unwrap();
    let t = &truth[0];
    let on = SensorConfig::ideal().lamp_level * 255.0;
    (img, t.u, t.v, t.radius_px.min(on))
}

#[test]
fn stripe_period_is_one_over_frequency_times_line_time() {
    for f in [800.0, 2000.0, 4500.0, 9000.0, 13000.0] {
        let (img, u, v, radius) = big_lamp_frame(f, 0.5, 2e-5);
        let rows = (v - radius * 0.9) as u32..(v + radius * 0.9) as u32;
        let p = row_profile(&img, u, rows);
        let max = p.iter().copied().fold(0.0, f64::max);
        let (up, _) = crossings(&p, max / 2.0);
        assert!(up.len() >= 3, "{f} Hz: {} edges", up.len());
        // Least-squares slope of edge position against edge number.
        let n = up.len() as f64;
        let mx = (n - 1.0) / 2.0;
        let my = up.iter().sum::<f64>() / n;
        let sxy: f64 = up.iter().enumerate().map(|(i, y)| (i as f64 - mx) * (y - my)).sum();
        let sxx: f64 = (0..up.len()).map(|i| (i as f64 - mx).powi(2)).sum();
        let period = sxy / sxx;
        let expected = 1.0 / (f * LINE_TIME);
        let rel = (period - expected).abs() / expected;
        println!(
            "{f} Hz: period {period:.4} rows, expected {expected:.4} ({:.3} %)",
            rel * 100.0
        );
        assert!(rel < 0.01, "{f} Hz: period {period} rows, expected {expected}");
    }
}

#[test]
fn bright_fraction_is_the_duty_cycle_for_short_exposures() {
    // 1000 Hz: a 1 ms period, 50 times the 20 us exposure.
    for duty in [0.15, 0.3, 0.5, 0.7, 0.85] {
        let (img, u, v, radius) = big_lamp_frame(1000.0, duty, 2e-5);
        let rows = (v - radius * 0.9) as u32..(v + radius * 0.9) as u32;
        let p = row_profile(&img, u, rows);
        let max = p.iter().copied().fold(0.0, f64::max);
        let (up, down) = crossings(&p, max / 2.0);
        // Whole periods from the first rising edge to the last one.
        let (first, last) = (up[0], *up.last().unwrap());
        assert!(up.len() >= 3);
        let bright: f64 = up[..up.len() - 1]
            .iter()
            .map(|&a| down.iter().copied().find(|&d| d > a).unwrap() - a)
            .sum();
        let fraction = bright / (last - first);
        println!("duty {duty}: bright fraction {fraction:.4}");
        assert!(
            (fraction - duty).abs() < 0.02 * duty,
            "duty {duty}: bright fraction {fraction}"
        );
    }
}

#[test]
fn yaw_convention_of_the_contract() {
    let centre_u = (2048.0 - 1.0) / 2.0;
    let centre_v = (1536.0 - 1.0) / 2.0;
    let mut cam = camera(LENS);
    cam.cx = centre_u;
    cam.cy = centre_v;
    let render_one = |x: f64, y: f64, yaw: f64| {
        let mut r = renderer(
            cam,
            vec![lamp(1, x, y, 2.85, 0.15)],
            SensorConfig::ideal(),
            2e-5,
            Rotation3::identity(),
        );
        let (img, truth) = r
            .render(&frame(0, Vector3::new(0.0, 0.0, 0.25), yaw, vec![Waveform::Steady]))
            .unwrap();
        centroid(&img, truth[0].u, truth[0].v, truth[0].radius_px + 3.0)
    };
    // A lamp at world +x of a camera with yaw 0 lands at larger u.
    let c = render_one(0.8, 0.0, 0.0);
    assert!(c.x > centre_u + 100.0 && (c.y - centre_v).abs() < 1.0, "{c}");
    // World +y is image +v (down the image) for a level camera looking up.
    let c = render_one(0.0, 0.8, 0.0);
    assert!(c.y > centre_v + 100.0 && (c.x - centre_u).abs() < 1.0, "{c}");
    // Turned by +90 degrees, the camera's x axis points along world +y.
    let c = render_one(0.0, 0.8, std::f64::consts::FRAC_PI_2);
    assert!(c.x > centre_u + 100.0 && (c.y - centre_v).abs() < 1.0, "{c}");
}

#[test]
fn principal_point_offset_and_tilt_move_the_image() {
    let f = frame(0, Vector3::new(0.0, 0.0, 0.25), 0.4, vec![Waveform::Steady]);
    let truth_with = |cam: CameraModel, mount: Rotation3<f64>| {
        let lamps = vec![lamp(1, 0.3, 0.2, 2.85, 0.15)];
        renderer(cam, lamps, SensorConfig::ideal(), 2e-5, mount)
            .render(&f)
            .unwrap()
            .1
    };
    let base = truth_with(camera(LENS), Rotation3::identity());
    let mut shifted = camera(LENS);
    shifted.cx += 17.0;
    shifted.cy -= 11.0;
    let moved = truth_with(shifted, Rotation3::identity());
    assert!((moved[0].u - base[0].u - 17.0).abs() < 1e-9 && (moved[0].v - base[0].v + 11.0).abs() < 1e-9);
    // A tilt of 5 mrad about the camera's y axis moves the image by about f * 5e-3 px.
    let tilted = truth_with(camera(LENS), mount_from_rotation_vector([0.0, 0.005, 0.0]));
    let du = (tilted[0].u - base[0].u).abs();
    assert!((4.0..7.0).contains(&du), "tilt moved the lamp by {du} px");
}

#[test]
fn a_moving_camera_sees_each_row_from_where_it_was() {
    // 2 m/s along x: over the ~60 rows of a lamp the camera moves ~2 mm.
    let lamps = vec![lamp(1, 0.0, 0.0, 2.85, 0.15)];
    let mut r = ideal(camera([0.0; 5]), lamps);
    let mut f = frame(0, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![Waveform::Steady]);
    let still = r.render(&f).unwrap();
    f.velocity = Vector3::new(2.0, 0.0, 0.0);
    // Move the lamp to the top of the frame where rows are early.
    f.position = Vector3::new(0.0, 0.8, 0.25);
    let (img, truth) = r.render(&f).unwrap();
    let t = &truth[0];
    let c = centroid(&img, t.u, t.v, t.radius_px + 3.0);
    assert!(
        (c - Vector2::new(t.u, t.v)).norm() < 0.1,
        "centroid {c} vs truth ({}, {})",
        t.u,
        t.v
    );
    // At rows ~430 before the middle, the camera is 2 m/s * 8 ms = 16 mm
    // behind, so the lamp appears ~6.8 px further along +u than a still camera
    // at the frame's pose would see it.
    let pose = CameraPose::level(f.position, 0.0);
    let static_px = camera([0.0; 5])
        .project(&pose.world_to_camera(&Vector3::new(0.0, 0.0, 2.85)))
        .unwrap();
    let expected = 2.0 * (t.v - 767.5) * LINE_TIME * 1100.0 / 2.6;
    assert!(
        (static_px.x - t.u - expected).abs() < 0.05,
        "shift {} vs {expected}",
        static_px.x - t.u
    );
    assert!(still.1[0].u > 0.0);
}

#[test]
fn fixed_seeds_give_identical_frames_in_any_order() {
    let lamps = vec![lamp(1, 0.3, 0.2, 2.85, 0.15), lamp(2, -0.5, 0.1, 2.85, 0.15)];
    let wave = |f: f64| Waveform::Tone {
        frequency_hz: f,
        duty: 0.4,
        phase_s: 1e-4,
        off_level: 0.0,
    };
    let frames: Vec<FrameSpec> = (0..3)
        .map(|i| {
            frame(
                i,
                Vector3::new(0.0, 0.0, 0.25),
                0.1 * f64::from(i),
                vec![wave(2000.0), wave(3000.0)],
            )
        })
        .collect();
    let sensor = SensorConfig {
        speck_rate: 200.0,
        streak_rate: 10.0,
        ..SensorConfig::realistic()
    };
    let mut a = renderer(camera(LENS), lamps.clone(), sensor.clone(), 2e-5, Rotation3::identity());
    let forward: Vec<Gray16> = frames.iter().map(|f| a.render(f).unwrap().0).collect();
    let mut b = renderer(camera(LENS), lamps, sensor, 2e-5, Rotation3::identity()).clone_for_worker();
    let backward: Vec<Gray16> = frames.iter().rev().map(|f| b.render(f).unwrap().0).collect();
    for (x, y) in forward.iter().zip(backward.iter().rev()) {
        assert!(x == y, "same frame, same seed, different pixels");
    }
    assert!(forward[0] != forward[1], "different frames share their noise");
}

#[test]
fn radiation_hits_arrive_at_their_rate() {
    // A dark frame (no lamps in view): count the isolated bright spots.
    let lamps = vec![lamp(1, 50.0, 0.0, 2.85, 0.15)];
    let sensor = SensorConfig {
        speck_rate: 300.0,
        streak_rate: 0.0,
        speck_amplitude: 1.0,
        ..SensorConfig::ideal()
    };
    let mut r = renderer(camera(LENS), lamps, sensor, 2e-5, Rotation3::identity());
    let mut total = 0usize;
    let frames = 10;
    for i in 0..frames {
        let (img, truth) = r
            .render(&frame(i, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![Waveform::Steady]))
            .unwrap();
        assert!(truth.is_empty());
        // Local maxima above 5 DN (speck cores; neighbours share less).
        let (w, h) = (img.width(), img.height());
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let c = img.get(x, y).unwrap();
                if c >= 5
                    && [(x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)]
                        .iter()
                        .all(|&(a, b)| img.get(a, b).unwrap() < c)
                {
                    total += 1;
                }
            }
        }
    }
    let mean = total as f64 / f64::from(frames);
    // Poisson(300) averaged over 10 frames: sd ~5.5; some specks fall on
    // the border, merge or stay under 5 DN.
    assert!((250.0..330.0).contains(&mean), "{mean} specks per frame");
}

#[test]
fn hot_pixels_are_fixed_and_saturation_clips() {
    let lamps = vec![lamp(1, 0.0, 0.0, 2.85, 0.15)];
    let sensor = SensorConfig {
        hot_pixel_fraction: 1e-4,
        lamp_level: 3.0,
        ..SensorConfig::ideal()
    };
    let mut r = renderer(camera(LENS), lamps, sensor, 2e-5, Rotation3::identity());
    assert_eq!(r.hot_pixel_count(), (1e-4 * 2048.0 * 1536.0_f64).round() as usize);
    let a = r
        .render(&frame(0, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![Waveform::Steady]))
        .unwrap()
        .0;
    let b = r
        .render(&frame(1, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![Waveform::Steady]))
        .unwrap()
        .0;
    assert!(a == b, "no noise: hot pixels are the same in every frame");
    assert_eq!(*a.as_slice().iter().max().unwrap(), 255);
    let lit = a.as_slice().iter().filter(|&&v| v == 255).count();
    assert!(lit > 2000, "a saturated lamp has a clipped core ({lit} px)");
}

#[test]
fn lamps_beyond_the_lens_field_are_not_folded_into_view() {
    // r_d = r (1 - 0.3 r^2) peaks at r^2 = 1/0.9: a lamp at r = 1.5 (56
    // degrees off axis) would "project" to r_d = 0.49, well inside the
    // image, though no real lens shows it there.
    let cam = camera([-0.3, 0.0, 0.0, 0.0, 0.0]);
    let ghost = lamp(1, 1.5 * 2.6, 0.0, 2.85, 0.15);
    let inside = lamp(2, 0.5, 0.0, 2.85, 0.15);
    let mut r = renderer(
        cam,
        vec![ghost, inside],
        SensorConfig::ideal(),
        2e-5,
        Rotation3::identity(),
    );
    let (img, truth) = r
        .render(&frame(0, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![Waveform::Steady; 2]))
        .unwrap();
    assert_eq!(truth.iter().map(|t| t.id).collect::<Vec<_>>(), vec![2]);
    // Nothing lit where the ghost would be (r_d = 0.4875 -> u = cx + 536).
    let ghost_u = (cam.cx + 0.4875 * 1100.0) as u32;
    let lit = (ghost_u - 40..ghost_u + 40)
        .flat_map(|u| (720..800).map(move |v| (u, v)))
        .filter(|&(u, v)| img.get(u, v).unwrap() > 0)
        .count();
    assert_eq!(lit, 0);
}

#[test]
fn row_timing_follows_the_contract() {
    // Row r integrates [t0 + r lt, t0 + r lt + et]; the frame's timestamp t
    // is the exposure midpoint of the middle row. A lamp switching on at
    // T = t + 37.3 lt is half on in the row whose window is centred on T:
    // row (H - 1) / 2 + 37.3.
    let f_hz = 1000.0;
    let t = 1.0;
    let on_at = t + 37.3 * LINE_TIME;
    let lamps = vec![lamp(1, 0.0, 0.0, 2.85, 1.0)];
    let mut r = ideal(camera([0.0; 5]), lamps);
    let w = Waveform::Tone {
        frequency_hz: f_hz,
        duty: 0.5,
        phase_s: on_at,
        off_level: 0.0,
    };
    let (img, truth) = r.render(&frame(0, Vector3::new(0.0, 0.0, 0.25), 0.0, vec![w])).unwrap();
    // Row 804's window [35.96, 37.04] lt (relative to t) ends before T:
    // dark. Row 805's [36.96, 38.04] lt is on for (38.04 - 37.3) / 1.081 =
    // 0.685 of it. Row 806 is on throughout.
    let col = truth[0].u.round() as u32;
    let level = SensorConfig::ideal().lamp_level * 255.0;
    let expected = [(804, 0.0), (805, 0.685), (806, 1.0)];
    for (row, fraction) in expected {
        let got = f64::from(img.get(col, row).unwrap());
        assert!(
            (got - (level * fraction).round()).abs() <= 1.0,
            "row {row}: {got}, expected {}",
            level * fraction
        );
    }
}

/// A lamp's housing is opaque: a lower lamp straight in front of a higher
/// one hides it (the overlap shows the lower lamp's light alone, not the
/// sum), and the hidden lamp is not reported as seen whole. Without the
/// lower lamp the higher one is whole.
#[test]
fn a_lower_lamp_hides_a_higher_one() {
    let cam = camera([0.0; 5]);
    let low = lamp(1, 0.0, 0.0, 1.5, 0.3);
    // Higher, a little to the side: half of it behind the lower lamp.
    let high = lamp(2, 0.2, 0.0, 3.0, 0.3);
    let pos = Vector3::new(0.0, 0.0, 0.0);
    let steady = vec![Waveform::Steady, Waveform::Steady];
    let (img, truth) = ideal(cam, vec![low.clone(), high.clone()])
        .render(&frame(0, pos, 0.0, steady))
        .unwrap();
    let (alone, _) = ideal(cam, vec![low.clone()])
        .render(&frame(0, pos, 0.0, vec![Waveform::Steady]))
        .unwrap();
    let t_high = truth.iter().find(|t| t.id == 2).unwrap();
    let t_low = truth.iter().find(|t| t.id == 1).unwrap();
    assert!(t_low.complete && !t_high.complete, "{truth:?}");
    // Where both disks project, the frame is the lower lamp's alone.
    let (u, v) = (t_high.u - 0.3 * t_high.radius_px, t_high.v);
    let i = v.round() as usize * 2048 + u.round() as usize;
    assert_eq!(img.as_slice()[i], alone.as_slice()[i]);
    assert!(img.as_slice()[i] > 0);
    // Alone, the higher lamp is whole.
    let (_, truth) = ideal(cam, vec![high])
        .render(&frame(0, pos, 0.0, vec![Waveform::Steady]))
        .unwrap();
    assert!(truth[0].complete);
}
