//! Real lamps against geometry: the rendered light of a rectangle, an LED
//! array, a diffuser and a frosted panel, through a distorting lens and out
//! of focus, has the centroid of its exact projection (integrated over the
//! lamp's plane, not cast back from the image as the renderer does); and a
//! driver's fixed tone offset reaches the lamps.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use nalgebra::{Rotation3, Vector2, Vector3};
use vlp_core::{Gray16, LampShape};
use vlp_geom::{CameraModel, CameraPose};
use vlp_sim::{
    FrameSpec, LampInstallation, RadianceProfile, Renderer, RendererConfig, SensorConfig, SimLamp, Waveform, builtin,
};

fn camera() -> CameraModel {
    CameraModel {
        fx: 1100.0,
        fy: 1100.0,
        skew: 0.0,
        cx: 1031.0,
        cy: 760.0,
        distortion: [-0.08, 0.012, 2e-4, -1e-4, 0.0],
        width: 2048,
        height: 1536,
    }
}

fn render(lamp: &SimLamp, pose: &CameraPose, defocus_px: f64) -> Gray16 {
    let mut sensor = SensorConfig::ideal();
    sensor.bit_depth = 16;
    sensor.lamp_level = 0.5;
    sensor.defocus_px = defocus_px;
    let mut r = Renderer::new(RendererConfig {
        camera: camera(),
        line_time_s: 1.85e-5,
        exposure_time_s: 2e-5,
        mount: Rotation3::identity(),
        lamps: vec![lamp.clone()],
        sensor,
        seed: 3,
    })
    .unwrap();
    let frame = FrameSpec {
        index: 0,
        t: 0.0,
        position: pose.position,
        yaw: pose.yaw,
        velocity: Vector3::zeros(),
        yaw_rate: 0.0,
        roll_pitch: [0.0; 2],
        waveforms: vec![Waveform::Steady],
        brightness: Vec::new(),
    };
    r.render(&frame).unwrap().0
}

/// The centroid of the image's light.
fn image_centroid(img: &Gray16) -> Vector2<f64> {
    let (mut s, mut su, mut sv) = (0.0, 0.0, 0.0);
    for y in 0..img.height() {
        for x in 0..img.width() {
            let w = f64::from(img.get(x, y).unwrap());
            s += w;
            su += w * f64::from(x);
            sv += w * f64::from(y);
        }
    }
    Vector2::new(su / s, sv / s)
}

/// The centroid of the lamp's projected light, integrated over its plane:
/// each small cell's radiance times the area of its image, at its image.
fn projected_centroid(lamp: &SimLamp, pose: &CameraPose) -> Vector2<f64> {
    let cam = camera();
    let e = lamp.emitter();
    let reach = 1.3 * lamp.radius.max(0.6) + e.reach();
    let step = 4e-4;
    let n = (reach / step).ceil() as i64;
    let project = |p: Vector2<f64>| {
        cam.project(&pose.world_to_camera(&(lamp.position + Vector3::new(p.x, p.y, 0.0))))
            .unwrap()
    };
    let (mut s, mut c) = (0.0, Vector2::zeros());
    for j in -n..n {
        for i in -n..n {
            let p = Vector2::new((i as f64 + 0.5) * step, (j as f64 + 0.5) * step);
            let w = e.radiance(p);
            if w == 0.0 {
                continue;
            }
            let h = 0.5 * step;
            let q = [
                project(p + Vector2::new(-h, -h)),
                project(p + Vector2::new(h, -h)),
                project(p + Vector2::new(h, h)),
                project(p + Vector2::new(-h, h)),
            ];
            let area = 0.5 * ((q[2] - q[0]).perp(&(q[3] - q[1]))).abs();
            s += w * area;
            c += w * area * project(p);
        }
    }
    c / s
}

fn check(lamp: &SimLamp, defocus_px: f64, tolerance_px: f64) {
    // Off the image centre, where the lens bends the outline.
    let pose = CameraPose::level(Vector3::new(-0.9, 0.55, 0.25), 0.3);
    let img = render(lamp, &pose, defocus_px);
    let got = image_centroid(&img);
    let want = projected_centroid(lamp, &pose);
    println!("{:?} {:?}: {got} against {want}", lamp.shape, lamp.profile);
    assert!(
        (got - want).norm() < tolerance_px,
        "{:?} {:?}: rendered centroid {got}, projected {want}",
        lamp.shape,
        lamp.profile
    );
}

fn lamp(shape: LampShape, radius: f64, profile: RadianceProfile) -> SimLamp {
    SimLamp {
        shape,
        profile,
        ..SimLamp::disk(1, Vector3::new(0.0, 0.0, 2.85), radius)
    }
}

const RECTANGLE: LampShape = LampShape::Rectangle {
    length: 0.6,
    width: 0.15,
    yaw: 0.7,
};

#[test]
fn a_flat_rectangle_has_the_centroid_of_its_projection() {
    check(&lamp(RECTANGLE, 0.17, RadianceProfile::Flat), 0.0, 0.01);
}

#[test]
fn an_led_array_has_the_centroid_of_its_chips_projection() {
    check(&lamp(LampShape::Disk, 0.1, RadianceProfile::LedArray), 0.0, 0.01);
    check(&lamp(RECTANGLE, 0.17, RadianceProfile::LedArray), 0.0, 0.01);
}

#[test]
fn a_diffuser_and_a_panel_glowing_past_their_rims_have_their_projections_centroids() {
    check(&lamp(LampShape::Disk, 0.1, RadianceProfile::Diffuse), 0.0, 0.01);
    check(&lamp(RECTANGLE, 0.17, RadianceProfile::Panel), 0.0, 0.01);
}

#[test]
fn defocus_blurs_a_lamp_without_moving_it() {
    check(&lamp(LampShape::Disk, 0.1, RadianceProfile::Diffuse), 1.5, 0.01);
    // And spreads its light: fewer pixels at the peak, more lit ones.
    let pose = CameraPose::level(Vector3::new(0.0, 0.0, 0.25), 0.0);
    let l = lamp(LampShape::Disk, 0.1, RadianceProfile::LedArray);
    let (sharp, soft) = (render(&l, &pose, 0.0), render(&l, &pose, 1.5));
    let lit = |img: &Gray16| img.as_slice().iter().filter(|&&v| v > 100).count();
    let peak = |img: &Gray16| img.as_slice().iter().copied().max().unwrap_or(0);
    assert!(lit(&soft) > lit(&sharp) && peak(&soft) < peak(&sharp));
}

#[test]
fn drivers_are_off_their_tones_by_their_fixed_offsets() {
    let mut spec = builtin("real-lamps").unwrap();
    let s = spec.resolve().unwrap();
    let t = spec.map.tolerance();
    let mut largest = (0.0f64, 0.0f64);
    for (l, &(f, d)) in spec.map.lamps().iter().zip(&s.true_tones) {
        let (f0, d0) = l.tone_params().unwrap();
        let (ef, ed) = ((f / f0 - 1.0) / t.frequency, (d - d0) / t.duty);
        // Within the scenario's 90 % of the band, and not zero.
        assert!(
            ef.abs() <= 0.9 + 1e-12 && ed.abs() <= 0.9 + 1e-12,
            "lamp {}: {ef} {ed}",
            l.id
        );
        largest = (largest.0.max(ef.abs()), largest.1.max(ed.abs()));
    }
    assert!(largest.0 > 0.5 && largest.1 > 0.5, "{largest:?}");
    // The same lamps every time; a lamp's own offset is taken as given.
    assert_eq!(spec.resolve().unwrap().true_tones, s.true_tones);
    spec.installation.lamps[0] = LampInstallation {
        id: 1,
        profile: None,
        frequency_offset: Some(0.02),
        duty_offset: Some(-0.03),
        fault: None,
    };
    let (f, d) = spec.resolve().unwrap().true_tones[0];
    assert!((f - 2000.0 * 1.02).abs() < 1e-9 && (d - 0.47).abs() < 1e-12, "{f} {d}");
}
