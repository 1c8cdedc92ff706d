//! Mode S frame *encoders* for synthesised captures: DF17 extended squitter identification
//! (TC 1-4), airborne position with barometric altitude (TC 9-18) and airborne velocity
//! (TC 19 subtype 1, ground speed), and the DF11 acquisition squitter; and ACAS resolution
//! advisories three ways: the ES RA broadcast (DF17 TC 28 subtype 2), a DF16 coordination
//! reply with VDS 3,0 in its MV, and a DF20 Comm-B reply with BDS 3,0 in its MB.
//!
//! Field layouts: ICAO Annex 10 Vol. IV 3.1.2 (DF11, DF16, DF17, DF20 framing, parity),
//! §4.3.8.4.2.2 (the RA report) and RTCA DO-260B 2.2.3.2 (ME fields), as restated in "The
//! 1090 MHz Riddle". Parity: the CRC-24 of `trajair_core::modes::crc`, so encoder and decoder
//! share one polynomial implementation; DF16/20 overlay it with the address.
use super::bits::put_bits;
use trajair_core::modes::commb::{AcasRa, Threat};
use trajair_core::modes::crc;

/// DF17 capability field: level 2+ transponder, airborne (CA = 5).
pub const CA_AIRBORNE: u8 = 5;

/// A DF17 frame around a 56-bit ME field.
pub fn df17(address: u32, me: [u8; 7]) -> [u8; 14] {
    let mut f = [0u8; 14];
    f[0] = (17 << 3) | CA_AIRBORNE;
    f[1..4].copy_from_slice(&address.to_be_bytes()[1..4]);
    f[4..11].copy_from_slice(&me);
    let parity = crc::checksum(&f[..11]);
    f[11..14].copy_from_slice(&parity.to_be_bytes()[1..4]);
    f
}

/// DF11 all-call reply / acquisition squitter (interrogator code 0).
pub fn df11(address: u32) -> [u8; 7] {
    let mut f = [0u8; 7];
    f[0] = (11 << 3) | CA_AIRBORNE;
    f[1..4].copy_from_slice(&address.to_be_bytes()[1..4]);
    let parity = crc::checksum(&f[..4]);
    f[4..7].copy_from_slice(&parity.to_be_bytes()[1..4]);
    f
}

/// A 112-bit reply whose parity is overlaid with the address (DF16, DF20, DF21).
fn address_parity(mut f: [u8; 14], address: u32) -> [u8; 14] {
    let parity = crc::checksum(&f[..11]) ^ (address & 0xFF_FFFF);
    f[11..14].copy_from_slice(&parity.to_be_bytes()[1..4]);
    f
}

/// The 13-bit AC field of DF0/4/16/20 for an altitude in 25 ft steps (Q bit set, M clear);
/// 0 ("no altitude") when it cannot be coded.
pub fn ac13_25ft(altitude_ft: i32) -> u16 {
    ac12_25ft(altitude_ft).map_or(0, |ac12| ((ac12 & 0xFC0) << 1) | (ac12 & 0x3F))
}

/// MB/ME bits 9-56 of an RA report (the TCAS layout: ARA, RAC, RAT, MTE, TTI, TID) written
/// into `field`, whose bits 1-8 are left alone.
fn put_ra_report(field: &mut [u8; 7], ra: &AcasRa) {
    put_bits(field, 8, 14, u64::from(ra.ara.0));
    put_bits(field, 22, 4, u64::from(ra.rac.0));
    put_bits(field, 26, 1, u64::from(ra.rat));
    put_bits(field, 27, 1, u64::from(ra.mte));
    let (tti, tid) = match ra.threat {
        Threat::None => (0, 0),
        Threat::Address(a) => (1, u64::from(a & 0xFF_FFFF) << 2),
        Threat::Position { ac13, range, bearing, .. } => {
            (2, (u64::from(ac13 & 0x1FFF) << 13) | (u64::from(range.code() & 0x7F) << 6) | u64::from(bearing.code() & 0x3F))
        }
    };
    put_bits(field, 28, 2, tti);
    put_bits(field, 30, 26, tid);
}

/// The BDS 3,0 register (MB of a DF20/21, MV of a DF16) for an RA report.
pub fn bds30_field(ra: &AcasRa) -> [u8; 7] {
    let mut field = [0x30, 0, 0, 0, 0, 0, 0];
    put_ra_report(&mut field, ra);
    field
}

/// DF17 ES type code 28 subtype 2: the ACAS RA broadcast.
pub fn acas_ra_broadcast(address: u32, ra: &AcasRa) -> [u8; 14] {
    let mut me = [(28 << 3) | 2, 0, 0, 0, 0, 0, 0];
    put_ra_report(&mut me, ra);
    df17(address, me)
}

/// DF16 long air-air surveillance (coordination reply) with VDS 3,0 in its MV: airborne,
/// sensitivity level `sl`, RI 3 (ACAS with vertical-only resolution capability), the
/// altitude in the AC field. The MV has no threat identity (its bits 29-56 are reserved):
/// `None` when `ra` names one.
pub fn acas_coordination_reply(address: u32, altitude_ft: i32, sl: u8, ra: &AcasRa) -> Option<[u8; 14]> {
    if ra.threat != Threat::None {
        return None;
    }
    let mut f = [0u8; 14];
    put_bits(&mut f, 0, 5, 16);
    put_bits(&mut f, 8, 3, u64::from(sl & 7));
    put_bits(&mut f, 13, 4, 3);
    put_bits(&mut f, 19, 13, u64::from(ac13_25ft(altitude_ft)));
    f[4..11].copy_from_slice(&bds30_field(ra));
    Some(address_parity(f, address))
}

/// DF20 Comm-B altitude reply (FS 0: airborne, no alert) carrying BDS 3,0.
pub fn acas_commb_reply(address: u32, altitude_ft: i32, ra: &AcasRa) -> [u8; 14] {
    let mut f = [0u8; 14];
    put_bits(&mut f, 0, 5, 20);
    put_bits(&mut f, 19, 13, u64::from(ac13_25ft(altitude_ft)));
    f[4..11].copy_from_slice(&bds30_field(ra));
    address_parity(f, address)
}

/// The ADS-B 6-bit character set (space and digits, letters A-Z).
fn callsign_char(c: u8) -> u64 {
    match c {
        b'A'..=b'Z' => u64::from(c - b'A' + 1),
        b'0'..=b'9' => u64::from(c),
        _ => 32, // space
    }
}

/// TC 1-4 identification: `tc` 4 = category set A, `category` the emitter category.
pub fn identification_me(tc: u8, category: u8, callsign: &str) -> [u8; 7] {
    let mut me = [0u8; 7];
    put_bits(&mut me, 0, 5, u64::from(tc));
    put_bits(&mut me, 5, 3, u64::from(category));
    let bytes = callsign.as_bytes();
    for k in 0..8 {
        put_bits(&mut me, 8 + 6 * k, 6, callsign_char(bytes.get(k).copied().unwrap_or(b' ')));
    }
    me
}

/// AC12 altitude field with the Q bit set (25 ft steps, -1000..=50175 ft); None outside.
pub fn ac12_25ft(altitude_ft: i32) -> Option<u16> {
    if altitude_ft % 25 != 0 || !(-1000..=50_175).contains(&altitude_ft) {
        return None;
    }
    let n = ((altitude_ft + 1000) / 25) as u16;
    Some(((n & 0x7F0) << 1) | 0x10 | (n & 0x0F))
}

/// TC 9-18 airborne position with barometric altitude.
pub fn airborne_position_me(tc: u8, altitude_ft: i32, odd: bool, lat_cpr: u32, lon_cpr: u32) -> [u8; 7] {
    let mut me = [0u8; 7];
    put_bits(&mut me, 0, 5, u64::from(tc));
    // SS = 0, NIC-B = 0; altitude 0 = "not available" when it cannot be coded.
    put_bits(&mut me, 8, 12, u64::from(ac12_25ft(altitude_ft).unwrap_or(0)));
    put_bits(&mut me, 20, 1, 0);
    put_bits(&mut me, 21, 1, u64::from(odd));
    put_bits(&mut me, 22, 17, u64::from(lat_cpr));
    put_bits(&mut me, 39, 17, u64::from(lon_cpr));
    me
}

/// TC 19 subtype 1: ground velocity from east/north components (kt) and vertical rate
/// (ft/min, barometric source).
pub fn velocity_me(east_kt: f64, north_kt: f64, vertical_fpm: f64) -> [u8; 7] {
    let mut me = [0u8; 7];
    put_bits(&mut me, 0, 5, 19);
    put_bits(&mut me, 5, 3, 1);
    put_bits(&mut me, 10, 3, 1); // NACv 1
    let component = |v: f64| -> (u64, u64) {
        let mag = (v.abs().round() as u64).min(1022) + 1;
        (u64::from(v < 0.0), mag)
    };
    let (west, vew) = component(east_kt);
    let (south, vns) = component(north_kt);
    put_bits(&mut me, 13, 1, west);
    put_bits(&mut me, 14, 10, vew);
    put_bits(&mut me, 24, 1, south);
    put_bits(&mut me, 25, 10, vns);
    put_bits(&mut me, 35, 1, 1); // baro vertical rate
    let (down, vr) = {
        let steps = ((vertical_fpm.abs() / 64.0).round() as u64).min(510) + 1;
        (u64::from(vertical_fpm < 0.0), steps)
    };
    put_bits(&mut me, 36, 1, down);
    put_bits(&mut me, 37, 9, vr);
    me
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::modes::{decode, DecodeOptions};

    fn hex(b: &[u8]) -> String {
        b.iter().map(|x| format!("{x:02X}")).collect()
    }

    /// The 1090 MHz Riddle examples, byte for byte.
    #[test]
    fn riddle_frames_are_reproduced() {
        let id = df17(0x4840D6, identification_me(4, 0, "KLM1023"));
        assert_eq!(hex(&id), "8D4840D6202CC371C32CE0576098");
        let pos = df17(0x40621D, airborne_position_me(11, 38000, false, 93000, 51372));
        assert_eq!(hex(&pos), "8D40621D58C382D690C8AC2863A7");
        let odd = df17(0x40621D, airborne_position_me(11, 38000, true, 74158, 50194));
        assert_eq!(hex(&odd), "8D40621D58C386435CC412692AD6");
    }

    #[test]
    fn encoded_frames_decode_to_their_fields() {
        let opts = DecodeOptions::default();
        let m = decode(&df11(0xA1279F), &opts).unwrap();
        assert_eq!((m.df, m.address), (11, 0xA1279F));
        let m = decode(&df17(0xA1279F, velocity_me(-100.0, 50.0, -640.0)), &opts).unwrap();
        assert_eq!(m.address, 0xA1279F);
        let text = format!("{:?}", m.body);
        assert!(text.contains("Velocity"), "{text}");
        let m = decode(&df17(0xA1279F, airborne_position_me(11, 1025, true, 1234, 5678)), &opts).unwrap();
        let text = format!("{:?}", m.body);
        assert!(text.contains("altitude_ft: Some(1025)") && text.contains("lat_cpr: 1234") && text.contains("odd: true"), "{text}");
    }

    /// synth -> decode: each carrier of an RA report gives back the report it was built from,
    /// with the address (announced or from the parity) and the altitude of its frame.
    #[test]
    fn acas_ra_frames_round_trip() {
        use trajair_core::modes::commb::{Ara, Rac, ThreatBearing, ThreatRange};
        use trajair_core::modes::Body;
        let opts = DecodeOptions::default();
        // Corrective, downward, positive ("descend") against a threat 0.9 NM away at bearing
        // 12..18 degrees and 24,600 ft; the other with the threat's address, RA terminated.
        let descend = AcasRa {
            // ARA bits 9 (active), 10 (corrective), 11 (downward), 15 (positive).
            ara: Ara(0b11_1000_1000_0000),
            rac: Rac(0b0100),
            rat: false,
            mte: false,
            tti: 2,
            threat: Threat::Position { ac13: 0x1010, altitude_ft: Some(24_600), range: ThreatRange::TenthsNm(9), bearing: ThreatBearing::Sector(3) },
        };
        let single = trajair_core::modes::commb::Advisory::Single(trajair_core::modes::commb::SingleRa {
            corrective: true,
            downward_sense: true,
            increased_rate: false,
            sense_reversal: false,
            altitude_crossing: false,
            positive: true,
        });
        assert_eq!(descend.advisory(), single);
        let terminated = AcasRa { rat: true, tti: 1, threat: Threat::Address(0xABCDEF), ..descend };
        for ra in [descend, terminated] {
            let m = decode(&acas_ra_broadcast(0x4840D6, &ra), &opts).unwrap();
            assert_eq!((m.df, m.address, m.acas_ra()), (17, 0x4840D6, Some(Ok(ra))));
            let m = decode(&acas_commb_reply(0x4840D6, 25_000, &ra), &opts).unwrap();
            assert_eq!((m.df, m.address, m.acas_ra()), (20, 0x4840D6, Some(Ok(ra))));
            let Body::CommBAltitude(c) = m.body else { panic!("{m:?}") };
            assert_eq!(c.surveillance.altitude_ft, Some(25_000));
        }
        // DF16 carries no threat identity.
        assert_eq!(acas_coordination_reply(0x4840D6, 25_000, 6, &descend), None);
        let coordination = AcasRa { tti: 0, threat: Threat::None, ..descend };
        let f = acas_coordination_reply(0x4840D6, 25_000, 6, &coordination).unwrap();
        let m = decode(&f, &opts).unwrap();
        assert_eq!((m.df, m.address, m.acas_ra()), (16, 0x4840D6, Some(Ok(coordination))));
        let Body::LongAcas { acas, .. } = m.body else { panic!("{m:?}") };
        assert_eq!((acas.altitude_ft, acas.sl, acas.ri), (Some(25_000), 6, 3));
        assert_eq!(ac13_25ft(24_600), 0x1010);
    }

    #[test]
    fn altitude_coding_limits() {
        assert_eq!(ac12_25ft(38000), Some(0xC38));
        assert_eq!(ac12_25ft(1012), None);
        assert_eq!(ac12_25ft(-1025), None);
    }
}
