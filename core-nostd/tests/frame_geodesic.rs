//! The runway frame and its inverse against points computed independently with
//! geographiclib + pyproj (tests/fixtures/geodesic_points.py -> kbtp_frame_points.csv).
use trajair_core::frame::{
    geodesic_direct, geodesic_inverse, z_km_to_altitude_ft_25, FrameError, LatLon, RunwayFrame,
    SiteGeometry, KBTP_PUBLISHED_AFFINE,
};

const POINTS_CSV: &str = include_str!("../../tests/fixtures/kbtp_frame_points.csv");

struct RefPoint {
    name: String,
    lat: f64,
    lon: f64,
    range_km: f64,
    bearing_deg: f64,
    x_km: f64,
    y_km: f64,
}

fn points() -> Vec<RefPoint> {
    POINTS_CSV
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let n = |i: usize| f[i].parse::<f64>().unwrap();
            RefPoint {
                name: f[0].to_string(),
                lat: n(1),
                lon: n(2),
                range_km: n(3),
                bearing_deg: n(4),
                x_km: n(5),
                y_km: n(6),
            }
        })
        .collect()
}

/// Metres between two nearby positions (equirectangular; exact enough for mm-size errors).
fn metres_apart(a: LatLon, b: LatLon) -> f64 {
    let k = 111_320.0;
    let dy = (a.lat_deg - b.lat_deg) * k;
    let dx = (a.lon_deg - b.lon_deg) * k * a.lat_deg.to_radians().cos();
    dx.hypot(dy)
}

#[test]
fn fixture_covers_ten_km_in_every_direction() {
    let p = points();
    assert!(p.len() > 400);
    assert!(p.iter().any(|q| q.range_km > 9.9));
    for quadrant in 0..4 {
        let lo = -180.0 + 90.0 * quadrant as f64;
        assert!(p
            .iter()
            .any(|q| q.bearing_deg >= lo && q.bearing_deg < lo + 90.0 && q.range_km > 5.0));
    }
}

#[test]
fn forward_frame_agrees_with_geographiclib_within_a_millimetre() {
    let frame = RunwayFrame::kbtp();
    let mut worst: f64 = 0.0;
    for q in points() {
        let r = frame.to_runway(LatLon::new(q.lat, q.lon), 1000.0).unwrap();
        let err_m = (r.x_km - q.x_km).hypot(r.y_km - q.y_km) * 1000.0;
        worst = worst.max(err_m);
        assert!(err_m < 1e-3, "{}: off by {err_m} m", q.name);
        assert!((r.z_km - 0.3048).abs() < 1e-12);
        if q.range_km > 0.0 {
            let (range, bearing) = frame.range_bearing(LatLon::new(q.lat, q.lon)).unwrap();
            assert!((range - q.range_km).abs() * 1000.0 < 1e-3, "{}", q.name);
            // Bearing matters only through the arc it sweeps at that range.
            let arc_m = (bearing - q.bearing_deg).abs().to_radians() * q.range_km * 1000.0;
            assert!(
                arc_m < 1e-3,
                "{}: {bearing} vs {}",
                q.name,
                q.bearing_deg
            );
        }
    }
    println!("worst forward error {worst:.6} m");
}

#[test]
fn inverse_frame_returns_the_reference_latlon_within_a_millimetre() {
    let frame = RunwayFrame::kbtp();
    let mut worst: f64 = 0.0;
    for q in points() {
        let p = frame.to_lat_lon(q.x_km, q.y_km).unwrap();
        let err = metres_apart(p, LatLon::new(q.lat, q.lon));
        worst = worst.max(err);
        assert!(err < 1e-3, "{}: inverse off by {err} m", q.name);
    }
    println!("worst inverse error {worst:.6} m");
}

#[test]
fn computed_affine_matches_the_published_kbtp_constants() {
    let frame = RunwayFrame::kbtp();
    let diff = frame.affine() - KBTP_PUBLISHED_AFFINE;
    assert!(diff.amax() < 1e-8, "{diff}");
    assert!((frame.x_bearing_deg() - 71.906).abs() < 1e-3, "{}", frame.x_bearing_deg());
    // trajairnet.md 2.4: 1 km due north of the 08 threshold maps to (0.311, 0.951).
    let north = geodesic_direct(SiteGeometry::KBTP.threshold_origin, 0.0, 1000.0).unwrap();
    let r = frame.to_runway(north, 0.0).unwrap();
    assert!((r.x_km - 0.311).abs() < 1e-3 && (r.y_km - 0.951).abs() < 1e-3, "{r:?}");
}

#[test]
fn another_site_gets_its_own_frame() {
    // Swap the thresholds: the origin moves to the 26 end and +x reverses.
    let site = SiteGeometry {
        threshold_origin: SiteGeometry::KBTP.threshold_far,
        threshold_far: SiteGeometry::KBTP.threshold_origin,
        ..SiteGeometry::KBTP
    };
    let frame = RunwayFrame::new(site).unwrap();
    let r = frame.to_runway(SiteGeometry::KBTP.threshold_origin, 0.0).unwrap();
    assert!((r.x_km - 1.459515532).abs() < 1e-6 && r.y_km.abs() < 1e-6, "{r:?}");
    assert!((frame.x_bearing_deg() - (71.906 + 180.0)).abs() < 0.01);
}

#[test]
fn bad_coordinates_are_typed_errors() {
    let frame = RunwayFrame::kbtp();
    assert_eq!(
        frame.to_runway(LatLon::new(f64::NAN, 0.0), 0.0),
        Err(FrameError::InvalidCoordinate)
    );
    assert_eq!(frame.to_runway(LatLon::new(91.0, 0.0), 0.0), Err(FrameError::InvalidCoordinate));
    assert_eq!(
        frame.to_runway(LatLon::new(40.0, -80.0), f64::INFINITY),
        Err(FrameError::InvalidCoordinate)
    );
    assert_eq!(frame.to_lat_lon(f64::NAN, 1.0), Err(FrameError::InvalidCoordinate));
    let same = SiteGeometry { threshold_far: SiteGeometry::KBTP.threshold_origin, ..SiteGeometry::KBTP };
    assert_eq!(RunwayFrame::new(same).err(), Some(FrameError::DegenerateRunway));
    assert_eq!(geodesic_inverse(LatLon::new(1.0, 2.0), LatLon::new(1.0, 2.0)), Ok((0.0, 0.0)));
}

#[test]
fn altitude_quantises_to_25_ft() {
    assert_eq!(z_km_to_altitude_ft_25(0.3048), 1000);
    assert_eq!(z_km_to_altitude_ft_25(0.3048 * 1012.4 / 1000.0), 1000);
    assert_eq!(z_km_to_altitude_ft_25(0.3048 * 1012.6 / 1000.0), 1025);
    assert_eq!(z_km_to_altitude_ft_25(-0.01), -25);
}
