//! The three-joint anthropomorphic arm of Siciliano et al., *Robotics: Modelling, Planning
//! and Control*, §2.9.4, used in the paper's Section 7.3.
//!
//! Standard Denavit–Hartenberg parameters (a, α, d, θ): link 1 (0, π/2, 0, q1),
//! link 2 (a2, 0, 0, q2), link 3 (a3, 0, 0, q3); base and shoulder at the origin, z up,
//! gravity along −z. The tool point is the origin of frame 3. The CoM of links 2 and 3 lies
//! on the link at `c2`, `c3` from its proximal joint; the CoM of link 1 lies on the joint-1
//! axis, so only its inertia matters. Inertias are diagonal about the CoM, in DH frame i.
//! The closed form below comes from the Lagrangian: ω₂ = (q̇1 sin q2, q̇1 cos q2, q̇2) and
//! ω₃ = (q̇1 sin q23, q̇1 cos q23, q̇2 + q̇3) in frames 2 and 3.

use super::{christoffel, fingerprint_of, Dynamics, JointMatrix, JointVector, PositionJacobian, Robot};
use crate::scalar::Real;
use nalgebra::{Matrix3, Vector3};

/// Anthropomorphic arm, Siciliano §2.9.4, with per-link mass, CoM and diagonal inertia.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Anthropomorphic3<T> {
    /// Length of link 2, DH a2 (m).
    pub a2: T,
    /// Length of link 3, DH a3 (m).
    pub a3: T,
    /// Mass of link 2 (kg).
    pub m2: T,
    /// Mass of link 3 (kg).
    pub m3: T,
    /// CoM of link 2: distance from joint 2 along the link (m).
    pub c2: T,
    /// CoM of link 3: distance from joint 3 along the link (m).
    pub c3: T,
    /// Diagonal inertia (Ixx, Iyy, Izz) of link 1 about its CoM in DH frame 1 (kg m²);
    /// the joint-1 axis is y₁, so only Iyy enters.
    pub inertia1: [T; 3],
    /// Diagonal inertia of link 2 about its CoM in DH frame 2 (kg m²).
    pub inertia2: [T; 3],
    /// Diagonal inertia of link 3 about its CoM in DH frame 3 (kg m²).
    pub inertia3: [T; 3],
    /// Gravitational acceleration along −z (m/s²).
    pub g: T,
}

impl<T: Real> Anthropomorphic3<T> {
    /// The paper's robot (Section 7.3): m2 = m3 = 1 kg, a2 = a3 = 2 m, CoM mid-link,
    /// I = diag(1, 1, 1) kg m², g = 9.81.
    pub fn paper() -> Self {
        let one = T::one();
        let two = T::of(2.0);
        Anthropomorphic3 {
            a2: two,
            a3: two,
            m2: one,
            m3: one,
            c2: one,
            c3: one,
            inertia1: [one; 3],
            inertia2: [one; 3],
            inertia3: [one; 3],
            g: T::of(9.81),
        }
    }

    /// The same arm in another scalar (e.g. the f32 copy a firmware runs; rounded for f32).
    pub fn cast<U: Real>(&self) -> Anthropomorphic3<U> {
        let c = |x: T| U::of(x.to_f64());
        let i = |v: [T; 3]| v.map(c);
        Anthropomorphic3 {
            a2: c(self.a2),
            a3: c(self.a3),
            m2: c(self.m2),
            m3: c(self.m3),
            c2: c(self.c2),
            c3: c(self.c3),
            inertia1: i(self.inertia1),
            inertia2: i(self.inertia2),
            inertia3: i(self.inertia3),
            g: c(self.g),
        }
    }
}

/// The trigonometry of q2, q2 + q3 and q3 that M, C and G share: two `sin_cos` calls, with
/// sin q3 and cos q3 from the difference formulas.
#[derive(Clone, Copy)]
struct Angles<T> {
    s2: T,
    c2: T,
    s23: T,
    c23: T,
    s3: T,
    c3: T,
}

impl<T: Real> Angles<T> {
    fn of(q: &JointVector<T, 3>) -> Self {
        let (s2, c2) = q[1].sincos();
        let (s23, c23) = (q[1] + q[2]).sincos();
        // q3 = (q2 + q3) − q2.
        Angles { s2, c2, s23, c23, s3: s23 * c2 - c23 * s2, c3: c23 * c2 + s23 * s2 }
    }
}

impl<T: Real> Anthropomorphic3<T> {
    fn mass_at(&self, a: &Angles<T>) -> JointMatrix<T, 3> {
        let [_, i1yy, _] = self.inertia1;
        let [i2xx, i2yy, i2zz] = self.inertia2;
        let [i3xx, i3yy, i3zz] = self.inertia3;
        let rho2 = self.c2 * a.c2;
        let rho3 = self.a2 * a.c2 + self.c3 * a.c23;
        let m11 = i1yy
            + i2xx * a.s2 * a.s2
            + i2yy * a.c2 * a.c2
            + self.m2 * rho2 * rho2
            + i3xx * a.s23 * a.s23
            + i3yy * a.c23 * a.c23
            + self.m3 * rho3 * rho3;
        let m33 = i3zz + self.m3 * self.c3 * self.c3;
        let m23 = m33 + self.m3 * self.a2 * self.c3 * a.c3;
        let m22 = i2zz
            + self.m2 * self.c2 * self.c2
            + self.m3 * self.a2 * self.a2
            + T::of(2.0) * self.m3 * self.a2 * self.c3 * a.c3
            + m33;
        let z = T::zero();
        Matrix3::new(m11, z, z, z, m22, m23, z, m23, m33)
    }

    fn coriolis_at(&self, a: &Angles<T>, qd: &JointVector<T, 3>) -> JointMatrix<T, 3> {
        let two = T::of(2.0);
        let [i2xx, i2yy, _] = self.inertia2;
        let [i3xx, i3yy, _] = self.inertia3;
        let rho3 = self.a2 * a.c2 + self.c3 * a.c23;
        let z3 = self.a2 * a.s2 + self.c3 * a.s23;
        let sin_2q2 = two * a.s2 * a.c2;
        let sin_2q23 = two * a.s23 * a.c23;
        // ∂M/∂q2 and ∂M/∂q3 (M does not depend on q1).
        let dm11_dq2 = sin_2q2 * (i2xx - i2yy - self.m2 * self.c2 * self.c2) + sin_2q23 * (i3xx - i3yy)
            - two * self.m3 * rho3 * z3;
        let dm11_dq3 = sin_2q23 * (i3xx - i3yy) - two * self.m3 * rho3 * self.c3 * a.s23;
        let dm23_dq3 = -self.m3 * self.a2 * self.c3 * a.s3;
        let z = T::zero();
        let dm = [
            Matrix3::zeros(),
            Matrix3::new(dm11_dq2, z, z, z, z, z, z, z, z),
            Matrix3::new(dm11_dq3, z, z, z, two * dm23_dq3, dm23_dq3, z, dm23_dq3, z),
        ];
        christoffel(&dm, qd)
    }

    fn gravity_at(&self, a: &Angles<T>) -> JointVector<T, 3> {
        let g3 = self.g * self.m3 * self.c3 * a.c23;
        Vector3::new(T::zero(), self.g * (self.m2 * self.c2 + self.m3 * self.a2) * a.c2 + g3, g3)
    }

    fn dynamics_at(&self, a: &Angles<T>, qd: &JointVector<T, 3>) -> Dynamics<T, 3> {
        Dynamics { mass: self.mass_at(a), bias: self.coriolis_at(a, qd) * qd + self.gravity_at(a) }
    }

    fn kinematics_at(&self, (s1, c1): (T, T), a: &Angles<T>) -> (Vector3<T>, PositionJacobian<T, 3>) {
        let (s2, c2, s23, c23) = (a.s2, a.c2, a.s23, a.c23);
        let rho = self.a2 * c2 + self.a3 * c23;
        let height = self.a2 * s2 + self.a3 * s23;
        let jacobian = Matrix3::new(
            -s1 * rho,
            -c1 * height,
            -c1 * self.a3 * s23,
            c1 * rho,
            -s1 * height,
            -s1 * self.a3 * s23,
            T::zero(),
            rho,
            self.a3 * c23,
        );
        (Vector3::new(c1 * rho, s1 * rho, height), jacobian)
    }
}

impl<T: Real> Robot<T, 3> for Anthropomorphic3<T> {
    fn mass_matrix(&self, q: &JointVector<T, 3>) -> JointMatrix<T, 3> {
        self.mass_at(&Angles::of(q))
    }

    fn coriolis_matrix(&self, q: &JointVector<T, 3>, qd: &JointVector<T, 3>) -> JointMatrix<T, 3> {
        self.coriolis_at(&Angles::of(q), qd)
    }

    fn gravity(&self, q: &JointVector<T, 3>) -> JointVector<T, 3> {
        self.gravity_at(&Angles::of(q))
    }

    fn dynamics(&self, q: &JointVector<T, 3>, qd: &JointVector<T, 3>) -> Dynamics<T, 3> {
        self.dynamics_at(&Angles::of(q), qd)
    }

    fn tool_position(&self, q: &JointVector<T, 3>) -> Vector3<T> {
        self.kinematics(q).0
    }

    fn position_jacobian(&self, q: &JointVector<T, 3>) -> PositionJacobian<T, 3> {
        self.kinematics(q).1
    }

    fn kinematics(&self, q: &JointVector<T, 3>) -> (Vector3<T>, PositionJacobian<T, 3>) {
        self.kinematics_at(q[0].sincos(), &Angles::of(q))
    }

    fn dynamics_and_kinematics(
        &self,
        q: &JointVector<T, 3>,
        qd: &JointVector<T, 3>,
    ) -> (Dynamics<T, 3>, Vector3<T>, PositionJacobian<T, 3>) {
        let a = Angles::of(q);
        let (x, jac) = self.kinematics_at(q[0].sincos(), &a);
        (self.dynamics_at(&a, qd), x, jac)
    }

    fn fingerprint(&self) -> u32 {
        let [a, b, c] = self.inertia1;
        let [d, e, f] = self.inertia2;
        let [h, i, j] = self.inertia3;
        fingerprint_of(
            b"anthropomorphic3",
            &[self.a2, self.a3, self.m2, self.m3, self.c2, self.c3, a, b, c, d, e, f, h, i, j, self.g],
        )
    }
}
