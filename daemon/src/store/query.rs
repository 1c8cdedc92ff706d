//! `trajaird query`'s reads: one table's rows in a time range, optionally of one aircraft,
//! streamed row by row to a sink (nothing is collected, so an hour or a year reads alike).
//!
//! Each record is a list of named columns as JSON values: times as UTC Unix seconds, the
//! address as tar1090's hex (`~` prefix for non-ICAO), frame bytes as hex, prediction
//! points decoded from their f32 blob (`store::predictions`) into `[sample][12][x, y, z]`
//! km in the runway frame. Frames carry no address column: `--hex` keeps the Mode S and UAT
//! frames whose decoded address is it (Mode A/C and GDL 90 have none to match).
//!
//! Frames are read from both tiers (issue 13): the rows of `raw_frames` and the chunks of
//! `frame_chunks` (`store::chunks`), merged by frame id, so the records and their order are
//! the same before and after compaction (the stored order, which is the order received).
//! Chunks are decoded one at a time as the merge reaches them; with `--hex`, a chunk whose
//! address set lacks the aircraft is skipped without reading its data.
use rusqlite::types::ValueRef;
use serde_json::Value;

use super::chunks::{self, ChunkError, StoredFrame};
use super::read::{ReadError, Reader};
use trajair_core::tracks::NON_ICAO_FLAG;

/// Which table a query reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum QueryTable {
    Frames,
    Fixes,
    Predictions,
    Metar,
    /// `prediction_scores`: a scene's live ADE/FDE, by (t0, model_id, seed); no address.
    Scores,
    Identities,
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
        QueryTable::Scores => &["t0", "model_id", "seed", "agents", "agents_scored", "ade_km", "fde_km"],
        QueryTable::Identities => &["time", "hex", "callsign", "category", "squawk"],
    }
}

fn sql(table: QueryTable, by_address: bool) -> &'static str {
    match (table, by_address) {
        // The id and kind code first, for the merge with the chunks and the address match.
        (QueryTable::Frames, _) => "SELECT raw_frames.id, kind, rx_time, f.name, k.name, device_ticks, signal, rssi, rs_errors, bytes FROM raw_frames \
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
        (QueryTable::Scores, _) => "SELECT t0, model_id, seed, agents, agents_scored, ade_km, fde_km FROM prediction_scores WHERE t0 >= ?1 AND t0 < ?2 ORDER BY id",
        (QueryTable::Identities, false) => "SELECT time, address, callsign, category, squawk FROM identities WHERE time >= ?1 AND time < ?2 ORDER BY id",
        (QueryTable::Identities, true) => "SELECT time, address, callsign, category, squawk FROM identities WHERE time >= ?1 AND time < ?2 AND address = ?3 ORDER BY id",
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

/// A chunk the merge has opened: its remaining frames in the query's range, by id.
struct OpenChunk {
    format: String,
    kind: String,
    frames: Vec<StoredFrame>,
    at: usize,
}

impl OpenChunk {
    fn head(&self) -> Option<i64> {
        self.frames.get(self.at).map(|f| f.id)
    }
}

/// A chunk's row without its data (read only when the merge opens it).
struct ChunkMeta {
    id: i64,
    kind_code: i64,
    id_first: i64,
    format: Option<String>,
    kind: Option<String>,
    addresses: Vec<u8>,
    encoding: i64,
    raw_bytes: i64,
}

fn frame_record(format: &str, kind: &str, f: &StoredFrame) -> Vec<Value> {
    let int = |v: Option<i64>| v.map_or(Value::Null, Value::from);
    vec![
        plain(ValueRef::Real(f.rx_time)),
        Value::from(format),
        Value::from(kind),
        int(f.device_ticks),
        int(f.signal),
        f.rssi.map_or(Value::Null, |r| plain(ValueRef::Real(r))),
        int(f.rs_errors),
        plain(ValueRef::Blob(&f.bytes)),
    ]
}

impl Reader {
    /// Streams the query's records to `sink` in stored order; returns how many.
    pub fn query(&self, q: &Query, sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        if q.table == QueryTable::Frames {
            return self.query_frames(q, sink);
        }
        self.query_rows(q, sink)
    }

    /// The chunks that may hold frames of `[from, to)`, by first id (none before schema 4).
    fn chunk_metas(&self, q: &Query) -> Result<Vec<ChunkMeta>, QueryError> {
        if self.version()? < 4 {
            return Ok(Vec::new());
        }
        let mut st = self.prepare(
            "SELECT c.id, c.kind, c.id_first, f.name, k.name, c.addresses, c.encoding, c.raw_bytes FROM frame_chunks c \
             LEFT JOIN input_formats f ON f.code = c.format LEFT JOIN frame_kinds k ON k.code = c.kind \
             WHERE c.t_start >= ?1 - ?3 AND c.t_start < ?2 AND c.t_end >= ?1 ORDER BY c.id_first, c.id",
        )?;
        let rows = st
            .query_map(rusqlite::params![q.from, q.to, chunks::MAX_CHUNK_SPAN_S], |r| {
                Ok(ChunkMeta {
                    id: r.get(0)?,
                    kind_code: r.get(1)?,
                    id_first: r.get(2)?,
                    format: r.get(3)?,
                    kind: r.get(4)?,
                    addresses: r.get(5)?,
                    encoding: r.get(6)?,
                    raw_bytes: r.get(7)?,
                })
            })
            .map_err(|e| self.query_error(e))?;
        let mut out = Vec::new();
        for row in rows {
            let meta = row.map_err(|e| self.query_error(e))?;
            // With --hex, a chunk whose address set lacks the aircraft has none of its frames.
            if q.address.is_some_and(|a| !chunks::set_contains(&meta.addresses, a)) {
                continue;
            }
            out.push(meta);
        }
        Ok(out)
    }

    /// Decodes one chunk, keeping the frames the query selects.
    fn open_chunk(&self, meta: ChunkMeta, q: &Query) -> Result<Option<OpenChunk>, QueryError> {
        // Like the rows' JOIN: a chunk of a format or kind without a name is not listed.
        let (Some(format), Some(kind)) = (meta.format, meta.kind) else { return Ok(None) };
        let data: Vec<u8> = self
            .prepare("SELECT data FROM frame_chunks WHERE id = ?1")?
            .query_row([meta.id], |r| r.get(0))
            .map_err(|e| self.query_error(e))?;
        let mut frames = chunks::decode(meta.id, meta.kind_code, meta.encoding, meta.raw_bytes, &data)?;
        frames.retain(|f| {
            f.rx_time >= q.from && f.rx_time < q.to && q.address.is_none_or(|a| chunks::frame_address(meta.kind_code, &f.bytes) == Some(a & 0xff_ffff))
        });
        frames.sort_by_key(|f| f.id);
        Ok(Some(OpenChunk { format, kind, frames, at: 0 }))
    }

    /// Frames of both tiers, merged by id (see the module documentation).
    fn query_frames(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let mut metas = self.chunk_metas(q)?.into_iter().peekable();
        let mut st = self.prepare(sql(QueryTable::Frames, false))?;
        let mut rows = st.query(rusqlite::params![q.from, q.to]).map_err(|e| self.query_error(e))?;
        // The next selected row of raw_frames: (id, record).
        let mut next_row = || -> Result<Option<(i64, Vec<Value>)>, QueryError> {
            while let Some(row) = rows.next().map_err(|e| self.query_error(e))? {
                let id: i64 = row.get(0).map_err(|e| self.query_error(e))?;
                let kind: i64 = row.get(1).map_err(|e| self.query_error(e))?;
                if let Some(want) = q.address {
                    let bytes = match row.get_ref(9).map_err(|e| self.query_error(e))? {
                        ValueRef::Blob(b) => b,
                        _ => &[],
                    };
                    if chunks::frame_address(kind, bytes) != Some(want & 0xff_ffff) {
                        continue;
                    }
                }
                let record = (2..10).map(|i| row.get_ref(i).map(plain)).collect::<rusqlite::Result<Vec<_>>>().map_err(|e| self.query_error(e))?;
                return Ok(Some((id, record)));
            }
            Ok(None)
        };
        let mut row = next_row()?;
        let mut open: Vec<OpenChunk> = Vec::new();
        let mut n = 0;
        loop {
            let smallest_at_hand = |open: &[OpenChunk], row: &Option<(i64, Vec<Value>)>| {
                let chunk_head = open.iter().filter_map(OpenChunk::head).min().unwrap_or(i64::MAX);
                chunk_head.min(row.as_ref().map_or(i64::MAX, |r| r.0))
            };
            // Open every chunk that may hold a frame before the smallest id at hand (a chunk
            // holds no id below its id_first).
            while metas.peek().is_some_and(|m| m.id_first <= smallest_at_hand(&open, &row)) {
                let meta = metas.next().expect("peeked");
                if let Some(chunk) = self.open_chunk(meta, q)? {
                    open.push(chunk);
                }
                open.retain(|c| c.head().is_some());
            }
            open.retain(|c| c.head().is_some());
            let smallest_chunk = open.iter().enumerate().filter_map(|(i, c)| c.head().map(|id| (id, i))).min();
            let record = match (smallest_chunk, &row) {
                (None, None) => break,
                (Some((id, i)), r) if r.as_ref().is_none_or(|r| id < r.0) => {
                    let c = &mut open[i];
                    c.at += 1;
                    frame_record(&c.format, &c.kind, &c.frames[c.at - 1])
                }
                _ => {
                    let (_, record) = row.take().expect("a row is smaller");
                    row = next_row()?;
                    record
                }
            };
            sink(&record).map_err(QueryError::Output)?;
            n += 1;
        }
        Ok(n)
    }

    fn query_rows(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let by_address = q.address.is_some() && matches!(q.table, QueryTable::Fixes | QueryTable::Predictions | QueryTable::Identities);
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
                    (QueryTable::Fixes | QueryTable::Predictions | QueryTable::Identities, 1, ValueRef::Integer(a)) => Value::from(hex_of(a as u32)),
                    (QueryTable::Predictions, 10, ValueRef::Blob(b)) => points(b),
                    _ => plain(v),
                });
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
    #[error("{0}: the frames of this chunk cannot be read")]
    Chunk(#[from] ChunkError),
}

