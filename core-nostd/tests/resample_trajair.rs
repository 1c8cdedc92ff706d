//! 1 Hz resampling, filters and ring buffers: unit behaviour, a pandas golden file, and the
//! inverse frame + resampler reproducing real 7days1 scenes.
use trajair_core::frame::{LatLon, RunwayFrame, RunwayPoint, KM_PER_FT};
use trajair_core::resample::{
    AgentHistories, Discard, FilterConfig, GapFill, Resampler, Sample, TrackPoint,
};
use trajair_core::scene::parse_row;

fn frame() -> RunwayFrame {
    RunwayFrame::kbtp()
}

/// A sample at runway (x, y) km, altitude ft.
fn at(address: u32, time_s: f64, x: f64, y: f64, alt_ft: f64) -> Sample {
    Sample { address, time_s, position: frame().to_lat_lon(x, y).unwrap(), altitude_ft: alt_ft, airborne: true }
}

fn run<const N: usize>(r: &mut Resampler<N>, samples: &[Sample]) -> Vec<TrackPoint> {
    let mut out = Vec::new();
    for s in samples {
        let _ = r.push(s, |p| out.push(p));
    }
    r.flush(|p| out.push(p));
    out
}

fn default_resampler() -> Resampler<8> {
    Resampler::new(frame(), FilterConfig::default(), GapFill::default())
}

#[test]
fn samples_in_one_second_are_averaged() {
    let mut r = default_resampler();
    let out = run(&mut r, &[at(1, 10.2, 1.0, 0.5, 1000.0), at(1, 10.7, 1.2, 0.7, 1100.0), at(1, 11.0, 1.4, 0.9, 1200.0)]);
    assert_eq!(out.len(), 2);
    assert_eq!(out[0].second, 10);
    assert!((out[0].point.x_km - 1.1).abs() < 1e-9 && (out[0].point.y_km - 0.6).abs() < 1e-9);
    assert!((out[0].point.z_km - 1050.0 * KM_PER_FT).abs() < 1e-12);
    assert!(!out[0].interpolated);
    assert_eq!(out[1].second, 11);
}

#[test]
fn a_second_is_final_only_when_the_clock_passes_it() {
    let mut r = default_resampler();
    let mut out = Vec::new();
    r.push(&at(1, 10.2, 1.0, 0.5, 1000.0), |p| out.push(p)).unwrap();
    r.advance(10.9, |p| out.push(p));
    assert!(out.is_empty());
    r.advance(11.0, |p| out.push(p));
    assert_eq!(out.len(), 1);
    // A sample for the closed second is now out of order.
    assert_eq!(r.push(&at(1, 10.8, 1.0, 0.6, 1000.0), |p| out.push(p)), Err(Discard::OutOfOrder));
    assert_eq!(r.stats().out_of_order, 1);
}

#[test]
fn gaps_are_filled_on_the_line_pandas_style() {
    let mut r = default_resampler();
    let out = run(&mut r, &[at(7, 0.0, 0.0, 0.0, 1000.0), at(7, 5.5, 1.0, 2.0, 1500.0)]);
    let seconds: Vec<i64> = out.iter().map(|p| p.second).collect();
    assert_eq!(seconds, vec![0, 1, 2, 3, 4, 5]);
    for p in &out[1..5] {
        let f = p.second as f64 / 5.0;
        assert!(p.interpolated);
        assert!((p.point.x_km - f).abs() < 1e-9 && (p.point.y_km - 2.0 * f).abs() < 1e-9);
        assert!((p.point.z_km - (1000.0 + 500.0 * f) * KM_PER_FT).abs() < 1e-9);
    }
    assert_eq!(r.stats().interpolated_points, 4);
}

#[test]
fn long_gaps_pandas_fills_the_first_sixty_strict_fills_none() {
    let samples = [at(7, 0.0, 0.0, 0.0, 1000.0), at(7, 101.0, 1.01, 0.0, 1000.0)];
    let out = run(&mut default_resampler(), &samples);
    assert_eq!(out.len(), 2 + 60);
    assert_eq!(out.iter().filter(|p| p.interpolated).map(|p| p.second).max(), Some(60));
    let p60 = out.iter().find(|p| p.second == 60).unwrap();
    assert!((p60.point.x_km - 0.60).abs() < 1e-9, "on the line between the two ends");

    let mut strict: Resampler<8> = Resampler::new(frame(), FilterConfig::default(), GapFill::WholeGapsOnly(60));
    assert_eq!(run(&mut strict, &samples).len(), 2);
    // Exactly 60 empty seconds: filled by both.
    let sixty = [at(7, 0.0, 0.0, 0.0, 1000.0), at(7, 61.0, 0.61, 0.0, 1000.0)];
    let mut strict: Resampler<8> = Resampler::new(frame(), FilterConfig::default(), GapFill::WholeGapsOnly(60));
    assert_eq!(run(&mut strict, &sixty).len(), 62);
    assert_eq!(run(&mut default_resampler(), &sixty).len(), 62);
}

#[test]
fn filters_count_every_discard() {
    let mut r = default_resampler();
    let mut sink = |_p: TrackPoint| {};
    let mut ground = at(1, 0.0, 1.0, 0.0, 1000.0);
    ground.airborne = false;
    assert_eq!(r.push(&ground, &mut sink), Err(Discard::OnGround));
    assert_eq!(r.push(&at(1, 0.0, 1.0, 0.0, 6000.0), &mut sink), Err(Discard::TooHigh));
    assert_eq!(r.push(&at(1, 0.0, 1.0, 0.0, 5999.9), &mut sink), Ok(()), "int(5999.9) < 6000");
    assert_eq!(r.push(&at(1, 0.5, 1.0, 0.0, 5999.9), &mut sink), Err(Discard::Repeated));
    let receiver = (0.86733104, 0.10677373);
    assert_eq!(r.push(&at(2, 1.0, receiver.0 + 5.001, receiver.1, 1000.0), &mut sink), Err(Discard::TooFar));
    assert_eq!(r.push(&at(2, 1.0, receiver.0 + 4.999, receiver.1, 1000.0), &mut sink), Ok(()));
    let mut bad = at(3, 1.0, 1.0, 0.0, 1000.0);
    bad.position = LatLon::new(f64::NAN, 0.0);
    assert_eq!(r.push(&bad, &mut sink), Err(Discard::InvalidSample));
    bad = at(3, f64::INFINITY, 1.0, 0.0, 1000.0);
    assert_eq!(r.push(&bad, &mut sink), Err(Discard::InvalidSample));
    let s = r.stats();
    assert_eq!((s.on_ground, s.too_high, s.repeated, s.too_far, s.invalid, s.accepted), (1, 1, 1, 1, 2, 2));

    let mut loose: Resampler<8> = Resampler::new(
        frame(),
        FilterConfig { max_altitude_ft: 20_000, max_range_km: 10.0, require_airborne: false, drop_repeated_positions: false },
        GapFill::default(),
    );
    assert_eq!(loose.push(&ground, &mut sink), Ok(()));
    assert_eq!(loose.push(&at(1, 0.5, 1.0, 0.0, 6000.0), &mut sink), Ok(()));
}

#[test]
fn a_full_table_evicts_only_long_quiet_aircraft() {
    let mut r: Resampler<2> = Resampler::new(frame(), FilterConfig::default(), GapFill::default());
    let mut out = Vec::new();
    r.push(&at(1, 0.0, 1.0, 0.0, 1000.0), |p| out.push(p)).unwrap();
    r.push(&at(2, 0.0, 1.1, 0.0, 1000.0), |p| out.push(p)).unwrap();
    assert_eq!(r.push(&at(3, 30.0, 1.2, 0.0, 1000.0), |p| out.push(p)), Err(Discard::TableFull));
    assert_eq!(r.push(&at(3, 62.0, 1.2, 0.0, 1000.0), |p| out.push(p)), Ok(()));
    assert_eq!(r.stats().evicted_tracks, 1);
    assert_eq!(out.len(), 1, "the evicted track's open second was emitted");
}

#[test]
fn ring_buffers_give_complete_contiguous_windows() {
    let mut h: AgentHistories<2, 11> = AgentHistories::new();
    let p = |address: u32, second: i64| TrackPoint {
        address,
        second,
        point: RunwayPoint { x_km: second as f64, y_km: 0.0, z_km: 0.3 },
        interpolated: false,
    };
    for s in 0..10 {
        assert!(h.push(&p(1, s)));
    }
    assert!(h.window(1, 9).is_none(), "only 10 s");
    assert!(h.push(&p(1, 10)));
    let w = h.window(1, 10).unwrap();
    assert_eq!(w[0].x_km, 0.0);
    assert_eq!(w[10].x_km, 10.0);
    assert!(!h.push(&p(1, 10)), "not after the newest");
    assert!(h.push(&p(1, 12)));
    assert!(h.window(1, 12).is_none(), "second 11 is missing");
    for s in 0..11 {
        h.push(&p(2, 100 + s));
    }
    let mut out = heapless::Vec::new();
    h.complete_windows(110, &mut out);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].0, 2);
    // A third aircraft replaces the least recently heard one (aircraft 1).
    assert!(h.push(&p(3, 200)));
    assert!(h.window(1, 12).is_none());
    assert!(h.push(&p(2, 111)));
    assert!(h.window(2, 111).is_some());
}

const PANDAS_GOLDEN: &str = include_str!("../../tests/fixtures/pandas_resample_golden.csv");

/// tests/fixtures/pandas_resample.py runs TrajAir's own pandas calls
/// (`groupby('ID').resample('S').mean()`, `interpolate(limit=60)`, `dropna`) on seeded random
/// samples; the resampler must give the same rows.
#[test]
fn matches_pandas_on_the_golden_file() {
    let mut lines = PANDAS_GOLDEN.lines();
    let mut samples = Vec::new();
    let mut expected = Vec::new();
    assert_eq!(lines.next(), Some("kind,id,t,x,y,z"));
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let (id, t, x, y, z): (u32, f64, f64, f64, f64) =
            (f[1].parse().unwrap(), f[2].parse().unwrap(), f[3].parse().unwrap(), f[4].parse().unwrap(), f[5].parse().unwrap());
        match f[0] {
            "in" => samples.push((id, t, x, y, z)),
            "out" => expected.push((id, t as i64, x, y, z)),
            k => panic!("{k}"),
        }
    }
    assert!(samples.len() > 100 && expected.len() > samples.len() / 2);
    let mut r: Resampler<16> = Resampler::new(
        frame(),
        FilterConfig { max_altitude_ft: 100_000, max_range_km: 100.0, require_airborne: true, drop_repeated_positions: false },
        GapFill::PandasLimit(60),
    );
    let input: Vec<Sample> = samples.iter().map(|&(id, t, x, y, z)| at(id, t, x, y, z / KM_PER_FT)).collect();
    let mut got = run(&mut r, &input);
    got.sort_by_key(|p| (p.address, p.second));
    expected.sort_by_key(|e| (e.0, e.1));
    assert_eq!(got.len(), expected.len());
    for (g, e) in got.iter().zip(&expected) {
        assert_eq!((g.address, g.second), (e.0, e.1));
        // x/y went through lat/lon and back: sub-millimetre.
        assert!((g.point.x_km - e.2).abs() < 1e-6 && (g.point.y_km - e.3).abs() < 1e-6, "{g:?} vs {e:?}");
        assert!((g.point.z_km - e.4).abs() < 1e-9, "{g:?} vs {e:?}");
    }
}

/// Inverse frame + resampler on real scenes: feeding each row back as a lat/lon sample
/// inside its second returns every row (x, y to 1 mm, z exact); extra rows only fill gaps.
#[test]
#[ignore = "needs ../shared"]
fn reproduces_every_row_of_7days1_test_scenes() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/trajair/7days1/test");
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut rows_checked = 0;
    for path in files.iter().take(25) {
        let text = std::fs::read_to_string(path).unwrap();
        let rows: Vec<_> = text.lines().map(|l| parse_row(l).unwrap()).collect();
        let mut r: Resampler<32> = Resampler::new(
            frame(),
            FilterConfig { max_range_km: 5.01, drop_repeated_positions: false, ..FilterConfig::default() },
            GapFill::default(),
        );
        let mut samples: Vec<Sample> = rows
            .iter()
            .map(|row| at(row.id, row.frame as f64 + 0.25, row.x_km, row.y_km, row.z_km / KM_PER_FT))
            .collect();
        samples.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        let out = run(&mut r, &samples);
        for row in &rows {
            let p = out
                .iter()
                .find(|p| p.address == row.id && p.second == row.frame)
                .unwrap_or_else(|| panic!("{path:?}: row {row:?} missing"));
            assert!(!p.interpolated);
            assert!((p.point.x_km - row.x_km).abs() < 1e-6 && (p.point.y_km - row.y_km).abs() < 1e-6);
            assert!((p.point.z_km - row.z_km).abs() < 1e-9);
            rows_checked += 1;
        }
        assert_eq!(out.iter().filter(|p| !p.interpolated).count(), rows.len(), "{path:?}");
    }
    assert!(rows_checked > 5000, "{rows_checked}");
}
