//! Buoyancy: `f_b = m a_g ĵ` strictly below the surface, zero at and above it.

use super::{Stage, Term};
use crate::bodies::Bodies;

/// Buoyancy that cancels gravity in water.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Buoyancy {
    /// The gravitational acceleration (both variants use it; 2006's `buoyancy` is unused).
    pub g: f64,
    /// Surface level `y_surf`.
    pub surface: f64,
}

impl Buoyancy {
    /// Adds the lift of every active particle under water.
    pub fn apply(&self, b: &mut Bodies) {
        for i in 0..b.len() {
            if b.active[i] && self.surface > b.pos[i].y {
                b.force[i].y += self.g * b.mass[i];
            }
        }
    }
}

impl Term for Buoyancy {
    const NAME: &'static str = "buoyancy";
    const STAGE: Stage = Stage::Weight;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forces::gravity::Gravity;
    use crate::math::Vec2;

    #[test]
    fn a_particle_crossing_the_surface_feels_its_weight_only_at_or_above_it() {
        let mut b = Bodies::new(vec![2.0, 2.0, 2.0]);
        b.pos[0] = Vec2::new(0.0, 4.999);
        b.pos[1] = Vec2::new(0.0, 5.0);
        b.pos[2] = Vec2::new(0.0, 5.001);
        Gravity { g: 0.01 }.apply(&mut b);
        Buoyancy {
            g: 0.01,
            surface: 5.0,
        }
        .apply(&mut b);
        assert_eq!(b.force[0].y, 0.0, "submerged: gravity cancelled exactly");
        assert_eq!(b.force[1].y, -0.02, "at the surface: not submerged");
        assert_eq!(b.force[2].y, -0.02);
    }
}
