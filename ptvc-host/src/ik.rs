//! Cartesian paths on URDF arms: the tool's task at each s — its point, and optionally its
//! orientation (a 6D path, paper Section 8.4) or only its pitch — the numerical inverse
//! kinematics of that task, and the derivatives f′(s), f″(s) of the joint path it defines.
//!
//! - **Inverse kinematics.** Damped Newton steps on the task, q ← q + J⁺e, from a seed (the
//!   neighbouring grid point's solution, so the branch continues along the path), clamped to
//!   the joint limits.
//! - **Redundancy (Remark 3).** Where the arm has more joints than the task fixes (a 7-joint
//!   arm on a 6D path, a 6-joint arm on a 3D path), every step also moves in the task's null
//!   space toward a posture, (I − J⁺J)(q_posture − q). The solution is the point of the
//!   task's self-motion manifold nearest to the posture: a smooth f(s) that the path task
//!   alone does not determine, and that never disturbs the task (the null-space step has no
//!   task component).
//! - **Derivatives.** The task part is exact differential kinematics, J f′ = x′ and
//!   J f″ = x″ − J̇ f′; the null-space part (zero for a non-redundant arm) is the central
//!   difference of the solutions at s ± h.

use crate::geometry::{CartesianPath, PathPoint};
use crate::scenario::OrientationSpec;
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SVector, Vector3};
use ptvc_core::robot::{Robot, ToolFrame};

/// Newton iterations before the IK gives up.
const MAX_ITERATIONS: usize = 200;
/// Task residual (m, rad) at which the IK has converged: well below what the planner's
/// differences resolve (see [`DERIVATIVE_STEP`]).
pub const TASK_TOLERANCE: f64 = 1e-12;
/// Size of the null-space step (rad) at which the redundancy resolution has converged.
pub const NULL_TOLERANCE: f64 = 1e-11;
/// Largest joint step of one Newton iteration (rad): keeps the linearisation honest far
/// from the solution.
const MAX_STEP: f64 = 0.2;
/// Step h in s (m) of the central differences of the null-space part: their error is
/// O(h²) f‴ from the truncation and O(tolerance/h²) from the IK's convergence, both below
/// 1e-4 of f″ for paths whose features are ≥ 1 cm.
pub const DERIVATIVE_STEP: f64 = 1e-4;

/// The tool's orientation task at one s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Orientation {
    /// Not part of the task: the tool point only (3D).
    Free,
    /// R(s), with ω(s) = vee(R′Rᵀ) and ω′(s) in base axes: a 6D task.
    Pose {
        /// R(s).
        rotation: Matrix3<f64>,
        /// ω(s) (rad/m).
        omega: Vector3<f64>,
        /// ω′(s) (rad/m²).
        domega: Vector3<f64>,
    },
    /// The tool frame's axis `axis` with base-z component `sine` = sin(pitch): a 4D task.
    Pitch {
        /// Column of the tool rotation.
        axis: usize,
        /// sin(pitch).
        sine: f64,
    },
}

/// What the tool must do at one s of a Cartesian path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolTarget {
    /// The path point with its derivatives and frame.
    pub point: PathPoint,
    /// The orientation task.
    pub orientation: Orientation,
}

impl ToolTarget {
    /// Task dimension: 3, 4 or 6.
    pub fn dimension(&self) -> usize {
        match self.orientation {
            Orientation::Free => 3,
            Orientation::Pitch { .. } => 4,
            Orientation::Pose { .. } => 6,
        }
    }

    /// Target minus actual task coordinates at the tool frame: position error, then the
    /// rotation vector taking the tool to R(s) (base axes) or the pitch error.
    pub fn residual<const N: usize>(&self, tool: &ToolFrame<f64, N>) -> DVector<f64> {
        let dp = self.point.p - tool.position;
        let mut e = DVector::zeros(self.dimension());
        e.fixed_rows_mut::<3>(0).copy_from(&dp);
        match self.orientation {
            Orientation::Free => {}
            Orientation::Pose { rotation, .. } => {
                e.fixed_rows_mut::<3>(3).copy_from(&rotation_vector(&(rotation * tool.rotation.transpose())));
            }
            Orientation::Pitch { axis, sine } => e[3] = sine - tool.rotation[(2, axis)],
        }
        e
    }

    /// The task's Jacobian (dimension × N): the tool point's rows, then the angular
    /// velocity's rows (6D) or the pitch row, d(a_z)/dq_i = (ω_i × a)_z.
    pub fn jacobian<const N: usize>(&self, tool: &ToolFrame<f64, N>) -> DMatrix<f64> {
        let j = &tool.jacobian;
        let rows = self.dimension();
        DMatrix::from_fn(rows, N, |r, i| match (r, self.orientation) {
            (0..=2, _) | (3..=5, Orientation::Pose { .. }) => j[(r, i)],
            (_, Orientation::Pitch { axis, .. }) => {
                let w = Vector3::new(j[(3, i)], j[(4, i)], j[(5, i)]);
                w.cross(&tool.rotation.column(axis).into_owned()).z
            }
            _ => 0.0,
        })
    }

    /// The task coordinates' first and second derivatives along s: (p′, ω) and (p″, ω′),
    /// zero for the pitch, which is constant.
    pub fn rates(&self) -> (DVector<f64>, DVector<f64>) {
        let n = self.dimension();
        let (mut d1, mut d2) = (DVector::zeros(n), DVector::zeros(n));
        d1.fixed_rows_mut::<3>(0).copy_from(&self.point.d1);
        d2.fixed_rows_mut::<3>(0).copy_from(&self.point.d2);
        if let Orientation::Pose { omega, domega, .. } = self.orientation {
            d1.fixed_rows_mut::<3>(3).copy_from(&omega);
            d2.fixed_rows_mut::<3>(3).copy_from(&domega);
        }
        (d1, d2)
    }
}

/// The rotation vector θk of a rotation matrix, accurate to rounding at small angles (where
/// acos of the trace, as `Rotation3::scaled_axis` takes it, loses half the digits): θ from
/// atan2(‖vee(skew part)‖, (trace − 1)/2).
pub fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]) * 0.5;
    let sine = v.norm();
    let cosine = 0.5 * (m.trace() - 1.0);
    if sine < 1e-6 && cosine < 0.0 {
        // Near θ = π the skew part vanishes: take the axis from the symmetric part.
        return Rotation3::from_matrix_unchecked(*m).scaled_axis();
    }
    if sine == 0.0 {
        return Vector3::zeros();
    }
    v * (sine.atan2(cosine) / sine)
}

/// Position limits of the IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits<const N: usize> {
    /// Lower limits (rad).
    pub lower: SVector<f64, N>,
    /// Upper limits (rad).
    pub upper: SVector<f64, N>,
}

impl<const N: usize> JointLimits<N> {
    fn clamp(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        q.zip_zip_map(&self.lower, &self.upper, |x, lo, hi| x.clamp(lo, hi))
    }
}

/// The pseudo-inverse of a task Jacobian with full row rank (rows ≤ N): Jᵀ(JJᵀ)⁻¹ by a
/// Cholesky factorisation, or through the SVD where JJᵀ is not positive definite.
fn pseudo_inverse(j: &DMatrix<f64>) -> DMatrix<f64> {
    if let Some(c) = (j * j.transpose()).cholesky() {
        return j.transpose() * c.inverse();
    }
    j.clone().svd(true, true).pseudo_inverse(1e-12).unwrap_or_else(|_| DMatrix::zeros(j.ncols(), j.nrows()))
}

/// The smallest singular value of a task Jacobian.
fn smallest_singular_value(j: &DMatrix<f64>) -> f64 {
    j.singular_values().iter().copied().fold(f64::INFINITY, f64::min)
}

fn joint_vector<const N: usize>(v: &DVector<f64>) -> SVector<f64, N> {
    SVector::from_fn(|i, _| v[i])
}

fn dynamic<const N: usize>(v: &SVector<f64, N>) -> DVector<f64> {
    DVector::from_column_slice(v.as_slice())
}

/// Why the IK failed.
#[derive(Clone, Debug, PartialEq)]
pub enum IkFailure {
    /// The model has no tool frame.
    NoToolFrame,
    /// No convergence: out of reach, or held back by a joint limit (`limited` names the
    /// joints at a limit).
    NoSolution {
        /// Task residual left (m or rad).
        residual: f64,
        /// Joints (0-based) at a position limit.
        limited: Vec<usize>,
    },
    /// The task Jacobian is singular at the solution (smallest singular value).
    Singular(f64),
}

/// The joint angles that perform `target` (to [`TASK_TOLERANCE`]), from `seed`, with the
/// null space drawn to `posture`, inside `limits`.
pub fn solve<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    target: &ToolTarget,
    seed: &SVector<f64, N>,
    posture: &SVector<f64, N>,
    limits: &JointLimits<N>,
    singular_tolerance: f64,
) -> Result<SVector<f64, N>, IkFailure> {
    let mut q = limits.clamp(seed);
    let mut residual = f64::INFINITY;
    for _ in 0..MAX_ITERATIONS {
        let tool = robot.tool_frame(&q).ok_or(IkFailure::NoToolFrame)?;
        let e = target.residual(&tool);
        let j = target.jacobian(&tool);
        let pinv = pseudo_inverse(&j);
        let projector = DMatrix::identity(N, N) - &pinv * &j;
        let null = joint_vector::<N>(&(&projector * dynamic(&(posture - q))));
        residual = e.norm();
        if residual < TASK_TOLERANCE && null.norm() < NULL_TOLERANCE {
            let smallest = smallest_singular_value(&j);
            if smallest < singular_tolerance {
                return Err(IkFailure::Singular(smallest));
            }
            return Ok(q);
        }
        let mut step = joint_vector::<N>(&(&pinv * e)) + null;
        let size = step.amax();
        if size > MAX_STEP {
            step *= MAX_STEP / size;
        }
        q = limits.clamp(&(q + step));
    }
    let limited = (0..N)
        .filter(|&i| {
            let margin = 1e-9;
            q[i] <= limits.lower[i] + margin || q[i] >= limits.upper[i] - margin
        })
        .collect();
    Err(IkFailure::NoSolution { residual, limited })
}

/// f′ and f″ at a solution `q` of `target`: exact in the task (J f′ = x′, J f″ = x″ − J̇ f′),
/// plus the null-space part of `null_estimates`, estimates of f′ and f″ from differences of
/// neighbouring solutions (only their null-space projection is used; `None` for an arm the
/// task fixes completely).
pub fn derivatives<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    q: &SVector<f64, N>,
    target: &ToolTarget,
    null_estimates: Option<(SVector<f64, N>, SVector<f64, N>)>,
) -> Option<(SVector<f64, N>, SVector<f64, N>)> {
    let tool = robot.tool_frame(q)?;
    let j = target.jacobian(&tool);
    let pinv = pseudo_inverse(&j);
    let projector = DMatrix::identity(N, N) - &pinv * &j;
    let (x1, x2) = target.rates();
    let (null1, null2) = null_estimates.map_or((DVector::zeros(N), DVector::zeros(N)), |(a, b)| {
        (&projector * dynamic(&a), &projector * dynamic(&b))
    });
    let df = joint_vector::<N>(&(&pinv * x1 + null1));
    // J̇ f′ by a central difference of the task Jacobian along f′.
    let h = 1e-6;
    let jac_at = |qq: &SVector<f64, N>| robot.tool_frame(qq).map(|t| target.jacobian(&t));
    let jdot = (jac_at(&(q + df * h))? - jac_at(&(q - df * h))?) / (2.0 * h);
    let ddf = joint_vector::<N>(&(&pinv * (x2 - jdot * dynamic(&df)) + null2));
    Some((df, ddf))
}

/// An orientation law along a path of length L (the [`OrientationSpec`] made concrete).
#[derive(Clone, Debug, PartialEq)]
pub enum OrientationLaw {
    /// Free.
    Free,
    /// Keyframes at s_k (m) with rotations R_k; one keyframe = a constant orientation.
    Keyframes(Vec<(f64, Matrix3<f64>)>),
    /// The pitch task.
    Pitch {
        /// Tool axis.
        axis: usize,
        /// sin(pitch).
        sine: f64,
    },
}

/// URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
pub fn rpy(r: &[f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(r[0], r[1], r[2]).matrix()
}

impl OrientationLaw {
    /// The law of `spec` on a path of `length`; `start` is the tool's orientation at the IK
    /// seed, for a constant law without angles.
    pub fn new(spec: &OrientationSpec, length: f64, start: &Matrix3<f64>) -> Self {
        match spec {
            OrientationSpec::Free => OrientationLaw::Free,
            OrientationSpec::Constant { rpy: angles } => {
                OrientationLaw::Keyframes(vec![(0.0, angles.as_ref().map_or(*start, rpy))])
            }
            OrientationSpec::Keyframes { at, rpy: angles } => {
                OrientationLaw::Keyframes(at.iter().zip(angles).map(|(a, r)| (a * length, rpy(r))).collect())
            }
            OrientationSpec::Pitch { axis, pitch } => {
                OrientationLaw::Pitch { axis: axis.index(), sine: pitch.sin() }
            }
        }
    }

    /// The law fixes the whole orientation (a 6D path).
    pub fn is_pose(&self) -> bool {
        matches!(self, OrientationLaw::Keyframes(_))
    }

    /// The orientation task at s. Between keyframes k and k + 1, R(s) = Exp(u(t) r_k) R_k with
    /// r_k the rotation vector of R_{k+1} R_kᵀ, t the fraction of the interval and
    /// u = 10t³ − 15t⁴ + 6t⁵ (zero first and second derivative at both ends): ω = u′ r_k and
    /// ω′ = u″ r_k, continuous across keyframes.
    pub fn at(&self, s: f64) -> Orientation {
        match self {
            OrientationLaw::Free => Orientation::Free,
            OrientationLaw::Pitch { axis, sine } => Orientation::Pitch { axis: *axis, sine: *sine },
            OrientationLaw::Keyframes(keys) => {
                let zero = Vector3::zeros();
                let Some(k) = keys.windows(2).position(|w| s <= w[1].0).filter(|_| keys.len() > 1) else {
                    let last = keys.last().map_or(Matrix3::identity(), |k| k.1);
                    let first = keys.first().map_or(last, |k| k.1);
                    let rotation = if s <= keys.first().map_or(0.0, |k| k.0) { first } else { last };
                    return Orientation::Pose { rotation, omega: zero, domega: zero };
                };
                let ((s0, r0), (s1, r1)) = (keys[k], keys[k + 1]);
                let span = s1 - s0;
                let t = ((s - s0) / span).clamp(0.0, 1.0);
                let u = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
                let du = 30.0 * t * t * (1.0 - t) * (1.0 - t) / span;
                let ddu = 60.0 * t * (1.0 - t) * (1.0 - 2.0 * t) / (span * span);
                let r = rotation_vector(&(r1 * r0.transpose()));
                let rotation = Rotation3::from_scaled_axis(r * u).matrix() * r0;
                Orientation::Pose { rotation, omega: r * du, domega: r * ddu }
            }
        }
    }
}

/// The task at s of a Cartesian path with an orientation law.
pub fn target_at(path: &CartesianPath, law: &OrientationLaw, s: f64) -> ToolTarget {
    ToolTarget { point: path.at(s), orientation: law.at(s) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframe_law_has_the_derivatives_it_claims() {
        let a = rpy(&[0.1, -0.4, 0.7]);
        let b = rpy(&[-0.3, 0.2, 1.5]);
        let c = rpy(&[0.5, 0.1, -0.2]);
        let law = OrientationLaw::Keyframes(vec![(0.0, a), (0.4, b), (1.0, c)]);
        let pose = |s: f64| match law.at(s) {
            Orientation::Pose { rotation, omega, domega } => (rotation, omega, domega),
            _ => unreachable!(),
        };
        assert!((pose(0.0).0 - a).amax() < 1e-12 && (pose(0.4).0 - b).amax() < 1e-12);
        assert!((pose(1.0).0 - c).amax() < 1e-12);
        let h = 1e-6;
        for s in [0.05, 0.3, 0.39, 0.41, 0.7, 0.95] {
            let (r, w, dw) = pose(s);
            let rd = (pose(s + h).0 - pose(s - h).0) / (2.0 * h);
            let skew = rd * r.transpose();
            let w_fd = Vector3::new(skew[(2, 1)], skew[(0, 2)], skew[(1, 0)]);
            assert!((w - w_fd).amax() < 1e-7, "ω at {s}: {w} vs {w_fd}");
            let dw_fd = (pose(s + h).1 - pose(s - h).1) / (2.0 * h);
            assert!((dw - dw_fd).amax() < 1e-6, "ω′ at {s}");
        }
        // C¹ in ω across the keyframe: both sides tend to 0.
        assert!(pose(0.4 - 1e-9).1.amax() < 1e-6 && pose(0.4 + 1e-9).1.amax() < 1e-6);
    }
}
