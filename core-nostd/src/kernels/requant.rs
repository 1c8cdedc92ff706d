//! Requantisation: an int32 accumulator times a real multiplier stored as a Q31 mantissa
//! `m` and a power-of-two exponent `shift` (real = m * 2^(shift-31)), TFLite
//! `QuantizeMultiplier` form, applied with **single rounding**
//! (`TFLITE_SINGLE_ROUNDING`, CMSIS-NN `CMSIS_NN_USE_SINGLE_ROUNDING`):
//! `R(x) = (x * m + 2^(30-shift)) >> (31-shift)` evaluated exactly in i64 (round half towards
//! +infinity), saturated to i32. `docs/model-format.md` section 4.1.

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
