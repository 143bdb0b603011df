//! Real lamps in the map: tolerances (map-wide and per lamp), rectangles,
//! surveyed position sigmas; each refused with the file, lamp and field, and
//! what is written read back.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use vlp_core::{FormatError, Lamp, LampMap, LampShape, Tolerance};

const MAP: &str = r#"
[tolerance]
frequency = 0.03
duty = 0.05

[[lamp]]
id = 1
position = [0.0, 0.0, 3.0]
diameter = 0.15
frequency = 2000.0
duty = 0.5
frequency_tolerance = 0.06

[[lamp]]
id = 7
shape = "rectangle"
size = [1.2, 0.15]
yaw = 0.5
position = [4.0, 1.5, 3.2]
frequency = 3000.0
duty = 0.4
position_sigma = [0.002, 0.002, 0.004]
"#;

fn parse(text: &str) -> Result<LampMap, FormatError> {
    LampMap::from_toml_str(text, "plant/map.toml")
}

#[track_caller]
fn rejects(text: &str, field: &str, words: &[&str]) {
    let msg = match parse(text) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => {
            assert_eq!(e.field_name(), Some(field), "{e}");
            e.to_string()
        }
    };
    assert!(msg.contains("plant/map.toml"), "{msg}");
    for w in words {
        assert!(msg.contains(w), "`{w}` missing in: {msg}");
    }
}

#[test]
fn tolerances_rectangles_and_sigmas_parse() {
    let map = parse(MAP).unwrap();
    assert_eq!(
        map.tolerance(),
        Tolerance {
            frequency: 0.03,
            duty: 0.05
        }
    );
    let (a, b) = (map.get(1).unwrap(), map.get(7).unwrap());
    // A lamp's own key replaces the map's; the other is the map's.
    assert_eq!(
        map.tolerance_of(a),
        Tolerance {
            frequency: 0.06,
            duty: 0.05
        }
    );
    assert_eq!(map.tolerance_of(b), map.tolerance());
    assert_eq!(
        b.shape,
        LampShape::Rectangle {
            length: 1.2,
            width: 0.15,
            yaw: 0.5
        }
    );
    // The disk of the same area stands for its size.
    let area = std::f64::consts::PI * b.diameter * b.diameter / 4.0;
    assert!((area - 1.2 * 0.15).abs() < 1e-12);
    assert!((b.extent_m() - 1.2f64.hypot(0.15)).abs() < 1e-12);
    assert_eq!(b.position_sigma, Some([0.002, 0.002, 0.004]));
}

#[test]
fn what_is_written_reads_back() {
    let map = parse(MAP).unwrap();
    let text = map.to_toml_string();
    let back = parse(&text).unwrap();
    assert_eq!(back, map, "{text}");
    // A map without the new keys writes none of them.
    let plain = LampMap::new(vec![Lamp::tone(1, [0.0, 0.0, 3.0], 0.15, 2000.0, 0.5)]).unwrap();
    let text = plain.to_toml_string();
    for key in ["tolerance", "shape", "size", "position_sigma"] {
        assert!(!text.contains(key), "{text}");
    }
}

#[test]
fn the_fingerprint_of_a_plain_map_is_unchanged_and_tolerances_change_it() {
    let lamps = vec![Lamp::tone(1, [0.0, 0.0, 3.0], 0.15, 2000.0, 0.5)];
    let plain = LampMap::new(lamps.clone()).unwrap();
    let wide = LampMap::with_tolerance(
        lamps,
        Tolerance {
            frequency: 0.05,
            duty: 0.04,
        },
    )
    .unwrap();
    assert_ne!(plain.fingerprint(), wide.fingerprint());
    // The fingerprint of a map without tolerances or rectangles is the
    // one earlier versions wrote into trained models.
    assert_eq!(plain.fingerprint(), "995242057ab725eb", "{}", plain.fingerprint());
}

#[test]
fn bands_overlap_where_both_intervals_do() {
    let map = parse(MAP).unwrap();
    let mk = |id, f, d| Lamp::tone(id, [0.0; 3], 0.1, f, d);
    // Lamp 1's band is +-6 %, the other's the map's +-3 %.
    let a = Lamp {
        frequency_tolerance: Some(0.06),
        ..mk(1, 2000.0, 0.5)
    };
    assert!(map.bands_overlap(&a, &mk(2, 2170.0, 0.5)));
    assert!(!map.bands_overlap(&a, &mk(2, 2200.0, 0.5)));
    // Duties 0.1 apart (bands of 0.05 each) just touch; 0.11 apart do not.
    assert!(map.bands_overlap(&a, &mk(2, 2000.0, 0.6)));
    assert!(!map.bands_overlap(&a, &mk(2, 2000.0, 0.61)));
}

#[test]
fn bad_tolerances_shapes_and_sigmas_are_named() {
    rejects(
        &MAP.replace("frequency = 0.03", "frequency = 0.0"),
        "tolerance.frequency",
        &["out of range"],
    );
    rejects(
        &MAP.replace("duty = 0.05", "duty = -1.0"),
        "tolerance.duty",
        &["out of range"],
    );
    rejects(
        &MAP.replace("[tolerance]", "[tolerance]\nfrquency = 0.1"),
        "frquency",
        &["[tolerance]", "unknown"],
    );
    rejects(
        &MAP.replace("frequency_tolerance = 0.06", "frequency_tolerance = 0.5"),
        "frequency_tolerance",
        &["lamp #0 (id 1)"],
    );
    rejects(
        &MAP.replace("shape = \"rectangle\"", "shape = \"triangle\""),
        "shape",
        &["triangle"],
    );
    rejects(
        &MAP.replace("size = [1.2, 0.15]", "size = [0.15, 1.2]"),
        "size",
        &["width <= length"],
    );
    rejects(
        &MAP.replace("size = [1.2, 0.15]", "size = [1.2]"),
        "size",
        &["2 numbers"],
    );
    rejects(
        &MAP.replace("size = [1.2, 0.15]", "size = [1.2, 0.15]\ndiameter = 0.2"),
        "diameter",
        &["rectangle"],
    );
    rejects(
        &MAP.replace("diameter = 0.15", "diameter = 0.15\nyaw = 1.0"),
        "yaw",
        &["disk"],
    );
    rejects(
        &MAP.replace(
            "position_sigma = [0.002, 0.002, 0.004]",
            "position_sigma = [0.002, -1.0, 0.004]",
        ),
        "position_sigma",
        &[">= 0"],
    );
}
