//! The METAR parser on every line of tests/fixtures/metar_examples.txt (a copy of
//! ../shared/data/metar/examples.txt), edge cases, the runway-frame wind, the wind history,
//! and a bounded seeded mutation fuzz.
use trajair_core::frame::RunwayFrame;
use trajair_core::metar::{
    parse, wind_runway_frame, IssueKind, ObservationTime, ReportType, SpeedUnit, Wind,
    WindHistory, WindObservation,
};

const EXAMPLES: &str = include_str!("../../tests/fixtures/metar_examples.txt");

fn reported(direction_deg: Option<u16>, speed: u16, gust: Option<u16>, unit: SpeedUnit, var: Option<(u16, u16)>) -> Wind {
    Wind::Reported { direction_deg, speed, gust, unit, variable_from_to: var }
}

/// (station, day hour minute, type, auto, cor, nil, $, wind, issues)
type Expected = (&'static str, Option<(u8, u8, u8)>, ReportType, bool, bool, bool, bool, Wind, Vec<IssueKind>);

#[test]
fn every_example_line_parses_to_the_expected_fields() {
    use SpeedUnit::*;
    // (station, day hour minute, type, auto, cor, nil, $, wind, issues)
    let expected: Vec<Expected> = vec![
        ("KBTP", Some((13, 17, 53)), ReportType::Metar, true, false, false, false, reported(Some(260), 12, None, Knots, None), vec![]),
        ("KBTP", Some((13, 17, 53)), ReportType::Metar, true, false, false, false, reported(Some(260), 12, None, Knots, None), vec![]),
        ("KBTP", Some((13, 18, 12)), ReportType::Speci, true, false, false, false, reported(Some(270), 15, Some(24), Knots, None), vec![]),
        ("KBTP", Some((14, 0, 53)), ReportType::Metar, true, false, false, false, Wind::Calm { unit: Knots }, vec![]),
        ("KBTP", Some((14, 1, 53)), ReportType::Metar, true, false, false, false, reported(None, 3, None, Knots, None), vec![]),
        ("KBTP", Some((14, 15, 53)), ReportType::Metar, true, false, false, false, reported(Some(240), 9, None, Knots, Some((210, 280))), vec![]),
        ("KBTP", Some((14, 16, 53)), ReportType::Metar, true, false, false, true, Wind::Missing { unit: Knots }, vec![]),
        ("KBTP", Some((14, 17, 53)), ReportType::Metar, false, true, false, false, reported(Some(230), 11, Some(18), Knots, None), vec![]),
        ("KPIT", Some((9, 19, 55)), ReportType::Metar, false, true, false, false, reported(Some(220), 15, Some(25), Knots, None), vec![]),
        ("KAGC", Some((15, 0, 53)), ReportType::Metar, false, false, false, false, reported(Some(310), 6, None, Knots, None), vec![]),
        ("EGLL", Some((15, 12, 50)), ReportType::Metar, false, false, false, false, reported(Some(240), 12, None, MetresPerSecond, None), vec![]),
        ("UUEE", Some((15, 13, 0)), ReportType::Metar, false, false, false, false, reported(Some(330), 4, None, MetresPerSecond, Some((300, 360))), vec![]),
        ("KBTP", Some((15, 18, 53)), ReportType::Metar, true, false, false, false, reported(Some(281), 5, Some(120), Knots, None), vec![]),
        ("KBTP", Some((16, 14, 53)), ReportType::Metar, true, false, false, false, reported(Some(90), 4, None, Knots, None), vec![]),
        ("KBTP", Some((16, 15, 53)), ReportType::Metar, false, false, true, false, Wind::NotReported, vec![]),
    ];
    let lines: Vec<&str> = EXAMPLES.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), expected.len(), "one expectation per example line");
    for (line, (station, time, rt, auto, cor, nil, dollar, wind, issues)) in lines.iter().zip(expected) {
        let r = parse(line.as_bytes());
        assert_eq!(r.station_str(), station, "{line}");
        assert_eq!(r.time, time.map(|(day, hour, minute)| ObservationTime { day, hour, minute }), "{line}");
        assert_eq!(r.report_type, rt, "{line}");
        assert_eq!((r.auto, r.correction, r.nil, r.maintenance), (auto, cor, nil, dollar), "{line}");
        assert_eq!(r.wind, wind, "{line}");
        let kinds: Vec<IssueKind> = r.issues.iter().map(|i| i.kind).collect();
        assert_eq!(kinds, issues, "{line}");
    }
}

#[test]
fn unreadable_groups_are_reported_with_their_offset() {
    let r = parse(b"KBTP 991753Z AUTO 26012KT 10SM");
    assert_eq!(r.issues[0].kind, IssueKind::BadTime);
    assert_eq!(r.issues[0].at, 5);
    assert_eq!(r.wind, Wind::Reported { direction_deg: Some(260), speed: 12, gust: None, unit: SpeedUnit::Knots, variable_from_to: None });

    let r = parse(b"KBTP 131753Z 90010KT 10SM");
    assert_eq!(r.issues.iter().map(|i| (i.kind, i.at)).collect::<Vec<_>>(), vec![(IssueKind::BadWind, 13)]);
    assert_eq!(r.wind, Wind::NotReported);

    let r = parse(b"KBTP 131753Z 10SM CLR");
    assert_eq!(r.issues[0].kind, IssueKind::MissingWind);
    let r = parse(b"KBTP 26012KT");
    assert_eq!(r.issues[0].kind, IssueKind::MissingTime);
    assert!(matches!(r.wind, Wind::Reported { speed: 12, .. }));
    let r = parse(b"   ");
    assert_eq!(r.issues[0].kind, IssueKind::Empty);
    let r = parse(b"kbtp 131753Z 26012KT");
    assert_eq!(r.issues[0].kind, IssueKind::BadStation);
    let r = parse(b"KBTP 131753Z 24009KT 210V380");
    assert_eq!(r.issues[0].kind, IssueKind::BadVariableSector);
    let r = parse("KBTP 131753Z \u{e9}\u{e9} 26012KT".as_bytes());
    assert_eq!(r.issues[0].kind, IssueKind::NotAscii);
    assert!(matches!(r.wind, Wind::Reported { speed: 12, .. }));
}

#[test]
fn wind_group_variants() {
    use SpeedUnit::*;
    let w = |s: &str| parse(format!("KBTP 131753Z {s} 10SM").as_bytes()).wind;
    assert_eq!(w("VRB00KT"), Wind::Calm { unit: Knots });
    assert_eq!(w("///00KT"), Wind::Calm { unit: Knots });
    assert_eq!(w("000//KT"), Wind::Missing { unit: Knots });
    assert_eq!(w("VRB03G40KT"), reported(None, 3, Some(40), Knots, None));
    assert_eq!(w("090110G150KT"), reported(Some(90), 110, Some(150), Knots, None));
    assert_eq!(w("09010G//KT"), reported(Some(90), 10, None, Knots, None));
    assert_eq!(w("09010KMH"), reported(Some(90), 10, None, KilometresPerHour, None));
    assert_eq!(w("26012KT="), reported(Some(260), 12, None, Knots, None));
    for bad in ["9010KT", "00///KTX", "VAR10KT", "OOOOOKT", "09010GKT", "0901234KT", "KT"] {
        let r = parse(format!("KBTP 131753Z {bad} 10SM").as_bytes());
        assert!(r.wind == Wind::NotReported, "{bad}: {:?}", r.wind);
        assert!(!r.issues.is_empty(), "{bad}");
    }
}

#[test]
fn runway_frame_wind_follows_trajair() {
    let psi = RunwayFrame::kbtp().x_bearing_deg();
    // trajairnet.md 2.4 check values.
    let (x, y) = wind_runway_frame(psi, 10.0, psi);
    assert!((x + 10.0).abs() < 1e-12 && y.abs() < 1e-12);
    let (x, y) = wind_runway_frame(0.0, 10.0, psi);
    assert!((x + 3.106).abs() < 1e-3 && (y + 9.505).abs() < 1e-3, "{x} {y}");
    // Knots use TrajAir's 0.51444 factor.
    let r = parse(b"KBTP 131753Z 26012KT");
    let (d, v) = r.trajair_wind_input().unwrap();
    assert_eq!((d, v), (260.0, 12.0 * 0.51444));
    assert_eq!(parse(b"KBTP 131753Z VRB03KT").trajair_wind_input(), None);
    assert_eq!(parse(b"KBTP 131753Z /////KT").trajair_wind_input(), None);
    assert_eq!(parse(b"KBTP 131753Z 00000KT").trajair_wind_input(), Some((0.0, 0.0)));
    assert_eq!(parse(b"EGLL 151250Z 24012MPS").trajair_wind_input(), Some((240.0, 12.0)));
}

#[test]
fn wind_history_takes_the_nearest_report_and_reuses_the_previous_wind() {
    let psi = 71.906;
    let mut h: WindHistory<3> = WindHistory::new();
    assert_eq!(h.wind_at(100.0), (0.0, 0.0));
    let a = WindObservation::from_report(0.0, &parse(b"KBTP 131753Z 26012KT"), psi);
    let vrb = WindObservation::from_report(3600.0, &parse(b"KBTP 131853Z VRB03KT"), psi);
    let c = WindObservation::from_report(7200.0, &parse(b"KBTP 131953Z 00000KT"), psi);
    h.push(c);
    h.push(a); // out of order: kept sorted
    h.push(vrb);
    assert_eq!(h.len(), 3);
    assert_eq!(h.nearest(1700.0).unwrap().time_s, 0.0);
    assert_eq!(h.nearest(1800.0).unwrap().time_s, 0.0, "ties go to the earlier report");
    let wa = h.wind_at(1000.0);
    assert_eq!(Some(wa), a.wind);
    assert_eq!(h.wind_at(3600.0), wa, "variable wind reuses the previous one");
    assert_eq!(h.wind_at(7000.0), (0.0, 0.0), "calm is zero");
    let d = WindObservation::from_report(10800.0, &parse(b"KBTP 132053Z 18005KT"), psi);
    h.push(d);
    assert_eq!(h.len(), 3);
    assert_eq!(h.nearest(0.0).unwrap().time_s, 3600.0, "oldest evicted");
}

#[test]
fn observation_time_resolves_against_the_receive_time() {
    // 2020-09-13 18:00:00 UTC = 1600020000
    let reference = 1_600_020_000;
    let t = ObservationTime { day: 13, hour: 17, minute: 53 }.resolve_unix(reference).unwrap();
    assert_eq!(t, reference - 7 * 60);
    // Day 31 seen on 1 October: September has no 31st and 31 October is in the future.
    let oct1 = 1_601_510_400; // 2020-10-01 00:00 UTC
    assert_eq!(ObservationTime { day: 31, hour: 23, minute: 0 }.resolve_unix(oct1), None);
    // Day 1 seen late on 30 September belongs to (early) October, within a day.
    let t = ObservationTime { day: 1, hour: 0, minute: 5 }.resolve_unix(oct1 - 600).unwrap();
    assert_eq!(t, oct1 + 300);
    let t = ObservationTime { day: 30, hour: 23, minute: 55 }.resolve_unix(oct1).unwrap();
    assert_eq!(t, oct1 - 300);
}

#[path = "common/rng.rs"]
mod rng;
use rng::Rng;

#[test]
fn fuzz_mutated_reports_never_panic() {
    let seeds: Vec<&[u8]> = EXAMPLES.lines().filter(|l| !l.starts_with('#')).map(str::as_bytes).collect();
    let alphabet = b"0123456789/VRBGKTMPSZ$= NILCORAUTOSPECI\t\xff";
    let mut rng = Rng::new(0x5EED_0005);
    let mut with_wind = 0usize;
    for _ in 0..100_000 {
        let mut buf: Vec<u8> = seeds[rng.below(seeds.len())].to_vec();
        for _ in 0..1 + rng.below(6) {
            let pos = if buf.is_empty() { 0 } else { rng.below(buf.len() + 1) };
            match rng.below(4) {
                0 if pos < buf.len() => buf[pos] = alphabet[rng.below(alphabet.len())],
                1 => buf.insert(pos.min(buf.len()), alphabet[rng.below(alphabet.len())]),
                2 if pos < buf.len() => {
                    buf.remove(pos);
                }
                _ => {
                    let n = rng.below(buf.len() + 1);
                    buf.truncate(n);
                }
            }
        }
        let r = parse(&buf);
        for issue in &r.issues {
            assert!(issue.at <= buf.len());
        }
        if let Wind::Reported { direction_deg, speed, gust, .. } = r.wind {
            assert!(direction_deg.unwrap_or(0) <= 360 && speed <= 999 && gust.unwrap_or(0) <= 999);
            with_wind += 1;
        }
        if let Some((d, v)) = r.trajair_wind_input() {
            assert!(d.is_finite() && v.is_finite());
        }
    }
    assert!(with_wind > 10_000, "the mutations keep many reports readable: {with_wind}");
}
