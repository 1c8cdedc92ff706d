//! The tracker stage of the ingest task: decodes Mode S (DF by DF, `trajair_core::modes`),
//! UAT downlinks and GDL 90 traffic reports, and runs them through the one aircraft table
//! (`trajair_core::tracks`: CPR pairing, local decoding, the speed check, eviction) for
//! fixes and identity changes. The signal level of an aircraft is readsb's `rssi`: the mean
//! power (linear) of its last 8 frames, in dBFS (readsb `track.c`: `signalLevel[8]`).
//!
//! The tracker's clock ([`ArrivalClock`]): the time a frame was read, with the spacing of
//! frames taken from the receiver's own 12 MHz counter where the frame carries one. A read
//! delayed by a busy machine stamps a second of frames with one time; readsb's speed check
//! on such times would refuse positions that are fine. Fixes are still stored with the time
//! their bytes were read (event time), which is what the live loop and `eval --db` use.
use std::collections::HashMap;

use trajair_core::framing::FrameKind;
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::tracks::{self, AircraftTable, TrackerConfig, NON_ICAO_FLAG};
use trajair_core::{gdl90, uat};

use super::counters::IngestCounters;
use crate::records::{FixRow, IdentityRow, RawFrameRow};

/// Aircraft the tracker holds at once (a GA field sees tens; 256 leaves room for TIS-B).
const TRACKED_AIRCRAFT: usize = 256;
/// Frames of one aircraft its signal level averages over (readsb: 8).
const SIGNAL_FRAMES: usize = 8;

/// The last frames' signal power of one aircraft.
#[derive(Debug, Clone, Copy, Default)]
struct SignalLevels {
    power: [f64; SIGNAL_FRAMES],
    next: usize,
    filled: usize,
}

impl SignalLevels {
    fn push(&mut self, power: f64) {
        self.power[self.next] = power;
        self.next = (self.next + 1) % SIGNAL_FRAMES;
        self.filled = (self.filled + 1).min(SIGNAL_FRAMES);
    }

    /// dBFS of the mean power of the frames held.
    fn dbfs(&self) -> Option<f64> {
        (self.filled > 0).then(|| 10.0 * (self.power[..self.filled].iter().sum::<f64>() / self.filled as f64).max(1e-12).log10())
    }
}

/// Longest a frame may have waited for its read: an estimate further back (a stalled read
/// longer than this, or a receiver clock that drifted) re-anchors the clock.
pub const MAX_READ_DELAY_S: f64 = 10.0;

/// When frames reached the receiver, from the read time and the receiver's counter:
/// `anchor read time + (ticks - anchor ticks) / 12 MHz`, never later than the frame's read
/// time and at most [`MAX_READ_DELAY_S`] earlier; outside that, the frame becomes the anchor
/// (so the anchor settles on the frame read with the least delay). Frames without a counter
/// keep their read time.
#[derive(Debug, Clone, Copy, Default)]
pub struct ArrivalClock {
    anchor: Option<(f64, u64)>,
}

impl ArrivalClock {
    pub fn time_of(&mut self, rx_time: f64, ticks: Option<u64>) -> f64 {
        let Some(ticks) = ticks else { return rx_time };
        if let Some((anchor_rx, anchor_ticks)) = self.anchor {
            let est = anchor_rx + (ticks as i64 - anchor_ticks as i64) as f64 / trajair_core::framing::TICKS_PER_SECOND as f64;
            if est <= rx_time && est >= rx_time - MAX_READ_DELAY_S {
                return est;
            }
        }
        self.anchor = Some((rx_time, ticks));
        rx_time
    }

    /// A new connection: its counter is not the last one's.
    pub fn reset(&mut self) {
        self.anchor = None;
    }
}

/// Decodes traffic frames and keeps the aircraft table.
pub struct TrackStage {
    pub(super) table: Box<AircraftTable<TRACKED_AIRCRAFT>>,
    options: DecodeOptions,
    last_eviction: f64,
    signal: HashMap<u32, SignalLevels>,
    pub(super) clock: ArrivalClock,
    /// ACAS RA reports seen since the ingest task last took them.
    pub(super) acas: Vec<crate::records::AcasRaRow>,
}

fn count_position_kind(msg: &modes::Message, c: &IngestCounters) {
    use modes::{es::Me, Body};
    let me = match &msg.body {
        Body::ExtendedSquitter { me, .. } => me,
        Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => me,
        _ => return,
    };
    match me {
        Me::AirbornePosition { .. } => c.cpr_airborne.inc(),
        Me::SurfacePosition { .. } => c.cpr_surface.inc(),
        _ => {}
    }
}

/// dBFS of a frame: dump978's own figure, else the Beast signal byte
/// (`round(sqrt(power) * 255)`, so dBFS = 20 log10(b / 255), as readsb reports it).
fn frame_dbfs(row: &RawFrameRow) -> Option<f64> {
    row.rssi.map(f64::from).or_else(|| row.signal.map(|b| 20.0 * (f64::from(b.max(1)) / 255.0).log10()))
}

type Identity = (Option<[u8; 8]>, Option<u8>, Option<u16>);

/// A UAT downlink payload (sent as such, or inside a GDL 90 pass-through report).
fn uat_downlink(payload: &[u8], c: &IngestCounters) -> Option<Decoded> {
    match uat::decode_downlink(payload) {
        Ok(downlink) => {
            let (address, observations) = tracks::observations_from_uat(&downlink);
            Some(Decoded::Direct(address, observations))
        }
        Err(_) => {
            c.uat_rejected.inc();
            None
        }
    }
}

/// A frame decoded for the tracker: Mode S goes through CPR pairing, UAT and GDL 90
/// carry their position directly.
enum Decoded {
    ModeS(modes::Message),
    Direct(u32, heapless::Vec<tracks::Observation, 3>),
}

impl TrackStage {
    pub fn new(receiver: Option<trajair_core::cpr::LatLon>, plausibility: tracks::Plausibility) -> Self {
        Self {
            table: Box::new(AircraftTable::new(TrackerConfig { receiver, plausibility, ..TrackerConfig::default() })),
            options: DecodeOptions::default(),
            last_eviction: 0.0,
            signal: HashMap::new(),
            clock: ArrivalClock::default(),
            acas: Vec::new(),
        }
    }

    fn identity(&self, address: u32) -> Option<Identity> {
        self.table.get(address).map(|a| (a.callsign, a.category, a.squawk))
    }

    /// The aircraft's signal level (dBFS), as readsb's `rssi`.
    pub fn rssi(&self, address: u32) -> Option<f64> {
        self.signal.get(&address).and_then(SignalLevels::dbfs)
    }

    /// One stored frame as the tracker takes it; frames that carry no aircraft state
    /// (Mode A/C, uplinks, heartbeats) and frames that do not decode give None, the latter
    /// counted.
    fn decode(&self, row: &RawFrameRow, c: &IngestCounters) -> Option<Decoded> {
        match row.kind {
            FrameKind::ModeSShort | FrameKind::ModeSLong => match modes::decode(&row.bytes, &self.options) {
                Ok(msg) => {
                    c.modes_decoded.inc();
                    count_position_kind(&msg, c);
                    if msg.crc_fixed_bits > 0 {
                        c.modes_crc_repaired.inc();
                    }
                    Some(Decoded::ModeS(msg))
                }
                Err(_) => {
                    c.modes_rejected.inc();
                    None
                }
            },
            FrameKind::UatDownlink => uat_downlink(&row.bytes, c),
            FrameKind::Gdl90 => match gdl90::decode(&row.bytes) {
                Ok(gdl90::Message::TrafficReport(report) | gdl90::Message::OwnshipReport(report)) => {
                    let (address, observations) = tracks::observations_from_gdl90(&report);
                    Some(Decoded::Direct(address, observations))
                }
                Ok(gdl90::Message::UatReport { payload, .. }) => uat_downlink(payload, c),
                Ok(_) => None,
                Err(_) => {
                    c.gdl90_rejected.inc();
                    None
                }
            },
            FrameKind::ModeAc | FrameKind::UatUplink => None,
        }
    }

    /// Runs `rows` through the tracker; the fixes, identity changes and the addresses of the
    /// aircraft touched are appended.
    pub fn process(&mut self, rows: &[RawFrameRow], c: &IngestCounters, fixes: &mut Vec<FixRow>, identities: &mut Vec<IdentityRow>, touched: &mut Vec<u32>) {
        let (fixes_before, identities_before) = (fixes.len(), identities.len());
        for row in rows {
            let Some(decoded) = self.decode(row, c) else {
                continue;
            };
            let address = match &decoded {
                Decoded::ModeS(msg) => tracks::modes_address(msg),
                Decoded::Direct(address, _) => *address,
            };
            let before = self.identity(address);
            if self.table.get(address).is_none() {
                c.aircraft_seen.inc();
            }
            if let Decoded::ModeS(msg) = &decoded {
                match msg.acas_ra() {
                    Some(Ok(ra)) => {
                        c.acas_ra.inc();
                        self.acas.push(crate::records::AcasRaRow::new(row.rx_time, address & 0xff_ffff, msg.df, &ra));
                    }
                    Some(Err(_)) => c.acas_ra_invalid.inc(),
                    None => {}
                }
            }
            let t = self.clock.time_of(row.rx_time, row.device_ticks);
            let fix = match &decoded {
                Decoded::ModeS(msg) => self.table.update_modes(msg, t),
                Decoded::Direct(address, observations) => self.table.update_many(*address, t, observations),
            };
            let after = self.identity(address);
            let dbfs = frame_dbfs(row);
            if let Some(dbfs) = dbfs {
                if dbfs > -3.0 {
                    c.strong_signals.inc();
                }
                let power = 10f64.powf(dbfs / 10.0);
                c.signal_power_nano.add((power * 1e9) as u64);
                c.signal_frames.inc();
            }
            if after.is_some() {
                if let Some(dbfs) = dbfs {
                    self.signal.entry(address).or_default().push(10f64.powf(dbfs / 10.0));
                }
                if !touched.contains(&address) {
                    touched.push(address);
                }
            }
            let (non_icao, icao) = (address & NON_ICAO_FLAG != 0, address & 0xff_ffff);
            if let Some(fix) = fix {
                let aircraft = self.table.get(address);
                fixes.push(FixRow {
                    // Event time: when the bytes were read (what the store and the live loop key on).
                    time: row.rx_time,
                    address: icao,
                    non_icao,
                    lat: fix.lat,
                    lon: fix.lon,
                    alt_baro_ft: fix.alt_baro_ft,
                    alt_geom_ft: fix.alt_geom_ft,
                    gs_kt: fix.gs_kt.map(f64::from),
                    track_deg: fix.track_deg.map(f64::from),
                    vert_rate_fpm: aircraft.and_then(|a| a.baro_rate_fpm.or(a.geom_rate_fpm)),
                    on_ground: fix.on_ground,
                    source_kind: Some(row.kind),
                });
            }
            if let Some((callsign, category, squawk)) = after.filter(|a| Some(*a) != before) {
                identities.push(IdentityRow {
                    time: row.rx_time,
                    address: icao,
                    callsign: callsign.map(|c| String::from_utf8_lossy(&c).trim_end().to_string()),
                    category: category.map(|c| format!("{c:02X}")),
                    squawk: squawk.map(|q| format!("{q:04x}")),
                });
            }
            if t - self.last_eviction > 10.0 {
                self.table.evict_silent(t);
                self.last_eviction = t;
                let table = &self.table;
                self.signal.retain(|a, _| table.get(*a).is_some());
            }
        }
        c.publish_tracker(self.table.stats());
        c.fixes.add((fixes.len() - fixes_before) as u64);
        c.identities.add((identities.len() - identities_before) as u64);
        c.aircraft.set_u64(self.table.len() as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input_format::InputFormat;
    use crate::telemetry::Registry;
    use std::path::Path;
    use trajair_core::framing::{BeastFramer, Framer};

    fn counters() -> IngestCounters {
        IngestCounters::register(&Registry::new())
    }

    /// The first airborne position squitter of a KBTP capture alone: a position with the
    /// receiver configured (receiver-relative CPR), none without (global needs a pair).
    #[test]
    fn receiver_position_enables_a_fix_from_one_message() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/captures/7days1-test-139.beast");
        let data = std::fs::read(path).unwrap();
        let mut rows = Vec::new();
        BeastFramer::new().push_bytes(&data, &mut |f| rows.push(super::super::row(f, InputFormat::Beast, 1_800_000_000.0)));
        let first_position = rows
            .iter()
            .find(|r| {
                modes::decode(&r.bytes, &DecodeOptions::default())
                    .is_ok_and(|m| matches!(m.body, modes::Body::ExtendedSquitter { me: modes::es::Me::AirbornePosition { .. }, .. }))
            })
            .unwrap()
            .clone();
        let fixes_with = |receiver| {
            let mut stage = TrackStage::new(receiver, TrackerConfig::default().plausibility);
            let (mut fixes, mut ids, mut touched) = (Vec::new(), Vec::new(), Vec::new());
            stage.process(std::slice::from_ref(&first_position), &counters(), &mut fixes, &mut ids, &mut touched);
            fixes
        };
        assert!(fixes_with(None).is_empty());
        let kbtp = trajair_core::cpr::LatLon { lat: crate::live::KBTP_RECEIVER_LAT, lon: crate::live::KBTP_RECEIVER_LON };
        let fixes = fixes_with(Some(kbtp));
        assert_eq!(fixes.len(), 1);
        assert!((fixes[0].lat - kbtp.lat).abs() < 0.05 && (fixes[0].lon - kbtp.lon).abs() < 0.05, "{:?}", fixes[0]);
    }

    fn frame(hex: &str, t: f64, signal: Option<u8>) -> RawFrameRow {
        RawFrameRow {
            rx_time: t,
            format: InputFormat::Avr,
            kind: FrameKind::ModeSLong,
            device_ticks: None,
            signal,
            rssi: None,
            rs_errors: None,
            bytes: (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect(),
        }
    }

    /// An aircraft heard once and then silent past the eviction timeout counts as a
    /// single-message track (stats.json); one still being heard does not.
    #[test]
    fn silent_single_message_aircraft_are_counted_when_evicted() {
        // DF17 identification squitters (pyModeS' examples): 406B90 once, 4840D6 400 s later.
        let rows = vec![frame("8D406B902015A678D4D220AA4BDA", 1000.0, None), frame("8D4840D6202CC371C32CE0576098", 1400.0, None)];
        let c = counters();
        let mut stage = TrackStage::new(None, TrackerConfig::default().plausibility);
        let (mut fixes, mut ids, mut touched) = (Vec::new(), Vec::new(), Vec::new());
        stage.process(&rows, &c, &mut fixes, &mut ids, &mut touched);
        assert_eq!(c.aircraft_seen.get(), 2);
        assert_eq!(c.tracks_single_message.get(), 1);
        assert_eq!(c.aircraft.get(), 1.0, "406B90 evicted, 4840D6 kept");
    }

    /// The arrival clock spaces the frames of a delayed read by the receiver's counter, never
    /// later than the read, re-anchors on a counter that jumps or drifts, and leaves frames
    /// without a counter at their read time.
    #[test]
    fn arrival_clock_spaces_a_delayed_read_by_the_counter() {
        let tps = trajair_core::framing::TICKS_PER_SECOND;
        let mut c = ArrivalClock::default();
        assert_eq!(c.time_of(100.0, Some(1_000 * tps)), 100.0);
        // A read 3 s later holding frames 1, 2 and 3 s after the anchor.
        assert_eq!(c.time_of(103.0, Some(1_001 * tps)), 101.0);
        assert_eq!(c.time_of(103.0, Some(1_002 * tps)), 102.0);
        assert_eq!(c.time_of(103.0, Some(1_003 * tps)), 103.0);
        // A counter ahead of the read (the anchor had waited): the frame re-anchors.
        assert_eq!(c.time_of(104.0, Some(1_004 * tps + tps / 2)), 104.0);
        assert_eq!(c.time_of(105.0, Some(1_005 * tps + tps / 2)), 105.0);
        // A counter reset (or one far behind): re-anchored at the read time.
        assert_eq!(c.time_of(106.0, Some(5 * tps)), 106.0);
        assert_eq!(c.time_of(106.5, Some(5 * tps + tps / 4)), 106.25);
        assert_eq!(c.time_of(107.0, None), 107.0);
        c.reset();
        assert_eq!(c.time_of(108.0, Some(6 * tps)), 108.0);
    }

    /// rssi is the mean power of the last 8 frames in dBFS (readsb), not the mean of dB:
    /// frames at -10 and -30 dBFS give 10 log10((0.1 + 0.001) / 2) = -12.97 dBFS (the mean
    /// of dB would say -20), and after 8 more frames at -30 only those count.
    #[test]
    fn rssi_averages_power_over_the_last_eight_frames() {
        let byte = |dbfs: f64| (255.0 * 10f64.powf(dbfs / 20.0)).round() as u8;
        let id = "8D4840D6202CC371C32CE0576098";
        let mut stage = TrackStage::new(None, TrackerConfig::default().plausibility);
        let c = counters();
        let (mut fixes, mut ids, mut touched) = (Vec::new(), Vec::new(), Vec::new());
        let rows = vec![frame(id, 1.0, Some(byte(-10.0))), frame(id, 2.0, Some(byte(-30.0)))];
        stage.process(&rows, &c, &mut fixes, &mut ids, &mut touched);
        let dbfs = |b: u8| 20.0 * (f64::from(b) / 255.0).log10();
        let want = 10.0 * ((10f64.powf(dbfs(byte(-10.0)) / 10.0) + 10f64.powf(dbfs(byte(-30.0)) / 10.0)) / 2.0).log10();
        let got = stage.rssi(0x4840D6).unwrap();
        assert!((got - want).abs() < 1e-9 && (got + 12.97).abs() < 0.05, "{got} vs {want}");
        let rows: Vec<_> = (0..8).map(|k| frame(id, 3.0 + k as f64, Some(byte(-30.0)))).collect();
        stage.process(&rows, &c, &mut fixes, &mut ids, &mut touched);
        assert!((stage.rssi(0x4840D6).unwrap() - dbfs(byte(-30.0))).abs() < 1e-9);
    }
}
