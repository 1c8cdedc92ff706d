//! The SQLite store: one writer thread owns the only writing `rusqlite::Connection`.
//!
//! Follows reference `daemon.md` section 4: WAL with `synchronous=NORMAL` (every commit
//! survives a crash of the process; a power cut may roll back the last batch or two, never
//! corrupt the file), one transaction per batch (about one a second, driven by a `Tick`
//! from the pipeline), migrations from [`schema`].
//!
//! Disk-full behaviour: a batch that fails with `SQLITE_FULL` is rolled back and its rows
//! are counted in `rows_dropped_full`; the writer says so (log + `disk_full` flag in the
//! status), keeps accepting and retrying, and logs an `events` row once space returns: once
//! commits have gone through for [`FULL_RECOVERY`] after the last refusal (a small batch
//! fits in the free pages of a full file, so one success would make the flag flap).
//! What was committed before stays committed. A size cap (`max_bytes`, SQLite's
//! `max_page_count`) makes "full" happen at a chosen size, which is also how CI tests it.
//! Retention: rows older than `retention_days` are deleted once an hour.
pub mod alerts;
pub mod predictions;
pub mod query;
pub mod read;
pub mod schema;

/// How long commits must succeed after the last `SQLITE_FULL` before the store is back.
pub const FULL_RECOVERY: Duration = Duration::from_secs(60);

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rusqlite::{params, Connection, ErrorCode};
use tokio::sync::mpsc;

use crate::records::{FixRow, IdentityRow, MetarRow, PredictionRow, RawFrameRow, ScoreRow};
use crate::stream::StoreCommand;
use crate::telemetry::{Counter, Gauge, Histogram, Registry};

/// Writer counters, registered in the daemon's registry.
#[derive(Debug, Clone)]
pub struct StoreCounters {
    pub frames_committed: Counter,
    pub fixes_committed: Counter,
    pub identities_committed: Counter,
    pub metar_committed: Counter,
    pub events_committed: Counter,
    pub predictions_committed: Counter,
    pub commits: Counter,
    pub commit_errors: Counter,
    pub rows_dropped_full: Counter,
    pub disk_full_episodes: Counter,
    pub disk_full: Gauge,
    pub last_commit_s: Gauge,
    pub max_commit_s: Gauge,
    pub rows_deleted_retention: Counter,
    /// Ticks taken: proves the writer thread is alive (the watchdog watches it).
    pub ticks: Counter,
    /// Time of each transaction (`trajaird_db_commit_seconds`).
    pub commit_latency: Arc<Histogram>,
    /// Commands waiting for the writer.
    pub queue_depth: Gauge,
}

impl StoreCounters {
    pub fn register(r: &Registry) -> Self {
        StoreCounters {
            frames_committed: r.counter("trajaird_store_frames_total", "Raw frames committed to the database.", Some(("store", "frames_committed"))),
            fixes_committed: r.counter("trajaird_store_fixes_total", "Fixes committed.", Some(("store", "fixes_committed"))),
            identities_committed: r.counter("trajaird_store_identities_total", "Identity rows committed.", Some(("store", "identities_committed"))),
            metar_committed: r.counter("trajaird_store_metar_total", "METAR rows committed.", Some(("store", "metar_committed"))),
            events_committed: r.counter("trajaird_store_events_total", "Event rows committed.", Some(("store", "events_committed"))),
            predictions_committed: r.counter("trajaird_store_predictions_total", "Prediction rows committed.", Some(("store", "predictions_committed"))),
            commits: r.counter("trajaird_db_commits_total", "Store transactions committed.", Some(("store", "commits"))),
            commit_errors: r.counter("trajaird_db_commit_errors_total", "Store transactions that failed (full disk or another error).", Some(("store", "commit_errors"))),
            rows_dropped_full: r.counter("trajaird_rows_dropped_total", "Rows dropped because the disk or store.max_bytes was full.", Some(("store", "rows_dropped_full"))),
            disk_full_episodes: r.counter("trajaird_disk_full_episodes_total", "Times the store became full.", Some(("store", "disk_full_episodes"))),
            disk_full: r.gauge_flag("trajaird_store_disk_full", "1 while the store refuses rows because the disk or store.max_bytes is full.", Some(("store", "disk_full"))),
            last_commit_s: r.gauge("trajaird_db_last_commit_seconds", "Duration of the last store transaction.", Some(("store", "last_commit_s"))),
            max_commit_s: r.gauge("trajaird_db_max_commit_seconds", "Longest store transaction so far.", Some(("store", "max_commit_s"))),
            rows_deleted_retention: r.counter("trajaird_rows_deleted_retention_total", "Rows deleted by store.retention_days.", Some(("store", "rows_deleted_retention"))),
            ticks: r.counter("trajaird_store_ticks_total", "Batch ticks the writer took.", Some(("store", "ticks"))),
            commit_latency: r.histogram("trajaird_db_commit_seconds", "Store transaction commit time."),
            queue_depth: r.gauge_with("trajaird_queue_depth", "Items waiting in each internal queue.", &[("queue", "store")], Some(("store", "queue_depth"))),
        }
    }
}

/// Writer settings.
#[derive(Clone, Debug)]
pub struct StoreSettings {
    pub path: PathBuf,
    /// 0 = no cap; otherwise the database may not grow past this many bytes.
    pub max_bytes: u64,
    /// 0 = keep everything.
    pub retention_days: u32,
    /// Commit early when this many rows are pending (bounds memory at 3 Mbaud).
    pub max_batch_rows: usize,
}

/// Errors opening the store (at start-up, before the daemon reports ready).
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cannot create the database directory {path}: {source}")]
    Directory { path: PathBuf, source: std::io::Error },
    #[error("cannot open the database {path}: {source}")]
    Open { path: PathBuf, source: rusqlite::Error },
    #[error("cannot configure the database {path}: {source}")]
    Configure { path: PathBuf, source: rusqlite::Error },
    #[error(transparent)]
    Migration(#[from] schema::MigrationError),
}

/// Opens (creating if needed) and migrates the database: WAL, synchronous=NORMAL, size cap.
pub fn open(settings: &StoreSettings) -> Result<Connection, StoreError> {
    let path = &settings.path;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| StoreError::Directory {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let mut conn = Connection::open(path).map_err(|source| StoreError::Open {
        path: path.clone(),
        source,
    })?;
    let configure = |source| StoreError::Configure {
        path: path.clone(),
        source,
    };
    conn.pragma_update(None, "journal_mode", "WAL").map_err(configure)?;
    conn.pragma_update(None, "synchronous", "NORMAL").map_err(configure)?;
    if settings.max_bytes > 0 {
        let page_size: i64 = conn
            .pragma_query_value(None, "page_size", |r| r.get(0))
            .map_err(configure)?;
        let pages = (settings.max_bytes / page_size.max(512) as u64).max(1) as i64;
        conn.pragma_update(None, "max_page_count", pages).map_err(configure)?;
    }
    schema::migrate(&mut conn)?;
    Ok(conn)
}

/// Handle to the running writer thread.
pub struct StoreHandle {
    pub sender: mpsc::Sender<StoreCommand>,
    pub stats: StoreCounters,
    thread: std::thread::JoinHandle<()>,
}

impl StoreHandle {
    /// Closes the channel and waits until the writer has committed everything sent.
    pub fn shutdown(self) {
        drop(self.sender);
        if self.thread.join().is_err() {
            tracing::error!("the database writer thread panicked");
        }
    }
}

/// Opens the database and starts the writer thread. `queue` bounds the commands in flight.
pub fn spawn_writer(settings: StoreSettings, queue: usize, stats: StoreCounters) -> Result<StoreHandle, StoreError> {
    let conn = open(&settings)?;
    let (sender, receiver) = mpsc::channel(queue);
    let writer = Writer {
        conn,
        settings,
        stats: stats.clone(),
        pending: Pending::default(),
        last_retention: None,
        full_since: None,
        last_full_failure: None,
        dropped_at_full_start: 0,
    };
    let thread = std::thread::Builder::new()
        .name("db-writer".into())
        .spawn(move || writer.run(receiver))
        .map_err(|source| StoreError::Directory {
            path: PathBuf::from("<writer thread>"),
            source,
        })?;
    Ok(StoreHandle {
        sender,
        stats,
        thread,
    })
}

#[derive(Default)]
struct Pending {
    frames: Vec<RawFrameRow>,
    fixes: Vec<FixRow>,
    identities: Vec<IdentityRow>,
    metar: Vec<MetarRow>,
    events: Vec<(f64, String, String)>,
    sites: Vec<(f64, String)>,
    predictions: Vec<PredictionRow>,
    scores: Vec<ScoreRow>,
    alerts: Vec<crate::alerts::live::AlertRow>,
    acas: Vec<crate::records::AcasRaRow>,
}

impl Pending {
    fn rows(&self) -> usize {
        self.frames.len()
            + self.fixes.len()
            + self.identities.len()
            + self.metar.len()
            + self.events.len()
            + self.sites.len()
            + self.predictions.len()
            + self.scores.len()
            + self.alerts.len()
            + self.acas.len()
    }
}

struct Writer {
    conn: Connection,
    settings: StoreSettings,
    stats: StoreCounters,
    pending: Pending,
    last_retention: Option<Instant>,
    full_since: Option<f64>,
    /// The last commit refused as full (monotonic): recovery waits [`FULL_RECOVERY`] after it.
    last_full_failure: Option<Instant>,
    dropped_at_full_start: u64,
}

fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

impl Writer {
    fn run(mut self, mut receiver: mpsc::Receiver<StoreCommand>) {
        while let Some(command) = receiver.blocking_recv() {
            self.stats.queue_depth.set_u64(receiver.len() as u64);
            match command {
                StoreCommand::Frames(rows) => self.pending.frames.extend(rows),
                StoreCommand::Fix(row) => self.pending.fixes.push(row),
                StoreCommand::Identity(row) => self.pending.identities.push(row),
                StoreCommand::Metar(row) => self.pending.metar.push(row),
                StoreCommand::Predictions(p, s) => {
                    self.pending.predictions.extend(p);
                    self.pending.scores.extend(s);
                }
                StoreCommand::Alerts(rows) => self.pending.alerts.extend(rows),
                StoreCommand::AcasRa(rows) => self.pending.acas.extend(rows),
                StoreCommand::Event { time, kind, detail } => {
                    self.pending.events.push((time, kind, detail))
                }
                StoreCommand::Site { since, description } => self.pending.sites.push((since, description)),
                StoreCommand::Tick => {
                    self.stats.ticks.fetch_add(1, Ordering::Relaxed);
                    self.commit();
                    self.retention();
                }
                StoreCommand::Checkpoint => {
                    self.commit();
                    if let Err(error) = self
                        .conn
                        .query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(()))
                    {
                        tracing::warn!(%error, "WAL checkpoint failed");
                    }
                }
            }
            if self.pending.rows() >= self.settings.max_batch_rows {
                self.commit();
            }
        }
        self.commit();
        tracing::info!(
            frames = self.stats.frames_committed.load(Ordering::Relaxed),
            "database writer stopped, everything received is committed"
        );
    }

    fn commit(&mut self) {
        if self.pending.rows() == 0 {
            return;
        }
        let batch = std::mem::take(&mut self.pending);
        let started = Instant::now();
        match write_batch(&mut self.conn, &batch) {
            Ok(()) => {
                let micros = started.elapsed().as_micros() as u64;
                let s = &self.stats;
                s.frames_committed
                    .fetch_add(batch.frames.len() as u64, Ordering::Relaxed);
                s.fixes_committed
                    .fetch_add(batch.fixes.len() as u64, Ordering::Relaxed);
                s.identities_committed
                    .fetch_add(batch.identities.len() as u64, Ordering::Relaxed);
                s.metar_committed
                    .fetch_add(batch.metar.len() as u64, Ordering::Relaxed);
                s.events_committed
                    .fetch_add(batch.events.len() as u64, Ordering::Relaxed);
                s.predictions_committed
                    .fetch_add(batch.predictions.len() as u64, Ordering::Relaxed);
                s.commit_latency.observe_duration(started.elapsed());
                s.commits.fetch_add(1, Ordering::Relaxed);
                let secs = micros as f64 / 1e6;
                s.last_commit_s.set(secs);
                if secs > s.max_commit_s.get() {
                    s.max_commit_s.set(secs);
                }
                // A small batch can fit in the pages a full database still has free, so
                // one success says little: the store is back once commits have gone
                // through for FULL_RECOVERY since the last refusal (no flapping flag).
                let settled = self.last_full_failure.is_some_and(|t| t.elapsed() >= FULL_RECOVERY);
                if settled {
                    if let Some(since) = self.full_since.take() {
                        self.last_full_failure = None;
                        self.recovered_from_full(since);
                    }
                }
            }
            Err(error) => {
                let rows = batch.rows() as u64;
                self.stats.commit_errors.fetch_add(1, Ordering::Relaxed);
                self.stats.rows_dropped_full.fetch_add(
                    if is_full(&error) { rows } else { 0 },
                    Ordering::Relaxed,
                );
                if is_full(&error) {
                    self.last_full_failure = Some(Instant::now());
                    if self.full_since.is_none() {
                        self.full_since = Some(now_unix());
                        self.dropped_at_full_start =
                            self.stats.rows_dropped_full.load(Ordering::Relaxed) - rows;
                        self.stats.disk_full.set_bool(true);
                        self.stats.disk_full_episodes.fetch_add(1, Ordering::Relaxed);
                        tracing::error!(
                            %error, rows,
                            "database is full: new rows are dropped and counted until space \
                             returns; everything committed before is kept"
                        );
                    }
                } else {
                    // Not a full disk: keep the rows and try again at the next tick, so a
                    // transient error (busy, I/O hiccup) loses nothing.
                    tracing::error!(%error, rows, "database commit failed, will retry");
                    self.pending = batch;
                }
            }
        }
    }

    fn recovered_from_full(&mut self, since: f64) {
        self.stats.disk_full.set_bool(false);
        let dropped =
            self.stats.rows_dropped_full.load(Ordering::Relaxed) - self.dropped_at_full_start;
        let detail = format!("database was full from {since:.3}; {dropped} rows dropped");
        tracing::warn!("{detail}; recording again");
        self.pending
            .events
            .push((now_unix(), "disk_full_recovered".into(), detail));
    }

    fn retention(&mut self) {
        let days = self.settings.retention_days;
        if days == 0 || self.last_retention.is_some_and(|t| t.elapsed() < Duration::from_secs(3600)) {
            return;
        }
        self.last_retention = Some(Instant::now());
        let cutoff = now_unix() - f64::from(days) * 86_400.0;
        let mut deleted = 0u64;
        for (table, column) in [
            ("raw_frames", "rx_time"),
            ("fixes", "time"),
            ("identities", "time"),
            ("metar", "fetch_time"),
            ("events", "time"),
            ("predictions", "t0"),
            ("prediction_scores", "t0"),
            ("alerts", "opened_time"),
            ("acas_ra", "time"),
        ] {
            match self
                .conn
                .execute(&format!("DELETE FROM {table} WHERE {column} < ?1"), [cutoff])
            {
                Ok(n) => deleted += n as u64,
                Err(error) => tracing::warn!(%error, table, "retention delete failed"),
            }
        }
        if deleted > 0 {
            self.stats
                .rows_deleted_retention
                .fetch_add(deleted, Ordering::Relaxed);
            tracing::info!(deleted, days, "retention: old rows deleted");
        }
    }
}

fn is_full(error: &rusqlite::Error) -> bool {
    error.sqlite_error_code() == Some(ErrorCode::DiskFull)
}

fn write_batch(conn: &mut Connection, batch: &Pending) -> rusqlite::Result<()> {
    let tx = conn.transaction()?;
    {
        let mut insert = tx.prepare_cached(
            "INSERT INTO raw_frames (rx_time, format, kind, device_ticks, signal, rssi, \
             rs_errors, bytes) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
        )?;
        for f in &batch.frames {
            insert.execute(params![
                f.rx_time,
                f.format as i64,
                f.kind.index() as i64,
                // 12 MHz ticks since 1970 fit in i64 until the year 26,000.
                f.device_ticks.map(|t| t as i64),
                f.signal,
                f.rssi,
                f.rs_errors,
                f.bytes
            ])?;
        }
    }
    {
        let mut insert = tx.prepare_cached(
            "INSERT INTO fixes (time, address, address_type, lat, lon, alt_baro_ft, \
             alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, source_kind) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)",
        )?;
        for f in &batch.fixes {
            insert.execute(params![
                f.time,
                f.address,
                f.non_icao as i64,
                f.lat,
                f.lon,
                f.alt_baro_ft,
                f.alt_geom_ft,
                f.gs_kt,
                f.track_deg,
                f.vert_rate_fpm,
                f.on_ground as i64,
                f.source_kind.map(|k| k.index() as i64)
            ])?;
        }
    }
    {
        let mut insert = tx.prepare_cached(
            "INSERT INTO identities (time, address, callsign, category, squawk) \
             VALUES (?1, ?2, ?3, ?4, ?5)",
        )?;
        for i in &batch.identities {
            insert.execute(params![i.time, i.address, i.callsign, i.category, i.squawk])?;
        }
    }
    {
        let mut insert = tx.prepare_cached(
            "INSERT INTO metar (fetch_time, station, raw, parse_ok, parse_error, obs_time, \
             wind_dir_deg, wind_speed_kt, wind_gust_kt, wind_variable) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
        )?;
        for m in &batch.metar {
            insert.execute(params![
                m.fetch_time,
                m.station,
                m.raw,
                m.parse_error.is_none() as i64,
                m.parse_error,
                m.obs_time,
                m.wind_dir_deg,
                m.wind_speed_kt,
                m.wind_gust_kt,
                m.wind_variable as i64
            ])?;
        }
    }
    {
        let mut insert =
            tx.prepare_cached("INSERT INTO events (time, kind, detail) VALUES (?1, ?2, ?3)")?;
        for (time, kind, detail) in &batch.events {
            insert.execute(params![time, kind, detail])?;
        }
    }
    {
        let mut insert = tx.prepare_cached("INSERT INTO sites (since, description) VALUES (?1, ?2)")?;
        for (since, description) in &batch.sites {
            insert.execute(params![since, description])?;
        }
    }
    predictions::insert(&tx, &batch.predictions, &batch.scores)?;
    alerts::upsert(&tx, &batch.alerts)?;
    alerts::insert_acas(&tx, &batch.acas)?;
    tx.commit()
}

/// Opens a database read-only.
#[cfg(test)]
pub fn open_read_only(path: &std::path::Path) -> rusqlite::Result<Connection> {
    Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
}

#[cfg(test)]
mod tests {
    fn counters() -> StoreCounters {
        StoreCounters::register(&Registry::new())
    }

    use super::*;
    use std::path::Path;

    fn frame(i: u32) -> RawFrameRow {
        RawFrameRow {
            rx_time: 1_700_000_000.0 + f64::from(i),
            format: crate::input_format::InputFormat::Beast,
            kind: trajair_core::framing::FrameKind::ModeSLong,
            device_ticks: Some(u64::from(i) * 12_000_000),
            signal: Some(0x40),
            rssi: None,
            rs_errors: None,
            bytes: vec![0x8d; 14],
        }
    }

    fn settings(dir: &Path, max_bytes: u64) -> StoreSettings {
        StoreSettings {
            path: dir.join("t.sqlite"),
            max_bytes,
            retention_days: 0,
            max_batch_rows: 10_000,
        }
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("trajaird-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn frames_round_trip_with_their_bytes() {
        let dir = temp_dir("roundtrip");
        let handle = spawn_writer(settings(&dir, 0), 16, counters()).unwrap();
        let rows: Vec<_> = (0..500).map(frame).collect();
        handle.sender.blocking_send(StoreCommand::Frames(rows.clone())).unwrap();
        let stats = handle.stats.clone();
        handle.shutdown();
        assert_eq!(stats.frames_committed.load(Ordering::Relaxed), 500);
        let conn = open_read_only(&dir.join("t.sqlite")).unwrap();
        let mut stmt = conn
            .prepare("SELECT rx_time, device_ticks, signal, bytes FROM raw_frames ORDER BY id")
            .unwrap();
        let got: Vec<(f64, i64, u8, Vec<u8>)> = stmt
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(got.len(), 500);
        for (row, sent) in got.iter().zip(&rows) {
            assert_eq!(row.0, sent.rx_time);
            assert_eq!(row.1 as u64, sent.device_ticks.unwrap());
            assert_eq!(row.3, sent.bytes);
        }
        let mode: String = conn
            .query_row("PRAGMA journal_mode", [], |r| r.get(0))
            .unwrap();
        assert_eq!(mode, "wal");
    }

    #[test]
    fn full_database_drops_and_counts_new_rows_but_keeps_committed_ones() {
        let dir = temp_dir("full");
        let handle = spawn_writer(settings(&dir, 256 * 1024), 16, counters()).unwrap();
        // First batch fits and is committed.
        handle
            .sender
            .blocking_send(StoreCommand::Frames((0..100).map(frame).collect()))
            .unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        // Then far more than the cap.
        for chunk in 0..20 {
            handle
                .sender
                .blocking_send(StoreCommand::Frames(
                    (chunk * 1000..chunk * 1000 + 1000).map(frame).collect(),
                ))
                .unwrap();
            handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        }
        let stats = handle.stats.clone();
        handle.shutdown();
        let committed = stats.frames_committed.load(Ordering::Relaxed);
        let dropped = stats.rows_dropped_full.load(Ordering::Relaxed);
        assert!(committed >= 100, "the first batch was committed");
        assert!(dropped > 0, "the cap was hit");
        assert!(stats.disk_full.get_bool());
        assert_eq!(committed + dropped, 100 + 20_000, "every row committed or counted");
        let conn = open_read_only(&dir.join("t.sqlite")).unwrap();
        let n: i64 = conn
            .query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0))
            .unwrap();
        assert_eq!(n as u64, committed);
        let ok: String = conn
            .query_row("PRAGMA integrity_check", [], |r| r.get(0))
            .unwrap();
        assert_eq!(ok, "ok");
    }

    #[test]
    fn retention_deletes_rows_older_than_the_configured_days_and_counts_them() {
        let dir = temp_dir("retention");
        let mut s = settings(&dir, 0);
        s.retention_days = 7;
        let handle = spawn_writer(s, 16, counters()).unwrap();
        let now = now_unix();
        let at = |age_days: f64, i: u32| RawFrameRow { rx_time: now - age_days * 86_400.0, ..frame(i) };
        // 3 rows 8 days old, 2 just under 7 days, 4 fresh; one old fix, one fresh.
        let rows = vec![at(8.0, 0), at(8.0, 1), at(8.0, 2), at(6.99, 3), at(6.99, 4), at(0.0, 5), at(0.0, 6), at(0.0, 7), at(0.0, 8)];
        handle.sender.blocking_send(StoreCommand::Frames(rows)).unwrap();
        for (age, address) in [(8.0, 1u32), (0.0, 2)] {
            let fix = FixRow {
                time: now - age * 86_400.0,
                address,
                non_icao: false,
                lat: 40.78,
                lon: -79.95,
                alt_baro_ft: Some(1500),
                alt_geom_ft: None,
                gs_kt: None,
                track_deg: None,
                vert_rate_fpm: None,
                on_ground: false,
                source_kind: None,
            };
            handle.sender.blocking_send(StoreCommand::Fix(fix)).unwrap();
        }
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        let stats = handle.stats.clone();
        handle.shutdown();
        assert_eq!(stats.rows_deleted_retention.load(Ordering::Relaxed), 4, "3 frames + 1 fix");
        let conn = open_read_only(&dir.join("t.sqlite")).unwrap();
        let count = |sql: &str| conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap();
        assert_eq!(count("SELECT count(*) FROM raw_frames"), 6);
        assert_eq!(count("SELECT min(rx_time) >= strftime('%s','now') - 7 * 86400 FROM raw_frames"), 1);
        assert_eq!(count("SELECT count(*) FROM fixes"), 1);
        assert_eq!(count("SELECT address FROM fixes"), 2);
    }
}
