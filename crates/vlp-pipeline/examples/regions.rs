//! Prints what the detector finds in frames, and what the proximity
//! recogniser makes of each lamp: `regions MAP CAMERA IMAGE...`.
#![allow(clippy::unwrap_used, clippy::print_stdout, missing_docs)]

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let map = vlp_core::LampMap::load(&args[1]).unwrap();
    let cam = vlp_core::CameraInfo::load(&args[2]).unwrap();
    let cfg = vlp_pipeline::LocatorConfig::new(&cam, &map);
    let proximity = vlp_recognize::Proximity::new(&map, &cam, cfg.proximity).unwrap();
    let mut loc = vlp_pipeline::Locator::new(map, &cam, cfg).unwrap();
    for path in &args[3..] {
        let frame = vlp_io::read_frame(std::path::Path::new(path)).unwrap();
        let det = loc.detect(&frame).unwrap();
        println!(
            "{path}: bg {:.1} gate {:.1} specks {}",
            det.background, det.gate, det.specks
        );
        for r in &det.regions {
            let s = &r.stripes;
            println!(
                "  lamp at ({:.2}, {:.2}) r {:.2} sigma {:.3} rms {:.3} pts {} clipped {} | f {:.1} Hz (+-{:.1}) duty {:.3} (+-{:.3}) P {:.3} q {:.3} rows {} on {:.0} off {:.0}",
                r.centre_px.x,
                r.centre_px.y,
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
        }
        for r in &det.rejected {
            println!("  rejected {:?}: {}", r.bbox, r.reason);
        }
    }
}
