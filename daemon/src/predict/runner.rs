//! The serving half of `trajaird run` (issue 7): the predict loop, the HTTP server and the
//! Beast output as tasks beside the recorder's (see `pipeline` for those).
//!
//! ```text
//! ingest --broadcast LiveBatch--> predict task (owns LivePipeline) --watch Arc<Snapshot>--> HTTP
//!                                      |  `--> BeastHub --broadcast--> Beast clients
//! metar --watch MetarRow-------------->|  `--> StoreCommand::Predictions --> db writer
//! ```
//! The predict task ticks once a second, 50 ms after the second turns (the clock of the
//! recorder, so test clocks move it too), publishes the snapshot and sends the rows to the
//! store's single writer.
use super::model::{ConstantVelocity, Int8Predictor, Predictor};
use super::{LivePipeline, PredictConfig, WindReport};
use crate::beast_out::{self, BeastHub};
use crate::http::{self, AppState, SiteInfo};
use crate::live::{self, Telemetry};
use crate::pipeline::Shared;
use crate::store::{MetarRow, StoreCommand, StoredKind};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::{broadcast, mpsc};
use trajair_core::framing::FrameKind;

/// `[serve]` of the configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServeConfig {
    /// Run the predict loop and the servers at all.
    pub enabled: bool,
    /// HTTP bind address ("" for none). Loopback by default.
    pub http: String,
    /// Beast output bind address ("" for none). Loopback by default; 0.0.0.0:30005 to feed
    /// other machines.
    pub beast_out: String,
    /// Model file; none = the model compiled into the binary; "constant-velocity" = the
    /// paper's baseline instead of a network.
    pub model: Option<PathBuf>,
    /// Best-of-N samples per scene.
    pub samples: usize,
    /// Base seed of the latent generator.
    pub seed: u64,
    /// Encoded frames a Beast client may lag before it is dropped.
    pub beast_client_queue: usize,
    /// HTTP connections open at once; at the cap the oldest that has not sent a request
    /// is closed for a new one. With the Beast clients, the serial port, the database and
    /// METAR this stays well inside systemd's `LimitNOFILE` and a default 1024.
    pub http_max_connections: usize,
    /// Seconds a client has to send a request's head, and an idle keep-alive connection
    /// stays open (slowloris, silent sockets).
    pub http_header_timeout_s: u64,
    /// Seconds a response write may make no progress (a client that stopped reading).
    pub http_write_timeout_s: u64,
    /// Beast output clients at once; more are closed at accept.
    pub beast_max_clients: usize,
    /// Host names the HTTP server answers besides IP literals and localhost (the names
    /// the box is reached by on the LAN, e.g. "adsb-box.local"); others get 403.
    pub allowed_hosts: Vec<String>,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            enabled: true,
            http: http::DEFAULT_BIND.into(),
            beast_out: beast_out::DEFAULT_BIND.into(),
            model: None,
            samples: 5,
            seed: 0,
            beast_client_queue: beast_out::DEFAULT_CLIENT_QUEUE,
            http_max_connections: 256,
            http_header_timeout_s: 10,
            http_write_timeout_s: 30,
            beast_max_clients: 64,
            allowed_hosts: Vec::new(),
        }
    }
}

fn bind_address(what: &str, s: &str) -> anyhow::Result<Option<SocketAddr>> {
    if s.is_empty() {
        return Ok(None);
    }
    s.parse()
        .map(Some)
        .map_err(|_| anyhow::anyhow!("serve.{what} {s:?} is not an address:port (e.g. 127.0.0.1:8080), or \"\" for none"))
}

impl ServeConfig {
    /// The checked bind addresses (HTTP, Beast).
    pub fn validate(&self) -> anyhow::Result<(Option<SocketAddr>, Option<SocketAddr>)> {
        anyhow::ensure!((1..=16).contains(&self.samples), "serve.samples {} must be 1..=16", self.samples);
        anyhow::ensure!(self.beast_client_queue > 0, "serve.beast_client_queue must be > 0");
        anyhow::ensure!((1..=4096).contains(&self.http_max_connections), "serve.http_max_connections {} must be 1..=4096", self.http_max_connections);
        anyhow::ensure!((1..=3600).contains(&self.http_header_timeout_s), "serve.http_header_timeout_s {} must be 1..=3600", self.http_header_timeout_s);
        anyhow::ensure!((1..=3600).contains(&self.http_write_timeout_s), "serve.http_write_timeout_s {} must be 1..=3600", self.http_write_timeout_s);
        anyhow::ensure!((1..=1024).contains(&self.beast_max_clients), "serve.beast_max_clients {} must be 1..=1024", self.beast_max_clients);
        if let Some(bad) = self.allowed_hosts.iter().find(|h| h.is_empty() || h.contains(['/', ' ', ':'])) {
            anyhow::bail!("serve.allowed_hosts: {bad:?} is not a host name (no port, no scheme)");
        }
        Ok((bind_address("http", &self.http)?, bind_address("beast_out", &self.beast_out)?))
    }

    pub fn predictor(&self) -> anyhow::Result<Box<dyn Predictor>> {
        match &self.model {
            None => Ok(Box::new(Int8Predictor::default_model().map_err(|e| anyhow::anyhow!("compiled-in model: {e}"))?)),
            Some(p) if p.as_os_str() == "constant-velocity" => Ok(Box::new(ConstantVelocity)),
            Some(p) => Ok(Box::new(Int8Predictor::from_file(p)?)),
        }
    }
}

pub(crate) fn frame_kind(k: StoredKind) -> FrameKind {
    match k {
        StoredKind::ModeAc => FrameKind::ModeAc,
        StoredKind::ModeSShort => FrameKind::ModeSShort,
        StoredKind::ModeSLong => FrameKind::ModeSLong,
        StoredKind::UatDownlink => FrameKind::UatDownlink,
        StoredKind::UatUplink => FrameKind::UatUplink,
        StoredKind::Gdl90 => FrameKind::Gdl90,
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

/// A port already in use must not stop the recorder: log it, retry every 10 s.
async fn bind_with_retry(what: &'static str, addr: SocketAddr) -> tokio::net::TcpListener {
    let mut logged = false;
    loop {
        match tokio::net::TcpListener::bind(addr).await {
            Ok(l) => {
                tracing::info!(%addr, "{what} listening");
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

/// Starts the serving tasks. A bad model is an error before anything runs (`trajaird run`
/// fails fast with a clear message); a busy port is retried in the background.
pub async fn spawn(
    config: &ServeConfig,
    predictor: Box<dyn Predictor>,
    shared: Arc<Shared>,
    store: mpsc::Sender<StoreCommand>,
    metar_stale_after_s: f64,
    telemetry: Arc<Telemetry>,
) -> anyhow::Result<Vec<tokio::task::JoinHandle<()>>> {
    let (http_addr, beast_addr) = config.validate()?;
    tracing::info!(model = predictor.id(), samples = config.samples, "predictor ready");
    let mut tasks = Vec::new();
    let now = shared.clock.now_unix();
    let (publisher, subscriber) = live::channel(now);
    if let Some(addr) = http_addr {
        let state = AppState::new(subscriber.clone(), telemetry.clone(), SiteInfo::default()).with_health(shared.health.clone());
        let hosts = http::HostPolicy::new(&config.allowed_hosts);
        let limits = http::connections::Limits {
            max_connections: config.http_max_connections,
            header_timeout: Duration::from_secs(config.http_header_timeout_s),
            write_timeout: Duration::from_secs(config.http_write_timeout_s),
        };
        tasks.push(tokio::spawn(async move {
            let listener = bind_with_retry("HTTP", addr).await;
            http::serve_with(listener, state, hosts, limits, std::future::pending()).await;
        }));
    }
    let hub = BeastHub::new(config.beast_client_queue, telemetry.clone());
    if let Some(addr) = beast_addr {
        let hub = hub.clone();
        let max_clients = config.beast_max_clients;
        tasks.push(tokio::spawn(async move {
            let listener = bind_with_retry("Beast output", addr).await;
            beast_out::serve_on(listener, hub, max_clients, beast_out::HEARTBEAT, beast_out::WRITE_STALL_LIMIT).await;
        }));
    }
    let predict_config = PredictConfig {
        samples: config.samples,
        seed: config.seed,
        wind_stale_after_s: metar_stale_after_s,
        ..PredictConfig::default()
    };
    let pipeline = LivePipeline::new(predict_config, predictor, telemetry.clone());
    let frames = shared.frames.subscribe();
    tasks.push(tokio::spawn(predict_task(pipeline, frames, shared, store, publisher, hub, telemetry)));
    Ok(tasks)
}

async fn predict_task(
    mut pipeline: LivePipeline,
    mut frames: broadcast::Receiver<crate::pipeline::FrameBatch>,
    shared: Arc<Shared>,
    store: mpsc::Sender<StoreCommand>,
    publisher: live::Publisher,
    hub: BeastHub,
    telemetry: Arc<Telemetry>,
) {
    let mut metar = shared.latest_metar.clone();
    if let Some(m) = metar.borrow_and_update().as_ref() {
        pipeline.on_wind(wind_report(m));
    }
    let store_gauge = telemetry.queue_gauge("store");
    let frames_gauge = telemetry.queue_gauge("frames");
    let beast_gauge = telemetry.queue_gauge("beast_clients");
    let mut metar_open = true;
    loop {
        tokio::select! {
            batch = frames.recv() => {
                let batch = match batch {
                    Ok(batch) => batch,
                    Err(broadcast::error::RecvError::Lagged(n)) => {
                        // The recorder still stored them; only the live picture missed them.
                        telemetry.live_batches_skipped.fetch_add(n, Ordering::Relaxed);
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
                }
                take_batch(&batch, &mut pipeline, &hub);
                if ticked {
                    copy_ingest_counters(&shared, &telemetry);
                    let framer = shared.ingest.framer.lock().map(|f| f.clone()).unwrap_or_default();
                    telemetry.resyncs.store(framer.resyncs, Ordering::Relaxed);
                    telemetry.garbage_bytes.store(framer.garbage_bytes, Ordering::Relaxed);
                    store_gauge.store((store.max_capacity() - store.capacity()) as u64, Ordering::Relaxed);
                    frames_gauge.store(frames.len() as u64, Ordering::Relaxed);
                    beast_gauge.store(hub.clients() as u64, Ordering::Relaxed);
                    let now = shared.clock.now_unix();
                    let mut snapshot = pipeline.snapshot(now, Instant::now());
                    snapshot.health = crate::live::HealthSource::health(shared.health.as_ref());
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

/// One batch from the ingest broadcast into the Beast output and the pipeline.
fn take_batch(batch: &crate::pipeline::LiveBatch, pipeline: &mut LivePipeline, hub: &BeastHub) {
    for row in &batch.frames {
        if matches!(frame_kind(row.kind), FrameKind::ModeAc | FrameKind::ModeSShort | FrameKind::ModeSLong) {
            let _ = hub.send(row.device_ticks, row.signal, &row.bytes);
        }
    }
    pipeline.on_batch(batch);
}

/// The decode and tracker counters belong to the ingest task (the only decoder); /metrics
/// and stats.json read them through the telemetry.
fn copy_ingest_counters(shared: &Shared, telemetry: &Telemetry) {
    let i = &shared.ingest;
    let get = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    telemetry.messages_accepted.store(get(&i.modes_decoded), Ordering::Relaxed);
    telemetry.crc_repaired.store(get(&i.modes_crc_repaired), Ordering::Relaxed);
    telemetry.crc_rejected.store(get(&i.modes_rejected), Ordering::Relaxed);
    telemetry.tracks_all.store(get(&i.aircraft_seen), Ordering::Relaxed);
    telemetry.cpr_airborne.store(get(&i.cpr_airborne), Ordering::Relaxed);
    telemetry.cpr_surface.store(get(&i.cpr_surface), Ordering::Relaxed);
    telemetry.strong_signals.store(get(&i.strong_signals), Ordering::Relaxed);
    telemetry.signal_power_e9.store(get(&i.signal_power_e9), Ordering::Relaxed);
    telemetry.signal_frames.store(get(&i.signal_frames), Ordering::Relaxed);
    if let Ok(t) = i.tracker.lock() {
        telemetry.cpr_global_ok.store(t.fixes_global, Ordering::Relaxed);
        telemetry.cpr_local_ok.store(t.fixes_local_aircraft + t.fixes_local_receiver, Ordering::Relaxed);
        telemetry.cpr_local_aircraft.store(t.fixes_local_aircraft, Ordering::Relaxed);
        telemetry.cpr_local_receiver.store(t.fixes_local_receiver, Ordering::Relaxed);
        telemetry.cpr_global_bad.store(t.cpr_errors + t.implausible, Ordering::Relaxed);
        telemetry.cpr_range.store(t.out_of_range, Ordering::Relaxed);
        telemetry.cpr_speed.store(t.implausible, Ordering::Relaxed);
        telemetry.cpr_skipped.store(t.unresolved, Ordering::Relaxed);
        telemetry.unknown_icao.store(t.unknown_parity_address, Ordering::Relaxed);
        telemetry.tracks_single_message.store(t.evicted_single_message, Ordering::Relaxed);
    }
}
