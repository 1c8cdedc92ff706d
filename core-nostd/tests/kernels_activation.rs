//! Table activations against f64: a table is the correctly rounded f of every input code,
//! so the tolerance is 0.5 output LSB (+1e-9) before the clamp; ReLU and LeakyReLU
//! (on int32 logits) within 1 LSB of the float function.
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::activation::{apply_lut, elu, leaky_relu_i32, populate_lut, relu_i32, relu_i8, tanh, QParams};
use trajair_core::kernels::requant::Multiplier;

fn check_lut(f: fn(f64) -> f64, name: &str) {
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        let inp = QParams { scale: rng.range(0.005, 0.1) as f32, zero_point: rng.below(256) as i32 - 128 };
        let out = QParams { scale: rng.range(0.004, 0.05) as f32, zero_point: rng.below(256) as i32 - 128 };
        let lut = populate_lut(f, inp, out);
        let mut codes: Vec<i8> = (-128..=127).map(|q| q as i8).collect();
        apply_lut(&lut, &mut codes);
        for (i, q) in (-128i32..=127).enumerate() {
            let y = f((q - inp.zero_point) as f64 * inp.scale as f64) / out.scale as f64 + out.zero_point as f64;
            let got = codes[i] as f64;
            if y > 127.5 {
                assert_eq!(got, 127.0);
            } else if y < -128.5 {
                assert_eq!(got, -128.0);
            } else {
                assert!((got - y).abs() <= 0.5 + 1e-9, "{name} q {q}: {got} vs {y}");
            }
        }
    }
}

#[test]
fn tanh_table_is_correctly_rounded() {
    check_lut(tanh, "tanh");
}

#[test]
fn elu_table_is_correctly_rounded() {
    check_lut(elu, "elu");
}

#[test]
fn leaky_relu_table_is_correctly_rounded() {
    check_lut(|x| if x >= 0.0 { x } else { 0.2 * x }, "leaky");
}

#[test]
fn table_index_is_the_code_byte() {
    let mut lut = [0i8; 256];
    for (b, v) in lut.iter_mut().enumerate() {
        *v = (b as u8).wrapping_add(1) as i8;
    }
    let mut codes = [-128i8, -1, 0, 127];
    apply_lut(&lut, &mut codes);
    assert_eq!(codes, [-127, 0, 1, -128]);
}

#[test]
fn relu_forms() {
    let mut v = [-128i8, -5, -4, 0, 100];
    relu_i8(&mut v, -4);
    assert_eq!(v, [-4, -4, -4, 0, 100]);
    assert_eq!(relu_i32(-7), 0);
    assert_eq!(relu_i32(7), 7);
}

#[test]
fn leaky_relu_on_logits_matches_float() {
    let slope = Multiplier::from_real(0.2).unwrap();
    let mut rng = Rng::new(6);
    for _ in 0..100_000 {
        let x = (rng.next_u64() as i64 >> rng.below(40)) as i32;
        let want = if x >= 0 { x as f64 } else { 0.2 * x as f64 };
        assert!((leaky_relu_i32(x, slope) as f64 - want).abs() <= 1.0, "{x}");
    }
}
