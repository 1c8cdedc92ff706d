//! AVR text framer (the dump1090 / readsb "raw" port 30002 format and the Beast in AVR mode).
//!
//! One frame per line (`docs/reference/adsb.md` §1.4, Jetvision wiki "Mode-S Beast: Data Output
//! Formats"):
//! - `*<hex>;` no timestamp;
//! - `@<12 hex: 48-bit 12 MHz counter><hex>;`;
//! - `<<12 hex counter><2 hex signal><hex>;`.
//!
//! `<hex>` is 4 (Mode A/C), 14 (Mode S short) or 28 (Mode S long) digits. After the first `;`
//! any `key=value;` suffixes may follow: `rs=<decimal>` (corrected errors) and `ss=<hex byte>`
//! (signal, as pingEFB/Pong print it) are read, others ignored. CR, LF and CR LF all end a line,
//! and so does the next `*`, `@` or `<` (they only ever begin a line): junk without a line end
//! is dropped as garbage up to the next frame's lead, never with it.

use super::text::{dec_u64, decode_hex, hex_u64, suffix_pairs, LineSplitter, LineVerdict};
use super::{Frame, FrameKind, FramerStats, MODE_S_LONG_LEN};

/// Longest line we accept: `<` + 12 + 2 + 28 hex + `;` + room for suffixes.
pub const AVR_MAX_LINE: usize = 128;

/// Push-based AVR framer; see the module documentation.
#[derive(Debug, Clone)]
pub struct AvrFramer {
    lines: LineSplitter<AVR_MAX_LINE>,
    stats: FramerStats,
}

impl Default for AvrFramer {
    fn default() -> Self {
        Self::new()
    }
}

impl AvrFramer {
    pub const fn new() -> Self {
        AvrFramer {
            // `*`, `@` and `<` only ever begin an AVR line.
            lines: LineSplitter::with_line_starts(b"*@<"),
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
        self.lines.push(input, &mut self.stats, &mut |line, stats| {
            parse_line(line, stats, &mut sink)
        });
    }

    /// End of input: a last line without its terminator is still parsed.
    pub fn finish<F: FnMut(Frame<'_>)>(&mut self, mut sink: F) {
        self.lines.finish(&mut self.stats, &mut |line, stats| {
            parse_line(line, stats, &mut sink)
        });
    }
}

fn parse_line<F: FnMut(Frame<'_>)>(
    line: &[u8],
    stats: &mut FramerStats,
    sink: &mut F,
) -> LineVerdict {
    let line = super::text::trim(line);
    let Some((&lead, rest)) = line.split_first() else {
        return LineVerdict::Malformed;
    };
    let Some(semi) = rest.iter().position(|&c| c == b';') else {
        return LineVerdict::Malformed;
    };
    let (body, suffix) = rest.split_at(semi);
    let (timestamp, signal, hex) = match lead {
        b'*' => (None, None, body),
        b'@' => match (body.get(..12), body.get(12..)) {
            (Some(ts), Some(hex)) => (Some(hex_u64(ts)), None, hex),
            _ => return LineVerdict::Malformed,
        },
        b'<' => match (body.get(..12), body.get(12..14), body.get(14..)) {
            (Some(ts), Some(sig), Some(hex)) => (Some(hex_u64(ts)), Some(hex_u64(sig)), hex),
            _ => return LineVerdict::Malformed,
        },
        _ => return LineVerdict::Malformed,
    };
    let timestamp = match timestamp {
        None => None,
        Some(None) => return LineVerdict::Malformed,
        Some(Some(t)) => Some(t),
    };
    let mut signal = match signal {
        None => None,
        Some(None) => return LineVerdict::Malformed,
        Some(Some(s)) => Some(s as u8),
    };
    let kind = match hex.len() {
        4 => FrameKind::ModeAc,
        14 => FrameKind::ModeSShort,
        28 => FrameKind::ModeSLong,
        _ => return LineVerdict::Malformed,
    };
    let mut data = [0u8; MODE_S_LONG_LEN];
    let Some(n) = decode_hex(hex, &mut data) else {
        return LineVerdict::Malformed;
    };
    let mut errors = None;
    for (key, value) in suffix_pairs(suffix.get(1..).unwrap_or(&[])) {
        match key {
            b"rs" => errors = dec_u64(value).and_then(|v| u8::try_from(v).ok()),
            b"ss" if signal.is_none() => {
                signal = hex_u64(value).and_then(|v| u8::try_from(v).ok());
            }
            _ => {}
        }
    }
    stats.counted(kind);
    sink(Frame {
        kind,
        timestamp,
        signal,
        rssi: None,
        errors,
        data: &data[..n],
    });
    LineVerdict::Accepted
}

super::impl_framer_trait!(AvrFramer);
