//! Robustness to mass errors (issue 13's sweep): every true link mass × k for k = 0.7 … 1.5 on
//! s1 and s3, with this project's defaults (adaptation, look-ahead, re-planning, braking past the end,
//! identification at the start) and with the paper's
//! law (the scenario files' settings). PTVC must finish the path at rest at every k, with a maximum deviation not
//! above PVC's; it does with the paper's law and with the defaults. Before the forward-only rule (`controller.forward_only`), PTVC on s1 tripped the
//! following-error limit from k = 1.3 on: its σ̈ far below −σ̇/Δt drove the arm backwards along
//! the path while the reference stood still.

use ptvc_host::experiment::{prepare, simulate, Controller, RunOptions, RunSummary};
use ptvc_host::scenario::{AdaptationSpec, Scenario};
use ptvc_host::with_paper_arm;

/// One run of `sc` per controller, from one plan.
fn summaries<const K: usize>(
    sc: &Scenario,
    controllers: [Controller; K],
) -> ptvc_host::Result<[RunSummary; K]> {
    with_paper_arm!(sc, arm => {
        let prep = prepare(sc, arm)?;
        let mut out = Vec::with_capacity(K);
        for c in controllers {
            out.push(simulate(&prep, c, &RunOptions::default())?.summary);
        }
        Ok(out.try_into().unwrap_or_else(|_| unreachable!("one summary per controller")))
    })
}

/// PTVC's and PVC's runs of `sc`.
fn runs(sc: &Scenario) -> ptvc_host::Result<[RunSummary; 2]> {
    summaries(sc, [Controller::Ptvc, Controller::Pvc])
}

/// Asserts that a rule lowers both the maximum and the RMS deviation of a run.
fn assert_lower(what: &str, with: &RunSummary, without: &RunSummary) {
    assert!(
        with.max_path_error_m < without.max_path_error_m && with.rms_path_error_m < without.rms_path_error_m,
        "{what}: max {} / {} m, RMS {} / {} m (with / without)",
        with.max_path_error_m,
        without.max_path_error_m,
        with.rms_path_error_m,
        without.rms_path_error_m
    );
}

/// s3 with this project's defaults (or the paper's law) and the true link masses `masses`.
fn s3_with(law: Law, masses: [f64; 3]) -> Scenario {
    let path = format!("{}/../scenarios/s3-3d-arcs.toml", env!("CARGO_MANIFEST_DIR"));
    let mut sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    apply(&mut sc, law);
    sc.true_robot.masses = Some(masses.to_vec());
    sc
}

/// The controller settings of a sweep: this project's defaults (adaptation, look-ahead and the rest
/// on), or the paper's law (the scenario files' settings).
#[derive(Clone, Copy, Debug)]
enum Law {
    Defaults,
    Paper,
}

/// Sets the controller of `sc` to `law`'s settings.
fn apply(sc: &mut Scenario, law: Law) {
    match law {
        Law::Paper => {
            sc.controller.adaptation = AdaptationSpec::Off;
            sc.controller.lookahead = Some(0.0);
            sc.controller.replan = false;
        }
        Law::Defaults => {
            let defaults = ptvc_host::scenario::ControllerSpec::default();
            sc.controller.adaptation = defaults.adaptation;
            sc.controller.lookahead = defaults.lookahead;
            sc.controller.replan = defaults.replan;
            sc.controller.brake_past_end = defaults.brake_past_end;
            sc.controller.identify_at_start = defaults.identify_at_start;
            sc.controller.correct_with_free_joints = defaults.correct_with_free_joints;
            sc.controller.correct_lead = defaults.correct_lead;
            sc.controller.mid_tick_feedforward = defaults.mid_tick_feedforward;
            sc.controller.transversal_rate = defaults.transversal_rate;
            sc.controller.start_when_holding_known = defaults.start_when_holding_known;
        }
    }
}

/// Runs the sweep and prints its table; returns the k where PTVC did not finish and those
/// where its maximum was above PVC's.
fn sweep(name: &str, law: Law) -> (Vec<String>, Vec<String>) {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut base = Scenario::load(std::path::Path::new(&path)).unwrap();
    apply(&mut base, law);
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

/// Met from 2026-12-22 (the re-plan's uncertainty margin) until the hold at the start became
/// short by default (`controller.start_when_holding_known`, 2026-12-23), and again since the
/// table's f32 samples lost their f″ noise and the feed-forward is taken at the middle of the
/// tick (`ptvc_core::sample::Quintic::from_derivatives`,
/// `ptvc_core::tracker::Extensions::mid_tick_feedforward`, 2026-12-23). In between it failed
/// at k = 0.9 (PTVC 0.91 against PVC's 0.85 mm): a swing across the path in the final braking
/// of the third arc, inward toward the center of curvature in both laws — the lag of the
/// held torque behind f″σ̇² falling at 2f″σ̇σ̈ — which PVC happened to start from an outward
/// error. Now k = 0.9 is 0.52 against 0.85 mm (PVC's maximum is its sag in the hold).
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

/// The lead rule (`ptvc_core::tracker::Extensions::correct_lead`) on a generated case where it
/// matters (`cases/lead/gen-1-0009-2.toml`: the three-joint arm on a Cartesian path, the
/// defaults): taking back the tool's lead along the path lowers PTVC's maximum and RMS
/// deviation (0.92 → 0.59 mm and 0.33 → 0.23 mm when this test was written; PVC 1.55 mm).
///
/// The rule was written for s3 with the true masses the model's, where the tool led f(σ) by up
/// to 0.76 mm and carried the lead past the end point. Most of that lead was the f32 table's
/// f″ noise and the held torque's lag (`ptvc_core::sample::Quintic::from_derivatives`,
/// `Extensions::mid_tick_feedforward`); with both fixed, s3's maximum there is 0.12 mm with
/// the rule or without it.
#[test]
fn the_lead_rule_takes_back_a_lead_along_the_path() {
    let path = format!("{}/cases/lead/gen-1-0009-2.toml", env!("CARGO_MANIFEST_DIR"));
    let on = Scenario::load(std::path::Path::new(&path)).unwrap();
    assert!(on.controller.correct_lead);
    let mut off = on.clone();
    off.controller.correct_lead = false;
    let ([with, pvc], [without, _]) = (runs(&on).unwrap(), runs(&off).unwrap());
    for r in [&with, &without] {
        assert!(r.finished && r.torque_violations == 0);
    }
    assert_lower("PTVC", &with, &without);
    assert!(with.max_path_error_m < pvc.max_path_error_m);
}

/// The feed-forward at the middle of the tick
/// (`ptvc_core::tracker::Extensions::mid_tick_feedforward`). On s3 (f32 core) with the model
/// exact, no adaptation and torque to spare (actuators at 400 N m, the plan at 40), nothing
/// saturates and the model is right: what is left of the path error is the lag of a torque held
/// over each tick behind the continuous law, and every controller's error falls with the
/// feed-forward taken at the middle of the tick (max PTVC 0.51 → 0.17 mm, PVC 0.60 → 0.35,
/// trajectory tracking 0.70 → 0.62 when this test was written).
#[test]
fn the_mid_tick_feedforward_takes_up_the_lag_of_the_held_torque() {
    let mut on = s3_with(Law::Paper, [1.0; 3]);
    on.limits.actuator = ptvc_host::scenario::LimitLaw::Constant { max: vec![400.0; 3] };
    on.controller.mid_tick_feedforward = true;
    let mut off = on.clone();
    off.controller.mid_tick_feedforward = false;
    let controllers = [Controller::Ptvc, Controller::Pvc, Controller::Tt];
    let (with, without) = (summaries(&on, controllers).unwrap(), summaries(&off, controllers).unwrap());
    for ((c, with), without) in controllers.iter().zip(&with).zip(&without) {
        assert!(with.finished && without.finished && with.clipped_ticks == 0 && without.clipped_ticks == 0);
        assert_lower(&format!("{c:?}"), with, without);
    }
}

/// The rate of the transversal reference in q̈_r on a joint path
/// (`ptvc_core::tracker::Extensions::transversal_rate`): without it (36) leaves the error
/// across the path stiffer than PVC's but no better damped, and a disturbance above
/// √(K_p + K_v K_⊥/2) moves PTVC's tool across by more than PVC's; with it the response is below
/// PVC's at every frequency. On s4 (the planar arm's joint path) with the model exact and torque
/// to spare (actuators at 400 N m), a 200 N push on the tool for 10 ms half-way (the `impulse`
/// fault, broadband) moves PTVC's tool off by at most 67.8 mm without the rate and 52.3 mm with
/// it (RMS 17.6 → 13.8 mm; PVC 84.4 / 30.2) when this test was written.
#[test]
fn the_transversal_rate_damps_a_push_across_a_joint_path() {
    let path = format!("{}/../scenarios/s4-joint-waypoints.toml", env!("CARGO_MANIFEST_DIR"));
    let mut on = Scenario::load(std::path::Path::new(&path)).unwrap();
    on.true_robot.masses = Some(on.robot.links.iter().map(|l| l.mass).collect());
    on.limits.actuator = ptvc_host::scenario::LimitLaw::Constant { max: vec![400.0; 2] };
    on.simulation.faults = vec!["impulse:200".parse().unwrap()];
    on.controller.mid_tick_feedforward = true;
    on.controller.transversal_rate = true;
    let mut off = on.clone();
    off.controller.transversal_rate = false;
    let ([with, pvc], [without, _]) = (runs(&on).unwrap(), runs(&off).unwrap());
    assert!(with.finished && without.finished && with.clipped_ticks == 0);
    assert_lower("PTVC", &with, &without);
    assert!(with.max_path_error_m < pvc.max_path_error_m && with.rms_path_error_m < pvc.rms_path_error_m);
}
