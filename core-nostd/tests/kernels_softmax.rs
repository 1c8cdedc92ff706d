//! Fixed-point softmax against f64. Tolerances: `exp` within 3e-7 absolute (the degree-4
//! polynomial on [-1/4, 0) is good to about (1/8)^5/120 = 2.5e-7); probabilities within 2 Q15 LSB of the float softmax of the
//! same (multiplier-scaled) logits; padded entries never read or written.
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::requant::Multiplier;
use trajair_core::kernels::softmax::{attention_softmax, exp_on_negative_q5_26, SoftmaxMode, Q15_ONE};

#[test]
fn exp_matches_float() {
    let mut rng = Rng::new(7);
    let mut worst = 0.0f64;
    for i in 0..200_000i32 {
        let a = if i < 1000 { -i * (1 << 20) } else { -(rng.below(1 << 31) as i32) };
        let want = (a as f64 / (1u64 << 26) as f64).exp();
        let got = exp_on_negative_q5_26(a) as f64 / 2f64.powi(31);
        worst = worst.max((got - want).abs());
    }
    assert!(worst < 3e-7, "worst {worst}");
    assert_eq!(exp_on_negative_q5_26(0), i32::MAX);
}

fn float_softmax(l: &[f64], n: usize, stride: usize, mode: SoftmaxMode) -> Vec<f64> {
    let mut p = vec![0.0; stride * stride];
    for o in 0..n {
        let idx = |i: usize| if mode == SoftmaxMode::Row { o * stride + i } else { i * stride + o };
        let m = (0..n).map(|i| l[idx(i)]).fold(f64::MIN, f64::max);
        let z: f64 = (0..n).map(|i| (l[idx(i)] - m).exp()).sum();
        for i in 0..n {
            p[idx(i)] = (l[idx(i)] - m).exp() / z;
        }
    }
    p
}

#[test]
fn attention_softmax_matches_float_both_modes_with_masking() {
    let mut rng = Rng::new(8);
    const S: usize = 8;
    for _ in 0..5000 {
        let n = 1 + rng.below(S);
        let real = rng.range(1e-5, 1e-2); // logit scale
        let m = Multiplier::from_real(real * (1u64 << 26) as f64).unwrap();
        let logits: Vec<i32> = (0..S * S).map(|_| rng.below(4000) as i32 - 2000).collect();
        for mode in [SoftmaxMode::Dim0, SoftmaxMode::Row] {
            let mut p = vec![-7i32; S * S];
            attention_softmax(&logits, n, S, m, mode, &mut p);
            let lf: Vec<f64> = logits.iter().map(|&v| v as f64 * m.to_real() / (1u64 << 26) as f64).collect();
            let want = float_softmax(&lf, n, S, mode);
            for i in 0..S {
                for j in 0..S {
                    let k = i * S + j;
                    if i < n && j < n {
                        assert!((p[k] as f64 - want[k] * Q15_ONE as f64).abs() <= 2.0, "{mode:?} n {n}: {} vs {}", p[k], want[k] * 32768.0);
                    } else {
                        assert_eq!(p[k], -7, "padded entry written");
                    }
                }
            }
            // normalised axis sums to one within n LSB
            for o in 0..n {
                let s: i32 = (0..n).map(|i| if mode == SoftmaxMode::Row { p[o * S + i] } else { p[i * S + o] }).sum();
                assert!((s - Q15_ONE).abs() <= n as i32, "{s}");
            }
        }
    }
}

#[test]
fn padded_logits_do_not_matter() {
    const S: usize = 8;
    let m = Multiplier::from_real(0.001 * (1u64 << 26) as f64).unwrap();
    let mut a = vec![0i32; S * S];
    let mut b = vec![0i32; S * S];
    for i in 0..S * S {
        a[i] = (i as i32 * 37) % 1000;
        b[i] = if i / S < 3 && i % S < 3 { a[i] } else { i32::MAX - i as i32 };
    }
    for mode in [SoftmaxMode::Dim0, SoftmaxMode::Row] {
        let (mut pa, mut pb) = (vec![0; S * S], vec![0; S * S]);
        attention_softmax(&a, 3, S, m, mode, &mut pa);
        attention_softmax(&b, 3, S, m, mode, &mut pb);
        assert_eq!(pa, pb);
    }
    // extreme logits: no panic, still a distribution
    let ext = [i32::MIN, i32::MAX, 0, 0, 0, 0, 0, 0].repeat(8);
    let mut p = vec![0; S * S];
    attention_softmax(&ext, 8, S, Multiplier::from_real(1e6).unwrap(), SoftmaxMode::Row, &mut p);
    assert_eq!(p[1], Q15_ONE);
    attention_softmax(&ext, 0, S, m, SoftmaxMode::Row, &mut p);
    attention_softmax(&ext[..10], 8, S, m, SoftmaxMode::Row, &mut p);
}
