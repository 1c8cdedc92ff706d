//! Bench binary: Mode S decode rate of trajair-core, adsb_deku 0.7.1 and rs1090 on the same
//! pre-framed frames, in memory, one thread, in one run (issue 2's speed requirement).
//!
//! `cargo run --release -p decode-compare -- [CAPTURE.beast] [--seconds S]`
//! (default capture `../shared/captures/beast/ulss7-2018-04-03.beast`, default 2 s per
//! decoder). The capture is framed once with trajair-core's Beast framer; the 8,928 Mode S
//! frames (short and long) are then decoded repeatedly by each library for at least S
//! seconds (whole passes over the frame set), and frames per second of the thread's CPU
//! time (and of wall time, which is lower on a busy machine), decoded/failed counts and the
//! ratios to trajair-core (by CPU time) are printed. Each library does its own full decode of a frame:
//! trajair-core `modes::decode` (CRC with 1-bit repair, every field, no allocation),
//! adsb_deku `Frame::from_bytes`, rs1090 `Message::try_from` (its Comm-B BDS inference
//! feature is off, as the core does none either). Results go through `black_box`.
use std::hint::black_box;
use std::time::{Duration, Instant};

use adsb_deku::deku::DekuContainerRead;
use trajair_core::framing::{BeastFramer, FrameKind};
use trajair_core::modes::{self, DecodeOptions};

/// CPU time consumed by the calling thread, in seconds.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

struct Outcome {
    name: &'static str,
    /// Frames per second of this thread's CPU time.
    frames_per_s: f64,
    /// Frames per second of wall-clock time (lower when the machine is busy).
    frames_per_wall_s: f64,
    ok_per_pass: usize,
    failed_per_pass: usize,
    passes: u64,
}

/// Runs `decode` over every frame, pass after pass, for at least `min` (and at least 3 passes).
fn measure(name: &'static str, frames: &[Vec<u8>], min: Duration, mut decode: impl FnMut(&[u8]) -> bool) -> Outcome {
    // One untimed pass: warms caches and gives the per-pass success count.
    let ok_per_pass = frames.iter().filter(|f| decode(black_box(f))).count();
    let start = Instant::now();
    let cpu_start = thread_cpu_s();
    let mut passes = 0u64;
    while passes < 3 || start.elapsed() < min {
        for f in frames {
            black_box(decode(black_box(f)));
        }
        passes += 1;
    }
    let elapsed = start.elapsed().as_secs_f64();
    let cpu = thread_cpu_s() - cpu_start;
    let total = passes as f64 * frames.len() as f64;
    Outcome {
        name,
        frames_per_s: total / cpu,
        frames_per_wall_s: total / elapsed,
        ok_per_pass,
        failed_per_pass: frames.len() - ok_per_pass,
        passes,
    }
}

fn main() {
    let mut capture = String::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/captures/beast/ulss7-2018-04-03.beast"));
    let mut seconds = 2.0f64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seconds" => {
                seconds = args.next().and_then(|s| s.parse().ok()).filter(|s: &f64| *s > 0.0).unwrap_or_else(|| {
                    eprintln!("--seconds needs a positive number");
                    std::process::exit(2)
                })
            }
            "-h" | "--help" => {
                println!("usage: decode-compare [CAPTURE.beast] [--seconds S]");
                return;
            }
            other => capture = other.to_string(),
        }
    }
    let bytes = std::fs::read(&capture).unwrap_or_else(|e| {
        eprintln!("reading {capture}: {e}");
        std::process::exit(1)
    });
    let mut frames: Vec<Vec<u8>> = Vec::new();
    let mut framer = BeastFramer::new();
    framer.push(&bytes, |f| {
        if matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
            frames.push(f.data.to_vec());
        }
    });
    println!("capture: {capture}");
    println!("Mode S frames: {} (framed once, decoded in memory, >= {seconds} s per decoder, one thread)", frames.len());
    let min = Duration::from_secs_f64(seconds);
    let options = DecodeOptions::default();

    let results = [
        // The whole decoded value goes through black_box, so no decoder's field extraction
        // can be optimised away as unused.
        measure("trajair-core", &frames, min, |f| black_box(modes::decode(f, &options)).is_ok()),
        measure("adsb_deku 0.7.1", &frames, min, |f| black_box(adsb_deku::Frame::from_bytes((f, 0))).is_ok()),
        measure("rs1090 0.7.0", &frames, min, |f| black_box(rs1090::prelude::Message::try_from(f)).is_ok()),
    ];
    let ours = results[0].frames_per_s;
    println!(
        "{:<18} {:>16} {:>16} {:>8} {:>8} {:>8} {:>12}",
        "decoder", "frames/cpu-s", "frames/wall-s", "ok", "failed", "passes", "trajair / x"
    );
    for r in &results {
        println!(
            "{:<18} {:>16.0} {:>16.0} {:>8} {:>8} {:>8} {:>12.1}",
            r.name,
            r.frames_per_s,
            r.frames_per_wall_s,
            r.ok_per_pass,
            r.failed_per_pass,
            r.passes,
            ours / r.frames_per_s
        );
    }
}
