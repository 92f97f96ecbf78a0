//! The compiled terms of one scene evaluated for four arms at once: lane `l` of every value is
//! arm `l`'s, so the lanes are busy whatever the arm's length, and the arrays are walked once
//! for all four.
//!
//! A group's state is the observation's layout with the four arms' values side by side: entry
//! `k` of arm `l` is at `4k + l`. Every lane goes through the operations the one-arm kernels
//! apply to that arm (the arithmetic of [`super::compartment`], the same order of additions
//! into each force), so each arm's results are the bits it gets alone. What does not vectorise
//! across arms runs per lane: the base pair's `sin`, `cos` and `atan2`, and repulsion's sort and
//! pairs, each arm with its own [`Sweep`] state.

use super::compartment::{compartment, node, Coeff, Corners, Side, Terms, Tip};
use super::lanes::{quads, quads_mut, Lane};
use super::repulsion::Scan;
use super::simd::{simd_method, Simd};
use super::sweep::{Points, Sweep, SweepParams};
use super::vector::CoordinateRun;
use super::ArmKernel;
use crate::bodies::Layout;
use crate::forces::Base;
use crate::math::Vec2;

/// Arms per group.
pub(crate) const LANES: usize = 4;

/// The per-particle constants of weight and buoyancy.
#[derive(Debug, Clone)]
struct Weight {
    down: Vec<f64>,
    up: Vec<f64>,
    surface: f64,
    separate: bool,
}

/// One scene's terms for groups of four arms.
#[derive(Debug, Clone)]
pub(crate) struct EnvsKernel {
    layout: Layout,
    base: Base,
    terms: Terms,
    /// Per compartment, activations zero.
    coeffs: Vec<Coeff<f64>>,
    food_friction: Option<f64>,
    repulsion: Option<SweepParams>,
    weight: Option<Weight>,
    /// Per particle (the reference's numbering).
    inv_mass: Vec<f64>,
    /// The particle of each state slot.
    slot_particle: Vec<usize>,
    /// The copy of the kernels that runs (the single kernel's).
    simd: Simd,
    /// The coordinates of the four-arm state (entry `k` of lane `l` at `4k + l`): `θ`'s four
    /// lanes, and `(x, y)` of every slot's.
    runs: [CoordinateRun; 2],
}

/// Per-group scratch: the particle arrays `[particle][lane]`, the activations `[component]
/// [lane]`, which food each lane still has, and repulsion's build positions.
#[derive(Debug, Clone)]
pub(crate) struct Scratch {
    px: Vec<f64>,
    py: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    built_x: Vec<f64>,
    built_y: Vec<f64>,
    /// `[component][lane]`.
    pub act: Vec<f64>,
    /// `1` where lane `l` still has food `k`, at `4k + l`.
    pub food: Vec<f64>,
    /// One lane's sweep keys, by particle.
    keys: Vec<f64>,
}

/// The lanes' repulsion states; `None` for a lane whose result is not kept, whose sort state
/// must not move.
pub(crate) type Sweeps<'a> = [Option<&'a mut Sweep>; LANES];

/// One lane of the particle arrays.
struct Lane1<'a> {
    px: &'a [[f64; 4]],
    py: &'a [[f64; 4]],
    lane: usize,
}

impl Points for Lane1<'_> {
    #[inline(always)]
    fn x(&self, i: usize) -> f64 {
        self.px[i][self.lane]
    }
    #[inline(always)]
    fn y(&self, i: usize) -> f64 {
        self.py[i][self.lane]
    }
}

impl ArmKernel {
    /// The same terms for groups of four arms, with `base` and `layout` of the scene.
    pub fn for_envs(&self, base: &Base, layout: Layout) -> EnvsKernel {
        let n = layout.particles();
        let slot = |i: usize| self.p.slot(i);
        EnvsKernel {
            layout,
            base: *base,
            terms: self.ladder.terms(),
            coeffs: (0..layout.compartments)
                .map(|i| self.ladder.coefficients(i))
                .collect(),
            food_friction: self.food_friction,
            repulsion: self.repulsion.as_ref().map(|r| r.params().clone()),
            weight: self.weight.as_ref().map(|w| Weight {
                down: (0..n).map(|i| w.down[slot(i)]).collect(),
                up: (0..n).map(|i| w.up[slot(i)]).collect(),
                surface: w.surface,
                separate: w.separate,
            }),
            inv_mass: (0..n).map(|i| self.inv_mass[slot(i)]).collect(),
            slot_particle: layout.slot_particles(),
            simd: self.simd,
            runs: [
                CoordinateRun::block(0, LANES, LANES),
                CoordinateRun {
                    start: 2 * LANES,
                    len: 2 * LANES,
                    period: 4 * LANES,
                    count: (layout.state_len() - 2) / 4,
                    offset: 2 * LANES,
                },
            ],
        }
    }

    /// A fresh repulsion state for one arm of a group (numbered like the reference), or the
    /// state this kernel has now, renamed (so that a group takes over an env's sort order).
    pub fn sweep_for_envs(&self) -> Option<Sweep> {
        let n = self.p.px.len();
        let layout_n = 2 * (self.p.c + 1) + self.p.food;
        let back: Vec<usize> = {
            let mut b = vec![usize::MAX; n];
            for i in 0..layout_n {
                b[self.p.slot(i)] = i;
            }
            b
        };
        self.repulsion
            .as_ref()
            .map(|r| r.sweep().renamed(layout_n, |s| back[s]))
    }
}

impl EnvsKernel {
    /// Scratch for one group.
    pub fn scratch(&self) -> Scratch {
        let n = LANES * self.layout.particles();
        let z = vec![0.0; n];
        Scratch {
            px: z.clone(),
            py: z.clone(),
            vx: z.clone(),
            vy: z.clone(),
            fx: z.clone(),
            fy: z.clone(),
            built_x: z.clone(),
            built_y: z,
            act: vec![0.0; LANES * 3 * self.layout.compartments],
            food: vec![1.0; LANES * self.layout.food],
            keys: vec![0.0; self.layout.particles()],
        }
    }

    /// The coordinates of the four-arm state, as runs (see
    /// [`OdeSystem::coordinate_runs`](crate::integrators::OdeSystem::coordinate_runs)).
    pub fn coordinates(&self) -> &[CoordinateRun] {
        &self.runs
    }

    simd_method! {
        /// Writes `f(y)` into `dy` for the four arms of a group (both `[entry][lane]`), with
        /// the activations and food in `s`.
        pub fn derivative(&self, s: &mut Scratch, sweeps: &mut Sweeps, y: &[f64], dy: &mut [f64])
            => evaluate, copies derivative_avx2, derivative_avx512
    }

    #[inline(always)]
    fn evaluate<L: Lane>(&self, s: &mut Scratch, sweeps: &mut Sweeps, y: &[f64], dy: &mut [f64]) {
        let layout = self.layout;
        let (c, n, f) = (layout.compartments, layout.particles(), layout.food);
        let arm = 2 * (c + 1);
        // NOTE: every array is viewed as chunks of four lanes (one particle, or one entry,
        // of the four arms), so that indexing is one bounds check and no address reloads.
        let d = layout.state_len();
        let (y4, dy4) = (quads(y, d), quads_mut(dy, d));
        let (px, py) = (quads_mut(&mut s.px, n), quads_mut(&mut s.py, n));
        let (vx, vy) = (quads_mut(&mut s.vx, n), quads_mut(&mut s.vy, n));
        let (fx, fy) = (quads_mut(&mut s.fx, n), quads_mut(&mut s.fy, n));
        let (bx, by) = (quads_mut(&mut s.built_x, n), quads_mut(&mut s.built_y, n));
        let (act, food) = (quads(&s.act, 3 * c), quads(&s.food, f));
        let g = L::get;

        // The base pair, per lane.
        let (u0, l0) = (layout.upper(0), layout.lower(0));
        for l in 0..LANES {
            let [pu, pl, vu, vl] = self.base.placement(y4[0][l], y4[1][l]);
            (px[u0][l], py[u0][l], vx[u0][l], vy[u0][l]) = (pu.x, pu.y, vu.x, vu.y);
            (px[l0][l], py[l0][l], vx[l0][l], vy[l0][l]) = (pl.x, pl.y, vl.x, vl.y);
        }
        // Every other particle from the state.
        for (k, &i) in self.slot_particle.iter().enumerate() {
            let e = 2 + 4 * k;
            px[i] = y4[e];
            py[i] = y4[e + 1];
            vx[i] = y4[e + 2];
            vy[i] = y4[e + 3];
        }
        // Repulsion's scan of the positions (every lane an arm of its own).
        let mut scan = Scan::<L>::new();
        if self.repulsion.is_some() {
            let one = [1.0; 4];
            for i in 0..n {
                scan.add(g(&px[i]), g(&py[i]), [&bx[i], &by[i], &one]);
            }
        }

        // The ladder, one compartment of the four arms at a time.
        let t = self.terms;
        let valid = L::below(0, LANES);
        let mut prev = Tip::<L>::zero();
        for i in 0..=c {
            let (ua, la) = (layout.upper(i), layout.lower(i));
            let (ub, lb) = if i < c {
                (layout.upper(i + 1), layout.lower(i + 1))
            } else {
                (ua, la)
            };
            let corners = Corners {
                uxa: g(&px[ua]),
                uya: g(&py[ua]),
                uxb: g(&px[ub]),
                uyb: g(&py[ub]),
                lxa: g(&px[la]),
                lya: g(&py[la]),
                lxb: g(&px[lb]),
                lyb: g(&py[lb]),
                uvxa: g(&vx[ua]),
                uvya: g(&vy[ua]),
                uvxb: g(&vx[ub]),
                uvyb: g(&vy[ub]),
                lvxa: g(&vx[la]),
                lvya: g(&vy[la]),
                lvxb: g(&vx[lb]),
                lvyb: g(&vy[lb]),
            };
            let (side, tip) = if i < c {
                let k = &self.coeffs[i];
                let coeff = Coeff {
                    rest: splat3(k.rest),
                    inv_rest: splat3(k.inv_rest),
                    active: splat3(k.active),
                    passive: splat3(k.passive),
                    damping: splat3(k.damping),
                    act: [g(&act[3 * i]), g(&act[3 * i + 1]), g(&act[3 * i + 2])],
                    desired: L::splat(k.desired),
                };
                compartment(&t, &coeff, &corners, valid)
            } else {
                (Side::zero(), Tip::zero())
            };
            let uv = [corners.uvxa, corners.uvya];
            let lv = [corners.lvxa, corners.lvya];
            let [up, lo] = node(&t, &prev, &side, uv, lv);
            prev = tip;
            up[0].put(&mut fx[ua]);
            up[1].put(&mut fy[ua]);
            lo[0].put(&mut fx[la]);
            lo[1].put(&mut fy[la]);
        }

        // Food: its friction, starting from zero.
        let zero = L::splat(0.0);
        for (k, live) in food.iter().enumerate() {
            let i = arm + k;
            let (fvx, fvy) = (g(&vx[i]), g(&vy[i]));
            let (ffx, ffy) = match self.food_friction {
                Some(nk) => {
                    let live = g(live).nonzero();
                    let sp = L::splat(nk) * (fvx * fvx + fvy * fvy).sqrt();
                    (
                        (zero + fvx * sp).or_zero(live),
                        (zero + fvy * sp).or_zero(live),
                    )
                }
                None => (zero, zero),
            };
            ffx.put(&mut fx[i]);
            ffy.put(&mut fy[i]);
        }

        // Repulsion, lane by lane.
        if let Some(params) = &self.repulsion {
            let (along, worst) = scan.per_lane();
            for (l, sweep) in sweeps.iter_mut().enumerate() {
                let Some(sweep) = sweep else { continue };
                let from: &[[f64; 4]] = if along[l] { px } else { py };
                for (key, p) in s.keys.iter_mut().zip(from) {
                    *key = p[l];
                }
                sweep.sort(&s.keys);
                let pts = Lane1 { px, py, lane: l };
                if sweep.stale() || worst[l] > params.moved {
                    sweep.rebuild(params, &pts, |i| i < arm || food[i - arm][l] != 0.0);
                    for i in 0..n {
                        (bx[i][l], by[i][l]) = (px[i][l], py[i][l]);
                    }
                }
                for h in sweep.hits(params, &pts) {
                    fx[h.a][l] += h.fx;
                    fy[h.a][l] += h.fy;
                    fx[h.b][l] -= h.fx;
                    fy[h.b][l] -= h.fy;
                }
            }
        }

        // Weight and buoyancy.
        if let Some(w) = &self.weight {
            let sf = L::splat(w.surface);
            for i in 0..n {
                let (fi, down) = (g(&fy[i]), L::splat(w.down[i]));
                let wet = sf.gt(g(&py[i]));
                let r = if w.separate {
                    let gr = fi + down;
                    (gr + L::splat(w.up[i])).select(wet, gr)
                } else {
                    fi.select(wet, fi + down)
                };
                let r = if i < arm {
                    r
                } else {
                    r.select(g(&food[i - arm]).nonzero(), fi)
                };
                r.put(&mut fy[i]);
            }
        }

        // The derivative.
        dy4[0] = y4[1];
        for l in 0..LANES {
            dy4[1][l] = self.base.alpha(
                Vec2::new(px[u0][l], py[u0][l]),
                Vec2::new(fx[u0][l], fy[u0][l]),
                Vec2::new(fx[l0][l], fy[l0][l]),
                self.inv_mass[u0],
            );
        }
        for (k, &i) in self.slot_particle.iter().enumerate() {
            let e = 2 + 4 * k;
            let inv = L::splat(self.inv_mass[i]);
            let rates = [g(&vx[i]), g(&vy[i]), g(&fx[i]) * inv, g(&fy[i]) * inv];
            if i < arm {
                for (j, v) in rates.into_iter().enumerate() {
                    v.put(&mut dy4[e + j]);
                }
            } else {
                let live = g(&food[i - arm]).nonzero();
                for (j, v) in rates.into_iter().enumerate() {
                    v.or_zero(live).put(&mut dy4[e + j]);
                }
            }
        }
    }
}

/// Each of three constants in every lane.
// NOTE: a function, not a closure: closures are not inlined into the AVX2 copy reliably.
#[inline(always)]
fn splat3<L: Lane>(a: [f64; 3]) -> [L; 3] {
    [L::splat(a[0]), L::splat(a[1]), L::splat(a[2])]
}
