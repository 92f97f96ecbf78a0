//! Inter-particle repulsion: `k_r / d^{p_r}` along the separation, for every pair of active
//! particles (arm and food) closer than `T_r`.

use super::{ForceTerm, Stage, Term, TermInputs};
use crate::bodies::Bodies;

/// Pairwise repulsion with a sort-and-sweep broad phase.
///
/// Particles are kept sorted along the axis of larger spread; a particle is paired only with
/// those that follow it within `T_r` along that axis, so an arm examines a few candidate pairs
/// per node instead of all pairs. The order persists between evaluations, so re-sorting is an
/// insertion sort over an almost sorted list (linear in practice).
#[derive(Debug, Clone, PartialEq)]
pub struct Repulsion {
    /// `k_r`.
    pub k: f64,
    /// `p_r`.
    pub power: f64,
    /// `T_r`; strictly closer pairs repel.
    pub threshold: f64,
    order: Vec<usize>,
    broad_phase: bool,
}

impl Repulsion {
    /// Repulsion with constants `k_r`, `p_r` and `T_r`.
    pub fn new(k: f64, power: f64, threshold: f64) -> Self {
        Repulsion {
            k,
            power,
            threshold,
            order: Vec::new(),
            broad_phase: true,
        }
    }

    /// The same repulsion examining every pair on each evaluation (the reference the broad
    /// phase is tested against).
    pub fn all_pairs(k: f64, power: f64, threshold: f64) -> Self {
        Repulsion {
            broad_phase: false,
            ..Repulsion::new(k, power, threshold)
        }
    }

    /// True when pairs are found by the sort-and-sweep broad phase.
    pub fn broad_phase(&self) -> bool {
        self.broad_phase
    }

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

    #[inline]
    fn pair(&self, b: &mut Bodies, i: usize, j: usize, t2: f64) {
        let d = b.pos[i] - b.pos[j];
        let r2 = d.norm_squared();
        // Cheap reject on the square; the strict test is done on r itself.
        if r2 > t2 * (1.0 + 1e-12) {
            return;
        }
        let r = r2.sqrt();
        let m = self.magnitude(r);
        if m != 0.0 {
            let f = d * (m / r);
            b.force[i] += f;
            b.force[j] -= f;
        }
    }

    /// Adds the repulsion of every pair closer than the threshold; each pair's two forces are
    /// equal and opposite.
    pub fn apply(&mut self, b: &mut Bodies) {
        if !self.broad_phase {
            return self.apply_all_pairs(b);
        }
        let n = b.len();
        if self.order.len() != n {
            self.order = (0..n).collect();
        }
        let (mut lo, mut hi) = (b.pos[0], b.pos[0]);
        for p in &b.pos {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let axis = if hi.x - lo.x >= hi.y - lo.y { 0 } else { 1 };
        let key = |i: usize| b.pos[i][axis];
        let order = &mut self.order;
        for s in 1..n {
            let cur = order[s];
            let k = key(cur);
            let mut t = s;
            while t > 0 && key(order[t - 1]) > k {
                order[t] = order[t - 1];
                t -= 1;
            }
            order[t] = cur;
        }
        let t2 = self.threshold * self.threshold;
        let reach = self.threshold * (1.0 + 1e-12);
        for s in 0..n {
            let i = self.order[s];
            if !b.active[i] {
                continue;
            }
            let ki = b.pos[i][axis];
            for &j in &self.order[s + 1..] {
                if b.pos[j][axis] - ki > reach {
                    break;
                }
                if b.active[j] {
                    self.pair(b, i, j, t2);
                }
            }
        }
    }

    /// The same forces by examining every pair (the reference the broad phase is tested
    /// against).
    pub fn apply_all_pairs(&self, b: &mut Bodies) {
        let n = b.len();
        let t2 = self.threshold * self.threshold;
        for i in 0..n {
            if !b.active[i] {
                continue;
            }
            for j in (i + 1)..n {
                if b.active[j] {
                    self.pair(b, i, j, t2);
                }
            }
        }
    }
}

/// Assembles repulsion with its broad phase (left out when `k_r` is zero); every pair, with
/// no broad phase, when every term is wanted.
pub(crate) fn assemble(a: &TermInputs, terms: &mut Vec<ForceTerm>) {
    let k = a.constants;
    let (kr, pr, tr) = (
        k.repulsion_constant,
        k.repulsion_power,
        k.repulsion_threshold,
    );
    if a.full {
        terms.push(ForceTerm::Repulsion(Repulsion::all_pairs(kr, pr, tr)));
    } else if kr != 0.0 {
        terms.push(ForceTerm::Repulsion(Repulsion::new(kr, pr, tr)));
    }
}

impl Term for Repulsion {
    const NAME: &'static str = "repulsion";
    const STAGE: Stage = Stage::Repulsion;

    #[inline]
    fn add_forces(&mut self, b: &mut Bodies, _activation: &[f64]) {
        self.apply(b);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;

    fn rep() -> Repulsion {
        Repulsion::new(0.04, 2.3, 0.7)
    }

    #[test]
    fn two_particles_push_apart_with_k_over_d_to_the_p() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[0] = Vec2::new(0.0, 0.0);
        b.pos[1] = Vec2::new(0.3, 0.4); // d = 0.5
        rep().apply(&mut b);
        let m = 0.04 / 0.5f64.powf(2.3);
        assert!((b.force[1] - Vec2::new(0.6, 0.8) * m).norm() < 1e-15);
        assert_eq!(b.force[0], -b.force[1]);
    }

    #[test]
    fn nothing_at_or_beyond_the_threshold() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(0.7, 0.0);
        rep().apply(&mut b);
        assert_eq!(b.force[1], Vec2::zeros());
        b.pos[1] = Vec2::new(0.699_999_999, 0.0);
        rep().apply(&mut b);
        assert!(b.force[1].x > 0.09, "just inside: the force jumps to k/T^p");
    }

    #[test]
    fn the_sweep_finds_the_same_pairs_as_the_full_search() {
        let mut b = Bodies::new(vec![1.0; 60]);
        for i in 0..60 {
            let t = i as f64 * 0.37;
            b.pos[i] = Vec2::new((t * 1.3).sin() * 2.0, (t * 0.7).cos() * 1.5);
        }
        let mut full = b.clone();
        let mut r = rep();
        r.apply(&mut b);
        r.apply_all_pairs(&mut full);
        for (a, f) in b.force.iter().zip(&full.force) {
            assert!((a - f).norm() < 1e-12);
        }
        assert!(b.force.iter().any(|f| f.norm() > 0.0));
    }

    #[test]
    fn eaten_food_takes_no_part() {
        let mut b = Bodies::new(vec![1.0, 1.0]);
        b.pos[1] = Vec2::new(0.2, 0.0);
        b.active[1] = false;
        rep().apply(&mut b);
        assert_eq!(b.force[0], Vec2::zeros());
    }
}
