//! Byte sources: a serial dongle (tokio-serial) or a Beast TCP feed, reopened forever.
//!
//! Reference `daemon.md` 5.1-5.2: an unplugged USB adapter and a closed pty both read
//! `Ok(0)` (or EIO); that is a disconnect: close the port (so the device node can come
//! back under the same stable name), back off (doubling from `reopen_min_ms` to
//! `reopen_max_ms`), reopen, count and log each step. Never spin on `Ok(0)`.
//! Beast option commands (`0x1a '1' <c>`, adsb.md 4) are written after each open of a
//! serial Beast. Reads use a 64 KiB buffer, so a 3 Mbaud line (300 kB/s) needs only a
//! few reads per second to keep the kernel's tty buffer from overflowing.
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::sync::mpsc;

use crate::schedule::Clock;

/// Where the bytes come from.
#[derive(Clone, Debug)]
pub enum SourceSpec {
    Serial {
        path: PathBuf,
        baud: u32,
        hardware_flow: bool,
        /// Bytes written after each open (Beast option commands), empty for none.
        init: Vec<u8>,
    },
    Tcp {
        address: String,
    },
}

impl SourceSpec {
    pub fn describe(&self) -> String {
        match self {
            SourceSpec::Serial { path, baud, .. } => format!("{} @ {baud} baud", path.display()),
            SourceSpec::Tcp { address } => format!("tcp://{address}"),
        }
    }
}

/// Beast option commands for a string of option letters: `0x1a '1' <c>` each.
pub fn beast_option_bytes(letters: &str) -> Vec<u8> {
    letters
        .bytes()
        .flat_map(|c| [0x1a, b'1', c])
        .collect()
}

/// What the source tells the pipeline, in the order it happened. Every event carries the
/// time the source stamped it (UTC Unix seconds, never decreasing within a run), and each
/// one is also a watermark: everything read before that time has been sent before it.
#[derive(Debug)]
pub enum InputEvent {
    /// A new connection: framer state starts afresh.
    Connected {
        connection: u64,
        rx_time: f64,
        source: String,
    },
    /// Bytes read, stamped with the read time (UTC Unix seconds).
    Data { rx_time: f64, bytes: Vec<u8> },
    /// Nothing was read since the last event until `rx_time`: sent while the line is
    /// silent (or unplugged), so the predict loop's seconds close on event time.
    Watermark { rx_time: f64 },
    /// The connection ended (unplug, EOF, I/O error).
    Disconnected {
        connection: u64,
        rx_time: f64,
        reason: String,
    },
}

impl InputEvent {
    /// The event's stamp: its watermark.
    pub fn rx_time(&self) -> f64 {
        match self {
            InputEvent::Connected { rx_time, .. }
            | InputEvent::Data { rx_time, .. }
            | InputEvent::Watermark { rx_time }
            | InputEvent::Disconnected { rx_time, .. } => *rx_time,
        }
    }
}

/// How often a silent source sends a [`InputEvent::Watermark`] (real time).
pub const WATERMARK_EVERY: Duration = Duration::from_millis(50);

/// Read stamps that never go backwards. A wall clock stepped back (NTP) by less than
/// [`Stamper::STEP_BACK_LIMIT_S`] is held at the last stamp until it catches up; a larger
/// step is believed (a clock that was badly wrong) and counted.
pub struct Stamper {
    clock: Arc<dyn Clock>,
    last: f64,
    pub steps_back: u64,
}

impl Stamper {
    pub const STEP_BACK_LIMIT_S: f64 = 5.0;

    pub fn new(clock: Arc<dyn Clock>) -> Self {
        Stamper { clock, last: f64::NEG_INFINITY, steps_back: 0 }
    }

    pub fn stamp(&mut self) -> f64 {
        let now = self.clock.now_unix();
        if now >= self.last {
            self.last = now;
        } else if now < self.last - Self::STEP_BACK_LIMIT_S {
            self.steps_back += 1;
            tracing::warn!(from = self.last, to = now, "the clock stepped back; stamping from the new time");
            self.last = now;
        }
        self.last
    }
}

/// Source counters.
#[derive(Debug, Default)]
pub struct InputStats {
    pub connected: AtomicBool,
    pub connects: AtomicU64,
    pub disconnects: AtomicU64,
    pub open_failures: AtomicU64,
    pub read_errors: AtomicU64,
    pub bytes: AtomicU64,
    pub reads: AtomicU64,
    pub init_bytes_sent: AtomicU64,
    /// f64 bits of the stamp of the last read that delivered bytes; 0 = none yet.
    pub last_read_unix_bits: AtomicU64,
}

impl InputStats {
    /// The stamp of the last read that delivered bytes.
    pub fn last_read_unix(&self) -> Option<f64> {
        let t = f64::from_bits(self.last_read_unix_bits.load(Ordering::Relaxed));
        (t != 0.0).then_some(t)
    }
}

const READ_BUFFER: usize = 64 * 1024;

trait ByteStream: AsyncRead + Unpin + Send {}
impl<T: AsyncRead + Unpin + Send> ByteStream for T {}

async fn open(spec: &SourceSpec, stats: &InputStats) -> std::io::Result<Box<dyn ByteStream>> {
    match spec {
        SourceSpec::Serial {
            path,
            baud,
            hardware_flow,
            init,
        } => {
            let flow = if *hardware_flow {
                tokio_serial::FlowControl::Hardware
            } else {
                tokio_serial::FlowControl::None
            };
            let builder = tokio_serial::new(path.to_string_lossy(), *baud)
                .data_bits(tokio_serial::DataBits::Eight)
                .parity(tokio_serial::Parity::None)
                .stop_bits(tokio_serial::StopBits::One)
                .flow_control(flow);
            let mut port = tokio_serial::SerialStream::open(&builder).map_err(std::io::Error::from)?;
            if !init.is_empty() {
                port.write_all(init).await?;
                port.flush().await?;
                stats
                    .init_bytes_sent
                    .fetch_add(init.len() as u64, Ordering::Relaxed);
            }
            Ok(Box::new(port))
        }
        SourceSpec::Tcp { address } => {
            let stream = tokio::net::TcpStream::connect(address).await?;
            stream.set_nodelay(true)?;
            Ok(Box::new(stream))
        }
    }
}

/// Reads `spec` until `events` closes, reconnecting with backoff.
pub async fn run_source(
    spec: SourceSpec,
    backoff_min: Duration,
    backoff_max: Duration,
    clock: Arc<dyn Clock>,
    events: mpsc::Sender<InputEvent>,
    stats: Arc<InputStats>,
) {
    let mut backoff = backoff_min;
    let mut connection = 0u64;
    let mut buffer = vec![0u8; READ_BUFFER];
    let mut failures_logged = 0u64;
    let mut stamper = Stamper::new(clock);
    loop {
        let mut stream = match open(&spec, &stats).await {
            Ok(s) => s,
            Err(error) => {
                let n = stats.open_failures.fetch_add(1, Ordering::Relaxed) + 1;
                // One line per doubling of the failure count: visible, not a flood.
                if n.is_power_of_two() || n > failures_logged + 100 {
                    failures_logged = n;
                    tracing::warn!(source = %spec.describe(), %error, failures = n,
                        retry_ms = backoff.as_millis() as u64, "cannot open input");
                }
                if !sleep_with_watermarks(backoff, &mut stamper, &events).await {
                    return;
                }
                backoff = (backoff * 2).min(backoff_max);
                continue;
            }
        };
        connection += 1;
        stats.connects.fetch_add(1, Ordering::Relaxed);
        stats.connected.store(true, Ordering::Relaxed);
        tracing::info!(source = %spec.describe(), connection, "input connected");
        let connected = InputEvent::Connected {
            connection,
            rx_time: stamper.stamp(),
            source: spec.describe(),
        };
        if events.send(connected).await.is_err() {
            return;
        }
        let opened = Instant::now();
        let mut silence = tokio::time::interval(WATERMARK_EVERY);
        silence.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let reason = loop {
            // `read` is cancel-safe: a watermark tick that wins the race loses no bytes.
            let read = tokio::select! {
                read = stream.read(&mut buffer) => read,
                _ = silence.tick() => {
                    if events.send(InputEvent::Watermark { rx_time: stamper.stamp() }).await.is_err() {
                        return;
                    }
                    continue;
                }
            };
            match read {
                Ok(0) => break "end of stream (unplugged or closed)".to_string(),
                Ok(n) => {
                    stats.bytes.fetch_add(n as u64, Ordering::Relaxed);
                    stats.reads.fetch_add(1, Ordering::Relaxed);
                    let rx_time = stamper.stamp();
                    stats.last_read_unix_bits.store(rx_time.to_bits(), Ordering::Relaxed);
                    let event = InputEvent::Data {
                        rx_time,
                        bytes: buffer[..n].to_vec(),
                    };
                    if events.send(event).await.is_err() {
                        return;
                    }
                    silence.reset();
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    stats.read_errors.fetch_add(1, Ordering::Relaxed);
                    break format!("read error: {e}");
                }
            }
        };
        drop(stream);
        stats.connected.store(false, Ordering::Relaxed);
        let n = stats.disconnects.fetch_add(1, Ordering::Relaxed) + 1;
        tracing::warn!(source = %spec.describe(), connection, disconnects = n, %reason,
            "input lost; reopening with backoff");
        if events
            .send(InputEvent::Disconnected {
                connection,
                rx_time: stamper.stamp(),
                reason,
            })
            .await
            .is_err()
        {
            return;
        }
        // A connection that lived a while resets the backoff; a flapping one keeps growing.
        if opened.elapsed() > Duration::from_secs(10) {
            backoff = backoff_min;
        }
        if !sleep_with_watermarks(backoff, &mut stamper, &events).await {
            return;
        }
        backoff = (backoff * 2).min(backoff_max);
    }
}

/// Sleeps `total` while sending a watermark every [`WATERMARK_EVERY`]: an unplugged dongle
/// stops the data, not the clock of the predict loop. False once the receiver is gone.
async fn sleep_with_watermarks(total: Duration, stamper: &mut Stamper, events: &mpsc::Sender<InputEvent>) -> bool {
    let until = Instant::now() + total;
    loop {
        if events.send(InputEvent::Watermark { rx_time: stamper.stamp() }).await.is_err() {
            return false;
        }
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        tokio::time::sleep(left.min(WATERMARK_EVERY)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beast_options_are_escape_one_letter() {
        assert_eq!(
            beast_option_bytes("Cd"),
            vec![0x1a, b'1', b'C', 0x1a, b'1', b'd']
        );
        assert!(beast_option_bytes("").is_empty());
    }
}
