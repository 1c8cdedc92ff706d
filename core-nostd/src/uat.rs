//! UAT (978 MHz) ADS-B downlink decoding: header, state vector, mode status, auxiliary state
//! vector and target state, from the 18- or 34-byte payload a dump978-style receiver prints
//! after Reed-Solomon correction. Uplinks (FIS-B) are recognised, not decoded.
//!
//! Layout: RTCA DO-282B §2.2.4.5 (payload type table 2-10), as summarised in
//! `docs/reference/adsb.md` §5.3. Field positions below are written `byte.bit`, 1-based with
//! bit 1 the most significant, as in DO-282B and dump978-fa `uat_message.cc`.
//!
//! Checked against legacy dump978 `uat2text` on all 439 downlinks of the dump978 sample
//! (`tests/uat_decode.rs`). Conventions worth knowing:
//! - altitudes are `raw * 25 - 1025` ft (0 = not available), latitude is 23 bits on the
//!   24-bit angular scale;
//! - a blank call sign field (spaces or `*`) gives no identity; CSID 0 with four octal digits
//!   is a squawk, nibble-coded like [`crate::modes::Squawk`];
//! - the target-state selected heading (sign bit + 8 bits) is read as one 9-bit angle on
//!   [0, 360), the 1090 ES convention; dump978-fa reads it sign-magnitude.

use heapless::String;

use crate::framing::{UAT_LONG_LEN, UAT_SHORT_LEN, UAT_UPLINK_LEN};

/// Why a payload could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UatError {
    /// Not 18 (basic) or 34 (long) bytes.
    WrongLength(usize),
    /// A payload type that needs the long (34-byte) form came in a basic frame, or type 0 in a
    /// long one.
    LengthMismatch { payload_type: u8, len: usize },
}

/// Address qualifier (HDR 1.6–1.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AddressQualifier {
    /// 0: ADS-B target with an ICAO 24-bit address.
    AdsbIcao,
    /// 1: ADS-B target with a self-assigned (anonymous) address.
    AdsbOther,
    /// 2: TIS-B target with an ICAO address.
    TisbIcao,
    /// 3: TIS-B target with a track file number.
    TisbTrackFile,
    /// 4: surface vehicle.
    SurfaceVehicle,
    /// 5: fixed ADS-B beacon.
    FixedBeacon,
    /// 6: ADS-R target with a non-ICAO address.
    AdsrOther,
    /// 7: reserved.
    Reserved,
}

impl AddressQualifier {
    pub const fn from_code(code: u8) -> Self {
        match code & 7 {
            0 => AddressQualifier::AdsbIcao,
            1 => AddressQualifier::AdsbOther,
            2 => AddressQualifier::TisbIcao,
            3 => AddressQualifier::TisbTrackFile,
            4 => AddressQualifier::SurfaceVehicle,
            5 => AddressQualifier::FixedBeacon,
            6 => AddressQualifier::AdsrOther,
            _ => AddressQualifier::Reserved,
        }
    }

    pub const fn code(self) -> u8 {
        self as u8
    }

    /// TIS-B and ADS-R reports carry a site ID where ADS-B carries UTC-coupled/feedback bits.
    pub const fn is_rebroadcast(self) -> bool {
        matches!(
            self,
            AddressQualifier::TisbIcao
                | AddressQualifier::TisbTrackFile
                | AddressQualifier::AdsrOther
                | AddressQualifier::Reserved
        )
    }
}

/// HDR element (bytes 1–4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Payload type (MDB type code) 1.1–1.5, 0–31.
    pub payload_type: u8,
    pub address_qualifier: AddressQualifier,
    /// 24-bit address, bytes 2–4.
    pub address: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltitudeType {
    /// Barometric pressure altitude.
    Baro,
    /// Geometric (GNSS height above the WGS-84 ellipsoid).
    Geometric,
}

impl AltitudeType {
    pub const fn opposite(self) -> Self {
        match self {
            AltitudeType::Baro => AltitudeType::Geometric,
            AltitudeType::Geometric => AltitudeType::Baro,
        }
    }
}

/// Air/ground state, SV 13.1–13.2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AirGround {
    AirborneSubsonic,
    /// Velocities are in units of 4 kt.
    AirborneSupersonic,
    OnGround,
    Reserved,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VerticalRateSource {
    Geometric,
    Baro,
}

/// What the ground-state angle (SV 14.7–14.8) means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AngleType {
    TrueTrack,
    MagneticHeading,
    TrueHeading,
}

/// Velocity part of the state vector; its layout depends on the air/ground state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Velocity {
    Airborne {
        /// North (+) / south (-) velocity, kt; None when not available.
        north_kt: Option<i32>,
        /// East (+) / west (-) velocity, kt.
        east_kt: Option<i32>,
        vertical_rate_source: VerticalRateSource,
        /// Vertical rate, ft/min, up positive.
        vertical_rate_fpm: Option<i32>,
    },
    Ground {
        ground_speed_kt: Option<u16>,
        /// Track or heading, degrees [0, 360), with its meaning.
        angle: Option<(AngleType, f32)>,
        /// A/V length and width code, 16.2–16.5.
        size_code: u8,
    },
    /// Reserved air/ground state: velocity bits not interpreted.
    Unknown,
}

impl Velocity {
    /// Ground speed in kt (airborne: from the N/S and E/W components).
    pub fn ground_speed_kt(&self) -> Option<f64> {
        match *self {
            Velocity::Airborne {
                north_kt: Some(n),
                east_kt: Some(e),
                ..
            } => Some(libm::hypot(f64::from(n), f64::from(e))),
            Velocity::Ground {
                ground_speed_kt, ..
            } => ground_speed_kt.map(f64::from),
            _ => None,
        }
    }

    /// True track over ground in degrees [0, 360) where the report gives one.
    pub fn track_deg(&self) -> Option<f64> {
        match *self {
            Velocity::Airborne {
                north_kt: Some(n),
                east_kt: Some(e),
                ..
            } if n != 0 || e != 0 => {
                let t = libm::atan2(f64::from(e), f64::from(n)).to_degrees();
                Some(if t < 0.0 { t + 360.0 } else { t })
            }
            Velocity::Ground {
                angle: Some((AngleType::TrueTrack, a)),
                ..
            } => Some(f64::from(a)),
            _ => None,
        }
    }
}

/// SV element (bytes 5–17).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateVector {
    /// (latitude, longitude) in degrees; None when lat = lon = NIC = 0 (DO-282B: no position).
    pub position: Option<(f64, f64)>,
    pub altitude_type: AltitudeType,
    /// Altitude in ft (25 ft steps); None when not available.
    pub altitude_ft: Option<i32>,
    /// Navigation integrity category 0–15.
    pub nic: u8,
    pub air_ground: AirGround,
    pub velocity: Velocity,
    /// ADS-B only (17.5): the transmitter's time is coupled to UTC.
    pub utc_coupled: Option<bool>,
    /// ADS-B only (17.6–17.8): uplink feedback.
    pub uplink_feedback: Option<u8>,
    /// TIS-B / ADS-R only (17.5–17.8): ground station site ID.
    pub tisb_site_id: Option<u8>,
}

/// Identity from the MS call sign / flight plan ID field.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Identity {
    /// CSID = 1: call sign, trailing spaces and `*` (code 37) trimmed.
    Callsign(String<8>),
    /// CSID = 0 and four octal digits: the Mode 3/A code, one octal digit per nibble like
    /// [`crate::modes::Squawk`] (so `{:04x}` prints "1200").
    Squawk(u16),
    /// CSID = 0 but not four octal digits: kept as text.
    FlightPlanId(String<8>),
}

/// MS element (bytes 18–29), long payload types 1 and 3.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModeStatus {
    /// Emitter category 0–39 (DO-282B table 2-21).
    pub emitter_category: u8,
    /// None when the field is blank (all spaces / code 37 after trimming).
    pub identity: Option<Identity>,
    /// Emergency/priority status 0–7 (24.1–24.3).
    pub emergency: u8,
    /// UAT MOPS version (24.4–24.6).
    pub uat_version: u8,
    pub sil: u8,
    pub transmit_mso: u8,
    pub sda: u8,
    pub nac_p: u8,
    pub nac_v: u8,
    pub nic_baro: bool,
    pub uat_in: bool,
    pub es_in: bool,
    pub tcas_operational: bool,
    pub tcas_ra_active: bool,
    pub ident_active: bool,
    pub atc_services: bool,
    pub sil_supplement: bool,
    pub gva: u8,
    pub single_antenna: bool,
    pub nic_supplement: bool,
}

/// AUXSV element (bytes 30–31): the altitude of the type the SV does not carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AuxStateVector {
    pub altitude_type: AltitudeType,
    pub altitude_ft: Option<i32>,
}

/// TS element (5 bytes at byte 30, or 25 for payload type 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetState {
    /// true: FMS selected altitude; false: MCP/FCU.
    pub selected_altitude_fms: bool,
    pub selected_altitude_ft: Option<i32>,
    pub baro_setting_hpa: Option<f32>,
    pub selected_heading_deg: Option<f32>,
    /// (autopilot, VNAV, altitude hold, approach, LNAV) when the mode bits are valid.
    pub autopilot: Option<bool>,
    pub vnav: Option<bool>,
    pub altitude_hold: Option<bool>,
    pub approach: Option<bool>,
    pub lnav: Option<bool>,
}

/// One decoded downlink.
#[derive(Debug, Clone, PartialEq)]
pub struct Downlink {
    pub header: Header,
    /// Payload types 0–10.
    pub state_vector: Option<StateVector>,
    /// Payload types 1 and 3.
    pub mode_status: Option<ModeStatus>,
    /// Payload types 1, 2, 5 and 6.
    pub aux_state_vector: Option<AuxStateVector>,
    /// Payload types 3, 4 (at byte 30) and 6 (at byte 25).
    pub target_state: Option<TargetState>,
}

impl Downlink {
    /// Barometric altitude from the SV or the AUXSV, whichever carries it.
    pub fn altitude_baro_ft(&self) -> Option<i32> {
        self.altitude_of(AltitudeType::Baro)
    }

    /// Geometric altitude from the SV or the AUXSV, whichever carries it.
    pub fn altitude_geom_ft(&self) -> Option<i32> {
        self.altitude_of(AltitudeType::Geometric)
    }

    fn altitude_of(&self, kind: AltitudeType) -> Option<i32> {
        let sv = self
            .state_vector
            .filter(|sv| sv.altitude_type == kind)
            .and_then(|sv| sv.altitude_ft);
        sv.or_else(|| {
            self.aux_state_vector
                .filter(|aux| aux.altitude_type == kind)
                .and_then(|aux| aux.altitude_ft)
        })
    }
}

/// Reads `len` (<= 32) bits starting at `byte.bit` (1-based, bit 1 = MSB).
fn bits(data: &[u8], byte: usize, bit: usize, len: usize) -> u32 {
    let start = (byte - 1) * 8 + (bit - 1);
    (start..start + len).fold(0u32, |acc, i| {
        let b = data.get(i / 8).map_or(0, |&x| (x >> (7 - i % 8)) & 1);
        (acc << 1) | u32::from(b)
    })
}

fn flag(data: &[u8], byte: usize, bit: usize) -> bool {
    bits(data, byte, bit, 1) == 1
}

/// SV/AUXSV altitude code: 0 = not available, else `(raw - 1) * 25 - 1000` ft.
fn altitude(raw: u32) -> Option<i32> {
    (raw != 0).then(|| (raw as i32 - 1) * 25 - 1000)
}

/// Decodes one ADS-B downlink payload (18 or 34 bytes, FEC already removed).
pub fn decode_downlink(data: &[u8]) -> Result<Downlink, UatError> {
    if data.len() != UAT_SHORT_LEN && data.len() != UAT_LONG_LEN {
        return Err(UatError::WrongLength(data.len()));
    }
    let header = Header {
        payload_type: bits(data, 1, 1, 5) as u8,
        address_qualifier: AddressQualifier::from_code(bits(data, 1, 6, 3) as u8),
        address: bits(data, 2, 1, 24),
    };
    let long = data.len() == UAT_LONG_LEN;
    let pt = header.payload_type;
    if (pt == 0 && long) || (pt != 0 && !long) {
        return Err(UatError::LengthMismatch {
            payload_type: pt,
            len: data.len(),
        });
    }
    let state_vector = (pt <= 10).then(|| decode_state_vector(data, header.address_qualifier));
    let mode_status = matches!(pt, 1 | 3).then(|| decode_mode_status(data));
    let aux_state_vector = match (pt, state_vector) {
        (1 | 2 | 5 | 6, Some(sv)) => Some(AuxStateVector {
            altitude_type: sv.altitude_type.opposite(),
            altitude_ft: altitude(bits(data, 30, 1, 12)),
        }),
        _ => None,
    };
    let target_state = match pt {
        3 | 4 => Some(decode_target_state(data, 30)),
        6 => Some(decode_target_state(data, 25)),
        _ => None,
    };
    Ok(Downlink {
        header,
        state_vector,
        mode_status,
        aux_state_vector,
        target_state,
    })
}

fn decode_state_vector(data: &[u8], qualifier: AddressQualifier) -> StateVector {
    let raw_lat = bits(data, 5, 1, 23);
    let raw_lon = bits(data, 7, 8, 24);
    let nic = bits(data, 12, 5, 4) as u8;
    let position = (raw_lat != 0 || raw_lon != 0 || nic != 0).then(|| {
        // 23-bit latitude on the 24-bit angular scale (adsb.md §6 gotcha 9).
        let scale = 360.0 / 16_777_216.0;
        let mut lat = f64::from(raw_lat) * scale;
        if lat > 90.0 {
            lat -= 180.0;
        }
        let mut lon = f64::from(raw_lon) * scale;
        if lon > 180.0 {
            lon -= 360.0;
        }
        (lat, lon)
    });
    let altitude_type = if flag(data, 10, 8) {
        AltitudeType::Geometric
    } else {
        AltitudeType::Baro
    };
    let air_ground = match bits(data, 13, 1, 2) {
        0 => AirGround::AirborneSubsonic,
        1 => AirGround::AirborneSupersonic,
        2 => AirGround::OnGround,
        _ => AirGround::Reserved,
    };
    let velocity = match air_ground {
        AirGround::AirborneSubsonic | AirGround::AirborneSupersonic => {
            let factor = if air_ground == AirGround::AirborneSupersonic {
                4
            } else {
                1
            };
            let component = |negative: bool, raw: u32| {
                (raw != 0).then(|| {
                    let v = (raw as i32 - 1) * factor;
                    if negative {
                        -v
                    } else {
                        v
                    }
                })
            };
            let vr_raw = bits(data, 16, 4, 9);
            Velocity::Airborne {
                north_kt: component(flag(data, 13, 4), bits(data, 13, 5, 10)),
                east_kt: component(flag(data, 14, 7), bits(data, 14, 8, 10)),
                vertical_rate_source: if flag(data, 16, 2) {
                    VerticalRateSource::Baro
                } else {
                    VerticalRateSource::Geometric
                },
                vertical_rate_fpm: (vr_raw != 0).then(|| {
                    let v = (vr_raw as i32 - 1) * 64;
                    if flag(data, 16, 3) {
                        -v
                    } else {
                        v
                    }
                }),
            }
        }
        AirGround::OnGround => {
            let gs = bits(data, 13, 5, 10);
            let angle_type = match bits(data, 14, 7, 2) {
                1 => Some(AngleType::TrueTrack),
                2 => Some(AngleType::MagneticHeading),
                3 => Some(AngleType::TrueHeading),
                _ => None,
            };
            let angle = bits(data, 15, 1, 9) as f32 * (360.0 / 512.0);
            Velocity::Ground {
                ground_speed_kt: (gs != 0).then(|| (gs - 1) as u16),
                angle: angle_type.map(|t| (t, angle)),
                size_code: bits(data, 16, 2, 4) as u8,
            }
        }
        AirGround::Reserved => Velocity::Unknown,
    };
    let rebroadcast = qualifier.is_rebroadcast();
    StateVector {
        position,
        altitude_type,
        altitude_ft: altitude(bits(data, 11, 1, 12)),
        nic,
        air_ground,
        velocity,
        utc_coupled: (!rebroadcast).then(|| flag(data, 17, 5)),
        uplink_feedback: (!rebroadcast).then(|| bits(data, 17, 6, 3) as u8),
        tisb_site_id: rebroadcast.then(|| bits(data, 17, 5, 4) as u8),
    }
}

/// DO-282B base-40 character set of the MS call sign field.
const BASE40: &[u8; 40] = b"0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZ *??";

fn decode_mode_status(data: &[u8]) -> ModeStatus {
    let w1 = bits(data, 18, 1, 16);
    let w2 = bits(data, 20, 1, 16);
    let w3 = bits(data, 22, 1, 16);
    let digits = [
        (w1 / 40) % 40,
        w1 % 40,
        (w2 / 1600) % 40,
        (w2 / 40) % 40,
        w2 % 40,
        (w3 / 1600) % 40,
        (w3 / 40) % 40,
        w3 % 40,
    ];
    let mut text: String<8> = String::new();
    for d in digits {
        let c = BASE40.get(d as usize).copied().unwrap_or(b'?');
        // Capacity is exactly the eight characters.
        let _ = text.push(char::from(c));
    }
    let trimmed_len = text.trim_end_matches([' ', '*']).len();
    text.truncate(trimmed_len);
    let identity = if text.is_empty() {
        None
    } else if flag(data, 27, 7) {
        Some(Identity::Callsign(text))
    } else {
        let b = text.as_bytes();
        Some(match b.get(..4) {
            Some(code) if b.len() == 4 && code.iter().all(|c| (b'0'..=b'7').contains(c)) => {
                Identity::Squawk(
                    code.iter()
                        .fold(0u16, |a, &c| (a << 4) | u16::from(c - b'0')),
                )
            }
            _ => Identity::FlightPlanId(text),
        })
    };
    ModeStatus {
        emitter_category: ((w1 / 1600) % 40) as u8,
        identity,
        emergency: bits(data, 24, 1, 3) as u8,
        uat_version: bits(data, 24, 4, 3) as u8,
        sil: bits(data, 24, 7, 2) as u8,
        transmit_mso: bits(data, 25, 1, 6) as u8,
        sda: bits(data, 25, 7, 2) as u8,
        nac_p: bits(data, 26, 1, 4) as u8,
        nac_v: bits(data, 26, 5, 3) as u8,
        nic_baro: flag(data, 26, 8),
        uat_in: flag(data, 27, 1),
        es_in: flag(data, 27, 2),
        tcas_operational: flag(data, 27, 3),
        tcas_ra_active: flag(data, 27, 4),
        ident_active: flag(data, 27, 5),
        atc_services: flag(data, 27, 6),
        sil_supplement: flag(data, 27, 8),
        gva: bits(data, 28, 1, 2) as u8,
        single_antenna: flag(data, 28, 3),
        nic_supplement: flag(data, 28, 4),
    }
}

fn decode_target_state(data: &[u8], byte: usize) -> TargetState {
    let sel_alt = bits(data, byte, 2, 11);
    let baro = bits(data, byte + 1, 5, 9);
    let heading_valid = flag(data, byte + 2, 6);
    let heading_raw = bits(data, byte + 2, 7, 9);
    let modes_valid = flag(data, byte + 3, 8);
    let mode = |bit: usize| modes_valid.then(|| flag(data, byte + 4, bit));
    TargetState {
        selected_altitude_fms: flag(data, byte, 1),
        selected_altitude_ft: (sel_alt != 0).then(|| (sel_alt as i32 - 1) * 32),
        baro_setting_hpa: (baro != 0).then(|| 800.0 + (baro - 1) as f32 * 0.8),
        // Sign bit + 8 bits read as one 9-bit angle on [0, 360), the 1090 ES target-state
        // convention. dump978-fa reads them sign-magnitude (-x for sign set), which differs
        // whenever the sign bit is set; no reference vector settles it (see the report).
        selected_heading_deg: heading_valid.then(|| heading_raw as f32 * (180.0 / 256.0)),
        autopilot: mode(1),
        vnav: mode(2),
        altitude_hold: mode(3),
        approach: mode(4),
        lnav: mode(5),
    }
}

/// uat2text-style description of an emitter category (DO-282B table 2-21).
pub const fn emitter_category_description(category: u8) -> &'static str {
    match category {
        0 => "No information",
        1 => "Light <= 7000 kg",
        2 => "Medium Wake 7000-34000 kg",
        3 => "Medium Wake 34000-136000 kg",
        4 => "Medium Wake High Vortex",
        5 => "Heavy",
        6 => "Highly Maneuverable",
        7 => "Rotorcraft",
        9 => "Glider/Sailplane",
        10 => "Lighter than air",
        11 => "Parachutist / sky diver",
        12 => "Ultra light / hang glider / paraglider",
        14 => "UAV",
        15 => "Space / transatmospheric",
        17 => "Emergency vehicle",
        18 => "Service vehicle",
        19 => "Point obstacle",
        20 => "Cluster obstacle",
        21 => "Line obstacle",
        _ => "Reserved",
    }
}

/// The UAT-specific header of a ground uplink (DO-282B §2.2.3.2.2, bytes 1–8); the 424
/// bytes of FIS-B information frames after it are not decoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UplinkHeader {
    /// Ground station (latitude, longitude), degrees, same scaling as the SV.
    pub station: (f64, f64),
    /// 6.8: the station position is valid.
    pub position_valid: bool,
    /// 7.1
    pub utc_coupled: bool,
    /// 7.3: application data valid.
    pub app_data_valid: bool,
    /// 7.4–7.8: the uplink slot the station transmits in.
    pub slot_id: u8,
    /// 8.1–8.4
    pub tisb_site_id: u8,
}

/// Recognises an uplink: checks its length and reads its UAT-specific header.
pub fn recognise_uplink(data: &[u8]) -> Result<UplinkHeader, UatError> {
    if data.len() != UAT_UPLINK_LEN {
        return Err(UatError::WrongLength(data.len()));
    }
    let scale = 360.0 / 16_777_216.0;
    let mut lat = f64::from(bits(data, 1, 1, 23)) * scale;
    if lat > 90.0 {
        lat -= 180.0;
    }
    let mut lon = f64::from(bits(data, 3, 8, 24)) * scale;
    if lon > 180.0 {
        lon -= 360.0;
    }
    Ok(UplinkHeader {
        station: (lat, lon),
        position_valid: flag(data, 6, 8),
        utc_coupled: flag(data, 7, 1),
        app_data_valid: flag(data, 7, 3),
        slot_id: bits(data, 7, 4, 5) as u8,
        tisb_site_id: bits(data, 8, 1, 4) as u8,
    })
}

/// Counts what a stream of UAT frames held, for decode summaries.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UatCounts {
    pub downlinks: u64,
    pub uplinks: u64,
    pub errors: u64,
    /// Downlinks per payload type 0–31.
    pub payload_types: [u64; 32],
}

impl UatCounts {
    pub fn record_downlink(&mut self, result: &Result<Downlink, UatError>) {
        match result {
            Ok(d) => {
                self.downlinks = self.downlinks.saturating_add(1);
                if let Some(slot) = self
                    .payload_types
                    .get_mut(usize::from(d.header.payload_type))
                {
                    *slot = slot.saturating_add(1);
                }
            }
            Err(_) => self.errors = self.errors.saturating_add(1),
        }
    }

    pub fn record_uplink(&mut self, result: &Result<UplinkHeader, UatError>) {
        match result {
            Ok(_) => self.uplinks = self.uplinks.saturating_add(1),
            Err(_) => self.errors = self.errors.saturating_add(1),
        }
    }
}
