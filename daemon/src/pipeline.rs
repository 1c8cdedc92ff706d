//! `trajaird run` as tokio tasks joined by channels, one owner per resource.
//!
//! ```text
//!  source task (serial / TCP) --InputEvent--> ingest task --StoreCommand--> db-writer thread
//!    owns the port, reopens        owns the framers,       ^                 owns the only
//!                                  gates on the window      |                 write connection
//!  metar task --StoreCommand------------------------------ +
//!  window task: owns the schedule, flips `recording`, checkpoints at each close
//!  tick task: one `Tick` per batch period (one transaction a second)
//!  status task: writes status.json every second, pets the systemd watchdog
//! ```
//!
//! The ingest task's tracker is the only one (one owner): [`Shared::frames`] broadcasts,
//! for every read (recorded or not), the frames, the fixes the tracker made of them and the
//! state of each aircraft they touched ([`LiveBatch`]); the predict loop and the Beast
//! output (`predict::runner`) consume that. [`Shared::latest_metar`] is the newest parsed
//! METAR (the wind); [`Shared`] as a whole is the read-only view the HTTP server renders.
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::sync::{broadcast, mpsc, watch};
use trajair_core::framing::{
    AvrFramer, BeastFramer, Dump978Framer, Frame, FrameKind, Framer, FramerStats, Gdl90Framer,
};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::{gdl90, uat};
use trajair_core::tracks::{self, AircraftTable, TrackerConfig, NON_ICAO_FLAG};

use crate::config::{Config, FormatChoice};
use crate::metar::{self, MetarStats};
use crate::schedule::{self, Clock, Window};
use crate::serial::{self, InputEvent, InputStats, SourceSpec};
use crate::store::{
    self, FixRow, IdentityRow, InputFormat, MetarRow, RawFrameRow, StoreCommand, StoreSettings,
    StoreStats, StoredKind,
};

/// What one read turned into, as broadcast to in-process consumers.
#[derive(Debug, Clone)]
pub struct LiveBatch {
    /// When the ingest task had the bytes (for frame-to-prediction latency).
    pub arrived: std::time::Instant,
    pub frames: Vec<RawFrameRow>,
    /// The fixes the tracker made of these frames, in order (also what the recorder stores).
    pub fixes: Vec<FixRow>,
    /// The state, after this batch, of every aircraft these frames touched.
    pub aircraft: Vec<AircraftUpdate>,
}

/// One aircraft as the tracker holds it, with its smoothed signal level.
#[derive(Debug, Clone, Copy)]
pub struct AircraftUpdate {
    pub state: tracks::Aircraft,
    /// dBFS, exponentially smoothed over the aircraft's frames (readsb's `rssi`).
    pub rssi: Option<f64>,
}

impl FixRow {
    /// The tracker's address: 24 bits, with [`NON_ICAO_FLAG`] for non-ICAO addresses.
    pub fn tracker_address(&self) -> u32 {
        if self.non_icao {
            self.address | NON_ICAO_FLAG
        } else {
            self.address
        }
    }
}

pub type FrameBatch = Arc<LiveBatch>;

/// Counters of the ingest task.
#[derive(Debug, Default)]
pub struct IngestStats {
    /// Frames framed inside the window and sent to the writer.
    pub frames_recorded: AtomicU64,
    /// Frames framed while the window was closed (read, counted, not stored).
    pub frames_outside_window: AtomicU64,
    /// Bytes thrown away while auto-detection found no format in 64 KiB.
    pub undetected_bytes: AtomicU64,
    /// Framer counters summed over every connection so far.
    pub framer: Mutex<FramerStats>,
    /// The format in use (auto-detected or configured), None before the first bytes.
    pub format: Mutex<Option<InputFormat>>,
    /// Mode S frames that passed the CRC (as sent, or repaired).
    pub modes_decoded: AtomicU64,
    /// Of those, frames repaired by flipping bits back.
    pub modes_crc_repaired: AtomicU64,
    /// Mode S frames rejected (CRC, unknown DF, bad length).
    pub modes_rejected: AtomicU64,
    /// UAT downlinks (direct or inside GDL 90 pass-through) that did not decode.
    pub uat_rejected: AtomicU64,
    /// GDL 90 messages that did not decode (unknown ID, wrong length).
    pub gdl90_rejected: AtomicU64,
    /// Position fixes the tracker produced (stored only inside the window).
    pub fixes: AtomicU64,
    /// Identity changes (callsign, category, squawk) seen.
    pub identities: AtomicU64,
    /// Aircraft in the table now.
    pub aircraft: AtomicU64,
    /// Addresses that entered the table (tar1090's `tracks.all`).
    pub aircraft_seen: AtomicU64,
    /// ES airborne / surface position messages decoded (stats.json `cpr.airborne/surface`).
    pub cpr_airborne: AtomicU64,
    pub cpr_surface: AtomicU64,
    /// Frames stronger than -3 dBFS (readsb's `strong_signals`).
    pub strong_signals: AtomicU64,
    /// Sum of the signal power (linear, x 1e9) and the frames counted, for the mean level.
    pub signal_power_e9: AtomicU64,
    pub signal_frames: AtomicU64,
    /// The tracker's CPR and eviction counters.
    pub tracker: Mutex<tracks::TrackStats>,
}

/// The read-only view of the running daemon.
pub struct Shared {
    pub input: Arc<InputStats>,
    pub ingest: Arc<IngestStats>,
    pub store: Arc<StoreStats>,
    pub metar: Arc<MetarStats>,
    pub recording: Arc<AtomicBool>,
    pub clock_synchronised: Arc<AtomicBool>,
    pub frames: broadcast::Sender<FrameBatch>,
    pub latest_metar: watch::Receiver<Option<MetarRow>>,
    pub clock: Arc<dyn Clock>,
    pub window: Option<Window>,
    pub metar_stale_after_s: u64,
    pub started_unix: f64,
    pub source: String,
}

fn stored_kind(kind: FrameKind) -> StoredKind {
    match kind {
        FrameKind::ModeAc => StoredKind::ModeAc,
        FrameKind::ModeSShort => StoredKind::ModeSShort,
        FrameKind::ModeSLong => StoredKind::ModeSLong,
        FrameKind::UatDownlink => StoredKind::UatDownlink,
        FrameKind::UatUplink => StoredKind::UatUplink,
        FrameKind::Gdl90 => StoredKind::Gdl90,
    }
}

fn framer_for(format: InputFormat) -> Box<dyn Framer + Send + Sync> {
    match format {
        InputFormat::Beast => Box::new(BeastFramer::new()),
        InputFormat::Avr => Box::new(AvrFramer::new()),
        InputFormat::Uat => Box::new(Dump978Framer::new()),
        InputFormat::Gdl90 => Box::new(Gdl90Framer::new()),
    }
}

const DETECT_MIN_FRAMES: u64 = 3;
const DETECT_MAX_BYTES: usize = 64 * 1024;

/// Picks the format whose framer explains most of `sample` (at least 3 frames and more
/// than half of the bytes), or None if no framer does yet.
pub fn detect_format(sample: &[u8]) -> Option<InputFormat> {
    let mut best: Option<(InputFormat, u64)> = None;
    for format in [
        InputFormat::Beast,
        InputFormat::Avr,
        InputFormat::Uat,
        InputFormat::Gdl90,
    ] {
        let mut framer = framer_for(format);
        framer.push_bytes(sample, &mut |_| {});
        let s = framer.stats();
        if s.total_frames() >= DETECT_MIN_FRAMES
            && s.frame_bytes * 2 > sample.len() as u64
            && best.is_none_or(|(_, b)| s.frame_bytes > b)
        {
            best = Some((format, s.frame_bytes));
        }
    }
    best.map(|(f, _)| f)
}

fn add_stats(total: &mut FramerStats, s: &FramerStats) {
    total.bytes = total.bytes.saturating_add(s.bytes);
    total.frame_bytes = total.frame_bytes.saturating_add(s.frame_bytes);
    total.garbage_bytes = total.garbage_bytes.saturating_add(s.garbage_bytes);
    for (t, v) in total.frames.iter_mut().zip(s.frames) {
        *t = t.saturating_add(v);
    }
    total.status = total.status.saturating_add(s.status);
    total.escapes = total.escapes.saturating_add(s.escapes);
    total.unstuffed = total.unstuffed.saturating_add(s.unstuffed);
    total.resyncs = total.resyncs.saturating_add(s.resyncs);
    total.truncated = total.truncated.saturating_add(s.truncated);
    total.bad_fcs = total.bad_fcs.saturating_add(s.bad_fcs);
    total.too_long = total.too_long.saturating_add(s.too_long);
    total.malformed = total.malformed.saturating_add(s.malformed);
}

/// Aircraft the tracker holds at once (a GA field sees tens; 256 leaves room for TIS-B).
const TRACKED_AIRCRAFT: usize = 256;

/// Decodes Mode S, UAT downlink and GDL 90 traffic frames and runs them through
/// `trajair_core::tracks` for fixes and identity changes.
struct TrackStage {
    table: Box<AircraftTable<TRACKED_AIRCRAFT>>,
    options: DecodeOptions,
    last_eviction: f64,
    rssi: std::collections::HashMap<u32, f64>,
}

fn count_position_kind(msg: &modes::Message, stats: &IngestStats) {
    use modes::{es::Me, Body};
    let me = match &msg.body {
        Body::ExtendedSquitter { me, .. } => me,
        Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => me,
        _ => return,
    };
    match me {
        Me::AirbornePosition { .. } => stats.cpr_airborne.fetch_add(1, Ordering::Relaxed),
        Me::SurfacePosition { .. } => stats.cpr_surface.fetch_add(1, Ordering::Relaxed),
        _ => 0,
    };
}

/// dBFS of a frame: dump978's own figure, else the Beast signal byte
/// (`round(sqrt(power) * 255)`, so dBFS = 20 log10(b / 255), as readsb reports it).
fn frame_dbfs(row: &RawFrameRow) -> Option<f64> {
    row.rssi
        .map(f64::from)
        .or_else(|| row.signal.map(|b| 20.0 * (f64::from(b.max(1)) / 255.0).log10()))
}

type Identity = (Option<[u8; 8]>, Option<u8>, Option<u16>);

/// A UAT downlink payload (sent as such, or inside a GDL 90 pass-through report).
fn uat_downlink(payload: &[u8], stats: &IngestStats) -> Option<Decoded> {
    match uat::decode_downlink(payload) {
        Ok(downlink) => {
            let (address, observations) = tracks::observations_from_uat(&downlink);
            Some(Decoded::Direct(address, observations))
        }
        Err(_) => {
            stats.uat_rejected.fetch_add(1, Ordering::Relaxed);
            None
        }
    }
}

/// A frame decoded for the tracker: Mode S goes through CPR pairing, UAT and GDL 90
/// carry their position directly.
enum Decoded {
    ModeS(modes::Message),
    Direct(u32, heapless::Vec<tracks::Observation, 3>),
}

impl TrackStage {
    fn new(receiver: Option<trajair_core::cpr::LatLon>, plausibility: tracks::Plausibility) -> Self {
        Self {
            table: Box::new(AircraftTable::new(TrackerConfig {
                receiver,
                plausibility,
                ..TrackerConfig::default()
            })),
            options: DecodeOptions::default(),
            last_eviction: 0.0,
            rssi: std::collections::HashMap::new(),
        }
    }

    fn identity(&self, address: u32) -> Option<Identity> {
        self.table
            .get(address)
            .map(|a| (a.callsign, a.category, a.squawk))
    }

    /// One stored frame as the tracker takes it; frames that carry no aircraft state
    /// (Mode A/C, uplinks, heartbeats) and frames that do not decode give None, the latter
    /// counted.
    fn decode(&self, row: &RawFrameRow, stats: &IngestStats) -> Option<Decoded> {
        match row.kind {
            StoredKind::ModeSShort | StoredKind::ModeSLong => {
                match modes::decode(&row.bytes, &self.options) {
                    Ok(msg) => {
                        stats.modes_decoded.fetch_add(1, Ordering::Relaxed);
                        count_position_kind(&msg, stats);
                        if msg.crc_fixed_bits > 0 {
                            stats.modes_crc_repaired.fetch_add(1, Ordering::Relaxed);
                        }
                        Some(Decoded::ModeS(msg))
                    }
                    Err(_) => {
                        stats.modes_rejected.fetch_add(1, Ordering::Relaxed);
                        None
                    }
                }
            }
            StoredKind::UatDownlink => uat_downlink(&row.bytes, stats),
            StoredKind::Gdl90 => match gdl90::decode(&row.bytes) {
                Ok(gdl90::Message::TrafficReport(report) | gdl90::Message::OwnshipReport(report)) => {
                    let (address, observations) = tracks::observations_from_gdl90(&report);
                    Some(Decoded::Direct(address, observations))
                }
                Ok(gdl90::Message::UatReport { payload, .. }) => uat_downlink(payload, stats),
                Ok(_) => None,
                Err(_) => {
                    stats.gdl90_rejected.fetch_add(1, Ordering::Relaxed);
                    None
                }
            },
            StoredKind::ModeAc | StoredKind::UatUplink => None,
        }
    }

    fn process(
        &mut self,
        rows: &[RawFrameRow],
        stats: &IngestStats,
        fixes: &mut Vec<FixRow>,
        identities: &mut Vec<IdentityRow>,
        touched: &mut Vec<u32>,
    ) {
        for row in rows {
            let Some(decoded) = self.decode(row, stats) else {
                continue;
            };
            let address = match &decoded {
                Decoded::ModeS(msg) => tracks::modes_address(msg),
                Decoded::Direct(address, _) => *address,
            };
            let before = self.identity(address);
            if self.table.get(address).is_none() {
                stats.aircraft_seen.fetch_add(1, Ordering::Relaxed);
            }
            let fix = match &decoded {
                Decoded::ModeS(msg) => self.table.update_modes(msg, row.rx_time),
                Decoded::Direct(address, observations) => {
                    self.table.update_many(*address, row.rx_time, observations)
                }
            };
            let after = self.identity(address);
            let dbfs = frame_dbfs(row);
            if let Some(dbfs) = dbfs {
                if dbfs > -3.0 {
                    stats.strong_signals.fetch_add(1, Ordering::Relaxed);
                }
                let power = 10f64.powf(dbfs / 10.0);
                stats.signal_power_e9.fetch_add((power * 1e9) as u64, Ordering::Relaxed);
                stats.signal_frames.fetch_add(1, Ordering::Relaxed);
            }
            if after.is_some() {
                if let Some(dbfs) = dbfs {
                    let r = self.rssi.entry(address).or_insert(dbfs);
                    *r = 0.875 * *r + 0.125 * dbfs;
                }
                if !touched.contains(&address) {
                    touched.push(address);
                }
            }
            let (non_icao, icao) = (address & NON_ICAO_FLAG != 0, address & 0xff_ffff);
            if let Some(fix) = fix {
                let aircraft = self.table.get(address);
                fixes.push(FixRow {
                    time: fix.time_s,
                    address: icao,
                    non_icao,
                    lat: fix.lat,
                    lon: fix.lon,
                    alt_baro_ft: fix.alt_baro_ft,
                    alt_geom_ft: fix.alt_geom_ft,
                    gs_kt: fix.gs_kt.map(f64::from),
                    track_deg: fix.track_deg.map(f64::from),
                    vert_rate_fpm: aircraft.and_then(|a| a.baro_rate_fpm.or(a.geom_rate_fpm)),
                    on_ground: fix.on_ground,
                    source_kind: Some(row.kind),
                });
            }
            if let Some((callsign, category, squawk)) = after.filter(|a| Some(*a) != before) {
                identities.push(IdentityRow {
                    time: row.rx_time,
                    address: icao,
                    callsign: callsign
                        .map(|c| String::from_utf8_lossy(&c).trim_end().to_string()),
                    category: category.map(|c| format!("{c:02X}")),
                    squawk: squawk.map(|q| format!("{q:04x}")),
                });
            }
            if row.rx_time - self.last_eviction > 10.0 {
                self.table.evict_silent(row.rx_time);
                self.last_eviction = row.rx_time;
                let table = &self.table;
                self.rssi.retain(|a, _| table.get(*a).is_some());
            }
        }
        if let Ok(mut t) = stats.tracker.lock() {
            *t = *self.table.stats();
        }
        stats.fixes.fetch_add(fixes.len() as u64, Ordering::Relaxed);
        stats
            .identities
            .fetch_add(identities.len() as u64, Ordering::Relaxed);
        stats
            .aircraft
            .store(self.table.len() as u64, Ordering::Relaxed);
    }
}

/// Framing state of one connection.
struct Connection {
    format: Option<InputFormat>,
    framer: Option<Box<dyn Framer + Send + Sync>>,
    sample: Vec<u8>,
    /// Totals of the closed connections; the live framer's are added on top.
    closed: FramerStats,
}

struct Ingest {
    configured: FormatChoice,
    conn: Connection,
    stats: Arc<IngestStats>,
    recording: Arc<AtomicBool>,
    store: mpsc::Sender<StoreCommand>,
    frames: broadcast::Sender<FrameBatch>,
    tracker: TrackStage,
    /// When the event being processed reached this task.
    arrived: std::time::Instant,
}

impl Ingest {
    fn fixed_format(&self) -> Option<InputFormat> {
        match self.configured {
            FormatChoice::Auto => None,
            FormatChoice::Beast => Some(InputFormat::Beast),
            FormatChoice::Avr => Some(InputFormat::Avr),
            FormatChoice::Uat => Some(InputFormat::Uat),
            FormatChoice::Gdl90 => Some(InputFormat::Gdl90),
        }
    }

    fn publish_stats(&self) {
        let mut total = self.conn.closed.clone();
        if let Some(f) = &self.conn.framer {
            add_stats(&mut total, f.stats());
        }
        if let Ok(mut s) = self.stats.framer.lock() {
            *s = total;
        }
    }

    fn end_connection(&mut self, rows: &mut Vec<RawFrameRow>, rx_time: f64) {
        if let (Some(mut framer), Some(format)) = (self.conn.framer.take(), self.conn.format) {
            framer.finish_input(&mut |f| rows.push(row(f, format, rx_time)));
            add_stats(&mut self.conn.closed, framer.stats());
        }
        let undetected = std::mem::take(&mut self.conn.sample).len() as u64;
        self.stats
            .undetected_bytes
            .fetch_add(undetected, Ordering::Relaxed);
        self.conn.format = None;
    }

    fn push(&mut self, bytes: &[u8], rx_time: f64, rows: &mut Vec<RawFrameRow>) {
        if self.conn.framer.is_none() {
            let format = match self.fixed_format() {
                Some(f) => f,
                None => {
                    self.conn.sample.extend_from_slice(bytes);
                    match detect_format(&self.conn.sample) {
                        Some(f) => {
                            tracing::info!(format = ?f, "input format detected");
                            f
                        }
                        None => {
                            if self.conn.sample.len() > DETECT_MAX_BYTES {
                                let n = std::mem::take(&mut self.conn.sample).len();
                                self.stats
                                    .undetected_bytes
                                    .fetch_add(n as u64, Ordering::Relaxed);
                                tracing::warn!(bytes = n, "no input format recognised; discarded");
                            }
                            return;
                        }
                    }
                }
            };
            self.conn.format = Some(format);
            if let Ok(mut f) = self.stats.format.lock() {
                *f = Some(format);
            }
            let mut framer = framer_for(format);
            let sample = std::mem::take(&mut self.conn.sample);
            let input: &[u8] = if sample.is_empty() { bytes } else { &sample };
            framer.push_bytes(input, &mut |f| rows.push(row(f, format, rx_time)));
            self.conn.framer = Some(framer);
            return;
        }
        if let (Some(framer), Some(format)) = (self.conn.framer.as_mut(), self.conn.format) {
            framer.push_bytes(bytes, &mut |f| rows.push(row(f, format, rx_time)));
        }
    }

    async fn event(&self, time: f64, kind: &str, detail: String) {
        let _ = self
            .store
            .send(StoreCommand::Event {
                time,
                kind: kind.into(),
                detail,
            })
            .await;
    }

    async fn deliver(&mut self, mut rows: Vec<RawFrameRow>) -> bool {
        if rows.is_empty() {
            return true;
        }
        let n = rows.len() as u64;
        let (mut fixes, mut identities, mut touched) = (Vec::new(), Vec::new(), Vec::new());
        self.tracker
            .process(&rows, &self.stats, &mut fixes, &mut identities, &mut touched);
        let recording = self.recording.load(Ordering::Relaxed);
        if self.frames.receiver_count() > 0 {
            let aircraft = touched
                .iter()
                .filter_map(|a| {
                    let state = *self.tracker.table.get(*a)?;
                    Some(AircraftUpdate { state, rssi: self.tracker.rssi.get(a).copied() })
                })
                .collect();
            let batch = LiveBatch {
                arrived: self.arrived,
                frames: if recording { rows.clone() } else { std::mem::take(&mut rows) },
                fixes: fixes.clone(),
                aircraft,
            };
            let _ = self.frames.send(Arc::new(batch));
        }
        if recording {
            if self.store.send(StoreCommand::Frames(rows)).await.is_err() {
                return false;
            }
            for fix in fixes {
                if self.store.send(StoreCommand::Fix(fix)).await.is_err() {
                    return false;
                }
            }
            for identity in identities {
                if self.store.send(StoreCommand::Identity(identity)).await.is_err() {
                    return false;
                }
            }
            self.stats.frames_recorded.fetch_add(n, Ordering::Relaxed);
        } else {
            self.stats
                .frames_outside_window
                .fetch_add(n, Ordering::Relaxed);
        }
        true
    }

    async fn run(mut self, mut events: mpsc::Receiver<InputEvent>) {
        while let Some(event) = events.recv().await {
            self.arrived = std::time::Instant::now();
            let mut rows = Vec::new();
            match event {
                InputEvent::Connected { connection, rx_time, source } => {
                    self.event(rx_time, "input_connected", format!("{source}, connection {connection}"))
                        .await;
                }
                InputEvent::Data { rx_time, bytes, .. } => self.push(&bytes, rx_time, &mut rows),
                InputEvent::Disconnected {
                    connection,
                    rx_time,
                    reason,
                } => {
                    self.end_connection(&mut rows, rx_time);
                    self.event(rx_time, "input_lost", format!("connection {connection}: {reason}"))
                        .await;
                }
            }
            self.publish_stats();
            if !self.deliver(rows).await {
                return;
            }
        }
        let mut rows = Vec::new();
        self.end_connection(&mut rows, 0.0);
        self.publish_stats();
        self.deliver(rows).await;
    }
}

fn row(frame: Frame<'_>, format: InputFormat, rx_time: f64) -> RawFrameRow {
    RawFrameRow {
        rx_time,
        format,
        kind: stored_kind(frame.kind),
        device_ticks: frame.timestamp,
        signal: frame.signal,
        rssi: frame.rssi,
        rs_errors: frame.errors,
        bytes: frame.data.to_vec(),
    }
}

/// The counters as one JSON object (status file; issue 7's `/metrics` renders the same).
pub fn status_json(shared: &Shared) -> serde_json::Value {
    use serde_json::json;
    let r = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let now = shared.clock.now_unix();
    let framer = shared.ingest.framer.lock().map(|s| s.clone()).unwrap_or_default();
    let format = shared.ingest.format.lock().ok().and_then(|f| *f);
    let (i, s, m) = (&shared.input, &shared.store, &shared.metar);
    let metar_age = m.age_s(now);
    let next_change = shared
        .window
        .as_ref()
        .map(|w| w.next_change(shared.clock.now()).to_string());
    let frames_by_kind: serde_json::Map<String, serde_json::Value> = FrameKind::ALL
        .iter()
        .map(|k| (k.name().to_string(), json!(framer.count(*k))))
        .collect();
    json!({
        "now": now,
        "uptime_s": now - shared.started_unix,
        "source": shared.source,
        "input": {
            "connected": i.connected.load(Ordering::Relaxed),
            "connects": r(&i.connects),
            "disconnects": r(&i.disconnects),
            "open_failures": r(&i.open_failures),
            "read_errors": r(&i.read_errors),
            "bytes": r(&i.bytes),
            "reads": r(&i.reads),
            "init_bytes_sent": r(&i.init_bytes_sent),
            "format": format,
        },
        "framer": {
            "frames": framer.total_frames(),
            "frames_by_kind": frames_by_kind,
            "bytes": framer.bytes,
            "garbage_bytes": framer.garbage_bytes,
            "resyncs": framer.resyncs,
            "truncated": framer.truncated,
            "bad_fcs": framer.bad_fcs,
            "too_long": framer.too_long,
            "malformed": framer.malformed,
            "status_frames": framer.status,
            "escapes": framer.escapes,
            "undetected_bytes": r(&shared.ingest.undetected_bytes),
        },
        "window": {
            "recording": shared.recording.load(Ordering::Relaxed),
            "clock_synchronised": shared.clock_synchronised.load(Ordering::Relaxed),
            "time_zone": shared.window.as_ref().map(|w| w.zone_name().to_string()),
            "next_change": next_change,
            "frames_recorded": r(&shared.ingest.frames_recorded),
            "frames_outside_window": r(&shared.ingest.frames_outside_window),
        },
        "decode": {
            "modes_decoded": r(&shared.ingest.modes_decoded),
            "modes_crc_repaired": r(&shared.ingest.modes_crc_repaired),
            "modes_rejected": r(&shared.ingest.modes_rejected),
            "uat_rejected": r(&shared.ingest.uat_rejected),
            "gdl90_rejected": r(&shared.ingest.gdl90_rejected),
            "fixes": r(&shared.ingest.fixes),
            "identities": r(&shared.ingest.identities),
            "aircraft": r(&shared.ingest.aircraft),
        },
        "store": {
            "frames_committed": r(&s.frames_committed),
            "fixes_committed": r(&s.fixes_committed),
            "identities_committed": r(&s.identities_committed),
            "metar_committed": r(&s.metar_committed),
            "events_committed": r(&s.events_committed),
            "commits": r(&s.commits),
            "commit_errors": r(&s.commit_errors),
            "rows_dropped_full": r(&s.rows_dropped_full),
            "disk_full": s.disk_full.load(Ordering::Relaxed),
            "disk_full_episodes": r(&s.disk_full_episodes),
            "last_commit_ms": r(&s.last_commit_micros) as f64 / 1000.0,
            "max_commit_ms": r(&s.max_commit_micros) as f64 / 1000.0,
            "rows_deleted_retention": r(&s.rows_deleted_retention),
            "ticks": r(&s.ticks),
        },
        "metar": {
            "fetches": r(&m.fetches),
            "reports_stored": r(&m.reports_stored),
            "unchanged": r(&m.unchanged),
            "http_errors": r(&m.http_errors),
            "timeouts": r(&m.timeouts),
            "transport_errors": r(&m.transport_errors),
            "parse_errors": r(&m.parse_errors),
            "empty_bodies": r(&m.empty_bodies),
            "age_s": metar_age,
            "latest_raw": shared.latest_metar.borrow().as_ref().map(|m| m.raw.clone()),
            "stale": metar_age.is_none_or(|a| a > shared.metar_stale_after_s as f64),
        },
    })
}

/// Writes `value` to `path` atomically (temporary file + rename in the same directory).
fn write_atomically(path: &Path, value: &serde_json::Value) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, serde_json::to_vec_pretty(value).unwrap_or_default())?;
    std::fs::rename(&tmp, path)
}

async fn window_task(
    window: Option<Window>,
    wait_for_sync: bool,
    clock: Arc<dyn Clock>,
    recording: Arc<AtomicBool>,
    synchronised: Arc<AtomicBool>,
    store: mpsc::Sender<StoreCommand>,
) {
    if wait_for_sync {
        let mut waited = 0u64;
        loop {
            match schedule::clock_synchronised() {
                Ok(true) => break,
                Ok(false) => {
                    if waited.is_multiple_of(60) {
                        tracing::warn!(waited_s = waited,
                            "waiting for the system clock to be synchronised before recording");
                    }
                    tokio::time::sleep(Duration::from_secs(5)).await;
                    waited += 5;
                }
                Err(error) => {
                    tracing::warn!(%error, "cannot read the clock sync status; not waiting");
                    break;
                }
            }
        }
        tracing::info!("system clock synchronised");
    }
    synchronised.store(true, Ordering::Relaxed);
    let mut first = true;
    loop {
        let now = clock.now();
        let open = window.as_ref().is_none_or(|w| w.contains(now));
        if first || open != recording.load(Ordering::Relaxed) {
            recording.store(open, Ordering::Relaxed);
            let kind = if open { "window_open" } else { "window_closed" };
            tracing::info!(at = %now, "collection {}", if open { "window open: recording" } else { "window closed: not recording" });
            if !first || open {
                let event = StoreCommand::Event {
                    time: clock.now_unix(),
                    kind: kind.into(),
                    detail: format!("local window change at {now}"),
                };
                if store.send(event).await.is_err() {
                    return;
                }
            }
            if !open && !first && store.send(StoreCommand::Checkpoint).await.is_err() {
                return;
            }
            first = false;
        }
        let sleep = match &window {
            Some(w) => {
                let next = w.next_change(now);
                clock
                    .real_duration(next.duration_since(now))
                    .min(Duration::from_secs(1))
                    .max(Duration::from_millis(5))
            }
            None => Duration::from_secs(1),
        };
        tokio::time::sleep(sleep).await;
    }
}

/// Everything `trajaird run` starts, after the configuration is validated.
pub struct Settings {
    pub config: Config,
    pub window: Window,
    pub clock: Arc<dyn Clock>,
}

/// Runs until SIGTERM / SIGINT, then commits everything and returns.
pub async fn run(settings: Settings) -> anyhow::Result<()> {
    let Settings {
        config,
        window,
        clock,
    } = settings;
    let store = store::spawn_writer(
        StoreSettings {
            path: config.store.path.clone(),
            max_bytes: config.store.max_bytes,
            retention_days: config.store.retention_days,
            max_batch_rows: 50_000,
        },
        4096,
    )?;
    tracing::info!(path = %config.store.path.display(), version = store::schema::current_version(),
        "database open");

    let source = match (&config.input.device, &config.input.tcp) {
        (Some(path), _) => SourceSpec::Serial {
            path: path.clone(),
            baud: config.input.baud,
            hardware_flow: config.input.flow_control == crate::config::FlowChoice::Hardware,
            init: if matches!(config.input.format, FormatChoice::Beast) {
                serial::beast_option_bytes(&config.input.beast_options)
            } else {
                Vec::new()
            },
        },
        (None, Some(address)) => SourceSpec::Tcp {
            address: address.clone(),
        },
        (None, None) => anyhow::bail!("no input configured"),
    };
    let (frames_tx, _) = broadcast::channel(1024);
    let (metar_tx, metar_rx) = watch::channel(None);
    let shared = Arc::new(Shared {
        input: Arc::new(InputStats::default()),
        ingest: Arc::new(IngestStats::default()),
        store: store.stats.clone(),
        metar: Arc::new(MetarStats::default()),
        recording: Arc::new(AtomicBool::new(false)),
        clock_synchronised: Arc::new(AtomicBool::new(false)),
        frames: frames_tx,
        latest_metar: metar_rx,
        clock: clock.clone(),
        window: config.window.enabled.then(|| window.clone()),
        metar_stale_after_s: config.metar.stale_after_s,
        started_unix: clock.now_unix(),
        source: source.describe(),
    });

    let (events_tx, events_rx) = mpsc::channel(1024);
    let mut background = Vec::new();
    background.push(tokio::spawn(serial::run_source(
        source,
        Duration::from_millis(config.input.reopen_min_ms),
        Duration::from_millis(config.input.reopen_max_ms),
        clock.clone(),
        events_tx,
        shared.input.clone(),
    )));
    let ingest = tokio::spawn(
        Ingest {
            configured: config.input.format,
            conn: Connection {
                format: None,
                framer: None,
                sample: Vec::new(),
                closed: FramerStats::default(),
            },
            stats: shared.ingest.clone(),
            recording: shared.recording.clone(),
            store: store.sender.clone(),
            frames: shared.frames.clone(),
            // Receiver-relative CPR only with a configured antenna position (readsb's
            // --lat/--lon); without one, global pairs only.
            tracker: TrackStage::new(config.site.receiver(), config.site.plausibility()),
            arrived: std::time::Instant::now(),
        }
        .run(events_rx),
    );
    background.push(tokio::spawn(window_task(
        shared.window.clone(),
        config.window.wait_for_clock_sync,
        clock.clone(),
        shared.recording.clone(),
        shared.clock_synchronised.clone(),
        store.sender.clone(),
    )));
    if config.metar.enabled {
        background.push(tokio::spawn(metar::poll(
            config.metar.clone(),
            config.site.airport.clone(),
            clock.clone(),
            shared.recording.clone(),
            store.sender.clone(),
            shared.metar.clone(),
            metar_tx,
        )));
    }
    let tick_sender = store.sender.clone();
    let batch = Duration::from_millis(config.store.batch_ms);
    background.push(tokio::spawn(async move {
        let mut interval = tokio::time::interval(batch);
        interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            interval.tick().await;
            if tick_sender.send(StoreCommand::Tick).await.is_err() {
                return;
            }
        }
    }));
    let status_shared = shared.clone();
    let status_file = config.status.file.clone();
    background.push(tokio::spawn(async move {
        let watchdog = sd_notify::watchdog_enabled();
        let mut last_ticks = 0u64;
        let mut interval = tokio::time::interval(Duration::from_millis(500));
        loop {
            interval.tick().await;
            if let Some(path) = &status_file {
                if let Err(error) = write_atomically(path, &status_json(&status_shared)) {
                    tracing::debug!(%error, path = %path.display(), "cannot write the status file");
                }
            }
            // Pet the watchdog only while the writer thread keeps taking ticks: a wedged
            // writer (or runtime) then gets the daemon restarted by systemd.
            let ticks = status_shared.store.ticks.load(Ordering::Relaxed);
            if watchdog.is_some() && ticks != last_ticks {
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
            }
            last_ticks = ticks;
        }
    }));

    if config.serve.enabled {
        // Issue 7: predict loop, HTTP server and Beast output (crate::predict::runner).
        let telemetry = Arc::new(crate::live::Telemetry::with_db_commit_latency(
            store.stats.commit_latency.clone(),
        ));
        background.extend(
            crate::predict::runner::spawn(
                &config.serve,
                shared.clone(),
                store.sender.clone(),
                config.metar.stale_after_s as f64,
                telemetry,
            )
            .await?,
        );
    }

    let _ = sd_notify::notify(&[
        sd_notify::NotifyState::Ready,
        sd_notify::NotifyState::Status(&format!("recording from {}", shared.source)),
    ]);
    tracing::info!(source = %shared.source, "trajaird running");

    let mut terminate = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())?;
    tokio::select! {
        _ = terminate.recv() => tracing::info!("SIGTERM: stopping"),
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT: stopping"),
    }
    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    for task in &background {
        task.abort();
    }
    for task in background {
        let _ = task.await;
    }
    // The source is gone, so the ingest task drains what it has and ends.
    let _ = ingest.await;
    if let Some(path) = &config.status.file {
        let _ = write_atomically(path, &status_json(&shared));
    }
    tokio::task::spawn_blocking(move || store.shutdown()).await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_each_format_from_its_first_bytes() {
        let beast: Vec<u8> = (0..4)
            .flat_map(|_| {
                let mut f = vec![0x1a, b'2', 0, 0, 0, 0, 0, 1, 0x40];
                f.extend_from_slice(&[0x5d, 0x4c, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]);
                f
            })
            .collect();
        assert_eq!(detect_format(&beast), Some(InputFormat::Beast));
        let avr = b"*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n".repeat(2);
        assert_eq!(detect_format(&avr), Some(InputFormat::Avr));
        let uat = b"-00a66ef135445d525a0c0519119021204800;\n".repeat(4);
        assert_eq!(detect_format(&uat), Some(InputFormat::Uat));
        assert_eq!(detect_format(b"hello world, this is not a receiver"), None);
    }

    /// The first airborne position squitter of a KBTP capture alone: a position with the
    /// receiver configured (receiver-relative CPR), none without (global needs a pair).
    #[test]
    fn receiver_position_enables_a_fix_from_one_message() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/captures/7days1-test-139.beast");
        let data = std::fs::read(path).unwrap();
        let mut rows = Vec::new();
        BeastFramer::new().push_bytes(&data, &mut |f| rows.push(row(f, InputFormat::Beast, 1_800_000_000.0)));
        let first_position = rows
            .iter()
            .find(|r| {
                modes::decode(&r.bytes, &DecodeOptions::default()).is_ok_and(|m| {
                    matches!(m.body, modes::Body::ExtendedSquitter { me: modes::es::Me::AirbornePosition { .. }, .. })
                })
            })
            .unwrap()
            .clone();
        let fixes_with = |receiver| {
            let mut stage = TrackStage::new(receiver, TrackerConfig::default().plausibility);
            let (mut fixes, mut ids, mut touched) = (Vec::new(), Vec::new(), Vec::new());
            stage.process(std::slice::from_ref(&first_position), &IngestStats::default(), &mut fixes, &mut ids, &mut touched);
            fixes
        };
        assert!(fixes_with(None).is_empty());
        let kbtp = trajair_core::cpr::LatLon { lat: crate::live::KBTP_RECEIVER_LAT, lon: crate::live::KBTP_RECEIVER_LON };
        let fixes = fixes_with(Some(kbtp));
        assert_eq!(fixes.len(), 1);
        assert!((fixes[0].lat - kbtp.lat).abs() < 0.05 && (fixes[0].lon - kbtp.lon).abs() < 0.05, "{:?}", fixes[0]);
    }

    /// An aircraft heard once and then silent past the eviction timeout counts as a
    /// single-message track (stats.json); one still being heard does not.
    #[test]
    fn silent_single_message_aircraft_are_counted_when_evicted() {
        let frame = |hex: &str, t: f64| RawFrameRow {
            rx_time: t,
            format: InputFormat::Avr,
            kind: StoredKind::ModeSLong,
            device_ticks: None,
            signal: None,
            rssi: None,
            rs_errors: None,
            bytes: (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect(),
        };
        // DF17 identification squitters (pyModeS' examples): 406B90 once, 4840D6 400 s later.
        let rows = vec![frame("8D406B902015A678D4D220AA4BDA", 1000.0), frame("8D4840D6202CC371C32CE0576098", 1400.0)];
        let stats = IngestStats::default();
        let mut stage = TrackStage::new(None, TrackerConfig::default().plausibility);
        let (mut fixes, mut ids, mut touched) = (Vec::new(), Vec::new(), Vec::new());
        stage.process(&rows, &stats, &mut fixes, &mut ids, &mut touched);
        assert_eq!(stats.aircraft_seen.load(Ordering::Relaxed), 2);
        assert_eq!(stats.tracker.lock().unwrap().evicted_single_message, 1);
        assert_eq!(stats.aircraft.load(Ordering::Relaxed), 1, "406B90 evicted, 4840D6 kept");
    }
}
