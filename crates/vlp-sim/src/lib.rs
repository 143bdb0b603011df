//! The vlp simulator: physically based rolling-shutter frames of ceiling
//! lamps, with their ground truth. It depends on no vision crate: it is the
//! pipeline's independent oracle.
//!
//! Conventions: those of the contract (see `vlp-core`). The frame timestamp
//! `t` is the exposure midpoint of the middle row; row r's exposure window is
//! `[t0 + r * line_time, t0 + r * line_time + exposure_time]`. Signals are in
//! full-scale units (1.0 = saturation) until quantised. Every random choice
//! comes from a stream derived from the scenario seed and the frame index
//! ([`rng`]), so a seed fixes every frame bit for bit, in any order and on
//! any number of threads.
//!
//! What is modelled, per lamp: an emitting disk or rectangle (exact
//! coverage of each pixel's footprint, supersampled on the edge), flat or
//! with a real lamp's radiance (a diffuser's falloff and glow, LED chips
//! behind a clear cover, a frosted panel; [`lamp`]), whose opaque housing
//! hides the lamps behind it (a lower lamp in front of a higher one; the
//! hidden lamp's truth is then not `complete`), lens distortion and
//! defocus, the tone (off the map's by the lamp's fixed offset) integrated
//! exactly over each row's exposure, cos^4 vignetting, a halo of scattered
//! light; per sensor: ambient light, shot and read noise, black level,
//! saturation, fixed hot pixels, radiation specks and streaks. Errors of a
//! real installation: principal-point offset, mount tilt, focal-length
//! error, lamp position errors ([`scenario::Installation`]). Lamps that die,
//! dim or drift in tone while a recording runs ([`fault`]).

pub mod builtin;
pub mod fault;
pub mod lamp;
pub mod render;
pub mod rng;
pub mod scenario;
pub mod sensor;
pub mod waveform;

pub use builtin::{BUILTINS, builtin};
pub use fault::{FaultArg, LampFault};
pub use lamp::{Emitter, RadianceProfile};
pub use render::{FrameSpec, Renderer, RendererConfig, SimError, SimLamp};
pub use scenario::{
    CameraSpec, Heading, Installation, LampInstallation, OdometrySpec, Scenario, ScenarioSpec, Trajectory,
};
pub use sensor::SensorConfig;
pub use waveform::Waveform;
