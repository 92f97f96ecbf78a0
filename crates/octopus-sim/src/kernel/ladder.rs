//! The arm's internal forces in one pass over the ladder of node pairs, four compartments at
//! a time: pressure, muscles and friction of every arm node, summed in the reference's order
//! (the arithmetic is in [`super::compartment`]).
//!
//! Chunk `q` computes compartments `4q..4q+3` and then nodes `4q..4q+3`, whose
//! compartment-`j − 1` shares are this chunk's results moved up one lane with the previous
//! chunk's last lane in front.

use super::compartment::{compartment, node, Coeff, Corners, Side, Terms, Tip};
use super::lanes::{quads_mut, Chunked};
use super::Particles;
use crate::bodies::Layout;
use crate::forces::{AnisotropicFriction, Muscles, Pressure};

/// The widest chunk a ladder runs in (see [`Chunked`]): the coefficients are kept in chunks
/// of it, which a narrower ladder reads a part at a time.
const WIDEST: usize = 8;

/// Per-chunk constants of [`WIDEST`] compartments: muscle coefficients per class (`[dorsal,
/// transversal, ventral]`), this evaluation's activations, and the desired areas.
#[derive(Debug, Clone, Copy)]
struct Coefficients {
    rest: [[f64; WIDEST]; 3],
    /// `1 / rest`, used when every rest length is a power of two (see [`Terms::exact`]).
    inv_rest: [[f64; WIDEST]; 3],
    active: [[f64; WIDEST]; 3],
    passive: [[f64; WIDEST]; 3],
    damping: [[f64; WIDEST]; 3],
    act: [[f64; WIDEST]; 3],
    desired: [f64; WIDEST],
}

/// The arm's internal forces of one scene.
#[derive(Debug, Clone)]
pub(crate) struct Ladder {
    c: usize,
    k: Vec<Coefficients>,
    terms: Terms,
}

impl Ladder {
    /// No term yet, for `c` compartments.
    pub fn new(c: usize) -> Self {
        // Padding lanes: a unit rest length and no force.
        let k = Coefficients {
            rest: [[1.0; WIDEST]; 3],
            inv_rest: [[1.0; WIDEST]; 3],
            active: [[0.0; WIDEST]; 3],
            passive: [[0.0; WIDEST]; 3],
            damping: [[0.0; WIDEST]; 3],
            act: [[0.0; WIDEST]; 3],
            desired: [0.0; WIDEST],
        };
        Ladder {
            c,
            k: vec![k; (c + 1).div_ceil(WIDEST)],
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
            self.k[i / WIDEST].desired[i % WIDEST] = cp.desired_area;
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
                let (k, lane) = (&mut self.k[i / WIDEST], i % WIDEST);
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
                let act = &mut self.k[i / WIDEST].act;
                for (act, &a) in act.iter_mut().zip(a) {
                    act[i % WIDEST] = a;
                }
            }
        }
    }

    /// Sets the force on every arm node (upper and lower sections of `p.fx`, `p.fy`),
    /// `L::WIDTH` compartments at a time.
    ///
    /// A chunk of eight may reach past a section that holds an odd number of fours: those
    /// lanes read the next section's nodes (whose shares their masks discard) and are not
    /// written ([`Chunked::write`]); [`Particles::lengths`] leaves room to read them.
    #[inline(always)]
    pub fn run<L: Chunked>(&self, p: &mut Particles) {
        let (c, s, w) = (self.c, p.stride, L::WIDTH);
        let n = (c + 1).div_ceil(w);
        // NOTE: every array is viewed as exactly `n` chunks, taken into locals, so that
        // indexing needs no bounds checks and no address is reloaded after a store.
        // Node i is at offset 0 of its section, node i + 1 at offset 1.
        fn view<L: Chunked>(a: &[f64], from: usize, n: usize) -> [&[L::Chunk]; 2] {
            [L::chunks(&a[from..], n), L::chunks(&a[from + 1..], n)]
        }
        let ([uxa, uxb], [uya, uyb]) = (view::<L>(&p.px, 0, n), view::<L>(&p.py, 0, n));
        let ([lxa, lxb], [lya, lyb]) = (view::<L>(&p.px, s, n), view::<L>(&p.py, s, n));
        let ([uvxa, uvxb], [uvya, uvyb]) = (view::<L>(&p.vx, 0, n), view::<L>(&p.vy, 0, n));
        let ([lvxa, lvxb], [lvya, lvyb]) = (view::<L>(&p.vx, s, n), view::<L>(&p.vy, s, n));
        let (fux, flx) = p.fx.split_at_mut(s);
        let (fuy, fly) = p.fy.split_at_mut(s);
        let sections = s / 4;
        let (fux, fuy, flx, fly) = (
            quads_mut(fux, sections),
            quads_mut(fuy, sections),
            quads_mut(flx, sections),
            quads_mut(fly, sections),
        );
        // Chunk q's coefficients are part q % parts of chunk q / parts of the widest.
        let parts = WIDEST / w;
        let coeffs = &self.k[..n.div_ceil(parts)];
        let t = self.terms;
        let g = L::read;
        // Compartment shares of the previous chunk (its last lane is compartment wq − 1).
        let mut prev = Tip::<L>::zero();
        for q in 0..n {
            let valid = L::below(w * q, c);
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
            // (the last node's, when C is a multiple of the width) has none.
            let (side, tip) = if w * q < c {
                compartment(&t, &coeffs[q / parts].lanes(q % parts), &corners, valid)
            } else {
                (Side::zero(), Tip::zero())
            };
            // Nodes wq..wq+w−1: their compartment-(j − 1) shares.
            let shifted = prev.shifted(&tip);
            prev = tip;
            let uv = [corners.uvxa, corners.uvya];
            let lv = [corners.lvxa, corners.lvya];
            let [up, lo] = node(&t, &shifted, &side, uv, lv);
            up[0].write(fux, q);
            up[1].write(fuy, q);
            lo[0].write(flx, q);
            lo[1].write(fly, q);
        }
    }

    /// The terms and their constants.
    pub fn terms(&self) -> Terms {
        self.terms
    }

    /// The coefficients of compartment `i`, one value each (activations zero).
    pub fn coefficients(&self, i: usize) -> Coeff<f64> {
        let (k, l) = (&self.k[i / WIDEST], i % WIDEST);
        let m = |a: &[[f64; WIDEST]; 3]| [a[0][l], a[1][l], a[2][l]];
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
    /// Part `part` of `L::WIDTH` compartments (of `WIDEST / L::WIDTH`) as lanes.
    #[inline(always)]
    fn lanes<L: Chunked>(&self, part: usize) -> Coeff<L> {
        #[inline(always)]
        fn g<L: Chunked>(a: &[[f64; WIDEST]; 3], part: usize) -> [L; 3] {
            [
                L::read_part(&a[0], part),
                L::read_part(&a[1], part),
                L::read_part(&a[2], part),
            ]
        }
        Coeff {
            rest: g(&self.rest, part),
            inv_rest: g(&self.inv_rest, part),
            active: g(&self.active, part),
            passive: g(&self.passive, part),
            damping: g(&self.damping, part),
            act: g(&self.act, part),
            desired: L::read_part(&self.desired, part),
        }
    }
}
