//! Comm-B registers carried in the 56-bit MB field of DF20/21 (ICAO Doc 9871 Appendix A,
//! Tables A-2-16 BDS 1,0, A-2-23 BDS 1,7, A-2-32 BDS 2,0, A-2-48 BDS 3,0, A-2-64 BDS 4,0,
//! A-2-80 BDS 5,0, A-2-96 BDS 6,0). BDS 3,0, the ACAS resolution advisory report (Annex 10
//! Vol. IV §4.3.8.4.2.2, TCAS layout, as "The 1090 MHz Riddle" ch. "ACAS" restates it), is
//! also the MV of a DF16 coordination reply and, from bit 9 on, the ME of the ES type code 28
//! subtype 2 RA broadcast ([`acas_ra_report`]).
//!
//! A DF20/21 reply does not say which register it carries: only BDS 1,0, 2,0 and 3,0
//! announce themselves in their first byte. The register decoders below read the layout
//! they are given. [`candidates`] is a cheap, conservative plausibility screen (status bits
//! against their fields, reserved bits zero, physical ranges) that lists the registers an
//! MB could be; it is not pyModeS's inference and does not try to break ties.

use super::altitude::decode_ac13;
use super::callsign::Callsign;

/// MB bits `first..first+len-1` (1 = first MB bit, as Doc 9871 numbers them).
#[inline]
fn bits(mb: u64, first: u32, len: u32) -> u32 {
    ((mb >> (57 - first - len)) & ((1u64 << len) - 1)) as u32
}

#[inline]
fn flag(mb: u64, at: u32) -> bool {
    bits(mb, at, 1) == 1
}

#[inline]
fn word(mb: &[u8; 7]) -> u64 {
    u64::from_be_bytes([0, mb[0], mb[1], mb[2], mb[3], mb[4], mb[5], mb[6]])
}

/// A status bit followed by a sign bit and `len` magnitude bits, two's complement.
#[inline]
fn signed_with_status(mb: u64, status_at: u32, len: u32) -> Option<i32> {
    if !flag(mb, status_at) {
        return None;
    }
    let raw = bits(mb, status_at + 1, len + 1) as i32;
    Some(if raw >= 1 << len {
        raw - (1 << (len + 1))
    } else {
        raw
    })
}

#[inline]
fn unsigned_with_status(mb: u64, status_at: u32, len: u32) -> Option<u32> {
    flag(mb, status_at).then(|| bits(mb, status_at + 1, len))
}

/// The register number a self-identifying MB announces in its first byte (0x10, 0x20 or
/// 0x30), as `(x, y)` for BDS x,y.
pub fn announced_register(mb: &[u8; 7]) -> Option<(u8, u8)> {
    match mb[0] {
        0x10 => Some((1, 0)),
        0x20 => Some((2, 0)),
        0x30 => Some((3, 0)),
        _ => None,
    }
}

/// BDS 2,0 aircraft identification: `Some` when the first byte is 0x20 and all eight
/// characters are in the character set.
pub fn bds20_identification(mb: &[u8; 7]) -> Option<Callsign> {
    if mb[0] != 0x20 {
        return None;
    }
    let callsign = Callsign::from_bits(word(mb) & 0xFFFF_FFFF_FFFF);
    callsign.is_valid().then_some(callsign)
}

/// BDS 1,0 data link capability report (Doc 9871 Table A-2-16).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bds10 {
    /// Configuration (continuation) flag, MB bit 9.
    pub configuration: bool,
    /// Overlay command capability, bit 15.
    pub overlay_command_capability: bool,
    /// ACAS operational, bit 16.
    pub acas_operational: bool,
    /// Mode S subnetwork version number, bits 17-23.
    pub subnetwork_version: u8,
    /// Transponder enhanced protocol indicator (level 5), bit 24.
    pub level5: bool,
    /// Mode S specific services capability, bit 25.
    pub specific_services: bool,
    /// Uplink ELM average throughput, bits 26-28.
    pub uplink_elm_throughput: u8,
    /// Downlink ELM throughput, bits 29-32.
    pub downlink_elm_throughput: u8,
    /// Aircraft identification capability, bit 33.
    pub identification_capability: bool,
    /// Squitter capability subfield, bit 34.
    pub squitter_capability: bool,
    /// Surveillance identifier code capability, bit 35.
    pub surveillance_identifier_code: bool,
    /// Common usage GICB capability report changed, bit 36.
    pub common_usage_gicb_capability: bool,
    /// ACAS hybrid surveillance capability, bit 37.
    pub acas_hybrid_surveillance: bool,
    /// ACAS generates resolution advisories, bit 38.
    pub acas_resolution_advisory: bool,
    /// ACAS RTCA DO-185 version, bits 39-40.
    pub acas_rtca_version: u8,
    /// Data terminal equipment subaddress status, bits 41-56.
    pub dte_status: u16,
}

/// BDS 1,0: `Some` when the first byte is 0x10.
pub fn bds10_capability(mb: &[u8; 7]) -> Option<Bds10> {
    if mb[0] != 0x10 {
        return None;
    }
    let w = word(mb);
    Some(Bds10 {
        configuration: flag(w, 9),
        overlay_command_capability: flag(w, 15),
        acas_operational: flag(w, 16),
        subnetwork_version: bits(w, 17, 7) as u8,
        level5: flag(w, 24),
        specific_services: flag(w, 25),
        uplink_elm_throughput: bits(w, 26, 3) as u8,
        downlink_elm_throughput: bits(w, 29, 4) as u8,
        identification_capability: flag(w, 33),
        squitter_capability: flag(w, 34),
        surveillance_identifier_code: flag(w, 35),
        common_usage_gicb_capability: flag(w, 36),
        acas_hybrid_surveillance: flag(w, 37),
        acas_resolution_advisory: flag(w, 38),
        acas_rtca_version: bits(w, 39, 2) as u8,
        dte_status: bits(w, 41, 16) as u16,
    })
}

/// The registers BDS 1,7 (common usage GICB capability, Doc 9871 Table A-2-23) reports,
/// in the order of its MB bits 1-24, as `(x, y)` for BDS x,y.
pub const BDS17_REGISTERS: [(u8, u8); 24] = [
    (0, 5),
    (0, 6),
    (0, 7),
    (0, 8),
    (0, 9),
    (0, 0xA),
    (2, 0),
    (2, 1),
    (4, 0),
    (4, 1),
    (4, 2),
    (4, 3),
    (4, 4),
    (4, 5),
    (4, 8),
    (5, 0),
    (5, 1),
    (5, 2),
    (5, 3),
    (5, 4),
    (5, 5),
    (5, 6),
    (5, 0xF),
    (6, 0),
];

/// Reads an MB as BDS 1,7: bit `i` of the result (i = 0 for MB bit 1) set when
/// `BDS17_REGISTERS[i]` is supported.
pub fn bds17_supported(mb: &[u8; 7]) -> u32 {
    bits(word(mb), 1, 24)
}

/// ARA, active resolution advisories (MB bits 9-22, 14 bits; bit 9 is the MSB of the value).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ara(pub u16);

impl Ara {
    /// MB bit `n` (9..=22).
    fn bit(self, n: u32) -> bool {
        (self.0 >> (22 - n)) & 1 == 1
    }

    /// Bit 9 (message bit 41): an RA is active against one threat, or against several with
    /// one sense (then bits 10-15 describe it as [`SingleRa`]).
    pub fn active(self) -> bool {
        self.bit(9)
    }

    /// Bits 16-22 (message bits 48-54), reserved for ACAS III: 0 from every TCAS II unit.
    pub fn acas3_reserved(self) -> u8 {
        (self.0 & 0x7F) as u8
    }

    /// Bits 10-15 read as one RA (bit 9 set).
    fn single(self) -> SingleRa {
        SingleRa {
            corrective: self.bit(10),
            downward_sense: self.bit(11),
            increased_rate: self.bit(12),
            sense_reversal: self.bit(13),
            altitude_crossing: self.bit(14),
            positive: self.bit(15),
        }
    }

    /// Bits 10-15 read as a multiple-threat RA (bit 9 clear, MTE set).
    fn multiple(self) -> MultipleRa {
        MultipleRa {
            correction_upward: self.bit(10),
            positive_climb: self.bit(11),
            correction_downward: self.bit(12),
            positive_descent: self.bit(13),
            crossing: self.bit(14),
            sense_reversal: self.bit(15),
        }
    }
}

/// ARA bits 10-15 when bit 9 is set (Annex 10 Vol. IV §4.3.8.4.2.2.1.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SingleRa {
    /// Bit 10: corrective (else preventive).
    pub corrective: bool,
    /// Bit 11: downward sense (else upward).
    pub downward_sense: bool,
    /// Bit 12: increased rate.
    pub increased_rate: bool,
    /// Bit 13: sense reversal.
    pub sense_reversal: bool,
    /// Bit 14: altitude crossing.
    pub altitude_crossing: bool,
    /// Bit 15: positive (climb / descend; else a vertical speed limit).
    pub positive: bool,
}

impl SingleRa {
    /// The six bits with their names (as pyModeS names them), in ARA order.
    pub fn flags(&self) -> [(&'static str, bool); 6] {
        [
            ("corrective", self.corrective),
            ("downward_sense", self.downward_sense),
            ("increased_rate", self.increased_rate),
            ("sense_reversal", self.sense_reversal),
            ("altitude_crossing", self.altitude_crossing),
            ("positive", self.positive),
        ]
    }
}

/// ARA bits 10-15 when bit 9 is clear and MTE is set (Annex 10 Vol. IV §4.3.8.4.2.2.1.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MultipleRa {
    /// Bit 10: requires a correction in the upward sense.
    pub correction_upward: bool,
    /// Bit 11: requires a positive climb.
    pub positive_climb: bool,
    /// Bit 12: requires a correction in the downward sense.
    pub correction_downward: bool,
    /// Bit 13: requires a positive descent.
    pub positive_descent: bool,
    /// Bit 14: requires a crossing.
    pub crossing: bool,
    /// Bit 15: is a sense reversal.
    pub sense_reversal: bool,
}

impl MultipleRa {
    /// The six bits with their names, in ARA order.
    pub fn flags(&self) -> [(&'static str, bool); 6] {
        [
            ("correction_upward", self.correction_upward),
            ("positive_climb", self.positive_climb),
            ("correction_downward", self.correction_downward),
            ("positive_descent", self.positive_descent),
            ("crossing", self.crossing),
            ("sense_reversal", self.sense_reversal),
        ]
    }
}

/// What the ARA says, read with MTE as the standard prescribes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Advisory {
    /// ARA bit 9 clear and MTE clear: no vertical RA.
    None,
    /// ARA bit 9 set (one threat, or several resolved in one sense).
    Single(SingleRa),
    /// ARA bit 9 clear and MTE set.
    MultipleThreats(MultipleRa),
}

/// RAC record, RA complements received from other ACAS aircraft (MB bits 23-26).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rac(pub u8);

impl Rac {
    /// Bit 23.
    pub fn do_not_pass_below(self) -> bool {
        self.0 & 8 != 0
    }
    /// Bit 24.
    pub fn do_not_pass_above(self) -> bool {
        self.0 & 4 != 0
    }
    /// Bit 25.
    pub fn do_not_turn_left(self) -> bool {
        self.0 & 2 != 0
    }
    /// Bit 26.
    pub fn do_not_turn_right(self) -> bool {
        self.0 & 1 != 0
    }
    /// The four bits with their (pyModeS) names, in RAC order.
    pub fn flags(self) -> [(&'static str, bool); 4] {
        [
            ("no_below", self.do_not_pass_below()),
            ("no_above", self.do_not_pass_above()),
            ("no_left", self.do_not_turn_left()),
            ("no_right", self.do_not_turn_right()),
        ]
    }
}

/// TIDR, the threat's range (Annex 10 Vol. IV §4.3.8.4.2.2.1.6.2, 7-bit code `n`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThreatRange {
    /// n = 0: no range estimate.
    NotAvailable,
    /// n = 1: less than 0.05 NM.
    Below0_05Nm,
    /// n = 2..=126: (n - 1) / 10 NM, +-0.05 NM; the value is `n - 1`.
    TenthsNm(u8),
    /// n = 127: more than 12.55 NM.
    Above12_55Nm,
}

impl ThreatRange {
    fn from_code(n: u8) -> Self {
        match n {
            0 => Self::NotAvailable,
            1 => Self::Below0_05Nm,
            127.. => Self::Above12_55Nm,
            n => Self::TenthsNm(n - 1),
        }
    }

    /// The 7-bit code.
    pub fn code(self) -> u8 {
        match self {
            Self::NotAvailable => 0,
            Self::Below0_05Nm => 1,
            Self::TenthsNm(t) => t + 1,
            Self::Above12_55Nm => 127,
        }
    }

    /// The estimate in NM, when the code gives one.
    pub fn nm(self) -> Option<f32> {
        match self {
            Self::TenthsNm(t) => Some(f32::from(t) / 10.0),
            _ => None,
        }
    }
}

/// TIDB, the threat's bearing relative to the own aircraft's heading (Annex 10 Vol. IV
/// §4.3.8.4.2.2.1.6.3, 6-bit code `n`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ThreatBearing {
    /// n = 0: no bearing estimate.
    NotAvailable,
    /// n = 1..=60: between 6 (n - 1) and 6 n degrees; the value is `n`.
    Sector(u8),
    /// n = 61..=63: not assigned.
    NotAssigned(u8),
}

impl ThreatBearing {
    fn from_code(n: u8) -> Self {
        match n {
            0 => Self::NotAvailable,
            1..=60 => Self::Sector(n),
            n => Self::NotAssigned(n),
        }
    }

    /// The 6-bit code.
    pub fn code(self) -> u8 {
        match self {
            Self::NotAvailable => 0,
            Self::Sector(n) | Self::NotAssigned(n) => n,
        }
    }

    /// The middle of the sector, degrees (3, 9, ... 357), when the code gives one.
    pub fn deg(self) -> Option<f32> {
        match self {
            Self::Sector(n) => Some(f32::from(n) * 6.0 - 3.0),
            _ => None,
        }
    }
}

/// TTI and TID, the identity of the threat (MB bits 29-30 and 31-56).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Threat {
    /// TTI 0: no identity data (TID zero).
    None,
    /// TTI 1: the threat's 24-bit Mode S address (TID bits 31-54; 55-56 zero).
    Address(u32),
    /// TTI 2: the threat's altitude, range and bearing (TIDA bits 31-43, TIDR 44-50, TIDB
    /// 51-56).
    Position {
        /// The 13-bit altitude code (AC field layout).
        ac13: u16,
        /// `ac13` decoded, ft (`None`: no altitude, metric or an invalid Gillham code).
        altitude_ft: Option<i32>,
        range: ThreatRange,
        bearing: ThreatBearing,
    },
}

/// An ACAS resolution advisory report: BDS 3,0, the DF16 MV with VDS 3,0, the ES RA
/// broadcast (Annex 10 Vol. IV §4.3.8.4.2.2.1, TCAS layout; DO-260B §2.2.3.2.7.8.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AcasRa {
    /// ARA, MB bits 9-22.
    pub ara: Ara,
    /// RAC, bits 23-26.
    pub rac: Rac,
    /// RAT, bit 27: the RA has terminated (reported for 18 s after it ends).
    pub rat: bool,
    /// MTE, bit 28: more than one threat is being resolved.
    pub mte: bool,
    /// TTI, bits 29-30 (0-2).
    pub tti: u8,
    /// TID as TTI says; DF16 coordination replies carry none (their bits 29-56 are reserved).
    pub threat: Threat,
}

impl AcasRa {
    /// ARA bits 10-15 as ARA bit 9 and MTE say to read them.
    pub fn advisory(&self) -> Advisory {
        match (self.ara.active(), self.mte) {
            (true, _) => Advisory::Single(self.ara.single()),
            (false, true) => Advisory::MultipleThreats(self.ara.multiple()),
            (false, false) => Advisory::None,
        }
    }
}

/// Why an MB, MV or ME is not a (TCAS layout) resolution advisory report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AcasRaError {
    /// The first MB/MV byte is not the BDS code 0x30.
    NotBds30 { first_byte: u8 },
    /// TTI 3 (not assigned).
    TtiNotAssigned,
    /// ARA bits 21-22 (message bits 53-54, the RA message format of Annex 10's 6th edition)
    /// are not 0: 1 is the ACAS X layout, 2-3 undefined. Only the TCAS layout is decoded.
    NotTcasLayout { rmf: u8 },
    /// Bits the layout reserves are set: TID with TTI 0, bits 55-56 with TTI 1, bits 29-56
    /// of a DF16 MV.
    ReservedBitsSet,
}

impl core::fmt::Display for AcasRaError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NotBds30 { first_byte } => write!(f, "BDS code {first_byte:02X}, not 30"),
            Self::TtiNotAssigned => f.write_str("threat type indicator 3 (not assigned)"),
            Self::NotTcasLayout { rmf } => write!(f, "RA message format {rmf} (not the TCAS layout)"),
            Self::ReservedBitsSet => f.write_str("reserved bits set"),
        }
    }
}

/// Decodes bits 9-56 of an RA report, given as the 56-bit word whose bits 1-8 are ignored
/// (the BDS code of BDS 3,0, or type code and subtype of the ES broadcast).
pub fn acas_ra_report(w: u64) -> Result<AcasRa, AcasRaError> {
    let ara = Ara(bits(w, 9, 14) as u16);
    let rmf = (ara.0 & 3) as u8;
    if rmf != 0 {
        return Err(AcasRaError::NotTcasLayout { rmf });
    }
    let tti = bits(w, 29, 2) as u8;
    let tid = bits(w, 31, 26);
    let threat = match tti {
        0 if tid == 0 => Threat::None,
        1 if tid & 3 == 0 => Threat::Address(tid >> 2),
        2 => {
            let ac13 = bits(w, 31, 13) as u16;
            Threat::Position {
                ac13,
                altitude_ft: decode_ac13(ac13),
                range: ThreatRange::from_code(bits(w, 44, 7) as u8),
                bearing: ThreatBearing::from_code(bits(w, 51, 6) as u8),
            }
        }
        3 => return Err(AcasRaError::TtiNotAssigned),
        _ => return Err(AcasRaError::ReservedBitsSet),
    };
    Ok(AcasRa { ara, rac: Rac(bits(w, 23, 4) as u8), rat: flag(w, 27), mte: flag(w, 28), tti, threat })
}

/// BDS 3,0 in a DF20/21 MB field.
pub fn bds30(mb: &[u8; 7]) -> Result<AcasRa, AcasRaError> {
    if mb[0] != 0x30 {
        return Err(AcasRaError::NotBds30 { first_byte: mb[0] });
    }
    acas_ra_report(word(mb))
}

/// The MV of a DF16 coordination reply when it carries VDS 3,0 (ARA, RAC, RAT, MTE; bits
/// 29-56 are reserved, so the threat is [`Threat::None`]).
pub fn bds30_coordination(mv: &[u8; 7]) -> Result<AcasRa, AcasRaError> {
    if mv[0] == 0x30 && bits(word(mv), 29, 28) != 0 {
        return Err(AcasRaError::ReservedBitsSet);
    }
    bds30(mv)
}

/// BDS 4,0 selected vertical intention.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bds40 {
    /// MCP/FCU selected altitude, ft (16 ft steps).
    pub selected_altitude_mcp_ft: Option<i32>,
    /// FMS selected altitude, ft.
    pub selected_altitude_fms_ft: Option<i32>,
    /// Barometric pressure setting minus 800 hPa, in 0.1 hPa steps, as hPa.
    pub baro_setting_hpa: Option<f32>,
    /// MCP/FCU mode bits (valid when `Some`): VNAV, altitude hold, approach.
    pub vnav: Option<bool>,
    pub altitude_hold: Option<bool>,
    pub approach: Option<bool>,
    /// Target altitude source (0 unknown, 1 aircraft altitude, 2 FCU/MCP, 3 FMS).
    pub target_altitude_source: Option<u8>,
}

/// Reads an MB as BDS 4,0.
pub fn bds40(mb: &[u8; 7]) -> Bds40 {
    let w = word(mb);
    let modes = flag(w, 48);
    Bds40 {
        selected_altitude_mcp_ft: unsigned_with_status(w, 1, 12).map(|v| v as i32 * 16),
        selected_altitude_fms_ft: unsigned_with_status(w, 14, 12).map(|v| v as i32 * 16),
        baro_setting_hpa: unsigned_with_status(w, 27, 12).map(|v| 800.0 + v as f32 * 0.1),
        vnav: modes.then(|| flag(w, 49)),
        altitude_hold: modes.then(|| flag(w, 50)),
        approach: modes.then(|| flag(w, 51)),
        target_altitude_source: flag(w, 54).then(|| bits(w, 55, 2) as u8),
    }
}

/// BDS 5,0 track and turn report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bds50 {
    /// Roll angle, degrees, right wing down positive.
    pub roll_deg: Option<f32>,
    /// True track, degrees in [0, 360).
    pub true_track_deg: Option<f32>,
    /// Ground speed, kt (2 kt steps).
    pub ground_speed_kt: Option<i32>,
    /// Track angle rate, degrees per second.
    pub track_rate_deg_s: Option<f32>,
    /// True airspeed, kt (2 kt steps).
    pub true_airspeed_kt: Option<i32>,
}

/// Reads an MB as BDS 5,0.
pub fn bds50(mb: &[u8; 7]) -> Bds50 {
    let w = word(mb);
    Bds50 {
        roll_deg: signed_with_status(w, 1, 9).map(|v| v as f32 * (45.0 / 256.0)),
        true_track_deg: signed_with_status(w, 12, 10)
            .map(|v| wrap_degrees(v as f32 * (90.0 / 512.0))),
        ground_speed_kt: unsigned_with_status(w, 24, 10).map(|v| v as i32 * 2),
        track_rate_deg_s: signed_with_status(w, 35, 9).map(|v| v as f32 * (8.0 / 256.0)),
        true_airspeed_kt: unsigned_with_status(w, 46, 10).map(|v| v as i32 * 2),
    }
}

/// BDS 6,0 heading and speed report.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bds60 {
    /// Magnetic heading, degrees in [0, 360).
    pub magnetic_heading_deg: Option<f32>,
    /// Indicated airspeed, kt.
    pub indicated_airspeed_kt: Option<i32>,
    /// Mach number (steps of 2.048/512).
    pub mach: Option<f32>,
    /// Barometric altitude rate, ft/min (32 ft/min steps).
    pub baro_vertical_rate_fpm: Option<i32>,
    /// Inertial vertical velocity, ft/min.
    pub inertial_vertical_rate_fpm: Option<i32>,
}

/// Reads an MB as BDS 6,0.
pub fn bds60(mb: &[u8; 7]) -> Bds60 {
    let w = word(mb);
    Bds60 {
        magnetic_heading_deg: signed_with_status(w, 1, 10)
            .map(|v| wrap_degrees(v as f32 * (90.0 / 512.0))),
        indicated_airspeed_kt: unsigned_with_status(w, 13, 10).map(|v| v as i32),
        mach: unsigned_with_status(w, 24, 10).map(|v| v as f32 * (2.048 / 512.0)),
        baro_vertical_rate_fpm: signed_with_status(w, 35, 9).map(|v| v * 32),
        inertial_vertical_rate_fpm: signed_with_status(w, 46, 9).map(|v| v * 32),
    }
}

/// Registers [`candidates`] can name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Register {
    Bds10,
    Bds17,
    Bds20,
    Bds30,
    Bds40,
    Bds50,
    Bds60,
}

impl Register {
    const ALL: [Register; 7] = [
        Self::Bds10,
        Self::Bds17,
        Self::Bds20,
        Self::Bds30,
        Self::Bds40,
        Self::Bds50,
        Self::Bds60,
    ];

    /// `(x, y)` for BDS x,y.
    pub fn number(self) -> (u8, u8) {
        match self {
            Self::Bds10 => (1, 0),
            Self::Bds17 => (1, 7),
            Self::Bds20 => (2, 0),
            Self::Bds30 => (3, 0),
            Self::Bds40 => (4, 0),
            Self::Bds50 => (5, 0),
            Self::Bds60 => (6, 0),
        }
    }
}

/// The set of registers an MB may hold (a 7-bit set over [`Register`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Candidates(u8);

impl Candidates {
    pub fn contains(self, r: Register) -> bool {
        self.0 & (1 << r as u8) != 0
    }
    pub fn len(self) -> u32 {
        self.0.count_ones()
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// The register, when exactly one is plausible.
    pub fn single(self) -> Option<Register> {
        if self.len() == 1 {
            Register::ALL.into_iter().find(|r| self.contains(*r))
        } else {
            None
        }
    }
    fn insert(&mut self, r: Register) {
        self.0 |= 1 << r as u8;
    }
}

/// A status bit at `status` governs the `len` bits after it: when it is clear they must be 0.
#[inline]
fn consistent(w: u64, status: u32, len: u32) -> bool {
    flag(w, status) || bits(w, status + 1, len) == 0
}

fn plausible_40(mb: &[u8; 7], w: u64) -> bool {
    let r = bds40(mb);
    consistent(w, 1, 12)
        && consistent(w, 14, 12)
        && consistent(w, 27, 12)
        && bits(w, 40, 8) == 0
        && bits(w, 52, 2) == 0
        && consistent(w, 48, 3)
        && consistent(w, 54, 2)
        && (flag(w, 1) || flag(w, 14) || flag(w, 27))
        && r.selected_altitude_mcp_ft.is_none_or(|a| a <= 50_000)
        && r.selected_altitude_fms_ft.is_none_or(|a| a <= 50_000)
        && r.baro_setting_hpa
            .is_none_or(|p| (900.0..=1100.0).contains(&p))
}

fn plausible_50(mb: &[u8; 7], w: u64) -> bool {
    let r = bds50(mb);
    consistent(w, 1, 10)
        && consistent(w, 12, 11)
        && consistent(w, 24, 10)
        && consistent(w, 35, 10)
        && consistent(w, 46, 10)
        && (flag(w, 1) || flag(w, 12) || flag(w, 24) || flag(w, 35) || flag(w, 46))
        && r.roll_deg.is_none_or(|v| v.abs() <= 50.0)
        && r.ground_speed_kt.is_none_or(|v| v <= 700)
        && r.true_airspeed_kt.is_none_or(|v| v <= 700)
        && match (r.ground_speed_kt, r.true_airspeed_kt) {
            (Some(gs), Some(tas)) => (gs - tas).abs() <= 200,
            _ => true,
        }
}

fn plausible_60(mb: &[u8; 7], w: u64) -> bool {
    let r = bds60(mb);
    consistent(w, 1, 11)
        && consistent(w, 13, 10)
        && consistent(w, 24, 10)
        && consistent(w, 35, 10)
        && consistent(w, 46, 10)
        && (flag(w, 1) || flag(w, 13) || flag(w, 24) || flag(w, 35) || flag(w, 46))
        && r.indicated_airspeed_kt.is_none_or(|v| v <= 500)
        && r.mach.is_none_or(|v| v <= 1.0)
        && r.baro_vertical_rate_fpm.is_none_or(|v| v.abs() <= 6000)
        && r.inertial_vertical_rate_fpm.is_none_or(|v| v.abs() <= 6000)
}

/// Registers the MB could hold, judged from the MB alone.
pub fn candidates(mb: &[u8; 7]) -> Candidates {
    let w = word(mb);
    let mut c = Candidates::default();
    if w == 0 {
        return c;
    }
    match mb[0] {
        // Reserved bits 10-14 of BDS 1,0 must be zero.
        0x10 if bits(w, 10, 5) == 0 => c.insert(Register::Bds10),
        0x20 if bds20_identification(mb).is_some() => c.insert(Register::Bds20),
        0x30 if bds30(mb).is_ok() => c.insert(Register::Bds30),
        _ => {}
    }
    // BDS 1,7: only bits 1-24 are defined, and a transponder that reports it supports 2,0.
    if bits(w, 25, 32) == 0 && flag(w, 7) {
        c.insert(Register::Bds17);
    }
    if plausible_40(mb, w) {
        c.insert(Register::Bds40);
    }
    if plausible_50(mb, w) {
        c.insert(Register::Bds50);
    }
    if plausible_60(mb, w) {
        c.insert(Register::Bds60);
    }
    c
}

#[inline]
fn wrap_degrees(deg: f32) -> f32 {
    if deg < 0.0 {
        deg + 360.0
    } else {
        deg
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mb_of(hex: &str) -> [u8; 7] {
        let mut mb = [0u8; 7];
        for (i, b) in mb.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[8 + 2 * i..10 + 2 * i], 16).unwrap();
        }
        mb
    }

    #[test]
    fn book_registers() {
        // the-1090mhz-riddle worked examples (confirmed with pyModeS 3.6.1, see adsb.md).
        let cs = bds20_identification(&mb_of("A000083E202CC371C31DE0AA1CCF")).unwrap();
        assert_eq!(cs.trimmed(), "KLM1017");
        let r40 = bds40(&mb_of("A0001838CA380031440000F24177"));
        assert_eq!(r40.selected_altitude_mcp_ft, Some(38000));
        assert!((r40.baro_setting_hpa.unwrap() - 1021.0).abs() < 1e-3);
        let r50 = bds50(&mb_of("A80006ACF9363D3BBF9CE98F1E1D"));
        assert!((r50.roll_deg.unwrap() + 9.668).abs() < 1e-3);
        assert!((r50.true_track_deg.unwrap() - 140.273).abs() < 1e-2);
        assert_eq!(r50.ground_speed_kt, Some(476));
        assert!((r50.track_rate_deg_s.unwrap() + 0.406).abs() < 1e-3);
        assert_eq!(r50.true_airspeed_kt, Some(466));
        let r60 = bds60(&mb_of("A80004AAA74A072BFDEFC1D5CB4F"));
        assert!((r60.magnetic_heading_deg.unwrap() - 110.391).abs() < 1e-2);
        assert_eq!(r60.indicated_airspeed_kt, Some(259));
        assert!((r60.mach.unwrap() - 0.7).abs() < 1e-3);
        assert_eq!(r60.baro_vertical_rate_fpm, Some(-2144));
        assert_eq!(r60.inertial_vertical_rate_fpm, Some(-2016));
        assert!(bds20_identification(&mb_of("A80004AAA74A072BFDEFC1D5CB4F")).is_none());
    }
}
