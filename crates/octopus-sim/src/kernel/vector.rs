//! The integrators' element-wise vector updates, compiled for each [`Simd`] level and chosen
//! at run time (the same IEEE operations at every level, so the same bits).

use super::simd::Simd;

/// Defines `pub fn $name($args)`, which runs `$plain` compiled for the selected [`Simd`]
/// level: each update is one loop, and only the copies differ.
macro_rules! simd_update {
    ($(#[$doc:meta])* $name:ident => $plain:ident ($($arg:ident: $ty:ty),*)) => {
        $(#[$doc])*
        pub fn $name($($arg: $ty),*) {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                #[allow(unsafe_code)]
                unsafe fn avx2($($arg: $ty),*) {
                    $plain($($arg),*)
                }
                #[target_feature(enable = "avx2,avx512f,avx512vl")]
                #[allow(unsafe_code)]
                unsafe fn avx512($($arg: $ty),*) {
                    $plain($($arg),*)
                }
                // SAFETY (both blocks): `Simd::selected()` is at most what the processor
                // supports, all a function compiled for those features requires.
                #[allow(unsafe_code)]
                match Simd::selected() {
                    Simd::Avx512 => return unsafe { avx512($($arg),*) },
                    Simd::Avx2 => return unsafe { avx2($($arg),*) },
                    Simd::Portable => {}
                }
            }
            $plain($($arg),*)
        }
    };
}

simd_update! {
    /// `out[i] = y[i] + s · k[i]`.
    add_scaled => add_scaled_plain(out: &mut [f64], y: &[f64], s: f64, k: &[f64])
}

simd_update! {
    /// `v[i] += s · k[i]`.
    axpy => axpy_plain(v: &mut [f64], s: f64, k: &[f64])
}

simd_update! {
    /// `y[i] += s · (((k1[i] + 2 k2[i]) + 2 k3[i]) + k4[i])`, the RK4 update in the 2006 order.
    rk4_update => rk4_update_plain(y: &mut [f64], s: f64, k: [&[f64]; 4])
}

simd_update! {
    /// The symplectic Euler update from the derivative `dy`: `y[i] += h · (dy[i] + h · dy[i +
    /// o])` for the coordinates of `runs` (rate at `i + o`), `y[i] += h · dy[i]` for every
    /// other entry (see [`crate::integrators::SymplecticEuler`]).
    symplectic_update => symplectic_update_plain(
        y: &mut [f64], dy: &[f64], h: f64, runs: &[CoordinateRun]
    )
}

#[inline(always)]
fn axpy_plain(v: &mut [f64], s: f64, k: &[f64]) {
    for (v, k) in v.iter_mut().zip(k) {
        *v += s * k;
    }
}

#[inline(always)]
fn add_scaled_plain(out: &mut [f64], y: &[f64], s: f64, k: &[f64]) {
    for ((o, y), k) in out.iter_mut().zip(y).zip(k) {
        *o = y + s * k;
    }
}

#[inline(always)]
fn rk4_update_plain(y: &mut [f64], s: f64, k: [&[f64]; 4]) {
    let n = y.len();
    let [k1, k2, k3, k4] = k.map(|k| &k[..n]);
    for i in 0..n {
        let sum = ((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i];
        y[i] += s * sum;
    }
}

#[inline(always)]
fn symplectic_update_plain(y: &mut [f64], dy: &[f64], h: f64, runs: &[CoordinateRun]) {
    let n = y.len();
    let dy = &dy[..n];
    // Entries before `next` are done.
    let mut next = 0;
    for r in runs {
        for k in 0..r.count {
            let a = r.start + k * r.period;
            let b = a + r.len;
            axpy_plain(&mut y[next..a], h, &dy[next..a]);
            let (yc, dc, dv) = (&mut y[a..b], &dy[a..b], &dy[a + r.offset..b + r.offset]);
            for ((y, d), v) in yc.iter_mut().zip(dc).zip(dv) {
                *y += h * (d + h * v);
            }
            next = b;
        }
    }
    axpy_plain(&mut y[next..], h, &dy[next..]);
}

/// Coordinates of a mechanical state vector whose rates are other entries, in a regular
/// pattern (see
/// [`OdeSystem::coordinate_runs`](crate::integrators::OdeSystem::coordinate_runs)): for each `k < count`, the `len` entries from
/// `start + k · period` are coordinates, and entry `i` among them has its rate at
/// `i + offset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CoordinateRun {
    /// The first coordinate.
    pub start: usize,
    /// Coordinates per block.
    pub len: usize,
    /// Distance from one block's start to the next's (at least `len`).
    pub period: usize,
    /// Number of blocks.
    pub count: usize,
    /// Distance from a coordinate to its rate.
    pub offset: usize,
}

impl CoordinateRun {
    /// One block of `len` coordinates from `start`, rates `offset` further on.
    pub const fn block(start: usize, len: usize, offset: usize) -> Self {
        CoordinateRun {
            start,
            len,
            period: len,
            count: 1,
            offset,
        }
    }

    /// `Some(i + offset)` when entry `i` is one of the run's coordinates.
    pub fn velocity_of(&self, i: usize) -> Option<usize> {
        let k = i.checked_sub(self.start)?;
        (k / self.period < self.count && k % self.period < self.len).then_some(i + self.offset)
    }
}
