//! The kernel's own state layout, for integrators whose updates are element by element (RK4,
//! symplectic Euler): `[θ, ω, x…, y…, vx…, vy…]` with each block one particle array as
//! [`Particles`](super::Particles) lays it out (base pair and padding slots held at zero).
//!
//! An evaluation then copies four blocks instead of transposing every slot in and out, and
//! the derivative is four block writes. Each entry of a moving particle goes through exactly
//! the operations it goes through in the observation's layout, so an integrator that treats
//! entries one by one gives the same bits in both.

use super::lanes::{quads, quads_mut, Lane};
use super::repulsion::Scan;
use super::simd::simd_method;
use super::vector::CoordinateRun;
use super::ArmKernel;
use crate::forces::Base;
use crate::math::Vec2;

impl ArmKernel {
    /// Length of the state in the kernel's layout.
    pub fn arrays_len(&self) -> usize {
        2 + 4 * self.p.px.len()
    }

    /// Array index of state slot `s` (the observation's `(x, y, vx, vy)` group `s`).
    #[inline]
    fn slot_index(&self, s: usize) -> usize {
        let (c, stride) = (self.p.c, self.p.stride);
        if s < c {
            1 + s
        } else if s < 2 * c {
            stride + 1 + (s - c)
        } else {
            2 * stride + (s - 2 * c)
        }
    }

    /// Writes the observation-layout state `y` into `z` (the kernel's layout); the entries no
    /// slot maps to are left as they are (zero, when `z` started so).
    pub fn observed_to_arrays(&self, y: &[f64], z: &mut [f64]) {
        let len = self.p.px.len();
        z[0] = y[0];
        z[1] = y[1];
        for (s, q) in y[2..].chunks_exact(4).enumerate() {
            let i = 2 + self.slot_index(s);
            z[i] = q[0];
            z[i + len] = q[1];
            z[i + 2 * len] = q[2];
            z[i + 3 * len] = q[3];
        }
    }

    /// Writes the kernel-layout state `z` back into `y`.
    pub fn arrays_to_observed(&self, z: &[f64], y: &mut [f64]) {
        let len = self.p.px.len();
        y[0] = z[0];
        y[1] = z[1];
        for (s, q) in y[2..].chunks_exact_mut(4).enumerate() {
            let i = 2 + self.slot_index(s);
            q.copy_from_slice(&[z[i], z[i + len], z[i + 2 * len], z[i + 3 * len]]);
        }
    }

    /// In the kernel's layout, `Some(j)` when entry `i` is a coordinate whose rate is entry
    /// `j` (see [`crate::integrators::OdeSystem::velocity_of`]).
    #[inline]
    pub fn arrays_velocity_of(&self, i: usize) -> Option<usize> {
        let len = self.p.px.len();
        match i {
            0 => Some(1),
            i if i >= 2 && i < 2 + 2 * len => Some(i + 2 * len),
            _ => None,
        }
    }

    /// The coordinates of [`arrays_velocity_of`](Self::arrays_velocity_of), as runs.
    pub fn arrays_coordinates(&self) -> &[CoordinateRun] {
        &self.runs
    }

    /// Takes the muscle activations for the evaluations that follow (in the kernel's layout,
    /// they are read once per action, not once per evaluation).
    pub fn set_activation(&mut self, activation: &[f64]) {
        self.ladder.set_activation(activation);
    }

    simd_method! {
        /// Writes `f(z)` into `dz`, both in the kernel's layout, with the activations last
        /// set; `active` as in [`derivative`](ArmKernel::derivative).
        pub fn derivative_arrays(&mut self, base: &Base, active: &[bool], z: &[f64], dz: &mut [f64])
            => evaluate_arrays, copies derivative_arrays_avx2, derivative_arrays_avx512
    }

    #[inline(always)]
    fn evaluate_arrays<L: Lane>(
        &mut self,
        base: &Base,
        active: &[bool],
        z: &[f64],
        dz: &mut [f64],
    ) {
        let len = self.p.px.len();
        let (n, s) = (len / 4, self.p.stride);
        self.take_active(active);
        let [pu, pl, vu, vl] = base.placement(z[0], z[1]);
        let (dtheta, rest) = dz.split_at_mut(2);
        let (dpos, dvel) = rest[..4 * len].split_at_mut(2 * len);
        // One pass over the state: the particle arrays (the base pair placed), the rates of
        // the positions, and repulsion's scan.
        let mut scan = Scan::<L>::new();
        {
            let p = &mut self.p;
            let from = |k: usize| quads(&z[2 + k * len..], n);
            let (zx, zy, zvx, zvy) = (from(0), from(1), from(2), from(3));
            let (px, py) = (quads_mut(&mut p.px, n), quads_mut(&mut p.py, n));
            let (pvx, pvy) = (quads_mut(&mut p.vx, n), quads_mut(&mut p.vy, n));
            let (ddx, ddy) = dpos.split_at_mut(len);
            let (ddx, ddy) = (quads_mut(ddx, n), quads_mut(ddy, n));
            let moving = quads(&self.moving, n);
            let views = self.repulsion.as_ref().map(|r| r.scan_views(n));
            for q in 0..n {
                let (mut x, mut y) = (L::get(&zx[q]), L::get(&zy[q]));
                let (mut vx, mut vy) = (L::get(&zvx[q]), L::get(&zvy[q]));
                let m = L::get(&moving[q]).nonzero();
                vx.or_zero(m).put(&mut ddx[q]);
                vy.or_zero(m).put(&mut ddy[q]);
                if q == 0 || q == s / 4 {
                    let (b, v) = if q == 0 { (pu, vu) } else { (pl, vl) };
                    (x, y) = (x.with_first(b.x), y.with_first(b.y));
                    (vx, vy) = (vx.with_first(v.x), vy.with_first(v.y));
                }
                x.put(&mut px[q]);
                y.put(&mut py[q]);
                vx.put(&mut pvx[q]);
                vy.put(&mut pvy[q]);
                if let Some([bx, by, valid]) = views {
                    scan.add(x, y, [&bx[q], &by[q], &valid[q]]);
                }
            }
        }
        self.forces::<L>(Some(&scan));
        let p = &self.p;
        dtheta[0] = z[1];
        dtheta[1] = base.alpha(
            Vec2::new(p.px[0], p.py[0]),
            Vec2::new(p.fx[0], p.fy[0]),
            Vec2::new(p.fx[s], p.fy[s]),
            self.inv_mass[0],
        );
        let (dvx, dvy) = dvel.split_at_mut(len);
        let (dvx, dvy) = (quads_mut(dvx, n), quads_mut(dvy, n));
        let (im, moving) = (quads(&self.inv_mass, n), quads(&self.moving, n));
        let (fx, fy) = (quads(&p.fx, n), quads(&p.fy, n));
        for q in 0..n {
            let m = L::get(&moving[q]).nonzero();
            let inv = L::get(&im[q]);
            (L::get(&fx[q]) * inv).or_zero(m).put(&mut dvx[q]);
            (L::get(&fy[q]) * inv).or_zero(m).put(&mut dvy[q]);
        }
    }
}
