//! `trajaird archive` end to end (issue 13, "past one box"): two recorder databases of two
//! sites (KBTP and KAGC), each with every table filled around one UTC day and its frames
//! half compacted into chunks (both storage tiers), archived into one folder; DuckDB (from
//! PyPI, `tests/duckdb/.venv`, made by `.ci/install.d/25-duckdb.sh`) then reads both sites'
//! Parquet files as they are, and what it reads must equal `trajaird query` on each
//! database: every row of every table, the README's hourly query and a join of predictions
//! with their scores; Apache Spark (PySpark from PyPI, `tests/spark/.venv`,
//! `.ci/install.d/26-spark.sh`) reads what DuckDB reads. The same day with every frame still a row archives to the same
//! bytes. A day without data gives zero-row files; bad arguments give clear errors and
//! write nothing.
mod test_frames;

use rusqlite::{params, Connection};
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

use trajaird::site::SiteDescription;
use trajaird::store::chunks;
use trajaird::store::query::{columns, QueryTable};

const BIN: &str = env!("CARGO_BIN_EXE_trajaird");
const DAY: &str = "2026-12-17";
/// 2026-12-17T00:00:00Z.
const D0: f64 = 1_797_465_600.0;
const TABLES: [&str; 6] = ["frames", "fixes", "predictions", "scores", "metar", "identities"];

fn table(name: &str) -> QueryTable {
    match name {
        "frames" => QueryTable::Frames,
        "fixes" => QueryTable::Fixes,
        "predictions" => QueryTable::Predictions,
        "scores" => QueryTable::Scores,
        "metar" => QueryTable::Metar,
        _ => QueryTable::Identities,
    }
}

fn scratch(tag: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("archive-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A Python that can import `module`: the one `var` names, else `tests/<venv>/.venv`.
/// Missing (or, for Spark, no Java) is a failure with what to run, never a silent skip.
fn test_python(var: &str, venv: &str, module: &str, install: &str, needs_java: bool) -> PathBuf {
    let python = std::env::var_os(var)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../tests/{venv}/.venv/bin/python")));
    let ok = Command::new(&python).args(["-c", &format!("import {module}")]).output().is_ok_and(|o| o.status.success());
    let java = !needs_java || Command::new("java").arg("-version").output().is_ok_and(|o| o.status.success());
    assert!(ok && java, "{module} for Python ({}){} is missing: run `bash .ci/install.d/{install}` (it makes tests/{venv}/.venv from PyPI) or set {var}", python.display(), if needs_java { " or Java" } else { "" });
    python
}

/// What `script` (a reader of an archive folder, beside this file) prints, as JSON.
fn read_archive(python: PathBuf, script: &str, archive: &Path) -> Value {
    let o = Command::new(python).arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join(script)).arg(archive).output().unwrap();
    assert!(o.status.success(), "{script}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn duckdb(archive: &Path) -> Value {
    read_archive(test_python("TRAJAIRD_DUCKDB_PYTHON", "duckdb", "duckdb", "25-duckdb.sh", false), "archive_duckdb.py", archive)
}

/// Spark (PySpark, local mode) needs Java too (`.ci/install.d/26-spark.sh` installs both).
fn spark(archive: &Path) -> Value {
    read_archive(test_python("TRAJAIRD_SPARK_PYTHON", "spark", "pyspark", "26-spark.sh", true), "archive_spark.py", archive)
}

struct Shape {
    site: &'static str,
    /// Hours of the day with traffic.
    hours: &'static [u32],
    frames_per_hour: u64,
    fixes_per_hour: u32,
    /// Address base of the site's aircraft.
    base: u32,
    /// Whether the frames before noon are compacted into chunks.
    compact: bool,
}

const KBTP: Shape = Shape { site: "KBTP", hours: &[0, 3, 7, 12, 13, 23], frames_per_hour: 700, fixes_per_hour: 25, base: 0xa1_0000, compact: true };
const KAGC: Shape = Shape { site: "KAGC", hours: &[1, 7, 8, 22], frames_per_hour: 900, fixes_per_hour: 31, base: 0xa2_0000, compact: true };

/// A recorder database of one site: rows of every table on the day, a few just before and
/// after it, and the frames before noon compacted into chunks.
fn build(dir: &Path, s: &Shape, with_site: bool) -> PathBuf {
    let db = dir.join(format!("{}.sqlite", s.site));
    let _ = std::fs::remove_file(&db);
    let mut conn = Connection::open(&db).unwrap();
    trajaird::store::schema::migrate(&mut conn).unwrap();
    let tx = conn.transaction().unwrap();
    if with_site {
        let d = SiteDescription { airport: s.site.into(), ..SiteDescription::kbtp() };
        tx.execute("INSERT INTO sites (since, description) VALUES (?1, ?2)", params![D0 - 3.0 * 86_400.0, serde_json::to_string(&d).unwrap()]).unwrap();
    }
    // Frames in time order (the live writer's ids follow time), with the day's edges.
    let mut times: Vec<f64> = vec![D0 - 0.5, D0];
    for &h in s.hours {
        times.extend((0..s.frames_per_hour).map(|i| D0 + f64::from(h) * 3600.0 + i as f64 * 3000.0 / s.frames_per_hour as f64 + 0.123_456));
    }
    times.extend([D0 + 86_400.0, D0 + 86_430.0]);
    for (i, t) in times.iter().enumerate() {
        let i = i as u64;
        let address = s.base + (i % 5) as u32;
        match i % 4 {
            0 => tx.execute("INSERT INTO raw_frames (rx_time, format, kind, device_ticks, signal, bytes) VALUES (?1, 0, 2, ?2, ?3, ?4)", params![t, (i * 12_000) as i64, (i * 7 % 256) as i64, test_frames::mode_s(true, address, i)]),
            1 => tx.execute("INSERT INTO raw_frames (rx_time, format, kind, device_ticks, signal, bytes) VALUES (?1, 0, 1, ?2, ?3, ?4)", params![t, (i * 12_000) as i64, (i * 3 % 256) as i64, test_frames::mode_s(false, address, i)]),
            2 => tx.execute("INSERT INTO raw_frames (rx_time, format, kind, bytes) VALUES (?1, 0, 0, ?2)", params![t, vec![0x20 | (i % 8) as u8, (i % 256) as u8]]),
            _ => {
                let mut uat = vec![0x08, (address >> 16) as u8, (address >> 8) as u8, address as u8];
                uat.resize(18, (i % 251) as u8);
                tx.execute("INSERT INTO raw_frames (rx_time, format, kind, rssi, rs_errors, bytes) VALUES (?1, 2, 3, ?2, ?3, ?4)", params![t, -20.5 - (i % 10) as f64, (i % 3) as i64, uat])
            }
        }
        .unwrap();
    }
    // Fixes of three aircraft (the third non-ICAO), some optional fields NULL.
    let mut fix_times: Vec<f64> = vec![D0 - 10.0, D0 + 86_400.0];
    for &h in s.hours {
        fix_times.extend((0..s.fixes_per_hour).map(|m| D0 + f64::from(h) * 3600.0 + f64::from(m) * 60.0 + 0.25));
    }
    for (k, t) in fix_times.iter().enumerate() {
        for a in 0..3u32 {
            let alt_geom = if k % 3 == 0 { None } else { Some(2100 + k as i64) };
            tx.execute(
                "INSERT INTO fixes (time, address, address_type, lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, source_kind) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, 2)",
                params![t + f64::from(a), s.base + a, i64::from(a == 2), 40.7776 + k as f64 * 1e-4, -79.9496 - f64::from(a) * 1e-3, 2000 + k as i64, alt_geom, 90.5 + f64::from(a), 263.25, if a == 1 { None } else { Some(-500i64) }, i64::from(k % 7 == 0)],
            )
            .unwrap();
        }
    }
    // Identities: one per aircraft on the day, one without a callsign, one the day before.
    for a in 0..3u32 {
        let callsign = if a == 1 { None } else { Some(format!("N{}{a}AB", s.site.len())) };
        let address = (s.base + a) | if a == 2 { trajair_core::tracks::NON_ICAO_FLAG } else { 0 };
        tx.execute("INSERT INTO identities (time, address, callsign, category, squawk) VALUES (?1, ?2, ?3, 'A1', '1200')", params![D0 + f64::from(s.hours[0]) * 3600.0 + f64::from(a), address, callsign]).unwrap();
    }
    tx.execute("INSERT INTO identities (time, address, callsign) VALUES (?1, ?2, 'OLD')", params![D0 - 10.0, s.base]).unwrap();
    // Predictions: scenes every 30 s in the first three hours, two agents each; every fourth
    // scene unscored; one scene of another model; one the day after.
    let mut scenes: Vec<(f64, &str)> = Vec::new();
    for &h in &s.hours[..3] {
        scenes.extend((0..20).map(|i| (D0 + f64::from(h) * 3600.0 + f64::from(i) * 30.0 + 0.5, "m4-all")));
    }
    scenes.push((D0 + f64::from(s.hours[1]) * 3600.0 + 7.0, "paper-7days1"));
    scenes.push((D0 + 86_400.0 + 1.0, "m4-all"));
    for (n, (t0, model)) in scenes.iter().enumerate() {
        let seed = 1000 + n as i64;
        for a in 0..2u32 {
            let points: Vec<u8> = (0..5 * 12 * 3).flat_map(|i| ((i as f32) * 0.125 - n as f32 + a as f32 * 0.5).to_le_bytes()).collect();
            let (status, age) = if n % 5 == 0 { ("missing", None) } else { ("fresh", Some(120.0 + n as f64)) };
            tx.execute(
                "INSERT INTO predictions (t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points) VALUES (?1, ?2, 2, ?3, ?4, 5, ?5, -2.25, ?6, ?7, ?8)",
                params![t0, s.base + a, model, seed, 1.5 + n as f64 * 0.01, status, age, points],
            )
            .unwrap();
        }
        if n % 4 != 3 {
            tx.execute(
                "INSERT INTO prediction_scores (t0, model_id, seed, agents, agents_scored, ade_km, fde_km) VALUES (?1, ?2, ?3, 2, ?4, ?5, ?6)",
                params![t0, model, seed, 2 - (n % 2) as i64, 0.3 + n as f64 * 0.001, 0.7 + n as f64 * 0.002],
            )
            .unwrap();
        }
    }
    // METAR: one an hour with traffic, one that did not parse (text with a comma and quotes).
    for &h in s.hours {
        let t = D0 + f64::from(h) * 3600.0 + 53.0 * 60.0;
        tx.execute(
            "INSERT INTO metar (fetch_time, station, raw, parse_ok, obs_time, wind_dir_deg, wind_speed_kt, wind_gust_kt, wind_variable) VALUES (?1, ?2, ?3, 1, ?4, 270, 12, NULL, 0)",
            params![t + 30.0, s.site, format!("{} 17{h:02}53Z 27012KT 10SM CLR 05/M03 A3012", s.site), t],
        )
        .unwrap();
    }
    tx.execute("INSERT INTO metar (fetch_time, station, raw, parse_ok, parse_error) VALUES (?1, ?2, 'garbled, \"text\"', 0, 'no wind group')", params![D0 + 600.0, s.site]).unwrap();
    tx.commit().unwrap();
    if !s.compact {
        return db;
    }
    // The frames before noon go to chunks (compacted tier); the rest stay rows.
    while chunks::compact_step(&mut conn, D0 + 12.0 * 3600.0).unwrap().is_some() {}
    let chunked: i64 = conn.query_row("SELECT coalesce(sum(count), 0) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    let rows: i64 = conn.query_row("SELECT count(*) FROM raw_frames WHERE rx_time >= ?1 AND rx_time < ?2", [D0, D0 + 86_400.0], |r| r.get(0)).unwrap();
    assert!(chunked > 500 && rows > 500, "both tiers hold frames of the day ({chunked} in chunks, {rows} rows)");
    db
}

fn run(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(BIN).args(args).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned())
}

fn archive(db: &Path, day: &str, out: &Path, extra: &[&str]) -> Vec<Value> {
    let mut args = vec!["archive", "--db", db.to_str().unwrap(), "--day", day, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let (ok, stdout, stderr) = run(&args);
    assert!(ok, "archive {}: {stderr}", db.display());
    stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// `trajaird query` of the day, one table, as JSON objects in the columns' order.
fn query(db: &Path, table: &str) -> Vec<serde_json::Map<String, Value>> {
    let (from, to) = (format!("{D0}"), format!("{}", D0 + 86_400.0));
    let (ok, out, err) = run(&["query", "--db", db.to_str().unwrap(), "--from", &from, "--to", &to, "--what", table]);
    assert!(ok, "query {table}: {err}");
    out.lines().map(|l| serde_json::from_str(l).unwrap()).collect()
}

fn micros(t: &Value) -> i64 {
    (t.as_f64().unwrap() * 1e6).round() as i64
}

fn flatten(v: &Value, out: &mut Vec<Value>) {
    match v {
        Value::Array(a) => a.iter().for_each(|x| flatten(x, out)),
        other => out.push(other.clone()),
    }
}

/// A query row as the archive should give it back through DuckDB: site first, then the
/// query's columns in order, times as microseconds, points flattened, and the hive
/// partition's date last.
fn expected_row(site: &str, table_name: &str, row: &serde_json::Map<String, Value>) -> Vec<Value> {
    let mut out = vec![json!(site)];
    for name in columns(table(table_name)) {
        let v = &row[*name];
        out.push(match (*name, v) {
            (_, Value::Null) => Value::Null,
            ("rx_time" | "time" | "t0" | "fetch_time" | "obs_time", t) => json!(micros(t)),
            ("points", p) => {
                let mut flat = Vec::new();
                flatten(p, &mut flat);
                Value::Array(flat)
            }
            // the query's flag is JSON true/false, the archive's an INT64 0/1
            ("has_samples", Value::Bool(b)) => json!(i64::from(*b)),
            _ => v.clone(),
        });
    }
    out.push(json!(DAY));
    out
}

#[test]
fn two_sites_archived_and_read_by_duckdb_equal_trajaird_query() {
    let dir = scratch("two-sites");
    let archive_dir = dir.join("archive");
    let sites = [(&KBTP, build(&dir, &KBTP, true)), (&KAGC, build(&dir, &KAGC, true))];
    let mut written: HashMap<(String, String), u64> = HashMap::new();
    let mut archive_bytes: HashMap<&str, u64> = HashMap::new();
    for (shape, db) in &sites {
        let files = archive(db, DAY, &archive_dir, &[]);
        assert_eq!(files.len(), TABLES.len(), "one file a table: {files:?}");
        for f in &files {
            assert_eq!(f["site"], shape.site);
            assert_eq!(f["date"], DAY);
            let path = PathBuf::from(f["path"].as_str().unwrap());
            assert_eq!(path, archive_dir.join(f["table"].as_str().unwrap()).join(format!("site={}", shape.site)).join(format!("date={DAY}")).join("part-0.parquet"));
            assert_eq!(std::fs::metadata(&path).unwrap().len(), f["bytes"].as_u64().unwrap());
            written.insert((shape.site.to_string(), f["table"].as_str().unwrap().to_string()), f["rows"].as_u64().unwrap());
            *archive_bytes.entry(shape.site).or_default() += f["bytes"].as_u64().unwrap();
        }
    }
    // Nothing half written is left behind.
    let partial = walk(&archive_dir).into_iter().filter(|p| !p.to_string_lossy().ends_with("part-0.parquet")).collect::<Vec<_>>();
    assert!(partial.is_empty(), "{partial:?}");

    let duck = duckdb(&archive_dir);
    let mut queried: HashMap<(&str, &str), Vec<serde_json::Map<String, Value>>> = HashMap::new();
    for (shape, db) in &sites {
        for table in TABLES {
            queried.insert((shape.site, table), query(db, table));
        }
    }
    // Every table: DuckDB's columns are site, the query's columns, the partition's date;
    // its rows are the query's, row for row, for both sites.
    for table in TABLES {
        let schema: Vec<String> = duck["schemas"][table].as_array().unwrap().iter().map(|c| c[0].as_str().unwrap().to_string()).collect();
        let mut want: Vec<String> = vec!["site".into()];
        want.extend(columns(self::table(table)).iter().map(|c| c.to_string()));
        want.push("date".into());
        assert_eq!(schema, want, "{table}: columns");
        let rows = duck["tables"][table].as_array().unwrap();
        // Sites in DuckDB's order (by site): KAGC then KBTP.
        let mut expected: Vec<Vec<Value>> = Vec::new();
        for site in [KAGC.site, KBTP.site] {
            let q = &queried[&(site, table)];
            assert!(!q.is_empty(), "{site} {table}: the test data has rows");
            assert_eq!(written[&(site.to_string(), table.to_string())], q.len() as u64, "{site} {table}: archive's row count = query's");
            expected.extend(q.iter().map(|r| expected_row(site, table, r)));
        }
        assert_eq!(rows.len(), expected.len(), "{table}: DuckDB's row count = the two queries'");
        for (i, (got, want)) in rows.iter().zip(&expected).enumerate() {
            assert!(got.as_array().unwrap() == want, "{table} row {i}:\n duckdb {got}\n query  {}", Value::Array(want.clone()));
        }
    }
    // Types as DuckDB sees them: timestamps with time zone (UTC), blobs, lists of floats.
    let types: BTreeMap<String, String> = TABLES
        .iter()
        .flat_map(|t| duck["schemas"][*t].as_array().unwrap().iter().map(move |c| (format!("{t}.{}", c[0].as_str().unwrap()), c[1].as_str().unwrap().to_string())))
        .collect();
    assert_eq!(types["frames.rx_time"], "TIMESTAMP WITH TIME ZONE");
    assert_eq!(types["metar.obs_time"], "TIMESTAMP WITH TIME ZONE");
    assert_eq!(types["frames.bytes"], "BLOB");
    assert_eq!(types["frames.device_ticks"], "BIGINT");
    assert_eq!(types["fixes.lat"], "DOUBLE");
    assert_eq!(types["fixes.hex"], "VARCHAR");
    assert_eq!(types["predictions.points"], "FLOAT[]");
    assert_eq!(types["scores.date"], "DATE");

    // README's query: fixes, aircraft and frames per site and UTC hour.
    let mut hourly: BTreeMap<(String, String), (u64, BTreeSet<String>, u64)> = BTreeMap::new();
    let hour_of = |t: &Value| {
        let h = ((t.as_f64().unwrap() - D0) / 3600.0).floor() as i64;
        format!("{DAY} {h:02}:00")
    };
    for site in [KAGC.site, KBTP.site] {
        for r in &queried[&(site, "fixes")] {
            let e = hourly.entry((site.to_string(), hour_of(&r["time"]))).or_default();
            e.0 += 1;
            e.1.insert(r["hex"].as_str().unwrap().to_string());
        }
        for r in &queried[&(site, "frames")] {
            hourly.entry((site.to_string(), hour_of(&r["rx_time"]))).or_default().2 += 1;
        }
    }
    let expected: Vec<Value> = hourly.iter().map(|((site, hour), (fixes, aircraft, frames))| json!([site, hour, fixes, aircraft.len(), frames])).collect();
    assert_eq!(duck["readme"].as_array().unwrap(), &expected, "README's query = trajaird query's figures");
    eprintln!("README query's answer (site, hour_utc, fixes, aircraft, frames):");
    for r in &expected {
        eprintln!("  {r}");
    }

    // Predictions joined with their scores on (site, date, model_id, seed, t0).
    // (site, model) -> (rows, scored, min ADE, max FDE, first t0, last t0).
    type JoinRow = (u64, u64, f64, f64, i64, i64);
    let mut join: BTreeMap<(String, String), JoinRow> = BTreeMap::new();
    for site in [KAGC.site, KBTP.site] {
        let mut scores: HashMap<(String, i64, i64), Vec<(f64, f64)>> = HashMap::new();
        for s in &queried[&(site, "scores")] {
            let key = (s["model_id"].as_str().unwrap().to_string(), s["seed"].as_i64().unwrap(), micros(&s["t0"]));
            scores.entry(key).or_default().push((s["ade_km"].as_f64().unwrap(), s["fde_km"].as_f64().unwrap()));
        }
        for p in &queried[&(site, "predictions")] {
            let model = p["model_id"].as_str().unwrap().to_string();
            let t0 = micros(&p["t0"]);
            let e = join.entry((site.to_string(), model.clone())).or_insert((0, 0, f64::INFINITY, f64::NEG_INFINITY, i64::MAX, i64::MIN));
            let matched = scores.get(&(model, p["seed"].as_i64().unwrap(), t0)).cloned().unwrap_or_default();
            for (ade, fde) in &matched {
                e.1 += 1;
                e.2 = e.2.min(*ade);
                e.3 = e.3.max(*fde);
            }
            e.0 += matched.len().max(1) as u64;
            e.4 = e.4.min(t0);
            e.5 = e.5.max(t0);
        }
    }
    let expected: Vec<Value> = join
        .iter()
        .map(|((site, model), (n, scored, min_ade, max_fde, first, last))| json!([site, model, n, scored, min_ade, max_fde, first, last]))
        .collect();
    assert!(expected.iter().all(|r| r[3].as_u64().unwrap() > 0) && expected.iter().any(|r| r[3].as_u64() < r[2].as_u64()), "some predictions scored, some not: {expected:?}");
    assert_eq!(duck["join"].as_array().unwrap(), &expected, "predictions with scores: DuckDB = trajaird query");

    for (shape, db) in &sites {
        let db_bytes = std::fs::metadata(db).unwrap().len();
        let a = archive_bytes[shape.site];
        eprintln!("archive size: {}: database {db_bytes} bytes, the day's Parquet files {a} bytes ({:.1} % of the database)", shape.site, a as f64 * 100.0 / db_bytes as f64);
    }
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p)
            } else {
                out.push(p)
            }
        }
    }
    out.sort();
    out
}

#[test]
fn empty_day_gives_zero_row_files_and_bad_arguments_clear_errors() {
    let dir = scratch("edges");
    let db = build(&dir, &KBTP, true);
    // A day without rows: a zero-row file a table, which DuckDB reads as empty tables, and
    // a message saying so.
    let out = dir.join("empty");
    let args = ["archive", "--db", db.to_str().unwrap(), "--day", "2026-12-19", "--out", out.to_str().unwrap()];
    let (ok, stdout, stderr) = run(&args);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("no rows recorded on this day"), "{stderr}");
    let files: Vec<Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(files.len(), TABLES.len());
    assert!(files.iter().all(|f| f["rows"] == 0 && f["site"] == "KBTP" && f["bytes"].as_u64().unwrap() > 0), "{files:?}");
    let duck = duckdb(&out);
    for table in TABLES {
        assert_eq!(duck["tables"][table], json!([]), "{table}");
        assert!(duck["schemas"][table].as_array().unwrap().len() > 3, "{table}: the schema is there");
    }
    // The day before the data: the rows of 23:59:59.5 on the 16th only, not the 17th's
    // first frame at exactly midnight (the range is [D 00:00, D+1 00:00)).
    let before = dir.join("before");
    let files = archive(&db, "2026-12-16", &before, &[]);
    let rows = |files: &[Value], table: &str| files.iter().find(|f| f["table"] == table).unwrap()["rows"].as_u64().unwrap();
    assert_eq!(rows(&files, "frames"), 1);
    assert_eq!(rows(&files, "fixes"), 3);
    assert_eq!(rows(&files, "identities"), 1);
    assert_eq!(rows(&files, "predictions"), 0);

    // Bad days: clear errors, no panic, nothing written.
    let bad_out = dir.join("bad");
    for day in ["2026-13-01", "2025-02-29", "17-12-2026", "2026-12-1", "2026-12-17T00:00", "", "today"] {
        let (ok, _, err) = run(&["archive", "--db", db.to_str().unwrap(), "--day", day, "--out", bad_out.to_str().unwrap()]);
        assert!(!ok && err.contains("is not a UTC day as YYYY-MM-DD") && !err.contains("panicked"), "{day:?}: {err}");
        assert!(!bad_out.exists(), "{day:?}: nothing written");
    }
    // A site id that could leave the folder, a database that is not one, one without a site.
    let (ok, _, err) = run(&["archive", "--db", db.to_str().unwrap(), "--day", DAY, "--out", bad_out.to_str().unwrap(), "--site", "../x"]);
    assert!(!ok && err.contains("cannot be a site id") && !bad_out.exists(), "{err}");
    let not_db = dir.join("not.sqlite");
    std::fs::write(&not_db, b"hello").unwrap();
    let (ok, _, err) = run(&["archive", "--db", not_db.to_str().unwrap(), "--day", DAY, "--out", bad_out.to_str().unwrap()]);
    assert!(!ok && !err.contains("panicked") && !bad_out.exists(), "{err}");
    let no_site_dir = dir.join("no-site");
    std::fs::create_dir_all(&no_site_dir).unwrap();
    let no_site = build(&no_site_dir, &KAGC, false);
    let (ok, _, err) = run(&["archive", "--db", no_site.to_str().unwrap(), "--day", DAY, "--out", bad_out.to_str().unwrap()]);
    assert!(!ok && err.contains("stores no site") && err.contains("--site") && !bad_out.exists(), "{err}");
    // ... which --site names.
    let files = archive(&no_site, DAY, &bad_out, &["--site", "KAGC"]);
    assert!(files.iter().all(|f| f["site"] == "KAGC") && rows(&files, "fixes") == u64::from(KAGC.fixes_per_hour) * KAGC.hours.len() as u64 * 3, "{files:?}");
    // A database whose site changed at noon: each row goes to the site in effect at its
    // time, a file per site seen (the frames of hours 12, 13 and 23 to the new one).
    let moved_dir = dir.join("moved");
    std::fs::create_dir_all(&moved_dir).unwrap();
    let moved = build(&moved_dir, &KBTP, true);
    let d = SiteDescription { airport: "KXYZ".into(), ..SiteDescription::kbtp() };
    Connection::open(&moved).unwrap().execute("INSERT INTO sites (since, description) VALUES (?1, ?2)", params![D0 + 12.0 * 3600.0, serde_json::to_string(&d).unwrap()]).unwrap();
    let moved_files = archive(&moved, DAY, &dir.join("moved-archive"), &[]);
    let of = |table: &str, site: &str| moved_files.iter().find(|f| f["table"] == table && f["site"] == site).map(|f| f["rows"].as_u64().unwrap());
    assert_eq!(of("frames", "KXYZ"), Some(3 * KBTP.frames_per_hour));
    assert_eq!(of("frames", "KBTP"), Some(3 * KBTP.frames_per_hour + 1));
    assert_eq!(of("fixes", "KXYZ"), Some(3 * 3 * u64::from(KBTP.fixes_per_hour)));
    // The predictions are all of the morning: KBTP's file only.
    assert!(of("predictions", "KBTP").is_some_and(|n| n > 0) && of("predictions", "KXYZ").is_none(), "{moved_files:?}");
    // The same database with every frame still a row: the same files, byte for byte.
    let rows_dir = dir.join("rows");
    std::fs::create_dir_all(&rows_dir).unwrap();
    let as_rows = build(&rows_dir, &Shape { compact: false, ..KBTP }, true);
    let chunk_count: i64 = Connection::open(&as_rows).unwrap().query_row("SELECT count(*) FROM frame_chunks", [], |r| r.get(0)).unwrap();
    assert_eq!(chunk_count, 0);
    let (tiers_out, rows_out) = (dir.join("tiers-archive"), dir.join("rows-archive"));
    archive(&db, DAY, &tiers_out, &[]);
    archive(&as_rows, DAY, &rows_out, &[]);
    let (a, b) = (walk(&tiers_out), walk(&rows_out));
    assert_eq!(a.len(), TABLES.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.strip_prefix(&tiers_out).unwrap(), y.strip_prefix(&rows_out).unwrap());
        assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{}: compacted and raw frames archive alike", x.display());
    }
    // Archiving a day again replaces its files (same content, no leftovers).
    let again = archive(&no_site, DAY, &bad_out, &["--site", "KAGC"]);
    assert_eq!(files, again);
    assert_eq!(walk(&bad_out).len(), TABLES.len());
}

/// Runs `trajaird` and returns (success, stdout, peak resident set of that process in KiB,
/// from wait4's rusage).
fn run_measured(args: &[&str]) -> (bool, String, i64) {
    // Reaped by wait4 below (for its rusage), not by Child::wait.
    #[allow(clippy::zombie_processes)]
    let mut child = Command::new(BIN).args(args).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let pid = child.id() as libc::pid_t;
    let mut stdout = child.stdout.take().unwrap();
    let mut text = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut text).unwrap();
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value; wait4 fills it for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let waited = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(waited, pid);
    (libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, text, usage.ru_maxrss)
}

#[test]
fn a_large_day_streams_in_row_groups_of_65536() {
    // 420,000 frames in three hours (the two before noon compacted), far more than a row group.
    const BIG: Shape = Shape { site: "KBTP", hours: &[5, 6, 13], frames_per_hour: 140_000, fixes_per_hour: 30, base: 0xa3_0000, compact: true };
    let dir = scratch("large");
    let db = build(&dir, &BIG, true);
    let out = dir.join("archive");
    let (ok, stdout, max_rss_kib) = run_measured(&["archive", "--db", db.to_str().unwrap(), "--day", DAY, "--out", out.to_str().unwrap()]);
    assert!(ok, "archive failed");
    let files: Vec<Value> = stdout.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let frames = files.iter().find(|f| f["table"] == "frames").unwrap();
    let n = 3 * 140_000 + 1;
    assert_eq!(frames["rows"], n, "every frame of the day (and the one at midnight)");
    // The file's own footer: row groups of 65,536 rows, the last one the rest.
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let reader = SerializedFileReader::new(std::fs::File::open(frames["path"].as_str().unwrap()).unwrap()).unwrap();
    let groups: Vec<i64> = reader.metadata().row_groups().iter().map(|g| g.num_rows()).collect();
    let mut want = vec![65_536; n / 65_536];
    want.push((n % 65_536) as i64);
    assert_eq!(groups, want);
    // Bounded memory: a row group's buffers, not the day. The day's frames as the query's
    // records would be hundreds of MB (about 400 B each); the archive stays far below.
    let db_bytes = std::fs::metadata(&db).unwrap().len();
    eprintln!("large day: {n} frames, database {db_bytes} bytes, archive peak RSS {} MiB, frames file {} bytes", max_rss_kib / 1024, frames["bytes"]);
    assert!(max_rss_kib < 100 * 1024, "peak RSS {max_rss_kib} KiB");
}

/// Spark (PySpark, local mode) reads the two sites' archive as it is, and reads what DuckDB
/// reads (which the test above holds to `trajaird query`): the same columns in the same
/// order (the partition's `site` where the files have it, `date` last), every row of every
/// table in the same order with the same values (times in microseconds, blobs, float
/// lists), and the README's hourly query written in Spark SQL gives the same rows.
#[test]
fn spark_reads_the_two_sites_archive_as_duckdb_does() {
    let dir = scratch("spark");
    let archive_dir = dir.join("archive");
    for shape in [&KBTP, &KAGC] {
        let db = build(&dir, shape, true);
        assert_eq!(archive(&db, DAY, &archive_dir, &[]).len(), TABLES.len());
    }
    let duck = duckdb(&archive_dir);
    let spark = spark(&archive_dir);
    for table in TABLES {
        let duck_names: Vec<&Value> = duck["schemas"][table].as_array().unwrap().iter().map(|c| &c[0]).collect();
        let spark_names: Vec<&Value> = spark["schemas"][table].as_array().unwrap().iter().collect();
        assert_eq!(spark_names, duck_names, "{table}: columns");
        let (d, s) = (duck["tables"][table].as_array().unwrap(), spark["tables"][table].as_array().unwrap());
        assert!(!d.is_empty(), "{table}: the test data has rows");
        assert_eq!(s.len(), d.len(), "{table}: row count");
        for (i, (a, b)) in s.iter().zip(d).enumerate() {
            assert!(a == b, "{table} row {i}:\n spark  {a}\n duckdb {b}");
        }
    }
    assert!(!duck["readme"].as_array().unwrap().is_empty());
    assert_eq!(spark["readme"], duck["readme"], "the README's query");
    let _ = std::fs::remove_dir_all(&dir);
}
