//! Hardware-in-the-loop: the collection window in the real daemon, with an injected clock
//! (`run --debug-clock`) crossing 01:00 on the fall-back day and 23:00 on the
//! spring-forward day; and configuration errors as the binary reports them.
mod hil_support;

use std::process::Command;
use std::time::Duration;

use hil_support::*;
use trajair_core::framing::BeastFramer;

const LONG: Duration = Duration::from_secs(60);

fn events(db: &std::path::Path) -> Vec<String> {
    let conn = rusqlite::Connection::open(db).unwrap();
    let mut stmt = conn.prepare("SELECT kind FROM events ORDER BY id").unwrap();
    stmt.query_map([], |r| r.get(0))
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap()
}

/// Replays `before` while the window is in one state, waits for the change, replays `after`.
fn across_a_change(name: &str, clock: &str, open_before: bool) {
    let dir = scratch(name);
    let before = dir.join("before.beast");
    let after = dir.join("after.beast");
    let (a, b) = (synthetic_beast(200, 21), synthetic_beast(300, 22));
    std::fs::write(&before, &a).unwrap();
    std::fs::write(&after, &b).unwrap();
    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, &["--format", "beast", "--debug-clock", clock]);
    daemon.wait_for("connect", LONG, |s| s["input"]["connected"] == true);
    assert_eq!(daemon.status().unwrap()["window"]["recording"], open_before);
    replay(&before, &cable.replay_tty, &["--speed", "0"]);
    let key = if open_before { "window.frames_recorded" } else { "window.frames_outside_window" };
    daemon.wait_for("the first batch", LONG, |s| n(s, key) >= 200);
    let s = daemon.wait_for("the window to change", LONG, |s| {
        s["window"]["recording"] == !open_before
    });
    assert_eq!(s["window"]["time_zone"], "America/New_York");
    replay(&after, &cable.replay_tty, &["--speed", "0"]);
    let key = if open_before { "window.frames_outside_window" } else { "window.frames_recorded" };
    daemon.wait_for("the second batch", LONG, |s| n(s, key) >= 300);
    std::thread::sleep(Duration::from_millis(500));
    assert!(daemon.stop().success());

    let db = dir.join("trajaird.sqlite");
    let recorded = if open_before { &a } else { &b };
    assert_eq!(stored_frames(&db), expected_frames(recorded, &mut BeastFramer::new()));
    let ev = events(&db);
    let change = if open_before { "window_closed" } else { "window_open" };
    assert!(ev.iter().any(|e| e == change), "{ev:?}");
}

/// 2026-11-01 (fall back): 00:59:55 EDT = 04:59:55Z; the window opens at 01:00 EDT.
#[test]
fn window_opens_at_01_00_on_the_fall_back_day() {
    across_a_change("window-open", "2026-11-01T04:59:55Z@1", false);
}

/// 2026-03-08 (spring forward): 22:59:55 EDT = 02:59:55Z on the 9th; closes at 23:00 EDT.
#[test]
fn window_closes_at_23_00_on_the_spring_forward_day() {
    across_a_change("window-close", "2026-03-09T02:59:55Z@1", true);
}

fn run_config(args: &[&str]) -> (bool, String) {
    let out = Command::new(BIN).arg("run").args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn configuration_errors_are_clear_and_stop_the_daemon_before_it_opens_anything() {
    let dir = scratch("config");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[input]\ndevice = \"/dev/adsb\"\nbuad = 3000000\n").unwrap();
    let (ok, err) = run_config(&["--config", bad.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("buad") && err.contains("bad.toml"), "{err}");

    std::fs::write(&bad, "[site]\ntime_zone = \"America/Pittsburgh\"\n").unwrap();
    let (ok, err) = run_config(&["--config", bad.to_str().unwrap(), "--device", "/dev/null"]);
    assert!(!ok);
    assert!(err.contains("America/Pittsburgh"), "{err}");

    let (ok, err) = run_config(&["--device", "/dev/adsb", "--baud", "4000000"]);
    assert!(!ok);
    assert!(err.contains("4000000"), "{err}");

    let (ok, err) = run_config(&[]);
    assert!(!ok);
    assert!(err.contains("exactly one of `device`"), "{err}");

    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/trajaird.toml");
    let out = Command::new(BIN)
        .args(["run", "--config", example, "--check-config", "--baud", "921600"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("baud: 921600") && text.contains("KBTP"), "{text}");
}
