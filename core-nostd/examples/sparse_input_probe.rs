//! Would skipping the zero inputs of a TCN convolution pay on AVX2? A measurement, not a
//! kernel the model uses (README, "Against ONNX Runtime"): 56-69 % of the inputs of the
//! paper TCN's `conv2` layers are exact zeros (ReLU outputs), so a kernel that multiplies
//! only the non-zero inputs does a third to a half of the multiply-accumulates.
//!
//! Both sides compute `out[c][o] = Σ_i w[o][i] * x[c][i]` for one 256 x 1024 layer (4 taps x
//! 256 channels, the paper TCN's) over 8 columns, exactly (asserted equal):
//! * dense: [`gemm::gemm_acc_with`] on [`Path::Avx2`], the model's product (3 x 4 tiles,
//!   `vpmovsxbw` + `vpmaddwd`, each widened weight vector used for 4 columns);
//! * sparse: per column, the list of non-zero inputs taken two at a time; the two inputs'
//!   weight columns (a transposed `[i][o]` copy) interleaved (`vpunpck*bw`), widened and
//!   multiplied by the pair of inputs (`vpmaddwd`), 64 outputs in registers per pass.
//!   Each weight is used for one column only, so every multiply needs its own load and
//!   interleave.
//!
//! `cargo run --release -p trajair-core --features std --example sparse_input_probe -- [ZERO_SHARE ...]`
//! prints, per share of zero inputs, the best of 5 x 2,000 repetitions of each side.
#[cfg(target_arch = "x86_64")]
mod probe {
    use std::arch::x86_64::*;
    use std::time::Instant;
    use trajair_core::kernels::gemm::{gemm_acc_with, Path};

    const C_OUT: usize = 256;
    const K: usize = 1024;
    const COLS: usize = 8;

    /// `out[o] += Σ_{i: x[i] != 0} wt[i * C_OUT + o] * x[i]` for one column.
    ///
    /// # Safety
    /// AVX2 must be available; `wt` holds `K * C_OUT`, `x` `K`, `out` `C_OUT` elements.
    #[target_feature(enable = "avx2")]
    unsafe fn sparse_column(wt: &[i8], x: &[i16], nonzero: &mut Vec<usize>, out: &mut [i32]) {
        nonzero.clear();
        nonzero.extend(x.iter().enumerate().filter(|(_, v)| **v != 0).map(|(i, _)| i));
        let odd = nonzero.len() % 2 == 1;
        if odd {
            // a partner with input 0: its products add nothing
            nonzero.push(nonzero[0]);
        }
        let last = nonzero.len() / 2 - usize::from(odd && !nonzero.is_empty());
        for o0 in (0..C_OUT).step_by(64) {
            // SAFETY: every pointer below stays inside wt (i < K, o0 + 64 <= C_OUT) and out.
            unsafe {
                let mut acc = [_mm256_setzero_si256(); 8];
                for (n, pair) in nonzero.chunks_exact(2).enumerate() {
                    let (ia, ib) = (pair[0], pair[1]);
                    let xb = if odd && n == last { 0 } else { x[ib] as u16 as u32 };
                    let both = _mm256_set1_epi32(((xb << 16) | x[ia] as u16 as u32) as i32);
                    let (pa, pb) = (wt.as_ptr().add(ia * C_OUT + o0), wt.as_ptr().add(ib * C_OUT + o0));
                    for q in 0..4 {
                        let wa = _mm_loadu_si128(pa.add(16 * q) as *const __m128i);
                        let wb = _mm_loadu_si128(pb.add(16 * q) as *const __m128i);
                        let lo = _mm256_cvtepi8_epi16(_mm_unpacklo_epi8(wa, wb));
                        let hi = _mm256_cvtepi8_epi16(_mm_unpackhi_epi8(wa, wb));
                        acc[2 * q] = _mm256_add_epi32(acc[2 * q], _mm256_madd_epi16(lo, both));
                        acc[2 * q + 1] = _mm256_add_epi32(acc[2 * q + 1], _mm256_madd_epi16(hi, both));
                    }
                }
                for (q, a) in acc.iter().enumerate() {
                    let dst = out.as_mut_ptr().add(o0 + 8 * q) as *mut __m256i;
                    _mm256_storeu_si256(dst, _mm256_add_epi32(_mm256_loadu_si256(dst), *a));
                }
            }
        }
    }

    pub fn run(shares: &[f64]) {
        if !std::is_x86_feature_detected!("avx2") {
            eprintln!("sparse_input_probe: this CPU has no AVX2");
            std::process::exit(3);
        }
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let w: Vec<i8> = (0..C_OUT * K).map(|_| next() as i8).collect();
        let mut wt = vec![0i8; C_OUT * K];
        for o in 0..C_OUT {
            for i in 0..K {
                wt[i * C_OUT + o] = w[o * K + i];
            }
        }
        for &share in shares {
            let x: Vec<i16> = (0..COLS * K)
                .map(|_| {
                    let r = next();
                    if ((r % 10_000) as f64) < share * 10_000.0 { 0 } else { ((r >> 20) % 511) as i16 - 255 }
                })
                .collect();
            let (mut dense, mut sparse) = (vec![0i32; COLS * C_OUT], vec![0i32; COLS * C_OUT]);
            let mut nonzero = Vec::with_capacity(K + 1);
            let run_dense = |out: &mut [i32]| {
                out.fill(0);
                gemm_acc_with(Path::Avx2, &w, K, C_OUT, K, &x, COLS, out).expect("shape");
            };
            let mut run_sparse = |out: &mut [i32]| {
                out.fill(0);
                for (c, o) in out.chunks_exact_mut(C_OUT).enumerate() {
                    // SAFETY: AVX2 checked above; the shapes are the constants'.
                    unsafe { sparse_column(&wt, &x[c * K..(c + 1) * K], &mut nonzero, o) };
                }
            };
            run_dense(&mut dense);
            run_sparse(&mut sparse);
            assert_eq!(dense, sparse, "the sparse product differs from the dense one");
            let (mut best_dense, mut best_sparse) = (f64::MAX, f64::MAX);
            for _ in 0..5 {
                let t = Instant::now();
                for _ in 0..2000 {
                    run_dense(&mut dense);
                }
                best_dense = best_dense.min(t.elapsed().as_secs_f64() / 2000.0);
                let t = Instant::now();
                for _ in 0..2000 {
                    run_sparse(&mut sparse);
                }
                best_sparse = best_sparse.min(t.elapsed().as_secs_f64() / 2000.0);
            }
            println!(
                "{{\"zero_share\": {share}, \"dense_us\": {:.1}, \"sparse_us\": {:.1}, \"sparse_speedup\": {:.2}}}",
                best_dense * 1e6,
                best_sparse * 1e6,
                best_dense / best_sparse
            );
        }
    }
}

fn main() {
    let shares: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().expect("a share of zero inputs, 0..1")).collect();
    let shares = if shares.is_empty() { vec![0.0, 0.56, 0.69, 0.8] } else { shares };
    #[cfg(target_arch = "x86_64")]
    probe::run(&shares);
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = shares;
        eprintln!("sparse_input_probe: x86_64 only");
        std::process::exit(3);
    }
}
