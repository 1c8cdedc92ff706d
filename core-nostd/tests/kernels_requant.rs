//! Requantisation against f64: `R(x)` equals `round(x * real)` (ties to +inf) within the
//! multiplier's own representation error (|x| * 2^-31 * real, < 1 for every int32 x here),
//! so the tolerance is 1 LSB; multipliers round-trip to within 2^-31 relative.
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::requant::{quantize_input, requant8, BadMultiplier, Multiplier};

#[test]
fn multiplier_represents_its_real_value() {
    let mut rng = Rng::new(1);
    for _ in 0..10_000 {
        let real = libm_exp2(rng.range(-40.0, 29.9));
        let m = Multiplier::from_real(real).unwrap();
        if real < 2f64.powi(-32) {
            continue;
        }
        assert!(((m.to_real() - real) / real).abs() < 2f64.powi(-30), "{real}");
    }
    assert_eq!(Multiplier::from_real(0.0), Ok(Multiplier::ZERO));
    assert_eq!(Multiplier::from_real(1e-30), Ok(Multiplier::ZERO));
    assert_eq!(Multiplier::from_real(2f64.powi(31)), Err(BadMultiplier));
    assert_eq!(Multiplier::from_real(-1.0), Err(BadMultiplier));
    assert_eq!(Multiplier::from_real(f64::NAN), Err(BadMultiplier));
    assert_eq!(Multiplier::new(1 << 29, 0), Err(BadMultiplier));
    assert_eq!(Multiplier::new(1 << 30, 31), Err(BadMultiplier));
    assert!(Multiplier::new(i32::MAX, -31).is_ok());
}

fn libm_exp2(x: f64) -> f64 {
    2f64.powf(x)
}

#[test]
fn apply_matches_float_rounding_within_one() {
    let mut rng = Rng::new(2);
    for _ in 0..100_000 {
        let real = 2f64.powf(rng.range(-20.0, 8.0));
        let m = Multiplier::from_real(real).unwrap();
        let x = (rng.next_u64() as i64 >> rng.below(40)) as i32;
        let want = (x as f64 * m.to_real() + 0.5).floor();
        let got = m.apply(x) as f64;
        let want = want.clamp(i32::MIN as f64, i32::MAX as f64);
        assert!((got - want).abs() <= 1.0, "x {x} real {real}: {got} vs {want}");
        assert_eq!(m.apply_i64(x as i64), m.apply(x));
    }
    // exact half: 3 * 0.5 = 1.5 rounds up, -3 * 0.5 = -1.5 rounds to -1 (towards +inf)
    let half = Multiplier::from_real(0.5).unwrap();
    assert_eq!(half.apply(3), 2);
    assert_eq!(half.apply(-3), -1);
    // saturation, never a panic
    let big = Multiplier::from_real(1e9).unwrap();
    assert_eq!(big.apply(i32::MAX), i32::MAX);
    assert_eq!(big.apply(i32::MIN), i32::MIN);
    assert_eq!(big.apply_i64(i64::MIN), i32::MIN);
}

#[test]
fn requant8_clamps_and_fuses_relu() {
    let m = Multiplier::from_real(0.01).unwrap();
    assert_eq!(requant8(1000, m, 5, false), 15);
    assert_eq!(requant8(-1000, m, 5, false), -5);
    assert_eq!(requant8(-1000, m, 5, true), 5);
    assert_eq!(requant8(1_000_000, m, 5, false), 127);
    assert_eq!(requant8(-1_000_000, m, 5, false), -128);
    assert_eq!(requant8(-1_000_000, m, -128, true), -128);
}

#[test]
fn input_quantisation_rounds_half_away_and_clamps() {
    assert_eq!(quantize_input(0.25, 0.5, 0), 1); // 0.5 -> 1
    assert_eq!(quantize_input(-0.25, 0.5, 0), -1); // -0.5 -> -1
    assert_eq!(quantize_input(1.0, 0.1, -3), 7);
    assert_eq!(quantize_input(1e9, 0.1, 0), 127);
    assert_eq!(quantize_input(-1e9, 0.1, 0), -128);
    assert_eq!(quantize_input(f64::NAN, 0.1, 9), 9);
    assert_eq!(quantize_input(1.0, 0.0, 9), 9);
}
