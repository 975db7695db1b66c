//! The paper's claims (Section 7), end to end: plan with the nominal model, run the core on the
//! simulated board against the true robot, measure against the exact Cartesian curve. With the
//! paper's gains (ω0 = 8, ξ_sc = 2, ξ_fb = 10, K_⊥ as in each section).

use ptvc_host::arm::{anthropomorphic3, planar2};
use ptvc_host::experiment::{prepare, simulate, Controller, RunOptions, RunSummary};
use ptvc_host::scenario::{RobotKind, ScalarKind, Scenario};

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(std::path::Path::new(&path)).unwrap()
}

/// PTVC, PVC and trajectory tracking on one scenario, in the given scalar.
fn runs(name: &str, scalar: ScalarKind) -> [RunSummary; 3] {
    let sc = scenario(name);
    let options = RunOptions { scalar: Some(scalar), ..RunOptions::default() };
    // The paper's two robots only (not `with_arm!`, which would build every chain size into
    // this test too).
    let all = |c| -> RunSummary {
        match sc.robot.kind {
            RobotKind::Planar2 => {
                simulate(&prepare(&sc, planar2(&sc.robot).unwrap()).unwrap(), c, &options).unwrap().summary
            }
            RobotKind::Anthropomorphic3 => {
                simulate(&prepare(&sc, anthropomorphic3(&sc.robot).unwrap()).unwrap(), c, &options)
                    .unwrap()
                    .summary
            }
            RobotKind::Urdf | RobotKind::Dh => unreachable!("the paper's scenarios"),
        }
    };
    let r = [all(Controller::Ptvc), all(Controller::Pvc), all(Controller::Tt)];
    print!("{}", ptvc_host::comparison::markdown_table(&r));
    r
}

/// The claims the paper makes for every scenario (and the ones the issue adds that hold here).
fn check_paper_claims([ptvc, pvc, tt]: &[RunSummary; 3]) {
    for s in [ptvc, pvc, tt] {
        assert!(
            s.finished,
            "{} {}: did not reach the end of the path at rest",
            s.scenario,
            s.controller.label()
        );
    }
    assert!(
        ptvc.rms_path_error_m <= 0.5 * pvc.rms_path_error_m,
        "PTVC RMS deviation {:.1} mm is not at most half of PVC's {:.1} mm",
        ptvc.rms_path_error_m * 1e3,
        pvc.rms_path_error_m * 1e3
    );
    assert!(
        ptvc.max_path_error_m < pvc.max_path_error_m,
        "PTVC max deviation {:.1} mm is not below PVC's {:.1} mm",
        ptvc.max_path_error_m * 1e3,
        pvc.max_path_error_m * 1e3
    );
    assert!(
        ptvc.max_path_error_m < tt.max_path_error_m,
        "PTVC max deviation {:.1} mm is not below trajectory tracking's {:.1} mm",
        ptvc.max_path_error_m * 1e3,
        tt.max_path_error_m * 1e3
    );
    assert_eq!(ptvc.torque_violations, 0, "PTVC commanded torque outside the true limits");
    assert_eq!(pvc.torque_violations, 0, "PVC commanded torque outside the true limits");
    // "About the same time" (Sections 7.1–7.3): PTVC at most 10% slower than PVC.
    let ratio = ptvc.traversal_time_s / pvc.traversal_time_s;
    assert!(
        ratio <= 1.10,
        "PTVC traversal {:.3} s is more than 10% over PVC's {:.3} s",
        ptvc.traversal_time_s,
        pvc.traversal_time_s
    );
    // Nothing beats physics: no run is faster than the true model's optimum.
    for s in [ptvc, pvc] {
        assert!(
            s.traversal_time_s >= s.true_optimal_time_s * 0.99,
            "{}: faster than t*_true",
            s.controller.label()
        );
    }
}

/// "Both below trajectory tracking's": in RMS and max, for PVC as well as PTVC.
fn check_below_trajectory_tracking([ptvc, pvc, tt]: &[RunSummary; 3]) {
    for s in [ptvc, pvc] {
        assert!(
            s.max_path_error_m < tt.max_path_error_m && s.rms_path_error_m < tt.rms_path_error_m,
            "{}: max {:.1} / rms {:.1} mm not below trajectory tracking's {:.1} / {:.1} mm",
            s.controller.label(),
            s.max_path_error_m * 1e3,
            s.rms_path_error_m * 1e3,
            tt.max_path_error_m * 1e3,
            tt.rms_path_error_m * 1e3
        );
    }
}

#[test]
fn s1_circle_paper_claims() {
    let r = runs("s1-circle", ScalarKind::F32);
    check_paper_claims(&r);
    // Section 7.1 shows trajectory tracking, with 5% more torque, far off the path.
    check_below_trajectory_tracking(&r);
}

#[test]
fn s2_arcs_line_paper_claims() {
    check_paper_claims(&runs("s2-arcs-line", ScalarKind::F32));
}

#[test]
fn s3_3d_arcs_paper_claims() {
    let r = runs("s3-3d-arcs", ScalarKind::F32);
    check_paper_claims(&r);
    check_below_trajectory_tracking(&r);
}

#[test]
fn the_core_in_f64_gives_the_same_conclusions() {
    let r = runs("s1-circle", ScalarKind::F64);
    check_paper_claims(&r);
    check_below_trajectory_tracking(&r);
}

#[test]
#[ignore = "not reproduced: with back-EMF limits of 45 N m at rest plus its 5% margin, trajectory tracking is as accurate as PTVC and more than PVC in s2 (the paper shows no trajectory tracking in Section 7.2)"]
fn s2_both_below_trajectory_tracking() {
    check_below_trajectory_tracking(&runs("s2-arcs-line", ScalarKind::F32));
}
