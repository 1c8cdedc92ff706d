//! `trajaird run` as tokio tasks joined by channels, one owner per resource: the task wiring
//! of the daemon (its top layer), behind [`run`]`(settings, shutdown)` as mini-redis's
//! `server::run(listener, shutdown)` is behind its binary.
//!
//! ```text
//!  source (serial / TCP) --InputEvent--> ingest --StoreCommand--------------> store writer
//!   owns the port, stamps     owns framers and     ^    ^                      (a thread, the
//!   reads, watermarks         the tracker          |    |                      only writer)
//!                              | broadcast LiveBatch|    |
//!                              v                    |    |
//!                    predict task (LivePipeline) ---+    |
//!                     | watch Snapshot   | BeastHub      |
//!                     v                  v               |
//!                    HTTP server      Beast clients      |
//!  metar task --------------------------------------------+  (watch MetarRow -> predict)
//!  window task: owns the schedule, flips `recording`, checkpoints at each close
//!  tick task: one `Tick` per batch period (one transaction a second)
//!  status task: writes status.json, pets the systemd watchdog
//! ```
//!
//! Shutdown ([`run`]'s `shutdown` future, SIGTERM/SIGINT for the binary): the source stops
//! reading; the ingest task delivers everything read; the predict task takes the last
//! batches (the ticks their watermarks pass) and stores their predictions; the HTTP server
//! closes gracefully and the Beast clients are closed; the store commits all of it; within
//! [`SHUTDOWN_LIMIT`].
//!
//! Layer: top (wiring). Only `commands` and `main` are above it.
use std::future::Future;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::{broadcast, mpsc, watch};
use trajair_core::framing::FrameKind;

use crate::beast_out::{self, BeastCounters, BeastHub};
use crate::config::{Config, ServeConfig};
use crate::http::{self, AppState, SiteInfo};
use crate::ingest::{Ingest, IngestCounters, IngestState};
use crate::live::{self, Health, HealthSource};
use crate::metar::{self, MetarCounters};
use crate::predict::model::{ConstantVelocity, Int8Predictor, Predictor};
use crate::predict::{LivePipeline, PredictConfig, PredictCounters, WindReport};
use crate::records::MetarRow;
use crate::schedule::{self, Clock, Window};
use crate::serial::{self, InputCounters, SourceSpec};
use crate::store::{self, StoreCounters, StoreSettings};
use crate::stream::{FrameBatch, StoreCommand};
use crate::telemetry::{Gauge, Registry};

/// Longest a shutdown waits for the tasks to finish before it aborts the rest.
pub const SHUTDOWN_LIMIT: Duration = Duration::from_secs(10);

/// Everything `trajaird run` starts, after the configuration is validated.
pub struct Settings {
    pub config: Config,
    pub window: Window,
    /// Where the box is (validated from `[site]`).
    pub site: crate::site::Site,
    pub clock: Arc<dyn Clock>,
    /// The model, loaded and checked before anything else was opened (None: record only).
    pub predictor: Option<Box<dyn Predictor>>,
}

/// The predictor `[serve]` names: the compiled-in model, a model file (size, magic,
/// layout and CRC checked), or the constant-velocity baseline.
pub fn load_predictor(config: &ServeConfig) -> anyhow::Result<Box<dyn Predictor>> {
    match &config.model {
        None => Ok(Box::new(Int8Predictor::default_model().map_err(|e| anyhow::anyhow!("compiled-in model: {e}"))?)),
        Some(p) if p.as_os_str() == "constant-velocity" => Ok(Box::new(ConstantVelocity)),
        Some(p) => Ok(Box::new(Int8Predictor::from_file(p)?)),
    }
}

/// The box's health from the input's and the store's own counters.
struct HealthProbe {
    clock: Arc<dyn Clock>,
    input: InputCounters,
    disk_full: Gauge,
    started_unix: f64,
    lost_after_s: f64,
}

impl HealthSource for HealthProbe {
    fn health(&self) -> Health {
        Health::assess(
            self.clock.now_unix(),
            self.started_unix,
            self.input.last_read_unix(),
            self.input.connected.get_bool(),
            self.disk_full.get_bool(),
            self.lost_after_s,
        )
    }
}

/// What the status view reads besides the registry.
struct StatusView {
    registry: Arc<Registry>,
    clock: Arc<dyn Clock>,
    window: Option<Window>,
    clock_synchronised: Arc<AtomicBool>,
    ingest: Arc<IngestState>,
    metar: MetarCounters,
    latest_metar: watch::Receiver<Option<MetarRow>>,
    metar_stale_after_s: f64,
    health: Arc<HealthProbe>,
    started_unix: f64,
    source: String,
}

impl StatusView {
    /// status.json: the registry's groups, plus what is not a number.
    fn json(&self) -> serde_json::Value {
        let now = self.clock.now_unix();
        let mut groups = self.registry.status_groups();
        let mut put = |group: &str, key: &str, value: serde_json::Value| {
            if let Some(serde_json::Value::Object(g)) = groups.get_mut(group) {
                g.insert(key.to_string(), value);
            } else {
                let mut g = serde_json::Map::new();
                g.insert(key.to_string(), value);
                groups.insert(group.to_string(), serde_json::Value::Object(g));
            }
        };
        put("input", "format", serde_json::json!(self.ingest.format.lock().ok().and_then(|f| *f)));
        put("framer", "frames", serde_json::json!(self.registry.sum("trajaird_frames_total")));
        put("window", "clock_synchronised", serde_json::json!(self.clock_synchronised.load(Ordering::Relaxed)));
        put("window", "time_zone", serde_json::json!(self.window.as_ref().map(|w| w.zone_name().to_string())));
        put("window", "next_change", serde_json::json!(self.window.as_ref().map(|w| w.next_change(self.clock.now()).to_string())));
        let age = self.metar.age_s(now);
        put("metar", "age_s", serde_json::json!(age));
        put("metar", "latest_raw", serde_json::json!(self.latest_metar.borrow().as_ref().map(|m| m.raw.clone())));
        put("metar", "stale", serde_json::json!(age.is_none_or(|a| a > self.metar_stale_after_s)));
        let mut out = serde_json::Map::new();
        out.insert("now".into(), serde_json::json!(now));
        out.insert("uptime_s".into(), serde_json::json!(now - self.started_unix));
        out.insert("source".into(), serde_json::json!(self.source));
        out.insert("health".into(), serde_json::json!(self.health.health()));
        out.extend(groups);
        serde_json::Value::Object(out)
    }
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
    mut stop: watch::Receiver<bool>,
) {
    if wait_for_sync {
        let mut waited = 0u64;
        loop {
            match schedule::clock_synchronised() {
                Ok(true) => break,
                Ok(false) => {
                    if waited.is_multiple_of(60) {
                        tracing::warn!(waited_s = waited, "waiting for the system clock to be synchronised before recording");
                    }
                    tokio::select! {
                        _ = tokio::time::sleep(Duration::from_secs(5)) => {}
                        _ = stop.changed() => return,
                    }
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
                let event = StoreCommand::Event { time: clock.now_unix(), kind: kind.into(), detail: format!("local window change at {now}") };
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
                clock.real_duration(next.duration_since(now)).min(Duration::from_secs(1)).max(Duration::from_millis(5))
            }
            None => Duration::from_secs(1),
        };
        tokio::select! {
            _ = tokio::time::sleep(sleep) => {}
            _ = stop.changed() => return,
        }
    }
}

fn wind_report(m: &MetarRow) -> WindReport {
    WindReport {
        observed_unix: m.obs_time,
        from_deg: m.wind_dir_deg.map(f64::from),
        speed_kt: m.wind_speed_kt.map(f64::from),
        variable: m.wind_variable,
        raw: m.raw.clone(),
    }
}

/// A port already in use must not stop the recorder: log it, retry every 10 s. The port
/// bound is published in `port` (status `{group}.port`, `trajaird_listen_port{server}`), so
/// a configured port 0 (the kernel picks one: how the tests run daemons side by side without
/// racing for ports) tells where it listens.
async fn bind_with_retry(what: &'static str, addr: SocketAddr, port: Gauge) -> tokio::net::TcpListener {
    let mut logged = false;
    loop {
        match tokio::net::TcpListener::bind(addr).await {
            Ok(l) => {
                let bound = l.local_addr().unwrap_or(addr);
                port.set_u64(u64::from(bound.port()));
                tracing::info!(addr = %bound, "{what} listening");
                return l;
            }
            Err(e) => {
                if !logged {
                    tracing::error!(%addr, error = %e, "{what}: cannot listen; recording goes on, retrying every 10 s");
                    logged = true;
                }
                tokio::time::sleep(Duration::from_secs(10)).await;
            }
        }
    }
}

/// The predict task: runs the live loop on the ingest broadcast in event time, publishes
/// the snapshot, feeds the Beast output, stores predictions and scores. Ends when the
/// ingest task is gone and every batch it sent has been taken.
#[allow(clippy::too_many_arguments)]
async fn predict_task(
    mut pipeline: LivePipeline,
    mut frames: broadcast::Receiver<FrameBatch>,
    mut metar: watch::Receiver<Option<MetarRow>>,
    store: mpsc::Sender<StoreCommand>,
    publisher: live::Publisher,
    hub: Option<BeastHub>,
    clock: Arc<dyn Clock>,
    health: Arc<HealthProbe>,
    messages: crate::telemetry::Counter,
    skipped: crate::telemetry::Counter,
    frames_queue: Gauge,
) {
    if let Some(m) = metar.borrow_and_update().as_ref() {
        pipeline.on_wind(wind_report(m));
    }
    let mut metar_open = true;
    loop {
        tokio::select! {
            batch = frames.recv() => {
                let batch = match batch {
                    Ok(batch) => batch,
                    Err(broadcast::error::RecvError::Lagged(n)) => {
                        // The recorder still stored them; only the live picture missed them.
                        skipped.add(n);
                        tracing::warn!(batches = n, "predict loop fell behind the input; batches skipped");
                        continue;
                    }
                    Err(broadcast::error::RecvError::Closed) => return,
                };
                // Event time: the ticks this batch's stamp has passed act first, on exactly
                // the fixes stamped before them; then the batch's own fixes go in.
                let outputs = pipeline.advance_to(batch.watermark);
                let ticked = !outputs.is_empty();
                for out in outputs {
                    if (!out.predictions.is_empty() || !out.scores.is_empty())
                        && store.send(StoreCommand::Predictions(out.predictions, out.scores)).await.is_err()
                    {
                        return;
                    }
                    if !out.alerts.is_empty() && store.send(StoreCommand::Alerts(out.alerts)).await.is_err() {
                        return;
                    }
                }
                if let Some(hub) = &hub {
                    for row in &batch.frames {
                        if matches!(row.kind, FrameKind::ModeAc | FrameKind::ModeSShort | FrameKind::ModeSLong) {
                            let _ = hub.send(row.device_ticks, row.signal, &row.bytes);
                        }
                    }
                }
                pipeline.on_batch(&batch);
                if !batch.firmware_predictions.is_empty() {
                    pipeline.on_firmware_predictions(&batch.firmware_predictions, batch.watermark);
                    // recorded like the host's: only inside the window
                    if batch.recorded && store.send(StoreCommand::Predictions(batch.firmware_predictions.clone(), Vec::new())).await.is_err() {
                        return;
                    }
                }
                if ticked {
                    frames_queue.set_u64(frames.len() as u64);
                    let now = clock.now_unix();
                    let mut snapshot = pipeline.snapshot(now, Instant::now());
                    snapshot.health = health.health();
                    // readsb's `messages`: every message since start, never falling.
                    snapshot.messages = messages.get();
                    publisher.publish(snapshot);
                }
            },
            changed = metar.changed(), if metar_open => {
                if changed.is_err() {
                    // The METAR task is gone (disabled): keep predicting with what we have.
                    metar_open = false;
                    continue;
                }
                if let Some(m) = metar.borrow_and_update().as_ref() {
                    pipeline.on_wind(wind_report(m));
                }
            }
        }
    }
}

/// Resolves once a stop was asked (`watch` set to true, or its sender gone).
async fn stopped(mut stop: watch::Receiver<bool>) {
    let _ = stop.wait_for(|s| *s).await;
}

/// Runs the appliance until `shutdown` completes, then stops in order (see the module
/// documentation) and returns once everything read is committed.
pub async fn run(settings: Settings, shutdown: impl Future<Output = ()>) -> anyhow::Result<()> {
    let Settings { config, window, site, clock, predictor } = settings;
    let registry = Registry::new();
    let store_counters = StoreCounters::register(&registry);
    let budget_bytes = match config.store.budget_bytes {
        Some(bytes) => bytes,
        None => store::chunks::filesystem_share(&config.store.path, crate::config::DEFAULT_BUDGET_SHARE).unwrap_or_else(|| {
            tracing::warn!(path = %config.store.path.display(), "cannot read the filesystem's size: no store.budget_bytes by default");
            0
        }),
    };
    tracing::info!(budget_bytes, recent_hours = config.store.recent_hours, "store tiers");
    let store = store::spawn_writer(
        StoreSettings {
            path: config.store.path.clone(),
            max_bytes: config.store.max_bytes,
            retention_days: config.store.retention_days,
            max_batch_rows: 50_000,
            recent_s: f64::from(config.store.recent_hours) * 3600.0,
            budget_bytes,
            prediction_samples_every_s: config.store.prediction_samples_every_s,
        },
        4096,
        store_counters.clone(),
    )?;
    tracing::info!(path = %config.store.path.display(), version = store::schema::current_version(), "database open");
    // Where this run is: `eval --db` and `export` read the frame and the model view from it.
    let description = serde_json::to_string(&site.description())?;
    store.sender.send(StoreCommand::Site { since: clock.now_unix(), description }).await.map_err(|_| anyhow::anyhow!("the database writer stopped"))?;
    if config.alerts.enabled {
        // The levels this run alerts with: `eval --db` recomputes the alerts with them.
        let detail = serde_json::to_string(&config.alerts.level_set())?;
        store.sender.send(StoreCommand::Event { time: clock.now_unix(), kind: "alert_levels".into(), detail }).await.map_err(|_| anyhow::anyhow!("the database writer stopped"))?;
    }

    let source = match (&config.input.device, &config.input.tcp) {
        (Some(path), _) => SourceSpec::Serial {
            path: path.clone(),
            baud: config.input.baud,
            hardware_flow: config.input.flow_control == crate::config::FlowChoice::Hardware,
            init: match config.input.format {
                Some(crate::input_format::InputFormat::Beast) => serial::beast_option_bytes(&config.input.beast_options),
                // the firmware's Boot was sent before this open: ask for it again
                Some(crate::input_format::InputFormat::Mcu) => crate::input_format::mcu_hello(),
                _ => Vec::new(),
            },
        },
        (None, Some(address)) => SourceSpec::Tcp { address: address.clone() },
        (None, None) => anyhow::bail!("no input configured"),
    };
    let started_unix = clock.now_unix();
    let input_counters = InputCounters::register(&registry);
    let ingest_counters = IngestCounters::register(&registry);
    let metar_counters = MetarCounters::register(&registry);
    let health = Arc::new(HealthProbe {
        clock: clock.clone(),
        input: input_counters.clone(),
        disk_full: store_counters.disk_full.clone(),
        started_unix,
        lost_after_s: config.input.lost_after_s as f64,
    });
    let window = config.window.enabled.then(|| window.clone());
    let recording = Arc::new(AtomicBool::new(false));
    let clock_synchronised = Arc::new(AtomicBool::new(false));
    // The window's state before the first byte is read, so the first frames are recorded
    // (the window task keeps it up to date from here on).
    let clock_ok = !config.window.wait_for_clock_sync || schedule::clock_synchronised().unwrap_or(true);
    if clock_ok {
        recording.store(window.as_ref().is_none_or(|w| w.contains(clock.now())), Ordering::Relaxed);
    }
    let (stop_tx, stop_rx) = watch::channel(false);
    // Deep enough that a predict loop busy for seconds catches up instead of skipping
    // (a skip is counted and makes the live picture differ from `eval --db`).
    let (frames_tx, _) = broadcast::channel::<FrameBatch>(16 * 1024);
    let (metar_tx, metar_rx) = watch::channel(None);
    let ingest_state = Arc::new(IngestState::default());
    let status = Arc::new(StatusView {
        registry: registry.clone(),
        clock: clock.clone(),
        window: window.clone(),
        clock_synchronised: clock_synchronised.clone(),
        ingest: ingest_state.clone(),
        metar: metar_counters.clone(),
        latest_metar: metar_rx.clone(),
        metar_stale_after_s: config.metar.stale_after_s as f64,
        health: health.clone(),
        started_unix,
        source: source.describe(),
    });

    // The tasks that end by themselves once their input is gone (source -> ingest ->
    // predict), and those that end on the stop signal.
    let mut chain = Vec::new();
    let mut others = Vec::new();
    let (events_tx, events_rx) = mpsc::channel(1024);
    chain.push(tokio::spawn(serial::run_source(
        source.clone(),
        Duration::from_millis(config.input.reopen_min_ms),
        Duration::from_millis(config.input.reopen_max_ms),
        clock.clone(),
        events_tx,
        input_counters.clone(),
        stop_rx.clone(),
    )));
    let ingest = Ingest::new(
        config.input.format,
        // Receiver-relative CPR only with a configured antenna position (readsb's
        // --lat/--lon); without one, global pairs only.
        config.site.cpr_reference(),
        config.site.plausibility(),
        ingest_counters.clone(),
        ingest_state,
        recording.clone(),
        store.sender.clone(),
        frames_tx.clone(),
    );
    // Subscribed before the ingest task starts: the predict task sees every batch.
    let predict_frames = frames_tx.subscribe();
    drop(frames_tx);
    chain.push(tokio::spawn(ingest.run(events_rx)));
    others.push(tokio::spawn(window_task(
        window.clone(),
        config.window.wait_for_clock_sync,
        clock.clone(),
        recording.clone(),
        clock_synchronised.clone(),
        store.sender.clone(),
        stop_rx.clone(),
    )));
    if config.metar.enabled {
        let stop = stop_rx.clone();
        let poll = metar::poll(
            config.metar.clone(),
            config.metar_url(),
            config.site.airport.clone(),
            clock.clone(),
            recording.clone(),
            store.sender.clone(),
            metar_counters.clone(),
            metar_tx,
        );
        others.push(tokio::spawn(async move {
            tokio::select! {
                _ = poll => {}
                _ = stopped(stop) => {}
            }
        }));
    } else {
        drop(metar_tx);
    }
    {
        let (sender, stop) = (store.sender.clone(), stop_rx.clone());
        let batch = Duration::from_millis(config.store.batch_ms);
        others.push(tokio::spawn(async move {
            let mut interval = tokio::time::interval(batch);
            interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let ticks = async {
                loop {
                    interval.tick().await;
                    if sender.send(StoreCommand::Tick).await.is_err() {
                        return;
                    }
                }
            };
            tokio::select! {
                _ = ticks => {}
                _ = stopped(stop) => {}
            }
        }));
    }
    {
        let (status, file, ticks, stop) = (status.clone(), config.status.file.clone(), store_counters.ticks.clone(), stop_rx.clone());
        others.push(tokio::spawn(async move {
            let watchdog = sd_notify::watchdog_enabled();
            let mut last_ticks = 0u64;
            let mut last_warning: Option<Instant> = None;
            let mut interval = tokio::time::interval(Duration::from_millis(500));
            let beat = async {
                loop {
                    interval.tick().await;
                    if let Some(path) = &file {
                        match write_atomically(path, &status.json()) {
                            // A warning, once a minute while it lasts: monitoring that reads
                            // the file would otherwise see a frozen status and no reason.
                            Err(error) if last_warning.is_none_or(|t| t.elapsed() >= Duration::from_secs(60)) => {
                                tracing::warn!(%error, path = %path.display(), "cannot write the status file");
                                last_warning = Some(Instant::now());
                            }
                            Err(_) => {}
                            Ok(()) => last_warning = None,
                        }
                    }
                    // Pet the watchdog only while the writer thread keeps taking ticks: a
                    // wedged writer (or runtime) then gets the daemon restarted by systemd.
                    let t = ticks.get();
                    if watchdog.is_some() && t != last_ticks {
                        let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                    }
                    last_ticks = t;
                }
            };
            tokio::select! {
                _ = beat => {}
                _ = stopped(stop) => {}
            }
        }));
    }

    if let Some(predictor) = predictor.filter(|_| config.serve.enabled) {
        let serve = &config.serve;
        let addresses = serve.validate()?;
        tracing::info!(model = predictor.id(), samples = serve.samples, "predictor ready");
        let (publisher, subscriber) = live::channel(clock.now_unix());
        if let Some(addr) = addresses.http {
            let state = AppState::new(subscriber.clone(), registry.clone(), SiteInfo::of(&site)).with_health(health.clone());
            let hosts = http::HostPolicy::new(&serve.allowed_hosts);
            let limits = http::connections::Limits {
                max_connections: serve.http_max_connections,
                header_timeout: Duration::from_secs(serve.http_header_timeout_s),
                write_timeout: Duration::from_secs(serve.http_write_timeout_s),
            };
            let stop = stop_rx.clone();
            let http_port = registry.gauge_with("trajaird_listen_port", "The TCP port each server listens on (0 until bound).", &[("server", "http")], Some(("http", "port")));
            others.push(tokio::spawn(async move {
                let listener = tokio::select! {
                    l = bind_with_retry("HTTP", addr, http_port) => l,
                    _ = stopped(stop.clone()) => return,
                };
                http::serve_with(listener, state, hosts, limits, stopped(stop)).await;
            }));
        }
        let hub = addresses.beast_out.map(|addr| {
            let hub = BeastHub::new(serve.beast_client_queue, BeastCounters::register(&registry));
            let (server_hub, max_clients, stop) = (hub.clone(), serve.beast_max_clients, stop_rx.clone());
            let beast_port = registry.gauge_with("trajaird_listen_port", "The TCP port each server listens on (0 until bound).", &[("server", "beast")], Some(("beast_out", "port")));
            others.push(tokio::spawn(async move {
                let serving = async {
                    let listener = bind_with_retry("Beast output", addr, beast_port).await;
                    beast_out::serve_on(listener, server_hub, max_clients, beast_out::HEARTBEAT, beast_out::WRITE_STALL_LIMIT).await;
                };
                tokio::select! {
                    _ = serving => {}
                    _ = stopped(stop) => {}
                }
            }));
            hub
        });
        let predict_config = PredictConfig {
            samples: serve.samples,
            seed: serve.seed,
            wind_stale_after_s: config.metar.stale_after_s as f64,
            host_predict: if config.input.format == Some(crate::input_format::InputFormat::Mcu) {
                config.input.mcu_host_predict
            } else {
                crate::config::HostPredict::Always
            },
            ..PredictConfig::default()
        };
        let mut pipeline = LivePipeline::new(predict_config, predictor, PredictCounters::register(&registry), site.clone());
        if config.alerts.enabled {
            pipeline = pipeline.with_alerts(config.alerts.level_set(), &registry).map_err(|e| anyhow::anyhow!("alerts: {e}"))?;
        }
        let skipped = registry.counter("trajaird_live_batches_skipped_total", "Frame batches the predict loop missed (still recorded).", Some(("predict", "batches_skipped")));
        let frames_queue = registry.gauge_with("trajaird_queue_depth", "Items waiting in each internal queue.", &[("queue", "frames")], None);
        chain.push(tokio::spawn(predict_task(
            pipeline,
            predict_frames,
            metar_rx,
            store.sender.clone(),
            publisher,
            hub,
            clock.clone(),
            health.clone(),
            ingest_counters.modes_decoded.clone(),
            skipped,
            frames_queue,
        )));
    } else {
        drop(predict_frames);
    }

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready, sd_notify::NotifyState::Status(&format!("recording from {}", source.describe()))]);
    tracing::info!(source = %source.describe(), "trajaird running");
    shutdown.await;

    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    let begun = Instant::now();
    let _ = stop_tx.send(true);
    // The chain ends in order once the source has stopped: everything read is delivered,
    // the last batches are predicted; then the rest (they only needed the stop signal).
    let deadline = tokio::time::Instant::now() + SHUTDOWN_LIMIT;
    for task in chain.into_iter().chain(others) {
        let abort = task.abort_handle();
        if tokio::time::timeout_at(deadline, task).await.is_err() {
            tracing::warn!("a task did not stop within {SHUTDOWN_LIMIT:?}; aborted");
            abort.abort();
        }
    }
    tokio::task::spawn_blocking(move || store.shutdown()).await?;
    // The last status, once everything is committed: what was read, made and stored.
    if let Some(path) = &config.status.file {
        let _ = write_atomically(path, &status.json());
    }
    tracing::info!(seconds = begun.elapsed().as_secs_f64(), "stopped; everything read is committed");
    Ok(())
}
