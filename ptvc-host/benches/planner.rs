//! Planner speed: the SOCP of (32)–(34) for `s1-circle` at N = 100, 500, 1000, 2000 grid
//! intervals (the path samples are computed once, outside the timing), and the whole
//! `ptvc plan` pipeline at N = 1000. `cargo bench -p ptvc-host`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use ptvc_host::arm::planar2;
use ptvc_host::joint_path::{grid_with_junctions, JointPath};
use ptvc_host::pipeline::{self, grid_point};
use ptvc_host::planner::{solve, GridPoint, PlanLimits};
use ptvc_host::scenario::Scenario;
use std::hint::black_box;

fn planner(c: &mut Criterion) {
    let path = format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let arm = planar2(&sc.robot).unwrap();
    let jp = JointPath::from_scenario(&sc, arm).unwrap();
    let upper = nalgebra::Vector2::from_column_slice(&sc.limits.plan);
    let limits = PlanLimits { lower: -upper, upper, velocity: None, acceleration: None };
    let mut group = c.benchmark_group("s1-circle SOCP solve");
    group.sample_size(20);
    for n in [100usize, 500, 1000, 2000] {
        let grid = grid_with_junctions(jp.length(), n, jp.junctions());
        let points: Vec<GridPoint<2>> =
            jp.sample_grid(&grid).unwrap().iter().map(|p| grid_point(&arm, p)).collect();
        let plan = solve(&points, &limits).unwrap();
        println!(
            "N = {n}: T = {:.6} s, {} iterations, {} variables, {} constraint rows",
            plan.time, plan.iterations, plan.variables, plan.constraints
        );
        group.bench_with_input(BenchmarkId::from_parameter(n), &points, |b, pts| {
            b.iter(|| solve(black_box(pts), &limits).unwrap())
        });
    }
    group.finish();
    c.bench_function("s1-circle ptvc plan pipeline N=1000", |b| {
        b.iter(|| pipeline::plan(&sc, arm, Some(1000)).unwrap())
    });
}

criterion_group!(benches, planner);
criterion_main!(benches);
