//! The fuzz targets' bodies, shared by `cargo fuzz` (`fuzz_targets/`) and
//! the corpus replay among the tests (`crates/vlp-cli/tests/fuzz_corpus.rs`):
//! every input a parser or decoder of outside data may be handed. None may
//! panic, hang or allocate beyond its limits; errors are the answer.

use std::path::Path;

/// A lamp map (TOML).
pub fn map(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = vlp_core::LampMap::from_toml_str(text, "fuzz/map.toml");
    }
}

/// A camera file (YAML).
pub fn camera(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = vlp_core::CameraInfo::from_yaml_str(text, "fuzz/camera.yaml");
    }
}

/// A frame file's bytes (PNG, JPEG, TIFF, PGM), within a camera's size.
pub fn image(data: &[u8]) {
    let limits = vlp_io::ReadLimits {
        max_pixels: 4_000_000,
        ..vlp_io::ReadLimits::default()
    };
    let _ = vlp_io::decode_frame_with(data, Path::new("fuzz/frame"), &limits);
}

/// A lamp's side of the protocol: a command frame as a lamp receives it,
/// the same bytes as a reply the tool reads, and as a lamp's two stored
/// configuration slots at boot.
pub fn lamp_protocol(data: &[u8]) {
    use vlp_lamp::protocol::{Lamp, REPLY_MAX, decode_reply, lamp_key};
    use vlp_lamp::{Boot, Timer};
    let timer = Timer::BLE_SOC;
    let mac = [0xC0, 0x4A, 0, 0, 0, 1];
    let key = lamp_key(&[7; 32], mac);
    let (a, b) = data.split_at(data.len() / 2);
    let boot = Boot::load(a, b, &timer);
    let mut lamp = Lamp::new(key, mac, timer, &boot);
    let mut reply = [0u8; REPLY_MAX];
    let _ = lamp.handle(data, &mut reply);
    let _ = decode_reply(&key, mac, data);
}

/// A lamp's whole session with a tool, past the tag: the input is a
/// sequence of commands `[length, opcode, flags, payload..]`, each sealed
/// with the lamp's key (so the parsers and the state behind the
/// authentication are what is fuzzed), the counter stepping up unless
/// `flags` replays or skips it. What must hold: every reply opens with the
/// lamp's key and names the command's opcode and counter; a refused
/// command changes nothing; a lamp rebooted from what its commits persisted
/// runs what it ran. Each input is also sealed as a lamp's reply, for the
/// tool's reader.
pub fn lamp_session(data: &[u8]) {
    use vlp_lamp::protocol::{COMMAND_MAX, Lamp, REPLY_MAX, decode_reply, encode_raw_command, encode_reply, lamp_key};
    use vlp_lamp::{Boot, STORE_LEN, Slot, Timer};
    let timer = Timer::BLE_SOC;
    let mac = [0xC0, 0x4A, 0, 0, 0, 2];
    let key = lamp_key(&[9; 32], mac);
    let mut lamp = Lamp::new(key, mac, timer, &Boot::load(&[], &[], &timer));
    let mut slots = [[0xffu8; STORE_LEN]; 2];
    let (mut counter, mut rest) = (1u64, data);
    let (mut frame, mut reply) = ([0u8; COMMAND_MAX], [0u8; REPLY_MAX]);
    while let [len, opcode, flags, tail @ ..] = rest {
        let n = usize::from(*len % 72).min(tail.len());
        let (payload, next) = tail.split_at(n);
        rest = next;
        counter = match flags % 8 {
            0 => counter.saturating_sub(1),
            1 => counter.saturating_add(1 << 40),
            _ => counter.saturating_add(1),
        };
        let Some(len) = encode_raw_command(&key, mac, counter, *opcode, payload, &mut frame) else {
            assert!(payload.len() > vlp_lamp::protocol::PAYLOAD_MAX);
            continue;
        };
        let before = (*lamp.active(), *lamp.staged());
        let out = lamp.handle(&frame[..len], &mut reply);
        let r = decode_reply(&key, mac, &reply[..out.reply_len]).expect("a lamp's reply opens with its key");
        assert_eq!((r.opcode, r.counter), (*opcode, counter), "the reply names its command");
        assert_eq!(r.status == 0, out.result.is_ok(), "the status is the outcome");
        if out.result.is_err() {
            assert_eq!(
                before,
                (*lamp.active(), *lamp.staged()),
                "a refused command changes nothing"
            );
        }
        if let Some((slot, bytes)) = out.persist {
            slots[usize::from(slot == Slot::B)] = bytes;
        }
        let _ = lamp.schedule();
    }
    let rebooted = Boot::load(&slots[0], &slots[1], &timer);
    assert_eq!(
        rebooted.stored.config,
        *lamp.active(),
        "a reboot runs what was committed"
    );
    let head = (
        data.first().copied().unwrap_or(0),
        counter,
        data.get(1).copied().unwrap_or(0),
    );
    let len = encode_reply(&key, mac, head, data.get(2..).unwrap_or(&[]), &mut reply);
    let _ = decode_reply(&key, mac, &reply[..len]);
}

/// A ROS 2 image message's CDR payload, raw and compressed, as a bag or a
/// topic delivers it.
pub fn ros_image(data: &[u8]) {
    use vlp_ros::Message as _;
    if let Ok(m) = vlp_ros::msg::Image::from_cdr(data) {
        let _ = vlp_ros::frame_from_image(&m);
    }
    if let Ok(m) = vlp_ros::msg::CompressedImage::from_cdr(data) {
        let _ = vlp_ros::frame_from_compressed(&m);
    }
}

/// A target: one input in, nothing out (a panic is the failure).
pub type Target = fn(&[u8]);

/// The targets by name, as `fuzz/corpus/<name>/` holds their inputs.
pub const TARGETS: [(&str, Target); 6] = [
    ("map", map),
    ("camera", camera),
    ("image", image),
    ("lamp_protocol", lamp_protocol),
    ("lamp_session", lamp_session),
    ("ros_image", ros_image),
];
