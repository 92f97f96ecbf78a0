//! The force terms, one law per file, and the list of terms a scene is built with.
//!
//! Each term's file holds its law, evaluated item by item (the reference the compiled kernels
//! are pinned to), and its `assemble`: the term as a scene needs it, or nothing when the
//! scene's constants make it vanish. [`TERMS`] lists the assemblers in application order, and
//! each term says which kernel [`Stage`] it is compiled into.
//!
//! # How to add a term
//! 1. `forces/<name>.rs`: the term's struct with its law, `impl Term` (its name, its kernel
//!    [`Stage`] and `add_forces`) and `pub(crate) fn assemble(a: &TermInputs, terms: &mut
//!    Vec<ForceTerm>)`.
//! 2. Register it here: `mod <name>;`, a line in [`force_terms!`] (its [`ForceTerm`] variant)
//!    and its assembler in [`TERMS`], at its place in the application order (the order of the
//!    floating-point sums, so it is part of every pinned result).
//! 3. Its constants: one line each in the `constants!` table (`constants.rs`: doc with unit,
//!    name, 2006 default); its 2006 name, if the 2006 program had it, in `XML_CONSTANT_NAMES`
//!    (`scene/xml.rs`); a sign rule, if any, in `scene/validate.rs`.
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

/// A force law as the dynamics applies it: its name, the kernel stage it is compiled into,
/// and how it adds its forces. Each term's file implements it; [`force_terms!`] registers the
/// type as a [`ForceTerm`] variant.
pub trait Term {
    /// A short name (for diagnostics and counters).
    const NAME: &'static str;
    /// The kernel stage the term is compiled into.
    const STAGE: Stage;
    /// Adds this term's forces to `b` (`activation`: the muscles' inputs, one per muscle).
    fn add_forces(&mut self, b: &mut Bodies, activation: &[f64]);
}

/// Declares [`ForceTerm`], one variant per term type, with its `apply`, `stage` and `name`
/// read from each type's [`Term`] impl.
macro_rules! force_terms {
    ($($(#[doc = $doc:expr])+ $variant:ident($ty:ty),)*) => {
        /// One force term, as assembled for a scene. A term that a scene does not need is
        /// simply not in its list.
        #[derive(Debug, Clone, PartialEq)]
        pub enum ForceTerm {
            $($(#[doc = $doc])+ $variant($ty),)*
        }

        impl ForceTerm {
            /// Adds this term's forces to `b`.
            #[inline]
            pub fn apply(&mut self, b: &mut Bodies, activation: &[f64]) {
                match self {
                    $(ForceTerm::$variant(t) => t.add_forces(b, activation),)*
                }
            }

            /// The kernel stage the term is compiled into.
            pub fn stage(&self) -> Stage {
                match self {
                    $(ForceTerm::$variant(_) => <$ty as Term>::STAGE,)*
                }
            }

            /// A short name (for diagnostics and counters).
            pub fn name(&self) -> &'static str {
                match self {
                    $(ForceTerm::$variant(_) => <$ty as Term>::NAME,)*
                }
            }
        }
    };
}

force_terms! {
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
