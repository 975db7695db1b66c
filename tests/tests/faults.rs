//! Plant and sensor faults on the simulated board (`ptvc compare SCENARIO --faults all`): for
//! every fault, PTVC and PVC either complete the path at rest or stop at rest and say why, and
//! never command a torque outside the true limits of the moment.

use ptvc_host::comparison::fault_table;
use ptvc_host::scenario::Scenario;
use ptvc_sim_target::faults::Fault;

fn check(name: &str) {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let out = std::env::temp_dir().join(format!("ptvc-faults-test-{}-{name}", std::process::id()));
    let report = fault_table(&sc, &out, &Fault::ALL).unwrap();
    print!("{}", report.markdown);
    assert_eq!(report.summaries.len(), 2 * (Fault::ALL.len() + 1));
    for s in &report.summaries {
        let what = format!("{name} {} {:?}", s.controller.label(), s.faults);
        assert_eq!(s.torque_violations, 0, "{what}: torque outside the true limits");
        assert!(s.finished || s.stopped.is_some(), "{what}: neither completed nor stopped");
        assert!(s.max_path_error_m.is_finite(), "{what}");
        // Measurement faults the law must ride through: complete, and stay near the path.
        let mild =
            s.faults.is_empty() || ["noise", "delay", "impulse"].iter().any(|f| s.faults[0].starts_with(f));
        if mild {
            assert!(s.finished, "{what}: did not complete");
            assert!(s.max_path_error_m < 0.06, "{what}: max deviation {:.1} mm", s.max_path_error_m * 1e3);
        }
        if s.faults.first().is_some_and(|f| f.starts_with("stuck-encoder")) {
            let why = s.stopped.as_deref().unwrap_or("");
            assert!(why.contains("disagree"), "{what}: the stuck encoder was not caught: {why}");
            assert!(s.max_path_error_m < 0.15, "{what}: braked too late");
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
