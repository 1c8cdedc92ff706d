//! The site: one validated value built once from `[site]` and handed to every part that
//! needs to know where the box is (ingest, predict, http and the page, metar, the tools).
//!
//! Geometry follows TrajAir (docs/reference/trajairnet.md 2.4): the runway frame has its
//! origin at the threshold of `frame_runway`, +x along the runway towards the opposite
//! threshold, +y 90 degrees left, km, computed from the receiver (TrajAir's `cam_ref`) as
//! range/bearing then an affine map (`trajair_core::frame::RunwayFrame`). KBTP written out
//! as a configuration (`Site::kbtp().config()`) is exactly the built-in default.
//!
//! The model was trained at KBTP (field elevation 1,248 ft, left traffic on both runway
//! ends). At another field its inputs are mapped so it sees the world it was trained on
//! ([`ModelView`]): z is uncorrected pressure altitude (about MSL at KBTP), so altitudes are
//! shifted by the difference of field elevations; where both ends of the frame runway have
//! right-hand traffic, the frame is mirrored (y, and the wind's y) for the model and mirrored
//! back on the way out. Mixed pattern sides are predicted as they are.
//!
//! Layer: data.
use serde::{Deserialize, Serialize};
use trajair_core::frame::{geodesic_inverse, FrameError, LatLon, RunwayFrame, SiteGeometry, KM_PER_FT};
use trajair_core::resample::FilterConfig;

/// KBTP's field elevation (ft), the elevation the model's altitudes are relative to.
pub const KBTP_FIELD_ELEVATION_FT: f64 = 1248.0;
/// TrajAir's altitude filter at KBTP (`int(Altitude) < 6000` ft).
pub const TRAJAIR_MAX_ALTITUDE_FT: i64 = 6000;
/// A runway threshold further than this from the receiver is a configuration error.
pub const MAX_THRESHOLD_DISTANCE_KM: f64 = 10.0;

/// Which side of the runway the traffic pattern is on, for aircraft landing on this end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatternSide {
    Left,
    Right,
}

/// One runway end, as `[[site.runway]]` gives it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunwayEnd {
    /// "08", "26", "17L", ...
    pub ident: String,
    /// Threshold position (degrees, WGS84).
    pub lat: f64,
    pub lon: f64,
    /// Threshold elevation (ft).
    pub elevation_ft: f64,
    pub pattern: PatternSide,
}

/// What the model is shown instead of the site's own frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ModelView {
    /// Subtracted from every z (km) on the way in, added on the way out.
    pub z_shift_km: f64,
    /// y (and the wind's y) negated both ways.
    pub mirror: bool,
}

impl ModelView {
    pub const IDENTITY: ModelView = ModelView { z_shift_km: 0.0, mirror: false };

    /// A site-frame point as the model sees it.
    pub fn to_model(&self, p: [f64; 3]) -> [f64; 3] {
        [p[0], if self.mirror { -p[1] } else { p[1] }, p[2] - self.z_shift_km]
    }

    /// A model point back in the site frame.
    pub fn from_model(&self, p: [f64; 3]) -> [f64; 3] {
        [p[0], if self.mirror { -p[1] } else { p[1] }, p[2] + self.z_shift_km]
    }

    /// A site-frame wind as the model sees it.
    pub fn wind_to_model(&self, w: [f64; 2]) -> [f64; 2] {
        [w[0], if self.mirror { -w[1] } else { w[1] }]
    }
}

/// Why a `[site]` was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SiteError {
    #[error("site.runway: at least the two ends of one runway are needed (got {0})")]
    TooFewRunways(usize),
    #[error("site.runway {ident:?}: latitude {lat} / longitude {lon} out of range (-90..90, -180..180)")]
    Coordinate { ident: String, lat: f64, lon: f64 },
    #[error("site.receiver_lat/receiver_lon: set both or neither, within -90..90 and -180..180")]
    Receiver,
    #[error("site.frame_runway {0:?} is not one of the site.runway idents ({1})")]
    UnknownFrameRunway(String, String),
    #[error("site.runway {0:?}: its opposite end {1:?} is not listed")]
    NoOppositeEnd(String, String),
    #[error("site.runway {0:?} and {1:?}: both thresholds are at one point")]
    SameThreshold(String, String),
    #[error("site.runway {ident:?}: threshold {km:.1} km from the receiver, more than {MAX_THRESHOLD_DISTANCE_KM} km (wrong coordinates?)")]
    TooFar { ident: String, km: f64 },
    #[error("site.runway: ident {0:?} listed twice")]
    Duplicate(String),
    #[error("site.field_elevation_ft {0} is not a plausible field elevation (-1500..15000 ft)")]
    Elevation(f64),
    #[error("site.airport {0:?} is not an ICAO code (4 letters or digits)")]
    Airport(String),
    #[error("site: {0:?}")]
    Frame(FrameError),
}

/// The runway end opposite `ident`: number + 18 (mod 36), L and R swapped.
pub fn opposite_ident(ident: &str) -> Option<String> {
    let digits: String = ident.chars().take_while(|c| c.is_ascii_digit()).collect();
    let suffix = &ident[digits.len()..];
    let n: u32 = digits.parse().ok()?;
    if !(1..=36).contains(&n) || digits.len() > 2 {
        return None;
    }
    let m = (n + 17) % 36 + 1;
    let suffix = match suffix {
        "" => "",
        "L" => "R",
        "R" => "L",
        "C" => "C",
        _ => return None,
    };
    Some(format!("{m:02}{suffix}"))
}

/// The site as the daemon uses it.
#[derive(Clone, Debug)]
pub struct Site {
    pub airport: String,
    pub field_elevation_ft: f64,
    /// The antenna, or None (then the frame origin stands in for it).
    pub receiver: Option<LatLon>,
    pub runways: Vec<RunwayEnd>,
    pub frame_runway: String,
    /// The frame runway's two ends: (origin, far).
    pub frame_ends: (RunwayEnd, RunwayEnd),
    pub frame: RunwayFrame,
    /// TrajAir's filters for this site: airborne, range from the receiver, altitude above
    /// the field (KBTP's 6,000 ft MSL is 4,752 ft above its field).
    pub filters: FilterConfig,
    pub model_view: ModelView,
}

/// The `[site]` keys that describe the geometry (the rest of `[site]` is in `config`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SiteDescription {
    pub airport: String,
    pub field_elevation_ft: f64,
    pub receiver_lat: Option<f64>,
    pub receiver_lon: Option<f64>,
    pub frame_runway: String,
    pub runway: Vec<RunwayEnd>,
}

impl SiteDescription {
    /// KBTP as TrajAir recorded it (trajairnet.md 2.4): receiver (`cam_ref`), runway 08/26
    /// thresholds, left traffic both ways, field elevation 1,248 ft.
    pub fn kbtp() -> Self {
        let g = SiteGeometry::KBTP;
        SiteDescription {
            airport: "KBTP".into(),
            field_elevation_ft: KBTP_FIELD_ELEVATION_FT,
            receiver_lat: Some(g.receiver.lat_deg),
            receiver_lon: Some(g.receiver.lon_deg),
            frame_runway: "08".into(),
            runway: vec![
                RunwayEnd { ident: "08".into(), lat: g.threshold_origin.lat_deg, lon: g.threshold_origin.lon_deg, elevation_ft: 1248.0, pattern: PatternSide::Left },
                RunwayEnd { ident: "26".into(), lat: g.threshold_far.lat_deg, lon: g.threshold_far.lon_deg, elevation_ft: 1248.0, pattern: PatternSide::Left },
            ],
        }
    }
}

fn coordinate_ok(lat: f64, lon: f64) -> bool {
    lat.is_finite() && lon.is_finite() && (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)
}

impl Site {
    pub fn kbtp() -> Site {
        // The built-in description is valid (a test checks it); no panic path otherwise.
        Site::build(&SiteDescription::kbtp()).unwrap_or_else(|_| Site {
            airport: "KBTP".into(),
            field_elevation_ft: KBTP_FIELD_ELEVATION_FT,
            receiver: Some(SiteGeometry::KBTP.receiver),
            runways: SiteDescription::kbtp().runway,
            frame_runway: "08".into(),
            frame_ends: (SiteDescription::kbtp().runway[0].clone(), SiteDescription::kbtp().runway[1].clone()),
            frame: RunwayFrame::kbtp(),
            filters: FilterConfig::default(),
            model_view: ModelView::IDENTITY,
        })
    }

    /// Builds and checks a site.
    pub fn build(d: &SiteDescription) -> Result<Site, SiteError> {
        let airport_ok = d.airport.len() == 4 && d.airport.chars().all(|c| c.is_ascii_alphanumeric());
        if !airport_ok {
            return Err(SiteError::Airport(d.airport.clone()));
        }
        if !(d.field_elevation_ft.is_finite() && (-1500.0..=15000.0).contains(&d.field_elevation_ft)) {
            return Err(SiteError::Elevation(d.field_elevation_ft));
        }
        let receiver = match (d.receiver_lat, d.receiver_lon) {
            (None, None) => None,
            (Some(lat), Some(lon)) if coordinate_ok(lat, lon) => Some(LatLon::new(lat, lon)),
            _ => return Err(SiteError::Receiver),
        };
        if d.runway.len() < 2 {
            return Err(SiteError::TooFewRunways(d.runway.len()));
        }
        for (i, r) in d.runway.iter().enumerate() {
            if !coordinate_ok(r.lat, r.lon) {
                return Err(SiteError::Coordinate { ident: r.ident.clone(), lat: r.lat, lon: r.lon });
            }
            if d.runway[..i].iter().any(|o| o.ident == r.ident) {
                return Err(SiteError::Duplicate(r.ident.clone()));
            }
        }
        let idents = || d.runway.iter().map(|r| r.ident.as_str()).collect::<Vec<_>>().join(", ");
        let origin = d.runway.iter().find(|r| r.ident == d.frame_runway).ok_or_else(|| SiteError::UnknownFrameRunway(d.frame_runway.clone(), idents()))?;
        let far_ident = opposite_ident(&origin.ident).unwrap_or_default();
        let far = d.runway.iter().find(|r| r.ident == far_ident).ok_or_else(|| SiteError::NoOppositeEnd(origin.ident.clone(), far_ident.clone()))?;
        if origin.lat == far.lat && origin.lon == far.lon {
            return Err(SiteError::SameThreshold(origin.ident.clone(), far.ident.clone()));
        }
        let o = LatLon::new(origin.lat, origin.lon);
        let centre = receiver.unwrap_or(o);
        for r in &d.runway {
            let (m, _) = geodesic_inverse(centre, LatLon::new(r.lat, r.lon)).map_err(SiteError::Frame)?;
            if m / 1000.0 > MAX_THRESHOLD_DISTANCE_KM {
                return Err(SiteError::TooFar { ident: r.ident.clone(), km: m / 1000.0 });
            }
        }
        let frame = RunwayFrame::new(SiteGeometry { receiver: centre, threshold_origin: o, threshold_far: LatLon::new(far.lat, far.lon) }).map_err(SiteError::Frame)?;
        let shift_ft = d.field_elevation_ft - KBTP_FIELD_ELEVATION_FT;
        let filters = FilterConfig { max_altitude_ft: TRAJAIR_MAX_ALTITUDE_FT + shift_ft.round() as i64, ..FilterConfig::default() };
        let mirror = origin.pattern == PatternSide::Right && far.pattern == PatternSide::Right;
        Ok(Site {
            airport: d.airport.clone(),
            field_elevation_ft: d.field_elevation_ft,
            receiver,
            runways: d.runway.clone(),
            frame_runway: d.frame_runway.clone(),
            frame_ends: (origin.clone(), far.clone()),
            frame,
            filters,
            model_view: ModelView { z_shift_km: shift_ft * KM_PER_FT, mirror },
        })
    }

    /// The position the receiver stands for: the antenna, or the frame origin.
    pub fn receiver_or_origin(&self) -> LatLon {
        self.receiver.unwrap_or(self.frame.site().threshold_origin)
    }

    /// Written back as a description (what `[site]` would say).
    pub fn description(&self) -> SiteDescription {
        SiteDescription {
            airport: self.airport.clone(),
            field_elevation_ft: self.field_elevation_ft,
            receiver_lat: self.receiver.map(|r| r.lat_deg),
            receiver_lon: self.receiver.map(|r| r.lon_deg),
            frame_runway: self.frame_runway.clone(),
            runway: self.runways.clone(),
        }
    }

    /// The site as the daemon sees it (`trajaird site`, `receiver.json`'s companion
    /// `/api/site`, the `sites` table): geometry, frame, filters, model view.
    pub fn json(&self) -> serde_json::Value {
        let a = self.frame.affine();
        let runways: Vec<serde_json::Value> = self
            .runways
            .iter()
            .map(|r| {
                let p = self.frame.to_runway(LatLon::new(r.lat, r.lon), r.elevation_ft).ok();
                serde_json::json!({
                    "ident": r.ident, "lat": r.lat, "lon": r.lon, "elevation_ft": r.elevation_ft, "pattern": r.pattern,
                    "x_km": p.map(|p| p.x_km), "y_km": p.map(|p| p.y_km),
                })
            })
            .collect();
        let centre = self.receiver_or_origin();
        serde_json::json!({
            "airport": self.airport,
            "field_elevation_ft": self.field_elevation_ft,
            "receiver": self.receiver.map(|r| serde_json::json!({"lat": r.lat_deg, "lon": r.lon_deg})),
            "frame": {
                "runway": self.frame_runway,
                "origin": {"lat": self.frame.site().threshold_origin.lat_deg, "lon": self.frame.site().threshold_origin.lon_deg},
                "towards": self.frame_ends.1.ident,
                "x_bearing_deg": self.frame.x_bearing_deg(),
                "centre": {"lat": centre.lat_deg, "lon": centre.lon_deg},
                "affine": [[a[(0, 0)], a[(0, 1)], a[(0, 2)]], [a[(1, 0)], a[(1, 1)], a[(1, 2)]]],
            },
            "runways": runways,
            "filters": {
                "airborne_only": self.filters.require_airborne,
                "max_range_km": self.filters.max_range_km,
                "max_altitude_ft": self.filters.max_altitude_ft,
                "max_altitude_above_field_ft": self.filters.max_altitude_ft as f64 - self.field_elevation_ft,
            },
            "model_view": self.model_view,
            "model_trained_at": "KBTP, left traffic on both runway ends",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kbtp_written_out_is_todays_frame_exactly() {
        let site = Site::build(&SiteDescription::kbtp()).unwrap();
        let today = RunwayFrame::kbtp();
        let (a, b) = (site.frame.affine(), today.affine());
        for i in 0..3 {
            for j in 0..3 {
                assert!((a[(i, j)] - b[(i, j)]).abs() <= 1e-9, "{i},{j}: {} vs {}", a[(i, j)], b[(i, j)]);
            }
        }
        assert_eq!(site.frame.x_bearing_deg(), today.x_bearing_deg());
        assert_eq!(site.filters, FilterConfig::default());
        assert_eq!(site.model_view, ModelView::IDENTITY);
        // A point maps identically both ways.
        let p = LatLon::new(40.79, -79.93);
        assert_eq!(site.frame.to_runway(p, 2500.0).unwrap(), today.to_runway(p, 2500.0).unwrap());
    }

    #[test]
    fn opposite_ends() {
        assert_eq!(opposite_ident("08").as_deref(), Some("26"));
        assert_eq!(opposite_ident("26").as_deref(), Some("08"));
        assert_eq!(opposite_ident("18").as_deref(), Some("36"));
        assert_eq!(opposite_ident("36").as_deref(), Some("18"));
        assert_eq!(opposite_ident("17L").as_deref(), Some("35R"));
        assert_eq!(opposite_ident("09C").as_deref(), Some("27C"));
        assert_eq!(opposite_ident("37"), None);
        assert_eq!(opposite_ident("H1"), None);
    }

    fn with(f: impl FnOnce(&mut SiteDescription)) -> Result<Site, SiteError> {
        let mut d = SiteDescription::kbtp();
        f(&mut d);
        Site::build(&d)
    }

    #[test]
    fn bad_sites_are_refused_with_their_reason() {
        assert!(matches!(with(|d| d.runway[1].lat += 0.2), Err(SiteError::TooFar { .. })), "{:?}", with(|d| d.runway[1].lat += 0.2));
        assert!(matches!(with(|d| { d.runway[1].lat = d.runway[0].lat; d.runway[1].lon = d.runway[0].lon; }), Err(SiteError::SameThreshold(..))));
        assert!(matches!(with(|d| d.runway[0].lat = 95.0), Err(SiteError::Coordinate { .. })));
        assert!(matches!(with(|d| d.frame_runway = "17".into()), Err(SiteError::UnknownFrameRunway(..))));
        assert!(matches!(with(|d| d.runway[1].ident = "27".into()), Err(SiteError::NoOppositeEnd(..))));
        assert!(matches!(with(|d| { d.receiver_lat = None; }), Err(SiteError::Receiver)));
        assert!(matches!(with(|d| d.runway.truncate(1)), Err(SiteError::TooFewRunways(1))));
        assert!(matches!(with(|d| d.airport = "BTP".into()), Err(SiteError::Airport(_))));
        // Without a receiver the frame origin stands in for it.
        let s = with(|d| { d.receiver_lat = None; d.receiver_lon = None; }).unwrap();
        assert_eq!(s.receiver_or_origin(), LatLon::new(40.774548, -79.959237));
    }

    #[test]
    fn right_hand_both_ways_mirrors_and_elevation_shifts() {
        let s = with(|d| {
            d.field_elevation_ft = 5434.0;
            d.runway[0].pattern = PatternSide::Right;
            d.runway[1].pattern = PatternSide::Right;
        })
        .unwrap();
        assert!(s.model_view.mirror);
        assert!((s.model_view.z_shift_km - (5434.0 - 1248.0) * KM_PER_FT).abs() < 1e-12);
        assert_eq!(s.filters.max_altitude_ft, 6000 + 5434 - 1248);
        let p = [1.0, 0.5, 1.9];
        let m = s.model_view.to_model(p);
        assert_eq!(m[1], -0.5);
        assert_eq!(s.model_view.from_model(m), p);
        assert_eq!(s.model_view.wind_to_model([2.0, 3.0]), [2.0, -3.0]);
        // Mixed sides: not mirrored.
        assert!(!with(|d| d.runway[0].pattern = PatternSide::Right).unwrap().model_view.mirror);
    }
}
