//! Semi-implicit (symplectic) Euler: `v ← v + h a(x, v)`, then `x ← x + h v` with the new
//! velocity. First order, but it keeps the energy of an undamped oscillator bounded, where
//! explicit Euler lets it grow.
//!
//! Written on the flat state with [`OdeSystem::velocity_of`]: a coordinate `i` with velocity
//! `j` moves by `h (dy_i + h dy_j)`, which is `h v_new` for a moving particle (`dy_i = v`) and
//! zero for a frozen one (`dy = 0`); every other entry takes an explicit Euler step. A system
//! that names its coordinates as runs ([`OdeSystem::coordinate_runs`]) is updated block by
//! block in vector registers, with the same operations.

use super::{fixed_slice, ActionProgress, CostInputs, Integrator, Method, MethodCost, OdeSystem};
use crate::kernel::vector::symplectic_update;
use crate::scene::IntegratorSpec;

/// Symplectic Euler with a preallocated derivative buffer.
#[derive(Debug, Clone)]
pub struct SymplecticEuler {
    dy: Vec<f64>,
    /// Derivative evaluations made so far.
    pub evaluations: u64,
}

impl SymplecticEuler {
    /// A buffer for a state of length `dim`.
    pub fn new(dim: usize) -> Self {
        SymplecticEuler {
            dy: vec![0.0; dim],
            evaluations: 0,
        }
    }

    /// One step of length `h`.
    pub fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64) {
        sys.derivative(y, &mut self.dy);
        self.evaluations += 1;
        if let Some(runs) = sys.coordinate_runs() {
            return symplectic_update(y, &self.dy, h, runs);
        }
        #[allow(clippy::needless_range_loop)] // index i is also another entry's
        for i in 0..y.len() {
            match sys.velocity_of(i) {
                Some(j) => y[i] += h * (self.dy[i] + h * self.dy[j]),
                None => y[i] += h * self.dy[i],
            }
        }
    }
}

impl Integrator for SymplecticEuler {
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

impl Method for SymplecticEuler {
    const IN_KERNEL_LAYOUT: bool = true;

    fn build(_spec: &IntegratorSpec, dim: usize) -> Self {
        SymplecticEuler::new(dim)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn cost(c: &CostInputs) -> MethodCost {
        MethodCost {
            // The derivative.
            own_bytes: 8 * c.state_len,
            shared_bytes: 0,
            kernel_stage_vectors: 1,
            ns_per_step: c.evaluation_ns,
            max_steps_per_action: c.steps_per_action,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::{order, Spring};
    use crate::integrators::CoordinateRun;

    #[test]
    fn first_order_with_bounded_oscillator_energy() {
        let run = |n: u32| {
            let mut e = SymplecticEuler::new(2);
            let mut y = [1.0, 0.0];
            e.advance(&mut Spring(1.0), &mut y, 10.0 / n as f64, n);
            y
        };
        let err = |y: [f64; 2]| (y[0] - 10.0f64.cos()).abs();
        let p = order(err(run(1000)), err(run(2000)));
        assert!((p - 1.0).abs() < 0.15, "order {p}");
        // A thousand periods at a coarse step: the energy stays within a few percent.
        let mut e = SymplecticEuler::new(2);
        let mut y = [1.0, 0.0];
        e.advance(&mut Spring(1.0), &mut y, 0.05, 125_000);
        let energy = y[0] * y[0] + y[1] * y[1];
        assert!((energy - 1.0).abs() < 0.05, "energy {energy}");
    }

    /// Three particles in a plane pulled by springs to each other, as `[x, y, vx, vy]` per
    /// particle after one extra entry (a clock), with runs or without.
    struct Springs {
        runs: [CoordinateRun; 1],
        by_runs: bool,
    }
    impl OdeSystem for Springs {
        fn dim(&self) -> usize {
            13
        }
        fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
            dy[0] = 1.0;
            for p in 0..3 {
                let (i, j) = (1 + 4 * p, 1 + 4 * ((p + 1) % 3));
                dy[i] = y[i + 2];
                dy[i + 1] = y[i + 3];
                dy[i + 2] = (y[j] - y[i]) * 0.7 - 0.1 * y[i + 2];
                dy[i + 3] = (y[j + 1] - y[i + 1]).sin() - 0.1 * y[i + 3];
            }
        }
        fn velocity_of(&self, i: usize) -> Option<usize> {
            self.runs[0].velocity_of(i)
        }
        fn coordinate_runs(&self) -> Option<&[CoordinateRun]> {
            self.by_runs.then_some(&self.runs[..])
        }
    }

    #[test]
    fn block_updates_give_the_bits_of_entry_by_entry() {
        let run = |by_runs: bool| {
            let mut sys = Springs {
                runs: [CoordinateRun {
                    start: 1,
                    len: 2,
                    period: 4,
                    count: 3,
                    offset: 2,
                }],
                by_runs,
            };
            let mut e = SymplecticEuler::new(13);
            let mut y: Vec<f64> = (0..13).map(|i| (i as f64 * 0.61).cos()).collect();
            e.advance(&mut sys, &mut y, 0.0371, 500);
            y.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        };
        assert_eq!(run(true), run(false));
    }
}
