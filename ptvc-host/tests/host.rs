//! Path geometry, inverse kinematics, scenario files and the table writer.

use nalgebra::{Vector2, Vector3};
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};
use ptvc_core::table::Table;
use ptvc_host::arm::{anthropomorphic3_ik, joint_derivatives, planar2, planar2_ik};
use ptvc_host::geometry::CartesianPath;
use ptvc_host::pipeline;
use ptvc_host::scenario::{Elbow, IkConfig, PathSpec, Scenario, SegmentSpec, Shoulder};

fn scenario(name: &str) -> Scenario {
    Scenario::load(std::path::Path::new(&format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))))
        .unwrap()
}

fn arc(center: Option<[f64; 3]>, radius: Option<f64>, axis: [f64; 3], sweep: f64) -> SegmentSpec {
    SegmentSpec::Arc { from: None, center, radius, axis, sweep_deg: sweep }
}

#[test]
fn arcs_and_lines_have_analytic_natural_coordinates() {
    let spec = PathSpec {
        start: Some([0.5, 0.5, 0.0]),
        start_tangent: Some([1.0, 0.0, 0.0]),
        segments: vec![
            arc(Some([0.5, 1.5, 0.0]), None, [0.0, 0.0, 1.0], 90.0),
            SegmentSpec::Line { from: None, to: None, length: Some(2.0) },
        ],
        ..Default::default()
    };
    let path = CartesianPath::from_spec(&spec).unwrap();
    assert!((path.length() - (std::f64::consts::FRAC_PI_2 + 2.0)).abs() < 1e-12);
    assert_eq!(path.junctions().len(), 1);
    let p = path.at(0.3);
    assert!(((p.p - Vector3::new(0.5, 1.5, 0.0)).norm() - 1.0).abs() < 1e-12, "on the circle");
    let center = p.frame.center_of_curvature(&p.p).unwrap();
    assert!((center - Vector3::new(0.5, 1.5, 0.0)).norm() < 1e-12, "x_o = p + n/κ is the center");
    assert!((p.frame.binormal - Vector3::z()).norm() < 1e-12);
    // p′ = π, p″ = κ n, by finite differences.
    let h = 1e-5;
    let d1 = (path.at(0.3 + h).p - path.at(0.3 - h).p) / (2.0 * h);
    let d2 = (path.at(0.3 + h).p - 2.0 * p.p + path.at(0.3 - h).p) / (h * h);
    assert!((d1 - p.d1).norm() < 1e-8 && (d2 - p.d2).norm() < 1e-4);
    let line = path.at(2.5);
    assert_eq!(line.frame.curvature, 0.0);
    assert!((line.frame.binormal - Vector3::z()).norm() < 1e-12, "planar line: b = z");
    assert!((path.distance(&Vector3::new(0.5, 0.4, 0.0)) - 0.1).abs() < 1e-12);
    assert!((path.distance(&Vector3::new(0.5, 1.5, 0.3)) - (1.0f64 + 0.09).sqrt()).abs() < 1e-12);
}

#[test]
fn corners_and_gaps_are_refused_with_the_junction() {
    let corner = PathSpec {
        start: Some([0.0, 0.0, 0.0]),
        start_tangent: None,
        segments: vec![
            SegmentSpec::Line { from: None, to: Some([1.0, 0.0, 0.0]), length: None },
            SegmentSpec::Line { from: None, to: Some([1.0, 1.0, 0.0]), length: None },
        ],
        ..Default::default()
    };
    let e = CartesianPath::from_spec(&corner).unwrap_err().to_string();
    assert!(e.contains("junction 1") && e.contains("90.000°"), "{e}");
    let gap = PathSpec {
        start: Some([0.0, 0.0, 0.0]),
        start_tangent: None,
        segments: vec![
            SegmentSpec::Line { from: None, to: Some([1.0, 0.0, 0.0]), length: None },
            SegmentSpec::Line { from: Some([1.0, 0.1, 0.0]), to: Some([2.0, 0.1, 0.0]), length: None },
        ],
        ..Default::default()
    };
    let e = CartesianPath::from_spec(&gap).unwrap_err().to_string();
    assert!(e.contains("segments[1]") && e.contains("position gap of 1.000e-1 m"), "{e}");
    let degenerate = PathSpec {
        start: Some([0.0; 3]),
        start_tangent: None,
        segments: vec![SegmentSpec::Line { from: None, to: Some([0.0; 3]), length: None }],
        ..Default::default()
    };
    assert!(CartesianPath::from_spec(&degenerate).unwrap_err().to_string().contains("zero-length"));
}

#[test]
fn inverse_kinematics_inverts_forward_kinematics_on_every_branch() {
    let planar = Planar2::<f64>::paper();
    for elbow in [Elbow::Positive, Elbow::Negative] {
        let ik = IkConfig { elbow, shoulder: Shoulder::Front, ..IkConfig::default() };
        for p in [Vector3::new(0.5, 0.5, 0.0), Vector3::new(-1.2, 2.9, 0.0), Vector3::new(3.0, -1.0, 0.0)] {
            let q = planar2_ik(&planar, &p, &ik).unwrap();
            assert!((planar.tool_position(&q) - p).norm() < 1e-12);
            assert_eq!(q[1] >= 0.0, elbow == Elbow::Positive);
        }
        assert!(planar2_ik(&planar, &Vector3::new(4.1, 0.0, 0.0), &ik).is_none(), "out of reach");
    }
    let spatial = Anthropomorphic3::<f64>::paper();
    for shoulder in [Shoulder::Front, Shoulder::Back] {
        for elbow in [Elbow::Positive, Elbow::Negative] {
            let ik = IkConfig { elbow, shoulder, ..IkConfig::default() };
            let p = Vector3::new(1.0, 0.4, 1.5);
            let q = anthropomorphic3_ik(&spatial, &p, &ik).unwrap();
            assert!((spatial.tool_position(&q) - p).norm() < 1e-12, "{shoulder:?} {elbow:?}");
        }
    }
    assert!(
        anthropomorphic3_ik(&spatial, &Vector3::new(0.0, 0.0, 1.0), &IkConfig::default()).is_none(),
        "shoulder axis"
    );
    // f′ = J⁺p′ and f″ = J⁺(p″ − J̇f′) reproduce p′ and p″ through the chain rule.
    let q = Vector2::new(0.4, 1.3);
    let (d1, d2) = (Vector3::new(0.6, 0.8, 0.0), Vector3::new(-0.8, 0.6, 0.0) * 2.0);
    let (df, ddf) = joint_derivatives(&planar, &q, &d1, &d2).unwrap();
    let h = 1e-5;
    let p = |t: f64| planar.tool_position(&(q + df * t + ddf * (t * t / 2.0)));
    assert!(((p(h) - p(-h)) / (2.0 * h) - d1).norm() < 1e-8);
    assert!(((p(h) - 2.0 * p(0.0) + p(-h)) / (h * h) - d2).norm() < 1e-3);
}

#[test]
fn the_core_accepts_the_tables_the_host_writes() {
    let sc = scenario("s1-circle");
    let arm = planar2(&sc.robot).unwrap();
    let planned = pipeline::plan(&sc, arm, Some(200)).unwrap();
    let bytes = planned.table::<f32>(arm.fingerprint()).unwrap();
    let table = Table::<f32, 2>::from_bytes(&bytes).unwrap();
    assert_eq!(table.rows(), planned.samples.len());
    for (k, sample) in planned.samples.iter().enumerate() {
        let row = table.row(k).unwrap();
        assert!((row.f.cast::<f64>() - sample.q).amax() < 1e-6);
        assert!((f64::from(row.b) - planned.plan.b[k]).abs() < 1e-5 * (1.0 + planned.plan.b[k]));
    }
    let bytes = planned.table::<f64>(arm.fingerprint()).unwrap();
    let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
    assert_eq!(table.fingerprint(), arm.fingerprint());
    assert!((table.path_length() - 2.0 * std::f64::consts::PI).abs() < 1e-12);
}

#[test]
fn scenario_errors_name_the_file_and_line() {
    let text = std::fs::read_to_string(format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap();
    let unknown = text.replace("[planner]\n", "[planner]\ngird = 10\n");
    let e = Scenario::parse(&unknown, "x.toml").unwrap_err().to_string();
    assert!(e.starts_with("x.toml:") && e.contains("unknown field `gird`"), "{e}");
    let line: usize = e.split(':').nth(1).unwrap().parse().unwrap();
    assert_eq!(unknown.lines().nth(line - 1).unwrap(), "gird = 10");
    let nan = text.replace("plan = [40.0, 40.0]", "plan = [40.0, nan]");
    assert!(Scenario::parse(&nan, "x.toml")
        .unwrap_err()
        .to_string()
        .contains("limits.plan[1] is not a finite number"));
    let short = text.replace("plan = [40.0, 40.0]", "plan = [40.0]");
    assert!(Scenario::parse(&short, "x.toml")
        .unwrap_err()
        .to_string()
        .contains("limits.plan needs 2 values"));
}

#[test]
fn a_file_without_k_perp_gets_the_papers_gain_for_its_robot() {
    // The paper's K_⊥: 10 for the planar arm (s1, s2), 50 for motion in 3D (s3).
    let read = |name: &str| {
        std::fs::read_to_string(format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
    };
    let planar = read("s1-circle");
    let spatial = read("s3-3d-arcs");
    assert!(planar.contains("k_perp = 10.0\n") && spatial.contains("k_perp = 50.0\n"));
    let k = |text: &str| Scenario::parse(text, "x.toml").unwrap().controller.k_perp;
    assert_eq!(k(&planar.replace("k_perp = 10.0\n", "")), 10.0);
    assert_eq!(k(&spatial.replace("k_perp = 50.0\n", "")), 50.0);
    // A file's own value stands, whatever the robot.
    assert_eq!(k(&planar.replace("k_perp = 10.0\n", "k_perp = 50.0\n")), 50.0);
    assert_eq!(k(&spatial.replace("k_perp = 50.0\n", "k_perp = 10.0\n")), 10.0);
}

#[test]
fn infeasible_and_unreachable_paths_say_where() {
    let text = std::fs::read_to_string(format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap();
    let weak = Scenario::parse(&text.replace("plan = [40.0, 40.0]", "plan = [10.0, 10.0]"), "weak").unwrap();
    let e = pipeline::plan(&weak, planar2(&weak.robot).unwrap(), Some(100)).unwrap_err().to_string();
    assert!(
        e.contains("needs") && e.contains("N m on joint 1 at s = 0.000000 m to hold the path at rest"),
        "{e}"
    );
    let far = Scenario::parse(
        &text
            .replace("center = [0.5, 1.5, 0.0]", "center = [0.5, 4.5, 0.0]")
            .replace("start = [0.5, 0.5, 0.0]", "start = [0.5, 3.5, 0.0]"),
        "far",
    )
    .unwrap();
    let e = pipeline::plan(&far, planar2(&far.robot).unwrap(), Some(100)).unwrap_err().to_string();
    assert!(e.contains("at s = ") && e.contains("is out of reach"), "{e}");
}

#[test]
fn joint_waypoints_make_a_c2_spline_through_them() {
    use ptvc_host::joint_path::JointCurve;
    let w: Vec<nalgebra::Vector2<f64>> =
        [[0.2, 1.6], [0.6, 1.2], [1.1, 1.0], [1.5, 1.3]].iter().map(|q| Vector2::new(q[0], q[1])).collect();
    let c = JointCurve::through_waypoints(&w).unwrap();
    let mut s = 0.0;
    for (i, q) in w.iter().enumerate() {
        if i > 0 {
            s += (w[i] - w[i - 1]).norm();
        }
        assert!((c.at(s).0 - q).amax() < 1e-12, "through waypoint {i}");
        // C²: f″ is continuous across the knot.
        let (h, eps) = (1e-6, 1e-9);
        if i > 0 && i < w.len() - 1 {
            assert!((c.at(s - h).2 - c.at(s + h).2).amax() < 1e-4, "f″ continuous at knot {i}");
            assert!(((c.at(s + eps).0 - c.at(s - eps).0) / (2.0 * eps) - c.at(s).1).amax() < 1e-5);
        }
    }
    assert!(c.at(0.0).2.amax() < 1e-12 && c.at(c.length()).2.amax() < 1e-12, "natural ends");
    let dup = [Vector2::new(0.1, 0.2), Vector2::new(0.1, 0.2)];
    assert!(JointCurve::through_waypoints(&dup).unwrap_err().to_string().contains("coincide"));
}

#[test]
fn a_joint_csv_of_s1_plans_like_s1() {
    // Hand s1's own joint path over as a CSV of s, q, q′, q″ (a toppra-style export).
    let sc = scenario("s1-circle");
    let arm = planar2(&sc.robot).unwrap();
    let planned = pipeline::plan(&sc, arm, Some(400)).unwrap();
    let dir = std::env::temp_dir().join(format!("ptvc-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut csv = String::from("s,q1,q2,dq1,dq2,ddq1,ddq2\n");
    for p in &planned.samples {
        csv += &format!("{},{},{},{},{},{},{}\n", p.s, p.q[0], p.q[1], p.df[0], p.df[1], p.ddf[0], p.ddf[1]);
    }
    std::fs::write(dir.join("s1-joints.csv"), csv).unwrap();
    let text = std::fs::read_to_string(format!("{}/../scenarios/s1-circle.toml", env!("CARGO_MANIFEST_DIR")))
        .unwrap();
    let start = text.find("[path]").unwrap();
    let end = text.find("[planner]").unwrap();
    let joint = format!("{}[path]\njoint_csv = \"s1-joints.csv\"\n\n{}", &text[..start], &text[end..]);
    std::fs::write(dir.join("s1-joints.toml"), joint).unwrap();
    let js = Scenario::load(&dir.join("s1-joints.toml")).unwrap();
    let from_csv = pipeline::plan(&js, arm, Some(400)).unwrap();
    let gap = (from_csv.plan.time - planned.plan.time).abs() / planned.plan.time;
    assert!(gap < 1e-3, "CSV path T {} vs Cartesian T {}", from_csv.plan.time, planned.plan.time);
    // Its frames come from p′ = J f′, p″ = J f″ + J̇ f′: the center of curvature is the circle's.
    let p = from_csv.path.sample(1.0, None).unwrap().point;
    let center = p.frame.center_of_curvature(&p.p).unwrap();
    assert!((center - Vector3::new(0.5, 1.5, 0.0)).norm() < 1e-4, "{center}");
    // A malformed CSV is refused with its line.
    std::fs::write(dir.join("s1-joints.csv"), "s,q1,q2\n0,1,2\n").unwrap();
    let e = pipeline::plan(&Scenario::load(&dir.join("s1-joints.toml")).unwrap(), arm, Some(10))
        .unwrap_err()
        .to_string();
    assert!(e.contains("s1-joints.csv:2: needs 7 columns"), "{e}");
}

#[test]
fn line_corners_can_be_rounded_by_a_blend() {
    let square = |blend| PathSpec {
        start: Some([0.0, 0.0, 0.0]),
        segments: vec![
            SegmentSpec::Line { from: None, to: Some([1.0, 0.0, 0.0]), length: None },
            SegmentSpec::Line { from: None, to: Some([1.0, 1.0, 0.0]), length: None },
            SegmentSpec::Line { from: None, to: Some([0.0, 1.0, 0.0]), length: None },
        ],
        blend_radius: blend,
        ..Default::default()
    };
    assert!(CartesianPath::from_spec(&square(None)).is_err());
    let path = CartesianPath::from_spec(&square(Some(0.2))).unwrap();
    // Three lines shortened by R·tan(45°) = 0.2 at each corner, two quarter circles added.
    let expected = 3.0 - 4.0 * 0.2 + 2.0 * std::f64::consts::FRAC_PI_2 * 0.2;
    assert!((path.length() - expected).abs() < 1e-12, "{} vs {expected}", path.length());
    assert_eq!(path.segments().len(), 5);
    assert!(
        (path.at(path.length()).p - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-12,
        "ends at the last point"
    );
    let mid_arc = path.at(0.8 + 0.05 * std::f64::consts::PI);
    assert!((mid_arc.frame.curvature - 5.0).abs() < 1e-12);
    assert!(
        (mid_arc.frame.center_of_curvature(&mid_arc.p).unwrap() - Vector3::new(0.8, 0.2, 0.0)).norm() < 1e-12
    );
    let e = CartesianPath::from_spec(&square(Some(0.6))).unwrap_err().to_string();
    assert!(e.contains("needs 0.6000 m of both lines"), "{e}");
}

#[test]
fn deviation_aware_planning_caps_the_junctions_and_costs_time() {
    let mut sc = scenario("s2-arcs-line");
    let arm = planar2(&sc.robot).unwrap();
    let path = ptvc_host::joint_path::JointPath::from_scenario(&sc, arm).unwrap();
    let grid = ptvc_host::joint_path::grid_with_junctions(path.length(), 200, path.junctions());
    let samples = path.sample_grid(&grid).unwrap();
    let none = pipeline::deviation_caps(&sc, &path, &samples).unwrap();
    assert!(none.iter().all(|c| c.is_infinite()), "no bound, no caps");
    sc.planner.deviation_bound = Some(0.01);
    let caps = pipeline::deviation_caps(&sc, &path, &samples).unwrap();
    // Arcs and lines: R′ = 0 inside every segment, so only the two junctions are capped.
    let capped: Vec<usize> = (0..caps.len()).filter(|&k| caps[k].is_finite()).collect();
    assert_eq!(capped.len(), 2, "capped points {capped:?}");
    for &k in &capped {
        assert!(path.junctions().iter().any(|&j| (samples[k].s - j).abs() < 1e-9));
        // Arc (κ = 1/0.8) to line: |Δ(κn)| = 1.25 1/m, b ≤ δ ω0² / (ε |Δ|).
        let expected = 0.01 * 64.0 / (0.25 * 1.25);
        assert!((caps[k] - expected).abs() < 1e-3 * expected, "cap {} against {expected}", caps[k]);
    }
    // The caps hold in the plan, and the tighter the bound, the longer the plan.
    let mut last = pipeline::plan(
        &{
            sc.planner.deviation_bound = None;
            sc.clone()
        },
        arm,
        Some(200),
    )
    .unwrap()
    .plan
    .time;
    for bound in [0.05, 0.01, 0.002] {
        sc.planner.deviation_bound = Some(bound);
        let planned = pipeline::plan(&sc, arm, Some(200)).unwrap();
        let caps = pipeline::deviation_caps(&sc, &planned.path, &planned.samples).unwrap();
        for (k, b) in planned.plan.b.iter().enumerate() {
            assert!(
                *b <= caps[k] * (1.0 + 1e-6) + 1e-9,
                "b = {b} over its cap {} at s = {}",
                caps[k],
                planned.plan.s[k]
            );
        }
        assert!(planned.plan.time > last, "δmax {bound}: T {} not above {last}", planned.plan.time);
        last = planned.plan.time;
    }
    sc.planner.deviation_bound = Some(-1.0);
    assert!(pipeline::deviation_caps(&sc, &path, &samples).is_err(), "a negative bound is refused");
}

#[test]
fn a_path_near_the_stretched_singularity_plans_and_one_through_it_is_refused_with_its_s() {
    // The planar arm (2 m + 2 m) along a vertical line at x = 3.98 m: at its middle the elbow
    // is at 0.14 rad from stretched, where |J⁻¹| is large but finite.
    let mut sc = scenario("s1-circle");
    let line = |x: f64| PathSpec {
        start: Some([x, -0.3, 0.0]),
        start_tangent: None,
        segments: vec![SegmentSpec::Line { from: None, to: Some([x, 0.3, 0.0]), length: None }],
        ..Default::default()
    };
    sc.path = line(3.98);
    let planned = pipeline::plan(&sc, planar2(&sc.robot).unwrap(), Some(200)).unwrap();
    assert!(planned.plan.time.is_finite() && planned.plan.time > 0.0);
    let q2_min = planned.samples.iter().map(|p| p.q[1].abs()).fold(f64::INFINITY, f64::min);
    assert!(q2_min < 0.15, "the path passes near the singularity: min |q2| = {q2_min}");
    // Touching the workspace boundary at s = 0.3 m: the elbow is stretched there.
    sc.path = line(4.0);
    let e = pipeline::plan(&sc, planar2(&sc.robot).unwrap(), Some(200)).unwrap_err().to_string();
    assert!(e.contains("s = "), "the error names where: {e}");
}
