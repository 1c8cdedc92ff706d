//! Int8 TrajAirNet: the model file read in place (`docs/model-format.md`, versions 1 and 2)
//! and the integer forward pass built from [`crate::kernels`].
//!
//! The two versions differ only in the layout of the TCN's `conv1` / `conv2` weights
//! (format section 9): v1 `[C_out, C_in, k]` runs the channel-major convolution (every tap,
//! the causal padding as zeros), v2 `[C_out, k, C_in]` the tap-major one that skips the
//! padding taps. The weights are borrowed from the file and the core has no heap, so a v1
//! file cannot be re-laid out at load time (the paper model's TCN weights are 0.8 MB, more
//! than any scratch here); it keeps its own kernel path, with bit-identical results.
//!
//! * [`Model::parse`] checks magic, version, header, CRC-32, every table entry, every
//!   tensor's dtype / shape against the configuration and the compile-time capacities, and
//!   every requantisation multiplier; a bad file is a [`ModelError`], never a panic.
//! * Scratch memory is a [`Scratch<N>`] sized at compile time for `N` agents
//!   (`N <= MAX_AGENTS = 8`); nothing is allocated.
//! * Best-of-N as the paper does it: [`Model::encode`] runs the TCN, wind and GAT stages
//!   once per scene; [`Model::decode`] runs the decoder and Verlet integration once per
//!   latent sample (a z from [`ZGenerator`] / the caller, or learned mode k).
use core::fmt::Write as _;

use crate::kernels::activation::{leaky_relu_i32, QParams};
use crate::kernels::conv1d::{conv_valid, CausalConv, ZeroPoints};
use crate::kernels::gemm::{self, ShapeError};
use crate::kernels::requant::{apply_rows, quantize_input, relu_requant_add_rows, requant8_rows, ChannelMultipliers, Multiplier};
use crate::kernels::softmax::{attention_softmax, SoftmaxMode};
use crate::kernels::verlet;

/// Agents per scene the scratch memory can hold at most.
pub const MAX_AGENTS: usize = 8;
/// Observed points (paper 11).
pub const MAX_T: usize = 12;
/// Output points (paper 12).
pub const MAX_Q: usize = 16;
/// Whether the scratch is cut to the firmware's size (feature `mcu-capacity`): room for the
/// `edge-w` configuration of issue 17 (TCN 128 channels, GAT width 184 and hidden 96,
/// latent 16, decoder 320) and little more, not the paper's (which does not fit the M4's
/// flash anyway). With the TCN's and the GAT's buffers sharing storage ([`TCN_WORDS`]) that
/// is 8 agents in about 46 KB, under the 52 KB the narrower `m4` capacities took before.
/// Capacities change no arithmetic; a model beyond them is refused by [`Model::parse`].
const MCU: bool = cfg!(feature = "mcu-capacity");
/// TCN channels of any block.
pub const MAX_TCN_CHANNELS: usize = if MCU { 128 } else { 256 };
/// TCN blocks.
pub const MAX_TCN_BLOCKS: usize = 8;
/// `input channels * kernel` of any TCN convolution (paper 256 * 4).
pub const MAX_COL: usize = if MCU { 512 } else { 1024 };
/// GAT heads.
pub const MAX_HEADS: usize = 32;
/// GAT hidden size per head (`edge-w` 96).
pub const MAX_GAT_HIDDEN: usize = if MCU { 128 } else { 512 };
/// GAT width G (= TCN output * T + wind features; paper 139, `edge-w` 184, the `edge-wb`
/// experiment 271: host only so far).
pub const MAX_GAT_WIDTH: usize = if MCU { 184 } else { 384 };
/// Latent size Z.
pub const MAX_LATENT: usize = if MCU { 32 } else { 256 };
/// Decoder layer width (320 under `mcu-capacity`: `edge-w`; the row buffers are sized by
/// the dense input, 32 + 2 x 184 = 400, so this costs no RAM).
pub const MAX_DECODER: usize = if MCU { 320 } else { 512 };
/// Decoder layers.
pub const MAX_DECODER_LAYERS: usize = 8;
/// linear_decoder input P.
pub const MAX_MLP: usize = 64;
/// Learned modes K.
pub const MAX_MODES: usize = 16;
/// Wind features W.
pub const MAX_WIND_OUT: usize = 32;
/// Model input channels (6 in the `agent` frame).
pub const MAX_TRAJ_CHANNELS: usize = 6;
const MAX_DENSE_IN: usize = MAX_LATENT + 2 * MAX_GAT_WIDTH;
const MAX_ROW: usize = if MAX_DENSE_IN > MAX_DECODER { MAX_DENSE_IN } else { MAX_DECODER };

/// Format identification.
pub const MAGIC: [u8; 8] = *b"TRJAIRQ8";
/// The version the exporter writes (tap-major TCN weights).
pub const FORMAT_VERSION: u16 = 2;
/// The oldest version still read (channel-major TCN weights).
pub const MIN_FORMAT_VERSION: u16 = 1;
const HEADER_SIZE: usize = 128;
const ENTRY_SIZE: usize = 100;
/// Position unit of the Verlet integration: 1 mm in km.
pub const POSITION_UNIT_KM: f64 = 1e-6;

/// Why a model file was rejected (or a call's arguments were).
#[derive(Clone, Debug, PartialEq)]
pub enum ModelError {
    TooShort,
    BadMagic,
    UnsupportedVersion(u16),
    BadHeader(&'static str),
    SizeMismatch { header: u32, actual: usize },
    BadChecksum { stored: u32, computed: u32 },
    BadConfig(&'static str),
    BadTensorEntry { index: usize, what: &'static str },
    DuplicateTensor { index: usize },
    MissingTensor(heapless::String<64>),
    TensorDtype(heapless::String<64>),
    TensorShape(heapless::String<64>),
    BadMultiplier(heapless::String<64>),
    /// A call asked for more agents than the scratch holds, or none.
    AgentCount(usize),
    /// A latent vector of the wrong length, or a mode index out of range.
    BadLatent,
    /// Internal shape inconsistency (a bug, reported instead of panicking).
    Shape,
}

impl From<ShapeError> for ModelError {
    fn from(_: ShapeError) -> Self {
        ModelError::Shape
    }
}

impl core::fmt::Display for ModelError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ModelError::TooShort => write!(f, "model file too short"),
            ModelError::BadMagic => write!(f, "not a trajair int8 model (bad magic)"),
            ModelError::UnsupportedVersion(v) => write!(f, "unsupported model format version {v}"),
            ModelError::BadHeader(w) => write!(f, "bad model header: {w}"),
            ModelError::SizeMismatch { header, actual } => {
                write!(f, "model file size {actual} differs from the header's {header}")
            }
            ModelError::BadChecksum { stored, computed } => {
                write!(f, "model CRC-32 mismatch: stored {stored:08x}, computed {computed:08x}")
            }
            ModelError::BadConfig(w) => write!(f, "bad model configuration: {w}"),
            ModelError::BadTensorEntry { index, what } => write!(f, "bad tensor table entry {index}: {what}"),
            ModelError::DuplicateTensor { index } => write!(f, "duplicate tensor name at entry {index}"),
            ModelError::MissingTensor(n) => write!(f, "missing tensor {n}"),
            ModelError::TensorDtype(n) => write!(f, "tensor {n} has the wrong dtype"),
            ModelError::TensorShape(n) => write!(f, "tensor {n} has the wrong shape"),
            ModelError::BadMultiplier(n) => write!(f, "tensor {n} holds an invalid requantisation multiplier"),
            ModelError::AgentCount(n) => write!(f, "{n} agents: must be 1..=scratch capacity"),
            ModelError::BadLatent => write!(f, "latent vector or mode index does not fit the model"),
            ModelError::Shape => write!(f, "internal shape error"),
        }
    }
}

impl core::error::Error for ModelError {}

/// Tensor element types of the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    I8 = 1,
    I32 = 2,
    F32 = 3,
    U8 = 4,
}

impl Dtype {
    fn from_code(c: u8) -> Option<Self> {
        Some(match c {
            1 => Dtype::I8,
            2 => Dtype::I32,
            3 => Dtype::F32,
            4 => Dtype::U8,
            _ => return None,
        })
    }
    fn size(self) -> usize {
        match self {
            Dtype::I8 | Dtype::U8 => 1,
            Dtype::I32 | Dtype::F32 => 4,
        }
    }
}

/// How z is obtained (`latent` flag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LatentKind {
    Cvae,
    Modes,
}

/// Input frame (`frame` flag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputFrame {
    Absolute,
    Agent,
}

/// The configuration of the header (section 2 of the format).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub softmax: SoftmaxMode,
    pub latent: LatentKind,
    pub frame: InputFrame,
    pub obs_len: usize,
    pub pred_len: usize,
    pub traj_channels: usize,
    pub tcn_kernel: usize,
    pub tcn_blocks: usize,
    pub tcn_channels: [usize; MAX_TCN_BLOCKS],
    pub wind_in: usize,
    pub wind_kernel: usize,
    pub wind_out: usize,
    pub heads: usize,
    pub hidden: usize,
    pub gat_width: usize,
    pub latent_size: usize,
    pub modes: usize,
    pub decoder_layers: usize,
    pub decoder_sizes: [usize; MAX_DECODER_LAYERS],
    pub mlp: usize,
    pub leaky_slope: f32,
}

impl Config {
    /// Output channels of the last TCN block.
    pub fn tcn_out(&self) -> usize {
        self.tcn_channels[self.tcn_blocks.saturating_sub(1).min(MAX_TCN_BLOCKS - 1)]
    }
    /// Input length of the decoder (z + c).
    pub fn decoder_in(&self) -> usize {
        self.latent_size + 2 * self.gat_width
    }
    /// Multiply-accumulates of one scene encode (TCN with padded taps, wind, GAT) for
    /// `agents` agents, and of one decode: for benchmarks and the instruction counts.
    pub fn macs(&self, agents: usize) -> (u64, u64) {
        let t = self.obs_len as u64;
        let a = agents as u64;
        let k = self.tcn_kernel as u64;
        let mut tcn = 0u64;
        let mut c_in = self.traj_channels as u64;
        for &c in &self.tcn_channels[..self.tcn_blocks] {
            let c = c as u64;
            tcn += t * c * c_in * k + t * c * c * k;
            if c_in != c {
                tcn += t * c * c_in;
            }
            c_in = c;
        }
        let g = self.gat_width as u64;
        let f = self.hidden as u64;
        let h = self.heads as u64;
        let gat = h * (a * g * f + 2 * a * f + a * a * f) + a * h * f * g + 2 * a * g + a * a * g;
        let mut dec = 0u64;
        let mut d_in = self.decoder_in() as u64;
        for &d in &self.decoder_sizes[..self.decoder_layers] {
            dec += d_in * d as u64;
            d_in = d as u64;
        }
        dec += 3 * (self.mlp as u64) * (self.pred_len as u64);
        (a * tcn + gat, a * dec)
    }
}

/// Little-endian i32 values viewed in place (any alignment).
#[derive(Clone, Copy, Debug)]
struct I32s<'a>(&'a [u8]);

impl I32s<'_> {
    #[inline(always)]
    fn get(&self, i: usize) -> i32 {
        match self.0.get(4 * i..4 * i + 4) {
            Some(b) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            None => 0,
        }
    }
}

fn as_i8(b: &[u8]) -> &[i8] {
    // SAFETY: i8 and u8 have the same size, alignment and validity (every bit pattern).
    unsafe { core::slice::from_raw_parts(b.as_ptr() as *const i8, b.len()) }
}

fn lut_ref(b: &[u8]) -> Option<&[i8; 256]> {
    as_i8(b).try_into().ok()
}

#[derive(Clone, Copy, Debug)]
struct TensorRef<'a> {
    dtype: Dtype,
    rank: usize,
    shape: [usize; 4],
    data: &'a [u8],
    qp: QParams,
}

/// One integer layer: int8 weights `[rows, row_len]`, int32 bias, per-row multiplier.
#[derive(Clone, Copy, Debug)]
struct Dense<'a> {
    w: &'a [i8],
    rows: usize,
    row_len: usize,
    bias: I32s<'a>,
    requant: I32s<'a>,
    out: QParams,
}

impl Dense<'_> {
    #[inline(always)]
    fn mult(&self, r: usize) -> Multiplier {
        Multiplier::new(self.requant.get(2 * r), self.requant.get(2 * r + 1)).unwrap_or(Multiplier::ZERO)
    }
    fn init_acc(&self, cols: usize, acc: &mut [i32]) -> Result<(), ModelError> {
        let n = cols * self.rows;
        let acc = acc.get_mut(..n).ok_or(ModelError::Shape)?;
        let (first, rest) = acc.split_at_mut(self.rows.min(n));
        for (r, a) in first.iter_mut().enumerate() {
            *a = self.bias.get(r);
        }
        for col in rest.chunks_exact_mut(self.rows) {
            col.copy_from_slice(first);
        }
        Ok(())
    }
    /// `acc[c][r] = bias[r] + W[r] . x[c]`.
    fn run(&self, x: &[i16], cols: usize, acc: &mut [i32]) -> Result<(), ModelError> {
        self.init_acc(cols, acc)?;
        gemm::gemm_acc(self.w, self.row_len, self.rows, self.row_len, x, cols, acc)?;
        Ok(())
    }
    /// `acc[c][r] -> out[c][r]` int8 codes.
    fn requant_to(&self, acc: &[i32], cols: usize, relu: bool, out: &mut [i8]) -> Result<(), ModelError> {
        let n = cols * self.rows;
        let (acc, out) = (acc.get(..n).ok_or(ModelError::Shape)?, out.get_mut(..n).ok_or(ModelError::Shape)?);
        // blocks of rows: their multipliers decoded once, then each column's slice of the
        // block through the row kernel (a small stack buffer, whatever `rows` is)
        const BLOCK: usize = 64;
        let mut m: ChannelMultipliers<BLOCK> = ChannelMultipliers::new();
        let mut r0 = 0;
        while r0 < self.rows {
            let nb = (self.rows - r0).min(BLOCK);
            m.fill(nb, |r| self.mult(r0 + r));
            for c in 0..cols {
                let base = c * self.rows + r0;
                requant8_rows(&acc[base..base + nb], &m, self.out.zero_point, relu, &mut out[base..base + nb]);
            }
            r0 += nb;
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug)]
enum Residual<'a> {
    Downsample(Dense<'a>),
    Identity(I32s<'a>),
}

#[derive(Clone, Copy, Debug)]
struct Block<'a> {
    conv: CausalConv,
    /// `conv1` / `conv2` weights `[C_out, k, C_in]` (v2) rather than `[C_out, C_in, k]` (v1).
    tap_major: bool,
    conv1: Dense<'a>,
    conv2: Dense<'a>,
    residual: Residual<'a>,
    lut: &'a [i8; 256],
    out: QParams,
}

#[derive(Clone, Copy, Debug)]
struct GatLayer<'a> {
    w: Dense<'a>,
    a: &'a [i8],
    softmax: Multiplier,
    aggregate: Multiplier,
    pre: QParams,
    lut: &'a [i8; 256],
    out: QParams,
}

#[derive(Clone, Copy, Debug)]
struct DecoderLayer<'a> {
    dense: Dense<'a>,
    lut: &'a [i8; 256],
    out: QParams,
}

/// One agent's observed inputs in the TrajAir runway frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AgentInput {
    /// (x, y, z) km, index 0 = t-10 s ... `obs_len-1` = t.
    pub obs: [[f64; 3]; MAX_T],
    /// (wx, wy) m/s at the same times.
    pub wind: [[f64; 2]; MAX_T],
}

/// One agent's predicted points (x, y, z) km, +10 s ... (`pred_len` used).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AgentPrediction {
    pub points: [[f64; 3]; MAX_Q],
}

/// Where a decoder pass takes its latent from.
#[derive(Clone, Copy, Debug)]
pub enum Latent<'z> {
    /// int8 codes of z (`latent.z` quantisation), length Z.
    Codes(&'z [i8]),
    /// Learned mode k (latent=modes).
    Mode(usize),
}

/// Per-agent frame transform (the `agent` frame's rotation; identity otherwise).
#[derive(Clone, Copy, Debug, Default)]
struct AgentFrame {
    cos: f64,
    sin: f64,
    origin: [f64; 3],
    first_mm: [i32; 3],
    last_mm: [i32; 3],
}

/// `a` or `b`, whichever is larger (for the shared storage's sizes).
const fn max_of(a: usize, b: usize) -> usize {
    if a > b {
        a
    } else {
        b
    }
}

/// The TCN's buffers (`acc`, `resid` in words; `col` in halves; `act_x`, `act_h` in bytes)
/// live only while one agent is encoded, and the GAT's and decoder's (`dacc`, `out_acc`;
/// `wide2`; `hh`, `codes`) only after every agent is: so the two sets take the same storage
/// in turn, one array per element type (safe slices, no reinterpretation). Every buffer is
/// written before it is read within its phase, so what the other phase left there changes
/// no result (`model_roundtrip`'s dirty-scratch test). The GAT's side is sized for
/// [`MAX_AGENTS`] whatever `N` is (stable Rust cannot size an array by `max(N, ..)`); a
/// smaller `N` costs host memory only. Under `mcu-capacity` this is what lets a wider model
/// fit the receiver's 128 KiB of SRAM.
const TCN_WORDS: usize = 2 * MAX_T * MAX_TCN_CHANNELS;
const HEAD_WORDS: usize = MAX_AGENTS * (MAX_ROW + OUT_ACC_WIDTH);
/// `out_acc` holds the GAT output layer's accumulators while encoding, then the first
/// decoder layer's context part (see [`Model::decode`]).
const OUT_ACC_WIDTH: usize = max_of(MAX_GAT_WIDTH, MAX_DECODER);
const SHARED_WORDS: usize = max_of(TCN_WORDS, HEAD_WORDS);
const SHARED_HALVES: usize = max_of(MAX_T * MAX_COL, MAX_AGENTS * MAX_ROW);
const TCN_BYTES: usize = 2 * MAX_T * MAX_TCN_CHANNELS;
/// `hh` holds a head's features, then the output layer's (G wide).
const HH_WIDTH: usize = max_of(MAX_GAT_HIDDEN, MAX_GAT_WIDTH);
const HEAD_BYTES: usize = MAX_AGENTS * (HH_WIDTH + MAX_ROW);
const SHARED_BYTES: usize = max_of(TCN_BYTES, HEAD_BYTES);

/// The storage the TCN and the GAT/decoder take in turn (see [`TCN_WORDS`]).
struct SharedStorage {
    words: [i32; SHARED_WORDS],
    halves: [i16; SHARED_HALVES],
    bytes: [i8; SHARED_BYTES],
}

/// The TCN's view of [`SharedStorage`].
struct TcnBuffers<'s> {
    /// im2col columns (the u8 path uses them as bytes).
    col: &'s mut [i16],
    acc: &'s mut [i32],
    resid: &'s mut [i32],
    /// Block input and output codes, time-major `[t][channel]`.
    act_x: &'s mut [i8],
    act_h: &'s mut [i8],
}

/// The GAT's and decoder's view of [`SharedStorage`]: flat buffers of `[agent][width]` rows.
struct HeadBuffers<'s> {
    wide2: &'s mut [i16],
    dacc: &'s mut [i32],
    out_acc: &'s mut [i32],
    hh: &'s mut [i8],
    codes: &'s mut [i8],
}

impl SharedStorage {
    const fn new() -> Self {
        SharedStorage { words: [0; SHARED_WORDS], halves: [0; SHARED_HALVES], bytes: [0; SHARED_BYTES] }
    }

    fn tcn(&mut self) -> TcnBuffers<'_> {
        let n = MAX_T * MAX_TCN_CHANNELS;
        let (acc, rest) = self.words.split_at_mut(n);
        let (act_x, rest_b) = self.bytes.split_at_mut(n);
        TcnBuffers { col: &mut self.halves[..MAX_T * MAX_COL], acc, resid: &mut rest[..n], act_x, act_h: &mut rest_b[..n] }
    }

    fn heads(&mut self) -> HeadBuffers<'_> {
        let (dacc, rest) = self.words.split_at_mut(MAX_AGENTS * MAX_ROW);
        let (hh, rest_b) = self.bytes.split_at_mut(MAX_AGENTS * HH_WIDTH);
        HeadBuffers {
            wide2: &mut self.halves[..MAX_AGENTS * MAX_ROW],
            dacc,
            out_acc: &mut rest[..MAX_AGENTS * OUT_ACC_WIDTH],
            hh,
            codes: &mut rest_b[..MAX_AGENTS * MAX_ROW],
        }
    }
}

/// All scratch memory of a scene with up to `N` agents, sized at compile time.
pub struct Scratch<const N: usize> {
    agents: usize,
    /// Whether `out_acc` holds the first decoder layer's context part of the scene last
    /// encoded (cleared by [`Model::encode`]).
    context_ready: bool,
    shared: SharedStorage,
    gat_in: [[i8; MAX_GAT_WIDTH]; N],
    gat_out: [[i8; MAX_GAT_WIDTH]; N],
    /// Dense inputs: the wind path's while encoding, then the GAT's and decoder's.
    wide: [[i16; MAX_ROW]; N],
    logits: [i32; MAX_AGENTS * MAX_AGENTS],
    probs: [i32; MAX_AGENTS * MAX_AGENTS],
    frames: [AgentFrame; N],
}

impl<const N: usize> Scratch<N> {
    /// Zeroed scratch (a `const fn`, so it can be a `static`).
    pub const fn new() -> Self {
        Scratch {
            agents: 0,
            context_ready: false,
            shared: SharedStorage::new(),
            gat_in: [[0; MAX_GAT_WIDTH]; N],
            gat_out: [[0; MAX_GAT_WIDTH]; N],
            wide: [[0; MAX_ROW]; N],
            logits: [0; MAX_AGENTS * MAX_AGENTS],
            probs: [0; MAX_AGENTS * MAX_AGENTS],
            // all-zero so a `static` Scratch lives in .bss; `encode` sets every frame it uses
            frames: [AgentFrame { cos: 0.0, sin: 0.0, origin: [0.0; 3], first_mm: [0; 3], last_mm: [0; 3] }; N],
        }
    }

    /// Agents of the scene last encoded.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// The int8 GAT output of agent `a` (after [`Model::encode`]), for diagnostics.
    pub fn gat_out(&self, a: usize) -> Option<&[i8]> {
        self.gat_out.get(a).map(|r| &r[..])
    }
    /// The int8 GAT input (TCN features then wind features) of agent `a`.
    pub fn gat_in(&self, a: usize) -> Option<&[i8]> {
        self.gat_in.get(a).map(|r| &r[..])
    }
}

impl<const N: usize> Default for Scratch<N> {
    fn default() -> Self {
        Self::new()
    }
}

/// A parsed model, borrowing the file bytes.
pub struct Model<'a> {
    config: Config,
    version: u16,
    traj_q: [QParams; MAX_TRAJ_CHANNELS],
    traj_zp: [i32; MAX_TRAJ_CHANNELS],
    wind_q: [QParams; 2],
    wind_zp: [i32; 2],
    blocks: heapless::Vec<Block<'a>, MAX_TCN_BLOCKS>,
    context_conv: Dense<'a>,
    context_linear: Dense<'a>,
    leaky: Multiplier,
    heads: heapless::Vec<GatLayer<'a>, MAX_HEADS>,
    out_att: GatLayer<'a>,
    z: QParams,
    modes: &'a [i8],
    decoder: heapless::Vec<DecoderLayer<'a>, MAX_DECODER_LAYERS>,
    linear_decoder: Dense<'a>,
}

/// CRC-32 (IEEE 802.3, reflected 0xEDB88320), bitwise with a 16-entry table.
pub fn crc32(data: &[u8]) -> u32 {
    const fn table() -> [u32; 16] {
        let mut t = [0u32; 16];
        let mut i = 0;
        while i < 16 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 4 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    }
    const T: [u32; 16] = table();
    let mut crc = 0xFFFF_FFFFu32;
    for &b in data {
        crc = T[((crc ^ b as u32) & 15) as usize] ^ (crc >> 4);
        crc = T[((crc ^ (b as u32 >> 4)) & 15) as usize] ^ (crc >> 4);
    }
    !crc
}

fn rd_u16(b: &[u8], off: usize) -> u16 {
    b.get(off..off + 2).map(|s| u16::from_le_bytes([s[0], s[1]])).unwrap_or(0)
}
fn rd_u32(b: &[u8], off: usize) -> u32 {
    b.get(off..off + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]])).unwrap_or(0)
}

fn name_of(args: core::fmt::Arguments<'_>) -> heapless::String<64> {
    let mut s = heapless::String::new();
    let _ = s.write_fmt(args);
    s
}

struct Table<'a> {
    bytes: &'a [u8],
    count: usize,
}

impl<'a> Table<'a> {
    fn entry_name(&self, i: usize) -> &'a [u8] {
        let e = &self.bytes[HEADER_SIZE + i * ENTRY_SIZE..HEADER_SIZE + i * ENTRY_SIZE + 64];
        let end = e.iter().position(|&c| c == 0).unwrap_or(64);
        &e[..end]
    }

    fn entry(&self, i: usize) -> TensorRef<'a> {
        let base = HEADER_SIZE + i * ENTRY_SIZE;
        let b = self.bytes;
        let dtype = Dtype::from_code(b[base + 64]).unwrap_or(Dtype::U8);
        let rank = b[base + 65] as usize;
        let mut shape = [0usize; 4];
        for (d, s) in shape.iter_mut().enumerate() {
            *s = rd_u32(b, base + 68 + 4 * d) as usize;
        }
        let off = rd_u32(b, base + 84) as usize;
        let len = rd_u32(b, base + 88) as usize;
        let scale = f32::from_bits(rd_u32(b, base + 92));
        let zero_point = rd_u32(b, base + 96) as i32;
        TensorRef { dtype, rank, shape, data: &b[off..off + len], qp: QParams { scale, zero_point } }
    }

    fn find(&self, name: &str) -> Option<TensorRef<'a>> {
        (0..self.count).find(|&i| self.entry_name(i) == name.as_bytes()).map(|i| self.entry(i))
    }

    fn get(&self, name: &heapless::String<64>, dtype: Dtype, shape: &[usize]) -> Result<TensorRef<'a>, ModelError> {
        let t = self.find(name).ok_or_else(|| ModelError::MissingTensor(name.clone()))?;
        if t.dtype != dtype {
            return Err(ModelError::TensorDtype(name.clone()));
        }
        if t.rank != shape.len() || t.shape[..t.rank] != *shape {
            return Err(ModelError::TensorShape(name.clone()));
        }
        Ok(t)
    }

    fn requant(&self, name: &heapless::String<64>, rows: usize) -> Result<(I32s<'a>, QParams), ModelError> {
        let t = self.get(name, Dtype::I32, &[rows, 2])?;
        let v = I32s(t.data);
        for r in 0..rows {
            if Multiplier::new(v.get(2 * r), v.get(2 * r + 1)).is_err() {
                return Err(ModelError::BadMultiplier(name.clone()));
            }
        }
        check_qparams(name, t.qp)?;
        Ok((v, t.qp))
    }

    fn multiplier(&self, name: &heapless::String<64>) -> Result<Multiplier, ModelError> {
        let t = self.get(name, Dtype::I32, &[2])?;
        let v = I32s(t.data);
        Multiplier::new(v.get(0), v.get(1)).map_err(|_| ModelError::BadMultiplier(name.clone()))
    }

    fn lut(&self, name: &heapless::String<64>) -> Result<(&'a [i8; 256], QParams), ModelError> {
        let t = self.get(name, Dtype::I8, &[256])?;
        check_qparams(name, t.qp)?;
        Ok((lut_ref(t.data).ok_or(ModelError::Shape)?, t.qp))
    }

    /// `{prefix}.weight` of `shape` (its product is rows x row_len), `.bias`, `.requant`.
    fn dense(&self, prefix: core::fmt::Arguments<'_>, shape: &[usize]) -> Result<Dense<'a>, ModelError> {
        let p = name_of(prefix);
        let rows = shape[0];
        let row_len: usize = shape[1..].iter().product();
        let w = self.get(&name_of(format_args!("{p}.weight")), Dtype::I8, shape)?;
        let bias = self.get(&name_of(format_args!("{p}.bias")), Dtype::I32, &[rows])?;
        let (requant, out) = self.requant(&name_of(format_args!("{p}.requant")), rows)?;
        Ok(Dense { w: as_i8(w.data), rows, row_len, bias: I32s(bias.data), requant, out })
    }
}

fn check_qparams(name: &heapless::String<64>, qp: QParams) -> Result<(), ModelError> {
    if !(qp.scale.is_finite() && qp.scale >= 0.0 && (-128..=127).contains(&qp.zero_point)) {
        return Err(ModelError::TensorShape(name.clone()));
    }
    Ok(())
}

fn parse_config(b: &[u8]) -> Result<Config, ModelError> {
    let flags = rd_u32(b, 28);
    if flags & !0x3f != 0 {
        return Err(ModelError::BadHeader("unknown flag bits"));
    }
    let softmax = match flags & 3 {
        0 => SoftmaxMode::Dim0,
        1 => SoftmaxMode::Row,
        _ => return Err(ModelError::BadConfig("softmax flag")),
    };
    let latent = match (flags >> 2) & 3 {
        0 => LatentKind::Cvae,
        1 => LatentKind::Modes,
        _ => return Err(ModelError::BadConfig("latent flag")),
    };
    let frame = match (flags >> 4) & 3 {
        0 => InputFrame::Absolute,
        1 => InputFrame::Agent,
        _ => return Err(ModelError::BadConfig("frame flag")),
    };
    let u = |off| rd_u16(b, off) as usize;
    let mut tcn_channels = [0usize; MAX_TCN_BLOCKS];
    for (i, c) in tcn_channels.iter_mut().enumerate() {
        *c = u(44 + 2 * i);
    }
    let mut decoder_sizes = [0usize; MAX_DECODER_LAYERS];
    for (i, d) in decoder_sizes.iter_mut().enumerate() {
        *d = u(80 + 2 * i);
    }
    let c = Config {
        softmax,
        latent,
        frame,
        obs_len: u(32),
        pred_len: u(34),
        traj_channels: u(36),
        tcn_kernel: u(38),
        tcn_blocks: u(40),
        tcn_channels,
        wind_in: u(60),
        wind_kernel: u(62),
        wind_out: u(64),
        heads: u(66),
        hidden: u(68),
        gat_width: u(70),
        latent_size: u(72),
        modes: u(74),
        decoder_layers: u(76),
        decoder_sizes,
        mlp: u(96),
        leaky_slope: f32::from_bits(rd_u32(b, 100)),
    };
    let bad = |w| Err(ModelError::BadConfig(w));
    if !(2..=MAX_T).contains(&c.obs_len) {
        return bad("obs_len");
    }
    if !(1..=MAX_Q).contains(&c.pred_len) {
        return bad("pred_len");
    }
    let want_channels = if frame == InputFrame::Agent { 6 } else { 3 };
    if c.traj_channels != want_channels {
        return bad("traj input channels do not match the frame flag");
    }
    if !(1..=8).contains(&c.tcn_kernel) || !(1..=MAX_TCN_BLOCKS).contains(&c.tcn_blocks) {
        return bad("tcn kernel / blocks");
    }
    let mut c_in = c.traj_channels;
    for (i, &ch) in c.tcn_channels.iter().enumerate() {
        if i < c.tcn_blocks {
            if !(1..=MAX_TCN_CHANNELS).contains(&ch) || c_in * c.tcn_kernel > MAX_COL || ch * c.tcn_kernel > MAX_COL {
                return bad("tcn channels");
            }
            // dilation 2^i must keep the index arithmetic small
            c_in = ch;
        } else if ch != 0 {
            return bad("unused tcn channel slots must be 0");
        }
    }
    if c.wind_in != 2 || c.wind_kernel == 0 || c.wind_kernel > c.obs_len || !(1..=MAX_WIND_OUT).contains(&c.wind_out) {
        return bad("wind dims");
    }
    if c.gat_width != c.tcn_out() * c.obs_len + c.wind_out || c.gat_width > MAX_GAT_WIDTH {
        return bad("gat width must be tcn_out*obs_len + wind_out and fit");
    }
    if !(1..=MAX_HEADS).contains(&c.heads) || !(1..=MAX_GAT_HIDDEN).contains(&c.hidden) || c.heads * c.hidden > 4096 {
        return bad("gat heads / hidden");
    }
    if !(1..=MAX_LATENT).contains(&c.latent_size) {
        return bad("latent size");
    }
    match latent {
        LatentKind::Cvae if c.modes != 0 => return bad("modes must be 0 for latent=cvae"),
        LatentKind::Modes if !(1..=MAX_MODES).contains(&c.modes) => return bad("modes count"),
        _ => {}
    }
    if !(1..=MAX_DECODER_LAYERS).contains(&c.decoder_layers) {
        return bad("decoder layers");
    }
    for (i, &d) in c.decoder_sizes.iter().enumerate() {
        if i < c.decoder_layers {
            if !(1..=MAX_DECODER).contains(&d) {
                return bad("decoder size");
            }
        } else if d != 0 {
            return bad("unused decoder slots must be 0");
        }
    }
    if !(1..=MAX_MLP).contains(&c.mlp) || c.decoder_sizes[c.decoder_layers - 1] != 3 * c.mlp {
        return bad("last decoder size must be 3 * mlp");
    }
    if c.decoder_in() > MAX_DENSE_IN {
        return bad("decoder input too large");
    }
    Ok(c)
}

fn validate_table(bytes: &[u8], count: usize, payload: usize, end: usize) -> Result<(), ModelError> {
    for i in 0..count {
        let base = HEADER_SIZE + i * ENTRY_SIZE;
        let bad = |what| Err(ModelError::BadTensorEntry { index: i, what });
        let name = &bytes[base..base + 64];
        let len = name.iter().position(|&c| c == 0).unwrap_or(64);
        if len == 0 || len > 63 || name[len..].iter().any(|&c| c != 0) || !name[..len].iter().all(|c| c.is_ascii_graphic()) {
            return bad("name");
        }
        let Some(dtype) = Dtype::from_code(bytes[base + 64]) else { return bad("dtype") };
        let rank = bytes[base + 65] as usize;
        if !(1..=4).contains(&rank) || rd_u16(bytes, base + 66) != 0 {
            return bad("rank");
        }
        let mut count_elems: u64 = 1;
        for d in 0..4 {
            let s = rd_u32(bytes, base + 68 + 4 * d) as u64;
            if d < rank {
                count_elems = count_elems.saturating_mul(s);
            } else if s != 0 {
                return bad("shape beyond rank");
            }
        }
        let off = rd_u32(bytes, base + 84) as usize;
        let length = rd_u32(bytes, base + 88) as usize;
        if count_elems.saturating_mul(dtype.size() as u64) != length as u64 {
            return bad("length != shape product * dtype size");
        }
        if !off.is_multiple_of(4) || off < payload || off.checked_add(length).is_none_or(|e| e > end) {
            return bad("data offset");
        }
        for j in 0..i {
            let bj = HEADER_SIZE + j * ENTRY_SIZE;
            if bytes[bj..bj + 64] == bytes[base..base + 64] {
                return Err(ModelError::DuplicateTensor { index: i });
            }
            let oj = rd_u32(bytes, bj + 84) as usize;
            let lj = rd_u32(bytes, bj + 88) as usize;
            if length > 0 && lj > 0 && off < oj + lj && oj < off + length {
                return bad("overlaps another tensor");
            }
        }
    }
    Ok(())
}

impl<'a> Model<'a> {
    /// Reads and checks a model file in place.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, ModelError> {
        if bytes.len() < HEADER_SIZE + 4 {
            return Err(ModelError::TooShort);
        }
        if bytes[..8] != MAGIC {
            return Err(ModelError::BadMagic);
        }
        let version = rd_u16(bytes, 8);
        if !(MIN_FORMAT_VERSION..=FORMAT_VERSION).contains(&version) {
            return Err(ModelError::UnsupportedVersion(version));
        }
        if rd_u16(bytes, 10) as usize != HEADER_SIZE {
            return Err(ModelError::BadHeader("header size"));
        }
        let size = rd_u32(bytes, 12);
        if size as usize != bytes.len() {
            return Err(ModelError::SizeMismatch { header: size, actual: bytes.len() });
        }
        if !bytes.len().is_multiple_of(4) {
            return Err(ModelError::BadHeader("file size not a multiple of 4"));
        }
        let end = bytes.len() - 4;
        let stored = rd_u32(bytes, end);
        let computed = crc32(&bytes[..end]);
        if stored != computed {
            return Err(ModelError::BadChecksum { stored, computed });
        }
        let count = rd_u32(bytes, 16) as usize;
        if rd_u32(bytes, 20) as usize != HEADER_SIZE {
            return Err(ModelError::BadHeader("table offset"));
        }
        let payload = count.checked_mul(ENTRY_SIZE).and_then(|v| v.checked_add(HEADER_SIZE)).ok_or(ModelError::BadHeader("tensor count"))?;
        if payload > end || rd_u32(bytes, 24) as usize != payload {
            return Err(ModelError::BadHeader("payload offset / tensor count"));
        }
        if bytes[78..80] != [0, 0] || bytes[98..100] != [0, 0] || bytes[42..44] != [0, 0] || bytes[104..128].iter().any(|&b| b != 0) {
            return Err(ModelError::BadHeader("reserved bytes must be zero"));
        }
        let config = parse_config(bytes)?;
        validate_table(bytes, count, payload, end)?;
        let table = Table { bytes, count };
        Self::bind(config, version, &table)
    }

    fn bind(c: Config, version: u16, t: &Table<'a>) -> Result<Self, ModelError> {
        let n = |a: core::fmt::Arguments<'_>| name_of(a);
        // inputs
        let ts = t.get(&n(format_args!("input.traj.scale")), Dtype::F32, &[c.traj_channels])?;
        let tz = t.get(&n(format_args!("input.traj.zero_point")), Dtype::I32, &[c.traj_channels])?;
        let ws = t.get(&n(format_args!("input.wind.scale")), Dtype::F32, &[2])?;
        let wz = t.get(&n(format_args!("input.wind.zero_point")), Dtype::I32, &[2])?;
        let mut traj_q = [QParams { scale: 1.0, zero_point: 0 }; MAX_TRAJ_CHANNELS];
        let mut traj_zp = [0i32; MAX_TRAJ_CHANNELS];
        for ch in 0..c.traj_channels {
            let q = QParams { scale: f32::from_bits(I32s(ts.data).get(ch) as u32), zero_point: I32s(tz.data).get(ch) };
            if !(q.scale.is_finite() && q.scale > 0.0 && (-128..=127).contains(&q.zero_point)) {
                return Err(ModelError::TensorShape(n(format_args!("input.traj"))));
            }
            traj_q[ch] = q;
            traj_zp[ch] = q.zero_point;
        }
        let mut wind_q = [QParams { scale: 1.0, zero_point: 0 }; 2];
        let mut wind_zp = [0i32; 2];
        for ch in 0..2 {
            let q = QParams { scale: f32::from_bits(I32s(ws.data).get(ch) as u32), zero_point: I32s(wz.data).get(ch) };
            if !(q.scale.is_finite() && q.scale > 0.0 && (-128..=127).contains(&q.zero_point)) {
                return Err(ModelError::TensorShape(n(format_args!("input.wind"))));
            }
            wind_q[ch] = q;
            wind_zp[ch] = q.zero_point;
        }
        // TCN
        let k = c.tcn_kernel;
        let tap_major = version >= 2;
        // [C_out, k, C_in] in v2, PyTorch's [C_out, C_in, k] in v1 (format 5 / 9)
        let conv_shape = |c_out: usize, c_in: usize| if tap_major { [c_out, k, c_in] } else { [c_out, c_in, k] };
        let mut blocks = heapless::Vec::new();
        let mut c_in = c.traj_channels;
        for i in 0..c.tcn_blocks {
            let co = c.tcn_channels[i];
            let p = n(format_args!("tcn_encoder_x.network.{i}"));
            let conv1 = t.dense(format_args!("{p}.conv1"), &conv_shape(co, c_in))?;
            let conv2 = t.dense(format_args!("{p}.conv2"), &conv_shape(co, co))?;
            let residual = if c_in != co {
                let d = t.dense(format_args!("{p}.downsample"), &[co, c_in, 1])?;
                if d.out != conv2.out {
                    return Err(ModelError::TensorShape(n(format_args!("{p}.downsample.requant"))));
                }
                Residual::Downsample(d)
            } else {
                let (r, qp) = t.requant(&n(format_args!("{p}.residual.requant")), co)?;
                if qp != conv2.out {
                    return Err(ModelError::TensorShape(n(format_args!("{p}.residual.requant"))));
                }
                Residual::Identity(r)
            };
            let (lut, out) = t.lut(&n(format_args!("{p}.tanh_lut")))?;
            let conv = CausalConv { c_in, c_out: co, kernel: k, dilation: 1 << i, t_len: c.obs_len };
            blocks.push(Block { conv, tap_major, conv1, conv2, residual, lut, out }).map_err(|_| ModelError::Shape)?;
            c_in = co;
        }
        // wind
        let t_wind = c.obs_len - c.wind_kernel + 1;
        let context_conv = t.dense(format_args!("context_conv"), &[1, 2, c.wind_kernel])?;
        let context_linear = t.dense(format_args!("context_linear"), &[c.wind_out, t_wind])?;
        // GAT
        let leaky = t.multiplier(&n(format_args!("gat.leaky_relu")))?;
        let g = c.gat_width;
        let f = c.hidden;
        let gat_layer = |p: &heapless::String<64>, width: usize, in_len: usize, lut_name: heapless::String<64>| -> Result<GatLayer<'a>, ModelError> {
            let w = t.dense(format_args!("{p}.W"), &[width, in_len])?;
            let a = t.get(&n(format_args!("{p}.a")), Dtype::I8, &[2, width])?;
            let softmax = t.multiplier(&n(format_args!("{p}.softmax")))?;
            let (agg, pre) = t.requant(&n(format_args!("{p}.aggregate")), 1)?;
            let aggregate = Multiplier::new(agg.get(0), agg.get(1)).map_err(|_| ModelError::BadMultiplier(p.clone()))?;
            let (lut, out) = t.lut(&lut_name)?;
            Ok(GatLayer { w, a: as_i8(a.data), softmax, aggregate, pre, lut, out })
        };
        let mut heads = heapless::Vec::new();
        for h in 0..c.heads {
            let p = n(format_args!("gat.attention_{h}"));
            let layer = gat_layer(&p, f, g, n(format_args!("{p}.elu_lut")))?;
            heads.push(layer).map_err(|_| ModelError::Shape)?;
        }
        let out_att = gat_layer(&n(format_args!("gat.out_att")), g, c.heads * f, n(format_args!("gat.tanh_lut")))?;
        // latent
        let zt = t.get(&n(format_args!("latent.z")), Dtype::I8, &[c.latent_size])?;
        check_qparams(&n(format_args!("latent.z")), zt.qp)?;
        let modes = if c.latent == LatentKind::Modes {
            as_i8(t.get(&n(format_args!("latent.modes")), Dtype::I8, &[c.modes, c.latent_size])?.data)
        } else {
            &[]
        };
        // decoder
        let mut decoder = heapless::Vec::new();
        let mut d_in = c.decoder_in();
        for i in 0..c.decoder_layers {
            let d = c.decoder_sizes[i];
            let dense = t.dense(format_args!("cvae.decoder.MLP.L{i}"), &[d, d_in])?;
            let (lut, out) = t.lut(&n(format_args!("cvae.decoder.MLP.L{i}.tanh_lut")))?;
            decoder.push(DecoderLayer { dense, lut, out }).map_err(|_| ModelError::Shape)?;
            d_in = d;
        }
        let linear_decoder = t.dense(format_args!("linear_decoder"), &[c.pred_len, c.mlp])?;
        Ok(Model {
            config: c,
            version,
            traj_q,
            traj_zp,
            wind_q,
            wind_zp,
            blocks,
            context_conv,
            context_linear,
            leaky,
            heads,
            out_att,
            z: zt.qp,
            modes,
            decoder,
            linear_decoder,
        })
    }

    /// The header's configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The file's format version ([`MIN_FORMAT_VERSION`]..=[`FORMAT_VERSION`]).
    pub fn format_version(&self) -> u16 {
        self.version
    }

    /// Quantisation of z (`latent.z`).
    pub fn latent_qparams(&self) -> QParams {
        self.z
    }

    /// Quantises a float z (e.g. from golden vectors) into `out[..Z]`.
    pub fn quantize_latent(&self, z: &[f32], out: &mut [i8]) -> Result<(), ModelError> {
        let zl = self.config.latent_size;
        if z.len() != zl || out.len() < zl {
            return Err(ModelError::BadLatent);
        }
        for (o, v) in out.iter_mut().zip(z) {
            *o = quantize_input(*v as f64, self.z.scale, self.z.zero_point);
        }
        Ok(())
    }

    /// Runs the per-scene stages (TCN, wind, GAT) for `agents` (1..=N) into `s`.
    pub fn encode<const N: usize>(&self, agents: &[AgentInput], s: &mut Scratch<N>) -> Result<(), ModelError> {
        let na = agents.len();
        if na == 0 || na > N || na > MAX_AGENTS {
            return Err(ModelError::AgentCount(na));
        }
        let c = &self.config;
        let t_len = c.obs_len;
        for (a, agent) in agents.iter().enumerate() {
            let frame = agent_frame(c, agent);
            s.frames[a] = frame;
            let mut b = s.shared.tcn();
            // model inputs, channel-major [channel][t]
            for t in 0..t_len {
                let p = agent.obs[t];
                let (x, y, z) = to_frame(&frame, p);
                let vals = [x, y, z, frame.origin[0], frame.origin[1], frame.origin[2]];
                for (ch, (v, q)) in vals.iter().zip(&self.traj_q).take(c.traj_channels).enumerate() {
                    b.act_x[t * c.traj_channels + ch] = quantize_input(*v, q.scale, q.zero_point);
                }
            }
            self.tcn(&mut b)?;
            // PyTorch flattens the TCN output [channel][t]; the TCN keeps [t][channel]
            let co = c.tcn_out();
            let flat = co * t_len;
            for (t, row) in b.act_x[..flat].chunks_exact(co).enumerate() {
                for (o, v) in row.iter().enumerate() {
                    s.gat_in[a][o * t_len + t] = *v;
                }
            }
            // wind
            let mut wind = [0i8; 2 * MAX_T];
            for t in 0..t_len {
                let [wx, wy] = agent.wind[t];
                let (wx, wy) = (frame.cos * wx + frame.sin * wy, -frame.sin * wx + frame.cos * wy);
                wind[t] = quantize_input(wx, self.wind_q[0].scale, self.wind_q[0].zero_point);
                wind[t_len + t] = quantize_input(wy, self.wind_q[1].scale, self.wind_q[1].zero_point);
            }
            let cc = &self.context_conv;
            let t_out = conv_valid(cc.w, |o| cc.bias.get(o), &wind, 2, 1, c.wind_kernel, t_len, ZeroPoints::PerChannel(&self.wind_zp), b.acc)?;
            let mut conv_codes = [0i8; MAX_T];
            cc.requant_to(&b.acc[..t_out], t_out, false, &mut conv_codes)?;
            for (i, v) in conv_codes[..t_out].iter().enumerate() {
                s.wide.as_flattened_mut()[i] = (*v as i32 - cc.out.zero_point) as i16;
            }
            let cl = &self.context_linear;
            cl.run(&s.wide.as_flattened()[..t_out], 1, b.acc)?;
            cl.requant_to(b.acc, 1, true, &mut s.gat_in[a][flat..flat + c.wind_out])?;
        }
        s.agents = na;
        s.context_ready = false;
        self.gat(s)
    }

    /// TCN over `s.act_x` (input codes, time-major `[t][channel]`) leaving the last block's
    /// output in `s.act_x`, time-major too: the GEMM's accumulators are `[t][channel]`, so
    /// every requantisation below runs along contiguous rows with the per-channel
    /// multipliers decoded once per layer.
    fn tcn(&self, s: &mut TcnBuffers<'_>) -> Result<(), ModelError> {
        let t_len = self.config.obs_len;
        let mut mults: ChannelMultipliers<MAX_TCN_CHANNELS> = ChannelMultipliers::new();
        let mut in_zp_uniform = None;
        for b in &self.blocks {
            let zp = match in_zp_uniform {
                None => ZeroPoints::PerChannel(&self.traj_zp[..self.config.traj_channels]),
                Some(z) => ZeroPoints::Uniform(z),
            };
            let conv = b.conv;
            let co = conv.c_out;
            if co > MAX_TCN_CHANNELS {
                return Err(ModelError::Shape);
            }
            // residual into `resid` (already mapped to the sum domain)
            let n_out = co * t_len;
            match &b.residual {
                Residual::Downsample(d) => {
                    let one = CausalConv { kernel: 1, dilation: 1, ..conv };
                    causal_conv(&one, false, d, s.act_x, zp, s.col, s.resid)?;
                    mults.fill(co, |o| d.mult(o));
                    apply_rows(&mut s.resid[..n_out], &mults);
                }
                Residual::Identity(r) => {
                    let x = s.act_x.get(..n_out).ok_or(ModelError::Shape)?;
                    for (row, xr) in s.resid[..n_out].chunks_exact_mut(co).zip(x.chunks_exact(co)) {
                        for (o, (v, xv)) in row.iter_mut().zip(xr).enumerate() {
                            *v = *xv as i32 - zp.get(o);
                        }
                    }
                    mults.fill(co, |o| Multiplier::new(r.get(2 * o), r.get(2 * o + 1)).unwrap_or(Multiplier::ZERO));
                    apply_rows(&mut s.resid[..n_out], &mults);
                }
            }
            // conv1 + fused ReLU -> act_h
            causal_conv(&conv, b.tap_major, &b.conv1, s.act_x, zp, s.col, s.acc)?;
            let z1 = b.conv1.out.zero_point;
            mults.fill(co, |o| b.conv1.mult(o));
            requant8_rows(&s.acc[..n_out], &mults, z1, true, &mut s.act_h[..n_out]);
            // conv2, ReLU on int32, + residual, tanh table -> act_x
            let conv2 = CausalConv { c_in: co, ..conv };
            causal_conv(&conv2, b.tap_major, &b.conv2, s.act_h, ZeroPoints::Uniform(z1), s.col, s.acc)?;
            mults.fill(co, |o| b.conv2.mult(o));
            let out = &mut s.act_x[..n_out];
            relu_requant_add_rows(&s.acc[..n_out], &s.resid[..n_out], &mults, b.conv2.out.zero_point, out);
            for v in out.iter_mut() {
                *v = b.lut[*v as u8 as usize];
            }
            in_zp_uniform = Some(b.out.zero_point);
        }
        Ok(())
    }

    fn gat<const N: usize>(&self, s: &mut Scratch<N>) -> Result<(), ModelError> {
        let c = &self.config;
        let na = s.agents;
        let g = c.gat_width;
        let f = c.hidden;
        let flat = c.tcn_out() * c.obs_len;
        let z_tcn = self.blocks.last().map(|b| b.out.zero_point).unwrap_or(0);
        let z_ctx = self.context_linear.out.zero_point;
        let mut hb = s.shared.heads();
        for a in 0..na {
            for i in 0..g {
                let z = if i < flat { z_tcn } else { z_ctx };
                s.wide.as_flattened_mut()[a * g + i] = (s.gat_in[a][i] as i32 - z) as i16;
            }
        }
        // out_att accumulators start at its bias; heads are streamed into them
        let ow = &self.out_att.w;
        ow.init_acc(na, hb.out_acc)?;
        for (h, head) in self.heads.iter().enumerate() {
            // head features
            head.w.run(&s.wide.as_flattened()[..na * g], na, hb.dacc)?;
            head.w.requant_to(hb.dacc, na, false, hb.hh)?;
            self.attend(head, na, f, &mut hb, &mut s.logits, &mut s.probs)?;
            // head output codes are in codes[a*f + i]; widen and stream into out_att
            for i in 0..na * f {
                hb.wide2[i] = (hb.codes[i] as i32 - head.out.zero_point) as i16;
            }
            let wseg = ow.w.get(h * f..).ok_or(ModelError::Shape)?;
            gemm::gemm_acc(wseg, ow.row_len, ow.rows, f, &hb.wide2[..na * f], na, hb.out_acc)?;
        }
        ow.requant_to(hb.out_acc, na, false, hb.hh)?;
        self.attend(&self.out_att, na, g, &mut hb, &mut s.logits, &mut s.probs)?;
        for a in 0..na {
            s.gat_out[a][..g].copy_from_slice(&hb.codes[a * g..a * g + g]);
        }
        Ok(())
    }

    /// Attention of one GAT layer over `hh` (`[agent][width]` codes) into `codes`
    /// (layer output codes, after its table).
    fn attend(&self, layer: &GatLayer<'_>, na: usize, width: usize, hb: &mut HeadBuffers<'_>, logits: &mut [i32; MAX_AGENTS * MAX_AGENTS], probs: &mut [i32; MAX_AGENTS * MAX_AGENTS]) -> Result<(), ModelError> {
        let zh = layer.w.out.zero_point;
        for i in 0..na * width {
            hb.wide2[i] = (hb.hh[i] as i32 - zh) as i16;
        }
        // src / dst projections: rows of `a` times each agent's features
        let mut sd = [0i32; 2 * MAX_AGENTS];
        gemm::gemm_acc(layer.a, width, 2, width, &hb.wide2[..na * width], na, &mut sd[..2 * na])?;
        for i in 0..na {
            for j in 0..na {
                let l = sd[2 * i].saturating_add(sd[2 * j + 1]);
                logits[i * MAX_AGENTS + j] = leaky_relu_i32(l, self.leaky);
            }
        }
        attention_softmax(logits, na, MAX_AGENTS, layer.softmax, self.config.softmax, probs);
        // h'_i = sum_j p_ij h_j, row by row (vectorisable), into `dacc` (free here)
        let n = na * width;
        let agg = hb.dacc.get_mut(..n).ok_or(ModelError::Shape)?;
        let h = hb.wide2.get(..n).ok_or(ModelError::Shape)?;
        agg.fill(0);
        for (i, row) in agg.chunks_exact_mut(width).enumerate() {
            for (j, hj) in h.chunks_exact(width).enumerate() {
                let p = probs[i * MAX_AGENTS + j];
                for (a, x) in row.iter_mut().zip(hj) {
                    *a += p * *x as i32;
                }
            }
        }
        let mut m: ChannelMultipliers<8> = ChannelMultipliers::new();
        m.fill(8, |_| layer.aggregate);
        let codes = hb.codes.get_mut(..n).ok_or(ModelError::Shape)?;
        requant8_rows(agg, &m, layer.pre.zero_point, false, codes);
        for v in codes.iter_mut() {
            *v = layer.lut[*v as u8 as usize];
        }
        Ok(())
    }

    /// One decoder pass for the scene in `s` with one latent shared by all agents: writes
    /// one prediction per agent into `out[..agents]`.
    pub fn decode<const N: usize>(&self, latent: Latent<'_>, s: &mut Scratch<N>, out: &mut [AgentPrediction]) -> Result<(), ModelError> {
        let c = &self.config;
        let na = s.agents;
        if na == 0 || out.len() < na {
            return Err(ModelError::AgentCount(na));
        }
        let zl = c.latent_size;
        let z: &[i8] = match latent {
            Latent::Codes(z) if z.len() == zl => z,
            Latent::Mode(k) if c.latent == LatentKind::Modes && k < c.modes => &self.modes[k * zl..(k + 1) * zl],
            _ => return Err(ModelError::BadLatent),
        };
        let g = c.gat_width;
        let d_in = c.decoder_in();
        let flat = c.tcn_out() * c.obs_len;
        let z_tcn = self.blocks.last().map(|b| b.out.zero_point).unwrap_or(0);
        let z_ctx = self.context_linear.out.zero_point;
        let z_go = self.out_att.out.zero_point;
        let hb = s.shared.heads();
        let mut width = d_in;
        let mut layers = self.decoder.iter();
        if let Some(first) = layers.next() {
            // The first layer's input is [z | gat_in | gat_out]: only z changes from one
            // pass of the scene to the next. So `bias + W[:, Z..] . context` is multiplied
            // once a scene (kept in `out_acc`, free after the GAT) and each pass adds
            // `W[:, ..Z] . z`, the same for every agent. Integer sums split exactly, so the
            // bits are those of the whole product (42-46 % of a pass's MACs saved for the
            // edge models).
            let d = first.dense.rows;
            let k = 2 * g;
            if first.dense.row_len != d_in || d > MAX_DECODER {
                return Err(ModelError::Shape);
            }
            let ctx = hb.out_acc.get_mut(..na * d).ok_or(ModelError::Shape)?;
            if !s.context_ready {
                let x = s.wide.as_flattened_mut().get_mut(..na * k).ok_or(ModelError::Shape)?;
                for (a, row) in x.chunks_exact_mut(k).enumerate() {
                    for i in 0..g {
                        let zp = if i < flat { z_tcn } else { z_ctx };
                        row[i] = (s.gat_in[a][i] as i32 - zp) as i16;
                        row[g + i] = (s.gat_out[a][i] as i32 - z_go) as i16;
                    }
                }
                first.dense.init_acc(na, ctx)?;
                gemm::gemm_acc(first.dense.w.get(zl..).ok_or(ModelError::Shape)?, d_in, d, k, x, na, ctx)?;
                s.context_ready = true;
            }
            let mut z_row = [0i16; MAX_LATENT];
            for (r, v) in z_row.iter_mut().zip(z) {
                *r = (*v as i32 - self.z.zero_point) as i16;
            }
            let mut z_part = [0i32; MAX_DECODER];
            gemm::gemm_acc(first.dense.w, d_in, d, zl, &z_row[..zl], 1, &mut z_part[..d])?;
            let acc = hb.dacc.get_mut(..na * d).ok_or(ModelError::Shape)?;
            for (acc_row, ctx_row) in acc.chunks_exact_mut(d).zip(ctx.chunks_exact(d)) {
                for ((a, c), zp) in acc_row.iter_mut().zip(ctx_row).zip(&z_part[..d]) {
                    *a = c.wrapping_add(*zp);
                }
            }
            first.dense.requant_to(hb.dacc, na, false, hb.codes)?;
            for i in 0..na * d {
                let q = first.lut[hb.codes[i] as u8 as usize];
                s.wide.as_flattened_mut()[i] = (q as i32 - first.out.zero_point) as i16;
            }
            width = d;
        } else {
            for a in 0..na {
                let row = &mut s.wide.as_flattened_mut()[a * d_in..(a + 1) * d_in];
                for (i, v) in z.iter().enumerate() {
                    row[i] = (*v as i32 - self.z.zero_point) as i16;
                }
                for i in 0..g {
                    let zp = if i < flat { z_tcn } else { z_ctx };
                    row[zl + i] = (s.gat_in[a][i] as i32 - zp) as i16;
                    row[zl + g + i] = (s.gat_out[a][i] as i32 - z_go) as i16;
                }
            }
        }
        for layer in layers {
            layer.dense.run(&s.wide.as_flattened()[..na * width], na, hb.dacc)?;
            let d = layer.dense.rows;
            layer.dense.requant_to(hb.dacc, na, false, hb.codes)?;
            for i in 0..na * d {
                let q = layer.lut[hb.codes[i] as u8 as usize];
                s.wide.as_flattened_mut()[i] = (q as i32 - layer.out.zero_point) as i16;
            }
            width = d;
        }
        // (3, P) per agent -> 3 columns of P; linear_decoder's int32 straight to mm
        let ld = &self.linear_decoder;
        let q = c.pred_len;
        ld.run(&s.wide.as_flattened()[..na * width], na * 3, hb.dacc)?;
        for (a, pred) in out.iter_mut().enumerate().take(na) {
            let fr = s.frames[a];
            let mut pos = [[0i32; MAX_Q]; 3];
            for (axis, p) in pos.iter_mut().enumerate() {
                let mut acc_mm = [0i32; MAX_Q];
                let accs = &hb.dacc[(a * 3 + axis) * q..(a * 3 + axis + 1) * q];
                for (k, (mm, acc)) in acc_mm.iter_mut().zip(accs).enumerate() {
                    *mm = ld.mult(k).apply(*acc);
                }
                verlet::integrate(fr.first_mm[axis], fr.last_mm[axis], &acc_mm[..q], &mut p[..q]);
            }
            for (k, point) in pred.points.iter_mut().enumerate().take(q) {
                let local = [pos[0][k] as f64 * POSITION_UNIT_KM, pos[1][k] as f64 * POSITION_UNIT_KM, pos[2][k] as f64 * POSITION_UNIT_KM];
                *point = from_frame(&fr, local);
            }
        }
        Ok(())
    }
}

/// `acc = bias + conv(x)` for a time-major input: through u8 columns and `vpdpbusd` /
/// `sdot` when the matrix path has it ([`gemm::u8_path`]) and the zero point is uniform,
/// else through int16 columns; `tap_major` weights (format v2) skip the causal padding taps,
/// channel-major ones (v1) multiply them as zeros. All four are exact, so neither choice
/// changes a bit.
#[allow(clippy::too_many_arguments)]
fn causal_conv(conv: &CausalConv, tap_major: bool, layer: &Dense<'_>, x: &[i8], zp: ZeroPoints<'_>, col: &mut [i16], acc: &mut [i32]) -> Result<(), ModelError> {
    if let (Some(_), ZeroPoints::Uniform(z)) = (gemm::u8_path(), zp) {
        // the int16 column buffer holds the u8 columns (half its bytes)
        // SAFETY: u8 has alignment 1 and every bit pattern is valid; same allocation, twice
        // the length in bytes, borrowed exclusively for this call.
        let col8 = unsafe { core::slice::from_raw_parts_mut(col.as_mut_ptr() as *mut u8, col.len() * 2) };
        if tap_major {
            conv.im2col_tap_major_u8(x, col8)?;
            conv.accumulate_tap_major_u8(layer.w, |o| layer.bias.get(o), col8, z, acc)?;
        } else {
            conv.im2col_time_major_u8(x, z, col8)?;
            conv.accumulate_u8(layer.w, |o| layer.bias.get(o), col8, z, acc)?;
        }
    } else if tap_major {
        conv.im2col_tap_major(x, zp, col)?;
        conv.accumulate_tap_major(layer.w, |o| layer.bias.get(o), col, acc)?;
    } else {
        conv.im2col_time_major(x, zp, col)?;
        conv.accumulate(layer.w, |o| layer.bias.get(o), col, acc)?;
    }
    Ok(())
}

fn round_mm(km: f64) -> i32 {
    let v = km / POSITION_UNIT_KM;
    if v.is_finite() {
        libm::round(v).clamp(i32::MIN as f64, i32::MAX as f64) as i32
    } else {
        0
    }
}

fn agent_frame(c: &Config, agent: &AgentInput) -> AgentFrame {
    let last = agent.obs[c.obs_len - 1];
    let first = agent.obs[0];
    let mut f = AgentFrame { cos: 1.0, sin: 0.0, origin: [0.0; 3], first_mm: [0; 3], last_mm: [0; 3] };
    if c.frame == InputFrame::Agent {
        let (dx, dy) = (last[0] - first[0], last[1] - first[1]);
        let r = libm::sqrt(dx * dx + dy * dy);
        if r >= 1e-6 {
            f.cos = dx / r;
            f.sin = dy / r;
        }
        f.origin = last;
    }
    let (x0, y0, z0) = to_frame(&f, first);
    let (x1, y1, z1) = to_frame(&f, last);
    f.first_mm = [round_mm(x0), round_mm(y0), round_mm(z0)];
    f.last_mm = [round_mm(x1), round_mm(y1), round_mm(z1)];
    f
}

fn to_frame(f: &AgentFrame, p: [f64; 3]) -> (f64, f64, f64) {
    let (dx, dy) = (p[0] - f.origin[0], p[1] - f.origin[1]);
    (f.cos * dx + f.sin * dy, -f.sin * dx + f.cos * dy, p[2] - f.origin[2])
}

fn from_frame(f: &AgentFrame, p: [f64; 3]) -> [f64; 3] {
    [f.cos * p[0] - f.sin * p[1] + f.origin[0], f.sin * p[0] + f.cos * p[1] + f.origin[1], p[2] + f.origin[2]]
}

/// Deterministic latent generator (`docs/model-format.md` section 7): xoshiro128** seeded
/// by SplitMix64; each z element is an Irwin-Hall sum of 12 uniform u16 (mean 0,
/// variance 1, |z| <= 6) quantised with `latent.z`. Integer-only, so host and MCU agree.
#[derive(Clone, Debug)]
pub struct ZGenerator {
    s: [u32; 4],
}

impl ZGenerator {
    pub fn new(seed: u64) -> Self {
        fn splitmix(x: &mut u64) -> u64 {
            *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = *x;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        let mut st = seed;
        let (a, b) = (splitmix(&mut st), splitmix(&mut st));
        let mut s = [a as u32, (a >> 32) as u32, b as u32, (b >> 32) as u32];
        if s == [0; 4] {
            let mut st = seed.wrapping_add(1);
            let a = splitmix(&mut st);
            s = [a as u32, (a >> 32) as u32, 1, 0];
        }
        ZGenerator { s }
    }

    /// xoshiro128** step.
    pub fn next_u32(&mut self) -> u32 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 9;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(11);
        result
    }

    /// One standard-normal-like value in units of 2^-16.
    pub fn next_q16(&mut self) -> i32 {
        let mut sum: i32 = 0;
        for _ in 0..12 {
            sum += (self.next_u32() >> 16) as i32;
        }
        sum - 393_210
    }

    /// Fills `out[..Z]` with the int8 codes of one z for `model`.
    pub fn fill(&mut self, model: &Model<'_>, out: &mut [i8]) -> Result<(), ModelError> {
        let zl = model.config.latent_size;
        let out = out.get_mut(..zl).ok_or(ModelError::BadLatent)?;
        let q = model.z;
        let m = Multiplier::from_real(1.0 / (65536.0 * q.scale as f64)).unwrap_or(Multiplier::ZERO);
        for o in out.iter_mut() {
            *o = (q.zero_point + m.apply(self.next_q16())).clamp(-128, 127) as i8;
        }
        Ok(())
    }

    /// The latent of best-of-N sample `k`: mode `k` for a `latent=modes` model, else the
    /// next z drawn into `buf` (one z per sample, shared by the scene's agents).
    pub fn latent<'z>(&mut self, model: &Model<'_>, k: usize, buf: &'z mut [i8]) -> Result<Latent<'z>, ModelError> {
        match model.config.latent {
            LatentKind::Modes => Ok(Latent::Mode(k)),
            LatentKind::Cvae => {
                self.fill(model, buf)?;
                Ok(Latent::Codes(&buf[..model.config.latent_size]))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::boxed::Box;

    /// What one phase leaves in the shared storage is never read by the other: any bytes
    /// there give the same predictions as a zeroed scratch (the shipped default model, 8
    /// agents, 2 latent samples).
    #[test]
    fn what_the_shared_storage_held_changes_no_prediction() {
        let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/edge-w5e-q2.tjq8")).unwrap();
        let model = Model::parse(&bytes).unwrap();
        let agents: std::vec::Vec<AgentInput> = (0..8)
            .map(|a| {
                let mut inp = AgentInput { obs: [[0.0; 3]; MAX_T], wind: [[1.5, -2.0]; MAX_T] };
                for (t, p) in inp.obs.iter_mut().enumerate() {
                    let (a, t) = (a as f64, t as f64);
                    *p = [-3.0 + 0.8 * a + 0.06 * t, 1.0 - 0.3 * a + 0.01 * t * a, 0.4 + 0.05 * a - 0.002 * t];
                }
                inp
            })
            .collect();
        let run = |s: &mut Scratch<8>| {
            model.encode(&agents, s).unwrap();
            let mut zs = ZGenerator::new(9);
            let mut buf = [0i8; MAX_LATENT];
            let mut all = std::vec::Vec::new();
            for k in 0..2 {
                let z = zs.latent(&model, k, &mut buf).unwrap();
                let mut out = [AgentPrediction::default(); 8];
                model.decode(z, s, &mut out).unwrap();
                all.push(out);
            }
            all
        };
        let want = run(&mut Box::default());
        for fill in [0x5Ai8, -1, i8::MIN] {
            let mut s: Box<Scratch<8>> = Box::default();
            s.shared.words.fill(i32::from_ne_bytes([fill as u8; 4]));
            s.shared.halves.fill(i16::from_ne_bytes([fill as u8; 2]));
            s.shared.bytes.fill(fill);
            assert_eq!(run(&mut s), want, "shared storage filled with {fill:#x}");
        }
        assert!(want[0][0].points[0].iter().all(|v| v.is_finite()));
    }
}
