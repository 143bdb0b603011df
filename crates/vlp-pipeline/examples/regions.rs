//! Prints what the detector finds in frames, and what the proximity
//! recogniser makes of each lamp: `regions MAP CAMERA IMAGE...`; with
//! `VLP_MODEL=FILE`, what a trained model makes of it too.
#![allow(clippy::unwrap_used, clippy::print_stdout, missing_docs)]

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let map = vlp_core::LampMap::load(&args[1]).unwrap();
    let cam = vlp_core::CameraInfo::load(&args[2]).unwrap();
    let cfg = vlp_pipeline::LocatorConfig::new(&cam, &map);
    let proximity = vlp_recognize::Proximity::new(&map, &cam, cfg.proximity).unwrap();
    let map2 = map.clone();
    let trained = std::env::var("VLP_MODEL").ok().map(|p| {
        let text = std::fs::read_to_string(&p).unwrap();
        vlp_recognize::Trained::new(
            vlp_recognize::TrainedModel::from_json(&text, &p, &map, &cam).unwrap(),
            &cam,
        )
    });
    let mut loc = vlp_pipeline::Locator::new(map, &cam, cfg).unwrap();
    for path in &args[3..] {
        // A bad frame is reported and the next one read.
        let det = match vlp_io::read_frame_with(std::path::Path::new(path), &vlp_io::ReadLimits::for_camera_info(&cam))
            .map_err(|e| e.to_string())
            .and_then(|frame| loc.detect(&frame).map_err(|e| e.to_string()))
        {
            Ok(det) => det,
            Err(e) => {
                println!("{path}: {e}");
                continue;
            }
        };
        println!(
            "{path}: bg {:.1} gate {:.1} specks {}",
            det.background, det.gate, det.specks
        );
        for j in &det.rejected {
            println!("  rejected {:?}: {}", j.bbox, j.reason);
        }
        for r in &det.regions {
            let s = &r.stripes;
            println!(
                "  lamp at ({:.2}, {:.2}) {:?} {} r {:.2} sigma {:.3} rms {:.3} pts {} clipped {} | f {:.1} Hz (+-{:.1}) duty {:.3} (+-{:.3}) P {:.3} q {:.3} rows {} on {:.0} off {:.0}",
                r.centre_px.x,
                r.centre_px.y,
                r.bbox,
                match r.outline {
                    vlp_vision::Outline::Circle => "circle",
                    vlp_vision::Outline::Rectangle { .. } => "rectangle",
                },
                r.radius_px,
                r.centre_sigma_px,
                r.outline_rms_px,
                r.edge_points,
                r.clipped,
                s.frequency_hz(cam.line_time_s),
                s.frequency_sigma_hz(cam.line_time_s),
                s.duty,
                s.duty_sigma,
                s.period_rows,
                s.quality,
                s.rows,
                s.on_level,
                s.off_level
            );
            println!("    -> {:?}", vlp_recognize::LedClassifier::classify(&proximity, r));
            if let Some(t) = &trained {
                println!("    => {:?}", vlp_recognize::LedClassifier::classify(t, r));
            }
            if std::env::var_os("VLP_TONES").is_some() {
                println!(
                    "    profile {:?}",
                    r.profile.values.iter().map(|v| *v as i64).collect::<Vec<_>>()
                );
                let free: f64 = vlp_vision::free_residuals(&r.profile, &r.stripe_config, &r.stripes)
                    .iter()
                    .map(|v| v * v)
                    .sum();
                println!("    free waveform cost {free:.1}");
                for l in map2.lamps() {
                    let Some((f, d)) = l.tone_params() else { continue };
                    let p = 1.0 / (f * cam.line_time_s);
                    let t = vlp_vision::test_tone(&r.profile, &r.stripe_config, &r.stripes, p, 0.01 * p, d, 0.04);
                    println!(
                        "    lamp {} ({f} Hz, {d}): tone cost {:.1}, prior {:.2}",
                        l.id, t.tone_cost, t.prior_chi2
                    );
                }
            }
        }
        for r in &det.rejected {
            println!("  rejected {:?}: {}", r.bbox, r.reason);
        }
    }
}
