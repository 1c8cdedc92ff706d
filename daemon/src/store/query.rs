//! `trajaird query`'s reads: one table's rows in a time range, optionally of one aircraft,
//! streamed row by row to a sink (nothing is collected, so an hour or a year reads alike).
//!
//! Each record is a list of named columns as JSON values: times as UTC Unix seconds, the
//! address as tar1090's hex (`~` prefix for non-ICAO), frame bytes as hex, prediction
//! points decoded from their f32 blob (`store::predictions`) into `[sample][12][x, y, z]`
//! km in the runway frame. Frames carry no address column: `--hex` keeps the Mode S and UAT
//! frames whose decoded address is it (Mode A/C and GDL 90 have none to match).
use rusqlite::types::ValueRef;
use serde_json::Value;

use super::read::{ReadError, Reader};
use trajair_core::tracks::NON_ICAO_FLAG;

/// Which table a query reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QueryTable {
    Frames,
    Fixes,
    Predictions,
    Metar,
}

/// One query: `[from, to)` in UTC Unix seconds, optionally one aircraft (tracker address,
/// with [`NON_ICAO_FLAG`] for a `~` hex).
#[derive(Clone, Copy, Debug)]
pub struct Query {
    pub table: QueryTable,
    pub from: f64,
    pub to: f64,
    pub address: Option<u32>,
}

/// The columns of a table's records, in order.
pub fn columns(table: QueryTable) -> &'static [&'static str] {
    match table {
        QueryTable::Frames => &["rx_time", "format", "kind", "device_ticks", "signal", "rssi", "rs_errors", "bytes"],
        QueryTable::Fixes => &["time", "hex", "lat", "lon", "alt_baro_ft", "alt_geom_ft", "gs_kt", "track_deg", "vert_rate_fpm", "on_ground", "source_kind"],
        QueryTable::Predictions => &["t0", "hex", "scene_agents", "model_id", "seed", "samples", "wind_x", "wind_y", "wind_status", "wind_age_s", "points"],
        QueryTable::Metar => &["fetch_time", "station", "raw", "parse_ok", "parse_error", "obs_time", "wind_dir_deg", "wind_speed_kt", "wind_gust_kt", "wind_variable"],
    }
}

fn sql(table: QueryTable, by_address: bool) -> &'static str {
    match (table, by_address) {
        (QueryTable::Frames, _) => "SELECT rx_time, f.name, k.name, device_ticks, signal, rssi, rs_errors, bytes FROM raw_frames \
             JOIN input_formats f ON f.code = format JOIN frame_kinds k ON k.code = kind \
             WHERE rx_time >= ?1 AND rx_time < ?2 ORDER BY raw_frames.id",
        (QueryTable::Fixes, false) => "SELECT time, address | (address_type << 24), lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, \
             (SELECT name FROM frame_kinds WHERE code = source_kind) FROM fixes WHERE time >= ?1 AND time < ?2 ORDER BY id",
        (QueryTable::Fixes, true) => "SELECT time, address | (address_type << 24), lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, \
             (SELECT name FROM frame_kinds WHERE code = source_kind) FROM fixes WHERE time >= ?1 AND time < ?2 AND (address | (address_type << 24)) = ?3 ORDER BY id",
        (QueryTable::Predictions, false) => "SELECT t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points \
             FROM predictions WHERE t0 >= ?1 AND t0 < ?2 ORDER BY id",
        (QueryTable::Predictions, true) => "SELECT t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points \
             FROM predictions WHERE t0 >= ?1 AND t0 < ?2 AND address = ?3 ORDER BY id",
        (QueryTable::Metar, _) => "SELECT fetch_time, station, raw, parse_ok, parse_error, obs_time, wind_dir_deg, wind_speed_kt, wind_gust_kt, wind_variable \
             FROM metar WHERE fetch_time >= ?1 AND fetch_time < ?2 ORDER BY id",
    }
}

/// tar1090's hex of a tracker address.
pub fn hex_of(address: u32) -> String {
    if address & NON_ICAO_FLAG != 0 {
        format!("~{:06x}", address & 0xff_ffff)
    } else {
        format!("{address:06x}")
    }
}

/// A tracker address from tar1090's hex (`a1b2c3`, `~a1b2c3`).
pub fn parse_hex(s: &str) -> Option<u32> {
    let (flag, digits) = match s.strip_prefix('~') {
        Some(rest) => (NON_ICAO_FLAG, rest),
        None => (0, s),
    };
    if digits.is_empty() || digits.len() > 6 {
        return None;
    }
    u32::from_str_radix(digits, 16).ok().map(|a| a | flag)
}

fn plain(v: ValueRef<'_>) -> Value {
    match v {
        ValueRef::Null => Value::Null,
        ValueRef::Integer(i) => Value::from(i),
        ValueRef::Real(f) => serde_json::Number::from_f64(f).map_or(Value::Null, Value::Number),
        ValueRef::Text(t) => Value::from(String::from_utf8_lossy(t).into_owned()),
        ValueRef::Blob(b) => Value::from(b.iter().map(|x| format!("{x:02x}")).collect::<String>()),
    }
}

/// `[sample][12][x, y, z]` from a points blob (f32 LE), or the hex of a blob that is not one.
fn points(blob: &[u8]) -> Value {
    const SAMPLE_BYTES: usize = 12 * 3 * 4;
    if blob.is_empty() || !blob.len().is_multiple_of(SAMPLE_BYTES) {
        return plain(ValueRef::Blob(blob));
    }
    let f = |c: &[u8]| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    Value::Array(
        blob.chunks_exact(SAMPLE_BYTES)
            .map(|s| Value::Array(s.chunks_exact(12).map(|p| serde_json::json!([f(&p[0..4]), f(&p[4..8]), f(&p[8..12])])).collect()))
            .collect(),
    )
}

/// The address a frame is from, where its kind carries one (Mode S via the core decoder's
/// address, AP parity included; UAT downlink from its header).
fn frame_address(kind: &str, bytes: &[u8]) -> Option<u32> {
    match kind {
        "mode_s_short" | "mode_s_long" => trajair_core::modes::decode(bytes, &trajair_core::modes::DecodeOptions::default()).ok().map(|m| m.address),
        "uat_downlink" => trajair_core::uat::decode_downlink(bytes).ok().map(|d| d.header.address),
        _ => None,
    }
}

impl Reader {
    /// Streams the query's records to `sink` in stored order; returns how many.
    pub fn query(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let by_address = q.address.is_some() && q.table != QueryTable::Frames && q.table != QueryTable::Metar;
        let mut st = self.prepare(sql(q.table, by_address))?;
        let mut rows = match (by_address, q.address) {
            (true, Some(a)) => st.query(rusqlite::params![q.from, q.to, a]),
            _ => st.query(rusqlite::params![q.from, q.to]),
        }
        .map_err(|e| self.query_error(e))?;
        let width = columns(q.table).len();
        let mut record: Vec<Value> = Vec::with_capacity(width);
        let mut n = 0;
        while let Some(row) = rows.next().map_err(|e| self.query_error(e))? {
            record.clear();
            for i in 0..width {
                let v = row.get_ref(i).map_err(|e| self.query_error(e))?;
                record.push(match (q.table, i, v) {
                    (QueryTable::Fixes | QueryTable::Predictions, 1, ValueRef::Integer(a)) => Value::from(hex_of(a as u32)),
                    (QueryTable::Predictions, 10, ValueRef::Blob(b)) => points(b),
                    _ => plain(v),
                });
            }
            if q.table == QueryTable::Frames {
                if let Some(want) = q.address {
                    let kind = record[2].as_str().unwrap_or_default().to_string();
                    let bytes = match row.get_ref(7).map_err(|e| self.query_error(e))? {
                        ValueRef::Blob(b) => b,
                        _ => &[],
                    };
                    if frame_address(&kind, bytes) != Some(want & 0xff_ffff) {
                        continue;
                    }
                }
            }
            sink(&record).map_err(QueryError::Output)?;
            n += 1;
        }
        Ok(n)
    }
}

/// Why a query stopped.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("writing the output: {0}")]
    Output(std::io::Error),
}
