//! The rows the daemon records and serves, as plain data: frames, fixes, identities, METAR,
//! predictions and their scores, with the units and conventions of the recorder's schema
//! (`store::schema`: UTC Unix seconds, 24-bit addresses, `FrameKind` codes).
//!
//! Layer: data. Nothing here does I/O; every service above reads and writes these.
use trajair_core::framing::FrameKind;
use trajair_core::tracks::NON_ICAO_FLAG;

pub use crate::input_format::InputFormat;
pub use trajair_core::protocol::Track12;

/// One frame as recorded.
#[derive(Clone, Debug, PartialEq)]
pub struct RawFrameRow {
    /// When its bytes were read from the line (event time; UTC Unix seconds).
    pub rx_time: f64,
    pub format: InputFormat,
    pub kind: FrameKind,
    pub device_ticks: Option<u64>,
    pub signal: Option<u8>,
    pub rssi: Option<f32>,
    pub rs_errors: Option<u8>,
    pub bytes: Vec<u8>,
}

/// One decoded position fix.
#[derive(Clone, Debug, PartialEq)]
pub struct FixRow {
    pub time: f64,
    pub address: u32,
    pub non_icao: bool,
    pub lat: f64,
    pub lon: f64,
    pub alt_baro_ft: Option<i32>,
    pub alt_geom_ft: Option<i32>,
    pub gs_kt: Option<f64>,
    pub track_deg: Option<f64>,
    pub vert_rate_fpm: Option<i32>,
    pub on_ground: bool,
    pub source_kind: Option<FrameKind>,
}

impl FixRow {
    /// The tracker's address: 24 bits, with [`NON_ICAO_FLAG`] for non-ICAO addresses.
    pub fn tracker_address(&self) -> u32 {
        if self.non_icao {
            self.address | NON_ICAO_FLAG
        } else {
            self.address
        }
    }
}

/// One identity report.
#[derive(Clone, Debug, PartialEq)]
pub struct IdentityRow {
    pub time: f64,
    pub address: u32,
    pub callsign: Option<String>,
    pub category: Option<String>,
    pub squawk: Option<String>,
}

/// One ACAS resolution advisory report seen (ES type 28 subtype 2, DF16 MV or DF20/21 MB
/// with BDS 3,0), as stored in `acas_ra` and served on `/api/acas`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AcasRaRow {
    /// When the frame was read, UTC Unix s.
    pub time: f64,
    /// The reporting aircraft (24 bits).
    pub address: u32,
    /// The downlink format that carried it (16, 17, 18, 20 or 21).
    pub df: u8,
    /// ARA (14 bits), RAC (4 bits), RA terminated, multiple threat encounter, TTI, raw.
    pub ara: u16,
    pub rac: u8,
    pub rat: bool,
    pub mte: bool,
    pub tti: u8,
    /// `none`, `single` or `multiple_threats` (ARA bit 9 and MTE).
    pub advisory: &'static str,
    /// The ARA and RAC bits set, by their (pyModeS) names, comma-separated.
    pub active: String,
    /// The threat: its address (TTI 1), or altitude, range and bearing (TTI 2).
    pub threat_address: Option<u32>,
    pub threat_altitude_ft: Option<i32>,
    pub threat_range_nm: Option<f32>,
    pub threat_bearing_deg: Option<f32>,
}

impl AcasRaRow {
    pub fn new(time: f64, address: u32, df: u8, ra: &trajair_core::modes::commb::AcasRa) -> Self {
        use trajair_core::modes::commb::{Advisory, Threat};
        let (advisory, bits): (&'static str, Vec<(&'static str, bool)>) = match ra.advisory() {
            Advisory::None => ("none", Vec::new()),
            Advisory::Single(r) => ("single", r.flags().to_vec()),
            Advisory::MultipleThreats(r) => ("multiple_threats", r.flags().to_vec()),
        };
        let active = bits.iter().chain(ra.rac.flags().iter()).filter(|(_, on)| *on).map(|(n, _)| *n).collect::<Vec<_>>().join(",");
        let (mut threat_address, mut threat_altitude_ft, mut threat_range_nm, mut threat_bearing_deg) = (None, None, None, None);
        match ra.threat {
            Threat::None => {}
            Threat::Address(a) => threat_address = Some(a),
            Threat::Position { altitude_ft, range, bearing, .. } => {
                threat_altitude_ft = altitude_ft;
                threat_range_nm = range.nm();
                threat_bearing_deg = bearing.deg();
            }
        }
        AcasRaRow { time, address, df, ara: ra.ara.0, rac: ra.rac.0, rat: ra.rat, mte: ra.mte, tti: ra.tti, advisory, active, threat_address, threat_altitude_ft, threat_range_nm, threat_bearing_deg }
    }
}

/// One fetched METAR, parsed or not.
#[derive(Clone, Debug, PartialEq)]
pub struct MetarRow {
    pub fetch_time: f64,
    pub station: String,
    pub raw: String,
    pub parse_error: Option<String>,
    pub obs_time: Option<f64>,
    pub wind_dir_deg: Option<i32>,
    pub wind_speed_kt: Option<i32>,
    pub wind_gust_kt: Option<i32>,
    pub wind_variable: bool,
}

/// Freshness of the wind a prediction used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WindStatus {
    /// From a METAR younger than the staleness limit.
    Fresh,
    /// From a METAR older than the limit (still used: it is the best there is).
    Stale,
    /// No usable METAR: the model gets calm (0, 0), which is what TrajAir's preprocessing
    /// also fed the network when no report could be parsed (trajairnet.md 2.3).
    Missing,
}

impl WindStatus {
    /// The name stored in `predictions.wind_status`.
    pub fn name(self) -> &'static str {
        match self {
            WindStatus::Fresh => "fresh",
            WindStatus::Stale => "stale",
            WindStatus::Missing => "missing",
        }
    }
}

/// A prediction row for the store (one per aircraft per scene).
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionRow {
    pub t0: f64,
    pub address: u32,
    pub scene_agents: usize,
    pub model_id: String,
    pub seed: u64,
    pub samples: usize,
    pub wind: [f64; 2],
    pub wind_status: WindStatus,
    pub wind_age_s: Option<f64>,
    /// `[sample][point]` (x, y, z) km.
    pub points: Vec<Track12>,
}

/// A live-accuracy row: one scored scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreRow {
    pub t0: f64,
    pub model_id: String,
    pub seed: u64,
    pub agents: usize,
    pub agents_scored: usize,
    pub ade_km: f64,
    pub fde_km: f64,
}
