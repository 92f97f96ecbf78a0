//! Observation and action spaces, and the env specification.

use serde::{Deserialize, Serialize};

use crate::bodies::Layout;
use crate::laws::Variant;
use crate::scene::Scene;

/// A box space: per-component bounds and names. An unbounded component would have infinite
/// bounds (written as JSON `null` by serde_json); the spaces of an [`Env`](crate::Env) are all
/// finite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxSpace {
    /// Shape (one dimension).
    pub shape: Vec<usize>,
    /// Lower bounds.
    pub low: Vec<f64>,
    /// Upper bounds.
    pub high: Vec<f64>,
    /// Element type, always `float64`.
    pub dtype: String,
    /// A name per component.
    pub names: Vec<String>,
}

impl BoxSpace {
    fn new(names: Vec<String>, low: f64, high: f64) -> Self {
        let n = names.len();
        BoxSpace {
            shape: vec![n],
            low: vec![low; n],
            high: vec![high; n],
            dtype: "float64".to_string(),
            names,
        }
    }

    /// Number of components.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True for a zero-sized space.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
}

/// What a client needs to know about an env before using it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EnvSpec {
    /// Scene name.
    pub scene: String,
    /// Model variant.
    pub variant: Variant,
    /// Observation space.
    pub observation_space: BoxSpace,
    /// Action space: `[dorsal, transversal, ventral]` per compartment, each in `[0, 1]`.
    pub action_space: BoxSpace,
    /// Smallest and largest reward a single step can pay.
    pub reward_range: [f64; 2],
    /// Actions per episode before truncation.
    pub time_limit: u64,
    /// Integrator steps per action.
    pub steps_per_action: u32,
    /// Integrator step length.
    pub step: f64,
    /// Simulated time per action.
    pub action_duration: f64,
}

impl EnvSpec {
    /// The spec of a (validated) scene.
    pub fn new(scene: &Scene, layout: &Layout) -> Self {
        let mut obs = vec!["theta".to_string(), "omega".to_string()];
        let quad =
            |prefix: &str, i: usize| ["x", "y", "vx", "vy"].map(|c| format!("{prefix}[{i}].{c}"));
        for j in 1..=layout.compartments {
            obs.extend(quad("upper", j));
        }
        for j in 1..=layout.compartments {
            obs.extend(quad("lower", j));
        }
        for k in 0..layout.food {
            obs.extend(quad("food", k));
        }
        // NOTE: what the task appends (e.g. the target positions) comes after the state.
        obs.extend(scene.task.observation_names());
        let act = (0..layout.compartments)
            .flat_map(|c| {
                ["dorsal", "transversal", "ventral"].map(|m| format!("compartment[{c}].{m}"))
            })
            .collect();
        let i = &scene.integrator;
        EnvSpec {
            scene: scene.name.clone(),
            variant: scene.variant,
            // NOTE: every observation component stays within the divergence bound: a state
            // beyond it ends the episode and is never observed. So the bound is a true limit,
            // and clients (Gymnasium's checker among them) get a finite box.
            observation_space: BoxSpace::new(obs, -scene.divergence_bound, scene.divergence_bound),
            action_space: BoxSpace::new(act, 0.0, 1.0),
            reward_range: scene.task.reward_range(),
            time_limit: scene.task.time_limit(),
            steps_per_action: i.steps_per_action,
            step: i.step,
            action_duration: i.step * i.steps_per_action as f64,
        }
    }
}
