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
//! address set lacks the aircraft is skipped without reading its data. (`raw_frames`,
//! `fixes` and `predictions` are views over the recent tier's period tables, showing only
//! the rows not yet compacted, `store::periods`; a read transaction sees the chunks and
//! that mark of one commit.)
//!
//! Fixes and predictions likewise (`store::fix_chunks`, `store::prediction_chunks`): the
//! rows and the chunks merged by id, a chunk decoded when the merge reaches its first id.
//! Compacted fixes are exact, so their records equal the rows'. Compacted predictions keep
//! their points only every `store.prediction_samples_every_s` seconds, in metres: the
//! column `has_samples` says whether a record has them (`points` is null when not).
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
        QueryTable::Predictions => &["t0", "hex", "scene_agents", "model_id", "seed", "samples", "wind_x", "wind_y", "wind_status", "wind_age_s", "points", "has_samples"],
        QueryTable::Metar => &["fetch_time", "station", "raw", "parse_ok", "parse_error", "obs_time", "wind_dir_deg", "wind_speed_kt", "wind_gust_kt", "wind_variable"],
        QueryTable::Scores => &["t0", "model_id", "seed", "agents", "agents_scored", "ade_km", "fde_km"],
        QueryTable::Identities => &["time", "hex", "callsign", "category", "squawk"],
    }
}

/// The frames of one table of the row tier in a range (the id and kind code first, for the
/// merge with the chunks and the address match; the format code last). Read by rowid
/// between the range's first and last ids ([`Reader::id_range`], from the spans), so they
/// come in id order without a sort (through an `rx_time` index and sorted, a full-rate hour
/// took 2.1 s). Since schema 7 each period table is read in turn, not the `raw_frames` view:
/// its `UNION ALL` merged the periods' rows in a tree of co-routines that copied each row
/// at every level, and the ids of a period are all below the next one's (`store::periods`),
/// so the tables in order are the view's order. The format and kind names are looked up in
/// Rust, not joined per row.
fn frames_sql(table: &str) -> String {
    format!("SELECT id, kind, rx_time, device_ticks, signal, rssi, rs_errors, bytes, format FROM {table} WHERE id >= ?3 AND id <= ?4 AND rx_time >= ?1 AND rx_time < ?2 ORDER BY id")
}

const METAR_SQL: &str = "SELECT fetch_time, station, raw, parse_ok, parse_error, obs_time, wind_dir_deg, wind_speed_kt, wind_gust_kt, wind_variable \
     FROM metar WHERE fetch_time >= ?1 AND fetch_time < ?2 ORDER BY id";

/// Identities stay rows (issue 13): by range, or by range and address (`?3`).
const IDENTITIES_SQL: &str = "SELECT time, address, callsign, category, squawk FROM identities WHERE time >= ?1 AND time < ?2 ORDER BY id";
const IDENTITIES_BY_ADDRESS_SQL: &str = "SELECT time, address, callsign, category, squawk FROM identities WHERE time >= ?1 AND time < ?2 AND address = ?3 ORDER BY id";

/// The scores of the row tier (the id first, for the merge with the prediction chunks').
const SCORES_SQL: &str = "SELECT id, t0, model_id, seed, agents, agents_scored, ade_km, fde_km FROM prediction_scores WHERE t0 >= ?1 AND t0 < ?2 ORDER BY id";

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
        ValueRef::Blob(b) => Value::from(lower_hex(b)),
    }
}

/// Bytes as lowercase hex (the frames' `bytes`: a table, not a format call per byte, since a
/// busy hour is a million frames).
fn lower_hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut out = String::with_capacity(2 * bytes.len());
    for &b in bytes {
        out.push(char::from(DIGITS[usize::from(b >> 4)]));
        out.push(char::from(DIGITS[usize::from(b & 15)]));
    }
    out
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

/// A chunk table's rows without their data, by first id, as the query streams them.
type Metas<'s, M> = Box<dyn Iterator<Item = Result<M, QueryError>> + 's>;

/// The frame chunks that may hold frames of `[?1, ?2)` (?3: the longest a chunk spans), by
/// first id: [`ChunkMeta`]s.
const CHUNK_METAS_SQL: &str = "SELECT c.id, c.kind, c.id_first, f.name, k.name, c.addresses, c.encoding, c.raw_bytes FROM frame_chunks c \
     LEFT JOIN input_formats f ON f.code = c.format LEFT JOIN frame_kinds k ON k.code = c.kind \
     WHERE c.t_start >= ?1 - ?3 AND c.t_start < ?2 AND c.t_end >= ?1 ORDER BY c.id_first, c.id";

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

/// One column of a frame record as the query reads it, borrowed from the row or the decoded
/// chunk: [`Reader::query_frame_cells`] gives these, so a writer can format a busy hour's
/// million frames without building JSON values. [`Cell::to_value`] is the value
/// [`Reader::query`] gives, and [`Cell::write_json`] writes exactly its JSON.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell<'a> {
    Null,
    Int(i64),
    Real(f64),
    /// Text as stored (shown as UTF-8, invalid bytes replaced).
    Text(&'a [u8]),
    /// Bytes, shown as lowercase hex.
    Blob(&'a [u8]),
    /// A format or kind name.
    Name(&'a str),
}

impl<'a> Cell<'a> {
    fn of(v: ValueRef<'a>) -> Self {
        match v {
            ValueRef::Null => Cell::Null,
            ValueRef::Integer(i) => Cell::Int(i),
            ValueRef::Real(f) => Cell::Real(f),
            ValueRef::Text(t) => Cell::Text(t),
            ValueRef::Blob(b) => Cell::Blob(b),
        }
    }

    fn opt_int(v: Option<i64>) -> Self {
        v.map_or(Cell::Null, Cell::Int)
    }

    /// The record's JSON value (a non-finite real is null).
    pub fn to_value(&self) -> Value {
        match *self {
            Cell::Null => Value::Null,
            Cell::Int(i) => Value::from(i),
            Cell::Real(f) => plain(ValueRef::Real(f)),
            Cell::Text(t) => plain(ValueRef::Text(t)),
            Cell::Blob(b) => plain(ValueRef::Blob(b)),
            Cell::Name(n) => Value::from(n),
        }
    }

    /// Writes `serde_json::to_writer(out, &self.to_value())`'s bytes, without the value.
    pub fn write_json(&self, out: &mut impl std::io::Write) -> std::io::Result<()> {
        match *self {
            Cell::Null => out.write_all(b"null"),
            // serde_json writes an f64 as its Value::Number does (ryu; null when not finite).
            Cell::Int(i) => serde_json::to_writer(out, &i).map_err(std::io::Error::from),
            Cell::Real(f) => serde_json::to_writer(out, &f).map_err(std::io::Error::from),
            Cell::Text(t) => serde_json::to_writer(out, &*String::from_utf8_lossy(t)).map_err(std::io::Error::from),
            Cell::Name(n) => serde_json::to_writer(out, n).map_err(std::io::Error::from),
            Cell::Blob(b) => {
                // Hex needs no escaping: the quoted digits are the string's JSON.
                let mut buf = [0u8; 258];
                out.write_all(b"\"")?;
                for part in b.chunks(128) {
                    let n = hex_into(part, &mut buf);
                    out.write_all(&buf[..n])?;
                }
                out.write_all(b"\"")
            }
        }
    }
}

/// Frame records copied out of the reader's rows, a batch at a time, so one thread can step
/// the database while another formats the records (`trajaird query`'s frames: a full-rate
/// hour is a million of them, and each side is about half the work). A record read back
/// with [`CellBatch::record`] writes the same JSON as the cells it was pushed from (a name
/// is kept as its text, which [`Cell::write_json`] writes alike).
#[derive(Default)]
pub struct CellBatch {
    cells: Vec<OwnedCell>,
    arena: Vec<u8>,
}

#[derive(Clone, Copy)]
enum OwnedCell {
    Null,
    Int(i64),
    Real(f64),
    /// Text or a name: `arena[start..end]`.
    Text(u32, u32),
    Blob(u32, u32),
}

impl CellBatch {
    pub fn len(&self) -> usize {
        self.cells.len() / 8
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    pub fn clear(&mut self) {
        self.cells.clear();
        self.arena.clear();
    }

    pub fn push(&mut self, record: &[Cell<'_>; 8]) {
        for cell in record {
            let mut stash = |b: &[u8]| {
                let start = self.arena.len() as u32;
                self.arena.extend_from_slice(b);
                (start, self.arena.len() as u32)
            };
            let owned = match *cell {
                Cell::Null => OwnedCell::Null,
                Cell::Int(i) => OwnedCell::Int(i),
                Cell::Real(f) => OwnedCell::Real(f),
                Cell::Text(t) => {
                    let (a, b) = stash(t);
                    OwnedCell::Text(a, b)
                }
                Cell::Name(n) => {
                    let (a, b) = stash(n.as_bytes());
                    OwnedCell::Text(a, b)
                }
                Cell::Blob(t) => {
                    let (a, b) = stash(t);
                    OwnedCell::Blob(a, b)
                }
            };
            self.cells.push(owned);
        }
    }

    /// Record `i`'s cells (`i < len()`).
    pub fn record(&self, i: usize) -> [Cell<'_>; 8] {
        let slice = |a: u32, b: u32| &self.arena[a as usize..b as usize];
        std::array::from_fn(|k| match self.cells[8 * i + k] {
            OwnedCell::Null => Cell::Null,
            OwnedCell::Int(v) => Cell::Int(v),
            OwnedCell::Real(v) => Cell::Real(v),
            OwnedCell::Text(a, b) => Cell::Text(slice(a, b)),
            OwnedCell::Blob(a, b) => Cell::Blob(slice(a, b)),
        })
    }
}

/// Writes `bytes` (at most 129) as lowercase hex into `out`; returns the length.
fn hex_into(bytes: &[u8], out: &mut [u8]) -> usize {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    for (k, &b) in bytes.iter().enumerate() {
        out[2 * k] = DIGITS[usize::from(b >> 4)];
        out[2 * k + 1] = DIGITS[usize::from(b & 15)];
    }
    2 * bytes.len()
}

/// A chunk's frame as the record's cells.
fn frame_cells<'a>(format: &'a str, kind: &'a str, f: &'a StoredFrame) -> [Cell<'a>; 8] {
    [
        Cell::Real(f.rx_time),
        Cell::Name(format),
        Cell::Name(kind),
        Cell::opt_int(f.device_ticks),
        Cell::opt_int(f.signal),
        f.rssi.map_or(Cell::Null, Cell::Real),
        Cell::opt_int(f.rs_errors),
        Cell::Blob(&f.bytes),
    ]
}

impl Reader {
    /// Streams the query's records to `sink` in stored order; returns how many.
    pub fn query(&self, q: &Query, sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        // Both tiers in one snapshot (see `Reader::snapshot`).
        let _snapshot = self.snapshot()?;
        match q.table {
            QueryTable::Frames => {
                let mut sink = sink;
                let mut record: Vec<Value> = Vec::with_capacity(8);
                self.frames_merged(q, |cells| {
                    record.clear();
                    record.extend(cells.iter().map(Cell::to_value));
                    sink(&record)
                })
            }
            QueryTable::Fixes => self.query_fixes(q, sink),
            QueryTable::Predictions => self.query_predictions(q, sink),
            QueryTable::Metar => self.query_plain(q, METAR_SQL, None, sink),
            QueryTable::Identities => match q.address {
                Some(_) => self.query_plain(q, IDENTITIES_BY_ADDRESS_SQL, Some(1), sink),
                None => self.query_plain(q, IDENTITIES_SQL, Some(1), sink),
            },
            QueryTable::Scores => self.query_scores(q, sink),
        }
    }

    /// The chunks that may hold frames of `[from, to)`, by first id, streamed from `st` (the
    /// statement [`CHUNK_METAS_SQL`]; `None` before schema 4: no chunks), so a year-long range
    /// does not hold its chunks' rows in memory (SQLite's sorter spills to disk).
    fn chunk_metas<'s>(&'s self, st: Option<&'s mut rusqlite::Statement<'_>>, q: &'s Query) -> Result<Metas<'s, ChunkMeta>, QueryError> {
        let Some(st) = st else { return Ok(Box::new(std::iter::empty())) };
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
        Ok(Box::new(rows.filter_map(move |row| match row {
            Err(e) => Some(Err(self.query_error(e).into())),
            // With --hex, a chunk whose address set lacks the aircraft has none of its frames.
            Ok(meta) if q.address.is_some_and(|a| !chunks::set_contains(&meta.addresses, a)) => None,
            Ok(meta) => Some(Ok(meta)),
        })))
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

    /// The frames query's records as cells ([`Cell`]), in the order [`Reader::query`] gives
    /// them, in one snapshot: what `trajaird query` formats as JSON lines.
    pub fn query_frame_cells(&self, q: &Query, sink: impl FnMut(&[Cell<'_>; 8]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let _snapshot = self.snapshot()?;
        self.frames_merged(q, sink)
    }

    /// Frames of both tiers, merged by id (see the module documentation).
    fn frames_merged(&self, q: &Query, mut sink: impl FnMut(&[Cell<'_>; 8]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let mut meta_statement = if self.version()? < 4 { None } else { Some(self.prepare(CHUNK_METAS_SQL)?) };
        let mut metas = self.chunk_metas(meta_statement.as_mut(), q)?.peekable();
        let (formats, kinds) = (self.code_names("input_formats")?, self.code_names("frame_kinds")?);
        // Names by code in a table (the codes are small; a hash a row and column showed in
        // the profile). (A code the tables lack cannot be stored, they are foreign keys;
        // shown as the code.)
        let by_code = |map: &std::collections::HashMap<i64, String>| -> Vec<Option<String>> {
            let len = map.keys().copied().filter(|&c| (0..1024).contains(&c)).max().map_or(0, |m| m as usize + 1);
            (0..len).map(|c| map.get(&(c as i64)).cloned()).collect()
        };
        let (format_list, kind_list) = (by_code(&formats), by_code(&kinds));
        fn name<'a>(list: &'a [Option<String>], map: &'a std::collections::HashMap<i64, String>, code: i64) -> Cell<'a> {
            let found = match usize::try_from(code).ok().filter(|&c| c < list.len()) {
                Some(c) => list[c].as_deref(),
                None => map.get(&code).map(String::as_str),
            };
            found.map_or(Cell::Int(code), Cell::Name)
        }
        let (first, last) = self.id_range_of(&super::periods::FRAMES, q)?;
        use rusqlite::fallible_streaming_iterator::FallibleStreamingIterator;
        // The tables to read in turn, each with the ids of its rows the view shows.
        let mut statements = Vec::new();
        for (table, lo, hi) in self.frame_tables(first, last)? {
            statements.push((self.prepare(&frames_sql(&table))?, lo, hi));
        }
        let mut tables = statements.iter_mut();
        let mut rows: Option<rusqlite::Rows<'_>> = None;
        let mut row = self.next_frame_row(&mut rows, &mut tables, q)?;
        let mut open: Vec<OpenChunk> = Vec::new();
        let mut n = 0;
        loop {
            let smallest_at_hand = |open: &[OpenChunk], row: Option<i64>| {
                let chunk_head = open.iter().filter_map(OpenChunk::head).min().unwrap_or(i64::MAX);
                chunk_head.min(row.unwrap_or(i64::MAX))
            };
            // Open every chunk that may hold a frame before the smallest id at hand (a chunk
            // holds no id below its id_first).
            loop {
                match metas.peek() {
                    None => break,
                    Some(Ok(m)) if m.id_first > smallest_at_hand(&open, row) => break,
                    _ => {}
                }
                let Some(meta) = metas.next() else { break };
                if let Some(chunk) = self.open_chunk(meta?, q)? {
                    open.push(chunk);
                }
                open.retain(|c| c.head().is_some());
            }
            open.retain(|c| c.head().is_some());
            let smallest_chunk = open.iter().enumerate().filter_map(|(i, c)| c.head().map(|id| (id, i))).min();
            match (smallest_chunk, row) {
                (None, None) => break,
                (Some((id, i)), r) if r.is_none_or(|r| id < r) => {
                    let c = &mut open[i];
                    c.at += 1;
                    sink(&frame_cells(&c.format, &c.kind, &c.frames[c.at - 1])).map_err(QueryError::Output)?;
                }
                _ => {
                    let current = rows.as_ref().and_then(|r| r.get()).ok_or_else(|| self.query_error(rusqlite::Error::QueryReturnedNoRows))?;
                    let cell = |i: usize| current.get_ref(i).map(Cell::of).map_err(|e| self.query_error(e));
                    let (format, kind): (i64, i64) = (current.get(8).map_err(|e| self.query_error(e))?, current.get(1).map_err(|e| self.query_error(e))?);
                    let record = [cell(2)?, name(&format_list, &formats, format), name(&kind_list, &kinds, kind), cell(3)?, cell(4)?, cell(5)?, cell(6)?, cell(7)?];
                    sink(&record).map_err(QueryError::Output)?;
                    row = self.next_frame_row(&mut rows, &mut tables, q)?;
                }
            }
            n += 1;
        }
        Ok(n)
    }

    /// The row tier's frame tables that may hold ids `first..=last`, in id order, each with
    /// the ids to read of it: the period tables (only the ids above the compaction mark,
    /// which the view hides), or `raw_frames` itself before schema 7.
    fn frame_tables(&self, first: i64, last: i64) -> Result<Vec<(String, i64, i64)>, QueryError> {
        use super::periods::FRAMES;
        if self.version()? < 7 {
            return Ok(vec![(FRAMES.name.to_string(), first, last)]);
        }
        let mark: i64 = self.prepare("SELECT compacted_up_to FROM tier_marks WHERE tier = ?1")?.query_row([FRAMES.name], |r| r.get(0)).map_err(|e| self.query_error(e))?;
        let mut st = self.prepare("SELECT seq, first_id FROM tier_periods WHERE tier = ?1 ORDER BY seq")?;
        let list: Vec<(i64, i64)> = st.query_map([FRAMES.name], |r| Ok((r.get(0)?, r.get(1)?))).and_then(|rows| rows.collect()).map_err(|e| self.query_error(e))?;
        let mut out = Vec::new();
        for (k, &(seq, first_id)) in list.iter().enumerate() {
            // A period's ids run from its first_id to below the next one's.
            let below_next = list.get(k + 1).map_or(i64::MAX, |next| next.1 - 1);
            let (lo, hi) = (first.max(first_id).max(mark.saturating_add(1)), last.min(below_next));
            if lo <= hi {
                out.push((super::periods::table(&FRAMES, seq), lo, hi));
            }
        }
        Ok(out)
    }

    /// The next frame row the query selects, from the current table's rows or the next
    /// table's (`tables`, from [`Reader::frame_tables`]); its id. The row stays in `rows`.
    fn next_frame_row<'s, 'c>(&self, rows: &mut Option<rusqlite::Rows<'s>>, tables: &mut std::slice::IterMut<'s, (rusqlite::Statement<'c>, i64, i64)>, q: &Query) -> Result<Option<i64>, QueryError> {
        loop {
            if let Some(current) = rows.as_mut() {
                while let Some(row) = current.next().map_err(|e| self.query_error(e))? {
                    let id: i64 = row.get(0).map_err(|e| self.query_error(e))?;
                    if let Some(want) = q.address {
                        let kind: i64 = row.get(1).map_err(|e| self.query_error(e))?;
                        let bytes = match row.get_ref(7).map_err(|e| self.query_error(e))? {
                            ValueRef::Blob(b) => b,
                            _ => &[],
                        };
                        if chunks::frame_address(kind, bytes) != Some(want & 0xff_ffff) {
                            continue;
                        }
                    }
                    return Ok(Some(id));
                }
            }
            match tables.next() {
                Some((st, lo, hi)) => *rows = Some(st.query(rusqlite::params![q.from, q.to, *lo, *hi]).map_err(|e| self.query_error(e))?),
                None => return Ok(None),
            }
        }
    }

    /// The first and last id of a row tier's rows in the query's range ([`Reader::id_range`]).
    fn id_range_of(&self, tier: &super::periods::Tier, q: &Query) -> Result<(i64, i64), QueryError> {
        Ok(self.id_range(tier, q.from, q.to)?)
    }

    /// `range_rows` for SQL that also takes the id range (`?4`, `?5`) and the address as
    /// `?3` (NULL without one: the SQL without an address says `?3 IS NULL`, so the
    /// parameters are numbered alike).
    fn range_rows_by_id<'s>(&self, st: &'s mut rusqlite::Statement<'_>, q: &Query, address: Option<u32>, (first, last): (i64, i64)) -> Result<rusqlite::Rows<'s>, QueryError> {
        Ok(st.query(rusqlite::params![q.from, q.to, address, first, last]).map_err(|e| self.query_error(e))?)
    }

    /// The rows of a prepared statement over the query's range (`?1`, `?2`) and, with an
    /// address, `?3`.
    fn range_rows<'s>(&self, st: &'s mut rusqlite::Statement<'_>, q: &Query, address: Option<u32>) -> Result<rusqlite::Rows<'s>, QueryError> {
        Ok(match address {
            Some(a) => st.query(rusqlite::params![q.from, q.to, a]),
            None => st.query(rusqlite::params![q.from, q.to]),
        }
        .map_err(|e| self.query_error(e))?)
    }

    /// A table that is only rows: `sql` takes the range (and `?3`, the address, when the
    /// query has one); column `hex_column` holds an address, written as tar1090's hex.
    fn query_plain(&self, q: &Query, sql: &str, hex_column: Option<usize>, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let mut st = self.prepare(sql)?;
        let mut rows = self.range_rows(&mut st, q, q.address.filter(|_| sql.contains("?3")))?;
        let width = columns(q.table).len();
        let mut record: Vec<Value> = Vec::with_capacity(width);
        let mut n = 0;
        while let Some(row) = rows.next().map_err(|e| self.query_error(e))? {
            record.clear();
            for i in 0..width {
                let v = row.get_ref(i).map_err(|e| self.query_error(e))?;
                record.push(match v {
                    ValueRef::Integer(a) if hex_column == Some(i) => Value::from(hex_of(a as u32)),
                    _ => plain(v),
                });
            }
            sink(&record).map_err(QueryError::Output)?;
            n += 1;
        }
        Ok(n)
    }

    /// The live-accuracy scores of both tiers: the rows, and those moved into the
    /// prediction chunks with their scenes (store::prediction_chunks), in id order.
    fn query_scores(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        let real = |v: f64| plain(ValueRef::Real(v));
        let mut compacted: Vec<(i64, Vec<Value>)> = Vec::new();
        if self.version()? >= 6 {
            let mut st = self.prepare(
                "SELECT id, model_id, encoding, raw_bytes, data FROM prediction_chunks WHERE t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1 ORDER BY id_first",
            )?;
            let mut rows = st.query(rusqlite::params![q.from, q.to, super::prediction_chunks::SLICE_S]).map_err(|e| self.query_error(e))?;
            while let Some(r) = rows.next().map_err(|e| self.query_error(e))? {
                let chunk: i64 = r.get(0).map_err(|e| self.query_error(e))?;
                let model: String = r.get(1).map_err(|e| self.query_error(e))?;
                let (encoding, raw_bytes): (i64, i64) = (r.get(2).map_err(|e| self.query_error(e))?, r.get(3).map_err(|e| self.query_error(e))?);
                let data: Vec<u8> = r.get(4).map_err(|e| self.query_error(e))?;
                let (_, scores) = super::prediction_chunks::decode(chunk, encoding, raw_bytes, &data).map_err(QueryError::PredictionChunk)?;
                compacted.extend(scores.into_iter().filter(|s| s.t0 >= q.from && s.t0 < q.to).map(|s| {
                    (s.id, vec![real(s.t0), Value::from(model.as_str()), Value::from(s.seed), Value::from(s.agents), Value::from(s.agents_scored), real(s.ade_km), real(s.fde_km)])
                }));
            }
        }
        compacted.sort_by_key(|(id, _)| *id);
        let mut st = self.prepare(SCORES_SQL)?;
        let mut rows = st.query(rusqlite::params![q.from, q.to]).map_err(|e| self.query_error(e))?;
        let mut chunked = compacted.into_iter().peekable();
        let mut n = 0;
        while let Some(row) = rows.next().map_err(|e| self.query_error(e))? {
            let (id, record) = self.record_of(row, 7)?;
            while let Some((_, earlier)) = chunked.next_if(|(c, _)| *c < id) {
                sink(&earlier).map_err(QueryError::Output)?;
                n += 1;
            }
            sink(&record).map_err(QueryError::Output)?;
            n += 1;
        }
        for (_, record) in chunked {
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
    #[error("fix_chunks: {0}")]
    FixChunk(ChunkError),
    #[error("prediction_chunks: {0}")]
    PredictionChunk(ChunkError),
}

/// Merges a table's rows (ascending id, from `next_row`) with the records of its chunks
/// (`metas` sorted by first id; `open` decodes one), opening a chunk only once the merge
/// reaches its first id, so the records come out in id order whichever tier holds them.
fn merge_by_id<R, M>(
    mut next_row: impl FnMut() -> Result<Option<(i64, R)>, QueryError>,
    metas: impl Iterator<Item = Result<(i64, M), QueryError>>,
    mut open: impl FnMut(M) -> Result<Vec<(i64, R)>, QueryError>,
    mut sink: impl FnMut(R) -> Result<(), QueryError>,
) -> Result<u64, QueryError> {
    let mut metas = metas.peekable();
    let mut row = next_row()?;
    let mut chunks: Vec<std::collections::VecDeque<(i64, R)>> = Vec::new();
    let mut n = 0;
    loop {
        loop {
            let heads = chunks.iter().filter_map(|c| c.front().map(|r| r.0)).min().unwrap_or(i64::MAX);
            let smallest = heads.min(row.as_ref().map_or(i64::MAX, |r| r.0));
            match metas.peek() {
                None => break,
                Some(Ok(m)) if m.0 > smallest => break,
                _ => {}
            }
            let Some(next) = metas.next() else { break };
            let (_, meta) = next?;
            let mut records = open(meta)?;
            records.sort_by_key(|r| r.0);
            if !records.is_empty() {
                chunks.push(records.into());
            }
        }
        chunks.retain(|c| !c.is_empty());
        let best = chunks.iter().enumerate().filter_map(|(i, c)| c.front().map(|r| (r.0, i))).min();
        let record = match (best, &row) {
            (None, None) => break,
            (Some((id, i)), r) if r.as_ref().is_none_or(|r| id < r.0) => match chunks[i].pop_front() {
                Some((_, record)) => record,
                None => break,
            },
            _ => match row.take() {
                Some((_, record)) => {
                    row = next_row()?;
                    record
                }
                None => break,
            },
        };
        sink(record)?;
        n += 1;
    }
    Ok(n)
}

impl Reader {
    /// Names by code of a code table (`frame_kinds`, `input_formats`).
    fn code_names(&self, table: &str) -> Result<std::collections::HashMap<i64, String>, QueryError> {
        let mut st = self.prepare(&format!("SELECT code, name FROM {table}"))?;
        let rows = st.query_map([], |r| Ok((r.get(0)?, r.get(1)?))).map_err(|e| self.query_error(e))?;
        Ok(rows.collect::<rusqlite::Result<_>>().map_err(|e| self.query_error(e))?)
    }

    fn record_of(&self, row: &rusqlite::Row<'_>, width: usize) -> Result<(i64, Vec<Value>), QueryError> {
        let id: i64 = row.get(0).map_err(|e| self.query_error(e))?;
        let mut record = Vec::with_capacity(width + 1);
        for i in 0..width {
            let v = row.get_ref(i + 1).map_err(|e| self.query_error(e))?;
            record.push(match (i, v) {
                (1, ValueRef::Integer(a)) => Value::from(hex_of(a as u32)),
                (10, ValueRef::Blob(b)) => points(b),
                _ => plain(v),
            });
        }
        Ok((id, record))
    }

    /// Fixes of both tiers, merged by id.
    fn query_fixes(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        // The chunks by first id, streamed (none before schema 6).
        let (meta_sql, by_address) = match q.address {
            Some(_) => ("SELECT id_first, id, address | (address_type << 24), encoding, raw_bytes FROM fix_chunks WHERE address = ?4 AND address_type = ?5 AND t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1 ORDER BY id_first", true),
            None => ("SELECT id_first, id, address | (address_type << 24), encoding, raw_bytes FROM fix_chunks WHERE t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1 ORDER BY id_first", false),
        };
        let mut meta_statement = if self.version()? < 6 { None } else { Some(self.prepare(meta_sql)?) };
        let metas: Metas<'_, (i64, (i64, i64, i64, i64))> = match meta_statement.as_mut() {
            None => Box::new(std::iter::empty()),
            Some(st) => {
                let a = q.address.unwrap_or(0);
                let map = |r: &rusqlite::Row<'_>| Ok((r.get(0)?, (r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)));
                let rows = if by_address {
                    st.query_map(rusqlite::params![q.from, q.to, super::fix_chunks::SLICE_S, a & 0xff_ffff, a >> 24], map)
                } else {
                    st.query_map(rusqlite::params![q.from, q.to, super::fix_chunks::SLICE_S], map)
                }
                .map_err(|e| self.query_error(e))?;
                Box::new(rows.map(|r| r.map_err(|e| self.query_error(e).into())))
            }
        };
        let kinds = self.code_names("frame_kinds")?;
        let sql = match q.address {
            Some(_) => "SELECT id, time, address | (address_type << 24), lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, \
                 (SELECT name FROM frame_kinds WHERE code = source_kind) FROM fixes WHERE time >= ?1 AND time < ?2 AND (address | (address_type << 24)) = ?3 AND id >= ?4 AND id <= ?5 ORDER BY id",
            None => "SELECT id, time, address | (address_type << 24), lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, \
                 (SELECT name FROM frame_kinds WHERE code = source_kind) FROM fixes WHERE time >= ?1 AND time < ?2 AND ?3 IS NULL AND id >= ?4 AND id <= ?5 ORDER BY id",
        };
        let mut st = self.prepare(sql)?;
        let mut rows = self.range_rows_by_id(&mut st, q, q.address, self.id_range_of(&super::periods::FIXES, q)?)?;
        let next_row = || -> Result<Option<(i64, Vec<Value>)>, QueryError> {
            match rows.next().map_err(|e| self.query_error(e))? {
                Some(row) => Ok(Some(self.record_of(row, 11)?)),
                None => Ok(None),
            }
        };
        let open = |(chunk, address, encoding, raw_bytes): (i64, i64, i64, i64)| -> Result<Vec<(i64, Vec<Value>)>, QueryError> {
            let data: Vec<u8> = self.prepare("SELECT data FROM fix_chunks WHERE id = ?1")?.query_row([chunk], |r| r.get(0)).map_err(|e| self.query_error(e))?;
            let fixes = super::fix_chunks::decode(chunk, encoding, raw_bytes, &data).map_err(QueryError::FixChunk)?;
            let real = |v: f64| plain(ValueRef::Real(v));
            let int = |v: Option<i64>| v.map_or(Value::Null, Value::from);
            let float = |v: Option<f64>| v.map_or(Value::Null, real);
            Ok(fixes
                .into_iter()
                .filter(|f| f.time >= q.from && f.time < q.to)
                .map(|f| {
                    let kind = f.source_kind.and_then(|k| kinds.get(&k)).map_or(Value::Null, |n| Value::from(n.as_str()));
                    let record = vec![
                        real(f.time),
                        Value::from(hex_of(address as u32)),
                        real(f.lat),
                        real(f.lon),
                        int(f.alt_baro_ft),
                        int(f.alt_geom_ft),
                        float(f.gs_kt),
                        float(f.track_deg),
                        int(f.vert_rate_fpm),
                        Value::from(f.on_ground),
                        kind,
                    ];
                    (f.id, record)
                })
                .collect())
        };
        merge_by_id(next_row, metas, open, |r| sink(&r).map_err(QueryError::Output))
    }

    /// Predictions of both tiers, merged by id, with `has_samples`.
    fn query_predictions(&self, q: &Query, mut sink: impl FnMut(&[Value]) -> std::io::Result<()>) -> Result<u64, QueryError> {
        // The chunks by first id, streamed (none before schema 6); with --hex, those whose
        // address set lacks the aircraft are skipped.
        let mut meta_statement = if self.version()? < 6 {
            None
        } else {
            Some(self.prepare(
                "SELECT id_first, id, model_id, addresses, encoding, raw_bytes FROM prediction_chunks WHERE t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1 ORDER BY id_first",
            )?)
        };
        let metas: Metas<'_, (i64, (i64, String, i64, i64))> = match meta_statement.as_mut() {
            None => Box::new(std::iter::empty()),
            Some(st) => {
                let rows = st
                    .query_map(rusqlite::params![q.from, q.to, super::prediction_chunks::SLICE_S], |r| {
                        Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, String>(2)?, r.get::<_, Vec<u8>>(3)?, r.get::<_, i64>(4)?, r.get::<_, i64>(5)?))
                    })
                    .map_err(|e| self.query_error(e))?;
                Box::new(rows.filter_map(move |row| match row {
                    Err(e) => Some(Err(self.query_error(e).into())),
                    Ok((_, _, _, set, _, _)) if q.address.is_some_and(|a| !super::prediction_chunks::set_contains(&set, a)) => None,
                    Ok((first, id, model, _, encoding, raw_bytes)) => Some(Ok((first, (id, model, encoding, raw_bytes)))),
                }))
            }
        };
        let sql = match q.address {
            Some(_) => "SELECT id, t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points, 1 \
                 FROM predictions WHERE t0 >= ?1 AND t0 < ?2 AND address = ?3 AND id >= ?4 AND id <= ?5 ORDER BY id",
            None => "SELECT id, t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points, 1 \
                 FROM predictions WHERE t0 >= ?1 AND t0 < ?2 AND ?3 IS NULL AND id >= ?4 AND id <= ?5 ORDER BY id",
        };
        let mut st = self.prepare(sql)?;
        let mut rows = self.range_rows_by_id(&mut st, q, q.address, self.id_range_of(&super::periods::PREDICTIONS, q)?)?;
        let next_row = || -> Result<Option<(i64, Vec<Value>)>, QueryError> {
            match rows.next().map_err(|e| self.query_error(e))? {
                Some(row) => {
                    let (id, mut record) = self.record_of(row, 12)?;
                    record[11] = Value::Bool(true);
                    Ok(Some((id, record)))
                }
                None => Ok(None),
            }
        };
        let open = |(chunk, model, encoding, raw_bytes): (i64, String, i64, i64)| -> Result<Vec<(i64, Vec<Value>)>, QueryError> {
            use super::prediction_chunks::Points;
            let data: Vec<u8> = self.prepare("SELECT data FROM prediction_chunks WHERE id = ?1")?.query_row([chunk], |r| r.get(0)).map_err(|e| self.query_error(e))?;
            let (predictions, _) = super::prediction_chunks::decode(chunk, encoding, raw_bytes, &data).map_err(QueryError::PredictionChunk)?;
            let real = |v: f64| plain(ValueRef::Real(v));
            Ok(predictions
                .into_iter()
                .filter(|p| p.t0 >= q.from && p.t0 < q.to && q.address.is_none_or(|a| p.address == i64::from(a)))
                .map(|p| {
                    let (points_value, has) = match &p.points {
                        Points::Dropped => (Value::Null, false),
                        Points::Metres(samples) => {
                            let km = |m: i32| real(f64::from(m) / 1000.0);
                            (Value::Array(samples.iter().map(|s| Value::Array(s.iter().map(|pt| Value::Array(pt.iter().map(|&m| km(m)).collect())).collect())).collect()), true)
                        }
                        Points::Raw(bytes) => (points(bytes), true),
                    };
                    let record = vec![
                        real(p.t0),
                        Value::from(hex_of(p.address as u32)),
                        Value::from(p.scene_agents),
                        Value::from(model.as_str()),
                        Value::from(p.seed),
                        Value::from(p.samples),
                        real(p.wind_x),
                        real(p.wind_y),
                        Value::from(p.wind_status.as_str()),
                        p.wind_age_s.map_or(Value::Null, real),
                        points_value,
                        Value::Bool(has),
                    ];
                    (p.id, record)
                })
                .collect())
        };
        merge_by_id(next_row, metas, open, |r| sink(&r).map_err(QueryError::Output))
    }
}


#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_writes_the_json_of_its_value() {
        let long: Vec<u8> = (0..=255).collect();
        let cells = [
            Cell::Null,
            Cell::Int(0),
            Cell::Int(i64::MIN),
            Cell::Int(i64::MAX),
            Cell::Real(1_797_003_600.0),
            Cell::Real(1_797_003_600.123_456_7),
            Cell::Real(-0.0),
            Cell::Real(1e-300),
            Cell::Real(-42.5),
            Cell::Real(f64::NAN),
            Cell::Real(f64::INFINITY),
            Cell::Text(b"plain"),
            Cell::Text(b"quote \" backslash \\ newline \n tab \t \x01"),
            Cell::Text(b"bad \xff utf-8 \xc3"),
            Cell::Blob(b""),
            Cell::Blob(b"\x8d\xa0\x00\x07\xff"),
            Cell::Blob(&long),
            Cell::Name("mode_s_long"),
        ];
        for cell in cells {
            let mut out = Vec::new();
            cell.write_json(&mut out).unwrap();
            assert_eq!(String::from_utf8(out).unwrap(), serde_json::to_string(&cell.to_value()).unwrap(), "{cell:?}");
        }
        // And the values are those of the row path's `plain`.
        assert_eq!(Cell::Blob(b"\x01\xab").to_value(), Value::from("01ab"));
        assert_eq!(Cell::Real(f64::NAN).to_value(), Value::Null);
    }
}
