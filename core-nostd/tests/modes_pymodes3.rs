//! The Mode S decoder against pyModeS 3.6.1 on the distinct frames of a real Beast capture
//! (ulss7, 11 aircraft: DF0/4/5/11/16/17/20/21, ES TC 4/11/12/18/19/28/29/31) and of the
//! pyModeS ADS-B sample. Fixture `fixtures/modes/pymodes361.tsv` (its header names the
//! sources). Every field pyModeS printed is compared, except those in `NOT_PRODUCED`.

use trajair_core::modes::{
    self, commb,
    es::{self, AirspeedType, AltitudeSource, VelocityKind},
    AcasBody, Body, DecodeOptions, Me, SurveillanceBody, VerticalStatus,
};

const FIXTURE: &str = include_str!("fixtures/modes/pymodes361.tsv");

/// Fields pyModeS prints that this decoder deliberately does not produce.
const NOT_PRODUCED: &[(&str, &str)] = &[(
    "bds(DF20/21)",
    "pyModeS guesses the Comm-B register from value plausibility (BDS inference); \
     here a register is read only when its number is known (commb::candidates, a \
     plausibility screen, is tested against these labels in modes_commb_candidates)",
)];

fn hex_bytes(hex: &str) -> Vec<u8> {
    (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

fn reg(r: (u8, u8)) -> String {
    format!("{},{:X}", r.0, r.1)
}

/// The decoder's value of `key` rendered as pyModeS prints it; `None` = not produced.
fn value(msg: &modes::Message, bds: Option<&str>, key: &str) -> Option<String> {
    fn opt<T: ToString>(v: Option<T>) -> String {
        v.map_or("None".to_string(), |v| v.to_string())
    }
    let b = |v: bool| u8::from(v).to_string();
    let py_bool = |v: bool| {
        if v {
            "True".to_string()
        } else {
            "False".to_string()
        }
    };
    match key {
        "df" => return Some(msg.df.to_string()),
        "icao" => return Some(format!("{:06X}", msg.address)),
        _ => {}
    }
    let acas = |a: &AcasBody| -> Option<String> {
        Some(match key {
            "vertical_status" => match a.vs {
                VerticalStatus::Airborne => "airborne".into(),
                VerticalStatus::Ground => "on_ground".into(),
            },
            "cross_link_capability" => b(a.cc),
            "sensitivity_level" => a.sl.to_string(),
            "reply_information" => a.ri.to_string(),
            "altitude" => opt(a.altitude_ft),
            _ => return None,
        })
    };
    let surv = |s: &SurveillanceBody| -> Option<String> {
        Some(match key {
            "flight_status" => s.fs.0.to_string(),
            "downlink_request" => s.dr.to_string(),
            "utility_message" => s.um.to_string(),
            "altitude" => opt(s.altitude_ft),
            "squawk" => opt(s.squawk),
            _ => return None,
        })
    };
    match &msg.body {
        Body::ShortAcas(a) => acas(a),
        Body::LongAcas { acas: a, mv } => {
            if key == "mv" {
                Some(mv.iter().map(|x| format!("{x:02X}")).collect())
            } else {
                acas(a)
            }
        }
        Body::AltitudeReply(s) | Body::IdentityReply(s) => surv(s),
        Body::AllCall { ca, .. } => (key == "capability").then(|| ca.to_string()),
        Body::CommBAltitude(c) | Body::CommBIdentity(c) => {
            if let Some(v) = surv(&c.surveillance) {
                return Some(v);
            }
            let mb = &c.mb;
            match (bds?, key) {
                ("1,0", k) => {
                    let r = commb::bds10_capability(mb)?;
                    Some(match k {
                        "config" => py_bool(r.configuration),
                        "overlay_command_capability" => py_bool(r.overlay_command_capability),
                        "acas_operational" => py_bool(r.acas_operational),
                        "mode_s_subnetwork_version" => r.subnetwork_version.to_string(),
                        "transponder_level5" => py_bool(r.level5),
                        "mode_s_specific_services" => py_bool(r.specific_services),
                        "uplink_elm_throughput" => r.uplink_elm_throughput.to_string(),
                        "downlink_elm_throughput" => r.downlink_elm_throughput.to_string(),
                        "aircraft_identification_capability" => {
                            py_bool(r.identification_capability)
                        }
                        "squitter_capability" => py_bool(r.squitter_capability),
                        "surveillance_identifier_code" => py_bool(r.surveillance_identifier_code),
                        "common_usage_gicb_capability" => py_bool(r.common_usage_gicb_capability),
                        "acas_hybrid_surveillance" => py_bool(r.acas_hybrid_surveillance),
                        "acas_resolution_advisory" => py_bool(r.acas_resolution_advisory),
                        "acas_rtca_version" => r.acas_rtca_version.to_string(),
                        "dte_status" => r.dte_status.to_string(),
                        _ => return None,
                    })
                }
                ("1,7", "supported_bds") => {
                    let bits = commb::bds17_supported(mb);
                    let list: Vec<String> = commb::BDS17_REGISTERS
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| bits & (1 << (23 - i)) != 0)
                        .map(|(_, r)| reg(*r))
                        .collect();
                    Some(list.join(","))
                }
                ("2,0", "callsign") => {
                    commb::bds20_identification(mb).map(|c| c.trimmed().to_string())
                }
                ("4,0", k) => {
                    let r = commb::bds40(mb);
                    match k {
                        "selected_altitude_mcp" => Some(opt(r.selected_altitude_mcp_ft)),
                        "selected_altitude_fms" => Some(opt(r.selected_altitude_fms_ft)),
                        "baro_pressure_setting" => Some(opt(r.baro_setting_hpa)),
                        _ => None,
                    }
                }
                ("5,0", k) => {
                    let r = commb::bds50(mb);
                    match k {
                        "roll" => Some(opt(r.roll_deg)),
                        "true_track" => Some(opt(r.true_track_deg)),
                        "groundspeed" => Some(opt(r.ground_speed_kt)),
                        "track_rate" => Some(opt(r.track_rate_deg_s)),
                        "true_airspeed" => Some(opt(r.true_airspeed_kt)),
                        _ => None,
                    }
                }
                ("6,0", k) => {
                    let r = commb::bds60(mb);
                    match k {
                        "magnetic_heading" => Some(opt(r.magnetic_heading_deg)),
                        "indicated_airspeed" => Some(opt(r.indicated_airspeed_kt)),
                        "mach" => Some(opt(r.mach)),
                        "baro_vertical_rate" => Some(opt(r.baro_vertical_rate_fpm)),
                        "inertial_vertical_rate" => Some(opt(r.inertial_vertical_rate_fpm)),
                        _ => None,
                    }
                }
                _ => None,
            }
        }
        Body::ExtendedSquitter { me, .. } => es_value(me, key),
        Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => es_value(me, key),
        Body::ExtendedSquitterNonTransponder { me: None, .. } => None,
    }
}

fn es_value(me: &Me, key: &str) -> Option<String> {
    fn opt<T: ToString>(v: Option<T>) -> String {
        v.map_or("None".to_string(), |v| v.to_string())
    }
    let b = |v: bool| u8::from(v).to_string();
    let py_bool = |v: bool| {
        if v {
            "True".to_string()
        } else {
            "False".to_string()
        }
    };
    let tc = me.type_code();
    match key {
        "typecode" => return Some(tc.to_string()),
        "bds" => return es::register_of_type_code(tc).map(reg),
        _ => {}
    }
    Some(match (me, key) {
        (Me::Identification { category, .. }, "category") => category.to_string(),
        (Me::Identification { callsign, .. }, "callsign") => callsign.trimmed().to_string(),
        (Me::AirbornePosition { altitude_ft, .. }, "altitude") => opt(*altitude_ft),
        (
            Me::AirbornePosition {
                surveillance_status,
                ..
            },
            "surveillance_status",
        ) => surveillance_status.to_string(),
        (Me::AirbornePosition { nic_b, .. }, "nic_b") => b(*nic_b),
        (Me::AirbornePosition { odd, .. } | Me::SurfacePosition { odd, .. }, "cpr_format") => {
            b(*odd)
        }
        (Me::AirbornePosition { lat_cpr, .. } | Me::SurfacePosition { lat_cpr, .. }, "cpr_lat") => {
            lat_cpr.to_string()
        }
        (Me::AirbornePosition { lon_cpr, .. } | Me::SurfacePosition { lon_cpr, .. }, "cpr_lon") => {
            lon_cpr.to_string()
        }
        (Me::AirbornePosition { .. } | Me::SurfacePosition { .. }, "nuc_p") => opt(es::nuc_p(tc)),
        (Me::Velocity { subtype, .. }, "subtype") => subtype.to_string(),
        (Me::Velocity { nac_v, .. }, "nac_v") => nac_v.to_string(),
        // pyModeS prints the ground speed truncated to whole knots.
        (Me::Velocity { speed, .. }, "groundspeed") => opt(speed.ground_speed_kt().map(truncate)),
        (Me::Velocity { speed, .. }, "track") => opt(speed.track_deg()),
        (
            Me::Velocity {
                speed: VelocityKind::Air { heading_deg, .. },
                ..
            },
            "heading",
        ) => opt(*heading_deg),
        (
            Me::Velocity {
                speed: VelocityKind::Air { airspeed_kt, .. },
                ..
            },
            "airspeed",
        ) => opt(*airspeed_kt),
        (
            Me::Velocity {
                speed: VelocityKind::Air { airspeed_type, .. },
                ..
            },
            "airspeed_type",
        ) => match airspeed_type {
            AirspeedType::Indicated => "IAS".into(),
            AirspeedType::True => "TAS".into(),
        },
        (
            Me::Velocity {
                vertical_rate_source,
                ..
            },
            "vr_source",
        ) => match vertical_rate_source {
            AltitudeSource::Baro => "BARO".into(),
            AltitudeSource::Gnss => "GNSS".into(),
        },
        (
            Me::Velocity {
                vertical_rate_fpm, ..
            },
            "vertical_rate",
        ) => opt(*vertical_rate_fpm),
        (
            Me::Velocity {
                gnss_baro_diff_ft, ..
            },
            "geo_minus_baro",
        ) => opt(*gnss_baro_diff_ft),
        (Me::AircraftStatus { .. }, "subtype") => "1".into(),
        (Me::AircraftStatus { emergency, .. }, "emergency_state") => emergency.to_string(),
        (Me::AircraftStatus { squawk, .. }, "squawk") => squawk.to_string(),
        (Me::TargetState { .. }, "subtype") => "1".into(),
        (
            Me::TargetState {
                selected_altitude_ft,
                ..
            },
            "selected_altitude",
        ) => opt(*selected_altitude_ft),
        (
            Me::TargetState {
                selected_altitude_fms,
                ..
            },
            "selected_altitude_source",
        ) => {
            if *selected_altitude_fms {
                "FMS".into()
            } else {
                "MCP/FCU".into()
            }
        }
        (Me::TargetState { qnh_hpa, .. }, "baro_pressure_setting") => opt(*qnh_hpa),
        (
            Me::TargetState {
                selected_heading_deg,
                ..
            },
            "selected_heading",
        ) => opt(*selected_heading_deg),
        (Me::TargetState { nac_p, .. }, "nac_p") => nac_p.to_string(),
        (Me::TargetState { nic_baro, .. }, "nic_baro") => b(*nic_baro),
        (Me::TargetState { sil, .. }, "sil") => sil.to_string(),
        (Me::TargetState { modes, .. }, "tcas_operational") => py_bool(modes.tcas_operational),
        (Me::TargetState { modes, .. }, k) => {
            let flag = match k {
                "autopilot" => modes.autopilot,
                "vnav_mode" => modes.vnav,
                "altitude_hold_mode" => modes.altitude_hold,
                "approach_mode" => modes.approach,
                "lnav_mode" => modes.lnav,
                _ => return None,
            };
            opt(modes.mode_bits_valid.then(|| py_bool(flag)))
        }
        (Me::OperationalStatus { kind, .. }, "subtype") => match kind {
            es::OperationalKind::Airborne => "0".into(),
            es::OperationalKind::Surface { .. } => "1".into(),
        },
        (Me::OperationalStatus { version, .. }, "version") => version.to_string(),
        (
            Me::OperationalStatus {
                nic_supplement_a, ..
            },
            "nic_supplement_a",
        ) => opt(nic_supplement_a.map(b)),
        (Me::OperationalStatus { nac_p, .. }, "nac_p") => opt(*nac_p),
        (Me::OperationalStatus { sil, .. }, "sil") => opt(*sil),
        (Me::OperationalStatus { hrd, .. }, "hrd") => opt(hrd.map(b)),
        (
            Me::OperationalStatus {
                capability_class, ..
            },
            "capability_class",
        ) => capability_class.to_string(),
        (
            Me::OperationalStatus {
                operational_mode, ..
            },
            "operational_mode",
        ) => operational_mode.to_string(),
        (Me::OperationalStatus { nic_baro, .. }, "nic_baro") => opt(nic_baro.map(b)),
        (Me::OperationalStatus { sil_supplement, .. }, "sil_supplement") => {
            opt(sil_supplement.map(b))
        }
        _ => return None,
    })
}

fn truncate(v: f32) -> i64 {
    f64::from(v).floor() as i64
}

/// Numbers compare within 1e-4 (pyModeS computes in f64, the core in f32; every LSB
/// involved is >= 0.004), everything else as text.
fn same(got: &str, want: &str) -> bool {
    match (got.parse::<f64>(), want.parse::<f64>()) {
        (Ok(g), Ok(w)) => (g - w).abs() <= 1e-4 * w.abs().max(1.0),
        _ => got == want,
    }
}

#[test]
fn every_pymodes3_field_matches() {
    let opts = DecodeOptions::default();
    let (mut messages, mut compared, mut skipped) = (0usize, 0usize, 0usize);
    let mut failures = Vec::new();
    for line in FIXTURE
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
        for (key, want) in fields {
            if key == "bds" && matches!(msg.df, 20 | 21) {
                skipped += 1;
                continue;
            }
            match value(&msg, bds, key) {
                Some(got) if same(&got, want) => compared += 1,
                Some(got) => failures.push(format!("{hex}: {key} want {want} got {got}")),
                None => failures.push(format!("{hex}: {key}={want} not produced")),
            }
        }
    }
    assert_eq!(messages, 887);
    assert!(
        failures.is_empty(),
        "{} mismatches:\n{}",
        failures.len(),
        failures.join("\n")
    );
    println!("{messages} messages, {compared} fields match, {skipped} skipped: {NOT_PRODUCED:?}");
    assert!(compared >= 7900, "only {compared} fields compared");
}
