//! The recorder's SQLite schema, as an ordered list of migrations.
//!
//! `PRAGMA user_version` holds the number of migrations applied; [`migrate`] applies the
//! missing ones in order, each in its own transaction, so a database written by any earlier
//! release opens in this one. Migrations are append-only: never edit a released one, add the
//! next (issue 7 adds its prediction tables as migration 2).
//!
//! Conventions (readers such as `trajaird export` rely on them):
//! - every time is UTC Unix seconds as REAL (`*_time`), never local time;
//! - ICAO / UAT addresses are INTEGER (24 bits), hex only for display;
//! - frame kinds are the small integers of table `frame_kinds` (names match
//!   `trajair_core::framing::FrameKind`), input formats those of `input_formats`;
//! - since migration 7, `raw_frames`, `fixes` and `predictions` are views over the recent
//!   tier's period tables (`store::periods`, issue 13's card wear): read them as before;
//!   insert through them (a trigger) or into the newest period table; delete in the tables;
//!   since migration 9 their time ranges are in `tier_spans`, not in indexes (a row written
//!   into a period table without a span is invisible to time-range reads).
use rusqlite::Connection;

/// One migration: the SQL run to go from `user_version = index` to `index + 1`.
pub struct Migration {
    pub description: &'static str,
    pub sql: &'static str,
    /// Run after `sql` in the same transaction, for what SQL text alone cannot say (the
    /// generated view of `store::periods`).
    pub after: Option<fn(&rusqlite::Connection) -> rusqlite::Result<()>>,
}

/// All migrations, in order. `MIGRATIONS.len()` is the schema version this build writes.
pub const MIGRATIONS: &[Migration] = &[Migration {
    description: "recorder: raw frames, fixes, identities, METAR, events",
    sql: r#"
-- Lookup tables, so the big tables store one small integer per row.
CREATE TABLE frame_kinds (
    code INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE
);
INSERT INTO frame_kinds (code, name) VALUES
    (0, 'mode_ac'), (1, 'mode_s_short'), (2, 'mode_s_long'),
    (3, 'uat_downlink'), (4, 'uat_uplink'), (5, 'gdl90');

CREATE TABLE input_formats (
    code INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE
);
INSERT INTO input_formats (code, name) VALUES
    (0, 'beast'), (1, 'avr'), (2, 'uat'), (3, 'gdl90');

-- Every frame the input delivered inside the collection window, with its bytes.
CREATE TABLE raw_frames (
    id INTEGER PRIMARY KEY,
    rx_time REAL NOT NULL,          -- host receive time, UTC Unix seconds
    format INTEGER NOT NULL REFERENCES input_formats(code),
    kind INTEGER NOT NULL REFERENCES frame_kinds(code),
    device_ticks INTEGER,           -- the frame's own 12 MHz timestamp (Beast/AVR @, dump978 t=)
    signal INTEGER,                 -- Beast signal byte / AVR <..> signal
    rssi REAL,                      -- dump978 rssi= (dBFS)
    rs_errors INTEGER,              -- dump978 rs= (Reed-Solomon corrected errors)
    bytes BLOB NOT NULL             -- payload as framed (Mode S 2/7/14, UAT 18/34/432, GDL 90 msg)
);
CREATE INDEX raw_frames_rx_time ON raw_frames (rx_time);

-- Decoded position fixes (from trajair_core::tracks::Fix).
CREATE TABLE fixes (
    id INTEGER PRIMARY KEY,
    time REAL NOT NULL,             -- time of the position, UTC Unix seconds
    address INTEGER NOT NULL,       -- 24-bit ICAO / UAT address
    address_type INTEGER NOT NULL DEFAULT 0,  -- 0 ICAO, 1 non-ICAO (tar1090's '~' prefix)
    lat REAL NOT NULL,
    lon REAL NOT NULL,
    alt_baro_ft INTEGER,
    alt_geom_ft INTEGER,
    gs_kt REAL,
    track_deg REAL,
    vert_rate_fpm INTEGER,
    on_ground INTEGER NOT NULL DEFAULT 0,
    source_kind INTEGER REFERENCES frame_kinds(code)
);
CREATE INDEX fixes_time ON fixes (time);
CREATE INDEX fixes_address_time ON fixes (address, time);

-- Identity reports (callsign, emitter category, squawk); one row per change seen.
CREATE TABLE identities (
    id INTEGER PRIMARY KEY,
    time REAL NOT NULL,
    address INTEGER NOT NULL,
    callsign TEXT,                  -- 8 characters, trailing spaces trimmed
    category TEXT,                  -- ADS-B emitter category as tar1090 writes it ('A1'...)
    squawk TEXT                     -- 4 octal digits
);
CREATE INDEX identities_address_time ON identities (address, time);

-- Every METAR fetch that returned a body, parsed or not: the raw report is always kept.
CREATE TABLE metar (
    id INTEGER PRIMARY KEY,
    fetch_time REAL NOT NULL,       -- when the daemon received it, UTC Unix seconds
    station TEXT NOT NULL,
    raw TEXT NOT NULL,              -- the report exactly as served (one line)
    parse_ok INTEGER NOT NULL,      -- 1 parsed, 0 not (see parse_error)
    parse_error TEXT,
    obs_time REAL,                  -- observation time from the DDHHMMZ group
    wind_dir_deg INTEGER,           -- true degrees; NULL when variable or calm
    wind_speed_kt INTEGER,
    wind_gust_kt INTEGER,
    wind_variable INTEGER           -- 1 for VRB
);
CREATE INDEX metar_fetch_time ON metar (fetch_time);

-- Faults and state changes the daemon lived through (serial reopen, disk full, window...).
CREATE TABLE events (
    id INTEGER PRIMARY KEY,
    time REAL NOT NULL,
    kind TEXT NOT NULL,
    detail TEXT NOT NULL
);
CREATE INDEX events_time ON events (time);
"#,
    after: None,
},
Migration {
    // Issue 7's tables live with their writer code in `store::predictions`.
    description: super::predictions::MIGRATION_DESCRIPTION,
    sql: super::predictions::MIGRATION_SQL,
    after: None,
},
Migration {
    description: "sites: where the daemon ran (the validated [site], as JSON), from when",
    sql: r#"
CREATE TABLE sites (
    id INTEGER PRIMARY KEY,
    since REAL NOT NULL,            -- UTC Unix seconds the daemon started with it
    description TEXT NOT NULL       -- site::SiteDescription as JSON: airport, elevation, receiver, runways
);
"#,
    after: None,
},
Migration {
    // Issue 13's compacted tier lives with its code in `store::chunks`.
    description: super::chunks::MIGRATION_DESCRIPTION,
    sql: super::chunks::MIGRATION_SQL,
    after: None,
},
Migration {
    // Issue 15's live alerts and ACAS RAs live with their writer code in `store::alerts`.
    description: super::alerts::MIGRATION_DESCRIPTION,
    sql: super::alerts::MIGRATION_SQL,
    after: None,
},
Migration {
    // Issue 13's compacted fixes and predictions (`store::fix_chunks`, `store::prediction_chunks`).
    description: "fix_chunks, prediction_chunks: older fixes and predictions compacted (issue 13)",
    sql: r#"
-- Fixes older than store.recent_hours: a row per aircraft and minute of one compaction
-- step, every column of fixes kept exactly (store::fix_chunks).
CREATE TABLE fix_chunks (
    id INTEGER PRIMARY KEY,
    address INTEGER NOT NULL,       -- 24-bit address, as fixes.address
    address_type INTEGER NOT NULL,  -- as fixes.address_type
    t_first REAL NOT NULL,          -- smallest fix time in the chunk
    t_last REAL NOT NULL,           -- largest fix time in the chunk
    id_first INTEGER NOT NULL,      -- smallest fixes.id in the chunk
    id_last INTEGER NOT NULL,
    count INTEGER NOT NULL,
    encoding INTEGER NOT NULL,      -- layout of data (1: store::fix_chunks v1)
    raw_bytes INTEGER NOT NULL,     -- length of data once decompressed
    data BLOB NOT NULL              -- zstd of the delta-coded fixes
);
-- The recent tier's fixes lose their (address, time) index: no reader used it (the --hex
-- query reads the time range through fixes_time and filters), and with a commit a second
-- it dirtied a random leaf page per aircraft per commit, the largest share of the card wear.
DROP INDEX IF EXISTS fixes_address_time;

CREATE INDEX fix_chunks_t_first ON fix_chunks (t_first);
CREATE INDEX fix_chunks_address_t_first ON fix_chunks (address, t_first);

-- Predictions (and their scenes' scores) older than the recent tier and their scoring: a
-- row per model and minute of one step; metadata and scores exact, points kept every
-- store.prediction_samples_every_s seconds as integer metres (store::prediction_chunks).
CREATE TABLE prediction_chunks (
    id INTEGER PRIMARY KEY,
    model_id TEXT NOT NULL,
    t_first REAL NOT NULL,          -- smallest t0 in the chunk
    t_last REAL NOT NULL,
    id_first INTEGER NOT NULL,      -- smallest predictions.id in the chunk
    id_last INTEGER NOT NULL,
    count INTEGER NOT NULL,         -- predictions in the chunk
    scores INTEGER NOT NULL,        -- prediction_scores rows in the chunk
    addresses BLOB NOT NULL,        -- sorted distinct predictions.address, 4 bytes each, big-endian
    encoding INTEGER NOT NULL,      -- layout of data (1: store::prediction_chunks v1)
    raw_bytes INTEGER NOT NULL,
    data BLOB NOT NULL
);
CREATE INDEX prediction_chunks_t_first ON prediction_chunks (t_first);
"#,
    after: None,
},
Migration {
    // Issue 13's card wear: the recent tier's frames in period tables (`store::periods`).
    description: super::periods::MIGRATION_DESCRIPTION,
    sql: super::periods::MIGRATION_SQL,
    after: Some(super::periods::migrate),
},
Migration {
    // Issue 15's calibrated alert probability (`store::alerts`).
    description: super::alerts::CALIBRATED_DESCRIPTION,
    sql: super::alerts::CALIBRATED_SQL,
    after: None,
},
Migration {
    // Issue 13's card wear: time ranges a batch instead of per-row time indexes (`store::periods`).
    description: super::periods::SPANS_DESCRIPTION,
    sql: super::periods::SPANS_SQL,
    after: Some(super::periods::migrate_spans),
}];

/// Schema version this build writes.
pub fn current_version() -> u32 {
    MIGRATIONS.len() as u32
}

/// Errors while bringing a database to the current schema.
#[derive(Debug, thiserror::Error)]
pub enum MigrationError {
    #[error("database schema version {found} is newer than this trajaird ({supported}); refusing to write to it")]
    TooNew { found: u32, supported: u32 },
    #[error("migration {index} ({description}) failed: {source}")]
    Failed {
        index: usize,
        description: &'static str,
        source: rusqlite::Error,
    },
    #[error("cannot read the schema version: {0}")]
    Version(rusqlite::Error),
}

/// Applies every migration the database lacks. Returns the version found before.
pub fn migrate(conn: &mut Connection) -> Result<u32, MigrationError> {
    let found: u32 = conn
        .pragma_query_value(None, "user_version", |row| row.get(0))
        .map_err(MigrationError::Version)?;
    let supported = current_version();
    if found > supported {
        return Err(MigrationError::TooNew { found, supported });
    }
    for (index, migration) in MIGRATIONS.iter().enumerate().skip(found as usize) {
        let failed = |source| MigrationError::Failed {
            index,
            description: migration.description,
            source,
        };
        let tx = conn.transaction().map_err(failed)?;
        tx.execute_batch(migration.sql).map_err(failed)?;
        if let Some(after) = migration.after {
            after(&tx).map_err(failed)?;
        }
        tx.pragma_update(None, "user_version", index as u32 + 1)
            .map_err(failed)?;
        tx.commit().map_err(failed)?;
    }
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresh_database_reaches_current_version_and_reopen_is_a_no_op() {
        let mut conn = Connection::open_in_memory().unwrap();
        assert_eq!(migrate(&mut conn).unwrap(), 0);
        let v: u32 = conn
            .pragma_query_value(None, "user_version", |r| r.get(0))
            .unwrap();
        assert_eq!(v, current_version());
        assert_eq!(migrate(&mut conn).unwrap(), current_version());
        let kinds: i64 = conn
            .query_row("SELECT count(*) FROM frame_kinds", [], |r| r.get(0))
            .unwrap();
        assert_eq!(kinds, 6);
    }

    #[test]
    fn newer_database_is_refused() {
        let mut conn = Connection::open_in_memory().unwrap();
        conn.pragma_update(None, "user_version", current_version() + 5)
            .unwrap();
        assert!(matches!(
            migrate(&mut conn),
            Err(MigrationError::TooNew { .. })
        ));
    }
}
