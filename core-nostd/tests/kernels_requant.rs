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

/// The row kernels (AVX2 under the x86 matrix paths, NEON under the aarch64 ones, scalar
/// when the portable path is forced), under every matrix path this machine can run, give
/// exactly the scalar formulas' bits, for random and extreme accumulators, residuals,
/// multipliers (including 0 and the shift extremes) and zero points, with partial rows.
#[test]
fn row_kernels_equal_the_scalar_formulas() {
    use trajair_core::kernels::gemm::{force_path, Path};
    use trajair_core::kernels::requant::{apply_rows, relu_requant_add_rows, requant8_rows, row_kernels, ChannelMultipliers, RowKernels};
    let mut rng = Rng::new(21);
    let paths = common::paths_to_run("row_kernels_equal_the_scalar_formulas");
    let mut kinds = vec![];
    let extreme = [i32::MIN, i32::MIN + 1, -1, 0, 1, i32::MAX - 1, i32::MAX];
    let value = |rng: &mut Rng| match rng.below(4) {
        0 => extreme[rng.below(extreme.len())],
        1 => rng.next_u64() as i32,
        _ => (rng.next_u64() % 200_001) as i32 - 100_000,
    };
    for forced in paths {
        force_path(Some(forced)).unwrap();
        let kind = row_kernels();
        let want_kind = match forced {
            Path::Avx2 | Path::AvxVnni | Path::Avx512Vnni => RowKernels::Avx2,
            Path::Neon | Path::NeonDot => RowKernels::Neon,
            _ => RowKernels::Scalar,
        };
        assert_eq!(kind, want_kind, "{forced:?}");
        kinds.push((forced, kind));
        for _ in 0..300 {
            let ch = 1 + rng.below(300);
            let n = ch * rng.below(4) + rng.below(ch);
            let mults: Vec<Multiplier> = (0..ch)
                .map(|_| match rng.below(5) {
                    0 => Multiplier::ZERO,
                    1 => Multiplier::new(i32::MAX, [-31, 30][rng.below(2)]).unwrap(),
                    _ => Multiplier::new((1 << 30) + (rng.next_u64() % (1 << 30)) as i32, rng.below(62) as i32 - 31).unwrap(),
                })
                .collect();
            let mut m: ChannelMultipliers<300> = ChannelMultipliers::new();
            m.fill(ch, |c| mults[c]);
            let acc: Vec<i32> = (0..n).map(|_| value(&mut rng)).collect();
            let add: Vec<i32> = (0..n).map(|_| value(&mut rng)).collect();
            let zp = rng.below(256) as i32 - 128;
            let relu = rng.below(2) == 1;

            let mut got = acc.clone();
            apply_rows(&mut got, &m);
            let want: Vec<i32> = acc.iter().enumerate().map(|(i, a)| mults[i % ch].apply(*a)).collect();
            assert_eq!(got, want, "apply_rows ch {ch} {forced:?}");

            let mut got = vec![0i8; n];
            requant8_rows(&acc, &m, zp, relu, &mut got);
            let want: Vec<i8> = acc.iter().enumerate().map(|(i, a)| requant8(*a, mults[i % ch], zp, relu)).collect();
            assert_eq!(got, want, "requant8_rows ch {ch} zp {zp} relu {relu} {forced:?}");

            let mut got = vec![0i8; n];
            relu_requant_add_rows(&acc, &add, &m, zp, &mut got);
            let want: Vec<i8> = (0..n)
                .map(|i| zp.saturating_add(mults[i % ch].apply(acc[i].max(0))).saturating_add(add[i]).clamp(-128, 127) as i8)
                .collect();
            assert_eq!(got, want, "relu_requant_add_rows ch {ch} zp {zp} {forced:?}");
        }
    }
    force_path(None).unwrap();
    eprintln!("row kernels run (matrix path, rows): {kinds:?}");
}
