//! The two peripherals of QEMU's mps2-an386 board the firmware uses, both ARM CMSDK APB
//! parts at their AN386 addresses: UART0 (the plant link) and TIMER1 (a free-running
//! 25 MHz down-counter for measuring the tick). Register maps from ARM's CMSDK technical
//! reference (DDI 0479): UART DATA/STATE/CTRL/BAUDDIV at 0x0/0x4/0x8/0x10, timer
//! CTRL/VALUE/RELOAD at 0x0/0x4/0x8.

use core::ptr::{read_volatile, write_volatile};

const UART0: usize = 0x4000_4000;
const TIMER1: usize = 0x4000_1000;
/// The board's peripheral clock (Hz): what TIMER1 counts.
pub const PCLK_HZ: u32 = 25_000_000;

fn reg(base: usize, offset: usize) -> *mut u32 {
    (base + offset) as *mut u32
}

/// UART0, polled.
pub struct Uart;

impl Uart {
    /// Enables transmitter and receiver. QEMU moves bytes as fast as its character device
    /// takes them; the divider only has to be valid (≥ 16).
    pub fn init() -> Self {
        // SAFETY: UART0's registers on this board; nothing else touches them.
        unsafe {
            write_volatile(reg(UART0, 0x10), 16);
            write_volatile(reg(UART0, 0x08), 0b11);
        }
        Uart
    }

    /// Sends one byte, waiting while the transmit buffer is full.
    pub fn write(&mut self, byte: u8) {
        // SAFETY: as in `init`.
        unsafe {
            while read_volatile(reg(UART0, 0x04)) & 1 != 0 {}
            write_volatile(reg(UART0, 0x00), u32::from(byte));
        }
    }

    /// A received byte, if one is waiting.
    pub fn read(&mut self) -> Option<u8> {
        // SAFETY: as in `init`.
        unsafe { (read_volatile(reg(UART0, 0x04)) & 2 != 0).then(|| read_volatile(reg(UART0, 0x00)) as u8) }
    }
}

/// TIMER1 as a free-running 32-bit down-counter at [`PCLK_HZ`].
pub struct Counter;

impl Counter {
    /// Starts the counter from 2³² − 1.
    pub fn init() -> Self {
        // SAFETY: TIMER1's registers on this board; nothing else touches them.
        unsafe {
            write_volatile(reg(TIMER1, 0x08), u32::MAX);
            write_volatile(reg(TIMER1, 0x04), u32::MAX);
            write_volatile(reg(TIMER1, 0x00), 1);
        }
        Counter
    }

    /// The counter now (it counts down).
    #[inline(always)]
    pub fn now(&self) -> u32 {
        // SAFETY: a read of TIMER1's VALUE register.
        unsafe { read_volatile(reg(TIMER1, 0x04)) }
    }
}
