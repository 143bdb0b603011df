//! A plant-sized survey: a hall of 500 lamps (25 x 20, 1.5 m apart, 3 m
//! up) and a lawnmower drive of 20 000 frames 0.1 m apart under it, each
//! frame seeing the lamps within 2 m (about 5), generated as rays with
//! the detector's noise and odometry steps 1 % long with random walks, not
//! rendered; the nominal map 2 cm (sigma) off. The time is one whole
//! survey (Levenberg-Marquardt to convergence and every lamp's sigmas).
//! `VLP_SURVEY_SCALE=0.25` runs a quarter of it (125 lamps, 5 000
//! frames), to see how time and memory grow.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::print_stdout)]

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use vlp_core::{Lamp, LampMap};
use vlp_survey::{OdometryLink, Sighting, SurveyConfig, SurveyFrame, survey};

const CAMERA_HEIGHT: f64 = 0.25;

struct Plant {
    nominal: LampMap,
    frames: Vec<SurveyFrame>,
    links: Vec<OdometryLink>,
    control: Vec<u16>,
}

fn plant(scale: f64) -> Plant {
    let (nx, ny) = (
        (25.0 * scale.sqrt()).round() as u16,
        (20.0 * scale.sqrt()).round() as u16,
    );
    let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut truth = Vec::new();
    let mut nominal = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            let id = 1 + i * ny + j;
            let at = [1.5 * f64::from(i), 1.5 * f64::from(j), 3.0];
            let lamp = Lamp::coded(id, at, 0.25, 21_000.0, 10);
            let mut off = lamp.clone();
            off.position = [
                at[0] + 0.02 * unit.sample(&mut rng),
                at[1] + 0.02 * unit.sample(&mut rng),
                at[2] + 0.01 * unit.sample(&mut rng),
            ];
            truth.push(lamp);
            nominal.push(off);
        }
    }
    // The four corner lamps are controls: exact in the nominal map.
    let corners = [1, ny, 1 + (nx - 1) * ny, nx * ny];
    for l in &mut nominal {
        if corners.contains(&l.id) {
            l.position = truth[usize::from(l.id - 1)].position;
        }
    }
    // A lawnmower: lanes 0.75 m apart along x, 0.1 m steps, until the
    // frames are used up.
    let frames_wanted = (20_000.0 * scale) as usize;
    let (width, depth) = (1.5 * f64::from(nx - 1), 1.5 * f64::from(ny - 1));
    let lanes = (depth / 0.75).floor() as usize + 1;
    let per_lane = frames_wanted.div_ceil(lanes);
    let mut path = Vec::with_capacity(frames_wanted);
    for lane in 0..lanes {
        let y = 0.75 * lane as f64;
        for k in 0..per_lane {
            let f = k as f64 / (per_lane - 1) as f64;
            let (x, yaw) = if lane % 2 == 0 {
                (f * width, 0.0)
            } else {
                ((1.0 - f) * width, std::f64::consts::PI)
            };
            path.push([x, y, yaw]);
        }
    }
    path.truncate(frames_wanted);
    let ray_noise = 0.1 / 1100.0;
    let mut frames = Vec::with_capacity(path.len());
    let mut links = Vec::with_capacity(path.len());
    let mut start = path[0];
    for (i, p) in path.iter().enumerate() {
        if i > 0 {
            let q = path[i - 1];
            let (s, c) = q[2].sin_cos();
            let (dx, dy) = (p[0] - q[0], p[1] - q[1]);
            let walk = 0.002 * dx.hypot(dy).sqrt() + 1e-4;
            let step = [
                (c * dx + s * dy) * 1.01 + walk * unit.sample(&mut rng),
                (-s * dx + c * dy) * 1.01 + walk * unit.sample(&mut rng),
                (p[2] - q[2]) + walk * unit.sample(&mut rng),
            ];
            links.push(OdometryLink {
                from: i - 1,
                to: i,
                step,
                sigma: [walk; 3],
                dt_s: 0.1,
            });
            let (s0, c0) = start[2].sin_cos();
            start = [
                start[0] + c0 * step[0] - s0 * step[1],
                start[1] + s0 * step[0] + c0 * step[1],
                start[2] + step[2],
            ];
        }
        let (s, c) = p[2].sin_cos();
        let sightings = truth
            .iter()
            .filter(|l| (l.position[0] - p[0]).hypot(l.position[1] - p[1]) <= 2.0)
            .map(|l| {
                let d = Vector2::new(l.position[0] - p[0], l.position[1] - p[1]);
                let ray = Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y) / (l.position[2] - CAMERA_HEIGHT);
                Sighting {
                    lamp: l.id,
                    level_ray: [
                        ray.x + ray_noise * unit.sample(&mut rng),
                        ray.y + ray_noise * unit.sample(&mut rng),
                    ],
                    ray_sigma: ray_noise,
                }
            })
            .collect();
        // The start: the truth at every 50th frame (a located frame), the
        // odometry's dead reckoning from it between.
        if i % 50 == 0 {
            start = *p;
        }
        frames.push(SurveyFrame { start, sightings });
    }
    Plant {
        nominal: LampMap::new(nominal).unwrap(),
        frames,
        links,
        control: corners.to_vec(),
    }
}

fn bench(c: &mut Criterion) {
    let scale: f64 = std::env::var("VLP_SURVEY_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1.0);
    let p = plant(scale);
    let sightings: usize = p.frames.iter().map(|f| f.sightings.len()).sum();
    let cfg = SurveyConfig {
        camera_height_m: CAMERA_HEIGHT,
        lamp_sigma_m: 0.02,
        control: p.control.clone(),
        ..SurveyConfig::default()
    };
    let once = survey(&p.nominal, &p.frames, &p.links, &[], &cfg).unwrap();
    println!(
        "{} lamps, {} frames, {} sightings: {} iterations, cost {:.0} -> {:.0}",
        p.nominal.lamps().len(),
        p.frames.len(),
        sightings,
        once.iterations,
        once.cost[0],
        once.cost[1]
    );
    let mut group = c.benchmark_group("survey");
    group.sample_size(10);
    group.bench_function(
        format!("{} lamps, {} frames", p.nominal.lamps().len(), p.frames.len()),
        |b| b.iter(|| survey(&p.nominal, &p.frames, &p.links, &[], &cfg).unwrap()),
    );
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
