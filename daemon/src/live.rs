//! The live state the pipeline publishes and the servers read.
//!
//! Two halves, for two kinds of data:
//! - [`Snapshot`]: everything that is "the picture now" (aircraft, their 1 Hz tracks, the
//!   latest predictions, the wind, live accuracy). The predict loop builds a new one each
//!   second and publishes it through a `tokio::sync::watch` of `Arc<Snapshot>`; HTTP
//!   handlers and the SSE stream clone the `Arc`, so a slow reader never holds up the
//!   pipeline and never sees a half-updated picture.
//! - [`Telemetry`]: monotonically increasing counters, gauges and latency histograms that
//!   many tasks bump concurrently (framers, the store's writer, the predictor). Atomics, read
//!   at scrape time by `/metrics` and `data/stats.json`.
//!
//! Field names of [`AircraftState`] follow readsb/dump1090-fa's `aircraft.json`
//! (shared/docs/reference/daemon.md section 1.1), units included: feet, knots, degrees,
//! ft/min, dBFS.
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::watch;

/// Receiver site: the KBTP ADS-B receiver ("setup location" of the TrajAir recorder,
/// trajairnet.md section 2.4).
pub const KBTP_RECEIVER_LAT: f64 = 40.777888;
pub const KBTP_RECEIVER_LON: f64 = -79.949864;

/// Barometric altitude in readsb's convention: a number of feet, or the string "ground".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AltBaro {
    Feet(i32),
    Ground,
}

impl Serialize for AltBaro {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AltBaro::Feet(ft) => s.serialize_i32(*ft),
            AltBaro::Ground => s.serialize_str("ground"),
        }
    }
}

/// One aircraft as the tracker last knew it. Times are Unix seconds so `seen`/`seen_pos`
/// can be computed against the snapshot's own `now`.
#[derive(Debug, Clone, Serialize)]
pub struct AircraftState {
    /// ICAO 24-bit address (or a non-ICAO address, then `non_icao` is set).
    pub address: u32,
    pub non_icao: bool,
    /// readsb `type`: `adsb_icao`, `adsb_other`, `tisb_icao`, ...
    pub source_type: &'static str,
    pub flight: Option<String>,
    pub squawk: Option<String>,
    pub category: Option<String>,
    pub alt_baro: Option<AltBaro>,
    pub alt_geom: Option<i32>,
    pub gs: Option<f64>,
    pub track: Option<f64>,
    pub baro_rate: Option<i32>,
    pub geom_rate: Option<i32>,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub last_seen_unix: f64,
    pub last_pos_unix: Option<f64>,
    pub messages: u64,
    pub rssi: Option<f64>,
    /// Position in the TrajAir runway frame (km) where a position is known.
    pub runway_km: Option<[f64; 3]>,
}

impl AircraftState {
    /// readsb's `hex`: six lower-case hex digits, `~` first for a non-ICAO address.
    pub fn hex(&self) -> String {
        if self.non_icao {
            format!("~{:06x}", self.address & 0xFF_FFFF)
        } else {
            format!("{:06x}", self.address & 0xFF_FFFF)
        }
    }
}

/// A 1 Hz point of an aircraft's observed track in the runway frame.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct TrackPoint {
    pub t: f64,
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct AircraftTrack {
    pub hex: String,
    pub points: Vec<TrackPoint>,
}

/// Freshness of the wind a prediction used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WindStatus {
    /// From a METAR younger than the staleness limit.
    Fresh,
    /// From a METAR older than the limit (still used: it is the best there is).
    Stale,
    /// No usable METAR: the model gets calm (0, 0), which is what TrajAir's preprocessing
    /// also fed the network when no report could be parsed (trajairnet.md 2.3).
    Missing,
}

/// The wind as the model sees it (runway frame, m/s, air-mass velocity; trajairnet.md 2.4).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WindState {
    pub status: WindStatus,
    pub x_mps: f64,
    pub y_mps: f64,
    /// Direction the wind blows from (deg true) and speed (kt) as reported.
    pub from_deg: Option<f64>,
    pub speed_kt: Option<f64>,
    pub observed_unix: Option<f64>,
    pub age_s: Option<f64>,
    pub raw: Option<String>,
}

impl WindState {
    pub fn missing() -> Self {
        WindState {
            status: WindStatus::Missing,
            x_mps: 0.0,
            y_mps: 0.0,
            from_deg: None,
            speed_kt: None,
            observed_unix: None,
            age_s: None,
            raw: None,
        }
    }
}

/// One predicted point: +10 s ... +120 s after the last observation.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PredictedPoint {
    pub dt_s: u32,
    pub lat: f64,
    pub lon: f64,
    pub alt_ft: f64,
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
}

/// The latest best-of-N prediction for one aircraft.
#[derive(Debug, Clone, Serialize)]
pub struct AircraftPrediction {
    pub hex: String,
    /// Time of the last observed point (the window's t), Unix seconds.
    pub t0: f64,
    pub model_id: String,
    pub seed: u64,
    pub wind: WindState,
    /// N samples, each 12 points.
    pub samples: Vec<Vec<PredictedPoint>>,
}

/// Best-of-N ADE/FDE (km, 3-D, paper metric) over the windows scored in one period.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AccuracyBucket {
    /// Start of the hour/day (Unix seconds, UTC boundaries).
    pub start: i64,
    pub windows: u64,
    pub ade_km: f64,
    pub fde_km: f64,
}

#[derive(Debug, Clone, Serialize, Default, PartialEq)]
pub struct AccuracyReport {
    /// Most recent last, at most 48 hours and 14 days.
    pub hourly: Vec<AccuracyBucket>,
    pub daily: Vec<AccuracyBucket>,
    pub total_windows: u64,
    pub pending: u64,
}

/// Whether the box is doing its job, for `/healthz`, `/metrics` and the page's banner.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Health {
    /// True when something a site must fix is wrong (the reasons say what).
    pub degraded: bool,
    pub reasons: Vec<String>,
    /// The store refuses rows: the disk (or `store.max_bytes`) is full.
    pub disk_full: bool,
    /// Seconds since the input last delivered a byte (None: never yet).
    pub input_silent_s: Option<f64>,
    /// No byte from the input for longer than the configured limit.
    pub input_lost: bool,
}

impl Health {
    /// `last_read_unix`: the last time the input delivered bytes (None: never); `started`:
    /// when the daemon started (an input silent since then counts from there).
    pub fn assess(now: f64, started: f64, last_read_unix: Option<f64>, connected: bool, disk_full: bool, lost_after_s: f64) -> Health {
        let silent = now - last_read_unix.unwrap_or(started);
        let input_lost = silent > lost_after_s;
        let mut reasons = Vec::new();
        if disk_full {
            reasons.push("store full: new rows are being dropped (free disk space or raise store.max_bytes)".to_string());
        }
        if input_lost {
            reasons.push(format!(
                "input lost: no byte for {silent:.0} s ({}; limit input.lost_after_s = {lost_after_s:.0})",
                if connected { "connected but silent" } else { "not connected" }
            ));
        }
        Health { degraded: !reasons.is_empty(), reasons, disk_full, input_silent_s: last_read_unix.map(|t| (now - t).max(0.0)), input_lost }
    }
}

/// Where the HTTP server and the predict loop read the box's health from (implemented by the
/// task wiring, which owns the input and store counters).
pub trait HealthSource: Send + Sync {
    /// The health now (on the daemon's clock).
    fn health(&self) -> Health;
}

/// The whole live picture, rebuilt and published once a second.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// Unix seconds at which the snapshot was built.
    pub now: f64,
    /// Sequence number, +1 per publish (lets a client see it is live).
    pub seq: u64,
    pub messages: u64,
    pub model_id: String,
    pub samples_per_prediction: usize,
    pub aircraft: Vec<AircraftState>,
    pub tracks: Vec<AircraftTrack>,
    pub predictions: Vec<AircraftPrediction>,
    pub wind: WindState,
    pub accuracy: AccuracyReport,
    /// Aircraft older than this (s) are shown as stale by the page.
    pub stale_after_s: f64,
    /// Disk and input state at this snapshot (the page's banner).
    pub health: Health,
}

impl Snapshot {
    pub fn empty(now: f64) -> Self {
        Snapshot {
            now,
            seq: 0,
            messages: 0,
            model_id: String::new(),
            samples_per_prediction: 0,
            aircraft: Vec::new(),
            tracks: Vec::new(),
            predictions: Vec::new(),
            wind: WindState::missing(),
            accuracy: AccuracyReport::default(),
            stale_after_s: 15.0,
            health: Health::default(),
        }
    }
}

/// Publishing end, owned by the predict loop.
pub struct Publisher {
    tx: watch::Sender<Arc<Snapshot>>,
}

/// Reading end, cloned into every server.
pub type Subscriber = watch::Receiver<Arc<Snapshot>>;

pub fn channel(now: f64) -> (Publisher, Subscriber) {
    let (tx, rx) = watch::channel(Arc::new(Snapshot::empty(now)));
    (Publisher { tx }, rx)
}

impl Publisher {
    /// Replaces the shared snapshot; never blocks, even with no reader left.
    pub fn publish(&self, snapshot: Snapshot) {
        self.tx.send_replace(Arc::new(snapshot));
    }

    #[cfg(test)]
    pub fn latest(&self) -> Arc<Snapshot> {
        self.tx.borrow().clone()
    }
}

/// Frame types counted by `/metrics` (mirrors `trajair_core::framing::FrameKind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameType {
    ModeAc = 0,
    ModeSShort = 1,
    ModeSLong = 2,
    UatDownlink = 3,
    UatUplink = 4,
    Gdl90 = 5,
}

impl From<trajair_core::framing::FrameKind> for FrameType {
    fn from(k: trajair_core::framing::FrameKind) -> Self {
        use trajair_core::framing::FrameKind as K;
        match k {
            K::ModeAc => FrameType::ModeAc,
            K::ModeSShort => FrameType::ModeSShort,
            K::ModeSLong => FrameType::ModeSLong,
            K::UatDownlink => FrameType::UatDownlink,
            K::UatUplink => FrameType::UatUplink,
            K::Gdl90 => FrameType::Gdl90,
        }
    }
}

impl FrameType {
    pub const ALL: [FrameType; 6] = [
        FrameType::ModeAc,
        FrameType::ModeSShort,
        FrameType::ModeSLong,
        FrameType::UatDownlink,
        FrameType::UatUplink,
        FrameType::Gdl90,
    ];
    pub fn label(self) -> &'static str {
        match self {
            FrameType::ModeAc => "mode_ac",
            FrameType::ModeSShort => "mode_s_short",
            FrameType::ModeSLong => "mode_s_long",
            FrameType::UatDownlink => "uat_downlink",
            FrameType::UatUplink => "uat_uplink",
            FrameType::Gdl90 => "gdl90",
        }
    }
}

/// Upper bounds (seconds) of the latency histogram buckets: 0.1 ms ... 10 s.
pub const LATENCY_BUCKETS_S: [f64; 16] = [
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5,
    5.0, 10.0,
];

/// A Prometheus-style cumulative histogram of latencies, lock-free.
pub struct Histogram {
    /// Non-cumulative counts per bucket; the last slot is the +Inf overflow.
    buckets: [AtomicU64; LATENCY_BUCKETS_S.len() + 1],
    sum_ns: AtomicU64,
    count: AtomicU64,
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self.read();
        write!(f, "Histogram {{ count: {}, sum_s: {} }}", r.count, r.sum_s)
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram {
            buckets: std::array::from_fn(|_| AtomicU64::new(0)),
            sum_ns: AtomicU64::new(0),
            count: AtomicU64::new(0),
        }
    }
}

/// A point-in-time reading of a [`Histogram`]: cumulative counts per bucket bound.
#[derive(Debug, Clone, PartialEq)]
pub struct HistogramReading {
    pub cumulative: Vec<(f64, u64)>,
    pub sum_s: f64,
    pub count: u64,
}

impl Histogram {
    pub fn observe(&self, seconds: f64) {
        let seconds = if seconds.is_finite() && seconds > 0.0 { seconds } else { 0.0 };
        let slot = LATENCY_BUCKETS_S
            .iter()
            .position(|&le| seconds <= le)
            .unwrap_or(LATENCY_BUCKETS_S.len());
        self.buckets[slot].fetch_add(1, Ordering::Relaxed);
        self.sum_ns.fetch_add((seconds * 1e9) as u64, Ordering::Relaxed);
        self.count.fetch_add(1, Ordering::Relaxed);
    }
    pub fn observe_duration(&self, d: std::time::Duration) {
        self.observe(d.as_secs_f64());
    }
    pub fn read(&self) -> HistogramReading {
        let mut running = 0u64;
        let mut cumulative = Vec::with_capacity(LATENCY_BUCKETS_S.len());
        for (i, &le) in LATENCY_BUCKETS_S.iter().enumerate() {
            running += self.buckets[i].load(Ordering::Relaxed);
            cumulative.push((le, running));
        }
        running += self.buckets[LATENCY_BUCKETS_S.len()].load(Ordering::Relaxed);
        HistogramReading {
            cumulative,
            sum_s: self.sum_ns.load(Ordering::Relaxed) as f64 / 1e9,
            // The +Inf bucket is the total of the buckets read, so the reading is coherent
            // even while other threads observe concurrently.
            count: running,
        }
    }
}

/// A named gauge (e.g. a queue depth) that its owner updates in place.
pub type Gauge = Arc<AtomicU64>;

/// Counters, gauges and histograms shared by every task of the daemon.
#[derive(Default)]
pub struct Telemetry {
    pub frames: [AtomicU64; 6],
    /// Mode S messages that passed CRC (including repaired ones).
    pub messages_accepted: AtomicU64,
    /// Mode S messages accepted after a CRC error correction.
    pub crc_repaired: AtomicU64,
    /// Mode S messages rejected on CRC.
    pub crc_rejected: AtomicU64,
    pub resyncs: AtomicU64,
    pub garbage_bytes: AtomicU64,
    pub cpr_global_ok: AtomicU64,
    pub cpr_global_bad: AtomicU64,
    pub cpr_local_ok: AtomicU64,
    pub cpr_airborne: AtomicU64,
    pub cpr_surface: AtomicU64,
    pub tracks_all: AtomicU64,
    pub tracks_single_message: AtomicU64,
    pub strong_signals: AtomicU64,
    /// Replies for addresses not heard in an all-call or squitter (readsb's unknown_icao).
    pub unknown_icao: AtomicU64,
    /// Positions beyond the receiver range / failing the speed check.
    pub cpr_range: AtomicU64,
    pub cpr_speed: AtomicU64,
    /// CPR messages not resolvable yet (no pair, no reference).
    pub cpr_skipped: AtomicU64,
    pub cpr_local_aircraft: AtomicU64,
    pub cpr_local_receiver: AtomicU64,
    /// Signal power sum (linear, x 1e9) and frames summed, for the mean signal level.
    pub signal_power_e9: AtomicU64,
    pub signal_frames: AtomicU64,
    pub predictions: AtomicU64,
    pub prediction_failures: AtomicU64,
    pub predictions_scored: AtomicU64,
    pub beast_clients: AtomicU64,
    pub beast_clients_dropped: AtomicU64,
    pub beast_frames_sent: AtomicU64,
    pub http_requests: AtomicU64,
    /// HTTP connections open now, and the accept loop's failures and sheddings.
    pub http_connections: Arc<AtomicU64>,
    pub http_accept: Arc<crate::listener::AcceptStats>,
    /// The Beast output's accept loop.
    pub beast_accept: Arc<crate::listener::AcceptStats>,
    /// Frame batches the predict loop missed because it fell behind (still recorded).
    pub live_batches_skipped: AtomicU64,
    /// Fixes the 1 Hz resampler refused because their second had already closed (they
    /// reached the predict loop after its tick): recorded, but not in the live windows.
    pub fixes_late: AtomicU64,
    /// Ticks not run because the watermark jumped further than the catch-up range.
    pub ticks_skipped: AtomicU64,
    /// Model inference per scene (all N samples).
    pub inference_latency: Histogram,
    /// One store transaction (BEGIN..COMMIT) in the writer task (the store's own histogram).
    pub db_commit_latency: Arc<Histogram>,
    /// From a frame's arrival to a prediction that includes it being published.
    pub frame_to_prediction_latency: Histogram,
    queues: Mutex<Vec<(String, Gauge)>>,
}

impl Telemetry {
    /// Telemetry whose DB commit histogram is the store writer's own.
    pub fn with_db_commit_latency(db_commit_latency: Arc<Histogram>) -> Self {
        Telemetry { db_commit_latency, ..Default::default() }
    }
    pub fn count_frame(&self, kind: FrameType) {
        self.frames[kind as usize].fetch_add(1, Ordering::Relaxed);
    }
    pub fn frames_of(&self, kind: FrameType) -> u64 {
        self.frames[kind as usize].load(Ordering::Relaxed)
    }
    /// The gauge for queue `name`, created at zero on first use; the owner stores the depth.
    pub fn queue_gauge(&self, name: &str) -> Gauge {
        let mut queues = self.queues.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, g)) = queues.iter().find(|(n, _)| n == name) {
            return g.clone();
        }
        let g: Gauge = Arc::new(AtomicU64::new(0));
        queues.push((name.to_string(), g.clone()));
        g
    }
    pub fn queue_depths(&self) -> Vec<(String, u64)> {
        let queues = self.queues.lock().unwrap_or_else(|e| e.into_inner());
        queues.iter().map(|(n, g)| (n.clone(), g.load(Ordering::Relaxed))).collect()
    }
}

/// Unix time now, in seconds.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn histogram_counts_land_in_the_right_cumulative_buckets() {
        let h = Histogram::default();
        h.observe(0.0002); // <= 0.00025
        h.observe(0.003); // <= 0.005
        h.observe(42.0); // +Inf only
        h.observe(f64::NAN); // counted as 0: lowest bucket
        let r = h.read();
        assert_eq!(r.count, 4);
        let at = |le: f64| r.cumulative.iter().find(|(b, _)| *b == le).unwrap().1;
        assert_eq!(at(0.0001), 1);
        assert_eq!(at(0.00025), 2);
        assert_eq!(at(0.0025), 2);
        assert_eq!(at(0.005), 3);
        assert_eq!(at(10.0), 3);
        assert!((r.sum_s - 42.0032).abs() < 1e-6, "{}", r.sum_s);
    }

    #[test]
    fn health_is_degraded_by_a_full_store_or_a_silent_input_and_says_why() {
        let ok = Health::assess(1000.0, 0.0, Some(995.0), true, false, 60.0);
        assert!(!ok.degraded && ok.reasons.is_empty());
        assert_eq!(ok.input_silent_s, Some(5.0));
        let full = Health::assess(1000.0, 0.0, Some(999.0), true, true, 60.0);
        assert!(full.degraded && full.disk_full && full.reasons[0].contains("store full"));
        let lost = Health::assess(1000.0, 0.0, Some(900.0), false, false, 60.0);
        assert!(lost.degraded && lost.input_lost && lost.reasons[0].contains("not connected"), "{lost:?}");
        // Never a byte: counted from the start of the daemon.
        assert!(!Health::assess(30.0, 0.0, None, false, false, 60.0).degraded);
        assert!(Health::assess(61.0, 0.0, None, false, false, 60.0).input_lost);
    }

    #[test]
    fn queue_gauges_are_shared_by_name() {
        let t = Telemetry::default();
        let a = t.queue_gauge("store");
        a.store(7, Ordering::Relaxed);
        t.queue_gauge("ingest").store(2, Ordering::Relaxed);
        assert_eq!(t.queue_gauge("store").load(Ordering::Relaxed), 7);
        assert_eq!(t.queue_depths(), vec![("store".to_string(), 7), ("ingest".to_string(), 2)]);
    }

    #[test]
    fn frame_types_match_the_framers_kinds_and_names() {
        for k in trajair_core::framing::FrameKind::ALL {
            let t = FrameType::from(k);
            assert_eq!(t as usize, k.index());
            assert_eq!(t.label(), k.name());
        }
    }

    #[test]
    fn hex_follows_readsb() {
        let mut a = test_aircraft(0xA1279F);
        assert_eq!(a.hex(), "a1279f");
        a.non_icao = true;
        assert_eq!(a.hex(), "~a1279f");
    }

    #[test]
    fn publish_replaces_what_subscribers_see() {
        let (p, rx) = channel(1.0);
        let mut s = Snapshot::empty(2.0);
        s.seq = 9;
        p.publish(s);
        assert_eq!(rx.borrow().seq, 9);
    }

    pub(crate) fn test_aircraft(address: u32) -> AircraftState {
        AircraftState {
            address,
            non_icao: false,
            source_type: "adsb_icao",
            flight: None,
            squawk: None,
            category: None,
            alt_baro: None,
            alt_geom: None,
            gs: None,
            track: None,
            baro_rate: None,
            geom_rate: None,
            lat: None,
            lon: None,
            last_seen_unix: 0.0,
            last_pos_unix: None,
            messages: 0,
            rssi: None,
            runway_km: None,
        }
    }
}
