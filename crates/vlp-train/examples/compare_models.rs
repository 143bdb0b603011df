//! The model choice, measured: on the same simulated samples of the packed
//! hall (80 windows per lamp, 20 % held out), the held-out accuracy of a
//! single CART tree, a bag of 40, and k nearest neighbours (k = 5, on
//! standardised features). `cargo run --release -p vlp-train --example
//! compare_models`.
#![allow(clippy::unwrap_used, clippy::print_stdout, missing_docs)]

use smartcore::linalg::basic::matrix::DenseMatrix;
use smartcore::neighbors::knn_classifier::{KNNClassifier, KNNClassifierParameters};
use vlp_recognize::{FitConfig, TrainedModel};
use vlp_train::{SampleConfig, simulate_samples};

fn main() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let sc = vlp_sim::ScenarioSpec::load(root.join("examples/scenarios/hall-32-packed-tones.toml"))
        .unwrap()
        .resolve()
        .unwrap();
    let map = sc.spec.map.clone();
    let mut cfg = SampleConfig::at_height(0.3);
    cfg.samples_per_lamp = 80;
    let (samples, _) = simulate_samples(&map, &sc.camera, &cfg).unwrap();
    for trees in [1, 40] {
        let fit = FitConfig {
            trees,
            ..FitConfig::default()
        };
        let m = TrainedModel::fit(&map, &sc.camera, &samples, &fit, vec![]).unwrap();
        let t = &m.training;
        println!(
            "{trees:>2} tree(s): held out {} / {} lamp regions identified ({:.2} %), {} wrong, fit {:.2} s",
            t.held_out_identified,
            t.held_out_lamps,
            100.0 * t.held_out_identified as f64 / t.held_out_lamps as f64,
            t.held_out_wrong,
            t.fit_seconds
        );
    }
    // kNN on the same split (every fifth sample held out), features standardised.
    let n_feat = samples[0].features.len() - vlp_recognize::trained::GATE_VALUES.len();
    let label = |l: Option<u16>| l.map_or(0u32, |id| u32::from(id) + 1);
    let (mut mean, mut sd) = (vec![0.0; n_feat], vec![0.0; n_feat]);
    for s in &samples {
        for (k, v) in s.features[..n_feat].iter().enumerate() {
            mean[k] += v / samples.len() as f64;
        }
    }
    for s in &samples {
        for (k, v) in s.features[..n_feat].iter().enumerate() {
            sd[k] += (v - mean[k]).powi(2) / samples.len() as f64;
        }
    }
    let z = |f: &[f64]| -> Vec<f64> {
        (0..n_feat)
            .map(|k| (f[k] - mean[k]) / sd[k].sqrt().max(1e-12))
            .collect()
    };
    let (mut xf, mut yf, mut xh, mut yh) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (i, s) in samples.iter().enumerate() {
        if i % 5 == 0 {
            xh.push(z(&s.features));
            yh.push(label(s.lamp));
        } else {
            xf.push(z(&s.features));
            yf.push(label(s.lamp));
        }
    }
    let knn = KNNClassifier::fit(
        &DenseMatrix::from_2d_vec(&xf).unwrap(),
        &yf,
        KNNClassifierParameters::default().with_k(5),
    )
    .unwrap();
    let pred: Vec<u32> = knn.predict(&DenseMatrix::from_2d_vec(&xh).unwrap()).unwrap();
    let right = pred.iter().zip(&yh).filter(|(a, b)| a == b).count();
    println!(
        "kNN (k = 5): held out {right} / {} regions right ({:.2} %), no vote share to refuse on",
        yh.len(),
        100.0 * right as f64 / yh.len() as f64
    );
}
