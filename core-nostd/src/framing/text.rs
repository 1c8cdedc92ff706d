//! Shared machinery of the line-oriented text framers (AVR, dump978): a bounded line
//! splitter that tolerates CR, LF and CR LF, hex decoding, and `key=value;` suffix parsing.

use super::{bump, FramerStats, TICKS_PER_SECOND};

/// What a line parser decided about one complete line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LineVerdict {
    /// The line was a frame (already emitted) or a recognised non-frame line.
    Accepted,
    /// The line is not understood: its bytes are garbage, `malformed` is bumped.
    Malformed,
}

/// Accumulates one line of at most `N` bytes across pushes.
#[derive(Debug, Clone)]
pub(crate) struct LineSplitter<const N: usize> {
    buf: [u8; N],
    len: usize,
    /// The line in progress grew past `N`: drop it up to its terminator.
    overflow: bool,
    /// Bytes that only ever begin a line (AVR's `*`, `@`, `<`): one met inside a line ends
    /// that line as junk and starts the next, so junk without a terminator (a glitch, a
    /// truncated line) never swallows the good line after it. Empty: none.
    starts: &'static [u8],
}

impl<const N: usize> LineSplitter<N> {
    pub(crate) const fn new() -> Self {
        Self::with_line_starts(&[])
    }

    pub(crate) const fn with_line_starts(starts: &'static [u8]) -> Self {
        LineSplitter {
            buf: [0; N],
            len: 0,
            overflow: false,
            starts,
        }
    }

    fn is_start(&self, b: u8) -> bool {
        self.starts.contains(&b)
    }

    pub(crate) fn pending_bytes(&self) -> usize {
        self.len
    }

    /// Splits `input` into lines and calls `on_line` for each non-empty complete line (without
    /// its terminator). Keeps the byte accounting of `stats` exact.
    pub(crate) fn push(
        &mut self,
        input: &[u8],
        stats: &mut FramerStats,
        on_line: &mut dyn FnMut(&[u8], &mut FramerStats) -> LineVerdict,
    ) {
        stats.bytes = stats.bytes.saturating_add(input.len() as u64);
        let mut rest = input;
        while !rest.is_empty() {
            // A start byte that opens this very line is its own first byte, not a cut.
            let own = usize::from(self.len == 0 && !self.overflow && rest.first().is_some_and(|&b| self.is_start(b)));
            let stop = rest
                .iter()
                .skip(own)
                .position(|&b| b == b'\n' || b == b'\r' || self.is_start(b))
                .map(|p| p + own);
            match stop {
                Some(end) if rest.get(end).is_some_and(|&b| self.is_start(b)) => {
                    // Another line begins before this one ended: what came before is junk.
                    let (head, tail) = rest.split_at(end);
                    let junk = self.len + head.len();
                    if self.overflow {
                        // Too long already (counted); what overflowed the buffer is counted too.
                        stats.garbage(junk);
                    } else if junk > N {
                        // As long a line in one chunk: the same verdict as byte by byte.
                        bump(&mut stats.too_long);
                        stats.garbage(junk);
                    } else if self.buf.get(..self.len).unwrap_or(&[]).iter().chain(head).any(|b| !b.is_ascii_whitespace()) {
                        bump(&mut stats.malformed);
                        stats.garbage(junk);
                    } else {
                        stats.accepted(junk);
                    }
                    self.len = 0;
                    self.overflow = false;
                    rest = tail;
                }
                Some(end) => {
                    let (head, tail) = rest.split_at(end);
                    // `tail[0]` is the terminator.
                    rest = tail.get(1..).unwrap_or(&[]);
                    if self.overflow {
                        stats.garbage(self.len + head.len() + 1);
                        self.len = 0;
                        self.overflow = false;
                    } else if self.len == 0 {
                        // Whole line inside this chunk: parse it in place, no copy.
                        Self::finish_line(head, 1, stats, on_line);
                    } else if self.append(head, stats) {
                        let len = self.len;
                        self.len = 0;
                        Self::finish_line(self.buf.get(..len).unwrap_or(&[]), 1, stats, on_line);
                    } else {
                        stats.garbage(self.len + 1);
                        self.len = 0;
                        self.overflow = false;
                    }
                }
                None => {
                    if !self.overflow {
                        self.append(rest, stats);
                    } else {
                        stats.garbage(rest.len());
                    }
                    rest = &[];
                }
            }
        }
    }

    /// End of input: an unterminated last line is parsed as if terminated.
    pub(crate) fn finish(
        &mut self,
        stats: &mut FramerStats,
        on_line: &mut dyn FnMut(&[u8], &mut FramerStats) -> LineVerdict,
    ) {
        let len = self.len;
        self.len = 0;
        if self.overflow {
            self.overflow = false;
            stats.garbage(len);
        } else if len > 0 {
            Self::finish_line(self.buf.get(..len).unwrap_or(&[]), 0, stats, on_line);
        }
    }

    /// Appends to the line buffer; on overflow counts the line as too long, keeps only the
    /// bytes already buffered as pending (they become garbage at the terminator) and returns
    /// false.
    fn append(&mut self, bytes: &[u8], stats: &mut FramerStats) -> bool {
        match self.buf.get_mut(self.len..self.len + bytes.len()) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.len += bytes.len();
                true
            }
            None => {
                self.overflow = true;
                bump(&mut stats.too_long);
                stats.garbage(bytes.len());
                false
            }
        }
    }

    fn finish_line(
        line: &[u8],
        terminator: usize,
        stats: &mut FramerStats,
        on_line: &mut dyn FnMut(&[u8], &mut FramerStats) -> LineVerdict,
    ) {
        let wire = line.len() + terminator;
        if line.len() > N {
            bump(&mut stats.too_long);
            stats.garbage(wire);
            return;
        }
        if line.iter().all(|b| b.is_ascii_whitespace()) {
            // Blank lines (the LF of a CR LF pair included) are part of the framing.
            stats.accepted(wire);
            return;
        }
        match on_line(line, stats) {
            LineVerdict::Accepted => stats.accepted(wire),
            LineVerdict::Malformed => {
                bump(&mut stats.malformed);
                stats.garbage(wire);
            }
        }
    }
}

pub(crate) const fn hex_value(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Decodes an even-length hex string into `out`; returns the byte count, or None on a bad
/// digit, an odd length, or too many digits for `out`.
pub(crate) fn decode_hex(hex: &[u8], out: &mut [u8]) -> Option<usize> {
    if !hex.len().is_multiple_of(2) {
        return None;
    }
    let n = hex.len() / 2;
    let dst = out.get_mut(..n)?;
    for (d, pair) in dst.iter_mut().zip(hex.chunks_exact(2)) {
        let hi = hex_value(*pair.first()?)?;
        let lo = hex_value(*pair.get(1)?)?;
        *d = (hi << 4) | lo;
    }
    Some(n)
}

/// Big-endian unsigned value of a hex string of at most 16 digits.
pub(crate) fn hex_u64(hex: &[u8]) -> Option<u64> {
    if hex.is_empty() || hex.len() > 16 {
        return None;
    }
    hex.iter()
        .try_fold(0u64, |acc, &c| Some((acc << 4) | u64::from(hex_value(c)?)))
}

/// Unsigned decimal, no sign, at most 19 digits.
pub(crate) fn dec_u64(digits: &[u8]) -> Option<u64> {
    if digits.is_empty() || digits.len() > 19 {
        return None;
    }
    digits.iter().try_fold(0u64, |acc, &c| {
        c.is_ascii_digit().then(|| acc * 10 + u64::from(c - b'0'))
    })
}

/// `<unix seconds>[.<fraction>]` (dump978-fa `t=`, millisecond resolution in practice) as
/// 12 MHz ticks since the Unix epoch, exact in integer arithmetic. Fraction digits past the
/// ninth are ignored.
pub(crate) fn unix_seconds_to_ticks(text: &[u8]) -> Option<u64> {
    let (whole, frac) = match text.iter().position(|&c| c == b'.') {
        Some(dot) => (text.get(..dot)?, text.get(dot + 1..)?),
        None => (text, &[][..]),
    };
    let seconds = dec_u64(whole)?;
    let mut nanos: u64 = 0;
    let mut scale: u64 = 1_000_000_000;
    for &c in frac {
        if !c.is_ascii_digit() {
            return None;
        }
        if scale > 1 {
            scale /= 10;
            nanos += u64::from(c - b'0') * scale;
        }
    }
    seconds
        .checked_mul(TICKS_PER_SECOND)?
        .checked_add(nanos * TICKS_PER_SECOND / 1_000_000_000)
}

/// Splits the text after a frame's first `;` into trimmed `key=value` pairs (empty pieces
/// are skipped, pieces without `=` are reported with an empty value).
pub(crate) fn suffix_pairs(rest: &[u8]) -> impl Iterator<Item = (&[u8], &[u8])> {
    rest.split(|&c| c == b';')
        .map(trim)
        .filter(|piece| !piece.is_empty())
        .map(|piece| match piece.iter().position(|&c| c == b'=') {
            Some(eq) => (
                trim(piece.get(..eq).unwrap_or(&[])),
                trim(piece.get(eq + 1..).unwrap_or(&[])),
            ),
            None => (piece, &[][..]),
        })
}

pub(crate) fn trim(mut s: &[u8]) -> &[u8] {
    while let [first, rest @ ..] = s {
        if first.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    while let [rest @ .., last] = s {
        if last.is_ascii_whitespace() {
            s = rest;
        } else {
            break;
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unix_seconds_convert_exactly() {
        assert_eq!(unix_seconds_to_ticks(b"1"), Some(12_000_000));
        assert_eq!(
            unix_seconds_to_ticks(b"1700000000.123"),
            Some(1_700_000_000 * 12_000_000 + 1_476_000)
        );
        assert_eq!(unix_seconds_to_ticks(b"1.5x"), None);
        assert_eq!(unix_seconds_to_ticks(b""), None);
    }

    #[test]
    fn hex_decoding_rejects_bad_digits_and_odd_lengths() {
        let mut out = [0u8; 4];
        assert_eq!(decode_hex(b"0aFf", &mut out), Some(2));
        assert_eq!(&out[..2], &[0x0a, 0xff]);
        assert_eq!(decode_hex(b"0g", &mut out), None);
        assert_eq!(decode_hex(b"abc", &mut out), None);
        assert_eq!(decode_hex(b"0011223344", &mut out), None);
    }

    #[test]
    fn suffixes_split_and_trim() {
        let pairs: heapless::Vec<(&[u8], &[u8]), 4> = suffix_pairs(b" rs=3; ss=A2;;x ").collect();
        assert_eq!(pairs.len(), 3);
        assert_eq!(pairs[0], (&b"rs"[..], &b"3"[..]));
        assert_eq!(pairs[1], (&b"ss"[..], &b"A2"[..]));
        assert_eq!(pairs[2], (&b"x"[..], &b""[..]));
    }
}
