//! Planner timings on one scenario for `scripts/planner-vs-toppra`: the median wall time of
//! the reachability solve, of the SOCP solve and of the whole `ptvc plan` pipeline (grid,
//! inverse kinematics, dynamics, solve, dense check) on `INTERVALS` intervals, with T; and the
//! joint path at the grid points as CSV (s, q1, …) so that another planner can be run on the
//! same path and grid. `plan_timing SCENARIO INTERVALS CSV`.

use ptvc_host::arm::Arm;
use ptvc_host::joint_path::{grid_with_junctions, JointPath};
use ptvc_host::pipeline::{self, grid_point};
use ptvc_host::planner::{self, GridPoint};
use ptvc_host::scenario::Scenario;
use ptvc_host::{reachability, with_arm};
use std::time::Instant;

fn median_ms(runs: usize, mut f: impl FnMut() -> f64) -> (f64, f64) {
    let mut times = Vec::new();
    let mut value = 0.0;
    for _ in 0..runs {
        let started = Instant::now();
        value = f();
        times.push(started.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], value)
}

fn measure<A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: A,
    intervals: usize,
    csv: &str,
) -> ptvc_host::Result<()> {
    let planned = pipeline::plan(sc, arm, Some(intervals))?;
    let points: Vec<GridPoint<N>> = planned.samples.iter().map(|p| grid_point(&arm, p)).collect();
    let limits = planned.limits.clone();
    let (reach_ms, reach_t) = median_ms(51, || reachability::solve(&points, &limits).unwrap().plan.time);
    let (socp_ms, socp_t) = median_ms(11, || planner::solve(&points, &limits).unwrap().time);
    let (setup_ms, setup_t) = median_ms(11, || {
        // What toppra's figure covers: the path at the grid points, its dynamics, the solve.
        let path = JointPath::from_scenario(sc, arm).unwrap();
        let grid = grid_with_junctions(path.length(), intervals, path.junctions());
        let samples = path.sample_grid(&grid).unwrap();
        let points: Vec<GridPoint<N>> = samples.iter().map(|p| grid_point(&arm, p)).collect();
        reachability::solve(&points, &limits).unwrap().plan.time
    });
    let (plan_ms, plan_t) = median_ms(11, || pipeline::plan(sc, arm, Some(intervals)).unwrap().plan.time);
    for (what, ms, t) in [
        ("ptvc reachability solve", reach_ms, reach_t),
        ("ptvc SOCP solve (Clarabel)", socp_ms, socp_t),
        (
            "ptvc setup (path, inverse kinematics, dynamics at the grid points) + reachability solve",
            setup_ms,
            setup_t,
        ),
        ("ptvc plan pipeline (IK, dynamics, reachability, dense check)", plan_ms, plan_t),
    ] {
        println!("{what}: median {ms:.3} ms, T = {t:.6} s");
    }
    let mut text = String::from("s");
    for i in 0..N {
        text += &format!(",q{}", i + 1);
    }
    text.push('\n');
    for p in &planned.samples {
        text += &format!("{:.17e}", p.s);
        for i in 0..N {
            text += &format!(",{:.17e}", p.q[i]);
        }
        text.push('\n');
    }
    std::fs::write(csv, text).map_err(|e| ptvc_host::Error::Io(e.to_string()))
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scenario, intervals, csv] = &args[..] else {
        eprintln!("usage: plan_timing SCENARIO INTERVALS CSV");
        std::process::exit(2)
    };
    let sc = Scenario::load(std::path::Path::new(scenario)).unwrap();
    let intervals: usize = intervals.parse().unwrap();
    let run = || -> ptvc_host::Result<()> { with_arm!(sc, arm => measure(&sc, arm, intervals, csv)) };
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(2)
    }
}
