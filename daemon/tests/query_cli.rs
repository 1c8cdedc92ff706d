//! `trajaird query` end to end on a database with the recorder's schema (the library's
//! migrations) and known rows: every table, both output formats, the time range's bounds,
//! one aircraft by hex (frames by their decoded address), and clear errors.
use rusqlite::{params, Connection};
use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_trajaird");
/// pyModeS's classic DF17 8D4840D6202CC371C32CE0576098 (address 4840d6).
const DF17: &str = "8d4840d6202cc371c32ce0576098";

fn build(dir: &Path) -> PathBuf {
    let db = dir.join("q.sqlite");
    let _ = std::fs::remove_file(&db);
    let mut conn = Connection::open(&db).unwrap();
    trajaird::store::schema::migrate(&mut conn).unwrap();
    let df17: Vec<u8> = (0..DF17.len()).step_by(2).map(|i| u8::from_str_radix(&DF17[i..i + 2], 16).unwrap()).collect();
    for k in 0..100 {
        let t = 1000.0 + k as f64;
        conn.execute("INSERT INTO raw_frames (rx_time, format, kind, device_ticks, signal, bytes) VALUES (?1, 0, 2, ?2, 200, ?3)", params![t, k * 12_000_000, df17]).unwrap();
        conn.execute("INSERT INTO raw_frames (rx_time, format, kind, bytes) VALUES (?1, 0, 0, x'1234')", params![t + 0.5]).unwrap();
        for (address, non_icao) in [(0x4840d6u32, 0), (0xabcdef, 1)] {
            conn.execute(
                "INSERT INTO fixes (time, address, address_type, lat, lon, alt_baro_ft, gs_kt, on_ground, source_kind) VALUES (?1, ?2, ?3, 40.78, -79.95, ?4, 90.5, 0, 2)",
                params![t, address, non_icao, 2000 + k],
            )
            .unwrap();
        }
        let points: Vec<u8> = (0..2 * 12 * 3).flat_map(|i| (i as f32 * 0.5).to_le_bytes()).collect();
        conn.execute(
            "INSERT INTO predictions (t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points) VALUES (?1, ?2, 1, 'm', 7, 2, 1.5, -2.0, 'fresh', 60.0, ?3)",
            params![t, 0x4840d6u32, points],
        )
        .unwrap();
    }
    conn.execute("INSERT INTO metar (fetch_time, station, raw, parse_ok) VALUES (1050.0, 'KBTP', 'KBTP 151953Z 27012G20KT, odd \"text\"', 1)", []).unwrap();
    conn.execute("INSERT INTO prediction_scores (t0, model_id, seed, agents, agents_scored, ade_km, fde_km) VALUES (1010.0, 'm', 7, 1, 1, 0.25, 0.5)", []).unwrap();
    conn.execute("INSERT INTO identities (time, address, callsign, category, squawk) VALUES (1020.0, ?1, 'N123AB', 'A1', '1200')", [0x4840d6u32]).unwrap();
    conn.execute("INSERT INTO identities (time, address, callsign) VALUES (1030.0, ?1, NULL)", [0xabcdefu32 | trajair_core::tracks::NON_ICAO_FLAG]).unwrap();
    db
}

fn query(db: &Path, args: &[&str]) -> (bool, String, String) {
    let o = Command::new(BIN).args(["query", "--db"]).arg(db).args(args).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn jsonl(text: &str) -> Vec<serde_json::Value> {
    text.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn scratch(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("query-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_table_in_range_and_by_aircraft() {
    let db = build(&scratch("tables"));
    // Fixes: [1010, 1020) of both aircraft, in stored order, hex as tar1090 writes it.
    let (ok, out, err) = query(&db, &["--from", "1010", "--to", "1020"]);
    assert!(ok, "{err}");
    let rows = jsonl(&out);
    assert_eq!(rows.len(), 20);
    assert_eq!(rows[0]["time"], 1010.0);
    assert_eq!(rows[0]["hex"], "4840d6");
    assert_eq!(rows[1]["hex"], "~abcdef");
    assert_eq!(rows[0]["alt_baro_ft"], 2010);
    assert_eq!(rows[0]["source_kind"], "mode_s_long");
    assert_eq!(rows.last().unwrap()["time"], 1019.0, "--to is exclusive");
    // One aircraft, non-ICAO by its ~ hex.
    let (_, out, _) = query(&db, &["--from", "0", "--to", "5000", "--hex", "~abcdef"]);
    let rows = jsonl(&out);
    assert_eq!(rows.len(), 100);
    assert!(rows.iter().all(|r| r["hex"] == "~abcdef"));
    // Frames: the Mode S frame by its decoded address; Mode A/C has none to match.
    let (_, out, _) = query(&db, &["--what", "frames", "--from", "1000", "--to", "1002"]);
    let rows = jsonl(&out);
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0]["kind"], "mode_s_long");
    assert_eq!(rows[0]["format"], "beast");
    assert_eq!(rows[0]["bytes"], DF17);
    assert_eq!(rows[1]["kind"], "mode_ac");
    let (_, out, _) = query(&db, &["--what", "frames", "--from", "0", "--to", "5000", "--hex", "4840d6"]);
    assert_eq!(jsonl(&out).len(), 100);
    let (_, out, _) = query(&db, &["--what", "frames", "--from", "0", "--to", "5000", "--hex", "abcdef"]);
    assert_eq!(out, "", "no frame of another aircraft");
    // Predictions: points decoded to [sample][12][x, y, z].
    let (_, out, _) = query(&db, &["--what", "predictions", "--from", "1099", "--to", "1100"]);
    let rows = jsonl(&out);
    assert_eq!(rows.len(), 1);
    let p = &rows[0]["points"];
    assert_eq!(p.as_array().unwrap().len(), 2);
    assert_eq!(p[0].as_array().unwrap().len(), 12);
    assert_eq!(p[1][11], serde_json::json!([34.5, 35.0, 35.5]));
    assert_eq!(rows[0]["wind_status"], "fresh");
    // METAR as CSV: a header, RFC 4180 quoting of the comma and the quotes.
    let (_, out, _) = query(&db, &["--what", "metar", "--from", "0", "--to", "5000", "--format", "csv"]);
    let mut lines = out.lines();
    assert_eq!(lines.next().unwrap(), "fetch_time,station,raw,parse_ok,parse_error,obs_time,wind_dir_deg,wind_speed_kt,wind_gust_kt,wind_variable");
    assert_eq!(lines.next().unwrap(), "1050.0,KBTP,\"KBTP 151953Z 27012G20KT, odd \"\"text\"\"\",1,,,,,,");
    assert_eq!(lines.next(), None);
    // Scores (per scene: no address) and identities (by hex, `~` for non-ICAO).
    let (ok, out, err) = query(&db, &["--what", "scores", "--from", "1000", "--to", "1011", "--hex", "4840d6"]);
    assert!(ok, "{err}");
    assert_eq!(jsonl(&out), vec![serde_json::json!({"t0": 1010.0, "model_id": "m", "seed": 7, "agents": 1, "agents_scored": 1, "ade_km": 0.25, "fde_km": 0.5})]);
    let (_, out, _) = query(&db, &["--what", "identities", "--from", "0", "--to", "5000"]);
    let rows = jsonl(&out);
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["hex"], "4840d6");
    assert_eq!(rows[0]["callsign"], "N123AB");
    assert_eq!(rows[1]["hex"], "~abcdef");
    assert_eq!(rows[1]["callsign"], serde_json::Value::Null);
    let (_, out, _) = query(&db, &["--what", "identities", "--from", "0", "--to", "5000", "--hex", "~abcdef"]);
    assert_eq!(jsonl(&out).len(), 1);
    // CSV of fixes: as many lines as JSON rows, plus the header.
    let (_, csv, _) = query(&db, &["--from", "0", "--to", "5000", "--format", "csv"]);
    assert_eq!(csv.lines().count(), 201);
}

#[test]
fn bad_arguments_are_clear_errors() {
    let dir = scratch("bad");
    let db = build(&dir);
    for (args, message) in [
        (vec!["--from", "10", "--to", "5"], "must be after"),
        (vec!["--from", "0", "--to", "5", "--hex", "xyz"], "is not an address"),
        (vec!["--from", "0", "--to", "5", "--hex", "1234567"], "is not an address"),
        (vec!["--from", "yesterday", "--to", "5"], "yesterday"),
    ] {
        let (ok, _, err) = query(&db, &args);
        assert!(!ok && err.contains(message) && !err.contains("panicked"), "{args:?}: {err}");
    }
    let not_db = dir.join("not.sqlite");
    std::fs::write(&not_db, b"hello").unwrap();
    let (ok, _, err) = query(&not_db, &["--from", "0", "--to", "5"]);
    assert!(!ok && !err.contains("panicked"), "{err}");
}

/// The frames' JSON lines come from two threads (one reads, one formats, in batches of
/// 4,096): over several batches, with nulls, reals and blobs of every length, each line is
/// the object of the record `Reader::query` gives, in the same order; and a reader that
/// closes the pipe early ends the query cleanly.
#[test]
fn frames_lines_over_many_batches_equal_the_records() {
    let dir = scratch("batches");
    let db = dir.join("b.sqlite");
    let mut conn = Connection::open(&db).unwrap();
    trajaird::store::schema::migrate(&mut conn).unwrap();
    let tx = conn.transaction().unwrap();
    let n = 10_000u32;
    for k in 0..n {
        let bytes: Vec<u8> = (0..(k % 40)).map(|i| (i * 37 + k) as u8).collect();
        let rssi = if k % 3 == 0 { None } else { Some(-f64::from(k % 50) * 0.37) };
        let ticks = if k % 5 == 0 { None } else { Some(i64::from(k) * 1_000_003) };
        tx.execute(
            "INSERT INTO raw_frames (rx_time, format, kind, device_ticks, signal, rssi, bytes) VALUES (?1, 0, ?2, ?3, ?4, ?5, ?6)",
            params![2000.0 + f64::from(k) * 0.013, i64::from(k % 3), ticks, i64::from(k % 256), rssi, bytes],
        )
        .unwrap();
    }
    tx.commit().unwrap();
    drop(conn);
    let (ok, out, err) = query(&db, &["--what", "frames", "--from", "0", "--to", "1e6"]);
    assert!(ok, "{err}");
    let reader = trajaird::store::read::Reader::open(&db, 1, "frames").unwrap();
    let names = trajaird::store::query::columns(trajaird::store::query::QueryTable::Frames);
    let mut want = String::new();
    let q = trajaird::store::query::Query { table: trajaird::store::query::QueryTable::Frames, from: 0.0, to: 1e6, address: None };
    let count = reader
        .query(&q, |r| {
            let object: serde_json::Map<String, serde_json::Value> = names.iter().map(|n| n.to_string()).zip(r.iter().cloned()).collect();
            want.push_str(&serde_json::to_string(&object).unwrap());
            want.push('\n');
            Ok(())
        })
        .unwrap();
    assert_eq!(count, u64::from(n));
    assert_eq!(out.lines().count(), n as usize);
    assert!(out == want, "the two-thread lines differ from the records");
    // `| head -1`: the query stops at the closed pipe and still exits 0.
    let mut child = Command::new(BIN)
        .args(["query", "--db"])
        .arg(&db)
        .args(["--what", "frames", "--from", "0", "--to", "1e6"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = [0u8; 16];
    std::io::Read::read_exact(child.stdout.as_mut().unwrap(), &mut first).unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    let _ = std::fs::remove_dir_all(&dir);
}
