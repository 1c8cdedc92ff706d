//! Integer matrix products, the multiply-accumulate core of every convolution and linear
//! layer (TFLite FULLY_CONNECTED / CONV_2D inner loop with the zero point taken out of
//! the activations first, as CMSIS-NN's `arm_q7_to_q15_with_offset` does):
//!
//! `out[c * rows + r] += Σ_{i < k} w[r * w_stride + i] * x[c * k + i]`
//!
//! with `w` int8 weights (row r = one output channel) and `x` int16 activation columns
//! (`q - zero_point`, in [-255, 255]). The sums are exact in i32 for `k` up to 66,000, so
//! every path below gives the same bits (`tests/kernels_gemm.rs` checks that): portable;
//! x86 AVX2, AVX-VNNI and AVX-512 VNNI (each detected at run time); AArch64 NEON (always
//! present there) and NEON with `sdot` (FEAT_DotProd, detected at run time); Cortex-M4
//! SMLAD. A second form, [`gemm_acc_u8`], takes the activations as u8 codes with an offset
//! (exact products of the codes, the offset taken off through the row's weight sum); it has
//! its own kernels on the paths with an 8-bit dot product (AVX-VNNI, AVX-512 VNNI,
//! NeonDot) and is computed portably elsewhere.
//!
//! The x86 and NEON paths tile 3 or 4 weight rows by 4 columns (12 or 16 accumulators in
//! registers, each weight vector sign-extended once and used for 4 columns), rows outer so
//! a weight strip stays in L1 while every column streams past it; a `k` that is not a
//! multiple of the vector width ends with one step over zero-padded copies of the tails
//! (staged once per call for the columns) instead of a scalar loop. `vpmaddubsw` (u8 x s8)
//! is not used: its i16 pair sums saturate for full-range codes, so it would not be exact.
//! `sdot` multiplies s8 by s8, so it serves only the code form (a code `u = q + 128` is the
//! s8 `q` after flipping its top bit); the int16 form's activations span [-255, 255] and run
//! on `smlal` on both NEON paths.

/// Which implementation ran / should run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path {
    /// Plain Rust, any target.
    Portable,
    /// `vpmovsxbw` + `vpmaddwd` + `vpaddd` (x86_64 with AVX2, detected at run time; needs
    /// `std`).
    Avx2,
    /// `vpmovsxbw` + AVX-VNNI `vpdpwssd` on ymm: the multiply and the accumulate fused
    /// (x86_64 with AVX-VNNI, detected at run time; needs `std`).
    AvxVnni,
    /// `vpmovsxbw` + AVX-512 VNNI `vpdpwssd` on zmm, 32 MACs per instruction (x86_64 with
    /// AVX-512 BW + VNNI, detected at run time; needs `std`).
    Avx512Vnni,
    /// `sxtb16` + `smlad` (Armv7E-M DSP extension).
    ArmDsp,
    /// `sxtl` + `smlal` / `smlal2`, 4 MACs per instruction (AArch64 Advanced SIMD, part of
    /// every aarch64 CPU: Raspberry Pi 3/4, Cortex-A53/A72).
    Neon,
    /// [`Path::Neon`] plus `sdot` for [`gemm_acc_u8`], 16 MACs per instruction (FEAT_DotProd:
    /// Raspberry Pi 5, Cortex-A76; detected at run time with `std`, or enabled at compile
    /// time with `-C target-feature=+dotprod`).
    NeonDot,
}

impl Path {
    /// Every path, in declaration order.
    pub const ALL: [Path; 7] = [Path::Portable, Path::Avx2, Path::AvxVnni, Path::Avx512Vnni, Path::ArmDsp, Path::Neon, Path::NeonDot];
}

/// Slices too short for the stated shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShapeError;

/// [`force_path`] was asked for a path this build or CPU cannot run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PathUnavailable {
    pub path: Path,
    /// Why, as [`unavailable_reason`] says it.
    pub reason: &'static str,
}

impl core::fmt::Display for PathUnavailable {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "path {:?} unavailable: {}", self.path, self.reason)
    }
}

static FORCED: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(0);

/// Makes [`gemm_acc`] (and the row kernels that follow its choice) use `path`, or with
/// `None` the detected best again: for benchmarks and tests comparing paths. A path this
/// machine lacks is refused (the forced path stays as it was), never run as another.
pub fn force_path(path: Option<Path>) -> Result<(), PathUnavailable> {
    let code = match path {
        None => 0,
        Some(p) => {
            if let Some(reason) = unavailable_reason(p) {
                return Err(PathUnavailable { path: p, reason });
            }
            1 + Path::ALL.iter().position(|&q| q == p).unwrap_or(0) as u8
        }
    };
    FORCED.store(code, core::sync::atomic::Ordering::Relaxed);
    Ok(())
}

/// The path [`gemm_acc`] uses: the forced one, else the fastest available here. Always one
/// this machine has.
pub fn best_path() -> Path {
    match FORCED.load(core::sync::atomic::Ordering::Relaxed) {
        0 => detected_path(),
        code => Path::ALL.get(code as usize - 1).copied().unwrap_or(Path::Portable),
    }
}

/// The fastest path available on this machine.
pub fn detected_path() -> Path {
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    {
        if has_avx512_vnni() {
            return Path::Avx512Vnni;
        }
        if has_avx_vnni() {
            return Path::AvxVnni;
        }
        if std::is_x86_feature_detected!("avx2") {
            return Path::Avx2;
        }
    }
    #[cfg(target_arch = "aarch64")]
    {
        return if has_dotprod() { Path::NeonDot } else { Path::Neon };
    }
    #[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
    {
        return Path::ArmDsp;
    }
    #[allow(unreachable_code)]
    Path::Portable
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn has_avx_vnni() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("avxvnni")
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn has_avx512_vnni() -> bool {
    std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512bw") && std::is_x86_feature_detected!("avx512vnni")
}

#[cfg(target_arch = "aarch64")]
fn has_dotprod() -> bool {
    #[cfg(target_feature = "dotprod")]
    return true;
    #[cfg(all(not(target_feature = "dotprod"), feature = "std"))]
    return std::arch::is_aarch64_feature_detected!("dotprod");
    #[allow(unreachable_code)]
    false
}

/// Why this machine cannot run `path` (`None`: it can), e.g. "CPU lacks avx_vnni".
pub fn unavailable_reason(path: Path) -> Option<&'static str> {
    match path {
        Path::Portable => None,
        Path::Avx2 | Path::AvxVnni | Path::Avx512Vnni => x86_missing(path),
        Path::Neon if cfg!(target_arch = "aarch64") => None,
        Path::NeonDot if cfg!(target_arch = "aarch64") => {
            #[cfg(target_arch = "aarch64")]
            if has_dotprod() {
                return None;
            }
            Some(if cfg!(feature = "std") { "CPU lacks dotprod" } else { "built without std or +dotprod: no CPU detection" })
        }
        Path::Neon | Path::NeonDot => Some("not an aarch64 build"),
        Path::ArmDsp if cfg!(all(target_arch = "arm", feature = "arm-dsp")) => None,
        Path::ArmDsp => Some("not an Armv7E-M build with the arm-dsp feature"),
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn x86_missing(path: Path) -> Option<&'static str> {
    let need: &[(bool, &'static str)] = match path {
        Path::Avx2 => &[(std::is_x86_feature_detected!("avx2"), "CPU lacks avx2")],
        Path::AvxVnni => &[(std::is_x86_feature_detected!("avx2"), "CPU lacks avx2"), (std::is_x86_feature_detected!("avxvnni"), "CPU lacks avx_vnni")],
        _ => &[
            (std::is_x86_feature_detected!("avx512f"), "CPU lacks avx512f"),
            (std::is_x86_feature_detected!("avx512bw"), "CPU lacks avx512bw"),
            (std::is_x86_feature_detected!("avx512vnni"), "CPU lacks avx512_vnni"),
        ],
    };
    need.iter().find(|(has, _)| !has).map(|(_, why)| *why)
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
fn x86_missing(_: Path) -> Option<&'static str> {
    Some(if cfg!(target_arch = "x86_64") { "built without std: no CPU detection" } else { "not an x86_64 build" })
}

/// Whether this machine can run `path` (else [`gemm_acc_with`] runs the portable code and
/// says so).
pub fn path_available(path: Path) -> bool {
    unavailable_reason(path).is_none()
}

fn check(w: &[i8], w_stride: usize, rows: usize, k: usize, x_len: usize, cols: usize, out: &[i32]) -> Result<(), ShapeError> {
    if rows == 0 || cols == 0 {
        return Ok(());
    }
    let w_need = (rows - 1).checked_mul(w_stride).and_then(|v| v.checked_add(k)).ok_or(ShapeError)?;
    let x_need = cols.checked_mul(k).ok_or(ShapeError)?;
    let o_need = cols.checked_mul(rows).ok_or(ShapeError)?;
    if w_stride < k || w.len() < w_need || x_len < x_need || out.len() < o_need {
        return Err(ShapeError);
    }
    Ok(())
}

/// The product on the [`best_path`].
#[inline]
pub fn gemm_acc(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) -> Result<(), ShapeError> {
    gemm_acc_with(best_path(), w, w_stride, rows, k, x, cols, out).map(|_| ())
}

/// The product on a chosen path. Returns the path whose kernels ran: `path`, or
/// [`Path::Portable`] when this machine lacks `path`.
#[allow(clippy::too_many_arguments)]
pub fn gemm_acc_with(path: Path, w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) -> Result<Path, ShapeError> {
    check(w, w_stride, rows, k, x.len(), cols, out)?;
    let path = if path_available(path) { path } else { Path::Portable };
    if rows == 0 || cols == 0 || k == 0 {
        return Ok(path);
    }
    // SAFETY (every arm): the path's ISA is present (`path_available` just above); the
    // shapes were checked by `check`.
    match path {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::Avx2 => unsafe { avx2::gemm(w, w_stride, rows, k, x, 0, cols, out) },
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::AvxVnni => unsafe { avx_vnni::gemm(w, w_stride, rows, k, x, 0, cols, out) },
        // shorter than one zmm step: the ymm loop wastes less on padding (AVX-512 F implies
        // AVX2)
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::Avx512Vnni if k < 32 => unsafe { avx2::gemm(w, w_stride, rows, k, x, 0, cols, out) },
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::Avx512Vnni => unsafe { avx512_vnni::gemm(w, w_stride, rows, k, x, 0, cols, out) },
        #[cfg(target_arch = "aarch64")]
        Path::Neon | Path::NeonDot => unsafe { neon::gemm(w, w_stride, rows, k, x, 0, cols, out) },
        #[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
        Path::ArmDsp => arm_dsp::gemm(w, w_stride, rows, k, x, cols, out),
        _ => portable(w, w_stride, rows, k, x, cols, out),
    }
    Ok(path)
}

/// The path of [`gemm_acc_u8`], when the [`best_path`] has an exact 8-bit product
/// (`vpdpbusd`: AVX-VNNI, AVX-512 VNNI; `sdot`: NeonDot); `None` elsewhere (use
/// [`gemm_acc`]).
pub fn u8_path() -> Option<Path> {
    match best_path() {
        p @ (Path::AvxVnni | Path::Avx512Vnni | Path::NeonDot) => Some(p),
        _ => None,
    }
}

/// `out[c * rows + r] += Σ_{i < k} w[r * w_stride + i] * (u[c * k + i] - z)`: the same
/// product with the activations as u8 codes offset by `z` (an int8 code `q` with zero point
/// `zp` is `u = q + 128`, `z = zp + 128`). `vpdpbusd` multiplies u8 by s8 and adds groups of
/// four into i32 without saturation (4 * 255 * 128 < 2^31), so this is exact too, with
/// twice the MACs per instruction of the i16 form; `z` times the row's weight sum is taken
/// off once per row. `sdot` multiplies s8 by s8: it takes the codes as `u - 128` (the top bit
/// flipped) and the offset as `z - 128` (4 * 128 * 128 per lane and step, exact likewise).
/// Returns the path whose kernels ran: `path` when it has such an instruction and this
/// machine has `path`, else [`Path::Portable`] (computed portably).
#[allow(clippy::too_many_arguments)]
pub fn gemm_acc_u8_with(path: Path, w: &[i8], w_stride: usize, rows: usize, k: usize, u: &[u8], z: i32, cols: usize, out: &mut [i32]) -> Result<Path, ShapeError> {
    check(w, w_stride, rows, k, u.len(), cols, out)?;
    let path = match path {
        Path::AvxVnni | Path::Avx512Vnni | Path::NeonDot if path_available(path) => path,
        _ => Path::Portable,
    };
    if rows == 0 || cols == 0 || k == 0 {
        return Ok(path);
    }
    // SAFETY (every arm): the path's ISA is present (`path_available` just above); the
    // shapes were checked by `check`.
    match path {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::AvxVnni => unsafe { avx_vnni_u8::gemm(w, w_stride, rows, k, u, z, cols, out) },
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        Path::Avx512Vnni => unsafe { avx512_vnni_u8::gemm(w, w_stride, rows, k, u, z, cols, out) },
        #[cfg(target_arch = "aarch64")]
        Path::NeonDot => unsafe { neon_dot_u8::gemm(w, w_stride, rows, k, u, z - 128, cols, out) },
        _ => {
            for r in 0..rows {
                let wr = &w[r * w_stride..r * w_stride + k];
                for c in 0..cols {
                    let s: i32 = wr.iter().zip(&u[c * k..c * k + k]).map(|(a, b)| *a as i32 * (*b as i32 - z)).sum();
                    out[c * rows + r] = out[c * rows + r].wrapping_add(s);
                }
            }
        }
    }
    Ok(path)
}

/// [`gemm_acc_u8_with`] on the [`best_path`].
#[allow(clippy::too_many_arguments)]
pub fn gemm_acc_u8(w: &[i8], w_stride: usize, rows: usize, k: usize, u: &[u8], z: i32, cols: usize, out: &mut [i32]) -> Result<(), ShapeError> {
    gemm_acc_u8_with(best_path(), w, w_stride, rows, k, u, z, cols, out).map(|_| ())
}

#[inline(always)]
fn dot_portable(w: &[i8], x: &[i16]) -> i32 {
    let mut s = 0i32;
    for (a, b) in w.iter().zip(x) {
        s += *a as i32 * *b as i32;
    }
    s
}

fn portable(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
    for r in 0..rows {
        let wr = &w[r * w_stride..r * w_stride + k];
        for c in 0..cols {
            out[c * rows + r] += dot_portable(wr, &x[c * k..c * k + k]);
        }
    }
}

/// The x86 and NEON paths share one tiled loop ([`tiled_gemm!`]); each module supplies its
/// accumulator type `V`, `STEP` and the primitives (`zero` accumulator, `ones` whose
/// loaded form is a vector of 1, `load_w` of `STEP` weights in the form `mac` takes,
/// `load_x` of as many activations, `mac` multiplying and adding into i32 lanes, `hsum`).
/// Every primitive is exact: `vpmaddwd` / `vpdpwssd` add two i16 products
/// (|w x| <= 128 * 255) into i32 without saturation, `smlal` adds one, `vpdpbusd` / `sdot`
/// four 8-bit ones, so each path gives the portable path's bits.
#[cfg(any(all(feature = "std", target_arch = "x86_64"), target_arch = "aarch64"))]
macro_rules! tiled_gemm {
    ($feat:literal, $x:ty, $rows:literal, $cols:literal) => {
        /// Columns whose k-tails are staged per pass (a stack buffer).
        const TAIL_COLS: usize = 64;

        /// `R` weight rows times `C` columns over `k_main` (a multiple of `STEP`), then one
        /// step over the zero-padded tails when `k` is not a multiple of `STEP`.
        #[target_feature(enable = $feat)]
        #[inline]
        unsafe fn block<const R: usize, const C: usize>(
            w: &[*const i8; R],
            w_tail: &[[i8; STEP]; R],
            x: &[*const $x; C],
            x_tail: &[*const $x; C],
            k_main: usize,
            has_tail: bool,
        ) -> [[i32; C]; R] {
            // SAFETY (whole fn): the caller's pointers are valid for `k_main` elements and the
            // tail pointers for `STEP`; the ISA is enabled by this fn's target_feature.
            unsafe {
                let mut acc = [[zero(); C]; R];
                let mut i = 0;
                while i < k_main {
                    // all-zero is a valid SIMD vector (plain integer lanes)
                    let mut wv = [core::mem::zeroed(); R];
                    for r in 0..R {
                        wv[r] = load_w(w[r].add(i));
                    }
                    for c in 0..C {
                        let xv = load_x(x[c].add(i));
                        for r in 0..R {
                            acc[r][c] = mac(acc[r][c], wv[r], xv);
                        }
                    }
                    i += STEP;
                }
                if has_tail {
                    let mut wv = [core::mem::zeroed(); R];
                    for r in 0..R {
                        wv[r] = load_w(w_tail[r].as_ptr());
                    }
                    for c in 0..C {
                        let xv = load_x(x_tail[c]);
                        for r in 0..R {
                            acc[r][c] = mac(acc[r][c], wv[r], xv);
                        }
                    }
                }
                let mut s = [[0i32; C]; R];
                for r in 0..R {
                    for c in 0..C {
                        s[r][c] = hsum(acc[r][c]);
                    }
                }
                s
            }
        }

        /// One `R`-row strip against columns `c0 .. c0 + n` (`n <= TAIL_COLS`), `C` at a time.
        #[target_feature(enable = $feat)]
        #[inline]
        #[allow(clippy::too_many_arguments)]
        unsafe fn strip<const R: usize>(
            w: &[i8],
            w_stride: usize,
            r0: usize,
            rows: usize,
            k: usize,
            x: &[$x],
            z: i32,
            c0: usize,
            n: usize,
            x_tail: &[[$x; STEP]; TAIL_COLS],
            out: &mut [i32],
        ) {
            let k_main = k - k % STEP;
            let has_tail = k_main < k;
            let mut w_rows = [w.as_ptr(); R];
            let mut w_tail = [[0i8; STEP]; R];
            for r in 0..R {
                let row = &w[(r0 + r) * w_stride..(r0 + r) * w_stride + k];
                w_rows[r] = row.as_ptr();
                if has_tail {
                    w_tail[r][..k - k_main].copy_from_slice(&row[k_main..]);
                }
            }
            // offset activations (x = u - z): subtract z * the row's weight sum, itself one
            // multiply-accumulate against a vector of ones per step
            let mut offset = [0i32; R];
            if z != 0 {
                let one = ones();
                let one_p = &one as *const _ as *const $x;
                let mut i = 0;
                let mut acc = [zero(); R];
                while i < k_main {
                    for r in 0..R {
                        // SAFETY: row r has k >= i + STEP readable weights; `one` is a
                        // vector of STEP elements.
                        acc[r] = mac(acc[r], unsafe { load_w(w_rows[r].add(i)) }, unsafe { load_x(one_p) });
                    }
                    i += STEP;
                }
                for r in 0..R {
                    if has_tail {
                        // SAFETY: the tail copy holds STEP weights.
                        acc[r] = mac(acc[r], unsafe { load_w(w_tail[r].as_ptr()) }, unsafe { load_x(one_p) });
                    }
                    offset[r] = hsum(acc[r]).wrapping_mul(z);
                }
            }
            macro_rules! run {
                ($c:literal, $j:expr) => {{
                    let j = $j;
                    let mut xs = [x.as_ptr(); $c];
                    let mut xt = [x.as_ptr(); $c];
                    for q in 0..$c {
                        xs[q] = x[(c0 + j + q) * k..].as_ptr();
                        xt[q] = x_tail[j + q].as_ptr();
                    }
                    // SAFETY: every row pointer has k readable elements, every column
                    // pointer k, every tail STEP (slices bounds-checked just above).
                    let s = unsafe { block::<R, $c>(&w_rows, &w_tail, &xs, &xt, k_main, has_tail) };
                    for q in 0..$c {
                        let col = &mut out[(c0 + j + q) * rows + r0..(c0 + j + q) * rows + r0 + R];
                        for r in 0..R {
                            col[r] = col[r].wrapping_add(s[r][q].wrapping_sub(offset[r]));
                        }
                    }
                }};
            }
            let mut j = 0;
            while j + $cols <= n {
                run!($cols, j);
                j += $cols;
            }
            match n - j {
                0 => {}
                1 => run!(1, j),
                2 => run!(2, j),
                3 => run!(3, j),
                4 => run!(4, j),
                5 => run!(5, j),
                _ => run!(6, j),
            }
        }

        /// The product with activations `x - z` (shapes already checked by `super::check`,
        /// `k > 0`).
        #[target_feature(enable = $feat)]
        #[allow(clippy::too_many_arguments)]
        pub unsafe fn gemm(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[$x], z: i32, cols: usize, out: &mut [i32]) {
            let k_main = k - k % STEP;
            // zero-padded tails: the padding's products are 0 whatever the offset, because
            // the weight tail is zero-padded too
            let mut x_tail = [[0 as $x; STEP]; TAIL_COLS];
            let mut c0 = 0;
            while c0 < cols {
                let n = (cols - c0).min(TAIL_COLS);
                if k_main < k {
                    for q in 0..n {
                        let c = c0 + q;
                        x_tail[q][..k - k_main].copy_from_slice(&x[c * k + k_main..c * k + k]);
                    }
                }
                let mut r = 0;
                while r + $rows <= rows {
                    // SAFETY: ISA enabled here; bounds are slice-checked inside.
                    unsafe { strip::<$rows>(w, w_stride, r, rows, k, x, z, c0, n, &x_tail, out) };
                    r += $rows;
                }
                while r < rows {
                    // SAFETY: as above.
                    unsafe { strip::<1>(w, w_stride, r, rows, k, x, z, c0, n, &x_tail, out) };
                    r += 1;
                }
                c0 += n;
            }
        }
    };
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx2 {
    //! `vpmovsxbw` + `vpmaddwd` + `vpaddd`, 16 MACs per multiply.
    use core::arch::x86_64::*;
    type V = __m256i;
    const STEP: usize = 16;

    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn zero() -> V {
        _mm256_setzero_si256()
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn ones() -> V {
        _mm256_set1_epi16(1)
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn load_w(p: *const i8) -> V {
        // SAFETY: the caller guarantees 16 readable bytes.
        unsafe { _mm256_cvtepi8_epi16(_mm_loadu_si128(p as *const __m128i)) }
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) unsafe fn load_x(p: *const i16) -> V {
        // SAFETY: the caller guarantees 16 readable i16.
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    fn mac(acc: V, w: V, x: V) -> V {
        _mm256_add_epi32(acc, _mm256_madd_epi16(w, x))
    }
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn hsum(v: V) -> i32 {
        let s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
        let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b01_00_11_10));
        let s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0b10_11_00_01));
        _mm_cvtsi128_si32(s)
    }
    tiled_gemm!("avx2", i16, 3, 4);
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx_vnni {
    //! `vpmovsxbw` + `vpdpwssd` ymm (the non-saturating form), 16 MACs per instruction;
    //! loads, zero and the horizontal sum are AVX2's.
    use super::avx2::{hsum, load_w, load_x, ones, zero};
    use core::arch::x86_64::*;
    type V = __m256i;
    const STEP: usize = 16;

    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    fn mac(acc: V, w: V, x: V) -> V {
        _mm256_dpwssd_avx_epi32(acc, w, x)
    }
    tiled_gemm!("avx2,avxvnni", i16, 3, 4);
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx512_vnni {
    //! `vpmovsxbw` ymm -> zmm + `vpdpwssd` zmm, 32 MACs per instruction.
    use core::arch::x86_64::*;
    type V = __m512i;
    const STEP: usize = 32;

    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn zero() -> V {
        _mm512_setzero_si512()
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn ones() -> V {
        _mm512_set1_epi16(1)
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn load_w(p: *const i8) -> V {
        // SAFETY: the caller guarantees 32 readable bytes.
        unsafe { _mm512_cvtepi8_epi16(_mm256_loadu_si256(p as *const __m256i)) }
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn load_x(p: *const i16) -> V {
        // SAFETY: the caller guarantees 32 readable i16.
        unsafe { _mm512_loadu_si512(p as *const __m512i) }
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn mac(acc: V, w: V, x: V) -> V {
        _mm512_dpwssd_epi32(acc, w, x)
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn hsum(v: V) -> i32 {
        _mm512_reduce_add_epi32(v)
    }
    tiled_gemm!("avx512f,avx512bw,avx512vnni", i16, 4, 4);
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx_vnni_u8 {
    //! `vpdpbusd` ymm on raw u8 activations and s8 weights, 32 MACs per instruction.
    use super::avx2::{hsum, zero};
    use core::arch::x86_64::*;
    type V = __m256i;
    const STEP: usize = 32;

    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    fn ones() -> V {
        _mm256_set1_epi8(1)
    }
    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    unsafe fn load_w(p: *const i8) -> V {
        // SAFETY: the caller guarantees 32 readable bytes.
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    unsafe fn load_x(p: *const u8) -> V {
        // SAFETY: the caller guarantees 32 readable bytes.
        unsafe { _mm256_loadu_si256(p as *const __m256i) }
    }
    #[target_feature(enable = "avx2,avxvnni")]
    #[inline]
    fn mac(acc: V, w: V, x: V) -> V {
        _mm256_dpbusd_avx_epi32(acc, x, w)
    }
    tiled_gemm!("avx2,avxvnni", u8, 3, 4);
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
mod avx512_vnni_u8 {
    //! `vpdpbusd` zmm on raw u8 activations and s8 weights, 64 MACs per instruction.
    use core::arch::x86_64::*;
    type V = __m512i;
    const STEP: usize = 64;

    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn zero() -> V {
        _mm512_setzero_si512()
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn ones() -> V {
        _mm512_set1_epi8(1)
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn load_w(p: *const i8) -> V {
        // SAFETY: the caller guarantees 64 readable bytes.
        unsafe { _mm512_loadu_si512(p as *const __m512i) }
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    unsafe fn load_x(p: *const u8) -> V {
        // SAFETY: the caller guarantees 64 readable bytes.
        unsafe { _mm512_loadu_si512(p as *const __m512i) }
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn mac(acc: V, w: V, x: V) -> V {
        _mm512_dpbusd_epi32(acc, x, w)
    }
    #[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
    #[inline]
    fn hsum(v: V) -> i32 {
        _mm512_reduce_add_epi32(v)
    }
    tiled_gemm!("avx512f,avx512bw,avx512vnni", u8, 4, 4);
}

#[cfg(target_arch = "aarch64")]
mod neon {
    //! `sxtl` (8 weights to i16) + `smlal` / `smlal2` (4 i16 products each into i32 lanes),
    //! 4 x 4 tiles: 16 accumulators, 4 weight vectors and a column in 32 registers.
    use core::arch::aarch64::*;
    type V = int32x4_t;
    const STEP: usize = 8;

    #[target_feature(enable = "neon")]
    #[inline]
    pub(super) fn zero() -> V {
        vdupq_n_s32(0)
    }
    #[target_feature(enable = "neon")]
    #[inline]
    fn ones() -> int16x8_t {
        vdupq_n_s16(1)
    }
    #[target_feature(enable = "neon")]
    #[inline]
    unsafe fn load_w(p: *const i8) -> int16x8_t {
        // SAFETY: the caller guarantees 8 readable bytes.
        vmovl_s8(unsafe { vld1_s8(p) })
    }
    #[target_feature(enable = "neon")]
    #[inline]
    unsafe fn load_x(p: *const i16) -> int16x8_t {
        // SAFETY: the caller guarantees 8 readable i16.
        unsafe { vld1q_s16(p) }
    }
    #[target_feature(enable = "neon")]
    #[inline]
    fn mac(acc: V, w: int16x8_t, x: int16x8_t) -> V {
        vmlal_high_s16(vmlal_s16(acc, vget_low_s16(w), vget_low_s16(x)), w, x)
    }
    #[target_feature(enable = "neon")]
    #[inline]
    pub(super) fn hsum(v: V) -> i32 {
        vaddvq_s32(v)
    }
    tiled_gemm!("neon", i16, 4, 4);
}

#[cfg(target_arch = "aarch64")]
mod neon_dot_u8 {
    //! `sdot` (16 s8 x s8 products into four i32 lanes) on the codes with their top bit
    //! flipped (`u ^ 0x80` read as s8 is `u - 128`, one `eor` per 16 codes loaded, shared by
    //! the tile's 4 rows); the caller passes the offset as `z - 128`. `sdot` is written as
    //! `asm!` because its intrinsic (`vdotq_s32`) is not stable Rust.
    use super::neon::{hsum, zero};
    use core::arch::aarch64::*;
    type V = int32x4_t;
    const STEP: usize = 16;

    /// Codes whose s8 form (after the flip in `load_x`) is 1.
    #[target_feature(enable = "neon,dotprod")]
    #[inline]
    fn ones() -> uint8x16_t {
        vdupq_n_u8(0x81)
    }
    #[target_feature(enable = "neon,dotprod")]
    #[inline]
    unsafe fn load_w(p: *const i8) -> int8x16_t {
        // SAFETY: the caller guarantees 16 readable bytes.
        unsafe { vld1q_s8(p) }
    }
    #[target_feature(enable = "neon,dotprod")]
    #[inline]
    unsafe fn load_x(p: *const u8) -> int8x16_t {
        // SAFETY: the caller guarantees 16 readable bytes.
        vreinterpretq_s8_u8(veorq_u8(unsafe { vld1q_u8(p) }, vdupq_n_u8(0x80)))
    }
    #[target_feature(enable = "neon,dotprod")]
    #[inline]
    fn mac(mut acc: V, w: int8x16_t, x: int8x16_t) -> V {
        // SAFETY: `sdot` only reads and writes these registers; FEAT_DotProd is enabled for
        // this function (and checked at run time by every caller of `gemm`).
        unsafe {
            core::arch::asm!(
                "sdot {acc:v}.4s, {w:v}.16b, {x:v}.16b",
                acc = inout(vreg) acc,
                w = in(vreg) w,
                x = in(vreg) x,
                options(pure, nomem, nostack, preserves_flags),
            );
        }
        acc
    }
    tiled_gemm!("neon,dotprod", u8, 4, 4);
}

#[cfg(all(target_arch = "arm", feature = "arm-dsp"))]
mod arm_dsp {
    //! `sxtb16` splits a weight word [w0 w1 w2 w3] into (w0, w2) and, rotated by 8,
    //! (w1, w3); each column is first copied with its activations permuted per group of
    //! four to [x0 x2 x1 x3], so one `ldrd` yields the matching (x0, x2), (x1, x3) pairs.
    //! Two columns share each weight load; unrolled twice: 20 instructions per 16 MACs in the
    //! inner loop.
    use core::arch::asm;

    const MAX_K: usize = 1024;

    #[repr(align(8))]
    struct Col([i16; MAX_K]);

    fn permute(x: &[i16], k4: usize, out: &mut Col) {
        let mut g = 0;
        while g < k4 {
            out.0[g] = x[g];
            out.0[g + 1] = x[g + 2];
            out.0[g + 2] = x[g + 1];
            out.0[g + 3] = x[g + 3];
            g += 4;
        }
    }

    pub fn gemm(w: &[i8], w_stride: usize, rows: usize, k: usize, x: &[i16], cols: usize, out: &mut [i32]) {
        if k > MAX_K {
            return super::portable(w, w_stride, rows, k, x, cols, out);
        }
        let k4 = k & !3;
        let groups = k4 / 4;
        let mut a = Col([0; MAX_K]);
        let mut b = Col([0; MAX_K]);
        let mut c = 0;
        while c < cols {
            let two = c + 1 < cols;
            let xa = &x[c * k..c * k + k];
            permute(xa, k4, &mut a);
            let xb = if two { &x[(c + 1) * k..(c + 2) * k] } else { xa };
            if two {
                permute(xb, k4, &mut b);
            }
            for r in 0..rows {
                let wr = &w[r * w_stride..r * w_stride + k];
                let (mut acc_a, mut acc_b) = (0i32, 0i32);
                if groups > 0 {
                    if two {
                        let (pairs, odd) = (groups / 2, groups % 2);
                        let (mut pw, mut pa, mut pb) = (wr.as_ptr(), a.0.as_ptr(), b.0.as_ptr());
                        if pairs > 0 {
                            // SAFETY: reads 2*pairs <= groups words of the weight row (in
                            // bounds: 4*groups = k4 <= k; unaligned LDR is allowed on
                            // Armv7-M) and as many double words of each 8-aligned permuted
                            // column (k4 <= MAX_K elements); pointers advance past them.
                            unsafe {
                                asm!(
                                    "2:",
                                    "ldr {w}, [{pw}], #4",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}], #8",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}], #8",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    "ldr {w}, [{pw}], #4",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}], #8",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}], #8",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    "subs {n}, {n}, #1",
                                    "bne 2b",
                                    pw = inout(reg) pw,
                                    pa = inout(reg) pa,
                                    pb = inout(reg) pb,
                                    n = inout(reg) pairs => _,
                                    w = out(reg) _,
                                    we = out(reg) _,
                                    t0 = out(reg) _,
                                    t1 = out(reg) _,
                                    aa = inout(reg) acc_a,
                                    ab = inout(reg) acc_b,
                                    options(nostack, readonly),
                                );
                            }
                        }
                        if odd == 1 {
                            // SAFETY: the last group, same bounds as above.
                            unsafe {
                                asm!(
                                    "ldr {w}, [{pw}]",
                                    "sxtb16 {we}, {w}",
                                    "sxtb16 {w}, {w}, ror #8",
                                    "ldrd {t0}, {t1}, [{pa}]",
                                    "smlad {aa}, {we}, {t0}, {aa}",
                                    "smlad {aa}, {w}, {t1}, {aa}",
                                    "ldrd {t0}, {t1}, [{pb}]",
                                    "smlad {ab}, {we}, {t0}, {ab}",
                                    "smlad {ab}, {w}, {t1}, {ab}",
                                    pw = in(reg) pw,
                                    pa = in(reg) pa,
                                    pb = in(reg) pb,
                                    w = out(reg) _,
                                    we = out(reg) _,
                                    t0 = out(reg) _,
                                    t1 = out(reg) _,
                                    aa = inout(reg) acc_a,
                                    ab = inout(reg) acc_b,
                                    options(nostack, readonly),
                                );
                            }
                        }
                    } else {
                        // SAFETY: as above, one column.
                        unsafe {
                            asm!(
                                "2:",
                                "ldr {w}, [{pw}], #4",
                                "sxtb16 {we}, {w}",
                                "sxtb16 {w}, {w}, ror #8",
                                "ldrd {t0}, {t1}, [{pa}], #8",
                                "smlad {aa}, {we}, {t0}, {aa}",
                                "smlad {aa}, {w}, {t1}, {aa}",
                                "subs {n}, {n}, #1",
                                "bne 2b",
                                pw = inout(reg) wr.as_ptr() => _,
                                pa = inout(reg) a.0.as_ptr() => _,
                                n = inout(reg) groups => _,
                                w = out(reg) _,
                                we = out(reg) _,
                                t0 = out(reg) _,
                                t1 = out(reg) _,
                                aa = inout(reg) acc_a,
                                options(nostack, readonly),
                            );
                        }
                    }
                }
                for i in k4..k {
                    acc_a += wr[i] as i32 * xa[i] as i32;
                    acc_b += wr[i] as i32 * xb[i] as i32;
                }
                out[c * rows + r] += acc_a;
                if two {
                    out[(c + 1) * rows + r] += acc_b;
                }
            }
            c += 2;
        }
    }
}
