//! `trajaird archive --db FILE --day YYYY-MM-DD --out DIR [--site ID]`: one UTC day of a
//! recorder database as Apache Parquet files (issue 13, "past one box"), so that many
//! sites' years are queried on an engine that reads Parquet as it is (DuckDB, Spark, Trino).
//!
//! Format: the Apache Parquet file format (apache/parquet-format, `Format.md` and
//! `LogicalTypes.md`), written with the `parquet` crate's column writers: data pages v1,
//! zstd, only plain types: INT64, DOUBLE, BYTE_ARRAY (raw frame bytes), BYTE_ARRAY with
//! the STRING logical type (UTF8), times as INT64 TIMESTAMP(MICROS, isAdjustedToUTC=true)
//! rounded to the microsecond, and one standard three-level LIST of FLOAT (prediction
//! points). Every column is OPTIONAL (a NULL stays a NULL).
//!
//! Layout (Hive-style partitions, what Spark, Trino's Hive connector and DuckDB's
//! `hive_partitioning` read): `DIR/<table>/site=<SITE>/date=<YYYY-MM-DD>/part-0.parquet`,
//! tables `frames`, `fixes`, `predictions`, `scores`, `metar`, `identities`. SITE is the
//! stored site's airport (table `sites`, `site::SiteDescription::airport`) in effect at each
//! row's time, or `--site`; each file also has it as its first column, `site`. The columns
//! after it are `trajaird query`'s (`store::query::columns`), read through the query layer,
//! so both storage tiers (rows and compacted chunks) archive alike.
//!
//! Streaming: rows go from the query straight into column buffers, written out as a row
//! group every [`row_group_rows`] rows, so memory is bounded by a row group whatever the
//! day holds. A file is written as `part-0.parquet.partial` and renamed when complete, so
//! a reader never sees half a file and a new archive of the same day replaces the old one.
//! A day without rows gives zero-row files (the schema, no row group), so "archived,
//! nothing recorded" differs from "not archived"; the command says so on stderr.
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, LogicalType, Repetition, TimeUnit, Type as PhysicalType, ZstdLevel};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, FloatType, Int64Type};
use parquet::errors::ParquetError;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::{ColumnPath, Type};
use serde_json::Value;

use crate::store::query::{columns, Query, QueryError, QueryTable};
use crate::store::read::{ReadError, Reader};

#[derive(clap::Args)]
#[command(after_help = "Tables: frames, fixes, predictions, scores, metar, identities, each with the column `site` \
then `trajaird query --what TABLE`'s columns (times as UTC timestamps, microseconds). Prints one JSON line per file \
written (table, site, date, rows, bytes, path). A day without rows gives zero-row files, and says so.")]
pub struct Args {
    /// The recorder's SQLite database (read-only; archive a day that is over).
    #[arg(long)]
    pub db: PathBuf,
    /// The UTC day, YYYY-MM-DD: the rows of [D 00:00, D+1 00:00) UTC.
    #[arg(long)]
    pub day: String,
    /// The archive's root folder (created): DIR/<table>/site=<SITE>/date=<D>/part-0.parquet;
    /// the day's files replace the ones an earlier archive of it wrote.
    #[arg(long)]
    pub out: PathBuf,
    /// The site id to write instead of the stored site's airport (needed when the database
    /// stores no site): 1 to 32 letters, digits, '-' or '_'.
    #[arg(long)]
    pub site: Option<String>,
}

/// The tables archived, with their folder names.
pub const TABLES: [(QueryTable, &str); 6] = [
    (QueryTable::Frames, "frames"),
    (QueryTable::Fixes, "fixes"),
    (QueryTable::Predictions, "predictions"),
    (QueryTable::Scores, "scores"),
    (QueryTable::Metar, "metar"),
    (QueryTable::Identities, "identities"),
];

/// Rows of a row group: 65,536, fewer for predictions (a row carries up to 180 points).
pub fn row_group_rows(table: QueryTable) -> usize {
    match table {
        QueryTable::Predictions => 8192,
        _ => 65_536,
    }
}

/// Why an archive stopped (files it had started are removed).
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    #[error("--day {day:?} is not a UTC day as YYYY-MM-DD: {reason}")]
    Day { day: String, reason: String },
    #[error("{what} {id:?} cannot be a site id (1 to 32 letters, digits, '-' or '_': it names a folder){hint}")]
    SiteId { what: &'static str, id: String, hint: &'static str },
    #[error("{path}: the database stores no site (table `sites` is empty or older than schema 3): name the site with --site")]
    NoSite { path: String },
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Query(QueryError),
    #[error("{table}: the query layer's column {column:?} has no Parquet type in the archive")]
    UnknownColumn { table: &'static str, column: String },
    #[error("{table}, row {row} of the day: column {column}: {reason}")]
    Value { table: &'static str, row: u64, column: &'static str, reason: String },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: writing Parquet: {source}")]
    Parquet { path: String, source: ParquetError },
}

/// `[from, to)` UTC Unix seconds of a day written as YYYY-MM-DD (exactly: four-digit year,
/// two-digit month and day).
pub fn day_bounds(day: &str) -> Result<(f64, f64), ArchiveError> {
    let bad = |reason: &str| ArchiveError::Day { day: day.to_string(), reason: reason.to_string() };
    let b = day.as_bytes();
    let shape_ok = b.len() == 10 && b.iter().enumerate().all(|(i, c)| if i == 4 || i == 7 { *c == b'-' } else { c.is_ascii_digit() });
    if !shape_ok {
        return Err(bad("expected four digits, '-', two digits, '-', two digits (e.g. 2026-12-17)"));
    }
    let date: jiff::civil::Date = day.parse().map_err(|e: jiff::Error| bad(&e.to_string()))?;
    let start = date.duration_since(jiff::civil::Date::constant(1970, 1, 1)).as_secs() as f64;
    Ok((start, start + 86_400.0))
}

fn site_id_ok(id: &str) -> bool {
    (1..=32).contains(&id.len()) && id.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'-' || c == b'_')
}

/// The site in effect at a time: the last stored one that started at or before it (the
/// first one for rows before every start).
struct Sites(Vec<(f64, String)>);

impl Sites {
    fn at(&self, t: f64) -> &str {
        self.0.iter().rev().find(|(since, _)| *since <= t).or(self.0.first()).map_or("", |(_, id)| id.as_str())
    }
}

fn sites(reader: &Reader, db: &Path, forced: Option<&str>) -> Result<Sites, ArchiveError> {
    if let Some(id) = forced {
        if !site_id_ok(id) {
            return Err(ArchiveError::SiteId { what: "--site", id: id.to_string(), hint: "" });
        }
        return Ok(Sites(vec![(f64::NEG_INFINITY, id.to_string())]));
    }
    let stored = reader.sites()?;
    if stored.is_empty() {
        return Err(ArchiveError::NoSite { path: db.display().to_string() });
    }
    let mut out = Vec::with_capacity(stored.len());
    for (since, d) in stored {
        if !site_id_ok(&d.airport) {
            return Err(ArchiveError::SiteId { what: "the stored site's airport", id: d.airport, hint: "; name the site with --site" });
        }
        out.push((since, d.airport));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(Sites(out))
}

/// How a query column is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    /// UTC Unix seconds -> INT64 TIMESTAMP(MICROS, UTC).
    Time,
    Int,
    Real,
    Text,
    /// Hex in the query -> raw BYTE_ARRAY.
    Bytes,
    /// Nested arrays of numbers -> LIST<FLOAT>, flattened in order.
    Points,
}

/// The archive type of a query column, by its name (the same name means the same thing in
/// every table).
fn kind_of(name: &str) -> Option<Kind> {
    Some(match name {
        "rx_time" | "time" | "t0" | "fetch_time" | "obs_time" => Kind::Time,
        "device_ticks" | "signal" | "rs_errors" | "alt_baro_ft" | "alt_geom_ft" | "vert_rate_fpm" | "on_ground" | "scene_agents" | "seed" | "samples"
        | "parse_ok" | "wind_dir_deg" | "wind_speed_kt" | "wind_gust_kt" | "wind_variable" | "agents" | "agents_scored" | "has_samples" => Kind::Int,
        "rssi" | "lat" | "lon" | "gs_kt" | "track_deg" | "wind_x" | "wind_y" | "wind_age_s" | "ade_km" | "fde_km" => Kind::Real,
        "format" | "kind" | "hex" | "source_kind" | "model_id" | "wind_status" | "station" | "raw" | "parse_error" | "callsign" | "category" | "squawk" => Kind::Text,
        "bytes" => Kind::Bytes,
        "points" => Kind::Points,
        _ => return None,
    })
}

/// The Parquet schema of a table: `site` then the query's columns.
fn schema(table: &'static str, names: &[&'static str], kinds: &[Kind]) -> Result<Type, ParquetError> {
    let primitive = |name: &str, physical, logical: Option<LogicalType>| {
        Type::primitive_type_builder(name, physical).with_repetition(Repetition::OPTIONAL).with_logical_type(logical).build().map(Arc::new)
    };
    let mut fields = vec![Type::primitive_type_builder("site", PhysicalType::BYTE_ARRAY)
        .with_repetition(Repetition::REQUIRED)
        .with_logical_type(Some(LogicalType::String))
        .build()
        .map(Arc::new)?];
    for (name, kind) in names.iter().zip(kinds) {
        fields.push(match kind {
            Kind::Time => primitive(name, PhysicalType::INT64, Some(LogicalType::timestamp(true, TimeUnit::MICROS)))?,
            Kind::Int => primitive(name, PhysicalType::INT64, None)?,
            Kind::Real => primitive(name, PhysicalType::DOUBLE, None)?,
            Kind::Text => primitive(name, PhysicalType::BYTE_ARRAY, Some(LogicalType::String))?,
            Kind::Bytes => primitive(name, PhysicalType::BYTE_ARRAY, None)?,
            // LogicalTypes.md, Lists: <optional> group <name> (LIST) { repeated group list { <element> } }.
            Kind::Points => {
                let element = Type::primitive_type_builder("element", PhysicalType::FLOAT).with_repetition(Repetition::REQUIRED).build()?;
                let list = Type::group_type_builder("list").with_repetition(Repetition::REPEATED).with_fields(vec![Arc::new(element)]).build()?;
                Arc::new(
                    Type::group_type_builder(name)
                        .with_repetition(Repetition::OPTIONAL)
                        .with_logical_type(Some(LogicalType::List))
                        .with_fields(vec![Arc::new(list)])
                        .build()?,
                )
            }
        });
    }
    Type::group_type_builder(table).with_fields(fields).build()
}

/// zstd (level 3) for every column; dictionaries for the columns that repeat (strings,
/// integers) but not for the numbers that rarely do (times, reals, points), whose
/// dictionary only adds its indices to the values: without them the ulss7 day is 9 %
/// smaller and a prediction 35 % (README, "Archive").
fn properties(names: &[&str], kinds: &[Kind]) -> Result<WriterProperties, ParquetError> {
    let mut b = WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::try_new(3)?));
    for (name, kind) in names.iter().zip(kinds) {
        let path = match kind {
            Kind::Points => vec![name.to_string(), "list".into(), "element".into()],
            Kind::Real | Kind::Time => vec![name.to_string()],
            _ => continue,
        };
        b = b.set_column_dictionary_enabled(ColumnPath::new(path), false);
    }
    Ok(b.build())
}

/// One column's values of the row group being filled.
enum Buffer {
    Int(Vec<i64>),
    Real(Vec<f64>),
    Bytes(Vec<ByteArray>),
    /// Values and repetition levels of a LIST<FLOAT>.
    Floats(Vec<f32>, Vec<i16>),
}

struct Column {
    kind: Kind,
    defs: Vec<i16>,
    buf: Buffer,
}

fn hex_bytes(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) || !s.is_ascii() {
        return None;
    }
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).ok()).collect()
}

fn flatten(v: &Value, out: &mut Vec<f32>) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|i| flatten(i, out)),
        Value::Number(n) => n.as_f64().map(|x| out.push(x as f32)).ok_or_else(|| format!("{n} is not a number")),
        other => Err(format!("{other} in the points (expected nested arrays of numbers)")),
    }
}

/// UTC Unix seconds -> microseconds, rounded.
fn micros(t: f64) -> Option<i64> {
    let us = (t * 1e6).round();
    (us.is_finite() && us.abs() < 9.0e18).then_some(us as i64)
}

impl Column {
    fn new(kind: Kind) -> Column {
        let buf = match kind {
            Kind::Time | Kind::Int => Buffer::Int(Vec::new()),
            Kind::Real => Buffer::Real(Vec::new()),
            Kind::Text | Kind::Bytes => Buffer::Bytes(Vec::new()),
            Kind::Points => Buffer::Floats(Vec::new(), Vec::new()),
        };
        Column { kind, defs: Vec::new(), buf }
    }

    /// Appends one row's value; Err is why it does not fit the column.
    fn push(&mut self, v: &Value) -> Result<(), String> {
        if v.is_null() {
            self.defs.push(0);
            if let Buffer::Floats(_, reps) = &mut self.buf {
                reps.push(0);
            }
            return Ok(());
        }
        match (&mut self.buf, self.kind) {
            (Buffer::Int(out), Kind::Time) => out.push(v.as_f64().and_then(micros).ok_or_else(|| format!("{v} is not a time in Unix seconds"))?),
            // a flag (`has_samples`) is 0 or 1, like the tables' own flags (`on_ground`)
            (Buffer::Int(out), _) => out.push(v.as_i64().or_else(|| v.as_bool().map(i64::from)).ok_or_else(|| format!("{v} is not an integer"))?),
            (Buffer::Real(out), _) => out.push(v.as_f64().ok_or_else(|| format!("{v} is not a number"))?),
            (Buffer::Bytes(out), Kind::Bytes) => {
                let text = v.as_str().ok_or_else(|| format!("{v} is not hex bytes"))?;
                out.push(ByteArray::from(hex_bytes(text).ok_or_else(|| format!("{text:?} is not hex bytes"))?));
            }
            (Buffer::Bytes(out), _) => out.push(ByteArray::from(match v {
                Value::String(s) => s.as_bytes().to_vec(),
                // SQLite's dynamic typing: a number in a TEXT column keeps its JSON text.
                other => other.to_string().into_bytes(),
            })),
            (Buffer::Floats(values, reps), _) => {
                let start = values.len();
                flatten(v, values)?;
                let n = values.len() - start;
                if n == 0 {
                    // An empty list: defined up to the list, no element.
                    self.defs.push(1);
                    reps.push(0);
                    return Ok(());
                }
                self.defs.extend(std::iter::repeat_n(2, n));
                reps.push(0);
                reps.extend(std::iter::repeat_n(1, n - 1));
                return Ok(());
            }
        }
        self.defs.push(1);
        Ok(())
    }

    fn clear(&mut self) {
        self.defs.clear();
        match &mut self.buf {
            Buffer::Int(v) => v.clear(),
            Buffer::Real(v) => v.clear(),
            Buffer::Bytes(v) => v.clear(),
            Buffer::Floats(v, r) => {
                v.clear();
                r.clear();
            }
        }
    }
}

/// One Parquet file being written: a table's rows of one site on the day.
struct TableWriter {
    site: String,
    path: PathBuf,
    partial: PathBuf,
    writer: Option<SerializedFileWriter<BufWriter<File>>>,
    site_column: Vec<ByteArray>,
    columns: Vec<Column>,
    rows: u64,
    group_rows: usize,
}

/// What one finished file holds.
#[derive(Debug, serde::Serialize)]
pub struct Written {
    pub table: &'static str,
    pub site: String,
    pub date: String,
    pub rows: u64,
    pub bytes: u64,
    pub path: PathBuf,
}

impl TableWriter {
    fn create(out: &Path, table: &'static str, site: &str, day: &str, (schema, properties): (Arc<Type>, Arc<WriterProperties>), kinds: &[Kind], group_rows: usize) -> Result<TableWriter, ArchiveError> {
        let dir = out.join(table).join(format!("site={site}")).join(format!("date={day}"));
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| ArchiveError::Io { path, source }
        };
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let path = dir.join("part-0.parquet");
        let partial = dir.join("part-0.parquet.partial");
        let file = File::create(&partial).map_err(io(&partial))?;
        let parquet_error = |source| ArchiveError::Parquet { path: partial.display().to_string(), source };
        let mut writer = SerializedFileWriter::new(BufWriter::with_capacity(1 << 20, file), schema, properties).map_err(parquet_error)?;
        for (key, value) in [("trajaird.table", table), ("trajaird.site", site), ("trajaird.date", day), ("trajaird.version", env!("CARGO_PKG_VERSION"))] {
            writer.append_key_value_metadata(KeyValue::new(key.to_string(), value.to_string()));
        }
        Ok(TableWriter {
            site: site.to_string(),
            path,
            partial,
            writer: Some(writer),
            site_column: Vec::new(),
            columns: kinds.iter().map(|k| Column::new(*k)).collect(),
            rows: 0,
            group_rows,
        })
    }

    fn parquet_error(&self) -> impl Fn(ParquetError) -> ArchiveError + '_ {
        |source| ArchiveError::Parquet { path: self.partial.display().to_string(), source }
    }

    /// Appends a record (already checked to have one value a column).
    fn push(&mut self, table: &'static str, names: &[&'static str], record: &[Value]) -> Result<(), ArchiveError> {
        for ((column, value), name) in self.columns.iter_mut().zip(record).zip(names) {
            column.push(value).map_err(|reason| ArchiveError::Value { table, row: self.rows, column: name, reason })?;
        }
        self.site_column.push(ByteArray::from(self.site.as_bytes().to_vec()));
        self.rows += 1;
        if self.site_column.len() >= self.group_rows {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the buffered rows as one row group.
    fn flush(&mut self) -> Result<(), ArchiveError> {
        if self.site_column.is_empty() {
            return Ok(());
        }
        let err = |source| ArchiveError::Parquet { path: self.partial.display().to_string(), source };
        let Some(writer) = self.writer.as_mut() else { return Ok(()) };
        let mut group = writer.next_row_group().map_err(err)?;
        let missing = || err(ParquetError::General("fewer columns than the schema".into()));
        let mut site = group.next_column().map_err(err)?.ok_or_else(missing)?;
        site.typed::<ByteArrayType>().write_batch(&self.site_column, None, None).map_err(err)?;
        site.close().map_err(err)?;
        for column in &self.columns {
            let mut w = group.next_column().map_err(err)?.ok_or_else(missing)?;
            let defs = Some(column.defs.as_slice());
            match &column.buf {
                Buffer::Int(v) => w.typed::<Int64Type>().write_batch(v, defs, None),
                Buffer::Real(v) => w.typed::<DoubleType>().write_batch(v, defs, None),
                Buffer::Bytes(v) => w.typed::<ByteArrayType>().write_batch(v, defs, None),
                Buffer::Floats(v, reps) => w.typed::<FloatType>().write_batch(v, defs, Some(reps)),
            }
            .map_err(err)?;
            w.close().map_err(err)?;
        }
        group.close().map_err(err)?;
        self.site_column.clear();
        self.columns.iter_mut().for_each(Column::clear);
        Ok(())
    }

    /// Writes the last row group and the footer, then gives the file its final name.
    fn finish(mut self, table: &'static str, day: &str) -> Result<Written, ArchiveError> {
        self.flush()?;
        let writer = self.writer.take().ok_or_else(|| self.parquet_error()(ParquetError::General("closed twice".into())))?;
        let mut out = writer.into_inner().map_err(self.parquet_error())?;
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| ArchiveError::Io { path, source }
        };
        out.flush().map_err(io(&self.partial))?;
        out.get_ref().sync_all().map_err(io(&self.partial))?;
        drop(out);
        std::fs::rename(&self.partial, &self.path).map_err(io(&self.path))?;
        let bytes = std::fs::metadata(&self.path).map_err(io(&self.path))?.len();
        Ok(Written { table, site: self.site.clone(), date: day.to_string(), rows: self.rows, bytes, path: self.path.clone() })
    }
}

impl Drop for TableWriter {
    /// A file not finished (an error stopped the archive) is removed, not left half written.
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

/// Archives one table of the day: a file per site seen (the day's site when no rows).
fn archive_table(reader: &Reader, sites: &Sites, out: &Path, day: &str, (from, to): (f64, f64), table: QueryTable, name: &'static str) -> Result<Vec<Written>, ArchiveError> {
    let names = columns(table);
    let kinds = names
        .iter()
        .map(|n| kind_of(n).ok_or_else(|| ArchiveError::UnknownColumn { table: name, column: n.to_string() }))
        .collect::<Result<Vec<Kind>, _>>()?;
    // The first column is the row's time in every table: it says the row's site.
    if kinds.first() != Some(&Kind::Time) {
        return Err(ArchiveError::UnknownColumn { table: name, column: names.first().unwrap_or(&"").to_string() });
    }
    let format = (|| Ok::<_, ParquetError>((Arc::new(schema(name, names, &kinds)?), Arc::new(properties(names, &kinds)?))))()
        .map_err(|source| ArchiveError::Parquet { path: name.to_string(), source })?;
    let mut writers: Vec<TableWriter> = Vec::new();
    let mut failure: Option<ArchiveError> = None;
    let mut row = 0u64;
    let result = reader.query(&Query { table, from, to, address: None }, |record| {
        let step = (|| {
            if record.len() != names.len() {
                return Err(ArchiveError::Value { table: name, row, column: names[0], reason: format!("{} values for {} columns", record.len(), names.len()) });
            }
            let site = sites.at(record[0].as_f64().unwrap_or(from));
            let at = match writers.iter().position(|w| w.site == site) {
                Some(i) => i,
                None => {
                    writers.push(TableWriter::create(out, name, site, day, format.clone(), &kinds, row_group_rows(table))?);
                    writers.len() - 1
                }
            };
            writers[at].push(name, names, record)
        })();
        row += 1;
        step.map_err(|e| {
            failure = Some(e);
            std::io::Error::other("archive stopped")
        })
    });
    if let Some(e) = failure {
        return Err(e);
    }
    result.map_err(ArchiveError::Query)?;
    if writers.is_empty() {
        writers.push(TableWriter::create(out, name, sites.at(from), day, format, &kinds, row_group_rows(table))?);
    }
    writers.into_iter().map(|w| w.finish(name, day)).collect()
}

/// Archives the day of `db` under `out`; returns the files written.
pub fn archive(db: &Path, day: &str, out: &Path, site: Option<&str>) -> Result<Vec<Written>, ArchiveError> {
    let bounds = day_bounds(day)?;
    let reader = Reader::open(db, 2, "predictions")?;
    let sites = sites(&reader, db, site)?;
    let mut written = Vec::new();
    for (table, name) in TABLES {
        written.extend(archive_table(&reader, &sites, out, day, bounds, table, name)?);
    }
    Ok(written)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let written = archive(&args.db, &args.day, &args.out, args.site.as_deref())?;
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for w in &written {
        serde_json::to_writer(&mut out, w)?;
        out.write_all(b"\n")?;
    }
    let rows: u64 = written.iter().map(|w| w.rows).sum();
    if rows == 0 {
        tracing::warn!(day = %args.day, "no rows recorded on this day: zero-row files written");
    }
    tracing::info!(files = written.len(), rows, "archive done");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_query_column_has_an_archive_type() {
        for (table, name) in TABLES {
            for column in columns(table) {
                assert!(kind_of(column).is_some(), "{name}.{column}");
            }
            assert_eq!(kind_of(columns(table)[0]), Some(Kind::Time), "{name}: the first column is the row's time");
        }
    }

    #[test]
    fn day_bounds_are_utc_midnights_and_bad_days_are_refused() {
        assert_eq!(day_bounds("1970-01-02").unwrap(), (86_400.0, 172_800.0));
        // 2026-12-17T00:00:00Z.
        assert_eq!(day_bounds("2026-12-17").unwrap().0, 1_797_465_600.0);
        assert_eq!(day_bounds("2024-02-29").unwrap().0, 1_709_164_800.0);
        for bad in ["2026-13-01", "2025-02-29", "2026-12-1", "26-12-17", "2026/12/17", "2026-12-17T00:00", "", "yesterday", "２０２６-12-17"] {
            assert!(matches!(day_bounds(bad), Err(ArchiveError::Day { .. })), "{bad:?}");
        }
    }

    #[test]
    fn points_and_nulls_fill_the_list_levels() {
        let mut c = Column::new(Kind::Points);
        c.push(&serde_json::json!([[[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.5]]])).unwrap();
        c.push(&Value::Null).unwrap();
        c.push(&serde_json::json!([])).unwrap();
        c.push(&serde_json::json!([[7.25]])).unwrap();
        let Buffer::Floats(values, reps) = &c.buf else { panic!("a list column") };
        assert_eq!(values, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.5, 7.25]);
        assert_eq!(c.defs, [2, 2, 2, 2, 2, 2, 0, 1, 2]);
        assert_eq!(reps, &[0, 1, 1, 1, 1, 1, 0, 0, 0]);
        assert!(c.push(&serde_json::json!("0a0b")).is_err(), "a hex blob is not points");
    }

    #[test]
    fn values_that_do_not_fit_are_errors_not_panics() {
        assert!(Column::new(Kind::Int).push(&serde_json::json!(1.5)).is_err());
        assert!(Column::new(Kind::Time).push(&serde_json::json!("noon")).is_err());
        assert!(Column::new(Kind::Time).push(&serde_json::json!(1e300)).is_err());
        assert!(Column::new(Kind::Bytes).push(&serde_json::json!("abc")).is_err());
        assert!(Column::new(Kind::Bytes).push(&serde_json::json!("zz")).is_err());
        let mut t = Column::new(Kind::Time);
        t.push(&serde_json::json!(1_797_465_600.123_456_7)).unwrap();
        let Buffer::Int(v) = &t.buf else { panic!("an int column") };
        assert_eq!(v, &[1_797_465_600_123_457], "rounded to the nearest microsecond");
        assert!(!site_id_ok("../x") && !site_id_ok("") && !site_id_ok("K BTP") && site_id_ok("KBTP") && site_id_ok("site-2_b"));
    }
}
