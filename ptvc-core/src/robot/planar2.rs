//! The planar two-link arm of the paper's Section 7.1, equations (58)–(66), with every
//! parameter a field.
//!
//! Joint 1 turns link 1 about the z axis at the origin, q1 measured from +x1; q2 is the angle
//! of link 2 relative to link 1. Gravity acts along −x2. The paper writes (59)–(66) for equal
//! links with the CoM at l/2; here they are in the general form (CoM at distance `c_i` from
//! joint i, inertia `i_i` about the CoM), which reduces to the paper's for c_i = l/2.

use super::{
    at_least, fingerprint_of, Dynamics, JointMatrix, JointVector, MomentumRegressor, Parameters,
    PositionJacobian, Robot,
};
use crate::scalar::Real;
use nalgebra::{Matrix2, Vector2, Vector3};

/// Planar two-link arm (58)–(66).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Planar2<T> {
    /// Length of link 1 (m).
    pub l1: T,
    /// Length of link 2 (m).
    pub l2: T,
    /// Mass of link 1 (kg).
    pub m1: T,
    /// Mass of link 2 (kg).
    pub m2: T,
    /// Distance from joint 1 to the CoM of link 1 (m).
    pub c1: T,
    /// Distance from joint 2 to the CoM of link 2 (m).
    pub c2: T,
    /// Moment of inertia of link 1 about its CoM (kg m²).
    pub i1: T,
    /// Moment of inertia of link 2 about its CoM (kg m²).
    pub i2: T,
    /// Gravitational acceleration along −x2 (m/s²).
    pub g: T,
}

impl<T: Real> Planar2<T> {
    /// The paper's robot (Section 7.1): m = 1 kg, l = 2 m, CoM at l/2, I = 1 kg m², g = 9.81.
    pub fn paper() -> Self {
        let one = T::one();
        let two = T::of(2.0);
        Planar2 { l1: two, l2: two, m1: one, m2: one, c1: one, c2: one, i1: one, i2: one, g: T::of(9.81) }
    }

    /// The same arm in another scalar (e.g. the f32 copy a firmware runs; rounded for f32).
    pub fn cast<U: Real>(&self) -> Planar2<U> {
        let c = |x: T| U::of(x.to_f64());
        Planar2 {
            l1: c(self.l1),
            l2: c(self.l2),
            m1: c(self.m1),
            m2: c(self.m2),
            c1: c(self.c1),
            c2: c(self.c2),
            i1: c(self.i1),
            i2: c(self.i2),
            g: c(self.g),
        }
    }

    fn terms(&self, q: &Vector2<T>) -> (T, T, T, T) {
        let (s2, c2) = q[1].sincos();
        (c2, s2, q[0].sincos().1, (q[0] + q[1]).sincos().1)
    }
}

impl<T: Real> Robot<T, 2> for Planar2<T> {
    fn mass_matrix(&self, q: &JointVector<T, 2>) -> JointMatrix<T, 2> {
        let cos2 = q[1].sincos().1;
        let two = T::of(2.0);
        // (59)–(61) in general form.
        let m22 = self.m2 * self.c2 * self.c2 + self.i2;
        let m12 = m22 + self.m2 * self.l1 * self.c2 * cos2;
        let m11 = self.m1 * self.c1 * self.c1
            + self.i1
            + self.m2 * (self.l1 * self.l1 + two * self.l1 * self.c2 * cos2)
            + m22;
        Matrix2::new(m11, m12, m12, m22)
    }

    fn coriolis_matrix(&self, q: &JointVector<T, 2>, qd: &JointVector<T, 2>) -> JointMatrix<T, 2> {
        // (62)–(64): c = −m2 l1 c2 sin q2.
        let c = -self.m2 * self.l1 * self.c2 * q[1].sincos().0;
        Matrix2::new(c * qd[1], c * (qd[0] + qd[1]), -c * qd[0], T::zero())
    }

    fn gravity(&self, q: &JointVector<T, 2>) -> JointVector<T, 2> {
        // (65)–(66).
        let g12 = self.m2 * self.c2 * self.g * (q[0] + q[1]).sincos().1;
        Vector2::new((self.m1 * self.c1 + self.m2 * self.l1) * self.g * q[0].sincos().1 + g12, g12)
    }

    fn tool_position(&self, q: &JointVector<T, 2>) -> Vector3<T> {
        self.kinematics(q).0
    }

    fn position_jacobian(&self, q: &JointVector<T, 2>) -> PositionJacobian<T, 2> {
        self.kinematics(q).1
    }

    fn kinematics(&self, q: &JointVector<T, 2>) -> (Vector3<T>, PositionJacobian<T, 2>) {
        let (s1, c1) = q[0].sincos();
        let (s12, c12) = (q[0] + q[1]).sincos();
        let (x, y) = (self.l1 * c1 + self.l2 * c12, self.l1 * s1 + self.l2 * s12);
        let z = T::zero();
        (Vector3::new(x, y, z), PositionJacobian::<T, 2>::new(-y, -self.l2 * s12, x, self.l2 * c12, z, z))
    }

    fn fingerprint(&self) -> u32 {
        fingerprint_of(
            b"planar2",
            &[self.l1, self.l2, self.m1, self.m2, self.c1, self.c2, self.i1, self.i2, self.g],
        )
    }

    /// θ = (J1, h1, m2, h2, J2) with h_i = m_i c_i and J_i = i_i + m_i c_i²: (59)–(66) are
    /// M11 = J1 + m2 l1² + J2 + 2 h2 l1 cos q2, M12 = J2 + h2 l1 cos q2, M22 = J2,
    /// G1 = (h1 + m2 l1) g cos q1 + h2 g cos(q1 + q2), G2 = h2 g cos(q1 + q2); m1 enters only
    /// through h1 and J1.
    fn parameters(&self) -> Parameters<T> {
        let mut p = Parameters::none();
        let (h1, h2) = (self.m1 * self.c1, self.m2 * self.c2);
        let values = [self.i1 + h1 * self.c1, h1, self.m2, h2, self.i2 + h2 * self.c2];
        let (m1l1, m2l2) = (self.m1 * self.l1, self.m2 * self.l2);
        let scales = [m1l1 * self.l1, m1l1, self.m2, m2l2, m2l2 * self.l2];
        p.values[..5].copy_from_slice(&values);
        p.scales[..5].copy_from_slice(&scales);
        p.len = 5;
        p.last_link = 0b11100;
        p.masses = 0b00100;
        p
    }

    fn set_parameters(&mut self, theta: &Parameters<T>) {
        let [j1, h1, m2, h2, j2, ..] = theta.values;
        // m1 is not a parameter (any positive m1 gives the same dynamics): keep it.
        if !(self.m1 > T::zero()) {
            self.m1 = T::one();
        }
        self.c1 = h1 / self.m1;
        self.i1 = j1 - h1 * self.c1;
        if m2 > T::zero() {
            self.m2 = m2;
            self.c2 = h2 / m2;
            self.i2 = j2 - h2 * self.c2;
        }
    }

    fn project_parameters(&self, theta: &mut Parameters<T>) {
        let small = T::of(1e-3);
        let (v, s) = (&mut theta.values, &theta.scales);
        // m2 > 0 (set_parameters divides by it), J1 + m2 l1² > 0 and J2 > 0, and
        // det M = (J1 + m2 l1²) J2 − h2² l1² cos² q2 + … ≥ (J1 + m2 l1²) J2 − h2² l1² > 0: M
        // positive definite at every q. Only identifiable combinations enter (m2 alone is
        // not: J1 + m2 l1² and h1 + m2 l1 are).
        at_least(&mut v[2], small * s[2]);
        let l1sq = self.l1 * self.l1;
        let pi1_min = small * (s[0] + s[2] * l1sq);
        if v[0] + v[2] * l1sq < pi1_min {
            v[0] = pi1_min - v[2] * l1sq;
        }
        let pi1 = v[0] + v[2] * l1sq;
        let j2_min = (T::one() + small) * v[3] * v[3] * l1sq / pi1 + small * s[4];
        at_least(&mut v[4], j2_min);
    }

    fn momentum_regressor(&self, q: &JointVector<T, 2>, qd: &JointVector<T, 2>) -> MomentumRegressor<T, 2> {
        let (cos2, sin2, cos1, cos12) = self.terms(q);
        let (l1, g) = (self.l1, self.g);
        let (w1, w2) = (qd[0], qd[1]);
        let w12 = w1 + w2;
        let mut r = MomentumRegressor::zeros();
        let col = |r: &mut MomentumRegressor<T, 2>, j: usize, p: [T; 2], d: [T; 2]| {
            r.momentum[(0, j)] = p[0];
            r.momentum[(1, j)] = p[1];
            r.drift[(0, j)] = d[0];
            r.drift[(1, j)] = d[1];
        };
        let z = T::zero();
        col(&mut r, 0, [w1, z], [z, z]);
        col(&mut r, 1, [z, z], [-g * cos1, z]);
        col(&mut r, 2, [l1 * l1 * w1, z], [-l1 * g * cos1, z]);
        let l1c2 = l1 * cos2;
        // ½ q̇ᵀ ∂M_h2/∂q2 q̇ = −l1 sin q2 q̇1 (q̇1 + q̇2), on joint 2.
        col(&mut r, 3, [l1c2 * (w1 + w12), l1c2 * w1], [-g * cos12, -l1 * sin2 * w1 * w12 - g * cos12]);
        col(&mut r, 4, [w12, w12], [z, z]);
        r
    }

    fn dynamics(&self, q: &JointVector<T, 2>, qd: &JointVector<T, 2>) -> Dynamics<T, 2> {
        let (cos2, sin2, cos1, cos12) = self.terms(q);
        let two = T::of(2.0);
        let m2c2 = self.m2 * self.c2;
        let m22 = m2c2 * self.c2 + self.i2;
        let m12 = m22 + m2c2 * self.l1 * cos2;
        let m11 = self.m1 * self.c1 * self.c1
            + self.i1
            + self.m2 * self.l1 * self.l1
            + two * m2c2 * self.l1 * cos2
            + m22;
        let c = -m2c2 * self.l1 * sin2;
        let g12 = m2c2 * self.g * cos12;
        let bias = Vector2::new(
            c * (two * qd[0] + qd[1]) * qd[1] + (self.m1 * self.c1 + self.m2 * self.l1) * self.g * cos1 + g12,
            -c * qd[0] * qd[0] + g12,
        );
        Dynamics { mass: Matrix2::new(m11, m12, m12, m22), bias }
    }
}
