//! Quadratic fluid friction.
//!
//! Described: `f = −k_f |v| v` on every particle. Legacy: arm nodes other than the base pair
//! split their velocity along the edge to their proximal neighbour on the same side (`k_t`) and
//! across it (`k_n`), each part with the quadratic law; the base pair has none; food is isotropic
//! with `k_n`.

use super::{ForceTerm, Stage, Term, TermInputs};
use crate::bodies::Bodies;
use crate::laws::FrictionLaw;

/// Isotropic quadratic friction.
#[derive(Debug, Clone, PartialEq)]
pub struct IsotropicFriction {
    /// Coefficient.
    pub k: f64,
    /// Particles it acts on.
    pub particles: Vec<usize>,
}

impl IsotropicFriction {
    /// Adds `−k |v| v` to each listed active particle.
    pub fn apply(&self, b: &mut Bodies) {
        for &i in &self.particles {
            if b.active[i] {
                let v = b.vel[i];
                b.force[i] += v * (-self.k * v.norm());
            }
        }
    }
}

/// The legacy anisotropic friction of the arm plus isotropic friction of food.
#[derive(Debug, Clone, PartialEq)]
pub struct AnisotropicFriction {
    /// Coefficient along the proximal edge.
    pub k_t: f64,
    /// Coefficient across the proximal edge (and for food).
    pub k_n: f64,
    /// `(node, proximal neighbour on the same side)` for every non-base arm node.
    pub arm: Vec<(usize, usize)>,
    /// Food particles.
    pub food: Vec<usize>,
}

impl AnisotropicFriction {
    /// Adds the friction of every arm node and active food piece.
    pub fn apply(&self, b: &mut Bodies) {
        for &(i, prox) in &self.arm {
            let axis = b.pos[i] - b.pos[prox];
            let len = axis.norm();
            let v = b.vel[i];
            let f = if len > 0.0 {
                let a = axis / len;
                let s = v.dot(&a);
                let vt = a * s;
                let vn = v - vt;
                a * (-self.k_t * s.abs() * s) + vn * (-self.k_n * vn.norm())
            } else {
                // NOTE: a zero-length edge has no axis; the 2006 code then treats the whole
                // velocity as normal.
                v * (-self.k_n * v.norm())
            };
            b.force[i] += f;
        }
        for &i in &self.food {
            if b.active[i] {
                let v = b.vel[i];
                b.force[i] += v * (-self.k_n * v.norm());
            }
        }
    }
}

/// Kinetic-energy power of friction, `Σ f·v` (never positive), for tests.
/// Assembles the friction of the scene's law: isotropic on every particle, or the legacy
/// anisotropic friction on the arm with isotropic friction on the food (left out when its
/// coefficients are zero, unless every term is wanted).
pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>) {
    let (layout, k, full) = (a.layout, a.constants, a.full);
    let c = layout.compartments;
    match a.laws.friction {
        FrictionLaw::Isotropic if full || k.fluid_friction != 0.0 => {
            terms.push(ForceTerm::IsotropicFriction(IsotropicFriction {
                k: k.fluid_friction,
                particles: (0..layout.particles()).collect(),
            }))
        }
        FrictionLaw::Anisotropic
            if full || k.friction_tangential != 0.0 || k.friction_perpendicular != 0.0 =>
        {
            let arm = (1..=c)
                .flat_map(|j| {
                    [
                        (layout.upper(j), layout.upper(j - 1)),
                        (layout.lower(j), layout.lower(j - 1)),
                    ]
                })
                .collect();
            terms.push(ForceTerm::AnisotropicFriction(AnisotropicFriction {
                k_t: k.friction_tangential,
                k_n: k.friction_perpendicular,
                arm,
                food: (0..layout.food).map(|f| layout.food(f)).collect(),
            }))
        }
        _ => {}
    }
}

impl Term for IsotropicFriction {
    const NAME: &'static str = "isotropic_friction";
    const STAGE: Stage = Stage::Friction;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

impl Term for AnisotropicFriction {
    const NAME: &'static str = "anisotropic_friction";
    const STAGE: Stage = Stage::Friction;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
pub(crate) fn power(b: &Bodies) -> f64 {
    b.force.iter().zip(&b.vel).map(|(f, v)| f.dot(v)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;

    #[test]
    fn isotropic_is_minus_k_speed_times_velocity() {
        let mut b = Bodies::new(vec![1.0]);
        b.vel[0] = Vec2::new(3.0, 4.0);
        IsotropicFriction {
            k: 0.5,
            particles: vec![0],
        }
        .apply(&mut b);
        // |v| = 5, f = -0.5 * 5 * (3, 4)
        assert_eq!(b.force[0], Vec2::new(-7.5, -10.0));
    }

    #[test]
    fn anisotropic_splits_along_and_across_the_proximal_edge() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[0] = Vec2::new(0.0, 0.0);
        b.pos[1] = Vec2::new(2.0, 0.0); // axis +x
        b.vel[1] = Vec2::new(2.0, -3.0);
        AnisotropicFriction {
            k_t: 0.2,
            k_n: 1.0,
            arm: vec![(1, 0)],
            food: vec![],
        }
        .apply(&mut b);
        // along: -0.2*|2|*2 = -0.8; across: -1*|−3|*(−3) = 9
        assert!((b.force[1] - Vec2::new(-0.8, 9.0)).norm() < 1e-15);
        assert_eq!(b.force[0], Vec2::zeros(), "the proximal node feels nothing");
    }

    #[test]
    fn friction_never_adds_energy() {
        let mut b = Bodies::new(vec![1.0; 3]);
        b.pos = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.3),
            Vec2::new(2.0, 1.0),
        ];
        b.vel = vec![
            Vec2::new(0.3, -1.0),
            Vec2::new(-2.0, 0.5),
            Vec2::new(0.1, 0.1),
        ];
        AnisotropicFriction {
            k_t: 0.2,
            k_n: 1.0,
            arm: vec![(1, 0), (2, 1)],
            food: vec![0],
        }
        .apply(&mut b);
        assert!(power(&b) < 0.0);
    }
}
