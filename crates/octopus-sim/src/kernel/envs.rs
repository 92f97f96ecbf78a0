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
#[cfg(target_arch = "x86_64")]
use super::lanes::Avx;
use super::lanes::{Lane, V4};
use super::repulsion::Scan;
use super::sweep::{Points, Sweep, SweepParams};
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
    avx2: bool,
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
    px: &'a [f64],
    py: &'a [f64],
    lane: usize,
}

impl Points for Lane1<'_> {
    #[inline(always)]
    fn x(&self, i: usize) -> f64 {
        self.px[LANES * i + self.lane]
    }
    #[inline(always)]
    fn y(&self, i: usize) -> f64 {
        self.py[LANES * i + self.lane]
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
            avx2: self.avx2,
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

    /// Writes `f(y)` into `dy` for the four arms of a group (both `[entry][lane]`), with the
    /// activations and food in `s`.
    pub fn derivative(&self, s: &mut Scratch, sweeps: &mut Sweeps, y: &[f64], dy: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the processor supports AVX2 (`avx2_available`, checked when the kernel
            // was compiled), which is all a function compiled with that feature requires.
            #[allow(unsafe_code)]
            unsafe {
                return self.derivative_avx2(s, sweeps, y, dy);
            }
        }
        self.evaluate::<V4>(s, sweeps, y, dy)
    }

    /// [`evaluate`](Self::evaluate) compiled for AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(unsafe_code)]
    unsafe fn derivative_avx2(
        &self,
        s: &mut Scratch,
        sweeps: &mut Sweeps,
        y: &[f64],
        dy: &mut [f64],
    ) {
        self.evaluate::<Avx>(s, sweeps, y, dy)
    }

    #[inline(always)]
    fn evaluate<L: Lane>(&self, s: &mut Scratch, sweeps: &mut Sweeps, y: &[f64], dy: &mut [f64]) {
        let layout = self.layout;
        let (c, n) = (layout.compartments, layout.particles());
        let g = at::<L>;
        // The base pair, per lane.
        let mut theta = [[0.0; 4]; 2];
        for (k, t) in theta.iter_mut().enumerate() {
            t.copy_from_slice(&y[LANES * k..LANES * k + LANES]);
        }
        for l in 0..LANES {
            let [pu, pl, vu, vl] = self.base.placement(theta[0][l], theta[1][l]);
            for (i, q, v) in [(layout.upper(0), pu, vu), (layout.lower(0), pl, vl)] {
                let at = LANES * i + l;
                (s.px[at], s.py[at], s.vx[at], s.vy[at]) = (q.x, q.y, v.x, v.y);
            }
        }
        // Every other particle from the state; repulsion's scan of the positions.
        for (k, &i) in self.slot_particle.iter().enumerate() {
            let from = LANES * (2 + 4 * k);
            let at = LANES * i;
            for (a, d) in [&mut s.px, &mut s.py, &mut s.vx, &mut s.vy]
                .into_iter()
                .zip(0..4)
            {
                L::load(y, from + LANES * d).store(a, at);
            }
        }
        let mut scan = Scan::<L>::new();
        if self.repulsion.is_some() {
            let one = [1.0; 4];
            for i in 0..n {
                let (bx, by) = (
                    s.built_x[LANES * i..LANES * i + 4]
                        .try_into()
                        .expect("four"),
                    s.built_y[LANES * i..LANES * i + 4]
                        .try_into()
                        .expect("four"),
                );
                scan.add(g(&s.px, i), g(&s.py, i), [bx, by, &one]);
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
                uxa: g(&s.px, ua),
                uya: g(&s.py, ua),
                uxb: g(&s.px, ub),
                uyb: g(&s.py, ub),
                lxa: g(&s.px, la),
                lya: g(&s.py, la),
                lxb: g(&s.px, lb),
                lyb: g(&s.py, lb),
                uvxa: g(&s.vx, ua),
                uvya: g(&s.vy, ua),
                uvxb: g(&s.vx, ub),
                uvyb: g(&s.vy, ub),
                lvxa: g(&s.vx, la),
                lvya: g(&s.vy, la),
                lvxb: g(&s.vx, lb),
                lvyb: g(&s.vy, lb),
            };
            let (side, tip) = if i < c {
                let k = &self.coeffs[i];
                let sp = splat3::<L>;
                let coeff = Coeff {
                    rest: sp(k.rest),
                    inv_rest: sp(k.inv_rest),
                    active: sp(k.active),
                    passive: sp(k.passive),
                    damping: sp(k.damping),
                    act: std::array::from_fn(|m| g(&s.act, 3 * i + m)),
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
            up[0].store(&mut s.fx, LANES * ua);
            up[1].store(&mut s.fy, LANES * ua);
            lo[0].store(&mut s.fx, LANES * la);
            lo[1].store(&mut s.fy, LANES * la);
        }

        // Food: its friction, starting from zero.
        let zero = L::splat(0.0);
        for k in 0..layout.food {
            let i = layout.food(k);
            let (vx, vy) = (g(&s.vx, i), g(&s.vy, i));
            let (fx, fy) = match self.food_friction {
                Some(nk) => {
                    let live = g(&s.food, k).nonzero();
                    let sp = L::splat(nk) * (vx * vx + vy * vy).sqrt();
                    (
                        (zero + vx * sp).or_zero(live),
                        (zero + vy * sp).or_zero(live),
                    )
                }
                None => (zero, zero),
            };
            fx.store(&mut s.fx, LANES * i);
            fy.store(&mut s.fy, LANES * i);
        }

        // Repulsion, lane by lane.
        if let Some(params) = &self.repulsion {
            let (along, worst) = scan.per_lane();
            for (l, sweep) in sweeps.iter_mut().enumerate() {
                let Some(sweep) = sweep else { continue };
                let from = if along[l] { &s.px } else { &s.py };
                for (k, key) in s.keys.iter_mut().enumerate() {
                    *key = from[LANES * k + l];
                }
                sweep.sort(&s.keys);
                let pts = Lane1 {
                    px: &s.px,
                    py: &s.py,
                    lane: l,
                };
                let arm = 2 * (c + 1);
                if sweep.stale() || worst[l] > params.moved {
                    let food = &s.food;
                    sweep.rebuild(params, &pts, |i| {
                        i < arm || food[LANES * (i - arm) + l] != 0.0
                    });
                    for i in 0..n {
                        s.built_x[LANES * i + l] = s.px[LANES * i + l];
                        s.built_y[LANES * i + l] = s.py[LANES * i + l];
                    }
                }
                for h in sweep.hits(params, &pts) {
                    s.fx[LANES * h.a + l] += h.fx;
                    s.fy[LANES * h.a + l] += h.fy;
                    s.fx[LANES * h.b + l] -= h.fx;
                    s.fy[LANES * h.b + l] -= h.fy;
                }
            }
        }

        // Weight and buoyancy.
        if let Some(w) = &self.weight {
            let sf = L::splat(w.surface);
            for i in 0..n {
                let (f, down) = (g(&s.fy, i), L::splat(w.down[i]));
                let wet = sf.gt(g(&s.py, i));
                let r = if w.separate {
                    let gr = f + down;
                    (gr + L::splat(w.up[i])).select(wet, gr)
                } else {
                    f.select(wet, f + down)
                };
                let r = match i.checked_sub(2 * (c + 1)) {
                    Some(k) => r.select(g(&s.food, k).nonzero(), f),
                    None => r,
                };
                r.store(&mut s.fy, LANES * i);
            }
        }

        // The derivative.
        dy[..LANES].copy_from_slice(&y[LANES..2 * LANES]);
        let (u0, l0) = (layout.upper(0), layout.lower(0));
        for l in 0..LANES {
            let (u, d) = (LANES * u0 + l, LANES * l0 + l);
            dy[LANES + l] = self.base.alpha(
                Vec2::new(s.px[u], s.py[u]),
                Vec2::new(s.fx[u], s.fy[u]),
                Vec2::new(s.fx[d], s.fy[d]),
                self.inv_mass[u0],
            );
        }
        for (k, &i) in self.slot_particle.iter().enumerate() {
            let to = LANES * (2 + 4 * k);
            let inv = L::splat(self.inv_mass[i]);
            let d = [
                g(&s.vx, i),
                g(&s.vy, i),
                g(&s.fx, i) * inv,
                g(&s.fy, i) * inv,
            ];
            let live = match i.checked_sub(2 * (c + 1)) {
                Some(k) => g(&s.food, k).nonzero(),
                None => valid,
            };
            for (j, v) in d.into_iter().enumerate() {
                v.or_zero(live).store(dy, to + LANES * j);
            }
        }
    }
}

/// The four lanes of particle (or component) `i` of a `[i][lane]` array.
// NOTE: functions, not closures: closures are not inlined into the AVX2 copy reliably.
#[inline(always)]
fn at<L: Lane>(a: &[f64], i: usize) -> L {
    L::load(a, LANES * i)
}

/// Each of three constants in every lane.
#[inline(always)]
fn splat3<L: Lane>(a: [f64; 3]) -> [L; 3] {
    [L::splat(a[0]), L::splat(a[1]), L::splat(a[2])]
}
