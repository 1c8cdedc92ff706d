//! `data/aircraft.json` and `data/receiver.json` in the readsb / dump1090-fa schema.
//!
//! Contract (shared/docs/reference/daemon.md sections 1.1 and 1.2, read from
//! wiedehopf/tar1090 @9508b4e1 and wiedehopf/readsb @0c87e593): top level `now` (epoch s),
//! `messages`, `aircraft[]`; per aircraft readsb's key names, a key omitted when unknown.
//! tar1090's history pruner keeps `hex, seen, alt_baro|alt_geom, gs, track, lat, lon,
//! seen_pos, mlat, tisb, type, flight, messages`, so those are always written when known,
//! `mlat`/`tisb` as (empty) lists. An aircraft is listed while it sent a position in the
//! last 60 s or any message in the last 30 s (readsb's rule). receiver.json carries no
//! `binCraft`/`zstd`/`reapi` flag, so tar1090 polls `aircraft.json` every `refresh` ms.
use super::SiteInfo;
use crate::live::{AircraftState, Snapshot};
use serde_json::{json, Map, Value};

/// readsb: listed while a position is younger than this ...
pub const KEEP_WITH_POSITION_S: f64 = 60.0;
/// ... or any message younger than this.
pub const KEEP_ANY_MESSAGE_S: f64 = 30.0;

fn round_to(v: f64, decimals: i32) -> f64 {
    let f = 10f64.powi(decimals);
    (v * f).round() / f
}

/// Whether readsb would still list this aircraft at `now`.
pub fn is_listed(a: &AircraftState, now: f64) -> bool {
    let seen = now - a.last_seen_unix;
    let seen_pos = a.last_pos_unix.map(|t| now - t);
    seen <= KEEP_ANY_MESSAGE_S || seen_pos.is_some_and(|s| s <= KEEP_WITH_POSITION_S)
}

/// One aircraft object, readsb field names and units.
pub fn aircraft_entry(a: &AircraftState, now: f64) -> Value {
    let mut m = Map::new();
    m.insert("hex".into(), json!(a.hex()));
    m.insert("type".into(), json!(a.source_type));
    if let Some(f) = &a.flight {
        // readsb pads the callsign to 8 characters.
        m.insert("flight".into(), json!(format!("{:<8}", f)));
    }
    if let Some(v) = &a.squawk {
        m.insert("squawk".into(), json!(v));
    }
    if let Some(v) = &a.category {
        m.insert("category".into(), json!(v));
    }
    if let Some(v) = a.alt_baro {
        m.insert("alt_baro".into(), serde_json::to_value(v).unwrap_or(Value::Null));
    }
    if let Some(v) = a.alt_geom {
        m.insert("alt_geom".into(), json!(v));
    }
    if let Some(v) = a.gs {
        m.insert("gs".into(), json!(round_to(v, 1)));
    }
    if let Some(v) = a.track {
        m.insert("track".into(), json!(round_to(v, 2)));
    }
    if let Some(v) = a.baro_rate {
        m.insert("baro_rate".into(), json!(v));
    }
    if let Some(v) = a.geom_rate {
        m.insert("geom_rate".into(), json!(v));
    }
    if let (Some(lat), Some(lon), Some(t)) = (a.lat, a.lon, a.last_pos_unix) {
        m.insert("lat".into(), json!(round_to(lat, 6)));
        m.insert("lon".into(), json!(round_to(lon, 6)));
        m.insert("seen_pos".into(), json!(round_to((now - t).max(0.0), 1)));
    }
    m.insert("mlat".into(), json!([]));
    m.insert("tisb".into(), json!([]));
    m.insert("messages".into(), json!(a.messages));
    m.insert("seen".into(), json!(round_to((now - a.last_seen_unix).max(0.0), 1)));
    if let Some(v) = a.rssi {
        m.insert("rssi".into(), json!(round_to(v, 1)));
    }
    Value::Object(m)
}

pub fn aircraft_json(s: &Snapshot) -> Value {
    let aircraft: Vec<Value> =
        s.aircraft.iter().filter(|a| is_listed(a, s.now)).map(|a| aircraft_entry(a, s.now)).collect();
    json!({ "now": round_to(s.now, 1), "messages": s.messages, "aircraft": aircraft })
}

pub fn receiver_json(site: &SiteInfo) -> Value {
    json!({
        "version": site.version,
        "refresh": site.refresh_ms,
        "history": 0,
        "lat": round_to(site.receiver_lat, 6),
        "lon": round_to(site.receiver_lon, 6),
    })
}
