//! Live alerts: the levels' hysteresis per pair of aircraft across the predict loop's ticks,
//! one alert per pair from the tick its first level rises to the tick its last level falls,
//! and each alert scored against the real separations once the 120 s after its opening
//! have passed.
//!
//! Pure and deterministic: the predict loop hands it, per tick, the pairs' assessments and
//! (for scoring) a way to read the observed 1 Hz positions; it returns the rows to store
//! and the events to count. The same inputs give the same alerts, whatever the load.
//!
//! Definitions (the README's "Conflict advisories" section says the same):
//! - **level** of an alert at a tick: the highest level whose [`AlertState`] is up;
//!   its probability (the level's condition), time to loss and closest approach (both
//!   from the assessment for the level's volume) are what is served.
//! - **opened** at the first tick any level rises; **updated** at every tick it is up;
//!   **closed** at the tick the last level falls, or once the pair has gone unassessed
//!   (an aircraft without a fresh 11 s window) for longer than the hysteresis hold.
//! - **scored** at the first tick at or after `opened + 120 s`: `lost` if some second of
//!   `opened ..= opened + 120` has both aircraft observed inside the first level's volume
//!   (well-clear by default), `loss_time` the first such second, `seen_s` the seconds in
//!   which both were observed (an alert whose pair left the receiver's range is scored on
//!   what was seen: a loss nobody saw is not counted).
use std::collections::{BTreeMap, VecDeque};

use super::assessment::PairAssessment;
use super::geometry::{interpolate, separation, Track1s, HORIZON_S, PREDICTED_POINTS};
use super::levels::{AlertState, LevelSet};
use super::{AlertError, Volume};

/// A pair of aircraft in address order (lower first): the key of its alert state.
pub type PairKey = (u32, u32);

/// The pair key of two addresses in either order.
pub fn pair_key(a: u32, b: u32) -> PairKey {
    (a.min(b), a.max(b))
}

/// One pair at one tick: its assessment for each volume of the level set (in the order of
/// [`LevelSet::volumes`]).
#[derive(Clone, Debug)]
pub struct PairTick {
    pub pair: PairKey,
    pub by_volume: Vec<PairAssessment>,
}

/// Every pair of one scene, assessed for each of `volumes` from the scene's joint samples:
/// `agents[a]` is aircraft a's address and last observed point (t = 0), `predictions[k][a]`
/// its 12 predicted points (10 s apart) in sample k. The live loop and `eval --db` both call
/// this, so an offline recomputation assesses exactly what the live loop did. Returns the
/// pairs and the number that could not be assessed (mismatched samples).
pub fn assess_scene(volumes: &[Volume], agents: &[(u32, [f64; 3])], predictions: &[Vec<[[f64; 3]; PREDICTED_POINTS]>]) -> (Vec<PairTick>, usize) {
    let (mut pairs, mut discarded) = (Vec::new(), 0);
    // tracks[agent][sample]: the last observed point joined to the 12 predicted, at 1 s
    let tracks: Vec<Vec<Track1s>> = agents
        .iter()
        .enumerate()
        .map(|(a, (_, last))| predictions.iter().filter_map(|sample| sample.get(a)).map(|p| interpolate(*last, p)).collect())
        .collect();
    for i in 0..agents.len() {
        for j in i + 1..agents.len() {
            let by_volume: Result<Vec<PairAssessment>, AlertError> = volumes.iter().map(|v| PairAssessment::from_samples(&tracks[i], &tracks[j], *v)).collect();
            match by_volume {
                Ok(by_volume) => pairs.push(PairTick { pair: pair_key(agents[i].0, agents[j].0), by_volume }),
                Err(_) => discarded += 1,
            }
        }
    }
    (pairs, discarded)
}

/// One scene's aircraft with their last two observed points: (address, 1 s before, last).
pub type SceneEnds = Vec<(u32, [f64; 3], [f64; 3])>;

/// The pairs whose aircraft were predicted in different scenes of one tick (more aircraft
/// than a scene holds): no joint samples exist for them, so each is assessed with the
/// constant-velocity projection (`cv_cpa`: one future, probability 0 or 1) from the last
/// two observed points. `scenes[c]` lists scene c's aircraft as (address, the point 1 s
/// before the last, the last). Returns the pairs and the number not assessed.
pub fn assess_across_scenes(volumes: &[Volume], scenes: &[SceneEnds]) -> (Vec<PairTick>, usize) {
    let (mut pairs, mut discarded) = (Vec::new(), 0);
    for (c, scene) in scenes.iter().enumerate() {
        for other in &scenes[c + 1..] {
            for &(a, a_prev, a_now) in scene {
                for &(b, b_prev, b_now) in other {
                    let by_volume: Result<Vec<PairAssessment>, AlertError> = volumes.iter().map(|v| PairAssessment::constant_velocity(a_prev, a_now, b_prev, b_now, *v)).collect();
                    match by_volume {
                        Ok(by_volume) => pairs.push(PairTick { pair: pair_key(a, b), by_volume }),
                        Err(_) => discarded += 1,
                    }
                }
            }
        }
    }
    (pairs, discarded)
}

/// One alert as stored and served: the `alerts` table's row (upserted on
/// `(address_a, address_b, opened_time)`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AlertRow {
    pub address_a: u32,
    pub address_b: u32,
    /// The tick (last observed second of the scene, UTC Unix s) the alert rose at.
    pub opened_time: f64,
    /// The last tick it was up at.
    pub updated_time: f64,
    pub closed_time: Option<f64>,
    /// The level now (the last level it had, once closed).
    pub level: String,
    pub highest_level: String,
    /// The current level's probability (its condition: loss of its volume within its time).
    pub probability: f64,
    /// The highest probability it had at any tick while up (each tick at its level then).
    pub max_probability: f64,
    /// `probability` through the current level's calibration, when it has one for the
    /// model that made the predictions (an observed frequency; `probability` is the share
    /// of futures).
    pub calibrated_probability: Option<f64>,
    /// Median predicted seconds to loss of the current level's volume, if any sample loses it.
    pub time_to_loss_s: Option<u32>,
    /// Predicted closest approach (the closest sample) at the last tick: seconds from the
    /// tick, horizontal and vertical separation in metres.
    pub closest_t_s: u32,
    pub closest_horizontal_m: f64,
    pub closest_vertical_m: f64,
    pub model_id: String,
    /// Whether it has been scored (120 s after opening).
    pub scored: bool,
    pub lost: Option<bool>,
    pub loss_time: Option<f64>,
    /// Seconds of `opened ..= opened + 120` in which both aircraft were observed.
    pub seen_s: Option<u32>,
}

/// Scored alerts of one level opened in one UTC hour or day.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ScoreBucket {
    /// Start of the hour or day, UTC Unix s.
    pub start: i64,
    /// The alerts' highest level.
    pub level: String,
    pub scored: u64,
    /// Followed by a loss of the first level's volume within 120 s (hits); the rest are
    /// false alerts.
    pub lost: u64,
}

/// The scored alerts per UTC hour (last 48) and day (last 14), by opening time and
/// highest level.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ScoreReport {
    pub hourly: Vec<ScoreBucket>,
    pub daily: Vec<ScoreBucket>,
}

/// Running counts behind [`ScoreReport`].
#[derive(Clone, Debug, Default)]
pub struct ScoreSummary {
    hourly: BTreeMap<(i64, String), (u64, u64)>,
    daily: BTreeMap<(i64, String), (u64, u64)>,
}

impl ScoreSummary {
    pub fn add(&mut self, opened_s: i64, level: &str, lost: bool) {
        for (map, period, keep) in [(&mut self.hourly, 3600, 48), (&mut self.daily, 86_400, 14)] {
            let e = map.entry((opened_s.div_euclid(period) * period, level.to_string())).or_default();
            e.0 += 1;
            e.1 += u64::from(lost);
            while map.keys().map(|k| k.0).collect::<std::collections::BTreeSet<_>>().len() > keep {
                let Some(first) = map.keys().next().map(|k| k.0) else { break };
                map.retain(|k, _| k.0 != first);
            }
        }
    }

    pub fn report(&self) -> ScoreReport {
        let buckets = |m: &BTreeMap<(i64, String), (u64, u64)>| m.iter().map(|((start, level), (scored, lost))| ScoreBucket { start: *start, level: level.clone(), scored: *scored, lost: *lost }).collect();
        ScoreReport { hourly: buckets(&self.hourly), daily: buckets(&self.daily) }
    }
}

/// What one tick did, for the counters.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TickEvents {
    /// The rows that changed (opened, updated, closed or scored) at this tick.
    pub rows: Vec<AlertRow>,
    /// Level names raised at this tick (one entry per pair and level raised).
    pub raised: Vec<String>,
    /// Alerts scored at this tick: (highest level, lost, opening second).
    pub scored: Vec<(String, bool, i64)>,
    /// Assessments that could not be used (a level whose volume was not assessed): counted,
    /// never a panic.
    pub discarded: usize,
}

#[derive(Clone, Debug)]
struct PairState {
    levels: Vec<AlertState>,
    last_assessed_s: i64,
}

/// The live alerts of one predict loop.
#[derive(Clone, Debug)]
pub struct LiveAlerts {
    levels: LevelSet,
    volumes: Vec<Volume>,
    pairs: BTreeMap<PairKey, PairState>,
    /// Alerts open now, by pair.
    open: BTreeMap<PairKey, AlertRow>,
    /// Alerts closed before they were scored, by pair and opening second.
    closed_unscored: BTreeMap<(PairKey, i64), AlertRow>,
    /// Alerts not scored yet (open or closed), in opening order.
    unscored: VecDeque<(PairKey, i64)>,
}

impl LiveAlerts {
    pub fn new(levels: LevelSet) -> Result<Self, AlertError> {
        levels.validate()?;
        let volumes = levels.volumes();
        Ok(LiveAlerts { levels, volumes, pairs: BTreeMap::new(), open: BTreeMap::new(), closed_unscored: BTreeMap::new(), unscored: VecDeque::new() })
    }

    pub fn levels(&self) -> &LevelSet {
        &self.levels
    }

    /// The volumes a [`PairTick`] carries an assessment for, in order.
    pub fn volumes(&self) -> &[Volume] {
        &self.volumes
    }

    /// The alerts open now, in pair order.
    pub fn active(&self) -> impl Iterator<Item = &AlertRow> {
        self.open.values()
    }

    /// Forgets everything (a new input epoch): open alerts are closed at `closed_s` and
    /// returned; unscored alerts stay unscored (their 120 s are not in this epoch).
    pub fn reset(&mut self, closed_s: i64) -> Vec<AlertRow> {
        let mut rows = Vec::new();
        for (_, mut row) in std::mem::take(&mut self.open) {
            row.closed_time = Some(closed_s as f64);
            rows.push(row);
        }
        self.pairs.clear();
        self.unscored.clear();
        self.closed_unscored.clear();
        rows
    }

    fn close(&mut self, key: PairKey, t_s: i64, ev: &mut TickEvents) {
        if let Some(mut row) = self.open.remove(&key) {
            row.closed_time = Some(t_s as f64);
            if !row.scored {
                self.closed_unscored.insert((key, row.opened_time as i64), row.clone());
            }
            ev.rows.push(row);
        }
    }

    /// The tick at `t_s` (the scene's last observed second) with the pairs assessed at it.
    /// `position(address, second)` reads an observed 1 Hz position (runway frame, km), for
    /// scoring the alerts whose 120 s have passed.
    pub fn tick(&mut self, t_s: i64, pairs: &[PairTick], model_id: &str, position: impl Fn(u32, i64) -> Option<[f64; 3]>) -> TickEvents {
        let mut ev = TickEvents::default();
        let h = self.levels.hysteresis;
        let mut assessed = std::collections::BTreeSet::new();
        for p in pairs {
            if p.by_volume.len() != self.volumes.len() || !assessed.insert(p.pair) {
                ev.discarded += 1;
                continue;
            }
            let n_levels = self.levels.levels.len();
            let state = self.pairs.entry(p.pair).or_insert_with(|| PairState { levels: vec![AlertState::default(); n_levels], last_assessed_s: t_s });
            state.last_assessed_s = t_s;
            // (level index, its probability, its assessment) of the highest level up
            let mut top: Option<(usize, f64, &PairAssessment)> = None;
            for (i, level) in self.levels.levels.iter().enumerate() {
                let Some(a) = self.volumes.iter().position(|v| *v == level.volume).map(|v| &p.by_volume[v]) else {
                    ev.discarded += 1;
                    continue;
                };
                let Ok(prob) = level.probability(a) else {
                    ev.discarded += 1;
                    continue;
                };
                let step = state.levels[i].update(t_s, prob, level.min_probability, &h);
                if step.raised {
                    ev.raised.push(level.name.clone());
                }
                if step.active {
                    top = Some((i, prob, a));
                }
            }
            let Some((i, prob, a)) = top else {
                self.close(p.pair, t_s, &mut ev);
                continue;
            };
            let name = &self.levels.levels[i].name;
            let row = self.open.entry(p.pair).or_insert_with(|| {
                self.unscored.push_back((p.pair, t_s));
                AlertRow {
                    address_a: p.pair.0,
                    address_b: p.pair.1,
                    opened_time: t_s as f64,
                    updated_time: t_s as f64,
                    closed_time: None,
                    level: name.clone(),
                    highest_level: name.clone(),
                    probability: prob,
                    max_probability: prob,
                    calibrated_probability: None,
                    time_to_loss_s: None,
                    closest_t_s: 0,
                    closest_horizontal_m: 0.0,
                    closest_vertical_m: 0.0,
                    model_id: model_id.to_string(),
                    scored: false,
                    lost: None,
                    loss_time: None,
                    seen_s: None,
                }
            });
            row.updated_time = t_s as f64;
            row.level = name.clone();
            let highest = self.levels.levels.iter().position(|l| l.name == row.highest_level).unwrap_or(0);
            if i > highest {
                row.highest_level = name.clone();
            }
            row.probability = prob;
            row.max_probability = row.max_probability.max(prob);
            row.calibrated_probability = self.levels.levels[i].calibration.as_ref().and_then(|c| c.apply(model_id, prob));
            row.time_to_loss_s = a.median_time_to_loss_s();
            row.closest_t_s = a.closest.t_s;
            row.closest_horizontal_m = a.closest.horizontal_m;
            row.closest_vertical_m = a.closest.vertical_m;
            row.model_id = model_id.to_string();
            ev.rows.push(row.clone());
        }
        // Pairs no longer assessed (an aircraft without a fresh window, or gone): their
        // alerts close once the hold has passed without an assessment.
        let hold = h.hold_s;
        let stale: Vec<PairKey> = self.open.keys().filter(|k| !assessed.contains(k) && self.pairs.get(k).is_none_or(|s| t_s - s.last_assessed_s > hold)).copied().collect();
        for k in stale {
            self.close(k, t_s, &mut ev);
            self.pairs.remove(&k);
        }
        let forget = h.forget_after_s;
        self.pairs.retain(|_, s| t_s - s.last_assessed_s <= forget);
        self.score(t_s, &position, &mut ev);
        ev
    }

    /// Scores every alert opened at least 120 s before `t_s`.
    fn score(&mut self, t_s: i64, position: &impl Fn(u32, i64) -> Option<[f64; 3]>, ev: &mut TickEvents) {
        let horizon = HORIZON_S as i64;
        let volume = self.levels.levels[0].volume;
        while self.unscored.front().is_some_and(|(_, opened)| opened + horizon <= t_s) {
            let Some((key, opened)) = self.unscored.pop_front() else { break };
            let (mut seen, mut loss) = (0u32, None);
            for s in opened..=opened + horizon {
                if let (Some(pa), Some(pb)) = (position(key.0, s), position(key.1, s)) {
                    seen += 1;
                    let (hm, vm) = separation(pa, pb);
                    if loss.is_none() && volume.contains(hm, vm) {
                        loss = Some(s);
                    }
                }
            }
            let open = self.open.get_mut(&key).filter(|r| r.opened_time as i64 == opened);
            let row = match open {
                Some(r) => r,
                None => match self.closed_unscored.get_mut(&(key, opened)) {
                    Some(r) => r,
                    None => continue,
                },
            };
            row.scored = true;
            row.lost = Some(loss.is_some());
            row.loss_time = loss.map(|s| s as f64);
            row.seen_s = Some(seen);
            let row = row.clone();
            self.closed_unscored.remove(&(key, opened));
            ev.scored.push((row.highest_level.clone(), loss.is_some(), opened));
            let same = |r: &AlertRow| (r.address_a, r.address_b, r.opened_time as i64) == (key.0, key.1, opened);
            match ev.rows.iter_mut().find(|r| same(r)) {
                Some(r) => *r = row,
                None => ev.rows.push(row),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both volumes of the default levels assessed from the separation now (probability 1
    /// inside, 0 outside), so a test sets each tick's probabilities by where it puts B.
    fn tick_of(alerts: &LiveAlerts, a: [f64; 3], b: [f64; 3]) -> PairTick {
        PairTick { pair: pair_key(2, 1), by_volume: alerts.volumes().iter().map(|v| PairAssessment::present(a, b, *v).unwrap()).collect() }
    }

    const A: [f64; 3] = [0.0, 0.0, 0.6];
    const FAR: [f64; 3] = [3.0, 0.0, 0.6];
    /// Inside well-clear (300 m), outside NMAC.
    const NEAR: [f64; 3] = [0.3, 0.0, 0.6];
    /// Inside NMAC too (100 m).
    const CLOSE: [f64; 3] = [0.1, 0.0, 0.6];

    #[test]
    fn an_alert_opens_rises_closes_after_the_hold_and_is_scored_lost_after_120_s() {
        let mut alerts = LiveAlerts::new(LevelSet::default()).unwrap();
        // B is observed 300 m from A at seconds 150..=160 (a loss of well-clear), far otherwise
        let truth = |addr: u32, s: i64| -> Option<[f64; 3]> { Some(if addr == 1 { A } else if (150..=160).contains(&s) { NEAR } else { FAR }) };
        let mut opened = Vec::new();
        for t in 100..=300 {
            let b = match t {
                100..=104 => FAR,
                105..=109 => NEAR,
                110..=111 => CLOSE,
                _ => FAR,
            };
            let ev = alerts.tick(t, &[tick_of(&alerts, A, b)], "m", truth);
            assert_eq!(ev.discarded, 0);
            opened.extend(ev.raised.iter().map(|l| (t, l.clone())));
            match t {
                100..=104 => assert!(ev.rows.is_empty() && alerts.active().count() == 0),
                105 => {
                    assert_eq!(ev.rows.len(), 1);
                    let r = &ev.rows[0];
                    assert_eq!((r.address_a, r.address_b, r.opened_time, r.level.as_str()), (1, 2, 105.0, "caution"));
                    assert_eq!((r.probability, r.time_to_loss_s, r.closed_time), (1.0, Some(0), None));
                    assert!((r.closest_horizontal_m - 300.0).abs() < 1e-9);
                }
                110 => assert_eq!((ev.rows[0].level.as_str(), ev.rows[0].highest_level.as_str()), ("warning", "warning")),
                // B far from t = 112: the levels fall 10 s after their last busy tick (111)
                112..=120 => assert_eq!(alerts.active().count(), 1, "t = {t}: held"),
                121 => {
                    assert_eq!(alerts.active().count(), 0);
                    let r = &ev.rows[0];
                    assert_eq!((r.closed_time, r.highest_level.as_str(), r.scored), (Some(121.0), "warning", false));
                }
                225 => {
                    assert_eq!(ev.scored, vec![("warning".to_string(), true, 105)]);
                    let r = &ev.rows[0];
                    assert_eq!((r.scored, r.lost, r.loss_time, r.seen_s), (true, Some(true), Some(150.0), Some(121)));
                    assert_eq!(r.closed_time, Some(121.0), "the scored row keeps the close");
                }
                // updated at every tick while up, nothing once closed until the score
                _ if t < 121 => assert_eq!((ev.rows.len(), ev.rows[0].updated_time), (1, t as f64)),
                _ => assert!(ev.rows.is_empty() && ev.scored.is_empty(), "t = {t}: {:?}", ev.rows),
            }
        }
        assert_eq!(opened, vec![(105, "advisory".to_string()), (105, "caution".to_string()), (110, "warning".to_string())]);
    }

    /// The calibrated probability is the current level's calibration applied to its share,
    /// for the model it was measured for only.
    #[test]
    fn the_calibrated_probability_follows_the_level_and_the_model() {
        let model = crate::alerts::levels::DEFAULT_CALIBRATION_MODEL;
        let truth = |_: u32, _: i64| -> Option<[f64; 3]> { None };
        let mut alerts = LiveAlerts::new(LevelSet::default()).unwrap();
        let ev = alerts.tick(0, &[tick_of(&alerts, A, NEAR)], model, truth);
        let caution = LevelSet::default().levels[1].calibration.clone().unwrap();
        assert_eq!(ev.rows[0].level, "caution");
        assert_eq!(ev.rows[0].calibrated_probability, caution.apply(model, 1.0));
        assert!(ev.rows[0].calibrated_probability.unwrap() < 1.0, "a share of 1 is not a certainty");
        // Inside NMAC too: the warning level, which has no calibration.
        let ev = alerts.tick(1, &[tick_of(&alerts, A, CLOSE)], model, truth);
        assert_eq!((ev.rows[0].level.as_str(), ev.rows[0].calibrated_probability), ("warning", None));
        // Another model's predictions: the default calibration does not apply.
        let mut other = LiveAlerts::new(LevelSet::default()).unwrap();
        let ev = other.tick(0, &[tick_of(&other, A, NEAR)], "models/other.tjq8", truth);
        assert_eq!((ev.rows[0].level.as_str(), ev.rows[0].calibrated_probability), ("caution", None));
    }

    #[test]
    fn a_false_alert_is_scored_not_lost_and_an_unseen_pair_is_closed_after_the_hold() {
        let mut alerts = LiveAlerts::new(LevelSet::default()).unwrap();
        // the truth never comes close; B unobserved after second 140
        let truth = |addr: u32, s: i64| -> Option<[f64; 3]> { (addr == 1 || s <= 140).then_some(if addr == 1 { A } else { FAR }) };
        let ev = alerts.tick(0, &[tick_of(&alerts, A, NEAR)], "m", truth);
        assert_eq!(ev.raised.len(), 2);
        // the pair is not assessed again: closed once the hold (10 s) has passed
        for t in 1..=10 {
            assert!(alerts.tick(t, &[], "m", truth).rows.is_empty());
        }
        let ev = alerts.tick(11, &[], "m", truth);
        assert_eq!(ev.rows.len(), 1);
        assert_eq!(ev.rows[0].closed_time, Some(11.0));
        for t in 12..120 {
            assert!(alerts.tick(t, &[], "m", truth).rows.is_empty());
        }
        let ev = alerts.tick(120, &[], "m", truth);
        assert_eq!(ev.scored, vec![("caution".to_string(), false, 0)]);
        assert_eq!((ev.rows[0].lost, ev.rows[0].loss_time, ev.rows[0].seen_s), (Some(false), None, Some(121)));
    }

    /// Across scenes only constant velocity is known: a pair in two scenes closing head-on
    /// at 100 m/s from 2 km loses well-clear in 16 s (probability 1); one flying apart, never.
    #[test]
    fn pairs_across_scenes_are_assessed_at_constant_velocity_and_pairs_within_are_not() {
        let volumes = LevelSet::default().volumes();
        let scenes = vec![
            vec![(1, [-0.05, 0.0, 0.6], [0.0, 0.0, 0.6]), (2, [0.0, 5.0, 0.6], [0.0, 5.0, 0.6])],
            vec![(3, [2.05, 0.0, 0.6], [2.0, 0.0, 0.6])],
        ];
        let (pairs, discarded) = assess_across_scenes(&volumes, &scenes);
        assert_eq!(discarded, 0);
        let keys: Vec<PairKey> = pairs.iter().map(|p| p.pair).collect();
        assert_eq!(keys, vec![(1, 3), (2, 3)], "1-2 share a scene: the model's samples assess them");
        assert_eq!(pairs[0].by_volume[0].probability(), 1.0);
        assert_eq!(pairs[0].by_volume[0].median_time_to_loss_s(), Some(16));
        assert_eq!(pairs[1].by_volume[0].probability(), 0.0);
    }

    #[test]
    fn scores_are_summed_per_utc_hour_and_day_by_level() {
        let mut s = ScoreSummary::default();
        let day = 1_765_756_800; // 2025-12-15 00:00 UTC
        s.add(day + 10, "advisory", true);
        s.add(day + 3599, "advisory", false);
        s.add(day + 3600, "advisory", false);
        s.add(day + 3600, "warning", true);
        let r = s.report();
        assert_eq!(r.hourly[0], ScoreBucket { start: day, level: "advisory".into(), scored: 2, lost: 1 });
        assert_eq!(r.hourly.len(), 3);
        assert_eq!(r.daily, vec![ScoreBucket { start: day, level: "advisory".into(), scored: 3, lost: 1 }, ScoreBucket { start: day, level: "warning".into(), scored: 1, lost: 1 }]);
        for h in 0..60 {
            s.add(day + 7200 + h * 3600, "caution", false);
        }
        let hours: std::collections::BTreeSet<i64> = s.report().hourly.iter().map(|b| b.start).collect();
        assert_eq!(hours.len(), 48, "the last 48 hours kept");
        assert_eq!(hours.first(), Some(&(day + 7200 + 12 * 3600)));
    }

    #[test]
    fn malformed_pairs_are_counted_not_used_and_reset_closes_open_alerts() {
        let mut alerts = LiveAlerts::new(LevelSet::default()).unwrap();
        let none = |_: u32, _: i64| None;
        let mut short = tick_of(&alerts, A, NEAR);
        short.by_volume.pop();
        let good = tick_of(&alerts, A, NEAR);
        let ev = alerts.tick(0, &[short, good.clone(), good], "m", none);
        assert_eq!(ev.discarded, 2, "one with a volume missing, one pair twice");
        assert_eq!(ev.rows.len(), 1);
        let closed = alerts.reset(5);
        assert_eq!(closed.len(), 1);
        assert_eq!(closed[0].closed_time, Some(5.0));
        assert_eq!(alerts.active().count(), 0);
        assert!(alerts.tick(200, &[], "m", none).scored.is_empty(), "dropped unscored at a new epoch");
        assert!(LiveAlerts::new(LevelSet { levels: vec![], hysteresis: Default::default() }).is_err());
    }
}
