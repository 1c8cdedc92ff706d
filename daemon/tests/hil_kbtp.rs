//! Hardware-in-the-loop on the committed KBTP captures (tests/captures, synthesised from
//! TrajAir 7days1 scenes by `trajaird synth`): Beast, impaired Beast, dump978 UAT and GDL 90
//! in its TRJCAP1 container go through `trajaird replay` -> pty -> `trajaird run`; every
//! frame is in the database with its bytes, and every format decodes to fixes near KBTP.
mod hil_support;

use std::path::{Path, PathBuf};
use std::time::Duration;

use hil_support::*;
use trajair_core::framing::{BeastFramer, Dump978Framer, Framer, Gdl90Framer};

fn capture(name: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/captures")).join(name)
}

/// The byte stream a capture puts on the line (TRJCAP1 records concatenated).
fn line_bytes(path: &Path) -> Vec<u8> {
    let data = std::fs::read(path).unwrap();
    if let Some(body) = data.strip_prefix(b"TRJCAP1\n".as_slice()) {
        let mut out = Vec::new();
        let mut pos = 0;
        while pos + 12 <= body.len() {
            let len = u32::from_le_bytes(body[pos + 8..pos + 12].try_into().unwrap()) as usize;
            out.extend_from_slice(&body[pos + 12..pos + 12 + len]);
            pos += 12 + len;
        }
        return out;
    }
    data
}

fn record(name: &str, framer: &mut dyn Framer, flags: &[&str]) -> PathBuf {
    let path = capture(name);
    let expected = expected_frames(&line_bytes(&path), framer);
    assert!(expected.len() > 100, "{name}: {} frames", expected.len());
    let dir = scratch(&format!("kbtp-{name}"));
    let cable = Cable::new(&dir);
    let daemon = Daemon::start(&dir, &cable.dongle, flags);
    daemon.wait_for("connect", Duration::from_secs(30), |s| s["input"]["connected"] == true);
    replay(&path, &cable.replay_tty, &["--speed", "0"]);
    let want = expected.len() as u64;
    daemon.wait_for("every frame", Duration::from_secs(60), |s| {
        n(s, "store.frames_committed") >= want
    });
    assert!(daemon.stop().success());
    let db = dir.join("trajaird.sqlite");
    let stored = stored_frames(&db);
    assert_eq!(stored.len(), expected.len(), "{name}: frame count");
    assert!(stored == expected, "{name}: frames differ");
    db
}

fn fixes(db: &Path) -> (i64, i64) {
    let conn = rusqlite::Connection::open(db).unwrap();
    conn.query_row(
        // KBTP is at 40.7779 N, 79.9499 W: every fix within about 25 km of it.
        "SELECT count(*), sum(abs(lat - 40.7779) > 0.25 OR abs(lon + 79.9499) > 0.35) FROM fixes",
        [],
        |r| Ok((r.get(0)?, r.get::<_, Option<i64>>(1)?.unwrap_or(0))),
    )
    .unwrap()
}

#[test]
fn kbtp_beast_captures_every_frame_and_fixes_near_kbtp() {
    for name in ["7days1-test-40.beast", "7days1-test-139.beast", "7days1-test-147.beast"] {
        let db = record(name, &mut BeastFramer::new(), &[]);
        let (count, far) = fixes(&db);
        assert!(count > 100, "{name}: {count} fixes");
        assert_eq!(far, 0, "{name}: fixes far from KBTP");
    }
}

#[test]
fn kbtp_impaired_beast_capture_every_frame() {
    record("7days1-test-147-impaired.beast", &mut BeastFramer::new(), &["--format", "beast"]);
}

#[test]
fn kbtp_uat_capture_every_frame_and_fixes_near_kbtp() {
    let db = record("7days1-test-139.uat", &mut Dump978Framer::new(), &[]);
    let (count, far) = fixes(&db);
    assert!(count > 100, "UAT: {count} fixes");
    assert_eq!(far, 0, "UAT: fixes far from KBTP");
}

#[test]
fn kbtp_gdl90_container_every_frame_and_fixes_near_kbtp() {
    let db = record("7days1-test-147.gdl90", &mut Gdl90Framer::new(), &["--format", "gdl90"]);
    let (count, far) = fixes(&db);
    assert!(count > 100, "GDL 90: {count} fixes");
    assert_eq!(far, 0, "GDL 90: fixes far from KBTP");
}

/// `trajaird replay --pty LINK` (what `./demo` runs): the daemon reads the replay's own
/// pseudo-terminal through the link, as from a dongle, and stores every frame.
#[test]
fn replay_into_its_own_pty_reaches_the_daemon_whole() {
    let path = capture("7days1-test-40.beast");
    let expected = expected_frames(&line_bytes(&path), &mut BeastFramer::new());
    let dir = scratch("kbtp-own-pty");
    let link = dir.join("dongle");
    // The replay holds the capture until the daemon has opened the line.
    let mut replay = std::process::Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["replay", "--speed", "0", "--capture"])
        .arg(&path)
        .arg("--pty")
        .arg(&link)
        .spawn()
        .unwrap();
    for _ in 0..100 {
        if link.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(link.exists(), "replay made no pty link");
    let daemon = Daemon::start(&dir, &link, &[]);
    let want = expected.len() as u64;
    daemon.wait_for("every frame", Duration::from_secs(60), |s| n(s, "store.frames_committed") >= want);
    assert!(replay.wait().unwrap().success());
    assert!(daemon.stop().success());
    let stored = stored_frames(&dir.join("trajaird.sqlite"));
    assert!(stored == expected, "{} stored, {} expected", stored.len(), expected.len());
}
