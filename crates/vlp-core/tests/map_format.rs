//! The lamp map format: each rule of the contract rejected with an error
//! that names the file, the lamp and the field; what we write we read back.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use vlp_core::{CameraInfo, FormatError, Lamp, LampMap, Modulation};

const GOOD: &str = r#"
[[lamp]]
id = 1
position = [0.13, 1.59, 2.85]
diameter = 0.15
modulation = "tone"
frequency = 2000.0
duty = 0.5
mac = "C0:4A:00:12:34:56"
name = "LED1"

[[lamp]]
id = 2
position = [1.59, 1.59, 2.85]
diameter = 0.15
frequency = 3000
duty = 0.35
hazard = "stairs ahead"
"#;

fn parse(text: &str) -> Result<LampMap, FormatError> {
    LampMap::from_toml_str(text, "plant/map.toml")
}

/// Replaces `from` by `to` in the second lamp (the one after `id = 2`).
fn second(from: &str, to: &str) -> String {
    let (a, b) = GOOD.split_once("id = 2").unwrap();
    assert!(b.contains(from), "{from}");
    format!("{a}id = 2{}", b.replacen(from, to, 1))
}

#[track_caller]
fn rejects(text: &str, field: &str, words: &[&str]) {
    let err = parse(text).expect_err("must be rejected");
    let msg = err.to_string();
    assert_eq!(err.field_name(), Some(field), "wrong field in: {msg}");
    assert!(msg.contains("plant/map.toml"), "no file in: {msg}");
    for w in words {
        assert!(msg.contains(w), "`{w}` missing in: {msg}");
    }
}

#[test]
fn a_good_map_parses() {
    let map = parse(GOOD).unwrap();
    assert_eq!(map.lamps().len(), 2);
    let l2 = map.get(2).unwrap();
    assert_eq!(
        l2.modulation,
        Modulation::Tone {
            frequency_hz: 3000.0,
            duty: 0.35
        }
    );
    assert_eq!(l2.hazard.as_deref(), Some("stairs ahead"));
    assert_eq!(map.get(1).unwrap().mac.unwrap().to_string(), "C0:4A:00:12:34:56");
}

#[test]
fn syntax_errors_name_the_file() {
    let err = parse("[[lamp]\nid = 1").unwrap_err();
    assert!(matches!(err, FormatError::Syntax { .. }));
    assert!(err.to_string().contains("plant/map.toml"));
    // The file, the place and the reason on the first line, for a log.
    let err = parse(&GOOD.replace("position = [0.13, 1.59, 2.85]", "position = [0.13, 1.59, 2.85"))
        .unwrap_err()
        .to_string();
    let first = err.lines().next().unwrap();
    assert!(
        first.starts_with("plant/map.toml: line 5, column 1: ") && first.contains("comma"),
        "{err}"
    );
}

#[test]
fn no_lamps() {
    rejects("", "lamp", &["at least one lamp"]);
    rejects("lamp = 3", "lamp", &["array"]);
}

#[test]
fn unknown_keys() {
    rejects(&format!("lamps = 1\n{GOOD}"), "lamps", &["unknown"]);
    rejects(
        &second("duty = 0.35", "duty = 0.35\nfrequncy = 3.0"),
        "frequncy",
        &["lamp #1 (id 2)", "unknown"],
    );
}

#[test]
fn missing_fields() {
    for field in ["position", "diameter", "frequency", "duty"] {
        let line = GOOD
            .split("id = 2")
            .nth(1)
            .unwrap()
            .lines()
            .find(|l| l.starts_with(field))
            .unwrap();
        rejects(&second(line, ""), field, &["lamp #1 (id 2)", "missing"]);
    }
    rejects(&GOOD.replacen("id = 2", "", 1), "id", &["lamp #1", "missing"]);
}

#[test]
fn id_rules() {
    rejects(
        &GOOD.replacen("id = 2", "id = 70000", 1),
        "id",
        &["lamp #1 (id 70000)", "65535"],
    );
    let neg = GOOD.replacen("id = 2", "id = -1", 1);
    rejects(&neg, "id", &["-1"]);
    rejects(&GOOD.replacen("id = 2", "id = 1.5", 1), "id", &["integer"]);
    rejects(
        &GOOD.replacen("id = 2", "id = 1", 1),
        "id",
        &["duplicate id 1", "lamp #0"],
    );
}

#[test]
fn position_rules() {
    rejects(
        &second("position = [1.59, 1.59, 2.85]", "position = [1.59, 2.85]"),
        "position",
        &["3 numbers"],
    );
    rejects(
        &second("position = [1.59, 1.59, 2.85]", "position = [1.59, \"a\", 2.85]"),
        "position",
        &["number"],
    );
    rejects(
        &second("position = [1.59, 1.59, 2.85]", "position = [1.59, nan, 2.85]"),
        "position",
        &["finite"],
    );
}

#[test]
fn value_ranges() {
    rejects(
        &second("diameter = 0.15", "diameter = 0.0"),
        "diameter",
        &["lamp #1 (id 2)", "out of range"],
    );
    rejects(
        &second("diameter = 0.15", "diameter = -0.2"),
        "diameter",
        &["out of range"],
    );
    rejects(
        &second("diameter = 0.15", "diameter = \"big\""),
        "diameter",
        &["number"],
    );
    // A subnormal diameter, and one smaller than an LED chip.
    rejects(
        &second("diameter = 0.15", "diameter = 1e-320"),
        "diameter",
        &["1e-320 m is out of range [0.001, 10] m"],
    );
    rejects(
        &second("diameter = 0.15", "diameter = 0.0005"),
        "diameter",
        &["out of range"],
    );
    rejects(
        &second("position = [1.59, 1.59, 2.85]", "position = [1.59, 1e-320, 2.85]"),
        "position",
        &["subnormal"],
    );
    rejects(&second("frequency = 3000", "frequency = 400"), "frequency", &["500"]);
    rejects(
        &second("frequency = 3000", "frequency = nan"),
        "frequency",
        &["NaN is not a number of hertz"],
    );
    rejects(&second("duty = 0.35", "duty = 0.1"), "duty", &["0.15", "0.85"]);
    rejects(&second("duty = 0.35", "duty = 0.9"), "duty", &["out of range"]);
    rejects(
        &second("duty = 0.35", "duty = 0.35\noff_level = 1.0"),
        "off_level",
        &["[0, 1)"],
    );
    rejects(&second("duty = 0.35", "duty = 0.35\nname = 7"), "name", &["string"]);
}

#[test]
fn modulation_rules() {
    rejects(
        &second("duty = 0.35", "duty = 0.35\nmodulation = \"manchester\""),
        "modulation",
        &["manchester", "tone"],
    );
}

#[test]
fn mac_rules() {
    rejects(
        &second("duty = 0.35", "duty = 0.35\nmac = \"C0:4A:00:12:34\""),
        "mac",
        &["MAC"],
    );
    rejects(
        &second("duty = 0.35", "duty = 0.35\nmac = \"C0:4A:00:12:34:ZZ\""),
        "mac",
        &["ZZ"],
    );
    rejects(
        &second("duty = 0.35", "duty = 0.35\nmac = \"c0:4a:00:12:34:56\""),
        "mac",
        &["duplicate MAC"],
    );
}

#[test]
fn tones_that_cannot_be_told_apart() {
    rejects(
        &second("frequency = 3000", "frequency = 2005").replace("duty = 0.35", "duty = 0.51"),
        "frequency",
        &["cannot be told apart", "id 1"],
    );
    // 2 % away in frequency, or 0.05 in duty, is a different tone.
    assert!(parse(&second("frequency = 3000", "frequency = 2040").replace("duty = 0.35", "duty = 0.5")).is_ok());
    assert!(parse(&second("frequency = 3000", "frequency = 2000").replace("duty = 0.35", "duty = 0.55")).is_ok());
}

#[test]
fn tones_too_fast_for_the_camera() {
    let map = parse(&second("frequency = 3000", "frequency = 14000")).unwrap();
    let cam = CameraInfo::new("c", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2e-5).unwrap();
    let err = map
        .check_camera(&cam, std::path::Path::new("plant/map.toml"))
        .unwrap_err();
    assert_eq!(err.field_name(), Some("frequency"));
    assert!(err.to_string().contains("id 2"), "{err}");
}

#[test]
fn files_are_named_when_they_cannot_be_read() {
    let err = LampMap::load("/nonexistent/dir/map.toml").unwrap_err();
    assert!(err.to_string().contains("/nonexistent/dir/map.toml"));
}

fn arb_lamp() -> impl Strategy<Value = Lamp> {
    (
        any::<u16>(),
        prop::array::uniform3(-1000.0f64..1000.0),
        0.01f64..2.0,
        500.0f64..13000.0,
        0.15f64..=0.85,
        prop::option::of(0.0f64..0.99),
        prop::option::of(any::<[u8; 6]>()),
        prop::option::of("[ -~]{0,20}"),
        prop::option::of("[ -~\\n\"\\\\é]{0,20}"),
    )
        .prop_map(|(id, position, diameter, f, duty, off, mac, name, hazard)| {
            let mut l = Lamp::tone(id, position, diameter, f, duty);
            l.off_level = off.unwrap_or(0.0);
            l.mac = mac.map(vlp_core::MacAddress);
            l.name = name;
            l.hazard = hazard;
            l
        })
}

proptest! {
    #[test]
    fn maps_round_trip_exactly(lamps in prop::collection::vec(arb_lamp(), 1..6)) {
        if let Ok(map) = LampMap::new(lamps) {
            let text = map.to_toml_string();
            let back = LampMap::from_toml_str(&text, "rt.toml").unwrap();
            prop_assert_eq!(&back, &map);
            prop_assert_eq!(back.to_toml_string(), text);
        }
    }
}

#[test]
fn hazards_near_a_point_nearest_first() {
    let mut stairs = Lamp::tone(1, [2.0, 0.0, 3.0], 0.15, 2000.0, 0.5);
    stairs.hazard = Some("stairs ahead".into());
    let mut pump = Lamp::tone(2, [0.0, 1.0, 3.0], 0.15, 2500.0, 0.5);
    pump.hazard = Some("large equipment".into());
    let plain = Lamp::tone(3, [0.1, 0.0, 3.0], 0.15, 3000.0, 0.5);
    let map = LampMap::new(vec![stairs, pump, plain]).unwrap();
    let near: Vec<(u16, f64)> = map
        .hazards_near([0.0, 0.0], 2.5)
        .iter()
        .map(|(l, d)| (l.id, *d))
        .collect();
    assert_eq!(near, vec![(2, 1.0), (1, 2.0)]);
    // Horizontal distance only; the plain lamp never counts.
    assert_eq!(map.hazards_near([0.0, 0.0], 1.5).len(), 1);
    assert!(map.hazards_near([10.0, 10.0], 2.5).is_empty());
}

#[test]
fn coded_lamps_parse_round_trip_and_are_checked() {
    let text = r#"
[[lamp]]
id = 200
position = [1.0, 2.0, 2.85]
diameter = 0.25
modulation = "code"
chip_rate = 21000.0
bits = 8
"#;
    let map = parse(text).unwrap();
    assert_eq!(map.lamps()[0].code_params(), Some((21000.0, 8)));
    assert_eq!(map.lamps()[0].tone_params(), None);
    assert_eq!(parse(&map.to_toml_string()).unwrap(), map);
    rejects(&text.replace("bits = 8", "bits = 7"), "bits", &["200", "7 bits"]);
    rejects(&text.replace("bits = 8", "bits = 17"), "bits", &["out of range"]);
    rejects(
        &text.replace("chip_rate = 21000.0", "chip_rate = 10.0"),
        "chip_rate",
        &["out of range"],
    );
    rejects(&format!("{text}duty = 0.5\n"), "duty", &["code"]);
    rejects(&text.replace("bits = 8\n", ""), "bits", &[]);
    // Chips narrower than 2 rows of the camera.
    let cam = CameraInfo::new("c", 2048, 1536, 1100.0, 1100.0, 1023.5, 767.5, [0.0; 5], 1.85e-5, 2e-5).unwrap();
    let fast = parse(&text.replace("21000.0", "30000.0")).unwrap();
    let e = fast
        .check_camera(&cam, std::path::Path::new("m.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("chip_rate"), "{e}");
    assert!(map.check_camera(&cam, std::path::Path::new("m.toml")).is_ok());
}
