//! Tests of the HTTP server against a real listener on loopback.
use super::*;
use crate::live::*;
use serde_json::Value;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A fixture picture: three aircraft (one stale beyond readsb's keep rules, one without
/// position), one prediction with 2 samples, a stale wind.
pub(crate) fn fixture_snapshot(now: f64) -> Snapshot {
    let mut a = crate::live::tests::test_aircraft(0xA1279F);
    a.flight = Some("N123AB".into());
    a.squawk = Some("1200".into());
    a.category = Some("A1".into());
    a.alt_baro = Some(AltBaro::Feet(2200));
    a.alt_geom = Some(2350);
    a.gs = Some(92.04);
    a.track = Some(251.9);
    a.baro_rate = Some(-448);
    a.lat = Some(40.7801234567);
    a.lon = Some(-79.9512);
    a.last_seen_unix = now - 0.4;
    a.last_pos_unix = Some(now - 0.9);
    a.messages = 811;
    a.rssi = Some(-12.34);
    a.runway_km = Some([0.9, 0.4, 0.67]);
    let mut b = crate::live::tests::test_aircraft(0xABCDEF);
    b.alt_baro = Some(AltBaro::Ground);
    b.last_seen_unix = now - 3.0;
    b.messages = 4;
    let mut gone = crate::live::tests::test_aircraft(0x123456);
    gone.last_seen_unix = now - 45.0;
    gone.lat = Some(40.7);
    gone.lon = Some(-79.9);
    gone.last_pos_unix = Some(now - 61.0);
    let point = |k: u32| PredictedPoint {
        dt_s: 10 * k,
        lat: 40.78 + 0.001 * k as f64,
        lon: -79.95,
        alt_ft: 2200.0,
        x_km: 0.9 + 0.1 * k as f64,
        y_km: 0.4,
        z_km: 0.67,
    };
    let prediction = AircraftPrediction {
        hex: "a1279f".into(),
        t0: now - 1.0,
        model_id: "fixture".into(),
        seed: 7,
        wind: WindState { status: WindStatus::Stale, x_mps: -3.0, y_mps: 1.0, from_deg: Some(250.0), speed_kt: Some(6.0), observed_unix: Some(now - 7200.0), age_s: Some(7200.0), raw: Some("KBTP 141953Z 25006KT 10SM CLR 05/M03 A3012".into()) },
        samples: vec![(1..=12).map(point).collect(), (1..=12).map(point).collect()],
    };
    let mut s = Snapshot::empty(now);
    s.seq = 3;
    s.messages = 815;
    s.model_id = "fixture".into();
    s.samples_per_prediction = 2;
    s.wind = prediction.wind.clone();
    s.aircraft = vec![a, b, gone];
    s.predictions = vec![prediction];
    s.accuracy = AccuracyReport {
        hourly: vec![AccuracyBucket { start: 1_765_756_800, windows: 5, ade_km: 0.5, fde_km: 1.25 }],
        daily: vec![AccuracyBucket { start: 1_765_756_800, windows: 5, ade_km: 0.5, fde_km: 1.25 }],
        total_windows: 5,
        pending: 2,
    };
    s
}

struct Server {
    addr: SocketAddr,
    publisher: Publisher,
    /// The components' counters, registered as the daemon registers them.
    ingest: crate::ingest::IngestCounters,
    store: crate::store::StoreCounters,
    predict: crate::predict::PredictCounters,
    http: HttpCounters,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

async fn start(snapshot: Snapshot) -> Server {
    start_with(snapshot, HostPolicy::default(), connections::Limits::default()).await
}

async fn start_with(snapshot: Snapshot, hosts: HostPolicy, limits: connections::Limits) -> Server {
    start_serving(snapshot, hosts, limits, SiteInfo::default()).await
}

/// A server for another field than KBTP (its `/api/site` is `site`'s).
async fn start_with_site(snapshot: Snapshot, site: &crate::site::Site) -> Server {
    start_serving(snapshot, HostPolicy::default(), connections::Limits::default(), SiteInfo::of(site)).await
}

async fn start_serving(snapshot: Snapshot, hosts: HostPolicy, limits: connections::Limits, site: SiteInfo) -> Server {
    let (publisher, rx) = channel(snapshot.now);
    publisher.publish(snapshot);
    let registry = crate::telemetry::Registry::new();
    let (ingest, store, predict) = (
        crate::ingest::IngestCounters::register(&registry),
        crate::store::StoreCounters::register(&registry),
        crate::predict::PredictCounters::register(&registry),
    );
    let state = AppState::new(rx, registry.clone(), site);
    let http = state.counters.clone();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(serve_with(listener, state, hosts, limits, async move {
        let _ = stopped.await;
    }));
    Server { addr, publisher, ingest, store, predict, http, stop: Some(stop) }
}

/// One raw request; (status, head) of the response.
async fn raw_request(addr: SocketAddr, request: &str) -> (u16, String) {
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    stream.write_all(request.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), stream.read_to_end(&mut raw)).await.unwrap().unwrap();
    let text = String::from_utf8_lossy(&raw).into_owned();
    let head = text.split_once("\r\n\r\n").map_or(text.as_str(), |(h, _)| h).to_string();
    (head.split_whitespace().nth(1).unwrap_or("0").parse().unwrap_or(0), head)
}

#[test]
fn host_policy_takes_ip_literals_localhost_and_configured_names_only() {
    let p = HostPolicy::new(&["Adsb-Box.local".to_string()]);
    for ok in ["127.0.0.1", "127.0.0.1:8080", "192.168.1.20:80", "[::1]:8080", "[fe80::1]", "localhost", "LOCALHOST:8080", "box.localhost", "adsb-box.local", "adsb-box.local.:8080"] {
        assert!(p.allows(Some(ok)), "{ok}");
    }
    for bad in ["attacker.example", "attacker.example:8080", "127.0.0.1.attacker.example", "localhost.attacker.example", "", ":8080", "[::1", "host:port", "adsb-box.local.evil"] {
        assert!(!p.allows(Some(bad)), "{bad}");
    }
    assert!(p.allows(None), "HTTP/1.0 without Host");
}

#[tokio::test]
async fn foreign_host_headers_are_refused_and_every_response_has_the_security_headers() {
    let server = start(fixture_snapshot(unix_now())).await;
    let get = |host: &str, path: &str| format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n");
    // DNS rebinding: a hostile name resolving to the box.
    let (status, head) = raw_request(server.addr, &get("attacker.example", "/api/snapshot")).await;
    assert_eq!(status, 403, "{head}");
    let (status, _) = raw_request(server.addr, &get("attacker.example:8080", "/data/aircraft.json")).await;
    assert_eq!(status, 403);
    for (host, path, want) in [("localhost:8080", "/api/snapshot", 200), ("127.0.0.1", "/", 200), ("[::1]:8080", "/nope", 404), ("attacker.example", "/", 403)] {
        let (status, head) = raw_request(server.addr, &get(host, path)).await;
        assert_eq!(status, want, "{host} {path}: {head}");
        let head = head.to_ascii_lowercase();
        for h in ["x-content-type-options: nosniff", "x-frame-options: deny", "referrer-policy: no-referrer", "content-security-policy: default-src 'self'; script-src 'self'"] {
            assert!(head.contains(h), "{h} missing for {host} {path}: {head}");
        }
    }
}

#[tokio::test]
async fn the_page_has_no_inline_script_or_style_the_policy_would_block() {
    let server = start(fixture_snapshot(unix_now())).await;
    let (_, _, page) = http_get(server.addr, "/").await;
    let lower = page.to_ascii_lowercase();
    let scripts: Vec<&str> = lower.split("<script").skip(1).collect();
    assert!(!scripts.is_empty());
    for s in scripts {
        let tag_end = s.find('>').unwrap();
        assert!(s[..tag_end].contains("src="), "inline <script>: {s}");
        assert!(s[tag_end + 1..].trim_start().starts_with("</script"), "inline script body: {s}");
    }
    assert!(!lower.contains("<style"), "inline <style>");
    assert!(!lower.contains(" style=\""), "inline style attribute");
    assert!(!lower.split_whitespace().any(|w| w.starts_with("on") && w.contains("=\"")), "inline event handler");
}

#[tokio::test]
async fn silent_connections_are_closed_and_the_cap_keeps_room_for_real_requests() {
    let limits = connections::Limits { max_connections: 8, header_timeout: Duration::from_millis(800), write_timeout: Duration::from_secs(5) };
    let server = start_with(fixture_snapshot(unix_now()), HostPolicy::default(), limits).await;
    // 40 sockets that never send a byte: far over the cap.
    let mut silent = Vec::new();
    for _ in 0..40 {
        silent.push(tokio::net::TcpStream::connect(server.addr).await.unwrap());
    }
    // A real request still gets its answer: the oldest silent socket made room for it.
    let started = std::time::Instant::now();
    let (status, _, _) = http_get(server.addr, "/healthz").await;
    assert_eq!(status, 200);
    assert!(started.elapsed() < Duration::from_secs(5), "{:?}", started.elapsed());
    let open = server.http.connections.get() as u64;
    assert!(open <= 9, "{open} connections open over a cap of 8");
    let shed = server.http.accept.evicted.get() + server.http.accept.refused_at_cap.get();
    assert!(shed >= 30, "{shed} shed");
    // After the header timeout every silent socket is closed by the server (EOF).
    tokio::time::sleep(Duration::from_millis(1500)).await;
    for mut s in silent {
        let mut buf = [0u8; 16];
        let n = tokio::time::timeout(Duration::from_secs(3), s.read(&mut buf)).await.expect("closed by the server");
        assert!(matches!(n, Ok(0) | Err(_)), "{n:?}");
    }
    // A slowloris client (a header trickling in) is cut at the timeout too.
    let mut slow = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    let started = std::time::Instant::now();
    let mut closed = false;
    for b in b"GET /healthz HTTP/1.1\r\nHost: localhost\r\nX-Slow: aaaaaaaaaaaaaaaaaaaaaaaaaaaa" {
        if slow.write_all(&[*b]).await.is_err() {
            closed = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let mut buf = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(3), slow.read_to_end(&mut buf)).await;
    assert!(closed || started.elapsed() < Duration::from_secs(6), "slowloris held the connection");
    assert!(!String::from_utf8_lossy(&buf).contains(" 200 "), "a trickled head must not be served");
    let (status, _, _) = http_get(server.addr, "/healthz").await;
    assert_eq!(status, 200);
}

impl Server {
    fn publisher_snapshot(&self) -> Snapshot {
        (*self.publisher.latest()).clone()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}

/// A minimal HTTP/1.1 GET (Connection: close) so the tests need no client crate.
pub(crate) async fn http_get(addr: SocketAddr, path: &str) -> (u16, String, String) {
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    let req = format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    stream.write_all(req.as_bytes()).await.unwrap();
    let mut raw = Vec::new();
    tokio::time::timeout(Duration::from_secs(10), stream.read_to_end(&mut raw)).await.unwrap().unwrap();
    let text = String::from_utf8(raw).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").unwrap();
    let status: u16 = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    let body = if head.to_ascii_lowercase().contains("transfer-encoding: chunked") { dechunk(body) } else { body.to_string() };
    (status, head.to_string(), body)
}

fn dechunk(mut body: &str) -> String {
    let mut out = String::new();
    loop {
        let (size, rest) = body.split_once("\r\n").unwrap();
        let n = usize::from_str_radix(size.trim(), 16).unwrap();
        if n == 0 {
            return out;
        }
        out.push_str(&rest[..n]);
        body = &rest[n + 2..];
    }
}

async fn get_json(addr: SocketAddr, path: &str) -> Value {
    let (status, head, body) = http_get(addr, path).await;
    assert_eq!(status, 200, "{path}: {head}");
    assert!(head.to_ascii_lowercase().contains("content-type: application/json"), "{head}");
    serde_json::from_str(&body).unwrap()
}

/// Per aircraft, the keys tar1090's history pruner keeps (daemon.md 1.2), with the types
/// tar1090 reads them as.
fn assert_tar1090_fields(a: &Value) {
    let hex = a["hex"].as_str().expect("hex");
    let digits = hex.trim_start_matches('~');
    assert!(digits.len() == 6 && digits.chars().all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()), "{hex}");
    assert!(a["seen"].as_f64().expect("seen") >= 0.0);
    assert!(a["messages"].as_u64().is_some());
    assert!(a["mlat"].is_array() && a["tisb"].is_array());
    assert!(a["type"].is_string());
    if let Some(alt) = a.get("alt_baro") {
        assert!(alt.is_i64() || alt == "ground", "{alt}");
    }
    if a.get("lat").is_some() {
        assert!(a["lat"].as_f64().unwrap().abs() <= 90.0);
        assert!(a["lon"].as_f64().unwrap().abs() <= 180.0);
        assert!(a["seen_pos"].as_f64().unwrap() >= 0.0);
    }
    if let Some(f) = a.get("flight") {
        assert_eq!(f.as_str().unwrap().len(), 8, "readsb pads flight to 8");
    }
}

#[tokio::test]
async fn aircraft_json_holds_the_tar1090_contract_for_every_aircraft() {
    let now = unix_now();
    let server = start(fixture_snapshot(now)).await;
    let v = get_json(server.addr, "/data/aircraft.json").await;
    assert!((v["now"].as_f64().unwrap() - now).abs() < 0.1);
    assert_eq!(v["messages"], 815);
    let list = v["aircraft"].as_array().unwrap();
    // The third aircraft is past both keep limits (30 s any message, 60 s position).
    assert_eq!(list.len(), 2, "{v}");
    for a in list {
        assert_tar1090_fields(a);
    }
    let a = &list[0];
    assert_eq!(a["hex"], "a1279f");
    assert_eq!(a["flight"], "N123AB  ");
    assert_eq!(a["alt_baro"], 2200);
    assert_eq!(a["lat"], 40.780123);
    assert_eq!(a["seen_pos"], 0.9);
    assert_eq!(a["seen"], 0.4);
    assert_eq!(a["gs"], 92.0);
    assert_eq!(a["rssi"], -12.3);
    assert_eq!(list[1]["alt_baro"], "ground");
    assert!(list[1].get("lat").is_none() && list[1].get("seen_pos").is_none());
    // tar1090 samples aircraft.json every 8 s and drops aircraft with seen >= 10.
    assert!(list.iter().all(|a| a["seen"].as_f64().unwrap() < 10.0));
}

#[tokio::test]
async fn receiver_json_makes_tar1090_poll_plain_json() {
    let server = start(fixture_snapshot(unix_now())).await;
    let v = get_json(server.addr, "/data/receiver.json").await;
    assert_eq!(v["refresh"], 1000);
    assert!(v["version"].as_str().unwrap().starts_with("trajaird"));
    assert_eq!(v["lat"], KBTP_RECEIVER_LAT);
    assert_eq!(v["lon"], KBTP_RECEIVER_LON);
    assert_eq!(v["history"], 0);
    for flag in ["binCraft", "zstd", "reapi", "globeIndexGrid", "readsb"] {
        assert!(v.get(flag).is_none(), "{flag} must be absent");
    }
}

/// What graphs1090's `dump1090.py` reads (daemon.md 1.3), done the way it does: direct
/// indexing that fails on a missing key, then the arithmetic it graphs.
#[tokio::test]
async fn a_graphs1090_style_consumer_reads_stats_receiver_and_aircraft() {
    let now = unix_now();
    let server = start(fixture_snapshot(now)).await;
    let t = &server.ingest;
    t.frames[trajair_core::framing::FrameKind::ModeSLong.index()].add(900);
    t.frames[trajair_core::framing::FrameKind::ModeSShort.index()].add(100);
    t.modes_decoded.add(950);
    t.modes_crc_repaired.add(30);
    t.modes_rejected.add(50);
    t.cpr_global_ok.add(120);
    t.cpr_local_ok.add(80);
    t.aircraft_seen.add(3);
    t.tracks_single_message.add(1);

    let stats = get_json(server.addr, "/data/stats.json").await;
    let receiver = get_json(server.addr, "/data/receiver.json").await;
    let aircraft = get_json(server.addr, "/data/aircraft.json").await;
    let need = |v: &Value, path: &[&str]| -> Value {
        let mut cur = v;
        for k in path {
            cur = cur.get(*k).unwrap_or_else(|| panic!("missing key {path:?}"));
        }
        cur.clone()
    };
    for period in ["latest", "last1min", "last5min", "last15min", "total"] {
        for group in ["local", "cpr", "tracks", "cpu"] {
            assert!(need(&stats, &[period, group]).is_object(), "{period}.{group}");
        }
        assert!(need(&stats, &[period, "start"]).as_f64().unwrap() <= need(&stats, &[period, "end"]).as_f64().unwrap());
    }
    let accepted: u64 = need(&stats, &["total", "local", "accepted"]).as_array().unwrap().iter().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(accepted, 950);
    assert_eq!(need(&stats, &["total", "local", "accepted"])[1], 30);
    let remote: u64 = need(&stats, &["total", "remote", "accepted"]).as_array().unwrap().iter().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(remote, 0);
    let positions = need(&stats, &["total", "cpr", "global_ok"]).as_u64().unwrap() + need(&stats, &["total", "cpr", "local_ok"]).as_u64().unwrap();
    assert_eq!(positions, 200);
    assert_eq!(need(&stats, &["total", "tracks", "all"]), 3);
    assert_eq!(need(&stats, &["total", "tracks", "single_message"]), 1);
    assert_eq!(need(&stats, &["total", "local", "bad"]), 50);
    assert_eq!(need(&stats, &["total", "local", "modes"]), 1000);
    for k in ["demod", "reader", "background"] {
        assert!(need(&stats, &["total", "cpu", k]).as_u64().is_some());
    }
    assert!(need(&receiver, &["lat"]).as_f64().is_some() && need(&receiver, &["lon"]).as_f64().is_some());
    // graphs1090 counts rssi of aircraft with messages > 4 and seen < 30, and positions.
    let list = need(&aircraft, &["aircraft"]);
    let strong: Vec<f64> = list.as_array().unwrap().iter()
        .filter(|a| a["messages"].as_u64().unwrap() > 4 && a["seen"].as_f64().unwrap() < 30.0)
        .filter_map(|a| a.get("rssi").and_then(Value::as_f64))
        .collect();
    assert_eq!(strong, vec![-12.3]);
    let with_pos = list.as_array().unwrap().iter().filter(|a| a.get("lat").is_some() && a["seen_pos"].as_f64().unwrap() < 60.0).count();
    assert_eq!(with_pos, 1);
}

#[test]
fn stats_periods_are_differences_of_samples() {
    let t = crate::telemetry::Registry::new();
    let c = crate::ingest::IngestCounters::register(&t);
    let h = stats::StatsHistory::new(1000.0, &t);
    c.modes_decoded.add(100);
    h.sample(1010.0, &t);
    c.modes_decoded.add(30);
    h.sample(1020.0, &t);
    c.modes_decoded.add(5);
    let v = h.stats_json(1025.0, &t, &Snapshot::empty(1025.0));
    assert_eq!(v["latest"]["messages"], 5);
    assert_eq!(v["latest"]["start"], 1020.0);
    assert_eq!(v["last1min"]["messages"], 135);
    assert_eq!(v["total"]["messages"], 135);
    assert_eq!(v["total"]["start"], 1000.0);
}

/// A small parser of the text exposition format: every line is a comment, blank, or
/// `name{labels} value` with a legal name and a float value; TYPE precedes samples.
fn parse_exposition(text: &str) -> Vec<(String, String, f64)> {
    let mut typed = std::collections::HashMap::new();
    let mut samples = Vec::new();
    for line in text.lines() {
        if line.is_empty() || line.starts_with("# HELP ") {
            continue;
        }
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.split_once(' ').unwrap();
            assert!(["counter", "gauge", "histogram"].contains(&kind), "{line}");
            assert!(typed.insert(name.to_string(), kind.to_string()).is_none(), "TYPE twice: {line}");
            continue;
        }
        assert!(!line.starts_with('#'), "{line}");
        let (series, value) = line.rsplit_once(' ').unwrap();
        let value: f64 = match value { "+Inf" => f64::INFINITY, "NaN" => f64::NAN, v => v.parse().unwrap_or_else(|_| panic!("{line}")) };
        let (name, labels) = match series.split_once('{') {
            Some((n, l)) => (n, l.strip_suffix('}').unwrap()),
            None => (series, ""),
        };
        assert!(name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':'), "{line}");
        let family = ["_bucket", "_sum", "_count"].iter().find_map(|s| name.strip_suffix(s).filter(|f| typed.get(*f).map(String::as_str) == Some("histogram"))).unwrap_or(name);
        assert!(typed.contains_key(family), "sample before TYPE: {line}");
        if typed[family] == "counter" {
            assert!(name.ends_with("_total"), "{line}");
        }
        samples.push((name.to_string(), labels.to_string(), value));
    }
    samples
}

#[tokio::test]
async fn metrics_are_valid_exposition_with_every_required_family() {
    let now = unix_now();
    let server = start(fixture_snapshot(now)).await;
    let t = &server.ingest;
    t.frames[trajair_core::framing::FrameKind::ModeSLong.index()].add(12);
    t.modes_crc_repaired.add(2);
    t.modes_rejected.add(5);
    t.resyncs.add(1);
    server.predict.inference_latency.observe(0.004);
    server.predict.inference_latency.observe(0.020);
    server.store.commit_latency.observe(0.0015);
    server.store.queue_depth.set_u64(17);
    let (status, head, body) = http_get(server.addr, "/metrics").await;
    assert_eq!(status, 200);
    assert!(head.contains("text/plain; version=0.0.4"), "{head}");
    let samples = parse_exposition(&body);
    let get = |name: &str, labels: &str| samples.iter().find(|(n, l, _)| n == name && l == labels).map(|s| s.2).unwrap_or_else(|| panic!("{name}{{{labels}}} missing"));
    assert_eq!(get("trajaird_frames_total", "type=\"mode_s_long\""), 12.0);
    assert_eq!(get("trajaird_frames_total", "type=\"uat_downlink\""), 0.0);
    assert_eq!(get("trajaird_crc_repaired_total", ""), 2.0);
    assert_eq!(get("trajaird_crc_rejected_total", ""), 5.0);
    assert_eq!(get("trajaird_resyncs_total", ""), 1.0);
    assert_eq!(get("trajaird_queue_depth", "queue=\"store\""), 17.0);
    assert!((get("trajaird_metar_age_seconds", "") - 7200.0).abs() < 2.0);
    assert_eq!(get("trajaird_wind_status", "status=\"stale\""), 1.0);
    assert_eq!(get("trajaird_inference_seconds_count", ""), 2.0);
    assert_eq!(get("trajaird_inference_seconds_bucket", "le=\"0.005\""), 1.0);
    assert_eq!(get("trajaird_inference_seconds_bucket", "le=\"0.025\""), 2.0);
    assert_eq!(get("trajaird_inference_seconds_bucket", "le=\"+Inf\""), 2.0);
    assert_eq!(get("trajaird_db_commit_seconds_count", ""), 1.0);
    assert_eq!(get("trajaird_frame_to_prediction_seconds_count", ""), 0.0);
    assert_eq!(get("trajaird_accuracy_ade_km", "window=\"hour\""), 0.5);
    assert_eq!(get("trajaird_accuracy_fde_km", "window=\"day\""), 1.25);
    assert_eq!(get("trajaird_aircraft_predicted", ""), 1.0);
    // Buckets are cumulative.
    let buckets: Vec<f64> = samples.iter().filter(|(n, _, _)| n == "trajaird_inference_seconds_bucket").map(|s| s.2).collect();
    assert!(buckets.windows(2).all(|w| w[0] <= w[1]));
}

#[tokio::test]
async fn predictions_give_n_samples_of_12_points_in_both_frames() {
    let server = start(fixture_snapshot(unix_now())).await;
    let v = get_json(server.addr, "/api/predictions").await;
    assert_eq!(v["model_id"], "fixture");
    assert_eq!(v["wind"]["status"], "stale");
    let p = &v["predictions"][0];
    assert_eq!(p["hex"], "a1279f");
    assert_eq!(p["wind"]["status"], "stale");
    let samples = p["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 2);
    for s in samples {
        let pts = s.as_array().unwrap();
        assert_eq!(pts.len(), 12);
        for (k, pt) in pts.iter().enumerate() {
            assert_eq!(pt["dt_s"], 10 * (k as u64 + 1));
            for key in ["lat", "lon", "alt_ft", "x_km", "y_km", "z_km"] {
                assert!(pt[key].as_f64().is_some(), "{key}");
            }
        }
    }
    let a = get_json(server.addr, "/api/aircraft").await;
    assert_eq!(a["aircraft"].as_array().unwrap().len(), 3);
    let acc = get_json(server.addr, "/api/accuracy").await;
    assert_eq!(acc["accuracy"]["hourly"][0]["windows"], 5);
}

#[tokio::test]
async fn healthz_reports_a_stalled_pipeline() {
    let server = start(fixture_snapshot(unix_now())).await;
    let (status, _, body) = http_get(server.addr, "/healthz").await;
    assert_eq!(status, 200, "{body}");
    let mut old = fixture_snapshot(unix_now() - 30.0);
    old.seq = 4;
    server.publisher.publish(old);
    let (status, _, body) = http_get(server.addr, "/healthz").await;
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("stale"));
}

#[tokio::test]
async fn unknown_paths_and_methods_are_refused() {
    let server = start(fixture_snapshot(unix_now())).await;
    let (status, _, _) = http_get(server.addr, "/data/../etc/passwd").await;
    assert_eq!(status, 404);
    let (status, _, _) = http_get(server.addr, "/nope").await;
    assert_eq!(status, 404);
    let mut stream = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(b"POST /data/aircraft.json HTTP/1.1\r\nHost: localhost\r\nContent-Length: 0\r\nConnection: close\r\n\r\n").await.unwrap();
    let mut raw = String::new();
    stream.read_to_string(&mut raw).await.unwrap();
    assert!(raw.starts_with("HTTP/1.1 405"), "{raw}");
    // Garbage instead of HTTP: the connection is refused, the server keeps serving.
    let mut stream = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(b"\x00\x1a\xff garbage\r\n\r\n").await.unwrap();
    let mut raw = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), stream.read_to_end(&mut raw)).await;
    let (status, _, _) = http_get(server.addr, "/healthz").await;
    assert_eq!(status, 200);
}

/// The complete chunks of a chunked HTTP body received so far, decoded.
fn dechunk_partial(body: &[u8]) -> String {
    let mut out = Vec::new();
    let mut rest = body;
    while let Some(eol) = rest.windows(2).position(|w| w == b"\r\n") {
        let Ok(n) = usize::from_str_radix(String::from_utf8_lossy(&rest[..eol]).trim(), 16) else { break };
        let start = eol + 2;
        if n == 0 || rest.len() < start + n + 2 {
            break;
        }
        out.extend_from_slice(&rest[start..start + n]);
        rest = &rest[start + n + 2..];
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads the SSE response until its decoded body holds a complete event containing `needle`;
/// returns the decoded body.
async fn read_event(stream: &mut tokio::net::TcpStream, buf: &mut Vec<u8>, needle: &str) -> String {
    tokio::time::timeout(Duration::from_secs(10), async {
        let mut chunk = [0u8; 4096];
        loop {
            if let Some(split) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                let body = dechunk_partial(&buf[split + 4..]);
                if let Some(at) = body.find(needle) {
                    if body[at..].contains("\n\n") {
                        return body;
                    }
                }
            }
            let n = stream.read(&mut chunk).await.unwrap();
            assert!(n > 0, "stream closed");
            buf.extend_from_slice(&chunk[..n]);
        }
    })
    .await
    .expect(needle)
}

#[tokio::test]
async fn sse_stream_sends_the_current_then_each_new_snapshot() {
    let server = start(fixture_snapshot(unix_now())).await;
    let mut stream = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(b"GET /api/stream HTTP/1.1\r\nHost: localhost\r\n\r\n").await.unwrap();
    let mut buf = Vec::new();
    let body = read_event(&mut stream, &mut buf, "id: 3").await;
    assert!(String::from_utf8_lossy(&buf).contains("text/event-stream"));
    assert!(body.contains("event: snapshot"), "{body}");
    let mut next = fixture_snapshot(unix_now());
    next.seq = 4;
    next.model_id = "second".into();
    server.publisher.publish(next);
    let body = read_event(&mut stream, &mut buf, "id: 4").await;
    let data = body.split("id: 4").nth(1).unwrap();
    let json_line = data.lines().find_map(|l| l.strip_prefix("data: ")).unwrap();
    let v: Value = serde_json::from_str(json_line).unwrap();
    assert_eq!(v["model_id"], "second");
    assert_eq!(v["predictions"][0]["samples"].as_array().unwrap().len(), 2);
}

/// `/api/alerts` serves the snapshot's alerts, and the SSE stream follows every `snapshot`
/// event with an `alerts` event of the same id.
#[tokio::test]
async fn alerts_are_served_and_streamed_after_each_snapshot() {
    let mut snap = fixture_snapshot(unix_now());
    let row = crate::alerts::live::AlertRow {
        address_a: 0xA1279F,
        address_b: 0xA127A0,
        opened_time: 100.0,
        updated_time: 104.0,
        closed_time: None,
        level: "caution".into(),
        highest_level: "caution".into(),
        probability: 0.6,
        max_probability: 0.8,
        calibrated_probability: Some(0.2222),
        time_to_loss_s: Some(42),
        closest_t_s: 50,
        closest_horizontal_m: 120.5,
        closest_vertical_m: 15.0,
        model_id: "m".into(),
        scored: false,
        lost: None,
        loss_time: None,
        seen_s: None,
    };
    snap.alerts.push(crate::live::ActiveAlert { hex_a: "a1279f".into(), hex_b: "a127a0".into(), alert: row });
    let server = start(snap).await;
    let v = get_json(server.addr, "/api/alerts").await;
    let a = &v["alerts"][0];
    assert_eq!((a["hex_a"].as_str(), a["hex_b"].as_str(), a["level"].as_str()), (Some("a1279f"), Some("a127a0"), Some("caution")));
    assert_eq!((a["probability"].as_f64(), a["time_to_loss_s"].as_u64(), a["closest_horizontal_m"].as_f64(), a["opened_time"].as_f64()), (Some(0.6), Some(42), Some(120.5), Some(100.0)));
    assert_eq!(a["calibrated_probability"].as_f64(), Some(0.2222));
    let mut stream = tokio::net::TcpStream::connect(server.addr).await.unwrap();
    stream.write_all(b"GET /api/stream HTTP/1.1\r\nHost: localhost\r\n\r\n").await.unwrap();
    let mut buf = Vec::new();
    let body = read_event(&mut stream, &mut buf, "event: alerts").await;
    let snapshot_at = body.find("event: snapshot").expect("a snapshot event");
    let alerts_at = body.find("event: alerts").unwrap();
    assert!(snapshot_at < alerts_at, "the snapshot comes first: {body}");
    let body = read_event(&mut stream, &mut buf, "\"a127a0\"").await;
    assert!(body[alerts_at..].contains("id: 3"), "{body}");
}

#[tokio::test]
async fn the_page_and_its_assets_are_served_from_the_binary() {
    let server = start(fixture_snapshot(unix_now())).await;
    let (status, head, body) = http_get(server.addr, "/").await;
    assert_eq!(status, 200);
    assert!(head.contains("text/html"));
    assert!(body.contains("app.js"), "page loads its script");
    assert!(body.contains(r#"<link rel="icon" href="favicon.svg" type="image/svg+xml">"#), "page names its icon");
    let (status, head, svg) = http_get(server.addr, "/favicon.svg").await;
    assert_eq!(status, 200);
    assert!(head.contains("image/svg+xml") && svg.starts_with("<svg"), "{head}");
    assert!(!body.contains("http://") && !body.contains("https://"), "no CDN: the page works offline");
    let (status, head, js) = http_get(server.addr, "/app.js").await;
    assert_eq!(status, 200);
    assert!(head.contains("text/javascript"));
    assert!(!js.contains("http://") && !js.contains("https://"));
    let (status, _, _) = http_get(server.addr, "/style.css").await;
    assert_eq!(status, 200);
}

/// Headless Chromium (Debian's package, installed by .ci/install.d/50-chromium.sh) with the
/// flags that keep it offline and quiet, its window `size` (CSS px) wide and high.
pub(crate) fn chromium_command(size: (u32, u32)) -> Option<std::process::Command> {
    let exe = ["chromium", "chromium-browser"].into_iter().find(|c| {
        std::process::Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success())
    })?;
    // One profile per browser started: two tests starting Chromium in the same second (they
    // run in parallel) must not share one, or the second refuses the first's lock.
    static STARTED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = STARTED.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let profile = std::env::temp_dir().join(format!("trajaird-chromium-{}-{}-{n}", std::process::id(), unix_now() as u64));
    let mut cmd = std::process::Command::new(exe);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        // Let the page's fetch and first draws run before the DOM is dumped.
        "--virtual-time-budget=4000",
    ]);
    cmd.arg(format!("--window-size={},{}", size.0, size.1));
    cmd.arg(format!("--user-data-dir={}", profile.display()));
    Some(cmd)
}

/// Removes the profile directory a [`chromium_command`] gave its browser, once it has exited.
pub(crate) fn remove_profile(cmd: &std::process::Command) {
    for a in cmd.get_args() {
        if let Some(dir) = a.to_str().and_then(|a| a.strip_prefix("--user-data-dir=")) {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

pub(crate) fn artifact_dir() -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/ci-artifacts");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A desktop browser window (CSS px).
pub(crate) const DESKTOP: (u32, u32) = (1400, 900);
/// A phone held upright (CSS px, an iPhone 12-15's viewport).
pub(crate) const PHONE: (u32, u32) = (390, 844);

/// Runs chromium on `url` in a blocking thread: returns the dumped DOM and writes the
/// screenshot to `png`.
pub(crate) async fn load_page(url: String, png: std::path::PathBuf) -> String {
    tokio::task::spawn_blocking(move || {
        let mut dump = chromium_command(DESKTOP).expect("chromium");
        let out = dump.arg("--dump-dom").arg(&url).output().unwrap();
        remove_profile(&dump);
        assert!(out.status.success(), "chromium --dump-dom: {}", String::from_utf8_lossy(&out.stderr));
        let mut screenshot = chromium_command(DESKTOP).expect("chromium");
        let shot = screenshot.arg(format!("--screenshot={}", png.display())).arg(&url).output().unwrap();
        remove_profile(&screenshot);
        assert!(shot.status.success(), "chromium --screenshot: {}", String::from_utf8_lossy(&shot.stderr));
        String::from_utf8(out.stdout).unwrap()
    })
    .await
    .unwrap()
}

/// Headless Chromium driven over the DevTools protocol on a pipe (`--remote-debugging-pipe`:
/// requests on its fd 3, answers and events on its fd 4, each a JSON text ended by a NUL).
/// Needed for a phone: `--dump-dom` lays the page out in a window at least 500 px wide
/// whatever `--window-size` says, while an emulated viewport is exactly the phone's.
struct DevTools {
    child: std::process::Child,
    /// The browser's command, for its profile directory.
    chromium: std::process::Command,
    requests: std::process::ChildStdin,
    answers: std::sync::mpsc::Receiver<Value>,
    next_id: u64,
}

impl DevTools {
    fn launch() -> DevTools {
        use std::process::{Command, Stdio};
        let chromium = chromium_command(DESKTOP).expect("chromium");
        let args = chromium.get_args().filter(|a| !a.to_string_lossy().starts_with("--virtual-time-budget"));
        // sh hands our stdin/stdout to chromium as fds 3 and 4.
        let mut child = Command::new("sh")
            .arg("-c")
            .arg(r#"exec "$@" 3<&0 4>&1 </dev/null >/dev/null"#)
            .arg("sh")
            .arg(chromium.get_program())
            .args(args)
            .arg("--remote-debugging-pipe")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromium --remote-debugging-pipe");
        let requests = child.stdin.take().unwrap();
        let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
        let (tx, answers) = std::sync::mpsc::channel();
        std::thread::spawn(move || loop {
            let mut message = Vec::new();
            match std::io::BufRead::read_until(&mut out, 0, &mut message) {
                Ok(0) | Err(_) => return,
                Ok(_) => {
                    if message.last() == Some(&0) {
                        message.pop();
                    }
                    if let Ok(v) = serde_json::from_slice::<Value>(&message) {
                        if tx.send(v).is_err() {
                            return;
                        }
                    }
                }
            }
        });
        DevTools { child, chromium, requests, answers, next_id: 0 }
    }

    /// One command (in `session`, or to the browser); its result.
    fn call(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.try_call(session, method, params).unwrap_or_else(|e| panic!("{method}: {e}"))
    }

    /// One command; its result or the protocol's error.
    fn try_call(&mut self, session: Option<&str>, method: &str, params: Value) -> Result<Value, Value> {
        use std::io::Write;
        self.next_id += 1;
        let id = self.next_id;
        let mut message = serde_json::json!({ "id": id, "method": method, "params": params });
        if let Some(s) = session {
            message["sessionId"] = s.into();
        }
        let mut bytes = serde_json::to_vec(&message).unwrap();
        bytes.push(0);
        self.requests.write_all(&bytes).and_then(|_| self.requests.flush()).expect("write to chromium");
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let v = self.answers.recv_timeout(left).unwrap_or_else(|e| panic!("{method}: no answer from chromium ({e})"));
            if v["id"] == id {
                return match v.get("error") {
                    Some(e) => Err(e.clone()),
                    None => Ok(v["result"].clone()),
                };
            }
        }
    }
}

impl Drop for DevTools {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        remove_profile(&self.chromium);
    }
}

/// Standard base64 (DevTools' screenshots).
fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => (c - b'A') as u32,
            b'a'..=b'z' => (c - b'a') as u32 + 26,
            b'0'..=b'9' => (c - b'0') as u32 + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c:?}"),
        }
    };
    let digits: Vec<u8> = text.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=').collect();
    let mut out = Vec::with_capacity(digits.len() * 3 / 4);
    for chunk in digits.chunks(4) {
        let bits = chunk.iter().enumerate().fold(0u32, |acc, (i, &c)| acc | value(c) << (18 - 6 * i));
        for k in 0..chunk.len() * 6 / 8 {
            out.push((bits >> (16 - 8 * k)) as u8);
        }
    }
    out
}

#[test]
fn base64_decodes_padded_and_unpadded_text() {
    assert_eq!(base64_decode("aGVsbG8="), b"hello");
    assert_eq!(base64_decode("aGVsbG8hIQ=="), b"hello!!");
    assert_eq!(base64_decode("aGVs\nbG8h"), b"hello!");
    assert_eq!(base64_decode("iVBORw0KGgo="), b"\x89PNG\r\n\x1a\n");
}

/// The page at `url` in a viewport of `size` CSS px and `scale` device pixels per CSS px,
/// once it has drawn a snapshot: its DOM (serialised like `--dump-dom`), and its screenshot
/// written to `png`.
pub(crate) async fn load_page_emulated(url: String, png: std::path::PathBuf, size: (u32, u32), scale: f64) -> String {
    tokio::task::spawn_blocking(move || {
        let mut dt = DevTools::launch();
        let target = dt.call(None, "Target.createTarget", serde_json::json!({ "url": "about:blank" }));
        let attached = dt.call(None, "Target.attachToTarget", serde_json::json!({ "targetId": target["targetId"], "flatten": true }));
        let session = attached["sessionId"].as_str().expect("session").to_string();
        let s = Some(session.as_str());
        dt.call(s, "Emulation.setDeviceMetricsOverride", serde_json::json!({ "width": size.0, "height": size.1, "deviceScaleFactor": scale, "mobile": false }));
        dt.call(s, "Page.enable", serde_json::json!({}));
        dt.call(s, "Page.navigate", serde_json::json!({ "url": url }));
        // (An evaluation while the navigation replaces the document may fail: not ready yet.)
        let eval = |dt: &mut DevTools, expression: &str| -> Value {
            dt.try_call(s, "Runtime.evaluate", serde_json::json!({ "expression": expression, "returnByValue": true })).map(|r| r["result"]["value"].clone()).unwrap_or(Value::Null)
        };
        let started = std::time::Instant::now();
        loop {
            let ready = eval(&mut dt, "!!document.body && document.body.dataset.siteLoaded === '1' && document.body.dataset.updated !== '0'");
            if ready == Value::Bool(true) {
                break;
            }
            assert!(started.elapsed() < Duration::from_secs(20), "the page drew nothing within 20 s");
            std::thread::sleep(Duration::from_millis(200));
        }
        let dom = eval(&mut dt, "document.documentElement.outerHTML").as_str().expect("the page's outerHTML").to_string();
        let shot = dt.call(s, "Page.captureScreenshot", serde_json::json!({ "format": "png" }));
        std::fs::write(&png, base64_decode(shot["data"].as_str().expect("screenshot data"))).unwrap();
        dt.call(None, "Browser.close", serde_json::json!({}));
        dom
    })
    .await
    .unwrap()
}

pub(crate) fn dom_count(dom: &str, attribute: &str) -> u64 {
    let v = dom_attr(dom, attribute);
    v.parse().unwrap_or_else(|_| panic!("{attribute}={v:?} is not a count"))
}

/// The value of the first `attribute="..."` in the dumped DOM.
pub(crate) fn dom_attr<'a>(dom: &'a str, attribute: &str) -> &'a str {
    let key = format!(" {attribute}=\"");
    let at = dom.find(&key).unwrap_or_else(|| panic!("{attribute} not in the DOM"));
    dom[at + key.len()..].split('"').next().unwrap()
}

/// The page, served by the daemon's HTTP server from a snapshot the predict loop built for
/// three known aircraft, draws all three, their predicted tracks, and names the wind state.
#[tokio::test]
#[ignore = "needs chromium (tests/ci.d/50-browser.sh runs it)"]
async fn browser_draws_known_aircraft_and_their_predicted_tracks() {
    use crate::predict::{model::Int8Predictor, LivePipeline, PredictConfig, WindReport};
    use trajair_core::frame::RunwayPoint;
    let now = unix_now().floor();
    let mut p = LivePipeline::new(PredictConfig::default(), Box::new(Int8Predictor::default_model().unwrap()), crate::predict::PredictCounters::register(&crate::telemetry::Registry::new()), crate::site::Site::kbtp());
    p.on_wind(WindReport { observed_unix: Some(now - 600.0), from_deg: Some(250.0), speed_kt: Some(9.0), variable: false, raw: "KBTP 151200Z 25009KT 10SM FEW050 04/M02 A3010".into() });
    // Three aircraft flying the runway 08 pattern legs for 40 s (1 Hz, runway frame).
    for k in 0..40i64 {
        let s = now as i64 - 40 + k;
        let t = k as f64;
        p.on_track_point(0xA1B2C3, s, RunwayPoint { x_km: 2.4 - 0.05 * t, y_km: 1.389, z_km: 0.686 }); // downwind
        p.on_track_point(0xA1B2C4, s, RunwayPoint { x_km: -1.0, y_km: 1.2 - 0.03 * t, z_km: 0.62 - 0.002 * t }); // base
        p.on_track_point(0xA1B2C5, s, RunwayPoint { x_km: 0.3 + 0.06 * t, y_km: 0.0, z_km: 0.40 + 0.003 * t }); // climb-out
        p.tick(s as f64 + 1.05);
    }
    let mut snap = p.snapshot(now + 0.05, std::time::Instant::now());
    assert_eq!(snap.predictions.len(), 3);
    // The tracker is bypassed here, so give the page its aircraft list as the tracker would.
    for (i, hex) in ["a1b2c3", "a1b2c4", "a1b2c5"].iter().enumerate() {
        let track = snap.tracks.iter().find(|t| t.hex == *hex).unwrap();
        let last = track.points.last().unwrap();
        let mut a = crate::live::tests::test_aircraft(u32::from_str_radix(hex, 16).unwrap());
        a.flight = Some(format!("N{}KB", 100 + i));
        a.alt_baro = Some(AltBaro::Feet((last.z_km / 0.0003048) as i32));
        a.last_seen_unix = now - 0.5;
        a.last_pos_unix = Some(now - 0.5);
        a.lat = Some(40.78);
        a.lon = Some(-79.95);
        a.messages = 300;
        a.runway_km = Some([last.x_km, last.y_km, last.z_km]);
        snap.aircraft.push(a);
    }
    let samples = snap.samples_per_prediction as u64;
    assert_eq!(samples, 5);
    let server = start(snap).await;
    let url = format!("http://{}/", server.addr);
    let png = artifact_dir().join("page-known-aircraft.png");
    let _ = std::fs::remove_file(&png);
    let dom = load_page(url, png.clone()).await;
    assert_eq!(dom_count(&dom, "data-aircraft-drawn"), 3, "{dom}");
    assert_eq!(dom_count(&dom, "data-predictions-drawn"), 3);
    assert_eq!(dom_count(&dom, "data-predicted-tracks-drawn"), 3 * samples);
    assert!(dom.contains("N100KB") && dom.contains("a1b2c5"), "aircraft table filled");
    assert!(dom.contains("from 250° at 9 kt"), "wind shown");
    let bytes = std::fs::read(&png).expect("screenshot written");
    assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"), "screenshot is a real PNG");
    assert_eq!(dom_count(&dom, "data-degraded"), 0, "no banner on a healthy box");
    // A degraded box shows the banner with its reasons.
    let mut sick = server.publisher_snapshot();
    sick.seq += 1;
    sick.health = crate::live::Health::assess(now, now - 600.0, Some(now - 300.0), false, true, 60.0);
    server.publisher.publish(sick);
    let png = artifact_dir().join("page-degraded.png");
    let dom = load_page(format!("http://{}/", server.addr), png).await;
    assert_eq!(dom_count(&dom, "data-degraded"), 1, "{dom}");
    assert!(dom.contains("Degraded: store full") && dom.contains("input lost"), "banner text: {dom}");
}

/// The page draws an alerted pair: the predict loop, with the default alert levels, is fed
/// two aircraft converging head-on (3 km apart, closing at 100 m/s) until their alert is
/// up; the page draws one alert line and labels it with the level, the probability and the
/// seconds to loss, and lists it in the alerts table.
#[tokio::test]
#[ignore = "needs chromium (tests/ci.d/50-browser.sh runs it)"]
async fn browser_draws_an_alerted_pair_with_its_level_probability_and_time_to_loss() {
    use crate::predict::{model::Int8Predictor, LivePipeline, PredictConfig};
    use trajair_core::frame::RunwayPoint;
    let now = unix_now().floor();
    let registry = crate::telemetry::Registry::new();
    let mut p = LivePipeline::new(PredictConfig::default(), Box::new(Int8Predictor::default_model().unwrap()), crate::predict::PredictCounters::register(&registry), crate::site::Site::kbtp())
        .with_alerts(crate::alerts::LevelSet::default(), &registry)
        .unwrap();
    for k in 0..14i64 {
        let s = now as i64 - 14 + k;
        let t = k as f64;
        p.on_track_point(0xA1B2C3, s, RunwayPoint { x_km: -1.5 + 0.05 * t, y_km: 0.5, z_km: 0.6 });
        p.on_track_point(0xA1B2C4, s, RunwayPoint { x_km: 1.5 - 0.05 * t, y_km: 0.52, z_km: 0.6 });
        p.tick(s as f64 + 1.05);
    }
    let mut snap = p.snapshot(now + 0.05, std::time::Instant::now());
    assert_eq!(snap.alerts.len(), 1, "the converging pair is alerted");
    let alert = snap.alerts[0].clone();
    assert_eq!((alert.hex_a.as_str(), alert.hex_b.as_str()), ("a1b2c3", "a1b2c4"));
    assert_eq!(registry.value("trajaird_alerts_active", &[("level", &alert.alert.level)]), Some(1.0));
    for hex in ["a1b2c3", "a1b2c4"] {
        let last = *snap.tracks.iter().find(|t| t.hex == hex).unwrap().points.last().unwrap();
        let mut a = crate::live::tests::test_aircraft(u32::from_str_radix(hex, 16).unwrap());
        a.alt_baro = Some(AltBaro::Feet((last.z_km / 0.0003048) as i32));
        a.last_seen_unix = now - 0.5;
        a.last_pos_unix = Some(now - 0.5);
        a.runway_km = Some([last.x_km, last.y_km, last.z_km]);
        snap.aircraft.push(a);
    }
    // and an ACAS RA the tracker decoded (DF20 BDS 3,0: climb, threat by address)
    let ra = trajair_core::modes::commb::acas_ra_report(0x30_0000_0000_0000 | (1 << (56 - 9)) | (1 << (56 - 10)) | (1 << (56 - 15)) | (1 << (56 - 30)) | (0xA1B2C4 << (56 - 54))).unwrap();
    snap.acas.push(crate::records::AcasRaRow::new(now - 3.0, 0xA1B2C3, 20, &ra));
    let server = start(snap).await;
    let acas = get_json(server.addr, "/api/acas").await;
    assert_eq!((acas["acas_ra"][0]["advisory"].as_str(), acas["acas_ra"][0]["threat_address"].as_u64()), (Some("single"), Some(0xA1B2C4)));
    assert_eq!(acas["acas_ra"][0]["active"], "corrective,positive");
    let served = get_json(server.addr, "/api/alerts").await;
    assert_eq!(served["alerts"][0]["level"], alert.alert.level.as_str());
    let png = artifact_dir().join("page-alert.png");
    let _ = std::fs::remove_file(&png);
    let dom = load_page(format!("http://{}/", server.addr), png.clone()).await;
    assert_eq!(dom_count(&dom, "data-alerts-drawn"), 1, "{dom}");
    assert_eq!(dom_attr(&dom, "data-alert-levels"), alert.alert.level);
    // The calibrated probability when the level has one for the model, else the share of
    // futures, marked as such.
    let chance = match alert.alert.calibrated_probability {
        Some(c) => format!("{}%", (c * 100.0).round()),
        None => format!("{}% of futures", (alert.alert.probability * 100.0).round()),
    };
    let want = format!("{} {chance}, loss in {} s", alert.alert.level, alert.alert.time_to_loss_s.unwrap());
    let labels = map_labels(&dom);
    assert!(labels.iter().any(|l| l.text == want), "label {want:?} in {labels:?}");
    assert_eq!(dom_count(&dom, "data-label-overlaps"), 0);
    assert!(dom.contains("a1b2c3 a1b2c4"), "alerts table filled");
    assert_eq!(dom_count(&dom, "data-acas-shown"), 1);
    assert!(dom.contains("single (corrective,positive)"), "ACAS table filled");
    let bytes = std::fs::read(&png).expect("screenshot written");
    assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"));
}

/// A label on the page's map, from its hidden list (`#map-labels`): text, box (x, y, w, h)
/// and font size, CSS px.
#[derive(Debug)]
struct MapLabel {
    text: String,
    x: f64,
    y: f64,
    w: f64,
    h: f64,
    font_px: f64,
}

/// The value of attribute `name` in the inside of a start tag.
fn tag_attr<'a>(tag: &'a str, name: &str) -> &'a str {
    tag.split(&format!(" {name}=\"")).nth(1).and_then(|v| v.split('"').next()).unwrap_or_else(|| panic!("{name} in <li {tag}>"))
}

fn map_labels(dom: &str) -> Vec<MapLabel> {
    let list = dom.split(r#"id="map-labels""#).nth(1).expect("#map-labels in the DOM");
    let list = &list[..list.find("</ul>").expect("</ul>")];
    list.split("<li")
        .skip(1)
        .map(|item| {
            let (tag, rest) = item.split_once('>').unwrap();
            let b: Vec<f64> = tag_attr(tag, "data-box").split(' ').map(|v| v.parse().unwrap()).collect();
            let text = rest.split("</li>").next().unwrap().replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&");
            MapLabel { text, x: b[0], y: b[1], w: b[2], h: b[3], font_px: tag_attr(tag, "data-font-css-px").parse().unwrap() }
        })
        .collect()
}

/// A second field, not KBTP: another latitude and longitude, field elevation 4,600 ft, two
/// crossing runways (14/32, the frame runway, about 150 degrees true, and 08/26 about 90),
/// runway 14 with right-hand traffic (the others left), the receiver south-west of the
/// crossing.
fn second_field() -> crate::site::Site {
    use crate::site::{PatternSide, RunwayEnd, SiteDescription};
    use trajair_core::frame::{geodesic_direct, LatLon};
    let centre = LatLon::new(46.52, -110.92);
    let at = |from: LatLon, azimuth: f64, m: f64| geodesic_direct(from, azimuth, m).unwrap();
    let cross = at(centre, 45.0, 300.0);
    let receiver = at(centre, 240.0, 400.0);
    let end = |ident: &str, p: LatLon, elevation_ft: f64, pattern| RunwayEnd { ident: ident.into(), lat: p.lat_deg, lon: p.lon_deg, elevation_ft, pattern };
    crate::site::Site::build(&SiteDescription {
        airport: "KTST".into(),
        field_elevation_ft: 4600.0,
        receiver_lat: Some(receiver.lat_deg),
        receiver_lon: Some(receiver.lon_deg),
        frame_runway: "14".into(),
        runway: vec![
            end("14", at(centre, 330.0, 900.0), 4610.0, PatternSide::Right),
            end("32", at(centre, 150.0, 900.0), 4590.0, PatternSide::Left),
            end("08", at(cross, 270.0, 600.0), 4600.0, PatternSide::Left),
            end("26", at(cross, 90.0, 600.0), 4600.0, PatternSide::Left),
        ],
    })
    .unwrap()
}

/// The page at a second field, on a desktop and on a phone: it names the field, draws and
/// labels every runway end, says which pattern sides are configured, places every label
/// without overlap (two aircraft a few metres apart at the runway 14 threshold and one at
/// the receiver included) and keeps the map text at least 11 CSS px on the phone.
#[tokio::test]
#[ignore = "needs chromium (tests/ci.d/50-browser.sh runs it)"]
async fn browser_draws_a_second_field_with_labels_apart_on_desktop_and_phone() {
    use crate::predict::{model::Int8Predictor, LivePipeline, PredictConfig, WindReport};
    use trajair_core::frame::{LatLon, RunwayPoint, KM_PER_FT};
    let site = second_field();
    assert!(!site.model_view.mirror, "mixed pattern sides are not mirrored");
    let now = unix_now().floor();
    let mut p = LivePipeline::new(PredictConfig::default(), Box::new(Int8Predictor::default_model().unwrap()), crate::predict::PredictCounters::register(&crate::telemetry::Registry::new()), site.clone());
    p.on_wind(WindReport { observed_unix: Some(now - 600.0), from_deg: Some(320.0), speed_kt: Some(12.0), variable: false, raw: "KTST 151200Z 32012KT 10SM SCT080 12/M01 A3002".into() });
    let pattern_km = (4600.0 + 1000.0) * KM_PER_FT;
    // Landing on 14 flies +x; its right-hand downwind is at -y, flown towards -x.
    for k in 0..40i64 {
        let s = now as i64 - 40 + k;
        let t = k as f64;
        p.on_track_point(0xC0FFE1, s, RunwayPoint { x_km: 2.6 - 0.05 * t, y_km: -1.389, z_km: pattern_km }); // 14 downwind (right)
        p.on_track_point(0xC0FFE2, s, RunwayPoint { x_km: 4.2 - 0.05 * t, y_km: 0.0, z_km: pattern_km - 0.004 * t }); // final for 32
        p.on_track_point(0xC0FFE3, s, RunwayPoint { x_km: -0.2 - 0.03 * t, y_km: 1.5, z_km: pattern_km + 0.2 }); // overflying
        p.tick(s as f64 + 1.05);
    }
    let mut snap = p.snapshot(now + 0.05, std::time::Instant::now());
    assert_eq!(snap.predictions.len(), 3);
    let field_km = 4600.0 * KM_PER_FT;
    let receiver = site.frame.to_runway(site.receiver.unwrap(), 4600.0).unwrap();
    /// An aircraft on the map: runway frame km, on the ground or not, seen `seen` s ago.
    struct Shown {
        hex: u32,
        flight: Option<&'static str>,
        at: [f64; 3],
        ground: bool,
        seen: f64,
    }
    let mut aircraft = vec![
        Shown { hex: 0xA00001, flight: Some("N4PK"), at: [-0.03, 0.02, field_km], ground: true, seen: 1.0 }, // parked at the 14 threshold
        Shown { hex: 0xA00002, flight: Some("N5TX"), at: [0.01, -0.02, field_km], ground: true, seen: 0.5 }, // taxiing onto 14, 40 m away
        Shown { hex: 0xA00003, flight: None, at: [receiver.x_km, receiver.y_km, field_km], ground: true, seen: 2.0 }, // parked at the receiver
        Shown { hex: 0xA00004, flight: Some("N9ST"), at: [-3.1, 2.4, pattern_km + 0.5], ground: false, seen: 40.0 }, // stale
    ];
    for (hex, flight) in [(0xC0FFE1u32, "N1DW"), (0xC0FFE2, "N2FN"), (0xC0FFE3, "N3OV")] {
        let track = snap.tracks.iter().find(|t| t.hex == format!("{hex:06x}")).unwrap();
        let last = track.points.last().unwrap();
        aircraft.push(Shown { hex, flight: Some(flight), at: [last.x_km, last.y_km, last.z_km], ground: false, seen: 0.5 });
    }
    for &Shown { hex, flight, at: [x, y, z], ground, seen } in &aircraft {
        let mut a = crate::live::tests::test_aircraft(hex);
        a.flight = flight.map(String::from);
        a.alt_baro = Some(if ground { AltBaro::Ground } else { AltBaro::Feet((z / KM_PER_FT).round() as i32) });
        a.gs = Some(if ground { 0.0 } else { 90.0 });
        let LatLon { lat_deg, lon_deg } = site.frame.to_lat_lon(x, y).unwrap();
        (a.lat, a.lon) = (Some(lat_deg), Some(lon_deg));
        a.last_seen_unix = now - seen;
        a.last_pos_unix = Some(now - seen);
        a.messages = 120;
        a.runway_km = Some([x, y, z]);
        snap.aircraft.push(a);
    }
    let n_aircraft = aircraft.len() as u64;
    let samples = snap.samples_per_prediction as u64;
    let server = start_with_site(snap, &site).await;
    let api = get_json(server.addr, "/api/site").await;
    assert_eq!(api["airport"], "KTST");
    // What the page was given, kept beside the screenshots (to reproduce a drawing).
    let served = serde_json::json!({ "site": api, "snapshot": get_json(server.addr, "/api/snapshot").await });
    std::fs::write(artifact_dir().join("page-site.json"), serde_json::to_string_pretty(&served).unwrap()).unwrap();
    let idents = ["14", "32", "08", "26"];
    // A phone's screen has 3 device pixels per CSS px; the text must stay as large.
    for (size, scale, name) in [(DESKTOP, 1.0, "desktop"), (PHONE, 1.0, "phone"), (PHONE, 3.0, "phone-3x")] {
        let png = artifact_dir().join(format!("page-site-{name}.png"));
        let _ = std::fs::remove_file(&png);
        let dom = load_page_emulated(format!("http://{}/", server.addr), png.clone(), size, scale).await;
        let ctx = format!("{name} ({}x{} CSS px, {scale} device px each)", size.0, size.1);
        assert_eq!(dom_count(&dom, "data-site-loaded"), 1, "{ctx}: {dom}");
        assert!(dom.contains("KTST runways 14/32, 08/26: traffic"), "{ctx}: the field is named: {dom}");
        assert!(dom.contains("<title>trajaird: KTST runways 14/32, 08/26"), "{ctx}: title");
        assert_eq!(dom_attr(&dom, "data-runways"), idents.join(","), "{ctx}");
        assert_eq!(dom_attr(&dom, "data-airport"), "KTST", "{ctx}");
        // The runway table: every end, its pattern side as configured.
        assert!(dom.contains("<td>14 (frame origin)</td><td>right-hand</td>"), "{ctx}: {dom}");
        for ident in ["32", "08", "26"] {
            assert!(dom.contains(&format!("<td>{ident}</td><td>left-hand</td>")), "{ctx}: {ident}");
        }
        assert!(dom.contains("origin at the runway 14 threshold, +x along the runway to the 32 threshold"), "{ctx}: legend frame");
        assert!(dom.contains("(14 right, 32 left, 08 left, 26 left)"), "{ctx}: legend pattern sides");
        assert!(dom.contains("trained at KBTP, left traffic on both runway ends") && dom.contains("pattern sides are mixed"), "{ctx}: legend model");
        assert!(dom.contains("about 5,600 ft MSL") && dom.contains("shifted by 3,352 ft"), "{ctx}: legend altitudes");
        assert_eq!(dom_count(&dom, "data-aircraft-drawn"), n_aircraft, "{ctx}");
        assert_eq!(dom_count(&dom, "data-predictions-drawn"), 3, "{ctx}");
        assert_eq!(dom_count(&dom, "data-predicted-tracks-drawn"), 3 * samples, "{ctx}");
        let labels = dom_count(&dom, "data-labels-drawn");
        assert!(labels > n_aircraft + idents.len() as u64, "{ctx}: {labels} labels for {n_aircraft} aircraft, {} runway ends and the receiver", idents.len());
        assert_eq!(dom_count(&dom, "data-label-overlaps"), 0, "{ctx}: labels overlap");
        let min_font: f64 = dom_attr(&dom, "data-min-font-px").parse().unwrap();
        assert!(min_font >= 11.0, "{ctx}: map text {min_font} CSS px");
        let canvas_css = dom_count(&dom, "data-canvas-css-px");
        if size == PHONE {
            assert!((370..=390).contains(&canvas_css), "{ctx}: the map takes the phone's width: {canvas_css} CSS px");
        } else {
            assert!((940..=960).contains(&canvas_css), "{ctx}: the map at its full size: {canvas_css} CSS px");
        }
        // The labels themselves, checked here rather than trusted from the page's count:
        // every runway end and aircraft labelled, no two boxes intersecting, all inside the
        // map, none smaller than 11 CSS px.
        let list = map_labels(&dom);
        assert_eq!(list.len() as u64, labels, "{ctx}: the list holds every drawn label");
        for ident in idents {
            assert!(list.iter().any(|l| l.text == ident), "{ctx}: runway end {ident} labelled on the map: {list:?}");
        }
        for Shown { hex, flight, .. } in &aircraft {
            let name = flight.map(String::from).unwrap_or(format!("{hex:06x}"));
            assert!(list.iter().any(|l| l.text.starts_with(&format!("{name} "))), "{ctx}: {name} labelled: {list:?}");
        }
        assert!(list.iter().any(|l| l.text == "receiver"), "{ctx}: receiver labelled");
        let height = dom_count(&dom, "data-canvas-css-height-px") as f64;
        for (i, a) in list.iter().enumerate() {
            assert!(a.font_px >= 11.0, "{ctx}: {a:?}");
            let slack = 0.2; // the boxes are rounded to 0.1 px
            assert!(a.x >= -slack && a.y >= -slack && a.x + a.w <= canvas_css as f64 + slack && a.y + a.h <= height + slack, "{ctx}: outside the map: {a:?}");
            for b in &list[i + 1..] {
                let apart = a.x + a.w <= b.x + slack || b.x + b.w <= a.x + slack || a.y + a.h <= b.y + slack || b.y + b.h <= a.y + slack;
                assert!(apart, "{ctx}: labels overlap: {a:?} and {b:?}");
            }
        }
        // The backing store follows the device pixels (sharp on a phone's screen).
        let backing = dom_count(&dom, "data-canvas-backing-px");
        assert_eq!(backing, (canvas_css as f64 * scale).round() as u64, "{ctx}");
        let bytes = std::fs::read(&png).expect("screenshot written");
        assert!(bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"), "{ctx}: screenshot is a real PNG");
    }
}
