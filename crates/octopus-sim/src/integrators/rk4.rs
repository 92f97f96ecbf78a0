//! Classic fourth-order Runge–Kutta with a fixed step.
//!
//! The arithmetic follows the 2006 program element by element (`y + (h/2) k1`, …, and
//! `y + (h/6)(((k1 + 2 k2) + 2 k3) + k4)`), so that the legacy variant rounds the same way.

use super::{fixed_slice, ActionProgress, CostInputs, Integrator, Method, MethodCost, OdeSystem};
use crate::kernel::vector::{add_scaled, rk4_update};
use crate::scene::IntegratorSpec;

/// RK4 with preallocated stage buffers.
#[derive(Debug, Clone)]
pub struct Rk4 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
    /// Derivative evaluations made so far.
    pub evaluations: u64,
}

impl Rk4 {
    /// Buffers for a state of length `dim`.
    pub fn new(dim: usize) -> Self {
        let z = vec![0.0; dim];
        Rk4 {
            k1: z.clone(),
            k2: z.clone(),
            k3: z.clone(),
            k4: z.clone(),
            tmp: z,
            evaluations: 0,
        }
    }

    /// One step of length `h`.
    pub fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64) {
        let half = h / 2.0;
        let sixth = h / 6.0;
        sys.derivative(y, &mut self.k1);
        add_scaled(&mut self.tmp, y, half, &self.k1);
        sys.derivative(&self.tmp, &mut self.k2);
        add_scaled(&mut self.tmp, y, half, &self.k2);
        sys.derivative(&self.tmp, &mut self.k3);
        add_scaled(&mut self.tmp, y, h, &self.k3);
        sys.derivative(&self.tmp, &mut self.k4);
        rk4_update(y, sixth, [&self.k1, &self.k2, &self.k3, &self.k4]);
        self.evaluations += 4;
    }
}

impl Integrator for Rk4 {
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
            self.step(sys, y, h);
        }
        progress.done
    }
}

impl Method for Rk4 {
    const IN_KERNEL_LAYOUT: bool = true;

    fn build(_spec: &IntegratorSpec, dim: usize) -> Self {
        Rk4::new(dim)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn cost(c: &CostInputs) -> MethodCost {
        MethodCost {
            // k1..k4 and a stage.
            own_bytes: 5 * 8 * c.state_len,
            shared_bytes: 0,
            kernel_stage_vectors: 5,
            ns_per_step: 4.0 * c.evaluation_ns,
            max_steps_per_action: c.steps_per_action,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::Decay;

    #[test]
    fn one_step_matches_the_fourth_order_taylor_polynomial() {
        let mut rk = Rk4::new(1);
        let mut y = [1.0];
        rk.step(&mut Decay, &mut y, 0.1);
        let h: f64 = 0.1;
        let taylor = 1.0 - h + h * h / 2.0 - h.powi(3) / 6.0 + h.powi(4) / 24.0;
        assert!((y[0] - taylor).abs() < 1e-15);
    }

    #[test]
    fn global_error_falls_sixteenfold_when_the_step_halves() {
        let err = |steps: u32| {
            let mut rk = Rk4::new(1);
            let mut y = [1.0];
            rk.advance(&mut Decay, &mut y, 1.0 / steps as f64, steps);
            (y[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(10) / err(20);
        assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio}");
    }
}
