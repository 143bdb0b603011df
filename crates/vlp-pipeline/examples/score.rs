//! Scores `vlp locate` output against the truth of a scenario folder, until `vlp eval`
//! (issue 4) does it with plots:
//! `cargo run --release -p vlp-pipeline --example score -- DIR/truth.jsonl located.jsonl`.
//!
//! Identification counts the whole lamps (disk inside the frame) of the
//! located frames; a recognised lamp is right when its ID is the truth's
//! lamp within 2 px of its image point, wrong when it lies inside the frame
//! and is not (a lamp cut by the frame's edge, its centre outside, has no
//! truth entry and is not counted either way).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::print_stdout, missing_docs)]

use std::collections::HashMap;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let truth_path = std::path::Path::new(&args[1]);
    let truths = vlp_core::FrameTruth::parse_jsonl(&std::fs::read_to_string(truth_path).unwrap(), truth_path).unwrap();
    // The frame's size, from the scenario folder's camera file.
    let camera = vlp_core::CameraInfo::load(truth_path.with_file_name("camera.yaml")).unwrap();
    let (w, h) = (f64::from(camera.width) - 0.5, f64::from(camera.height) - 0.5);
    let by_name: HashMap<String, &vlp_core::FrameTruth> = truths
        .iter()
        .map(|t| (t.image.rsplit('/').next().unwrap().to_owned(), t))
        .collect();
    let (mut frames, mut located, mut whole, mut right, mut wrong) = (0, 0, 0, 0, 0);
    let (mut errors, mut yaw_max) = (Vec::new(), 0.0f64);
    for line in std::fs::read_to_string(&args[2]).unwrap().lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let name = r["image"].as_str().unwrap().rsplit('/').next().unwrap();
        let t = by_name[name];
        frames += 1;
        if r["ok"] != true {
            continue;
        }
        located += 1;
        let (x, y, yaw) = (
            r["x"].as_f64().unwrap(),
            r["y"].as_f64().unwrap(),
            r["yaw"].as_f64().unwrap(),
        );
        errors.push((x - t.x).hypot(y - t.y));
        yaw_max = yaw_max.max(vlp_core::normalize_angle(yaw - t.yaw).abs().to_degrees());
        whole += t.leds.iter().filter(|l| l.complete).count();
        for led in r["leds"].as_array().unwrap() {
            let (id, u, v) = (
                led["id"].as_u64().unwrap(),
                led["u"].as_f64().unwrap(),
                led["v"].as_f64().unwrap(),
            );
            match t.leds.iter().find(|l| u64::from(l.id) == id) {
                Some(l) if (l.u - u).hypot(l.v - v) < 2.0 => right += usize::from(l.complete),
                None if !(-0.5..w).contains(&u) || !(-0.5..h).contains(&v) => {}
                _ => wrong += 1,
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    let n = errors.len().max(1);
    let mean = errors.iter().sum::<f64>() / n as f64;
    let p90 = errors.get((0.9 * errors.len() as f64) as usize).copied().unwrap_or(0.0);
    let max = errors.last().copied().unwrap_or(0.0);
    println!("frames {frames}, located {located}");
    println!("whole lamps in located frames {whole}, identified {right}, wrong IDs {wrong}");
    println!(
        "horizontal error: mean {:.3} mm, p90 {:.3} mm, max {:.3} mm; yaw error max {yaw_max:.4} deg",
        mean * 1e3,
        p90 * 1e3,
        max * 1e3
    );
}
