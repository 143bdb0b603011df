//! What a lamp is configured to be, and the store that keeps it across
//! power cuts: two slots written in turn, each with a version, a
//! generation and a CRC, so that a write cut short by a power failure
//! leaves the previous configuration in the other slot, and a store that
//! is blank or damaged in both falls back to a steady, ID-less light (a
//! lamp that says nothing cannot make a robot believe it is somewhere
//! else).

use crate::crypto::crc32;
use crate::timing::{Timer, Tone, ToneTiming};

/// The longest hazard note a lamp stores, bytes of UTF-8.
pub const HAZARD_MAX: usize = 48;

/// A hazard note ("stairs ahead"), UTF-8, at most [`HAZARD_MAX`] bytes.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Hazard {
    bytes: [u8; HAZARD_MAX],
    len: u8,
}

impl core::fmt::Debug for Hazard {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl Hazard {
    /// No note.
    pub const NONE: Hazard = Hazard {
        bytes: [0; HAZARD_MAX],
        len: 0,
    };

    /// A note from text: `None` if it is longer than [`HAZARD_MAX`] bytes.
    pub fn new(text: &str) -> Option<Hazard> {
        Self::from_utf8(text.as_bytes())
    }

    /// A note from bytes: `None` unless they are UTF-8 of at most
    /// [`HAZARD_MAX`] bytes.
    pub fn from_utf8(bytes: &[u8]) -> Option<Hazard> {
        if bytes.len() > HAZARD_MAX || core::str::from_utf8(bytes).is_err() {
            return None;
        }
        let mut h = Hazard::NONE;
        h.bytes[..bytes.len()].copy_from_slice(bytes);
        h.len = bytes.len() as u8;
        Some(h)
    }

    /// The note ("" for none).
    pub fn as_str(&self) -> &str {
        core::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }

    /// Whether there is no note.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The light the lamp sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Modulation {
    /// A plain, unmodulated light: no LED-ID (the safe state).
    Steady,
    /// The contract's tone: on-off at a frequency and duty.
    Tone(Tone),
    /// Coded OOK-1 frames spelling the LED-ID ([`crate::code`]).
    Code(Code),
}

/// A coded lamp's frame settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Code {
    /// Chips per second (1000 to 1 000 000).
    pub chip_rate_hz: u32,
    /// ID bits in the frame (1 to 16); the LED-ID must fit.
    pub bits: u8,
}

impl Code {
    /// Whether the values are in range for `led_id`; the field that is not.
    pub fn check(&self, led_id: u16) -> Result<(), &'static str> {
        if !(1000..=1_000_000).contains(&self.chip_rate_hz) {
            return Err("chip_rate");
        }
        if !(1..=16).contains(&self.bits) || u32::from(led_id) >> self.bits != 0 {
            return Err("bits");
        }
        Ok(())
    }
}

/// A lamp's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LampConfig {
    /// The LED-ID (meaningful only while the modulation carries it).
    pub led_id: u16,
    /// What the LED sends.
    pub modulation: Modulation,
    /// The lamp's position in the plant's `map` frame, millimetres (the
    /// registry's copy, read back by commissioning tools).
    pub position_mm: [i32; 3],
    /// The hazard the lamp warns of.
    pub hazard: Hazard,
}

/// How far from the map origin a lamp may be, millimetres (100 km).
pub const POSITION_LIMIT_MM: i32 = 100_000_000;

impl LampConfig {
    /// The configuration of a new or wiped lamp: a steady light, no ID.
    pub const UNCONFIGURED: LampConfig = LampConfig {
        led_id: 0,
        modulation: Modulation::Steady,
        position_mm: [0; 3],
        hazard: Hazard::NONE,
    };

    /// Whether every value is in range and the tone can be made by
    /// `timer`; the name of the first field that is not.
    pub fn check(&self, timer: &Timer) -> Result<(), &'static str> {
        match self.modulation {
            Modulation::Tone(t) => {
                t.check()?;
                ToneTiming::new(timer, t).map_err(|_| "frequency")?;
            }
            Modulation::Code(c) => {
                c.check(self.led_id)?;
                crate::code::CodeFrame::new(u32::from(self.led_id), u32::from(c.bits))
                    .map_err(|_| "bits")?
                    .schedule(timer, c.chip_rate_hz)
                    .map_err(|_| "chip_rate")?;
            }
            Modulation::Steady => {}
        }
        if self
            .position_mm
            .iter()
            .any(|c| c.unsigned_abs() > POSITION_LIMIT_MM as u32)
        {
            return Err("position");
        }
        Ok(())
    }

    /// Bytes of [`LampConfig::encode`].
    pub const ENCODED_LEN: usize = 2 + 1 + 4 + 2 + 12 + 1 + HAZARD_MAX;

    /// The configuration as bytes (little-endian; the store's and the
    /// protocol's read-back layout).
    pub fn encode(&self) -> [u8; Self::ENCODED_LEN] {
        let mut out = [0u8; Self::ENCODED_LEN];
        out[0..2].copy_from_slice(&self.led_id.to_le_bytes());
        let (kind, f, d) = match self.modulation {
            Modulation::Steady => (0u8, 0u32, 0u16),
            Modulation::Tone(t) => (1, t.frequency_mhz, t.duty_bp),
            Modulation::Code(c) => (2, c.chip_rate_hz, u16::from(c.bits)),
        };
        out[2] = kind;
        out[3..7].copy_from_slice(&f.to_le_bytes());
        out[7..9].copy_from_slice(&d.to_le_bytes());
        for (i, c) in self.position_mm.iter().enumerate() {
            out[9 + 4 * i..13 + 4 * i].copy_from_slice(&c.to_le_bytes());
        }
        out[21] = self.hazard.len;
        out[22..].copy_from_slice(&self.hazard.bytes);
        out
    }

    /// Reads [`LampConfig::encode`]'s bytes; the field that is malformed
    /// otherwise (range checks are [`LampConfig::check`]'s).
    pub fn decode(b: &[u8; Self::ENCODED_LEN]) -> Result<LampConfig, &'static str> {
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let modulation = match b[2] {
            0 => Modulation::Steady,
            1 => Modulation::Tone(Tone {
                frequency_mhz: u32_at(3),
                duty_bp: u16::from_le_bytes([b[7], b[8]]),
            }),
            2 => Modulation::Code(Code {
                chip_rate_hz: u32_at(3),
                bits: u8::try_from(u16::from_le_bytes([b[7], b[8]])).map_err(|_| "bits")?,
            }),
            _ => return Err("modulation"),
        };
        let position_mm = [0, 1, 2].map(|i| u32_at(9 + 4 * i) as i32);
        let len = usize::from(b[21]);
        let hazard = b.get(22..22 + len).and_then(Hazard::from_utf8).ok_or("hazard")?;
        Ok(LampConfig {
            led_id: u16::from_le_bytes([b[0], b[1]]),
            modulation,
            position_mm,
            hazard,
        })
    }
}

/// The store format's version.
pub const STORE_VERSION: u8 = 1;
const STORE_MAGIC: [u8; 4] = *b"VLPS";
/// Bytes of one store slot.
pub const STORE_LEN: usize = 4 + 1 + 1 + 4 + 8 + LampConfig::ENCODED_LEN + 4;

/// What one store slot holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stored {
    /// Incremented by each commit: the newer slot wins.
    pub generation: u32,
    /// The counter of the last command the lamp accepted (commands with a
    /// counter not above it are replays).
    pub counter: u64,
    /// The configuration.
    pub config: LampConfig,
}

/// Why a store slot was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreError {
    /// Erased flash (all 0xFF) or all zeros: never written.
    Blank,
    /// Fewer bytes than a slot.
    Truncated,
    /// Not a vlp store.
    BadMagic,
    /// The checksum does not match: a torn or decayed write.
    BadCrc,
    /// Written by a firmware whose format this one does not read.
    UnsupportedVersion(u8),
    /// Intact but holding a value out of range (the field).
    Invalid(&'static str),
}

impl core::fmt::Display for StoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StoreError::Blank => write!(f, "blank (never written)"),
            StoreError::Truncated => write!(f, "truncated"),
            StoreError::BadMagic => write!(f, "not a vlp lamp store"),
            StoreError::BadCrc => write!(f, "CRC mismatch (torn or damaged write)"),
            StoreError::UnsupportedVersion(v) => write!(f, "store version {v}, this firmware reads {STORE_VERSION}"),
            StoreError::Invalid(field) => write!(f, "`{field}` out of range"),
        }
    }
}

impl Stored {
    /// The slot's bytes.
    pub fn encode(&self) -> [u8; STORE_LEN] {
        let mut out = [0u8; STORE_LEN];
        out[0..4].copy_from_slice(&STORE_MAGIC);
        out[4] = STORE_VERSION;
        out[6..10].copy_from_slice(&self.generation.to_le_bytes());
        out[10..18].copy_from_slice(&self.counter.to_le_bytes());
        out[18..18 + LampConfig::ENCODED_LEN].copy_from_slice(&self.config.encode());
        let crc = crc32(&out[..STORE_LEN - 4]);
        out[STORE_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
        out
    }

    /// Reads a slot, validating everything (including that `timer` can
    /// make the stored tone).
    pub fn decode(bytes: &[u8], timer: &Timer) -> Result<Stored, StoreError> {
        let Some(b) = bytes.get(..STORE_LEN) else {
            return Err(if bytes.iter().all(|&x| x == 0xff || x == 0) {
                StoreError::Blank
            } else {
                StoreError::Truncated
            });
        };
        if b.iter().all(|&x| x == 0xff) || b.iter().all(|&x| x == 0) {
            return Err(StoreError::Blank);
        }
        if b[0..4] != STORE_MAGIC {
            return Err(StoreError::BadMagic);
        }
        let stored_crc = u32::from_le_bytes([b[STORE_LEN - 4], b[STORE_LEN - 3], b[STORE_LEN - 2], b[STORE_LEN - 1]]);
        if crc32(&b[..STORE_LEN - 4]) != stored_crc {
            return Err(StoreError::BadCrc);
        }
        if b[4] != STORE_VERSION {
            return Err(StoreError::UnsupportedVersion(b[4]));
        }
        let mut cfg = [0u8; LampConfig::ENCODED_LEN];
        cfg.copy_from_slice(&b[18..18 + LampConfig::ENCODED_LEN]);
        let config = LampConfig::decode(&cfg).map_err(StoreError::Invalid)?;
        config.check(timer).map_err(StoreError::Invalid)?;
        Ok(Stored {
            generation: u32::from_le_bytes([b[6], b[7], b[8], b[9]]),
            counter: u64::from_le_bytes([b[10], b[11], b[12], b[13], b[14], b[15], b[16], b[17]]),
            config,
        })
    }
}

/// One of the store's two slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// The first.
    A,
    /// The second.
    B,
}

impl Slot {
    /// The other slot.
    pub fn other(self) -> Slot {
        match self {
            Slot::A => Slot::B,
            Slot::B => Slot::A,
        }
    }
}

/// What the lamp found in its store at power-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Boot {
    /// What it runs with: the newest valid slot, or
    /// [`LampConfig::UNCONFIGURED`] with generation and counter 0.
    pub stored: Stored,
    /// The slot it came from; `None` when it is the fallback.
    pub slot: Option<Slot>,
    /// Why each slot (A, B) was not valid, if it was not.
    pub errors: [Option<StoreError>; 2],
}

impl Boot {
    /// Reads both slots and keeps the newest valid one.
    pub fn load(a: &[u8], b: &[u8], timer: &Timer) -> Boot {
        let (ra, rb) = (Stored::decode(a, timer), Stored::decode(b, timer));
        let errors = [ra.err(), rb.err()];
        let (stored, slot) = match (ra, rb) {
            // Generations wrap: the newer is the one a small step ahead.
            (Ok(x), Ok(y)) if y.generation.wrapping_sub(x.generation) as i32 > 0 => (y, Some(Slot::B)),
            (Ok(x), _) => (x, Some(Slot::A)),
            (Err(_), Ok(y)) => (y, Some(Slot::B)),
            (Err(_), Err(_)) => (
                Stored {
                    generation: 0,
                    counter: 0,
                    config: LampConfig::UNCONFIGURED,
                },
                None,
            ),
        };
        Boot { stored, slot, errors }
    }

    /// The slot the next commit is written to (never the one in use, so
    /// a torn write leaves it intact).
    pub fn next_slot(&self) -> Slot {
        self.slot.map_or(Slot::A, Slot::other)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone_config() -> LampConfig {
        LampConfig {
            led_id: 4242,
            modulation: Modulation::Tone(Tone {
                frequency_mhz: 3_250_000,
                duty_bp: 4000,
            }),
            position_mm: [1590, -130, 2850],
            hazard: Hazard::new("stairs ahead").unwrap_or(Hazard::NONE),
        }
    }

    #[test]
    fn a_slot_reads_back_what_was_written() {
        let s = Stored {
            generation: 7,
            counter: 99,
            config: tone_config(),
        };
        assert_eq!(Stored::decode(&s.encode(), &Timer::BLE_SOC), Ok(s));
        assert_eq!(s.config.hazard.as_str(), "stairs ahead");
    }

    #[test]
    fn every_single_bit_flip_is_caught() {
        let bytes = Stored {
            generation: 1,
            counter: 5,
            config: tone_config(),
        }
        .encode();
        for i in 0..bytes.len() * 8 {
            let mut b = bytes;
            b[i / 8] ^= 1 << (i % 8);
            assert!(Stored::decode(&b, &Timer::BLE_SOC).is_err(), "bit {i}");
        }
    }

    #[test]
    fn the_newest_valid_slot_wins_and_damage_falls_back() {
        let timer = Timer::BLE_SOC;
        let old = Stored {
            generation: u32::MAX,
            counter: 10,
            config: LampConfig::UNCONFIGURED,
        };
        let new = Stored {
            generation: 0, // wrapped: newer than u32::MAX
            counter: 12,
            config: tone_config(),
        };
        let boot = Boot::load(&old.encode(), &new.encode(), &timer);
        assert_eq!((boot.stored, boot.slot), (new, Some(Slot::B)));
        assert_eq!(boot.next_slot(), Slot::A);
        // A torn write of the newer slot: the older one is used.
        let mut torn = new.encode();
        torn[40..].fill(0xff);
        let boot = Boot::load(&old.encode(), &torn, &timer);
        assert_eq!((boot.stored, boot.slot), (old, Some(Slot::A)));
        assert_eq!(boot.errors, [None, Some(StoreError::BadCrc)]);
        // Nothing valid: a steady light without an ID.
        let blank = [0xffu8; STORE_LEN];
        let boot = Boot::load(&blank, &torn[..20], &timer);
        assert_eq!(boot.stored.config, LampConfig::UNCONFIGURED);
        assert_eq!(boot.slot, None);
        assert_eq!(boot.errors, [Some(StoreError::Blank), Some(StoreError::Truncated)]);
    }

    #[test]
    fn an_intact_slot_with_an_impossible_tone_is_not_used() {
        let mut c = tone_config();
        c.modulation = Modulation::Tone(Tone {
            frequency_mhz: 200,
            duty_bp: 5000,
        });
        let s = Stored {
            generation: 1,
            counter: 1,
            config: c,
        };
        assert_eq!(
            Stored::decode(&s.encode(), &Timer::BLE_SOC),
            Err(StoreError::Invalid("frequency"))
        );
        let mut v = s.encode();
        v[4] = 9;
        let crc = crc32(&v[..STORE_LEN - 4]);
        v[STORE_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            Stored::decode(&v, &Timer::BLE_SOC),
            Err(StoreError::UnsupportedVersion(9))
        );
    }
}
