"""Apache Spark's view of a `trajaird archive` folder, for daemon/tests/archive_cli.rs: the
same JSON as archive_duckdb.py's "tables", "schemas" (names only) and "readme", so the test
can hold Spark's reading to DuckDB's (which it holds to `trajaird query`).

Usage: python archive_spark.py ARCHIVE_DIR -> one JSON object on stdout. Spark (PySpark
from PyPI, local mode, one core) reads the Parquet files as they are, with partition
discovery of the `site=`/`date=` folders; times are given as epoch microseconds
(`unix_micros`), blobs as lowercase hex, the date as text, rows by site then file row
(`_metadata.row_index`), the session time zone UTC.
"""
import json
import sys

from pyspark.sql import SparkSession

TABLES = ["frames", "fixes", "predictions", "scores", "metar", "identities"]

# README.md ("Archive")'s DuckDB query, in Spark SQL: fixes and frames per site and hour.
README_QUERY = """
WITH f AS (
    SELECT site, date_trunc('hour', time) AS hour, count(*) AS fixes, count(DISTINCT hex) AS aircraft
    FROM fixes GROUP BY site, date_trunc('hour', time)),
r AS (
    SELECT site, date_trunc('hour', rx_time) AS hour, count(*) AS frames
    FROM frames GROUP BY site, date_trunc('hour', rx_time))
SELECT coalesce(f.site, r.site) AS site, date_format(coalesce(f.hour, r.hour), 'yyyy-MM-dd HH:mm') AS hour_utc,
       coalesce(fixes, 0) AS fixes, coalesce(aircraft, 0) AS aircraft, coalesce(frames, 0) AS frames
FROM f FULL JOIN r ON f.site = r.site AND f.hour = r.hour
ORDER BY 1, 2
"""


def main():
    root = sys.argv[1]
    spark = (
        SparkSession.builder.master("local[1]")
        .appName("trajaird-archive-check")
        .config("spark.sql.session.timeZone", "UTC")
        .config("spark.ui.enabled", "false")
        .config("spark.sql.shuffle.partitions", "1")
        .getOrCreate()
    )
    spark.sparkContext.setLogLevel("ERROR")
    out = {"tables": {}, "schemas": {}}
    for table in TABLES:
        df = spark.read.option("basePath", f"{root}/{table}").parquet(f"{root}/{table}")
        df.createOrReplaceTempView(table)
        fields = [(f.name, f.dataType.simpleString()) for f in df.schema.fields]
        out["schemas"][table] = [name for name, _ in fields]
        select = []
        for name, kind in fields:
            if kind.startswith("timestamp"):
                select.append(f"unix_micros(`{name}`)")
            elif kind == "binary":
                select.append(f"lower(hex(`{name}`))")
            elif kind == "date":
                select.append(f"CAST(`{name}` AS STRING)")
            else:
                select.append(f"`{name}`")
        rows = df.selectExpr(*select, "_metadata.row_index AS row_index").orderBy("site", "row_index").drop("row_index").collect()
        out["tables"][table] = [list(r) for r in rows]
    out["readme"] = [list(r) for r in spark.sql(README_QUERY).collect()]
    spark.stop()
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
