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
