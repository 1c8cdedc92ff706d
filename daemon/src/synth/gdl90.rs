//! GDL 90 *encoders* for synthesised captures: Heartbeat (ID 0) and Traffic Report (ID 20),
//! framed with flags, byte stuffing and the FCS.
//!
//! Garmin 560-1058-00 Rev A: framing 2.2.1 (0x7E flags, 0x7D escapes with XOR 0x20), FCS
//! 2.2.3 (`trajair_core::framing::gdl90::gdl90_fcs`, sent LSB first), Heartbeat 3.1, Traffic
//! Report 3.5.1 (27-byte body; lat/lon 24-bit semicircles, altitude (ft + 1000)/25,
//! velocity kt, vertical rate in 64 ft/min, track 360/256 deg).
use super::bits::put_bits;
use trajair_core::framing::gdl90_fcs;

/// Frames an unstuffed message (ID + data): flag, stuffed message + FCS (LSB first), flag.
pub fn frame(message: &[u8]) -> Vec<u8> {
    let fcs = gdl90_fcs(message);
    let mut out = Vec::with_capacity(message.len() + 6);
    out.push(0x7E);
    for &b in message.iter().chain(fcs.to_le_bytes().iter()) {
        if b == 0x7E || b == 0x7D {
            out.push(0x7D);
            out.push(b ^ 0x20);
        } else {
            out.push(b);
        }
    }
    out.push(0x7E);
    out
}

/// Heartbeat: GPS valid, UAT initialised, UTC OK; `seconds_since_midnight` (0..86400).
pub fn heartbeat(seconds_since_midnight: u32) -> [u8; 7] {
    let ts = seconds_since_midnight % 86_400;
    let status2 = (u8::from(ts & 0x1_0000 != 0) << 7) | 0x01;
    let low = (ts & 0xFFFF) as u16;
    let [l0, l1] = low.to_le_bytes();
    [0x00, 0x81, status2, l0, l1, 0x00, 0x00]
}

/// What one traffic target reports.
#[derive(Clone, Debug)]
pub struct Traffic {
    pub address: u32,
    pub lat: f64,
    pub lon: f64,
    pub altitude_ft: i32,
    pub nic: u8,
    pub nac_p: u8,
    pub speed_kt: f64,
    pub vertical_fpm: f64,
    pub track_deg: f64,
    pub emitter_category: u8,
    pub callsign: String,
}

/// Traffic Report (ID 20): ADS-B with ICAO address, airborne, true track.
pub fn traffic_report(t: &Traffic) -> [u8; 28] {
    let mut m = [0u8; 28];
    m[0] = 20;
    let body = &mut m[1..];
    put_bits(body, 0, 4, 0); // no alert
    put_bits(body, 4, 4, 0); // ADS-B, ICAO address
    put_bits(body, 8, 24, u64::from(t.address & 0xFF_FFFF));
    let semicircle = |deg: f64| ((deg * f64::from(1u32 << 23) / 180.0).round() as i64 as u64) & 0xFF_FFFF;
    put_bits(body, 32, 24, semicircle(t.lat));
    put_bits(body, 56, 24, semicircle(t.lon));
    let alt = if (-1000..=101_350).contains(&t.altitude_ft) { ((t.altitude_ft + 1000) / 25) as u64 } else { 0xFFF };
    put_bits(body, 80, 12, alt);
    put_bits(body, 92, 4, 0b1001); // airborne, updated, true track
    put_bits(body, 96, 4, u64::from(t.nic.min(15)));
    put_bits(body, 100, 4, u64::from(t.nac_p.min(15)));
    put_bits(body, 104, 12, (t.speed_kt.round().max(0.0) as u64).min(0xFFE));
    let vv = ((t.vertical_fpm / 64.0).round() as i64).clamp(-510, 510);
    put_bits(body, 116, 12, (vv as u64) & 0xFFF);
    put_bits(body, 128, 8, ((t.track_deg.rem_euclid(360.0) * 256.0 / 360.0).round() as u64) % 256);
    put_bits(body, 136, 8, u64::from(t.emitter_category));
    let cs = t.callsign.as_bytes();
    for k in 0..8 {
        let c = cs.get(k).copied().filter(|c| c.is_ascii_alphanumeric()).unwrap_or(b' ');
        put_bits(body, 144 + 8 * k, 8, u64::from(c.to_ascii_uppercase()));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::gdl90::{decode, Message};

    /// The ICD's own examples: the heartbeat frame (3.1) and the traffic report (3.5.2).
    #[test]
    fn icd_examples_are_reproduced() {
        let mut hb = heartbeat(53467);
        hb[5] = 0x08;
        hb[6] = 0x02;
        hb[1] = 0x81;
        hb[2] = 0x41; // the example also sets CSA-requested
        assert_eq!(frame(&hb), [0x7E, 0x00, 0x81, 0x41, 0xDB, 0xD0, 0x08, 0x02, 0xB3, 0x8B, 0x7E]);
        let t = Traffic {
            address: 0xAB4549,
            lat: 44.90707,
            lon: -122.99486,
            altitude_ft: 5000,
            nic: 10,
            nac_p: 9,
            speed_kt: 123.0,
            vertical_fpm: 64.0,
            track_deg: 45.0,
            emitter_category: 1,
            callsign: "N825V".into(),
        };
        let expected = [
            0x14, 0x00, 0xAB, 0x45, 0x49, 0x1F, 0xEF, 0x15, 0xA8, 0x89, 0x78, 0x0F, 0x09, 0xA9, 0x07, 0xB0, 0x01,
            0x20, 0x01, 0x4E, 0x38, 0x32, 0x35, 0x56, 0x20, 0x20, 0x20, 0x00,
        ];
        assert_eq!(traffic_report(&t), expected);
        match decode(&traffic_report(&t)).unwrap() {
            Message::TrafficReport(r) => assert_eq!(r.pressure_altitude_ft, Some(5000)),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn stuffing_escapes_flags_and_escapes() {
        let f = frame(&[0x02, 0x7E, 0x7D]);
        assert_eq!(&f[..6], &[0x7E, 0x02, 0x7D, 0x5E, 0x7D, 0x5D]);
        assert_eq!(f.last(), Some(&0x7E));
    }
}
