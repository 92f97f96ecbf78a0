//! Band matrices: a product with a vector, and an LU factorisation with partial pivoting in
//! place (LAPACK's `gbtrf`/`gbtrs` scheme, row by row), for the Rosenbrock method.
//!
//! An `n × n` matrix with `l` diagonals below the main one and `u` above is stored row by
//! row, each row as the window of columns around its diagonal, so storage and work grow with
//! `n` and not with `n²`.

/// A band matrix with `l` sub- and `u` superdiagonals: row `r` holds columns `r − l ..= r + u`.
#[derive(Debug, Clone)]
pub struct Band {
    n: usize,
    l: usize,
    u: usize,
    a: Vec<f64>,
}

impl Band {
    /// A zero `n × n` band matrix with `l` sub- and `u` superdiagonals.
    pub fn new(n: usize, l: usize, u: usize) -> Self {
        Band {
            n,
            l,
            u,
            a: vec![0.0; n * (l + u + 1)],
        }
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.a.fill(0.0);
    }

    /// Sets entry `(r, c)`, which must lie in the band.
    #[inline]
    pub fn set(&mut self, r: usize, c: usize, v: f64) {
        debug_assert!(
            c + self.l >= r && c <= r + self.u,
            "({r}, {c}) outside the band"
        );
        self.a[r * (self.l + self.u + 1) + c + self.l - r] = v;
    }

    /// Writes `A x` into `out`.
    pub fn mul(&self, x: &[f64], out: &mut [f64]) {
        let w = self.l + self.u + 1;
        for (r, (o, row)) in out.iter_mut().zip(self.a.chunks_exact(w)).enumerate() {
            let first = r.saturating_sub(self.l);
            let last = (r + self.u).min(self.n - 1);
            let row = &row[first + self.l - r..=last + self.l - r];
            *o = row.iter().zip(&x[first..=last]).map(|(a, x)| a * x).sum();
        }
    }
}

/// The LU factors of an `n × n` band matrix with `l` sub- and `u` superdiagonals. Partial
/// pivoting widens `U` to `l + u` superdiagonals, so each row has room for `2l + u + 1`
/// entries: row `r` holds columns `r − l ..= r + l + u`.
#[derive(Debug, Clone)]
pub struct BandLu {
    n: usize,
    l: usize,
    u: usize,
    /// Before [`factor`](BandLu::factor): the matrix. After: `U` on and above the diagonal
    /// and the multipliers of elimination step `k` in column `k` below it (not permuted by
    /// later interchanges, as in LAPACK).
    a: Vec<f64>,
    /// The row interchanged with row `k` at step `k`.
    pivot: Vec<u32>,
}

impl BandLu {
    /// Room for an `n × n` matrix with `l` sub- and `u` superdiagonals.
    pub fn new(n: usize, l: usize, u: usize) -> Self {
        assert!(
            u32::try_from(n).is_ok(),
            "a band of more than u32::MAX rows"
        );
        BandLu {
            n,
            l,
            u,
            a: vec![0.0; n * (2 * l + u + 1)],
            pivot: vec![0; n],
        }
    }

    /// Heap bytes of the factors of an `n × n` matrix with `l` sub- and `u` superdiagonals.
    pub fn bytes(n: usize, l: usize, u: usize) -> u64 {
        (n * (2 * l + u + 1) * 8 + n * 4) as u64
    }

    #[inline]
    fn at(&self, r: usize, c: usize) -> usize {
        r * (2 * self.l + self.u + 1) + c + self.l - r
    }

    /// Sets every entry to zero (before a new matrix is written).
    pub fn clear(&mut self) {
        self.a.fill(0.0);
    }

    /// Adds `v` to entry `(r, c)` of the matrix to factor, which must lie in its band.
    #[inline]
    pub fn add(&mut self, r: usize, c: usize, v: f64) {
        debug_assert!(
            c + self.l >= r && c <= r + self.u,
            "({r}, {c}) outside the band"
        );
        let i = self.at(r, c);
        self.a[i] += v;
    }

    /// Factors the matrix in place. Returns false when it is singular (a zero pivot).
    pub fn factor(&mut self) -> bool {
        let (n, l, u) = (self.n, self.l, self.u);
        let w = 2 * l + u + 1;
        for k in 0..n {
            let last = (k + l).min(n - 1);
            let (mut best, mut big) = (k, self.a[self.at(k, k)].abs());
            for r in k + 1..=last {
                let v = self.a[self.at(r, k)].abs();
                if v > big {
                    (best, big) = (r, v);
                }
            }
            if !(big > 0.0) {
                return false;
            }
            self.pivot[k] = best as u32;
            // Columns k ..= end can be non-zero in rows k ..= last (fill included).
            let end = (k + l + u).min(n - 1);
            if best != k {
                for c in k..=end {
                    let (i, j) = (self.at(k, c), self.at(best, c));
                    self.a.swap(i, j);
                }
            }
            let pivot = self.a[self.at(k, k)];
            let (top, below) = self.a.split_at_mut((k + 1) * w);
            let row_k = &top[k * w + l + 1..=k * w + l + end - k];
            for (d, row) in below.chunks_exact_mut(w).take(last - k).enumerate() {
                let r = k + 1 + d;
                let m = row[k + l - r] / pivot;
                row[k + l - r] = m;
                if m != 0.0 {
                    let row = &mut row[k + 1 + l - r..=end + l - r];
                    for (x, y) in row.iter_mut().zip(row_k) {
                        *x -= m * y;
                    }
                }
            }
        }
        true
    }

    /// Solves `A x = b` in place with the factors (`b` becomes `x`).
    pub fn solve(&self, b: &mut [f64]) {
        let (n, l, u) = (self.n, self.l, self.u);
        let w = 2 * l + u + 1;
        for k in 0..n {
            let p = self.pivot[k] as usize;
            if p != k {
                b.swap(k, p);
            }
            let bk = b[k];
            if bk != 0.0 {
                // Entry (k + 1 + d, k) lies `(d + 1)(w − 1)` after (k, k).
                let diagonal = self.at(k, k);
                for (d, x) in b[k + 1..=(k + l).min(n - 1)].iter_mut().enumerate() {
                    *x -= self.a[diagonal + (d + 1) * (w - 1)] * bk;
                }
            }
        }
        for i in (0..n).rev() {
            let end = (i + l + u).min(n - 1);
            let row = &self.a[i * w + l..=i * w + l + end - i];
            let s: f64 = row[1..]
                .iter()
                .zip(&b[i + 1..=end])
                .map(|(a, x)| a * x)
                .sum();
            b[i] = (b[i] - s) / row[0];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::linalg::Lu;
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A random `n × n` matrix with `l` sub- and `u` superdiagonals, as a dense row-major array.
    fn random_band(rng: &mut impl Rng, n: usize, l: usize, u: usize, weak: bool) -> Vec<f64> {
        let mut a = vec![0.0; n * n];
        for r in 0..n {
            for c in r.saturating_sub(l)..=(r + u).min(n - 1) {
                // A weak diagonal forces row interchanges.
                let scale = if r == c && weak { 0.1 } else { 1.0 };
                a[r * n + c] = scale * (rng.gen::<f64>() - 0.5);
            }
        }
        a
    }

    #[test]
    fn agrees_with_the_dense_factorisation_where_it_must_pivot() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (n, l, u) in [
            (1, 0, 0),
            (7, 1, 2),
            (30, 7, 7),
            (40, 3, 0),
            (25, 0, 4),
            (9, 9, 9),
        ] {
            let (l, u) = (l.min(n - 1), u.min(n - 1));
            let dense = random_band(&mut rng, n, l, u, true);
            let mut band = BandLu::new(n, l, u);
            let mut lu = Lu::new(n);
            lu.matrix_mut().copy_from_slice(&dense);
            for r in 0..n {
                for c in r.saturating_sub(l)..=(r + u).min(n - 1) {
                    band.add(r, c, dense[r * n + c]);
                }
            }
            assert!(lu.factor(), "{n} {l} {u} dense");
            assert!(band.factor(), "{n} {l} {u}");
            let b: Vec<f64> = (0..n).map(|_| rng.gen::<f64>() - 0.5).collect();
            let (mut x, mut y) = (b.clone(), b.clone());
            band.solve(&mut x);
            lu.solve(&mut y, &mut vec![0.0; n]);
            // The residual of the band solution is at rounding level (norm-wise: a
            // triangular matrix with a weak diagonal has a solution of widely varying size).
            let row = |r: usize| dense[r * n..(r + 1) * n].iter().zip(&x);
            let size = (0..n)
                .map(|r| row(r).map(|(a, x)| (a * x).abs()).sum::<f64>())
                .fold(0.0, f64::max);
            for (r, b) in b.iter().enumerate() {
                let ax: f64 = row(r).map(|(a, x)| a * x).sum();
                assert!((ax - b).abs() < 1e-13 * size, "{n} {l} {u}: row {r}");
            }
            // Both choose the same pivots (the band holds every candidate), so they agree.
            let big = y.iter().fold(1.0, |m: f64, y| m.max(y.abs()));
            for (x, y) in x.iter().zip(&y) {
                assert!((x - y).abs() < 1e-10 * big, "{n} {l} {u}");
            }
        }
    }

    #[test]
    fn a_singular_band_is_reported() {
        let mut band = BandLu::new(3, 1, 1);
        band.add(0, 0, 1.0);
        band.add(1, 0, 1.0);
        assert!(!band.factor(), "the second column is zero");
    }

    #[test]
    fn product_with_a_vector() {
        let mut m = Band::new(3, 1, 1);
        for (r, c, v) in [
            (0, 0, 1.0),
            (0, 1, 2.0),
            (1, 0, 3.0),
            (1, 2, 4.0),
            (2, 2, 5.0),
        ] {
            m.set(r, c, v);
        }
        let mut out = [0.0; 3];
        m.mul(&[1.0, 10.0, 100.0], &mut out);
        assert_eq!(out, [21.0, 403.0, 500.0]);
        m.clear();
        m.mul(&[1.0, 10.0, 100.0], &mut out);
        assert_eq!(out, [0.0; 3]);
    }
}
