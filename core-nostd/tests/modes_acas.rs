//! ACAS resolution advisory reports, field by field, on published examples: the test
//! vectors of pyModeS (junzis/pyModeS a49921bb, `tests/test_bds_commb.py` classes
//! `TestBds30Validator` / `TestBds30Decoder`, `tests/test_adsb.py` `TestAdsbBds61Subtype2`)
//! and of lib1090 (SeRoSystems/lib1090, `ACASActiveResolutionAdvisoryReportTest`,
//! `ACASResolutionAdvisoryMsgTest`, `ThreatIdentityDataTest`), with the bit layout and the
//! ARA meanings of "The 1090 MHz Riddle" (junzis/the-1090mhz-riddle, ch. "ACAS") and Annex
//! 10 Vol. IV §4.3.8.4.2.2. Where those decoders disagree with the standard or each other it
//! is said at the assertion.
use trajair_core::modes::commb::{self, AcasRa, AcasRaError, Advisory, MultipleRa, Rac, SingleRa, Threat, ThreatBearing, ThreatRange};
use trajair_core::modes::{self, crc, es, Body, DecodeOptions, Me};

/// A 56-bit payload (MB bit 1 = bit 55 of the integer, as pyModeS writes them) as bytes.
fn mb(payload: u64) -> [u8; 7] {
    let b = payload.to_be_bytes();
    [b[1], b[2], b[3], b[4], b[5], b[6], b[7]]
}

/// pyModeS's `1 << (55 - n)` for its 0-indexed payload bit n (MB bit n + 1).
fn pm(n: u32) -> u64 {
    1 << (55 - n)
}

const NO_RA: SingleRa =
    SingleRa { corrective: false, downward_sense: false, increased_rate: false, sense_reversal: false, altitude_crossing: false, positive: false };

#[test]
fn pymodes_minimal_ra_no_threat() {
    let ra = commb::bds30(&mb(0x30_80_00_00_00_00_00)).unwrap();
    assert_eq!(ra, AcasRa { ara: commb::Ara(1 << 13), rac: Rac(0), rat: false, mte: false, tti: 0, threat: Threat::None });
    assert!(ra.ara.active());
    assert_eq!(ra.advisory(), Advisory::Single(NO_RA));
    assert!(!ra.rac.do_not_pass_below() && !ra.rac.do_not_pass_above() && !ra.rac.do_not_turn_left() && !ra.rac.do_not_turn_right());
}

#[test]
fn pymodes_threat_address() {
    let payload = 0x30_80_00_00_00_00_00 | (1 << (55 - 29)) | (0xAB_CDEF << 2);
    let ra = commb::bds30(&mb(payload)).unwrap();
    assert_eq!((ra.tti, ra.threat), (1, Threat::Address(0xAB_CDEF)));
}

#[test]
fn pymodes_threat_altitude_range_bearing() {
    // Range code 10 -> 0.9 NM, bearing code 3 -> 15 degrees (the middle of 12..18), no altitude.
    let payload = 0x30_80_00_00_00_00_00 | (0b10 << (55 - 29)) | (10 << (55 - 49)) | 3;
    let ra = commb::bds30(&mb(payload)).unwrap();
    let Threat::Position { ac13, altitude_ft, range, bearing } = ra.threat else { panic!("{ra:?}") };
    assert_eq!((ra.tti, ac13, altitude_ft), (2, 0, None));
    assert_eq!(range, ThreatRange::TenthsNm(9));
    assert!((range.nm().unwrap() - 0.9).abs() < 1e-6);
    assert_eq!((bearing, bearing.deg()), (ThreatBearing::Sector(3), Some(15.0)));
    // AC13 0x1010 (Q bit, 25 ft steps) -> 24,600 ft.
    let ra = commb::bds30(&mb(0x30_80_00_00_00_00_00 | (0b10 << (55 - 29)) | (0x1010 << 13))).unwrap();
    assert!(matches!(ra.threat, Threat::Position { ac13: 0x1010, altitude_ft: Some(24_600), .. }), "{ra:?}");
    // Codes 0: no range, no bearing.
    let ra = commb::bds30(&mb(0x30_80_00_00_00_00_00 | (0b10 << (55 - 29)))).unwrap();
    assert!(matches!(ra.threat, Threat::Position { range: ThreatRange::NotAvailable, bearing: ThreatBearing::NotAvailable, .. }));
}

/// pyModeS's `test_multi_flag_decode`: issued RA, corrective, sense reversal, "no above",
/// multiple threat. ARA bit 9 is set, so bits 10-15 are the one-sense meanings even with MTE
/// (the Riddle: "when ARA first bit is 1 and MTE is either 0 or 1").
#[test]
fn pymodes_multi_flag() {
    let payload = 0x30_00_00_00_00_00_00 | pm(8) | pm(9) | pm(12) | pm(23) | pm(27);
    let ra = commb::bds30(&mb(payload)).unwrap();
    assert_eq!(ra.advisory(), Advisory::Single(SingleRa { corrective: true, sense_reversal: true, ..NO_RA }));
    assert!(ra.rac.do_not_pass_above() && !ra.rac.do_not_pass_below());
    assert!(ra.mte && !ra.rat);
    assert_eq!(ra.threat, Threat::None);
}

#[test]
fn pymodes_validator_cases() {
    // TTI 3 is not assigned.
    assert_eq!(commb::bds30(&mb(0x30_80_00_00_00_00_00 | (0b11 << (55 - 29)))), Err(AcasRaError::TtiNotAssigned));
    // A BDS 2,0 MB (the Riddle's KLM1017 reply) is not BDS 3,0.
    assert_eq!(commb::bds30(&[0x20, 0x2C, 0xC3, 0x71, 0xC3, 0x1D, 0xE0]), Err(AcasRaError::NotBds30 { first_byte: 0x20 }));
    // pyModeS rejects ARA bits 16-22 >= 48 and accepts 47 (its own heuristic). Annex 10's 6th
    // edition makes bits 21-22 the RA message format instead: 48 (bits 17-18) is a TCAS report
    // with ACAS III bits set, 47 (0b0101111, bits 21-22 = 3) is no defined layout.
    let ra = commb::bds30(&mb(0x30_80_00_00_00_00_00 | (48 << (55 - 21)))).unwrap();
    assert_eq!(ra.ara.acas3_reserved(), 48);
    assert_eq!(commb::bds30(&mb(0x30_80_00_00_00_00_00 | (47 << (55 - 21)))), Err(AcasRaError::NotTcasLayout { rmf: 3 }));
}

/// pyModeS's subtype-2 broadcast: TC 28, subtype 2, the issued-RA bit, DF17 from 406B90.
#[test]
fn pymodes_es_broadcast() {
    let payload: u64 = (28 << 51) | (2 << 48) | (1 << 47);
    let mut frame = [0u8; 14];
    frame[0] = 17 << 3;
    frame[1..4].copy_from_slice(&[0x40, 0x6B, 0x90]);
    frame[4..11].copy_from_slice(&mb(payload));
    let parity = crc::checksum(&frame[..11]);
    frame[11..].copy_from_slice(&parity.to_be_bytes()[1..]);
    let msg = modes::decode(&frame, &DecodeOptions::default()).unwrap();
    let Body::ExtendedSquitter { me: Me::AcasRaBroadcast { report, raw }, .. } = msg.body else { panic!("{msg:?}") };
    assert_eq!(raw, payload);
    let ra = report.unwrap();
    assert_eq!((ra.ara.active(), ra.advisory(), ra.tti, ra.threat), (true, Advisory::Single(NO_RA), 0, Threat::None));
    assert_eq!(msg.acas_ra(), Some(Ok(ra)));
    assert_eq!(Me::AcasRaBroadcast { report, raw }.type_code(), 28);
}

/// lib1090's BDS 3,0 test MB `30 00 03 FC 00 00 00`: ARA all zero, the four RAC bits, RAT and
/// MTE set, TTI 3. lib1090 reads it field by field; TTI 3 makes it no valid report here. With
/// the TTI bits cleared it is one: a multiple-threat RA with none of its requirements set.
#[test]
fn lib1090_report_fields() {
    assert_eq!(commb::bds30(&[0x30, 0x00, 0x03, 0xFC, 0, 0, 0]), Err(AcasRaError::TtiNotAssigned));
    let ra = commb::bds30(&[0x30, 0x00, 0x03, 0xF0, 0, 0, 0]).unwrap();
    assert_eq!(ra.ara.0, 0);
    assert!(ra.rac.do_not_pass_below() && ra.rac.do_not_pass_above() && ra.rac.do_not_turn_left() && ra.rac.do_not_turn_right());
    assert!(ra.rat && ra.mte);
    let none = MultipleRa { correction_upward: false, positive_climb: false, correction_downward: false, positive_descent: false, crossing: false, sense_reversal: false };
    assert_eq!(ra.advisory(), Advisory::MultipleThreats(none));
}

/// lib1090's broadcast `8d4840d6e2800408371528000000` (ME E2 80 04 08 37 15 28, the BDS 3,0
/// report 30800408371528) carries RA message format 1 in ARA bits 21-22: the ACAS X layout,
/// which lib1090 decodes and this decoder reports as not the TCAS layout. Its subtype-1 twin
/// is an emergency/priority status.
#[test]
fn lib1090_acas_x_broadcast_is_a_typed_error() {
    let me = es::decode_me(&[0xE2, 0x80, 0x04, 0x08, 0x37, 0x15, 0x28]);
    assert!(matches!(me, Me::AcasRaBroadcast { report: Err(AcasRaError::NotTcasLayout { rmf: 1 }), raw: 0xE2_8004_0837_1528 }), "{me:?}");
    assert_eq!(commb::bds30(&[0x30, 0x80, 0x04, 0x08, 0x37, 0x15, 0x28]), Err(AcasRaError::NotTcasLayout { rmf: 1 }));
    assert!(matches!(es::decode_me(&[0xE1, 0x80, 0x04, 0x08, 0x37, 0x15, 0x28]), Me::AircraftStatus { .. }));
}

/// lib1090's `ThreatIdentityDataTest` codes (Annex 10 §4.3.8.4.2.2.1.6.2/.3): range 0 none, 1
/// below 0.05 NM, 2 -> 0.1, 5 -> 0.4, 126 -> 12.5, 127 beyond 12.55; bearing 1 -> 3 (0..6), 60
/// -> 357 (354..360), 61-63 not assigned; Mode C altitude 0x0400 (Gillham) -> -1,000 ft.
#[test]
fn lib1090_threat_codes() {
    let with = |ac13: u64, range: u64, bearing: u64| {
        let ra = commb::bds30(&mb(0x30_80_00_00_00_00_00 | (0b10 << 26) | (ac13 << 13) | (range << 6) | bearing)).unwrap();
        match ra.threat {
            Threat::Position { altitude_ft, range, bearing, .. } => (altitude_ft, range, bearing),
            other => panic!("{other:?}"),
        }
    };
    for (code, want, nm) in [
        (0, ThreatRange::NotAvailable, None),
        (1, ThreatRange::Below0_05Nm, None),
        (2, ThreatRange::TenthsNm(1), Some(0.1)),
        (5, ThreatRange::TenthsNm(4), Some(0.4)),
        (126, ThreatRange::TenthsNm(125), Some(12.5)),
        (127, ThreatRange::Above12_55Nm, None),
    ] {
        let (_, range, _) = with(0, code, 0);
        assert_eq!(range, want, "range code {code}");
        assert_eq!(range.code(), code as u8);
        assert_eq!(range.nm().map(|v| (v * 10.0).round() / 10.0), nm, "range code {code}");
    }
    for (code, want, deg) in [
        (0, ThreatBearing::NotAvailable, None),
        (1, ThreatBearing::Sector(1), Some(3.0)),
        (60, ThreatBearing::Sector(60), Some(357.0)),
        (61, ThreatBearing::NotAssigned(61), None),
        (63, ThreatBearing::NotAssigned(63), None),
    ] {
        let (_, _, bearing) = with(0, 0, code);
        assert_eq!((bearing, bearing.deg(), bearing.code()), (want, deg, code as u8), "bearing code {code}");
    }
    assert_eq!(with(0x0400, 0, 0).0, Some(-1000));
}

/// The reserved bits: TID must be zero with TTI 0 and its last two bits with TTI 1; a DF16
/// MV (VDS 3,0) reserves bits 29-56 altogether (the Riddle, table "DF=16, MV ... VDS=3,0").
#[test]
fn reserved_bits_are_errors() {
    assert_eq!(commb::bds30(&mb(0x30_80_00_00_00_00_01)), Err(AcasRaError::ReservedBitsSet));
    assert_eq!(commb::bds30(&mb(0x30_80_00_00_00_00_00 | (1 << 26) | 1)), Err(AcasRaError::ReservedBitsSet));
    assert_eq!(commb::bds30_coordination(&mb(0x30_80_00_00_00_00_00 | (1 << 26) | (0x4840D6 << 2))), Err(AcasRaError::ReservedBitsSet));
    let ra = commb::bds30_coordination(&mb(0x30_C0_00_20_00_00_00)).unwrap();
    assert_eq!(ra.advisory(), Advisory::Single(SingleRa { corrective: true, ..NO_RA }));
    assert!(ra.rat && ra.threat == Threat::None);
    assert_eq!(commb::bds30_coordination(&mb(0x58_00_00_00_00_00_00)), Err(AcasRaError::NotBds30 { first_byte: 0x58 }));
}

/// pyModeS's DF16 test message (MV all ones, AC 0x1030) announces no BDS 3,0; a DF16 or DF20
/// whose MV/MB starts with 0x30 is read through `Message::acas_ra`, and the Comm-B screen
/// keeps BDS 3,0 only for a valid report.
#[test]
fn messages_and_the_commb_screen() {
    let frame = |df: u8, head_rest: [u8; 3], mv: [u8; 7]| {
        let mut f = [0u8; 14];
        f[0] = df << 3;
        f[1..4].copy_from_slice(&head_rest);
        f[4..11].copy_from_slice(&mv);
        let parity = crc::checksum(&f[..11]) ^ 0x4840D6;
        f[11..].copy_from_slice(&parity.to_be_bytes()[1..]);
        f
    };
    let opts = DecodeOptions::default();
    let msg = modes::decode(&frame(16, [0x00, 0x10, 0x30], [0xFF; 7]), &opts).unwrap();
    assert_eq!((msg.address, msg.acas_ra()), (0x4840D6, None));
    let Body::LongAcas { acas, .. } = msg.body else { panic!() };
    assert_eq!(acas.altitude_ft, Some(25_000));

    let report = mb(0x30_C0_00_20_00_00_00);
    let msg = modes::decode(&frame(16, [0x00, 0x10, 0x30], report), &opts).unwrap();
    assert!(matches!(msg.acas_ra(), Some(Ok(ra)) if ra.rat && ra.ara.active()));
    let with_threat = mb(0x30_C0_00_00_00_00_00 | (1 << 26) | (0xABCDEF << 2));
    let msg = modes::decode(&frame(20, [0x00, 0x10, 0x30], with_threat), &opts).unwrap();
    assert!(matches!(msg.acas_ra(), Some(Ok(ra)) if ra.threat == Threat::Address(0xABCDEF)));
    assert!(commb::candidates(&with_threat).contains(commb::Register::Bds30));
    assert_eq!(commb::announced_register(&with_threat), Some((3, 0)));
    let bad = mb(0x30_80_00_00_00_00_00 | (0b11 << 26));
    assert!(!commb::candidates(&bad).contains(commb::Register::Bds30));
    let msg = modes::decode(&frame(21, [0x00, 0x10, 0x30], bad), &opts).unwrap();
    assert_eq!(msg.acas_ra(), Some(Err(AcasRaError::TtiNotAssigned)));
    let msg = modes::decode(&frame(20, [0x00, 0x10, 0x30], [0x20, 0x2C, 0xC3, 0x71, 0xC3, 0x1D, 0xE0]), &opts).unwrap();
    assert_eq!(msg.acas_ra(), None);
}
