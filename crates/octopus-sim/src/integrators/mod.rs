//! Time integrators behind one small interface, chosen in the scene
//! ([`crate::scene::IntegratorSpec`]).
//!
//! All work on the flat state vector in buffers allocated when they are built, so advancing
//! never allocates:
//! - [`Rk4`]: classic fourth-order Runge–Kutta, fixed step (the 2006 method and the default);
//! - [`Dopri5`]: Dormand–Prince 5(4), error control with `rtol`/`atol`, a PI step-size
//!   controller, landing exactly on action boundaries;
//! - [`SymplecticEuler`]: semi-implicit Euler, velocities then positions, fixed step;
//! - [`Ros2`]: a two-stage L-stable Rosenbrock-W method of order 2 for the stiff muscle and
//!   pressure springs, fixed step, Jacobian by finite differences at every step.

mod dopri5;
mod linalg;
mod rk4;
mod ros2;
mod symplectic_euler;

pub use dopri5::Dopri5;
pub use rk4::Rk4;
pub use ros2::Ros2;
pub use symplectic_euler::SymplecticEuler;

use crate::scene::{IntegratorKind, IntegratorSpec};

/// A first-order ODE system `dy/dt = f(y)` on a flat state vector (time does not enter).
pub trait OdeSystem {
    /// Length of the state vector.
    fn dim(&self) -> usize;
    /// Writes `f(y)` into `dy`.
    fn derivative(&mut self, y: &[f64], dy: &mut [f64]);
    /// For a mechanical system: `Some(j)` when entry `i` is a coordinate whose rate is entry
    /// `j` (`dy[i] = y[j]`, or `0` for a frozen particle). The symplectic Euler method uses
    /// it; the default says no entry is (and the method is then plain explicit Euler).
    fn velocity_of(&self, i: usize) -> Option<usize> {
        let _ = i;
        None
    }
}

/// Advances an [`OdeSystem`] in place. Implementations own their stage buffers, so advancing
/// never allocates.
pub trait Integrator {
    /// Advances `y` over one action of `steps` steps of length `h` (fixed-step methods take
    /// exactly those steps; an adaptive one covers the same time `h · steps` with steps of
    /// its own, `h` being its first trial). A state that cannot be advanced (the step size
    /// collapsed) comes back as NaN, which the env reports as diverged.
    fn advance<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64, steps: u32);
}

/// The integrator a scene asked for.
#[derive(Debug, Clone)]
pub enum Stepper {
    /// Classic RK4.
    Rk4(Rk4),
    /// Dormand–Prince 5(4).
    Dopri5(Dopri5),
    /// Symplectic Euler.
    SymplecticEuler(SymplecticEuler),
    /// ROS2.
    Ros2(Ros2),
}

impl Stepper {
    /// The integrator of `spec` for a state of length `dim`.
    pub fn new(spec: &IntegratorSpec, dim: usize) -> Self {
        match spec.method {
            IntegratorKind::Rk4 => Stepper::Rk4(Rk4::new(dim)),
            IntegratorKind::Dopri5 => {
                let (rtol, atol) = spec.tolerances();
                Stepper::Dopri5(Dopri5::new(dim, rtol, atol))
            }
            IntegratorKind::SymplecticEuler => Stepper::SymplecticEuler(SymplecticEuler::new(dim)),
            IntegratorKind::Ros2 => Stepper::Ros2(Ros2::new(dim)),
        }
    }

    /// Derivative evaluations made so far (for benchmarks).
    pub fn evaluations(&self) -> u64 {
        match self {
            Stepper::Rk4(i) => i.evaluations,
            Stepper::Dopri5(i) => i.evaluations,
            Stepper::SymplecticEuler(i) => i.evaluations,
            Stepper::Ros2(i) => i.evaluations,
        }
    }
}

impl Integrator for Stepper {
    fn advance<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64, steps: u32) {
        match self {
            Stepper::Rk4(i) => i.advance(sys, y, h, steps),
            Stepper::Dopri5(i) => i.advance(sys, y, h, steps),
            Stepper::SymplecticEuler(i) => i.advance(sys, y, h, steps),
            Stepper::Ros2(i) => i.advance(sys, y, h, steps),
        }
    }
}

#[cfg(test)]
pub(crate) mod test_systems {
    //! Small systems with known solutions for the integrators' tests.
    use super::OdeSystem;

    /// `y' = −y`: `e^{−t}`.
    pub struct Decay;
    impl OdeSystem for Decay {
        fn dim(&self) -> usize {
            1
        }
        fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
            dy[0] = -y[0];
        }
    }

    /// A harmonic oscillator `x'' = −ω² x` as `[x, v]`, with `velocity_of(0) = 1`.
    pub struct Spring(pub f64);
    impl OdeSystem for Spring {
        fn dim(&self) -> usize {
            2
        }
        fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -self.0 * self.0 * y[0];
        }
        fn velocity_of(&self, i: usize) -> Option<usize> {
            (i == 0).then_some(1)
        }
    }

    /// A stiff nonlinear pair: `y0' = −1000 (y0 − cos y1)`, `y1' = 1` (y0 follows cos t
    /// after a fast transient).
    pub struct Stiff;
    impl OdeSystem for Stiff {
        fn dim(&self) -> usize {
            2
        }
        fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
            dy[0] = -1000.0 * (y[0] - y[1].cos());
            dy[1] = 1.0;
        }
    }

    /// The observed order from the errors at steps `h` and `h/2`.
    pub fn order(e_h: f64, e_half: f64) -> f64 {
        (e_h / e_half).log2()
    }
}
