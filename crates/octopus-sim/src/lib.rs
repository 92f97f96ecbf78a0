//! # octopus-sim
//!
//! The 2-D octopus arm of the 2006 reinforcement-learning benchmark as a library with no I/O:
//! point-mass nodes joined by muscles, compartment pressure, gravity, buoyancy, quadratic fluid
//! friction, inter-particle repulsion, a base pair constrained to a circle, food, a mouth and
//! targets, integrated with RK4 (or another integrator the scene chooses).
//!
//! Two model variants are data in the [`Scene`]: `described` (the physics description, word
//! for word; the default) and `legacy` (what the 2006 program really computes, so that published
//! results reproduce). See `docs/MODEL.md` in the repository for every difference.
//!
//! # Layout
//! - [`scene`]: the serde scene type, validation, TOML/JSON/2006-XML I/O, built-ins, generator,
//!   and the [`SceneCatalogue`] that resolves scene names (built-ins, `arm-N`, operator files).
//! - [`forces`]: one file per force term, item by item (the reference); [`dynamics`]
//!   assembles the terms a scene needs and evaluates them with kernels compiled from them
//!   (struct-of-arrays, four compartments at a time, AVX2 where the processor has it, bit for
//!   bit the reference's results).
//! - [`integrators`]: the integrator interface; RK4 (the default), Dormand–Prince 5(4),
//!   symplectic Euler and the Rosenbrock method ROS2.
//! - [`task`]: the [`Task`](task::Task) trait (what the agent is rewarded for, and how to add a
//!   task) and the food and target tasks.
//! - [`env`](mod@env): the Gymnasium-shaped [`Env`] (reset, step, observation, state, spaces).
//! - [`batch`]: [`EnvBatch`], many environments of one scene stepped together, four at a time
//!   as SIMD lanes, each bit for bit what an [`Env`] gives.
//! - [`cost`]: what an env of a scene will cost (heap bytes, compute per action), known
//!   before it is built.
//!
//! # Example
//! ```
//! use octopus_sim::{Env, ResetOptions, Scene};
//! let mut env = Env::new(Scene::builtin("target")?)?;
//! env.reset(Some(1), &ResetOptions::default())?;
//! let n = env.spec().action_space.len();
//! let out = env.step(&vec![1.0; n])?;
//! println!("reward {} after one action", out.reward);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]
// NOTE: comparisons such as `!(x > 0.0)` are written that way on purpose: a NaN must take the
// same branch as in the reference terms (and as in the 2006 program).
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod batch;
pub mod bodies;
mod checks;
pub mod constants;
pub mod cost;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod forces;
pub mod integrators;
mod kernel;
pub mod laws;
pub mod math;
mod randomization;
pub mod scene;
pub mod task;

/// The version of this crate, written into recordings so a replay can say which simulation
/// produced them.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

pub use batch::{BatchChunk, ChunksMut, EnvBatch, EnvBatchBuilder};
pub use constants::Constants;
pub use cost::EnvCost;
pub use env::{
    BoxSpace, EndReason, Env, EnvSpec, EnvState, EpisodeStatus, ResetInfo, ResetOptions, StepInfo,
    StepOutcome,
};
pub use error::{BatchError, CatalogueError, EnvError, SceneError};
pub use kernel::simd::{Simd, UnknownSimd, SIMD_ENV};
pub use laws::{BaseLaw, FrictionLaw, LawOverrides, Laws, MuscleLaw, PressureLaw, Variant};
pub use scene::{
    ArmGenerator, Scene, SceneCatalogue, SceneFormat, Schedule, BUILTIN_SCENES, DEFAULT_SCENE,
};
pub use task::TaskState;
