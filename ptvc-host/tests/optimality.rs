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
        .map(|i| GridPoint {
            s: length * i as f64 / k as f64,
            m: SVector::<f64, 1>::new(m),
            c: SVector::zeros(),
            g: SVector::zeros(),
            df: SVector::repeat(1.0),
            ddf: SVector::zeros(),
            b_max: f64::INFINITY,
        })
        .collect();
    let limits = PlanLimits {
        lower: SVector::repeat(-tau),
        upper: SVector::repeat(tau),
        velocity: None,
        acceleration: None,
    };
    let plan = solve(&points, &limits).unwrap();
    let exact = 2.0 * (length * m / tau).sqrt();
    println!("analytic T = {exact:.6} s, planned T = {:.6} s", plan.time);
    assert!((plan.time - exact).abs() / exact < 1e-4, "planned {} vs exact {exact}", plan.time);
    // And a joint speed limit caps the cruise: T = L/v + v m/τ.
    let v = 0.5;
    let capped = PlanLimits { velocity: Some(SVector::repeat(v)), ..limits };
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
fn dense_torque_stays_within_the_limits() {
    for name in ["s1-circle", "s2-arcs-line", "s3-3d-arcs"] {
        let sc = scenario(name);
        let ratio = match sc.robot.kind {
            ptvc_host::scenario::RobotKind::Planar2 => {
                pipeline::plan(&sc, planar2(&sc.robot).unwrap(), None).unwrap().dense_torque_ratio
            }
            _ => pipeline::plan(&sc, anthropomorphic3(&sc.robot).unwrap(), None).unwrap().dense_torque_ratio,
        };
        println!("{name}: worst dense |τ|/limit = {ratio:.5}");
        assert!(ratio <= pipeline::DENSE_RATIO_LIMIT, "{name}: {ratio}");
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
