//! Aircraft table rules: pairing windows, local decoding against the aircraft and the
//! receiver, the speed/distance plausibility check (no teleporting), track reset, eviction,
//! and direct (UAT / GDL 90) positions. Positions are CPR-encoded with `cpr::encode`. The
//! readsb check's own rules, one test each, are in `tracks_readsb.rs`.
use trajair_core::cpr::{self, CprCoordinate, LatLon};
use trajair_core::tracks::{AircraftTable, FixSource, Observation, Plausibility, ReadsbCheck, TrackerConfig, NM_M};

const ADDR: u32 = 0x4840d6;

fn airborne(lat: f64, lon: f64, odd: bool) -> Observation {
    let cpr = cpr::encode(&LatLon { lat, lon }, odd, false).unwrap();
    Observation::AirbornePosition { cpr, alt_baro_ft: Some(3000), alt_geom_ft: None }
}

fn surface(lat: f64, lon: f64, odd: bool) -> Observation {
    let cpr = cpr::encode(&LatLon { lat, lon }, odd, true).unwrap();
    Observation::SurfacePosition { cpr, gs_kt: Some(10.0), track_deg: Some(90.0) }
}

fn direct(lat: f64, lon: f64) -> Observation {
    Observation::Position { lat, lon, alt_baro_ft: Some(2000), alt_geom_ft: None, on_ground: false, gs_kt: Some(120.0), track_deg: Some(0.0) }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn global_pair_within_window_then_local_against_aircraft() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig::default());
    assert_eq!(t.update(ADDR, 0.0, &airborne(40.0, -80.0, false)), None, "one frame, no reference");
    assert_eq!(t.stats().unresolved, 1);
    let fix = t.update(ADDR, 1.0, &airborne(40.001, -80.0, true)).expect("pair resolves");
    assert_eq!(fix.source, FixSource::GlobalCpr);
    assert!(close(fix.lat, 40.001, 1e-4) && close(fix.lon, -80.0, 1e-4), "{fix:?}");
    assert_eq!(fix.alt_baro_ft, Some(3000));
    assert_eq!(fix.time_s, 1.0);
    // 30 s later only one even frame: decoded locally against the aircraft's last position.
    let fix = t.update(ADDR, 31.0, &airborne(40.02, -80.0, false)).expect("local decode");
    assert_eq!(fix.source, FixSource::LocalAircraft);
    assert!(close(fix.lat, 40.02, 1e-4), "{fix:?}");
}

#[test]
fn pair_older_than_window_is_not_combined() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig::default());
    t.update(ADDR, 0.0, &airborne(40.0, -80.0, false));
    assert_eq!(t.update(ADDR, 10.5, &airborne(40.0, -80.0, true)), None);
    // Exactly at the edge (10 s) it pairs.
    let fix = t.update(ADDR, 20.5, &airborne(40.0, -80.0, false)).expect("10 s pair");
    assert_eq!(fix.source, FixSource::GlobalCpr);
}

#[test]
fn receiver_relative_single_frame_and_range_limit() {
    let receiver = LatLon { lat: 59.7, lon: 32.5 };
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig { receiver: Some(receiver), ..TrackerConfig::default() });
    let fix = t.update(ADDR, 0.0, &airborne(59.9, 31.0, false)).expect("receiver-relative");
    assert_eq!(fix.source, FixSource::LocalReceiver);
    assert!(close(fix.lat, 59.9, 1e-4) && close(fix.lon, 31.0, 1e-4), "{fix:?}");

    // Receiver range 100 NM: an aircraft 150 NM away is not decoded receiver-relative.
    let mut t: AircraftTable<16> =
        AircraftTable::new(TrackerConfig { receiver: Some(receiver), receiver_range_m: 100.0 * NM_M, ..TrackerConfig::default() });
    assert_eq!(t.update(ADDR, 0.0, &airborne(59.7 + 2.5, 32.5, false)), None);
    assert_eq!(t.stats().out_of_range, 1);
    // Receiver range beyond a whole zone (400 NM): receiver-relative decoding is off.
    let mut t: AircraftTable<16> =
        AircraftTable::new(TrackerConfig { receiver: Some(receiver), receiver_range_m: 400.0 * NM_M, ..TrackerConfig::default() });
    assert_eq!(t.update(ADDR, 0.0, &airborne(59.8, 32.5, false)), None);
    assert_eq!(t.stats().unresolved, 1);
}

/// Both plausibility rules. A CRC-valid frame with a corrupted latitude field (bits
/// flipped) one second into a track: its pair has an impossible latitude (a CPR error);
/// dump1090-fa then decodes it locally against the track, ~2 degrees away, and rejects it as
/// implausible; readsb stops at the pair (its latitude
/// is impossible: bad data) and discards the frame. Either way the track stays put and the
/// next good frames continue it.
#[test]
fn one_corrupt_frame_cannot_teleport_a_track() {
    for rule in [Plausibility::Dump1090Fa, Plausibility::Readsb(ReadsbCheck::default())] {
        let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig { plausibility: rule, ..TrackerConfig::default() });
        t.update(ADDR, 0.0, &airborne(40.0, -80.0, false));
        t.update(ADDR, 0.5, &airborne(40.0, -80.0, true)).expect("established");
        let good = cpr::encode(&LatLon { lat: 40.0, lon: -80.0 }, false, false).unwrap();
        let corrupt = Observation::AirbornePosition {
            cpr: CprCoordinate { lat_cpr: good.lat_cpr ^ 0x8000, ..good },
            alt_baro_ft: Some(3000),
            alt_geom_ft: None,
        };
        assert_eq!(t.update(ADDR, 1.5, &corrupt), None);
        let s = *t.stats();
        match rule {
            Plausibility::Dump1090Fa => assert_eq!((s.implausible, s.cpr_errors), (1, 1), "{rule:?}"),
            Plausibility::Readsb(_) => assert_eq!((s.implausible, s.cpr_errors), (0, 1), "{rule:?}"),
        }
        let a = t.get(ADDR).unwrap();
        let (p, _) = a.position.unwrap();
        assert!(close(p.lat, 40.0, 1e-3), "{rule:?}: track moved to {p:?}");
        // dump1090-fa keeps the corrupt frame in the even slot, so the next (good) odd frame
        // pairs with it; whatever is accepted must be the true place.
        if let Some(fix) = t.update(ADDR, 2.0, &airborne(40.0, -80.0, true)) {
            assert!(close(fix.lat, 40.0, 1e-3) && close(fix.lon, -80.0, 1e-3), "{rule:?}: {fix:?}");
        }
        // Good frames keep the track going.
        let fix = t.update(ADDR, 2.5, &airborne(40.0005, -80.0, false)).expect("good frame accepted");
        assert!(close(fix.lat, 40.0005, 1e-4), "{rule:?}: {fix:?}");
        assert_eq!(t.stats().track_resets, 0, "{rule:?}");
    }
}

/// dump1090-fa's rule: two consistent global pairs that disagree with the stored position
/// mean the stored one was bad; the second restarts the track.
#[test]
fn two_consistent_global_pairs_restart_a_wrong_track() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig { plausibility: Plausibility::Dump1090Fa, ..TrackerConfig::default() });
    // A track established at a wrong place (e.g. a bad first fix)...
    t.update(ADDR, 0.0, &airborne(41.0, -80.0, false));
    t.update(ADDR, 0.5, &airborne(41.0, -80.0, true)).unwrap();
    // ...then real pairs keep arriving 1 degree south.
    assert_eq!(t.update(ADDR, 1.0, &airborne(40.0, -80.0, false)), None, "first disagreeing pair rejected");
    let fix = t.update(ADDR, 1.5, &airborne(40.0, -80.0, true)).expect("second disagreeing pair restarts");
    assert!(close(fix.lat, 40.0, 1e-4), "{fix:?}");
    assert_eq!(t.stats().track_resets, 1);
}

#[test]
fn speed_allowance_grows_with_elapsed_time() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig::default());
    t.update(ADDR, 0.0, &Observation::Velocity { gs_kt: Some(150.0), track_deg: Some(0.0), baro_rate_fpm: None, geom_rate_fpm: None });
    t.update(ADDR, 0.0, &airborne(40.0, -80.0, false));
    t.update(ADDR, 0.5, &airborne(40.0, -80.0, true)).unwrap();
    // 150 kt * 4/3 = 200 kt = 103 m/s. In 60 s: 0.5 km + 61 s * 103 m/s = 6.8 km allowed.
    // 5 km north (0.045 deg) after 60 s is fine.
    assert!(t.update(ADDR, 60.5, &airborne(40.045, -80.0, false)).is_some());
    // 20 km further after 1 s is not.
    assert_eq!(t.update(ADDR, 61.5, &airborne(40.225, -80.0, true)), None);
}

#[test]
fn surface_pair_uses_reference_quadrant() {
    // Receiver at 52 N 4.7 E: a surface pair decodes in the right quadrant (not 90 deg off).
    let receiver = LatLon { lat: 52.3, lon: 4.7 };
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig { receiver: Some(receiver), ..TrackerConfig::default() });
    assert_eq!(t.update(ADDR, 0.0, &surface(52.3206, 4.7347, false)), None, "receiver range > surface zone: no single-frame decode");
    let fix = t.update(ADDR, 20.0, &surface(52.3206, 4.7347, true)).expect("surface pair within 25 s");
    assert_eq!(fix.source, FixSource::GlobalCpr);
    assert!(fix.on_ground);
    assert!(close(fix.lat, 52.3206, 1e-4) && close(fix.lon, 4.7347, 1e-4), "{fix:?}");
    // Slow surface movement (10 kt): a 40 s old partner still pairs (50 s window).
    let fix = t.update(ADDR, 60.0, &surface(52.3207, 4.7347, false)).expect("slow surface pair");
    assert_eq!(fix.source, FixSource::GlobalCpr);
}

#[test]
fn surface_pair_without_any_reference_is_unresolved() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig::default());
    t.update(ADDR, 0.0, &surface(52.3206, 4.7347, false));
    assert_eq!(t.update(ADDR, 1.0, &surface(52.3206, 4.7347, true)), None);
    assert_eq!(t.stats().fixes_global, 0);
}

#[test]
fn direct_positions_and_identity() {
    let mut t: AircraftTable<16> = AircraftTable::new(TrackerConfig::default());
    let uat = 0xa042ff;
    t.update(uat, 0.0, &Observation::Identification { callsign: *b"N116FE  ", category: Some(4) });
    let fix = t.update(uat, 1.0, &direct(28.0774, -81.5924)).expect("direct fix");
    assert_eq!(fix.source, FixSource::Direct);
    assert_eq!(fix.alt_baro_ft, Some(2000));
    // A 100 km jump in 1 s is rejected once...
    assert_eq!(t.update(uat, 2.0, &direct(29.0, -81.5924)), None);
    assert_eq!(t.stats().implausible, 1);
    // ...and a plausible one continues the track.
    assert!(t.update(uat, 3.0, &direct(28.078, -81.5924)).is_some());
    let a = t.get(uat).unwrap();
    assert_eq!(a.callsign, Some(*b"N116FE  "));
    assert_eq!(a.category, Some(4));
    assert_eq!(a.fixes, 2);
    // Bad coordinates are counted, not stored.
    assert_eq!(t.update(uat, 4.0, &direct(f64::NAN, 0.0)), None);
    assert_eq!(t.update(uat, 4.0, &direct(95.0, 0.0)), None);
    assert_eq!(t.get(uat).unwrap().fixes, 2);
}

#[test]
fn silent_aircraft_are_evicted_and_full_table_makes_room() {
    let mut t: AircraftTable<4> = AircraftTable::new(TrackerConfig::default());
    for i in 0..4u32 {
        t.update(i, i as f64, &Observation::Seen);
    }
    assert_eq!(t.len(), 4);
    // Full: a fifth address evicts the longest-silent (address 0).
    t.update(100, 5.0, &Observation::Seen);
    assert_eq!(t.len(), 4);
    assert!(t.get(0).is_none() && t.get(100).is_some());
    assert_eq!(t.stats().evicted_full, 1);
    // 300 s timeout: at t = 302.5 addresses 1 and 2 (last seen 1 s, 2 s) are gone, 3 stays.
    assert_eq!(t.evict_silent(302.5), 2);
    assert!(t.get(1).is_none() && t.get(2).is_none() && t.get(3).is_some());
    assert_eq!(t.stats().evicted_silent, 2);
    assert_eq!(t.stats().evicted_single_message, 2, "1 and 2 were heard once each");
    // update() sweeps by itself; 3 was heard twice, so it is not a single-message track.
    t.update(3, 250.0, &Observation::Seen);
    t.update(7, 1000.0, &Observation::Seen);
    assert_eq!(t.len(), 1);
    assert_eq!(t.stats().evicted_silent, 4);
    assert_eq!(t.stats().evicted_single_message, 3, "100 once, 3 twice");
}

/// Seeded random observations (random CPR fields, random addresses, times, direct positions)
/// never panic and never produce a fix outside valid coordinates; the table stays bounded.
#[test]
fn random_observations_bounded_and_panic_free() {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let receiver = LatLon { lat: 59.7, lon: 32.5 };
    let mut t: AircraftTable<8> = AircraftTable::new(TrackerConfig { receiver: Some(receiver), ..TrackerConfig::default() });
    let mut fixes = 0;
    let mut time = 0.0;
    for _ in 0..100_000 {
        time += (next() % 1000) as f64 / 1000.0;
        let addr = (next() % 12) as u32;
        let cpr = CprCoordinate { odd: next() & 1 == 1, lat_cpr: (next() % 131_072) as u32, lon_cpr: (next() % 131_072) as u32 };
        let obs = match next() % 4 {
            0 => Observation::AirbornePosition { cpr, alt_baro_ft: Some(1000), alt_geom_ft: None },
            1 => Observation::SurfacePosition { cpr, gs_kt: None, track_deg: None },
            2 => direct(59.0 + (next() % 2000) as f64 / 1000.0, 31.5 + (next() % 2000) as f64 / 1000.0),
            _ => Observation::Velocity { gs_kt: Some((next() % 600) as f32), track_deg: None, baro_rate_fpm: None, geom_rate_fpm: None },
        };
        if let Some(f) = t.update(addr, time, &obs) {
            fixes += 1;
            assert!((-90.0..=90.0).contains(&f.lat) && (-180.0..=180.0).contains(&f.lon));
            assert!(cpr::distance_m(&LatLon { lat: f.lat, lon: f.lon }, &receiver) <= 180.0 * NM_M + 1.0);
        }
        assert!(t.len() <= 8);
    }
    assert!(fixes > 100, "{fixes}");
}
