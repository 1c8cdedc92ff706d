//! UAT ADS-B downlink *encoders* for synthesised captures, and the dump978-fa text line.
//!
//! Payload layout: RTCA DO-282B 2.2.4.5 (HDR, State Vector, Mode Status), as restated in
//! docs/reference/adsb.md 5.3 (1-based byte.bit positions). Basic payload type 0 = HDR + SV
//! (18 bytes); long payload type 1 = HDR + SV + MS + AUXSV (34 bytes). Text line:
//! dump978-fa `uat_message.cc` output, `-<hex>;rs=<n>;rssi=<dB>;t=<unix s.ms>;`.
use super::bits::put_bits;

/// 0-based bit offset of 1-based `byte.bit` (bit 1 = MSB).
const fn at(byte: usize, bit: usize) -> usize {
    (byte - 1) * 8 + (bit - 1)
}

/// What one UAT target reports.
#[derive(Clone, Copy, Debug)]
pub struct UatState {
    pub address: u32,
    pub lat: f64,
    pub lon: f64,
    /// Pressure altitude, ft (25 ft steps).
    pub altitude_ft: i32,
    pub north_kt: f64,
    pub east_kt: f64,
    pub vertical_fpm: f64,
}

fn header_and_state_vector(buf: &mut [u8], payload_type: u8, s: &UatState) {
    put_bits(buf, at(1, 1), 5, u64::from(payload_type));
    put_bits(buf, at(1, 6), 3, 0); // ADS-B, ICAO address
    put_bits(buf, at(2, 1), 24, u64::from(s.address & 0xFF_FFFF));
    let scale = f64::from(1u32 << 24) / 360.0;
    let lat = if s.lat < 0.0 { s.lat + 180.0 } else { s.lat };
    let lon = if s.lon < 0.0 { s.lon + 360.0 } else { s.lon };
    put_bits(buf, at(5, 1), 23, ((lat * scale).round() as u64) & 0x7F_FFFF);
    put_bits(buf, at(7, 8), 24, ((lon * scale).round() as u64) & 0xFF_FFFF);
    put_bits(buf, at(10, 8), 1, 0); // barometric altitude
    let alt = if s.altitude_ft % 25 == 0 && (-1000..=101_350).contains(&s.altitude_ft) {
        ((s.altitude_ft + 1025) / 25) as u64
    } else {
        0
    };
    put_bits(buf, at(11, 1), 12, alt);
    put_bits(buf, at(12, 5), 4, 8); // NIC 8
    put_bits(buf, at(13, 1), 2, 0); // airborne, subsonic
    let component = |v: f64| (u64::from(v < 0.0), (v.abs().round() as u64).min(1022) + 1);
    let (south, ns) = component(s.north_kt);
    let (west, ew) = component(s.east_kt);
    put_bits(buf, at(13, 4), 1, south);
    put_bits(buf, at(13, 5), 10, ns);
    put_bits(buf, at(14, 7), 1, west);
    put_bits(buf, at(14, 8), 10, ew);
    put_bits(buf, at(16, 2), 1, 1); // baro vertical rate
    put_bits(buf, at(16, 3), 1, u64::from(s.vertical_fpm < 0.0));
    put_bits(buf, at(16, 4), 9, ((s.vertical_fpm.abs() / 64.0).round() as u64).min(510) + 1);
    put_bits(buf, at(17, 5), 1, 1); // UTC coupled
}

/// Basic ADS-B downlink (payload type 0, 18 bytes).
pub fn basic(s: &UatState) -> [u8; 18] {
    let mut buf = [0u8; 18];
    header_and_state_vector(&mut buf, 0, s);
    buf
}

const BASE40: &[u8; 40] = b"0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ *??";

fn base40(c: u8) -> u64 {
    BASE40.iter().position(|&x| x == c.to_ascii_uppercase()).unwrap_or(37) as u64
}

/// Long ADS-B downlink (payload type 1: SV + Mode Status with callsign + AUXSV, 34 bytes).
pub fn long_with_callsign(s: &UatState, emitter_category: u8, callsign: &str) -> [u8; 34] {
    let mut buf = [0u8; 34];
    header_and_state_vector(&mut buf, 1, s);
    let c: Vec<u64> = (0..8).map(|k| base40(callsign.as_bytes().get(k).copied().unwrap_or(b' '))).collect();
    let w1 = u64::from(emitter_category) * 1600 + c[0] * 40 + c[1];
    let w2 = c[2] * 1600 + c[3] * 40 + c[4];
    let w3 = c[5] * 1600 + c[6] * 40 + c[7];
    put_bits(&mut buf, at(18, 1), 16, w1);
    put_bits(&mut buf, at(20, 1), 16, w2);
    put_bits(&mut buf, at(22, 1), 16, w3);
    put_bits(&mut buf, at(24, 4), 3, 2); // MOPS version 2
    put_bits(&mut buf, at(26, 1), 4, 8); // NACp 8
    put_bits(&mut buf, at(27, 7), 1, 1); // CSID: callsign
    buf
}

/// One dump978-fa text line (with newline). `time_s` becomes `t=` with milliseconds.
pub fn text_line(payload: &[u8], rs_errors: u8, rssi_db: f64, time_s: f64) -> String {
    let mut line = String::with_capacity(payload.len() * 2 + 40);
    line.push('-');
    for b in payload {
        line.push_str(&format!("{b:02x}"));
    }
    line.push(';');
    if rs_errors > 0 {
        line.push_str(&format!("rs={rs_errors};"));
    }
    line.push_str(&format!("rssi={rssi_db:.1};t={time_s:.3};\n"));
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::uat::decode_downlink;

    #[test]
    fn basic_and_long_decode_to_their_fields() {
        let s = UatState { address: 0xA1279F, lat: 40.7801, lon: -79.9512, altitude_ft: 2025, north_kt: -80.0, east_kt: 60.0, vertical_fpm: -512.0 };
        let d = decode_downlink(&basic(&s)).unwrap();
        assert_eq!(d.header.address, 0xA1279F);
        assert_eq!(d.altitude_baro_ft(), Some(2025));
        let text = format!("{d:?}");
        let sv = d.state_vector.expect("state vector");
        let (lat, lon) = sv.position.expect("position");
        assert!((lat - s.lat).abs() < 3e-5 && (lon - s.lon).abs() < 3e-5, "{text}");
        let long = decode_downlink(&long_with_callsign(&s, 1, "A1279F")).unwrap();
        let text = format!("{long:?}");
        assert!(text.contains("A1279F"), "{text}");
    }

    #[test]
    fn text_line_has_the_dump978_fa_shape() {
        let line = text_line(&[0xAB, 0x01], 2, -12.34, 31463.05);
        assert_eq!(line, "-ab01;rs=2;rssi=-12.3;t=31463.050;\n");
        assert_eq!(text_line(&[0x00], 0, -3.0, 1.0), "-00;rssi=-3.0;t=1.000;\n");
    }
}
