//! Instantiates `Table::from_bytes`, `Tracker::tick` and `Tracker::sample_missing` (all
//! carrying `#[no_panic]` under the core's `no-panic` feature) for both paper robots, f32 and
//! f64, and for the generic serial chain (N = 6 in f32, N = 7 in f64), with inputs the
//! optimiser cannot see through. If any path to a panic survived optimisation, this fails to link.
//!
//! Run: `ptvc-nopanic-check TABLE...` loads each table with every instantiation (the one that
//! matches the table's robot, N and scalar accepts it), then ticks it in all three modes, with
//! the paper's law and with adaptation, the look-ahead and re-planning (`Tracker::background`
//! and `background_while` between ticks, also `#[no_panic]`), the robot held at the path's start, and prints how many
//! tables and ticks were run.
use core::hint::black_box;
use nalgebra::SVector;
use nalgebra::{Matrix3, Vector3};
use ptvc_core::adaptation::Adaptation;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::replan::ReplanConfig;
use ptvc_core::robot::{Anthropomorphic3, ChainJoint, Planar2, Robot, SerialChain};
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Mode, Tracker, TrackerConfig};
use ptvc_core::Real;

/// Rows of re-planning room (the tables checked have fewer).
const ROWS: usize = 2048;

/// Ticks run, or `None` if this instantiation does not accept the table.
fn exercise<T: Real, R: Robot<T, N> + Copy, const N: usize>(robot: R, bytes: &[u8]) -> Option<usize> {
    let table = Table::<T, N>::from_bytes(black_box(bytes)).ok()?;
    if table.fingerprint() != robot.fingerprint() {
        return None;
    }
    let start = table.row(0)?.f;
    let mut ticks = 0;
    let modes = [Mode::Ptvc, Mode::Pvc, Mode::TrajectoryTracking];
    // The paper's law, then with adaptation (where the model has parameters), the
    // look-ahead and re-planning.
    for (mode, extended) in modes.into_iter().flat_map(|m| [(m, false), (m, true)]) {
        let mut config = TrackerConfig::paper(mode, T::of(10.0), TorqueLimits::symmetric(T::of(40.0)));
        if extended {
            config.extensions.lookahead = Some(T::of(0.5));
            config.extensions.replan = Some(ReplanConfig::standard());
            // The hold at the start ends at its longest, half-way through the ticks below.
            config.extensions.identify_at_start = Some(T::of(0.05));
            config.extensions.start_when_holding_known = true;
            config.extensions.correct_lead = true;
            config.extensions.mid_tick_feedforward = true;
            config.extensions.transversal_rate = true;
            if robot.parameters().len > 0 {
                config.extensions.adaptation.mode = Adaptation::Full;
            }
        }
        let mut tracker = Tracker::<T, R, N, ROWS>::with_replanning(robot, table, black_box(config)).ok()?;
        let m = Measurement { q: black_box(start), qd: black_box(SVector::<T, N>::zeros()) };
        for _ in 0..black_box(100) {
            tracker.tick(black_box(&m), black_box(T::of(1e-3))).ok()?;
            black_box(tracker.background(black_box(64)));
            // With a deadline, as the firmware calls it: here a budget of rows counted down.
            let mut left = black_box(5u32);
            black_box(tracker.background_while(black_box(64), || {
                left = left.saturating_sub(1);
                left > 0
            }));
            ticks += 1;
        }
        // Lost samples: bridged, then the safe command.
        for _ in 0..black_box(8) {
            let e = tracker.sample_missing(black_box(T::of(1e-3)));
            black_box(e.safe.torque);
            ticks += 1;
        }
    }
    Some(ticks)
}

/// A generic chain (N = 6 and 7 below) whose numbers the optimiser cannot see: joints
/// alternating between z and y axes, links 0.3 m along x.
fn chain<T: Real, const N: usize>() -> SerialChain<T, N> {
    let k = black_box(1.0);
    let chain = SerialChain::new(
        core::array::from_fn(|i| ChainJoint {
            rotation: Matrix3::identity(),
            translation: Vector3::new(T::of(0.3 * k), T::zero(), T::zero()),
            axis: if i % 2 == 0 { Vector3::z() } else { Vector3::y() },
            mass: T::of(k),
            com: Vector3::new(T::of(0.15 * k), T::zero(), T::zero()),
            inertia: Matrix3::identity() * T::of(0.01 * k),
        }),
        Matrix3::identity(),
        Vector3::new(T::of(0.1 * k), T::zero(), T::zero()),
        Vector3::new(T::zero(), T::zero(), T::of(-9.81 * k)),
    );
    chain.unwrap_or_else(|e| {
        eprintln!("the check's chain: {e}");
        std::process::exit(2)
    })
}

fn main() {
    let mut tables = 0;
    let mut ticks = 0;
    for path in std::env::args().skip(1) {
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("{path}: {e}");
                std::process::exit(2);
            }
        };
        let runs = [
            exercise::<f32, _, 2>(Planar2::<f32>::paper(), &bytes),
            exercise::<f64, _, 2>(Planar2::<f64>::paper(), &bytes),
            exercise::<f32, _, 3>(Anthropomorphic3::<f32>::paper(), &bytes),
            exercise::<f64, _, 3>(Anthropomorphic3::<f64>::paper(), &bytes),
            // The generic chain: instantiated (and so proved) though no table here is its own.
            exercise::<f32, _, 6>(chain::<f32, 6>(), &bytes),
            exercise::<f64, _, 7>(chain::<f64, 7>(), &bytes),
        ];
        match runs.iter().flatten().next() {
            Some(n) => {
                tables += 1;
                ticks += n;
            }
            None => {
                eprintln!("{path}: no paper robot accepts this table");
                std::process::exit(1);
            }
        }
    }
    println!("no-panic check linked (Tracker::tick, Tracker::sample_missing, Tracker::background, Tracker::background_while and Table::from_bytes cannot panic); ran {tables} tables, {ticks} ticks");
}
