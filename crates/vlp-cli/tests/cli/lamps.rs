//! The lamp side against the pipeline: each lamp's firmware edge schedule
//! (vlp-lamp, on a BLE SoC's timer) rendered by the simulator as that
//! lamp's light, and `vlp locate` recognises every lamp as itself.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use crate::common::{json_lines, s, vlp};
use vlp_core::{Gray16, Modulation as MapModulation};
use vlp_lamp::{Timer, ToneTiming};
use vlp_sim::{Renderer, Waveform, builtin};

/// A lamp's light as the simulator takes it: period, on-intervals, off level.
type Schedule = (f64, Arc<[(f64, f64)]>, f64);

/// The seed's camera file.
fn paper_camera() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper/camera.yaml")
}

/// `vlp lamps plan` of the 10 x 10 plant (1.46 m apart under 2.85 m, the
/// seed's camera) into `map`, with `extra` options.
fn plan_plant(map: &std::path::Path, extra: &[&str]) {
    let camera = paper_camera();
    let mut args = vec![
        "lamps",
        "plan",
        "--grid",
        "10x10",
        "--spacing",
        "1.46",
        "--ceiling",
        "2.85",
        "--camera",
        s(&camera),
        "-o",
        s(map),
    ];
    args.extend_from_slice(extra);
    let out = vlp(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// A scenario file in `dir`: the built-in `base`'s camera, installation and
/// sensor, with the map file `map_file` (beside it) and `trajectory` (TOML).
fn scenario_on(dir: &std::path::Path, base: &str, map_file: &str, trajectory: &str) -> std::path::PathBuf {
    let printed = vlp(&["simulate", base, "--print"]);
    let text = String::from_utf8(printed.stdout).unwrap();
    let head = &text[..text.find("[trajectory]").unwrap()];
    let scenario = dir.join("scenario.toml");
    let head = head.replace(&format!("name = \"{base}\""), "name = \"plant\"");
    std::fs::write(
        &scenario,
        format!("map_file = \"{map_file}\"\n{head}[trajectory]\n{trajectory}"),
    )
    .unwrap();
    scenario
}

/// `vlp simulate SCENARIO -o OUT`; the truth.
fn simulate(scenario: &str, out: &std::path::Path) -> Vec<vlp_core::FrameTruth> {
    let sim = vlp(&["simulate", scenario, "-o", s(out)]);
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let file = out.join("truth.jsonl");
    vlp_core::FrameTruth::parse_jsonl(&std::fs::read_to_string(&file).unwrap(), &file).unwrap()
}

/// Runs `vlp COMMAND` with `dir`'s map and camera on `images`; the JSON
/// lines.
fn run_on(
    command: &str,
    dir: &std::path::Path,
    images: impl Iterator<Item = std::path::PathBuf>,
) -> Vec<serde_json::Value> {
    let mut args = vec![
        command.to_string(),
        "--map".into(),
        s(&dir.join("map.toml")).into(),
        "--camera".into(),
        s(&dir.join("camera.yaml")).into(),
    ];
    if command == "track" {
        args.extend(["--fps".into(), "10".into()]);
    }
    args.extend(images.map(|p| s(&p).to_string()));
    let out = vlp(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    json_lines(&String::from_utf8_lossy(&out.stdout))
}

/// The images of a simulated folder, in frame order.
fn frames_of<'a>(
    dir: &'a std::path::Path,
    truth: &'a [vlp_core::FrameTruth],
) -> impl Iterator<Item = std::path::PathBuf> + 'a {
    truth.iter().map(move |t| dir.join(&t.image))
}

/// Whether `leds` (a line's) has lamp `l` with its ID within 2 px of
/// where it is: identified.
fn identified_in(leds: &[serde_json::Value], l: &vlp_core::LedTruth) -> bool {
    leds.iter()
        .any(|r| r["id"] == l.id && (r["u"].as_f64().unwrap() - l.u).hypot(r["v"].as_f64().unwrap() - l.v) < 2.0)
}

#[test]
fn every_corridor_lamp_driven_by_its_firmware_schedule_is_recognised_as_itself() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = builtin("corridor").unwrap().resolve().unwrap();
    let map = &scenario.spec.map;
    // Each lamp's schedule, as its controller would drive it.
    let mut worst = (0.0f64, 0.0f64);
    let schedules: Vec<Schedule> = map
        .lamps()
        .iter()
        .map(|l| {
            let MapModulation::Tone { frequency_hz, duty } = l.modulation else {
                panic!("the corridor has tone lamps")
            };
            let timing = ToneTiming::new(&Timer::BLE_SOC, vlp_registry::firmware_tone(frequency_hz, duty)).unwrap();
            worst.0 = worst.0.max(timing.frequency_error_hz().abs());
            worst.1 = worst.1.max(timing.duty_error().abs());
            let schedule = timing.schedule();
            let tick = schedule.tick_s();
            let on: Arc<[(f64, f64)]> = schedule
                .on_intervals()
                .map(|(a, b)| (f64::from(a) * tick, f64::from(b) * tick))
                .collect();
            (schedule.period_s(), on, l.off_level)
        })
        .collect();
    eprintln!(
        "timer error: at most {:.4} Hz and {:.2e} of duty over {} lamps",
        worst.0,
        worst.1,
        schedules.len()
    );
    // Every third frame of the drive, each lamp's light replaced by its
    // schedule (the scenario's random phase kept).
    let frames: Vec<_> = scenario
        .frames
        .iter()
        .step_by(3)
        .map(|f| {
            let mut f = f.clone();
            for (w, (period_s, on_s, off_level)) in f.waveforms.iter_mut().zip(&schedules) {
                let Waveform::Tone { phase_s, .. } = *w else {
                    panic!("the corridor's lamps are tones")
                };
                *w = Waveform::Periodic {
                    period_s: *period_s,
                    phase_s,
                    on_s: on_s.clone(),
                    off_level: *off_level,
                };
            }
            f
        })
        .collect();
    let renderer = Renderer::new(scenario.renderer.clone()).unwrap();
    let images = dir.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    let truths: Vec<_> = std::thread::scope(|sc| {
        let workers: Vec<_> = (0..2)
            .map(|k| {
                let (mut renderer, frames, images) = (renderer.clone_for_worker(), &frames, &images);
                sc.spawn(move || {
                    let mut img = Gray16::new(0, 0);
                    let mut out = Vec::new();
                    for (i, f) in frames.iter().enumerate().skip(k).step_by(2) {
                        let leds = renderer.render_into(f, &mut img).unwrap();
                        let path = images.join(format!("f{i:04}.png"));
                        let png = vlp_io::encode_png8(&img.to_gray8_saturating(), &path).unwrap();
                        std::fs::write(&path, png).unwrap();
                        out.push((i, leds));
                    }
                    out
                })
            })
            .collect();
        let mut all: Vec<_> = workers.into_iter().flat_map(|w| w.join().unwrap()).collect();
        all.sort_by_key(|(i, _)| *i);
        all
    });
    map.save(dir.path().join("map.toml")).unwrap();
    scenario.camera.save(dir.path().join("camera.yaml")).unwrap();
    let lines = run_on(
        "locate",
        dir.path(),
        truths.iter().map(|(i, _)| images.join(format!("f{i:04}.png"))),
    );
    assert_eq!(lines.len(), truths.len());
    let mut recognised: BTreeMap<u16, usize> = BTreeMap::new();
    let mut in_view: BTreeSet<u16> = BTreeSet::new();
    for (line, (i, leds)) in lines.iter().zip(&truths) {
        if line["ok"] == true {
            // A swapped identity would put the robot metres away; the
            // corridor's uncalibrated camera alone is a few centimetres.
            let f = &frames[*i];
            let err = (line["x"].as_f64().unwrap() - f.position.x).hypot(line["y"].as_f64().unwrap() - f.position.y);
            assert!(err < 0.2, "frame {i}: {err:.3} m from the truth: {line}");
        }
        in_view.extend(leds.iter().filter(|l| l.complete).map(|l| l.id));
        for led in line["leds"].as_array().into_iter().flatten() {
            let id = led["id"].as_u64().unwrap() as u16;
            let (u, v) = (led["u"].as_f64().unwrap(), led["v"].as_f64().unwrap());
            // Recognised as itself: the truth of that id is where it was
            // seen. A lamp whose centre is outside the frame (a part of
            // it at the edge) has no truth entry; its identity shows in
            // the frame's pose, checked above.
            let Some(truth) = leds.iter().find(|t| t.id == id) else {
                let (w, h) = (f64::from(scenario.camera.width), f64::from(scenario.camera.height));
                assert!(
                    u < 0.0 || v < 0.0 || u > w - 1.0 || v > h - 1.0,
                    "frame {i}: lamp {id} recognised at ({u:.0}, {v:.0}) but not in view: {line}"
                );
                continue;
            };
            let off = ((truth.u - u).powi(2) + (truth.v - v).powi(2)).sqrt();
            assert!(
                off < truth.radius_px.max(3.0),
                "frame {i}: lamp {id} recognised {off:.1} px from where it is"
            );
            *recognised.entry(id).or_default() += 1;
        }
    }
    let all: BTreeSet<u16> = map.lamps().iter().map(|l| l.id).collect();
    assert_eq!(in_view, all, "every lamp is seen whole in some frame");
    let missing: Vec<_> = all.iter().filter(|id| !recognised.contains_key(id)).collect();
    assert!(
        missing.is_empty(),
        "never recognised: {missing:?} (counts {recognised:?})"
    );
    eprintln!(
        "{} frames, {} lamps, each recognised as itself: {recognised:?}",
        truths.len(),
        all.len()
    );
}

#[test]
fn a_planned_ten_by_ten_grid_passes_the_check_and_a_bad_map_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let camera = paper_camera();
    let map = dir.path().join("plant.toml");
    plan_plant(&map, &["--first-mac", "C0:4A:00:00:01:00"]);
    let planned = vlp_core::LampMap::load(&map).unwrap();
    assert_eq!(planned.lamps().len(), 100);
    let out = vlp(&["lamps", "check", s(&map), "--camera", s(&camera), "--json"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(!stdout.contains("\"error\""), "{stdout}");
    // A map whose two neighbouring lamps have near tones: an error naming both.
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "[[lamp]]\nid = 1\nposition = [0.0, 0.0, 2.85]\ndiameter = 0.15\nfrequency = 3000.0\nduty = 0.5\n\
         [[lamp]]\nid = 2\nposition = [1.0, 0.0, 2.85]\ndiameter = 0.15\nfrequency = 3050.0\nduty = 0.5\n",
    )
    .unwrap();
    let out = vlp(&["lamps", "check", s(&bad), "--camera", s(&camera)]);
    assert!(!out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("error [confusable]: lamps 1 and 2"), "{stdout}");
    // Commissioning: a key, then five signed commands a lamp.
    let key = dir.path().join("site.key");
    assert!(vlp(&["lamps", "key", "-o", s(&key)]).status.success());
    assert!(
        !vlp(&["lamps", "key", "-o", s(&key)]).status.success(),
        "a key was overwritten"
    );
    let out = vlp(&["lamps", "config", s(&map), "--key", s(&key), "--counter", "1000"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = json_lines(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(lines.len(), 500);
    assert_eq!(lines[0]["counter"], 1000);
    assert_eq!(lines[499]["command"], "commit");
    assert!(lines[1]["timer"]["compare"].as_u64().is_some());
    // Lamp 1's firmware takes its five frames and runs as the map says.
    let hex = |t: &str| -> Vec<u8> {
        (0..t.len() / 2)
            .map(|i| u8::from_str_radix(&t[2 * i..2 * i + 2], 16).unwrap())
            .collect()
    };
    let site: [u8; 32] = hex(std::fs::read_to_string(&key).unwrap().trim()).try_into().unwrap();
    let mac = planned.lamps()[0].mac.unwrap().0;
    let boot = vlp_lamp::Boot::load(&[], &[], &Timer::BLE_SOC);
    let mut fw = vlp_lamp::Lamp::new(vlp_lamp::lamp_key(&site, mac), mac, Timer::BLE_SOC, &boot);
    for line in &lines[..5] {
        let mut reply = [0u8; vlp_lamp::protocol::REPLY_MAX];
        let done = fw.handle(&hex(line["frame"].as_str().unwrap()), &mut reply);
        assert!(done.result.is_ok(), "{line}: {:?}", done.result);
    }
    assert_eq!(fw.active().led_id, 1);
    let (f, _) = planned.lamps()[0].tone_params().unwrap();
    assert!(matches!(fw.active().modulation, vlp_lamp::Modulation::Tone(t) if (t.frequency_hz() - f).abs() < 1e-9));
    // The map without MACs cannot be commissioned: the lamp is named.
    let out = vlp(&["lamps", "config", s(&bad), "--key", s(&key)]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("lamp 1: no `mac`"));
    send_the_commands(dir.path(), &key, &out_of(&lines));
}

fn out_of(lines: &[serde_json::Value]) -> String {
    lines.iter().map(|l| format!("{l}\n")).collect()
}

/// `vlp lamps send`: a dry run against the firmware's logic takes every
/// command of the planned plant; a damaged line stops its lamp alone, and
/// so does a deleted commit; and
/// over Bluetooth, with no Bluetooth here, a clear error.
fn send_the_commands(dir: &std::path::Path, key: &std::path::Path, commands: &str) {
    let file = dir.join("commands.jsonl");
    std::fs::write(&file, commands).unwrap();
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--dry-run"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let done = json_lines(&String::from_utf8_lossy(&out.stdout));
    assert_eq!(done.len(), 100);
    assert!(done.iter().all(|l| l["ok"] == true && l["accepted"] == 5), "{done:?}");
    // Lamp 7's tone command changed on the way (one hex digit).
    let mut lines: Vec<String> = commands.lines().map(str::to_owned).collect();
    let at = lines
        .iter()
        .position(|l| l.contains("\"id\":7,") && l.contains("set_tone"))
        .unwrap();
    let v: serde_json::Value = serde_json::from_str(&lines[at]).unwrap();
    let frame = v["frame"].as_str().unwrap();
    let flipped = if &frame[40..41] == "0" { "1" } else { "0" };
    lines[at] = lines[at].replace(frame, &format!("{}{flipped}{}", &frame[..40], &frame[41..]));
    std::fs::write(&file, lines.join("\n")).unwrap();
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--dry-run"]);
    assert!(!out.status.success());
    let done = json_lines(&String::from_utf8_lossy(&out.stdout));
    let bad: Vec<&serde_json::Value> = done.iter().filter(|l| l["ok"] == false).collect();
    assert_eq!(bad.len(), 1, "{done:?}");
    assert_eq!(bad[0]["id"], 7);
    let err = bad[0]["error"].as_str().unwrap();
    // Checked against its signature before anything is sent.
    assert!(
        err.contains(&format!("line {}", at + 1)) && err.contains("not sent") && err.contains("does not open"),
        "{err}"
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("1 of 100 lamps not configured"));
    // Lamp 9's commit deleted: lamp 9 alone is not configured.
    let mut no_commit: Vec<String> = commands.lines().map(str::to_owned).collect();
    let commit = no_commit
        .iter()
        .position(|l| l.contains("\"id\":9,") && l.contains("\"commit\""))
        .unwrap();
    no_commit.remove(commit);
    std::fs::write(&file, no_commit.join("\n")).unwrap();
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--dry-run"]);
    assert!(!out.status.success());
    let done = json_lines(&String::from_utf8_lossy(&out.stdout));
    let bad: Vec<&serde_json::Value> = done.iter().filter(|l| l["ok"] == false).collect();
    assert_eq!(bad.len(), 1, "{done:?}");
    assert_eq!(bad[0]["id"], 9);
    assert!(bad[0]["error"].as_str().unwrap().contains("not a commit"), "{}", bad[0]);
    std::fs::write(&file, lines.join("\n")).unwrap();
    // --only takes one lamp, by ID or MAC.
    let mac = v["mac"].as_str().unwrap();
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--dry-run", "--only", "8"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(json_lines(&String::from_utf8_lossy(&out.stdout)).len(), 1);
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--dry-run", "--only", mac]);
    assert!(!out.status.success());
    // Over Bluetooth: this machine has no adapter (and CI no bluetoothd);
    // the error says what is missing, nothing is sent, nothing panics.
    let out = vlp(&["lamps", "send", s(&file), "--key", s(key), "--timeout", "2"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    if cfg!(feature = "ble") {
        assert!(err.contains("Bluetooth"), "{err}");
    } else {
        assert!(err.contains("--features ble"), "{err}");
    }
}

#[test]
fn a_planned_plant_is_located_with_its_lamps_identified() {
    // The seed's platform (camera, installation errors, sensor) over a
    // 10 x 10 plant planned by `vlp lamps plan`: one frame at a random
    // heading at each of 100 points.
    let dir = tempfile::tempdir().unwrap();
    plan_plant(&dir.path().join("plant.toml"), &[]);
    let scenario = scenario_on(
        dir.path(),
        "paper-grid",
        "plant.toml",
        "kind = \"grid\"\nx = [0.3, 12.8]\ny = [0.3, 12.8]\nnx = 10\nny = 10\nframes_per_point = 1\nz = 0.25\nyaw = \"random\"\n",
    );
    let out_dir = dir.path().join("out");
    let truth = simulate(s(&scenario), &out_dir);
    let lines = run_on("locate", &out_dir, frames_of(&out_dir, &truth));
    let (mut located, mut whole, mut identified) = (0, 0, 0);
    for (line, t) in lines.iter().zip(&truth) {
        if line["ok"] != true {
            continue;
        }
        located += 1;
        // A wrong identity that reached the pose would put it metres off.
        let err = (line["x"].as_f64().unwrap() - t.x).hypot(line["y"].as_f64().unwrap() - t.y);
        assert!(err < 0.2, "{}: {err:.3} m from the truth: {line}", t.image);
        let leds = line["leds"].as_array().unwrap();
        for l in t.leds.iter().filter(|l| l.complete) {
            whole += 1;
            identified += usize::from(identified_in(leds, l));
        }
    }
    eprintln!(
        "planned plant: {located} of {} located, {identified} of {whole} whole lamps identified",
        truth.len()
    );
    assert!(
        located * 100 >= 95 * truth.len(),
        "{located} of {} located",
        truth.len()
    );
    assert!(identified * 100 >= 85 * whole, "{identified} of {whole} identified");
}

#[test]
fn coded_lamps_of_a_220_lamp_plant_are_identified_from_their_frames() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("coded");
    let truth = simulate("coded-plant", &out_dir);
    let map = vlp_core::LampMap::load(out_dir.join("map.toml")).unwrap();
    assert!(map.lamps().len() >= 200);
    let camera = vlp_core::CameraInfo::load(out_dir.join("camera.yaml")).unwrap();
    let (rate, bits) = map.lamps()[0].code_params().unwrap();
    let frame_rows = vlp_lamp::code::frame_chips(bits) as f64 / (rate * camera.line_time_s);
    let lines = run_on("locate", &out_dir, frames_of(&out_dir, &truth));
    let (mut located, mut spanning, mut identified, mut wrong) = (0, 0, 0, 0);
    for (line, t) in lines.iter().zip(&truth) {
        if line["ok"] != true {
            continue;
        }
        located += 1;
        let leds = line["leds"].as_array().unwrap();
        for r in leds {
            // Every recognised lamp is where that lamp is.
            let (u, v) = (r["u"].as_f64().unwrap(), r["v"].as_f64().unwrap());
            let at = t.leds.iter().find(|l| (l.u - u).hypot(l.v - v) < l.radius_px.max(3.0));
            wrong += usize::from(at.is_some_and(|l| r["id"] != l.id));
        }
        for l in t.leds.iter().filter(|l| l.complete && 2.0 * l.radius_px >= frame_rows) {
            spanning += 1;
            identified += usize::from(identified_in(leds, l));
        }
    }
    eprintln!(
        "coded plant: {located} of {} located; {identified} of {spanning} whole lamps spanning a frame ({frame_rows:.0} rows) identified; {wrong} wrong IDs",
        truth.len()
    );
    assert_eq!(wrong, 0);
    assert!(spanning > 1000, "{spanning}");
    assert!(identified * 100 >= 99 * spanning, "{identified} of {spanning}");
    assert!(located * 100 >= 95 * truth.len());
}

#[test]
fn a_plant_of_tone_and_coded_lamps_is_located_and_tracked() {
    // 64 lamps of 0.25 m, 1.2 m apart, tone and coded in a checkerboard;
    // the robot drives across at 2 m/s with the seed's camera.
    let dir = tempfile::tempdir().unwrap();
    let mut map = String::new();
    for k in 0..64 {
        let (i, j) = (k % 16, k / 16);
        let head = format!(
            "[[lamp]]\nid = {}\nposition = [{}, {}, 2.85]\ndiameter = 0.25\n",
            k + 1,
            1.2 * f64::from(i),
            1.2 * f64::from(j)
        );
        let kind = if (i + j) % 2 == 0 {
            let t = k / 2;
            format!(
                "frequency = {}\nduty = {}\n",
                1000 + 600 * (t % 16) + 150 * j,
                [0.3, 0.5, 0.7][(t % 16) as usize % 3]
            )
        } else {
            "modulation = \"code\"\nchip_rate = 21000.0\nbits = 8\n".to_string()
        };
        map.push_str(&format!("{head}{kind}\n"));
    }
    std::fs::write(dir.path().join("map.toml"), map).unwrap();
    let scenario = scenario_on(
        dir.path(),
        "corridor",
        "map.toml",
        "kind = \"path\"\nwaypoints = [[0.5, 1.0], [17.0, 2.6]]\nz = 0.25\nspeed = 2.0\nyaw_offset = 0.0\n",
    );
    let out_dir = dir.path().join("out");
    let truth = simulate(s(&scenario), &out_dir);
    for command in ["locate", "track"] {
        let lines = run_on(command, &out_dir, frames_of(&out_dir, &truth));
        let (mut located, mut whole, mut identified) = (0, 0, 0);
        for (line, t) in lines.iter().zip(&truth) {
            if line["ok"] != true {
                continue;
            }
            located += 1;
            let err = (line["x"].as_f64().unwrap() - t.x).hypot(line["y"].as_f64().unwrap() - t.y);
            assert!(err < 0.2, "{command} {}: {err:.3} m from the truth", t.image);
            let leds = line["leds"].as_array().unwrap();
            for r in leds {
                let (u, v) = (r["u"].as_f64().unwrap(), r["v"].as_f64().unwrap());
                if let Some(l) = t.leds.iter().find(|l| (l.u - u).hypot(l.v - v) < l.radius_px) {
                    assert_eq!(r["id"], l.id, "{command} {}: a wrong ID", t.image);
                }
            }
            for l in t.leds.iter().filter(|l| l.complete) {
                whole += 1;
                identified += usize::from(identified_in(leds, l));
            }
        }
        eprintln!(
            "mixed plant, {command}: {located} of {} located, {identified} of {whole} whole lamps identified",
            truth.len()
        );
        assert!(
            located * 100 >= 95 * truth.len(),
            "{command}: {located} of {}",
            truth.len()
        );
        // `vlp track` reports only the lamps it follows between full
        // detections: fewer of them on this dense plant at 2 m/s (76 %
        // when measured), its poses as good. Every frame's lamps are
        // `vlp locate`'s measure.
        let floor = if command == "locate" { 90 } else { 50 };
        assert!(identified * 100 >= floor * whole, "{command}: {identified} of {whole}");
    }
}
