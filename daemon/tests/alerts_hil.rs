//! Hardware-in-the-loop for issue 15's live half: two aircraft converging head-on into a
//! near miss, synthesised to Beast by `trajaird synth`, replayed through a pty into a real
//! `trajaird run` on a fast clock. Checked from outside: the alert opens before the real
//! loss of well-clear, is served on `/api/alerts` and as an SSE `alerts` event, is counted
//! in `/metrics`, is stored in the `alerts` table, and is scored (lost = 1, with the loss
//! second) once 120 s of event time have passed after its opening. Two more aircraft fly
//! 3 km to either side and never come close: any alert the model's futures raise for them
//! (one mode of five is an advisory) must be scored as not lost.
mod hil_support;

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hil_support::*;

/// Scene frames (1 Hz) of the constructed scene.
const FRAMES: i64 = 200;
/// A and B head-on along y = 0 / y = 0.05 km at 40 m/s each from x = -/+3.5 km, 0.6 km
/// up: well-clear (457.2 m) is lost when 7 km - 80 m/s t < 457 m, i.e. from frame 82, and
/// they pass 50 m apart at frame 87.5.
const LOSS_FRAME: i64 = 82;

/// The scene file: A (0xA00001) and B (0xA00002) converge; C (0xA00003) and D (0xA00004)
/// fly parallel 3 km apart, north of them, and never come close.
fn write_scene(path: &Path) {
    let mut text = String::new();
    for f in 0..FRAMES {
        let t = f as f64;
        for (id, x, y, z) in [
            (0xA00001, -3.5 + 0.04 * t, 0.0, 0.6),
            (0xA00002, 3.5 - 0.04 * t, 0.05, 0.6),
            (0xA00003, -3.0 + 0.03 * t, 3.0, 0.5),
            (0xA00004, -3.0 + 0.03 * t, -3.0, 0.5),
        ] {
            text.push_str(&format!("{f} {id} {x:.3} {y:.3} {z:.3} 0 0\n"));
        }
    }
    std::fs::write(path, text).unwrap();
}

/// Reads the SSE stream until an `alerts` event with at least one alert arrives.
fn sse_alerts_event(port: u16, timeout: Duration) -> Option<serde_json::Value> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_millis(500))).ok()?;
    s.write_all(b"GET /api/stream HTTP/1.1\r\nHost: localhost\r\n\r\n").ok()?;
    let started = Instant::now();
    let mut raw = Vec::new();
    let mut buf = [0u8; 65536];
    while started.elapsed() < timeout {
        if let Ok(n) = s.read(&mut buf) {
            raw.extend_from_slice(&buf[..n]);
        }
        let text = String::from_utf8_lossy(&raw);
        for event in text.split("\n\n") {
            if !event.contains("event: alerts") {
                continue;
            }
            let data: String = event.lines().filter_map(|l| l.strip_prefix("data: ")).collect();
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&data) {
                if v["alerts"].as_array().is_some_and(|a| !a.is_empty()) {
                    return Some(v);
                }
            }
        }
    }
    None
}

/// One row of the `alerts` table.
#[derive(Debug, Clone)]
struct StoredAlert {
    pair: (u32, u32),
    opened: f64,
    closed: Option<f64>,
    highest: String,
    max_probability: f64,
    scored: bool,
    lost: Option<bool>,
    loss_time: Option<f64>,
    seen_s: Option<u32>,
    model: String,
    /// The last level, its probability (share of futures) and the calibrated one.
    level: String,
    probability: f64,
    calibrated: Option<f64>,
}

/// The constructed near-miss scene written to `dir` and synthesised to the Beast capture
/// `name` there (`trajaird synth --seed 3` plus `extra`).
fn synth_near_miss(dir: &std::path::Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let scene = dir.join("near-miss.txt");
    write_scene(&scene);
    synth_scene(dir, &scene, name, extra)
}

/// A TrajAir scene file synthesised to the Beast capture `name` in `dir`.
fn synth_scene(dir: &Path, scene: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let capture = dir.join(name);
    let out = std::process::Command::new(BIN)
        .args(["synth", "--format", "beast", "--seed", "3"])
        .args(extra)
        .arg("--scene")
        .arg(scene)
        .arg("--out")
        .arg(&capture)
        .output()
        .unwrap();
    assert!(out.status.success(), "synth: {}", String::from_utf8_lossy(&out.stderr));
    capture
}

/// One near-miss HIL run: `scene` synthesised and replayed into `trajaird run` at `speed`;
/// the pair `pair` loses well-clear `loss_s` seconds after the scene's first fix.
struct NearMiss<'a> {
    tag: &'a str,
    scene: PathBuf,
    pair: (u32, u32),
    loss_s: f64,
    speed: u32,
    /// The page drawn while the alert is up: its DOM checked and this screenshot kept.
    page_png: Option<&'a str>,
}

/// The constructed head-on pass, with two pairs that never come close (their alerts, if
/// any, must be scored as not lost).
#[test]
fn a_replayed_near_miss_is_alerted_before_the_loss_served_stored_and_scored() {
    let dir = scratch("alerts-hil");
    let scene = dir.join("near-miss.txt");
    write_scene(&scene);
    near_miss_hil(&dir, &NearMiss { tag: "constructed", scene, pair: (0xA00001, 0xA00002), loss_s: LOSS_FRAME as f64, speed: test_speed(10), page_png: None });
}

/// Issue 15's HIL: two real TrajAir tracks (7days1 test, traffic the shipped model never
/// trained on) time-shifted into a near miss by `fixtures/trajair_near_miss.py`: 6130281
/// (7.txt) departs and turns crosswind; 10584392 (24.txt, 21,164 s later, renamed A0B0B0)
/// follows it into the turn, 135 m and 34 m apart at the closest. Well-clear is lost 101 s
/// after the first fix. The alert must reach the real page (Chromium: drawn, screenshot
/// kept), so the clock runs at 3x: the alert is up for tens of real seconds, longer than
/// a Chromium start on a loaded machine.
#[test]
fn two_trajair_tracks_time_shifted_into_a_near_miss_are_alerted_drawn_stored_and_scored() {
    let dir = scratch("alerts-hil-trajair");
    let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/near-miss/7days1-test-7-24.txt");
    near_miss_hil(&dir, &NearMiss { tag: "trajair", scene, pair: (0x5D8A69, 0xA0B0B0), loss_s: 101.0, speed: 3, page_png: Some("page-hil-near-miss-7days1-test-7-24.png") });
}

fn near_miss_hil(dir: &Path, nm: &NearMiss) {
    let capture = synth_scene(dir, &nm.scene, "near-miss.beast", &[]);
    let hex = |a: u32| format!("{a:06x}");
    let (hex_a, hex_b) = (hex(nm.pair.0), hex(nm.pair.1));
    let cable = Cable::new(dir);
    let speed = nm.speed;
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    let daemon = Daemon::start(dir, &cable.dongle, &["--no-window", "--debug-clock", &clock, "--http", ANY_PORT, "--seed", "7"]);
    let http = daemon.port("http");
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    let replay_thread = {
        let (capture, tty) = (capture.clone(), cable.replay_tty.clone());
        std::thread::spawn(move || replay(&capture, &tty, &["--speed", &speed.to_string()]))
    };

    // Poll /api/alerts while the replay runs: the first served alert of the pair.
    let started = Instant::now();
    let mut first_served: Option<serde_json::Value> = None;
    let mut sse = None;
    let mut pairs_seen = std::collections::BTreeSet::new();
    let mut first_fix_time: Option<f64> = None;
    let mut page_checked = false;
    while started.elapsed() < Duration::from_secs(400) && !replay_thread.is_finished() {
        if first_fix_time.is_none() {
            if let Some(a) = get_json(http, "/api/aircraft") {
                first_fix_time = a["tracks"].as_array().and_then(|t| t.iter().flat_map(|t| t["points"].as_array().into_iter().flatten()).filter_map(|p| p["t"].as_f64()).reduce(f64::min));
            }
        }
        if let Some(v) = get_json(http, "/api/alerts") {
            for a in v["alerts"].as_array().unwrap() {
                let pair = (a["hex_a"].as_str().unwrap().to_string(), a["hex_b"].as_str().unwrap().to_string());
                pairs_seen.insert(pair.clone());
                if pair == (hex_a.clone(), hex_b.clone()) {
                    if first_served.is_none() {
                        first_served = Some(a.clone());
                        sse = sse_alerts_event(http, Duration::from_secs(5));
                    }
                    if let (Some(png), false) = (nm.page_png, page_checked) {
                        page_checked = page_draws_the_alert(http, dir, png, (&hex_a, &hex_b), a["opened_time"].as_f64().unwrap());
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    replay_thread.join().unwrap();
    assert!(nm.page_png.is_none() || page_checked, "the alert never stayed up through a Chromium page load");
    let served = first_served.expect("an alert was served on /api/alerts during the replay");
    eprintln!("first served alert: {served}");
    eprintln!("pairs alerted: {pairs_seen:?}");
    assert_eq!(served["model_id"], trajaird::predict::model::DEFAULT_MODEL_ID);
    for key in ["level", "probability", "time_to_loss_s", "closest_horizontal_m", "opened_time", "highest_level"] {
        assert!(!served[key].is_null(), "{key} in {served}");
    }
    let sse = sse.expect("an SSE `alerts` event with the alert");
    assert!(sse["alerts"].as_array().unwrap().iter().any(|a| a["hex_a"] == hex_a.as_str() && a["hex_b"] == hex_b.as_str()), "{sse}");

    // Scoring needs 120 s of event time after the opening: the silent line's watermarks
    // keep the clock going after the replay.
    let t = Instant::now();
    while metric(http, "trajaird_alerts_hits_total") < 1.0 {
        assert!(t.elapsed() < Duration::from_secs(60), "not scored: {}", http_get(http, "/metrics").unwrap().1);
        std::thread::sleep(Duration::from_millis(200));
    }
    // Alerts the model raised for the other pairs are scored as false alerts in their turn.
    let others_alerted = pairs_seen.iter().filter(|p| p.0 != hex_a || p.1 != hex_b).count();
    while others_alerted > 0 && metric(http, "trajaird_alerts_false_total") < 1.0 {
        assert!(t.elapsed() < Duration::from_secs(90), "the other pairs' alerts not scored: {}", http_get(http, "/metrics").unwrap().1);
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(metric(http, "trajaird_alerts_opened_total") >= 1.0);
    // The scores per hour and day, as served (the snapshot after the scoring tick).
    let counted = || metric(http, "trajaird_alerts_hits_total") + metric(http, "trajaird_alerts_false_total");
    let before = counted();
    std::thread::sleep(Duration::from_millis(1500));
    let scores = get_json(http, "/api/alerts").expect("/api/alerts")["scores"].clone();
    let after = counted();
    let sum = |period: &str, key: &str| -> u64 { scores[period].as_array().unwrap().iter().map(|b| b[key].as_u64().unwrap()).sum() };
    assert!(sum("hourly", "lost") >= 1 && sum("daily", "lost") == sum("hourly", "lost"), "{scores}");
    let scored = sum("daily", "scored") as f64;
    assert!(before <= scored && scored <= after, "{before} <= {scored} <= {after}: {scores}");
    assert_eq!(metric(http, "trajaird_alerts_discarded_total"), 0.0);
    assert!(daemon.stop().success());

    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    let rows: Vec<StoredAlert> = conn
        .prepare("SELECT address_a, address_b, opened_time, closed_time, highest_level, max_probability, scored, lost, loss_time, seen_s, model_id, level, probability, calibrated_probability FROM alerts ORDER BY opened_time")
        .unwrap()
        .query_map([], |r| {
            Ok(StoredAlert {
                pair: (r.get(0)?, r.get(1)?),
                opened: r.get(2)?,
                closed: r.get(3)?,
                highest: r.get(4)?,
                max_probability: r.get(5)?,
                scored: r.get(6)?,
                lost: r.get(7)?,
                loss_time: r.get(8)?,
                seen_s: r.get(9)?,
                model: r.get(10)?,
                level: r.get(11)?,
                probability: r.get(12)?,
                calibrated: r.get(13)?,
            })
        })
        .unwrap()
        .map(Result::unwrap)
        .collect();
    eprintln!("alerts table: {rows:?}");
    // The default model's advisory and caution levels carry a calibration, the warning
    // level none (alerts::levels); the stored row has the last level's.
    for r in &rows {
        match (r.level.as_str(), r.calibrated) {
            ("advisory" | "caution", Some(c)) => assert!((0.0..=1.0).contains(&c) && c <= r.probability.max(0.1), "{r:?}"),
            ("warning", None) => {}
            _ => panic!("calibrated probability for the default model's level: {r:?}"),
        }
    }
    let (near, others): (Vec<_>, Vec<_>) = rows.into_iter().partition(|r| r.pair == nm.pair);
    for r in &others {
        assert!(r.lost != Some(true), "a pair 3 km apart scored as lost: {r:?}");
    }
    eprintln!("other pairs: {} alert(s), {} scored, all not lost", others.len(), others.iter().filter(|r| r.scored).count());
    let first = near.first().expect("the converging pair's alert is stored");
    let StoredAlert { opened, closed, ref highest, max_probability: max_p, scored, lost, loss_time, seen_s: seen, ref model, .. } = *first;
    assert_eq!(model.as_str(), trajaird::predict::model::DEFAULT_MODEL_ID);
    assert!(scored && lost == Some(true), "scored as lost: {first:?}");
    let loss_time = loss_time.unwrap();
    assert!(opened < loss_time, "opened at {opened}, loss at {loss_time}");
    assert!(closed.is_some_and(|c| c > opened), "closed after the pass");
    assert!(max_p > 0.0 && seen.is_some_and(|s| s > 60));
    assert!(["advisory", "caution", "warning"].contains(&highest.as_str()));
    assert_eq!(opened, served["opened_time"].as_f64().unwrap(), "the served alert is the stored one");
    // The scored loss second against the scene's loss frame, measured from the first fix.
    let first_fix = first_fix_time.unwrap_or_else(|| conn.query_row("SELECT min(time) FROM fixes", [], |r| r.get(0)).unwrap());
    // The alert that was up when the loss began (an earlier one may have gone down again).
    let at_loss = near.iter().find(|r| r.opened < loss_time && r.closed.is_none_or(|c| c >= loss_time)).expect("an alert was up when well-clear was lost");
    eprintln!(
        "HIL ({}): the alert up at the loss opened {:.0} s before it and rose to {} (max probability {:.2})",
        nm.tag,
        loss_time - at_loss.opened,
        at_loss.highest,
        at_loss.max_probability
    );
    eprintln!(
        "HIL ({}): alert opened {:.0} s before the loss of well-clear (opened at scene second {:.0}, loss at {:.0}, scene says {}); highest level {highest}, max probability {max_p:.2}; {} alert row(s)",
        nm.tag,
        loss_time - opened,
        opened - first_fix,
        loss_time - first_fix,
        nm.loss_s,
        near.len()
    );
    // Offline recomputation from the recorded fixes (`eval --db`): the same predictions,
    // so the same alerts, every stored row equal to the offline alert's state at a tick.
    let offline = eval_db(&dir.join("trajaird.sqlite"));
    eprintln!("eval --db: predictions {}, alerts {}", offline["live"], offline["alerts"]);
    assert_eq!(offline["live"]["predictions_differ"], 0);
    let a = &offline["alerts"];
    assert_eq!(a["stored"].as_u64(), Some(near.len() as u64 + others.len() as u64));
    assert_eq!((a["equal"].as_u64(), a["differ"].as_u64(), a["only_live"].as_u64(), a["only_offline"].as_u64()), (a["stored"].as_u64(), Some(0), Some(0), Some(0)), "{a}");
    assert!(a["offline_lost"].as_u64() >= Some(1));
    // The comparison can fail: a copy with one alert's opening probability changed.
    let tampered = dir.join("tampered.sqlite");
    std::fs::copy(dir.join("trajaird.sqlite"), &tampered).unwrap();
    // By pair and opening: another pair's alert can open in the same second.
    let changed = rusqlite::Connection::open(&tampered)
        .unwrap()
        .execute("UPDATE alerts SET max_probability = max_probability + 1e-9 WHERE opened_time = ?1 AND address_a = ?2 AND address_b = ?3", rusqlite::params![opened, nm.pair.0, nm.pair.1])
        .unwrap();
    assert_eq!(changed, 1);
    assert_eq!(eval_db(&tampered)["alerts"]["differ"], 1, "a tampered row is caught");
    // A sanity check against the scene (the exact check of the score is `eval --db` above,
    // from the stored fixes): within 5 s, as a replay stalled by load shifts the stamps.
    assert!(((loss_time - first_fix) - nm.loss_s).abs() <= 5.0, "loss second {} after the first fix, scene says {}", loss_time - first_fix, nm.loss_s);
}

/// The real page while the pair's alert is up: one Chromium load gives the screenshot (kept
/// as a CI artefact) and the DOM, which must count the alert as drawn. The check holds only
/// if the same alert (`opened`) was up before the load and is still up after it: then the
/// page had it to draw all along. Returns whether the check was made (false: the alert went down
/// meanwhile, try at its next tick; true also when Chromium is missing outside CI).
fn page_draws_the_alert(http: u16, dir: &Path, png: &str, pair: (&str, &str), opened: f64) -> bool {
    let up = || {
        get_json(http, "/api/alerts").is_some_and(|v| {
            v["alerts"].as_array().unwrap().iter().any(|a| a["hex_a"] == pair.0 && a["hex_b"] == pair.1 && a["opened_time"].as_f64() == Some(opened))
        })
    };
    let profile = dir.join("chromium");
    let png = screenshot_dir().join(png);
    let Some(dom) = chromium_page(http, &profile, &["--dump-dom", &format!("--screenshot={}", png.display())]) else { return true };
    if !up() {
        eprintln!("page: the alert went down during the page load; trying again");
        return false;
    }
    assert!(dom_count(&dom, "data-alerts-drawn") >= 1, "the page draws the alert: {dom}");
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
    eprintln!("page: alert drawn (levels {:?}), screenshot {}", dom_attr(&dom, "data-alert-levels"), png.display());
    true
}

/// ACAS RAs seen live: the same scene synthesised with an RA for A at scene second 30
/// (`synth --acas-ra`: 5 s active, then 18 s terminated, each second as an ES 28/2
/// broadcast, a DF16 coordination reply and a DF20 Comm-B BDS 3,0 reply) is replayed into
/// the daemon: every report is counted, stored in `acas_ra` field by field, and served on
/// `/api/acas`.
#[test]
fn acas_ras_are_decoded_live_stored_counted_and_served() {
    let dir = scratch("acas-hil");
    let capture = synth_near_miss(&dir, "acas.beast", &["--acas-ra", "10485761@30"]);
    let cable = Cable::new(&dir);
    let speed = test_speed(10);
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    let daemon = Daemon::start(&dir, &cable.dongle, &["--no-window", "--debug-clock", &clock, "--http", ANY_PORT]);
    let http = daemon.port("http");
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    replay(&capture, &cable.replay_tty, &["--speed", &speed.to_string()]);
    // 23 s of reports, three a second
    let expected = 3 * (5 + 18);
    let t = Instant::now();
    while metric(http, "trajaird_acas_ra_total") < expected as f64 {
        assert!(t.elapsed() < Duration::from_secs(30), "RAs counted: {}", metric(http, "trajaird_acas_ra_total"));
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_millis(1500));
    assert_eq!(metric(http, "trajaird_acas_ra_total"), expected as f64);
    assert_eq!(metric(http, "trajaird_acas_ra_invalid_total"), 0.0);
    let served = get_json(http, "/api/acas").expect("/api/acas");
    let served = served["acas_ra"].as_array().unwrap().clone();
    assert_eq!(served.len(), expected, "every report of the last 10 minutes served");
    assert!(served.iter().all(|r| r["address"] == 0xA00001));
    assert!(daemon.stop().success());

    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    let count = |sql: &str| -> i64 { conn.query_row(sql, [], |r| r.get(0)).unwrap() };
    assert_eq!(count("SELECT count(*) FROM acas_ra"), expected as i64);
    assert_eq!(count("SELECT count(*) FROM acas_ra WHERE address != 10485761"), 0);
    for df in [16, 17, 20] {
        assert_eq!(count(&format!("SELECT count(*) FROM acas_ra WHERE df = {df}")), 23, "DF{df}");
        assert_eq!(count(&format!("SELECT count(*) FROM acas_ra WHERE df = {df} AND rat = 1")), 18, "DF{df} terminated");
    }
    // Active: a corrective, positive RA against one threat (ARA bit 9), no RACs, no MTE.
    assert_eq!(count("SELECT count(*) FROM acas_ra WHERE rat = 0 AND advisory = 'single' AND mte = 0 AND active LIKE 'corrective%positive'"), 15);
    // The threat: by address in the ES broadcast and the Comm-B reply (TTI 1), none in DF16.
    assert_eq!(count("SELECT count(*) FROM acas_ra WHERE df IN (17, 20) AND tti = 1 AND threat_address IN (10485762, 10485763, 10485764)"), 46);
    assert_eq!(count("SELECT count(*) FROM acas_ra WHERE df = 16 AND tti = 0 AND threat_address IS NULL"), 23);
    let (first, last): (f64, f64) = conn.query_row("SELECT min(time), max(time) FROM acas_ra", [], |r| Ok((r.get(0)?, r.get(1)?))).unwrap();
    eprintln!("ACAS HIL: {expected} RA reports over {:.1} s stored, counted and served", last - first);
    // The event's 23 seconds, as stamped: a replay stalled by a loaded machine stretches or
    // squeezes the stamps (at 10x, 0.1 s of stall is 1 s), so only roughly.
    assert!((15.0..60.0).contains(&(last - first)), "the reports span the event's 23 seconds: {}", last - first);
}
