//! Minimal polled driver for the STM32F405 USART (RM0090 rev 19, section 30.6: SR at 0x00, DR
//! at 0x04, BRR at 0x08, CR1 at 0x0C; 8N1, oversampling by 16), and the RCC/GPIO setup that
//! routes USART1 to PA9/PA10 and USART2 to PA2/PA3 (alternate function 7, RM0090 8.4 and
//! the STM32F405 datasheet's alternate-function table).
//!
//! QEMU 7.2's `netduinoplus2` wires its `-serial` options to USART1, USART2, ... in order
//! (`hw/arm/stm32f405_soc.c`: `usart_addr[]`, one `serial_hd(i)` each), takes a received
//! byte only while RXNE is clear (so the line is paced by the firmware's reads: no
//! overruns), writes DR synchronously, and does not model the RCC or the GPIOs (writes to
//! them are ignored). The clock tree (HSE + PLL to 168 MHz, APB2 84 MHz, APB1 42 MHz) that
//! the BRR values below assume is not set up here: real hardware needs it first.

/// USART1: the Beast input (APB2).
pub const USART1: usize = 0x4001_1000;
/// USART2: the link to the host (APB1).
pub const USART2: usize = 0x4000_4400;

/// BRR for 3,000,000 baud on APB2 at 84 MHz: USARTDIV 1.75 (mantissa 1, fraction 12/16).
pub const BRR_3M_APB2: u32 = (1 << 4) | 12;
/// BRR for 921,600 baud on APB1 at 42 MHz: USARTDIV 2.848 -> 2 + 14/16 (913,043 baud, -0.9 %).
pub const BRR_921600_APB1: u32 = (2 << 4) | 14;

const SR: usize = 0x00;
const DR: usize = 0x04;
const BRR: usize = 0x08;
const CR1: usize = 0x0C;
const SR_ORE: u32 = 1 << 3;
const SR_RXNE: u32 = 1 << 5;
const SR_TXE: u32 = 1 << 7;
const CR1_RE: u32 = 1 << 2;
const CR1_TE: u32 = 1 << 3;
const CR1_UE: u32 = 1 << 13;

const RCC: usize = 0x4002_3800;
const RCC_AHB1ENR: usize = RCC + 0x30;
const RCC_APB1ENR: usize = RCC + 0x40;
const RCC_APB2ENR: usize = RCC + 0x44;
const GPIOA: usize = 0x4002_0000;

fn rd(addr: usize) -> u32 {
    // SAFETY: `addr` is one of the peripheral registers named above (always mapped on the
    // STM32F405; QEMU ignores the ones it does not model).
    unsafe { core::ptr::read_volatile(addr as *const u32) }
}

fn wr(addr: usize, v: u32) {
    // SAFETY: as in `rd`.
    unsafe { core::ptr::write_volatile(addr as *mut u32, v) }
}

/// Clocks USART1, USART2 and GPIOA, and puts PA2/PA3/PA9/PA10 on alternate function 7.
pub fn enable_pins_and_clocks() {
    wr(RCC_AHB1ENR, rd(RCC_AHB1ENR) | 1); // GPIOAEN
    wr(RCC_APB1ENR, rd(RCC_APB1ENR) | (1 << 17)); // USART2EN
    wr(RCC_APB2ENR, rd(RCC_APB2ENR) | (1 << 4)); // USART1EN
    let mut moder = rd(GPIOA);
    for pin in [2, 3, 9, 10] {
        moder = (moder & !(3 << (2 * pin))) | (2 << (2 * pin));
    }
    wr(GPIOA, moder);
    let afrl = rd(GPIOA + 0x20) & !(0xFF << 8);
    wr(GPIOA + 0x20, afrl | (7 << 8) | (7 << 12)); // PA2, PA3
    let afrh = rd(GPIOA + 0x24) & !(0xFF << 4);
    wr(GPIOA + 0x24, afrh | (7 << 4) | (7 << 8)); // PA9, PA10
}

/// One USART, polled.
pub struct Usart {
    base: usize,
    /// Bytes the hardware lost because DR was not read in time (SR.ORE).
    pub overruns: u32,
}

impl Usart {
    /// `base` must be a USART's register block ([`USART1`], [`USART2`]).
    pub const fn new(base: usize) -> Self {
        Usart { base, overruns: 0 }
    }

    /// 8N1 at the rate `brr` encodes, receiver and transmitter on.
    pub fn init(&mut self, brr: u32) {
        wr(self.base + CR1, 0);
        wr(self.base + BRR, brr);
        wr(self.base + CR1, CR1_UE | CR1_TE | CR1_RE);
    }

    /// A received byte, if one is waiting (counts an overrun it clears).
    pub fn read(&mut self) -> Option<u8> {
        let sr = rd(self.base + SR);
        if sr & SR_ORE != 0 {
            self.overruns = self.overruns.wrapping_add(1);
        }
        if sr & (SR_RXNE | SR_ORE) == 0 {
            return None;
        }
        // reading DR after SR clears RXNE and ORE
        let b = rd(self.base + DR) as u8;
        if sr & SR_RXNE != 0 {
            Some(b)
        } else {
            None
        }
    }

    /// Writes `b` if the transmit register is free.
    pub fn try_write(&mut self, b: u8) -> bool {
        if rd(self.base + SR) & SR_TXE == 0 {
            return false;
        }
        wr(self.base + DR, b as u32);
        true
    }
}
