//! UAT downlinks and GDL 90 messages in `trajaird decode`: decoded by the core's `uat` and
//! `gdl90` modules, fed to the same aircraft table, printed with dump978-fa / readsb names
//! (`hex`, `type` = dump978-fa's address qualifier name, `payload_type`, `nic`, `alt_baro`,
//! `alt_geom`, `gs`, `track`, `baro_rate`, `geom_rate`, `airground_state`, `flight`,
//! `squawk`, `category`, `emergency`, `uat_version`, `sil`, `nac_p`, `nac_v`, `nic_baro`,
//! `ns_vel`/`ew_vel`, `lat`/`lon` as the message carries them, plus `fix_rejected` when the
//! tracker's speed check refused that position). GDL 90 lines carry `"gdl90"` with the
//! message name (`heartbeat`, `traffic`, `ownship`, `ownship_geo_altitude`); GDL 90 uplink
//! payloads are counted as UAT uplinks, GDL 90 UAT pass-through reports decoded as UAT.
use std::fmt::Write as _;
use std::io::Write;

use trajair_core::framing::Frame;
use trajair_core::gdl90::{self, Gdl90Error};
use trajair_core::tracks::NON_ICAO_FLAG;
use trajair_core::uat::{self, AddressQualifier, AirGround, Identity};

use super::json::{frame_fields, hex_field, string_value};
use super::Decoder;

/// dump978-fa's address qualifier names.
fn qualifier_name(q: AddressQualifier) -> &'static str {
    match q {
        AddressQualifier::AdsbIcao => "adsb_icao",
        AddressQualifier::AdsbOther => "adsb_other",
        AddressQualifier::TisbIcao => "tisb_icao",
        AddressQualifier::TisbTrackFile => "tisb_trackfile",
        AddressQualifier::SurfaceVehicle => "vehicle",
        AddressQualifier::FixedBeacon => "fixed_beacon",
        AddressQualifier::AdsrOther => "adsr_other",
        AddressQualifier::Reserved => "reserved",
    }
}

/// readsb / dump978-fa emitter category text: set letter A-E plus digit.
fn category_text(category: u8) -> Option<[u8; 2]> {
    (category < 40).then(|| [b'A' + category / 8, b'0' + category % 8])
}

pub fn uat_downlink<W: Write>(decoder: &mut Decoder<W>, frame: &Frame<'_>) {
    uat_payload(decoder, frame, frame.data);
}

fn uat_payload<W: Write>(decoder: &mut Decoder<W>, frame: &Frame<'_>, payload: &[u8]) {
    let downlink = match uat::decode_downlink(payload) {
        Ok(d) => d,
        Err(_) => {
            decoder.counts.uat_errors += 1;
            return;
        }
    };
    decoder.counts.uat_downlinks += 1;
    let (time_s, t) = decoder.time_of(frame);
    let fix = decoder.table.update_uat(&downlink, time_s);
    if fix.is_some() {
        decoder.counts.positions += 1;
    }
    let line = &mut decoder.line;
    let h = &downlink.header;
    let icao = matches!(h.address_qualifier, AddressQualifier::AdsbIcao | AddressQualifier::TisbIcao);
    line.push('{');
    hex_field(line, (h.address & 0xff_ffff) | if icao { 0 } else { NON_ICAO_FLAG });
    let _ = write!(line, ",\"type\":\"{}\",\"payload_type\":{}", qualifier_name(h.address_qualifier), h.payload_type);
    frame_fields(line, frame, t);
    if let Some(sv) = &downlink.state_vector {
        let _ = write!(line, ",\"nic\":{}", sv.nic);
        let state = match sv.air_ground {
            AirGround::AirborneSubsonic => "airborne",
            AirGround::AirborneSupersonic => "supersonic",
            AirGround::OnGround => "ground",
            AirGround::Reserved => "reserved",
        };
        let _ = write!(line, ",\"airground_state\":\"{state}\"");
        if let Some(gs) = sv.velocity.ground_speed_kt() {
            let _ = write!(line, ",\"gs\":{gs:.1}");
        }
        if let Some(track) = sv.velocity.track_deg() {
            let _ = write!(line, ",\"track\":{track:.1}");
        }
        if let uat::Velocity::Airborne { north_kt, east_kt, vertical_rate_source, vertical_rate_fpm } = sv.velocity {
            // dump978-fa's names for the raw velocity components.
            if let Some(ns) = north_kt {
                let _ = write!(line, ",\"ns_vel\":{ns}");
            }
            if let Some(ew) = east_kt {
                let _ = write!(line, ",\"ew_vel\":{ew}");
            }
            if let Some(vr) = vertical_rate_fpm {
                let name = if vertical_rate_source == uat::VerticalRateSource::Baro { "baro_rate" } else { "geom_rate" };
                let _ = write!(line, ",\"{name}\":{vr}");
            }
        }
        if let Some((lat, lon)) = sv.position {
            // The message carries its position: print it whether or not the tracker took it
            // (`fix_rejected` says when the speed check refused it).
            let _ = write!(line, ",\"lat\":{lat:.6},\"lon\":{lon:.6}");
            if fix.is_none() {
                line.push_str(",\"fix_rejected\":true");
            }
        }
    }
    if let Some(alt) = downlink.altitude_baro_ft() {
        let _ = write!(line, ",\"alt_baro\":{alt}");
    }
    if let Some(alt) = downlink.altitude_geom_ft() {
        let _ = write!(line, ",\"alt_geom\":{alt}");
    }
    if let Some(ms) = &downlink.mode_status {
        match &ms.identity {
            Some(Identity::Callsign(cs)) | Some(Identity::FlightPlanId(cs)) => {
                line.push_str(",\"flight\":");
                string_value(line, cs.as_bytes());
            }
            Some(Identity::Squawk(sq)) => {
                let _ = write!(line, ",\"squawk\":\"{sq:04x}\"");
            }
            None => {}
        }
        if let Some(c) = category_text(ms.emitter_category) {
            let _ = write!(line, ",\"category\":\"{}{}\"", c[0] as char, c[1] as char);
        }
        let _ = write!(
            line,
            ",\"emergency\":{},\"uat_version\":{},\"sil\":{},\"sil_type\":\"{}\",\"nac_p\":{},\"nac_v\":{},\"nic_baro\":{},\"gva\":{},\"sda\":{}",
            ms.emergency,
            ms.uat_version,
            ms.sil,
            if ms.sil_supplement { "persample" } else { "perhour" },
            ms.nac_p,
            ms.nac_v,
            ms.nic_baro as u8,
            ms.gva,
            ms.sda
        );
    }
    if let Some(ts) = &downlink.target_state {
        if let Some(alt) = ts.selected_altitude_ft {
            let _ = write!(line, ",\"{}\":{alt}", if ts.selected_altitude_fms { "nav_altitude_fms" } else { "nav_altitude_mcp" });
        }
        if let Some(q) = ts.baro_setting_hpa {
            let _ = write!(line, ",\"nav_qnh\":{q:.1}");
        }
        if let Some(hd) = ts.selected_heading_deg {
            let _ = write!(line, ",\"nav_heading\":{hd:.1}");
        }
    }
    line.push('}');
    decoder.emit();
}

pub fn gdl90<W: Write>(decoder: &mut Decoder<W>, frame: &Frame<'_>) {
    let message = match gdl90::decode(frame.data) {
        Ok(m) => m,
        Err(Gdl90Error::UnknownId(_)) => {
            decoder.counts.gdl90_unknown += 1;
            return;
        }
        Err(_) => {
            decoder.counts.gdl90_errors += 1;
            return;
        }
    };
    decoder.counts.gdl90_messages += 1;
    let (time_s, t) = decoder.time_of(frame);
    match message {
        gdl90::Message::Heartbeat(hb) => {
            let line = &mut decoder.line;
            let _ = write!(
                line,
                "{{\"gdl90\":\"heartbeat\",\"gps_position_valid\":{},\"utc_ok\":{},\"uat_initialized\":{},\"time_of_day\":{},\"uplinks_received\":{},\"basic_long_received\":{}",
                hb.gps_position_valid, hb.utc_ok, hb.uat_initialized, hb.time_of_day_s, hb.uplinks_received, hb.basic_long_received
            );
            frame_fields(line, frame, t);
            line.push('}');
            decoder.emit();
        }
        gdl90::Message::TrafficReport(r) | gdl90::Message::OwnshipReport(r) => {
            let kind = if frame.data.first() == Some(&10) { "ownship" } else { "traffic" };
            let fix = decoder.table.update_gdl90(&r, time_s);
            if fix.is_some() {
                decoder.counts.positions += 1;
            }
            let line = &mut decoder.line;
            let icao = matches!(r.address_type, gdl90::AddressType::AdsbIcao | gdl90::AddressType::TisbIcao);
            line.push('{');
            hex_field(line, (r.address & 0xff_ffff) | if icao { 0 } else { NON_ICAO_FLAG });
            let _ = write!(line, ",\"gdl90\":\"{kind}\",\"alert\":{},\"nic\":{},\"nac_p\":{}", r.alert, r.nic, r.nac_p);
            frame_fields(line, frame, t);
            match r.pressure_altitude_ft {
                Some(_) if !r.airborne => line.push_str(",\"alt_baro\":\"ground\""),
                Some(alt) => {
                    let _ = write!(line, ",\"alt_baro\":{alt}");
                }
                None => {}
            }
            if let Some(gs) = r.horizontal_velocity_kt {
                let _ = write!(line, ",\"gs\":{gs}");
            }
            if let Some(track) = r.track_deg {
                // 360/256-degree steps: two decimals keep them exact.
                let _ = write!(line, ",\"track\":{track:.2}");
            }
            if let Some(vr) = r.vertical_velocity_fpm {
                let _ = write!(line, ",\"baro_rate\":{vr}");
            }
            if !r.callsign.is_empty() {
                line.push_str(",\"flight\":");
                string_value(line, r.callsign.as_bytes());
            }
            if let Some(c) = category_text(r.emitter_category) {
                let _ = write!(line, ",\"category\":\"{}{}\"", c[0] as char, c[1] as char);
            }
            let _ = write!(line, ",\"emergency\":{}", r.emergency);
            if let Some((lat, lon)) = r.position {
                let _ = write!(line, ",\"lat\":{lat:.6},\"lon\":{lon:.6}");
                if fix.is_none() {
                    line.push_str(",\"fix_rejected\":true");
                }
            }
            line.push('}');
            decoder.emit();
        }
        gdl90::Message::OwnshipGeometricAltitude(g) => {
            let line = &mut decoder.line;
            let _ = write!(line, "{{\"gdl90\":\"ownship_geo_altitude\",\"alt_geom\":{},\"vertical_warning\":{}", g.altitude_ft, g.vertical_warning);
            if let Some(v) = g.vfom_m {
                let _ = write!(line, ",\"vfom_m\":{v}");
            }
            frame_fields(line, frame, t);
            line.push('}');
            decoder.emit();
        }
        gdl90::Message::UplinkData { .. } => decoder.counts.uat_uplinks += 1,
        gdl90::Message::UatReport { payload, .. } => uat_payload(decoder, frame, payload),
    }
}
