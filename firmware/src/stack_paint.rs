//! Stack high-water measurement shared by the firmware harnesses: free RAM is painted with a
//! pattern at boot and the lowest overwritten word is found afterwards.

const PAINT: u32 = 0xA5A5_A5A5;

extern "C" {
    /// End of .bss/.data (start of free RAM), from cortex-m-rt's link.x.
    static mut __sheap: u32;
    /// Initial stack pointer (top of RAM), from cortex-m-rt's link.x.
    static _stack_start: u32;
}

/// Fills the free RAM between the statics and (current SP - margin) with a pattern.
pub fn paint_stack() {
    let sp = cortex_m::register::msp::read();
    let start = core::ptr::addr_of_mut!(__sheap) as u32;
    let end = sp.saturating_sub(256) & !3;
    let mut p = start;
    while p < end {
        // SAFETY: [start, end) is RAM that nothing uses yet: above the statics and well below
        // the live stack frames of this function.
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
}

/// Bytes of stack used so far: from the top of RAM down to the lowest overwritten word.
pub fn stack_high_water() -> u32 {
    let start = core::ptr::addr_of_mut!(__sheap) as u32;
    let top = core::ptr::addr_of!(_stack_start) as u32;
    let mut p = start;
    // SAFETY: reading RAM words between the statics and the stack top.
    while p < top && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    top - p
}
