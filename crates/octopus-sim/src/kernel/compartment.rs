//! The arithmetic of the ladder, lane by lane: what a compartment gives its four corner nodes
//! (pressure, muscles, legacy friction), and how a node sums its shares in the reference's order.
//!
//! The lanes are four compartments of one arm in [`super::ladder`], and one compartment of four
//! arms in [`super::envs`]. Both call these functions, so both compute the same operations in
//! the same order, and an arm gives the same bits whichever way it is evaluated.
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
//! end), the ventral of `j` (second end), its friction. Where the reference adds nothing (before
//! the first compartment, after the last, a zero-length muscle or normal) the share is a
//! positive zero, and adding it changes nothing: a sum that starts at `+0` is never `−0`.

use super::lanes::Lanes;
use crate::laws::PressureLaw;

/// The ladder's terms and their constants (the same for every lane).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Terms {
    /// Pressure law and `k_p`.
    pub pressure: Option<(PressureLaw, f64)>,
    /// Minimum normalised length, when there are muscles.
    pub muscles: Option<f64>,
    /// Legacy friction `(k_t, k_n)` of the arm's nodes.
    pub friction: Option<[f64; 2]>,
    /// `−k_f` of isotropic friction.
    pub isotropic: Option<f64>,
    /// Every rest length is a power of two, so `len / rest` is exactly `len · (1 / rest)`
    /// (the same real number, rounded once), and the division is a multiplication. True for
    /// the 2006 arms, whose segments are all of length 1.
    pub exact: bool,
}

/// Positions and velocities of the corners: node pair `i` (`a`) and `i + 1` (`b`), upper (`u`)
/// and lower (`l`).
#[derive(Clone, Copy)]
pub(crate) struct Corners<L> {
    pub uxa: L,
    pub uya: L,
    pub uxb: L,
    pub uyb: L,
    pub lxa: L,
    pub lya: L,
    pub lxb: L,
    pub lyb: L,
    pub uvxa: L,
    pub uvya: L,
    pub uvxb: L,
    pub uvyb: L,
    pub lvxa: L,
    pub lvya: L,
    pub lvxb: L,
    pub lvyb: L,
}

/// Muscle coefficients per class (`[dorsal, transversal, ventral]`), the activations, and the
/// desired area.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Coeff<L> {
    pub rest: [L; 3],
    /// `1 / rest`, used when [`Terms::exact`].
    pub inv_rest: [L; 3],
    pub active: [L; 3],
    pub passive: [L; 3],
    pub damping: [L; 3],
    pub act: [L; 3],
    pub desired: L,
}

/// What a compartment gives its base-side nodes (`U_i`, `L_i`), as `(x, y)`.
#[derive(Clone, Copy)]
pub(crate) struct Side<L> {
    pub pd: [L; 2],
    pub pv: [L; 2],
    pub dorsal: [L; 2],
    pub ventral: [L; 2],
}

/// What a compartment gives its tip-side nodes (`U_{i+1}`, `L_{i+1}`), as `(x, y)`.
#[derive(Clone, Copy)]
pub(crate) struct Tip<L> {
    pub pdt: [L; 2],
    pub ptv: [L; 2],
    pub dorsal: [L; 2],
    pub transversal: [L; 2],
    pub ventral: [L; 2],
    pub fu: [L; 2],
    pub fl: [L; 2],
}

impl<L: Lanes> Side<L> {
    /// No share (a positive zero everywhere).
    #[inline(always)]
    pub fn zero() -> Self {
        let z = [L::splat(0.0); 2];
        Side {
            pd: z,
            pv: z,
            dorsal: z,
            ventral: z,
        }
    }
}

impl<L: Lanes> Tip<L> {
    /// No share (a positive zero everywhere).
    #[inline(always)]
    pub fn zero() -> Self {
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
    pub fn shifted(&self, cur: &Self) -> Self {
        #[inline(always)]
        fn s<L: Lanes>(a: [L; 2], b: [L; 2]) -> [L; 2] {
            [L::shift_in(a[0], b[0]), L::shift_in(a[1], b[1])]
        }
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

/// The shares of the compartments in the lanes where `valid` (zero elsewhere).
#[inline(always)]
pub(crate) fn compartment<L: Lanes>(
    t: &Terms,
    k: &Coeff<L>,
    n: &Corners<L>,
    valid: L::Mask,
) -> (Side<L>, Tip<L>) {
    let zero = L::splat(0.0);
    let mut side = Side::zero();
    let mut tip = Tip::zero();
    let Corners {
        uxa,
        uya,
        uxb,
        uyb,
        lxa,
        lya,
        lxb,
        lyb,
        uvxa,
        uvya,
        uvxb,
        uvyb,
        lvxa,
        lvya,
        lvxb,
        lvyb,
    } = *n;
    // Longitudinal edges, their lengths and unit vectors.
    let (eux, euy) = (uxb - uxa, uyb - uya);
    let lu = (eux * eux + euy * euy).sqrt();
    let (dux, duy) = (eux / lu, euy / lu);
    let (elx, ely) = (lxb - lxa, lyb - lya);
    let ll = (elx * elx + ely * ely).sqrt();
    let (dlx, dly) = (elx / ll, ely / ll);

    if let Some((law, kp)) = t.pressure {
        // Diagonals e1 = tv − d, e0 = dt − v.
        let (e1x, e1y) = (lxb - uxa, lyb - uya);
        let (e0x, e0y) = (uxb - lxa, uyb - lya);
        let area = (e1x * e0y - e0x * e1y).scale(0.5);
        let desired = k.desired;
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
                side.pd = [g0x, -g0y];
                tip.pdt = [g1x, -g1y];
                tip.ptv = [-g0x, g0y];
                side.pv = [-g1x, g1y];
            }
            PressureLaw::SquareRoot => {
                let raw = (area.abs() - desired.abs()).scale(kp);
                let mag = ((area.sgn() * raw.sgn()) * raw.abs().sqrt()).or_zero(valid);
                // R⁻(E)·mag = (E.y·mag, −(E.x·mag)) for the edges a = d − v, b = dt − d,
                // c = tv − dt, e = v − tv.
                let (ax, ay) = ((uya - lya) * mag, (uxa - lxa) * mag);
                let (bx, by) = ((uyb - uya) * mag, (uxb - uxa) * mag);
                let (cx, cy) = ((lyb - uyb) * mag, (lxb - uxb) * mag);
                let (ex, ey) = ((lya - lyb) * mag, (lxa - lxb) * mag);
                side.pd = [ax + bx, -(ay + by)];
                tip.pdt = [bx + cx, -(by + cy)];
                tip.ptv = [cx + ex, -(cy + ey)];
                side.pv = [ex + ax, -(ey + ay)];
            }
        }
    }

    if let Some(min) = t.muscles {
        let (etx, ety) = (lxb - uxb, lyb - uyb);
        let lt = (etx * etx + ety * ety).sqrt();
        let (dtx, dty) = (etx / lt, ety / lt);
        let ad = (uvxa - uvxb) * dux + (uvya - uvyb) * duy;
        let at = (uvxb - lvxb) * dtx + (uvyb - lvyb) * dty;
        let av = (lvxa - lvxb) * dlx + (lvya - lvyb) * dly;
        let exact = t.exact;
        side.dorsal = tension(k, 0, min, [lu, ad, dux, duy], valid, exact);
        tip.dorsal = side.dorsal;
        tip.transversal = tension(k, 1, min, [lt, at, dtx, dty], valid, exact);
        side.ventral = tension(k, 2, min, [ll, av, dlx, dly], valid, exact);
        tip.ventral = side.ventral;
    }

    if let Some(kf) = t.friction {
        tip.fu = along([lu, dux, duy], [uvxb, uvyb], kf, valid);
        tip.fl = along([ll, dlx, dly], [lvxb, lvyb], kf, valid);
    }
    (side, tip)
}

/// The forces `[upper, lower]` (each `(x, y)`) on node pair `j` moving at `uv` and `lv`, from
/// compartment `j − 1`'s tip-side shares `tip` and compartment `j`'s base-side shares `side`.
#[inline(always)]
pub(crate) fn node<L: Lanes>(
    t: &Terms,
    tip: &Tip<L>,
    side: &Side<L>,
    uv: [L; 2],
    lv: [L; 2],
) -> [[L; 2]; 2] {
    let zero = L::splat(0.0);
    // Each node's friction factor `−k_f |v|`, once for both components.
    // NOTE: a match, not `Option::map`: closures are not inlined into the AVX2 copy reliably.
    #[allow(clippy::manual_map)]
    let iso = match t.isotropic {
        Some(nk) => Some([norm(uv[0], uv[1]).scale(nk), norm(lv[0], lv[1]).scale(nk)]),
        None => None,
    };
    let mut out = [[zero; 2]; 2];
    for d in 0..2 {
        let (mut up, mut lo) = (zero, zero);
        if t.pressure.is_some() {
            up = up + tip.pdt[d];
            up = up + side.pd[d];
            lo = lo + tip.ptv[d];
            lo = lo + side.pv[d];
        }
        if t.muscles.is_some() {
            up = up - tip.dorsal[d];
            up = up + tip.transversal[d];
            up = up + side.dorsal[d];
            lo = lo - tip.transversal[d];
            lo = lo - tip.ventral[d];
            lo = lo + side.ventral[d];
        }
        if t.friction.is_some() {
            up = up + tip.fu[d];
            lo = lo + tip.fl[d];
        }
        if let Some([su, sl]) = iso {
            up = up + uv[d] * su;
            lo = lo + lv[d] * sl;
        }
        out[0][d] = up;
        out[1][d] = lo;
    }
    out
}

/// Unit vector times tension `(a K_a + K_ps)(L/L_rest − k_length)` above the cut-off, plus
/// `K_d` times the approach rate ([`crate::forces::Muscle::tension`]), of class `m`'s muscles
/// with `e = [length, approach rate, unit x, unit y]`; zero for a muscle of zero length (the
/// reference skips it) and outside `valid`.
// NOTE: functions, not closures: closures are not inlined into the AVX2 copy reliably.
#[inline(always)]
fn tension<L: Lanes>(
    k: &Coeff<L>,
    m: usize,
    min: f64,
    e: [L; 4],
    valid: L::Mask,
    exact: bool,
) -> [L; 2] {
    let [len, approach, ex, ey] = e;
    let stretch = if exact {
        len * k.inv_rest[m]
    } else {
        len / k.rest[m]
    };
    let min = L::splat(min);
    let spring =
        ((k.active[m] * k.act[m] + k.passive[m]) * (stretch - min)).or_zero(stretch.gt(min));
    let f = spring + approach * k.damping[m];
    let keep = L::and(valid, len.nonzero());
    [(ex * f).or_zero(keep), (ey * f).or_zero(keep)]
}

/// `√(x² + y²)`.
#[inline(always)]
fn norm<L: Lanes>(x: L, y: L) -> L {
    (x * x + y * y).sqrt()
}

/// Legacy friction of nodes moving at `v` whose proximal edges have length and unit vector
/// `e = [len, ux, uy]`: `−k_t |s| s â − k_n |v_n| v_n` ([`crate::forces::AnisotropicFriction`]),
/// zero outside `valid`.
#[inline(always)]
fn along<L: Lanes>(e: [L; 3], v: [L; 2], k: [f64; 2], valid: L::Mask) -> [L; 2] {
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
