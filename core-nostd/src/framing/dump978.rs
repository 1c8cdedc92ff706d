//! dump978 text framer: legacy dump978, dump978-fa `--raw-port` (30978), uAvionix pingEFB /
//! Pong, and Stratux replay logs (`docs/reference/adsb.md` §5.1).
//!
//! One message per line: `-<hex>;` downlink (36 or 68 digits = 18 basic / 34 long bytes),
//! `+<hex>;` uplink (864 digits = 432 bytes), `!<key=value;...>` metadata (dump978-fa header,
//! counted as status). Suffixes after the first `;`:
//! - `rs=<N>` Reed-Solomon errors corrected (dump978-fa prints it only when non-zero);
//! - `rssi=<dBFS, 1 decimal>` (dump978-fa);
//! - `t=<unix seconds>.<milliseconds>`: dump978-fa's wall-clock receive time (host system
//!   clock, Unix epoch, millisecond resolution), converted here to 12 MHz ticks since the Unix
//!   epoch exactly (`t * 12e6`);
//! - `ss=<hex byte>` pingEFB signal strength (kept raw in [`Frame::signal`]);
//! - `rt=` (dump978-fa raw sample counter) and anything else: ignored.
//!
//! Stratux logs prefix each line with `<monotonic ns>,`; the prefix is stripped (it is not a
//! wall-clock time, so it does not become a timestamp) and the `START,<date>` header line is
//! counted as status.

use super::text::{
    dec_u64, decode_hex, hex_u64, suffix_pairs, trim, unix_seconds_to_ticks, LineSplitter,
    LineVerdict,
};
use super::{Frame, FrameKind, FramerStats, UAT_LONG_LEN, UAT_SHORT_LEN, UAT_UPLINK_LEN};

/// Longest line we accept: a Stratux prefix, `+`, 864 hex digits and suffixes.
pub const DUMP978_MAX_LINE: usize = 1024;

/// Push-based dump978 framer; see the module documentation.
#[derive(Debug, Clone)]
pub struct Dump978Framer {
    lines: LineSplitter<DUMP978_MAX_LINE>,
    payload: [u8; UAT_UPLINK_LEN],
    stats: FramerStats,
}

impl Default for Dump978Framer {
    fn default() -> Self {
        Self::new()
    }
}

impl Dump978Framer {
    pub const fn new() -> Self {
        Dump978Framer {
            lines: LineSplitter::new(),
            payload: [0; UAT_UPLINK_LEN],
            stats: FramerStats::new(),
        }
    }

    pub fn stats(&self) -> &FramerStats {
        &self.stats
    }

    pub fn pending_bytes(&self) -> usize {
        self.lines.pending_bytes()
    }

    pub fn push<F: FnMut(Frame<'_>)>(&mut self, input: &[u8], mut sink: F) {
        let payload = &mut self.payload;
        self.lines.push(input, &mut self.stats, &mut |line, stats| {
            parse_line(line, payload, stats, &mut sink)
        });
    }

    /// End of input: a last line without its terminator is still parsed.
    pub fn finish<F: FnMut(Frame<'_>)>(&mut self, mut sink: F) {
        let payload = &mut self.payload;
        self.lines.finish(&mut self.stats, &mut |line, stats| {
            parse_line(line, payload, stats, &mut sink)
        });
    }
}

/// Strips a Stratux `<digits>,` prefix.
fn strip_stratux_prefix(line: &[u8]) -> &[u8] {
    match line.iter().position(|&c| c == b',') {
        Some(comma) if comma > 0 && line.iter().take(comma).all(u8::is_ascii_digit) => {
            line.get(comma + 1..).unwrap_or(&[])
        }
        _ => line,
    }
}

fn parse_line<F: FnMut(Frame<'_>)>(
    line: &[u8],
    payload: &mut [u8; UAT_UPLINK_LEN],
    stats: &mut FramerStats,
    sink: &mut F,
) -> LineVerdict {
    let line = trim(line);
    if line.starts_with(b"START,") {
        super::bump(&mut stats.status);
        return LineVerdict::Accepted;
    }
    let line = strip_stratux_prefix(line);
    let Some((&lead, rest)) = line.split_first() else {
        return LineVerdict::Malformed;
    };
    if lead == b'!' {
        super::bump(&mut stats.status);
        return LineVerdict::Accepted;
    }
    let Some(semi) = rest.iter().position(|&c| c == b';') else {
        return LineVerdict::Malformed;
    };
    let (hex, suffix) = rest.split_at(semi);
    let kind = match (lead, hex.len() / 2) {
        (b'-', UAT_SHORT_LEN | UAT_LONG_LEN) => FrameKind::UatDownlink,
        (b'+', UAT_UPLINK_LEN) => FrameKind::UatUplink,
        _ => return LineVerdict::Malformed,
    };
    let Some(n) = decode_hex(hex, payload) else {
        return LineVerdict::Malformed;
    };
    let mut frame = Frame {
        kind,
        timestamp: None,
        signal: None,
        rssi: None,
        errors: None,
        data: payload.get(..n).unwrap_or(&[]),
    };
    for (key, value) in suffix_pairs(suffix.get(1..).unwrap_or(&[])) {
        match key {
            b"rs" => frame.errors = dec_u64(value).and_then(|v| u8::try_from(v).ok()),
            b"rssi" => {
                frame.rssi = core::str::from_utf8(value)
                    .ok()
                    .and_then(|s| s.parse::<f32>().ok())
                    .filter(|v| v.is_finite());
            }
            b"t" => frame.timestamp = unix_seconds_to_ticks(value),
            b"ss" => frame.signal = hex_u64(value).and_then(|v| u8::try_from(v).ok()),
            _ => {}
        }
    }
    stats.counted(kind);
    sink(frame);
    LineVerdict::Accepted
}

super::impl_framer_trait!(Dump978Framer);
