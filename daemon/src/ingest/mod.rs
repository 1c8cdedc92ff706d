//! The ingest task: the one owner of framing and tracking. It takes the source's
//! [`InputEvent`]s in order, frames the bytes (the configured format, or one auto-detected
//! from the first bytes: `input_format::FormatDetector`), runs the frames through the
//! tracker ([`track_stage`]), sends what is recorded to the store, and broadcasts every
//! event, recorded or not, as a [`LiveBatch`] with its watermark (event time) to the predict
//! loop and the Beast output.
//!
//! Recording: an event is recorded while `recording` is set (the collection window). Each
//! start of recording, and a clock that went back, opens a new epoch: a `stream_start` event
//! is stored at that event's time, so `trajaird eval --db` knows where the live loop started
//! from empty state.
//!
//! Layer: service.
pub mod counters;
pub mod mcu;
pub mod track_stage;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use tokio::sync::{broadcast, mpsc};
use trajair_core::framing::{Frame, Framer, FramerStats};

pub use counters::IngestCounters;
use track_stage::TrackStage;

use crate::input_format::{FormatDetector, InputFormat, McuFramer, McuInbox};
use crate::records::RawFrameRow;
use crate::stream::{AircraftUpdate, FrameBatch, InputEvent, LiveBatch, StoreCommand};

/// Bytes kept while no format is recognised; past it the oldest reads are dropped (counted).
const DETECT_MAX_BYTES: usize = 64 * 1024;

fn add_stats(total: &mut FramerStats, s: &FramerStats) {
    total.bytes = total.bytes.saturating_add(s.bytes);
    total.frame_bytes = total.frame_bytes.saturating_add(s.frame_bytes);
    total.garbage_bytes = total.garbage_bytes.saturating_add(s.garbage_bytes);
    for (t, v) in total.frames.iter_mut().zip(s.frames) {
        *t = t.saturating_add(v);
    }
    total.status = total.status.saturating_add(s.status);
    total.escapes = total.escapes.saturating_add(s.escapes);
    total.unstuffed = total.unstuffed.saturating_add(s.unstuffed);
    total.resyncs = total.resyncs.saturating_add(s.resyncs);
    total.truncated = total.truncated.saturating_add(s.truncated);
    total.bad_fcs = total.bad_fcs.saturating_add(s.bad_fcs);
    total.too_long = total.too_long.saturating_add(s.too_long);
    total.malformed = total.malformed.saturating_add(s.malformed);
}

/// Framing state of one connection.
#[derive(Default)]
struct Connection {
    format: Option<InputFormat>,
    framer: Option<Box<dyn Framer + Send + Sync>>,
    /// While auto-detecting: the reads kept (each with its stamp), their total size, and the
    /// framers reading them.
    sample: std::collections::VecDeque<(f64, Vec<u8>)>,
    sample_bytes: usize,
    detector: Option<FormatDetector>,
    warned_undetected: bool,
    /// Totals of the closed connections; the live framer's are added on top.
    closed: FramerStats,
    /// The `mcu` framer's messages besides raw frames.
    mcu_inbox: Arc<Mutex<McuInbox>>,
}

impl Connection {
    /// Frames `bytes` (read at `rx_time`) with the configured format, or once auto-detection
    /// has found one; the reads kept while detecting are framed then, each with its own stamp.
    fn push(&mut self, fixed: Option<InputFormat>, bytes: &[u8], rx_time: f64, c: &IngestCounters, rows: &mut Vec<RawFrameRow>) {
        if let (Some(framer), Some(format)) = (self.framer.as_mut(), self.format) {
            framer.push_bytes(bytes, &mut |f| rows.push(row(f, format.recorded_as(), rx_time)));
            return;
        }
        let format = match fixed {
            Some(f) => f,
            None => {
                self.sample.push_back((rx_time, bytes.to_vec()));
                self.sample_bytes += bytes.len();
                match self.detector.get_or_insert_with(FormatDetector::new).push(bytes) {
                    Some(f) => {
                        tracing::info!(format = ?f, "input format detected");
                        self.detector = None;
                        f
                    }
                    None => {
                        // Keep the newer half: a stream that starts after garbage is
                        // recognised within a few frames, long before this.
                        let mut dropped = 0usize;
                        while self.sample_bytes > DETECT_MAX_BYTES && self.sample.len() > 1 {
                            if let Some((_, old)) = self.sample.pop_front() {
                                self.sample_bytes -= old.len();
                                dropped += old.len();
                            }
                        }
                        if dropped > 0 {
                            c.undetected_bytes.add(dropped as u64);
                            if !std::mem::replace(&mut self.warned_undetected, true) {
                                tracing::warn!(bytes = dropped, "no input format recognised yet; oldest bytes discarded (counted in undetected_bytes)");
                            }
                        }
                        return;
                    }
                }
            }
        };
        self.format = Some(format);
        let mut framer: Box<dyn Framer + Send + Sync> = match format {
            InputFormat::Mcu => Box::new(McuFramer::new(self.mcu_inbox.clone())),
            f => f.framer(),
        };
        let recorded = format.recorded_as();
        if self.sample.is_empty() {
            framer.push_bytes(bytes, &mut |f| rows.push(row(f, recorded, rx_time)));
        }
        for (time, chunk) in self.sample.drain(..) {
            framer.push_bytes(&chunk, &mut |f| rows.push(row(f, recorded, time)));
        }
        self.sample_bytes = 0;
        self.framer = Some(framer);
    }

    /// The framers' totals so far: closed connections plus the open one.
    fn totals(&self) -> FramerStats {
        let mut total = self.closed.clone();
        if let Some(f) = &self.framer {
            add_stats(&mut total, f.stats());
        }
        total
    }

    /// The connection ended: the framer's last partial frame and the undetected bytes.
    fn end(&mut self, rx_time: f64, c: &IngestCounters, rows: &mut Vec<RawFrameRow>) {
        if let (Some(mut framer), Some(format)) = (self.framer.take(), self.format) {
            framer.finish_input(&mut |f| rows.push(row(f, format.recorded_as(), rx_time)));
            add_stats(&mut self.closed, framer.stats());
        }
        c.undetected_bytes.add(std::mem::take(&mut self.sample_bytes) as u64);
        self.sample.clear();
        self.format = None;
        self.detector = None;
        self.warned_undetected = false;
    }
}

/// What the ingest task shares with the status view.
#[derive(Debug, Default)]
pub struct IngestState {
    /// The format in use (auto-detected or configured), None before the first bytes.
    pub format: Mutex<Option<InputFormat>>,
}

/// The ingest task and what it owns.
pub struct Ingest {
    configured: Option<InputFormat>,
    conn: Connection,
    counters: IngestCounters,
    state: Arc<IngestState>,
    recording: Arc<AtomicBool>,
    store: mpsc::Sender<StoreCommand>,
    frames: broadcast::Sender<FrameBatch>,
    tracker: TrackStage,
    /// When the event being processed reached this task.
    arrived: std::time::Instant,
    /// Stamp of the event being processed, and of the one before.
    watermark: f64,
    last_watermark: f64,
    /// Recording state of the last event, and the epoch counter (see [`LiveBatch::epoch`]).
    was_recording: bool,
    epoch: u64,
    /// The firmware behind an `mcu` input, and its predictions not yet broadcast.
    mcu: mcu::McuState,
    firmware_predictions: Vec<crate::records::PredictionRow>,
}

impl Ingest {
    /// `configured`: the format, or None to detect it; `receiver`: the antenna position for
    /// receiver-relative CPR (readsb's --lat/--lon), None for global pairs only.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        configured: Option<InputFormat>,
        receiver: Option<trajair_core::cpr::LatLon>,
        plausibility: trajair_core::tracks::Plausibility,
        counters: IngestCounters,
        state: Arc<IngestState>,
        recording: Arc<AtomicBool>,
        store: mpsc::Sender<StoreCommand>,
        frames: broadcast::Sender<FrameBatch>,
    ) -> Self {
        Ingest {
            configured,
            conn: Connection::default(),
            counters,
            state,
            recording,
            store,
            frames,
            tracker: TrackStage::new(receiver, plausibility),
            arrived: std::time::Instant::now(),
            watermark: f64::NEG_INFINITY,
            last_watermark: f64::NEG_INFINITY,
            was_recording: false,
            epoch: 0,
            mcu: mcu::McuState::default(),
            firmware_predictions: Vec::new(),
        }
    }

    /// The `mcu` input's other messages read at `rx_time`: predictions for the next batch,
    /// restarts and boots stored as events.
    async fn take_mcu(&mut self, rx_time: f64) {
        let (messages, link) = {
            let mut inbox = self.conn.mcu_inbox.lock().unwrap_or_else(|e| e.into_inner());
            (std::mem::take(&mut inbox.messages), inbox.link)
        };
        let out = self.mcu.take(messages, link, rx_time, &self.counters.mcu);
        for (kind, detail) in out.events {
            if kind == "mcu_restart" {
                tracing::warn!("{detail}");
            } else {
                tracing::info!("{detail}");
            }
            self.event(rx_time, kind, detail).await;
        }
        self.firmware_predictions.extend(out.predictions);
    }

    fn publish(&self) {
        self.counters.publish_framer(&self.conn.totals());
        if let Ok(mut f) = self.state.format.lock() {
            *f = self.conn.format.or(*f);
        }
    }

    async fn event(&self, time: f64, kind: &str, detail: String) {
        let _ = self.store.send(StoreCommand::Event { time, kind: kind.into(), detail }).await;
    }

    /// The recording state for this event; a start of recording (or a clock that went
    /// back) opens a new epoch, stored as a `stream_start` event at this event's time.
    async fn recording_state(&mut self) -> bool {
        let recording = self.recording.load(Ordering::Relaxed);
        self.counters.recording.set_bool(recording);
        let stepped_back = self.watermark < self.last_watermark;
        if recording && (!self.was_recording || stepped_back) {
            self.epoch += 1;
            self.counters.stream_starts.inc();
            let reason = if stepped_back {
                "the clock stepped back"
            } else if self.epoch == 1 {
                "recording started"
            } else {
                "recording resumed"
            };
            self.event(self.watermark, "stream_start", format!("epoch {}: {reason}", self.epoch)).await;
        }
        self.was_recording = recording;
        self.last_watermark = self.watermark;
        recording
    }

    async fn deliver(&mut self, mut rows: Vec<RawFrameRow>) -> bool {
        let recording = self.recording_state().await;
        let n = rows.len() as u64;
        let (mut fixes, mut identities, mut touched) = (Vec::new(), Vec::new(), Vec::new());
        if !rows.is_empty() {
            self.tracker.process(&rows, &self.counters, &mut fixes, &mut identities, &mut touched);
        }
        let acas = std::mem::take(&mut self.tracker.acas);
        if self.frames.receiver_count() > 0 {
            let aircraft = touched
                .iter()
                .filter_map(|a| {
                    let state = *self.tracker.table.get(*a)?;
                    Some(AircraftUpdate { state, rssi: self.tracker.rssi(*a) })
                })
                .collect();
            let batch = LiveBatch {
                arrived: self.arrived,
                watermark: self.watermark,
                recorded: recording,
                epoch: self.epoch,
                frames: if recording { rows.clone() } else { std::mem::take(&mut rows) },
                fixes: fixes.clone(),
                acas: acas.clone(),
                aircraft,
                firmware_predictions: std::mem::take(&mut self.firmware_predictions),
            };
            let _ = self.frames.send(Arc::new(batch));
        }
        if n == 0 {
            return true;
        }
        if recording {
            if self.store.send(StoreCommand::Frames(rows)).await.is_err() {
                return false;
            }
            for fix in fixes {
                if self.store.send(StoreCommand::Fix(fix)).await.is_err() {
                    return false;
                }
            }
            for identity in identities {
                if self.store.send(StoreCommand::Identity(identity)).await.is_err() {
                    return false;
                }
            }
            if !acas.is_empty() && self.store.send(StoreCommand::AcasRa(acas)).await.is_err() {
                return false;
            }
            self.counters.frames_recorded.add(n);
        } else {
            self.counters.frames_outside_window.add(n);
        }
        true
    }

    /// Runs until the source closes its channel (input stopped), then delivers what the
    /// framer still holds: everything read is recorded and broadcast before this returns.
    pub async fn run(mut self, mut events: mpsc::Receiver<InputEvent>) {
        while let Some(event) = events.recv().await {
            self.arrived = std::time::Instant::now();
            self.watermark = event.rx_time();
            let mut rows = Vec::new();
            match event {
                InputEvent::Connected { connection, rx_time, source } => {
                    self.tracker.clock.reset();
                    self.event(rx_time, "input_connected", format!("{source}, connection {connection}")).await;
                }
                InputEvent::Data { rx_time, bytes, .. } => {
                    self.conn.push(self.configured, &bytes, rx_time, &self.counters, &mut rows);
                    if self.conn.format == Some(InputFormat::Mcu) {
                        self.take_mcu(rx_time).await;
                    }
                }
                InputEvent::Watermark { .. } => {}
                InputEvent::Disconnected { connection, rx_time, reason } => {
                    if self.conn.format == Some(InputFormat::Mcu) {
                        self.take_mcu(rx_time).await;
                        self.mcu.connection_closed();
                    }
                    self.conn.end(rx_time, &self.counters, &mut rows);
                    self.event(rx_time, "input_lost", format!("connection {connection}: {reason}")).await;
                }
            }
            self.publish();
            if !self.deliver(rows).await {
                return;
            }
        }
        let mut rows = Vec::new();
        self.conn.end(self.watermark, &self.counters, &mut rows);
        self.publish();
        self.deliver(rows).await;
    }
}

fn row(frame: Frame<'_>, format: InputFormat, rx_time: f64) -> RawFrameRow {
    RawFrameRow {
        rx_time,
        format,
        kind: frame.kind,
        device_ticks: frame.timestamp,
        signal: frame.signal,
        rssi: frame.rssi,
        rs_errors: frame.errors,
        bytes: frame.data.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::telemetry::Registry;
    use std::path::Path;
    use trajair_core::framing::BeastFramer;

    /// 2 MB of random bytes before a real capture: auto-detection finds Beast and every
    /// frame of the capture is kept (before: the 64 KiB sample holding the first frames was
    /// thrown away with the garbage), whatever the read sizes.
    #[test]
    fn auto_detection_after_garbage_keeps_every_frame() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/captures/7days1-test-139.beast");
        let capture = std::fs::read(path).unwrap();
        let mut expect = Vec::new();
        BeastFramer::new().push_bytes(&capture, &mut |f| expect.push(f.data.to_vec()));
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut garbage = vec![0u8; 2 << 20];
        for b in garbage.iter_mut() {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            *b = (state >> 24) as u8;
        }
        for read in [4096usize, 977, 65536] {
            let mut input = garbage.clone();
            input.extend_from_slice(&capture);
            let c = IngestCounters::register(&Registry::new());
            let (mut conn, mut rows) = (Connection::default(), Vec::new());
            for (i, chunk) in input.chunks(read).enumerate() {
                conn.push(None, chunk, i as f64, &c, &mut rows);
            }
            assert_eq!(conn.format, Some(InputFormat::Beast), "read {read}");
            // Every frame of the capture, in order, at the end (the garbage may add a few
            // false frames before it, which the Mode S CRC then rejects).
            let got: Vec<Vec<u8>> = rows.iter().map(|r| r.bytes.clone()).collect();
            assert!(got.len() >= expect.len(), "read {read}: {} of {} frames", got.len(), expect.len());
            assert_eq!(&got[got.len() - expect.len()..], &expect[..], "read {read}");
            assert!(c.undetected_bytes.get() > 1 << 20, "read {read}");
        }
    }
}
