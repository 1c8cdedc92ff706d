//! Test support: a seeded PRNG, a float (f64) TrajAirNet of the model family with random
//! weights, and an exporter writing `docs/model-format.md` from it (calibrated on the
//! test inputs). The exporter is an independent re-statement of the format, so the round
//! trip tests both the parser and the integer forward pass against the float model.
#![allow(dead_code, clippy::needless_range_loop, clippy::type_complexity)]

use trajair_core::kernels::gemm::{unavailable_reason, Path};
use trajair_core::kernels::requant::Multiplier;
use trajair_core::model::{crc32, AgentInput, AgentPrediction, Latent, LatentKind, Model, Scratch, ZGenerator, MAX_T};

pub mod rng;

/// The matrix paths this build and CPU can run, in [`Path::ALL`] order, saying on stderr
/// which ones `what` runs and why each other one is not run (e.g. `path AvxVnni: not run
/// (CPU lacks avx_vnni)`), so a test's output (`-- --nocapture`) says what it tested.
pub fn paths_to_run(what: &str) -> Vec<Path> {
    let mut run = vec![];
    for p in Path::ALL {
        match unavailable_reason(p) {
            None => run.push(p),
            Some(why) => eprintln!("{what}: path {p:?}: not run ({why})"),
        }
    }
    eprintln!("{what}: paths run: {run:?}");
    run
}

pub use rng::Rng;

#[derive(Clone, Debug)]
pub struct Family {
    pub obs: usize,
    pub pred: usize,
    pub kernel: usize,
    pub channels: Vec<usize>,
    pub wind_kernel: usize,
    pub wind_out: usize,
    pub heads: usize,
    pub hidden: usize,
    pub latent: usize,
    pub modes: usize, // 0 = cvae
    pub decoder: Vec<usize>,
    pub mlp: usize,
    pub row_softmax: bool,
    pub agent_frame: bool,
}

impl Family {
    pub fn small() -> Self {
        Family {
            obs: 11,
            pred: 12,
            kernel: 4,
            channels: vec![16, 16, 12],
            wind_kernel: 2,
            wind_out: 7,
            heads: 2,
            hidden: 16,
            latent: 8,
            modes: 0,
            decoder: vec![32, 24],
            mlp: 8,
            row_softmax: false,
            agent_frame: false,
        }
    }
    pub fn paper() -> Self {
        Family {
            obs: 11,
            pred: 12,
            kernel: 4,
            channels: vec![256, 256, 12],
            wind_kernel: 2,
            wind_out: 7,
            heads: 16,
            hidden: 256,
            latent: 128,
            modes: 0,
            decoder: vec![128, 128, 96],
            mlp: 32,
            row_softmax: false,
            agent_frame: false,
        }
    }
    pub fn c0(&self) -> usize {
        if self.agent_frame {
            6
        } else {
            3
        }
    }
    pub fn g(&self) -> usize {
        self.channels.last().unwrap() * self.obs + self.wind_out
    }
}

#[derive(Clone)]
pub struct Lin {
    pub w: Vec<f64>, // [rows][cols] (conv: [o][c][j])
    pub b: Vec<f64>,
    pub rows: usize,
    pub cols: usize,
}

impl Lin {
    fn random(rng: &mut Rng, rows: usize, cols: usize, std: f64, bias: bool) -> Self {
        Lin {
            w: (0..rows * cols).map(|_| rng.normal() * std).collect(),
            b: (0..rows).map(|_| if bias { rng.normal() * 0.1 } else { 0.0 }).collect(),
            rows,
            cols,
        }
    }
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        (0..self.rows).map(|r| self.b[r] + (0..self.cols).map(|i| self.w[r * self.cols + i] * x[i]).sum::<f64>()).collect()
    }
}

pub struct FloatBlock {
    pub conv1: Lin,
    pub conv2: Lin,
    pub down: Option<Lin>,
    pub c_in: usize,
    pub c_out: usize,
    pub dilation: usize,
}

pub struct FloatGat {
    pub w: Lin, // [out][in] (transposed GAT W), no bias
    pub a: Vec<f64>, // [2][out]
}

pub struct FloatModel {
    pub fam: Family,
    pub blocks: Vec<FloatBlock>,
    pub wconv: Lin, // [1][2*kw]
    pub wlin: Lin,
    pub heads: Vec<FloatGat>,
    pub out_att: FloatGat,
    pub modes: Vec<Vec<f64>>,
    pub decoder: Vec<Lin>,
    pub linear_decoder: Lin,
    pub alpha: f64,
    /// Activation ranges seen by `forward` (name -> (min, max)), for calibration.
    pub ranges: std::cell::RefCell<std::collections::BTreeMap<String, (f64, f64)>>,
}

fn note(r: &std::cell::RefCell<std::collections::BTreeMap<String, (f64, f64)>>, name: &str, v: &[f64]) {
    let mut m = r.borrow_mut();
    let e = m.entry(name.to_string()).or_insert((0.0, 0.0));
    for &x in v {
        e.0 = e.0.min(x);
        e.1 = e.1.max(x);
    }
}

/// The `agent` frame transform of `docs/model-format.md` 4.8: (cos, sin, origin).
pub fn frame_of(fam: &Family, a: &AgentInput) -> (f64, f64, [f64; 3]) {
    if !fam.agent_frame {
        return (1.0, 0.0, [0.0; 3]);
    }
    let (f, l) = (a.obs[0], a.obs[fam.obs - 1]);
    let (dx, dy) = (l[0] - f[0], l[1] - f[1]);
    let r = (dx * dx + dy * dy).sqrt();
    if r < 1e-6 {
        (1.0, 0.0, l)
    } else {
        (dx / r, dy / r, l)
    }
}

impl FloatModel {
    pub fn random(fam: Family, seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        let k = fam.kernel;
        let mut blocks = vec![];
        let mut c_in = fam.c0();
        for (i, &c) in fam.channels.iter().enumerate() {
            let s1 = 1.0 / ((c_in * k) as f64).sqrt();
            let s2 = 1.0 / ((c * k) as f64).sqrt();
            blocks.push(FloatBlock {
                conv1: Lin::random(&mut rng, c, c_in * k, s1, true),
                conv2: Lin::random(&mut rng, c, c * k, s2, true),
                down: if c_in != c { Some(Lin::random(&mut rng, c, c_in, 1.0 / (c_in as f64).sqrt(), true)) } else { None },
                c_in,
                c_out: c,
                dilation: 1 << i,
            });
            c_in = c;
        }
        let g = fam.g();
        let t_w = fam.obs - fam.wind_kernel + 1;
        let wconv = Lin::random(&mut rng, 1, 2 * fam.wind_kernel, 0.3, true);
        let wlin = Lin::random(&mut rng, fam.wind_out, t_w, 0.3, true);
        let gat = |rng: &mut Rng, out: usize, inp: usize| FloatGat {
            w: Lin::random(rng, out, inp, 1.5 / (inp as f64).sqrt(), false),
            a: (0..2 * out).map(|_| rng.normal() * 1.0 / (out as f64).sqrt()).collect(),
        };
        let heads = (0..fam.heads).map(|_| gat(&mut rng, fam.hidden, g)).collect();
        let out_att = gat(&mut rng, g, fam.heads * fam.hidden);
        let modes = (0..fam.modes).map(|_| (0..fam.latent).map(|_| rng.normal()).collect()).collect();
        let mut decoder = vec![];
        let mut d_in = fam.latent + 2 * g;
        for &d in &fam.decoder {
            decoder.push(Lin::random(&mut rng, d, d_in, 1.5 / (d_in as f64).sqrt(), true));
            d_in = d;
        }
        let linear_decoder = Lin::random(&mut rng, fam.pred, fam.mlp, 0.05, true);
        FloatModel { fam, blocks, wconv, wlin, heads, out_att, modes, decoder, linear_decoder, alpha: 0.2, ranges: Default::default() }
    }

    fn causal(&self, l: &Lin, x: &[f64], c_in: usize, k: usize, d: usize, t_len: usize) -> Vec<f64> {
        // out [o][t]
        let mut out = vec![0.0; l.rows * t_len];
        for o in 0..l.rows {
            for t in 0..t_len {
                let mut s = l.b[o];
                for c in 0..c_in {
                    for j in 0..k {
                        let back = (k - 1 - j) * d;
                        if back <= t {
                            s += l.w[(o * c_in + c) * k + j] * x[c * t_len + t - back];
                        }
                    }
                }
                out[o * t_len + t] = s;
            }
        }
        out
    }

    /// Per-agent inputs in the model frame: traj channels [c][t] and wind [2][t].
    pub fn inputs(&self, a: &AgentInput) -> (Vec<f64>, Vec<f64>) {
        let fam = &self.fam;
        let t_len = fam.obs;
        let (c, s, o) = frame_of(fam, a);
        let mut traj = vec![0.0; fam.c0() * t_len];
        let mut wind = vec![0.0; 2 * t_len];
        for t in 0..t_len {
            let p = a.obs[t];
            let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
            let v = [c * dx + s * dy, -s * dx + c * dy, p[2] - o[2], o[0], o[1], o[2]];
            for ch in 0..fam.c0() {
                traj[ch * t_len + t] = v[ch];
            }
            let [wx, wy] = a.wind[t];
            wind[t] = c * wx + s * wy;
            wind[t_len + t] = -s * wx + c * wy;
        }
        (traj, wind)
    }

    fn gat_layer(&self, name: &str, l: &FloatGat, x: &[Vec<f64>], elu: bool) -> Vec<Vec<f64>> {
        let n = x.len();
        let hh: Vec<Vec<f64>> = x.iter().map(|xi| l.w.apply(xi)).collect();
        for h in &hh {
            note(&self.ranges, &format!("{name}.hh"), h);
        }
        let f = l.w.rows;
        let src: Vec<f64> = hh.iter().map(|h| (0..f).map(|i| l.a[i] * h[i]).sum()).collect();
        let dst: Vec<f64> = hh.iter().map(|h| (0..f).map(|i| l.a[f + i] * h[i]).sum()).collect();
        let mut e = vec![vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..n {
                let v = src[i] + dst[j];
                e[i][j] = if v >= 0.0 { v } else { self.alpha * v };
            }
        }
        let mut p = vec![vec![0.0; n]; n];
        if self.fam.row_softmax {
            for i in 0..n {
                let m = e[i].iter().cloned().fold(f64::MIN, f64::max);
                let z: f64 = e[i].iter().map(|v| (v - m).exp()).sum();
                for j in 0..n {
                    p[i][j] = (e[i][j] - m).exp() / z;
                }
            }
        } else {
            for j in 0..n {
                let m = (0..n).map(|i| e[i][j]).fold(f64::MIN, f64::max);
                let z: f64 = (0..n).map(|i| (e[i][j] - m).exp()).sum();
                for i in 0..n {
                    p[i][j] = (e[i][j] - m).exp() / z;
                }
            }
        }
        let mut out = vec![];
        for i in 0..n {
            let agg: Vec<f64> = (0..f).map(|k| (0..n).map(|j| p[i][j] * hh[j][k]).sum()).collect();
            note(&self.ranges, &format!("{name}.pre"), &agg);
            let o: Vec<f64> = agg.iter().map(|&v| if elu { if v > 0.0 { v } else { v.exp_m1() } } else { v.tanh() }).collect();
            out.push(o);
        }
        out
    }

    /// Float forward of one scene: per-agent (gat_in, gat_out) and per-z predictions.
    pub fn encode(&self, agents: &[AgentInput]) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let fam = &self.fam;
        let t_len = fam.obs;
        let mut gat_in = vec![];
        for a in agents {
            let (traj, wind) = self.inputs(a);
            let mut x = traj;
            for (bi, b) in self.blocks.iter().enumerate() {
                let h1: Vec<f64> = self.causal(&b.conv1, &x, b.c_in, fam.kernel, b.dilation, t_len).iter().map(|v| v.max(0.0)).collect();
                note(&self.ranges, &format!("b{bi}.h1"), &h1);
                let h2: Vec<f64> = self.causal(&b.conv2, &h1, b.c_out, fam.kernel, b.dilation, t_len).iter().map(|v| v.max(0.0)).collect();
                let res = match &b.down {
                    Some(d) => self.causal(d, &x, b.c_in, 1, 1, t_len),
                    None => x.clone(),
                };
                let u: Vec<f64> = h2.iter().zip(&res).map(|(a, b)| a + b).collect();
                note(&self.ranges, &format!("b{bi}.u"), &u);
                x = u.iter().map(|v| v.tanh()).collect();
            }
            let kw = fam.wind_kernel;
            let tw = t_len - kw + 1;
            let conv: Vec<f64> = (0..tw)
                .map(|t| self.wconv.b[0] + (0..2).map(|c| (0..kw).map(|j| self.wconv.w[c * kw + j] * wind[c * t_len + t + j]).sum::<f64>()).sum::<f64>())
                .collect();
            note(&self.ranges, "wconv", &conv);
            let ctx: Vec<f64> = self.wlin.apply(&conv).iter().map(|v| v.max(0.0)).collect();
            note(&self.ranges, "ctx", &ctx);
            let mut gi = x;
            gi.extend(ctx);
            gat_in.push(gi);
        }
        let mut concat = vec![vec![]; agents.len()];
        for (h, head) in self.heads.iter().enumerate() {
            let o = self.gat_layer(&format!("head{h}"), head, &gat_in, true);
            for (a, v) in o.into_iter().enumerate() {
                note(&self.ranges, &format!("head{h}.out"), &v);
                concat[a].extend(v);
            }
        }
        let gat_out = self.gat_layer("out_att", &self.out_att, &concat, false);
        (gat_in, gat_out)
    }

    /// Decoder + Verlet for one z shared by all agents: predictions [agent][q][3] km.
    pub fn decode(&self, agents: &[AgentInput], gat_in: &[Vec<f64>], gat_out: &[Vec<f64>], z: &[f64]) -> Vec<Vec<[f64; 3]>> {
        let fam = &self.fam;
        note(&self.ranges, "z", z);
        let mut preds = vec![];
        for (a, agent) in agents.iter().enumerate() {
            let mut x: Vec<f64> = z.to_vec();
            x.extend(&gat_in[a]);
            x.extend(&gat_out[a]);
            for (i, l) in self.decoder.iter().enumerate() {
                let pre = l.apply(&x);
                note(&self.ranges, &format!("dec{i}.pre"), &pre);
                x = pre.iter().map(|v| v.tanh()).collect();
            }
            let (c, s, o) = frame_of(fam, agent);
            let tf = |p: [f64; 3]| {
                let (dx, dy) = (p[0] - o[0], p[1] - o[1]);
                [c * dx + s * dy, -s * dx + c * dy, p[2] - o[2]]
            };
            let first = tf(agent.obs[0]);
            let last = tf(agent.obs[fam.obs - 1]);
            let mut pts = vec![[0.0; 3]; fam.pred];
            for axis in 0..3 {
                let acc = self.linear_decoder.apply(&x[axis * fam.mlp..(axis + 1) * fam.mlp]);
                let (mut p2, mut p1) = (first[axis], last[axis]);
                for k in 0..fam.pred {
                    let p = 2.0 * p1 - p2 + acc[k];
                    pts[k][axis] = p;
                    p2 = p1;
                    p1 = p;
                }
            }
            for p in pts.iter_mut() {
                *p = [c * p[0] - s * p[1] + o[0], s * p[0] + c * p[1] + o[1], p[2] + o[2]];
            }
            preds.push(pts);
        }
        preds
    }
}

/// Asymmetric int8 parameters covering [lo, hi] (and 0).
pub fn qparams(lo: f64, hi: f64) -> (f32, i32) {
    let lo = lo.min(0.0);
    let hi = hi.max(0.0).max(lo + 1e-6);
    let s = (hi - lo) / 255.0;
    let zp = (-128.0 - lo / s).round().clamp(-128.0, 127.0) as i32;
    (s as f32, zp)
}

pub struct Writer {
    entries: Vec<(String, u8, Vec<usize>, Vec<u8>, f32, i32)>,
    /// Format version written to the header (1 or 2; the caller lays the TCN weights out
    /// accordingly).
    pub version: u16,
}

impl Writer {
    pub fn new() -> Self {
        Writer { entries: vec![], version: 2 }
    }
    pub fn add(&mut self, name: &str, dtype: u8, shape: &[usize], data: Vec<u8>, scale: f32, zp: i32) {
        self.entries.push((name.to_string(), dtype, shape.to_vec(), data, scale, zp));
    }
    pub fn i8(&mut self, name: &str, shape: &[usize], v: &[i8], qp: (f32, i32)) {
        self.add(name, 1, shape, v.iter().map(|x| *x as u8).collect(), qp.0, qp.1);
    }
    pub fn i32(&mut self, name: &str, shape: &[usize], v: &[i32], qp: (f32, i32)) {
        self.add(name, 2, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect(), qp.0, qp.1);
    }
    pub fn f32(&mut self, name: &str, shape: &[usize], v: &[f32]) {
        self.add(name, 3, shape, v.iter().flat_map(|x| x.to_le_bytes()).collect(), 0.0, 0);
    }
    /// Re-lays an i8 `[C_out, C_in, k]` entry out as `[C_out, k, C_in]` (format v2).
    pub fn relayout_tap_major(&mut self, name: &str) {
        let e = self.entries.iter_mut().find(|e| e.0 == name).expect("entry written");
        let (co, ci, k) = (e.2[0], e.2[1], e.2[2]);
        let w: Vec<i8> = e.3.iter().map(|b| *b as i8).collect();
        e.3 = to_tap_major(&w, co, ci, k).iter().map(|v| *v as u8).collect();
        e.2 = vec![co, k, ci];
    }
    pub fn finish(&self, fam: &Family) -> Vec<u8> {
        let n = self.entries.len();
        let payload = 128 + 100 * n;
        let mut out = vec![0u8; payload];
        out[..8].copy_from_slice(b"TRJAIRQ8");
        let put16 = |o: &mut Vec<u8>, off: usize, v: usize| o[off..off + 2].copy_from_slice(&(v as u16).to_le_bytes());
        let put32 = |o: &mut Vec<u8>, off: usize, v: u32| o[off..off + 4].copy_from_slice(&v.to_le_bytes());
        put16(&mut out, 8, self.version as usize);
        put16(&mut out, 10, 128);
        put32(&mut out, 16, n as u32);
        put32(&mut out, 20, 128);
        put32(&mut out, 24, payload as u32);
        let flags = (fam.row_softmax as u32) | (((fam.modes > 0) as u32) << 2) | ((fam.agent_frame as u32) << 4);
        put32(&mut out, 28, flags);
        put16(&mut out, 32, fam.obs);
        put16(&mut out, 34, fam.pred);
        put16(&mut out, 36, fam.c0());
        put16(&mut out, 38, fam.kernel);
        put16(&mut out, 40, fam.channels.len());
        for (i, c) in fam.channels.iter().enumerate() {
            put16(&mut out, 44 + 2 * i, *c);
        }
        put16(&mut out, 60, 2);
        put16(&mut out, 62, fam.wind_kernel);
        put16(&mut out, 64, fam.wind_out);
        put16(&mut out, 66, fam.heads);
        put16(&mut out, 68, fam.hidden);
        put16(&mut out, 70, fam.g());
        put16(&mut out, 72, fam.latent);
        put16(&mut out, 74, fam.modes);
        put16(&mut out, 76, fam.decoder.len());
        for (i, d) in fam.decoder.iter().enumerate() {
            put16(&mut out, 80 + 2 * i, *d);
        }
        put16(&mut out, 96, fam.mlp);
        put32(&mut out, 100, 0.2f32.to_bits());
        for (i, (name, dtype, shape, data, scale, zp)) in self.entries.iter().enumerate() {
            let base = 128 + 100 * i;
            out[base..base + name.len()].copy_from_slice(name.as_bytes());
            out[base + 64] = *dtype;
            out[base + 65] = shape.len() as u8;
            for (d, s) in shape.iter().enumerate() {
                put32(&mut out, base + 68 + 4 * d, *s as u32);
            }
            while !out.len().is_multiple_of(4) {
                out.push(0);
            }
            let off = out.len();
            put32(&mut out, base + 84, off as u32);
            put32(&mut out, base + 88, data.len() as u32);
            put32(&mut out, base + 92, scale.to_bits());
            put32(&mut out, base + 96, *zp as u32);
            out.extend_from_slice(data);
        }
        while !out.len().is_multiple_of(4) {
            out.push(0);
        }
        let size = out.len() + 4;
        put32(&mut out, 12, size as u32);
        let crc = crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }
}

/// `samples` futures of a scene through the model (modes in turn, or CVAE codes drawn by
/// the core's generator from `seed`), every agent's, in sample order.
pub fn predict_samples(model: &Model<'_>, scene: &[AgentInput], s: &mut Scratch<8>, seed: u64, samples: usize) -> Vec<AgentPrediction> {
    model.encode(scene, s).unwrap();
    let c = model.config();
    let mut gen = ZGenerator::new(seed);
    let mut z = [0i8; 256];
    let mut all = vec![];
    for k in 0..samples {
        let latent = match c.latent {
            LatentKind::Modes => Latent::Mode(k % c.modes),
            LatentKind::Cvae => {
                gen.fill(model, &mut z).unwrap();
                Latent::Codes(&z[..c.latent_size])
            }
        };
        let mut out = [AgentPrediction::default(); 8];
        model.decode(latent, s, &mut out).unwrap();
        all.extend_from_slice(&out[..scene.len()]);
    }
    all
}

pub fn mult_pair(real: f64) -> [i32; 2] {
    let m = Multiplier::from_real(real).expect("representable multiplier");
    [m.mantissa(), m.shift()]
}

/// `w2[o][j][c] = w[o][c][j]`: PyTorch's conv weights (format v1) in the tap-major layout of
/// format v2.
pub fn to_tap_major(w: &[i8], c_out: usize, c_in: usize, k: usize) -> Vec<i8> {
    permute_taps(w, c_out, c_in, k, true)
}

/// The inverse of [`to_tap_major`].
pub fn from_tap_major(w: &[i8], c_out: usize, c_in: usize, k: usize) -> Vec<i8> {
    permute_taps(w, c_out, c_in, k, false)
}

fn permute_taps(w: &[i8], c_out: usize, c_in: usize, k: usize, to_tap_major: bool) -> Vec<i8> {
    let mut out = vec![0i8; c_out * c_in * k];
    for o in 0..c_out {
        for c in 0..c_in {
            for j in 0..k {
                let (channel_major, tap_major) = ((o * c_in + c) * k + j, (o * k + j) * c_in + c);
                if to_tap_major {
                    out[tap_major] = w[channel_major];
                } else {
                    out[channel_major] = w[tap_major];
                }
            }
        }
    }
    out
}

/// A model file re-written in the other format version (1 <-> 2): the TCN's `conv1` /
/// `conv2` weights permuted in place, their table shapes, the version field and the CRC
/// rewritten; every other byte kept. Walks the table as `docs/model-format.md` section 3
/// lays it out.
pub fn convert_version(bytes: &[u8]) -> Vec<u8> {
    let mut out = bytes.to_vec();
    let rd16 = |b: &[u8], o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as usize;
    let rd32 = |b: &[u8], o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]) as usize;
    let version = rd16(bytes, 8);
    assert!(version == 1 || version == 2, "version {version}");
    let n = rd32(bytes, 16);
    let mut converted = 0;
    for i in 0..n {
        let base = 128 + 100 * i;
        let name_end = bytes[base..base + 64].iter().position(|&c| c == 0).unwrap_or(64);
        let name = std::str::from_utf8(&bytes[base..base + name_end]).unwrap();
        let is_conv = name.starts_with("tcn_encoder_x.network.") && (name.ends_with(".conv1.weight") || name.ends_with(".conv2.weight"));
        if !is_conv {
            continue;
        }
        let (s0, s1, s2) = (rd32(bytes, base + 68), rd32(bytes, base + 72), rd32(bytes, base + 76));
        let (off, len) = (rd32(bytes, base + 84), rd32(bytes, base + 88));
        let w: Vec<i8> = bytes[off..off + len].iter().map(|b| *b as i8).collect();
        // v1 shape (C_out, C_in, k), v2 (C_out, k, C_in)
        let (new, shape) = if version == 1 { (to_tap_major(&w, s0, s1, s2), [s0, s2, s1]) } else { (from_tap_major(&w, s0, s2, s1), [s0, s2, s1]) };
        for (d, v) in shape.iter().enumerate() {
            out[base + 68 + 4 * d..base + 72 + 4 * d].copy_from_slice(&(*v as u32).to_le_bytes());
        }
        for (dst, v) in out[off..off + len].iter_mut().zip(&new) {
            *dst = *v as u8;
        }
        converted += 1;
    }
    assert!(converted >= 2, "no TCN conv weights found");
    let new_version = if version == 1 { 2u16 } else { 1 };
    out[8..10].copy_from_slice(&new_version.to_le_bytes());
    let end = out.len() - 4;
    let crc = crc32(&out[..end]);
    out[end..].copy_from_slice(&crc.to_le_bytes());
    out
}

/// Quantises a folded weight matrix per row; returns (codes, per-row scale).
fn quant_rows(w: &[f64], rows: usize, cols: usize) -> (Vec<i8>, Vec<f64>) {
    let mut q = vec![0i8; rows * cols];
    let mut sc = vec![1.0; rows];
    for r in 0..rows {
        let m = w[r * cols..(r + 1) * cols].iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let s = if m > 0.0 { m / 127.0 } else { 1.0 };
        sc[r] = s;
        for i in 0..cols {
            q[r * cols + i] = (w[r * cols + i] / s).round().clamp(-127.0, 127.0) as i8;
        }
    }
    (q, sc)
}

pub struct Exporter<'m> {
    pub m: &'m FloatModel,
    pub w: Writer,
}

impl<'m> Exporter<'m> {
    fn range(&self, name: &str) -> (f32, i32) {
        let r = self.m.ranges.borrow();
        let (lo, hi) = r.get(name).copied().unwrap_or((-1.0, 1.0));
        qparams(lo, hi)
    }

    /// `{prefix}.weight/.bias/.requant` with input scales per column.
    fn dense(&mut self, prefix: &str, l: &Lin, shape: &[usize], col_scale: &dyn Fn(usize) -> f64, out: (f32, i32), out_unit: Option<f64>) -> Vec<f64> {
        let folded: Vec<f64> = (0..l.rows * l.cols).map(|i| l.w[i] * col_scale(i % l.cols)).collect();
        let (q, sc) = quant_rows(&folded, l.rows, l.cols);
        let bias: Vec<i32> = (0..l.rows).map(|r| (l.b[r] / sc[r]).round() as i32).collect();
        let unit = out_unit.unwrap_or(out.0 as f64);
        let req: Vec<i32> = sc.iter().flat_map(|s| mult_pair(s / unit)).collect();
        self.w.i8(&format!("{prefix}.weight"), shape, &q, (0.0, 0));
        self.w.i32(&format!("{prefix}.bias"), &[l.rows], &bias, (0.0, 0));
        self.w.i32(&format!("{prefix}.requant"), &[l.rows, 2], &req, out);
        sc
    }

    fn lut(&mut self, name: &str, f: fn(f64) -> f64, inp: (f32, i32), out: (f32, i32)) {
        use trajair_core::kernels::activation::{populate_lut, QParams};
        let lut = populate_lut(f, QParams { scale: inp.0, zero_point: inp.1 }, QParams { scale: out.0, zero_point: out.1 });
        self.w.i8(name, &[256], &lut, out);
    }

    fn gat(&mut self, prefix: &str, name: &str, l: &FloatGat, col_scale: &dyn Fn(usize) -> f64, lut_name: &str, elu: bool) -> (f32, i32) {
        let hh = self.range(&format!("{name}.hh"));
        self.dense(&format!("{prefix}.W"), &l.w, &[l.w.rows, l.w.cols], col_scale, hh, None);
        let amax = l.a.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let sa = amax / 127.0;
        let aq: Vec<i8> = l.a.iter().map(|v| (v / sa).round().clamp(-127.0, 127.0) as i8).collect();
        self.w.i8(&format!("{prefix}.a"), &[2, l.w.rows], &aq, (sa as f32, 0));
        let se = hh.0 as f64 * sa;
        self.w.i32(&format!("{prefix}.softmax"), &[2], &mult_pair(se * (1u64 << 26) as f64), (0.0, 0));
        let pre = self.range(&format!("{name}.pre"));
        self.w.i32(&format!("{prefix}.aggregate"), &[1, 2], &mult_pair(hh.0 as f64 / 32768.0 / pre.0 as f64), pre);
        let out = if elu {
            self.range(&format!("{name}.out"))
        } else {
            (1.0 / 128.0, 0)
        };
        let f: fn(f64) -> f64 = if elu { trajair_core::kernels::activation::elu } else { trajair_core::kernels::activation::tanh };
        self.lut(lut_name, f, pre, out);
        out
    }

    /// Writes the whole file in the current format (v2: tap-major TCN weights). `calib`
    /// scenes must have been run through the float model (encode + decode) first so the
    /// ranges are known.
    pub fn export(m: &'m FloatModel, calib: &[Vec<AgentInput>]) -> Vec<u8> {
        Self::export_version(m, calib, 2)
    }

    /// [`Self::export`] in format `version` 1 (PyTorch's `[C_out, C_in, k]` TCN weights) or
    /// 2 (`[C_out, k, C_in]`); everything else is the same bytes.
    pub fn export_version(m: &'m FloatModel, calib: &[Vec<AgentInput>], version: u16) -> Vec<u8> {
        assert!(version == 1 || version == 2);
        let fam = &m.fam;
        let t_len = fam.obs;
        // input ranges per channel
        let mut tr = vec![(0.0f64, 0.0f64); fam.c0()];
        let mut wr = [(0.0f64, 0.0f64); 2];
        for scene in calib {
            for a in scene {
                let (traj, wind) = m.inputs(a);
                for c in 0..fam.c0() {
                    for t in 0..t_len {
                        let v = traj[c * t_len + t];
                        tr[c] = (tr[c].0.min(v), tr[c].1.max(v));
                    }
                }
                for c in 0..2 {
                    for t in 0..t_len {
                        let v = wind[c * t_len + t];
                        wr[c] = (wr[c].0.min(v), wr[c].1.max(v));
                    }
                }
            }
        }
        let tq: Vec<(f32, i32)> = tr.iter().map(|r| qparams(r.0, r.1)).collect();
        let wq: Vec<(f32, i32)> = wr.iter().map(|r| qparams(r.0, r.1)).collect();
        let mut e = Exporter { m, w: Writer::new() };
        e.w.version = version;
        e.w.f32("input.traj.scale", &[fam.c0()], &tq.iter().map(|q| q.0).collect::<Vec<_>>());
        e.w.i32("input.traj.zero_point", &[fam.c0()], &tq.iter().map(|q| q.1).collect::<Vec<_>>(), (0.0, 0));
        e.w.f32("input.wind.scale", &[2], &wq.iter().map(|q| q.0).collect::<Vec<_>>());
        e.w.i32("input.wind.zero_point", &[2], &wq.iter().map(|q| q.1).collect::<Vec<_>>(), (0.0, 0));
        let k = fam.kernel;
        let mut in_scale: Vec<f64> = tq.iter().map(|q| q.0 as f64).collect();
        let tanh_out = (1.0f32 / 128.0, 0);
        for (i, b) in m.blocks.iter().enumerate() {
            let p = format!("tcn_encoder_x.network.{i}");
            let h1 = e.range(&format!("b{i}.h1"));
            let isc = in_scale.clone();
            e.dense(&format!("{p}.conv1"), &b.conv1, &[b.c_out, b.c_in, k], &|col| isc[col / k], h1, None);
            let u = e.range(&format!("b{i}.u"));
            e.dense(&format!("{p}.conv2"), &b.conv2, &[b.c_out, b.c_out, k], &|_| h1.0 as f64, u, None);
            if version == 2 {
                e.w.relayout_tap_major(&format!("{p}.conv1.weight"));
                e.w.relayout_tap_major(&format!("{p}.conv2.weight"));
            }
            match &b.down {
                Some(d) => {
                    e.dense(&format!("{p}.downsample"), d, &[b.c_out, b.c_in, 1], &|col| isc[col], u, None);
                }
                None => {
                    let req: Vec<i32> = (0..b.c_out).flat_map(|c| mult_pair(isc[c] / u.0 as f64)).collect();
                    e.w.i32(&format!("{p}.residual.requant"), &[b.c_out, 2], &req, u);
                }
            }
            e.lut(&format!("{p}.tanh_lut"), trajair_core::kernels::activation::tanh, u, tanh_out);
            in_scale = vec![tanh_out.0 as f64; b.c_out];
        }
        let kw = fam.wind_kernel;
        let wc = e.range("wconv");
        e.dense("context_conv", &m.wconv, &[1, 2, kw], &|col| wq[col / kw].0 as f64, wc, None);
        let ctx = e.range("ctx");
        e.dense("context_linear", &m.wlin, &[fam.wind_out, t_len - kw + 1], &|_| wc.0 as f64, ctx, None);
        e.w.i32("gat.leaky_relu", &[2], &mult_pair(0.2), (0.0, 0));
        let flat = fam.channels.last().unwrap() * t_len;
        let seg_in = move |i: usize| if i < flat { tanh_out.0 as f64 } else { ctx.0 as f64 };
        let mut head_out = vec![];
        for (h, head) in m.heads.iter().enumerate() {
            let p = format!("gat.attention_{h}");
            let o = e.gat(&p, &format!("head{h}"), head, &seg_in, &format!("{p}.elu_lut"), true);
            head_out.push(o);
        }
        let f = fam.hidden;
        let ho = head_out.clone();
        let go = e.gat("gat.out_att", "out_att", &m.out_att, &move |i| ho[i / f].0 as f64, "gat.tanh_lut", false);
        // N(0, 1) latents: a fixed +-4 range (the generator's rare |z| > 4 clamps).
        let zq = qparams(-4.0, 4.0);
        e.w.i8("latent.z", &[fam.latent], &vec![0; fam.latent], zq);
        if fam.modes > 0 {
            let codes: Vec<i8> = m.modes.iter().flatten().map(|v| ((v / zq.0 as f64).round() as i32 + zq.1).clamp(-128, 127) as i8).collect();
            e.w.i8("latent.modes", &[fam.modes, fam.latent], &codes, zq);
        }
        let g = fam.g();
        let zl = fam.latent;
        let mut prev = tanh_out;
        for (i, l) in m.decoder.iter().enumerate() {
            let pre = e.range(&format!("dec{i}.pre"));
            let p = format!("cvae.decoder.MLP.L{i}");
            if i == 0 {
                e.dense(&p, l, &[l.rows, l.cols], &|c| if c < zl { zq.0 as f64 } else if c < zl + g { seg_in(c - zl) } else { go.0 as f64 }, pre, None);
            } else {
                e.dense(&p, l, &[l.rows, l.cols], &|_| prev.0 as f64, pre, None);
            }
            e.lut(&format!("{p}.tanh_lut"), trajair_core::kernels::activation::tanh, pre, tanh_out);
            prev = tanh_out;
        }
        e.dense("linear_decoder", &m.linear_decoder, &[fam.pred, fam.mlp], &|_| prev.0 as f64, (1e-6, 0), Some(1e-6));
        e.w.finish(fam)
    }
}

/// A random plausible scene: agents flying roughly straight at 40-70 m/s near KBTP.
pub fn random_scene(rng: &mut Rng, agents: usize) -> Vec<AgentInput> {
    (0..agents)
        .map(|_| {
            let mut a = AgentInput::default();
            let (x, y, z) = (rng.range(-4.0, 5.0), rng.range(-4.0, 4.0), rng.range(0.3, 1.5));
            let hdg = rng.range(0.0, std::f64::consts::TAU);
            let v = rng.range(0.04, 0.07);
            let turn = rng.range(-0.03, 0.03);
            let climb = rng.range(-0.004, 0.004);
            let (wx, wy) = (rng.range(-8.0, 8.0), rng.range(-8.0, 8.0));
            for t in 0..MAX_T.min(11) {
                let h = hdg + turn * t as f64;
                a.obs[t] = [x + v * t as f64 * h.cos(), y + v * t as f64 * h.sin(), z + climb * t as f64];
                a.wind[t] = [wx, wy];
            }
            a
        })
        .collect()
}
