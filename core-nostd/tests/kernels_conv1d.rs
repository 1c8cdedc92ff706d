//! Dilated causal Conv1d against a float (f64) PyTorch-semantics reference (left padding
//! of real zeros + chomp). Tolerance: the int8 output is within 1 LSB of the float result
//! requantised (weights and inputs are exactly representable, so the only error is the
//! output rounding of R plus the multiplier's representation: TFLM's conv tolerance).
//!
//! The tap-major convolution of format v2 (padding taps skipped) against the channel-major
//! one of v1 on every matrix path this build and CPU can run, int16 and u8 column forms:
//! tolerance 0 (the skipped products are exact zeros of an integer sum).
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::conv1d::{conv_valid, CausalConv, ZeroPoints};
use trajair_core::kernels::gemm::{best_path, force_path, Path};
use trajair_core::kernels::requant::{requant8, Multiplier};

#[test]
fn causal_dilated_conv_matches_float_reference() {
    let mut rng = Rng::new(4);
    for _ in 0..200 {
        let c_in = 1 + rng.below(20);
        let c_out = 1 + rng.below(20);
        let kernel = 1 + rng.below(5);
        let dilation = 1 << rng.below(3);
        let t_len = 2 + rng.below(14);
        let conv = CausalConv { c_in, c_out, kernel, dilation, t_len };
        let s_in = rng.range(0.005, 0.05);
        let zp: Vec<i32> = (0..c_in).map(|_| rng.below(200) as i32 - 100).collect();
        let x: Vec<i8> = (0..c_in * t_len).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let w: Vec<i8> = (0..c_out * c_in * kernel).map(|_| (rng.below(255) as i32 - 127) as i8).collect();
        let s_w: Vec<f64> = (0..c_out).map(|_| rng.range(0.001, 0.01)).collect();
        let bias: Vec<i32> = (0..c_out).map(|_| rng.below(4000) as i32 - 2000).collect();
        let s_out = rng.range(0.01, 0.1);
        let zp_out = rng.below(100) as i32 - 50;
        let mut col = vec![0i16; t_len * c_in * kernel];
        conv.im2col(&x, ZeroPoints::PerChannel(&zp), &mut col).unwrap();
        let mut acc = vec![0i32; t_len * c_out];
        conv.accumulate(&w, |o| bias[o], &col, &mut acc).unwrap();
        for o in 0..c_out {
            let m = Multiplier::from_real(s_in * s_w[o] / s_out).unwrap();
            for t in 0..t_len {
                // float reference on the real values
                let mut real = bias[o] as f64 * s_in * s_w[o];
                for c in 0..c_in {
                    for j in 0..kernel {
                        let back = (kernel - 1 - j) * dilation;
                        if back <= t {
                            let xv = (x[c * t_len + t - back] as i32 - zp[c]) as f64 * s_in;
                            real += w[(o * c_in + c) * kernel + j] as f64 * s_w[o] * xv;
                        }
                    }
                }
                let want = ((real / s_out).round() as i32 + zp_out).clamp(-128, 127);
                let got = requant8(acc[t * c_out + o], m, zp_out, false) as i32;
                assert!((got - want).abs() <= 1, "o {o} t {t}: {got} vs {want}");
            }
        }
    }
}

#[test]
fn early_outputs_see_only_the_past() {
    // A kernel that only looks back (j = 0 with k = 2, d = 3): outputs t < 3 are the bias.
    let conv = CausalConv { c_in: 1, c_out: 1, kernel: 2, dilation: 3, t_len: 6 };
    let x = [10i8, 20, 30, 40, 50, 60];
    let mut col = [0i16; 12];
    conv.im2col(&x, ZeroPoints::Uniform(0), &mut col).unwrap();
    let mut acc = [0i32; 6];
    conv.accumulate(&[1, 0], |_| 7, &col, &mut acc).unwrap();
    assert_eq!(acc, [7, 7, 7, 17, 27, 37]);
    conv.accumulate(&[0, 1], |_| 0, &col, &mut acc).unwrap();
    assert_eq!(acc, [10, 20, 30, 40, 50, 60]);
    assert!(conv.im2col(&x[..5], ZeroPoints::Uniform(0), &mut col).is_err());
}

#[test]
fn valid_conv_matches_definition() {
    // context_conv: 2 channels, k = 2, T = 4 -> 3 outputs
    let w = [1i8, 2, -1, 3];
    let x = [1i8, 2, 3, 4, 5, 6, 7, 8];
    let mut acc = [0i32; 3];
    let n = conv_valid(&w, |_| 100, &x, 2, 1, 2, 4, ZeroPoints::PerChannel(&[1, 5]), &mut acc).unwrap();
    assert_eq!(n, 3);
    // t=0: 1*(1-1) + 2*(2-1) + -1*(5-5) + 3*(6-5) = 5
    assert_eq!(acc, [105, 110, 115]);
    assert!(conv_valid(&w, |_| 0, &x, 2, 1, 5, 4, ZeroPoints::Uniform(0), &mut acc).is_err());
}

/// The time-major unfolding gives the channel-major one's columns exactly, for uniform and
/// per-channel zero points, every kernel size (the interleave fast paths 1..=4 and the
/// general one) and dilations whose taps reach before t = 0.
#[test]
fn time_major_im2col_equals_channel_major() {
    let mut rng = Rng::new(9);
    for _ in 0..400 {
        // now and then wider than the stack padding row (256 channels)
        let c_in = if rng.below(8) == 0 { 250 + rng.below(20) } else { 1 + rng.below(40) };
        let kernel = 1 + rng.below(6);
        let dilation = 1 << rng.below(4);
        let t_len = 1 + rng.below(14);
        let conv = CausalConv { c_in, c_out: 1, kernel, dilation, t_len };
        let x: Vec<i8> = (0..c_in * t_len).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let xt: Vec<i8> = (0..t_len * c_in).map(|i| x[(i % c_in) * t_len + i / c_in]).collect();
        let per: Vec<i32> = (0..c_in).map(|_| rng.below(256) as i32 - 128).collect();
        for zp in [ZeroPoints::Uniform(per[0]), ZeroPoints::PerChannel(&per)] {
            let mut want = vec![7i16; t_len * c_in * kernel];
            let mut got = vec![-7i16; t_len * c_in * kernel];
            conv.im2col(&x, zp, &mut want).unwrap();
            conv.im2col_time_major(&xt, zp, &mut got).unwrap();
            assert_eq!(got, want, "c_in {c_in} k {kernel} d {dilation} t {t_len}");
        }
    }
    let conv = CausalConv { c_in: 2, c_out: 1, kernel: 2, dilation: 1, t_len: 3 };
    assert!(conv.im2col_time_major(&[0; 5], ZeroPoints::Uniform(0), &mut [0; 12]).is_err());
    assert!(conv.im2col_time_major(&[0; 6], ZeroPoints::Uniform(0), &mut [0; 11]).is_err());
}

/// The u8 unfolding is the int16 one plus the offset `zp + 128`, element by element, for
/// every kernel size (fast paths 1..=4 and the general one) and causal padding.
#[test]
fn u8_im2col_is_the_int16_one_offset() {
    let mut rng = Rng::new(13);
    for _ in 0..400 {
        // now and then wider than the stack padding row (256 channels)
        let c_in = if rng.below(8) == 0 { 250 + rng.below(20) } else { 1 + rng.below(40) };
        let kernel = 1 + rng.below(6);
        let dilation = 1 << rng.below(4);
        let t_len = 1 + rng.below(14);
        let conv = CausalConv { c_in, c_out: 1, kernel, dilation, t_len };
        let xt: Vec<i8> = (0..t_len * c_in).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let zp = rng.below(256) as i32 - 128;
        let mut wide = vec![0i16; t_len * c_in * kernel];
        let mut bytes = vec![0u8; t_len * c_in * kernel];
        conv.im2col_time_major(&xt, ZeroPoints::Uniform(zp), &mut wide).unwrap();
        conv.im2col_time_major_u8(&xt, zp, &mut bytes).unwrap();
        for (i, (w, b)) in wide.iter().zip(&bytes).enumerate() {
            assert_eq!(*w as i32, *b as i32 - (zp + 128), "element {i}: c_in {c_in} k {kernel} d {dilation} t {t_len}");
        }
    }
    let conv = CausalConv { c_in: 2, c_out: 1, kernel: 2, dilation: 1, t_len: 3 };
    assert!(conv.im2col_time_major_u8(&[0; 6], 128, &mut [0; 12]).is_err());
    assert!(conv.im2col_time_major_u8(&[0; 6], 0, &mut [0; 11]).is_err());
}

/// Format v2's tap-major convolution gives v1's channel-major accumulators exactly
/// (tolerance 0) on every path, in both column forms (int16 with uniform or per-channel zero
/// points; u8 codes with a uniform one), for random shapes: dilations up to 16 so that whole
/// taps vanish (`(k-1-j)*d >= t_len`: that tap never reads a real input), widths up to 300
/// (past the 256 of the v1 unfolding's stack padding row) and the paper's 256 -> 256, k 4,
/// T 11 at d 1, 2, 4. Also checks that the tap-major product computes exactly the
/// non-padding MACs.
#[test]
fn tap_major_equals_channel_major_on_every_path() {
    let paths: Vec<Path> = common::paths_to_run("tap_major_equals_channel_major_on_every_path");
    let mut rng = Rng::new(21);
    let mut shapes: Vec<(usize, usize, usize, usize, usize)> = (0..300)
        .map(|_| {
            let c_in = if rng.below(10) == 0 { 250 + rng.below(50) } else { 1 + rng.below(40) };
            let c_out = 1 + rng.below(40);
            let kernel = 1 + rng.below(6);
            let dilation = 1 << rng.below(5);
            let t_len = 1 + rng.below(14);
            (c_in, c_out, kernel, dilation, t_len)
        })
        .collect();
    for d in [1, 2, 4] {
        shapes.push((256, 256, 4, d, 11));
    }
    shapes.push((3, 256, 4, 1, 11));
    shapes.push((256, 12, 4, 4, 11));
    let mut vanished = 0;
    let mut seen_paths = vec![];
    for (c_in, c_out, kernel, dilation, t_len) in shapes {
        let conv = CausalConv { c_in, c_out, kernel, dilation, t_len };
        let x: Vec<i8> = (0..t_len * c_in).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let w: Vec<i8> = (0..c_out * c_in * kernel).map(|_| (rng.below(255) as i32 - 127) as i8).collect();
        let w2 = common::to_tap_major(&w, c_out, c_in, kernel);
        let bias: Vec<i32> = (0..c_out).map(|_| rng.below(40000) as i32 - 20000).collect();
        let per: Vec<i32> = (0..c_in).map(|_| rng.below(256) as i32 - 128).collect();
        let uz = per[0];
        // the MACs the tap-major product runs: exactly the taps with t - (k-1-j)*d >= 0
        let mut valid = 0;
        for t in 0..t_len {
            for j in 0..kernel {
                if (kernel - 1 - j) * dilation <= t {
                    valid += c_in * c_out;
                }
            }
        }
        assert_eq!(conv.tap_major_macs(), valid, "c_in {c_in} c_out {c_out} k {kernel} d {dilation} t {t_len}");
        if (kernel - 1) * dilation >= t_len && kernel > 1 {
            vanished += 1;
        }
        let groups: Vec<_> = conv.tap_groups().collect();
        assert!(groups.len() <= kernel && groups.first().map(|g| g.0) == Some(0) && groups.last().map(|g| g.1) == Some(t_len));
        let mut col1 = vec![0i16; t_len * c_in * kernel];
        let mut col2 = vec![0i16; conv.tap_major_col_len()];
        let mut u1 = vec![0u8; t_len * c_in * kernel];
        let mut u2 = vec![0u8; conv.tap_major_col_len()];
        for &p in &paths {
            force_path(Some(p)).unwrap();
            assert_eq!(best_path(), p);
            if !seen_paths.contains(&p) {
                seen_paths.push(p);
            }
            for zp in [ZeroPoints::Uniform(uz), ZeroPoints::PerChannel(&per)] {
                let mut want = vec![0i32; t_len * c_out];
                let mut got = vec![1i32; t_len * c_out];
                conv.im2col_time_major(&x, zp, &mut col1).unwrap();
                conv.accumulate(&w, |o| bias[o], &col1, &mut want).unwrap();
                conv.im2col_tap_major(&x, zp, &mut col2).unwrap();
                conv.accumulate_tap_major(&w2, |o| bias[o], &col2, &mut got).unwrap();
                assert_eq!(got, want, "{p:?} int16 {zp:?}: c_in {c_in} c_out {c_out} k {kernel} d {dilation} t {t_len}");
            }
            let mut want = vec![0i32; t_len * c_out];
            let mut got = vec![-1i32; t_len * c_out];
            conv.im2col_time_major_u8(&x, uz, &mut u1).unwrap();
            conv.accumulate_u8(&w, |o| bias[o], &u1, uz, &mut want).unwrap();
            conv.im2col_tap_major_u8(&x, &mut u2).unwrap();
            conv.accumulate_tap_major_u8(&w2, |o| bias[o], &u2, uz, &mut got).unwrap();
            assert_eq!(got, want, "{p:?} u8: c_in {c_in} c_out {c_out} k {kernel} d {dilation} t {t_len}");
        }
    }
    force_path(None).unwrap();
    assert!(vanished >= 20, "only {vanished} shapes where a whole tap vanishes");
    eprintln!("tap-major vs channel-major, tolerance 0, bit for bit on paths {seen_paths:?} ({vanished} shapes with vanished taps)");
}

/// The tap-major pieces by hand: k = 3, d = 2, T = 5. t = 0, 1 see tap 2 only, t = 2, 3 taps
/// 1 and 2, t = 4 all three; the columns hold no padding; short buffers are refused.
#[test]
fn tap_major_groups_and_columns() {
    let conv = CausalConv { c_in: 1, c_out: 1, kernel: 3, dilation: 2, t_len: 5 };
    assert_eq!(conv.tap_groups().collect::<Vec<_>>(), vec![(0, 2, 2), (2, 4, 1), (4, 5, 0)]);
    assert_eq!(conv.tap_major_col_len(), 1 + 1 + 2 + 2 + 3);
    let x = [10i8, 20, 30, 40, 50];
    let mut col = [0i16; 9];
    conv.im2col_tap_major(&x, ZeroPoints::Uniform(1), &mut col).unwrap();
    // t0: x0; t1: x1; t2: x0 x2; t3: x1 x3; t4: x0 x2 x4 (minus zp 1)
    assert_eq!(col, [9, 19, 9, 29, 19, 39, 9, 29, 49]);
    let mut acc = [0i32; 5];
    // w2[j] = tap j: 100 * x[t-4] + 10 * x[t-2] + x[t]
    conv.accumulate_tap_major(&[100, 10, 1], |_| 7, &col, &mut acc).unwrap();
    assert_eq!(acc, [7 + 9, 7 + 19, 7 + 90 + 29, 7 + 190 + 39, 7 + 900 + 290 + 49]);
    assert!(conv.im2col_tap_major(&x, ZeroPoints::Uniform(0), &mut col[..8]).is_err());
    assert!(conv.im2col_tap_major(&x[..4], ZeroPoints::Uniform(0), &mut col).is_err());
    assert!(conv.accumulate_tap_major(&[1, 1], |_| 0, &col, &mut acc).is_err());
    assert!(conv.accumulate_tap_major(&[100, 10, 1], |_| 0, &col[..8], &mut acc).is_err());
    let mut u = [0u8; 9];
    conv.im2col_tap_major_u8(&x, &mut u).unwrap();
    assert_eq!(u[8], 50 + 128);
}
