//! Coded OOK frames (`docs/lamp-protocol.md` §5, "OOK-1"): for plants with
//! more lamps than tones, a lamp repeats a short frame of on/off chips
//! that spells its ID:
//!
//! `preamble 0 1 1 1 0`, then the ID's `bits` bits and a CRC-4 of them
//! (x^4 + x + 1, initial value 0, most significant bit first), each bit
//! Manchester-coded (0 -> `0 1`, 1 -> `1 0`).
//!
//! Manchester chips never run three alike, so the preamble's `1 1 1`
//! marks where a frame starts wherever a camera's rows begin to see it: a
//! lamp image that spans a frame's length in rows holds a whole frame,
//! rotated. A frame is `5 + 2 * (bits + 4)` chips.

use crate::timing::{Edge, Schedule, Timer, TimingError};

/// The preamble's chips.
pub const PREAMBLE: [bool; 5] = [false, true, true, true, false];
/// CRC bits after the ID.
pub const CRC_BITS: u32 = 4;
/// The most ID bits a frame carries.
pub const MAX_BITS: u32 = 16;
/// The most chips in a frame.
pub const MAX_CHIPS: usize = 5 + 2 * (MAX_BITS + CRC_BITS) as usize;

/// Chips in a frame of `bits` ID bits.
pub const fn frame_chips(bits: u32) -> usize {
    5 + 2 * (bits + CRC_BITS) as usize
}

/// CRC-4 (x^4 + x + 1, initial 0) of the `bits` low bits of `value`, most
/// significant first.
pub fn crc4(value: u32, bits: u32) -> u8 {
    let mut crc: u8 = 0;
    for i in (0..bits).rev() {
        let bit = ((value >> i) & 1) as u8;
        let top = (crc >> 3) & 1;
        crc = (crc << 1) & 0x0f;
        if top ^ bit == 1 {
            crc ^= 0x03;
        }
    }
    crc
}

/// Why an ID cannot be coded, or chips cannot be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CodeError {
    /// `bits` outside 1 to [`MAX_BITS`].
    Bits(u32),
    /// The ID does not fit the bits.
    IdTooLarge {
        /// The ID.
        id: u32,
        /// The bits.
        bits: u32,
    },
    /// Not one frame's worth of chips.
    Length {
        /// Chips given.
        found: usize,
        /// Chips a frame has.
        expected: usize,
    },
    /// No preamble, or more than one place that could be it.
    NoPreamble,
    /// A chip pair that is not Manchester (`0 0` or `1 1`): the bit at
    /// this position (0 = first).
    Manchester(usize),
    /// The CRC does not match: the chips were misread.
    Crc,
}

impl core::fmt::Display for CodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CodeError::Bits(b) => write!(f, "{b} ID bits (1 to {MAX_BITS})"),
            CodeError::IdTooLarge { id, bits } => write!(f, "ID {id} does not fit {bits} bits"),
            CodeError::Length { found, expected } => write!(f, "{found} chips, a frame has {expected}"),
            CodeError::NoPreamble => write!(f, "no single preamble in the chips"),
            CodeError::Manchester(i) => write!(f, "bit {i} is not Manchester-coded"),
            CodeError::Crc => write!(f, "CRC mismatch"),
        }
    }
}

/// One frame's chips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CodeFrame {
    chips: [bool; MAX_CHIPS],
    len: usize,
}

impl CodeFrame {
    /// The frame that spells `id` in `bits` bits.
    pub fn new(id: u32, bits: u32) -> Result<Self, CodeError> {
        if !(1..=MAX_BITS).contains(&bits) {
            return Err(CodeError::Bits(bits));
        }
        if u64::from(id) >= 1u64 << bits {
            return Err(CodeError::IdTooLarge { id, bits });
        }
        let mut chips = [false; MAX_CHIPS];
        chips[..5].copy_from_slice(&PREAMBLE);
        let word = (u64::from(id) << CRC_BITS) | u64::from(crc4(id, bits));
        let total = bits + CRC_BITS;
        for k in 0..total {
            let bit = (word >> (total - 1 - k)) & 1 == 1;
            let at = 5 + 2 * k as usize;
            chips[at] = bit;
            chips[at + 1] = !bit;
        }
        Ok(Self {
            chips,
            len: frame_chips(bits),
        })
    }

    /// The chips, in sending order.
    pub fn chips(&self) -> &[bool] {
        &self.chips[..self.len]
    }

    /// The LED's schedule for this frame at `chip_rate_hz` on `timer`: one
    /// timer period per chip (so the chip rate's error is that of a tone
    /// of that frequency), the LED's level changing only where the chips
    /// do. Also returns the chip rate the timer really makes.
    pub fn schedule(&self, timer: &Timer, chip_rate_hz: u32) -> Result<(Schedule, f64), TimingError> {
        let (prescaler, chip_ticks) = crate::timing::period_for(timer, u64::from(chip_rate_hz) * 1000)?;
        let period = u64::from(chip_ticks) * self.len as u64;
        let period = u32::try_from(period).map_err(|_| TimingError::TooSlow)?;
        let mut s = Schedule::empty(timer.clock_hz, prescaler, period);
        let mut last = None;
        for (i, &on) in self.chips().iter().enumerate() {
            if last != Some(on) {
                s.push(Edge {
                    at_tick: i as u32 * chip_ticks,
                    on,
                });
                last = Some(on);
            }
        }
        let rate = f64::from(timer.clock_hz) / (f64::from(prescaler) * f64::from(chip_ticks));
        Ok((s, rate))
    }
}

/// Reads the ID from one frame's chips in any rotation (as a camera's rows
/// see them, starting anywhere in the frame).
pub fn decode(chips: &[bool], bits: u32) -> Result<u32, CodeError> {
    if !(1..=MAX_BITS).contains(&bits) {
        return Err(CodeError::Bits(bits));
    }
    let n = frame_chips(bits);
    if chips.len() != n {
        return Err(CodeError::Length {
            found: chips.len(),
            expected: n,
        });
    }
    let at = |i: usize| chips[i % n];
    let mut start = None;
    for s in 0..n {
        if (0..5).all(|k| at(s + k) == PREAMBLE[k]) {
            if start.is_some() {
                return Err(CodeError::NoPreamble);
            }
            start = Some(s);
        }
    }
    let s = start.ok_or(CodeError::NoPreamble)?;
    let total = bits + CRC_BITS;
    let mut word: u64 = 0;
    for k in 0..total as usize {
        let (a, b) = (at(s + 5 + 2 * k), at(s + 6 + 2 * k));
        if a == b {
            return Err(CodeError::Manchester(k));
        }
        word = (word << 1) | u64::from(a);
    }
    let id = (word >> CRC_BITS) as u32;
    if crc4(id, bits) != (word & 0x0f) as u8 {
        return Err(CodeError::Crc);
    }
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_spec_example_spells_out() {
        // docs/lamp-protocol.md §5: ID 5 in 4 bits. CRC-4 of 0101 is 1111
        // (0101 0000 divided by 10011 leaves 1111).
        assert_eq!(crc4(0b0101, 4), 0b1111);
        let f = CodeFrame::new(5, 4).unwrap_or_else(|e| unreachable!("{e}"));
        let text: Vec<u8> = f.chips().iter().map(|&c| u8::from(c)).collect();
        // 01110 | 0->01 1->10 0->01 1->10 | 1->10 1->10 1->10 1->10
        assert_eq!(text, [0, 1, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 0]);
    }

    #[test]
    fn every_rotation_of_every_id_decodes() {
        for bits in [1, 4, 8, 11] {
            for id in (0..(1u32 << bits)).step_by(7) {
                let f = CodeFrame::new(id, bits).unwrap_or_else(|e| unreachable!("{e}"));
                let c = f.chips();
                for r in 0..c.len() {
                    let rotated: Vec<bool> = c[r..].iter().chain(&c[..r]).copied().collect();
                    assert_eq!(decode(&rotated, bits), Ok(id), "id {id}, {bits} bits, rotation {r}");
                }
            }
        }
    }

    #[test]
    fn a_flipped_chip_is_never_read_as_another_id() {
        for id in 0..256u32 {
            let f = CodeFrame::new(id, 8).unwrap_or_else(|e| unreachable!("{e}"));
            for i in 0..f.chips().len() {
                let mut c: Vec<bool> = f.chips().to_vec();
                c[i] = !c[i];
                let got = decode(&c, 8);
                assert!(got.is_err() || got == Ok(id), "id {id}, chip {i}: {got:?}");
            }
        }
    }

    #[test]
    fn the_schedule_switches_where_the_chips_do() {
        let f = CodeFrame::new(0b1011_0010, 8).unwrap_or_else(|e| unreachable!("{e}"));
        let (s, rate) = f
            .schedule(&Timer::BLE_SOC, 18_000)
            .unwrap_or_else(|e| unreachable!("{e}"));
        assert!((rate - 18_000.0).abs() < 18_000.0 / 888.0 / 2.0 + 1e-9, "{rate}");
        let chip_ticks = s.period_ticks() / f.chips().len() as u32;
        for (i, &c) in f.chips().iter().enumerate() {
            assert_eq!(
                s.level_at(u64::from(i as u32 * chip_ticks + chip_ticks / 2)),
                c,
                "chip {i}"
            );
        }
        assert!(CodeFrame::new(256, 8).is_err());
        assert!(CodeFrame::new(1, 0).is_err());
    }
}
