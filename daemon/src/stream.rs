//! The messages the daemon's tasks pass each other, in the order data flows:
//! source -> [`InputEvent`] -> ingest -> [`LiveBatch`] (broadcast) -> predict loop, Beast
//! output; ingest, METAR and the predict loop -> [`StoreCommand`] -> the store's writer.
//!
//! Event time: every input event carries the stamp the source gave it when its bytes were
//! read (the `rx_time` the store keeps), stamps never decrease within a run, and each event
//! is a watermark: everything read before its stamp was sent before it. The live loop acts
//! on those stamps alone (see `predict`), never on when a message happened to arrive.
//!
//! Layer: data.
use std::sync::Arc;

use trajair_core::tracks;

use crate::records::{FixRow, IdentityRow, MetarRow, PredictionRow, RawFrameRow, ScoreRow};

/// What the source tells the ingest task, in the order it happened.
#[derive(Debug)]
pub enum InputEvent {
    /// A new connection: framer state starts afresh.
    Connected { connection: u64, rx_time: f64, source: String },
    /// Bytes read, stamped with the read time (UTC Unix seconds).
    Data { rx_time: f64, bytes: Vec<u8> },
    /// Nothing was read since the last event until `rx_time`: sent while the line is
    /// silent (or unplugged), so the predict loop's seconds close on event time.
    Watermark { rx_time: f64 },
    /// The connection ended (unplug, EOF, I/O error).
    Disconnected { connection: u64, rx_time: f64, reason: String },
}

impl InputEvent {
    /// The event's stamp: its watermark.
    pub fn rx_time(&self) -> f64 {
        match self {
            InputEvent::Connected { rx_time, .. }
            | InputEvent::Data { rx_time, .. }
            | InputEvent::Watermark { rx_time }
            | InputEvent::Disconnected { rx_time, .. } => *rx_time,
        }
    }
}

/// What one input event turned into, as broadcast to in-process consumers, in stream
/// order; also a watermark (see the module documentation).
#[derive(Debug, Clone)]
pub struct LiveBatch {
    /// When the ingest task had the bytes (for frame-to-prediction latency).
    pub arrived: std::time::Instant,
    /// The event's stamp (UTC Unix s): the frames' `rx_time`, or a silent line's watermark.
    pub watermark: f64,
    /// Whether these frames and fixes were sent to the store (inside the window). The
    /// predict loop uses recorded fixes only, so what it stores can be recomputed from the
    /// database (`trajaird eval --db`).
    pub recorded: bool,
    /// Increases each time recording starts afresh (daemon start, window open, the clock
    /// stepped back): the predict loop then starts from empty state, as `eval --db` does at
    /// the `stream_start` event the ingest task stores with it.
    pub epoch: u64,
    pub frames: Vec<RawFrameRow>,
    /// The fixes the tracker made of these frames, in order (also what the recorder stores).
    pub fixes: Vec<FixRow>,
    /// The ACAS RA reports these frames carried, in order.
    pub acas: Vec<crate::records::AcasRaRow>,
    /// The state, after this batch, of every aircraft these frames touched.
    pub aircraft: Vec<AircraftUpdate>,
    /// Predictions the receiver firmware sent (an `mcu` input), in host time.
    pub firmware_predictions: Vec<PredictionRow>,
}

pub type FrameBatch = Arc<LiveBatch>;

/// One aircraft as the tracker holds it, with its signal level.
#[derive(Debug, Clone, Copy)]
pub struct AircraftUpdate {
    pub state: tracks::Aircraft,
    /// dBFS: the mean power of its last 8 frames (readsb's `rssi`).
    pub rssi: Option<f64>,
}

/// What the tasks send the store's single writer.
#[derive(Debug)]
pub enum StoreCommand {
    Frames(Vec<RawFrameRow>),
    Fix(FixRow),
    Identity(IdentityRow),
    Metar(MetarRow),
    Event { time: f64, kind: String, detail: String },
    /// The site the daemon runs with (its description as JSON), from `since`.
    Site { since: f64, description: String },
    /// Predictions and live-accuracy scores of one predict tick.
    Predictions(Vec<PredictionRow>, Vec<ScoreRow>),
    /// ACAS RA reports seen (recorded inside the window only).
    AcasRa(Vec<crate::records::AcasRaRow>),
    /// Alerts opened, updated, closed or scored at one predict tick (each upserted whole).
    Alerts(Vec<crate::alerts::live::AlertRow>),
    /// Commit what is pending (sent about once a second).
    Tick,
    /// Commit, then `PRAGMA wal_checkpoint(TRUNCATE)` (sent at the end of each window).
    Checkpoint,
}
