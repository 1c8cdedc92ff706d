//! Mode S frame *encoders* for synthesised captures: DF17 extended squitter identification
//! (TC 1-4), airborne position with barometric altitude (TC 9-18) and airborne velocity
//! (TC 19 subtype 1, ground speed), and the DF11 acquisition squitter.
//!
//! Field layouts: ICAO Annex 10 Vol. IV 3.1.2 (DF11, DF17 framing, parity) and RTCA DO-260B
//! 2.2.3.2 (ME fields), as restated in "The 1090 MHz Riddle". Parity: the CRC-24 of
//! `trajair_core::modes::crc`, so encoder and decoder share one polynomial implementation.
use super::bits::put_bits;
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

    #[test]
    fn altitude_coding_limits() {
        assert_eq!(ac12_25ft(38000), Some(0xC38));
        assert_eq!(ac12_25ft(1012), None);
        assert_eq!(ac12_25ft(-1025), None);
    }
}
