//! Issue 13's two tiers of raw frames, end to end over the store writer:
//! - crash safety: a child process (this test binary, re-run with `STORE_TIERS_CHILD` set)
//!   records frames through the writer with compaction on; it is killed with SIGKILL at 20
//!   random points; after each kill the database must pass `PRAGMA integrity_check` and hold
//!   every frame exactly once: the old ones all, the child's as a gap-free prefix of what it
//!   sent (a batch can be lost whole at the kill, before its commit, never one in the middle);
//! - an accelerated soak: 30 simulated days of 300 frames/s bursts through the store API,
//!   with a budget: the size stays within it, frames read + evicted = frames stored, the
//!   query and `trajaird export` give the same output before and after compaction; bytes a
//!   day by table and the latency of a one-hour query are printed.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use rusqlite::Connection;
use trajaird::input_format::InputFormat;
use trajaird::records::{FixRow, RawFrameRow};
use trajaird::store::query::{Query, QueryTable};
use trajaird::store::read::Reader;
use trajaird::store::{self, chunks, StoreCounters, StoreSettings};
use trajaird::stream::StoreCommand;
use trajaird::telemetry::Registry;
use trajair_core::framing::FrameKind;

const CHILD_ENV: &str = "STORE_TIERS_CHILD";
const T0: f64 = 1_797_000_000.0;

fn scratch(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("store-tiers-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Frame number `i` of the deterministic traffic: unique by its device ticks (= i), kinds
/// in the proportions of a busy Beast feed, Mode S with a valid CRC, `per_second` a second.
fn frame(i: u64, per_second: u64) -> RawFrameRow {
    let t = T0 + i as f64 / per_second as f64;
    let address = 0xa00000 + (i % 37) as u32;
    let mode_s = |long: bool| {
        let mut b = if long {
            vec![0x8d, (address >> 16) as u8, (address >> 8) as u8, address as u8, 0x58, (i >> 8) as u8, i as u8, 0x5e, 0x1c, (i % 7) as u8, 0x61]
        } else {
            vec![0x5d, (address >> 16) as u8, (address >> 8) as u8, address as u8]
        };
        let c = trajair_core::modes::crc::checksum(&b);
        b.extend_from_slice(&[(c >> 16) as u8, (c >> 8) as u8, c as u8]);
        b
    };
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
        i += 6000;
        handle.sender.blocking_send(StoreCommand::Frames(batch)).unwrap();
        handle.sender.blocking_send(StoreCommand::Tick).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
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
    for start in (0..old).step_by(10_000) {
        handle.sender.blocking_send(StoreCommand::Frames((start..start + 10_000).map(|k| frame(k, 300)).collect())).unwrap();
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
        drop(conn);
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

/// Soak parameters: CI default, or the full rate with `TRAJAIRD_SOAK_FULL=1` (continuous
/// 300 frames/s for the whole window: hours of run time).
struct Soak {
    days: u32,
    /// Seconds of 300 frames/s traffic in each simulated hour.
    burst_s: u32,
}

fn fix(t: f64, address: u32, k: u32) -> FixRow {
    FixRow {
        time: t,
        address,
        non_icao: false,
        lat: 40.7776 + f64::from(k % 100) * 1e-4,
        lon: -79.9496 + f64::from(address % 10) * 1e-3,
        alt_baro_ft: Some(2000 + (k % 50) as i32 * 25),
        alt_geom_ft: None,
        gs_kt: Some(90.0),
        track_deg: Some(270.0),
        vert_rate_fpm: None,
        on_ground: false,
        source_kind: Some(FrameKind::ModeSLong),
    }
}

fn query_text(db: &Path, from: f64, to: f64) -> (String, u64, Duration) {
    let started = Instant::now();
    let reader = Reader::open(db, 1, "frames").unwrap();
    let mut text = String::new();
    let n = reader
        .query(&Query { table: QueryTable::Frames, from, to, address: None }, |r| {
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

/// Bytes of the pages of these tables and indexes (SQLite's dbstat).
fn pages(conn: &Connection, names: &[&str]) -> u64 {
    names.iter().map(|n| conn.query_row("SELECT coalesce(sum(pgsize), 0) FROM dbstat WHERE name = ?1", [n], |r| r.get::<_, i64>(0)).unwrap() as u64).sum()
}

#[test]
fn accelerated_soak_30_days_within_the_budget() {
    let soak = if std::env::var("TRAJAIRD_SOAK_FULL").is_ok() { Soak { days: 30, burst_s: 3600 } } else { Soak { days: 30, burst_s: 8 } };
    let rate = 300u64;
    let dir = scratch("soak");
    let db = dir.join("t.sqlite");
    let per_hour = rate * u64::from(soak.burst_s);
    // Recent: 6 simulated hours as rows; the budget is set after day 3 to about 12 days.
    let recent_s = 6.0 * 3600.0;
    let spawn = |budget: u64| {
        let s = StoreSettings { recent_s, budget_bytes: budget, max_batch_rows: 50_000, ..StoreSettings::plain(db.clone()) };
        store::spawn_writer(s, 64, counters()).unwrap()
    };
    let mut handle = spawn(0);
    let mut sent = 0u64;
    // Frames sent to the writers before the current one (its counters start at 0).
    let mut sent_to_earlier = 0u64;
    let mut evicted = 0u64;
    let mut compacted = 0u64;
    let mut budget = 0u64;
    let mut max_size = 0u64;
    let mut max_step = 0.0f64;
    let (check_day, check_hour) = (soak.days - 3, 12u32);
    let mut before: Option<(String, String)> = None;
    let started = Instant::now();
    for day in 0..soak.days {
        for hour in 0..24u32 {
            let hour_start = T0 + f64::from(day) * 86_400.0 + f64::from(hour) * 3600.0;
            // The burst: frames at 300/s, fixes of 5 aircraft at 1 Hz each, a batch a second.
            for s in 0..soak.burst_s {
                let t = hour_start + f64::from(s);
                let frames: Vec<RawFrameRow> = (0..rate)
                    .map(|k| RawFrameRow { rx_time: t + k as f64 / rate as f64, ..frame(sent + k, rate) })
                    .collect();
                sent += rate;
                handle.sender.blocking_send(StoreCommand::Frames(frames)).unwrap();
                for a in 0..5u32 {
                    handle.sender.blocking_send(StoreCommand::Fix(fix(t + 0.1 * f64::from(a), 0xa00000 + a, s))).unwrap();
                }
                handle.sender.blocking_send(StoreCommand::Tick).unwrap();
            }
            let stats = handle.stats.clone();
            let want = sent - sent_to_earlier;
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
            }
        }
        if day == 2 {
            // Measured bytes a day so far -> a budget of about 12 days; the writer restarts
            // with it (as a reconfigured daemon would).
            let stats = handle.stats.clone();
            compacted += stats.frames_compacted.load(Ordering::Relaxed);
            handle.shutdown();
            // The budget: today's size, plus 27 more days of fixes (never evicted), plus 8
            // more days of chunks: so the last ~11 days of frames fit and the rest must go.
            let conn = Connection::open(&db).unwrap();
            let used = chunks::used_bytes(&conn).unwrap();
            let fix_day = pages(&conn, &["fixes", "fixes_time", "fixes_address_time"]) / 3;
            let chunk_day = pages(&conn, &["frame_chunks", "frame_chunks_t_start"]) * 4 / 11;
            budget = used + 27 * fix_day + 8 * chunk_day;
            eprintln!("after 3 days: {used} bytes, fixes {fix_day} a day, chunks {chunk_day} a day; budget {budget}");
            handle = spawn(budget);
            sent_to_earlier = sent;
        }
        let stats = handle.stats.clone();
        max_size = max_size.max(stats.db_bytes.get() as u64);
        max_step = max_step.max(stats.max_step_s.get());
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
    compacted += stats.frames_compacted.load(Ordering::Relaxed);
    evicted += stats.frames_evicted.load(Ordering::Relaxed);
    let chunks_evicted = stats.chunks_evicted.load(Ordering::Relaxed);
    max_step = max_step.max(stats.max_step_s.get());
    assert_eq!(stats.compaction_errors.load(Ordering::Relaxed), 0, "no compaction step failed");
    let rows_left_old: i64 = Connection::open(&db).unwrap().query_row("SELECT count(*) FROM raw_frames WHERE rx_time < ?1", [T0 + f64::from(soak.days) * 86_400.0 - 2.0 * 86_400.0], |r| r.get(0)).unwrap();
    eprintln!("soak: rows older than 2 days left uncompacted: {rows_left_old}");
    let steps = stats.step_latency.read();
    let commits = stats.commit_latency.read();
    handle.shutdown();
    let write_time = started.elapsed();

    let conn = Connection::open(&db).unwrap();
    let used = chunks::used_bytes(&conn).unwrap();
    max_size = max_size.max(used);
    let ok: String = conn.query_row("PRAGMA integrity_check", [], |r| r.get(0)).unwrap();
    assert_eq!(ok, "ok");
    // Within the budget at the end; at most one day's bursts over it on the way (eviction
    // follows compaction, which follows the recent tier).
    assert!(used <= budget, "{used} > budget {budget}");
    assert!(chunks_evicted > 0, "30 days do not fit a 12-day budget");
    let rows: i64 = conn.query_row("SELECT count(*) FROM raw_frames", [], |r| r.get(0)).unwrap();
    let in_chunks: i64 = conn.query_row("SELECT coalesce(sum(count), 0) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    let (_, read, _) = query_text(&db, 0.0, 1e12);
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
    assert!(export_before.len() > 1000 && export_before == export_after, "the export changed with compaction");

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
        (&["raw_frames", "raw_frames_rx_time"][..], "SELECT max(rx_time) - min(rx_time) FROM raw_frames"),
        (&["frame_chunks", "frame_chunks_t_start"][..], "SELECT max(t_end) - min(t_start) FROM frame_chunks"),
        (&["fixes", "fixes_time", "fixes_address_time"][..], "SELECT max(time) - min(time) FROM fixes"),
    ] {
        let bytes = pages(&conn, names);
        let days = conn.query_row(span_sql, [], |r| r.get::<_, Option<f64>>(0)).unwrap().unwrap_or(0.0) / 86_400.0;
        eprintln!("soak: {:<14} {bytes:>10} bytes over {days:5.2} days of data = {:>9.0} bytes a day", names[0], bytes as f64 / days.max(1.0 / 24.0));
    }
    let fixes: i64 = conn.query_row("SELECT count(*) FROM fixes", [], |r| r.get(0)).unwrap();
    eprintln!("soak: a fix row takes {:.1} bytes (fixes + its two indexes, dbstat pages)", pages(&conn, &["fixes", "fixes_time", "fixes_address_time"]) as f64 / fixes as f64);
    eprintln!("soak: query of one compacted hour ({n} frames): {:.1} ms", latency.as_secs_f64() * 1e3);
}


/// Bytes a raw frame takes as a row (table + rx_time index, from dbstat) and in chunks, on
/// a copy of a database recorded by `trajaird run` (`TRAJAIRD_MEASURE_DB`; see the README,
/// issue 13, for the command that records one from the ulss7 capture).
#[test]
#[ignore = "needs TRAJAIRD_MEASURE_DB"]
fn measure_bytes_per_frame_rows_and_chunks() {
    let source = PathBuf::from(std::env::var("TRAJAIRD_MEASURE_DB").expect("TRAJAIRD_MEASURE_DB"));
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
    let bytes_of = |conn: &Connection, names: &[&str]| -> i64 {
        names.iter().map(|n| conn.query_row("SELECT coalesce(sum(pgsize), 0) FROM dbstat WHERE name = ?1", [n], |r| r.get::<_, i64>(0)).unwrap()).sum()
    };
    let row_bytes = bytes_of(&conn, &["raw_frames", "raw_frames_rx_time"]);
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
    conn.execute_batch("VACUUM").unwrap();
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
    println!("measure: rows     {row_bytes} bytes = {:.1} bytes a frame (raw_frames + its rx_time index, dbstat pages)", row_bytes as f64 / f);
    println!("measure: chunks   {chunk_bytes} bytes = {:.1} bytes a frame (frame_chunks + index, pages); payload {:.2} a frame", chunk_bytes as f64 / f, chunk_payload as f64 / f);
    println!("measure: {steps} chunks in {:.0} ms, longest step {:.1} ms", took.as_secs_f64() * 1e3, longest.as_secs_f64() * 1e3);
}
