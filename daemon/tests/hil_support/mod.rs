//! Hardware-in-the-loop test bench: the real `trajaird` binary, a "null-modem cable" of two
//! pseudo-terminals, `trajaird replay` on one end, a local METAR HTTP server.
//!
//! ```text
//!  trajaird replay --to <tmp>/replay-tty  ->  pty A  ==cable thread==>  pty B  ->  <tmp>/dongle  <- trajaird run
//! ```
//! The cable copies A's master to B's master with blocking writes (so back-pressure, never
//! loss), reads what the daemon writes back (Beast option commands), can inject bytes
//! (garbage) and can be "unplugged": B's master is closed (the daemon reads EOF/EIO) and a
//! new pty B' is made and the `dongle` symlink moved to it, as a replugged USB adapter
//! reappears under its udev symlink.
#![allow(dead_code)]

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

pub const BIN: &str = env!("CARGO_BIN_EXE_trajaird");

pub fn shared_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"))
}

/// A fresh scratch directory under the target dir (kept after a failure for inspection).
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("hil-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

struct Pty {
    master: File,
    /// Held open so the slave side never hangs up while the daemon reopens it.
    _slave: OwnedFd,
    path: PathBuf,
}

fn open_pty() -> Pty {
    let pair = nix::pty::openpty(None, None).expect("openpty");
    // openpty(3) does not set close-on-exec: without it every daemon and replay child
    // would inherit B's master and an unplug could never be seen.
    for fd in [pair.master.as_raw_fd(), pair.slave.as_raw_fd()] {
        // SAFETY: fcntl on fds we own.
        assert!(unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) } == 0);
    }
    let mut t = tcgetattr(&pair.slave).expect("tcgetattr");
    cfmakeraw(&mut t);
    tcsetattr(&pair.slave, SetArg::TCSANOW, &t).expect("tcsetattr");
    let path = std::fs::read_link(format!("/proc/self/fd/{}", pair.slave.as_raw_fd()))
        .expect("pty slave path");
    Pty {
        master: File::from(pair.master),
        _slave: pair.slave,
        path,
    }
}

fn relink(link: &Path, target: &Path) {
    let tmp = link.with_extension("new");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).unwrap();
    std::fs::rename(&tmp, link).unwrap();
}

/// Two ptys joined by a copying thread.
pub struct Cable {
    pub replay_tty: PathBuf,
    pub dongle: PathBuf,
    _a: Pty,
    b_master: Arc<Mutex<Option<File>>>,
    b_slave: Arc<Mutex<Option<OwnedFd>>>,
    pub forwarded: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
}

impl Cable {
    pub fn new(dir: &Path) -> Cable {
        let a = open_pty();
        let b = open_pty();
        let replay_tty = dir.join("replay-tty");
        let dongle = dir.join("dongle");
        relink(&replay_tty, &a.path);
        relink(&dongle, &b.path);
        let b_master = Arc::new(Mutex::new(Some(b.master)));
        let b_slave = Arc::new(Mutex::new(Some(b._slave)));
        let forwarded = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let cable = Cable {
            replay_tty,
            dongle,
            _a: Pty {
                master: a.master.try_clone().unwrap(),
                _slave: a._slave,
                path: a.path,
            },
            b_master,
            b_slave,
            forwarded,
            stop,
        };
        // A -> B: blocking copy; waits (without losing bytes) while B is unplugged.
        let mut a_read = a.master;
        let (b, fwd, stop) = (cable.b_master.clone(), cable.forwarded.clone(), cable.stop.clone());
        std::thread::spawn(move || {
            let mut buf = vec![0u8; 16 * 1024];
            while !stop.load(Ordering::Relaxed) {
                let n = match a_read.read(&mut buf) {
                    Ok(0) | Err(_) => {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                    Ok(n) => n,
                };
                loop {
                    let writer = b.lock().unwrap().as_ref().and_then(|f| f.try_clone().ok());
                    match writer {
                        Some(w) if (&w).write_all(&buf[..n]).is_ok() => break,
                        _ => std::thread::sleep(Duration::from_millis(5)),
                    }
                }
                fwd.fetch_add(n as u64, Ordering::Relaxed);
            }
        });
        cable
    }

    /// Reads what the daemon wrote to its end until `len` bytes came or `timeout` passed.
    /// (No reader thread: it would hold B's master open and defeat `unplug`.)
    pub fn read_from_daemon(&self, len: usize, timeout: Duration) -> Vec<u8> {
        let reader = self.b_master.lock().unwrap().as_ref().and_then(|f| f.try_clone().ok());
        let mut reader = reader.expect("cable plugged");
        let start = Instant::now();
        let mut got = Vec::new();
        while got.len() < len && start.elapsed() < timeout {
            let mut fds = [libc::pollfd {
                fd: reader.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            }];
            // SAFETY: one valid pollfd, fd owned by `reader` for the whole call.
            let ready = unsafe { libc::poll(fds.as_mut_ptr(), 1, 50) };
            if ready > 0 && fds[0].revents & libc::POLLIN != 0 {
                let mut buf = [0u8; 1024];
                match reader.read(&mut buf) {
                    Ok(n) if n > 0 => got.extend_from_slice(&buf[..n]),
                    _ => std::thread::sleep(Duration::from_millis(10)),
                }
            }
        }
        got
    }

    /// Writes bytes straight into the daemon's end (garbage, truncated frames...).
    pub fn inject(&self, bytes: &[u8]) {
        let w = self.b_master.lock().unwrap().as_ref().and_then(|f| f.try_clone().ok());
        w.expect("cable plugged").write_all(bytes).unwrap();
    }

    /// Pulls the plug: closes B (the daemon's reads end) and removes the device node.
    pub fn unplug(&self) {
        *self.b_master.lock().unwrap() = None;
        *self.b_slave.lock().unwrap() = None;
        let _ = std::fs::remove_file(&self.dongle);
    }

    /// Plugs a new adapter in: a new pty under the same `dongle` name.
    pub fn replug(&self) {
        let b = open_pty();
        relink(&self.dongle, &b.path);
        *self.b_master.lock().unwrap() = Some(b.master);
        *self.b_slave.lock().unwrap() = Some(b._slave);
    }
}

impl Drop for Cable {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Behaviour of the METAR server for one request.
#[derive(Clone, Debug)]
pub enum MetarReply {
    Ok(String),
    Status(u16),
    /// Accept, read the request, then say nothing for this long.
    Hang(Duration),
}

/// A tiny HTTP/1.1 server on 127.0.0.1: replies from a script, the last reply repeats.
pub struct MetarServer {
    pub url: String,
    pub requests: Arc<AtomicU64>,
}

impl MetarServer {
    pub fn start(script: Vec<MetarReply>) -> MetarServer {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!(
            "http://{}/api/data/metar?ids=KBTP&format=raw",
            listener.local_addr().unwrap()
        );
        let requests = Arc::new(AtomicU64::new(0));
        let count = requests.clone();
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { continue };
                let i = count.fetch_add(1, Ordering::Relaxed) as usize;
                let reply = script[i.min(script.len() - 1)].clone();
                std::thread::spawn(move || {
                    let mut req = Vec::new();
                    let mut buf = [0u8; 1024];
                    while !req.windows(4).any(|w| w == b"\r\n\r\n") {
                        match stream.read(&mut buf) {
                            Ok(0) | Err(_) => return,
                            Ok(n) => req.extend_from_slice(&buf[..n]),
                        }
                    }
                    let (status, body) = match reply {
                        MetarReply::Ok(body) => (200, body),
                        MetarReply::Status(s) => (s, "server error\n".to_string()),
                        MetarReply::Hang(d) => {
                            std::thread::sleep(d);
                            return;
                        }
                    };
                    let _ = write!(
                        stream,
                        "HTTP/1.1 {status} X\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                        body.len()
                    );
                });
            }
        });
        MetarServer { url, requests }
    }
}

/// A running `trajaird run`.
pub struct Daemon {
    pub child: Child,
    pub status_file: PathBuf,
    pub db: PathBuf,
    pub log: PathBuf,
}

impl Daemon {
    /// Starts `trajaird run` reading `dongle`, with the database and status in `dir`.
    /// `extra` adds flags (the default here: no window, no clock-sync wait, no METAR).
    pub fn start(dir: &Path, dongle: &Path, extra: &[&str]) -> Daemon {
        let device = dongle.display().to_string();
        Self::start_with_input(dir, &["--device", &device], extra)
    }

    /// As [`Daemon::start`] with any input flags (`--tcp host:port`).
    pub fn start_with_input(dir: &Path, input: &[&str], extra: &[&str]) -> Daemon {
        Self::start_limited(dir, input, extra, None)
    }

    /// As [`Daemon::start_with_input`], with the daemon's soft file-descriptor limit set to
    /// `nofile` (as a systemd `LimitNOFILE=` or a shell's `ulimit -n` would).
    pub fn start_limited(dir: &Path, input: &[&str], extra: &[&str], nofile: Option<u64>) -> Daemon {
        let db = dir.join("trajaird.sqlite");
        let status_file = dir.join("status.json");
        let log = (1..)
            .map(|k| dir.join(format!("daemon-{k}.log")))
            .find(|p| !p.exists())
            .unwrap();
        let _ = std::fs::remove_file(&status_file);
        let mut args: Vec<String> = vec!["run".into()];
        args.extend(input.iter().map(|s| s.to_string()));
        args.extend([
            "--db".into(),
            db.display().to_string(),
            "--status-file".into(),
            status_file.display().to_string(),
            "--no-clock-sync-wait".into(),
        ]);
        if !extra.contains(&"--batch-ms") {
            args.extend(["--batch-ms".into(), "200".into()]);
        }
        if !extra.contains(&"--metar-url") {
            args.push("--no-metar".into());
        }
        if !extra.contains(&"--debug-clock") {
            args.push("--no-window".into());
        }
        // never the default fixed ports: tests run daemons side by side
        for server in ["--http", "--beast-out"] {
            if !extra.contains(&server) {
                args.extend([server.into(), ANY_PORT.into()]);
            }
        }
        args.extend(extra.iter().map(|s| s.to_string()));
        let mut command = Command::new(BIN);
        command.args(&args).env("RUST_LOG", "info").stdout(Stdio::null()).stderr(File::create(&log).unwrap());
        if let Some(limit) = nofile {
            use std::os::unix::process::CommandExt;
            // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
            unsafe {
                command.pre_exec(move || {
                    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
                    if libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    r.rlim_cur = limit.min(r.rlim_max);
                    if libc::setrlimit(libc::RLIMIT_NOFILE, &r) != 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    Ok(())
                });
            }
        }
        let child = command.spawn().expect("start trajaird");
        let d = Daemon {
            child,
            status_file,
            db,
            log,
        };
        d.wait_for("the first status", Duration::from_secs(20), |_| true);
        d
    }

    pub fn status(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(&self.status_file).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The port the daemon's server listens on, `group` `"http"` or `"beast_out"` (its
    /// status group), once bound: started with [`ANY_PORT`].
    pub fn port(&self, group: &str) -> u16 {
        let s = self.wait_for(&format!("{group} listening"), Duration::from_secs(30), |s| s[group]["port"].as_u64().is_some_and(|p| p > 0));
        s[group]["port"].as_u64().map_or(0, |p| p as u16)
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Polls the status until `cond` holds; panics with the log after `timeout`.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        cond: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let start = Instant::now();
        loop {
            if let Some(s) = self.status() {
                if cond(&s) {
                    return s;
                }
            }
            if start.elapsed() > timeout {
                panic!(
                    "timed out waiting for {what}\nstatus: {:#?}\nlog:\n{}",
                    self.status(),
                    self.log_text()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// SIGTERM, then wait: the daemon commits everything and exits 0.
    pub fn stop(mut self) -> std::process::ExitStatus {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).unwrap();
        let status = self.child.wait().unwrap();
        std::mem::forget(self);
        status
    }

    pub fn kill_9(mut self) {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGKILL).unwrap();
        let _ = self.child.wait();
        std::mem::forget(self);
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `trajaird replay` of `capture` into `tty`; panics unless it exits 0.
pub fn replay(capture: &Path, tty: &Path, extra: &[&str]) {
    let out = Command::new(BIN)
        .args(["replay", "--capture"])
        .arg(capture)
        .arg("--to")
        .arg(tty)
        .args(extra)
        .output()
        .expect("start trajaird replay");
    assert!(
        out.status.success(),
        "replay failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every stored frame, in insertion order: (kind code, bytes).
pub fn stored_frames(db: &Path) -> Vec<(i64, Vec<u8>)> {
    let conn = rusqlite::Connection::open_with_flags(db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
        .unwrap();
    let mut stmt = conn
        .prepare("SELECT kind, bytes FROM raw_frames ORDER BY id")
        .unwrap();
    stmt.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

pub fn integrity_ok(db: &Path) -> bool {
    let conn = rusqlite::Connection::open(db).unwrap();
    let s: String = conn
        .query_row("PRAGMA integrity_check", [], |r| r.get(0))
        .unwrap();
    s == "ok"
}

/// What a framer makes of a capture: (kind code as stored, bytes) per frame.
pub fn expected_frames(data: &[u8], framer: &mut dyn trajair_core::framing::Framer) -> Vec<(i64, Vec<u8>)> {
    let mut out = Vec::new();
    framer.push_bytes(data, &mut |f| out.push((f.kind.index() as i64, f.data.to_vec())));
    framer.finish_input(&mut |f| out.push((f.kind.index() as i64, f.data.to_vec())));
    out
}

/// A synthetic Beast stream of `n` frames (mixed kinds, payloads full of 0x1a to
/// exercise escaping), deterministic from `seed`.
pub fn synthetic_beast(n: usize, seed: u64) -> Vec<u8> {
    let mut state = seed | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut out = Vec::new();
    for i in 0..n {
        let (kind, len) = match next() % 3 {
            0 => (b'1', 2),
            1 => (b'2', 7),
            _ => (b'3', 14),
        };
        out.push(0x1a);
        out.push(kind);
        let ticks = (i as u64) * 12_000; // 1 ms apart
        let mut body: Vec<u8> = ticks.to_be_bytes()[2..].to_vec();
        body.push((next() % 256) as u8);
        for _ in 0..len {
            body.push(if next() % 5 == 0 { 0x1a } else { (next() % 256) as u8 });
        }
        for b in body {
            out.push(b);
            if b == 0x1a {
                out.push(0x1a);
            }
        }
    }
    out
}

pub fn n(v: &serde_json::Value, path: &str) -> u64 {
    let mut cur = v;
    for key in path.split('.') {
        cur = &cur[key];
    }
    cur.as_u64().unwrap_or(0)
}

/// Other work on the machine beside a test, as on a Raspberry Pi that also runs readsb, a
/// browser client and a backup: two busy processes per core and a writer doing fsync'd
/// 64 KiB writes, until dropped. The live path must give the same results with it as
/// without (issue 11); `TRAJAIRD_TEST_LOAD=1` turns it on for the HIL tests
/// (`tests/ci.d/45-live-under-load.sh`, `tests/soak-live`).
pub struct Load {
    busy: Vec<Child>,
    stop: Arc<AtomicBool>,
    writer: Option<std::thread::JoinHandle<u64>>,
}

impl Load {
    /// The load when `TRAJAIRD_TEST_LOAD` is set to anything but `0` or empty.
    pub fn from_env(dir: &Path) -> Option<Load> {
        let on = std::env::var("TRAJAIRD_TEST_LOAD").is_ok_and(|v| !v.is_empty() && v != "0");
        on.then(|| Load::start(dir))
    }

    pub fn start(dir: &Path) -> Load {
        let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
        let busy = (0..2 * cores)
            .map(|_| {
                Command::new("sh")
                    .args(["-c", "while :; do :; done"])
                    .stdin(Stdio::null())
                    .spawn()
                    .expect("start a busy process")
            })
            .collect();
        let stop = Arc::new(AtomicBool::new(false));
        let path = dir.join("load-writer.bin");
        let writer = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut f = File::create(&path).expect("load writer file");
                let block = vec![0x5au8; 64 * 1024];
                let mut written = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    if f.write_all(&block).is_err() || f.sync_data().is_err() {
                        break;
                    }
                    written += block.len() as u64;
                    // Keep the file at 64 MiB at most.
                    if written.is_multiple_of(64 << 20) {
                        let _ = f.set_len(0);
                        let _ = std::io::Seek::seek(&mut f, std::io::SeekFrom::Start(0));
                    }
                }
                written
            })
        };
        eprintln!("load: {} busy processes and an fsync writer", 2 * cores);
        Load { busy, stop, writer: Some(writer) }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        for c in &mut self.busy {
            let _ = c.kill();
            let _ = c.wait();
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.writer.take() {
            if let Ok(bytes) = w.join() {
                eprintln!("load: the writer synced {} MiB", bytes >> 20);
            }
        }
    }
}

/// The replay speed of the HIL prediction tests (`TRAJAIRD_TEST_SPEED`, default `default`).
pub fn test_speed(default: u32) -> u32 {
    std::env::var("TRAJAIRD_TEST_SPEED").ok().and_then(|s| s.parse().ok()).filter(|s| (1..=100).contains(s)).unwrap_or(default)
}

/// The `--http` / `--beast-out` argument of a test daemon: port 0, the kernel picks a free
/// one (read back with [`Daemon::port`]), so tests running side by side never race for one.
pub const ANY_PORT: &str = "127.0.0.1:0";

/// `GET path` on the daemon's HTTP server: (status, body), None if it did not answer.
pub fn http_get(port: u16, path: &str) -> Option<(u16, String)> {
    http_request(port, &format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"))
}

/// One raw HTTP/1.1 request; the response's status and body.
pub fn http_request(port: u16, request: &str) -> Option<(u16, String)> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    s.write_all(request.as_bytes()).ok()?;
    let mut raw = String::new();
    s.read_to_string(&mut raw).ok()?;
    let (head, body) = raw.split_once("\r\n\r\n")?;
    let status = head.split_whitespace().nth(1)?.parse().ok()?;
    Some((status, body.to_string()))
}

/// The body of a 200 response as JSON.
pub fn get_json(port: u16, path: &str) -> Option<serde_json::Value> {
    match http_get(port, path)? {
        (200, body) => serde_json::from_str(&body).ok(),
        _ => None,
    }
}

/// The sum of a metric's samples (all label sets) on `/metrics`.
pub fn metric(port: u16, name: &str) -> f64 {
    let (_, text) = http_get(port, "/metrics").expect("/metrics");
    text.lines()
        .filter(|l| l.starts_with(name) && l[name.len()..].starts_with([' ', '{']))
        .map(|l| l.rsplit_once(' ').unwrap().1.parse::<f64>().unwrap())
        .sum()
}

/// `trajaird eval --model <the compiled-in model's file> --db DB`: the offline recomputation of what the
/// live loop stored, as JSON.
pub fn eval_db(db: &Path) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(BIN)
        .args(["eval", "--model"])
        .arg(root.join(trajaird::predict::model::DEFAULT_MODEL_ID))
        .arg("--db")
        .arg(db)
        .output()
        .unwrap();
    assert!(out.status.success(), "eval --db: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Raises this process's soft file-descriptor limit to its hard limit (a test that holds
/// more sockets than the usual 1024); returns the new soft limit.
pub fn raise_own_nofile() -> u64 {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: plain libc calls on a local struct.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_NOFILE, &mut r), 0);
        r.rlim_cur = r.rlim_max;
        assert_eq!(libc::setrlimit(libc::RLIMIT_NOFILE, &r), 0);
    }
    r.rlim_cur
}

/// The daemon's page at `http` in headless Chromium, offline and quiet, with more arguments
/// (`--dump-dom` returns the DOM after the page's first fetches and draws,
/// `--screenshot=PNG` writes a picture; both work in one run). None when Chromium is not
/// installed, which CI (CI set) does not accept.
pub fn chromium_page(http: u16, profile: &Path, args: &[&str]) -> Option<String> {
    let exe = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()));
    let Some(exe) = exe else {
        assert!(std::env::var_os("CI").is_none(), "chromium is required in CI");
        eprintln!("chromium not installed: page check skipped");
        return None;
    };
    let out = Command::new(exe)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--hide-scrollbars", "--window-size=1400,900", "--virtual-time-budget=3000"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(format!("http://127.0.0.1:{http}/"))
        .output()
        .unwrap();
    assert!(out.status.success(), "chromium: {}", String::from_utf8_lossy(&out.stderr));
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The number in the DOM attribute `attr="N"` the page writes (counts of what it drew).
pub fn dom_count(dom: &str, attr: &str) -> u64 {
    dom_attr(dom, attr).parse().unwrap()
}

/// Where the HIL tests keep their screenshots (CI's artefacts).
pub fn screenshot_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/ci-artifacts");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The text of the DOM attribute `attr="..."`.
pub fn dom_attr<'a>(dom: &'a str, attr: &str) -> &'a str {
    let key = format!("{attr}=\"");
    let at = dom.find(&key).unwrap_or_else(|| panic!("{attr} not in {dom}"));
    dom[at + key.len()..].split('"').next().unwrap()
}
