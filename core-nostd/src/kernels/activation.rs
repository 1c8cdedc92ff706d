//! Element-wise activations of int8 codes and int32 logits (`docs/model-format.md` 4.2).
//!
//! * tanh, ELU (and any other f): a 256-entry table indexed by the input code's byte,
//!   `lut[q as u8]` (TFLM `LUTPopulate` order). A table built in f64 by [`populate_lut`] is
//!   the correctly rounded result for every code: at most 0.5 output LSB from the real f.
//! * ReLU on int8: a clamp at the output zero point, fused into requantisation
//!   ([`super::requant::requant8`]); [`relu_i8`] is the stand-alone form.
//! * ReLU on int32 accumulators: `max(acc, 0)` (exact, real 0 is accumulator 0).
//! * LeakyReLU on int32 logits: negative values times the slope multiplier
//!   ([`leaky_relu_i32`]); on int8 codes a table like tanh.
use super::requant::Multiplier;

/// Activation quantisation parameters: real = (q - zero_point) * scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QParams {
    pub scale: f32,
    pub zero_point: i32,
}

/// Applies a 256-entry table in place.
#[inline]
pub fn apply_lut(lut: &[i8; 256], values: &mut [i8]) {
    for v in values.iter_mut() {
        *v = lut[*v as u8 as usize];
    }
}

/// Builds the table of `f` from input to output parameters (f64, round half away from zero,
/// clamp): what an exporter writes. Used by tests and by model builders.
pub fn populate_lut(f: impl Fn(f64) -> f64, input: QParams, output: QParams) -> [i8; 256] {
    let mut lut = [0i8; 256];
    for q in -128i32..=127 {
        let x = (q - input.zero_point) as f64 * input.scale as f64;
        let y = f(x) / output.scale as f64;
        let code = if y.is_finite() {
            libm::round(y).clamp(-1.0e6, 1.0e6) as i32 + output.zero_point
        } else if y > 0.0 {
            127
        } else {
            -128
        };
        lut[q as i8 as u8 as usize] = code.clamp(-128, 127) as i8;
    }
    lut
}

/// ReLU on int8 codes with zero point `zp`: `max(q, zp)`.
#[inline]
pub fn relu_i8(values: &mut [i8], zero_point: i32) {
    let lo = zero_point.clamp(-128, 127) as i8;
    for v in values.iter_mut() {
        *v = (*v).max(lo);
    }
}

/// ReLU on int32 accumulators.
#[inline(always)]
pub fn relu_i32(acc: i32) -> i32 {
    acc.max(0)
}

/// LeakyReLU on int32 logits: `x >= 0 ? x : R(x, slope)`.
#[inline(always)]
pub fn leaky_relu_i32(x: i32, slope: Multiplier) -> i32 {
    if x >= 0 {
        x
    } else {
        slope.apply(x)
    }
}

/// tanh for table building.
pub fn tanh(x: f64) -> f64 {
    libm::tanh(x)
}

/// ELU (alpha 1, PyTorch `F.elu` default) for table building.
pub fn elu(x: f64) -> f64 {
    if x > 0.0 {
        x
    } else {
        libm::expm1(x)
    }
}
