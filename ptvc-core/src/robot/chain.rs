//! A revolute serial chain of up to 7 joints, described the way URDF describes an arm: each
//! joint's frame fixed in its parent link at q = 0 (URDF's `origin xyz/rpy`), its rotation
//! axis, and the rigid body it moves (mass, centre of mass and inertia tensor in that link's
//! frame, with everything fixed to the link already merged in); a tool frame on the last link.
//!
//! Everything is computed in the base frame from one forward pass over the joints:
//! - inverse dynamics by recursive Newton–Euler (RNEA): C(q, q̇) q̇ + G(q) with q̈ = 0, G with
//!   q̇ = 0 too; O(N);
//! - M(q) by the composite-rigid-body algorithm: the spatial inertia of links j…N about the
//!   base origin, pushed along joint j's unit twist and projected on joint i's, O(N²);
//! - C(q, q̇) itself (the Christoffel form, Ṁ − 2C skew) from ∂M/∂q_k, which the same composite
//!   inertias give in closed form, O(N³); only the momentum observer needs it;
//! - the tool pose and its 6 × N geometric Jacobian;
//! - for adaptation ([`crate::adaptation`]), N + 3 parameters: a scale of every link but the
//!   last (its mass, with its inertia in proportion: the same shape, denser or lighter), and
//!   the last link's mass and first moment, its inertia about its origin in proportion to
//!   the mass (what a payload at the tool changes most), with their momentum regressor.
//!
//! Spatial vectors are pairs of 3-vectors at the base origin: a motion (ω, v) with v the
//! velocity of the body point at the origin, a force (n, f) with n the moment about the
//! origin.

use super::{
    at_least, christoffel, fingerprint_of, Dynamics, JointMatrix, JointVector, MomentumRegressor, Parameters,
    PositionJacobian, Robot, ToolFrame, MAX_PARAMETERS,
};
use crate::scalar::Real;
use links::{Link, Sym3, Turn};
use nalgebra::{Matrix3, SMatrix, Vector3};

mod image;
mod links;

pub use image::{ChainImageError, CHAIN_IMAGE_MAGIC};

/// One joint and the link it moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainJoint<T: Real> {
    /// Orientation of the joint frame in its parent link's frame (URDF `origin rpy`).
    pub rotation: Matrix3<T>,
    /// Origin of the joint frame in its parent link's frame (URDF `origin xyz`), m.
    pub translation: Vector3<T>,
    /// Unit rotation axis in the joint frame.
    pub axis: Vector3<T>,
    /// Mass of the moving link with everything fixed to it (kg).
    pub mass: T,
    /// Its centre of mass in the link frame (m).
    pub com: Vector3<T>,
    /// Its inertia tensor about the centre of mass, in the link frame's axes (kg m²).
    pub inertia: Matrix3<T>,
}

/// A revolute serial chain with N joints (`N ≤ 7`), base frame = the chain's root. Built by
/// [`SerialChain::new`], which also turns every link's frame so that its axis is z for the
/// forms the tick runs (`links.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SerialChain<T: Real, const N: usize> {
    joints: [ChainJoint<T>; N],
    tool_rotation: Matrix3<T>,
    tool_translation: Vector3<T>,
    gravity: Vector3<T>,
    /// Reflected rotor inertia of each joint's drive (kg m²; [`SerialChain::with_armature`]).
    armature: JointVector<T, N>,
    /// The links in their turned frames.
    links: [Link<T>; N],
    /// The tool frame's origin and orientation in the last link's turned frame.
    tool_offset: Vector3<T>,
    tool_turn: Matrix3<T>,
    /// −g in link 0's turned frame at q = 0, where the planar RNEA of a parallel chain starts.
    lift: Vector3<T>,
    /// Every joint axis parallel to the first, the frames past the first lined up (every turn
    /// after link 0's none, as in a planar arm or a SCARA's): the pose and the dynamics run in
    /// the planar forms of `links.rs`, where a link costs a rotation in x–y. Otherwise in base
    /// axes, where the turns cost nothing and each link's terms do not wait for the previous
    /// link's.
    parallel: bool,
}

/// Why [`SerialChain::new`] refused a description.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ChainError {
    /// Joint `.0`'s axis is zero or not finite.
    Axis(usize),
    /// Joint `.0`'s frame rotation is not a rotation (orthonormal, determinant 1, to the
    /// scalar's frame tolerance).
    Rotation(usize),
    /// The tool frame's rotation is not a rotation.
    ToolRotation,
    /// Joint `.0`'s armature is negative or not finite.
    Armature(usize),
}

impl core::fmt::Display for ChainError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ChainError::Axis(j) => write!(f, "joint {j}: the axis is zero or not finite"),
            ChainError::Rotation(j) => write!(f, "joint {j}: the origin's rotation is not a rotation"),
            ChainError::ToolRotation => write!(f, "the tool frame's rotation is not a rotation"),
            ChainError::Armature(j) => write!(f, "joint {j}: the armature is negative or not finite"),
        }
    }
}

impl core::error::Error for ChainError {}

/// Orthonormal with determinant 1, to the scalar's frame tolerance.
fn is_rotation<T: Real>(r: &Matrix3<T>) -> bool {
    let tolerance = T::of(T::FRAME_TOLERANCE);
    (r.transpose() * r - Matrix3::identity()).iter().all(|x| x.abs() <= tolerance)
        && (r.determinant() - T::one()).abs() <= tolerance
}

/// Per joint, in the base frame: the joint's axis s and origin p, the link's rotation, its
/// centre of mass c and inertia about c; then the tool pose.
#[derive(Clone, Copy, Debug)]
struct Placement<T: Real, const N: usize> {
    s: [Vector3<T>; N],
    p: [Vector3<T>; N],
    c: [Vector3<T>; N],
    inertia: [Matrix3<T>; N],
    tool_rotation: Matrix3<T>,
    tool: Vector3<T>,
}

/// A spatial motion (ω, v) or force (n, f) at the base origin.
#[derive(Clone, Copy, Debug)]
struct Spatial<T: Real> {
    angular: Vector3<T>,
    linear: Vector3<T>,
}

impl<T: Real> Spatial<T> {
    /// The unit twist of a rotation about axis s through point p.
    fn twist(s: &Vector3<T>, p: &Vector3<T>) -> Self {
        Spatial { angular: *s, linear: p.cross(s) }
    }
    /// Motion cross motion: (ω1, v1) × (ω2, v2).
    fn cross_motion(&self, m: &Spatial<T>) -> Spatial<T> {
        Spatial {
            angular: self.angular.cross(&m.angular),
            linear: self.angular.cross(&m.linear) + self.linear.cross(&m.angular),
        }
    }
    /// Motion · force.
    fn dot(&self, f: &Spatial<T>) -> T {
        self.angular.dot(&f.angular) + self.linear.dot(&f.linear)
    }
    fn zero() -> Self {
        Spatial { angular: Vector3::zeros(), linear: Vector3::zeros() }
    }
    fn add_scaled(&self, m: &Spatial<T>, k: T) -> Self {
        Spatial { angular: self.angular + m.angular * k, linear: self.linear + m.linear * k }
    }
}

/// Spatial inertia about the base origin: mass, first moment h = m c, rotational inertia
/// about the origin.
#[derive(Clone, Copy, Debug)]
struct Inertia<T: Real> {
    mass: T,
    h: Vector3<T>,
    origin: Matrix3<T>,
}

impl<T: Real> Inertia<T> {
    fn zero() -> Self {
        Inertia { mass: T::zero(), h: Vector3::zeros(), origin: Matrix3::zeros() }
    }
    /// A body of mass m, centre c and inertia `about_c` about c (all in base axes).
    fn body(m: T, c: &Vector3<T>, about_c: &Matrix3<T>) -> Self {
        // Parallel axes: I_o = I_c + m (|c|² 1 − c cᵀ).
        Inertia { mass: m, h: c * m, origin: about_c + offset_inertia(c) * m }
    }
    fn add(&self, o: &Inertia<T>) -> Self {
        Inertia { mass: self.mass + o.mass, h: self.h + o.h, origin: self.origin + o.origin }
    }
    fn scaled(&self, k: T) -> Self {
        Inertia { mass: self.mass * k, h: self.h * k, origin: self.origin * k }
    }
    /// A first moment `h` (base axes) of a body whose reference point is `p`, with no mass
    /// of its own, about the base origin: the moment `h` and, from ∫(|r|² 1 − r rᵀ) dm with
    /// r = p + x, the cross terms 2 (p · h) 1 − p hᵀ − h pᵀ.
    fn moment_at(p: &Vector3<T>, h: &Vector3<T>) -> Self {
        let two = T::of(2.0);
        let origin = Matrix3::identity() * (two * p.dot(h)) - p * h.transpose() - h * p.transpose();
        Inertia { mass: T::zero(), h: *h, origin }
    }
    /// The momentum (n, f) of a body with this inertia moving with (ω, v):
    /// f = m v + ω × h, n = I_o ω + h × v.
    fn apply(&self, m: &Spatial<T>) -> Spatial<T> {
        Spatial {
            angular: self.origin * m.angular + self.h.cross(&m.linear),
            linear: m.linear * self.mass + m.angular.cross(&self.h),
        }
    }
}

/// |c|² 1 − c cᵀ: the inertia about a point of a unit mass at offset c from it.
fn offset_inertia<T: Real>(c: &Vector3<T>) -> Matrix3<T> {
    Matrix3::identity() * c.norm_squared() - c * c.transpose()
}

/// A symmetric 3 × 3 matrix is positive semi-definite: every principal minor ≥ 0.
fn semi_definite<T: Real>(a: &Matrix3<T>) -> bool {
    let z = T::zero();
    let minor = |i: usize, j: usize| a[(i, i)] * a[(j, j)] - a[(i, j)] * a[(i, j)];
    a[(0, 0)] >= z
        && a[(1, 1)] >= z
        && a[(2, 2)] >= z
        && minor(0, 1) >= z
        && minor(0, 2) >= z
        && minor(1, 2) >= z
        && a.determinant() >= z
}

/// Rotation by `angle` about the unit `axis` (Rodrigues), with the core's sin/cos.
fn axis_angle<T: Real>(axis: &Vector3<T>, angle: T) -> Matrix3<T> {
    let (s, c) = angle.sincos();
    let t = T::one() - c;
    let (x, y, z) = (axis.x, axis.y, axis.z);
    // R = c 1 + s [a]× + (1 − c) a aᵀ, element by element.
    Matrix3::new(
        c + t * x * x,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        c + t * y * y,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        c + t * z * z,
    )
}

impl<T: Real, const N: usize> SerialChain<T, N> {
    /// Evaluated where the fingerprint is taken: a chain of more than 7 joints does not
    /// compile (the fingerprint's buffer, and the issue's scope, end there).
    const AT_MOST_SEVEN_JOINTS: () = assert!(N <= 7, "SerialChain supports at most 7 joints");

    /// The chain of `joints` from the root outwards, the tool frame (`tool_rotation`,
    /// `tool_translation`) on the last link, gravity in the base frame (m/s², e.g.
    /// (0, 0, −9.81)). Axes are normalised; an error names the joint whose axis is zero or
    /// whose frame rotation is not a rotation.
    ///
    /// ```
    /// use nalgebra::{Matrix3, Vector2, Vector3};
    /// use ptvc_core::robot::{ChainError, ChainJoint, Robot, SerialChain};
    ///
    /// // Two 0.5 m links turning about z in the x–y plane, gravity along −y.
    /// let link = |x: f64| ChainJoint {
    ///     rotation: Matrix3::identity(),
    ///     translation: Vector3::new(x, 0.0, 0.0),
    ///     axis: Vector3::z(),
    ///     mass: 1.0,
    ///     com: Vector3::new(0.25, 0.0, 0.0),
    ///     inertia: Matrix3::from_diagonal(&Vector3::new(0.0, 0.02, 0.02)),
    /// };
    /// let tool = Vector3::new(0.5, 0.0, 0.0);
    /// let gravity = Vector3::new(0.0, -9.81, 0.0);
    /// let arm = SerialChain::new([link(0.0), link(0.5)], Matrix3::identity(), tool, gravity)?;
    ///
    /// // Stretched out along x, the shoulder holds both links: 9.81 (0.25 + 0.75) N m.
    /// let q = Vector2::new(0.0, 0.0);
    /// assert!((arm.gravity(&q)[0] - 9.81).abs() < 1e-12);
    /// assert!((arm.tool_position(&q) - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
    ///
    /// // A joint without an axis is refused by name.
    /// let broken = arm.with_joints(|j| j[1].axis = Vector3::zeros());
    /// assert_eq!(broken, Err(ChainError::Axis(1)));
    /// # Ok::<(), ChainError>(())
    /// ```
    pub fn new(
        joints: [ChainJoint<T>; N],
        tool_rotation: Matrix3<T>,
        tool_translation: Vector3<T>,
        gravity: Vector3<T>,
    ) -> Result<Self, ChainError> {
        let mut joints = joints;
        for (i, j) in joints.iter_mut().enumerate() {
            let norm = j.axis.norm();
            if !(norm > T::zero()) || !norm.finite() {
                return Err(ChainError::Axis(i));
            }
            j.axis /= norm;
            if !is_rotation(&j.rotation) {
                return Err(ChainError::Rotation(i));
            }
        }
        if !is_rotation(&tool_rotation) {
            return Err(ChainError::ToolRotation);
        }
        Ok(Self::build(joints, tool_rotation, tool_translation, gravity))
    }

    /// [`SerialChain::new`] for a description known to be valid (unit axes, rotations).
    fn build(
        joints: [ChainJoint<T>; N],
        tool_rotation: Matrix3<T>,
        tool_translation: Vector3<T>,
        gravity: Vector3<T>,
    ) -> Self {
        Self::build_with(joints, tool_rotation, tool_translation, gravity, JointVector::zeros())
    }

    /// [`SerialChain::build`] with the armature (known to be ≥ 0), built in place: a firmware
    /// that reads its chain from an image keeps one copy of it on the stack, not three.
    fn build_with(
        joints: [ChainJoint<T>; N],
        tool_rotation: Matrix3<T>,
        tool_translation: Vector3<T>,
        gravity: Vector3<T>,
        armature: JointVector<T, N>,
    ) -> Self {
        let mut chain = SerialChain {
            joints,
            tool_rotation,
            tool_translation,
            gravity,
            armature,
            links: [Link {
                turn: Turn::Straight,
                offset: Vector3::zeros(),
                mass: T::zero(),
                moment: Vector3::zeros(),
                inertia: Sym3::of(&Matrix3::zeros()),
            }; N],
            tool_offset: Vector3::zeros(),
            tool_turn: Matrix3::identity(),
            lift: Vector3::zeros(),
            parallel: false,
        };
        let mut parent = Matrix3::identity();
        for (link, j) in chain.links.iter_mut().zip(&chain.joints) {
            // A_i, the link frame's axes in the joint frame's, puts the axis on z.
            let align = links::align(&j.axis);
            link.turn = Turn::of(&(parent.transpose() * j.rotation * align));
            link.offset = parent.tr_mul(&j.translation);
            parent = align;
        }
        chain.tool_offset = parent.tr_mul(&tool_translation);
        if let Some(first) = chain.links.first() {
            chain.lift = first.turn.matrix().tr_mul(&-gravity);
        }
        chain.parallel = links::parallel(&chain.links);
        chain.tool_turn = parent.tr_mul(&tool_rotation);
        chain.place_bodies();
        chain
    }

    /// The joints from the root outwards (axes normalised).
    pub fn joints(&self) -> &[ChainJoint<T>; N] {
        &self.joints
    }

    /// The tool frame's orientation in the last link's frame.
    pub fn tool_rotation(&self) -> &Matrix3<T> {
        &self.tool_rotation
    }

    /// The tool frame's origin in the last link's frame (m).
    pub fn tool_translation(&self) -> &Vector3<T> {
        &self.tool_translation
    }

    /// Gravitational acceleration in the base frame (m/s²).
    pub fn gravity_acceleration(&self) -> &Vector3<T> {
        &self.gravity
    }

    /// The same chain with its joints changed by `change` (axes normalised again); an error
    /// if the changed description is refused ([`SerialChain::new`]).
    pub fn with_joints(&self, change: impl FnOnce(&mut [ChainJoint<T>; N])) -> Result<Self, ChainError> {
        let mut joints = self.joints;
        change(&mut joints);
        let chain = Self::new(joints, self.tool_rotation, self.tool_translation, self.gravity)?;
        Ok(SerialChain { armature: self.armature, ..chain })
    }

    /// The chain with the reflected rotor inertia of each joint's drive, `armature` (kg m², ≥ 0):
    /// a rotor of inertia J turning with joint i through a gearbox of ratio r adds A_i = r² J to
    /// M_ii and nothing else (its own speed, r q̇_i, is all that drives it; the coupling through
    /// the link's rotation is r times smaller and left out, as MuJoCo's and Pinocchio's
    /// `armature` leave it). A URDF has no field for it; on a geared arm with light links (a
    /// hobby servo arm) it is most of M's diagonal.
    ///
    /// ```
    /// use nalgebra::{Matrix3, Vector1, Vector3};
    /// use ptvc_core::robot::{ChainJoint, Robot, SerialChain};
    ///
    /// let link = ChainJoint::<f64> {
    ///     rotation: Matrix3::identity(),
    ///     translation: Vector3::zeros(),
    ///     axis: Vector3::z(),
    ///     mass: 1.0,
    ///     com: Vector3::new(0.5, 0.0, 0.0),
    ///     inertia: Matrix3::zeros(),
    /// };
    /// let bare = SerialChain::new([link], Matrix3::identity(), Vector3::zeros(), Vector3::zeros())?;
    /// let geared = bare.with_armature(&Vector1::new(0.03))?;
    /// let q = Vector1::new(0.2);
    /// let added: f64 = geared.mass_matrix(&q)[0] - bare.mass_matrix(&q)[0];
    /// assert!((added - 0.03).abs() < 1e-15);
    /// assert!(bare.with_armature(&Vector1::new(-1.0)).is_err());
    /// # Ok::<(), ptvc_core::robot::ChainError>(())
    /// ```
    pub fn with_armature(&self, armature: &JointVector<T, N>) -> Result<Self, ChainError> {
        check_armature(armature)?;
        Ok(SerialChain { armature: *armature, ..*self })
    }

    /// The reflected rotor inertias ([`SerialChain::with_armature`]; zero unless set).
    pub fn armature(&self) -> &JointVector<T, N> {
        &self.armature
    }

    /// M's diagonal gets the armature.
    fn add_armature(&self, m: &mut JointMatrix<T, N>) {
        for i in 0..N {
            m[(i, i)] += self.armature[i];
        }
    }

    /// θ into the description: the inner links scaled, the last link's mass and first moment
    /// set (its inertia about its origin in proportion to the mass).
    fn set_description_parameters(&mut self, theta: &Parameters<T>) {
        let inner = N - 1;
        for (joint, &value) in self.joints.iter_mut().take(inner).zip(&theta.values) {
            let size = Self::size(joint);
            if size > T::zero() && value > T::zero() {
                let k = value / size;
                joint.mass *= k;
                joint.inertia *= k;
            }
        }
        let (Some(last), Some(&[m, hx, hy, hz])) =
            (self.joints.last_mut(), theta.values.get(inner..inner + 4))
        else {
            return;
        };
        if m > T::zero() {
            let per_mass = Self::inertia_per_mass(last);
            let com = Vector3::new(hx, hy, hz) / m;
            last.inertia = (per_mass - offset_inertia(&com)) * m;
            last.com = com;
            last.mass = m;
        }
    }

    /// The links' mass, first moment and inertia about their origins in their turned frames,
    /// from the description's (after a change of the inertial parameters).
    fn place_bodies(&mut self) {
        for (link, j) in self.links.iter_mut().zip(&self.joints) {
            let a = links::align(&j.axis);
            let c = a.tr_mul(&j.com);
            let about_c = a.transpose() * j.inertia * a;
            link.mass = j.mass;
            link.moment = c * j.mass;
            link.inertia = Sym3::of(&(about_c + offset_inertia(&c) * j.mass));
        }
    }

    /// The same chain in another scalar.
    pub fn cast<U: Real>(&self) -> SerialChain<U, N> {
        let v = |x: &Vector3<T>| x.map(|e| U::of(e.to_f64()));
        let m = |x: &Matrix3<T>| x.map(|e| U::of(e.to_f64()));
        SerialChain::<U, N>::build_with(
            core::array::from_fn(|i| {
                let j = &self.joints[i];
                ChainJoint {
                    rotation: m(&j.rotation),
                    translation: v(&j.translation),
                    axis: v(&j.axis),
                    mass: U::of(j.mass.to_f64()),
                    com: v(&j.com),
                    inertia: m(&j.inertia),
                }
            }),
            m(&self.tool_rotation),
            v(&self.tool_translation),
            v(&self.gravity),
            self.armature.map(|a| U::of(a.to_f64())),
        )
    }

    /// The parameter that scales link j (every link but the last): its mass, or the trace of
    /// its inertia for a link without mass; the link's shape (centre of mass, inertia per
    /// unit) stays.
    fn size(joint: &ChainJoint<T>) -> T {
        if joint.mass > T::zero() {
            joint.mass
        } else {
            joint.inertia.trace()
        }
    }

    /// The last link's inertia about its origin per unit mass, in its frame (zero when it has
    /// no mass): what stays when its mass and first moment are adapted.
    fn inertia_per_mass(joint: &ChainJoint<T>) -> Matrix3<T> {
        if joint.mass > T::zero() {
            joint.inertia / joint.mass + offset_inertia(&joint.com)
        } else {
            Matrix3::zeros()
        }
    }

    /// The forward pass: every joint's axis and origin, every link's centre of mass and
    /// inertia, and the tool pose, in the base frame.
    fn place(&self, q: &JointVector<T, N>) -> Placement<T, N> {
        let mut out = Placement {
            s: [Vector3::zeros(); N],
            p: [Vector3::zeros(); N],
            c: [Vector3::zeros(); N],
            inertia: [Matrix3::zeros(); N],
            tool_rotation: Matrix3::identity(),
            tool: Vector3::zeros(),
        };
        let mut rotation = Matrix3::identity();
        let mut origin = Vector3::zeros();
        for (i, j) in self.joints.iter().enumerate() {
            origin += rotation * j.translation;
            let frame = rotation * j.rotation;
            out.s[i] = frame * j.axis;
            out.p[i] = origin;
            rotation = frame * axis_angle(&j.axis, q[i]);
            out.c[i] = origin + rotation * j.com;
            out.inertia[i] = rotation * j.inertia * rotation.transpose();
        }
        out.tool_rotation = rotation * self.tool_rotation;
        out.tool = origin + rotation * self.tool_translation;
        out
    }

    /// Composite inertias: entry j is the spatial inertia of links j…N about the origin.
    fn composites(&self, at: &Placement<T, N>) -> [Inertia<T>; N] {
        let mut out = [Inertia::zero(); N];
        let mut acc = Inertia::zero();
        for i in (0..N).rev() {
            acc = acc.add(&Inertia::body(self.joints[i].mass, &at.c[i], &at.inertia[i]));
            out[i] = acc;
        }
        out
    }

    /// M(q) by the composite-rigid-body algorithm: M_ij = S_i · (I^c_j S_j) for i ≤ j.
    #[cfg(test)]
    fn mass_at(&self, at: &Placement<T, N>, composite: &[Inertia<T>; N]) -> JointMatrix<T, N> {
        let twists: [Spatial<T>; N] = core::array::from_fn(|i| Spatial::twist(&at.s[i], &at.p[i]));
        let mut m = JointMatrix::zeros();
        for j in 0..N {
            let force = composite[j].apply(&twists[j]);
            for (i, twist) in twists.iter().enumerate().take(j + 1) {
                let v = twist.dot(&force);
                m[(i, j)] = v;
                m[(j, i)] = v;
            }
        }
        m
    }

    /// RNEA: the joint torques that give accelerations `qdd` at velocities `qd`, with the base
    /// accelerating at −`gravity` (which is how gravity enters).
    #[cfg(test)]
    fn rnea(
        &self,
        at: &Placement<T, N>,
        qd: &JointVector<T, N>,
        qdd: &JointVector<T, N>,
        gravity: &Vector3<T>,
    ) -> JointVector<T, N> {
        let mut force = [Vector3::zeros(); N];
        let mut moment = [Vector3::zeros(); N];
        let (mut omega, mut alpha) = (Vector3::<T>::zeros(), Vector3::<T>::zeros());
        // Acceleration of the parent body's point at the previous joint origin.
        let mut a_prev = -gravity;
        let mut p_prev = Vector3::zeros();
        for i in 0..N {
            let r = at.p[i] - p_prev;
            // p_i is a point of the parent body.
            let a_p = a_prev + alpha.cross(&r) + omega.cross(&omega.cross(&r));
            let spin = at.s[i] * qd[i];
            alpha += at.s[i] * qdd[i] + omega.cross(&spin);
            omega += spin;
            let d = at.c[i] - at.p[i];
            let a_c = a_p + alpha.cross(&d) + omega.cross(&omega.cross(&d));
            let inertia = &at.inertia[i];
            force[i] = a_c * self.joints[i].mass;
            // Moment about c, then about p_i.
            moment[i] = inertia * alpha + omega.cross(&(inertia * omega)) + d.cross(&force[i]);
            a_prev = a_p;
            p_prev = at.p[i];
        }
        let mut tau = JointVector::zeros();
        let (mut f_out, mut n_out) = (Vector3::<T>::zeros(), Vector3::<T>::zeros());
        for i in (0..N).rev() {
            // The outer links' wrench, moved from p_{i+1} to p_i.
            let lever = if i + 1 < N { at.p[i + 1] - at.p[i] } else { Vector3::zeros() };
            let n = moment[i] + n_out + lever.cross(&f_out);
            let f = force[i] + f_out;
            tau[i] = at.s[i].dot(&n);
            (f_out, n_out) = (f, n);
        }
        tau
    }

    /// τ = M q̈ + C q̇ + G by RNEA in one pass.
    pub fn torques(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
        qdd: &JointVector<T, N>,
    ) -> JointVector<T, N> {
        self.inverse_dynamics(q, qd, qdd)
    }

    /// The link frames' poses at q (by the sum formulas when every axis is parallel).
    fn link_poses(&self, q: &JointVector<T, N>) -> links::Pose<T, N> {
        if self.parallel {
            links::pose_parallel(&self.links, q)
        } else {
            links::pose(&self.links, q)
        }
    }

    /// M and C q̇ + G (CRBA and RNEA, planar for a parallel chain) at a pose of the links.
    fn dynamics_at(&self, pose: &links::Pose<T, N>, qd: &JointVector<T, N>) -> Dynamics<T, N> {
        if self.parallel {
            let mass = links::mass_matrix_parallel(&self.links, &pose.cos, &pose.sin);
            let bias = links::rnea_parallel(
                &self.links,
                &pose.cos,
                &pose.sin,
                qd,
                &JointVector::zeros(),
                &self.lift,
            );
            let mut mass = mass;
            self.add_armature(&mut mass);
            return Dynamics { mass, bias };
        }
        let bodies = links::bodies(&self.links, pose);
        let mut mass = links::mass_matrix_base(&self.links, pose, &bodies);
        self.add_armature(&mut mass);
        let bias = links::rnea_base(&self.links, pose, &bodies, qd, &JointVector::zeros(), &self.gravity);
        Dynamics { mass, bias }
    }

    /// τ = M q̈ + C q̇ + G at a pose.
    fn torques_at(
        &self,
        pose: &links::Pose<T, N>,
        qd: &JointVector<T, N>,
        qdd: &JointVector<T, N>,
    ) -> JointVector<T, N> {
        let links = if self.parallel {
            links::rnea_parallel(&self.links, &pose.cos, &pose.sin, qd, qdd, &self.lift)
        } else {
            links::rnea_base(&self.links, pose, &links::bodies(&self.links, pose), qd, qdd, &self.gravity)
        };
        links + self.armature.component_mul(qdd)
    }

    /// The tool frame at a pose of the links.
    fn frame_at(&self, pose: &links::Pose<T, N>) -> ToolFrame<T, N> {
        let position = links::tool_point(pose, &self.tool_offset);
        ToolFrame {
            position,
            rotation: pose.last() * self.tool_turn,
            jacobian: links::jacobian(pose, &position),
        }
    }

    /// ∂M/∂q_k for every k, from the composite inertias: for i ≤ j,
    /// k < i: 0 (everything M_ij depends on turns rigidly); i ≤ k < j: the wrench I^c_j S_j
    /// turns with joint k, −(S_k × S_i) · (I^c_j S_j); k ≥ j: links k…N turn against the rest,
    /// −(S_k × S_i) · (I^c_k S_j) − S_i · (I^c_k (S_k × S_j)).
    fn mass_derivatives(&self, at: &Placement<T, N>, composite: &[Inertia<T>; N]) -> [JointMatrix<T, N>; N] {
        let twists: [Spatial<T>; N] = core::array::from_fn(|i| Spatial::twist(&at.s[i], &at.p[i]));
        let mut dm = [JointMatrix::zeros(); N];
        for (k, dmk) in dm.iter_mut().enumerate() {
            let sk = &twists[k];
            for j in 0..N {
                for i in 0..=j {
                    if k < i {
                        continue;
                    }
                    let ski = sk.cross_motion(&twists[i]);
                    let v = if k < j {
                        -ski.dot(&composite[j].apply(&twists[j]))
                    } else {
                        let ic = &composite[k];
                        -ski.dot(&ic.apply(&twists[j]))
                            - twists[i].dot(&ic.apply(&sk.cross_motion(&twists[j])))
                    };
                    dmk[(i, j)] = v;
                    dmk[(j, i)] = v;
                }
            }
        }
        dm
    }

    /// The tool frame's orientation and position in the base frame.
    pub fn tool_pose(&self, q: &JointVector<T, N>) -> (Matrix3<T>, Vector3<T>) {
        let pose = self.link_poses(q);
        (pose.last() * self.tool_turn, links::tool_point(&pose, &self.tool_offset))
    }

    /// The tool frame's 6 × N geometric Jacobian: rows 0–2 the linear velocity of its origin,
    /// rows 3–5 its angular velocity, both in base axes.
    pub fn jacobian(&self, q: &JointVector<T, N>) -> SMatrix<T, 6, N> {
        let pose = self.link_poses(q);
        links::jacobian(&pose, &links::tool_point(&pose, &self.tool_offset))
    }

    /// The base-frame forms of the tick's model, which the link-frame ones are checked
    /// against.
    #[cfg(test)]
    fn jacobian_at(at: &Placement<T, N>) -> SMatrix<T, 6, N> {
        let mut jac = SMatrix::<T, 6, N>::zeros();
        for i in 0..N {
            let v = at.s[i].cross(&(at.tool - at.p[i]));
            for r in 0..3 {
                jac[(r, i)] = v[r];
                jac[(r + 3, i)] = at.s[i][r];
            }
        }
        jac
    }
}

impl<T: Real> SerialChain<T, 2> {
    /// The paper's planar arm as a chain: both joints about z, joint 2 at l1 along x, the
    /// tool at l2 beyond it, gravity along −y (the plane of motion is x–y).
    pub fn planar2(r: &super::Planar2<T>) -> Self {
        let z = T::zero();
        let joint = |translation: Vector3<T>, mass: T, c: T, i: T| ChainJoint {
            rotation: Matrix3::identity(),
            translation,
            axis: Vector3::z(),
            mass,
            com: Vector3::new(c, z, z),
            inertia: Matrix3::from_diagonal(&Vector3::new(z, z, i)),
        };
        SerialChain::build(
            [joint(Vector3::zeros(), r.m1, r.c1, r.i1), joint(Vector3::new(r.l1, z, z), r.m2, r.c2, r.i2)],
            Matrix3::identity(),
            Vector3::new(r.l2, z, z),
            Vector3::new(z, -r.g, z),
        )
    }
}

impl<T: Real> SerialChain<T, 3> {
    /// The anthropomorphic arm as a chain, from its standard DH table: DH frame i is the
    /// chain's link frame i (joint i turned) followed by Trans_x(a_i) Rot_x(α_i), which becomes
    /// joint i + 1's origin; link 1's inertia, given in DH frame 1, turns by Rot_x(π/2).
    pub fn anthropomorphic3(r: &super::Anthropomorphic3<T>) -> Self {
        let (z, one) = (T::zero(), T::one());
        let diag = |v: [T; 3]| Matrix3::from_diagonal(&Vector3::new(v[0], v[1], v[2]));
        // Rot_x(π/2).
        let alpha1 = Matrix3::new(one, z, z, z, z, -one, z, one, z);
        let joint =
            |rotation: Matrix3<T>, translation: Vector3<T>, mass: T, com: Vector3<T>, inertia: Matrix3<T>| {
                ChainJoint { rotation, translation, axis: Vector3::z(), mass, com, inertia }
            };
        SerialChain::build(
            [
                joint(
                    Matrix3::identity(),
                    Vector3::zeros(),
                    z,
                    Vector3::zeros(),
                    alpha1 * diag(r.inertia1) * alpha1.transpose(),
                ),
                joint(alpha1, Vector3::zeros(), r.m2, Vector3::new(r.c2, z, z), diag(r.inertia2)),
                joint(
                    Matrix3::identity(),
                    Vector3::new(r.a2, z, z),
                    r.m3,
                    Vector3::new(r.c3, z, z),
                    diag(r.inertia3),
                ),
            ],
            Matrix3::identity(),
            Vector3::new(r.a3, z, z),
            Vector3::new(z, z, -r.g),
        )
    }
}

impl<T: Real, const N: usize> Robot<T, N> for SerialChain<T, N> {
    fn mass_matrix(&self, q: &JointVector<T, N>) -> JointMatrix<T, N> {
        let pose = self.link_poses(q);
        let mut m = if self.parallel {
            links::mass_matrix_parallel(&self.links, &pose.cos, &pose.sin)
        } else {
            links::mass_matrix_base(&self.links, &pose, &links::bodies(&self.links, &pose))
        };
        self.add_armature(&mut m);
        m
    }

    fn coriolis_matrix(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> JointMatrix<T, N> {
        let at = self.place(q);
        christoffel(&self.mass_derivatives(&at, &self.composites(&at)), qd)
    }

    fn gravity(&self, q: &JointVector<T, N>) -> JointVector<T, N> {
        let zero = JointVector::zeros();
        self.torques_at(&self.link_poses(q), &zero, &zero)
    }

    fn momentum_drift(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> JointVector<T, N> {
        let pose = self.link_poses(q);
        let bodies = links::bodies(&self.links, &pose);
        let zero = JointVector::zeros();
        let gravity = if self.parallel {
            links::rnea_parallel(&self.links, &pose.cos, &pose.sin, &zero, &zero, &self.lift)
        } else {
            links::rnea_base(&self.links, &pose, &bodies, &zero, &zero, &self.gravity)
        };
        links::kinetic_gradient(&self.links, &pose, &bodies, qd) - gravity
    }

    fn tool_position(&self, q: &JointVector<T, N>) -> Vector3<T> {
        links::tool_point(&self.link_poses(q), &self.tool_offset)
    }

    fn position_jacobian(&self, q: &JointVector<T, N>) -> PositionJacobian<T, N> {
        self.kinematics(q).1
    }

    fn fingerprint(&self) -> u32 {
        let () = Self::AT_MOST_SEVEN_JOINTS;
        // 28 numbers per joint, 12 for the tool, 3 for gravity, and the armature where a joint
        // has one (a chain without keeps the fingerprint it had before chains had armature);
        // N ≤ 7.
        let mut params = [T::zero(); 7 * 29 + 15];
        let mut n = 0;
        let mut push = |x: T| {
            if let Some(slot) = params.get_mut(n) {
                *slot = x;
            }
            n += 1;
        };
        for j in &self.joints {
            j.rotation.iter().chain(j.translation.iter()).chain(j.axis.iter()).for_each(|&x| push(x));
            push(j.mass);
            j.com.iter().chain(j.inertia.iter()).for_each(|&x| push(x));
        }
        self.tool_rotation
            .iter()
            .chain(self.tool_translation.iter())
            .chain(self.gravity.iter())
            .for_each(|&x| push(x));
        if self.armature.iter().any(|a| *a != T::zero()) {
            self.armature.iter().for_each(|&x| push(x));
        }
        fingerprint_of(b"serial-chain", params.get(..n).unwrap_or(&params))
    }

    /// θ: links 1 … N − 1 by their size (the mass, or the inertia's trace for a link without
    /// mass), then the last link's mass and first moment m c (its frame). Scales: the sizes
    /// themselves; for the last link's mass the larger of it and the mean link mass, and for
    /// its first moment that mass times the last link's length (the largest of its centre's,
    /// the tool's and its joint's distance from the previous origin).
    fn parameters(&self) -> Parameters<T> {
        let mut p = Parameters::none();
        let Some(last) = self.joints.last() else {
            return p;
        };
        let inner = N - 1;
        for ((v, s), joint) in p.values.iter_mut().zip(p.scales.iter_mut()).zip(&self.joints[..inner]) {
            *v = Self::size(joint);
            *s = *v;
        }
        let length = last.com.norm().larger(self.tool_translation.norm()).larger(last.translation.norm());
        // A payload is sized by the arm, not by the flange it is bolted to (a UR5's last link
        // is 4% of its mass; its rated payload 27%): the mean link mass, if larger.
        let mut total = T::zero();
        for joint in &self.joints {
            total += joint.mass;
        }
        let mass = last.mass.larger(total / T::of(N as f64));
        let moment = last.com * last.mass;
        let values = [last.mass, moment.x, moment.y, moment.z];
        let scales = [mass, mass * length, mass * length, mass * length];
        for ((v, s), (&value, &scale)) in
            p.values.iter_mut().zip(p.scales.iter_mut()).skip(inner).zip(values.iter().zip(&scales))
        {
            (*v, *s) = (value, scale);
        }
        p.len = (N + 3).min(MAX_PARAMETERS);
        p.last_link = 0b1111 << inner;
        p.masses = (1 << (inner + 1)) - 1;
        p
    }

    fn set_parameters(&mut self, theta: &Parameters<T>) {
        self.set_description_parameters(theta);
        self.place_bodies();
    }
    /// Every parameter ≥ 10⁻³ of its scale, and the last link's inertia about its centre,
    /// m (J/m − (|c|² 1 − c cᵀ)), positive semi-definite (a body, so that M stays positive
    /// definite): where the estimate's centre c would break that, c moves from the model's
    /// toward it only as far as it holds (bisection; J/m ⪰ |c|² 1 − c cᵀ is convex in c).
    fn project_parameters(&self, theta: &mut Parameters<T>) {
        let small = T::of(1e-3);
        for (v, &s) in theta.values.iter_mut().zip(&theta.scales).take(N) {
            at_least(v, small * s);
        }
        let inner = N - 1;
        let (Some(last), Some(values)) = (self.joints.last(), theta.values.get_mut(inner..inner + 4)) else {
            return;
        };
        let [m, hx, hy, hz] = values else {
            return;
        };
        let m = *m;
        if !(m > T::zero()) {
            return;
        }
        let per_mass = Self::inertia_per_mass(last);
        // Rounding: a centre on the boundary (a thin rod's) stays accepted.
        let slack = Matrix3::identity() * (per_mass.trace() * T::of(1e-5));
        let body = |c: &Vector3<T>| semi_definite(&(per_mass - offset_inertia(c) + slack));
        let (from, to) = (last.com, Vector3::new(*hx, *hy, *hz) / m);
        if body(&to) {
            return;
        }
        let (mut inside, mut outside) = (T::zero(), T::one());
        for _ in 0..16 {
            let mid = T::of(0.5) * (inside + outside);
            if body(&(from + (to - from) * mid)) {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        let h = (from + (to - from) * inside) * m;
        (*hx, *hy, *hz) = (h.x, h.y, h.z);
    }

    /// Column j of link j < N − 1 is its inertia per unit of its size, B_j; the last link's
    /// are its inertia per unit mass with the first moment held, and a unit first moment along
    /// each of its frame's axes. For a body B of link j moving with v_j = Σ_{k≤j} S_k q̇_k,
    /// row i ≤ j of p = M q̇ is S_i · (B v_j); of the drift, ∂T/∂q_i − G_i with
    /// ∂T/∂q_i = −(S_i × v_i) · (B v_j) (joint i turns the links beyond it against the rest)
    /// and G_i = S_i · (B a_g), a_g = (0, −g) the base's acceleration that stands for gravity.
    fn momentum_regressor(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> MomentumRegressor<T, N> {
        let mut r = MomentumRegressor::zeros();
        let at = self.place(q);
        let twists: [Spatial<T>; N] = core::array::from_fn(|i| Spatial::twist(&at.s[i], &at.p[i]));
        let mut velocity = [Spatial::zero(); N];
        let mut turn = [Spatial::zero(); N];
        let mut v = Spatial::zero();
        for i in 0..N {
            v = v.add_scaled(&twists[i], qd[i]);
            velocity[i] = v;
            turn[i] = twists[i].cross_motion(&v);
        }
        let lift = Spatial { angular: Vector3::zeros(), linear: -self.gravity };
        let mut column = |col: usize, j: usize, basis: &Inertia<T>| {
            let w = basis.apply(&velocity[j]);
            let f = basis.apply(&lift);
            for i in 0..=j {
                r.momentum[(i, col)] = twists[i].dot(&w);
                r.drift[(i, col)] = -(turn[i].dot(&w) + twists[i].dot(&f));
            }
        };
        let inner = N - 1;
        for (j, joint) in self.joints.iter().enumerate().take(inner) {
            let size = Self::size(joint);
            if size > T::zero() {
                column(j, j, &Inertia::body(joint.mass, &at.c[j], &at.inertia[j]).scaled(T::one() / size));
            }
        }
        let last = &self.joints[inner];
        let p = at.p[inner];
        let per_mass = if last.mass > T::zero() {
            let body = Inertia::body(last.mass, &at.c[inner], &at.inertia[inner]);
            let moment = Inertia::moment_at(&p, &((at.c[inner] - p) * last.mass));
            body.add(&moment.scaled(-T::one())).scaled(T::one() / last.mass)
        } else {
            Inertia { mass: T::one(), h: p, origin: offset_inertia(&p) }
        };
        column(inner, inner, &per_mass);
        // The last link's axes: the tool frame's, turned back by the tool's fixed rotation.
        let axes = at.tool_rotation * self.tool_rotation.transpose();
        for k in 0..3 {
            let axis = axes.column(k).into_owned();
            column(inner + 1 + k, inner, &Inertia::moment_at(&p, &axis));
        }
        r.known = self.armature.component_mul(qd);
        r
    }

    fn dynamics(&self, q: &JointVector<T, N>, qd: &JointVector<T, N>) -> Dynamics<T, N> {
        self.dynamics_at(&self.link_poses(q), qd)
    }

    fn kinematics(&self, q: &JointVector<T, N>) -> (Vector3<T>, PositionJacobian<T, N>) {
        let pose = self.link_poses(q);
        let tool = links::tool_point(&pose, &self.tool_offset);
        (tool, links::position_jacobian(&pose, &tool))
    }

    fn dynamics_and_kinematics(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
    ) -> (Dynamics<T, N>, Vector3<T>, PositionJacobian<T, N>) {
        let pose = self.link_poses(q);
        let tool = links::tool_point(&pose, &self.tool_offset);
        (self.dynamics_at(&pose, qd), tool, links::position_jacobian(&pose, &tool))
    }

    fn inverse_dynamics(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
        qdd: &JointVector<T, N>,
    ) -> JointVector<T, N> {
        self.torques_at(&self.link_poses(q), qd, qdd)
    }

    fn tool_orientation(&self, q: &JointVector<T, N>) -> Option<Matrix3<T>> {
        Some(self.link_poses(q).last() * self.tool_turn)
    }

    fn tool_frame(&self, q: &JointVector<T, N>) -> Option<ToolFrame<T, N>> {
        Some(self.frame_at(&self.link_poses(q)))
    }

    fn dynamics_and_tool_frame(
        &self,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
    ) -> Option<(Dynamics<T, N>, ToolFrame<T, N>)> {
        let pose = self.link_poses(q);
        Some((self.dynamics_at(&pose, qd), self.frame_at(&pose)))
    }
}

/// Every joint's armature finite and ≥ 0, else the first joint whose is not.
fn check_armature<T: Real, const N: usize>(armature: &JointVector<T, N>) -> Result<(), ChainError> {
    match armature.iter().position(|a| !(a.finite() && *a >= T::zero())) {
        Some(i) => Err(ChainError::Armature(i)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{Anthropomorphic3, Planar2};
    use nalgebra::{Vector2, Vector3 as V3};

    /// M, C, G, τ, tool point and Jacobian of two models agree within 1e-12 at one state.
    fn assert_same_model<const N: usize>(
        a: &impl Robot<f64, N>,
        b: &impl Robot<f64, N>,
        q: &JointVector<f64, N>,
        qd: &JointVector<f64, N>,
        qdd: &JointVector<f64, N>,
    ) {
        assert!((a.mass_matrix(q) - b.mass_matrix(q)).amax() < 1e-12, "M");
        assert!((a.gravity(q) - b.gravity(q)).amax() < 1e-12, "G");
        assert!((a.coriolis_matrix(q, qd) - b.coriolis_matrix(q, qd)).amax() < 1e-12, "C");
        assert!((a.inverse_dynamics(q, qd, qdd) - b.inverse_dynamics(q, qd, qdd)).amax() < 1e-12, "τ");
        assert!((a.tool_position(q) - b.tool_position(q)).amax() < 1e-12, "tool point");
        assert!((a.position_jacobian(q) - b.position_jacobian(q)).amax() < 1e-12, "Jacobian");
    }

    /// The link-frame forms the tick runs equal the base-frame ones: M, C q̇ + G, τ with q̈,
    /// the tool pose and the 6 × N Jacobian, within 1e-12.
    fn assert_link_frames_agree<const N: usize>(chain: &SerialChain<f64, N>, q: &JointVector<f64, N>) {
        let qd = JointVector::<f64, N>::from_fn(|i, _| 0.7 - 0.3 * i as f64);
        let qdd = JointVector::<f64, N>::from_fn(|i, _| -1.1 + 0.5 * i as f64);
        let at = chain.place(q);
        let m = chain.mass_at(&at, &chain.composites(&at));
        assert!((chain.mass_matrix(q) - m).amax() < 1e-12, "M");
        let g = chain.rnea(&at, &JointVector::zeros(), &JointVector::zeros(), &chain.gravity);
        assert!((chain.gravity(q) - g).amax() < 1e-12, "G");
        let bias = chain.rnea(&at, &qd, &JointVector::zeros(), &chain.gravity);
        let d = chain.dynamics(q, &qd);
        assert!((d.mass - m).amax() < 1e-12 && (d.bias - bias).amax() < 1e-12, "M, C q̇ + G");
        let drift = chain.coriolis_matrix(q, &qd).transpose() * qd - g;
        assert!((chain.momentum_drift(q, &qd) - drift).amax() < 1e-12, "Cᵀq̇ − G");
        let tau = chain.rnea(&at, &qd, &qdd, &chain.gravity);
        assert!((chain.torques(q, &qd, &qdd) - tau).amax() < 1e-12, "τ");
        // The base-axes forms, whichever the chain runs; the planar ones where they apply.
        let pose = links::pose(&chain.links, q);
        let bodies = links::bodies(&chain.links, &pose);
        assert!((links::mass_matrix_base(&chain.links, &pose, &bodies) - m).amax() < 1e-12, "M, base axes");
        let based = links::rnea_base(&chain.links, &pose, &bodies, &qd, &qdd, &chain.gravity);
        assert!((based - tau).amax() < 1e-12, "τ, base axes");
        if chain.parallel {
            let planar = links::pose_parallel(&chain.links, q);
            for i in 0..N {
                assert!((planar.frame[i] - pose.frame[i]).amax() < 1e-12, "frame {i}, sum formulas");
                assert!((planar.origin[i] - pose.origin[i]).amax() < 1e-12, "origin {i}, sum formulas");
            }
            let m2 = links::mass_matrix_parallel(&chain.links, &pose.cos, &pose.sin);
            assert!((m2 - m).amax() < 1e-12, "M, planar");
            let tau2 = links::rnea_parallel(&chain.links, &pose.cos, &pose.sin, &qd, &qdd, &chain.lift);
            assert!((tau2 - tau).amax() < 1e-12, "τ, planar");
        }
        let frame = chain.tool_frame(q).unwrap();
        assert!((frame.position - at.tool).amax() < 1e-12, "tool point");
        assert!((frame.rotation - at.tool_rotation).amax() < 1e-12, "tool rotation");
        assert!((frame.jacobian - SerialChain::jacobian_at(&at)).amax() < 1e-12, "Jacobian");
        let (d2, x, jac) = chain.dynamics_and_kinematics(q, &qd);
        assert_eq!((d2, x), (d, frame.position));
        assert_eq!(jac, frame.jacobian.fixed_rows::<3>(0).into_owned());
        assert_eq!(chain.tool_orientation(q), Some(frame.rotation));
    }

    #[test]
    fn the_link_frame_forms_equal_the_base_frame_ones() {
        let odd = crate::robot::tests::odd_chain();
        // The same chain with axes along ± every frame axis and right-angle, identity and
        // other origin rotations: every kind of turn between link frames.
        let r = |roll: f64, pitch: f64, yaw: f64| {
            *nalgebra::Rotation3::from_euler_angles(roll, pitch, yaw).matrix()
        };
        let quarter = core::f64::consts::FRAC_PI_2;
        let exact_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        let turns = [
            Matrix3::identity(),
            exact_x,
            r(0.0, -quarter, 0.0),
            r(0.3, 0.2, -0.1),
            Matrix3::identity(),
            r(0.0, 0.0, quarter),
        ];
        let axes = [-V3::z(), V3::x(), -V3::y(), V3::y(), -V3::x(), V3::z()];
        let square = odd
            .with_joints(|joints| {
                for ((j, turn), axis) in joints.iter_mut().zip(turns).zip(axes) {
                    (j.rotation, j.axis) = (turn, axis);
                }
            })
            .unwrap();
        assert!(matches!(square.links[1].turn, Turn::Axes { .. }), "{:?}", square.links[1].turn);
        assert!(matches!(square.links[3].turn, Turn::General(_)));
        // Every axis parallel to a tilted first one, the links' centres and origins out of the
        // plane, full inertia tensors, gravity at an angle to the axes: the planar forms.
        let spatial = odd
            .with_joints(|joints| {
                for (i, j) in joints.iter_mut().enumerate() {
                    j.axis = V3::new(0.0, 0.3, 1.0);
                    if i > 0 {
                        j.rotation = Matrix3::identity();
                    }
                }
            })
            .unwrap();
        assert!(spatial.parallel && matches!(spatial.links[0].turn, Turn::General(_)));
        for q in [
            JointVector::<f64, 6>::from([0.4, -1.1, 0.7, 2.0, -0.3, 1.4]),
            JointVector::<f64, 6>::from([-2.5, 0.2, -1.6, 0.0, 2.9, -0.8]),
        ] {
            assert_link_frames_agree(&odd, &q);
            assert_link_frames_agree(&square, &q);
            assert_link_frames_agree(&spatial, &q);
        }
        let planar = SerialChain::planar2(&crate::robot::Planar2::<f64>::paper());
        assert!(planar.parallel && !odd.parallel && !square.parallel);
        assert_link_frames_agree(&planar, &Vector2::new(0.4, -1.1));
        let arm = SerialChain::anthropomorphic3(&Anthropomorphic3::<f64>::paper());
        assert!(matches!(arm.links[1].turn, Turn::Axes { .. }));
        assert_link_frames_agree(&arm, &V3::new(0.3, 0.8, -1.4));
    }

    #[test]
    fn a_description_that_is_not_a_chain_is_refused() {
        let odd = crate::robot::tests::odd_chain();
        assert_eq!(odd.with_joints(|j| j[2].axis = V3::zeros()), Err(ChainError::Axis(2)));
        assert_eq!(odd.with_joints(|j| j[4].rotation *= 1.01), Err(ChainError::Rotation(4)));
        assert_eq!(odd.with_joints(|j| j[1].rotation = -j[1].rotation), Err(ChainError::Rotation(1)));
        let scaled = odd.with_joints(|j| j[0].axis *= 3.0).unwrap();
        assert_eq!(scaled.joints()[0].axis, odd.joints()[0].axis, "axes are normalised");
        let (j, t, g) = (*odd.joints(), *odd.tool_rotation(), *odd.tool_translation());
        assert_eq!(SerialChain::new(j, t * 2.0, g, V3::zeros()), Err(ChainError::ToolRotation));
    }

    #[test]
    fn the_chain_of_the_planar_arm_equals_its_closed_form() {
        let r = Planar2 { m1: 1.3, m2: 0.7, c1: 0.9, c2: 1.1, i1: 0.4, i2: 0.6, ..Planar2::<f64>::paper() };
        let chain = SerialChain::planar2(&r);
        for (q, qd) in [
            (Vector2::new(0.4, -1.1), Vector2::new(0.7, -0.3)),
            (Vector2::new(-2.0, 2.5), Vector2::new(-1.5, 2.0)),
        ] {
            let qdd = Vector2::new(0.9, -2.2);
            assert_same_model(&chain, &r, &q, &qd, &qdd);
        }
    }

    #[test]
    fn the_chain_of_the_anthropomorphic_arm_equals_its_closed_form() {
        let r = Anthropomorphic3 {
            a2: 1.7,
            a3: 2.3,
            m2: 1.4,
            m3: 0.8,
            c2: 0.6,
            c3: 1.3,
            inertia1: [0.3, 0.9, 0.2],
            inertia2: [0.5, 0.7, 1.1],
            inertia3: [0.4, 0.6, 0.8],
            ..Anthropomorphic3::<f64>::paper()
        };
        let chain = SerialChain::anthropomorphic3(&r);
        for (q, qd, qdd) in [
            (V3::new(0.4, -1.1, 0.7), V3::new(0.7, -0.3, 1.2), V3::new(0.9, -2.2, 0.4)),
            (V3::new(-2.0, 2.5, -0.3), V3::new(-1.5, 2.0, -0.8), V3::new(-0.6, 1.1, 2.3)),
        ] {
            assert_same_model(&chain, &r, &q, &qd, &qdd);
        }
    }

    #[test]
    fn an_estimated_centre_the_last_link_cannot_have_is_pulled_back_into_it() {
        let chain = SerialChain::anthropomorphic3(&Anthropomorphic3::<f64>::paper());
        let last = chain.joints[2];
        let mut theta = chain.parameters();
        // A first moment ten link lengths out, across the link: no body of this inertia has it.
        theta.values[3] = 0.0;
        theta.values[4] = 10.0 * last.mass * chain.tool_translation.norm();
        theta.values[5] = 0.0;
        chain.project_parameters(&mut theta);
        let mut adapted = chain;
        adapted.set_parameters(&theta);
        let inertia = adapted.joints[2].inertia;
        assert!(theta.values[4] > last.mass * last.com.y, "moved toward the estimate");
        assert!(theta.values[4] < 10.0 * last.mass * chain.tool_translation.norm(), "but not all the way");
        let eig = inertia.symmetric_eigenvalues();
        assert!(eig.min() > -1e-4 * inertia.trace(), "inertia about the centre {eig}");
        // An estimate the link can have is left alone.
        let mut fine = chain.parameters();
        fine.values[2] *= 1.3;
        let before = fine;
        chain.project_parameters(&mut fine);
        assert_eq!(fine, before);
    }

    #[test]
    fn the_coriolis_matrix_matches_rnea_and_m_dot_minus_2c_is_skew() {
        let r = Anthropomorphic3::<f64>::paper();
        let chain = SerialChain::anthropomorphic3(&r);
        let (q, qd) = (V3::new(0.3, 0.8, -1.4), V3::new(1.1, -0.6, 0.9));
        let cqd = chain.coriolis_matrix(&q, &qd) * qd;
        let bias = chain.dynamics(&q, &qd).bias - chain.gravity(&q);
        assert!((cqd - bias).amax() < 1e-12, "C q̇ = RNEA(q, q̇, 0) − G");
        // Ṁ by central differences along q̇.
        let h = 1e-6;
        let m_dot = (chain.mass_matrix(&(q + qd * h)) - chain.mass_matrix(&(q - qd * h))) / (2.0 * h);
        let n = m_dot - chain.coriolis_matrix(&q, &qd) * 2.0;
        assert!((n + n.transpose()).amax() < 1e-7, "Ṁ − 2C skew");
    }
}
