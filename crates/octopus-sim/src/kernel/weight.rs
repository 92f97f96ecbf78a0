//! Gravity and buoyancy over the particle arrays (see [`crate::forces::gravity`] and
//! [`crate::forces::buoyancy`]).

use super::lanes::{quads, quads_mut, Lane};
use super::Particles;
use crate::forces::{Buoyancy, NetWeight};

/// Gravity and buoyancy compiled for the particle arrays.
#[derive(Debug, Clone)]
pub(crate) struct Weight {
    /// `−g m` per particle.
    pub down: Vec<f64>,
    /// `g m` per particle.
    pub up: Vec<f64>,
    pub surface: f64,
    /// Both terms in turn on submerged particles (the legacy arithmetic), or the net weight of
    /// particles at or above the surface only.
    pub separate: bool,
}

impl Weight {
    /// The net weight: nothing below the surface. `mass` is indexed like the arrays.
    pub fn net(t: &NetWeight, mass: &[f64]) -> Self {
        Weight {
            down: mass.iter().map(|m| (-t.g) * m).collect(),
            // Unused; the same length as `down` so that both are viewed alike.
            up: vec![0.0; mass.len()],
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
        let n = (p.c + 1).div_ceil(4);
        for side in [0, l] {
            let fy = quads_mut(&mut p.fy[side..], n);
            let (y, down) = (quads(&p.py[side..], n), quads(&self.down[side..], n));
            let up = quads(&self.up[side..], n);
            for q in 0..n {
                let (f, down) = (L::get(&fy[q]), L::get(&down[q]));
                let wet = sf.gt(L::get(&y[q]));
                let f = if self.separate {
                    let g = f + down;
                    (g + L::get(&up[q])).select(wet, g)
                } else {
                    f.select(wet, f + down)
                };
                f.put(&mut fy[q]);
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
