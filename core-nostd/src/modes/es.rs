//! The 56-bit ME field of extended squitters (DF17, DF18) by format type code, after
//! RTCA DO-260B §2.2.3.2 / ICAO Doc 9871 Appendix C (versions 0, 1, 2), and the DF18
//! control field (DO-260B §2.2.3.2.1.1 Table 2-11: CF). The ACAS RA broadcast (TC 28
//! subtype 2) shares its content with Comm-B BDS 3,0 and is decoded by `commb`.
//!
//! Positions keep their raw CPR fields: resolving them needs state (an even/odd pair or a
//! reference) and is the aircraft table's job (`cpr`, `tracks`).

use super::altitude::{decode_ac12, Squawk};
use super::callsign::Callsign;
use super::commb::{self, AcasRa, AcasRaError};

/// ME bits `first..first+len-1` (1 = first ME bit, as the standards number them).
#[inline]
fn bits(me: u64, first: u32, len: u32) -> u32 {
    ((me >> (57 - first - len)) & ((1u64 << len) - 1)) as u32
}

#[inline]
fn flag(me: u64, at: u32) -> bool {
    bits(me, at, 1) == 1
}

/// Where an altitude comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AltitudeSource {
    /// Barometric (pressure) altitude.
    Baro,
    /// GNSS height above the ellipsoid.
    Gnss,
}

/// Speed reference of velocity subtypes 3/4.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AirspeedType {
    Indicated,
    True,
}

/// Speed content of an airborne velocity message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VelocityKind {
    /// Subtypes 1 (subsonic) and 2 (supersonic, 4 kt steps): east and north components.
    Ground {
        /// East-west velocity, kt, east positive. `None`: not available.
        east_kt: Option<i32>,
        /// North-south velocity, kt, north positive.
        north_kt: Option<i32>,
    },
    /// Subtypes 3 and 4: heading and airspeed.
    Air {
        /// Magnetic (or true, per the operational status HRD bit) heading, degrees.
        heading_deg: Option<f32>,
        airspeed_kt: Option<i32>,
        airspeed_type: AirspeedType,
    },
}

impl VelocityKind {
    /// Ground speed, kt (subtypes 1/2 with both components).
    pub fn ground_speed_kt(&self) -> Option<f32> {
        match *self {
            Self::Ground {
                east_kt: Some(e),
                north_kt: Some(n),
            } => {
                let (e, n) = (e as f32, n as f32);
                Some(libm::sqrtf(e * e + n * n))
            }
            _ => None,
        }
    }

    /// Track over ground, degrees clockwise from true north in [0, 360).
    pub fn track_deg(&self) -> Option<f32> {
        match *self {
            Self::Ground {
                east_kt: Some(e),
                north_kt: Some(n),
            } => {
                let t = libm::atan2f(e as f32, n as f32).to_degrees();
                Some(if t < 0.0 { t + 360.0 } else { t })
            }
            _ => None,
        }
    }
}

/// Operational status subtype.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperationalKind {
    Airborne,
    Surface {
        /// Aircraft length/width code (4 bits).
        length_width: u8,
        /// TRK/HDG: the surface heading field is a true track (1) or heading (0).
        track_angle: Option<bool>,
    },
}

/// Version 2 target state: autopilot and mode flags (only meaningful when
/// `mode_bits_valid`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AutopilotModes {
    pub mode_bits_valid: bool,
    pub autopilot: bool,
    pub vnav: bool,
    pub altitude_hold: bool,
    pub approach: bool,
    pub lnav: bool,
    pub tcas_operational: bool,
}

/// Decoded ME field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Me {
    /// TC 0: no position information (altitude may be present).
    NoPosition { altitude_ft: Option<i32> },
    /// TC 1-4: identification and emitter category.
    Identification {
        tc: u8,
        /// The 3-bit category field CA within this type code's set.
        category: u8,
        callsign: Callsign,
    },
    /// TC 5-8: surface position.
    SurfacePosition {
        tc: u8,
        /// Raw movement code (0 = not available, 124 = >= 175 kt, 125-127 reserved).
        movement: u8,
        /// Ground track, degrees, when its status bit is set.
        track_deg: Option<f32>,
        /// T: time synchronised to UTC.
        time_sync: bool,
        odd: bool,
        lat_cpr: u32,
        lon_cpr: u32,
    },
    /// TC 9-18 (barometric) and 20-22 (GNSS) airborne position.
    AirbornePosition {
        tc: u8,
        /// SS: surveillance status (0 none, 1 permanent alert, 2 temporary alert, 3 SPI).
        surveillance_status: u8,
        /// ME bit 8: NIC supplement-B (version 2), single antenna flag (versions 0/1).
        nic_b: bool,
        altitude_ft: Option<i32>,
        altitude_source: AltitudeSource,
        time_sync: bool,
        odd: bool,
        lat_cpr: u32,
        lon_cpr: u32,
    },
    /// TC 19: airborne velocity, subtypes 1-4.
    Velocity {
        subtype: u8,
        /// Intent change flag.
        intent_change: bool,
        /// IFR capability (versions 0/1; reserved in version 2).
        ifr_capability: bool,
        /// NACv (NUCr in version 0).
        nac_v: u8,
        speed: VelocityKind,
        /// Vertical rate, ft/min, climbing positive.
        vertical_rate_fpm: Option<i32>,
        vertical_rate_source: AltitudeSource,
        /// GNSS altitude minus barometric altitude, ft.
        gnss_baro_diff_ft: Option<i32>,
    },
    /// TC 28 subtype 1: emergency / priority status and Mode A code.
    AircraftStatus {
        /// 0 none, 1 general, 2 medical, 3 minimum fuel, 4 no communications,
        /// 5 unlawful interference, 6 downed aircraft, 7 reserved.
        emergency: u8,
        squawk: Squawk,
    },
    /// TC 28 subtype 2: ACAS resolution advisory broadcast (DO-260B §2.2.3.2.7.8.2): ME bits
    /// 9-56 hold the BDS 3,0 content, decoded by [`commb::acas_ra_report`]; an ME that is
    /// not a TCAS-layout report keeps its typed error and the raw field.
    AcasRaBroadcast {
        report: Result<AcasRa, AcasRaError>,
        raw: u64,
    },
    /// TC 29 subtype 1 (version 2): target state and status.
    TargetState {
        sil_supplement: bool,
        /// Selected altitude, ft.
        selected_altitude_ft: Option<i32>,
        /// True: FMS selected altitude; false: MCP/FCU.
        selected_altitude_fms: bool,
        /// Barometric pressure setting (QNH), hPa.
        qnh_hpa: Option<f32>,
        /// Selected heading, degrees.
        selected_heading_deg: Option<f32>,
        nac_p: u8,
        nic_baro: bool,
        sil: u8,
        modes: AutopilotModes,
    },
    /// TC 29 subtype 0 (version 1 target state): kept raw, not decoded.
    TargetStateV1 { raw: u64 },
    /// TC 31: aircraft operational status.
    OperationalStatus {
        kind: OperationalKind,
        /// ADS-B version number (0, 1, 2).
        version: u8,
        /// Raw capability class (16 bits airborne, 12 surface).
        capability_class: u16,
        /// Raw operational mode (16 bits).
        operational_mode: u16,
        /// Version >= 1 fields; `None` in version 0.
        nic_supplement_a: Option<bool>,
        nac_p: Option<u8>,
        sil: Option<u8>,
        /// Airborne: NIC_baro.
        nic_baro: Option<bool>,
        /// Horizontal reference direction: true north (false) / magnetic (true).
        hrd: Option<bool>,
        /// Version 2: geometric vertical accuracy (airborne).
        gva: Option<u8>,
        /// Version 2: SIL per hour (false) / per sample (true).
        sil_supplement: Option<bool>,
        /// ACAS operational (from CC, versions 1/2).
        tcas_operational: Option<bool>,
    },
    /// TC 23 (test), 24 (surface system status), 25-27 (reserved), 28/29/31 with an
    /// undefined subtype, and anything else not decoded: the raw field.
    Other { tc: u8, raw: u64 },
}

impl Me {
    /// The format type code (TC, ME bits 1-5) this ME was decoded from.
    pub fn type_code(&self) -> u8 {
        match *self {
            Me::NoPosition { .. } => 0,
            Me::Identification { tc, .. }
            | Me::SurfacePosition { tc, .. }
            | Me::AirbornePosition { tc, .. }
            | Me::Other { tc, .. } => tc,
            Me::Velocity { .. } => 19,
            Me::AircraftStatus { .. } | Me::AcasRaBroadcast { .. } => 28,
            Me::TargetState { .. } | Me::TargetStateV1 { .. } => 29,
            Me::OperationalStatus { .. } => 31,
        }
    }
}

/// readsb's emitter category code (`category` "A3" is 0xA3): set A for TC 4, B for 3,
/// C for 2, D for 1, then the 3-bit category. `None` outside TC 1-4.
pub fn emitter_category_code(tc: u8, category: u8) -> Option<u8> {
    (1..=4)
        .contains(&tc)
        .then(|| ((0x0E - tc) << 4) | (category & 7))
}

/// The Comm-B register an ES type code corresponds to (Doc 9871: BDS 0,5 airborne
/// position, 0,6 surface, 0,8 identification, 0,9 velocity, 6,1 status, 6,2 target
/// state, 6,5 operational status).
pub fn register_of_type_code(tc: u8) -> Option<(u8, u8)> {
    match tc {
        1..=4 => Some((0, 8)),
        5..=8 => Some((0, 6)),
        9..=18 | 20..=22 => Some((0, 5)),
        19 => Some((0, 9)),
        28 => Some((6, 1)),
        29 => Some((6, 2)),
        31 => Some((6, 5)),
        _ => None,
    }
}

/// Version 0 navigation uncertainty category (NUCp) implied by a position type code
/// (DO-260 Table 2-14; later versions derive NIC from the TC plus supplements).
pub fn nuc_p(tc: u8) -> Option<u8> {
    match tc {
        5..=8 => Some(14 - tc),
        9..=18 => Some(18 - tc),
        20 => Some(9),
        21 => Some(8),
        22 => Some(0),
        _ => None,
    }
}

/// Ground speed, kt, of a surface movement code (DO-260B Table 2-73: the lower bound of
/// each quantisation step, as readsb and pyModeS report it). `None`: 0 (no information)
/// and the reserved codes 125-127; 124 means ">= 175 kt" and gives 175.
pub fn movement_speed_kt(movement: u8) -> Option<f32> {
    let m = f32::from(movement);
    Some(match movement {
        1 => 0.0,
        2..=8 => 0.125 + (m - 2.0) * 0.125,
        9..=12 => 1.0 + (m - 9.0) * 0.25,
        13..=38 => 2.0 + (m - 13.0) * 0.5,
        39..=93 => 15.0 + (m - 39.0),
        94..=108 => 70.0 + (m - 94.0) * 2.0,
        109..=123 => 100.0 + (m - 109.0) * 5.0,
        124 => 175.0,
        _ => return None,
    })
}

/// The 5-bit type code of an ME field.
#[inline]
pub fn type_code(me: &[u8; 7]) -> u8 {
    me[0] >> 3
}

#[inline]
fn me_word(me: &[u8; 7]) -> u64 {
    u64::from_be_bytes([0, me[0], me[1], me[2], me[3], me[4], me[5], me[6]])
}

/// Decodes an ME field. Never fails: unknown or reserved content becomes [`Me::Other`].
pub fn decode_me(me_bytes: &[u8; 7]) -> Me {
    let me = me_word(me_bytes);
    let tc = bits(me, 1, 5) as u8;
    match tc {
        0 => Me::NoPosition {
            altitude_ft: decode_ac12(bits(me, 9, 12) as u16),
        },
        1..=4 => Me::Identification {
            tc,
            category: bits(me, 6, 3) as u8,
            callsign: Callsign::from_bits(me & 0xFFFF_FFFF_FFFF),
        },
        5..=8 => Me::SurfacePosition {
            tc,
            movement: bits(me, 6, 7) as u8,
            track_deg: flag(me, 13).then(|| bits(me, 14, 7) as f32 * (360.0 / 128.0)),
            time_sync: flag(me, 21),
            odd: flag(me, 22),
            lat_cpr: bits(me, 23, 17),
            lon_cpr: bits(me, 40, 17),
        },
        9..=18 | 20..=22 => Me::AirbornePosition {
            tc,
            surveillance_status: bits(me, 6, 2) as u8,
            nic_b: flag(me, 8),
            // GNSS height: DO-260 defines it in the same paragraph and coding as the
            // barometric AC12 field, and dump1090-fa / readsb decode it so. pyModeS and
            // the-1090mhz-riddle read the 12 bits as binary metres instead.
            altitude_ft: decode_ac12(bits(me, 9, 12) as u16),
            altitude_source: if tc >= 20 {
                AltitudeSource::Gnss
            } else {
                AltitudeSource::Baro
            },
            time_sync: flag(me, 21),
            odd: flag(me, 22),
            lat_cpr: bits(me, 23, 17),
            lon_cpr: bits(me, 40, 17),
        },
        19 => decode_velocity(me),
        28 => match bits(me, 6, 3) {
            1 => Me::AircraftStatus {
                emergency: bits(me, 9, 3) as u8,
                squawk: Squawk::from_id13(bits(me, 12, 13) as u16),
            },
            2 => Me::AcasRaBroadcast {
                report: commb::acas_ra_report(me),
                raw: me,
            },
            _ => Me::Other { tc, raw: me },
        },
        29 => match bits(me, 6, 2) {
            1 => decode_target_state_v2(me),
            0 => Me::TargetStateV1 { raw: me },
            _ => Me::Other { tc, raw: me },
        },
        31 => decode_operational_status(me).unwrap_or(Me::Other { tc, raw: me }),
        _ => Me::Other { tc, raw: me },
    }
}

fn decode_velocity(me: u64) -> Me {
    let subtype = bits(me, 6, 3) as u8;
    let factor = if subtype == 2 || subtype == 4 { 4 } else { 1 };
    // A raw speed of 0 means "no information"; otherwise the value is raw - 1.
    let magnitude = |raw: u32| (raw != 0).then(|| (raw as i32 - 1) * factor);
    let speed = match subtype {
        1 | 2 => {
            let east = magnitude(bits(me, 15, 10)).map(|v| if flag(me, 14) { -v } else { v });
            let north = magnitude(bits(me, 26, 10)).map(|v| if flag(me, 25) { -v } else { v });
            VelocityKind::Ground {
                east_kt: east,
                north_kt: north,
            }
        }
        3 | 4 => VelocityKind::Air {
            heading_deg: flag(me, 14).then(|| bits(me, 15, 10) as f32 * (360.0 / 1024.0)),
            airspeed_kt: magnitude(bits(me, 26, 10)),
            airspeed_type: if flag(me, 25) {
                AirspeedType::True
            } else {
                AirspeedType::Indicated
            },
        },
        _ => return Me::Other { tc: 19, raw: me },
    };
    let vr_raw = bits(me, 38, 9);
    let vertical_rate_fpm =
        (vr_raw != 0).then(|| (vr_raw as i32 - 1) * 64 * if flag(me, 37) { -1 } else { 1 });
    let diff_raw = bits(me, 50, 7);
    let gnss_baro_diff_ft =
        (diff_raw != 0).then(|| (diff_raw as i32 - 1) * 25 * if flag(me, 49) { -1 } else { 1 });
    Me::Velocity {
        subtype,
        intent_change: flag(me, 9),
        ifr_capability: flag(me, 10),
        nac_v: bits(me, 11, 3) as u8,
        speed,
        vertical_rate_fpm,
        vertical_rate_source: if flag(me, 36) {
            AltitudeSource::Baro
        } else {
            AltitudeSource::Gnss
        },
        gnss_baro_diff_ft,
    }
}

fn decode_target_state_v2(me: u64) -> Me {
    let alt_raw = bits(me, 10, 11);
    let qnh_raw = bits(me, 21, 9);
    Me::TargetState {
        sil_supplement: flag(me, 8),
        selected_altitude_fms: flag(me, 9),
        selected_altitude_ft: (alt_raw != 0).then(|| (alt_raw as i32 - 1) * 32),
        qnh_hpa: (qnh_raw != 0).then(|| 800.0 + (qnh_raw - 1) as f32 * 0.8),
        selected_heading_deg: flag(me, 30).then(|| bits(me, 31, 9) as f32 * (180.0 / 256.0)),
        nac_p: bits(me, 40, 4) as u8,
        nic_baro: flag(me, 44),
        sil: bits(me, 45, 2) as u8,
        modes: AutopilotModes {
            mode_bits_valid: flag(me, 47),
            autopilot: flag(me, 48),
            vnav: flag(me, 49),
            altitude_hold: flag(me, 50),
            approach: flag(me, 52),
            tcas_operational: flag(me, 53),
            lnav: flag(me, 54),
        },
    }
}

fn decode_operational_status(me: u64) -> Option<Me> {
    let subtype = bits(me, 6, 3);
    let version = bits(me, 41, 3) as u8;
    let v1 = version >= 1;
    let v2 = version >= 2;
    let (kind, capability_class) = match subtype {
        0 => (OperationalKind::Airborne, bits(me, 9, 16) as u16),
        1 => (
            OperationalKind::Surface {
                length_width: bits(me, 21, 4) as u8,
                track_angle: v1.then(|| flag(me, 53)),
            },
            bits(me, 9, 12) as u16,
        ),
        _ => return None,
    };
    let airborne = subtype == 0;
    // CC bit 11 (ME bit 11): version 1 "not ACAS" (0 = operational), version 2 "ACAS
    // operational" (1 = operational); airborne only.
    let tcas_operational = match (airborne, version) {
        (true, 1) => Some(!flag(me, 11)),
        (true, v) if v >= 2 => Some(flag(me, 11)),
        _ => None,
    };
    Some(Me::OperationalStatus {
        kind,
        version,
        capability_class,
        operational_mode: bits(me, 25, 16) as u16,
        nic_supplement_a: v1.then(|| flag(me, 44)),
        nac_p: v1.then(|| bits(me, 45, 4) as u8),
        sil: v1.then(|| bits(me, 51, 2) as u8),
        nic_baro: (v1 && airborne).then(|| flag(me, 53)),
        hrd: v1.then(|| flag(me, 54)),
        gva: (v2 && airborne).then(|| bits(me, 49, 2) as u8),
        sil_supplement: v2.then(|| flag(me, 55)),
        tcas_operational,
    })
}

/// DF18 control field (DO-260B Table 2-11).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlField {
    /// CF 0: ADS-B from a non-transponder device, ICAO address.
    AdsbNonTransponder,
    /// CF 1: ADS-B with an anonymous / non-ICAO address.
    AdsbOtherAddress,
    /// CF 2: fine TIS-B (ES formats; IMF bit says ICAO or not).
    TisbFine,
    /// CF 3: coarse TIS-B airborne position (its own format, not decoded).
    TisbCoarse,
    /// CF 4: TIS-B / ADS-R management message.
    TisbManagement,
    /// CF 5: fine TIS-B with a non-ICAO address.
    TisbFineOtherAddress,
    /// CF 6: ADS-R rebroadcast (IMF bit says ICAO or not).
    AdsRebroadcast,
    /// CF 7: reserved.
    Reserved,
}

impl ControlField {
    /// From the 3-bit CF.
    pub fn from_bits(cf: u8) -> Self {
        match cf & 7 {
            0 => Self::AdsbNonTransponder,
            1 => Self::AdsbOtherAddress,
            2 => Self::TisbFine,
            3 => Self::TisbCoarse,
            4 => Self::TisbManagement,
            5 => Self::TisbFineOtherAddress,
            6 => Self::AdsRebroadcast,
            _ => Self::Reserved,
        }
    }

    /// Whether the ME field follows the ordinary ES formats.
    pub fn uses_es_formats(self) -> bool {
        matches!(
            self,
            Self::AdsbNonTransponder
                | Self::AdsbOtherAddress
                | Self::TisbFine
                | Self::TisbFineOtherAddress
                | Self::AdsRebroadcast
        )
    }
}

/// Kind of address, named as readsb's `type` field (`adsb_icao`, `tisb_other`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddressType {
    AdsbIcao,
    AdsbIcaoNonTransponder,
    AdsbOther,
    AdsrIcao,
    AdsrOther,
    TisbIcao,
    TisbOther,
    TisbTrackfile,
    /// Mode S (non-ES) replies, DF0/4/5/11/16/20/21.
    ModeS,
    Unknown,
}

impl AddressType {
    /// readsb's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::AdsbIcao => "adsb_icao",
            Self::AdsbIcaoNonTransponder => "adsb_icao_nt",
            Self::AdsbOther => "adsb_other",
            Self::AdsrIcao => "adsr_icao",
            Self::AdsrOther => "adsr_other",
            Self::TisbIcao => "tisb_icao",
            Self::TisbOther => "tisb_other",
            Self::TisbTrackfile => "tisb_trackfile",
            Self::ModeS => "mode_s",
            Self::Unknown => "unknown",
        }
    }

    /// Whether the address is a 24-bit ICAO aircraft address.
    pub fn is_icao(self) -> bool {
        matches!(
            self,
            Self::AdsbIcao
                | Self::AdsbIcaoNonTransponder
                | Self::AdsrIcao
                | Self::TisbIcao
                | Self::ModeS
        )
    }
}

/// Address type of a DF18 frame. For TIS-B fine and ADS-R, the IMF bit (ME bit 8 of
/// position messages, bit 9 of velocity messages; DO-260B §2.2.3.2.3.1.4, 2.2.3.2.6.1.4)
/// set means a non-ICAO address; other formats carry no IMF and count as ICAO.
pub fn address_type(cf: ControlField, me_bytes: &[u8; 7]) -> AddressType {
    let me = me_word(me_bytes);
    let tc = bits(me, 1, 5);
    let imf = match tc {
        5..=18 | 20..=22 => flag(me, 8),
        19 => flag(me, 9),
        _ => false,
    };
    match cf {
        ControlField::AdsbNonTransponder => AddressType::AdsbIcaoNonTransponder,
        ControlField::AdsbOtherAddress => AddressType::AdsbOther,
        ControlField::TisbFine if imf => AddressType::TisbOther,
        ControlField::TisbFine => AddressType::TisbIcao,
        // The coarse format is not decoded, so neither is its IMF: assume ICAO.
        ControlField::TisbCoarse => AddressType::TisbIcao,
        ControlField::TisbFineOtherAddress => AddressType::TisbOther,
        ControlField::AdsRebroadcast if imf => AddressType::AdsrOther,
        ControlField::AdsRebroadcast => AddressType::AdsrIcao,
        ControlField::TisbManagement | ControlField::Reserved => AddressType::Unknown,
    }
}
