//! Repulsion over the particle arrays (see [`crate::forces::repulsion`]): the same pairs as the
//! reference's sort-and-sweep, added in the same order, so the same sums.
//!
//! The reference sorts the particles along the axis of larger spread at every evaluation and
//! adds each pair closer than `T_r` in the order of that sweep. Here the sort is the same (it is
//! state: ties keep the previous evaluation's order), but the pairs are found in a neighbour
//! list: every pair within `T_r + skin`, rebuilt only once some particle has moved more than
//! half the skin since the last build, so that no pair can come within `T_r` unseen. Which
//! pairs repel does not depend on how they are found (the reference's `1e-12` margins put any
//! pair with `r² ≤ T_r²(1 + 1e-12)` inside its sweep window), and the few that do are then
//! added in the reference's sweep order.

use super::lanes::Lane;
use super::Particles;
use crate::forces::Repulsion;

/// The list's margin beyond the threshold, as a fraction of it.
const SKIN: f64 = 0.2;

/// A pair that repels in this evaluation: its sweep positions (for the order), its slots and
/// the force on the first slot.
#[derive(Debug, Clone, Copy)]
struct Hit {
    first: usize,
    second: usize,
    a: usize,
    b: usize,
    fx: f64,
    fy: f64,
}

/// Repulsion compiled for the particle arrays.
#[derive(Debug, Clone)]
pub(crate) struct SweepRepulsion {
    rep: Repulsion,
    /// Slots sorted along the sweep axis, as the reference keeps them between evaluations.
    order: Vec<usize>,
    /// The sweep coordinate per sorted position.
    key: Vec<f64>,
    /// Sorted position of each slot (kept up to date by the sort).
    rank: Vec<usize>,
    /// Neighbour list: slot pairs within `T_r + skin` at the last build, and the positions then.
    pairs: Vec<(usize, usize)>,
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    fresh: bool,
    hits: Vec<Hit>,
    cut: f64,
    list_cut: f64,
    moved: f64,
}

impl SweepRepulsion {
    /// The kernel of `t` for the particles at `slots` of arrays of length `len`, in the
    /// reference's numbering (a term set to examine all pairs is not compiled).
    pub fn compile(t: &Repulsion, slots: &[usize], len: usize) -> Option<Self> {
        let n = slots.len();
        let th = t.threshold;
        let half = 0.5 * SKIN * th;
        t.broad_phase().then(|| SweepRepulsion {
            rep: Repulsion::new(t.k, t.power, th),
            order: slots.to_vec(),
            key: vec![0.0; n],
            rank: {
                let mut r = vec![0; len];
                for (s, &i) in slots.iter().enumerate() {
                    r[i] = s;
                }
                r
            },
            pairs: Vec::with_capacity(16 * n),
            built_x: vec![0.0; len],
            built_y: vec![0.0; len],
            fresh: false,
            hits: Vec::with_capacity(16 * n),
            cut: (th * th) * (1.0 + 1e-12),
            // Generous rounding margins: a pair that the reference finds is always listed.
            list_cut: ((th + SKIN * th) * (1.0 + 1e-6)).powi(2),
            moved: (half * (1.0 - 1e-6)).powi(2),
        })
    }

    /// Adds the repulsion of every active pair closer than the threshold; `active` is indexed
    /// like the arrays.
    #[inline(always)]
    pub fn apply<L: Lane>(&mut self, p: &mut Particles, active: &[bool]) {
        let n = self.order.len();
        let (px, py) = (&p.px[..], &p.py[..]);
        // The bounding box of every particle (min and max do not depend on the scan order).
        // NOTE: lanes past a section's end are NaN, which the minimum and maximum ignore; so
        // is a NaN coordinate, as `f64::min` and `f64::max` ignore it in the reference.
        let (inf, nan) = (L::splat(f64::INFINITY), L::splat(f64::NAN));
        let (mut lo_x, mut hi_x, mut lo_y, mut hi_y) = (inf, -inf, inf, -inf);
        for range in p.sections() {
            let mut i = range.start;
            while i < range.end {
                let valid = L::below(i, range.end);
                let (x, y) = (
                    L::load(px, i).select(valid, nan),
                    L::load(py, i).select(valid, nan),
                );
                lo_x = x.min_into(lo_x);
                hi_x = x.max_into(hi_x);
                lo_y = y.min_into(lo_y);
                hi_y = y.max_into(hi_y);
                i += 4;
            }
        }
        let (lo_x, hi_x, lo_y, hi_y) = (
            lo_x.min_lane(),
            hi_x.max_lane(),
            lo_y.min_lane(),
            hi_y.max_lane(),
        );
        let along_x = hi_x - lo_x >= hi_y - lo_y;
        let ka = if along_x { px } else { py };
        let (order, key) = (&mut self.order[..n], &mut self.key[..n]);
        for (k, &i) in key.iter_mut().zip(order.iter()) {
            *k = ka[i];
        }
        // Stable insertion sort by key: the reference's permutation (usually nothing moves).
        let rank = &mut self.rank;
        let sorted = key.windows(2).all(|w| !(w[0] > w[1]));
        for s in 1..if sorted { 0 } else { n } {
            if key[s - 1] > key[s] {
                let (cur, k) = (order[s], key[s]);
                let mut t = s;
                while t > 0 && key[t - 1] > k {
                    order[t] = order[t - 1];
                    key[t] = key[t - 1];
                    rank[order[t]] = t;
                    t -= 1;
                }
                (order[t], key[t]) = (cur, k);
                rank[cur] = t;
            }
        }
        if !self.fresh || self.moved_too_far::<L>(p) {
            self.rebuild(p);
        }
        // The pairs that repel now, with the force on the first slot of each.
        self.hits.clear();
        for &(a, b) in &self.pairs {
            if !(active[a] && active[b]) {
                continue;
            }
            let (dx, dy) = (px[a] - px[b], py[a] - py[b]);
            let r2 = dx * dx + dy * dy;
            if r2 > self.cut {
                continue;
            }
            let r = r2.sqrt();
            let m = self.rep.magnitude(r);
            if m != 0.0 {
                let q = m / r;
                self.hits.push(Hit {
                    first: 0,
                    second: 0,
                    a,
                    b,
                    fx: dx * q,
                    fy: dy * q,
                });
            }
        }
        if self.hits.is_empty() {
            return;
        }
        // The reference adds pair (s, u) of the sweep (s < u) in the order of s, then u. Which
        // end is which only flips the sign of both the separation and the force, exactly.
        for h in &mut self.hits {
            let (ra, rb) = (self.rank[h.a], self.rank[h.b]);
            (h.first, h.second) = (ra.min(rb), ra.max(rb));
        }
        self.hits.sort_unstable_by_key(|h| (h.first, h.second));
        let (fx, fy) = (&mut p.fx[..], &mut p.fy[..]);
        for h in &self.hits {
            fx[h.a] += h.fx;
            fy[h.a] += h.fy;
            fx[h.b] -= h.fx;
            fy[h.b] -= h.fy;
        }
    }

    /// True when a particle has moved more than half the skin since the list was built.
    #[inline(always)]
    fn moved_too_far<L: Lane>(&self, p: &Particles) -> bool {
        // Lanes past a section's end are padding, unchanged since the build. A NaN coordinate
        // is ignored: a pair with it repels neither here nor in the reference.
        let mut worst = L::splat(0.0);
        for range in p.sections() {
            let mut i = range.start;
            while i < range.end {
                let dx = L::load(&p.px, i) - L::load(&self.built_x, i);
                let dy = L::load(&p.py, i) - L::load(&self.built_y, i);
                worst = (dx * dx + dy * dy).max_into(worst);
                i += 4;
            }
        }
        worst.max_lane() > self.moved
    }

    /// Lists every pair within `T_r + skin`, by a sweep over the sorted order.
    #[cold]
    fn rebuild(&mut self, p: &Particles) {
        let (px, py) = (&p.px[..], &p.py[..]);
        let (order, key) = (&self.order, &self.key);
        let n = order.len();
        let reach = self.list_cut.sqrt() * (1.0 + 1e-6);
        self.pairs.clear();
        let mut end = 0;
        for s in 0..n {
            end = end.max(s + 1);
            while end < n && key[end] - key[s] <= reach {
                end += 1;
            }
            let a = order[s];
            for &b in &order[s + 1..end] {
                let (dx, dy) = (px[a] - px[b], py[a] - py[b]);
                if dx * dx + dy * dy <= self.list_cut {
                    self.pairs.push((a, b));
                }
            }
        }
        for range in p.sections() {
            self.built_x[range.clone()].copy_from_slice(&px[range.clone()]);
            self.built_y[range.clone()].copy_from_slice(&py[range]);
        }
        self.fresh = true;
    }
}
