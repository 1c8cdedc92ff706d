//! METAR polling over HTTP(S) and the recorder's tolerant METAR reading.
//!
//! Source: the aviationweather.gov data API (`/api/data/metar?ids=KBTP&format=raw`,
//! reference `daemon.md` 3.1), at most once a minute, with a custom User-Agent, a global
//! timeout per request, exponential backoff after a failure (10 s doubling up to the poll
//! interval) and a staleness limit reported in the status.
//!
//! Every distinct report that comes back is stored raw; its parse result sits beside it
//! (station, observation time, wind in knots). Parsing is `trajair_core::metar` (WMO
//! No. 306 FM 15 / FMH-1 groups; never panics, lists what it could not read): a report
//! with any issue, or a NIL report, is stored with `parse_ok = 0` and the issues in
//! `parse_error`, and counted; never fatal.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, watch};
use trajair_core::metar::{MetarReport, SpeedUnit, Wind};

use crate::config::MetarConfig;
use crate::records::MetarRow;
use crate::schedule::Clock;
use crate::stream::StoreCommand;
use crate::telemetry::{Counter, Gauge, Registry};

fn knots(value: u16, unit: SpeedUnit) -> i32 {
    let v = f64::from(value);
    match unit {
        SpeedUnit::Knots => i32::from(value),
        // 1 kt = 1852 m/h exactly.
        SpeedUnit::MetresPerSecond => (v * 3600.0 / 1852.0).round() as i32,
        SpeedUnit::KilometresPerHour => (v * 1000.0 / 1852.0).round() as i32,
    }
}

/// Why a report is stored as not parsed (None: parsed).
fn parse_problem(report: &MetarReport) -> Option<String> {
    if report.nil {
        return Some("NIL report".into());
    }
    if report.issues.is_empty() && report.issues_dropped == 0 {
        return None;
    }
    let mut text: Vec<String> = report
        .issues
        .iter()
        .map(|i| format!("{:?} at byte {}", i.kind, i.at))
        .collect();
    if report.issues_dropped > 0 {
        text.push(format!("{} more", report.issues_dropped));
    }
    Some(text.join("; "))
}

/// Longest report kept: a METAR is a few hundred characters (FMH-1 caps a line at 80 in
/// the teletype days, remarks included a real report stays under 512). Anything longer is
/// not a report: it is stored cut at this length with a parse error, counted, and only the
/// cut text is ever served (status, snapshot, SSE).
pub const MAX_REPORT_BYTES: usize = 1024;

/// `raw` cut to at most `MAX_REPORT_BYTES` on a character boundary.
fn cut(raw: &str) -> &str {
    let mut end = raw.len().min(MAX_REPORT_BYTES);
    while !raw.is_char_boundary(end) {
        end -= 1;
    }
    &raw[..end]
}

/// Builds the stored row for one report.
pub fn to_row(raw: &str, station: &str, fetch_unix: f64) -> MetarRow {
    if raw.len() > MAX_REPORT_BYTES {
        return MetarRow {
            fetch_time: fetch_unix,
            station: station.to_string(),
            raw: cut(raw).to_string(),
            parse_error: Some(format!("report of {} bytes, longer than any METAR ({MAX_REPORT_BYTES}): stored cut, not parsed", raw.len())),
            obs_time: None,
            wind_dir_deg: None,
            wind_speed_kt: None,
            wind_gust_kt: None,
            wind_variable: false,
        };
    }
    let report = trajair_core::metar::parse(raw.as_bytes());
    let (wind_dir_deg, wind_speed_kt, wind_gust_kt, wind_variable) = match report.wind {
        Wind::NotReported | Wind::Missing { .. } => (None, None, None, false),
        Wind::Calm { .. } => (None, Some(0), None, false),
        Wind::Reported {
            direction_deg,
            speed,
            gust,
            unit,
            ..
        } => (
            direction_deg.map(i32::from),
            Some(knots(speed, unit)),
            gust.map(|g| knots(g, unit)),
            direction_deg.is_none(),
        ),
    };
    let reported_station = report.station_str();
    MetarRow {
        fetch_time: fetch_unix,
        station: if reported_station.is_empty() {
            station.to_string()
        } else {
            reported_station.to_string()
        },
        raw: raw.to_string(),
        parse_error: parse_problem(&report),
        obs_time: report
            .time
            .and_then(|t| t.resolve_unix(fetch_unix as i64))
            .map(|t| t as f64),
        wind_dir_deg,
        wind_speed_kt,
        wind_gust_kt,
        wind_variable,
    }
}

/// Poller counters, registered in the daemon's registry.
#[derive(Debug, Clone)]
pub struct MetarCounters {
    pub fetches: Counter,
    pub reports_stored: Counter,
    pub unchanged: Counter,
    pub http_errors: Counter,
    pub timeouts: Counter,
    pub transport_errors: Counter,
    pub parse_errors: Counter,
    /// Of those, "reports" longer than [`MAX_REPORT_BYTES`] (stored cut).
    pub too_long: Counter,
    pub empty_bodies: Counter,
    /// The newest report's observation (or fetch, if unparsed) time; NaN: none yet.
    pub latest: Gauge,
}

impl MetarCounters {
    pub fn register(r: &Registry) -> Self {
        let latest = r.gauge("trajaird_metar_latest_timestamp_seconds", "Observation time of the newest METAR fetched (Unix s).", None);
        latest.set(f64::NAN);
        MetarCounters {
            fetches: r.counter("trajaird_metar_fetches_total", "METAR requests made.", Some(("metar", "fetches"))),
            reports_stored: r.counter("trajaird_metar_reports_total", "New METAR reports stored.", Some(("metar", "reports_stored"))),
            unchanged: r.counter("trajaird_metar_unchanged_total", "Fetches that returned the report already stored.", Some(("metar", "unchanged"))),
            http_errors: r.counter("trajaird_metar_http_errors_total", "METAR fetches answered with an HTTP error.", Some(("metar", "http_errors"))),
            timeouts: r.counter("trajaird_metar_timeouts_total", "METAR fetches that timed out.", Some(("metar", "timeouts"))),
            transport_errors: r.counter("trajaird_metar_transport_errors_total", "METAR fetches that failed below HTTP.", Some(("metar", "transport_errors"))),
            parse_errors: r.counter("trajaird_metar_parse_errors_total", "METAR reports stored unparsed.", Some(("metar", "parse_errors"))),
            too_long: r.counter("trajaird_metar_too_long_total", "METAR 'reports' longer than any real one (stored cut).", Some(("metar", "too_long"))),
            empty_bodies: r.counter("trajaird_metar_empty_bodies_total", "METAR fetches with an empty body.", Some(("metar", "empty_bodies"))),
            latest,
        }
    }

    /// Age of the newest report, seconds; None before the first.
    pub fn age_s(&self, now_unix: f64) -> Option<f64> {
        let t = self.latest.get();
        t.is_finite().then(|| (now_unix - t).max(0.0))
    }
}

#[derive(Debug)]
enum FetchOutcome {
    Body(String),
    Status(u16),
    Timeout,
    Transport(String),
}

/// The METAR client: rustls with ring as its crypto provider, set here rather than taken
/// from a process default (so no path can panic for want of one), Mozilla's roots
/// (webpki-roots) in production.
// rustls deprecates its ring provider for lacking post-quantum key exchange; a METAR is
// public and TLS guards its integrity in transit, so ring's smaller build wins here.
#[allow(deprecated)]
fn http_agent(config: &MetarConfig, roots: ureq::tls::RootCerts) -> ureq::Agent {
    let tls = ureq::tls::TlsConfig::builder()
        .provider(ureq::tls::TlsProvider::Rustls)
        .unversioned_rustls_crypto_provider(Arc::new(rustls::crypto::ring::default_provider()))
        .root_certs(roots)
        .build();
    ureq::Agent::config_builder()
        .tls_config(tls)
        .timeout_global(Some(Duration::from_secs(config.timeout_s)))
        .user_agent(config.user_agent.as_str())
        .http_status_as_error(false)
        .build()
        .into()
}

fn fetch(agent: &ureq::Agent, url: &str) -> FetchOutcome {
    match agent.get(url).call() {
        Ok(mut response) => {
            let status = response.status().as_u16();
            if status != 200 {
                return FetchOutcome::Status(status);
            }
            match response.body_mut().with_config().limit(256 * 1024).read_to_string() {
                Ok(body) => FetchOutcome::Body(body),
                Err(ureq::Error::Timeout(_)) => FetchOutcome::Timeout,
                Err(e) => FetchOutcome::Transport(e.to_string()),
            }
        }
        Err(ureq::Error::Timeout(_)) => FetchOutcome::Timeout,
        Err(ureq::Error::Io(e)) if e.kind() == std::io::ErrorKind::TimedOut => {
            FetchOutcome::Timeout
        }
        Err(e) => FetchOutcome::Transport(e.to_string()),
    }
}

/// The newest report of a `format=raw` body: its first non-empty line.
fn newest_report(body: &str) -> Option<&str> {
    body.lines().map(str::trim).find(|l| !l.is_empty())
}

/// Polls forever; stores each new report while `recording` is true; publishes the newest
/// parsed report on `latest` (the wind for issue 7's predictor).
#[allow(clippy::too_many_arguments)]
pub async fn poll(
    config: MetarConfig,
    url: String,
    station: String,
    clock: Arc<dyn Clock>,
    recording: Arc<AtomicBool>,
    store: mpsc::Sender<StoreCommand>,
    stats: MetarCounters,
    latest: watch::Sender<Option<MetarRow>>,
) {
    let agent = http_agent(&config, ureq::tls::RootCerts::WebPki);
    let interval = Duration::from_secs(config.interval_s);
    let mut failures = 0u32;
    let mut last_raw: Option<String> = None;
    loop {
        stats.fetches.fetch_add(1, Ordering::Relaxed);
        let (a, target) = (agent.clone(), url.clone());
        let outcome = tokio::task::spawn_blocking(move || fetch(&a, &target))
            .await
            .unwrap_or_else(|e| FetchOutcome::Transport(e.to_string()));
        let ok = match outcome {
            FetchOutcome::Body(body) => match newest_report(&body) {
                None => {
                    stats.empty_bodies.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(%url, "METAR server returned an empty body");
                    false
                }
                Some(raw) if last_raw.as_deref() == Some(raw) => {
                    stats.unchanged.fetch_add(1, Ordering::Relaxed);
                    true
                }
                Some(raw) => {
                    let fetched = clock.now_unix();
                    let row = to_row(raw, &station, fetched);
                    if raw.len() > MAX_REPORT_BYTES {
                        stats.too_long.fetch_add(1, Ordering::Relaxed);
                    }
                    if let Some(e) = &row.parse_error {
                        stats.parse_errors.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(raw = row.raw, error = %e, "METAR did not parse; stored raw");
                    } else {
                        tracing::info!(raw, "new METAR");
                    }
                    let t = row.obs_time.unwrap_or(fetched);
                    stats.latest.set(t);
                    last_raw = Some(raw.to_string());
                    if recording.load(Ordering::Relaxed) {
                        if store.send(StoreCommand::Metar(row.clone())).await.is_err() {
                            return; // the writer is gone: shutting down
                        }
                        stats.reports_stored.fetch_add(1, Ordering::Relaxed);
                    }
                    latest.send_replace(Some(row));
                    true
                }
            },
            FetchOutcome::Status(status) => {
                stats.http_errors.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(status, %url, "METAR server answered with an error");
                false
            }
            FetchOutcome::Timeout => {
                stats.timeouts.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(timeout_s = config.timeout_s, %url, "METAR fetch timed out");
                false
            }
            FetchOutcome::Transport(error) => {
                stats.transport_errors.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(%error, %url, "METAR fetch failed");
                false
            }
        };
        let delay = if ok {
            failures = 0;
            interval
        } else {
            failures = failures.saturating_add(1);
            // 10 s doubling, never longer than the interval (or shorter, in tests).
            let base = Duration::from_secs(10).min(interval);
            (base * 2u32.saturating_pow(failures.min(16) - 1)).min(interval)
        };
        tokio::time::sleep(delay).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The client speaks TLS with its ring provider: a real handshake against `openssl
    /// s_server` on loopback with a certificate made for the test (its own root), and a
    /// refusal of the same server under the production roots (the certificate is not
    /// theirs). Needs the openssl command (every Debian has it; CI requires it).
    #[test]
    fn https_handshake_with_the_ring_provider() {
        use std::process::{Command, Stdio};
        if Command::new("openssl").arg("version").output().is_err() {
            assert!(std::env::var_os("CI").is_none(), "openssl is required in CI");
            eprintln!("openssl not installed: TLS test not run");
            return;
        }
        let dir = std::env::temp_dir().join(format!("trajaird-tls-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A CA of the test's own and a localhost certificate it signs.
        let (ca, ca_key, cert, key, csr) = (dir.join("ca.pem"), dir.join("ca-key.pem"), dir.join("cert.pem"), dir.join("key.pem"), dir.join("req.pem"));
        let ext = dir.join("ext.cnf");
        std::fs::write(&ext, "subjectAltName=DNS:localhost\nbasicConstraints=critical,CA:FALSE\n").unwrap();
        let openssl = |args: Vec<std::ffi::OsString>| {
            let ok = Command::new("openssl").args(args).stdout(Stdio::null()).stderr(Stdio::null()).status().unwrap();
            assert!(ok.success());
        };
        let os = |v: &[&dyn AsRef<std::ffi::OsStr>]| v.iter().map(|a| a.as_ref().to_os_string()).collect::<Vec<_>>();
        openssl(os(&[&"req", &"-x509", &"-newkey", &"ec", &"-pkeyopt", &"ec_paramgen_curve:P-256", &"-nodes", &"-days", &"2", &"-subj", &"/CN=trajaird test CA", &"-keyout", &ca_key, &"-out", &ca]));
        openssl(os(&[&"req", &"-newkey", &"ec", &"-pkeyopt", &"ec_paramgen_curve:P-256", &"-nodes", &"-subj", &"/CN=localhost", &"-keyout", &key, &"-out", &csr]));
        openssl(os(&[&"x509", &"-req", &"-in", &csr, &"-CA", &ca, &"-CAkey", &ca_key, &"-CAcreateserial", &"-days", &"2", &"-extfile", &ext, &"-out", &cert]));
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let mut server = Command::new("openssl")
            .args(["s_server", "-quiet", "-www", "-accept", &port.to_string()])
            .arg("-cert").arg(&cert).arg("-key").arg(&key)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let pem = std::fs::read(&ca).unwrap();
        let root = ureq::tls::Certificate::from_pem(&pem).unwrap();
        let agent = http_agent(&MetarConfig::default(), ureq::tls::RootCerts::Specific(Arc::new(vec![root])));
        let url = format!("https://localhost:{port}/");
        // s_server needs a moment to listen.
        let mut outcome = FetchOutcome::Timeout;
        for _ in 0..50 {
            outcome = fetch(&agent, &url);
            if matches!(outcome, FetchOutcome::Body(_)) {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let production = fetch(&http_agent(&MetarConfig::default(), ureq::tls::RootCerts::WebPki), &url);
        let _ = server.kill();
        let _ = server.wait();
        let _ = std::fs::remove_dir_all(&dir);
        match outcome {
            FetchOutcome::Body(body) => assert!(body.contains("s_server") || body.contains("Ciphers"), "{body}"),
            other => panic!("no TLS body: {other:?}"),
        }
        assert!(matches!(production, FetchOutcome::Transport(_)), "a certificate outside the roots must be refused: {production:?}");
    }

    const FETCH: f64 = 1_797_364_800.0; // 2026-12-15T20:00:00Z

    #[test]
    fn parsed_report_fills_the_columns() {
        let row = to_row("METAR KBTP 151953Z AUTO 27012G20KT 10SM CLR 05/M03 A3002 RMK AO2=", "KBTP", FETCH);
        assert_eq!(row.parse_error, None);
        assert_eq!(row.station, "KBTP");
        assert_eq!(row.obs_time, Some(FETCH - 7.0 * 60.0));
        assert_eq!((row.wind_dir_deg, row.wind_speed_kt, row.wind_gust_kt), (Some(270), Some(12), Some(20)));
        let vrb = to_row("SPECI KBTP 151953Z VRB03KT 10SM", "KBTP", FETCH);
        assert!(vrb.wind_variable && vrb.wind_dir_deg.is_none() && vrb.wind_speed_kt == Some(3));
        let mps = to_row("UUEE 151300Z 33004MPS 300V360 CAVOK M05/M10 Q1025 NOSIG", "KBTP", FETCH);
        assert_eq!((mps.station.as_str(), mps.wind_speed_kt), ("UUEE", Some(8)));
        let calm = to_row("KBTP 140053Z AUTO 00000KT 10SM CLR", "KBTP", FETCH);
        assert_eq!((calm.wind_dir_deg, calm.wind_speed_kt), (None, Some(0)));
    }

    #[test]
    fn an_overlong_report_is_cut_counted_as_an_error_and_never_parsed() {
        let huge = format!("KBTP 151953Z 27012G20KT {}", "RMK ".repeat(62_500));
        assert!(huge.len() > 250_000);
        let row = to_row(&huge, "KBTP", 1_700_000_000.0);
        assert_eq!(row.raw.len(), MAX_REPORT_BYTES);
        assert!(huge.starts_with(&row.raw));
        assert!(row.parse_error.as_deref().unwrap().contains("longer than any METAR"));
        assert_eq!((row.obs_time, row.wind_dir_deg), (None, None));
        // Multi-byte text is cut on a character boundary.
        let row = to_row(&"é".repeat(2000), "KBTP", 0.0);
        assert!(row.raw.len() <= MAX_REPORT_BYTES && row.raw.chars().all(|c| c == 'é'));
        // A report of normal length is parsed as before.
        assert!(to_row("KBTP 151953Z 27012G20KT 10SM CLR 05/M03 A3012", "KBTP", 1_700_000_000.0).parse_error.is_none());
    }

    #[test]
    fn unparsable_reports_keep_their_raw_text_and_say_why() {
        let row = to_row("<html>maintenance</html>", "KBTP", FETCH);
        assert!(row.parse_error.is_some());
        assert_eq!(row.raw, "<html>maintenance</html>");
        assert_eq!(row.station, "KBTP", "configured station when none is readable");
        let nil = to_row("KBTP 161553Z NIL", "KBTP", FETCH);
        assert_eq!(nil.parse_error.as_deref(), Some("NIL report"));
    }

    #[test]
    fn every_example_of_the_shared_fixture_gives_a_row() {
        let text = include_str!("../../tests/fixtures/metar_examples.txt");
        let mut parsed = 0;
        for line in text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
            let row = to_row(line, "KBTP", FETCH);
            assert_eq!(row.raw, line);
            parsed += usize::from(row.parse_error.is_none());
        }
        assert!(parsed >= 10, "{parsed}");
    }
}
