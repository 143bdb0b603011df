//! `vlp`'s command line end to end, a module per command. One test binary,
//! so that the whole stack (Zenoh with the `ros2` feature) is linked once,
//! and the slow tests of all commands share the cores.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod bags;
mod calibrate;
mod common;
mod lamps;
mod locate;
mod registry;
mod ros;
mod simulate;
mod survey;
mod track;
mod train;
