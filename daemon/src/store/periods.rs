//! The recent tier's rows in one table per period (issue 13, "a year on the card": card wear).
//!
//! Compaction used to move rows into chunks by inserting the chunk and `DELETE`ing the rows
//! it covers. With a commit a second the rows cost about 2.9x their size in device writes,
//! and the deletes another 1.8x (every leaf and index page rewritten once more, to empty
//! it): the issue's bound is 3x. Dropping a whole table costs almost nothing (its pages go
//! to the freelist: a trunk page per ~250 pages freed; measured with Python's sqlite3, WAL,
//! 1 KiB pages, 300 rows/s: 0.024x against 1.99x for the deletes).
//!
//! So a tier's rows (`raw_frames`, `fixes`, `predictions`; not `prediction_scores`, a
//! small row a second that a chunk takes by time, not by an id range) live in period
//! tables `raw_frames_p<seq>` (period 0 is the table older databases had), listed in
//! `tier_periods`:
//! - the writer inserts into the newest period only, with ids it assigns itself: globally
//!   unique and increasing (`first_id` of a period is above every id before it), since
//!   compaction and the readers' merge of both tiers work in id order;
//! - a new period starts when the batch's newest row is [`period_s`] past the current
//!   period's start (data time, as the tiers), in the batch's own transaction;
//! - compaction does not delete: a step inserts its chunks and moves the tier's mark
//!   (`tier_marks.compacted_up_to`, the largest id compacted) in one transaction, so every
//!   row is exactly once in either tier at every commit; the period tables the mark has
//!   passed (not the newest) are dropped when the next period starts, in that batch's
//!   transaction, so the view is rebuilt once a period (each rebuild rewrites a few
//!   schema pages; the accelerated soak, a period every 8 s of data, measured it); when two
//!   or more wait (a backlog compacted, or no new period coming), the compaction step
//!   drops them, and the budget's eviction drops any waiting before it deletes a chunk, so
//!   compacted rows never cost chunks;
//! - readers keep reading `raw_frames` (`fixes`, `predictions`): each is now a VIEW,
//!   `UNION ALL` of the period tables keeping only ids above the mark (SQLite merges the
//!   arms in id order: a query streams as before), recreated with the period list (an
//!   INSTEAD OF trigger lets tools and tests insert through it as before; deleting goes to
//!   the period tables, as retention does with [`delete_older`]).
//!
//! Time ranges (migration 9): a period table has no index on its time column. A per-row
//! index was a b-tree every row went into and every commit rewrote the last leaf of (three
//! of them a commit), about 0.33x the rows in device writes. Instead `tier_spans` holds a
//! row per tier and batch: its first and last id and its smallest and largest time. A
//! query of `[from, to)` takes the smallest `first_id` and largest `last_id` of the spans
//! that overlap it ([`id_range`]) and reads the table by rowid between them, filtering by
//! time: exactly the rows an index would give, since every row is in a span. Spans go with
//! their period's table, and with retention's deletes once all their rows are older.
//! Inserts through the view add a span a row.
//!
//! The period is `recent_s / 8`, between 60 s and an hour: with the default day of recent
//! rows that is an hour, about 25 tables in the view, and about a period's rows (1/24 of
//! the tier) kept after compaction until their table goes. Without compaction
//! (`recent_s` infinite) there is one period forever. At most [`MAX_PERIODS`] live tables
//! (SQLite's compound SELECT allows 500 arms, and each table is a few schema rows every
//! schema change re-reads): past it, a compaction backlog, the newest period just grows.
use rusqlite::{params, Connection};

/// A tier kept in period tables.
pub struct Tier {
    /// The name readers use (the view), and the prefix of its period tables.
    pub name: &'static str,
    /// Its key in `tier_spans`.
    pub code: i64,
    /// Column definitions of a period table.
    pub columns_sql: &'static str,
    /// Its columns, `id` first, as the view lists them.
    pub columns: &'static str,
    /// The per-row time index period tables had before migration 9, which drops it: (name
    /// stem, e.g. `raw_frames_rx_time`, see [`index`]; columns).
    pub old_indexes: &'static [(&'static str, &'static str)],
    /// The time column periods are measured on.
    pub time_column: &'static str,
    /// Column defaults the view's INSERT trigger applies to a NULL (`NEW.c` is NULL when an
    /// INSERT through the view omits a column).
    pub defaults: &'static [(&'static str, &'static str)],
}

/// The raw frames (migration 7).
pub const FRAMES: Tier = Tier {
    name: "raw_frames",
    code: 0,
    columns_sql: "id INTEGER PRIMARY KEY, rx_time REAL NOT NULL, format INTEGER NOT NULL REFERENCES input_formats(code), \
                  kind INTEGER NOT NULL REFERENCES frame_kinds(code), device_ticks INTEGER, signal INTEGER, rssi REAL, rs_errors INTEGER, bytes BLOB NOT NULL",
    columns: "id, rx_time, format, kind, device_ticks, signal, rssi, rs_errors, bytes",
    old_indexes: &[("raw_frames_rx_time", "rx_time")],
    time_column: "rx_time",
    defaults: &[],
};

/// The fixes (migration 7; their (address, time) index went in migration 6).
pub const FIXES: Tier = Tier {
    name: "fixes",
    code: 1,
    columns_sql: "id INTEGER PRIMARY KEY, time REAL NOT NULL, address INTEGER NOT NULL, address_type INTEGER NOT NULL DEFAULT 0, \
                  lat REAL NOT NULL, lon REAL NOT NULL, alt_baro_ft INTEGER, alt_geom_ft INTEGER, gs_kt REAL, track_deg REAL, \
                  vert_rate_fpm INTEGER, on_ground INTEGER NOT NULL DEFAULT 0, source_kind INTEGER REFERENCES frame_kinds(code)",
    columns: "id, time, address, address_type, lat, lon, alt_baro_ft, alt_geom_ft, gs_kt, track_deg, vert_rate_fpm, on_ground, source_kind",
    old_indexes: &[("fixes_time", "time")],
    time_column: "time",
    defaults: &[("address_type", "0"), ("on_ground", "0")],
};

/// The predictions (migration 7). Their scores stay one table, deleted as compacted: a
/// small row a second, and a chunk takes them by time, not by an id range.
pub const PREDICTIONS: Tier = Tier {
    name: "predictions",
    code: 2,
    columns_sql: "id INTEGER PRIMARY KEY, t0 REAL NOT NULL, address INTEGER NOT NULL, scene_agents INTEGER NOT NULL, model_id TEXT NOT NULL, \
                  seed INTEGER NOT NULL, samples INTEGER NOT NULL, wind_x REAL NOT NULL, wind_y REAL NOT NULL, \
                  wind_status TEXT NOT NULL CHECK (wind_status IN ('fresh', 'stale', 'missing')), wind_age_s REAL, points BLOB NOT NULL",
    columns: "id, t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points",
    old_indexes: &[("predictions_t0", "t0")],
    time_column: "t0",
    defaults: &[],
};

/// The tiers in period tables.
pub const TIERS: [&Tier; 3] = [&FRAMES, &FIXES, &PREDICTIONS];

/// The most live period tables of a tier.
pub const MAX_PERIODS: usize = 64;

/// The period for a recent tier of `recent_s` seconds; `None`: one period (no compaction).
pub fn period_s(recent_s: f64) -> Option<f64> {
    recent_s.is_finite().then(|| (recent_s / 8.0).clamp(60.0, 3600.0))
}

/// The SQL of migration 7 (the view and its triggers are made by [`migrate`], run after it
/// in its transaction).
pub const MIGRATION_DESCRIPTION: &str = "raw_frames, fixes and predictions in period tables behind views: dropped whole once compacted (issue 13, card wear)";
pub const MIGRATION_SQL: &str = r#"
-- The period tables of each tier (store::periods): raw_frames_p<seq>, ids from first_id on.
CREATE TABLE tier_periods (
    tier TEXT NOT NULL,
    seq INTEGER NOT NULL,
    first_id INTEGER NOT NULL,      -- the smallest id the writer may give a row of it
    t_start REAL,                   -- data time it started (NULL: its first row's)
    PRIMARY KEY (tier, seq)
);
-- Rows with id <= compacted_up_to are in the chunks; the view hides them until their
-- period table is dropped.
CREATE TABLE tier_marks (
    tier TEXT PRIMARY KEY,
    compacted_up_to INTEGER NOT NULL
);
ALTER TABLE raw_frames RENAME TO raw_frames_p0;
INSERT INTO tier_marks (tier, compacted_up_to) VALUES ('raw_frames', 0);
INSERT INTO tier_periods (tier, seq, first_id, t_start)
    SELECT 'raw_frames', 0, 1 + max(coalesce((SELECT max(id) FROM raw_frames_p0), 0), coalesce((SELECT max(id_last) FROM frame_chunks), 0)), NULL;
ALTER TABLE fixes RENAME TO fixes_p0;
INSERT INTO tier_marks (tier, compacted_up_to) VALUES ('fixes', 0);
INSERT INTO tier_periods (tier, seq, first_id, t_start)
    SELECT 'fixes', 0, 1 + max(coalesce((SELECT max(id) FROM fixes_p0), 0), coalesce((SELECT max(id_last) FROM fix_chunks), 0)), NULL;
ALTER TABLE predictions RENAME TO predictions_p0;
INSERT INTO tier_marks (tier, compacted_up_to) VALUES ('predictions', 0);
INSERT INTO tier_periods (tier, seq, first_id, t_start)
    SELECT 'predictions', 0, 1 + max(coalesce((SELECT max(id) FROM predictions_p0), 0), coalesce((SELECT max(id_last) FROM prediction_chunks), 0)), NULL;
"#;

/// After [`MIGRATION_SQL`]: the views over period 0.
pub fn migrate(conn: &Connection) -> rusqlite::Result<()> {
    TIERS.iter().try_for_each(|t| rebuild_view(conn, t))
}

/// One period table.
#[derive(Clone, Debug, PartialEq)]
pub struct Period {
    pub seq: i64,
    pub first_id: i64,
    pub t_start: Option<f64>,
}

/// The name of period `seq`'s table.
pub fn table(tier: &Tier, seq: i64) -> String {
    format!("{}_p{seq}", tier.name)
}

/// The name of an index of period `seq` (period 0 keeps the name it had before periods).
pub fn index(stem: &str, seq: i64) -> String {
    if seq == 0 {
        stem.to_string()
    } else {
        format!("{stem}_p{seq}")
    }
}

/// The tier's periods, oldest first.
pub fn periods(conn: &Connection, tier: &Tier) -> rusqlite::Result<Vec<Period>> {
    let mut st = conn.prepare_cached("SELECT seq, first_id, t_start FROM tier_periods WHERE tier = ?1 ORDER BY seq")?;
    let rows = st.query_map([tier.name], |r| Ok(Period { seq: r.get(0)?, first_id: r.get(1)?, t_start: r.get(2)? }))?;
    rows.collect()
}

/// The largest id compacted (rows up to it are hidden).
pub fn compacted_up_to(conn: &Connection, tier: &Tier) -> rusqlite::Result<i64> {
    conn.prepare_cached("SELECT compacted_up_to FROM tier_marks WHERE tier = ?1")?.query_row([tier.name], |r| r.get(0))
}

/// Moves the mark (in the caller's transaction, with the chunks that hold the rows).
pub fn set_compacted_up_to(conn: &Connection, tier: &Tier, up_to: i64) -> rusqlite::Result<()> {
    conn.prepare_cached("UPDATE tier_marks SET compacted_up_to = ?2 WHERE tier = ?1")?.execute(params![tier.name, up_to])?;
    Ok(())
}

/// The largest id in a period table.
pub fn max_id(conn: &Connection, tier: &Tier, seq: i64) -> rusqlite::Result<Option<i64>> {
    conn.prepare_cached(&format!("SELECT max(id) FROM {}", table(tier, seq)))?.query_row([], |r| r.get(0))
}

/// The largest value of the time column over the period tables' rows, from the spans
/// (compacted rows included until retention passes them; the writer takes the newest
/// compacted time from the chunks).
pub fn max_time(conn: &Connection, tier: &Tier) -> rusqlite::Result<Option<f64>> {
    conn.prepare_cached("SELECT max(t_max) FROM tier_spans WHERE tier = ?1")?.query_row([tier.code], |r| r.get(0))
}

/// Migration 9 (after its SQL): the spans of every period table's rows, a span per 1,024
/// ids; each table's start time kept (`t_start`, read before its index goes); the old time
/// indexes dropped; the views' triggers made again (they now add spans).
pub fn migrate_spans(conn: &Connection) -> rusqlite::Result<()> {
    for tier in TIERS {
        for p in periods(conn, tier)? {
            let (name, time) = (table(tier, p.seq), tier.time_column);
            conn.execute(
                &format!("INSERT INTO tier_spans (tier, first_id, last_id, t_min, t_max) SELECT ?1, min(id), max(id), min({time}), max({time}) FROM {name} GROUP BY id >> 10 ORDER BY 2"),
                [tier.code],
            )?;
            if p.t_start.is_none() {
                conn.execute(&format!("UPDATE tier_periods SET t_start = (SELECT min({time}) FROM {name}) WHERE tier = ?1 AND seq = ?2"), params![tier.name, p.seq])?;
            }
            for (stem, _) in tier.old_indexes {
                conn.execute_batch(&format!("DROP INDEX IF EXISTS {}", index(stem, p.seq)))?;
            }
        }
        rebuild_view(conn, tier)?;
    }
    Ok(())
}

/// The SQL of migration 9 (then [`migrate_spans`]).
pub const SPANS_DESCRIPTION: &str = "tier_spans: the recent tier's time ranges a row per batch, instead of a per-row time index (issue 13, card wear)";
pub const SPANS_SQL: &str = r#"
-- The rows of tier `tier` (store::periods::Tier::code: 0 raw_frames, 1 fixes, 2
-- predictions) with ids first_id..=last_id have times in [t_min, t_max]: a row per batch.
CREATE TABLE tier_spans (
    tier INTEGER NOT NULL,
    first_id INTEGER NOT NULL,
    last_id INTEGER NOT NULL,
    t_min REAL NOT NULL,
    t_max REAL NOT NULL
);
"#;

/// The first schema version with `tier_spans` (and no per-row time index).
pub const SPANS_VERSION: u32 = 9;

/// Records that the tier's rows `first_id..=last_id` have times in `[t_min, t_max]` (in the
/// caller's transaction, the batch's).
pub fn add_span(conn: &Connection, tier: &Tier, (first_id, last_id): (i64, i64), (t_min, t_max): (f64, f64)) -> rusqlite::Result<()> {
    conn.prepare_cached("INSERT INTO tier_spans (tier, first_id, last_id, t_min, t_max) VALUES (?1, ?2, ?3, ?4, ?5)")?.execute(params![tier.code, first_id, last_id, t_min, t_max])?;
    Ok(())
}

/// [`id_range`]'s SQL: `?1` the tier's code, `?2..?3` the time range.
pub const ID_RANGE_SQL: &str = "SELECT min(first_id), max(last_id) FROM tier_spans WHERE tier = ?1 AND t_max >= ?2 AND t_min < ?3";

/// The smallest and largest id a row of the tier with a time in `[from, to)` can have, from
/// the spans; `None` when no span overlaps the range. (Rows between them are read by rowid
/// and filtered by time.)
pub fn id_range(conn: &Connection, tier: &Tier, from: f64, to: f64) -> rusqlite::Result<Option<(i64, i64)>> {
    let (first, last): (Option<i64>, Option<i64>) = conn.prepare_cached(ID_RANGE_SQL)?.query_row(params![tier.code, from, to], |r| Ok((r.get(0)?, r.get(1)?)))?;
    Ok(first.zip(last))
}

/// The id the next row gets in the newest period, and that period's seq.
pub fn next_id(conn: &Connection, tier: &Tier) -> rusqlite::Result<(i64, Period)> {
    let newest: Period = conn
        .prepare_cached("SELECT seq, first_id, t_start FROM tier_periods WHERE tier = ?1 ORDER BY seq DESC LIMIT 1")?
        .query_row([tier.name], |r| Ok(Period { seq: r.get(0)?, first_id: r.get(1)?, t_start: r.get(2)? }))?;
    let max = max_id(conn, tier, newest.seq)?.unwrap_or(0);
    Ok((max.max(newest.first_id - 1) + 1, newest))
}

/// The data time the period started: its `t_start`, or its first row's (from the spans,
/// then kept as its `t_start`, in the caller's transaction).
pub fn start_of(conn: &Connection, tier: &Tier, p: &Period) -> rusqlite::Result<Option<f64>> {
    if p.t_start.is_some() {
        return Ok(p.t_start);
    }
    let first: Option<f64> = conn.prepare_cached("SELECT min(t_min) FROM tier_spans WHERE tier = ?1 AND first_id >= ?2")?.query_row(params![tier.code, p.first_id], |r| r.get(0))?;
    if let Some(t) = first {
        conn.execute("UPDATE tier_periods SET t_start = ?3 WHERE tier = ?1 AND seq = ?2", params![tier.name, p.seq, t])?;
    }
    Ok(first)
}

/// Starts a new period (its table, list entry and the view), in the caller's transaction;
/// its rows get ids from `first_id` on. Returns its seq.
pub fn start_period(conn: &Connection, tier: &Tier, first_id: i64, t_start: f64) -> rusqlite::Result<i64> {
    let seq: i64 = conn.query_row("SELECT coalesce(max(seq), -1) + 1 FROM tier_periods WHERE tier = ?1", [tier.name], |r| r.get(0))?;
    let name = table(tier, seq);
    conn.execute_batch(&format!("CREATE TABLE {name} ({})", tier.columns_sql))?;
    conn.execute("INSERT INTO tier_periods (tier, seq, first_id, t_start) VALUES (?1, ?2, ?3, ?4)", params![tier.name, seq, first_id, t_start])?;
    rebuild_view(conn, tier)?;
    Ok(seq)
}

/// The id the batch's first row gets and the seq of the period table it goes to: the
/// newest, or a new one started here (in the caller's transaction) when the batch's rows,
/// `oldest..=newest` in the time column, reach `period_s` past the newest's start and the
/// tier has room.
pub fn for_batch(conn: &Connection, tier: &Tier, period_s: Option<f64>, oldest: f64, newest: f64) -> rusqlite::Result<(i64, i64)> {
    let (next, period) = next_id(conn, tier)?;
    if let (Some(period_s), Some(start)) = (period_s, start_of(conn, tier, &period)?) {
        if newest >= start + period_s {
            // The periods compacted meanwhile go now, so the view is rebuilt once a period.
            let dropped = drop_tables(conn, tier)?;
            if periods(conn, tier)?.len() < MAX_PERIODS {
                return Ok((next, start_period(conn, tier, next, oldest)?));
            }
            // Full (a backlog): the newest period grows; no schema change unless one went.
            if dropped > 0 {
                rebuild_view(conn, tier)?;
            }
        }
    }
    Ok((next, period.seq))
}

/// Drops the period tables (but the newest) whose every row is at or below the mark, in the
/// caller's transaction. Returns how many went.
pub fn drop_compacted(conn: &Connection, tier: &Tier) -> rusqlite::Result<usize> {
    let dropped = drop_tables(conn, tier)?;
    if dropped > 0 {
        rebuild_view(conn, tier)?;
    }
    Ok(dropped)
}

/// The period tables [`drop_compacted`] would drop, oldest first.
pub fn droppable(conn: &Connection, tier: &Tier) -> rusqlite::Result<Vec<i64>> {
    let list = periods(conn, tier)?;
    let mark = compacted_up_to(conn, tier)?;
    let mut out = Vec::new();
    for p in list.iter().take(list.len().saturating_sub(1)) {
        if max_id(conn, tier, p.seq)?.is_some_and(|m| m > mark) {
            break;
        }
        out.push(p.seq);
    }
    Ok(out)
}

/// Compaction's share of the dropping: when at least [`DROP_IN_STEP`] tables wait (a
/// backlog being compacted, or the writer stopped), they go in the step's transaction
/// rather than at the next period's start. Returns how many went.
pub fn drop_waiting(conn: &Connection, tier: &Tier) -> rusqlite::Result<usize> {
    if droppable(conn, tier)?.len() >= DROP_IN_STEP {
        drop_compacted(conn, tier)
    } else {
        Ok(0)
    }
}

/// Compacted period tables that may wait for the next period's start (see [`drop_waiting`]).
pub const DROP_IN_STEP: usize = 2;

/// [`drop_compacted`] without the view's rebuild (the caller does it); the dropped
/// tables' spans go too.
fn drop_tables(conn: &Connection, tier: &Tier) -> rusqlite::Result<usize> {
    let seqs = droppable(conn, tier)?;
    for seq in &seqs {
        conn.execute_batch(&format!("DROP TABLE {}", table(tier, *seq)))?;
        conn.execute("DELETE FROM tier_periods WHERE tier = ?1 AND seq = ?2", params![tier.name, seq])?;
    }
    if !seqs.is_empty() {
        // Every id below the oldest period left was in a dropped table.
        conn.execute(
            "DELETE FROM tier_spans WHERE tier = ?1 AND first_id < (SELECT min(first_id) FROM tier_periods WHERE tier = ?2)",
            params![tier.code, tier.name],
        )?;
    }
    Ok(seqs.len())
}

/// Deletes the rows of every period with the time column below `cutoff` (retention),
/// reading only the ids the spans before `cutoff` cover.
pub fn delete_older(conn: &Connection, tier: &Tier, cutoff: f64) -> rusqlite::Result<usize> {
    let mark = compacted_up_to(conn, tier)?;
    let Some((_, last)) = id_range(conn, tier, f64::NEG_INFINITY, cutoff)? else { return Ok(0) };
    let mut deleted = 0;
    for p in periods(conn, tier)? {
        // Only the rows the view shows count (the compacted ones go with their table).
        deleted += conn.execute(&format!("DELETE FROM {} WHERE id > ?2 AND id <= ?3 AND {} < ?1", table(tier, p.seq), tier.time_column), params![cutoff, mark, last])?;
    }
    // The spans whose every row went (or was compacted).
    conn.execute("DELETE FROM tier_spans WHERE tier = ?1 AND t_max < ?2", params![tier.code, cutoff])?;
    Ok(deleted)
}

/// (Re)creates the view over the tier's period tables and its INSTEAD OF INSERT trigger
/// (into the newest period, ids continuing, a span a row once `tier_spans` exists; deletes
/// go to the tables, [`delete_older`]).
pub fn rebuild_view(conn: &Connection, tier: &Tier) -> rusqlite::Result<()> {
    let list = periods(conn, tier)?;
    let spans: bool = conn.query_row("SELECT count(*) > 0 FROM sqlite_master WHERE type = 'table' AND name = 'tier_spans'", [], |r| r.get(0))?;
    let span = if spans {
        format!(
            "INSERT INTO tier_spans (tier, first_id, last_id, t_min, t_max) VALUES ({}, last_insert_rowid(), last_insert_rowid(), NEW.{t}, NEW.{t});",
            tier.code,
            t = tier.time_column
        )
    } else {
        String::new()
    };
    let newest = list.last().ok_or(rusqlite::Error::QueryReturnedNoRows)?;
    let name = tier.name;
    let mark = format!("(SELECT compacted_up_to FROM tier_marks WHERE tier = '{name}')");
    // `*`: every period table has the tier's columns in the same order. The view's text
    // is kept short since each rebuild rewrites its schema row.
    let arms: Vec<String> = list.iter().map(|p| format!("SELECT * FROM {} WHERE id > {mark}", table(tier, p.seq))).collect();
    let current = table(tier, newest.seq);
    let new_values: Vec<String> = tier
        .columns
        .split(',')
        .map(|c| c.trim())
        .skip(1)
        .map(|c| match tier.defaults.iter().find(|d| d.0 == c) {
            Some((_, default)) => format!("coalesce(NEW.{c}, {default})"),
            None => format!("NEW.{c}"),
        })
        .collect();
    let sql = format!(
        "DROP VIEW IF EXISTS {name};
         CREATE VIEW {name} AS {};
         CREATE TRIGGER {name}_insert INSTEAD OF INSERT ON {name} BEGIN
             INSERT INTO {current} ({}) VALUES (coalesce(NEW.id, max(coalesce((SELECT max(id) FROM {current}), 0), {}) + 1), {});
             {span}
         END;",
        arms.join(" UNION ALL "),
        tier.columns,
        newest.first_id - 1,
        new_values.join(", ")
    );
    conn.execute_batch(&sql)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn db() -> Connection {
        let mut conn = Connection::open_in_memory().unwrap();
        crate::store::schema::migrate(&mut conn).unwrap();
        conn
    }

    fn insert(conn: &Connection, t: f64) {
        conn.execute("INSERT INTO raw_frames (rx_time, format, kind, bytes) VALUES (?1, 0, 0, x'1234')", [t]).unwrap();
    }

    fn ids(conn: &Connection) -> Vec<i64> {
        conn.prepare("SELECT id FROM raw_frames ORDER BY id").unwrap().query_map([], |r| r.get(0)).unwrap().map(|r| r.unwrap()).collect()
    }

    #[test]
    fn the_view_shows_the_rows_above_the_mark_of_every_period_and_ids_keep_rising() {
        let conn = db();
        for t in 0..5 {
            insert(&conn, f64::from(t));
        }
        let (next, p) = next_id(&conn, &FRAMES).unwrap();
        assert_eq!((next, p.seq), (6, 0));
        start_period(&conn, &FRAMES, next, 100.0).unwrap();
        // Through the view's trigger: a new, empty period still continues the ids.
        insert(&conn, 100.0);
        insert(&conn, 101.0);
        assert_eq!(ids(&conn), vec![1, 2, 3, 4, 5, 6, 7]);
        set_compacted_up_to(&conn, &FRAMES, 3).unwrap();
        assert_eq!(ids(&conn), vec![4, 5, 6, 7]);
        assert_eq!(drop_compacted(&conn, &FRAMES).unwrap(), 0, "period 0 still has rows above the mark");
        set_compacted_up_to(&conn, &FRAMES, 6).unwrap();
        assert_eq!(drop_compacted(&conn, &FRAMES).unwrap(), 1);
        assert_eq!(ids(&conn), vec![7]);
        assert_eq!(periods(&conn, &FRAMES).unwrap().len(), 1);
        // The newest period is never dropped, even when all of it is compacted.
        set_compacted_up_to(&conn, &FRAMES, 7).unwrap();
        assert_eq!(drop_compacted(&conn, &FRAMES).unwrap(), 0);
        assert_eq!(next_id(&conn, &FRAMES).unwrap().0, 8);
        insert(&conn, 102.0);
        assert_eq!(ids(&conn), vec![8]);
        assert_eq!(max_time(&conn, &FRAMES).unwrap(), Some(102.0));
        assert_eq!(delete_older(&conn, &FRAMES, 103.0).unwrap(), 1, "only the row the view shows");
        assert!(ids(&conn).is_empty());
        // Every span was older than the cutoff: they went too (the compacted rows' times are
        // the chunks').
        assert_eq!(max_time(&conn, &FRAMES).unwrap(), None);
    }

    #[test]
    fn migration_keeps_existing_rows_as_period_0_and_ids_above_the_chunks() {
        let mut conn = Connection::open_in_memory().unwrap();
        // A database of migration 6 with rows and a chunk of higher ids (the old writer could
        // reuse ids once its table emptied).
        let mut partial = crate::store::schema::MIGRATIONS.iter().take(6);
        let tx = conn.transaction().unwrap();
        for m in partial.by_ref() {
            tx.execute_batch(m.sql).unwrap();
        }
        tx.pragma_update(None, "user_version", 6).unwrap();
        tx.execute("INSERT INTO raw_frames (id, rx_time, format, kind, bytes) VALUES (1, 1.0, 0, 0, x'00'), (2, 2.0, 0, 0, x'00')", []).unwrap();
        tx.execute(
            "INSERT INTO frame_chunks (format, kind, t_start, t_end, id_first, id_last, count, addresses, encoding, raw_bytes, data) VALUES (0, 0, 0, 0, 3, 40, 1, x'', 1, 0, x'')",
            [],
        )
        .unwrap();
        tx.commit().unwrap();
        crate::store::schema::migrate(&mut conn).unwrap();
        assert_eq!(ids(&conn), vec![1, 2]);
        assert_eq!(next_id(&conn, &FRAMES).unwrap().0, 41);
        // Migration 9: the time index replaced by spans that cover the rows, and period 0's
        // start kept from them.
        let index: i64 = conn.query_row("SELECT count(*) FROM sqlite_master WHERE name = 'raw_frames_rx_time'", [], |r| r.get(0)).unwrap();
        assert_eq!(index, 0);
        assert_eq!(id_range(&conn, &FRAMES, 0.0, 10.0).unwrap(), Some((1, 2)));
        assert_eq!(id_range(&conn, &FRAMES, 1.5, 10.0).unwrap(), Some((1, 2)), "a span per 1,024 ids: both rows' bounds");
        assert_eq!(id_range(&conn, &FRAMES, 2.5, 10.0).unwrap(), None);
        assert_eq!(periods(&conn, &FRAMES).unwrap()[0].t_start, Some(1.0));
        assert_eq!(max_time(&conn, &FRAMES).unwrap(), Some(2.0));
        // The trigger adds a span for a row inserted through the view.
        insert(&conn, 7.0);
        assert_eq!(id_range(&conn, &FRAMES, 5.0, 10.0).unwrap(), Some((41, 41)));
    }

    #[test]
    fn spans_bound_every_row_in_range_and_go_with_their_period() {
        let conn = db();
        // Batches of 10 rows a second, times out of order within a batch.
        let mut id = 1;
        for batch in 0..20 {
            let t0 = 100.0 + f64::from(batch);
            let times: Vec<f64> = (0..10).map(|k| t0 + f64::from((k * 7) % 10) / 10.0).collect();
            for &t in &times {
                conn.execute("INSERT INTO raw_frames_p0 (id, rx_time, format, kind, bytes) VALUES (?1, ?2, 0, 0, x'00')", params![id, t]).unwrap();
                id += 1;
            }
            add_span(&conn, &FRAMES, (id - 10, id - 1), (t0, t0 + 0.9)).unwrap();
        }
        // For every range, the ids the spans give hold every row in it.
        for (from, to) in [(100.0, 101.0), (104.35, 107.05), (119.9, 200.0), (0.0, 1e12), (99.0, 100.0)] {
            let want: Vec<i64> = conn.prepare("SELECT id FROM raw_frames_p0 WHERE rx_time >= ?1 AND rx_time < ?2 ORDER BY id").unwrap().query_map([from, to], |r| r.get(0)).unwrap().map(|r| r.unwrap()).collect();
            match id_range(&conn, &FRAMES, from, to).unwrap() {
                Some((first, last)) => {
                    assert!(!want.is_empty() && first <= want[0] && *want.last().unwrap() <= last, "{from}..{to}: {first}..{last} misses rows");
                    assert!(last - first < want.len() as i64 + 20, "{from}..{to}: at most a batch more at each end");
                }
                None => assert!(want.is_empty(), "{from}..{to}: no span, yet rows"),
            }
        }
        assert_eq!(max_time(&conn, &FRAMES).unwrap(), Some(119.9));
        // Retention reads the spans' ids only and deletes by time.
        assert_eq!(delete_older(&conn, &FRAMES, 102.5).unwrap(), 25);
        // A new period; once the old one is compacted and dropped, its spans go with it.
        let seq = start_period(&conn, &FRAMES, 201, 300.0).unwrap();
        insert(&conn, 300.0);
        set_compacted_up_to(&conn, &FRAMES, 200).unwrap();
        assert_eq!(drop_compacted(&conn, &FRAMES).unwrap(), 1);
        let spans: Vec<(i64, i64)> = conn.prepare("SELECT first_id, last_id FROM tier_spans WHERE tier = 0").unwrap().query_map([], |r| Ok((r.get(0)?, r.get(1)?))).unwrap().map(|r| r.unwrap()).collect();
        assert_eq!(spans, vec![(201, 201)]);
        assert_eq!(periods(&conn, &FRAMES).unwrap()[0].seq, seq);
    }
}
