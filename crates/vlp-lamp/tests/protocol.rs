//! The configuration protocol from outside: a tool's commands against a
//! lamp, each kind of bad frame refused with its own error, and random
//! bytes never accepted.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use vlp_lamp::crypto::{crc32, hmac_sha256};
use vlp_lamp::protocol::{COMMAND_MAX, REPLY_MAX};
use vlp_lamp::*;

const INSTALLATION: [u8; 32] = [7; 32];
const MAC: [u8; 6] = [0xC0, 0x4A, 0x00, 0x12, 0x34, 0x56];

fn new_lamp() -> Lamp {
    let boot = Boot::load(&[0xff; STORE_LEN], &[0xff; STORE_LEN], &Timer::BLE_SOC);
    Lamp::new(lamp_key(&INSTALLATION, MAC), MAC, Timer::BLE_SOC, &boot)
}

fn frame(key: &[u8; 32], counter: u64, cmd: Command) -> Vec<u8> {
    let mut out = [0u8; COMMAND_MAX];
    let n = encode_command(key, MAC, counter, &cmd, &mut out);
    out[..n].to_vec()
}

fn send(lamp: &mut Lamp, bytes: &[u8]) -> (Outcome, Reply) {
    let mut reply = [0u8; REPLY_MAX];
    let out = lamp.handle(bytes, &mut reply);
    let r = decode_reply(&lamp_key(&INSTALLATION, MAC), MAC, &reply[..out.reply_len]).unwrap();
    (out, r)
}

fn tone() -> Tone {
    Tone {
        frequency_mhz: 2_500_000,
        duty_bp: 3500,
    }
}

/// Re-seals a modified frame's CRC (what an attacker who changes a frame
/// can always do), so that only the tag can catch the change.
fn recrc(mut f: Vec<u8>) -> Vec<u8> {
    let n = f.len() - 4;
    let c = crc32(&f[..n]);
    f[n..].copy_from_slice(&c.to_le_bytes());
    f
}

#[test]
fn a_commissioning_session_configures_and_stores_the_lamp() {
    let key = lamp_key(&INSTALLATION, MAC);
    let mut lamp = new_lamp();
    assert_eq!(lamp.active().modulation, Modulation::Steady);
    let cmds = [
        Command::SetId(17),
        Command::SetTone(tone()),
        Command::SetPosition([130, 1590, 2850]),
        Command::SetHazard(Hazard::new("stairs ahead").unwrap()),
    ];
    for (i, c) in cmds.into_iter().enumerate() {
        let (out, reply) = send(&mut lamp, &frame(&key, 100 + i as u64, c));
        assert_eq!(out.result, Ok(c));
        assert_eq!((reply.status, reply.counter), (0, 100 + i as u64));
        assert!(out.persist.is_none());
    }
    // Staged, not active, until the commit.
    assert_eq!(lamp.active().modulation, Modulation::Steady);
    let (_, reply) = send(&mut lamp, &frame(&key, 110, Command::ReadBack));
    let rb = reply.readback.unwrap();
    assert_eq!(rb.staged.led_id, 17);
    assert_eq!(rb.active, LampConfig::UNCONFIGURED);
    let (out, _) = send(&mut lamp, &frame(&key, 111, Command::Commit));
    let (slot, bytes) = out.persist.unwrap();
    assert_eq!(slot, Slot::A);
    assert_eq!(lamp.active().modulation, Modulation::Tone(tone()));
    assert!(lamp.schedule().is_some());
    // After a power cut the lamp comes back as committed, and the
    // session's frames are replays.
    let boot = Boot::load(&bytes, &[0xff; STORE_LEN], &Timer::BLE_SOC);
    let mut again = Lamp::new(key, MAC, Timer::BLE_SOC, &boot);
    assert_eq!(again.active().led_id, 17);
    assert_eq!(again.active().hazard.as_str(), "stairs ahead");
    let (out, reply) = send(&mut again, &frame(&key, 100, Command::SetId(99)));
    assert_eq!(out.result, Err(ProtocolError::Replay));
    assert_eq!(reply.status, ProtocolError::Replay.code());
}

#[test]
fn each_bad_frame_has_its_own_error() {
    let key = lamp_key(&INSTALLATION, MAC);
    let good = frame(&key, 5, Command::SetTone(tone()));
    let mut cases: Vec<(&str, Vec<u8>, ProtocolError)> = Vec::new();
    let mut bad_crc = good.clone();
    bad_crc[20] ^= 1;
    cases.push(("bad CRC", bad_crc, ProtocolError::BadCrc));
    let other_key = lamp_key(&[8; 32], MAC);
    cases.push((
        "wrong key",
        frame(&other_key, 5, Command::SetTone(tone())),
        ProtocolError::BadTag,
    ));
    let mut changed = good.clone();
    changed[20] ^= 1;
    cases.push(("changed, CRC redone", recrc(changed), ProtocolError::BadTag));
    let mut old = good.clone();
    old[2] = 0;
    cases.push(("old version", recrc(old), ProtocolError::OldVersion(0)));
    let mut newer = good.clone();
    newer[2] = 2;
    cases.push(("newer version", recrc(newer), ProtocolError::UnsupportedVersion(2)));
    cases.push(("truncated", good[..good.len() - 1].to_vec(), ProtocolError::Truncated));
    cases.push(("header only", good[..10].to_vec(), ProtocolError::Truncated));
    let mut long = good.clone();
    long.push(0);
    cases.push(("trailing byte", long, ProtocolError::BadLength));
    let mut magic = good.clone();
    magic[0] = b'X';
    cases.push(("not vlp", magic, ProtocolError::BadMagic));
    let low = Tone {
        frequency_mhz: 100_000,
        duty_bp: 5000,
    };
    cases.push((
        "frequency out of range",
        frame(&key, 5, Command::SetTone(low)),
        ProtocolError::OutOfRange("frequency"),
    ));
    let wide = Tone {
        frequency_mhz: 2_000_000,
        duty_bp: 9900,
    };
    cases.push((
        "duty out of range",
        frame(&key, 5, Command::SetTone(wide)),
        ProtocolError::OutOfRange("duty"),
    ));
    cases.push((
        "position out of range",
        frame(&key, 5, Command::SetPosition([0, i32::MAX, 0])),
        ProtocolError::OutOfRange("position"),
    ));
    let mut unknown = good.clone();
    unknown[3] = 42;
    let n = unknown.len() - 20;
    let t = hmac_sha256(&key, &[&unknown[..n]]);
    unknown[n..n + 16].copy_from_slice(&t[..16]);
    cases.push(("unknown command", recrc(unknown), ProtocolError::UnknownCommand(42)));
    for (what, bytes, expected) in cases {
        let mut lamp = new_lamp();
        let (out, reply) = send(&mut lamp, &bytes);
        assert_eq!(out.result, Err(expected), "{what}");
        assert_eq!(reply.status, expected.code(), "{what}");
        assert_eq!(*lamp.staged(), LampConfig::UNCONFIGURED, "{what} changed the lamp");
    }
    // The five, each distinct from the others.
    let five = [
        ProtocolError::BadCrc,
        ProtocolError::BadTag,
        ProtocolError::OldVersion(0),
        ProtocolError::Truncated,
        ProtocolError::OutOfRange("duty"),
    ]
    .map(|e| e.code());
    let distinct: std::collections::BTreeSet<u8> = five.into_iter().collect();
    assert_eq!(distinct.len(), 5, "{five:?}");
    // The good frame itself is accepted (so the cases above fail for
    // their own reason only).
    assert_eq!(send(&mut new_lamp(), &good).0.result, Ok(Command::SetTone(tone())));
}

#[test]
fn a_tone_the_lamps_timer_cannot_make_is_refused() {
    let slow = Timer {
        clock_hz: 1_000_000,
        counter_bits: 8,
        max_prescaler: 1,
    };
    let boot = Boot::load(&[], &[], &slow);
    let key = lamp_key(&INSTALLATION, MAC);
    let mut lamp = Lamp::new(key, MAC, slow, &boot);
    let (out, _) = send(&mut lamp, &frame(&key, 1, Command::SetTone(tone())));
    assert_eq!(out.result, Err(ProtocolError::OutOfRange("frequency")));
}

proptest! {
    /// Random bytes, or a signed frame with bytes changed, never change
    /// the lamp, and never panic it.
    #[test]
    fn nothing_unsigned_is_ever_accepted(
        junk in proptest::collection::vec(any::<u8>(), 0..140),
        at in 0usize..60,
        xor in 1u8..=255,
        prefix in any::<bool>(),
    ) {
        let mut lamp = new_lamp();
        let mut bytes = junk.clone();
        if prefix && bytes.len() >= 3 {
            // Make it look like a frame so the deeper checks are reached.
            bytes[0] = b'V';
            bytes[1] = b'L';
            bytes[2] = 1;
        }
        let mut reply = [0u8; REPLY_MAX];
        let out = lamp.handle(&bytes, &mut reply);
        prop_assert!(out.result.is_err());
        prop_assert_eq!(*lamp.staged(), LampConfig::UNCONFIGURED);

        let key = lamp_key(&INSTALLATION, MAC);
        let original = frame(&key, 9, Command::SetId(1234));
        let mut signed = original.clone();
        let i = at % signed.len();
        signed[i] ^= xor;
        let signed = if prefix { recrc(signed) } else { signed };
        // A change to the CRC alone, redone, is the signed frame itself.
        prop_assume!(signed != original);
        let out = lamp.handle(&signed, &mut reply);
        prop_assert!(out.result.is_err(), "a changed frame was accepted: {:?}", out.result);
        prop_assert_eq!(*lamp.staged(), LampConfig::UNCONFIGURED);
    }
}

#[test]
fn signed_frames_it_cannot_read_are_refused_and_change_nothing() {
    use vlp_lamp::protocol::{PAYLOAD_MAX, encode_raw_command};
    let key = lamp_key(&INSTALLATION, MAC);
    let mut lamp = new_lamp();
    let mut out = [0u8; COMMAND_MAX];
    assert!(encode_raw_command(&key, MAC, 1, 1, &[0; PAYLOAD_MAX + 1], &mut out).is_none());
    // The tool's own command, byte for byte, through the raw path.
    let n = encode_raw_command(&key, MAC, 1, 1, &1234u16.to_le_bytes(), &mut out).unwrap();
    assert_eq!(out[..n], frame(&key, 1, Command::SetId(1234))[..]);
    for (counter, opcode, payload, error) in [
        (2, 99u8, &[][..], ProtocolError::UnknownCommand(99)),
        (3, 1, &[1, 2, 3][..], ProtocolError::BadPayload),
        (4, 7, &[0][..], ProtocolError::BadPayload),
    ] {
        let n = encode_raw_command(&key, MAC, counter, opcode, payload, &mut out).unwrap();
        let (outcome, reply) = send(&mut lamp, &out[..n]);
        assert_eq!(outcome.result, Err(error), "opcode {opcode}");
        assert_eq!(
            (reply.opcode, reply.counter, reply.status),
            (opcode, counter, error.code())
        );
        assert_eq!(*lamp.staged(), LampConfig::UNCONFIGURED);
    }
}

#[test]
fn the_sizes_are_those_of_the_spec() {
    // docs/lamp-protocol.md gives these; a change here is a change there.
    assert_eq!(COMMAND_MAX, 103);
    assert_eq!(REPLY_MAX, 192);
    assert_eq!(STORE_LEN, 92);
    assert_eq!(LampConfig::ENCODED_LEN, 70);
    assert_eq!(protocol::READBACK_LEN, 152);
}
