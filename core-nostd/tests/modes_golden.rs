//! The Mode S decoder against the pyModeS golden corpus: 600 real messages (DF17 TC4/11/19,
//! DF20, DF21) with the fields pyModeS 2.21.1 decoded from them. Every field is compared,
//! except the ones listed in `NOT_PRODUCED` with the reason.
//! Fixture: tests/fixtures/modes/golden_v2.tsv, converted from junzis/pyModeS
//! `tests/fixtures/golden_v2.json` (GPL-3 test data; copy in ../shared/vectors/pymodes).

use trajair_core::modes::{self, commb, Body, DecodeOptions, Me};

const GOLDEN: &str = include_str!("fixtures/modes/golden_v2.tsv");

/// Fields pyModeS produces that this decoder deliberately does not.
const NOT_PRODUCED: &[(&str, &str)] = &[(
    "bds",
    "pyModeS's BDS inference heuristics (register guessed from value plausibility); \
     the decoder reads a register only when told which one it is (the plausibility \
     screen commb::candidates is tested against these labels in modes_commb_candidates)",
)];

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= 1e-4 * want.abs().max(1.0)
}

/// What the decoder says about one golden field; `None` = it does not produce it.
fn produced(msg: &modes::Message, bds: Option<&str>, key: &str, want: &str) -> Option<bool> {
    let int = |v: Option<i32>| v.map(|v| want.parse::<i64>().ok() == Some(i64::from(v)));
    let float = |v: Option<f32>| {
        v.map(|v| {
            want.parse::<f64>()
                .map(|w| close(f64::from(v), w))
                .unwrap_or(false)
        })
    };
    let name = |s: &str| s.replace(' ', "_") == want;
    match key {
        "df" => return Some(want.parse::<u8>().ok() == Some(msg.df)),
        "icao" => return Some(format!("{:06x}", msg.address) == want.to_ascii_lowercase()),
        _ => {}
    }
    match &msg.body {
        Body::ExtendedSquitter { me, .. } => match (key, me) {
            ("typecode", me) => Some(want.parse::<u8>().ok() == Some(me.type_code())),
            ("altitude", Me::AirbornePosition { altitude_ft, .. }) => int(*altitude_ft),
            ("cpr_format", Me::AirbornePosition { odd, .. }) => {
                Some(want == if *odd { "1" } else { "0" })
            }
            ("callsign", Me::Identification { callsign, .. }) => {
                Some(name(core::str::from_utf8(&callsign.0).unwrap()))
            }
            ("category", Me::Identification { category, .. }) => {
                Some(want.parse::<u8>().ok() == Some(*category))
            }
            // pyModeS 2 truncates the ground speed to an integer.
            ("groundspeed", Me::Velocity { speed, .. }) => speed
                .ground_speed_kt()
                .map(|v| want.parse::<f64>().ok() == Some(f64::from(v).floor())),
            ("track", Me::Velocity { speed, .. }) => float(speed.track_deg()),
            (
                "vertical_rate",
                Me::Velocity {
                    vertical_rate_fpm, ..
                },
            ) => int(*vertical_rate_fpm),
            _ => None,
        },
        Body::CommBAltitude(b) | Body::CommBIdentity(b) => {
            let s = &b.surveillance;
            match (key, bds) {
                ("altitude", _) => int(s.altitude_ft),
                ("squawk", _) => s.squawk.map(|q| q.to_string() == want),
                ("callsign", Some("BDS20")) => Some(
                    commb::bds20_identification(&b.mb)
                        .is_some_and(|c| name(core::str::from_utf8(&c.0).unwrap())),
                ),
                ("selected_altitude_mcp", Some("BDS40")) => {
                    int(commb::bds40(&b.mb).selected_altitude_mcp_ft)
                }
                ("selected_altitude_fms", Some("BDS40")) => {
                    int(commb::bds40(&b.mb).selected_altitude_fms_ft)
                }
                ("baro_pressure_setting", Some("BDS40")) => {
                    float(commb::bds40(&b.mb).baro_setting_hpa)
                }
                ("roll", Some("BDS50")) => float(commb::bds50(&b.mb).roll_deg),
                ("true_track", Some("BDS50")) => float(commb::bds50(&b.mb).true_track_deg),
                ("groundspeed", Some("BDS50")) => int(commb::bds50(&b.mb).ground_speed_kt),
                ("track_rate", Some("BDS50")) => float(commb::bds50(&b.mb).track_rate_deg_s),
                ("true_airspeed", Some("BDS50")) => int(commb::bds50(&b.mb).true_airspeed_kt),
                ("magnetic_heading", Some("BDS60")) => {
                    float(commb::bds60(&b.mb).magnetic_heading_deg)
                }
                ("indicated_airspeed", Some("BDS60")) => {
                    int(commb::bds60(&b.mb).indicated_airspeed_kt)
                }
                ("mach", Some("BDS60")) => float(commb::bds60(&b.mb).mach),
                ("baro_vertical_rate", Some("BDS60")) => {
                    int(commb::bds60(&b.mb).baro_vertical_rate_fpm)
                }
                ("inertial_vertical_rate", Some("BDS60")) => {
                    int(commb::bds60(&b.mb).inertial_vertical_rate_fpm)
                }
                _ => None,
            }
        }
        _ => None,
    }
}

#[test]
fn every_golden_field_matches() {
    let opts = DecodeOptions::default();
    let (mut messages, mut compared, mut skipped) = (0, 0, 0);
    let mut failures = Vec::new();
    for line in GOLDEN
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        let mut cols = line.split('\t');
        let hex = cols.next().unwrap();
        let fields: Vec<(&str, &str)> = cols.map(|c| c.split_once('=').unwrap()).collect();
        let bds = fields.iter().find(|(k, _)| *k == "bds").map(|(_, v)| *v);
        messages += 1;
        let msg = match modes::decode(&hex_bytes(hex), &opts) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{hex}: {e}"));
                continue;
            }
        };
        assert_eq!(
            msg.crc_fixed_bits, 0,
            "{hex}: golden messages are error-free"
        );
        for (key, want) in fields {
            if NOT_PRODUCED.iter().any(|(k, _)| *k == key) {
                skipped += 1;
                continue;
            }
            match produced(&msg, bds, key, want) {
                Some(true) => compared += 1,
                Some(false) => failures.push(format!("{hex}: {key} want {want}, got {msg:?}")),
                None => failures.push(format!("{hex}: {key}={want} not produced")),
            }
        }
    }
    assert_eq!(messages, 600);
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
    println!(
        "{messages} messages, {compared} fields matched, {skipped} not produced ({NOT_PRODUCED:?})"
    );
    assert!(compared > 3000, "only {compared} fields compared");
}
