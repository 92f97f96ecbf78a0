//! What an environment will cost, known from its scene before anything is built: the heap
//! bytes it holds and the compute one action takes.
//!
//! A server that serves many clients admits each request against budgets, so it needs these
//! figures *before* it allocates. They come from a model of the buffers [`Env`](crate::Env)
//! allocates (state vectors, integrator stages, particle arrays, the spec's names) and of the
//! work of one derivative evaluation. `tests/cost.rs` measures real envs with a counting
//! allocator and keeps the model an upper bound within a small factor of the truth; change the
//! coefficients here when it says so.
//!
//! Compute is given in *reference nanoseconds*: the time on the machine the model was
//! calibrated on (an Intel Xeon guest, one core, unloaded). It is an estimate for admission
//! and for sizing slices of work, not a promise: a caller that must bound time measures it.

use crate::bodies::Layout;
use crate::scene::{IntegratorKind, Scene};

/// Heap bytes an env holds besides its arrays: the scene, task trackers and small vectors.
const BASE_BYTES: u64 = 4 * 1024;
/// Heap bytes per state element of a cloned env for everything but the integrator's stage
/// buffers: the state copies, the particle arrays and the compiled force kernels.
const CLONE_BYTES_PER_ELEMENT: u64 = 136;
/// Extra heap bytes per state element of a freshly built env: the shared spec (a name per
/// observation and action element) and the scene, which clones share, plus the slack of
/// vectors grown while building.
const FRESH_BYTES_PER_ELEMENT: u64 = 400;
/// Extra heap bytes of a freshly built env that do not grow with the state.
const FRESH_BASE_BYTES: u64 = 8 * 1024;
/// Reference nanoseconds of one derivative evaluation: a fixed part and a part per particle.
const EVALUATION_NS: f64 = 250.0;
/// See [`EVALUATION_NS`].
const EVALUATION_NS_PER_PARTICLE: f64 = 18.0;
/// Reference nanoseconds per floating-point operation of dense linear algebra (ROS2).
const DENSE_NS_PER_FLOP: f64 = 0.5;

/// The estimated cost of an env of one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvCost {
    /// Length of the state and observation vector.
    pub state_len: usize,
    /// Length of the action vector.
    pub action_len: usize,
    /// Particles (nodes and food).
    pub particles: usize,
    /// Heap bytes of an env built by [`Env::new`](crate::Env::new).
    pub fresh_bytes: u64,
    /// Heap bytes of a clone of a built env (what each further env of a batch adds).
    pub clone_bytes: u64,
    /// Integrator steps of one action (nominal, for an adaptive integrator).
    pub integrator_steps_per_action: u32,
    /// The most integrator steps one action can take (an adaptive integrator may take far
    /// more than its nominal count before it gives up).
    pub max_integrator_steps_per_action: u32,
    /// Reference nanoseconds of one integrator step: the smallest unit of work an action can
    /// be divided into (see [`Env::continue_step`](crate::Env::continue_step)).
    pub ns_per_integrator_step: f64,
}

impl EnvCost {
    /// The estimate for `scene` (which need not be validated; counts are taken as they are).
    pub fn of(scene: &Scene) -> EnvCost {
        let layout = Layout {
            compartments: scene.compartments(),
            food: scene.food_count(),
        };
        let n = layout.state_len() as u64;
        let particles = layout.particles();
        let spec = scene.integrator;
        let (stage_vectors, dense_matrices) = integrator_buffers(spec.method);
        let arrays = matches!(
            spec.method,
            IntegratorKind::Rk4 | IntegratorKind::SymplecticEuler
        );
        let clone_bytes = BASE_BYTES
            + n * (CLONE_BYTES_PER_ELEMENT + 8 * stage_vectors)
            + dense_matrices * 8 * n * n
            + crate::kernel::extra_heap_bytes(layout, stage_vectors, arrays);
        let fresh_bytes = clone_bytes + FRESH_BASE_BYTES + n * FRESH_BYTES_PER_ELEMENT;
        let evaluation = EVALUATION_NS + EVALUATION_NS_PER_PARTICLE * particles as f64;
        let nf = n as f64;
        let ns_per_integrator_step = match spec.method {
            IntegratorKind::Rk4 => 4.0 * evaluation,
            IntegratorKind::SymplecticEuler => evaluation,
            IntegratorKind::Dopri5 => 6.0 * evaluation,
            // A finite-difference Jacobian (one evaluation per column and one more), the
            // dense LU factorisation and two solves.
            IntegratorKind::Ros2 => {
                (nf + 2.0) * evaluation + (nf * nf * nf / 3.0 + 4.0 * nf * nf) * DENSE_NS_PER_FLOP
            }
        };
        let max_integrator_steps_per_action = match spec.method {
            IntegratorKind::Dopri5 => crate::integrators::DOPRI5_MAX_STEPS,
            _ => spec.steps_per_action,
        };
        EnvCost {
            state_len: layout.state_len(),
            action_len: 3 * layout.compartments,
            particles,
            fresh_bytes,
            clone_bytes,
            integrator_steps_per_action: spec.steps_per_action,
            max_integrator_steps_per_action,
            ns_per_integrator_step,
        }
    }

    /// Heap bytes of `count` envs made as a batch is: one built, the others cloned from it.
    pub fn batch_bytes(&self, count: usize) -> u64 {
        self.fresh_bytes + self.clone_bytes * (count.max(1) as u64 - 1)
    }

    /// Reference nanoseconds of one action at the nominal integrator step count.
    pub fn ns_per_action(&self) -> f64 {
        self.ns_per_integrator_step * f64::from(self.integrator_steps_per_action)
    }

    /// Reference nanoseconds of one action at the most steps it can take.
    pub fn max_ns_per_action(&self) -> f64 {
        self.ns_per_integrator_step * f64::from(self.max_integrator_steps_per_action)
    }
}

/// State-length vectors and state-length-squared matrices an integrator keeps.
fn integrator_buffers(method: IntegratorKind) -> (u64, u64) {
    match method {
        // k1..k4 and a stage.
        IntegratorKind::Rk4 => (5, 0),
        // Seven stages, a stage sum and the candidate.
        IntegratorKind::Dopri5 => (9, 0),
        // The derivative.
        IntegratorKind::SymplecticEuler => (1, 0),
        // f0, k1, k2, a stage, scratch and the pivots; the Jacobian and its factors.
        IntegratorKind::Ros2 => (6, 2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bigger_scenes_cost_more() {
        let small = EnvCost::of(&Scene::builtin("arm-10").unwrap());
        let big = EnvCost::of(&Scene::builtin("arm-100").unwrap());
        assert!(big.clone_bytes > 5 * small.clone_bytes);
        assert!(big.ns_per_action() > 5.0 * small.ns_per_action());
        assert_eq!(big.state_len, 802);
        assert_eq!(big.action_len, 300);
    }

    #[test]
    fn ros2_grows_with_the_square_of_the_state() {
        let mut scene = Scene::builtin("arm-100").unwrap();
        let rk4 = EnvCost::of(&scene);
        scene.integrator.method = IntegratorKind::Ros2;
        let ros2 = EnvCost::of(&scene);
        assert!(ros2.clone_bytes > 2 * 8 * 802 * 802);
        assert!(ros2.ns_per_integrator_step > 100.0 * rk4.ns_per_integrator_step);
    }

    #[test]
    fn a_batch_is_one_fresh_env_and_clones() {
        let c = EnvCost::of(&Scene::builtin("food").unwrap());
        assert_eq!(c.batch_bytes(1), c.fresh_bytes);
        assert_eq!(c.batch_bytes(3), c.fresh_bytes + 2 * c.clone_bytes);
    }
}
