//! GDL 90 framer (Garmin GDL 90 Data Interface Specification 560-1058-00 Rev A, §2.2).
//!
//! A frame is `0x7E <stuffed ID + data + FCS> 0x7E`; inside, `0x7D` and `0x7E` travel as
//! `0x7D, byte ^ 0x20`. The FCS is the ICD's CRC-CCITT (§2.2.3): table from polynomial 0x1021,
//! initial value 0, no final XOR, and the ICD's own update
//! `crc = table[crc >> 8] ^ (crc << 8) ^ byte` (NOT the XMODEM update), sent least significant
//! byte first. Frames with a bad FCS are counted and dropped. Frames whose message ID has the
//! MSB set are passed on although §2.2.1 reserves that bit: Stratux sends its heartbeat as
//! 0xCC, and the message decoder counts such IDs as unknown. Back-to-back frames may share or
//! double their flags.

use super::{bump, Frame, FrameKind, FramerStats, GDL90_MAX_LEN};

const FLAG: u8 = 0x7E;
const CONTROL_ESCAPE: u8 = 0x7D;
const STUFF_XOR: u8 = 0x20;
/// ID + two FCS bytes.
const MIN_FRAME: usize = 3;

/// The ICD's CRC table (§2.2.3 `crcInit`), built at compile time.
const FCS_TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = (crc << 1) ^ if crc & 0x8000 != 0 { 0x1021 } else { 0 };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// GDL 90 FCS of an unstuffed message (ID + data), as the ICD §2.2.3 `crcCompute` computes it.
pub fn gdl90_fcs(message: &[u8]) -> u16 {
    message.iter().fold(0u16, |crc, &b| {
        FCS_TABLE[usize::from(crc >> 8)] ^ (crc << 8) ^ u16::from(b)
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Before the first flag: bytes are noise.
    Seek,
    /// After a flag, collecting a frame.
    InFrame,
    /// The frame grew past [`GDL90_MAX_LEN`]: skipping to the next flag.
    Overlong,
}

/// Push-based GDL 90 framer; see the module documentation.
#[derive(Debug, Clone)]
pub struct Gdl90Framer {
    state: State,
    buf: [u8; GDL90_MAX_LEN],
    len: usize,
    /// Wire bytes since the opening flag (the flag itself is counted when it is seen).
    wire: usize,
    escape_pending: bool,
    stats: FramerStats,
}

impl Default for Gdl90Framer {
    fn default() -> Self {
        Self::new()
    }
}

impl Gdl90Framer {
    pub const fn new() -> Self {
        Gdl90Framer {
            state: State::Seek,
            buf: [0; GDL90_MAX_LEN],
            len: 0,
            wire: 0,
            escape_pending: false,
            stats: FramerStats::new(),
        }
    }

    pub fn stats(&self) -> &FramerStats {
        &self.stats
    }

    pub fn pending_bytes(&self) -> usize {
        self.wire
    }

    /// End of input: bytes after the last flag are an unterminated frame.
    pub fn finish<F: FnMut(Frame<'_>)>(&mut self, _sink: F) {
        if self.wire > 0 {
            if self.state == State::InFrame {
                bump(&mut self.stats.truncated);
            }
            self.stats.garbage(self.wire);
        }
        self.reset_frame();
    }

    pub fn push<F: FnMut(Frame<'_>)>(&mut self, input: &[u8], mut sink: F) {
        self.stats.bytes = self.stats.bytes.saturating_add(input.len() as u64);
        for &b in input {
            if b == FLAG {
                self.on_flag(&mut sink);
                continue;
            }
            match self.state {
                State::Seek => {
                    // One resync per run of noise before a flag.
                    if self.wire == 0 {
                        bump(&mut self.stats.resyncs);
                    }
                    self.wire += 1;
                }
                State::Overlong => self.wire += 1,
                State::InFrame => {
                    self.wire += 1;
                    let byte = if self.escape_pending {
                        self.escape_pending = false;
                        bump(&mut self.stats.unstuffed);
                        b ^ STUFF_XOR
                    } else if b == CONTROL_ESCAPE {
                        self.escape_pending = true;
                        continue;
                    } else {
                        b
                    };
                    match self.buf.get_mut(self.len) {
                        Some(slot) => {
                            *slot = byte;
                            self.len += 1;
                        }
                        None => {
                            bump(&mut self.stats.too_long);
                            self.state = State::Overlong;
                        }
                    }
                }
            }
        }
    }

    fn reset_frame(&mut self) {
        self.len = 0;
        self.wire = 0;
        self.escape_pending = false;
    }

    fn on_flag<F: FnMut(Frame<'_>)>(&mut self, sink: &mut F) {
        match self.state {
            State::Seek => {
                self.stats.garbage(self.wire);
                self.stats.accepted(1);
            }
            State::Overlong => {
                self.stats.garbage(self.wire);
                self.stats.accepted(1);
            }
            State::InFrame => {
                let wire = self.wire + 1;
                if self.len == 0 && !self.escape_pending {
                    // Flag right after a flag: inter-frame fill.
                    self.stats.accepted(1);
                } else if self.escape_pending || self.len < MIN_FRAME {
                    // `7D 7E` aborts a frame (HDLC); a frame shorter than ID + FCS is cut.
                    bump(&mut self.stats.truncated);
                    self.stats.garbage(self.wire);
                    self.stats.accepted(1);
                } else {
                    let frame = self.buf.get(..self.len).unwrap_or(&[]);
                    let (message, fcs) = frame.split_at(frame.len().saturating_sub(2));
                    let fcs_ok = match *fcs {
                        [lo, hi] => gdl90_fcs(message) == u16::from_le_bytes([lo, hi]),
                        _ => false,
                    };
                    if !fcs_ok {
                        bump(&mut self.stats.bad_fcs);
                        self.stats.garbage(self.wire);
                        self.stats.accepted(1);
                    } else {
                        self.stats.emitted(FrameKind::Gdl90, wire);
                        sink(Frame {
                            kind: FrameKind::Gdl90,
                            timestamp: None,
                            signal: None,
                            rssi: None,
                            errors: None,
                            data: message,
                        });
                    }
                }
            }
        }
        // Every flag closes what came before and opens the next frame.
        self.state = State::InFrame;
        self.reset_frame();
    }
}

super::impl_framer_trait!(Gdl90Framer);
