//! The dense linear algebra of ROS2, for a system that declares no structure: a
//! forward-difference Jacobian column by column (`dim` evaluations) and a dense LU of
//! `I − γ h J` (`dim³/3` multiply-adds, `2 dim²` numbers).

use super::GAMMA;
use crate::integrators::linalg::Lu;
use crate::integrators::OdeSystem;

/// The Jacobian and the factors of `I − γ h J`.
#[derive(Debug, Clone)]
pub(super) struct Dense {
    n: usize,
    /// Finite-difference Jacobian, row-major.
    jac: Vec<f64>,
    lu: Lu,
}

impl Dense {
    /// Buffers for a state of length `n`.
    pub fn new(n: usize) -> Self {
        Dense {
            n,
            jac: vec![0.0; n * n],
            lu: Lu::new(n),
        }
    }

    /// Takes the Jacobian at `y` (`f(y)` in `f0`) and factors `I − γ h J`; false when that is
    /// singular. `tmp` and `scratch` are state-length scratch.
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
        let n = self.n;
        tmp.copy_from_slice(y);
        #[allow(clippy::needless_range_loop)] // one index into several arrays
        for j in 0..n {
            let d = 1e-7 * y[j].abs().max(1.0);
            tmp[j] = y[j] + d;
            let step = tmp[j] - y[j];
            sys.derivative(tmp, scratch);
            *evaluations += 1;
            for i in 0..n {
                self.jac[i * n + j] = (scratch[i] - f0[i]) / step;
            }
            tmp[j] = y[j];
        }
        let g = -GAMMA * h;
        let m = self.lu.matrix_mut();
        for (a, j) in m.iter_mut().zip(&self.jac) {
            *a = g * j;
        }
        for i in 0..n {
            m[i * n + i] += 1.0;
        }
        self.lu.factor()
    }

    /// Solves `(I − γ h J) k = r` in place (`k` holds `r`); `scratch` is state-length.
    pub fn solve(&self, k: &mut [f64], scratch: &mut [f64]) {
        self.lu.solve(k, scratch);
    }
}
