//! The registry tools on whole maps: a planned plant passes the check, the
//! check finds what it must, and the commissioning commands configure
//! each lamp's firmware to the map.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use vlp_core::{CameraInfo, Lamp, LampMap, MacAddress};
use vlp_lamp::protocol::REPLY_MAX;
use vlp_lamp::{Boot, Lamp as Firmware, Modulation, STORE_LEN, Timer, lamp_key};
use vlp_registry::{CheckConfig, Hazard, PlanConfig, Severity, Viewing, check, commission, plan};

fn seed_camera() -> CameraInfo {
    CameraInfo::new(
        "ub300", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2.0e-5,
    )
    .unwrap()
}

fn config(height: f64) -> CheckConfig {
    CheckConfig {
        viewing: Viewing::new(&seed_camera(), height),
        timer: Timer::BLE_SOC,
        hazards: Vec::new(),
    }
}

fn grid(n: usize, spacing: f64, z: f64) -> Vec<[f64; 3]> {
    (0..n * n)
        .map(|k| [(k % n) as f64 * spacing, (k / n) as f64 * spacing, z])
        .collect()
}

fn errors(map: &LampMap, cfg: &CheckConfig) -> Vec<String> {
    check(map, cfg)
        .into_iter()
        .filter(|f| f.severity == Severity::Error)
        .map(|f| f.message)
        .collect()
}

#[test]
fn a_planned_ten_by_ten_plant_passes_the_check_for_the_seeds_camera() {
    for spacing in [1.0, 1.2, 1.46, 2.2, 3.0] {
        let cfg = config(0.0);
        let planned = plan(&grid(10, spacing, 2.85), &PlanConfig::new(cfg.viewing));
        eprintln!("{spacing} m: {planned:?}", planned = planned.as_ref().map(|p| &p.1));
        // A plan is made, or refused with the reason; never a map that
        // fails the check. From 1.2 m on (68 to 86 lamps in view at most)
        // the camera's tones suffice.
        let Ok((map, report)) = planned else {
            assert!(spacing < 1.2, "{spacing} m: {planned:?}");
            continue;
        };
        assert_eq!(map.lamps().len(), 100);
        assert!(report.min_covisible_separation >= 1.0, "{report:?}");
        let e = errors(&map, &cfg);
        assert!(e.is_empty(), "{spacing} m: {e:#?}");
        eprintln!("{spacing} m: {report:?}");
    }
}

#[test]
fn too_many_lamps_in_view_for_the_tones_is_refused_not_planned_badly() {
    // 0.05 m lamps at 6 m: 9 rows each, a handful of tones, 400 lamps.
    let cfg = config(0.0);
    let mut p = PlanConfig::new(cfg.viewing);
    p.diameter_m = 0.05;
    let e = plan(&grid(20, 0.3, 6.0), &p).unwrap_err();
    assert!(e.to_string().contains("tones"), "{e}");
}

#[test]
fn the_check_finds_confusable_tones_merging_lamps_and_missing_warnings() {
    let cfg = config(0.25);
    let lamp = |id: u16, x: f64, f: f64, d: f64| {
        let mut l = Lamp::tone(id, [x, 0.0, 2.85], 0.15, f, d);
        l.mac = Some(MacAddress([0xC0, 0x4A, 0, 0, 0, id as u8]));
        l
    };
    // 1 and 2: 1.5 m apart, 100 Hz apart, same duty -> confusable.
    // 3: far away (60 m) with 1's tone nearly: not in one frame with 1.
    let map = LampMap::new(vec![
        lamp(1, 0.0, 3000.0, 0.5),
        lamp(2, 1.5, 3100.0, 0.5),
        lamp(3, 60.0, 3050.0, 0.3),
    ])
    .unwrap();
    let f = check(&map, &cfg);
    let confusable: Vec<_> = f.iter().filter(|f| f.kind == "confusable").collect();
    assert_eq!(confusable.len(), 1, "{f:#?}");
    assert_eq!(confusable[0].lamps, [1, 2]);
    // Far apart in tone: fine.
    let ok = LampMap::new(vec![lamp(1, 0.0, 3000.0, 0.5), lamp(2, 1.5, 5000.0, 0.5)]).unwrap();
    assert!(errors(&ok, &cfg).is_empty(), "{:#?}", check(&ok, &cfg));
    // 0.17 m apart: the images touch.
    let close = LampMap::new(vec![lamp(1, 0.0, 3000.0, 0.5), lamp(2, 0.17, 6000.0, 0.5)]).unwrap();
    assert!(check(&close, &cfg).iter().any(|f| f.kind == "merge"));
    // Above the band (1/(4 line_time) = 13.5 kHz).
    let high = LampMap::new(vec![lamp(1, 0.0, 14_000.0, 0.5)]).unwrap();
    assert!(check(&high, &cfg).iter().any(|f| f.kind == "band"));
    // A declared hazard: an error until a lamp near it carries a note.
    let stairs = Hazard {
        name: "stairs".into(),
        position: [1.4, 0.3],
        radius_m: 1.0,
    };
    let cfg = CheckConfig {
        hazards: vec![stairs],
        ..cfg
    };
    let f = check(&ok, &cfg);
    let h: Vec<_> = f.iter().filter(|f| f.kind == "hazard").collect();
    assert_eq!(h.len(), 1);
    assert!(h[0].message.contains("nearest lamp: 2"), "{}", h[0].message);
    let mut lamps = ok.lamps().to_vec();
    lamps[1].hazard = Some("stairs ahead".into());
    assert!(errors(&LampMap::new(lamps).unwrap(), &cfg).is_empty());
}

#[test]
fn commissioning_commands_configure_each_lamps_firmware_to_the_map() {
    let key = [0x5a; 32];
    let mut lamps: Vec<Lamp> = (1..=3u16)
        .map(|id| {
            let mut l = Lamp::tone(id, [f64::from(id), 0.5, 2.85], 0.15, 1000.0 * f64::from(id + 1), 0.4);
            l.mac = Some(MacAddress([0xC0, 0x4A, 0, 0, 0, id as u8]));
            l
        })
        .collect();
    lamps[2].hazard = Some("large machine".into());
    let map = LampMap::new(lamps).unwrap();
    let all = commission(&map, &key, &Timer::BLE_SOC, 1_000).unwrap();
    assert_eq!(all.len(), 3);
    for (cmds, l) in all.iter().zip(map.lamps()) {
        let mac = l.mac.unwrap().0;
        let boot = Boot::load(&[0xff; STORE_LEN], &[0xff; STORE_LEN], &Timer::BLE_SOC);
        let mut fw = Firmware::new(lamp_key(&key, mac), mac, Timer::BLE_SOC, &boot);
        let mut stored = None;
        for (_, what, frame) in &cmds.frames {
            let mut reply = [0u8; REPLY_MAX];
            let out = fw.handle(frame, &mut reply);
            assert!(out.result.is_ok(), "lamp {}: {what}: {:?}", l.id, out.result);
            stored = stored.or(out.persist);
        }
        let a = fw.active();
        assert_eq!(a.led_id, l.id);
        let Modulation::Tone(t) = a.modulation else { panic!() };
        assert!((t.frequency_hz() - l.tone_params().unwrap().0).abs() < 1e-9);
        assert_eq!(a.position_mm, [i32::from(l.id) * 1000, 500, 2850]);
        assert_eq!(a.hazard.as_str(), l.hazard.as_deref().unwrap_or(""));
        assert!(stored.is_some());
        // Another lamp's commands do nothing to this one.
        let other = &all[(usize::from(l.id)) % 3];
        let mut reply = [0u8; REPLY_MAX];
        assert!(fw.handle(&other.frames[0].2, &mut reply).result.is_err());
    }
    // A lamp without a MAC cannot be commissioned.
    let nomac = LampMap::new(vec![Lamp::tone(9, [0.0; 3], 0.15, 2000.0, 0.5)]).unwrap();
    assert!(commission(&nomac, &key, &Timer::BLE_SOC, 1).is_err());
}

#[test]
fn a_coded_lamp_is_commissioned_and_its_firmware_sends_its_frame() {
    let key = [0x11; 32];
    let mut l = Lamp::coded(77, [1.0, 2.0, 2.85], 0.25, 21_000.0, 8);
    l.mac = Some(MacAddress([0xC0, 0x4A, 0, 0, 1, 77]));
    let map = LampMap::new(vec![l]).unwrap();
    let cmds = commission(&map, &key, &Timer::BLE_SOC, 5).unwrap();
    assert_eq!(cmds[0].frames[1].1, "set_code");
    let rate = cmds[0].chip_rate_hz.unwrap();
    assert!((rate - 21_000.0).abs() < 21_000.0 * 2e-3, "{rate}");
    let mac = [0xC0, 0x4A, 0, 0, 1, 77];
    let boot = Boot::load(&[], &[], &Timer::BLE_SOC);
    let mut fw = Firmware::new(lamp_key(&key, mac), mac, Timer::BLE_SOC, &boot);
    for (_, what, frame) in &cmds[0].frames {
        let mut reply = [0u8; REPLY_MAX];
        let out = fw.handle(frame, &mut reply);
        assert!(out.result.is_ok(), "{what}: {:?}", out.result);
    }
    // The LED's schedule is the frame of ID 77, chip by chip.
    let s = fw.schedule().unwrap();
    let chips = vlp_lamp::code::CodeFrame::new(77, 8).unwrap();
    let per_chip = s.period_ticks() / chips.chips().len() as u32;
    for (i, &c) in chips.chips().iter().enumerate() {
        assert_eq!(s.level_at(u64::from(i as u32 * per_chip + per_chip / 2)), c, "chip {i}");
    }
    // A code too short for the ID is refused at commit, leaving the lamp as it was.
    let mut fw2 = Firmware::new(lamp_key(&key, mac), mac, Timer::BLE_SOC, &boot);
    let k = lamp_key(&key, mac);
    let mut buf = [0u8; vlp_lamp::protocol::COMMAND_MAX];
    let mut reply = [0u8; REPLY_MAX];
    for (c, cmd) in [
        vlp_lamp::Command::SetId(300),
        vlp_lamp::Command::SetCode(vlp_lamp::Code {
            chip_rate_hz: 21_000,
            bits: 8,
        }),
    ]
    .into_iter()
    .enumerate()
    {
        let n = vlp_lamp::encode_command(&k, mac, 10 + c as u64, &cmd, &mut buf);
        assert!(fw2.handle(&buf[..n], &mut reply).result.is_ok());
    }
    let n = vlp_lamp::encode_command(&k, mac, 20, &vlp_lamp::Command::Commit, &mut buf);
    assert_eq!(
        fw2.handle(&buf[..n], &mut reply).result,
        Err(vlp_lamp::ProtocolError::OutOfRange("bits"))
    );
    assert_eq!(fw2.active().modulation, Modulation::Steady);
}
