//! CPR *encoding* of airborne positions (17-bit, even/odd), for synthesised captures.
//!
//! Follows RTCA DO-260B appendix A.1.7 / ICAO Doc 9871 C.2.6 as restated in "The 1090 MHz
//! Riddle" (J. Sun), chapter "Airborne position": NZ = 15, dLat = 360/(4 NZ - i) for
//! i = 0 (even) / 1 (odd), YZ = floor(2^17 MOD(lat, dLat)/dLat + 1/2), Rlat from YZ,
//! dLon = 360/max(NL(Rlat) - i, 1), XZ likewise, both taken modulo 2^17.

const NZ: f64 = 15.0;
const CPR_SCALE: f64 = 131_072.0; // 2^17

/// Number of longitude zones at `lat` (degrees), with the standard edge cases.
pub fn nl(lat: f64) -> u32 {
    let lat = lat.abs();
    if lat == 0.0 {
        return 59;
    }
    if lat == 87.0 {
        return 2;
    }
    if lat > 87.0 {
        return 1;
    }
    let a = 1.0 - (std::f64::consts::PI / (2.0 * NZ)).cos();
    let b = (std::f64::consts::PI / 180.0 * lat).cos().powi(2);
    (2.0 * std::f64::consts::PI / (1.0 - a / b).acos()).floor() as u32
}

/// MOD as the standards define it: always non-negative.
fn cpr_mod(x: f64, y: f64) -> f64 {
    x - y * (x / y).floor()
}

/// (lat_cpr, lon_cpr) of a position for the even (`odd = false`) or odd format.
pub fn encode_airborne(lat: f64, lon: f64, odd: bool) -> (u32, u32) {
    let i = if odd { 1.0 } else { 0.0 };
    let dlat = 360.0 / (4.0 * NZ - i);
    let yz = (CPR_SCALE * cpr_mod(lat, dlat) / dlat + 0.5).floor();
    let rlat = dlat * (yz / CPR_SCALE + (lat / dlat).floor());
    let zones = (f64::from(nl(rlat)) - i).max(1.0);
    let dlon = 360.0 / zones;
    let xz = (CPR_SCALE * cpr_mod(lon, dlon) / dlon + 0.5).floor();
    ((yz as i64).rem_euclid(1 << 17) as u32, (xz as i64).rem_euclid(1 << 17) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 1090 MHz Riddle worked example (ICAO 40621D): the decoded position
    /// 52.2572021484375 N, 3.91937255859375 E re-encodes to the frames' CPR fields.
    #[test]
    fn riddle_example_reencodes() {
        let (lat, lon) = (52.2572021484375, 3.91937255859375);
        assert_eq!(encode_airborne(lat, lon, false), (93000, 51372));
        // The odd frame is from another moment: its own latitude (the Riddle's lat_odd,
        // 52.26578017412606) re-encodes to its lat_cpr.
        assert_eq!(encode_airborne(52.26578017412606, lon, true).0, 74158);
    }

    #[test]
    fn nl_edges() {
        assert_eq!(nl(0.0), 59);
        assert_eq!(nl(87.0), 2);
        assert_eq!(nl(-88.0), 1);
        assert_eq!(nl(52.2572021484375), 36);
    }
}
