//! The structure of the arm's Jacobian, for the implicit integrators: every force but
//! repulsion acts within one compartment (pressure, the three muscles, the legacy friction
//! along the proximal edge) or on one particle (friction, gravity, buoyancy), and the base
//! pair enters through `(θ, ω)`.
//!
//! Repulsion between particles of the same or neighbouring compartments is inside that
//! structure; between particles far apart along the arm (a folded arm) it is left out, and a
//! Rosenbrock-W method then integrates it explicitly (see `integrators/ros2.rs`).
//! `tests/ros2.rs` checks the structure against finite differences of the model.

use crate::bodies::Layout;
use crate::integrators::{BandShape, Sparsity};

impl Layout {
    /// The arm's Jacobian structure, in band order: `θ, ω`, then compartment by compartment
    /// its upper and lower tip nodes, then the food.
    pub fn jacobian_sparsity(&self) -> Sparsity {
        let c = self.compartments;
        let slot = |s: usize| -> [usize; 4] { std::array::from_fn(|k| 2 + 4 * s + k) };
        // A particle's entries and the rows of its rates of velocity (the base pair's: θ, ω
        // and ω').
        let entries = |p: usize| -> Vec<usize> {
            match self.slot_of(p) {
                None => vec![0, 1],
                Some(s) => slot(s).to_vec(),
            }
        };
        let rates = |p: usize| -> Vec<usize> {
            match self.slot_of(p) {
                None => vec![1],
                Some(s) => vec![2 + 4 * s + 2, 2 + 4 * s + 3],
            }
        };
        let order = [0, 1]
            .into_iter()
            .chain((1..=c).flat_map(|j| slot(j - 1).into_iter().chain(slot(c + j - 1))))
            .chain((0..self.food).flat_map(|k| slot(2 * c + k)));
        let mut s = Sparsity::new(order);
        for j in 1..=c {
            let corners = [
                self.upper(j - 1),
                self.upper(j),
                self.lower(j),
                self.lower(j - 1),
            ];
            for a in corners {
                for b in corners {
                    s.couple_all(&rates(a), &entries(b));
                }
            }
        }
        for k in 0..self.food {
            let p = self.food(k);
            s.couple_all(&rates(p), &entries(p));
        }
        s
    }

    /// The shape of the banded ROS2 for this layout, from the structure of
    /// [`jacobian_sparsity`](Layout::jacobian_sparsity) without building it (for cost
    /// estimates). The solved entries are `ω` and the particles' velocities; a compartment's
    /// four velocities are coupled to its neighbours', which gives seven diagonals on either
    /// side and three compartments' worth of column groups.
    pub fn ros2_band_shape(&self) -> BandShape {
        let (c, f) = (self.compartments, self.food);
        let solved = 1 + 2 * (2 * c + f);
        let half = match c {
            0 => usize::from(f > 0),
            1 => 4,
            _ => 7,
        };
        // Rows per velocity entry: the columns of the particles it shares a compartment with
        // (the base pair's being the one column ω), four per food row.
        let arm = match c {
            0 => 0,
            1 => 5 + 4 * 5,
            _ => 5 + 4 * 9 + 4 * 12 * (c - 2) + 4 * 8,
        };
        BandShape {
            dim: self.state_len(),
            solved,
            lower: half,
            upper: half,
            groups: (4 * c + 1).min(12).max(if f > 0 { 2 } else { 1 }),
            entries: arm + 4 * f,
        }
    }

    /// The slot of particle `p` in the state, or `None` for the base pair.
    fn slot_of(&self, p: usize) -> Option<usize> {
        let c = self.compartments;
        if p == self.upper(0) || p == self.lower(0) {
            None
        } else if p <= c {
            Some(p - 1)
        } else if p < self.food(0) {
            Some(c + p - self.lower(1))
        } else {
            Some(2 * c + p - self.food(0))
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::dynamics::Dynamics;
    use crate::integrators::{OdeSystem, Ros2};
    use crate::scene::{ArmGenerator, Scene};

    /// The shape the cost model reads off the layout is the one ROS2 works out from the
    /// declared structure, for short arms (where the ends meet) and long ones, with food.
    #[test]
    fn the_band_shape_is_the_plans() {
        let food = Scene::builtin("food").unwrap();
        for c in [1, 2, 3, 4, 5, 7, 40] {
            let arm = ArmGenerator::with_compartments(c).scene();
            let mut fed = food.clone();
            fed.arm = arm.arm.clone();
            for scene in [arm, fed] {
                let d = Dynamics::new(&scene);
                let shape = Ros2::for_system(&d).band_shape();
                assert_eq!(shape, Some(d.layout.ros2_band_shape()), "{c} compartments");
                assert!(d.jacobian_sparsity().unwrap().is_valid(d.dim()));
            }
        }
    }
}
