//! UAT downlink decoding against the reference decodes of `../shared/captures/README.md`
//! (legacy dump978 `uat2text` output) and the whole dump978 sample capture.

use trajair_core::framing::{Dump978Framer, FrameKind};
use trajair_core::uat::{
    decode_downlink, emitter_category_description, recognise_uplink, AddressQualifier, AirGround,
    AltitudeType, Identity, UatCounts, UatError, Velocity, VerticalRateSource,
};

fn hex(s: &str) -> std::vec::Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn basic_reference_decode_matches_uat2text() {
    // captures/README.md: A042FF, NIC 9, 28.0774 / -81.5924, 34875 ft baro,
    // N/S +485 kt, E/W -23 kt, VR +832 fpm baro.
    let d = decode_downlink(&hex("00A042FF27EEAD8BF52059C9079A0C40EF00")).unwrap();
    assert_eq!(d.header.payload_type, 0);
    assert_eq!(d.header.address_qualifier, AddressQualifier::AdsbIcao);
    assert_eq!(d.header.address, 0xA042FF);
    let sv = d.state_vector.unwrap();
    assert_eq!(sv.nic, 9);
    let (lat, lon) = sv.position.unwrap();
    assert!((lat - 28.0774).abs() < 5e-5, "{lat}");
    assert!((lon - -81.5924).abs() < 5e-5, "{lon}");
    assert_eq!(sv.altitude_type, AltitudeType::Baro);
    assert_eq!(sv.altitude_ft, Some(34_875));
    assert_eq!(sv.air_ground, AirGround::AirborneSubsonic);
    assert_eq!(
        sv.velocity,
        Velocity::Airborne {
            north_kt: Some(485),
            east_kt: Some(-23),
            vertical_rate_source: VerticalRateSource::Baro,
            vertical_rate_fpm: Some(832),
        }
    );
    // uat2text prints track 357 for this frame (adsb.md §2.3).
    let track = sv.velocity.track_deg().unwrap();
    assert!((track - 357.285).abs() < 0.01, "{track}");
    assert!((sv.velocity.ground_speed_kt().unwrap() - 485.545).abs() < 0.01);
    assert!(d.mode_status.is_none() && d.aux_state_vector.is_none());
    assert_eq!(d.altitude_baro_ft(), Some(34_875));
    assert_eq!(d.altitude_geom_ft(), None);
}

#[test]
fn long_reference_decode_matches_uat2text() {
    // captures/README.md: callsign N116FE, "Medium Wake 7000-34000 kg", UAT version 2,
    // SIL 3, NACp 10, NACv 2, NICbaro 1, secondary altitude 37050 ft geometric.
    let d = decode_downlink(&hex(
        "08A042FF27EF018BF51C59C9079A0C40EB1019073F5D440B8EA5E280005F30000000",
    ))
    .unwrap();
    assert_eq!(d.header.payload_type, 1);
    assert_eq!(d.header.address, 0xA042FF);
    let ms = d.mode_status.clone().unwrap();
    assert_eq!(
        ms.identity,
        Some(Identity::Callsign("N116FE".try_into().unwrap()))
    );
    assert_eq!(ms.emitter_category, 2);
    assert_eq!(
        emitter_category_description(ms.emitter_category),
        "Medium Wake 7000-34000 kg"
    );
    assert_eq!(ms.uat_version, 2);
    assert_eq!(ms.sil, 3);
    assert_eq!(ms.nac_p, 10);
    assert_eq!(ms.nac_v, 2);
    assert!(ms.nic_baro);
    assert_eq!(ms.emergency, 0);
    let aux = d.aux_state_vector.unwrap();
    assert_eq!(aux.altitude_type, AltitudeType::Geometric);
    assert_eq!(aux.altitude_ft, Some(37_050));
    assert_eq!(d.altitude_geom_ft(), Some(37_050));
    let sv = d.state_vector.unwrap();
    assert_eq!(sv.altitude_type, AltitudeType::Baro);
    assert!(sv.position.is_some());
}

#[test]
fn wrong_lengths_are_typed_errors() {
    assert_eq!(decode_downlink(&[0; 17]), Err(UatError::WrongLength(17)));
    assert_eq!(decode_downlink(&[]), Err(UatError::WrongLength(0)));
    let mut long_type0 = [0u8; 34];
    long_type0[1] = 1;
    assert_eq!(
        decode_downlink(&long_type0),
        Err(UatError::LengthMismatch {
            payload_type: 0,
            len: 34
        })
    );
    assert_eq!(recognise_uplink(&[0; 431]), Err(UatError::WrongLength(431)));
}

#[test]
#[ignore = "needs ../shared"]
fn dump978_sample_decodes_every_downlink_and_counts_uplinks() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/captures/uat/dump978-sample.txt"
    );
    let bytes = std::fs::read(path).unwrap();
    let mut framer = Dump978Framer::new();
    let mut counts = UatCounts::default();
    let mut addresses = std::collections::BTreeMap::new();
    let mut failures = std::vec::Vec::new();
    framer.push(&bytes, |f| match f.kind {
        FrameKind::UatDownlink => {
            let r = decode_downlink(f.data);
            counts.record_downlink(&r);
            match r {
                Ok(d) => {
                    addresses.insert(d.header.address, d.header.address_qualifier);
                }
                Err(e) => failures.push(e),
            }
        }
        FrameKind::UatUplink => counts.record_uplink(&recognise_uplink(f.data)),
        other => panic!("unexpected {other:?}"),
    });
    assert!(failures.is_empty(), "{failures:?}");
    assert_eq!(counts.downlinks, 439);
    assert_eq!(counts.uplinks, 704);
    assert_eq!(counts.errors, 0);
    // captures/README.md and adsb.md §2.2: payload types 0/1/2 = 169/192/78; 23 addresses:
    // 8 ADS-B ICAO, 1 TIS-B ICAO, 14 TIS-B track files.
    assert_eq!(&counts.payload_types[..3], &[169, 192, 78]);
    assert_eq!(addresses.len(), 23);
    let n = |q| addresses.values().filter(|&&v| v == q).count();
    assert_eq!(n(AddressQualifier::AdsbIcao), 8);
    assert_eq!(n(AddressQualifier::TisbIcao), 1);
    assert_eq!(n(AddressQualifier::TisbTrackFile), 14);
}

/// Every downlink of the dump978 sample against legacy dump978 `uat2text` (built from
/// flightaware/dump978 `legacy/`, commit 41516d8), whose output is turned into
/// `tests/fixtures/framing/dump978-sample.uat2text.tsv` (one row per downlink, capture order).
#[test]
#[ignore = "needs ../shared"]
fn dump978_sample_matches_uat2text_field_by_field() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/captures/uat/dump978-sample.txt"
    );
    let bytes = std::fs::read(path).unwrap();
    let golden = include_str!("fixtures/framing/dump978-sample.uat2text.tsv");
    let mut rows = golden.lines();
    let header: std::vec::Vec<&str> = rows.next().unwrap().split('\t').collect();
    let rows: std::vec::Vec<std::collections::HashMap<&str, &str>> = rows
        .map(|l| header.iter().copied().zip(l.split('\t')).collect())
        .collect();
    assert_eq!(rows.len(), 439);

    let mut framer = Dump978Framer::new();
    let mut downlinks = std::vec::Vec::new();
    framer.push(&bytes, |f| {
        if f.kind == FrameKind::UatDownlink {
            downlinks.push(decode_downlink(f.data).unwrap());
        }
    });
    assert_eq!(downlinks.len(), 439);
    let mut compared = 0usize;
    for (i, (d, row)) in downlinks.iter().zip(&rows).enumerate() {
        let num = |k: &str| row[k].parse::<f64>().ok();
        let mut check = |what: &str, ok: bool| {
            assert!(
                ok,
                "downlink {i}: {what} differs: ours {d:?} vs uat2text {row:?}"
            );
            compared += 1;
        };
        check(
            "type",
            num("mdb_type") == Some(f64::from(d.header.payload_type)),
        );
        check(
            "address",
            row["address"] == std::format!("{:06X}", d.header.address),
        );
        let kind = match d.header.address_qualifier {
            AddressQualifier::AdsbIcao => "ICAO_address_via_ADS-B",
            AddressQualifier::TisbIcao => "ICAO_address_via_TIS-B",
            AddressQualifier::TisbTrackFile => "TIS-B_track_file_address",
            _ => "other",
        };
        check("qualifier", row["addr_kind"] == kind);
        let sv = d.state_vector.unwrap();
        check("nic", num("nic") == Some(f64::from(sv.nic)));
        match sv.position {
            Some((lat, lon)) => {
                check("lat", (num("lat").unwrap() - lat).abs() <= 0.00005 + 1e-9);
                check("lon", (num("lon").unwrap() - lon).abs() <= 0.00005 + 1e-9);
            }
            None => check("no position", row["lat"] == "-"),
        }
        check("alt", num("alt") == sv.altitude_ft.map(f64::from));
        let alt_type = match sv.altitude_type {
            AltitudeType::Baro => "barometric",
            AltitudeType::Geometric => "geometric",
        };
        check("alt type", row["alt_type"] == alt_type || row["alt"] == "-");
        if let Velocity::Airborne {
            north_kt,
            east_kt,
            vertical_rate_source,
            vertical_rate_fpm,
        } = sv.velocity
        {
            check("ns", num("ns") == north_kt.map(f64::from));
            check("ew", num("ew") == east_kt.map(f64::from));
            check("vr", num("vr") == vertical_rate_fpm.map(f64::from));
            if vertical_rate_fpm.is_some() {
                let src = match vertical_rate_source {
                    VerticalRateSource::Baro => "barometric",
                    VerticalRateSource::Geometric => "geometric",
                };
                check("vr source", row["vr_src"] == src);
            }
            // uat2text prints whole knots and degrees.
            if let (Some(t), Some(ours)) = (num("track"), sv.velocity.track_deg()) {
                let diff = (t - ours).abs();
                check("track", diff <= 1.0 || diff >= 359.0);
            }
            if let (Some(s), Some(ours)) = (num("speed"), sv.velocity.ground_speed_kt()) {
                check("speed", (s - ours).abs() <= 1.0);
            }
        } else {
            panic!("downlink {i}: the sample has airborne targets only");
        }
        if d.header.address_qualifier.is_rebroadcast() {
            check("site", num("site") == sv.tisb_site_id.map(f64::from));
        } else {
            check("utc", (row["utc"] == "yes") == sv.utc_coupled.unwrap());
        }
        match &d.mode_status {
            None => check("no MS", row["callsign"] == "-"),
            Some(ms) => {
                let ours = match &ms.identity {
                    None => std::string::String::from("unavailable"),
                    Some(Identity::Callsign(c)) => c.as_str().into(),
                    Some(Identity::Squawk(s)) => std::format!("squawk_{s:04x}"),
                    Some(Identity::FlightPlanId(c)) => std::format!("squawk_{c}"),
                };
                check("callsign", row["callsign"] == ours);
                let strip = |s: &str| s.replace(['_', ' '], "");
                check(
                    "emitter",
                    strip(row["emitter"])
                        == strip(emitter_category_description(ms.emitter_category)),
                );
                check(
                    "emergency",
                    row["emergency"] == "No_emergency" && ms.emergency == 0,
                );
                check("version", num("version") == Some(f64::from(ms.uat_version)));
                check("sil", num("sil") == Some(f64::from(ms.sil)));
                check("mso", num("mso") == Some(f64::from(ms.transmit_mso)));
                check("nacp", num("nacp") == Some(f64::from(ms.nac_p)));
                check("nacv", num("nacv") == Some(f64::from(ms.nac_v)));
                check(
                    "nicbaro",
                    num("nicbaro") == Some(f64::from(u8::from(ms.nic_baro))),
                );
                // uat2text names bits 27.1 / 27.2 by their DO-282A names (CDTI, ACAS);
                // DO-282B calls them UAT IN and 1090ES IN.
                let caps = row["capabilities"];
                check("27.1", caps.contains("CDTI") == ms.uat_in);
                check("27.2", caps.contains("ACAS") == ms.es_in);
            }
        }
        match d.aux_state_vector {
            None => check("no AUXSV", row["sec_alt"] == "-"),
            Some(aux) => match aux.altitude_ft {
                None => check("AUXSV n/a", row["sec_alt"] == "unavailable"),
                Some(ft) => {
                    check("sec alt", num("sec_alt") == Some(f64::from(ft)));
                    let t = match aux.altitude_type {
                        AltitudeType::Baro => "barometric",
                        AltitudeType::Geometric => "geometric",
                    };
                    check("sec alt type", row["sec_alt_type"] == t);
                }
            },
        }
    }
    assert!(compared > 439 * 15, "{compared} fields compared");
    std::println!("{compared} fields of 439 downlinks match uat2text");
}

#[test]
#[ignore = "needs ../shared"]
fn first_uplink_header_matches_uat2text() {
    // uat2text on the first uplink of the sample: site +37.3227 / -121.7550 "(possibly
    // invalid)", UTC coupled, slot ID 7, TIS-B site ID 11.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/captures/uat/dump978-sample.txt"
    );
    let bytes = std::fs::read(path).unwrap();
    let mut framer = Dump978Framer::new();
    let mut first = None;
    framer.push(&bytes, |f| {
        if f.kind == FrameKind::UatUplink && first.is_none() {
            first = Some(recognise_uplink(f.data).unwrap());
        }
    });
    let h = first.unwrap();
    assert!((h.station.0 - 37.3227).abs() < 5e-5 && (h.station.1 - -121.7550).abs() < 5e-5);
    assert!(!h.position_valid);
    assert!(h.utc_coupled);
    assert_eq!((h.slot_id, h.tisb_site_id), (7, 11));
}
