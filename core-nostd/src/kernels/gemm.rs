//! Integer matrix products, the multiply-accumulate core of every convolution and linear
//! layer (TFLite FULLY_CONNECTED / CONV_2D inner loop with the zero point taken out of
//! the activations first, as CMSIS-NN's `arm_q7_to_q15_with_offset` does):
//!
//! `out[c * rows + r] += Σ_{i < k} w[r * w_stride + i] * x[c * k + i]`
//!
//! with `w` int8 weights (row r = one output channel) and `x` int16 activation columns
//! (`q - zero_point`, in [-255, 255]). The sums are exact in i32 for `k` up to 66,000, so
//! every path below (portable, x86 AVX2 with runtime detection, Cortex-M4 SMLAD) gives the
//! same bits; `tests/kernels_gemm.rs` checks that.

/// Which implementation ran / should run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// Plain Rust, any target.
    Portable,
    /// `vpmovsxbw` + `vpmaddwd` (x86_64 with AVX2, detected at run time; needs `std`).
    Avx2,
    /// `sxtb16` + `smlad` (Armv7E-M DSP extension).
    ArmDsp,
}

/// Slices too short for the stated shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeError;

static FORCED: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(0);

/// Makes [`gemm_acc`] use `path` (or, with `None`, the detected best again): for
/// benchmarks and tests comparing paths. A path this machine lacks falls back to portable.
pub fn force_path(path: Option<Path>) {
    let code = match path {
        None => 0,
        Some(Path::Portable) => 1,
        Some(Path::Avx2) => 2,
        Some(Path::ArmDsp) => 3,
    };
    FORCED.store(code, core::sync::atomic::Ordering::Relaxed);
}

/// The path [`gemm_acc`] uses: the forced one, else the fastest available here.
pub fn best_path() -> Path {
    match FORCED.load(core::sync::atomic::Ordering::Relaxed) {
        1 => return Path::Portable,
        2 => return Path::Avx2,
        3 => return Path::ArmDsp,
        _ => {}
    }
    detected_path()
}

/// The fastest path available on this machine.
pub fn detected_path() -> Path {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if std::is_x86_feature_detected!("avx2") {
            return Path::Avx2;
        }
    }
    #[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
    {
        return Path::ArmDsp;
    }
    #[allow(unreachable_code)]
    Path::Portable
}

fn check(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &[i32]) -> Result<(), ShapeError> {
    if rows == 0 || cols == 0 {
        return Ok(());
    }
    let w_need = (rows - 1).checked_mul(w_stride).and_then(|v| v.checked_add(k)).ok_or(ShapeError)?;
    let x_need = cols.checked_mul(k).ok_or(ShapeError)?;
    let o_need = cols.checked_mul(rows).ok_or(ShapeError)?;
    if w_stride < k || w.len() < w_need || x.len() < x_need || out.len() < o_need {
        return Err(ShapeError);
    }
    Ok(())
}

/// The product on the [`best_path`].
#[inline]
pub fn gemm_acc(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) -> Result<(), ShapeError> {
    gemm_acc_with(best_path(), w, w_stride, rows, k, x, cols, out)
}

/// The product on a chosen path; a path this machine lacks falls back to the portable one.
#[allow(clippy::too_many_arguments)]
pub fn gemm_acc_with(path: Path, w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) -> Result<(), ShapeError> {
    check(w, w_stride, rows, k, x, cols, out)?;
    if rows == 0 || cols == 0 || k == 0 {
        return Ok(());
    }
    match path {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::Avx2 if std::is_x86_feature_detected!("avx2") => {
            // SAFETY: AVX2 is present (checked just above); shapes checked by `check`.
            unsafe { avx2::gemm(w, w_stride, rows, k, x, cols, out) };
        }
        #[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
        Path::ArmDsp => arm_dsp::gemm(w, w_stride, rows, k, x, cols, out),
        _ => portable(w, w_stride, rows, k, x, cols, out),
    }
    Ok(())
}

#[inline(always)]
fn dot_portable(w: &[i8], x: &[i16]) -> i32 {
    let mut s = 0i32;
    for (a, b) in w.iter().zip(x) {
        s += *a as i32 * *b as i32;
    }
    s
}

fn portable(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
    for r in 0..rows {
        let wr = &w[r * w_stride..r * w_stride + k];
        for c in 0..cols {
            out[c * rows + r] += dot_portable(wr, &x[c * k..c * k + k]);
        }
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx2 {
    use core::arch::x86_64::*;

    #[inline(always)]
    unsafe fn hsum(v: __m256i) -> i32 {
        // SAFETY (whole fn): AVX2 enabled by the caller's target_feature.
        unsafe {
            let s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
            let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b01_00_11_10));
            let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b10_11_00_01));
            _mm_cvtsi128_si32(s)
        }
    }

    /// Two weight rows times four columns per pass: 2 weight and 4 activation loads per
    /// 128 MACs, 8 accumulators in registers.
    #[target_feature(enable = "avx2")]
    pub unsafe fn gemm(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
        let k16 = k & !15;
        let wp = w.as_ptr();
        let xp = x.as_ptr();
        // SAFETY: every index below is < the lengths checked by `super::check`
        // (row r < rows reads w[r*w_stride .. r*w_stride+k], column c < cols reads
        // x[c*k .. c*k+k], out[c*rows + r]).
        unsafe {
            let mut r = 0;
            while r < rows {
                let two = r + 1 < rows;
                let w0 = wp.add(r * w_stride);
                let w1 = if two { wp.add((r + 1) * w_stride) } else { w0 };
                let mut c = 0;
                while c < cols {
                    let n = (cols - c).min(4);
                    let xc = [
                        xp.add(c * k),
                        xp.add((c + 1).min(cols - 1) * k),
                        xp.add((c + 2).min(cols - 1) * k),
                        xp.add((c + 3).min(cols - 1) * k),
                    ];
                    let z = _mm256_setzero_si256();
                    let (mut a00, mut a01, mut a02, mut a03) = (z, z, z, z);
                    let (mut a10, mut a11, mut a12, mut a13) = (z, z, z, z);
                    let mut i = 0;
                    while i < k16 {
                        let v0 = _mm256_cvtepi8_epi16(_mm_loadu_si128(w0.add(i) as *const __m128i));
                        let v1 = _mm256_cvtepi8_epi16(_mm_loadu_si128(w1.add(i) as *const __m128i));
                        let x0 = _mm256_loadu_si256(xc[0].add(i) as *const __m256i);
                        let x1 = _mm256_loadu_si256(xc[1].add(i) as *const __m256i);
                        let x2 = _mm256_loadu_si256(xc[2].add(i) as *const __m256i);
                        let x3 = _mm256_loadu_si256(xc[3].add(i) as *const __m256i);
                        a00 = _mm256_add_epi32(a00, _mm256_madd_epi16(v0, x0));
                        a01 = _mm256_add_epi32(a01, _mm256_madd_epi16(v0, x1));
                        a02 = _mm256_add_epi32(a02, _mm256_madd_epi16(v0, x2));
                        a03 = _mm256_add_epi32(a03, _mm256_madd_epi16(v0, x3));
                        a10 = _mm256_add_epi32(a10, _mm256_madd_epi16(v1, x0));
                        a11 = _mm256_add_epi32(a11, _mm256_madd_epi16(v1, x1));
                        a12 = _mm256_add_epi32(a12, _mm256_madd_epi16(v1, x2));
                        a13 = _mm256_add_epi32(a13, _mm256_madd_epi16(v1, x3));
                        i += 16;
                    }
                    let mut s0 = [hsum(a00), hsum(a01), hsum(a02), hsum(a03)];
                    let mut s1 = [hsum(a10), hsum(a11), hsum(a12), hsum(a13)];
                    for i in k16..k {
                        let ww0 = *w0.add(i) as i32;
                        let ww1 = *w1.add(i) as i32;
                        for j in 0..4 {
                            let xv = *xc[j].add(i) as i32;
                            s0[j] += ww0 * xv;
                            s1[j] += ww1 * xv;
                        }
                    }
                    for j in 0..n {
                        *out.get_unchecked_mut((c + j) * rows + r) += s0[j];
                        if two {
                            *out.get_unchecked_mut((c + j) * rows + r + 1) += s1[j];
                        }
                    }
                    c += 4;
                }
                r += 2;
            }
        }
    }
}

#[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
mod arm_dsp {
    //! `sxtb16` splits a weight word [w0 w1 w2 w3] into (w0, w2) and, rotated by 8,
    //! (w1, w3); each column is first copied with its activations permuted per group of
    //! four to [x0 x2 x1 x3], so one `ldrd` yields the matching (x0, x2), (x1, x3) pairs.
    //! Two columns share each weight load; unrolled twice: 20 instructions per 16 MACs in the
    //! inner loop.
    use core::arch::asm;

    const MAX_K: usize = 1024;

    #[repr(align(8))]
    struct Col([i16; MAX_K]);

    fn permute(x: &[i16], k4: usize, out: &mut Col) {
        let mut g = 0;
        while g < k4 {
            out.0[g] = x[g];
            out.0[g + 1] = x[g + 2];
            out.0[g + 2] = x[g + 1];
            out.0[g + 3] = x[g + 3];
            g += 4;
        }
    }

    pub fn gemm(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
        if k > MAX_K {
            return super::portable(w, w_stride, rows, k, x, cols, out);
        }
        let k4 = k & !3;
        let groups = k4 / 4;
        let mut a = Col([0; MAX_K]);
        let mut b = Col([0; MAX_K]);
        let mut c = 0;
        while c < cols {
            let two = c + 1 < cols;
            let xa = &x[c * k..c * k + k];
            permute(xa, k4, &mut a);
            let xb = if two { &x[(c + 1) * k..(c + 2) * k] } else { xa };
            if two {
                permute(xb, k4, &mut b);
            }
            for r in 0..rows {
                let wr = &w[r * w_stride..r * w_stride + k];
                let (mut acc_a, mut acc_b) = (0i32, 0i32);
                if groups > 0 {
                    if two {
                        let (pairs, odd) = (groups / 2, groups % 2);
                        let (mut pw, mut pa, mut pb) = (wr.as_ptr(), a.0.as_ptr(), b.0.as_ptr());
                        if pairs > 0 {
                            // SAFETY: reads 2*pairs <= groups words of the weight row (in
                            // bounds: 4*groups = k4 <= k; unaligned LDR is allowed on
                            // Armv7-M) and as many double words of each 8-aligned permuted
                            // column (k4 <= MAX_K elements); pointers advance past them.
                            unsafe {
                                asm!(
                                    "2:",
                                    "ldr {w}, [{pw}], #4",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}], #8",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}], #8",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    "ldr {w}, [{pw}], #4",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}], #8",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}], #8",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    "subs {n}, {n}, #1",
                                    "bne 2b",
                                    pw = inout(reg) pw,
                                    pa = inout(reg) pa,
                                    pb = inout(reg) pb,
                                    n = inout(reg) pairs => _,
                                    w = out(reg) _,
                                    we = out(reg) _,
                                    t0 = out(reg) _,
                                    t1 = out(reg) _,
                                    aa = inout(reg) acc_a,
                                    ab = inout(reg) acc_b,
                                    options(nostack, readonly),
                                );
                            }
                        }
                        if odd == 1 {
                            // SAFETY: the last group, same bounds as above.
                            unsafe {
                                asm!(
                                    "ldr {w}, [{pw}]",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}]",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}]",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    pw = in(reg) pw,
                                    pa = in(reg) pa,
                                    pb = in(reg) pb,
                                    w = out(reg) _,
                                    we = out(reg) _,
                                    t0 = out(reg) _,
                                    t1 = out(reg) _,
                                    aa = inout(reg) acc_a,
                                    ab = inout(reg) acc_b,
                                    options(nostack, readonly),
                                );
                            }
                        }
                    } else {
                        // SAFETY: as above, one column.
                        unsafe {
                            asm!(
                                "2:",
                                "ldr {w}, [{pw}], #4",
                                "sxtb16 {we}, {w}",
                                "sxtb16 {w}, {w}, ror #8",
                                "ldrd {t0}, {t1}, [{pa}], #8",
                                "smlad {aa}, {we}, {t0}, {aa}",
                                "smlad {aa}, {w}, {t1}, {aa}",
                                "subs {n}, {n}, #1",
                                "bne 2b",
                                pw = inout(reg) wr.as_ptr() => _,
                                pa = inout(reg) a.0.as_ptr() => _,
                                n = inout(reg) groups => _,
                                w = out(reg) _,
                                we = out(reg) _,
                                t0 = out(reg) _,
                                t1 = out(reg) _,
                                aa = inout(reg) acc_a,
                                options(nostack, readonly),
                            );
                        }
                    }
                }
                for i in k4..k {
                    acc_a += wr[i] as i32 * xa[i] as i32;
                    acc_b += wr[i] as i32 * xb[i] as i32;
                }
                out[c * rows + r] += acc_a;
                if two {
                    out[(c + 1) * rows + r] += acc_b;
                }
            }
            c += 2;
        }
    }
}
