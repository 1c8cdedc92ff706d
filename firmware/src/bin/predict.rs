//! Predict harness: runs the int8 TrajAirNet (`trajair_core::model`) on the bundled model
//! (`models/edge-w5e-q2.tjq8`, read in place from flash) and the fixed scene of
//! `predict_scene.rs`, printing the same lines as the host twin
//! (`core-nostd/examples/predict_host.rs`) over semihosting; then the cost figures:
//! instructions per MAC of a TCN-sized convolution (weights in flash) and of the whole
//! prediction, counted with SysTick under `qemu-system-arm -icount shift=0` (1 virtual ns
//! per instruction, SysTick on the 168 MHz core clock, calibrated with a 2-instruction
//! loop), the cost of the receiver's per-second prediction for scenes of 1, 3, 5 and 8
//! aircraft (best of 5; their checksums equal the host twin's), and the stack high-water mark
//! (free RAM painted at boot).
#![no_std]
#![no_main]

use core::fmt::Write as _;

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hio, hprintln};
use panic_semihosting as _;
use trajair_core::kernels::gemm::best_path;
use trajair_core::model::{Model, Scratch};

#[path = "../predict_scene.rs"]
mod predict_scene;

/// 4-aligned copy of the model file in flash (the reader views it in place).
#[repr(C, align(4))]
struct Aligned<T: ?Sized>(T);
static MODEL: &Aligned<[u8]> = &Aligned(*include_bytes!(concat!(env!("OUT_DIR"), "/model.tjq8")));

/// Room for 8 agents (the receiver's scene size; the 3-agent scene uses the first three).
static mut SCRATCH: Scratch<8> = Scratch::new();
static mut COL: [i16; 11 * 384] = [0; 11 * 384];
static mut ACC: [i32; 11 * 96] = [0; 11 * 96];

#[path = "../stack_paint.rs"]
mod stack_paint;
use stack_paint::{paint_stack, stack_high_water};

#[path = "../systick.rs"]
mod systick;

/// 2 instructions per iteration (`subs`, `bne`).
#[inline(never)]
fn spin(n: u32) {
    // SAFETY: register-only countdown loop.
    unsafe {
        core::arch::asm!("2:", "subs {0}, {0}, #1", "bne 2b", inout(reg) n => _, options(nomem, nostack));
    }
}

struct Host(hio::HostStream);

impl core::fmt::Write for Host {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        self.0.write_str(s)
    }
}

#[entry]
fn main() -> ! {
    paint_stack();
    let mut cp = cortex_m::Peripherals::take().unwrap();
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(0x00FF_FFFF);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();
    let code = run();
    hprintln!("stack_high_water_bytes={}", stack_high_water());
    debug::exit(code);
    #[allow(clippy::empty_loop)]
    loop {}
}

fn run() -> debug::ExitStatus {
    let Ok(stdout) = hio::hstdout() else { return debug::EXIT_FAILURE };
    let mut out = Host(stdout);
    let model = match Model::parse(&MODEL.0) {
        Ok(m) => m,
        Err(e) => {
            hprintln!("model error: {}", e);
            return debug::EXIT_FAILURE;
        }
    };
    // SAFETY: the only reference to these statics, taken once in this single-threaded program.
    let (scratch, col, acc) = unsafe { (&mut *core::ptr::addr_of_mut!(SCRATCH), &mut *core::ptr::addr_of_mut!(COL), &mut *core::ptr::addr_of_mut!(ACC)) };
    // calibration: 2,000,000 instructions
    let t0 = systick::ticks();
    spin(1_000_000);
    let cal = (systick::ticks() - t0).max(1);
    let instr = |t: u64| t * 2_000_000 / cal;

    let t0 = systick::ticks();
    let r = predict_scene::run(&model, scratch, &mut out);
    let pred_instr = instr(systick::ticks() - t0);
    if r.is_err() {
        return debug::EXIT_FAILURE;
    }
    let (enc, dec) = model.config().macs(3);
    let samples = predict_scene::SAMPLES.min(if model.config().modes > 0 { model.config().modes } else { predict_scene::SAMPLES }) as u64;
    let macs = enc + samples * dec;

    // one TCN convolution: im2col once (untimed), then the matrix kernel (timed alone)
    if predict_scene::conv_prepare(col, acc).is_err() {
        return debug::EXIT_FAILURE;
    }
    let t0 = systick::ticks();
    let ok = predict_scene::conv_run(col, acc).is_ok();
    let conv_instr = instr(systick::ticks() - t0);
    let conv_macs = predict_scene::conv_macs();
    let _ = writeln!(out, "conv_checksum={} ok={}", predict_scene::conv_checksum(acc), ok);
    hprintln!("path={:?} calibration_ticks_per_2M_instructions={}", best_path(), cal);
    hprintln!("conv_macs={} conv_instructions={} conv_instructions_per_mac_x1000={}", conv_macs, conv_instr, conv_instr * 1000 / conv_macs);
    hprintln!("predict_macs={} predict_instructions={} predict_instructions_per_mac_x1000={}", macs, pred_instr, pred_instr * 1000 / macs.max(1));
    // the receiver's per-second cost: one scene of n aircraft, best of 5, against the
    // 168 MHz budget (1 instruction a cycle, the M4's best case: flash wait states and
    // multi-cycle loads make real cycles more)
    for n in [1usize, 3, 5, 8] {
        let agents = predict_scene::cost_scene(n);
        let t0 = systick::ticks();
        let r = predict_scene::predict_cost(&model, scratch, &agents[..n]);
        let i = instr(systick::ticks() - t0);
        match r {
            Ok(h) => {
                let _ = writeln!(out, "cost_checksum agents={n} checksum={h:016x}");
                hprintln!("cost agents={} instructions={} permille_of_168mhz_second={}", n, i, i * 1000 / 168_000_000);
            }
            Err(e) => {
                hprintln!("cost agents={} error={}", n, e);
                return debug::EXIT_FAILURE;
            }
        }
    }
    debug::EXIT_SUCCESS
}
