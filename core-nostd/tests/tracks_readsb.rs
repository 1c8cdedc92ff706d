//! readsb's position plausibility check (the tracker's default, `Plausibility::Readsb`), one
//! synthetic case per rule, with the numbers worked out from readsb 0c87e593 `track.c`
//! `speed_check`: allowed distance = 30 m - 1 m (10 m - 1 m surface) + (elapsed + 0.2 s) x
//! speed, speed x 1.3 without the track component, the track component once the track is
//! reliable, speed aging, guesses, duplicates, reliability and its reset, the discard cache,
//! and the unreliability counters. Most cases use direct positions (no CPR quantisation); the
//! ones about CPR frames use `cpr::encode`. The ulss7 capture case is in the daemon's
//! `decode_ulss7` test.
use trajair_core::cpr::{self, LatLon};
use trajair_core::tracks::{AircraftTable, FixSource, Observation, Plausibility, TrackerConfig};

const ADDR: u32 = 0x4caaae;
/// Where the ulss7 aircraft 4caaae flew (St Petersburg region).
const START: (f64, f64) = (60.0934, 33.0018);
const KT: f64 = 1852.0 / 3600.0;

/// `p` moved `dist_m` along `bearing_deg` (a flat-earth step, exact enough over a few km).
fn step(p: (f64, f64), bearing_deg: f64, dist_m: f64) -> (f64, f64) {
    let m_per_deg = cpr::EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
    let (s, c) = bearing_deg.to_radians().sin_cos();
    (p.0 + dist_m * c / m_per_deg, p.1 + dist_m * s / (m_per_deg * p.0.to_radians().cos()))
}

fn ll(p: (f64, f64)) -> LatLon {
    LatLon { lat: p.0, lon: p.1 }
}

fn direct(p: (f64, f64), gs_kt: Option<f32>, track_deg: Option<f32>) -> Observation {
    Observation::Position { lat: p.0, lon: p.1, alt_baro_ft: Some(7000), alt_geom_ft: None, on_ground: false, gs_kt, track_deg }
}

fn airborne(p: (f64, f64), odd: bool, alt: i32) -> Observation {
    let cpr = cpr::encode(&ll(p), odd, false).unwrap();
    Observation::AirbornePosition { cpr, alt_baro_ft: Some(alt), alt_geom_ft: None }
}

fn velocity(gs: f32, track: Option<f32>) -> Observation {
    Observation::Velocity { gs_kt: Some(gs), track_deg: track, baro_rate_fpm: None, geom_rate_fpm: None }
}

fn table() -> AircraftTable<8> {
    AircraftTable::new(TrackerConfig::default())
}

/// Two direct fixes 0.5 s apart flying `track` at `gs`: reliability (2, 2), which is readsb's
/// threshold without a receiver position, so the track component is on from the next fix.
fn reliable_track(t: &mut AircraftTable<8>, gs: f32, track: f32) -> (f64, f64) {
    let p0 = START;
    let p1 = step(p0, f64::from(track), f64::from(gs) * KT * 0.5);
    assert!(t.update(ADDR, 0.0, &direct(p0, Some(gs), Some(track))).is_some());
    assert!(t.update(ADDR, 0.5, &direct(p1, Some(gs), Some(track))).is_some());
    assert_eq!(t.get(ADDR).unwrap().reliability, (2.0, 2.0));
    p1
}

/// The ulss7 case: 4caaae flies 265 degrees at 310 kt and a fix lands 85 m *behind* the last
/// one 0.5 s later. With the track component the speed becomes 311.5 - 311.5 x 180/90 ~ 0,
/// so only the 29 m static allowance is left: rejected. (dump1090-fa's check, the tracker's
/// old rule, allows 0.5 km + 1.5 s x 413 kt and accepted it.) The same distance ahead passes.
#[test]
fn a_fix_behind_a_reliable_track_is_rejected() {
    let mut t = table();
    let p1 = reliable_track(&mut t, 310.0, 265.0);
    let behind = step(p1, 85.0, 85.0);
    assert_eq!(t.update(ADDR, 1.0, &direct(behind, Some(310.0), Some(265.0))), None);
    assert_eq!(t.stats().implausible, 1);
    let (p, pt) = t.get(ADDR).unwrap().position.unwrap();
    assert_eq!((p.lat, p.lon, pt), (p1.0, p1.1, 0.5), "the track stays where it was");
    // 85 m ahead is fine, and so is the next fix in line.
    let mut t2 = table();
    let q1 = reliable_track(&mut t2, 310.0, 265.0);
    assert!(t2.update(ADDR, 1.0, &direct(step(q1, 265.0, 85.0), Some(310.0), Some(265.0))).is_some());
    let fix = t.update(ADDR, 1.5, &direct(step(p1, 265.0, 160.0), Some(310.0), Some(265.0))).expect("in line");
    assert_eq!(fix.source, FixSource::Direct);
    // The old rule takes the fix behind.
    let mut old: AircraftTable<8> = AircraftTable::new(TrackerConfig { plausibility: Plausibility::Dump1090Fa, ..TrackerConfig::default() });
    let r1 = step(START, 265.0, 80.0);
    old.update(ADDR, 0.0, &direct(START, Some(310.0), Some(265.0)));
    old.update(ADDR, 0.5, &direct(r1, Some(310.0), Some(265.0)));
    assert!(old.update(ADDR, 1.0, &direct(step(r1, 85.0, 85.0), Some(310.0), Some(265.0))).is_some());
}

/// The track counts only once both reliability counters reach `json_reliable`: 2 without a
/// receiver position, 1 with one. After a single fix (reliability 1) the same fix behind is
/// accepted without a receiver (x 1.3: 29 m + 0.7 s x 405 kt = 175 m) and rejected with one.
#[test]
fn the_track_is_used_once_the_track_is_reliable() {
    let behind = step(START, 85.0, 85.0);
    let mut t = table();
    t.update(ADDR, 0.0, &direct(START, Some(310.0), Some(265.0)));
    assert_eq!(t.get(ADDR).unwrap().reliability, (1.0, 1.0));
    assert!(t.update(ADDR, 0.5, &direct(behind, Some(310.0), Some(265.0))).is_some());

    let receiver = LatLon { lat: 59.7, lon: 32.5 };
    let mut t: AircraftTable<8> = AircraftTable::new(TrackerConfig { receiver: Some(receiver), ..TrackerConfig::default() });
    t.update(ADDR, 0.0, &direct(START, Some(310.0), Some(265.0)));
    assert_eq!(t.update(ADDR, 0.5, &direct(behind, Some(310.0), Some(265.0))), None);
}

/// Along the track the speed doubles and 2 km are added (angle < 10 degrees): from 0.5 s
/// after the last fix at 310 kt, 29 + 2000 + 0.7 s x 605.7 kt = 2247 m. 30 degrees off the
/// track: 311.5 x (1 + 60/90) = 519 kt, 216 m.
#[test]
fn ahead_of_the_track_the_allowance_grows() {
    let cases = [(270.0, 2200.0, true), (270.0, 2300.0, false), (300.0, 205.0, true), (300.0, 230.0, false)];
    for (bearing, dist, ok) in cases {
        let mut t = table();
        let p1 = reliable_track(&mut t, 310.0, 270.0);
        let got = t.update(ADDR, 1.0, &direct(step(p1, bearing, dist), Some(310.0), Some(270.0)));
        assert_eq!(got.is_some(), ok, "{dist} m at {bearing} deg");
    }
}

/// A track older than 5 s is not used: the fix behind passes on speed alone.
#[test]
fn a_stale_track_is_not_used() {
    let mut t = table();
    t.update(ADDR, -6.0, &velocity(310.0, Some(265.0)));
    let p0 = START;
    let p1 = step(p0, 265.0, 80.0);
    t.update(ADDR, 0.0, &direct(p0, None, None));
    t.update(ADDR, 0.5, &direct(p1, None, None));
    assert!(t.update(ADDR, 1.0, &direct(step(p1, 85.0, 85.0), None, None)).is_some());
}

/// The speed ages: 3 kt per second since the speed was reported and per second since the
/// last fix, and it is the larger of the speed now and at the last fix. Speed 300 kt at
/// t = 0, fix at 0, 100 kt reported at 9 s, fix at 10 s: max(100, 300) + 3 + 30 = 333 kt,
/// x 1.3 (no track): 29 m + 10.2 s x 433 kt = 2301 m.
#[test]
fn the_speed_ages_and_keeps_the_larger() {
    for (dist, ok) in [(2250.0, true), (2350.0, false)] {
        let mut t = table();
        t.update(ADDR, 0.0, &velocity(300.0, None));
        t.update(ADDR, 0.0, &direct(START, None, None));
        t.update(ADDR, 9.0, &velocity(100.0, None));
        assert_eq!(t.update(ADDR, 10.0, &direct(step(START, 0.0, dist), None, None)).is_some(), ok, "{dist} m");
    }
}

/// Without a ground speed: true airspeed x 4/3 (or indicated x 2), else 900 kt airborne and
/// 120 kt on the surface, then x 1.3. One second after the fix: 900 kt -> 29 + 1.2 s x
/// 1170 kt = 751 m; TAS 300 kt -> 400 kt -> 350 m; IAS 200 kt -> the same 350 m; surface
/// 120 kt -> 9 + 1.2 s x 156 kt = 105 m.
#[test]
fn unknown_speeds_are_guessed() {
    let airspeed = |tas: Option<f32>, ias: Option<f32>| Observation::Airspeed { tas_kt: tas, ias_kt: ias, baro_rate_fpm: None, geom_rate_fpm: None };
    let surface = |p: (f64, f64)| Observation::Position { lat: p.0, lon: p.1, alt_baro_ft: None, alt_geom_ft: None, on_ground: true, gs_kt: None, track_deg: None };
    type Case = (Option<Observation>, bool, f64, bool);
    let cases: [Case; 8] = [
        (None, false, 740.0, true),
        (None, false, 765.0, false),
        (Some(airspeed(Some(300.0), None)), false, 340.0, true),
        (Some(airspeed(Some(300.0), None)), false, 362.0, false),
        (Some(airspeed(None, Some(200.0))), false, 340.0, true),
        (Some(airspeed(None, Some(200.0))), false, 362.0, false),
        (None, true, 100.0, true),
        (None, true, 110.0, false),
    ];
    for (speed, on_ground, dist, ok) in cases {
        let mut t = table();
        if let Some(s) = speed {
            t.update(ADDR, 0.0, &s);
        }
        let at = |p| if on_ground { surface(p) } else { direct(p, None, None) };
        t.update(ADDR, 0.0, &at(START));
        assert_eq!(t.update(ADDR, 1.0, &at(step(START, 0.0, dist))).is_some(), ok, "{dist} m, ground {on_ground}, {speed:?}");
    }
}

/// A position equal to the last fix, or to the one before, within 2 s is a duplicate: it is
/// reported (as readsb's outputs report it) with what else its message says (here a new
/// altitude), but the track does not move or age.
#[test]
fn duplicates_are_reported_and_do_not_move_the_track() {
    let mut t = table();
    let p1 = step(START, 0.0, 100.0);
    t.update(ADDR, 0.0, &direct(START, Some(300.0), None));
    t.update(ADDR, 1.0, &direct(p1, Some(300.0), None));
    let climbed = Observation::Position { lat: p1.0, lon: p1.1, alt_baro_ft: Some(7100), alt_geom_ft: None, on_ground: false, gs_kt: Some(300.0), track_deg: None };
    let fix = t.update(ADDR, 1.5, &climbed).expect("duplicate reported");
    assert_eq!((fix.lat, fix.lon, fix.time_s, fix.alt_baro_ft), (p1.0, p1.1, 1.5, Some(7100)));
    assert!(t.update(ADDR, 1.9, &direct(START, Some(300.0), None)).is_some(), "the fix before, 1.9 s after it");
    assert_eq!(t.stats().duplicates, 2);
    let a = t.get(ADDR).unwrap();
    assert_eq!((a.fixes, a.position.unwrap().1, a.reliability), (2, 1.0, (2.0, 2.0)));
    // 2.5 s after the last fix it is a position again.
    assert!(t.update(ADDR, 3.5, &direct(p1, Some(300.0), None)).is_some());
    assert_eq!(t.stats().duplicates, 2);
    assert_eq!(t.get(ADDR).unwrap().position.unwrap().1, 3.5);
}

/// Every failing position takes 0.26 from both counters; from the ceiling (4, reached after
/// four fixes) the 16th failure drops them below 0.1 and restarts the track. The next
/// position is then accepted whatever it is (override, counted).
#[test]
fn reliability_runs_out_after_sixteen_failures() {
    let mut t = table();
    let mut p = START;
    for k in 0..5 {
        p = step(p, 0.0, 50.0);
        t.update(ADDR, f64::from(k), &direct(p, Some(200.0), None));
    }
    assert_eq!(t.get(ADDR).unwrap().reliability, (4.0, 4.0), "ceiling 4");
    let far = step(START, 90.0, 50_000.0);
    for k in 0..16 {
        assert_eq!(t.update(ADDR, 5.0 + f64::from(k), &direct(step(far, 0.0, 100.0 * f64::from(k)), Some(200.0), None)), None);
        let r = t.get(ADDR).unwrap().reliability;
        if k < 15 {
            assert!(r.0 >= 0.1 && (r.0 - (4.0 - 0.26 * (k as f32 + 1.0))).abs() < 1e-4, "failure {k}: {r:?}");
        }
    }
    let s = *t.stats();
    assert_eq!((s.implausible, s.track_resets, s.overridden), (16, 1, 0));
    assert_eq!(t.get(ADDR).unwrap().reliability, (0.0, 0.0));
    let fix = t.update(ADDR, 21.5, &direct(step(far, 180.0, 5_000.0), Some(200.0), None)).expect("override");
    assert!(cpr::distance_m(&ll((fix.lat, fix.lon)), &ll(p)) > 40_000.0);
    assert_eq!(t.stats().overridden, 1);
    assert_eq!(t.get(ADDR).unwrap().reliability, (1.0, 1.0));
}

/// CPR frames on a westbound track at 300 kt (0.5 s apart, even and odd alternating, with a
/// velocity message before each); returns the time and position of the last one.
fn cpr_track(t: &mut AircraftTable<8>, frames: usize) -> (f64, (f64, f64)) {
    let mut p = START;
    let mut time = 0.0;
    for k in 0..frames {
        time = 0.5 * k as f64;
        t.update(ADDR, time, &velocity(300.0, Some(270.0)));
        t.update(ADDR, time, &airborne(p, k % 2 == 1, 7000));
        p = step(p, 270.0, 300.0 * KT * 0.5);
    }
    (time, step(p, 90.0, 300.0 * KT * 0.5))
}

/// A rejected CPR frame is discarded with its message: its altitude is not taken and it never
/// pairs with a later frame. The same frame failing again within 4 s of its charged failure,
/// or any failure within 0.3 s of a charged one, costs no reliability (readsb's discard
/// cache); the ulss7 capture, which
/// holds every frame twice, has 8 such second copies.
#[test]
fn a_discarded_frame_is_forgotten_and_not_charged_twice() {
    let mut t = table();
    let (t_last, p_last) = cpr_track(&mut t, 6);
    let a = *t.get(ADDR).unwrap();
    assert!(a.reliability.0 >= 2.0 && a.reliability.1 >= 2.0, "{:?}", a.reliability);
    // An even frame 200 m behind the last fix (frames 0..5 ended with an odd one).
    let bad = airborne(step(p_last, 90.0, 200.0), false, 9000);
    assert_eq!(t.update(ADDR, t_last + 0.5, &bad), None);
    let b = *t.get(ADDR).unwrap();
    assert_eq!(b.alt_baro_ft, Some(7000), "the rejected message's altitude is not kept");
    assert!((a.reliability.0 - b.reliability.0 - 0.26).abs() < 1e-6 && (a.reliability.1 - b.reliability.1 - 0.26).abs() < 1e-6);
    assert_eq!(t.update(ADDR, t_last + 0.7, &airborne(step(p_last, 90.0, 300.0), false, 9000)), None, "another one 0.2 s later");
    assert_eq!(t.update(ADDR, t_last + 1.0, &bad), None, "the same frame again");
    assert_eq!(t.get(ADDR).unwrap().reliability, b.reliability, "neither costs reliability");
    assert_eq!(t.stats().implausible, 3);
    // The next good odd frame pairs with the last good even frame, not with the bad one.
    let next = step(p_last, 270.0, 300.0 * KT * 1.5);
    t.update(ADDR, t_last + 1.5, &velocity(300.0, Some(270.0)));
    let fix = t.update(ADDR, t_last + 1.5, &airborne(next, true, 7000)).expect("good frame");
    assert_eq!(fix.source, FixSource::GlobalCpr);
    assert!(cpr::distance_m(&ll((fix.lat, fix.lon)), &ll(next)) < 10.0, "{fix:?}");
}

/// A reliable track at 200 kt heading 270, then `n` fixes 0.5 s apart, each `dist` m along
/// `bearing` from the last (all accepted); returns the table, the last fix and its time.
fn stepped(bearing: f64, dist: f64, n: u32) -> (AircraftTable<8>, (f64, f64), f64) {
    let mut t = table();
    let mut p = reliable_track(&mut t, 200.0, 270.0);
    let mut time = 0.5;
    for k in 0..n {
        p = step(p, bearing, dist);
        time += 0.5;
        assert!(t.update(ADDR, time, &direct(p, Some(200.0), Some(270.0))).is_some(), "step {k} of {dist} m at {bearing}");
    }
    (t, p, time)
}

/// Positions that move faster than the reported speed (here 140 m per 0.5 s at 200 kt, 20
/// degrees off the track: inside the allowance of 158 m but beyond 29 m + 0.9 s x 201.5 kt
/// = 122 m) raise the speed-unreliable counter; above 8 the speed is guessed (900 kt), and a
/// 400 m jump 45 degrees off the track that 201.5 kt would refuse (138 m) passes.
#[test]
fn too_fast_positions_make_the_speed_unreliable() {
    for (bearing, dist, counter, ok) in [(290.0, 140.0, 9, true), (270.0, 51.0, 0, false)] {
        let (mut t, p, time) = stepped(bearing, dist, 9);
        assert_eq!(t.get(ADDR).unwrap().speed_unreliable, counter);
        let jump = t.update(ADDR, time + 0.5, &direct(step(p, 315.0, 400.0), Some(200.0), Some(270.0)));
        assert_eq!(jump.is_some(), ok, "after steps of {dist} m");
    }
}

/// Positions more than 70 degrees off the reported track raise the track-unreliable counter
/// (here sideways, 51 m per 0.5 s at 200 kt: no bonus, 101 m allowed); from 8 the track is
/// ignored, and the fix 85 m behind that a trusted track refuses passes on speed alone.
#[test]
fn sideways_positions_make_the_track_unreliable() {
    for (bearing, counter, ok) in [(0.0, 8, true), (270.0, 0, false)] {
        let (mut t, p, time) = stepped(bearing, 51.0, 8);
        assert_eq!(t.get(ADDR).unwrap().track_unreliable, counter);
        let behind = t.update(ADDR, time + 0.5, &direct(step(p, 90.0, 85.0), Some(200.0), Some(270.0)));
        assert_eq!(behind.is_some(), ok, "after steps at {bearing}");
    }
}

/// A global decode beyond the receiver range is bad data for readsb: discarded and charged
/// like a failed check (the dump1090-fa rule only drops it).
#[test]
fn a_global_decode_out_of_range_costs_reliability() {
    let receiver = LatLon { lat: START.0, lon: START.1 - 3.3 };
    let config = TrackerConfig { receiver: Some(receiver), receiver_range_m: 100.0 * 1852.0, ..TrackerConfig::default() };
    let mut t: AircraftTable<8> = AircraftTable::new(config);
    let (t_last, p_last) = cpr_track(&mut t, 6);
    let before = t.get(ADDR).unwrap().reliability;
    assert!(cpr::distance_m(&ll(p_last), &receiver) < 100.0 * 1852.0);
    let beyond = step(p_last, 90.0, 20_000.0);
    assert!(cpr::distance_m(&ll(beyond), &receiver) > 100.0 * 1852.0);
    assert_eq!(t.update(ADDR, t_last + 0.5, &airborne(beyond, false, 7000)), None);
    assert_eq!(t.stats().out_of_range, 1);
    let after = t.get(ADDR).unwrap().reliability;
    assert!((before.0 - after.0 - 0.26).abs() < 1e-6, "{before:?} -> {after:?}");
}
