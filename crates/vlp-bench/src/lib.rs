//! vlp's benchmarks: `cargo bench -p vlp-bench --bench NAME` with `NAME` one
//! of `render` (the simulator's frame), `locate` (decoding, detection,
//! recognition and solve of one 2048x1536 frame, whole-frame and tracked)
//! and `recognize` (one lamp region, proximity and trained). The figures and
//! the machine they were measured on are in `BENCHMARKS.md`.
//!
//! The library is empty: the benchmarks are in `benches/`, and this crate
//! exists so that their dependency (criterion) is not built by the tests.
