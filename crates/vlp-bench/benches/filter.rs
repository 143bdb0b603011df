//! The pose filter's cost per frame, with and without the wheel odometry,
//! and of a one-lamp fix; the odometry's interpolation per frame and an
//! IMU sample's tilt; a live odometry message's cost.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector2, Vector3};
use vlp_app::odometry::{ImuTrack, OdometryTrack};
use vlp_filter::{FilterConfig, LampFix, Measurement, OdometryConfig, OdometryStep, PoseFilter};
use vlp_sim::builtin;

fn measurement(t: f64) -> Measurement {
    Measurement {
        pose: Vector3::new(0.8 * t, 1.0, 0.0),
        covariance: Matrix3::from_diagonal(&Vector3::new(4e-6, 4e-6, 1e-6)),
        redundant: false,
    }
}

fn filter(c: &mut Criterion) {
    let mut group = c.benchmark_group("filter");
    let step = OdometryStep {
        forward_m: 0.08,
        left_m: 0.0,
        turn_rad: 0.001,
    };
    for (label, odometry) in [
        ("a frame measured, constant velocity", None),
        ("a frame measured, odometry step", Some(OdometryConfig::default())),
    ] {
        let cfg = FilterConfig {
            odometry,
            ..FilterConfig::default()
        };
        let mut f = PoseFilter::new(cfg).unwrap();
        let mut t = 0.0;
        group.bench_function(label, |b| {
            b.iter(|| {
                t += 0.1;
                f.process_with(t, odometry.map(|_| &step), Some(&measurement(t)))
                    .unwrap()
            })
        });
    }
    let cfg = FilterConfig {
        odometry: Some(OdometryConfig::default()),
        ..FilterConfig::default()
    };
    let mut f = PoseFilter::new(cfg).unwrap();
    f.process_with(0.0, None, Some(&measurement(0.0))).unwrap();
    let mut t = 0.0;
    group.bench_function("a one-lamp fix, odometry step", |b| {
        b.iter(|| {
            t += 0.1;
            // A stationary camera under a lamp 0.3 m ahead, 2.75 m up.
            let fix = LampFix {
                lamp_xy: Vector2::new(0.3, 1.0),
                height_m: 2.75,
                height_sigma_m: 0.005,
                level_ray: Vector2::new(0.3 / 2.75, 0.0),
                ray_sigma: 0.001,
            };
            let still = OdometryStep {
                forward_m: 0.0,
                left_m: 0.0,
                turn_rad: 0.0,
            };
            f.process_lamp(t, Some(&still), &fix).unwrap()
        })
    });
    // The sensors' files of the sparse corridor and the ramps, as read.
    let corridor = builtin("sparse-corridor").unwrap().resolve().unwrap();
    let track = OdometryTrack::new(corridor.odometry.clone());
    let mut k = 0usize;
    group.bench_function("the odometry's step between two frames (50 Hz samples)", |b| {
        b.iter(|| {
            k = (k + 1) % 500;
            let t = k as f64 * 0.1;
            track.step(t, t + 0.1).unwrap()
        })
    });
    // A live node's odometry: each message put in place by its stamp,
    // the samples the last frame no longer needs forgotten (about ten held).
    let mut live = OdometryTrack::new(Vec::new());
    let mut i = 0usize;
    group.bench_function("a live odometry message (insert and forget)", |b| {
        b.iter(|| {
            i = (i + 1) % corridor.odometry.len();
            if i == 0 {
                live = OdometryTrack::new(Vec::new());
            }
            let r = corridor.odometry[i];
            live.insert(r);
            live.forget_before(r.t - 0.2);
        })
    });
    let ramps = builtin("ramps").unwrap().resolve().unwrap();
    group.bench_function("an IMU file's samples to roll and pitch, per sample", |b| {
        b.iter(|| ImuTrack::new(&ramps.imu[..1000]))
    });
    group.finish();
}

criterion_group!(benches, filter);
criterion_main!(benches);
