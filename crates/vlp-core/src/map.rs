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
use crate::num::{fmt_f64, fmt_list, plain};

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

/// How far a real lamp's tone may be from the map's (contract §2, §3):
/// the frequency relative to the nominal one, the duty absolute.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    /// `|f_real - f| <= frequency * f`.
    pub frequency: f64,
    /// `|d_real - d| <= duty`.
    pub duty: f64,
}

impl Tolerance {
    /// The contract's default: 1 % in frequency, 0.04 in duty.
    pub const DEFAULT: Tolerance = Tolerance {
        frequency: 0.01,
        duty: 0.04,
    };
    /// The widest relative frequency tolerance a map may declare.
    pub const MAX_FREQUENCY: f64 = 0.25;
    /// The widest duty tolerance a map may declare.
    pub const MAX_DUTY: f64 = 0.3;
}

impl Default for Tolerance {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The outline of a lamp's emitting surface, facing straight down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LampShape {
    /// A disk of the lamp's `diameter`.
    Disk,
    /// A rectangle (a panel or a linear fixture).
    Rectangle {
        /// Along its length axis, metres.
        length: f64,
        /// Across it, metres (at most the length).
        width: f64,
        /// The length axis from world +x, about +z, radians.
        yaw: f64,
    },
}

impl LampShape {
    /// The name used in the map file.
    pub fn kind(&self) -> &'static str {
        match self {
            LampShape::Disk => "disk",
            LampShape::Rectangle { .. } => "rectangle",
        }
    }
}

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
    /// Centre of the emitting surface, metres, world frame.
    pub position: [f64; 3],
    /// Diameter of the disk, metres. For a rectangle, that of the disk of
    /// the same area: what the size of its image says of its distance.
    pub diameter: f64,
    /// Disk or rectangle.
    pub shape: LampShape,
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
    /// This lamp's own relative frequency tolerance (the map's where
    /// `None`).
    pub frequency_tolerance: Option<f64>,
    /// This lamp's own duty tolerance (the map's where `None`).
    pub duty_tolerance: Option<f64>,
    /// Standard deviation of the position, metres `[x, y, z]` (a surveyed
    /// map's; `None` where not known).
    pub position_sigma: Option<[f64; 3]>,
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
            shape: LampShape::Disk,
            frequency_tolerance: None,
            duty_tolerance: None,
            position_sigma: None,
        }
    }

    /// A rectangular tone lamp (`length` x `width` metres, its length axis
    /// at `yaw` from world +x) with the contract's defaults.
    pub fn rectangle(id: u16, position: [f64; 3], size: [f64; 2], yaw: f64, frequency_hz: f64, duty: f64) -> Self {
        Self {
            shape: LampShape::Rectangle {
                length: size[0],
                width: size[1],
                yaw,
            },
            ..Self::tone(id, position, equal_area_diameter(size), frequency_hz, duty)
        }
    }

    /// The largest extent of the emitting surface, metres: the diameter of
    /// a disk, the diagonal of a rectangle.
    pub fn extent_m(&self) -> f64 {
        match self.shape {
            LampShape::Disk => self.diameter,
            LampShape::Rectangle { length, width, .. } => length.hypot(width),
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
    /// The tolerance of every lamp that does not declare its own.
    tolerance: Tolerance,
}

impl LampMap {
    /// Validates a list of lamps (the same rules as for a file).
    pub fn new(lamps: Vec<Lamp>) -> Result<Self, FormatError> {
        Self::validated(lamps, Tolerance::DEFAULT, &Origin::file("<map>"))
    }

    /// Validates a list of lamps with a map-wide tone tolerance.
    pub fn with_tolerance(lamps: Vec<Lamp>, tolerance: Tolerance) -> Result<Self, FormatError> {
        Self::validated(lamps, tolerance, &Origin::file("<map>"))
    }

    /// The map-wide tone tolerance (`[tolerance]`, or the contract's default).
    pub fn tolerance(&self) -> Tolerance {
        self.tolerance
    }

    /// The tone tolerance of one lamp: its own keys, the map's for the
    /// others.
    pub fn tolerance_of(&self, lamp: &Lamp) -> Tolerance {
        Tolerance {
            frequency: lamp.frequency_tolerance.unwrap_or(self.tolerance.frequency),
            duty: lamp.duty_tolerance.unwrap_or(self.tolerance.duty),
        }
    }

    /// Whether two tone lamps' tolerance bands overlap (contract §2: lamps
    /// seen together that cannot be told apart); `false` for coded lamps.
    pub fn bands_overlap(&self, a: &Lamp, b: &Lamp) -> bool {
        let (Some((fa, da)), Some((fb, db))) = (a.tone_params(), b.tone_params()) else {
            return false;
        };
        let (ta, tb) = (self.tolerance_of(a), self.tolerance_of(b));
        (fa - fb).abs() <= ta.frequency * fa + tb.frequency * fb && (da - db).abs() <= ta.duty + tb.duty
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
            // Written only where set, so that the fingerprints of maps
            // without them stay as they were.
            if let LampShape::Rectangle { length, width, yaw } = l.shape {
                text.push_str(&format!("rect|{length:?}|{width:?}|{yaw:?};"));
            }
            if l.frequency_tolerance.is_some() || l.duty_tolerance.is_some() {
                text.push_str(&format!("tol|{:?}|{:?};", l.frequency_tolerance, l.duty_tolerance));
            }
        }
        if self.tolerance != Tolerance::DEFAULT {
            text.push_str(&format!(
                "tolerance|{:?}|{:?};",
                self.tolerance.frequency, self.tolerance.duty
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
            message: toml_message(text, &e),
        })?;
        for key in table.keys() {
            if key != "lamp" && key != "tolerance" {
                return Err(FormatError::field(
                    &origin,
                    key,
                    "unknown top-level key (a map has `[tolerance]` and `[[lamp]]` tables)",
                ));
            }
        }
        Self::from_toml_table(&table, &origin)
    }

    /// Reads the `[[lamp]]` tables of a parsed TOML document (a map file,
    /// or another file that embeds a map, such as a scenario).
    pub fn from_toml_table(table: &toml::Table, origin: &Origin) -> Result<Self, FormatError> {
        let tolerance = match table.get("tolerance") {
            None => Tolerance::DEFAULT,
            Some(toml::Value::Table(t)) => parse_tolerance_table(t, origin)?,
            Some(_) => {
                return Err(FormatError::field(
                    origin,
                    "tolerance",
                    "must be a table (`[tolerance]` with `frequency` and `duty`)",
                ));
            }
        };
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
        Self::validated(lamps, tolerance, origin)
    }

    /// The map as TOML text, in the layout of the contract.
    pub fn to_toml_string(&self) -> String {
        let mut s = String::new();
        if self.tolerance != Tolerance::DEFAULT {
            let _ = writeln!(s, "[tolerance]");
            let _ = writeln!(s, "frequency = {}", fmt_f64(self.tolerance.frequency));
            let _ = writeln!(s, "duty = {}\n", fmt_f64(self.tolerance.duty));
        }
        for (i, lamp) in self.lamps.iter().enumerate() {
            if i > 0 {
                s.push('\n');
            }
            s.push_str("[[lamp]]\n");
            let _ = writeln!(s, "id = {}", lamp.id);
            let _ = writeln!(s, "position = {}", fmt_list(&lamp.position));
            match lamp.shape {
                LampShape::Disk => {
                    let _ = writeln!(s, "diameter = {}", fmt_f64(lamp.diameter));
                }
                LampShape::Rectangle { length, width, yaw } => {
                    let _ = writeln!(s, "shape = \"rectangle\"");
                    let _ = writeln!(s, "size = {}", fmt_list(&[length, width]));
                    let _ = writeln!(s, "yaw = {}", fmt_f64(yaw));
                }
            }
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
            if let Some(t) = lamp.frequency_tolerance {
                let _ = writeln!(s, "frequency_tolerance = {}", fmt_f64(t));
            }
            if let Some(t) = lamp.duty_tolerance {
                let _ = writeln!(s, "duty_tolerance = {}", fmt_f64(t));
            }
            if let Some(sigma) = lamp.position_sigma {
                let _ = writeln!(s, "position_sigma = {}", fmt_list(&sigma));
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

    fn validated(lamps: Vec<Lamp>, tolerance: Tolerance, origin: &Origin) -> Result<Self, FormatError> {
        validate_tolerance(tolerance, origin, "tolerance.frequency", "tolerance.duty")?;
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
        Ok(Self { lamps, tolerance })
    }
}

/// The diameter of the disk whose area is that of a `length x width`
/// rectangle.
pub fn equal_area_diameter(size: [f64; 2]) -> f64 {
    2.0 * (size[0] * size[1] / std::f64::consts::PI).sqrt()
}

fn validate_tolerance(t: Tolerance, here: &Origin, f_field: &str, d_field: &str) -> Result<(), FormatError> {
    if !(plain(t.frequency) && t.frequency > 0.0 && t.frequency <= Tolerance::MAX_FREQUENCY) {
        return Err(FormatError::field(
            here,
            f_field,
            format!(
                "{} is out of range (0, {}] (a relative frequency tolerance)",
                t.frequency,
                Tolerance::MAX_FREQUENCY
            ),
        ));
    }
    if !(plain(t.duty) && t.duty > 0.0 && t.duty <= Tolerance::MAX_DUTY) {
        return Err(FormatError::field(
            here,
            d_field,
            format!("{} is out of range (0, {}]", t.duty, Tolerance::MAX_DUTY),
        ));
    }
    Ok(())
}

fn parse_tolerance_table(t: &toml::Table, origin: &Origin) -> Result<Tolerance, FormatError> {
    let here = origin.item("[tolerance]");
    for key in t.keys() {
        if key != "frequency" && key != "duty" {
            return Err(FormatError::field(&here, key, "unknown field (known: frequency, duty)"));
        }
    }
    let fields = Fields { t, origin: &here };
    Ok(Tolerance {
        frequency: fields.opt_float("frequency")?.unwrap_or(Tolerance::DEFAULT.frequency),
        duty: fields.opt_float("duty")?.unwrap_or(Tolerance::DEFAULT.duty),
    })
}

/// A TOML error with the place and the reason on its first line (the
/// parser's own text puts the reason after a snippet), the snippet after.
fn toml_message(text: &str, e: &toml::de::Error) -> String {
    let reason = e.message().trim_end();
    let place = e.span().map(|span| {
        let before = &text[..span.start.min(text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
        format!("line {line}, column {column}: ")
    });
    format!("{}{reason}\n{}", place.unwrap_or_default(), e.to_string().trim_end())
}

/// The smallest lamp extent a map may give, metres: a single LED chip.
pub const MIN_EXTENT_M: f64 = 1e-3;

fn validate_lamp(lamp: &Lamp, here: &Origin) -> Result<(), FormatError> {
    if !lamp.position.iter().all(|&v| plain(v)) {
        return Err(FormatError::field(
            here,
            "position",
            "values must be finite numbers (and not subnormal)",
        ));
    }
    if let LampShape::Rectangle { length, width, yaw } = lamp.shape {
        if !(length.is_finite() && width.is_finite() && width >= MIN_EXTENT_M && width <= length && length <= 20.0) {
            return Err(FormatError::field(
                here,
                "size",
                format!("[{length}, {width}] m: need {MIN_EXTENT_M} <= width <= length <= 20 m"),
            ));
        }
        if !plain(yaw) {
            return Err(FormatError::field(
                here,
                "yaw",
                "must be a finite number (and not subnormal)",
            ));
        }
    }
    if lamp.frequency_tolerance.is_some() || lamp.duty_tolerance.is_some() {
        let own = Tolerance {
            frequency: lamp.frequency_tolerance.unwrap_or(Tolerance::DEFAULT.frequency),
            duty: lamp.duty_tolerance.unwrap_or(Tolerance::DEFAULT.duty),
        };
        validate_tolerance(own, here, "frequency_tolerance", "duty_tolerance")?;
    }
    if let Some(sigma) = lamp.position_sigma
        && !sigma.iter().all(|&v| plain(v) && v >= 0.0)
    {
        return Err(FormatError::field(
            here,
            "position_sigma",
            "values must be finite and >= 0 (metres)",
        ));
    }
    if !(lamp.diameter.is_finite() && lamp.diameter >= MIN_EXTENT_M && lamp.diameter <= 10.0) {
        return Err(FormatError::field(
            here,
            "diameter",
            format!("{} m is out of range [{MIN_EXTENT_M}, 10] m", shown(lamp.diameter)),
        ));
    }
    if !(plain(lamp.off_level) && (0.0..1.0).contains(&lamp.off_level)) {
        return Err(FormatError::field(
            here,
            "off_level",
            format!("{} is out of range [0, 1)", shown(lamp.off_level)),
        ));
    }
    match lamp.modulation {
        Modulation::Tone { frequency_hz, duty } => {
            if !(frequency_hz.is_finite() && frequency_hz >= MIN_FREQUENCY_HZ) {
                return Err(FormatError::field(
                    here,
                    "frequency",
                    if frequency_hz.is_finite() {
                        format!(
                            "{} Hz is below the contract's {MIN_FREQUENCY_HZ} Hz",
                            shown(frequency_hz)
                        )
                    } else {
                        format!("{frequency_hz} is not a number of hertz")
                    },
                ));
            }
            if !(duty.is_finite() && duty >= DUTY_RANGE.0 && duty <= DUTY_RANGE.1) {
                return Err(FormatError::field(
                    here,
                    "duty",
                    format!("{} is out of range [{}, {}]", shown(duty), DUTY_RANGE.0, DUTY_RANGE.1),
                ));
            }
        }
        Modulation::Code { chip_rate_hz, bits } => {
            if !(chip_rate_hz.is_finite() && (MIN_CHIP_RATE_HZ..=1e6).contains(&chip_rate_hz)) {
                return Err(FormatError::field(
                    here,
                    "chip_rate",
                    format!(
                        "{} chips/s is out of range [{MIN_CHIP_RATE_HZ}, 1e6]",
                        shown(chip_rate_hz)
                    ),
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

const LAMP_KEYS: [&str; 18] = [
    "id",
    "position",
    "diameter",
    "shape",
    "size",
    "yaw",
    "frequency_tolerance",
    "duty_tolerance",
    "position_sigma",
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
    let (shape, diameter) = match fields.opt_string("shape")?.as_deref() {
        None | Some("disk") => {
            for key in ["size", "yaw"] {
                if t.contains_key(key) {
                    return Err(FormatError::field(
                        &here,
                        key,
                        "not a field of a disk (a `shape = \"rectangle\"` lamp has `size` and `yaw`)",
                    ));
                }
            }
            (LampShape::Disk, fields.float("diameter")?)
        }
        Some("rectangle") => {
            if t.contains_key("diameter") {
                return Err(FormatError::field(
                    &here,
                    "diameter",
                    "not a field of a rectangle (it has `size = [length, width]`)",
                ));
            }
            let size = fields.list::<2>("size", "[length, width]")?;
            let yaw = fields.opt_float("yaw")?.unwrap_or(0.0);
            (
                LampShape::Rectangle {
                    length: size[0],
                    width: size[1],
                    yaw,
                },
                equal_area_diameter(size),
            )
        }
        Some(other) => {
            return Err(FormatError::field(
                &here,
                "shape",
                format!("unknown shape `{other}` (supported: \"disk\", \"rectangle\")"),
            ));
        }
    };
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
    let frequency_tolerance = fields.opt_float("frequency_tolerance")?;
    let duty_tolerance = fields.opt_float("duty_tolerance")?;
    if (frequency_tolerance.is_some() || duty_tolerance.is_some()) && matches!(modulation, Modulation::Code { .. }) {
        return Err(FormatError::field(
            &here,
            if t.contains_key("frequency_tolerance") {
                "frequency_tolerance"
            } else {
                "duty_tolerance"
            },
            "not a field of a `code` lamp (its frame carries its id, not a tone)",
        ));
    }
    let position_sigma = match t.get("position_sigma") {
        None => None,
        Some(_) => Some(fields.vec3("position_sigma")?),
    };
    Ok(Lamp {
        id,
        position,
        diameter,
        shape,
        modulation,
        off_level,
        mac,
        name: fields.opt_string("name")?,
        hazard: fields.opt_string("hazard")?,
        frequency_tolerance,
        duty_tolerance,
        position_sigma,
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
        self.list::<3>(key, "[x, y, z]")
    }

    fn list<const N: usize>(&self, key: &str, form: &str) -> Result<[f64; N], FormatError> {
        let v = self.get(key)?;
        let arr = v
            .as_array()
            .filter(|a| a.len() == N)
            .ok_or_else(|| FormatError::field(self.origin, key, format!("must be an array of {N} numbers {form}")))?;
        let mut out = [0.0; N];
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
/// A value as an error message shows it: a few digits whatever its
/// magnitude (a denormal spelt out is 330 of them).
fn shown(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e9).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

fn toml_string(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}
