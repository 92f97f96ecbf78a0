//! Muscles: massless springs along compartment edges.
//!
//! At each end the force is `f = (a K_a + K_ps)(L/L_rest − k_length)` when `L/L_rest >
//! k_length` (else 0), plus `K_d · s` with `s` the rate at which the ends approach each other,
//! directed inward along the muscle (towards the other end). The described model uses the
//! constants as they are and no damping; the legacy model scales them per muscle (see
//! [`MuscleCoefficients::legacy`]) and damps.

use super::{ForceTerm, Stage, Term, TermInputs};
use crate::bodies::Bodies;
use crate::laws::MuscleLaw;

/// Per-muscle coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MuscleCoefficients {
    /// Active (contraction) coefficient `K_a`.
    pub active: f64,
    /// Passive coefficient `K_ps`.
    pub passive: f64,
    /// Damping coefficient `K_d` on the approach rate (zero in the described model).
    pub damping: f64,
}

impl MuscleCoefficients {
    /// The described model: the scene's constants, the same for every muscle, no damping.
    pub fn plain(k_active: f64, k_passive: f64) -> Self {
        MuscleCoefficients {
            active: k_active,
            passive: k_passive,
            damping: 0.0,
        }
    }

    /// The legacy scaling: longitudinal muscles by `0.5 w² / L0` (w the compartment's distal
    /// width at rest), transversal ones by `L0`.
    pub fn legacy(k: [f64; 3], longitudinal: bool, rest: f64, distal_width: f64) -> Self {
        let scale = |c: f64| {
            if longitudinal {
                ((0.5 * c) * distal_width) * distal_width / rest
            } else {
                c * rest
            }
        };
        MuscleCoefficients {
            active: scale(k[0]),
            passive: scale(k[1]),
            damping: scale(k[2]),
        }
    }
}

/// One muscle between particles `a` and `b`, driven by action component `action`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Muscle {
    /// First end.
    pub a: usize,
    /// Second end.
    pub b: usize,
    /// Rest length `L_rest` (from the scene's geometry).
    pub rest: f64,
    /// Index of its activation in the action vector.
    pub action: usize,
    /// Coefficients.
    pub k: MuscleCoefficients,
}

/// Every muscle of the arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Muscles {
    /// Minimum normalised length `k_length`.
    pub min_length: f64,
    /// The muscles, compartment by compartment: dorsal, transversal, ventral.
    pub muscles: Vec<Muscle>,
}

impl Muscle {
    /// Signed force magnitude (positive pulls the ends together) at length `len`, approach
    /// rate `approach` (= −dL/dt) and activation `act`.
    #[inline]
    pub fn tension(&self, len: f64, approach: f64, act: f64, min_length: f64) -> f64 {
        let stretch = len / self.rest;
        let spring = if stretch > min_length {
            (self.k.active * act + self.k.passive) * (stretch - min_length)
        } else {
            0.0
        };
        spring + approach * self.k.damping
    }
}

impl Muscles {
    /// Adds every muscle's pair of forces.
    pub fn apply(&self, b: &mut Bodies, activation: &[f64]) {
        for m in &self.muscles {
            let d = b.pos[m.b] - b.pos[m.a];
            let len = d.norm();
            if len == 0.0 {
                continue;
            }
            let dir = d / len;
            let approach = (b.vel[m.a] - b.vel[m.b]).dot(&dir);
            let f = m.tension(len, approach, activation[m.action], self.min_length);
            b.force[m.a] += dir * f;
            b.force[m.b] -= dir * f;
        }
    }
}

/// Assembles the three muscles of every compartment (dorsal, transversal, ventral) at their
/// rest lengths in the scene's geometry (left out when every coefficient is zero, unless every
/// term is wanted).
pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>) {
    let (layout, k, law, full) = (a.layout, a.constants, a.laws.muscle, a.full);
    let pos = |i: usize| a.positions[i];
    let c = layout.compartments;
    let mut muscles = Vec::with_capacity(3 * c);
    for j in 1..=c {
        let width = (pos(layout.upper(j)) - pos(layout.lower(j))).norm();
        let ends = [
            (layout.upper(j - 1), layout.upper(j), true),
            (layout.upper(j), layout.lower(j), false),
            (layout.lower(j), layout.lower(j - 1), true),
        ];
        for (m, (a, b, longitudinal)) in ends.into_iter().enumerate() {
            let rest = (pos(b) - pos(a)).norm();
            let coeff = match law {
                MuscleLaw::Plain => MuscleCoefficients::plain(k.muscle_active, k.muscle_passive),
                MuscleLaw::ScaledDamped => MuscleCoefficients::legacy(
                    [k.muscle_active, k.muscle_passive, k.muscle_damping],
                    longitudinal,
                    rest,
                    width,
                ),
            };
            muscles.push(Muscle {
                a,
                b,
                rest,
                action: 3 * (j - 1) + m,
                k: coeff,
            });
        }
    }
    let limp = muscles
        .iter()
        .all(|m| m.k.active == 0.0 && m.k.passive == 0.0 && m.k.damping == 0.0);
    if full || !limp {
        terms.push(ForceTerm::Muscles(Muscles {
            min_length: k.muscle_min_length,
            muscles,
        }));
    }
}

impl Term for Muscles {
    const NAME: &'static str = "muscles";
    const STAGE: Stage = Stage::Muscles;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, activation: &[f64]) {
        self.apply(b, activation);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;

    fn one(k: MuscleCoefficients) -> Muscles {
        Muscles {
            min_length: 0.4,
            muscles: vec![Muscle {
                a: 0,
                b: 1,
                rest: 1.0,
                action: 0,
                k,
            }],
        }
    }

    #[test]
    fn a_stretched_active_muscle_pulls_both_ends_inward() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(2.0, 0.0); // L/L_rest = 2
        one(MuscleCoefficients::plain(0.1, 0.05)).apply(&mut b, &[1.0]);
        // (1*0.1 + 0.05) * (2 - 0.4) = 0.24
        assert!((b.force[0] - Vec2::new(0.24, 0.0)).norm() < 1e-15);
        assert!((b.force[1] - Vec2::new(-0.24, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn below_the_minimum_length_only_damping_acts() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(0.0, 0.4); // exactly at the cut-off: no spring force
        one(MuscleCoefficients::plain(0.1, 0.05)).apply(&mut b, &[1.0]);
        assert_eq!(b.force[0], Vec2::zeros());
        let k = MuscleCoefficients {
            active: 0.0,
            passive: 0.0,
            damping: -0.3,
        };
        b.vel[1] = Vec2::new(0.0, 1.0); // lengthening at rate 1: approach = -1
        one(k).apply(&mut b, &[0.0]);
        assert!((b.force[0] - Vec2::new(0.0, 0.3)).norm() < 1e-15);
    }

    #[test]
    fn legacy_scaling_matches_the_2006_numbers() {
        let k = [0.1, 0.05, -0.3];
        let lon = MuscleCoefficients::legacy(k, true, 1.0, 1.0);
        let tra = MuscleCoefficients::legacy(k, false, 1.0, 1.0);
        assert_eq!((lon.active, lon.passive, lon.damping), (0.05, 0.025, -0.15));
        assert_eq!((tra.active, tra.passive, tra.damping), (0.1, 0.05, -0.3));
    }
}
