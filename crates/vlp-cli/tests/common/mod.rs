//! What the CLI tests share: running the `vlp` binary.

use std::process::{Command, Output};

/// Runs `vlp` with `args` and returns what it did.
pub fn vlp(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vlp"))
        .args(args)
        .output()
        .expect("run vlp")
}
