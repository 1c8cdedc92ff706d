//! UAT downlink fields the dump978 sample does not exercise (ground state, supersonic,
//! target state, TIS-B site ID, squawk), on frames built bit by bit from the DO-282B layout
//! (`docs/reference/adsb.md` §5.3; positions `byte.bit`, 1-based, bit 1 = MSB).

use trajair_core::uat::{
    decode_downlink, AddressQualifier, AirGround, AltitudeType, AngleType, Identity, Velocity,
    VerticalRateSource,
};

struct Builder(std::vec::Vec<u8>);

impl Builder {
    fn new(len: usize, payload_type: u8, qualifier: u8, address: u32) -> Self {
        let mut b = Builder(std::vec![0; len]);
        b.set(1, 1, 5, payload_type.into());
        b.set(1, 6, 3, qualifier.into());
        b.set(2, 1, 24, address);
        b
    }
    fn set(&mut self, byte: usize, bit: usize, len: usize, value: u32) -> &mut Self {
        let start = (byte - 1) * 8 + bit - 1;
        for k in 0..len {
            let on = (value >> (len - 1 - k)) & 1 == 1;
            let i = start + k;
            if on {
                self.0[i / 8] |= 0x80 >> (i % 8);
            } else {
                self.0[i / 8] &= !(0x80 >> (i % 8));
            }
        }
        self
    }
}

/// Base-40 word of three characters (DO-282B MS call sign coding).
fn word(a: u32, b: u32, c: u32) -> u32 {
    a * 1600 + b * 40 + c
}

#[test]
fn ground_state_vector_with_true_track_and_size() {
    let mut f = Builder::new(18, 0, 4, 0x00ABCD); // surface vehicle
                                                  // lat 37.5 deg = raw 37.5 / 360 * 2^24; lon -122.25 deg = (360 - 122.25) / 360 * 2^24.
    f.set(5, 1, 23, (37.5f64 / 360.0 * 16_777_216.0).round() as u32);
    f.set(
        7,
        8,
        24,
        ((360.0 - 122.25f64) / 360.0 * 16_777_216.0).round() as u32,
    );
    f.set(10, 8, 1, 1); // geometric
    f.set(11, 1, 12, 45); // (45 - 1) * 25 - 1000 = 100 ft
    f.set(12, 5, 4, 8);
    f.set(13, 1, 2, 2); // on ground
    f.set(13, 5, 10, 13); // 12 kt
    f.set(14, 7, 2, 1); // true track
    f.set(15, 1, 9, 256); // 180 deg
    f.set(16, 2, 4, 5); // A/V size code
    f.set(17, 5, 1, 1); // UTC coupled
    let d = decode_downlink(&f.0).unwrap();
    assert_eq!(d.header.address_qualifier, AddressQualifier::SurfaceVehicle);
    let sv = d.state_vector.unwrap();
    let (lat, lon) = sv.position.unwrap();
    assert!(
        (lat - 37.5).abs() < 3e-5 && (lon - -122.25).abs() < 3e-5,
        "{lat} {lon}"
    );
    assert_eq!(
        (sv.altitude_type, sv.altitude_ft),
        (AltitudeType::Geometric, Some(100))
    );
    assert_eq!(sv.air_ground, AirGround::OnGround);
    assert_eq!(
        sv.velocity,
        Velocity::Ground {
            ground_speed_kt: Some(12),
            angle: Some((AngleType::TrueTrack, 180.0)),
            size_code: 5
        }
    );
    assert_eq!(sv.velocity.track_deg(), Some(180.0));
    assert_eq!(sv.velocity.ground_speed_kt(), Some(12.0));
    assert_eq!((sv.utc_coupled, sv.tisb_site_id), (Some(true), None));
    assert_eq!(d.altitude_geom_ft(), Some(100));

    // Magnetic heading is not a track.
    f.set(14, 7, 2, 2);
    let sv = decode_downlink(&f.0).unwrap().state_vector.unwrap();
    assert_eq!(sv.velocity.track_deg(), None);
}

#[test]
fn supersonic_velocities_are_four_knot_units_and_signs_apply() {
    let mut f = Builder::new(18, 0, 2, 0x123456); // TIS-B ICAO
    f.set(12, 5, 4, 7);
    f.set(13, 1, 2, 1); // supersonic
    f.set(13, 4, 1, 1).set(13, 5, 10, 101); // south (101 - 1) * 4 = 400 kt
    f.set(14, 7, 1, 0).set(14, 8, 10, 51); // east (51 - 1) * 4 = 200 kt
    f.set(16, 2, 1, 0).set(16, 3, 1, 1).set(16, 4, 9, 11); // geometric, down 640 fpm
    f.set(17, 5, 4, 13); // TIS-B site ID
    let sv = decode_downlink(&f.0).unwrap().state_vector.unwrap();
    assert_eq!(
        sv.position,
        Some((0.0, 0.0)),
        "NIC 7 makes (0, 0) a real position"
    );
    assert_eq!(
        sv.velocity,
        Velocity::Airborne {
            north_kt: Some(-400),
            east_kt: Some(200),
            vertical_rate_source: VerticalRateSource::Geometric,
            vertical_rate_fpm: Some(-640),
        }
    );
    assert_eq!(
        (sv.tisb_site_id, sv.utc_coupled, sv.uplink_feedback),
        (Some(13), None, None)
    );
    // Nothing available: no position when lat = lon = NIC = 0, no altitude when 0.
    let d = decode_downlink(&Builder::new(18, 0, 0, 1).0).unwrap();
    let sv = d.state_vector.unwrap();
    assert_eq!((sv.position, sv.altitude_ft), (None, None));
    assert!(matches!(
        sv.velocity,
        Velocity::Airborne {
            north_kt: None,
            east_kt: None,
            vertical_rate_fpm: None,
            ..
        }
    ));
}

#[test]
fn target_state_at_byte_30_and_25() {
    let mut f = Builder::new(34, 3, 0, 0xA00001);
    // MS: category 1 (light), squawk "1200" with CSID 0.
    f.set(18, 1, 16, word(1, 1, 2))
        .set(20, 1, 16, word(0, 0, 36))
        .set(22, 1, 16, word(36, 36, 36));
    f.set(24, 1, 3, 4).set(24, 4, 3, 2); // emergency 4 (NORDO), version 2
                                         // TS at 30: FMS, selected 35008 ft, baro 1013.6 hPa, heading 90 deg, AP + LNAV.
    f.set(30, 1, 1, 1);
    f.set(30, 2, 11, 35_008 / 32 + 1);
    f.set(31, 5, 9, 268); // 800 + 267 * 0.8 = 1013.6
    f.set(32, 6, 1, 1).set(32, 7, 9, 128); // 128 * 180 / 256 = 90 deg
    f.set(33, 8, 1, 1).set(34, 1, 1, 1).set(34, 5, 1, 1);
    let d = decode_downlink(&f.0).unwrap();
    let ms = d.mode_status.unwrap();
    assert_eq!(ms.emitter_category, 1);
    assert_eq!(ms.identity, Some(Identity::Squawk(0x1200)));
    assert_eq!((ms.emergency, ms.uat_version), (4, 2));
    assert!(d.aux_state_vector.is_none());
    let ts = d.target_state.unwrap();
    assert!(ts.selected_altitude_fms);
    assert_eq!(ts.selected_altitude_ft, Some(35_008));
    assert!((ts.baro_setting_hpa.unwrap() - 1013.6).abs() < 1e-3);
    assert_eq!(ts.selected_heading_deg, Some(90.0));
    assert_eq!(
        (
            ts.autopilot,
            ts.vnav,
            ts.altitude_hold,
            ts.approach,
            ts.lnav
        ),
        (
            Some(true),
            Some(false),
            Some(false),
            Some(false),
            Some(true)
        )
    );

    // Payload type 6: TS at byte 25 and AUXSV at 30; no MS. Mode bits invalid here.
    let mut f = Builder::new(34, 6, 1, 0xBEEF00);
    f.set(10, 8, 1, 0).set(11, 1, 12, 81); // SV baro 1000 ft
    f.set(25, 2, 11, 0); // no selected altitude
    f.set(26, 5, 9, 1); // 800 hPa
    f.set(30, 1, 12, 85); // AUXSV geometric (85 * 25 - 1025 = 1100 ft)
    let d = decode_downlink(&f.0).unwrap();
    assert!(d.mode_status.is_none());
    let ts = d.target_state.unwrap();
    assert_eq!(
        (
            ts.selected_altitude_ft,
            ts.selected_heading_deg,
            ts.autopilot
        ),
        (None, None, None)
    );
    assert_eq!(ts.baro_setting_hpa, Some(800.0));
    assert_eq!(d.altitude_baro_ft(), Some(1000));
    assert_eq!(d.altitude_geom_ft(), Some(1100));
}

#[test]
fn callsign_csid_and_blank_fields() {
    let mut f = Builder::new(34, 1, 0, 0xA00002);
    // "UAL123**": trailing '*' (code 37) is trimmed like trailing spaces.
    f.set(18, 1, 16, word(3, 30, 10))
        .set(20, 1, 16, word(21, 1, 2))
        .set(22, 1, 16, word(3, 37, 37));
    f.set(27, 7, 1, 1);
    let ms = decode_downlink(&f.0).unwrap().mode_status.unwrap();
    assert_eq!(ms.emitter_category, 3);
    assert_eq!(
        ms.identity,
        Some(Identity::Callsign("UAL123".try_into().unwrap()))
    );
    // CSID 0 but not four octal digits: flight plan ID text.
    f.set(27, 7, 1, 0);
    let ms = decode_downlink(&f.0).unwrap().mode_status.unwrap();
    assert_eq!(
        ms.identity,
        Some(Identity::FlightPlanId("UAL123".try_into().unwrap()))
    );
    // All spaces: no identity.
    f.set(18, 1, 16, word(3, 36, 36))
        .set(20, 1, 16, word(36, 36, 36))
        .set(22, 1, 16, word(36, 36, 36));
    let ms = decode_downlink(&f.0).unwrap().mode_status.unwrap();
    assert_eq!(ms.identity, None);
}
