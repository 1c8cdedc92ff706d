//! Storage of predictions and live-accuracy scores in the recorder's SQLite database.
//!
//! [`MIGRATION_SQL`] is this module's migration, appended to the recorder's ordered list
//! (`store::schema::MIGRATIONS`; conventions there: UTC Unix seconds as REAL, addresses as
//! INTEGER). Predicted points are stored as a little-endian f32 BLOB `[sample][point][xyz]`
//! (km, runway frame): 5 x 12 x 3 x 4 = 720 bytes a row, about 2 MB an hour for 1 aircraft.
use crate::records::{PredictionRow, ScoreRow, Track12};
use rusqlite::{params, Connection};

pub const MIGRATION_DESCRIPTION: &str = "predict: predictions (model id, seed, wind used) and live accuracy scores";
pub const MIGRATION_SQL: &str = r#"
CREATE TABLE predictions (
    id INTEGER PRIMARY KEY,
    t0 REAL NOT NULL,               -- last observed second of the window, UTC Unix seconds
    address INTEGER NOT NULL,       -- 24-bit address (bit 24 set for non-ICAO)
    scene_agents INTEGER NOT NULL,  -- agents predicted together (GAT scene)
    model_id TEXT NOT NULL,
    seed INTEGER NOT NULL,          -- latent generator seed of the scene
    samples INTEGER NOT NULL,
    wind_x REAL NOT NULL,           -- runway-frame wind the model was given, m/s
    wind_y REAL NOT NULL,
    wind_status TEXT NOT NULL CHECK (wind_status IN ('fresh', 'stale', 'missing')),
    wind_age_s REAL,                -- age of the METAR used, NULL when missing
    points BLOB NOT NULL            -- f32 LE [sample][12][x,y,z] km, runway frame
);
CREATE INDEX predictions_t0 ON predictions (t0);

CREATE TABLE prediction_scores (
    id INTEGER PRIMARY KEY,
    t0 REAL NOT NULL,
    model_id TEXT NOT NULL,
    seed INTEGER NOT NULL,
    agents INTEGER NOT NULL,
    agents_scored INTEGER NOT NULL, -- agents whose following 120 s were all observed
    ade_km REAL NOT NULL,           -- best-of-N (scene-joint) ADE, 3-D
    fde_km REAL NOT NULL            -- FDE of that sample
);
CREATE INDEX prediction_scores_t0 ON prediction_scores (t0);
"#;

pub fn encode_points(points: &[Track12]) -> Vec<u8> {
    let mut out = Vec::with_capacity(points.len() * 12 * 3 * 4);
    for sample in points {
        for p in sample {
            for v in p {
                out.extend_from_slice(&(*v as f32).to_le_bytes());
            }
        }
    }
    out
}

#[cfg(test)]
pub fn decode_points(blob: &[u8]) -> Option<Vec<Track12>> {
    const SAMPLE_BYTES: usize = 12 * 3 * 4;
    if !blob.len().is_multiple_of(SAMPLE_BYTES) {
        return None;
    }
    Some(
        blob.chunks_exact(SAMPLE_BYTES)
            .map(|s| {
                let mut t = [[0.0; 3]; 12];
                for (i, c) in s.chunks_exact(4).enumerate() {
                    t[i / 3][i % 3] = f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
                }
                t
            })
            .collect(),
    )
}

/// Inserts rows inside the caller's transaction (the writer batches them with the rest).
pub fn insert(conn: &Connection, predictions: &[PredictionRow], scores: &[ScoreRow]) -> rusqlite::Result<()> {
    insert_into(conn, "predictions", None, predictions, scores)
}

/// [`insert`] with the predictions going to `table` (the store writer's period table,
/// `store::periods`) with ids from `first_id` on (`None`: SQLite's).
pub fn insert_into(conn: &Connection, table: &str, first_id: Option<i64>, predictions: &[PredictionRow], scores: &[ScoreRow]) -> rusqlite::Result<()> {
    let mut p = conn.prepare_cached(&format!(
        "INSERT INTO {table} (id, t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, wind_age_s, points)
         VALUES (?12, ?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)"
    ))?;
    for (k, r) in predictions.iter().enumerate() {
        p.execute(params![
            r.t0,
            r.address,
            r.scene_agents as i64,
            r.model_id,
            r.seed as i64,
            r.samples as i64,
            r.wind[0],
            r.wind[1],
            r.wind_status.name(),
            r.wind_age_s,
            encode_points(&r.points),
            first_id.map(|id| id + k as i64)
        ])?;
    }
    let mut s = conn.prepare_cached(
        "INSERT INTO prediction_scores (t0, model_id, seed, agents, agents_scored, ade_km, fde_km) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
    )?;
    for r in scores {
        s.execute(params![r.t0, r.model_id, r.seed as i64, r.agents as i64, r.agents_scored as i64, r.ade_km, r.fde_km])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::WindStatus;

    #[test]
    fn rows_round_trip_through_sqlite_and_bad_rows_are_refused() {
        let conn = Connection::open_in_memory().unwrap();
        conn.execute_batch(MIGRATION_SQL).unwrap();
        let mut pts = [[0.0; 3]; 12];
        for (k, p) in pts.iter_mut().enumerate() {
            *p = [k as f64 * 0.5, -0.25, 0.6875];
        }
        let row = PredictionRow {
            t0: 1_765_760_000.0,
            address: 0xA1279F,
            scene_agents: 2,
            model_id: "m".into(),
            seed: 42,
            samples: 2,
            wind: [-3.0, 1.5],
            wind_status: WindStatus::Stale,
            wind_age_s: Some(4000.0),
            points: vec![pts, pts],
        };
        let score = ScoreRow { t0: 1_765_760_000.0, model_id: "m".into(), seed: 42, agents: 2, agents_scored: 1, ade_km: 0.5, fde_km: 1.5 };
        let tx = conn.unchecked_transaction().unwrap();
        insert(&tx, std::slice::from_ref(&row), &[score]).unwrap();
        tx.commit().unwrap();
        let (addr, status, blob): (u32, String, Vec<u8>) =
            conn.query_row("SELECT address, wind_status, points FROM predictions", [], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).unwrap();
        assert_eq!((addr, status.as_str()), (0xA1279F, "stale"));
        assert_eq!(decode_points(&blob).unwrap(), row.points);
        let ade: f64 = conn.query_row("SELECT ade_km FROM prediction_scores", [], |r| r.get(0)).unwrap();
        assert_eq!(ade, 0.5);
        assert!(conn.execute("INSERT INTO predictions (t0, address, scene_agents, model_id, seed, samples, wind_x, wind_y, wind_status, points) VALUES (0,0,0,'',0,0,0,0,'windy',x'')", []).is_err());
        assert!(decode_points(&[0u8; 7]).is_none());
    }
}
