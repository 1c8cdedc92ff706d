//! Fixed-capacity aircraft table: per-address state, CPR pairing, plausibility, eviction.
//!
//! Messages from any decoder (Mode S / ES through [`Observation`]s built by the daemon or
//! [`crate::modes`] adapters, UAT state vectors and GDL 90 traffic reports with their direct
//! latitude/longitude) are fed with their receive time; the table resolves positions and
//! emits a timestamped [`Fix`] for every accepted one. The rules follow dump1090-fa's and
//! readsb's `track.c` (documented, not copied):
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
//!   never otherwise (readsb/dump1090-fa's rule). With readsb's rule an aircraft-relative
//!   result more than 100 NM from its reference is dropped (readsb's `doLocalCPR`).
//! * **Plausibility** ([`Plausibility::Readsb`], the default; readsb `track.c` `speed_check`
//!   and its callers, wiedehopf/readsb 0c87e593): a new position is compared with the last
//!   accepted one. Speed: the larger of the ground speed now and at the last fix, plus 3 kt
//!   for every second of age of the speed and of the position (else TAS x 4/3, IAS x 2, else
//!   900 kt airborne / 120 kt surface). Allowed distance: 29 m (9 m surface; readsb starts
//!   from -1 m) + `(elapsed + 0.2 s) * speed`, 500 m more for two positions within 2 ms,
//!   where the speed (at most 2,000 kt) is either x 1.3, or, once the track is reliable and a
//!   ground track under 5 s old is known, `speed + speed * (90 - d) / 90` (x 0.9 of that
//!   bonus on the surface; readsb's further factor `1 - track age / 5 s` is computed in
//!   integer milliseconds and so is always 1) with `d` the angle between that track and the
//!   bearing from the last fix: a fix ahead of the aircraft may be up to twice as far (plus
//!   2 km when `d` < 10 degrees), one behind it almost not at all. A position identical to the
//!   last or the one before within 2 s is a duplicate: reported, but neither it nor its CPR
//!   frame is stored (readsb drops the whole message; its altitude and speed are kept). Each
//!   aircraft carries readsb's reliability counters, one per CPR format: an accepted global
//!   decode adds 1 to its format's (ceiling [`ReadsbCheck::position_persistence`], 4), a
//!   failing position takes 0.26 from both, and below 0.1 the track restarts (both counters
//!   0, both CPR slots cleared, the failing frame kept): from full reliability that is the
//!   16th consecutive failure. While a counter is below 0.01 any position is accepted
//!   ("override"); the track component is used only while both are at least
//!   [`ReadsbCheck::json_reliable`] (readsb: 1 with a receiver position, else 2). A rejected
//!   frame is discarded with everything its message carried (readsb restores the aircraft),
//!   so it never pairs later; the same CPR frame failing again within 4 s (or any failure
//!   within 0.3 s) does not cost reliability again. readsb also keeps "speed unreliable"
//!   and "track unreliable" counters (0..16): above 8 the speed is guessed / the track is
//!   ignored. readsb's rules for positions from several receivers, MLAT and other sources
//!   do not arise with one receiver. [`Plausibility::Dump1090Fa`] keeps dump1090-fa's simpler check: within `base +
//!   (elapsed + 1 s) * speed` of the last fix, `base` 0.5 km airborne / 0.1 km surface,
//!   `speed` 4/3 of the last ground speed (600 / 100 kt if unknown), at least 200 kt airborne,
//!   20..150 kt on the surface; two consecutive failing global decodes restart the track.
//!   Positions beyond [`TrackerConfig::receiver_range_m`] of a known receiver are discarded
//!   (with readsb's rule a global one also counts as a failure).
//! * **Eviction**: an aircraft silent for [`TrackerConfig::eviction_timeout_s`] (300 s, as
//!   dump1090-fa and readsb) is removed; when the table is full, the longest-silent aircraft
//!   makes room for a new address. Both are counted in [`TrackStats`].
use crate::cpr::{self, CprCoordinate, LatLon};
use crate::modes::es::{AirspeedType, AltitudeSource, Me, VelocityKind};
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
    /// Which position plausibility check applies.
    pub plausibility: Plausibility,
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
            plausibility: Plausibility::Readsb(ReadsbCheck::default()),
        }
    }
}

/// The position plausibility check (module documentation, "Plausibility").
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Plausibility {
    /// readsb's `speed_check` with its reliability counters.
    Readsb(ReadsbCheck),
    /// dump1090-fa's `speed_check`; two consecutive failing global decodes restart a track.
    Dump1090Fa,
}

/// Parameters of readsb's check; the defaults are readsb's (0c87e593: `readsb.c`, `track.h`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReadsbCheck {
    /// `--json-reliable`: reliability both counters need before the track is trusted for the
    /// check. `None`: readsb's default, 1 when a receiver position is configured, else 2.
    pub json_reliable: Option<f32>,
    /// `--position-persistence` (4): ceiling of the reliability counters.
    pub position_persistence: f32,
    /// What one failing position takes from both counters (0.26).
    pub failure_penalty: f32,
    /// A ground track older than this (5 s) is not used.
    pub track_max_age_s: f64,
    /// Ground speed, airspeeds and the position count as known for this long (readsb's
    /// `TRACK_EXPIRE`, 60 s).
    pub data_valid_s: f64,
}

impl Default for ReadsbCheck {
    fn default() -> Self {
        Self { json_reliable: None, position_persistence: 4.0, failure_penalty: 0.26, track_max_age_s: 5.0, data_valid_s: 60.0 }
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
    /// Airborne velocity as airspeed (ES TC 19 subtypes 3 and 4): true or indicated airspeed.
    Airspeed { tas_kt: Option<f32>, ias_kt: Option<f32>, baro_rate_fpm: Option<i32>, geom_rate_fpm: Option<i32> },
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
    /// readsb's position reliability, per CPR format (even, odd).
    pub reliability: (f32, f32),
    even: Option<CprSlot>,
    odd: Option<CprSlot>,
    consecutive_global_rejects: u8,
    /// The fix before `position`, for readsb's duplicate rule.
    previous_position: Option<(LatLon, f64)>,
    /// Whether `position` was a surface position.
    position_on_ground: bool,
    /// When `gs_kt` / `track_deg` / the airspeeds were last set.
    gs_time_s: f64,
    track_time_s: f64,
    tas: Option<(f32, f64)>,
    ias: Option<(f32, f64)>,
    /// Ground speed when the last position was decoded (readsb's `gs_last_pos`).
    gs_at_position: f32,
    /// readsb's `speedUnreliable` (0..=16): positions that moved faster than the reported
    /// speed raise it, consistent ones lower it; above 8 the speed is guessed.
    pub speed_unreliable: u8,
    /// readsb's `trackUnreliable` (0..=16): positions more than 70 degrees off the reported
    /// track raise it, others lower it; from 8 the track is not used.
    pub track_unreliable: u8,
    /// The last positions the readsb check discarded (readsb's `disc_cache`).
    discarded: [Option<Discarded>; 4],
    discarded_next: u8,
}

#[derive(Clone, Copy, Debug)]
struct Discarded {
    lat_cpr: u32,
    lon_cpr: u32,
    time_s: f64,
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
            reliability: (0.0, 0.0),
            even: None,
            odd: None,
            consecutive_global_rejects: 0,
            previous_position: None,
            position_on_ground: false,
            gs_time_s: f64::NEG_INFINITY,
            track_time_s: f64::NEG_INFINITY,
            tas: None,
            ias: None,
            gs_at_position: 0.0,
            speed_unreliable: 0,
            track_unreliable: 0,
            discarded: [None; 4],
            discarded_next: 0,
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
    /// Positions outside the allowed distance accepted anyway because the track was not yet
    /// reliable (readsb's override; always 0 with [`Plausibility::Dump1090Fa`]).
    pub overridden: u64,
    /// Positions equal to the last (or the one before) within 2 s: reported, track state
    /// unchanged (readsb's duplicate rule).
    pub duplicates: u64,
    /// Positions beyond the receiver range (or beyond the unambiguous receiver-relative range).
    pub out_of_range: u64,
    /// CPR frames that could not be resolved yet (no pair, no usable reference).
    pub unresolved: u64,
    /// Address/parity replies (DF0/4/5/16/20/21) for an address not yet heard in a
    /// DF11/17/18: probably a corrupted frame, so not tracked (readsb's rule).
    pub unknown_parity_address: u64,
    /// Tracks restarted: readsb's reliability ran out, or (dump1090-fa) two consecutive
    /// implausible global decodes.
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
            // readsb restores the aircraft as it was before the message when it discards the
            // position, so the snapshot precedes everything the message carries.
            let before = *a;
            set_altitudes(a, alt_baro_ft, alt_geom_ft);
            cpr_position(config, stats, a, &before, t, cpr, false)
        }
        Observation::SurfacePosition { cpr, gs_kt, track_deg } => {
            let before = *a;
            set_ground_velocity(a, t, gs_kt, track_deg);
            cpr_position(config, stats, a, &before, t, cpr, true)
        }
        Observation::Position { lat, lon, alt_baro_ft, alt_geom_ft, on_ground, gs_kt, track_deg } => {
            let before = *a;
            set_altitudes(a, alt_baro_ft, alt_geom_ft);
            set_ground_velocity(a, t, gs_kt, track_deg);
            if !(lat.is_finite() && lon.is_finite() && (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                stats.cpr_errors += 1;
                return None;
            }
            a.on_ground = on_ground;
            direct_position(config, stats, a, &before, t, LatLon { lat, lon }, on_ground)
        }
        Observation::Velocity { gs_kt, track_deg, baro_rate_fpm, geom_rate_fpm } => {
            set_ground_velocity(a, t, gs_kt, track_deg);
            set_rates(a, baro_rate_fpm, geom_rate_fpm);
            None
        }
        Observation::Airspeed { tas_kt, ias_kt, baro_rate_fpm, geom_rate_fpm } => {
            if let Some(v) = tas_kt.filter(|v| v.is_finite()) {
                a.tas = Some((v, t));
            }
            if let Some(v) = ias_kt.filter(|v| v.is_finite()) {
                a.ias = Some((v, t));
            }
            set_rates(a, baro_rate_fpm, geom_rate_fpm);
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

fn set_altitudes(a: &mut Aircraft, alt_baro_ft: Option<i32>, alt_geom_ft: Option<i32>) {
    if alt_baro_ft.is_some() {
        a.alt_baro_ft = alt_baro_ft;
    }
    if alt_geom_ft.is_some() {
        a.alt_geom_ft = alt_geom_ft;
    }
}

fn set_ground_velocity(a: &mut Aircraft, t: f64, gs_kt: Option<f32>, track_deg: Option<f32>) {
    if gs_kt.is_some() {
        a.gs_kt = gs_kt;
        a.gs_time_s = t;
    }
    if track_deg.is_some() {
        a.track_deg = track_deg;
        a.track_time_s = t;
    }
}

/// Vertical rates of an airborne velocity message, which is only sent in the air.
fn set_rates(a: &mut Aircraft, baro_rate_fpm: Option<i32>, geom_rate_fpm: Option<i32>) {
    a.baro_rate_fpm = baro_rate_fpm.or(a.baro_rate_fpm);
    a.geom_rate_fpm = geom_rate_fpm.or(a.geom_rate_fpm);
    a.on_ground = false;
}

#[allow(clippy::too_many_arguments)]
fn cpr_position(config: &TrackerConfig, stats: &mut TrackStats, a: &mut Aircraft, before: &Aircraft, t: f64, cpr: CprCoordinate, surface: bool) -> Option<Fix> {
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
    let readsb = match config.plausibility {
        Plausibility::Readsb(rs) => Some(rs),
        Plausibility::Dump1090Fa => None,
    };
    let mut global_rejected = false;
    if let Some(other) = other.filter(|o| o.surface == surface && libm::fabs(t - o.time_s) <= window) {
        let global = if surface {
            a.position.map(|(p, _)| p).or(config.receiver).map(|reference| cpr::global_surface(&cpr, &other.cpr, &reference))
        } else {
            Some(cpr::global_airborne(&cpr, &other.cpr))
        };
        match (global, readsb) {
            (Some(Ok(p)), Some(rs)) => {
                if within_receiver_range(config, &p) {
                    return readsb_position(config, &rs, stats, a, before, t, p, FixSource::GlobalCpr, surface, Some(slot));
                }
                // readsb: a global decode beyond the range is bad data, as a failed check is.
                stats.out_of_range += 1;
                discard(&rs, stats, a, before, Some(slot), Counters::PENALTY_ONLY);
                return None;
            }
            (Some(Ok(p)), None) => {
                if !within_receiver_range(config, &p) {
                    stats.out_of_range += 1;
                } else if plausible_dump1090(a, t, &p, surface) {
                    a.consecutive_global_rejects = 0;
                    return commit(stats, a, t, p, FixSource::GlobalCpr, surface);
                } else if a.consecutive_global_rejects >= 1 {
                    // Two pairs in a row disagree with the stored position: that one was bad.
                    stats.track_resets += 1;
                    a.consecutive_global_rejects = 0;
                    a.position = None;
                    return commit(stats, a, t, p, FixSource::GlobalCpr, surface);
                } else {
                    a.consecutive_global_rejects += 1;
                    stats.implausible += 1;
                    global_rejected = true;
                }
            }
            (Some(Err(e)), rs) => {
                stats.cpr_errors += 1;
                // readsb: a pair whose latitude is impossible is bad data (its decoder's -2);
                // one that straddles a zone boundary just waits for the next frame.
                if let (cpr::CprError::LatitudeOutOfRange, Some(rs)) = (e, rs) {
                    discard(&rs, stats, a, before, Some(slot), Counters::PENALTY_ONLY);
                    return None;
                }
            }
            (None, _) => {}
        }
    }
    if global_rejected {
        // The frame just failed as part of a pair; a local decode against the same stored
        // position would only hide the disagreement.
        return None;
    }
    match local_candidate(config, stats, a, t, &cpr, surface) {
        Candidate::Position(p, _) if !within_receiver_range(config, &p) => {
            // An aircraft-relative decode can land beyond the receiver range; readsb counts
            // that as bad data.
            stats.out_of_range += 1;
            if let Some(rs) = readsb {
                discard(&rs, stats, a, before, Some(slot), Counters::PENALTY_ONLY);
            }
            None
        }
        Candidate::Position(p, source) => match readsb {
            Some(rs) => readsb_position(config, &rs, stats, a, before, t, p, source, surface, Some(slot)),
            None if plausible_dump1090(a, t, &p, surface) => commit(stats, a, t, p, source, surface),
            None => {
                stats.implausible += 1;
                None
            }
        },
        Candidate::None => None,
    }
}

/// A position that needed no CPR (UAT, GDL 90).
fn direct_position(config: &TrackerConfig, stats: &mut TrackStats, a: &mut Aircraft, before: &Aircraft, t: f64, p: LatLon, on_ground: bool) -> Option<Fix> {
    if !within_receiver_range(config, &p) {
        stats.out_of_range += 1;
        return None;
    }
    match config.plausibility {
        Plausibility::Readsb(rs) => readsb_position(config, &rs, stats, a, before, t, p, FixSource::Direct, on_ground, None),
        Plausibility::Dump1090Fa => {
            if plausible_dump1090(a, t, &p, on_ground) {
                a.consecutive_global_rejects = 0;
            } else if a.consecutive_global_rejects >= 1 {
                stats.track_resets += 1;
                a.consecutive_global_rejects = 0;
            } else {
                a.consecutive_global_rejects += 1;
                stats.implausible += 1;
                return None;
            }
            commit(stats, a, t, p, FixSource::Direct, on_ground)
        }
    }
}

/// readsb's limit on an aircraft-relative decode (`doLocalCPR`, 100 NM).
const AIRCRAFT_RELATIVE_LIMIT_M: f64 = 100.0 * NM_M;

fn local_candidate(config: &TrackerConfig, stats: &mut TrackStats, a: &Aircraft, t: f64, cpr: &CprCoordinate, surface: bool) -> Candidate {
    if let Some((last, last_t)) = a.position {
        if t - last_t <= config.aircraft_relative_max_age_s && t >= last_t - 1.0 {
            return match cpr::local(cpr, surface, &last) {
                // readsb keeps an aircraft-relative decode only within 100 NM of the reference.
                Ok(p) if matches!(config.plausibility, Plausibility::Readsb(_)) && cpr::distance_m(&p, &last) > AIRCRAFT_RELATIVE_LIMIT_M => {
                    stats.out_of_range += 1;
                    Candidate::None
                }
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
fn plausible_dump1090(a: &Aircraft, t: f64, p: &LatLon, surface: bool) -> bool {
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

/// What readsb's check says about one position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Verdict {
    Accept,
    /// Accepted although outside the allowed distance: the track is not reliable yet.
    Override,
    /// The same position as the last fix (or the one before) within 2 s.
    Duplicate,
    Reject,
}

/// The changes a position makes to readsb's counters.
#[derive(Clone, Copy, Debug)]
struct Counters {
    /// Whether the outcome counts at all: not for a frame already discarded within 4 s (or
    /// any discard within 0.3 s), nor for an all-zero CPR field (readsb's `pos_ignore`).
    counts: bool,
    speed_unreliable: i8,
    track_unreliable: i8,
}

impl Counters {
    /// A failure that costs reliability but says nothing about speed or track.
    const PENALTY_ONLY: Counters = Counters { counts: true, speed_unreliable: 0, track_unreliable: 0 };
}

/// readsb's `speed_check` (0c87e593 `track.c`), for an aircraft that already has a position.
fn readsb_check(config: &TrackerConfig, rs: &ReadsbCheck, a: &Aircraft, t: f64, p: &LatLon, surface_frame: bool, cpr: Option<&CprCoordinate>) -> (Verdict, Counters) {
    let nothing = Counters { counts: true, speed_unreliable: 0, track_unreliable: 0 };
    // No reference: readsb's reliability is 0, which accepts whatever comes first.
    let Some((last, last_t)) = a.position else { return (Verdict::Accept, nothing) };
    if t <= last_t + DUPLICATE_WINDOW_S {
        let again = |q: &LatLon| q.lat == p.lat && q.lon == p.lon;
        if again(&last) || a.previous_position.is_some_and(|(q, qt)| t <= qt + DUPLICATE_WINDOW_S && again(&q)) {
            return (Verdict::Duplicate, nothing);
        }
    }
    let reliable = position_reliable(config, rs, a, t);
    let ignore = bogus_position(p) || cpr.is_some_and(|c| (c.lat_cpr == 0 && c.lon_cpr == 0) || ((c.lat_cpr == 0 || c.lon_cpr == 0) && !reliable));
    let in_discards = cpr.is_some_and(|c| {
        a.discarded.iter().flatten().any(|d| (t - d.time_s < 4.0 && d.lat_cpr == c.lat_cpr && d.lon_cpr == c.lon_cpr) || t - d.time_s < 0.3)
    });
    let overrides = !ignore && !in_discards && (a.reliability.0 < 0.01 || a.reliability.1 < 0.01 || t - last_t > RELIABLE_TIMEOUT_S);

    let surface = surface_frame && a.position_on_ground;
    let elapsed = (t - last_t).max(0.0);
    let known = |since: f64| t - since <= rs.data_valid_s;
    let gs = a.gs_kt.filter(|v| v.is_finite() && known(a.gs_time_s));
    let mut speed = if let Some(gs) = gs {
        // The larger of the speed now and at the last fix, 3 kt more per second of age of each.
        f64::from(gs.max(a.gs_at_position)) + 3.0 * (t - a.gs_time_s).max(0.0) + 3.0 * elapsed
    } else if let Some((tas, _)) = a.tas.filter(|(_, s)| known(*s)) {
        f64::from(tas) * 4.0 / 3.0
    } else if let Some((ias, _)) = a.ias.filter(|(_, s)| known(*s)) {
        f64::from(ias) * 2.0
    } else {
        -1.0
    };
    let transmitted = speed;
    let distance = cpr::distance_m(&last, p);
    let track = a.track_deg.filter(|v| v.is_finite() && t - a.track_time_s < rs.track_max_age_s);
    let mut track_diff = -1.0;
    if distance > 2.5 {
        if let Some(track) = track.filter(|_| elapsed < 7.0) {
            track_diff = libm::fabs(normalise_180(f64::from(track) - cpr::bearing_deg(&last, p)));
        }
    }
    let track_unreliable = if track_diff > 70.0 && speed > 10.0 {
        1
    } else if track_diff > -1.0 {
        -1
    } else {
        0
    };
    if !reliable {
        track_diff = -1.0;
    }
    if speed < 0.0 || a.speed_unreliable > 8 {
        speed = if surface { 120.0 } else { 900.0 };
    }
    let mut range = -1.0;
    if speed > 10.0 && track_diff > -1.0 && a.track_unreliable < 8 {
        // Ahead of the track up to twice the speed, behind it down to nothing. readsb also
        // multiplies by (1 - track age / 5 s), but in integer milliseconds, so by 1.
        let mut bonus = speed * (90.0 - track_diff) / 90.0 * if surface { 0.9 } else { 1.0 };
        if a.gs_kt.unwrap_or(0.0) < 10.0 {
            bonus = bonus.max(0.0);
            speed += 2.0;
        }
        speed += bonus;
        if speed > 40.0 && track_diff < 10.0 {
            range += 2000.0;
        }
    } else {
        speed *= 1.3;
    }
    range += if surface { 10.0 } else { 30.0 };
    if elapsed < 0.002 {
        // Two positions within 2 ms from the same receiver.
        range += 500.0;
    }
    speed = speed.min(2000.0);
    let speed_unreliable = if transmitted < 0.0 {
        -1
    } else if distance > 2.5 && (track_diff < 70.0 || track_diff == -1.0) {
        if distance <= range + (elapsed + 0.05) * transmitted * KT_TO_MPS {
            -1
        } else if distance > range + (elapsed + 0.4) * transmitted * KT_TO_MPS {
            1
        } else {
            0
        }
    } else {
        0
    };
    range += (elapsed + 0.2) * speed * KT_TO_MPS;
    let verdict = match (distance <= range, overrides) {
        (true, _) => Verdict::Accept,
        (false, true) => Verdict::Override,
        (false, false) => Verdict::Reject,
    };
    (verdict, Counters { counts: !ignore && !in_discards, speed_unreliable, track_unreliable })
}

/// A position within this time of the last fix (or the one before) and equal to it is a
/// duplicate (readsb's `duplicate_check`).
const DUPLICATE_WINDOW_S: f64 = 2.0;
/// A track whose last position is older than this accepts anything (readsb's
/// `POS_RELIABLE_TIMEOUT`, 60 min).
const RELIABLE_TIMEOUT_S: f64 = 3600.0;

/// readsb's `posReliable`: a recent position and both counters at the threshold.
fn position_reliable(config: &TrackerConfig, rs: &ReadsbCheck, a: &Aircraft, t: f64) -> bool {
    let threshold = rs.json_reliable.unwrap_or(if config.receiver.is_some() { 1.0 } else { 2.0 });
    a.position.is_some_and(|(_, pt)| t - pt <= rs.data_valid_s) && a.reliability.0 >= threshold && a.reliability.1 >= threshold
}

/// readsb's `bogus_lat_lon`.
fn bogus_position(p: &LatLon) -> bool {
    libm::fabs(p.lat) >= 90.0
        || libm::fabs(p.lon) >= 180.0
        || (p.lat == 0.0 && (p.lon == -90.0 || p.lon == 90.0 || p.lon == 0.0))
        || (libm::fabs(p.lat) < 0.01 && libm::fabs(p.lon) < 0.01)
}

/// An angle difference folded into [-180, 180].
fn normalise_180(d: f64) -> f64 {
    if d < -180.0 {
        d + 360.0
    } else if d > 180.0 {
        d - 360.0
    } else {
        d
    }
}

/// Applies readsb's verdict on a resolved position; `slot` is the CPR frame it came from.
#[allow(clippy::too_many_arguments)]
fn readsb_position(
    config: &TrackerConfig,
    rs: &ReadsbCheck,
    stats: &mut TrackStats,
    a: &mut Aircraft,
    before: &Aircraft,
    t: f64,
    p: LatLon,
    source: FixSource,
    on_ground: bool,
    slot: Option<CprSlot>,
) -> Option<Fix> {
    let (verdict, counters) = readsb_check(config, rs, a, t, &p, on_ground, slot.as_ref().map(|s| &s.cpr));
    match verdict {
        Verdict::Reject => {
            stats.implausible += 1;
            discard(rs, stats, a, before, slot, counters);
            None
        }
        Verdict::Duplicate => {
            // Reported as readsb reports it, the track left as it was: neither the position
            // nor its CPR frame is stored. readsb also drops the rest of such a message; its
            // altitude and speed are kept here, since the fix reports them.
            stats.duplicates += 1;
            a.even = before.even;
            a.odd = before.odd;
            Some(emit(stats, a, t, p, source, on_ground))
        }
        Verdict::Accept | Verdict::Override => {
            if verdict == Verdict::Override {
                stats.overridden += 1;
            }
            if counters.counts {
                add_unreliable(a, counters);
            }
            let ceiling = rs.position_persistence;
            let (even, odd) = &mut a.reliability;
            match (source, slot.map(|s| s.cpr.odd)) {
                (FixSource::GlobalCpr, Some(true)) => *odd = (*odd + 1.0).min(ceiling),
                (FixSource::GlobalCpr, Some(false)) => *even = (*even + 1.0).min(ceiling),
                (FixSource::Direct, _) => {
                    *odd = (*odd + 1.0).min(ceiling);
                    *even = (*even + 1.0).min(ceiling);
                }
                _ => {}
            }
            if matches!(source, FixSource::GlobalCpr | FixSource::Direct) {
                *even = even.max(1.0);
                *odd = odd.max(1.0);
            }
            if a.gs_kt.is_some() && t - a.gs_time_s <= rs.data_valid_s {
                a.gs_at_position = a.gs_kt.unwrap_or(0.0);
            }
            commit(stats, a, t, p, source, on_ground)
        }
    }
}

/// readsb's handling of a discarded position: the aircraft goes back to how it was before
/// the message, then (unless the frame does not count) `position_bad`: remember the frame,
/// lower both reliability counters, and when one drops below 0.1 restart the track from
/// this frame alone.
fn discard(rs: &ReadsbCheck, stats: &mut TrackStats, a: &mut Aircraft, before: &Aircraft, slot: Option<CprSlot>, counters: Counters) {
    *a = *before;
    if !counters.counts {
        return;
    }
    if let Some(s) = slot {
        let i = usize::from(a.discarded_next) % a.discarded.len();
        a.discarded[i] = Some(Discarded { lat_cpr: s.cpr.lat_cpr, lon_cpr: s.cpr.lon_cpr, time_s: s.time_s });
        a.discarded_next = a.discarded_next.wrapping_add(1);
    }
    a.reliability.0 -= rs.failure_penalty;
    a.reliability.1 -= rs.failure_penalty;
    if a.reliability.0 < 0.1 || a.reliability.1 < 0.1 {
        stats.track_resets += 1;
        a.reliability = (0.0, 0.0);
        a.even = None;
        a.odd = None;
        if let Some(s) = slot {
            if s.cpr.odd {
                a.odd = Some(s);
            } else {
                a.even = Some(s);
            }
        }
    }
    add_unreliable(a, counters);
}

/// readsb's speed / track unreliability counters, clamped to 0..=16.
fn add_unreliable(a: &mut Aircraft, c: Counters) {
    let step = |v: u8, d: i8| (i16::from(v) + i16::from(d)).clamp(0, 16) as u8;
    a.speed_unreliable = step(a.speed_unreliable, c.speed_unreliable);
    a.track_unreliable = step(a.track_unreliable, c.track_unreliable);
}

/// Stores an accepted position as the aircraft's and reports it.
fn commit(stats: &mut TrackStats, a: &mut Aircraft, t: f64, p: LatLon, source: FixSource, on_ground: bool) -> Option<Fix> {
    a.previous_position = a.position;
    a.position = Some((p, t));
    a.position_on_ground = on_ground;
    a.fixes = a.fixes.saturating_add(1);
    Some(emit(stats, a, t, p, source, on_ground))
}

/// The fix for a reported position, counted by its source.
fn emit(stats: &mut TrackStats, a: &Aircraft, t: f64, p: LatLon, source: FixSource, on_ground: bool) -> Fix {
    match source {
        FixSource::GlobalCpr => stats.fixes_global += 1,
        FixSource::LocalAircraft => stats.fixes_local_aircraft += 1,
        FixSource::LocalReceiver => stats.fixes_local_receiver += 1,
        FixSource::Direct => stats.fixes_direct += 1,
    }
    Fix {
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
    }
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
            match speed {
                VelocityKind::Air { airspeed_kt, airspeed_type, .. } => {
                    let kt = airspeed_kt.map(|v| v as f32);
                    let (tas_kt, ias_kt) = match airspeed_type {
                        AirspeedType::True => (kt, None),
                        AirspeedType::Indicated => (None, kt),
                    };
                    Observation::Airspeed { tas_kt, ias_kt, baro_rate_fpm, geom_rate_fpm }
                }
                VelocityKind::Ground { .. } => {
                    Observation::Velocity { gs_kt: speed.ground_speed_kt(), track_deg: speed.track_deg(), baro_rate_fpm, geom_rate_fpm }
                }
            }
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
