//! A generator for arms of any number of compartments, so that scale tests and benchmarks need
//! no hand-written scene files.

use serde::{Deserialize, Serialize};

use crate::constants::Constants;
use crate::laws::{LawOverrides, Variant};

use super::types::*;

/// How node masses vary from base to tip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MassProfile {
    /// Linear from `base` to `tip`.
    Linear {
        /// Mass of each base node.
        base: f64,
        /// Mass of each tip node.
        tip: f64,
    },
    /// Every node has this mass.
    Uniform(f64),
}

/// Parameters of a generated straight arm along +x, base centre at the origin's pair
/// `(0, ±base_width/2)` shifted so the lower base node sits at `(0, 0)` like the 2006 arm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmGenerator {
    /// Number of compartments, at least 1.
    pub compartments: usize,
    /// Arm length from base to tip.
    pub length: f64,
    /// Width of the base pair.
    pub base_width: f64,
    /// Width of the tip pair (linear taper in between).
    pub tip_width: f64,
    /// Node masses.
    pub mass: MassProfile,
    /// Model variant of the generated scene.
    pub variant: Variant,
}

impl Default for ArmGenerator {
    /// A 12-compartment arm shaped like the 2006 one (length 12, width 1, masses 1 to 0.7).
    fn default() -> Self {
        ArmGenerator {
            compartments: 12,
            length: 12.0,
            base_width: 1.0,
            tip_width: 1.0,
            mass: MassProfile::Linear {
                base: 1.0,
                tip: 0.7,
            },
            variant: Variant::Described,
        }
    }
}

impl ArmGenerator {
    /// A generator with `compartments` compartments of unit length and the 2006 proportions.
    pub fn with_compartments(compartments: usize) -> Self {
        ArmGenerator {
            compartments,
            length: compartments as f64,
            ..ArmGenerator::default()
        }
    }

    /// The generated arm.
    pub fn arm(&self) -> Arm {
        let n = self.compartments.max(1);
        let pairs = (0..=n)
            .map(|j| {
                let s = j as f64 / n as f64;
                let x = s * self.length;
                let w = self.base_width + s * (self.tip_width - self.base_width);
                let mid = 0.5 * self.base_width;
                let mass = match self.mass {
                    MassProfile::Linear { base, tip } => base + s * (tip - base),
                    MassProfile::Uniform(m) => m,
                };
                let node = |y: f64| Node {
                    mass,
                    position: [x, y],
                    velocity: [0.0, 0.0],
                };
                NodePair {
                    upper: node(mid + 0.5 * w),
                    lower: node(mid - 0.5 * w),
                }
            })
            .collect();
        Arm { pairs }
    }

    /// A complete scene: the generated arm with a target task whose single target lies below
    /// the arm at two thirds of its length (reachable by bending, not by resting).
    pub fn scene(&self) -> Scene {
        Scene {
            name: format!("arm-{}", self.compartments),
            variant: self.variant,
            divergence_bound: 1e6,
            laws: LawOverrides::default(),
            constants: Constants::default(),
            integrator: IntegratorSpec::default(),
            randomize: Randomization::default(),
            task: TaskSpec::Target(TargetTask {
                time_limit: 1000,
                step_reward: -0.01,
                objective: Objective::Target(Target {
                    position: [2.0 / 3.0 * self.length, -0.25 * self.length],
                    reward: 10.0,
                }),
                observe_targets: false,
            }),
            arm: self.arm(),
        }
    }
}
