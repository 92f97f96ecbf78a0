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
//! 1. `integrators/<name>.rs`: the method's struct with its preallocated buffers, `impl
//!    Integrator` (how it advances) and `impl Method` (how it is built from the scene, whether
//!    it integrates in the kernels' layout, and its cost: the server admits work by that
//!    estimate, so it must hold).
//! 2. Register it: `mod <name>;` and one line in [`integrators!`] below.
//! 3. Name it: an [`IntegratorKind`] variant of the same name in `scene/types.rs` (its name in
//!    scene files, and in `ALL`); the registry's matches are exhaustive, so the compiler says
//!    if either half is missing.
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

/// What the cost model knows of an arm, for a method to estimate its share.
#[derive(Debug, Clone, Copy)]
pub struct CostInputs<'a> {
    /// Length of the state vector.
    pub state_len: u64,
    /// Reference nanoseconds of one derivative evaluation of this arm.
    pub evaluation_ns: f64,
    /// The arm's Jacobian band (for implicit methods).
    pub band: &'a BandShape,
    /// Reference nanoseconds per unit of [`BandShape::linear_work`].
    pub band_ns_per_unit: f64,
    /// The scene's nominal integrator steps per action.
    pub steps_per_action: u32,
}

/// A method's share of an environment's cost estimate ([`crate::EnvCost`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MethodCost {
    /// Heap bytes of the method's buffers that each environment holds.
    pub own_bytes: u64,
    /// Heap bytes that clones of an environment share (ROS2's plan).
    pub shared_bytes: u64,
    /// Stage vectors the compiled kernels keep in their own layout for it (0 for a method
    /// that does not integrate in that layout).
    pub kernel_stage_vectors: u64,
    /// Reference nanoseconds of one integrator step.
    pub ns_per_step: f64,
    /// The most integrator steps one action can take.
    pub max_steps_per_action: u32,
}

/// An integration method as a scene chooses it: how it is built, where it integrates and what
/// it costs. Each method's file implements it; [`integrators!`] registers it.
pub trait Method: Integrator + Sized {
    /// Whether the method updates the state entry by entry, so that it can integrate in the
    /// compiled kernels' own layout (the same bits, fewer copies per evaluation) and a batch
    /// can step it in SIMD lanes. Otherwise it integrates in the observation's layout.
    const IN_KERNEL_LAYOUT: bool;
    /// The method of `spec` for a state of length `dim`, with no declared structure.
    fn build(spec: &IntegratorSpec, dim: usize) -> Self;
    /// The method of `spec` for `sys` (by default: for its state length).
    fn for_system<S: OdeSystem + ?Sized>(spec: &IntegratorSpec, sys: &S) -> Self {
        Self::build(spec, sys.dim())
    }
    /// Derivative evaluations made so far (for benchmarks).
    fn evaluations(&self) -> u64;
    /// Its share of an environment's cost estimate.
    fn cost(inputs: &CostInputs) -> MethodCost;
}

/// Declares [`Stepper`], one variant per method, each named as its [`IntegratorKind`]
/// variant, and the dispatch from a kind to its [`Method`] impl.
macro_rules! integrators {
    ($($(#[doc = $doc:expr])+ $variant:ident($ty:ty),)*) => {
        /// The integrator a scene asked for.
        #[derive(Debug, Clone)]
        pub enum Stepper {
            $($(#[doc = $doc])+ $variant($ty),)*
        }

        impl Stepper {
            /// The integrator of `spec` for a state of length `dim`, with no declared
            /// structure (ROS2 takes its Jacobian as dense; see [`Stepper::for_system`]).
            pub fn new(spec: &IntegratorSpec, dim: usize) -> Self {
                match spec.method {
                    $(IntegratorKind::$variant => Stepper::$variant(<$ty as Method>::build(spec, dim)),)*
                }
            }

            /// The integrator of `spec` for `sys` (its state length and, for ROS2, its
            /// declared structure).
            pub fn for_system<S: OdeSystem + ?Sized>(spec: &IntegratorSpec, sys: &S) -> Self {
                match spec.method {
                    $(IntegratorKind::$variant => {
                        Stepper::$variant(<$ty as Method>::for_system(spec, sys))
                    })*
                }
            }

            /// Derivative evaluations made so far (for benchmarks).
            pub fn evaluations(&self) -> u64 {
                match self {
                    $(Stepper::$variant(i) => i.evaluations(),)*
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
                    $(Stepper::$variant(i) => i.advance_slice(sys, y, h, steps, progress, budget),)*
                }
            }
        }

        impl IntegratorKind {
            /// Whether the method can integrate in the compiled kernels' own layout
            /// ([`Method::IN_KERNEL_LAYOUT`]); envs and batches ask this.
            pub fn in_kernel_layout(self) -> bool {
                match self {
                    $(IntegratorKind::$variant => <$ty as Method>::IN_KERNEL_LAYOUT,)*
                }
            }

            /// The method's share of an environment's cost estimate ([`Method::cost`]).
            pub fn cost(self, inputs: &CostInputs) -> MethodCost {
                match self {
                    $(IntegratorKind::$variant => <$ty as Method>::cost(inputs),)*
                }
            }
        }
    };
}

integrators! {
    /// Classic RK4.
    Rk4(Rk4),
    /// Dormand–Prince 5(4).
    Dopri5(Dopri5),
    /// Symplectic Euler.
    SymplecticEuler(SymplecticEuler),
    /// ROS2.
    Ros2(Ros2),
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
