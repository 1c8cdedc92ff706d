//! Issue 13's two tiers of raw frames, fixes and predictions, end to end over the store writer:
//! - crash safety: a child process (this test binary, re-run with `STORE_TIERS_CHILD` set)
//!   records frames through the writer with compaction on; it is killed with SIGKILL at 20
//!   random points; after each kill the database must pass `PRAGMA integrity_check` and hold
//!   every frame exactly once: the old ones all, the child's as a gap-free prefix of what it
//!   sent (a batch can be lost whole at the kill, before its commit, never one in the middle);
//! - an accelerated soak: 30 simulated days of 300 frames/s bursts through the store API,
//!   with a budget: the size stays within it, frames read + evicted = frames stored, the
//!   query and `trajaird export` give the same output before and after compaction; bytes a
//!   day by table and the latency of a one-hour query are printed, and the bytes this
//!   process wrote (`/proc/self/io`) against what is stored, and the WAL's largest size;
//! - fixes and predictions compacted at the design load (60 fixes/s, 5 aircraft
//!   predicted) and the ulss7 load: exact fixes, every 10th second's samples, the bytes
//!   each takes and the days that fit in 64 GB.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

mod test_frames;

use rusqlite::Connection;
use trajaird::input_format::InputFormat;
use trajaird::records::{FixRow, PredictionRow, RawFrameRow, ScoreRow, WindStatus};
use trajaird::store::query::{Query, QueryTable};
use trajaird::store::read::Reader;
use trajaird::store::{self, chunks, prediction_chunks, StoreCounters, StoreSettings};
use trajaird::stream::StoreCommand;
use trajaird::telemetry::Registry;
use trajair_core::framing::FrameKind;

const CHILD_ENV: &str = "STORE_TIERS_CHILD";
const T0: f64 = 1_797_000_000.0;

fn scratch(tag: &str) -> PathBuf {
    scratch_in(Path::new(env!("CARGO_TARGET_TMPDIR")), tag)
}

/// [`scratch`] under `base`.
fn scratch_in(base: &Path, tag: &str) -> PathBuf {
    let d = base.join(format!("store-tiers-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Frame number `i` of the deterministic traffic: unique by its device ticks (= i), kinds
/// in the proportions of a busy Beast feed, Mode S with a valid CRC, `per_second` a second.
fn frame(i: u64, per_second: u64) -> RawFrameRow {
    let t = T0 + i as f64 / per_second as f64;
    let address = 0xa00000 + (i % 37) as u32;
    let mode_s = |long: bool| test_frames::mode_s(long, address, i);
    let (format, kind, bytes) = match i % 10 {
        0..=5 => (InputFormat::Beast, FrameKind::ModeSLong, mode_s(true)),
        6..=8 => (InputFormat::Beast, FrameKind::ModeSShort, mode_s(false)),
        _ => (InputFormat::Beast, FrameKind::ModeAc, vec![0x20 | (i % 8) as u8, (i % 256) as u8]),
    };
    RawFrameRow { rx_time: t, format, kind, device_ticks: Some(i), signal: Some((i * 7 % 256) as u8), rssi: None, rs_errors: None, bytes }
}

fn counters() -> StoreCounters {
    StoreCounters::register(&Registry::new())
}

/// Fix `k` of aircraft `a` at `t` as the tracker makes it: the position on a circle of
/// 2-6 km around KBTP, CPR-encoded and decoded globally (even and odd in turn), so its
/// latitude and longitude are the f64 values the decoder gives; speed and track are f32
/// widened, altitude in 25 ft steps, vertical rate in 64 fpm steps.
fn tracker_fix(t: f64, a: u32, k: u64) -> FixRow {
    use trajair_core::cpr::{self, LatLon};
    let r_km = 2.0 + f64::from(a % 5);
    let angle = t * (0.002 + f64::from(a % 7) * 1e-4) + f64::from(a);
    let lat = 40.7776 + r_km / 111.2 * angle.cos();
    let lon = -79.9496 + r_km / (111.2 * 40.7776f64.to_radians().cos()) * angle.sin();
    let p = LatLon { lat, lon };
    let odd = k % 2 == 1;
    let (latest, other) = (cpr::encode(&p, odd, false).unwrap(), cpr::encode(&p, !odd, false).unwrap());
    let decoded = cpr::global_airborne(&latest, &other).or_else(|_| cpr::local(&latest, false, &LatLon { lat: 40.7776, lon: -79.9496 })).unwrap();
    // Speed and track as the decoder makes them from the velocity message's integer knots
    // east and north (f32), which jitter by a knot from message to message.
    let jitter = |salt: u64| ((k.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ salt).wrapping_mul(0xbf58_476d_1ce4_e5b9) >> 61) as f32 - 3.0;
    let speed = 90.0 + f64::from(a) * 3.0;
    let (ve, vn) = ((speed * angle.cos()).round() as f32 + jitter(1), (-speed * angle.sin()).round() as f32 + jitter(2));
    let gs = (ve * ve + vn * vn).sqrt();
    let track = ve.atan2(vn).to_degrees().rem_euclid(360.0);
    FixRow {
        time: t,
        address: 0xa00000 + a,
        non_icao: a % 11 == 10,
        lat: decoded.lat,
        lon: decoded.lon,
        alt_baro_ft: Some(2000 + ((k / 4) % 40) as i32 * 25),
        alt_geom_ft: a.is_multiple_of(3).then_some(2100 + ((k / 4) % 40) as i32 * 25),
        gs_kt: Some(f64::from(gs)),
        track_deg: Some(f64::from(track)),
        vert_rate_fpm: Some(64 * ((k % 5) as i32 - 2)),
        on_ground: false,
        source_kind: Some(FrameKind::ModeSLong),
    }
}

/// The predictions of second `t0` (integer seconds) for `aircraft` aircraft in one scene,
/// points like the model's (f32 km along 12 steps of 10 s, 5 samples fanning out), and the
/// scene's score row. `seed` identifies the scene.
fn predictions_at(t0: f64, aircraft: u32, seed: u64) -> (Vec<PredictionRow>, ScoreRow) {
    let rows = (0..aircraft)
        .map(|a| {
            let heading = t0 * 0.002 + f64::from(a);
            let points = (0..5)
                .map(|s| {
                    let mut track = [[0.0; 3]; 12];
                    for (k, p) in track.iter_mut().enumerate() {
                        let d = 0.5 * (k + 1) as f64;
                        let turn = heading + f64::from(s) * 0.05 * (k + 1) as f64;
                        *p = [f64::from((d * turn.cos() + f64::from(a)) as f32), f64::from((d * turn.sin() - 1.0) as f32), f64::from((0.6 + 0.01 * (k as f64) * f64::from(s)) as f32)];
                    }
                    track
                })
                .collect();
            PredictionRow {
                t0,
                address: 0xa00000 + a,
                scene_agents: aircraft as usize,
                model_id: "m4-all".into(),
                seed,
                samples: 5,
                wind: [-3.25, 1.5],
                wind_status: WindStatus::Fresh,
                wind_age_s: Some(t0 - 1_796_999_000.0),
                points,
            }
        })
        .collect();
    let score = ScoreRow { t0, model_id: "m4-all".into(), seed, agents: aircraft as usize, agents_scored: aircraft as usize, ade_km: 0.1 + (t0 % 97.0) * 1e-3, fde_km: 0.3 + (t0 % 89.0) * 1e-3 };
    (rows, score)
}

/// The threads of this process named `db-writer` (the store's writer threads).
fn writer_threads() -> std::collections::HashSet<String> {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return Default::default() };
    dir.filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|tid| std::fs::read_to_string(format!("/proc/self/task/{tid}/comm")).is_ok_and(|c| c.trim() == "db-writer"))
        .collect()
}

/// Spawns a writer and finds its thread (the `db-writer` thread that was not there before),
/// so its own I/O can be read while other tests of this binary write too.
fn spawn_watched(settings: StoreSettings) -> (store::StoreHandle, String) {
    let before = writer_threads();
    let handle = store::spawn_writer(settings, 64, counters()).unwrap();
    let started = Instant::now();
    loop {
        if let Some(tid) = writer_threads().difference(&before).next() {
            return (handle, tid.clone());
        }
        assert!(started.elapsed() < Duration::from_secs(5), "the writer thread did not appear");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// (write_bytes - cancelled_write_bytes, wchar) of thread `tid` of this process ("self":
/// the calling thread)
/// (/proc/self/task/TID/io): what it made the kernel write to the device, and what it
/// passed to write calls.
fn io_written(tid: &str) -> (u64, u64) {
    let path = if tid == "self" { "/proc/thread-self/io".to_string() } else { format!("/proc/self/task/{tid}/io") };
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let field = |name: &str| text.lines().find_map(|l| l.strip_prefix(name)).and_then(|v| v.trim().parse::<u64>().ok()).unwrap_or(0);
    (field("write_bytes:").saturating_sub(field("cancelled_write_bytes:")), field("wchar:"))
}

/// Bytes written to the block device that holds `path` (`/sys/dev/block/MAJ:MIN/stat`, its
/// seventh field: sectors of 512 B written, whatever the device's sector size), after
/// `syncfs` has sent that filesystem's dirty pages to it. What the card receives, unlike a
/// thread's `write_bytes`: this machine's kernel (6.18) keeps ext4 file data in large page
/// folios (up to 128 KiB from readahead), and dirtying one counts the whole folio in
/// `write_bytes` while writeback sends only its dirty 4 KiB blocks (`bench/write_bytes_vs_device.py`
/// measures both). The count is the whole device's, so it is the database's alone only on
/// a filesystem of its own (a loop-mounted image: README, "Card wear"). `None` where
/// `/sys` does not say.
fn device_written(path: &Path) -> Option<u64> {
    use std::os::unix::io::AsRawFd;
    let dir = if path.is_dir() { path } else { path.parent()? };
    let handle = std::fs::File::open(dir).ok()?;
    // SAFETY: syncfs on a descriptor this function owns for the call.
    unsafe { libc::syncfs(handle.as_raw_fd()) };
    let text = std::fs::read_to_string(format!("{}/stat", block_device(dir)?)).ok()?;
    text.split_whitespace().nth(6)?.parse::<u64>().ok().map(|sectors| sectors * 512)
}

/// `/sys/dev/block/MAJ:MIN` of the filesystem holding `path` (which need not exist in
/// `/sys`: an overlay or tmpfs has an anonymous device, major 0).
fn block_device(path: &Path) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let dev = std::fs::metadata(path).ok()?.dev();
    Some(format!("/sys/dev/block/{}:{}", libc::major(dev), libc::minor(dev)))
}

/// The seeds of every prediction and of every score stored, rows and chunks (the chunks
/// decoded with the store's own decoder; the query over both tiers is checked elsewhere).
fn stored_prediction_and_score_seeds(db: &Path) -> (Vec<u64>, Vec<u64>) {
    let conn = Connection::open(db).unwrap();
    let seeds = |sql: &str| -> Vec<u64> { conn.prepare(sql).unwrap().query_map([], |r| r.get::<_, i64>(0)).unwrap().map(|s| s.unwrap() as u64).collect() };
    let mut predictions = seeds("SELECT seed FROM predictions");
    let mut scores = seeds("SELECT seed FROM prediction_scores");
    let mut st = conn.prepare("SELECT id, encoding, raw_bytes, data FROM prediction_chunks").unwrap();
    let chunks = st.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, i64>(2)?, r.get::<_, Vec<u8>>(3)?))).unwrap();
    for c in chunks {
        let (id, encoding, raw, data) = c.unwrap();
        let (p, s) = prediction_chunks::decode(id, encoding, raw, &data).unwrap();
        predictions.extend(p.iter().map(|p| p.seed as u64));
        scores.extend(s.iter().map(|s| s.seed as u64));
    }
    (predictions, scores)
}

/// Checks `values` (sorted in place) are 0..n without a repeat; returns n.
fn exactly_once_prefix(what: &str, kill: usize, values: &mut [u64]) -> u64 {
    values.sort_unstable();
    for w in values.windows(2) {
        assert!(w[0] != w[1], "kill {kill}: {what} {} stored twice", w[0]);
    }
    assert!(values.iter().enumerate().all(|(k, &v)| v == k as u64), "kill {kill}: a hole in the {what}");
    values.len() as u64
}

/// The device ticks of every frame in the database, through the query over both tiers.
fn stored_ticks(db: &Path) -> Vec<u64> {
    let reader = Reader::open(db, 1, "frames").unwrap();
    let q = Query { table: QueryTable::Frames, from: 0.0, to: 1e12, address: None };
    let mut out = Vec::new();
    reader
        .query(&q, |r| {
            out.push(r[3].as_u64().expect("device ticks"));
            Ok(())
        })
        .unwrap();
    out
}

/// The child: records frames from `STORE_TIERS_START` on, 300 a second of data time at
/// 20x, with compaction of everything older than 10 minutes, until killed.
fn child(db: &Path) -> ! {
    let start: u64 = std::env::var("STORE_TIERS_START").unwrap().parse().unwrap();
    let settings = StoreSettings { recent_s: 600.0, ..StoreSettings::plain(db.to_path_buf()) };
    let handle = store::spawn_writer(settings, 64, counters()).unwrap();
    let mut i = start;
    loop {
        let batch: Vec<RawFrameRow> = (i..i + 6000).map(|k| frame(k, 300)).collect();
        // The same 20 s of data time: 60 fixes/s and 5 predictions (one scene) a second.
        for f in kill_fixes(i / 5, i / 5 + 1200) {
            handle.sender.blocking_send(StoreCommand::Fix(f)).unwrap();
        }
        let (p, s) = kill_predictions(i / 300, i / 300 + 20);
        handle.sender.blocking_send(StoreCommand::Predictions(p, s)).unwrap();
        i += 6000;
        handle.sender.blocking_send(StoreCommand::Frames(batch)).unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Fixes `from..to` of the kill test (60 a second of frame time), each named by its
/// altitude (= its number).
fn kill_fixes(from: u64, to: u64) -> Vec<FixRow> {
    (from..to).map(|k| FixRow { alt_baro_ft: Some(k as i32), ..tracker_fix(T0 + k as f64 / 60.0, (k % 30) as u32, k / 30) }).collect()
}

/// The predictions and scores of seconds `from..to` of the kill test: 5 aircraft, one scene
/// a second; prediction `5 s + a` has seed `5 s + a`, the score of second s seed `s`.
fn kill_predictions(from: u64, to: u64) -> (Vec<PredictionRow>, Vec<ScoreRow>) {
    let mut p = Vec::new();
    let mut scores = Vec::new();
    for s in from..to {
        let (rows, mut score) = predictions_at(T0 + s as f64, 5, s);
        p.extend(rows.into_iter().enumerate().map(|(a, r)| PredictionRow { seed: 5 * s + a as u64, ..r }));
        score.seed = s;
        scores.push(score);
    }
    (p, scores)
}

#[test]
fn kill_9_during_compaction_leaves_every_frame_exactly_once() {
    if let Ok(db) = std::env::var(CHILD_ENV) {
        child(Path::new(&db));
    }
    let dir = scratch("kill9");
    let db = dir.join("t.sqlite");
    // An hour of old frames as rows, so the first children have plenty to compact.
    let old: u64 = 300 * 3600;
    let handle = store::spawn_writer(StoreSettings::plain(db.clone()), 64, counters()).unwrap();
    for start in (0..old).step_by(6_000) {
        handle.sender.blocking_send(StoreCommand::Frames((start..start + 6_000).map(|k| frame(k, 300)).collect())).unwrap();
        for f in kill_fixes(start / 5, start / 5 + 1200) {
            handle.sender.blocking_send(StoreCommand::Fix(f)).unwrap();
        }
        let (p, s) = kill_predictions(start / 300, start / 300 + 20);
        handle.sender.blocking_send(StoreCommand::Predictions(p, s)).unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
    }
    handle.shutdown();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut random = |below: u64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed % below
    };
    let mut next = old;
    let mut kills_with_chunks_growing = 0;
    let mut chunks_before = 0i64;
    // The same for the fix and prediction chunks: kills that landed while those compacted.
    let (mut fix_growing, mut prediction_growing) = (0, 0);
    let (mut fix_chunks_before, mut prediction_chunks_before) = (0i64, 0i64);
    for kill in 0..20 {
        let mut c = Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "kill_9_during_compaction_leaves_every_frame_exactly_once", "--nocapture", "--test-threads", "1"])
            .env(CHILD_ENV, &db)
            .env("STORE_TIERS_START", next.to_string())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(150 + random(900)));
        // SIGKILL: no destructor, no commit, no checkpoint.
        c.kill().unwrap();
        c.wait().unwrap();

        let conn = Connection::open(&db).unwrap();
        let ok: String = conn.query_row("PRAGMA integrity_check", [], |r| r.get(0)).unwrap();
        assert_eq!(ok, "ok", "kill {kill}");
        let chunk_count: i64 = conn.query_row("SELECT count(*) FROM frame_chunks", [], |r| r.get(0)).unwrap();
        if chunk_count > chunks_before {
            kills_with_chunks_growing += 1;
        }
        chunks_before = chunk_count;
        let fix_chunks: i64 = conn.query_row("SELECT count(*) FROM fix_chunks", [], |r| r.get(0)).unwrap();
        let prediction_chunks: i64 = conn.query_row("SELECT count(*) FROM prediction_chunks", [], |r| r.get(0)).unwrap();
        fix_growing += usize::from(fix_chunks > fix_chunks_before);
        prediction_growing += usize::from(prediction_chunks > prediction_chunks_before);
        (fix_chunks_before, prediction_chunks_before) = (fix_chunks, prediction_chunks);
        drop(conn);
        // Fixes, predictions and scores: each exactly once, the old ones all and the child's
        // as whole batches (a batch holds 1,200 fixes, 100 predictions and 20 scores).
        let reader = Reader::open(&db, 1, "fixes").unwrap();
        let mut fixes: Vec<u64> = reader.fixes().unwrap().iter().map(|f| f.alt_baro_ft.unwrap() as u64).collect();
        let n_fixes = exactly_once_prefix("fixes", kill, &mut fixes);
        let (mut predictions, mut scores) = stored_prediction_and_score_seeds(&db);
        let n_predictions = exactly_once_prefix("predictions", kill, &mut predictions);
        let n_scores = exactly_once_prefix("scores", kill, &mut scores);
        assert!(n_fixes >= next / 5 && n_predictions >= next / 60 && n_scores >= next / 300, "kill {kill}: fixes or predictions lost");
        eprintln!("kill {kill}: {n_fixes} fixes in {fix_chunks} chunks and rows, {n_predictions} predictions ({prediction_chunks} chunks), {n_scores} scores");
        let mut ticks = stored_ticks(&db);
        let n = ticks.len();
        ticks.sort_unstable();
        ticks.dedup();
        assert_eq!(ticks.len(), n, "kill {kill}: a frame is stored twice");
        // 0..old all there, then the children's frames as one run without holes.
        let expected_len = ticks.len() as u64;
        assert!(expected_len >= next, "kill {kill}: frames lost ({expected_len} < {next})");
        assert!(ticks.iter().enumerate().all(|(k, &t)| t == k as u64), "kill {kill}: a hole in the frames");
        next = expected_len;
        eprintln!("kill {kill}: {n} frames, {chunk_count} chunks");
    }
    assert!(kills_with_chunks_growing >= 10, "compaction ran between most kills ({kills_with_chunks_growing} of 20)");
    assert!(fix_growing >= 5 && prediction_growing >= 5, "fix and prediction compaction ran between kills ({fix_growing} and {prediction_growing} of 20)");
    // Every frame's content is exactly as sent (the ticks say which frame it is).
    let reader = Reader::open(&db, 1, "frames").unwrap();
    let q = Query { table: QueryTable::Frames, from: 0.0, to: 1e12, address: None };
    let mut checked = 0u64;
    reader
        .query(&q, |r| {
            let f = frame(r[3].as_u64().unwrap(), 300);
            assert_eq!(r[0].as_f64().unwrap().to_bits(), f.rx_time.to_bits());
            assert_eq!(r[7].as_str().unwrap(), f.bytes.iter().map(|b| format!("{b:02x}")).collect::<String>());
            assert_eq!(r[4].as_u64().unwrap(), u64::from(f.signal.unwrap()));
            checked += 1;
            Ok(())
        })
        .unwrap();
    assert_eq!(checked, next);
}

/// `trajaird query --what WHAT --format jsonl` of `[from, to)` into a pipe that counts the
/// lines: (lines, wall seconds).
fn cli_query_lines(db: &Path, from: f64, to: f64, what: &str) -> (u64, f64) {
    use std::io::Read;
    let t = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["query", "--db"])
        .arg(db)
        .args(["--from", &format!("{from}"), "--to", &format!("{to}"), "--what", what, "--format", "jsonl"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = child.stdout.take().unwrap();
    let (mut lines, mut buf) = (0u64, vec![0u8; 1 << 16]);
    loop {
        let n = out.read(&mut buf).unwrap();
        if n == 0 {
            break;
        }
        lines += buf[..n].iter().filter(|&&b| b == b'\n').count() as u64;
    }
    assert!(child.wait().unwrap().success());
    (lines, t.elapsed().as_secs_f64())
}

/// Soak parameters: CI default, or the full rate with `TRAJAIRD_SOAK_FULL=1` (continuous
/// 300 frames/s for the whole window: hours of run time).
struct Soak {
    days: u32,
    /// Seconds of 300 frames/s traffic in each simulated hour.
    burst_s: u32,
}

fn query_text(db: &Path, from: f64, to: f64) -> (String, u64, Duration) {
    query_table(db, QueryTable::Frames, from, to)
}

/// A table's query output over `[from, to)`: one JSON array a record.
fn query_table(db: &Path, table: QueryTable, from: f64, to: f64) -> (String, u64, Duration) {
    let started = Instant::now();
    let reader = Reader::open(db, 1, "frames").unwrap();
    let mut text = String::new();
    let n = reader
        .query(&Query { table, from, to, address: None }, |r| {
            text.push_str(&serde_json::Value::Array(r.to_vec()).to_string());
            text.push('\n');
            Ok(())
        })
        .unwrap();
    (text, n, started.elapsed())
}

fn export(db: &Path, out: &Path, from: f64, to: f64) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["export", "--db"])
        .arg(db)
        .args(["--from", &format!("{from}"), "--to", &format!("{to}"), "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut files = String::new();
    let mut paths: Vec<PathBuf> = Vec::new();
    let mut stack = vec![out.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() { stack.push(p) } else { paths.push(p) }
        }
    }
    paths.sort();
    for p in paths {
        files.push_str(&format!("== {}\n{}", p.strip_prefix(out).unwrap().display(), std::fs::read_to_string(&p).unwrap()));
    }
    files
}

/// The compacted tables the budget never evicts, with their indexes.
const OTHER_COMPACTED: [&str; 5] = ["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first", "prediction_chunks", "prediction_chunks_t_first"];

/// Bytes of the pages of these tables and indexes (SQLite's dbstat). A tier in period
/// tables (`store::periods`: `raw_frames` is a view) counts its tables: `raw_frames` stands
/// for `raw_frames_p<seq>` (an index name for its copies `<name>_p<seq>`, in databases
/// before schema 9), each table's pages times the share of its rows the view still shows (those compacted
/// wait for their table to be dropped; they are not "the rows as first stored").
fn pages(conn: &Connection, names: &[&str]) -> u64 {
    let mut total = 0.0;
    for n in names {
        let mut st = conn.prepare("SELECT d.name, m.tbl_name, sum(d.pgsize) FROM dbstat d JOIN sqlite_master m ON m.name = d.name WHERE d.name = ?1 OR d.name GLOB ?1 || '_p[0-9]*' GROUP BY d.name").unwrap();
        let parts: Vec<(String, String, i64)> = st.query_map([n], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).unwrap().map(|r| r.unwrap()).collect();
        for (_, table, bytes) in parts {
            let share = match store::periods::TIERS.iter().find(|t| table.strip_prefix(t.name).is_some_and(|rest| rest.starts_with("_p"))) {
                Some(tier) => {
                    let (live, all): (i64, i64) = conn
                        .query_row(&format!("SELECT count(*) FILTER (WHERE id > (SELECT compacted_up_to FROM tier_marks WHERE tier = '{}')), count(*) FROM {table}", tier.name), [], |r| Ok((r.get(0)?, r.get(1)?)))
                        .unwrap();
                    if all == 0 { 1.0 } else { live as f64 / all as f64 }
                }
                None => 1.0,
            };
            total += bytes as f64 * share;
        }
    }
    total as u64
}

/// What a soak has counted, saved beside a copy of its database at each snapshot so that a
/// run of hours (the full rate over 30 days: 2.5 h of a core) resumes in a later session
/// from its last snapshot (`TRAJAIRD_SOAK_RESUME=1`), as a training run resumes from its
/// checkpoint. Totals over the writers before the current one (each restart starts a
/// writer whose counters are 0).
#[derive(serde::Serialize, serde::Deserialize, Default, Debug, PartialEq)]
struct SoakState {
    /// The first day still to run.
    next_day: u32,
    sent: u64,
    fixes_sent: u64,
    predictions_sent: u64,
    compacted: u64,
    evicted: u64,
    chunks_evicted: u64,
    /// Fixes, predictions and predictions with samples compacted.
    earlier_compacted: [u64; 3],
    /// The writer threads' (write_bytes, wchar), and write_bytes by activity.
    io_earlier: (u64, u64),
    by_activity_earlier: [u64; 5],
    budget: u64,
    max_size: u64,
    max_step: f64,
    max_wal: u64,
    /// Seconds spent writing, over every process that ran this soak.
    write_s: f64,
    /// Bytes the block device under the database received while writers ran
    /// ([`device_written`], synced at each writer's start and stop: the snapshots' copies
    /// are outside), and the simulated days those writers wrote. (Older snapshots lack
    /// them: their days were measured by `write_bytes` only.)
    #[serde(default)]
    device_earlier: u64,
    #[serde(default)]
    device_days: f64,
}

/// The block device's count when a writer started, and the day it started at.
struct DeviceMark {
    bytes: Option<u64>,
    day: u32,
}

impl DeviceMark {
    fn now(db: &Path, day: u32) -> DeviceMark {
        DeviceMark { bytes: device_written(db), day }
    }

    /// Bytes the device received since the mark, and the days written since (`end_day`
    /// the first not written); `None` where the device is not counted.
    fn since(&self, db: &Path, end_day: u32) -> Option<(u64, f64)> {
        Some((device_written(db)?.saturating_sub(self.bytes?), f64::from(end_day - self.day)))
    }
}

impl SoakState {
    /// Adds the current writer's counters to the totals and stops it (read before the stop:
    /// the thread's /proc entry goes with it).
    /// `mark`: the device's count at the writer's start; `end_day`: the first day it did
    /// not write.
    fn retire(&mut self, handle: store::StoreHandle, writer_tid: &str, db: &Path, mark: &DeviceMark, end_day: u32) {
        let stats = handle.stats.clone();
        // The WAL checkpointed by the writer first, so that the close writes nothing its
        // counters miss: the tick after it says it is done (the writer takes them in order).
        let ticks = stats.ticks.load(Ordering::Relaxed);
        handle.sender.blocking_send(StoreCommand::Checkpoint).unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        let wait = Instant::now();
        while stats.ticks.load(Ordering::Relaxed) <= ticks {
            assert!(wait.elapsed() < Duration::from_secs(120), "the writer did not take the checkpoint");
            std::thread::sleep(Duration::from_millis(1));
        }
        let io = io_written(writer_tid);
        // Joined: the counters below are final. (Read before the join, a compaction or
        // eviction step the writer took after the tick went uncounted: the 30-day soak of
        // sessions 12-13 then found 99,534 fewer frames read + evicted than sent.)
        handle.shutdown();
        self.compacted += stats.frames_compacted.load(Ordering::Relaxed);
        self.evicted += stats.frames_evicted.load(Ordering::Relaxed);
        self.chunks_evicted += stats.chunks_evicted.load(Ordering::Relaxed);
        for (k, n) in [&stats.fixes_compacted, &stats.predictions_compacted, &stats.predictions_with_samples].iter().enumerate() {
            self.earlier_compacted[k] += n.load(Ordering::Relaxed);
        }
        self.io_earlier = (self.io_earlier.0 + io.0, self.io_earlier.1 + io.1);
        for (k, a) in store::wear::Activity::ALL.iter().enumerate() {
            self.by_activity_earlier[k] += stats.device_writes.get(*a);
        }
        self.max_size = self.max_size.max(stats.db_bytes.get() as u64);
        self.max_step = self.max_step.max(stats.max_step_s.get());
        if let Some((bytes, days)) = mark.since(db, end_day) {
            self.device_earlier += bytes;
            self.device_days += days;
        }
    }

    /// The database (stopped) and this state into `snapshot`: written whole into
    /// `<snapshot>.new` first, then renamed into place (the one before kept as
    /// `<snapshot>.old` until then), so a kill at any point leaves a whole snapshot.
    fn save(&self, db: &Path, snapshot: &Path) {
        let (new, old) = (snapshot.with_extension("new"), snapshot.with_extension("old"));
        let _ = std::fs::remove_dir_all(&new);
        std::fs::create_dir_all(&new).unwrap();
        for ext in ["sqlite", "sqlite-wal"] {
            let from = db.with_extension(ext);
            if from.exists() {
                std::fs::copy(&from, new.join("t").with_extension(ext)).unwrap();
            }
        }
        std::fs::write(new.join("state.json"), serde_json::to_string_pretty(self).unwrap()).unwrap();
        let _ = std::fs::remove_dir_all(&old);
        if snapshot.exists() {
            std::fs::rename(snapshot, &old).unwrap();
        }
        std::fs::rename(&new, snapshot).unwrap();
        let _ = std::fs::remove_dir_all(&old);
    }

    /// The whole snapshot: `snapshot`, else the one before (a kill between the renames).
    fn whole(snapshot: &Path) -> Option<PathBuf> {
        [snapshot.to_path_buf(), snapshot.with_extension("old")].into_iter().find(|d| d.join("state.json").exists())
    }

    /// The state of the last whole snapshot.
    fn load(snapshot: &Path) -> Option<SoakState> {
        Some(SoakState::read(&SoakState::whole(snapshot)?))
    }

    /// The state saved in the snapshot directory `dir`.
    fn read(dir: &Path) -> SoakState {
        serde_json::from_str(&std::fs::read_to_string(dir.join("state.json")).unwrap()).unwrap()
    }

    /// The state of the last whole snapshot, its database copied to `db` (the snapshot
    /// stays, for the next resume). A resumed run's wear over the days after is read with
    /// care: on the CI soak, a writer working on a file a copy made wrote 0.45x a day's
    /// rows more than on its own file, by write_bytes, so the running soak does not restore
    /// the snapshots it takes.
    fn restore(db: &Path, snapshot: &Path) -> Option<SoakState> {
        let dir = SoakState::whole(snapshot)?;
        let state = SoakState::read(&dir);
        for ext in ["sqlite", "sqlite-wal", "sqlite-shm"] {
            let _ = std::fs::remove_file(db.with_extension(ext));
        }
        for ext in ["sqlite", "sqlite-wal"] {
            let from = dir.join("t").with_extension(ext);
            if from.exists() {
                std::fs::copy(&from, db.with_extension(ext)).unwrap();
            }
        }
        Some(state)
    }
}

#[test]
fn soak_snapshot_restores_the_database_and_the_counts() {
    let dir = scratch("snapshot-unit");
    let (db, snapshot) = (dir.join("t.sqlite"), dir.join("snapshot"));
    let rows = |db: &Path| -> i64 { Connection::open(db).unwrap().query_row("SELECT count(*) FROM t", [], |r| r.get(0)).unwrap() };
    let conn = Connection::open(&db).unwrap();
    conn.execute_batch("PRAGMA journal_mode = WAL; CREATE TABLE t (x); INSERT INTO t VALUES (1), (2);").unwrap();
    drop(conn);
    let st = SoakState { next_day: 5, sent: 1_234_567, io_earlier: (10, 20), by_activity_earlier: [1, 2, 3, 4, 5], max_step: 0.125, write_s: 99.5, device_earlier: 4096, device_days: 2.0, ..SoakState::default() };
    assert!(SoakState::load(&snapshot).is_none() && SoakState::restore(&db, &snapshot).is_none(), "no snapshot yet");
    st.save(&db, &snapshot);
    // the run goes on past the snapshot, then dies
    Connection::open(&db).unwrap().execute("INSERT INTO t VALUES (3)", []).unwrap();
    assert_eq!(rows(&db), 3);
    // a resume: the snapshot's database and counts, and twice (the snapshot stays)
    for _ in 0..2 {
        let back = SoakState::restore(&db, &snapshot).unwrap();
        assert_eq!(back, st);
        assert_eq!(rows(&db), 2);
        Connection::open(&db).unwrap().execute("INSERT INTO t VALUES (4)", []).unwrap();
    }
    // a kill between the renames of the next save: the one before is still whole
    let later = SoakState { next_day: 7, ..SoakState::default() };
    later.save(&db, &snapshot);
    assert_eq!(SoakState::load(&snapshot).unwrap(), later);
    std::fs::rename(&snapshot, snapshot.with_extension("old")).unwrap();
    assert_eq!(SoakState::restore(&db, &snapshot).unwrap(), later);
    // a kill while writing `<snapshot>.new`: that is no snapshot
    std::fs::create_dir_all(snapshot.with_extension("new")).unwrap();
    std::fs::remove_dir_all(snapshot.with_extension("old")).unwrap();
    assert!(SoakState::restore(&db, &snapshot).is_none());
    // a snapshot from before the device's count (session 12) still loads, with none
    let mut old_json: serde_json::Value = serde_json::to_value(&st).unwrap();
    old_json.as_object_mut().unwrap().retain(|k, _| !k.starts_with("device_"));
    let old: SoakState = serde_json::from_value(old_json).unwrap();
    assert_eq!((old.device_earlier, old.device_days, old.sent), (0, 0.0, st.sent));
}

#[test]
fn device_written_counts_what_reaches_the_block_device() {
    // 4 MiB written and synced: the device under the file received at least that. (Other
    // writers only add; /sys must say, as it does on Linux.)
    let dir = scratch("device-count");
    let Some(before) = device_written(&dir) else {
        // Only where /sys has no block device for the filesystem (an overlay or tmpfs in a
        // container: an anonymous device, major 0).
        let sys = block_device(&dir).unwrap();
        assert!(!Path::new(&sys).exists(), "{sys} exists but was not read");
        eprintln!("no block device under {} ({sys}): nothing to count", dir.display());
        return;
    };
    std::fs::write(dir.join("f"), vec![7u8; 4 << 20]).unwrap();
    let after = device_written(&dir).unwrap();
    assert!(after >= before + (4 << 20), "{before} -> {after}");
}

#[test]
fn accelerated_soak_30_days_within_the_budget() {
    // TRAJAIRD_SOAK_DAYS (at least 4) shortens a full-rate run, to measure its wear in less
    // than the 30 days' hours.
    let days = std::env::var("TRAJAIRD_SOAK_DAYS").ok().and_then(|d| d.parse::<u32>().ok()).filter(|&d| d >= 4).unwrap_or(30);
    let full = std::env::var("TRAJAIRD_SOAK_FULL").is_ok();
    let soak = if full { Soak { days, burst_s: 3600 } } else { Soak { days, burst_s: 8 } };
    // A snapshot after every this many days (TRAJAIRD_SOAK_SNAPSHOT_DAYS), none after the
    // last: the writer stopped (as at a resume), the database copied, the counters written
    // and read back; `soak_snapshot_restores_the_database_and_the_counts` tests the restore.
    let snapshot_days = std::env::var("TRAJAIRD_SOAK_SNAPSHOT_DAYS").ok().and_then(|d| d.parse::<u32>().ok()).filter(|&d| d >= 1).unwrap_or(if full { 2 } else { 14 });
    let rate = 300u64;
    let tag = format!("soak{}", std::env::var("TRAJAIRD_SOAK_TAG").unwrap_or_default());
    // TRAJAIRD_SOAK_DIR puts the database on another filesystem (the snapshots stay in
    // the target directory): on one of its own, the device's count is the database's.
    let dir = match std::env::var_os("TRAJAIRD_SOAK_DIR") {
        Some(d) => scratch_in(Path::new(&d), &tag),
        None => scratch(&tag),
    };
    let snapshot = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("store-tiers-{tag}-snapshot"));
    let db = dir.join("t.sqlite");
    let per_hour = rate * u64::from(soak.burst_s);
    // Recent: 6 simulated hours as rows; the budget is set after day 3 to about 12 days.
    let recent_s = 6.0 * 3600.0;
    let spawn = |budget: u64| {
        let s = StoreSettings { recent_s, budget_bytes: budget, max_batch_rows: 50_000, ..StoreSettings::plain(db.clone()) };
        spawn_watched(s)
    };
    let resumed = if std::env::var("TRAJAIRD_SOAK_RESUME").is_ok() { SoakState::restore(&db, &snapshot) } else { None };
    if resumed.is_none() {
        let _ = std::fs::remove_dir_all(&snapshot);
        // TRAJAIRD_SOAK_PAGE_SIZE: an experiment's page size instead of the store's (a new
        // database keeps the page size it already has, store::open).
        if let Some(size) = std::env::var("TRAJAIRD_SOAK_PAGE_SIZE").ok().and_then(|v| v.parse::<u32>().ok()) {
            let conn = Connection::open(&db).unwrap();
            conn.execute_batch(&format!("PRAGMA page_size = {size}; CREATE TABLE soak_page_size (x); DROP TABLE soak_page_size;")).unwrap();
            let got: u32 = conn.query_row("PRAGMA page_size", [], |r| r.get(0)).unwrap();
            assert_eq!(got, size, "TRAJAIRD_SOAK_PAGE_SIZE");
        }
    }
    let mut st = resumed.unwrap_or_default();
    if st.next_day > 0 {
        eprintln!("soak: resumed from the snapshot after day {} ({} frames sent)", st.next_day - 1, st.sent);
    }
    let (mut handle, mut writer_tid) = spawn(st.budget);
    let mut mark = DeviceMark::now(&db, st.next_day);
    // Frames sent to the writers before the current one (its counters start at 0).
    let mut sent_to_earlier = st.sent;
    // The last day's noon: compacted by the end (the recent tier is 6 h), and the newest
    // chunks, so the last the budget would evict (an older day can go in a short run, whose
    // budget is tight).
    let (check_day, check_hour) = (soak.days - 1, 12u32);
    let mut before: Option<(String, String)> = None;
    let mut fixes_before = String::new();
    let mut predictions_before = String::new();
    let wal = db.with_extension("sqlite-wal");
    let mut started = Instant::now();
    for day in st.next_day..soak.days {
        for hour in 0..24u32 {
            let hour_start = T0 + f64::from(day) * 86_400.0 + f64::from(hour) * 3600.0;
            // The burst: frames at 300/s, fixes of 5 aircraft at 1 Hz each, a batch a second.
            for s in 0..soak.burst_s {
                let t = hour_start + f64::from(s);
                let frames: Vec<RawFrameRow> = (0..rate)
                    .map(|k| RawFrameRow { rx_time: t + k as f64 / rate as f64, ..frame(st.sent + k, rate) })
                    .collect();
                st.sent += rate;
                handle.sender.blocking_send(StoreCommand::Frames(frames)).unwrap();
                // 60 fixes a second (30 aircraft at 2 Hz), 5 aircraft predicted in one scene.
                for j in 0..60u32 {
                    let f = tracker_fix(t + 0.5 * f64::from(j / 30) + 0.01 * f64::from(j % 30), j % 30, st.fixes_sent);
                    st.fixes_sent += 1;
                    handle.sender.blocking_send(StoreCommand::Fix(f)).unwrap();
                }
                let (p, score) = predictions_at(t, 5, st.predictions_sent);
                st.predictions_sent += 5;
                handle.sender.blocking_send(StoreCommand::Predictions(p, vec![score])).unwrap();
                handle.sender.blocking_send(StoreCommand::Tick).unwrap();
            }
            let stats = handle.stats.clone();
            let want = st.sent - sent_to_earlier;
            let wait = Instant::now();
            while stats.frames_committed.load(Ordering::Relaxed) < want {
                assert!(wait.elapsed() < Duration::from_secs(60));
                std::thread::sleep(Duration::from_millis(1));
            }
            // Idle time between bursts, as the live writer has between its batches.
            std::thread::sleep(Duration::from_millis(3));
            if day == check_day && hour == check_hour {
                // This hour is still rows: its query and the day's export, before compaction.
                let (text, n, _) = query_text(&db, hour_start, hour_start + 3600.0);
                assert_eq!(n, per_hour);
                let day_start = T0 + f64::from(day) * 86_400.0;
                // The export of the day up to the end of this hour (all written so far).
                before = Some((text, export(&db, &dir.join("export-before"), day_start, hour_start + 3600.0)));
                fixes_before = query_table(&db, QueryTable::Fixes, hour_start, hour_start + 3600.0).0;
                predictions_before = query_table(&db, QueryTable::Predictions, hour_start, hour_start + 3600.0).0;
            }
            st.max_wal = st.max_wal.max(std::fs::metadata(&wal).map_or(0, |m| m.len()));
        }
        if day == 2 {
            // Measured bytes a day so far -> a budget of about 12 days; the writer restarts
            // with it (as a reconfigured daemon would).
            st.retire(handle, &writer_tid, &db, &mark, day + 1);
            // The budget: today's size, plus 27 more days of compacted fixes and predictions
            // (never evicted), plus 8 more days of frame chunks: so the last ~11 days of
            // frames fit and the rest must go.
            let conn = Connection::open(&db).unwrap();
            let used = chunks::used_bytes(&conn).unwrap();
            // (The compacted fixes and predictions of the 2.75 days past the recent tier; the
            // recent tier's rows are in `used` already and stay about that size.)
            let fix_day = pages(&conn, &OTHER_COMPACTED) * 4 / 11;
            let chunk_day = pages(&conn, &["frame_chunks", "frame_chunks_t_start"]) * 4 / 11;
            // (30 days: 27 and 8; a shorter run keeps the same share of its days.)
            let more_days = u64::from(soak.days - 3);
            st.budget = used + more_days * fix_day + more_days * 8 / 27 * chunk_day;
            eprintln!("after 3 days: {used} bytes, fixes {fix_day} a day, chunks {chunk_day} a day; budget {}", st.budget);
            (handle, writer_tid) = spawn(st.budget);
            mark = DeviceMark::now(&db, day + 1);
            sent_to_earlier = st.sent;
        }
        let stats = handle.stats.clone();
        st.max_size = st.max_size.max(stats.db_bytes.get() as u64);
        st.max_step = st.max_step.max(stats.max_step_s.get());
        if (day + 1) % snapshot_days == 0 && day + 1 < soak.days {
            st.retire(handle, &writer_tid, &db, &mark, day + 1);
            st.next_day = day + 1;
            st.write_s += started.elapsed().as_secs_f64();
            st.save(&db, &snapshot);
            let back = SoakState::load(&snapshot).expect("the snapshot just saved");
            assert_eq!(back, st, "the snapshot's state reads back as saved");
            st = back;
            eprintln!("soak: snapshot after day {day} ({:.0} s of writing so far)", st.write_s);
            started = Instant::now();
            (handle, writer_tid) = spawn(st.budget);
            mark = DeviceMark::now(&db, day + 1);
            sent_to_earlier = st.sent;
        }
    }
    // Let the writer finish the compaction it can do, then stop it.
    let stats = handle.stats.clone();
    let mut last = u64::MAX;
    loop {
        std::thread::sleep(Duration::from_millis(300));
        let now = stats.frames_compacted.load(Ordering::Relaxed) + stats.chunks_evicted.load(Ordering::Relaxed);
        if now == last {
            break;
        }
        last = now;
    }
    let (sent, fixes_sent, predictions_sent, budget) = (st.sent, st.fixes_sent, st.predictions_sent, st.budget);
    // The thread's I/O before the join (its /proc entry goes with it); every other counter
    // after, when it is final.
    let io_last = io_written(&writer_tid);
    handle.shutdown();
    let device_last = mark.since(&db, soak.days);
    let compacted = st.compacted + stats.frames_compacted.load(Ordering::Relaxed);
    let evicted = st.evicted + stats.frames_evicted.load(Ordering::Relaxed);
    let chunks_evicted = st.chunks_evicted + stats.chunks_evicted.load(Ordering::Relaxed);
    let max_step = st.max_step.max(stats.max_step_s.get());
    let mut max_size = st.max_size;
    assert_eq!(stats.compaction_errors.load(Ordering::Relaxed), 0, "no compaction step failed");
    let rows_left_old: i64 = Connection::open(&db).unwrap().query_row("SELECT count(*) FROM raw_frames WHERE rx_time < ?1", [T0 + f64::from(soak.days) * 86_400.0 - 2.0 * 86_400.0], |r| r.get(0)).unwrap();
    eprintln!("soak: rows older than 2 days left uncompacted: {rows_left_old}");
    let steps = stats.step_latency.read();
    let commits = stats.commit_latency.read();
    // Every writer's (the first stopped after day 3, one more at each snapshot).
    let (fixes_compacted, predictions_compacted, with_samples) = (
        st.earlier_compacted[0] + stats.fixes_compacted.load(Ordering::Relaxed),
        st.earlier_compacted[1] + stats.predictions_compacted.load(Ordering::Relaxed),
        st.earlier_compacted[2] + stats.predictions_with_samples.load(Ordering::Relaxed),
    );
    let (checkpoints, checkpoints_busy) = (stats.checkpoints.load(Ordering::Relaxed), stats.checkpoints_busy.load(Ordering::Relaxed));
    let io_total = (st.io_earlier.0 + io_last.0, st.io_earlier.1 + io_last.1);
    let by_activity: Vec<(&str, u64)> = store::wear::Activity::ALL.iter().enumerate().map(|(k, a)| (a.label(), st.by_activity_earlier[k] + stats.device_writes.get(*a))).collect();
    let write_time = Duration::from_secs_f64(st.write_s) + started.elapsed();
    let max_wal = st.max_wal.max(std::fs::metadata(&wal).map_or(0, |m| m.len()));

    let conn = Connection::open(&db).unwrap();
    let used = chunks::used_bytes(&conn).unwrap();
    max_size = max_size.max(used);
    let ok: String = conn.query_row("PRAGMA integrity_check", [], |r| r.get(0)).unwrap();
    assert_eq!(ok, "ok");
    // Card wear: what the writer threads wrote per simulated day (the checkpoints included:
    // the writer runs them), read before each one stopped,
    // against a day of data as first stored (the recent tier's rows: 6 h here, so x4) and
    // as finally stored (every table over the days it holds).
    let days = f64::from(soak.days);
    let written_day = io_total.0 as f64 / days;
    let wchar_day = io_total.1 as f64 / days;
    // The rows' bytes now scaled by the frames of a day over the frames they hold (the
    // recent tier is 6 h, but how far compaction has got at the end varies with the
    // machine's speed; fixes and predictions come at fixed rates per frame here).
    let live_frames: i64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0)).unwrap();
    let rows_day = pages(&conn, &["raw_frames", "fixes", "predictions", "prediction_scores", "prediction_scores_t0", "tier_spans"]) as f64 * (sent as f64 / days) / live_frames.max(1) as f64;
    let compact_day = pages(&conn, &["frame_chunks", "frame_chunks_t_start"]) as f64 / (conn.query_row("SELECT max(t_end) - min(t_start) FROM frame_chunks", [], |r| r.get::<_, f64>(0)).unwrap() / 86_400.0)
        + pages(&conn, &["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first", "prediction_chunks", "prediction_chunks_t_first"]) as f64 / (days - 0.25);
    eprintln!(
        "soak: written {written_day:.0} bytes a simulated day (write_bytes; {wchar_day:.0} by write calls) = {:.2}x a day as rows ({rows_day:.0}), {:.2}x a day compacted ({compact_day:.0})",
        written_day / rows_day, written_day / compact_day
    );
    let attributed: u64 = by_activity.iter().map(|(_, b)| b).sum();
    eprintln!(
        "soak: written a simulated day by activity (trajaird_store_device_write_bytes_total): {}; {:.0} % of the thread's write_bytes attributed",
        by_activity.iter().map(|(a, b)| format!("{a} {:.0} = {:.2}x", *b as f64 / days, *b as f64 / days / rows_day)).collect::<Vec<_>>().join(", "),
        attributed as f64 / io_total.0.max(1) as f64 * 100.0
    );
    // What the block device received (the whole device's count: the database's own only on
    // a filesystem of its own, TRAJAIRD_SOAK_DIR), over the days measured that way.
    let device = device_last.map(|(b, d)| (st.device_earlier + b, st.device_days + d)).filter(|(_, d)| *d > 0.0);
    if let Some((bytes, device_days)) = device {
        eprintln!(
            "soak: the block device {} received {:.0} bytes a simulated day over the last {device_days} days = {:.2}x a day as rows (the whole device's writes)",
            block_device(&dir).unwrap_or_default(),
            bytes as f64 / device_days,
            bytes as f64 / device_days / rows_day
        );
    }
    // Every write of the writer thread happens inside one of the measured activities.
    if io_total.0 > 0 {
        assert!(attributed as f64 >= 0.95 * io_total.0 as f64, "only {attributed} of {} written bytes were attributed", io_total.0);
    }
    eprintln!("soak: largest WAL seen {max_wal} bytes; {checkpoints} idle checkpoints, {checkpoints_busy} kept busy (last writer)");
    // Within the budget at the end; at most one day's bursts over it on the way (eviction
    // follows compaction, which follows the recent tier).
    assert!(used <= budget, "{used} > budget {budget}");
    assert!(chunks_evicted > 0, "30 days do not fit a 12-day budget");
    let rows: i64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0)).unwrap();
    let in_chunks: i64 = conn.query_row("SELECT coalesce(sum(count), 0) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    // Counted as read, not collected: at the full rate (TRAJAIRD_SOAK_FULL) the frames kept
    // are hundreds of millions, more text than memory.
    let read = Reader::open(&db, 1, "frames").unwrap().query(&Query { table: QueryTable::Frames, from: 0.0, to: 1e12, address: None }, |_| Ok(())).unwrap();
    assert_eq!(read, (rows + in_chunks) as u64);
    assert_eq!(read + evicted, sent, "frames read + evicted = frames stored");
    assert!(compacted > sent / 2);

    // The checked hour and day, now compacted: the same query text and the same export.
    let (text_before, export_before) = before.expect("checked hour reached");
    let hour_start = T0 + f64::from(check_day) * 86_400.0 + f64::from(check_hour) * 3600.0;
    let chunks_there: i64 = conn
        .query_row("SELECT count(*) FROM frame_chunks WHERE t_start >= ?1 AND t_start < ?2", [hour_start, hour_start + 3600.0], |r| r.get(0))
        .unwrap();
    assert!(chunks_there > 0, "the checked hour was compacted");
    let (text_after, n, latency) = query_text(&db, hour_start, hour_start + 3600.0);
    assert_eq!(n, per_hour);
    assert!(text_before == text_after, "the hour's query output changed with compaction");
    let day_start = T0 + f64::from(check_day) * 86_400.0;
    let export_after = export(&db, &dir.join("export-after"), day_start, hour_start + 3600.0);
    let mut lines: Vec<&str> = export_before.lines().filter(|l| !l.starts_with("==") && !l.starts_with("ID,")).collect();
    let n_lines = lines.len();
    lines.sort_unstable();
    lines.dedup();
    assert_eq!(lines.len(), n_lines, "a line of the export is there twice");
    assert!(export_before.len() > 1000 && export_before == export_after, "the export changed with compaction");
    // Fixes: compacted, and the hour's query output is the same text.
    let fix_chunks_there: i64 = conn.query_row("SELECT count(*) FROM fix_chunks WHERE t_first >= ?1 AND t_first < ?2", [hour_start, hour_start + 3600.0], |r| r.get(0)).unwrap();
    assert!(fix_chunks_there >= 30, "the checked hour's fixes were compacted ({fix_chunks_there} chunks)");
    let fixes_after = query_table(&db, QueryTable::Fixes, hour_start, hour_start + 3600.0).0;
    assert_eq!(fixes_before.lines().count(), 60 * soak.burst_s as usize);
    assert!(fixes_before == fixes_after, "the hour's fixes changed with compaction");
    // Predictions: the metadata the same, the points of every 10th second within 0.5 m,
    // the others dropped and flagged.
    let predictions_after = query_table(&db, QueryTable::Predictions, hour_start, hour_start + 3600.0).0;
    let (b, a): (Vec<serde_json::Value>, Vec<serde_json::Value>) =
        (predictions_before.lines().map(|l| serde_json::from_str(l).unwrap()).collect(), predictions_after.lines().map(|l| serde_json::from_str(l).unwrap()).collect());
    assert_eq!(b.len(), 5 * soak.burst_s as usize);
    assert_eq!(a.len(), b.len());
    let mut kept = 0;
    for (b, a) in b.iter().zip(&a) {
        assert_eq!(b.as_array().unwrap()[..10], a.as_array().unwrap()[..10], "prediction metadata changed with compaction");
        assert_eq!(b[11], serde_json::Value::Bool(true));
        let t0 = a[0].as_f64().unwrap();
        if prediction_chunks::keeps_samples(t0, 10) {
            kept += 1;
            assert_eq!(a[11], serde_json::Value::Bool(true));
            let flat = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().flat_map(|s| s.as_array().unwrap().iter().flat_map(|p| p.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))).collect() };
            let (pb, pa) = (flat(&b[10]), flat(&a[10]));
            assert_eq!(pb.len(), 180);
            assert!(pb.iter().zip(&pa).all(|(x, y)| (x - y).abs() <= 0.0005 + 1e-9), "kept points within half a metre");
        } else {
            assert_eq!((&a[10], &a[11]), (&serde_json::Value::Null, &serde_json::Value::Bool(false)));
        }
    }
    assert!(kept > 0 && kept < a.len(), "some of the hour's predictions kept their samples, not all");
    let scores_rows_old: i64 = conn.query_row("SELECT count(*) FROM prediction_scores WHERE t0 < ?1", [T0 + f64::from(soak.days - 1) * 86_400.0], |r| r.get(0)).unwrap();
    let scores_in_chunks: i64 = conn.query_row("SELECT coalesce(sum(scores), 0) FROM prediction_chunks", [], |r| r.get(0)).unwrap();
    assert_eq!(scores_rows_old, 0, "the old scores moved into the prediction chunks");
    assert!(scores_in_chunks as u64 >= predictions_compacted / 5);
    assert!(fixes_compacted > fixes_sent / 2 && predictions_compacted > predictions_sent / 2);
    assert!(with_samples * 8 >= predictions_compacted / 10 && with_samples < predictions_compacted / 4, "{with_samples} of {predictions_compacted} kept samples");

    let frames_in_chunks_bytes: i64 = conn.query_row("SELECT coalesce(sum(length(data) + length(addresses)), 0) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    let page_size: i64 = conn.query_row("PRAGMA page_size", [], |r| r.get(0)).unwrap();
    eprintln!("soak: {} days, {} s of 300 frames/s an hour: {sent} frames sent, {compacted} compacted, {evicted} evicted in {chunks_evicted} chunks", soak.days, soak.burst_s);
    eprintln!("soak: written in {:.1} s; database {used} bytes (budget {budget}, largest seen {max_size}); page size {page_size}", write_time.as_secs_f64());
    let share = |r: &trajaird::telemetry::HistogramReading, le: f64| {
        r.cumulative.iter().find(|(b, _)| (*b - le).abs() < 1e-12).map_or(0.0, |(_, n)| *n as f64 / r.count.max(1) as f64 * 100.0)
    };
    eprintln!(
        "soak: maintenance steps (last writer): {} taken, {:.1} % within 5 ms, {:.1} % within 10 ms, {:.2} % within 25 ms; longest {:.1} ms",
        steps.count, share(&steps, 0.005), share(&steps, 0.01), share(&steps, 0.025), max_step * 1e3
    );
    eprintln!(
        "soak: batch commits (last writer): {} taken, {:.1} % within 5 ms, {:.1} % within 10 ms, {:.2} % within 25 ms",
        commits.count, share(&commits, 0.005), share(&commits, 0.01), share(&commits, 0.025)
    );
    eprintln!("soak: chunk payload {:.2} bytes a frame ({in_chunks} frames in chunks)", frames_in_chunks_bytes as f64 / in_chunks.max(1) as f64);
    // Each table over the days of data it holds (fixes: all 30; chunks: those kept).
    for (names, span_sql) in [
        (&["raw_frames", "tier_spans"][..], "SELECT max(rx_time) - min(rx_time) FROM raw_frames"),
        (&["frame_chunks", "frame_chunks_t_start"][..], "SELECT max(t_end) - min(t_start) FROM frame_chunks"),
        (&["fixes"][..], "SELECT max(time) - min(time) FROM fixes"),
        (&["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first"][..], "SELECT max(t_last) - min(t_first) FROM fix_chunks"),
        (&["predictions", "prediction_scores", "prediction_scores_t0"][..], "SELECT max(t0) - min(t0) FROM predictions"),
        (&["prediction_chunks", "prediction_chunks_t_first"][..], "SELECT max(t_last) - min(t_first) FROM prediction_chunks"),
    ] {
        let bytes = pages(&conn, names);
        let days = conn.query_row(span_sql, [], |r| r.get::<_, Option<f64>>(0)).unwrap().unwrap_or(0.0) / 86_400.0;
        eprintln!("soak: {:<14} {bytes:>10} bytes over {days:5.2} days of data = {:>9.0} bytes a day", names[0], bytes as f64 / days.max(1.0 / 24.0));
    }
    let fixes: i64 = conn.query_row("SELECT count(*) FROM fixes", [], |r| r.get(0)).unwrap();
    eprintln!("soak: a fix row takes {:.1} bytes (fixes, dbstat pages)", pages(&conn, &["fixes"]) as f64 / fixes as f64);
    let fixes_in_chunks: i64 = conn.query_row("SELECT coalesce(sum(count), 0) FROM fix_chunks", [], |r| r.get(0)).unwrap();
    eprintln!(
        "soak: {fixes_in_chunks} fixes in chunks at {:.1} bytes a fix (16 s of each aircraft's minute: see the design-load test for full minutes); {predictions_compacted} predictions compacted, {with_samples} with samples",
        pages(&conn, &["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first"]) as f64 / fixes_in_chunks.max(1) as f64
    );
    // Issue 13 aims at 3x. With compaction deleting rows this measured 4.8x; with the
    // recent tier in period tables dropped whole (store::periods) 3.6-3.7x; with spans
    // instead of time indexes and the checkpoint every 300 commits 3.3-3.4x (README, "Card
    // wear"; writing the rows is 2.5x at this commit size, design_load; the rest is the
    // acceleration: a compaction slice of 8 s of data instead of 60, a period every 8
    // commits against 3,600 live); with passive checkpoints every 16 MiB of WAL instead of
    // 4, 2.77-2.88x (12.0-12.5 MB a simulated day against 17.9: the checkpoints' 8.9 MB became 2.9-3.4).
    // The bound catches a regression (the 4 MiB checkpoints back, the time indexes, deleting
    // rows: each was more). At the full rate (TRAJAIRD_SOAK_FULL) the aged file's free pages
    // share kernel pages with the chunks and the figure is 3.7-4.3x (README "Card wear"):
    // a measurement there, not bounded.
    if std::env::var("TRAJAIRD_SOAK_FULL").is_ok() {
        eprintln!("soak: full rate: the writer wrote {:.2}x a day's rows (not bounded at this load)", written_day / rows_day);
    } else {
        assert!(written_day <= 3.3 * rows_day, "the writer wrote {:.2}x a day's rows", written_day / rows_day);
    }
    assert!(max_wal <= 2 * store::JOURNAL_SIZE_LIMIT as u64, "the WAL reached {max_wal} bytes");
    eprintln!("soak: query of one compacted hour ({n} frames): {:.1} ms", latency.as_secs_f64() * 1e3);
    // `trajaird query` (the CLI, JSONL) of the checked hour (compacted) and of the last
    // hour (rows: the recent tier is 6 h) in the aged database: issue 13's "one hour of a
    // 30-day database in at most 1 s" at the full rate.
    let last_hour = T0 + f64::from(soak.days - 1) * 86_400.0 + 23.0 * 3600.0;
    for (tier, from) in [("compacted", hour_start), ("rows", last_hour)] {
        for (what, want) in [("frames", per_hour), ("fixes", 60 * u64::from(soak.burst_s))] {
            let (lines, secs) = cli_query_lines(&db, from, from + 3600.0, what);
            assert_eq!(lines, want, "trajaird query of the {tier} hour's {what}");
            eprintln!("soak: trajaird query of one {tier} hour after {} days: {lines} {what} in {secs:.2} s", soak.days);
        }
    }
    // Issue 13's wear bound by what the card receives, where the device is the database's
    // own (TRAJAIRD_SOAK_EXCLUSIVE_DEVICE, with TRAJAIRD_SOAK_DIR on a filesystem of its
    // own): checked last, so that a run over it still gives every other figure.
    if std::env::var("TRAJAIRD_SOAK_EXCLUSIVE_DEVICE").is_ok() {
        let (bytes, device_days) = device.expect("TRAJAIRD_SOAK_EXCLUSIVE_DEVICE: the database's block device was counted");
        assert!(bytes as f64 / device_days <= 3.0 * rows_day, "the card received {:.2}x a day's rows", bytes as f64 / device_days / rows_day);
    }
}


/// Bytes a raw frame takes as a row (table + rx_time index, from dbstat) and in chunks, on
/// a copy of a database recorded by `trajaird run` (`TRAJAIRD_MEASURE_DB`; see the README,
/// issue 13, for the command that records one from the ulss7 capture).
#[test]
#[ignore = "needs TRAJAIRD_MEASURE_DB"]
fn measure_bytes_per_frame_rows_and_chunks() {
    // A measurement on a database the caller names, not a check of CI's: CI leaves it out
    // (.config/nextest.toml); without the variable it says so and measures nothing.
    let Ok(source) = std::env::var("TRAJAIRD_MEASURE_DB").map(PathBuf::from) else {
        eprintln!("measure: TRAJAIRD_MEASURE_DB is not set: nothing measured");
        return;
    };
    let dir = scratch("measure");
    let db = dir.join("m.sqlite");
    {
        // VACUUM INTO: a consistent copy, WAL included, without touching the original.
        let src = Connection::open_with_flags(&source, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY).unwrap();
        src.execute("VACUUM INTO ?1", [db.to_str().unwrap()]).unwrap();
    }
    let (before_text, frames, _) = query_text(&db, 0.0, 1e12);
    assert!(frames > 0);
    // Open through the store (migrates to the chunk schema), then compact every slice.
    let mut conn = store::open(&StoreSettings::plain(db.clone())).unwrap();
    // (Through `pages`: the recent tier's names are views over period tables.)
    let bytes_of = |conn: &Connection, names: &[&str]| -> i64 { pages(conn, names) as i64 };
    let row_bytes = bytes_of(&conn, &["raw_frames", "tier_spans"]);
    let fix_row_bytes = bytes_of(&conn, &["fixes"]);
    let prediction_row_bytes = bytes_of(&conn, &["predictions", "prediction_scores", "prediction_scores_t0"]);
    let fixes: i64 = conn.query_row("SELECT count(*) FROM fixes", [], |r| r.get(0)).unwrap();
    let predictions: i64 = conn.query_row("SELECT count(*) FROM predictions", [], |r| r.get(0)).unwrap();
    let fixes_before = query_table(&db, QueryTable::Fixes, 0.0, 1e12).0;
    let payload: i64 = conn.query_row("SELECT sum(length(bytes)) FROM raw_frames", [], |r| r.get(0)).unwrap();
    let started = Instant::now();
    let mut steps = 0;
    let mut longest = Duration::ZERO;
    loop {
        let t = Instant::now();
        match chunks::compact_step(&mut conn, f64::INFINITY).unwrap() {
            Some(_) => steps += 1,
            None => break,
        }
        longest = longest.max(t.elapsed());
    }
    let took = started.elapsed();
    while store::fix_chunks::compact_step(&mut conn, f64::INFINITY).unwrap().is_some() {}
    while prediction_chunks::compact_step(&mut conn, f64::INFINITY, 10).unwrap().is_some() {}
    conn.execute_batch("VACUUM").unwrap();
    let fix_chunk_bytes = bytes_of(&conn, &["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first"]);
    let fix_chunk_rows: i64 = conn.query_row("SELECT count(*) FROM fix_chunks", [], |r| r.get(0)).unwrap();
    let prediction_chunk_bytes = bytes_of(&conn, &["prediction_chunks", "prediction_chunks_t_first"]);
    // Blob payloads: on a small database the pages (at least one per table and index) hide them.
    let fix_payload: i64 = conn.query_row("SELECT coalesce(sum(length(data)), 0) FROM fix_chunks", [], |r| r.get(0)).unwrap();
    let prediction_payload: i64 = conn.query_row("SELECT coalesce(sum(length(data) + length(addresses)), 0) FROM prediction_chunks", [], |r| r.get(0)).unwrap();
    let chunk_bytes = bytes_of(&conn, &["frame_chunks", "frame_chunks_t_start"]);
    let chunk_payload: i64 = conn.query_row("SELECT sum(length(data) + length(addresses)) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    let rows_left: i64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0)).unwrap();
    assert_eq!(rows_left, 0);
    drop(conn);
    let (after_text, after_frames, _) = query_text(&db, 0.0, 1e12);
    assert_eq!(after_frames, frames);
    assert!(before_text == after_text, "query output changed by compaction");
    let f = frames as f64;
    println!("measure: {frames} frames ({:.1} payload bytes a frame)", payload as f64 / f);
    println!("measure: rows     {row_bytes} bytes = {:.1} bytes a frame (raw_frames + tier_spans, dbstat pages)", row_bytes as f64 / f);
    println!("measure: chunks   {chunk_bytes} bytes = {:.1} bytes a frame (frame_chunks + index, pages); payload {:.2} a frame", chunk_bytes as f64 / f, chunk_payload as f64 / f);
    println!("measure: {steps} chunks in {:.0} ms, longest step {:.1} ms", took.as_secs_f64() * 1e3, longest.as_secs_f64() * 1e3);
    assert!(fixes_before == query_table(&db, QueryTable::Fixes, 0.0, 1e12).0, "the fixes' query output changed with compaction");
    let per = |bytes: i64, n: i64| bytes as f64 / n.max(1) as f64;
    println!(
        "measure: {fixes} fixes: rows {fix_row_bytes} bytes = {:.1} a fix; {fix_chunk_rows} fix chunks {fix_chunk_bytes} bytes = {:.1} a fix (fix_chunks + indexes, pages), payload {:.1} a fix; output identical",
        per(fix_row_bytes, fixes), per(fix_chunk_bytes, fixes), per(fix_payload, fixes)
    );
    println!(
        "measure: {predictions} predictions (aircraft-seconds): rows and scores {prediction_row_bytes} bytes = {:.0} each; chunks {prediction_chunk_bytes} bytes = {:.1} each, payload {:.1} each (every 10th second's samples)",
        per(prediction_row_bytes, predictions), per(prediction_chunk_bytes, predictions), per(prediction_payload, predictions)
    );
}

/// One aircraft's records of a table over `[from, to)`.
fn query_hex(db: &Path, table: QueryTable, address: u32, from: f64, to: f64) -> Vec<Vec<serde_json::Value>> {
    let reader = Reader::open(db, 1, "frames").unwrap();
    let mut out = Vec::new();
    reader
        .query(&Query { table, from, to, address: Some(address) }, |r| {
            out.push(r.to_vec());
            Ok(())
        })
        .unwrap();
    out
}

/// Bytes of one load's tables after compaction, from dbstat pages after VACUUM.
struct LoadFigures {
    name: &'static str,
    frames_per_s: u64,
    fixes_per_s: u64,
    predicted: u32,
    fix_row: f64,
    fix_chunk: f64,
    prediction_row: f64,
    prediction_chunk: f64,
    frame_chunk_synthetic: f64,
}

/// Writes `seconds` of one load as rows, compacts all of it with the store's own steps
/// (every 10th second's samples kept) and measures each table; the fixes' query output and
/// the prediction metadata must not change.
fn measure_load(name: &'static str, frames_per_s: u64, fixes_per_s: u64, predicted: u32, seconds: u64) -> LoadFigures {
    let dir = scratch(&format!("load-{name}"));
    let db = dir.join("l.sqlite");
    let (handle, writer_tid) = spawn_watched(StoreSettings::plain(db.clone()));
    let aircraft = (fixes_per_s / 2).max(1) as u32;
    let (mut fixes, mut frames) = (0u64, 0u64);
    let stats = handle.stats.clone();
    for s in 0..seconds {
        // As live, the writer is idle between batches (its idle-time checkpoint every 300
        // commits then runs as it would; sent at once, the batches would leave it no idle
        // moment and the figure would depend on the machine's speed).
        while stats.commits.load(Ordering::Relaxed) < s {
            std::thread::sleep(Duration::from_micros(200));
        }
        let t = T0 + s as f64;
        let batch: Vec<RawFrameRow> = (0..frames_per_s).map(|k| RawFrameRow { rx_time: t + k as f64 / frames_per_s as f64, ..frame(frames + k, frames_per_s) }).collect();
        frames += frames_per_s;
        handle.sender.blocking_send(StoreCommand::Frames(batch)).unwrap();
        for j in 0..fixes_per_s {
            let a = (j % u64::from(aircraft)) as u32;
            let f = tracker_fix(t + j as f64 / fixes_per_s as f64 + 1e-4 * f64::from(a), a, fixes);
            fixes += 1;
            handle.sender.blocking_send(StoreCommand::Fix(f)).unwrap();
        }
        let (p, score) = predictions_at(t, predicted, s);
        handle.sender.blocking_send(StoreCommand::Predictions(p, vec![score])).unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
    }
    while stats.commits.load(Ordering::Relaxed) < seconds {
        std::thread::sleep(Duration::from_millis(5));
    }
    let rows_written = io_written(&writer_tid).0;
    let checkpoints = stats.checkpoints.load(Ordering::Relaxed);
    handle.shutdown();
    let fixes_before = query_table(&db, QueryTable::Fixes, 0.0, 1e12).0;
    let predictions_before = query_table(&db, QueryTable::Predictions, 0.0, 1e12).0;
    // One ICAO and one non-ICAO aircraft (tracker_fix: aircraft 10 is non-ICAO), and one
    // predicted aircraft, over a time range inside the data.
    let (from, to) = (T0 + 100.5, T0 + 400.0);
    let one_icao = query_hex(&db, QueryTable::Fixes, 0xa00003, from, to);
    let one_non_icao = query_hex(&db, QueryTable::Fixes, 0xa0000a | trajair_core::tracks::NON_ICAO_FLAG, from, to);
    let one_predicted = query_hex(&db, QueryTable::Predictions, 0xa00001, from, to);
    let mut conn = store::open(&StoreSettings::plain(db.clone())).unwrap();
    conn.execute_batch("VACUUM").unwrap();
    // The VACUUM's pages out of the WAL before compaction's writes are measured.
    conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(())).unwrap();
    let fix_rows = pages(&conn, &["fixes"]) as f64;
    let prediction_rows = pages(&conn, &["predictions", "prediction_scores", "prediction_scores_t0"]) as f64;
    // The spans (store::periods: the time ranges, all tiers') with the frames.
    let all_rows = pages(&conn, &["raw_frames", "tier_spans"]) as f64 + fix_rows + prediction_rows;
    // As the live writer would by now: a newer period, so the compacted one is dropped
    // whole (store::periods) rather than left as the newest.
    for tier in store::periods::TIERS {
        let (next, _) = store::periods::next_id(&conn, tier).unwrap();
        store::periods::start_period(&conn, tier, next, T0 + seconds as f64).unwrap();
    }
    let compaction_io_start = io_written("self");
    while chunks::compact_step(&mut conn, f64::INFINITY).unwrap().is_some() {}
    while store::fix_chunks::compact_step(&mut conn, f64::INFINITY).unwrap().is_some() {}
    while prediction_chunks::compact_step(&mut conn, f64::INFINITY, 10).unwrap().is_some() {}
    conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(())).unwrap();
    let compaction_written = io_written("self").0 - compaction_io_start.0;
    // Compacting by moving a mark and dropping whole tables (store::periods): 0.17-0.19x
    // measured; deleting the rows cost 1.76x. (0 when the kernel counts no write_bytes,
    // as in some containers: then the bound says nothing.)
    assert!(compaction_written as f64 <= 0.5 * all_rows, "{name}: compaction wrote {:.2}x the rows", compaction_written as f64 / all_rows);
    let total = (rows_written + compaction_written) as f64 / all_rows;
    println!(
        "load {name}: wear: the writer wrote {:.2}x the rows it stored ({rows_written} bytes for {all_rows:.0}, a commit a second, continuous, {checkpoints} idle checkpoints); compacting them all wrote {:.2}x more: {total:.2}x in all",
        rows_written as f64 / all_rows,
        compaction_written as f64 / all_rows
    );
    // Issue 13: at most 3x the stored size. Measured 2.25x at the design load (2.07x the
    // rows, 0.19x compaction) and 2.95x at ulss7's, whose smaller commits weigh the partly
    // filled pages more; with a passive checkpoint every 4 MiB of WAL instead of 16 (which
    // leaves them to the idle one every 300 commits) 2.69-2.79x and 3.15-3.51x, with the
    // per-row time indexes as well 3.06x and 4.03x. (No bound when the kernel counts no
    // write_bytes, as in some containers: then the figures are 0.)
    let bound = if frames_per_s >= 300 { 3.0 } else { 3.3 };
    assert!(total <= bound, "{name}: rows and compaction wrote {total:.2}x the rows (at most {bound}x)");
    conn.execute_batch("VACUUM").unwrap();
    let count = |sql: &str| conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap();
    assert_eq!(count("SELECT count(*) FROM fixes") + count("SELECT count(*) FROM predictions") + count("SELECT count(*) FROM prediction_scores"), 0);
    assert_eq!(count("SELECT sum(count) FROM fix_chunks") as u64, fixes);
    let minutes = seconds.div_ceil(60) as i64;
    assert!(count("SELECT count(*) FROM fix_chunks") <= minutes * i64::from(aircraft) + 2 * i64::from(aircraft), "about one row per aircraft and minute");
    let figures = LoadFigures {
        name,
        frames_per_s,
        fixes_per_s,
        predicted,
        fix_row: fix_rows / fixes as f64,
        fix_chunk: pages(&conn, &["fix_chunks", "fix_chunks_t_first", "fix_chunks_address_t_first"]) as f64 / fixes as f64,
        prediction_row: prediction_rows / (seconds * u64::from(predicted)) as f64,
        prediction_chunk: pages(&conn, &["prediction_chunks", "prediction_chunks_t_first"]) as f64 / (seconds * u64::from(predicted)) as f64,
        frame_chunk_synthetic: pages(&conn, &["frame_chunks", "frame_chunks_t_start"]) as f64 / frames as f64,
    };
    drop(conn);
    assert!(fixes_before == query_table(&db, QueryTable::Fixes, 0.0, 1e12).0, "{name}: the fixes' query output changed with compaction");
    assert!(one_icao.len() > 100 && one_icao == query_hex(&db, QueryTable::Fixes, 0xa00003, from, to), "{name}: --hex over compacted fixes");
    if fixes_per_s > 20 {
        assert!(one_non_icao.len() > 100 && one_non_icao == query_hex(&db, QueryTable::Fixes, 0xa0000a | trajair_core::tracks::NON_ICAO_FLAG, from, to), "{name}: --hex of a non-ICAO aircraft");
    }
    let after_one = query_hex(&db, QueryTable::Predictions, 0xa00001, from, to);
    assert_eq!(one_predicted.len(), 299, "{name}: one prediction a second (101 ..= 399)");
    assert!(one_predicted.iter().zip(&after_one).all(|(b, a)| b[..10] == a[..10]) && after_one.len() == 299, "{name}: --hex over compacted predictions");
    let after = query_table(&db, QueryTable::Predictions, 0.0, 1e12).0;
    let meta = |text: &str| -> Vec<serde_json::Value> { text.lines().map(|l| serde_json::Value::Array(serde_json::from_str::<Vec<serde_json::Value>>(l).unwrap()[..10].to_vec())).collect() };
    assert!(meta(&predictions_before) == meta(&after), "{name}: prediction metadata changed with compaction");
    figures
}

/// Issue 13's projection: fixes and predictions compacted at the design load (300
/// frames/s, 60 fixes/s, 5 aircraft predicted) and the ulss7 load (115, 25, 2), 10 minutes
/// of each: bytes a fix and an aircraft-second in both tiers, bytes a day by table, and the
/// days that fit in 64 GB. Frames are counted at `TRAJAIRD_FRAME_BYTES` a frame (default
/// 6.8, the ulss7 capture's chunks, README: the synthetic frames here compress better).
#[test]
fn design_load_fixes_and_predictions_fit_the_projection() {
    let frame_bytes: f64 = std::env::var("TRAJAIRD_FRAME_BYTES").ok().and_then(|v| v.parse().ok()).unwrap_or(6.8);
    // Rows of raw frames, ulss7 capture (README): what the recent tier costs a frame.
    const FRAME_ROW_BYTES: f64 = 54.3;
    const COLLECTION_S: f64 = 79_200.0;
    const CARD: f64 = 64e9;
    for load in [measure_load("design", 300, 60, 5, 600), measure_load("ulss7", 115, 25, 2, 600)] {
        let day = |frames: f64, fixes: f64, predictions: f64| COLLECTION_S * (load.frames_per_s as f64 * frames + load.fixes_per_s as f64 * fixes + f64::from(load.predicted) * predictions);
        let (frames_day, fixes_day, predictions_day) =
            (COLLECTION_S * load.frames_per_s as f64 * frame_bytes, COLLECTION_S * load.fixes_per_s as f64 * load.fix_chunk, COLLECTION_S * f64::from(load.predicted) * load.prediction_chunk);
        let compact_day = frames_day + fixes_day + predictions_day;
        let recent = day(FRAME_ROW_BYTES, load.fix_row, load.prediction_row);
        let days = (CARD - recent) / compact_day;
        println!(
            "load {}: {} frames/s, {} fixes/s, {} predicted: fix {:.1} B as a row, {:.1} B compacted; prediction {:.0} B an aircraft-second as rows, {:.1} B compacted (every 10th second's samples); synthetic frames {:.2} B in chunks",
            load.name, load.frames_per_s, load.fixes_per_s, load.predicted, load.fix_row, load.fix_chunk, load.prediction_row, load.prediction_chunk, load.frame_chunk_synthetic
        );
        println!(
            "load {}: a day of 22 h: frames {:.0} MB (at {frame_bytes} B), fixes {:.0} MB, predictions {:.0} MB = {:.0} MB compacted; the recent tier (a day of rows) {:.2} GB; {:.0} days in 64 GB",
            load.name, frames_day / 1e6, fixes_day / 1e6, predictions_day / 1e6, compact_day / 1e6, recent / 1e9, days
        );
        assert!(load.fix_chunk <= 20.0, "{}: {:.1} B a compacted fix", load.name, load.fix_chunk);
        assert!(load.prediction_chunk <= 60.0, "{}: {:.1} B a compacted aircraft-second", load.name, load.prediction_chunk);
        match load.name {
            "design" => assert!(compact_day <= 350e6 && days >= 180.0, "design load: {:.0} MB a day, {days:.0} days", compact_day / 1e6),
            _ => assert!(days > 365.0, "ulss7 load: {days:.0} days"),
        }
    }
}

/// A measurement, not a check (ignored; left out of CI by .config/nextest.toml): `trajaird
/// query` of one hour at the design rate (300 frames/s, 60 fixes/s: 1.08 M frames and
/// 216,000 fixes in the hour), compacted and as rows, streaming JSON lines to a counting
/// pipe. Prints frames and fixes per second of query time.
/// `cargo test --release -p trajaird --test store_tiers measure_query -- --ignored --nocapture`
#[test]
#[ignore = "measurement: two hours at the design rate, minutes"]
fn measure_query_of_a_full_rate_hour() {
    let (rate, fixes_per_s, hours) = (300u64, 60u32, 2u64);
    let dir = scratch("full-hour");
    let db = dir.join("t.sqlite");
    // Everything older than an hour before the newest frame is compacted, so the first
    // hour is chunks by the end and the second rows.
    let (handle, _) = spawn_watched(StoreSettings { recent_s: 3600.0, max_batch_rows: 50_000, ..StoreSettings::plain(db.clone()) });
    let mut fixes_sent = 0u64;
    let started = Instant::now();
    for s in 0..hours * 3600 {
        let frames: Vec<RawFrameRow> = (0..rate).map(|k| frame(s * rate + k, rate)).collect();
        handle.sender.blocking_send(StoreCommand::Frames(frames)).unwrap();
        let t = T0 + s as f64;
        for j in 0..fixes_per_s {
            handle.sender.blocking_send(StoreCommand::Fix(tracker_fix(t + 0.5 * f64::from(j / 30) + 0.01 * f64::from(j % 30), j % 30, fixes_sent))).unwrap();
            fixes_sent += 1;
        }
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
    }
    let stats = handle.stats.clone();
    let mut last = u64::MAX;
    loop {
        std::thread::sleep(Duration::from_millis(500));
        let now = stats.frames_committed.load(Ordering::Relaxed) + stats.frames_compacted.load(Ordering::Relaxed) + stats.fixes_compacted.load(Ordering::Relaxed);
        if now == last && stats.frames_committed.load(Ordering::Relaxed) == hours * 3600 * rate {
            break;
        }
        last = now;
    }
    let (compacted, fixes_compacted) = (stats.frames_compacted.load(Ordering::Relaxed), stats.fixes_compacted.load(Ordering::Relaxed));
    handle.shutdown();
    println!("written: {} frames, {fixes_sent} fixes in {:.0} s; compacted {compacted} frames, {fixes_compacted} fixes", hours * 3600 * rate, started.elapsed().as_secs_f64());
    for (tier, from) in [("compacted", T0), ("rows", T0 + 3600.0)] {
        for what in ["frames", "fixes"] {
            let (lines, secs) = cli_query_lines(&db, from, from + 3600.0, what);
            let want = if what == "frames" { 3600 * rate } else { 3600 * u64::from(fixes_per_s) };
            assert_eq!(lines, want, "{tier} {what}");
            println!("query of one hour ({tier}): {lines} {what} in {secs:.2} s ({:.0} a second)", lines as f64 / secs);
        }
    }
}
