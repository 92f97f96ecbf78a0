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
//!   pressure springs, fixed step, Jacobian by finite differences at every step (banded for a
//!   system that declares its [`Sparsity`]).
//!
//! # How to add an integrator
//! Integrators are chosen by name in the scene and dispatched by `match`, not through a
//! registry, so a new method touches these places (the compiler finds every `match`):
//! 1. `integrators/<name>.rs`: the method's struct with its preallocated buffers and
//!    `impl Integrator`; declare the module here, add a [`Stepper`] variant and its arms
//!    (`new`, `evaluations` and the `Integrator` impl below).
//! 2. `scene/types.rs`: an [`IntegratorKind`] variant, in `ALL` and `name`.
//! 3. Its arm in `IntegratorKind::in_kernel_layout` below (whether it can integrate in the
//!    compiled kernels' layout; envs and batches ask this) and its arms in `cost.rs` (its
//!    evaluations per step and its buffers: the server admits work by these estimates, so
//!    they must hold).
//! 4. Tell users: `method` in `protocol/SCENE.md` and `protocol/schema/scene.schema.json`;
//!    its energy and convergence checks in `tests/`.

mod band;
mod dopri5;
mod linalg;
mod rk4;
mod ros2;
mod sparsity;
mod symplectic_euler;

pub use dopri5::{Dopri5, MAX_STEPS as DOPRI5_MAX_STEPS};
pub use rk4::Rk4;
pub use ros2::{BandShape, Ros2};
pub use sparsity::Sparsity;
pub use symplectic_euler::SymplecticEuler;
// NOTE: defined with the vector updates that read it, below the integrators.
pub use crate::kernel::vector::CoordinateRun;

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
    /// The entries [`velocity_of`](OdeSystem::velocity_of) names, as runs in increasing order
    /// (every run ahead of the next, none overlapping), so that the symplectic Euler method
    /// updates whole blocks at once instead of asking entry by entry. `None` (the default):
    /// ask entry by entry. Both give the same bits.
    fn coordinate_runs(&self) -> Option<&[CoordinateRun]> {
        None
    }
    /// Which entries each derivative may depend on, for implicit integrators ([`Ros2`]) to
    /// build and factor their Jacobian as a band. The default, `None`, declares nothing: the
    /// Jacobian is then taken as dense (`dim` evaluations and a `dim³` factorisation per step).
    /// Called once, when an integrator is built for the system.
    fn jacobian_sparsity(&self) -> Option<Sparsity> {
        None
    }
}

/// How far an integrator has got through one action, so that an action can be advanced in
/// slices (a server interleaves the slices of many sessions and can stop between them).
///
/// Start each action with [`ActionProgress::default`] and pass the same value to every
/// [`Integrator::advance_slice`] call of that action.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActionProgress {
    /// Integrator steps taken so far in this action (for an adaptive method: attempted steps,
    /// rejected ones included).
    pub steps_taken: u32,
    /// Simulated time covered so far (adaptive methods).
    pub(crate) t: f64,
    /// The previous attempt was rejected (adaptive methods).
    pub(crate) rejected_last: bool,
    /// The first slice of the action has run (adaptive methods evaluate `f` at its start).
    pub(crate) started: bool,
    /// The action is complete.
    pub done: bool,
}

/// Advances an [`OdeSystem`] in place. Implementations own their stage buffers, so advancing
/// never allocates.
pub trait Integrator {
    /// Advances `y` through at most `budget` more integrator steps (at least one) of an action
    /// of `steps` steps of length `h`, and returns true once the action is complete
    /// (`progress.done`). Fixed-step methods take exactly `steps` steps; an adaptive one
    /// covers the same time `h · steps` with steps of its own, `h` being its first trial. A
    /// state that cannot be advanced (the step size collapsed) comes back as NaN, which the
    /// env reports as diverged.
    ///
    /// Calling this until it returns true, with any budgets, gives bit for bit the state that
    /// one call with an unbounded budget gives: the slices only decide where the work may
    /// pause.
    fn advance_slice<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
        h: f64,
        steps: u32,
        progress: &mut ActionProgress,
        budget: u32,
    ) -> bool;

    /// Advances `y` over one whole action of `steps` steps of length `h` (see
    /// [`Integrator::advance_slice`]).
    fn advance<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64, steps: u32) {
        let mut progress = ActionProgress::default();
        while !self.advance_slice(sys, y, h, steps, &mut progress, u32::MAX) {}
    }
}

/// The number of fixed steps of the next slice: at most `budget` (at least one), at most
/// what is left of the action's `steps`. Marks the action done once the slice is counted.
pub(crate) fn fixed_slice(progress: &mut ActionProgress, steps: u32, budget: u32) -> u32 {
    let n = budget.max(1).min(steps - progress.steps_taken.min(steps));
    progress.steps_taken += n;
    progress.done = progress.steps_taken >= steps;
    n
}

impl IntegratorKind {
    /// Whether the method updates the state entry by entry, so that it can integrate in the
    /// compiled kernels' own layout (the same bits, fewer copies per evaluation) and a batch
    /// can step it in SIMD lanes. The others integrate in the observation's layout (ROS2 with
    /// the arm's declared Jacobian structure).
    pub fn in_kernel_layout(self) -> bool {
        match self {
            IntegratorKind::Rk4 | IntegratorKind::SymplecticEuler => true,
            IntegratorKind::Dopri5 | IntegratorKind::Ros2 => false,
        }
    }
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
    /// The integrator of `spec` for a state of length `dim`, with no declared structure (ROS2
    /// takes its Jacobian as dense; see [`Stepper::for_system`]).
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

    /// The integrator of `spec` for `sys` (its state length and, for ROS2, its declared
    /// structure).
    pub fn for_system<S: OdeSystem + ?Sized>(spec: &IntegratorSpec, sys: &S) -> Self {
        match spec.method {
            IntegratorKind::Ros2 => Stepper::Ros2(Ros2::for_system(sys)),
            _ => Self::new(spec, sys.dim()),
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
    fn advance_slice<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &mut [f64],
        h: f64,
        steps: u32,
        progress: &mut ActionProgress,
        budget: u32,
    ) -> bool {
        match self {
            Stepper::Rk4(i) => i.advance_slice(sys, y, h, steps, progress, budget),
            Stepper::Dopri5(i) => i.advance_slice(sys, y, h, steps, progress, budget),
            Stepper::SymplecticEuler(i) => i.advance_slice(sys, y, h, steps, progress, budget),
            Stepper::Ros2(i) => i.advance_slice(sys, y, h, steps, progress, budget),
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
