//! A 64-bit SysTick clock shared by the firmware binaries: the 24-bit down-counter plus a
//! wrap count kept by the SysTick exception (configured by each binary: reload 0xFF_FFFF on
//! the core clock). Under `qemu-system-arm -icount shift=0` it counts emulated instructions.
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m_rt::exception;

static WRAPS: AtomicU32 = AtomicU32::new(0);

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// SysTick ticks since it was started. Reads the wrap count on both sides of the counter,
/// so a wrap between the two reads is never half seen.
pub fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let cvr = cortex_m::peripheral::SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w {
            return ((w as u64) << 24) + (0x00FF_FFFF - cvr) as u64;
        }
    }
}
