//! The sensor and its defects: noise, saturation, hot pixels, radiation hits.
//!
//! Units: signals are in "full scale" units, 1.0 = the pixel's full well
//! (saturation); charges in electrons.

use rand::Rng;
use rand_distr::{Distribution, Exp, Poisson, StandardNormal};
use serde::{Deserialize, Serialize};

/// Everything about the sensor and the light that is not geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Sub-samples per pixel side where a lamp's edge crosses a pixel.
    pub supersampling: u32,
    /// Signal of a fully covered pixel looking straight at a lamp that is
    /// on for the whole exposure (full-scale units; > 1 saturates).
    pub lamp_level: f64,
    /// Natural vignetting: irradiance falls as cos^4 of the field angle.
    pub vignetting: bool,
    /// Uniform ambient light (full-scale units, before vignetting).
    pub ambient: f64,
    /// Fraction of a lamp's light scattered into a halo around it.
    pub bloom_strength: f64,
    /// Width (standard deviation, pixels) of the halo.
    pub bloom_sigma_px: f64,
    /// The lens's defocus blur of the lamps' images (Gaussian standard
    /// deviation, pixels; 0: in focus).
    #[serde(skip_serializing_if = "is_zero")]
    pub defocus_px: f64,
    /// Photon shot noise on.
    pub shot_noise: bool,
    /// Electrons at saturation.
    pub full_well_e: f64,
    /// Read noise, electrons RMS.
    pub read_noise_e: f64,
    /// Black level added to every pixel (full-scale units).
    pub dark_level: f64,
    /// Fraction of pixels that are hot (fixed for the sensor).
    pub hot_pixel_fraction: f64,
    /// Signal range of a hot pixel, full-scale units.
    pub hot_pixel_level: [f64; 2],
    /// Mean number of radiation specks per frame (Poisson).
    pub speck_rate: f64,
    /// Mean charge of a speck's centre pixel, full-scale units (exponential).
    pub speck_amplitude: f64,
    /// Mean number of radiation streaks per frame (Poisson).
    pub streak_rate: f64,
    /// Length range of a streak, pixels.
    pub streak_length_px: [f64; 2],
    /// Mean charge per pixel of track, full-scale units.
    pub streak_amplitude: f64,
    /// Output bits per sample: 8 or 16.
    pub bit_depth: u8,
    /// Seed of the sensor's fixed pattern (its hot pixels): the same camera
    /// has the same defects in every recording.
    pub pattern_seed: u64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self::realistic()
    }
}

impl SensorConfig {
    /// A realistic industrial CMOS camera at short exposure in a low-dose
    /// area: mild noise, a few hot pixels, some radiation hits.
    pub fn realistic() -> Self {
        Self {
            supersampling: 8,
            lamp_level: 1.3,
            vignetting: true,
            ambient: 0.02,
            bloom_strength: 0.05,
            bloom_sigma_px: 6.0,
            defocus_px: 0.0,
            shot_noise: true,
            full_well_e: 10_000.0,
            read_noise_e: 8.0,
            dark_level: 0.01,
            hot_pixel_fraction: 5e-5,
            hot_pixel_level: [0.15, 1.0],
            speck_rate: 30.0,
            speck_amplitude: 0.6,
            streak_rate: 2.0,
            streak_length_px: [6.0, 40.0],
            streak_amplitude: 0.5,
            bit_depth: 8,
            pattern_seed: 1,
        }
    }

    /// A perfect sensor: no noise, no defects, no ambient light, no halo,
    /// no saturation of the lamps (for tests against geometry).
    pub fn ideal() -> Self {
        Self {
            lamp_level: 0.8,
            vignetting: false,
            ambient: 0.0,
            bloom_strength: 0.0,
            dark_level: 0.0,
            ..Self::realistic().without_noise()
        }
    }

    /// The same sensor with every random effect off (shot and read noise,
    /// hot pixels, radiation); deterministic light (ambient, halo) stays.
    pub fn without_noise(mut self) -> Self {
        self.shot_noise = false;
        self.read_noise_e = 0.0;
        self.hot_pixel_fraction = 0.0;
        self.speck_rate = 0.0;
        self.streak_rate = 0.0;
        self
    }

    /// Checks every value; the error names the field.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((name, format!("{v} must be finite and >= 0")))
            }
        };
        if !(1..=32).contains(&self.supersampling) {
            return Err((
                "supersampling",
                format!("{} is out of range 1..=32", self.supersampling),
            ));
        }
        pos("lamp_level", self.lamp_level)?;
        pos("ambient", self.ambient)?;
        pos("bloom_strength", self.bloom_strength)?;
        pos("bloom_sigma_px", self.bloom_sigma_px)?;
        if !(self.defocus_px.is_finite() && (0.0..=20.0).contains(&self.defocus_px)) {
            return Err(("defocus_px", format!("{} is out of range [0, 20] px", self.defocus_px)));
        }
        if self.bloom_strength > 0.0 && !(self.bloom_sigma_px > 0.0 && self.bloom_sigma_px <= 100.0) {
            return Err((
                "bloom_sigma_px",
                format!("{} is out of range (0, 100]", self.bloom_sigma_px),
            ));
        }
        if !(self.full_well_e.is_finite() && self.full_well_e >= 1.0) {
            return Err(("full_well_e", format!("{} must be >= 1", self.full_well_e)));
        }
        pos("read_noise_e", self.read_noise_e)?;
        pos("dark_level", self.dark_level)?;
        if !(0.0..=0.1).contains(&self.hot_pixel_fraction) {
            return Err((
                "hot_pixel_fraction",
                format!("{} is out of range [0, 0.1]", self.hot_pixel_fraction),
            ));
        }
        let [a, b] = self.hot_pixel_level;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b) {
            return Err(("hot_pixel_level", format!("[{a}, {b}] is not a range of levels")));
        }
        for (name, rate) in [("speck_rate", self.speck_rate), ("streak_rate", self.streak_rate)] {
            if !(rate.is_finite() && (0.0..=100_000.0).contains(&rate)) {
                return Err((name, format!("{rate} is out of range [0, 100000]")));
            }
        }
        pos("speck_amplitude", self.speck_amplitude)?;
        pos("streak_amplitude", self.streak_amplitude)?;
        let [l0, l1] = self.streak_length_px;
        if !(l0.is_finite() && l1.is_finite() && 0.0 < l0 && l0 <= l1 && l1 <= 10_000.0) {
            return Err(("streak_length_px", format!("[{l0}, {l1}] is not a range of lengths")));
        }
        if self.bit_depth != 8 && self.bit_depth != 16 {
            return Err(("bit_depth", format!("{} must be 8 or 16", self.bit_depth)));
        }
        Ok(())
    }

    /// The largest output value.
    pub fn max_value(&self) -> u16 {
        if self.bit_depth == 8 { 255 } else { u16::MAX }
    }
}

/// The fixed pattern of a sensor: its hot pixels, as (index, level).
pub fn hot_pixels<R: Rng>(cfg: &SensorConfig, width: u32, height: u32, rng: &mut R) -> Vec<(usize, f32)> {
    let n = width as usize * height as usize;
    let count = (cfg.hot_pixel_fraction * n as f64).round() as usize;
    let [lo, hi] = cfg.hot_pixel_level;
    (0..count)
        .map(|_| {
            let idx = rng.random_range(0..n.max(1));
            let level = lo + (hi - lo) * rng.random::<f64>();
            (idx, level as f32)
        })
        .collect()
}

/// Adds one frame's radiation hits (specks and streaks) to a signal buffer.
pub fn add_radiation<R: Rng>(cfg: &SensorConfig, signal: &mut [f32], width: u32, height: u32, rng: &mut R) {
    let (w, h) = (width as usize, height as usize);
    let mut deposit = |x: f64, y: f64, q: f64| {
        // Bilinear splat keeps sub-pixel track positions.
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        for (dx, dy, wgt) in [
            (0, 0, (1.0 - fx) * (1.0 - fy)),
            (1, 0, fx * (1.0 - fy)),
            (0, 1, (1.0 - fx) * fy),
            (1, 1, fx * fy),
        ] {
            let (xi, yi) = (x0 as i64 + dx, y0 as i64 + dy);
            if xi >= 0
                && yi >= 0
                && (xi as usize) < w
                && (yi as usize) < h
                && let Some(p) = signal.get_mut(yi as usize * w + xi as usize)
            {
                *p += (q * wgt) as f32;
            }
        }
    };
    let count = |rate: f64, rng: &mut R| -> u64 {
        if rate <= 0.0 {
            return 0;
        }
        Poisson::new(rate).map(|p| p.sample(rng) as u64).unwrap_or(0)
    };
    let n_specks = count(cfg.speck_rate, rng);
    let amp = Exp::new(1.0 / cfg.speck_amplitude.max(1e-9)).ok();
    for _ in 0..n_specks {
        let x = rng.random::<f64>() * w as f64;
        let y = rng.random::<f64>() * h as f64;
        let q = amp.map(|a| a.sample(rng)).unwrap_or(0.0) + 0.05;
        deposit(x, y, q);
        // Charge sharing to the neighbours of the struck pixel.
        let share = 0.25 * rng.random::<f64>();
        for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            deposit(x + dx, y + dy, q * share);
        }
    }
    let n_streaks = count(cfg.streak_rate, rng);
    let [l0, l1] = cfg.streak_length_px;
    for _ in 0..n_streaks {
        let x = rng.random::<f64>() * w as f64;
        let y = rng.random::<f64>() * h as f64;
        let len = l0 + (l1 - l0) * rng.random::<f64>();
        let angle = rng.random::<f64>() * std::f64::consts::TAU;
        let (c, s) = (angle.cos(), angle.sin());
        let q = cfg.streak_amplitude * (0.5 + rng.random::<f64>());
        let steps = (len * 2.0).ceil().max(1.0) as u32;
        for i in 0..=steps {
            let d = len * f64::from(i) / f64::from(steps);
            // Energy loss fluctuates along the track.
            let fluct = 0.6 + 0.8 * rng.random::<f64>();
            deposit(x + c * d, y + s * d, q * fluct * 0.5);
        }
    }
}

/// Turns a signal buffer (full-scale units) into samples: shot and read
/// noise, black level, saturation, quantisation.
pub fn expose<R: Rng>(cfg: &SensorConfig, signal: &[f32], out: &mut [u16], rng: &mut R) {
    let max = f64::from(cfg.max_value());
    let fw = cfg.full_well_e;
    let read2 = cfg.read_noise_e * cfg.read_noise_e;
    let noisy = cfg.shot_noise || cfg.read_noise_e > 0.0;
    for (o, &s) in out.iter_mut().zip(signal) {
        let mut e = f64::from(s).max(0.0) * fw;
        if noisy {
            let var = if cfg.shot_noise { e + read2 } else { read2 };
            let g: f64 = rng.sample(StandardNormal);
            e += var.sqrt() * g;
        }
        let v = (e / fw + cfg.dark_level).clamp(0.0, 1.0);
        // `round` for a value >= 0, without the libm call (a tenth of a
        // frame's rendering time otherwise).
        *o = (v * max + 0.5) as u16;
    }
}
