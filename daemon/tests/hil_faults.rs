//! Hardware-in-the-loop faults, each its own test, each counted by the daemon:
//! pty closed and reopened mid-stream, garbage and truncated frames, METAR server errors,
//! hangs and malformed reports, a full database, `kill -9` during ingestion.
//! Synthetic Beast input, so these run without ../shared.
mod hil_support;

use std::time::Duration;

use hil_support::*;
use trajair_core::framing::BeastFramer;

const LONG: Duration = Duration::from_secs(60);

fn connected(d: &Daemon, connects: u64) {
    d.wait_for("the input to connect", LONG, |s| {
        s["input"]["connected"] == true && n(s, "input.connects") >= connects
    });
}

/// Byte offset just after the `frames`-th complete Beast frame of `stream`.
fn frame_end_offset(stream: &[u8], frames: usize) -> usize {
    let mut framer = BeastFramer::new();
    let mut seen = 0;
    for (i, b) in stream.iter().enumerate() {
        if seen == frames {
            return i;
        }
        framer.push(std::slice::from_ref(b), |_| seen += 1);
    }
    stream.len()
}

#[test]
fn pty_closed_and_reopened_mid_stream_loses_nothing() {
    let dir = scratch("unplug");
    let stream = synthetic_beast(4000, 11);
    let expected = expected_frames(&stream, &mut BeastFramer::new());
    // Split at a frame boundary: the frames of the first half, then the rest.
    let first = dir.join("first.beast");
    let second = dir.join("second.beast");
    let cut = frame_end_offset(&stream, 2000);
    std::fs::write(&first, &stream[..cut]).unwrap();
    std::fs::write(&second, &stream[cut..]).unwrap();

    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast", "--input-lost-after", "2", "--http", ANY_PORT, "--beast-out", ""]);
    let http = daemon.port("http");
    connected(&daemon, 1);
    replay(&first, &cable.replay_tty, &["--speed", "0"]);
    daemon.wait_for("the first half", LONG, |s| n(s, "store.frames_committed") >= 2000);

    cable.unplug();
    daemon.wait_for("the unplug to be seen", LONG, |s| {
        n(s, "input.disconnects") == 1 && s["input"]["connected"] == false
    });
    // While unplugged the device node is gone: reopen attempts fail and are counted.
    daemon.wait_for("failed reopens", LONG, |s| n(s, "input.open_failures") >= 1);
    // Past input.lost_after_s the box says it is degraded: status, /healthz, /metrics.
    let s = daemon.wait_for("input lost", LONG, |s| s["health"]["input_lost"] == true);
    assert_eq!(s["health"]["degraded"], true);
    assert!(s["health"]["reasons"][0].as_str().unwrap().contains("input lost"), "{s:#}");
    let (status, body) = http_get(http, "/healthz").expect("/healthz");
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("degraded: input lost") && body.contains("not connected"), "{body}");
    assert_eq!(metric(http, "trajaird_input_lost"), 1.0);
    assert_eq!(metric(http, "trajaird_degraded"), 1.0);
    cable.replug();
    connected(&daemon, 2);
    replay(&second, &cable.replay_tty, &["--speed", "0"]);
    daemon.wait_for("everything", LONG, |s| n(s, "store.frames_committed") >= 4000);
    daemon.wait_for("health back", LONG, |s| s["health"]["degraded"] == false);
    let (status, body) = http_get(http, "/healthz").expect("/healthz");
    assert_eq!(status, 200, "{body}");
    assert!(daemon.log_text().contains("input lost; reopening with backoff"));
    assert!(daemon.stop().success());

    let stored = stored_frames(&dir.join("trajaird.sqlite"));
    assert_eq!(stored, expected);
    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    let lost: i64 = conn
        .query_row("SELECT count(*) FROM events WHERE kind = 'input_lost'", [], |r| r.get(0))
        .unwrap();
    assert_eq!(lost, 1);
}

#[test]
fn garbage_and_truncated_frames_are_counted_and_good_frames_kept() {
    let dir = scratch("garbage");
    let good = synthetic_beast(500, 5);
    let good_frames = expected_frames(&good, &mut BeastFramer::new());
    // Garbage (no 0x1a) before, a truncated frame (cut by the next frame start) in the
    // middle, then the good stream.
    let mut stream = b"noise noise noise \x00\x01\x02".to_vec();
    stream.extend_from_slice(&[0x1a, b'3', 0, 0, 0, 0, 0, 1, 0x55, 0x8d, 0x40]);
    stream.extend_from_slice(&good);
    let capture = dir.join("dirty.beast");
    std::fs::write(&capture, &stream).unwrap();

    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast"]);
    connected(&daemon, 1);
    replay(&capture, &cable.replay_tty, &["--speed", "0"]);
    let s = daemon.wait_for("the good frames", LONG, |s| {
        n(s, "store.frames_committed") >= good_frames.len() as u64
    });
    assert!(n(&s, "framer.garbage_bytes") >= 21, "{s:#}");
    assert!(n(&s, "framer.truncated") >= 1, "{s:#}");
    assert!(daemon.stop().success());
    assert_eq!(stored_frames(&dir.join("trajaird.sqlite")), good_frames);
}

#[test]
fn metar_500_hang_and_malformed_are_counted_and_never_fatal() {
    let dir = scratch("metar");
    // Observed a few minutes ago, so it is fresh.
    let obs = jiff::Timestamp::now().to_zoned_datetime(jiff::tz::TimeZone::UTC);
    let good = format!(
        "KBTP {:02}{:02}{:02}Z AUTO 27012G20KT 10SM CLR 05/M03 A3002 RMK AO2",
        obs.day(),
        obs.hour(),
        obs.minute()
    );
    let good = good.as_str();
    // A 250 KB "report" (one line) is stored cut, counted, and never served whole.
    let huge = format!("KBTP {}", "X".repeat(250_000));
    let server = MetarServer::start(vec![
        MetarReply::Status(500),
        MetarReply::Hang(Duration::from_secs(5)),
        MetarReply::Ok("<html>maintenance</html>\n".into()),
        MetarReply::Ok(format!("{huge}\n")),
        MetarReply::Ok(format!("{good}\n")),
    ]);
    let cable = Cable::new(&dir);
    let mut daemon = Daemon::start(
        &dir,
        &cable.dongle,
        &["--metar-url", &server.url, "--metar-interval", "1", "--metar-timeout", "1"],
    );
    let s = daemon.wait_for("all four replies", LONG, |s| {
        n(s, "metar.http_errors") >= 1
            && n(s, "metar.timeouts") >= 1
            && n(s, "metar.parse_errors") >= 2
            && n(s, "metar.reports_stored") >= 3
    });
    assert_eq!(n(&s, "metar.too_long"), 1);
    assert_eq!(s["metar"]["latest_raw"], good);
    assert_eq!(s["metar"]["stale"], false, "report of the fetch time is fresh: {s:#}");
    daemon.wait_for("the METAR rows", LONG, |s| n(s, "store.metar_committed") >= 3);
    assert!(daemon.alive());
    assert!(daemon.stop().success());

    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    let rows: Vec<(String, i64, Option<i64>, Option<i64>)> = conn
        .prepare("SELECT raw, parse_ok, wind_dir_deg, wind_gust_kt FROM metar ORDER BY id")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(
        rows,
        vec![
            ("<html>maintenance</html>".to_string(), 0, None, None),
            (huge[..1024].to_string(), 0, None, None),
            (good.to_string(), 1, Some(270), Some(20)),
        ]
    );
}

#[test]
fn full_database_keeps_running_says_so_and_keeps_what_was_committed() {
    let dir = scratch("full");
    let small = dir.join("small.beast");
    std::fs::write(&small, synthetic_beast(1000, 4)).unwrap();
    let capture = dir.join("many.beast");
    std::fs::write(&capture, synthetic_beast(20_000, 3)).unwrap();
    let cable = Cable::new(&dir);
    let mut daemon = Daemon::start(
        &dir,
        &cable.dongle,
        &["--format", "beast", "--max-db-bytes", "600000", "--http", ANY_PORT, "--beast-out", ""],
    );
    let http = daemon.port("http");
    connected(&daemon, 1);
    replay(&small, &cable.replay_tty, &["--speed", "0"]);
    daemon.wait_for("a first commit", LONG, |s| n(s, "store.frames_committed") >= 1000);
    replay(&capture, &cable.replay_tty, &["--speed", "0"]);
    let s = daemon.wait_for("the database to fill", LONG, |s| {
        s["store"]["disk_full"] == true
            && n(s, "store.frames_committed") + n(s, "store.rows_dropped_full") >= 21_000
    });
    assert!(n(&s, "store.rows_dropped_full") > 0);
    assert!(n(&s, "store.frames_committed") >= 1000);
    assert!(daemon.log_text().contains("database is full"));
    // Monitoring sees it: /healthz is 503 with the reason, /metrics has the flag, and the
    // snapshot the page draws carries the banner's text.
    assert_eq!(s["health"]["disk_full"], true, "{s:#}");
    let (status, body) = http_get(http, "/healthz").expect("/healthz");
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("degraded: store full"), "{body}");
    assert_eq!(metric(http, "trajaird_store_disk_full"), 1.0);
    // The snapshot is rebuilt at each 1 Hz tick: the next one carries it.
    let started = std::time::Instant::now();
    let snap = loop {
        let snap = get_json(http, "/api/snapshot").expect("/api/snapshot");
        if snap["health"]["degraded"] == true || started.elapsed() > LONG {
            break snap;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_eq!(snap["health"]["degraded"], true, "{snap}");
    assert!(snap["health"]["reasons"][0].as_str().unwrap().contains("store full"));
    // Still alive and still reading: more input is counted, not fatal.
    replay(&capture, &cable.replay_tty, &["--speed", "0"]);
    daemon.wait_for("more drops", LONG, |s| {
        n(s, "store.frames_committed") + n(s, "store.rows_dropped_full") >= 41_000
    });
    assert!(daemon.alive());
    let committed = n(&daemon.status().unwrap(), "store.frames_committed");
    assert!(daemon.stop().success());
    let db = dir.join("trajaird.sqlite");
    assert!(integrity_ok(&db));
    assert_eq!(stored_frames(&db).len() as u64, committed);
}

#[test]
fn kill_9_during_ingestion_then_restart_loses_nothing_committed() {
    let dir = scratch("kill9");
    let stream = synthetic_beast(30_000, 9);
    let expected = expected_frames(&stream, &mut BeastFramer::new());
    let capture = dir.join("long.beast");
    std::fs::write(&capture, &stream).unwrap();
    let db = dir.join("trajaird.sqlite");
    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast"]);
    connected(&daemon, 1);
    // 1 ms between frames at speed 4: about 7.5 s of input; kill in the middle.
    let replay_thread = {
        let (capture, tty) = (capture.clone(), cable.replay_tty.clone());
        std::thread::spawn(move || replay(&capture, &tty, &["--speed", "4"]))
    };
    let status = daemon.wait_for("ingestion under way", LONG, |s| n(s, "store.frames_committed") >= 3000);
    let before = stored_frames(&db);
    assert!(!before.is_empty());
    // The last status before the kill: frames the daemon had read by then (a lower bound
    // of what it read before dying).
    let read_by_status = daemon.status().map_or(n(&status, "framer.frames"), |s| n(&s, "framer.frames"));
    daemon.kill_9();
    assert!(integrity_ok(&db), "integrity after kill -9");
    let after_kill = stored_frames(&db);
    assert!(after_kill.len() >= before.len());
    assert_eq!(&after_kill[..before.len()], &before[..], "committed rows survive");
    // Committed rows are a prefix of what was sent.
    assert_eq!(&expected[..after_kill.len()], &after_kill[..]);
    // What kill -9 costs: the rows read but not yet committed (the open batch, --batch-ms
    // 200 here, 1000 by default), at this replay's rate of about 4,000 frames/s.
    let lost = read_by_status.saturating_sub(after_kill.len() as u64);
    eprintln!("kill -9: {} frames committed, at least {read_by_status} read by the last status: at least {lost} lost (about {:.2} s of input at 4,000 frames/s)", after_kill.len(), lost as f64 / 4000.0);

    // Restart on the same database while the replay goes on.
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast"]);
    connected(&daemon, 1);
    replay_thread.join().unwrap();
    std::thread::sleep(Duration::from_millis(800));
    assert!(daemon.stop().success());
    assert!(integrity_ok(&db));
    let last = stored_frames(&db);
    assert_eq!(&last[..after_kill.len()], &after_kill[..]);
    assert!(last.len() > after_kill.len(), "the restarted daemon records on");
    // Every stored frame is one of the stream's frames (no corruption, no invention).
    let known: std::collections::HashSet<_> = expected.iter().collect();
    assert!(last.iter().all(|f| known.contains(f)));
}

/// The TCP Beast source (readsb / dump1090 port 30005 style): every frame of two
/// connections stored, the dropped connection counted and reconnected.
#[test]
fn tcp_beast_source_reconnects_and_loses_nothing() {
    use std::io::Write;
    let dir = scratch("tcp");
    let stream = synthetic_beast(2000, 13);
    let expected = expected_frames(&stream, &mut BeastFramer::new());
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let address = listener.local_addr().unwrap().to_string();
    let daemon = Daemon::start_with_input(&dir, &["--tcp", &address], &[]);
    // First connection: a third of the stream cut at an arbitrary byte, then closed.
    let cut = stream.len() / 3;
    let (mut first, _) = listener.accept().unwrap();
    first.write_all(&stream[..cut]).unwrap();
    drop(first);
    daemon.wait_for("the drop", LONG, |s| n(s, "input.disconnects") >= 1);
    // Second connection: everything again from the start of the frame that was cut.
    let (mut second, _) = listener.accept().unwrap();
    // The first frame the first connection did not complete starts where the frames
    // completed by `cut` end.
    let mut completed = 0usize;
    BeastFramer::new().push(&stream[..cut], |_| completed += 1);
    let resume = frame_end_offset(&stream, completed);
    second.write_all(&stream[resume..]).unwrap();
    let s = daemon.wait_for("every frame", LONG, |s| {
        n(s, "store.frames_committed") >= expected.len() as u64
    });
    assert_eq!(n(&s, "input.connects"), 2);
    assert!(n(&s, "framer.truncated") + n(&s, "framer.garbage_bytes") > 0, "the cut frame is counted");
    drop(second);
    assert!(daemon.stop().success());
    assert_eq!(stored_frames(&dir.join("trajaird.sqlite")), expected);
}
