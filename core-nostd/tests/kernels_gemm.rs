//! The int8 x int16 matrix kernel: every path is exact, so the tolerance is 0 against an
//! i64 reference, and the AVX2 path (when the CPU has it) is bit-identical to the portable.
#![allow(clippy::needless_range_loop)]
mod common;
use common::Rng;
use trajair_core::kernels::gemm::{best_path, gemm_acc_with, Path, ShapeError};

fn reference(w: &[i8], ws: usize, rows: usize, k: usize, x: &[i16], cols: usize, init: &[i32]) -> Vec<i32> {
    let mut out = init.to_vec();
    for c in 0..cols {
        for r in 0..rows {
            let s: i64 = (0..k).map(|i| w[r * ws + i] as i64 * x[c * k + i] as i64).sum();
            out[c * rows + r] = (out[c * rows + r] as i64 + s) as i32;
        }
    }
    out
}

#[test]
fn all_paths_equal_the_exact_reference() {
    let mut rng = Rng::new(3);
    let paths = [Path::Portable, best_path(), Path::Avx2];
    for _ in 0..300 {
        let rows = 1 + rng.below(37);
        let cols = 1 + rng.below(13);
        let k = 1 + rng.below(300);
        let ws = k + rng.below(5);
        let w: Vec<i8> = (0..rows * ws).map(|_| (rng.below(255) as i32 - 127) as i8).collect();
        let x: Vec<i16> = (0..cols * k).map(|_| (rng.below(511) as i32 - 255) as i16).collect();
        let init: Vec<i32> = (0..rows * cols).map(|_| rng.below(2000) as i32 - 1000).collect();
        let want = reference(&w, ws, rows, k, &x, cols, &init);
        for p in paths {
            let mut out = init.clone();
            gemm_acc_with(p, &w, ws, rows, k, &x, cols, &mut out).unwrap();
            assert_eq!(out, want, "{p:?} rows {rows} cols {cols} k {k}");
        }
    }
}

#[test]
fn extreme_values_do_not_overflow() {
    // k = 1024 (the paper's TCN), all products at the extreme 127 * 255
    let (rows, cols, k) = (3, 2, 1024);
    let w = vec![-127i8; rows * k];
    let x = vec![-255i16; cols * k];
    let mut out = vec![0; rows * cols];
    gemm_acc_with(best_path(), &w, k, rows, k, &x, cols, &mut out).unwrap();
    assert!(out.iter().all(|&v| v == 127 * 255 * 1024));
}

#[test]
fn short_slices_are_an_error() {
    let mut out = vec![0; 4];
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 7], 4, 2, 4, &[0; 8], 2, &mut out), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 4, 2, 4, &[0; 7], 2, &mut out), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 4, 2, 4, &[0; 8], 2, &mut out[..3]), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 3, 2, 4, &[0; 8], 2, &mut out), Err(ShapeError));
}
