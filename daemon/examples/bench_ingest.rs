//! Benchmark: Beast at the 3 Mbaud line rate through a pseudo-terminal into `trajaird run`
//! for a minute; every frame must be in the database (zero lost). Reports frames/s, CPU
//! and peak RSS of the daemon (from `/usr/bin/time -v`).
//!
//! ```text
//! cargo build --release -p trajaird --examples
//! target/release/examples/bench_ingest [--seconds 60] [--line-rate 3000000] \
//!     [--capture ../shared/captures/beast/ulss7-2018-04-03.beast] [--bin target/release/trajaird]
//! ```
//! Uses a core for the run; not part of CI. Layout as the HIL tests: `trajaird replay
//! --line-rate` -> pty A -> copy thread -> pty B -> `trajaird run`.
use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use trajair_core::framing::{BeastFramer, Framer};

fn open_pty() -> (File, OwnedFd, PathBuf) {
    let pair = nix::pty::openpty(None, None).expect("openpty");
    for fd in [pair.master.as_raw_fd(), pair.slave.as_raw_fd()] {
        // SAFETY: fcntl on fds we own; children must not inherit them.
        unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
    }
    let mut t = nix::sys::termios::tcgetattr(&pair.slave).expect("tcgetattr");
    nix::sys::termios::cfmakeraw(&mut t);
    nix::sys::termios::tcsetattr(&pair.slave, nix::sys::termios::SetArg::TCSANOW, &t).unwrap();
    let path = std::fs::read_link(format!("/proc/self/fd/{}", pair.slave.as_raw_fd())).unwrap();
    (File::from(pair.master), pair.slave, path)
}

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
        .unwrap_or_else(|| default.to_string())
}

fn status(path: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

fn main() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let seconds: f64 = arg("--seconds", "60").parse().expect("--seconds");
    let line_rate = arg("--line-rate", "3000000");
    let capture = PathBuf::from(arg(
        "--capture",
        &format!("{root}/../shared/captures/beast/ulss7-2018-04-03.beast"),
    ));
    let bin = PathBuf::from(arg("--bin", &format!("{root}/target/release/trajaird")));
    let data = std::fs::read(&capture).expect("capture");
    let mut framer = BeastFramer::new();
    let mut per_pass = 0u64;
    framer.push_bytes(&data, &mut |_| per_pass += 1);

    let dir = std::env::temp_dir().join(format!("trajaird-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (a_master, _a_slave, a_path) = open_pty();
    let (b_master, _b_slave, b_path) = open_pty();
    // The cable: blocking copy A -> B (back-pressure, never loss).
    std::thread::spawn(move || {
        let (mut r, mut w) = (a_master, b_master);
        let mut buf = vec![0u8; 64 * 1024];
        loop {
            match r.read(&mut buf) {
                Ok(0) | Err(_) => std::thread::sleep(Duration::from_millis(1)),
                Ok(n) => w.write_all(&buf[..n]).expect("cable write"),
            }
        }
    });
    let db = dir.join("bench.sqlite");
    let status_file = dir.join("status.json");
    let time_log = dir.join("time.txt");
    let mut daemon = Command::new("/usr/bin/time")
        .arg("-v")
        .arg("-o")
        .arg(&time_log)
        .arg(&bin)
        .args(["run", "--format", "beast", "--no-metar", "--no-window", "--no-clock-sync-wait"])
        .arg("--device")
        .arg(&b_path)
        .arg("--db")
        .arg(&db)
        .arg("--status-file")
        .arg(&status_file)
        .env("RUST_LOG", "warn")
        .stderr(File::create(dir.join("daemon.log")).unwrap())
        .spawn()
        .expect("start /usr/bin/time trajaird run");
    let start = Instant::now();
    while !status(&status_file).is_some_and(|s| s["input"]["connected"] == true) {
        assert!(start.elapsed() < Duration::from_secs(20), "daemon did not connect");
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!("replaying {} at {line_rate} bit/s for {seconds} s ...", capture.display());
    let replay = Command::new(&bin)
        .args(["replay", "--line-rate", &line_rate, "--loop-for", &seconds.to_string()])
        .arg("--capture")
        .arg(&capture)
        .arg("--to")
        .arg(&a_path)
        .stderr(Stdio::piped())
        .output()
        .expect("replay");
    let replay_text = String::from_utf8_lossy(&replay.stderr);
    let passes: u64 = replay_text
        .split_whitespace()
        .skip_while(|w| *w != "replayed")
        .nth(1)
        .and_then(|w| w.parse().ok())
        .expect("replay summary");
    let replay_s = start.elapsed().as_secs_f64();
    let sent = passes * per_pass;
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut committed = 0;
    while Instant::now() < deadline {
        committed = status(&status_file).map_or(0, |s| s["store"]["frames_committed"].as_u64().unwrap_or(0));
        if committed >= sent {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let pid = nix::unistd::Pid::from_raw(daemon.id() as i32);
    // /usr/bin/time does not forward signals: SIGTERM its child (the daemon) by pid.
    let children = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children")).unwrap_or_default();
    for child in children.split_whitespace().filter_map(|c| c.parse::<i32>().ok()) {
        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(child), nix::sys::signal::Signal::SIGTERM);
    }
    let _ = daemon.wait();
    let conn = rusqlite::Connection::open(&db).unwrap();
    let stored: i64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0)).unwrap();
    let final_status = status(&status_file).unwrap_or_default();
    let time = std::fs::read_to_string(&time_log).unwrap_or_default();
    let pick = |key: &str| {
        time.lines()
            .find(|l| l.trim_start().starts_with(key))
            .and_then(|l| l.rsplit(": ").next())
            .unwrap_or("?")
            .trim()
            .to_string()
    };
    println!("capture            {} ({per_pass} frames, {} bytes per pass)", capture.display(), data.len());
    println!("line rate          {line_rate} bit/s, {passes} passes in {replay_s:.1} s");
    println!("frames sent        {sent} ({:.0} frames/s)", sent as f64 / replay_s);
    println!("frames stored      {stored}");
    println!("frames lost        {}", sent as i64 - stored);
    println!("framer garbage     {} bytes, resyncs {}", final_status["framer"]["garbage_bytes"], final_status["framer"]["resyncs"]);
    println!("max commit         {} ms", final_status["store"]["max_commit_ms"]);
    println!("daemon CPU         {} (user {} s, system {} s, wall {})",
        pick("Percent of CPU"), pick("User time"), pick("System time"), pick("Elapsed"));
    println!("daemon peak RSS    {} kB", pick("Maximum resident set size"));
    let _ = committed;
    let _ = std::fs::remove_dir_all(&dir);
}
