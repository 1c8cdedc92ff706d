//! `trajaird decode`: a capture (file or stdin) to one JSON object per decoded message.
//!
//! `trajaird decode --format beast|avr|uat|gdl90 [--ref LAT,LON] FILE` (FILE `-` = stdin).
//! Bytes go through the core's push framers in 64 KiB chunks, Mode S frames through
//! `modes::decode`, UAT downlinks through `uat` (uplinks recognised and counted, not
//! decoded), GDL 90 messages through `gdl90`, and every
//! message through one `tracks::AircraftTable` so that `lat`/`lon` appear on each message
//! whose position the tracker resolved. Field names follow readsb / dump1090-fa's JSON
//! (`hex`, `type`, `df`, `tc`, `flight`, `category`, `squawk`, `alt_baro`, `alt_geom`, `gs`,
//! `track`, `baro_rate`, `geom_rate`, `lat`, `lon`, `rssi`, ...); `crc_fixed` is the number of
//! bits CRC repair flipped and `t` the capture time in seconds (12 MHz counter / 12e6) where
//! the format carries one. End of input prints one `{"summary":{...}}` object with framer,
//! decoder and tracker counters. Output is one buffered writer; nothing allocates per frame
//! except the JSON line buffer, which is reused.
use std::io::{BufWriter, Read, Write};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use trajair_core::cpr::LatLon;
use trajair_core::framing::{Frame, FrameKind, FramerStats, TICKS_PER_SECOND};
use trajair_core::modes::{self, DecodeOptions, ModeSError};
use trajair_core::tracks::{AircraftTable, TrackerConfig, NM_M};

mod json;
mod other_links;

/// Aircraft table capacity of the decode command (a power of two).
pub const TABLE_CAPACITY: usize = 1024;

pub use crate::input_format::InputFormat;

#[derive(clap::Args)]
pub struct Args {
    /// Input format.
    #[arg(long, value_enum)]
    pub format: InputFormat,
    /// Receiver position `LAT,LON` (degrees) for receiver-relative CPR decoding and range checks.
    #[arg(long = "ref", value_name = "LAT,LON", value_parser = parse_lat_lon)]
    pub reference: Option<LatLon>,
    /// Receiver range in NM for range checks and receiver-relative decoding (readsb --max-range).
    #[arg(long, default_value_t = 180.0)]
    pub max_range_nm: f64,
    /// Also repair two-bit errors in DF17/18 (off by default: more phantom decodes).
    #[arg(long)]
    pub fix_2bit: bool,
    /// Do not repair any CRC error.
    #[arg(long, conflicts_with = "fix_2bit")]
    pub no_fix: bool,
    /// Print only the summary object.
    #[arg(long)]
    pub summary_only: bool,
    /// Capture file, `-` for stdin.
    pub file: PathBuf,
}

fn parse_lat_lon(s: &str) -> Result<LatLon, String> {
    let (lat, lon) = s.split_once(',').ok_or_else(|| format!("expected LAT,LON, got {s:?}"))?;
    let lat: f64 = lat.trim().parse().map_err(|e| format!("latitude {lat:?}: {e}"))?;
    let lon: f64 = lon.trim().parse().map_err(|e| format!("longitude {lon:?}: {e}"))?;
    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
        return Err(format!("latitude {lat} outside -90..90"));
    }
    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
        return Err(format!("longitude {lon} outside -180..180"));
    }
    Ok(LatLon { lat, lon })
}

/// Decoder-side counters (the framers and the tracker keep their own).
#[derive(Debug, Default, Clone)]
pub struct DecodeCounts {
    pub messages_out: u64,
    pub mode_s_decoded: u64,
    /// Decoded Mode S messages per DF (0..=24).
    pub df: [u64; 25],
    /// Messages whose CRC was repaired, by number of bits (index 1 and 2).
    pub crc_repaired: [u64; 3],
    pub crc_rejected: u64,
    pub wrong_length: u64,
    pub unsupported_df: u64,
    pub positions: u64,
    pub uat_downlinks: u64,
    pub uat_uplinks: u64,
    pub uat_errors: u64,
    pub gdl90_messages: u64,
    pub gdl90_unknown: u64,
    pub gdl90_errors: u64,
}


/// Everything the per-frame sink needs, so the sink is one `&mut` borrow.
pub struct Decoder<W: Write> {
    out: W,
    line: String,
    options: DecodeOptions,
    table: Box<AircraftTable<TABLE_CAPACITY>>,
    counts: DecodeCounts,
    started: Instant,
    summary_only: bool,
    /// First write error; decoding stops reporting once one happened.
    error: Option<std::io::Error>,
}

impl<W: Write> Decoder<W> {
    pub fn new(out: W, config: TrackerConfig, options: DecodeOptions, summary_only: bool) -> Self {
        Self {
            out,
            line: String::with_capacity(512),
            options,
            table: Box::new(AircraftTable::new(config)),
            counts: DecodeCounts::default(),
            started: Instant::now(),
            summary_only,
            error: None,
        }
    }

    /// Receive time for the tracker: the frame's own clock when it has one, else the wall
    /// clock since the decoder started (live streams without timestamps).
    fn time_of(&self, frame: &Frame<'_>) -> (f64, Option<f64>) {
        match frame.timestamp {
            // dump1090-fa sends a zero counter when it has no time.
            Some(ticks) if ticks != 0 => {
                let t = ticks as f64 / TICKS_PER_SECOND as f64;
                (t, Some(t))
            }
            _ => (self.started.elapsed().as_secs_f64(), None),
        }
    }

    fn emit(&mut self) {
        self.counts.messages_out += 1;
        if self.summary_only || self.error.is_some() {
            self.line.clear();
            return;
        }
        self.line.push('\n');
        if let Err(e) = self.out.write_all(self.line.as_bytes()) {
            self.error = Some(e);
        }
        self.line.clear();
    }

    pub fn frame(&mut self, frame: Frame<'_>) {
        match frame.kind {
            FrameKind::ModeAc => {}
            FrameKind::ModeSShort | FrameKind::ModeSLong => self.mode_s(&frame),
            FrameKind::UatDownlink => other_links::uat_downlink(self, &frame),
            FrameKind::UatUplink => match trajair_core::uat::recognise_uplink(frame.data) {
                Ok(_) => self.counts.uat_uplinks += 1,
                Err(_) => self.counts.uat_errors += 1,
            },
            FrameKind::Gdl90 => other_links::gdl90(self, &frame),
        }
    }

    fn mode_s(&mut self, frame: &Frame<'_>) {
        let msg = match modes::decode(frame.data, &self.options) {
            Ok(m) => m,
            Err(ModeSError::BadCrc { .. }) => {
                self.counts.crc_rejected += 1;
                return;
            }
            Err(ModeSError::WrongLength { .. }) => {
                self.counts.wrong_length += 1;
                return;
            }
            Err(ModeSError::UnsupportedDf(_)) => {
                self.counts.unsupported_df += 1;
                return;
            }
        };
        self.counts.mode_s_decoded += 1;
        if let Some(slot) = self.counts.df.get_mut(msg.df as usize) {
            *slot += 1;
        }
        if let Some(slot) = self.counts.crc_repaired.get_mut(msg.crc_fixed_bits as usize) {
            if msg.crc_fixed_bits > 0 {
                *slot += 1;
            }
        }
        let (time_s, t) = self.time_of(frame);
        let fix = self.table.update_modes(&msg, time_s);
        if fix.is_some() {
            self.counts.positions += 1;
        }
        json::mode_s(&mut self.line, &msg, frame, t, fix.as_ref());
        self.emit();
    }

    pub fn finish_summary(mut self, framer: &FramerStats) -> anyhow::Result<(W, DecodeCounts)> {
        if let Some(e) = self.error.take() {
            return Err(e).context("writing decoded messages");
        }
        json::summary(&mut self.line, framer, &self.counts, self.table.stats(), self.table.len());
        self.line.push('\n');
        self.out.write_all(self.line.as_bytes()).context("writing the summary")?;
        self.out.flush().context("flushing output")?;
        Ok((self.out, self.counts))
    }
}

/// Decodes a whole byte source into `out`; returns the framer stats and decoder counts.
pub fn decode_stream<R: Read, W: Write>(
    mut input: R,
    out: W,
    format: InputFormat,
    config: TrackerConfig,
    options: DecodeOptions,
    summary_only: bool,
) -> anyhow::Result<(W, FramerStats, DecodeCounts)> {
    let mut framer = format.framer();
    let mut decoder = Decoder::new(out, config, options, summary_only);
    let mut chunk = vec![0u8; 64 * 1024];
    loop {
        let n = match input.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e).context("reading input"),
        };
        framer.push_bytes(&chunk[..n], &mut |f| decoder.frame(f));
        if let Some(e) = decoder.error.take() {
            // A closed pipe (`| head`) ends the run quietly; other errors are reported.
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                return Ok((decoder.out, framer.stats().clone(), decoder.counts));
            }
            return Err(e).context("writing decoded messages");
        }
    }
    framer.finish_input(&mut |f| decoder.frame(f));
    let stats = framer.stats().clone();
    let (out, counts) = decoder.finish_summary(&stats)?;
    Ok((out, stats, counts))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.max_range_nm.is_finite() && args.max_range_nm > 0.0) {
        anyhow::bail!("--max-range-nm must be a positive number, got {}", args.max_range_nm);
    }
    let config = TrackerConfig { receiver: args.reference, receiver_range_m: args.max_range_nm * NM_M, ..TrackerConfig::default() };
    let options = DecodeOptions { fix_one_bit: !args.no_fix, fix_two_bits: args.fix_2bit };
    let stdout = std::io::stdout();
    let out = BufWriter::with_capacity(1 << 16, stdout.lock());
    let (_, framer, counts) = if args.file.as_os_str() == "-" {
        decode_stream(std::io::stdin().lock(), out, args.format, config, options, args.summary_only)?
    } else {
        let file = std::fs::File::open(&args.file).with_context(|| format!("opening {}", args.file.display()))?;
        decode_stream(file, out, args.format, config, options, args.summary_only)?
    };
    tracing::info!(
        frames = framer.total_frames(),
        messages = counts.messages_out,
        positions = counts.positions,
        crc_rejected = counts.crc_rejected,
        "decode finished"
    );
    Ok(())
}
