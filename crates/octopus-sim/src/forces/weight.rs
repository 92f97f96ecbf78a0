//! Net weight: gravity and buoyancy together, evaluated only where they do not cancel.
//!
//! Below the surface buoyancy cancels gravity exactly (both are `m a_g`), so the pair reduces
//! to `−m a_g ĵ` on particles at or above `y_surf` and nothing elsewhere. The described model is
//! assembled with this term; the legacy model keeps [`Gravity`](super::Gravity) and
//! [`Buoyancy`](super::Buoyancy) as two terms, because in floating point `(F − m a_g) + m a_g`
//! is not always `F`, and its square-root pressure amplifies that last-bit difference to
//! `1e-1` within 100 actions (measured), which would move the pinned legacy trajectories.

use super::{Buoyancy, ForceTerm, Gravity, Stage, Term, TermInputs};
use crate::bodies::Bodies;
use crate::laws::Variant;

/// Gravity plus buoyancy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetWeight {
    /// Gravitational acceleration `a_g`.
    pub g: f64,
    /// Surface level `y_surf`.
    pub surface: f64,
}

impl NetWeight {
    /// Adds the weight of every active particle at or above the surface.
    pub fn apply(&self, b: &mut Bodies) {
        for i in 0..b.len() {
            if b.active[i] && !(self.surface > b.pos[i].y) {
                b.force[i].y += (-self.g) * b.mass[i];
            }
        }
    }
}

/// Assembles gravity and buoyancy: as this net weight, or as two terms for the legacy model
/// and when every term is wanted (nothing when `a_g` is zero).
pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>) {
    let (g, surface) = (a.constants.gravity, a.constants.surface_level);
    // NOTE: the legacy model keeps gravity and buoyancy apart so that its arithmetic, and so
    // its pinned trajectories, stay as they were (see the module doc).
    if a.full || (g != 0.0 && a.variant == Variant::Legacy) {
        terms.push(ForceTerm::Gravity(Gravity { g }));
        terms.push(ForceTerm::Buoyancy(Buoyancy { g, surface }));
    } else if g != 0.0 {
        terms.push(ForceTerm::Weight(NetWeight { g, surface }));
    }
}

impl Term for NetWeight {
    const NAME: &'static str = "weight";
    const STAGE: Stage = Stage::Weight;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::{Buoyancy, Gravity};
    use crate::math::Vec2;

    #[test]
    fn equals_gravity_plus_buoyancy_on_both_sides_of_the_surface() {
        let mut a = Bodies::new(vec![2.0, 0.5, 1.5]);
        a.pos[0] = Vec2::new(0.0, 4.999);
        a.pos[1] = Vec2::new(0.0, 5.0);
        a.pos[2] = Vec2::new(3.0, 7.0);
        let mut b = a.clone();
        NetWeight {
            g: 0.01,
            surface: 5.0,
        }
        .apply(&mut a);
        Gravity { g: 0.01 }.apply(&mut b);
        Buoyancy {
            g: 0.01,
            surface: 5.0,
        }
        .apply(&mut b);
        assert_eq!(a.force, b.force);
    }
}
