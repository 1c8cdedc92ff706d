//! Mode S / ADS-B (1090 MHz) message decoder: one 56- or 112-bit frame in, one typed
//! [`Message`] out, with no heap, no panic reachable from the input, and CRC repair.
//!
//! Follows ICAO Annex 10 Vol. IV (Mode S downlink formats, §3.1.2) and, for the extended
//! squitter ME field, RTCA DO-260B / ICAO Doc 9871 (ADS-B versions 0, 1 and 2). Field names
//! follow the standards (DF, CA, FS, VS, TC, SS, NIC, NACp, SIL, ...) in the style of
//! readsb / rs1090: one file per message family.
//! - [`crc`]: CRC-24 (generator 0xFFF409) and the syndrome tables used for repair.
//! - [`altitude`]: the AC13 / AC12 altitude fields (Q-bit and Gillham) and the ID13 squawk.
//! - [`callsign`]: the 6-bit character set of identification messages.
//! - [`df`]: surveillance, ACAS, all-call and Comm-B bodies (DF0/4/5/11/16/20/21).
//! - [`es`]: the extended squitter ME field by type code (DF17/18).
//! - [`commb`]: Comm-B registers (BDS 1,0 1,7 2,0 3,0 4,0 5,0 6,0) read from a DF20/21 MB
//!   field; BDS 3,0, the ACAS RA report, also from a DF16 MV and the ES RA broadcast
//!   ([`Message::acas_ra`]).
//!
//! Address/parity: DF17/18 carry the address in clear and the CRC remainder must be zero
//! (1-bit repair by default, 2-bit behind [`DecodeOptions::fix_two_bits`]). DF11 leaves
//! the interrogator code in the remainder. DF0/4/5/16/20/21 overlay the address on the
//! parity, so the address is the remainder itself and cannot be verified here: the caller
//! (aircraft table) accepts it only for an address it already heard in a DF11/17/18.

pub mod altitude;
pub mod callsign;
pub mod commb;
pub mod crc;
pub mod df;
pub mod es;

pub use altitude::Squawk;
pub use callsign::Callsign;
pub use df::{AcasBody, CommBBody, FlightStatus, SurveillanceBody, VerticalStatus};
pub use es::{AddressType, ControlField, Me};

/// Frame length of DF0-15 (bits).
pub const SHORT_BITS: usize = 56;
/// Frame length of DF16-31 (bits).
pub const LONG_BITS: usize = 112;

/// Options of [`decode`]. The defaults match readsb's: 1-bit repair on, 2-bit off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DecodeOptions {
    /// Repair a single flipped bit of DF11/17/18 from the CRC syndrome.
    pub fix_one_bit: bool,
    /// Also repair two flipped bits of DF17/18 (never DF11, where it is ambiguous with the
    /// interrogator code). Off by default: it raises the rate of phantom decodes.
    pub fix_two_bits: bool,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            fix_one_bit: true,
            fix_two_bits: false,
        }
    }
}

/// Why a frame was not decoded. The caller counts these; none is fatal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeSError {
    /// The byte count does not fit the DF (7 bytes for DF0-15, 14 for DF16-31).
    WrongLength { df: u8, len: usize },
    /// DF11/17/18 whose CRC remainder is non-zero and could not be repaired.
    BadCrc { df: u8, syndrome: u32 },
    /// A DF this decoder does not handle (19, 22, 24-31 Comm-D/military, 1-3, 6-10, ...).
    UnsupportedDf(u8),
}

impl core::fmt::Display for ModeSError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::WrongLength { df, len } => write!(f, "DF{df} frame of {len} bytes"),
            Self::BadCrc { df, syndrome } => {
                write!(f, "DF{df} CRC remainder {syndrome:06X} not repairable")
            }
            Self::UnsupportedDf(df) => write!(f, "DF{df} not decoded"),
        }
    }
}

/// How [`Message::address`] was obtained, which says how far it can be trusted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AddressSource {
    /// AA field of a DF11/17/18 whose CRC checked (possibly after repair).
    Announced,
    /// Address/parity overlay (DF0/4/5/16/20/21): the CRC remainder. A corrupted frame
    /// yields a wrong address, so accept it only for an address already known.
    Parity,
}

/// One decoded Mode S frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Message {
    /// Downlink format (0-24; DF24+ are all reported as 24).
    pub df: u8,
    /// 24-bit ICAO (or, for some DF18 control fields, non-ICAO) address.
    pub address: u32,
    pub address_source: AddressSource,
    /// Bits flipped by CRC repair (0, 1 or 2).
    pub crc_fixed_bits: u8,
    pub body: Body,
}

impl Message {
    /// The ACAS resolution advisory report the message carries, if it may carry one: a DF16
    /// MV or DF20/21 MB whose first byte is the BDS code 0x30 ([`commb::bds30_coordination`],
    /// [`commb::bds30`]), or an ES type code 28 subtype 2 broadcast. `Some(Err(_))`: it
    /// announces one but does not hold a valid TCAS-layout report.
    pub fn acas_ra(&self) -> Option<Result<commb::AcasRa, commb::AcasRaError>> {
        match &self.body {
            Body::LongAcas { mv, .. } if mv[0] == 0x30 => Some(commb::bds30_coordination(mv)),
            Body::CommBAltitude(c) | Body::CommBIdentity(c) if c.mb[0] == 0x30 => Some(commb::bds30(&c.mb)),
            Body::ExtendedSquitter { me: Me::AcasRaBroadcast { report, .. }, .. }
            | Body::ExtendedSquitterNonTransponder { me: Some(Me::AcasRaBroadcast { report, .. }), .. } => Some(*report),
            _ => None,
        }
    }
}

/// The DF-specific content of a [`Message`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Body {
    /// DF0 short air-air surveillance (ACAS).
    ShortAcas(AcasBody),
    /// DF4 surveillance altitude reply.
    AltitudeReply(SurveillanceBody),
    /// DF5 surveillance identity reply.
    IdentityReply(SurveillanceBody),
    /// DF11 all-call reply / acquisition squitter.
    AllCall {
        /// Transponder capability (0-7).
        ca: u8,
        /// Interrogator identifier (II 1-15 or SI 16-79 as code 0-79+); 0 = squitter.
        iid: u8,
    },
    /// DF16 long air-air surveillance (ACAS) with its 56-bit MV field.
    LongAcas { acas: AcasBody, mv: [u8; 7] },
    /// DF17 extended squitter from a Mode S transponder.
    ExtendedSquitter {
        /// Transponder capability (0-7).
        ca: u8,
        me: Me,
    },
    /// DF18 extended squitter from a non-transponder device, TIS-B or ADS-R.
    ExtendedSquitterNonTransponder {
        cf: ControlField,
        address_type: AddressType,
        /// `None` where the CF does not use the ES formats (TIS-B coarse, management).
        me: Option<Me>,
        /// The raw ME field (always present, e.g. for TIS-B coarse positions).
        me_raw: [u8; 7],
    },
    /// DF20 Comm-B altitude reply.
    CommBAltitude(CommBBody),
    /// DF21 Comm-B identity reply.
    CommBIdentity(CommBBody),
}

/// The DF of a frame: its first 5 bits, with DF24-31 folded onto 24 (Annex 10: a first
/// `11` pair means Comm-D, whatever follows).
#[inline]
pub fn downlink_format(first_byte: u8) -> u8 {
    let df = first_byte >> 3;
    if df >= 24 {
        24
    } else {
        df
    }
}

/// Expected frame length in bytes for a DF (7 or 14).
#[inline]
pub fn frame_bytes(df: u8) -> usize {
    if df >= 16 {
        LONG_BITS / 8
    } else {
        SHORT_BITS / 8
    }
}

/// Decodes one Mode S frame (7 or 14 bytes: DF, payload, parity).
///
/// DF17/18 and DF11 must pass the CRC (after the repair [`DecodeOptions`] allow); the
/// repaired bits are reported in [`Message::crc_fixed_bits`]. The other DFs always decode
/// and carry the address recovered from their parity ([`AddressSource::Parity`]).
pub fn decode(data: &[u8], opts: &DecodeOptions) -> Result<Message, ModeSError> {
    let Some(&first) = data.first() else {
        return Err(ModeSError::WrongLength { df: 0, len: 0 });
    };
    let df = downlink_format(first);
    let want = frame_bytes(df);
    if data.len() != want {
        return Err(ModeSError::WrongLength {
            df,
            len: data.len(),
        });
    }
    match df {
        0 | 4 | 5 | 11 | 16 | 17 | 18 | 20 | 21 => {}
        other => return Err(ModeSError::UnsupportedDf(other)),
    }
    // Conversions, not slice copies: no length-mismatch panic path exists in the binary.
    if let Ok(frame) = <[u8; 14]>::try_from(data) {
        return decode_long(df, frame, opts);
    }
    if let Ok(frame) = <[u8; 7]>::try_from(data) {
        return decode_short(df, frame, opts);
    }
    Err(ModeSError::WrongLength {
        df,
        len: data.len(),
    })
}

fn decode_short(df: u8, mut frame: [u8; 7], opts: &DecodeOptions) -> Result<Message, ModeSError> {
    let syndrome = crc::syndrome(&frame);
    match df {
        11 => {
            // The remainder is the 7-bit interrogator code; anything above it is an error,
            // repaired (assuming IID 0, the squitter) only for one bit, as readsb does.
            let (iid, fixed) = if syndrome & !0x7F == 0 {
                (syndrome as u8, 0)
            } else if opts.fix_one_bit {
                match crc::single_bit_error(syndrome, SHORT_BITS) {
                    Some(bit) => {
                        flip_bit(&mut frame, bit);
                        (0, 1)
                    }
                    None => return Err(ModeSError::BadCrc { df, syndrome }),
                }
            } else {
                return Err(ModeSError::BadCrc { df, syndrome });
            };
            Ok(Message {
                df,
                address: address_field(&frame),
                address_source: AddressSource::Announced,
                crc_fixed_bits: fixed,
                body: Body::AllCall {
                    ca: frame[0] & 7,
                    iid,
                },
            })
        }
        _ => {
            let body = match df {
                0 => Body::ShortAcas(df::acas(&frame)),
                4 => Body::AltitudeReply(df::surveillance(&frame, true)),
                _ => Body::IdentityReply(df::surveillance(&frame, false)),
            };
            Ok(Message {
                df,
                address: syndrome,
                address_source: AddressSource::Parity,
                crc_fixed_bits: 0,
                body,
            })
        }
    }
}

fn decode_long(df: u8, mut frame: [u8; 14], opts: &DecodeOptions) -> Result<Message, ModeSError> {
    let syndrome = crc::syndrome(&frame);
    let mut mb = [0u8; 7];
    match df {
        17 | 18 => {
            let fixed = if syndrome == 0 {
                0
            } else {
                repair_long(&mut frame, syndrome, opts)
                    .ok_or(ModeSError::BadCrc { df, syndrome })?
            };
            mb.copy_from_slice(&frame[4..11]);
            let address = address_field(&frame);
            let ca_or_cf = frame[0] & 7;
            let body = if df == 17 {
                Body::ExtendedSquitter {
                    ca: ca_or_cf,
                    me: es::decode_me(&mb),
                }
            } else {
                let cf = ControlField::from_bits(ca_or_cf);
                let me = cf.uses_es_formats().then(|| es::decode_me(&mb));
                Body::ExtendedSquitterNonTransponder {
                    cf,
                    address_type: es::address_type(cf, &mb),
                    me,
                    me_raw: mb,
                }
            };
            Ok(Message {
                df,
                address,
                address_source: AddressSource::Announced,
                crc_fixed_bits: fixed,
                body,
            })
        }
        _ => {
            mb.copy_from_slice(&frame[4..11]);
            let mut short = [0u8; 7];
            short[..4].copy_from_slice(&frame[..4]);
            let body = match df {
                16 => Body::LongAcas {
                    acas: df::acas(&short),
                    mv: mb,
                },
                20 => Body::CommBAltitude(df::comm_b(&short, mb, true)),
                _ => Body::CommBIdentity(df::comm_b(&short, mb, false)),
            };
            Ok(Message {
                df,
                address: syndrome,
                address_source: AddressSource::Parity,
                crc_fixed_bits: 0,
                body,
            })
        }
    }
}

/// Flips the bits a syndrome points at; returns how many, or None when not repairable.
fn repair_long(frame: &mut [u8; 14], syndrome: u32, opts: &DecodeOptions) -> Option<u8> {
    if !opts.fix_one_bit && !opts.fix_two_bits {
        return None;
    }
    if let Some(bit) = crc::single_bit_error(syndrome, LONG_BITS) {
        if opts.fix_one_bit {
            flip_bit(frame, bit);
            return Some(1);
        }
        return None;
    }
    if opts.fix_two_bits {
        if let Some((a, b)) = crc::two_bit_error(syndrome, LONG_BITS) {
            flip_bit(frame, a);
            flip_bit(frame, b);
            return Some(2);
        }
    }
    None
}

#[inline]
fn flip_bit(frame: &mut [u8], bit: usize) {
    if let Some(byte) = frame.get_mut(bit / 8) {
        *byte ^= 0x80 >> (bit % 8);
    }
}

/// The AA field (bits 9-32) of DF11/17/18.
#[inline]
fn address_field(frame: &[u8]) -> u32 {
    match frame {
        [_, a, b, c, ..] => (u32::from(*a) << 16) | (u32::from(*b) << 8) | u32::from(*c),
        _ => 0,
    }
}
