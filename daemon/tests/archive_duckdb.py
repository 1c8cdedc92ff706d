"""DuckDB's view of a `trajaird archive` folder, for daemon/tests/archive_cli.rs.

Usage: python archive_duckdb.py ARCHIVE_DIR -> one JSON object on stdout:
- "tables": every table's rows as DuckDB reads them (hive partitions on), by site then
  file order, times as epoch microseconds, blobs as lowercase hex, the date as text;
- "schemas": each table's column names and DuckDB types;
- "readme": the rows of README's query (fixes and frames per site and hour);
- "join": predictions joined with their scores, per site and model.
"""
import json
import sys

import duckdb

TABLES = ["frames", "fixes", "predictions", "scores", "metar", "identities"]

# README.md ("Archive"): the query over two sites' archives, exactly as shown there.
README_QUERY = """
WITH fixes AS (
    SELECT site, date_trunc('hour', time) AS hour, count(*) AS fixes, count(DISTINCT hex) AS aircraft
    FROM read_parquet('{dir}/fixes/*/*/*.parquet', hive_partitioning = true) GROUP BY ALL),
frames AS (
    SELECT site, date_trunc('hour', rx_time) AS hour, count(*) AS frames
    FROM read_parquet('{dir}/frames/*/*/*.parquet', hive_partitioning = true) GROUP BY ALL)
SELECT site, strftime(hour, '%Y-%m-%d %H:%M') AS hour_utc, coalesce(fixes, 0) AS fixes,
       coalesce(aircraft, 0) AS aircraft, coalesce(frames, 0) AS frames
FROM fixes FULL JOIN frames USING (site, hour) ORDER BY site, hour
"""

JOIN_QUERY = """
SELECT p.site, p.model_id, count(*) AS predictions, count(s.ade_km) AS scored,
       min(s.ade_km) AS min_ade_km, max(s.fde_km) AS max_fde_km,
       epoch_us(min(p.t0)) AS first_t0, epoch_us(max(p.t0)) AS last_t0
FROM read_parquet('{dir}/predictions/*/*/*.parquet', hive_partitioning = true) p
LEFT JOIN read_parquet('{dir}/scores/*/*/*.parquet', hive_partitioning = true) s
    USING (site, date, model_id, seed, t0)
GROUP BY ALL ORDER BY ALL
"""


def rows(con, sql):
    return [list(r) for r in con.execute(sql).fetchall()]


def main():
    root = sys.argv[1]
    con = duckdb.connect()
    # Results must not depend on the machine's time zone (date_trunc of a TIMESTAMPTZ).
    con.execute("SET TimeZone = 'UTC'")
    out = {"tables": {}, "schemas": {}}
    for table in TABLES:
        source = f"read_parquet('{root}/{table}/*/*/*.parquet', hive_partitioning = true, file_row_number = true)"
        described = con.execute(f"DESCRIBE SELECT * FROM {source}").fetchall()
        names = [(d[0], d[1]) for d in described if d[0] != "file_row_number"]
        out["schemas"][table] = names
        select = []
        for name, kind in names:
            if kind.startswith("TIMESTAMP"):
                select.append(f'epoch_us("{name}")')
            elif kind == "BLOB":
                select.append(f'lower(hex("{name}"))')
            elif kind == "DATE":
                select.append(f'CAST("{name}" AS VARCHAR)')
            else:
                select.append(f'"{name}"')
        out["tables"][table] = rows(con, f"SELECT {', '.join(select)} FROM {source} ORDER BY site, file_row_number")
    out["readme"] = rows(con, README_QUERY.format(dir=root))
    out["join"] = rows(con, JOIN_QUERY.format(dir=root))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
