//! Scenario files (TOML): every parameter of an experiment — the robot, the model errors of
//! the true robot, torque limits, the path, the planner grid and the controller gains.

use ptvc_sim_target::faults::Fault;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One experiment.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. `s1-circle`.
    pub name: String,
    /// One line on what it shows.
    #[serde(default)]
    pub description: String,
    /// The nominal model the planner and controller use.
    pub robot: RobotSpec,
    /// How the real robot differs from the model.
    #[serde(default)]
    pub true_robot: TrueRobot,
    /// Torque limits.
    pub limits: Limits,
    /// Inverse-kinematics configuration.
    #[serde(default)]
    pub ik: IkConfig,
    /// The Cartesian path.
    pub path: PathSpec,
    /// Planner settings.
    #[serde(default)]
    pub planner: PlannerSpec,
    /// Controller gains.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// Sensor supervision thresholds.
    #[serde(default)]
    pub supervision: SupervisionSpec,
    /// Simulation settings.
    #[serde(default)]
    pub simulation: SimulationSpec,
    /// Folder of the scenario file, for files it names (`path.joint_csv`).
    #[serde(skip)]
    pub base_dir: Option<PathBuf>,
}

/// Which arm.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RobotKind {
    /// Planar two-link arm, paper (58)–(66).
    Planar2,
    /// Siciliano §2.9.4 anthropomorphic arm.
    Anthropomorphic3,
    /// A revolute serial chain of 1–7 joints read from a URDF (`robot.urdf`, `robot.tool`).
    Urdf,
    /// A revolute serial chain of 1–7 joints given by a Denavit–Hartenberg table
    /// (`robot.dh`, `robot.convention`, `robot.dh_tool`).
    Dh,
}

/// Which Denavit–Hartenberg convention a table follows.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum DhConvention {
    /// Rot_z(θ) Trans_z(d) Trans_x(a) Rot_x(α) from frame i − 1 to frame i.
    #[default]
    Standard,
    /// Craig's: Rot_x(α_{i−1}) Trans_x(a_{i−1}) Rot_z(θ_i) Trans_z(d_i); row i holds α_{i−1},
    /// a_{i−1}, θ_i, d_i.
    Modified,
}

/// One joint of a DH table and the link it moves, its inertials in its DH frame.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DhRow {
    /// a (m).
    pub a: f64,
    /// α (rad).
    pub alpha: f64,
    /// d (m).
    pub d: f64,
    /// θ offset at q = 0 (rad).
    #[serde(default)]
    pub theta: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Centre of mass in the DH frame (m).
    #[serde(default)]
    pub com: [f64; 3],
    /// Inertia about the centre of mass in the DH frame's axes: Ixx, Iyy, Izz, Ixy, Ixz,
    /// Iyz (kg m²).
    #[serde(default)]
    pub inertia: [f64; 6],
    /// Position limits (rad; default none).
    pub lower: Option<f64>,
    /// Position limits (rad; default none).
    pub upper: Option<f64>,
    /// Speed limit (rad/s; default none).
    pub velocity: Option<f64>,
    /// Torque limit (N m; default: `limits` must give them).
    pub effort: Option<f64>,
}

/// A frame fixed in a link: translation, then URDF roll–pitch–yaw.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ToolPose {
    /// Origin (m).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (rad).
    #[serde(default)]
    pub rpy: [f64; 3],
}

/// The robot: kind, gravity and one entry per link.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Which arm.
    pub kind: RobotKind,
    /// Gravitational acceleration (m/s²).
    pub gravity: f64,
    /// Links from the base: planar2 has 2, anthropomorphic3 has 3 (link 1 is the base
    /// rotation: length 0, only its inertia counts); none for a URDF arm.
    #[serde(default)]
    pub links: Vec<LinkSpec>,
    /// The URDF file of a `urdf` arm, relative to the scenario file.
    pub urdf: Option<PathBuf>,
    /// The chain's base link (default: the URDF's root link).
    pub base: Option<String>,
    /// The link whose frame is the tool frame (required for a `urdf` arm).
    pub tool: Option<String>,
    /// Joints held at a value (rad or m): fingers, grippers, joints the path does not use.
    #[serde(default)]
    pub locked: std::collections::BTreeMap<String, f64>,
    /// A `dh` arm's table, one row per joint from the base.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dh: Vec<DhRow>,
    /// A `dh` arm's convention.
    #[serde(default)]
    pub convention: DhConvention,
    /// A `dh` arm's tool frame in its last DH frame.
    #[serde(default)]
    pub dh_tool: ToolPose,
    /// URDF and DH arms: each moving joint's reflected rotor inertia (kg m², ≥ 0), added to
    /// M's diagonal of the model and of the true robot alike (a drive's known property;
    /// MuJoCo's and Pinocchio's `armature`). A URDF has no field for it. Omitted: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub armature: Option<Vec<f64>>,
    /// The chain read from `urdf` when the scenario was loaded.
    #[serde(skip)]
    pub chain: Option<std::sync::Arc<crate::urdf::ChainDescription>>,
}

impl RobotSpec {
    /// A paper robot of `kind` with these links.
    pub fn with_links(kind: RobotKind, gravity: f64, links: Vec<LinkSpec>) -> Self {
        RobotSpec {
            kind,
            gravity,
            links,
            urdf: None,
            base: None,
            tool: None,
            locked: Default::default(),
            dh: Vec::new(),
            convention: DhConvention::Standard,
            dh_tool: ToolPose::default(),
            armature: None,
            chain: None,
        }
    }
}

/// One link.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSpec {
    /// Length (m); DH a_i for the anthropomorphic arm.
    pub length: f64,
    /// Mass (kg).
    pub mass: f64,
    /// Distance of the CoM from the link's proximal joint, along the link (m).
    pub com: f64,
    /// Inertia about the CoM (kg m²): one value (planar, about z) or the diagonal
    /// [Ixx, Iyy, Izz] in the DH frame (anthropomorphic).
    pub inertia: Vec<f64>,
}

/// Model errors of the real robot.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrueRobot {
    /// True link masses (kg), one per link; omitted = as the model.
    pub masses: Option<Vec<f64>>,
    /// The true links in full (length, mass, CoM, inertia; e.g. with a payload folded into
    /// the last link); omitted = the model's. `masses`, if given too, then replaces their
    /// masses. Not for URDF arms.
    pub links: Option<Vec<LinkSpec>>,
    /// An unmodelled payload rigidly held by the tool (URDF arms).
    pub payload: Option<PayloadSpec>,
}

/// A point mass held by the tool.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PayloadSpec {
    /// Mass (kg).
    pub mass: f64,
    /// Its position in the tool frame (m).
    #[serde(default)]
    pub offset: [f64; 3],
}

/// A torque-limit law.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum LimitLaw {
    /// |τ_i| ≤ max_i.
    Constant {
        /// Per-joint limit (N m); for a URDF arm omitted = the URDF's effort limits.
        #[serde(default)]
        max: Vec<f64>,
    },
    /// |τ_i| ≤ stall_i − slope_i |q̇_i| (back-EMF, paper Section 7.2).
    BackEmf {
        /// Torque at rest (N m); for a URDF arm omitted = the URDF's effort limits.
        #[serde(default)]
        stall: Vec<f64>,
        /// Loss per unit joint speed (N m s/rad).
        slope: Vec<f64>,
    },
}

/// Torque limits of the planner, the controller and the real actuators.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Constant symmetric limits the planner uses, per joint (N m); for a URDF arm omitted =
    /// the URDF's effort limits.
    #[serde(default)]
    pub plan: Vec<f64>,
    /// The real actuators' law; PVC and PTVC use it in (47), the plant saturates at it.
    pub actuator: LimitLaw,
    /// Extra torque given to trajectory tracking, as a factor on the actuator law
    /// (the paper gives it 5%: 1.05).
    #[serde(default = "one")]
    pub trajectory_tracking_margin: f64,
    /// Fraction of `plan` the planner may use (a torque reserve for feedback); the paper
    /// plans with 1.0.
    #[serde(default = "one")]
    pub plan_reserve: f64,
}

fn one() -> f64 {
    1.0
}

/// Sign of the elbow angle chosen by the inverse kinematics.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Elbow {
    /// q2 (planar) or q3 (anthropomorphic) ≥ 0.
    #[default]
    Positive,
    /// The elbow angle ≤ 0.
    Negative,
}

/// Anthropomorphic shoulder choice.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Shoulder {
    /// q1 = atan2(y, x): the arm faces the point.
    #[default]
    Front,
    /// q1 = atan2(−y, −x): the arm reaches over its back.
    Back,
}

/// Inverse-kinematics configuration.
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IkConfig {
    /// Elbow sign.
    #[serde(default)]
    pub elbow: Elbow,
    /// Shoulder (anthropomorphic only).
    #[serde(default)]
    pub shoulder: Shoulder,
    /// URDF arms (numerical IK): the joint angles (rad) the solution at the path's start is
    /// sought from; the branch of every later point continues from its neighbour.
    pub seed: Option<Vec<f64>>,
    /// URDF arms with more joints than the path's task fixes: the posture (rad) the null
    /// space is drawn to (default: the seed). The path task is solved exactly first.
    pub posture: Option<Vec<f64>>,
}

/// The path: either Cartesian (a start point and tangent-continuous segments, through the
/// inverse kinematics) or in joint space (waypoints, or a CSV of s, q, q′, q″).
#[derive(Clone, Debug, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PathSpec {
    /// Start point of a Cartesian path (m).
    pub start: Option<[f64; 3]>,
    /// Initial direction of travel; needed when the first segment continues "along the
    /// tangent" (a line given by `length`, an arc given by `radius`).
    pub start_tangent: Option<[f64; 3]>,
    /// Cartesian segments, each starting where the previous one ends.
    #[serde(default)]
    pub segments: Vec<SegmentSpec>,
    /// Round corners between two lines by arcs of this radius (m) instead of refusing them
    /// (paper §8.1); the lines are shortened to make room.
    pub blend_radius: Option<f64>,

    /// Joint-space waypoints (rad), interpolated by a natural cubic spline (C²) whose
    /// parameter s is the cumulative joint-space chord length.
    pub joint_waypoints: Option<Vec<Vec<f64>>>,
    /// A CSV file (relative to the scenario file) with columns s, q1…qN, q1′…qN′, q1″…qN″,
    /// as exported by toppra-like planners; interpolated by quintic Hermite pieces.
    pub joint_csv: Option<PathBuf>,
    /// The tool's orientation along a Cartesian path (URDF arms; default free).
    #[serde(default)]
    pub orientation: OrientationSpec,
}

/// The tool's orientation along a Cartesian path (paper Section 8.4). Rotations are URDF
/// roll–pitch–yaw angles in radians, R = Rz(yaw) Ry(pitch) Rx(roll), of the tool frame in
/// the base frame.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum OrientationSpec {
    /// Not part of the path: a 3D path (the paper's case).
    #[default]
    Free,
    /// One orientation all along: `rpy`, or the tool's at the IK seed.
    Constant {
        /// Roll, pitch, yaw (rad).
        rpy: Option<[f64; 3]>,
    },
    /// Keyframe orientations at fractions `at` of the path length (the first 0, the last 1,
    /// increasing), interpolated by slerp with a C² (quintic) profile in s, so that ω(s) and
    /// ω′(s) are continuous.
    Keyframes {
        /// Where (fraction of the path length).
        at: Vec<f64>,
        /// Roll, pitch, yaw (rad) at each.
        rpy: Vec<[f64; 3]>,
    },
    /// Only the tool's pitch: its `axis` (of the tool frame) `pitch` radians above the base's
    /// horizontal plane (−π/2: straight down), its rotation about the vertical and about
    /// itself free. A 4D task, for 5-joint arms.
    Pitch {
        /// Tool-frame axis: "x", "y" or "z".
        axis: ToolAxis,
        /// Angle above the horizontal (rad).
        pitch: f64,
    },
}

/// An axis of the tool frame.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ToolAxis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl ToolAxis {
    /// Column of the rotation matrix.
    pub fn index(self) -> usize {
        match self {
            ToolAxis::X => 0,
            ToolAxis::Y => 1,
            ToolAxis::Z => 2,
        }
    }
}

/// One segment. Either explicit (`to` for a line; `center`, `axis` for an arc) or continuing
/// along the current tangent (`length`; `radius`, `axis`).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum SegmentSpec {
    /// A straight line.
    Line {
        /// Where the segment is declared to start; checked against the previous end.
        from: Option<[f64; 3]>,
        /// End point.
        to: Option<[f64; 3]>,
        /// Length along the current tangent.
        length: Option<f64>,
    },
    /// A circular arc, turning right-handedly about `axis`.
    Arc {
        /// Where the segment is declared to start; checked against the previous end.
        from: Option<[f64; 3]>,
        /// Center (m); omitted = the arc leaves tangentially with `radius`.
        center: Option<[f64; 3]>,
        /// Radius (m) of a tangential arc.
        radius: Option<f64>,
        /// Rotation axis (the arc's binormal).
        axis: [f64; 3],
        /// Swept angle (degrees, > 0).
        sweep_deg: f64,
    },
}

/// Planner settings.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerSpec {
    /// Grid intervals along s.
    #[serde(default = "default_grid")]
    pub grid: usize,
    /// Optional joint speed limits (rad/s).
    pub joint_velocity_limit: Option<Vec<f64>>,
    /// Optional joint acceleration limits (rad/s²).
    pub joint_acceleration_limit: Option<Vec<f64>>,
    /// Deviation-aware planning (Section 6.4, beyond the paper's text): a bound δmax (m) on
    /// the transversal deviation the speed may cause; see [`crate::pipeline::deviation_caps`].
    pub deviation_bound: Option<f64>,
    /// The model error fraction ε assumed by the junction rule of deviation-aware planning.
    #[serde(default = "d_model_error")]
    pub deviation_model_error: f64,
    /// Which solver: reachability analysis (default, O(N)) or the SOCP (Clarabel).
    #[serde(default)]
    pub solver: Solver,
}

/// The solver of the time-optimal program (both impose the same constraints).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Solver {
    /// Reachability analysis ([`crate::reachability`]): exact where every constraint is a
    /// lattice row, else feasible and polished by the SOCP when that is faster.
    #[default]
    Reachability,
    /// The SOCP of Verscheure et al. with Clarabel ([`crate::planner::solve`]).
    Socp,
}

fn d_model_error() -> f64 {
    0.25
}

fn default_grid() -> usize {
    1000
}

impl Default for PlannerSpec {
    fn default() -> Self {
        PlannerSpec {
            grid: default_grid(),
            joint_velocity_limit: None,
            joint_acceleration_limit: None,
            deviation_bound: None,
            deviation_model_error: d_model_error(),
            solver: Solver::default(),
        }
    }
}

/// Controller gains (paper Section 7 defaults).
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// Natural frequency ω0 of the computed-torque loop: K_v = 2ω0 I, K_p = ω0² I (rad/s).
    #[serde(default = "d_omega0")]
    pub omega0: f64,
    /// ξ_sc of (48).
    #[serde(default = "d_xi_sc")]
    pub xi_sc: f64,
    /// ξ_fb of (49).
    #[serde(default = "d_xi_fb")]
    pub xi_fb: f64,
    /// K_⊥ = k_perp I of (41)–(42). A scenario file that does not set it gets the paper's
    /// gain for its robot ([`paper_k_perp`]); [`ControllerSpec::default`] has the planar
    /// arm's 10.
    #[serde(default = "d_k_perp")]
    pub k_perp: f64,
    /// κ_l of Section 5.3.2 (1/m).
    #[serde(default = "d_kappa_low")]
    pub kappa_low: f64,
    /// Manipulability below which J⁻¹ is damped.
    #[serde(default = "d_dls")]
    pub dls_threshold: f64,
    /// Largest damping λ of the damped least-squares inverse (m).
    #[serde(default = "d_dls")]
    pub dls_damping: f64,
    /// Bound on the largest joint component of the transversal term q̇_r,⊥ (rad/s).
    #[serde(default = "d_max_correction")]
    pub max_correction_rate: f64,
    /// What PVC/PTVC do when the σ̈ bounds (47) are empty.
    #[serde(default)]
    pub empty_bounds: EmptyBounds,
    /// Above the scaled nominal, never let (47) force the path to speed up against ψ.
    #[serde(default = "d_true")]
    pub trap_guard: bool,
    /// The torque uses the σ̈ the reference performs (σ never runs backwards).
    #[serde(default = "d_true")]
    pub forward_only: bool,
    /// Braking scaled by the state (σ̇/ṡ)² above the scaled nominal too, so that the reference
    /// comes to rest where the nominal does (`ptvc_core::control::SigmaPolicy`).
    #[serde(default = "d_true")]
    pub state_scaled_braking: bool,
    /// Bandwidth (1/s) of the momentum disturbance observer that corrects (36) and (47) by
    /// the torque the model misses (`ptvc_core::observer`); 0 = off (the paper's law). The
    /// default is the position loop's natural frequency ω0 = 8 rad/s: the estimate settles as
    /// fast as the loop it corrects, and its noise stays at the loop's bandwidth.
    #[serde(default = "d_observer")]
    pub disturbance_observer: f64,
    /// Apply the observer's correction along the path too (by default only while holding the
    /// end point, as the integral action the paper's law lacks there).
    #[serde(default)]
    pub observer_in_tracking: bool,
    /// On a joint-space path, PTVC steers back in joint space (not through the FK curve).
    #[serde(default = "d_true")]
    pub joint_space_transversal: bool,
    /// Online adaptation of the model's parameters in PVC and PTVC (`ptvc_core::adaptation`):
    /// off, the last link's (a payload), or every parameter (the default).
    #[serde(default)]
    pub adaptation: AdaptationSpec,
    /// Horizon (s of nominal motion) over which PVC and PTVC check that the scaled nominal
    /// fits the model and the limits ahead, capping γ before the robot gets there
    /// (`ptvc_core::tracker::Extensions::lookahead`); 0 = off. Default: 4/ω0, the settling
    /// time scale of the critically damped position loop (36) (0.5 s at ω0 = 8 rad/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lookahead: Option<f64>,
    /// PVC and PTVC re-plan the rest of the path on the way, with the model they have
    /// (adapted, with adaptation) and the actuators' limit law (`ptvc_core::replan`).
    #[serde(default = "d_true")]
    pub replan: bool,
    /// Largest ratio of the re-planned path speed to the table's (1: never faster than the
    /// plan, which may carry speed limits the table does not record).
    #[serde(default = "d_one")]
    pub replan_speedup: f64,
    /// Share of each joint's torque headroom (its limit beyond the holding torque) that the
    /// re-plan uses; the rest is left to the feedback (`ptvc_core::replan::ReplanConfig::
    /// reserve`). Default 0.95: the 5% of torque the paper gives trajectory tracking's
    /// feedback (its tracking margin, `limits.trajectory_tracking_margin` = 1.05), here kept
    /// for PVC's and PTVC's. With all of it (1) the re-planned profile rides the true robot's
    /// velocity limit wherever the optimum does, and any correction then costs either the
    /// path or the limits.
    #[serde(default = "d_replan_reserve")]
    pub replan_reserve: f64,
    /// Rows of re-planning a board does per control period, after the command
    /// (`ptvc_core::replan::ReplanConfig::rows_per_period`).
    #[serde(default = "d_replan_rows")]
    pub replan_rows: u32,
    /// With adaptation: standard deviations of the model's error, as the estimator knows it,
    /// that the re-plan keeps clear of the limits (`ptvc_core::replan::ReplanConfig::
    /// uncertainty`; 0 = plan with the estimate as if exact). Default 1: one deviation of
    /// each coefficient of the torque (29), so that what the data have not shown yet (the
    /// inertias, after identifying the load at rest) is not spent as if known.
    #[serde(default = "d_one")]
    pub replan_uncertainty: f64,
    /// PVC and PTVC: when σ reaches the end still moving, brake past it along the path's
    /// end tangent as hard as (47) allows, instead of stopping the reference dead
    /// (`ptvc_core::tracker::Extensions::brake_past_end`).
    #[serde(default = "d_true")]
    pub brake_past_end: bool,
    /// In the holds at the start and the end, bring a torque outside the limits inside by
    /// shrinking the whole feedback, as `empty_bounds = "scale_feedback"` does along the path,
    /// instead of clipping each joint on its own
    /// (`ptvc_core::tracker::Extensions::hold_scaled_feedback`).
    #[serde(default = "d_true")]
    pub hold_scaled_feedback: bool,
    /// PTVC on a Cartesian path: map the transversal correction through J without the joints
    /// that cannot carry their share of it (the last command put them at or beyond a torque
    /// limit even without the transversal part, which pushes them further out), so that the
    /// others make the least-squares best of it
    /// (`ptvc_core::tracker::Extensions::correct_with_free_joints`).
    #[serde(default = "d_true")]
    pub correct_with_free_joints: bool,
    /// PVC and PTVC with adaptation: hold the start point until the estimate of the load
    /// has settled (and, with `replan`, the rest is re-planned with it), at most this long
    /// (s); 0 = start at once (`ptvc_core::tracker::Extensions::identify_at_start`).
    /// Default 0.5 s: the estimator settles in 5/λ = 0.125 s and the backward pass of a plan
    /// of a 400-row grid takes 25 periods or more (more where rows are linearised again), so
    /// a hold ends after ≈ 0.15–0.2 s; the bound only stops a hold that would not end.
    #[serde(default = "d_identify_at_start")]
    pub identify_at_start: f64,
    /// With `identify_at_start`: end the hold once the estimate's holding torque at the
    /// start point is known to within the noise of one settled row, instead of after the
    /// estimator's settling time 5/λ (`ptvc_core::tracker::Extensions::start_when_holding_known`).
    /// Default (unset): on wherever there is a hold (BENCHMARKS.md §4); `true` with
    /// `identify_at_start = 0` is refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_when_holding_known: Option<bool>,
    /// PTVC: steer a tool that runs ahead of the reference point f(σ) back to it along the
    /// path, as one past the end point; one behind it is left to the PD of (36) as in the
    /// paper (`ptvc_core::tracker::Extensions::correct_lead`). Off by default since
    /// 2026-12-23's fourth session (BENCHMARKS.md §4): it stiffens the error along the path
    /// without damping it, and on seed 5 of the generated benchmark it put PTVC's maximum at
    /// 1.67× PVC's.
    #[serde(default)]
    pub correct_lead: bool,
    /// Evaluate the feed-forward of (46) at the middle of the tick, where the held torque acts
    /// (`ptvc_core::tracker::Extensions::mid_tick_feedforward`), in every controller. On by
    /// default.
    #[serde(default = "d_true")]
    pub mid_tick_feedforward: bool,
    /// PTVC on joint paths: the reference acceleration gains the rate of the transversal
    /// velocity reference, so that the error across the path is damped as well as stiffened
    /// (`ptvc_core::tracker::Extensions::transversal_rate`). On by default.
    #[serde(default = "d_true")]
    pub transversal_rate: bool,
}

impl ControllerSpec {
    /// Whether the hold at the start ends once the holding torque is known
    /// (`start_when_holding_known`, default on).
    pub fn ends_hold_when_holding_known(&self) -> bool {
        self.start_when_holding_known.unwrap_or(true)
    }

    /// The look-ahead horizon in force (s; 0 = off).
    pub fn lookahead_horizon(&self) -> f64 {
        self.lookahead.unwrap_or(4.0 / self.omega0)
    }
}

/// Which model parameters PVC and PTVC learn on the way (see `ptvc_core::adaptation`).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum AdaptationSpec {
    /// The model as given (the paper's law).
    Off,
    /// The last link's mass, first moment and inertias: a payload at the tool.
    Payload,
    /// Every parameter of the model (per link mass, first moment, inertias); the default.
    #[default]
    Full,
}

/// Sensor supervision of the core (see `ptvc_core::supervision`); a bound of 0 turns its
/// check off.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisionSpec {
    /// Plausibility bound on measured joint speed (rad/s); faster samples, or jumps larger
    /// than it allows, are refused with a safe command.
    #[serde(default = "d_max_joint_speed")]
    pub max_joint_speed: f64,
    /// Bound on the leaky position/velocity residual (rad); 0 = off.
    #[serde(default = "d_consistency_tolerance")]
    pub consistency_tolerance: f64,
    /// Ticks over the bound before the sensor fault latches.
    #[serde(default = "d_consistency_ticks")]
    pub consistency_ticks: u32,
    /// Following-error limit max_i |q_i − f_i(σ)| (rad); 0 = off.
    #[serde(default = "d_max_following_error")]
    pub max_following_error: f64,
    /// Consecutive lost or corrupt sensor samples bridged by dead reckoning before the safe
    /// command (see `SupervisionConfig::max_missing_samples`).
    #[serde(default = "d_max_missing_samples")]
    pub max_missing_samples: u32,
}

fn d_consistency_tolerance() -> f64 {
    2e-3
}
fn d_consistency_ticks() -> u32 {
    3
}
fn d_max_following_error() -> f64 {
    0.25
}
fn d_max_missing_samples() -> u32 {
    5
}

impl Default for SupervisionSpec {
    fn default() -> Self {
        SupervisionSpec {
            max_joint_speed: d_max_joint_speed(),
            consistency_tolerance: d_consistency_tolerance(),
            consistency_ticks: d_consistency_ticks(),
            max_missing_samples: d_max_missing_samples(),
            max_following_error: d_max_following_error(),
        }
    }
}

/// The empty-bounds rule (see `ptvc_core::control::EmptyBoundsRule`).
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum EmptyBounds {
    /// σ̈ of least worst violation, torques clipped per joint.
    LeastViolation,
    /// Shrink the feedback until the torque fits.
    #[default]
    ScaleFeedback,
}

fn d_max_joint_speed() -> f64 {
    20.0
}

fn d_max_correction() -> f64 {
    1.0
}

fn d_one() -> f64 {
    1.0
}
fn d_true() -> bool {
    true
}

fn d_replan_reserve() -> f64 {
    0.95
}
fn d_observer() -> f64 {
    8.0
}

fn d_omega0() -> f64 {
    8.0
}
fn d_xi_sc() -> f64 {
    2.0
}
fn d_xi_fb() -> f64 {
    10.0
}
fn d_k_perp() -> f64 {
    paper_k_perp(RobotKind::Planar2)
}

/// The paper's transversal gain K_⊥ = k I of (41)–(42) for a robot kind, the default of
/// `controller.k_perp` in a scenario file: 10 for the planar arm (Sections 7.1–7.2), whose
/// motion is in a plane, and 50, its gain for motion in 3D (Section 7.3, the three-joint arm),
/// for every other robot, the URDF and DH chains among them.
pub fn paper_k_perp(kind: RobotKind) -> f64 {
    match kind {
        RobotKind::Planar2 => 10.0,
        RobotKind::Anthropomorphic3 | RobotKind::Urdf | RobotKind::Dh => 50.0,
    }
}

/// Whether scenario text (already parsed as a scenario) sets `controller.k_perp` itself.
fn sets_k_perp(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .ok()
        .is_some_and(|t| t.get("controller").is_some_and(|c| c.get("k_perp").is_some()))
}
fn d_kappa_low() -> f64 {
    0.05
}
fn d_dls() -> f64 {
    0.05
}

impl Default for ControllerSpec {
    fn default() -> Self {
        ControllerSpec {
            omega0: d_omega0(),
            xi_sc: d_xi_sc(),
            xi_fb: d_xi_fb(),
            k_perp: d_k_perp(),
            kappa_low: d_kappa_low(),
            dls_threshold: d_dls(),
            dls_damping: d_dls(),
            max_correction_rate: d_max_correction(),

            empty_bounds: EmptyBounds::default(),
            trap_guard: true,
            forward_only: true,
            state_scaled_braking: true,
            disturbance_observer: d_observer(),
            replan_reserve: d_replan_reserve(),
            observer_in_tracking: false,
            joint_space_transversal: true,
            adaptation: AdaptationSpec::default(),
            lookahead: None,
            replan: true,
            replan_speedup: 1.0,
            replan_rows: d_replan_rows(),
            replan_uncertainty: d_one(),
            brake_past_end: true,
            hold_scaled_feedback: true,
            correct_with_free_joints: true,
            identify_at_start: d_identify_at_start(),
            start_when_holding_known: None,
            correct_lead: false,
            mid_tick_feedforward: true,
            transversal_rate: true,
        }
    }
}

/// Scalar of the simulated core.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ScalarKind {
    /// Firmware-typical single precision.
    #[default]
    F32,
    /// Double precision.
    F64,
}

/// Simulation settings.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Control rate (Hz).
    #[serde(default = "d_rate")]
    pub control_rate_hz: f64,
    /// RK4 sub-steps of the plant per control tick.
    #[serde(default = "d_substeps")]
    pub substeps: usize,
    /// Scalar of the core.
    #[serde(default)]
    pub scalar: ScalarKind,
    /// Give up after this long (s).
    #[serde(default = "d_max_time")]
    pub max_time_s: f64,
    /// "At rest": every |q̇_i| below this (rad/s).
    #[serde(default = "d_rest")]
    pub rest_tolerance: f64,
    /// "Finished": at rest and the tool within this distance of the path's end point (m).
    #[serde(default = "d_end_tolerance")]
    pub end_tolerance: f64,
    /// Time allowed after σ reached s_f for the robot to settle at the end point (s).
    #[serde(default = "d_settle")]
    pub settle_time: f64,
    /// Quantise encoders and duty cycles like the firmware's fixed-point I/O.
    #[serde(default)]
    pub quantised_io: bool,

    /// Plant and sensor faults to inject, as `"NAME[:PARAM]"` strings (see
    /// [`ptvc_sim_target::faults`]), e.g. `faults = ["limit-drop:0.6", "noise"]`.
    #[serde(default, deserialize_with = "faults_from_strings", serialize_with = "faults_to_strings")]
    pub faults: Vec<Fault>,
}

fn faults_to_strings<S: serde::Serializer>(faults: &[Fault], s: S) -> std::result::Result<S::Ok, S::Error> {
    s.collect_seq(faults.iter().map(|f| f.to_string()))
}

fn faults_from_strings<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<Fault>, D::Error> {
    let names = Vec::<String>::deserialize(d)?;
    names.iter().map(|n| n.parse::<Fault>().map_err(serde::de::Error::custom)).collect()
}

fn d_rate() -> f64 {
    1000.0
}
fn d_substeps() -> usize {
    10
}
fn d_max_time() -> f64 {
    20.0
}
fn d_rest() -> f64 {
    1e-2
}
fn d_end_tolerance() -> f64 {
    2e-3
}
fn d_settle() -> f64 {
    2.0
}
fn d_identify_at_start() -> f64 {
    0.5
}

fn d_replan_rows() -> u32 {
    16
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec {
            control_rate_hz: d_rate(),
            substeps: d_substeps(),
            scalar: ScalarKind::default(),
            max_time_s: d_max_time(),
            rest_tolerance: d_rest(),
            end_tolerance: d_end_tolerance(),
            settle_time: d_settle(),
            quantised_io: false,

            faults: Vec::new(),
        }
    }
}

/// The 1-based line of a TOML error: the start of its span, or for an unknown key the line
/// where that key is written in the table the span points at.
fn error_line(text: &str, start: usize, msg: &str) -> usize {
    let start = start.min(text.len());
    let line_of = |at: usize| text.get(..at).map_or(0, |t| t.matches('\n').count()) + 1;
    let unknown = msg.strip_prefix("unknown field `").and_then(|m| m.split('`').next());
    if let Some(key) = unknown {
        let mut offset = start;
        let mut headers = 0;
        for l in text.get(start..).unwrap_or("").split_inclusive('\n') {
            let t = l.trim_start();
            if t.starts_with('[') {
                headers += 1;
                if headers > 1 {
                    break; // past the table the span points at
                }
            }
            if t.strip_prefix(key).is_some_and(|r| r.trim_start().starts_with('=')) {
                return line_of(offset);
            }
            offset += l.len();
        }
    }
    line_of(start)
}

impl Scenario {
    /// Reads and checks a scenario file. Errors name the file (and line, for TOML errors).
    pub fn load(path: &Path) -> Result<Self, crate::Error> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| crate::Error::Input(format!("{}: {e}", path.display())))?;
        Self::parse_in(&text, &path.display().to_string(), path.parent())
    }

    /// Parses scenario text; `origin` names it in errors. Files it names (a URDF, a joint
    /// CSV) are relative to the working directory.
    pub fn parse(text: &str, origin: &str) -> Result<Self, crate::Error> {
        Self::parse_in(text, origin, None)
    }

    /// Parses scenario text whose files are relative to `base_dir`.
    pub fn parse_in(text: &str, origin: &str, base_dir: Option<&Path>) -> Result<Self, crate::Error> {
        Self::parse_with(text, origin, base_dir, None)
    }

    /// Parses scenario text whose URDF is given as text (`urdf`), not read from its file: for
    /// scenarios built into the binary.
    pub fn parse_with_urdf(text: &str, origin: &str, urdf: &str) -> Result<Self, crate::Error> {
        Self::parse_with(text, origin, None, Some(urdf))
    }

    fn parse_with(
        text: &str,
        origin: &str,
        base_dir: Option<&Path>,
        urdf: Option<&str>,
    ) -> Result<Self, crate::Error> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| {
            let msg = e.message().to_string();
            let line = e.span().map(|sp| error_line(text, sp.start, &msg));
            match line {
                Some(l) => crate::Error::Input(format!("{origin}:{l}: {msg}")),
                None => crate::Error::Input(format!("{origin}: {msg}")),
            }
        })?;
        if !sets_k_perp(text) {
            s.controller.k_perp = paper_k_perp(s.robot.kind);
        }
        s.base_dir = base_dir.map(Path::to_path_buf);
        s.resolve_chain(urdf).map_err(|m| crate::Error::Input(format!("{origin}: {m}")))?;
        s.check().map_err(|m| crate::Error::Input(format!("{origin}: {m}")))?;
        Ok(s)
    }

    /// A file the scenario names, relative to its folder.
    pub fn file(&self, name: &Path) -> PathBuf {
        self.base_dir.as_deref().map_or(name.to_path_buf(), |d| d.join(name))
    }

    /// Builds a URDF or DH arm's chain (a URDF from `text` if given, else from its file), and
    /// fills the limits the scenario leaves out from it: torque limits from the joints' effort,
    /// the planner's joint speed limits from their velocity.
    pub(crate) fn resolve_chain(&mut self, text: Option<&str>) -> Result<(), String> {
        let r = &self.robot;
        let chain_arm = matches!(r.kind, RobotKind::Urdf | RobotKind::Dh);
        if r.kind != RobotKind::Urdf
            && (r.urdf.is_some() || r.tool.is_some() || r.base.is_some() || !r.locked.is_empty())
        {
            return Err("robot.urdf, base, tool and locked are for kind = \"urdf\"".into());
        }
        if r.kind != RobotKind::Dh && !r.dh.is_empty() {
            return Err("robot.dh is for kind = \"dh\"".into());
        }
        if !chain_arm {
            if self.true_robot.payload.is_some() {
                return Err(
                    "true_robot.payload is for URDF and DH arms (fold it into true_robot.links)".into()
                );
            }
            return Ok(());
        }
        if !r.links.is_empty() {
            return Err("a urdf or dh robot takes its links from its description: remove robot.links".into());
        }
        if self.true_robot.links.is_some() {
            return Err("true_robot.links is not for URDF or DH arms (use masses and payload)".into());
        }
        let chain = if r.kind == RobotKind::Dh {
            crate::dh::chain(r.convention, &r.dh, &r.dh_tool)?
        } else {
            let file = r.urdf.as_ref().ok_or("a urdf robot needs robot.urdf (the file)")?;
            let tool = r.tool.as_deref().ok_or("a urdf robot needs robot.tool (the tool link)")?;
            let locked: Vec<(&str, f64)> = r.locked.iter().map(|(k, v)| (k.as_str(), *v)).collect();
            match text {
                Some(t) => crate::urdf::describe_text(
                    t,
                    &file.display().to_string(),
                    r.base.as_deref(),
                    tool,
                    &locked,
                ),
                None => crate::urdf::describe(&self.file(file), r.base.as_deref(), tool, &locked),
            }
            .map_err(|e| e.to_string())?
        };
        let effort: Vec<f64> = chain.limits.iter().map(|l| l[3]).collect();
        if effort.iter().any(|e| e.is_nan()) && self.limits.plan.is_empty() {
            return Err("limits.plan is needed: the DH table gives no effort limits".into());
        }
        if self.limits.plan.is_empty() {
            self.limits.plan = effort.clone();
        }
        match &mut self.limits.actuator {
            LimitLaw::Constant { max } if max.is_empty() => *max = effort,
            LimitLaw::BackEmf { stall, .. } if stall.is_empty() => *stall = effort,
            _ => {}
        }
        if self.planner.joint_velocity_limit.is_none() && chain.limits.iter().all(|l| l[2].is_finite()) {
            self.planner.joint_velocity_limit = Some(chain.limits.iter().map(|l| l[2]).collect());
        }
        self.robot.chain = Some(std::sync::Arc::new(chain));
        Ok(())
    }

    pub(crate) fn check(&self) -> Result<(), String> {
        let n = self.joints();
        let finite = |name: &str, v: &[f64]| -> Result<(), String> {
            match v.iter().position(|x| !x.is_finite()) {
                Some(i) => Err(format!("{name}[{i}] is not a finite number")),
                None => Ok(()),
            }
        };
        let len = |name: &str, v: &[f64], want: usize| -> Result<(), String> {
            if v.len() != want {
                return Err(format!("{name} needs {want} values (one per joint), has {}", v.len()));
            }
            finite(name, v)
        };
        let urdf = matches!(self.robot.kind, RobotKind::Urdf | RobotKind::Dh);
        if !urdf && self.robot.links.len() != n {
            return Err(format!(
                "robot.links: {:?} has {n} links, {} given",
                self.robot.kind,
                self.robot.links.len()
            ));
        }
        finite("robot.gravity", &[self.robot.gravity])?;
        for (i, l) in self.robot.links.iter().enumerate() {
            finite(&format!("robot.links[{i}]"), &[l.length, l.mass, l.com])?;
            finite(&format!("robot.links[{i}].inertia"), &l.inertia)?;
            if l.mass < 0.0 || l.length < 0.0 || l.inertia.iter().any(|x| *x < 0.0) {
                return Err(format!("robot.links[{i}]: mass, length and inertia must be ≥ 0"));
            }
            let want = if self.robot.kind == RobotKind::Planar2 { 1 } else { 3 };
            if l.inertia.len() != want {
                return Err(format!(
                    "robot.links[{i}].inertia needs {want} value(s), has {}",
                    l.inertia.len()
                ));
            }
        }
        if let Some(links) = &self.true_robot.links {
            if links.len() != n {
                return Err(format!("true_robot.links needs {n} links, has {}", links.len()));
            }
        }
        if let Some(m) = &self.true_robot.masses {
            len("true_robot.masses", m, n)?;
        }
        if let Some(a) = &self.robot.armature {
            if !urdf {
                return Err("robot.armature is for URDF and DH arms (the paper's robots have none)".into());
            }
            len("robot.armature", a, n)?;
            if let Some(i) = a.iter().position(|x| *x < 0.0) {
                return Err(format!("robot.armature[{i}] must be ≥ 0 (kg m²)"));
            }
        }
        if let Some(p) = &self.true_robot.payload {
            finite("true_robot.payload", &[p.mass, p.offset[0], p.offset[1], p.offset[2]])?;
            if p.mass < 0.0 {
                return Err("true_robot.payload.mass must be ≥ 0".into());
            }
        }
        if let Some(q) = &self.ik.seed {
            len("ik.seed", q, n)?;
        }
        if let Some(q) = &self.ik.posture {
            len("ik.posture", q, n)?;
        }
        let cartesian = !self.path.segments.is_empty();
        if urdf && cartesian && self.ik.seed.is_none() {
            return Err(
                "a Cartesian path on a URDF arm needs ik.seed (the joint angles to start the IK from)".into(),
            );
        }
        match &self.path.orientation {
            OrientationSpec::Free => {}
            _ if !(urdf && cartesian) => {
                return Err("path.orientation is for Cartesian paths on URDF and DH arms".into());
            }
            OrientationSpec::Constant { rpy } => finite("path.orientation.rpy", &rpy.unwrap_or_default())?,
            OrientationSpec::Keyframes { at, rpy } => {
                if at.len() < 2 || at.len() != rpy.len() {
                    return Err("path.orientation: keyframes need ≥ 2 entries in `at`, one `rpy` each".into());
                }
                finite("path.orientation.at", at)?;
                let increasing = at.windows(2).all(|w| w[1] > w[0]);
                if at[0] != 0.0 || at[at.len() - 1] != 1.0 || !increasing {
                    return Err(
                        "path.orientation.at must increase from 0 to 1 (fractions of the path length)".into(),
                    );
                }
                for (i, r) in rpy.iter().enumerate() {
                    finite(&format!("path.orientation.rpy[{i}]"), r)?;
                }
            }
            OrientationSpec::Pitch { pitch, .. } => {
                finite("path.orientation.pitch", &[*pitch])?;
                if pitch.abs() > std::f64::consts::FRAC_PI_2 {
                    return Err("path.orientation.pitch must be within ±π/2 (rad)".into());
                }
            }
        }
        len("limits.plan", &self.limits.plan, n)?;
        if self.limits.plan.iter().any(|x| *x <= 0.0) {
            return Err("limits.plan must be > 0".into());
        }
        match &self.limits.actuator {
            LimitLaw::Constant { max } => len("limits.actuator.max", max, n)?,
            LimitLaw::BackEmf { stall, slope } => {
                len("limits.actuator.stall", stall, n)?;
                len("limits.actuator.slope", slope, n)?;
            }
        }
        finite("limits", &[self.limits.trajectory_tracking_margin, self.limits.plan_reserve])?;
        if !(self.limits.plan_reserve > 0.0 && self.limits.plan_reserve <= 1.0) {
            return Err("limits.plan_reserve must be in (0, 1]".into());
        }
        let p = &self.path;
        let kinds = usize::from(!p.segments.is_empty())
            + usize::from(p.joint_waypoints.is_some())
            + usize::from(p.joint_csv.is_some());
        if kinds != 1 {
            return Err("path needs exactly one of `segments`, `joint_waypoints` and `joint_csv`".into());
        }
        if !p.segments.is_empty() {
            finite("path.start", &p.start.ok_or("a Cartesian path needs path.start")?)?;
        }
        if let Some(w) = &p.joint_waypoints {
            if w.len() < 2 {
                return Err("path.joint_waypoints needs at least 2 waypoints".into());
            }
            for (i, q) in w.iter().enumerate() {
                len(&format!("path.joint_waypoints[{i}]"), q, n)?;
            }
        }

        if self.planner.grid < 2 {
            return Err("planner.grid must be at least 2".into());
        }
        if let Some(v) = &self.planner.joint_velocity_limit {
            len("planner.joint_velocity_limit", v, n)?;
        }
        if let Some(v) = &self.planner.joint_acceleration_limit {
            len("planner.joint_acceleration_limit", v, n)?;
        }
        let c = &self.controller;
        finite(
            "controller",
            &[c.omega0, c.xi_sc, c.xi_fb, c.k_perp, c.kappa_low, c.dls_threshold, c.dls_damping],
        )?;
        if c.k_perp < 0.0 {
            return Err("controller.k_perp must be a gain ≥ 0 (K_⊥ = k_perp I of (41)–(42))".into());
        }
        if !(c.replan_speedup.is_finite() && c.replan_speedup > 0.0) {
            return Err("controller.replan_speedup must be > 0".into());
        }
        if !(c.lookahead_horizon() >= 0.0 && c.lookahead_horizon().is_finite()) {
            return Err("controller.lookahead must be a horizon ≥ 0 (s; 0 = off)".into());
        }
        if !(c.disturbance_observer >= 0.0 && c.disturbance_observer.is_finite()) {
            return Err("controller.disturbance_observer must be a bandwidth ≥ 0 (1/s; 0 = off)".into());
        }
        if !(c.replan_reserve > 0.0 && c.replan_reserve <= 1.0) {
            return Err("controller.replan_reserve must be in (0, 1] (the share of the torque headroom the re-plan uses)".into());
        }
        if !(c.replan_uncertainty >= 0.0 && c.replan_uncertainty.is_finite()) {
            return Err(
                "controller.replan_uncertainty must be a number of standard deviations ≥ 0 (0 = off)".into(),
            );
        }
        if !(c.identify_at_start >= 0.0 && c.identify_at_start.is_finite()) {
            return Err("controller.identify_at_start must be a hold ≥ 0 (s; 0 = start at once)".into());
        }
        if c.start_when_holding_known == Some(true) && c.identify_at_start == 0.0 {
            return Err("controller.start_when_holding_known ends the hold at the start, but \
                        controller.identify_at_start = 0 holds nothing"
                .into());
        }
        let sup = &self.supervision;
        finite("supervision", &[sup.max_joint_speed, sup.consistency_tolerance, sup.max_following_error])?;
        if !(sup.max_joint_speed > 0.0 && sup.consistency_tolerance >= 0.0 && sup.max_following_error >= 0.0)
        {
            return Err("supervision: max_joint_speed must be > 0, the other bounds ≥ 0 (0 = off)".into());
        }
        let sim = &self.simulation;
        finite("simulation", &[sim.control_rate_hz, sim.max_time_s, sim.rest_tolerance, sim.settle_time])?;
        if !(sim.end_tolerance > 0.0 && sim.settle_time >= 0.0) {
            return Err("simulation: end_tolerance must be > 0 (m) and settle_time ≥ 0 (s)".into());
        }
        if sim.control_rate_hz <= 0.0 || sim.substeps == 0 || sim.max_time_s <= 0.0 {
            return Err("simulation: control_rate_hz, substeps and max_time_s must be > 0".into());
        }
        Ok(())
    }

    /// Joint count of the robot.
    pub fn joints(&self) -> usize {
        match self.robot.kind {
            RobotKind::Planar2 => 2,
            RobotKind::Anthropomorphic3 => 3,
            RobotKind::Urdf | RobotKind::Dh => self.robot.chain.as_ref().map_or(0, |c| c.len()),
        }
    }
}
