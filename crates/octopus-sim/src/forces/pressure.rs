//! Pressure: keeps each compartment's area near its desired area.
//!
//! Described: `f = k_p (A − A_des) n̂` at each corner, with `n̂` the normalised sum of the two
//! adjacent edges' normals weighted by their lengths, which is `R⁻(next − prev)` normalised.
//! Legacy: magnitude `sgn(A) sgn(P) sqrt(|P|)` with `P = k_p (|A| − |A_des|)`, along the two
//! unnormalised rotated edges.

use super::{ForceTerm, Stage, Term, TermInputs};
use crate::bodies::Bodies;
use crate::laws::PressureLaw;
use crate::math::{quad_area, rot_cw, sgn};

/// A compartment: corners `[d, dt, tv, v]` (dorsal base, dorsal tip, ventral tip, ventral base)
/// in cyclic order, and its desired area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compartment {
    /// Corner particles.
    pub corners: [usize; 4],
    /// Desired (signed) area: the area of the scene's geometry.
    pub desired_area: f64,
}

/// Pressure in every compartment.
#[derive(Debug, Clone, PartialEq)]
pub struct Pressure {
    /// Law.
    pub law: PressureLaw,
    /// `k_p`.
    pub k: f64,
    /// Compartments from base to tip.
    pub compartments: Vec<Compartment>,
}

impl Compartment {
    /// Current signed area (positive for clockwise corners).
    #[inline]
    pub fn area(&self, b: &Bodies) -> f64 {
        let [d, dt, tv, v] = self.corners.map(|i| b.pos[i]);
        quad_area(d, dt, tv, v)
    }
}

impl Pressure {
    /// Adds the pressure forces of every compartment.
    pub fn apply(&self, b: &mut Bodies) {
        for c in &self.compartments {
            let area = c.area(b);
            let p = c.corners.map(|i| b.pos[i]);
            match self.law {
                PressureLaw::Linear => {
                    let mag = self.k * (area - c.desired_area);
                    for i in 0..4 {
                        let n = rot_cw(p[(i + 1) % 4] - p[(i + 3) % 4]);
                        let len = n.norm();
                        if len > 0.0 {
                            b.force[c.corners[i]] += n * (mag / len);
                        }
                    }
                }
                PressureLaw::SquareRoot => {
                    let raw = self.k * (area.abs() - c.desired_area.abs());
                    let mag = (sgn(area) * sgn(raw)) * raw.abs().sqrt();
                    for i in 0..4 {
                        let prev = p[(i + 3) % 4];
                        let next = p[(i + 1) % 4];
                        let e1 = rot_cw(p[i] - prev);
                        let e2 = rot_cw(next - p[i]);
                        b.force[c.corners[i]] += e1 * mag + e2 * mag;
                    }
                }
            }
        }
    }
}

/// Assembles pressure in every compartment, at the scene's geometry's areas (left out when
/// `k_p` is zero, unless every term is wanted).
pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>) {
    let (layout, pos) = (a.layout, |i: usize| a.positions[i]);
    let compartments: Vec<Compartment> = (1..=layout.compartments)
        .map(|j| {
            let corners = [
                layout.upper(j - 1),
                layout.upper(j),
                layout.lower(j),
                layout.lower(j - 1),
            ];
            let [d, dt, tv, v] = corners.map(pos);
            Compartment {
                corners,
                desired_area: quad_area(d, dt, tv, v),
            }
        })
        .collect();
    if a.full || a.constants.pressure != 0.0 {
        terms.push(ForceTerm::Pressure(Pressure {
            law: a.laws.pressure,
            k: a.constants.pressure,
            compartments,
        }));
    }
}

impl Term for Pressure {
    const NAME: &'static str = "pressure";
    const STAGE: Stage = Stage::Pressure;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;

    /// The unit square d=(0,1), dt=(1,1), tv=(1,0), v=(0,0), its desired area given.
    fn square(law: PressureLaw, desired: f64) -> (Pressure, Bodies) {
        let mut b = Bodies::new(vec![1.0; 4]);
        b.pos = vec![
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 0.0),
        ];
        let p = Pressure {
            law,
            k: 10.0,
            compartments: vec![Compartment {
                corners: [0, 1, 2, 3],
                desired_area: desired,
            }],
        };
        (p, b)
    }

    #[test]
    fn linear_pressure_of_an_overfull_square_pulls_corners_to_the_centre() {
        let (p, mut b) = square(PressureLaw::Linear, 0.5);
        p.apply(&mut b);
        // k (A - A_des) = 10 * 0.5 = 5 along the unit inward diagonal.
        let s = 5.0 / 2f64.sqrt();
        let expect = [
            Vec2::new(s, -s),
            Vec2::new(-s, -s),
            Vec2::new(-s, s),
            Vec2::new(s, s),
        ];
        for (f, e) in b.force.iter().zip(expect) {
            assert!((f - e).norm() < 1e-14, "{f:?} vs {e:?}");
        }
    }

    #[test]
    fn square_root_pressure_of_a_squeezed_square_pushes_outward() {
        let (p, mut b) = square(PressureLaw::SquareRoot, 1.5);
        p.apply(&mut b);
        // P = 10 (1 - 1.5) = -5, P' = -sqrt(5), direction R⁻(next - prev) = (-1,-1) at dt
        let m = 5f64.sqrt();
        assert!((b.force[1] - Vec2::new(m, m)).norm() < 1e-14);
        let total: Vec2 = b.force.iter().sum();
        assert!(total.norm() < 1e-14, "pressure exerts no net force");
    }

    #[test]
    fn at_the_desired_area_there_is_no_force() {
        for law in [PressureLaw::Linear, PressureLaw::SquareRoot] {
            let (p, mut b) = square(law, 1.0);
            p.apply(&mut b);
            assert!(b.force.iter().all(|f| *f == Vec2::zeros()));
        }
    }
}
