//! Issue 11: connections cannot starve the daemon. The real binary with the soft
//! file-descriptor limit most systems default to (1024), recording a replayed capture,
//! while an attacker keeps 1,100 idle TCP connections open to its HTTP port for 60 s (each
//! one the server closes is opened again at once): `/healthz` keeps answering (latency
//! printed) and recording goes on. Then the same with a limit far below the connection cap
//! (a bad `LimitNOFILE`): `accept` runs out of descriptors, backs off and says so once per
//! interval, and still serves.
mod hil_support;

use std::io::Read;
use std::path::Path;
use std::time::{Duration, Instant};

use hil_support::*;

/// Sockets that a client keeps open, reopening each one the server closes.
struct Flood {
    addr: std::net::SocketAddr,
    sockets: Vec<std::net::TcpStream>,
    reopened: u64,
    connect_failures: u64,
}

impl Flood {
    fn new(port: u16, n: usize) -> Flood {
        let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
        let mut f = Flood { addr, sockets: Vec::new(), reopened: 0, connect_failures: 0 };
        while f.sockets.len() < n {
            match std::net::TcpStream::connect_timeout(&addr, Duration::from_secs(2)) {
                Ok(s) => {
                    s.set_nonblocking(true).unwrap();
                    f.sockets.push(s);
                }
                Err(_) => f.connect_failures += 1,
            }
        }
        f
    }

    /// Reopens every socket the server has closed (read gives EOF or an error).
    fn keep_open(&mut self) {
        let mut buf = [0u8; 64];
        for s in &mut self.sockets {
            let closed = match s.read(&mut buf) {
                Ok(0) => true,
                Ok(_) => false,
                Err(e) => e.kind() != std::io::ErrorKind::WouldBlock,
            };
            if closed {
                if let Ok(fresh) = std::net::TcpStream::connect_timeout(&self.addr, Duration::from_secs(2)) {
                    fresh.set_nonblocking(true).unwrap();
                    *s = fresh;
                    self.reopened += 1;
                } else {
                    self.connect_failures += 1;
                }
            }
        }
    }
}

fn healthz_latency(port: u16) -> Option<Duration> {
    let started = Instant::now();
    match http_get(port, "/healthz") {
        Some((200, _)) => Some(started.elapsed()),
        _ => None,
    }
}

fn percentile(mut v: Vec<Duration>, p: f64) -> Duration {
    v.sort();
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn flood_run(name: &str, nofile: u64, flood_size: usize, hold: Duration) -> (Vec<Duration>, u64, String, Flood) {
    raise_own_nofile();
    let dir = scratch(name);
    let cable = Cable::new(&dir);
    let daemon = Daemon::start_limited(&dir, &["--device", &cable.dongle.display().to_string()], &["--http", ANY_PORT, "--beast-out", ""], Some(nofile));
    let http = daemon.port("http");
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let capture = root.join("tests/captures/7days1-test-139.beast");
    let replay_thread = {
        let (capture, tty) = (capture.clone(), cable.replay_tty.clone());
        let seconds = (hold.as_secs() + 20).to_string();
        std::thread::spawn(move || replay(&capture, &tty, &["--speed", "5", "--loop-for", &seconds]))
    };
    // Wait until the page answers, then flood.
    let started = Instant::now();
    while healthz_latency(http).is_none() {
        assert!(started.elapsed() < Duration::from_secs(30), "no /healthz before the flood");
        std::thread::sleep(Duration::from_millis(200));
    }
    let frames_before = n(&daemon.status().unwrap(), "store.frames_committed");
    let mut flood = Flood::new(http, flood_size);
    let mut latencies = Vec::new();
    let mut failures = 0u64;
    let flood_started = Instant::now();
    while flood_started.elapsed() < hold {
        flood.keep_open();
        match healthz_latency(http) {
            Some(d) => latencies.push(d),
            None => failures += 1,
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let frames_during = n(&daemon.status().unwrap(), "store.frames_committed") - frames_before;
    let metrics = http_get(http, "/metrics").map(|(_, b)| b).unwrap_or_default();
    drop(flood.sockets.drain(..));
    replay_thread.join().unwrap();
    let log = daemon.log_text();
    let status = daemon.stop();
    assert!(status.success(), "{status:?}");
    assert!(integrity_ok(&dir.join("trajaird.sqlite")));
    eprintln!(
        "{name}: limit {nofile}, {flood_size} idle connections for {:?} ({} reopened): /healthz {} answers, {failures} failed, median {:?}, p99 {:?}, max {:?}; {frames_during} frames recorded meanwhile",
        hold, flood.reopened, latencies.len(), percentile(latencies.clone(), 0.5), percentile(latencies.clone(), 0.99), latencies.iter().max().unwrap()
    );
    assert_eq!(failures, 0, "/healthz failed during the flood");
    assert!(frames_during > 1000, "recording stalled: {frames_during} frames in {hold:?}");
    (latencies, frames_during, metrics + "\n" + &log, flood)
}

#[test]
fn a_thousand_idle_connections_at_the_default_descriptor_limit_starve_nothing() {
    let (latencies, _, _, flood) = flood_run("limits-1100", 1024, 1100, Duration::from_secs(60));
    // Every probe was answered (within the client's 5 s read timeout): flood_run asserts
    // no failure; here, that probes really ran all along.
    assert!(latencies.len() >= 20, "{} /healthz answers in 60 s", latencies.len());
    // The server really closed the idle sockets (cap + header timeout), over and over.
    assert!(flood.reopened > 1100, "{} reopened", flood.reopened);
}

#[test]
fn out_of_descriptors_the_accept_loop_backs_off_logs_once_per_interval_and_serves() {
    // 48 descriptors in all, a connection cap of 256: accept must hit EMFILE.
    let (latencies, _, text, _) = flood_run("limits-emfile", 48, 300, Duration::from_secs(25));
    assert!(!latencies.is_empty());
    let errors: f64 = text
        .lines()
        .filter(|l| l.starts_with("trajaird_accept_resource_errors_total{server=\"http\"}"))
        .map(|l| l.rsplit_once(' ').unwrap().1.parse::<f64>().unwrap())
        .sum();
    assert!(errors > 0.0, "accept never ran out of descriptors:\n{text}");
    let logged = text.lines().filter(|l| l.contains("cannot accept connections")).count();
    // One line per 10 s at most: 25 s of flood give 3 at most (plus one at the edge).
    assert!((1..=4).contains(&logged), "{logged} log lines about EMFILE");
}
