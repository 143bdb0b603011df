//! The robot's own sensors, simulated to pose. A sparsely lit corridor
//! driven with wheel odometry: one lamp in view most of the time, then none
//! for about 8 m; with the odometry each frame with a lamp is located
//! (one-lamp fixes with the heading the wheels carry), the dark stretch is
//! dead-reckoned until its uncertainty passes the limit. A passage over
//! ramps with an IMU: each frame solved with the robot's roll and pitch.
//! No pose is confidently wrong.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use vlp_app::odometry::{ImuTrack, OdometryTrack};
use vlp_app::sequence::{Input, Sequence};
use vlp_core::Frame;
use vlp_filter::{FilterConfig, OdometryConfig};
use vlp_pipeline::{Locator, LocatorConfig, TrackingConfig};
use vlp_sim::{Renderer, builtin};

/// Each frame's (whole lamps in view, pose error in metres, Mahalanobis
/// distance squared over x, y, yaw) or `None` where no pose was given.
type Outcome = (usize, Option<(f64, f64)>);

/// The first `frames` frames driven twice, with the odometry and without
/// it (each frame rendered once for both).
fn drive(frames: usize) -> [Vec<Outcome>; 2] {
    let mut spec = builtin("sparse-corridor").unwrap();
    // The corridor as built: the map is the truth.
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let offset = spec.odometry.as_ref().unwrap().camera_offset;
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let sequence = |with_odometry: bool| {
        let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
        let filter = FilterConfig {
            odometry: with_odometry.then_some(OdometryConfig {
                camera_offset_m: offset,
                ..OdometryConfig::default()
            }),
            ..FilterConfig::default()
        };
        let s = Sequence::new(locator, &cfg, TrackingConfig::default(), filter).unwrap();
        if with_odometry {
            s.with_odometry(OdometryTrack::new(sc.odometry.clone()))
        } else {
            s
        }
    };
    let mut sequences = [sequence(true), sequence(false)];
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let mut out = [Vec::new(), Vec::new()];
    for f in sc.frames.iter().take(frames) {
        let (img, truth) = renderer.render(f).unwrap();
        let frame = Frame::Gray8(img.to_gray8_saturating());
        let lamps = truth.iter().filter(|l| l.complete).count();
        for (sequence, out) in sequences.iter_mut().zip(&mut out) {
            let step = sequence.step(f.t, Input::Frame(frame.clone()));
            let pose = step.filtered.ok().map(|p| {
                let e = nalgebra::Vector3::new(
                    p.state[0] - f.position.x,
                    p.state[1] - f.position.y,
                    vlp_core::normalize_angle(p.state[2] - f.yaw),
                );
                let d2 = (e.transpose() * p.covariance.try_inverse().unwrap() * e)[(0, 0)];
                (e.xy().norm(), d2)
            });
            out.push((lamps, pose));
        }
    }
    out
}

#[test]
fn a_sparse_corridor_is_located_wherever_a_lamp_is_seen_and_never_confidently_wrong() {
    // The first 420 frames: one- and two-lamp stretches, then the dark
    // stretch and the first lamp after it.
    let frames = 420;
    let [with, without] = drive(frames);
    let seen: Vec<&Outcome> = with.iter().filter(|o| o.0 >= 1).collect();
    let located = seen.iter().filter(|o| o.1.is_some()).count();
    assert!(
        located * 100 >= seen.len() * 95,
        "{located} of {} frames with a lamp located",
        seen.len()
    );
    for (k, (lamps, pose)) in with.iter().enumerate() {
        if let Some((e, d2)) = pose {
            // 3 sigma in 3 degrees of freedom (99.7 %).
            assert!(*d2 <= 14.2, "frame {k}: {e:.3} m off, {d2:.1} sigma^2");
            if *lamps >= 1 {
                assert!(*e <= 0.02, "frame {k} with {lamps} lamp(s): {e:.3} m off");
            }
        }
    }
    // In the dark stretch, dead reckoning gives up before it is wrong.
    let dark_refused = with.iter().filter(|o| o.0 == 0 && o.1.is_none()).count();
    assert!(dark_refused > 0, "the dark stretch never passed the limit");
    // Without the wheels, the one-lamp stretches are lost.
    let located_without = without.iter().filter(|o| o.0 >= 1 && o.1.is_some()).count();
    assert!(
        located_without * 10 < located * 7,
        "{located_without} against {located}"
    );
}

#[test]
fn over_ramps_the_imu_s_roll_and_pitch_keep_the_pose_within_millimetres() {
    let mut spec = builtin("ramps").unwrap();
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let sequence = |with_imu: bool| {
        let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
        let s = Sequence::new(locator, &cfg, TrackingConfig::default(), FilterConfig::default()).unwrap();
        if with_imu {
            s.with_imu(ImuTrack::new(&sc.imu), 0.1f64.to_radians())
        } else {
            s
        }
    };
    let mut sequences = [sequence(true), sequence(false)];
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    // Both ramps (up 3 degrees, down 2), the roll all the way.
    let (mut errors, mut worst_d2) = ([Vec::new(), Vec::new()], 0.0f64);
    for f in &sc.frames[60..330] {
        let (img, _) = renderer.render(f).unwrap();
        let frame = Frame::Gray8(img.to_gray8_saturating());
        for (k, sequence) in sequences.iter_mut().enumerate() {
            let step = sequence.step(f.t, Input::Frame(frame.clone()));
            let p = match step.filtered {
                Ok(p) => p,
                // Level, a tilted frame's lamps may disagree: no pose.
                Err(_) if k == 1 => {
                    errors[k].push(f64::NAN);
                    continue;
                }
                Err(e) => panic!("frame {}: {e}", f.index),
            };
            let e = nalgebra::Vector3::new(
                p.state[0] - f.position.x,
                p.state[1] - f.position.y,
                vlp_core::normalize_angle(p.state[2] - f.yaw),
            );
            errors[k].push(e.xy().norm());
            if k == 0 {
                worst_d2 = worst_d2.max((e.transpose() * p.covariance.try_inverse().unwrap() * e)[(0, 0)]);
                let [roll, pitch] = step.tilt.unwrap();
                assert!((roll - f.roll_pitch[0]).abs() < 0.005 && (pitch - f.roll_pitch[1]).abs() < 0.005);
            }
        }
    }
    let mean = |v: &[f64]| {
        let given: Vec<f64> = v.iter().copied().filter(|e| e.is_finite()).collect();
        given.iter().sum::<f64>() / given.len() as f64
    };
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let (with, without) = (&errors[0], &errors[1]);
    assert!(
        mean(with) <= 0.005 && max(with) <= 0.015,
        "mean {} max {}",
        mean(with),
        max(with)
    );
    assert!(worst_d2 <= 14.2, "a pose {worst_d2:.1} sigma^2 off");
    // Level, the tilt would have moved the poses by centimetres.
    assert!(
        mean(without) > 5.0 * mean(with),
        "without the IMU: mean {}",
        mean(without)
    );
}

#[test]
fn a_robot_lifted_and_put_down_elsewhere_is_re_locked_within_three_frames() {
    // The ramps passage with wheels and IMU; after frame 149 the robot is
    // carried 7.5 m on (to frame 250's place) in one frame time: the
    // wheels turn no further, and go on from where they stopped.
    let mut spec = builtin("ramps").unwrap();
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let (lift, down) = (150usize, 250usize);
    let shift = sc.frames[down].t - sc.frames[lift].t;
    let (t_lift, t_down) = (sc.frames[lift].t, sc.frames[down].t);
    let at = |t: f64| {
        sc.odometry
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .copied()
            .unwrap()
    };
    let (o_lift, o_down) = (at(t_lift), at(t_down));
    let turn = o_lift.yaw - o_down.yaw;
    let (sn, cs) = turn.sin_cos();
    let odometry: Vec<_> = sc
        .odometry
        .iter()
        .filter(|r| r.t < t_lift - 1e-9 || r.t >= t_down - 1e-9)
        .map(|r| {
            if r.t < t_lift {
                return *r;
            }
            let (dx, dy) = (r.x - o_down.x, r.y - o_down.y);
            vlp_core::sensors::OdometryRecord {
                t: r.t - shift,
                x: o_lift.x + cs * dx - sn * dy,
                y: o_lift.y + sn * dx + cs * dy,
                yaw: vlp_core::normalize_angle(r.yaw + turn),
                ..*r
            }
        })
        .collect();
    let imu: Vec<_> = sc
        .imu
        .iter()
        .filter(|r| r.t < t_lift - 1e-9 || r.t >= t_down - 1e-9)
        .map(|r| vlp_core::sensors::ImuRecord {
            t: if r.t < t_lift { r.t } else { r.t - shift },
            ..*r
        })
        .collect();
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
    let filter = FilterConfig {
        odometry: Some(OdometryConfig {
            camera_offset_m: spec.odometry.as_ref().unwrap().camera_offset,
            ..OdometryConfig::default()
        }),
        ..FilterConfig::default()
    };
    let mut sequence = Sequence::new(locator, &cfg, TrackingConfig::default(), filter)
        .unwrap()
        .with_odometry(OdometryTrack::new(odometry))
        .with_imu(ImuTrack::new(&imu), 0.1f64.to_radians());
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let mut relocked = None;
    for (k, f) in sc.frames[110..lift]
        .iter()
        .chain(&sc.frames[down..down + 30])
        .enumerate()
    {
        let t = if f.index as usize >= down { f.t - shift } else { f.t };
        let (img, _) = renderer.render(f).unwrap();
        let step = sequence.step(t, Input::Frame(Frame::Gray8(img.to_gray8_saturating())));
        let p = step.filtered.unwrap();
        let e = nalgebra::Vector3::new(
            p.state[0] - f.position.x,
            p.state[1] - f.position.y,
            vlp_core::normalize_angle(p.state[2] - f.yaw),
        );
        let d2 = (e.transpose() * p.covariance.try_inverse().unwrap() * e)[(0, 0)];
        assert!(
            d2 <= 14.2,
            "frame {} ({k} of the run): {:.3} m off, {d2:.1} sigma^2",
            f.index,
            e.xy().norm()
        );
        if f.index as usize >= down && relocked.is_none() && e.xy().norm() < 0.02 {
            relocked = Some(f.index as usize - down);
        }
    }
    let relocked = relocked.expect("never re-locked");
    assert!(relocked <= 2, "re-locked {relocked} frames after the put-down");
}

/// The seed's grid as one sequence: the robot stands at each point for
/// three headings, so between frames it turns on the spot by up to a
/// half-turn, and the filter learns turn rates of jumps. Frames once
/// located with such a rate's motion correction, a tenth of a pixel off
/// with three lamps or exactly with two (the tracked windows having lost
/// the third), were up to a degree off in heading at a tenth of a degree
/// of sigma. Every frame around those turns is measured and within 3
/// sigma of the truth.
#[test]
fn a_robot_turning_on_the_spot_between_frames_is_never_confidently_wrong() {
    let mut spec = builtin("paper-grid").unwrap();
    spec.installation = vlp_sim::Installation::default();
    let sc = spec.resolve().unwrap();
    let map = sc.spec.map.clone();
    let cfg = LocatorConfig::new(&sc.camera, &map);
    let locator = Locator::new(map.clone(), &sc.camera, cfg).unwrap();
    let mut sequence = Sequence::new(locator, &cfg, TrackingConfig::default(), FilterConfig::default()).unwrap();
    let mut renderer = Renderer::new(sc.renderer.clone()).unwrap();
    let (mut frames, mut measured) = (0, 0);
    for run in [288..306, 352..366] {
        sequence.restart().unwrap();
        for f in &sc.frames[run] {
            let (img, _) = renderer.render(f).unwrap();
            let step = sequence.step(
                f64::from(f.index) / 10.0,
                Input::Frame(Frame::Gray8(img.to_gray8_saturating())),
            );
            let p = step.filtered.unwrap();
            let e = nalgebra::Vector3::new(
                p.state[0] - f.position.x,
                p.state[1] - f.position.y,
                vlp_core::normalize_angle(p.state[2] - f.yaw),
            );
            let d2 = (e.transpose() * p.covariance.try_inverse().unwrap() * e)[(0, 0)];
            assert!(
                d2 <= 14.2,
                "frame {}: {:.2} mm, {:.3} deg off, {d2:.1} sigma^2",
                f.index,
                1000.0 * e.xy().norm(),
                e.z.to_degrees()
            );
            frames += 1;
            measured += usize::from(p.source == vlp_filter::Source::Measured);
        }
    }
    assert!(measured * 10 >= frames * 9, "{measured} of {frames} measured");
}
