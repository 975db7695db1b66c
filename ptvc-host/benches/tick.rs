//! The cost of one tick: PTVC, PVC and trajectory tracking for `s1-circle` (N = 2) and
//! `s3-3d-arcs` (N = 3) in f32 and f64, over 64 states sampled along a real simulated run, next
//! to the floor — the computed-torque law (36) alone (M, C q̇ + G and the matrix-vector work) at
//! the same states. `cargo bench -p ptvc-host --bench tick`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use ptvc_core::control::{computed_torque, Gains, Reference};
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Tracker};
use ptvc_core::Real;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::experiment::{prepare, run_setup, table_time, tracker_config, Controller, Prepared};
use ptvc_host::scenario::Scenario;
use ptvc_sim_target::runner;
use std::hint::black_box;

const STATES: usize = 64;

/// Snapshots of (tracker before the tick, measurement) at STATES evenly spread ticks of a real
/// run on the simulated board: read sensors, tick, write actuators, wait.
fn states<'a, T: Real, R: Robot<T, N> + Clone, A: Arm<N>, const N: usize>(
    prep: &Prepared<A, N>,
    model: R,
    table: Table<'a, T, N>,
    controller: Controller,
) -> Vec<(Tracker<'a, T, R, N>, Measurement<T, N>)> {
    let cfg = tracker_config::<T, N>(&prep.scenario, controller);
    let mut tracker = Tracker::new(model, table, cfg).unwrap();
    let setup = run_setup(&prep.scenario, &prep.truth, controller, &[], table_time(&table));
    let start = table.row(0).map(|r| r.f.map(|x| x.to_f64())).unwrap();
    let (mut board, _plant) = runner::assemble::<T, A, N>(&setup, start);
    let every = ((prep.planned.plan.time * 1.3e3) as usize / STATES).max(1);
    let mut out = Vec::new();
    for tick in 0..20_000u64 {
        let before = tracker.clone();
        let record = board.step(&mut tracker, tick);
        board.wait();
        if (tick as usize).is_multiple_of(every) && out.len() < STATES {
            out.push((before, record.measurement));
        }
        if tracker.is_finished() && out.len() >= STATES {
            break;
        }
    }
    out
}

fn bench_scenario<A: Arm<N>, const N: usize>(c: &mut Criterion, name: &str, arm: A)
where
    A::F32: Clone,
{
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let prep = prepare(&sc, arm).unwrap();
    let b32 = prep.planned.table::<f32>(arm.fingerprint()).unwrap();
    let b64 = prep.planned.table::<f64>(arm.fingerprint()).unwrap();
    let mut group = c.benchmark_group(format!("{name} tick ({STATES} states)"));
    for controller in Controller::ALL {
        let s32 = states(&prep, arm.to_f32(), Table::<f32, N>::from_bytes(&b32).unwrap(), controller);
        group.bench_function(format!("{} f32", controller.name()), |b| {
            b.iter_batched_ref(
                || s32.clone(),
                |set| {
                    for (t, m) in set.iter_mut() {
                        black_box(t.tick(black_box(m), 1e-3).ok());
                    }
                },
                BatchSize::SmallInput,
            )
        });
        let s64 = states(&prep, arm, Table::<f64, N>::from_bytes(&b64).unwrap(), controller);
        group.bench_function(format!("{} f64", controller.name()), |b| {
            b.iter_batched_ref(
                || s64.clone(),
                |set| {
                    for (t, m) in set.iter_mut() {
                        black_box(t.tick(black_box(m), 1e-3).ok());
                    }
                },
                BatchSize::SmallInput,
            )
        });
        if controller == Controller::Ptvc {
            // The floor: (36) at the same states, the references taken as the measured ones.
            let floor32: Vec<Measurement<f32, N>> = s32.iter().map(|(_, m)| *m).collect();
            let model32 = arm.to_f32();
            let gains = Gains::critically_damped(8.0f32);
            group.bench_function("computed torque (36) f32", |b| {
                b.iter(|| {
                    for m in &floor32 {
                        let d = model32.dynamics(black_box(&m.q), black_box(&m.qd));
                        let reference = Reference { q: m.q, qd: m.qd, qdd: m.qd };
                        black_box(computed_torque(&d, m, &reference, &gains));
                    }
                })
            });
            let floor64: Vec<Measurement<f64, N>> = s64.iter().map(|(_, m)| *m).collect();
            let gains = Gains::critically_damped(8.0f64);
            group.bench_function("computed torque (36) f64", |b| {
                b.iter(|| {
                    for m in &floor64 {
                        let d = arm.dynamics(black_box(&m.q), black_box(&m.qd));
                        let reference = Reference { q: m.q, qd: m.qd, qdd: m.qd };
                        black_box(computed_torque(&d, m, &reference, &gains));
                    }
                })
            });
        }
    }
    group.finish();
}

fn ticks(c: &mut Criterion) {
    let s1 = Scenario::load(std::path::Path::new(&format!(
        "{}/../scenarios/s1-circle.toml",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap();
    bench_scenario(c, "s1-circle", planar2(&s1.robot).unwrap());
    let s3 = Scenario::load(std::path::Path::new(&format!(
        "{}/../scenarios/s3-3d-arcs.toml",
        env!("CARGO_MANIFEST_DIR")
    )))
    .unwrap();
    bench_scenario(c, "s3-3d-arcs", anthropomorphic3(&s3.robot).unwrap());
}

criterion_group!(benches, ticks);
criterion_main!(benches);
