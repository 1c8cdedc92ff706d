//! Fixed-point softmax over the valid agents of an attention matrix (GAT, `docs/model-format.md`
//! 4.6 step 4), after TFLM's int8 softmax: subtract the maximum, rescale the difference to
//! Q5.26 with a multiplier, `exp` in fixed point (gemmlowp's `exp_on_negative_values`
//! algorithm: a degree-4 polynomial on [-1/4, 0) and products of exp(-2^k) constants for
//! the integer bits), then normalise. The normalisation is an exact i64 division
//! `p = round(e * 2^15 / Σ e)` (N <= 8 terms, so the division costs nothing), so outputs
//! are Q15 (real p / 32768) in `[0, 32768]`.
//!
//! `Dim0` is TrajAirNet's quirk (softmax over dim 0: each column j normalised over the rows
//! i), `Row` the usual per-row softmax. Only indices `< n` take part: padded agents are
//! masked out of both the normalisation and (by the caller) the aggregation.
use super::requant::Multiplier;

/// Which axis is normalised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SoftmaxMode {
    Dim0,
    Row,
}

/// One in Q15.
pub const Q15_ONE: i32 = 1 << 15;

#[inline(always)]
fn srdhm(a: i32, b: i32) -> i32 {
    // Saturating rounding doubling high multiply (Q31 product).
    if a == i32::MIN && b == i32::MIN {
        return i32::MAX;
    }
    let ab = a as i64 * b as i64;
    let nudge: i64 = if ab >= 0 { 1 << 30 } else { 1 - (1 << 30) };
    ((ab + nudge) / (1i64 << 31)) as i32
}

#[inline(always)]
fn rounding_div_pot(x: i32, exponent: u32) -> i32 {
    let mask = (1i32 << exponent) - 1;
    let remainder = x & mask;
    let threshold = (mask >> 1) + (x < 0) as i32;
    (x >> exponent) + (remainder > threshold) as i32
}

/// exp(a) for a in [-1/4, 0), Q0.31 in and out.
fn exp_quarter_interval(a: i32) -> i32 {
    const EXP_MINUS_ONE_EIGHTH: i32 = 1_895_147_668; // round(exp(-1/8) * 2^31)
    const ONE_THIRD: i32 = 715_827_883; // round(2^31 / 3)
    let x = a + (1 << 28); // a + 1/8, so x in [-1/8, 1/8)
    let x2 = srdhm(x, x);
    let x3 = srdhm(x2, x);
    let x4 = srdhm(x2, x2);
    let x4_over_4 = rounding_div_pot(x4, 2);
    let poly = rounding_div_pot(srdhm(x4_over_4 + x3, ONE_THIRD) + x2, 1);
    EXP_MINUS_ONE_EIGHTH + srdhm(EXP_MINUS_ONE_EIGHTH, x + poly)
}

/// exp(a) for a in Q5.26, a <= 0 (i.e. a real value in [-32, 0]); result Q0.31.
pub fn exp_on_negative_q5_26(a: i32) -> i32 {
    if a >= 0 {
        return i32::MAX;
    }
    const FRAC: u32 = 26;
    const QUARTER: i32 = 1 << (FRAC - 2);
    let mask = QUARTER - 1;
    let a_mod_minus_quarter = (a & mask) - QUARTER; // in [-1/4, 0)
    let mut result = exp_quarter_interval(a_mod_minus_quarter << 5);
    let remainder = a_mod_minus_quarter.wrapping_sub(a); // non-negative multiple of 1/4
    // round(exp(-2^k) * 2^31) for k = -2 ..= 4
    const FACTORS: [(u32, i32); 7] = [
        (FRAC - 2, 1_672_461_947),
        (FRAC - 1, 1_302_514_674),
        (FRAC, 790_015_084),
        (FRAC + 1, 290_630_308),
        (FRAC + 2, 39_332_535),
        (FRAC + 3, 720_401),
        (FRAC + 4, 242),
    ];
    for (bit, factor) in FACTORS {
        if remainder & (1 << bit) != 0 {
            result = srdhm(result, factor);
        }
    }
    result
}

/// Softmax of the `n x n` logits `l[i * stride + j]` (int32, already LeakyReLU'd) into Q15
/// probabilities `p[i * stride + j]`. `to_q5_26` maps a logit difference to Q5.26.
/// Entries outside `n x n` are left untouched; `n == 0` does nothing.
pub fn attention_softmax(l: &[i32], n: usize, stride: usize, to_q5_26: Multiplier, mode: SoftmaxMode, p: &mut [i32]) {
    if n == 0 || n > stride || l.len() < (n - 1) * stride + n || p.len() < (n - 1) * stride + n {
        return;
    }
    let idx = |outer: usize, inner: usize| match mode {
        SoftmaxMode::Row => outer * stride + inner,
        SoftmaxMode::Dim0 => inner * stride + outer,
    };
    let mut e = [0i32; 64];
    for outer in 0..n {
        let mut max = i32::MIN;
        for inner in 0..n {
            max = max.max(l[idx(outer, inner)]);
        }
        let mut sum: i64 = 0;
        for inner in 0..n {
            let d = to_q5_26.apply_i64(l[idx(outer, inner)] as i64 - max as i64).min(0);
            let v = exp_on_negative_q5_26(d);
            e[inner.min(63)] = v;
            sum += v as i64;
        }
        // sum >= exp(0) = i32::MAX > 0 (the max term), so the division is defined.
        for inner in 0..n {
            let v = e[inner.min(63)] as i64;
            p[idx(outer, inner)] = ((v * Q15_ONE as i64 + sum / 2) / sum) as i32;
        }
    }
}
