//! The "done when": a 7days1 test scene synthesised to Beast/AVR/UAT/GDL 90 by
//! `trajaird synth`, then framed, decoded, tracked and resampled with trajair-core, gives
//! every row of the scene back (x/y within 10 m, z within the 25 ft quantum), written in the
//! TrajAir row format; with injected errors exactly the frames synth dropped or damaged
//! beyond repair are lost.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;
use trajair_core::cpr::LatLon as CprLatLon;
use trajair_core::frame::{LatLon, RunwayFrame, SiteGeometry, KM_PER_FT};
use trajair_core::framing::{AvrFramer, BeastFramer, Dump978Framer, Gdl90Framer, FrameKind, TICKS_PER_SECOND};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::resample::{FilterConfig, GapFill, Resampler, Sample, TrackPoint};
use trajair_core::scene::{parse_row, SceneRow};
use trajair_core::tracks::{AircraftTable, Fix, TrackerConfig};

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/trajair/7days1/test/40.txt");

fn tmp(name: &str) -> PathBuf {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajair-synth");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn synth(scene: &str, format: &str, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["synth", "--scene", scene, "--format", format, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = Command::new(env!("CARGO_BIN_EXE_trajaird")).args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest = std::fs::read_to_string(format!("{}.json", out.display())).unwrap();
    serde_json::from_str(&manifest).unwrap()
}

fn scene_rows(path: &str) -> Vec<SceneRow> {
    std::fs::read_to_string(path).unwrap().lines().map(|l| parse_row(l).unwrap()).collect()
}

fn tracker() -> AircraftTable<64> {
    let r = SiteGeometry::KBTP.receiver;
    AircraftTable::new(TrackerConfig { receiver: Some(CprLatLon { lat: r.lat_deg, lon: r.lon_deg }), ..TrackerConfig::default() })
}

/// Decoded Mode S totals and the fixes, from a Beast or AVR capture.
#[derive(Default, Debug)]
struct ModeSCounts {
    frames: u64,
    decoded: u64,
    repaired: u64,
    rejected: u64,
    /// Positions the tracker's plausibility check refused.
    implausible: u64,
}

fn decode_modes(bytes: &[u8], beast: bool) -> (ModeSCounts, Vec<Fix>) {
    let mut table = tracker();
    let mut fixes = Vec::new();
    let mut counts = ModeSCounts::default();
    let opts = DecodeOptions::default();
    let mut handle = |f: trajair_core::framing::Frame<'_>| {
        if !matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
            return;
        }
        counts.frames += 1;
        let t = f.timestamp.expect("synth writes timestamps") as f64 / TICKS_PER_SECOND as f64;
        match modes::decode(f.data, &opts) {
            Ok(m) => {
                counts.decoded += 1;
                if m.crc_fixed_bits > 0 {
                    counts.repaired += 1;
                }
                if let Some(fix) = table.update_modes(&m, t) {
                    fixes.push(fix);
                }
            }
            Err(_) => counts.rejected += 1,
        }
    };
    if beast {
        let mut framer = BeastFramer::new();
        for chunk in bytes.chunks(4096) {
            framer.push(chunk, &mut handle);
        }
        framer.finish(&mut handle);
    } else {
        let mut framer = AvrFramer::new();
        for chunk in bytes.chunks(4096) {
            framer.push(chunk, &mut handle);
        }
        framer.finish(&mut handle);
    }
    counts.implausible = table.stats().implausible;
    (counts, fixes)
}

/// Fixes -> TrajAir 1 Hz points with TrajAir's filters (no 7days1 test row is 5 km or
/// more from the receiver, nor at or above 6000 ft once quantised to 25 ft).
fn resample(fixes: &[Fix]) -> Vec<TrackPoint> {
    resample_with(fixes, true)
}

/// `drop_repeated`: TrajAir's de-duplication of identical positions. It targets the
/// recorder's stale repeats; with one UAT/GDL 90 report a second, a slow target's quantised
/// position (2.4 m UAT, 2.1e-5 deg GDL 90) legitimately repeats, so those tests turn it off.
fn resample_with(fixes: &[Fix], drop_repeated: bool) -> Vec<TrackPoint> {
    let mut r: Resampler<64> = Resampler::new(
        RunwayFrame::kbtp(),
        FilterConfig { drop_repeated_positions: drop_repeated, ..FilterConfig::default() },
        GapFill::default(),
    );
    let mut out = Vec::new();
    for f in fixes {
        let s = Sample {
            address: f.address,
            time_s: f.time_s,
            position: LatLon::new(f.lat, f.lon),
            altitude_ft: f64::from(f.alt_baro_ft.unwrap_or(i32::MAX)),
            airborne: !f.on_ground,
        };
        let _ = r.push(&s, |p| out.push(p));
    }
    r.flush(|p| out.push(p));
    out
}

/// Every scene row must come back as a measured point within tolerance; returns the rows
/// written out in the TrajAir format (wind copied from the scene: METAR is not in a capture).
fn assert_rows_back(rows: &[SceneRow], points: &[TrackPoint], missing_ok: &BTreeSet<(u32, i64)>) -> Vec<String> {
    let by_key: BTreeMap<(u32, i64), &TrackPoint> = points.iter().map(|p| ((p.address, p.second), p)).collect();
    let mut worst_xy_m: f64 = 0.0;
    let mut worst_z_ft: f64 = 0.0;
    let mut lines = Vec::new();
    for row in rows {
        let key = (row.id, row.frame);
        let p = by_key.get(&key).unwrap_or_else(|| panic!("row {row:?} did not come back"));
        if missing_ok.contains(&key) {
            assert!(p.interpolated, "{key:?} had no position message, yet was measured");
        } else {
            assert!(!p.interpolated, "{key:?} should have been measured");
        }
        let xy_m = (p.point.x_km - row.x_km).hypot(p.point.y_km - row.y_km) * 1000.0;
        let z_ft = (p.point.z_km - row.z_km).abs() / KM_PER_FT;
        if !p.interpolated {
            worst_xy_m = worst_xy_m.max(xy_m);
            worst_z_ft = worst_z_ft.max(z_ft);
            assert!(xy_m <= 10.0, "{key:?}: x/y off by {xy_m} m");
            assert!(z_ft <= 25.0, "{key:?}: z off by {z_ft} ft");
        }
        let out = SceneRow { frame: p.second, id: p.address, x_km: p.point.x_km, y_km: p.point.y_km, z_km: p.point.z_km, ..*row };
        lines.push(format!("{out}\r\n"));
    }
    println!("rows {} worst x/y {worst_xy_m:.2} m worst z {worst_z_ft:.2} ft", rows.len());
    lines
}

#[test]
#[ignore = "needs ../shared"]
fn beast_round_trip_gives_every_row_back() {
    let rows = scene_rows(SCENE);
    let out = tmp("40.beast");
    let manifest = synth(SCENE, "beast", &out, &[]);
    let bytes = std::fs::read(&out).unwrap();
    let (counts, fixes) = decode_modes(&bytes, true);
    let generated = manifest["counts"]["generated"].as_u64().unwrap();
    assert_eq!(counts.frames, generated);
    assert_eq!((counts.decoded, counts.repaired, counts.rejected), (generated, 0, 0));
    let points = resample(&fixes);
    let lines = assert_rows_back(&rows, &points, &BTreeSet::new());
    // The written rows parse back with the TrajAir row parser, in CRLF form.
    let text: String = lines.concat();
    let reread: Vec<SceneRow> = text.lines().map(|l| parse_row(l).unwrap()).collect();
    assert_eq!(reread.len(), rows.len());
    for (back, row) in reread.iter().zip(&rows) {
        assert_eq!((back.frame, back.id, back.wind_x, back.wind_y), (row.frame, row.id, row.wind_x, row.wind_y));
        assert!((back.x_km - row.x_km).abs() < 0.01 && (back.z_km - row.z_km).abs() < 0.01);
    }
    assert!(text.ends_with("\r\n"));
    // Every non-scene point is a gap fill: no invented measurements.
    let keys: BTreeSet<(u32, i64)> = rows.iter().map(|r| (r.id, r.frame)).collect();
    assert!(points.iter().filter(|p| !keys.contains(&(p.address, p.second))).all(|p| p.interpolated));
}

#[test]
#[ignore = "needs ../shared"]
fn avr_round_trip_matches_beast() {
    let rows = scene_rows(SCENE);
    let out = tmp("40.avr");
    let manifest = synth(SCENE, "avr", &out, &["--jitter-ms", "20", "--garbage", "0.05"]);
    let (counts, fixes) = decode_modes(&std::fs::read(&out).unwrap(), false);
    assert_eq!(counts.decoded, manifest["counts"]["generated"].as_u64().unwrap());
    assert!(manifest["counts"]["garbage_bursts"].as_u64().unwrap() > 0);
    assert_rows_back(&rows, &resample(&fixes), &BTreeSet::new());
}

#[test]
#[ignore = "needs ../shared"]
fn injected_errors_lose_exactly_the_dropped_frames() {
    let rows = scene_rows(SCENE);
    let out = tmp("40-errors.beast");
    let log = tmp("40-errors.csv");
    let manifest = synth(
        SCENE,
        "beast",
        &out,
        &["--seed", "7", "--drop", "0.3", "--repairable", "0.05", "--unrepairable", "0.2", "--garbage", "0.02", "--jitter-ms", "30", "--log", log.to_str().unwrap()],
    );
    let c = &manifest["counts"];
    let (generated, dropped, repairable, unrepairable) = (
        c["generated"].as_u64().unwrap(),
        c["dropped"].as_u64().unwrap(),
        c["repairable"].as_u64().unwrap(),
        c["unrepairable"].as_u64().unwrap(),
    );
    assert!(dropped > 0 && repairable > 0 && unrepairable > 0);
    let (counts, fixes) = decode_modes(&std::fs::read(&out).unwrap(), true);
    // Message level: every written frame is framed, the damaged ones are told apart exactly.
    assert_eq!(counts.frames, generated - dropped);
    assert_eq!(counts.decoded, generated - dropped - unrepairable);
    assert_eq!(counts.repaired, repairable);
    assert_eq!(counts.rejected, unrepairable);
    // Row level: a row loses its measurement exactly when none of its position messages
    // arrived intact or repairable; it then comes back interpolated.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut delivered: BTreeSet<(u32, i64)> = BTreeSet::new();
    let mut positions: BTreeSet<(u32, i64)> = BTreeSet::new();
    for l in text.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        if f[3].starts_with("position") {
            let key = (f[1].parse().unwrap(), f[2].parse().unwrap());
            positions.insert(key);
            if f[4] == "sent" || f[4] == "repairable" {
                delivered.insert(key);
            }
        }
    }
    let lost: BTreeSet<(u32, i64)> = positions.difference(&delivered).copied().collect();
    assert!(!lost.is_empty(), "the error rates should lose some rows");
    // With a single surviving message in a second, a slow target's CPR-quantised position can
    // equal the previous one; de-duplication would then drop a delivered row.
    let points = resample_with(&fixes, false);
    // Rows lost at the very start or end of a track have no neighbours to interpolate from.
    let by_key: BTreeSet<(u32, i64)> = points.iter().filter(|p| !p.interpolated).map(|p| (p.address, p.second)).collect();
    for row in &rows {
        let key = (row.id, row.frame);
        assert_eq!(by_key.contains(&key), !lost.contains(&key), "{key:?}");
    }
    let interior: Vec<SceneRow> = rows
        .iter()
        .filter(|r| {
            let track: Vec<i64> = rows.iter().filter(|o| o.id == r.id && !lost.contains(&(o.id, o.frame))).map(|o| o.frame).collect();
            track.iter().any(|&f| f < r.frame) && track.iter().any(|&f| f > r.frame)
        })
        .copied()
        .collect();
    assert_rows_back_interpolated(&interior, &points, &lost);
}

/// Like [`assert_rows_back`] for the rows that may be interpolated (no tolerance on those).
fn assert_rows_back_interpolated(rows: &[SceneRow], points: &[TrackPoint], lost: &BTreeSet<(u32, i64)>) {
    let _ = assert_rows_back(rows, points, lost);
}

fn decode_uat(bytes: &[u8]) -> (u64, u64, Vec<Fix>) {
    let mut table = tracker();
    let mut fixes = Vec::new();
    let mut frames = 0u64;
    let mut corrected = 0u64;
    let mut framer = Dump978Framer::new();
    let mut handle = |f: trajair_core::framing::Frame<'_>| {
        if f.kind != FrameKind::UatDownlink {
            return;
        }
        frames += 1;
        if f.errors.unwrap_or(0) > 0 {
            corrected += 1;
        }
        let t = f.timestamp.unwrap() as f64 / TICKS_PER_SECOND as f64;
        let d = trajair_core::uat::decode_downlink(f.data).unwrap();
        if let Some(fix) = table.update_uat(&d, t) {
            fixes.push(fix);
        }
    };
    framer.push(bytes, &mut handle);
    framer.finish(&mut handle);
    (frames, corrected, fixes)
}

fn decode_gdl90_container(bytes: &[u8]) -> (u64, Vec<Fix>) {
    assert_eq!(&bytes[..8], b"TRJCAP1\n");
    let mut table = tracker();
    let mut fixes = Vec::new();
    let mut framer = Gdl90Framer::new();
    let mut messages = 0u64;
    let mut pos = 8;
    while pos < bytes.len() {
        let t_us = u64::from_le_bytes(bytes[pos..pos + 8].try_into().unwrap());
        let len = u32::from_le_bytes(bytes[pos + 8..pos + 12].try_into().unwrap()) as usize;
        let body = &bytes[pos + 12..pos + 12 + len];
        pos += 12 + len;
        let t = t_us as f64 / 1e6;
        framer.push(body, |f| {
            messages += 1;
            if let Ok(trajair_core::gdl90::Message::TrafficReport(r)) = trajair_core::gdl90::decode(f.data) {
                if let Some(fix) = table.update_gdl90(&r, t) {
                    fixes.push(fix);
                }
            }
        });
    }
    (messages, fixes)
}

const CAPTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/captures");

/// The committed captures (tests/captures, see its README) decode back to their scenes.
#[test]
fn committed_captures_decode_to_their_scenes() {
    for (scene, capture) in [
        ("7days1-test-40.txt", "7days1-test-40.beast"),
        ("7days1-test-139.txt", "7days1-test-139.beast"),
        ("7days1-test-147.txt", "7days1-test-147.beast"),
        ("7days1-test-139.txt", "7days1-test-139.uat"),
        ("7days1-test-147.txt", "7days1-test-147.gdl90"),
    ] {
        let rows = scene_rows(&format!("{CAPTURES}/{scene}"));
        let bytes = std::fs::read(format!("{CAPTURES}/{capture}")).unwrap();
        let (fixes, dedup) = match capture.rsplit('.').next().unwrap() {
            "beast" => (decode_modes(&bytes, true).1, true),
            "uat" => (decode_uat(&bytes).2, false),
            _ => (decode_gdl90_container(&bytes).1, false),
        };
        println!("{capture}:");
        assert_rows_back(&rows, &resample_with(&fixes, dedup), &BTreeSet::new());
    }
    // The impaired capture: exactly the frames its manifest says were lost are missing.
    let bytes = std::fs::read(format!("{CAPTURES}/7days1-test-147-impaired.beast")).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(format!("{CAPTURES}/7days1-test-147-impaired.beast.json")).unwrap()).unwrap();
    let c = &manifest["counts"];
    let n = |k: &str| c[k].as_u64().unwrap();
    let (counts, _) = decode_modes(&bytes, true);
    assert_eq!(counts.frames, n("generated") - n("dropped"));
    assert_eq!(counts.decoded, n("generated") - n("dropped") - n("unrepairable"));
    assert_eq!(counts.repaired, n("repairable"));
}

/// Re-running the README's commands gives the committed bytes (the encoders have not drifted).
#[test]
fn committed_captures_are_reproducible() {
    for (scene, format, capture, extra) in [
        ("7days1-test-40.txt", "beast", "7days1-test-40.beast", &[][..]),
        ("7days1-test-139.txt", "uat", "7days1-test-139.uat", &[][..]),
        ("7days1-test-147.txt", "gdl90", "7days1-test-147.gdl90", &[][..]),
        (
            "7days1-test-147.txt",
            "beast",
            "7days1-test-147-impaired.beast",
            &["--seed", "5", "--drop", "0.05", "--repairable", "0.02", "--unrepairable", "0.02", "--jitter-ms", "20", "--garbage", "0.01"][..],
        ),
    ] {
        let out = tmp(capture);
        synth(&format!("{CAPTURES}/{scene}"), format, &out, extra);
        assert!(std::fs::read(&out).unwrap() == std::fs::read(format!("{CAPTURES}/{capture}")).unwrap(), "{capture} differs");
    }
}

/// UAT: positions are sent in clear, so each second's single downlink gives the row.
#[test]
#[ignore = "needs ../shared"]
fn uat_round_trip_gives_every_row_back() {
    let rows = scene_rows(SCENE);
    let out = tmp("40.uat");
    let manifest = synth(SCENE, "uat", &out, &["--repairable", "0.1"]);
    let (frames, corrected, fixes) = decode_uat(&std::fs::read(&out).unwrap());
    assert_eq!(frames, manifest["counts"]["generated"].as_u64().unwrap());
    assert_eq!(corrected, manifest["counts"]["repairable"].as_u64().unwrap());
    assert_rows_back(&rows, &resample_with(&fixes, false), &BTreeSet::new());
}

/// GDL 90 in the TRJCAP1 container: records give the time, the framer the messages.
#[test]
#[ignore = "needs ../shared"]
fn gdl90_round_trip_gives_every_row_back() {
    let rows = scene_rows(SCENE);
    let out = tmp("40.gdl90");
    let manifest = synth(SCENE, "gdl90", &out, &[]);
    let (messages, fixes) = decode_gdl90_container(&std::fs::read(&out).unwrap());
    assert_eq!(messages, manifest["counts"]["generated"].as_u64().unwrap());
    // GDL 90 positions are 24-bit semicircles (2.1e-5 deg, about 2 m): within 10 m too.
    assert_rows_back(&rows, &resample_with(&fixes, false), &BTreeSet::new());
}

/// The whole 7days1 test split (111 scenes, about 107k rows) through Beast and back. A few
/// TrajAir rows step back against the aircraft's own track (recording noise: e.g. scene 249,
/// aircraft 10961435, second 8550, 34 m behind second 8549 at 140 m/s); readsb's
/// plausibility check, the tracker's, refuses both messages of such a second, and the row
/// is interpolated from its neighbours instead: those rows are counted, and must be as few
/// as the refused positions imply, not within the codec's tolerance.
#[test]
#[ignore = "needs ../shared"]
fn every_7days1_test_scene_round_trips_through_beast() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/trajair/7days1/test");
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let (mut rows_total, mut worst_xy, mut worst_z, mut interpolated) = (0usize, 0.0f64, 0.0f64, 0usize);
    let (mut refused_rows, mut refused_positions, mut worst_refused_xy) = (0usize, 0u64, 0.0f64);
    for path in &files {
        let rows = scene_rows(path.to_str().unwrap());
        let out = tmp("all.beast");
        synth(path.to_str().unwrap(), "beast", &out, &[]);
        let (counts, fixes) = decode_modes(&std::fs::read(&out).unwrap(), true);
        assert_eq!(counts.rejected, 0);
        refused_positions += counts.implausible;
        let seconds_with_fix: BTreeSet<(u32, i64)> = fixes.iter().map(|f| (f.address, f.time_s.floor() as i64)).collect();
        let points = resample(&fixes);
        let by_key: BTreeMap<(u32, i64), &TrackPoint> = points.iter().map(|p| ((p.address, p.second), p)).collect();
        for row in &rows {
            let p = by_key.get(&(row.id, row.frame)).unwrap_or_else(|| panic!("{path:?}: {row:?} missing"));
            let xy = (p.point.x_km - row.x_km).hypot(p.point.y_km - row.y_km) * 1000.0;
            if !seconds_with_fix.contains(&(row.id, row.frame)) {
                assert!(p.interpolated, "{path:?}: {row:?}");
                refused_rows += 1;
                worst_refused_xy = worst_refused_xy.max(xy);
                continue;
            }
            // A near-stationary target's CPR fixes can repeat exactly for a whole second;
            // TrajAir's de-duplication then drops them and the row is interpolated, as in
            // the original processing. It must still be within tolerance.
            if p.interpolated {
                interpolated += 1;
            }
            worst_xy = worst_xy.max(xy);
            worst_z = worst_z.max((p.point.z_km - row.z_km).abs() / KM_PER_FT);
        }
        rows_total += rows.len();
    }
    println!(
        "{} scenes, {rows_total} rows ({interpolated} interpolated), worst x/y {worst_xy:.2} m, worst z {worst_z:.2} ft; \
         {refused_positions} positions refused as implausible, {refused_rows} rows interpolated for it (worst x/y {worst_refused_xy:.1} m)",
        files.len()
    );
    assert!(interpolated * 1000 < rows_total, "at most 0.1% of rows interpolated");
    assert!(worst_xy <= 10.0 && worst_z <= 25.0);
    assert!(rows_total > 100_000);
    // Every row without a fix lost both of its positions to the check.
    assert!(refused_rows as u64 * 2 <= refused_positions && refused_rows * 5_000 < rows_total, "{refused_rows} rows, {refused_positions} positions");
}
