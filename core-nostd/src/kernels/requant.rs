//! Requantisation: an int32 accumulator times a real multiplier stored as a Q31 mantissa
//! `m` and a power-of-two exponent `shift` (real = m * 2^(shift-31)), TFLite
//! `QuantizeMultiplier` form, applied with **single rounding**
//! (`TFLITE_SINGLE_ROUNDING`, CMSIS-NN `CMSIS_NN_USE_SINGLE_ROUNDING`):
//! `R(x) = (x * m + 2^(30-shift)) >> (31-shift)` evaluated exactly in i64 (round half towards
//! +infinity), saturated to i32. `docs/model-format.md` section 4.1.
//!
//! The per-channel row kernels ([`apply_rows`], [`requant8_rows`],
//! [`relu_requant_add_rows`]) have three forms, chosen with the matrix path
//! ([`row_kernels`]): the scalar formulas, x86 AVX2 (four i64 lanes) and AArch64 NEON (four
//! lanes, i64 products), all giving the scalar formulas' bits.

/// A validated (multiplier, shift) pair: `m == 0 && shift == 0` or
/// `2^30 <= m < 2^31` and `-31 <= shift <= 30`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Multiplier {
    mantissa: i32,
    shift: i32,
}

/// The pair does not satisfy the ranges of [`Multiplier`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadMultiplier;

impl Multiplier {
    /// The multiplier 0 (flushes every value to zero).
    pub const ZERO: Multiplier = Multiplier { mantissa: 0, shift: 0 };

    /// Checks the ranges; never panics.
    pub const fn new(mantissa: i32, shift: i32) -> Result<Self, BadMultiplier> {
        if mantissa == 0 && shift == 0 {
            return Ok(Self::ZERO);
        }
        if mantissa < (1 << 30) || shift < -31 || shift > 30 {
            return Err(BadMultiplier);
        }
        Ok(Multiplier { mantissa, shift })
    }

    /// TFLite `QuantizeMultiplier` of a positive real (f64 `frexp` done on the bits so the
    /// result is the same on every target). Values too small flush to zero; values of
    /// 2^30 or more (or not finite, or negative) are an error.
    pub fn from_real(real: f64) -> Result<Self, BadMultiplier> {
        if real == 0.0 {
            return Ok(Self::ZERO);
        }
        if !(real.is_finite() && real > 0.0) {
            return Err(BadMultiplier);
        }
        let (mant, exp) = frexp(real);
        let mut m = libm::round(mant * 2147483648.0) as i64;
        let mut e = exp;
        if m == 1 << 31 {
            m /= 2;
            e += 1;
        }
        if e < -31 {
            return Ok(Self::ZERO);
        }
        Self::new(m as i32, e)
    }

    pub const fn mantissa(self) -> i32 {
        self.mantissa
    }
    pub const fn shift(self) -> i32 {
        self.shift
    }

    /// The real value represented (for tests and diagnostics).
    pub fn to_real(self) -> f64 {
        self.mantissa as f64 * libm::exp2((self.shift - 31) as f64)
    }

    /// `R(x)` of an i64 input (used by the softmax on differences of int32 logits). The
    /// product needs `|x| < 2^32`; larger inputs are clamped to that range first, which only
    /// matters for values that saturate anyway.
    #[inline]
    pub fn apply_i64(self, x: i64) -> i32 {
        let x = x.clamp(-(1i64 << 32), 1i64 << 32);
        let total = 31 - self.shift; // 1..=62
        let round = 1i64 << (total - 1);
        let v = (x * self.mantissa as i64 + round) >> total;
        v.clamp(i32::MIN as i64, i32::MAX as i64) as i32
    }

    /// `R(x)`: the accumulator scaled by the multiplier, single rounding, saturated.
    #[inline(always)]
    pub fn apply(self, x: i32) -> i32 {
        let total = 31 - self.shift;
        let round = 1i64 << (total - 1);
        let v = (x as i64 * self.mantissa as i64 + round) >> total;
        v.clamp(i32::MIN as i64, i32::MAX as i64) as i32
    }
}

/// `clamp(zp + R(acc), lo, 127)`: an int32 accumulator to an int8 code. `relu` raises the
/// lower bound to the zero point (real 0), which is how ReLU is fused.
#[inline(always)]
pub fn requant8(acc: i32, m: Multiplier, zero_point: i32, relu: bool) -> i8 {
    let lo = if relu { zero_point.max(-128) } else { -128 };
    (zero_point.saturating_add(m.apply(acc))).clamp(lo, 127) as i8
}

/// One layer's per-channel multipliers unpacked for the row kernels below (mantissa and
/// `31 - shift` in separate arrays, so SIMD lanes load them directly), for up to `C`
/// channels.
#[derive(Clone, Debug)]
pub struct ChannelMultipliers<const C: usize> {
    mantissa: [i32; C],
    total: [i32; C],
    len: usize,
}

impl<const C: usize> ChannelMultipliers<C> {
    pub const fn new() -> Self {
        ChannelMultipliers { mantissa: [0; C], total: [31; C], len: 0 }
    }

    /// Channels `0..n` (at most `C`) from `m(channel)`.
    pub fn fill(&mut self, n: usize, m: impl Fn(usize) -> Multiplier) {
        self.len = n.min(C);
        for c in 0..self.len {
            let v = m(c);
            self.mantissa[c] = v.mantissa;
            self.total[c] = 31 - v.shift;
        }
    }

    /// Channels held.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline(always)]
    fn get(&self, c: usize) -> Multiplier {
        Multiplier { mantissa: self.mantissa[c], shift: 31 - self.total[c] }
    }
}

impl<const C: usize> Default for ChannelMultipliers<C> {
    fn default() -> Self {
        Self::new()
    }
}

/// Which row kernels [`apply_rows`], [`requant8_rows`] and [`relu_requant_add_rows`] run.
/// The values form rows of `m.len()` channels (`x[row * channels + c]`, how the TCN keeps
/// its accumulators), channel `c` scaled by its own multiplier; every kind gives exactly the
/// scalar formulas' bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowKernels {
    /// The scalar formulas (under the portable matrix path, and on targets without SIMD rows).
    Scalar,
    /// Four lanes at a time in i64 (x86_64 with `std`, under every x86 matrix path).
    Avx2,
    /// Four lanes at a time (aarch64, under both NEON matrix paths).
    Neon,
}

/// The row kernels in use: they follow [`super::gemm::best_path`], so forcing the portable
/// matrix path (see [`super::gemm::force_path`]) gives the scalar formulas.
pub fn row_kernels() -> RowKernels {
    use super::gemm::{best_path, Path};
    match best_path() {
        // every x86 SIMD path implies AVX2, and `best_path` is always one this CPU has
        Path::Avx2 | Path::AvxVnni | Path::Avx512Vnni if cfg!(all(feature = "std", target_arch = "x86_64")) => RowKernels::Avx2,
        Path::Neon | Path::NeonDot if cfg!(target_arch = "aarch64") => RowKernels::Neon,
        _ => RowKernels::Scalar,
    }
}

/// `x[i] = R_c(x[i])`.
pub fn apply_rows<const C: usize>(x: &mut [i32], m: &ChannelMultipliers<C>) {
    let ch = m.len;
    if ch == 0 {
        return;
    }
    match row_kernels() {
        // SAFETY: AVX2 present (`row_kernels` says so only then); the kernel bounds itself
        // by the slice lengths.
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        RowKernels::Avx2 => unsafe { rows_avx2::apply(x, &m.mantissa[..ch], &m.total[..ch]) },
        // SAFETY: NEON is part of every aarch64 CPU; bounded by the slice lengths.
        #[cfg(target_arch = "aarch64")]
        RowKernels::Neon => x.chunks_mut(ch).for_each(|row| unsafe { rows_neon::apply_row(row, &m.mantissa[..ch], &m.total[..ch]) }),
        _ => {
            for row in x.chunks_mut(ch) {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = m.get(c).apply(*v);
                }
            }
        }
    }
}

/// `out[i] = requant8(acc[i], m_c, zero_point, relu)`.
pub fn requant8_rows<const C: usize>(acc: &[i32], m: &ChannelMultipliers<C>, zero_point: i32, relu: bool, out: &mut [i8]) {
    let ch = m.len;
    if ch == 0 {
        return;
    }
    match row_kernels() {
        // SAFETY: AVX2 present (`row_kernels` says so only then); bounded by the slices.
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        RowKernels::Avx2 if (-128..=127).contains(&zero_point) => unsafe { rows_avx2::requant8(acc, &m.mantissa[..ch], &m.total[..ch], zero_point, relu, out) },
        // SAFETY: NEON is part of every aarch64 CPU; bounded by the slice lengths.
        #[cfg(target_arch = "aarch64")]
        RowKernels::Neon => acc.chunks(ch).zip(out.chunks_mut(ch)).for_each(|(a, o)| unsafe { rows_neon::requant8_row(a, &m.mantissa[..ch], &m.total[..ch], zero_point, relu, o) }),
        _ => {
            for (a, o) in acc.chunks(ch).zip(out.chunks_mut(ch)) {
                for (c, (av, ov)) in a.iter().zip(o.iter_mut()).enumerate() {
                    *ov = requant8(*av, m.get(c), zero_point, relu);
                }
            }
        }
    }
}

/// `out[i] = clamp(sat(sat(zero_point + R_c(max(acc[i], 0))) + add[i]), -128, 127)`, `sat`
/// the i32-saturating sum: a ReLU'd convolution requantised and added to a residual that
/// is already in the output's scale (the TCN block output before its table).
pub fn relu_requant_add_rows<const C: usize>(acc: &[i32], add: &[i32], m: &ChannelMultipliers<C>, zero_point: i32, out: &mut [i8]) {
    let ch = m.len;
    if ch == 0 {
        return;
    }
    match row_kernels() {
        // SAFETY: AVX2 present (`row_kernels` says so only then); bounded by the slices.
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        RowKernels::Avx2 if (-128..=127).contains(&zero_point) => unsafe { rows_avx2::relu_requant_add(acc, add, &m.mantissa[..ch], &m.total[..ch], zero_point, out) },
        // SAFETY: NEON is part of every aarch64 CPU; bounded by the slice lengths.
        #[cfg(target_arch = "aarch64")]
        RowKernels::Neon => acc
            .chunks(ch)
            .zip(add.chunks(ch))
            .zip(out.chunks_mut(ch))
            .for_each(|((a, r), o)| unsafe { rows_neon::relu_requant_add_row(a, r, &m.mantissa[..ch], &m.total[..ch], zero_point, o) }),
        _ => {
            for ((a, r), o) in acc.chunks(ch).zip(add.chunks(ch)).zip(out.chunks_mut(ch)) {
                for (c, ((av, rv), ov)) in a.iter().zip(r).zip(o.iter_mut()).enumerate() {
                    *ov = relu_requant_add(*av, *rv, m.get(c), zero_point);
                }
            }
        }
    }
}

/// The scalar formula of [`relu_requant_add_rows`] for one value.
#[inline(always)]
fn relu_requant_add(acc: i32, add: i32, m: Multiplier, zero_point: i32) -> i8 {
    zero_point.saturating_add(m.apply(acc.max(0))).saturating_add(add).clamp(-128, 127) as i8
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[allow(clippy::needless_range_loop)] // the scalar tails index several parallel slices
mod rows_avx2 {
    //! Four channels per step in i64 lanes: `vpmuldq` for the exact product, a variable
    //! logical shift of the offset-binary value for the arithmetic one (AVX2 has no
    //! `vpsravq`), `vpcmpgtq` + blend for the clamps.
    use super::Multiplier;
    use core::arch::x86_64::*;

    #[target_feature(enable = "avx2")]
    #[inline]
    fn clamp64(v: __m256i, lo: i64, hi: i64) -> __m256i {
        let (lo, hi) = (_mm256_set1_epi64x(lo), _mm256_set1_epi64x(hi));
        let v = _mm256_blendv_epi8(v, lo, _mm256_cmpgt_epi64(lo, v));
        _mm256_blendv_epi8(v, hi, _mm256_cmpgt_epi64(v, hi))
    }

    /// `R(x)` of four lanes before the saturation to i32, as i64 lanes (|value| < 2^62;
    /// the callers clamp, directly to their final range where that gives the same result).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn apply4(x: __m128i, m: __m128i, t: __m128i) -> __m256i {
        let x = _mm256_cvtepi32_epi64(x);
        let m = _mm256_cvtepi32_epi64(m);
        let t = _mm256_cvtepi32_epi64(t);
        let one = _mm256_set1_epi64x(1);
        let round = _mm256_sllv_epi64(one, _mm256_sub_epi64(t, one));
        let v = _mm256_add_epi64(_mm256_mul_epi32(x, m), round);
        // (v + 2^63) >>> t - 2^63 >>> t == v >> t (arithmetic), exactly
        let bias = _mm256_set1_epi64x(i64::MIN);
        _mm256_sub_epi64(_mm256_srlv_epi64(_mm256_xor_si256(v, bias), t), _mm256_srlv_epi64(bias, t))
    }

    /// Four i64 lanes holding i32 values -> four i32.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn narrow(v: __m256i) -> __m128i {
        _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(v, _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6)))
    }

    /// Four i64 lanes holding int8 values -> four bytes.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn narrow8(v: __m256i) -> [i8; 4] {
        let w = narrow(v);
        let b = _mm_packs_epi16(_mm_packs_epi32(w, w), _mm_setzero_si128());
        (_mm_cvtsi128_si32(b) as u32).to_le_bytes().map(|x| x as i8)
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn load4(s: &[i32]) -> __m128i {
        let a: &[i32; 4] = s[..4].try_into().unwrap_or(&[0; 4]);
        // SAFETY: `a` is four readable i32.
        unsafe { _mm_loadu_si128(a.as_ptr() as *const __m128i) }
    }

    fn mult(m: &[i32], t: &[i32], c: usize) -> Multiplier {
        Multiplier { mantissa: m[c], shift: 31 - t[c] }
    }

    #[target_feature(enable = "avx2")]
    pub fn apply(x: &mut [i32], m: &[i32], t: &[i32]) {
        for row in x.chunks_mut(m.len().max(1)) {
            apply_row(row, m, t);
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn apply_row(x: &mut [i32], m: &[i32], t: &[i32]) {
        let n = x.len().min(m.len()).min(t.len());
        let mut c = 0;
        while c + 4 <= n {
            let v = narrow(clamp64(apply4(load4(&x[c..]), load4(&m[c..]), load4(&t[c..])), i32::MIN as i64, i32::MAX as i64));
            // SAFETY: x[c..c + 4] is in bounds (c + 4 <= n <= x.len()).
            unsafe { _mm_storeu_si128(x[c..c + 4].as_mut_ptr() as *mut __m128i, v) };
            c += 4;
        }
        for c in c..n {
            x[c] = mult(m, t, c).apply(x[c]);
        }
    }

    #[target_feature(enable = "avx2")]
    pub fn requant8(acc: &[i32], m: &[i32], t: &[i32], zp: i32, relu: bool, out: &mut [i8]) {
        for (a, o) in acc.chunks(m.len().max(1)).zip(out.chunks_mut(m.len().max(1))) {
            requant8_row(a, m, t, zp, relu, o);
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn requant8_row(acc: &[i32], m: &[i32], t: &[i32], zp: i32, relu: bool, out: &mut [i8]) {
        let n = acc.len().min(out.len()).min(m.len()).min(t.len());
        let lo = if relu { zp.max(-128) } else { -128 };
        let zv = _mm256_set1_epi64x(zp as i64);
        let mut c = 0;
        while c + 4 <= n {
            // clamp(zp + sat32(R), lo, 127) == clamp(zp + R, lo, 127): lo..=127 lies inside
            // the i32 range, so saturating first cannot change which side R falls on
            let v = _mm256_add_epi64(apply4(load4(&acc[c..]), load4(&m[c..]), load4(&t[c..])), zv);
            out[c..c + 4].copy_from_slice(&narrow8(clamp64(v, lo as i64, 127)));
            c += 4;
        }
        for c in c..n {
            out[c] = super::requant8(acc[c], mult(m, t, c), zp, relu);
        }
    }

    #[target_feature(enable = "avx2")]
    pub fn relu_requant_add(acc: &[i32], add: &[i32], m: &[i32], t: &[i32], zp: i32, out: &mut [i8]) {
        let ch = m.len().max(1);
        for ((a, r), o) in acc.chunks(ch).zip(add.chunks(ch)).zip(out.chunks_mut(ch)) {
            relu_requant_add_row(a, r, m, t, zp, o);
        }
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn relu_requant_add_row(acc: &[i32], add: &[i32], m: &[i32], t: &[i32], zp: i32, out: &mut [i8]) {
        let n = acc.len().min(add.len()).min(out.len()).min(m.len()).min(t.len());
        let zv = _mm256_set1_epi64x(zp as i64);
        let zero = _mm_setzero_si128();
        let mut c = 0;
        while c + 4 <= n {
            let v = apply4(_mm_max_epi32(load4(&acc[c..]), zero), load4(&m[c..]), load4(&t[c..]));
            // v >= 0: saturate it to i32 (a negative zp then keeps it below i32::MAX, as the
            // scalar code does); zp + v can then only saturate upwards; the exact sum with
            // the residual clamped to [-128, 127] equals the saturating sum clamped
            let v = clamp64(v, i64::MIN, i32::MAX as i64);
            let s1 = clamp64(_mm256_add_epi64(v, zv), i64::MIN, i32::MAX as i64);
            let s2 = _mm256_add_epi64(s1, _mm256_cvtepi32_epi64(load4(&add[c..])));
            out[c..c + 4].copy_from_slice(&narrow8(clamp64(s2, -128, 127)));
            c += 4;
        }
        for c in c..n {
            out[c] = super::relu_requant_add(acc[c], add[c], mult(m, t, c), zp);
        }
    }
}

#[cfg(target_arch = "aarch64")]
#[allow(clippy::needless_range_loop)] // the scalar tails index several parallel slices
mod rows_neon {
    //! One row, four channels per step: `smull` / `smull2` for the exact i64 products,
    //! `sshl` by `-(31 - shift)` for the arithmetic shift (a negative count shifts right,
    //! truncating towards -inf as `>>` does), `sqxtn` for the saturation to i32 and `sqadd`
    //! for the saturating sums of the scalar formulas, `smax` / `smin` for the clamps.
    use super::Multiplier;
    use core::arch::aarch64::*;

    /// `sat32(R(x))` of four lanes (|x * m| < 2^62, the rounding term < 2^62: no overflow).
    #[target_feature(enable = "neon")]
    #[inline]
    fn apply4(x: int32x4_t, m: int32x4_t, t: int32x4_t) -> int32x4_t {
        let one = vdupq_n_s64(1);
        let (tl, th) = (vmovl_s32(vget_low_s32(t)), vmovl_high_s32(t));
        let lo = vaddq_s64(vmull_s32(vget_low_s32(x), vget_low_s32(m)), vshlq_s64(one, vsubq_s64(tl, one)));
        let hi = vaddq_s64(vmull_high_s32(x, m), vshlq_s64(one, vsubq_s64(th, one)));
        vqmovn_high_s64(vqmovn_s64(vshlq_s64(lo, vnegq_s64(tl))), vshlq_s64(hi, vnegq_s64(th)))
    }

    #[target_feature(enable = "neon")]
    #[inline]
    fn load4(s: &[i32]) -> int32x4_t {
        let a: &[i32; 4] = s[..4].try_into().unwrap_or(&[0; 4]);
        // SAFETY: `a` is four readable i32.
        unsafe { vld1q_s32(a.as_ptr()) }
    }

    /// Four i32 lanes already within [-128, 127] -> four bytes.
    #[target_feature(enable = "neon")]
    #[inline]
    fn narrow8(v: int32x4_t) -> [i8; 4] {
        let h = vmovn_s32(v);
        let b = vmovn_s16(vcombine_s16(h, h));
        let mut out = [0i8; 8];
        // SAFETY: `out` holds 8 bytes.
        unsafe { vst1_s8(out.as_mut_ptr(), b) };
        [out[0], out[1], out[2], out[3]]
    }

    fn mult(m: &[i32], t: &[i32], c: usize) -> Multiplier {
        Multiplier { mantissa: m[c], shift: 31 - t[c] }
    }

    #[target_feature(enable = "neon")]
    pub fn apply_row(x: &mut [i32], m: &[i32], t: &[i32]) {
        let n = x.len().min(m.len()).min(t.len());
        let mut c = 0;
        while c + 4 <= n {
            let v = apply4(load4(&x[c..]), load4(&m[c..]), load4(&t[c..]));
            // SAFETY: x[c..c + 4] is in bounds (c + 4 <= n <= x.len()).
            unsafe { vst1q_s32(x[c..c + 4].as_mut_ptr(), v) };
            c += 4;
        }
        for c in c..n {
            x[c] = mult(m, t, c).apply(x[c]);
        }
    }

    #[target_feature(enable = "neon")]
    pub fn requant8_row(acc: &[i32], m: &[i32], t: &[i32], zp: i32, relu: bool, out: &mut [i8]) {
        let n = acc.len().min(out.len()).min(m.len()).min(t.len());
        let lo = vdupq_n_s32(if relu { zp.max(-128) } else { -128 });
        let (zv, hi) = (vdupq_n_s32(zp), vdupq_n_s32(127));
        let mut c = 0;
        while c + 4 <= n {
            let v = vqaddq_s32(zv, apply4(load4(&acc[c..]), load4(&m[c..]), load4(&t[c..])));
            out[c..c + 4].copy_from_slice(&narrow8(vminq_s32(vmaxq_s32(v, lo), hi)));
            c += 4;
        }
        for c in c..n {
            out[c] = super::requant8(acc[c], mult(m, t, c), zp, relu);
        }
    }

    #[target_feature(enable = "neon")]
    pub fn relu_requant_add_row(acc: &[i32], add: &[i32], m: &[i32], t: &[i32], zp: i32, out: &mut [i8]) {
        let n = acc.len().min(add.len()).min(out.len()).min(m.len()).min(t.len());
        let (zv, lo, hi, zero) = (vdupq_n_s32(zp), vdupq_n_s32(-128), vdupq_n_s32(127), vdupq_n_s32(0));
        let mut c = 0;
        while c + 4 <= n {
            let v = apply4(vmaxq_s32(load4(&acc[c..]), zero), load4(&m[c..]), load4(&t[c..]));
            let v = vqaddq_s32(vqaddq_s32(zv, v), load4(&add[c..]));
            out[c..c + 4].copy_from_slice(&narrow8(vminq_s32(vmaxq_s32(v, lo), hi)));
            c += 4;
        }
        for c in c..n {
            out[c] = super::relu_requant_add(acc[c], add[c], mult(m, t, c), zp);
        }
    }
}

/// Quantises a real input: `clamp(round_half_away(v / scale) + zp, -128, 127)` in f64.
/// A non-finite value or scale gives the zero point (real 0) rather than garbage.
pub fn quantize_input(v: f64, scale: f32, zero_point: i32) -> i8 {
    let s = scale as f64;
    let q = v / s;
    if !q.is_finite() {
        return zero_point.clamp(-128, 127) as i8;
    }
    let r = libm::round(q).clamp(-1.0e6, 1.0e6) as i32;
    (r + zero_point).clamp(-128, 127) as i8
}

/// `frexp` for positive finite f64: `x = m * 2^e`, `0.5 <= m < 1`.
fn frexp(x: f64) -> (f64, i32) {
    let bits = x.to_bits();
    let exp_field = ((bits >> 52) & 0x7ff) as i32;
    if exp_field == 0 {
        // Subnormal: scale up by 2^64 first.
        let (m, e) = frexp(x * 18446744073709551616.0);
        return (m, e - 64);
    }
    let e = exp_field - 1022;
    let m_bits = (bits & !(0x7ffu64 << 52)) | (1022u64 << 52);
    (f64::from_bits(m_bits), e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frexp_matches_definition() {
        for &x in &[1.0, 0.75, 3.0, 1e-9, 123456.789, 5e-310] {
            let (m, e) = frexp(x);
            assert!((0.5..1.0).contains(&m), "{x}: {m}");
            assert_eq!(m * libm::exp2(e as f64), x);
        }
    }
}
