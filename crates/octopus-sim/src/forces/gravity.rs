//! Gravity: `f_g = −m a_g ĵ` on every particle.

use super::{Stage, Term};
use crate::bodies::Bodies;

/// Gravity with acceleration `g`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity {
    /// Gravitational acceleration `a_g`.
    pub g: f64,
}

impl Gravity {
    /// Adds the weight of every active particle.
    pub fn apply(&self, b: &mut Bodies) {
        for i in 0..b.len() {
            if b.active[i] {
                b.force[i].y += (-self.g) * b.mass[i];
            }
        }
    }
}

impl Term for Gravity {
    const NAME: &'static str = "gravity";
    const STAGE: Stage = Stage::Weight;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_is_minus_m_g() {
        let mut b = Bodies::new(vec![2.0, 0.5]);
        Gravity { g: 0.01 }.apply(&mut b);
        assert_eq!(b.force[0].y, -0.02);
        assert_eq!(b.force[1].y, -0.005);
        assert_eq!(b.force[0].x, 0.0);
    }
}
