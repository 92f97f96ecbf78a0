//! ROS2: a two-stage, second-order, L-stable Rosenbrock-W method (Verwer, Spee, Blom and
//! Hundsdorfer, *SIAM J. Sci. Comput.* 20 (1999)), for the stiff muscle and pressure springs.
//!
//! ```text
//! (I − γ h J) k1 = f(y)
//! (I − γ h J) k2 = f(y + h k1) − 2 k1
//! y ← y + (3/2) h k1 + (1/2) h k2,        γ = 1 + 1/√2
//! ```
//!
//! Why this one: the arm's stiffness is in its springs (pressure, muscles) and friction, and
//! the method only solves linear systems (no Newton iteration, so no convergence test that
//! could fail on the non-smooth force laws: the muscle cut-off, the repulsion jump at `T_r`,
//! the legacy square root). `γ = 1 + 1/√2` makes it L-stable (its stability function vanishes
//! at infinity), so stiff components are damped rather than amplified. It is a *W*-method,
//! second order for any matrix `J`, so a finite-difference Jacobian costs no order.
//!
//! NOTE: the Jacobian is taken afresh at every step. Reusing one per action (which a W-method
//! allows in principle) was tried: on the legacy model, whose square-root pressure has an
//! unbounded derivative near the desired areas, it diverged at the default step and gave
//! step-dependent answers at small ones, while a fresh Jacobian converged. The price is
//! `dim + 2` derivative evaluations and a dense `dim³` factorisation per step, so this method
//! pays off only where an explicit one would need a far smaller step.

use super::linalg::Lu;
use super::{fixed_slice, ActionProgress, Integrator, OdeSystem};

/// ROS2 with its Jacobian, factorisation and stage buffers.
#[derive(Debug, Clone)]
pub struct Ros2 {
    n: usize,
    f0: Vec<f64>,
    k1: Vec<f64>,
    k2: Vec<f64>,
    tmp: Vec<f64>,
    scratch: Vec<f64>,
    /// Finite-difference Jacobian, row-major.
    jac: Vec<f64>,
    lu: Lu,
    /// Derivative evaluations made so far.
    pub evaluations: u64,
}

/// `γ = 1 + 1/√2`.
const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

impl Ros2 {
    /// Buffers for a state of length `dim`.
    pub fn new(dim: usize) -> Self {
        let z = vec![0.0; dim];
        Ros2 {
            n: dim,
            f0: z.clone(),
            k1: z.clone(),
            k2: z.clone(),
            tmp: z.clone(),
            scratch: z,
            jac: vec![0.0; dim * dim],
            lu: Lu::new(dim),
            evaluations: 0,
        }
    }

    /// Forward-difference Jacobian of `f` at `y` (`f(y)` in `self.f0`).
    fn jacobian<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64]) {
        let n = self.n;
        self.tmp.copy_from_slice(y);
        #[allow(clippy::needless_range_loop)] // one index into several arrays
        for j in 0..n {
            let d = 1e-7 * y[j].abs().max(1.0);
            self.tmp[j] = y[j] + d;
            let step = self.tmp[j] - y[j];
            sys.derivative(&self.tmp, &mut self.scratch);
            self.evaluations += 1;
            for i in 0..n {
                self.jac[i * n + j] = (self.scratch[i] - self.f0[i]) / step;
            }
            self.tmp[j] = y[j];
        }
    }

    /// Factors `I − γ h J`; false when singular.
    fn factor(&mut self, h: f64) -> bool {
        let n = self.n;
        let g = -GAMMA * h;
        let m = self.lu.matrix_mut();
        for (a, j) in m.iter_mut().zip(&self.jac) {
            *a = g * j;
        }
        for i in 0..n {
            m[i * n + i] += 1.0;
        }
        self.lu.factor()
    }

    /// One step of length `h` (the factorisation must be of `I − γ h J`); `f(y)` is in `f0`.
    fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64) {
        self.k1.copy_from_slice(&self.f0);
        self.lu.solve(&mut self.k1, &mut self.scratch);
        for ((t, y), k) in self.tmp.iter_mut().zip(y.iter()).zip(&self.k1) {
            *t = y + h * k;
        }
        sys.derivative(&self.tmp, &mut self.k2);
        self.evaluations += 1;
        for (k2, k1) in self.k2.iter_mut().zip(&self.k1) {
            *k2 -= 2.0 * k1;
        }
        self.lu.solve(&mut self.k2, &mut self.scratch);
        for ((y, k1), k2) in y.iter_mut().zip(&self.k1).zip(&self.k2) {
            *y += (1.5 * h) * k1 + (0.5 * h) * k2;
        }
    }
}

impl Integrator for Ros2 {
    fn advance_slice<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
        h: f64,
        steps: u32,
        progress: &mut ActionProgress,
        budget: u32,
    ) -> bool {
        for _ in 0..fixed_slice(progress, steps, budget) {
            sys.derivative(y, &mut self.f0);
            self.evaluations += 1;
            self.jacobian(sys, y);
            if !self.factor(h) {
                y.fill(f64::NAN);
                progress.done = true;
                return true;
            }
            self.step(sys, y, h);
        }
        progress.done
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::{order, Decay, Spring, Stiff};

    #[test]
    fn second_order_on_a_smooth_problem() {
        let run = |n: u32| {
            let mut r = Ros2::new(2);
            let mut y = [1.0, 0.0];
            r.advance(&mut Spring(2.0), &mut y, 3.0 / n as f64, n);
            (y[0] - 6.0f64.cos()).abs()
        };
        let p = order(run(800), run(1600));
        assert!((p - 2.0).abs() < 0.1, "order {p}");
    }

    #[test]
    fn stable_far_beyond_the_explicit_limit() {
        // h λ = −125 and −250, far beyond RK4's limit of about −2.8: it converges at order 2.
        let run = |h: f64| {
            let mut r = Ros2::new(2);
            let mut y = [0.0, 0.0];
            r.advance(&mut Stiff, &mut y, h, (10.0 / h) as u32);
            (y[0] - (10.0f64.cos() + 10.0f64.sin() / 1000.0)).abs()
        };
        let (e1, e2) = (run(0.25), run(0.125));
        assert!(e2 < 1e-2, "error {e2}");
        assert!((order(e1, e2) - 2.0).abs() < 0.3, "{e1} {e2}");
        let mut y = [1.0];
        Ros2::new(1).advance(&mut Decay, &mut y, 1e3, 1);
        assert!(y[0].abs() < 1e-2, "L-stable: a huge step damps, {y:?}");
    }
}
