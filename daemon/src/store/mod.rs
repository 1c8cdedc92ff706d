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
//!
//! Two tiers of raw frames (issue 13, [`chunks`]): frames older than `recent_s` before the
//! newest frame stored are packed into compressed chunks, and when the database passes
//! `budget_bytes` the oldest chunks are deleted (counted and logged; recording goes on).
//! Fixes and predictions past the recent tier are compacted likewise ([`fix_chunks`],
//! [`prediction_chunks`]; predictions keep their points every `prediction_samples_every_s`).
//! All of it runs in the writer's idle time, one bounded transaction per step, only while no
//! command is waiting, so a live commit waits at most one step.
//!
//! Card wear (issue 13, [`periods`]): the recent `raw_frames`, `fixes` and `predictions`
//! are written to one table per period, and compaction moves a mark instead of deleting the
//! rows; a period's table is dropped whole once compacted (the deletes were most of what
//! compaction wrote to the card). The names readers use are views over the period tables.
//!
//! The WAL is bounded: `journal_size_limit` truncates it after a checkpoint that resets it,
//! a passive checkpoint runs every [`WAL_AUTOCHECKPOINT_BYTES`] of WAL (SQLite's auto-checkpoint,
//! run by the writer so that its device writes are counted apart, [`wear`]), and when
//! maintenance has nothing left to do the writer runs `wal_checkpoint(TRUNCATE)` once
//! [`CHECKPOINT_EVERY`] or [`CHECKPOINT_EVERY_COMMITS`] batch commits have passed since the
//! last (it fails harmlessly while a reader holds the WAL). Not more often: a checkpoint
//! writes every page the commits since the last one touched, and the partly filled last
//! pages of each b-tree again each time, in the kernel's 4 KiB pages (a checkpoint every
//! 30 s cost 0.08x the rows in device writes, README "Card wear"). The device writes of
//! commits, compaction, eviction and checkpoints are counted apart ([`wear`]:
//! `trajaird_store_device_write_bytes_total{activity}`).
pub mod alerts;
pub mod chunks;
pub mod fix_chunks;
pub mod periods;
pub mod prediction_chunks;
pub mod predictions;
pub mod query;
pub mod read;
pub mod schema;
pub mod wear;

/// How long commits must succeed after the last `SQLITE_FULL` before the store is back.
pub const FULL_RECOVERY: Duration = Duration::from_secs(60);
/// The idle-time WAL checkpoint runs once this much time or [`CHECKPOINT_EVERY_COMMITS`]
/// batch commits have passed since the last (live, a commit a second: the same; in a replay
/// or an accelerated test, the commits, so they checkpoint as the live writer does).
pub const CHECKPOINT_EVERY: Duration = Duration::from_secs(300);
/// See [`CHECKPOINT_EVERY`].
pub const CHECKPOINT_EVERY_COMMITS: u64 = 300;
/// Page size of a new database (SQLite's default is 4,096; see [`open`]).
pub const PAGE_SIZE: i64 = 1024;
/// WAL between passive checkpoints, 16 MiB (16,384 of the 1 KiB pages of a new database;
/// a database with larger pages checkpoints after as many bytes). Each checkpoint writes the
/// pages the commits since touched into the database file, where (once compaction and the
/// budget have freed pages all over it) a 1 KiB page often shares its 4 KiB kernel page
/// with pages of other tables, so the kernel writes four times the page; fewer, larger
/// checkpoints fill more of each kernel page at once. Measured (README "Card wear"): design-
/// load wear 2.69-2.79x -> 2.25x, ulss7's 3.15-3.51x -> 2.95x; at continuous full rate on
/// an aged file the checkpoints' share moves with timing (3.9-4.9 GB a day with 16,384
/// pages against 4.53 in one run with 4,096), so not the lever there.
pub const WAL_AUTOCHECKPOINT_BYTES: i64 = 16 << 20;
/// `PRAGMA journal_size_limit`: the WAL is truncated to this after a checkpoint resets it.
pub const JOURNAL_SIZE_LIMIT: i64 = 16 << 20;

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rusqlite::{params, Connection, ErrorCode};
use tokio::sync::mpsc;

use crate::records::{FixRow, IdentityRow, MetarRow, PredictionRow, RawFrameRow, ScoreRow};
use crate::stream::StoreCommand;
use crate::telemetry::{Counter, Gauge, Histogram, Registry};
use wear::Activity;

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
    /// Issue 13: chunks written by compaction and the frames they took from `raw_frames`.
    pub chunks_written: Counter,
    pub frames_compacted: Counter,
    /// Chunks (and their frames) deleted because the database passed `store.budget_bytes`.
    pub chunks_evicted: Counter,
    pub frames_evicted: Counter,
    /// Compaction steps that failed (rolled back, their rows kept).
    pub compaction_errors: Counter,
    /// Longest compaction or eviction step, seconds (the most a live batch waited for one).
    pub max_step_s: Gauge,
    /// Time of each compaction or eviction step that did something.
    pub step_latency: Arc<Histogram>,
    /// Pages in use times the page size, after the last step or commit.
    pub db_bytes: Gauge,
    /// The budget in force (0: none).
    pub budget_bytes: Gauge,
    /// Fixes moved into `fix_chunks`, and the chunks written.
    pub fixes_compacted: Counter,
    pub fix_chunks_written: Counter,
    /// Predictions moved into `prediction_chunks`, those of them that kept their points,
    /// and the score rows that moved with them.
    pub predictions_compacted: Counter,
    pub predictions_with_samples: Counter,
    pub scores_compacted: Counter,
    /// `wal_checkpoint(TRUNCATE)` runs in idle time, and those a reader kept from finishing.
    pub checkpoints: Counter,
    pub checkpoints_busy: Counter,
    /// Device writes by what the writer was doing (`store::wear`).
    pub device_writes: wear::DeviceWrites,
    /// `frames_committed` when maintenance last found nothing left to do (`u64::MAX`
    /// before that): once it equals the frames sent, everything committed has been
    /// compacted and evicted as far as it can be. Not a metric: what a test waits on to
    /// know the writer has settled, whatever the machine's speed.
    pub settled_after_frames: Arc<std::sync::atomic::AtomicU64>,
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
            chunks_written: r.counter("trajaird_store_chunks_total", "Compressed frame chunks written by compaction.", Some(("store", "chunks_written"))),
            frames_compacted: r.counter("trajaird_store_frames_compacted_total", "Raw frames moved from rows into compressed chunks.", Some(("store", "frames_compacted"))),
            chunks_evicted: r.counter("trajaird_store_chunks_evicted_total", "Oldest frame chunks deleted because the database passed store.budget_bytes.", Some(("store", "chunks_evicted"))),
            frames_evicted: r.counter("trajaird_store_frames_evicted_total", "Raw frames in the chunks deleted for store.budget_bytes.", Some(("store", "frames_evicted"))),
            compaction_errors: r.counter("trajaird_store_compaction_errors_total", "Compaction steps that failed and were rolled back (rows kept).", Some(("store", "compaction_errors"))),
            max_step_s: r.gauge("trajaird_store_max_step_seconds", "Longest compaction or eviction step.", Some(("store", "max_step_s"))),
            step_latency: r.histogram("trajaird_store_step_seconds", "Time of each compaction or eviction step (one transaction)."),
            db_bytes: r.gauge("trajaird_store_bytes", "Database pages in use, bytes (what store.budget_bytes counts).", Some(("store", "db_bytes"))),
            budget_bytes: r.gauge("trajaird_store_budget_bytes", "store.budget_bytes in force (0: none).", Some(("store", "budget_bytes"))),
            fixes_compacted: r.counter("trajaird_store_fixes_compacted_total", "Fixes moved from rows into compressed per-aircraft minute chunks.", Some(("store", "fixes_compacted"))),
            fix_chunks_written: r.counter("trajaird_store_fix_chunks_total", "Fix chunks written by compaction.", Some(("store", "fix_chunks_written"))),
            predictions_compacted: r.counter("trajaird_store_predictions_compacted_total", "Predictions moved into compressed chunks.", Some(("store", "predictions_compacted"))),
            predictions_with_samples: r.counter("trajaird_store_predictions_compacted_with_samples_total", "Compacted predictions that kept their points (store.prediction_samples_every_s).", Some(("store", "predictions_with_samples"))),
            scores_compacted: r.counter("trajaird_store_scores_compacted_total", "Prediction score rows moved into the prediction chunks.", Some(("store", "scores_compacted"))),
            checkpoints: r.counter("trajaird_store_wal_checkpoints_total", "WAL checkpoints (TRUNCATE) the writer ran in idle time.", Some(("store", "checkpoints"))),
            checkpoints_busy: r.counter("trajaird_store_wal_checkpoints_busy_total", "Idle-time WAL checkpoints that a reader kept from finishing.", Some(("store", "checkpoints_busy"))),
            device_writes: wear::DeviceWrites::register(r),
            settled_after_frames: Arc::new(std::sync::atomic::AtomicU64::new(u64::MAX)),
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
    /// Raw frames older than this many seconds before the newest stored frame are compacted
    /// into chunks; `f64::INFINITY` never compacts.
    pub recent_s: f64,
    /// 0 = no budget; otherwise the oldest chunks are deleted while the database's pages in
    /// use pass this many bytes.
    pub budget_bytes: u64,
    /// Compacted predictions keep their points when their t0 second is a multiple of this
    /// (0: all).
    pub prediction_samples_every_s: u32,
}

impl StoreSettings {
    /// Settings without compaction, budget, cap or retention (tests and tools).
    pub fn plain(path: PathBuf) -> Self {
        StoreSettings { path, max_bytes: 0, retention_days: 0, max_batch_rows: 10_000, recent_s: f64::INFINITY, budget_bytes: 0, prediction_samples_every_s: 10 }
    }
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
    // A new database gets small pages (only possible before its first table and before WAL):
    // each commit rewrites the last, partly filled leaf of every table and index it adds
    // to, so with a commit a second the page size is what each commit writes beyond its rows.
    // Databases written before keep theirs.
    let pages: i64 = conn.pragma_query_value(None, "page_count", |r| r.get(0)).map_err(configure)?;
    if pages == 0 {
        conn.pragma_update(None, "page_size", PAGE_SIZE).map_err(configure)?;
    }
    conn.pragma_update(None, "journal_mode", "WAL").map_err(configure)?;
    conn.pragma_update(None, "synchronous", "NORMAL").map_err(configure)?;
    conn.pragma_update(None, "journal_size_limit", JOURNAL_SIZE_LIMIT).map_err(configure)?;
    // SQLite's passive checkpoint after this many WAL pages (its default is 1,000 pages).
    let page_size: i64 = conn.pragma_query_value(None, "page_size", |r| r.get(0)).map_err(configure)?;
    conn.pragma_update(None, "wal_autocheckpoint", WAL_AUTOCHECKPOINT_BYTES / page_size.max(512)).map_err(configure)?;
    if settings.max_bytes > 0 {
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
    let mut conn = open(&settings)?;
    // Data time, not the wall clock: the tiers follow the frames (replays, injected clocks).
    // (The rows' newest from their spans, store::periods: the view would be scanned whole.)
    let configure = |source| StoreError::Configure { path: settings.path.clone(), source };
    let newest_row = periods::max_time(&conn, &periods::FRAMES).map_err(configure)?;
    let newest_chunk: Option<f64> = conn.query_row("SELECT max(t_end) FROM frame_chunks", [], |r| r.get(0)).map_err(configure)?;
    let newest_frame = newest_row.into_iter().chain(newest_chunk).fold(f64::NEG_INFINITY, f64::max);
    stats.budget_bytes.set_u64(settings.budget_bytes);
    // The WAL hook replaces SQLite's auto-checkpoint (which is itself a WAL hook): it only
    // notes the WAL's pages, and the writer checkpoints when they reach
    // WAL_AUTOCHECKPOINT_BYTES, as SQLite would, measured apart from the commit (wear).
    // (`open` set it from the page size.)
    let wal_checkpoint_pages: i64 = conn.pragma_query_value(None, "wal_autocheckpoint", |r| r.get(0)).map_err(configure)?;
    let wal_pages = Arc::new(std::sync::atomic::AtomicI64::new(0));
    let hook_pages = wal_pages.clone();
    conn.wal_hook(Some(move |_: &mut rusqlite::hooks::Wal, pages: std::ffi::c_int| {
        hook_pages.store(i64::from(pages), Ordering::Relaxed);
        Ok(())
    }))
    .map_err(configure)?;
    let (sender, receiver) = mpsc::channel(queue);
    let writer = Writer {
        newest_frame,
        maintenance_idle: false,
        compaction_paused_until: [None; 3],
        last_checkpoint: None,
        commits_since_checkpoint: 0,
        compaction_turn: 0,
        budget_log: BudgetLog::default(),
        evict_first: false,
        wal_pages,
        wal_checkpoint_pages,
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
    /// Newest rx_time committed: the tiers' "now".
    newest_frame: f64,
    /// Set when a maintenance step found nothing to do; cleared by the next batch commit.
    maintenance_idle: bool,
    /// After a failed compaction step of frames, fixes or predictions, that compaction
    /// waits until then (rows stay rows).
    compaction_paused_until: [Option<Instant>; 3],
    /// The last idle-time WAL checkpoint, and the batch commits since.
    last_checkpoint: Option<Instant>,
    commits_since_checkpoint: u64,
    /// Which compaction (frames, fixes, predictions) [`Writer::compaction_step`] tries first.
    compaction_turn: usize,
    budget_log: BudgetLog,
    /// Whose turn it is in [`Writer::maintenance_step`].
    evict_first: bool,
    /// Pages in the WAL after the last commit (SQLite's WAL hook sets it): the writer runs
    /// SQLite's passive auto-checkpoint itself, so its writes count as checkpoint writes.
    wal_pages: Arc<std::sync::atomic::AtomicI64>,
    /// [`WAL_AUTOCHECKPOINT_BYTES`] in this database's pages.
    wal_checkpoint_pages: i64,
}

/// Eviction is logged at its first chunk and then at most once an hour, with totals.
#[derive(Default)]
struct BudgetLog {
    last: Option<Instant>,
    chunks: u64,
    frames: u64,
    no_chunks_warned: bool,
}

/// How long compaction rests after a failed step.
const COMPACTION_BACKOFF: Duration = Duration::from_secs(600);

fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

impl Writer {
    fn run(mut self, mut receiver: mpsc::Receiver<StoreCommand>) {
        loop {
            // Maintenance only while nothing waits: a command arriving meanwhile waits for
            // at most the one bounded step in progress.
            let command = match receiver.try_recv() {
                Ok(command) => command,
                Err(mpsc::error::TryRecvError::Disconnected) => break,
                Err(mpsc::error::TryRecvError::Empty) => {
                    if !self.maintenance_idle && self.maintenance_step() {
                        continue;
                    }
                    if !self.maintenance_idle {
                        self.idle_checkpoint();
                        self.stats.settled_after_frames.store(self.stats.frames_committed.get(), Ordering::SeqCst);
                    }
                    self.maintenance_idle = true;
                    match receiver.blocking_recv() {
                        Some(command) => command,
                        None => break,
                    }
                }
            };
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
                    let wear = self.stats.device_writes.clone();
                    wear.measure(Activity::Retention, || self.retention());
                }
                StoreCommand::Checkpoint => {
                    self.commit();
                    let wear = self.stats.device_writes.clone();
                    let done = wear.measure(Activity::Checkpoint, || self.conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(())));
                    if let Err(error) = done {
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

    /// Commits what is pending (its device writes counted as the commit's), then runs the
    /// passive checkpoint if the WAL is due one.
    fn commit(&mut self) {
        if self.pending.rows() == 0 {
            return;
        }
        let wear = self.stats.device_writes.clone();
        wear.measure(Activity::Commit, || self.commit_pending());
        self.checkpoint_if_due();
    }

    /// SQLite's auto-checkpoint, run by the writer: a passive checkpoint once the WAL holds
    /// [`WAL_AUTOCHECKPOINT_BYTES`] (what `wal_autocheckpoint` does in its WAL hook, which
    /// the writer's hook replaces, [`spawn_writer`]).
    fn checkpoint_if_due(&mut self) {
        if self.wal_pages.load(Ordering::Relaxed) < self.wal_checkpoint_pages {
            return;
        }
        self.wal_pages.store(0, Ordering::Relaxed);
        let wear = self.stats.device_writes.clone();
        if let Err(error) = wear.measure(Activity::Checkpoint, || self.conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))) {
            tracing::warn!(%error, "passive WAL checkpoint failed");
        }
    }

    fn commit_pending(&mut self) {
        let batch = std::mem::take(&mut self.pending);
        let started = Instant::now();
        match write_batch(&mut self.conn, &batch, periods::period_s(self.settings.recent_s)) {
            Ok(()) => {
                let newest = batch.frames.iter().map(|f| f.rx_time).fold(f64::NEG_INFINITY, f64::max);
                self.newest_frame = self.newest_frame.max(newest);
                self.maintenance_idle = false;
                self.commits_since_checkpoint += 1;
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

    /// One bounded step of compaction or of budget eviction, taking turns while both have
    /// work (compaction frees the most, but eviction must not wait for a backlog to clear).
    /// Returns whether it did something (so the next idle moment tries again).
    fn maintenance_step(&mut self) -> bool {
        let started = Instant::now();
        self.evict_first = !self.evict_first;
        type Step = fn(&mut Writer) -> bool;
        let (first, second): (Step, Step) = if self.evict_first {
            (Writer::eviction_step, Writer::compaction_step)
        } else {
            (Writer::compaction_step, Writer::eviction_step)
        };
        let did = first(self) || second(self);
        self.checkpoint_if_due();
        let secs = started.elapsed().as_secs_f64();
        if did {
            self.stats.step_latency.observe(secs);
            if secs > self.stats.max_step_s.get() {
                self.stats.max_step_s.set(secs);
            }
        }
        did
    }

    /// One step of frame, fix or prediction compaction: the first with work, starting from
    /// the one after the last step's (so a backlog of one kind does not starve the others).
    fn compaction_step(&mut self) -> bool {
        let wear = self.stats.device_writes.clone();
        wear.measure(Activity::Compaction, || self.compact_once())
    }

    fn compact_once(&mut self) -> bool {
        if !self.settings.recent_s.is_finite() {
            return false;
        }
        let cutoff = self.newest_frame - self.settings.recent_s;
        // Predictions also wait for their scoring (120 s after t0) to be stored.
        let scored_cutoff = self.newest_frame - self.settings.recent_s.max(prediction_chunks::SCORED_AFTER_S);
        let every = self.settings.prediction_samples_every_s;
        self.compaction_turn = (self.compaction_turn + 1) % 3;
        for kind in (0..3).map(|k| (k + self.compaction_turn) % 3) {
            if self.compaction_paused_until[kind].is_some_and(|t| Instant::now() < t) {
                continue;
            }
            let s = &self.stats;
            let result = match kind {
                0 => chunks::compact_step(&mut self.conn, cutoff).map(|d| {
                    d.map(|d| {
                        s.chunks_written.fetch_add(d.chunks as u64, Ordering::Relaxed);
                        s.frames_compacted.fetch_add(d.frames as u64, Ordering::Relaxed);
                    })
                }),
                1 => fix_chunks::compact_step(&mut self.conn, cutoff).map(|d| {
                    d.map(|d| {
                        s.fix_chunks_written.fetch_add(d.chunks as u64, Ordering::Relaxed);
                        s.fixes_compacted.fetch_add(d.fixes as u64, Ordering::Relaxed);
                    })
                }),
                _ => prediction_chunks::compact_step(&mut self.conn, scored_cutoff, every).map(|d| {
                    d.map(|d| {
                        s.predictions_compacted.fetch_add(d.predictions as u64, Ordering::Relaxed);
                        s.predictions_with_samples.fetch_add(d.with_samples as u64, Ordering::Relaxed);
                        s.scores_compacted.fetch_add(d.scores as u64, Ordering::Relaxed);
                    })
                }),
            };
            match result {
                Ok(Some(())) => return true,
                Ok(None) => {}
                Err(error) => {
                    let what = ["frame", "fix", "prediction"][kind];
                    self.stats.compaction_errors.fetch_add(1, Ordering::Relaxed);
                    self.compaction_paused_until[kind] = Some(Instant::now() + COMPACTION_BACKOFF);
                    let full = matches!(&error, chunks::CompactError::Sql(e) if is_full(e));
                    if full {
                        tracing::warn!(%error, what, "compaction step refused: the database is full; rows kept, retrying later");
                    } else {
                        tracing::error!(%error, what, "compaction step failed and was rolled back; rows kept, retrying in 10 minutes");
                    }
                }
            }
        }
        false
    }

    /// When maintenance has run dry: `wal_checkpoint(TRUNCATE)`, once [`CHECKPOINT_EVERY`]
    /// or [`CHECKPOINT_EVERY_COMMITS`] commits have passed, so the WAL the commits and steps
    /// grew goes back to zero bytes.
    fn idle_checkpoint(&mut self) {
        let recent = self.last_checkpoint.is_some_and(|t| t.elapsed() < CHECKPOINT_EVERY);
        if recent && self.commits_since_checkpoint < CHECKPOINT_EVERY_COMMITS {
            return;
        }
        self.last_checkpoint = Some(Instant::now());
        self.commits_since_checkpoint = 0;
        // (busy, log frames, checkpointed frames); busy = 1 when a reader kept it from finishing.
        let wear = self.stats.device_writes.clone();
        match wear.measure(Activity::Checkpoint, || self.conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |r| r.get::<_, i64>(0))) {
            Ok(0) => {
                self.stats.checkpoints.fetch_add(1, Ordering::Relaxed);
            }
            Ok(_) => {
                self.stats.checkpoints_busy.fetch_add(1, Ordering::Relaxed);
            }
            Err(error) => tracing::warn!(%error, "idle-time WAL checkpoint failed"),
        }
    }

    fn eviction_step(&mut self) -> bool {
        let wear = self.stats.device_writes.clone();
        wear.measure(Activity::Eviction, || self.evict_once())
    }

    fn evict_once(&mut self) -> bool {
        let used = match chunks::used_bytes(&self.conn) {
            Ok(used) => used,
            Err(error) => {
                tracing::warn!(%error, "cannot read the database size");
                return false;
            }
        };
        self.stats.db_bytes.set_u64(used);
        let budget = self.settings.budget_bytes;
        if budget == 0 || used <= budget {
            self.budget_log.no_chunks_warned = false;
            return false;
        }
        // Compacted rows still in their period tables go before any chunk does.
        let mut dropped = 0;
        for tier in periods::TIERS {
            let tx = match self.conn.unchecked_transaction() {
                Ok(tx) => tx,
                Err(error) => {
                    tracing::warn!(%error, "cannot drop the compacted period tables");
                    break;
                }
            };
            match periods::drop_compacted(&tx, tier).and_then(|n| tx.commit().map(|()| n)) {
                Ok(n) => dropped += n,
                Err(error) => tracing::warn!(%error, tier = tier.name, "dropping compacted period tables failed"),
            }
        }
        if dropped > 0 {
            return true;
        }
        match chunks::evict_oldest(&self.conn, used - budget) {
            Ok(Some(e)) => {
                self.stats.chunks_evicted.fetch_add(e.chunks, Ordering::Relaxed);
                self.stats.frames_evicted.fetch_add(e.frames, Ordering::Relaxed);
                let log = &mut self.budget_log;
                log.chunks += e.chunks;
                log.frames += e.frames;
                if log.last.is_none_or(|t| t.elapsed() >= Duration::from_secs(3600)) {
                    tracing::warn!(
                        used, budget, chunks = log.chunks, frames = log.frames, deleted_up_to = e.up_to,
                        "store.budget_bytes reached: the oldest frame chunks are deleted (totals since the last such line)"
                    );
                    log.last = Some(Instant::now());
                    log.chunks = 0;
                    log.frames = 0;
                }
                true
            }
            Ok(None) => {
                if !self.budget_log.no_chunks_warned {
                    self.budget_log.no_chunks_warned = true;
                    tracing::warn!(used, budget, "store.budget_bytes passed but no frame chunk is left to delete; recording goes on");
                }
                false
            }
            Err(error) => {
                tracing::warn!(%error, "evicting a frame chunk failed");
                false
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
        for tier in periods::TIERS {
            match periods::delete_older(&self.conn, tier, cutoff) {
                Ok(n) => deleted += n as u64,
                Err(error) => tracing::warn!(%error, table = tier.name, "retention delete failed"),
            }
        }
        for (table, column) in [
            ("identities", "time"),
            ("metar", "fetch_time"),
            ("events", "time"),
            ("predictions", "t0"),
            ("prediction_scores", "t0"),
            // A chunk goes once its newest frame is past the retention.
            ("frame_chunks", "t_end"),
            ("fix_chunks", "t_last"),
            ("prediction_chunks", "t_last"),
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

/// Writes one batch in one transaction. Frames go to the newest period table of
/// `raw_frames` ([`periods`]), with ids the writer gives them; when the batch's newest frame
/// is `period_s` past that period's start (and the tier has room), a new period starts in
/// this transaction first.
fn write_batch(conn: &mut Connection, batch: &Pending, period_s: Option<f64>) -> rusqlite::Result<()> {
    let tx = conn.transaction()?;
    if !batch.frames.is_empty() {
        let (oldest, newest) = batch.frames.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), f| (a.min(f.rx_time), b.max(f.rx_time)));
        let (mut next_id, seq) = periods::for_batch(&tx, &periods::FRAMES, period_s, oldest, newest)?;
        let mut insert = tx.prepare_cached(&format!(
            "INSERT INTO {} (id, rx_time, format, kind, device_ticks, signal, rssi, \
             rs_errors, bytes) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
            periods::table(&periods::FRAMES, seq)
        ))?;
        for f in &batch.frames {
            insert.execute(params![
                next_id,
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
            next_id += 1;
        }
        periods::add_span(&tx, &periods::FRAMES, (next_id - batch.frames.len() as i64, next_id - 1), (oldest, newest))?;
    }
    if !batch.fixes.is_empty() {
        let (oldest, newest) = batch.fixes.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), f| (a.min(f.time), b.max(f.time)));
        let (mut next_id, seq) = periods::for_batch(&tx, &periods::FIXES, period_s, oldest, newest)?;
        let mut insert = tx.prepare_cached(&format!(
            "INSERT INTO {} (id, time, address, address_type, lat, lon, alt_baro_ft, \
             alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, source_kind) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13)",
            periods::table(&periods::FIXES, seq)
        ))?;
        for f in &batch.fixes {
            insert.execute(params![
                next_id,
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
            next_id += 1;
        }
        periods::add_span(&tx, &periods::FIXES, (next_id - batch.fixes.len() as i64, next_id - 1), (oldest, newest))?;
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
    if batch.predictions.is_empty() {
        predictions::insert(&tx, &[], &batch.scores)?;
    } else {
        let (oldest, newest) = batch.predictions.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.t0), b.max(p.t0)));
        let (next_id, seq) = periods::for_batch(&tx, &periods::PREDICTIONS, period_s, oldest, newest)?;
        predictions::insert_into(&tx, &periods::table(&periods::PREDICTIONS, seq), Some(next_id), &batch.predictions, &batch.scores)?;
        periods::add_span(&tx, &periods::PREDICTIONS, (next_id, next_id + batch.predictions.len() as i64 - 1), (oldest, newest))?;
    }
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
        StoreSettings { max_bytes, ..StoreSettings::plain(dir.join("t.sqlite")) }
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
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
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
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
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
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Frames of several kinds over `seconds` from `t0`, `per_second` a second; the ids the
    /// writer gives them follow this order.
    fn mixed_frames(t0: f64, seconds: u32, per_second: u32) -> Vec<RawFrameRow> {
        use crate::input_format::InputFormat;
        use trajair_core::framing::FrameKind;
        let df17 = |a: u32| -> Vec<u8> {
            let mut b = vec![0x8d, (a >> 16) as u8, (a >> 8) as u8, a as u8, 0x58, 0x1b, 0x84, 0x5e, 0x1c, 0x42, 0x61];
            let c = trajair_core::modes::crc::checksum(&b);
            b.extend_from_slice(&[(c >> 16) as u8, (c >> 8) as u8, c as u8]);
            b
        };
        let mut out = Vec::new();
        for s in 0..seconds {
            for k in 0..per_second {
                let t = t0 + f64::from(s) + f64::from(k) / f64::from(per_second) + 1e-7 * f64::from(k % 7);
                let i = s * per_second + k;
                let (format, kind, bytes, rssi) = match k % 4 {
                    0 | 1 => (InputFormat::Beast, FrameKind::ModeSLong, df17(0x100000 + i % 5), None),
                    2 => (InputFormat::Beast, FrameKind::ModeAc, vec![0x12, i as u8], None),
                    _ => (InputFormat::Uat, FrameKind::UatDownlink, vec![(i % 3) as u8; 18], Some(-(i as f32) / 7.0)),
                };
                out.push(RawFrameRow {
                    rx_time: t,
                    format,
                    kind,
                    device_ticks: (k % 5 != 0).then_some(u64::from(i) * 40_000),
                    signal: (k % 3 != 0).then_some((i % 256) as u8),
                    rssi,
                    rs_errors: rssi.map(|_| (i % 4) as u8),
                    bytes,
                });
            }
        }
        out
    }

    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let started = Instant::now();
        while !done() {
            assert!(started.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn query_all(path: &Path, address: Option<u32>) -> Result<Vec<Vec<serde_json::Value>>, query::QueryError> {
        let reader = read::Reader::open(path, 1, "frames").unwrap();
        let q = query::Query { table: query::QueryTable::Frames, from: 0.0, to: 1e12, address };
        let mut out = Vec::new();
        reader.query(&q, |r| {
            out.push(r.to_vec());
            Ok(())
        })?;
        Ok(out)
    }

    /// Writes `frames` with the given settings and waits until the writer has nothing left
    /// to compact or evict.
    fn write_and_settle(s: StoreSettings, frames: &[RawFrameRow]) -> StoreCounters {
        let handle = spawn_writer(s, 16, counters()).unwrap();
        for batch in frames.chunks(500) {
            handle.sender.blocking_send(StoreCommand::Frames(batch.to_vec())).unwrap();
            handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        }
        let stats = handle.stats.clone();
        wait_for("the commits", || stats.frames_committed.load(Ordering::Relaxed) == frames.len() as u64);
        // Idle steps run until one finds nothing left after the last commit.
        wait_for("compaction and eviction to settle", || stats.settled_after_frames.load(Ordering::SeqCst) == frames.len() as u64);
        handle.shutdown();
        stats
    }

    #[test]
    fn compaction_keeps_every_frame_and_the_query_output_identical() {
        let dir = temp_dir("compact");
        // 3 hours at 40 frames/s; the last hour stays rows.
        let frames = mixed_frames(1_700_000_000.0, 3 * 3600, 40);
        let rows_only = StoreSettings::plain(dir.join("rows.sqlite"));
        write_and_settle(rows_only, &frames);
        let tiers = StoreSettings { recent_s: 3600.0, ..StoreSettings::plain(dir.join("tiers.sqlite")) };
        let stats = write_and_settle(tiers, &frames);
        let compacted = stats.frames_compacted.load(Ordering::Relaxed);
        // Everything whose 60 s slice ended an hour before the newest frame.
        let newest = frames.iter().map(|f| f.rx_time).fold(0.0, f64::max);
        let old_enough = frames.iter().filter(|f| chunks::slice_start(f.rx_time) + chunks::SLICE_S <= newest - 3600.0).count() as u64;
        assert_eq!(compacted, old_enough);
        assert!(stats.chunks_written.load(Ordering::Relaxed) >= 3 * 120, "a chunk per kind and minute at least");
        let conn = open_read_only(&dir.join("tiers.sqlite")).unwrap();
        let count = |sql: &str| conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap();
        assert_eq!(count("SELECT count(*) FROM raw_frames") as u64, frames.len() as u64 - compacted);
        assert_eq!(count("SELECT sum(count) FROM frame_chunks") as u64, compacted);
        // Periods of 450 s (recent_s / 8): the compacted ones were dropped whole as the
        // writer started new ones; the last hour's (and one compacted since) are left.
        let periods = count("SELECT count(*) FROM tier_periods WHERE tier = 'raw_frames'");
        assert!((8..=11).contains(&periods), "{periods} periods");
        assert_eq!(count("SELECT count(*) FROM sqlite_master WHERE name = 'raw_frames_p0'"), 0, "period 0 was dropped");
        let physical: i64 = periods::periods(&conn, &periods::FRAMES).unwrap().iter().map(|p| count(&format!("SELECT count(*) FROM {}", periods::table(&periods::FRAMES, p.seq)))).sum();
        assert!((physical as u64) < frames.len() as u64 / 2, "the compacted rows went with their tables");
        // A chunk is one kind of one slice: at most the 20 Mode S frames a second of 60 s.
        assert!(count("SELECT max(count) FROM frame_chunks") <= 60 * 20);
        assert_eq!(count("SELECT count(*) FROM frame_chunks WHERE CAST(t_start / 60 AS INT) != CAST(t_end / 60 AS INT)"), 0);
        let before = query_all(&dir.join("rows.sqlite"), None).unwrap();
        let after = query_all(&dir.join("tiers.sqlite"), None).unwrap();
        assert_eq!(before.len(), frames.len());
        assert!(before == after, "the query gives the same records in the same order over both tiers");
        // One aircraft: the chunks of other kinds and addresses are skipped, the rest match.
        let one = query_all(&dir.join("tiers.sqlite"), Some(0x100003)).unwrap();
        assert_eq!(one, query_all(&dir.join("rows.sqlite"), Some(0x100003)).unwrap());
        assert_eq!(one.len(), frames.iter().enumerate().filter(|(i, _)| (*i as u32 % 40) % 4 < 2 && (*i as u32) % 5 == 3).count());
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn hex_query_skips_chunks_without_the_address_and_a_corrupt_chunk_is_a_clear_error() {
        let dir = temp_dir("skip");
        let frames = mixed_frames(1_700_000_000.0, 600, 20);
        let s = StoreSettings { recent_s: 0.0, ..StoreSettings::plain(dir.join("t.sqlite")) };
        write_and_settle(s, &frames);
        let conn = Connection::open(dir.join("t.sqlite")).unwrap();
        // Break the data of every Mode A/C chunk (they hold no address, so --hex never needs them).
        let broken = conn.execute("UPDATE frame_chunks SET data = x'00112233' WHERE kind = 0", []).unwrap();
        assert!(broken >= 9);
        drop(conn);
        let one = query_all(&dir.join("t.sqlite"), Some(0x100001)).unwrap();
        assert!(!one.is_empty(), "frames of the aircraft are read, the broken chunks skipped");
        match query_all(&dir.join("t.sqlite"), None) {
            Err(query::QueryError::Chunk(chunks::ChunkError::Zstd { .. })) => {}
            other => panic!("a corrupt chunk must be a clear error, got {:?}", other.map(|v| v.len())),
        }
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn past_the_budget_the_oldest_chunks_go_first_and_are_counted() {
        let dir = temp_dir("budget");
        let frames = mixed_frames(1_700_000_000.0, 4 * 3600, 40);
        let path = dir.join("t.sqlite");
        // First without a budget, to know the compacted size; then the writer reopens with a
        // budget halfway between the recent rows' size and that.
        let s = StoreSettings { recent_s: 1800.0, ..StoreSettings::plain(path.clone()) };
        write_and_settle(s.clone(), &frames);
        // (Without the compacted rows still waiting for their table's drop: the writer
        // drops those before it evicts, store::periods.)
        let conn = Connection::open(&path).unwrap();
        for tier in periods::TIERS {
            periods::drop_compacted(&conn, tier).unwrap();
        }
        drop(conn);
        let conn = open_read_only(&path).unwrap();
        let full = chunks::used_bytes(&conn).unwrap();
        let chunk_bytes: i64 = conn.query_row("SELECT sum(length(data) + length(addresses)) FROM frame_chunks", [], |r| r.get(0)).unwrap();
        drop(conn);
        let budget = full - chunk_bytes as u64 / 2;
        let stats = write_and_settle(StoreSettings { budget_bytes: budget, ..s }, &[]);
        let evicted_chunks = stats.chunks_evicted.load(Ordering::Relaxed);
        let evicted_frames = stats.frames_evicted.load(Ordering::Relaxed);
        assert!(evicted_chunks > 0, "4 hours do not fit in 3 MB");
        let conn = open_read_only(&path).unwrap();
        assert!(chunks::used_bytes(&conn).unwrap() <= budget);
        let left = query_all(&path, None).unwrap();
        assert_eq!(left.len() as u64 + evicted_frames, frames.len() as u64, "every frame kept or counted as evicted");
        // What is left is the newest part of the record, without holes: the evicted frames
        // were the oldest (a chunk is one kind, so the kinds' boundaries differ by a slice).
        let oldest_left = left.iter().map(|r| r[0].as_f64().unwrap()).fold(f64::INFINITY, f64::min);
        let kept_after: Vec<f64> = frames.iter().map(|f| f.rx_time).filter(|&t| t >= chunks::slice_start(oldest_left) + chunks::SLICE_S).collect();
        let left_times: std::collections::HashSet<u64> = left.iter().map(|r| r[0].as_f64().unwrap().to_bits()).collect();
        assert!(kept_after.iter().all(|t| left_times.contains(&t.to_bits())), "nothing newer than the oldest kept slice is missing");
        let count = |sql: &str| conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap();
        let recent_rows = frames.iter().filter(|f| chunks::slice_start(f.rx_time) + chunks::SLICE_S > frames.last().unwrap().rx_time - 1800.0).count();
        assert_eq!(count("SELECT count(*) FROM raw_frames") as usize, recent_rows, "the budget never touches the recent rows");
        assert_eq!(stats.compaction_errors.load(Ordering::Relaxed), 0);
        // Passed: nothing to look at (a failed test leaves its directory).
        let _ = std::fs::remove_dir_all(&dir);
    }

}
