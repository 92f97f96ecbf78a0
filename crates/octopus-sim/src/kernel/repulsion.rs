//! Repulsion over the particle arrays of one arm (see [`crate::forces::repulsion`] and
//! [`super::sweep`]): the bounding box and the neighbour list's displacement check four
//! particles at a time, the sweep itself on the slots.

use super::lanes::Lane;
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

    /// Adds the repulsion of every active pair closer than the threshold; `active` is indexed
    /// like the arrays.
    #[inline(always)]
    pub fn apply<L: Lane>(&mut self, p: &mut Particles, active: &[bool]) {
        let pts = Slots {
            px: &p.px,
            py: &p.py,
        };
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
                    L::load(pts.px, i).select(valid, nan),
                    L::load(pts.py, i).select(valid, nan),
                );
                lo_x = x.min_into(lo_x);
                hi_x = x.max_into(hi_x);
                lo_y = y.min_into(lo_y);
                hi_y = y.max_into(hi_y);
                i += 4;
            }
        }
        let along_x = hi_x.max_lane() - lo_x.min_lane() >= hi_y.max_lane() - lo_y.min_lane();
        self.sweep.sort(along_x, &pts);
        if self.sweep.stale() || self.moved_too_far::<L>(p) {
            self.sweep.rebuild(&self.params, &pts, |i| active[i]);
            for range in p.sections() {
                self.built_x[range.clone()].copy_from_slice(&p.px[range.clone()]);
                self.built_y[range.clone()].copy_from_slice(&p.py[range]);
            }
        }
        let hits = self.sweep.hits(&self.params, &pts);
        let (fx, fy) = (&mut p.fx[..], &mut p.fy[..]);
        for h in hits {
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
        worst.max_lane() > self.params.moved
    }
}
