//! The particles of a scene as flat arrays, and how they map onto the ODE state vector.

use crate::math::Vec2;

/// Where each particle lives, in two numberings.
///
/// Particles (nodes) are numbered `[U_0 … U_C, L_0 … L_C, food_0 … food_{F−1}]`, the 2006
/// program's global list. The state vector is `[θ, ω, (x, y, vx, vy) of U_1…U_C, of L_1…L_C,
/// of each food]`, which is also the observation: the base pair is represented by `(θ, ω)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Compartments `C`.
    pub compartments: usize,
    /// Food pieces `F`.
    pub food: usize,
}

impl Layout {
    /// Particle index of upper node `j` (0 = base).
    #[inline]
    pub fn upper(&self, j: usize) -> usize {
        j
    }

    /// Particle index of lower node `j` (0 = base).
    #[inline]
    pub fn lower(&self, j: usize) -> usize {
        self.compartments + 1 + j
    }

    /// Particle index of food `k`.
    #[inline]
    pub fn food(&self, k: usize) -> usize {
        2 * (self.compartments + 1) + k
    }

    /// Number of particles.
    pub fn particles(&self) -> usize {
        2 * (self.compartments + 1) + self.food
    }

    /// Length of the state (and observation) vector: `2 + 4(2C + F)`.
    pub fn state_len(&self) -> usize {
        2 + 4 * (2 * self.compartments + self.food)
    }

    /// For every 4-slot of the state after `(θ, ω)`, the particle it holds.
    pub fn slot_particles(&self) -> Vec<usize> {
        let c = self.compartments;
        (1..=c)
            .map(|j| self.upper(j))
            .chain((1..=c).map(|j| self.lower(j)))
            .chain((0..self.food).map(|k| self.food(k)))
            .collect()
    }

    /// Offset in the state vector of food `k`'s `(x, y, vx, vy)`.
    pub fn food_offset(&self, k: usize) -> usize {
        2 + 4 * (2 * self.compartments + k)
    }
}

/// Positions, velocities, accumulated forces and masses of every particle (scratch for one
/// derivative evaluation, reused without allocation).
#[derive(Debug, Clone)]
pub struct Bodies {
    /// Positions.
    pub pos: Vec<Vec2>,
    /// Velocities.
    pub vel: Vec<Vec2>,
    /// Net force accumulated by the force terms.
    pub force: Vec<Vec2>,
    /// Masses.
    pub mass: Vec<f64>,
    /// Reciprocal masses (multiplied in, as the 2006 program does).
    pub inv_mass: Vec<f64>,
    /// False for food that has been eaten: it takes part in no force and does not move.
    pub active: Vec<bool>,
}

impl Bodies {
    /// Particles with the given masses, all at the origin and at rest.
    pub fn new(mass: Vec<f64>) -> Self {
        let n = mass.len();
        Bodies {
            pos: vec![Vec2::zeros(); n],
            vel: vec![Vec2::zeros(); n],
            force: vec![Vec2::zeros(); n],
            inv_mass: mass.iter().map(|m| 1.0 / m).collect(),
            mass,
            active: vec![true; n],
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Adds `f` to the force on particle `i`.
    #[inline]
    pub fn add_force(&mut self, i: usize, f: Vec2) {
        self.force[i] += f;
    }
}
