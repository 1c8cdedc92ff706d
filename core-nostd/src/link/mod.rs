//! The firmware <-> host link (issue 16): typed messages between the receiver firmware
//! (`firmware/src/bin/receiver.rs`) and the daemon (`input.format = "mcu"`), one schema for
//! both ends. The wire format is specified in `docs/link.md`:
//!
//! ```text
//! frame   = 0x00, COBS(payload), 0x00
//! payload = version (1 byte, LINK_VERSION), postcard(message), CRC-32 (4 bytes, little endian)
//! ```
//!
//! * Messages are `serde` types encoded with `postcard` 1.x (its wire format: varint
//!   integers, zigzag for signed, f32/f64 as little-endian IEEE 754, enums by variant
//!   index, sequences length-prefixed, arrays without length). No heap: bounded
//!   `heapless` vectors and strings.
//! * The CRC is CRC-32/ISO-HDLC (IEEE 802.3: polynomial 0x04C11DB7, reflected 0xEDB88320,
//!   init and final XOR 0xFFFFFFFF; [`crate::model::crc32`]) over version and message bytes.
//!   CRC-32 rather than CRC-16: frames reach 1.5 KB, noise makes many candidate frames
//!   (each delimiter in noise ends one), and a 16-bit check would let one in 65,536 of the
//!   random ones through; 32 bits cost two bytes more per frame.
//! * COBS (`cobs.rs`) removes every 0x00 from the payload; each frame is sent between two
//!   0x00 delimiters, so noise between frames forms its own (rejected) candidate and never
//!   damages the next frame. Empty candidates (two delimiters in a row) are skipped.
//! * Version rule: the first payload byte is [`LINK_VERSION`]. postcard is not
//!   self-describing, so any change to any message (a field added, removed, reordered or
//!   retyped, a variant added anywhere) bumps it; a receiver counts a frame of another
//!   version as a version mismatch and drops it undecoded.
//!
//! Time on the link: the firmware has no wall clock. Its *event clock* is the Beast 12 MHz
//! counter of the frames it reads ([`crate::framing::TICKS_PER_SECOND`]); every time below
//! called `*_ticks` is in it. `uptime_ms` is the firmware's own monotonic clock since boot.
mod cobs;
mod decoder;
mod txqueue;

pub use cobs::{decode as cobs_decode, decode_in_place as cobs_decode_in_place, encode as cobs_encode, max_encoded_len as cobs_max_encoded_len, CobsError};
pub use decoder::{LinkDecoder, LinkStats};
pub use txqueue::{TxQueue, TxStats};

use heapless::{String, Vec};
use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::framing::{FrameKind, UAT_UPLINK_LEN};
use crate::protocol::PREDICTED_POINTS;
use crate::tracks::FixSource;

/// The link's format version (payload byte 0).
pub const LINK_VERSION: u8 = 2;
/// Frame delimiter.
pub const DELIMITER: u8 = 0x00;
/// Largest raw frame carried ([`UAT_UPLINK_LEN`], the longest frame any framer yields).
pub const MAX_RAW_FRAME: usize = UAT_UPLINK_LEN;
/// Latent samples a [`Prediction`] carries at most (the paper's best-of-5).
pub const MAX_SAMPLES: usize = 5;
/// Longest model name in [`Boot`].
pub const MAX_NAME: usize = 32;
/// Largest payload (version + message + CRC): the longest message, a [`Prediction`] of 5
/// samples (1,496 bytes at most), with margin.
pub const MAX_PAYLOAD: usize = 1536;
/// Largest frame on the wire: both delimiters and the COBS encoding of a full payload.
pub const MAX_FRAME: usize = cobs::max_encoded_len(MAX_PAYLOAD) + 2;

/// Why a frame could not be built or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkError {
    /// The COBS block is malformed (a code byte runs past the end).
    Cobs(CobsError),
    /// Fewer bytes than a version byte and a CRC.
    Runt { len: usize },
    /// More bytes between two delimiters than [`MAX_FRAME`] allows.
    Oversize,
    /// The CRC-32 does not match.
    Crc { stored: u32, computed: u32 },
    /// A payload of another link version.
    Version { found: u8 },
    /// The CRC was good but the bytes are not a message of this schema (or leave bytes over).
    Decode,
    /// The message does not fit [`MAX_PAYLOAD`] or the output buffer (encoding).
    TooLong,
}

impl core::fmt::Display for LinkError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LinkError::Cobs(e) => write!(f, "COBS error: {e:?}"),
            LinkError::Runt { len } => write!(f, "frame of {len} bytes, shorter than version + CRC"),
            LinkError::Oversize => write!(f, "frame longer than {MAX_FRAME} bytes"),
            LinkError::Crc { stored, computed } => write!(f, "CRC-32 mismatch: stored {stored:08x}, computed {computed:08x}"),
            LinkError::Version { found } => write!(f, "link version {found}, expected {LINK_VERSION}"),
            LinkError::Decode => write!(f, "payload is not a message of link version {LINK_VERSION}"),
            LinkError::TooLong => write!(f, "message longer than the {MAX_PAYLOAD}-byte payload limit"),
        }
    }
}

/// The kind of a raw frame, as sent (its own enum so the wire cannot change when
/// [`FrameKind`] does).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RawKind {
    ModeAc,
    ModeSShort,
    ModeSLong,
    UatDownlink,
    UatUplink,
    Gdl90,
}

impl From<FrameKind> for RawKind {
    fn from(k: FrameKind) -> Self {
        match k {
            FrameKind::ModeAc => RawKind::ModeAc,
            FrameKind::ModeSShort => RawKind::ModeSShort,
            FrameKind::ModeSLong => RawKind::ModeSLong,
            FrameKind::UatDownlink => RawKind::UatDownlink,
            FrameKind::UatUplink => RawKind::UatUplink,
            FrameKind::Gdl90 => RawKind::Gdl90,
        }
    }
}

impl From<RawKind> for FrameKind {
    fn from(k: RawKind) -> Self {
        match k {
            RawKind::ModeAc => FrameKind::ModeAc,
            RawKind::ModeSShort => FrameKind::ModeSShort,
            RawKind::ModeSLong => FrameKind::ModeSLong,
            RawKind::UatDownlink => FrameKind::UatDownlink,
            RawKind::UatUplink => FrameKind::UatUplink,
            RawKind::Gdl90 => FrameKind::Gdl90,
        }
    }
}

/// How a fix's position was obtained ([`FixSource`] on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PositionSource {
    GlobalCpr,
    LocalAircraft,
    LocalReceiver,
    Direct,
}

impl From<FixSource> for PositionSource {
    fn from(s: FixSource) -> Self {
        match s {
            FixSource::GlobalCpr => PositionSource::GlobalCpr,
            FixSource::LocalAircraft => PositionSource::LocalAircraft,
            FixSource::LocalReceiver => PositionSource::LocalReceiver,
            FixSource::Direct => PositionSource::Direct,
        }
    }
}

impl From<PositionSource> for FixSource {
    fn from(s: PositionSource) -> Self {
        match s {
            PositionSource::GlobalCpr => FixSource::GlobalCpr,
            PositionSource::LocalAircraft => FixSource::LocalAircraft,
            PositionSource::LocalReceiver => FixSource::LocalReceiver,
            PositionSource::Direct => FixSource::Direct,
        }
    }
}

/// Freshness of the wind a prediction used (the host's METAR, sent by [`HostMessage::Wind`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum WindFreshness {
    Fresh,
    Stale,
    /// No wind from the host: the model got calm (0, 0), as the daemon does without a METAR.
    Missing,
}

/// Sent once after boot (and again on [`HostMessage::Hello`]): who is talking.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Boot {
    /// Firmware crate version, major/minor/patch.
    pub firmware_version: [u8; 3],
    /// Name of the compiled-in model (e.g. `models/m4-all.tjq8`).
    pub model_name: String<MAX_NAME>,
    /// CRC-32 of the model file, the model id on the link ([`Prediction::model_crc`]).
    pub model_crc: u32,
    /// Best-of-N the firmware runs.
    pub samples: u8,
    /// Base seed of the latent draws (the daemon's `seed`).
    pub seed: u64,
}

/// One frame as read from the receiver (so the host records every frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawFrame {
    /// Firmware uptime when the frame was complete.
    pub rx_uptime_ms: u64,
    pub kind: RawKind,
    /// The receiver's 12 MHz counter, as sent in the frame.
    pub mlat_ticks: Option<u64>,
    pub signal: Option<u8>,
    pub data: Vec<u8, MAX_RAW_FRAME>,
}

/// One accepted position from the firmware's tracker (`tracks::Fix`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fix {
    /// Event clock of the message that produced it.
    pub time_ticks: u64,
    /// 24-bit address, with [`crate::tracks::NON_ICAO_FLAG`] for non-ICAO addresses.
    pub address: u32,
    pub lat: f64,
    pub lon: f64,
    pub alt_baro_ft: Option<i32>,
    pub alt_geom_ft: Option<i32>,
    pub on_ground: bool,
    pub gs_kt: Option<f32>,
    pub track_deg: Option<f32>,
    pub source: PositionSource,
    pub kind: RawKind,
}

/// What the tracker knows about one aircraft (`tracks::Aircraft`), sent once a second for
/// each aircraft heard in that second.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AircraftState {
    pub address: u32,
    pub first_seen_ticks: u64,
    pub last_seen_ticks: u64,
    pub messages: u32,
    pub callsign: Option<[u8; 8]>,
    pub category: Option<u8>,
    /// Mode A code, one octal digit per nibble.
    pub squawk: Option<u16>,
    pub alt_baro_ft: Option<i32>,
    pub alt_geom_ft: Option<i32>,
    pub gs_kt: Option<f32>,
    pub track_deg: Option<f32>,
    pub baro_rate_fpm: Option<i32>,
    pub geom_rate_fpm: Option<i32>,
    pub on_ground: bool,
    /// Last position (lat, lon) and its event-clock time.
    pub position: Option<(f64, f64, u64)>,
}

impl Fix {
    /// The tracker's fix as sent: `time_ticks` is the event clock of the frame of `kind`
    /// that produced it.
    pub fn from_track(fix: &crate::tracks::Fix, time_ticks: u64, kind: FrameKind) -> Self {
        Fix {
            time_ticks,
            address: fix.address,
            lat: fix.lat,
            lon: fix.lon,
            alt_baro_ft: fix.alt_baro_ft,
            alt_geom_ft: fix.alt_geom_ft,
            on_ground: fix.on_ground,
            gs_kt: fix.gs_kt,
            track_deg: fix.track_deg,
            source: fix.source.into(),
            kind: kind.into(),
        }
    }
}

impl AircraftState {
    /// The tracker's aircraft as sent: its event-clock seconds become 12 MHz ticks (the
    /// clock of the raw frames), the tracker's internal CPR and reliability state stays.
    pub fn from_track(a: &crate::tracks::Aircraft) -> Self {
        let to_ticks = |s: f64| (s * crate::framing::TICKS_PER_SECOND as f64) as u64;
        AircraftState {
            address: a.address,
            first_seen_ticks: to_ticks(a.first_seen_s),
            last_seen_ticks: to_ticks(a.last_seen_s),
            messages: a.messages,
            callsign: a.callsign,
            category: a.category,
            squawk: a.squawk,
            alt_baro_ft: a.alt_baro_ft,
            alt_geom_ft: a.alt_geom_ft,
            gs_kt: a.gs_kt,
            track_deg: a.track_deg,
            baro_rate_fpm: a.baro_rate_fpm,
            geom_rate_fpm: a.geom_rate_fpm,
            on_ground: a.on_ground,
            position: a.position.map(|(p, t)| (p.lat, p.lon, to_ticks(t))),
        }
    }
}

/// Twelve predicted (x, y, z) km points (+10 s ... +120 s) in the runway frame.
pub type Points12 = [[f64; 3]; PREDICTED_POINTS];

/// One aircraft's prediction from one scene (the daemon's `PredictionRow`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// The window's last second (event clock, whole seconds).
    pub t0_s: i64,
    pub address: u32,
    /// Aircraft in the scene, and this one's index in it (address order).
    pub scene_agents: u8,
    pub agent_index: u8,
    /// CRC-32 of the model file ([`Boot::model_crc`]).
    pub model_crc: u32,
    /// The scene's latent seed (`seed + t0 + (chunk << 40)`, as the daemon's).
    pub seed: u64,
    /// Runway-frame wind fed to the model (m/s).
    pub wind: [f64; 2],
    pub wind_freshness: WindFreshness,
    /// `[sample]` twelve points each.
    pub samples: Vec<Points12, MAX_SAMPLES>,
}

/// The firmware's counters (all since boot, wrapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Stats {
    pub uptime_ms: u64,
    /// Bytes read on the receiver input, and those the UART lost (overrun).
    pub input_bytes: u64,
    pub input_overruns: u32,
    /// Frames by kind ([`FrameKind::ALL`] order), framer resyncs and garbage bytes.
    pub frames: [u32; 6],
    pub framer_resyncs: u32,
    pub garbage_bytes: u32,
    pub modes_decoded: u32,
    pub modes_rejected: u32,
    pub fixes: u32,
    /// Aircraft in the table now; evicted when it was full.
    pub aircraft: u16,
    pub aircraft_table_full: u32,
    /// Scenes run and per-aircraft predictions sent; scenes the model failed on.
    pub scenes: u32,
    pub predictions: u32,
    pub prediction_failures: u32,
    /// Windows not predicted because more aircraft were ready than the firmware predicts.
    pub windows_skipped: u32,
    /// Event clock steps back (a receiver reset): state restarted.
    pub clock_resets: u32,
    /// Link messages sent, and dropped (oldest first) because the send queue was full.
    pub link_sent: u32,
    pub link_dropped: u32,
    /// What the firmware's own link decoder saw from the host.
    pub host_frames_ok: u32,
    pub host_frames_bad: u32,
}

/// Once a second: the firmware is alive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Heartbeat {
    pub uptime_ms: u64,
    /// Heartbeats since boot (0 first): a lower one than before means the firmware restarted.
    pub sequence: u32,
    /// The event clock's last value (None before the first timestamped frame).
    pub event_ticks: Option<u64>,
}

/// Firmware -> host. (A prediction makes it 1.5 KB; with no heap there is nothing to box it
/// in, and the firmware builds one message at a time.)
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum FirmwareMessage {
    Boot(Boot),
    RawFrame(RawFrame),
    Fix(Fix),
    Aircraft(AircraftState),
    Prediction(Prediction),
    Stats(Stats),
    Heartbeat(Heartbeat),
}

/// Host -> firmware.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum HostMessage {
    /// Asks for a [`Boot`] message again (the host started or lost sync).
    Hello,
    /// The wind for the next predictions, in the runway frame (m/s), from the host's METAR.
    Wind { x_mps: f64, y_mps: f64, freshness: WindFreshness },
    /// Flow control: `paused` while the host cannot take more (it stopped reading), as
    /// RTS/CTS would say on a wired line. The firmware sends nothing meanwhile; its send
    /// queue fills and drops the oldest frames (counted). Added in link version 2.
    Flow { paused: bool },
}

/// Encodes `msg` as one frame (`0x00, COBS(version, postcard, CRC-32), 0x00`) into `out`,
/// returning the frame's length.
pub fn encode<M: Serialize>(msg: &M, out: &mut [u8]) -> Result<usize, LinkError> {
    let mut payload = [0u8; MAX_PAYLOAD];
    payload[0] = LINK_VERSION;
    let body = postcard::to_slice(msg, &mut payload[1..MAX_PAYLOAD - 4]).map_err(|_| LinkError::TooLong)?.len();
    let end = 1 + body;
    let crc = crate::model::crc32(&payload[..end]);
    payload[end..end + 4].copy_from_slice(&crc.to_le_bytes());
    let n = end + 4;
    if out.len() < cobs::max_encoded_len(n) + 2 {
        return Err(LinkError::TooLong);
    }
    out[0] = DELIMITER;
    let k = cobs::encode(&payload[..n], &mut out[1..]).map_err(|_| LinkError::TooLong)?;
    out[1 + k] = DELIMITER;
    Ok(k + 2)
}

/// Checks and decodes one payload (a COBS-decoded frame): length, CRC, version, message,
/// in that order, so a damaged frame is a CRC reject whatever its version byte became.
pub fn decode_payload<M: DeserializeOwned>(payload: &[u8]) -> Result<M, LinkError> {
    if payload.len() < 5 {
        return Err(LinkError::Runt { len: payload.len() });
    }
    let (body, tail) = payload.split_at(payload.len() - 4);
    let stored = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = crate::model::crc32(body);
    if stored != computed {
        return Err(LinkError::Crc { stored, computed });
    }
    if body[0] != LINK_VERSION {
        return Err(LinkError::Version { found: body[0] });
    }
    match postcard::take_from_bytes::<M>(&body[1..]) {
        Ok((msg, [])) => Ok(msg),
        _ => Err(LinkError::Decode),
    }
}
