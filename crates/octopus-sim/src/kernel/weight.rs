//! Gravity and buoyancy over the particle arrays (see [`crate::forces::gravity`] and
//! [`crate::forces::buoyancy`]).

use super::lanes::Lane;
use super::Particles;
use crate::forces::{Buoyancy, NetWeight};

/// Gravity and buoyancy compiled for the particle arrays.
#[derive(Debug, Clone)]
pub(crate) struct Weight {
    /// `−g m` per particle.
    down: Vec<f64>,
    /// `g m` per particle.
    up: Vec<f64>,
    surface: f64,
    /// Both terms in turn on submerged particles (the legacy arithmetic), or the net weight of
    /// particles at or above the surface only.
    separate: bool,
}

impl Weight {
    /// The net weight: nothing below the surface. `mass` is indexed like the arrays.
    pub fn net(t: &NetWeight, mass: &[f64]) -> Self {
        Weight {
            down: mass.iter().map(|m| (-t.g) * m).collect(),
            up: Vec::new(),
            surface: t.surface,
            separate: false,
        }
    }

    /// Gravity, then buoyancy under the surface, as two terms.
    pub fn separate(t: &Buoyancy, mass: &[f64]) -> Self {
        Weight {
            down: mass.iter().map(|m| (-t.g) * m).collect(),
            up: mass.iter().map(|m| t.g * m).collect(),
            surface: t.surface,
            separate: true,
        }
    }

    /// Adds the weight (and lift) of every active particle.
    #[inline(always)]
    pub fn apply<L: Lane>(&self, p: &mut Particles, active: &[bool]) {
        let sf = L::splat(self.surface);
        let l = p.stride;
        // Arm nodes are always active; padding lanes take part harmlessly.
        for side in [0, l] {
            let mut j = side;
            while j <= side + p.c {
                let (fy, y, down) = (L::load(&p.fy, j), L::load(&p.py, j), L::load(&self.down, j));
                let wet = sf.gt(y);
                let f = if self.separate {
                    let g = fy + down;
                    (g + L::load(&self.up, j)).select(wet, g)
                } else {
                    fy.select(wet, fy + down)
                };
                f.store(&mut p.fy, j);
                j += 4;
            }
        }
        for i in p.food_range() {
            if active[i] {
                let (g, wet) = (p.fy[i] + self.down[i], self.surface > p.py[i]);
                p.fy[i] = if self.separate {
                    if wet {
                        g + self.up[i]
                    } else {
                        g
                    }
                } else if wet {
                    p.fy[i]
                } else {
                    g
                };
            }
        }
    }
}
