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

use super::{
    at_least, christoffel, fingerprint_of, Dynamics, JointMatrix, JointVector, MomentumRegressor, Parameters,
    PositionJacobian, Robot,
};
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

    /// θ = (I1yy, I2xx, J2yy, J2zz, h2, m3, h3, I3xx, J3yy, J3zz), with h_i = m_i c_i and
    /// J = I + m c² about the joint's own axes. In them
    /// M11 = I1yy + I2xx s2² + J2yy c2² + I3xx s23² + J3yy c23² + m3 a2² c2² + 2 a2 h3 c2 c23,
    /// M22 = J2zz + m3 a2² + 2 a2 h3 cos q3 + J3zz, M23 = J3zz + a2 h3 cos q3, M33 = J3zz,
    /// G2 = g (h2 + m3 a2) c2 + g h3 c23, G3 = g h3 c23; m2 enters only through h2 and the J2.
    fn parameters(&self) -> Parameters<T> {
        let (h2, h3) = (self.m2 * self.c2, self.m3 * self.c3);
        let (j2, j3) = (h2 * self.c2, h3 * self.c3);
        let values = [
            self.inertia1[1],
            self.inertia2[0],
            self.inertia2[1] + j2,
            self.inertia2[2] + j2,
            h2,
            self.m3,
            h3,
            self.inertia3[0],
            self.inertia3[1] + j3,
            self.inertia3[2] + j3,
        ];
        let (m2a2, m3a3) = (self.m2 * self.a2, self.m3 * self.a3);
        let (i2, i3) = (m2a2 * self.a2, m3a3 * self.a3);
        let mut p = Parameters::none();
        p.values = values;
        p.scales = [i2, i2, i2, i2, m2a2, self.m3, m3a3, i3, i3, i3];
        p.len = 10;
        p.last_link = 0b11_1110_0000;
        p.masses = 0b00_0010_0000;
        p
    }

    fn set_parameters(&mut self, theta: &Parameters<T>) {
        let [i1yy, i2xx, j2yy, j2zz, h2, m3, h3, i3xx, j3yy, j3zz] = theta.values;
        // m2 is not a parameter (any positive m2 gives the same dynamics): keep it.
        if !(self.m2 > T::zero()) {
            self.m2 = T::one();
        }
        self.inertia1[1] = i1yy;
        self.c2 = h2 / self.m2;
        let j2 = h2 * self.c2;
        self.inertia2 = [i2xx, j2yy - j2, j2zz - j2];
        if m3 > T::zero() {
            self.m3 = m3;
            self.c3 = h3 / m3;
            let j3 = h3 * self.c3;
            self.inertia3 = [i3xx, j3yy - j3, j3zz - j3];
        }
    }

    fn project_parameters(&self, theta: &mut Parameters<T>) {
        let small = T::of(1e-3);
        let (v, s) = (&mut theta.values, &theta.scales);
        // The inertias I1yy, I2xx, I3xx and the mass m3 (set_parameters divides by it)
        // positive; then M is positive definite at every q when the two quadratic forms
        // (J2yy + m3 a2²) c2² + 2 a2 h3 c2 c23 + J3yy c23² (in M11) and the 2–3 block, whose
        // determinant is ≥ (J2zz + m3 a2²) J3zz − a2² h3², are: both need
        // (J2• + m3 a2²) J3• > a2² h3². Only identifiable combinations enter (m3 alone is not).
        for j in [0, 1, 5, 7] {
            at_least(&mut v[j], small * s[j]);
        }
        let a2sq = self.a2 * self.a2;
        let h3sq = v[6] * v[6] * a2sq;
        for (outer, inner) in [(2, 8), (3, 9)] {
            let floor = small * (s[outer] + s[5] * a2sq);
            if v[outer] + v[5] * a2sq < floor {
                v[outer] = floor - v[5] * a2sq;
            }
            let a = v[outer] + v[5] * a2sq;
            at_least(&mut v[inner], (T::one() + small) * h3sq / a + small * s[inner]);
        }
    }

    fn momentum_regressor(&self, q: &JointVector<T, 3>, qd: &JointVector<T, 3>) -> MomentumRegressor<T, 3> {
        let a = Angles::of(q);
        let (a2, g) = (self.a2, self.g);
        let (w1, w2, w3) = (qd[0], qd[1], qd[2]);
        let w23 = w2 + w3;
        let half_w1sq = T::of(0.5) * w1 * w1;
        let two = T::of(2.0);
        let sin_2q2 = two * a.s2 * a.c2;
        let sin_2q23 = two * a.s23 * a.c23;
        let z = T::zero();
        let mut r = MomentumRegressor::zeros();
        let mut col = |j: usize, p: [T; 3], d: [T; 3]| {
            for i in 0..3 {
                r.momentum[(i, j)] = p[i];
                r.drift[(i, j)] = d[i];
            }
        };
        // Row i of a drift column: ½ q̇ᵀ ∂M_j/∂q_i q̇ − G_j,i (M depends on q2 and q3 only).
        col(0, [w1, z, z], [z, z, z]);
        col(1, [a.s2 * a.s2 * w1, z, z], [z, half_w1sq * sin_2q2, z]);
        col(2, [a.c2 * a.c2 * w1, z, z], [z, -half_w1sq * sin_2q2, z]);
        col(3, [z, w2, z], [z, z, z]);
        col(4, [z, z, z], [z, -g * a.c2, z]);
        col(
            5,
            [a2 * a2 * a.c2 * a.c2 * w1, a2 * a2 * w2, z],
            [z, -half_w1sq * a2 * a2 * sin_2q2 - g * a2 * a.c2, z],
        );
        let sin_2q2_q3 = a.s2 * a.c23 + a.c2 * a.s23;
        col(
            6,
            [two * a2 * a.c2 * a.c23 * w1, a2 * a.c3 * (two * w2 + w3), a2 * a.c3 * w2],
            [
                z,
                -a2 * w1 * w1 * sin_2q2_q3 - g * a.c23,
                -a2 * w1 * w1 * a.c2 * a.s23 - a2 * a.s3 * w2 * w23 - g * a.c23,
            ],
        );
        col(7, [a.s23 * a.s23 * w1, z, z], [z, half_w1sq * sin_2q23, half_w1sq * sin_2q23]);
        col(8, [a.c23 * a.c23 * w1, z, z], [z, -half_w1sq * sin_2q23, -half_w1sq * sin_2q23]);
        col(9, [z, w23, w23], [z, z, z]);
        r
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
