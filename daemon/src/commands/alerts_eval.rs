//! `trajaird alerts-eval`: conflict advisories (issue 15) scored offline against what
//! really happened in TrajAir scene files. Every window (the paper's protocol, at
//! `--stride`) is one tick; every pair of its agents is assessed by the three methods of
//! [`crate::alerts::Method`], the alert levels run their hysteresis along each pair's
//! ticks, and the alerts are scored against the pair's true separations at 1 Hz from the
//! scene file (all its frames, not only the 12 targets): see [`crate::alerts::scoring`]
//! for what an event, a detection and a false alert are.
//!
//! Prints one JSON object: `events` and `flight_hours` (seconds each agent is present
//! in the files, over 3,600), and per level and per method `recall`,
//! `median_warning_s`, `false_alerts_per_hour`. With `--calibrate` it prints instead the
//! model's reliability table: predicted probability of losing well-clear within 120 s
//! (bins of 0.1) against the observed share of ticks after which the pair did, over the
//! ticks at which the pair is not already inside. `--sweep` adds the model's figures at
//! every probability threshold (`precision`: the share of alerts that are not false).
use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context;
use serde_json::{json, Value};
use trajair_core::model::{AgentInput, LatentKind, Model, Scratch, MAX_AGENTS};

use crate::alerts::geometry::{interpolate, separation, Track1s, HORIZON_S, PREDICTED_POINTS};
use crate::alerts::scoring::{events, median_s, score, Score, Tick, Truth};
use crate::alerts::calibration::{isotonic_fit, Bin};
use crate::alerts::{AlertState, Calibration, Hysteresis, LevelSet, Method, PairAssessment, Volume};
use crate::commands::eval::{on_threads, sample_scene};
use crate::trajair_data::{scene_files, SceneFile, WindowAgent, OBS_LEN};

#[derive(clap::Args)]
pub struct Args {
    /// int8 model file, or `default` (the compiled-in models/edge-w5e-q2.tjq8).
    #[arg(long)]
    pub model: PathBuf,
    /// Directory of TrajAir scene files (`*.txt`), or one scene file; repeat for several.
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Window stride in frames (windows of a pair are `stride` seconds apart), at least 1.
    #[arg(long, default_value_t = 1, value_parser = parse_at_least_one)]
    pub stride: usize,
    /// Joint samples per window (a modes model runs min(N, its modes)).
    #[arg(long, default_value_t = 5)]
    pub samples: usize,
    /// Base seed of the latent generator (CVAE models; window i uses seed + i).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (results do not depend on it).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Use every K-th scene file of each directory (sorted by name, from the first): a
    /// validation slice of the train files for --calibrate.
    #[arg(long, default_value_t = 1, value_parser = parse_at_least_one)]
    pub every: usize,
    /// Print the model's reliability tables instead of the alert scores: well-clear within
    /// 120 s in tenths, and per level by share of futures, with the isotonic calibration
    /// fitted to them (`calibrated_levels`: the levels with it, for `--levels` or the
    /// config's `[[alerts.levels]]`) and each level's own calibration, if it has one for
    /// this model, checked against the observed frequencies.
    #[arg(long)]
    pub calibrate: bool,
    /// With --calibrate: a level's fit goes into `calibrated_levels` only when at least this
    /// many of its ticks with a share above 0 were followed by a loss (fewer is too little
    /// evidence for a probability).
    #[arg(long, default_value_t = 30)]
    pub min_losses: usize,
    /// Also print, per level, the model's figures at every probability threshold k / N
    /// (`model_sweep`: the precision-recall curve over the threshold).
    #[arg(long)]
    pub sweep: bool,
    /// Also list every event (`event_list`): the pair, its file, the episode and each
    /// method's warning time or lateness, per level.
    #[arg(long)]
    pub list_events: bool,
    /// Leave out the seconds at which both aircraft of a pair move slower than this
    /// (horizontal, m/s, from their 1 s positions): no tick is assessed and no loss counted
    /// then. TrajAir keeps some pairs near the runway at walking pace; 0 keeps everything.
    #[arg(long, default_value_t = 0.0)]
    pub min_speed_mps: f64,
    /// Alert levels and hysteresis as JSON (`{"levels": [{"name", "min_probability",
    /// "max_time_to_loss_s", "volume": {"horizontal_m", "vertical_m"}}], "hysteresis":
    /// {"hold_s", "margin", "forget_after_s"}}`); default advisory / caution / warning.
    #[arg(long)]
    pub levels: Option<PathBuf>,
}

fn parse_at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(e) => Err(format!("{s:?}: {e}")),
    }
}

/// Each agent's true positions by frame, per scene file.
type SceneTracks = BTreeMap<u32, Vec<(i64, [f64; 3])>>;
/// The ticks of each pair (scene, lower id, higher id), in time order.
type PairTicks = BTreeMap<(usize, u32, u32), Vec<PairTick>>;

/// One window of one scene file.
struct Job {
    scene: usize,
    present_s: i64,
    agents: Vec<WindowAgent>,
    index: u64,
}

/// One pair at one tick: per level and method (in `Method::ALL` order) the probability
/// of the level's condition, and the calibration figures (well-clear within 120 s).
struct PairTick {
    scene: usize,
    a: u32,
    b: u32,
    t_s: i64,
    level_p: Vec<[f64; 3]>,
    model_p120: f64,
    cv_p120: f64,
    inside_now: bool,
}

fn to_input(a: &WindowAgent) -> AgentInput {
    let mut i = AgentInput::default();
    i.obs[..OBS_LEN].copy_from_slice(&a.obs);
    i.wind[..OBS_LEN].copy_from_slice(&a.wind);
    i
}

/// The assessments of every pair of one window.
fn assess_window(model: &Model<'_>, scratch: &mut Scratch<MAX_AGENTS>, job: &Job, samples: usize, seed: u64, levels: &LevelSet, volumes: &[Volume]) -> anyhow::Result<Vec<PairTick>> {
    let agents = &job.agents;
    let inputs: Vec<AgentInput> = agents.iter().map(to_input).collect();
    let predictions = sample_scene(model, scratch, &inputs, samples, seed)?;
    // model_tracks[agent][sample]
    let model_tracks: Vec<Vec<Track1s>> = (0..agents.len())
        .map(|i| {
            predictions
                .iter()
                .map(|p| {
                    let pts: [[f64; 3]; PREDICTED_POINTS] = std::array::from_fn(|k| p[i].points[k]);
                    interpolate(agents[i].obs[OBS_LEN - 1], &pts)
                })
                .collect()
        })
        .collect();
    let mut out = Vec::new();
    for i in 0..agents.len() {
        for j in i + 1..agents.len() {
            let (ai, aj) = (&agents[i], &agents[j]);
            let (ai_now, aj_now) = (ai.obs[OBS_LEN - 1], aj.obs[OBS_LEN - 1]);
            let mut by_volume: Vec<[PairAssessment; 3]> = Vec::with_capacity(volumes.len());
            for &v in volumes {
                by_volume.push([
                    PairAssessment::from_samples(&model_tracks[i], &model_tracks[j], v)?,
                    PairAssessment::constant_velocity(ai.obs[OBS_LEN - 2], ai_now, aj.obs[OBS_LEN - 2], aj_now, v)?,
                    PairAssessment::present(ai_now, aj_now, v)?,
                ]);
            }
            let of = |v: Volume| volumes.iter().position(|x| *x == v).context("a level's volume was not assessed");
            let mut level_p = Vec::with_capacity(levels.levels.len());
            for l in &levels.levels {
                let a = &by_volume[of(l.volume)?];
                level_p.push([l.probability(&a[0])?, l.probability(&a[1])?, l.probability(&a[2])?]);
            }
            let wc = &by_volume[of(Volume::WELL_CLEAR)?];
            out.push(PairTick {
                scene: job.scene,
                a: ai.id,
                b: aj.id,
                t_s: job.present_s,
                level_p,
                model_p120: wc[0].probability(),
                cv_p120: wc[1].probability(),
                inside_now: wc[2].probability() == 1.0,
            });
        }
    }
    Ok(out)
}

/// Per aircraft of one scene, the seconds at which it moved slower than `--min-speed-mps`.
#[derive(Default)]
struct SlowSeconds(BTreeMap<u32, std::collections::BTreeSet<i64>>);

impl SlowSeconds {
    fn new(tracks: &SceneTracks, min_speed_mps: f64) -> Self {
        if min_speed_mps <= 0.0 {
            return SlowSeconds::default();
        }
        let slow = |track: &[(i64, [f64; 3])]| {
            // speed over the step into each point (the first: out of it), km per s -> m/s
            (0..track.len())
                .filter(|&i| {
                    let (p, q) = if i == 0 { (track.first(), track.get(1)) } else { (track.get(i - 1), track.get(i)) };
                    match (p, q) {
                        (Some(p), Some(q)) if q.0 > p.0 => {
                            let (h, _) = separation(p.1, q.1);
                            h / ((q.0 - p.0) as f64) < min_speed_mps
                        }
                        _ => false,
                    }
                })
                .map(|i| track[i].0)
                .collect()
        };
        SlowSeconds(tracks.iter().map(|(id, t)| (*id, slow(t))).collect())
    }

    /// Both aircraft of `ids` slow at `second`.
    fn both(&self, ids: (u32, u32), second: i64) -> bool {
        let is_slow = |id| self.0.get(&id).is_some_and(|s| s.contains(&second));
        is_slow(ids.0) && is_slow(ids.1)
    }
}

/// The seconds at which a pair's true separation is inside `volume`: the frames in which
/// both appear, but those at which both are slow (`slow`).
fn true_inside(a: &[(i64, [f64; 3])], b: &[(i64, [f64; 3])], volume: &Volume, slow: &SlowSeconds, ids: (u32, u32)) -> Vec<i64> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        match a[i].0.cmp(&b[j].0) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                let (h, v) = separation(a[i].1, b[j].1);
                if volume.contains(h, v) && !slow.both(ids, a[i].0) {
                    out.push(a[i].0);
                }
                i += 1;
                j += 1;
            }
        }
    }
    out
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let report = evaluate(&args)?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// The library form of the command: the JSON it prints.
pub fn evaluate(args: &Args) -> anyhow::Result<Value> {
    let levels: LevelSet = match &args.levels {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("levels {}", p.display()))?;
            serde_json::from_str(&text).with_context(|| format!("levels {}", p.display()))?
        }
        None => LevelSet::default(),
    };
    levels.validate().context("--levels")?;
    let mut volumes = levels.volumes();
    if !volumes.contains(&Volume::WELL_CLEAR) {
        volumes.push(Volume::WELL_CLEAR);
    }
    let bytes = crate::predict::model::model_bytes(&args.model)?;
    let model = Model::parse(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", args.model.display()))?;
    let c = model.config();
    anyhow::ensure!(c.obs_len == OBS_LEN && c.pred_len == PREDICTED_POINTS, "{}: the model predicts {} points from {}; alerts need {PREDICTED_POINTS} from {OBS_LEN}", args.model.display(), c.pred_len, c.obs_len);
    let samples = match c.latent {
        LatentKind::Modes => args.samples.min(c.modes),
        LatentKind::Cvae => args.samples,
    };
    anyhow::ensure!(samples >= 1, "--samples must be at least 1");

    // scenes, their windows with two or more agents, and the true tracks
    let mut tracks = Vec::new();
    let mut files_used: Vec<String> = Vec::new();
    let mut jobs = Vec::new();
    let (mut windows, mut bad_lines, mut files, mut agent_seconds) = (0usize, 0usize, 0usize, 0usize);
    for dir in &args.data {
        let paths = if dir.is_file() { vec![dir.clone()] } else { scene_files(dir)?.into_iter().step_by(args.every).collect() };
        for path in paths {
            let scene = SceneFile::load(&path)?;
            files += 1;
            files_used.push(path.display().to_string());
            bad_lines += scene.bad_lines;
            let t = scene.tracks();
            agent_seconds += t.values().map(Vec::len).sum::<usize>();
            for (present_s, agents) in scene.timed_windows(args.stride) {
                windows += 1;
                if agents.len() >= 2 {
                    jobs.push(Job { scene: tracks.len(), present_s, agents, index: windows as u64 - 1 });
                }
            }
            tracks.push(t);
        }
    }
    anyhow::ensure!(files > 0, "no scene files (*.txt) in {}", args.data.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", "));
    let skipped = jobs.iter().filter(|j| j.agents.len() > MAX_AGENTS).count();
    jobs.retain(|j| j.agents.len() <= MAX_AGENTS);
    let total = jobs.len();
    tracing::info!(files, windows, pair_windows = total, skipped, samples, "assessing pairs");

    let results = on_threads(&jobs, args.threads, 2000, "windows with pairs", |scratch, _, job| {
        assess_window(&model, scratch, job, samples, args.seed.wrapping_add(job.index), &levels, &volumes)
    })?;
    let mut by_pair: PairTicks = BTreeMap::new();
    let mut pair_ticks = 0usize;
    let slow: Vec<SlowSeconds> = tracks.iter().map(|t| SlowSeconds::new(t, args.min_speed_mps)).collect();
    let mut slow_ticks = 0usize;
    for t in results.into_iter().flatten() {
        if slow[t.scene].both((t.a, t.b), t.t_s) {
            slow_ticks += 1;
            continue;
        }
        pair_ticks += 1;
        by_pair.entry((t.scene, t.a, t.b)).or_default().push(t);
    }
    for ticks in by_pair.values_mut() {
        ticks.sort_by_key(|t| t.t_s);
    }
    let flight_hours = agent_seconds as f64 / 3600.0;
    let common = json!({
        "files": files, "windows": windows, "pair_ticks": pair_ticks, "pairs": by_pair.len(),
        "skipped_windows": skipped, "bad_lines": bad_lines, "stride": args.stride, "samples": samples, "seed": args.seed,
        "min_speed_mps": args.min_speed_mps, "slow_pair_ticks": slow_ticks,
    });
    if args.calibrate {
        let model_id = if args.model == std::path::Path::new(crate::predict::model::DEFAULT_MODEL_ARG) && !args.model.exists() {
            crate::predict::model::DEFAULT_MODEL_ID.to_string()
        } else {
            args.model.display().to_string()
        };
        return calibration(&by_pair, &tracks, &slow, common, &levels, samples, &model_id, args.min_losses);
    }

    // per pair: truth per volume, then each level x method along the ticks
    let n_levels = levels.levels.len();
    let mut scores = vec![[Score::default(), Score::default(), Score::default()]; n_levels];
    let mut level_events = vec![0usize; n_levels];
    // the model's alerts at each threshold k / N (k = 1..=N), for the precision-recall curve
    let mut sweep = vec![vec![Score::default(); samples]; n_levels];
    let mut event_list: Vec<Value> = Vec::new();
    let mut wc_events = 0usize;
    let mut wc_episodes = 0usize;
    for ((scene, a, b), ticks) in &by_pair {
        let (ta, tb) = (&tracks[*scene][a], &tracks[*scene][b]);
        let truths: Vec<Truth> = volumes.iter().map(|v| Truth::new(true_inside(ta, tb, v, &slow[*scene], (*a, *b)))).collect();
        let of = |v: &Volume| volumes.iter().position(|x| x == v).unwrap_or(0);
        let quiet: Vec<Tick> = ticks.iter().map(|t| Tick { t_s: t.t_s, active: false, raised: false }).collect();
        let wc = &truths[of(&Volume::WELL_CLEAR)];
        wc_events += score(&quiet, wc).events;
        wc_episodes += wc.episodes.len();
        for (li, level) in levels.levels.iter().enumerate() {
            let truth = &truths[of(&level.volume)];
            level_events[li] += score(&quiet, truth).events;
            let mut outcomes = Vec::new();
            for (m, method_score) in scores[li].iter_mut().enumerate() {
                let seq = alert_ticks(ticks, li, m, level.min_probability, &levels.hysteresis);
                method_score.add(&score(&seq, truth));
                if args.list_events {
                    outcomes.push(events(&seq, truth));
                }
            }
            if let Some(first) = outcomes.first() {
                for (e, outcome) in first.iter().enumerate() {
                    let mut row = json!({
                        "level": level.name, "file": files_used[*scene], "a": a, "b": b,
                        "start_s": outcome.episode.start_s, "end_s": outcome.episode.end_s,
                    });
                    for (m, method) in Method::ALL.iter().enumerate() {
                        let o = &outcomes[m][e];
                        row[method.name()] = json!({"warning_s": o.warning_s, "late": o.late});
                    }
                    event_list.push(row);
                }
            }
            for (k, sweep_score) in sweep[li].iter_mut().enumerate() {
                let min_p = (k + 1) as f64 / samples as f64;
                sweep_score.add(&score(&alert_ticks(ticks, li, 0, min_p, &levels.hysteresis), truth));
            }
        }
    }
    let mut level_json = serde_json::Map::new();
    for (li, level) in levels.levels.iter().enumerate() {
        let mut o = serde_json::Map::new();
        o.insert("events".into(), json!(level_events[li]));
        o.insert("min_probability".into(), json!(level.min_probability));
        o.insert("max_time_to_loss_s".into(), json!(level.max_time_to_loss_s));
        o.insert("volume".into(), json!(level.volume));
        for (m, method) in Method::ALL.iter().enumerate() {
            o.insert(method.name().into(), figures(&scores[li][m], flight_hours));
        }
        if args.sweep {
            let rows: Vec<Value> = sweep[li]
                .iter()
                .enumerate()
                .map(|(k, s)| {
                    let mut row = figures(s, flight_hours);
                    row["min_probability"] = json!((k + 1) as f64 / samples as f64);
                    row
                })
                .collect();
            o.insert("model_sweep".into(), Value::Array(rows));
        }
        level_json.insert(level.name.clone(), Value::Object(o));
    }
    let mut report = json!({
        "events": wc_events,
        "flight_hours": flight_hours,
        "levels": level_json,
        "well_clear_episodes": wc_episodes,
        "hysteresis": levels.hysteresis,
    });
    if args.list_events {
        report["event_list"] = Value::Array(event_list);
    }
    if let (Some(r), Some(c)) = (report.as_object_mut(), common.as_object()) {
        r.extend(c.clone());
    }
    Ok(report)
}

/// One level's alerts by one method along a pair's ticks, through the hysteresis.
fn alert_ticks(ticks: &[PairTick], level: usize, method: usize, min_probability: f64, h: &Hysteresis) -> Vec<Tick> {
    let mut state = AlertState::default();
    ticks
        .iter()
        .map(|t| {
            let step = state.update(t.t_s, t.level_p[level][method], min_probability, h);
            Tick { t_s: t.t_s, active: step.active, raised: step.raised }
        })
        .collect()
}

/// The figures printed for one level and method.
fn figures(s: &Score, flight_hours: f64) -> Value {
    json!({
        "recall": (s.events > 0).then(|| s.detected as f64 / s.events as f64),
        "median_warning_s": median_s(&s.warnings_s),
        "false_alerts_per_hour": if flight_hours > 0.0 { s.false_alerts as f64 / flight_hours } else { 0.0 },
        "precision": (s.alerts > 0).then(|| (s.alerts - s.false_alerts) as f64 / s.alerts as f64),
        "detected": s.detected,
        "late": s.late,
        "alerts": s.alerts,
        "false_alerts": s.false_alerts,
    })
}

/// The reliability table over the ticks at which the pair is not inside well-clear now,
/// and per level (`levels`) the one of its condition over the ticks not inside its volume
/// now, by share of futures k / `samples`, with the isotonic fit and the level's own
/// calibration (if it has one for `model_id`) beside the observed frequencies.
#[allow(clippy::too_many_arguments)]
fn calibration(by_pair: &PairTicks, tracks: &[SceneTracks], slow: &[SlowSeconds], common: Value, levels: &LevelSet, samples: usize, model_id: &str, min_losses: usize) -> anyhow::Result<Value> {
    const BINS: usize = 10;
    let horizon = HORIZON_S as i64;
    // [bin] -> (ticks, sum of predicted, losses); cv: [said no, said yes]
    let mut bins = [(0usize, 0f64, 0usize); BINS];
    let mut cv = [(0usize, 0usize); 2];
    for ((scene, a, b), ticks) in by_pair {
        let truth = Truth::new(true_inside(&tracks[*scene][a], &tracks[*scene][b], &Volume::WELL_CLEAR, &slow[*scene], (*a, *b)));
        for t in ticks.iter().filter(|t| !t.inside_now) {
            let lost = truth.loss_between(t.t_s + 1, t.t_s + horizon) as usize;
            let bin = ((t.model_p120 * BINS as f64).floor() as usize).min(BINS - 1);
            bins[bin].0 += 1;
            bins[bin].1 += t.model_p120;
            bins[bin].2 += lost;
            let c = &mut cv[(t.cv_p120 >= 0.5) as usize];
            c.0 += 1;
            c.1 += lost;
        }
    }
    let rows: Vec<Value> = bins
        .iter()
        .enumerate()
        .map(|(i, &(n, sum_p, lost))| {
            json!({
                "from": i as f64 / BINS as f64, "to": (i + 1) as f64 / BINS as f64, "ticks": n,
                "mean_predicted": (n > 0).then(|| sum_p / n as f64),
                "observed": (n > 0).then(|| lost as f64 / n as f64),
            })
        })
        .collect();
    let cv_rows: Vec<Value> = cv
        .iter()
        .enumerate()
        .map(|(p, &(n, lost))| json!({"predicted": p, "ticks": n, "observed": (n > 0).then(|| lost as f64 / n as f64)}))
        .collect();
    let mut level_reports = Vec::new();
    let mut calibrated_levels = levels.clone();
    for (l, level) in levels.levels.iter().enumerate() {
        let mut bins: Vec<Bin> = (0..=samples).map(|k| Bin { share: k as f64 / samples as f64, ..Bin::default() }).collect();
        for ((scene, a, b), ticks) in by_pair {
            let truth = Truth::new(true_inside(&tracks[*scene][a], &tracks[*scene][b], &level.volume, &slow[*scene], (*a, *b)));
            for t in ticks.iter().filter(|t| t.level_p[l][2] < 1.0) {
                let k = ((t.level_p[l][0] * samples as f64).round() as usize).min(samples);
                bins[k].ticks += 1;
                bins[k].losses += truth.loss_between(t.t_s + 1, t.t_s + i64::from(level.max_time_to_loss_s)) as usize;
            }
        }
        let fitted = Calibration { model_id: model_id.to_string(), points: isotonic_fit(&bins) };
        let own = level.calibration.as_ref().filter(|c| c.model_id == model_id);
        // Brier scores of the raw share, the fit and the level's own calibration.
        let brier = |p: &dyn Fn(f64) -> f64| {
            let n: usize = bins.iter().map(|b| b.ticks).sum();
            let sum: f64 = bins.iter().map(|b| {
                let q = p(b.share);
                b.losses as f64 * (1.0 - q).powi(2) + (b.ticks - b.losses) as f64 * q.powi(2)
            }).sum();
            (n > 0).then(|| sum / n as f64)
        };
        let table: Vec<Value> = bins
            .iter()
            .map(|b| {
                json!({
                    "share": b.share, "ticks": b.ticks, "losses": b.losses,
                    "observed": (b.ticks > 0).then(|| b.losses as f64 / b.ticks as f64),
                    "calibrated": own.and_then(|c| c.apply(model_id, b.share)),
                })
            })
            .collect();
        level_reports.push(json!({
            "name": level.name, "max_time_to_loss_s": level.max_time_to_loss_s, "volume": level.volume,
            "reliability": table,
            "brier_share": brier(&|x| x),
            "brier_fitted": if fitted.points.is_empty() { None } else { brier(&|x| fitted.apply(model_id, x).unwrap_or(x)) },
            "brier_calibrated": own.and_then(|c| brier(&|x| c.apply(model_id, x).unwrap_or(x))),
            "fitted": fitted.clone(),
        }));
        let evidence: usize = bins.iter().filter(|b| b.share > 0.0).map(|b| b.losses).sum();
        let report = level_reports.last_mut().and_then(Value::as_object_mut).context("level report")?;
        report.insert("losses_above_zero".into(), json!(evidence));
        // Without the evidence the level keeps no calibration (not the one it came with:
        // `calibrated_levels` is what this data supports).
        calibrated_levels.levels[l].calibration = (evidence >= min_losses && !fitted.points.is_empty()).then_some(fitted);
    }
    let mut report = json!({"reliability": rows, "cv_cpa": cv_rows, "levels": level_reports, "calibrated_levels": calibrated_levels, "model_id": model_id, "min_losses": min_losses});
    if let (Some(r), Some(c)) = (report.as_object_mut(), common.as_object()) {
        r.extend(c.clone());
    }
    Ok(report)
}
