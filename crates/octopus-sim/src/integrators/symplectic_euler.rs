//! Semi-implicit (symplectic) Euler: `v ← v + h a(x, v)`, then `x ← x + h v` with the new
//! velocity. First order, but it keeps the energy of an undamped oscillator bounded, where
//! explicit Euler lets it grow.
//!
//! Written on the flat state with [`OdeSystem::velocity_of`]: a coordinate `i` with velocity
//! `j` moves by `h (dy_i + h dy_j)`, which is `h v_new` for a moving particle (`dy_i = v`) and
//! zero for a frozen one (`dy = 0`); every other entry takes an explicit Euler step.

use super::{fixed_slice, ActionProgress, Integrator, OdeSystem};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::{order, Spring};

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
}
