//! The daemon's read-only HTTP server (axum).
//!
//! Routes, all `GET`:
//! - `/` and its assets: the live page (`daemon/web/`, compiled into the binary, no CDN).
//! - `/data/aircraft.json`, `/data/receiver.json`, `/data/stats.json`: the readsb /
//!   dump1090-fa JSON contract that tar1090 and graphs1090 read (daemon.md sections 1.1-1.3),
//!   so a stock tar1090 instance can point its `data/` at us.
//! - `/api/site` (the site: field, runways and their pattern sides, the frame), `/api/snapshot`
//!   (everything else the page draws), `/api/predictions` (latest best-of-N per
//!   aircraft, lat/lon/alt and runway frame), `/api/aircraft` (live aircraft with their 1 Hz
//!   tracks), `/api/accuracy` (live ADE/FDE per hour and day), `/api/alerts` (the conflict
//!   alerts up now), `/api/acas` (ACAS RA reports of the last 10 minutes), `/api/stream` (server-sent events: one `snapshot` event and one
//!   `alerts` event per published snapshot).
//! - `/metrics`: Prometheus text exposition format 0.0.4 ([`metrics`]).
//! - `/healthz`: 200 while the pipeline publishes and the box is healthy; 503 with the
//!   reason once its snapshot is older than [`HEALTHY_SNAPSHOT_AGE_S`], while the store is
//!   full, or while the input has been silent past `input.lost_after_s` (degraded).
//!
//! Every handler reads the shared [`crate::live`] snapshot or telemetry; none can write or
//! block the pipeline. Unknown paths are 404, other methods 405 (axum's routing).
//!
//! Every request passes [`guard`] first: a `Host` that is not an IP literal, a localhost
//! name or a name in `serve.allowed_hosts` gets 403 (a DNS-rebinding page in a visitor's
//! browser cannot read the API), and every response carries `X-Content-Type-Options:
//! nosniff`, `X-Frame-Options: DENY`, `Referrer-Policy: no-referrer` and a
//! `Content-Security-Policy` that allows only the page's own script, style and API (the
//! page has no inline script). Connection limits and timeouts: [`connections`].
pub mod connections;
pub mod metrics;
pub mod stats;
pub mod tar1090;

use crate::listener::AcceptStats;
use crate::live::{unix_now, Snapshot, Subscriber};
use crate::telemetry::{Counter, Gauge, Registry};
use axum::extract::State;
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use std::convert::Infallible;
use std::sync::Arc;
use tokio_stream::wrappers::WatchStream;
use tokio_stream::{Stream, StreamExt};

/// A snapshot older than this means the pipeline has stalled.
pub const HEALTHY_SNAPSHOT_AGE_S: f64 = 5.0;


/// What the HTTP server needs to know about the site and the daemon.
#[derive(Debug, Clone)]
pub struct SiteInfo {
    /// The receiver, or the frame origin when it is not configured (`receiver.json`).
    pub receiver_lat: f64,
    pub receiver_lon: f64,
    pub version: String,
    /// Milliseconds between snapshots (tar1090 polls aircraft.json at this interval).
    pub refresh_ms: u64,
    /// The site as the daemon sees it (`/api/site`, drawn by the page).
    pub site: serde_json::Value,
}

impl SiteInfo {
    pub fn of(site: &crate::site::Site) -> Self {
        let r = site.receiver_or_origin();
        SiteInfo {
            receiver_lat: r.lat_deg,
            receiver_lon: r.lon_deg,
            version: format!("trajaird {}", env!("CARGO_PKG_VERSION")),
            refresh_ms: 1000,
            site: site.json(),
        }
    }
}

impl Default for SiteInfo {
    fn default() -> Self {
        Self::of(&crate::site::Site::kbtp())
    }
}

/// The HTTP server's own counters.
#[derive(Debug, Clone)]
pub struct HttpCounters {
    pub requests: Counter,
    pub connections: Gauge,
    pub accept: Arc<AcceptStats>,
}

impl HttpCounters {
    pub fn register(r: &Registry) -> Self {
        HttpCounters {
            requests: r.counter("trajaird_http_requests_total", "HTTP requests served.", Some(("http", "requests"))),
            connections: r.gauge("trajaird_http_connections", "HTTP connections open.", Some(("http", "connections"))),
            accept: AcceptStats::register(r, "http"),
        }
    }
}

#[derive(Clone)]
pub struct AppState {
    pub live: Subscriber,
    pub registry: Arc<Registry>,
    pub counters: HttpCounters,
    pub stats: Arc<stats::StatsHistory>,
    pub site: Arc<SiteInfo>,
    /// Disk and input health (None: not known here, e.g. in unit tests of the routes).
    pub health: Option<Arc<dyn crate::live::HealthSource>>,
}

/// Which `Host` headers the server answers (DNS rebinding: a hostile name resolving to the
/// box must not read its API from a visitor's browser).
#[derive(Debug, Clone, Default)]
pub struct HostPolicy {
    /// Extra names (lower case, no port), from `serve.allowed_hosts`.
    pub names: Vec<String>,
}

impl HostPolicy {
    pub fn new(names: &[String]) -> Self {
        HostPolicy { names: names.iter().map(|n| n.trim().trim_end_matches('.').to_ascii_lowercase()).collect() }
    }

    /// An IP literal (a rebinding attack needs a name), `localhost` and `*.localhost`, or a
    /// configured name; with or without a port. A request without `Host` (HTTP/1.0) passes.
    pub fn allows(&self, host: Option<&str>) -> bool {
        let Some(host) = host else { return true };
        let host = host.trim();
        let name = if let Some(rest) = host.strip_prefix('[') {
            // [v6]:port
            match rest.split_once(']') {
                Some((v6, _)) => return v6.parse::<std::net::Ipv6Addr>().is_ok(),
                None => return false,
            }
        } else {
            match host.rsplit_once(':') {
                Some((name, port)) if port.parse::<u16>().is_ok() => name,
                Some(_) => return false,
                None => host,
            }
        };
        let name = name.trim_end_matches('.').to_ascii_lowercase();
        if name.is_empty() {
            return false;
        }
        name.parse::<std::net::Ipv4Addr>().is_ok()
            || name == "localhost"
            || name.ends_with(".localhost")
            || self.names.contains(&name)
    }
}

/// The page's Content-Security-Policy: its own script, style, images and API only.
pub const CONTENT_SECURITY_POLICY: &str =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

/// Host check and security headers, around every route.
async fn guard(
    State(policy): State<Arc<HostPolicy>>,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let host = request.headers().get(header::HOST).map(|h| h.to_str().unwrap_or("\u{fffd}"));
    let mut response = if policy.allows(host) {
        next.run(request).await
    } else {
        (
            StatusCode::FORBIDDEN,
            "this server answers to its address, localhost and the names in serve.allowed_hosts\n",
        )
            .into_response()
    };
    let h = response.headers_mut();
    h.insert("x-content-type-options", HeaderValue::from_static("nosniff"));
    h.insert("x-frame-options", HeaderValue::from_static("DENY"));
    h.insert("referrer-policy", HeaderValue::from_static("no-referrer"));
    h.insert("content-security-policy", HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    response
}

impl AppState {
    pub fn new(live: Subscriber, registry: Arc<Registry>, site: SiteInfo) -> Self {
        let counters = HttpCounters::register(&registry);
        let stats = Arc::new(stats::StatsHistory::new(unix_now(), &registry));
        AppState { live, registry, counters, stats, site: Arc::new(site), health: None }
    }

    pub fn with_health(mut self, health: Arc<dyn crate::live::HealthSource>) -> Self {
        self.health = Some(health);
        self
    }

    fn health(&self) -> crate::live::Health {
        self.health.as_ref().map(|h| h.health()).unwrap_or_default()
    }
    fn snapshot(&self) -> Arc<Snapshot> {
        self.counters.requests.inc();
        self.live.borrow().clone()
    }
}

pub fn router(state: AppState, hosts: HostPolicy) -> Router {
    Router::new()
        .route("/", get(page_index))
        .route("/index.html", get(page_index))
        .route("/app.js", get(page_script))
        .route("/style.css", get(page_style))
        .route("/data/aircraft.json", get(aircraft_json))
        .route("/data/receiver.json", get(receiver_json))
        .route("/data/stats.json", get(stats_json))
        .route("/api/site", get(api_site))
        .route("/favicon.svg", get(favicon))
        .route("/favicon.ico", get(favicon))
        .route("/api/snapshot", get(api_snapshot))
        .route("/api/predictions", get(api_predictions))
        .route("/api/aircraft", get(api_aircraft))
        .route("/api/accuracy", get(api_accuracy))
        .route("/api/alerts", get(api_alerts))
        .route("/api/acas", get(api_acas))
        .route("/api/stream", get(api_stream))
        .route("/metrics", get(metrics_text))
        .route("/healthz", get(healthz))
        .with_state(state)
        .layer(axum::middleware::from_fn_with_state(Arc::new(hosts), guard))
}

/// Serves until `shutdown`, then closes gracefully (see [`connections`]).
pub async fn serve_with(
    listener: tokio::net::TcpListener,
    state: AppState,
    hosts: HostPolicy,
    limits: connections::Limits,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) {
    let sampler = {
        let stats = state.stats.clone();
        let registry = state.registry.clone();
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(stats::SAMPLE_EVERY);
            loop {
                tick.tick().await;
                stats.sample(unix_now(), &registry);
            }
        })
    };
    let acceptor = crate::listener::Acceptor::new(listener, "HTTP", state.counters.accept.clone());
    let open = state.counters.connections.clone();
    connections::serve(acceptor, router(state, hosts), limits, open, shutdown).await;
    sampler.abort();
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
    with_type(Json(s.stats.stats_json(unix_now(), &s.registry, &snap)), "application/json")
}
async fn api_site(State(s): State<AppState>) -> Response {
    s.counters.requests.inc();
    with_type(Json(&s.site.site), "application/json")
}
async fn favicon() -> Response {
    with_type(include_str!("../../web/favicon.svg"), "image/svg+xml")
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

/// A stream of event pairs sent one event after the other, in order.
struct EventPairs<S> {
    inner: std::pin::Pin<Box<S>>,
    next: Option<Event>,
}

impl<S: Stream<Item = (Event, Event)>> Stream for EventPairs<S> {
    type Item = Result<Event, Infallible>;

    fn poll_next(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<Option<Self::Item>> {
        if let Some(e) = self.next.take() {
            return std::task::Poll::Ready(Some(Ok(e)));
        }
        match self.inner.as_mut().poll_next(cx) {
            std::task::Poll::Ready(Some((first, second))) => {
                self.next = Some(second);
                std::task::Poll::Ready(Some(Ok(first)))
            }
            std::task::Poll::Ready(None) => std::task::Poll::Ready(None),
            std::task::Poll::Pending => std::task::Poll::Pending,
        }
    }
}

/// The alerts body: `/api/alerts` and the SSE `alerts` event.
fn alerts_json(snap: &Snapshot) -> serde_json::Value {
    serde_json::json!({ "now": snap.now, "model_id": snap.model_id, "alerts": snap.alerts, "scores": snap.alert_scores })
}

async fn api_alerts(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(Json(alerts_json(&snap)), "application/json")
}

async fn api_acas(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    with_type(Json(serde_json::json!({ "now": snap.now, "acas_ra": snap.acas })), "application/json")
}

async fn api_stream(State(s): State<AppState>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    s.counters.requests.inc();
    // WatchStream yields the current snapshot first, then each newer one; a slow client
    // simply skips intermediate snapshots (watch keeps only the latest). Each snapshot is
    // sent as a `snapshot` event, then an `alerts` event, both with its sequence number.
    let failed = |e: axum::Error| Event::default().event("error").data(format!("serialisation failed: {e}"));
    let pairs = WatchStream::new(s.live.clone()).map(move |snap| {
        let id = snap.seq.to_string();
        let snapshot = Event::default().event("snapshot").id(id.clone()).json_data(&*snap).unwrap_or_else(failed);
        let alerts = Event::default().event("alerts").id(id).json_data(alerts_json(&snap)).unwrap_or_else(failed);
        (snapshot, alerts)
    });
    let stream = EventPairs { inner: Box::pin(pairs), next: None };
    Sse::new(stream).keep_alive(KeepAlive::default())
}

async fn metrics_text(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    let now = unix_now();
    with_type(metrics::render(&s.registry, &snap, &s.health(), now), metrics::CONTENT_TYPE)
}

async fn healthz(State(s): State<AppState>) -> Response {
    let snap = s.snapshot();
    let now = unix_now();
    let age = now - snap.now;
    if !(snap.seq > 0 && age <= HEALTHY_SNAPSHOT_AGE_S) {
        return (
            StatusCode::SERVICE_UNAVAILABLE,
            format!("stale: snapshot {} is {:.1} s old (limit {HEALTHY_SNAPSHOT_AGE_S} s)\n", snap.seq, age),
        )
            .into_response();
    }
    let health = s.health();
    if health.degraded {
        return (StatusCode::SERVICE_UNAVAILABLE, format!("degraded: {}\n", health.reasons.join("; "))).into_response();
    }
    (StatusCode::OK, format!("ok: snapshot {} is {:.1} s old\n", snap.seq, age)).into_response()
}

#[cfg(test)]
mod tests;
