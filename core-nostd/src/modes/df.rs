//! Bodies of the surveillance, ACAS and Comm-B downlink formats (Annex 10 Vol. IV
//! §3.1.2.8.2 DF0, §3.1.2.8.3 DF16, §3.1.2.6.5 DF4, §3.1.2.6.7 DF5, §3.1.2.6.6 DF20/21):
//! the fields of the first 32 bits, shared by the short and long forms.

use super::altitude::{decode_ac13, Squawk};

/// VS of DF0/16: whether the aircraft says it is on the ground.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VerticalStatus {
    Airborne,
    Ground,
}

/// DF0 / DF16 fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcasBody {
    pub vs: VerticalStatus,
    /// CC (DF0 only): cross-link capability.
    pub cc: bool,
    /// SL: ACAS sensitivity level (0 = inoperative).
    pub sl: u8,
    /// RI: reply information (ACAS capability / maximum airspeed class).
    pub ri: u8,
    /// The raw 13-bit AC field.
    pub ac13: u16,
    /// Decoded AC field, feet.
    pub altitude_ft: Option<i32>,
}

/// FS of DF4/5/20/21 (0-7): airborne/ground, alert, SPI.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlightStatus(pub u8);

impl FlightStatus {
    /// `Some(true)` on the ground, `Some(false)` airborne, `None` when FS does not say.
    pub fn on_ground(self) -> Option<bool> {
        match self.0 {
            0 | 2 => Some(false),
            1 | 3 => Some(true),
            _ => None,
        }
    }
    /// Alert: the Mode A code changed (FS 2, 3, 4).
    pub fn alert(self) -> bool {
        matches!(self.0, 2..=4)
    }
    /// Special position identification (FS 4, 5).
    pub fn spi(self) -> bool {
        matches!(self.0, 4 | 5)
    }
}

/// DF4/5/20/21 fields.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurveillanceBody {
    pub fs: FlightStatus,
    /// DR: downlink request.
    pub dr: u8,
    /// UM: utility message.
    pub um: u8,
    /// The raw 13-bit AC (DF4/20) or ID (DF5/21) field.
    pub code13: u16,
    /// DF4/20: decoded altitude, feet.
    pub altitude_ft: Option<i32>,
    /// DF5/21: identity.
    pub squawk: Option<Squawk>,
}

/// DF20/21: surveillance fields plus the 56-bit MB (a Comm-B register, see `commb`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommBBody {
    pub surveillance: SurveillanceBody,
    pub mb: [u8; 7],
}

#[inline]
fn head(frame: &[u8; 7]) -> u32 {
    u32::from_be_bytes([frame[0], frame[1], frame[2], frame[3]])
}

/// Bits `first..first+len-1` (1 = first bit) of the 32-bit head.
#[inline]
fn field(word: u32, first: u32, len: u32) -> u32 {
    (word >> (33 - first - len)) & ((1u32 << len) - 1)
}

pub(super) fn acas(frame: &[u8; 7]) -> AcasBody {
    let w = head(frame);
    let ac13 = field(w, 20, 13) as u16;
    AcasBody {
        vs: if field(w, 6, 1) == 1 {
            VerticalStatus::Ground
        } else {
            VerticalStatus::Airborne
        },
        cc: field(w, 7, 1) == 1,
        sl: field(w, 9, 3) as u8,
        ri: field(w, 14, 4) as u8,
        ac13,
        altitude_ft: decode_ac13(ac13),
    }
}

pub(super) fn surveillance(frame: &[u8; 7], altitude: bool) -> SurveillanceBody {
    let w = head(frame);
    let code13 = field(w, 20, 13) as u16;
    SurveillanceBody {
        fs: FlightStatus(field(w, 6, 3) as u8),
        dr: field(w, 9, 5) as u8,
        um: field(w, 14, 6) as u8,
        code13,
        altitude_ft: if altitude { decode_ac13(code13) } else { None },
        squawk: if altitude {
            None
        } else {
            Some(Squawk::from_id13(code13))
        },
    }
}

pub(super) fn comm_b(head_bytes: &[u8; 7], mb: [u8; 7], altitude: bool) -> CommBBody {
    CommBBody {
        surveillance: surveillance(head_bytes, altitude),
        mb,
    }
}
