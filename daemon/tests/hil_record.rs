//! Hardware-in-the-loop: real captures through `trajaird replay` -> pty -> `trajaird run`;
//! every frame of each capture must be in the database, with its bytes, in order.
mod hil_support;

use std::time::Duration;

use hil_support::*;
use trajair_core::framing::{BeastFramer, Dump978Framer, Framer};

fn scratch_path(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("hil-{name}"))
}

/// Replays `capture` at `speed` (0: as fast as the pty takes it) into `trajaird run`.
fn record_capture(name: &str, capture: &std::path::Path, framer: &mut dyn Framer, run_flags: &[&str], speed: &str) {
    let data = std::fs::read(capture).unwrap();
    let expected = expected_frames(&data, framer);
    assert!(!expected.is_empty());
    let dir = scratch(name);
    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, run_flags);
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| {
        s["input"]["connected"] == true
    });
    replay(capture, &cable.replay_tty, &["--speed", speed]);
    let want = expected.len() as u64;
    daemon.wait_for("every frame committed", Duration::from_secs(60), |s| {
        n(s, "store.frames_committed") >= want
    });
    let status = daemon.stop();
    assert!(status.success(), "daemon exit {status:?}");
    let stored = stored_frames(&dir.join("trajaird.sqlite"));
    assert_eq!(stored.len(), expected.len(), "frame count");
    for (i, (got, want)) in stored.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "frame {i} differs");
    }
    assert!(integrity_ok(&dir.join("trajaird.sqlite")));
}

#[test]
#[ignore = "needs ../shared"]
fn beast_capture_every_frame_in_the_database_with_its_bytes() {
    let capture = shared_dir().join("captures/beast/ulss7-2018-04-03.beast");
    // 13,954 frames (captures/README.md); the framer must agree before the daemon is judged.
    let data = std::fs::read(&capture).unwrap();
    assert_eq!(expected_frames(&data, &mut BeastFramer::new()).len(), 13_954);
    // At twice its own timing, not as fast as possible: the tracker's clock is the frame's
    // arrival, and readsb's plausibility check (30 m + what the aircraft can fly since its
    // last fix, up to twice that along its track) refuses about half the positions when
    // their 0.5 s spacing is squeezed into milliseconds. The replay takes ~75 s: the
    // capture's two interleaved copies step back in time 1,355 times.
    record_capture("beast-ulss7", &capture, &mut BeastFramer::new(), &["--format", "beast"], "2");

    // Decoded on the way in: positions near St Petersburg (59.8 N 30.3 E) for the 11
    // aircraft (pyModeS 3.6.1 resolves 1,497 airborne positions, captures/README.md).
    let conn = rusqlite::Connection::open(scratch_path("beast-ulss7").join("trajaird.sqlite")).unwrap();
    let (fixes, aircraft, min_lat, max_lat, min_lon, max_lon): (i64, i64, f64, f64, f64, f64) = conn
        .query_row(
            "SELECT count(*), count(DISTINCT address), min(lat), max(lat), min(lon), max(lon) FROM fixes",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?)),
        )
        .unwrap();
    eprintln!("fixes {fixes}, aircraft {aircraft}, lat {min_lat}..{max_lat}, lon {min_lon}..{max_lon}");
    assert!(fixes >= 1400, "{fixes} fixes");
    assert!(aircraft >= 10, "{aircraft} aircraft");
    assert!(min_lat > 57.0 && max_lat < 63.0 && min_lon > 25.0 && max_lon < 40.0);
    let callsigns: i64 = conn
        .query_row("SELECT count(DISTINCT address) FROM identities WHERE callsign <> ''", [], |r| r.get(0))
        .unwrap();
    assert!(callsigns >= 5, "{callsigns} aircraft with a callsign");
}

#[test]
#[ignore = "needs ../shared"]
fn uat_dump978_capture_every_frame_in_the_database() {
    let capture = shared_dir().join("captures/uat/dump978-sample.txt");
    record_capture("uat-dump978", &capture, &mut Dump978Framer::new(), &[], "0");
}

#[test]
#[ignore = "needs ../shared"]
fn uat_stratux_log_every_frame_in_the_database() {
    let capture = shared_dir().join("captures/uat/stratux-uat-2015-09-07.log");
    record_capture("uat-stratux", &capture, &mut Dump978Framer::new(), &["--format", "uat"], "0");
}

/// Needs no shared data: a synthetic Beast stream full of escapes, auto-detected, plus
/// the Beast option commands the daemon must send to a Beast at open.
#[test]
fn synthetic_beast_auto_detected_and_options_sent() {
    let dir = scratch("synthetic-beast");
    let capture = dir.join("synthetic.beast");
    std::fs::write(&capture, synthetic_beast(3000, 7)).unwrap();
    record_capture("synthetic-beast-run", &capture, &mut BeastFramer::new(), &[], "0");

    // Options: only when the format is known to be Beast.
    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast"]);
    daemon.wait_for("connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    let want: Vec<u8> = "CdEfghiJ".bytes().flat_map(|c| [0x1a, b'1', c]).collect();
    assert_eq!(cable.read_from_daemon(want.len(), Duration::from_secs(10)), want);
    assert!(daemon.stop().success());
}

/// Needs no shared data: issue 13's compaction inside a running `trajaird run`, not only
/// through the store writer's API. The bundled near-miss scene (two KBTP tracks, 221 s)
/// synthesised as Beast and replayed at 10x into a daemon whose test clock runs at 10x
/// and whose recent tier is 0 h (`store.recent_hours = 0`: everything before the newest
/// frame's minute is compacted while it records). Then every frame is in the database
/// exactly once, in order, with its bytes, read through both tiers by `trajaird query`;
/// some are in chunks, as are fixes; the fixes query gives every stored fix once.
#[test]
fn compaction_inside_a_running_daemon_keeps_every_frame_once_in_order() {
    let dir = scratch("compacting-run");
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/near-miss/7days1-test-7-24.txt");
    let capture = dir.join("scene.beast");
    let out = std::process::Command::new(BIN)
        .args(["synth", "--format", "beast", "--seed", "3", "--scene"])
        .arg(&scene)
        .arg("--out")
        .arg(&capture)
        .output()
        .unwrap();
    assert!(out.status.success(), "synth: {}", String::from_utf8_lossy(&out.stderr));
    let expected = expected_frames(&std::fs::read(&capture).unwrap(), &mut BeastFramer::new());
    assert!(expected.len() > 1000, "{} frames", expected.len());
    let config = dir.join("trajaird.toml");
    std::fs::write(&config, "[store]\nrecent_hours = 0\n").unwrap();
    let cable = Cable::new(&dir);
    let speed = 10;
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    let config_arg = config.display().to_string();
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast", "--no-window", "--debug-clock", &clock, "--seed", "7", "--config", &config_arg]);
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    replay(&capture, &cable.replay_tty, &["--speed", &speed.to_string()]);
    let want = expected.len() as u64;
    daemon.wait_for("every frame committed", Duration::from_secs(120), |s| n(s, "store.frames_committed") >= want);
    // The scene spans at least 221 s of the clock, so its first minutes are before the
    // newest frame's minute whatever the machine's speed: compaction has work.
    daemon.wait_for("frames and fixes compacted", Duration::from_secs(120), |s| {
        n(s, "store.frames_compacted") > 0 && n(s, "store.fixes_compacted") > 0
    });
    let fixes_committed = n(&daemon.status().unwrap(), "store.fixes_committed");
    let status = daemon.stop();
    assert!(status.success(), "daemon exit {status:?}");
    let db = dir.join("trajaird.sqlite");
    assert!(integrity_ok(&db));

    let query_with = |what: &str, extra: &[&str]| -> Vec<serde_json::Value> {
        let o = std::process::Command::new(BIN)
            .args(["query", "--db"])
            .arg(&db)
            .args(["--from", "0", "--to", "1e12", "--what", what, "--format", "jsonl"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "query: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let query = |what: &str| query_with(what, &[]);
    let frames = query("frames");
    assert_eq!(frames.len(), expected.len(), "every frame once, rows and chunks");
    for (i, (got, (_, bytes))) in frames.iter().zip(&expected).enumerate() {
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        assert_eq!(got["bytes"], hex, "frame {i}");
    }
    // One aircraft's frames (--hex) over both tiers: those of the capture with its address.
    let address = expected.iter().find_map(|(kind, bytes)| trajaird::store::chunks::frame_address(*kind, bytes)).expect("a Mode S frame");
    let hex = format!("{address:06x}");
    let got = query_with("frames", &["--hex", &hex]);
    let want: Vec<String> = expected
        .iter()
        .filter(|(kind, bytes)| trajaird::store::chunks::frame_address(*kind, bytes) == Some(address))
        .map(|(_, bytes)| bytes.iter().map(|b| format!("{b:02x}")).collect())
        .collect();
    assert!(want.len() > 100 && want.len() < expected.len(), "{} of {} frames are {hex}'s", want.len(), expected.len());
    assert_eq!(got.iter().map(|f| f["bytes"].as_str().unwrap().to_string()).collect::<Vec<_>>(), want, "{hex}'s frames");
    let times: Vec<f64> = frames.iter().map(|f| f["rx_time"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "in arrival order");
    let conn = rusqlite::Connection::open(&db).unwrap();
    let count = |sql: &str| -> i64 { conn.query_row(sql, [], |r| r.get(0)).unwrap() };
    let (in_chunks, rows) = (count("SELECT coalesce(sum(count), 0) FROM frame_chunks"), count("SELECT count(*) FROM raw_frames"));
    eprintln!("{} frames: {in_chunks} in {} chunks, {rows} rows", expected.len(), count("SELECT count(*) FROM frame_chunks"));
    assert!(in_chunks > 0 && rows > 0, "both tiers hold frames");
    assert_eq!((in_chunks + rows) as usize, expected.len());
    let fixes = query("fixes");
    let fixes_in_chunks = count("SELECT coalesce(sum(count), 0) FROM fix_chunks");
    eprintln!("{} fixes: {fixes_in_chunks} in chunks", fixes.len());
    assert!(fixes_in_chunks > 0);
    assert_eq!(fixes.len() as u64, fixes_committed, "every committed fix once, rows and chunks");
}
