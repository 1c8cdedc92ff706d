//! The live state the pipeline publishes and the servers read.
//!
//! Two halves, for two kinds of data:
//! - [`Snapshot`]: everything that is "the picture now" (aircraft, their 1 Hz tracks, the
//!   latest predictions, the wind, live accuracy). The predict loop builds a new one each
//!   second and publishes it through a `tokio::sync::watch` of `Arc<Snapshot>`; HTTP
//!   handlers and the SSE stream clone the `Arc`, so a slow reader never holds up the
//!   pipeline and never sees a half-updated picture.
//! - [`Health`]: whether the box is doing its job (store not full, input alive), read from
//!   the components' own counters through a [`HealthSource`].
//!
//! Counters are not here: `telemetry` has the one registry.
//!
//! Field names of [`AircraftState`] follow readsb/dump1090-fa's `aircraft.json`
//! (shared/docs/reference/daemon.md section 1.1), units included: feet, knots, degrees,
//! ft/min, dBFS.
use serde::Serialize;
use std::sync::Arc;
use tokio::sync::watch;

pub use crate::records::WindStatus;

/// Receiver site: the KBTP ADS-B receiver ("setup location" of the TrajAir recorder,
/// trajairnet.md section 2.4).
pub const KBTP_RECEIVER_LAT: f64 = 40.777888;
pub const KBTP_RECEIVER_LON: f64 = -79.949864;

/// Barometric altitude in readsb's convention: a number of feet, or the string "ground".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AltBaro {
    Feet(i32),
    Ground,
}

impl Serialize for AltBaro {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AltBaro::Feet(ft) => s.serialize_i32(*ft),
            AltBaro::Ground => s.serialize_str("ground"),
        }
    }
}

/// One aircraft as the tracker last knew it. Times are Unix seconds so `seen`/`seen_pos`
/// can be computed against the snapshot's own `now`.
#[derive(Debug, Clone, Serialize)]
pub struct AircraftState {
    /// ICAO 24-bit address (or a non-ICAO address, then `non_icao` is set).
    pub address: u32,
    pub non_icao: bool,
    /// readsb `type`: `adsb_icao`, `adsb_other`, `tisb_icao`, ...
    pub source_type: &'static str,
    pub flight: Option<String>,
    pub squawk: Option<String>,
    pub category: Option<String>,
    pub alt_baro: Option<AltBaro>,
    pub alt_geom: Option<i32>,
    pub gs: Option<f64>,
    pub track: Option<f64>,
    pub baro_rate: Option<i32>,
    pub geom_rate: Option<i32>,
    pub lat: Option<f64>,
    pub lon: Option<f64>,
    pub last_seen_unix: f64,
    pub last_pos_unix: Option<f64>,
    pub messages: u64,
    pub rssi: Option<f64>,
    /// Position in the TrajAir runway frame (km) where a position is known.
    pub runway_km: Option<[f64; 3]>,
}

impl AircraftState {
    /// readsb's `hex`: six lower-case hex digits, `~` first for a non-ICAO address.
    pub fn hex(&self) -> String {
        if self.non_icao {
            format!("~{:06x}", self.address & 0xFF_FFFF)
        } else {
            format!("{:06x}", self.address & 0xFF_FFFF)
        }
    }
}

/// A 1 Hz point of an aircraft's observed track in the runway frame.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct TrackPoint {
    pub t: f64,
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct AircraftTrack {
    pub hex: String,
    pub points: Vec<TrackPoint>,
}

/// The wind as the model sees it (runway frame, m/s, air-mass velocity; trajairnet.md 2.4).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WindState {
    pub status: WindStatus,
    pub x_mps: f64,
    pub y_mps: f64,
    /// Direction the wind blows from (deg true) and speed (kt) as reported.
    pub from_deg: Option<f64>,
    pub speed_kt: Option<f64>,
    pub observed_unix: Option<f64>,
    pub age_s: Option<f64>,
    pub raw: Option<String>,
}

impl WindState {
    pub fn missing() -> Self {
        WindState {
            status: WindStatus::Missing,
            x_mps: 0.0,
            y_mps: 0.0,
            from_deg: None,
            speed_kt: None,
            observed_unix: None,
            age_s: None,
            raw: None,
        }
    }
}

/// One predicted point: +10 s ... +120 s after the last observation.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct PredictedPoint {
    pub dt_s: u32,
    pub lat: f64,
    pub lon: f64,
    pub alt_ft: f64,
    pub x_km: f64,
    pub y_km: f64,
    pub z_km: f64,
}

/// The latest best-of-N prediction for one aircraft.
#[derive(Debug, Clone, Serialize)]
pub struct AircraftPrediction {
    pub hex: String,
    /// Time of the last observed point (the window's t), Unix seconds.
    pub t0: f64,
    pub model_id: String,
    pub seed: u64,
    pub wind: WindState,
    /// N samples, each 12 points.
    pub samples: Vec<Vec<PredictedPoint>>,
}

/// Best-of-N ADE/FDE (km, 3-D, paper metric) over the windows scored in one period.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AccuracyBucket {
    /// Start of the hour/day (Unix seconds, UTC boundaries).
    pub start: i64,
    pub windows: u64,
    pub ade_km: f64,
    pub fde_km: f64,
}

#[derive(Debug, Clone, Serialize, Default, PartialEq)]
pub struct AccuracyReport {
    /// Most recent last, at most 48 hours and 14 days.
    pub hourly: Vec<AccuracyBucket>,
    pub daily: Vec<AccuracyBucket>,
    pub total_windows: u64,
    pub pending: u64,
}

/// Whether the box is doing its job, for `/healthz`, `/metrics` and the page's banner.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct Health {
    /// True when something a site must fix is wrong (the reasons say what).
    pub degraded: bool,
    pub reasons: Vec<String>,
    /// The store refuses rows: the disk (or `store.max_bytes`) is full.
    pub disk_full: bool,
    /// Seconds since the input last delivered a byte (None: never yet).
    pub input_silent_s: Option<f64>,
    /// No byte from the input for longer than the configured limit.
    pub input_lost: bool,
}

impl Health {
    /// `last_read_unix`: the last time the input delivered bytes (None: never); `started`:
    /// when the daemon started (an input silent since then counts from there).
    pub fn assess(now: f64, started: f64, last_read_unix: Option<f64>, connected: bool, disk_full: bool, lost_after_s: f64) -> Health {
        let silent = now - last_read_unix.unwrap_or(started);
        let input_lost = silent > lost_after_s;
        let mut reasons = Vec::new();
        if disk_full {
            reasons.push("store full: new rows are being dropped (free disk space or raise store.max_bytes)".to_string());
        }
        if input_lost {
            reasons.push(format!(
                "input lost: no byte for {silent:.0} s ({}; limit input.lost_after_s = {lost_after_s:.0})",
                if connected { "connected but silent" } else { "not connected" }
            ));
        }
        Health { degraded: !reasons.is_empty(), reasons, disk_full, input_silent_s: last_read_unix.map(|t| (now - t).max(0.0)), input_lost }
    }
}

/// Where the HTTP server and the predict loop read the box's health from (implemented by the
/// task wiring, which owns the input and store counters).
pub trait HealthSource: Send + Sync {
    /// The health now (on the daemon's clock).
    fn health(&self) -> Health;
}

/// The whole live picture, rebuilt and published once a second.
#[derive(Debug, Clone, Serialize)]
pub struct Snapshot {
    /// Unix seconds at which the snapshot was built.
    pub now: f64,
    /// Sequence number, +1 per publish (lets a client see it is live).
    pub seq: u64,
    pub messages: u64,
    pub model_id: String,
    pub samples_per_prediction: usize,
    pub aircraft: Vec<AircraftState>,
    pub tracks: Vec<AircraftTrack>,
    pub predictions: Vec<AircraftPrediction>,
    pub wind: WindState,
    pub accuracy: AccuracyReport,
    /// Aircraft older than this (s) are shown as stale by the page.
    pub stale_after_s: f64,
    /// Disk and input state at this snapshot (the page's banner).
    pub health: Health,
    /// Conflict alerts up now, in pair order (`/api/alerts`, the page).
    pub alerts: Vec<ActiveAlert>,
    /// ACAS RA reports of the last 10 minutes, oldest first (`/api/acas`).
    pub acas: Vec<crate::records::AcasRaRow>,
    /// The scored alerts per hour and day (`/api/alerts`).
    pub alert_scores: crate::alerts::live::ScoreReport,
}

/// An alert up now: the stored row with the pair's addresses as readsb writes them.
#[derive(Debug, Clone, Serialize)]
pub struct ActiveAlert {
    pub hex_a: String,
    pub hex_b: String,
    #[serde(flatten)]
    pub alert: crate::alerts::live::AlertRow,
}

impl Snapshot {
    pub fn empty(now: f64) -> Self {
        Snapshot {
            now,
            seq: 0,
            messages: 0,
            model_id: String::new(),
            samples_per_prediction: 0,
            aircraft: Vec::new(),
            tracks: Vec::new(),
            predictions: Vec::new(),
            wind: WindState::missing(),
            accuracy: AccuracyReport::default(),
            stale_after_s: 15.0,
            health: Health::default(),
            alerts: Vec::new(),
            acas: Vec::new(),
            alert_scores: Default::default(),
        }
    }
}

/// Publishing end, owned by the predict loop.
pub struct Publisher {
    tx: watch::Sender<Arc<Snapshot>>,
}

/// Reading end, cloned into every server.
pub type Subscriber = watch::Receiver<Arc<Snapshot>>;

pub fn channel(now: f64) -> (Publisher, Subscriber) {
    let (tx, rx) = watch::channel(Arc::new(Snapshot::empty(now)));
    (Publisher { tx }, rx)
}

impl Publisher {
    /// Replaces the shared snapshot; never blocks, even with no reader left.
    pub fn publish(&self, snapshot: Snapshot) {
        self.tx.send_replace(Arc::new(snapshot));
    }

    #[cfg(test)]
    pub fn latest(&self) -> Arc<Snapshot> {
        self.tx.borrow().clone()
    }
}

/// Unix time now, in seconds.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn health_is_degraded_by_a_full_store_or_a_silent_input_and_says_why() {
        let ok = Health::assess(1000.0, 0.0, Some(995.0), true, false, 60.0);
        assert!(!ok.degraded && ok.reasons.is_empty());
        assert_eq!(ok.input_silent_s, Some(5.0));
        let full = Health::assess(1000.0, 0.0, Some(999.0), true, true, 60.0);
        assert!(full.degraded && full.disk_full && full.reasons[0].contains("store full"));
        let lost = Health::assess(1000.0, 0.0, Some(900.0), false, false, 60.0);
        assert!(lost.degraded && lost.input_lost && lost.reasons[0].contains("not connected"), "{lost:?}");
        // Never a byte: counted from the start of the daemon.
        assert!(!Health::assess(30.0, 0.0, None, false, false, 60.0).degraded);
        assert!(Health::assess(61.0, 0.0, None, false, false, 60.0).input_lost);
    }

    #[test]
    fn hex_follows_readsb() {
        let mut a = test_aircraft(0xA1279F);
        assert_eq!(a.hex(), "a1279f");
        a.non_icao = true;
        assert_eq!(a.hex(), "~a1279f");
    }

    #[test]
    fn publish_replaces_what_subscribers_see() {
        let (p, rx) = channel(1.0);
        let mut s = Snapshot::empty(2.0);
        s.seq = 9;
        p.publish(s);
        assert_eq!(rx.borrow().seq, 9);
    }

    pub(crate) fn test_aircraft(address: u32) -> AircraftState {
        AircraftState {
            address,
            non_icao: false,
            source_type: "adsb_icao",
            flight: None,
            squawk: None,
            category: None,
            alt_baro: None,
            alt_geom: None,
            gs: None,
            track: None,
            baro_rate: None,
            geom_rate: None,
            lat: None,
            lon: None,
            last_seen_unix: 0.0,
            last_pos_unix: None,
            messages: 0,
            rssi: None,
            runway_km: None,
        }
    }
}
