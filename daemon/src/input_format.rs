//! The input formats a receiver speaks, one enum for the whole daemon: what the store
//! records in `raw_frames.format` (table `input_formats`), what `--format` and
//! `input.format` name, and the factory of the core's push framers, plus the auto-detection
//! that picks one from the first bytes. `mcu` is the receiver firmware's link
//! (`docs/link.md`, `trajair_core::link`): [`McuFramer`] yields the raw frames the firmware
//! relays and keeps its other messages (predictions, heartbeats, ...) for the ingest task.
//!
//! Layer: data (the framers and the link decoder are the core's).
use std::sync::{Arc, Mutex};

use trajair_core::framing::{AvrFramer, BeastFramer, Dump978Framer, Frame, FrameKind, Framer, FramerStats, Gdl90Framer};
use trajair_core::link::{FirmwareMessage, LinkDecoder, LinkStats};

/// Input formats, with the codes of table `input_formats`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum InputFormat {
    /// Mode-S Beast binary (0x1a framing).
    Beast = 0,
    /// AVR text (`*hex;`, `@ts hex;`, `<ts sig hex;`).
    Avr = 1,
    /// dump978 / pingEFB UAT text (`-hex;`, `+hex;`).
    Uat = 2,
    /// GDL 90 binary (0x7e flags).
    Gdl90 = 3,
    /// The receiver firmware's link (COBS-framed postcard messages, `docs/link.md`). Its raw
    /// frames are the Beast frames the firmware read, and are recorded as `beast`.
    Mcu = 4,
}

impl InputFormat {
    pub const ALL: [InputFormat; 5] = [InputFormat::Beast, InputFormat::Avr, InputFormat::Uat, InputFormat::Gdl90, InputFormat::Mcu];
    /// What auto-detection tries (the firmware's link is configured, never guessed).
    pub const DETECTED: [InputFormat; 4] = [InputFormat::Beast, InputFormat::Avr, InputFormat::Uat, InputFormat::Gdl90];

    /// The name used on the command line, in the configuration and in table `input_formats`.
    pub fn name(self) -> &'static str {
        match self {
            InputFormat::Beast => "beast",
            InputFormat::Avr => "avr",
            InputFormat::Uat => "uat",
            InputFormat::Gdl90 => "gdl90",
            InputFormat::Mcu => "mcu",
        }
    }

    /// The format a frame of this input is recorded as (`raw_frames.format`): the
    /// firmware's frames are the Beast frames it read.
    pub fn recorded_as(self) -> InputFormat {
        match self {
            InputFormat::Mcu => InputFormat::Beast,
            f => f,
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// `--format`/`input.format`: a format, or `auto` (None) to detect it from the bytes.
    pub fn parse_setting(s: &str) -> Result<Option<Self>, String> {
        if s == "auto" {
            return Ok(None);
        }
        Self::from_name(s).map(Some).ok_or_else(|| format!("unknown format {s:?} (auto, beast, avr, uat, gdl90, mcu)"))
    }

    /// `--format` of a command that needs a fixed format.
    pub fn parse(s: &str) -> Result<Self, String> {
        Self::from_name(s).ok_or_else(|| format!("unknown format {s:?} (beast, avr, uat, gdl90, mcu)"))
    }

    /// A fresh framer for this format.
    pub fn framer(self) -> Box<dyn Framer + Send + Sync> {
        match self {
            InputFormat::Beast => Box::new(BeastFramer::new()),
            InputFormat::Avr => Box::new(AvrFramer::new()),
            InputFormat::Uat => Box::new(Dump978Framer::new()),
            InputFormat::Gdl90 => Box::new(Gdl90Framer::new()),
            InputFormat::Mcu => Box::new(McuFramer::new(Arc::default())),
        }
    }
}

/// A `HostMessage::Hello` link frame: written to the firmware at each open of an `mcu`
/// input, so it sends its `Boot` (model name, seed) again.
pub fn mcu_hello() -> Vec<u8> {
    let mut out = [0u8; 16];
    match trajair_core::link::encode(&trajair_core::link::HostMessage::Hello, &mut out) {
        Ok(n) => out[..n].to_vec(),
        Err(_) => Vec::new(),
    }
}

/// What the firmware sent besides raw frames, for the ingest task to take after each push:
/// each message with the receiver counter of the last raw frame before it (the firmware's
/// event clock, which maps its prediction times to the host's).
#[derive(Debug, Default)]
pub struct McuInbox {
    pub messages: Vec<(FirmwareMessage, Option<u64>)>,
    /// The link decoder's counters (this connection).
    pub link: LinkStats,
}

/// The `mcu` input's framer: decodes the link and yields every `RawFrame` message as the
/// frame it carries (kind, counter, signal, bytes); every other message goes to the inbox.
/// Rejected link frames are counted in the inbox's [`LinkStats`] (and in `resyncs`).
pub struct McuFramer {
    decoder: LinkDecoder,
    stats: FramerStats,
    last_ticks: Option<u64>,
    inbox: Arc<Mutex<McuInbox>>,
}

impl McuFramer {
    pub fn new(inbox: Arc<Mutex<McuInbox>>) -> Self {
        McuFramer { decoder: LinkDecoder::new(), stats: FramerStats::default(), last_ticks: None, inbox }
    }
}

impl Framer for McuFramer {
    fn push_bytes(&mut self, input: &[u8], sink: &mut dyn FnMut(Frame<'_>)) {
        let (stats, last_ticks) = (&mut self.stats, &mut self.last_ticks);
        let mut inbox = self.inbox.lock().unwrap_or_else(|e| e.into_inner());
        self.decoder.push::<FirmwareMessage, _>(input, |r| match r {
            Ok(FirmwareMessage::RawFrame(f)) => {
                let kind = FrameKind::from(f.kind);
                stats.frames[kind.index()] += 1;
                *last_ticks = f.mlat_ticks.or(*last_ticks);
                sink(Frame { kind, timestamp: f.mlat_ticks, signal: f.signal, rssi: None, errors: None, data: &f.data });
            }
            Ok(m) => inbox.messages.push((m, *last_ticks)),
            Err(_) => {}
        });
        let link = *self.decoder.stats();
        inbox.link = link;
        // every byte read belongs to a candidate frame, good or rejected
        self.stats.bytes = link.bytes;
        self.stats.frame_bytes = link.bytes - self.decoder.pending_bytes() as u64;
        self.stats.resyncs = u64::from(link.rejected());
    }

    fn stats(&self) -> &FramerStats {
        &self.stats
    }

    fn pending_bytes(&self) -> usize {
        self.decoder.pending_bytes()
    }

    fn finish_input(&mut self, _sink: &mut dyn FnMut(Frame<'_>)) {
        // an unterminated link frame is incomplete: nothing to yield
        self.decoder.reset();
    }
}

/// serde for `input.format`: a format name or `"auto"` (None).
pub mod setting {
    use super::InputFormat;

    pub fn serialize<S: serde::Serializer>(v: &Option<InputFormat>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(v.map_or("auto", |f| f.name()))
    }

    pub fn deserialize<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<InputFormat>, D::Error> {
        let s: String = serde::Deserialize::deserialize(d)?;
        InputFormat::parse_setting(&s).map_err(serde::de::Error::custom)
    }
}

/// Frames in a row, with no byte of garbage between them, that identify a format.
pub const DETECT_RUN: u32 = 4;

/// Auto-detection of the input format. Every framer reads the bytes as they come; the first
/// to frame [`DETECT_RUN`] frames back to back (no garbage between them) wins: random bytes
/// hardly ever hold even one well-formed frame, never four adjacent ones, and a real stream
/// is nothing else. The caller keeps the bytes it fed, and gives them to the chosen format's
/// framer, so a frame that came after garbage is kept as well.
pub struct FormatDetector {
    candidates: Vec<(InputFormat, Box<dyn Framer + Send + Sync>, u32, u64)>,
}

impl Default for FormatDetector {
    fn default() -> Self {
        Self::new()
    }
}

impl FormatDetector {
    pub fn new() -> Self {
        let candidates = InputFormat::DETECTED.into_iter().map(|f| (f, f.framer(), 0u32, 0u64)).collect();
        FormatDetector { candidates }
    }

    /// Feeds bytes; the format once one has its run.
    pub fn push(&mut self, bytes: &[u8]) -> Option<InputFormat> {
        let mut winner: Option<(usize, InputFormat)> = None;
        for (format, framer, run, garbage) in &mut self.candidates {
            for (at, b) in bytes.iter().enumerate() {
                let mut framed = 0u32;
                framer.push_bytes(std::slice::from_ref(b), &mut |_| framed += 1);
                let stats = framer.stats();
                if stats.garbage_bytes != *garbage {
                    *run = 0;
                    *garbage = stats.garbage_bytes;
                }
                *run += framed;
                if *run >= DETECT_RUN {
                    if winner.is_none_or(|(w, _)| at < w) {
                        winner = Some((at, *format));
                    }
                    break;
                }
            }
        }
        winner.map(|(_, f)| f)
    }
}

/// The format of `sample` (see [`FormatDetector`]), or None if no framer has its run.
pub fn detect(sample: &[u8]) -> Option<InputFormat> {
    FormatDetector::new().push(sample)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_auto_is_none() {
        for f in InputFormat::ALL {
            assert_eq!(InputFormat::from_name(f.name()), Some(f));
            assert_eq!(InputFormat::parse_setting(f.name()), Ok(Some(f)));
        }
        assert_eq!(InputFormat::parse_setting("auto"), Ok(None));
        assert!(InputFormat::parse_setting("sbs").unwrap_err().contains("sbs"));
        assert!(InputFormat::parse("auto").is_err());
        // The stored codes are table input_formats'.
        assert_eq!([InputFormat::Beast as u8, InputFormat::Avr as u8, InputFormat::Uat as u8, InputFormat::Gdl90 as u8], [0, 1, 2, 3]);
        // mcu frames are recorded as the Beast frames they are
        assert_eq!(InputFormat::Mcu.recorded_as(), InputFormat::Beast);
        assert_eq!(InputFormat::Avr.recorded_as(), InputFormat::Avr);
        // the hello written at open decodes as one
        let mut got = Vec::new();
        LinkDecoder::new().push::<trajair_core::link::HostMessage, _>(&mcu_hello(), |r| got.push(r));
        assert_eq!(got, vec![Ok(trajair_core::link::HostMessage::Hello)]);
    }

    #[test]
    fn detects_each_format_from_its_first_bytes() {
        let beast: Vec<u8> = (0..4)
            .flat_map(|_| {
                let mut f = vec![0x1a, b'2', 0, 0, 0, 0, 0, 1, 0x40];
                f.extend_from_slice(&[0x5d, 0x4c, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]);
                f
            })
            .collect();
        assert_eq!(detect(&beast), Some(InputFormat::Beast));
        let avr = b"*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n".repeat(2);
        assert_eq!(detect(&avr), Some(InputFormat::Avr));
        let uat = b"-00a66ef135445d525a0c0519119021204800;\n".repeat(4);
        assert_eq!(detect(&uat), Some(InputFormat::Uat));
        assert_eq!(detect(b"hello world, this is not a receiver"), None);
    }

    /// The firmware's link: raw frames out of the framer (as the Beast frames they were),
    /// everything else into the inbox with the counter of the raw frame before it; noise
    /// costs only the frame it hit and is counted.
    #[test]
    fn the_mcu_framer_yields_raw_frames_and_keeps_the_rest() {
        use trajair_core::link::{self, Heartbeat, RawFrame, RawKind, MAX_FRAME};
        let enc = |m: &FirmwareMessage| {
            let mut out = [0u8; MAX_FRAME];
            let n = link::encode(m, &mut out).unwrap();
            out[..n].to_vec()
        };
        let raw = |ticks: u64| {
            FirmwareMessage::RawFrame(RawFrame { rx_uptime_ms: 1, kind: RawKind::ModeSShort, mlat_ticks: Some(ticks), signal: Some(0x80), data: heapless::Vec::from_slice(&[0x5d, 0x4c, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]).unwrap() })
        };
        let hb = FirmwareMessage::Heartbeat(Heartbeat { uptime_ms: 5, sequence: 3, event_ticks: Some(7) });
        let mut bytes = enc(&raw(100));
        bytes.extend(enc(&hb));
        let mut damaged = enc(&raw(200));
        damaged[4] ^= 0x10;
        bytes.extend(damaged);
        bytes.extend(b"noise");
        bytes.extend(enc(&raw(300)));
        let inbox = Arc::new(Mutex::new(McuInbox::default()));
        let mut framer = McuFramer::new(inbox.clone());
        let mut frames = Vec::new();
        for chunk in bytes.chunks(7) {
            framer.push_bytes(chunk, &mut |f| frames.push((f.kind, f.timestamp, f.signal, f.data.to_vec())));
        }
        assert_eq!(frames.len(), 2, "the damaged frame is lost, the others kept");
        assert_eq!((frames[0].0, frames[0].1, frames[0].2), (FrameKind::ModeSShort, Some(100), Some(0x80)));
        assert_eq!(frames[1].1, Some(300));
        assert_eq!(frames[0].3, [0x5d, 0x4c, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]);
        let inbox = inbox.lock().unwrap();
        assert_eq!(inbox.messages, vec![(hb, Some(100))]);
        assert_eq!(inbox.link.frames_ok, 3);
        assert!(inbox.link.rejected() >= 2, "{:?}", inbox.link);
        assert_eq!(framer.stats().frames[FrameKind::ModeSShort.index()], 2);
        assert_eq!(framer.stats().bytes, bytes.len() as u64);
    }

    /// An AVR stream with a junk line without its end is detected; frames separated by
    /// garbage never make a run.
    #[test]
    fn detection_needs_adjacent_frames() {
        assert_eq!(detect(b"*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n"), None, "3 frames are not a run");
        let avr = b"junk without end*8D4840D6202CC371C32CE0576098;\n*5D4CA2152B3F7E;\n*02E99619FACDAE;\n*7700;\n".to_vec();
        assert_eq!(detect(&avr), Some(InputFormat::Avr));
        let spaced: Vec<u8> = (0..50).flat_map(|_| b"x*8D4840D6202CC371C32CE0576098;\n".to_vec()).collect();
        assert_eq!(detect(&spaced), None);
    }
}
