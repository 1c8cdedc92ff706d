//! The compacted tier of the predictions (issue 13): older rows of `predictions` and their
//! scenes' `prediction_scores` packed into table `prediction_chunks` (migration 6), one row
//! per model and [`SLICE_S`] minute of what one step took.
//!
//! Every prediction keeps its metadata exactly (id, t0, address, scene size, model id, seed,
//! sample count, wind, wind status and age), and every score row its columns exactly; the
//! predicted points are kept only for the rows whose t0 second is a multiple of
//! `store.prediction_samples_every_s` (0 or 1: all), as integer metres (the f32 km times
//! 1000, rounded: within 0.5 m of what was stored), each point the difference from the one
//! before along its track. The other rows' points are dropped; a reader says which rows
//! have them (`has_samples`). Points that are not a whole number of finite 5x12x3 f32
//! samples are kept as their bytes, unchanged, whatever the interval.
//!
//! A prediction is compacted only once it is older than the recent tier and than
//! [`SCORED_AFTER_S`]: the live loop scores a scene when its 120 s horizon has been
//! observed, so by then its score row (if any) is written and moves with it.
//!
//! Compaction ([`compact_step`]) takes the oldest predictions by id (at most
//! [`MAX_STEP_ROWS`], cut at a minute's boundary), the score rows of the same model and
//! minutes, and in one transaction inserts the chunks, checks each decodes to what it
//! should, deletes the score rows and moves the predictions' mark past the run (the
//! prediction rows are hidden, not deleted: their period table is dropped whole once
//! compacted, `store::periods`, since deleting them was most of compaction's card wear):
//! a crash leaves every prediction and score exactly once.
use rusqlite::{params, Connection};

use super::chunks::{put_deltas, put_presence, put_varint, spread, unzigzag, zigzag, ChunkError, CompactError, Cursor};

pub const SLICE_S: f64 = 60.0;
/// Predictions one step takes at most (720 bytes of points each).
pub const MAX_STEP_ROWS: usize = 1024;
/// A prediction is at least this old (data time) before it is compacted: past its scoring.
pub const SCORED_AFTER_S: f64 = 300.0;
pub const ENCODING_V1: i64 = 1;
const ZSTD_LEVEL: i32 = 3;
const MAX_RAW_BYTES: usize = 64 << 20;
/// One sample of points as stored in `predictions.points`: 12 points x 3 f32.
const SAMPLE_BYTES: usize = 12 * 3 * 4;

/// How a compacted prediction keeps its points.
#[derive(Clone, Debug, PartialEq)]
pub enum Points {
    /// Dropped by the interval.
    Dropped,
    /// `[sample][12][x, y, z]` in metres (runway frame).
    Metres(Vec<[[i32; 3]; 12]>),
    /// The stored bytes, kept as they were (not a whole number of finite samples).
    Raw(Vec<u8>),
}

/// One prediction as compacted: every column of `predictions` but the model id (the
/// chunk's), the points as [`Points`].
#[derive(Clone, Debug, PartialEq)]
pub struct CompactPrediction {
    pub id: i64,
    pub t0: f64,
    pub address: i64,
    pub scene_agents: i64,
    pub seed: i64,
    pub samples: i64,
    pub wind_x: f64,
    pub wind_y: f64,
    pub wind_status: String,
    pub wind_age_s: Option<f64>,
    pub points: Points,
}

/// One score row (every column of `prediction_scores` but the model id).
#[derive(Clone, Debug, PartialEq)]
pub struct CompactScore {
    pub id: i64,
    pub t0: f64,
    pub seed: i64,
    pub agents: i64,
    pub agents_scored: i64,
    pub ade_km: f64,
    pub fde_km: f64,
}

const STATUSES: [&str; 3] = ["fresh", "stale", "missing"];

/// The points blob as metres, or `None` when it is not whole finite samples in range.
pub fn to_metres(blob: &[u8]) -> Option<Vec<[[i32; 3]; 12]>> {
    if blob.is_empty() || !blob.len().is_multiple_of(SAMPLE_BYTES) {
        return None;
    }
    blob.chunks_exact(SAMPLE_BYTES)
        .map(|s| {
            let mut t = [[0i32; 3]; 12];
            for (i, c) in s.chunks_exact(4).enumerate() {
                let km = f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
                let m = (km * 1000.0).round();
                if !m.is_finite() || m.abs() >= f64::from(i32::MAX) {
                    return None;
                }
                t[i / 3][i % 3] = m as i32;
            }
            Some(t)
        })
        .collect()
}

/// Whether the row of second `t0` keeps its points with interval `every_s` (0: all).
pub fn keeps_samples(t0: f64, every_s: u32) -> bool {
    every_s <= 1 || !t0.is_finite() || (t0.floor() as i64).rem_euclid(i64::from(every_s)) == 0
}

/// A column of times: integer seconds as integer deltas when they all are, else f64 bits.
fn put_times(out: &mut Vec<u8>, values: &[f64]) {
    let whole = values.iter().all(|v| v.fract() == 0.0 && v.abs() < 9e15 && v.to_bits() != (-0.0f64).to_bits());
    out.push(u8::from(whole));
    if whole {
        put_deltas(out, values.iter().map(|&v| v as i64));
    } else {
        put_deltas(out, values.iter().map(|v| v.to_bits() as i64));
    }
}

fn read_times(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<f64>, ChunkError> {
    let mode = c.take(1, what)?[0];
    let raw = c.deltas(n, what)?;
    match mode {
        1 => Ok(raw.into_iter().map(|v| v as f64).collect()),
        0 => Ok(raw.into_iter().map(|v| f64::from_bits(v as u64)).collect()),
        _ => Err(c.corrupt("unknown time mode")),
    }
}

/// f64 values as their bits xor the previous value's (8 bytes; repeats become zeros).
fn put_xor(out: &mut Vec<u8>, values: impl Iterator<Item = f64>) {
    let mut previous = 0u64;
    for v in values {
        out.extend_from_slice(&(v.to_bits() ^ previous).to_le_bytes());
        previous = v.to_bits();
    }
}

fn read_xor(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<f64>, ChunkError> {
    let mut previous = 0u64;
    (0..n)
        .map(|_| {
            let b = c.take(8, what)?;
            previous ^= u64::from_le_bytes(b.try_into().map_err(|_| c.corrupt(what))?);
            Ok(f64::from_bits(previous))
        })
        .collect()
}

fn varints(c: &mut Cursor<'_>, n: usize, what: &'static str) -> Result<Vec<i64>, ChunkError> {
    (0..n).map(|_| c.varint(what).map(unzigzag)).collect()
}

/// The uncompressed layout of one model's predictions and scores.
pub fn encode_columns(predictions: &[CompactPrediction], scores: &[CompactScore]) -> Vec<u8> {
    let mut out = Vec::with_capacity(predictions.len() * 64);
    let p = predictions;
    put_varint(&mut out, p.len() as u64);
    put_deltas(&mut out, p.iter().map(|r| r.id));
    put_times(&mut out, &p.iter().map(|r| r.t0).collect::<Vec<_>>());
    put_deltas(&mut out, p.iter().map(|r| r.address));
    for r in p {
        put_varint(&mut out, zigzag(r.scene_agents));
    }
    put_deltas(&mut out, p.iter().map(|r| r.seed));
    for r in p {
        put_varint(&mut out, zigzag(r.samples));
    }
    put_xor(&mut out, p.iter().map(|r| r.wind_x));
    put_xor(&mut out, p.iter().map(|r| r.wind_y));
    out.extend(p.iter().map(|r| STATUSES.iter().position(|s| *s == r.wind_status).unwrap_or(STATUSES.len()) as u8));
    let ages: Vec<Option<f64>> = p.iter().map(|r| r.wind_age_s).collect();
    put_presence(&mut out, &ages);
    put_xor(&mut out, ages.iter().flatten().copied());
    for r in p {
        match &r.points {
            Points::Dropped => out.push(0),
            Points::Metres(samples) => {
                out.push(1);
                put_varint(&mut out, samples.len() as u64);
                for s in samples {
                    for axis in 0..3 {
                        put_deltas(&mut out, s.iter().map(|pt| i64::from(pt[axis])));
                    }
                }
            }
            Points::Raw(bytes) => {
                out.push(2);
                put_varint(&mut out, bytes.len() as u64);
                out.extend_from_slice(bytes);
            }
        }
    }
    put_varint(&mut out, scores.len() as u64);
    put_deltas(&mut out, scores.iter().map(|s| s.id));
    put_times(&mut out, &scores.iter().map(|s| s.t0).collect::<Vec<_>>());
    put_deltas(&mut out, scores.iter().map(|s| s.seed));
    for s in scores {
        put_varint(&mut out, zigzag(s.agents));
        put_varint(&mut out, zigzag(s.agents_scored));
    }
    put_xor(&mut out, scores.iter().map(|s| s.ade_km));
    put_xor(&mut out, scores.iter().map(|s| s.fde_km));
    out
}

/// Predictions and scores from the uncompressed layout of chunk `chunk`.
pub fn decode_columns(chunk: i64, data: &[u8]) -> Result<(Vec<CompactPrediction>, Vec<CompactScore>), ChunkError> {
    let mut c = Cursor { data, at: 0, chunk };
    let n = c.varint("count")? as usize;
    if n > data.len() {
        return Err(c.corrupt("count larger than the data"));
    }
    let ids = c.deltas(n, "ids")?;
    let t0 = read_times(&mut c, n, "t0")?;
    let address = c.deltas(n, "address")?;
    let agents = varints(&mut c, n, "scene_agents")?;
    let seed = c.deltas(n, "seed")?;
    let samples = varints(&mut c, n, "samples")?;
    let wind_x = read_xor(&mut c, n, "wind_x")?;
    let wind_y = read_xor(&mut c, n, "wind_y")?;
    let status = c.take(n, "wind_status")?.to_vec();
    let present = c.presence(n, "wind_age presence")?;
    let k = present.iter().filter(|&&p| p).count();
    let ages = spread(&present, read_xor(&mut c, k, "wind_age_s")?);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let wind_status = STATUSES.get(usize::from(status[i])).ok_or(c.corrupt("unknown wind status"))?.to_string();
        let mode = c.take(1, "points mode")?[0];
        let points = match mode {
            0 => Points::Dropped,
            1 => {
                let count = c.varint("sample count")? as usize;
                if count > c.data.len() {
                    return Err(c.corrupt("sample count larger than the data"));
                }
                let mut s = Vec::with_capacity(count);
                for _ in 0..count {
                    let mut t = [[0i32; 3]; 12];
                    // Each axis is a run of 12 deltas along the track (see encode_columns).
                    let axes: [Vec<i64>; 3] = [c.deltas(12, "points")?, c.deltas(12, "points")?, c.deltas(12, "points")?];
                    for (point, k) in t.iter_mut().zip(0..) {
                        for (value, axis) in point.iter_mut().zip(&axes) {
                            *value = i32::try_from(axis[k]).map_err(|_| c.corrupt("point out of range"))?;
                        }
                    }
                    s.push(t);
                }
                Points::Metres(s)
            }
            2 => {
                let len = c.varint("points length")? as usize;
                Points::Raw(c.take(len, "points bytes")?.to_vec())
            }
            _ => return Err(c.corrupt("unknown points mode")),
        };
        out.push(CompactPrediction {
            id: ids[i],
            t0: t0[i],
            address: address[i],
            scene_agents: agents[i],
            seed: seed[i],
            samples: samples[i],
            wind_x: wind_x[i],
            wind_y: wind_y[i],
            wind_status,
            wind_age_s: ages[i],
            points,
        });
    }
    let m = c.varint("score count")? as usize;
    if m > data.len() {
        return Err(c.corrupt("score count larger than the data"));
    }
    let sid = c.deltas(m, "score ids")?;
    let st0 = read_times(&mut c, m, "score t0")?;
    let sseed = c.deltas(m, "score seed")?;
    let mut counts = Vec::with_capacity(m);
    for _ in 0..m {
        counts.push((unzigzag(c.varint("agents")?), unzigzag(c.varint("agents_scored")?)));
    }
    let ade = read_xor(&mut c, m, "ade_km")?;
    let fde = read_xor(&mut c, m, "fde_km")?;
    if c.at != data.len() {
        return Err(c.corrupt("trailing bytes"));
    }
    let scores = (0..m).map(|i| CompactScore { id: sid[i], t0: st0[i], seed: sseed[i], agents: counts[i].0, agents_scored: counts[i].1, ade_km: ade[i], fde_km: fde[i] }).collect();
    Ok((out, scores))
}

/// The predictions and scores of a stored chunk.
pub fn decode(chunk: i64, encoding: i64, raw_bytes: i64, data: &[u8]) -> Result<(Vec<CompactPrediction>, Vec<CompactScore>), ChunkError> {
    decode_columns(chunk, &super::chunks::decompress(chunk, (encoding, ENCODING_V1), raw_bytes, MAX_RAW_BYTES, data)?)
}

/// What one prediction compaction step did.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct Compacted {
    pub predictions: usize,
    pub with_samples: usize,
    pub scores: usize,
    pub chunks: usize,
    pub stored_bytes: usize,
}

fn slice_of(t: f64) -> f64 {
    (t / SLICE_S).floor() * SLICE_S
}

/// Bits-exact equality of what compaction must keep (points compared as kept).
fn same_bits(a: &CompactPrediction, b: &CompactPrediction) -> bool {
    let o = |v: Option<f64>| v.map(f64::to_bits);
    a.id == b.id
        && a.t0.to_bits() == b.t0.to_bits()
        && a.address == b.address
        && a.scene_agents == b.scene_agents
        && a.seed == b.seed
        && a.samples == b.samples
        && a.wind_x.to_bits() == b.wind_x.to_bits()
        && a.wind_y.to_bits() == b.wind_y.to_bits()
        && a.wind_status == b.wind_status
        && o(a.wind_age_s) == o(b.wind_age_s)
        && a.points == b.points
}

fn same_score(a: &CompactScore, b: &CompactScore) -> bool {
    a.id == b.id && a.t0.to_bits() == b.t0.to_bits() && a.seed == b.seed && a.agents == b.agents && a.agents_scored == b.agents_scored && a.ade_km.to_bits() == b.ade_km.to_bits() && a.fde_km.to_bits() == b.fde_km.to_bits()
}

/// One bounded step (see the module documentation); `every_s` is
/// `store.prediction_samples_every_s`. `Ok(None)`: nothing is old enough.
pub fn compact_step(conn: &mut Connection, cutoff: f64, every_s: u32) -> Result<Option<Compacted>, CompactError> {
    use super::periods::{self, PREDICTIONS};
    let tx = conn.transaction()?;
    let mark = periods::compacted_up_to(&tx, &PREDICTIONS)?;
    let mut run: Vec<(String, CompactPrediction)> = Vec::new();
    // The run goes on from one period table into the next (ids rise from table to table),
    // so a step takes as many rows as before periods.
    for period in periods::periods(&tx, &PREDICTIONS)? {
        let room = MAX_STEP_ROWS - run.len();
        let mut st = tx.prepare_cached(&format!(
            "SELECT id, t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points FROM {} WHERE id > ?1 ORDER BY id LIMIT ?2",
            periods::table(&PREDICTIONS, period.seq)
        ))?;
        let mut rows = st.query(params![mark, room as i64])?;
        let (mut read, mut stopped) = (0usize, false);
        while let Some(r) = rows.next()? {
            read += 1;
            let t0: f64 = r.get(1)?;
            let start = slice_of(t0);
            if cutoff.is_nan() || !start.is_finite() || start + SLICE_S > cutoff {
                stopped = true;
                break;
            }
            let blob: Vec<u8> = r.get(11)?;
            let points = match to_metres(&blob) {
                Some(_) if !keeps_samples(t0, every_s) => Points::Dropped,
                Some(m) => Points::Metres(m),
                None => Points::Raw(blob),
            };
            let p = CompactPrediction {
                id: r.get(0)?,
                t0,
                address: r.get(2)?,
                scene_agents: r.get(3)?,
                seed: r.get(5)?,
                samples: r.get(6)?,
                wind_x: r.get(7)?,
                wind_y: r.get(8)?,
                wind_status: r.get(9)?,
                wind_age_s: r.get(10)?,
                points,
            };
            run.push((r.get(4)?, p));
        }
        if stopped || read == room {
            break;
        }
    }
    if run.len() == MAX_STEP_ROWS {
        if let Some(last) = run.last().map(|r| slice_of(r.1.t0)) {
            let keep = run.iter().rposition(|r| slice_of(r.1.t0) != last).map_or(run.len(), |i| i + 1);
            run.truncate(keep);
        }
    }
    let Some(last) = run.last().map(|r| r.1.id) else { return Ok(None) };
    let mut groups: std::collections::BTreeMap<(String, i64), Vec<CompactPrediction>> = Default::default();
    for (model, p) in run {
        if !STATUSES.contains(&p.wind_status.as_str()) {
            return Err(CompactError::RoundTrip { count: 1, t_start: p.t0, detail: format!("prediction {} has wind status {:?}", p.id, p.wind_status) });
        }
        groups.entry((model, (slice_of(p.t0) / SLICE_S) as i64)).or_default().push(p);
    }
    let mut done = Compacted::default();
    for ((model, slice), predictions) in &groups {
        let start = *slice as f64 * SLICE_S;
        let scores: Vec<CompactScore> = {
            let mut st = tx.prepare_cached("SELECT id, t0, seed, agents, agents_scored, ade_km, fde_km FROM prediction_scores WHERE model_id = ?1 AND t0 >= ?2 AND t0 < ?3 ORDER BY id")?;
            let rows = st.query_map(params![model, start, start + SLICE_S], |r| {
                Ok(CompactScore { id: r.get(0)?, t0: r.get(1)?, seed: r.get(2)?, agents: r.get(3)?, agents_scored: r.get(4)?, ade_km: r.get(5)?, fde_km: r.get(6)? })
            })?;
            rows.collect::<rusqlite::Result<_>>()?
        };
        let raw = encode_columns(predictions, &scores);
        let data = zstd::bulk::compress(&raw, ZSTD_LEVEL).map_err(CompactError::Compress)?;
        let t_first = predictions.iter().map(|p| p.t0).fold(f64::INFINITY, f64::min);
        let t_last = predictions.iter().map(|p| p.t0).fold(f64::NEG_INFINITY, f64::max);
        match decode(0, ENCODING_V1, raw.len() as i64, &data) {
            Ok((p, s)) if p.len() == predictions.len() && p.iter().zip(predictions).all(|(a, b)| same_bits(a, b)) && s.len() == scores.len() && s.iter().zip(&scores).all(|(a, b)| same_score(a, b)) => {}
            Ok(_) => return Err(CompactError::RoundTrip { count: predictions.len(), t_start: t_first, detail: "prediction values differ".into() }),
            Err(e) => return Err(CompactError::RoundTrip { count: predictions.len(), t_start: t_first, detail: e.to_string() }),
        }
        let mut addresses: Vec<u32> = predictions.iter().map(|p| p.address as u32).collect();
        addresses.sort_unstable();
        addresses.dedup();
        let set: Vec<u8> = addresses.iter().flat_map(|a| a.to_be_bytes()).collect();
        tx.prepare_cached(
            "INSERT INTO prediction_chunks (model_id, t_first, t_last, id_first, id_last, count, scores, addresses, encoding, raw_bytes, data) \
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
        )?
        .execute(params![
            model,
            t_first,
            t_last,
            predictions.iter().map(|p| p.id).min(),
            predictions.iter().map(|p| p.id).max(),
            predictions.len() as i64,
            scores.len() as i64,
            set,
            ENCODING_V1,
            raw.len() as i64,
            data
        ])?;
        let mut delete = tx.prepare_cached("DELETE FROM prediction_scores WHERE id = ?1")?;
        for s in &scores {
            delete.execute([s.id])?;
        }
        done.predictions += predictions.len();
        done.with_samples += predictions.iter().filter(|p| p.points != Points::Dropped).count();
        done.scores += scores.len();
        done.chunks += 1;
        done.stored_bytes += data.len() + set.len();
    }
    // Every row above the mark up to `last` is in the run (ids rise from table to table):
    // moving the mark hides exactly them; the table goes whole once all of it is compacted
    // (`store::periods`). The scores were deleted above (a small row a second).
    periods::set_compacted_up_to(&tx, &PREDICTIONS, last)?;
    periods::drop_waiting(&tx, &PREDICTIONS)?;
    tx.commit()?;
    Ok(Some(done))
}

/// Whether a chunk's address set (4 bytes each, big-endian, sorted) holds `address`; a set
/// of the wrong length answers yes (the chunk is read and matched row by row).
pub fn set_contains(set: &[u8], address: u32) -> bool {
    if !set.len().is_multiple_of(4) {
        return true;
    }
    set.chunks_exact(4).map(|c| u32::from_be_bytes([c[0], c[1], c[2], c[3]])).collect::<Vec<_>>().binary_search(&address).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(seed: u32) -> Vec<u8> {
        let mut out = Vec::new();
        for s in 0..5u32 {
            for k in 0..12u32 {
                for axis in 0..3u32 {
                    let v = (seed as f32) * 0.01 + (s as f32) * 0.137 + (k as f32) * 0.211 * (axis as f32 + 1.0) - 3.3;
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        out
    }

    fn prediction(id: i64, t0: f64, points: Points) -> CompactPrediction {
        CompactPrediction { id, t0, address: 0xa1279f, scene_agents: 2, seed: 77 + t0 as i64, samples: 5, wind_x: -3.25, wind_y: 1.5, wind_status: "fresh".into(), wind_age_s: Some(120.0 + t0 * 1e-9), points }
    }

    #[test]
    fn metres_are_within_half_a_metre_and_odd_blobs_are_refused() {
        let b = blob(3);
        let m = to_metres(&b).unwrap();
        assert_eq!(m.len(), 5);
        for (s, sample) in m.iter().enumerate() {
            for (k, p) in sample.iter().enumerate() {
                for (axis, m) in p.iter().enumerate() {
                    let at = ((s * 12 + k) * 3 + axis) * 4;
                    let km = f64::from(f32::from_le_bytes(b[at..at + 4].try_into().unwrap()));
                    assert!((f64::from(*m) / 1000.0 - km).abs() <= 0.0005 + 1e-12);
                }
            }
        }
        assert!(to_metres(&b[..100]).is_none());
        assert!(to_metres(&[]).is_none());
        let mut nan = b.clone();
        nan[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(to_metres(&nan).is_none());
        let mut far = b;
        far[0..4].copy_from_slice(&1e9f32.to_le_bytes());
        assert!(to_metres(&far).is_none());
    }

    #[test]
    fn the_interval_keeps_every_nth_second() {
        let kept: Vec<i64> = (1_797_000_000..1_797_000_030).filter(|&t| keeps_samples(t as f64, 10)).collect();
        assert_eq!(kept, vec![1_797_000_000, 1_797_000_010, 1_797_000_020]);
        assert!((0..30).all(|t| keeps_samples(f64::from(t), 0) && keeps_samples(f64::from(t), 1)));
        assert!(keeps_samples(f64::NAN, 10));
    }

    #[test]
    fn predictions_and_scores_round_trip_with_their_points_as_kept() {
        let p: Vec<CompactPrediction> = (0..40)
            .map(|i| {
                let t0 = 1_797_000_000.0 + f64::from(i / 2);
                let points = match i % 5 {
                    0 => Points::Metres(to_metres(&blob(i as u32)).unwrap()),
                    1 => Points::Raw(vec![1, 2, 3]),
                    _ => Points::Dropped,
                };
                let mut r = prediction(i64::from(i) * 2 + 5, t0, points);
                if i == 7 {
                    r.wind_age_s = None;
                    r.wind_status = "missing".into();
                    r.t0 = 1_797_000_003.25;
                }
                r
            })
            .collect();
        let s = vec![
            CompactScore { id: 3, t0: 1_797_000_001.0, seed: -5, agents: 2, agents_scored: 1, ade_km: 0.123456789, fde_km: f64::NAN },
            CompactScore { id: 9, t0: 1_797_000_002.0, seed: i64::MAX, agents: 1, agents_scored: 1, ade_km: 0.0, fde_km: -0.0 },
        ];
        let raw = encode_columns(&p, &s);
        let (back, scores) = decode_columns(1, &raw).unwrap();
        assert!(back.iter().zip(&p).all(|(a, b)| same_bits(a, b)) && back.len() == p.len());
        assert!(scores.iter().zip(&s).all(|(a, b)| same_score(a, b)) && scores.len() == 2);
        for cut in 0..raw.len() {
            assert!(decode_columns(1, &raw[..cut]).is_err(), "cut at {cut}");
        }
        for i in 0..raw.len().min(400) {
            let mut bad = raw.clone();
            bad[i] ^= 0x5a;
            let _ = decode_columns(1, &bad);
        }
    }

    /// Predictions of 5 aircraft a second for `seconds` from `t0`, and a score a second, as
    /// the writer stores them.
    fn stored(seconds: u32) -> Connection {
        use crate::records::{PredictionRow, ScoreRow, WindStatus};
        let mut conn = Connection::open_in_memory().unwrap();
        crate::store::schema::migrate(&mut conn).unwrap();
        let t0 = 1_797_000_000.0;
        let decoded = crate::store::predictions::decode_points(&blob(1)).unwrap();
        let mut rows = Vec::new();
        let mut scores = Vec::new();
        for s in 0..seconds {
            let t = t0 + f64::from(s);
            for a in 0..5u32 {
                rows.push(PredictionRow { t0: t, address: 0xa00000 + a, scene_agents: 5, model_id: "m".into(), seed: u64::from(s), samples: 5, wind: [1.0, 2.0], wind_status: WindStatus::Stale, wind_age_s: Some(3600.5), points: decoded.clone() });
            }
            scores.push(ScoreRow { t0: t, model_id: "m".into(), seed: u64::from(s), agents: 5, agents_scored: 4, ade_km: 0.25, fde_km: 0.5 });
        }
        let tx = conn.transaction().unwrap();
        crate::store::predictions::insert(&tx, &rows, &scores).unwrap();
        tx.commit().unwrap();
        conn
    }

    #[test]
    fn a_step_keeps_every_nth_seconds_points_moves_the_scores_and_stops_at_the_cutoff() {
        for (every, kept) in [(10u32, 5 * 18), (0, 5 * 180), (1, 5 * 180), (7, 5 * 26)] {
            let mut conn = stored(180);
            let mut done = Compacted::default();
            while let Some(d) = compact_step(&mut conn, f64::INFINITY, every).unwrap() {
                done.predictions += d.predictions;
                done.with_samples += d.with_samples;
                done.scores += d.scores;
                done.chunks += d.chunks;
            }
            assert_eq!((done.predictions, done.with_samples, done.scores), (900, kept, 180), "every {every}");
            assert_eq!(done.chunks, 3, "a chunk per model and minute");
            let left: i64 = conn.query_row("SELECT (SELECT count(*) FROM predictions) + (SELECT count(*) FROM prediction_scores)", [], |r| r.get(0)).unwrap();
            assert_eq!(left, 0);
        }
        // Only whole minutes before the cutoff go.
        let mut conn = stored(180);
        let d = compact_step(&mut conn, 1_797_000_000.0 + 130.0, 10).unwrap().unwrap();
        let first_minute_end = (1_797_000_000.0f64 / 60.0).floor() * 60.0 + 60.0;
        let in_first_two = (0..180).filter(|s| 1_797_000_000.0 + f64::from(*s) < first_minute_end + 60.0).count();
        assert_eq!(d.predictions, 5 * in_first_two);
        assert!(compact_step(&mut conn, 1_797_000_000.0 + 130.0, 10).unwrap().is_none());
    }

    #[test]
    fn address_sets_answer_membership() {
        let set: Vec<u8> = [5u32, 0xa1279f, 0x1a1279f].iter().flat_map(|a| a.to_be_bytes()).collect();
        assert!(set_contains(&set, 0xa1279f) && set_contains(&set, 0x1a1279f) && !set_contains(&set, 0xa1279e));
        assert!(set_contains(&[1, 2, 3], 9));
    }
}
