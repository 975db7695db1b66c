//! Robustness to mass errors (issue 13's sweep): every true link mass × k for k = 0.7 … 1.5 on
//! s1 and s3, with this project's defaults (adaptation, look-ahead, re-planning, braking past the end,
//! identification at the start) and with the paper's
//! law (the scenario files' settings). PTVC must finish the path at rest at every k, with a maximum deviation not
//! above PVC's; it does with both (with the defaults since 2026-12-22, see `s1_mass_sweep`,
//! `s3_mass_sweep`). Before the forward-only rule (`controller.forward_only`), PTVC on s1 tripped the
//! following-error limit from k = 1.3 on: its σ̈ far below −σ̇/Δt drove the arm backwards along
//! the path while the reference stood still.

use ptvc_host::experiment::{prepare, simulate, Controller, RunOptions, RunSummary};
use ptvc_host::scenario::{AdaptationSpec, Scenario};
use ptvc_host::with_paper_arm;

fn runs(sc: &Scenario) -> ptvc_host::Result<[RunSummary; 2]> {
    with_paper_arm!(sc, arm => {
        let prep = prepare(sc, arm)?;
        let run = |c| simulate(&prep, c, &RunOptions::default()).map(|r| r.summary);
        Ok([run(Controller::Ptvc)?, run(Controller::Pvc)?])
    })
}

/// The controller settings of a sweep: this project's defaults (adaptation, look-ahead and the rest
/// on), or the paper's law (the scenario files' settings).
#[derive(Clone, Copy, Debug)]
enum Law {
    Defaults,
    Paper,
}

/// Runs the sweep and prints its table; returns the k where PTVC did not finish and those
/// where its maximum was above PVC's.
fn sweep(name: &str, law: Law) -> (Vec<String>, Vec<String>) {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut base = Scenario::load(std::path::Path::new(&path)).unwrap();
    match law {
        Law::Paper => {
            base.controller.adaptation = AdaptationSpec::Off;
            base.controller.lookahead = Some(0.0);
            base.controller.replan = false;
        }
        Law::Defaults => {
            let defaults = ptvc_host::scenario::ControllerSpec::default();
            base.controller.adaptation = defaults.adaptation;
            base.controller.lookahead = defaults.lookahead;
            base.controller.replan = defaults.replan;
            base.controller.brake_past_end = defaults.brake_past_end;
            base.controller.identify_at_start = defaults.identify_at_start;
            base.controller.correct_with_free_joints = defaults.correct_with_free_joints;
        }
    }
    println!("{name}, {law:?}:");
    println!("| {name} k | PTVC max / RMS (mm) | PVC max / RMS (mm) | PTVC traversal / t*_true |");
    let (mut unfinished, mut above) = (Vec::new(), Vec::new());
    for step in 0..=8 {
        let k = 0.7 + 0.1 * step as f64;
        let mut sc = base.clone();
        sc.true_robot.masses = Some(sc.robot.links.iter().map(|l| l.mass * k).collect());
        let [ptvc, pvc] = runs(&sc).unwrap();
        println!(
            "| {k:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.2} |",
            ptvc.max_path_error_m * 1e3,
            ptvc.rms_path_error_m * 1e3,
            pvc.max_path_error_m * 1e3,
            pvc.rms_path_error_m * 1e3,
            ptvc.traversal_time_s / ptvc.true_optimal_time_s
        );
        assert_eq!(ptvc.torque_violations, 0);
        if !ptvc.finished {
            unfinished.push(format!("k = {k:.1}: PTVC did not finish ({:?})", ptvc.stopped));
        } else if ptvc.max_path_error_m > pvc.max_path_error_m {
            above.push(format!(
                "k = {k:.1}: PTVC max {:.1} mm above PVC's {:.1} mm",
                ptvc.max_path_error_m * 1e3,
                pvc.max_path_error_m * 1e3
            ));
        }
    }
    (unfinished, above)
}

/// The whole requirement: PTVC finishes at every k with a maximum not above PVC's.
fn sweep_meets_the_requirement(name: &str, law: Law) {
    let (unfinished, above) = sweep(name, law);
    let misses: Vec<_> = unfinished.into_iter().chain(above).collect();
    assert!(misses.is_empty(), "{name}, {law:?}: {}", misses.join("; "));
}

#[test]
fn s1_mass_sweep_with_the_papers_law() {
    sweep_meets_the_requirement("s1-circle", Law::Paper);
}

#[test]
fn s3_mass_sweep_with_the_papers_law() {
    sweep_meets_the_requirement("s3-3d-arcs", Law::Paper);
}

/// With the defaults PTVC finishes at every k on both.
#[test]
fn with_the_defaults_ptvc_finishes_at_every_k() {
    for name in ["s1-circle", "s3-3d-arcs"] {
        let (unfinished, _) = sweep(name, Law::Defaults);
        assert!(unfinished.is_empty(), "{name}: {}", unfinished.join("; "));
    }
}

/// Met since the re-plan keeps clear of the model's error the estimator has not pinned down
/// (`ptvc_core::replan::ReplanConfig::uncertainty`, 2026-12-22): PTVC's maximum is below PVC's
/// at every k (k = 1.0: 0.8 against 0.9 mm; k = 1.5: 3.1 against 5.7). Before, it met it only
/// because PVC's maximum at k = 1.0 had risen (1.17 → 1.87 mm) with PTVC's at 1.3.
#[test]
fn s3_mass_sweep() {
    sweep_meets_the_requirement("s3-3d-arcs", Law::Defaults);
}

/// Met since the same change: PTVC's maximum is below PVC's at every k (k = 1.2: 0.8 against
/// 1.3 mm; k = 1.5: 2.1 against 3.3). Before, it was above from k = 1.1 on (k = 1.2: 4.3
/// against 1.6 mm): at rest the identification sees gravity, not inertia, and the re-planned
/// nominal, made with the prior's inertias, asked joint 1 for its limit in the first
/// acceleration; (47)'s σ̈_min rose above the σ̈ ψ asks as PTVC's larger correction grew. The
/// plan now keeps the inertias' deviation clear of the limits until the motion shows them.
#[test]
fn s1_mass_sweep() {
    sweep_meets_the_requirement("s1-circle", Law::Defaults);
}
