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
        Identity::Callsign("N116FE".try_into().unwrap())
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
