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
pub const TARGETS: [(&str, Target); 5] = [
    ("map", map),
    ("camera", camera),
    ("image", image),
    ("lamp_protocol", lamp_protocol),
    ("ros_image", ros_image),
];
