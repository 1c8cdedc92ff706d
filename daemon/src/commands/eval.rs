//! `trajaird eval`: runs the int8 model (`trajair_core::model`) over TrajAir scene files
//! with the paper's protocol (`docs/reference/trajairnet.md` 1.2 windows, 1.6 metric) and
//! prints one JSON object:
//!
//! * `ade_km`, `fde_km`: per window, each latent sample's ADE averaged over the window's
//!   agents; the sample with the lowest mean ADE is kept (its FDE is reported with it: a
//!   joint, scene-level best-of-N); then the mean over windows.
//! * `cv_ade_km`, `cv_fde_km`: the constant-velocity baseline (zero-acceleration Verlet),
//!   averaged the same way (agents, then windows).
//! * `agent_min_ade_km`, `agent_min_fde_km`: ASCENT's reading of the same predictions:
//!   per agent the minimum ADE over samples and, separately, the minimum FDE, averaged over
//!   all agent-windows.
//!
//! With `--db` instead of `--data` it recomputes what `trajaird run` stored (its
//! predictions and live-accuracy scores) from the recorded fixes: see [`db`].
//!
//! Latents: `latent=cvae` models draw z from `ZGenerator` seeded with `seed + window
//! index` (reproducible per window); `latent=modes` models run their first `samples` modes.
//! TCN, wind and GAT run once per window, the decoder once per sample.
use std::path::PathBuf;

use anyhow::Context;
use serde::Serialize;
use trajair_core::model::{AgentInput, AgentPrediction, LatentKind, Model, Scratch, ZGenerator, MAX_AGENTS};

pub mod db;
pub use crate::trajair_data;
use crate::predict::accuracy::ade_fde;
use trajair_data::{constant_velocity, scene_files, SceneFile, WindowAgent, OBS_LEN, PRED_POINTS};

#[derive(clap::Args)]
pub struct Args {
    /// int8 model file (`docs/model-format.md`), or `default`: the model compiled into
    /// trajaird (models/edge-w5e-q2.tjq8 at build time).
    #[arg(long)]
    pub model: PathBuf,
    /// Directory of TrajAir scene files (`*.txt`), e.g. .../7days1/test.
    #[arg(long, required_unless_present = "db", conflicts_with = "db")]
    pub data: Option<PathBuf>,
    /// A recorder database written by `trajaird run`: recompute its stored predictions and
    /// live scores offline from its fixes, and say how many equal the stored ones (each
    /// stored scene carries its own samples, seed and wind: --samples/--stride/--seed
    /// do not apply).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// With --db: whose predictions (the `model_id` stored; default: the only one there).
    #[arg(long, requires = "db")]
    pub model_id: Option<String>,
    /// Latent samples per window (best of N); modes models use min(N, K) modes.
    #[arg(long, default_value_t = 5)]
    pub samples: usize,
    /// Window stride in frames (the reference's `skip`), at least 1.
    #[arg(long, default_value_t = 1, value_parser = parse_stride)]
    pub stride: usize,
    /// Base seed of the latent generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (windows are split between them; results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

#[derive(Serialize, Debug)]
pub struct Report {
    pub ade_km: f64,
    pub fde_km: f64,
    pub windows: usize,
    pub samples: usize,
    pub cv_ade_km: f64,
    pub cv_fde_km: f64,
    pub agent_min_ade_km: f64,
    pub agent_min_fde_km: f64,
    pub agent_windows: usize,
    /// Windows with more agents than the core's capacity (skipped, counted).
    pub skipped_windows: usize,
    pub bad_lines: usize,
    pub stride: usize,
    pub seed: u64,
}

#[derive(Default, Clone, Copy)]
struct WindowResult {
    ade: f64,
    fde: f64,
    cv_ade: f64,
    cv_fde: f64,
    agent_min_ade_sum: f64,
    agent_min_fde_sum: f64,
    agents: usize,
}

fn to_input(a: &WindowAgent) -> AgentInput {
    let mut i = AgentInput::default();
    i.obs[..OBS_LEN].copy_from_slice(&a.obs);
    i.wind[..OBS_LEN].copy_from_slice(&a.wind);
    i
}

/// Best-of-N as the paper does it: TCN, wind and GAT once (`encode`), then the decoder once
/// per latent sample (`latent=cvae`: z from `ZGenerator(seed)`, shared by the agents;
/// `latent=modes`: the first `samples` modes). Returns `[sample]` predictions.
pub(crate) fn sample_scene(model: &Model<'_>, scratch: &mut Scratch<MAX_AGENTS>, inputs: &[AgentInput], samples: usize, seed: u64) -> anyhow::Result<Vec<[AgentPrediction; MAX_AGENTS]>> {
    model.encode(inputs, scratch)?;
    let mut gen = ZGenerator::new(seed);
    let mut z = [0i8; trajair_core::model::MAX_LATENT];
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        let latent = gen.latent(model, k, &mut z)?;
        let mut pred = [AgentPrediction::default(); MAX_AGENTS];
        model.decode(latent, scratch, &mut pred)?;
        out.push(pred);
    }
    Ok(out)
}

fn eval_window(model: &Model<'_>, scratch: &mut Scratch<MAX_AGENTS>, window: &[WindowAgent], samples: usize, seed: u64) -> anyhow::Result<WindowResult> {
    let inputs: Vec<AgentInput> = window.iter().map(to_input).collect();
    let na = window.len();
    let mut best = (f64::INFINITY, 0.0);
    let mut min_ade = vec![f64::INFINITY; na];
    let mut min_fde = vec![f64::INFINITY; na];
    let q = model.config().pred_len.min(PRED_POINTS);
    for out in sample_scene(model, scratch, &inputs, samples, seed)? {
        let (mut sa, mut sf) = (0.0, 0.0);
        for (a, agent) in window.iter().enumerate() {
            let (ade, fde) = ade_fde(&out[a].points[..q], &agent.target[..q]);
            sa += ade;
            sf += fde;
            min_ade[a] = min_ade[a].min(ade);
            min_fde[a] = min_fde[a].min(fde);
        }
        let (ma, mf) = (sa / na as f64, sf / na as f64);
        if ma < best.0 {
            best = (ma, mf);
        }
    }
    let (mut ca, mut cf) = (0.0, 0.0);
    for agent in window {
        let (a, f) = ade_fde(&constant_velocity(agent), &agent.target);
        ca += a;
        cf += f;
    }
    Ok(WindowResult {
        ade: best.0,
        fde: best.1,
        cv_ade: ca / na as f64,
        cv_fde: cf / na as f64,
        agent_min_ade_sum: min_ade.iter().sum(),
        agent_min_fde_sum: min_fde.iter().sum(),
        agents: na,
    })
}

/// Evaluates; the library form of the command (used by tests through the binary).
pub fn evaluate(args: &Args, data: &std::path::Path) -> anyhow::Result<Report> {
    let bytes = crate::predict::model::model_bytes(&args.model)?;
    let model = Model::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args.model.display()))?;
    let samples = match model.config().latent {
        LatentKind::Modes => args.samples.min(model.config().modes),
        LatentKind::Cvae => args.samples,
    };
    anyhow::ensure!(samples >= 1, "--samples must be at least 1");
    let mut windows = Vec::new();
    let mut bad_lines = 0;
    for path in scene_files(data)? {
        let scene = SceneFile::load(&path)?;
        bad_lines += scene.bad_lines;
        windows.extend(scene.windows(args.stride));
    }
    anyhow::ensure!(!windows.is_empty(), "no windows in {}", data.display());
    let skipped = windows.iter().filter(|w| w.len() > MAX_AGENTS).count();
    let total = windows.len();
    tracing::info!(windows = total, skipped, samples, "evaluating");
    let results = on_threads(&windows, args.threads, 5000, "windows", |scratch, index, w| {
        if w.len() > MAX_AGENTS {
            return Ok(None);
        }
        eval_window(&model, scratch, w, samples, args.seed.wrapping_add(index as u64)).map(Some)
    })?;
    let mut acc = WindowResult::default();
    let mut n = 0usize;
    for w in results.into_iter().flatten() {
        acc.ade += w.ade;
        acc.fde += w.fde;
        acc.cv_ade += w.cv_ade;
        acc.cv_fde += w.cv_fde;
        acc.agent_min_ade_sum += w.agent_min_ade_sum;
        acc.agent_min_fde_sum += w.agent_min_fde_sum;
        acc.agents += w.agents;
        n += 1;
    }
    let nf = n.max(1) as f64;
    let af = acc.agents.max(1) as f64;
    Ok(Report {
        ade_km: acc.ade / nf,
        fde_km: acc.fde / nf,
        windows: n,
        samples,
        cv_ade_km: acc.cv_ade / nf,
        cv_fde_km: acc.cv_fde / nf,
        agent_min_ade_km: acc.agent_min_ade_sum / af,
        agent_min_fde_km: acc.agent_min_fde_sum / af,
        agent_windows: acc.agents,
        skipped_windows: skipped,
        bad_lines,
        stride: args.stride,
        seed: args.seed,
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(db) = &args.db {
        let bytes = crate::predict::model::model_bytes(&args.model)?;
        let model = Model::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args.model.display()))?;
        let report = db::evaluate(&model, args.model_id.as_deref(), db)?;
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let data = args.data.as_deref().context("--data or --db is required")?;
    let report = evaluate(&args, data)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
/// Runs `work` over `jobs` on `threads` scoped threads (1..=64), each with its own model
/// scratch, and returns the results in job order; `work` gets the job's index (its seed's
/// offset, so results do not depend on the thread count). Progress is logged every `every`
/// jobs done.
pub fn on_threads<J: Sync, R: Send>(
    jobs: &[J],
    threads: usize,
    every: usize,
    what: &str,
    work: impl Fn(&mut Scratch<MAX_AGENTS>, usize, &J) -> anyhow::Result<R> + Sync,
) -> anyhow::Result<Vec<R>> {
    let total = jobs.len();
    let chunk = total.div_ceil(threads.clamp(1, 64)).max(1);
    let done = std::sync::atomic::AtomicUsize::new(0);
    let parts: Vec<anyhow::Result<Vec<R>>> = std::thread::scope(|sc| {
        let handles: Vec<_> = jobs
            .chunks(chunk)
            .enumerate()
            .map(|(ci, part)| {
                let (work, done) = (&work, &done);
                sc.spawn(move || -> anyhow::Result<Vec<R>> {
                    let mut scratch: Box<Scratch<MAX_AGENTS>> = Box::new(Scratch::new());
                    let mut v = Vec::with_capacity(part.len());
                    for (i, job) in part.iter().enumerate() {
                        v.push(work(&mut scratch, ci * chunk + i, job)?);
                        let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                        if d.is_multiple_of(every.max(1)) {
                            tracing::info!("{d}/{total} {what}");
                        }
                    }
                    Ok(v)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("worker panicked")))).collect()
    });
    let mut out = Vec::with_capacity(total);
    for part in parts {
        out.extend(part?);
    }
    Ok(out)
}


fn parse_stride(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("the stride must be at least 1 frame".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{s:?}: {e}")),
    }
}
