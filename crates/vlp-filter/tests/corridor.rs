//! The corridor as a sequence: the pipeline frame by frame against the
//! pipeline with the filter (motion-compensated rolling shutter, outliers
//! gated, gaps bridged), on frames rendered by the simulator.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use nalgebra::Vector3;
use vlp_core::Frame;
use vlp_filter::{FilterConfig, FilterError, Measurement, PoseFilter, Source};
use vlp_pipeline::{CameraMotion, Locator, LocatorConfig};
use vlp_sim::{Renderer, builtin};

#[test]
fn corridor_sequence_is_tracked_more_accurately_than_frame_by_frame() {
    let mut spec = builtin("corridor").unwrap();
    spec.installation = Default::default();
    let sc = spec.resolve().unwrap();
    let cfg = LocatorConfig::new(&sc.camera, &sc.spec.map);
    let mut single = Locator::new(sc.spec.map.clone(), &sc.camera, cfg).unwrap();
    let mut tracked = single.clone();
    let mut filter = PoseFilter::new(FilterConfig::default()).unwrap();
    let mut r = Renderer::new(sc.renderer.clone()).unwrap();
    let mut e_filtered = Vec::new();
    let (mut predicted, mut lost, mut measured_frames) = (0, 0, 0);
    let mut last_measured_t = f64::NEG_INFINITY;
    // The frames are rendered on a thread of their own, a few ahead of the
    // sequence being located and tracked: the simulator's time and the
    // pipeline's overlap on two cores instead of adding up.
    let (to_track, rendered) = std::sync::mpsc::sync_channel(4);
    let frames = &sc.frames;
    let mut e_single = Vec::new();
    std::thread::scope(|scope| {
        scope.spawn(move || {
            for f in frames {
                let (img, truth) = r.render(f).unwrap();
                if to_track
                    .send((f, Frame::Gray8(img.to_gray8_saturating()), truth))
                    .is_err()
                {
                    return;
                }
            }
        });
        for (f, frame, truth) in rendered {
            let whole = truth.iter().filter(|l| l.complete).count();
            if let Ok(l) = single.locate(&frame) {
                e_single.push((l.pose.position.x - f.position.x).hypot(l.pose.position.y - f.position.y));
            }
            let motion = filter.predict_at(f.t).map(|x| CameraMotion {
                velocity_m_s: [x[3], x[4]],
                yaw_rate_rad_s: x[5],
            });
            tracked.set_motion(motion);
            let m = tracked.locate(&frame).ok().map(|l| Measurement {
                pose: Vector3::new(l.pose.position.x, l.pose.position.y, l.pose.yaw),
                covariance: l.pose.covariance_xy_yaw(),
                redundant: l.pose.lamps_used.len() >= 3,
            });
            if whole >= 2 {
                assert!(
                    m.is_some(),
                    "frame {} has {whole} whole lamps but was not located",
                    f.index
                );
            }
            match filter.process(f.t, m.as_ref()) {
                Ok(out) => {
                    let e = (out.state[0] - f.position.x).hypot(out.state[1] - f.position.y);
                    match out.source {
                        Source::Measured => {
                            measured_frames += 1;
                            last_measured_t = f.t;
                            e_filtered.push(e);
                        }
                        Source::Predicted => {
                            predicted += 1;
                            assert!(f.t - last_measured_t <= 1.0 + 1e-9);
                            // The covariance is honest: the truth is within it.
                            let sd = out.covariance[(0, 0)].max(out.covariance[(1, 1)]).sqrt();
                            assert!(
                                e <= 4.0 * sd + 0.005,
                                "frame {}: predicted {e:.3} m off, sd {sd:.3}",
                                f.index
                            );
                        }
                        Source::Odometry | Source::OneLamp => {
                            panic!(
                                "frame {}: {:?} from a filter given neither odometry nor lamps one by one",
                                f.index, out.source
                            )
                        }
                    }
                }
                Err(FilterError::Lost(..)) => lost += 1,
                Err(e) => panic!("frame {}: {e}", f.index),
            }
        }
    });
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    println!(
        "frame by frame: {} located, mean {:.2} mm, max {:.2} mm; tracked: {measured_frames} measured, mean {:.2} mm, max {:.2} mm; {predicted} predicted, {lost} lost",
        e_single.len(),
        mean(&e_single) * 1e3,
        max(&e_single) * 1e3,
        mean(&e_filtered) * 1e3,
        max(&e_filtered) * 1e3
    );
    assert!(mean(&e_filtered) < mean(&e_single), "the filter must help");
}
