//! CPR against the dump1090-fa / readsb `cprtests.c` tables (copied as data to
//! `../shared/vectors/cpr/*.csv`): global airborne pairs, global surface pairs with a reference
//! in every quadrant (poles and equator included), and relative (local) decodes. Agreement to
//! 1e-6 degrees; the tables print 6 decimals, so the bound is 1e-6 plus half a unit of rounding.
use trajair_core::cpr::{self, CprCoordinate, LatLon};

const SHARED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/vectors/cpr");
const TOLERANCE_DEG: f64 = 1.0e-6 + 0.5e-6;

fn rows(name: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(format!("{SHARED}/{name}")).expect("read CPR vectors");
    text.lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|f| f.trim().parse::<f64>().expect("number")).collect())
        .collect()
}

fn coord(odd: bool, lat: f64, lon: f64) -> CprCoordinate {
    CprCoordinate { odd, lat_cpr: lat as u32, lon_cpr: lon as u32 }
}

fn assert_close(got: LatLon, lat: f64, lon: f64, what: &str) {
    let dlon = ((got.lon - lon + 540.0) % 360.0 - 180.0).abs();
    assert!((got.lat - lat).abs() <= TOLERANCE_DEG && dlon <= TOLERANCE_DEG, "{what}: got {got:?}, want {lat},{lon}");
}

#[test]
#[ignore = "needs ../shared"]
fn global_airborne_table() {
    let rows = rows("global_airborne.csv");
    assert_eq!(rows.len(), 2);
    for r in rows {
        let even = coord(false, r[0], r[1]);
        let odd = coord(true, r[2], r[3]);
        assert_eq!(r[4], 0.0);
        assert_close(cpr::global_airborne(&even, &odd).unwrap(), r[5], r[6], "even newest");
        assert_close(cpr::global_airborne(&odd, &even).unwrap(), r[8], r[9], "odd newest");
    }
}

#[test]
#[ignore = "needs ../shared"]
fn global_surface_table_all_quadrants() {
    let rows = rows("global_surface.csv");
    assert_eq!(rows.len(), 23);
    for r in rows {
        let reference = LatLon { lat: r[0], lon: r[1] };
        let even = coord(false, r[2], r[3]);
        let odd = coord(true, r[4], r[5]);
        let what = format!("ref {},{}", r[0], r[1]);
        assert_eq!(r[6], 0.0);
        assert_close(cpr::global_surface(&even, &odd, &reference).unwrap(), r[7], r[8], &what);
        assert_close(cpr::global_surface(&odd, &even, &reference).unwrap(), r[10], r[11], &what);
    }
}

#[test]
#[ignore = "needs ../shared"]
fn relative_table() {
    let rows = rows("relative.csv");
    assert_eq!(rows.len(), 30);
    for r in rows {
        let reference = LatLon { lat: r[0], lon: r[1] };
        let c = coord(r[4] != 0.0, r[2], r[3]);
        assert_eq!(r[6], 0.0);
        let got = cpr::local(&c, r[5] != 0.0, &reference).unwrap();
        assert_close(got, r[7], r[8], &format!("ref {},{} {:?}", r[0], r[1], c));
    }
}

/// NL transition latitudes from the DO-260B / ICAO NL lookup table (published constants).
#[test]
fn nl_transition_latitudes() {
    let table: [(f64, u32); 9] = [
        (10.470_471_30, 59),
        (14.828_174_37, 58),
        (18.186_263_57, 57),
        (21.029_394_93, 56),
        (23.545_044_87, 55),
        (25.829_247_07, 54),
        (84.891_661_91, 5),
        (85.755_416_21, 4),
        (86.535_369_98, 3),
    ];
    for (lat, below) in table {
        for sign in [1.0, -1.0] {
            assert_eq!(cpr::nl(sign * (lat - 1e-6)), below, "just below {lat}");
            assert_eq!(cpr::nl(sign * (lat + 1e-6)), below - 1, "just above {lat}");
        }
    }
    assert_eq!(cpr::nl(87.0 + 1e-6), 1);
}

/// Seeded random raw values and references: every decode returns Ok or a typed error, never
/// panics, and every Ok result is a valid coordinate.
#[test]
fn random_inputs_never_panic() {
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut ok = 0;
    for _ in 0..100_000 {
        let a = CprCoordinate { odd: next() & 1 == 1, lat_cpr: (next() % 140_000) as u32, lon_cpr: (next() % 140_000) as u32 };
        let b = CprCoordinate { odd: next() & 1 == 1, lat_cpr: (next() % 140_000) as u32, lon_cpr: (next() % 140_000) as u32 };
        let r = LatLon { lat: (next() % 200_000) as f64 / 1000.0 - 100.0, lon: (next() % 400_000) as f64 / 1000.0 - 200.0 };
        let results = [cpr::global_airborne(&a, &b), cpr::global_surface(&a, &b, &r), cpr::local(&a, false, &r), cpr::local(&a, true, &r)];
        for p in results.into_iter().flatten() {
            ok += 1;
            assert!((-90.0..=90.0).contains(&p.lat) && (-180.0..180.0).contains(&p.lon), "{p:?}");
        }
    }
    assert!(ok > 10_000, "too few successful decodes: {ok}");
}
