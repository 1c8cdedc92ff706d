//! The TrajAir runway frame: latitude/longitude <-> runway-aligned (x, y, z) km, and back.
//!
//! Follows TrajAir's preprocessing (`adsb_preprocess/utils.py::get_runway_transform` and
//! `convert_frame`, described in docs/reference/trajairnet.md section 2.4):
//! 1. WGS84 geodesic range `r` (km) and initial azimuth `b` from the receiver to the target,
//! 2. a flat azimuthal-equidistant east/north `E = r sin b`, `N = r cos b` around the receiver,
//! 3. a 2-D rigid (affine) map putting the origin at the first runway threshold with +x toward
//!    the second threshold and +y 90 degrees to the left, z up.
//!
//! `z` is the reported pressure altitude converted to km with nothing subtracted (section 2.4:
//! no field elevation, no QNH), exactly as the training data was built.
//!
//! The geodesic is solved with Vincenty's formulae on the WGS84 ellipsoid (T. Vincenty,
//! "Direct and inverse solutions of geodesics on the ellipsoid", Survey Review 23(176), 1975);
//! for the few-km lines used here they agree with Karney's algorithm (geographiclib, which
//! TrajAir used) to well under a millimetre. The affine map is a homogeneous 3x3 nalgebra
//! matrix built from the site geometry, so a non-KBTP site gets its own frame.
use nalgebra::{Matrix3, Vector3};

/// WGS84 semi-major axis (m).
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// Iteration cap for Vincenty's formulae; a few km lines converge in fewer than 10.
const VINCENTY_MAX_ITERATIONS: usize = 200;
/// Convergence threshold on lambda / sigma (radians, about 0.006 mm on the Earth).
const VINCENTY_EPSILON: f64 = 1e-12;

/// Feet to km, the TrajAir `feet2kmeter` conversion.
pub const KM_PER_FT: f64 = 0.3048 / 1000.0;

/// A WGS84 position in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

impl LatLon {
    pub const fn new(lat_deg: f64, lon_deg: f64) -> Self {
        Self { lat_deg, lon_deg }
    }
}

/// Where the receiver and the runway thresholds are. The runway frame has its origin at
/// `threshold_origin` and +x toward `threshold_far`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SiteGeometry {
    /// The ADS-B receiver (TrajAir's `cam_ref`, "setup location").
    pub receiver: LatLon,
    /// The threshold at the frame origin (KBTP: runway 08).
    pub threshold_origin: LatLon,
    /// The opposite threshold, defining +x (KBTP: runway 26).
    pub threshold_far: LatLon,
}

impl SiteGeometry {
    /// KBTP as TrajAir hard-codes it (trajairnet.md 2.4).
    pub const KBTP: SiteGeometry = SiteGeometry {
        receiver: LatLon::new(40.777888, -79.949864),
        threshold_origin: LatLon::new(40.774548, -79.959237),
        threshold_far: LatLon::new(40.778630, -79.942803),
    };
}

impl Default for SiteGeometry {
    fn default() -> Self {
        Self::KBTP
    }
}

/// Why a frame could not be built or a point converted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// A latitude outside [-90, 90], a longitude outside [-180, 360] or a non-finite value.
    InvalidCoordinate,
    /// The two runway thresholds coincide, so +x is undefined.
    DegenerateRunway,
    /// Vincenty's iteration did not converge (nearly antipodal points: never at one site).
    NoConvergence,
}

/// Geodesic range (m) and initial azimuth (degrees, -180..180 like geographiclib's `azi1`)
/// from `from` to `to` on WGS84 (Vincenty inverse).
pub fn geodesic_inverse(from: LatLon, to: LatLon) -> Result<(f64, f64), FrameError> {
    check_coordinate(from)?;
    check_coordinate(to)?;
    let b = WGS84_A * (1.0 - WGS84_F);
    let big_l = to_rad(to.lon_deg - from.lon_deg);
    let u1 = libm::atan((1.0 - WGS84_F) * libm::tan(to_rad(from.lat_deg)));
    let u2 = libm::atan((1.0 - WGS84_F) * libm::tan(to_rad(to.lat_deg)));
    let (sin_u1, cos_u1) = (libm::sin(u1), libm::cos(u1));
    let (sin_u2, cos_u2) = (libm::sin(u2), libm::cos(u2));

    let mut lambda = big_l;
    for _ in 0..VINCENTY_MAX_ITERATIONS {
        let (sin_l, cos_l) = (libm::sin(lambda), libm::cos(lambda));
        let t1 = cos_u2 * sin_l;
        let t2 = cos_u1 * sin_u2 - sin_u1 * cos_u2 * cos_l;
        let sin_sigma = libm::sqrt(t1 * t1 + t2 * t2);
        if sin_sigma == 0.0 {
            return Ok((0.0, 0.0));
        }
        let cos_sigma = sin_u1 * sin_u2 + cos_u1 * cos_u2 * cos_l;
        let sigma = libm::atan2(sin_sigma, cos_sigma);
        let sin_alpha = cos_u1 * cos_u2 * sin_l / sin_sigma;
        let cos2_alpha = 1.0 - sin_alpha * sin_alpha;
        // On the equator cos2_alpha is 0 and the term drops out.
        let cos_2sigma_m = if cos2_alpha != 0.0 {
            cos_sigma - 2.0 * sin_u1 * sin_u2 / cos2_alpha
        } else {
            0.0
        };
        let c = WGS84_F / 16.0 * cos2_alpha * (4.0 + WGS84_F * (4.0 - 3.0 * cos2_alpha));
        let previous = lambda;
        lambda = big_l
            + (1.0 - c)
                * WGS84_F
                * sin_alpha
                * (sigma
                    + c * sin_sigma
                        * (cos_2sigma_m + c * cos_sigma * (-1.0 + 2.0 * cos_2sigma_m * cos_2sigma_m)));
        if libm::fabs(lambda - previous) < VINCENTY_EPSILON {
            let (sin_l, cos_l) = (libm::sin(lambda), libm::cos(lambda));
            let u_sq = cos2_alpha * (WGS84_A * WGS84_A - b * b) / (b * b);
            let (big_a, big_b) = vincenty_ab(u_sq);
            let delta_sigma = vincenty_delta_sigma(big_b, sin_sigma, cos_sigma, cos_2sigma_m);
            let distance = b * big_a * (sigma - delta_sigma);
            let azimuth = libm::atan2(cos_u2 * sin_l, cos_u1 * sin_u2 - sin_u1 * cos_u2 * cos_l);
            return Ok((distance, to_deg(azimuth)));
        }
    }
    Err(FrameError::NoConvergence)
}

/// The point `distance_m` from `from` along initial azimuth `azimuth_deg` (Vincenty direct).
pub fn geodesic_direct(from: LatLon, azimuth_deg: f64, distance_m: f64) -> Result<LatLon, FrameError> {
    check_coordinate(from)?;
    if !azimuth_deg.is_finite() || !distance_m.is_finite() {
        return Err(FrameError::InvalidCoordinate);
    }
    let b = WGS84_A * (1.0 - WGS84_F);
    let alpha1 = to_rad(azimuth_deg);
    let (sin_a1, cos_a1) = (libm::sin(alpha1), libm::cos(alpha1));
    let tan_u1 = (1.0 - WGS84_F) * libm::tan(to_rad(from.lat_deg));
    let u1 = libm::atan(tan_u1);
    let (sin_u1, cos_u1) = (libm::sin(u1), libm::cos(u1));
    let sigma1 = libm::atan2(tan_u1, cos_a1);
    let sin_alpha = cos_u1 * sin_a1;
    let cos2_alpha = 1.0 - sin_alpha * sin_alpha;
    let u_sq = cos2_alpha * (WGS84_A * WGS84_A - b * b) / (b * b);
    let (big_a, big_b) = vincenty_ab(u_sq);

    let base = distance_m / (b * big_a);
    let mut sigma = base;
    let mut converged = false;
    for _ in 0..VINCENTY_MAX_ITERATIONS {
        let cos_2sigma_m = libm::cos(2.0 * sigma1 + sigma);
        let delta_sigma =
            vincenty_delta_sigma(big_b, libm::sin(sigma), libm::cos(sigma), cos_2sigma_m);
        let previous = sigma;
        sigma = base + delta_sigma;
        if libm::fabs(sigma - previous) < VINCENTY_EPSILON {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(FrameError::NoConvergence);
    }
    let cos_2sigma_m = libm::cos(2.0 * sigma1 + sigma);
    let (sin_s, cos_s) = (libm::sin(sigma), libm::cos(sigma));
    let t = sin_u1 * sin_s - cos_u1 * cos_s * cos_a1;
    let lat2 = libm::atan2(
        sin_u1 * cos_s + cos_u1 * sin_s * cos_a1,
        (1.0 - WGS84_F) * libm::sqrt(sin_alpha * sin_alpha + t * t),
    );
    let lambda = libm::atan2(sin_s * sin_a1, cos_u1 * cos_s - sin_u1 * sin_s * cos_a1);
    let c = WGS84_F / 16.0 * cos2_alpha * (4.0 + WGS84_F * (4.0 - 3.0 * cos2_alpha));
    let big_l = lambda
        - (1.0 - c)
            * WGS84_F
            * sin_alpha
            * (sigma + c * sin_s * (cos_2sigma_m + c * cos_s * (-1.0 + 2.0 * cos_2sigma_m * cos_2sigma_m)));
    Ok(LatLon::new(to_deg(lat2), from.lon_deg + to_deg(big_l)))
}

fn vincenty_ab(u_sq: f64) -> (f64, f64) {
    let big_a = 1.0 + u_sq / 16384.0 * (4096.0 + u_sq * (-768.0 + u_sq * (320.0 - 175.0 * u_sq)));
    let big_b = u_sq / 1024.0 * (256.0 + u_sq * (-128.0 + u_sq * (74.0 - 47.0 * u_sq)));
    (big_a, big_b)
}

fn vincenty_delta_sigma(big_b: f64, sin_sigma: f64, cos_sigma: f64, cos_2sigma_m: f64) -> f64 {
    let c2 = cos_2sigma_m * cos_2sigma_m;
    big_b
        * sin_sigma
        * (cos_2sigma_m
            + big_b / 4.0
                * (cos_sigma * (-1.0 + 2.0 * c2)
                    - big_b / 6.0 * cos_2sigma_m * (-3.0 + 4.0 * sin_sigma * sin_sigma) * (-3.0 + 4.0 * c2)))
}

fn check_coordinate(p: LatLon) -> Result<(), FrameError> {
    let ok = p.lat_deg.is_finite()
        && p.lon_deg.is_finite()
        && (-90.0..=90.0).contains(&p.lat_deg)
        && (-180.0..=360.0).contains(&p.lon_deg);
    if ok {
        Ok(())
    } else {
        Err(FrameError::InvalidCoordinate)
    }
}

fn to_rad(deg: f64) -> f64 {
    deg * (core::f64::consts::PI / 180.0)
}

fn to_deg(rad: f64) -> f64 {
    rad * (180.0 / core::f64::consts::PI)
}

/// A point in the runway frame (km).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunwayPoint {
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
}

/// The runway frame of one site: converts lat/lon/altitude to runway (x, y, z) km and back.
#[derive(Clone, Copy, Debug)]
pub struct RunwayFrame {
    site: SiteGeometry,
    /// Homogeneous map from receiver-centred (E, N, 1) km to (x, y, 1) km.
    en_to_xy: Matrix3<f64>,
    /// Its inverse, for serving predictions as lat/lon.
    xy_to_en: Matrix3<f64>,
    /// True bearing of +x (degrees), used to rotate the wind.
    x_bearing_deg: f64,
}

impl RunwayFrame {
    /// Builds the frame as `get_runway_transform` does: both thresholds in receiver-centred
    /// (E, N), origin at `threshold_origin`, +x along the unit vector to `threshold_far`.
    pub fn new(site: SiteGeometry) -> Result<Self, FrameError> {
        let origin = east_north_km(site.receiver, site.threshold_origin)?;
        let far = east_north_km(site.receiver, site.threshold_far)?;
        let along = far - origin;
        let length = along.norm();
        if length.is_nan() || length <= 1e-9 {
            return Err(FrameError::DegenerateRunway);
        }
        let u = along / length;
        // Rows: +x = u, +y = u rotated 90 degrees counter-clockwise (left of +x).
        let rotation = Matrix3::new(u.x, u.y, 0.0, -u.y, u.x, 0.0, 0.0, 0.0, 1.0);
        let shift = Matrix3::new(1.0, 0.0, -origin.x, 0.0, 1.0, -origin.y, 0.0, 0.0, 1.0);
        let en_to_xy = rotation * shift;
        let xy_to_en = en_to_xy.try_inverse().ok_or(FrameError::DegenerateRunway)?;
        let x_bearing_deg = normalise_deg(to_deg(libm::atan2(u.x, u.y)));
        Ok(Self { site, en_to_xy, xy_to_en, x_bearing_deg })
    }

    /// The KBTP frame of the TrajAir dataset.
    pub fn kbtp() -> Self {
        // The KBTP constants are valid, so only a bug in this module could fail here; fall
        // back to the published affine map rather than panic.
        Self::new(SiteGeometry::KBTP).unwrap_or(Self {
            site: SiteGeometry::KBTP,
            en_to_xy: KBTP_PUBLISHED_AFFINE,
            xy_to_en: KBTP_PUBLISHED_AFFINE.try_inverse().unwrap_or(Matrix3::identity()),
            x_bearing_deg: 71.906,
        })
    }

    pub fn site(&self) -> &SiteGeometry {
        &self.site
    }

    /// The homogeneous affine map (E, N, 1) km -> (x, y, 1) km.
    pub fn affine(&self) -> &Matrix3<f64> {
        &self.en_to_xy
    }

    /// True bearing (degrees, 0..360) of the +x axis (KBTP: 71.906).
    pub fn x_bearing_deg(&self) -> f64 {
        self.x_bearing_deg
    }

    /// Range (km) and bearing (deg) from the receiver, as TrajAir's raw `Range`/`Bearing`.
    pub fn range_bearing(&self, p: LatLon) -> Result<(f64, f64), FrameError> {
        let (s, azi) = geodesic_inverse(self.site.receiver, p)?;
        Ok((s / 1000.0, azi))
    }

    /// (x, y) km from the receiver-relative range (km) and bearing (deg): `convert_frame`.
    pub fn from_range_bearing(&self, range_km: f64, bearing_deg: f64) -> (f64, f64) {
        let b = to_rad(bearing_deg);
        let en = Vector3::new(range_km * libm::sin(b), range_km * libm::cos(b), 1.0);
        let xy = self.en_to_xy * en;
        (xy.x, xy.y)
    }

    /// Latitude/longitude and pressure altitude (ft) -> runway (x, y, z) km.
    pub fn to_runway(&self, p: LatLon, altitude_ft: f64) -> Result<RunwayPoint, FrameError> {
        if !altitude_ft.is_finite() {
            return Err(FrameError::InvalidCoordinate);
        }
        let (range_km, bearing) = self.range_bearing(p)?;
        let (x_km, y_km) = self.from_range_bearing(range_km, bearing);
        Ok(RunwayPoint { x_km, y_km, z_km: altitude_ft * KM_PER_FT })
    }

    /// Runway (x, y) km -> latitude/longitude: the exact inverse of [`Self::to_runway`]
    /// (affine inverse, then the geodesic direct problem from the receiver).
    pub fn to_lat_lon(&self, x_km: f64, y_km: f64) -> Result<LatLon, FrameError> {
        if !x_km.is_finite() || !y_km.is_finite() {
            return Err(FrameError::InvalidCoordinate);
        }
        let en = self.xy_to_en * Vector3::new(x_km, y_km, 1.0);
        let range_km = libm::hypot(en.x, en.y);
        if range_km == 0.0 {
            return Ok(self.site.receiver);
        }
        let bearing = to_deg(libm::atan2(en.x, en.y));
        let p = geodesic_direct(self.site.receiver, bearing, range_km * 1000.0)?;
        Ok(LatLon::new(p.lat_deg, normalise_lon(p.lon_deg)))
    }
}

/// The affine map as published in trajairnet.md 2.4 (8 significant digits), kept only as
/// a fallback and as the reference the tests compare the computed frame with.
pub const KBTP_PUBLISHED_AFFINE: Matrix3<f64> = Matrix3::new(
    0.950_549_52, 0.310_573_02, 0.867_331_04, -0.310_573_02, 0.950_549_52, 0.106_773_73, 0.0, 0.0, 1.0,
);

/// Receiver-centred flat east/north km of `p` (the `r sin b`, `r cos b` of TrajAir).
fn east_north_km(receiver: LatLon, p: LatLon) -> Result<nalgebra::Vector2<f64>, FrameError> {
    let (s, azi) = geodesic_inverse(receiver, p)?;
    let r = s / 1000.0;
    let b = to_rad(azi);
    Ok(nalgebra::Vector2::new(r * libm::sin(b), r * libm::cos(b)))
}

fn normalise_deg(d: f64) -> f64 {
    let r = libm::fmod(d, 360.0);
    if r < 0.0 {
        r + 360.0
    } else {
        r
    }
}

fn normalise_lon(d: f64) -> f64 {
    let r = normalise_deg(d + 180.0) - 180.0;
    if r == -180.0 {
        180.0
    } else {
        r
    }
}

/// Pressure altitude (ft) for a runway-frame z (km), rounded to the ADS-B 25 ft quantum.
pub fn z_km_to_altitude_ft_25(z_km: f64) -> i32 {
    let ft = z_km / KM_PER_FT;
    (libm::round(ft / 25.0) * 25.0) as i32
}
