//! Otsu's automatic threshold over a histogram.

/// The Otsu split of a histogram: the bin `t` such that bins `0..=t` and
/// `t+1..` have the largest between-class variance, with the class means
/// (in bin units). `None` when the histogram has fewer than two occupied
/// bins (a black or flat image has no split to find).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OtsuSplit {
    /// Last bin of the dark class.
    pub threshold_bin: usize,
    /// Mean bin of the dark class.
    pub dark_mean: f64,
    /// Mean bin of the bright class.
    pub bright_mean: f64,
    /// Fraction of the samples in the bright class.
    pub bright_fraction: f64,
}

/// Otsu's method on `hist` (counts per bin).
pub fn otsu(hist: &[u32]) -> Option<OtsuSplit> {
    let total: f64 = hist.iter().map(|&c| f64::from(c)).sum();
    if hist.iter().filter(|&&c| c > 0).count() < 2 {
        return None;
    }
    let sum_all: f64 = hist.iter().enumerate().map(|(i, &c)| i as f64 * f64::from(c)).sum();
    let (mut w0, mut sum0) = (0.0, 0.0);
    let mut best: Option<(f64, OtsuSplit)> = None;
    for (t, &c) in hist.iter().enumerate() {
        w0 += f64::from(c);
        sum0 += t as f64 * f64::from(c);
        let w1 = total - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0, (sum_all - sum0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if best.as_ref().is_none_or(|(b, _)| between > *b) {
            best = Some((
                between,
                OtsuSplit {
                    threshold_bin: t,
                    dark_mean: m0,
                    bright_mean: m1,
                    bright_fraction: w1 / total,
                },
            ));
        }
    }
    best.map(|(_, s)| s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_two_modes_between_them() {
        let mut h = vec![0u32; 256];
        h[10] = 1000;
        h[11] = 500;
        h[200] = 30;
        h[201] = 20;
        let s = otsu(&h).unwrap();
        assert!((11..200).contains(&s.threshold_bin), "{s:?}");
        assert!((s.bright_mean - 200.4).abs() < 1e-9);
        assert!((s.bright_fraction - 50.0 / 1550.0).abs() < 1e-12);
    }

    #[test]
    fn black_and_flat_histograms_have_no_split() {
        let mut h = vec![0u32; 256];
        assert!(otsu(&h).is_none());
        h[0] = 100;
        assert!(otsu(&h).is_none());
        h[0] = 0;
        h[128] = 100;
        assert!(otsu(&h).is_none());
    }
}
