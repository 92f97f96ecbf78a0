//! Inter-particle repulsion: `k_r / d^{p_r}` along the separation, for every pair of active
//! particles (arm and food) closer than `T_r`.

use crate::bodies::Bodies;

/// Pairwise repulsion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repulsion {
    /// `k_r`.
    pub k: f64,
    /// `p_r`.
    pub power: f64,
    /// `T_r`; strictly closer pairs repel.
    pub threshold: f64,
}

impl Repulsion {
    /// The force magnitude at distance `r` (zero at and beyond the threshold, and at `r = 0`
    /// where there is no direction).
    #[inline]
    pub fn magnitude(&self, r: f64) -> f64 {
        if r < self.threshold && r > 0.0 {
            self.k / r.powf(self.power)
        } else {
            0.0
        }
    }

    /// Adds the repulsion of every pair; each pair's two forces are equal and opposite.
    pub fn apply(&self, b: &mut Bodies) {
        let n = b.len();
        let t2 = self.threshold * self.threshold;
        for i in 0..n {
            if !b.active[i] {
                continue;
            }
            let pi = b.pos[i];
            for j in (i + 1)..n {
                if !b.active[j] {
                    continue;
                }
                let d = pi - b.pos[j];
                let r2 = d.norm_squared();
                // Cheap reject on the square; the strict test is done on r itself below.
                if r2 > t2 * (1.0 + 1e-12) {
                    continue;
                }
                let r = r2.sqrt();
                let m = self.magnitude(r);
                if m != 0.0 {
                    let f = d * (m / r);
                    b.force[i] += f;
                    b.force[j] -= f;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;

    const REP: Repulsion = Repulsion {
        k: 0.04,
        power: 2.3,
        threshold: 0.7,
    };

    #[test]
    fn two_particles_push_apart_with_k_over_d_to_the_p() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[0] = Vec2::new(0.0, 0.0);
        b.pos[1] = Vec2::new(0.3, 0.4); // d = 0.5
        REP.apply(&mut b);
        let m = 0.04 / 0.5f64.powf(2.3);
        assert!((b.force[1] - Vec2::new(0.6, 0.8) * m).norm() < 1e-15);
        assert_eq!(b.force[0], -b.force[1]);
    }

    #[test]
    fn nothing_at_or_beyond_the_threshold() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(0.7, 0.0);
        REP.apply(&mut b);
        assert_eq!(b.force[1], Vec2::zeros());
        b.pos[1] = Vec2::new(0.699_999_999, 0.0);
        REP.apply(&mut b);
        assert!(b.force[1].x > 0.09, "just inside: the force jumps to k/T^p");
    }

    #[test]
    fn eaten_food_takes_no_part() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(0.2, 0.0);
        b.active[1] = false;
        REP.apply(&mut b);
        assert_eq!(b.force[0], Vec2::zeros());
    }
}
