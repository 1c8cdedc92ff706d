//! `trajaird decode` on the ulss7 Beast capture (`../shared/captures/beast`), checked against
//! the two sidecars produced by dump1090 from the same stream (its per-frame text dump and
//! its SBS output), against pyModeS 3.6.1's local decodes, and against readsb's verdicts on
//! the same frames (fixtures in `tests/fixtures`): we position exactly the frames readsb
//! positions. dump1090 and pyModeS position 16 frames (8, each twice in the capture) that
//! readsb's speed check refuses; those must be absent here, every other one present.
use std::collections::{HashMap, HashSet};
use std::process::Command;

use serde_json::Value;

const SHARED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/captures/beast");
const CAPTURE: &str = "ulss7-2018-04-03.beast";
const TOL_DEG: f64 = 1e-5;

fn decode(extra: &[&str]) -> Vec<Value> {
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .arg("decode")
        .args(["--format", "beast"])
        .args(extra)
        .arg(format!("{SHARED}/{CAPTURE}"))
        .output()
        .expect("run trajaird");
    assert!(out.status.success(), "decode failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout)
        .expect("utf-8 output")
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("bad JSON {l:?}: {e}")))
        .collect()
}

/// Our decoded positions keyed by (hex address, rounded time in µs).
fn positions(lines: &[Value]) -> HashMap<(String, i64), (f64, f64)> {
    lines
        .iter()
        .filter(|v| v.get("lat").is_some())
        .map(|v| {
            let key = (v["hex"].as_str().unwrap().to_string(), (v["t"].as_f64().unwrap() * 1e6).round() as i64);
            (key, (v["lat"].as_f64().unwrap(), v["lon"].as_f64().unwrap()))
        })
        .collect()
}

struct Dump1090Block {
    hex: String,
    address: String,
    time_us: f64,
    realtime: String,
    position: Option<(f64, f64)>,
    crc_ok: bool,
}

/// Parses dump1090's per-frame text: `*hex;`, `CRC:`, `Time: <µs>us`, `Realtime UTC:`,
/// `ICAO Address:`, `CPR latitude:  <deg> (<raw>)` lines.
fn dump1090_blocks() -> Vec<Dump1090Block> {
    let text = std::fs::read_to_string(format!("{SHARED}/ulss7-2018-04-03.dump1090.txt")).expect("dump1090 sidecar");
    let mut blocks = Vec::new();
    let mut cur: Option<Dump1090Block> = None;
    let mut lat: Option<f64> = None;
    for line in text.lines() {
        if let Some(hex) = line.strip_prefix('*').and_then(|l| l.strip_suffix(';')) {
            blocks.extend(cur.take());
            cur = Some(Dump1090Block { hex: hex.to_string(), address: String::new(), time_us: 0.0, realtime: String::new(), position: None, crc_ok: false });
            lat = None;
            continue;
        }
        let Some(b) = cur.as_mut() else { continue };
        let l = line.trim();
        if let Some(v) = l.strip_prefix("CRC:") {
            b.crc_ok = v.trim() == "000000";
        } else if let Some(v) = l.strip_prefix("Time:") {
            b.time_us = v.trim().split("us").next().unwrap().parse().unwrap();
        } else if let Some(v) = l.strip_prefix("Realtime UTC:") {
            b.realtime = v.trim().to_string();
        } else if let Some(v) = l.strip_prefix("ICAO Address:") {
            b.address = v.split_whitespace().next().unwrap().to_lowercase();
        } else if let Some(v) = l.strip_prefix("CPR latitude:") {
            lat = v.split_whitespace().next().and_then(|s| s.parse().ok()).filter(|_| !v.trim().starts_with('('));
        } else if let Some(v) = l.strip_prefix("CPR longitude:") {
            let lon: Option<f64> = v.split_whitespace().next().and_then(|s| s.parse().ok()).filter(|_| !v.trim().starts_with('('));
            if let (Some(la), Some(lo)) = (lat, lon) {
                b.position = Some((la, lo));
            }
        }
    }
    blocks.extend(cur);
    blocks
}

/// Looks a frame up by address and time in µs, allowing the ±1 µs of rounding between our
/// 6-decimal seconds and the other tool's µs.
fn lookup<'a, V>(map: &'a HashMap<(String, i64), V>, address: &str, t_us: i64) -> Option<&'a V> {
    [t_us, t_us - 1, t_us + 1].iter().find_map(|t| map.get(&(address.to_string(), *t)))
}

/// readsb's verdicts (`tests/fixtures/ulss7_readsb_unpositioned.csv`) for one run
/// (`default` or `ref`): (address, time in µs, reason) of every airborne position frame it
/// gave no position, once per copy in the capture.
fn readsb_unpositioned(run: &str) -> Vec<(String, i64, String)> {
    include_str!("fixtures/ulss7_readsb_unpositioned.csv")
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[0] == run)
        .map(|f| (f[2][2..8].to_string(), (f[1].parse::<f64>().unwrap() / 12.0).round() as i64, f[3].to_string()))
        .collect()
}

/// The frames readsb's speed check refused in a run, as (address, µs).
fn readsb_rejected(run: &str) -> HashSet<(String, i64)> {
    readsb_unpositioned(run).into_iter().filter(|(_, _, why)| why == "speed_check").map(|(a, t, _)| (a, t)).collect()
}

fn is_rejected(rejected: &HashSet<(String, i64)>, address: &str, t_us: i64) -> bool {
    [t_us, t_us - 1, t_us + 1].iter().any(|t| rejected.contains(&(address.to_string(), *t)))
}

fn close(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).abs() <= TOL_DEG && (a.1 - b.1).abs() <= TOL_DEG
}

#[test]
#[ignore = "needs ../shared"]
fn frame_counts_and_no_crc_valid_frame_lost() {
    let lines = decode(&[]);
    let summary = &lines.last().unwrap()["summary"];
    assert_eq!(summary["frames_total"], 13_954);
    assert_eq!(summary["frames"]["mode_ac"], 5_026);
    assert_eq!(summary["frames"]["mode_s_short"], 4_942);
    assert_eq!(summary["frames"]["mode_s_long"], 3_986);
    assert_eq!(summary["escapes"], 1_208);
    assert_eq!(summary["garbage_bytes"], 0);
    let df = &summary["df"];
    for (d, n) in [("0", 440), ("4", 328), ("5", 196), ("11", 3_978), ("16", 62), ("17", 3_436), ("20", 262), ("21", 226)] {
        assert_eq!(df[d], n, "DF{d}");
    }
    // Every Mode S frame dump1090 printed with CRC 000000 (or an address/parity remainder) is
    // in our output: compare the multisets of frame hex strings.
    let messages: Vec<&Value> = lines.iter().filter(|v| v.get("hex").is_some()).collect();
    assert_eq!(messages.len(), 8_928);
    let blocks = dump1090_blocks();
    let mut ours: HashMap<(String, i64), usize> = HashMap::new();
    for v in &messages {
        *ours.entry((v["hex"].as_str().unwrap().to_string(), (v["t"].as_f64().unwrap() * 1e6).round() as i64)).or_default() += 1;
    }
    let mut checked = 0;
    for b in blocks.iter().filter(|b| b.hex.len() >= 14 && b.crc_ok) {
        assert!(lookup(&ours, &b.address, b.time_us.round() as i64).is_some(), "dump1090 frame {} at {} µs missing", b.hex, b.time_us);
        checked += 1;
    }
    assert!(checked > 7_000, "only {checked} CRC-valid dump1090 frames compared");
}

#[test]
#[ignore = "needs ../shared"]
fn airborne_positions_agree_with_dump1090_and_sbs_sidecars() {
    let lines = decode(&[]);
    let ours = positions(&lines);
    let rejected = readsb_rejected("default");
    let blocks = dump1090_blocks();
    let mut by_realtime: HashMap<(String, String), (f64, f64)> = HashMap::new();
    let mut refused: HashSet<(String, String)> = HashSet::new();
    let (mut compared, mut refused_frames) = (0, 0);
    for b in blocks.iter().filter(|b| b.position.is_some()) {
        let theirs = b.position.unwrap();
        let t_us = b.time_us.round() as i64;
        if is_rejected(&rejected, &b.address, t_us) {
            // dump1090 (like the tracker's old dump1090-fa rule) takes it, readsb does not.
            assert!(lookup(&ours, &b.address, t_us).is_none(), "{} at {} µs: readsb refuses it, we did not", b.hex, b.time_us);
            refused.insert((b.address.clone(), b.realtime.clone()));
            refused_frames += 1;
            continue;
        }
        let mine = lookup(&ours, &b.address, t_us).unwrap_or_else(|| panic!("dump1090 resolved {} at {} µs, we did not", b.hex, b.time_us));
        assert!(close(*mine, theirs), "{}: ours {mine:?} dump1090 {theirs:?}", b.hex);
        by_realtime.insert((b.address.clone(), b.realtime.clone()), *mine);
        compared += 1;
    }
    assert_eq!((compared, refused_frames), (1_440, 16), "dump1090 positions compared, refused as readsb refuses them");

    // SBS MSG,3 lines carry (ICAO, generated date/time, lat, lon): the time is dump1090's
    // Realtime UTC of the frame, which maps the line to our position for that frame.
    let sbs = std::fs::read_to_string(format!("{SHARED}/ulss7-2018-04-03.sbs.txt")).expect("SBS sidecar");
    let (mut sbs_compared, mut sbs_refused) = (0, 0);
    for line in sbs.lines() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 16 || f[0] != "MSG" || f[1] != "3" || f[14].is_empty() {
            continue;
        }
        let theirs: (f64, f64) = (f[14].parse().unwrap(), f[15].parse().unwrap());
        let key = (f[4].to_lowercase(), format!("{} {}", f[6], f[7]));
        if refused.contains(&key) {
            sbs_refused += 1;
            continue;
        }
        let mine = by_realtime.get(&key).unwrap_or_else(|| panic!("SBS position {line} has no frame"));
        assert!(close(*mine, theirs), "{line}: ours {mine:?}");
        sbs_compared += 1;
    }
    assert_eq!((sbs_compared, sbs_refused), (1_440, 16), "SBS positions compared, refused");
}

#[test]
#[ignore = "needs ../shared"]
fn reference_decoding_matches_pymodes() {
    let lines = decode(&["--ref", "59.7,32.5"]);
    let summary = &lines.last().unwrap()["summary"];
    assert_eq!(summary["positions"], 1_482);
    let ours = positions(&lines);
    let rejected = readsb_rejected("ref");
    let golden = include_str!("fixtures/ulss7_pymodes_ref_59.7_32.5.csv");
    let (mut compared, mut refused) = (0, 0);
    for line in golden.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let ticks: u64 = f[0].parse().unwrap();
        let hex = f[1];
        let address = hex[2..8].to_string();
        let t_us = (ticks as f64 / 12.0).round() as i64;
        let theirs: (f64, f64) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        if is_rejected(&rejected, &address, t_us) {
            assert!(lookup(&ours, &address, t_us).is_none(), "{hex} at {ticks}: readsb refuses it, we did not");
            refused += 1;
            continue;
        }
        let mine = lookup(&ours, &address, t_us).unwrap_or_else(|| panic!("pyModeS resolved {hex} at {ticks}, we did not"));
        // Our JSON prints 6 decimals; add its half unit of rounding to the 1e-5 bound.
        assert!((mine.0 - theirs.0).abs() <= TOL_DEG + 5e-7 && (mine.1 - theirs.1).abs() <= TOL_DEG + 5e-7, "{hex}: ours {mine:?} pyModeS {theirs:?}");
        compared += 1;
    }
    assert_eq!((compared, refused), (1_482, 16));
}

/// Fed the capture, readsb 0c87e593 positions 1,440 of the 1,498 airborne position frames
/// with its defaults (42 unresolved, 16 refused by its speed check) and 1,482 with
/// `--lat 59.7 --lon 32.5 --max-range 180` (the same 16 refused): exactly the frames we give
/// no position, with and without `--ref`.
#[test]
#[ignore = "needs ../shared"]
fn unpositioned_frames_are_exactly_readsbs() {
    for (run, extra, positioned) in [("default", &[][..], 1_440), ("ref", &["--ref", "59.7,32.5"][..], 1_482)] {
        let lines = decode(extra);
        let mut ours: HashMap<(String, i64), usize> = HashMap::new();
        let mut frames = 0;
        for v in lines.iter().filter(|v| v["df"] == 17 && v["tc"].as_u64().is_some_and(|tc| (9..=18).contains(&tc) || (20..=22).contains(&tc))) {
            frames += 1;
            if v.get("lat").is_none() {
                *ours.entry((v["hex"].as_str().unwrap().to_string(), (v["t"].as_f64().unwrap() * 1e6).round() as i64)).or_default() += 1;
            }
        }
        let mut theirs: HashMap<(String, i64), usize> = HashMap::new();
        for (address, t_us, _) in readsb_unpositioned(run) {
            // Our 6-decimal seconds may round to the µs next to readsb's.
            let key = [t_us, t_us - 1, t_us + 1].into_iter().map(|t| (address.clone(), t)).find(|k| ours.contains_key(k)).unwrap_or((address, t_us));
            *theirs.entry(key).or_default() += 1;
        }
        assert_eq!(frames, 1_498, "{run}");
        assert_eq!(ours, theirs, "{run}: frames without a position, ours vs readsb's");
        assert_eq!(frames - ours.values().sum::<usize>(), positioned, "{run}");
    }
}
