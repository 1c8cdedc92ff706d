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

/// The fastest path available on this machine.
pub fn best_path() -> Path {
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
    //! The activations are in natural order; `sxtb16` splits a weight word
    //! [w0 w1 w2 w3] into (w0, w2) and, rotated by 8, (w1, w3), so each SMLAD pairs them
    //! with activation words (x0, x2) / (x1, x3) built by a 16-bit pack of the two loads.
    use core::arch::asm;

    #[inline(always)]
    fn dot(w: &[i8], x: &[i16], k: usize) -> i32 {
        let k4 = k & !3;
        let mut acc: i32 = 0;
        let mut i = 0;
        while i < k4 {
            // Index i..i+4 is in bounds of both (k <= len, checked by the caller).
            let wword = u32::from_le_bytes([w[i] as u8, w[i + 1] as u8, w[i + 2] as u8, w[i + 3] as u8]);
            let x01 = (x[i] as u16 as u32) | ((x[i + 1] as u16 as u32) << 16);
            let x23 = (x[i + 2] as u16 as u32) | ((x[i + 3] as u16 as u32) << 16);
            // (x0, x2) and (x1, x3)
            let x02 = (x01 & 0xffff) | (x23 << 16);
            let x13 = (x01 >> 16) | (x23 & 0xffff_0000);
            // SAFETY: pure register arithmetic (sxtb16/smlad are Armv7E-M DSP instructions).
            unsafe {
                asm!(
                    "sxtb16 {we}, {w}",
                    "sxtb16 {wo}, {w}, ror #8",
                    "smlad {acc}, {we}, {x02}, {acc}",
                    "smlad {acc}, {wo}, {x13}, {acc}",
                    w = in(reg) wword,
                    x02 = in(reg) x02,
                    x13 = in(reg) x13,
                    we = out(reg) _,
                    wo = out(reg) _,
                    acc = inout(reg) acc,
                    options(pure, nomem, nostack),
                );
            }
            i += 4;
        }
        while i < k {
            acc += w[i] as i32 * x[i] as i32;
            i += 1;
        }
        acc
    }

    pub fn gemm(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
        for r in 0..rows {
            let wr = &w[r * w_stride..r * w_stride + k];
            for c in 0..cols {
                out[c * rows + r] += dot(wr, &x[c * k..c * k + k], k);
            }
        }
    }
}
