//! Mode-S Beast binary framer.
//!
//! Wire format (Jetvision wiki "Mode-S Beast: Data Output Formats"; `docs/reference/adsb.md`
//! §1.4): `0x1a <type> <6-byte big-endian 12 MHz timestamp> <signal byte> <payload>`, where
//! every `0x1a` after the type byte is doubled. Types: `'1'` Mode A/C (2 bytes), `'2'` Mode S
//! short (7), `'3'` Mode S long (14), `'4'` status (6-byte timestamp, unused byte, DIP
//! switches, timestamp error: recognised, counted, not emitted).
//!
//! UAT extension (ADSBee firmware, `firmware/common/comms/beast/beast_utils.{hh,cpp}`):
//! `0x1a 0xEC <subtype> <6-byte timestamp> <signal byte> <payload>` with subtype `'s'` (basic
//! downlink, 30 bytes = 18 data + 12 Reed-Solomon parity), `'l'` (long downlink, 48 = 34 + 14)
//! or `'u'` (uplink, 552 bytes as sent on air: 6 interleaved blocks of 72 data + 20 parity).
//! The subtype byte is not escaped; everything after it is. We emit the data bytes only (the
//! Reed-Solomon code is systematic, so they come first; uplinks are de-interleaved). Parity is
//! not checked here: the firmware only forwards frames its FEC accepted.
//!
//! Resync: a lone `0x1a` inside a frame (one not doubled) starts a new frame; the bytes before
//! it are counted as a truncated frame. Outside a frame we wait for `0x1a` + a known type.

use super::{bump, Frame, FrameKind, FramerStats, UAT_LONG_LEN, UAT_SHORT_LEN, UAT_UPLINK_LEN};

const ESC: u8 = 0x1a;
/// Beast type byte of the ADSBee UAT extension.
pub const BEAST_TYPE_UAT: u8 = 0xEC;
/// Timestamp (6) + signal (1).
const HEADER_LEN: usize = 7;
const UAT_UPLINK_WIRE_LEN: usize = 552;
const UAT_UPLINK_BLOCKS: usize = 6;
/// 72 data + 20 parity bytes per block: 6 x 92 = 552 on air.
const _: () = assert!(UAT_UPLINK_BLOCKS * 92 == UAT_UPLINK_WIRE_LEN);
const UAT_UPLINK_BLOCK_DATA: usize = 72;
/// Largest unescaped body: header + an on-air uplink.
const MAX_BODY: usize = HEADER_LEN + UAT_UPLINK_WIRE_LEN;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// Between frames: waiting for `0x1a`.
    Seek,
    /// Saw `0x1a`: the next byte is the type.
    Type,
    /// Saw `0x1a 0xEC`: the next byte is the UAT subtype.
    UatSubtype,
    /// Reading the escaped body.
    Body,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Body {
    ModeAc,
    ModeSShort,
    ModeSLong,
    Status,
    UatShort,
    UatLong,
    UatUplink,
}

impl Body {
    const fn len(self) -> usize {
        HEADER_LEN
            + match self {
                Body::ModeAc | Body::Status => 2,
                Body::ModeSShort => 7,
                Body::ModeSLong => 14,
                Body::UatShort => 30,
                Body::UatLong => 48,
                Body::UatUplink => UAT_UPLINK_WIRE_LEN,
            }
    }
}

/// Push-based Beast framer; see the module documentation.
#[derive(Debug, Clone)]
pub struct BeastFramer {
    state: State,
    body: Body,
    /// Unescaped body bytes of the frame in progress.
    buf: [u8; MAX_BODY],
    len: usize,
    /// Wire bytes of the frame in progress (from its `0x1a`), for byte accounting.
    wire: usize,
    /// The previous body byte was a `0x1a` waiting for its twin.
    escape_pending: bool,
    /// Inside a run of discarded bytes (so one run counts as one resync).
    in_garbage: bool,
    uplink: [u8; UAT_UPLINK_LEN],
    stats: FramerStats,
}

impl Default for BeastFramer {
    fn default() -> Self {
        Self::new()
    }
}

impl BeastFramer {
    pub const fn new() -> Self {
        BeastFramer {
            state: State::Seek,
            body: Body::ModeAc,
            buf: [0; MAX_BODY],
            len: 0,
            wire: 0,
            escape_pending: false,
            in_garbage: false,
            uplink: [0; UAT_UPLINK_LEN],
            stats: FramerStats::new(),
        }
    }

    pub fn stats(&self) -> &FramerStats {
        &self.stats
    }

    /// Wire bytes held in a partial frame.
    pub fn pending_bytes(&self) -> usize {
        match self.state {
            State::Seek => 0,
            _ => self.wire,
        }
    }

    /// End of input: a partial frame is counted as truncated.
    pub fn finish<F: FnMut(Frame<'_>)>(&mut self, _sink: F) {
        if self.state != State::Seek {
            bump(&mut self.stats.truncated);
            self.stats.garbage(self.wire);
            self.state = State::Seek;
            self.wire = 0;
        }
    }

    pub fn push<F: FnMut(Frame<'_>)>(&mut self, input: &[u8], mut sink: F) {
        self.stats.bytes = self.stats.bytes.saturating_add(input.len() as u64);
        let mut i = 0;
        while let Some(&b) = input.get(i) {
            i += 1;
            match self.state {
                State::Seek => {
                    if b == ESC {
                        // Fast path: a whole Mode S / A/C frame with no escape in its body,
                        // already in the input, goes out straight from the input.
                        let body = match input.get(i) {
                            Some(b'1') => Some(Body::ModeAc),
                            Some(b'2') => Some(Body::ModeSShort),
                            Some(b'3') => Some(Body::ModeSLong),
                            _ => None,
                        };
                        if let Some(body) = body {
                            let need = body.len();
                            if let Some(whole) = input.get(i + 1..i + 1 + need) {
                                if !whole.contains(&ESC) {
                                    i += 1 + need;
                                    self.in_garbage = false;
                                    emit(
                                        &mut self.stats,
                                        &mut self.uplink,
                                        body,
                                        whole,
                                        need + 2,
                                        &mut sink,
                                    );
                                    continue;
                                }
                            }
                        }
                        self.state = State::Type;
                        self.wire = 1;
                    } else {
                        self.discard(1);
                    }
                }
                State::Type => self.on_type(b),
                State::UatSubtype => {
                    self.wire += 1;
                    let body = match b {
                        b's' => Some(Body::UatShort),
                        b'l' => Some(Body::UatLong),
                        b'u' => Some(Body::UatUplink),
                        _ => None,
                    };
                    match body {
                        Some(body) => self.start_body(body),
                        None => {
                            let n = self.wire;
                            self.state = State::Seek;
                            self.discard(n);
                        }
                    }
                }
                State::Body => {
                    // Fast path: a whole escape-free body already in the input is emitted
                    // straight from it, with no copy.
                    if self.len == 0 && !self.escape_pending {
                        let need = self.body.len();
                        if let Some(whole) = input.get(i - 1..i - 1 + need) {
                            if !whole.contains(&ESC) {
                                self.wire += need;
                                i += need - 1;
                                let wire = self.end_frame();
                                emit(
                                    &mut self.stats,
                                    &mut self.uplink,
                                    self.body,
                                    whole,
                                    wire,
                                    &mut sink,
                                );
                                continue;
                            }
                        }
                    }
                    self.on_body_byte(b, &mut sink);
                }
            }
        }
    }

    fn discard(&mut self, n: usize) {
        self.stats.garbage(n);
        if !self.in_garbage {
            self.in_garbage = true;
            bump(&mut self.stats.resyncs);
        }
    }

    /// `b` follows a frame-start `0x1a` (already counted in `self.wire`).
    fn on_type(&mut self, b: u8) {
        self.wire += 1;
        let body = match b {
            b'1' => Some(Body::ModeAc),
            b'2' => Some(Body::ModeSShort),
            b'3' => Some(Body::ModeSLong),
            b'4' => Some(Body::Status),
            BEAST_TYPE_UAT => {
                self.state = State::UatSubtype;
                return;
            }
            _ => None,
        };
        match body {
            Some(body) => self.start_body(body),
            None => {
                // `1a 1a` outside a frame is an escaped data byte of a frame we never saw the
                // start of; any other unknown type (readsb 0xe3/0xe4, Radarcape '5'...) is
                // skipped up to the next frame start.
                let n = self.wire;
                self.state = State::Seek;
                self.discard(n);
            }
        }
    }

    fn start_body(&mut self, body: Body) {
        self.state = State::Body;
        self.body = body;
        self.len = 0;
        self.escape_pending = false;
    }

    fn on_body_byte<F: FnMut(Frame<'_>)>(&mut self, b: u8, sink: &mut F) {
        if self.escape_pending {
            self.escape_pending = false;
            if b != ESC {
                // A lone 0x1a: the frame in progress was cut short and a new one starts at
                // that 0x1a, with `b` as its type byte.
                bump(&mut self.stats.truncated);
                bump(&mut self.stats.resyncs);
                self.stats.garbage(self.wire - 1);
                self.wire = 1;
                self.state = State::Type;
                self.on_type(b);
                return;
            }
            bump(&mut self.stats.escapes);
            self.wire += 1;
        } else if b == ESC {
            self.escape_pending = true;
            self.wire += 1;
            return;
        } else {
            self.wire += 1;
        }
        if let Some(slot) = self.buf.get_mut(self.len) {
            *slot = b;
        }
        self.len += 1;
        if self.len >= self.body.len() {
            let wire = self.end_frame();
            let len = self.body.len().min(self.buf.len());
            emit(
                &mut self.stats,
                &mut self.uplink,
                self.body,
                &self.buf[..len],
                wire,
                sink,
            );
        }
    }

    /// Back to seeking after a complete frame; returns the frame's wire length.
    fn end_frame(&mut self) -> usize {
        let wire = self.wire;
        self.state = State::Seek;
        self.wire = 0;
        self.len = 0;
        self.in_garbage = false;
        wire
    }
}

/// Emits one whole unescaped body.
fn emit<F: FnMut(Frame<'_>)>(
    stats: &mut FramerStats,
    uplink: &mut [u8; UAT_UPLINK_LEN],
    kind: Body,
    body: &[u8],
    wire: usize,
    sink: &mut F,
) {
    let (header, payload) = body.split_at(HEADER_LEN.min(body.len()));
    let timestamp = header
        .iter()
        .take(6)
        .fold(0u64, |acc, &x| (acc << 8) | u64::from(x));
    let signal = header.get(6).copied();
    let (kind, data): (FrameKind, &[u8]) = match kind {
        Body::Status => {
            bump(&mut stats.status);
            stats.accepted(wire);
            return;
        }
        Body::ModeAc => (FrameKind::ModeAc, payload),
        Body::ModeSShort => (FrameKind::ModeSShort, payload),
        Body::ModeSLong => (FrameKind::ModeSLong, payload),
        Body::UatShort => (
            FrameKind::UatDownlink,
            payload.get(..UAT_SHORT_LEN).unwrap_or(payload),
        ),
        Body::UatLong => (
            FrameKind::UatDownlink,
            payload.get(..UAT_LONG_LEN).unwrap_or(payload),
        ),
        Body::UatUplink => {
            deinterleave_uplink(payload, uplink);
            stats.emitted(FrameKind::UatUplink, wire);
            sink(Frame {
                kind: FrameKind::UatUplink,
                timestamp: Some(timestamp),
                signal,
                rssi: None,
                errors: None,
                data: uplink,
            });
            return;
        }
    };
    stats.emitted(kind, wire);
    sink(Frame {
        kind,
        timestamp: Some(timestamp),
        signal,
        rssi: None,
        errors: None,
        data,
    });
}

/// On air, uplink byte `j` of block `b` is sent at position `j * 6 + b`; each 92-byte block
/// holds 72 data bytes then 20 parity bytes (DO-282B; dump978 `fec.cc`).
fn deinterleave_uplink(wire: &[u8], out: &mut [u8; UAT_UPLINK_LEN]) {
    for block in 0..UAT_UPLINK_BLOCKS {
        for j in 0..UAT_UPLINK_BLOCK_DATA {
            let src = wire
                .get(j * UAT_UPLINK_BLOCKS + block)
                .copied()
                .unwrap_or(0);
            if let Some(dst) = out.get_mut(block * UAT_UPLINK_BLOCK_DATA + j) {
                *dst = src;
            }
        }
    }
}

super::impl_framer_trait!(BeastFramer);
