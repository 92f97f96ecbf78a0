//! Dense LU factorisation with partial pivoting, in place, for the Rosenbrock method.

/// An `n × n` matrix in row-major order, its LU factors and row permutation.
#[derive(Debug, Clone)]
pub struct Lu {
    n: usize,
    /// `L` (unit lower, below the diagonal) and `U` (on and above it), row-major.
    a: Vec<f64>,
    perm: Vec<usize>,
}

impl Lu {
    /// Buffers for `n × n`.
    pub fn new(n: usize) -> Self {
        Lu {
            n,
            a: vec![0.0; n * n],
            perm: (0..n).collect(),
        }
    }

    /// The matrix to factor (row-major), to be filled before [`factor`](Lu::factor).
    pub fn matrix_mut(&mut self) -> &mut [f64] {
        &mut self.a
    }

    /// Factors the matrix in place. Returns false when it is singular (a zero pivot).
    pub fn factor(&mut self) -> bool {
        let n = self.n;
        for (i, p) in self.perm.iter_mut().enumerate() {
            *p = i;
        }
        for k in 0..n {
            let (mut best, mut big) = (k, self.a[k * n + k].abs());
            for r in k + 1..n {
                let v = self.a[r * n + k].abs();
                if v > big {
                    (best, big) = (r, v);
                }
            }
            if !(big > 0.0) {
                return false;
            }
            if best != k {
                for c in 0..n {
                    self.a.swap(k * n + c, best * n + c);
                }
                self.perm.swap(k, best);
            }
            let pivot = self.a[k * n + k];
            let (top, below) = self.a.split_at_mut((k + 1) * n);
            let row_k = &top[k * n..];
            for row in below.chunks_exact_mut(n) {
                let f = row[k] / pivot;
                row[k] = f;
                if f != 0.0 {
                    for (x, u) in row[k + 1..].iter_mut().zip(&row_k[k + 1..]) {
                        *x -= f * u;
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place (`b` becomes `x`), using `tmp` (length `n`) as scratch.
    pub fn solve(&self, b: &mut [f64], tmp: &mut [f64]) {
        let n = self.n;
        for (t, &p) in tmp.iter_mut().zip(&self.perm) {
            *t = b[p];
        }
        for i in 0..n {
            let row = &self.a[i * n..i * n + i];
            let s: f64 = row.iter().zip(&tmp[..i]).map(|(l, x)| l * x).sum();
            tmp[i] -= s;
        }
        for i in (0..n).rev() {
            let row = &self.a[i * n..(i + 1) * n];
            let s: f64 = row[i + 1..]
                .iter()
                .zip(&tmp[i + 1..])
                .map(|(u, x)| u * x)
                .sum();
            tmp[i] = (tmp[i] - s) / row[i];
        }
        b.copy_from_slice(tmp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_a_system_that_needs_pivoting() {
        let mut lu = Lu::new(3);
        lu.matrix_mut()
            .copy_from_slice(&[0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0]);
        assert!(lu.factor());
        // A (1, 2, 3) = (7, 6, 13)
        let mut b = [7.0, 6.0, 13.0];
        lu.solve(&mut b, &mut [0.0; 3]);
        for (x, want) in b.iter().zip([1.0, 2.0, 3.0]) {
            assert!((x - want).abs() < 1e-14, "{b:?}");
        }
        lu.matrix_mut().fill(0.0);
        assert!(!lu.factor(), "a zero matrix is singular");
    }
}
