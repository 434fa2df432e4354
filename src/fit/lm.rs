//! A small dense Levenberg–Marquardt solver with box bounds.
//!
//! Minimises `½|r(θ)|²`. Each iteration solves `(JᵀJ + μ·D) δ = −Jᵀr` with `D` the
//! diagonal of `JᵀJ` (Marquardt's scaling, floored so that a parameter the residuals do
//! not see still gets damped), projects `θ + δ` onto the bounds, and keeps the step only
//! if the cost falls: then `μ` shrinks by 3, otherwise it grows by 4 and the step is
//! tried again. It stops when the step, the gradient or the relative cost decrease is
//! negligible, or after `max_iterations` evaluations of the Jacobian.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem.
pub trait Residuals {
    /// Number of residuals.
    fn residual_count(&self) -> usize;
    /// Writes `r(θ)` and, when asked, the Jacobian `∂r/∂θ` (`len × θ.len()`).
    fn evaluate(&self, theta: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>);
    /// Projects `θ` onto the feasible box.
    fn clamp(&self, theta: &mut DVector<f64>);
}

/// Solver settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmSettings {
    pub max_iterations: usize,
    pub initial_damping: f64,
    /// Stop when `|δ| ≤ step_tol·(|θ| + step_tol)`.
    pub step_tol: f64,
    /// Stop when `|Jᵀr|∞ ≤ gradient_tol`.
    pub gradient_tol: f64,
    /// Stop when the cost falls by less than this share.
    pub cost_tol: f64,
}

impl Default for LmSettings {
    fn default() -> Self {
        LmSettings {
            max_iterations: 50,
            initial_damping: 1e-3,
            step_tol: 1e-6,
            gradient_tol: 1e-10,
            cost_tol: 1e-9,
        }
    }
}

/// What the solver did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmReport {
    /// Jacobian evaluations.
    pub iterations: usize,
    /// Final `|r|²`.
    pub cost: f64,
    /// A stop rule other than the iteration limit ended the search.
    pub converged: bool,
}

/// Runs the solver from `theta` (projected onto the bounds first).
pub fn solve(problem: &impl Residuals, theta: &mut DVector<f64>, s: &LmSettings) -> LmReport {
    let n = theta.len();
    let m = problem.residual_count();
    problem.clamp(theta);
    let mut r = DVector::zeros(m);
    let mut jac = DMatrix::zeros(m, n);
    let mut trial_r = DVector::zeros(m);
    problem.evaluate(theta, &mut r, Some(&mut jac));
    let mut cost = r.norm_squared();
    let mut mu = s.initial_damping;
    let mut iterations = 1;
    let mut converged = false;
    while iterations <= s.max_iterations {
        let jt = jac.transpose();
        let a = &jt * &jac;
        let g = &jt * &r;
        if g.amax() <= s.gradient_tol {
            converged = true;
            break;
        }
        let diag_floor = a.diagonal().max() * 1e-9 + 1e-12;
        let mut improved = false;
        for _ in 0..12 {
            let mut damped = a.clone();
            for i in 0..n {
                damped[(i, i)] += mu * a[(i, i)].max(diag_floor);
            }
            let Some(chol) = damped.cholesky() else {
                mu *= 4.0;
                continue;
            };
            let delta = -chol.solve(&g);
            let mut trial = &*theta + &delta;
            problem.clamp(&mut trial);
            problem.evaluate(&trial, &mut trial_r, None);
            let trial_cost = trial_r.norm_squared();
            if trial_cost.is_finite() && trial_cost < cost {
                let step = (&trial - &*theta).norm();
                let rel = (cost - trial_cost) / cost.max(1e-300);
                *theta = trial;
                cost = trial_cost;
                mu = (mu / 3.0).max(1e-12);
                improved = true;
                if step <= s.step_tol * (theta.norm() + s.step_tol) || rel <= s.cost_tol {
                    converged = true;
                }
                break;
            }
            mu *= 4.0;
        }
        if !improved {
            // No step lowers the cost: a (bounded) minimum.
            converged = true;
            break;
        }
        if converged {
            break;
        }
        iterations += 1;
        problem.evaluate(theta, &mut r, Some(&mut jac));
    }
    LmReport {
        iterations: iterations.min(s.max_iterations),
        cost,
        converged,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rosenbrock as residuals `(1 − x, 10(y − x²))`, with an optional bound on `x`.
    struct Rosenbrock {
        x_max: f64,
    }

    impl Residuals for Rosenbrock {
        fn residual_count(&self) -> usize {
            2
        }
        fn evaluate(&self, t: &DVector<f64>, r: &mut DVector<f64>, jac: Option<&mut DMatrix<f64>>) {
            r[0] = 1.0 - t[0];
            r[1] = 10.0 * (t[1] - t[0] * t[0]);
            if let Some(j) = jac {
                j[(0, 0)] = -1.0;
                j[(0, 1)] = 0.0;
                j[(1, 0)] = -20.0 * t[0];
                j[(1, 1)] = 10.0;
            }
        }
        fn clamp(&self, t: &mut DVector<f64>) {
            t[0] = t[0].min(self.x_max);
        }
    }

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let mut t = DVector::from_vec(vec![-1.2, 1.0]);
        let rep = solve(&Rosenbrock { x_max: 10.0 }, &mut t, &LmSettings::default());
        assert!(rep.converged);
        assert!(
            (t[0] - 1.0).abs() < 1e-5 && (t[1] - 1.0).abs() < 1e-5,
            "{t}"
        );
    }

    #[test]
    fn respects_a_bound() {
        let mut t = DVector::from_vec(vec![-1.2, 1.0]);
        solve(&Rosenbrock { x_max: 0.5 }, &mut t, &LmSettings::default());
        assert!(t[0] <= 0.5);
        // On the bound x = 0.5 the best y is x² = 0.25.
        assert!(
            (t[0] - 0.5).abs() < 1e-6 && (t[1] - 0.25).abs() < 2e-3,
            "{t}"
        );
    }
}
