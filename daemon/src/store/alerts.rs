//! Storage of the live conflict alerts and the ACAS resolution advisories seen (issue 15)
//! in the recorder's SQLite database.
//!
//! [`MIGRATION_SQL`] is this module's migration, appended to `store::schema::MIGRATIONS`.
//! An alert is one row, keyed by its pair and opening tick: the predict loop sends the
//! whole row each time it changes (opened, updated each tick while up, closed, scored) and
//! the writer upserts it, so the row always holds the alert's last state.
use crate::alerts::live::AlertRow;
use rusqlite::{params, Connection};

pub const MIGRATION_DESCRIPTION: &str = "alerts: live conflict advisories (opened, updated, closed, highest level, probability, pair, model) and their scores; acas_ra: ACAS RA reports seen";
pub const MIGRATION_SQL: &str = r#"
CREATE TABLE alerts (
    id INTEGER PRIMARY KEY,
    address_a INTEGER NOT NULL,     -- the pair, lower address first (bit 24 set for non-ICAO)
    address_b INTEGER NOT NULL,
    opened_time REAL NOT NULL,      -- tick it rose at (the scene's last observed second), UTC Unix s
    updated_time REAL NOT NULL,     -- last tick it was up
    closed_time REAL,               -- NULL while open
    level TEXT NOT NULL,            -- the level now (the last one, once closed)
    highest_level TEXT NOT NULL,
    probability REAL NOT NULL,      -- the current level's probability
    max_probability REAL NOT NULL,  -- the highest probability at any tick while up
    time_to_loss_s INTEGER,         -- median predicted seconds to loss of the level's volume
    closest_t_s INTEGER NOT NULL,   -- predicted closest approach (closest sample): seconds ahead,
    closest_horizontal_m REAL NOT NULL,  -- and the separations then
    closest_vertical_m REAL NOT NULL,
    model_id TEXT NOT NULL,
    scored INTEGER NOT NULL DEFAULT 0,   -- 1 once 120 s after opening have passed
    lost INTEGER,                   -- the pair really lost the first level's volume within them
    loss_time REAL,                 -- the first observed second inside it
    seen_s INTEGER,                 -- seconds of those 121 with both aircraft observed
    UNIQUE (address_a, address_b, opened_time)
);
CREATE INDEX alerts_opened_time ON alerts (opened_time);

-- Every ACAS resolution advisory report decoded (ES TC 28/2, DF16 VDS 3,0, DF20/21 BDS 3,0).
CREATE TABLE acas_ra (
    id INTEGER PRIMARY KEY,
    time REAL NOT NULL,             -- frame read, UTC Unix s
    address INTEGER NOT NULL,       -- the reporting aircraft
    df INTEGER NOT NULL,            -- downlink format that carried it
    ara INTEGER NOT NULL,           -- active RAs, 14 bits (MB 9-22)
    rac INTEGER NOT NULL,           -- RACs received, 4 bits
    rat INTEGER NOT NULL,           -- RA terminated
    mte INTEGER NOT NULL,           -- multiple threat encounter
    tti INTEGER NOT NULL,           -- threat type indicator (0 none, 1 address, 2 position)
    advisory TEXT NOT NULL CHECK (advisory IN ('none', 'single', 'multiple_threats')),
    active TEXT NOT NULL,           -- ARA and RAC bits set, by name, comma-separated
    threat_address INTEGER,         -- TTI 1
    threat_altitude_ft INTEGER,     -- TTI 2
    threat_range_nm REAL,
    threat_bearing_deg REAL
);
CREATE INDEX acas_ra_time ON acas_ra (time);
"#;

pub const CALIBRATED_DESCRIPTION: &str = "alerts.calibrated_probability: the level's probability through its calibration (issue 15)";
pub const CALIBRATED_SQL: &str = r#"
-- The current level's probability through the level's calibration for the model, NULL
-- when the level has none for it (alerts::calibration).
ALTER TABLE alerts ADD COLUMN calibrated_probability REAL;
"#;

/// Inserts ACAS RA rows inside the caller's transaction.
pub fn insert_acas(conn: &Connection, rows: &[crate::records::AcasRaRow]) -> rusqlite::Result<()> {
    let mut s = conn.prepare_cached(
        "INSERT INTO acas_ra (time, address, df, ara, rac, rat, mte, tti, advisory, active, threat_address, threat_altitude_ft, threat_range_nm, threat_bearing_deg)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
    )?;
    for r in rows {
        s.execute(params![r.time, r.address, r.df, r.ara, r.rac, r.rat, r.mte, r.tti, r.advisory, r.active, r.threat_address, r.threat_altitude_ft, r.threat_range_nm, r.threat_bearing_deg])?;
    }
    Ok(())
}

/// Upserts rows inside the caller's transaction.
pub fn upsert(conn: &Connection, rows: &[AlertRow]) -> rusqlite::Result<()> {
    let mut s = conn.prepare_cached(
        "INSERT INTO alerts (address_a, address_b, opened_time, updated_time, closed_time, level, highest_level, probability, max_probability,
             time_to_loss_s, closest_t_s, closest_horizontal_m, closest_vertical_m, model_id, scored, lost, loss_time, seen_s, calibrated_probability)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17, ?18, ?19)
         ON CONFLICT (address_a, address_b, opened_time) DO UPDATE SET
             updated_time = excluded.updated_time, closed_time = excluded.closed_time, level = excluded.level,
             highest_level = excluded.highest_level, probability = excluded.probability, max_probability = excluded.max_probability,
             time_to_loss_s = excluded.time_to_loss_s, closest_t_s = excluded.closest_t_s,
             closest_horizontal_m = excluded.closest_horizontal_m, closest_vertical_m = excluded.closest_vertical_m,
             model_id = excluded.model_id, scored = excluded.scored, lost = excluded.lost, loss_time = excluded.loss_time,
             seen_s = excluded.seen_s, calibrated_probability = excluded.calibrated_probability",
    )?;
    for r in rows {
        s.execute(params![
            r.address_a,
            r.address_b,
            r.opened_time,
            r.updated_time,
            r.closed_time,
            r.level,
            r.highest_level,
            r.probability,
            r.max_probability,
            r.time_to_loss_s,
            r.closest_t_s,
            r.closest_horizontal_m,
            r.closest_vertical_m,
            r.model_id,
            r.scored,
            r.lost,
            r.loss_time,
            r.seen_s,
            r.calibrated_probability
        ])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_alert_is_one_row_holding_its_last_state() {
        let conn = Connection::open_in_memory().unwrap();
        conn.execute_batch(MIGRATION_SQL).unwrap();
        conn.execute_batch(CALIBRATED_SQL).unwrap();
        let mut row = AlertRow {
            address_a: 0xA1,
            address_b: 0xB2,
            opened_time: 100.0,
            updated_time: 100.0,
            closed_time: None,
            level: "advisory".into(),
            highest_level: "advisory".into(),
            probability: 0.2,
            max_probability: 0.2,
            calibrated_probability: Some(0.07),
            time_to_loss_s: Some(80),
            closest_t_s: 90,
            closest_horizontal_m: 120.0,
            closest_vertical_m: 10.0,
            model_id: "m".into(),
            scored: false,
            lost: None,
            loss_time: None,
            seen_s: None,
        };
        upsert(&conn, std::slice::from_ref(&row)).unwrap();
        row.updated_time = 130.0;
        row.closed_time = Some(131.0);
        row.highest_level = "warning".into();
        row.scored = true;
        row.lost = Some(true);
        row.loss_time = Some(170.0);
        row.seen_s = Some(121);
        upsert(&conn, std::slice::from_ref(&row)).unwrap();
        let mut other = row.clone();
        other.opened_time = 400.0;
        upsert(&conn, &[other]).unwrap();
        let n: i64 = conn.query_row("SELECT count(*) FROM alerts", [], |r| r.get(0)).unwrap();
        assert_eq!(n, 2, "two alerts of one pair, one row each");
        let (closed, highest, lost, loss, ttl): (Option<f64>, String, Option<bool>, Option<f64>, Option<u32>) = conn
            .query_row("SELECT closed_time, highest_level, lost, loss_time, time_to_loss_s FROM alerts WHERE opened_time = 100", [], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?)))
            .unwrap();
        assert_eq!((closed, highest.as_str(), lost, loss, ttl), (Some(131.0), "warning", Some(true), Some(170.0), Some(80)));
    }
}
