//! Stripes of real lamps: a real sensor's frame (gyroflow's 1000 Hz LED),
//! and row profiles whose lit level falls towards the lamp's rim, which a
//! flat model reads a few percent off.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::print_stdout)]

use std::path::Path;

use vlp_vision::stripes::{RowProfile, StripeConfig, fit_stripes, on_fraction};

/// Gyroflow's frame: a Nikon 1 J1, 14.565 us a row, a 1/16000 s shutter,
/// an LED at 1000 Hz filling the sensor: 68.66 rows a period.
#[test]
fn a_real_sensor_s_stripe_period_is_read_to_half_a_percent() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gyroflow/frame_example_gray_crop.png");
    let frame = vlp_io::read_frame(&path).unwrap();
    let vlp_core::Frame::Gray8(img) = frame else {
        panic!("an 8-bit frame")
    };
    let (w, h) = (img.width() as usize, img.height() as usize);
    let data = img.as_slice();
    let mut profile = RowProfile::default();
    for y in 0..h {
        let row = &data[y * w..(y + 1) * w];
        profile.rows.push(y as f64);
        profile
            .values
            .push(row.iter().map(|&v| f64::from(v)).sum::<f64>() / w as f64);
    }
    let line_time = 14.565e-6;
    let cfg = StripeConfig {
        exposure_rows: (1.0 / 16000.0) / line_time,
        min_period_rows: 10.0,
        max_period_rows: 300.0,
        ceiling: 255.0,
    };
    let s = fit_stripes(&profile, &cfg).unwrap();
    let expected = 1.0 / (1000.0 * line_time);
    println!("{s:?}: {:.3} rows against {expected:.3}", s.period_rows);
    assert!((s.period_rows / expected - 1.0).abs() < 0.005, "{} rows", s.period_rows);
    assert!(s.stripe_count > 15.0);
}

/// A short lamp (2.4 periods) whose lit level is a raised cosine from 1 at
/// its middle to 0.4 at its rim, as a diffuser's: its period and duty are
/// read without bias, and the truth lies within the reported sigmas.
#[test]
fn a_diffuser_s_falling_light_does_not_bias_its_tone() {
    let (exposure, span) = (1.08, 64usize);
    let mut worst = (0.0f64, 0.0f64);
    let (mut f_in, mut d_in, mut n) = (0, 0, 0);
    for (k, (period, duty)) in [(27.0, 0.5), (18.0, 0.35), (27.03, 0.65), (24.5, 0.45)]
        .into_iter()
        .enumerate()
    {
        for step in 0..12 {
            let phase = period * step as f64 / 12.0 + 0.37 * k as f64;
            let mut p = RowProfile::default();
            for r in 0..span {
                let x = (r as f64 - 0.5 * (span as f64 - 1.0)) / (0.5 * span as f64);
                let level = 0.4 + 0.6 * 0.5 * (1.0 + (std::f64::consts::PI * x).cos());
                // A little deterministic noise, as from a sensor.
                let noise = 0.6 * ((r * 7919 + step * 104_729 + k * 31) as f64).sin();
                p.rows.push(600.0 + r as f64);
                p.values
                    .push(20.0 + 900.0 * level * on_fraction(r as f64, period, duty, phase, exposure) + noise);
            }
            let cfg = StripeConfig {
                exposure_rows: exposure,
                min_period_rows: 8.0,
                max_period_rows: 60.0,
                ceiling: f64::INFINITY,
            };
            let s = fit_stripes(&p, &cfg).unwrap();
            let (ef, ed) = (s.period_rows / period - 1.0, s.duty - duty);
            worst = (worst.0.max(ef.abs()), worst.1.max(ed.abs()));
            f_in += usize::from((s.period_rows - period).abs() <= 3.0 * s.period_sigma_rows);
            if (s.period_rows - period).abs() > 3.0 * s.period_sigma_rows {
                println!(
                    "OUT {period} {duty} {step}: {:.4} +- {:.4} ({:.1} sigma) {:?}",
                    s.period_rows,
                    s.period_sigma_rows,
                    (s.period_rows - period) / s.period_sigma_rows,
                    s.envelope
                );
            }
            d_in += usize::from(ed.abs() <= 3.0 * s.duty_sigma);
            n += 1;
        }
    }
    println!(
        "worst period error {:.4} %, duty {:.4}; within 3 sigma {f_in}/{n}, {d_in}/{n}",
        100.0 * worst.0,
        worst.1
    );
    assert!(worst.0 < 0.003 && worst.1 < 0.01, "{worst:?}");
    assert!(f_in == n && d_in == n, "{f_in} {d_in} of {n}");
}

/// A tracked diffuse lamp: its stripes read from the crossings of the
/// half level (no iterative fit), the level following the envelope its
/// last full fit read, so that its dimmer rim does not shorten the period.
#[test]
fn a_tracked_diffuser_s_period_follows_its_envelope() {
    use vlp_vision::stripes::{StripeHint, fit_stripes_near};
    let (exposure, span, period, duty) = (1.08, 64usize, 18.0, 0.45);
    let profile = |phase: f64| {
        let mut p = RowProfile::default();
        for r in 0..span {
            let x = (r as f64 - 0.5 * (span as f64 - 1.0)) / (0.5 * span as f64);
            let level = 0.4 + 0.6 * 0.5 * (1.0 + (std::f64::consts::PI * x).cos());
            p.rows.push(600.0 + r as f64);
            p.values
                .push(20.0 + 900.0 * level * on_fraction(r as f64, period, duty, phase, exposure));
        }
        p
    };
    let cfg = StripeConfig {
        exposure_rows: exposure,
        min_period_rows: 8.0,
        max_period_rows: 60.0,
        ceiling: f64::INFINITY,
    };
    let first = fit_stripes(&profile(0.0), &cfg).unwrap();
    assert!(first.envelope.iter().any(|&e| e != 0.0));
    let (mut flat_worst, mut shaped_worst) = (0.0f64, 0.0f64);
    for step in 1..12 {
        let p = profile(period * f64::from(step) / 12.0);
        let hint = StripeHint {
            period_rows: first.period_rows,
            duty: first.duty,
            envelope: first.envelope,
        };
        let shaped = fit_stripes_near(&p, &cfg, hint).unwrap();
        let flat = fit_stripes_near(
            &p,
            &cfg,
            StripeHint {
                envelope: [0.0; 6],
                ..hint
            },
        )
        .unwrap();
        shaped_worst = shaped_worst.max((shaped.period_rows / period - 1.0).abs());
        flat_worst = flat_worst.max((flat.period_rows / period - 1.0).abs());
    }
    println!(
        "worst period error: {:.3} % along the envelope, {:.3} % at a fixed level",
        100.0 * shaped_worst,
        100.0 * flat_worst
    );
    assert!(shaped_worst < 0.003, "{shaped_worst}");
}
