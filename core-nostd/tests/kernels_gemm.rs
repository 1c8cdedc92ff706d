//! The int8 x int16 matrix kernel: every path is exact, so the tolerance is 0 against an
//! i64 reference, and every path this build and CPU can run (x86 AVX2, AVX-VNNI, AVX-512
//! VNNI; AArch64 NEON, NEON + `sdot`) is bit-identical to the portable one. A path the
//! CPU lacks is not run, and each test says so (`-- --nocapture` shows the lines); every
//! call asserts the path that really ran.
#![allow(clippy::needless_range_loop)]
mod common;
use common::{paths_to_run, Rng};
use trajair_core::kernels::gemm::{best_path, force_path, gemm_acc_u8_with, gemm_acc_with, path_available, unavailable_reason, Path, ShapeError};

/// Runs `p` (which must have been found available) and checks it is the path that ran.
#[allow(clippy::too_many_arguments)]
fn run(p: Path, w: &[i8], ws: usize, rows: usize, k: usize, x: &[i16], cols: usize, init: &[i32]) -> Vec<i32> {
    let mut out = init.to_vec();
    assert_eq!(gemm_acc_with(p, w, ws, rows, k, x, cols, &mut out).unwrap(), p);
    out
}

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
    let paths = paths_to_run("all_paths_equal_the_exact_reference");
    assert!(paths.contains(&best_path()));
    for _ in 0..300 {
        let rows = 1 + rng.below(37);
        let cols = 1 + rng.below(13);
        let k = 1 + rng.below(300);
        let ws = k + rng.below(5);
        let w: Vec<i8> = (0..rows * ws).map(|_| (rng.below(255) as i32 - 127) as i8).collect();
        let x: Vec<i16> = (0..cols * k).map(|_| (rng.below(511) as i32 - 255) as i16).collect();
        let init: Vec<i32> = (0..rows * cols).map(|_| rng.below(2000) as i32 - 1000).collect();
        let want = reference(&w, ws, rows, k, &x, cols, &init);
        let portable = run(Path::Portable, &w, ws, rows, k, &x, cols, &init);
        assert_eq!(portable, want, "portable rows {rows} cols {cols} k {k}");
        for &p in &paths {
            assert_eq!(run(p, &w, ws, rows, k, &x, cols, &init), portable, "{p:?} rows {rows} cols {cols} k {k}");
        }
    }
}

/// The model's own shapes (TCN k = 24 / 48 / 256 / 1024 with 11 or 33 columns, GAT k = 139,
/// decoder k = 531) and column counts past the 64-column tail staging and every remainder
/// of the 4-column tile, with row counts leaving every remainder of the row tiles.
#[test]
fn model_shapes_and_tile_remainders_equal_the_reference() {
    let mut rng = Rng::new(11);
    let paths = paths_to_run("model_shapes_and_tile_remainders_equal_the_reference");
    let shapes = [(256, 24, 11), (256, 1024, 11), (12, 1024, 33), (13, 48, 11), (139, 256, 3), (256, 139, 5), (37, 531, 7), (5, 33, 70), (7, 31, 129), (6, 64, 6)];
    for (rows, k, cols) in shapes {
        let ws = k + (rows % 3);
        let w: Vec<i8> = (0..rows * ws).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let x: Vec<i16> = (0..cols * k).map(|_| (rng.below(511) as i32 - 255) as i16).collect();
        let init: Vec<i32> = (0..rows * cols).map(|_| rng.below(2000) as i32 - 1000).collect();
        let want = reference(&w, ws, rows, k, &x, cols, &init);
        for &p in &paths {
            assert_eq!(run(p, &w, ws, rows, k, &x, cols, &init), want, "{p:?} rows {rows} cols {cols} k {k}");
        }
    }
}

#[test]
fn extreme_values_do_not_overflow() {
    // k = 1024 (the paper's TCN), all products at the extreme 127 * 255, on every path
    let (rows, cols, k) = (5, 6, 1024);
    let paths = paths_to_run("extreme_values_do_not_overflow");
    for (wv, xv) in [(-127i8, -255i16), (127, -255), (-128, 255)] {
        let w = vec![wv; rows * k];
        let x = vec![xv; cols * k];
        for &p in &paths {
            let out = run(p, &w, k, rows, k, &x, cols, &vec![0; rows * cols]);
            assert!(out.iter().all(|&v| v == wv as i32 * xv as i32 * 1024), "{p:?} {wv} {xv}");
        }
    }
}

/// The detected path is one this CPU has, and the fastest: a SIMD one on x86_64 with AVX2
/// and on every aarch64 CPU (NeonDot exactly when the CPU has dotprod).
#[test]
fn detected_path_is_available() {
    let p = trajair_core::kernels::gemm::detected_path();
    assert!(path_available(p), "{p:?}");
    eprintln!("detected path: {p:?}");
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        assert_ne!(p, Path::Portable);
    }
    #[cfg(target_arch = "aarch64")]
    assert_eq!(p, if std::arch::is_aarch64_feature_detected!("dotprod") { Path::NeonDot } else { Path::Neon });
}

/// A path this machine lacks is refused by `force_path` (which then keeps the path it had)
/// and reported as portable by `gemm_acc_with`, never run under its own name; every path it
/// has can be forced and then is the one in use.
#[test]
fn unavailable_paths_are_refused_not_pretended() {
    let before = best_path();
    let mut in_use = before;
    let (mut refused, mut forced) = (vec![], vec![]);
    for p in Path::ALL {
        match unavailable_reason(p) {
            Some(why) => {
                let err = force_path(Some(p)).unwrap_err();
                assert_eq!((err.path, err.reason), (p, why));
                assert_eq!(best_path(), in_use, "refusing {p:?} changed the path in use");
                let mut out = vec![0; 4];
                assert_eq!(gemm_acc_with(p, &[1; 8], 4, 2, 4, &[2; 8], 2, &mut out), Ok(Path::Portable));
                assert_eq!(out, [8; 4]);
                refused.push(p);
            }
            None => {
                force_path(Some(p)).unwrap();
                assert_eq!(best_path(), p);
                in_use = p;
                forced.push(p);
            }
        }
    }
    force_path(None).unwrap();
    assert_eq!(best_path(), before);
    eprintln!("forced and in use: {forced:?}; refused: {refused:?}");
    // one build never has all paths (ArmDsp and the x86 ones exclude each other)
    assert!(!refused.is_empty() && forced.contains(&Path::Portable));
}

#[test]
fn short_slices_are_an_error() {
    let mut out = vec![0; 4];
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 7], 4, 2, 4, &[0; 8], 2, &mut out), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 4, 2, 4, &[0; 7], 2, &mut out), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 4, 2, 4, &[0; 8], 2, &mut out[..3]), Err(ShapeError));
    assert_eq!(gemm_acc_with(Path::Portable, &[0; 8], 3, 2, 4, &[0; 8], 2, &mut out), Err(ShapeError));
}

/// The u8-activation form (`vpdpbusd` on the VNNI paths, `sdot` on NeonDot, portable
/// elsewhere) equals the exact reference on `u - z`, for random shapes (every tile and
/// k-tail remainder of the 16-, 32- and 64-wide steps), the model's shapes and the extreme
/// codes; each call reports the path that ran (portable for a path without such a kernel).
#[test]
fn u8_form_equals_the_exact_reference_on_every_path() {
    let mut rng = Rng::new(5);
    let paths = paths_to_run("u8_form_equals_the_exact_reference_on_every_path");
    let ran = |p: Path| if matches!(p, Path::AvxVnni | Path::Avx512Vnni | Path::NeonDot) { p } else { Path::Portable };
    let mut shapes: Vec<(usize, usize, usize)> = (0..300).map(|_| (1 + rng.below(37), 1 + rng.below(300), 1 + rng.below(13))).collect();
    shapes.extend([(256, 1024, 11), (12, 1024, 11), (12, 48, 11), (256, 1024, 33), (5, 64, 70), (7, 65, 3)]);
    for (rows, k, cols) in shapes {
        let ws = k + rng.below(5);
        let w: Vec<i8> = (0..rows * ws).map(|_| (rng.below(256) as i32 - 128) as i8).collect();
        let u: Vec<u8> = (0..cols * k).map(|_| rng.below(256) as u8).collect();
        let z = rng.below(256) as i32;
        let x: Vec<i16> = u.iter().map(|&v| (v as i32 - z) as i16).collect();
        let init: Vec<i32> = (0..rows * cols).map(|_| rng.below(2000) as i32 - 1000).collect();
        let want = reference(&w, ws, rows, k, &x, cols, &init);
        for &p in &paths {
            let mut out = init.clone();
            assert_eq!(gemm_acc_u8_with(p, &w, ws, rows, k, &u, z, cols, &mut out).unwrap(), ran(p));
            assert_eq!(out, want, "{p:?} rows {rows} cols {cols} k {k} z {z}");
        }
    }
    for (wv, uv, z) in [(-128i8, 255u8, 0), (127, 255, 0), (-128, 0, 255), (127, 0, 255), (-128, 0, 0), (-128, 255, 255)] {
        let (rows, cols, k) = (5, 6, 1024);
        let (w, u) = (vec![wv; rows * k], vec![uv; cols * k]);
        for &p in &paths {
            let mut out = vec![0; rows * cols];
            assert_eq!(gemm_acc_u8_with(p, &w, k, rows, k, &u, z, cols, &mut out).unwrap(), ran(p));
            assert!(out.iter().all(|&v| v == wv as i32 * (uv as i32 - z) * 1024), "{p:?} {wv} {uv} {z}");
        }
    }
    let mut out = vec![0; 4];
    for p in [Path::Avx512Vnni, Path::NeonDot] {
        assert_eq!(gemm_acc_u8_with(p, &[0; 8], 4, 2, 4, &[0; 7], 0, 2, &mut out), Err(ShapeError));
    }
}
