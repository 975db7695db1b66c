//! Natural path coordinates (paper Section 3): the moving trihedral (π, n, b) and the
//! curvature κ, with the center of curvature x_o = p + n/κ used by the transversal law (41).

use crate::scalar::Real;
use nalgebra::Vector3;

/// The natural coordinate frame of a curve at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NaturalFrame<T: Real> {
    /// Unit tangent π (15).
    pub tangent: Vector3<T>,
    /// Unit normal n (20); on a straight piece any fixed unit vector ⟂ π.
    pub normal: Vector3<T>,
    /// Unit binormal b = π × n (23).
    pub binormal: Vector3<T>,
    /// Curvature κ = ‖dπ/ds‖ ≥ 0 (21).
    pub curvature: T,
}

impl<T: Real> NaturalFrame<T> {
    /// Radius of curvature R = 1/κ (22), `None` on a straight piece (κ = 0).
    pub fn radius(&self) -> Option<T> {
        (self.curvature > T::zero()).then(|| T::one() / self.curvature)
    }

    /// Center of curvature x_o = p + n/κ for the curve point `p`; `None` when κ = 0.
    pub fn center_of_curvature(&self, p: &Vector3<T>) -> Option<Vector3<T>> {
        self.radius().map(|r| p + self.normal * r)
    }

    /// The curve's point and unit tangent a distance `ds` along it from the point `p` where
    /// this frame was taken, to second order in `ds` from (15)–(21): p + π ds + ½ κ n ds² and
    /// π + κ n ds (dπ/ds = κ n), the tangent normalised. The point's error is of order
    /// κ² ds³ (on a circle κ² ds³ / 6), the tangent's κ² ds² — at a table's row spacing, far
    /// below the distances the transversal law steers. No kinematics: the tracker's reference
    /// point between two rows without a forward-kinematics call.
    pub fn point_ahead(&self, p: &Vector3<T>, ds: T) -> (Vector3<T>, Vector3<T>) {
        let bend = self.curvature * ds;
        let point = p + self.tangent * ds + self.normal * (T::of(0.5) * bend * ds);
        let tangent = self.tangent + self.normal * bend;
        let length = tangent.norm_squared().square_root();
        (point, tangent / length)
    }

    /// The frame of a curve from its first two derivatives with respect to any regular
    /// parameter: π = p′/‖p′‖, κ = ‖p′ × p″‖/‖p′‖³, n ∥ (p′ × p″) × p′, b = π × n.
    ///
    /// Below `straight_curvature` the normal is undefined; then n is chosen ⟂ π as the
    /// component of `fallback_binormal × π` (for planar paths pass the plane normal z, which
    /// keeps b = z). Returns `None` if p′ = 0 or the fallback is parallel to π.
    pub fn from_derivatives(
        d1: &Vector3<T>,
        d2: &Vector3<T>,
        straight_curvature: T,
        fallback_binormal: &Vector3<T>,
    ) -> Option<Self> {
        let speed = d1.norm();
        if !(speed > T::zero()) {
            return None;
        }
        let tangent = d1 / speed;
        let cross = d1.cross(d2);
        let curvature = cross.norm() / (speed * speed * speed);
        let normal = if curvature > straight_curvature {
            cross.cross(d1).try_normalize(T::zero())?
        } else {
            fallback_binormal.cross(&tangent).try_normalize(T::of(1e-6))?
        };
        let curvature = if curvature > straight_curvature { curvature } else { T::zero() };
        Some(NaturalFrame { tangent, normal, binormal: tangent.cross(&normal), curvature })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_frame_points_to_the_center() {
        // Counter-clockwise circle of radius 1 about (0.5, 1.5), at the bottom point.
        let (r, theta) = (1.0f64, -core::f64::consts::FRAC_PI_2);
        let p = Vector3::new(0.5 + r * theta.cos(), 1.5 + r * theta.sin(), 0.0);
        let d1 = Vector3::new(-theta.sin(), theta.cos(), 0.0);
        let d2 = Vector3::new(-theta.cos(), -theta.sin(), 0.0) / r;
        let fr = NaturalFrame::from_derivatives(&d1, &d2, 1e-9, &Vector3::z()).unwrap();
        assert!((fr.curvature - 1.0 / r).abs() < 1e-12);
        assert!((fr.center_of_curvature(&p).unwrap() - Vector3::new(0.5, 1.5, 0.0)).norm() < 1e-12);
        assert!((fr.binormal - Vector3::z()).norm() < 1e-12, "counter-clockwise: b = +z");
        assert_eq!(fr.radius(), Some(1.0));
    }

    #[test]
    fn any_parametrisation_gives_the_same_frame() {
        // Circle of radius 2 traversed at speed 3 (not by arc length).
        let d1 = Vector3::<f64>::new(0.0, 6.0, 0.0);
        let d2 = Vector3::new(-18.0, 0.0, 0.0); // speed² / R along −x
        let fr = NaturalFrame::from_derivatives(&d1, &d2, 1e-9, &Vector3::z()).unwrap();
        assert!((fr.curvature - 0.5).abs() < 1e-12);
        assert!((fr.normal + Vector3::x()).norm() < 1e-12);
    }

    #[test]
    fn straight_piece_uses_the_fallback_binormal() {
        let fr = NaturalFrame::<f64>::from_derivatives(
            &Vector3::new(3.0, 4.0, 0.0),
            &Vector3::zeros(),
            1e-9,
            &Vector3::z(),
        )
        .unwrap();
        assert_eq!(fr.curvature, 0.0);
        assert_eq!(fr.radius(), None);
        assert_eq!(fr.center_of_curvature(&Vector3::zeros()), None);
        assert!((fr.binormal - Vector3::z()).norm() < 1e-12);
        assert!(fr.normal.dot(&fr.tangent).abs() < 1e-12);
        assert!(
            NaturalFrame::from_derivatives(&Vector3::zeros(), &Vector3::x(), 1e-9, &Vector3::z()).is_none()
        );
        assert!(
            NaturalFrame::from_derivatives(&Vector3::z(), &Vector3::zeros(), 1e-9, &Vector3::z()).is_none()
        );
    }

    #[test]
    fn the_point_ahead_is_on_the_circle_to_third_order() {
        // Radius 0.4 m, counter-clockwise about the origin, frame taken at (0.4, 0, 0).
        let r = 0.4f64;
        let fr = NaturalFrame {
            tangent: Vector3::y(),
            normal: -Vector3::x(),
            binormal: Vector3::z(),
            curvature: 1.0 / r,
        };
        let p = Vector3::new(r, 0.0, 0.0);
        for ds in [0.0, 1e-3, 2e-3, 1e-2] {
            let (point, tangent) = fr.point_ahead(&p, ds);
            let th = ds / r;
            let exact = Vector3::new(r * th.cos(), r * th.sin(), 0.0);
            let exact_tangent = Vector3::new(-th.sin(), th.cos(), 0.0);
            // The bounds of the doc: κ² ds³ / 6 for the point, κ² ds² for the tangent.
            assert!((point - exact).norm() <= ds.powi(3) / (6.0 * r * r) + 1e-15, "ds {ds}");
            assert!((tangent - exact_tangent).norm() <= (ds / r).powi(2) + 1e-15, "ds {ds}");
            assert!((tangent.norm() - 1.0).abs() < 1e-15);
        }
        // A straight piece: exactly along π.
        let line = NaturalFrame { curvature: 0.0, ..fr };
        let (point, tangent) = line.point_ahead(&p, 0.3);
        assert!((point - Vector3::new(r, 0.3, 0.0)).norm() < 1e-15 && tangent == Vector3::y());
    }
}
