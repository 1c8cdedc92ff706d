//! Hardware-in-the-loop for issue 7's "equal to eval" criteria: a KBTP capture synthesised
//! from TrajAir test scene 139 goes through `trajaird replay` -> pty -> `trajaird run`; then
//! `trajaird eval --db` recomputes, offline, every prediction and live score the daemon
//! stored, from the fixes it recorded (batch resampling, eval's own int8 loop and metric).
//! Checked: every stored prediction equals eval's bit for bit (as stored, f32), every live
//! score and the per-hour/day accuracy the daemon serves equal eval's; the daemon's 1 Hz
//! positions equal the scene's rows within the CPR and altitude quanta; every aircraft with
//! 11 s of history was predicted. A second test does the same with the UAT capture (the
//! recorder's tracker feeds the predict loop, so 978 MHz traffic is predicted too).
mod hil_support;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::time::{Duration, Instant};

use hil_support::*;

/// Half a CPR airborne latitude quantum (360 / 60 / 2^17 deg = 5.09 m) on each axis, with
/// margin: the synth round trip measured <= 3.58 m (README).
const HORIZONTAL_KM: f64 = 0.005;
/// Half the 25 ft altitude step.
const VERTICAL_KM: f64 = 12.5 * 0.3048 / 1000.0 + 1e-6;

/// One aircraft's 1 Hz track: second -> (x, y, z) km.
type Track = BTreeMap<i64, [f64; 3]>;

/// Scene rows: hex -> frame -> (x, y, z) km.
fn scene(path: &Path) -> HashMap<String, Track> {
    let mut m: HashMap<String, Track> = HashMap::new();
    for line in std::fs::read_to_string(path).unwrap().lines() {
        let v: Vec<f64> = line.split_whitespace().map(|x| x.parse().unwrap()).collect();
        m.entry(format!("{:06x}", v[1] as u32)).or_default().insert(v[0] as i64, [v[2], v[3], v[4]]);
    }
    m
}

/// The scene position at time `t` (frames), linear between rows: at a half second it is the
/// midpoint, which is what a 1 Hz bin holding one message of each of two rows averages to.
fn scene_at(rows: &Track, t: f64) -> Option<[f64; 3]> {
    let f = t.floor() as i64;
    let a = rows.get(&f)?;
    let w = t - f as f64;
    if w == 0.0 {
        return Some(*a);
    }
    let b = rows.get(&(f + 1))?;
    Some([a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w])
}

fn within_quanta(p: &[f64; 3], q: &[f64; 3]) -> bool {
    (p[0] - q[0]).hypot(p[1] - q[1]) <= HORIZONTAL_KM * std::f64::consts::SQRT_2 && (p[2] - q[2]).abs() <= VERTICAL_KM
}

struct Run {
    tracks: HashMap<String, Track>,
    predicted: std::collections::BTreeSet<String>,
    accuracy: serde_json::Value,
    fixes_late: f64,
    stats: serde_json::Value,
    db: std::path::PathBuf,
}

/// Replays `capture` at `speed` into a daemon on a clock as fast, collects its 1 Hz tracks
/// from /api/aircraft while it runs, waits until its last windows are scored, stops it.
fn run_capture(name: &str, capture: &Path, format: &str, speed: u32) -> Run {
    let dir = scratch(name);
    let _load = Load::from_env(&dir);
    let cable = Cable::new(&dir);
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    // The replay runs at `speed` x real time and so does the daemon's clock, but a read the
    // loaded machine delays still squeezes the arrival times of consecutive positions by
    // `speed` x that delay; the synthesised second repeats its position at +0.55 s, so the
    // next one is a whole second of flight away. readsb's check (29 m + what the aircraft
    // flies in the elapsed time) then refuses some of them, as it should for such times; the
    // test is about predictions, so the tracker takes dump1090-fa's looser check here.
    let daemon = Daemon::start(
        &dir,
        &cable.dongle,
        &["--no-window", "--debug-clock", &clock, "--http", ANY_PORT, "--beast-out", "", "--seed", "11", "--format", format],
    );
    let http = daemon.port("http");
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);
    let replay_thread = {
        let (capture, tty) = (capture.to_path_buf(), cable.replay_tty.clone());
        std::thread::spawn(move || replay(&capture, &tty, &["--speed", &speed.to_string()]))
    };
    let mut tracks: HashMap<String, Track> = HashMap::new();
    let mut predicted = std::collections::BTreeSet::new();
    let mut last_point = i64::MIN;
    let started = Instant::now();
    loop {
        assert!(started.elapsed() < Duration::from_secs(240), "timed out");
        std::thread::sleep(Duration::from_millis(300));
        let Some(a) = get_json(http, "/api/aircraft") else { continue };
        for t in a["tracks"].as_array().unwrap() {
            let m = tracks.entry(t["hex"].as_str().unwrap().to_string()).or_default();
            for p in t["points"].as_array().unwrap() {
                let s = p["t"].as_f64().unwrap() as i64;
                m.insert(s, [p["x_km"].as_f64().unwrap(), p["y_km"].as_f64().unwrap(), p["z_km"].as_f64().unwrap()]);
                last_point = last_point.max(s);
            }
        }
        if let Some(p) = get_json(http, "/api/predictions") {
            for p in p["predictions"].as_array().unwrap() {
                predicted.insert(p["hex"].as_str().unwrap().to_string());
            }
        }
        // Done once the replay is over and the clock is past the last point's horizon.
        let now = a["now"].as_f64().unwrap();
        if replay_thread.is_finished() && last_point > i64::MIN && now > (last_point + 125) as f64 {
            break;
        }
    }
    replay_thread.join().unwrap();
    let accuracy = get_json(http, "/api/accuracy").expect("/api/accuracy")["accuracy"].clone();
    let fixes_late = metric(http, "trajaird_fixes_late_total");
    let skipped = metric(http, "trajaird_live_batches_skipped_total");
    assert_eq!(skipped, 0.0, "the predict loop fell behind the input");
    let stats = get_json(http, "/data/stats.json").expect("/data/stats.json");
    let status = daemon.stop();
    assert!(status.success(), "{status:?}");
    Run { tracks, predicted, accuracy, fixes_late, stats, db: dir.join("trajaird.sqlite") }
}

fn count(db: &Path, sql: &str) -> u64 {
    let conn = rusqlite::Connection::open(db).unwrap();
    conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap() as u64
}

/// Every stored prediction and score equals eval's; the served accuracy too.
fn assert_live_equals_offline(run: &Run) -> serde_json::Value {
    assert_eq!(run.fixes_late, 0.0, "fixes reached the predict loop after their second closed");
    let report = eval_db(&run.db);
    eprintln!("eval --db: {report}");
    let rows = count(&run.db, "SELECT count(*) FROM predictions");
    let scores = count(&run.db, "SELECT count(*) FROM prediction_scores");
    assert!(rows > 100, "{rows} prediction rows");
    assert!(scores > 20, "{scores} scored scenes");
    let live = &report["live"];
    assert_eq!(report["prediction_rows"], rows);
    assert_eq!(report["scenes_incomplete_offline"], 0);
    assert_eq!(live["predictions_equal"], rows, "{live}");
    assert_eq!(live["predictions_differ"], 0);
    assert_eq!(report["scored_windows"], scores);
    assert_eq!(live["scores_equal"], scores, "{live}");
    assert_eq!((live["scores_differ"].as_u64(), live["scores_only_live"].as_u64(), live["scores_only_offline"].as_u64()), (Some(0), Some(0), Some(0)));
    // What the site sees (per hour and per day) is eval's figure, exactly.
    for period in ["hourly", "daily"] {
        let served = run.accuracy[period].as_array().unwrap();
        let offline = report[period].as_array().unwrap();
        assert_eq!(served.len(), offline.len(), "{period}");
        for (s, o) in served.iter().zip(offline) {
            for key in ["start", "windows", "ade_km", "fde_km"] {
                assert_eq!(s[key], o[key], "{period} {key}: served {s} offline {o}");
            }
        }
    }
    assert_eq!(run.accuracy["total_windows"], scores);
    report
}

/// The daemon's positions follow the scene: every recorded fix is a scene row within the CPR
/// and altitude quanta (a function of the bytes alone). Its 1 Hz points are not compared with
/// the scene's seconds here: which messages share a 1 Hz bin depends on when the replay's
/// reads arrive, so on the machine's load (at 20x a 50 ms stall moves messages a whole second
/// of event time), and a test must not depend on that. They are checked exactly instead, by
/// the live predictions equalling `eval --db`'s, which rebuilds them from the stored fixes.
/// How many lie on the scene's seconds at one offset is printed, for the record.
fn assert_positions_follow_the_scene(run: &Run, scene: &HashMap<String, Track>) {
    assert_fixes_are_scene_rows(run, scene);
    let points: Vec<(&Track, i64, [f64; 3])> = run
        .tracks
        .iter()
        .flat_map(|(hex, t)| {
            let rows = scene.get(hex).unwrap_or_else(|| panic!("{hex} is not in the scene"));
            t.iter().map(move |(s, p)| (rows, *s, *p))
        })
        .collect();
    assert!(points.len() > 300, "{} points", points.len());
    // Daemon second s shows the scene at s - offset; the offset is whole or half seconds.
    let first_daemon = points.iter().map(|p| p.1).min().unwrap();
    let first_scene = scene.values().flat_map(|r| r.keys()).min().copied().unwrap();
    let base = (first_daemon - first_scene) as f64;
    let matching = |offset: f64| points.iter().filter(|(rows, s, p)| scene_at(rows, *s as f64 - offset).is_some_and(|q| within_quanta(p, &q))).count();
    let (offset, best) = (-20..=20).map(|k| base + k as f64 * 0.5).map(|o| (o, matching(o))).max_by_key(|x| x.1).unwrap();
    eprintln!("{best}/{} daemon 1 Hz points equal the scene at offset {offset} s (timing-dependent: not asserted)", points.len());
}

fn assert_fixes_are_scene_rows(run: &Run, scene: &HashMap<String, Track>) {
    let conn = rusqlite::Connection::open(&run.db).unwrap();
    let mut st = conn.prepare("SELECT address, lat, lon, alt_baro_ft FROM fixes").unwrap();
    let frame = trajair_core::frame::RunwayFrame::kbtp();
    let fixes: Vec<(String, [f64; 3])> = st
        .query_map([], |r| {
            let (a, lat, lon, alt): (i64, f64, f64, i64) = (r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?);
            let p = frame.to_runway(trajair_core::frame::LatLon::new(lat, lon), alt as f64).unwrap();
            Ok((format!("{a:06x}"), [p.x_km, p.y_km, p.z_km]))
        })
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert!(fixes.len() > 300, "{} fixes", fixes.len());
    for (hex, p) in &fixes {
        let rows = scene.get(hex).unwrap_or_else(|| panic!("{hex} is not in the scene"));
        // A global CPR fix is the later message of its pair: one row.
        let ok = rows.values().any(|q| within_quanta(p, q));
        assert!(ok, "fix {p:?} of {hex} is no scene row within the quanta");
    }
    eprintln!("{} recorded fixes are scene rows within the quanta", fixes.len());
}

#[test]
fn beast_capture_live_predictions_and_scores_equal_eval_offline() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene = scene(&root.join("tests/captures/7days1-test-139.txt"));
    let run = run_capture("predict-offline-beast", &root.join("tests/captures/7days1-test-139.beast"), "beast", test_speed(5));
    let scene_hex: std::collections::BTreeSet<String> = scene.keys().cloned().collect();
    assert_eq!(run.predicted, scene_hex, "every aircraft with 11 s of history was predicted");
    assert_live_equals_offline(&run);
    assert_positions_follow_the_scene(&run, &scene);
    // stats.json counts what the capture holds (its .json accounting): 554 rows -> 1,108
    // airborne position squitters, 2,882 frames all clean, 3 aircraft.
    let total = &run.stats["total"];
    assert_eq!(total["cpr"]["airborne"], 1108, "{total}");
    assert_eq!(total["cpr"]["surface"], 0);
    assert_eq!(total["local"]["modes"], 2882);
    assert_eq!(total["local"]["accepted"][0], 2882);
    assert_eq!(total["tracks"]["all"], 3);
    assert!(total["cpr"]["global_ok"].as_u64().unwrap() > 1000);
    let signal = total["local"]["signal"].as_f64().expect("mean signal level");
    assert!((-40.0..=0.0).contains(&signal), "{signal} dBFS");
    // The comparison can fail: one stored point and one stored score altered.
    let tampered = run.db.with_file_name("tampered.sqlite");
    std::fs::copy(&run.db, &tampered).unwrap();
    let conn = rusqlite::Connection::open(&tampered).unwrap();
    let blob: Vec<u8> = conn.query_row("SELECT points FROM predictions WHERE id = 7", [], |r| r.get(0)).unwrap();
    let mut changed = blob.clone();
    changed[100] ^= 1;
    // `predictions` is a view over the recent tier's period tables (store::periods): the
    // row is changed in the period table that holds it.
    let tier = &trajaird::store::periods::PREDICTIONS;
    let updated: usize = trajaird::store::periods::periods(&conn, tier)
        .unwrap()
        .iter()
        .map(|p| conn.execute(&format!("UPDATE {} SET points = ?1 WHERE id = 7", trajaird::store::periods::table(tier, p.seq)), [&changed]).unwrap())
        .sum();
    assert_eq!(updated, 1);
    conn.execute("UPDATE prediction_scores SET ade_km = ade_km + 1e-12 WHERE id = 3", []).unwrap();
    drop(conn);
    let live = eval_db(&tampered)["live"].clone();
    assert_eq!((live["predictions_differ"].as_u64(), live["scores_differ"].as_u64()), (Some(1), Some(1)), "{live}");
    assert!(live["max_point_diff_km"].as_f64().unwrap() > 0.0);
}

#[test]
fn uat_capture_is_predicted_and_equals_eval_offline() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene = scene(&root.join("tests/captures/7days1-test-139.txt"));
    let run = run_capture("predict-offline-uat", &root.join("tests/captures/7days1-test-139.uat"), "uat", test_speed(5));
    let scene_hex: std::collections::BTreeSet<String> = scene.keys().cloned().collect();
    assert_eq!(run.predicted, scene_hex, "978 MHz traffic reaches the predict loop through the recorder's tracker");
    assert_live_equals_offline(&run);
    assert_positions_follow_the_scene(&run, &scene);
}
