//! Independent checks of the planner's optimality: an analytic case, and the classic
//! phase-plane construction (Bobrow et al. 1985; Shin & McKay 1985) on the paper's paths.

use nalgebra::SVector;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::joint_path::JointPath;
use ptvc_host::pipeline::{self, grid_point};
use ptvc_host::planner::{solve, GridPoint, PlanLimits};
use ptvc_host::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    Scenario::load(std::path::Path::new(&format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))))
        .unwrap()
}

#[test]
fn one_joint_against_constant_inertia_takes_two_root_l_m_over_tau() {
    // q = s, M = m, no gravity: bang-bang, T = 2 √(L m / τ_max).
    let (length, m, tau) = (1.3, 2.5, 4.0);
    let k = 1000;
    let points: Vec<GridPoint<1>> = (0..=k)
        .map(|i| {
            let s = length * i as f64 / k as f64;
            GridPoint::new(
                s,
                SVector::<f64, 1>::new(m),
                SVector::zeros(),
                SVector::zeros(),
                SVector::repeat(1.0),
                SVector::zeros(),
            )
        })
        .collect();
    let limits = PlanLimits {
        lower: SVector::repeat(-tau),
        upper: SVector::repeat(tau),
        torque_slope: None,
        velocity: None,
        acceleration: None,
    };
    let plan = solve(&points, &limits).unwrap();
    let exact = 2.0 * (length * m / tau).sqrt();
    println!("analytic T = {exact:.9} s, planned T = {:.9} s", plan.time);
    // The bang-bang profile is linear in b on every interval, so the discretisation is exact
    // and only the solver's tolerance remains: 1e-6 as the README claims.
    assert!((plan.time - exact).abs() / exact < 1e-6, "planned {} vs exact {exact}", plan.time);
    // And a joint speed limit caps the cruise: T = L/v + v m/τ.
    let v = 0.5;
    let capped = PlanLimits {
        velocity: Some(ptvc_host::planner::JointBounds::symmetric(SVector::repeat(v))),
        ..limits
    };
    let plan = solve(&points, &capped).unwrap();
    let exact = length / v + v * m / tau;
    assert!((plan.time - exact).abs() / exact < 2e-3, "planned {} vs exact {exact}", plan.time);
}

/// Bounds on s̈ at (s, b) from the torque limits: [lo, hi], empty if lo > hi.
fn accel_bounds<const N: usize>(p: &GridPoint<N>, b: f64, limits: &PlanLimits<N>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..N {
        let rest = p.c[i] * b + p.g[i];
        let (a, c) = ((limits.lower[i] - rest) / p.m[i], (limits.upper[i] - rest) / p.m[i]);
        if p.m[i].abs() < 1e-12 {
            if rest < limits.lower[i] || rest > limits.upper[i] {
                return (1.0, -1.0);
            }
            continue;
        }
        let (a, c) = if p.m[i] > 0.0 { (a, c) } else { (c, a) };
        lo = lo.max(a);
        hi = hi.min(c);
    }
    (lo, hi)
}

/// The phase-plane construction on a fine grid: the maximum-velocity curve by bisection, the
/// maximum-acceleration curve forward from (0, 0), the minimum-acceleration curve backward from
/// (s_f, 0), each clamped to the maximum-velocity curve; the profile is the lower envelope.
fn phase_plane_time<const N: usize>(points: &[GridPoint<N>], limits: &PlanLimits<N>) -> f64 {
    let n = points.len();
    let mvc: Vec<f64> = points
        .iter()
        .map(|p| {
            let (mut lo, mut hi) = (0.0, 1e4);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                let (a, b) = accel_bounds(p, mid, limits);
                if a <= b {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            lo
        })
        .collect();
    let mut forward = vec![0.0; n];
    for k in 0..n - 1 {
        let ds = points[k + 1].s - points[k].s;
        let (_, hi) = accel_bounds(&points[k], forward[k], limits);
        forward[k + 1] = (forward[k] + 2.0 * ds * hi).max(0.0).min(mvc[k + 1]);
    }
    let mut backward = vec![0.0; n];
    for k in (1..n).rev() {
        let ds = points[k].s - points[k - 1].s;
        let (lo, _) = accel_bounds(&points[k], backward[k], limits);
        backward[k - 1] = (backward[k] - 2.0 * ds * lo).max(0.0).min(mvc[k - 1]);
    }
    let b: Vec<f64> = forward.iter().zip(&backward).map(|(f, g)| f.min(*g)).collect();
    let s: Vec<f64> = points.iter().map(|p| p.s).collect();
    ptvc_host::planner::travel_time(&s, &b)
}

fn compare<A: Arm<N>, const N: usize>(sc: &Scenario, arm: A) {
    let planned = pipeline::plan(sc, arm, Some(1000)).unwrap();
    let path = JointPath::from_scenario(sc, arm).unwrap();
    let fine = 40_000;
    let grid: Vec<f64> = (0..=fine).map(|k| path.length() * k as f64 / fine as f64).collect();
    let points: Vec<GridPoint<N>> =
        path.sample_grid(&grid).unwrap().iter().map(|p| grid_point(&arm, p)).collect();
    let t_pp = phase_plane_time(&points, &planned.limits);
    let gap = (planned.plan.time - t_pp) / t_pp;
    println!(
        "{}: SOCP T = {:.5} s at N = 1000, phase plane T = {t_pp:.5} s at N = {fine}: gap {:+.3}%",
        sc.name,
        planned.plan.time,
        gap * 100.0
    );
    assert!(gap.abs() < 0.005, "{}: SOCP {} s vs phase plane {t_pp} s", sc.name, planned.plan.time);
}

#[test]
fn socp_matches_the_phase_plane_construction_on_s1() {
    let sc = scenario("s1-circle");
    compare(&sc, planar2(&sc.robot).unwrap());
}

#[test]
fn socp_matches_the_phase_plane_construction_on_s2() {
    let sc = scenario("s2-arcs-line");
    compare(&sc, planar2(&sc.robot).unwrap());
}

#[test]
fn socp_matches_the_phase_plane_construction_on_s3() {
    let sc = scenario("s3-3d-arcs");
    compare(&sc, anthropomorphic3(&sc.robot).unwrap());
}

#[test]
fn every_plan_keeps_its_limits_on_the_dense_check() {
    // The guarantee of pipeline::DENSE_TOLERANCE, on the paper's paths and on grids so
    // coarse that the O(Δs²) excess between grid points is large before tightening (s1 at
    // N = 200 reached 1.0015 of the limits before the check tightened it).
    for (name, grid) in [("s1-circle", 200), ("s1-circle", 1000), ("s2-arcs-line", 300), ("s3-3d-arcs", 1000)]
    {
        let sc = scenario(name);
        let (check, tightenings) = match sc.robot.kind {
            ptvc_host::scenario::RobotKind::Planar2 => {
                let p = pipeline::plan(&sc, planar2(&sc.robot).unwrap(), Some(grid)).unwrap();
                (p.check, p.tightenings)
            }
            _ => {
                let p = pipeline::plan(&sc, anthropomorphic3(&sc.robot).unwrap(), Some(grid)).unwrap();
                (p.check, p.tightenings)
            }
        };
        println!(
            "{name} N = {grid}: worst dense |τ|/limit = {:.8} after {tightenings} tightenings",
            check.torque.ratio
        );
        assert!(check.passes(pipeline::DENSE_TOLERANCE), "{name}: {check:?}");
        assert!(check.torque.ratio <= 1.0 + pipeline::DENSE_TOLERANCE);
    }
}

#[test]
fn the_plain_verscheure_form_has_the_same_optimum() {
    for name in ["s1-circle", "s3-3d-arcs"] {
        let sc = scenario(name);
        let check = |points_t: f64, plain_t: f64| {
            assert!(
                (points_t - plain_t).abs() / points_t < 1e-5,
                "{name}: reduced {points_t} vs plain {plain_t}"
            );
        };
        match sc.robot.kind {
            ptvc_host::scenario::RobotKind::Planar2 => {
                let planned = pipeline::plan(&sc, planar2(&sc.robot).unwrap(), Some(300)).unwrap();
                let pts: Vec<GridPoint<2>> =
                    planned.samples.iter().map(|p| grid_point(&planar2(&sc.robot).unwrap(), p)).collect();
                check(
                    planned.plan.time,
                    ptvc_host::planner::solve_unreduced(&pts, &planned.limits).unwrap().time,
                );
            }
            _ => {
                let arm = anthropomorphic3(&sc.robot).unwrap();
                let planned = pipeline::plan(&sc, arm, Some(300)).unwrap();
                let pts: Vec<GridPoint<3>> = planned.samples.iter().map(|p| grid_point(&arm, p)).collect();
                check(
                    planned.plan.time,
                    ptvc_host::planner::solve_unreduced(&pts, &planned.limits).unwrap().time,
                );
            }
        }
    }
}

#[test]
fn velocity_dependent_limits_give_the_analytic_back_emf_time() {
    // Joint 1 of the planar arm turns by 1 rad with q2 = 1 fixed and no gravity: τ1 = M11 q̈1
    // with M11 = 8 + 4 cos 1 (the paper's links), limited by the back-EMF law |τ1| ≤ U − k|q̇1|.
    // Bang-bang: accelerate with M11 q̈ = U − k q̇ to the middle, brake symmetrically, so
    // q(t) = (U/k)(t − (M11/k)(1 − e^{−kt/M11})) reaches 0.5 rad at T/2. Joint 2 (which must
    // hold the centripetal torque) has ample torque.
    let text = r#"
name = "back-emf-one-joint"
[robot]
kind = "planar2"
gravity = 0.0
links = [
  { length = 2.0, mass = 1.0, com = 1.0, inertia = [1.0] },
  { length = 2.0, mass = 1.0, com = 1.0, inertia = [1.0] },
]
[limits]
plan = [40.0, 1e6]
actuator = { law = "back_emf", stall = [40.0, 1e6], slope = [5.0, 0.0] }
[path]
joint_waypoints = [[0.0, 1.0], [1.0, 1.0]]
[planner]
grid = 2000
"#;
    let sc = ptvc_host::scenario::Scenario::parse(text, "back-emf").unwrap();
    let arm = planar2(&sc.robot).unwrap();
    let planned = pipeline::plan_with_law(&sc, arm, None, &sc.limits.actuator).unwrap();
    let (u, k, m) = (40.0, 5.0, 8.0 + 4.0 * 1f64.cos());
    let reach = |t: f64| (u / k) * (t - (m / k) * (1.0 - (-k * t / m).exp()));
    let (mut lo, mut hi) = (0.0, 10.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if reach(mid) > 0.5 {
            hi = mid
        } else {
            lo = mid
        }
    }
    let exact = 2.0 * lo;
    let constant = 2.0 * (m / u).sqrt();
    println!(
        "back-EMF: analytic T = {exact:.6} s (constant 40 N m: {constant:.6} s), planned T = {:.6} s after {} rounds, check {:.8}",
        planned.plan.time, planned.scp_rounds, planned.check.torque.ratio
    );
    assert!(planned.check.passes(pipeline::DENSE_TOLERANCE));
    // Discretisation at N = 2000 (first order, conservative): within 0.2%, never below.
    assert!(planned.plan.time >= exact * (1.0 - 1e-6), "faster than physics");
    assert!((planned.plan.time - exact) / exact < 2e-3, "planned {} vs exact {exact}", planned.plan.time);
}

#[test]
fn reachability_finds_the_socp_optimum() {
    for (name, grid) in
        [("s1-circle", 1000), ("s1-circle", 200), ("s2-arcs-line", 1000), ("s3-3d-arcs", 1000)]
    {
        let sc = scenario(name);
        let (socp, reach) = match sc.robot.kind {
            ptvc_host::scenario::RobotKind::Planar2 => {
                let arm = planar2(&sc.robot).unwrap();
                let planned = pipeline::plan(&sc, arm, Some(grid)).unwrap();
                let pts: Vec<GridPoint<2>> = planned.samples.iter().map(|p| grid_point(&arm, p)).collect();
                (
                    solve(&pts, &planned.limits).unwrap(),
                    ptvc_host::reachability::solve(&pts, &planned.limits).unwrap(),
                )
            }
            _ => {
                let arm = anthropomorphic3(&sc.robot).unwrap();
                let planned = pipeline::plan(&sc, arm, Some(grid)).unwrap();
                let pts: Vec<GridPoint<3>> = planned.samples.iter().map(|p| grid_point(&arm, p)).collect();
                (
                    solve(&pts, &planned.limits).unwrap(),
                    ptvc_host::reachability::solve(&pts, &planned.limits).unwrap(),
                )
            }
        };
        println!(
            "{name} N = {grid}: SOCP T = {:.9} s in {:.1} ms, reachability T = {:.9} s in {:.2} ms, lattice {}",
            socp.time,
            socp.solve_seconds * 1e3,
            reach.plan.time,
            reach.plan.solve_seconds * 1e3,
            reach.lattice
        );
        assert!(reach.plan.time <= socp.time * (1.0 + 1e-6), "{name}: reachability worse than the SOCP");
    }
}

#[test]
fn a_tiny_joint_move_takes_its_physical_time_on_any_grid() {
    // Regression: joint 2 of the anthropomorphic arm moves 1e-4 rad with joint velocity and
    // acceleration limits of 100 and torque limits of 1e6 N m. The fallback of an earlier
    // planner dropped the joint limits and returned T = 8.8e-6 s at N = 1000; the physical
    // minimum is the bang-bang 2·√(1e-4/100) = 2.0e-3 s (the velocity limit is not reached).
    let text = r#"
name = "tiny-move"
[robot]
kind = "anthropomorphic3"
gravity = 9.81
links = [
  { length = 0.0, mass = 1.0, com = 0.0, inertia = [1.0, 1.0, 1.0] },
  { length = 2.0, mass = 1.0, com = 1.0, inertia = [1.0, 1.0, 1.0] },
  { length = 2.0, mass = 1.0, com = 1.0, inertia = [1.0, 1.0, 1.0] },
]
[limits]
plan = [1e6, 1e6, 1e6]
actuator = { law = "constant", max = [1e6, 1e6, 1e6] }
[path]
joint_waypoints = [[0.0, -0.5, 1.5], [0.0, -0.4999, 1.5]]
[planner]
joint_velocity_limit = [100.0, 100.0, 100.0]
joint_acceleration_limit = [100.0, 100.0, 100.0]
"#;
    let sc = ptvc_host::scenario::Scenario::parse(text, "tiny-move").unwrap();
    let exact = 2.0 * (1e-4f64 / 100.0).sqrt();
    for solver in [ptvc_host::scenario::Solver::Reachability, ptvc_host::scenario::Solver::Socp] {
        for grid in [50, 1000] {
            let mut sc = sc.clone();
            sc.planner.solver = solver;
            let planned = pipeline::plan(&sc, anthropomorphic3(&sc.robot).unwrap(), Some(grid)).unwrap();
            println!(
                "tiny move, {solver:?}, N = {grid}: T = {:.6e} s (exact {exact:.6e} s)",
                planned.plan.time
            );
            assert!(planned.check.passes(pipeline::DENSE_TOLERANCE));
            // Bang-bang with b linear in s is exact on any grid: only the solvers' tolerance.
            assert!(
                (planned.plan.time - exact).abs() / exact < 1e-4,
                "{solver:?} N = {grid}: {}",
                planned.plan.time
            );
        }
    }
}
