//! Hardware-in-the-loop for issue 7: a KBTP capture synthesised from a TrajAir test scene
//! (`tests/captures/7days1-test-139.beast`, 3 aircraft) through `trajaird replay` -> pty ->
//! `trajaird run`, checked from outside through the daemon's HTTP server and Beast output:
//! predictions for every aircraft with 11 s of history, tracks that follow the scene,
//! tar1090's aircraft.json contract, /metrics, the Beast output re-decoding to the capture's
//! frames, prediction rows in SQLite, and (with chromium) a screenshot of the live page.
mod hil_support;

use std::io::Read;
use std::path::Path;
use std::time::{Duration, Instant};

use hil_support::*;
use trajair_core::framing::BeastFramer;

/// `promtool check metrics` on an exposition: clean (no error, no lint warning). Required in
/// CI (CI set); elsewhere a missing promtool is said, not passed over in silence.
fn promtool_check(text: &str) {
    use std::io::Write;
    let child = std::process::Command::new("promtool")
        .args(["check", "metrics"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(_) => {
            assert!(std::env::var_os("CI").is_none(), "promtool is required in CI (.ci/install.d/40-daemon.sh installs it)");
            eprintln!("promtool not installed: /metrics lint not run");
            return;
        }
    };
    child.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    let said = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && said.trim().is_empty(), "promtool check metrics:\n{said}");
    eprintln!("promtool check metrics: clean");
}

fn get_json_ok(port: u16, path: &str) -> serde_json::Value {
    get_json(port, path).unwrap_or_else(|| panic!("GET {path}"))
}

/// Scene rows per aircraft: (frame, x, y, z) km.
fn scene(path: &Path) -> std::collections::HashMap<String, Vec<(i64, [f64; 3])>> {
    let mut m: std::collections::HashMap<String, Vec<(i64, [f64; 3])>> = Default::default();
    for line in std::fs::read_to_string(path).unwrap().lines() {
        let f: Vec<f64> = line.split_whitespace().map(|v| v.parse().unwrap()).collect();
        m.entry(format!("{:06x}", f[1] as u32)).or_default().push((f[0] as i64, [f[2], f[3], f[4]]));
    }
    m
}

/// Distance (km) from p to the polyline of the scene track.
fn distance_to_track(p: [f64; 3], track: &[(i64, [f64; 3])]) -> f64 {
    track
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].1, w[1].1);
            let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
            let len2 = ab.iter().map(|v| v * v).sum::<f64>();
            let t = if len2 > 0.0 { (ab.iter().zip(&ap).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0) } else { 0.0 };
            (0..3).map(|i| (ap[i] - t * ab[i]).powi(2)).sum::<f64>().sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The real daemon's page in headless Chromium while aircraft are live: aircraft and
/// predicted tracks drawn (counts the page puts in the DOM), screenshot kept as a CI
/// artefact. Chromium is required in CI (CI=true), optional on a developer machine.
fn page_in_chromium(http: u16) {
    let profile = scratch("predict-hil-chromium");
    let png = screenshot_dir().join("page-hil-7days1-test-139.png");
    let Some(dom) = chromium_page(http, &profile, &["--dump-dom", &format!("--screenshot={}", png.display())]) else { return };
    assert!(dom_count(&dom, "data-aircraft-drawn") >= 2, "{dom}");
    assert!(dom_count(&dom, "data-predictions-drawn") >= 2);
    assert!(dom_count(&dom, "data-predicted-tracks-drawn") >= 10);
    assert!(std::fs::metadata(&png).unwrap().len() > 10_000);
}

#[test]
fn replayed_kbtp_capture_is_predicted_and_served() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let capture = root.join("tests/captures/7days1-test-139.beast");
    let scene = scene(&root.join("tests/captures/7days1-test-139.txt"));
    assert_eq!(scene.len(), 3);
    let dir = scratch("predict-hil");
    let load = Load::from_env(&dir);
    let cable = Cable::new(&dir);
    let speed = test_speed(5);
    let clock = format!("{}@{speed}", jiff::Timestamp::now());
    let daemon = Daemon::start(&dir, &cable.dongle, &["--no-window", "--debug-clock", &clock, "--http", ANY_PORT, "--beast-out", ANY_PORT, "--seed", "7"]);
    let (http, beast) = (daemon.port("http"), daemon.port("beast_out"));
    daemon.wait_for("the input to connect", Duration::from_secs(20), |s| s["input"]["connected"] == true);

    // A Beast client (a feeder, say) reads everything from the start.
    let mut client = std::net::TcpStream::connect(("127.0.0.1", beast)).unwrap();
    client.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    let started = Instant::now();
    let replay_thread = {
        let (capture, tty) = (capture.clone(), cable.replay_tty.clone());
        std::thread::spawn(move || replay(&capture, &tty, &["--speed", &speed.to_string()]))
    };
    let mut beast_bytes = Vec::new();
    let mut predicted = std::collections::BTreeSet::new();
    // hex -> second -> runway point, as served while the replay runs (at 20x a track scrolls
    // out of the page's 120 s within 6 s of real time, so it is read as it goes).
    let mut served: std::collections::HashMap<String, std::collections::BTreeMap<i64, [f64; 3]>> = Default::default();
    let mut buf = vec![0u8; 65536];
    let mut shot = false;
    while started.elapsed() < Duration::from_secs(150) {
        if let Ok(n) = client.read(&mut buf) {
            beast_bytes.extend_from_slice(&buf[..n]);
        }
        if let Some((200, body)) = http_get(http, "/api/predictions") {
            let v: serde_json::Value = serde_json::from_str(&body).unwrap();
            for p in v["predictions"].as_array().unwrap() {
                predicted.insert(p["hex"].as_str().unwrap().to_string());
                assert_eq!(p["samples"].as_array().unwrap().len(), 5);
                assert_eq!(p["wind"]["status"], "missing", "no METAR configured");
                assert_eq!(p["model_id"], trajaird::predict::model::DEFAULT_MODEL_ID);
            }
            if predicted.len() == 3 && replay_thread.is_finished() {
                break;
            }
        }
        if let Some(t) = get_json(http, "/api/aircraft") {
            for t in t["tracks"].as_array().unwrap() {
                let m = served.entry(t["hex"].as_str().unwrap().to_string()).or_default();
                for p in t["points"].as_array().unwrap() {
                    m.insert(p["t"].as_f64().unwrap() as i64, [p["x_km"].as_f64().unwrap(), p["y_km"].as_f64().unwrap(), p["z_km"].as_f64().unwrap()]);
                }
            }
        }
        if predicted.len() == 3 && !shot {
            shot = true;
            // The page while the aircraft are live: at 20x they leave within seconds of
            // real time, quicker than a loaded machine starts Chromium, so the page is
            // checked at the default speed (and by tests/ci.d/50-browser.sh).
            // Under the CI load a starved Chromium can render after the predictions have
            // expired: a timing race, not a page fault; the page is checked
            // deterministically by the browser tests (tests/ci.d/50-browser.sh).
            if speed <= 5 && load.is_none() {
                page_in_chromium(http);
            } else {
                eprintln!("page check not run at {speed}x{} (the aircraft can leave before Chromium renders)", if load.is_some() { " under load" } else { "" });
            }
        }
        // Mid-replay: the tar1090 contract and the tracks, while aircraft are live.
        if predicted.len() == 3 && started.elapsed().as_secs().is_multiple_of(10) {
            let a = get_json_ok(http, "/data/aircraft.json");
            for ac in a["aircraft"].as_array().unwrap() {
                for key in ["hex", "seen", "messages", "mlat", "tisb", "type"] {
                    assert!(ac.get(key).is_some(), "{key} missing in {ac}");
                }
            }
        }
    }
    let scene_hex: std::collections::BTreeSet<String> = scene.keys().cloned().collect();
    assert_eq!(predicted, scene_hex, "every aircraft with 11 s of history was predicted");
    replay_thread.join().unwrap();
    // Drain the Beast output.
    let drain = Instant::now();
    while drain.elapsed() < Duration::from_secs(3) {
        match client.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => beast_bytes.extend_from_slice(&buf[..n]),
            Err(_) => {}
        }
    }
    let data = std::fs::read(&capture).unwrap();
    let want = expected_frames(&data, &mut BeastFramer::new());
    let mut got = expected_frames(&beast_bytes, &mut BeastFramer::new());
    got.retain(|(kind, bytes)| !(*kind == 0 && bytes.iter().all(|b| *b == 0))); // heartbeats
    assert_eq!(got, want, "the Beast output re-decodes to the capture's frames");

    // Tracks in the runway frame follow the scene within CPR/altitude quanta plus 1 s of
    // motion (the daemon's 1 Hz bins are on its own clock, not the scene's).
    let mut checked = 0;
    for (hex, points) in &served {
        for pt in points.values().copied() {
            let d = distance_to_track(pt, &scene[hex]);
            assert!(d < 0.1, "{hex}: {pt:?} is {d} km from the scene track");
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked} points checked");
    let metrics = http_get(http, "/metrics").unwrap().1;
    let frames: f64 = metrics
        .lines()
        .filter(|l| l.starts_with("trajaird_frames_total{"))
        .map(|l| l.rsplit_once(' ').unwrap().1.parse::<f64>().unwrap())
        .sum();
    assert_eq!(frames as usize, want.len());
    assert!(metrics.contains("trajaird_inference_seconds_count"));
    let latency_count = metrics.lines().find(|l| l.starts_with("trajaird_frame_to_prediction_seconds_count")).unwrap();
    assert!(!latency_count.ends_with(" 0"), "{latency_count}");
    promtool_check(&metrics);
    // Counters only go up: messages (readsb's aircraft.json total) and the alerting signals.
    let a = get_json_ok(http, "/data/aircraft.json");
    assert!(a["messages"].as_u64().unwrap() >= 2882, "{}", a["messages"]);
    for name in ["trajaird_input_connected", "trajaird_recording", "trajaird_store_disk_full", "trajaird_rows_dropped_total", "trajaird_db_commit_errors_total", "trajaird_db_commit_seconds_count", "trajaird_metar_age_seconds", "trajaird_predictions_per_tick"] {
        assert!(metrics.lines().any(|l| l.starts_with(name)), "{name} missing from /metrics");
    }
    let status = daemon.stop();
    assert!(status.success(), "{status:?}");
    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    let (rows, aircraft): (i64, i64) = conn
        .query_row("SELECT count(*), count(DISTINCT address) FROM predictions WHERE model_id = ?1 AND wind_status = 'missing' AND samples = 5", [trajaird::predict::model::DEFAULT_MODEL_ID], |r| Ok((r.get(0)?, r.get(1)?)))
        .unwrap();
    assert_eq!(aircraft, 3);
    assert!(rows > 100, "{rows} prediction rows");
    drop(conn);
    // Every prediction the live loop stored is what `eval --db` recomputes from the stored
    // fixes, bit for bit, whatever the load and the speed.
    let report = eval_db(&dir.join("trajaird.sqlite"));
    assert_eq!(report["scenes_incomplete_offline"], 0, "{report}");
    assert_eq!(report["live"]["predictions_equal"], rows, "{report}");
    assert_eq!(report["live"]["scores_differ"], 0, "{report}");
    // The same over the compacted tier (issue 13): a copy with every fix and prediction
    // compacted, points kept every 10th second. The scenes are rebuilt from the compacted
    // fixes and score as before; the points kept equal the recomputed ones in metres.
    let copy = dir.join("compacted.sqlite");
    let _ = std::fs::remove_file(&copy);
    let conn = rusqlite::Connection::open(dir.join("trajaird.sqlite")).unwrap();
    conn.execute("VACUUM INTO ?1", [copy.to_str().unwrap()]).unwrap();
    drop(conn);
    let mut conn = trajaird::store::open(&trajaird::store::StoreSettings::plain(copy.clone())).unwrap();
    while trajaird::store::fix_chunks::compact_step(&mut conn, f64::INFINITY).unwrap().is_some() {}
    while trajaird::store::prediction_chunks::compact_step(&mut conn, f64::INFINITY, 10).unwrap().is_some() {}
    let left: i64 = conn.query_row("SELECT (SELECT count(*) FROM fixes) + (SELECT count(*) FROM predictions) + (SELECT count(*) FROM prediction_scores)", [], |r| r.get(0)).unwrap();
    assert_eq!(left, 0, "everything compacted");
    drop(conn);
    let compacted = eval_db(&copy);
    let live = &compacted["live"];
    assert_eq!(compacted["scenes_incomplete_offline"], 0, "{compacted}");
    assert_eq!(live["predictions_differ"], 0, "{compacted}");
    let (equal, without) = (live["predictions_equal"].as_i64().unwrap(), live["compacted_without_points"].as_i64().unwrap());
    assert_eq!(equal + without, rows, "{compacted}");
    assert_eq!(live["compacted_compared"].as_i64().unwrap(), equal, "all compared in metres");
    assert!(equal > 0 && without > equal, "about one in ten kept: {equal} kept, {without} without points");
    for key in ["scores_equal", "scores_differ", "scores_only_live", "scores_only_offline"] {
        assert_eq!(live[key], report["live"][key], "{key}: {compacted}");
    }
    for key in ["scored_windows", "ade_km", "fde_km", "hourly", "daily"] {
        assert_eq!(compacted[key], report[key], "{key}");
    }
    eprintln!("eval --db over the compacted copy: {equal} predictions kept and equal in metres, {without} without points, {} scores equal", live["scores_equal"]);
}
