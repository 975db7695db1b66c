//! Simulation throughput: one whole PTVC run of `s3-3d-arcs` on the simulated board (f32 core,
//! 1 kHz control, RK4 plant with 10 sub-steps per tick, measures against the exact curve),
//! planning excluded. Simulated seconds per wall second = printed run length / median time.
//! `cargo bench -p ptvc-host --bench simulate`.

use criterion::{criterion_group, criterion_main, Criterion};
use ptvc_host::arm::anthropomorphic3;
use ptvc_host::experiment::{prepare, simulate, Controller, RunOptions};
use ptvc_host::scenario::Scenario;

fn throughput(c: &mut Criterion) {
    let path = format!("{}/../scenarios/s3-3d-arcs.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let prep = prepare(&sc, anthropomorphic3(&sc.robot).unwrap()).unwrap();
    let run = simulate(&prep, Controller::Ptvc, &RunOptions::default()).unwrap();
    println!(
        "s3-3d-arcs PTVC run: {} ticks = {:.3} simulated seconds",
        run.summary.ticks,
        run.summary.ticks as f64 * 1e-3
    );
    let mut group = c.benchmark_group("simulation");
    group.sample_size(20);
    group.bench_function("s3-3d-arcs PTVC, 1 kHz, 10 RK4 sub-steps", |b| {
        b.iter(|| simulate(&prep, Controller::Ptvc, &RunOptions::default()).unwrap())
    });
    group.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
