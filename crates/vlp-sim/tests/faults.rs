//! Lamps that fail while a recording runs: a dead lamp's light is gone from
//! its time on, a dimmed lamp's scaled, a drifting lamp's tone moved; the
//! others are untouched, and a scenario file says it all.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use vlp_core::Gray16;
use vlp_sim::{LampFault, LampInstallation, Renderer, ScenarioSpec, SensorConfig, Trajectory, Waveform, builtin};

/// The corridor, seen four times from under its first two lamps (frames
/// at 0, 0.1, 0.2 and 0.3 s), with a noiseless sensor that does not clip.
fn under_two_lamps(faults: &[(u16, LampFault)]) -> ScenarioSpec {
    let mut spec = builtin("corridor").unwrap();
    spec.trajectory = Trajectory::Poses {
        poses: vec![[1.1, 1.2, 0.25, 0.0]; 4],
    };
    spec.sensor = SensorConfig::ideal();
    spec.sensor.bit_depth = 16;
    spec.sensor.lamp_level = 0.5;
    spec.installation.lamps = faults
        .iter()
        .map(|&(id, fault)| LampInstallation {
            id,
            profile: None,
            frequency_offset: None,
            duty_offset: None,
            fault: Some(fault),
        })
        .collect();
    spec
}

/// Each lamp's light in each frame: the sum of the pixels within twice
/// its radius of its centre.
fn light(spec: &ScenarioSpec) -> Vec<Vec<(u16, f64)>> {
    let scenario = spec.resolve().unwrap();
    let mut r = Renderer::new(scenario.renderer.clone()).unwrap();
    let mut img = Gray16::new(1, 1);
    scenario
        .frames
        .iter()
        .map(|f| {
            let truth = r.render_into(f, &mut img).unwrap();
            truth
                .iter()
                .map(|t| {
                    let reach = 2.0 * t.radius_px;
                    let mut sum = 0.0;
                    for v in (t.v - reach).max(0.0) as u32..((t.v + reach) as u32).min(img.height()) {
                        for u in (t.u - reach).max(0.0) as u32..((t.u + reach) as u32).min(img.width()) {
                            sum += f64::from(img.get(u, v).unwrap_or(0));
                        }
                    }
                    (t.id, sum)
                })
                .collect()
        })
        .collect()
}

fn of(frame: &[(u16, f64)], id: u16) -> f64 {
    frame.iter().find(|(i, _)| *i == id).map(|(_, s)| *s).unwrap()
}

#[test]
fn a_dead_lamp_goes_dark_and_a_dimmed_one_falls_to_its_factor() {
    let healthy = light(&under_two_lamps(&[]));
    let faulty = light(&under_two_lamps(&[
        (101, LampFault::Dead { at_s: 0.15 }),
        (
            102,
            LampFault::Dim {
                at_s: 0.05,
                factor: 0.5,
                over_s: 0.0,
            },
        ),
    ]));
    for (k, (h, f)) in healthy.iter().zip(&faulty).enumerate() {
        assert!(
            of(h, 101) > 0.0 && of(h, 102) > 0.0,
            "frame {k}: both lamps lit when healthy"
        );
        let dead = of(f, 101) / of(h, 101);
        let dim = of(f, 102) / of(h, 102);
        if k < 2 {
            assert!(
                (dead - 1.0).abs() < 1e-9,
                "frame {k}: lamp 101 at {dead} before it dies"
            );
        } else {
            assert!(dead < 1e-9, "frame {k}: lamp 101 at {dead} after it died");
        }
        if k == 0 {
            assert!((dim - 1.0).abs() < 1e-9, "frame {k}: lamp 102 at {dim} before it dims");
        } else {
            // The tone's phase is the same in both (one seed), so the
            // light scales but for the 16-bit rounding.
            assert!((dim - 0.5).abs() < 1e-3, "frame {k}: lamp 102 at {dim}, not half");
        }
        for id in [103, 104] {
            if let (Some(a), Some(b)) = (h.iter().find(|(i, _)| *i == id), f.iter().find(|(i, _)| *i == id)) {
                assert_eq!(a.1, b.1, "frame {k}: lamp {id} untouched");
            }
        }
    }
}

#[test]
fn a_drifting_tone_moves_by_its_rate_and_the_file_says_so() {
    let spec = under_two_lamps(&[(
        103,
        LampFault::Drift {
            at_s: 0.1,
            frequency_per_s: 0.01,
            duty_per_s: 0.0,
        },
    )]);
    let scenario = spec.resolve().unwrap();
    let f0 = scenario.true_tones[2].0;
    let freq = |k: usize| match scenario.frames[k].waveforms[2] {
        Waveform::Tone { frequency_hz, .. } => frequency_hz,
        _ => panic!("lamp 103 is a tone lamp"),
    };
    assert_eq!(freq(0), f0);
    assert_eq!(freq(1), f0);
    assert!((freq(3) / f0 - 1.002).abs() < 1e-9, "{} against {f0}", freq(3));
    assert!(scenario.frames.iter().all(|f| f.brightness.iter().all(|&b| b == 1.0)));
    // Written out and read back, the fault is the same.
    let text = spec.to_toml_string();
    assert!(text.contains("kind = \"drift\""), "{text}");
    let back = ScenarioSpec::from_toml_str(&text, Path::new("scenario.toml"), Path::new(".")).unwrap();
    assert_eq!(back.installation.lamps, spec.installation.lamps);
}

#[test]
fn a_fault_out_of_range_names_its_field() {
    let spec = under_two_lamps(&[(
        101,
        LampFault::Dim {
            at_s: 1.0,
            factor: 1.5,
            over_s: 0.0,
        },
    )]);
    let text = spec.to_toml_string();
    let e = ScenarioSpec::from_toml_str(&text, Path::new("s.toml"), Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("installation.lamps[0].fault") && e.contains("factor: 1.5"),
        "{e}"
    );
}
