//! The force terms, one law per file, and the list of terms a scene is built with.

pub mod base;
pub mod buoyancy;
pub mod friction;
pub mod gravity;
pub mod muscle;
pub mod pressure;
pub mod repulsion;
pub mod weight;

pub use base::Base;
pub use buoyancy::Buoyancy;
pub use friction::{AnisotropicFriction, IsotropicFriction};
pub use gravity::Gravity;
pub use muscle::{Muscle, MuscleCoefficients, Muscles};
pub use pressure::{Compartment, Pressure};
pub use repulsion::Repulsion;
pub use weight::NetWeight;

use crate::bodies::Bodies;

/// One force term, as assembled for a scene. A term that a scene does not need is simply not
/// in its list.
#[derive(Debug, Clone, PartialEq)]
pub enum ForceTerm {
    /// Compartment pressure.
    Pressure(Pressure),
    /// Muscles.
    Muscles(Muscles),
    /// Isotropic friction.
    IsotropicFriction(IsotropicFriction),
    /// Legacy anisotropic friction.
    AnisotropicFriction(AnisotropicFriction),
    /// Pairwise repulsion.
    Repulsion(Repulsion),
    /// Gravity.
    Gravity(Gravity),
    /// Buoyancy.
    Buoyancy(Buoyancy),
    /// Gravity and buoyancy together, only where they do not cancel.
    Weight(NetWeight),
}

impl ForceTerm {
    /// Adds this term's forces to `b`.
    #[inline]
    pub fn apply(&mut self, b: &mut Bodies, activation: &[f64]) {
        match self {
            ForceTerm::Pressure(t) => t.apply(b),
            ForceTerm::Muscles(t) => t.apply(b, activation),
            ForceTerm::IsotropicFriction(t) => t.apply(b),
            ForceTerm::AnisotropicFriction(t) => t.apply(b),
            ForceTerm::Repulsion(t) => t.apply(b),
            ForceTerm::Gravity(t) => t.apply(b),
            ForceTerm::Buoyancy(t) => t.apply(b),
            ForceTerm::Weight(t) => t.apply(b),
        }
    }

    /// A short name (for diagnostics and counters).
    pub fn name(&self) -> &'static str {
        match self {
            ForceTerm::Pressure(_) => "pressure",
            ForceTerm::Muscles(_) => "muscles",
            ForceTerm::IsotropicFriction(_) => "isotropic_friction",
            ForceTerm::AnisotropicFriction(_) => "anisotropic_friction",
            ForceTerm::Repulsion(_) => "repulsion",
            ForceTerm::Gravity(_) => "gravity",
            ForceTerm::Buoyancy(_) => "buoyancy",
            ForceTerm::Weight(_) => "weight",
        }
    }
}
