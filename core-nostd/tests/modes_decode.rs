//! Behaviour of `modes::decode` on worked examples (the-1090mhz-riddle, values confirmed
//! with pyModeS 3.6.1, see ../shared/docs/reference/adsb.md §2.1), on frames built here from
//! the field layouts, and under CRC damage (repair, rejection).

use trajair_core::modes::{
    self, crc,
    es::{self, AddressType, AirspeedType, AltitudeSource, ControlField, VelocityKind},
    AddressSource, Body, DecodeOptions, Me, ModeSError, Squawk,
};

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
        .collect()
}

fn decode(s: &str) -> modes::Message {
    modes::decode(&hex(s), &DecodeOptions::default()).unwrap_or_else(|e| panic!("{s}: {e}"))
}

fn me_of(msg: &modes::Message) -> Me {
    match msg.body {
        Body::ExtendedSquitter { me, .. } => me,
        Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => me,
        ref other => panic!("not an ES: {other:?}"),
    }
}

/// Builds a 56-bit ME from (first bit (1-based), length, value) fields.
fn me_bits(fields: &[(u32, u32, u64)]) -> [u8; 7] {
    let mut w = 0u64;
    for &(first, len, v) in fields {
        assert!(v < (1 << len));
        w |= v << (57 - first - len);
    }
    let b = w.to_be_bytes();
    [b[1], b[2], b[3], b[4], b[5], b[6], b[7]]
}

/// A DF17/18 frame with a correct parity.
fn es_frame(df: u8, ca_or_cf: u8, address: u32, me: [u8; 7]) -> [u8; 14] {
    let mut f = [0u8; 14];
    f[0] = (df << 3) | ca_or_cf;
    f[1..4].copy_from_slice(&address.to_be_bytes()[1..]);
    f[4..11].copy_from_slice(&me);
    let p = crc::checksum(&f[..11]);
    f[11..].copy_from_slice(&p.to_be_bytes()[1..]);
    f
}

#[test]
fn identification() {
    let m = decode("8D4840D6202CC371C32CE0576098");
    assert_eq!((m.df, m.address, m.crc_fixed_bits), (17, 0x4840D6, 0));
    assert_eq!(m.address_source, AddressSource::Announced);
    let Body::ExtendedSquitter { ca, me } = m.body else {
        panic!()
    };
    assert_eq!(ca, 5);
    let Me::Identification {
        tc,
        category,
        callsign,
    } = me
    else {
        panic!("{me:?}")
    };
    assert_eq!((tc, category, callsign.trimmed()), (4, 0, "KLM1023"));
    assert_eq!(es::emitter_category_code(4, 3), Some(0xA3));
    assert_eq!(es::emitter_category_code(1, 2), Some(0xD2));
    assert_eq!(es::emitter_category_code(5, 2), None);
}

#[test]
fn airborne_position_cpr_fields() {
    let even = me_of(&decode("8D40621D58C382D690C8AC2863A7"));
    let odd = me_of(&decode("8D40621D58C386435CC412692AD6"));
    match (even, odd) {
        (
            Me::AirbornePosition {
                tc: 11,
                altitude_ft: Some(38000),
                odd: false,
                lat_cpr: 93000,
                lon_cpr: 51372,
                altitude_source: AltitudeSource::Baro,
                ..
            },
            Me::AirbornePosition {
                tc: 11,
                altitude_ft: Some(38000),
                odd: true,
                lat_cpr: 74158,
                lon_cpr: 50194,
                ..
            },
        ) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn gnss_position_uses_gnss_source() {
    // TC 20, AC12 with Q=1 and n=1040 -> 25000 ft.
    let n = (25_000 + 1000) / 25; // 11-bit count
    let ac12 = ((n & 0x7F0) << 1) | 0x10 | (n & 0xF);
    let me = me_bits(&[
        (1, 5, 20),
        (9, 12, ac12),
        (22, 1, 1),
        (23, 17, 12345),
        (40, 17, 54321),
    ]);
    let m = modes::decode(&es_frame(17, 5, 0xABCDEF, me), &DecodeOptions::default()).unwrap();
    match me_of(&m) {
        Me::AirbornePosition {
            tc: 20,
            altitude_ft: Some(25000),
            altitude_source: AltitudeSource::Gnss,
            odd: true,
            lat_cpr: 12345,
            lon_cpr: 54321,
            ..
        } => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn surface_position() {
    let me = me_of(&decode("8C4841753A9A153237AEF0F275BE"));
    let Me::SurfacePosition {
        tc,
        movement,
        track_deg,
        odd,
        lat_cpr,
        lon_cpr,
        ..
    } = me
    else {
        panic!("{me:?}")
    };
    assert_eq!(
        (tc, movement, odd, lat_cpr, lon_cpr),
        (7, 41, true, 39195, 110320)
    );
    assert_eq!(es::movement_speed_kt(movement), Some(17.0));
    assert_eq!(track_deg, Some(92.8125));
    assert_eq!(es::movement_speed_kt(0), None);
    assert_eq!(es::movement_speed_kt(1), Some(0.0));
    assert_eq!(es::movement_speed_kt(124), Some(175.0));
    assert_eq!(es::movement_speed_kt(125), None);
}

#[test]
fn velocity_ground_speed_subtype1() {
    let me = me_of(&decode("8D485020994409940838175B284F"));
    let Me::Velocity {
        subtype,
        speed,
        vertical_rate_fpm,
        vertical_rate_source,
        gnss_baro_diff_ft,
        ..
    } = me
    else {
        panic!()
    };
    assert_eq!(subtype, 1);
    assert_eq!(speed.ground_speed_kt().unwrap().floor(), 159.0);
    assert!((speed.track_deg().unwrap() - 182.880_38).abs() < 1e-3);
    assert_eq!(vertical_rate_fpm, Some(-832));
    assert_eq!(vertical_rate_source, AltitudeSource::Gnss);
    assert_eq!(gnss_baro_diff_ft, Some(550));
}

#[test]
fn velocity_airspeed_subtype3() {
    let me = me_of(&decode("8DA05F219B06B6AF189400CBC33F"));
    let Me::Velocity {
        subtype: 3,
        speed,
        vertical_rate_fpm,
        vertical_rate_source,
        gnss_baro_diff_ft,
        ..
    } = me
    else {
        panic!()
    };
    assert_eq!(
        speed,
        VelocityKind::Air {
            heading_deg: Some(243.984_38),
            airspeed_kt: Some(375),
            airspeed_type: AirspeedType::True
        }
    );
    assert_eq!(
        (vertical_rate_fpm, vertical_rate_source, gnss_baro_diff_ft),
        (Some(-2304), AltitudeSource::Baro, None)
    );
}

#[test]
fn velocity_supersonic_subtypes_scale_by_four() {
    // Subtype 2: east raw 101 (west flag 0), north raw 1 (south flag 1): 400 kt east, 0 north.
    let me = me_bits(&[
        (1, 5, 19),
        (6, 3, 2),
        (14, 1, 0),
        (15, 10, 101),
        (25, 1, 1),
        (26, 10, 1),
        (38, 9, 0),
    ]);
    let m = modes::decode(&es_frame(17, 5, 1, me), &DecodeOptions::default()).unwrap();
    let Me::Velocity {
        speed,
        vertical_rate_fpm,
        ..
    } = me_of(&m)
    else {
        panic!()
    };
    assert_eq!(
        speed,
        VelocityKind::Ground {
            east_kt: Some(400),
            north_kt: Some(0)
        }
    );
    assert_eq!(speed.track_deg(), Some(90.0));
    assert_eq!(vertical_rate_fpm, None);
    // Subtype 4: airspeed raw 201 -> 800 kt IAS, heading not available.
    let me = me_bits(&[
        (1, 5, 19),
        (6, 3, 4),
        (14, 1, 0),
        (25, 1, 0),
        (26, 10, 201),
        (37, 1, 0),
        (38, 9, 2),
    ]);
    let m = modes::decode(&es_frame(17, 5, 1, me), &DecodeOptions::default()).unwrap();
    let Me::Velocity {
        speed,
        vertical_rate_fpm,
        ..
    } = me_of(&m)
    else {
        panic!()
    };
    assert_eq!(
        speed,
        VelocityKind::Air {
            heading_deg: None,
            airspeed_kt: Some(800),
            airspeed_type: AirspeedType::Indicated
        }
    );
    assert_eq!(vertical_rate_fpm, Some(64));
    // Subtype 1 with no east-west information: no ground speed.
    let me = me_bits(&[(1, 5, 19), (6, 3, 1), (15, 10, 0), (26, 10, 11)]);
    let m = modes::decode(&es_frame(17, 5, 1, me), &DecodeOptions::default()).unwrap();
    let Me::Velocity { speed, .. } = me_of(&m) else {
        panic!()
    };
    assert_eq!(speed.ground_speed_kt(), None);
}

#[test]
fn aircraft_status_emergency() {
    // TC28 subtype 1, emergency 1 (general), squawk 7700 as ID13: A=7 B=7 C=0 D=0.
    // ID13 bits: C1 A1 C2 A2 C4 A4 X B1 D1 B2 D2 B4 D4.
    let id13 = 0b0_1010_1010_1010u64;
    let me = me_bits(&[(1, 5, 28), (6, 3, 1), (9, 3, 1), (12, 13, id13)]);
    let m = modes::decode(&es_frame(17, 5, 7, me), &DecodeOptions::default()).unwrap();
    let Me::AircraftStatus { emergency, squawk } = me_of(&m) else {
        panic!()
    };
    assert_eq!(emergency, 1);
    assert_eq!(squawk, Squawk(0x7700));
    assert_eq!(squawk.to_string(), "7700");
}

#[test]
fn operational_status_by_version() {
    // Version 0 carries none of the integrity fields.
    let v0 = me_bits(&[(1, 5, 31), (6, 3, 0), (41, 3, 0), (45, 4, 9)]);
    let m = modes::decode(&es_frame(17, 5, 7, v0), &DecodeOptions::default()).unwrap();
    let Me::OperationalStatus {
        version: 0,
        nac_p: None,
        sil: None,
        gva: None,
        ..
    } = me_of(&m)
    else {
        panic!("{:?}", me_of(&m))
    };
    // Version 1: NACp/SIL, no GVA; "not ACAS" bit 11 clear means ACAS operational.
    let v1 = me_bits(&[
        (1, 5, 31),
        (6, 3, 0),
        (41, 3, 1),
        (45, 4, 9),
        (49, 2, 2),
        (51, 2, 3),
    ]);
    let m = modes::decode(&es_frame(17, 5, 7, v1), &DecodeOptions::default()).unwrap();
    let Me::OperationalStatus {
        version: 1,
        nac_p: Some(9),
        sil: Some(3),
        gva: None,
        tcas_operational: Some(true),
        ..
    } = me_of(&m)
    else {
        panic!()
    };
    // Version 2 surface: length/width code, GVA absent (surface), SIL supplement present.
    let v2s = me_bits(&[
        (1, 5, 31),
        (6, 3, 1),
        (21, 4, 0b1011),
        (41, 3, 2),
        (55, 1, 1),
    ]);
    let m = modes::decode(&es_frame(17, 5, 7, v2s), &DecodeOptions::default()).unwrap();
    let me = me_of(&m);
    let Me::OperationalStatus {
        version: 2,
        kind:
            es::OperationalKind::Surface {
                length_width: 0b1011,
                ..
            },
        gva: None,
        sil_supplement: Some(true),
        nic_baro: None,
        ..
    } = me
    else {
        panic!("{me:?}")
    };
}

#[test]
fn target_state_v2() {
    // selected altitude raw 1094 -> 34976 ft (MCP), QNH raw 267 -> 1012.8 hPa, heading 90 deg.
    let me = me_bits(&[
        (1, 5, 29),
        (6, 2, 1),
        (10, 11, 1094),
        (21, 9, 267),
        (30, 1, 1),
        (31, 9, 128),
        (40, 4, 10),
        (47, 1, 1),
        (48, 1, 1),
        (50, 1, 1),
    ]);
    let m = modes::decode(&es_frame(17, 5, 7, me), &DecodeOptions::default()).unwrap();
    let Me::TargetState {
        selected_altitude_ft,
        selected_altitude_fms,
        qnh_hpa,
        selected_heading_deg,
        nac_p,
        modes: ap,
        ..
    } = me_of(&m)
    else {
        panic!()
    };
    assert_eq!(
        (selected_altitude_ft, selected_altitude_fms, nac_p),
        (Some(34976), false, 10)
    );
    assert!((qnh_hpa.unwrap() - 1012.8).abs() < 1e-3);
    assert_eq!(selected_heading_deg, Some(90.0));
    assert!(ap.mode_bits_valid && ap.autopilot && ap.altitude_hold && !ap.vnav && !ap.lnav);
}

#[test]
fn short_replies() {
    let m = decode("5D484FDEA248F5");
    assert_eq!(
        (m.df, m.address, m.address_source),
        (11, 0x484FDE, AddressSource::Announced)
    );
    assert_eq!(m.body, Body::AllCall { ca: 5, iid: 22 });
    let m = decode("2000171806A983");
    let Body::AltitudeReply(s) = m.body else {
        panic!()
    };
    assert_eq!(
        (m.df, s.altitude_ft, m.address_source),
        (4, Some(36000), AddressSource::Parity)
    );
    let m = decode("2A00516D492B80");
    let Body::IdentityReply(s) = m.body else {
        panic!()
    };
    assert_eq!(s.squawk, Some(Squawk(0x0356)));
}

#[test]
fn comm_b_address_from_parity() {
    let m = decode("A0001838CA380031440000F24177");
    assert_eq!(
        (m.df, m.address, m.address_source),
        (20, 0x3C6DD0, AddressSource::Parity)
    );
    let Body::CommBAltitude(c) = m.body else {
        panic!()
    };
    assert_eq!(c.surveillance.altitude_ft, Some(38000));
    assert_eq!(c.mb, [0xCA, 0x38, 0x00, 0x31, 0x44, 0x00, 0x00]);
}

#[test]
fn one_bit_repair_of_every_position() {
    let good = hex("8D4840D6202CC371C32CE0576098");
    let want = decode("8D4840D6202CC371C32CE0576098");
    for bit in 5..112 {
        let mut f = good.clone();
        f[bit / 8] ^= 0x80 >> (bit % 8);
        let m = modes::decode(&f, &DecodeOptions::default()).unwrap();
        assert_eq!(m.crc_fixed_bits, 1, "bit {bit}");
        assert_eq!(m.body, want.body, "bit {bit}");
        assert_eq!(m.address, 0x4840D6);
        let off = DecodeOptions {
            fix_one_bit: false,
            fix_two_bits: false,
        };
        assert!(matches!(
            modes::decode(&f, &off),
            Err(ModeSError::BadCrc { df: 17, .. })
        ));
    }
    // The book's corrupted frame (remainder 0x10: a parity bit).
    let m = decode("8D4CA251204994B1C36E60A5343D");
    assert_eq!(m.crc_fixed_bits, 1);
    let Me::Identification { callsign, .. } = me_of(&m) else {
        panic!()
    };
    assert_eq!(callsign.trimmed(), "RYR1069");
}

#[test]
fn two_bit_repair_only_when_asked() {
    let good = hex("8D4840D6202CC371C32CE0576098");
    let want = decode("8D4840D6202CC371C32CE0576098");
    let two = DecodeOptions {
        fix_one_bit: true,
        fix_two_bits: true,
    };
    let mut x = 0x9E37_79B9u32;
    for _ in 0..500 {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        let a = 5 + (x % 107) as usize;
        let b = 5 + ((x >> 8) % 107) as usize;
        if a == b {
            continue;
        }
        let mut f = good.clone();
        f[a / 8] ^= 0x80 >> (a % 8);
        f[b / 8] ^= 0x80 >> (b % 8);
        assert!(
            matches!(
                modes::decode(&f, &DecodeOptions::default()),
                Err(ModeSError::BadCrc { df: 17, .. })
            ),
            "2-bit damage {a},{b} must be rejected by default"
        );
        let m = modes::decode(&f, &two).unwrap();
        assert_eq!((m.crc_fixed_bits, m.body), (2, want.body), "bits {a},{b}");
    }
}

#[test]
fn df11_repair_is_one_bit_with_iid_zero() {
    // An acquisition squitter (IID 0): 5D484FDEA248F5 with the IID cleared from the parity.
    let mut good = hex("5D484FDEA248F5");
    good[6] ^= 22;
    assert_eq!(
        decode(&good.iter().map(|b| format!("{b:02X}")).collect::<String>()).body,
        Body::AllCall { ca: 5, iid: 0 }
    );
    for bit in 5..49 {
        let mut f = good.clone();
        f[bit / 8] ^= 0x80 >> (bit % 8);
        let m = modes::decode(&f, &DecodeOptions::default()).unwrap();
        assert_eq!((m.crc_fixed_bits, m.address), (1, 0x484FDE), "bit {bit}");
    }
    // Two flipped bits are never repaired in DF11, whatever the options.
    let two = DecodeOptions {
        fix_one_bit: true,
        fix_two_bits: true,
    };
    let mut f = good.clone();
    f[2] ^= 0x81;
    assert!(matches!(
        modes::decode(&f, &two),
        Err(ModeSError::BadCrc { df: 11, .. })
    ));
}

#[test]
fn df18_control_fields_and_address_types() {
    let ident = hex("8D4840D6202CC371C32CE0576098");
    let mut me = [0u8; 7];
    me.copy_from_slice(&ident[4..11]);
    let cases = [
        (
            0,
            ControlField::AdsbNonTransponder,
            AddressType::AdsbIcaoNonTransponder,
            true,
        ),
        (
            1,
            ControlField::AdsbOtherAddress,
            AddressType::AdsbOther,
            true,
        ),
        (2, ControlField::TisbFine, AddressType::TisbIcao, true),
        (3, ControlField::TisbCoarse, AddressType::TisbIcao, false),
        (4, ControlField::TisbManagement, AddressType::Unknown, false),
        (
            5,
            ControlField::TisbFineOtherAddress,
            AddressType::TisbOther,
            true,
        ),
        (6, ControlField::AdsRebroadcast, AddressType::AdsrIcao, true),
        (7, ControlField::Reserved, AddressType::Unknown, false),
    ];
    for (cf_bits, cf_want, at_want, has_me) in cases {
        let m = modes::decode(
            &es_frame(18, cf_bits, 0x123456, me),
            &DecodeOptions::default(),
        )
        .unwrap();
        let Body::ExtendedSquitterNonTransponder {
            cf,
            address_type,
            me: got,
            me_raw,
        } = m.body
        else {
            panic!()
        };
        assert_eq!(
            (cf, address_type, got.is_some(), me_raw),
            (cf_want, at_want, has_me, me),
            "CF {cf_bits}"
        );
        assert_eq!(m.address, 0x123456);
    }
    // IMF (ME bit 8 of a position) set: TIS-B / ADS-R with a non-ICAO address.
    let pos = me_bits(&[(1, 5, 11), (8, 1, 1), (9, 12, 0x10)]);
    let m = modes::decode(&es_frame(18, 2, 1, pos), &DecodeOptions::default()).unwrap();
    assert!(matches!(
        m.body,
        Body::ExtendedSquitterNonTransponder {
            address_type: AddressType::TisbOther,
            ..
        }
    ));
    let m = modes::decode(&es_frame(18, 6, 1, pos), &DecodeOptions::default()).unwrap();
    assert!(matches!(
        m.body,
        Body::ExtendedSquitterNonTransponder {
            address_type: AddressType::AdsrOther,
            ..
        }
    ));
    assert_eq!(AddressType::AdsrOther.as_str(), "adsr_other");
}

#[test]
fn bad_crc_extended_squitters_are_rejected() {
    // Three flipped bits cannot be repaired: DF17 and DF18 alike must be refused.
    for df in [17u8, 18] {
        let mut f = es_frame(df, 0, 0x4840D6, [0x20, 0x2C, 0xC3, 0x71, 0xC3, 0x2C, 0xE0]);
        f[5] ^= 0x07;
        let two = DecodeOptions {
            fix_one_bit: true,
            fix_two_bits: true,
        };
        match modes::decode(&f, &two) {
            Err(ModeSError::BadCrc { df: d, syndrome }) => {
                assert_eq!((d, syndrome), (df, crc::syndrome(&f)))
            }
            other => panic!("DF{df}: {other:?}"),
        }
    }
}

#[test]
fn lengths_and_unsupported_formats() {
    assert_eq!(
        modes::decode(&[], &DecodeOptions::default()),
        Err(ModeSError::WrongLength { df: 0, len: 0 })
    );
    let long = hex("8D4840D6202CC371C32CE0576098");
    assert_eq!(
        modes::decode(&long[..7], &DecodeOptions::default()),
        Err(ModeSError::WrongLength { df: 17, len: 7 })
    );
    let short = hex("2000171806A983");
    let mut padded = short.clone();
    padded.extend_from_slice(&[0; 7]);
    assert_eq!(
        modes::decode(&padded, &DecodeOptions::default()),
        Err(ModeSError::WrongLength { df: 4, len: 14 })
    );
    let mut df19 = long.clone();
    df19[0] = 19 << 3;
    assert_eq!(
        modes::decode(&df19, &DecodeOptions::default()),
        Err(ModeSError::UnsupportedDf(19))
    );
    let mut df24 = long.clone();
    df24[0] = 0xFF;
    assert_eq!(
        modes::decode(&df24, &DecodeOptions::default()),
        Err(ModeSError::UnsupportedDf(24))
    );
}
