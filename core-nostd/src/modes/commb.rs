//! Comm-B registers carried in the 56-bit MB field of DF20/21 (ICAO Doc 9871 Appendix A,
//! Tables A-2-16 BDS 1,0, A-2-23 BDS 1,7, A-2-32 BDS 2,0, A-2-64 BDS 4,0, A-2-80 BDS 5,0, A-2-96 BDS 6,0).
//!
//! A DF20/21 reply does not say which register it carries: only BDS 1,0, 2,0 and 3,0
//! announce themselves in their first byte. The register decoders below read the layout
//! they are given. [`candidates`] is a cheap, conservative plausibility screen (status bits
//! against their fields, reserved bits zero, physical ranges) that lists the registers an
//! MB could be; it is not pyModeS's inference and does not try to break ties.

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

/// The register number a self-identifying MB announces in its first byte (0x10 or 0x20),
/// as `(x, y)` for BDS x,y.
pub fn announced_register(mb: &[u8; 7]) -> Option<(u8, u8)> {
    match mb[0] {
        0x10 => Some((1, 0)),
        0x20 => Some((2, 0)),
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
        0x30 => c.insert(Register::Bds30),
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
