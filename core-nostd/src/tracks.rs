//! Fixed-capacity aircraft table: per-address state, CPR pairing, plausibility, eviction.
//!
//! Messages from any decoder (Mode S / ES through [`Observation`]s built by the daemon or
//! [`crate::modes`] adapters, UAT state vectors and GDL 90 traffic reports with their direct
//! latitude/longitude) are fed with their receive time; the table resolves positions and
//! emits a timestamped [`Fix`] for every accepted one. The rules follow dump1090-fa's
//! `track.c` (documented, not copied):
//!
//! * **Pair windows**: an even/odd airborne pair is combined globally when the two frames are
//!   at most [`TrackerConfig::airborne_pair_window_s`] (10 s, as dump1090-fa and pyModeS)
//!   apart; surface pairs within 25 s, or 50 s when the last ground speed was <= 25 kt.
//!   Surface global decoding needs a reference: the aircraft's last position, else the receiver.
//! * **Local decoding**: when no pair is usable, a frame is decoded against the aircraft's
//!   own last position if that is younger than [`TrackerConfig::aircraft_relative_max_age_s`]
//!   (10 min, as readsb), else against the receiver position if one is configured. A
//!   receiver-relative result is kept only within the unambiguous range: the receiver range
//!   `R` if `R` <= half a zone (180 NM airborne, 45 NM surface), `zone - R` if `R` < a zone,
//!   never otherwise (readsb/dump1090-fa's rule).
//! * **Plausibility** (dump1090-fa `speed_check`): a new position must lie within
//!   `base + (elapsed + 1 s) * speed` of the last accepted one, with `base` 0.5 km airborne /
//!   0.1 km surface and `speed` = 4/3 of the last ground speed (600 kt airborne / 100 kt
//!   surface if unknown), at least 200 kt airborne and clamped to 20..150 kt on the surface.
//!   A failing position is discarded and counted, so one corrupt frame cannot move a track.
//!   Two consecutive failing *global* decodes (each self-consistent across two frames) mean
//!   the stored position was the bad one: the second is accepted and the track restarts.
//!   Positions beyond [`TrackerConfig::receiver_range_m`] of a known receiver are discarded.
//! * **Eviction**: an aircraft silent for [`TrackerConfig::eviction_timeout_s`] (300 s, as
//!   dump1090-fa and readsb) is removed; when the table is full, the longest-silent aircraft
//!   makes room for a new address. Both are counted in [`TrackStats`].
use crate::cpr::{self, CprCoordinate, LatLon};
use crate::modes::es::{AltitudeSource, Me};
use crate::modes::{AddressSource, Body, Message};
use crate::{gdl90, uat};
use heapless::Vec;
use heapless::index_map::{Entry, FnvIndexMap};

/// Set on addresses that are not 24-bit ICAO addresses (TIS-B track files, anonymous UAT,
/// GDL 90 non-ICAO), as readsb's `MODES_NON_ICAO_ADDRESS` does, so they never collide.
pub const NON_ICAO_FLAG: u32 = 1 << 24;

/// 1 nautical mile in metres.
pub const NM_M: f64 = 1852.0;
const KT_TO_MPS: f64 = NM_M / 3600.0;

/// Tunable rules (see the module documentation for where each default comes from).
#[derive(Clone, Copy, Debug)]
pub struct TrackerConfig {
    /// Receiver position, for receiver-relative decoding and range checks.
    pub receiver: Option<LatLon>,
    /// Maximum reception range in metres (default 180 NM, the largest range at which
    /// receiver-relative airborne decoding is still unambiguous everywhere).
    pub receiver_range_m: f64,
    pub airborne_pair_window_s: f64,
    pub surface_pair_window_s: f64,
    /// Surface pair window when the aircraft is slow (<= 25 kt).
    pub surface_slow_pair_window_s: f64,
    pub aircraft_relative_max_age_s: f64,
    pub eviction_timeout_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            receiver: None,
            receiver_range_m: 180.0 * NM_M,
            airborne_pair_window_s: 10.0,
            surface_pair_window_s: 25.0,
            surface_slow_pair_window_s: 50.0,
            aircraft_relative_max_age_s: 600.0,
            eviction_timeout_s: crate::protocol::AIRCRAFT_GONE_AFTER_S,
        }
    }
}

/// One piece of information about an aircraft, as decoded from a message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Observation {
    /// ES airborne position (TC 9-18 barometric, 20-22 GNSS altitude).
    AirbornePosition { cpr: CprCoordinate, alt_baro_ft: Option<i32>, alt_geom_ft: Option<i32> },
    /// ES surface position, with its movement and ground track when valid.
    SurfacePosition { cpr: CprCoordinate, gs_kt: Option<f32>, track_deg: Option<f32> },
    /// A position that needs no CPR (UAT state vector, GDL 90 traffic/ownship report).
    Position {
        lat: f64,
        lon: f64,
        alt_baro_ft: Option<i32>,
        alt_geom_ft: Option<i32>,
        on_ground: bool,
        gs_kt: Option<f32>,
        track_deg: Option<f32>,
    },
    /// Airborne velocity (ES TC 19, UAT, GDL 90).
    Velocity { gs_kt: Option<f32>, track_deg: Option<f32>, baro_rate_fpm: Option<i32>, geom_rate_fpm: Option<i32> },
    /// Identification: callsign (space padded ASCII) and emitter category.
    Identification { callsign: [u8; 8], category: Option<u8> },
    /// Barometric altitude from a surveillance reply (DF0/4/16/20) or ES.
    AltitudeBaro { alt_ft: i32 },
    /// Mode A identity code from DF5/21 or ES aircraft status, one octal digit per nibble as
    /// [`crate::modes::Squawk`] (so `{:04x}` prints "7700").
    Squawk { squawk: u16 },
    /// Any other message: counts as activity (keeps the aircraft alive) only.
    Seen,
}

/// How a fix's position was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixSource {
    /// Global CPR from an even/odd pair.
    GlobalCpr,
    /// Local CPR against the aircraft's own last position.
    LocalAircraft,
    /// Local CPR against the receiver position.
    LocalReceiver,
    /// The message carried latitude/longitude directly (UAT, GDL 90).
    Direct,
}

/// A timestamped accepted position, the tracker's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fix {
    pub address: u32,
    /// Receive time of the message that produced the fix (seconds, caller's clock).
    pub time_s: f64,
    pub lat: f64,
    pub lon: f64,
    pub alt_baro_ft: Option<i32>,
    pub alt_geom_ft: Option<i32>,
    pub on_ground: bool,
    pub gs_kt: Option<f32>,
    pub track_deg: Option<f32>,
    pub source: FixSource,
}

/// What the table knows about one aircraft.
#[derive(Clone, Copy, Debug)]
pub struct Aircraft {
    pub address: u32,
    pub first_seen_s: f64,
    pub last_seen_s: f64,
    pub messages: u32,
    pub callsign: Option<[u8; 8]>,
    pub category: Option<u8>,
    pub squawk: Option<u16>,
    pub alt_baro_ft: Option<i32>,
    pub alt_geom_ft: Option<i32>,
    pub gs_kt: Option<f32>,
    pub track_deg: Option<f32>,
    pub baro_rate_fpm: Option<i32>,
    pub geom_rate_fpm: Option<i32>,
    pub on_ground: bool,
    /// Last accepted position and its time.
    pub position: Option<(LatLon, f64)>,
    /// Number of accepted positions.
    pub fixes: u32,
    even: Option<CprSlot>,
    odd: Option<CprSlot>,
    consecutive_global_rejects: u8,
}

#[derive(Clone, Copy, Debug)]
struct CprSlot {
    cpr: CprCoordinate,
    surface: bool,
    time_s: f64,
}

impl Aircraft {
    fn new(address: u32, time_s: f64) -> Self {
        Self {
            address,
            first_seen_s: time_s,
            last_seen_s: time_s,
            messages: 0,
            callsign: None,
            category: None,
            squawk: None,
            alt_baro_ft: None,
            alt_geom_ft: None,
            gs_kt: None,
            track_deg: None,
            baro_rate_fpm: None,
            geom_rate_fpm: None,
            on_ground: false,
            position: None,
            fixes: 0,
            even: None,
            odd: None,
            consecutive_global_rejects: 0,
        }
    }
}

/// Counters; every message and every discarded position lands in one of them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TrackStats {
    pub messages: u64,
    pub fixes_global: u64,
    pub fixes_local_aircraft: u64,
    pub fixes_local_receiver: u64,
    pub fixes_direct: u64,
    /// CPR decodes that failed arithmetically (zone mismatch, bad latitude, ...).
    pub cpr_errors: u64,
    /// Positions discarded by the speed/distance check.
    pub implausible: u64,
    /// Positions beyond the receiver range (or beyond the unambiguous receiver-relative range).
    pub out_of_range: u64,
    /// CPR frames that could not be resolved yet (no pair, no usable reference).
    pub unresolved: u64,
    /// Address/parity replies (DF0/4/5/16/20/21) for an address not yet heard in a
    /// DF11/17/18: probably a corrupted frame, so not tracked (readsb's rule).
    pub unknown_parity_address: u64,
    /// Tracks restarted after two consecutive implausible global decodes.
    pub track_resets: u64,
    pub evicted_silent: u64,
    /// Of those, aircraft heard in one message only (readsb's `tracks.single_message`:
    /// mostly corrupted addresses that passed the CRC).
    pub evicted_single_message: u64,
    pub evicted_full: u64,
}

/// The aircraft table. `N` (a power of two, checked at compile time by `heapless`) is the
/// maximum number of aircraft tracked at once.
pub struct AircraftTable<const N: usize> {
    config: TrackerConfig,
    aircraft: FnvIndexMap<u32, Aircraft, N>,
    stats: TrackStats,
    last_sweep_s: f64,
}

/// Outcome of position resolution, before the speed check.
enum Candidate {
    Position(LatLon, FixSource),
    None,
}

impl<const N: usize> AircraftTable<N> {
    pub fn new(config: TrackerConfig) -> Self {
        Self { config, aircraft: FnvIndexMap::new(), stats: TrackStats::default(), last_sweep_s: f64::NEG_INFINITY }
    }

    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    pub fn stats(&self) -> &TrackStats {
        &self.stats
    }

    pub fn len(&self) -> usize {
        self.aircraft.len()
    }

    pub fn is_empty(&self) -> bool {
        self.aircraft.is_empty()
    }

    pub fn get(&self, address: u32) -> Option<&Aircraft> {
        self.aircraft.get(&address)
    }

    pub fn iter(&self) -> impl Iterator<Item = &Aircraft> {
        self.aircraft.values()
    }

    /// Feeds one decoded Mode S message (see [`observation_from_modes`]). Replies whose
    /// address comes from the parity overlay are taken only for an address already in the
    /// table; DF18 non-ICAO addresses get [`NON_ICAO_FLAG`].
    pub fn update_modes(&mut self, msg: &Message, time_s: f64) -> Option<Fix> {
        let address = modes_address(msg);
        if msg.address_source == AddressSource::Parity && !self.aircraft.contains_key(&address) {
            self.stats.unknown_parity_address += 1;
            return None;
        }
        let observation = observation_from_modes(msg);
        self.update(address, time_s, &observation)
    }

    /// Removes aircraft silent for longer than the eviction timeout; returns how many.
    pub fn evict_silent(&mut self, now_s: f64) -> usize {
        let (evicted, single) = evict(&mut self.aircraft, self.config.eviction_timeout_s, now_s);
        self.stats.evicted_silent += evicted as u64;
        self.stats.evicted_single_message += single as u64;
        self.last_sweep_s = now_s;
        evicted
    }

    /// Feeds one observation about `address` received at `time_s`; returns the fix if it
    /// produced an accepted position.
    pub fn update(&mut self, address: u32, time_s: f64, observation: &Observation) -> Option<Fix> {
        self.update_many(address, time_s, core::slice::from_ref(observation))
    }

    /// Feeds several observations from one message (e.g. a UAT downlink with identity,
    /// velocity and position): counted as one message, applied in order; returns the last fix.
    pub fn update_many(&mut self, address: u32, time_s: f64, observations: &[Observation]) -> Option<Fix> {
        self.stats.messages += 1;
        if time_s - self.last_sweep_s >= 10.0 {
            self.evict_silent(time_s);
        }
        let config = self.config;
        let Self { aircraft: map, stats, .. } = self;
        let Some(aircraft) = slot(map, stats, config.eviction_timeout_s, address, time_s) else {
            // Unreachable in practice (a full table always frees a slot first); counted anyway.
            stats.unresolved += 1;
            return None;
        };
        aircraft.messages = aircraft.messages.saturating_add(1);
        if time_s > aircraft.last_seen_s {
            aircraft.last_seen_s = time_s;
        }
        let mut fix = None;
        for observation in observations {
            if let Some(f) = apply(&config, stats, aircraft, time_s, observation) {
                fix = Some(f);
            }
        }
        fix
    }

    /// Feeds one decoded UAT ADS-B downlink (see [`observations_from_uat`]).
    pub fn update_uat(&mut self, downlink: &uat::Downlink, time_s: f64) -> Option<Fix> {
        let (address, observations) = observations_from_uat(downlink);
        self.update_many(address, time_s, &observations)
    }

    /// Feeds one GDL 90 traffic or ownship report (see [`observations_from_gdl90`]).
    pub fn update_gdl90(&mut self, report: &gdl90::TrafficReport, time_s: f64) -> Option<Fix> {
        let (address, observations) = observations_from_gdl90(report);
        self.update_many(address, time_s, &observations)
    }
}

fn slot<'m, const N: usize>(
    map: &'m mut FnvIndexMap<u32, Aircraft, N>,
    stats: &mut TrackStats,
    timeout_s: f64,
    address: u32,
    time_s: f64,
) -> Option<&'m mut Aircraft> {
    if !map.contains_key(&address) && map.len() == N {
        let (evicted, single) = evict(map, timeout_s, time_s);
        stats.evicted_silent += evicted as u64;
        stats.evicted_single_message += single as u64;
        if map.len() == N {
            let oldest = map.values().min_by(|a, b| a.last_seen_s.total_cmp(&b.last_seen_s)).map(|a| a.address);
            if let Some(oldest) = oldest {
                map.swap_remove(&oldest);
                stats.evicted_full += 1;
            }
        }
    }
    match map.entry(address) {
        Entry::Occupied(o) => Some(o.into_mut()),
        Entry::Vacant(v) => v.insert(Aircraft::new(address, time_s)).ok(),
    }
}

/// Removes the silent aircraft; returns (removed, of which heard only once).
fn evict<const N: usize>(map: &mut FnvIndexMap<u32, Aircraft, N>, timeout_s: f64, now_s: f64) -> (usize, usize) {
    let before = map.len();
    let mut single = 0;
    map.retain(|_, a| {
        let keep = now_s - a.last_seen_s <= timeout_s;
        if !keep && a.messages <= 1 {
            single += 1;
        }
        keep
    });
    (before - map.len(), single)
}

fn apply(config: &TrackerConfig, stats: &mut TrackStats, a: &mut Aircraft, t: f64, obs: &Observation) -> Option<Fix> {
    match *obs {
        Observation::AirbornePosition { cpr, alt_baro_ft, alt_geom_ft } => {
            if alt_baro_ft.is_some() {
                a.alt_baro_ft = alt_baro_ft;
            }
            if alt_geom_ft.is_some() {
                a.alt_geom_ft = alt_geom_ft;
            }
            cpr_position(config, stats, a, t, cpr, false)
        }
        Observation::SurfacePosition { cpr, gs_kt, track_deg } => {
            if gs_kt.is_some() {
                a.gs_kt = gs_kt;
            }
            if track_deg.is_some() {
                a.track_deg = track_deg;
            }
            cpr_position(config, stats, a, t, cpr, true)
        }
        Observation::Position { lat, lon, alt_baro_ft, alt_geom_ft, on_ground, gs_kt, track_deg } => {
            if alt_baro_ft.is_some() {
                a.alt_baro_ft = alt_baro_ft;
            }
            if alt_geom_ft.is_some() {
                a.alt_geom_ft = alt_geom_ft;
            }
            if gs_kt.is_some() {
                a.gs_kt = gs_kt;
            }
            if track_deg.is_some() {
                a.track_deg = track_deg;
            }
            if !(lat.is_finite() && lon.is_finite() && (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                stats.cpr_errors += 1;
                return None;
            }
            a.on_ground = on_ground;
            accept(config, stats, a, t, LatLon { lat, lon }, FixSource::Direct, on_ground)
        }
        Observation::Velocity { gs_kt, track_deg, baro_rate_fpm, geom_rate_fpm } => {
            a.gs_kt = gs_kt.or(a.gs_kt);
            a.track_deg = track_deg.or(a.track_deg);
            a.baro_rate_fpm = baro_rate_fpm.or(a.baro_rate_fpm);
            a.geom_rate_fpm = geom_rate_fpm.or(a.geom_rate_fpm);
            // Airborne velocity is only sent in the air.
            a.on_ground = false;
            None
        }
        Observation::Identification { callsign, category } => {
            a.callsign = Some(callsign);
            a.category = category.or(a.category);
            None
        }
        Observation::AltitudeBaro { alt_ft } => {
            a.alt_baro_ft = Some(alt_ft);
            None
        }
        Observation::Squawk { squawk } => {
            a.squawk = Some(squawk);
            None
        }
        Observation::Seen => None,
    }
}

fn cpr_position(config: &TrackerConfig, stats: &mut TrackStats, a: &mut Aircraft, t: f64, cpr: CprCoordinate, surface: bool) -> Option<Fix> {
    let slot = CprSlot { cpr, surface, time_s: t };
    let other = if cpr.odd { a.even } else { a.odd };
    if cpr.odd {
        a.odd = Some(slot);
    } else {
        a.even = Some(slot);
    }
    a.on_ground = surface;

    let window = if !surface {
        config.airborne_pair_window_s
    } else if a.gs_kt.is_some_and(|gs| gs <= 25.0) {
        config.surface_slow_pair_window_s
    } else {
        config.surface_pair_window_s
    };
    let mut global_rejected = false;
    if let Some(other) = other.filter(|o| o.surface == surface && libm::fabs(t - o.time_s) <= window) {
        let global = if surface {
            a.position.map(|(p, _)| p).or(config.receiver).map(|reference| cpr::global_surface(&cpr, &other.cpr, &reference))
        } else {
            Some(cpr::global_airborne(&cpr, &other.cpr))
        };
        match global {
            Some(Ok(p)) => {
                if !within_receiver_range(config, &p) {
                    stats.out_of_range += 1;
                } else if plausible(a, t, &p, surface) {
                    a.consecutive_global_rejects = 0;
                    return accept(config, stats, a, t, p, FixSource::GlobalCpr, surface);
                } else if a.consecutive_global_rejects >= 1 {
                    // Two pairs in a row disagree with the stored position: that one was bad.
                    stats.track_resets += 1;
                    a.consecutive_global_rejects = 0;
                    a.position = None;
                    return accept(config, stats, a, t, p, FixSource::GlobalCpr, surface);
                } else {
                    a.consecutive_global_rejects += 1;
                    stats.implausible += 1;
                    global_rejected = true;
                }
            }
            Some(Err(_)) => stats.cpr_errors += 1,
            None => {}
        }
    }
    if global_rejected {
        // The frame just failed as part of a pair; a local decode against the same stored
        // position would only hide the disagreement.
        return None;
    }
    match local_candidate(config, stats, a, t, &cpr, surface) {
        Candidate::Position(p, source) => {
            if plausible(a, t, &p, surface) {
                accept(config, stats, a, t, p, source, surface)
            } else {
                stats.implausible += 1;
                None
            }
        }
        Candidate::None => None,
    }
}

fn local_candidate(config: &TrackerConfig, stats: &mut TrackStats, a: &Aircraft, t: f64, cpr: &CprCoordinate, surface: bool) -> Candidate {
    if let Some((last, last_t)) = a.position {
        if t - last_t <= config.aircraft_relative_max_age_s && t >= last_t - 1.0 {
            return match cpr::local(cpr, surface, &last) {
                Ok(p) => Candidate::Position(p, FixSource::LocalAircraft),
                Err(_) => {
                    stats.cpr_errors += 1;
                    Candidate::None
                }
            };
        }
    }
    let Some(receiver) = config.receiver else {
        stats.unresolved += 1;
        return Candidate::None;
    };
    // Half a zone is the unambiguous radius: 180 NM airborne (6-degree latitude zones), 45 NM surface.
    let zone_m = if surface { 90.0 * NM_M } else { 360.0 * NM_M };
    let range = config.receiver_range_m;
    let limit = if range <= zone_m / 2.0 {
        range
    } else if range < zone_m {
        zone_m - range
    } else {
        stats.unresolved += 1;
        return Candidate::None;
    };
    match cpr::local(cpr, surface, &receiver) {
        Ok(p) if cpr::distance_m(&p, &receiver) <= limit => Candidate::Position(p, FixSource::LocalReceiver),
        Ok(_) => {
            stats.out_of_range += 1;
            Candidate::None
        }
        Err(_) => {
            stats.cpr_errors += 1;
            Candidate::None
        }
    }
}

fn within_receiver_range(config: &TrackerConfig, p: &LatLon) -> bool {
    match config.receiver {
        Some(r) => cpr::distance_m(p, &r) <= config.receiver_range_m,
        None => true,
    }
}

/// dump1090-fa's speed check (see the module documentation).
fn plausible(a: &Aircraft, t: f64, p: &LatLon, surface: bool) -> bool {
    let Some((last, last_t)) = a.position else { return true };
    let elapsed = libm::fabs(t - last_t);
    let base_speed_kt = match a.gs_kt {
        Some(gs) if gs.is_finite() => gs as f64,
        _ if surface => 100.0,
        _ => 600.0,
    };
    let mut speed_kt = base_speed_kt * 4.0 / 3.0;
    if surface {
        speed_kt = speed_kt.clamp(20.0, 150.0);
    } else if speed_kt < 200.0 {
        speed_kt = 200.0;
    }
    let base_m = if surface { 100.0 } else { 500.0 };
    let allowance_m = base_m + (elapsed + 1.0) * speed_kt * KT_TO_MPS;
    cpr::distance_m(&last, p) <= allowance_m
}

fn accept(config: &TrackerConfig, stats: &mut TrackStats, a: &mut Aircraft, t: f64, p: LatLon, source: FixSource, on_ground: bool) -> Option<Fix> {
    if source == FixSource::Direct {
        if !within_receiver_range(config, &p) {
            stats.out_of_range += 1;
            return None;
        }
        if !plausible(a, t, &p, on_ground) {
            if a.consecutive_global_rejects >= 1 {
                stats.track_resets += 1;
                a.consecutive_global_rejects = 0;
            } else {
                a.consecutive_global_rejects += 1;
                stats.implausible += 1;
                return None;
            }
        } else {
            a.consecutive_global_rejects = 0;
        }
    }
    match source {
        FixSource::GlobalCpr => stats.fixes_global += 1,
        FixSource::LocalAircraft => stats.fixes_local_aircraft += 1,
        FixSource::LocalReceiver => stats.fixes_local_receiver += 1,
        FixSource::Direct => stats.fixes_direct += 1,
    }
    a.position = Some((p, t));
    a.fixes = a.fixes.saturating_add(1);
    Some(Fix {
        address: a.address,
        time_s: t,
        lat: p.lat,
        lon: p.lon,
        alt_baro_ft: a.alt_baro_ft,
        alt_geom_ft: a.alt_geom_ft,
        on_ground,
        gs_kt: a.gs_kt,
        track_deg: a.track_deg,
        source,
    })
}

/// The table key of a Mode S message: the 24-bit address, flagged when a DF18 says it is not
/// an ICAO address (TIS-B track files, anonymous ADS-B).
pub fn modes_address(msg: &Message) -> u32 {
    match msg.body {
        Body::ExtendedSquitterNonTransponder { cf, me_raw, .. } if !crate::modes::es::address_type(cf, &me_raw).is_icao() => {
            msg.address | NON_ICAO_FLAG
        }
        _ => msg.address,
    }
}

/// Ground speed of an ES surface movement code (DO-260B §2.2.3.2.4.2, Table 2-13: quantised
/// steps from 0.125 kt to 175 kt). `None` for 0 (no information) and 125-127 (reserved).
pub fn surface_movement_kt(movement: u8) -> Option<f32> {
    let m = movement as f32;
    match movement {
        1 => Some(0.0),
        2..=8 => Some(0.125 * (m - 1.0)),
        9..=12 => Some(1.0 + 0.25 * (m - 9.0)),
        13..=38 => Some(2.0 + 0.5 * (m - 13.0)),
        39..=93 => Some(15.0 + (m - 39.0)),
        94..=108 => Some(70.0 + 2.0 * (m - 94.0)),
        109..=123 => Some(100.0 + 5.0 * (m - 109.0)),
        124 => Some(175.0),
        _ => None,
    }
}

/// What a decoded Mode S message tells the tracker.
pub fn observation_from_modes(msg: &Message) -> Observation {
    let me = match msg.body {
        Body::ExtendedSquitter { me, .. } => me,
        Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => me,
        Body::AltitudeReply(s) | Body::CommBAltitude(crate::modes::CommBBody { surveillance: s, .. }) => {
            return match s.altitude_ft {
                Some(alt_ft) => Observation::AltitudeBaro { alt_ft },
                None => Observation::Seen,
            };
        }
        Body::IdentityReply(s) | Body::CommBIdentity(crate::modes::CommBBody { surveillance: s, .. }) => {
            return match s.squawk {
                Some(sq) => Observation::Squawk { squawk: sq.0 },
                None => Observation::Seen,
            };
        }
        Body::ShortAcas(a) | Body::LongAcas { acas: a, .. } => {
            return match a.altitude_ft {
                Some(alt_ft) => Observation::AltitudeBaro { alt_ft },
                None => Observation::Seen,
            };
        }
        _ => return Observation::Seen,
    };
    match me {
        Me::AirbornePosition { altitude_ft, altitude_source, odd, lat_cpr, lon_cpr, .. } => {
            let cpr = CprCoordinate { odd, lat_cpr, lon_cpr };
            let (alt_baro_ft, alt_geom_ft) = match altitude_source {
                AltitudeSource::Baro => (altitude_ft, None),
                AltitudeSource::Gnss => (None, altitude_ft),
            };
            Observation::AirbornePosition { cpr, alt_baro_ft, alt_geom_ft }
        }
        Me::SurfacePosition { movement, track_deg, odd, lat_cpr, lon_cpr, .. } => Observation::SurfacePosition {
            cpr: CprCoordinate { odd, lat_cpr, lon_cpr },
            gs_kt: surface_movement_kt(movement),
            track_deg,
        },
        Me::Velocity { speed, vertical_rate_fpm, vertical_rate_source, .. } => {
            let (baro_rate_fpm, geom_rate_fpm) = match vertical_rate_source {
                AltitudeSource::Baro => (vertical_rate_fpm, None),
                AltitudeSource::Gnss => (None, vertical_rate_fpm),
            };
            Observation::Velocity { gs_kt: speed.ground_speed_kt(), track_deg: speed.track_deg(), baro_rate_fpm, geom_rate_fpm }
        }
        Me::Identification { tc, category, callsign } => Observation::Identification {
            callsign: callsign.0,
            // readsb's category byte: set A-D for TC 4-1 as 0xA0.. 0xD0 plus CA.
            category: match tc {
                1..=4 => Some(((0x0E - tc) << 4) | (category & 7)),
                _ => None,
            },
        },
        Me::AircraftStatus { squawk, .. } => Observation::Squawk { squawk: squawk.0 },
        Me::NoPosition { altitude_ft: Some(alt_ft) } => Observation::AltitudeBaro { alt_ft },
        _ => Observation::Seen,
    }
}

/// Space-padded 8-byte callsign from trimmed text.
fn padded_callsign(text: &str) -> [u8; 8] {
    let mut out = [b' '; 8];
    for (o, b) in out.iter_mut().zip(text.bytes()) {
        *o = b;
    }
    out
}

/// Table key and observations of a UAT downlink: ICAO qualifiers (ADS-B, TIS-B ICAO) keep the
/// plain address, every other qualifier gets [`NON_ICAO_FLAG`]. Emitter categories 0-39 map
/// to readsb-style bytes `0xA0 + set * 0x10 + n` (set = category / 8, n = category % 8).
pub fn observations_from_uat(d: &uat::Downlink) -> (u32, Vec<Observation, 3>) {
    let icao = matches!(d.header.address_qualifier, uat::AddressQualifier::AdsbIcao | uat::AddressQualifier::TisbIcao);
    let address = (d.header.address & 0xff_ffff) | if icao { 0 } else { NON_ICAO_FLAG };
    let mut out: Vec<Observation, 3> = Vec::new();
    if let Some(ms) = &d.mode_status {
        let category = (ms.emitter_category < 40).then(|| 0xA0 + (ms.emitter_category / 8) * 0x10 + ms.emitter_category % 8);
        match &ms.identity {
            Some(uat::Identity::Callsign(cs)) | Some(uat::Identity::FlightPlanId(cs)) => {
                let _ = out.push(Observation::Identification { callsign: padded_callsign(cs), category });
            }
            Some(uat::Identity::Squawk(sq)) => {
                let _ = out.push(Observation::Squawk { squawk: *sq });
            }
            None => {}
        }
    }
    if let Some(sv) = &d.state_vector {
        let (baro_rate_fpm, geom_rate_fpm) = match sv.velocity {
            uat::Velocity::Airborne { vertical_rate_source: uat::VerticalRateSource::Baro, vertical_rate_fpm, .. } => (vertical_rate_fpm, None),
            uat::Velocity::Airborne { vertical_rate_source: uat::VerticalRateSource::Geometric, vertical_rate_fpm, .. } => (None, vertical_rate_fpm),
            _ => (None, None),
        };
        let gs_kt = sv.velocity.ground_speed_kt().map(|v| v as f32);
        let track_deg = sv.velocity.track_deg().map(|v| v as f32);
        let _ = out.push(Observation::Velocity { gs_kt, track_deg, baro_rate_fpm, geom_rate_fpm });
        match sv.position {
            Some((lat, lon)) => {
                let _ = out.push(Observation::Position {
                    lat,
                    lon,
                    alt_baro_ft: d.altitude_baro_ft(),
                    alt_geom_ft: d.altitude_geom_ft(),
                    on_ground: sv.air_ground == uat::AirGround::OnGround,
                    gs_kt,
                    track_deg,
                });
            }
            None => {
                if let Some(alt_ft) = d.altitude_baro_ft() {
                    let _ = out.push(Observation::AltitudeBaro { alt_ft });
                }
            }
        }
    }
    if out.is_empty() {
        let _ = out.push(Observation::Seen);
    }
    (address, out)
}

/// Table key and observations of a GDL 90 traffic / ownship report (ICD §3.5.1): ADS-B and
/// TIS-B ICAO address types keep the plain address, others get [`NON_ICAO_FLAG`]. The
/// report's vertical velocity does not say its source; it is taken as barometric.
pub fn observations_from_gdl90(r: &gdl90::TrafficReport) -> (u32, Vec<Observation, 3>) {
    let icao = matches!(r.address_type, gdl90::AddressType::AdsbIcao | gdl90::AddressType::TisbIcao);
    let address = (r.address & 0xff_ffff) | if icao { 0 } else { NON_ICAO_FLAG };
    let mut out: Vec<Observation, 3> = Vec::new();
    let callsign = r.callsign.as_str().trim_end();
    let category = (r.emitter_category < 40).then(|| 0xA0 + (r.emitter_category / 8) * 0x10 + r.emitter_category % 8);
    if !callsign.is_empty() {
        let _ = out.push(Observation::Identification { callsign: padded_callsign(callsign), category });
    }
    let gs_kt = r.horizontal_velocity_kt.map(f32::from);
    let _ = out.push(Observation::Velocity { gs_kt, track_deg: r.track_deg, baro_rate_fpm: r.vertical_velocity_fpm, geom_rate_fpm: None });
    match r.position {
        Some((lat, lon)) => {
            let _ = out.push(Observation::Position {
                lat,
                lon,
                alt_baro_ft: r.pressure_altitude_ft,
                alt_geom_ft: None,
                on_ground: !r.airborne,
                gs_kt,
                track_deg: r.track_deg,
            });
        }
        None => {
            if let Some(alt_ft) = r.pressure_altitude_ft {
                let _ = out.push(Observation::AltitudeBaro { alt_ft });
            }
        }
    }
    (address, out)
}
