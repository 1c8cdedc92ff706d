//! Decode harness: links trajair-core's Beast framer, Mode S decoder and aircraft table into
//! a bare-metal Cortex-M4F image, decodes a bundled Beast capture (`fixtures/ulss7-head.beast`)
//! and prints a summary over semihosting, then exits through semihosting (status 0, or 1 on a
//! panic). Run under `qemu-system-arm -M netduinoplus2` (see `.cargo/config.toml`); its flash
//! and RAM footprint is what `arm-none-eabi-size` reports for this ELF, plus the stack
//! high-water mark printed here (measured by painting the free RAM at boot).
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use panic_semihosting as _;
use trajair_core::framing::{BeastFramer, FrameKind, TICKS_PER_SECOND};
use trajair_core::modes::{self, DecodeOptions};
use trajair_core::tracks::{AircraftTable, TrackerConfig};

static CAPTURE: &[u8] = include_bytes!("../../fixtures/ulss7-head.beast");

/// Aircraft table capacity on the device.
const AIRCRAFT: usize = 64;
#[path = "../stack_paint.rs"]
mod stack_paint;
use stack_paint::{paint_stack, stack_high_water};

#[derive(Default)]
struct Counts {
    mode_s: u32,
    rejected: u32,
    df: [u32; 25],
    positions: u32,
    last_fix: Option<(u32, f64, f64)>,
}

#[entry]
fn main() -> ! {
    paint_stack();
    run();
    hprintln!("stack_high_water_bytes={}", stack_high_water());
    debug::exit(debug::EXIT_SUCCESS);
    #[allow(clippy::empty_loop)]
    loop {}
}

#[inline(never)]
fn run() {
    let mut framer = BeastFramer::new();
    let mut table: AircraftTable<AIRCRAFT> = AircraftTable::new(TrackerConfig::default());
    let options = DecodeOptions::default();
    let mut counts = Counts::default();
    // Fed in serial-sized chunks, as a UART DMA buffer would deliver them.
    for chunk in CAPTURE.chunks(256) {
        framer.push(chunk, |frame| {
            if !matches!(frame.kind, FrameKind::ModeSShort | FrameKind::ModeSLong) {
                return;
            }
            match modes::decode(frame.data, &options) {
                Ok(msg) => {
                    counts.mode_s += 1;
                    if let Some(n) = counts.df.get_mut(msg.df as usize) {
                        *n += 1;
                    }
                    let t = frame.timestamp.unwrap_or(0) as f64 / TICKS_PER_SECOND as f64;
                    if let Some(fix) = table.update_modes(&msg, t) {
                        counts.positions += 1;
                        counts.last_fix = Some((fix.address, fix.lat, fix.lon));
                    }
                }
                Err(_) => counts.rejected += 1,
            }
        });
    }
    let s = framer.stats();
    hprintln!(
        "frames={} mode_ac={} mode_s_short={} mode_s_long={} escapes={} resyncs={} garbage_bytes={}",
        s.total_frames(),
        s.count(FrameKind::ModeAc),
        s.count(FrameKind::ModeSShort),
        s.count(FrameKind::ModeSLong),
        s.escapes,
        s.resyncs,
        s.garbage_bytes
    );
    hprintln!(
        "mode_s_decoded={} crc_rejected={} df0={} df4={} df5={} df11={} df16={} df17={} df20={} df21={}",
        counts.mode_s,
        counts.rejected,
        counts.df[0],
        counts.df[4],
        counts.df[5],
        counts.df[11],
        counts.df[16],
        counts.df[17],
        counts.df[20],
        counts.df[21]
    );
    hprintln!("positions={} aircraft={}", counts.positions, table.len());
    if let Some((address, lat, lon)) = counts.last_fix {
        hprintln!("last_fix hex={:06x} lat={:.5} lon={:.5}", address, lat, lon);
    }
}
