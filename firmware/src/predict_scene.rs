//! The prediction shared by the firmware `predict` harness and its host twin
//! (`core-nostd/examples/predict_host.rs`): one fixed scene, best of N latent samples, every
//! predicted coordinate printed exactly (f64 bits in hex) so the two outputs can be
//! compared byte for byte (`tests/ci.d/30-firmware-predict.sh`).
use core::fmt::Write;

use trajair_core::kernels::conv1d::{CausalConv, ZeroPoints};
use trajair_core::kernels::gemm::{gemm_acc, ShapeError};
use trajair_core::model::{AgentInput, AgentPrediction, LatentKind, Model, Scratch, ZGenerator, MAX_LATENT};

/// Three aircraft of a real 7days1 window (the 3-agent scene of models/test/tiny.golden.json):
/// (x, y, z) km and (wx, wy) m/s at t-10 s .. t.
pub const OBS: [[[f64; 3]; 11]; 3] = [
    [[1.0665512588348969, 1.7888367981873845, 0.7249274973049434], [1.016276571370664, 1.772203134791397, 0.7283423204604261], [0.9505378215257498, 1.7452018253801738, 0.7324148755940424], [0.9003948871474142, 1.7232683686376569, 0.7358504421148374], [0.85468724565507, 1.7002361594020392, 0.738748651453932], [0.802858986831042, 1.678853939027266, 0.7423853963724855], [0.7643164652086514, 1.6562843782174865, 0.7454533177842162], [0.7156027369593263, 1.631664926531163, 0.7480413854107137], [0.667722191628292, 1.603618961712913, 0.7514164979020687], [0.6297941966630136, 1.5772272562151748, 0.7542637088320402], [0.5902743105776671, 1.5527579189389347, 0.7578574320061849]],
    [[0.703411651758699, 0.011964923795657485, 0.3742356657974484], [0.6624020351964698, 0.013214170664268299, 0.3758505653622188], [0.6213924186342406, 0.014463417532879113, 0.3775340346813557], [0.5803828020720114, 0.015712664401489926, 0.3792762852726455], [0.5429806833148385, 0.018120967346561073, 0.3807427079496892], [0.5093147612042412, 0.018373927563202497, 0.3831725058966286], [0.45852170931642766, 0.023289258099978033, 0.3852199120549878], [0.3982285742773429, 0.021963185055746764, 0.3869456758849872], [0.3564234002310743, 0.024759841502522306, 0.3884006686325278], [0.31834388201392094, 0.026456000444610023, 0.3896275793192835], [0.26948397865871243, 0.026418166845322583, 0.3918546554614531]],
    [[-1.2518767989131037, -1.4510812397300792, 0.6559727923896072], [-1.2065868721688846, -1.4538551074701125, 0.655870689090125], [-1.1312822430536384, -1.4572119444867873, 0.6569764004624609], [-1.0816777671158955, -1.4576569900227843, 0.657909167448208], [-1.0238402956832393, -1.4600923029022235, 0.6586960402899532], [-0.9653217295061951, -1.4577260235383078, 0.6581679936119028], [-0.909926797001712, -1.4594788034487467, 0.6589143834368019], [-0.8611598212711462, -1.4597654810857073, 0.6595440303813681], [-0.8075082992090907, -1.461414923791544, 0.660075194206994], [-0.7553750376443753, -1.4677082892813427, 0.6605232786646228], [-0.7021894869207606, -1.470781698772099, 0.6614972005476277]],
];
pub const WIND: [[[f64; 2]; 11]; 3] = [
    [[1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905]],
    [[1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905]],
    [[1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905], [1.9143312731086808, 1.7180071643616905]],
];

/// Samples run per scene (best of N; a `modes` model runs min(N, K) modes).
pub const SAMPLES: usize = 5;

pub fn scene() -> [AgentInput; 3] {
    let mut agents = [AgentInput::default(); 3];
    for (a, agent) in agents.iter_mut().enumerate() {
        agent.obs[..11].copy_from_slice(&OBS[a]);
        agent.wind[..11].copy_from_slice(&WIND[a]);
    }
    agents
}

/// A scene of `n` agents (1..=8) for the cost figures: the three real aircraft of [`OBS`],
/// repeated with each copy moved by (0.4 km, -0.3 km, +30 m) per round, so no two coincide.
pub fn cost_scene(n: usize) -> [AgentInput; 8] {
    let mut agents = [AgentInput::default(); 8];
    for (i, agent) in agents.iter_mut().enumerate().take(n.min(8)) {
        let shift = (i / 3) as f64;
        for t in 0..11 {
            let p = OBS[i % 3][t];
            agent.obs[t] = [p[0] + 0.4 * shift, p[1] - 0.3 * shift, p[2] + 0.03 * shift];
            agent.wind[t] = WIND[i % 3][t];
        }
    }
    agents
}

/// One best-of-N prediction of a scene as the receiver runs it (encode once, decode per
/// sample), with its outputs folded into a checksum so nothing is optimised away.
pub fn predict_cost<const N: usize>(model: &Model<'_>, scratch: &mut Scratch<N>, agents: &[AgentInput]) -> Result<u64, trajair_core::model::ModelError> {
    model.encode(agents, scratch)?;
    let samples = match model.config().latent {
        LatentKind::Modes => SAMPLES.min(model.config().modes),
        LatentKind::Cvae => SAMPLES,
    };
    let mut gen = ZGenerator::new(7);
    let mut z = [0i8; MAX_LATENT];
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for k in 0..samples {
        let latent = gen.latent(model, k, &mut z)?;
        let mut pred = [AgentPrediction::default(); 8];
        model.decode(latent, scratch, &mut pred[..agents.len()])?;
        for p in &pred[..agents.len()] {
            h = fnv(h, p.points[11][0]);
        }
    }
    Ok(h)
}

/// FNV-1a over the bits of every predicted coordinate.
fn fnv(h: u64, v: f64) -> u64 {
    let mut h = h;
    for b in v.to_bits().to_le_bytes() {
        h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// Encodes the scene once, decodes each sample, prints one line per (sample, agent) and
/// a checksum. Errors are printed, not panicked on.
pub fn run<const N: usize>(model: &Model<'_>, scratch: &mut Scratch<N>, out: &mut impl Write) -> core::fmt::Result {
    let agents = scene();
    if let Err(e) = model.encode(&agents, scratch) {
        return writeln!(out, "error={e}");
    }
    let samples = match model.config().latent {
        LatentKind::Modes => SAMPLES.min(model.config().modes),
        LatentKind::Cvae => SAMPLES,
    };
    let mut gen = ZGenerator::new(2026);
    let mut z = [0i8; MAX_LATENT];
    let q = model.config().pred_len;
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for k in 0..samples {
        let latent = match gen.latent(model, k, &mut z) {
            Ok(l) => l,
            Err(e) => return writeln!(out, "error={e}"),
        };
        let mut pred = [AgentPrediction::default(); 3];
        if let Err(e) = model.decode(latent, scratch, &mut pred) {
            return writeln!(out, "error={e}");
        }
        for (a, p) in pred.iter().enumerate() {
            write!(out, "sample={k} agent={a}")?;
            for pt in &p.points[..q] {
                for v in pt {
                    h = fnv(h, *v);
                }
            }
            let last = p.points[q - 1];
            writeln!(out, " last_km=({:.6},{:.6},{:.6}) bits={:016x}{:016x}{:016x}", last[0], last[1], last[2], last[0].to_bits(), last[1].to_bits(), last[2].to_bits())?;
        }
    }
    writeln!(out, "prediction_checksum={h:016x}")
}

/// The convolution timed for instructions per MAC: the `m4` configuration's 96 -> 96
/// channel, kernel 4, dilation 2 TCN layer over 11 steps (weights in flash).
pub const CONV: CausalConv = CausalConv { c_in: 96, c_out: 96, kernel: 4, dilation: 2, t_len: 11 };
const CONV_W_LEN: usize = 96 * 96 * 4;
pub static CONV_W: [i8; CONV_W_LEN] = {
    let mut w = [0i8; CONV_W_LEN];
    let mut i = 0;
    while i < CONV_W_LEN {
        w[i] = ((i * 37 + 11) % 255) as i8;
        i += 1;
    }
    w
};

/// Unfolds a fixed input into `col` and clears `acc`.
pub fn conv_prepare(col: &mut [i16], acc: &mut [i32]) -> Result<(), ShapeError> {
    let mut x = [0i8; 96 * 11];
    for (i, v) in x.iter_mut().enumerate() {
        *v = ((i * 13 + 7) % 251) as u8 as i8;
    }
    CONV.im2col(&x, ZeroPoints::Uniform(-5), col)?;
    acc.iter_mut().for_each(|a| *a = 0);
    Ok(())
}

/// The matrix product of the convolution (what is timed).
pub fn conv_run(col: &[i16], acc: &mut [i32]) -> Result<(), ShapeError> {
    gemm_acc(&CONV_W, CONV.col_len(), CONV.c_out, CONV.col_len(), col, CONV.t_len, acc)
}

pub fn conv_macs() -> u64 {
    (CONV.c_out * CONV.col_len() * CONV.t_len) as u64
}

pub fn conv_checksum(acc: &[i32]) -> i64 {
    acc.iter().enumerate().fold(0i64, |s, (i, v)| s.wrapping_add((*v as i64).wrapping_mul(i as i64 + 1)))
}
