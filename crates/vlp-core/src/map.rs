//! The lamp map (`map.toml`, contract §3): one `[[lamp]]` table per lamp.
//!
//! Conventions: positions are metres in the world frame `map` (z up), the
//! centre of the lamp's emitting disk; `diameter` in metres; `frequency` in
//! hertz; `duty` is the fraction of each period the lamp is on.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::camera::CameraInfo;
use crate::error::{FormatError, Origin, read_text, write_text};
use crate::num::{fmt_f64, fmt_list};

/// Lowest tone frequency of the contract, in hertz.
pub const MIN_FREQUENCY_HZ: f64 = 500.0;
/// Duty-cycle range of the contract.
pub const DUTY_RANGE: (f64, f64) = (0.15, 0.85);
/// Two tones closer than this relative frequency difference *and*
/// [`CONFUSABLE_DUTY`] in duty are taken as the same tone: no camera of the
/// contract can tell them apart from one frame (a lamp spans a few stripe
/// periods, which fixes the frequency to about a percent at best).
pub const CONFUSABLE_FREQUENCY_REL: f64 = 0.005;
/// See [`CONFUSABLE_FREQUENCY_REL`].
pub const CONFUSABLE_DUTY: f64 = 0.02;

/// How a lamp's light is modulated: the LED-ID it carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Modulation {
    /// On-off square wave: on while `frac(frequency * (t - phase)) < duty`.
    Tone {
        /// Hertz.
        frequency_hz: f64,
        /// Fraction of the period the lamp is on, in [`DUTY_RANGE`].
        duty: f64,
    },
    /// Coded OOK frames ("OOK-1", `docs/lamp-protocol.md` §5): a repeating
    /// frame of on/off chips that spells the lamp's ID in `bits` bits
    /// (preamble, Manchester-coded ID and CRC-4), for plants with more
    /// lamps than tones.
    Code {
        /// Chips per second.
        chip_rate_hz: f64,
        /// ID bits in the frame (1 to [`MAX_CODE_BITS`]); the ID must fit.
        bits: u32,
    },
}

/// The most ID bits of a coded lamp's frame.
pub const MAX_CODE_BITS: u32 = 16;
/// The lowest chip rate of a coded lamp, chips per second.
pub const MIN_CHIP_RATE_HZ: f64 = 1000.0;

impl Modulation {
    /// The name used in the map file.
    pub fn kind(&self) -> &'static str {
        match self {
            Modulation::Tone { .. } => "tone",
            Modulation::Code { .. } => "code",
        }
    }
}

/// A BLE MAC address, written `C0:4A:00:12:34:56`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MacAddress(pub [u8; 6]);

impl std::str::FromStr for MacAddress {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parts: Vec<&str> = s.split(':').collect();
        if parts.len() != 6 {
            return Err(format!("`{s}` is not a MAC address (six hex bytes separated by `:`)"));
        }
        let mut bytes = [0u8; 6];
        for (b, p) in bytes.iter_mut().zip(&parts) {
            if p.len() != 2 {
                return Err(format!("`{s}` is not a MAC address (byte `{p}`)"));
            }
            *b = u8::from_str_radix(p, 16).map_err(|_| format!("`{s}` is not a MAC address (byte `{p}`)"))?;
        }
        Ok(Self(bytes))
    }
}

impl std::fmt::Display for MacAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let b = self.0;
        write!(
            f,
            "{:02X}:{:02X}:{:02X}:{:02X}:{:02X}:{:02X}",
            b[0], b[1], b[2], b[3], b[4], b[5]
        )
    }
}

/// One lamp of the map.
#[derive(Debug, Clone, PartialEq)]
pub struct Lamp {
    /// The LED-ID, unique in the map.
    pub id: u16,
    /// Centre of the emitting disk, metres, world frame.
    pub position: [f64; 3],
    /// Diameter of the disk, metres.
    pub diameter: f64,
    /// The signal it sends.
    pub modulation: Modulation,
    /// Intensity while "off", as a fraction of "on" (0 = fully off).
    pub off_level: f64,
    /// BLE MAC address of the lamp's controller.
    pub mac: Option<MacAddress>,
    /// A human name.
    pub name: Option<String>,
    /// A warning the lamp stands for (stairs, large equipment...).
    pub hazard: Option<String>,
}

impl Lamp {
    /// A tone lamp with the defaults of the contract for the optional fields.
    pub fn tone(id: u16, position: [f64; 3], diameter: f64, frequency_hz: f64, duty: f64) -> Self {
        Self {
            id,
            position,
            diameter,
            modulation: Modulation::Tone { frequency_hz, duty },
            off_level: 0.0,
            mac: None,
            name: None,
            hazard: None,
        }
    }

    /// A coded lamp (OOK-1 frames of its ID) with the contract's defaults
    /// for the optional fields.
    pub fn coded(id: u16, position: [f64; 3], diameter: f64, chip_rate_hz: f64, bits: u32) -> Self {
        Self {
            modulation: Modulation::Code { chip_rate_hz, bits },
            ..Self::tone(id, position, diameter, 0.0, 0.0)
        }
    }

    /// `(frequency_hz, duty)` of a tone lamp; `None` for a coded one.
    pub fn tone_params(&self) -> Option<(f64, f64)> {
        match self.modulation {
            Modulation::Tone { frequency_hz, duty } => Some((frequency_hz, duty)),
            Modulation::Code { .. } => None,
        }
    }

    /// `(chip_rate_hz, bits)` of a coded lamp; `None` for a tone.
    pub fn code_params(&self) -> Option<(f64, u32)> {
        match self.modulation {
            Modulation::Code { chip_rate_hz, bits } => Some((chip_rate_hz, bits)),
            Modulation::Tone { .. } => None,
        }
    }

    fn label(index: usize, id: Option<i64>) -> String {
        match id {
            Some(id) => format!("lamp #{index} (id {id})"),
            None => format!("lamp #{index}"),
        }
    }
}

/// A validated lamp map: unique ids, MACs and tones, every value in range.
#[derive(Debug, Clone, PartialEq)]
pub struct LampMap {
    lamps: Vec<Lamp>,
}

impl LampMap {
    /// Validates a list of lamps (the same rules as for a file).
    pub fn new(lamps: Vec<Lamp>) -> Result<Self, FormatError> {
        Self::validated(lamps, &Origin::file("<map>"))
    }

    /// The lamps, in file order.
    pub fn lamps(&self) -> &[Lamp] {
        &self.lamps
    }

    /// The lamp with this id.
    pub fn get(&self, id: u16) -> Option<&Lamp> {
        self.lamps.iter().find(|l| l.id == id)
    }

    /// The lamps with a hazard note within `radius_m` of `xy` (world
    /// x, y; the distance is horizontal, to the point under the lamp),
    /// nearest first.
    pub fn hazards_near(&self, xy: [f64; 2], radius_m: f64) -> Vec<(&Lamp, f64)> {
        let mut near: Vec<(&Lamp, f64)> = self
            .lamps
            .iter()
            .filter(|l| l.hazard.is_some())
            .map(|l| (l, (l.position[0] - xy[0]).hypot(l.position[1] - xy[1])))
            .filter(|(_, d)| *d <= radius_m)
            .collect();
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        near
    }

    /// A fingerprint of what recognition depends on: every lamp's ID,
    /// position, diameter, modulation and off level, in file order (FNV-1a,
    /// 64 bits, hex). Names, MACs and hazard notes do not change it. A
    /// model trained for a map records it, so that one trained for another
    /// map is refused.
    pub fn fingerprint(&self) -> String {
        let mut text = String::new();
        for l in &self.lamps {
            let (f, d) = match l.modulation {
                Modulation::Tone { frequency_hz, duty } => (frequency_hz, duty),
                Modulation::Code { chip_rate_hz, bits } => (chip_rate_hz, f64::from(bits)),
            };
            text.push_str(&format!(
                "{}|{:?}|{:?}|{}|{:?}|{:?}|{:?};",
                l.id,
                l.position,
                l.diameter,
                l.modulation.kind(),
                f,
                d,
                l.off_level
            ));
        }
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in text.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }

    /// Reads and validates a map file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, FormatError> {
        let path = path.as_ref();
        Self::from_toml_str(&read_text(path)?, path)
    }

    /// Writes the map file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), FormatError> {
        write_text(path.as_ref(), &self.to_toml_string())
    }

    /// Parses and validates map text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: impl AsRef<Path>) -> Result<Self, FormatError> {
        let origin = Origin::file(file);
        let table: toml::Table = toml::from_str(text).map_err(|e| FormatError::Syntax {
            origin: origin.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        for key in table.keys() {
            if key != "lamp" {
                return Err(FormatError::field(
                    &origin,
                    key,
                    "unknown top-level key (a map has only `[[lamp]]` tables)",
                ));
            }
        }
        Self::from_toml_table(&table, &origin)
    }

    /// Reads the `[[lamp]]` tables of a parsed TOML document (a map file,
    /// or another file that embeds a map, such as a scenario).
    pub fn from_toml_table(table: &toml::Table, origin: &Origin) -> Result<Self, FormatError> {
        let Some(list) = table.get("lamp") else {
            return Err(FormatError::field(
                origin,
                "lamp",
                "no `[[lamp]]` table: a map needs at least one lamp",
            ));
        };
        let Some(list) = list.as_array() else {
            return Err(FormatError::field(
                origin,
                "lamp",
                "must be an array of tables (`[[lamp]]`)",
            ));
        };
        let mut lamps = Vec::with_capacity(list.len());
        for (index, value) in list.iter().enumerate() {
            let Some(t) = value.as_table() else {
                return Err(FormatError::field(
                    &origin.item(Lamp::label(index, None)),
                    "lamp",
                    "must be a table",
                ));
            };
            lamps.push(parse_lamp(t, index, origin)?);
        }
        Self::validated(lamps, origin)
    }

    /// The map as TOML text, in the layout of the contract.
    pub fn to_toml_string(&self) -> String {
        let mut s = String::new();
        for (i, lamp) in self.lamps.iter().enumerate() {
            if i > 0 {
                s.push('\n');
            }
            s.push_str("[[lamp]]\n");
            let _ = writeln!(s, "id = {}", lamp.id);
            let _ = writeln!(s, "position = {}", fmt_list(&lamp.position));
            let _ = writeln!(s, "diameter = {}", fmt_f64(lamp.diameter));
            let _ = writeln!(s, "modulation = \"{}\"", lamp.modulation.kind());
            match lamp.modulation {
                Modulation::Tone { frequency_hz, duty } => {
                    let _ = writeln!(s, "frequency = {}", fmt_f64(frequency_hz));
                    let _ = writeln!(s, "duty = {}", fmt_f64(duty));
                }
                Modulation::Code { chip_rate_hz, bits } => {
                    let _ = writeln!(s, "chip_rate = {}", fmt_f64(chip_rate_hz));
                    let _ = writeln!(s, "bits = {bits}");
                }
            }
            if lamp.off_level != 0.0 {
                let _ = writeln!(s, "off_level = {}", fmt_f64(lamp.off_level));
            }
            if let Some(mac) = lamp.mac {
                let _ = writeln!(s, "mac = \"{mac}\"");
            }
            if let Some(name) = &lamp.name {
                let _ = writeln!(s, "name = {}", toml_string(name));
            }
            if let Some(hazard) = &lamp.hazard {
                let _ = writeln!(s, "hazard = {}", toml_string(hazard));
            }
        }
        s
    }

    /// Checks the map against a camera: every tone must give a stripe period
    /// of at least 4 rows (`frequency <= 1 / (4 * line_time)`, contract §2),
    /// every coded lamp's chips at least 2 rows.
    pub fn check_camera(&self, camera: &CameraInfo, map_file: &Path) -> Result<(), FormatError> {
        let max_hz = camera.max_tone_frequency_hz();
        let origin = Origin::file(map_file);
        for (index, lamp) in self.lamps.iter().enumerate() {
            if let Some((rate, _)) = lamp.code_params()
                && rate > 2.0 * max_hz
            {
                return Err(FormatError::field(
                    &origin.item(Lamp::label(index, Some(i64::from(lamp.id)))),
                    "chip_rate",
                    format!(
                        "{rate} chips/s is above 1/(2*line_time) = {:.1} of the camera (chips narrower than 2 rows)",
                        2.0 * max_hz
                    ),
                ));
            }
            let Some((f, _)) = lamp.tone_params() else { continue };
            if f > max_hz {
                return Err(FormatError::field(
                    &origin.item(Lamp::label(index, Some(i64::from(lamp.id)))),
                    "frequency",
                    format!(
                        "{f} Hz is above 1/(4*line_time) = {max_hz:.1} Hz of the camera (stripes narrower than 4 rows)"
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validated(lamps: Vec<Lamp>, origin: &Origin) -> Result<Self, FormatError> {
        if lamps.is_empty() {
            return Err(FormatError::field(origin, "lamp", "a map needs at least one lamp"));
        }
        let mut ids: HashMap<u16, usize> = HashMap::new();
        let mut macs: HashMap<MacAddress, usize> = HashMap::new();
        for (index, lamp) in lamps.iter().enumerate() {
            let here = origin.item(Lamp::label(index, Some(i64::from(lamp.id))));
            validate_lamp(lamp, &here)?;
            if let Some(first) = ids.insert(lamp.id, index) {
                return Err(FormatError::field(
                    &here,
                    "id",
                    format!("duplicate id {} (also lamp #{first})", lamp.id),
                ));
            }
            if let Some(mac) = lamp.mac
                && let Some(first) = macs.insert(mac, index)
            {
                return Err(FormatError::field(
                    &here,
                    "mac",
                    format!("duplicate MAC {mac} (also lamp #{first})"),
                ));
            }
            for (j, other) in lamps[..index].iter().enumerate() {
                let (Some((f1, d1)), Some((f2, d2))) = (lamp.tone_params(), other.tone_params()) else {
                    continue;
                };
                if (f1 - f2).abs() <= CONFUSABLE_FREQUENCY_REL * f1.max(f2) && (d1 - d2).abs() < CONFUSABLE_DUTY {
                    return Err(FormatError::field(
                        &here,
                        "frequency",
                        format!(
                            "tone ({f1} Hz, duty {d1}) cannot be told apart from lamp #{j} (id {}) ({f2} Hz, duty {d2})",
                            other.id
                        ),
                    ));
                }
            }
        }
        Ok(Self { lamps })
    }
}

fn validate_lamp(lamp: &Lamp, here: &Origin) -> Result<(), FormatError> {
    if lamp.position.iter().any(|v| !v.is_finite()) {
        return Err(FormatError::field(here, "position", "values must be finite"));
    }
    if !(lamp.diameter.is_finite() && lamp.diameter > 0.0 && lamp.diameter <= 10.0) {
        return Err(FormatError::field(
            here,
            "diameter",
            format!("{} m is out of range (0, 10] m", lamp.diameter),
        ));
    }
    if !(lamp.off_level.is_finite() && (0.0..1.0).contains(&lamp.off_level)) {
        return Err(FormatError::field(
            here,
            "off_level",
            format!("{} is out of range [0, 1)", lamp.off_level),
        ));
    }
    match lamp.modulation {
        Modulation::Tone { frequency_hz, duty } => {
            if !(frequency_hz.is_finite() && frequency_hz >= MIN_FREQUENCY_HZ) {
                return Err(FormatError::field(
                    here,
                    "frequency",
                    format!("{frequency_hz} Hz is below the contract's {MIN_FREQUENCY_HZ} Hz"),
                ));
            }
            if !(duty.is_finite() && duty >= DUTY_RANGE.0 && duty <= DUTY_RANGE.1) {
                return Err(FormatError::field(
                    here,
                    "duty",
                    format!("{duty} is out of range [{}, {}]", DUTY_RANGE.0, DUTY_RANGE.1),
                ));
            }
        }
        Modulation::Code { chip_rate_hz, bits } => {
            if !(chip_rate_hz.is_finite() && (MIN_CHIP_RATE_HZ..=1e6).contains(&chip_rate_hz)) {
                return Err(FormatError::field(
                    here,
                    "chip_rate",
                    format!("{chip_rate_hz} chips/s is out of range [{MIN_CHIP_RATE_HZ}, 1e6]"),
                ));
            }
            if !(1..=MAX_CODE_BITS).contains(&bits) {
                return Err(FormatError::field(
                    here,
                    "bits",
                    format!("{bits} is out of range 1..={MAX_CODE_BITS}"),
                ));
            }
            if u32::from(lamp.id) >> bits != 0 {
                return Err(FormatError::field(
                    here,
                    "bits",
                    format!("id {} does not fit {bits} bits (the frame spells the id)", lamp.id),
                ));
            }
        }
    }
    Ok(())
}

const LAMP_KEYS: [&str; 12] = [
    "id",
    "position",
    "diameter",
    "modulation",
    "frequency",
    "duty",
    "chip_rate",
    "bits",
    "off_level",
    "mac",
    "name",
    "hazard",
];

fn parse_lamp(t: &toml::Table, index: usize, file: &Origin) -> Result<Lamp, FormatError> {
    let raw_id = t.get("id").and_then(toml::Value::as_integer);
    let here = file.item(Lamp::label(index, raw_id));
    let fields = Fields { t, origin: &here };
    for key in t.keys() {
        if !LAMP_KEYS.contains(&key.as_str()) {
            return Err(FormatError::field(
                &here,
                key,
                format!("unknown field (known: {})", LAMP_KEYS.join(", ")),
            ));
        }
    }
    let id = fields.integer("id")?;
    let id =
        u16::try_from(id).map_err(|_| FormatError::field(&here, "id", format!("{id} is out of range 0..=65535")))?;
    let position = fields.vec3("position")?;
    let diameter = fields.float("diameter")?;
    let kind = fields.opt_string("modulation")?.unwrap_or_else(|| "tone".into());
    let modulation = match kind.as_str() {
        "tone" => Modulation::Tone {
            frequency_hz: fields.float("frequency")?,
            duty: fields.float("duty")?,
        },
        "code" => {
            let bits = fields.integer("bits")?;
            Modulation::Code {
                chip_rate_hz: fields.float("chip_rate")?,
                bits: u32::try_from(bits)
                    .map_err(|_| FormatError::field(&here, "bits", format!("{bits} is out of range 1..=16")))?,
            }
        }
        other => {
            return Err(FormatError::field(
                &here,
                "modulation",
                format!("unknown modulation `{other}` (supported: \"tone\", \"code\")"),
            ));
        }
    };
    // A key of the other kind is a mistake, not something to ignore.
    let foreign: &[&str] = match modulation {
        Modulation::Tone { .. } => &["chip_rate", "bits"],
        Modulation::Code { .. } => &["frequency", "duty"],
    };
    if let Some(&key) = foreign.iter().find(|k| t.contains_key(**k)) {
        return Err(FormatError::field(
            &here,
            key,
            format!("not a field of a `{}` lamp", modulation.kind()),
        ));
    }
    let off_level = fields.opt_float("off_level")?.unwrap_or(0.0);
    let mac = match fields.opt_string("mac")? {
        None => None,
        Some(s) => Some(
            s.parse::<MacAddress>()
                .map_err(|m| FormatError::field(&here, "mac", m))?,
        ),
    };
    Ok(Lamp {
        id,
        position,
        diameter,
        modulation,
        off_level,
        mac,
        name: fields.opt_string("name")?,
        hazard: fields.opt_string("hazard")?,
    })
}

/// Typed access to the fields of one TOML table, with errors that name them.
struct Fields<'a> {
    t: &'a toml::Table,
    origin: &'a Origin,
}

impl Fields<'_> {
    fn get(&self, key: &str) -> Result<&toml::Value, FormatError> {
        self.t
            .get(key)
            .ok_or_else(|| FormatError::field(self.origin, key, "missing"))
    }

    fn integer(&self, key: &str) -> Result<i64, FormatError> {
        self.get(key)?
            .as_integer()
            .ok_or_else(|| FormatError::field(self.origin, key, "must be an integer"))
    }

    fn number(&self, key: &str, v: &toml::Value) -> Result<f64, FormatError> {
        match v {
            toml::Value::Float(x) => Ok(*x),
            toml::Value::Integer(i) => Ok(*i as f64),
            _ => Err(FormatError::field(self.origin, key, "must be a number")),
        }
    }

    fn float(&self, key: &str) -> Result<f64, FormatError> {
        let v = self.get(key)?;
        self.number(key, v)
    }

    fn opt_float(&self, key: &str) -> Result<Option<f64>, FormatError> {
        self.t.get(key).map(|v| self.number(key, v)).transpose()
    }

    fn vec3(&self, key: &str) -> Result<[f64; 3], FormatError> {
        let v = self.get(key)?;
        let arr = v
            .as_array()
            .filter(|a| a.len() == 3)
            .ok_or_else(|| FormatError::field(self.origin, key, "must be an array of 3 numbers [x, y, z]"))?;
        let mut out = [0.0; 3];
        for (o, item) in out.iter_mut().zip(arr) {
            *o = self.number(key, item)?;
        }
        Ok(out)
    }

    fn opt_string(&self, key: &str) -> Result<Option<String>, FormatError> {
        match self.t.get(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s.clone())),
            Some(_) => Err(FormatError::field(self.origin, key, "must be a string")),
        }
    }
}

/// A TOML basic string with the escapes it needs.
fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}
