//! Compact Position Reporting (CPR) decoding for 1090 MHz extended squitter.
//!
//! Follows DO-260B §A.1.7 (the same algorithms as ICAO Annex 10 Vol IV and "The 1090 MHz
//! Riddle", ch. "Airborne position" / "Surface position"): `NZ = 15` latitude zones, 17-bit
//! encoded latitude/longitude, the NL (number of longitude zones) function, global decoding
//! of an even/odd pair, surface global decoding with a reference (choosing the right
//! latitude hemisphere and longitude quadrant), and local (relative) decoding of a single
//! message against a reference position.
//!
//! Pair windows and plausibility are the tracker's business ([`crate::tracks`]); this module
//! is pure arithmetic. Floating point goes through `libm` in `f64`: the encoded resolution is
//! about 5 m airborne, and `f32` would lose that at longitudes near 180 degrees.

use core::f64::consts::PI;

/// Number of latitude zones between the equator and a pole (DO-260B §A.1.7.1).
pub const NZ: f64 = 15.0;
/// 2^17: the encoded CPR coordinates are 17-bit fractions of a zone.
pub const CPR_SCALE: f64 = 131_072.0;
/// Largest valid raw 17-bit CPR value.
pub const CPR_MAX: u32 = 131_071;

/// One encoded CPR position (the `F`, `LAT-CPR` and `LON-CPR` fields of an ES position).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CprCoordinate {
    /// `F` bit: false = even format, true = odd format.
    pub odd: bool,
    /// 17-bit encoded latitude.
    pub lat_cpr: u32,
    /// 17-bit encoded longitude.
    pub lon_cpr: u32,
}

/// A decoded position in degrees (WGS 84 latitude north positive, longitude east positive).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatLon {
    pub lat: f64,
    pub lon: f64,
}

/// Why a CPR decode produced no position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CprError {
    /// A raw coordinate does not fit in 17 bits.
    RawOutOfRange,
    /// Two frames of the same format were given where an even/odd pair is needed.
    NotAPair,
    /// The decoded latitude is outside -90..=90 (a corrupt frame).
    LatitudeOutOfRange,
    /// The even and odd latitudes lie in different NL zones: the aircraft crossed a zone
    /// boundary between the two frames, so the pair cannot be combined.
    ZoneMismatch,
    /// The reference position itself is not a valid latitude/longitude.
    BadReference,
}

/// Mathematical modulo (always non-negative for positive `m`), as CPR needs.
fn modulo(x: f64, m: f64) -> f64 {
    x - m * libm::floor(x / m)
}

fn modulo_i(x: i64, m: i64) -> i64 {
    x.rem_euclid(m)
}

/// Number of longitude zones at a latitude, NL(lat) (DO-260B §A.1.7.2 d).
///
/// NL(0) = 59, 2 just below |lat| = 87, 1 beyond 87 degrees. Out-of-range or non-finite
/// input yields 1 (the polar value) rather than panicking.
pub fn nl(lat: f64) -> u32 {
    let lat = libm::fabs(lat);
    if lat.is_nan() || lat >= 87.0 {
        // The standard's table defines NL = 2 up to 87 degrees (exclusive of the tiny rounding
        // slack above 86.535) and 1 beyond.
        return if lat.is_nan() || lat > 87.0 { 1 } else { 2 };
    }
    if lat == 0.0 {
        return 59;
    }
    let a = 1.0 - libm::cos(PI / (2.0 * NZ));
    let c = libm::cos(PI / 180.0 * lat);
    let arg = 1.0 - a / (c * c);
    if arg <= -1.0 {
        return 1;
    }
    let nl = libm::floor(2.0 * PI / libm::acos(arg));
    if nl < 1.0 {
        1
    } else if nl > 59.0 {
        59
    } else {
        nl as u32
    }
}

fn check_raw(c: &CprCoordinate) -> Result<(), CprError> {
    if c.lat_cpr > CPR_MAX || c.lon_cpr > CPR_MAX {
        Err(CprError::RawOutOfRange)
    } else {
        Ok(())
    }
}

fn check_reference(r: &LatLon) -> Result<(), CprError> {
    if !(r.lat.is_finite() && r.lon.is_finite()) || libm::fabs(r.lat) > 90.0 || libm::fabs(r.lon) > 360.0 {
        Err(CprError::BadReference)
    } else {
        Ok(())
    }
}

/// Normalises a longitude into [-180, 180).
fn wrap_lon(lon: f64) -> f64 {
    lon - 360.0 * libm::floor((lon + 180.0) / 360.0)
}

/// Latitude index j and the two candidate latitudes shared by airborne and surface global
/// decoding; `span` is 360 (airborne) or 90 (surface).
fn global_latitudes(even: &CprCoordinate, odd: &CprCoordinate, span: f64) -> (f64, f64) {
    let lat0 = even.lat_cpr as f64;
    let lat1 = odd.lat_cpr as f64;
    let j = libm::floor((59.0 * lat0 - 60.0 * lat1) / CPR_SCALE + 0.5) as i64;
    let rlat0 = span / 60.0 * (modulo_i(j, 60) as f64 + lat0 / CPR_SCALE);
    let rlat1 = span / 59.0 * (modulo_i(j, 59) as f64 + lat1 / CPR_SCALE);
    (rlat0, rlat1)
}

/// Longitude of a global decode once the latitude (of the most recent frame) is known.
fn global_longitude(even: &CprCoordinate, odd: &CprCoordinate, rlat: f64, latest_is_odd: bool, span: f64) -> f64 {
    let nl = nl(rlat) as i64;
    let lon0 = even.lon_cpr as f64;
    let lon1 = odd.lon_cpr as f64;
    let m = libm::floor((lon0 * (nl - 1) as f64 - lon1 * nl as f64) / CPR_SCALE + 0.5) as i64;
    let (ni, frac) = if latest_is_odd {
        ((nl - 1).max(1), lon1 / CPR_SCALE)
    } else {
        (nl.max(1), lon0 / CPR_SCALE)
    };
    span / ni as f64 * (modulo_i(m, ni) as f64 + frac)
}

fn ordered(a: &CprCoordinate, b: &CprCoordinate) -> Result<(CprCoordinate, CprCoordinate), CprError> {
    check_raw(a)?;
    check_raw(b)?;
    match (a.odd, b.odd) {
        (false, true) => Ok((*a, *b)),
        (true, false) => Ok((*b, *a)),
        _ => Err(CprError::NotAPair),
    }
}

/// Global airborne decode of an even/odd pair (DO-260B §A.1.7.7). The position is the one of
/// `latest` (the more recently received frame); `other` is its partner of the other format.
/// Pair timing (how old `other` may be) is the caller's decision.
pub fn global_airborne(latest: &CprCoordinate, other: &CprCoordinate) -> Result<LatLon, CprError> {
    let (even, odd) = ordered(latest, other)?;
    let (mut rlat0, mut rlat1) = global_latitudes(&even, &odd, 360.0);
    // Southern hemisphere latitudes come out in 270..360.
    if rlat0 >= 270.0 {
        rlat0 -= 360.0;
    }
    if rlat1 >= 270.0 {
        rlat1 -= 360.0;
    }
    if !(-90.0..=90.0).contains(&rlat0) || !(-90.0..=90.0).contains(&rlat1) {
        return Err(CprError::LatitudeOutOfRange);
    }
    if nl(rlat0) != nl(rlat1) {
        return Err(CprError::ZoneMismatch);
    }
    let rlat = if latest.odd { rlat1 } else { rlat0 };
    let rlon = global_longitude(&even, &odd, rlat, latest.odd, 360.0);
    Ok(LatLon { lat: rlat, lon: wrap_lon(rlon) })
}

/// The surface latitude candidate (0..90 as decoded, or that minus 90, or 90 for a decoded 0)
/// nearest the reference latitude: the encoding repeats every 90 degrees.
fn nearest_surface_latitude(rlat: f64, ref_lat: f64) -> f64 {
    let mut best = rlat;
    for candidate in [rlat - 90.0, rlat + 90.0] {
        if (-90.0..=90.0).contains(&candidate) && libm::fabs(candidate - ref_lat) < libm::fabs(best - ref_lat) {
            best = candidate;
        }
    }
    best
}

/// Global surface decode of an even/odd pair with a reference position (DO-260B §A.1.7.8).
/// The surface encoding repeats every 90 degrees of latitude and longitude, so the solution
/// nearest `reference` (the receiver, or the aircraft's last known position) is chosen.
pub fn global_surface(latest: &CprCoordinate, other: &CprCoordinate, reference: &LatLon) -> Result<LatLon, CprError> {
    check_reference(reference)?;
    let (even, odd) = ordered(latest, other)?;
    let (rlat0, rlat1) = global_latitudes(&even, &odd, 90.0);
    let rlat0 = nearest_surface_latitude(rlat0, reference.lat);
    let rlat1 = nearest_surface_latitude(rlat1, reference.lat);
    if nl(rlat0) != nl(rlat1) {
        return Err(CprError::ZoneMismatch);
    }
    let rlat = if latest.odd { rlat1 } else { rlat0 };
    let mut rlon = global_longitude(&even, &odd, rlat, latest.odd, 90.0);
    // Move into the 90-degree quadrant nearest the reference longitude.
    rlon += libm::floor((reference.lon - rlon + 45.0) / 90.0) * 90.0;
    Ok(LatLon { lat: rlat, lon: wrap_lon(rlon) })
}

/// Local (relative) decode of one message against a reference position (DO-260B §A.1.7.5 /
/// §A.1.7.6). The result is always the candidate within half a zone of the reference, so it
/// is right only while the true position lies that close (about 180 NM airborne, 45 NM
/// surface): a reference farther away silently aliases. Range limits are therefore the
/// caller's job ([`crate::tracks`] applies them).
pub fn local(coord: &CprCoordinate, surface: bool, reference: &LatLon) -> Result<LatLon, CprError> {
    check_raw(coord)?;
    check_reference(reference)?;
    let span = if surface { 90.0 } else { 360.0 };
    let i = if coord.odd { 1.0 } else { 0.0 };
    let dlat = span / (60.0 - i);
    let frac_lat = coord.lat_cpr as f64 / CPR_SCALE;
    let j = libm::floor(reference.lat / dlat) + libm::floor(0.5 + modulo(reference.lat, dlat) / dlat - frac_lat);
    let mut rlat = dlat * (j + frac_lat);
    if rlat >= 270.0 {
        rlat -= 360.0;
    }
    if !(-90.0..=90.0).contains(&rlat) {
        return Err(CprError::LatitudeOutOfRange);
    }
    let ni = (nl(rlat) as i64 - i as i64).max(1);
    let dlon = span / ni as f64;
    let frac_lon = coord.lon_cpr as f64 / CPR_SCALE;
    let m = libm::floor(reference.lon / dlon) + libm::floor(0.5 + modulo(reference.lon, dlon) / dlon - frac_lon);
    let rlon = dlon * (m + frac_lon);
    Ok(LatLon { lat: rlat, lon: wrap_lon(rlon) })
}

/// CPR encoding of a position (DO-260B §A.1.7.3), for encoders such as the capture
/// synthesiser and for tests: `surface` selects the 90-degree surface encoding. Returns
/// `None` for a non-finite or out-of-range latitude/longitude.
pub fn encode(position: &LatLon, odd: bool, surface: bool) -> Option<CprCoordinate> {
    if !(position.lat.is_finite() && position.lon.is_finite()) || libm::fabs(position.lat) > 90.0 {
        return None;
    }
    let span = if surface { 90.0 } else { 360.0 };
    let i = if odd { 1.0 } else { 0.0 };
    let dlat = span / (60.0 - i);
    let yz = libm::floor(CPR_SCALE * modulo(position.lat, dlat) / dlat + 0.5);
    let rlat = dlat * (yz / CPR_SCALE + libm::floor(position.lat / dlat));
    let ni = (nl(rlat) as i64 - i as i64).max(1);
    let dlon = span / ni as f64;
    let xz = libm::floor(CPR_SCALE * modulo(position.lon, dlon) / dlon + 0.5);
    // 17-bit fields: an encoding that rounds up to 2^17 wraps to 0 (the next zone's origin).
    Some(CprCoordinate { odd, lat_cpr: (yz as u32) & CPR_MAX, lon_cpr: (xz as u32) & CPR_MAX })
}

/// Mean Earth radius (IUGG) used for plausibility distances.
pub const EARTH_RADIUS_M: f64 = 6_371_008.8;

/// Great-circle distance in metres (haversine), good to well under 0.5 % for the ranges a
/// receiver sees; used for speed/distance plausibility, not for navigation.
pub fn distance_m(a: &LatLon, b: &LatLon) -> f64 {
    let to_rad = PI / 180.0;
    let dlat = (b.lat - a.lat) * to_rad;
    let dlon = (b.lon - a.lon) * to_rad;
    let s = libm::sin(dlat / 2.0);
    let t = libm::sin(dlon / 2.0);
    let h = s * s + libm::cos(a.lat * to_rad) * libm::cos(b.lat * to_rad) * t * t;
    2.0 * EARTH_RADIUS_M * libm::asin(libm::sqrt(h.clamp(0.0, 1.0)))
}

/// Initial great-circle bearing from `a` to `b`, degrees clockwise from true north in
/// (0, 360] (readsb's `bearing`, which the plausibility check compares with the track).
pub fn bearing_deg(a: &LatLon, b: &LatLon) -> f64 {
    let to_rad = PI / 180.0;
    let (lat0, lat1) = (a.lat * to_rad, b.lat * to_rad);
    let dlon = (b.lon - a.lon) * to_rad;
    let y = libm::sin(dlon) * libm::cos(lat1);
    let x = libm::cos(lat0) * libm::sin(lat1) - libm::sin(lat0) * libm::cos(lat1) * libm::cos(dlon);
    let deg = libm::atan2(y, x) * (180.0 / PI) + 360.0;
    if deg > 360.0 {
        deg - 360.0
    } else {
        deg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(odd: bool, lat_cpr: u32, lon_cpr: u32) -> CprCoordinate {
        CprCoordinate { odd, lat_cpr, lon_cpr }
    }

    #[test]
    fn nl_edges() {
        assert_eq!(nl(0.0), 59);
        assert_eq!(nl(-0.0), 59);
        assert_eq!(nl(86.9), 2);
        assert_eq!(nl(87.0), 2);
        assert_eq!(nl(87.0001), 1);
        assert_eq!(nl(-89.9), 1);
        assert_eq!(nl(f64::NAN), 1);
    }

    #[test]
    fn book_airborne_pair() {
        // "The 1090 MHz Riddle", airborne position worked example (8D40621D58C382D690C8AC2863A7
        // even, 8D40621D58C386435CC412692AD6 odd; even is the newer): 52.2572021484375, 3.91937255859375.
        let even = c(false, 93000, 51372);
        let odd = c(true, 74158, 50194);
        let p = global_airborne(&even, &odd).unwrap();
        assert!((p.lat - 52.2572021484375).abs() < 1e-9, "{p:?}");
        assert!((p.lon - 3.91937255859375).abs() < 1e-9, "{p:?}");
        let q = local(&even, false, &LatLon { lat: 52.258, lon: 3.918 }).unwrap();
        assert!((q.lat - p.lat).abs() < 1e-9 && (q.lon - p.lon).abs() < 1e-9, "{q:?}");
    }

    #[test]
    fn pair_needs_both_formats() {
        assert_eq!(global_airborne(&c(true, 1, 1), &c(true, 2, 2)), Err(CprError::NotAPair));
        assert_eq!(global_airborne(&c(false, 1 << 17, 1), &c(true, 2, 2)), Err(CprError::RawOutOfRange));
    }

    #[test]
    fn local_aliases_beyond_half_a_zone() {
        // A reference 3.1 degrees north (more than half the 6-degree even zone) picks the next
        // zone's candidate: exactly one zone (6 degrees) off. This is why tracks limits range.
        let even = c(false, 93000, 51372);
        let q = local(&even, false, &LatLon { lat: 52.258 + 3.1, lon: 3.918 }).unwrap();
        assert!((q.lat - (52.2572021484375 + 6.0)).abs() < 1e-9, "{q:?}");
        assert_eq!(local(&even, false, &LatLon { lat: f64::NAN, lon: 3.918 }), Err(CprError::BadReference));
    }

    #[test]
    fn encode_round_trips_book_values() {
        // The book's even/odd frames of 52.2572, 3.9194 re-encode to their raw fields.
        let p = LatLon { lat: 52.2572021484375, lon: 3.91937255859375 };
        assert_eq!(encode(&p, false, false), Some(c(false, 93000, 51372)));
        let odd = encode(&p, true, false).unwrap();
        let q = local(&odd, false, &p).unwrap();
        assert!((q.lat - p.lat).abs() < 1e-4 && (q.lon - p.lon).abs() < 1e-4, "{q:?}");
        assert_eq!(encode(&LatLon { lat: f64::NAN, lon: 0.0 }, true, false), None);
    }

    #[test]
    fn distance_is_sane() {
        let a = LatLon { lat: 0.0, lon: 0.0 };
        let b = LatLon { lat: 1.0, lon: 0.0 };
        assert!((distance_m(&a, &b) - 111_195.0).abs() < 10.0);
    }
}
