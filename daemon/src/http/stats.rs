//! `data/stats.json` in the dump1090-fa / readsb shape, for graphs1090-style consumers.
//!
//! Contract (shared/docs/reference/daemon.md sections 1.1 and 1.3, from
//! wiedehopf/graphs1090 @426c70c6 `dump1090.py`): periods `latest`, `last1min`, `last5min`,
//! `last15min`, `total`, each with `start`, `end`, `messages`, `local{modes, modeac, bad,
//! unknown_icao, accepted[], strong_signals}` (a serial receiver is "local"), `cpr{...}`,
//! `tracks{all, single_message}` and `cpu{demod, reader, background}` (ms). `local.signal` is
//! the mean frame level (dBFS); `tracks.single_message` counts aircraft evicted as silent
//! after one message (not those pushed out of a full table). graphs1090
//! raises if `total.cpr` or `total.tracks` is missing, so every period carries all groups.
//!
//! Periods are differences of counter samples taken every [`SAMPLE_EVERY`]; `latest` is the
//! last sampling interval, the others reach back as far as samples exist (at most 15 min).
use crate::live::Snapshot;
use crate::telemetry::Registry;
use serde_json::{json, Value};
use std::collections::VecDeque;

use std::sync::Mutex;
use std::time::Duration;

pub const SAMPLE_EVERY: Duration = Duration::from_secs(10);
/// 15 min of samples plus one, so `last15min` has its starting point.
const KEEP_SAMPLES: usize = 15 * 6 + 1;

/// The counters a stats period is made of, read at one instant.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CounterValues {
    pub modes: u64,
    pub modeac: u64,
    pub bad: u64,
    pub accepted_clean: u64,
    pub accepted_repaired: u64,
    pub strong_signals: u64,
    pub cpr_airborne: u64,
    pub cpr_surface: u64,
    pub cpr_global_ok: u64,
    pub cpr_global_bad: u64,
    pub cpr_local_ok: u64,
    pub tracks_all: u64,
    pub tracks_single_message: u64,
    pub http_requests: u64,
    pub cpu_ms: u64,
    pub unknown_icao: u64,
    pub cpr_range: u64,
    pub cpr_speed: u64,
    pub cpr_skipped: u64,
    pub cpr_local_aircraft: u64,
    pub cpr_local_receiver: u64,
    pub signal_power_e9: u64,
    pub signal_frames: u64,
}

impl CounterValues {
    /// The counters, read from the registry by name.
    pub fn read(r: &Registry) -> Self {
        let c = |name: &str| r.value(name, &[]).unwrap_or(0.0) as u64;
        let kind = |k: &str| r.value("trajaird_frames_total", &[("type", k)]).unwrap_or(0.0) as u64;
        let accepted = c("trajaird_messages_valid_total");
        let repaired = c("trajaird_crc_repaired_total").min(accepted);
        CounterValues {
            modes: kind("mode_s_short") + kind("mode_s_long"),
            modeac: kind("mode_ac"),
            bad: c("trajaird_crc_rejected_total"),
            accepted_clean: accepted - repaired,
            accepted_repaired: repaired,
            strong_signals: c("trajaird_strong_signals_total"),
            cpr_airborne: c("trajaird_cpr_airborne_total"),
            cpr_surface: c("trajaird_cpr_surface_total"),
            cpr_global_ok: c("trajaird_cpr_global_ok_total"),
            cpr_global_bad: c("trajaird_cpr_global_bad_total"),
            cpr_local_ok: c("trajaird_cpr_local_ok_total"),
            tracks_all: c("trajaird_tracks_total"),
            tracks_single_message: c("trajaird_tracks_single_message_total"),
            http_requests: c("trajaird_http_requests_total"),
            cpu_ms: process_cpu_ms().unwrap_or(0),
            unknown_icao: c("trajaird_unknown_icao_total"),
            cpr_range: c("trajaird_cpr_range_total"),
            cpr_speed: c("trajaird_cpr_speed_total"),
            cpr_skipped: c("trajaird_cpr_skipped_total"),
            cpr_local_aircraft: c("trajaird_cpr_local_aircraft_total"),
            cpr_local_receiver: c("trajaird_cpr_local_receiver_total"),
            signal_power_e9: c("trajaird_signal_power_nano_total"),
            signal_frames: c("trajaird_signal_frames_total"),
        }
    }
    fn minus(&self, o: &Self) -> Self {
        let d = |a: u64, b: u64| a.saturating_sub(b);
        CounterValues {
            modes: d(self.modes, o.modes),
            modeac: d(self.modeac, o.modeac),
            bad: d(self.bad, o.bad),
            accepted_clean: d(self.accepted_clean, o.accepted_clean),
            accepted_repaired: d(self.accepted_repaired, o.accepted_repaired),
            strong_signals: d(self.strong_signals, o.strong_signals),
            cpr_airborne: d(self.cpr_airborne, o.cpr_airborne),
            cpr_surface: d(self.cpr_surface, o.cpr_surface),
            cpr_global_ok: d(self.cpr_global_ok, o.cpr_global_ok),
            cpr_global_bad: d(self.cpr_global_bad, o.cpr_global_bad),
            cpr_local_ok: d(self.cpr_local_ok, o.cpr_local_ok),
            tracks_all: d(self.tracks_all, o.tracks_all),
            tracks_single_message: d(self.tracks_single_message, o.tracks_single_message),
            http_requests: d(self.http_requests, o.http_requests),
            cpu_ms: d(self.cpu_ms, o.cpu_ms),
            unknown_icao: d(self.unknown_icao, o.unknown_icao),
            cpr_range: d(self.cpr_range, o.cpr_range),
            cpr_speed: d(self.cpr_speed, o.cpr_speed),
            cpr_skipped: d(self.cpr_skipped, o.cpr_skipped),
            cpr_local_aircraft: d(self.cpr_local_aircraft, o.cpr_local_aircraft),
            cpr_local_receiver: d(self.cpr_local_receiver, o.cpr_local_receiver),
            signal_power_e9: d(self.signal_power_e9, o.signal_power_e9),
            signal_frames: d(self.signal_frames, o.signal_frames),
        }
    }
}

/// CPU time (user + system) of this process in ms, from `/proc/self/stat` (Linux; clock
/// ticks are USER_HZ = 100 on every Linux ABI).
pub fn process_cpu_ms() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name may contain spaces; fields restart after its closing parenthesis.
    let rest = stat.get(stat.rfind(')')? + 1..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After ')' the fields are numbered from 3 (state); utime is field 14, stime 15.
    let utime: u64 = fields.get(11)?.parse().ok()?;
    let stime: u64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) * 10)
}

pub struct StatsHistory {
    start: f64,
    samples: Mutex<VecDeque<(f64, CounterValues)>>,
}

impl StatsHistory {
    pub fn new(now: f64, t: &Registry) -> Self {
        let mut samples = VecDeque::with_capacity(KEEP_SAMPLES + 1);
        samples.push_back((now, CounterValues::read(t)));
        StatsHistory { start: now, samples: Mutex::new(samples) }
    }

    pub fn sample(&self, now: f64, t: &Registry) {
        let mut s = self.samples.lock().unwrap_or_else(|e| e.into_inner());
        s.push_back((now, CounterValues::read(t)));
        while s.len() > KEEP_SAMPLES {
            s.pop_front();
        }
    }

    /// The oldest sample no older than `seconds` before `now` (or the oldest kept).
    fn since(&self, now: f64, seconds: f64) -> (f64, CounterValues) {
        let s = self.samples.lock().unwrap_or_else(|e| e.into_inner());
        s.iter().find(|(t, _)| now - t <= seconds + 0.5).or(s.back()).copied().unwrap_or_default()
    }

    fn latest(&self) -> (f64, CounterValues) {
        let s = self.samples.lock().unwrap_or_else(|e| e.into_inner());
        s.back().copied().unwrap_or_default()
    }

    pub fn stats_json(&self, now: f64, t: &Registry, snap: &Snapshot) -> Value {
        let current = CounterValues::read(t);
        let (latest_start, latest_values) = self.latest();
        let window = |seconds: f64| {
            let (start, values) = self.since(now, seconds);
            period(start, now, &current.minus(&values))
        };
        let aircraft_with_pos = snap.aircraft.iter().filter(|a| a.lat.is_some()).count();
        json!({
            "now": now,
            "aircraft_with_pos": aircraft_with_pos,
            "aircraft_without_pos": snap.aircraft.len() - aircraft_with_pos,
            "latest": period(latest_start, now, &current.minus(&latest_values)),
            "last1min": window(60.0),
            "last5min": window(300.0),
            "last15min": window(900.0),
            "total": period(self.start, now, &current),
        })
    }
}

fn period(start: f64, end: f64, v: &CounterValues) -> Value {
    let mut local = json!({
        "modes": v.modes,
        "modeac": v.modeac,
        "bad": v.bad,
        "unknown_icao": v.unknown_icao,
        "accepted": [v.accepted_clean, v.accepted_repaired],
        "strong_signals": v.strong_signals,
    });
    // Mean signal power of the period's frames, in dBFS (readsb's `signal`); absent
    // when no frame carried a level.
    if v.signal_frames > 0 {
        let mean = v.signal_power_e9 as f64 / 1e9 / v.signal_frames as f64;
        local["signal"] = json!((10.0 * mean.log10() * 10.0).round() / 10.0);
    }
    json!({
        "start": start,
        "end": end,
        "messages": v.accepted_clean + v.accepted_repaired,
        "local": local,
        "remote": {
            "modes": 0, "modeac": 0, "bad": 0, "unknown_icao": 0, "accepted": [0, 0],
            "http_requests": v.http_requests,
        },
        "cpr": {
            "surface": v.cpr_surface,
            "airborne": v.cpr_airborne,
            "global_ok": v.cpr_global_ok,
            "global_bad": v.cpr_global_bad,
            // The tracker counts range/speed rejects and unresolved frames once, not per
            // global/local path: reported under global, local_* stay 0.
            "global_range": v.cpr_range,
            "global_speed": v.cpr_speed,
            "global_skipped": v.cpr_skipped,
            "local_ok": v.cpr_local_ok,
            "local_aircraft_relative": v.cpr_local_aircraft,
            "local_receiver_relative": v.cpr_local_receiver,
            "local_skipped": 0,
            "local_range": 0,
            "local_speed": 0,
            "filtered": 0,
        },
        "tracks": { "all": v.tracks_all, "single_message": v.tracks_single_message },
        // No demodulator here (the dongle demodulates); all our CPU is "background".
        "cpu": { "demod": 0, "reader": 0, "background": v.cpu_ms },
    })
}
