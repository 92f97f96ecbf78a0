//! The integrators' element-wise vector updates, compiled for plain x86-64 and for AVX2 and
//! chosen at run time (the same IEEE operations either way, so the same bits).

/// `out[i] = y[i] + s · k[i]`.
pub fn add_scaled(out: &mut [f64], y: &[f64], s: f64, k: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if super::avx2_available() {
        // SAFETY: the processor supports AVX2, all a function compiled for it requires.
        #[allow(unsafe_code)]
        unsafe {
            return add_scaled_avx2(out, y, s, k);
        }
    }
    add_scaled_plain(out, y, s, k)
}

/// `v[i] += s · k[i]`.
pub fn axpy(v: &mut [f64], s: f64, k: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    if super::avx2_available() {
        // SAFETY: as in `add_scaled`.
        #[allow(unsafe_code)]
        unsafe {
            return axpy_avx2(v, s, k);
        }
    }
    axpy_plain(v, s, k)
}

#[inline(always)]
fn axpy_plain(v: &mut [f64], s: f64, k: &[f64]) {
    for (v, k) in v.iter_mut().zip(k) {
        *v += s * k;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn axpy_avx2(v: &mut [f64], s: f64, k: &[f64]) {
    axpy_plain(v, s, k)
}

/// `y[i] += s · (((k1[i] + 2 k2[i]) + 2 k3[i]) + k4[i])`, the RK4 update in the 2006 order.
pub fn rk4_update(y: &mut [f64], s: f64, k: [&[f64]; 4]) {
    #[cfg(target_arch = "x86_64")]
    if super::avx2_available() {
        // SAFETY: as in `add_scaled`.
        #[allow(unsafe_code)]
        unsafe {
            return rk4_update_avx2(y, s, k);
        }
    }
    rk4_update_plain(y, s, k)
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn add_scaled_avx2(out: &mut [f64], y: &[f64], s: f64, k: &[f64]) {
    add_scaled_plain(out, y, s, k)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn rk4_update_avx2(y: &mut [f64], s: f64, k: [&[f64]; 4]) {
    rk4_update_plain(y, s, k)
}
