//! The `mcu` input's messages besides raw frames (issue 16, `docs/link.md`): the receiver
//! firmware's predictions become prediction rows in host time, its heartbeats and boots
//! tell a restart (the daemon says so and counts it), its statistics and the link decoder's
//! rejects go to telemetry. The raw frames themselves are recorded by the ingest task and
//! tracked by the daemon's own tracker, as from a dongle.
//!
//! Host time of a firmware prediction: the firmware's event clock is the receiver's 12 MHz
//! counter, so its `t0` (a counter second) maps to the host by a whole-second offset, taken
//! at the first prediction of a connection from the raw frame before it
//! (`rx_time - ticks / 12 MHz`, rounded) and kept, so consecutive firmware seconds stay
//! consecutive host seconds whatever the read jitter; an estimate more than
//! [`REANCHOR_S`] away (a receiver counter reset) takes a new offset.
use trajair_core::framing::TICKS_PER_SECOND;
use trajair_core::link::{FirmwareMessage, LinkStats, WindFreshness};

use crate::records::{PredictionRow, WindStatus};
use crate::telemetry::{Counter, Gauge, Registry};

/// A host/firmware clock offset estimate this far from the one in use replaces it (s): a
/// receiver counter that was reset, not the link's delay (a backlog of tens of seconds, as
/// a slow emulated firmware builds up, keeps the offset).
pub const REANCHOR_S: f64 = 300.0;

/// The mcu input's counters.
#[derive(Clone, Debug)]
pub struct McuCounters {
    pub link_frames: Counter,
    pub link_cobs: Counter,
    pub link_runts: Counter,
    pub link_oversize: Counter,
    pub link_crc: Counter,
    pub link_version: Counter,
    pub link_decode: Counter,
    pub restarts: Counter,
    pub predictions: Counter,
    pub fixes: Counter,
    /// Link messages the firmware dropped from its full send queue, summed over its
    /// restarts (each restart starts its own count from 0).
    pub fw_link_dropped: Counter,
    /// The firmware's own figures from its last statistics.
    pub fw_prediction_failures: Gauge,
    pub fw_windows_skipped: Gauge,
    pub fw_input_overruns: Gauge,
    pub fw_framer_resyncs: Gauge,
    pub fw_garbage_bytes: Gauge,
    pub fw_host_frames_bad: Gauge,
}

impl McuCounters {
    pub fn register(r: &Registry) -> Self {
        let rejected = |reason: &'static str| r.counter_with("trajaird_mcu_link_rejected_total", "Link frames from the firmware rejected, by reason.", &[("reason", reason)], Some(("mcu.link_rejected", reason)));
        McuCounters {
            link_frames: r.counter("trajaird_mcu_link_frames_total", "Link frames from the firmware decoded.", Some(("mcu", "link_frames"))),
            link_cobs: rejected("cobs"),
            link_runts: rejected("runt"),
            link_oversize: rejected("oversize"),
            link_crc: rejected("crc"),
            link_version: rejected("version"),
            link_decode: rejected("decode"),
            restarts: r.counter("trajaird_mcu_restarts_total", "Firmware restarts seen (a boot or a heartbeat sequence going back).", Some(("mcu", "restarts"))),
            predictions: r.counter("trajaird_mcu_predictions_total", "Per-aircraft predictions the firmware sent.", Some(("mcu", "predictions"))),
            fixes: r.counter("trajaird_mcu_fixes_total", "Fixes the firmware's own tracker reported.", Some(("mcu", "fixes"))),
            fw_link_dropped: r.counter("trajaird_mcu_firmware_link_dropped_total", "Link messages the firmware dropped, oldest first, from its full send queue (its counts, summed over restarts).", Some(("mcu", "firmware_link_dropped"))),
            fw_prediction_failures: r.gauge("trajaird_mcu_firmware_prediction_failures", "Scenes the firmware's model failed on (its count).", Some(("mcu", "firmware_prediction_failures"))),
            fw_windows_skipped: r.gauge("trajaird_mcu_firmware_windows_skipped", "Windows the firmware had no time for (its count).", Some(("mcu", "firmware_windows_skipped"))),
            fw_input_overruns: r.gauge("trajaird_mcu_firmware_input_overruns", "Receiver bytes the firmware's UART lost (its count).", Some(("mcu", "firmware_input_overruns"))),
            fw_framer_resyncs: r.gauge("trajaird_mcu_firmware_framer_resyncs", "Resynchronisations of the firmware's Beast framer (its count).", Some(("mcu", "firmware_framer_resyncs"))),
            fw_garbage_bytes: r.gauge("trajaird_mcu_firmware_garbage_bytes", "Receiver bytes the firmware's framer discarded (its count).", Some(("mcu", "firmware_garbage_bytes"))),
            fw_host_frames_bad: r.gauge("trajaird_mcu_firmware_host_frames_bad", "Link frames from the host the firmware rejected (its count).", Some(("mcu", "firmware_host_frames_bad"))),
        }
    }
}

/// What one batch of firmware messages asks of the ingest task.
#[derive(Debug, Default)]
pub struct McuOutput {
    pub predictions: Vec<PredictionRow>,
    /// Events to store: (kind, detail).
    pub events: Vec<(&'static str, String)>,
}

/// The firmware as the daemon last heard it.
#[derive(Debug, Default)]
pub struct McuState {
    model_name: Option<String>,
    last_heartbeat: Option<(u32, u64)>,
    heard: bool,
    /// Whole seconds from the firmware's event clock to the host's.
    offset_s: Option<f64>,
    /// The firmware's dropped count in its last statistics (since its boot).
    last_dropped: u32,
    /// Link counters of the connections closed, and of the open one when last published.
    link_closed: LinkStats,
    link_open: LinkStats,
}

fn add(a: &LinkStats, b: &LinkStats) -> LinkStats {
    LinkStats {
        bytes: a.bytes + b.bytes,
        frames_ok: a.frames_ok + b.frames_ok,
        cobs_errors: a.cobs_errors + b.cobs_errors,
        runts: a.runts + b.runts,
        oversize: a.oversize + b.oversize,
        crc_rejects: a.crc_rejects + b.crc_rejects,
        version_mismatches: a.version_mismatches + b.version_mismatches,
        decode_errors: a.decode_errors + b.decode_errors,
    }
}

impl McuState {
    /// The link connection ended: its counters become the closed ones.
    pub fn connection_closed(&mut self) {
        self.link_closed = add(&self.link_closed, &self.link_open);
        self.link_open = LinkStats::default();
        self.offset_s = None;
        // the next connection's first Boot answers the daemon's Hello: not a restart
        self.heard = false;
        self.last_heartbeat = None;
    }

    /// The model id the firmware's predictions are stored under.
    pub fn model_id(&self, crc: u32) -> String {
        match &self.model_name {
            Some(name) => format!("mcu:{name}"),
            None => format!("mcu:crc32={crc:08x}"),
        }
    }

    /// Takes the messages read at `rx_time` (each with the receiver counter of the last raw
    /// frame before it) and the link's counters.
    pub fn take(&mut self, messages: Vec<(FirmwareMessage, Option<u64>)>, link: LinkStats, rx_time: f64, c: &McuCounters) -> McuOutput {
        let mut out = McuOutput::default();
        self.link_open = link;
        let t = add(&self.link_closed, &self.link_open);
        let totals = [
            (&c.link_frames, t.frames_ok),
            (&c.link_cobs, t.cobs_errors),
            (&c.link_runts, t.runts),
            (&c.link_oversize, t.oversize),
            (&c.link_crc, t.crc_rejects),
            (&c.link_version, t.version_mismatches),
            (&c.link_decode, t.decode_errors),
        ];
        for (counter, total) in totals {
            counter.raise_to(u64::from(total));
        }
        for (m, last_ticks) in messages {
            match m {
                FirmwareMessage::Boot(b) => {
                    let name = b.model_name.as_str().to_string();
                    if self.heard {
                        c.restarts.inc();
                        out.events.push(("mcu_restart", format!("the firmware booted again (model {name}); resynchronised")));
                    }
                    self.heard = true;
                    self.last_heartbeat = None;
                    self.offset_s = None;
                    self.last_dropped = 0;
                    out.events.push(("mcu_boot", format!("firmware {}.{}.{}, model {name} (CRC-32 {:08x}), best of {}, seed {}", b.firmware_version[0], b.firmware_version[1], b.firmware_version[2], b.model_crc, b.samples, b.seed)));
                    self.model_name = Some(name);
                }
                FirmwareMessage::Heartbeat(h) => {
                    if let Some((seq, uptime)) = self.last_heartbeat {
                        if h.sequence < seq || h.uptime_ms < uptime {
                            c.restarts.inc();
                            out.events.push(("mcu_restart", format!("heartbeat {} at {} ms after {seq} at {uptime} ms: the firmware restarted; resynchronised", h.sequence, h.uptime_ms)));
                        }
                    }
                    self.heard = true;
                    self.last_heartbeat = Some((h.sequence, h.uptime_ms));
                }
                FirmwareMessage::Stats(s) => {
                    // a count lower than the last: the firmware restarted and counts afresh
                    let delta = if s.link_dropped >= self.last_dropped { s.link_dropped - self.last_dropped } else { s.link_dropped };
                    c.fw_link_dropped.add(u64::from(delta));
                    self.last_dropped = s.link_dropped;
                    let figures = [
                        (&c.fw_prediction_failures, s.prediction_failures),
                        (&c.fw_windows_skipped, s.windows_skipped),
                        (&c.fw_input_overruns, s.input_overruns),
                        (&c.fw_framer_resyncs, s.framer_resyncs),
                        (&c.fw_garbage_bytes, s.garbage_bytes),
                        (&c.fw_host_frames_bad, s.host_frames_bad),
                    ];
                    for (gauge, figure) in figures {
                        gauge.set_u64(u64::from(figure));
                    }
                }
                FirmwareMessage::Fix(_) => c.fixes.inc(),
                FirmwareMessage::Prediction(p) => {
                    c.predictions.inc();
                    let Some(ticks) = last_ticks else { continue };
                    let estimate = (rx_time - ticks as f64 / TICKS_PER_SECOND as f64).round();
                    let offset = match self.offset_s {
                        Some(o) if (o - estimate).abs() <= REANCHOR_S => o,
                        _ => *self.offset_s.insert(estimate),
                    };
                    let t0 = p.t0_s as f64 + offset;
                    out.predictions.push(PredictionRow {
                        t0,
                        address: p.address,
                        scene_agents: usize::from(p.scene_agents),
                        model_id: self.model_id(p.model_crc),
                        seed: p.seed,
                        samples: p.samples.len(),
                        wind: p.wind,
                        wind_status: match p.wind_freshness {
                            WindFreshness::Fresh => WindStatus::Fresh,
                            WindFreshness::Stale => WindStatus::Stale,
                            WindFreshness::Missing => WindStatus::Missing,
                        },
                        wind_age_s: None,
                        points: p.samples.to_vec(),
                    });
                }
                FirmwareMessage::RawFrame(_) | FirmwareMessage::Aircraft(_) => {}
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::link::{Boot, Heartbeat, Prediction};

    fn hb(sequence: u32, uptime_ms: u64) -> (FirmwareMessage, Option<u64>) {
        (FirmwareMessage::Heartbeat(Heartbeat { uptime_ms, sequence, event_ticks: None }), None)
    }

    #[test]
    fn a_restart_is_seen_from_the_heartbeats_or_a_boot() {
        let c = McuCounters::register(&Registry::new());
        let mut s = McuState::default();
        let out = s.take(vec![hb(0, 0), hb(1, 1000), hb(2, 2000)], LinkStats::default(), 0.0, &c);
        assert!(out.events.is_empty());
        let out = s.take(vec![hb(0, 10)], LinkStats::default(), 0.0, &c);
        assert_eq!(out.events.len(), 1);
        assert_eq!(out.events[0].0, "mcu_restart");
        let mut name = heapless::String::new();
        name.push_str("models/m4-all.tjq8").unwrap();
        let boot = FirmwareMessage::Boot(Boot { firmware_version: [0, 1, 0], model_name: name, model_crc: 1, samples: 5, seed: 0 });
        let out = s.take(vec![(boot, None)], LinkStats::default(), 0.0, &c);
        assert_eq!(out.events.iter().map(|e| e.0).collect::<Vec<_>>(), ["mcu_restart", "mcu_boot"]);
        assert_eq!(c.restarts.get(), 2);
        assert_eq!(s.model_id(1), "mcu:models/m4-all.tjq8");
        // the firmware's dropped count sums over its restarts
        let stats = |d: u32| (FirmwareMessage::Stats(trajair_core::link::Stats { link_dropped: d, ..Default::default() }), None);
        s.take(vec![stats(5), stats(12)], LinkStats::default(), 0.0, &c);
        s.take(vec![stats(3)], LinkStats::default(), 0.0, &c);
        assert_eq!(c.fw_link_dropped.get(), 15, "12 before the restart, 3 after");
    }

    #[test]
    fn predictions_map_to_host_time_and_link_counters_add_up() {
        let c = McuCounters::register(&Registry::new());
        let mut s = McuState::default();
        let mut samples = heapless::Vec::new();
        samples.push([[1.5, -2.0, 0.5]; 12]).unwrap();
        let p = Prediction { t0_s: 1000, address: 0xabc123, scene_agents: 2, agent_index: 1, model_crc: 0xdeadbeef, seed: 1000, wind: [1.0, 2.0], wind_freshness: WindFreshness::Stale, samples };
        // the last raw frame at counter second 1000.3, read at host time 1,800,000,000.5
        let ticks = (1000.3 * TICKS_PER_SECOND as f64) as u64;
        let link = LinkStats { frames_ok: 5, crc_rejects: 2, ..LinkStats::default() };
        let out = s.take(vec![(FirmwareMessage::Prediction(p), Some(ticks))], link, 1_800_000_000.5, &c);
        assert_eq!(out.predictions.len(), 1);
        let row = &out.predictions[0];
        assert_eq!(row.t0, 1_800_000_000.0, "1000 + (1,800,000,000.5 - 1000.3), rounded");
        // the next second read with more delay keeps the offset: t0 + 1, not t0 + 2
        let mut p2 = match &out.predictions[..] {
            [r] => Prediction { t0_s: 1001, address: r.address, scene_agents: 1, agent_index: 0, model_crc: 1, seed: 1001, wind: [0.0; 2], wind_freshness: WindFreshness::Missing, samples: heapless::Vec::new() },
            _ => unreachable!(),
        };
        let ticks2 = (1001.3 * TICKS_PER_SECOND as f64) as u64;
        let out2 = s.take(vec![(FirmwareMessage::Prediction(p2.clone()), Some(ticks2))], link, 1_800_000_001.9, &c);
        assert_eq!(out2.predictions[0].t0, 1_800_000_001.0);
        // a counter reset (the estimate jumps by more than 300 s) takes a new offset
        p2.t0_s = 5;
        let out3 = s.take(vec![(FirmwareMessage::Prediction(p2), Some(5 * TICKS_PER_SECOND))], link, 1_800_000_003.0, &c);
        assert_eq!(out3.predictions[0].t0, 1_800_000_003.0);
        assert_eq!((row.address, row.scene_agents, row.seed, row.samples), (0xabc123, 2, 1000, 1));
        assert_eq!(row.model_id, "mcu:crc32=deadbeef");
        assert_eq!(row.wind_status, WindStatus::Stale);
        assert_eq!(row.points[0][11], [1.5, -2.0, 0.5]);
        assert_eq!((c.link_frames.get(), c.link_crc.get()), (5, 2));
        // a new connection's counters start from 0 and add to the closed ones
        s.connection_closed();
        s.take(Vec::new(), LinkStats { frames_ok: 1, crc_rejects: 1, ..LinkStats::default() }, 0.0, &c);
        assert_eq!((c.link_frames.get(), c.link_crc.get()), (6, 3));
    }
}
