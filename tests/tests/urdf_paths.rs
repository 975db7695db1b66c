//! Cartesian paths on the URDF arms (issue 14): the numerical inverse kinematics of 3D, 4D
//! (pitch) and 6D tasks, the joint path's derivatives, redundancy resolution in the null
//! space, the errors for paths the arm cannot follow, and the s5–s7 scenarios end to end.

use nalgebra::SVector;
use ptvc_core::robot::Robot;
use ptvc_host::arm::{chain, Arm};
use ptvc_host::experiment::{prepare, simulate, Controller, RunOptions, RunSummary};
use ptvc_host::ik::{rotation_vector, Orientation};
use ptvc_host::joint_path::{JointPath, PathSource};
use ptvc_host::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(std::path::Path::new(&path)).unwrap()
}

/// Along the path of a URDF scenario, at points away from the segment junctions: the IK
/// performs the task to rounding, J f′ and J f″ + J̇ f′ are the task's own derivatives, f′
/// and f″ equal differences of f (the null-space part included), and on a redundant arm the
/// null-space part of q − q_posture vanishes (the solution nearest the posture).
fn check_path<const N: usize>(name: &str) {
    let sc = scenario(name);
    let arm = chain::<N>(&sc).unwrap();
    let path = JointPath::from_scenario(&sc, arm).unwrap();
    let PathSource::Cartesian { path: curve, orientation, .. } = &path.source else { panic!("Cartesian") };
    let posture = SVector::<f64, N>::from_iterator(sc.ik.seed.clone().unwrap());
    let length = path.length();
    let mut near = None;
    let mut checked = 0;
    for k in 1..40 {
        let s = length * k as f64 / 40.0;
        let sample = path.sample(s, near.as_ref()).unwrap();
        near = Some(sample.q);
        if curve.junctions().iter().any(|j| (j - s).abs() < 1e-3) {
            continue;
        }
        let target = ptvc_host::ik::target_at(curve, orientation, s);
        let tool = arm.tool_frame(&sample.q).unwrap();
        assert!((tool.position - target.point.p).norm() < 1e-10, "{name} s={s}: the tool point");
        match target.orientation {
            Orientation::Pose { rotation, .. } => {
                let e = rotation_vector(&(rotation * tool.rotation.transpose())).norm();
                assert!(e < 1e-10, "{name} s={s}: the orientation, {e}");
            }
            Orientation::Pitch { axis, sine } => {
                assert!((tool.rotation[(2, axis)] - sine).abs() < 1e-10, "{name} s={s}: the pitch")
            }
            Orientation::Free => {}
        }
        // f′ and f″ against central differences of f itself (h = 1e-4 m: truncation
        // O(h²) f‴ ≈ 1e-8 relative, rounding 1e-12/h² ≈ 1e-4 rad/m² absolute).
        let h = 1e-4;
        let a = path.sample(s - h, Some(&sample.q)).unwrap().q;
        let b = path.sample(s + h, Some(&sample.q)).unwrap().q;
        let fd1 = (b - a) / (2.0 * h);
        let fd2 = (a - sample.q * 2.0 + b) / (h * h);
        let scale = 1.0 + sample.df.amax();
        assert!((sample.df - fd1).amax() < 1e-5 * scale, "{name} s={s}: f′ {} vs {}", sample.df, fd1);
        let scale2 = 1.0 + sample.ddf.amax();
        assert!((sample.ddf - fd2).amax() < 1e-3 * scale2, "{name} s={s}: f″ {} vs {}", sample.ddf, fd2);
        // The task's own derivatives through the Jacobian.
        let j = target.jacobian(&tool);
        let (x1, _) = target.rates();
        let df = nalgebra::DVector::from_column_slice(sample.df.as_slice());
        assert!((&j * &df - x1).amax() < 1e-9, "{name} s={s}: J f′ = x′");
        if target.dimension() < N {
            // Stationary on the self-motion manifold: (I − J⁺J)(q_posture − q) = 0.
            let pinv = j.clone().pseudo_inverse(1e-12).unwrap();
            let p = nalgebra::DMatrix::<f64>::identity(N, N) - &pinv * &j;
            let d = nalgebra::DVector::from_column_slice((posture - sample.q).as_slice());
            assert!((p * d).amax() < 1e-9, "{name} s={s}: the null space is at the posture");
        }
        checked += 1;
    }
    assert!(checked > 30, "{name}: {checked} points checked");
}

#[test]
fn ur5_6d_path_inverse_kinematics_and_derivatives() {
    check_path::<6>("s5-ur5");
}

#[test]
fn panda_6d_path_with_a_redundant_joint() {
    check_path::<7>("s6-panda");
}

#[test]
fn so101_position_and_pitch() {
    check_path::<5>("s7-so101");
}

#[test]
fn a_position_only_path_on_a_six_joint_arm_uses_the_null_space() {
    // s5's path without its orientation law: a 3D task on 6 joints (3 of them redundant).
    let mut sc = scenario("s5-ur5");
    sc.path.orientation = ptvc_host::scenario::OrientationSpec::Free;
    let arm = chain::<6>(&sc).unwrap();
    let path = JointPath::from_scenario(&sc, arm).unwrap();
    let mut near = None;
    for k in 0..=20 {
        let s = path.length() * k as f64 / 20.0;
        let p = path.sample(s, near.as_ref()).unwrap();
        near = Some(p.q);
        assert!((arm.tool_position(&p.q) - p.point.p).norm() < 1e-10);
    }
}

#[test]
fn paths_the_arm_cannot_follow_are_refused_with_where() {
    // Out of reach: the rectangle moved 2 m away.
    let text = std::fs::read_to_string(format!("{}/../scenarios/s5-ur5.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap()
        .replace("start = [0.4, -0.04, 0.35]", "start = [2.4, -0.04, 0.35]")
        .replace("0.303407, ", "2.303407, ")
        .replace("0.496593, ", "2.496593, ")
        .replace("to = [0.4, -0.04, 0.35]", "to = [2.4, -0.04, 0.35]");
    let dir = std::path::PathBuf::from(format!("{}/../scenarios", env!("CARGO_MANIFEST_DIR")));
    let sc = Scenario::parse_in(&text, "far.toml", Some(&dir)).unwrap();
    let err = ptvc_host::pipeline::plan(&sc, chain::<6>(&sc).unwrap(), None).unwrap_err().to_string();
    assert!(err.contains("s = 0.0000") && err.contains("out of reach"), "{err}");
    // A 6D path on a 5-joint arm has no solution either.
    let text = std::fs::read_to_string(format!("{}/../scenarios/s7-so101.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap()
        .replace(
            r#"orientation = { law = "pitch", axis = "z", pitch = -1.0471975511965976 }"#,
            r#"orientation = { law = "constant", rpy = [0.0, 0.0, 0.0] }"#,
        );
    let sc = Scenario::parse_in(&text, "so101-6d.toml", Some(&dir)).unwrap();
    assert!(ptvc_host::pipeline::plan(&sc, chain::<5>(&sc).unwrap(), None).is_err());
    // Scenario mistakes are named.
    let bad = text.replace("seed = [0.0, -0.5, 0.5, 1.0, 0.0]", "seed = [0.0, -0.5]");
    let err = Scenario::parse_in(&bad, "bad.toml", Some(&dir)).unwrap_err().to_string();
    assert!(err.contains("ik.seed needs 5 values"), "{err}");
    let bad = text.replace(r#"tool = "gripper_frame_link""#, r#"tool = "no_such_link""#);
    let err = Scenario::parse_in(&bad, "bad.toml", Some(&dir)).unwrap_err().to_string();
    assert!(err.contains("no link 'no_such_link'"), "{err}");
}

#[test]
fn urdf_limits_become_the_scenarios_defaults() {
    let sc = scenario("s5-ur5");
    assert_eq!(sc.joints(), 6);
    assert_eq!(sc.limits.plan, vec![150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
    assert_eq!(sc.planner.joint_velocity_limit, Some(vec![3.15, 3.15, 3.15, 3.2, 3.2, 3.2]));
    // The true robot: link masses replaced, inertias scaled with them, the payload folded
    // into the last link (its mass, and its weight at the tool when the arm is at rest).
    let model = chain::<6>(&sc).unwrap();
    let truth = ptvc_host::experiment::true_robot(&sc, &model);
    let total = |a: &ptvc_host::arm::ChainArm<6>| a.masses().iter().sum::<f64>();
    assert!((total(&truth) - 1.1 * total(&model) - 1.0).abs() < 1e-3, "{} {}", total(&truth), total(&model));
    let q = SVector::<f64, 6>::from_iterator(sc.ik.seed.clone().unwrap());
    let tool = model.tool_frame(&q).unwrap();
    let heavier = model.with_masses(&model.masses().iter().map(|m| m * 1.1).collect::<Vec<_>>());
    let g_payload = truth.gravity(&q) - heavier.gravity(&q);
    // G of the payload alone: J_pᵀ m g e_z, with J_p the Jacobian of the payload's point 5 cm
    // beyond the tool origin, v_p = v − [r]× ω.
    let r = tool.rotation * nalgebra::Vector3::new(0.0, 0.0, 0.05);
    let j_p =
        tool.jacobian.fixed_rows::<3>(0).into_owned() - r.cross_matrix() * tool.jacobian.fixed_rows::<3>(3);
    let expected = j_p.transpose() * nalgebra::Vector3::new(0.0, 0.0, 9.81);
    assert!((g_payload - expected).amax() < 1e-9, "{g_payload} vs {expected}");
}

fn runs(name: &str) -> [RunSummary; 3] {
    runs_of(&scenario(name))
}

fn runs_of(sc: &Scenario) -> [RunSummary; 3] {
    let name = &sc.name;
    let sc = sc.clone();
    // The three arms' joint counts only (`with_arm!` would build every size into this test).
    let all = |c| -> RunSummary {
        let options = RunOptions::default();
        match sc.joints() {
            5 => simulate(&prepare(&sc, chain::<5>(&sc).unwrap()).unwrap(), c, &options),
            6 => simulate(&prepare(&sc, chain::<6>(&sc).unwrap()).unwrap(), c, &options),
            7 => simulate(&prepare(&sc, chain::<7>(&sc).unwrap()).unwrap(), c, &options),
            n => panic!("{name}: {n} joints"),
        }
        .unwrap()
        .summary
    };
    let r = [all(Controller::Ptvc), all(Controller::Pvc), all(Controller::Tt)];
    print!("{}", ptvc_host::comparison::markdown_table(&r));
    r
}

/// What every run of s5–s7 must do: finish at rest at the end point, stay within the true
/// limits, and measure the orientation where the path fixes it.
fn check_runs(runs: &[RunSummary; 3], orientation: bool) {
    for s in runs {
        assert!(s.finished, "{} {}: finished", s.scenario, s.controller.label());
        assert!(
            s.end_error_m < 2e-3,
            "{} {}: within 2 mm of the end point",
            s.scenario,
            s.controller.label()
        );
        assert_eq!(s.torque_violations, 0, "{} {}", s.scenario, s.controller.label());
        assert_eq!(s.max_orientation_error_deg.is_some(), orientation);
    }
}

/// s5–s7: the paper's claims, RMS ≤ ½ PVC's and the largest deviation below PVC's and
/// trajectory tracking's. s6 meets the first since the held end of the Cartesian laws
/// (`ptvc_core::control::HeldEnd`: its hand runs past the end point along the tangent; 0.56
/// of PVC's before, 0.47 after); s7 since its drives' armature is in the model (0.53 of PVC's
/// without it: the URDF's links alone let the plan cross the 0.25 m circle in 0.18 s, less
/// than the correction's time constant; 0.29 with it, in 0.23 s).
#[test]
fn s5_to_s7_the_papers_claims_hold() {
    for name in ["s5-ur5", "s6-panda", "s7-so101"] {
        let r = runs(name);
        check_runs(&r, true);
        let [ptvc, pvc, tt] = &r;
        assert!(ptvc.rms_path_error_m <= 0.5 * pvc.rms_path_error_m, "{name}: RMS ≤ ½ PVC");
        assert!(
            ptvc.max_path_error_m < pvc.max_path_error_m && ptvc.max_path_error_m < tt.max_path_error_m,
            "{name}"
        );
    }
}

/// The drives' armature (`robot.armature`) is in the model and in the true robot alike: M's
/// diagonal grows by it, nothing else does, and a scenario that gives it where it does not
/// apply, or of the wrong length or sign, is refused by name.
#[test]
fn the_armature_is_on_the_diagonal_of_the_model_and_the_truth() {
    let sc = scenario("s7-so101");
    let armature = sc.robot.armature.clone().expect("s7 gives its drives' armature");
    let bare = Scenario {
        robot: ptvc_host::scenario::RobotSpec { armature: None, ..sc.robot.clone() },
        ..sc.clone()
    };
    let (model, model_bare) = (chain::<5>(&sc).unwrap(), chain::<5>(&bare).unwrap());
    let (truth, truth_bare) = (
        ptvc_host::experiment::true_robot(&sc, &model),
        ptvc_host::experiment::true_robot(&bare, &model_bare),
    );
    let q = SVector::<f64, 5>::from_iterator(sc.ik.seed.clone().unwrap());
    let qd = SVector::<f64, 5>::from_fn(|i, _| 0.5 - 0.2 * i as f64);
    let diag = nalgebra::SMatrix::<f64, 5, 5>::from_diagonal(&SVector::from_iterator(armature));
    for (with, without) in [(&model, &model_bare), (&truth, &truth_bare)] {
        assert!((with.mass_matrix(&q) - without.mass_matrix(&q) - diag).amax() < 1e-15);
        assert!((with.coriolis_matrix(&q, &qd) - without.coriolis_matrix(&q, &qd)).amax() < 1e-15);
        assert!((with.gravity(&q) - without.gravity(&q)).amax() < 1e-15);
    }
    let text = std::fs::read_to_string(format!("{}/../scenarios/s7-so101.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap();
    let line = "armature = [0.028, 0.028, 0.028, 0.028, 0.028]";
    assert!(text.contains(line));
    let base = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios"));
    let refused = |changed: &str| {
        Scenario::parse_in(&text.replace(line, changed), "x.toml", Some(base)).unwrap_err().to_string()
    };
    assert!(refused("armature = [0.028, 0.028]").contains("robot.armature needs 5 values"));
    assert!(
        refused("armature = [0.028, -0.01, 0.028, 0.028, 0.028]").contains("robot.armature[1] must be ≥ 0")
    );
    let s1 = std::fs::read_to_string(format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap();
    let e = Scenario::parse(&s1.replace("gravity = 9.81", "gravity = 9.81\narmature = [0.1, 0.1]"), "s1")
        .unwrap_err()
        .to_string();
    assert!(e.contains("robot.armature is for URDF and DH arms"), "{e}");
}

/// s5–s7 with adaptation of every chain parameter (the chain's N + 3, `SerialChain`'s
/// `Robot::parameters`) and the identification at rest before moving: every run still
/// finishes at rest within 2 mm of the end point, inside the true limits, and PTVC's RMS and
/// largest deviation are below PVC's. (In s7 both peaked at ≈ 10 mm within 3% of each other
/// before the drives' armature was in its model: the SO-ARM101's plan started at
/// σ̈ ≈ 300 m/s², 2 m/s within 6 ms of a 1 kHz loop, and neither law's correction acted in
/// that time.) Where the true arm differs from the URDF in the last link only
/// (s6: the hand 20% heavier), the payload mode learns its mass to 5% and its first moment to
/// 5% of the first moment's scale (issue 16's convergence requirement).
#[test]
fn s5_to_s7_with_adaptation_finish_and_learn_the_hand() {
    use ptvc_host::scenario::AdaptationSpec;
    for name in ["s5-ur5", "s6-panda", "s7-so101"] {
        let mut sc = scenario(name);
        sc.controller.adaptation = AdaptationSpec::Full;
        let r = runs_of(&sc);
        check_runs(&r, true);
        let [ptvc, pvc, _] = &r;
        assert!(ptvc.rms_path_error_m < pvc.rms_path_error_m, "{name}");
        assert!(ptvc.max_path_error_m < pvc.max_path_error_m, "{name}");
        assert!(ptvc.adaptation.is_some(), "{name}: adaptation ran");
    }
    let mut sc = scenario("s6-panda");
    sc.controller.adaptation = AdaptationSpec::Payload;
    let ptvc = &runs_of(&sc)[0];
    let a = ptvc.adaptation.as_ref().unwrap();
    let last = a.last_link.trailing_zeros() as usize;
    println!("last link: estimate {:?}, truth {:?}", &a.estimate[last..], &a.truth[last..]);
    assert!((a.estimate[last] - a.truth[last]).abs() < 0.05 * a.truth[last], "the hand's mass");
    for k in 1..4 {
        let j = last + k;
        assert!((a.estimate[j] - a.truth[j]).abs() < 0.05 * a.scales[j], "the hand's first moment, {k}");
    }
    for j in 0..last {
        assert_eq!(a.estimate[j], a.model[j], "θ_{j} is not the last link's");
    }
}

/// s3's arm given as a standard DH table (kind = "dh", a generic chain, numerical IK from the
/// closed form's start configuration) plans s3's path in the time the closed form plans it.
#[test]
fn a_dh_table_plans_what_the_closed_form_plans() {
    let s3 = scenario("s3-3d-arcs");
    let arm = ptvc_host::arm::anthropomorphic3(&s3.robot).unwrap();
    let closed = ptvc_host::pipeline::plan(&s3, arm, None).unwrap();
    let q0 = closed.samples[0].q;
    let text =
        std::fs::read_to_string(format!("{}/../scenarios/s3-3d-arcs.toml", env!("CARGO_MANIFEST_DIR")))
            .unwrap();
    let robot = text[text.find("[robot]").unwrap()..text.find("[true_robot]").unwrap()].to_string();
    let dh = r#"[robot]
kind = "dh"
gravity = 9.81
convention = "standard"
dh = [
  { a = 0.0, alpha = 1.5707963267948966, d = 0.0, mass = 0.0, inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0] },
  { a = 2.0, alpha = 0.0, d = 0.0, mass = 1.0, com = [-1.0, 0.0, 0.0], inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0] },
  { a = 2.0, alpha = 0.0, d = 0.0, mass = 1.0, com = [-1.0, 0.0, 0.0], inertia = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0] },
]

"#;
    let ik = format!("[ik]\nseed = [{}, {}, {}]\n", q0[0], q0[1], q0[2]);
    let text = text.replace(&robot, dh);
    let ik_start = text.find("[ik]").unwrap();
    let ik_end = ik_start + text[ik_start..].find("[path]").unwrap();
    let text = format!("{}{ik}\n{}", &text[..ik_start], &text[ik_end..]);
    let sc = Scenario::parse(&text, "s3-dh.toml").unwrap();
    assert_eq!(sc.joints(), 3);
    let generic = ptvc_host::pipeline::plan(&sc, chain::<3>(&sc).unwrap(), None).unwrap();
    let (a, b) = (closed.plan.time, generic.plan.time);
    assert!((a - b).abs() < 1e-6 * a, "closed form {a} s, DH chain {b} s");
    for (x, y) in closed.samples.iter().zip(&generic.samples) {
        assert!((x.q - y.q).amax() < 1e-9, "the same joint path at s = {}", x.s);
    }
}
