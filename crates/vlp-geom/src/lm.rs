//! A small dense Levenberg-Marquardt solver for the few-parameter fits of
//! vlp (stripe waveforms, lamp outlines, camera poses, calibrations).
//!
//! Problems are tiny (2 to 20 parameters, up to a few thousand residuals),
//! so normal equations in `f64` with Marquardt's diagonal scaling are
//! accurate and fast; the covariance comes from the same normal matrix.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem: minimise `sum r_i(p)^2`.
pub trait Problem {
    /// Number of residuals.
    fn residual_count(&self) -> usize;

    /// Fills `out` (length [`Problem::residual_count`]) with the residuals at `p`.
    fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>);

    /// Fills `out` (residuals x parameters) with the Jacobian at `p`; the
    /// default uses central differences with a step scaled to each parameter.
    fn jacobian(&self, p: &DVector<f64>, out: &mut DMatrix<f64>) {
        let n = self.residual_count();
        let mut plus = DVector::zeros(n);
        let mut minus = DVector::zeros(n);
        let mut q = p.clone();
        for k in 0..p.len() {
            let h = 1e-6 * (1.0 + p[k].abs());
            q[k] = p[k] + h;
            self.residuals(&q, &mut plus);
            q[k] = p[k] - h;
            self.residuals(&q, &mut minus);
            q[k] = p[k];
            let mut col = out.column_mut(k);
            for i in 0..n {
                col[i] = (plus[i] - minus[i]) / (2.0 * h);
            }
        }
    }
}

/// Stopping rules.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Most iterations (accepted or rejected steps).
    pub max_iterations: usize,
    /// Stop when a step changes the cost by less than this fraction.
    pub relative_tolerance: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            relative_tolerance: 1e-12,
        }
    }
}

/// The solution and its quality.
#[derive(Debug, Clone)]
pub struct Solution {
    /// Parameters at the minimum.
    pub params: DVector<f64>,
    /// Residuals at the minimum.
    pub residuals: DVector<f64>,
    /// `sum r_i^2`.
    pub cost: f64,
    /// `(J^T J)^-1` at the minimum: the parameter covariance for residuals
    /// of unit variance (multiply by the residual variance otherwise);
    /// `None` when the problem is singular there.
    pub normal_inverse: Option<DMatrix<f64>>,
    /// Iterations used.
    pub iterations: usize,
    /// True when the cost stopped improving within the iteration budget.
    pub converged: bool,
}

/// Minimises the problem from `start`.
pub fn solve(problem: &impl Problem, start: DVector<f64>, options: Options) -> Solution {
    let n = problem.residual_count();
    let m = start.len();
    let mut p = start;
    let mut r = DVector::zeros(n);
    problem.residuals(&p, &mut r);
    let mut cost = r.norm_squared();
    let mut jac = DMatrix::zeros(n, m);
    let mut trial_r = DVector::zeros(n);
    let mut lambda = 1e-3;
    let mut converged = false;
    let mut iterations = 0;
    let mut fresh_jacobian = true;
    let (mut jtj, mut jtr) = (DMatrix::zeros(m, m), DVector::zeros(m));
    while iterations < options.max_iterations && cost.is_finite() {
        iterations += 1;
        if fresh_jacobian {
            problem.jacobian(&p, &mut jac);
            jtj = jac.tr_mul(&jac);
            jtr = jac.tr_mul(&r);
        }
        if jtr.amax() == 0.0 {
            converged = true;
            break;
        }
        let mut a = jtj.clone();
        for k in 0..m {
            a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
        }
        let Some(step) = a.cholesky().map(|c| c.solve(&jtr)) else {
            lambda *= 10.0;
            fresh_jacobian = false;
            continue;
        };
        let trial = &p - &step;
        problem.residuals(&trial, &mut trial_r);
        let trial_cost = trial_r.norm_squared();
        if trial_cost.is_finite() && trial_cost <= cost {
            let improvement = cost - trial_cost;
            p = trial;
            std::mem::swap(&mut r, &mut trial_r);
            cost = trial_cost;
            lambda = (lambda * 0.3).max(1e-12);
            fresh_jacobian = true;
            if improvement <= options.relative_tolerance * cost.max(1e-300) || cost == 0.0 {
                converged = true;
                break;
            }
        } else {
            lambda *= 10.0;
            fresh_jacobian = false;
            if lambda > 1e12 {
                // No step along the gradient lowers the cost: a minimum to
                // the precision of the residuals.
                converged = true;
                break;
            }
        }
    }
    problem.jacobian(&p, &mut jac);
    let normal_inverse = jac.tr_mul(&jac).try_inverse();
    Solution {
        params: p,
        residuals: r,
        cost,
        normal_inverse,
        iterations,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as residuals: (1 - x, 10 (y - x^2)).
    struct Rosenbrock;
    impl Problem for Rosenbrock {
        fn residual_count(&self) -> usize {
            2
        }
        fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
            out[0] = 1.0 - p[0];
            out[1] = 10.0 * (p[1] - p[0] * p[0]);
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let s = solve(&Rosenbrock, DVector::from_vec(vec![-1.2, 1.0]), Options::default());
        assert!(s.converged);
        assert!(
            (s.params[0] - 1.0).abs() < 1e-8 && (s.params[1] - 1.0).abs() < 1e-8,
            "{}",
            s.params
        );
    }

    /// A line fit y = a x + b: the covariance is the textbook one.
    struct Line(Vec<(f64, f64)>);
    impl Problem for Line {
        fn residual_count(&self) -> usize {
            self.0.len()
        }
        fn residuals(&self, p: &DVector<f64>, out: &mut DVector<f64>) {
            for (i, (x, y)) in self.0.iter().enumerate() {
                out[i] = p[0] * x + p[1] - y;
            }
        }
    }

    #[test]
    fn line_fit_and_its_covariance() {
        let pts: Vec<(f64, f64)> = (0..5).map(|i| (f64::from(i), 2.0 * f64::from(i) + 1.0)).collect();
        let s = solve(&Line(pts), DVector::zeros(2), Options::default());
        assert!((s.params[0] - 2.0).abs() < 1e-9 && (s.params[1] - 1.0).abs() < 1e-9);
        // x = 0..4: n = 5, Sxx = 10 about the mean 2: var(a) = 1/10.
        let inv = s.normal_inverse.unwrap();
        assert!((inv[(0, 0)] - 0.1).abs() < 1e-9, "{inv}");
    }
}
