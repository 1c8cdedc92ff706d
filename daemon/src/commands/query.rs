//! `trajaird query --db FILE --from T --to T [--hex H] [--what frames|fixes|predictions|metar]
//! [--format jsonl|csv]`: a table's rows in a time range, streamed to stdout (issue 13).
//! JSON lines carry the columns by name; CSV has a header line, RFC 4180 quoting, and
//! prediction points as a JSON array in one field.
use std::io::Write;

use anyhow::Context;
use serde_json::Value;

use crate::commands::export::DbRange;
use crate::store::query::{columns, parse_hex, Cell, CellBatch, Query, QueryError, QueryTable};
use crate::store::read::Reader;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OutputFormat {
    Jsonl,
    Csv,
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub range: DbRange,
    /// One aircraft, as tar1090 writes it (`a1b2c3`, `~a1b2c3` for non-ICAO).
    #[arg(long)]
    pub hex: Option<String>,
    #[arg(long, value_enum, default_value_t = QueryTable::Fixes)]
    pub what: QueryTable,
    #[arg(long, value_enum, default_value_t = OutputFormat::Jsonl)]
    pub format: OutputFormat,
}

fn csv_field(v: &Value) -> String {
    let text = match v {
        Value::Null => return String::new(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (from, to) = args.range.seconds()?;
    let address = match &args.hex {
        Some(h) => Some(parse_hex(h).with_context(|| format!("--hex {h:?} is not an address (6 hex digits, ~ for non-ICAO)"))?),
        None => None,
    };
    let needed = if matches!(args.what, QueryTable::Predictions | QueryTable::Scores) { 2 } else { 1 };
    let reader = Reader::open(&args.range.db, needed, "predictions")?;
    let names = columns(args.what);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    if args.format == OutputFormat::Csv {
        writeln!(out, "{}", names.join(","))?;
    }
    let format = args.format;
    // Each JSON line is an object with the columns' names in sorted order (as a serde_json
    // map writes them), written field by field: a map built per record cost more than the
    // query itself on a busy hour.
    let mut sorted: Vec<usize> = (0..names.len()).collect();
    sorted.sort_by_key(|&i| names[i]);
    let keys: Vec<String> = names.iter().map(|n| serde_json::to_string(n).expect("a column name is a plain string")).collect();
    let query = Query { table: args.what, from, to, address };
    let result = if args.what == QueryTable::Frames && format == OutputFormat::Jsonl {
        // The frames' lines from cells (a full-rate hour is a million of them): the same bytes
        // as the values' below, without building them, formatted on this thread while
        // another reads the database.
        frames_jsonl(reader, &query, |cells| write_object(&mut out, &sorted, &keys, |out, i| cells[i].write_json(out)))
    } else {
        reader.query(&query, |record| match format {
        OutputFormat::Jsonl => write_object(&mut out, &sorted, &keys, |out, i| Ok(serde_json::to_writer(out, &record[i])?)),
        OutputFormat::Csv => {
            let line: Vec<String> = record.iter().map(csv_field).collect();
            writeln!(out, "{}", line.join(","))
        }
        })
    };
    let rows = match result {
        Ok(n) => n,
        // A reader that closed its end (`| head`) is a normal end, not an error.
        Err(QueryError::Output(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        Err(e) => return Err(e.into()),
    };
    match out.flush() {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        r => r?,
    }
    tracing::info!(rows, "query done");
    Ok(())
}

/// Records a batch between the reading and the formatting thread: large enough that the
/// hand-over is rare, small enough that the two overlap from the start.
const BATCH_RECORDS: usize = 4096;

/// The frames query in two threads: a scoped thread steps the database and copies the
/// records into [`CellBatch`]es, this one hands each record to `line`. Batches go back for
/// reuse, so memory stays at a few batches whatever the range. If `line` fails (a closed
/// pipe), the reader stops at its next batch and `line`'s error is returned.
fn frames_jsonl(reader: Reader, query: &Query, mut line: impl FnMut(&[Cell<'_>; 8]) -> std::io::Result<()>) -> Result<u64, QueryError> {
    use std::sync::mpsc::sync_channel;
    let (full_tx, full_rx) = sync_channel::<CellBatch>(2);
    let (empty_tx, empty_rx) = sync_channel::<CellBatch>(4);
    std::thread::scope(|scope| {
        let producer = scope.spawn(move || {
            let stopped = || std::io::Error::new(std::io::ErrorKind::BrokenPipe, "the formatting side stopped");
            let mut batch = CellBatch::default();
            let n = reader.query_frame_cells(query, |cells| {
                batch.push(cells);
                if batch.len() >= BATCH_RECORDS {
                    let mut next = empty_rx.try_recv().unwrap_or_default();
                    next.clear();
                    full_tx.send(std::mem::replace(&mut batch, next)).map_err(|_| stopped())?;
                }
                Ok(())
            })?;
            if !batch.is_empty() {
                full_tx.send(batch).map_err(|_| QueryError::Output(stopped()))?;
            }
            Ok(n)
        });
        let mut written = Ok(());
        for batch in full_rx.iter() {
            written = (0..batch.len()).try_for_each(|i| line(&batch.record(i)));
            if written.is_err() {
                break;
            }
            let _ = empty_tx.try_send(batch);
        }
        // Dropping the receiver ends a reader still sending.
        drop(full_rx);
        let read = producer.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        match written {
            Err(e) => Err(QueryError::Output(e)),
            Ok(()) => read,
        }
    })
}

/// One JSON line: the columns in `sorted` order under their quoted `keys`, each value
/// written by `value(out, column)`.
fn write_object<W: Write>(out: &mut W, sorted: &[usize], keys: &[String], mut value: impl FnMut(&mut W, usize) -> std::io::Result<()>) -> std::io::Result<()> {
    out.write_all(b"{")?;
    for (k, &i) in sorted.iter().enumerate() {
        if k > 0 {
            out.write_all(b",")?;
        }
        out.write_all(keys[i].as_bytes())?;
        out.write_all(b":")?;
        value(out, i)?;
    }
    out.write_all(b"}\n")
}
