//! What the CLI tests share: running the `vlp` binary (to succeed or to
//! fail), a path as text, the seed's platform with a driving robot, the
//! Python peers.
// Without the `ros2` feature, the part only the ROS test uses is unused.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `vlp` with `args` and returns what it did.
pub fn vlp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlp"))
        .args(args)
        .output()
        .expect("run vlp")
}

/// Runs `vlp args`, which must succeed, and returns its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = vlp(args);
    assert!(
        out.status.success(),
        "vlp {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `vlp args`, which must fail, and returns its stderr.
pub fn fails(args: &[&str]) -> String {
    refused(vlp(args))
}

/// The stdout of a run that must have succeeded.
pub fn succeeds(out: Output) -> String {
    assert!(
        out.status.success(),
        "vlp failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The stderr of a run that must have failed.
pub fn refused(out: Output) -> String {
    assert!(!out.status.success(), "vlp should have failed");
    String::from_utf8(out.stderr).unwrap()
}

/// The JSON objects of a text of JSON lines.
pub fn json_lines(text: &str) -> Vec<serde_json::Value> {
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Writes `dir/drive.toml`: the seed's platform, the robot driving 0.6 m at
/// 0.3 m/s (30 frames at 15 frames/s), with the given seed.
pub fn drive_scenario(dir: &Path, seed: u64) -> PathBuf {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper");
    let scenario = dir.join("drive.toml");
    std::fs::write(
        &scenario,
        format!(
            "name = \"drive\"\nseed = {seed}\nframe_rate = 15.0\nmap_file = \"{}\"\ncamera_file = \"{}\"\n\
             [trajectory]\nkind = \"path\"\nwaypoints = [[0.4, 0.5], [1.0, 0.6]]\nz = 0.25\nspeed = 0.3\nyaw_offset = 0.3\n",
            s(&examples.join("map.toml")),
            s(&examples.join("camera.yaml"))
        ),
    )
    .unwrap();
    scenario
}

/// The Python of the interop peers (`VLP_PYTHON`), or `None` to skip; with
/// `VLP_REQUIRE_PEERS` set (as `.ci/run` does) a missing one is a failure.
pub fn python_peer(needs: &str) -> Option<PathBuf> {
    match std::env::var_os("VLP_PYTHON") {
        Some(p) => Some(p.into()),
        None if std::env::var_os("VLP_REQUIRE_PEERS").is_some() => {
            panic!("VLP_REQUIRE_PEERS is set but VLP_PYTHON is not")
        }
        None => {
            eprintln!("skipped: set VLP_PYTHON to a Python with {needs} (.ci/run does)");
            None
        }
    }
}
