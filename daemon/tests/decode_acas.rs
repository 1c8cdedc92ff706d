//! ACAS resolution advisories in `trajaird decode`'s JSON lines: published example frames
//! (pyModeS's TC 28/2 broadcast from 406B90, lib1090's ACAS X broadcast with its parity
//! made valid) through the AVR input, and a `trajaird synth --acas-ra` capture whose three
//! carriers (ES broadcast, DF16 coordination reply, DF20 Comm-B reply) must decode to the
//! advisory the scene implies.
mod decode_support;

use std::process::Command;

use decode_support::decode_stdin as decode;
use serde_json::Value;
use trajair_core::modes::crc;

/// A DF17 frame from an address and an ME, with its CRC.
fn df17(address: u32, me: u64) -> String {
    let mut f = [0u8; 14];
    f[0] = 0x8D;
    f[1..4].copy_from_slice(&address.to_be_bytes()[1..]);
    f[4..11].copy_from_slice(&me.to_be_bytes()[1..]);
    let parity = crc::checksum(&f[..11]);
    f[11..].copy_from_slice(&parity.to_be_bytes()[1..]);
    f.iter().map(|b| format!("{b:02X}")).collect()
}

#[test]
fn published_broadcasts_in_json() {
    // pyModeS tests/test_adsb.py: TC 28, subtype 2, only the issued-RA bit, from 406B90.
    let pymodes = df17(0x406B90, (28 << 51) | (2 << 48) | (1 << 47));
    // lib1090 ACASResolutionAdvisoryMsgTest: ME E2 80 04 08 37 15 28 (the ACAS X layout).
    let lib1090 = df17(0x4840D6, 0xE2_8004_0837_1528);
    let lines = decode("avr", format!("*{pymodes};\n*{lib1090};\n").as_bytes());
    let ra = &lines[0]["acas_ra"];
    assert_eq!((lines[0]["hex"].as_str(), lines[0]["tc"].as_u64()), (Some("406b90"), Some(28)));
    assert_eq!((ra["ara"].as_u64(), ra["rac"].as_u64(), ra["rat"].as_bool(), ra["mte"].as_bool(), ra["tti"].as_u64()), (Some(8192), Some(0), Some(false), Some(false), Some(0)));
    assert_eq!(ra["advisory"], "single");
    for flag in ["corrective", "downward_sense", "increased_rate", "sense_reversal", "altitude_crossing", "positive", "no_below", "no_above", "no_left", "no_right"] {
        assert_eq!(ra[flag], false, "{flag}");
    }
    assert!(ra.get("threat_id_hex").is_none() && ra.get("threat_alt").is_none());
    assert!(lines[1].get("acas_ra").is_none());
    assert_eq!(lines[1]["acas_ra_error"], "RA message format 1 (not the TCAS layout)");
}

#[test]
fn synthesised_advisory_in_json() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trajair-decode-acas");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // Aircraft 7 at 1,000 ft and 9 above it at 1,500 ft, 0.3 km apart, for 30 s.
    let mut scene = String::new();
    for s in 100..130 {
        let x = 0.5 + f64::from(s - 100) * 0.05;
        scene += &format!("{s} 7 {x} 0.1 0.3048 0.0 0.0\r\n{s} 9 {x} 0.4 0.4572 0.0 0.0\r\n");
    }
    let scene_path = dir.join("scene.txt");
    std::fs::write(&scene_path, scene).unwrap();
    let capture = dir.join("acas.beast");
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["synth", "--scene", scene_path.to_str().unwrap(), "--format", "beast", "--out", capture.to_str().unwrap(), "--acas-ra", "7@105"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let lines = decode("beast", &std::fs::read(&capture).unwrap());
    let with_ra: Vec<&Value> = lines.iter().filter(|v| v.get("acas_ra").is_some()).collect();
    assert!(lines.iter().all(|v| v.get("acas_ra_error").is_none()));
    // 23 seconds (5 active, 18 terminated) x 3 carriers, all from aircraft 7.
    assert_eq!(with_ra.len(), 69);
    for df in [16, 17, 20] {
        let of: Vec<&&Value> = with_ra.iter().filter(|v| v["df"] == df).collect();
        assert_eq!(of.len(), 23, "DF{df}");
        assert_eq!(of.iter().filter(|v| v["acas_ra"]["rat"] == true).count(), 18, "DF{df}");
        for v in of {
            let ra = &v["acas_ra"];
            assert_eq!(v["hex"], "000007");
            // The threat (9) is above: corrective, downward, positive: "descend".
            assert_eq!((ra["advisory"].as_str(), ra["corrective"].as_bool(), ra["downward_sense"].as_bool(), ra["positive"].as_bool()), (Some("single"), Some(true), Some(true), Some(true)), "{v}");
            if df == 16 {
                assert_eq!((ra["tti"].as_u64(), ra.get("threat_id_hex")), (Some(0), None), "{v}");
                assert_eq!(v["alt_baro"], 1000);
            } else {
                assert_eq!((ra["tti"].as_u64(), ra["threat_id_hex"].as_str()), (Some(1), Some("000009")), "{v}");
            }
        }
    }
    let first = with_ra.iter().map(|v| v["t"].as_f64().unwrap()).fold(f64::INFINITY, f64::min);
    assert!((first - 105.25).abs() < 0.02, "first RA at {first}");
    // The recorder-side tracker is untouched: both aircraft still have their positions.
    let positions = lines.iter().filter(|v| v.get("lat").is_some()).count();
    assert!(positions >= 110, "{positions}");
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(format!("{}.json", capture.display())).unwrap()).unwrap();
    assert_eq!(manifest["acas_ra"], serde_json::json!([{"id": 7, "frame": 105}]));
    assert_eq!(manifest["counts"]["by_kind"]["AcasCommB"], 23);
    // A UAT capture cannot carry them.
    let out = Command::new(env!("CARGO_BIN_EXE_trajaird"))
        .args(["synth", "--scene", scene_path.to_str().unwrap(), "--format", "uat", "--out", dir.join("x.uat").to_str().unwrap(), "--acas-ra", "7@105"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("Mode S format"));
}
