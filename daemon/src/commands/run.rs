//! `trajaird run`: the appliance. Part 1 (issue 6) records: serial/TCP input framed and
//! stored with its bytes, METAR polled and stored, inside the 01:00-23:00 local window,
//! under systemd (`Type=notify`, watchdog). See `pipeline` for the task layout and where
//! issue 7's predictor and HTTP server plug in.
//!
//! Configuration: `--config FILE` (TOML, see `deploy/trajaird.toml`) then these flags on
//! top; everything is validated before any device or database is opened.
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;

use crate::config::Config;
use crate::daemon;
use crate::input_format::InputFormat;
use crate::schedule::{Clock, ScaledClock, SystemClock};

#[derive(clap::Args)]
pub struct Args {
    /// TOML configuration file (KBTP defaults for everything it leaves out).
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Serial device of the dongle (overrides input.device; clears input.tcp).
    #[arg(long)]
    device: Option<PathBuf>,
    /// Beast TCP source host:port, e.g. readsb's 127.0.0.1:30005 (instead of a device).
    #[arg(long, conflicts_with = "device")]
    tcp: Option<String>,
    /// Serial baud rate (up to 3000000).
    #[arg(long)]
    baud: Option<u32>,
    /// Input format: auto, beast, avr, uat, gdl90, or mcu (the receiver firmware's link).
    #[arg(long, value_parser = check_format)]
    format: Option<String>,
    /// SQLite database path (overrides store.path).
    #[arg(long)]
    db: Option<PathBuf>,
    /// Cap on the database size in bytes (store.max_bytes).
    #[arg(long)]
    max_db_bytes: Option<u64>,
    /// METAR URL (overrides metar.url).
    #[arg(long)]
    metar_url: Option<String>,
    /// METAR poll interval in seconds.
    #[arg(long)]
    metar_interval: Option<u64>,
    /// METAR request timeout in seconds.
    #[arg(long)]
    metar_timeout: Option<u64>,
    /// Do not poll METAR.
    #[arg(long)]
    no_metar: bool,
    /// Seconds without a byte from the input before the box reports itself degraded
    /// (input.lost_after_s).
    #[arg(long)]
    input_lost_after: Option<u64>,
    /// Record around the clock (ignore the collection window).
    #[arg(long)]
    no_window: bool,
    /// Do not wait for the kernel to report a synchronised clock.
    #[arg(long)]
    no_clock_sync_wait: bool,
    /// Status JSON file, replaced every half second ("" for none).
    #[arg(long, value_parser = parse_optional_path)]
    status_file: Option<PathBuf>,
    /// Batch period of the database writer, milliseconds.
    #[arg(long)]
    batch_ms: Option<u64>,
    /// Test clock: start at this UTC instant (RFC 3339) and run at RATE x real time,
    /// e.g. `2026-11-01T04:59:58Z@1`. Only for tests of the collection window.
    #[arg(long, hide = true)]
    debug_clock: Option<String>,
    /// The tracker's position plausibility check (site.plausibility): readsb or dump1090-fa.
    #[arg(long, value_enum)]
    plausibility: Option<crate::config::PlausibilityChoice>,
    /// HTTP bind address of the page and API (serve.http; "" for none).
    #[arg(long)]
    http: Option<String>,
    /// Beast output bind address (serve.beast_out; "" for none).
    #[arg(long)]
    beast_out: Option<String>,
    /// int8 model file instead of the compiled-in one, or "constant-velocity" (serve.model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Best-of-N samples per scene (serve.samples).
    #[arg(long)]
    samples: Option<usize>,
    /// Base seed of the latent generator (serve.seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Record only: no prediction, no HTTP, no Beast output.
    #[arg(long)]
    no_serve: bool,
    /// Check the configuration, print it as the daemon sees it, and exit.
    #[arg(long)]
    check_config: bool,
}

/// `--format`: a format name or "auto" (checked here, applied in `effective_config`).
fn check_format(s: &str) -> Result<String, String> {
    InputFormat::parse_setting(s).map(|_| s.to_string())
}

/// A path, where "" (none) is a value too (clap's PathBuf parser refuses it).
fn parse_optional_path(s: &str) -> Result<PathBuf, String> {
    Ok(PathBuf::from(s))
}

fn parse_debug_clock(s: &str) -> anyhow::Result<ScaledClock> {
    let (start, rate) = s.split_once('@').unwrap_or((s, "1"));
    let start: jiff::Timestamp = start
        .parse()
        .with_context(|| format!("--debug-clock start {start:?} is not an RFC 3339 instant"))?;
    let rate: f64 = rate
        .parse()
        .with_context(|| format!("--debug-clock rate {rate:?} is not a number"))?;
    anyhow::ensure!(rate.is_finite() && rate > 0.0, "--debug-clock rate must be > 0");
    Ok(ScaledClock::new(start, rate))
}

/// The file's configuration with the flags applied on top.
fn effective_config(args: &Args) -> anyhow::Result<Config> {
    let mut config = match &args.config {
        Some(path) => Config::from_file(path)?,
        None => Config::default(),
    };
    if let Some(device) = &args.device {
        config.input.device = Some(device.clone());
        config.input.tcp = None;
    }
    if let Some(tcp) = &args.tcp {
        config.input.tcp = Some(tcp.clone());
        config.input.device = None;
    }
    if let Some(baud) = args.baud {
        config.input.baud = baud;
    }
    if let Some(format) = &args.format {
        config.input.format = InputFormat::parse_setting(format).map_err(anyhow::Error::msg)?;
    }
    if let Some(db) = &args.db {
        config.store.path = db.clone();
    }
    if let Some(max) = args.max_db_bytes {
        config.store.max_bytes = max;
    }
    if let Some(url) = &args.metar_url {
        config.metar.url = Some(url.clone());
    }
    if let Some(interval) = args.metar_interval {
        config.metar.interval_s = interval;
    }
    if let Some(timeout) = args.metar_timeout {
        config.metar.timeout_s = timeout;
    }
    if args.no_metar {
        config.metar.enabled = false;
    }
    if let Some(s) = args.input_lost_after {
        config.input.lost_after_s = s;
    }
    if args.no_window {
        config.window.enabled = false;
    }
    if args.no_clock_sync_wait {
        config.window.wait_for_clock_sync = false;
    }
    if let Some(status) = &args.status_file {
        config.status.file = (!status.as_os_str().is_empty()).then(|| status.clone());
    }
    if let Some(batch) = args.batch_ms {
        config.store.batch_ms = batch;
    }
    if let Some(p) = args.plausibility {
        config.site.plausibility = p;
    }
    if let Some(http) = &args.http {
        config.serve.http = http.clone();
    }
    if let Some(beast) = &args.beast_out {
        config.serve.beast_out = beast.clone();
    }
    if let Some(model) = &args.model {
        config.serve.model = Some(model.clone());
    }
    if let Some(samples) = args.samples {
        config.serve.samples = samples;
    }
    if let Some(seed) = args.seed {
        config.serve.seed = seed;
    }
    if args.no_serve {
        config.serve.enabled = false;
    }
    Ok(config)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = effective_config(&args)?;
    let crate::config::Checked { window, site } = config.validate()?;
    // The model too is read and checked (size, magic, layout, CRC) before the database or
    // the device is touched, and by --check-config.
    let predictor = if config.serve.enabled { Some(daemon::load_predictor(&config.serve)?) } else { None };
    if args.check_config {
        println!("{config:#?}");
        println!("site: {}", serde_json::to_string_pretty(&site.json())?);
        if let Some(p) = &predictor {
            println!("model: {} ({} samples per prediction)", p.id(), p.samples(config.serve.samples));
        }
        return Ok(());
    }
    let clock: Arc<dyn Clock> = match &args.debug_clock {
        Some(spec) => {
            tracing::warn!(spec, "using a test clock");
            Arc::new(parse_debug_clock(spec)?)
        }
        None => Arc::new(SystemClock),
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    runtime.block_on(daemon::run(daemon::Settings { config, window, site, clock, predictor }, shutdown_signal()))
}

/// SIGTERM (systemd's stop) or SIGINT (Ctrl-C).
async fn shutdown_signal() {
    let mut terminate = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
        Ok(t) => t,
        Err(error) => {
            tracing::error!(%error, "cannot watch SIGTERM; stopping on SIGINT only");
            let _ = tokio::signal::ctrl_c().await;
            return;
        }
    };
    tokio::select! {
        _ = terminate.recv() => tracing::info!("SIGTERM: stopping"),
        _ = tokio::signal::ctrl_c() => tracing::info!("SIGINT: stopping"),
    }
}
