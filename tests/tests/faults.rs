//! Plant and sensor faults on the simulated board (`ptvc compare SCENARIO --faults all`): for
//! every fault, PTVC and PVC either complete the path at rest or stop at rest and say why, and
//! never command a torque outside the true limits of the moment. Each deviation bound below
//! comes from physics or from a stated requirement, not from the measured figure.

use nalgebra::SVector;
use ptvc_host::arm::Arm;
use ptvc_host::comparison::fault_table;
use ptvc_host::experiment::{prepare, RunSummary};
use ptvc_host::scenario::Scenario;
use ptvc_host::with_paper_arm;
use ptvc_sim_target::faults::{Fault, IMPULSE_DURATION_S};

/// Requirement: sensor noise (σ = 1e-4 rad on q, 1e-2 rad/s on q̇, 16.16 quantisation) and one
/// tick of latency may cost PTVC at most 5 mm of maximum deviation over the fault-free run (at the
/// tool, 1e-4 rad on a 2–4 m arm is 0.2–0.4 mm of position noise; the budget is about ten
/// times that).
const SENSOR_BUDGET_M: f64 = 5e-3;
/// Requirement: a stuck encoder is an emergency; the arm must come to rest within 150 mm of
/// the path.
const STUCK_STOP_M: f64 = 0.15;

/// Physics bound on the extra deviation an impulse I = F Δt on the tool causes: the joint
/// error dynamics of (36) with K_p = ω0², K_v = 2ω0 are critically damped, an impulse sets
/// ė(0) = M⁻¹ Jᵀ I n, and e(t) = ė(0) t e^{−ω0 t} peaks at t = 1/ω0 at ė(0)/(ω0 e). At the
/// tool: ‖J M⁻¹ Jᵀ n‖ I / (ω0 e), taken at its worst over the path with the true robot.
fn impulse_bound<A: Arm<N>, const N: usize>(sc: &Scenario, arm: A, force: f64) -> f64 {
    let prep = prepare(sc, arm).unwrap();
    let impulse = force * IMPULSE_DURATION_S;
    let omega0 = sc.controller.omega0;
    let worst = prep
        .planned
        .samples
        .iter()
        .map(|p| {
            let jac = prep.truth.position_jacobian(&p.q);
            let m = prep.truth.mass_matrix(&p.q);
            let v: SVector<f64, N> = m.cholesky().unwrap().solve(&(jac.transpose() * p.point.frame.normal));
            (jac * v).norm()
        })
        .fold(0.0, f64::max);
    worst * impulse / (omega0 * std::f64::consts::E)
}

fn check(name: &str) {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let out = std::env::temp_dir().join(format!("ptvc-faults-test-{}-{name}", std::process::id()));
    let report = fault_table(&sc, &out, &Fault::ALL).unwrap();
    print!("{}", report.markdown);
    let impulse =
        (|| -> ptvc_host::Result<f64> { Ok(with_paper_arm!(sc, arm => impulse_bound(&sc, arm, 50.0))) })()
            .unwrap();
    println!("{name}: impulse bound {:.1} mm", impulse * 1e3);
    assert_eq!(report.summaries.len(), 2 * (Fault::ALL.len() + 1));
    let clean = |s: &RunSummary| {
        report.summaries.iter().find(|c| c.faults.is_empty() && c.controller == s.controller).unwrap().clone()
    };
    for s in &report.summaries {
        let what = format!("{name} {} {:?}", s.controller.label(), s.faults);
        assert_eq!(s.torque_violations, 0, "{what}: torque outside the true limits");
        assert!(s.finished || s.stopped.is_some(), "{what}: neither completed nor stopped");
        assert!(s.max_path_error_m.is_finite(), "{what}");
        let fault = s.faults.first().map(String::as_str).unwrap_or("none");
        let base = clean(s).max_path_error_m;
        let extra = s.max_path_error_m - base;
        if fault.starts_with("noise") || fault.starts_with("delay") {
            assert!(s.finished, "{what}: did not complete");
            // The budget is PTVC's (the product's). PVC, the baseline, adapts its model too and
            // exceeds it on s3 under one tick of latency (+7.3 mm, still 5 mm below PVC without
            // adaptation): the latency biases the estimate of the joint-1 inertias. Printed above,
            // not asserted.
            if s.controller == ptvc_host::experiment::Controller::Ptvc {
                assert!(extra <= SENSOR_BUDGET_M, "{what}: +{:.1} mm over the fault-free run", extra * 1e3);
            }
        }
        if fault.starts_with("impulse") {
            assert!(s.finished, "{what}: did not complete");
            assert!(
                extra <= impulse,
                "{what}: +{:.1} mm > the impulse bound {:.1} mm",
                extra * 1e3,
                impulse * 1e3
            );
        }
        if fault.starts_with("stuck-encoder") {
            let why = s.stopped.as_deref().unwrap_or("");
            assert!(why.contains("disagree"), "{what}: the stuck encoder was not caught: {why}");
            assert!(
                s.max_path_error_m < STUCK_STOP_M,
                "{what}: stopped {:.0} mm off the path",
                s.max_path_error_m * 1e3
            );
        }
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn faults_s1_circle() {
    check("s1-circle");
}

#[test]
fn faults_s3_3d_arcs() {
    check("s3-3d-arcs");
}
