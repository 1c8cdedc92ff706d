//! Read-only queries of a recorder database, for the offline tools (`trajaird eval --db`,
//! `trajaird export`): every SQL statement of the daemon lives in `store`, reads included.
use std::collections::BTreeMap;
use std::path::Path;

use rusqlite::{Connection, OpenFlags};

use crate::records::FixRow;

/// Why a database could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("opening {path} read-only: {source}")]
    Open { path: String, source: rusqlite::Error },
    #[error("{path}: not a trajaird recorder database (schema version 0)")]
    NotRecorder { path: String },
    #[error("{path}: schema version {found} has no {what} (trajaird run writes them from version {needed})")]
    Version { path: String, found: u32, needed: u32, what: &'static str },
    #[error("{path}: {source}")]
    Query { path: String, source: rusqlite::Error },
    #[error("{path}: a stored site cannot be read: {message}")]
    Site { path: String, message: String },
    #[error("{path}: a stored alert_levels event cannot be read: {message}")]
    AlertLevels { path: String, message: String },
    #[error("{path}: fix_chunks: {source}")]
    FixChunk { path: String, source: super::chunks::ChunkError },
    #[error("{path}: prediction_chunks: {source}")]
    PredictionChunk { path: String, source: super::chunks::ChunkError },
}

/// A recorder database opened read-only, its schema version checked (`needed` or later).
pub struct Reader {
    conn: Connection,
    path: String,
}

/// Live scores by scene: (t0, seed) -> (ADE, FDE) km.
pub type StoredScores = std::collections::HashMap<(i64, u64), (f64, f64)>;

/// One stored prediction row, points as stored (f32 BLOB, see `store::predictions`).
pub struct StoredPrediction {
    pub t0: f64,
    pub address: u32,
    pub seed: u64,
    pub samples: usize,
    pub wind: [f64; 2],
    pub points: StoredPoints,
}

/// A stored prediction's points, by tier.
#[derive(Clone, Debug, PartialEq)]
pub enum StoredPoints {
    /// The recent tier's `predictions.points`: f32 blob, as the live loop wrote it.
    Row(Vec<u8>),
    /// Compacted (`store::prediction_chunks`): integer metres, dropped by the interval, or
    /// the bytes kept as they were.
    Compacted(super::prediction_chunks::Points),
}

impl Reader {
    /// `what`: what the caller reads that version `needed` introduced ("predictions").
    pub fn open(path: &Path, needed: u32, what: &'static str) -> Result<Reader, ReadError> {
        let name = path.display().to_string();
        let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(|source| ReadError::Open { path: name.clone(), source })?;
        let found: u32 = conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .map_err(|source| ReadError::Query { path: name.clone(), source })?;
        if found == 0 {
            return Err(ReadError::NotRecorder { path: name });
        }
        if found < needed {
            return Err(ReadError::Version { path: name, found, needed, what });
        }
        Ok(Reader { conn, path: name })
    }

    pub(super) fn prepare(&self, sql: &str) -> Result<rusqlite::Statement<'_>, ReadError> {
        self.q(self.conn.prepare(sql))
    }

    /// The database's schema version (`PRAGMA user_version`).
    pub fn version(&self) -> Result<u32, ReadError> {
        self.q(self.conn.pragma_query_value(None, "user_version", |r| r.get(0)))
    }

    /// A read transaction: the statements run while it lives see one state of the database,
    /// so a compaction step that commits meanwhile (moving rows into chunks) cannot make a
    /// reader of both tiers see a row twice or not at all. Dropping it ends it.
    pub(super) fn snapshot(&self) -> Result<rusqlite::Transaction<'_>, ReadError> {
        self.q(self.conn.unchecked_transaction())
    }

    /// The first and last id of the tier's rows that may have a time in `[from, to)`; (1, 0),
    /// an empty id range, when there are none. From the spans (`store::periods`) since
    /// schema 9, before it from the table's time index. The recent tier's tables are views
    /// over period tables read in id order: bounding the ids keeps a query of an hour from
    /// reading every period's rows.
    pub(super) fn id_range(&self, tier: &super::periods::Tier, from: f64, to: f64) -> Result<(i64, i64), ReadError> {
        let (first, last): (Option<i64>, Option<i64>) = if self.version()? >= super::periods::SPANS_VERSION {
            self.q(self.conn.prepare_cached(super::periods::ID_RANGE_SQL).and_then(|mut st| st.query_row(rusqlite::params![tier.code, from, to], |r| Ok((r.get(0)?, r.get(1)?)))))?
        } else {
            let sql = format!("SELECT min(id), max(id) FROM {} WHERE {t} >= ?1 AND {t} < ?2", tier.name, t = tier.time_column);
            self.q(self.conn.prepare(&sql).and_then(|mut st| st.query_row(rusqlite::params![from, to], |r| Ok((r.get(0)?, r.get(1)?)))))?
        };
        Ok((first.unwrap_or(1), last.unwrap_or(0)))
    }

    pub(super) fn query_error(&self, source: rusqlite::Error) -> ReadError {
        ReadError::Query { path: self.path.clone(), source }
    }

    fn q<T>(&self, r: rusqlite::Result<T>) -> Result<T, ReadError> {
        r.map_err(|source| ReadError::Query { path: self.path.clone(), source })
    }

    fn fixes_where(&self, sql: &str, params: impl rusqlite::Params) -> Result<Vec<(i64, FixRow)>, ReadError> {
        let mut st = self.q(self.conn.prepare(sql))?;
        let rows = self.q(st.query_map(params, |r| {
            Ok((
                r.get(11)?,
                FixRow {
                    time: r.get(0)?,
                    address: r.get::<_, i64>(1)? as u32 & 0xFF_FFFF,
                    non_icao: r.get::<_, i64>(2)? != 0,
                    lat: r.get(3)?,
                    lon: r.get(4)?,
                    alt_baro_ft: r.get(5)?,
                    alt_geom_ft: r.get(6)?,
                    gs_kt: r.get(7)?,
                    track_deg: r.get(8)?,
                    vert_rate_fpm: r.get(9)?,
                    on_ground: r.get::<_, i64>(10)? != 0,
                    source_kind: None,
                },
            ))
        }))?;
        self.q(rows.collect())
    }

    /// The compacted fixes (issue 13, `store::fix_chunks`) of `[from, to)`, with their ids;
    /// none before schema version 6.
    fn compacted_fixes(&self, from: f64, to: f64) -> Result<Vec<(i64, FixRow)>, ReadError> {
        if self.version()? < 6 {
            return Ok(Vec::new());
        }
        let mut st = self.q(self.conn.prepare(
            "SELECT id, address, address_type, encoding, raw_bytes, data FROM fix_chunks WHERE t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1 ORDER BY id_first",
        ))?;
        let mut rows = self.q(st.query(rusqlite::params![from, to, super::fix_chunks::SLICE_S]))?;
        let mut out = Vec::new();
        while let Some(r) = self.q(rows.next())? {
            let chunk: i64 = self.q(r.get(0))?;
            let (address, address_type): (i64, i64) = (self.q(r.get(1))?, self.q(r.get(2))?);
            let bad = |source| ReadError::FixChunk { path: self.path.clone(), source };
            let data: Vec<u8> = self.q(r.get(5))?;
            let fixes = super::fix_chunks::decode(chunk, self.q(r.get(3))?, self.q(r.get(4))?, &data).map_err(bad)?;
            for f in fixes.into_iter().filter(|f| f.time >= from && f.time < to) {
                let int = |v: Option<i64>| v.map(i32::try_from).transpose().map_err(|_| bad(super::chunks::ChunkError::Corrupt { chunk, what: "an integer out of range" }));
                out.push((
                    f.id,
                    FixRow {
                        time: f.time,
                        address: address as u32 & 0xFF_FFFF,
                        non_icao: address_type != 0,
                        lat: f.lat,
                        lon: f.lon,
                        alt_baro_ft: int(f.alt_baro_ft)?,
                        alt_geom_ft: int(f.alt_geom_ft)?,
                        gs_kt: f.gs_kt,
                        track_deg: f.track_deg,
                        vert_rate_fpm: int(f.vert_rate_fpm)?,
                        on_ground: f.on_ground != 0,
                        source_kind: None,
                    },
                ));
            }
        }
        Ok(out)
    }

    /// Every fix of both tiers, in the order stored (the order the live loop saw them).
    pub fn fixes(&self) -> Result<Vec<FixRow>, ReadError> {
        let _snapshot = self.snapshot()?;
        let mut all = self.fixes_where(
            "SELECT time, address, address_type, lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, id FROM fixes ORDER BY id",
            [],
        )?;
        all.extend(self.compacted_fixes(f64::NEG_INFINITY, f64::INFINITY)?);
        all.sort_by_key(|f| f.0);
        Ok(all.into_iter().map(|f| f.1).collect())
    }

    /// The fixes of `[from, to)` in both tiers, in time order (then stored order).
    pub fn fixes_between(&self, from: f64, to: f64) -> Result<Vec<FixRow>, ReadError> {
        let _snapshot = self.snapshot()?;
        let (first, last) = self.id_range(&super::periods::FIXES, from, to)?;
        let mut all = self.fixes_where(
            "SELECT time, address, address_type, lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, id FROM fixes WHERE id >= ?3 AND id <= ?4 AND time >= ?1 AND time < ?2 ORDER BY time, id",
            rusqlite::params![from, to, first, last],
        )?;
        all.extend(self.compacted_fixes(from, to)?);
        all.sort_by(|a, b| a.1.time.total_cmp(&b.1.time).then(a.0.cmp(&b.0)));
        Ok(all.into_iter().map(|f| f.1).collect())
    }

    /// The first and last time a fix of `[from, to)` can have, in either tier (`None`: no
    /// fix there): bounds for reading a long range a day at a time. From the spans and the
    /// chunks' time columns, so it may be wider than the fixes themselves, never narrower.
    pub fn fix_time_extent(&self, from: f64, to: f64) -> Result<Option<(f64, f64)>, ReadError> {
        let pair = |sql: &str, params: &[&dyn rusqlite::ToSql]| -> Result<(Option<f64>, Option<f64>), ReadError> {
            self.q(self.conn.prepare(sql).and_then(|mut st| st.query_row(params, |r| Ok((r.get(0)?, r.get(1)?)))))
        };
        let rows = if self.version()? >= super::periods::SPANS_VERSION {
            pair(
                "SELECT min(max(t_min, ?2)), max(min(t_max, ?3)) FROM tier_spans WHERE tier = ?1 AND t_max >= ?2 AND t_min < ?3",
                &[&super::periods::FIXES.code, &from, &to],
            )?
        } else {
            pair("SELECT min(time), max(time) FROM fixes WHERE time >= ?1 AND time < ?2", &[&from, &to])?
        };
        let chunks = if self.version()? >= 6 {
            pair(
                "SELECT max(min(t_first), ?1), min(max(t_last), ?2) FROM fix_chunks WHERE t_first >= ?1 - ?3 AND t_first < ?2 AND t_last >= ?1",
                &[&from, &to, &super::fix_chunks::SLICE_S],
            )?
        } else {
            (None, None)
        };
        let lo = [rows.0, chunks.0].into_iter().flatten().reduce(f64::min);
        let hi = [rows.1, chunks.1].into_iter().flatten().reduce(f64::max);
        Ok(lo.zip(hi))
    }

    /// Callsigns by address, in time order, of the identity reports before `to`.
    pub fn callsigns_before(&self, to: f64) -> Result<BTreeMap<u32, Vec<(f64, String)>>, ReadError> {
        let mut st = self.q(self.conn.prepare("SELECT time, address, callsign FROM identities WHERE time < ?1 AND callsign IS NOT NULL ORDER BY time"))?;
        let rows = self.q(st.query_map([to], |r| Ok((r.get::<_, f64>(0)?, r.get::<_, i64>(1)? as u32 & 0xFF_FFFF, r.get::<_, String>(2)?))))?;
        let mut out: BTreeMap<u32, Vec<(f64, String)>> = BTreeMap::new();
        for row in rows {
            let (t, a, cs) = self.q(row)?;
            out.entry(a).or_default().push((t, cs.trim().to_string()));
        }
        Ok(out)
    }

    /// Every stored METAR: (fetch time, observation time, raw report), by fetch time.
    pub fn metar_reports(&self) -> Result<Vec<(f64, Option<f64>, String)>, ReadError> {
        let mut st = self.q(self.conn.prepare("SELECT fetch_time, obs_time, raw FROM metar ORDER BY fetch_time"))?;
        let rows = self.q(st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))))?;
        self.q(rows.collect())
    }

    /// The models that stored predictions.
    pub fn prediction_models(&self) -> Result<Vec<String>, ReadError> {
        let union = if self.version()? >= 6 { " UNION SELECT DISTINCT model_id FROM prediction_chunks" } else { "" };
        let mut st = self.q(self.conn.prepare(&format!("SELECT DISTINCT model_id FROM predictions{union}")))?;
        let rows = self.q(st.query_map([], |r| r.get::<_, String>(0)))?;
        self.q(rows.collect())
    }

    /// The predictions `model_id` stored, in both tiers, in the order stored, and its live
    /// scores, (t0, seed) -> (ADE, FDE), in both tiers: one snapshot, and the prediction
    /// chunks (which hold both) decoded once.
    pub fn predictions_and_scores(&self, model_id: &str) -> Result<(Vec<StoredPrediction>, StoredScores), ReadError> {
        let _snapshot = self.snapshot()?;
        let mut st = self.q(self.conn.prepare("SELECT id, t0, address, seed, samples, wind_x, wind_y, points FROM predictions WHERE model_id = ?1 ORDER BY id"))?;
        let rows = self.q(st.query_map([model_id], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                StoredPrediction {
                    t0: r.get(1)?,
                    address: r.get::<_, i64>(2)? as u32,
                    seed: r.get::<_, i64>(3)? as u64,
                    samples: r.get::<_, i64>(4)? as usize,
                    wind: [r.get(5)?, r.get(6)?],
                    points: StoredPoints::Row(r.get(7)?),
                },
            ))
        }))?;
        let mut all: Vec<(i64, StoredPrediction)> = self.q(rows.collect())?;
        let mut st = self.q(self.conn.prepare("SELECT t0, seed, ade_km, fde_km FROM prediction_scores WHERE model_id = ?1"))?;
        let rows = self.q(st.query_map([model_id], |r| Ok(((r.get::<_, f64>(0)? as i64, r.get::<_, i64>(1)? as u64), (r.get(2)?, r.get(3)?)))))?;
        let mut scores: StoredScores = self.q(rows.collect())?;
        let (compacted, compacted_scores) = self.compacted_predictions(model_id)?;
        all.extend(compacted.into_iter().map(|p| {
            (
                p.id,
                StoredPrediction {
                    t0: p.t0,
                    address: p.address as u32,
                    seed: p.seed as u64,
                    samples: p.samples as usize,
                    wind: [p.wind_x, p.wind_y],
                    points: StoredPoints::Compacted(p.points),
                },
            )
        }));
        all.sort_by_key(|p| p.0);
        scores.extend(compacted_scores.into_iter().map(|s| ((s.t0 as i64, s.seed as u64), (s.ade_km, s.fde_km))));
        Ok((all.into_iter().map(|p| p.1).collect(), scores))
    }

    /// Every compacted prediction and score of `model_id` (none before schema version 6).
    fn compacted_predictions(&self, model_id: &str) -> Result<(Vec<super::prediction_chunks::CompactPrediction>, Vec<super::prediction_chunks::CompactScore>), ReadError> {
        if self.version()? < 6 {
            return Ok((Vec::new(), Vec::new()));
        }
        let mut st = self.q(self.conn.prepare("SELECT id, encoding, raw_bytes, data FROM prediction_chunks WHERE model_id = ?1 ORDER BY id_first"))?;
        let mut rows = self.q(st.query([model_id]))?;
        let (mut predictions, mut scores) = (Vec::new(), Vec::new());
        while let Some(r) = self.q(rows.next())? {
            let chunk: i64 = self.q(r.get(0))?;
            let data: Vec<u8> = self.q(r.get(3))?;
            let (p, s) = super::prediction_chunks::decode(chunk, self.q(r.get(1))?, self.q(r.get(2))?, &data)
                .map_err(|source| ReadError::PredictionChunk { path: self.path.clone(), source })?;
            predictions.extend(p);
            scores.extend(s);
        }
        Ok((predictions, scores))
    }

    /// The sites the daemon ran with: (since, description), oldest first; none before
    /// schema version 3 (those databases were all recorded at KBTP).
    pub fn sites(&self) -> Result<Vec<(f64, crate::site::SiteDescription)>, ReadError> {
        let version: u32 = self.q(self.conn.pragma_query_value(None, "user_version", |r| r.get(0)))?;
        if version < 3 {
            return Ok(Vec::new());
        }
        self.timed_json("SELECT since, description FROM sites ORDER BY id", |path, message| ReadError::Site { path, message })
    }

    /// Rows of (time, JSON text) from `sql`, the JSON parsed; a text that does not parse is
    /// the error `bad` makes of the path and serde's message.
    fn timed_json<T: serde::de::DeserializeOwned>(&self, sql: &str, bad: impl Fn(String, String) -> ReadError) -> Result<Vec<(f64, T)>, ReadError> {
        let mut st = self.q(self.conn.prepare(sql))?;
        let rows = self.q(st.query_map([], |r| Ok((r.get::<_, f64>(0)?, r.get::<_, String>(1)?))))?;
        let mut out = Vec::new();
        for row in rows {
            let (time, text) = self.q(row)?;
            let value = serde_json::from_str(&text).map_err(|e| bad(self.path.clone(), e.to_string()))?;
            out.push((time, value));
        }
        Ok(out)
    }

    /// The times of the live loop's fresh starts (`stream_start` events, written by the
    /// ingest task with the first item of each epoch); none in databases from before them.
    pub fn stream_starts(&self) -> Result<Vec<f64>, ReadError> {
        let mut st = self.q(self.conn.prepare("SELECT time FROM events WHERE kind = 'stream_start' ORDER BY id"))?;
        let rows = self.q(st.query_map([], |r| r.get::<_, f64>(0)))?;
        self.q(rows.collect())
    }

    /// The alert levels the daemon ran with (`alert_levels` events, JSON of
    /// `alerts::LevelSet`), oldest first: (time, levels).
    pub fn alert_levels(&self) -> Result<Vec<(f64, crate::alerts::LevelSet)>, ReadError> {
        self.timed_json("SELECT time, detail FROM events WHERE kind = 'alert_levels' ORDER BY id", |path, message| ReadError::AlertLevels { path, message })
    }

    /// Every stored alert, in opening order; None when the database has no `alerts` table
    /// (recorded before the live alerts).
    pub fn alerts(&self) -> Result<Option<Vec<crate::alerts::live::AlertRow>>, ReadError> {
        let exists: i64 = self.q(self.conn.query_row("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'alerts'", [], |r| r.get(0)))?;
        if exists == 0 {
            return Ok(None);
        }
        // A database written before the calibrated column (read, not migrated) has none.
        let calibrated: i64 = self.q(self.conn.query_row("SELECT count(*) FROM pragma_table_info('alerts') WHERE name = 'calibrated_probability'", [], |r| r.get(0)))?;
        let mut st = self.q(self.conn.prepare(&format!(
            "SELECT address_a, address_b, opened_time, updated_time, closed_time, level, highest_level, probability, max_probability,
                    time_to_loss_s, closest_t_s, closest_horizontal_m, closest_vertical_m, model_id, scored, lost, loss_time, seen_s, {}
             FROM alerts ORDER BY opened_time, address_a, address_b",
            if calibrated > 0 { "calibrated_probability" } else { "NULL" }
        )))?;
        let rows = self.q(st.query_map([], |r| {
            Ok(crate::alerts::live::AlertRow {
                address_a: r.get(0)?,
                address_b: r.get(1)?,
                opened_time: r.get(2)?,
                updated_time: r.get(3)?,
                closed_time: r.get(4)?,
                level: r.get(5)?,
                highest_level: r.get(6)?,
                probability: r.get(7)?,
                max_probability: r.get(8)?,
                time_to_loss_s: r.get(9)?,
                closest_t_s: r.get(10)?,
                closest_horizontal_m: r.get(11)?,
                closest_vertical_m: r.get(12)?,
                model_id: r.get(13)?,
                scored: r.get(14)?,
                lost: r.get(15)?,
                loss_time: r.get(16)?,
                seen_s: r.get(17)?,
                calibrated_probability: r.get(18)?,
            })
        }))?;
        Ok(Some(self.q(rows.collect())?))
    }
}
