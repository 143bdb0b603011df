//! The lamp side of vlp, as firmware logic for a lamp's controller (the
//! seed's §II: a Bluetooth LE system-on-chip that stores the lamp's LED-ID
//! and program and drives the LED). `no_std`, no allocator, no
//! dependencies, independent of any chip: a lamp maker calls it from the
//! chip's timer, flash and GATT code.
//!
//! - [`timing`]: from a tone to PWM register values and the exact periodic
//!   schedule of on/off edges, with the frequency and duty error that the
//!   timer's resolution makes.
//! - [`config`]: the lamp's configuration and its two-slot store (version,
//!   generation, CRC-32; a damaged store falls back to a steady light with
//!   no ID, never to a wrong one).
//! - [`protocol`]: the authenticated configuration protocol over one GATT
//!   characteristic (`docs/lamp-protocol.md`).
//! - [`code`]: coded OOK frames (preamble, Manchester-coded ID and CRC-4)
//!   for plants with more lamps than tones, and their chip schedule.
//! - [`crypto`]: SHA-256, HMAC-SHA-256, a constant-time compare and CRC-32
//!   (RustCrypto's and `crc`'s, without std).
//!
//! Conventions: frequencies in millihertz and duty cycles in basis points
//! (1/10000) as integers, so that a chip without a floating-point unit
//! handles them exactly; positions in millimetres in the plant's `map`
//! frame; all multi-byte fields little-endian; time in timer ticks.
#![cfg_attr(not(test), no_std)]

pub mod code;
pub mod config;
pub mod crypto;
pub mod protocol;
pub mod timing;

pub use config::{Boot, Code, Hazard, LampConfig, Modulation, STORE_LEN, Slot, StoreError, Stored};
pub use protocol::{
    Command, Lamp, Outcome, ProtocolError, Reply, decode_command, decode_reply, encode_command, lamp_key,
};
pub use timing::{Edge, PwmRegisters, Schedule, Timer, TimingError, Tone, ToneTiming};
