//! The state of one arm's repulsion (see [`crate::forces::repulsion`]), whatever the layout of
//! its particle arrays: the reference's sort-and-sweep order, a neighbour list, and the pairs
//! that repel in one evaluation, in the order the reference adds them.
//!
//! The reference sorts the particles along the axis of larger spread at every evaluation, with
//! a stable insertion sort that keeps the previous evaluation's order between ties (the order
//! is state), and adds each pair closer than `T_r` in the order of that sweep. Here:
//!
//! - The order is kept lazily. Stable sorts compose: after sorting by keys `K_1`, then `K_2`,
//!   …, then `K_t`, two particles are in the order of the latest key that tells them apart, or
//!   in the order they had before `K_1` when none does. So an evaluation only records its key
//!   vector (one copy of the particles' `x` or `y`), and the order is brought up to date from
//!   the recorded keys when it is needed: when the neighbour list is rebuilt, or when the
//!   record is full. The relative order of two particles, all that ordering the few pairs that
//!   repel needs, is read off the record directly. A key vector with a NaN, for which the
//!   insertion sort is no sort, brings the order up to date and then runs the reference's
//!   insertion sort itself.
//! - The pairs are found in a neighbour list: every pair of active particles within `T_r +
//!   skin`, rebuilt once some particle has moved more than half the skin since the last build
//!   (the caller checks that, in its own layout), or when the active particles change. No pair
//!   can come within `T_r` unseen. Which pairs repel does not depend on how they are found (the
//!   reference's `1e-12` margins put any pair with `r² ≤ T_r²(1 + 1e-12)` inside its sweep
//!   window).
//! - Pairs that share no particle add up to the same forces in any order; only when two
//!   repelling pairs share one are they put in the reference's order.

use crate::forces::Repulsion;

/// The list's margin beyond the threshold, as a fraction of it.
const SKIN: f64 = 0.2;

/// Particle coordinates by id (an index into the caller's arrays).
pub(crate) trait Points {
    /// `x` of particle `i`.
    fn x(&self, i: usize) -> f64;
    /// `y` of particle `i`.
    fn y(&self, i: usize) -> f64;
}

/// A pair that repels in this evaluation: its particles (`a` before `b` in the sweep) and the
/// force on `a` (`b` gets its negative).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    pub a: usize,
    pub b: usize,
    pub fx: f64,
    pub fy: f64,
}

/// Repulsion's constants and the list's distances.
#[derive(Debug, Clone)]
pub(crate) struct SweepParams {
    pub rep: Repulsion,
    /// Pairs with `r²` above this do not repel.
    cut: f64,
    /// Pairs with `r²` up to this are listed.
    list_cut: f64,
    /// A particle that moved more than this (squared) since the build forces a rebuild.
    pub moved: f64,
}

impl SweepParams {
    /// The constants of `t`.
    pub fn new(t: &Repulsion) -> Self {
        let th = t.threshold;
        let half = 0.5 * SKIN * th;
        SweepParams {
            rep: Repulsion::new(t.k, t.power, th),
            cut: (th * th) * (1.0 + 1e-12),
            // Generous rounding margins: a pair that the reference finds is always listed.
            list_cut: ((th + SKIN * th) * (1.0 + 1e-6)).powi(2),
            moved: (half * (1.0 - 1e-6)).powi(2),
        }
    }
}

/// Key vectors recorded before the order is brought up to date.
pub(crate) const RECORD: usize = 16;

/// Room for neighbour pairs and hits per particle, reserved when a sweep is built and kept by
/// its clones (so that stepping allocates nothing; the cost model counts it).
pub(crate) const LIST_ROOM: usize = 16;

/// One arm's sweep order, neighbour list and hits.
#[derive(Debug)]
pub(crate) struct Sweep {
    /// Ids sorted along the sweep axis, as the reference had them after the last settled
    /// evaluation.
    order: Vec<usize>,
    /// The sweep coordinate per sorted position (of the last settled evaluation).
    key: Vec<f64>,
    /// Sorted position of each id.
    rank: Vec<usize>,
    /// The key vectors (indexed by id) of the evaluations since, oldest first.
    record: Vec<f64>,
    /// How many of `record`'s vectors are in use.
    pending: usize,
    /// Neighbour list: pairs of active ids within `T_r + skin` at the last build.
    pairs: Vec<(usize, usize)>,
    fresh: bool,
    hits: Vec<Hit>,
}

impl Clone for Sweep {
    /// A copy with the lists' room too (a derived clone would give them none, and the copy
    /// would allocate in its first steps).
    fn clone(&self) -> Self {
        let mut pairs = Vec::with_capacity(self.pairs.capacity());
        pairs.extend_from_slice(&self.pairs);
        let mut hits = Vec::with_capacity(self.hits.capacity());
        hits.extend_from_slice(&self.hits);
        Sweep {
            order: self.order.clone(),
            key: self.key.clone(),
            rank: self.rank.clone(),
            record: self.record.clone(),
            pending: self.pending,
            pairs,
            hits,
            fresh: self.fresh,
        }
    }
}

impl Sweep {
    /// The sweep of the particles `ids` (the reference's numbering, in its order), each below
    /// `len`.
    pub fn new(ids: &[usize], len: usize) -> Self {
        let n = ids.len();
        let mut rank = vec![0; len];
        for (s, &i) in ids.iter().enumerate() {
            rank[i] = s;
        }
        Sweep {
            order: ids.to_vec(),
            key: vec![0.0; n],
            rank,
            record: vec![0.0; RECORD * len],
            pending: 0,
            pairs: Vec::with_capacity(LIST_ROOM * n),
            fresh: false,
            hits: Vec::with_capacity(LIST_ROOM * n),
        }
    }

    /// The same sweep with every id `i` renamed `map(i)` (below `len`); the order is kept.
    pub fn renamed(&self, len: usize, map: impl Fn(usize) -> usize) -> Self {
        let mut settled = self.clone();
        settled.settle();
        let order: Vec<usize> = settled.order.iter().map(|&i| map(i)).collect();
        let mut s = Sweep::new(&order, len);
        s.key.copy_from_slice(&settled.key);
        s
    }

    /// Forgets the neighbour list (the active particles changed).
    pub fn invalidate(&mut self) {
        self.fresh = false;
    }

    /// True when the neighbour list must be built before [`hits`](Self::hits).
    pub fn stale(&self) -> bool {
        !self.fresh
    }

    /// This evaluation's sort: `keys[i]` is the coordinate of id `i` along the sweep axis.
    #[inline(always)]
    pub fn sort(&mut self, keys: &[f64]) {
        let len = self.rank.len();
        let keys = &keys[..len];
        if self.pending == RECORD {
            self.settle();
        }
        // NOTE: the keys are recorded and checked for NaN in one pass (a fold rather than
        // `any`, so that both go four at a time, and no call to `memcpy`); a record with a
        // NaN is not counted, so it is never read.
        let at = self.pending * len;
        let mut nan = false;
        for (r, &k) in self.record[at..at + len].iter_mut().zip(keys) {
            *r = k;
            nan |= k.is_nan();
        }
        if nan {
            self.settle();
            self.insertion_sort(keys);
            return;
        }
        self.pending += 1;
    }

    /// Brings the order up to date with the recorded key vectors: one stable insertion sort by
    /// all of them, the latest deciding first.
    #[cold]
    fn settle(&mut self) {
        if self.pending == 0 {
            return;
        }
        let (n, len) = (self.order.len(), self.rank.len());
        let last = &self.record[(self.pending - 1) * len..self.pending * len];
        for (k, &i) in self.key.iter_mut().zip(&self.order) {
            *k = last[i];
        }
        // `b` (at sorted position `t`, key `kb`) goes before `a` (key `ka`): the latest key
        // decides unless it ties.
        let ahead = |sw: &Self, kb: f64, ka: f64, b: usize, a: usize| {
            kb < ka || (!(ka < kb) && sw.before(b, a))
        };
        for s in 1..n {
            let (cur, k) = (self.order[s], self.key[s]);
            if ahead(self, k, self.key[s - 1], cur, self.order[s - 1]) {
                let mut t = s;
                while t > 0 && ahead(self, k, self.key[t - 1], cur, self.order[t - 1]) {
                    self.order[t] = self.order[t - 1];
                    self.key[t] = self.key[t - 1];
                    self.rank[self.order[t]] = t;
                    t -= 1;
                }
                self.order[t] = cur;
                self.key[t] = k;
                self.rank[cur] = t;
            }
        }
        self.pending = 0;
    }

    /// True when id `a` comes before id `b` in the current evaluation's order.
    #[inline]
    fn before(&self, a: usize, b: usize) -> bool {
        let len = self.rank.len();
        for t in (0..self.pending).rev() {
            let k = &self.record[t * len..(t + 1) * len];
            if k[b] > k[a] {
                return true;
            }
            if k[a] > k[b] {
                return false;
            }
        }
        self.rank[a] < self.rank[b]
    }

    /// The reference's stable insertion sort by `keys` (indexed by id), on a settled order.
    fn insertion_sort(&mut self, keys: &[f64]) {
        let n = self.order.len();
        let (order, key) = (&mut self.order[..n], &mut self.key[..n]);
        for (k, &i) in key.iter_mut().zip(order.iter()) {
            *k = keys[i];
        }
        let rank = &mut self.rank;
        for s in 1..n {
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
    }

    /// Lists every pair of active particles within `T_r + skin`, by a sweep over the sorted
    /// order (after [`sort`](Self::sort) in this evaluation).
    #[cold]
    pub fn rebuild(&mut self, c: &SweepParams, pts: &impl Points, active: impl Fn(usize) -> bool) {
        self.settle();
        let (order, key) = (&self.order, &self.key);
        let n = order.len();
        let reach = c.list_cut.sqrt() * (1.0 + 1e-6);
        self.pairs.clear();
        let mut end = 0;
        for s in 0..n {
            end = end.max(s + 1);
            while end < n && key[end] - key[s] <= reach {
                end += 1;
            }
            let a = order[s];
            if !active(a) {
                continue;
            }
            let (ax, ay) = (pts.x(a), pts.y(a));
            for &b in &order[s + 1..end] {
                let (dx, dy) = (ax - pts.x(b), ay - pts.y(b));
                if dx * dx + dy * dy <= c.list_cut && active(b) {
                    self.pairs.push((a, b));
                }
            }
        }
        self.fresh = true;
    }

    /// The pairs that repel now, in an order that adds up to the reference's sums.
    #[inline(always)]
    pub fn hits(&mut self, c: &SweepParams, pts: &impl Points) -> &[Hit] {
        self.hits.clear();
        for &(a, b) in &self.pairs {
            let (dx, dy) = (pts.x(a) - pts.x(b), pts.y(a) - pts.y(b));
            let r2 = dx * dx + dy * dy;
            if r2 > c.cut {
                continue;
            }
            let r = r2.sqrt();
            let m = c.rep.magnitude(r);
            if m != 0.0 {
                let q = m / r;
                self.hits.push(Hit {
                    a,
                    b,
                    fx: dx * q,
                    fy: dy * q,
                });
            }
        }
        if self.hits.len() > 1 && self.shared() {
            self.order_hits();
        }
        &self.hits
    }

    /// The hits of the last [`hits`](Self::hits).
    #[inline]
    pub fn found(&self) -> &[Hit] {
        &self.hits
    }

    /// True when two hits share a particle.
    fn shared(&self) -> bool {
        let h = &self.hits;
        (1..h.len()).any(|j| {
            h[..j]
                .iter()
                .any(|e| e.a == h[j].a || e.a == h[j].b || e.b == h[j].a || e.b == h[j].b)
        })
    }

    /// Puts the hits in the reference's order: pair (s, u) of the sweep (s < u) in the order
    /// of s, then u.
    #[cold]
    fn order_hits(&mut self) {
        let mut hits = std::mem::take(&mut self.hits);
        // Which end is which only flips the sign of both the separation and the force,
        // exactly.
        for h in &mut hits {
            if self.before(h.b, h.a) {
                *h = Hit {
                    a: h.b,
                    b: h.a,
                    fx: -h.fx,
                    fy: -h.fy,
                };
            }
        }
        // An insertion sort: a handful of hits, and no allocation.
        for s in 1..hits.len() {
            let mut t = s;
            while t > 0 && self.hit_before(&hits[t], &hits[t - 1]) {
                hits.swap(t, t - 1);
                t -= 1;
            }
        }
        self.hits = hits;
    }

    /// True when hit `x` comes before hit `y` (both with `a` before `b`).
    fn hit_before(&self, x: &Hit, y: &Hit) -> bool {
        if x.a != y.a {
            self.before(x.a, y.a)
        } else {
            self.before(x.b, y.b)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The reference's sort of one evaluation: a stable insertion sort of `order` by
    /// `keys[id]`, moving an entry down while the one before it has a larger key (so a NaN
    /// key moves nothing and is passed by nothing).
    fn reference_sort(order: &mut [usize], keys: &[f64]) {
        for s in 1..order.len() {
            let cur = order[s];
            let mut t = s;
            while t > 0 && keys[order[t - 1]] > keys[cur] {
                order[t] = order[t - 1];
                t -= 1;
            }
            order[t] = cur;
        }
    }

    /// The lazily kept order equals the reference's sort run at every evaluation, over many
    /// evaluations (more than the record holds), with ties (keys on a coarse grid) and now and
    /// then a NaN key; `before` agrees with it at every evaluation.
    #[test]
    fn the_recorded_order_is_the_reference_s_order_at_every_evaluation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let ids: Vec<usize> = (0..10).map(|i| 2 * i + 1).collect();
        let len = 24;
        let mut sweep = Sweep::new(&ids, len);
        let mut want = ids.clone();
        let mut nans = 0;
        for step in 0..400 {
            let mut keys = vec![0.0; len];
            for &i in &ids {
                keys[i] = f64::from(rng.gen_range(0..6u8)) * 0.5;
            }
            if rng.gen_bool(0.05) {
                keys[ids[rng.gen_range(0..ids.len())]] = f64::NAN;
                nans += 1;
            }
            sweep.sort(&keys);
            reference_sort(&mut want, &keys);
            for (t, &a) in want.iter().enumerate() {
                for &b in &want[t + 1..] {
                    assert!(sweep.before(a, b), "step {step}: {a} before {b}");
                    assert!(!sweep.before(b, a), "step {step}: {b} after {a}");
                }
            }
            if step % 7 == 0 {
                let mut settled = sweep.clone();
                settled.settle();
                assert_eq!(settled.order, want, "step {step}");
            }
        }
        assert!(nans >= 10, "{nans} evaluations with a NaN key");
    }
}
