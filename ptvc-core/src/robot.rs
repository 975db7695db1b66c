//! Robot models: the one trait that planner (host, f64), controller (core, f32/f64) and plant
//! (sim, true parameters) all use, the paper's two manipulators in closed form, and a generic
//! revolute serial chain (URDF-style) by recursive Newton–Euler and composite rigid bodies.
//!
//! The dynamics have the form of the paper's (24): τ = M(q) q̈ + C(q, q̇) q̇ + D(q) q̇ + G(q).

mod anthropomorphic3;
mod chain;
mod planar2;

pub use anthropomorphic3::Anthropomorphic3;
pub use chain::{ChainError, ChainImageError, ChainJoint, SerialChain, CHAIN_IMAGE_MAGIC};
pub use planar2::Planar2;

/// Keeps `x` at or above `floor` (the projection's lower bounds).
fn at_least<T: Real>(x: &mut T, floor: T) {
    *x = (*x).larger(floor);
}

use crate::scalar::Real;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Joint-space vector.
pub type JointVector<T, const N: usize> = SVector<T, N>;
/// Joint-space square matrix.
pub type JointMatrix<T, const N: usize> = SMatrix<T, N, N>;
/// Position Jacobian of the tool point (3 × N).
pub type PositionJacobian<T, const N: usize> = SMatrix<T, 3, N>;

/// The tool frame at one state, for paths that fix the tool's orientation as well as its
/// position (6D paths, paper Section 8.4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolFrame<T: Real, const N: usize> {
    /// Origin of the tool frame (the tool point) in the base frame (m).
    pub position: Vector3<T>,
    /// Orientation of the tool frame in the base frame.
    pub rotation: Matrix3<T>,
    /// Geometric Jacobian: rows 0–2 the tool point's linear velocity, rows 3–5 the tool's
    /// angular velocity, both in base axes, per unit joint rate.
    pub jacobian: SMatrix<T, 6, N>,
}

/// The most dynamic parameters a model exposes for adaptation ([`Robot::parameters`]).
pub const MAX_PARAMETERS: usize = 10;

/// The dynamic parameters θ of a model that enter (24) linearly, τ = Y(q, q̇, q̈) θ, for online
/// adaptation ([`crate::adaptation`]). The paper's two arms expose per link its mass m, first
/// moment h = m c and inertias about the joint J = I + m c², reduced to the combinations their
/// dynamics depend on (their base parameters); a [`SerialChain`] of N ≤ 7 joints exposes N + 3:
/// a scale of every link but the last and the last link's mass and first moment.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parameters<T> {
    /// θ; entries from `len` on are zero.
    pub values: [T; MAX_PARAMETERS],
    /// A magnitude per parameter in its own unit (kg, kg m, kg m²): how far an error of the
    /// model is measured, e.g. m·l for a first moment of a link of mass m and length l.
    pub scales: [T; MAX_PARAMETERS],
    /// Parameters used (0: the model cannot be adapted).
    pub len: usize,
    /// Bit j set: θ_j belongs to the last link, which a payload at the tool changes.
    pub last_link: u16,
    /// Bit j set: θ_j is a mass (or a size every part of one body scales with). A model's
    /// error and a payload do not take a body's mass below [`AdaptationConfig::range`]`[0]`
    /// times the model's, whatever the scale the parameter is measured by (the last link's
    /// mass is measured by the arm's, to leave room for a payload).
    ///
    /// [`AdaptationConfig::range`]: crate::adaptation::AdaptationConfig::range
    #[cfg_attr(feature = "serde", serde(default))]
    pub masses: u16,
}

impl<T: Real> Parameters<T> {
    /// No adaptable parameters.
    pub fn none() -> Self {
        Parameters {
            values: [T::zero(); MAX_PARAMETERS],
            scales: [T::one(); MAX_PARAMETERS],
            len: 0,
            last_link: 0,
            masses: 0,
        }
    }
}

/// The regressor of the generalised momentum and of its drift, column j for θ_j:
/// p = M(q) q̇ = Σ θ_j `momentum`_j and Cᵀ(q, q̇) q̇ − G(q) = Σ θ_j `drift`_j, so that the
/// dynamics (24) in momentum form, ṗ = τ + Cᵀq̇ − G, are linear in θ and need no q̈.
/// Columns from [`Parameters::len`] on are zero.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumRegressor<T: Real, const N: usize> {
    /// ∂p/∂θ (N × [`MAX_PARAMETERS`]).
    pub momentum: SMatrix<T, N, MAX_PARAMETERS>,
    /// ∂(Cᵀq̇ − G)/∂θ; row i is ½ q̇ᵀ (∂M_j/∂q_i) q̇ − G_j,i.
    pub drift: SMatrix<T, N, MAX_PARAMETERS>,
    /// The momentum no parameter carries, known in full: the drives' reflected rotor inertia
    /// times q̇ ([`crate::robot::SerialChain::with_armature`]); p = Σ θ_j `momentum`_j + `known`.
    pub known: JointVector<T, N>,
}

impl<T: Real, const N: usize> MomentumRegressor<T, N> {
    /// All columns zero.
    pub fn zeros() -> Self {
        MomentumRegressor { momentum: SMatrix::zeros(), drift: SMatrix::zeros(), known: JointVector::zeros() }
    }
}

/// The inertia matrix and the velocity/gravity terms of (24) at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dynamics<T: Real, const N: usize> {
    /// M(q).
    pub mass: JointMatrix<T, N>,
    /// C(q, q̇) q̇ + D(q) q̇ + G(q): everything in (24) but the inertial term.
    pub bias: JointVector<T, N>,
}

/// A rigid manipulator with N joints: dynamics (24), tool-point kinematics and Jacobian.
///
/// Every method is allocation-free, panic-free and does a fixed amount of work.
pub trait Robot<T: Real, const N: usize> {
    /// Inertia matrix M(q), symmetric positive definite.
    fn mass_matrix(&self, q: &JointVector<T, N>) -> JointMatrix<T, N>;
    /// Coriolis/centripetal matrix C(q, q̇) built from the Christoffel symbols of M, so that
    /// Ṁ − 2C is skew-symmetric.
    fn coriolis_matrix(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> JointMatrix<T, N>;
    /// Viscous friction matrix D(q) of (24); zero unless a model says otherwise.
    fn friction_matrix(&self, _q: &JointVector<T, N>) -> JointMatrix<T, N> {
        JointMatrix::zeros()
    }
    /// Gravity vector G(q).
    fn gravity(&self, q: &JointVector<T, N>) -> JointVector<T, N>;
    /// Tool point x = FK(q) in the base frame (planar robots put 0 in z).
    fn tool_position(&self, q: &JointVector<T, N>) -> Vector3<T>;
    /// Position Jacobian J(q) = ∂FK/∂q (3 × N).
    fn position_jacobian(&self, q: &JointVector<T, N>) -> PositionJacobian<T, N>;
    /// A 32-bit fingerprint of the model's kind and parameters, written into tables so that a
    /// table planned for one robot is refused by a tracker built for another. Computed from
    /// the parameters rounded to `f32`, so the f32 and f64 builds of one robot agree.
    fn fingerprint(&self) -> u32;

    /// The model's linearly entering dynamic parameters, for online adaptation; none unless
    /// the model says otherwise (then adaptation is refused, see [`crate::adaptation`]).
    fn parameters(&self) -> Parameters<T> {
        Parameters::none()
    }
    /// Sets the parameters (as [`Robot::parameters`] returns them, possibly changed): the
    /// model's dynamics from then on are those of θ. Models without parameters ignore it.
    fn set_parameters(&mut self, _theta: &Parameters<T>) {}
    /// Moves θ into the set of physically consistent parameters this model can represent
    /// with M(q) positive definite (e.g. J ≥ h²/m for a link whose mass is a parameter).
    fn project_parameters(&self, _theta: &mut Parameters<T>) {}
    /// The momentum regressor at (q, q̇) ([`MomentumRegressor`]); zero unless the model has
    /// parameters.
    fn momentum_regressor(&self, _q: &JointVector<T, N>, _qd: &JointVector<T, N>) -> MomentumRegressor<T, N> {
        MomentumRegressor::zeros()
    }

    /// The drift of the generalised momentum p = M(q) q̇ besides the applied torque,
    /// Cᵀ(q, q̇) q̇ − G(q) (ṗ = τ + Cᵀq̇ − G, what the momentum observer integrates). Models
    /// may override it with a form that does not build C.
    #[inline]
    fn momentum_drift(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> JointVector<T, N> {
        self.coriolis_matrix(q, qd).transpose() * qd - self.gravity(q)
    }

    /// M(q) and C q̇ + D q̇ + G together. Models may override it to share trigonometry.
    fn dynamics(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> Dynamics<T, N> {
        let bias = self.coriolis_matrix(q, qd) * qd + self.friction_matrix(q) * qd + self.gravity(q);
        Dynamics { mass: self.mass_matrix(q), bias }
    }

    /// Tool point and position Jacobian together. Models may override it to share
    /// trigonometry; the result equals `(tool_position(q), position_jacobian(q))`.
    fn kinematics(&self, q: &JointVector<T, N>) -> (Vector3<T>, PositionJacobian<T, N>) {
        (self.tool_position(q), self.position_jacobian(q))
    }

    /// The tool frame's pose and 6 × N Jacobian, for 6D paths; `None` (the default) for
    /// models that only know a tool point (the paper's two arms).
    fn tool_frame(&self, _q: &JointVector<T, N>) -> Option<ToolFrame<T, N>> {
        None
    }

    /// The tool frame's orientation alone (as [`Robot::tool_frame`] gives it); models may
    /// override it to skip the rest.
    fn tool_orientation(&self, q: &JointVector<T, N>) -> Option<Matrix3<T>> {
        self.tool_frame(q).map(|t| t.rotation)
    }

    /// [`Robot::dynamics`] and [`Robot::tool_frame`] at one state, as the PTVC tick on a 6D
    /// path needs them. Models may override it to share work between the two.
    fn dynamics_and_tool_frame(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
    ) -> Option<(Dynamics<T, N>, ToolFrame<T, N>)> {
        let frame = self.tool_frame(q)?;
        Some((self.dynamics(q, qd), frame))
    }

    /// [`Robot::dynamics`] and [`Robot::kinematics`] at one state, as the PTVC tick needs
    /// them. Models may override it to share trigonometry between the two.
    fn dynamics_and_kinematics(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
    ) -> (Dynamics<T, N>, Vector3<T>, PositionJacobian<T, N>) {
        let (x, jac) = self.kinematics(q);
        (self.dynamics(q, qd), x, jac)
    }

    /// Inverse dynamics (24): τ = M q̈ + C q̇ + D q̇ + G.
    fn inverse_dynamics(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
        qdd: &JointVector<T, N>,
    ) -> JointVector<T, N> {
        let d = self.dynamics(q, qd);
        d.mass * qdd + d.bias
    }
}

/// C(q, q̇) from the partial derivatives of M: C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) q̇_k
/// (Christoffel symbols of the first kind). `dm[k]` is ∂M/∂q_k. For models defined outside
/// the core that write M in closed form.
pub fn christoffel<T: Real, const N: usize>(
    dm: &[JointMatrix<T, N>; N],
    qd: &JointVector<T, N>,
) -> JointMatrix<T, N> {
    let half = T::of(0.5);
    JointMatrix::from_fn(|i, j| {
        let mut c = T::zero();
        for (k, dmk) in dm.iter().enumerate() {
            c += half * (dmk[(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * qd[k];
        }
        c
    })
}

/// CRC-32 fingerprint of a model: a kind tag and its parameters as little-endian `f32`, so
/// that the f32 and f64 builds of one model agree. For [`Robot::fingerprint`] of models
/// defined outside the core.
pub fn fingerprint_of<T: Real>(kind: &[u8], params: &[T]) -> u32 {
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    let mut digest = crc.digest();
    digest.update(kind);
    for p in params {
        digest.update(&(p.to_f64() as f32).to_le_bytes());
    }
    digest.finalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3 as V3};
    use proptest::prelude::*;

    /// ∂/∂t of M along q̇ by central differences.
    fn mass_rate<R: Robot<f64, N>, const N: usize>(
        r: &R,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
    ) -> JointMatrix<f64, N> {
        let h = 1e-6;
        (r.mass_matrix(&(q + qd * h)) - r.mass_matrix(&(q - qd * h))) / (2.0 * h)
    }

    fn check_properties<R: Robot<f64, N>, const N: usize>(
        r: &R,
        q: JointVector<f64, N>,
        qd: JointVector<f64, N>,
    ) {
        let m = r.mass_matrix(&q);
        assert!((m - m.transpose()).amax() < 1e-12, "M symmetric");
        assert!(m.cholesky().is_some(), "M positive definite at {q:?}");
        let n = mass_rate(r, &q, &qd) - r.coriolis_matrix(&q, &qd) * 2.0;
        assert!((n + n.transpose()).amax() < 1e-6, "Ṁ − 2C skew-symmetric: {n}");
        let h = 1e-6;
        let jac = r.position_jacobian(&q);
        for k in 0..N {
            let mut e = JointVector::<f64, N>::zeros();
            e[k] = h;
            let fd = (r.tool_position(&(q + e)) - r.tool_position(&(q - e))) / (2.0 * h);
            assert!((fd - jac.column(k)).amax() < 1e-7, "J column {k} equals finite difference of FK");
        }
        let d = r.dynamics(&q, &qd);
        let composed = r.coriolis_matrix(&q, &qd) * qd + r.gravity(&q);
        assert!((d.bias - composed).amax() < 1e-10, "dynamics() bias equals C q̇ + G");
        assert!((d.mass - m).amax() < 1e-12);
        let qdd = JointVector::<f64, N>::from_fn(|i, _| 0.3 * i as f64 - 0.5);
        let tau = r.inverse_dynamics(&q, &qd, &qdd);
        assert!((tau - (m * qdd + d.bias)).amax() < 1e-10, "inverse dynamics equals M q̈ + C q̇ + G");
    }

    /// Every joint of `chain` with a drive's reflected inertia (a different one each).
    fn geared<const N: usize>(chain: &SerialChain<f64, N>) -> SerialChain<f64, N> {
        chain.with_armature(&JointVector::from_fn(|i, _| 0.05 + 0.02 * i as f64)).expect("armature ≥ 0")
    }

    fn odd_planar() -> Planar2<f64> {
        Planar2 { l1: 1.3, l2: 0.7, m1: 2.1, m2: 0.6, c1: 0.5, c2: 0.4, i1: 0.3, i2: 0.05, g: 9.81 }
    }

    fn odd_anthropomorphic() -> Anthropomorphic3<f64> {
        Anthropomorphic3 {
            a2: 1.1,
            a3: 0.8,
            m2: 2.0,
            m3: 1.3,
            c2: 0.45,
            c3: 0.3,
            inertia1: [0.2, 0.7, 0.4],
            inertia2: [0.1, 0.3, 0.25],
            inertia3: [0.05, 0.2, 0.15],
            g: 9.81,
        }
    }

    /// A six-joint chain with no symmetry: tilted joint frames, oblique axes, off-axis
    /// centres and full inertia tensors (a massless first link with inertia, as DH tables
    /// give), a tool off the last axis.
    pub(super) fn odd_chain() -> SerialChain<f64, 6> {
        use nalgebra::{Matrix3, Rotation3};
        let tensor = |a: f64, b: f64, c: f64, d: f64| {
            Matrix3::new(a, d, 0.1 * a, d, b, -0.1 * b, 0.1 * a, -0.1 * b, c)
        };
        // Per joint: origin rpy and xyz, axis, mass, centre, inertia (its three moments and the
        // xy product; `tensor` adds the other two).
        type Link = ([f64; 3], [f64; 3], [f64; 3], f64, [f64; 3], [f64; 4]);
        #[rustfmt::skip]
        let links: [Link; 6] = [
            ([0.0, 0.0, 0.2], [0.0, 0.0, 0.1], [0.0, 0.0, 1.0], 0.0, [0.0; 3], [0.2, 0.3, 0.4, 0.05]),
            ([1.57, 0.1, 0.0], [0.05, 0.0, 0.3], [0.0, 0.1, 1.0], 3.0, [0.2, 0.02, 0.01], [0.1, 0.3, 0.35, 0.02]),
            ([0.0, -0.2, 0.3], [0.4, 0.0, 0.0], [0.2, 0.0, 1.0], 2.0, [0.15, -0.01, 0.03], [0.05, 0.1, 0.12, 0.01]),
            ([-1.57, 0.0, 0.0], [0.35, 0.05, 0.0], [0.0, 0.0, 1.0], 1.0, [0.0, 0.05, 0.02], [0.02, 0.03, 0.025, 0.004]),
            ([1.2, 0.3, -0.4], [0.0, 0.1, 0.08], [1.0, 0.0, 0.3], 0.8, [0.01, 0.0, 0.04], [0.01, 0.012, 0.015, 0.002]),
            ([0.4, -1.0, 0.2], [0.02, 0.0, 0.09], [0.0, 1.0, 0.0], 0.5, [0.03, -0.02, 0.05], [0.004, 0.005, 0.006, 0.001]),
        ];
        SerialChain::new(
            links.map(|(rpy, xyz, axis, mass, com, [a, b, c, d])| ChainJoint {
                rotation: *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix(),
                translation: V3::from(xyz),
                axis: V3::from(axis).normalize(),
                mass,
                com: V3::from(com),
                inertia: tensor(a, b, c, d),
            }),
            *Rotation3::from_euler_angles(0.1, 0.2, 0.3).matrix(),
            V3::new(0.02, 0.01, 0.12),
            V3::new(0.3, -0.2, -9.81),
        )
        .expect("a valid chain")
    }

    /// The model with parameters θ' (the nominal's, each × its factor) has the momentum and
    /// drift that the nominal's regressor predicts for θ': the regressor is exact and
    /// `set_parameters` represents θ' faithfully.
    fn check_regressor<R: Robot<f64, N> + Clone, const N: usize>(
        r: &R,
        q: JointVector<f64, N>,
        qd: JointVector<f64, N>,
        factors: &[f64],
    ) {
        let mut theta = r.parameters();
        assert!(theta.len > 0);
        for (v, f) in theta.values.iter_mut().zip(factors).take(theta.len) {
            *v *= f;
        }
        r.project_parameters(&mut theta);
        let mut adapted = r.clone();
        adapted.set_parameters(&theta);
        let back = adapted.parameters();
        for j in 0..theta.len {
            assert!((back.values[j] - theta.values[j]).abs() < 1e-12, "θ_{j} round trip");
        }
        let reg = r.momentum_regressor(&q, &qd);
        let th = nalgebra::SVector::<f64, MAX_PARAMETERS>::from(theta.values);
        let p = adapted.mass_matrix(&q) * qd;
        let drift = adapted.coriolis_matrix(&q, &qd).transpose() * qd - adapted.gravity(&q);
        let predicted = reg.momentum * th + reg.known;
        assert!((predicted - p).amax() < 1e-10, "momentum {predicted} vs {p}");
        assert!((reg.drift * th - drift).amax() < 1e-10, "drift {} vs {drift}", reg.drift * th);
        assert!(adapted.mass_matrix(&q).cholesky().is_some(), "projected θ keeps M positive definite");
    }

    proptest! {
        #[test]
        fn planar2_regressor(q in prop::array::uniform2(-3.0..3.0f64), v in prop::array::uniform2(-3.0..3.0f64),
                             f in prop::array::uniform5(0.2..3.0f64)) {
            check_regressor(&Planar2::paper(), Vector2::from(q), Vector2::from(v), &f);
            check_regressor(&odd_planar(), Vector2::from(q), Vector2::from(v), &f);
        }

        #[test]
        fn anthropomorphic3_regressor(q in prop::array::uniform3(-3.0..3.0f64), v in prop::array::uniform3(-3.0..3.0f64),
                                      f in prop::array::uniform10(0.2..3.0f64)) {
            check_regressor(&Anthropomorphic3::paper(), V3::from(q), V3::from(v), &f);
            check_regressor(&odd_anthropomorphic(), V3::from(q), V3::from(v), &f);
        }

        #[test]
        fn chain_regressor(q in prop::array::uniform6(-3.0..3.0f64), v in prop::array::uniform6(-3.0..3.0f64),
                           f in prop::array::uniform9(0.2..3.0f64)) {
            let (q6, v6) = (nalgebra::Vector6::from(q), nalgebra::Vector6::from(v));
            check_regressor(&odd_chain(), q6, v6, &f);
            let chain3 = SerialChain::anthropomorphic3(&odd_anthropomorphic());
            check_regressor(&chain3, V3::new(q[0], q[1], q[2]), V3::new(v[0], v[1], v[2]), &f);
            let chain2 = SerialChain::planar2(&odd_planar());
            let (q2, v2) = (Vector2::new(q[0], q[1]), Vector2::new(v[0], v[1]));
            check_regressor(&chain2, q2, v2, &f);
            // With armature: in base axes and in the planar forms of a parallel chain.
            check_regressor(&geared(&odd_chain()), q6, v6, &f);
            check_regressor(&geared(&chain2), q2, v2, &f);
            check_properties(&geared(&odd_chain()), q6, v6);
            check_properties(&geared(&chain2), q2, v2);
        }

        #[test]
        fn planar2_properties(q1 in -3.0..3.0f64, q2 in -3.0..3.0f64, v1 in -3.0..3.0f64, v2 in -3.0..3.0f64) {
            let (q, qd) = (Vector2::new(q1, q2), Vector2::new(v1, v2));
            check_properties(&Planar2::paper(), q, qd);
            check_properties(&odd_planar(), q, qd);
        }

        #[test]
        fn anthropomorphic3_properties(q in prop::array::uniform3(-3.0..3.0f64), v in prop::array::uniform3(-3.0..3.0f64)) {
            let (q, qd) = (V3::from(q), V3::from(v));
            check_properties(&Anthropomorphic3::paper(), q, qd);
            check_properties(&odd_anthropomorphic(), q, qd);
        }

        #[test]
        fn f32_agrees_with_f64(q in prop::array::uniform3(-3.0..3.0f64), v in prop::array::uniform3(-3.0..3.0f64)) {
            let r64 = Anthropomorphic3::<f64>::paper();
            let r32 = Anthropomorphic3::<f32>::paper();
            let (q64, v64) = (V3::from(q), V3::from(v));
            let (q32, v32) = (q64.cast::<f32>(), v64.cast::<f32>());
            let d64 = r64.dynamics(&q64, &v64);
            let d32 = r32.dynamics(&q32, &v32);
            prop_assert!((d32.mass.cast::<f64>() - d64.mass).amax() < 1e-4);
            prop_assert!((d32.bias.cast::<f64>() - d64.bias).amax() < 1e-3);
        }
    }

    #[test]
    fn planar2_matches_the_papers_closed_form() {
        // (59)–(66) written out literally for m1 = m2 = 1, l = 2, I = 1.
        let r = Planar2::<f64>::paper();
        let (m1, m2, l, i, g) = (1.0, 1.0, 2.0, 1.0, 9.81);
        let q = Vector2::new(0.4, -1.1);
        let qd = Vector2::new(0.7, -0.3);
        let m = r.mass_matrix(&q);
        let m11 = m1 * l * l / 4.0 + m2 * l * l * (1.25 + q[1].cos()) + 2.0 * i;
        let m12 = m2 * l * l / 2.0 * (0.5 + q[1].cos()) + i;
        let m22 = m2 * l * l / 4.0 + i;
        assert!((m - nalgebra::Matrix2::new(m11, m12, m12, m22)).amax() < 1e-12);
        let c = -m2 * l * l / 2.0 * q[1].sin();
        let cm = nalgebra::Matrix2::new(c * qd[1], c * (qd[0] + qd[1]), -c * qd[0], 0.0);
        assert!((r.coriolis_matrix(&q, &qd) - cm).amax() < 1e-12);
        let g1 = (m1 / 2.0 + m2) * g * l * q[0].cos() + m2 * g * l / 2.0 * (q[0] + q[1]).cos();
        let g2 = m2 * g * l / 2.0 * (q[0] + q[1]).cos();
        assert!((r.gravity(&q) - Vector2::new(g1, g2)).amax() < 1e-12);
    }

    #[test]
    fn fingerprints_identify_the_model() {
        let a = Planar2::<f64>::paper();
        let b = Planar2 { m2: 1.1, ..a };
        assert_ne!(a.fingerprint(), b.fingerprint());
        assert_eq!(a.fingerprint(), Planar2::<f32>::paper().fingerprint());
        assert_ne!(Anthropomorphic3::<f64>::paper().fingerprint(), a.fingerprint());
        assert_eq!(
            Anthropomorphic3::<f64>::paper().fingerprint(),
            Anthropomorphic3::<f32>::paper().fingerprint()
        );
    }
}
