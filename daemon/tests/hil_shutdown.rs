//! Graceful shutdown (issue 12): SIGTERM while a capture is streaming in and the daemon is
//! predicting. It exits 0 in bounded time; every frame it had read is in the database (the
//! final status file, written after the input stopped, counts them); every prediction it made,
//! the last tick's included, is stored.
mod hil_support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hil_support::*;

const LONG: Duration = Duration::from_secs(60);

#[test]
fn sigterm_mid_stream_keeps_every_frame_read_and_every_prediction_made() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let capture = root.join("tests/captures/7days1-test-139.beast");
    let dir = scratch("shutdown");
    let cable = Cable::new(&dir);
    let clock = format!("{}@5", jiff::Timestamp::now());
    // The default batch period: a second of frames is pending in the writer at any time.
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast", "--no-window", "--debug-clock", &clock, "--http", ANY_PORT, "--beast-out", "", "--batch-ms", "1000"]);
    daemon.wait_for("the input to connect", LONG, |s| s["input"]["connected"] == true);
    let mut replay = Command::new(BIN)
        .args(["replay", "--capture"])
        .arg(&capture)
        .arg("--to")
        .arg(&cable.replay_tty)
        .args(["--speed", "5"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Mid-stream, once predictions are being made.
    daemon.wait_for("predictions", LONG, |s| n(s, "predict.predictions") >= 20);
    let status_path = daemon.status_file.clone();
    let db = daemon.db.clone();
    let started = Instant::now();
    let status = daemon.stop();
    let took = started.elapsed();
    let _ = replay.kill();
    let _ = replay.wait();
    assert!(status.success(), "{status:?}");
    eprintln!("stopped in {took:?}");
    // Bounded: the daemon's own limit (daemon::SHUTDOWN_LIMIT, 10 s) plus the exit.
    assert!(took < Duration::from_secs(15), "{took:?}");
    let last: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&status_path).unwrap()).unwrap();
    let read = n(&last, "framer.frames");
    let made = n(&last, "predict.predictions");
    assert!(read > 100 && made >= 20, "{last:#}");
    let conn = rusqlite::Connection::open(&db).unwrap();
    let stored: u64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get::<_, i64>(0)).unwrap() as u64;
    let predictions: u64 = conn.query_row("SELECT count(*) FROM predictions", [], |r| r.get::<_, i64>(0)).unwrap() as u64;
    assert_eq!(stored, read, "every frame read before the signal is stored");
    assert_eq!(n(&last, "store.frames_committed"), read);
    assert_eq!(predictions, made, "every prediction made, the last tick's too, is stored");
    // The stored frames are the capture's first frames, in order.
    let data = std::fs::read(&capture).unwrap();
    let want = expected_frames(&data, &mut trajair_core::framing::BeastFramer::new());
    assert_eq!(stored_frames(&db), want[..stored as usize].to_vec());
    assert!(integrity_ok(&db));
    let log = std::fs::read_to_string(dir.join("daemon-1.log")).unwrap();
    assert!(log.contains("everything read is committed"), "{log}");
}
