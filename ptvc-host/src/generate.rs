//! Generated tracking scenarios: paths nobody tuned the controller for, with model errors and
//! limit laws drawn at random from a seed, for the batch benchmark ([`crate::batch`]).
//!
//! A scenario is one of the paper's two robots (the paper's parameters as the model) with
//! - a path: a random tangent-continuous chain of lines and arcs (planar for planar2, in 3D
//!   for anthropomorphic3), its line–line corners blended, kept inside the reachable
//!   workspace with a margin from the singularities (`WORKSPACE_MARGIN`); or random joint-space
//!   waypoints through a natural spline;
//! - a true robot: every link mass × U(0.7, 1.5), every CoM × U(0.9, 1.1), every inertia ×
//!   U(0.8, 1.25), and with probability ½ an unmodelled payload at the tool of U(0, 50)% of the
//!   last link's mass;
//! - true actuator limits: constant (the planning limits), or back-EMF with a loss of
//!   U(10, 30)% of the stall torque at the nominal plan's peak joint speed.
//!
//! The ranges are the issue's; nothing here is chosen by how a controller fares on it. Every
//! scenario is a [`Scenario`] and can be written as a TOML file and run on its own.
//!
//! With [`Arms::Urdf`] the robot is instead one of the three URDF arms of `tests/golden/urdf`
//! (UR5, Panda, SO-ARM101; their URDFs are the model, fingers and gripper locked at 0, the
//! SO-ARM101 with its servos' reflected inertia, as s7 has it) with
//! - a path: random joint-space waypoints inside the URDF's joint limits, or a random chain of
//!   lines and arcs from the tool's point at a random configuration, scaled to the arm, the
//!   tool's orientation held constant where the arm has the six joints for it (UR5, Panda)
//!   and free on the 5-joint SO-ARM101; a path the inverse kinematics cannot follow within
//!   the joint limits is drawn again;
//! - a true robot: every link mass × U(0.7, 1.5) (the inertia with it: the same shape) and
//!   with probability ½ an unmodelled point payload of U(0, 50)% of the last link's mass at
//!   the tool frame's origin (the URDF description of a true arm has no CoM or inertia of its
//!   own to perturb);
//! - true actuator limits from the URDF's efforts, constant or back-EMF as above.

use crate::scenario::{
    paper_k_perp, ControllerSpec, LimitLaw, LinkSpec, PathSpec, PlannerSpec, RobotKind, RobotSpec, Scenario,
    SegmentSpec, TrueRobot,
};
use crate::{with_arm, Error, Result};
use nalgebra::Vector3;
use ptvc_core::robot::Robot;
use std::path::PathBuf;

/// Distance kept from the singular configurations (m): from the workspace's inner and outer
/// boundaries of the planar arm and from the shoulder and the vertical axis of the
/// anthropomorphic one.
pub const WORKSPACE_MARGIN: f64 = 0.5;

/// A small deterministic generator (SplitMix64), so that a seed gives the same scenarios on
/// every machine.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform(0.0, 1.0) < p
    }

    /// Uniform in 0..n.
    pub fn below(&mut self, n: usize) -> usize {
        (self.uniform(0.0, n as f64) as usize).min(n - 1)
    }
}

/// Which robots a generated batch draws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Arms {
    /// The paper's planar and anthropomorphic arms, the paper's parameters as the model.
    #[default]
    Paper,
    /// The URDF arms of `tests/golden/urdf`: UR5 (6 joints), Panda (7), SO-ARM101 (5).
    Urdf,
}

/// What kind of path a generated scenario has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PathKind {
    /// Lines and arcs in Cartesian space.
    Cartesian,
    /// Joint-space waypoints.
    Joint,
}

/// The paper's links of a robot kind (the nominal model of every generated scenario).
fn paper_robot(kind: RobotKind) -> RobotSpec {
    let link = |length: f64, mass: f64, com: f64, inertia: Vec<f64>| LinkSpec { length, mass, com, inertia };
    let links = match kind {
        RobotKind::Planar2 => vec![link(2.0, 1.0, 1.0, vec![1.0]), link(2.0, 1.0, 1.0, vec![1.0])],
        RobotKind::Anthropomorphic3 => vec![
            link(0.0, 0.0, 0.0, vec![1.0; 3]),
            link(2.0, 1.0, 1.0, vec![1.0; 3]),
            link(2.0, 1.0, 1.0, vec![1.0; 3]),
        ],
        RobotKind::Urdf | RobotKind::Dh => unreachable!("the generator draws the paper's two robots"),
    };
    RobotSpec::with_links(kind, 9.81, links)
}

/// The true links: masses, CoMs and inertias perturbed, and perhaps a payload at the tool
/// (a point mass at the end of the last link, folded into its mass, CoM and inertia).
fn true_links(model: &RobotSpec, rng: &mut Rng) -> (Vec<LinkSpec>, f64) {
    let mut links: Vec<LinkSpec> = model
        .links
        .iter()
        .map(|l| LinkSpec {
            length: l.length,
            mass: l.mass * rng.uniform(0.7, 1.5),
            com: l.com * rng.uniform(0.9, 1.1),
            inertia: l.inertia.iter().map(|i| i * rng.uniform(0.8, 1.25)).collect(),
        })
        .collect();
    let payload = if rng.chance(0.5) { rng.uniform(0.0, 0.5) } else { 0.0 };
    if let Some(last) = links.last_mut() {
        let mp = payload * last.mass;
        let total = last.mass + mp;
        let com = (last.mass * last.com + mp * last.length) / total;
        // Parallel axes to the new CoM, for the axes perpendicular to the link (all of them for
        // the planar arm's one inertia; y and z in the DH frame of the anthropomorphic arm).
        let shift = last.mass * (last.com - com).powi(2) + mp * (last.length - com).powi(2);
        let n = last.inertia.len();
        for (axis, i) in last.inertia.iter_mut().enumerate() {
            if n == 1 || axis > 0 {
                *i += shift;
            }
        }
        last.mass = total;
        last.com = com;
    }
    (links, payload)
}

/// A random unit vector (in the x–y plane if `planar`), drawn in a shell of the unit cube so
/// that none is near zero before it is normalised.
fn random_unit(rng: &mut Rng, planar: bool) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            if planar { 0.0 } else { rng.uniform(-1.0, 1.0) },
        );
        if v.norm() > 0.2 && v.norm() <= 1.0 {
            return v.normalize();
        }
    }
}

/// An arc of `radius` about `axis` through `sweep_deg`, continuing the path's tangent (its
/// centre and start follow from the previous segment).
fn tangential_arc(radius: f64, axis: &Vector3<f64>, sweep_deg: f64) -> SegmentSpec {
    SegmentSpec::Arc {
        from: None,
        center: None,
        radius: Some(radius),
        axis: [axis.x, axis.y, axis.z],
        sweep_deg,
    }
}

/// A random tangent-continuous Cartesian path inside the workspace of `kind`, or `None` if
/// the draw left it (the caller draws again).
fn cartesian_path(kind: RobotKind, rng: &mut Rng) -> Option<PathSpec> {
    let planar = kind == RobotKind::Planar2;
    let inside = |p: &Vector3<f64>| {
        if planar {
            let r = p.xy().norm();
            r > WORKSPACE_MARGIN && r < 4.0 - WORKSPACE_MARGIN && p.z.abs() < 1e-12
        } else {
            let r = p.norm();
            p.xy().norm() > WORKSPACE_MARGIN && r > WORKSPACE_MARGIN && r < 4.0 - WORKSPACE_MARGIN
        }
    };
    let start = if planar {
        let (r, th) = (rng.uniform(1.0, 3.0), rng.uniform(-std::f64::consts::PI, std::f64::consts::PI));
        Vector3::new(r * th.cos(), r * th.sin(), 0.0)
    } else {
        let (r, th, el) = (rng.uniform(1.5, 3.0), rng.uniform(-2.5, 2.5), rng.uniform(-0.6, 0.8));
        Vector3::new(r * el.cos() * th.cos(), r * el.cos() * th.sin(), r * el.sin())
    };
    let mut tangent = random_unit(rng, planar);
    let tangent0 = tangent;
    let mut p = start;
    let mut segments = Vec::new();
    let pieces = 2 + rng.below(3);
    let mut previous_line = false;
    for _ in 0..pieces {
        let choice = rng.uniform(0.0, 1.0);
        if choice < 0.35 {
            // A line along the tangent.
            let length = rng.uniform(0.3, 1.2);
            let end = p + tangent * length;
            for k in 0..=10 {
                if !inside(&(p + tangent * (length * k as f64 / 10.0))) {
                    return None;
                }
            }
            segments.push(SegmentSpec::Line { from: None, to: None, length: Some(length) });
            p = end;
            previous_line = true;
        } else if choice < 0.5 && previous_line {
            // A corner: a line in a new direction, the corner blended.
            let turn = rng.uniform(0.35, 1.2) * if rng.chance(0.5) { 1.0 } else { -1.0 };
            let normal =
                if planar { Vector3::z() } else { tangent.cross(&random_unit(rng, planar)).normalize() };
            let direction =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(normal), turn) * tangent;
            let length = rng.uniform(0.5, 1.2);
            let end = p + direction * length;
            for k in 0..=10 {
                if !inside(&(p + direction * (length * k as f64 / 10.0))) {
                    return None;
                }
            }
            segments.push(SegmentSpec::Line { from: None, to: Some([end.x, end.y, end.z]), length: None });
            tangent = direction;
            p = end;
            previous_line = true;
        } else {
            // A tangential arc about an axis ⟂ the tangent.
            let radius = rng.uniform(0.3, 1.0);
            let sweep = rng.uniform(45.0, 200.0);
            let axis = if planar {
                Vector3::z() * if rng.chance(0.5) { 1.0 } else { -1.0 }
            } else {
                let a = random_unit(rng, planar);
                let a = a - tangent * a.dot(&tangent);
                if a.norm() < 0.2 {
                    return None;
                }
                a.normalize()
            };
            let center = p + axis.cross(&tangent) * radius;
            let u = (p - center) / radius;
            let w = axis.cross(&u);
            for k in 0..=20 {
                let phi = sweep.to_radians() * k as f64 / 20.0;
                if !inside(&(center + (u * phi.cos() + w * phi.sin()) * radius)) {
                    return None;
                }
            }
            let phi = sweep.to_radians();
            p = center + (u * phi.cos() + w * phi.sin()) * radius;
            tangent = -u * phi.sin() + w * phi.cos();
            segments.push(tangential_arc(radius, &axis, sweep));
            previous_line = false;
        }
    }
    Some(PathSpec {
        start: Some([start.x, start.y, start.z]),
        start_tangent: Some([tangent0.x, tangent0.y, tangent0.z]),
        segments,
        blend_radius: Some(0.15),
        ..PathSpec::default()
    })
}

/// Random joint-space waypoints of `kind` away from its singular configurations.
fn joint_path(kind: RobotKind, rng: &mut Rng) -> PathSpec {
    let n = 3 + rng.below(3);
    let elbow = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let waypoints = (0..n)
        .map(|_| match kind {
            RobotKind::Planar2 => vec![rng.uniform(-2.5, 2.5), elbow * rng.uniform(0.5, 2.6)],
            RobotKind::Anthropomorphic3 => {
                vec![rng.uniform(-2.5, 2.5), rng.uniform(-1.0, 1.2), elbow * rng.uniform(0.5, 2.6)]
            }
            RobotKind::Urdf | RobotKind::Dh => unreachable!("the generator draws the paper's two robots"),
        })
        .collect();
    PathSpec { joint_waypoints: Some(waypoints), ..PathSpec::default() }
}

/// Draws until a Cartesian path stays inside the workspace.
fn draw_cartesian(kind: RobotKind, rng: &mut Rng) -> PathSpec {
    loop {
        if let Some(p) = cartesian_path(kind, rng) {
            return p;
        }
    }
}

/// The generator of the `index`-th scenario of `seed`, its `attempt`-th draw.
fn draw_rng(seed: u64, index: usize, attempt: u64) -> Rng {
    Rng::new(
        seed.wrapping_mul(1_000_003)
            .wrapping_add(index as u64)
            .wrapping_add(attempt.wrapping_mul(0x1_0000_0001)),
    )
}

/// The `index`-th scenario of `seed` (its `attempt`-th draw) on the robots of `arms`.
pub fn scenario_of(arms: Arms, seed: u64, index: usize, attempt: u64) -> Result<Scenario> {
    match arms {
        Arms::Paper => scenario(seed, index, attempt),
        Arms::Urdf => urdf_scenario(seed, index, attempt),
    }
}

/// The `index`-th scenario of `seed` (its `attempt`-th draw): robot kind and path kind
/// alternate so that a batch covers all four combinations evenly.
pub fn scenario(seed: u64, index: usize, attempt: u64) -> Result<Scenario> {
    let mut rng = draw_rng(seed, index, attempt);
    let kind = if index.is_multiple_of(2) { RobotKind::Planar2 } else { RobotKind::Anthropomorphic3 };
    let path_kind = if (index / 2).is_multiple_of(2) { PathKind::Cartesian } else { PathKind::Joint };
    let robot = paper_robot(kind);
    let joints = robot.links.len();
    let (links, payload) = true_links(&robot, &mut rng);
    let path = match path_kind {
        PathKind::Cartesian => draw_cartesian(kind, &mut rng),
        PathKind::Joint => joint_path(kind, &mut rng),
    };
    let back_emf = rng.chance(0.5);
    let loss = rng.uniform(0.1, 0.3);
    let plan = vec![40.0; joints];
    let mut sc = Scenario {
        name: format!("gen-{seed}-{index:04}-{attempt}"),
        description: format!(
            "generated: {kind:?}, {path_kind:?} path, payload {:.0}% of the last link, {} limits",
            payload * 100.0,
            if back_emf { "back-EMF" } else { "constant" }
        ),
        robot,
        true_robot: TrueRobot { masses: None, links: Some(links), payload: None },
        limits: crate::scenario::Limits {
            plan: plan.clone(),
            actuator: LimitLaw::Constant { max: plan },
            trajectory_tracking_margin: 1.05,
            plan_reserve: 1.0,
        },
        ik: Default::default(),
        path,
        planner: PlannerSpec { grid: 400, ..PlannerSpec::default() },
        controller: ControllerSpec { k_perp: paper_k_perp(kind), ..Default::default() },
        supervision: Default::default(),
        simulation: Default::default(),
        base_dir: None,
    };
    if back_emf {
        set_back_emf(&mut sc, loss)?;
    }
    Ok(sc)
}

/// Back-EMF limits on `sc` that lose `loss` × the stall torque (the planning limits) at the
/// nominal plan's peak speed of each joint.
fn set_back_emf(sc: &mut Scenario, loss: f64) -> Result<()> {
    let joints = sc.joints();
    let peak = with_arm!(sc, arm => {
        let planned = crate::pipeline::plan(sc, arm, None)?;
        (0..joints)
            .map(|i| planned.samples.iter().zip(&planned.plan.b).map(|(p, b)| (p.df[i] * b.max(0.0).sqrt()).abs()).fold(0.0, f64::max))
            .collect::<Vec<f64>>()
    });
    let stall = sc.limits.plan.clone();
    let slope = peak.iter().zip(&stall).map(|(v, s)| if *v > 1e-9 { loss * s / v } else { 0.0 }).collect();
    sc.limits.actuator = LimitLaw::BackEmf { stall, slope };
    Ok(())
}

/// One of the URDF arms the generator draws.
struct UrdfChoice {
    /// File in `tests/golden/urdf`.
    file: &'static str,
    /// Tool link.
    tool: &'static str,
    /// Joints locked at 0 (fingers, gripper).
    locked: &'static [&'static str],
    /// The drives' reflected rotor inertia at every joint (kg m²), where a published model of
    /// the arm gives one that matters against its links' inertias.
    armature: Option<f64>,
}

const URDF_ARMS: [UrdfChoice; 3] = [
    UrdfChoice { file: "ur5_robot.urdf", tool: "tool0", locked: &[], armature: None },
    UrdfChoice {
        file: "panda.urdf",
        tool: "panda_hand_tcp",
        locked: &["panda_finger_joint1", "panda_finger_joint2"],
        armature: None,
    },
    // The STS3215 servos' 0.028 kg m² (s7-so101.toml says where it is from); the URDF's links
    // are 10⁻⁵–10⁻³ kg m².
    UrdfChoice {
        file: "so101.urdf",
        tool: "gripper_frame_link",
        locked: &["gripper"],
        armature: Some(0.028),
    },
];

/// The folder of the URDF arms (the repository's `tests/golden/urdf`, found from where this
/// crate was built).
pub fn urdf_folder() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("tests").join("golden").join("urdf")
}

/// Share of each joint's range kept free at both ends by the drawn configurations.
const JOINT_RANGE_MARGIN: f64 = 0.15;

/// A random configuration inside the joint limits `limits` ([lower, upper, …] per joint),
/// [`JOINT_RANGE_MARGIN`] of the range from either end and within ±2.5 rad (the paper arms'
/// range), so that a revolute joint without tight limits is not drawn past a half turn.
fn random_configuration(limits: &[[f64; 4]], rng: &mut Rng) -> Vec<f64> {
    limits
        .iter()
        .map(|l| {
            let margin = JOINT_RANGE_MARGIN * (l[1] - l[0]);
            let (lo, hi) = ((l[0] + margin).max(-2.5), (l[1] - margin).min(2.5));
            if hi > lo {
                rng.uniform(lo, hi)
            } else {
                0.5 * (l[0] + l[1])
            }
        })
        .collect()
}

/// A random chain of 2–4 lines and arcs from `start` along a random tangent, with lengths and
/// radii in proportion to `scale` (m); no workspace check (the inverse kinematics is the
/// check).
fn chain_path(start: Vector3<f64>, scale: f64, rng: &mut Rng) -> PathSpec {
    let tangent0 = random_unit(rng, false);
    let mut tangent = tangent0;
    let mut segments = Vec::new();
    for _ in 0..2 + rng.below(3) {
        if rng.chance(0.4) {
            segments.push(SegmentSpec::Line {
                from: None,
                to: None,
                length: Some(scale * rng.uniform(0.3, 1.0)),
            });
        } else {
            let a = random_unit(rng, false);
            let a = a - tangent * a.dot(&tangent);
            let axis = if a.norm() > 0.2 { a.normalize() } else { tangent.cross(&Vector3::z()).normalize() };
            let sweep = rng.uniform(45.0, 180.0);
            let radius = scale * rng.uniform(0.2, 0.6);
            let u = -axis.cross(&tangent);
            let w = axis.cross(&u);
            let phi = sweep.to_radians();
            tangent = -u * phi.sin() + w * phi.cos();
            segments.push(tangential_arc(radius, &axis, sweep));
        }
    }
    PathSpec {
        start: Some([start.x, start.y, start.z]),
        start_tangent: Some([tangent0.x, tangent0.y, tangent0.z]),
        segments,
        ..PathSpec::default()
    }
}

/// The `index`-th URDF-arm scenario of `seed` (its `attempt`-th draw): the arm cycles through
/// the UR5, the Panda and the SO-ARM101, the path kind alternates with every three.
pub fn urdf_scenario(seed: u64, index: usize, attempt: u64) -> Result<Scenario> {
    let mut rng = draw_rng(seed, index, attempt);
    let choice = &URDF_ARMS[index % URDF_ARMS.len()];
    let path_kind =
        if (index / URDF_ARMS.len()).is_multiple_of(2) { PathKind::Cartesian } else { PathKind::Joint };
    let robot = RobotSpec {
        urdf: Some(urdf_folder().join(choice.file)),
        tool: Some(choice.tool.into()),
        locked: choice.locked.iter().map(|j| (j.to_string(), 0.0)).collect(),
        ..RobotSpec::with_links(RobotKind::Urdf, 9.81, Vec::new())
    };
    let mut sc = Scenario {
        name: format!("gen-urdf-{seed}-{index:04}-{attempt}"),
        description: String::new(),
        robot,
        true_robot: TrueRobot::default(),
        limits: crate::scenario::Limits {
            plan: Vec::new(),
            actuator: LimitLaw::Constant { max: Vec::new() },
            trajectory_tracking_margin: 1.05,
            plan_reserve: 1.0,
        },
        ik: Default::default(),
        path: PathSpec::default(),
        planner: PlannerSpec { grid: 400, ..PlannerSpec::default() },
        controller: ControllerSpec { k_perp: paper_k_perp(RobotKind::Urdf), ..Default::default() },
        supervision: Default::default(),
        simulation: Default::default(),
        base_dir: None,
    };
    sc.resolve_chain(None).map_err(Error::Input)?;
    sc.robot.armature = choice.armature.map(|a| vec![a; sc.joints()]);
    let description =
        sc.robot.chain.clone().ok_or_else(|| Error::Input("the URDF arm did not load".into()))?;
    let masses: Vec<f64> = description.joints.iter().map(|j| j.mass * rng.uniform(0.7, 1.5)).collect();
    let last = description.joints.last().map_or(0.0, |j| j.mass);
    let payload = if rng.chance(0.5) { rng.uniform(0.0, 0.5) } else { 0.0 };
    sc.true_robot = TrueRobot {
        masses: Some(masses),
        links: None,
        payload: (payload > 0.0)
            .then_some(crate::scenario::PayloadSpec { mass: payload * last, offset: [0.0; 3] }),
    };
    let q0 = random_configuration(&description.limits, &mut rng);
    match path_kind {
        PathKind::Joint => {
            let waypoints = std::iter::once(q0)
                .chain((0..2 + rng.below(3)).map(|_| random_configuration(&description.limits, &mut rng)))
                .collect();
            sc.path = PathSpec { joint_waypoints: Some(waypoints), ..PathSpec::default() };
        }
        PathKind::Cartesian => {
            let start = with_arm!(sc, arm => arm.tool_position(&nalgebra::SVector::from_column_slice(&q0)));
            // The segments in proportion to the arm: a tenth to a third of the chain's length
            // from the first joint to the tool (an upper bound of its reach).
            let length: f64 = description.joints.iter().skip(1).map(|j| j.translation.norm()).sum::<f64>()
                + description.tool_translation.norm();
            sc.path = chain_path(start, length * rng.uniform(0.1, 0.3), &mut rng);
            if description.len() >= 6 {
                sc.path.orientation = crate::scenario::OrientationSpec::Constant { rpy: None };
            }
            sc.ik.seed = Some(q0);
        }
    }
    let back_emf = rng.chance(0.5);
    let loss = rng.uniform(0.1, 0.3);
    sc.description = format!(
        "generated: {} (URDF), {path_kind:?} path, payload {:.0}% of the last link, {} limits",
        choice.file,
        payload * 100.0,
        if back_emf { "back-EMF" } else { "constant" }
    );
    sc.check().map_err(Error::Input)?;
    if back_emf {
        set_back_emf(&mut sc, loss)?;
    }
    Ok(sc)
}
