//! `trajaird decode --format gdl90` on the GDL 90 vectors of `../shared/vectors/gdl90`
//! (ICD Rev A examples and etdey/gdl90's tests; byte strings copied here as data with their
//! FCS bytes as sent), framed and byte-stuffed by this test.
mod decode_support;

use serde_json::Value;

/// (message bytes, FCS bytes as sent, LSB first) from vectors.md.
const VECTORS: [(&str, [u8; 2]); 5] = [
    ("00 81 41 DB D0 08 02", [0xB3, 0x8B]),
    ("00 81 01 90 7E 00 02", [0x0C, 0x1B]),
    ("0A 01 BE EF 01 17 BE 76 B5 AA E5 03 5B 88 0E 10 00 5B 01 4E 31 32 33 4D 45 20 20 00", [0xB3, 0xE0]),
    ("14 02 A1 E6 36 15 AD 3F BA 3A A9 07 B9 88 06 7F FF A8 01 4E 32 32 31 52 47 20 20 00", [0x25, 0x0A]),
    ("0B 03 3F 00 32", [0x2C, 0x62]),
];

fn frame(message: &[u8], fcs: [u8; 2]) -> Vec<u8> {
    let mut out = vec![0x7E];
    for &b in message.iter().chain(fcs.iter()) {
        if b == 0x7E || b == 0x7D {
            out.extend([0x7D, b ^ 0x20]);
        } else {
            out.push(b);
        }
    }
    out.push(0x7E);
    out
}

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace().map(|h| u8::from_str_radix(h, 16).unwrap()).collect()
}

fn decode(input: &[u8]) -> Vec<Value> {
    decode_support::decode_stdin("gdl90", input)
}

#[test]
fn vectors_decode_with_their_fcs() {
    let mut stream = Vec::new();
    for (msg, fcs) in VECTORS {
        stream.extend(frame(&hex(msg), fcs));
    }
    // An unknown message ID (0x65, ForeFlight's) with a correct FCS is skipped and counted;
    // a traffic report with a corrupted FCS is dropped by the framer and counted.
    let foreflight = [0x65u8, 0x00, 0x01];
    let fcs = trajair_core::framing::gdl90_fcs(&foreflight).to_le_bytes();
    stream.extend(frame(&foreflight, fcs));
    stream.extend(frame(&hex(VECTORS[3].0), [0x25, 0x0B]));

    let lines = decode(&stream);
    let by_kind = |kind: &str| lines.iter().filter(|v| v["gdl90"] == kind).cloned().collect::<Vec<_>>();

    let hb = by_kind("heartbeat");
    assert_eq!(hb.len(), 2);
    assert_eq!(hb[0]["gps_position_valid"], true);
    assert_eq!(hb[0]["uat_initialized"], true);

    let own = by_kind("ownship");
    assert_eq!(own.len(), 1);
    assert_eq!(own[0]["hex"], "~beef01", "self-assigned address is not an ICAO address");
    assert_eq!(own[0]["flight"], "N123ME");
    assert!((own[0]["lat"].as_f64().unwrap() - 33.39).abs() < 0.01, "{}", own[0]);
    assert!((own[0]["lon"].as_f64().unwrap() - -104.53).abs() < 0.01, "{}", own[0]);

    let traffic = by_kind("traffic");
    assert_eq!(traffic.len(), 1, "the bad-FCS copy must not decode");
    let t = &traffic[0];
    assert_eq!(t["hex"], "a1e636");
    assert!((t["lat"].as_f64().unwrap() - 30.48292).abs() < 1e-5, "{t}");
    assert!((t["lon"].as_f64().unwrap() - -98.11527).abs() < 1e-5, "{t}");
    assert_eq!(t["alt_baro"], 2075);
    assert_eq!(t["gs"], 103);
    assert_eq!(t["baro_rate"], -64);
    assert_eq!(t["track"].as_f64().unwrap(), 236.25, "{t}");
    assert_eq!(t["flight"], "N221RG");
    assert!(t.get("fix_rejected").is_none(), "{t}");

    let geo = by_kind("ownship_geo_altitude");
    assert_eq!(geo.len(), 1);
    assert_eq!(geo[0]["alt_geom"], 4155);
    assert_eq!(geo[0]["vfom_m"], 50);

    let summary = &lines.last().unwrap()["summary"];
    assert_eq!(summary["gdl90_messages"], 5);
    assert_eq!(summary["gdl90_unknown"], 1);
    assert_eq!(summary["bad_fcs"], 1);
    assert_eq!(summary["positions"], 2);
}
