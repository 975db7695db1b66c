//! Planner speed: the SOCP of (32)–(34) for `s1-circle` and `s3-3d-arcs` at N = 100, 500, 1000,
//! 2000 grid intervals (the path samples are computed once, outside the timing), reduced and in
//! the plain Verscheure form, and the whole `ptvc plan` pipeline at N = 1000.
//! `cargo bench -p ptvc-host --bench planner`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::SVector;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::joint_path::{grid_with_junctions, JointPath};
use ptvc_host::pipeline::{self, grid_point};
use ptvc_host::planner::{solve, solve_unreduced, GridPoint, PlanLimits};
use ptvc_host::scenario::Scenario;
use std::hint::black_box;

fn scenario_points<A: Arm<N>, const N: usize>(sc: &Scenario, arm: A, n: usize) -> Vec<GridPoint<N>> {
    let jp = JointPath::from_scenario(sc, arm).unwrap();
    let grid = grid_with_junctions(jp.length(), n, jp.junctions());
    jp.sample_grid(&grid).unwrap().iter().map(|p| grid_point(&arm, p)).collect()
}

fn limits<const N: usize>(sc: &Scenario) -> PlanLimits<N> {
    let upper = SVector::<f64, N>::from_column_slice(&sc.limits.plan);
    PlanLimits { lower: -upper, upper, torque_slope: None, velocity: None, acceleration: None }
}

fn bench_scenario<A: Arm<N>, const N: usize>(c: &mut Criterion, sc: &Scenario, arm: A) {
    let lim = limits::<N>(sc);
    let mut group = c.benchmark_group(format!("{} solve", sc.name));
    group.sample_size(10);
    for n in [100usize, 500, 1000, 2000] {
        let points = scenario_points(sc, arm, n);
        let plan = solve(&points, &lim).unwrap();
        let plain = solve_unreduced(&points, &lim).unwrap();
        let reach = ptvc_host::reachability::solve(&points, &lim).unwrap();
        let (t_plain, vars, rows) = (plain.time, plain.variables, plain.constraints);
        println!(
            "{} N = {n}: T = {:.9} s ({} iterations, {} variables, {} rows); plain form T = {t_plain:.9} s ({vars} variables, {rows} rows); reachability T = {:.9} s",
            sc.name, plan.time, plan.iterations, plan.variables, plan.constraints, reach.plan.time
        );
        group.bench_with_input(BenchmarkId::new("reachability", n), &points, |b, pts| {
            b.iter(|| ptvc_host::reachability::solve(black_box(pts), &lim).unwrap())
        });
        group.bench_with_input(BenchmarkId::new("reduced", n), &points, |b, pts| {
            b.iter(|| solve(black_box(pts), &lim).unwrap())
        });
        group.bench_with_input(BenchmarkId::new("plain Verscheure", n), &points, |b, pts| {
            b.iter(|| solve_unreduced(black_box(pts), &lim).unwrap())
        });
    }
    group.finish();
}

fn planner(c: &mut Criterion) {
    let load = |name: &str| {
        Scenario::load(std::path::Path::new(&format!(
            "{}/../scenarios/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
    };
    let s1 = load("s1-circle");
    let arm1 = planar2(&s1.robot).unwrap();
    bench_scenario(c, &s1, arm1);
    let s3 = load("s3-3d-arcs");
    bench_scenario(c, &s3, anthropomorphic3(&s3.robot).unwrap());
    c.bench_function("s1-circle ptvc plan pipeline N=1000", |b| {
        b.iter(|| pipeline::plan(&s1, arm1, Some(1000)).unwrap())
    });
}

criterion_group!(benches, planner);
criterion_main!(benches);
