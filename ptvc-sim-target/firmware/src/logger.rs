//! The `defmt` global logger: frames over semihosting to the host's standard output (QEMU:
//! `-semihosting-config enable=on,target=native,chardev=…` sends them to a file; read it with
//! `defmt-print -e <the firmware ELF>`). Logging happens in thread mode, between ticks.

use core::sync::atomic::{AtomicBool, Ordering};
use cortex_m_semihosting::hio::{self, HostStream};

#[defmt::global_logger]
struct Logger;

static TAKEN: AtomicBool = AtomicBool::new(false);
static mut RESTORE: critical_section::RestoreState = critical_section::RestoreState::invalid();
static mut ENCODER: defmt::Encoder = defmt::Encoder::new();
static mut STREAM: Option<HostStream> = None;

fn write_out(bytes: &[u8]) {
    // SAFETY: only called between `acquire` and `release`, inside the critical section.
    #[allow(static_mut_refs)]
    unsafe {
        if STREAM.is_none() {
            STREAM = hio::hstdout().ok();
        }
        if let Some(s) = STREAM.as_mut() {
            let _ = s.write_all(bytes);
        }
    }
}

// SAFETY: `acquire` enters a critical section and refuses re-entry; `release` ends it. The
// encoder and the stream are used only in between.
unsafe impl defmt::Logger for Logger {
    fn acquire() {
        // SAFETY: paired with `release` below.
        let restore = unsafe { critical_section::acquire() };
        if TAKEN.swap(true, Ordering::Relaxed) {
            panic!("defmt logger taken reentrantly");
        }
        // SAFETY: inside the critical section.
        #[allow(static_mut_refs)]
        unsafe {
            RESTORE = restore;
            ENCODER.start_frame(write_out);
        }
    }

    unsafe fn flush() {}

    unsafe fn release() {
        // SAFETY: inside the critical section entered by `acquire`.
        #[allow(static_mut_refs)]
        unsafe {
            ENCODER.end_frame(write_out);
            TAKEN.store(false, Ordering::Relaxed);
            critical_section::release(RESTORE);
        }
    }

    unsafe fn write(bytes: &[u8]) {
        // SAFETY: inside the critical section entered by `acquire`.
        #[allow(static_mut_refs)]
        unsafe {
            ENCODER.write(bytes, write_out);
        }
    }
}

defmt::timestamp!("{=u32}", crate::ticks());
