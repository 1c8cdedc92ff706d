//! The compacted tier of the fixes (issue 13): older rows of `fixes` packed into table
//! `fix_chunks` (migration 6), one row per aircraft (address and address type) and
//! [`SLICE_S`] minute of what one step took, that minute's fixes delta-coded and zstd'd.
//!
//! Fixes stay queryable: the row has `t_first`/`t_last` and the address, indexed on
//! `(t_first)` and `(address, t_first)`, so a time range or one aircraft reads only its rows.
//! Lossless: every column of `fixes`, `id` included, comes back bit for bit, so `trajaird
//! query` and `trajaird export` give the same output before and after compaction:
//! - times as zigzag varint deltas of their f64 bits;
//! - latitude and longitude on their source's grid where they lie on one: CPR gives
//!   `fl(fl(span / zones) * (n / 2^17))` (then minus 360 once for the global decode's
//!   wrap), with span 360 or 90 and 1 to 60 zones, and UAT / GDL 90's 24-bit angles are the
//!   same form (90 / 32 * n / 2^17 = 360 n / 2^24), so a fix keeps one byte naming its grid
//!   and the integer `n`, coded as its difference from the previous value moved onto that
//!   grid (a few units between fixes). The encoder searches the grids and keeps one only if
//!   it gives the stored value back to the bit; anything else (synthetic data, surface
//!   positions moved by a quadrant) is kept as its f64 bits. Nothing is rounded;
//! - speed and track (the tracker's f32 widened) as their f32 bits when exact, else f64;
//! - integers as zigzag varint deltas with presence bitmaps for NULLs.
//!
//! Compaction ([`compact_step`]) takes the oldest fixes by id, at most [`MAX_STEP_ROWS`],
//! cut at a minute's boundary, and in one transaction inserts their chunks, checks each
//! decodes to its rows, and moves the tier's mark past that id range (the rows are hidden,
//! not deleted: their period table is dropped whole once compacted, `store::periods`, since
//! the deletes were most of compaction's card wear): a crash leaves every fix exactly once.
use rusqlite::{params, Connection};

use super::chunks::{put_deltas, put_presence, put_varint, spread, unzigzag, zigzag, ChunkError, CompactError, Cursor};

/// The minute a chunk covers (chunks never straddle one).
pub const SLICE_S: f64 = 60.0;
/// Fixes one step takes at most: a minute at 60 fixes/s (3,600) fits in one step.
pub const MAX_STEP_ROWS: usize = 4096;
/// Layout version of the blob (`encoding` column).
pub const ENCODING_V1: i64 = 1;
const ZSTD_LEVEL: i32 = 3;
/// A corrupt row's `raw_bytes` cannot make a reader allocate more than this.
const MAX_RAW_BYTES: usize = 16 << 20;
/// CPR's fraction bits.
const FRACTION: f64 = 131_072.0;

/// One stored fix: every column of `fixes` but the address and its type (the chunk's).
#[derive(Clone, Debug, PartialEq)]
pub struct StoredFix {
    pub id: i64,
    pub time: f64,
    pub lat: f64,
    pub lon: f64,
    pub alt_baro_ft: Option<i64>,
    pub alt_geom_ft: Option<i64>,
    pub gs_kt: Option<f64>,
    pub track_deg: Option<f64>,
    pub vert_rate_fpm: Option<i64>,
    pub on_ground: i64,
    pub source_kind: Option<i64>,
}

impl StoredFix {
    /// Equal to the bit (`==` takes -0.0 for 0.0 and no NaN for itself).
    fn same_bits(&self, other: &StoredFix) -> bool {
        let b = |v: f64| v.to_bits();
        let o = |v: Option<f64>| v.map(f64::to_bits);
        self.id == other.id
            && b(self.time) == b(other.time)
            && b(self.lat) == b(other.lat)
            && b(self.lon) == b(other.lon)
            && self.alt_baro_ft == other.alt_baro_ft
            && self.alt_geom_ft == other.alt_geom_ft
            && o(self.gs_kt) == o(other.gs_kt)
            && o(self.track_deg) == o(other.track_deg)
            && self.vert_rate_fpm == other.vert_rate_fpm
            && self.on_ground == other.on_ground
            && self.source_kind == other.source_kind
    }
}

/// Grid codes: 0 is "raw f64 bits"; 1..=240 name (span, wrap, zones).
const GRIDS: u8 = 240;

/// (span, wrap, zones) of grid code `g` (1..=240; callers never pass 0, which is taken as 1).
fn grid(g: u8) -> (f64, bool, u32) {
    let i = u32::from(g.saturating_sub(1));
    let zones = i % 60 + 1;
    let (span, wrap) = match i / 60 {
        0 => (360.0, false),
        1 => (360.0, true),
        2 => (90.0, false),
        _ => (90.0, true),
    };
    (span, wrap, zones)
}

/// The value grid `g` gives for `n`, with the tracker's operations in the tracker's order.
fn grid_value(g: u8, n: i64) -> f64 {
    let (span, wrap, zones) = grid(g);
    let v = span / f64::from(zones) * (n as f64 / FRACTION);
    if wrap {
        v - 360.0
    } else {
        v
    }
}

/// The `n` nearest `v` on grid `g` (saturating; NaN gives 0): the encoder's guess, and the
/// prediction both sides make from the previous value.
fn grid_index(g: u8, v: f64) -> i64 {
    let (span, wrap, zones) = grid(g);
    let step = span / f64::from(zones) / FRACTION;
    (((if wrap { v + 360.0 } else { v }) / step).round()) as i64
}

/// The grid that gives `v` back exactly, trying the recent ones first.
fn find_grid(v: f64, recent: &[u8; 2]) -> Option<(u8, i64)> {
    let fits = |g: u8| {
        let n = grid_index(g, v);
        (n.unsigned_abs() < 1 << 40 && grid_value(g, n).to_bits() == v.to_bits()).then_some((g, n))
    };
    recent.iter().filter(|&&g| g != 0).find_map(|&g| fits(g)).or_else(|| (1..=GRIDS).find_map(fits))
}

/// A coordinate column: a grid byte per value, then per value a zigzag varint (the grid
/// index minus the one predicted from the previous value, or the f64 bits' delta).
fn put_coordinates(out: &mut Vec<u8>, values: impl Iterator<Item = f64> + Clone) {
    let mut recent = [0u8; 2];
    let coded: Vec<(u8, i64)> = values
        .clone()
        .map(|v| {
            let c = find_grid(v, &recent).unwrap_or((0, 0));
            if c.0 != 0 && c.0 != recent[0] {
                recent = [c.0, recent[0]];
            }
            c
        })
        .collect();
    out.extend(coded.iter().map(|c| c.0));
    let mut previous = 0.0f64;
    for ((g, n), v) in coded.iter().zip(values) {
        let d = if *g == 0 { (v.to_bits() as i64).wrapping_sub(previous.to_bits() as i64) } else { n.wrapping_sub(grid_index(*g, previous)) };
        put_varint(out, zigzag(d));
        previous = v;
    }
}

fn read_coordinates(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<f64>, ChunkError> {
    let grids = c.take(n, what)?.to_vec();
    let mut previous = 0.0f64;
    let mut out = Vec::with_capacity(n);
    for g in grids {
        if g > GRIDS {
            return Err(c.corrupt("unknown coordinate grid"));
        }
        let d = unzigzag(c.varint(what)?);
        let v = if g == 0 { f64::from_bits((previous.to_bits() as i64).wrapping_add(d) as u64) } else { grid_value(g, grid_index(g, previous).wrapping_add(d)) };
        out.push(v);
        previous = v;
    }
    Ok(out)
}

/// A nullable float column: presence, then a bitmap of the present values that need all 64
/// bits, then each value as its f32 bits xor the previous f32's (4 bytes) or its f64 bits.
fn put_floats(out: &mut Vec<u8>, values: &[Option<f64>]) {
    put_presence(out, values);
    let present: Vec<f64> = values.iter().flatten().copied().collect();
    let wide: Vec<Option<()>> = present.iter().map(|&v| (f64::from(v as f32).to_bits() != v.to_bits()).then_some(())).collect();
    put_presence(out, &wide);
    let mut previous = 0u32;
    for (v, w) in present.iter().zip(&wide) {
        if w.is_some() {
            out.extend_from_slice(&v.to_bits().to_le_bytes());
        } else {
            let bits = (*v as f32).to_bits();
            out.extend_from_slice(&(bits ^ previous).to_le_bytes());
            previous = bits;
        }
    }
}

fn read_floats(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<Option<f64>>, ChunkError> {
    let present = c.presence(n, what)?;
    let k = present.iter().filter(|&&p| p).count();
    let wide = c.presence(k, what)?;
    let mut previous = 0u32;
    let mut values = Vec::with_capacity(k);
    for w in wide {
        if w {
            let b = c.take(8, what)?;
            values.push(f64::from_bits(u64::from_le_bytes(b.try_into().map_err(|_| c.corrupt(what))?)));
        } else {
            let b = c.take(4, what)?;
            previous ^= u32::from_le_bytes(b.try_into().map_err(|_| c.corrupt(what))?);
            values.push(f64::from(f32::from_bits(previous)));
        }
    }
    Ok(spread(&present, values))
}

fn put_ints(out: &mut Vec<u8>, values: &[Option<i64>]) {
    put_presence(out, values);
    put_deltas(out, values.iter().flatten().copied());
}

fn read_ints(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<Option<i64>>, ChunkError> {
    let present = c.presence(n, what)?;
    let k = present.iter().filter(|&&p| p).count();
    Ok(spread(&present, c.deltas(k, what)?))
}

/// The uncompressed layout of one aircraft's fixes.
pub fn encode_columns(fixes: &[StoredFix]) -> Vec<u8> {
    let mut out = Vec::with_capacity(fixes.len() * 24);
    put_varint(&mut out, fixes.len() as u64);
    put_deltas(&mut out, fixes.iter().map(|f| f.id));
    put_deltas(&mut out, fixes.iter().map(|f| f.time.to_bits() as i64));
    put_coordinates(&mut out, fixes.iter().map(|f| f.lat));
    put_coordinates(&mut out, fixes.iter().map(|f| f.lon));
    put_ints(&mut out, &fixes.iter().map(|f| f.alt_baro_ft).collect::<Vec<_>>());
    put_ints(&mut out, &fixes.iter().map(|f| f.alt_geom_ft).collect::<Vec<_>>());
    put_floats(&mut out, &fixes.iter().map(|f| f.gs_kt).collect::<Vec<_>>());
    put_floats(&mut out, &fixes.iter().map(|f| f.track_deg).collect::<Vec<_>>());
    put_ints(&mut out, &fixes.iter().map(|f| f.vert_rate_fpm).collect::<Vec<_>>());
    put_deltas(&mut out, fixes.iter().map(|f| f.on_ground));
    put_ints(&mut out, &fixes.iter().map(|f| f.source_kind).collect::<Vec<_>>());
    out
}

/// Fixes from the uncompressed layout of chunk `chunk`.
pub fn decode_columns(chunk: i64, data: &[u8]) -> Result<Vec<StoredFix>, ChunkError> {
    let mut c = Cursor { data, at: 0, chunk };
    let n = c.varint("count")? as usize;
    // Each fix takes at least a byte of ids, times, grids and coordinates.
    if n > data.len() {
        return Err(c.corrupt("count larger than the data"));
    }
    let ids = c.deltas(n, "ids")?;
    let times = c.deltas(n, "time")?;
    let lat = read_coordinates(&mut c, n, "lat")?;
    let lon = read_coordinates(&mut c, n, "lon")?;
    let alt_baro = read_ints(&mut c, n, "alt_baro_ft")?;
    let alt_geom = read_ints(&mut c, n, "alt_geom_ft")?;
    let gs = read_floats(&mut c, n, "gs_kt")?;
    let track = read_floats(&mut c, n, "track_deg")?;
    let vert = read_ints(&mut c, n, "vert_rate_fpm")?;
    let ground = c.deltas(n, "on_ground")?;
    let kind = read_ints(&mut c, n, "source_kind")?;
    if c.at != data.len() {
        return Err(c.corrupt("trailing bytes"));
    }
    Ok((0..n)
        .map(|i| StoredFix {
            id: ids[i],
            time: f64::from_bits(times[i] as u64),
            lat: lat[i],
            lon: lon[i],
            alt_baro_ft: alt_baro[i],
            alt_geom_ft: alt_geom[i],
            gs_kt: gs[i],
            track_deg: track[i],
            vert_rate_fpm: vert[i],
            on_ground: ground[i],
            source_kind: kind[i],
        })
        .collect())
}

/// The fixes of a stored chunk (its `id`, `encoding`, `raw_bytes` and `data`).
pub fn decode(chunk: i64, encoding: i64, raw_bytes: i64, data: &[u8]) -> Result<Vec<StoredFix>, ChunkError> {
    decode_columns(chunk, &super::chunks::decompress(chunk, (encoding, ENCODING_V1), raw_bytes, MAX_RAW_BYTES, data)?)
}

/// What one fix compaction step did.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Compacted {
    pub fixes: usize,
    pub chunks: usize,
    pub stored_bytes: usize,
}

fn slice_of(t: f64) -> f64 {
    (t / SLICE_S).floor() * SLICE_S
}

/// Reads the columns of a `fixes` row in the order of [`FIX_COLUMNS`].
pub fn fix_from_row(r: &rusqlite::Row<'_>, at: usize) -> rusqlite::Result<StoredFix> {
    Ok(StoredFix {
        id: r.get(at)?,
        time: r.get(at + 1)?,
        lat: r.get(at + 2)?,
        lon: r.get(at + 3)?,
        alt_baro_ft: r.get(at + 4)?,
        alt_geom_ft: r.get(at + 5)?,
        gs_kt: r.get(at + 6)?,
        track_deg: r.get(at + 7)?,
        vert_rate_fpm: r.get(at + 8)?,
        on_ground: r.get(at + 9)?,
        source_kind: r.get(at + 10)?,
    })
}

/// The columns [`fix_from_row`] reads, for a SELECT.
pub const FIX_COLUMNS: &str = "id, time, lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, source_kind";

/// One bounded step: the oldest fixes by id (at most [`MAX_STEP_ROWS`], up to the first
/// whose minute ends after `cutoff`, and when the limit cuts a minute, up to that minute's
/// start), packed per aircraft and minute; inserts, checks and deletes in one transaction.
/// `Ok(None)`: nothing is old enough.
pub fn compact_step(conn: &mut Connection, cutoff: f64) -> Result<Option<Compacted>, CompactError> {
    use super::periods::{self, FIXES};
    let tx = conn.transaction()?;
    let mark = periods::compacted_up_to(&tx, &FIXES)?;
    let mut run: Vec<(i64, i64, StoredFix)> = Vec::new();
    // The run goes on from one period table into the next (ids rise from table to table),
    // so a step takes as many rows as before periods.
    for period in periods::periods(&tx, &FIXES)? {
        let room = MAX_STEP_ROWS - run.len();
        let mut st = tx.prepare_cached(&format!("SELECT address, address_type, {FIX_COLUMNS} FROM {} WHERE id > ?1 ORDER BY id LIMIT ?2", periods::table(&FIXES, period.seq)))?;
        let mut rows = st.query(params![mark, room as i64])?;
        let (mut read, mut stopped) = (0usize, false);
        while let Some(r) = rows.next()? {
            read += 1;
            let fix = fix_from_row(r, 2)?;
            let start = slice_of(fix.time);
            if cutoff.is_nan() || !start.is_finite() || start + SLICE_S > cutoff {
                stopped = true;
                break;
            }
            run.push((r.get(0)?, r.get(1)?, fix));
        }
        if stopped || read == room {
            break;
        }
    }
    // The limit cut the run inside a minute: leave that minute for the next step (so a
    // minute is one row per aircraft), unless the run is that one minute.
    if run.len() == MAX_STEP_ROWS {
        if let Some(last) = run.last().map(|r| slice_of(r.2.time)) {
            let keep = run.iter().rposition(|r| slice_of(r.2.time) != last).map_or(run.len(), |i| i + 1);
            run.truncate(keep);
        }
    }
    let Some(last) = run.last().map(|r| r.2.id) else { return Ok(None) };
    let mut groups: std::collections::BTreeMap<(i64, i64, i64), Vec<StoredFix>> = Default::default();
    for (address, address_type, fix) in run {
        groups.entry((address, address_type, (slice_of(fix.time) / SLICE_S) as i64)).or_default().push(fix);
    }
    let mut done = Compacted::default();
    for ((address, address_type, _), fixes) in &groups {
        let raw = encode_columns(fixes);
        let data = zstd::bulk::compress(&raw, ZSTD_LEVEL).map_err(CompactError::Compress)?;
        let t_first = fixes.iter().map(|f| f.time).fold(f64::INFINITY, f64::min);
        let t_last = fixes.iter().map(|f| f.time).fold(f64::NEG_INFINITY, f64::max);
        match decode(0, ENCODING_V1, raw.len() as i64, &data) {
            Ok(back) if back.len() == fixes.len() && back.iter().zip(fixes).all(|(a, b)| a.same_bits(b)) => {}
            Ok(_) => return Err(CompactError::RoundTrip { count: fixes.len(), t_start: t_first, detail: "fix values differ".into() }),
            Err(e) => return Err(CompactError::RoundTrip { count: fixes.len(), t_start: t_first, detail: e.to_string() }),
        }
        tx.prepare_cached(
            "INSERT INTO fix_chunks (address, address_type, t_first, t_last, id_first, id_last, count, encoding, raw_bytes, data) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
        )?
        .execute(params![
            address,
            address_type,
            t_first,
            t_last,
            fixes.iter().map(|f| f.id).min(),
            fixes.iter().map(|f| f.id).max(),
            fixes.len() as i64,
            ENCODING_V1,
            raw.len() as i64,
            data
        ])?;
        done.fixes += fixes.len();
        done.chunks += 1;
        done.stored_bytes += data.len();
    }
    // Every row above the mark up to `last` is in the run (ids rise from table to table):
    // moving the mark hides exactly them; the table goes whole once all of it is compacted.
    periods::set_compacted_up_to(&tx, &FIXES, last)?;
    periods::drop_waiting(&tx, &FIXES)?;
    tx.commit()?;
    Ok(Some(done))
}

#[cfg(test)]
mod tests {
    use super::*;
    use trajair_core::cpr::{self, LatLon};

    fn fix(id: i64, time: f64, lat: f64, lon: f64) -> StoredFix {
        StoredFix { id, time, lat, lon, alt_baro_ft: Some(1500), alt_geom_ft: None, gs_kt: Some(f64::from(101.3f32)), track_deg: Some(f64::from(271.9f32)), vert_rate_fpm: Some(-64), on_ground: 0, source_kind: Some(2) }
    }

    /// Positions as the tracker makes them: encoded to CPR and decoded globally (even/odd
    /// pairs) and locally, near KBTP, in the southern hemisphere and across 180 degrees.
    fn tracker_positions() -> Vec<LatLon> {
        let mut out = Vec::new();
        for (lat0, lon0) in [(40.7776, -79.9496), (-33.9461, 151.1772), (64.8, 179.999), (0.01, -0.01), (52.2572, 3.9193)] {
            for k in 0..40 {
                let p = LatLon { lat: lat0 + f64::from(k) * 3e-4, lon: lon0 + f64::from(k) * 4e-4 };
                let (Some(even), Some(odd)) = (cpr::encode(&p, false, false), cpr::encode(&p, true, false)) else { continue };
                let latest = if k % 2 == 0 { even } else { odd };
                let other = if k % 2 == 0 { odd } else { even };
                if let Ok(g) = cpr::global_airborne(&latest, &other) {
                    out.push(g);
                }
                if let Ok(l) = cpr::local(&latest, false, &LatLon { lat: lat0, lon: lon0 }) {
                    out.push(l);
                }
            }
        }
        // UAT / GDL 90 24-bit angles.
        for raw in [0x1cff00u32, 0x1d0012, 0xc73000, 0x800001] {
            let v = f64::from(raw) * (360.0 / 16_777_216.0);
            out.push(LatLon { lat: if v > 90.0 { v - 180.0 } else { v }, lon: if v > 180.0 { v - 360.0 } else { v } });
        }
        out
    }

    #[test]
    fn tracker_positions_are_found_on_their_grid_and_round_trip_exactly() {
        let positions = tracker_positions();
        assert!(positions.len() > 300);
        let fixes: Vec<StoredFix> = positions.iter().enumerate().map(|(i, p)| fix(10 + 3 * i as i64, 1.797e9 + i as f64 * 0.4871, p.lat, p.lon)).collect();
        for p in &positions {
            assert!(find_grid(p.lat, &[0, 0]).is_some() && find_grid(p.lon, &[0, 0]).is_some(), "{p:?} is on no grid");
        }
        let raw = encode_columns(&fixes);
        let back = decode_columns(1, &raw).unwrap();
        assert_eq!(back.len(), fixes.len());
        assert!(back.iter().zip(&fixes).all(|(a, b)| a.same_bits(b)));
        // On the grid a coordinate costs its grid byte and a short varint: far below f64 bits.
        let coords = {
            let mut o = Vec::new();
            put_coordinates(&mut o, fixes.iter().map(|f| f.lat));
            o.len()
        };
        assert!(coords < fixes.len() * 4, "{coords} bytes for {} latitudes", fixes.len());
    }

    #[test]
    fn values_off_every_grid_and_extremes_are_kept_as_bits() {
        let odd = [f64::NAN, -0.0, f64::INFINITY, 40.77760000001, f64::MIN_POSITIVE, -179.99999999, 1e300];
        let mut fixes: Vec<StoredFix> = odd.iter().enumerate().map(|(i, &v)| fix(i as i64, 1.7e9 - i as f64, v, -v)).collect();
        fixes[1].gs_kt = Some(0.1); // not an f32
        fixes[2].gs_kt = None;
        fixes[3].track_deg = Some(f64::NAN);
        fixes[4].alt_baro_ft = Some(i64::MIN);
        fixes[5].vert_rate_fpm = None;
        fixes[6].source_kind = None;
        fixes[6].on_ground = 1;
        let raw = encode_columns(&fixes);
        let back = decode_columns(1, &raw).unwrap();
        assert!(back.iter().zip(&fixes).all(|(a, b)| a.same_bits(b)), "{back:?}");
    }

    #[test]
    fn steps_cut_at_a_minute_keep_every_fix_once_and_never_straddle_a_minute() {
        let mut conn = Connection::open_in_memory().unwrap();
        crate::store::schema::migrate(&mut conn).unwrap();
        // 100 fixes a second of 4 aircraft for 150 s from a minute's start: 6,000 a minute,
        // more than a step takes.
        let t0 = 1_797_000_000.0;
        let positions = tracker_positions();
        {
            let tx = conn.transaction().unwrap();
            for i in 0..15_000u32 {
                let p = &positions[i as usize % positions.len()];
                tx.execute(
                    "INSERT INTO fixes (time, address, address_type, lat, lon, alt_baro_ft, gs_kt, on_ground, source_kind) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, 0, 2)",
                    params![t0 + f64::from(i) / 100.0, 0xa00000 + i % 4, i64::from(i % 4 == 3), p.lat, p.lon, i64::from(i), f64::from(i as f32 * 0.5)],
                )
                .unwrap();
            }
            tx.commit().unwrap();
        }
        // Nothing is old enough before the first minute ends; then minute by minute.
        assert!(compact_step(&mut conn, t0 + 59.0).unwrap().is_none());
        let mut steps = Vec::new();
        while let Some(d) = compact_step(&mut conn, t0 + 120.0).unwrap() {
            steps.push(d.fixes);
        }
        // Minute 0: 4,096 then 1,904 (cut before minute 1); minute 1: 4,096 then 1,904.
        assert_eq!(steps, vec![4096, 1904, 4096, 1904]);
        let count = |sql: &str| conn.query_row(sql, [], |r| r.get::<_, i64>(0)).unwrap();
        assert_eq!(count("SELECT count(*) FROM fixes"), 3_000, "the last 30 s stay rows");
        assert_eq!(count("SELECT sum(count) FROM fix_chunks"), 12_000);
        assert_eq!(count("SELECT count(*) FROM fix_chunks WHERE CAST(t_first / 60 AS INT) != CAST(t_last / 60 AS INT)"), 0);
        assert_eq!(count("SELECT count(DISTINCT address_type) FROM fix_chunks"), 2);
        // Every fix back once, exactly.
        let mut st = conn.prepare("SELECT id, encoding, raw_bytes, data FROM fix_chunks").unwrap();
        let mut altitudes: Vec<i64> = st
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, i64>(2)?, r.get::<_, Vec<u8>>(3)?)))
            .unwrap()
            .flat_map(|c| {
                let (id, e, raw, data) = c.unwrap();
                decode(id, e, raw, &data).unwrap().into_iter().map(|f| f.alt_baro_ft.unwrap())
            })
            .collect();
        altitudes.sort_unstable();
        assert_eq!(altitudes, (0..12_000).collect::<Vec<i64>>());
    }

    #[test]
    fn corrupt_fix_chunks_are_errors_not_panics() {
        let fixes: Vec<StoredFix> = tracker_positions().iter().take(50).enumerate().map(|(i, p)| fix(i as i64, 1.8e9 + i as f64, p.lat, p.lon)).collect();
        let raw = encode_columns(&fixes);
        for cut in 0..raw.len() {
            assert!(decode_columns(1, &raw[..cut]).is_err(), "cut at {cut}");
        }
        for i in 0..raw.len() {
            let mut bad = raw.clone();
            bad[i] ^= 0xff;
            let _ = decode_columns(1, &bad);
        }
        let data = zstd::bulk::compress(&raw, 3).unwrap();
        assert!(matches!(decode(4, ENCODING_V1, raw.len() as i64, &data[..data.len() / 2]), Err(ChunkError::Zstd { chunk: 4, .. })));
        assert!(matches!(decode(4, 9, raw.len() as i64, &data), Err(ChunkError::Encoding { encoding: 9, .. })));
        assert!(decode(4, ENCODING_V1, -3, &data).is_err());
    }
}
