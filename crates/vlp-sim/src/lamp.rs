//! What a real lamp looks like from below: its outline (a disk or a
//! rectangle) and how its radiance varies over it and just past it.
//!
//! Positions here are offsets from the lamp's centre on its own plane,
//! metres, in world axes (x, y). A rectangle's length axis is at `yaw` from
//! world +x.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use vlp_core::LampShape;

/// How a lamp's emitting surface shines (contract §2, "real lamps").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RadianceProfile {
    /// Uniformly bright (the ideal lamp).
    #[default]
    Flat,
    /// A diffuser: a raised cosine from the centre, down to
    /// [`DIFFUSE_RIM`] at the rim, and a glow past the rim.
    Diffuse,
    /// LED chips behind a clear cover: square chips on a square grid with
    /// dark gaps, the cover faintly lit between them.
    LedArray,
    /// A frosted panel: almost flat, a soft edge and a faint glow.
    Panel,
}

impl RadianceProfile {
    /// Every profile, with its name in files and on the command line.
    pub const ALL: [(RadianceProfile, &'static str); 4] = [
        (RadianceProfile::Flat, "flat"),
        (RadianceProfile::Diffuse, "diffuse"),
        (RadianceProfile::LedArray, "led-array"),
        (RadianceProfile::Panel, "panel"),
    ];
}

impl std::str::FromStr for RadianceProfile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .iter()
            .find(|(_, name)| *name == s)
            .map(|(p, _)| *p)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|(_, n)| *n).collect();
                format!("unknown radiance profile `{s}` (known: {})", names.join(", "))
            })
    }
}

/// A diffuser's radiance at its rim, relative to its centre.
pub const DIFFUSE_RIM: f64 = 0.4;
/// A diffuser's glow just past the rim, relative to its centre, falling by
/// `e` every [`DIFFUSE_GLOW_LENGTH`] of the lamp's smallest half-extent.
pub const DIFFUSE_GLOW: f64 = 0.12;
/// See [`DIFFUSE_GLOW`].
pub const DIFFUSE_GLOW_LENGTH: f64 = 0.15;
/// Chips across the smallest extent of an LED array's outline.
pub const LED_CHIPS_ACROSS: f64 = 7.0;
/// A chip's side as a fraction of the grid's pitch.
pub const LED_CHIP_FILL: f64 = 0.45;
/// The clear cover's radiance between the chips, relative to a chip's.
pub const LED_COVER: f64 = 0.08;

/// A glow this many decay lengths past the rim is taken as zero.
const GLOW_REACH: f64 = 6.0;

/// A lamp's outline and radiance, built once per lamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Emitter {
    /// Disk radius, or half length and half width, metres.
    half: [f64; 2],
    disk: bool,
    /// `cos(yaw), sin(yaw)` of a rectangle's length axis.
    axis: [f64; 2],
    profile: RadianceProfile,
}

impl Emitter {
    /// The emitter of a lamp of this shape (`radius` for a disk).
    pub fn new(shape: LampShape, radius: f64, profile: RadianceProfile) -> Self {
        match shape {
            LampShape::Disk => Self {
                half: [radius, radius],
                disk: true,
                axis: [1.0, 0.0],
                profile,
            },
            LampShape::Rectangle { length, width, yaw } => Self {
                half: [0.5 * length, 0.5 * width],
                disk: false,
                axis: [yaw.cos(), yaw.sin()],
                profile,
            },
        }
    }

    /// The radiance profile.
    pub fn profile(&self) -> RadianceProfile {
        self.profile
    }

    /// Whether the lamp is a flat disk or rectangle with a hard edge (the
    /// renderer's exact coverage path).
    pub fn is_flat(&self) -> bool {
        self.profile == RadianceProfile::Flat
    }

    /// The smallest half-extent (a disk's radius, a rectangle's half
    /// width), metres.
    pub fn min_half(&self) -> f64 {
        self.half[1]
    }

    /// The offset in the lamp's own axes (length, width).
    fn local(&self, p: Vector2<f64>) -> Vector2<f64> {
        let [c, s] = self.axis;
        Vector2::new(c * p.x + s * p.y, -s * p.x + c * p.y)
    }

    /// Signed distance to the outline, metres: negative inside.
    pub fn signed_distance(&self, p: Vector2<f64>) -> f64 {
        if self.disk {
            return p.norm() - self.half[0];
        }
        let q = self.local(p);
        let d = Vector2::new(q.x.abs() - self.half[0], q.y.abs() - self.half[1]);
        let outside = Vector2::new(d.x.max(0.0), d.y.max(0.0)).norm();
        outside + d.x.max(d.y).min(0.0)
    }

    /// Whether a point is inside the outline. A disk's test is on the
    /// squared distance, as the flat renderer always did.
    pub fn contains(&self, p: Vector2<f64>) -> bool {
        if self.disk {
            return p.norm_squared() <= self.half[0] * self.half[0];
        }
        let q = self.local(p);
        q.x.abs() <= self.half[0] && q.y.abs() <= self.half[1]
    }

    /// How far past the outline any light reaches, metres.
    pub fn reach(&self) -> f64 {
        match self.profile {
            RadianceProfile::Diffuse => GLOW_REACH * DIFFUSE_GLOW_LENGTH * self.min_half(),
            RadianceProfile::Panel => GLOW_REACH * 0.05 * self.min_half(),
            RadianceProfile::Flat | RadianceProfile::LedArray => 0.0,
        }
    }

    /// Whether the radiance has detail finer than a smooth falloff (the
    /// renderer then supersamples every pixel of the lamp).
    pub fn is_fine(&self) -> bool {
        self.profile == RadianceProfile::LedArray
    }

    /// Radiance at an offset from the centre, relative to the lamp's
    /// nominal brightness (1 for a flat lamp inside its outline).
    pub fn radiance(&self, p: Vector2<f64>) -> f64 {
        let sd = self.signed_distance(p);
        let m = self.min_half();
        match self.profile {
            RadianceProfile::Flat => f64::from(u8::from(self.contains(p))),
            RadianceProfile::Diffuse => {
                if sd <= 0.0 {
                    // A raised cosine over the depth inside the outline:
                    // 1 at the centre of a disk, DIFFUSE_RIM at the rim.
                    let depth = (-sd / m).min(1.0);
                    DIFFUSE_RIM + (1.0 - DIFFUSE_RIM) * 0.5 * (1.0 - (std::f64::consts::PI * depth).cos())
                } else {
                    glow(sd, DIFFUSE_GLOW, DIFFUSE_GLOW_LENGTH * m)
                }
            }
            RadianceProfile::Panel => {
                if sd <= 0.0 {
                    0.85 + 0.15 * (-sd / (0.2 * m)).min(1.0)
                } else {
                    glow(sd, 0.05, 0.05 * m)
                }
            }
            RadianceProfile::LedArray => {
                if sd > 0.0 {
                    return 0.0;
                }
                let pitch = 2.0 * m / LED_CHIPS_ACROSS;
                let half_chip = 0.5 * LED_CHIP_FILL * pitch;
                let q = self.local(p);
                // Chips centred on the grid's nodes (one at the centre),
                // only where the whole chip lies inside the outline.
                let node = Vector2::new((q.x / pitch).round() * pitch, (q.y / pitch).round() * pitch);
                let on_chip = (q.x - node.x).abs() <= half_chip && (q.y - node.y).abs() <= half_chip;
                let node_world = {
                    let [c, s] = self.axis;
                    Vector2::new(c * node.x - s * node.y, s * node.x + c * node.y)
                };
                let chip_inside = self.signed_distance(node_world) <= -half_chip * std::f64::consts::SQRT_2;
                if on_chip && chip_inside { 1.0 } else { LED_COVER }
            }
        }
    }

    /// `count` points on the outline grown by `grow` metres, as offsets
    /// from the centre in world axes.
    pub fn boundary(&self, count: usize, grow: f64) -> Vec<Vector2<f64>> {
        let [c, s] = self.axis;
        (0..count)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / count as f64;
                if self.disk {
                    let r = self.half[0] + grow;
                    return Vector2::new(r * a.cos(), r * a.sin());
                }
                // The rectangle's perimeter by arc length from a corner.
                let (hl, hw) = (self.half[0] + grow, self.half[1] + grow);
                let perimeter = 4.0 * (hl + hw);
                let t = perimeter * k as f64 / count as f64;
                // Along the bottom, right, top and left sides in turn.
                let sides = [2.0 * hl, 2.0 * hw, 2.0 * hl, 2.0 * hw];
                let (mut side, mut along) = (0, t);
                while side < 3 && along >= sides[side] {
                    along -= sides[side];
                    side += 1;
                }
                let q = match side {
                    0 => Vector2::new(-hl + along, -hw),
                    1 => Vector2::new(hl, -hw + along),
                    2 => Vector2::new(hl - along, hw),
                    _ => Vector2::new(-hl, hw - along),
                };
                Vector2::new(c * q.x - s * q.y, s * q.x + c * q.y)
            })
            .collect()
    }
}

fn glow(past_rim: f64, level: f64, length: f64) -> f64 {
    if past_rim >= GLOW_REACH * length {
        0.0
    } else {
        level * (-past_rim / length).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rectangle_s_signed_distance_is_the_distance_to_its_edge() {
        let e = Emitter::new(
            LampShape::Rectangle {
                length: 1.2,
                width: 0.2,
                yaw: std::f64::consts::FRAC_PI_2,
            },
            0.0,
            RadianceProfile::Flat,
        );
        // The length axis along world +y.
        assert!((e.signed_distance(Vector2::new(0.0, 0.0)) + 0.1).abs() < 1e-12);
        assert!((e.signed_distance(Vector2::new(0.0, 0.7)) - 0.1).abs() < 1e-12);
        assert!((e.signed_distance(Vector2::new(0.2, 0.0)) - 0.1).abs() < 1e-12);
        // Past a corner: the distance to the corner.
        assert!((e.signed_distance(Vector2::new(0.4, 0.9)) - 0.3f64.hypot(0.3)).abs() < 1e-12);
        assert!(e.contains(Vector2::new(0.09, 0.59)) && !e.contains(Vector2::new(0.11, 0.0)));
    }

    #[test]
    fn profiles_fall_towards_the_rim_and_glow_past_it() {
        let d = Emitter::new(LampShape::Disk, 0.1, RadianceProfile::Diffuse);
        assert!((d.radiance(Vector2::zeros()) - 1.0).abs() < 1e-12);
        assert!((d.radiance(Vector2::new(0.1, 0.0)) - DIFFUSE_RIM).abs() < 1e-12);
        let just_past = d.radiance(Vector2::new(0.1001, 0.0));
        assert!(just_past > 0.9 * DIFFUSE_GLOW && just_past <= DIFFUSE_GLOW);
        assert_eq!(d.radiance(Vector2::new(0.1 + d.reach() + 1e-9, 0.0)), 0.0);
        let flat = Emitter::new(LampShape::Disk, 0.1, RadianceProfile::Flat);
        assert_eq!(flat.radiance(Vector2::new(0.0999, 0.0)), 1.0);
        assert_eq!(flat.radiance(Vector2::new(0.1001, 0.0)), 0.0);
        assert_eq!(flat.reach(), 0.0);
    }

    #[test]
    fn an_led_array_is_chips_and_gaps_symmetric_about_the_centre() {
        let e = Emitter::new(LampShape::Disk, 0.07, RadianceProfile::LedArray);
        assert_eq!(e.radiance(Vector2::zeros()), 1.0);
        let pitch = 0.14 / LED_CHIPS_ACROSS;
        assert_eq!(e.radiance(Vector2::new(0.5 * pitch, 0.0)), LED_COVER);
        // Point symmetry: the image of the chips is centred on the lamp.
        for k in 0..500 {
            let p = Vector2::new((f64::from(k) * 0.37).sin() * 0.07, (f64::from(k) * 0.73).cos() * 0.07);
            assert_eq!(e.radiance(p), e.radiance(-p));
        }
        assert_eq!(e.radiance(Vector2::new(0.071, 0.0)), 0.0);
    }

    #[test]
    fn boundary_points_lie_on_the_grown_outline() {
        for shape in [
            LampShape::Disk,
            LampShape::Rectangle {
                length: 0.6,
                width: 0.3,
                yaw: 0.4,
            },
        ] {
            let e = Emitter::new(shape, 0.2, RadianceProfile::Flat);
            // On a rectangle's grown box, the corners are farther out.
            for p in e.boundary(40, 0.01) {
                let d = e.signed_distance(p);
                assert!(
                    d > 0.01 - 1e-9 && d < 0.01 * std::f64::consts::SQRT_2 + 1e-9,
                    "{shape:?} {p}"
                );
            }
        }
    }
}
