//! The daemon's read-only HTTP server (axum).
//!
//! Routes, all `GET`:
//! - `/` and its assets: the live page (`daemon/web/`, compiled into the binary, no CDN).
//! - `/data/aircraft.json`, `/data/receiver.json`, `/data/stats.json`: the readsb /
//!   dump1090-fa JSON contract that tar1090 and graphs1090 read (daemon.md sections 1.1-1.3),
//!   so a stock tar1090 instance can point its `data/` at us.
//! - `/api/snapshot` (everything the page draws), `/api/predictions` (latest best-of-N per
//!   aircraft, lat/lon/alt and runway frame), `/api/aircraft` (live aircraft with their 1 Hz
//!   tracks), `/api/accuracy` (live ADE/FDE per hour and day), `/api/stream` (server-sent
//!   events: one `snapshot` event per published snapshot).
//! - `/metrics`: Prometheus text exposition format 0.0.4 ([`metrics`]).
//! - `/healthz`: 200 while the pipeline publishes, 503 once its snapshot is older than
//!   [`HEALTHY_SNAPSHOT_AGE_S`].
//!
//! Every handler reads the shared [`crate::live`] snapshot or telemetry; none can write or
//! block the pipeline. Unknown paths are 404, other methods 405 (axum's routing).
pub mod metrics;
pub mod stats;
pub mod tar1090;

use crate::live::{unix_now, Snapshot, Subscriber, Telemetry};
use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use std::convert::Infallible;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use tokio_stream::wrappers::WatchStream;
use tokio_stream::{Stream, StreamExt};

/// A snapshot older than this means the pipeline has stalled.
pub const HEALTHY_SNAPSHOT_AGE_S: f64 = 5.0;

/// Loopback by default: the page and the API are for the site, not the internet.
pub const DEFAULT_BIND: &str = "127.0.0.1:8080";

/// What the HTTP server needs to know about the site and the daemon.
#[derive(Debug, Clone)]
pub struct SiteInfo {
    pub receiver_lat: f64,
    pub receiver_lon: f64,
    pub version: String,
    /// Milliseconds between snapshots (tar1090 polls aircraft.json at this interval).
    pub refresh_ms: u64,
}

impl Default for SiteInfo {
    fn default() -> Self {
        SiteInfo {
            receiver_lat: crate::live::KBTP_RECEIVER_LAT,
            receiver_lon: crate::live::KBTP_RECEIVER_LON,
            version: format!("trajaird {}", env!("CARGO_PKG_VERSION")),
            refresh_ms: 1000,
        }
    }
}

#[derive(Clone)]
pub struct AppState {
    pub live: Subscriber,
    pub telemetry: Arc<Telemetry>,
    pub stats: Arc<stats::StatsHistory>,
    pub site: Arc<SiteInfo>,
}

impl AppState {
    pub fn new(live: Subscriber, telemetry: Arc<Telemetry>, site: SiteInfo) -> Self {
        let stats = Arc::new(stats::StatsHistory::new(unix_now(), &telemetry));
        AppState { live, telemetry, stats, site: Arc::new(site) }
    }
    fn snapshot(&self) -> Arc<Snapshot> {
        self.telemetry.http_requests.fetch_add(1, Ordering::Relaxed);
        self.live.borrow().clone()
    }
}

pub fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(page_index))
        .route("/index.html", get(page_index))
        .route("/app.js", get(page_script))
        .route("/style.css", get(page_style))
        .route("/data/aircraft.json", get(aircraft_json))
        .route("/data/receiver.json", get(receiver_json))
        .route("/data/stats.json", get(stats_json))
        .route("/api/snapshot", get(api_snapshot))
        .route("/api/predictions", get(api_predictions))
        .route("/api/aircraft", get(api_aircraft))
        .route("/api/accuracy", get(api_accuracy))
        .route("/api/stream", get(api_stream))
        .route("/metrics", get(metrics_text))
        .route("/healthz", get(healthz))
        .with_state(state)
}

/// Serves on an already bound listener (tests bind port 0 and read the address back).
pub async fn serve_on(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let sampler = {
        let stats = state.stats.clone();
        let telemetry = state.telemetry.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(stats::SAMPLE_EVERY);
            loop {
                tick.tick().await;
                stats.sample(unix_now(), &telemetry);
            }
        })
    };
    let result = axum::serve(listener, router(state)).with_graceful_shutdown(shutdown).await;
    sampler.abort();
    result
}

fn with_type(body: impl IntoResponse, content_type: &'static str) -> Response {
    let mut r = body.into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    r
}

async fn page_index() -> Response {
    with_type(include_str!("../../web/index.html"), "text/html; charset=utf-8")
}
async fn page_script() -> Response {
    with_type(include_str!("../../web/app.js"), "text/javascript; charset=utf-8")
}
async fn page_style() -> Response {
    with_type(include_str!("../../web/style.css"), "text/css; charset=utf-8")
}

async fn aircraft_json(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(Json(tar1090::aircraft_json(&snap)), "application/json")
}
async fn receiver_json(State(s): State<AppState>) -> Response {
    with_type(Json(tar1090::receiver_json(&s.site)), "application/json")
}
async fn stats_json(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(Json(s.stats.stats_json(unix_now(), &s.telemetry, &snap)), "application/json")
}
async fn api_snapshot(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(Json(&*snap), "application/json")
}
async fn api_predictions(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(
        Json(serde_json::json!({
            "now": snap.now,
            "model_id": snap.model_id,
            "samples": snap.samples_per_prediction,
            "wind": snap.wind,
            "predictions": snap.predictions,
        })),
        "application/json",
    )
}
async fn api_aircraft(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(
        Json(serde_json::json!({ "now": snap.now, "aircraft": snap.aircraft, "tracks": snap.tracks })),
        "application/json",
    )
}
async fn api_accuracy(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(
        Json(serde_json::json!({ "now": snap.now, "model_id": snap.model_id, "accuracy": snap.accuracy })),
        "application/json",
    )
}

async fn api_stream(State(s): State<AppState>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    s.telemetry.http_requests.fetch_add(1, Ordering::Relaxed);
    // WatchStream yields the current snapshot first, then each newer one; a slow client
    // simply skips intermediate snapshots (watch keeps only the latest).
    let stream = WatchStream::new(s.live.clone()).map(|snap| {
        let event = Event::default().event("snapshot").id(snap.seq.to_string());
        Ok(event.json_data(&*snap).unwrap_or_else(|e| {
            Event::default().event("error").data(format!("snapshot serialisation failed: {e}"))
        }))
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

async fn metrics_text(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(metrics::render(&s.telemetry, &snap, unix_now()), metrics::CONTENT_TYPE)
}

async fn healthz(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    let age = unix_now() - snap.now;
    if snap.seq > 0 && age <= HEALTHY_SNAPSHOT_AGE_S {
        (StatusCode::OK, format!("ok: snapshot {} is {:.1} s old\n", snap.seq, age)).into_response()
    } else {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("stale: snapshot {} is {:.1} s old (limit {HEALTHY_SNAPSHOT_AGE_S} s)\n", snap.seq, age),
        )
            .into_response()
    }
}

#[cfg(test)]
mod tests;
