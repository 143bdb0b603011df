//! The fuzz corpus replayed through the fuzz targets' own bodies (every
//! input `cargo fuzz` kept, and the cases that once failed), so that each
//! test run checks them without a fuzzing build: none may panic. Then a
//! short mutation run from the corpus with a fixed seed: the same bodies,
//! not coverage-guided (that is `.ci/fuzz`'s job), but bounded and run
//! with every test run.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rand::{Rng, SeedableRng};

#[path = "../../../fuzz/targets.rs"]
mod targets;

/// A target's corpus, each input with its file, in name order (never empty).
fn corpus(name: &str) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(name);
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    paths.sort();
    assert!(!paths.is_empty(), "{name}: an empty corpus");
    paths
        .into_iter()
        .map(|p| {
            let data = std::fs::read(&p).unwrap();
            (p, data)
        })
        .collect()
}

/// One of libFuzzer's simpler mutations of `data`: a flipped bit, a byte
/// set to a boundary value, a cut, a repeated or deleted span, or two
/// inputs spliced.
fn mutate(data: &[u8], other: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut out = data.to_vec();
    if out.is_empty() {
        out.push(0);
    }
    let n = out.len();
    match rng.random_range(0..6) {
        0 => {
            let i = rng.random_range(0..n);
            out[i] ^= 1 << rng.random_range(0..8);
        }
        1 => {
            let i = rng.random_range(0..n);
            out[i] = [0x00, 0x01, 0x7f, 0x80, 0xff, b'-', b'9', b'"'][rng.random_range(0..8)];
        }
        2 => out.truncate(rng.random_range(0..n)),
        3 => {
            let (a, len) = (rng.random_range(0..n), rng.random_range(1..=16.min(n)));
            let span: Vec<u8> = out[a..(a + len).min(n)].to_vec();
            let at = rng.random_range(0..=n);
            out.splice(
                at..at,
                span.iter().copied().cycle().take(span.len() * rng.random_range(1..8)),
            );
        }
        4 => {
            let a = rng.random_range(0..n);
            out.drain(a..(a + rng.random_range(1..=64)).min(n));
        }
        _ => {
            let cut = rng.random_range(0..=n);
            out.truncate(cut);
            out.extend_from_slice(&other[rng.random_range(0..=other.len())..]);
        }
    }
    out
}

#[test]
fn a_short_mutation_run_from_the_corpus_panics_nowhere() {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(20261221);
    for (name, target) in targets::TARGETS {
        let inputs = corpus(name);
        for _ in 0..2000 {
            let mut data = inputs[rng.random_range(0..inputs.len())].1.clone();
            // A few mutations stacked, as a fuzzer's are.
            for _ in 0..rng.random_range(1..5) {
                let other = &inputs[rng.random_range(0..inputs.len())].1;
                data = mutate(&data, other, &mut rng);
            }
            if std::panic::catch_unwind(|| target(&data)).is_err() {
                panic!("{name}: an input of {} bytes panicked: {data:?}", data.len());
            }
        }
    }
}

#[test]
fn every_corpus_input_is_answered_without_a_panic() {
    for (name, target) in targets::TARGETS {
        for (path, data) in corpus(name) {
            if std::panic::catch_unwind(|| target(&data)).is_err() {
                panic!("{name}: {} panicked", path.display());
            }
        }
    }
}
