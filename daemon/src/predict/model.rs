//! The predictors the live loop can run: the int8 TrajAirNet of `trajair_core::model`
//! (best-of-N as the paper does it: encoder and GAT once per scene, the decoder once per
//! latent sample, one z shared by all agents; docs/model-format.md section 7 for the seeded
//! z), and the paper's constant-velocity baseline (zero-acceleration Verlet, trajairnet.md
//! 1.7) for when no model is wanted.
use trajair_core::model::{AgentInput, AgentPrediction, LatentKind, Model, ModelError, Scratch, ZGenerator, MAX_AGENTS, MAX_LATENT};

/// Observed points per agent (t-10 s ... t at 1 Hz): the core's protocol.
pub const OBS_LEN: usize = trajair_core::protocol::OBSERVED_POINTS;
/// Predicted points per agent (+10 s ... +120 s).
pub const PRED_POINTS: usize = trajair_core::protocol::PREDICTED_POINTS;
/// Seconds between predicted points.
pub const PRED_STEP_S: i64 = trajair_core::protocol::PREDICTION_STEP_S as i64;

pub use trajair_core::protocol::Track12;

/// The compiled-in default model: `m4` trained on all four TrajAir train parts
/// (`models/README.md`), 5 learned modes, 326 KiB.
pub static DEFAULT_MODEL: &[u8] = include_bytes!("../../../models/edge-w5e-q2.tjq8");
pub const DEFAULT_MODEL_ID: &str = "models/edge-w5e-q2.tjq8";

/// The largest model file read (the paper configuration is 2.1 MB, the M4 ones a third of
/// a megabyte): a wrong path to a huge or sparse file is refused before it is read.
pub const MAX_MODEL_BYTES: u64 = 16 << 20;

/// The `--model` value that names the model compiled into the binary (`eval --model default`).
pub const DEFAULT_MODEL_ARG: &str = "default";

/// A `--model` argument's bytes: `default` is the compiled-in model (unless a file of that
/// name is in the working directory, which wins, as a path would), anything else a file.
pub fn model_bytes(arg: &std::path::Path) -> anyhow::Result<std::borrow::Cow<'static, [u8]>> {
    if arg == std::path::Path::new(DEFAULT_MODEL_ARG) && !arg.exists() {
        return Ok(std::borrow::Cow::Borrowed(DEFAULT_MODEL));
    }
    read_model_file(arg).map(std::borrow::Cow::Owned)
}

/// Reads a model file, refusing what cannot be one (not a regular file, larger than
/// [`MAX_MODEL_BYTES`]) before reading it; the format itself is checked by `Model::parse`.
pub fn read_model_file(path: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| anyhow::anyhow!("model {}: {e}", path.display()))?;
    let meta = file.metadata().map_err(|e| anyhow::anyhow!("model {}: {e}", path.display()))?;
    anyhow::ensure!(meta.is_file(), "model {}: not a regular file", path.display());
    anyhow::ensure!(
        meta.len() <= MAX_MODEL_BYTES,
        "model {}: {} bytes, more than any model file ({} MiB at most); is this the right file?",
        path.display(),
        meta.len(),
        MAX_MODEL_BYTES >> 20
    );
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // `take`: a file that grows while read cannot get past the bound either.
    file.take(MAX_MODEL_BYTES + 1).read_to_end(&mut bytes).map_err(|e| anyhow::anyhow!("model {}: {e}", path.display()))?;
    anyhow::ensure!(bytes.len() as u64 <= MAX_MODEL_BYTES, "model {}: grew past {} MiB while read", path.display(), MAX_MODEL_BYTES >> 20);
    Ok(bytes)
}

/// One agent of a scene: its 11 observed runway-frame points and the wind it flew in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneAgent {
    pub address: u32,
    pub obs: [[f64; 3]; OBS_LEN],
    /// Runway-frame air-mass velocity (m/s), the same at every observed point: one METAR.
    pub wind: [f64; 2],
}

#[derive(Debug)]
pub enum PredictError {
    Model(ModelError),
    /// More agents than the core's scratch holds (the caller splits scenes).
    TooManyAgents(usize),
    /// The model's configuration does not match the live loop's 11 -> 12 protocol.
    Protocol { obs_len: usize, pred_len: usize },
}

impl std::fmt::Display for PredictError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PredictError::Model(e) => write!(f, "model: {e}"),
            PredictError::TooManyAgents(n) => write!(f, "{n} agents, at most {MAX_AGENTS} per scene"),
            PredictError::Protocol { obs_len, pred_len } => {
                write!(f, "model observes {obs_len} and predicts {pred_len} points; the live loop needs {OBS_LEN} and {PRED_POINTS}")
            }
        }
    }
}
impl std::error::Error for PredictError {}
impl From<ModelError> for PredictError {
    fn from(e: ModelError) -> Self {
        PredictError::Model(e)
    }
}

/// Something that turns a scene into N sampled futures per agent.
pub trait Predictor: Send {
    fn id(&self) -> &str;
    /// Samples actually drawn for a request of `n` (a modes model has at most K).
    fn samples(&self, n: usize) -> usize;
    /// `[sample][agent]` predictions for the scene, reproducible from `seed`.
    fn predict(&mut self, agents: &[SceneAgent], samples: usize, seed: u64) -> Result<Vec<Vec<Track12>>, PredictError>;
}

pub struct Int8Predictor {
    model: Model<'static>,
    scratch: Box<Scratch<MAX_AGENTS>>,
    id: String,
}

impl Int8Predictor {
    pub fn new(bytes: &'static [u8], id: impl Into<String>) -> Result<Self, PredictError> {
        let model = Model::parse(bytes)?;
        let c = model.config();
        if c.obs_len != OBS_LEN || c.pred_len != PRED_POINTS {
            return Err(PredictError::Protocol { obs_len: c.obs_len, pred_len: c.pred_len });
        }
        Ok(Int8Predictor { model, scratch: Box::new(Scratch::new()), id: id.into() })
    }

    /// The default model compiled into the binary.
    pub fn default_model() -> Result<Self, PredictError> {
        Self::new(DEFAULT_MODEL, DEFAULT_MODEL_ID)
    }

    /// A model file named in the configuration. Its bytes live as long as the process
    /// (the model borrows them in place), so they are leaked once on purpose.
    pub fn from_file(path: &std::path::Path) -> anyhow::Result<Self> {
        let bytes = read_model_file(path)?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        Self::new(bytes, path.display().to_string()).map_err(|e| anyhow::anyhow!("model {}: {e}", path.display()))
    }
}

impl Predictor for Int8Predictor {
    fn id(&self) -> &str {
        &self.id
    }
    fn samples(&self, n: usize) -> usize {
        match self.model.config().latent {
            LatentKind::Cvae => n,
            LatentKind::Modes => n.min(self.model.config().modes),
        }
    }
    fn predict(&mut self, agents: &[SceneAgent], samples: usize, seed: u64) -> Result<Vec<Vec<Track12>>, PredictError> {
        if agents.len() > MAX_AGENTS {
            return Err(PredictError::TooManyAgents(agents.len()));
        }
        let inputs: Vec<AgentInput> = agents
            .iter()
            .map(|a| {
                let mut i = AgentInput::default();
                i.obs[..OBS_LEN].copy_from_slice(&a.obs);
                for w in i.wind[..OBS_LEN].iter_mut() {
                    *w = a.wind;
                }
                i
            })
            .collect();
        self.model.encode(&inputs, &mut self.scratch)?;
        let mut gen = ZGenerator::new(seed);
        let mut z = [0i8; MAX_LATENT];
        let mut out = Vec::with_capacity(samples);
        for k in 0..self.samples(samples) {
            let latent = gen.latent(&self.model, k, &mut z)?;
            let mut pred = [AgentPrediction::default(); MAX_AGENTS];
            self.model.decode(latent, &mut self.scratch, &mut pred)?;
            out.push(
                pred[..agents.len()]
                    .iter()
                    .map(|p| {
                        let mut t = [[0.0; 3]; PRED_POINTS];
                        t.copy_from_slice(&p.points[..PRED_POINTS]);
                        t
                    })
                    .collect(),
            );
        }
        Ok(out)
    }
}

/// The paper's constant-velocity baseline: p_k = x10 + k (x10 - x0), one "sample".
pub struct ConstantVelocity;

pub use trajair_core::protocol::constant_velocity;

impl Predictor for ConstantVelocity {
    fn id(&self) -> &str {
        "constant-velocity"
    }
    fn samples(&self, _n: usize) -> usize {
        1
    }
    fn predict(&mut self, agents: &[SceneAgent], _samples: usize, _seed: u64) -> Result<Vec<Vec<Track12>>, PredictError> {
        Ok(vec![agents.iter().map(|a| constant_velocity(&a.obs)).collect()])
    }
}
