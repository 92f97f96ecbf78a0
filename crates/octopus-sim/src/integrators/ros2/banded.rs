//! The banded linear algebra of ROS2, for a system that declares its structure
//! ([`Sparsity`](crate::integrators::Sparsity)).
//!
//! For a mechanical state `y = (x, v)` with `x' = v` the stage equations
//! `(I − γhW) k = r`, `W = [[0, I], [J_vx, J_vv]]`, reduce to the velocities alone:
//!
//! ```text
//! (I − γh J_vv − γ²h² J_vx) k_v = r_v + γh J_vx r_x,      k_x = r_x + γh k_v
//! ```
//!
//! a system half the size whose band (for the arm: a compartment's four velocities coupled to
//! its neighbours') is narrow, factored with partial pivoting. `J_vv` and `J_vx` are estimated
//! by forward differences, perturbing together the columns that share no row (the plan's
//! groups): `2 × groups + 2` evaluations per step instead of `dim + 2`.
//!
//! Every column of one evaluation is perturbed by the same amount, the largest any of them
//! needs (`1e-7 max(|y_i|, 1)`). A coupling left out of the declared structure (the arm's
//! repulsion between particles far apart along it) is then not lost but added, as it is, to the
//! entry of the column of the same group that shares its row: the matrix stays within the size
//! of the true Jacobian's entries, which a W-method may use in its place at no loss of order.

use std::sync::Arc;

use super::plan::{Plan, NONE};
use super::GAMMA;
use crate::integrators::band::{Band, BandLu};
use crate::integrators::OdeSystem;

/// The reduced matrix's factors and the coordinate part of the Jacobian.
#[derive(Debug, Clone)]
pub(super) struct Banded {
    plan: Arc<Plan>,
    /// `J_vx`, each coordinate's column stored at its velocity's (band positions).
    jvx: Band,
    /// The factors of `I − γh J_vv − γ²h² J_vx`.
    lu: BandLu,
    /// `γ h` of the factorisation.
    gh: f64,
    rhs: Vec<f64>,
    z: Vec<f64>,
}

impl Banded {
    /// Buffers for `plan`.
    pub fn new(plan: Arc<Plan>) -> Self {
        let (n, l, u) = (plan.len, plan.lower, plan.upper);
        Banded {
            jvx: Band::new(n, l, u),
            lu: BandLu::new(n, l, u),
            gh: 0.0,
            rhs: vec![0.0; n],
            z: vec![0.0; n],
            plan,
        }
    }

    /// Heap bytes of the buffers of a plan of `n` solved entries with `l` sub- and `u`
    /// superdiagonals (the plan itself apart: clones share it).
    pub fn bytes(n: usize, l: usize, u: usize) -> u64 {
        (n * (l + u + 1) * 8) as u64 + BandLu::bytes(n, l, u) + (2 * n * 8) as u64
    }

    /// The plan, shared by clones.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Takes the Jacobian at `y` (`f(y)` in `f0`) and factors the reduced matrix; false when
    /// it is singular. `tmp` and `scratch` are state-length scratch.
    #[allow(clippy::too_many_arguments)] // the stage buffers are the method's, lent here
    pub fn build<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        y: &[f64],
        f0: &[f64],
        tmp: &mut [f64],
        scratch: &mut [f64],
        h: f64,
        evaluations: &mut u64,
    ) -> bool {
        let plan = &*self.plan;
        let gh = GAMMA * h;
        self.gh = gh;
        self.lu.clear();
        self.jvx.clear();
        tmp.copy_from_slice(y);
        let entry = |p: u32| plan.entry[p as usize] as usize;
        for g in 0..plan.groups() {
            let columns = plan.group(g);
            // J_vv: the solved entries themselves.
            let d = 1e-7 * columns.iter().fold(1.0, |m, &c| y[entry(c)].abs().max(m));
            for &c in columns {
                tmp[entry(c)] += d;
            }
            sys.derivative(tmp, scratch);
            *evaluations += 1;
            for &c in columns {
                let i = entry(c);
                let step = tmp[i] - y[i];
                for &r in plan.rows(c as usize) {
                    let q = (scratch[entry(r)] - f0[entry(r)]) / step;
                    self.lu.add(r as usize, c as usize, -gh * q);
                }
                tmp[i] = y[i];
            }
            // J_vx: the coordinates of the same columns.
            let coordinate = |c: u32| plan.coordinate[c as usize];
            let d = 1e-7
                * columns
                    .iter()
                    .filter(|&&c| coordinate(c) != NONE)
                    .fold(1.0, |m, &c| y[coordinate(c) as usize].abs().max(m));
            let mut any = false;
            for &c in columns {
                if coordinate(c) != NONE {
                    tmp[coordinate(c) as usize] += d;
                    any = true;
                }
            }
            if !any {
                continue;
            }
            sys.derivative(tmp, scratch);
            *evaluations += 1;
            for &c in columns {
                let x = coordinate(c);
                if x == NONE {
                    continue;
                }
                let x = x as usize;
                let step = tmp[x] - y[x];
                for &r in plan.rows(c as usize) {
                    let q = (scratch[entry(r)] - f0[entry(r)]) / step;
                    self.jvx.set(r as usize, c as usize, q);
                    self.lu.add(r as usize, c as usize, -gh * gh * q);
                }
                tmp[x] = y[x];
            }
        }
        for p in 0..plan.len {
            self.lu.add(p, p, 1.0);
        }
        self.lu.factor()
    }

    /// Solves `(I − γ h W) k = r` in place (`k` holds `r`).
    pub fn solve(&mut self, k: &mut [f64]) {
        let plan = &*self.plan;
        for (z, &x) in self.z.iter_mut().zip(&plan.coordinate) {
            *z = if x == NONE { 0.0 } else { k[x as usize] };
        }
        self.jvx.mul(&self.z, &mut self.rhs);
        for (b, &i) in self.rhs.iter_mut().zip(&plan.entry) {
            *b = k[i as usize] + self.gh * *b;
        }
        self.lu.solve(&mut self.rhs);
        for ((&b, &i), &x) in self.rhs.iter().zip(&plan.entry).zip(&plan.coordinate) {
            k[i as usize] = b;
            if x != NONE {
                k[x as usize] += self.gh * b;
            }
        }
    }
}
