//! `trajaird replay`: write a capture to a serial device or pseudo-terminal at its own
//! timing (or faster, or at a fixed line rate), for bench tests on site and in CI.
//!
//! The bytes written are the capture's own bytes, unchanged (Beast escapes and noise
//! included), except that a Stratux log's `<monotonic ns>,` prefixes and `START,` header
//! are removed, since a dongle never sends them. Timing comes from the capture itself:
//! - Beast binary: each frame's 12 MHz counter. A step back of at most `--reset-after`
//!   seconds (default 10) is jitter (frames of one receiver arrive slightly out of counter
//!   order: ulss7 has 1,355): such a frame goes out at once and the clock keeps its place.
//!   A larger step back (a counter reset, the 48-bit wrap) or a gap over 60 s continues
//!   from where the replay is, without delay;
//! - AVR text: `@`/`<` 12 MHz counters;
//! - dump978 text: `t=` Unix times; Stratux logs: the monotonic ns prefix;
//! - TRJCAP1 containers (`docs/capture-format.md`, e.g. GDL 90): each record's `time_us`;
//! - frames without a time follow the previous one at once.
//!
//! `--speed X` divides every delay (0: as fast as the device takes it); `--line-rate BAUD`
//! instead paces the bytes at BAUD/10 bytes per second (8N1), which is how the 3 Mbaud
//! benchmark runs; `--loop-for S` repeats the capture until S seconds have passed.
//! Writes block when the pty or tty buffer is full, so nothing is ever dropped here.
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use trajair_core::framing::{
    AvrFramer, BeastFramer, Dump978Framer, Frame, Framer, Gdl90Framer, TICKS_PER_SECOND,
};

#[derive(clap::Args)]
pub struct Args {
    /// Capture file: Beast binary, AVR text, dump978 text, Stratux log, GDL 90 binary or a
    /// TRJCAP1 timed container (docs/capture-format.md).
    #[arg(long)]
    capture: PathBuf,
    /// Serial device or pseudo-terminal to write to ("-" for standard output).
    #[arg(long, required_unless_present = "pty", conflicts_with = "pty")]
    to: Option<PathBuf>,
    /// Make a pseudo-terminal of our own and link its serial end here, so that
    /// `trajaird run --device LINK` reads the capture as from a dongle (no hardware needed).
    /// Writing starts once a reader has opened it.
    #[arg(long)]
    pty: Option<PathBuf>,
    /// Speed-up factor for the capture's own timing; 0 writes as fast as possible.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Pace at this line rate (bits/s, 10 bits per byte) instead of the capture's timing.
    #[arg(long)]
    line_rate: Option<u32>,
    /// Repeat the capture until this many seconds have passed.
    #[arg(long)]
    loop_for: Option<f64>,
    /// Baud rate to open a serial device at.
    #[arg(long, default_value_t = 3_000_000)]
    baud: u32,
    /// Capture format; by default from the first bytes.
    #[arg(long, value_parser = ["beast", "avr", "uat", "gdl90"])]
    format: Option<String>,
    /// Wait this long after opening the device before the first byte (seconds).
    #[arg(long, default_value_t = 0.0)]
    start_delay: f64,
    /// A capture timestamp that goes back by more than this many seconds is a counter reset;
    /// smaller steps back are jitter and keep the replay's clock.
    #[arg(long, default_value_t = 10.0)]
    reset_after: f64,
}

/// One piece of the capture to write: its bytes and, when the capture says, its time.
struct Unit {
    bytes: Vec<u8>,
    time_s: Option<f64>,
}

/// Splits a binary capture into one unit per frame, each unit carrying the exact bytes up
/// to and including the frame's last byte (noise before a frame goes with that frame).
fn binary_units(data: &[u8], framer: &mut dyn Framer) -> Vec<Unit> {
    let mut units = Vec::new();
    let mut start = 0;
    for i in 0..data.len() {
        let mut time = None;
        let mut emitted = false;
        framer.push_bytes(&data[i..=i], &mut |f: Frame<'_>| {
            emitted = true;
            time = f.timestamp.map(|t| t as f64 / TICKS_PER_SECOND as f64);
        });
        if emitted {
            units.push(Unit {
                bytes: data[start..=i].to_vec(),
                time_s: time,
            });
            start = i + 1;
        }
    }
    if start < data.len() {
        units.push(Unit {
            bytes: data[start..].to_vec(),
            time_s: None,
        });
    }
    units
}

/// Splits a text capture into lines, each with the time its framer reads from it.
fn text_units(data: &[u8], framer: &mut dyn Framer, stratux: bool) -> Vec<Unit> {
    let mut units = Vec::new();
    for line in data.split_inclusive(|&b| b == b'\n') {
        let mut line = line;
        let mut time_s = None;
        if stratux {
            if line.starts_with(b"START,") {
                continue;
            }
            if let Some(comma) = line.iter().position(|&b| b == b',') {
                let ns = std::str::from_utf8(&line[..comma]).ok().and_then(|s| s.parse::<u64>().ok());
                if let Some(ns) = ns {
                    time_s = Some(ns as f64 / 1e9);
                    line = &line[comma + 1..];
                }
            }
        }
        if time_s.is_none() {
            framer.push_bytes(line, &mut |f: Frame<'_>| {
                time_s = f.timestamp.map(|t| t as f64 / TICKS_PER_SECOND as f64);
            });
        }
        units.push(Unit {
            bytes: line.to_vec(),
            time_s,
        });
    }
    units
}

fn detect(data: &[u8]) -> &'static str {
    let first = data.iter().copied().find(|b| !b.is_ascii_whitespace());
    match first {
        Some(0x1a) => "beast",
        Some(0x7e) => "gdl90",
        Some(b'*' | b'@' | b'<' | b':' | b'%') => "avr",
        _ => "uat",
    }
}

fn load(path: &Path, format: Option<&str>) -> anyhow::Result<(Vec<Unit>, &'static str)> {
    let data = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if data.starts_with(b"TRJCAP1\n") {
        // The timed container of docs/capture-format.md: each record is written at its time.
        let records = crate::synth::capture::parse(&data)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let units = records
            .into_iter()
            .map(|(time_us, bytes)| Unit {
                bytes,
                time_s: Some(time_us as f64 / 1e6),
            })
            .collect();
        return Ok((units, "trjcap1"));
    }
    let format = match format {
        Some("beast") => "beast",
        Some("avr") => "avr",
        Some("gdl90") => "gdl90",
        Some(_) => "uat",
        None => detect(&data),
    };
    let units = match format {
        "beast" => binary_units(&data, &mut BeastFramer::new()),
        "gdl90" => binary_units(&data, &mut Gdl90Framer::new()),
        "avr" => text_units(&data, &mut AvrFramer::new(), false),
        _ => {
            let stratux = data.starts_with(b"START,");
            text_units(&data, &mut Dump978Framer::new(), stratux)
        }
    };
    Ok((units, format))
}

/// Waits until a reader has the device side open (the controller stops reporting
/// POLLHUP), then `settle` more: opening a serial port flushes and reconfigures the
/// line, and bytes written before that would be lost.
fn wait_for_reader(controller: &std::fs::File, settle: Duration) -> anyhow::Result<()> {
    use std::os::fd::AsRawFd;
    let mut logged = false;
    loop {
        let mut fd = libc::pollfd { fd: controller.as_raw_fd(), events: libc::POLLOUT, revents: 0 };
        // SAFETY: one valid pollfd we own.
        let rc = unsafe { libc::poll(&mut fd, 1, 100) };
        anyhow::ensure!(rc >= 0, "poll on the pseudo-terminal failed: {}", std::io::Error::last_os_error());
        if rc > 0 && fd.revents & libc::POLLHUP == 0 {
            break;
        }
        if !logged {
            tracing::info!("waiting for a reader to open the pseudo-terminal");
            logged = true;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(settle);
    Ok(())
}

/// Waits until the reader has taken every byte written: closing the controller hangs
/// the line up and throws away what the reader has not read yet.
fn wait_until_read(device_path: &Path, timeout: Duration) {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::OpenOptionsExt;
    let device = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(device_path);
    let Ok(device) = device else {
        // Held exclusively by a reader we may not share with: give it a moment instead.
        std::thread::sleep(Duration::from_secs(2));
        return;
    };
    let deadline = Instant::now() + timeout;
    loop {
        let mut unread: libc::c_int = 0;
        // SAFETY: FIONREAD writes one c_int into memory we own, on a valid descriptor.
        let rc = unsafe { libc::ioctl(device.as_raw_fd(), libc::FIONREAD, &mut unread) };
        if rc != 0 || unread == 0 {
            break;
        }
        if Instant::now() >= deadline {
            tracing::warn!(unread, "the reader did not take the last bytes in time");
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(200));
}

/// Opens a pseudo-terminal, links its device side at `link`, and returns the controller
/// side (to write to) and the device side's path.
fn open_pty(link: &Path) -> anyhow::Result<(std::fs::File, PathBuf)> {
    use std::os::fd::FromRawFd;
    let (mut controller, mut device) = (-1, -1);
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: openpty writes two descriptors and a NUL-terminated name into buffers we own
    // (128 bytes is more than any /dev/pts path).
    let rc = unsafe {
        libc::openpty(&mut controller, &mut device, name.as_mut_ptr(), std::ptr::null(), std::ptr::null())
    };
    anyhow::ensure!(rc == 0, "openpty failed: {}", std::io::Error::last_os_error());
    // SAFETY: both descriptors were just opened by openpty and are owned by nobody else.
    let (controller, device) = unsafe { (std::fs::File::from_raw_fd(controller), std::fs::File::from_raw_fd(device)) };
    {
        use std::os::fd::AsRawFd;
        // SAFETY: termios is plain data; tcgetattr fills it for a valid descriptor.
        let mut tio: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: valid descriptor and a termios we own.
        unsafe {
            if libc::tcgetattr(device.as_raw_fd(), &mut tio) == 0 {
                libc::cfmakeraw(&mut tio);
                libc::tcsetattr(device.as_raw_fd(), libc::TCSANOW, &tio);
            }
        }
    }
    // SAFETY: openpty NUL-terminated the name.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }.to_string_lossy().into_owned();
    if std::fs::symlink_metadata(link).is_ok() {
        std::fs::remove_file(link).with_context(|| format!("cannot replace {}", link.display()))?;
    }
    std::os::unix::fs::symlink(&path, link)
        .with_context(|| format!("cannot link {} to {path}", link.display()))?;
    tracing::info!(link = %link.display(), device = %path, "pseudo-terminal ready");
    // The device side is closed again here: the reader opens its own, and the controller
    // reports POLLHUP until it does (see `wait_for_reader`).
    drop(device);
    Ok((controller, PathBuf::from(path)))
}

fn open_output(path: &Path, baud: u32) -> anyhow::Result<Box<dyn Write>> {
    if path == Path::new("-") {
        return Ok(Box::new(std::io::stdout()));
    }
    let port = tokio_serial::new(path.to_string_lossy(), baud)
        .timeout(Duration::from_secs(3600))
        .open()
        .with_context(|| format!("cannot open {} as a serial device", path.display()))?;
    Ok(Box::new(port))
}

/// Computes when each unit is due (seconds after the start of its pass).
struct Pacer {
    speed: f64,
    bytes_per_s: Option<f64>,
    first_time: Option<f64>,
    last_time: Option<f64>,
    offset_s: f64,
    bytes: u64,
    /// Largest step back taken as jitter (s).
    reset_after_s: f64,
}

impl Pacer {
    fn due(&mut self, unit: &Unit) -> f64 {
        if let Some(rate) = self.bytes_per_s {
            self.bytes += unit.bytes.len() as u64;
            return self.bytes as f64 / rate;
        }
        if self.speed <= 0.0 {
            return 0.0;
        }
        if let Some(t) = unit.time_s {
            match (self.first_time, self.last_time) {
                (Some(first), Some(last)) if t >= last && t - last <= 60.0 => {
                    self.last_time = Some(t);
                    return (self.offset_s + t - first) / self.speed;
                }
                // Jitter: out of order by a little; send it now, keep the clock.
                (Some(first), Some(last)) if t < last && last - t <= self.reset_after_s => {
                    return (self.offset_s + last - first) / self.speed;
                }
                (Some(first), Some(last)) => {
                    // Counter reset or long gap: continue from where we are.
                    self.offset_s += last - first;
                    self.first_time = Some(t);
                    self.last_time = Some(t);
                }
                _ => {
                    self.first_time = Some(t);
                    self.last_time = Some(t);
                }
            }
        }
        match (self.first_time, self.last_time) {
            (Some(first), Some(last)) => (self.offset_s + last - first) / self.speed,
            _ => 0.0,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.speed >= 0.0 && args.speed.is_finite(), "--speed must be >= 0");
    anyhow::ensure!(args.reset_after >= 0.0 && args.reset_after.is_finite(), "--reset-after must be >= 0 seconds");
    if let Some(rate) = args.line_rate {
        anyhow::ensure!(rate >= 10, "--line-rate must be at least 10 bit/s");
    }
    let (units, format) = load(&args.capture, args.format.as_deref())?;
    anyhow::ensure!(!units.is_empty(), "{} is empty", args.capture.display());
    let mut pty_device = None;
    let (mut out, to): (Box<dyn Write>, PathBuf) = match (&args.pty, &args.to) {
        (Some(link), _) => {
            let (controller, device) = open_pty(link)?;
            wait_for_reader(&controller, Duration::from_millis(500))?;
            pty_device = Some(device);
            (Box::new(controller), link.clone())
        }
        (None, Some(to)) => (open_output(to, args.baud)?, to.clone()),
        (None, None) => anyhow::bail!("give --to DEVICE or --pty LINK"),
    };
    if args.start_delay > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(args.start_delay));
    }
    tracing::info!(capture = %args.capture.display(), format, units = units.len(),
        to = %to.display(), "replaying");
    let started = Instant::now();
    let mut buffer = Vec::with_capacity(64 * 1024);
    let (mut passes, mut written, mut frames) = (0u64, 0u64, 0u64);
    loop {
        let pass_start = started.elapsed().as_secs_f64();
        let mut pacer = Pacer {
            speed: args.speed,
            bytes_per_s: args.line_rate.map(|r| f64::from(r) / 10.0),
            first_time: None,
            last_time: None,
            offset_s: 0.0,
            bytes: 0,
            reset_after_s: args.reset_after,
        };
        for unit in &units {
            let due = pass_start + pacer.due(unit);
            let now = started.elapsed().as_secs_f64();
            if due > now {
                // Flush what is due before sleeping; short waits are coalesced.
                if !buffer.is_empty() {
                    out.write_all(&buffer).context("write to the device failed")?;
                    written += buffer.len() as u64;
                    buffer.clear();
                }
                if due - now > 0.000_5 {
                    std::thread::sleep(Duration::from_secs_f64(due - now));
                }
            }
            buffer.extend_from_slice(&unit.bytes);
            frames += 1;
            if buffer.len() >= 32 * 1024 {
                out.write_all(&buffer).context("write to the device failed")?;
                written += buffer.len() as u64;
                buffer.clear();
            }
        }
        passes += 1;
        let elapsed = started.elapsed().as_secs_f64();
        if args.loop_for.is_none_or(|limit| elapsed >= limit) {
            break;
        }
    }
    out.write_all(&buffer).context("write to the device failed")?;
    written += buffer.len() as u64;
    out.flush().context("flush to the device failed")?;
    if let Some(device) = &pty_device {
        wait_until_read(device, Duration::from_secs(30));
    }
    let elapsed = started.elapsed().as_secs_f64();
    tracing::info!(passes, units = frames, bytes = written, seconds = format!("{elapsed:.3}"),
        bytes_per_s = format!("{:.0}", written as f64 / elapsed.max(1e-9)), "replay done");
    eprintln!(
        "replayed {passes} pass(es), {written} bytes in {elapsed:.3} s ({:.0} B/s)",
        written as f64 / elapsed.max(1e-9)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beast_units_keep_every_byte_and_read_the_counter() {
        let mut data = vec![0x00, 0x1a, b'2', 0, 0, 0, 0, 0, 12, 0x40];
        data.extend_from_slice(&[0x5d, 0x1a, 0x1a, 0xa2, 0x15, 0x2b, 0x3f, 0x7e]);
        data.extend_from_slice(&[0x1a, b'1', 0, 0, 0, 0, 0, 24, 0x10, 0x12, 0x34]);
        let units = binary_units(&data, &mut BeastFramer::new());
        assert_eq!(units.len(), 2);
        let joined: Vec<u8> = units.iter().flat_map(|u| u.bytes.clone()).collect();
        assert_eq!(joined, data);
        assert_eq!(units[0].time_s, Some(1e-6));
        assert_eq!(units[1].time_s, Some(2e-6));
    }

    #[test]
    fn stratux_prefixes_are_stripped_and_become_times() {
        let data = b"START,Mon Sep 7\n1000000000,-00a66ef135445d525a0c0519119021204800;\n2500000000,-00a66ef135445d525a0c0519119021204800;\n";
        let units = text_units(data, &mut Dump978Framer::new(), true);
        assert_eq!(units.len(), 2);
        assert!(units[0].bytes.starts_with(b"-00a6"));
        assert_eq!(units[0].time_s, Some(1.0));
        assert_eq!(units[1].time_s, Some(2.5));
    }

    #[test]
    fn pacer_follows_time_speed_and_line_rate() {
        let unit = |t: Option<f64>| Unit {
            bytes: vec![0; 100],
            time_s: t,
        };
        let mut p = Pacer {
            speed: 2.0,
            bytes_per_s: None,
            first_time: None,
            last_time: None,
            offset_s: 0.0,
            bytes: 0,
            reset_after_s: 1.0,
        };
        assert_eq!(p.due(&unit(Some(10.0))), 0.0);
        assert_eq!(p.due(&unit(Some(12.0))), 1.0);
        assert_eq!(p.due(&unit(None)), 1.0);
        // Jitter (0.4 s back): sent now, and the clock keeps its place (no added delay).
        assert_eq!(p.due(&unit(Some(11.6))), 1.0);
        assert_eq!(p.due(&unit(Some(14.0))), 2.0);
        // Counter reset (more than 1 s back): no delay, continues from 2.0.
        assert_eq!(p.due(&unit(Some(3.0))), 2.0);
        assert_eq!(p.due(&unit(Some(5.0))), 3.0);
        let mut p = Pacer {
            speed: 1.0,
            bytes_per_s: Some(300_000.0),
            first_time: None,
            last_time: None,
            offset_s: 0.0,
            bytes: 0,
            reset_after_s: 1.0,
        };
        assert!((p.due(&unit(None)) - 100.0 / 300_000.0).abs() < 1e-12);
    }

    /// ulss7 (60.9 s of Beast with 1,355 frames out of counter order) is paced over its own
    /// span: at --speed 10 the last frame is due at 6.09 s, not 14.9 s as when every step
    /// back was taken for a counter reset.
    #[test]
    #[ignore = "needs ../shared"]
    fn ulss7_jitter_does_not_stretch_the_replay() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/captures/beast/ulss7-2018-04-03.beast");
        let (units, _) = load(&path, Some("beast")).unwrap();
        let times: Vec<f64> = units.iter().filter_map(|u| u.time_s).collect();
        let backwards = times.windows(2).filter(|w| w[1] < w[0]).count();
        assert!(backwards > 1000, "{backwards} steps back");
        let span = times.iter().cloned().fold(f64::MIN, f64::max) - times[0];
        let mut p = Pacer { speed: 10.0, bytes_per_s: None, first_time: None, last_time: None, offset_s: 0.0, bytes: 0, reset_after_s: 10.0 };
        let last_due = units.iter().map(|u| p.due(u)).fold(0.0, f64::max);
        eprintln!("{} units, {backwards} steps back, span {span:.2} s, last due {last_due:.3} s at 10x", units.len());
        assert!((last_due - span / 10.0).abs() < 0.01, "{last_due} vs {}", span / 10.0);
    }
}
