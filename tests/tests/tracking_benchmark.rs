//! The generated tracking benchmark in a small version (`ptvc bench tracking --seed 1
//! --count 24`; the full run is in BENCHMARKS.md): 24 scenarios over both robots and both path
//! kinds, with random model errors and limit laws. Asserted: no torque outside the true limits
//! in any run, PTVC's median maximum deviation not above trajectory tracking's (a target of the
//! robustness issue that holds on the full runs of every seed tried), the report and plots
//! written, and a written scenario that runs on its own. The other targets are
//! asserted on the fixed-seed benchmark itself, seed 1's 300 scenarios
//! (`the_fixed_seed_benchmark_meets_the_robustness_targets`, ≈ 70 s on two cores): on 24 they
//! are medians of too few cases (there the RMS ratio is 0.52 and the traversal 1.158 t*_true,
//! against 0.44 and 1.129 on the 300).

use ptvc_host::batch::{self, Settings};
use ptvc_host::experiment::Controller;

#[test]
fn tracking_benchmark_small() {
    let out = std::env::temp_dir().join(format!("ptvc-bench-{}", std::process::id()));
    let (cases, figures) = batch::tracking(1, 24, Settings::default(), &out, false).unwrap();
    print!("{}", figures.markdown());
    assert_eq!(cases.len(), 24);
    for k in &cases {
        for r in &k.runs {
            assert_eq!(
                r.torque_violations,
                0,
                "{} {}: torque outside the true limits",
                k.name,
                r.controller.label()
            );
        }
    }
    assert!(
        figures.median_max_m[0] <= figures.median_max_m[2],
        "median PTVC max above trajectory tracking's"
    );
    for f in ["summary.md", "summary.json", "cdf.png", "cdf.svg", "ratios.png", "ratios.svg"] {
        assert!(out.join(f).metadata().map(|m| m.len() > 0).unwrap_or(false), "{f} written");
    }
    assert_eq!(std::fs::read_dir(out.join("scenarios")).unwrap().count(), 24, "every scenario as TOML");
    // A written scenario runs on its own: the first one loads and plans.
    let first = std::fs::read_dir(out.join("scenarios")).unwrap().next().unwrap().unwrap().path();
    let sc = ptvc_host::scenario::Scenario::load(&first).unwrap();
    assert!(batch::run_scenario(&sc).is_ok());
    std::fs::remove_dir_all(&out).ok();
}

/// The generator on the URDF arms (`ptvc bench tracking --arms urdf --seed 1 --count 6`): the
/// UR5, the Panda and the SO-ARM101 (its servos' armature in the model), each on a Cartesian
/// and a joint path, with drawn link masses, payloads and limit laws. Asserted: no torque
/// outside the true limits in any run, PTVC finishes every case (the issue's ≥ 99% on six),
/// and a written scenario (its URDF named by an absolute path) loads on its own. The full runs
/// (150 cases on seeds 1 and 2) are in BENCHMARKS.md §4.
#[test]
fn tracking_benchmark_on_the_urdf_arms() {
    let out = std::env::temp_dir().join(format!("ptvc-bench-urdf-{}", std::process::id()));
    let settings = Settings { arms: ptvc_host::generate::Arms::Urdf, ..Settings::default() };
    let (cases, figures) = batch::tracking(1, 6, settings, &out, false).unwrap();
    print!("{}", figures.markdown());
    assert_eq!(cases.len(), 6);
    for k in &cases {
        assert_eq!(k.robot, ptvc_host::scenario::RobotKind::Urdf);
        for r in &k.runs {
            assert_eq!(r.torque_violations, 0, "{} {}", k.name, r.controller.label());
        }
        assert!(batch::finished(k.run(Controller::Ptvc)), "{}: PTVC did not finish", k.name);
    }
    let first = std::fs::read_dir(out.join("scenarios")).unwrap().next().unwrap().unwrap().path();
    assert!(ptvc_host::scenario::Scenario::load(&first).is_ok(), "{} loads", first.display());
    std::fs::remove_dir_all(&out).ok();
}

/// The robustness issue's targets on its fixed-seed benchmark (seed 1, 300 scenarios over both
/// robots and both path kinds, this project's defaults): PTVC finishes (at rest, within 2 mm of
/// the end point) in ≥ 99% and wherever PVC does; its maximum deviation is at most PVC's in
/// ≥ 95% and never above 1.25×; the median RMS ratio to PVC is ≤ 0.5; its median maximum is
/// at most trajectory tracking's; its median traversal is ≤ 1.15 t*_true. Seeds 2–4 meet them
/// too (BENCHMARKS.md §4).
#[test]
fn the_fixed_seed_benchmark_meets_the_robustness_targets() {
    let out = std::env::temp_dir().join(format!("ptvc-bench-full-{}", std::process::id()));
    let (cases, f) = batch::tracking(1, 300, Settings::default(), &out, false).unwrap();
    print!("{}", f.markdown());
    std::fs::remove_dir_all(&out).ok();
    assert_eq!(cases.len(), 300);
    // PTVC and PVC never command a torque outside the true limits. (Trajectory tracking is
    // given the paper's 5% more torque, `limits.trajectory_tracking_margin`, and does.)
    for k in &cases {
        for c in [Controller::Ptvc, Controller::Pvc] {
            assert_eq!(
                k.run(c).torque_violations,
                0,
                "{} {}: torque outside the true limits",
                k.name,
                c.label()
            );
        }
    }
    assert!(f.finished_share[0] >= 0.99, "PTVC finished {:.1}%", f.finished_share[0] * 100.0);
    assert_eq!(f.ptvc_unfinished_where_pvc_finished, 0, "PVC finished, PTVC not");
    assert!(
        f.ptvc_max_at_most_pvc_share >= 0.95,
        "PTVC max ≤ PVC's in {:.1}%",
        f.ptvc_max_at_most_pvc_share * 100.0
    );
    assert!(f.worst_max_ratio <= 1.25, "worst PTVC max / PVC max {:.2}", f.worst_max_ratio);
    assert!(f.median_rms_ratio <= 0.5, "median RMS ratio {:.3}", f.median_rms_ratio);
    assert!(f.median_max_m[0] <= f.median_max_m[2], "median PTVC max above trajectory tracking's");
    assert!(f.median_ptvc_time_ratio <= 1.15, "median traversal {:.3} t*_true", f.median_ptvc_time_ratio);
}

/// The worst cases of full runs, kept as files: `cases/open/` holds those of the latest runs
/// (seeds 1–4) that PTVC does not finish, or where PTVC's maximum deviation is above 1.25×
/// PVC's: gen-2-0158-1, a path the true robot cannot hold at rest, which neither law finishes;
/// so101-without-armature, a generated joint path on the SO-ARM101's URDF without its
/// servos' armature, which no controller finishes; and three of the URDF arms' benchmark
/// (`--arms urdf`, all Panda): gen-urdf-1-0118-0 (PTVC 1.75× PVC's maximum), gen-urdf-3-0145-1
/// and gen-urdf-3-0148-0 (every controller latches, with adaptation or without, on the URDF's
/// bare wrist inertias; all finish with MuJoCo Menagerie's armature); each file says what is
/// known;
/// `cases/solved/` those that a change since solved (s7-so101-heavier, open until the
/// SO-ARM101 got its armature, and gen-urdf-1-0087-0, open until a mass kept ¼ of the model's
/// in the estimate, among them). All run without a torque outside the true limits.
fn cases(which: &str) -> Vec<ptvc_host::scenario::Scenario> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases").join(which);
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.iter().map(|f| ptvc_host::scenario::Scenario::load(f).unwrap()).collect()
}

fn finishes_no_worse_than_pvc(sc: &ptvc_host::scenario::Scenario) {
    let runs = batch::run_scenario(sc).unwrap();
    for r in &runs {
        assert_eq!(r.torque_violations, 0, "{} {}", sc.name, r.controller.label());
    }
    assert!(batch::finished(&runs[0]), "{}: PTVC did not finish", sc.name);
    assert!(
        runs[0].max_path_error_m <= 1.25 * runs[1].max_path_error_m,
        "{}: PTVC max {:.1} mm above 1.25 × PVC's {:.1} mm",
        sc.name,
        runs[0].max_path_error_m * 1e3,
        runs[1].max_path_error_m * 1e3
    );
}

#[test]
fn the_open_cases_run_within_the_limits() {
    for sc in cases("open") {
        for r in batch::run_scenario(&sc).unwrap() {
            assert_eq!(r.torque_violations, 0, "{} {}", sc.name, r.controller.label());
        }
    }
}

/// Regression: cases PTVC failed before adaptation and the look-ahead (0022, 0075, 0087),
/// before re-planning (0103, 0106, 0162, 0170, 0272), before braking past the end (0214,
/// 0222, 0231), before the load was identified at the start (0002, 0020, 0150; and 0032,
/// 0068, 0118, 0281, which PVC did not finish either), and before the observer took up the
/// gravity error at the estimator's bandwidth while the start is held and the look-ahead's
/// cap stopped braking beyond (47) (gen-1-0070-0, gen-2-0175-0), and before the re-plan kept
/// a share of the torque headroom for the feedback (gen-1-0107-0, which PVC finished and PTVC
/// did not). 0110-0 went back to open then: PVC's 0.75 mm became 0.26, PTVC's 0.41 (an
/// overshoot of the end point); with braking scaled by the state (σ̇/ṡ)² on every braking
/// interval (`ptvc_core::control::desired_acceleration`) 0.20 against 0.26, and gen-1-0182-0,
/// gen-2-0018-0, gen-2-0153-0, gen-2-0235-1 and gen-4-0098-0 within 1.25× PVC's (at most
/// 1.08×), gen-2-0153-0 finished by both laws; and with the re-plan's lower ends taken again
/// (`ptvc_core::replan`) gen-2-0190-0, which neither law finished (PTVC 1.79 mm, PVC 2.30).
/// With the re-plan keeping clear of the model's error as far as the estimator has not pinned
/// it down (`ptvc_core::replan::ReplanConfig::uncertainty`) and the start hold ending when
/// that plan's forward pass is under way: gen-1-0187-0 (PTVC 24.0 mm against PVC's 15.5 before,
/// now 1.61 against 2.42), gen-2-0057-0 (16.7/12.7, now 4.16/5.10), gen-2-0251-0 (6.50/3.54,
/// now 1.39/1.85), gen-2-0284-0 (1.20/0.86, now 0.57/0.64), gen-3-0247-1 (6.21/4.94, now
/// 1.68/2.24), gen-4-0022-0 (7.93/4.11, now 4.94/4.11, 1.20×) and gen-4-0066-0, which neither
/// law finished (now PTVC does, 90.6 mm; PVC does not; 134.6 mm since the transversal rate on
/// joint paths, `ptvc_core::tracker::Extensions::transversal_rate`, 100.9 just before it). In those joint-space cases the plan,
/// made with an estimate whose inertias (and the gravity terms the poses so far hardly load)
/// were still the prior's, asked for a braking the true arm could not do with what its
/// feedback took: σ̈ fell below (47)'s lower bound while a joint stayed at its limit.
/// gen-4-0049-0 (anthropomorphic3, Cartesian, payload 19%, back-EMF limits): the shoulder
/// (joint 2) at its limit from a fifth of the way on, both laws 50–58 mm off the path; through
/// the full J⁻¹ the other joints made their shares of the correction alone, which moved the
/// tool along the path, and it ran 118 mm past the end (PTVC 127.8 mm against PVC's 78.5).
/// Leaving out of J a joint that cannot carry its share
/// (`ptvc_core::tracker::Extensions::correct_with_free_joints`) gives 86.1 mm.
/// gen-4-0028-0 (planar2, open until 2026-12-23): 0.43 mm against PVC's 0.31, both swinging
/// by about 0.4 mm where a line meets an arc and the reference's acceleration steps; with the
/// short hold and the lead rule (`ptvc_core::tracker::Extensions::correct_lead`) 0.39 against
/// 0.37. gen-2-0083-0 came here from the cases asserted at most PVC's (below): with the hold at
/// the start ending once the holding torque is known (`controller.start_when_holding_known`,
/// the default since 2026-12-23) PTVC gives 4.25 mm against PVC's 3.55 (1.20×), against
/// 3.37 / 3.96 with the full hold. Its start pose needs joint 2 at its limit, the hold ends
/// before the arm could leave rest ((47) admits no σ̈ > 0 there), and the motion's law at
/// σ̈ = 0 clips the feedback the hold's law shrank as a whole (holding on until the arm can
/// leave rest gave 5.44 / 6.04 mm: tried, not kept).
/// gen-urdf-1-0087-0 (UR5, joint path; open until 2026-12-24's third session): both laws
/// latched their following error under adaptation, the fit having taken the last link's mass
/// (measured by the arm's mean link mass, to leave room for a payload) to 2.8 g and the
/// wrist's feedback with it; with a mass kept at ¼ of the model's and the least-squares
/// estimate projected (`ptvc_core::adaptation`) PTVC 0.47 mm, PVC 3.67.
#[test]
fn ptvc_finishes_the_solved_cases_no_worse_than_pvc() {
    for sc in cases("solved") {
        finishes_no_worse_than_pvc(&sc);
    }
}

#[test]
#[ignore = "open (robustness issue): gen-2-0158-1 (the true arm cannot hold the path), so101-without-armature (a light arm's URDF without its drives' inertia), gen-urdf-1-0118-0, gen-urdf-3-0145-1 and gen-urdf-3-0148-0 (URDF arms' benchmark)"]
fn ptvc_finishes_the_open_cases_no_worse_than_pvc() {
    for sc in cases("open") {
        finishes_no_worse_than_pvc(&sc);
    }
}

/// Regression cases where PTVC's maximum was above PVC's, each for a cause fixed in general;
/// asserted: finished, and the robustness issue's PTVC max ≤ PVC max.
/// - Joint paths on which a heavier arm sags while the start is held to identify the load
///   (gen-1-0074-1 on planar2, gen-1-0295-0 on anthropomorphic3). PTVC steered only the part
///   of the sag across the path's tangent back, which led the arm onto the tangent's extension
///   behind the start, off the path: 3.00 and 5.64 mm against PVC's 2.53 and 4.98, both during
///   the hold. Steering back to the nearest point of the path, which behind the start is the
///   start point itself (`ptvc_core::control::PathEnd`), gives 1.93 and 3.81 mm.
/// - gen-4-0222-1 (planar2, joint path): above the look-ahead's cap only, σ̈ was held at ≤ 0
///   where (47) forced the path to speed up; τ1 was clipped at its limit and the arm left the
///   path by 11.9 mm against PVC's 1.9. Speeding up as little as (47) allows
///   (`ptvc_core::control::Pace::AboveForecast`) gives 1.46 mm.
/// - gen-4-0090-0 (planar2, joint path, payload 12%): once the f32 samples lost their f″
///   noise and the feed-forward was taken at the middle of the tick, PVC's maximum fell to
///   0.51 mm and PTVC's to 0.65 (1.27×): the joint-space law stiffens the error across the
///   path without damping it, and passes on faster disturbances more than PVC does. With the
///   rate of q̇_r,⊥ in q̈_r (`ptvc_core::tracker::Extensions::transversal_rate`) 0.47 mm.
/// - gen-2-0083-0 was here (the feedback shrunk as a whole in the holds,
///   `ptvc_core::control::scale_feedback_into`: 5.10 → 3.37 mm against PVC's 3.96); with the
///   short hold it is 1.20× PVC's and among the solved cases (see there).
#[test]
fn ptvc_deviates_no_more_than_pvc_on_the_regression_cases() {
    for sc in cases("at-most-pvc") {
        let (ptvc, pvc) = finished_maxima(&sc);
        assert!(ptvc <= pvc, "{}: PTVC max {:.2} mm above PVC's {:.2} mm", sc.name, ptvc * 1e3, pvc * 1e3);
    }
}

/// PTVC's and PVC's maximum deviation (m) on `sc`, once PTVC is asserted to have finished.
fn finished_maxima(sc: &ptvc_host::scenario::Scenario) -> (f64, f64) {
    let runs = batch::run_scenario(sc).unwrap();
    assert!(batch::finished(&runs[0]), "{}: PTVC did not finish", sc.name);
    (runs[0].max_path_error_m, runs[1].max_path_error_m)
}

/// Cartesian paths on which a heavier arm sags behind the start point while it is held to
/// identify the load (gen-2-0036-0 and gen-4-0000-0, planar2). The laws (41)/(42) steer along n
/// and b only, so a sag along the tangent behind f(0) was left to the PD of (36), as in PVC:
/// both reached 7.56 and 2.76 mm, exactly PVC's, during the hold. Behind the start the nearest
/// point of the path is the start point itself, and PTVC now steers that part back as well
/// (`ptvc_core::control::HeldEnd`): 5.81 and 2.13 mm. Asserted: finished, and PTVC's maximum
/// strictly below PVC's (the two laws are equal in the hold without it).
#[test]
fn at_a_held_start_ptvc_steers_back_a_sag_behind_it_on_cartesian_paths() {
    for sc in cases("held-start-cartesian") {
        let (ptvc, pvc) = finished_maxima(&sc);
        assert!(ptvc < pvc, "{}: PTVC max {:.2} mm not below PVC's {:.2} mm", sc.name, ptvc * 1e3, pvc * 1e3);
    }
}

/// s1-circle's file with `from` replaced by `to` is refused, the error naming `key`.
fn refused_naming(from: &str, to: &str, key: &str) {
    let path = format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let bad = text.replace(from, to);
    assert_ne!(bad, text);
    let err = ptvc_host::scenario::Scenario::parse(&bad, "bad.toml").unwrap_err().to_string();
    assert!(err.contains(key), "{err}");
}

/// A hold at the start that is not a duration ≥ 0 is refused with the key's name, not read as
/// "off" (the host maps 0 to off).
#[test]
fn a_negative_hold_at_the_start_is_refused() {
    refused_naming("identify_at_start = 0.0", "identify_at_start = -0.5", "controller.identify_at_start");
}

/// Ending the start's hold early where there is no hold would do nothing: refused, naming the key.
#[test]
fn ending_a_hold_that_is_not_there_is_refused() {
    refused_naming(
        "identify_at_start = 0.0",
        "identify_at_start = 0.0\nstart_when_holding_known = true",
        "controller.start_when_holding_known",
    );
}

/// A negative transversal gain (a scenario's key, or `ptvc bench tracking --k-perp`) is refused
/// with the key's name.
#[test]
fn a_negative_transversal_gain_is_refused() {
    refused_naming("k_perp = 10.0", "k_perp = -5.0", "controller.k_perp");
}

/// A negative or non-finite uncertainty margin of the re-plan is refused with the key's name.
#[test]
fn a_negative_replan_uncertainty_is_refused() {
    refused_naming(
        "replan = false",
        "replan = false\nreplan_uncertainty = -1.0",
        "controller.replan_uncertainty",
    );
}

/// Back-EMF cases whose re-plan stalled short of the end (seeds 1–4 of 2026-12-22: gen-1-0239-0,
/// gen-1-0287-1, gen-3-0271-0 on anthropomorphic3 joint paths, gen-3-0121-1 a Cartesian one,
/// gen-2-0144-1, gen-4-0044-0, gen-4-0070-0 on planar2), so that neither PTVC nor PVC finished:
/// the arm came to rest mid-path and fell away from it (1.8–4.5 m). The re-plan replaces √β in
/// the speed-dependent limits by a tangent, which was always taken at the table's β. For an arm
/// heavier than the model the plan there is far slower, and near rest the tangent overstated
/// the back-EMF loss by loss·√β_table / 2 — more than a joint holding its weight near its limit
/// has left — so the plan came to β = 0 and stayed there, as every new plan was linearised
/// about the same point. The tangent is now taken again at the bound it gives
/// (`ptvc_core::replan`). And gen-2-0257-0 (seed 2), whose arc needs nearly all of joint 2's
/// stall torque to hold the arm: a forward pass that slowed to rest there could not speed up
/// again (its tangent at the backward bound, see `tests/replan.rs`). On de34ab7 PTVC crawled
/// through in 19.5 s and PVC did not finish; with the state-scaled braking alone PTVC stopped
/// at σ = 1.79 m; then both finished in 1.94 s (t*_true 1.63 s). Asserted: both finish within
/// the true limits. With the re-plan's uncertainty margin (see the solved cases) PTVC's maxima
/// are within PVC's on all eight (gen-1-0287-1: 166.9 against 131.0 mm before, now 1.2
/// against 1.4; gen-3-0271-0: 17.3/13.6, now 1.0/1.1), but gen-1-0239-0 got worse for both
/// laws: 17.8/16.1 mm before, 200.7/288.7 now. Its joint 2 holds 38–39.5 of its 40 N m stall
/// torque over a long stretch; the plan crawls through it (0.2 m/s where it went faster) and
/// then asks for more than the heavier arm can brake.
#[test]
fn a_heavier_arm_on_back_emf_limits_is_not_re_planned_to_a_stop() {
    for sc in cases("back-emf-replan") {
        let runs = batch::run_scenario(&sc).unwrap();
        for r in &runs[..2] {
            assert_eq!(r.torque_violations, 0, "{} {}", sc.name, r.controller.label());
            assert!(batch::finished(r), "{}: {} did not finish", sc.name, r.controller.label());
        }
    }
}
