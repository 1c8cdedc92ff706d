//! The compacted tier of the raw frames (issue 13): older rows of `raw_frames` packed into
//! zstd chunks in table `frame_chunks` (migration 4), one chunk per input format, frame kind
//! and [`SLICE_S`] time slice, of the rows one step took (at most [`MAX_STEP_ROWS`]).
//!
//! A chunk keeps every column of its rows exactly, `id` included, so a reader over both
//! tiers gives the same records in the same (`id`) order as before compaction:
//! - the blob is column-wise (ids, receive times, device ticks, signal, rssi, RS errors,
//!   lengths, bytes), each column a run of zigzag varint deltas or raw bits, since values
//!   of one column resemble each other and compress far better side by side than in rows;
//! - times and rssi are kept as their exact f64 bits (deltas of the bit pattern of
//!   neighbouring receive times are small), so no rounding can creep in;
//! - a Mode S frame's 3 parity bytes are stored as its CRC syndrome (parity xor the CRC of
//!   the rest): 0 for a clean DF11/17/18, the address for DF0/4/5/16/20/21, so they repeat
//!   instead of looking random; the parity is recomputed on reading;
//! - the row also has the sorted set of the frames' addresses (3 bytes each, the address
//!   `trajaird query --hex` matches), so a query for one aircraft skips chunks without it.
//!
//! The writer compacts in bounded steps in its idle time ([`compact_step`]) and evicts the
//! oldest chunks when the database passes its budget ([`evict_oldest`]); each step is one
//! transaction, so a crash at any point leaves every frame exactly once, as a row or in a
//! chunk. A step no longer deletes the rows it packed: it moves the tier's mark, and the
//! rows' period table is dropped whole once compacted ([`super::periods`]: the deletes were
//! most of the card wear compaction caused).
use rusqlite::{params, Connection};

use trajair_core::framing::FrameKind;
use trajair_core::modes::crc;

/// Length of the time slice a chunk covers, seconds (chunks never straddle a slice).
pub const SLICE_S: f64 = 60.0;
/// Rows one compaction step takes at most: bounds its work (a few ms here), and so a chunk.
pub const MAX_STEP_ROWS: usize = 4096;
/// The widest time span any chunk may cover; readers look this far back for overlaps.
pub const MAX_CHUNK_SPAN_S: f64 = 3600.0;
/// zstd level: 3 is zstd's default, fast enough for a step of a few ms.
const ZSTD_LEVEL: i32 = 3;
/// Layout version of the blob, in the row's `encoding` column.
pub const ENCODING_V1: i64 = 1;
/// A corrupt row's `raw_bytes` cannot make a reader allocate more than this.
const MAX_RAW_BYTES: usize = 64 << 20;

/// The SQL of migration 4.
pub const MIGRATION_DESCRIPTION: &str = "frame_chunks: older raw frames compacted into zstd chunks (issue 13)";
pub const MIGRATION_SQL: &str = r#"
-- Raw frames older than store.recent_hours, packed by store::chunks (a row per format,
-- kind and 60 s slice of one compaction step's rows). Every column of raw_frames is kept exactly.
CREATE TABLE frame_chunks (
    id INTEGER PRIMARY KEY,
    format INTEGER NOT NULL REFERENCES input_formats(code),
    kind INTEGER NOT NULL REFERENCES frame_kinds(code),
    t_start REAL NOT NULL,          -- smallest rx_time in the chunk
    t_end REAL NOT NULL,            -- largest rx_time in the chunk
    id_first INTEGER NOT NULL,      -- smallest raw_frames.id in the chunk
    id_last INTEGER NOT NULL,       -- largest raw_frames.id in the chunk
    count INTEGER NOT NULL,         -- frames in the chunk
    addresses BLOB NOT NULL,        -- sorted distinct 24-bit addresses, 3 bytes each, big-endian
    encoding INTEGER NOT NULL,      -- layout of data (1: store::chunks column-wise v1)
    raw_bytes INTEGER NOT NULL,     -- length of data once decompressed
    data BLOB NOT NULL              -- zstd of the column-wise frames
);
CREATE INDEX frame_chunks_t_start ON frame_chunks (t_start);
"#;

/// One raw frame as stored: every column of `raw_frames` but format and kind, which are the
/// chunk's.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredFrame {
    pub id: i64,
    pub rx_time: f64,
    pub device_ticks: Option<i64>,
    pub signal: Option<i64>,
    pub rssi: Option<f64>,
    pub rs_errors: Option<i64>,
    pub bytes: Vec<u8>,
}

/// Why a chunk could not be read back.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChunkError {
    #[error("chunk {chunk}: unknown encoding {encoding}")]
    Encoding { chunk: i64, encoding: i64 },
    #[error("chunk {chunk}: zstd: {message}")]
    Zstd { chunk: i64, message: String },
    #[error("chunk {chunk}: corrupt ({what})")]
    Corrupt { chunk: i64, what: &'static str },
}

fn is_mode_s(kind: i64) -> bool {
    kind == FrameKind::ModeSShort.index() as i64 || kind == FrameKind::ModeSLong.index() as i64
}

/// Swaps a Mode S frame's parity and its syndrome in place (the map is its own inverse:
/// syndrome = parity ^ crc(rest), parity = syndrome ^ crc(rest)).
fn swap_parity_and_syndrome(bytes: &mut [u8]) {
    if bytes.len() < 4 {
        return;
    }
    let split = bytes.len() - 3;
    let c = crc::checksum(&bytes[..split]);
    for (i, b) in bytes[split..].iter_mut().enumerate() {
        *b ^= (c >> (16 - 8 * i)) as u8;
    }
}

/// The address of a frame as `trajaird query --hex` matches it: Mode S through the core
/// decoder (AP parity included), UAT downlink from its header; none for the other kinds.
pub fn frame_address(kind: i64, bytes: &[u8]) -> Option<u32> {
    if is_mode_s(kind) {
        trajair_core::modes::decode(bytes, &trajair_core::modes::DecodeOptions::default()).ok().map(|m| m.address)
    } else if kind == FrameKind::UatDownlink.index() as i64 {
        trajair_core::uat::decode_downlink(bytes).ok().map(|d| d.header.address)
    } else {
        None
    }
}

/// The sorted distinct addresses of `frames`, 3 bytes each.
pub fn address_set(kind: i64, frames: &[StoredFrame]) -> Vec<u8> {
    let mut set: Vec<u32> = frames.iter().filter_map(|f| frame_address(kind, &f.bytes)).map(|a| a & 0xff_ffff).collect();
    set.sort_unstable();
    set.dedup();
    set.iter().flat_map(|a| [(a >> 16) as u8, (a >> 8) as u8, *a as u8]).collect()
}

/// Whether a chunk's address set holds `address` (24 bits). A set of the wrong length
/// (corrupt) answers yes, so the chunk is read and its frames matched one by one.
pub fn set_contains(set: &[u8], address: u32) -> bool {
    if !set.len().is_multiple_of(3) {
        return true;
    }
    let want = address & 0xff_ffff;
    let (mut lo, mut hi) = (0usize, set.len() / 3);
    while lo < hi {
        let mid = (lo + hi) / 2;
        let a = u32::from(set[3 * mid]) << 16 | u32::from(set[3 * mid + 1]) << 8 | u32::from(set[3 * mid + 2]);
        match a.cmp(&want) {
            std::cmp::Ordering::Less => lo = mid + 1,
            std::cmp::Ordering::Greater => hi = mid,
            std::cmp::Ordering::Equal => return true,
        }
    }
    false
}

pub(crate) fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

pub(crate) fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

pub(crate) fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A column of signed values as zigzag varint deltas from the previous one.
pub(crate) fn put_deltas(out: &mut Vec<u8>, values: impl Iterator<Item = i64>) {
    let mut previous = 0i64;
    for v in values {
        put_varint(out, zigzag(v.wrapping_sub(previous)));
        previous = v;
    }
}

/// A presence bitmap (bit i of byte i/8 set when row i has a value).
pub(crate) fn put_presence<T>(out: &mut Vec<u8>, values: &[Option<T>]) {
    let mut bits = vec![0u8; values.len().div_ceil(8)];
    for (i, v) in values.iter().enumerate() {
        if v.is_some() {
            bits[i / 8] |= 1 << (i % 8);
        }
    }
    out.extend_from_slice(&bits);
}

/// The uncompressed column-wise layout of `frames` (of one kind).
pub fn encode_columns(kind: i64, frames: &[StoredFrame]) -> Vec<u8> {
    let mut out = Vec::with_capacity(frames.len() * 24);
    put_varint(&mut out, frames.len() as u64);
    put_deltas(&mut out, frames.iter().map(|f| f.id));
    put_deltas(&mut out, frames.iter().map(|f| f.rx_time.to_bits() as i64));
    let ticks: Vec<Option<i64>> = frames.iter().map(|f| f.device_ticks).collect();
    put_presence(&mut out, &ticks);
    put_deltas(&mut out, ticks.iter().flatten().copied());
    let signal: Vec<Option<i64>> = frames.iter().map(|f| f.signal).collect();
    put_presence(&mut out, &signal);
    for v in signal.iter().flatten() {
        put_varint(&mut out, zigzag(*v));
    }
    let rssi: Vec<Option<f64>> = frames.iter().map(|f| f.rssi).collect();
    put_presence(&mut out, &rssi);
    for v in rssi.iter().flatten() {
        out.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    let rs: Vec<Option<i64>> = frames.iter().map(|f| f.rs_errors).collect();
    put_presence(&mut out, &rs);
    for v in rs.iter().flatten() {
        put_varint(&mut out, zigzag(*v));
    }
    for f in frames {
        put_varint(&mut out, f.bytes.len() as u64);
    }
    for f in frames {
        let start = out.len();
        out.extend_from_slice(&f.bytes);
        if is_mode_s(kind) {
            swap_parity_and_syndrome(&mut out[start..]);
        }
    }
    out
}

/// Reads the layout back; every length and count is checked against what is left (also the
/// reader of `store::fix_chunks` and `store::prediction_chunks`, which share these columns).
pub(crate) struct Cursor<'a> {
    pub(crate) data: &'a [u8],
    pub(crate) at: usize,
    pub(crate) chunk: i64,
}

impl Cursor<'_> {
    pub(crate) fn corrupt(&self, what: &'static str) -> ChunkError {
        ChunkError::Corrupt { chunk: self.chunk, what }
    }

    pub(crate) fn varint(&mut self, what: &'static str) -> Result<u64, ChunkError> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let b = *self.data.get(self.at).ok_or(self.corrupt(what))?;
            self.at += 1;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(self.corrupt(what))
    }

    pub(crate) fn take(&mut self, n: usize, what: &'static str) -> Result<&[u8], ChunkError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.data.len()).ok_or(self.corrupt(what))?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }

    pub(crate) fn deltas(&mut self, n: usize, what: &'static str) -> Result<Vec<i64>, ChunkError> {
        let mut previous = 0i64;
        (0..n)
            .map(|_| {
                previous = previous.wrapping_add(unzigzag(self.varint(what)?));
                Ok(previous)
            })
            .collect()
    }

    pub(crate) fn presence(&mut self, n: usize, what: &'static str) -> Result<Vec<bool>, ChunkError> {
        let bits = self.take(n.div_ceil(8), what)?;
        Ok((0..n).map(|i| bits[i / 8] & (1 << (i % 8)) != 0).collect())
    }
}

/// Fills a nullable column from its presence bits and its present values in order.
pub(crate) fn spread<T>(present: &[bool], values: Vec<T>) -> Vec<Option<T>> {
    let mut values = values.into_iter();
    present.iter().map(|&p| if p { values.next() } else { None }).collect()
}

/// Frames from the uncompressed layout of chunk `chunk` (for its error messages).
pub fn decode_columns(chunk: i64, kind: i64, data: &[u8]) -> Result<Vec<StoredFrame>, ChunkError> {
    let mut c = Cursor { data, at: 0, chunk };
    let n = c.varint("count")? as usize;
    // Each frame takes at least a byte of ids, times and lengths: a larger count is corrupt.
    if n > data.len() {
        return Err(c.corrupt("count larger than the data"));
    }
    let ids = c.deltas(n, "ids")?;
    let times = c.deltas(n, "rx_time")?;
    let present = c.presence(n, "device_ticks presence")?;
    let k = present.iter().filter(|&&p| p).count();
    let ticks = spread(&present, c.deltas(k, "device_ticks")?);
    let present = c.presence(n, "signal presence")?;
    let k = present.iter().filter(|&&p| p).count();
    let values = (0..k).map(|_| c.varint("signal").map(unzigzag)).collect::<Result<Vec<_>, _>>()?;
    let signal = spread(&present, values);
    let present = c.presence(n, "rssi presence")?;
    let k = present.iter().filter(|&&p| p).count();
    let raw = c.take(k * 8, "rssi")?;
    let values = raw.chunks_exact(8).map(|b| f64::from_bits(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))).collect();
    let rssi = spread(&present, values);
    let present = c.presence(n, "rs_errors presence")?;
    let k = present.iter().filter(|&&p| p).count();
    let values = (0..k).map(|_| c.varint("rs_errors").map(unzigzag)).collect::<Result<Vec<_>, _>>()?;
    let rs = spread(&present, values);
    let lengths = (0..n).map(|_| c.varint("lengths").map(|l| l as usize)).collect::<Result<Vec<_>, _>>()?;
    let mut frames = Vec::with_capacity(n);
    for i in 0..n {
        let mut bytes = c.take(lengths[i], "bytes")?.to_vec();
        if is_mode_s(kind) {
            swap_parity_and_syndrome(&mut bytes);
        }
        frames.push(StoredFrame {
            id: ids[i],
            rx_time: f64::from_bits(times[i] as u64),
            device_ticks: ticks[i],
            signal: signal[i],
            rssi: rssi[i],
            rs_errors: rs[i],
            bytes,
        });
    }
    if c.at != data.len() {
        return Err(c.corrupt("trailing bytes"));
    }
    Ok(frames)
}

/// A chunk ready to insert: its row's columns.
#[derive(Debug)]
pub struct EncodedChunk {
    pub format: i64,
    pub kind: i64,
    pub t_start: f64,
    pub t_end: f64,
    pub id_first: i64,
    pub id_last: i64,
    pub count: usize,
    pub addresses: Vec<u8>,
    pub raw_bytes: usize,
    pub data: Vec<u8>,
}

/// Packs `frames` (one format and kind, not empty) into a chunk.
pub fn encode(format: i64, kind: i64, frames: &[StoredFrame]) -> std::io::Result<EncodedChunk> {
    let raw = encode_columns(kind, frames);
    let data = zstd::bulk::compress(&raw, ZSTD_LEVEL)?;
    let fold = |f: fn(f64, f64) -> f64, init| frames.iter().map(|x| x.rx_time).fold(init, f);
    Ok(EncodedChunk {
        format,
        kind,
        t_start: fold(f64::min, f64::INFINITY),
        t_end: fold(f64::max, f64::NEG_INFINITY),
        id_first: frames.iter().map(|f| f.id).min().unwrap_or(0),
        id_last: frames.iter().map(|f| f.id).max().unwrap_or(0),
        count: frames.len(),
        addresses: address_set(kind, frames),
        raw_bytes: raw.len(),
        data,
    })
}

/// The frames of a stored chunk (its `id`, `kind`, `encoding`, `raw_bytes` and `data`).
pub fn decode(chunk: i64, kind: i64, encoding: i64, raw_bytes: i64, data: &[u8]) -> Result<Vec<StoredFrame>, ChunkError> {
    decode_columns(chunk, kind, &decompress(chunk, (encoding, ENCODING_V1), raw_bytes, MAX_RAW_BYTES, data)?)
}

/// The uncompressed bytes of chunk `chunk` (frames, fixes or predictions), checked against
/// its row: `encoding.0` must be the layout this build reads (`encoding.1`), and `raw_bytes`
/// at most `max` and exactly what zstd gives back, so a corrupt row is an error, never a
/// huge allocation or a short read.
pub fn decompress(chunk: i64, encoding: (i64, i64), raw_bytes: i64, max: usize, data: &[u8]) -> Result<Vec<u8>, ChunkError> {
    if encoding.0 != encoding.1 {
        return Err(ChunkError::Encoding { chunk, encoding: encoding.0 });
    }
    let capacity = usize::try_from(raw_bytes).ok().filter(|&n| n <= max).ok_or(ChunkError::Corrupt { chunk, what: "raw_bytes out of range" })?;
    let raw = zstd::bulk::decompress(data, capacity).map_err(|e| ChunkError::Zstd { chunk, message: e.to_string() })?;
    if raw.len() != capacity {
        return Err(ChunkError::Corrupt { chunk, what: "decompressed length differs from raw_bytes" });
    }
    Ok(raw)
}

/// What one compaction step did.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Compacted {
    pub frames: usize,
    pub chunks: usize,
    pub stored_bytes: usize,
}

/// Why a compaction step failed (its transaction rolled back: nothing changed).
#[derive(Debug, thiserror::Error)]
pub enum CompactError {
    #[error(transparent)]
    Sql(#[from] rusqlite::Error),
    #[error("compressing a chunk: {0}")]
    Compress(std::io::Error),
    #[error("a chunk of {count} frames from {t_start} did not decode to its rows ({detail}); rows kept")]
    RoundTrip { count: usize, t_start: f64, detail: String },
}

/// Start of the slice holding `t`.
pub fn slice_start(t: f64) -> f64 {
    (t / SLICE_S).floor() * SLICE_S
}

/// One bounded step: takes the oldest rows by id above the tier's mark (at most
/// [`MAX_STEP_ROWS`], from the oldest period tables that have any, up to the first whose
/// slice ends after `cutoff`), packs them into a chunk per (format, kind, slice), and in the
/// same transaction inserts the chunks and moves the mark past that run of ids
/// ([`periods`](super::periods): the rows are not deleted, their period table is dropped
/// whole once the mark has passed its last row, when the writer starts the next period).
/// Reading in id order needs no sort, so a step costs its rows and nothing more.
/// `Ok(None)`: nothing is old enough.
pub fn compact_step(conn: &mut Connection, cutoff: f64) -> Result<Option<Compacted>, CompactError> {
    use super::periods::{self, FRAMES};
    let tx = conn.transaction()?;
    let mark = periods::compacted_up_to(&tx, &FRAMES)?;
    // (format, kind, slice index) -> its frames in id order.
    let mut groups: std::collections::BTreeMap<(i64, i64, i64), Vec<StoredFrame>> = Default::default();
    let mut run: Option<(i64, i64)> = None;
    // The run goes on from one period table into the next (ids rise from table to table),
    // so a step takes as many rows as before periods.
    let mut taken = 0usize;
    for period in periods::periods(&tx, &FRAMES)? {
        let room = MAX_STEP_ROWS - taken;
        let mut st = tx.prepare_cached(&format!(
            "SELECT id, rx_time, format, kind, device_ticks, signal, rssi, rs_errors, bytes FROM {} WHERE id > ?1 ORDER BY id LIMIT ?2",
            periods::table(&FRAMES, period.seq)
        ))?;
        let mut rows = st.query(params![mark, room as i64])?;
        let (mut read, mut stopped) = (0usize, false);
        while let Some(r) = rows.next()? {
            read += 1;
            let frame = StoredFrame { id: r.get(0)?, rx_time: r.get(1)?, device_ticks: r.get(4)?, signal: r.get(5)?, rssi: r.get(6)?, rs_errors: r.get(7)?, bytes: r.get(8)? };
            // The live writer's ids follow time: the first row still recent ends the run
            // (an older row behind it waits for a later step).
            let start = slice_start(frame.rx_time);
            if start + SLICE_S > cutoff || cutoff.is_nan() || !start.is_finite() {
                stopped = true;
                break;
            }
            run = Some((run.map_or(frame.id, |r| r.0), frame.id));
            let slice = (start / SLICE_S) as i64;
            groups.entry((r.get(2)?, r.get(3)?, slice)).or_default().push(frame);
            taken += 1;
        }
        if stopped || read == room {
            break;
        }
    }
    let Some((_, last_id)) = run else { return Ok(None) };
    let mut done = Compacted::default();
    for ((format, kind, _), frames) in &groups {
        let chunk = encode(*format, *kind, frames).map_err(CompactError::Compress)?;
        // Hiding rows is only safe once their chunk is known to give them back, bit for bit.
        match decode(0, *kind, ENCODING_V1, chunk.raw_bytes as i64, &chunk.data) {
            Ok(back) if back == *frames && back.iter().zip(frames).all(|(a, b)| a.rx_time.to_bits() == b.rx_time.to_bits()) => {}
            Ok(_) => return Err(CompactError::RoundTrip { count: frames.len(), t_start: chunk.t_start, detail: "values differ".into() }),
            Err(e) => return Err(CompactError::RoundTrip { count: frames.len(), t_start: chunk.t_start, detail: e.to_string() }),
        }
        tx.prepare_cached(
            "INSERT INTO frame_chunks (format, kind, t_start, t_end, id_first, id_last, count, addresses, encoding, raw_bytes, data) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
        )?
        .execute(params![
            chunk.format,
            chunk.kind,
            chunk.t_start,
            chunk.t_end,
            chunk.id_first,
            chunk.id_last,
            chunk.count as i64,
            chunk.addresses,
            ENCODING_V1,
            chunk.raw_bytes as i64,
            chunk.data
        ])?;
        done.frames += frames.len();
        done.chunks += 1;
        done.stored_bytes += chunk.data.len() + chunk.addresses.len();
    }
    // The run is every row above the mark up to last_id (ids rise from table to table), so
    // moving the mark hides exactly them.
    periods::set_compacted_up_to(&tx, &FRAMES, last_id)?;
    periods::drop_waiting(&tx, &FRAMES)?;
    tx.commit()?;
    Ok(Some(done))
}

/// What one eviction deleted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evicted {
    pub chunks: u64,
    pub frames: u64,
    /// The first frame time of the newest chunk deleted.
    pub up_to: f64,
}

/// The most chunks one eviction step deletes (bounds its work).
pub const MAX_EVICT_CHUNKS: usize = 64;

/// Deletes the oldest chunks (by first frame time), as many as hold `over` bytes of blob
/// and address set, at least one and at most [`MAX_EVICT_CHUNKS`], in one statement.
/// `Ok(None)`: there is no chunk.
pub fn evict_oldest(conn: &Connection, over: u64) -> rusqlite::Result<Option<Evicted>> {
    let mut st = conn.prepare_cached("SELECT id, count, t_start, length(data) + length(addresses) FROM frame_chunks ORDER BY t_start, id LIMIT ?1")?;
    let oldest = st
        .query_map([MAX_EVICT_CHUNKS as i64], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, f64>(2)?, r.get::<_, i64>(3)?)))?
        .collect::<rusqlite::Result<Vec<_>>>()?;
    let mut freed = 0u64;
    let mut victims = Vec::new();
    for (id, count, t_start, size) in oldest {
        if freed >= over && !victims.is_empty() {
            break;
        }
        freed += size.max(0) as u64;
        victims.push((id, count, t_start));
    }
    let Some(&(_, _, up_to)) = victims.last() else { return Ok(None) };
    let mut delete = conn.prepare_cached("DELETE FROM frame_chunks WHERE id = ?1")?;
    let tx = conn.unchecked_transaction()?;
    for (id, _, _) in &victims {
        delete.execute([id])?;
    }
    tx.commit()?;
    Ok(Some(Evicted { chunks: victims.len() as u64, frames: victims.iter().map(|v| v.1.max(0) as u64).sum(), up_to }))
}

/// The database's size as its budget counts it: pages in use (free pages excluded).
pub fn used_bytes(conn: &Connection) -> rusqlite::Result<u64> {
    let pages: i64 = conn.pragma_query_value(None, "page_count", |r| r.get(0))?;
    let free: i64 = conn.pragma_query_value(None, "freelist_count", |r| r.get(0))?;
    let size: i64 = conn.pragma_query_value(None, "page_size", |r| r.get(0))?;
    Ok(((pages - free).max(0) * size) as u64)
}

/// The default budget: `share` of the size of the filesystem holding `path` (or its
/// nearest existing ancestor). `None` when statvfs fails.
pub fn filesystem_share(path: &std::path::Path, share: f64) -> Option<u64> {
    let mut dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    while !dir.exists() {
        dir = dir.parent()?;
    }
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).ok()?;
    // SAFETY: statvfs only writes into the struct we own; the path is a valid C string.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        return None;
    }
    let total = (st.f_blocks as u64).saturating_mul(st.f_frsize as u64);
    Some((total as f64 * share) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (xorshift), so failures reproduce from the seed.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
    }

    fn random_frames(rng: &mut Rng, kind: i64, n: usize) -> Vec<StoredFrame> {
        let mut t = 1.7e9 + rng.below(1_000_000) as f64 + rng.below(1000) as f64 * 1e-3;
        let mut id = rng.below(1 << 40) as i64;
        (0..n)
            .map(|_| {
                // Times mostly rise, sometimes fall back (clock steps, other inputs).
                let back = rng.below(20) == 0;
                t += if back { -(rng.below(5000) as f64) * 1e-4 } else { rng.below(40_000) as f64 * 1e-7 };
                let step = if rng.below(10) == 0 { 1000 } else { 4 };
                id += 1 + rng.below(step) as i64;
                let len = match kind {
                    0 => 2,
                    1 => 7,
                    2 => 14,
                    3 => [18, 34][rng.below(2) as usize],
                    4 => 432,
                    _ => rng.below(40) as usize,
                };
                let opt = |rng: &mut Rng, v: i64| (rng.below(3) != 0).then_some(v);
                let ticks = rng.below(1 << 50) as i64 - (1 << 49);
                let signal = rng.below(256) as i64;
                let rs = rng.below(12) as i64;
                let rssi_val = -(rng.below(500_000) as f64) / 1000.0;
                StoredFrame {
                    id,
                    rx_time: t,
                    device_ticks: opt(rng, ticks),
                    signal: opt(rng, signal),
                    rssi: if rng.below(3) != 0 { Some(rssi_val) } else { None },
                    rs_errors: opt(rng, rs),
                    bytes: (0..len).map(|_| rng.below(256) as u8).collect(),
                }
            })
            .collect()
    }

    #[test]
    fn random_rows_of_every_kind_round_trip_exactly() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for round in 0..60 {
            for kind in FrameKind::ALL.map(|k| k.index() as i64) {
                let n = 1 + rng.below(if round % 10 == 0 { 3000 } else { 50 }) as usize;
                let frames = random_frames(&mut rng, kind, n);
                let chunk = encode(0, kind, &frames).unwrap();
                let back = decode(7, kind, ENCODING_V1, chunk.raw_bytes as i64, &chunk.data).unwrap();
                assert_eq!(back.len(), frames.len());
                for (a, b) in back.iter().zip(&frames) {
                    assert_eq!(a, b, "kind {kind} round {round}");
                    assert_eq!(a.rx_time.to_bits(), b.rx_time.to_bits());
                    assert_eq!(a.rssi.map(f64::to_bits), b.rssi.map(f64::to_bits));
                }
                assert_eq!(chunk.count, n);
                assert_eq!(chunk.id_first, frames.iter().map(|f| f.id).min().unwrap());
                assert!(chunk.t_start <= chunk.t_end);
            }
        }
    }

    #[test]
    fn extreme_values_round_trip() {
        let f = |id, t: f64, ticks, signal, rssi, rs| StoredFrame { id, rx_time: t, device_ticks: ticks, signal, rssi, rs_errors: rs, bytes: vec![] };
        let frames = vec![
            f(i64::MAX, f64::MAX, Some(i64::MIN), Some(i64::MAX), Some(f64::NEG_INFINITY), Some(i64::MIN)),
            f(i64::MIN, -0.0, Some(i64::MAX), Some(i64::MIN), Some(-0.0), Some(-1)),
            f(0, f64::MIN_POSITIVE, None, None, None, None),
        ];
        let chunk = encode(3, 5, &frames).unwrap();
        let back = decode(1, 5, ENCODING_V1, chunk.raw_bytes as i64, &chunk.data).unwrap();
        assert_eq!(back, frames);
        assert_eq!(back[1].rx_time.to_bits(), (-0.0f64).to_bits());
    }

    #[test]
    fn mode_s_parity_becomes_the_syndrome_and_comes_back() {
        // pyModeS's DF17: a clean CRC, so its stored parity bytes are zero.
        let df17: Vec<u8> = (0..14).map(|i| u8::from_str_radix(&"8d4840d6202cc371c32ce0576098"[2 * i..2 * i + 2], 16).unwrap()).collect();
        let frame = StoredFrame { id: 1, rx_time: 1.0, device_ticks: None, signal: None, rssi: None, rs_errors: None, bytes: df17.clone() };
        let raw = encode_columns(2, std::slice::from_ref(&frame));
        assert_eq!(&raw[raw.len() - 3..], &[0, 0, 0]);
        assert_eq!(&raw[raw.len() - 14..raw.len() - 3], &df17[..11]);
        assert_eq!(decode_columns(1, 2, &raw).unwrap()[0].bytes, df17);
        assert_eq!(address_set(2, &[frame]), vec![0x48, 0x40, 0xd6]);
    }

    #[test]
    fn corrupt_chunks_give_errors_not_panics() {
        let mut rng = Rng(42);
        let frames = random_frames(&mut rng, 2, 200);
        let chunk = encode(0, 2, &frames).unwrap();
        let raw = encode_columns(2, &frames);
        // Every truncation of the layout, and every single-byte change of the first bytes.
        for cut in 0..raw.len() {
            assert!(decode_columns(1, 2, &raw[..cut]).is_err(), "cut at {cut}");
        }
        for i in 0..raw.len().min(64) {
            let mut bad = raw.clone();
            bad[i] ^= 0xff;
            let _ = decode_columns(1, 2, &bad); // may decode differently; must not panic
        }
        let mut extra = raw.clone();
        extra.push(0);
        assert_eq!(decode_columns(1, 2, &extra), Err(ChunkError::Corrupt { chunk: 1, what: "trailing bytes" }));
        assert!(matches!(decode(9, 2, ENCODING_V1, chunk.raw_bytes as i64, &chunk.data[..chunk.data.len() / 2]), Err(ChunkError::Zstd { chunk: 9, .. })));
        assert!(matches!(decode(9, 2, 2, chunk.raw_bytes as i64, &chunk.data), Err(ChunkError::Encoding { encoding: 2, .. })));
        assert!(matches!(decode(9, 2, ENCODING_V1, -1, &chunk.data), Err(ChunkError::Corrupt { .. })));
        assert!(decode(9, 2, ENCODING_V1, chunk.raw_bytes as i64 - 1, &chunk.data).is_err());
        assert!(decode(9, 2, ENCODING_V1, 1 << 40, &chunk.data).is_err());
    }

    #[test]
    fn address_set_answers_membership() {
        let set: Vec<u8> = [0x000001u32, 0x4840d6, 0xabcdef, 0xffffff].iter().flat_map(|a| [(a >> 16) as u8, (a >> 8) as u8, *a as u8]).collect();
        for a in [0x000001, 0x4840d6, 0xabcdef, 0xffffff, 0x1abcdef] {
            assert!(set_contains(&set, a), "{a:x}");
        }
        for a in [0, 2, 0x4840d5, 0x4840d7, 0xfffffe] {
            assert!(!set_contains(&set, a), "{a:x}");
        }
        assert!(!set_contains(&[], 5));
        assert!(set_contains(&[1, 2], 5), "a corrupt set does not hide frames");
    }
}
