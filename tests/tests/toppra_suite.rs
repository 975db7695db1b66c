//! toppra's robustness suite (`../shared/peers/toppra-suite/problem_suite_1.yaml`, with
//! toppra 0.6.10's own results beside it), planned as toppra sets it up: a cubic spline with
//! clamped ends through the waypoints at evenly spaced s on `ss_waypoints`, symmetric joint
//! velocity and acceleration limits, `nb_gridpoints` evenly spaced grid points, start and end
//! at rest. Every time-optimal row must come within 0.5% of toppra's duration or below it,
//! with no limit exceeded on the dense check; every fixed-duration row must take its
//! duration within 1e-3 relative.

use nalgebra::SVector;
use ptvc_host::joint_path::{JointCurve, SplineEnds};
use ptvc_host::pipeline::{retime, DENSE_TOLERANCE};
use ptvc_host::planner::JointBounds;
use ptvc_host::scenario::Solver;
use yaml_rust2::{Yaml, YamlLoader};

fn suite_dir() -> Option<std::path::PathBuf> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/peers/toppra-suite");
    dir.join("problem_suite_1.yaml").exists().then_some(dir)
}

fn numbers(y: &Yaml) -> Vec<f64> {
    y.as_vec().unwrap().iter().map(|v| v.as_f64().or_else(|| v.as_i64().map(|i| i as f64)).unwrap()).collect()
}

fn toppra_duration(results: &serde_json::Value, name: &str, duration: f64, points: usize) -> Option<f64> {
    results["results"].as_array()?.iter().find_map(|r| {
        (r["name"] == name
            && r["desired_duration"].as_f64() == Some(duration)
            && r["gridpoints"].as_u64() == Some(points as u64))
        .then(|| r["duration_s"].as_f64())
        .flatten()
    })
}

#[test]
fn toppras_robustness_suite() {
    suite(Solver::Reachability);
}

#[test]
fn toppras_robustness_suite_with_the_socp() {
    suite(Solver::Socp);
}

fn suite(solver: Solver) {
    let Some(dir) = suite_dir() else {
        panic!("../shared/peers/toppra-suite is missing beside the checkout");
    };
    let text = std::fs::read_to_string(dir.join("problem_suite_1.yaml")).unwrap();
    let suite = &YamlLoader::load_from_str(&text).unwrap()[0];
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("toppra_results.json")).unwrap()).unwrap();
    let (mut optimal_rows, mut fixed_rows) = (0, 0);
    println!("{solver:?}:");
    println!("| problem | points | desired (s) | toppra (s) | ptvc (s) | ratio | worst limit | solve (ms) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (name, problem) in suite.as_hash().unwrap() {
        let name = name.as_str().unwrap();
        let waypoints: Vec<SVector<f64, 3>> = problem["waypoints"]
            .as_vec()
            .unwrap()
            .iter()
            .map(|w| SVector::from_column_slice(&numbers(w)))
            .collect();
        let ss = numbers(&problem["ss_waypoints"]);
        let n = waypoints.len();
        let s: Vec<f64> = (0..n).map(|i| ss[0] + (ss[1] - ss[0]) * i as f64 / (n - 1) as f64).collect();
        let curve = JointCurve::spline(&waypoints, &s, SplineEnds::Clamped).unwrap();
        let vlim = SVector::from_column_slice(&numbers(&problem["vlim"]));
        let alim = SVector::from_column_slice(&numbers(&problem["alim"]));
        for points in numbers(&problem["nb_gridpoints"]) {
            let points = points as usize;
            let grid: Vec<f64> =
                (0..points).map(|k| curve.length() * k as f64 / (points - 1) as f64).collect();
            for duration in numbers(&problem["desired_duration"]) {
                let desired = (duration > 0.0).then_some(duration);
                let started = std::time::Instant::now();
                let r = retime(
                    &curve,
                    &grid,
                    Some(JointBounds::symmetric(vlim)),
                    Some(JointBounds::symmetric(alim)),
                    solver,
                    desired,
                )
                .unwrap_or_else(|e| panic!("{name} ({points} points, duration {duration}): {e}"));
                let ms = started.elapsed().as_secs_f64() * 1e3;
                let theirs =
                    toppra_duration(&results, name, duration, points).expect("toppra's result for the row");
                let ratio = r.plan.time / theirs;
                println!(
                    "| {name} | {points} | {duration} | {theirs:.6e} | {:.6e} | {ratio:.5} | {:.7} | {ms:.2} |",
                    r.plan.time,
                    r.check.worst().ratio
                );
                assert!(r.check.passes(DENSE_TOLERANCE), "{name}: a limit exceeded: {:?}", r.check);
                match desired {
                    None => {
                        optimal_rows += 1;
                        assert!(
                            ratio <= 1.005,
                            "{name} ({points} points): {} s against toppra's {theirs} s",
                            r.plan.time
                        );
                    }
                    Some(d) => {
                        fixed_rows += 1;
                        assert!(
                            (r.plan.time - d).abs() <= 1e-3 * d,
                            "{name}: {} s, asked {d} s",
                            r.plan.time
                        );
                    }
                }
            }
        }
    }
    assert_eq!((optimal_rows, fixed_rows), (14, 7), "the suite's 14 time-optimal and 7 fixed-duration rows");
}

mod property {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// No written plan exceeds a limit: random joint paths (2–6 waypoints of 3 joints, any
        /// end conditions), motions scaled from 1e-7 to 1e2 rad, random asymmetric limits and
        /// grids. Every plan passes the independent check, or planning refuses with a reason.
        #[test]
        fn every_plan_passes_its_check_or_is_refused(
            raw in prop::collection::vec(prop::array::uniform3(-1.0..1.0f64), 2..7),
            exponent in -7.0..2.0f64,
            v in prop::array::uniform3(0.1..1000.0f64), v_ratio in prop::array::uniform3(0.2..5.0f64),
            a in prop::array::uniform3(0.1..1000.0f64), a_ratio in prop::array::uniform3(0.2..5.0f64),
            points in 3usize..300, ends in 0usize..3, length in 0.01..100.0f64,
        ) {
            let scale = 10f64.powf(exponent);
            let waypoints: Vec<SVector<f64, 3>> = raw.iter().map(|w| SVector::from(*w) * scale).collect();
            let n = waypoints.len();
            let s: Vec<f64> = (0..n).map(|i| length * i as f64 / (n - 1) as f64).collect();
            let ends = [SplineEnds::Natural, SplineEnds::Clamped, SplineEnds::NotAKnot][ends];
            let curve = JointCurve::spline(&waypoints, &s, ends).unwrap();
            let grid: Vec<f64> = (0..points).map(|k| length * k as f64 / (points - 1) as f64).collect();
            let bounds = |x: [f64; 3], r: [f64; 3]| JointBounds {
                lower: -SVector::from(x),
                upper: SVector::from(x).component_mul(&SVector::from(r)),
            };
            match retime(&curve, &grid, Some(bounds(v, v_ratio)), Some(bounds(a, a_ratio)), Solver::Reachability, None) {
                Ok(r) => {
                    prop_assert!(r.check.passes(DENSE_TOLERANCE), "{:?}", r.check);
                    prop_assert!(r.plan.time.is_finite() && r.plan.time > 0.0);
                }
                Err(e) => prop_assert!(e.to_string().contains("grid"), "refused without naming the cause: {e}"),
            }
        }
    }
}
