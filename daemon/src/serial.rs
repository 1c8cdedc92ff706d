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
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWriteExt};
use tokio::sync::mpsc;

use crate::schedule::Clock;
use crate::stream::InputEvent;
use crate::telemetry::{Counter, Gauge, Registry};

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

/// How often a silent source sends a [`InputEvent::Watermark`] (real time).
pub const WATERMARK_EVERY: Duration = Duration::from_millis(50);

/// Read stamps that never go backwards. A wall clock stepped back (NTP) by less than
/// [`Stamper::STEP_BACK_LIMIT_S`] is held at the last stamp until it catches up; a larger
/// step is believed (a clock that was badly wrong) and counted.
pub struct Stamper {
    clock: Arc<dyn Clock>,
    last: f64,
    steps_back: Counter,
}

impl Stamper {
    pub const STEP_BACK_LIMIT_S: f64 = 5.0;

    pub fn new(clock: Arc<dyn Clock>, steps_back: Counter) -> Self {
        Stamper { clock, last: f64::NEG_INFINITY, steps_back }
    }

    pub fn stamp(&mut self) -> f64 {
        let now = self.clock.now_unix();
        if now >= self.last {
            self.last = now;
        } else if now < self.last - Self::STEP_BACK_LIMIT_S {
            self.steps_back.inc();
            tracing::warn!(from = self.last, to = now, "the clock stepped back; stamping from the new time");
            self.last = now;
        }
        self.last
    }
}

/// Source counters, registered in the daemon's registry.
#[derive(Debug, Clone)]
pub struct InputCounters {
    pub connected: Gauge,
    pub connects: Counter,
    pub disconnects: Counter,
    pub open_failures: Counter,
    pub read_errors: Counter,
    pub bytes: Counter,
    pub reads: Counter,
    pub init_bytes_sent: Counter,
    /// The stamp of the last read that delivered bytes (UTC Unix s; NaN: none yet).
    pub last_read: Gauge,
    pub clock_steps_back: Counter,
}

impl InputCounters {
    pub fn register(r: &Registry) -> Self {
        let last_read = r.gauge("trajaird_input_last_read_timestamp_seconds", "When the input last delivered bytes (Unix s).", None);
        last_read.set(f64::NAN);
        InputCounters {
            connected: r.gauge_flag("trajaird_input_connected", "1 while the input (serial device or TCP feed) is open.", Some(("input", "connected"))),
            connects: r.counter("trajaird_input_connects_total", "Times the input was opened.", Some(("input", "connects"))),
            disconnects: r.counter("trajaird_input_disconnects_total", "Times the input was lost (unplug, EOF, error).", Some(("input", "disconnects"))),
            open_failures: r.counter("trajaird_input_open_failures_total", "Failed attempts to open the input.", Some(("input", "open_failures"))),
            read_errors: r.counter("trajaird_input_read_errors_total", "Read errors on the input.", Some(("input", "read_errors"))),
            bytes: r.counter("trajaird_input_bytes_total", "Bytes read from the input.", Some(("input", "bytes"))),
            reads: r.counter("trajaird_input_reads_total", "Reads that delivered bytes.", Some(("input", "reads"))),
            init_bytes_sent: r.counter("trajaird_input_init_bytes_total", "Beast option bytes written after opening.", Some(("input", "init_bytes_sent"))),
            last_read,
            clock_steps_back: r.counter("trajaird_input_clock_steps_back_total", "Times the wall clock stepped back by more than the jitter allowance.", None),
        }
    }

    /// The stamp of the last read that delivered bytes.
    pub fn last_read_unix(&self) -> Option<f64> {
        let t = self.last_read.get();
        t.is_finite().then_some(t)
    }
}

const READ_BUFFER: usize = 64 * 1024;

trait ByteStream: AsyncRead + Unpin + Send {}
impl<T: AsyncRead + Unpin + Send> ByteStream for T {}

async fn open(spec: &SourceSpec, stats: &InputCounters) -> std::io::Result<Box<dyn ByteStream>> {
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
            let mut port = match tokio_serial::SerialStream::open(&builder) {
                // serialport sets the line with the termios2 ioctls, which qemu-user (up to at
                // least 7.2) and some sandboxes do not implement (ENOSYS)
                Err(e) if termios2_unsupported(path) => {
                    tracing::debug!(source = %spec.describe(), error = %e, "termios2 unsupported: opening with classic termios");
                    open_classic(path, *baud, *hardware_flow)?
                }
                other => other.map_err(std::io::Error::from)?,
            };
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

/// Whether `path` opens as a terminal whose `TCGETS2` ioctl fails with ENOSYS.
fn termios2_unsupported(path: &std::path::Path) -> bool {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let Ok(file) = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)
    else {
        return false;
    };
    // SAFETY: all-zero is a valid termios2, and TCGETS2 only writes one into it.
    let mut t2: libc::termios2 = unsafe { std::mem::zeroed() };
    // SAFETY: `file` is open; `t2` is a termios2 we own.
    let rc = unsafe { libc::ioctl(file.as_raw_fd(), libc::TCGETS2, &mut t2) };
    rc != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ENOSYS)
}

/// The classic termios constant of a standard rate (the only rates `cfsetspeed` takes).
fn classic_speed(baud: u32) -> Option<libc::speed_t> {
    Some(match baud {
        1200 => libc::B1200,
        2400 => libc::B2400,
        4800 => libc::B4800,
        9600 => libc::B9600,
        19200 => libc::B19200,
        38400 => libc::B38400,
        57600 => libc::B57600,
        115_200 => libc::B115200,
        230_400 => libc::B230400,
        460_800 => libc::B460800,
        500_000 => libc::B500000,
        576_000 => libc::B576000,
        921_600 => libc::B921600,
        1_000_000 => libc::B1000000,
        1_152_000 => libc::B1152000,
        1_500_000 => libc::B1500000,
        2_000_000 => libc::B2000000,
        2_500_000 => libc::B2500000,
        3_000_000 => libc::B3000000,
        3_500_000 => libc::B3500000,
        4_000_000 => libc::B4000000,
        _ => return None,
    })
}

/// The port opened and set to 8N1 raw at `baud` with the classic termios calls
/// (`tcsetattr` + `cfsetspeed`), then handed to tokio-serial: what serialport does with
/// termios2, for the standard rates only.
fn open_classic(path: &std::path::Path, baud: u32, hardware_flow: bool) -> std::io::Result<tokio_serial::SerialStream> {
    use std::os::fd::{AsRawFd, FromRawFd, IntoRawFd};
    use std::os::unix::fs::OpenOptionsExt;
    let speed = classic_speed(baud).ok_or_else(|| {
        std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{baud} baud is not a standard termios rate (termios2 unsupported here)"))
    })?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(path)?;
    let fd = file.as_raw_fd();
    // SAFETY: all-zero is a valid termios, filled by tcgetattr before use.
    let mut tio: libc::termios = unsafe { std::mem::zeroed() };
    // SAFETY: `fd` is open (owned by `file`) and `tio` is a termios we own.
    if unsafe { libc::tcgetattr(fd, &mut tio) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `tio` is a valid termios.
    unsafe { libc::cfmakeraw(&mut tio) };
    tio.c_cflag &= !(libc::CSTOPB | libc::PARENB | libc::CRTSCTS);
    tio.c_cflag |= libc::CS8 | libc::CLOCAL | libc::CREAD;
    if hardware_flow {
        tio.c_cflag |= libc::CRTSCTS;
    }
    // SAFETY: as above; `fd` stays open.
    if unsafe { libc::cfsetspeed(&mut tio, speed) } != 0 || unsafe { libc::tcsetattr(fd, libc::TCSANOW, &tio) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: the descriptor is open and handed over whole: the TTYPort owns and closes it.
    let port = unsafe { serialport::TTYPort::from_raw_fd(file.into_raw_fd()) };
    tokio_serial::SerialStream::try_from(port).map_err(std::io::Error::from)
}

/// Reads `spec` until `events` closes, reconnecting with backoff.
pub async fn run_source(
    spec: SourceSpec,
    backoff_min: Duration,
    backoff_max: Duration,
    clock: Arc<dyn Clock>,
    events: mpsc::Sender<InputEvent>,
    stats: InputCounters,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    if *stop.borrow() {
        return;
    }
    let mut backoff = backoff_min;
    let mut connection = 0u64;
    let mut buffer = vec![0u8; READ_BUFFER];
    let mut failures_logged = 0u64;
    let mut stamper = Stamper::new(clock, stats.clock_steps_back.clone());
    loop {
        let opened = tokio::select! {
            o = open(&spec, &stats) => o,
            _ = stop.changed() => return,
        };
        let mut stream = match opened {
            Ok(s) => s,
            Err(error) => {
                let n = stats.open_failures.fetch_add(1, Ordering::Relaxed) + 1;
                // One line per doubling of the failure count: visible, not a flood.
                if n.is_power_of_two() || n > failures_logged + 100 {
                    failures_logged = n;
                    tracing::warn!(source = %spec.describe(), %error, failures = n,
                        retry_ms = backoff.as_millis() as u64, "cannot open input");
                }
                if !sleep_with_watermarks(backoff, &mut stamper, &events, &mut stop).await {
                    return;
                }
                backoff = (backoff * 2).min(backoff_max);
                continue;
            }
        };
        connection += 1;
        stats.connects.fetch_add(1, Ordering::Relaxed);
        stats.connected.set_bool(true);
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
                // Stop: what was read has been sent; the channel closes behind it.
                _ = stop.changed() => return,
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
                    stats.last_read.set(rx_time);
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
        stats.connected.set_bool(false);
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
        if !sleep_with_watermarks(backoff, &mut stamper, &events, &mut stop).await {
            return;
        }
        backoff = (backoff * 2).min(backoff_max);
    }
}

/// Sleeps `total` while sending a watermark every [`WATERMARK_EVERY`]: an unplugged dongle
/// stops the data, not the clock of the predict loop. False once the receiver is gone.
/// False as well once a stop is asked.
async fn sleep_with_watermarks(total: Duration, stamper: &mut Stamper, events: &mpsc::Sender<InputEvent>, stop: &mut tokio::sync::watch::Receiver<bool>) -> bool {
    let until = Instant::now() + total;
    loop {
        if events.send(InputEvent::Watermark { rx_time: stamper.stamp() }).await.is_err() {
            return false;
        }
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        tokio::select! {
            _ = tokio::time::sleep(left.min(WATERMARK_EVERY)) => {}
            _ = stop.changed() => return false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The classic-termios open (used where termios2 is not implemented) sets a pty to raw
    /// 8N1 at the asked standard rate and reads what the other side writes; a non-standard
    /// rate is an error, not a silently different one.
    #[tokio::test]
    async fn classic_termios_open_reads_a_raw_pty_at_the_rate() {
        let (mut controller, mut device) = (0, 0);
        let mut name = [0 as libc::c_char; 128];
        // SAFETY: openpty writes two descriptors and a NUL-terminated name into our buffers.
        let rc = unsafe { libc::openpty(&mut controller, &mut device, name.as_mut_ptr(), std::ptr::null(), std::ptr::null()) };
        assert_eq!(rc, 0);
        // SAFETY: openpty NUL-terminated the name.
        let path = PathBuf::from(unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }.to_str().unwrap());
        let mut port = open_classic(&path, 3_000_000, false).unwrap();
        let mut tio: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: `device` is open; `tio` is ours.
        assert_eq!(unsafe { libc::tcgetattr(device, &mut tio) }, 0);
        assert_eq!(unsafe { libc::cfgetospeed(&tio) }, libc::B3000000);
        assert_eq!(tio.c_lflag & (libc::ICANON | libc::ECHO), 0);
        assert_eq!(tio.c_cflag & libc::CSIZE, libc::CS8);
        let bytes = [0x1a, b'3', 0x00, 0x0d, b'\n', 0xff];
        // SAFETY: writes our six bytes to the open controller descriptor.
        assert_eq!(unsafe { libc::write(controller, bytes.as_ptr().cast(), bytes.len()) }, 6);
        let mut got = [0u8; 6];
        tokio::time::timeout(Duration::from_secs(5), port.read_exact(&mut got)).await.unwrap().unwrap();
        assert_eq!(got, bytes);
        // a path that does not open is not taken for a missing termios2 (tests/ci.d/05-arm64.sh
        // runs the probe's positive case: `trajaird run` on a pty under qemu-user)
        assert!(!termios2_unsupported(std::path::Path::new("/nonexistent/tty")));
        let err = open_classic(&path, 1234, false).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
        drop(port);
        // SAFETY: both descriptors are ours and closed once.
        unsafe {
            libc::close(controller);
            libc::close(device);
        }
    }

    #[test]
    fn beast_options_are_escape_one_letter() {
        assert_eq!(
            beast_option_bytes("Cd"),
            vec![0x1a, b'1', b'C', 0x1a, b'1', b'd']
        );
        assert!(beast_option_bytes("").is_empty());
    }
}
