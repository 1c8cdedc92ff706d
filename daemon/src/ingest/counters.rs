//! The ingest task's counters, registered once in the daemon's [`Registry`]: framing,
//! decoding, the tracker's CPR and eviction figures, the signal level, recording.
use trajair_core::framing::{FrameKind, FramerStats};
use trajair_core::tracks::TrackStats;

use crate::telemetry::{Counter, Gauge, Registry};

/// Counters of the ingest task (the only framer, decoder and tracker of the daemon).
#[derive(Clone, Debug)]
pub struct IngestCounters {
    /// Frames framed, by kind (`trajaird_frames_total{type}`).
    pub frames: [Counter; 6],
    pub bytes: Counter,
    pub garbage_bytes: Counter,
    pub resyncs: Counter,
    pub truncated: Counter,
    pub bad_fcs: Counter,
    pub too_long: Counter,
    pub malformed: Counter,
    pub status_frames: Counter,
    pub escapes: Counter,
    /// Bytes thrown away while auto-detection found no format.
    pub undetected_bytes: Counter,
    /// Frames framed inside the window and sent to the writer.
    pub frames_recorded: Counter,
    /// Frames framed while the window was closed (read, counted, not stored).
    pub frames_outside_window: Counter,
    /// Whether frames are being recorded (the collection window is open).
    pub recording: Gauge,
    /// Mode S frames that passed the CRC (as sent, or repaired).
    pub modes_decoded: Counter,
    /// Of those, frames repaired by flipping bits back.
    pub modes_crc_repaired: Counter,
    /// Mode S frames rejected (CRC, unknown DF, bad length).
    pub modes_rejected: Counter,
    /// UAT downlinks (direct or inside GDL 90 pass-through) that did not decode.
    pub uat_rejected: Counter,
    /// GDL 90 messages that did not decode (unknown ID, wrong length).
    pub gdl90_rejected: Counter,
    /// Position fixes the tracker produced (stored only inside the window).
    pub fixes: Counter,
    /// Identity changes (callsign, category, squawk) seen.
    pub identities: Counter,
    /// ACAS resolution advisory reports decoded (ES 28/2, DF16 VDS 3,0, Comm-B BDS 3,0).
    pub acas_ra: Counter,
    /// Messages announcing an RA report that does not decode (TTI 3, reserved bits, ACAS X layout).
    pub acas_ra_invalid: Counter,
    /// Aircraft in the table now.
    pub aircraft: Gauge,
    /// Addresses that entered the table (tar1090's `tracks.all`).
    pub aircraft_seen: Counter,
    /// ES airborne / surface position messages decoded (stats.json `cpr.airborne/surface`).
    pub cpr_airborne: Counter,
    pub cpr_surface: Counter,
    /// Frames stronger than -3 dBFS (readsb's `strong_signals`).
    pub strong_signals: Counter,
    /// Sum of the frames' signal power (linear, x 1e9) and the frames summed.
    pub signal_power_nano: Counter,
    pub signal_frames: Counter,
    pub cpr_global_ok: Counter,
    pub cpr_local_ok: Counter,
    pub cpr_local_aircraft: Counter,
    pub cpr_local_receiver: Counter,
    pub cpr_global_bad: Counter,
    pub cpr_range: Counter,
    pub cpr_speed: Counter,
    pub cpr_skipped: Counter,
    pub unknown_icao: Counter,
    pub tracks_single_message: Counter,
    pub track_resets: Counter,
    /// Times the input's clock went back (a new epoch of the live loop).
    pub stream_starts: Counter,
    /// The `mcu` input's link and firmware figures.
    pub mcu: super::mcu::McuCounters,
}

impl IngestCounters {
    pub fn register(r: &Registry) -> Self {
        let frames = FrameKind::ALL.map(|k| {
            r.counter_with("trajaird_frames_total", "Frames received from the input, by type.", &[("type", k.name())], Some(("framer.frames_by_kind", k.name())))
        });
        IngestCounters {
            frames,
            bytes: r.counter("trajaird_framer_bytes_total", "Bytes the framers read.", Some(("framer", "bytes"))),
            garbage_bytes: r.counter("trajaird_garbage_bytes_total", "Input bytes discarded outside any frame.", Some(("framer", "garbage_bytes"))),
            resyncs: r.counter("trajaird_resyncs_total", "Framer resynchronisations on the input stream.", Some(("framer", "resyncs"))),
            truncated: r.counter("trajaird_framer_truncated_total", "Frames cut short by the next frame start.", Some(("framer", "truncated"))),
            bad_fcs: r.counter("trajaird_framer_bad_fcs_total", "GDL 90 frames with a bad FCS.", Some(("framer", "bad_fcs"))),
            too_long: r.counter("trajaird_framer_too_long_total", "Lines or frames longer than any valid one.", Some(("framer", "too_long"))),
            malformed: r.counter("trajaird_framer_malformed_total", "Text lines complete but malformed.", Some(("framer", "malformed"))),
            status_frames: r.counter("trajaird_framer_status_frames_total", "Recognised frames that carry no aircraft data.", Some(("framer", "status_frames"))),
            escapes: r.counter("trajaird_framer_escapes_total", "Beast escape bytes undone.", Some(("framer", "escapes"))),
            undetected_bytes: r.counter("trajaird_undetected_bytes_total", "Bytes discarded while no input format was recognised.", Some(("framer", "undetected_bytes"))),
            frames_recorded: r.counter("trajaird_frames_recorded_total", "Frames sent to the store (inside the collection window).", Some(("window", "frames_recorded"))),
            frames_outside_window: r.counter("trajaird_frames_outside_window_total", "Frames read while the collection window was closed (not stored).", Some(("window", "frames_outside_window"))),
            recording: r.gauge_flag("trajaird_recording", "1 while the collection window is open and frames are recorded.", Some(("window", "recording"))),
            modes_decoded: r.counter("trajaird_messages_valid_total", "Mode S messages accepted (CRC good or repaired).", Some(("decode", "modes_decoded"))),
            modes_crc_repaired: r.counter("trajaird_crc_repaired_total", "Mode S messages accepted after CRC error correction.", Some(("decode", "modes_crc_repaired"))),
            modes_rejected: r.counter("trajaird_crc_rejected_total", "Mode S frames rejected (CRC failed and not repairable, unknown DF, bad length).", Some(("decode", "modes_rejected"))),
            uat_rejected: r.counter("trajaird_uat_rejected_total", "UAT downlinks that did not decode.", Some(("decode", "uat_rejected"))),
            gdl90_rejected: r.counter("trajaird_gdl90_rejected_total", "GDL 90 messages that did not decode.", Some(("decode", "gdl90_rejected"))),
            fixes: r.counter("trajaird_fixes_total", "Position fixes the tracker made.", Some(("decode", "fixes"))),
            identities: r.counter("trajaird_identities_total", "Identity changes (callsign, category, squawk) seen.", Some(("decode", "identities"))),
            acas_ra: r.counter("trajaird_acas_ra_total", "ACAS resolution advisory reports decoded (ES 28/2, DF16 VDS 3,0, Comm-B BDS 3,0).", Some(("decode", "acas_ra"))),
            acas_ra_invalid: r.counter("trajaird_acas_ra_invalid_total", "Messages announcing an ACAS RA report that does not decode.", Some(("decode", "acas_ra_invalid"))),
            aircraft: r.gauge("trajaird_aircraft", "Aircraft in the tracker's table.", Some(("decode", "aircraft"))),
            aircraft_seen: r.counter("trajaird_tracks_total", "Aircraft that entered the tracker's table (tar1090 tracks.all).", None),
            cpr_airborne: r.counter("trajaird_cpr_airborne_total", "ES airborne position messages decoded.", None),
            cpr_surface: r.counter("trajaird_cpr_surface_total", "ES surface position messages decoded.", None),
            strong_signals: r.counter("trajaird_strong_signals_total", "Frames stronger than -3 dBFS.", None),
            signal_power_nano: r.counter("trajaird_signal_power_nano_total", "Sum of the frames' signal power (linear, x 1e9), for the mean level.", None),
            signal_frames: r.counter("trajaird_signal_frames_total", "Frames whose signal level was summed.", None),
            cpr_global_ok: r.counter("trajaird_cpr_global_ok_total", "Global CPR position decodes accepted.", None),
            cpr_local_ok: r.counter("trajaird_cpr_local_ok_total", "Local CPR position decodes accepted.", None),
            cpr_local_aircraft: r.counter("trajaird_cpr_local_aircraft_total", "Local CPR decodes relative to the aircraft's last position.", None),
            cpr_local_receiver: r.counter("trajaird_cpr_local_receiver_total", "Local CPR decodes relative to the receiver.", None),
            cpr_global_bad: r.counter("trajaird_cpr_global_bad_total", "CPR decodes that failed or were implausible.", None),
            cpr_range: r.counter("trajaird_cpr_range_total", "Positions beyond the receiver range.", None),
            cpr_speed: r.counter("trajaird_cpr_speed_total", "Positions failing the speed check.", None),
            cpr_skipped: r.counter("trajaird_cpr_skipped_total", "CPR messages not resolvable yet (no pair, no reference).", None),
            unknown_icao: r.counter("trajaird_unknown_icao_total", "Replies for addresses not heard in an all-call or squitter.", None),
            tracks_single_message: r.counter("trajaird_tracks_single_message_total", "Aircraft evicted after a single message.", None),
            track_resets: r.counter("trajaird_track_resets_total", "Tracks restarted after two inconsistent global decodes.", None),
            stream_starts: r.counter("trajaird_stream_starts_total", "Times the live loop started afresh (recording started, the clock stepped back).", None),
            mcu: super::mcu::McuCounters::register(r),
        }
    }

    /// The framers' totals (closed connections plus the open one) into the counters.
    pub fn publish_framer(&self, s: &FramerStats) {
        for (c, v) in self.frames.iter().zip(s.frames) {
            c.raise_to(v);
        }
        self.bytes.raise_to(s.bytes);
        self.garbage_bytes.raise_to(s.garbage_bytes);
        self.resyncs.raise_to(s.resyncs);
        self.truncated.raise_to(s.truncated);
        self.bad_fcs.raise_to(s.bad_fcs);
        self.too_long.raise_to(s.too_long);
        self.malformed.raise_to(s.malformed);
        self.status_frames.raise_to(s.status);
        self.escapes.raise_to(s.escapes);
    }

    /// The tracker's totals into the counters.
    pub fn publish_tracker(&self, t: &TrackStats) {
        self.cpr_global_ok.raise_to(t.fixes_global);
        self.cpr_local_ok.raise_to(t.fixes_local_aircraft + t.fixes_local_receiver);
        self.cpr_local_aircraft.raise_to(t.fixes_local_aircraft);
        self.cpr_local_receiver.raise_to(t.fixes_local_receiver);
        self.cpr_global_bad.raise_to(t.cpr_errors + t.implausible);
        self.cpr_range.raise_to(t.out_of_range);
        self.cpr_speed.raise_to(t.implausible);
        self.cpr_skipped.raise_to(t.unresolved);
        self.unknown_icao.raise_to(t.unknown_parity_address);
        self.tracks_single_message.raise_to(t.evicted_single_message);
        self.track_resets.raise_to(t.track_resets);
    }
}
