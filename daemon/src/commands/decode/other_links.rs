//! UAT downlinks and GDL 90 messages in `trajaird decode`.
//!
//! The core's `uat` and `gdl90` decoders are being written on the `framing` branch; until
//! they land, frames of these kinds are counted (`uat_downlinks`, `gdl90_messages`) but not
//! decoded, and no JSON line is printed for them.
use std::io::Write;

use trajair_core::framing::Frame;

use super::Decoder;

pub fn uat_downlink<W: Write>(decoder: &mut Decoder<W>, _frame: &Frame<'_>) {
    decoder.counts.uat_downlinks += 1;
}

pub fn gdl90<W: Write>(decoder: &mut Decoder<W>, _frame: &Frame<'_>) {
    decoder.counts.gdl90_messages += 1;
}
