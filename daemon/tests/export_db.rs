//! `trajaird export` end to end: a committed KBTP capture is decoded into a database with
//! the recorder's schema (the library's `store::schema` migrations), exported, and the processed scene file
//! must hold every row of the original TrajAir scene (x/y within 10 m, z within 25 ft) with
//! the METAR wind; the raw CSV must carry TrajAir's recorder columns.
use rusqlite::{params, Connection};
use std::collections::BTreeMap;
use std::process::Command;
use trajair_core::cpr::LatLon as CprLatLon;
use trajair_core::frame::{SiteGeometry, KM_PER_FT};
use trajair_core::framing::{BeastFramer, TICKS_PER_SECOND};
use trajair_core::metar::wind_runway_frame;
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::scene::parse_row;
use trajair_core::tracks::{AircraftTable, TrackerConfig};

const CAPTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/captures");
/// 2020-09-13T12:26:40Z: scene seconds are shifted onto a real date.
const EPOCH: f64 = 1_600_000_000.0;

/// The recorder's own migrations (the library's `store::schema`, every one), so this test
/// breaks if export and the recorder's schema drift apart.
fn apply_recorder_schema(conn: &mut Connection) {
    let found = trajaird::store::schema::migrate(conn).unwrap();
    assert_eq!(found, 0);
    let version: u32 = conn.pragma_query_value(None, "user_version", |r| r.get(0)).unwrap();
    assert_eq!(version, trajaird::store::schema::current_version());
    assert_eq!(version as usize, trajaird::store::schema::MIGRATIONS.len());
}

fn build_db(path: &std::path::Path) -> usize {
    build_db_shifted(path, 0.0)
}

/// As [`build_db`], every time `shift` seconds later.
fn build_db_shifted(path: &std::path::Path, shift: f64) -> usize {
    let mut conn = Connection::open(path).unwrap();
    apply_recorder_schema(&mut conn);
    let conn = conn.transaction().unwrap();
    let r = SiteGeometry::KBTP.receiver;
    let mut table: AircraftTable<64> =
        AircraftTable::new(TrackerConfig { receiver: Some(CprLatLon { lat: r.lat_deg, lon: r.lon_deg }), ..TrackerConfig::default() });
    let bytes = std::fs::read(format!("{CAPTURES}/7days1-test-40.beast")).unwrap();
    let mut fixes = Vec::new();
    BeastFramer::new().push(&bytes, |f| {
        let t = f.timestamp.unwrap() as f64 / TICKS_PER_SECOND as f64 + EPOCH + shift;
        if let Ok(m) = modes::decode(f.data, &DecodeOptions::default()) {
            if let Some(fix) = table.update_modes(&m, t) {
                fixes.push(fix);
            }
        }
    });
    let mut st = conn
        .prepare("INSERT INTO fixes (time, address, lat, lon, alt_baro_ft, gs_kt, track_deg, on_ground) VALUES (?1,?2,?3,?4,?5,?6,?7,?8)")
        .unwrap();
    for f in &fixes {
        st.execute(params![f.time_s, f.address, f.lat, f.lon, f.alt_baro_ft, f.gs_kt.map(f64::from), f.track_deg.map(f64::from), f.on_ground as i64])
            .unwrap();
    }
    conn.execute("INSERT INTO identities (time, address, callsign) VALUES (?1, 10561439, 'N12345')", params![EPOCH]).unwrap();
    for (t, raw) in [(EPOCH + 40_000.0, "KBTP 132353Z AUTO 26012KT 10SM CLR 04/M03 A3012"), (EPOCH + 43_600.0, "KBTP 140053Z AUTO VRB03KT 10SM CLR")] {
        conn.execute("INSERT INTO metar (fetch_time, station, raw, parse_ok) VALUES (?1, 'KBTP', ?2, 1)", params![t, raw]).unwrap();
    }
    drop(st);
    conn.commit().unwrap();
    fixes.len()
}

#[test]
fn exported_scene_holds_every_original_row_with_the_metar_wind() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajair-export");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let db = dir.join("rec.sqlite");
    let n_fixes = build_db(&db);
    let out = dir.join("dataset");
    let o = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["export", "--db", db.to_str().unwrap(), "--from", "2020-09-13T00:00:00Z", "--to", "2020-09-15T00:00:00Z", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["scenes"], serde_json::json!([1]));

    // Raw CSV: the recorder's header, one row per airborne fix, decimal IDs, the tail.
    let raw = std::fs::read_to_string(out.join("raw_data/09-13-20_adsb/1.csv")).unwrap();
    let mut lines = raw.lines();
    assert_eq!(lines.next(), Some("ID,Time,Date,Altitude,Speed,Heading,Lat,Lon,Age,Range,Bearing,Tail,AltisGNSS"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), n_fixes);
    assert!(rows.iter().all(|r| r.len() == 13 && r[12] == "False"));
    assert!(rows.iter().all(|r| r[3].parse::<i32>().is_ok()), "Altitude must be an integer for int()");
    assert!(rows.iter().all(|r| r[9].parse::<f64>().unwrap() < 5.01));
    let first = &rows[0];
    assert_eq!(first[2], "09/13/2020", "EPOCH + 40240 s is 23:37:20 on 13 September");
    assert!(first[1].starts_with("23:37:20."), "{}", first[1]);
    assert!(rows.iter().any(|r| r[0] == "10561439" && r[11] == "N12345"));

    // Processed: every original row, shifted to frames counted from the file's first second.
    let scene: Vec<_> = std::fs::read_to_string(format!("{CAPTURES}/7days1-test-40.txt")).unwrap().lines().map(|l| parse_row(l).unwrap()).collect();
    let text = std::fs::read_to_string(out.join("processed_data/1.txt")).unwrap();
    assert!(text.ends_with("\r\n") && text.lines().all(|l| !l.contains(',')));
    let exported: BTreeMap<(u32, i64), _> = text.lines().map(|l| parse_row(l).unwrap()).map(|r| ((r.id, r.frame), r)).collect();
    let first_frame = scene.iter().map(|r| r.frame).min().unwrap();
    let (wx, wy) = wind_runway_frame(260.0, 12.0 * 0.51444, 71.906);
    for row in &scene {
        let e = exported.get(&(row.id, row.frame - first_frame)).unwrap_or_else(|| panic!("{row:?} missing"));
        assert!((e.x_km - row.x_km).hypot(e.y_km - row.y_km) * 1000.0 <= 10.0, "{row:?} vs {e:?}");
        assert!((e.z_km - row.z_km).abs() / KM_PER_FT <= 25.0);
        assert!((e.wind_x - wx).abs() < 1e-3 && (e.wind_y - wy).abs() < 1e-3, "{e:?}");
    }
    assert_eq!(exported.len(), scene.len(), "no extra rows: the scene's tracks have no gaps");
}

/// A fresh scratch directory of this test binary.
fn fresh_dir(tag: &str) -> std::path::PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(tag);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `trajaird export` of everything in `db` into `out` (it must succeed): its stdout summary.
fn export_everything(db: &std::path::Path, out: &std::path::Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["export", "--db", db.to_str().unwrap(), "--from", "0", "--to", "2000000000", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The raw folder names under `out`, sorted.
fn raw_folders(out: &std::path::Path) -> Vec<String> {
    let mut folders: Vec<String> = std::fs::read_dir(out.join("raw_data")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    folders.sort();
    folders
}

/// The raw folders are named by the data's own days: `--from 0` does not give `01-01-70`,
/// and data across midnight lands in two folders, each row under its own Date.
#[test]
fn raw_folders_are_the_days_of_the_data() {
    let dir = fresh_dir("trajair-export-days");
    let db = dir.join("rec.sqlite");
    // Scene second 40,240 is 23:37:20; 20 minutes later the data runs across midnight.
    let n_fixes = build_db_shifted(&db, 1200.0);
    let out = dir.join("dataset");
    let summary = export_everything(&db, &out);
    assert_eq!(raw_folders(&out), ["09-13-20_adsb", "09-14-20_adsb"]);
    assert_eq!(summary["raw_csvs"].as_array().unwrap().len(), 2);
    let mut rows = 0;
    for (folder, date) in [("09-13-20_adsb", "09/13/2020"), ("09-14-20_adsb", "09/14/2020")] {
        let raw = std::fs::read_to_string(out.join("raw_data").join(folder).join("1.csv")).unwrap();
        let lines: Vec<&str> = raw.lines().skip(1).collect();
        assert!(!lines.is_empty(), "{folder}");
        assert!(lines.iter().all(|l| l.split(',').nth(2) == Some(date)), "{folder}: a row of another day");
        rows += lines.len();
    }
    assert_eq!(rows, n_fixes, "every airborne fix in exactly one folder");
}

/// Export reads a long range a UTC day at a time (so a season's fixes are never in memory
/// at once), over the days `Reader::fix_time_extent` bounds: the days' reads put together
/// are the one read of the whole range, and the days between two bursts of data are skipped.
#[test]
fn a_long_range_is_read_a_day_at_a_time_and_equals_one_read() {
    let dir = fresh_dir("trajair-export-day-windows");
    let db = dir.join("rec.sqlite");
    // Two bursts, each across a midnight, three days apart: 09-13/14 and 09-16/17 of 2020.
    let n_fixes = build_db_shifted(&db, 1200.0);
    {
        let second = dir.join("second.sqlite");
        build_db_shifted(&second, 1200.0 + 3.0 * 86_400.0);
        let conn = Connection::open(&db).unwrap();
        conn.execute("ATTACH ?1 AS b", [second.to_str().unwrap()]).unwrap();
        conn.execute_batch("INSERT INTO fixes (time, address, lat, lon, alt_baro_ft, gs_kt, track_deg, on_ground) SELECT time, address, lat, lon, alt_baro_ft, gs_kt, track_deg, on_ground FROM b.fixes ORDER BY id").unwrap();
    }
    let reader = trajaird::store::read::Reader::open(&db, 1, "recorded data").unwrap();
    let whole = reader.fixes_between(0.0, 2e9).unwrap();
    assert_eq!(whole.len(), 2 * n_fixes);
    let (lo, hi) = reader.fix_time_extent(0.0, 2e9).unwrap().expect("fixes there");
    assert!(lo <= whole[0].time && hi >= whole.last().unwrap().time);
    assert!(reader.fix_time_extent(0.0, 1e9).unwrap().is_none(), "no fix before 2001");
    let mut by_day = Vec::new();
    let mut day = (lo / 86_400.0).floor() * 86_400.0;
    let mut empty_days = 0;
    while day <= hi {
        let part = reader.fixes_between(day, day + 86_400.0).unwrap();
        empty_days += usize::from(part.is_empty());
        by_day.extend(part);
        day += 86_400.0;
    }
    assert_eq!(empty_days, 1, "09-15 has no data");
    assert!(by_day.len() == whole.len() && by_day.iter().zip(&whole).all(|(a, b)| a.time == b.time && a.address == b.address && a.lat == b.lat));
    let out = dir.join("dataset");
    let summary = export_everything(&db, &out);
    let folders = raw_folders(&out);
    assert_eq!(folders, ["09-13-20_adsb", "09-14-20_adsb", "09-16-20_adsb", "09-17-20_adsb"]);
    let rows: usize = folders.iter().map(|f| std::fs::read_to_string(out.join("raw_data").join(f).join("1.csv")).unwrap().lines().count() - 1).sum();
    assert_eq!(rows, 2 * n_fixes, "every airborne fix in exactly one folder");
    assert!(summary["scenes"].as_array().unwrap().len() >= 2, "a scene for each burst at least");
}

#[test]
fn bad_arguments_and_databases_are_clear_errors() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajair-export-bad");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let empty = dir.join("empty.sqlite");
    Connection::open(&empty).unwrap().execute_batch("CREATE TABLE x (a);").unwrap();
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_trajaird")).args(args).output().unwrap();
    let o = run(&["export", "--db", empty.to_str().unwrap(), "--from", "0", "--to", "10", "--out", dir.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a trajaird recorder database"));
    let o = run(&["export", "--db", empty.to_str().unwrap(), "--from", "10", "--to", "5", "--out", dir.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("must be after"));
    let o = run(&["export", "--db", "/nonexistent/x.sqlite", "--from", "0", "--to", "5", "--out", dir.to_str().unwrap()]);
    assert!(!o.status.success());
}
