//! Synthesis of dongle byte streams from TrajAir scenes (`trajaird synth`).
//!
//! A scene row (Frame, ID, x, y, z) says where aircraft ID was during second Frame. Each row
//! becomes the messages a real transponder would have sent in that second:
//! - Mode S (Beast/AVR): DF17 airborne position at +0.05 s (CPR even) and +0.55 s (CPR odd),
//!   i.e. 2 Hz with alternating formats; DF17 velocity at +0.15 s and +0.65 s; DF17
//!   identification every 5th second of the track at +0.30 s; a DF11 squitter at +0.45 s;
//!   during an ACAS RA event (`acas`), the RA report as an ES broadcast at +0.25 s, a DF16
//!   coordination reply at +0.35 s and a DF20 Comm-B reply at +0.40 s.
//! - UAT (dump978-fa text): one ADS-B downlink per second at +0.20 s, a long one (with the
//!   callsign) every 5th second, a basic one otherwise.
//! - GDL 90 (TRJCAP1 container): a heartbeat at +0.00 s each second, then a Traffic Report
//!   per aircraft at +0.10 s.
//!
//! Both position messages of a second carry the row's position: TrajAir's rows are means
//! over the second (`resample('S').mean()`), so reporting the row's position within its
//! second is what gives that row back. Aircraft are staggered by 10 ms so their messages
//! interleave. Positions come from the inverse runway frame; altitude from z in 25 ft
//! steps; velocity and track from the neighbouring rows.
//!
//! Impairments (all seeded): dropped frames, repairable errors (1 bit flipped for Mode S,
//! `rs=` corrections for UAT), unrepairable errors (2 bits for Mode S, so the default 1-bit
//! repair rejects them; UAT frames dump978 could not correct are never printed; a flipped
//! bit under the GDL 90 FCS), timing jitter, and garbage between frames. DF11 squitters are
//! only ever dropped, never damaged: their parity field carries the interrogator code, so a
//! damaged DF11 can decode as a valid reply with another code and no decoder can tell.
pub mod acas;
pub mod bits;
pub mod capture;
pub mod cpr;
pub mod gdl90;
pub mod modes;
pub mod uat;

use std::collections::BTreeMap;
use trajair_core::frame::{z_km_to_altitude_ft_25, RunwayFrame};
use trajair_core::modes::commb::{AcasRa, Threat};
use trajair_core::scene::{parse_row, SceneRow};

/// Output formats: the daemon's input formats.
pub use crate::input_format::InputFormat as Format;

/// Impairments and timing.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Impairments {
    pub seed: u64,
    pub drop: f64,
    pub repairable: f64,
    pub unrepairable: f64,
    /// Uniform timing jitter, +- milliseconds (at most 40, so messages stay in their second).
    pub jitter_ms: f64,
    /// Probability of a garbage burst after a frame.
    pub garbage: f64,
}

impl Default for Impairments {
    fn default() -> Self {
        Self { seed: 1, drop: 0.0, repairable: 0.0, unrepairable: 0.0, jitter_ms: 0.0, garbage: 0.0 }
    }
}

/// What happened to one generated message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Fate {
    Sent,
    Dropped,
    Repairable,
    Unrepairable,
}

/// Message kinds, for the log and the counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    PositionEven,
    PositionOdd,
    Velocity,
    Identification,
    Df11,
    AcasBroadcast,
    AcasCoordination,
    AcasCommB,
    UatBasic,
    UatLong,
    Gdl90Heartbeat,
    Gdl90Traffic,
}

/// One generated message, for the optional log.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LogEntry {
    pub time_s: f64,
    pub address: u32,
    pub frame: i64,
    pub kind: Kind,
    pub fate: Fate,
}

/// Totals written next to the capture (`<capture>.json`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Manifest {
    pub rows: usize,
    pub aircraft: usize,
    pub first_frame: i64,
    pub last_frame: i64,
    pub generated: u64,
    pub sent_clean: u64,
    pub dropped: u64,
    pub repairable: u64,
    pub unrepairable: u64,
    pub garbage_bursts: u64,
    pub garbage_bytes: u64,
    pub by_kind: BTreeMap<String, u64>,
    pub bytes: u64,
}

/// Reads a scene file (`Frame ID x y z wind_x wind_y`, CRLF or LF).
pub fn read_scene(text: &str) -> Result<Vec<SceneRow>, String> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_row(l).map_err(|e| format!("line {}: {e:?}", i + 1)))
        .collect()
}

/// xorshift64*: small, seeded, reproducible.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// Per-row kinematics for the velocity/track fields.
#[derive(Clone, Copy, Debug)]
struct Kinematics {
    lat: f64,
    lon: f64,
    altitude_ft: i32,
    east_kt: f64,
    north_kt: f64,
    vertical_fpm: f64,
}

impl Kinematics {
    fn speed_kt(&self) -> f64 {
        self.east_kt.hypot(self.north_kt)
    }
    fn track_deg(&self) -> f64 {
        self.east_kt.atan2(self.north_kt).to_degrees().rem_euclid(360.0)
    }
}

const KT_PER_KM_S: f64 = 3600.0 / 1.852;
const FPM_PER_KM_S: f64 = 60.0 / 0.0003048;

fn kinematics(frame: &RunwayFrame, rows: &[&SceneRow], i: usize) -> Result<Kinematics, String> {
    let r = rows[i];
    let p = frame.to_lat_lon(r.x_km, r.y_km).map_err(|e| format!("row {r:?}: {e:?}"))?;
    // Central difference where both neighbours are 1 s away, else one-sided.
    let neighbour = |j: Option<usize>| j.and_then(|j| rows.get(j)).filter(|n| (n.frame - r.frame).abs() == 1);
    let prev = neighbour(i.checked_sub(1));
    let next = neighbour(Some(i + 1));
    let (a, b) = match (prev, next) {
        (Some(p), Some(n)) => (*p, *n),
        (None, Some(n)) => (r, *n),
        (Some(p), None) => (*p, r),
        (None, None) => (r, r),
    };
    let dt = ((b.frame - a.frame) as f64).max(1.0);
    let (dx, dy, dz) = ((b.x_km - a.x_km) / dt, (b.y_km - a.y_km) / dt, (b.z_km - a.z_km) / dt);
    // Runway frame to east/north: +x is along bearing psi, +y along psi - 90.
    let psi = frame.x_bearing_deg().to_radians();
    let east = dx * psi.sin() - dy * psi.cos();
    let north = dx * psi.cos() + dy * psi.sin();
    Ok(Kinematics {
        lat: p.lat_deg,
        lon: p.lon_deg,
        altitude_ft: z_km_to_altitude_ft_25(r.z_km),
        east_kt: east * KT_PER_KM_S,
        north_kt: north * KT_PER_KM_S,
        vertical_fpm: dz * FPM_PER_KM_S,
    })
}

/// One message before impairment: its time, its bytes, and how to corrupt it.
struct Planned {
    time_s: f64,
    address: u32,
    frame: i64,
    kind: Kind,
    payload: Vec<u8>,
}

/// Callsign for a synthesised identification: the address in hex (TrajAir has no tails).
fn callsign(address: u32) -> String {
    format!("{address:06X}")
}

fn plan(rows: &[SceneRow], format: Format, frame: &RunwayFrame, acas_events: &[acas::RaEvent]) -> Result<Vec<Planned>, String> {
    let mut by_aircraft: BTreeMap<u32, Vec<&SceneRow>> = BTreeMap::new();
    let mut by_second: BTreeMap<i64, Vec<&SceneRow>> = BTreeMap::new();
    for r in rows {
        by_aircraft.entry(r.id).or_default().push(r);
        by_second.entry(r.frame).or_default().push(r);
    }
    let mut out = Vec::new();
    for (k, (address, track)) in by_aircraft.iter_mut().enumerate() {
        track.sort_by_key(|r| r.frame);
        track.dedup_by_key(|r| r.frame);
        let stagger = (k % 10) as f64 * 0.01;
        let first = track.first().map_or(0, |r| r.frame);
        for i in 0..track.len() {
            let r = track[i];
            let kin = kinematics(frame, track, i)?;
            let t0 = r.frame as f64 + stagger;
            let mut push = |dt: f64, kind: Kind, payload: Vec<u8>| {
                out.push(Planned { time_s: t0 + dt, address: *address, frame: r.frame, kind, payload });
            };
            match format {
                Format::Beast | Format::Avr | Format::Mcu => {
                    for (dt, odd) in [(0.05, false), (0.55, true)] {
                        let (lat_cpr, lon_cpr) = cpr::encode_airborne(kin.lat, kin.lon, odd);
                        let me = modes::airborne_position_me(11, kin.altitude_ft, odd, lat_cpr, lon_cpr);
                        let kind = if odd { Kind::PositionOdd } else { Kind::PositionEven };
                        push(dt, kind, modes::df17(*address, me).to_vec());
                        let v = modes::velocity_me(kin.east_kt, kin.north_kt, kin.vertical_fpm);
                        push(dt + 0.10, Kind::Velocity, modes::df17(*address, v).to_vec());
                    }
                    if (r.frame - first) % 5 == 0 {
                        let me = modes::identification_me(4, 1, &callsign(*address));
                        push(0.30, Kind::Identification, modes::df17(*address, me).to_vec());
                    }
                    push(0.45, Kind::Df11, modes::df11(*address).to_vec());
                    let others = by_second.get(&r.frame).map_or(&[][..], Vec::as_slice);
                    if let Some(ra) = acas::report(acas_events, r, others) {
                        push(0.25, Kind::AcasBroadcast, modes::acas_ra_broadcast(*address, &ra).to_vec());
                        // The coordination reply has no room for the threat's identity.
                        let coordination = AcasRa { tti: 0, threat: Threat::None, ..ra };
                        if let Some(f) = modes::acas_coordination_reply(*address, kin.altitude_ft, 6, &coordination) {
                            push(0.35, Kind::AcasCoordination, f.to_vec());
                        }
                        push(0.40, Kind::AcasCommB, modes::acas_commb_reply(*address, kin.altitude_ft, &ra).to_vec());
                    }
                }
                Format::Uat => {
                    let s = uat::UatState {
                        address: *address,
                        lat: kin.lat,
                        lon: kin.lon,
                        altitude_ft: kin.altitude_ft,
                        north_kt: kin.north_kt,
                        east_kt: kin.east_kt,
                        vertical_fpm: kin.vertical_fpm,
                    };
                    if (r.frame - first) % 5 == 0 {
                        push(0.20, Kind::UatLong, uat::long_with_callsign(&s, 1, &callsign(*address)).to_vec());
                    } else {
                        push(0.20, Kind::UatBasic, uat::basic(&s).to_vec());
                    }
                }
                Format::Gdl90 => {
                    let t = gdl90::Traffic {
                        address: *address,
                        lat: kin.lat,
                        lon: kin.lon,
                        altitude_ft: kin.altitude_ft,
                        nic: 8,
                        nac_p: 8,
                        speed_kt: kin.speed_kt(),
                        vertical_fpm: kin.vertical_fpm,
                        track_deg: kin.track_deg(),
                        emitter_category: 1,
                        callsign: callsign(*address),
                    };
                    push(0.10, Kind::Gdl90Traffic, gdl90::traffic_report(&t).to_vec());
                }
            }
        }
    }
    if format == Format::Gdl90 {
        let frames: std::collections::BTreeSet<i64> = rows.iter().map(|r| r.frame).collect();
        for f in frames {
            let tod = f.rem_euclid(86_400) as u32;
            out.push(Planned { time_s: f as f64, address: 0, frame: f, kind: Kind::Gdl90Heartbeat, payload: gdl90::heartbeat(tod).to_vec() });
        }
    }
    out.sort_by(|a, b| a.time_s.total_cmp(&b.time_s).then(a.kind.cmp(&b.kind)));
    Ok(out)
}

/// Flips `count` distinct bits of a Mode S frame outside its first 5 bits (the DF), so the
/// frame keeps its length and format and only the CRC sees the damage.
fn flip_bits(rng: &mut Rng, data: &mut [u8], count: usize) {
    let bits = data.len() * 8;
    let mut chosen: Vec<usize> = Vec::new();
    while chosen.len() < count && bits > 8 {
        let b = 5 + rng.below(bits - 5);
        if !chosen.contains(&b) {
            chosen.push(b);
            data[b / 8] ^= 1 << (7 - b % 8);
        }
    }
}

/// Beast binary frame: 0x1a, type, 6-byte 12 MHz timestamp, signal, data; 0x1a doubled.
fn beast_frame(ticks: u64, signal: u8, data: &[u8]) -> Vec<u8> {
    let kind = match data.len() {
        2 => b'1',
        7 => b'2',
        _ => b'3',
    };
    let mut out = vec![0x1a, kind];
    let ts = (ticks & 0xFFFF_FFFF_FFFF).to_be_bytes();
    for &b in ts[2..].iter().chain(std::iter::once(&signal)).chain(data.iter()) {
        out.push(b);
        if b == 0x1a {
            out.push(0x1a);
        }
    }
    out
}

fn avr_line(ticks: u64, data: &[u8]) -> Vec<u8> {
    let mut s = format!("@{:012X}", ticks & 0xFFFF_FFFF_FFFF);
    for b in data {
        s.push_str(&format!("{b:02X}"));
    }
    s.push_str(";\n");
    s.into_bytes()
}

fn garbage(rng: &mut Rng, format: Format) -> Vec<u8> {
    let n = 1 + rng.below(16);
    match format {
        // Bytes that cannot start or escape a frame.
        Format::Beast | Format::Mcu => (0..n).map(|_| loop { let b = rng.next_u64() as u8; if b != 0x1a { break b; } }).collect(),
        Format::Gdl90 => (0..n).map(|_| loop { let b = rng.next_u64() as u8; if b != 0x7e && b != 0x7d { break b; } }).collect(),
        // A line of printable noise that no text framer takes for a message.
        Format::Avr | Format::Uat => {
            let mut v: Vec<u8> = b"#noise ".to_vec();
            v.extend((0..n).map(|_| b'a' + (rng.below(26) as u8)));
            v.push(b'\n');
            v
        }
    }
}

/// The synthesised capture and its accounting.
pub struct Synthesis {
    pub bytes: Vec<u8>,
    pub manifest: Manifest,
    pub log: Vec<LogEntry>,
}

/// Builds the capture for `rows`, with the ACAS RA events `acas` (Mode S formats only).
/// `epoch_s` is added to scene seconds for the timestamps.
pub fn synthesise(rows: &[SceneRow], format: Format, imp: &Impairments, epoch_s: f64, frame: &RunwayFrame, acas: &[acas::RaEvent]) -> Result<Synthesis, String> {
    if format == Format::Mcu {
        return Err("synth writes what a receiver sends (beast, avr, uat, gdl90); mcu is the firmware's link, made by the firmware from a Beast capture".into());
    }
    if !acas.is_empty() && !matches!(format, Format::Beast | Format::Avr) {
        return Err(format!("ACAS RA events need a Mode S format (beast or avr), not {format:?}"));
    }
    let planned = plan(rows, format, frame, acas)?;
    let mut rng = Rng::new(imp.seed);
    let jitter_s = imp.jitter_ms.clamp(0.0, 40.0) / 1000.0;
    let mut m = Manifest {
        rows: rows.len(),
        aircraft: rows.iter().map(|r| r.id).collect::<std::collections::BTreeSet<_>>().len(),
        first_frame: rows.iter().map(|r| r.frame).min().unwrap_or(0),
        last_frame: rows.iter().map(|r| r.frame).max().unwrap_or(0),
        ..Manifest::default()
    };
    let mut log = Vec::with_capacity(planned.len());
    let mut bytes = Vec::new();
    let mut container = if format == Format::Gdl90 { Some(capture::CaptureWriter::new(Vec::new()).map_err(|e| e.to_string())?) } else { None };
    // Jitter is applied then the order restored, so timestamps never go backwards.
    let mut timed: Vec<(f64, Planned)> = planned
        .into_iter()
        .map(|p| {
            let j = if jitter_s > 0.0 { (rng.unit() * 2.0 - 1.0) * jitter_s } else { 0.0 };
            (p.time_s + j, p)
        })
        .collect();
    timed.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (time_s, mut p) in timed {
        m.generated += 1;
        *m.by_kind.entry(format!("{:?}", p.kind)).or_default() += 1;
        let u = rng.unit();
        let fate = if u < imp.drop {
            Fate::Dropped
        } else if u < imp.drop + imp.unrepairable && p.kind != Kind::Df11 {
            Fate::Unrepairable
        } else if u < imp.drop + imp.unrepairable + imp.repairable && format != Format::Gdl90 && p.kind != Kind::Df11 {
            Fate::Repairable
        } else {
            Fate::Sent
        };
        log.push(LogEntry { time_s, address: p.address, frame: p.frame, kind: p.kind, fate });
        let mut rs_errors = 0u8;
        match fate {
            Fate::Dropped => {
                m.dropped += 1;
                continue;
            }
            Fate::Sent => m.sent_clean += 1,
            Fate::Repairable => {
                m.repairable += 1;
                match format {
                    Format::Beast | Format::Avr => flip_bits(&mut rng, &mut p.payload, 1),
                    _ => rs_errors = 1 + rng.below(6) as u8,
                }
            }
            Fate::Unrepairable => {
                m.unrepairable += 1;
                match format {
                    Format::Beast | Format::Avr | Format::Mcu => flip_bits(&mut rng, &mut p.payload, 2),
                    // dump978 prints nothing for a frame it could not correct.
                    Format::Uat => continue,
                    Format::Gdl90 => {}
                }
            }
        }
        let t = time_s + epoch_s;
        let ticks = (t * 12e6).round().max(0.0) as u64;
        let signal = 0x40 + (rng.below(0x60) as u8);
        let chunk = match format {
            Format::Beast | Format::Mcu => beast_frame(ticks, signal, &p.payload),
            Format::Avr => avr_line(ticks, &p.payload),
            Format::Uat => uat::text_line(&p.payload, rs_errors, -30.0 + f64::from(signal) / 10.0, t).into_bytes(),
            Format::Gdl90 => {
                let mut framed = gdl90::frame(&p.payload);
                if fate == Fate::Unrepairable {
                    // Damage one payload byte after framing, keeping it frame-safe.
                    let i = 2 + rng.below(framed.len().saturating_sub(4).max(1));
                    if let Some(b) = framed.get_mut(i) {
                        let mut nb = *b ^ 0x01;
                        if nb == 0x7E || nb == 0x7D {
                            nb = *b ^ 0x02;
                        }
                        if *b != 0x7E && *b != 0x7D {
                            *b = nb;
                        }
                    }
                }
                framed
            }
        };
        let mut chunk = chunk;
        if imp.garbage > 0.0 && rng.unit() < imp.garbage {
            let g = garbage(&mut rng, format);
            m.garbage_bursts += 1;
            m.garbage_bytes += g.len() as u64;
            chunk.extend_from_slice(&g);
        }
        match container.as_mut() {
            Some(c) => c.record((t * 1e6).round().max(0.0) as u64, &chunk).map_err(|e| e.to_string())?,
            None => bytes.extend_from_slice(&chunk),
        }
    }
    if let Some(c) = container {
        bytes = c.finish().map_err(|e| e.to_string())?;
    }
    m.bytes = bytes.len() as u64;
    Ok(Synthesis { bytes, manifest: m, log })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beast_escapes_0x1a_everywhere() {
        let f = beast_frame(0x1a, 0x1a, &[0x1a, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&f[..2], &[0x1a, b'2']);
        assert_eq!(f.iter().filter(|&&b| b == 0x1a).count(), 1 + 2 * 3);
    }

    #[test]
    fn bit_flips_spare_the_downlink_format() {
        let mut rng = Rng::new(3);
        for _ in 0..1000 {
            let mut d = [0u8; 14];
            flip_bits(&mut rng, &mut d, 2);
            assert_eq!(d[0] >> 3, 0);
            assert_eq!(d.iter().map(|b| b.count_ones()).sum::<u32>(), 2);
        }
    }
}
