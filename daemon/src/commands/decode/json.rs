//! JSON lines of `trajaird decode`, with readsb / dump1090-fa field names (and, for ACAS RA
//! reports, an `acas_ra` object named after the standard's fields).
//!
//! Written by hand into a reused `String` (no serde per message: this is the hot path).
//! Only numbers, fixed ASCII names and the 6-bit callsign alphabet are written, and any
//! other byte in a callsign is escaped, so every line is valid JSON.
use std::fmt::Write;

use trajair_core::framing::{Frame, FrameKind, FramerStats};
use trajair_core::modes::commb::{AcasRa, Advisory, Threat};
use trajair_core::modes::es::{AirspeedType, AltitudeSource, Me, VelocityKind};
use trajair_core::modes::{Body, Message};
use trajair_core::tracks::{modes_address, Fix, TrackStats, NON_ICAO_FLAG};

use super::DecodeCounts;

/// readsb's emergency names (ES TC 28 subtype 1, DO-260B Table 2-86).
const EMERGENCY: [&str; 8] = ["none", "general", "lifeguard", "minfuel", "nordo", "unlawful", "downed", "reserved"];

/// `"hex":"abc123"`; non-ICAO addresses get readsb's `~` prefix.
pub fn hex_field(line: &mut String, address: u32) {
    if address & NON_ICAO_FLAG != 0 {
        let _ = write!(line, "\"hex\":\"~{:06x}\"", address & 0xff_ffff);
    } else {
        let _ = write!(line, "\"hex\":\"{:06x}\"", address & 0xff_ffff);
    }
}

/// A JSON string of printable ASCII, escaping anything else.
pub fn string_value(line: &mut String, bytes: &[u8]) {
    line.push('"');
    for &b in bytes {
        match b {
            b'"' => line.push_str("\\\""),
            b'\\' => line.push_str("\\\\"),
            0x20..=0x7e => line.push(b as char),
            _ => {
                let _ = write!(line, "\\u{:04x}", b);
            }
        }
    }
    line.push('"');
}

/// Fields common to every frame: time and signal.
pub fn frame_fields(line: &mut String, frame: &Frame<'_>, t: Option<f64>) {
    if let Some(t) = t {
        let _ = write!(line, ",\"t\":{t:.6}");
    }
    if let Some(sig) = frame.signal {
        // readsb's conversion of the Beast signal byte: 10*log10((sig/255)^2) dBFS.
        if sig > 0 {
            let v = sig as f64 / 255.0;
            let _ = write!(line, ",\"rssi\":{:.1}", 10.0 * (v * v).log10());
        }
    }
    if let Some(rssi) = frame.rssi {
        let _ = write!(line, ",\"rssi\":{rssi:.1}");
    }
    if let Some(rs) = frame.errors {
        let _ = write!(line, ",\"rs\":{rs}");
    }
}

pub fn position_fields(line: &mut String, fix: Option<&Fix>) {
    if let Some(fix) = fix {
        let _ = write!(line, ",\"lat\":{:.6},\"lon\":{:.6}", fix.lat, fix.lon);
    }
}

fn opt_i32(line: &mut String, name: &str, v: Option<i32>) {
    if let Some(v) = v {
        let _ = write!(line, ",\"{name}\":{v}");
    }
}

fn opt_f32(line: &mut String, name: &str, v: Option<f32>, decimals: usize) {
    if let Some(v) = v.filter(|v| v.is_finite()) {
        let _ = write!(line, ",\"{name}\":{v:.decimals$}");
    }
}

/// One decoded Mode S message.
pub fn mode_s(line: &mut String, msg: &Message, frame: &Frame<'_>, t: Option<f64>, fix: Option<&Fix>) {
    line.push('{');
    hex_field(line, modes_address(msg));
    let address_type = match msg.body {
        Body::ExtendedSquitter { .. } => "adsb_icao",
        Body::ExtendedSquitterNonTransponder { cf, me_raw, .. } => trajair_core::modes::es::address_type(cf, &me_raw).as_str(),
        _ => "mode_s",
    };
    let _ = write!(line, ",\"type\":\"{address_type}\",\"df\":{}", msg.df);
    if frame.kind == FrameKind::ModeSLong && matches!(msg.df, 17 | 18) {
        let _ = write!(line, ",\"tc\":{}", frame.data.get(4).map_or(0, |b| b >> 3));
    }
    let _ = write!(line, ",\"crc_fixed\":{}", msg.crc_fixed_bits);
    frame_fields(line, frame, t);
    match msg.body {
        Body::ExtendedSquitter { me, .. } | Body::ExtendedSquitterNonTransponder { me: Some(me), .. } => me_fields(line, &me),
        Body::ShortAcas(a) | Body::LongAcas { acas: a, .. } => opt_i32(line, "alt_baro", a.altitude_ft),
        Body::AltitudeReply(s) => opt_i32(line, "alt_baro", s.altitude_ft),
        Body::CommBAltitude(c) => opt_i32(line, "alt_baro", c.surveillance.altitude_ft),
        Body::IdentityReply(s) | Body::CommBIdentity(trajair_core::modes::CommBBody { surveillance: s, .. }) => {
            if let Some(sq) = s.squawk {
                let _ = write!(line, ",\"squawk\":\"{:04x}\"", sq.0);
            }
        }
        Body::AllCall { iid, .. } => {
            let _ = write!(line, ",\"iid\":{iid}");
        }
        Body::ExtendedSquitterNonTransponder { me: None, .. } => {}
    }
    match msg.acas_ra() {
        Some(Ok(ra)) => acas_ra_fields(line, &ra),
        Some(Err(e)) => {
            let _ = write!(line, ",\"acas_ra_error\":\"{e}\"");
        }
        None => {}
    }
    position_fields(line, fix);
    line.push('}');
}

/// `"acas_ra":{...}`: an ACAS RA report (BDS 3,0, DF16 MV, ES TC 28/2) field by field, the
/// ARA bits under their standard meanings for the case ARA bit 9 and MTE select, and the
/// threat as TTI says (`threat_id_hex` as readsb names it).
fn acas_ra_fields(line: &mut String, ra: &AcasRa) {
    let _ = write!(line, ",\"acas_ra\":{{\"ara\":{},\"rac\":{},\"rat\":{},\"mte\":{},\"tti\":{}", ra.ara.0, ra.rac.0, ra.rat, ra.mte, ra.tti);
    let (kind, bits) = match ra.advisory() {
        Advisory::None => ("none", None),
        Advisory::Single(r) => ("single", Some(r.flags())),
        Advisory::MultipleThreats(r) => ("multiple_threats", Some(r.flags())),
    };
    let _ = write!(line, ",\"advisory\":\"{kind}\"");
    for (name, v) in bits.iter().flatten().chain(ra.rac.flags().iter()) {
        let _ = write!(line, ",\"{name}\":{v}");
    }
    match ra.threat {
        Threat::None => {}
        Threat::Address(a) => {
            let _ = write!(line, ",\"threat_id_hex\":\"{a:06x}\"");
        }
        Threat::Position { altitude_ft, range, bearing, .. } => {
            opt_i32(line, "threat_alt", altitude_ft);
            let _ = write!(line, ",\"threat_range_code\":{}", range.code());
            opt_f32(line, "threat_range_nm", range.nm(), 1);
            let _ = write!(line, ",\"threat_bearing_code\":{}", bearing.code());
            opt_f32(line, "threat_bearing", bearing.deg(), 0);
        }
    }
    line.push('}');
}

fn me_fields(line: &mut String, me: &Me) {
    match *me {
        Me::NoPosition { altitude_ft } => opt_i32(line, "alt_baro", altitude_ft),
        Me::Identification { tc, category, callsign } => {
            line.push_str(",\"flight\":");
            string_value(line, &callsign.0);
            if (1..=4).contains(&tc) {
                let set = (b'E' - tc) as char;
                let _ = write!(line, ",\"category\":\"{set}{}\"", category & 7);
            }
        }
        Me::SurfacePosition { movement, track_deg, .. } => {
            line.push_str(",\"alt_baro\":\"ground\"");
            opt_f32(line, "gs", trajair_core::tracks::surface_movement_kt(movement), 1);
            opt_f32(line, "track", track_deg, 1);
        }
        Me::AirbornePosition { altitude_ft, altitude_source, .. } => match altitude_source {
            AltitudeSource::Baro => opt_i32(line, "alt_baro", altitude_ft),
            AltitudeSource::Gnss => opt_i32(line, "alt_geom", altitude_ft),
        },
        Me::Velocity { speed, vertical_rate_fpm, vertical_rate_source, .. } => {
            match speed {
                VelocityKind::Ground { .. } => {
                    opt_f32(line, "gs", speed.ground_speed_kt(), 1);
                    opt_f32(line, "track", speed.track_deg(), 2);
                }
                VelocityKind::Air { heading_deg, airspeed_kt, airspeed_type } => {
                    opt_i32(line, if airspeed_type == AirspeedType::True { "tas" } else { "ias" }, airspeed_kt);
                    opt_f32(line, "mag_heading", heading_deg, 2);
                }
            }
            match vertical_rate_source {
                AltitudeSource::Baro => opt_i32(line, "baro_rate", vertical_rate_fpm),
                AltitudeSource::Gnss => opt_i32(line, "geom_rate", vertical_rate_fpm),
            }
        }
        Me::AircraftStatus { emergency, squawk } => {
            let _ = write!(line, ",\"squawk\":\"{:04x}\",\"emergency\":\"{}\"", squawk.0, EMERGENCY[(emergency & 7) as usize]);
        }
        Me::TargetState { selected_altitude_ft, selected_altitude_fms, qnh_hpa, selected_heading_deg, nac_p, nic_baro, sil, .. } => {
            opt_i32(line, if selected_altitude_fms { "nav_altitude_fms" } else { "nav_altitude_mcp" }, selected_altitude_ft);
            opt_f32(line, "nav_qnh", qnh_hpa, 1);
            opt_f32(line, "nav_heading", selected_heading_deg, 1);
            let _ = write!(line, ",\"nac_p\":{nac_p},\"nic_baro\":{},\"sil\":{sil}", nic_baro as u8);
        }
        Me::OperationalStatus { version, nac_p, sil, nic_baro, gva, sil_supplement, .. } => {
            let _ = write!(line, ",\"version\":{version}");
            opt_i32(line, "nac_p", nac_p.map(i32::from));
            opt_i32(line, "sil", sil.map(i32::from));
            opt_i32(line, "nic_baro", nic_baro.map(i32::from));
            opt_i32(line, "gva", gva.map(i32::from));
            if let Some(s) = sil_supplement {
                let _ = write!(line, ",\"sil_type\":\"{}\"", if s { "persample" } else { "perhour" });
            }
        }
        Me::AcasRaBroadcast { .. } | Me::TargetStateV1 { .. } | Me::Other { .. } => {}
    }
}

/// The end-of-input summary object.
pub fn summary(line: &mut String, framer: &FramerStats, counts: &DecodeCounts, tracks: &TrackStats, aircraft: usize) {
    line.push_str("{\"summary\":{");
    let _ = write!(line, "\"bytes\":{},\"frames\":{{", framer.bytes);
    for (i, kind) in FrameKind::ALL.iter().enumerate() {
        let _ = write!(line, "{}\"{}\":{}", if i > 0 { "," } else { "" }, kind.name(), framer.count(*kind));
    }
    let _ = write!(
        line,
        "}},\"frames_total\":{},\"status_frames\":{},\"escapes\":{},\"unstuffed\":{},\"resyncs\":{},\"garbage_bytes\":{},\"truncated\":{},\"bad_fcs\":{},\"too_long\":{},\"malformed\":{}",
        framer.total_frames(),
        framer.status,
        framer.escapes,
        framer.unstuffed,
        framer.resyncs,
        framer.garbage_bytes,
        framer.truncated,
        framer.bad_fcs,
        framer.too_long,
        framer.malformed
    );
    line.push_str(",\"df\":{");
    let mut first = true;
    for (df, n) in counts.df.iter().enumerate().filter(|(_, n)| **n > 0) {
        let _ = write!(line, "{}\"{df}\":{n}", if first { "" } else { "," });
        first = false;
    }
    let _ = write!(
        line,
        "}},\"messages\":{},\"mode_s_decoded\":{},\"crc_repaired\":{},\"crc_repaired_1bit\":{},\"crc_repaired_2bit\":{},\"crc_rejected\":{},\"wrong_length\":{},\"unsupported_df\":{}",
        counts.messages_out,
        counts.mode_s_decoded,
        counts.crc_repaired[1] + counts.crc_repaired[2],
        counts.crc_repaired[1],
        counts.crc_repaired[2],
        counts.crc_rejected,
        counts.wrong_length,
        counts.unsupported_df
    );
    let _ = write!(
        line,
        ",\"uat_downlinks\":{},\"uat_uplinks\":{},\"uat_errors\":{},\"gdl90_messages\":{},\"gdl90_unknown\":{},\"gdl90_errors\":{}",
        counts.uat_downlinks, counts.uat_uplinks, counts.uat_errors, counts.gdl90_messages, counts.gdl90_unknown, counts.gdl90_errors
    );
    let _ = write!(
        line,
        ",\"positions\":{},\"aircraft\":{aircraft},\"tracker\":{{\"fixes_global\":{},\"fixes_local_aircraft\":{},\"fixes_local_receiver\":{},\"fixes_direct\":{},\"cpr_errors\":{},\"implausible\":{},\"overridden\":{},\"duplicates\":{},\"out_of_range\":{},\"unresolved\":{},\"unknown_parity_address\":{},\"track_resets\":{},\"evicted_silent\":{},\"evicted_full\":{}}}}}}}",
        counts.positions,
        tracks.fixes_global,
        tracks.fixes_local_aircraft,
        tracks.fixes_local_receiver,
        tracks.fixes_direct,
        tracks.cpr_errors,
        tracks.implausible,
        tracks.overridden,
        tracks.duplicates,
        tracks.out_of_range,
        tracks.unresolved,
        tracks.unknown_parity_address,
        tracks.track_resets,
        tracks.evicted_silent,
        tracks.evicted_full
    );
}
