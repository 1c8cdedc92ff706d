//! The predict loop: from frames to a published [`Snapshot`] every second.
//!
//! ```text
//! ingest (the recorder's tracker: Mode S, UAT, GDL 90) --LiveBatch: fixes + aircraft-->
//! resample::Resampler (1 Hz, runway frame) --> AgentHistories<_, 11> (scenes) + 1 Hz tracks
//! kept 250 s (page, scoring)
//! tick (1 Hz): close the seconds before now; every aircraft with the 11 s window ending
//! at the last closed second joins the scene (split into scenes of <= 8, the core's
//! capacity); the predictor draws N samples (best-of-N); predictions go to the page and to
//! the store; scenes whose 120 s have passed are scored (live accuracy); every pair of
//! each scene is assessed from the scene's joint samples and the alerts (`alerts::live`)
//! advance one tick (opened, updated, closed, scored 120 s after opening).
//! ```
//!
//! The window end e is the last closed second (`floor(now) - 1`), so a frame is in a served
//! prediction 1-2 s after it arrived (measured: `trajaird_frame_to_prediction_seconds`).
//! Seeds: the scene ending at second e with chunk index c uses `seed + e + (c << 40)`, stored
//! with the prediction, so `(model, window, seed)` reproduces it offline.
//!
//! Layer: service, synchronous (windows in, predictions out): no tokio, no SQL. The task
//! that runs it on the ingest broadcast is in `daemon`.
pub mod accuracy;
pub mod model;
pub mod scenes;

use crate::live::{
    AircraftPrediction, AircraftState, AircraftTrack, AltBaro, PredictedPoint, Snapshot, TrackPoint, WindState,
    WindStatus,
};
use accuracy::Accuracy;
use model::{Predictor, SceneAgent, Track12, OBS_LEN, PRED_POINTS, PRED_STEP_S};
use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::Instant;
use trajair_core::frame::{LatLon, RunwayFrame, RunwayPoint, KM_PER_FT};
use crate::records::{FixRow, PredictionRow, ScoreRow};
use crate::stream::{AircraftUpdate, LiveBatch};
use crate::telemetry::{Counter, Gauge, Histogram, Registry};
use crate::site::Site;
use crate::alerts::live::{AlertRow, LiveAlerts, PairTick};
use crate::alerts::{AlertError, LevelSet};
use std::collections::BTreeMap;
use trajair_core::resample::{AgentHistories, GapFill, Resampler, Sample, TrackPoint as Point1Hz};
use trajair_core::tracks::NON_ICAO_FLAG;

/// Aircraft the live table, the resampler and the histories hold.
pub const MAX_LIVE_AIRCRAFT: usize = 256;
/// 1 Hz track kept per aircraft: 11 s observed + 120 s future + margin, for scoring.
pub const TRACK_KEEP_S: i64 = 250;
/// Track shown on the page (s).
pub const PAGE_TRACK_S: i64 = 120;
/// Seconds after t0 at which a scene is scored.
pub const HORIZON_S: i64 = PRED_STEP_S * PRED_POINTS as i64;
/// The tick of second T acts at event time T + this (then closes every second before T),
/// once the input stream's watermark has reached it.
pub const TICK_AFTER_SECOND_S: f64 = 0.0;
/// A watermark further ahead than this of the next due tick skips the ticks in between
/// (counted): a clock that jumped, not traffic to catch up on.
pub const MAX_CATCH_UP_TICKS: i64 = 300;
/// TrajAir's gap filling (pandas `interpolate(limit=60)`), live and in `trajaird eval --db`.
pub const GAP_FILL: GapFill = GapFill::PandasLimit(60);

/// The resampler the live loop runs (TrajAir's filters and gap fill in the site's runway
/// frame); `trajaird eval --db` builds the same one to re-derive the windows offline.
pub fn resampler(site: &Site) -> Box<Resampler<MAX_LIVE_AIRCRAFT>> {
    Box::new(Resampler::new(site.frame, site.filters, GAP_FILL))
}

/// One scene through the predictor as the site's [`crate::site::ModelView`] shows it: inputs
/// mapped to the world the model was trained in (KBTP's field elevation, left traffic),
/// outputs mapped back into the site's frame. `eval --db` calls the same function.
pub fn predict_in_site(predictor: &mut dyn Predictor, view: &crate::site::ModelView, agents: &[SceneAgent], samples: usize, seed: u64) -> Result<Vec<Vec<Track12>>, model::PredictError> {
    let shown: Vec<SceneAgent> = agents
        .iter()
        .map(|a| SceneAgent { address: a.address, obs: a.obs.map(|p| view.to_model(p)), wind: view.wind_to_model(a.wind) })
        .collect();
    let out = predictor.predict(&shown, samples, seed)?;
    Ok(out.into_iter().map(|sample| sample.into_iter().map(|t| t.map(|p| view.from_model(p))).collect()).collect())
}

/// A recorded fix as the resampler takes it (None without any altitude).
pub fn sample_of(fix: &FixRow) -> Option<Sample> {
    let altitude_ft = fix.alt_baro_ft.or(fix.alt_geom_ft)?;
    Some(Sample {
        address: fix.tracker_address(),
        time_s: fix.time,
        position: LatLon::new(fix.lat, fix.lon),
        altitude_ft: f64::from(altitude_ft),
        airborne: !fix.on_ground,
    })
}

/// The latent seed of the scene ending at second `end`, chunk `chunk` of that second.
pub fn scene_seed(base: u64, end: i64, chunk: usize) -> u64 {
    base.wrapping_add(end as u64).wrapping_add((chunk as u64) << 40)
}

#[derive(Debug, Clone)]
pub struct PredictConfig {
    /// Best-of-N samples per scene (the paper: 5).
    pub samples: usize,
    pub seed: u64,
    /// A METAR older than this is stale (still used, flagged).
    pub wind_stale_after_s: f64,
    /// Aircraft silent for longer are shown as stale.
    pub aircraft_stale_after_s: f64,
    /// A prediction older than this is no longer shown.
    pub prediction_shown_s: f64,
    /// Whether the host predicts (an `mcu` input's firmware may predict instead):
    /// `Always` for every other input.
    pub host_predict: crate::config::HostPredict,
}

impl Default for PredictConfig {
    fn default() -> Self {
        PredictConfig {
            samples: 5,
            seed: 0,
            wind_stale_after_s: 2.0 * 3600.0,
            aircraft_stale_after_s: 15.0,
            prediction_shown_s: 5.0,
            host_predict: crate::config::HostPredict::Always,
        }
    }
}

/// The newest METAR as the recorder parsed it.
#[derive(Debug, Clone, PartialEq)]
pub struct WindReport {
    pub observed_unix: Option<f64>,
    pub from_deg: Option<f64>,
    pub speed_kt: Option<f64>,
    pub variable: bool,
    pub raw: String,
}

/// The predict loop's counters, registered in the daemon's registry.
#[derive(Debug, Clone)]
pub struct PredictCounters {
    pub predictions: Counter,
    pub prediction_failures: Counter,
    pub predictions_scored: Counter,
    /// Predictions made at the last tick.
    pub predictions_per_tick: Gauge,
    /// Fixes the 1 Hz resampler refused because their second had already closed: 0 by
    /// construction with event time (the tick of a second waits for the watermark).
    pub fixes_late: Counter,
    /// Ticks not run because the watermark jumped further than the catch-up range.
    pub ticks_skipped: Counter,
    /// Model inference per scene (all N samples).
    pub inference_latency: Arc<Histogram>,
    /// From a frame's arrival to a prediction that includes it being published.
    pub frame_to_prediction_latency: Arc<Histogram>,
}

impl PredictCounters {
    pub fn register(r: &Registry) -> Self {
        PredictCounters {
            predictions: r.counter("trajaird_predictions_total", "Per-aircraft predictions made.", Some(("predict", "predictions"))),
            prediction_failures: r.counter("trajaird_prediction_failures_total", "Scenes the model failed on.", Some(("predict", "failures"))),
            predictions_scored: r.counter("trajaird_predictions_scored_total", "Predictions scored against the track that followed.", Some(("predict", "scored"))),
            predictions_per_tick: r.gauge("trajaird_predictions_per_tick", "Per-aircraft predictions made at the last 1 Hz tick.", Some(("predict", "per_tick"))),
            fixes_late: r.counter("trajaird_fixes_late_total", "Fixes that reached the predict loop after their second closed (not in live windows).", Some(("predict", "fixes_late"))),
            ticks_skipped: r.counter("trajaird_ticks_skipped_total", "1 Hz ticks skipped because the input clock jumped ahead.", Some(("predict", "ticks_skipped"))),
            inference_latency: r.histogram("trajaird_inference_seconds", "Model inference time per scene (all samples)."),
            frame_to_prediction_latency: r.histogram("trajaird_frame_to_prediction_seconds", "From a frame's arrival to the prediction including it being served."),
        }
    }
}

#[derive(Debug, Default)]
pub struct TickOutput {
    pub predictions: Vec<PredictionRow>,
    pub scores: Vec<ScoreRow>,
    /// Alerts opened, updated, closed or scored at this tick (upserted by the store).
    pub alerts: Vec<AlertRow>,
}

/// The live alerts' counters: per level, raises, alerts up now, and the scored ones that
/// were followed by a loss (hits) or not (false alerts).
#[derive(Debug, Clone)]
pub struct AlertCounters {
    opened: BTreeMap<String, Counter>,
    active: BTreeMap<String, Gauge>,
    hits: BTreeMap<String, Counter>,
    false_alerts: BTreeMap<String, Counter>,
    /// Pair assessments that could not be used (counted, never a panic).
    pub discarded: Counter,
}

impl AlertCounters {
    pub fn register(r: &Registry, levels: &LevelSet) -> Self {
        let per_level = |f: &dyn Fn(&str) -> Counter| levels.levels.iter().map(|l| (l.name.clone(), f(&l.name))).collect::<BTreeMap<_, _>>();
        AlertCounters {
            opened: per_level(&|l| r.counter_with("trajaird_alerts_opened_total", "Alert levels raised (a pair's alert rising to the level).", &[("level", l)], None)),
            active: levels.levels.iter().map(|l| (l.name.clone(), r.gauge_with("trajaird_alerts_active", "Alerts up now, by their current level.", &[("level", &l.name)], None))).collect(),
            hits: per_level(&|l| r.counter_with("trajaird_alerts_hits_total", "Alerts scored 120 s after opening whose pair lost the first level's volume, by highest level.", &[("level", l)], None)),
            false_alerts: per_level(&|l| r.counter_with("trajaird_alerts_false_total", "Alerts scored 120 s after opening whose pair did not lose the first level's volume, by highest level.", &[("level", l)], None)),
            discarded: r.counter("trajaird_alerts_discarded_total", "Pair assessments the alerts could not use.", Some(("alerts", "discarded"))),
        }
    }
}

struct PendingScene {
    t0: i64,
    seed: u64,
    addresses: Vec<u32>,
    samples: Vec<Vec<Track12>>,
}


pub struct LivePipeline {
    config: PredictConfig,
    frame: RunwayFrame,
    site: Site,
    /// The aircraft as the recorder's tracker last reported them.
    aircraft: HashMap<u32, AircraftUpdate>,
    resampler: Box<Resampler<MAX_LIVE_AIRCRAFT>>,
    histories: Box<AgentHistories<MAX_LIVE_AIRCRAFT, OBS_LEN>>,
    tracks: HashMap<u32, VecDeque<(i64, RunwayPoint)>>,
    /// Per aircraft, the earliest position frame not yet in a served prediction:
    /// (arrival, its second).
    unserved: HashMap<u32, (Instant, i64)>,
    predictor: Box<dyn Predictor>,
    latest: HashMap<u32, AircraftPrediction>,
    pending: VecDeque<PendingScene>,
    accuracy: Accuracy,
    wind_report: Option<WindReport>,
    /// The last usable (non-variable) wind, as TrajAir reuses it for a VRB report.
    last_wind: Option<(f64, f64)>,
    last_scene_second: i64,
    seq: u64,
    counters: PredictCounters,
    /// The whole second whose tick is due next (at event time `T + TICK_AFTER_SECOND_S`).
    next_tick: Option<i64>,
    /// The input epoch the state was built from ([`LiveBatch::epoch`]).
    epoch: u64,
    /// Event time of the last prediction the receiver firmware sent (an `mcu` input).
    last_firmware_prediction: Option<f64>,
    /// The live alerts, when enabled ([`LivePipeline::with_alerts`]).
    alerts: Option<(LiveAlerts, AlertCounters)>,
    /// Alert rows closed by a new epoch, sent with the next tick's output.
    alerts_closed_by_reset: Vec<AlertRow>,
    /// The scored alerts per hour and day.
    alert_scores: crate::alerts::live::ScoreSummary,
    /// The ACAS RA reports seen in the last [`ACAS_SHOWN_S`], oldest first (`/api/acas`).
    acas: VecDeque<crate::records::AcasRaRow>,
}

/// ACAS RA reports are served for this long after they were seen (an RA is reported for
/// 18 s after it terminates).
pub const ACAS_SHOWN_S: f64 = 600.0;
/// At most this many RA reports are served (the newest).
pub const ACAS_SHOWN_MAX: usize = 500;

fn point_array(p: &RunwayPoint) -> [f64; 3] {
    [p.x_km, p.y_km, p.z_km]
}

impl LivePipeline {
    pub fn new(config: PredictConfig, predictor: Box<dyn Predictor>, counters: PredictCounters, site: Site) -> Self {
        let frame = site.frame;
        let resampler = resampler(&site);
        LivePipeline {
            config,
            frame,
            site,
            aircraft: HashMap::new(),
            resampler,
            histories: Box::new(AgentHistories::new()),
            tracks: HashMap::new(),
            unserved: HashMap::new(),
            predictor,
            latest: HashMap::new(),
            pending: VecDeque::new(),
            accuracy: Accuracy::default(),
            wind_report: None,
            last_wind: None,
            last_scene_second: i64::MIN,
            seq: 0,
            counters,
            next_tick: None,
            epoch: 0,
            last_firmware_prediction: None,
            alerts: None,
            alerts_closed_by_reset: Vec::new(),
            acas: VecDeque::new(),
            alert_scores: Default::default(),
        }
    }

    /// Computes live alerts with `levels`, counted in `registry`.
    pub fn with_alerts(mut self, levels: LevelSet, registry: &Registry) -> Result<Self, AlertError> {
        let counters = AlertCounters::register(registry, &levels);
        self.alerts = Some((LiveAlerts::new(levels)?, counters));
        Ok(self)
    }

    /// Whether the host predicts at event time `now` (see [`crate::config::HostPredict`]).
    pub fn host_predicts(&self, now: f64) -> bool {
        use crate::config::HostPredict;
        match self.config.host_predict {
            HostPredict::Always => true,
            HostPredict::Never => false,
            HostPredict::Auto => self.last_firmware_prediction.is_none_or(|t| now - t > crate::config::FIRMWARE_PREDICTIONS_LOST_S),
        }
    }

    /// Predictions the receiver firmware made (already in host time), received at event
    /// time `now`: served like the host's, under their own model id and seed.
    pub fn on_firmware_predictions(&mut self, rows: &[PredictionRow], now: f64) {
        if rows.is_empty() {
            return;
        }
        self.last_firmware_prediction = Some(now);
        let base = self.wind_state(now);
        for r in rows {
            let wind = WindState { status: r.wind_status, x_mps: r.wind[0], y_mps: r.wind[1], ..base.clone() };
            let samples = r.points.iter().map(|t| self.to_predicted_points(t)).collect();
            self.latest.insert(r.address, AircraftPrediction { hex: hex_of(r.address), t0: r.t0, model_id: r.model_id.clone(), seed: r.seed, wind, samples });
        }
    }

    /// Runs every tick due by event time `t` (the stream's watermark), in order, and returns
    /// their outputs. The live loop calls it before each batch's fixes, so a tick sees exactly
    /// the fixes stamped before it, whatever the load: the same sequence `eval --db` replays.
    pub fn advance_to(&mut self, t: f64) -> Vec<TickOutput> {
        let mut outputs = Vec::new();
        if !t.is_finite() {
            return outputs;
        }
        let latest_due = (t - TICK_AFTER_SECOND_S).floor() as i64;
        let next = match self.next_tick {
            // A clock stepped back by more than the catch-up range: start from it.
            Some(n) if latest_due < n - MAX_CATCH_UP_TICKS => latest_due + 1,
            Some(n) if latest_due - n > MAX_CATCH_UP_TICKS => {
                self.counters.ticks_skipped.add((latest_due - n - MAX_CATCH_UP_TICKS) as u64);
                latest_due - MAX_CATCH_UP_TICKS
            }
            Some(n) => n,
            None => latest_due + 1,
        };
        let mut second = next;
        while second <= latest_due {
            outputs.push(self.tick(second as f64 + TICK_AFTER_SECOND_S));
            second += 1;
        }
        self.next_tick = Some(second);
        outputs
    }

    /// Back to empty state (a new input epoch): what `eval --db` does at a `stream_start`.
    fn reset(&mut self) {
        self.resampler = resampler(&self.site);
        *self.histories = AgentHistories::new();
        self.tracks.clear();
        self.unserved.clear();
        self.pending.clear();
        let last = self.last_scene_second;
        if let Some((alerts, _)) = self.alerts.as_mut() {
            self.alerts_closed_by_reset.extend(alerts.reset(last));
        }
    }

    fn store_point(&mut self, p: Point1Hz) {
        self.histories.push(&p);
        let track = self.tracks.entry(p.address).or_default();
        if track.back().is_none_or(|(s, _)| *s < p.second) {
            track.push_back((p.second, p.point));
        }
    }

    /// One batch from the ingest task: its fixes (made by the recorder's tracker, the only
    /// one) go to the 1 Hz resampler, and its aircraft states replace the ones shown.
    pub fn on_batch(&mut self, batch: &LiveBatch) {
        for update in &batch.aircraft {
            self.aircraft.insert(update.state.address, *update);
        }
        self.acas.extend(batch.acas.iter().cloned());
        while self.acas.len() > ACAS_SHOWN_MAX || self.acas.front().is_some_and(|r| batch.watermark - r.time > ACAS_SHOWN_S) {
            self.acas.pop_front();
        }
        if batch.epoch != self.epoch {
            self.reset();
            self.epoch = batch.epoch;
        }
        // Only what the store keeps: a prediction must be recomputable from the database.
        if batch.recorded {
            for fix in &batch.fixes {
                self.on_fix(fix, batch.arrived);
            }
        }
    }

    /// One fix (recorder's [`FixRow`]) that arrived at `arrival`.
    pub fn on_fix(&mut self, fix: &FixRow, arrival: Instant) {
        let Some(sample) = sample_of(fix) else { return };
        let mut points = Vec::new();
        // Latency is measured for aircraft already predicted: before its 11 s of history an
        // aircraft has no prediction to update.
        let predicted = self.latest.contains_key(&sample.address);
        if self.resampler.push(&sample, |p| points.push(p)).is_ok() && predicted {
            self.unserved.entry(sample.address).or_insert((arrival, fix.time.floor() as i64));
        }
        for p in points {
            self.store_point(p);
        }
    }

    /// 1 Hz track points given directly (tests).
    #[cfg(test)]
    pub fn on_track_point(&mut self, address: u32, second: i64, point: RunwayPoint) {
        self.store_point(Point1Hz { address, second, point, interpolated: false });
    }

    pub fn on_wind(&mut self, report: WindReport) {
        if !report.variable {
            if let (Some(d), Some(v)) = (report.from_deg, report.speed_kt) {
                let mps = v * trajair_core::metar::MPS_PER_KNOT_TRAJAIR;
                self.last_wind = Some(trajair_core::metar::wind_runway_frame(d, mps, self.frame.x_bearing_deg()));
            }
        }
        self.wind_report = Some(report);
    }

    fn wind_state(&self, now: f64) -> WindState {
        let Some(r) = &self.wind_report else { return WindState::missing() };
        let age = r.observed_unix.map(|t| (now - t).max(0.0));
        let Some((x, y)) = self.last_wind else {
            return WindState { raw: Some(r.raw.clone()), age_s: age, observed_unix: r.observed_unix, ..WindState::missing() };
        };
        let stale = age.is_none_or(|a| a > self.config.wind_stale_after_s);
        WindState {
            status: if stale { WindStatus::Stale } else { WindStatus::Fresh },
            x_mps: x,
            y_mps: y,
            from_deg: if r.variable { None } else { r.from_deg },
            speed_kt: r.speed_kt,
            observed_unix: r.observed_unix,
            age_s: age,
            raw: Some(r.raw.clone()),
        }
    }

    fn to_predicted_points(&self, track: &Track12) -> Vec<PredictedPoint> {
        track
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let ll = self.frame.to_lat_lon(p[0], p[1]).unwrap_or(LatLon::new(f64::NAN, f64::NAN));
                PredictedPoint {
                    dt_s: (PRED_STEP_S as u32) * (k as u32 + 1),
                    lat: ll.lat_deg,
                    lon: ll.lon_deg,
                    alt_ft: p[2] / KM_PER_FT,
                    x_km: p[0],
                    y_km: p[1],
                    z_km: p[2],
                }
            })
            .collect()
    }

    /// The truth for `address` after `t0`: its 12 points, if every second of the 120 s is
    /// present.
    fn truth(&self, address: u32, t0: i64) -> Option<Track12> {
        let track = self.tracks.get(&address)?;
        let start = track.iter().position(|(s, _)| *s == t0 + 1)?;
        let mut out = [[0.0; 3]; PRED_POINTS];
        for k in 0..HORIZON_S as usize {
            let (s, p) = track.get(start + k)?;
            if *s != t0 + 1 + k as i64 {
                return None;
            }
            if (k + 1) % PRED_STEP_S as usize == 0 {
                out[(k + 1) / PRED_STEP_S as usize - 1] = point_array(p);
            }
        }
        Some(out)
    }

    /// The 1 Hz tick at `now` (Unix s): predicts, scores, returns what to store. Call
    /// [`LivePipeline::snapshot`] after it to publish.
    pub fn tick(&mut self, now: f64) -> TickOutput {
        let mut out = TickOutput::default();
        let mut points = Vec::new();
        self.resampler.advance(now, |p| points.push(p));
        for p in points {
            self.store_point(p);
        }
        let end = now.floor() as i64 - 1;
        out.alerts.append(&mut self.alerts_closed_by_reset);
        if end > self.last_scene_second {
            self.last_scene_second = end;
            let mut pairs = Vec::new();
            self.predict_scenes(end, now, &mut out, &mut pairs);
            self.advance_alerts(end, &pairs, &mut out);
        }
        self.score(end, &mut out);
        self.forget(now, end);
        self.counters.fixes_late.raise_to(self.resampler.stats().out_of_order);
        self.counters.predictions_per_tick.set_u64(out.predictions.len() as u64);
        out
    }

    /// One alerts tick at the scene second `end` with the pairs assessed in it.
    fn advance_alerts(&mut self, end: i64, pairs: &[PairTick], out: &mut TickOutput) {
        let model_id = self.predictor.id().to_string();
        let Some((alerts, counters)) = self.alerts.as_mut() else { return };
        let tracks = &self.tracks;
        let position = |address: u32, second: i64| {
            let t = tracks.get(&address)?;
            let i = t.partition_point(|(s, _)| *s < second);
            t.get(i).filter(|(s, _)| *s == second).map(|(_, p)| point_array(p))
        };
        let ev = alerts.tick(end, pairs, &model_id, position);
        for level in &ev.raised {
            if let Some(c) = counters.opened.get(level) {
                c.inc();
            }
        }
        for (level, lost, opened) in &ev.scored {
            if let Some(c) = if *lost { counters.hits.get(level) } else { counters.false_alerts.get(level) } {
                c.inc();
            }
            self.alert_scores.add(*opened, level, *lost);
        }
        counters.discarded.add(ev.discarded as u64);
        for (level, gauge) in &counters.active {
            gauge.set_u64(alerts.active().filter(|a| &a.level == level).count() as u64);
        }
        out.alerts.extend(ev.rows);
    }

    /// Every pair of one scene, assessed from its joint samples (sample k of every
    /// aircraft together) for each volume the alert levels use.
    fn assess_scene(&self, agents: &[SceneAgent], predictions: &[Vec<Track12>], pairs: &mut Vec<PairTick>) {
        let Some((alerts, counters)) = self.alerts.as_ref() else { return };
        let last: Vec<(u32, [f64; 3])> = agents.iter().map(|a| (a.address, a.obs[OBS_LEN - 1])).collect();
        let (assessed, discarded) = crate::alerts::live::assess_scene(alerts.volumes(), &last, predictions);
        if discarded > 0 {
            counters.discarded.add(discarded as u64);
            tracing::warn!(discarded, "pairs not assessed (mismatched samples)");
        }
        pairs.extend(assessed);
    }

    /// The pairs split across this tick's scenes, at constant velocity (see
    /// [`crate::alerts::live::assess_across_scenes`]).
    fn assess_across_scenes(&self, scenes: &[Vec<&(u32, [RunwayPoint; OBS_LEN])>], pairs: &mut Vec<PairTick>) {
        let Some((alerts, counters)) = self.alerts.as_ref() else { return };
        let ends: Vec<crate::alerts::live::SceneEnds> =
            scenes.iter().map(|c| c.iter().map(|(a, w)| (*a, point_array(&w[OBS_LEN - 2]), point_array(&w[OBS_LEN - 1]))).collect()).collect();
        let (across, discarded) = crate::alerts::live::assess_across_scenes(alerts.volumes(), &ends);
        counters.discarded.add(discarded as u64);
        pairs.extend(across);
    }

    fn predict_scenes(&mut self, end: i64, now: f64, out: &mut TickOutput, pairs: &mut Vec<PairTick>) {
        if !self.host_predicts(now) {
            return;
        }
        let mut windows = heapless::Vec::<(u32, [RunwayPoint; OBS_LEN]), MAX_LIVE_AIRCRAFT>::new();
        self.histories.complete_windows(end, &mut windows);
        if windows.is_empty() {
            return;
        }
        windows.sort_unstable_by_key(|(a, _)| *a);
        let wind = self.wind_state(now);
        let samples = self.config.samples;
        // more aircraft than one scene holds: the ones about to come close share a scene
        let ends: Vec<([f64; 3], [f64; 3])> = windows.iter().map(|(_, w)| (point_array(&w[OBS_LEN - 2]), point_array(&w[OBS_LEN - 1]))).collect();
        let scenes: Vec<Vec<&(u32, [RunwayPoint; OBS_LEN])>> =
            scenes::group_by_proximity(&ends).into_iter().map(|s| s.into_iter().map(|i| &windows[i]).collect()).collect();
        if scenes.len() > 1 {
            self.assess_across_scenes(&scenes, pairs);
        }
        for (chunk_index, chunk) in scenes.iter().enumerate() {
            let agents: Vec<SceneAgent> = chunk
                .iter()
                .map(|(address, w)| SceneAgent {
                    address: *address,
                    obs: std::array::from_fn(|t| point_array(&w[t])),
                    wind: [wind.x_mps, wind.y_mps],
                })
                .collect();
            let seed = scene_seed(self.config.seed, end, chunk_index);
            let started = Instant::now();
            let result = predict_in_site(self.predictor.as_mut(), &self.site.model_view, &agents, samples, seed);
            self.counters.inference_latency.observe_duration(started.elapsed());
            let predictions = match result {
                Ok(p) => p,
                Err(e) => {
                    self.counters.prediction_failures.inc();
                    tracing::warn!(error = %e, agents = agents.len(), "prediction failed");
                    continue;
                }
            };
            for (a, agent) in agents.iter().enumerate() {
                let per_sample: Vec<Track12> = predictions.iter().map(|s| s[a]).collect();
                let hex = hex_of(agent.address);
                self.latest.insert(
                    agent.address,
                    AircraftPrediction {
                        hex,
                        t0: end as f64,
                        model_id: self.predictor.id().to_string(),
                        seed,
                        wind: wind.clone(),
                        samples: per_sample.iter().map(|t| self.to_predicted_points(t)).collect(),
                    },
                );
                out.predictions.push(PredictionRow {
                    t0: end as f64,
                    address: agent.address,
                    scene_agents: agents.len(),
                    model_id: self.predictor.id().to_string(),
                    seed,
                    samples: per_sample.len(),
                    wind: [wind.x_mps, wind.y_mps],
                    wind_status: wind.status,
                    wind_age_s: wind.age_s,
                    points: per_sample,
                });
                self.counters.predictions.inc();
            }
            self.assess_scene(&agents, &predictions, pairs);
            self.pending.push_back(PendingScene {
                t0: end,
                seed,
                addresses: agents.iter().map(|a| a.address).collect(),
                samples: predictions,
            });
        }
    }

    fn score(&mut self, closed: i64, out: &mut TickOutput) {
        while self.pending.front().is_some_and(|p| p.t0 + HORIZON_S <= closed) {
            let Some(scene) = self.pending.pop_front() else { break };
            let truth: Vec<Option<Track12>> = scene.addresses.iter().map(|a| self.truth(*a, scene.t0)).collect();
            match accuracy::best_of_n(&scene.samples, &truth) {
                Some((ade, fde, scored)) => {
                    self.accuracy.add(scene.t0, ade, fde);
                    self.counters.predictions_scored.inc();
                    out.scores.push(ScoreRow {
                        t0: scene.t0 as f64,
                        model_id: self.predictor.id().to_string(),
                        seed: scene.seed,
                        agents: scene.addresses.len(),
                        agents_scored: scored,
                        ade_km: ade,
                        fde_km: fde,
                    });
                }
                None => self.accuracy.unscorable += 1,
            }
        }
    }

    fn forget(&mut self, now: f64, end: i64) {
        // The tracker's own eviction rule (300 s silent), applied to the copies shown.
        let timeout = trajair_core::protocol::AIRCRAFT_GONE_AFTER_S;
        self.aircraft.retain(|_, a| now - a.state.last_seen_s <= timeout);
        let horizon = end - TRACK_KEEP_S;
        self.tracks.retain(|_, t| {
            while t.front().is_some_and(|(s, _)| *s < horizon) {
                t.pop_front();
            }
            !t.is_empty()
        });
        let aircraft = &self.aircraft;
        self.unserved.retain(|a, _| aircraft.contains_key(a));
        let shown = self.config.prediction_shown_s;
        self.latest.retain(|_, p| now - p.t0 <= shown + 1.0);
    }

    /// The live picture after the last tick. Also records the frame-to-served latency of
    /// every aircraft whose pending frames this publication serves.
    pub fn snapshot(&mut self, now: f64, served_at: Instant) -> Snapshot {
        self.seq += 1;
        let end = self.last_scene_second;
        let (latest, counters) = (&self.latest, &self.counters);
        self.unserved.retain(|address, (arrival, second)| {
            let served = *second <= end && latest.get(address).is_some_and(|p| p.t0 as i64 >= *second);
            if served {
                counters.frame_to_prediction_latency.observe_duration(served_at.saturating_duration_since(*arrival));
            }
            !served
        });
        let mut aircraft: Vec<AircraftState> = self
            .aircraft
            .values()
            .map(|u| {
                let a = &u.state;
                let position = a.position;
                let alt = a.alt_baro_ft.or(a.alt_geom_ft);
                let runway = position.and_then(|(p, _)| {
                    self.frame.to_runway(LatLon::new(p.lat, p.lon), f64::from(alt.unwrap_or(0))).ok().map(|r| point_array(&r))
                });
                AircraftState {
                    address: a.address & 0xFF_FFFF,
                    non_icao: a.address & NON_ICAO_FLAG != 0,
                    source_type: if a.address & NON_ICAO_FLAG != 0 { "adsb_other" } else { "adsb_icao" },
                    flight: a.callsign.map(|c| String::from_utf8_lossy(&c).trim_end().to_string()).filter(|s| !s.is_empty()),
                    squawk: a.squawk.map(|s| format!("{s:04x}")),
                    category: a.category.map(|c| format!("{c:02X}")),
                    alt_baro: if a.on_ground { Some(AltBaro::Ground) } else { a.alt_baro_ft.map(AltBaro::Feet) },
                    alt_geom: a.alt_geom_ft,
                    gs: a.gs_kt.map(f64::from),
                    track: a.track_deg.map(f64::from),
                    baro_rate: a.baro_rate_fpm,
                    geom_rate: a.geom_rate_fpm,
                    lat: position.map(|(p, _)| p.lat),
                    lon: position.map(|(p, _)| p.lon),
                    last_seen_unix: a.last_seen_s,
                    last_pos_unix: position.map(|(_, t)| t),
                    messages: u64::from(a.messages),
                    rssi: u.rssi,
                    runway_km: runway,
                }
            })
            .collect();
        aircraft.sort_by_key(|a| a.address);
        let mut tracks: Vec<AircraftTrack> = self
            .tracks
            .iter()
            .map(|(address, t)| AircraftTrack {
                hex: hex_of(*address),
                points: t
                    .iter()
                    .filter(|(s, _)| *s > end - PAGE_TRACK_S)
                    .map(|(s, p)| TrackPoint { t: *s as f64, x_km: p.x_km, y_km: p.y_km, z_km: p.z_km })
                    .collect(),
            })
            .filter(|t| !t.points.is_empty())
            .collect();
        tracks.sort_by(|a, b| a.hex.cmp(&b.hex));
        let mut predictions: Vec<AircraftPrediction> = self.latest.values().cloned().collect();
        predictions.sort_by(|a, b| a.hex.cmp(&b.hex));
        let scene_samples = self.predictor.samples(self.config.samples);
        let alerts = self
            .alerts
            .iter()
            .flat_map(|(a, _)| a.active())
            .map(|a| crate::live::ActiveAlert { hex_a: hex_of(a.address_a), hex_b: hex_of(a.address_b), alert: a.clone() })
            .collect();
        Snapshot {
            now,
            seq: self.seq,
            messages: self.aircraft.values().map(|a| u64::from(a.state.messages)).sum(),
            model_id: self.predictor.id().to_string(),
            samples_per_prediction: scene_samples,
            aircraft,
            tracks,
            predictions,
            wind: self.wind_state(now),
            accuracy: self.accuracy.report(self.pending.len() as u64),
            stale_after_s: self.config.aircraft_stale_after_s,
            health: crate::live::Health::default(),
            alerts,
            acas: self.acas.iter().cloned().collect(),
            alert_scores: self.alert_scores.report(),
        }
    }
}

pub fn hex_of(address: u32) -> String {
    if address & NON_ICAO_FLAG != 0 {
        format!("~{:06x}", address & 0xFF_FFFF)
    } else {
        format!("{:06x}", address & 0xFF_FFFF)
    }
}

#[cfg(test)]
mod tests;
