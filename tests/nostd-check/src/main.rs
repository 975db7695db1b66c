//! Proof that ptvc-core is `no_std` and allocation-free: this binary has no std, no alloc,
//! no C runtime and no global allocator. It builds a table in a stack buffer, validates it,
//! and ticks a PTVC tracker for both paper robots and a generic serial chain in f32 against an
//! ideal plant, then exits with status 0 if all three reached the end of their path.
#![no_std]
#![no_main]

use nalgebra::{Vector2, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::replan::ReplanConfig;
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};
use ptvc_core::table::{table_bytes, write_table, Row, Table};
use ptvc_core::tracker::{Measurement, Mode, Status, Tracker, TrackerConfig};
use ptvc_core::Real;

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    exit(101)
}

#[no_mangle]
pub extern "C" fn rust_eh_personality() {}

fn exit(code: i32) -> ! {
    // SAFETY: the Linux x86_64 exit_group system call; it does not return.
    unsafe { core::arch::asm!("syscall", in("rax") 231, in("rdi") code, options(noreturn)) }
}

#[unsafe(naked)]
#[no_mangle]
pub extern "C" fn _start() -> ! {
    core::arch::naked_asm!("xor rbp, rbp", "and rsp, -16", "call {entry}", "ud2", entry = sym entry)
}

extern "C" fn entry() -> ! {
    let planar = planar_run();
    let spatial = spatial_run();
    let chain = chain_run();
    exit(if planar && spatial && chain { 0 } else { 1 })
}

/// A straight joint-space move of joint `joint` by 0.3 rad from `start`, bang-bang profile.
fn rows<T: Real, R: Robot<T, N>, const N: usize>(robot: &R, start: [f64; N], joint: usize) -> [Row<T, N>; 3] {
    let row = |s: f64, b: f64, a: f64| {
        let mut q = nalgebra::SVector::<T, N>::from_fn(|i, _| T::of(start[i]));
        let mut df = nalgebra::SVector::<T, N>::zeros();
        q[joint] += T::of(s);
        df[joint] = T::one();
        Row {
            s: T::of(s),
            b: T::of(b),
            a: T::of(a),
            f: q,
            df,
            ddf: nalgebra::SVector::zeros(),
            p: robot.tool_position(&q),
            frame: NaturalFrame {
                tangent: Vector3::x(),
                normal: Vector3::y(),
                binormal: Vector3::z(),
                curvature: T::zero(),
            },
        }
    };
    [row(0.0, 0.0, 0.5), row(0.15, 0.15, -0.5), row(0.3, 0.0, 0.0)]
}

fn track<T: Real, R: Robot<T, N> + Copy, const N: usize>(
    robot: R,
    bytes: &[u8],
    start: [f64; N],
    joint: usize,
) -> bool {
    let Ok(table) = Table::<T, N>::from_bytes(bytes) else { return false };
    let mut config = TrackerConfig::paper(Mode::Ptvc, T::of(10.0), TorqueLimits::symmetric(T::of(40.0)));
    // Re-planning between ticks, in a profile held in the tracker (no allocation).
    config.extensions.replan = Some(ReplanConfig::standard());
    let Ok(mut tracker) = Tracker::<T, R, N, 8>::with_replanning(robot, table, config) else { return false };
    let q0 = nalgebra::SVector::<T, N>::from_fn(|i, _| T::of(start[i]));
    let mut m = Measurement { q: q0, qd: nalgebra::SVector::zeros() };
    for _ in 0..20_000 {
        let Ok(cmd) = tracker.tick(&m, T::of(1e-3)) else { return false };
        tracker.background(4);
        m.q = q0;
        m.q[joint] += tracker.sigma();
        m.qd[joint] = tracker.sigma_dot();
        if cmd.status == Status::Finished {
            return true;
        }
    }
    false
}

fn planar_run() -> bool {
    let robot = Planar2::<f32>::paper();
    let start = [0.3, 1.2];
    let mut buffer = [0u8; table_bytes(3, 2, 4)];
    if write_table(&mut buffer, robot.fingerprint(), &rows(&robot, start, 0)).is_err() {
        return false;
    }
    track(robot, &buffer, start, 0) && Vector2::new(1.0f32, 0.0).norm() > 0.0
}

fn spatial_run() -> bool {
    let robot = Anthropomorphic3::<f32>::paper();
    let start = [0.1, 0.6, -1.2];
    let mut buffer = [0u8; table_bytes(3, 3, 4)];
    if write_table(&mut buffer, robot.fingerprint(), &rows(&robot, start, 1)).is_err() {
        return false;
    }
    track(robot, &buffer, start, 1)
}

/// The generic serial chain (RNEA, composite rigid bodies): an arm like the anthropomorphic
/// one (joint 1 about z, joints 2 and 3 about y, links along x).
fn chain_run() -> bool {
    use nalgebra::Matrix3;
    use ptvc_core::robot::{ChainJoint, SerialChain};
    let joint = |axis: Vector3<f32>, x: f32| ChainJoint {
        rotation: Matrix3::identity(),
        translation: Vector3::new(x, 0.0, 0.0),
        axis,
        mass: 1.0,
        com: Vector3::new(0.5, 0.0, 0.0),
        inertia: Matrix3::identity() * 0.05,
    };
    let Ok(robot) = SerialChain::new(
        [joint(Vector3::z(), 0.0), joint(Vector3::y(), 0.2), joint(Vector3::y(), 1.0)],
        Matrix3::identity(),
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 0.0, -9.81),
    ) else {
        return false;
    };
    let start = [0.1, -0.6, 1.2];
    let mut buffer = [0u8; table_bytes(3, 3, 4)];
    if write_table(&mut buffer, robot.fingerprint(), &rows(&robot, start, 1)).is_err() {
        return false;
    }
    track(robot, &buffer, start, 1)
}

// The symbols a freestanding binary must bring itself. Volatile accesses keep the compiler
// from turning these loops back into calls to themselves.

/// # Safety
/// `dest` and `src` valid for `n` bytes.
#[no_mangle]
pub unsafe extern "C" fn memcpy(dest: *mut u8, src: *const u8, n: usize) -> *mut u8 {
    for i in 0..n {
        core::ptr::write_volatile(dest.add(i), core::ptr::read_volatile(src.add(i)));
    }
    dest
}

/// # Safety
/// `dest` and `src` valid for `n` bytes.
#[no_mangle]
pub unsafe extern "C" fn memmove(dest: *mut u8, src: *const u8, n: usize) -> *mut u8 {
    if (dest as usize) < (src as usize) {
        for i in 0..n {
            core::ptr::write_volatile(dest.add(i), core::ptr::read_volatile(src.add(i)));
        }
    } else {
        for i in (0..n).rev() {
            core::ptr::write_volatile(dest.add(i), core::ptr::read_volatile(src.add(i)));
        }
    }
    dest
}

/// # Safety
/// `dest` valid for `n` bytes.
#[no_mangle]
pub unsafe extern "C" fn memset(dest: *mut u8, c: i32, n: usize) -> *mut u8 {
    for i in 0..n {
        core::ptr::write_volatile(dest.add(i), c as u8);
    }
    dest
}

/// # Safety
/// `a` and `b` valid for `n` bytes.
#[no_mangle]
pub unsafe extern "C" fn memcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
    for i in 0..n {
        let (x, y) = (core::ptr::read_volatile(a.add(i)), core::ptr::read_volatile(b.add(i)));
        if x != y {
            return x as i32 - y as i32;
        }
    }
    0
}

/// # Safety
/// As `memcmp`.
#[no_mangle]
pub unsafe extern "C" fn bcmp(a: *const u8, b: *const u8, n: usize) -> i32 {
    memcmp(a, b, n)
}
