//! The planar two-link arm of the paper's Section 7.1, equations (58)–(66), with every
//! parameter a field.
//!
//! Joint 1 turns link 1 about the z axis at the origin, q1 measured from +x1; q2 is the angle
//! of link 2 relative to link 1. Gravity acts along −x2. The paper writes (59)–(66) for equal
//! links with the CoM at l/2; here they are in the general form (CoM at distance `c_i` from
//! joint i, inertia `i_i` about the CoM), which reduces to the paper's for c_i = l/2.

use super::{fingerprint_of, Dynamics, JointMatrix, JointVector, PositionJacobian, Robot};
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
