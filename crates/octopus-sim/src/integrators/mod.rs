//! Time integrators behind one small interface.

mod rk4;

pub use rk4::Rk4;

use crate::scene::{IntegratorKind, IntegratorSpec};

/// A first-order ODE system `dy/dt = f(y)` on a flat state vector (time does not enter).
pub trait OdeSystem {
    /// Length of the state vector.
    fn dim(&self) -> usize;
    /// Writes `f(y)` into `dy`.
    fn derivative(&mut self, y: &[f64], dy: &mut [f64]);
}

/// Advances an [`OdeSystem`] in place. Implementations own their stage buffers, so advancing
/// never allocates.
pub trait Integrator {
    /// Takes `steps` steps of length `h`, starting from and overwriting `y`.
    fn advance<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64, steps: u32);
}

/// The integrator a scene asked for.
#[derive(Debug, Clone)]
pub enum Stepper {
    /// Classic RK4.
    Rk4(Rk4),
}

impl Stepper {
    /// The integrator of `spec` for a state of length `dim`.
    pub fn new(spec: &IntegratorSpec, dim: usize) -> Self {
        match spec.method {
            IntegratorKind::Rk4 => Stepper::Rk4(Rk4::new(dim)),
        }
    }
}

impl Integrator for Stepper {
    fn advance<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64, steps: u32) {
        match self {
            Stepper::Rk4(i) => i.advance(sys, y, h, steps),
        }
    }
}
