//! The state of one arm's repulsion (see [`crate::forces::repulsion`]), whatever the layout of
//! its particle arrays: the reference's sort-and-sweep order, a neighbour list, and the pairs
//! that repel in one evaluation, in the order the reference adds them.
//!
//! The reference sorts the particles along the axis of larger spread at every evaluation and
//! adds each pair closer than `T_r` in the order of that sweep. Here the sort is the same (it is
//! state: ties keep the previous evaluation's order), but the pairs are found in a neighbour
//! list: every pair of active particles within `T_r + skin`, rebuilt once some particle has
//! moved more than half the skin since the last build (the caller checks that, in its own
//! layout), or when the active particles change. No pair can come within `T_r` unseen. Which
//! pairs repel does not depend on how they are found (the reference's `1e-12` margins put any
//! pair with `r² ≤ T_r²(1 + 1e-12)` inside its sweep window), and the few that do are then
//! ordered as the reference's sweep meets them.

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

/// One arm's sweep order, neighbour list and hits.
#[derive(Debug, Clone)]
pub(crate) struct Sweep {
    /// Ids sorted along the sweep axis, as the reference keeps them between evaluations.
    order: Vec<usize>,
    /// The sweep coordinate per sorted position.
    key: Vec<f64>,
    /// Sorted position of each id (kept up to date by the sort).
    rank: Vec<usize>,
    /// Neighbour list: pairs of active ids within `T_r + skin` at the last build.
    pairs: Vec<(usize, usize)>,
    fresh: bool,
    hits: Vec<Hit>,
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
            pairs: Vec::with_capacity(16 * n),
            fresh: false,
            hits: Vec::with_capacity(16 * n),
        }
    }

    /// The same sweep with every id `i` renamed `map(i)` (below `len`); the order is kept.
    pub fn renamed(&self, len: usize, map: impl Fn(usize) -> usize) -> Self {
        let order: Vec<usize> = self.order.iter().map(|&i| map(i)).collect();
        let mut s = Sweep::new(&order, len);
        s.key.copy_from_slice(&self.key);
        s
    }

    /// The ids in their current sweep order.
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// Forgets the neighbour list (the active particles changed).
    pub fn invalidate(&mut self) {
        self.fresh = false;
    }

    /// True when the neighbour list must be built before [`hits`](Self::hits).
    pub fn stale(&self) -> bool {
        !self.fresh
    }

    /// The reference's stable insertion sort by `x` or `y` (usually nothing moves).
    #[inline(always)]
    pub fn sort(&mut self, along_x: bool, pts: &impl Points) {
        let n = self.order.len();
        let (order, key) = (&mut self.order[..n], &mut self.key[..n]);
        if along_x {
            for (k, &i) in key.iter_mut().zip(order.iter()) {
                *k = pts.x(i);
            }
        } else {
            for (k, &i) in key.iter_mut().zip(order.iter()) {
                *k = pts.y(i);
            }
        }
        if !key.windows(2).any(|w| w[0] > w[1]) {
            return;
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

    /// The pairs that repel now, in the order the reference adds them.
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
        if self.hits.len() > 1 {
            // The reference adds pair (s, u) of the sweep (s < u) in the order of s, then u.
            // Which end is which only flips the sign of both the separation and the force,
            // exactly.
            let rank = &self.rank;
            for h in &mut self.hits {
                if rank[h.a] > rank[h.b] {
                    *h = Hit {
                        a: h.b,
                        b: h.a,
                        fx: -h.fx,
                        fy: -h.fy,
                    };
                }
            }
            self.hits.sort_unstable_by_key(|h| (rank[h.a], rank[h.b]));
        }
        &self.hits
    }
}
