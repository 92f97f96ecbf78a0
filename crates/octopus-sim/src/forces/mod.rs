//! The force terms, one law per file, and the list of terms a scene is built with.
//!
//! Each term's file holds its law, evaluated item by item (the reference the compiled kernels
//! are pinned to), and its `assemble`: the term as a scene needs it, or nothing when the
//! scene's constants make it vanish. [`TERMS`] lists the assemblers in application order, and
//! each term says which kernel [`Stage`] it is compiled into.
//!
//! # How to add a term
//! 1. `forces/<name>.rs`: the term's struct with `apply(&self, b: &mut Bodies)` and
//!    `pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>)`; declare the module
//!    here and add a variant to [`ForceTerm`] (its `apply`, `name` and `stage`).
//! 2. Register it: one entry in [`TERMS`], at its place in the application order (the order
//!    of the floating-point sums, so it is part of every pinned result).
//! 3. Its constants (`constants.rs`): a field of `Constants` with its unit and default, the
//!    default in `Default`, and its name in the list below them; its 2006 name, if the 2006
//!    program had it, in `XML_CONSTANT_NAMES` (`scene/xml.rs`); a sign rule, if any, in
//!    `scene/validate.rs`.
//! 4. Until the compiled kernels learn it (`kernel/mod.rs`, "How to add a term" there), a
//!    `ForceTerm::<Name>(_) => return None` arm in `ArmKernel::compile`: a scene with the term
//!    is then not compiled and runs on the reference terms ([`ForceTerm::apply`], item by
//!    item, the same results), and a batch steps its environments one after another.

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

use crate::bodies::{Bodies, Layout};
use crate::constants::Constants;
use crate::laws::{Laws, Variant};
use crate::math::Vec2;

/// What a term is assembled from.
pub(crate) struct TermInputs<'a> {
    /// The particles' layout.
    pub layout: Layout,
    /// Every particle's initial position (the scene's geometry: rest lengths and areas).
    pub positions: &'a [Vec2],
    /// The laws the terms follow.
    pub laws: Laws,
    /// The scene's constants.
    pub constants: &'a Constants,
    /// The model variant.
    pub variant: Variant,
    /// Every term, whatever its constants (the unpruned reference).
    pub full: bool,
}

/// Assembles one term (or nothing) for a scene.
pub(crate) type Assembler = fn(&TermInputs, &mut Vec<ForceTerm>);

/// The registered terms' assemblers, in application order.
pub(crate) const TERMS: [Assembler; 5] = [
    pressure::assemble,
    muscle::assemble,
    friction::assemble,
    repulsion::assemble,
    weight::assemble,
];

/// The stage of the compiled kernels a term is evaluated in. The kernels run the stages in
/// this order, each at most once, which must be the terms' application order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// Compartment pressure, on the ladder of node pairs.
    Pressure,
    /// The three muscles of each compartment, on the ladder.
    Muscles,
    /// Fluid friction (either law), on the ladder and the food.
    Friction,
    /// Repulsion, by the kernels' own sort-and-sweep.
    Repulsion,
    /// Gravity and buoyancy (net or as a pair).
    Weight,
}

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

    /// The kernel stage the term is compiled into.
    pub fn stage(&self) -> Stage {
        match self {
            ForceTerm::Pressure(_) => Stage::Pressure,
            ForceTerm::Muscles(_) => Stage::Muscles,
            ForceTerm::IsotropicFriction(_) | ForceTerm::AnisotropicFriction(_) => Stage::Friction,
            ForceTerm::Repulsion(_) => Stage::Repulsion,
            ForceTerm::Gravity(_) | ForceTerm::Buoyancy(_) | ForceTerm::Weight(_) => Stage::Weight,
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
