//! The host's view of a robot: the core model (f64) plus closed-form inverse kinematics, the
//! f32 copy the firmware runs, and the building of models from a scenario.

use crate::ik::{self, IkFailure, JointLimits, Orientation, ToolTarget, DERIVATIVE_STEP};
use crate::joint_path::SINGULAR_TOLERANCE;
use crate::scenario::{Elbow, IkConfig, LinkSpec, RobotKind, RobotSpec, Shoulder};
use crate::Error;
use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};
use ptvc_core::robot::{
    Anthropomorphic3, Dynamics, JointMatrix, JointVector, MomentumRegressor, Parameters, Planar2,
    PositionJacobian, Robot, SerialChain, ToolFrame,
};

/// Runs `$body` with `$arm` bound to the nominal robot of a scenario, whatever its kind and
/// joint count: the one dispatcher over robot kinds (`with_arm!(scenario, arm => …)`). The
/// body's value is the macro's; `?` in it returns from the enclosing function.
#[macro_export]
macro_rules! with_arm {
    ($scenario:expr, $arm:ident => $body:expr) => {
        match $scenario.robot.kind {
            $crate::scenario::RobotKind::Planar2 => {
                let $arm = $crate::arm::planar2(&$scenario.robot)?;
                $body
            }
            $crate::scenario::RobotKind::Anthropomorphic3 => {
                let $arm = $crate::arm::anthropomorphic3(&$scenario.robot)?;
                $body
            }
            $crate::scenario::RobotKind::Urdf | $crate::scenario::RobotKind::Dh => match $scenario.joints() {
                2 => {
                    let $arm = $crate::arm::chain::<2>(&$scenario)?;
                    $body
                }
                3 => {
                    let $arm = $crate::arm::chain::<3>(&$scenario)?;
                    $body
                }
                4 => {
                    let $arm = $crate::arm::chain::<4>(&$scenario)?;
                    $body
                }
                5 => {
                    let $arm = $crate::arm::chain::<5>(&$scenario)?;
                    $body
                }
                6 => {
                    let $arm = $crate::arm::chain::<6>(&$scenario)?;
                    $body
                }
                7 => {
                    let $arm = $crate::arm::chain::<7>(&$scenario)?;
                    $body
                }
                n => {
                    return Err($crate::Error::Input(format!(
                        "a serial chain of {n} joints: the model takes 2 to 7"
                    ))
                    .into())
                }
            },
        }
    };
}

/// [`with_arm!`] for the paper's two robots only: a URDF or DH scenario is an input error.
/// For code (tests, tools) about the paper's arms, which need not build every chain size.
#[macro_export]
macro_rules! with_paper_arm {
    ($scenario:expr, $arm:ident => $body:expr) => {
        match $scenario.robot.kind {
            $crate::scenario::RobotKind::Planar2 => {
                let $arm = $crate::arm::planar2(&$scenario.robot)?;
                $body
            }
            $crate::scenario::RobotKind::Anthropomorphic3 => {
                let $arm = $crate::arm::anthropomorphic3(&$scenario.robot)?;
                $body
            }
            $crate::scenario::RobotKind::Urdf | $crate::scenario::RobotKind::Dh => {
                return Err($crate::Error::Input("this needs one of the paper's two robots".into()).into())
            }
        }
    };
}

/// A robot the host can plan for.
pub trait Arm<const N: usize>: Robot<f64, N> + Copy + Send + Sync + 'static {
    /// The kind's name, as scenarios and the firmware's features spell it.
    const NAME: &'static str;
    /// The same model in f32, as the firmware runs it.
    type F32: Robot<f32, N> + Copy;
    /// The f32 copy.
    fn to_f32(&self) -> Self::F32;
    /// What a board built for this kind needs in its model sector besides the table: the
    /// chain's image for a URDF or DH arm (`SerialChain::write_image`), nothing for the
    /// paper's robots, whose boards have their model built in.
    fn board_image(&self) -> Option<Vec<u8>> {
        None
    }
    /// f(s), f′(s), f″(s) of a Cartesian path: the inverse kinematics of the tool's task
    /// `target(s)` (a path of length `length`), its angles unwrapped within π of `near` (the
    /// neighbouring sample) or, without one, from the configured seed; then its derivatives.
    fn path_point(
        &self,
        target: &dyn Fn(f64) -> ToolTarget,
        s: f64,
        length: f64,
        config: &IkConfig,
        near: Option<&SVector<f64, N>>,
    ) -> Result<JointPoint<N>, Error>;
    /// The model holding a point mass `mass` at `offset` in the tool frame, if the model can
    /// carry one.
    fn with_payload(&self, _mass: f64, _offset: &Vector3<f64>) -> Option<Self> {
        None
    }
    /// The model with other link masses (the "true" robot).
    fn with_masses(&self, masses: &[f64]) -> Self;
    /// The model of a scenario's robot section.
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error>;
    /// Link masses.
    fn masses(&self) -> Vec<f64>;
}

/// f, f′, f″ at one s.
pub type JointPoint<const N: usize> = (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>);

fn unwrap_near<const N: usize>(q: &mut SVector<f64, N>, near: &SVector<f64, N>) {
    use std::f64::consts::TAU;
    for i in 0..N {
        q[i] -= ((q[i] - near[i]) / TAU).round() * TAU;
    }
}

/// [`Arm::path_point`] of an arm with closed-form inverse kinematics of its tool point.
fn closed_form_point<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    target: &ToolTarget,
    s: f64,
    near: Option<&SVector<f64, N>>,
    ik: impl Fn(&Vector3<f64>) -> Option<SVector<f64, N>>,
) -> Result<JointPoint<N>, Error> {
    let point = &target.point;
    if target.orientation != Orientation::Free {
        return Err(Error::Input("a tool orientation along the path needs a URDF arm".into()));
    }
    let mut q = ik(&point.p).ok_or_else(|| {
        Error::Plan(format!("path point {:?} at s = {s:.4} m is out of reach", point.p.as_slice()))
    })?;
    if let Some(n) = near {
        unwrap_near(&mut q, n);
    }
    let singular = || Error::Plan(format!("the path passes through a kinematic singularity at s = {s:.4}"));
    if jacobian_conditioning(robot, &q) < SINGULAR_TOLERANCE {
        return Err(singular());
    }
    let (df, ddf) = joint_derivatives(robot, &q, &point.d1, &point.d2).ok_or_else(singular)?;
    Ok((q, df, ddf))
}

/// Angles of a two-link planar chain (lengths a, b) reaching (x, y): (θ1, θ2), θ2 with the
/// elbow's sign.
fn two_link(x: f64, y: f64, a: f64, b: f64, elbow: Elbow) -> Option<(f64, f64)> {
    let c2 = (x * x + y * y - a * a - b * b) / (2.0 * a * b);
    if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&c2) {
        return None;
    }
    let c2 = c2.clamp(-1.0, 1.0);
    let s2 = (1.0 - c2 * c2).sqrt() * if elbow == Elbow::Positive { 1.0 } else { -1.0 };
    let t2 = s2.atan2(c2);
    let t1 = y.atan2(x) - (b * s2).atan2(a + b * c2);
    Some((t1, t2))
}

/// Closed-form inverse kinematics of the planar arm's tool point; `None` out of reach.
pub fn planar2_ik(arm: &Planar2<f64>, p: &Vector3<f64>, config: &IkConfig) -> Option<SVector<f64, 2>> {
    if p.z.abs() > 1e-9 {
        return None;
    }
    two_link(p.x, p.y, arm.l1, arm.l2, config.elbow).map(|(a, b)| Vector2::new(a, b))
}

/// Closed-form inverse kinematics of the anthropomorphic arm's tool point; `None` out of
/// reach or on the shoulder axis.
pub fn anthropomorphic3_ik(
    arm: &Anthropomorphic3<f64>,
    p: &Vector3<f64>,
    config: &IkConfig,
) -> Option<SVector<f64, 3>> {
    let rho = (p.x * p.x + p.y * p.y).sqrt();
    if rho < 1e-9 {
        return None; // on the shoulder axis: q1 undefined
    }
    let (q1, rho) = match config.shoulder {
        Shoulder::Front => (p.y.atan2(p.x), rho),
        Shoulder::Back => ((-p.y).atan2(-p.x), -rho),
    };
    two_link(rho, p.z, arm.a2, arm.a3, config.elbow).map(|(q2, q3)| Vector3::new(q1, q2, q3))
}

impl Arm<2> for Planar2<f64> {
    const NAME: &'static str = "planar2";
    type F32 = Planar2<f32>;
    fn to_f32(&self) -> Planar2<f32> {
        self.cast()
    }
    fn path_point(
        &self,
        target: &dyn Fn(f64) -> ToolTarget,
        s: f64,
        _length: f64,
        config: &IkConfig,
        near: Option<&SVector<f64, 2>>,
    ) -> Result<JointPoint<2>, Error> {
        closed_form_point(self, &target(s), s, near, |p| planar2_ik(self, p, config))
    }
    fn with_masses(&self, m: &[f64]) -> Self {
        Planar2 { m1: m[0], m2: m[1], ..*self }
    }
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error> {
        planar2(spec)
    }
    fn masses(&self) -> Vec<f64> {
        vec![self.m1, self.m2]
    }
}

impl Arm<3> for Anthropomorphic3<f64> {
    const NAME: &'static str = "anthropomorphic3";
    type F32 = Anthropomorphic3<f32>;
    fn to_f32(&self) -> Anthropomorphic3<f32> {
        self.cast()
    }
    fn path_point(
        &self,
        target: &dyn Fn(f64) -> ToolTarget,
        s: f64,
        _length: f64,
        config: &IkConfig,
        near: Option<&SVector<f64, 3>>,
    ) -> Result<JointPoint<3>, Error> {
        closed_form_point(self, &target(s), s, near, |p| anthropomorphic3_ik(self, p, config))
    }
    fn with_masses(&self, m: &[f64]) -> Self {
        Anthropomorphic3 { m2: m[1], m3: m[2], ..*self }
    }
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error> {
        anthropomorphic3(spec)
    }
    fn masses(&self) -> Vec<f64> {
        vec![0.0, self.m2, self.m3]
    }
}

/// Builds the planar model from a scenario's robot section.
pub fn planar2(spec: &RobotSpec) -> Result<Planar2<f64>, Error> {
    if spec.kind != RobotKind::Planar2 || spec.links.len() != 2 {
        return Err(Error::Input("robot is not a planar2 with 2 links".into()));
    }
    let (a, b) = (&spec.links[0], &spec.links[1]);
    Ok(Planar2 {
        l1: a.length,
        l2: b.length,
        m1: a.mass,
        m2: b.mass,
        c1: a.com,
        c2: b.com,
        i1: inertia1(a),
        i2: inertia1(b),
        g: spec.gravity,
    })
}

fn inertia1(l: &LinkSpec) -> f64 {
    l.inertia.first().copied().unwrap_or(0.0)
}

fn inertia3(l: &LinkSpec) -> [f64; 3] {
    [0, 1, 2].map(|i| l.inertia.get(i).copied().unwrap_or(0.0))
}

/// Builds the anthropomorphic model from a scenario's robot section.
pub fn anthropomorphic3(spec: &RobotSpec) -> Result<Anthropomorphic3<f64>, Error> {
    if spec.kind != RobotKind::Anthropomorphic3 || spec.links.len() != 3 {
        return Err(Error::Input("robot is not an anthropomorphic3 with 3 links".into()));
    }
    let (l1, l2, l3) = (&spec.links[0], &spec.links[1], &spec.links[2]);
    Ok(Anthropomorphic3 {
        a2: l2.length,
        a3: l3.length,
        m2: l2.mass,
        m3: l3.mass,
        c2: l2.com,
        c3: l3.com,
        inertia1: inertia3(l1),
        inertia2: inertia3(l2),
        inertia3: inertia3(l3),
        g: spec.gravity,
    })
}

/// Smallest singular value of J(q) (m): how far the arm is from a singularity.
pub fn jacobian_conditioning<R: Robot<f64, N>, const N: usize>(robot: &R, q: &SVector<f64, N>) -> f64 {
    let j: SMatrix<f64, 3, N> = robot.position_jacobian(q);
    let jd = nalgebra::DMatrix::from_column_slice(3, N, j.as_slice());
    jd.singular_values().iter().copied().take(N.min(3)).fold(f64::INFINITY, f64::min)
}

/// Differential inverse kinematics along a path: f′ = J⁺ p′ and f″ = J⁺(p″ − J̇ f′), with
/// J⁺ = (JᵀJ)⁻¹Jᵀ and J̇ f′ = (d/ds J) f′ by a central difference along f′.
pub fn joint_derivatives<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    q: &SVector<f64, N>,
    d1: &Vector3<f64>,
    d2: &Vector3<f64>,
) -> Option<(SVector<f64, N>, SVector<f64, N>)> {
    let j = robot.position_jacobian(q);
    let jtj = nalgebra::DMatrix::from_column_slice(N, N, (j.transpose() * j).as_slice());
    let inv = jtj.try_inverse()?;
    let pinv = |v: &Vector3<f64>| -> SVector<f64, N> {
        let r = j.transpose() * v;
        let rd = nalgebra::DVector::from_column_slice(r.as_slice());
        SVector::<f64, N>::from_column_slice((&inv * rd).as_slice())
    };
    let df = pinv(d1);
    let h = 1e-6;
    let jdot = (robot.position_jacobian(&(q + df * h)) - robot.position_jacobian(&(q - df * h))) / (2.0 * h);
    let ddf = pinv(&(d2 - jdot * df));
    Some((df, ddf))
}

/// A revolute serial chain read from a URDF, with its joint position limits for the IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainArm<const N: usize> {
    /// The model.
    pub chain: SerialChain<f64, N>,
    /// The joints' position limits.
    pub limits: JointLimits<N>,
}

/// The URDF arm of a scenario (loaded with it), with N joints.
pub fn chain<const N: usize>(scenario: &crate::scenario::Scenario) -> Result<ChainArm<N>, Error> {
    ChainArm::from_spec(&scenario.robot)
}

impl<const N: usize> Robot<f64, N> for ChainArm<N> {
    fn mass_matrix(&self, q: &JointVector<f64, N>) -> JointMatrix<f64, N> {
        self.chain.mass_matrix(q)
    }
    fn coriolis_matrix(&self, q: &JointVector<f64, N>, qd: &JointVector<f64, N>) -> JointMatrix<f64, N> {
        self.chain.coriolis_matrix(q, qd)
    }
    fn friction_matrix(&self, q: &JointVector<f64, N>) -> JointMatrix<f64, N> {
        self.chain.friction_matrix(q)
    }
    fn gravity(&self, q: &JointVector<f64, N>) -> JointVector<f64, N> {
        self.chain.gravity(q)
    }
    fn tool_position(&self, q: &JointVector<f64, N>) -> Vector3<f64> {
        self.chain.tool_position(q)
    }
    fn position_jacobian(&self, q: &JointVector<f64, N>) -> PositionJacobian<f64, N> {
        self.chain.position_jacobian(q)
    }
    fn fingerprint(&self) -> u32 {
        self.chain.fingerprint()
    }
    fn parameters(&self) -> Parameters<f64> {
        self.chain.parameters()
    }
    fn set_parameters(&mut self, theta: &Parameters<f64>) {
        self.chain.set_parameters(theta)
    }
    fn project_parameters(&self, theta: &mut Parameters<f64>) {
        self.chain.project_parameters(theta)
    }
    fn momentum_regressor(
        &self,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
    ) -> MomentumRegressor<f64, N> {
        self.chain.momentum_regressor(q, qd)
    }
    fn dynamics(&self, q: &JointVector<f64, N>, qd: &JointVector<f64, N>) -> Dynamics<f64, N> {
        self.chain.dynamics(q, qd)
    }
    fn kinematics(&self, q: &JointVector<f64, N>) -> (Vector3<f64>, PositionJacobian<f64, N>) {
        self.chain.kinematics(q)
    }
    fn dynamics_and_kinematics(
        &self,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
    ) -> (Dynamics<f64, N>, Vector3<f64>, PositionJacobian<f64, N>) {
        self.chain.dynamics_and_kinematics(q, qd)
    }
    fn inverse_dynamics(
        &self,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
        qdd: &JointVector<f64, N>,
    ) -> JointVector<f64, N> {
        self.chain.inverse_dynamics(q, qd, qdd)
    }
    fn tool_frame(&self, q: &JointVector<f64, N>) -> Option<ToolFrame<f64, N>> {
        self.chain.tool_frame(q)
    }
    fn dynamics_and_tool_frame(
        &self,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
    ) -> Option<(Dynamics<f64, N>, ToolFrame<f64, N>)> {
        self.chain.dynamics_and_tool_frame(q, qd)
    }
}

impl<const N: usize> ChainArm<N> {
    /// The IK of one target, with a message naming s on failure.
    fn solve(
        &self,
        target: &ToolTarget,
        s: f64,
        seed: &SVector<f64, N>,
        posture: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, Error> {
        ik::solve(self, target, seed, posture, &self.limits, SINGULAR_TOLERANCE).map_err(|f| {
            Error::Plan(match f {
                IkFailure::NoToolFrame => "the model has no tool frame".into(),
                IkFailure::NoSolution { residual, limited } if limited.is_empty() => format!(
                    "the inverse kinematics finds no solution at s = {s:.4} m (point {:?}; residual {residual:.2e}): out of reach",
                    target.point.p.as_slice()
                ),
                IkFailure::NoSolution { residual, limited } => format!(
                    "the inverse kinematics finds no solution at s = {s:.4} m (point {:?}; residual {residual:.2e}) within the joint limits: joint(s) {:?} at a limit",
                    target.point.p.as_slice(),
                    limited.iter().map(|i| i + 1).collect::<Vec<_>>()
                ),
                IkFailure::Singular(sv) => format!(
                    "the path passes through a kinematic singularity at s = {s:.4} m (smallest singular value {sv:.1e})"
                ),
            })
        })
    }
}

impl<const N: usize> Arm<N> for ChainArm<N> {
    const NAME: &'static str = "urdf";
    type F32 = SerialChain<f32, N>;
    fn to_f32(&self) -> SerialChain<f32, N> {
        self.chain.cast()
    }
    fn board_image(&self) -> Option<Vec<u8>> {
        let mut image = vec![0; SerialChain::<f64, N>::IMAGE_BYTES];
        self.chain.write_image(&mut image)?;
        Some(image)
    }
    fn path_point(
        &self,
        target: &dyn Fn(f64) -> ToolTarget,
        s: f64,
        length: f64,
        config: &IkConfig,
        near: Option<&SVector<f64, N>>,
    ) -> Result<JointPoint<N>, Error> {
        let vector = |v: &Option<Vec<f64>>| v.as_ref().map(|v| SVector::<f64, N>::from_fn(|i, _| v[i]));
        let seed = vector(&config.seed)
            .ok_or_else(|| Error::Input("a Cartesian path on a URDF arm needs ik.seed".into()))?;
        let posture = vector(&config.posture).unwrap_or(seed);
        let here = target(s);
        let q = self.solve(&here, s, near.unwrap_or(&seed), &posture)?;
        // The null-space part of f′, f″ from neighbouring solutions (none if the task fixes
        // every joint).
        let estimates = if here.dimension() < N {
            let h = DERIVATIVE_STEP.min(length / 4.0);
            let at = |x: f64| self.solve(&target(x), x, &q, &posture);
            Some(if s - h < 0.0 {
                let (a, b) = (at(s + h)?, at(s + 2.0 * h)?);
                ((a * 4.0 - q * 3.0 - b) / (2.0 * h), (q - a * 2.0 + b) / (h * h))
            } else if s + h > length {
                let (a, b) = (at(s - h)?, at(s - 2.0 * h)?);
                ((q * 3.0 - a * 4.0 + b) / (2.0 * h), (q - a * 2.0 + b) / (h * h))
            } else {
                let (a, b) = (at(s - h)?, at(s + h)?);
                ((b - a) / (2.0 * h), (a - q * 2.0 + b) / (h * h))
            })
        } else {
            None
        };
        let (df, ddf) = ik::derivatives(self, &q, &here, estimates).ok_or_else(|| {
            Error::Plan(format!("the path passes through a kinematic singularity at s = {s:.4}"))
        })?;
        Ok((q, df, ddf))
    }
    fn with_masses(&self, masses: &[f64]) -> Self {
        let mut arm = *self;
        arm.chain = arm
            .chain
            .with_joints(|joints| {
                for (j, &m) in joints.iter_mut().zip(masses) {
                    // The same shape, denser: the inertia scales with the mass.
                    if j.mass > 0.0 {
                        j.inertia *= m / j.mass;
                    }
                    j.mass = m;
                }
            })
            .expect("masses change nothing SerialChain::new checks");
        arm
    }
    fn with_payload(&self, mass: f64, offset: &Vector3<f64>) -> Option<Self> {
        let mut arm = *self;
        let at = arm.chain.tool_translation() + arm.chain.tool_rotation() * offset;
        let last = *arm.chain.joints().last()?;
        let total = last.mass + mass;
        if total <= 0.0 {
            return Some(arm);
        }
        let com = (last.com * last.mass + at * mass) / total;
        let shift =
            |d: Vector3<f64>, m: f64| (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m;
        let inertia = last.inertia + shift(last.com - com, last.mass) + shift(at - com, mass);
        arm.chain = arm
            .chain
            .with_joints(|joints| {
                if let Some(j) = joints.last_mut() {
                    (j.inertia, j.com, j.mass) = (inertia, com, total);
                }
            })
            .expect("a payload changes nothing SerialChain::new checks");
        Some(arm)
    }
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error> {
        let description = spec
            .chain
            .as_ref()
            .ok_or_else(|| Error::Input("the URDF arm was not loaded with its scenario".into()))?;
        let arm = description.arm::<N>(spec.gravity).map_err(Error::Input)?;
        let chain = match &spec.armature {
            Some(a) if a.len() == N => arm
                .chain
                .with_armature(&SVector::from_column_slice(a))
                .map_err(|e| Error::Input(format!("robot.armature: {e}")))?,
            Some(a) => {
                return Err(Error::Input(format!(
                    "robot.armature needs {N} values (one per joint), has {}",
                    a.len()
                )))
            }
            None => arm.chain,
        };
        Ok(ChainArm { chain, limits: JointLimits { lower: arm.lower, upper: arm.upper } })
    }
    fn masses(&self) -> Vec<f64> {
        self.chain.joints().iter().map(|j| j.mass).collect()
    }
}
