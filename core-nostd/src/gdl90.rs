//! GDL 90 message decoding (Garmin GDL 90 Data Interface Specification 560-1058-00 Rev A):
//! Heartbeat (§3.1, ID 0), Uplink Data (§3.2, ID 7), Ownship Report (§3.4, ID 10), Ownship
//! Geometric Altitude (§3.8, ID 11), Traffic Report (§3.5, ID 20) and the Basic / Long UAT
//! pass-through reports (§3.6 / §3.7, IDs 30 / 31, whose payloads go to [`crate::uat`]).
//! Other IDs (vendor extensions such as Stratux 0xCC or ForeFlight 0x65) are an
//! [`Gdl90Error::UnknownId`]: the caller skips them and [`Gdl90Counts`] counts them.
//!
//! Input is one message as [`crate::framing::Gdl90Framer`] emits it: ID byte + data,
//! unstuffed, FCS already checked and removed. Multi-byte fields are MSB first except the
//! heartbeat time stamp and the TOR fields (LSB first), as the ICD says (`adsb.md` §3.4).

use heapless::String;

/// Message IDs this module decodes (ICD Table 2).
pub mod id {
    pub const HEARTBEAT: u8 = 0;
    pub const UPLINK_DATA: u8 = 7;
    pub const OWNSHIP_REPORT: u8 = 10;
    pub const OWNSHIP_GEOMETRIC_ALTITUDE: u8 = 11;
    pub const TRAFFIC_REPORT: u8 = 20;
    pub const BASIC_UAT_REPORT: u8 = 30;
    pub const LONG_UAT_REPORT: u8 = 31;
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gdl90Error {
    /// No message ID byte.
    Empty,
    /// A message ID this decoder does not handle.
    UnknownId(u8),
    /// A known ID with the wrong length (ID byte included).
    WrongLength { id: u8, len: usize, expected: usize },
}

/// Heartbeat (§3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    pub gps_position_valid: bool,
    pub maintenance_required: bool,
    pub ident: bool,
    /// "Address Type talkback": the ownship is using an anonymous (temporary) address.
    pub anonymous_address: bool,
    pub gps_battery_low: bool,
    pub ratcs: bool,
    pub uat_initialized: bool,
    pub csa_requested: bool,
    pub csa_not_available: bool,
    pub utc_ok: bool,
    /// Seconds since 0000Z, 17 bits (bit 16 lives in status byte 2, bit 7).
    pub time_of_day_s: u32,
    /// UAT uplinks received in the previous second (5 bits).
    pub uplinks_received: u8,
    /// Basic + long UAT messages received in the previous second (10 bits, capped at 1023).
    pub basic_long_received: u16,
}

/// Traffic / ownship report address type (§3.5.1.2, `t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AddressType {
    AdsbIcao,
    AdsbSelfAssigned,
    TisbIcao,
    TisbTrackFile,
    SurfaceVehicle,
    GroundStationBeacon,
    Reserved(u8),
}

impl AddressType {
    pub const fn from_code(code: u8) -> Self {
        match code {
            0 => AddressType::AdsbIcao,
            1 => AddressType::AdsbSelfAssigned,
            2 => AddressType::TisbIcao,
            3 => AddressType::TisbTrackFile,
            4 => AddressType::SurfaceVehicle,
            5 => AddressType::GroundStationBeacon,
            other => AddressType::Reserved(other),
        }
    }
}

/// Meaning of the report's `tt` field (misc bits 1–0, §3.5.1.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrackType {
    Invalid,
    TrueTrack,
    MagneticHeading,
    TrueHeading,
}

/// Traffic Report (ID 20) and Ownship Report (ID 10) body (§3.5.1).
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficReport {
    /// Traffic alert status `s` (1 = alert).
    pub alert: bool,
    pub address_type: AddressType,
    pub address: u32,
    /// (latitude, longitude) degrees; None when lat, lon and NIC are all zero (§3.5.1.3).
    pub position: Option<(f64, f64)>,
    /// Pressure altitude, 25 ft steps; None when 0xFFF.
    pub pressure_altitude_ft: Option<i32>,
    pub airborne: bool,
    pub extrapolated: bool,
    pub track_type: TrackType,
    pub nic: u8,
    pub nac_p: u8,
    /// Horizontal velocity, kt; 4094 means "4094 or more"; None when 0xFFF.
    pub horizontal_velocity_kt: Option<u16>,
    /// Vertical velocity, ft/min (64 fpm steps); None when 0x800.
    pub vertical_velocity_fpm: Option<i32>,
    /// Track or heading (per `track_type`), degrees [0, 360); None when `track_type` is
    /// invalid.
    pub track_deg: Option<f32>,
    pub emitter_category: u8,
    /// Call sign with trailing spaces trimmed.
    pub callsign: String<8>,
    /// Emergency / priority code `p`.
    pub emergency: u8,
}

/// Ownship Geometric Altitude (ID 11, §3.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OwnshipGeometricAltitude {
    /// Geometric altitude, 5 ft steps.
    pub altitude_ft: i32,
    pub vertical_warning: bool,
    /// Vertical figure of merit, m; 32766 means "32766 or more"; None when 0x7FFF.
    pub vfom_m: Option<u16>,
}

/// One decoded message; pass-through payloads borrow the input.
#[derive(Debug, Clone, PartialEq)]
pub enum Message<'a> {
    Heartbeat(Heartbeat),
    OwnshipReport(TrafficReport),
    OwnshipGeometricAltitude(OwnshipGeometricAltitude),
    TrafficReport(TrafficReport),
    /// Uplink Data: time of reception in 80 ns units (None when 0xFFFFFF) and the 432-byte
    /// UAT uplink payload.
    UplinkData {
        time_of_reception: Option<u32>,
        payload: &'a [u8],
    },
    /// Basic (18-byte) or long (34-byte) UAT downlink payload, for [`crate::uat`].
    UatReport {
        time_of_reception: Option<u32>,
        payload: &'a [u8],
    },
}

fn check_len(data: &[u8], expected: usize) -> Result<(), Gdl90Error> {
    let id = data.first().copied().unwrap_or(0);
    if data.len() == expected {
        Ok(())
    } else {
        Err(Gdl90Error::WrongLength {
            id,
            len: data.len(),
            expected,
        })
    }
}

fn byte(data: &[u8], i: usize) -> u8 {
    data.get(i).copied().unwrap_or(0)
}

fn be24(data: &[u8], i: usize) -> u32 {
    (u32::from(byte(data, i)) << 16)
        | (u32::from(byte(data, i + 1)) << 8)
        | u32::from(byte(data, i + 2))
}

/// 24-bit LSB-first time of reception; 0xFFFFFF = invalid.
fn time_of_reception(data: &[u8]) -> Option<u32> {
    let t = u32::from(byte(data, 1))
        | (u32::from(byte(data, 2)) << 8)
        | (u32::from(byte(data, 3)) << 16);
    (t != 0xFF_FFFF).then_some(t)
}

/// Decodes one GDL 90 message (ID + data, FCS removed).
pub fn decode(data: &[u8]) -> Result<Message<'_>, Gdl90Error> {
    let &msg_id = data.first().ok_or(Gdl90Error::Empty)?;
    match msg_id {
        id::HEARTBEAT => {
            check_len(data, 7)?;
            Ok(Message::Heartbeat(decode_heartbeat(data)))
        }
        id::UPLINK_DATA => {
            check_len(data, 436)?;
            Ok(Message::UplinkData {
                time_of_reception: time_of_reception(data),
                payload: data.get(4..).unwrap_or(&[]),
            })
        }
        id::OWNSHIP_REPORT => {
            check_len(data, 28)?;
            Ok(Message::OwnshipReport(decode_report(data)))
        }
        id::TRAFFIC_REPORT => {
            check_len(data, 28)?;
            Ok(Message::TrafficReport(decode_report(data)))
        }
        id::OWNSHIP_GEOMETRIC_ALTITUDE => {
            check_len(data, 5)?;
            let metrics = u16::from_be_bytes([byte(data, 3), byte(data, 4)]);
            let vfom = metrics & 0x7FFF;
            Ok(Message::OwnshipGeometricAltitude(
                OwnshipGeometricAltitude {
                    altitude_ft: i32::from(i16::from_be_bytes([byte(data, 1), byte(data, 2)])) * 5,
                    vertical_warning: metrics & 0x8000 != 0,
                    vfom_m: (vfom != 0x7FFF).then_some(vfom),
                },
            ))
        }
        id::BASIC_UAT_REPORT | id::LONG_UAT_REPORT => {
            check_len(
                data,
                if msg_id == id::BASIC_UAT_REPORT {
                    22
                } else {
                    38
                },
            )?;
            Ok(Message::UatReport {
                time_of_reception: time_of_reception(data),
                payload: data.get(4..).unwrap_or(&[]),
            })
        }
        other => Err(Gdl90Error::UnknownId(other)),
    }
}

fn decode_heartbeat(data: &[u8]) -> Heartbeat {
    let s1 = byte(data, 1);
    let s2 = byte(data, 2);
    let ts =
        u32::from(byte(data, 3)) | (u32::from(byte(data, 4)) << 8) | (u32::from(s2 >> 7) << 16);
    let c1 = byte(data, 5);
    Heartbeat {
        gps_position_valid: s1 & 0x80 != 0,
        maintenance_required: s1 & 0x40 != 0,
        ident: s1 & 0x20 != 0,
        anonymous_address: s1 & 0x10 != 0,
        gps_battery_low: s1 & 0x08 != 0,
        ratcs: s1 & 0x04 != 0,
        uat_initialized: s1 & 0x01 != 0,
        csa_requested: s2 & 0x40 != 0,
        csa_not_available: s2 & 0x20 != 0,
        utc_ok: s2 & 0x01 != 0,
        time_of_day_s: ts,
        uplinks_received: c1 >> 3,
        basic_long_received: (u16::from(c1 & 0x03) << 8) | u16::from(byte(data, 6)),
    }
}

/// Sign-extends a 24-bit two's complement semicircle value to degrees (LSB = 180 / 2^23).
fn semicircles(raw: u32) -> f64 {
    let signed = ((raw << 8) as i32) >> 8;
    f64::from(signed) * (180.0 / 8_388_608.0)
}

fn decode_report(data: &[u8]) -> TrafficReport {
    let st = byte(data, 1);
    let raw_lat = be24(data, 5);
    let raw_lon = be24(data, 8);
    let alt_misc = (u16::from(byte(data, 11)) << 8) | u16::from(byte(data, 12));
    let raw_alt = alt_misc >> 4;
    let misc = (alt_misc & 0x0F) as u8;
    let ia = byte(data, 13);
    let nic = ia >> 4;
    let hv = be24(data, 14);
    let raw_h = (hv >> 12) as u16;
    let raw_v = (hv & 0xFFF) as u16;
    let track_type = match misc & 0x03 {
        0 => TrackType::Invalid,
        1 => TrackType::TrueTrack,
        2 => TrackType::MagneticHeading,
        _ => TrackType::TrueHeading,
    };
    let mut callsign: String<8> = String::new();
    for i in 19..27 {
        let c = byte(data, i);
        // Only printable ASCII is kept; the capacity is exactly the 8 characters.
        let _ = callsign.push(if (0x20..0x7F).contains(&c) {
            char::from(c)
        } else {
            '?'
        });
    }
    let trimmed = callsign.trim_end().len();
    callsign.truncate(trimmed);
    TrafficReport {
        alert: st >> 4 == 1,
        address_type: AddressType::from_code(st & 0x0F),
        address: be24(data, 2),
        position: (raw_lat != 0 || raw_lon != 0 || nic != 0)
            .then(|| (semicircles(raw_lat), semicircles(raw_lon))),
        pressure_altitude_ft: (raw_alt != 0xFFF).then(|| i32::from(raw_alt) * 25 - 1000),
        airborne: misc & 0x08 != 0,
        extrapolated: misc & 0x04 != 0,
        track_type,
        nic,
        nac_p: ia & 0x0F,
        horizontal_velocity_kt: (raw_h != 0xFFF).then_some(raw_h),
        vertical_velocity_fpm: (raw_v != 0x800).then(|| i32::from(((raw_v << 4) as i16) >> 4) * 64),
        track_deg: (track_type != TrackType::Invalid)
            .then(|| f32::from(byte(data, 17)) * (360.0 / 256.0)),
        emitter_category: byte(data, 18),
        callsign,
        emergency: byte(data, 27) >> 4,
    }
}

/// Per-ID message counts of a GDL 90 stream, unknown IDs included.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gdl90Counts {
    /// Decoded messages per ID.
    pub decoded: [u64; 256],
    /// Messages skipped because their ID is not decoded here, per ID (vendor IDs such as
    /// Stratux 0xCC have the MSB set).
    pub unknown: [u64; 256],
    /// Known IDs with the wrong length.
    pub wrong_length: u64,
}

impl Default for Gdl90Counts {
    fn default() -> Self {
        Gdl90Counts {
            decoded: [0; 256],
            unknown: [0; 256],
            wrong_length: 0,
        }
    }
}

impl Gdl90Counts {
    pub fn record(&mut self, data: &[u8], result: &Result<Message<'_>, Gdl90Error>) {
        let id = usize::from(data.first().copied().unwrap_or(0));
        let slot = match result {
            Ok(_) => self.decoded.get_mut(id),
            Err(Gdl90Error::UnknownId(_)) => self.unknown.get_mut(id),
            Err(_) => Some(&mut self.wrong_length),
        };
        if let Some(slot) = slot {
            *slot = slot.saturating_add(1);
        }
    }

    pub fn total_unknown(&self) -> u64 {
        self.unknown.iter().fold(0u64, |a, &b| a.saturating_add(b))
    }
}
