//! Decoder benchmark of issue 2 (a bench binary, not a timed test): every Mode S frame of
//! the ulss7 Beast capture (../shared/captures/beast/ulss7-2018-04-03.beast, 8,928 frames)
//! decoded, in the same run, by
//! - `trajair-core` `modes::decode` alone, on frames framed beforehand;
//! - `trajair-core` end to end: Beast bytes -> `BeastFramer` -> `modes::decode` ->
//!   `AircraftTable::update_modes` (CPR, positions), a fresh table per pass;
//! - the two stages before that alone (framer; framer + decode), to show where time goes;
//! - adsb_deku 0.7.1 `Frame::from_bytes` and rs1090 0.7.0 `Message::try_from` on the same
//!   frames (no CPR in either).
//! Each figure is frames per second of wall time and of thread CPU time (the machine may be
//! shared; CPU time is what one core spends). Pin it to one core:
//! `cd bench && cargo build --release && taskset -c 0 target/release/trajair-bench [capture]`
use adsb_deku::deku::DekuContainerRead;
use std::hint::black_box;
use std::time::Instant;
use trajair_core::framing::{BeastFramer, FrameKind, TICKS_PER_SECOND};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::tracks::{AircraftTable, TrackerConfig};

fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Runs `pass` (which handles `frames_per_pass` frames) until ~`seconds` of CPU time have
/// gone, and returns (wall frames/s, CPU frames/s).
fn measure(frames_per_pass: usize, seconds: f64, mut pass: impl FnMut() -> u64) -> (f64, f64) {
    black_box(pass()); // warm-up
    let (wall0, cpu0) = (Instant::now(), thread_cpu_s());
    let mut passes = 0usize;
    while thread_cpu_s() - cpu0 < seconds {
        black_box(pass());
        passes += 1;
    }
    let n = (passes * frames_per_pass) as f64;
    (
        n / wall0.elapsed().as_secs_f64(),
        n / (thread_cpu_s() - cpu0),
    )
}

fn main() {
    let path = std::env::args().nth(1).unwrap_or_else(|| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../shared/captures/beast/ulss7-2018-04-03.beast"
        )
        .into()
    });
    let capture = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut frames: Vec<Vec<u8>> = Vec::new();
    BeastFramer::new().push(&capture, |f| {
        if matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
            frames.push(f.data.to_vec());
        }
    });
    let n = frames.len();
    println!("{path}: {} bytes, {n} Mode S frames", capture.len());
    let opts = DecodeOptions::default();

    let core = measure(n, 2.0, || {
        let mut acc = 0u64;
        for f in &frames {
            if let Ok(m) = modes::decode(black_box(f), &opts) {
                acc = acc.wrapping_add(u64::from(m.address));
            }
        }
        acc
    });
    let framer_only = measure(n, 1.0, || {
        let mut framer = BeastFramer::new();
        let mut bytes = 0u64;
        framer.push(black_box(&capture), |f| bytes += f.data.len() as u64);
        bytes
    });
    let framer_decode = measure(n, 1.0, || {
        let mut framer = BeastFramer::new();
        let mut acc = 0u64;
        framer.push(black_box(&capture), |f| {
            if matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
                if let Ok(m) = modes::decode(f.data, &opts) {
                    acc = acc.wrapping_add(u64::from(m.address));
                }
            }
        });
        acc
    });
    let end_to_end = measure(n, 2.0, || {
        let mut framer = BeastFramer::new();
        let mut table: AircraftTable<256> = AircraftTable::new(TrackerConfig::default());
        let mut fixes = 0u64;
        framer.push(black_box(&capture), |f| {
            if !matches!(f.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
                return;
            }
            let t = f.timestamp.unwrap_or(0) as f64 / TICKS_PER_SECOND as f64;
            if let Ok(m) = modes::decode(f.data, &opts) {
                fixes += u64::from(table.update_modes(&m, t).is_some());
            }
        });
        fixes
    });
    let deku = measure(n, 1.0, || {
        let mut ok = 0u64;
        for f in &frames {
            if let Ok((_, frame)) = adsb_deku::Frame::from_bytes((black_box(f), 0)) {
                black_box(frame);
                ok += 1;
            }
        }
        ok
    });
    let rs1090 = measure(n, 1.0, || {
        let mut ok = 0u64;
        for f in &frames {
            if let Ok(m) = rs1090::prelude::Message::try_from(black_box(f.as_slice())) {
                black_box(m);
                ok += 1;
            }
        }
        ok
    });
    let rows = [
        ("trajair-core modes::decode", core),
        ("trajair-core BeastFramer only", framer_only),
        ("trajair-core framer+decode", framer_decode),
        ("trajair-core framer+decode+table", end_to_end),
        ("adsb_deku 0.7.1", deku),
        ("rs1090 0.7.0", rs1090),
    ];
    println!(
        "{:<34} {:>14} {:>14}",
        "decoder", "M frames/s wall", "M frames/s CPU"
    );
    for (name, (wall, cpu)) in rows {
        println!("{name:<34} {:>14.3} {:>14.3}", wall / 1e6, cpu / 1e6);
    }
    println!(
        "CPU-time ratios: end to end / adsb_deku = {:.1}x, decode / adsb_deku = {:.1}x, decode / rs1090 = {:.1}x",
        end_to_end.1 / deku.1,
        core.1 / deku.1,
        core.1 / rs1090.1
    );
}
