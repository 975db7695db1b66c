//! The control law, one function per equation of the paper.
//!
//! - [`computed_torque`]: the basic controller (36).
//! - [`parametrise`]: the same law as τ = β1(σ) σ̈ + β2 (46), using the references (43)–(45).
//! - [`acceleration_bounds`]: bounds on σ̈ from the torque limits (47).
//! - [`least_violation`]: the σ̈ used when (47) leaves no admissible value.
//! - [`scaling_rate`]: adaptive trajectory scaling γ̇ (48).
//! - [`velocity_feedback`]: path-velocity feedback ψ (49).
//! - [`saturate`]: the saturation Ξ (50).
//! - [`transversal_velocity`]: the transversal references (41) and, below κ_l, (42).
//!
//! All are allocation-free, panic-free, and do a fixed amount of work for a given N.

use crate::frame::NaturalFrame;
use crate::linalg::{cholesky, cholesky_solve};
use crate::robot::{Dynamics, JointVector, PositionJacobian};
use crate::scalar::Real;
use nalgebra::{SMatrix, SVector, Vector3};

/// Computed-torque control (36): τ = M̂(q)(q̈_r + K_v(q̇_r − q̇) + K_p(q_r − q)) + Ĉq̇ + D̂q̇ + Ĝ.
/// `kp`, `kv` are the diagonals of K_p, K_v.
#[allow(clippy::too_many_arguments)]
pub fn computed_torque<T: Real, const N: usize>(
    model: &Dynamics<T, N>,
    q: &JointVector<T, N>,
    qd: &JointVector<T, N>,
    q_r: &JointVector<T, N>,
    qd_r: &JointVector<T, N>,
    qdd_r: &JointVector<T, N>,
    kp: &JointVector<T, N>,
    kv: &JointVector<T, N>,
) -> JointVector<T, N> {
    model.mass * (qdd_r + kv.component_mul(&(qd_r - qd)) + kp.component_mul(&(q_r - q))) + model.bias
}

/// τ = β1 σ̈ + β2 (46).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parametrisation<T: Real, const N: usize> {
    /// β1(σ) = M̂(q) f′(σ).
    pub beta1: JointVector<T, N>,
    /// β2 = M̂(q)(f″σ̇² + K_v(q̇_r − q̇) + K_p(q_r − q)) + Ĉq̇ + D̂q̇ + Ĝ.
    pub beta2: JointVector<T, N>,
    /// The feedback part of β2: M̂(q)(K_v(q̇_r − q̇) + K_p(q_r − q)), which carries the
    /// transversal correction q̇_r,⊥ through q̇_r.
    pub feedback: JointVector<T, N>,
}

impl<T: Real, const N: usize> Parametrisation<T, N> {
    /// The torque (46) for a path acceleration σ̈.
    pub fn torque(&self, sigma_ddot: T) -> JointVector<T, N> {
        self.beta1 * sigma_ddot + self.beta2
    }

    /// The same law with its feedback part scaled by λ: β1σ̈ + (β2 − feedback) + λ·feedback.
    pub fn with_feedback_scale(&self, lambda: T) -> Self {
        let feedback = self.feedback * lambda;
        Parametrisation { beta1: self.beta1, beta2: self.beta2 - self.feedback + feedback, feedback }
    }
}

/// Writes (36) as (46). The references are (43)–(45): q_r = f(σ), q̇_r = f′σ̇ + q̇_r,⊥,
/// q̈_r = f″σ̇² + f′σ̈ (39), so the σ̈-term is M̂ f′ and everything else is β2.
#[allow(clippy::too_many_arguments)]
pub fn parametrise<T: Real, const N: usize>(
    model: &Dynamics<T, N>,
    df: &JointVector<T, N>,
    ddf: &JointVector<T, N>,
    sigma_dot: T,
    q: &JointVector<T, N>,
    qd: &JointVector<T, N>,
    q_r: &JointVector<T, N>,
    qd_r: &JointVector<T, N>,
    kp: &JointVector<T, N>,
    kv: &JointVector<T, N>,
) -> Parametrisation<T, N> {
    let beta1 = model.mass * df;
    let feedback = model.mass * (kv.component_mul(&(qd_r - qd)) + kp.component_mul(&(q_r - q)));
    let beta2 = model.mass * (ddf * (sigma_dot * sigma_dot)) + feedback + model.bias;
    Parametrisation { beta1, beta2, feedback }
}

/// Bounds σ̈_min ≤ σ̈ ≤ σ̈_max of (47), with the joints that set them.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct AccelerationBounds<T> {
    /// σ̈_min = max_i σ̈_min^i (−T::MAX when no joint bounds it).
    pub lower: T,
    /// σ̈_max = min_i σ̈_max^i (T::MAX when no joint bounds it).
    pub upper: T,
    /// Joint that sets `lower`.
    pub lower_joint: Option<u8>,
    /// Joint that sets `upper`.
    pub upper_joint: Option<u8>,
}

impl<T: Real> AccelerationBounds<T> {
    /// True when no σ̈ satisfies every joint's limits (σ̈_min > σ̈_max).
    pub fn is_empty(&self) -> bool {
        !(self.lower <= self.upper)
    }
}

fn unbounded<T: Real>() -> T {
    T::max_value().unwrap_or(T::of(1e30))
}

/// |β1_i| at or below this fraction of max_j |β1_j| counts as β1_i = 0 in (47): that joint's
/// torque does not depend on σ̈, so it cannot bound it.
const BETA1_ZERO: f64 = 1e-6;

fn beta1_floor<T: Real, const N: usize>(beta1: &JointVector<T, N>) -> T {
    beta1.amax() * T::of(BETA1_ZERO)
}

/// Bounds on σ̈ (47) for per-joint limits `lower ≤ τ ≤ upper` of the current tick.
pub fn acceleration_bounds<T: Real, const N: usize>(
    p: &Parametrisation<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> AccelerationBounds<T> {
    let big = unbounded::<T>();
    let floor = beta1_floor(&p.beta1);
    let mut b = AccelerationBounds { lower: -big, upper: big, lower_joint: None, upper_joint: None };
    for i in 0..N {
        let (b1, b2) = (p.beta1[i], p.beta2[i]);
        if b1.abs() <= floor {
            continue; // β1 = 0 in (47): ±∞.
        }
        let at_min = (lower[i] - b2) / b1;
        let at_max = (upper[i] - b2) / b1;
        let (lo, hi) = if b1 > T::zero() { (at_min, at_max) } else { (at_max, at_min) };
        if lo > b.lower {
            b.lower = lo;
            b.lower_joint = Some(i as u8);
        }
        if hi < b.upper {
            b.upper = hi;
            b.upper_joint = Some(i as u8);
        }
    }
    b
}

/// The σ̈ to use when (47) is empty: the one that minimises the worst torque violation,
/// each joint's violation measured as a fraction of its torque range.
///
/// Joint i is violated by w_i · dist(σ̈, [σ̈_min^i, σ̈_max^i]) with w_i = |β1_i| / (τ_max,i −
/// τ_min,i). The maximum over joints is convex and piecewise linear in σ̈, and its minimum lies
/// where the steepest "too slow" branch of one joint meets the "too fast" branch of another:
/// σ̈ = (w_i σ̈_min^i + w_j σ̈_max^j)/(w_i + w_j). All N² candidates are tried: O(N³) work.
pub fn least_violation<T: Real, const N: usize>(
    p: &Parametrisation<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> T {
    let floor = beta1_floor(&p.beta1);
    let tiny = T::default_epsilon();
    // Per joint: (weight, lo, hi) of its admissible σ̈ interval, or None if β1_i = 0.
    let interval = |i: usize| -> Option<(T, T, T)> {
        let b1 = p.beta1[i];
        if b1.abs() <= floor {
            return None;
        }
        let at_min = (lower[i] - p.beta2[i]) / b1;
        let at_max = (upper[i] - p.beta2[i]) / b1;
        let (lo, hi) = if b1 > T::zero() { (at_min, at_max) } else { (at_max, at_min) };
        Some((b1.abs() / (upper[i] - lower[i]).max(tiny), lo, hi))
    };
    let worst = |u: T| {
        let mut w = T::zero();
        for i in 0..N {
            if let Some((wi, lo, hi)) = interval(i) {
                w = w.max(wi * (lo - u).max(u - hi).max(T::zero()));
            }
        }
        w
    };
    let mut best = T::zero();
    let mut best_cost = unbounded::<T>();
    for i in 0..N {
        for j in 0..N {
            if let (Some((wi, lo, _)), Some((wj, _, hi))) = (interval(i), interval(j)) {
                let u = (wi * lo + wj * hi) / (wi + wj);
                let cost = worst(u);
                if cost < best_cost {
                    best_cost = cost;
                    best = u;
                }
            }
        }
    }
    best
}

/// The largest feedback scale λ ∈ [0, 1] for which (47), written for the law with its
/// feedback scaled by λ ([`Parametrisation::with_feedback_scale`]), admits some σ̈ ≤ `cap`;
/// `None` when even the feedforward alone (λ = 0) admits none.
///
/// This is the rule for the two ways in which (47)–(50) break down under model errors:
/// empty bounds (σ̈_min > σ̈_max), and a lower bound that forces the path to accelerate
/// although σ̇ is already above the scaled nominal γṡ(σ) and the velocity feedback asks it to
/// slow down (σ̈_min > u_r). The latter happens where the time-optimal plan runs along the
/// maximum-velocity curve: slightly above it, following σ̈_min runs away, since a faster σ̇
/// raises f″σ̇² and with it σ̈_min. Rather than clipping each joint's torque on its own —
/// which turns the correction the feedback asks for, and with it the transversal term of
/// (41)–(42), into some other direction — the whole feedback is shrunk until the torque fits
/// the limits, so the correction keeps its direction at the largest size the actuators
/// allow. Exact: each pair of joints (i, j), and each joint against the cap, gives one linear
/// condition on λ. O(N²) work.
pub fn feasible_feedback_scale<T: Real, const N: usize>(
    p: &Parametrisation<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
    cap: T,
) -> Option<T> {
    let floor = beta1_floor(&p.beta1);
    let ff = p.beta2 - p.feedback;
    let (mut lam_lo, mut lam_hi) = (T::zero(), T::one());
    // Joint i admits σ̈ ∈ [lo_i + lo_slope_i λ, hi_i + hi_slope_i λ] (or constrains λ alone).
    let line = |i: usize| -> Option<(T, T, T, T)> {
        let b1 = p.beta1[i];
        if b1.abs() <= floor {
            return None;
        }
        let at_min = (lower[i] - ff[i]) / b1;
        let at_max = (upper[i] - ff[i]) / b1;
        let slope = -p.feedback[i] / b1;
        Some(if b1 > T::zero() { (at_min, slope, at_max, slope) } else { (at_max, slope, at_min, slope) })
    };
    let mut restrict = |offset: T, slope: T| -> bool {
        // offset + slope·λ ≤ 0
        if slope > T::zero() {
            lam_hi = lam_hi.min(-offset / slope);
        } else if slope < T::zero() {
            lam_lo = lam_lo.max(-offset / slope);
        } else if offset > T::zero() {
            return false;
        }
        true
    };
    for i in 0..N {
        match line(i) {
            None => {
                // τ_i = ff_i + λ fb_i must lie in [lower_i, upper_i] by itself.
                if !(restrict(ff[i] - upper[i], p.feedback[i]) && restrict(lower[i] - ff[i], -p.feedback[i]))
                {
                    return None;
                }
            }
            Some((lo_i, lo_slope, _, _)) => {
                if !restrict(lo_i - cap, lo_slope) {
                    return None;
                }
                for j in 0..N {
                    if let Some((_, _, hi_j, hi_slope)) = line(j) {
                        if !restrict(lo_i - hi_j, lo_slope - hi_slope) {
                            return None;
                        }
                    }
                }
            }
        }
    }
    (lam_lo <= lam_hi).then_some(lam_hi)
}

/// Saturation Ξ(u, lo, hi) of (50). Uses `max`/`min`, never panics (a NaN bound is ignored).
pub fn saturate<T: Real>(u: T, lo: T, hi: T) -> T {
    u.max(lo).min(hi)
}

/// Path-velocity feedback ψ (49): ξ_fb/2 (γ² ṡ(σ)² − σ̇²).
pub fn velocity_feedback<T: Real>(gamma: T, s_dot: T, sigma_dot: T, xi_fb: T) -> T {
    xi_fb * T::of(0.5) * (gamma * gamma * s_dot * s_dot - sigma_dot * sigma_dot)
}

/// The desired path acceleration u_r = ψ + ρ s̈(σ) of Section 5.6.2, with ρ = γ² as in the
/// paper except while the plan brakes (s̈ < 0) and the path is slower than the scaled nominal
/// (σ̇ < γṡ): then ρ = (σ̇/ṡ)², the braking of the nominal profile scaled through the current
/// state. This is continuous at σ̇ = γṡ and changes nothing on the nominal, but it removes a
/// stall of the plain law: at rest on a braking interval u_r = ψ + γ²s̈ is negative as soon
/// as b(σ) < 2|s̈|/ξ_fb, and σ would stop short of s_f for ever.
pub fn desired_acceleration<T: Real>(gamma: T, s_dot: T, s_ddot: T, sigma_dot: T, xi_fb: T) -> T {
    let scaled = gamma * s_dot;
    let rho = if s_ddot < T::zero() && sigma_dot < scaled && s_dot > T::zero() {
        let ratio = sigma_dot / s_dot;
        ratio * ratio
    } else {
        gamma * gamma
    };
    velocity_feedback(gamma, s_dot, sigma_dot, xi_fb) + rho * s_ddot
}

/// Rate of the trajectory scaling γ (48): ξ_sc σ̇ (σ̇/ṡ(σ) − γ) while σ̈ is saturated and
/// γ ṡ(σ) ≥ σ̇, else 0. Where ṡ(σ) ≈ 0 (the ends of the path) the ratio is undefined and γ is
/// held.
pub fn scaling_rate<T: Real>(gamma: T, s_dot: T, sigma_dot: T, saturated: bool, xi_sc: T) -> T {
    let eps = T::of(1e-6);
    if saturated && s_dot > eps && gamma * s_dot >= sigma_dot {
        xi_sc * sigma_dot * (sigma_dot / s_dot - gamma)
    } else {
        T::zero()
    }
}

/// Parameters of the transversal control (41)–(42).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransversalGains<T: Real, const N: usize> {
    /// Diagonal of K_⊥ (1/(m² s) in (41), 1/s in (42)).
    pub k_perp: JointVector<T, N>,
    /// κ_l: below this curvature the straight-line law (42) is used (1/m).
    pub kappa_low: T,
    /// Manipulability √det(JᵀJ) below which the inverse of J is damped (m^N).
    pub dls_threshold: T,
    /// Largest damping λ of the damped least-squares inverse, reached at a singularity (m).
    pub dls_damping: T,
    /// Bound on max_i |q̇_r,⊥,i| (rad/s); a larger correction is scaled down as a whole,
    /// keeping its direction. Not in the paper: far from the path (41) grows like r³ and
    /// would ask for joint speeds no actuator gives.
    pub max_correction_rate: T,
}

/// (G + λ²I)⁻¹ r for a Gram matrix G (JᵀJ or JJᵀ), with λ² = λ_max²(1 − (w/w₀)²) below the
/// manipulability threshold w₀, w = √det G. Zero when even the damped G is singular.
fn damped_solve<T: Real, const M: usize>(
    gram: &SMatrix<T, M, M>,
    r: &SVector<T, M>,
    threshold: T,
    damping: T,
) -> SVector<T, M> {
    let w = cholesky(gram).map_or(T::zero(), |(_, det)| det.sqrt());
    let lambda2 = if w < threshold {
        let ratio = w / threshold;
        damping * damping * (T::one() - ratio * ratio)
    } else {
        T::zero()
    };
    let damped = gram + SMatrix::<T, M, M>::identity() * lambda2;
    cholesky(&damped).map_or_else(SVector::zeros, |(l, _)| cholesky_solve(&l, r))
}

/// J(q)⁻¹ v as a damped least-squares inverse: (JᵀJ + λ²I)⁻¹ Jᵀ v for N ≤ 3 (for N < 3 this
/// is the pseudo-inverse of Remark 3) and Jᵀ(JJᵀ + λ²I)⁻¹ v for N > 3. λ² = λ_max²(1 − (w/w₀)²)
/// when the manipulability w = √det is below w₀, else 0 (Nakamura–Hanafusa). Fixed work.
pub fn damped_inverse_apply<T: Real, const N: usize>(
    jac: &PositionJacobian<T, N>,
    v: &Vector3<T>,
    threshold: T,
    damping: T,
) -> JointVector<T, N> {
    if N <= 3 {
        damped_solve(&(jac.transpose() * jac), &(jac.transpose() * v), threshold, damping)
    } else {
        jac.transpose() * damped_solve(&(jac * jac.transpose()), v, threshold, damping)
    }
}

/// The Cartesian correction of (41) or (42) before K_⊥ J⁻¹ is applied.
///
/// (41), κ ≥ κ_l: (R² − r²) n_op − ((x − x_o)·b) b, with x_o = p + n/κ the center of
/// curvature, n_op = x^{π,n} − x_o the in-plane offset from it and r = ‖n_op‖ (40).
/// R² − r² is evaluated as (R − r)(R + r) to keep f32 accurate at large R.
/// (42), κ < κ_l: −((x − x_r)·n) n − ((x − x_r)·b) b.
pub fn transversal_direction<T: Real>(
    x: &Vector3<T>,
    frame: &NaturalFrame<T>,
    anchor: &Vector3<T>,
    x_r: &Vector3<T>,
    kappa_low: T,
) -> Vector3<T> {
    let b = &frame.binormal;
    if frame.curvature >= kappa_low && frame.curvature > T::zero() {
        let radius = T::one() / frame.curvature;
        let x_o = anchor + frame.normal * radius;
        let off = x - x_o;
        let along_b = off.dot(b);
        let n_op = off - b * along_b;
        let r = n_op.norm();
        n_op * ((radius - r) * (radius + r)) - b * along_b
    } else {
        let e = x - x_r;
        let n = &frame.normal;
        -(n * e.dot(n)) - b * e.dot(b)
    }
}

/// Transversal velocity reference q̇_r,⊥ of (41)/(42): K_⊥ J(q)⁻¹ (correction).
pub fn transversal_velocity<T: Real, const N: usize>(
    x: &Vector3<T>,
    jac: &PositionJacobian<T, N>,
    frame: &NaturalFrame<T>,
    anchor: &Vector3<T>,
    x_r: &Vector3<T>,
    gains: &TransversalGains<T, N>,
) -> JointVector<T, N> {
    let v = transversal_direction(x, frame, anchor, x_r, gains.kappa_low);
    let qd =
        gains.k_perp.component_mul(&damped_inverse_apply(jac, &v, gains.dls_threshold, gains.dls_damping));
    let peak = qd.amax();
    if peak > gains.max_correction_rate && peak > T::zero() {
        qd * (gains.max_correction_rate / peak)
    } else {
        qd
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{Anthropomorphic3, Planar2, Robot};
    use nalgebra::{Vector2, Vector3 as V3};
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn parametrisation_equals_computed_torque(
            q in prop::array::uniform3(-2.0..2.0f64), qd in prop::array::uniform3(-2.0..2.0f64),
            qr in prop::array::uniform3(-2.0..2.0f64), perp in prop::array::uniform3(-1.0..1.0f64),
            df in prop::array::uniform3(-2.0..2.0f64), ddf in prop::array::uniform3(-5.0..5.0f64),
            sigma_dot in 0.0..3.0f64, sigma_ddot in -20.0..20.0f64,
        ) {
            let robot = Anthropomorphic3::<f64>::paper();
            let (q, qd, q_r) = (V3::from(q), V3::from(qd), V3::from(qr));
            let (df, ddf) = (V3::from(df), V3::from(ddf));
            let model = robot.dynamics(&q, &qd);
            let (kp, kv) = (V3::repeat(64.0), V3::repeat(16.0));
            let qd_r = df * sigma_dot + V3::from(perp); // (44)
            let qdd_r = ddf * sigma_dot * sigma_dot + df * sigma_ddot; // (39), (45)
            let direct = computed_torque(&model, &q, &qd, &q_r, &qd_r, &qdd_r, &kp, &kv);
            let p = parametrise(&model, &df, &ddf, sigma_dot, &q, &qd, &q_r, &qd_r, &kp, &kv);
            prop_assert!((p.torque(sigma_ddot) - direct).amax() < 1e-9);
        }

        #[test]
        fn bounds_keep_every_joint_inside_its_limits(
            b1 in prop::array::uniform3(-5.0..5.0f64), b2 in prop::array::uniform3(-30.0..30.0f64),
            t in 0.0..1.0f64,
        ) {
            let p = Parametrisation { beta1: V3::from(b1), beta2: V3::from(b2), feedback: V3::zeros() };
            let (lo, hi) = (V3::repeat(-40.0), V3::new(40.0, 35.0, 45.0));
            let b = acceleration_bounds(&p, &lo, &hi);
            if !b.is_empty() && b.lower.abs() < 1e20 && b.upper.abs() < 1e20 {
                let u = b.lower + t * (b.upper - b.lower);
                let tau = p.torque(u);
                for i in 0..3 {
                    prop_assert!(tau[i] >= lo[i] - 1e-9 && tau[i] <= hi[i] + 1e-9);
                }
            }
        }

        #[test]
        fn least_violation_is_the_minimax(
            b1 in prop::array::uniform3(-5.0..5.0f64), b2 in prop::array::uniform3(-80.0..80.0f64),
        ) {
            let p = Parametrisation { beta1: V3::from(b1), beta2: V3::from(b2), feedback: V3::zeros() };
            let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
            let worst = |u: f64| {
                let tau = p.torque(u);
                (0..3).map(|i| (tau[i] - hi[i]).max(lo[i] - tau[i]).max(0.0) / 80.0).fold(0.0, f64::max)
            };
            let u = least_violation(&p, &lo, &hi);
            let best = worst(u);
            // No σ̈ on a fine grid around it does better.
            for k in -2000..=2000 {
                let v = u + k as f64 * 0.01;
                prop_assert!(worst(v) >= best - 1e-9, "σ̈ = {} beats {}: {} < {}", v, u, worst(v), best);
            }
        }
    }

    #[test]
    fn bounds_follow_47() {
        let p = Parametrisation {
            beta1: Vector2::new(2.0, -4.0),
            beta2: Vector2::new(10.0, 0.0),
            feedback: Vector2::zeros(),
        };
        let b = acceleration_bounds(&p, &Vector2::repeat(-40.0), &Vector2::repeat(40.0));
        // joint 0: β1 > 0 → [(−40−10)/2, (40−10)/2] = [−25, 15]; joint 1: β1 < 0 → [−10, 10].
        assert_eq!((b.lower, b.upper), (-10.0, 10.0));
        assert_eq!((b.lower_joint, b.upper_joint), (Some(1), Some(1)));
        let flat = Parametrisation {
            beta1: Vector2::new(0.0, 0.0),
            beta2: Vector2::new(10.0, 0.0),
            feedback: Vector2::zeros(),
        };
        let b = acceleration_bounds(&flat, &Vector2::repeat(-40.0), &Vector2::repeat(40.0));
        assert!(b.lower < -1e30 && b.upper > 1e30 && !b.is_empty(), "β1 = 0: unbounded");
    }

    proptest! {
        #[test]
        fn feedback_scale_is_the_largest_feasible_one(
            b1 in prop::array::uniform3(-5.0..5.0f64), ff in prop::array::uniform3(-30.0..30.0f64),
            fb in prop::array::uniform3(-60.0..60.0f64), cap in prop::option::of(-20.0..20.0f64),
        ) {
            let full = Parametrisation { beta1: V3::from(b1), beta2: V3::from(ff) + V3::from(fb), feedback: V3::from(fb) };
            let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
            let cap = cap.unwrap_or(f64::MAX);
            let admits = |lambda: f64| {
                let b = acceleration_bounds(&full.with_feedback_scale(lambda), &lo, &hi);
                b.lower <= b.upper.min(cap) + 1e-9
            };
            match feasible_feedback_scale(&full, &lo, &hi, cap) {
                Some(lambda) => {
                    prop_assert!((0.0..=1.0).contains(&lambda));
                    prop_assert!(admits(lambda), "λ = {} admits some σ̈", lambda);
                    prop_assert!(lambda == 1.0 || !admits((lambda + 1e-6).min(1.0)), "λ = {} is the largest", lambda);
                }
                None => prop_assert!(!admits(0.0) && !admits(0.5) && !admits(1.0)),
            }
        }
    }

    #[test]
    fn redundant_arms_get_the_minimum_norm_pseudo_inverse() {
        // Remark 3, N > 3: Jᵀ(JJᵀ)⁻¹ v — reproduces v and has no null-space component.
        let jac = nalgebra::SMatrix::<f64, 3, 4>::new(
            1.0, 0.2, -0.3, 0.5, 0.1, 1.1, 0.4, -0.2, -0.2, 0.3, 0.9, 0.7,
        );
        let v = V3::new(0.3, -0.4, 0.2);
        let qd = damped_inverse_apply(&jac, &v, 0.05, 0.05);
        assert!((jac * qd - v).norm() < 1e-12, "J J⁺ v = v");
        // Minimum norm: q̇ lies in the row space of J (q̇ = Jᵀy).
        let y = (jac * jac.transpose()).try_inverse().unwrap() * (jac * qd);
        assert!((jac.transpose() * y - qd).norm() < 1e-12, "minimum norm");
    }

    #[test]
    fn desired_acceleration_never_stalls_at_rest() {
        // On the nominal, (49) plus γ²s̈ as in the paper.
        assert_eq!(desired_acceleration(0.9, 2.0, -3.0, 1.8, 10.0), 0.81 * -3.0);
        // At rest on a braking interval near the end (b = 0.01): the paper's u_r = ψ + γ²s̈ is
        // negative and σ would stay put; the scaled feedforward leaves ψ > 0.
        let (s_dot, s_ddot) = (0.1, -3.0);
        assert!(velocity_feedback(1.0, s_dot, 0.0, 10.0) + s_ddot < 0.0);
        assert!(desired_acceleration(1.0, s_dot, s_ddot, 0.0, 10.0) > 0.0);
        // Faster than the nominal, the paper's law is unchanged.
        assert_eq!(
            desired_acceleration(1.0, 2.0, -3.0, 2.5, 10.0),
            velocity_feedback(1.0, 2.0, 2.5, 10.0) - 3.0
        );
    }

    #[test]
    fn the_transversal_term_is_bounded_far_from_the_path() {
        let robot = Planar2::<f64>::paper();
        let q = Vector2::new(0.3, 1.4);
        let (fr, anchor) = circle_frame();
        let gains = TransversalGains {
            k_perp: Vector2::repeat(10.0),
            kappa_low: 0.05,
            dls_threshold: 0.05,
            dls_damping: 0.05,
            max_correction_rate: 1.0,
        };
        let far = robot.tool_position(&q) + V3::new(0.0, 3.0, 0.0);
        let jac = robot.position_jacobian(&q);
        let qd = transversal_velocity(&far, &jac, &fr, &anchor, &anchor, &gains);
        assert!((qd.amax() - 1.0).abs() < 1e-12, "scaled to the bound: {qd}");
        let near = anchor + V3::new(0.0, 0.01, 0.0);
        let small = transversal_velocity(&near, &jac, &fr, &anchor, &anchor, &gains);
        let unbounded = TransversalGains { max_correction_rate: f64::MAX, ..gains };
        assert_eq!(
            small,
            transversal_velocity(&near, &jac, &fr, &anchor, &anchor, &unbounded),
            "untouched near the path"
        );
    }

    #[test]
    fn saturation_feedback_and_scaling() {
        assert_eq!(saturate(5.0, -1.0, 2.0), 2.0);
        assert_eq!(saturate(-5.0, -1.0, 2.0), -1.0);
        assert_eq!(saturate(0.5, -1.0, 2.0), 0.5);
        assert_eq!(saturate(0.5, f64::NAN, 2.0), 0.5);
        assert_eq!(velocity_feedback(1.0, 2.0, 1.0, 10.0), 15.0);
        // (48): only when saturated and below the scaled nominal; γ moves toward σ̇/ṡ.
        assert!(scaling_rate(1.0, 2.0, 1.0, true, 2.0) < 0.0);
        assert_eq!(scaling_rate(1.0, 2.0, 1.0, false, 2.0), 0.0);
        assert_eq!(scaling_rate(0.4, 2.0, 1.0, true, 2.0), 0.0, "γṡ < σ̇: no update");
        assert_eq!(scaling_rate(1.0, 0.0, 0.0, true, 2.0), 0.0, "ṡ = 0: held");
    }

    fn circle_frame() -> (NaturalFrame<f64>, V3<f64>) {
        // Bottom point of a counter-clockwise circle about (0.5, 1.5), R = 1.
        (
            NaturalFrame { tangent: V3::x(), normal: V3::y(), binormal: V3::z(), curvature: 1.0 },
            V3::new(0.5, 0.5, 0.0),
        )
    }

    #[test]
    fn transversal_41_pulls_toward_the_circle_and_its_plane() {
        let (fr, anchor) = circle_frame();
        let center = V3::new(0.5, 1.5, 0.0);
        // Outside the circle the correction points inward (sign −1), inside outward (+1).
        for (x, sign) in [(V3::new(0.9, 0.3, 0.0), -1.0), (V3::new(0.9, 0.9, 0.0), 1.0)] {
            let v = transversal_direction(&x, &fr, &anchor, &anchor, 0.05);
            let outward = (x - center).normalize();
            assert!(sign * v.dot(&outward) > 0.0, "toward the circle from {x}");
            let r = (x - center).norm();
            assert!((v.norm() - (1.0 - r * r).abs() * r).abs() < 1e-12, "(R² − r²) n_op");
        }
        let on = V3::new(0.5 + 0.6, 1.5 + 0.8, 0.0);
        assert!(transversal_direction(&on, &fr, &anchor, &anchor, 0.05).norm() < 1e-12, "zero on the path");
        let above = V3::new(0.5, 0.5, 0.2);
        let v = transversal_direction(&above, &fr, &anchor, &anchor, 0.05);
        assert!((v - V3::new(0.0, 0.0, -0.2)).norm() < 1e-12, "binormal term −((x − x_o)·b) b");
    }

    #[test]
    fn transversal_42_on_straight_pieces() {
        let fr = NaturalFrame { tangent: V3::x(), normal: V3::y(), binormal: V3::z(), curvature: 0.0 };
        let x_r = V3::new(1.0, 2.0, 0.0);
        let v = transversal_direction(&V3::new(1.3, 2.1, -0.05), &fr, &x_r, &x_r, 0.05);
        assert!((v - V3::new(0.0, -0.1, 0.05)).norm() < 1e-12, "tangential offset ignored");
    }

    #[test]
    fn damped_inverse_is_exact_away_from_and_bounded_at_singularities() {
        let robot = Planar2::<f64>::paper();
        let q = Vector2::new(0.3, 1.0);
        let jac = robot.position_jacobian(&q);
        let qd = Vector2::new(0.2, -0.4);
        let v = jac * qd;
        assert!((damped_inverse_apply(&jac, &v, 0.05, 0.05) - qd).amax() < 1e-12);
        // Stretched arm: the radial direction cannot be moved; the answer stays bounded.
        for q2 in [1e-3, 1e-6, 0.0] {
            let jac = robot.position_jacobian(&Vector2::new(0.0, q2));
            let u = damped_inverse_apply(&jac, &V3::new(1.0, 0.0, 0.0), 0.05, 0.05);
            assert!(u.iter().all(|x| x.is_finite()) && u.amax() < 100.0, "bounded at q2 = {q2}: {u}");
        }
        let robot3 = Anthropomorphic3::<f64>::paper();
        let q = V3::new(0.2, 0.4, -0.9);
        let jac = robot3.position_jacobian(&q);
        let v = jac * V3::new(0.1, 0.2, 0.3);
        assert!((damped_inverse_apply(&jac, &v, 0.05, 0.05) - V3::new(0.1, 0.2, 0.3)).amax() < 1e-10);
    }
}
