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
use crate::integrators::CostInputs;
use crate::scene::Scene;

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
/// Heap bytes of the step report an [`EnvBatch`](crate::EnvBatch) keeps per environment
/// (its outcome, whose lists have room for every piece of food or target).
const REPORT_BYTES: u64 = 512;
/// Environments of one SIMD lane group of an [`EnvBatch`](crate::EnvBatch).
const LANE_GROUP: usize = crate::kernel::envs::LANES;
/// Reference nanoseconds of one derivative evaluation: a fixed part and a part per particle.
const EVALUATION_NS: f64 = 250.0;
/// See [`EVALUATION_NS`].
const EVALUATION_NS_PER_PARTICLE: f64 = 18.0;
/// Reference nanoseconds per unit of ROS2's band work ([`BandShape::linear_work`]): the
/// factorisation, two solves and the Jacobian's extraction. Calibrated as a ratio to the
/// evaluations (callgrind instruction counts of one step, ROS2 against RK4, arm-100 to
/// arm-1000: ROS2 costs 12.6–14× RK4).
const BAND_NS_PER_UNIT: f64 = 2.5;

/// The estimated cost of an env of one scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvCost {
    /// Length of the state vector (the 2006 observation).
    pub state_len: usize,
    /// Length of the observation: the state, then what the task appends (e.g. the target
    /// positions of a target task with `observe_targets`).
    pub observation_len: usize,
    /// Length of the action vector.
    pub action_len: usize,
    /// Particles (nodes and food).
    pub particles: usize,
    /// Heap bytes of an env built by [`Env::new`](crate::Env::new).
    pub fresh_bytes: u64,
    /// Heap bytes of a clone of a built env (what each further env of a batch adds).
    pub clone_bytes: u64,
    /// Environments an [`EnvBatch`](crate::EnvBatch) of the scene steps as one group: the
    /// SIMD lanes of one evaluation (4) when its integrator runs in lanes, else 1.
    pub batch_group: usize,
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
        let band = layout.ros2_band_shape();
        let evaluation = EVALUATION_NS + EVALUATION_NS_PER_PARTICLE * particles as f64;
        let method = spec.method.cost(&CostInputs {
            state_len: n,
            evaluation_ns: evaluation,
            band: &band,
            band_ns_per_unit: BAND_NS_PER_UNIT,
            steps_per_action: spec.steps_per_action,
        });
        // RK4 and symplectic Euler integrate in the kernels' own layout (see `Env::new`).
        let arrays = spec.method.in_kernel_layout();
        // An env keeps an observation buffer of its own only when the task appends values.
        let appended = scene.task.observation_names().len() as u64;
        let observation = if appended > 0 { 8 * (n + appended) } else { 0 };
        let clone_bytes = BASE_BYTES
            + observation
            + n * CLONE_BYTES_PER_ELEMENT
            + method.own_bytes
            + crate::kernel::extra_heap_bytes(layout, method.kernel_stage_vectors, arrays);
        let fresh_bytes = clone_bytes
            + FRESH_BASE_BYTES
            + (n + appended) * FRESH_BYTES_PER_ELEMENT
            + method.shared_bytes;
        let ns_per_integrator_step = method.ns_per_step;
        let max_integrator_steps_per_action = method.max_steps_per_action;
        EnvCost {
            batch_group: if arrays { LANE_GROUP } else { 1 },
            state_len: layout.state_len(),
            observation_len: layout.state_len() + appended as usize,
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

    /// Heap bytes of an [`EnvBatch`](crate::EnvBatch) of `count` environments: its template
    /// env (built), and per environment no more than a clone holds (lanes share the kernels
    /// and keep one state each; a partial group's environments are clones) and its step
    /// report.
    pub fn env_batch_bytes(&self, count: usize) -> u64 {
        self.fresh_bytes + count.max(1) as u64 * (self.clone_bytes + REPORT_BYTES)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::IntegratorKind;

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
    fn ros2_grows_linearly_with_the_arm() {
        let cost = |name: &str, method| {
            let mut scene = Scene::builtin(name).unwrap();
            scene.integrator.method = method;
            EnvCost::of(&scene)
        };
        let (small, big) = (
            cost("arm-100", IntegratorKind::Ros2),
            cost("arm-1000", IntegratorKind::Ros2),
        );
        assert!(big.clone_bytes < 11 * small.clone_bytes);
        assert!(big.ns_per_integrator_step < 11.0 * small.ns_per_integrator_step);
        // Dearer than RK4 per step (about 26 evaluations and the band's algebra against 4),
        // and within a few megabytes for a thousand compartments (4.3 MB measured, most of it
        // the band and the sweep's list room).
        let rk4 = cost("arm-1000", IntegratorKind::Rk4);
        let ratio = big.ns_per_integrator_step / rk4.ns_per_integrator_step;
        assert!((10.0..20.0).contains(&ratio), "{ratio}");
        assert!(big.clone_bytes < 5 << 20, "{}", big.clone_bytes);
    }

    #[test]
    fn a_batch_is_one_fresh_env_and_clones() {
        let c = EnvCost::of(&Scene::builtin("food").unwrap());
        assert_eq!(c.batch_bytes(1), c.fresh_bytes);
        assert_eq!(c.batch_bytes(3), c.fresh_bytes + 2 * c.clone_bytes);
    }
}
