//! Dilated causal 1-D convolution (PyTorch `Conv1d` with left padding `(k-1)*d` of real
//! zeros followed by a chomp, as in TrajAirNet's TCN; `docs/model-format.md` 4.3):
//!
//! `acc[o, t] = bias[o] + Σ_c Σ_{j<k} w[o, c, j] * (x[c, t - (k-1-j)*d] - zp[c])`
//!
//! where a tap with a negative time index contributes 0. Two weight layouts:
//!
//! * **channel-major** (format v1, PyTorch's `[C_out, C_in, k]`): the input is first
//!   unfolded ("im2col") into int16 columns `col[t][c*k + j]` with the zero point removed
//!   and the causal padding as explicit zeros, so each output is one row of the weight
//!   matrix times one column ([`super::gemm`], on its paths);
//! * **tap-major** (format v2, `[C_out, k, C_in]`, `w2[o, j, c] = w[o, c, j]`;
//!   `docs/model-format.md` 4.3): for output t the taps `j < first(t) = max(0, k-1-t/d)`
//!   read padding, and they are a prefix of every weight row, so the valid taps
//!   `first(t)..k` are the contiguous row suffix `w2[o, first*C_in..]`. The outputs are
//!   grouped by `first(t)` (at most `k` groups of consecutive t) and each group is one GEMM
//!   over only its valid taps, with columns `col[(j - first)*C_in + c]`: the padding's
//!   products are never computed. They are exactly 0 in the integer sum (the zero point is
//!   removed before the product), so both layouts give bit-identical accumulators on every
//!   path; `tests/kernels_conv1d.rs` checks that with tolerance 0.
//!
//! Activations are channel-major `x[c * t_len + t]` or time-major `x[t * c_in + c]` (the
//! TCN's layout between layers). The unfoldings are plain Rust on every path: the
//! time-major interleaves are vectorised by the compiler (`st2`/`st3`/`st4` on AArch64), the
//! tap-major ones are whole-row copies, and unfolding costs about 1/`c_out` of the product
//! it feeds, so they have no hand-written SIMD variants.
use super::gemm::{self, ShapeError};

/// Input channels up to which the time-major unfoldings use a stack row of zero-point codes
/// for the causal padding (the TCN's 256; wider inputs take a per-element path).
const PAD_ROW_CODES: usize = 256;

/// Zero points of an input: one for the whole tensor or one per channel.
#[derive(Clone, Copy, Debug)]
pub enum ZeroPoints<'a> {
    Uniform(i32),
    PerChannel(&'a [i32]),
}

impl ZeroPoints<'_> {
    #[inline(always)]
    pub fn get(&self, c: usize) -> i32 {
        match self {
            ZeroPoints::Uniform(z) => *z,
            ZeroPoints::PerChannel(z) => z.get(c).copied().unwrap_or(0),
        }
    }
}

/// Shape of one causal convolution.
#[derive(Clone, Copy, Debug)]
pub struct CausalConv {
    pub c_in: usize,
    pub c_out: usize,
    pub kernel: usize,
    pub dilation: usize,
    pub t_len: usize,
}

impl CausalConv {
    /// Length of one unfolded column.
    pub const fn col_len(&self) -> usize {
        self.c_in * self.kernel
    }

    /// Unfolds `x` (`[c_in][t_len]` codes) into `col` (`[t_len][c_in*kernel]`, int16).
    pub fn im2col(&self, x: &[i8], zp: ZeroPoints<'_>, col: &mut [i16]) -> Result<(), ShapeError> {
        let kl = self.col_len();
        if x.len() < self.c_in * self.t_len || col.len() < kl * self.t_len {
            return Err(ShapeError);
        }
        let (k, d) = (self.kernel, self.dilation.max(1));
        if k == 0 {
            return Ok(());
        }
        for t in 0..self.t_len {
            // taps j < first look before t = 0: the causal padding, real zeros
            let first = (k - 1).saturating_sub(t / d);
            let dst = &mut col[t * kl..(t + 1) * kl];
            for (c, (taps, xc)) in dst.chunks_exact_mut(k).zip(x.chunks_exact(self.t_len)).enumerate() {
                let z = zp.get(c);
                // (a select per tap: `fill` on a few elements becomes a memset call)
                for (j, v) in taps.iter_mut().enumerate() {
                    *v = if j < first { 0 } else { (xc[t - (k - 1 - j) * d] as i32 - z) as i16 };
                }
            }
        }
        Ok(())
    }

    /// [`Self::im2col`] of a time-major input (`x[t * c_in + c]`, the layout the TCN keeps
    /// between layers because the GEMM writes `acc[t * c_out + o]`): the same columns. Each
    /// column is `kernel` whole input rows interleaved, so with a uniform zero point it is a
    /// plain interleave of widened rows (vectorised), with a row of zero-point codes standing
    /// in for the causal padding.
    pub fn im2col_time_major(&self, x: &[i8], zp: ZeroPoints<'_>, col: &mut [i16]) -> Result<(), ShapeError> {
        let kl = self.col_len();
        let (k, d, c_in) = (self.kernel, self.dilation.max(1), self.c_in);
        if x.len() < c_in * self.t_len || col.len() < kl * self.t_len {
            return Err(ShapeError);
        }
        if k == 0 || c_in == 0 {
            return Ok(());
        }
        const PAD_ROW: usize = PAD_ROW_CODES;
        let uniform = match zp {
            ZeroPoints::Uniform(z) if (-128..=127).contains(&z) && c_in <= PAD_ROW => Some(z),
            _ => None,
        };
        let Some(z) = uniform else {
            for t in 0..self.t_len {
                let first = (k - 1).saturating_sub(t / d);
                for (c, taps) in col[t * kl..(t + 1) * kl].chunks_exact_mut(k).enumerate() {
                    let zc = zp.get(c);
                    for (j, v) in taps.iter_mut().enumerate() {
                        *v = if j < first { 0 } else { (x[(t - (k - 1 - j) * d) * c_in + c] as i32 - zc) as i16 };
                    }
                }
            }
            return Ok(());
        };
        let pad = [z as i8; PAD_ROW];
        for t in 0..self.t_len {
            let row = |j: usize| {
                let back = (k - 1 - j) * d;
                if back <= t {
                    &x[(t - back) * c_in..(t - back + 1) * c_in]
                } else {
                    &pad[..c_in]
                }
            };
            let dst = &mut col[t * kl..(t + 1) * kl];
            match k {
                1 => interleave::<1>([row(0)], z, dst),
                2 => interleave::<2>([row(0), row(1)], z, dst),
                3 => interleave::<3>([row(0), row(1), row(2)], z, dst),
                4 => interleave::<4>([row(0), row(1), row(2), row(3)], z, dst),
                _ => {
                    for (c, taps) in dst.chunks_exact_mut(k).enumerate() {
                        for (j, v) in taps.iter_mut().enumerate() {
                            *v = (row(j)[c] as i32 - z) as i16;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// [`Self::im2col_time_major`] for a uniform zero point `zp`, as u8 codes `q + 128`
    /// (the causal padding is `zp + 128`, i.e. real zero) for [`super::gemm::gemm_acc_u8`]
    /// with offset `zp + 128`: no widening, half the bytes.
    pub fn im2col_time_major_u8(&self, x: &[i8], zp: i32, col: &mut [u8]) -> Result<(), ShapeError> {
        let kl = self.col_len();
        let (k, d, c_in) = (self.kernel, self.dilation.max(1), self.c_in);
        if x.len() < c_in * self.t_len || col.len() < kl * self.t_len || !(-128..=127).contains(&zp) {
            return Err(ShapeError);
        }
        if k == 0 || c_in == 0 {
            return Ok(());
        }
        const PAD_ROW: usize = PAD_ROW_CODES;
        if c_in > PAD_ROW {
            for t in 0..self.t_len {
                for (c, taps) in col[t * kl..(t + 1) * kl].chunks_exact_mut(k).enumerate() {
                    for (j, v) in taps.iter_mut().enumerate() {
                        let back = (k - 1 - j) * d;
                        let q = if back <= t { x[(t - back) * c_in + c] as i32 } else { zp };
                        *v = (q + 128) as u8;
                    }
                }
            }
            return Ok(());
        }
        let pad = [zp as i8; PAD_ROW];
        for t in 0..self.t_len {
            let row = |j: usize| {
                let back = (k - 1 - j) * d;
                if back <= t {
                    &x[(t - back) * c_in..(t - back + 1) * c_in]
                } else {
                    &pad[..c_in]
                }
            };
            let dst = &mut col[t * kl..(t + 1) * kl];
            match k {
                1 => interleave_u8::<1>([row(0)], dst),
                2 => interleave_u8::<2>([row(0), row(1)], dst),
                3 => interleave_u8::<3>([row(0), row(1), row(2)], dst),
                4 => interleave_u8::<4>([row(0), row(1), row(2), row(3)], dst),
                _ => {
                    for (c, taps) in dst.chunks_exact_mut(k).enumerate() {
                        for (j, v) in taps.iter_mut().enumerate() {
                            *v = (row(j)[c] as u8) ^ 0x80;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// [`Self::accumulate`] from u8 columns of [`Self::im2col_time_major_u8`] (`zp` the
    /// input's zero point).
    pub fn accumulate_u8(&self, w: &[i8], bias: impl Fn(usize) -> i32, col: &[u8], zp: i32, acc: &mut [i32]) -> Result<(), ShapeError> {
        let n = self.c_out * self.t_len;
        if acc.len() < n {
            return Err(ShapeError);
        }
        bias_rows(self.c_out, bias, &mut acc[..n]);
        let kl = self.col_len();
        gemm::gemm_acc_u8(w, kl, self.c_out, kl, col, zp + 128, self.t_len, &mut acc[..n])
    }

    /// The int32 accumulators `acc[t * c_out + o]` (bias included) from unfolded columns.
    pub fn accumulate(&self, w: &[i8], bias: impl Fn(usize) -> i32, col: &[i16], acc: &mut [i32]) -> Result<(), ShapeError> {
        let n = self.c_out * self.t_len;
        if acc.len() < n {
            return Err(ShapeError);
        }
        bias_rows(self.c_out, bias, &mut acc[..n]);
        let kl = self.col_len();
        gemm::gemm_acc(w, kl, self.c_out, kl, col, self.t_len, &mut acc[..n])
    }

    /// Taps of output `t` that read before t = 0 (the causal padding): `j < first_tap(t)`.
    #[inline]
    pub const fn first_tap(&self, t: usize) -> usize {
        let d = if self.dilation == 0 { 1 } else { self.dilation };
        (self.kernel.saturating_sub(1)).saturating_sub(t / d)
    }

    /// The tap-major groups: `(t0, t1, first)` for the maximal runs `t0..t1` of outputs
    /// sharing [`Self::first_tap`] (`first` non-increasing in t, so at most `kernel` runs),
    /// in time order.
    pub fn tap_groups(&self) -> TapGroups {
        TapGroups { conv: *self, t: 0 }
    }

    /// Length of the tap-major columns of all outputs (only the valid taps):
    /// `Σ_t (kernel - first_tap(t)) * c_in`.
    pub fn tap_major_col_len(&self) -> usize {
        self.tap_groups().map(|(t0, t1, first)| (t1 - t0) * (self.kernel - first) * self.c_in).sum()
    }

    /// Multiply-accumulates of the tap-major product (the valid taps only), bias excluded.
    pub fn tap_major_macs(&self) -> usize {
        self.tap_major_col_len() * self.c_out
    }

    /// Unfolds a time-major input (`x[t * c_in + c]`) into tap-major int16 columns for
    /// [`Self::accumulate_tap_major`]: group by group ([`Self::tap_groups`]), output t's
    /// column is `col[(j - first) * c_in + c] = x[t - (k-1-j)*d][c] - zp[c]` for the valid
    /// taps `first..k` only, packed one after the other (length
    /// [`Self::tap_major_col_len`]).
    pub fn im2col_tap_major(&self, x: &[i8], zp: ZeroPoints<'_>, col: &mut [i16]) -> Result<(), ShapeError> {
        self.for_each_tap_major_row(x, col.len(), |off, src| {
            let dst = &mut col[off..off + src.len()];
            match zp {
                ZeroPoints::Uniform(z) => {
                    for (v, q) in dst.iter_mut().zip(src) {
                        *v = (*q as i32 - z) as i16;
                    }
                }
                ZeroPoints::PerChannel(_) => {
                    for (c, (v, q)) in dst.iter_mut().zip(src).enumerate() {
                        *v = (*q as i32 - zp.get(c)) as i16;
                    }
                }
            }
        })
    }

    /// The walk both tap-major unfoldings share: for each output (group by group) and each
    /// of its valid taps, the input row it reads and where its column piece starts. Checks
    /// the input and a column buffer of `col_len` against the shape first.
    fn for_each_tap_major_row(&self, x: &[i8], col_len: usize, mut piece: impl FnMut(usize, &[i8])) -> Result<(), ShapeError> {
        let (k, d, c_in) = (self.kernel, self.dilation.max(1), self.c_in);
        if x.len() < c_in * self.t_len || col_len < self.tap_major_col_len() {
            return Err(ShapeError);
        }
        let mut off = 0;
        for (t0, t1, first) in self.tap_groups() {
            for t in t0..t1 {
                for j in first..k {
                    piece(off, &x[(t - (k - 1 - j) * d) * c_in..][..c_in]);
                    off += c_in;
                }
            }
        }
        Ok(())
    }

    /// [`Self::im2col_tap_major`] as u8 codes `q + 128` (the zero point is taken off by
    /// [`Self::accumulate_tap_major_u8`] through the row's weight sum, of the valid taps
    /// only), for [`super::gemm::gemm_acc_u8`]: plain row copies with the sign bit flipped.
    pub fn im2col_tap_major_u8(&self, x: &[i8], col: &mut [u8]) -> Result<(), ShapeError> {
        self.for_each_tap_major_row(x, col.len(), |off, src| {
            for (v, q) in col[off..off + src.len()].iter_mut().zip(src) {
                *v = (*q as u8) ^ 0x80;
            }
        })
    }

    /// The int32 accumulators `acc[t * c_out + o]` (bias included) from tap-major weights
    /// `w2[o * k * c_in + j * c_in + c]` and the columns of [`Self::im2col_tap_major`]: one
    /// GEMM per tap group over the row suffixes `w2[o, first * c_in..]` (row stride
    /// `k * c_in`).
    pub fn accumulate_tap_major(&self, w: &[i8], bias: impl Fn(usize) -> i32, col: &[i16], acc: &mut [i32]) -> Result<(), ShapeError> {
        self.tap_major_gemm(w, bias, acc, |wg, stride, len, off, cols, out| {
            let x = col.get(off..off + cols * len).ok_or(ShapeError)?;
            gemm::gemm_acc(wg, stride, self.c_out, len, x, cols, out)
        })
    }

    /// [`Self::accumulate_tap_major`] from the u8 columns of [`Self::im2col_tap_major_u8`]
    /// (`zp` the input's uniform zero point).
    pub fn accumulate_tap_major_u8(&self, w: &[i8], bias: impl Fn(usize) -> i32, col: &[u8], zp: i32, acc: &mut [i32]) -> Result<(), ShapeError> {
        self.tap_major_gemm(w, bias, acc, |wg, stride, len, off, cols, out| {
            let u = col.get(off..off + cols * len).ok_or(ShapeError)?;
            gemm::gemm_acc_u8(wg, stride, self.c_out, len, u, zp + 128, cols, out)
        })
    }

    /// Bias rows, then `product(w_suffix, w_stride, k_len, col_offset, cols, acc_rows)` once
    /// per tap group.
    fn tap_major_gemm(
        &self,
        w: &[i8],
        bias: impl Fn(usize) -> i32,
        acc: &mut [i32],
        mut product: impl FnMut(&[i8], usize, usize, usize, usize, &mut [i32]) -> Result<(), ShapeError>,
    ) -> Result<(), ShapeError> {
        let n = self.c_out * self.t_len;
        let kl = self.col_len();
        if acc.len() < n || w.len() < self.c_out * kl {
            return Err(ShapeError);
        }
        bias_rows(self.c_out, bias, &mut acc[..n]);
        if kl == 0 || self.c_out == 0 {
            return Ok(());
        }
        let mut off = 0;
        for (t0, t1, first) in self.tap_groups() {
            let len = (self.kernel - first) * self.c_in;
            let cols = t1 - t0;
            product(&w[first * self.c_in..self.c_out * kl], kl, len, off, cols, &mut acc[t0 * self.c_out..t1 * self.c_out])?;
            off += cols * len;
        }
        Ok(())
    }
}

/// Every row of `c_out` accumulators set to the bias (the first row computed, then copied).
fn bias_rows(c_out: usize, bias: impl Fn(usize) -> i32, acc: &mut [i32]) {
    if c_out == 0 {
        return;
    }
    let (first, rest) = acc.split_at_mut(c_out.min(acc.len()));
    for (o, a) in first.iter_mut().enumerate() {
        *a = bias(o);
    }
    for row in rest.chunks_mut(c_out) {
        row.copy_from_slice(&first[..row.len()]);
    }
}

/// Iterator of [`CausalConv::tap_groups`].
#[derive(Clone, Debug)]
pub struct TapGroups {
    conv: CausalConv,
    t: usize,
}

impl Iterator for TapGroups {
    type Item = (usize, usize, usize);

    fn next(&mut self) -> Option<Self::Item> {
        let c = &self.conv;
        if self.t >= c.t_len || c.kernel == 0 {
            return None;
        }
        let (t0, first) = (self.t, c.first_tap(self.t));
        let mut t1 = t0 + 1;
        while t1 < c.t_len && c.first_tap(t1) == first {
            t1 += 1;
        }
        self.t = t1;
        Some((t0, t1, first))
    }
}

/// `dst[c * K + j] = rows[j][c] - z`: `K` rows of codes interleaved and widened.
#[inline(always)]
fn interleave<const K: usize>(rows: [&[i8]; K], z: i32, dst: &mut [i16]) {
    let n = rows.iter().map(|r| r.len()).min().unwrap_or(0).min(dst.len() / K);
    let rows = rows.map(|r| &r[..n]);
    for (c, taps) in dst[..n * K].chunks_exact_mut(K).enumerate() {
        for j in 0..K {
            taps[j] = (rows[j][c] as i32 - z) as i16;
        }
    }
}

/// `dst[c * K + j] = rows[j][c] + 128` as u8 (flipping the sign bit).
#[inline(always)]
fn interleave_u8<const K: usize>(rows: [&[i8]; K], dst: &mut [u8]) {
    let n = rows.iter().map(|r| r.len()).min().unwrap_or(0).min(dst.len() / K);
    let rows = rows.map(|r| &r[..n]);
    for (c, taps) in dst[..n * K].chunks_exact_mut(K).enumerate() {
        for j in 0..K {
            taps[j] = (rows[j][c] as u8) ^ 0x80;
        }
    }
}

/// A plain "valid" convolution with one output row per `t` in `0..=t_len-kernel`
/// (`context_conv`): `acc[o, t] = bias[o] + Σ_c Σ_j w[o,c,j] * (x[c, t+j] - zp[c])`.
/// Tiny (2 -> 1 channels), so scalar. Returns the output length.
#[allow(clippy::too_many_arguments)]
pub fn conv_valid(
    w: &[i8],
    bias: impl Fn(usize) -> i32,
    x: &[i8],
    c_in: usize,
    c_out: usize,
    kernel: usize,
    t_len: usize,
    zp: ZeroPoints<'_>,
    acc: &mut [i32],
) -> Result<usize, ShapeError> {
    if kernel == 0 || kernel > t_len {
        return Err(ShapeError);
    }
    let t_out = t_len - kernel + 1;
    if w.len() < c_out * c_in * kernel || x.len() < c_in * t_len || acc.len() < c_out * t_out {
        return Err(ShapeError);
    }
    for o in 0..c_out {
        for t in 0..t_out {
            let mut s = bias(o);
            for c in 0..c_in {
                let z = zp.get(c);
                for j in 0..kernel {
                    s += w[(o * c_in + c) * kernel + j] as i32 * (x[c * t_len + t + j] as i32 - z);
                }
            }
            acc[o * t_out + t] = s;
        }
    }
    Ok(t_out)
}
