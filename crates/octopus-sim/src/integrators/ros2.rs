//! ROS2: a two-stage, second-order, L-stable Rosenbrock-W method (Verwer, Spee, Blom and
//! Hundsdorfer, *SIAM J. Sci. Comput.* 20 (1999)), for the stiff muscle and pressure springs.
//!
//! ```text
//! (I − γ h W) k1 = f(y)
//! (I − γ h W) k2 = f(y + h k1) − 2 k1
//! y ← y + (3/2) h k1 + (1/2) h k2,        γ = 1 + 1/√2
//! ```
//!
//! Why this one: the arm's stiffness is in its springs (pressure, muscles) and friction, and
//! the method only solves linear systems (no Newton iteration, so no convergence test that
//! could fail on the non-smooth force laws: the muscle cut-off, the repulsion jump at `T_r`,
//! the legacy square root). `γ = 1 + 1/√2` makes it L-stable (its stability function vanishes
//! at infinity), so stiff components are damped rather than amplified. It is a *W*-method:
//! second order for any matrix `W`, the Jacobian `J` or an approximation of it. So a
//! finite-difference Jacobian costs no order, and neither does one that leaves out weak
//! couplings.
//!
//! Two ways to build and factor `I − γ h W`, chosen by the system:
//! - a system that declares its structure ([`OdeSystem::jacobian_sparsity`], as the arm
//!   does) gets the banded path: only the velocities' rows are estimated, from
//!   `2 × groups` evaluations of columns that share no row, and the system reduced to them is
//!   factored as a band (see `banded.rs`). Memory and work grow linearly with the arm: for
//!   the arm, 26 evaluations and a band of 7 + 7 diagonals over half the state, whatever its
//!   length. The arm's repulsion between particles far apart along it (a folded arm) is left
//!   out of the declared structure, so it is treated explicitly: weak (`k_r/d^{p_r}`, a jump
//!   of `k_r/T_r^{p_r}` at the threshold) next to the springs, it costs no stability
//!   (`tests/ros2.rs` checks a folded arm, where it is active, against the dense method);
//! - any other system gets the dense path: `dim` evaluations for the Jacobian and a dense
//!   `dim³` factorisation per step.
//!
//! NOTE: the Jacobian is taken afresh at every step. Reusing one per action (which a W-method
//! allows in principle) was tried: on the legacy model, whose square-root pressure has an
//! unbounded derivative near the desired areas, it diverged at the default step and gave
//! step-dependent answers at small ones, while a fresh Jacobian converged.

mod banded;
mod dense;
mod plan;

use std::sync::Arc;

use super::{fixed_slice, ActionProgress, CostInputs, Integrator, Method, MethodCost, OdeSystem};
use crate::scene::IntegratorSpec;
use banded::Banded;
use dense::Dense;
use plan::Plan;

/// ROS2 with its Jacobian, factorisation and stage buffers.
#[derive(Debug, Clone)]
pub struct Ros2 {
    f0: Vec<f64>,
    k1: Vec<f64>,
    k2: Vec<f64>,
    tmp: Vec<f64>,
    scratch: Vec<f64>,
    linear: Linear,
    /// Derivative evaluations made so far.
    pub evaluations: u64,
}

/// How `I − γ h W` is built, factored and solved.
#[derive(Debug, Clone)]
enum Linear {
    Dense(Dense),
    Banded(Banded),
}

/// `γ = 1 + 1/√2`.
const GAMMA: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// The shape of the banded path for a system, known before it is built (for cost estimates).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BandShape {
    /// Length of the state.
    pub dim: usize,
    /// Entries solved for (the state without its coordinates).
    pub solved: usize,
    /// Sub- and superdiagonals of the reduced matrix.
    pub lower: usize,
    /// See [`BandShape::lower`].
    pub upper: usize,
    /// Column groups: each Jacobian takes `2 × groups` evaluations.
    pub groups: usize,
    /// Reduced-pattern entries (rows over all columns).
    pub entries: usize,
}

impl BandShape {
    /// Heap bytes each instance of the banded ROS2 holds (stage vectors and matrices).
    pub fn own_bytes(&self) -> u64 {
        (5 * self.dim * 8) as u64 + Banded::bytes(self.solved, self.lower, self.upper)
    }

    /// Heap bytes of the plan the instances cloned from one share.
    pub fn shared_bytes(&self) -> u64 {
        4 * (4 * self.solved + self.entries + self.groups + 2) as u64
    }

    /// Derivative evaluations per step: the Jacobian's two parts and the two stages.
    pub fn evaluations_per_step(&self) -> usize {
        2 * self.groups + 2
    }

    /// The band work of one step, in units proportional to the multiply-adds of the
    /// factorisation (`solved × lower × (lower + upper)` with every row interchange), of the
    /// two solves and of the Jacobian's extraction: `solved × (lower + 1) × (lower + upper + 1)`.
    pub fn linear_work(&self) -> f64 {
        (self.solved * (self.lower + 1) * (self.lower + self.upper + 1)) as f64
    }
}

impl Ros2 {
    /// The dense method for a state of length `dim` (no structure known).
    pub fn new(dim: usize) -> Self {
        Self::with(dim, Linear::Dense(Dense::new(dim)))
    }

    /// The method for `sys`: banded when it declares its structure
    /// ([`OdeSystem::jacobian_sparsity`]), dense otherwise. Use it with `sys` (or a system of
    /// the same structure).
    pub fn for_system<S: OdeSystem + ?Sized>(sys: &S) -> Self {
        let dim = sys.dim();
        match sys.jacobian_sparsity() {
            Some(s) => Self::with(
                dim,
                Linear::Banded(Banded::new(Arc::new(Plan::new(sys, &s)))),
            ),
            None => Self::new(dim),
        }
    }

    fn with(dim: usize, linear: Linear) -> Self {
        let z = vec![0.0; dim];
        Ros2 {
            f0: z.clone(),
            k1: z.clone(),
            k2: z.clone(),
            tmp: z.clone(),
            scratch: z,
            linear,
            evaluations: 0,
        }
    }

    /// The shape of the banded path, or `None` for the dense one.
    pub fn band_shape(&self) -> Option<BandShape> {
        match &self.linear {
            Linear::Dense(_) => None,
            Linear::Banded(b) => {
                let p = b.plan();
                Some(BandShape {
                    dim: self.f0.len(),
                    solved: p.len,
                    lower: p.lower,
                    upper: p.upper,
                    groups: p.groups(),
                    entries: p.rows.len(),
                })
            }
        }
    }

    /// Builds `W` at `y` (`f(y)` in `f0`) and factors `I − γ h W`; false when singular.
    fn build<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &[f64], h: f64) -> bool {
        let (f0, tmp, scratch, ev) = (
            &self.f0,
            &mut self.tmp,
            &mut self.scratch,
            &mut self.evaluations,
        );
        match &mut self.linear {
            Linear::Dense(d) => d.build(sys, y, f0, tmp, scratch, h, ev),
            Linear::Banded(b) => b.build(sys, y, f0, tmp, scratch, h, ev),
        }
    }

    /// Solves `(I − γ h W) k = r` in place.
    fn solve(linear: &mut Linear, k: &mut [f64], scratch: &mut [f64]) {
        match linear {
            Linear::Dense(d) => d.solve(k, scratch),
            Linear::Banded(b) => b.solve(k),
        }
    }

    /// One step of length `h` (`W` built and factored); `f(y)` is in `f0`.
    fn step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, y: &mut [f64], h: f64) {
        self.k1.copy_from_slice(&self.f0);
        Self::solve(&mut self.linear, &mut self.k1, &mut self.scratch);
        for ((t, y), k) in self.tmp.iter_mut().zip(y.iter()).zip(&self.k1) {
            *t = y + h * k;
        }
        sys.derivative(&self.tmp, &mut self.k2);
        self.evaluations += 1;
        for (k2, k1) in self.k2.iter_mut().zip(&self.k1) {
            *k2 -= 2.0 * k1;
        }
        Self::solve(&mut self.linear, &mut self.k2, &mut self.scratch);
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
            if !self.build(sys, y, h) {
                y.fill(f64::NAN);
                progress.done = true;
                return true;
            }
            self.step(sys, y, h);
        }
        progress.done
    }
}

impl Method for Ros2 {
    const IN_KERNEL_LAYOUT: bool = false;

    fn build(_spec: &IntegratorSpec, dim: usize) -> Self {
        Ros2::new(dim)
    }

    fn for_system<S: OdeSystem + ?Sized>(_spec: &IntegratorSpec, sys: &S) -> Self {
        Ros2::for_system(sys)
    }

    fn evaluations(&self) -> u64 {
        self.evaluations
    }

    fn cost(c: &CostInputs) -> MethodCost {
        MethodCost {
            own_bytes: c.band.own_bytes(),
            shared_bytes: c.band.shared_bytes(),
            kernel_stage_vectors: 0,
            // A banded Jacobian from a few grouped evaluations, its factorisation and two
            // solves: linear in the arm.
            ns_per_step: c.band.evaluations_per_step() as f64 * c.evaluation_ns
                + c.band.linear_work() * c.band_ns_per_unit,
            max_steps_per_action: c.steps_per_action,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrators::test_systems::{order, Decay, Spring, Stiff};
    use crate::integrators::Sparsity;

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

    /// A stiff nonlinear chain of masses `[x_0, v_0, x_1, v_1, …]`: springs of stiffness `k`
    /// between neighbours (and to walls at both ends), cubic friction and a cubic spring to
    /// rest, and a weak spring of stiffness `far` between the two end masses, which the
    /// declared structure leaves out (as the arm leaves out repulsion across a fold).
    struct Chain {
        n: usize,
        k: f64,
        far: f64,
        declare: bool,
    }

    impl OdeSystem for Chain {
        fn dim(&self) -> usize {
            2 * self.n
        }
        fn derivative(&mut self, y: &[f64], dy: &mut [f64]) {
            let n = self.n;
            for i in 0..n {
                let x = |j: usize| y[2 * j];
                let left = if i > 0 { x(i - 1) } else { 0.0 };
                let right = if i + 1 < n { x(i + 1) } else { 0.0 };
                let v = y[2 * i + 1];
                let other = if i == 0 {
                    x(n - 1)
                } else if i == n - 1 {
                    x(0)
                } else {
                    x(i)
                };
                dy[2 * i] = v;
                dy[2 * i + 1] =
                    self.k * (left - 2.0 * x(i) + right) - v * (0.5 + v * v) - x(i).powi(3)
                        + self.far * (other - x(i));
            }
        }
        fn velocity_of(&self, i: usize) -> Option<usize> {
            i.is_multiple_of(2).then_some(i + 1)
        }
        fn jacobian_sparsity(&self) -> Option<Sparsity> {
            if !self.declare {
                return None;
            }
            // Masses from the middle outwards, so the band order is not the state order.
            let n = self.n;
            let mass = |m: usize| {
                if m.is_multiple_of(2) {
                    m / 2
                } else {
                    n - 1 - m / 2
                }
            };
            let mut s = Sparsity::new((0..n).flat_map(|m| [2 * mass(m), 2 * mass(m) + 1]));
            for i in 0..n {
                for j in i.saturating_sub(1)..=(i + 1).min(n - 1) {
                    s.couple_all(&[2 * i + 1], &[2 * j, 2 * j + 1]);
                }
            }
            Some(s)
        }
    }

    fn chain(k: f64, far: f64, declare: bool) -> Chain {
        Chain {
            n: 9,
            k,
            far,
            declare,
        }
    }

    fn start(n: usize, scale: f64) -> Vec<f64> {
        (0..2 * n)
            .map(|i| ((i * 7 % 5) as f64 - 2.0) * scale)
            .collect()
    }

    fn run(sys: &mut Chain, ros2: &mut Ros2, y0: &[f64], h: f64, steps: u32) -> Vec<f64> {
        let mut y = y0.to_vec();
        ros2.advance(sys, &mut y, h, steps);
        y
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_banded_path_is_the_dense_one_where_the_structure_is_complete() {
        let mut sys = chain(400.0, 0.0, true);
        let mut banded = Ros2::for_system(&sys);
        let shape = banded.band_shape().expect("banded");
        // The velocities in band order interleave the two halves of the chain, so a mass's
        // neighbours are two positions away: five diagonals, five groups.
        assert_eq!((shape.solved, shape.lower, shape.upper), (9, 2, 2));
        assert_eq!(shape.groups, 4);
        let Linear::Banded(plan) = &banded.linear else {
            unreachable!()
        };
        assert_eq!(shape.shared_bytes(), plan.plan().bytes());
        // Every |y| stays below 1, so both take their differences with the same increments
        // and estimate the same matrix: after one step only rounding in the solves tells them
        // apart. That rounding moves the next finite-difference Jacobian by its noise
        // (eps |f| / δ, about 1e-9 of it), so later steps differ a little more.
        let y0 = start(9, 0.01);
        let mut dense = Ros2::new(sys.dim());
        for (steps, tolerance) in [(1, 1e-15), (40, 1e-9)] {
            let b = run(&mut sys, &mut banded, &y0, 0.05, steps);
            let d = run(&mut sys, &mut dense, &y0, 0.05, steps);
            assert!(
                max_diff(&b, &d) < tolerance,
                "{steps}: {}",
                max_diff(&b, &d)
            );
            assert!(b.iter().all(|x| x.abs() < 1.0) && b.iter().any(|x| x.abs() > 1e-4));
        }
        assert_eq!(banded.evaluations, 41 * shape.evaluations_per_step() as u64);
        assert_eq!(dense.evaluations, 41 * (sys.dim() as u64 + 2));
    }

    #[test]
    fn banded_is_second_order_with_a_coupling_left_out_and_stable_when_stiff() {
        // The end-to-end spring is not declared: W is not J, and a W-method keeps order 2.
        let y0 = start(9, 0.3);
        let reference = {
            let mut y = y0.clone();
            let mut sys = chain(25.0, 5.0, false);
            crate::integrators::Rk4::new(18).advance(&mut sys, &mut y, 1e-3, 2000);
            y
        };
        let error = |steps: u32| {
            let mut sys = chain(25.0, 5.0, true);
            let mut r = Ros2::for_system(&sys);
            max_diff(
                &run(&mut sys, &mut r, &y0, 2.0 / steps as f64, steps),
                &reference,
            )
        };
        let (e1, e2) = (error(400), error(800));
        assert!((order(e1, e2) - 2.0).abs() < 0.15, "{e1} {e2}");
        // h √(4k) = 100: far beyond the explicit limit, the banded method damps.
        let mut sys = chain(1e4, 30.0, true);
        let mut r = Ros2::for_system(&sys);
        let y = run(&mut sys, &mut r, &y0, 0.5, 40);
        assert!(y.iter().all(|x| x.abs() < 1.0), "{y:?}");
    }

    #[test]
    fn a_system_without_structure_gets_the_dense_path() {
        assert_eq!(Ros2::for_system(&chain(1.0, 0.0, false)).band_shape(), None);
        assert_eq!(Ros2::for_system(&Stiff).band_shape(), None);
    }
}
