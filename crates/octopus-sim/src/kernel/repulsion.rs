//! Repulsion over the particle arrays of one arm (see [`crate::forces::repulsion`] and
//! [`super::sweep`]): the bounding box and the neighbour list's displacement check four
//! particles at a time, the sweep itself on the slots.

use super::lanes::{quads, Lane};
use super::sweep::{Points, Sweep, SweepParams};
use super::Particles;
use crate::forces::Repulsion;

/// Repulsion compiled for the particle arrays.
#[derive(Debug, Clone)]
pub(crate) struct SweepRepulsion {
    params: SweepParams,
    sweep: Sweep,
    /// The positions at the neighbour list's last build.
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    /// `1` at the particles' slots, `0` at padding.
    valid: Vec<f64>,
}

/// The particle arrays' positions, by slot.
struct Slots<'a> {
    px: &'a [f64],
    py: &'a [f64],
}

impl Points for Slots<'_> {
    #[inline(always)]
    fn x(&self, i: usize) -> f64 {
        self.px[i]
    }
    #[inline(always)]
    fn y(&self, i: usize) -> f64 {
        self.py[i]
    }
}

impl SweepRepulsion {
    /// The kernel of `t` for the particles at `slots` of arrays of length `len`, in the
    /// reference's numbering (a term set to examine all pairs is not compiled).
    pub fn compile(t: &Repulsion, slots: &[usize], len: usize) -> Option<Self> {
        t.broad_phase().then(|| SweepRepulsion {
            params: SweepParams::new(t),
            sweep: Sweep::new(slots, len),
            built_x: vec![0.0; len],
            built_y: vec![0.0; len],
            valid: {
                let mut v = vec![0.0; len];
                for &i in slots {
                    v[i] = 1.0;
                }
                v
            },
        })
    }

    /// The sort state and neighbour list (for a batch to take over).
    pub fn sweep(&self) -> &Sweep {
        &self.sweep
    }

    /// The constants.
    pub fn params(&self) -> &SweepParams {
        &self.params
    }

    /// Forgets the neighbour list (the active particles changed).
    pub fn invalidate(&mut self) {
        self.sweep.invalidate();
    }

    /// The positions at the list's last build and the slots' validity (`1` at a particle,
    /// `0` at padding), as `n` chunks of four, for a [`Scan`].
    #[inline(always)]
    pub fn scan_views(&self, n: usize) -> [&[[f64; 4]]; 3] {
        [
            quads(&self.built_x, n),
            quads(&self.built_y, n),
            quads(&self.valid, n),
        ]
    }

    /// Finds the pairs that repel at the particles' positions (scanning them first when `scan`
    /// is `None`), for [`add`](Self::add) to add: the pairs' forces depend on the positions
    /// only, so an evaluation finds them before the arm's own forces, and the latency of their
    /// `powf` runs alongside those (it was a twentieth of an evaluation, all of it waited for).
    #[inline(always)]
    pub fn find<L: Lane>(&mut self, p: &Particles, active: &[bool], scan: Option<&Scan<L>>) {
        let own;
        let scan = match scan {
            Some(scan) => scan,
            None => {
                let n = p.px.len() / 4;
                let (px, py) = (quads(&p.px, n), quads(&p.py, n));
                let [bx, by, valid] = self.scan_views(n);
                let mut s = Scan::<L>::new();
                for q in 0..n {
                    s.add(L::get(&px[q]), L::get(&py[q]), [&bx[q], &by[q], &valid[q]]);
                }
                own = s;
                &own
            }
        };
        let pts = Slots {
            px: &p.px,
            py: &p.py,
        };
        self.sweep.sort(if scan.along_x() { &p.px } else { &p.py });
        if self.sweep.stale() || scan.moved() > self.params.moved {
            self.sweep.rebuild(&self.params, &pts, |i| active[i]);
            self.built_x.copy_from_slice(&p.px);
            self.built_y.copy_from_slice(&p.py);
        }
        self.sweep.hits(&self.params, &pts);
    }

    /// Adds the forces of the pairs [`find`](Self::find) found last, in the reference's order.
    #[inline(always)]
    pub fn add(&self, p: &mut Particles) {
        let (fx, fy) = (&mut p.fx[..], &mut p.fy[..]);
        for h in self.sweep.found() {
            fx[h.a] += h.fx;
            fy[h.a] += h.fy;
            fx[h.b] -= h.fx;
            fy[h.b] -= h.fy;
        }
    }
}

/// The bounding box of every particle (min and max do not depend on the scan order), and how
/// far the farthest moved since the neighbour list was built, gathered four slots at a time.
///
/// NOTE: padding lanes are NaN for the box, which the minimum and maximum ignore; so is a NaN
/// coordinate, as `f64::min` and `f64::max` ignore it in the reference. Padding is unchanged
/// since the build; a NaN displacement is ignored too: a pair with a NaN coordinate repels
/// neither here nor in the reference.
#[derive(Clone, Copy)]
pub(crate) struct Scan<L> {
    lo_x: L,
    hi_x: L,
    lo_y: L,
    hi_y: L,
    worst: L,
}

impl<L: Lane> Scan<L> {
    /// Nothing scanned yet.
    #[inline(always)]
    pub fn new() -> Self {
        let inf = L::splat(f64::INFINITY);
        Scan {
            lo_x: inf,
            hi_x: -inf,
            lo_y: inf,
            hi_y: -inf,
            worst: L::splat(0.0),
        }
    }

    /// Adds four slots at `(x, y)`, with `[built x, built y, validity]` from
    /// [`SweepRepulsion::scan_views`].
    #[inline(always)]
    pub fn add(&mut self, x: L, y: L, b: [&[f64; 4]; 3]) {
        let (dx, dy) = (x - L::get(b[0]), y - L::get(b[1]));
        self.worst = (dx * dx + dy * dy).max_into(self.worst);
        let (m, nan) = (L::get(b[2]).nonzero(), L::splat(f64::NAN));
        let (x, y) = (x.select(m, nan), y.select(m, nan));
        self.lo_x = x.min_into(self.lo_x);
        self.hi_x = x.max_into(self.hi_x);
        self.lo_y = y.min_into(self.lo_y);
        self.hi_y = y.max_into(self.hi_y);
    }

    /// True when the spread along `x` is at least that along `y` (the reference's axis).
    #[inline(always)]
    fn along_x(&self) -> bool {
        self.hi_x.max_lane() - self.lo_x.min_lane() >= self.hi_y.max_lane() - self.lo_y.min_lane()
    }

    /// Per lane, when every lane is a different arm: whether the spread along `x` is at least
    /// that along `y`, and the largest squared displacement since the build.
    #[inline(always)]
    pub fn per_lane(&self) -> ([bool; 4], [f64; 4]) {
        #[inline(always)]
        fn get<L: Lane>(v: L) -> [f64; 4] {
            let mut a = [0.0; 4];
            v.put(&mut a);
            a
        }
        let (lx, hx, ly, hy) = (
            get(self.lo_x),
            get(self.hi_x),
            get(self.lo_y),
            get(self.hi_y),
        );
        (
            std::array::from_fn(|k| hx[k] - lx[k] >= hy[k] - ly[k]),
            get(self.worst),
        )
    }

    /// The largest squared displacement since the build.
    #[inline(always)]
    fn moved(&self) -> f64 {
        self.worst.max_lane()
    }
}
