//! PTVC firmware for a Cortex-M4F, as a motor-controller board runs it: the trajectory table
//! read and validated in place from its flash sector, a 1 kHz control interrupt (SysTick)
//! that takes one sensor sample, ticks the tracker and commands the torques, and a telemetry
//! loop in thread mode fed from the interrupt through a `heapless` queue, logging with
//! `defmt`.
//!
//! The board here is QEMU's mps2-an386, and its sensors and actuators are a serial link
//! (UART0) to the software robot on the host ([`ptvc_wire`]): each period the interrupt
//! waits for the plant's sample frame, ticks, and answers with the command. The plant is the
//! clock — the tick runs once per sample, as a drive whose loop runs on its encoder sample —
//! so a run is deterministic however fast the host answers. A lost, corrupt or out-of-sequence
//! frame is a missing sample for the tracker (a sensor fault with the safe command).
//!
//! The cost of every tick is measured on TIMER1 (25 MHz) around `Tracker::tick` and sent
//! with the command; under QEMU's `-icount shift=3` one instruction takes 8 ns of virtual
//! time, so one count is 5 retired instructions. Stack use is measured by painting.
//!
//! Build with `--features planar2` or `anthropomorphic3` (the paper's robots, built in) or
//! `chain5`, `chain6` or `chain7` (a URDF arm of that many joints, whose model the host writes
//! into the model sector beside the table's), and `f64` for the soft-float core.
#![no_std]
#![no_main]

mod logger;
mod mps2;

use core::cell::RefCell;
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::{entry, exception};
use critical_section::Mutex;
use heapless::spsc::{Consumer, Producer, Queue};
use mps2::{Counter, Uart, PCLK_HZ};
use ptvc_core::robot::Robot;
use ptvc_core::supervision::TickFault;
use ptvc_core::table::{Header, Table, HEADER_BYTES};
use ptvc_core::tracker::{Status, Tracker};
use ptvc_wire::{decode, encode_to, Frames, FromBoard, Hello, Report, TickReply, ToBoard, WireError};

#[cfg(not(feature = "f64"))]
type T = f32;
#[cfg(feature = "f64")]
type T = f64;

#[cfg(not(any(
    feature = "planar2",
    feature = "anthropomorphic3",
    feature = "chain5",
    feature = "chain6",
    feature = "chain7"
)))]
compile_error!(
    "build the firmware for one robot: --features planar2, anthropomorphic3 or chain5/chain6/chain7"
);

#[cfg(feature = "planar2")]
mod arm {
    /// The robot this board drives.
    pub type Arm = ptvc_core::robot::Planar2<super::T>;
    pub const N: usize = 2;
    /// The model: the paper's, built in.
    pub fn load() -> Result<Arm, ptvc_core::robot::ChainImageError> {
        Ok(Arm::paper())
    }
}
#[cfg(feature = "anthropomorphic3")]
mod arm {
    /// The robot this board drives.
    pub type Arm = ptvc_core::robot::Anthropomorphic3<super::T>;
    pub const N: usize = 3;
    /// The model: the paper's, built in.
    pub fn load() -> Result<Arm, ptvc_core::robot::ChainImageError> {
        Ok(Arm::paper())
    }
}
/// A serial chain of N joints (a URDF arm), its description read from the model sector,
/// where the host (or a flash tool) wrote the image `ptvc_core::robot::SerialChain::
/// write_image` makes.
#[cfg(any(feature = "chain5", feature = "chain6", feature = "chain7"))]
mod arm {
    /// The robot this board drives.
    pub type Arm = ptvc_core::robot::SerialChain<super::T, N>;
    #[cfg(feature = "chain5")]
    pub const N: usize = 5;
    #[cfg(feature = "chain6")]
    pub const N: usize = 6;
    #[cfg(feature = "chain7")]
    pub const N: usize = 7;
    /// The model in the model sector, checked (magic, joint count, CRC, a valid chain).
    pub fn load() -> Result<Arm, ptvc_core::robot::ChainImageError> {
        Arm::from_image(super::model_sector())
    }
}
use arm::{Arm, N};

type Inbound = ToBoard<T, N>;
type Outbound = FromBoard<T, N>;

/// The control period (SysTick at the core clock, which QEMU's mps2 boards run at 25 MHz).
const RATE_HZ: u32 = 1_000;
/// Rows the tracker can re-plan (`ptvc_core::replan`): tables up to 1 023 intervals.
const REPLAN_ROWS: usize = 1024;
/// How long the control interrupt waits for a frame before it counts the sample as lost:
/// one second of board time (the host answers in microseconds; only a dead link waits it).
const LINK_TIMEOUT_COUNTS: u32 = PCLK_HZ;
/// The stack paint.
const PAINT: u32 = 0xC0FF_EE11;
/// The most board time the work between ticks takes in a period (counts of [`Counter`]):
/// half the period. The other half is the tick, the sample's frame in and the command's
/// out, and the telemetry loop in thread mode. The re-plan stops at this deadline within
/// one row (`Tracker::background_while`); it goes on in the next period.
const BACKGROUND_COUNTS: u32 = PCLK_HZ / RATE_HZ / 2;

/// What the control interrupt tells the telemetry loop about a period.
#[derive(Clone, Copy)]
struct Telemetry {
    seq: u32,
    cost: u32,
    status: Option<Status>,
    fault: Option<TickFault>,
    /// Why the sample was missing, if it was.
    lost: Option<WireError>,
}

/// Everything the control interrupt owns.
struct Control {
    uart: Uart,
    counter: Counter,
    frames: Frames,
    table: Table<'static, T, N>,
    /// The robot's model (the tracker's, built again at every configuration).
    arm: Arm,
    tracker: Option<Tracker<'static, T, Arm, N, REPLAN_ROWS>>,
    /// A copy of the tracker kept by `Checkpoint` (benchmarks tick one state many times).
    saved: Option<Tracker<'static, T, Arm, N, REPLAN_ROWS>>,
    /// `saved` holds a checkpoint of this configuration's tracker.
    checkpointed: bool,
    expected: u32,
    /// The period of the last good sample, for dead reckoning over a missing one.
    dt: T,
    report: Report,
    /// The most board time one row of the work between ticks has taken (counts).
    largest_row: u32,
    telemetry: Producer<'static, Telemetry>,
}

/// Where the control state lives: in `.uninit` (neither zeroed nor copied at reset), written
/// once by `main` before the control interrupt is enabled. Held as `Option<Control>` in the
/// mutex itself it was all `.data` (its `None` is not all zero bytes): 12.7–40.1 KB of flash
/// holding an image of nothing, copied into RAM at every reset.
#[link_section = ".uninit.CONTROL"]
static mut CONTROL_STORAGE: MaybeUninit<Control> = MaybeUninit::uninit();
/// The control state, once `main` has written it ([`CONTROL_STORAGE`]).
static CONTROL: Mutex<RefCell<Option<&'static mut Control>>> = Mutex::new(RefCell::new(None));
static FINISHED: AtomicBool = AtomicBool::new(false);
static TICKS: AtomicU32 = AtomicU32::new(0);

/// Ticks so far (the defmt timestamp).
pub fn ticks() -> u32 {
    TICKS.load(Ordering::Relaxed)
}

unsafe extern "C" {
    static _table_start: u8;
    static _table_size: u8;
    static _model_start: u8;
    static _model_size: u8;
    static __sheap: u32;
    static _stack_start: u32;
}

/// The table's flash sector.
fn table_sector() -> &'static [u8] {
    // SAFETY: the linker script reserves [_table_start, _table_start + _table_size) for the
    // table, which QEMU's loader (or a flash tool) writes before reset; nothing writes it
    // at run time. Only the symbols' addresses are used.
    unsafe {
        let start = core::ptr::addr_of!(_table_start);
        let size = core::ptr::addr_of!(_table_size) as usize;
        core::slice::from_raw_parts(start, size)
    }
}

/// The model's flash sector (read by the chain builds only).
#[cfg_attr(not(any(feature = "chain5", feature = "chain6", feature = "chain7")), allow(dead_code))]
fn model_sector() -> &'static [u8] {
    // SAFETY: as for `table_sector`, for the region the linker script reserves for the
    // robot's model.
    unsafe {
        let start = core::ptr::addr_of!(_model_start);
        let size = core::ptr::addr_of!(_model_size) as usize;
        core::slice::from_raw_parts(start, size)
    }
}

/// The table at the start of its sector, validated (header and every row's CRC).
fn load_table() -> Result<Table<'static, T, N>, ptvc_core::table::TableError> {
    let sector = table_sector();
    let header = Header::parse(sector.get(..HEADER_BYTES).unwrap_or(&[]))?;
    let len = HEADER_BYTES + header.rows as usize * header.row_stride as usize;
    Table::from_bytes(sector.get(..len).unwrap_or(sector))
}

/// Fills the unused stack (from the end of .bss to just below the current frame) with
/// [`PAINT`], before any interrupt is enabled.
fn paint_stack() {
    let sp = cortex_m::register::msp::read() as usize;
    // SAFETY: the words between the heap start and 64 bytes below the live stack pointer
    // belong to no object: the stack grows down towards them and nothing else uses them.
    unsafe {
        let mut p = core::ptr::addr_of!(__sheap) as usize;
        while p + 4 <= sp - 64 {
            core::ptr::write_volatile(p as *mut u32, PAINT);
            p += 4;
        }
    }
}

/// Deepest stack use since [`paint_stack`] (bytes): from the stack top down to the lowest
/// overwritten word.
fn stack_depth() -> u32 {
    // SAFETY: reads of the painted region, see `paint_stack`.
    unsafe {
        let top = core::ptr::addr_of!(_stack_start) as usize;
        let mut p = core::ptr::addr_of!(__sheap) as usize;
        while p < top && core::ptr::read_volatile(p as *const u32) == PAINT {
            p += 4;
        }
        (top - p) as u32
    }
}

fn send(uart: &mut Uart, msg: &Outbound) {
    if let Err(e) = encode_to(msg, &mut |b| uart.write(b)) {
        defmt::error!("reply not encodable: {}", e);
    }
}

#[entry]
fn main() -> ! {
    paint_stack();
    let mut core = cortex_m::Peripherals::take().unwrap_or_else(|| halt("peripherals taken"));
    let mut uart = Uart::init();
    let counter = Counter::init();
    let table = load_table().unwrap_or_else(|e| {
        // Say so on the link (0 rows: no table), then stop.
        let fingerprint = Header::parse(table_sector()).map_or(0, |h| h.fingerprint);
        let hello =
            Hello { fingerprint, rows: 0, scalar_bytes: core::mem::size_of::<T>() as u8, joints: N as u8 };
        send(&mut uart, &FromBoard::Ready(hello));
        defmt::error!("table refused: {}", e);
        halt("no valid table in the table sector")
    });
    // The hello carries the board's own model's fingerprint, which the host compares with the
    // table's; 0 says the model could not be read (a chain build's model sector), and the
    // board stops after saying so.
    let arm = arm::load();
    send(
        &mut uart,
        &FromBoard::Ready(Hello {
            fingerprint: arm.as_ref().map_or(0, |a| a.fingerprint()),
            rows: table.rows() as u32,
            scalar_bytes: core::mem::size_of::<T>() as u8,
            joints: N as u8,
        }),
    );
    let arm = arm.unwrap_or_else(|e| {
        defmt::error!("robot model refused: {}", e);
        halt("no valid robot model")
    });
    defmt::info!("ptvc firmware up: {} rows, robot {=u32:#x}", table.rows() as u32, table.fingerprint());

    let queue: &'static mut Queue<Telemetry, 32> =
        cortex_m::singleton!(: Queue<Telemetry, 32> = Queue::new()).unwrap_or_else(|| halt("queue taken"));
    let (producer, mut consumer) = queue.split();
    // SAFETY: `main` runs once and this is the only reference ever made to the storage; the
    // control interrupt reaches it only through `CONTROL`, after this.
    let storage = unsafe { &mut *core::ptr::addr_of_mut!(CONTROL_STORAGE) };
    let control = storage.write(Control {
        uart,
        counter,
        frames: Frames::new(),
        table,
        arm,
        tracker: None,
        saved: None,
        checkpointed: false,
        expected: 0,
        dt: 1.0 / RATE_HZ as T,
        report: Report::default(),
        largest_row: 0,
        telemetry: producer,
    });
    critical_section::with(|cs| {
        CONTROL.borrow(cs).replace(Some(control));
    });

    core.SYST.set_clock_source(SystClkSource::Core);
    core.SYST.set_reload(PCLK_HZ / RATE_HZ - 1);
    core.SYST.clear_current();
    core.SYST.enable_interrupt();
    core.SYST.enable_counter();

    loop {
        telemetry(&mut consumer);
        if FINISHED.load(Ordering::Acquire) {
            telemetry(&mut consumer);
            defmt::info!("run finished");
            cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_SUCCESS);
        }
        cortex_m::asm::wfi();
    }
}

/// The telemetry loop's work: every fault, and a line per second of ticks.
fn telemetry(consumer: &mut Consumer<'static, Telemetry>) {
    while let Some(t) = consumer.dequeue() {
        if let Some(why) = t.lost {
            defmt::warn!("tick {}: sample missing ({}): {}", t.seq, why, t.fault);
        } else if let Some(fault) = t.fault {
            defmt::warn!("tick {}: refused: {}", t.seq, fault);
        } else if t.seq % RATE_HZ == 0 {
            defmt::info!("tick {}: {} counts, {}", t.seq, t.cost, t.status);
        }
    }
}

fn halt(why: &'static str) -> ! {
    defmt::error!("halted: {=str}", why);
    cortex_m_semihosting::debug::exit(cortex_m_semihosting::debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    halt("panic")
}

/// The control interrupt: one period.
#[exception]
fn SysTick() {
    critical_section::with(|cs| {
        if let Some(c) = CONTROL.borrow(cs).borrow_mut().as_mut() {
            period(c);
        }
    });
}

/// One period: wait for the plant's frame, act on it, answer.
fn period(c: &mut Control) {
    if FINISHED.load(Ordering::Acquire) {
        // The run is over: no more frames will come; the telemetry loop exits.
        return;
    }
    let started = c.counter.now();
    let mut frame = None;
    while frame.is_none() {
        if started.wrapping_sub(c.counter.now()) > LINK_TIMEOUT_COUNTS {
            break;
        }
        if let Some(byte) = c.uart.read() {
            frame = c.frames.push(byte).map(|f| f.and_then(decode::<Inbound>));
        }
    }
    let msg = frame.unwrap_or(Err(WireError::Framing));
    let is_sample = matches!(msg, Ok(ToBoard::Sample { .. }));
    let reply = match msg {
        Ok(ToBoard::Sample { seq, dt, m }) if seq == c.expected => match c.tracker.as_mut() {
            Some(t) => {
                c.dt = dt;
                let before = c.counter.now();
                let result = t.tick(&m, dt);
                let cost = before.wrapping_sub(c.counter.now());
                tick_reply(c, result, cost, None)
            }
            None => FromBoard::Refused(WireError::Message),
        },
        Ok(ToBoard::Sample { .. }) => missing(c, WireError::Sequence),
        Ok(other) => command(c, other),
        Err(e) => missing(c, e),
    };
    send(&mut c.uart, &reply);
    if is_sample {
        // The rest of the period, once the command is out: the estimator's fit, the
        // look-ahead and re-planning (as configured), outside the tick's measured cost, up
        // to the configured rows and as long as one more row of the largest seen so far
        // ends within BACKGROUND_COUNTS.
        if let Some(t) = c.tracker.as_mut() {
            let rows = t.config().extensions.replan.map_or(0, |r| r.rows_per_period as usize);
            let (counter, largest) = (&c.counter, &mut c.largest_row);
            let before = counter.now();
            let (mut last, mut deferred) = (None, false);
            let done = t.background_while(rows, || {
                // Called before each row: the time since the call before is one row's.
                let now = counter.now();
                if let Some(l) = last.replace(now) {
                    *largest = (*largest).max(l.wrapping_sub(now));
                }
                let in_time = before.wrapping_sub(now).saturating_add(*largest) <= BACKGROUND_COUNTS;
                deferred |= !in_time;
                in_time
            });
            let cost = before.wrapping_sub(c.counter.now());
            let r = &mut c.report;
            r.background_deferred = r.background_deferred.saturating_add(u32::from(deferred));
            r.background_rows = r.background_rows.saturating_add(done as u32);
            r.background_cost = r.background_cost.saturating_add(cost);
            r.background_max = r.background_max.max(cost);
        }
    }
}

/// The messages other than samples. Never inlined: their temporaries (a tracker being built,
/// a copy) get a frame of their own instead of adding to the tick's.
#[inline(never)]
fn command(c: &mut Control, msg: Inbound) -> Outbound {
    match msg {
        ToBoard::Configure(cfg) => {
            c.expected = 0;
            c.report = Report::default();
            c.largest_row = 0;
            c.saved = None;
            c.tracker = None;
            // Built where it stays (the tracker with its profile is kilobytes), and the
            // checkpoint's slot with it, so that `Checkpoint` and `Rewind` copy in place.
            let built = Tracker::build_into(&mut c.tracker, c.arm, c.table, cfg);
            if built.is_ok() {
                let _ = Tracker::build_into(&mut c.saved, c.arm, c.table, cfg);
            }
            c.checkpointed = false;
            FromBoard::Configured(built)
        }
        ToBoard::SetLimits(limits) => match c.tracker.as_mut() {
            Some(t) => FromBoard::LimitsSet(t.set_limits(limits)),
            None => FromBoard::Refused(WireError::Message),
        },
        ToBoard::Checkpoint => {
            c.checkpointed = match (c.saved.as_mut(), c.tracker.as_ref()) {
                (Some(saved), Some(live)) => {
                    saved.clone_from(live);
                    true
                }
                _ => false,
            };
            FromBoard::Done(c.checkpointed)
        }
        ToBoard::Rewind => {
            if let (true, Some(saved), Some(live)) = (c.checkpointed, c.saved.as_ref(), c.tracker.as_mut()) {
                live.clone_from(saved);
            }
            FromBoard::Done(c.checkpointed)
        }
        ToBoard::Finish => {
            c.report.stack_bytes = stack_depth();
            FINISHED.store(true, Ordering::Release);
            FromBoard::Report(c.report)
        }
        // Samples are the caller's.
        ToBoard::Sample { .. } => FromBoard::Refused(WireError::Message),
    }
}

/// A sample that did not come, or came broken: the tracker's missing-sample tick.
fn missing(c: &mut Control, why: WireError) -> Outbound {
    c.report.missing += 1;
    match c.tracker.as_mut() {
        Some(t) => {
            let result = Err(t.sample_missing(c.dt));
            tick_reply(c, result, 0, Some(why))
        }
        None => FromBoard::Refused(why),
    }
}

fn tick_reply(
    c: &mut Control,
    result: Result<ptvc_core::tracker::Command<T, N>, ptvc_core::tracker::TickError<T, N>>,
    cost: u32,
    lost: Option<WireError>,
) -> Outbound {
    let Some(t) = c.tracker.as_ref() else { return FromBoard::Refused(WireError::Message) };
    let seq = c.expected;
    c.expected = c.expected.wrapping_add(1);
    let r = &mut c.report;
    r.ticks += 1;
    r.max_cost = r.max_cost.max(cost);
    r.overruns += u32::from(cost > PCLK_HZ / RATE_HZ);
    TICKS.store(r.ticks, Ordering::Relaxed);
    let (status, fault) = match &result {
        Ok(cmd) => (Some(cmd.status), None),
        Err(e) => (Some(e.safe.status), Some(e.fault)),
    };
    // A full queue drops telemetry, never a tick.
    let _ = c.telemetry.enqueue(Telemetry { seq, cost, status, fault, lost });
    FromBoard::Tick(TickReply {
        seq,
        result,
        sigma: t.sigma(),
        sigma_dot: t.sigma_dot(),
        latched: t.latched_fault(),
        cost,
    })
}
