//! The cost of one PTVC tick on real arms described by URDF: the UR5 (N = 6) and the Panda
//! (N = 7, fingers locked) as generic serial chains, f32 and f64. The path is a straight
//! joint-space move whose tool curve (FK) gives the table's points and natural frames (a
//! Cartesian table, so the tick does FK, the Jacobian and (41)/(42)); 64 states along a run
//! with the robot on its reference, each ticked from a clone of the tracker as it was there;
//! then the same move as a 6D path (`TOOL_ORIENTATION`), the orientation steered back too.
//! `cargo bench -p ptvc-host --bench chain_tick`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::SVector;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::SerialChain;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Mode, Tracker, TrackerConfig};
use ptvc_core::Real;
use ptvc_host::urdf::straight_move_table;
use std::hint::black_box;
use std::path::Path;

const STATES: usize = 64;

fn chain<const N: usize>(name: &str, tool: &str, locked: &[(&str, f64)]) -> SerialChain<f64, N> {
    let path = format!("{}/../tests/golden/urdf/{name}.urdf", env!("CARGO_MANIFEST_DIR"));
    ptvc_host::urdf::load::<N>(Path::new(&path), None, tool, locked).unwrap().chain
}

/// A tracker as it was before a tick, and that tick's measurement.
type State<'a, T, const N: usize> = (Tracker<'a, T, SerialChain<T, N>, N>, Measurement<T, N>);

/// Trackers (before the tick) and measurements at STATES ticks spread over a run with the
/// robot on its reference.
fn states<'a, T: Real, const N: usize>(
    robot: SerialChain<T, N>,
    table: Table<'a, T, N>,
    limit: f64,
) -> Vec<State<'a, T, N>> {
    let cfg = TrackerConfig::paper(Mode::Ptvc, T::of(10.0), TorqueLimits::symmetric(T::of(limit)));
    let mut tracker = Tracker::new(robot, table, cfg).unwrap();
    let row0 = table.row(0).unwrap();
    let mut m = Measurement { q: row0.f, qd: SVector::zeros() };
    let dt = T::of(1e-3);
    let mut all = Vec::new();
    for _ in 0..20_000 {
        all.push((tracker.clone(), m));
        let cmd = tracker.tick(&m, dt).unwrap();
        let d = cmd.diagnostics;
        m.q = row0.f + row0.df * d.sigma;
        m.qd = row0.df * d.sigma_dot;
        if tracker.is_finished() {
            break;
        }
    }
    assert!(tracker.is_finished(), "the run must finish");
    let n = all.len();
    (0..STATES).map(|k| all[k * (n - 1) / (STATES - 1)].clone()).collect()
}

/// Ticks every state once per iteration, each from its own clone.
fn bench_states<T: Real, const N: usize>(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    label: &str,
    states: &[State<'_, T, N>],
) {
    group.bench_function(label, |b| {
        b.iter_batched_ref(
            || states.to_vec(),
            |s| {
                s.iter_mut().for_each(|(t, m)| {
                    let _ = black_box(t.tick(black_box(m), T::of(1e-3)));
                })
            },
            BatchSize::SmallInput,
        )
    });
}

fn bench_arm<const N: usize>(
    c: &mut Criterion,
    name: &str,
    robot: SerialChain<f64, N>,
    q0: SVector<f64, N>,
    limit: f64,
) {
    let mut group = c.benchmark_group(format!("{name} PTVC tick ({STATES} states)"));
    let bytes32 = straight_move_table::<f32, N>(&robot, &q0);
    let bytes64 = straight_move_table::<f64, N>(&robot, &q0);
    let s32 = states(robot.cast::<f32>(), Table::<f32, N>::from_bytes(&bytes32).unwrap(), limit);
    let s64 = states(robot, Table::<f64, N>::from_bytes(&bytes64).unwrap(), limit);
    bench_states(&mut group, "f32", &s32);
    bench_states(&mut group, "f64", &s64);
    // The same move as a 6D path (the table's TOOL_ORIENTATION flag): the tick also steers the
    // tool's orientation back (Section 8.4).
    let six_d = |mut b: Vec<u8>| {
        b[20..24].copy_from_slice(&ptvc_core::table::TOOL_ORIENTATION.to_le_bytes());
        ptvc_core::table::reseal(&mut b);
        b
    };
    let (bytes32, bytes64) = (six_d(bytes32.clone()), six_d(bytes64.clone()));
    let s32 = states(robot.cast::<f32>(), Table::<f32, N>::from_bytes(&bytes32).unwrap(), limit);
    let s64 = states(robot, Table::<f64, N>::from_bytes(&bytes64).unwrap(), limit);
    bench_states(&mut group, "f32 6D", &s32);
    bench_states(&mut group, "f64 6D", &s64);
    group.finish();
}

fn ticks(c: &mut Criterion) {
    let ur5 = chain::<6>("ur5_robot", "tool0", &[]);
    // The start configurations of `examples/chain_cost.rs`.
    let q_ur5 = SVector::<f64, 6>::from_column_slice(&[0.3, -1.2, 1.4, -1.6, -1.5, 0.2]);
    bench_arm(c, "ur5 (N = 6)", ur5, q_ur5, 150.0);
    let panda =
        chain::<7>("panda", "panda_hand_tcp", &[("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)]);
    let q_panda = SVector::<f64, 7>::from_column_slice(&[0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6]);
    bench_arm(c, "panda (N = 7)", panda, q_panda, 87.0);
}

criterion_group!(benches, ticks);
criterion_main!(benches);
