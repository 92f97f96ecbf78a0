//! Dormand–Prince 5(4): an embedded explicit Runge–Kutta pair with error control.
//!
//! The fifth-order solution is propagated (local extrapolation); the difference to the
//! embedded fourth-order one estimates the error, measured in the RMS norm of
//! `err_i / (atol + rtol · max(|y_i|, |y_new,i|))` (Hairer, Nørsett & Wanner, *Solving ODEs I*,
//! II.4). Step sizes follow the PI controller of Hairer's DOPRI5 code (`β = 0.04`, safety 0.9,
//! factor within `[0.2, 10]`, no growth right after a rejection); the last step of an action
//! is cut to land on its end exactly. The last accepted step carries over to the next action
//! (the first uses the scene's `step`), and the first stage is re-evaluated at each action's
//! start because the activation changes there. The system is autonomous, so the stage times
//! `c_i` never enter.

use super::{ActionProgress, CostInputs, Integrator, Method, MethodCost, OdeSystem};
use crate::kernel::vector::add_scaled;
use crate::scene::IntegratorSpec;

const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// Fifth-order weights minus the embedded fourth-order ones.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Steps (attempts) allowed in one action before giving up.
pub const MAX_STEPS: u32 = 1_000_000;

/// Dormand–Prince 5(4) with its stage buffers and controller state.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    rtol: f64,
    atol: f64,
    k: [Vec<f64>; 7],
    stage: Vec<f64>,
    next: Vec<f64>,
    /// The step to try next (0 before the first action).
    h: f64,
    err_old: f64,
    /// Derivative evaluations made so far.
    pub evaluations: u64,
    /// Accepted steps so far.
    pub accepted: u64,
    /// Rejected steps so far.
    pub rejected: u64,
}

impl Dopri5 {
    /// Buffers for a state of length `dim` and the given tolerances.
    pub fn new(dim: usize, rtol: f64, atol: f64) -> Self {
        Dopri5 {
            rtol,
            atol,
            k: std::array::from_fn(|_| vec![0.0; dim]),
            stage: vec![0.0; dim],
            next: vec![0.0; dim],
            h: 0.0,
            err_old: 1e-4,
            evaluations: 0,
            accepted: 0,
            rejected: 0,
        }
    }

    /// One trial step of length `h` from `y` (with `k[0] = f(y)`): the candidate in `next`,
    /// its stage derivatives, and the scaled RMS error.
    fn attempt<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64], h: f64) -> f64 {
        #[allow(clippy::needless_range_loop)] // one index into several arrays
        for s in 1..7 {
            let a = &A[s];
            let (done, rest) = self.k.split_at_mut(s);
            // stage = y + h Σ a_j k_j, one vectorised pass per stage.
            add_scaled(&mut self.stage, y, h * a[0], &done[0]);
            for (j, kj) in done.iter().enumerate().skip(1) {
                if a[j] != 0.0 {
                    add_scaled_in_place(&mut self.stage, h * a[j], kj);
                }
            }
            sys.derivative(&self.stage, &mut rest[0]);
            self.evaluations += 1;
            if s == 6 {
                // Stage 7 is evaluated at the fifth-order solution itself (FSAL).
                self.next.copy_from_slice(&self.stage);
            }
        }
        // The error estimate h Σ e_j k_j, built in `stage` (no longer needed).
        self.stage.fill(0.0);
        for (j, kj) in self.k.iter().enumerate() {
            if E[j] != 0.0 {
                add_scaled_in_place(&mut self.stage, h * E[j], kj);
            }
        }
        let mut sum = 0.0;
        for ((&y0, &y1), &e) in y.iter().zip(&self.next).zip(&self.stage) {
            let sc = self.atol + self.rtol * y0.abs().max(y1.abs());
            let r = e / sc;
            sum += r * r;
        }
        (sum / y.len().max(1) as f64).sqrt()
    }
}

impl Integrator for Dopri5 {
    fn advance_slice<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
        h: f64,
        steps: u32,
        progress: &mut ActionProgress,
        budget: u32,
    ) -> bool {
        // NOTE: everything the loop carries from one attempt to the next lives in `progress`
        // (time covered, last rejection, attempts) or in `self` (step size, error, the FSAL
        // stage `k[0]`), so pausing between attempts changes nothing.
        let end = h * steps as f64;
        if progress.done {
            return true;
        }
        if !(end > 0.0) {
            progress.done = true;
            return true;
        }
        if !progress.started {
            if !(self.h > 0.0) {
                self.h = h;
            }
            sys.derivative(y, &mut self.k[0]);
            self.evaluations += 1;
            progress.started = true;
        }
        let (beta, safe, fac_min, fac_max) = (0.04, 0.9, 0.2, 10.0);
        let expo = 0.2 - beta * 0.75;
        let mut left = budget.max(1);
        while left > 0 {
            if progress.steps_taken >= MAX_STEPS {
                y.fill(f64::NAN);
                progress.done = true;
                return true;
            }
            left -= 1;
            progress.steps_taken += 1;
            let t = progress.t;
            let mut step = self.h.min(end);
            let last = t + step >= end * (1.0 - 1e-12);
            if last {
                step = end - t;
            }
            let err = self.attempt(sys, y, step);
            if err.is_nan() {
                // A non-finite stage: no step size will help.
                y.fill(f64::NAN);
                progress.done = true;
                return true;
            }
            let fac11 = err.powf(expo);
            if err <= 1.0 {
                let fac =
                    (fac11 / self.err_old.powf(beta) / safe).clamp(1.0 / fac_max, 1.0 / fac_min);
                let mut grow = step / fac;
                if progress.rejected_last {
                    grow = grow.min(step);
                }
                self.err_old = err.max(1e-4);
                self.accepted += 1;
                y.copy_from_slice(&self.next);
                self.k.swap(0, 6);
                progress.rejected_last = false;
                if last {
                    // Keep the controller's proposal rather than the cut last step.
                    self.h = if step < self.h { self.h } else { grow };
                    progress.done = true;
                    return true;
                }
                progress.t = t + step;
                self.h = grow;
            } else {
                self.rejected += 1;
                progress.rejected_last = true;
                self.h = step / (fac11 / safe).min(1.0 / fac_min);
            }
            if !(self.h > end * 1e-14) {
                y.fill(f64::NAN);
                progress.done = true;
                return true;
            }
        }
        false
    }
}

/// `v += s · k`.
fn add_scaled_in_place(v: &mut [f64], s: f64, k: &[f64]) {
    crate::kernel::vector::axpy(v, s, k);
}

impl Method for Dopri5 {
    const IN_KERNEL_LAYOUT: bool = false;

    fn build(spec: &IntegratorSpec, dim: usize) -> Self {
        let (rtol, atol) = spec.tolerances();
        Dopri5::new(dim, rtol, atol)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn cost(c: &CostInputs) -> MethodCost {
        MethodCost {
            // Seven stages, a stage sum and the candidate.
            own_bytes: 9 * 8 * c.state_len,
            shared_bytes: 0,
            kernel_stage_vectors: 0,
            ns_per_step: 6.0 * c.evaluation_ns,
            // Adaptive: an action may take up to the controller's cap of steps.
            max_steps_per_action: MAX_STEPS,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::{Decay, Spring};

    #[test]
    fn meets_its_tolerance_and_lands_on_the_boundary() {
        for rtol in [1e-4, 1e-7, 1e-10] {
            let mut d = Dopri5::new(1, rtol, rtol * 1e-3);
            let mut y = [1.0];
            d.advance(&mut Decay, &mut y, 0.1, 30);
            let err = (y[0] - (-3.0f64).exp()).abs() / (-3.0f64).exp();
            assert!(err < 50.0 * rtol, "rtol {rtol}: relative error {err:e}");
            assert!(d.accepted > 0);
        }
    }

    #[test]
    fn tighter_tolerances_take_more_steps_and_get_closer() {
        let run = |rtol: f64| {
            let mut d = Dopri5::new(2, rtol, rtol);
            let mut y = [1.0, 0.0];
            d.advance(&mut Spring(3.0), &mut y, 0.5, 4);
            ((y[0] - 6.0f64.cos()).abs(), d.accepted)
        };
        let (e1, n1) = run(1e-5);
        let (e2, n2) = run(1e-9);
        assert!(e2 < e1 && n2 > n1, "{e1:e}/{n1} vs {e2:e}/{n2}");
    }
}
