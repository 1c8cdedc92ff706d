//! Push-based framers: raw receiver bytes in, whole frames out.
//!
//! Each framer takes any chunk of bytes (one byte, a serial read, a whole file), keeps its
//! partial-frame state between chunks, and hands every complete frame to a caller-supplied
//! sink. Nothing allocates; every buffer is a fixed-size array sized by the consts below.
//! Bad input is never fatal: garbage, truncation, resynchronisation, over-long lines and
//! bad checksums are counted in [`FramerStats`].
//!
//! Formats (see `docs/reference/adsb.md` §1.4, §3.2, §5.1):
//! - [`BeastFramer`]: Mode-S Beast binary (`0x1a` escapes, types `'1'` `'2'` `'3'` `'4'`, and
//!   the ADSBee `0x1a 0xEC` UAT extension).
//! - [`AvrFramer`]: AVR text (`*hex;`, `@<ts>hex;`, `<<ts><sig>hex;`, `;key=value;` suffixes).
//! - [`Dump978Framer`]: dump978 / dump978-fa / pingEFB text (`-hex;`, `+hex;`, `rs=` `rssi=`
//!   `t=` `ss=` suffixes) and the Stratux replay-log form `<ns>,<line>`.
//! - [`Gdl90Framer`]: GDL 90 (ICD 560-1058-00 Rev A §2.2: `0x7E` flags, `0x7D` stuffing,
//!   CRC-16-CCITT FCS in the ICD's own update form).
//!
//! Byte accounting: for every framer, at every moment,
//! `stats.bytes == stats.frame_bytes + stats.garbage_bytes + framer.pending_bytes()`.

mod avr;
mod beast;
mod dump978;
mod gdl90;
mod text;

pub use avr::AvrFramer;
pub use beast::BeastFramer;
pub use dump978::Dump978Framer;
pub use gdl90::{gdl90_fcs, Gdl90Framer};

/// Mode S short frame payload length (56 bits).
pub const MODE_S_SHORT_LEN: usize = 7;
/// Mode S long frame payload length (112 bits).
pub const MODE_S_LONG_LEN: usize = 14;
/// Mode A/C reply payload length.
pub const MODE_AC_LEN: usize = 2;
/// UAT basic ADS-B downlink payload (144 bits, FEC parity removed).
pub const UAT_SHORT_LEN: usize = 18;
/// UAT long ADS-B downlink payload (272 bits, FEC parity removed).
pub const UAT_LONG_LEN: usize = 34;
/// UAT ground uplink payload (6 blocks x 72 bytes, FEC parity removed, de-interleaved).
pub const UAT_UPLINK_LEN: usize = 432;
/// Largest unstuffed GDL 90 message we accept, ID + data + FCS. The longest standard message is
/// the 436-byte Uplink Data (ID 7); vendor extensions are far shorter.
pub const GDL90_MAX_LEN: usize = 512;

/// What a frame carries; decides which decoder takes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FrameKind {
    /// Mode A/C reply, 2 bytes (Beast type '1', AVR 4 hex digits).
    ModeAc,
    /// Mode S 56-bit frame, 7 bytes.
    ModeSShort,
    /// Mode S 112-bit frame, 14 bytes.
    ModeSLong,
    /// UAT ADS-B downlink, 18 (basic) or 34 (long) bytes.
    UatDownlink,
    /// UAT ground uplink (FIS-B), 432 bytes.
    UatUplink,
    /// One GDL 90 message: ID byte + data, unstuffed, FCS removed (already checked).
    Gdl90,
}

impl FrameKind {
    /// Every kind, in [`FramerStats::frames`] index order.
    pub const ALL: [FrameKind; 6] = [
        FrameKind::ModeAc,
        FrameKind::ModeSShort,
        FrameKind::ModeSLong,
        FrameKind::UatDownlink,
        FrameKind::UatUplink,
        FrameKind::Gdl90,
    ];

    /// Index of this kind in [`FramerStats::frames`].
    pub const fn index(self) -> usize {
        match self {
            FrameKind::ModeAc => 0,
            FrameKind::ModeSShort => 1,
            FrameKind::ModeSLong => 2,
            FrameKind::UatDownlink => 3,
            FrameKind::UatUplink => 4,
            FrameKind::Gdl90 => 5,
        }
    }

    /// Short lower-case name for summaries and logs.
    pub const fn name(self) -> &'static str {
        match self {
            FrameKind::ModeAc => "mode_ac",
            FrameKind::ModeSShort => "mode_s_short",
            FrameKind::ModeSLong => "mode_s_long",
            FrameKind::UatDownlink => "uat_downlink",
            FrameKind::UatUplink => "uat_uplink",
            FrameKind::Gdl90 => "gdl90",
        }
    }
}

/// One complete frame, borrowed from the framer (or the input) until the sink returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame<'a> {
    pub kind: FrameKind,
    /// 12 MHz ticks: Beast/AVR `@` counters as sent; dump978 `t=` (Unix seconds) converted
    /// to 12 MHz ticks since the Unix epoch. None where the format carries no time.
    pub timestamp: Option<u64>,
    /// Beast signal byte / AVR `<..>` signal / pingEFB `ss=` byte.
    pub signal: Option<u8>,
    /// dump978 `rssi=` (dBFS) where present.
    pub rssi: Option<f32>,
    /// dump978 / pingEFB / AVR `rs=` (Reed-Solomon corrected errors).
    pub errors: Option<u8>,
    /// Payload bytes: Mode S 2/7/14 bytes, UAT 18/34/432, GDL 90 message incl. ID, excl. FCS.
    pub data: &'a [u8],
}

/// 12 MHz ticks per second: the Beast/AVR MLAT clock, also used for dump978 `t=` times.
pub const TICKS_PER_SECOND: u64 = 12_000_000;

/// Counters every framer keeps. All counters saturate (never wrap, never panic).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FramerStats {
    /// Bytes pushed in.
    pub bytes: u64,
    /// Bytes that belonged to emitted or recognised frames, including escapes, flags and
    /// line terminators.
    pub frame_bytes: u64,
    /// Bytes discarded: noise between frames, abandoned partial frames, unparsable lines.
    pub garbage_bytes: u64,
    /// Frames emitted, indexed by [`FrameKind::index`].
    pub frames: [u64; 6],
    /// Recognised frames that carry no aircraft data and are not emitted: Beast type '4'
    /// status frames, dump978-fa `!` metadata lines, Stratux `START,` lines.
    pub status: u64,
    /// Beast: doubled `0x1a` bytes read as one literal `0x1a`.
    pub escapes: u64,
    /// GDL 90: `0x7D` stuffed bytes undone.
    pub unstuffed: u64,
    /// Times the framer lost sync and searched again (a lone `0x1a` inside a Beast frame, an
    /// unknown type byte, noise before a frame start).
    pub resyncs: u64,
    /// Frames cut short: a Beast frame interrupted by a new frame start, a GDL 90 frame
    /// shorter than ID + FCS or aborted by `7D 7E`.
    pub truncated: u64,
    /// GDL 90 frames whose FCS did not match.
    pub bad_fcs: u64,
    /// Lines or frames longer than the largest valid one (discarded up to the next delimiter).
    pub too_long: u64,
    /// Text lines that were complete but malformed: bad hex, wrong payload
    /// length, unknown prefix.
    pub malformed: u64,
}

impl FramerStats {
    /// All counters zero (usable in `const fn` constructors).
    pub const fn new() -> Self {
        FramerStats {
            bytes: 0,
            frame_bytes: 0,
            garbage_bytes: 0,
            frames: [0; 6],
            status: 0,
            escapes: 0,
            unstuffed: 0,
            resyncs: 0,
            truncated: 0,
            bad_fcs: 0,
            too_long: 0,
            malformed: 0,
        }
    }

    /// Frames emitted of one kind.
    pub fn count(&self, kind: FrameKind) -> u64 {
        self.frames[kind.index()]
    }

    /// Frames emitted of every kind.
    pub fn total_frames(&self) -> u64 {
        self.frames.iter().fold(0u64, |a, &b| a.saturating_add(b))
    }

    pub(crate) fn emitted(&mut self, kind: FrameKind, wire_bytes: usize) {
        let slot = &mut self.frames[kind.index()];
        *slot = slot.saturating_add(1);
        self.frame_bytes = self.frame_bytes.saturating_add(wire_bytes as u64);
    }

    /// Counts a frame whose wire bytes are accounted for separately (text lines).
    pub(crate) fn counted(&mut self, kind: FrameKind) {
        let slot = &mut self.frames[kind.index()];
        *slot = slot.saturating_add(1);
    }

    pub(crate) fn garbage(&mut self, n: usize) {
        self.garbage_bytes = self.garbage_bytes.saturating_add(n as u64);
    }

    pub(crate) fn accepted(&mut self, n: usize) {
        self.frame_bytes = self.frame_bytes.saturating_add(n as u64);
    }
}

/// Saturating `+= 1` for counters.
pub(crate) fn bump(counter: &mut u64) {
    *counter = counter.saturating_add(1);
}

/// Common face of every framer, for code that is generic over the input format.
pub trait Framer {
    /// Feeds a chunk; calls `sink` once per complete frame, in input order.
    fn push_bytes(&mut self, input: &[u8], sink: &mut dyn FnMut(Frame<'_>));
    /// Counters so far.
    fn stats(&self) -> &FramerStats;
    /// Bytes held in a partial frame, waiting for more input.
    fn pending_bytes(&self) -> usize;
    /// End of input: a last unterminated text line is parsed; any other partial frame is
    /// counted as truncated and garbage.
    fn finish_input(&mut self, sink: &mut dyn FnMut(Frame<'_>));
}

macro_rules! impl_framer_trait {
    ($t:ty) => {
        impl $crate::framing::Framer for $t {
            fn push_bytes(
                &mut self,
                input: &[u8],
                sink: &mut dyn FnMut($crate::framing::Frame<'_>),
            ) {
                self.push(input, sink)
            }
            fn stats(&self) -> &$crate::framing::FramerStats {
                <$t>::stats(self)
            }
            fn pending_bytes(&self) -> usize {
                <$t>::pending_bytes(self)
            }
            fn finish_input(&mut self, sink: &mut dyn FnMut($crate::framing::Frame<'_>)) {
                <$t>::finish(self, sink)
            }
        }
    };
}
pub(crate) use impl_framer_trait;
