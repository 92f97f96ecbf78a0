//! The fast evaluation of a scene's forces: the assembled force terms compiled into kernels
//! over padded struct-of-arrays particle data, specialised to the arm's ladder of node pairs.
//!
//! The terms in [`crate::forces`] work one item at a time on [`Bodies`] and stay the reference.
//! The kernels compute the same expressions, operation for operation, but four compartments or
//! nodes at a time (eight in the ladder of the AVX-512 copy, [`simd`]) on contiguous arrays,
//! and add the forces on each particle *in the order the reference adds them*, so the results
//! are bit for bit the reference's (the `golden` test pins the default trajectories, the
//! `pruning` test compares evaluations). One evaluation:
//!
//! 1. load: the base pair from `(θ, ω)`, every other particle from the state;
//! 2. [`ladder`]: pressure, muscles and friction of the arm, summed per node in the
//!    reference's order; friction of the food;
//! 3. repulsion (the reference's pairs, in the order of its sort-and-sweep), then gravity and
//!    buoyancy;
//! 4. the derivative: velocities, and forces times reciprocal masses.
//!
//! Arrays hold the upper nodes at `0..=C`, the lower nodes at `S..=S+C` and the food from
//! `2S`, where the section length `S` leaves room for whole chunks of four. A scene whose terms
//! do not have the ladder shape (terms edited by hand, say) is not compiled, and
//! [`Dynamics`](crate::dynamics::Dynamics) evaluates the reference terms instead.
//!
//! The kernels are compiled three times, for plain x86-64, for AVX2 and for AVX2 with
//! AVX-512's registers, and the widest the processor has runs ([`simd`]: the compiler packs
//! divisions only when targeting AVX2, and spills less with AVX-512's 32 registers). All give
//! the same bits.
//!
//! # How to add a term
//! A new term first works without the kernels: an arm `ForceTerm::<Name>(_) => return None`
//! in [`ArmKernel::compile`] leaves a scene with the term uncompiled, and it runs on the
//! reference terms (see `forces` for the term's own file and registration). To make it fast:
//! 1. give it a [`Stage`] (in `forces/mod.rs`, at its place in the application order) and
//!    return it from `ForceTerm::stage`;
//! 2. write its lane code: on the ladder (`ladder.rs`, for terms of compartments and node
//!    pairs, adding into each node's sum where the reference adds) or a kernel file of its
//!    own like `repulsion.rs` and `weight.rs`, with the reference's operations in the
//!    reference's order, and call it from the evaluation at its stage;
//! 3. take it in `compile`'s `match` (the term's data into the kernel's arrays);
//! 4. pin it: `tests/pruning.rs` compares compiled and reference evaluations bit for bit,
//!    and `tests/golden.rs` the trajectories.

mod arrays;
mod compartment;
pub(crate) mod envs;
mod ladder;
mod lanes;
mod repulsion;
pub(crate) mod simd;
mod sweep;
pub(crate) use sweep::Sweep;
pub(crate) mod vector;
mod weight;

use crate::bodies::Layout;
use crate::forces::{Base, ForceTerm, Stage};
use crate::math::Vec2;
use vector::CoordinateRun;

use ladder::Ladder;
use lanes::Lane;
use repulsion::{Scan, SweepRepulsion};
use simd::{simd_method, Simd};
use weight::Weight;

/// Positions, velocities and accumulated forces of every particle, as padded arrays: upper
/// nodes at `0..=c`, lower nodes at `stride..=stride + c`, food from `2 stride`.
#[derive(Debug, Clone)]
pub(crate) struct Particles {
    pub px: Vec<f64>,
    pub py: Vec<f64>,
    pub vx: Vec<f64>,
    pub vy: Vec<f64>,
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    /// Compartments `C`.
    pub c: usize,
    /// Section length `S`.
    pub stride: usize,
    /// Food pieces.
    pub food: usize,
}

impl Particles {
    fn new(c: usize, food: usize) -> Self {
        let (stride, n) = Self::lengths(c, food);
        let z = vec![0.0; n];
        Particles {
            px: z.clone(),
            py: z.clone(),
            vx: z.clone(),
            vy: z.clone(),
            fx: z.clone(),
            fy: z,
            c,
            stride,
            food,
        }
    }

    /// The section length and the array length for `c` compartments and `food` pieces.
    pub fn lengths(c: usize, food: usize) -> (usize, usize) {
        // A section holds whole chunks of four nodes. The ladder's chunks also read each
        // section shifted by one node (node j + 1 beside node j), one slot past the section's
        // end: the next section's first slot (or the padding after the lower section), which
        // only lanes past the last compartment see, and those lanes are masked.
        let stride = 4 * (c + 1).div_ceil(4);
        // The food section is padded too, for whole chunks of four, and is long enough for
        // the lower section's shifted view to read its last chunk: one chunk of four, or two
        // when the ladder's chunks of eight end four slots past the section.
        let wide = 8 * (c + 1).div_ceil(8);
        let reach = (wide + 1 - stride).div_ceil(4);
        (stride, 2 * stride + 4 * food.div_ceil(4).max(reach))
    }

    /// Array index of reference particle `i` (`[U_0..U_C, L_0..L_C, food..]`).
    pub fn slot(&self, i: usize) -> usize {
        let side = self.c + 1;
        match i {
            i if i < side => i,
            i if i < 2 * side => self.stride + i - side,
            i => 2 * self.stride + i - 2 * side,
        }
    }

    /// Array indices of the food.
    pub fn food_range(&self) -> std::ops::Range<usize> {
        2 * self.stride..2 * self.stride + self.food
    }
}

/// The compiled force terms of one scene, in the reference order: pressure, muscles, friction,
/// repulsion, gravity and buoyancy.
#[derive(Debug, Clone)]
pub(crate) struct ArmKernel {
    p: Particles,
    inv_mass: Vec<f64>,
    /// `active` of the food, indexed like the arrays.
    active: Vec<bool>,
    /// `1` where a slot's particle moves by its own dynamics (arm nodes but the base pair,
    /// uneaten food), `0` at the base pair, eaten food and padding.
    moving: Vec<f64>,
    ladder: Ladder,
    /// `−k` of the food's friction (isotropic under either law).
    food_friction: Option<f64>,
    repulsion: Option<SweepRepulsion>,
    weight: Option<Weight>,
    /// The copy of the kernels that runs ([`Simd::selected`] when compiled).
    simd: Simd,
    /// The coordinates of the kernel's own state layout (`θ`, then every position array).
    runs: [CoordinateRun; 2],
}

impl ArmKernel {
    /// Compiles `terms` (as [`Dynamics::new`](crate::dynamics::Dynamics::new) assembles them),
    /// or `None` when they do not have the ladder shape and order.
    pub fn compile(layout: Layout, terms: &[ForceTerm], mass: &[f64]) -> Option<Self> {
        let c = layout.compartments;
        let n = layout.particles();
        if mass.len() != n || c == 0 {
            return None;
        }
        let p = Particles::new(c, layout.food);
        let len = p.px.len();
        // Padding lanes get a unit mass, so that every lane stays finite.
        let mut padded = vec![1.0; len];
        for (i, m) in mass.iter().enumerate() {
            padded[p.slot(i)] = *m;
        }
        let slots: Vec<usize> = (0..n).map(|i| p.slot(i)).collect();
        let mut k = ArmKernel {
            inv_mass: padded.iter().map(|m| 1.0 / m).collect(),
            active: vec![true; len],
            moving: {
                let mut m = vec![0.0; len];
                for &i in &slots {
                    m[i] = 1.0;
                }
                m[0] = 0.0;
                m[p.stride] = 0.0;
                m
            },
            ladder: Ladder::new(c),
            food_friction: None,
            repulsion: None,
            weight: None,
            simd: Simd::selected(),
            runs: [
                CoordinateRun::block(0, 1, 1),
                CoordinateRun::block(2, 2 * len, 2 * len),
            ],
            p,
        };
        // Each stage may appear once, in the order of `Stage` (each term says its stage).
        let mut last: Option<Stage> = None;
        let mut i = 0;
        while i < terms.len() {
            let next = terms.get(i + 1);
            let used = match &terms[i] {
                ForceTerm::Pressure(t) => {
                    k.ladder.set_pressure(&layout, t)?;
                    1
                }
                ForceTerm::Muscles(t) => {
                    k.ladder.set_muscles(&layout, t)?;
                    1
                }
                ForceTerm::IsotropicFriction(t) => {
                    t.particles.iter().copied().eq(0..n).then_some(())?;
                    k.ladder.set_isotropic(t.k);
                    k.food_friction = Some(-t.k);
                    1
                }
                ForceTerm::AnisotropicFriction(t) => {
                    k.ladder.set_friction(&layout, t)?;
                    let food = (0..layout.food).map(|f| layout.food(f));
                    t.food.iter().copied().eq(food).then_some(())?;
                    k.food_friction = Some(-t.k_n);
                    1
                }
                ForceTerm::Repulsion(t) => {
                    k.repulsion = Some(SweepRepulsion::compile(t, &slots, len)?);
                    1
                }
                ForceTerm::Weight(t) => {
                    k.weight = Some(Weight::net(t, &padded));
                    1
                }
                ForceTerm::Gravity(g) => match next {
                    Some(ForceTerm::Buoyancy(b)) if b.g == g.g => {
                        k.weight = Some(Weight::separate(b, &padded));
                        2
                    }
                    _ => return None,
                },
                ForceTerm::Buoyancy(_) => return None,
            };
            let stage = terms[i].stage();
            if last.is_some_and(|l| stage <= l) {
                return None;
            }
            last = Some(stage);
            i += used;
        }
        Some(k)
    }

    simd_method! {
        /// Writes `f(y)` into `dy`; `active` (indexed like the reference's particles) says
        /// which food has not been eaten.
        pub fn derivative(
            &mut self,
            base: &Base,
            active: &[bool],
            activation: &[f64],
            y: &[f64],
            dy: &mut [f64],
        ) => evaluate, copies derivative_avx2, derivative_avx512
    }

    /// Runs the copy of the kernels `simd`, or the widest the processor has below it (for
    /// tests).
    #[cfg(test)]
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd.min(Simd::supported());
    }

    #[inline(always)]
    fn evaluate<L: Lane>(
        &mut self,
        base: &Base,
        active: &[bool],
        activation: &[f64],
        y: &[f64],
        dy: &mut [f64],
    ) {
        self.load::<L>(base, active, y);
        self.ladder.set_activation(activation);
        self.forces::<L>(None);
        let p = &self.p;
        let (u0, l0) = (0, p.stride);
        dy[0] = y[1];
        dy[1] = base.alpha(
            Vec2::new(p.px[u0], p.py[u0]),
            Vec2::new(p.fx[u0], p.fy[u0]),
            Vec2::new(p.fx[l0], p.fy[l0]),
            self.inv_mass[u0],
        );
        // Slots 0..C hold U_1..U_C, slots C..2C hold L_1..L_C, then the food.
        let c = p.c;
        let yf = &y[2 + 8 * c..];
        let (du, rest) = dy[2..].split_at_mut(4 * c);
        let (dl, df) = rest.split_at_mut(4 * c);
        let (im, s) = (&self.inv_mass, p.stride);
        write::<L>(
            du,
            [&p.vx[1..], &p.vy[1..], &p.fx[1..], &p.fy[1..], &im[1..]],
        );
        let l = s + 1;
        write::<L>(
            dl,
            [&p.vx[l..], &p.vy[l..], &p.fx[l..], &p.fy[l..], &im[l..]],
        );
        // Food (eaten food does not move).
        let f = p.food_range().start;
        for (k, (d, q)) in df.chunks_exact_mut(4).zip(yf.chunks_exact(4)).enumerate() {
            let i = f + k;
            if self.active[i] {
                d.copy_from_slice(&[q[2], q[3], p.fx[i] * im[i], p.fy[i] * im[i]]);
            } else {
                d.fill(0.0);
            }
        }
    }

    /// Places the base from `(θ, ω)` and copies every other particle out of the state.
    #[inline(always)]
    fn load<L: Lane>(&mut self, base: &Base, active: &[bool], y: &[f64]) {
        let p = &mut self.p;
        let (c, s) = (p.c, p.stride);
        let [pu, pl, vu, vl] = base.placement(y[0], y[1]);
        for (i, q, v) in [(0, pu, vu), (s, pl, vl)] {
            p.px[i] = q.x;
            p.py[i] = q.y;
            p.vx[i] = v.x;
            p.vy[i] = v.y;
        }
        let (yu, rest) = y[2..].split_at(4 * c);
        let (yl, yf) = rest.split_at(4 * c);
        read::<L>(
            yu,
            [
                &mut p.px[1..],
                &mut p.py[1..],
                &mut p.vx[1..],
                &mut p.vy[1..],
            ],
        );
        read::<L>(
            yl,
            [
                &mut p.px[s + 1..],
                &mut p.py[s + 1..],
                &mut p.vx[s + 1..],
                &mut p.vy[s + 1..],
            ],
        );
        let f = p.food_range().start;
        for (k, q) in yf.chunks_exact(4).enumerate() {
            (p.px[f + k], p.py[f + k], p.vx[f + k], p.vy[f + k]) = (q[0], q[1], q[2], q[3]);
        }
        self.take_active(active);
    }

    /// Copies the food's `active` flags (indexed like the reference's particles); when they
    /// changed, the neighbour list and the moving slots follow.
    #[inline(always)]
    fn take_active(&mut self, active: &[bool]) {
        let (c, f) = (self.p.c, self.p.food_range());
        let mut changed = false;
        for (a, b) in self.active[f.clone()]
            .iter_mut()
            .zip(&active[2 * (c + 1)..])
        {
            changed |= *a != *b;
            *a = *b;
        }
        if changed {
            if let Some(r) = &mut self.repulsion {
                r.invalidate();
            }
            for i in f {
                self.moving[i] = if self.active[i] { 1.0 } else { 0.0 };
            }
        }
    }

    /// Every compiled term, in the reference order.
    #[inline(always)]
    fn forces<L: Lane>(&mut self, scan: Option<&Scan<L>>) {
        let p = &mut self.p;
        if let Some(t) = &mut self.repulsion {
            t.find::<L>(p, &self.active, scan);
        }
        self.ladder.run::<L::Ladder>(p);
        // Food: its friction, starting from zero.
        for i in p.food_range() {
            let (vx, vy) = (p.vx[i], p.vy[i]);
            (p.fx[i], p.fy[i]) = match self.food_friction {
                Some(nk) if self.active[i] => {
                    let s = nk * (vx * vx + vy * vy).sqrt();
                    (0.0 + vx * s, 0.0 + vy * s)
                }
                _ => (0.0, 0.0),
            };
        }
        if let Some(t) = &self.repulsion {
            t.add(p);
        }
        if let Some(t) = &self.weight {
            t.apply::<L>(p, &self.active);
        }
    }
}

/// Copies `(x, y, vx, vy)` slots into the four arrays `to`, four slots at a time.
#[inline(always)]
fn read<L: Lane>(slots: &[f64], to: [&mut [f64]; 4]) {
    let [x, y, vx, vy] = to;
    let (groups, rest) = slots.as_chunks::<16>();
    for (g, q) in groups.iter().enumerate() {
        let (rows, _) = q.as_chunks::<4>();
        let rows = [
            L::get(&rows[0]),
            L::get(&rows[1]),
            L::get(&rows[2]),
            L::get(&rows[3]),
        ];
        let [a, b, c, d] = L::transpose(rows);
        a.store(x, 4 * g);
        b.store(y, 4 * g);
        c.store(vx, 4 * g);
        d.store(vy, 4 * g);
    }
    let first = 4 * groups.len();
    for (k, q) in rest.chunks_exact(4).enumerate() {
        let i = first + k;
        (x[i], y[i], vx[i], vy[i]) = (q[0], q[1], q[2], q[3]);
    }
}

/// Writes the derivative of `(x, y, vx, vy)` slots: the velocities, and the forces times the
/// reciprocal masses, from `[vx, vy, fx, fy, 1/m]`, four slots at a time.
#[inline(always)]
fn write<L: Lane>(d: &mut [f64], from: [&[f64]; 5]) {
    let [vx, vy, fx, fy, im] = from;
    let (groups, rest) = d.as_chunks_mut::<16>();
    for (g, q) in groups.iter_mut().enumerate() {
        let i = 4 * g;
        let m = L::load(im, i);
        let rows = [
            L::load(vx, i),
            L::load(vy, i),
            L::load(fx, i) * m,
            L::load(fy, i) * m,
        ];
        let (out, _) = q.as_chunks_mut::<4>();
        for (o, r) in out.iter_mut().zip(L::transpose(rows)) {
            r.put(o);
        }
    }
    let first = 4 * groups.len();
    for (k, q) in rest.chunks_exact_mut(4).enumerate() {
        let i = first + k;
        q.copy_from_slice(&[vx[i], vy[i], fx[i] * im[i], fy[i] * im[i]]);
    }
}

/// Heap bytes an env of `layout` integrated with `stage_vectors` state-length buffers holds for
/// the compiled kernels beyond what integrating in the observation's layout holds (for the cost
/// model): the repulsion's sort record and the room of its pair and hit lists, two per-slot
/// masks, and, when `arrays` (RK4, symplectic Euler), the state in the kernels' layout with the
/// stages at that length.
pub(crate) fn extra_heap_bytes(layout: Layout, stage_vectors: u64, arrays: bool) -> u64 {
    let (_, len) = Particles::lengths(layout.compartments, layout.food);
    let len = len as u64;
    let room = (std::mem::size_of::<(usize, usize)>() + std::mem::size_of::<sweep::Hit>()) as u64;
    let record = 8 * sweep::RECORD as u64 * len + sweep::LIST_ROOM as u64 * room * len;
    let masks = 8 * 2 * len;
    let (state, observed) = (2 + 4 * len, layout.state_len() as u64);
    let extra = if arrays {
        8 * state + 8 * stage_vectors * state.saturating_sub(observed)
    } else {
        0
    };
    record + masks + extra
}
