//! The arm's internal forces in one pass over the ladder of node pairs, four at a time:
//! pressure, muscles and friction of every arm node, summed in the reference's order.
//!
//! Compartment `i` (0-based; the reference's compartment `i + 1`) lies between node pairs `i`
//! and `i + 1`: corners `d = U_i, dt = U_{i+1}, tv = L_{i+1}, v = L_i`, a dorsal muscle
//! `U_i → U_{i+1}` along the upper edge `e_u = U_{i+1} − U_i`, a transversal one `U_{i+1} →
//! L_{i+1}`, and a ventral one `L_{i+1} → L_i` against the lower edge `e_l = L_{i+1} − L_i`.
//! Every quantity is the reference's expression (the `forces` module), and:
//! - the ventral muscle's unit vector is exactly minus the lower edge's, and its approach rate
//!   `(v_{L_{i+1}} − v_{L_i})·(−ê_l)` is exactly `(v_{L_i} − v_{L_{i+1}})·ê_l`; with `w = ê_l f`
//!   its force is `−w` on `L_{i+1}` and `+w` on `L_i`;
//! - under the linear pressure law the normals at opposite corners are exact opposites, so two
//!   square roots and two divisions give all four corner forces.
//!
//! The reference adds all pressure, then each muscle in turn (`[dorsal, transversal, ventral]`
//! per compartment), then friction. So upper node `j` gets, in this order: `dt` of compartment
//! `j − 1`, `d` of `j`, the dorsal muscle of `j − 1` (as its second end), the transversal of
//! `j − 1` (first end), the dorsal of `j` (first end), its friction; lower node `j` gets `tv` of
//! `j − 1`, `v` of `j`, the transversal of `j − 1` (second end), the ventral of `j − 1` (first
//! end), the ventral of `j` (second end), its friction. Chunk `q` computes compartments
//! `4q..4q+3` and then nodes `4q..4q+3`, whose compartment-`j − 1` shares are this chunk's
//! results moved up one lane with the previous chunk's last lane in front. Where the reference
//! adds nothing (before the first compartment, after the last, a zero-length muscle or normal)
//! the share is a positive zero, and adding it changes nothing: a sum that starts at `+0` is
//! never `−0`.

use super::lanes::Lane;
use super::Particles;
use crate::bodies::Layout;
use crate::forces::{AnisotropicFriction, Muscles, Pressure};
use crate::laws::PressureLaw;

/// Per-chunk constants of four compartments: muscle coefficients per class (`[dorsal,
/// transversal, ventral]`), this evaluation's activations, and the desired areas.
#[derive(Debug, Clone, Copy)]
struct Coefficients {
    rest: [[f64; 4]; 3],
    /// `1 / rest`, used when every rest length is a power of two (see [`Ladder::exact`]).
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
    pressure: Option<(PressureLaw, f64)>,
    /// Minimum normalised length, when there are muscles.
    muscles: Option<f64>,
    /// Legacy friction `(k_t, k_n)` of the arm's nodes.
    friction: Option<[f64; 2]>,
    /// `−k_f` of isotropic friction.
    isotropic: Option<f64>,
    /// Every rest length is a power of two, so `len / rest` is exactly `len · (1 / rest)`
    /// (the same real number, rounded once), and the division is a multiplication. True for
    /// the 2006 arms, whose segments are all of length 1.
    exact: bool,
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
            pressure: None,
            muscles: None,
            friction: None,
            isotropic: None,
            exact: false,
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
        self.pressure = Some((t.law, t.k));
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
        self.muscles = Some(t.min_length);
        let power_of_two = |r: f64| r > 0.0 && r.is_normal() && r.to_bits() & ((1 << 52) - 1) == 0;
        self.exact = t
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
        self.friction = Some([t.k_t, t.k_n]);
        Some(())
    }

    /// Adds isotropic friction `−k |v| v` of every arm node.
    pub fn set_isotropic(&mut self, k: f64) {
        self.isotropic = Some(-k);
    }

    /// Sets the force on every arm node (upper and lower sections of `p.fx`, `p.fy`).
    #[inline(always)]
    pub fn run<L: Lane>(&mut self, p: &mut Particles, activation: &[f64]) {
        let (c, n, s) = (self.c, self.chunks, p.stride);
        if self.muscles.is_some() {
            for (i, a) in activation.chunks_exact(3).take(c).enumerate() {
                let act = &mut self.k[i / 4].act;
                for m in 0..3 {
                    act[m][i % 4] = a[m];
                }
            }
        }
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
        let (pressure, muscles, friction, isotropic) =
            (self.pressure, self.muscles, self.friction, self.isotropic);
        let g = L::get;
        let zero = L::splat(0.0);
        // Compartment shares of the previous chunk (its last lane is compartment 4q − 1).
        let mut prev = Tip::<L>::zero();
        for q in 0..n {
            let valid = L::below(4 * q, c);
            let k = &coeffs[q];
            let (uxa, uxb, uya, uyb) = (g(&uxa[q]), g(&uxb[q]), g(&uya[q]), g(&uyb[q]));
            let (lxa, lxb, lya, lyb) = (g(&lxa[q]), g(&lxb[q]), g(&lya[q]), g(&lyb[q]));
            let (uvxa, uvya, lvxa, lvya) = (g(&uvxa[q]), g(&uvya[q]), g(&lvxa[q]), g(&lvya[q]));
            let (uvxb, uvyb, lvxb, lvyb) = (g(&uvxb[q]), g(&uvyb[q]), g(&lvxb[q]), g(&lvyb[q]));
            // This chunk's shares: `cur` for each compartment's base-side nodes, `tip` for its
            // tip-side nodes (moved up a lane below). A chunk past the last compartment (the
            // last node's, when C is a multiple of four) has none.
            let mut tip = Tip::<L>::zero();
            let (mut pd, mut pv, mut dorsal, mut ventral) =
                ([zero; 2], [zero; 2], [zero; 2], [zero; 2]);
            if 4 * q < c {
                // Longitudinal edges, their lengths and unit vectors.
                let (eux, euy) = (uxb - uxa, uyb - uya);
                let lu = (eux * eux + euy * euy).sqrt();
                let (dux, duy) = (eux / lu, euy / lu);
                let (elx, ely) = (lxb - lxa, lyb - lya);
                let ll = (elx * elx + ely * ely).sqrt();
                let (dlx, dly) = (elx / ll, ely / ll);

                if let Some((law, kp)) = pressure {
                    // Diagonals e1 = tv − d, e0 = dt − v.
                    let (e1x, e1y) = (lxb - uxa, lyb - uya);
                    let (e0x, e0y) = (uxb - lxa, uyb - lya);
                    let area = (e1x * e0y - e0x * e1y).scale(0.5);
                    let desired = g(&k.desired);
                    match law {
                        PressureLaw::Linear => {
                            let mag = (area - desired).scale(kp);
                            let len0 = (e0y * e0y + e0x * e0x).sqrt();
                            let len1 = (e1y * e1y + e1x * e1x).sqrt();
                            let (s0, s1) = (mag / len0, mag / len1);
                            let k0 = L::and(valid, len0.gt(zero));
                            let k1 = L::and(valid, len1.gt(zero));
                            let (g0x, g0y) = ((e0y * s0).or_zero(k0), (e0x * s0).or_zero(k0));
                            let (g1x, g1y) = ((e1y * s1).or_zero(k1), (e1x * s1).or_zero(k1));
                            pd = [g0x, -g0y];
                            tip.pdt = [g1x, -g1y];
                            tip.ptv = [-g0x, g0y];
                            pv = [-g1x, g1y];
                        }
                        PressureLaw::SquareRoot => {
                            let raw = (area.abs() - desired.abs()).scale(kp);
                            let mag = ((area.sgn() * raw.sgn()) * raw.abs().sqrt()).or_zero(valid);
                            // R⁻(E)·mag = (E.y·mag, −(E.x·mag)) for the edges a = d − v,
                            // b = dt − d, c = tv − dt, e = v − tv.
                            let (ax, ay) = ((uya - lya) * mag, (uxa - lxa) * mag);
                            let (bx, by) = ((uyb - uya) * mag, (uxb - uxa) * mag);
                            let (cx, cy) = ((lyb - uyb) * mag, (lxb - uxb) * mag);
                            let (ex, ey) = ((lya - lyb) * mag, (lxa - lxb) * mag);
                            pd = [ax + bx, -(ay + by)];
                            tip.pdt = [bx + cx, -(by + cy)];
                            tip.ptv = [cx + ex, -(cy + ey)];
                            pv = [ex + ax, -(ey + ay)];
                        }
                    }
                }

                if let Some(min) = muscles {
                    let (etx, ety) = (lxb - uxb, lyb - uyb);
                    let lt = (etx * etx + ety * ety).sqrt();
                    let (dtx, dty) = (etx / lt, ety / lt);
                    let ad = (uvxa - uvxb) * dux + (uvya - uvyb) * duy;
                    let at = (uvxb - lvxb) * dtx + (uvyb - lvyb) * dty;
                    let av = (lvxa - lvxb) * dlx + (lvya - lvyb) * dly;
                    let exact = self.exact;
                    dorsal = tension(k, 0, min, [lu, ad, dux, duy], valid, exact);
                    tip.dorsal = dorsal;
                    tip.transversal = tension(k, 1, min, [lt, at, dtx, dty], valid, exact);
                    ventral = tension(k, 2, min, [ll, av, dlx, dly], valid, exact);
                    tip.ventral = ventral;
                }

                if let Some(kf) = friction {
                    tip.fu = along([lu, dux, duy], [uvxb, uvyb], kf, valid);
                    tip.fl = along([ll, dlx, dly], [lvxb, lvyb], kf, valid);
                }
            }

            // Nodes 4q..4q+3: their compartment-(j − 1) shares.
            let t = prev.shifted(&tip);
            prev = tip;
            for d in 0..2 {
                let (mut up, mut lo) = (zero, zero);
                if pressure.is_some() {
                    up = up + t.pdt[d];
                    up = up + pd[d];
                    lo = lo + t.ptv[d];
                    lo = lo + pv[d];
                }
                if muscles.is_some() {
                    up = up - t.dorsal[d];
                    up = up + t.transversal[d];
                    up = up + dorsal[d];
                    lo = lo - t.transversal[d];
                    lo = lo - t.ventral[d];
                    lo = lo + ventral[d];
                }
                if friction.is_some() {
                    up = up + t.fu[d];
                    lo = lo + t.fl[d];
                }
                if let Some(nk) = isotropic {
                    for (f, vx, vy, v) in [
                        (&mut up, uvxa, uvya, [uvxa, uvya][d]),
                        (&mut lo, lvxa, lvya, [lvxa, lvya][d]),
                    ] {
                        *f = *f + v * (vx * vx + vy * vy).sqrt().scale(nk);
                    }
                }
                let (ou, ol) = if d == 0 {
                    (&mut fux[q], &mut flx[q])
                } else {
                    (&mut fuy[q], &mut fly[q])
                };
                up.put(ou);
                lo.put(ol);
            }
        }
    }
}

/// The shares a compartment gives its tip-side nodes (`U_{i+1}`, `L_{i+1}`), as `(x, y)`.
#[derive(Clone, Copy)]
struct Tip<L: Lane> {
    pdt: [L; 2],
    ptv: [L; 2],
    dorsal: [L; 2],
    transversal: [L; 2],
    ventral: [L; 2],
    fu: [L; 2],
    fl: [L; 2],
}

impl<L: Lane> Tip<L> {
    #[inline(always)]
    fn zero() -> Self {
        let z = [L::splat(0.0); 2];
        Tip {
            pdt: z,
            ptv: z,
            dorsal: z,
            transversal: z,
            ventral: z,
            fu: z,
            fl: z,
        }
    }

    /// `cur` moved up one lane, this (the previous chunk) supplying lane 0.
    #[inline(always)]
    fn shifted(&self, cur: &Self) -> Self {
        let s = |a: [L; 2], b: [L; 2]| [L::shift_in(a[0], b[0]), L::shift_in(a[1], b[1])];
        Tip {
            pdt: s(self.pdt, cur.pdt),
            ptv: s(self.ptv, cur.ptv),
            dorsal: s(self.dorsal, cur.dorsal),
            transversal: s(self.transversal, cur.transversal),
            ventral: s(self.ventral, cur.ventral),
            fu: s(self.fu, cur.fu),
            fl: s(self.fl, cur.fl),
        }
    }
}

/// Unit vector times tension `(a K_a + K_ps)(L/L_rest − k_length)` above the cut-off, plus
/// `K_d` times the approach rate ([`crate::forces::Muscle::tension`]), of class `m`'s muscles
/// with `e = [length, approach rate, unit x, unit y]`; zero for a muscle of zero length (the
/// reference skips it) and outside `valid`.
// NOTE: a function, not a closure: closures are not inlined into the AVX2 copy reliably.
#[inline(always)]
fn tension<L: Lane>(
    k: &Coefficients,
    m: usize,
    min: f64,
    e: [L; 4],
    valid: L::Mask,
    exact: bool,
) -> [L; 2] {
    let [len, approach, ex, ey] = e;
    let g = L::get;
    let stretch = if exact {
        len * g(&k.inv_rest[m])
    } else {
        len / g(&k.rest[m])
    };
    let min = L::splat(min);
    let spring = ((g(&k.active[m]) * g(&k.act[m]) + g(&k.passive[m])) * (stretch - min))
        .or_zero(stretch.gt(min));
    let f = spring + approach * g(&k.damping[m]);
    let keep = L::and(valid, len.nonzero());
    [(ex * f).or_zero(keep), (ey * f).or_zero(keep)]
}

/// The first `n` chunks of four of `s`.
#[inline(always)]
fn quads(s: &[f64], n: usize) -> &[[f64; 4]] {
    &s.as_chunks::<4>().0[..n]
}

/// The first `n` chunks of four of `s`, mutable.
#[inline(always)]
fn quads_mut(s: &mut [f64], n: usize) -> &mut [[f64; 4]] {
    &mut s.as_chunks_mut::<4>().0[..n]
}

/// Legacy friction of nodes moving at `v` whose proximal edges have length and unit vector
/// `e = [len, ux, uy]`: `−k_t |s| s â − k_n |v_n| v_n` ([`crate::forces::AnisotropicFriction`]),
/// zero outside `valid`.
#[inline(always)]
fn along<L: Lane>(e: [L; 3], v: [L; 2], k: [f64; 2], valid: L::Mask) -> [L; 2] {
    let [len, ax, ay] = e;
    let [vx, vy] = v;
    let s = vx * ax + vy * ay;
    let (vnx, vny) = (vx - ax * s, vy - ay * s);
    let ct = s.abs().scale(-k[0]) * s;
    let cn = (vnx * vnx + vny * vny).sqrt().scale(-k[1]);
    let (mut fx, mut fy) = (ax * ct + vnx * cn, ay * ct + vny * cn);
    let axis = len.gt(L::splat(0.0));
    if L::any(L::and_not(valid, axis)) {
        // NOTE: a zero-length edge has no axis: the whole velocity counts as normal (the
        // reference's branch), computed only when it happens.
        let w = (vx * vx + vy * vy).sqrt().scale(-k[1]);
        fx = fx.select(axis, vx * w);
        fy = fy.select(axis, vy * w);
    }
    [fx.or_zero(valid), fy.or_zero(valid)]
}
