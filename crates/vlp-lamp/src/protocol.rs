//! The configuration protocol, over one BLE GATT characteristic: the
//! commissioning tool writes a command frame, the lamp answers with a reply
//! frame (by notification or the next read). Every frame is versioned,
//! checked by a CRC-32 against radio errors, and authenticated by an
//! HMAC-SHA-256 tag under the lamp's own key, derived from the
//! installation's key and the lamp's MAC ([`lamp_key`]): without the key
//! nobody can change a lamp, and a lamp's key opens no other lamp. Each
//! command carries a counter that must exceed the last one the lamp
//! accepted, so a recorded command cannot be played back. Changes are
//! staged and take effect, and are stored, only on `Commit`.
//!
//! Layout (little-endian), specified in `docs/lamp-protocol.md`:
//! command `"VL" version opcode mac[6] counter:u64 n payload[n] tag[16] crc:u32`;
//! reply `"VR" version opcode mac[6] counter:u64 status n payload[n] tag[16] crc:u32`.

use crate::config::{Boot, Code, Hazard, LampConfig, Modulation, POSITION_LIMIT_MM, STORE_LEN, Slot, Stored};
use crate::crypto::{crc32, equal_in_constant_time, hmac_sha256};
use crate::timing::{Schedule, Timer, Tone, ToneTiming};

/// The lamp's GATT service, advertised: `402bdb5f-6aec-4100-a4bd-8cbd630c2697`
/// (big-endian bytes, as UUIDs are written).
pub const SERVICE_UUID: [u8; 16] = [
    0x40, 0x2b, 0xdb, 0x5f, 0x6a, 0xec, 0x41, 0x00, 0xa4, 0xbd, 0x8c, 0xbd, 0x63, 0x0c, 0x26, 0x97,
];
/// Its one characteristic, written with response and read or notified for
/// the reply: `00d15f0f-0a55-4bc3-8722-0cd75bbe763d`.
pub const CONFIG_CHARACTERISTIC_UUID: [u8; 16] = [
    0x00, 0xd1, 0x5f, 0x0f, 0x0a, 0x55, 0x4b, 0xc3, 0x87, 0x22, 0x0c, 0xd7, 0x5b, 0xbe, 0x76, 0x3d,
];
/// The protocol version this crate speaks.
pub const PROTOCOL_VERSION: u8 = 1;
/// The largest command payload, bytes.
pub const PAYLOAD_MAX: usize = 64;
const COMMAND_MAGIC: [u8; 2] = *b"VL";
const REPLY_MAGIC: [u8; 2] = *b"VR";
const COMMAND_HEADER: usize = 19;
const REPLY_HEADER: usize = 20;
const TAG_LEN: usize = 16;
const CRC_LEN: usize = 4;
/// The largest command frame, bytes.
pub const COMMAND_MAX: usize = COMMAND_HEADER + PAYLOAD_MAX + TAG_LEN + CRC_LEN;
/// The read-back payload: generation, last counter, active and staged
/// configurations.
pub const READBACK_LEN: usize = 4 + 8 + 2 * LampConfig::ENCODED_LEN;
/// The largest reply frame, bytes (within a BLE 4.2+ ATT MTU of 247).
pub const REPLY_MAX: usize = REPLY_HEADER + READBACK_LEN + TAG_LEN + CRC_LEN;

/// A configuration command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Stage a new LED-ID.
    SetId(u16),
    /// Stage a tone (frequency and duty).
    SetTone(Tone),
    /// Stage a steady light (no ID).
    SetSteady,
    /// Stage the lamp's registry position, millimetres in `map`.
    SetPosition([i32; 3]),
    /// Stage the hazard note (empty for none).
    SetHazard(Hazard),
    /// Stage coded OOK-1 frames of the LED-ID.
    SetCode(Code),
    /// Answer with the active and staged configurations.
    ReadBack,
    /// Make the staged configuration active and store it.
    Commit,
}

impl Command {
    fn opcode(&self) -> u8 {
        match self {
            Command::SetId(_) => 1,
            Command::SetTone(_) => 2,
            Command::SetSteady => 3,
            Command::SetPosition(_) => 4,
            Command::SetHazard(_) => 5,
            Command::ReadBack => 6,
            Command::Commit => 7,
            Command::SetCode(_) => 8,
        }
    }

    /// The payload bytes; returns their count.
    fn payload(&self, out: &mut [u8; PAYLOAD_MAX]) -> usize {
        match self {
            Command::SetId(id) => {
                out[..2].copy_from_slice(&id.to_le_bytes());
                2
            }
            Command::SetTone(t) => {
                out[..4].copy_from_slice(&t.frequency_mhz.to_le_bytes());
                out[4..6].copy_from_slice(&t.duty_bp.to_le_bytes());
                6
            }
            Command::SetPosition(p) => {
                for (i, c) in p.iter().enumerate() {
                    out[4 * i..4 * i + 4].copy_from_slice(&c.to_le_bytes());
                }
                12
            }
            Command::SetHazard(h) => {
                let b = h.as_str().as_bytes();
                out[..b.len()].copy_from_slice(b);
                b.len()
            }
            Command::SetCode(c) => {
                out[..4].copy_from_slice(&c.chip_rate_hz.to_le_bytes());
                out[4] = c.bits;
                5
            }
            Command::SetSteady | Command::ReadBack | Command::Commit => 0,
        }
    }

    fn parse(opcode: u8, p: &[u8]) -> Result<Command, ProtocolError> {
        let exact = |n: usize| {
            if p.len() == n {
                Ok(())
            } else {
                Err(ProtocolError::BadPayload)
            }
        };
        let i32_at = |i: usize| i32::from_le_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
        Ok(match opcode {
            1 => {
                exact(2)?;
                Command::SetId(u16::from_le_bytes([p[0], p[1]]))
            }
            2 => {
                exact(6)?;
                let t = Tone {
                    frequency_mhz: u32::from_le_bytes([p[0], p[1], p[2], p[3]]),
                    duty_bp: u16::from_le_bytes([p[4], p[5]]),
                };
                t.check().map_err(ProtocolError::OutOfRange)?;
                Command::SetTone(t)
            }
            3 => {
                exact(0)?;
                Command::SetSteady
            }
            4 => {
                exact(12)?;
                let pos = [i32_at(0), i32_at(4), i32_at(8)];
                if pos.iter().any(|c| c.unsigned_abs() > POSITION_LIMIT_MM as u32) {
                    return Err(ProtocolError::OutOfRange("position"));
                }
                Command::SetPosition(pos)
            }
            5 => Command::SetHazard(Hazard::from_utf8(p).ok_or(ProtocolError::OutOfRange("hazard"))?),
            6 => {
                exact(0)?;
                Command::ReadBack
            }
            7 => {
                exact(0)?;
                Command::Commit
            }
            8 => {
                exact(5)?;
                let c = Code {
                    chip_rate_hz: u32::from_le_bytes([p[0], p[1], p[2], p[3]]),
                    bits: p[4],
                };
                if !(1000..=1_000_000).contains(&c.chip_rate_hz) {
                    return Err(ProtocolError::OutOfRange("chip_rate"));
                }
                if !(1..=16).contains(&c.bits) {
                    return Err(ProtocolError::OutOfRange("bits"));
                }
                Command::SetCode(c)
            }
            k => return Err(ProtocolError::UnknownCommand(k)),
        })
    }
}

/// Why a frame was refused; each has its own reply status code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtocolError {
    /// Fewer bytes than the header, or than the header's length says.
    Truncated,
    /// More bytes than the header's length says, or a payload length
    /// above [`PAYLOAD_MAX`].
    BadLength,
    /// Not a vlp frame.
    BadMagic,
    /// The CRC does not match: the frame was damaged on the way.
    BadCrc,
    /// A version older than this lamp speaks (no longer accepted).
    OldVersion(u8),
    /// A version newer than this lamp speaks.
    UnsupportedVersion(u8),
    /// The authentication tag does not match: a wrong key, or a changed
    /// frame with a recomputed CRC.
    BadTag,
    /// Addressed, with a valid tag, to another lamp.
    WrongLamp,
    /// The counter is not above the last accepted one: a replay.
    Replay,
    /// An opcode this lamp does not know.
    UnknownCommand(u8),
    /// The payload's length is wrong for its command.
    BadPayload,
    /// A value out of range (the field).
    OutOfRange(&'static str),
}

impl ProtocolError {
    /// The reply's status byte for this error (0 is success).
    pub fn code(&self) -> u8 {
        match self {
            ProtocolError::Truncated => 1,
            ProtocolError::BadLength => 2,
            ProtocolError::BadMagic => 3,
            ProtocolError::BadCrc => 4,
            ProtocolError::OldVersion(_) => 5,
            ProtocolError::UnsupportedVersion(_) => 6,
            ProtocolError::BadTag => 7,
            ProtocolError::WrongLamp => 8,
            ProtocolError::Replay => 9,
            ProtocolError::UnknownCommand(_) => 10,
            ProtocolError::BadPayload => 11,
            ProtocolError::OutOfRange(_) => 12,
        }
    }

    /// What a status code stands for, for a tool printing a lamp's reply.
    pub fn describe_code(code: u8) -> &'static str {
        match code {
            0 => "ok",
            1 => "truncated frame",
            2 => "bad length",
            3 => "not a vlp frame",
            4 => "CRC mismatch",
            5 => "old protocol version",
            6 => "unsupported protocol version",
            7 => "authentication failed (wrong key)",
            8 => "addressed to another lamp",
            9 => "replayed counter",
            10 => "unknown command",
            11 => "bad payload length",
            12 => "value out of range",
            _ => "unknown status",
        }
    }
}

impl core::fmt::Display for ProtocolError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ProtocolError::OldVersion(v) => write!(f, "protocol version {v} is older than {PROTOCOL_VERSION}"),
            ProtocolError::UnsupportedVersion(v) => {
                write!(f, "protocol version {v} is newer than {PROTOCOL_VERSION}")
            }
            ProtocolError::UnknownCommand(k) => write!(f, "unknown command {k}"),
            ProtocolError::OutOfRange(field) => write!(f, "`{field}` is out of range"),
            other => f.write_str(ProtocolError::describe_code(other.code())),
        }
    }
}

/// A lamp's own key: HMAC-SHA-256 of its MAC under the installation key.
/// The lamp stores only this; the commissioning tool derives it.
pub fn lamp_key(installation_key: &[u8; 32], mac: [u8; 6]) -> [u8; 32] {
    hmac_sha256(installation_key, &[b"vlp-lamp-key-v1", &mac])
}

fn tag(key: &[u8; 32], signed: &[u8]) -> [u8; TAG_LEN] {
    let full = hmac_sha256(key, &[signed]);
    let mut t = [0u8; TAG_LEN];
    t.copy_from_slice(&full[..TAG_LEN]);
    t
}

/// Seals `frame[..body]` (header and payload): appends tag and CRC and
/// returns the frame's length.
fn seal(key: &[u8; 32], frame: &mut [u8], body: usize) -> usize {
    let t = tag(key, &frame[..body]);
    frame[body..body + TAG_LEN].copy_from_slice(&t);
    let crc = crc32(&frame[..body + TAG_LEN]);
    frame[body + TAG_LEN..body + TAG_LEN + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    body + TAG_LEN + CRC_LEN
}

/// Checks the envelope of a frame: length, magic, CRC, version, tag.
/// Returns the payload's range on success.
fn open(
    key: &[u8; 32],
    magic: [u8; 2],
    header: usize,
    max_payload: usize,
    frame: &[u8],
) -> Result<core::ops::Range<usize>, ProtocolError> {
    if frame.len() < header {
        return Err(ProtocolError::Truncated);
    }
    if frame[0..2] != magic {
        return Err(ProtocolError::BadMagic);
    }
    let n = usize::from(frame[header - 1]);
    if n > max_payload {
        return Err(ProtocolError::BadLength);
    }
    let total = header + n + TAG_LEN + CRC_LEN;
    if frame.len() < total {
        return Err(ProtocolError::Truncated);
    }
    if frame.len() > total {
        return Err(ProtocolError::BadLength);
    }
    let body = header + n;
    let crc = &frame[body + TAG_LEN..total];
    if crc32(&frame[..body + TAG_LEN]) != u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]) {
        return Err(ProtocolError::BadCrc);
    }
    match frame[2] {
        v if v < PROTOCOL_VERSION => return Err(ProtocolError::OldVersion(v)),
        v if v > PROTOCOL_VERSION => return Err(ProtocolError::UnsupportedVersion(v)),
        _ => {}
    }
    if !equal_in_constant_time(&tag(key, &frame[..body]), &frame[body..body + TAG_LEN]) {
        return Err(ProtocolError::BadTag);
    }
    Ok(header..body)
}

fn counter_at(frame: &[u8]) -> u64 {
    let mut c = [0u8; 8];
    c.copy_from_slice(&frame[10..18]);
    u64::from_le_bytes(c)
}

/// Writes a sealed command frame into `out`; returns its length.
pub fn encode_command(key: &[u8; 32], mac: [u8; 6], counter: u64, cmd: &Command, out: &mut [u8; COMMAND_MAX]) -> usize {
    let mut payload = [0u8; PAYLOAD_MAX];
    let n = cmd.payload(&mut payload);
    // A command's payload always fits its buffer.
    encode_raw_command(key, mac, counter, cmd.opcode(), &payload[..n], out).unwrap_or(0)
}

/// Seals a command frame of any opcode and payload, as a tool of another
/// protocol revision (or a fuzzer reaching past the tag) may write one;
/// returns its length, or `None` for a payload longer than
/// [`PAYLOAD_MAX`]. A lamp must refuse what it cannot read, signed or not.
pub fn encode_raw_command(
    key: &[u8; 32],
    mac: [u8; 6],
    counter: u64,
    opcode: u8,
    payload: &[u8],
    out: &mut [u8; COMMAND_MAX],
) -> Option<usize> {
    let n = payload.len();
    if n > PAYLOAD_MAX {
        return None;
    }
    out[0..2].copy_from_slice(&COMMAND_MAGIC);
    out[2] = PROTOCOL_VERSION;
    out[3] = opcode;
    out[4..10].copy_from_slice(&mac);
    out[10..18].copy_from_slice(&counter.to_le_bytes());
    out[18] = n as u8;
    out[COMMAND_HEADER..COMMAND_HEADER + n].copy_from_slice(payload);
    Some(seal(key, out, COMMAND_HEADER + n))
}

/// Opens a command frame as a lamp with `key` and `mac` whose last
/// accepted counter is `last_counter`: the counter and the command.
pub fn decode_command(
    key: &[u8; 32],
    mac: [u8; 6],
    last_counter: u64,
    frame: &[u8],
) -> Result<(u64, Command), ProtocolError> {
    let payload = open(key, COMMAND_MAGIC, COMMAND_HEADER, PAYLOAD_MAX, frame)?;
    if frame[4..10] != mac {
        return Err(ProtocolError::WrongLamp);
    }
    let counter = counter_at(frame);
    if counter <= last_counter {
        return Err(ProtocolError::Replay);
    }
    Ok((counter, Command::parse(frame[3], &frame[payload])?))
}

/// A lamp's reply, as the tool reads it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reply {
    /// The command's opcode (0 when the command could not be read).
    pub opcode: u8,
    /// The command's counter (0 when it could not be read).
    pub counter: u64,
    /// 0 for success, else [`ProtocolError::code`].
    pub status: u8,
    /// Present in the reply to a successful `ReadBack`.
    pub readback: Option<ReadBack>,
}

/// What `ReadBack` returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadBack {
    /// The store generation of the active configuration.
    pub generation: u32,
    /// The last command counter the lamp accepted.
    pub counter: u64,
    /// What the lamp runs with.
    pub active: LampConfig,
    /// What a `Commit` would make active.
    pub staged: LampConfig,
}

/// Seals a reply: opcode, counter and status (`head`) and the first
/// [`READBACK_LEN`] bytes of `payload`; returns its length. Public so that
/// a tool can be tested against any reply, a fuzzer reaching past the tag
/// included: the tool must refuse what it cannot read, signed or not.
pub fn encode_reply(
    key: &[u8; 32],
    mac: [u8; 6],
    head: (u8, u64, u8),
    payload: &[u8],
    out: &mut [u8; REPLY_MAX],
) -> usize {
    let (opcode, counter, status) = head;
    let n = payload.len().min(READBACK_LEN);
    out[0..2].copy_from_slice(&REPLY_MAGIC);
    out[2] = PROTOCOL_VERSION;
    out[3] = opcode;
    out[4..10].copy_from_slice(&mac);
    out[10..18].copy_from_slice(&counter.to_le_bytes());
    out[18] = status;
    out[19] = n as u8;
    out[REPLY_HEADER..REPLY_HEADER + n].copy_from_slice(&payload[..n]);
    seal(key, out, REPLY_HEADER + n)
}

/// Opens a reply from the lamp with `mac` (whose key is `key`).
pub fn decode_reply(key: &[u8; 32], mac: [u8; 6], frame: &[u8]) -> Result<Reply, ProtocolError> {
    let payload = open(key, REPLY_MAGIC, REPLY_HEADER, READBACK_LEN, frame)?;
    if frame[4..10] != mac {
        return Err(ProtocolError::WrongLamp);
    }
    let p = &frame[payload];
    let readback = if p.len() == READBACK_LEN {
        let mut a = [0u8; LampConfig::ENCODED_LEN];
        let mut s = [0u8; LampConfig::ENCODED_LEN];
        a.copy_from_slice(&p[12..12 + LampConfig::ENCODED_LEN]);
        s.copy_from_slice(&p[12 + LampConfig::ENCODED_LEN..]);
        let mut c = [0u8; 8];
        c.copy_from_slice(&p[4..12]);
        Some(ReadBack {
            generation: u32::from_le_bytes([p[0], p[1], p[2], p[3]]),
            counter: u64::from_le_bytes(c),
            active: LampConfig::decode(&a).map_err(ProtocolError::OutOfRange)?,
            staged: LampConfig::decode(&s).map_err(ProtocolError::OutOfRange)?,
        })
    } else if p.is_empty() {
        None
    } else {
        return Err(ProtocolError::BadPayload);
    };
    Ok(Reply {
        opcode: frame[3],
        counter: counter_at(frame),
        status: frame[18],
        readback,
    })
}

/// What handling one frame did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outcome {
    /// Bytes of the reply written into the caller's buffer.
    pub reply_len: usize,
    /// The command carried out, or why the frame was refused.
    pub result: Result<Command, ProtocolError>,
    /// After a commit: the slot to write and its bytes. The firmware
    /// writes them before it sends the reply.
    pub persist: Option<(Slot, [u8; STORE_LEN])>,
}

/// The lamp's configuration logic: the state a lamp keeps, and what it
/// does with each frame written to its characteristic.
#[derive(Debug, Clone)]
pub struct Lamp {
    key: [u8; 32],
    mac: [u8; 6],
    timer: Timer,
    active: Stored,
    staged: LampConfig,
    next_slot: Slot,
    last_counter: u64,
}

impl Lamp {
    /// A lamp at power-up, from what it found in its store.
    pub fn new(key: [u8; 32], mac: [u8; 6], timer: Timer, boot: &Boot) -> Lamp {
        Lamp {
            key,
            mac,
            timer,
            active: boot.stored,
            staged: boot.stored.config,
            next_slot: boot.next_slot(),
            last_counter: boot.stored.counter,
        }
    }

    /// The configuration the LED runs with.
    pub fn active(&self) -> &LampConfig {
        &self.active.config
    }

    /// The configuration a commit would make active.
    pub fn staged(&self) -> &LampConfig {
        &self.staged
    }

    /// The LED's edge schedule for the active configuration (`None` for a
    /// steady light).
    pub fn schedule(&self) -> Option<Schedule> {
        match self.active.config.modulation {
            Modulation::Steady => None,
            Modulation::Tone(t) => ToneTiming::new(&self.timer, t).ok().map(|t| t.schedule()),
            Modulation::Code(c) => crate::code::CodeFrame::new(u32::from(self.active.config.led_id), u32::from(c.bits))
                .ok()
                .and_then(|f| f.schedule(&self.timer, c.chip_rate_hz).ok())
                .map(|(s, _)| s),
        }
    }

    /// Handles one frame written to the configuration characteristic and
    /// writes the reply into `reply`.
    pub fn handle(&mut self, frame: &[u8], reply: &mut [u8; REPLY_MAX]) -> Outcome {
        let (opcode, counter) = if frame.len() >= COMMAND_HEADER {
            (frame[3], counter_at(frame))
        } else {
            (0, 0)
        };
        let mut persist = None;
        let mut payload = [0u8; READBACK_LEN];
        let mut payload_len = 0;
        let result = decode_command(&self.key, self.mac, self.last_counter, frame).and_then(|(counter, cmd)| {
            self.apply(counter, cmd, &mut persist, &mut payload, &mut payload_len)?;
            self.last_counter = counter;
            Ok(cmd)
        });
        let status = result.as_ref().map_or_else(ProtocolError::code, |_| 0);
        let reply_len = encode_reply(
            &self.key,
            self.mac,
            (opcode, counter, status),
            &payload[..payload_len],
            reply,
        );
        Outcome {
            reply_len,
            result,
            persist,
        }
    }

    fn apply(
        &mut self,
        counter: u64,
        cmd: Command,
        persist: &mut Option<(Slot, [u8; STORE_LEN])>,
        payload: &mut [u8; READBACK_LEN],
        payload_len: &mut usize,
    ) -> Result<(), ProtocolError> {
        match cmd {
            Command::SetId(id) => self.staged.led_id = id,
            Command::SetTone(t) => {
                // Refused now, not at commit, if this lamp's timer cannot make it.
                ToneTiming::new(&self.timer, t).map_err(|_| ProtocolError::OutOfRange("frequency"))?;
                self.staged.modulation = Modulation::Tone(t);
            }
            Command::SetSteady => self.staged.modulation = Modulation::Steady,
            // Checked against the ID at commit (the ID may be set after).
            Command::SetCode(c) => self.staged.modulation = Modulation::Code(c),
            Command::SetPosition(p) => self.staged.position_mm = p,
            Command::SetHazard(h) => self.staged.hazard = h,
            Command::ReadBack => {
                payload[0..4].copy_from_slice(&self.active.generation.to_le_bytes());
                payload[4..12].copy_from_slice(&self.last_counter.to_le_bytes());
                payload[12..12 + LampConfig::ENCODED_LEN].copy_from_slice(&self.active.config.encode());
                payload[12 + LampConfig::ENCODED_LEN..].copy_from_slice(&self.staged.encode());
                *payload_len = READBACK_LEN;
            }
            Command::Commit => {
                self.staged.check(&self.timer).map_err(ProtocolError::OutOfRange)?;
                // The commit's own counter is stored with it: every command
                // before it becomes a replay, across power cuts too.
                let stored = Stored {
                    generation: self.active.generation.wrapping_add(1),
                    counter,
                    config: self.staged,
                };
                *persist = Some((self.next_slot, stored.encode()));
                self.active = stored;
                self.next_slot = self.next_slot.other();
            }
        }
        Ok(())
    }
}
