//! The streaming link decoder (`docs/link.md`, "Receiving"): takes the line's bytes in any
//! chunks, cuts them at every 0x00 delimiter, and checks and decodes each candidate frame
//! (COBS, length, CRC-32, version, postcard message). Nothing is fatal: after noise it
//! resynchronises at the next delimiter, and every candidate lands in exactly one counter of
//! [`LinkStats`]. Fixed memory: one [`super::MAX_FRAME`]-sized buffer, decoded in place.
use serde::de::DeserializeOwned;

use super::{cobs, decode_payload, LinkError, DELIMITER, MAX_PAYLOAD};

/// Bytes between two delimiters that the decoder holds (a full payload's COBS encoding).
const BLOCK_CAP: usize = cobs::max_encoded_len(MAX_PAYLOAD);

/// What the decoder has seen. Every non-empty candidate frame (bytes between two delimiters)
/// is counted once: `candidates() == frames_ok + cobs_errors + runts + oversize +
/// crc_rejects + version_mismatches + decode_errors`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Bytes pushed.
    pub bytes: u64,
    pub frames_ok: u32,
    pub cobs_errors: u32,
    pub runts: u32,
    pub oversize: u32,
    pub crc_rejects: u32,
    pub version_mismatches: u32,
    pub decode_errors: u32,
}

impl LinkStats {
    /// Candidate frames seen (every outcome).
    pub fn candidates(&self) -> u32 {
        self.frames_ok + self.rejected()
    }

    /// Candidate frames rejected, for any reason.
    pub fn rejected(&self) -> u32 {
        self.cobs_errors + self.runts + self.oversize + self.crc_rejects + self.version_mismatches + self.decode_errors
    }

    fn count(&mut self, e: &LinkError) {
        let c = match e {
            LinkError::Cobs(_) => &mut self.cobs_errors,
            LinkError::Runt { .. } => &mut self.runts,
            LinkError::Oversize | LinkError::TooLong => &mut self.oversize,
            LinkError::Crc { .. } => &mut self.crc_rejects,
            LinkError::Version { .. } => &mut self.version_mismatches,
            LinkError::Decode => &mut self.decode_errors,
        };
        *c = c.wrapping_add(1);
    }
}

/// Push-based decoder of one direction of the link.
pub struct LinkDecoder {
    buf: [u8; BLOCK_CAP],
    len: usize,
    /// The current candidate overflowed the buffer: drop it at its delimiter.
    overflow: bool,
    stats: LinkStats,
}

impl Default for LinkDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl LinkDecoder {
    pub const fn new() -> Self {
        LinkDecoder { buf: [0; BLOCK_CAP], len: 0, overflow: false, stats: LinkStats { bytes: 0, frames_ok: 0, cobs_errors: 0, runts: 0, oversize: 0, crc_rejects: 0, version_mismatches: 0, decode_errors: 0 } }
    }

    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// Bytes of the current, unterminated candidate.
    pub fn pending_bytes(&self) -> usize {
        self.len
    }

    /// Forgets a partial candidate (e.g. the line was reopened); counters stay.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Feeds bytes; `sink` gets every candidate frame's outcome, in order (a message, or
    /// why the candidate was dropped; the drop is counted before the call).
    pub fn push<M: DeserializeOwned, F: FnMut(Result<M, LinkError>)>(&mut self, bytes: &[u8], mut sink: F) {
        self.stats.bytes = self.stats.bytes.wrapping_add(bytes.len() as u64);
        for &b in bytes {
            if b != DELIMITER {
                if self.len < BLOCK_CAP {
                    self.buf[self.len] = b;
                    self.len += 1;
                } else {
                    self.overflow = true;
                }
                continue;
            }
            let outcome = if self.overflow {
                Some(Err(LinkError::Oversize))
            } else if self.len == 0 {
                None
            } else {
                Some(self.check::<M>())
            };
            self.len = 0;
            self.overflow = false;
            if let Some(r) = outcome {
                match &r {
                    Ok(_) => self.stats.frames_ok = self.stats.frames_ok.wrapping_add(1),
                    Err(e) => self.stats.count(e),
                }
                sink(r);
            }
        }
    }

    fn check<M: DeserializeOwned>(&mut self) -> Result<M, LinkError> {
        let block = &mut self.buf[..self.len];
        let n = cobs::decode_in_place(block).map_err(LinkError::Cobs)?;
        if n > MAX_PAYLOAD {
            return Err(LinkError::Oversize);
        }
        decode_payload(&block[..n])
    }
}
