//! The arm's internal forces in one pass over the ladder of node pairs, four compartments at
//! a time: pressure, muscles and friction of every arm node, summed in the reference's order
//! (the arithmetic is in [`super::compartment`]).
//!
//! Chunk `q` computes compartments `4q..4q+3` and then nodes `4q..4q+3`, whose
//! compartment-`j − 1` shares are this chunk's results moved up one lane with the previous
//! chunk's last lane in front.

use super::compartment::{compartment, node, Coeff, Corners, Side, Terms, Tip};
use super::lanes::{quads, quads_mut, Lane};
use super::Particles;
use crate::bodies::Layout;
use crate::forces::{AnisotropicFriction, Muscles, Pressure};

/// Per-chunk constants of four compartments: muscle coefficients per class (`[dorsal,
/// transversal, ventral]`), this evaluation's activations, and the desired areas.
#[derive(Debug, Clone, Copy)]
struct Coefficients {
    rest: [[f64; 4]; 3],
    /// `1 / rest`, used when every rest length is a power of two (see [`Terms::exact`]).
    inv_rest: [[f64; 4]; 3],
    active: [[f64; 4]; 3],
    passive: [[f64; 4]; 3],
    damping: [[f64; 4]; 3],
    act: [[f64; 4]; 3],
    desired: [f64; 4],
}

/// The arm's internal forces of one scene.
#[derive(Debug, Clone)]
pub(crate) struct Ladder {
    c: usize,
    /// Chunks of four nodes covering `0..=C`.
    chunks: usize,
    k: Vec<Coefficients>,
    terms: Terms,
}

impl Ladder {
    /// No term yet, for `c` compartments.
    pub fn new(c: usize) -> Self {
        let chunks = (c + 1).div_ceil(4);
        // Padding lanes: a unit rest length and no force.
        let k = Coefficients {
            rest: [[1.0; 4]; 3],
            inv_rest: [[1.0; 4]; 3],
            active: [[0.0; 4]; 3],
            passive: [[0.0; 4]; 3],
            damping: [[0.0; 4]; 3],
            act: [[0.0; 4]; 3],
            desired: [0.0; 4],
        };
        Ladder {
            c,
            chunks,
            k: vec![k; chunks],
            terms: Terms::default(),
        }
    }

    /// Adds `t`, if its compartments are the ladder's, base to tip.
    pub fn set_pressure(&mut self, layout: &Layout, t: &Pressure) -> Option<()> {
        let ladder = t.compartments.len() == self.c
            && t.compartments.iter().enumerate().all(|(i, cp)| {
                cp.corners
                    == [
                        layout.upper(i),
                        layout.upper(i + 1),
                        layout.lower(i + 1),
                        layout.lower(i),
                    ]
            });
        ladder.then_some(())?;
        for (i, cp) in t.compartments.iter().enumerate() {
            self.k[i / 4].desired[i % 4] = cp.desired_area;
        }
        self.terms.pressure = Some((t.law, t.k));
        Some(())
    }

    /// Adds `t`, if it is `[dorsal, transversal, ventral]` per compartment, base to tip,
    /// driven by action components `3i + m`.
    pub fn set_muscles(&mut self, layout: &Layout, t: &Muscles) -> Option<()> {
        if t.muscles.len() != 3 * self.c {
            return None;
        }
        for i in 0..self.c {
            let ends = [
                (layout.upper(i), layout.upper(i + 1)),
                (layout.upper(i + 1), layout.lower(i + 1)),
                (layout.lower(i + 1), layout.lower(i)),
            ];
            for (m, (a, b)) in ends.into_iter().enumerate() {
                let mu = &t.muscles[3 * i + m];
                if (mu.a, mu.b, mu.action) != (a, b, 3 * i + m) {
                    return None;
                }
                let (k, lane) = (&mut self.k[i / 4], i % 4);
                k.rest[m][lane] = mu.rest;
                k.inv_rest[m][lane] = 1.0 / mu.rest;
                k.active[m][lane] = mu.k.active;
                k.passive[m][lane] = mu.k.passive;
                k.damping[m][lane] = mu.k.damping;
            }
        }
        self.terms.muscles = Some(t.min_length);
        let power_of_two = |r: f64| r > 0.0 && r.is_normal() && r.to_bits() & ((1 << 52) - 1) == 0;
        self.terms.exact = t
            .muscles
            .iter()
            .all(|m| power_of_two(m.rest) && (1.0 / m.rest).is_normal());
        Some(())
    }

    /// Adds the arm part of `t`, if its nodes are the ladder's (each with its proximal
    /// neighbour on the same side).
    pub fn set_friction(&mut self, layout: &Layout, t: &AnisotropicFriction) -> Option<()> {
        let arm = (1..=self.c)
            .flat_map(|j| {
                [
                    (layout.upper(j), layout.upper(j - 1)),
                    (layout.lower(j), layout.lower(j - 1)),
                ]
            })
            .eq(t.arm.iter().copied());
        arm.then_some(())?;
        self.terms.friction = Some([t.k_t, t.k_n]);
        Some(())
    }

    /// Adds isotropic friction `−k |v| v` of every arm node.
    pub fn set_isotropic(&mut self, k: f64) {
        self.terms.isotropic = Some(-k);
    }

    /// Takes the muscle activations (`[dorsal, transversal, ventral]` per compartment) for the
    /// evaluations that follow.
    pub fn set_activation(&mut self, activation: &[f64]) {
        if self.terms.muscles.is_some() {
            for (i, a) in activation.chunks_exact(3).take(self.c).enumerate() {
                let act = &mut self.k[i / 4].act;
                for m in 0..3 {
                    act[m][i % 4] = a[m];
                }
            }
        }
    }

    /// Sets the force on every arm node (upper and lower sections of `p.fx`, `p.fy`).
    #[inline(always)]
    pub fn run<L: Lane>(&self, p: &mut Particles) {
        let (c, n, s) = (self.c, self.chunks, p.stride);
        // NOTE: every array is viewed as exactly `n` chunks of four, taken into locals, so
        // that indexing needs no bounds checks and no address is reloaded after a store.
        // Node i is at offset 0 of its section, node i + 1 at offset 1.
        fn view(a: &[f64], from: usize, n: usize) -> [&[[f64; 4]]; 2] {
            [quads(&a[from..], n), quads(&a[from + 1..], n)]
        }
        let ([uxa, uxb], [uya, uyb]) = (view(&p.px, 0, n), view(&p.py, 0, n));
        let ([lxa, lxb], [lya, lyb]) = (view(&p.px, s, n), view(&p.py, s, n));
        let ([uvxa, uvxb], [uvya, uvyb]) = (view(&p.vx, 0, n), view(&p.vy, 0, n));
        let ([lvxa, lvxb], [lvya, lvyb]) = (view(&p.vx, s, n), view(&p.vy, s, n));
        let (fux, flx) = p.fx.split_at_mut(s);
        let (fuy, fly) = p.fy.split_at_mut(s);
        let (fux, fuy, flx, fly) = (
            quads_mut(fux, n),
            quads_mut(fuy, n),
            quads_mut(flx, n),
            quads_mut(fly, n),
        );
        let coeffs = &self.k[..n];
        let t = self.terms;
        let g = L::get;
        // Compartment shares of the previous chunk (its last lane is compartment 4q − 1).
        let mut prev = Tip::<L>::zero();
        for q in 0..n {
            let valid = L::below(4 * q, c);
            let corners = Corners {
                uxa: g(&uxa[q]),
                uya: g(&uya[q]),
                uxb: g(&uxb[q]),
                uyb: g(&uyb[q]),
                lxa: g(&lxa[q]),
                lya: g(&lya[q]),
                lxb: g(&lxb[q]),
                lyb: g(&lyb[q]),
                uvxa: g(&uvxa[q]),
                uvya: g(&uvya[q]),
                uvxb: g(&uvxb[q]),
                uvyb: g(&uvyb[q]),
                lvxa: g(&lvxa[q]),
                lvya: g(&lvya[q]),
                lvxb: g(&lvxb[q]),
                lvyb: g(&lvyb[q]),
            };
            // This chunk's shares: `side` for each compartment's base-side nodes, `tip` for
            // its tip-side nodes (moved up a lane below). A chunk past the last compartment
            // (the last node's, when C is a multiple of four) has none.
            let (side, tip) = if 4 * q < c {
                compartment(&t, &coeffs[q].lanes(), &corners, valid)
            } else {
                (Side::zero(), Tip::zero())
            };
            // Nodes 4q..4q+3: their compartment-(j − 1) shares.
            let shifted = prev.shifted(&tip);
            prev = tip;
            let uv = [corners.uvxa, corners.uvya];
            let lv = [corners.lvxa, corners.lvya];
            let [up, lo] = node(&t, &shifted, &side, uv, lv);
            up[0].put(&mut fux[q]);
            up[1].put(&mut fuy[q]);
            lo[0].put(&mut flx[q]);
            lo[1].put(&mut fly[q]);
        }
    }

    /// The terms and their constants.
    pub fn terms(&self) -> Terms {
        self.terms
    }

    /// The coefficients of compartment `i`, one value each (activations zero).
    pub fn coefficients(&self, i: usize) -> Coeff<f64> {
        let (k, l) = (&self.k[i / 4], i % 4);
        let m = |a: &[[f64; 4]; 3]| [a[0][l], a[1][l], a[2][l]];
        Coeff {
            rest: m(&k.rest),
            inv_rest: m(&k.inv_rest),
            active: m(&k.active),
            passive: m(&k.passive),
            damping: m(&k.damping),
            act: [0.0; 3],
            desired: k.desired[l],
        }
    }
}

impl Coefficients {
    /// Four compartments' coefficients as lanes.
    #[inline(always)]
    fn lanes<L: Lane>(&self) -> Coeff<L> {
        #[inline(always)]
        fn g<L: Lane>(a: &[[f64; 4]; 3]) -> [L; 3] {
            [L::get(&a[0]), L::get(&a[1]), L::get(&a[2])]
        }
        Coeff {
            rest: g(&self.rest),
            inv_rest: g(&self.inv_rest),
            active: g(&self.active),
            passive: g(&self.passive),
            damping: g(&self.damping),
            act: g(&self.act),
            desired: L::get(&self.desired),
        }
    }
}
