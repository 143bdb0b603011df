//! Deterministic random streams: every frame and every purpose gets its own
//! generator derived from the scenario seed, so results do not depend on
//! rendering order or thread count.

use rand_pcg::Pcg64Mcg;

/// Purposes of random numbers, each an independent stream.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub enum Stream {
    /// Lamp installation errors.
    Installation = 1,
    /// The sensor's fixed pattern (hot pixels).
    Sensor = 2,
    /// Headings and other trajectory choices.
    Trajectory = 3,
    /// Per-frame lamp phases.
    Phases = 4,
    /// Per-frame noise and radiation.
    Noise = 5,
    /// The wheel odometry's errors.
    Odometry = 6,
    /// The IMU's noise.
    Imu = 7,
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The generator for one purpose and index (e.g. a frame number).
pub fn stream(seed: u64, purpose: Stream, index: u64) -> Pcg64Mcg {
    let a = splitmix(seed ^ splitmix(purpose as u64));
    let b = splitmix(a ^ splitmix(index.wrapping_add(0x5851_F42D_4C95_7F2D)));
    let state = (u128::from(a) << 64) | u128::from(b);
    Pcg64Mcg::new(state | 1)
}
