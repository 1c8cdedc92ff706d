//! `trajaird eval --db`: the offline path over what the live loop recorded, so a site can
//! check its predictions and live accuracy (issue 7) against an independent recomputation.
//!
//! From the recorder's database (schema: `store::schema`, migration 2 for predictions):
//! 1. the recorded fixes, in the order they were stored, through the 1 Hz resampler the
//!    live loop uses (`predict::resampler`: TrajAir's filters, gap fill, runway frame),
//!    with the live loop's tick schedule in event time (the tick of second T closes every
//!    second before T and acts after every fix stamped before `T + TICK_AFTER_SECOND_S`,
//!    before any later one), from empty state at each `stream_start` event (the live loop
//!    starts afresh there: daemon start, window open), noting when each 1 Hz point became
//!    known: a gap is filled only when the aircraft is seen again, so the live loop,
//!    scoring at +120 s, cannot use a fill that comes later, and neither does this;
//! 2. every stored scene (rows sharing `t0` and `seed`, in address order) rebuilt from those
//!    tracks: the 11 points `t0-10 ..= t0` of each of its aircraft and the wind stored with
//!    it, run through eval's own int8 loop (encode once, `samples` decoder passes, z from
//!    `ZGenerator(seed)`);
//! 3. each scene scored with the paper's metric (`predict::accuracy::best_of_n`,
//!    trajairnet.md 1.6: joint best-of-N over the agents whose 120 s afterwards were all
//!    known), averaged per UTC hour and day.
//!
//! 4. the conflict alerts (when the database has an `alerts` table): every pair of every
//!    recomputed scene assessed as the live loop does (`alerts::live::assess_scene`), the
//!    alerts advanced once per second of each epoch with the levels the daemon stored (its
//!    `alert_levels` event; the defaults without one), scored on the tracks as known at each
//!    tick, closed at the epoch's end as the live loop's reset does.
//!
//! The report counts how many stored predictions and scores the offline results equal bit
//! for bit (points compared as the f32 the store keeps, scores as f64), and how many stored
//! alert rows equal, field for field, the offline alert's state at some tick (a stored row
//! is the alert's last state when the daemon stopped, offline runs on past it).
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use anyhow::bail;
use serde::Serialize;
use trajair_core::model::{AgentInput, Model, Scratch, MAX_AGENTS};
use trajair_core::protocol::{OBSERVED_POINTS as OBS_LEN, PREDICTED_POINTS as PRED_POINTS};

use crate::predict::{self, accuracy::best_of_n};
use crate::records::FixRow;
use crate::store::predictions::encode_points;
use crate::site::{ModelView, Site};
use crate::store::prediction_chunks::{to_metres, Points};
use crate::store::read::{Reader, StoredPoints};

const PRED_STEP_S: i64 = trajair_core::protocol::PREDICTION_STEP_S as i64;
const HORIZON_S: i64 = trajair_core::protocol::HORIZON_S as i64;

/// Mean ADE/FDE of the scenes scored in one UTC period.
#[derive(Serialize, Debug, Clone, PartialEq)]
pub struct Bucket {
    pub start: i64,
    pub windows: u64,
    pub ade_km: f64,
    pub fde_km: f64,
}

/// How the offline results compare with what the live loop stored.
#[derive(Serialize, Debug, Default, Clone, PartialEq)]
pub struct Agreement {
    /// Stored predictions whose points equal the offline ones: bit for bit as f32 for the
    /// recent tier's rows, in integer metres (the compacted tier's unit, rounded as the
    /// compactor rounds) for compacted ones that kept their points.
    pub predictions_equal: usize,
    pub predictions_differ: usize,
    /// Of those equal or differing, the compacted ones compared in integer metres.
    pub compacted_compared: usize,
    /// Compacted predictions whose points the interval dropped (`store.prediction_samples_every_s`):
    /// their scene is recomputed and scored, their points cannot be compared.
    pub compacted_without_points: usize,
    /// Largest |live - offline| over every point of the rows that differ (km).
    pub max_point_diff_km: f64,
    pub scores_equal: usize,
    pub scores_differ: usize,
    /// Scenes the live loop scored but offline could not (or the reverse).
    pub scores_only_live: usize,
    pub scores_only_offline: usize,
}

#[derive(Serialize, Debug)]
pub struct DbReport {
    pub scenes: usize,
    pub prediction_rows: usize,
    /// Scenes whose 11 s are not all in the offline tracks (not recomputed).
    pub scenes_incomplete_offline: usize,
    pub fixes: usize,
    pub scored_windows: usize,
    pub unscorable_windows: usize,
    /// Means over scored scenes.
    pub ade_km: f64,
    pub fde_km: f64,
    pub hourly: Vec<Bucket>,
    pub daily: Vec<Bucket>,
    pub live: Agreement,
    /// The alerts' agreement; None when the database has no `alerts` table.
    pub alerts: Option<AlertsAgreement>,
}

/// How the offline alerts compare with the stored ones.
#[derive(Serialize, Debug, Default, Clone, PartialEq)]
pub struct AlertsAgreement {
    /// Stored alert rows of the model.
    pub stored: usize,
    /// Stored rows equal, field for field (f64 bit for bit), to the offline alert's state at
    /// some tick.
    pub equal: usize,
    pub differ: usize,
    /// Alerts (pair and opening second) only stored, or only offline.
    pub only_live: usize,
    pub only_offline: usize,
    /// Offline alerts and how many of them were scored, and lost.
    pub offline: usize,
    pub offline_scored: usize,
    pub offline_lost: usize,
}

/// Per epoch, per scene second, the pairs the recomputed scenes assessed.
type ScenePairs = BTreeMap<usize, BTreeMap<i64, Vec<crate::alerts::live::PairTick>>>;

/// The alert levels in force at `t`: the last `alert_levels` event at or before it, else
/// the first, else the defaults.
fn levels_at(events: &[(f64, crate::alerts::LevelSet)], t: f64) -> crate::alerts::LevelSet {
    events.iter().rev().find(|(at, _)| *at <= t).or(events.first()).map(|(_, l)| l.clone()).unwrap_or_default()
}

/// Runs the alerts over each epoch's seconds as the live loop does and compares them with
/// the stored rows of `model_id`.
fn recompute_alerts(epochs: &[Epoch], pairs: &ScenePairs, levels: &[(f64, crate::alerts::LevelSet)], model_id: &str, stored: &[crate::alerts::live::AlertRow]) -> anyhow::Result<AlertsAgreement> {
    use crate::alerts::live::{AlertRow, LiveAlerts};
    let stored: Vec<&AlertRow> = stored.iter().filter(|r| r.model_id == model_id).collect();
    let stored_last = stored.iter().map(|r| r.closed_time.unwrap_or(r.updated_time) as i64).max();
    let key = |r: &AlertRow| (r.address_a, r.address_b, r.opened_time as i64);
    let mut versions: BTreeMap<(u32, u32, i64), Vec<AlertRow>> = BTreeMap::new();
    for (e, by_second) in pairs {
        let (Some(epoch), Some((&first, _)), Some((&last_scene, _))) = (epochs.get(*e), by_second.first_key_value(), by_second.last_key_value()) else { continue };
        let mut alerts = LiveAlerts::new(levels_at(levels, epoch.start)).map_err(|e| anyhow::anyhow!("stored alert levels: {e}"))?;
        // The live loop's last scene second of an epoch is the second before the next
        // epoch's first stamp; the last epoch runs on until every alert could be scored.
        let next = epochs.get(e + 1).map(|n| n.start.floor() as i64 - 1);
        let last = next.unwrap_or_else(|| last_scene.max(stored_last.unwrap_or(last_scene)) + crate::alerts::geometry::HORIZON_S as i64 + 1);
        let none = Vec::new();
        for second in first..=last {
            let known_by = tick_time(second + 1);
            let position = |address: u32, q: i64| epoch.tracks.get(&address)?.get(&q).filter(|k| k.at <= known_by).map(|k| k.point);
            let ev = alerts.tick(second, by_second.get(&second).unwrap_or(&none), model_id, position);
            for row in ev.rows {
                versions.entry(key(&row)).or_default().push(row);
            }
        }
        if next.is_some() {
            for row in alerts.reset(last) {
                versions.entry(key(&row)).or_default().push(row);
            }
        }
    }
    let mut a = AlertsAgreement { stored: stored.len(), ..AlertsAgreement::default() };
    let mut seen = std::collections::BTreeSet::new();
    for r in &stored {
        seen.insert(key(r));
        match versions.get(&key(r)) {
            None => a.only_live += 1,
            Some(v) if v.iter().any(|o| o == *r) => a.equal += 1,
            Some(_) => a.differ += 1,
        }
    }
    a.only_offline = versions.keys().filter(|k| !seen.contains(k)).count();
    a.offline = versions.len();
    let finals: Vec<&AlertRow> = versions.values().filter_map(|v| v.last()).collect();
    a.offline_scored = finals.iter().filter(|r| r.scored).count();
    a.offline_lost = finals.iter().filter(|r| r.lost == Some(true)).count();
    Ok(a)
}

struct StoredRow {
    address: u32,
    points: StoredPoints,
}

struct StoredScene {
    t0: i64,
    seed: u64,
    samples: usize,
    wind: [f64; 2],
    rows: Vec<StoredRow>,
}

/// The stored predictions grouped into scenes (rows sharing `t0` and `seed`, in the order
/// stored); the number of rows.
fn scenes_of(rows: Vec<crate::store::read::StoredPrediction>) -> (Vec<StoredScene>, usize) {
    let n = rows.len();
    let mut scenes: Vec<StoredScene> = Vec::new();
    for r in rows {
        let row = StoredRow { address: r.address, points: r.points };
        match scenes.last_mut() {
            Some(s) if s.t0 == r.t0 as i64 && s.seed == r.seed => s.rows.push(row),
            _ => scenes.push(StoredScene { t0: r.t0 as i64, seed: r.seed, samples: r.samples, wind: r.wind, rows: vec![row] }),
        }
    }
    (scenes, n)
}

/// One 1 Hz point and the time (Unix s) the live loop had it.
#[derive(Clone, Copy)]
struct Known {
    point: [f64; 3],
    at: f64,
}

type Track = BTreeMap<i64, Known>;

/// When the 1 Hz tick of second `second` acts (event time), as the live loop runs it.
fn tick_time(second: i64) -> f64 {
    second as f64 + predict::TICK_AFTER_SECOND_S
}

/// The 1 Hz tracks of one input epoch: address -> second -> point.
struct Epoch {
    /// The `stream_start` time (event time of its first item); scenes the live loop
    /// predicted at a tick after it belong to it.
    start: f64,
    /// The site the daemon ran with (the `sites` row in force at the start; KBTP when the
    /// database has none).
    site: Site,
    tracks: HashMap<u32, Track>,
}

/// The live loop's epochs: the resampler run over each epoch's fixes with the live tick
/// schedule. A tick acts once the stream has passed it: the ticks up to a fix's stamp come
/// before the fix, as in the live loop, which runs them before each batch (event time). An
/// epoch ends where the next starts (the live loop resets then), the last runs on.
fn epochs(fixes: &[FixRow], starts: &[f64], sites: &[(f64, Site)]) -> Vec<Epoch> {
    let site_at = |t: f64| sites.iter().rev().find(|(since, _)| *since <= t).or(sites.first()).map(|(_, s)| s.clone()).unwrap_or_else(Site::kbtp);
    let mut out: Vec<Epoch> = Vec::new();
    let mut begin = 0usize;
    let bounds: Vec<f64> = starts.iter().copied().filter(|s| s.is_finite()).collect();
    // Epoch k holds the fixes stamped from starts[k] (inclusive) to starts[k + 1].
    let mut k = 0usize;
    let first_start = bounds.first().copied().unwrap_or(f64::NEG_INFINITY);
    let mut epoch_start = first_start.min(fixes.first().map_or(f64::INFINITY, |f| f.time));
    loop {
        while k < bounds.len() && bounds[k] <= epoch_start {
            k += 1;
        }
        let end_time = bounds.get(k).copied().unwrap_or(f64::INFINITY);
        let end = begin + fixes[begin..].iter().take_while(|f| f.time < end_time).count();
        let site = site_at(epoch_start);
        out.push(Epoch { start: epoch_start, tracks: epoch_tracks(&fixes[begin..end], end_time, &site), site });
        if end_time == f64::INFINITY {
            break;
        }
        begin = end;
        epoch_start = end_time;
    }
    out
}

/// One epoch's tracks, noting when the live loop had each point (its tick, or the fix that
/// closed its second), up to `end` (event time of the next epoch's start).
fn epoch_tracks(fixes: &[FixRow], end: f64, site: &Site) -> HashMap<u32, Track> {
    let mut resampler = predict::resampler(site);
    let mut out: HashMap<u32, Track> = HashMap::new();
    let mut keep = |p: trajair_core::resample::TrackPoint, at: f64| {
        out.entry(p.address).or_default().insert(p.second, Known { point: [p.point.x_km, p.point.y_km, p.point.z_km], at });
    };
    let Some(first) = fixes.first() else { return out };
    let mut next = first.time.floor() as i64;
    for fix in fixes {
        while tick_time(next) <= fix.time {
            resampler.advance(tick_time(next), |p| keep(p, tick_time(next)));
            next += 1;
        }
        if let Some(sample) = predict::sample_of(fix) {
            let _ = resampler.push(&sample, |p| keep(p, fix.time));
        }
    }
    // The live loop goes on ticking after the last fix: until the next epoch starts (the
    // ticks up to its first stamp still run in this one), or for ever.
    let last = if end.is_finite() { (end - predict::TICK_AFTER_SECOND_S).floor() as i64 } else { next + 1 };
    while next <= last {
        resampler.advance(tick_time(next), |p| keep(p, tick_time(next)));
        next += 1;
    }
    out
}

fn observed(track: &Track, t0: i64) -> Option<[[f64; 3]; OBS_LEN]> {
    let mut obs = [[0.0; 3]; OBS_LEN];
    for (t, o) in obs.iter_mut().enumerate() {
        *o = track.get(&(t0 - (OBS_LEN as i64 - 1) + t as i64))?.point;
    }
    Some(obs)
}

/// The 12 points after `t0` if every second of the 120 s was known at the tick that closes
/// `t0 + 120` (when the live loop scores).
fn truth(track: &Track, t0: i64) -> Option<[[f64; 3]; PRED_POINTS]> {
    let scored_at = tick_time(t0 + HORIZON_S + 1);
    if track.range(t0 + 1..=t0 + HORIZON_S).filter(|(_, k)| k.at <= scored_at).count() != HORIZON_S as usize {
        return None;
    }
    let mut out = [[0.0; 3]; PRED_POINTS];
    for (k, p) in out.iter_mut().enumerate() {
        *p = track[&(t0 + PRED_STEP_S * (k as i64 + 1))].point;
    }
    Some(out)
}

/// `[sample][agent]` predictions of one scene through eval's loop ([`super::sample_scene`]).
/// The site's model view is applied as the live loop applies it (`predict::predict_in_site`).
#[allow(clippy::too_many_arguments)]
fn predict_scene(model: &Model<'_>, scratch: &mut Scratch<MAX_AGENTS>, obs: &[[[f64; 3]; OBS_LEN]], wind: [f64; 2], samples: usize, seed: u64, view: &ModelView) -> anyhow::Result<Vec<Vec<[[f64; 3]; PRED_POINTS]>>> {
    let inputs: Vec<AgentInput> = obs
        .iter()
        .map(|o| {
            let mut i = AgentInput::default();
            for (slot, p) in i.obs[..OBS_LEN].iter_mut().zip(o) {
                *slot = view.to_model(*p);
            }
            for w in i.wind[..OBS_LEN].iter_mut() {
                *w = view.wind_to_model(wind);
            }
            i
        })
        .collect();
    let predictions = super::sample_scene(model, scratch, &inputs, samples, seed)?;
    Ok(predictions
        .iter()
        .map(|pred| {
            pred[..obs.len()]
                .iter()
                .map(|p| {
                    let mut t = [[0.0; 3]; PRED_POINTS];
                    for (slot, q) in t.iter_mut().zip(&p.points[..PRED_POINTS]) {
                        *slot = view.from_model(*q);
                    }
                    t
                })
                .collect()
        })
        .collect())
}

fn max_diff(live: &[u8], offline: &[u8]) -> f64 {
    let f = |b: &[u8]| b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>();
    let (a, b) = (f(live), f(offline));
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter().zip(&b).map(|(x, y)| f64::from((x - y).abs())).fold(0.0, f64::max)
}

fn buckets(m: &BTreeMap<i64, (u64, f64, f64)>) -> Vec<Bucket> {
    m.iter().map(|(&start, &(n, a, f))| Bucket { start, windows: n, ade_km: a / n as f64, fde_km: f / n as f64 }).collect()
}

/// The one model that predicted in `db` (an error naming them when there are several).
fn only_model_id(reader: &Reader, db: &Path) -> anyhow::Result<String> {
    let ids = reader.prediction_models()?;
    match ids.as_slice() {
        [one] => Ok(one.clone()),
        [] => bail!("{}: no predictions stored", db.display()),
        many => bail!("{}: predictions by several models ({}); name one with --model-id", db.display(), many.join(", ")),
    }
}

/// Recomputes with `model` the predictions stored in `db` by `model_id` (default: the only
/// model there).
pub fn evaluate(model: &Model<'_>, model_id: Option<&str>, db: &Path) -> anyhow::Result<DbReport> {
    // Schema version 2 added the predictions.
    let reader = Reader::open(db, 2, "predictions")?;
    let model_id = match model_id {
        Some(m) => m.to_string(),
        None => only_model_id(&reader, db)?,
    };
    let model_id = model_id.as_str();
    let fixes = reader.fixes()?;
    let (stored, live_scores) = reader.predictions_and_scores(model_id)?;
    let (scenes, prediction_rows) = scenes_of(stored);
    if scenes.is_empty() {
        bail!("{}: no predictions by model {model_id:?} (see `SELECT DISTINCT model_id FROM predictions`)", db.display());
    }
    let sites: Vec<(f64, Site)> = reader
        .sites()?
        .into_iter()
        .map(|(since, d)| Site::build(&d).map(|s| (since, s)))
        .collect::<Result<_, _>>()
        .map_err(|e| anyhow::anyhow!("{}: a stored site does not build: {e}", db.display()))?;
    let epochs = epochs(&fixes, &reader.stream_starts()?, &sites);
    tracing::info!(fixes = fixes.len(), epochs = epochs.len(), scenes = scenes.len(), "recomputing the live scenes");
    let mut scratch: Box<Scratch<MAX_AGENTS>> = Box::new(Scratch::new());
    let mut agreement = Agreement::default();
    let (mut incomplete, mut unscorable) = (0, 0);
    let (mut sum_ade, mut sum_fde, mut scored) = (0.0, 0.0, 0usize);
    let mut hourly: BTreeMap<i64, (u64, f64, f64)> = BTreeMap::new();
    let mut daily: BTreeMap<i64, (u64, f64, f64)> = BTreeMap::new();
    let mut offline_scored = std::collections::HashSet::new();
    let stored_alerts = reader.alerts()?;
    let alert_levels = reader.alert_levels()?;
    let mut scene_pairs: ScenePairs = BTreeMap::new();
    // per (epoch, t0): each scene's aircraft with their last two points, for the pairs
    // split across scenes (assessed at constant velocity, as the live loop does)
    let mut tick_scenes: BTreeMap<(usize, i64), Vec<crate::alerts::live::SceneEnds>> = BTreeMap::new();
    for (i, scene) in scenes.iter().enumerate() {
        if i % 1000 == 999 {
            tracing::info!("{}/{} scenes", i + 1, scenes.len());
        }
        let empty = Track::new();
        // Predicted at the tick of second t0 + 1, in the epoch that had started before it.
        let predicted_at = tick_time(scene.t0 + 1);
        let epoch_index = epochs.iter().rposition(|e| e.start < predicted_at).unwrap_or(0);
        let epoch = epochs.get(epoch_index);
        let agent_tracks: Vec<&Track> =
            scene.rows.iter().map(|r| epoch.and_then(|e| e.tracks.get(&r.address)).unwrap_or(&empty)).collect();
        let Some(obs) = agent_tracks.iter().map(|t| observed(t, scene.t0)).collect::<Option<Vec<_>>>() else {
            incomplete += 1;
            agreement.predictions_differ += scene.rows.len();
            agreement.max_point_diff_km = f64::INFINITY;
            continue;
        };
        if obs.len() > MAX_AGENTS {
            bail!("scene at {} has {} agents, more than the core's {MAX_AGENTS}", scene.t0, obs.len());
        }
        let view = epoch.map_or(ModelView::IDENTITY, |e| e.site.model_view);
        let predictions = predict_scene(model, &mut scratch, &obs, scene.wind, scene.samples, scene.seed, &view)?;
        if stored_alerts.is_some() {
            let volumes = levels_at(&alert_levels, epoch.map_or(f64::NEG_INFINITY, |e| e.start)).volumes();
            let last: Vec<(u32, [f64; 3])> = scene.rows.iter().zip(&obs).map(|(r, o)| (r.address, o[OBS_LEN - 1])).collect();
            let (pairs, _) = crate::alerts::live::assess_scene(&volumes, &last, &predictions);
            scene_pairs.entry(epoch_index).or_default().entry(scene.t0).or_default().extend(pairs);
            let ends = scene.rows.iter().zip(&obs).map(|(r, o)| (r.address, o[OBS_LEN - 2], o[OBS_LEN - 1])).collect();
            tick_scenes.entry((epoch_index, scene.t0)).or_default().push(ends);
        }
        for (a, row) in scene.rows.iter().enumerate() {
            let per_sample: Vec<[[f64; 3]; PRED_POINTS]> = predictions.iter().map(|s| s[a]).collect();
            let offline = encode_points(&per_sample);
            let equal = match &row.points {
                StoredPoints::Row(live) | StoredPoints::Compacted(Points::Raw(live)) => {
                    let equal = offline == *live;
                    if !equal {
                        agreement.max_point_diff_km = agreement.max_point_diff_km.max(max_diff(live, &offline));
                    }
                    equal
                }
                StoredPoints::Compacted(Points::Metres(live)) => {
                    agreement.compacted_compared += 1;
                    let offline = to_metres(&offline);
                    let equal = offline.as_ref() == Some(live);
                    if !equal {
                        let diff = offline.map_or(f64::INFINITY, |o| {
                            o.iter().flatten().flatten().zip(live.iter().flatten().flatten()).map(|(a, b)| (i64::from(*a) - i64::from(*b)).abs() as f64 / 1000.0).fold(0.0, f64::max)
                        });
                        agreement.max_point_diff_km = agreement.max_point_diff_km.max(diff);
                    }
                    equal
                }
                StoredPoints::Compacted(Points::Dropped) => {
                    agreement.compacted_without_points += 1;
                    continue;
                }
            };
            if equal {
                agreement.predictions_equal += 1;
            } else {
                agreement.predictions_differ += 1;
            }
        }
        let truth: Vec<Option<[[f64; 3]; PRED_POINTS]>> = agent_tracks.iter().map(|t| truth(t, scene.t0)).collect();
        let key = (scene.t0, scene.seed);
        match (best_of_n(&predictions, &truth), live_scores.get(&key)) {
            (Some((ade, fde, _)), live) => {
                offline_scored.insert(key);
                match live {
                    Some(&(la, lf)) if la == ade && lf == fde => agreement.scores_equal += 1,
                    Some(_) => agreement.scores_differ += 1,
                    None => agreement.scores_only_offline += 1,
                }
                sum_ade += ade;
                sum_fde += fde;
                scored += 1;
                for (map, period) in [(&mut hourly, 3600), (&mut daily, 86_400)] {
                    let e = map.entry(scene.t0.div_euclid(period) * period).or_default();
                    e.0 += 1;
                    e.1 += ade;
                    e.2 += fde;
                }
            }
            (None, _) => unscorable += 1,
        }
    }
    agreement.scores_only_live = live_scores.keys().filter(|k| !offline_scored.contains(k)).count();
    for ((e, t0), scenes) in &tick_scenes {
        if scenes.len() > 1 {
            let volumes = levels_at(&alert_levels, epochs.get(*e).map_or(f64::NEG_INFINITY, |x| x.start)).volumes();
            let (across, _) = crate::alerts::live::assess_across_scenes(&volumes, scenes);
            scene_pairs.entry(*e).or_default().entry(*t0).or_default().extend(across);
        }
    }
    let alerts = match &stored_alerts {
        Some(stored) => Some(recompute_alerts(&epochs, &scene_pairs, &alert_levels, model_id, stored)?),
        None => None,
    };
    let n = scored.max(1) as f64;
    Ok(DbReport {
        scenes: scenes.len(),
        prediction_rows,
        scenes_incomplete_offline: incomplete,
        fixes: fixes.len(),
        scored_windows: scored,
        unscorable_windows: unscorable,
        ade_km: sum_ade / n,
        fde_km: sum_fde / n,
        hourly: buckets(&hourly),
        daily: buckets(&daily),
        live: agreement,
        alerts,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(address: u32, time: f64, x_m: f64) -> FixRow {
        // KBTP's receiver, moving east along the runway a few metres a second.
        FixRow {
            time,
            address,
            non_icao: false,
            lat: 40.777888,
            lon: -79.949864 + x_m / 84_300.0,
            alt_baro_ft: Some(2000),
            alt_geom_ft: None,
            gs_kt: None,
            track_deg: None,
            vert_rate_fpm: None,
            on_ground: false,
            source_kind: None,
        }
    }

    /// The live loop closes the last fix's second at the next tick whatever the fix's phase
    /// in its second; so must the offline schedule. (Today's failure under load: the offline
    /// schedule stopped one tick short, so a last fix in the first 50 ms of its second left
    /// that second out, and the live loop's last scene could not be rebuilt.)
    #[test]
    fn the_last_fix_second_is_closed_whatever_its_phase() {
        for phase in [0.0, 0.001, 0.01, 0.049, 0.05, 0.5, 0.999] {
            let fixes: Vec<FixRow> = (0..20).map(|k| fix(0xABCDEF, 1_797_493_300.0 + k as f64 + phase, 60.0 * k as f64)).collect();
            let e = epochs(&fixes, &[], &[]);
            assert_eq!(e.len(), 1);
            let track = &e[0].tracks[&0xABCDEF];
            assert_eq!(track.keys().copied().collect::<Vec<_>>(), (1_797_493_300..1_797_493_320).collect::<Vec<_>>(), "phase {phase}");
        }
    }

    /// A `stream_start` begins a fresh epoch: the tracks of one never hold the other's
    /// points, and a gap across it is not filled (the live loop starts from empty state).
    #[test]
    fn stream_starts_split_the_fixes_into_epochs() {
        let t0 = 1_797_493_300.0;
        let mut fixes: Vec<FixRow> = (0..10).map(|k| fix(1, t0 + k as f64 + 0.3, 60.0 * k as f64)).collect();
        fixes.extend((20..30).map(|k| fix(1, t0 + k as f64 + 0.3, 60.0 * k as f64)));
        let e = epochs(&fixes, &[t0 + 0.3, t0 + 20.3], &[]);
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].tracks[&1].len(), 10);
        assert_eq!(e[1].tracks[&1].len(), 10, "no gap fill across the restart");
        assert_eq!(e[1].tracks[&1].keys().next(), Some(&(t0 as i64 + 20)));
        // Without the events (an old database): one epoch, the 10 s gap filled.
        let one = epochs(&fixes, &[], &[]);
        assert_eq!(one.len(), 1);
        assert_eq!(one[0].tracks[&1].len(), 30);
    }
}
