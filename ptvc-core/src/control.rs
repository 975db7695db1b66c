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
use crate::robot::{Dynamics, JointVector, PositionJacobian, ToolFrame};
use crate::scalar::Real;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The gains of the computed-torque law (36): the diagonals of K_p (1/s²) and K_v (1/s).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains<T: Real, const N: usize> {
    /// Diagonal of K_p (1/s²).
    pub kp: JointVector<T, N>,
    /// Diagonal of K_v (1/s).
    pub kv: JointVector<T, N>,
}

impl<T: Real, const N: usize> Gains<T, N> {
    /// The paper's choice (Section 7): K_p = ω0² I, K_v = 2ω0 I (critically damped).
    pub fn critically_damped(omega0: T) -> Self {
        Gains { kp: JointVector::repeat(omega0 * omega0), kv: JointVector::repeat(T::of(2.0) * omega0) }
    }
}

/// The robot's joint state: positions q (rad) and velocities q̇ (rad/s).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointState<T: Real, const N: usize> {
    /// Joint positions q (rad).
    pub q: JointVector<T, N>,
    /// Joint velocities q̇ (rad/s).
    pub qd: JointVector<T, N>,
}

/// The references of the basic controller: q_r, q̇_r, q̈_r.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference<T: Real, const N: usize> {
    /// q_r (rad).
    pub q: JointVector<T, N>,
    /// q̇_r (rad/s).
    pub qd: JointVector<T, N>,
    /// q̈_r (rad/s²).
    pub qdd: JointVector<T, N>,
}

/// Computed-torque control (36): τ = M̂(q)(q̈_r + K_v(q̇_r − q̇) + K_p(q_r − q)) + Ĉq̇ + D̂q̇ + Ĝ,
/// with the model's `Dynamics` evaluated at the measured state.
pub fn computed_torque<T: Real, const N: usize>(
    model: &Dynamics<T, N>,
    state: &JointState<T, N>,
    reference: &Reference<T, N>,
    gains: &Gains<T, N>,
) -> JointVector<T, N> {
    model.mass * (reference.qdd + feedback_acceleration(state, &reference.q, &reference.qd, gains))
        + model.bias
}

/// The PD part of (36): K_v(q̇_r − q̇) + K_p(q_r − q).
fn feedback_acceleration<T: Real, const N: usize>(
    state: &JointState<T, N>,
    q_r: &JointVector<T, N>,
    qd_r: &JointVector<T, N>,
    gains: &Gains<T, N>,
) -> JointVector<T, N> {
    gains.kv.component_mul(&(qd_r - state.qd)) + gains.kp.component_mul(&(q_r - state.q))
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

/// The path at σ as the law needs it: f(σ), f′(σ), f″(σ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint<T: Real, const N: usize> {
    /// f(σ) = q_r (37), (43).
    pub f: JointVector<T, N>,
    /// f′(σ).
    pub df: JointVector<T, N>,
    /// f″(σ).
    pub ddf: JointVector<T, N>,
}

/// Writes (36) as (46). The references are (43)–(45): q_r = f(σ), q̇_r = f′σ̇ + q̇_r,⊥,
/// q̈_r = f″σ̇² + f′σ̈ (39), so the σ̈-term is M̂ f′ and everything else is β2.
pub fn parametrise<T: Real, const N: usize>(
    model: &Dynamics<T, N>,
    state: &JointState<T, N>,
    path: &PathPoint<T, N>,
    sigma_dot: T,
    qd_perp: &JointVector<T, N>,
    gains: &Gains<T, N>,
) -> Parametrisation<T, N> {
    let qd_r = path.df * sigma_dot + qd_perp; // (38), (44)
    let beta1 = model.mass * path.df;
    let feedback = model.mass * feedback_acceleration(state, &path.f, &qd_r, gains);
    let beta2 = model.mass * (path.ddf * (sigma_dot * sigma_dot)) + feedback + model.bias;
    Parametrisation { beta1, beta2, feedback }
}

/// Bounds σ̈_min ≤ σ̈ ≤ σ̈_max of (47), with the joints that set them.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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

/// The σ̈ interval [lo, hi] that keeps joint i's torque β1_i σ̈ + β2_i inside
/// [lower_i, upper_i] (47); `None` when |β1_i| ≤ `floor` (β1_i = 0: σ̈ does not move that
/// torque, so the joint does not bound σ̈). The one place where (47)'s case split lives.
pub fn joint_interval<T: Real>(beta1: T, beta2: T, lower: T, upper: T, floor: T) -> Option<(T, T)> {
    if beta1.abs() <= floor {
        return None;
    }
    let at_min = (lower - beta2) / beta1;
    let at_max = (upper - beta2) / beta1;
    Some(if beta1 > T::zero() { (at_min, at_max) } else { (at_max, at_min) })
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
        let Some((lo, hi)) = joint_interval(p.beta1[i], p.beta2[i], lower[i], upper[i], floor) else {
            continue; // β1 = 0 in (47): ±∞.
        };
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
/// τ_min,i). The largest of these is convex in σ̈, and in one dimension (Helly's theorem) the
/// minimum of the largest of convex functions is the largest of their pairwise minima. For
/// joint i's "too slow" branch w_i (σ̈_min^i − σ̈) against joint j's "too fast" branch
/// w_j (σ̈ − σ̈_max^j) that minimum is w_i w_j (σ̈_min^i − σ̈_max^j) / (w_i + w_j), reached at
/// σ̈ = (w_i σ̈_min^i + w_j σ̈_max^j) / (w_i + w_j); the pair with the largest one gives σ̈.
/// O(N²) work, one division. Where the intervals do intersect (no violation is needed), the
/// lowest σ̈ of the intersection: the slowest admissible path acceleration.
pub fn least_violation<T: Real, const N: usize>(
    p: &Parametrisation<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> T {
    let floor = beta1_floor(&p.beta1);
    let tiny = T::default_epsilon();
    // Per joint: weight (0 for a joint that does not bound σ̈), interval.
    let mut w = [T::zero(); N];
    let mut lo = [T::zero(); N];
    let mut hi = [T::zero(); N];
    let (mut highest_lo, mut lowest_hi) = (-unbounded::<T>(), unbounded::<T>());
    for i in 0..N {
        if let Some((l, h)) = joint_interval(p.beta1[i], p.beta2[i], lower[i], upper[i], floor) {
            w[i] = p.beta1[i].abs() / (upper[i] - lower[i]).larger(tiny);
            (lo[i], hi[i]) = (l, h);
            highest_lo = highest_lo.larger(l);
            lowest_hi = lowest_hi.smaller(h);
        }
    }
    if highest_lo <= lowest_hi {
        // Intersecting (or no joint bounds σ̈: then 0).
        return if highest_lo > -unbounded::<T>() { highest_lo } else { T::zero() };
    }
    // The pair with the largest w_i w_j (lo_i − hi_j) / (w_i + w_j), compared as fractions
    // with positive denominators (a/b > c/d ⟺ a d > c b), so no division inside the loop.
    let (mut best_num, mut best_den) = (T::zero(), T::one());
    let (mut best_i, mut best_j) = (0, 0);
    for i in 0..N {
        for j in 0..N {
            let gap = lo[i] - hi[j];
            let den = w[i] + w[j];
            if w[i] > T::zero() && w[j] > T::zero() && gap > T::zero() {
                let num = w[i] * w[j] * gap;
                if num * best_den > best_num * den {
                    (best_num, best_den, best_i, best_j) = (num, den, i, j);
                }
            }
        }
    }
    (w[best_i] * lo[best_i] + w[best_j] * hi[best_j]) / (w[best_i] + w[best_j])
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
        let (lo, hi) = joint_interval(p.beta1[i], ff[i], lower[i], upper[i], floor)?;
        let slope = -p.feedback[i] / p.beta1[i];
        Some((lo, slope, hi, slope))
    };
    let mut restrict = |offset: T, slope: T| -> bool {
        // offset + slope·λ ≤ 0
        if slope > T::zero() {
            lam_hi = lam_hi.smaller(-offset / slope);
        } else if slope < T::zero() {
            lam_lo = lam_lo.larger(-offset / slope);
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

/// A holding torque `held` plus `feedback` shrunk by the largest λ ∈ [0, 1] that keeps it
/// inside [lower, upper] on every joint whose held torque is inside on its own:
/// `(held + λ·feedback, λ)`. The rule of [`feasible_feedback_scale`] for a command with no σ̈
/// to choose (a hold at the start or the end, where (36) has q̇_r,∥ = q̈_r = 0): clipping each
/// joint on its own turns the correction into another direction, and through the inertia
/// coupling the joints that are not saturated then act for an acceleration the saturated one
/// does not make. A joint whose held torque alone is outside its limits cannot be helped by
/// any λ and does not shrink the others' correction (the caller clips it). O(N).
pub fn scale_feedback_into<T: Real, const N: usize>(
    held: &JointVector<T, N>,
    feedback: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> (JointVector<T, N>, T) {
    let mut lambda = T::one();
    for i in 0..N {
        let (h, f) = (held[i], feedback[i]);
        if !(h >= lower[i] && h <= upper[i]) {
            continue;
        }
        if h + f > upper[i] {
            lambda = lambda.smaller((upper[i] - h) / f);
        } else if h + f < lower[i] {
            lambda = lambda.smaller((lower[i] - h) / f);
        }
    }
    let lambda = lambda.larger(T::zero());
    (held + feedback * lambda, lambda)
}

/// Whether any joint's `torque` is at or beyond a limit, within the margin of
/// [`joints_short_of_feedback`] (only such a joint can be short of a part that pushes out).
pub fn any_at_a_limit<T: Real, const N: usize>(
    torque: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> bool {
    (0..N).any(|i| {
        let margin = limit_margin(lower[i], upper[i]);
        torque[i] >= upper[i] - margin || torque[i] <= lower[i] + margin
    })
}

/// How close to a limit counts as at it: 10⁻⁴ of the joint's torque range, rounding's margin
/// (a torque the law put on its limit by scaling lands there only to rounding).
fn limit_margin<T: Real>(lower: T, upper: T) -> T {
    (upper - lower) * T::of(1e-4)
}

/// The joints (a bit each, joint i as 1 << i) that cannot carry the part `push` of a torque:
/// the rest of it, `base`, is already at or beyond a limit (within 10⁻⁴ of the joint's range) and
/// `push` pushes further out. A joint that `push` pulls back inside is
/// not counted. O(N).
pub fn joints_short_of_feedback<T: Real, const N: usize>(
    base: &JointVector<T, N>,
    push: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> u8 {
    let mut bits = 0u8;
    for i in 0..N.min(8) {
        let margin = limit_margin(lower[i], upper[i]);
        let pushing_up = base[i] >= upper[i] - margin && push[i] > T::zero();
        let pushing_down = base[i] <= lower[i] + margin && push[i] < T::zero();
        if pushing_up || pushing_down {
            bits |= 1 << i;
        }
    }
    bits
}

/// J with the columns of the joints in `out` (a bit each, as [`joints_short_of_feedback`])
/// set to zero: the transversal correction mapped through it ([`damped_inverse_apply`]) is
/// made by the other joints alone.
pub fn without_joints<T: Real, const M: usize, const N: usize>(
    jac: &SMatrix<T, M, N>,
    out: u8,
) -> SMatrix<T, M, N> {
    let mut j = *jac;
    for i in 0..N.min(8) {
        if out & (1 << i) != 0 {
            j.column_mut(i).fill(T::zero());
        }
    }
    j
}

/// Saturation Ξ(u, lo, hi) of (50). Uses `max`/`min`, never panics (a NaN bound is ignored).
pub fn saturate<T: Real>(u: T, lo: T, hi: T) -> T {
    u.larger(lo).smaller(hi)
}

/// Path-velocity feedback ψ (49): ξ_fb/2 (γ² ṡ(σ)² − σ̇²).
pub fn velocity_feedback<T: Real>(gamma: T, s_dot: T, sigma_dot: T, xi_fb: T) -> T {
    xi_fb * T::of(0.5) * (gamma * gamma * s_dot * s_dot - sigma_dot * sigma_dot)
}

/// The desired path acceleration u_r = ψ + ρ s̈(σ) of Section 5.6.2, with ρ = γ² as in the
/// paper except while the plan brakes (s̈ < 0): there ρ = (σ̇/ṡ)², the braking of the nominal
/// profile scaled through the current state. This is continuous at σ̇ = γṡ and changes nothing
/// on the nominal. With it, β/b (b = ṡ²) follows d(β/b)/dσ = ξ_fb (γ² − β/b) on a braking
/// interval: the *ratio* to the nominal converges, so σ̇ comes to rest where ṡ does (at s_f,
/// or an early stop point). With the paper's ρ = γ² the offset β − γ²b converges instead, at
/// the same rate per unit of σ, and what is left of it near s_f, where b → 0, is a speed at
/// s_f: ψ = ξ_fb/2 (γ²b − β) is quadratic in speed and has no authority near rest. Below the
/// nominal the same ρ removes a stall of the plain law: at rest on a braking interval
/// u_r = ψ + γ²s̈ is negative as soon as b(σ) < 2|s̈|/ξ_fb, and σ would stop short of s_f for
/// ever. Above the scaled nominal the trap guard still holds σ̈ to the paper's u_r
/// ([`paper_acceleration`]; [`Pace::AboveScaled`]): this ρ only chooses within (47).
pub fn desired_acceleration<T: Real>(gamma: T, s_dot: T, s_ddot: T, sigma_dot: T, xi_fb: T) -> T {
    let rho = if s_ddot < T::zero() && s_dot > T::zero() {
        let ratio = sigma_dot / s_dot;
        ratio * ratio
    } else {
        gamma * gamma
    };
    velocity_feedback(gamma, s_dot, sigma_dot, xi_fb) + rho * s_ddot
}

/// u_r of Section 5.6.2 with ρ = (σ̇/ṡ)² only while the plan brakes *and* the path is slower
/// than the scaled nominal (σ̇ < γṡ), the paper's ρ = γ² elsewhere: [`desired_acceleration`]
/// before it scaled the braking above the nominal too ([`SigmaPolicy::state_scaled_braking`]
/// off). It keeps the removal of the stall at rest, not the arrival at rest.
pub fn desired_acceleration_below_nominal<T: Real>(
    gamma: T,
    s_dot: T,
    s_ddot: T,
    sigma_dot: T,
    xi_fb: T,
) -> T {
    if sigma_dot < gamma * s_dot {
        desired_acceleration(gamma, s_dot, s_ddot, sigma_dot, xi_fb)
    } else {
        paper_acceleration(gamma, s_dot, s_ddot, sigma_dot, xi_fb)
    }
}

/// The paper's u_r = ψ + γ² s̈(σ) of (49)–(50): what the trap guard lets σ̈ reach at most
/// above the scaled nominal.
pub fn paper_acceleration<T: Real>(gamma: T, s_dot: T, s_ddot: T, sigma_dot: T, xi_fb: T) -> T {
    velocity_feedback(gamma, s_dot, sigma_dot, xi_fb) + gamma * gamma * s_ddot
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
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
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
    let factor = cholesky(gram);
    let mut w = factor.as_ref().map_or(T::zero(), |(_, det)| det.square_root());
    if w >= threshold {
        // Undamped: the factor at hand solves it.
        if let Some((l, _)) = factor {
            return cholesky_solve(&l, r);
        }
    }
    // A zero row and column is no singularity of the rest, from which it is decoupled: for
    // JᵀJ a joint left out (`without_joints`; r is 0 there, so it gets nothing), for JJᵀ a
    // direction no joint moves (whatever it gets, Jᵀ maps it to nothing). A unit row solves
    // the rest undamped unless it is near a singularity itself.
    let mut gram = *gram;
    let mut unit = false;
    for i in 0..M {
        if gram[(i, i)] == T::zero() {
            gram[(i, i)] = T::one();
            unit = true;
        }
    }
    if unit {
        let factor = cholesky(&gram);
        w = factor.as_ref().map_or(T::zero(), |(_, det)| det.square_root());
        if w >= threshold {
            if let Some((l, _)) = factor {
                return cholesky_solve(&l, r);
            }
        }
    }
    let lambda2 = if w < threshold {
        let ratio = w / threshold;
        damping * damping * (T::one() - ratio * ratio)
    } else {
        T::zero()
    };
    let damped = gram + SMatrix::<T, M, M>::identity() * lambda2;
    cholesky(&damped).map_or_else(SVector::zeros, |(l, _)| cholesky_solve(&l, r))
}

/// J(q)⁻¹ v as a damped least-squares inverse for an M × N Jacobian (M = 3: the tool point;
/// M = 6: the tool frame, rows 0–2 linear and 3–5 angular): (JᵀJ + λ²I)⁻¹ Jᵀ v for N ≤ M (for
/// N < M this is the pseudo-inverse of Remark 3) and Jᵀ(JJᵀ + λ²I)⁻¹ v for N > M, the
/// minimum-norm solution. λ² = λ_max²(1 − (w/w₀)²) when the manipulability w = √det of the
/// Gram matrix is below w₀, else 0 (Nakamura–Hanafusa); w has the unit m³ for both M = 3 and
/// M = 6 (three rows in m, the angular rows dimensionless). Fixed work.
///
/// A joint whose column of J is zero (one left out by [`without_joints`]) gets no share of
/// v: for N ≤ M its row of the Gram matrix is taken as the unit one, so that the other joints
/// take the least-squares solution among themselves, undamped unless they are near a
/// singularity of their own.
pub fn damped_inverse_apply<T: Real, const M: usize, const N: usize>(
    jac: &SMatrix<T, M, N>,
    v: &SVector<T, M>,
    threshold: T,
    damping: T,
) -> JointVector<T, N> {
    if N <= M {
        damped_solve(&(jac.transpose() * jac), &(jac.transpose() * v), threshold, damping)
    } else {
        jac.transpose() * damped_solve(&(jac * jac.transpose()), v, threshold, damping)
    }
}

/// The rotation that takes the tool's orientation `rotation` to the reference `reference`, as
/// a vector in base axes: vee of the skew part of R_r Rᵀ, = sin θ · k for the rotation by θ
/// about k. Equal to the rotation vector θ k to second order and bounded by 1 (θ = π/2) for
/// any error, so it steers back like (42) does for positions without a logarithm.
pub fn orientation_error<T: Real>(reference: &Matrix3<T>, rotation: &Matrix3<T>) -> Vector3<T> {
    let e = reference * rotation.transpose();
    let half = T::of(0.5);
    Vector3::new(e[(2, 1)] - e[(1, 2)], e[(0, 2)] - e[(2, 0)], e[(1, 0)] - e[(0, 1)]) * half
}

/// What the transversal law steers toward, decided once per tick from the curvature of the
/// interval (Section 5.3): the osculating circle for (41), or the reference point's line for
/// (42) below κ_l.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TransversalTarget<T: Real> {
    /// κ ≥ κ_l (41): the circle of radius R = 1/κ about the center of curvature x_o, in the
    /// osculating plane ⟂ b.
    Circle {
        /// x_o (m).
        center: Vector3<T>,
        /// R (m).
        radius: T,
        /// b.
        binormal: Vector3<T>,
    },
    /// κ < κ_l (42): the line through the reference point x_r along π.
    Line {
        /// x_r (m), the tool point of q_r,∥.
        point: Vector3<T>,
        /// n.
        normal: Vector3<T>,
        /// b.
        binormal: Vector3<T>,
    },
}

impl<T: Real> TransversalTarget<T> {
    /// The target for an interval with natural frame `frame` whose first point is `anchor`;
    /// `reference_point` gives x_r and is only evaluated below κ_l.
    pub fn of(
        frame: &NaturalFrame<T>,
        anchor: &Vector3<T>,
        kappa_low: T,
        reference_point: impl FnOnce() -> Vector3<T>,
    ) -> Self {
        match frame.radius() {
            Some(radius) if frame.curvature >= kappa_low => {
                Self::Circle { center: anchor + frame.normal * radius, radius, binormal: frame.binormal }
            }
            _ => Self::Line { point: reference_point(), normal: frame.normal, binormal: frame.binormal },
        }
    }

    /// The Cartesian correction of (41) or (42) at the tool point `x`, before K_⊥ J⁻¹.
    ///
    /// (41): (R² − r²) n_op − ((x − x_o)·b) b, with n_op = x^{π,n} − x_o the in-plane offset
    /// from the center and r = ‖n_op‖ (40); R² − r² is evaluated as (R − r)(R + r) to keep f32
    /// accurate at large R. (42): −((x − x_r)·n) n − ((x − x_r)·b) b.
    pub fn direction(&self, x: &Vector3<T>) -> Vector3<T> {
        match self {
            Self::Circle { center, radius, binormal } => {
                let off = x - center;
                let along_b = off.dot(binormal);
                let n_op = off - binormal * along_b;
                let r = n_op.norm_squared().square_root();
                n_op * ((*radius - r) * (*radius + r)) - binormal * along_b
            }
            Self::Line { point, normal, binormal } => {
                let e = x - point;
                -(normal * e.dot(normal)) - binormal * e.dot(binormal)
            }
        }
    }
}

/// Transversal velocity reference q̇_r,⊥ of (41)/(42): K_⊥ J(q)⁻¹ (correction), bounded by
/// [`TransversalGains::max_correction_rate`].
pub fn transversal_velocity<T: Real, const N: usize>(
    x: &Vector3<T>,
    jac: &PositionJacobian<T, N>,
    target: &TransversalTarget<T>,
    held: Option<&HeldEnd<T>>,
    gains: &TransversalGains<T, N>,
) -> JointVector<T, N> {
    let v = target.direction(x) + held.map_or(Vector3::zeros(), |h| h.beyond(x));
    let qd =
        gains.k_perp.component_mul(&damped_inverse_apply(jac, &v, gains.dls_threshold, gains.dls_damping));
    bounded_rate(qd, gains.max_correction_rate)
}

/// The transversal velocity reference on a 6D path (paper Section 8.4): the position part of
/// (41)/(42) at the tool point and the orientation error ([`orientation_error`]) toward the
/// reference orientation `reference` = R(f(σ)), stacked and mapped through the damped inverse
/// of the tool frame's 6 × N Jacobian, then K_⊥ and the rate bound as in
/// [`transversal_velocity`]. The position correction then leaves the orientation alone, and
/// on a redundant arm (N > 6) the minimum-norm solution adds no motion in the null space.
pub fn pose_transversal_velocity<T: Real, const N: usize>(
    tool: &ToolFrame<T, N>,
    reference: &Matrix3<T>,
    target: &TransversalTarget<T>,
    held: Option<&HeldEnd<T>>,
    gains: &TransversalGains<T, N>,
) -> JointVector<T, N> {
    let v = target.direction(&tool.position) + held.map_or(Vector3::zeros(), |h| h.beyond(&tool.position));
    let w = orientation_error(reference, &tool.rotation);
    let twist = SVector::<T, 6>::new(v.x, v.y, v.z, w.x, w.y, w.z);
    let qd = gains.k_perp.component_mul(&damped_inverse_apply(
        &tool.jacobian,
        &twist,
        gains.dls_threshold,
        gains.dls_damping,
    ));
    bounded_rate(qd, gains.max_correction_rate)
}

/// How far, in s, the tool point `x` lies ahead of the reference point along the path's
/// tangent there: (x − f(σ))·π(σ), with f(σ) and π(σ) taken `offset` along the path from the
/// interval's first row `anchor`, whose frame is `frame` ([`NaturalFrame::point_ahead`]; s is
/// the tool point's arc length on a Cartesian path). Negative behind the reference.
pub fn lead_along<T: Real>(x: &Vector3<T>, frame: &NaturalFrame<T>, anchor: &Vector3<T>, offset: T) -> T {
    let (point, tangent) = frame.point_ahead(anchor, offset);
    (x - point).dot(&tangent)
}

/// How far, in s, the joints `q` lie ahead of f(σ) along a joint path: e·f′/‖f′‖² with
/// e = q − f(σ), the first-order Δs with f(σ + Δs) nearest to q; 0 where f′ = 0.
pub fn joint_lead_along<T: Real, const N: usize>(q: &JointVector<T, N>, path: &PathPoint<T, N>) -> T {
    let speed2 = path.df.norm_squared();
    if speed2 > T::zero() {
        (q - path.f).dot(&path.df) / speed2
    } else {
        T::zero()
    }
}

/// The lead rule's velocity reference ([`crate::tracker::Extensions::correct_lead`]), not in
/// the paper: for an arm `ahead` (in s) ahead of f(σ), −K_⊥ f′(σ)·ahead, the joint motion
/// that takes it back along the path itself (on a Cartesian path J f′ = π, so this is (42)'s
/// form along π, in 1/s; on a 6D path it turns the tool with the path, too); 0 for an arm
/// behind f(σ). It is 0 where the arm is abreast of f(σ), so the reference stays continuous.
/// Bounded like (41)/(42).
///
/// Only a lead is taken back. (41)/(42) steer along n and b, and the PD of (36) alone at ω0
/// acts along the path; on s3 with the true masses the model's, PTVC's tool led f(σ) by
/// 0.17–0.76 mm over the second half of the motion (with K_⊥ = 0.001 the error along the path
/// changes sign and ends at +0.2 mm: the transversal correction feeds the lead) and carried it
/// past the end point, where it is path error. A lag is what a
/// heavier, saturated arm makes; pushing it on would ask for more speed along the path than
/// the reference has (on the generated benchmark one case then left the path by 29 mm
/// against 12 mm).
pub fn lead_velocity<T: Real, const N: usize>(
    df: &JointVector<T, N>,
    ahead: T,
    gains: &TransversalGains<T, N>,
) -> JointVector<T, N> {
    let ahead = ahead.larger(T::zero());
    bounded_rate(-gains.k_perp.component_mul(df) * ahead, gains.max_correction_rate)
}

/// The share λ ∈ [0, 1] of a correction `extra` of lower rank than the law that `torque`
/// leaves room for: the largest λ with |λ·extra_i| within joint i's distance to its *nearer*
/// limit, min(upper_i − τ_i, τ_i − lower_i), on every joint (0 on a joint at or beyond a
/// limit). Either way the correction turns, each joint stays inside its limits. Unlike the
/// room toward the limit `extra` points at, this is continuous in `torque`: a joint coming
/// off a limit lets the correction in gradually, not in one step, and an arm held at a limit
/// on one joint gets none of it on the others (which would turn it off its path). O(N).
pub fn headroom_share<T: Real, const N: usize>(
    torque: &JointVector<T, N>,
    extra: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> T {
    let mut lambda = T::one();
    for i in 0..N {
        let room = (upper[i] - torque[i]).smaller(torque[i] - lower[i]);
        let size = extra[i].abs();
        if !(room > T::zero()) {
            return T::zero();
        }
        if size > room {
            lambda = lambda.smaller(room / size);
        }
    }
    lambda
}

/// q̇ scaled down as a whole, keeping its direction, so that max_i |q̇_i| ≤ `max_rate`.
fn bounded_rate<T: Real, const N: usize>(qd: JointVector<T, N>, max_rate: T) -> JointVector<T, N> {
    let peak = qd.amax();
    if peak > max_rate && peak > T::zero() {
        qd * (max_rate / peak)
    } else {
        qd
    }
}

/// Where on the path the transversal laws steer: inside it, or at one of its ends, which the
/// tracker holds before the motion starts and after it ends ([`joint_transversal_velocity`],
/// [`HeldEnd`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PathEnd {
    /// Along the path: the path passes f(σ) on both sides.
    Inside,
    /// Holding the start point f(0): the path lies ahead of it only.
    Start,
    /// Holding the end point f(s_f): the path lies behind it only.
    End,
}

impl PathEnd {
    /// Of an error `along` the tangent from the held point (f(σ) or the end point), the part
    /// that lies beyond the path: behind the start (< 0) or past the end (> 0); 0 inside it.
    pub fn beyond<T: Real>(self, along: T) -> T {
        match self {
            PathEnd::Inside => T::zero(),
            PathEnd::Start => along.smaller(T::zero()),
            PathEnd::End => along.larger(T::zero()),
        }
    }
}

/// An end of a Cartesian path while the tracker holds it, for (41)/(42)
/// ([`transversal_velocity`], [`pose_transversal_velocity`]).
///
/// (41)/(42) steer along n and b only, which is the whole distance to the path inside it. At
/// an end the nearest point of the path to a tool behind the start or past the end is the end
/// point itself, so the distance there also has a part along the tangent π that (41)/(42)
/// leave to the PD of (36) alone. That part, −((x − x_e)·π) π where it lies beyond the end
/// and 0 elsewhere, is steered like (42) (K_⊥ in 1/s). It is 0 where (x − x_e)·π = 0, so the
/// reference stays continuous; it is the Cartesian form of the joint-space law's rule at an
/// end. Not in the paper, which does not treat the holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldEnd<T: Real> {
    /// The tool point x_e of the held end, f(0) or f(s_f) (m).
    pub point: Vector3<T>,
    /// The path's unit tangent π there.
    pub tangent: Vector3<T>,
    /// Which end ([`PathEnd::Inside`] adds nothing).
    pub at: PathEnd,
}

impl<T: Real> HeldEnd<T> {
    /// The correction along π beyond the end at the tool point `x`, before K_⊥ J⁻¹.
    pub fn beyond(&self, x: &Vector3<T>) -> Vector3<T> {
        -(self.tangent * self.at.beyond((x - self.point).dot(&self.tangent)))
    }
}

/// The transversal velocity reference for a path given in joint space, where (41)/(42)'s
/// Cartesian frames come from FK and degenerate wherever the tool stands still: the law of
/// (42) applied in joint space, q̇_r,⊥ = −K_⊥ (e − (e·π_q) π_q) with e = q − f(σ) and the
/// joint-space tangent π_q = f′/‖f′‖ (all of e where f′ = 0), bounded like (41)/(42). Not in
/// the paper, which treats Cartesian paths (Remark 3 leaves the rest open); no Jacobian.
///
/// At an end of the path (`at` is [`PathEnd::Start`] or [`PathEnd::End`]) the error steered
/// away is the one to the nearest point of the path, which there is a ray from f(σ): behind
/// the start (e·π_q < 0) or past the end (e·π_q > 0) that point is f(σ) itself and all of e
/// is steered back. Removing the tangential part there too would steer the arm onto the
/// tangent's extension beyond the path's end, off the path: a heavier arm sagging while the
/// start is held was led off by up to 18% more than by the PD alone (generated joint paths).
/// The two forms agree where e·π_q = 0, so the reference stays continuous.
pub fn joint_transversal_velocity<T: Real, const N: usize>(
    q: &JointVector<T, N>,
    path: &PathPoint<T, N>,
    at: PathEnd,
    gains: &TransversalGains<T, N>,
) -> JointVector<T, N> {
    let e = q - path.f;
    let speed = path.df.norm_squared().square_root();
    let across = if speed > T::zero() {
        let tangent = path.df / speed;
        let along = e.dot(&tangent);
        e - tangent * (along - at.beyond(along))
    } else {
        e
    };
    bounded_rate(-gains.k_perp.component_mul(&across), gains.max_correction_rate)
}

/// Rules beyond the paper for where (47)–(50) break down under model errors (see
/// [`path_acceleration`]).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SigmaPolicy {
    /// What to do when the σ̈ bounds (47) are empty.
    pub empty_bounds: EmptyBoundsRule,
    /// Above the scaled nominal, never let (47) force the path to speed up against ψ; shrink
    /// the feedback instead (see [`feasible_feedback_scale`]).
    pub trap_guard: bool,
    /// The torque uses the σ̈ the reference actually performs: σ cannot run backwards
    /// (σ̇ ≥ 0), so σ̈ ≥ −σ̇/Δt. Without it, a σ̈ far below that (as (47) asks when the robot is
    /// far off the path and the feedback does not fit) commands, through β1 σ̈ = M̂ f′ σ̈, an
    /// acceleration backwards along the path that the reference never makes, and drives the
    /// robot away from the point it should hold.
    pub forward_only: bool,
    /// Braking scaled by the state on every braking interval ([`desired_acceleration`]):
    /// ρ = (σ̇/ṡ)² above the scaled nominal as well as below it, so that σ̇ comes to rest
    /// where ṡ does. Off: below it only ([`desired_acceleration_below_nominal`]), as before
    /// 2026-12-22, and a reference ahead of the nominal reaches its end still moving.
    pub state_scaled_braking: bool,
}

/// The rule for ticks whose σ̈ bounds (47) are empty (σ̈_min > σ̈_max).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum EmptyBoundsRule {
    /// σ̈ minimising the worst torque violation, then every joint's torque clipped on its own
    /// (the plain rule; [`least_violation`]).
    LeastViolation,
    /// Shrink the whole feedback until the torque fits ([`feasible_feedback_scale`]), so
    /// that the correction keeps its direction.
    ScaleFeedback,
}

/// The path acceleration chosen for a tick by [`path_acceleration`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathAcceleration<T> {
    /// σ̈ (m/s²).
    pub sigma_ddot: T,
    /// σ̈ was limited by (47) (or chosen by a rule because (47) left no choice): the
    /// condition of (48).
    pub saturated: bool,
    /// Scale λ ∈ [0, 1] applied to the feedback part of the law.
    pub feedback_scale: T,
    /// (47) was empty.
    pub bounds_empty: bool,
    /// (47) was empty or trapped the path and the feedback-scaling rule decided σ̈.
    pub feedback_rule: bool,
}

/// Where σ̇ is against the speed the law aims at, for the trap guard of [`path_acceleration`],
/// with the most σ̈ the guard allows there (the paper's u_r, [`paper_acceleration`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pace<T> {
    /// At or below it: a forced acceleration only catches up.
    Within,
    /// Above the look-ahead's cap on γ only ([`crate::tracker::Extensions::lookahead`]): a
    /// forecast that the scaled nominal will not fit ahead, not that the robot is failing it
    /// now.
    AboveForecast(T),
    /// Above γ ṡ with the γ of (48): the robot is faster than the speed it has been keeping.
    AboveScaled(T),
}

/// σ̈ for PVC and PTVC: u_r (49) saturated by (47) as in (50), with the rules of
/// [`SigmaPolicy`] where (47) is empty, or forces the path to speed up while σ̇ is above the
/// speed the law aims at (`pace`). May scale the feedback part of `law`. O(N²) work.
pub fn path_acceleration<T: Real, const N: usize>(
    law: &mut Parametrisation<T, N>,
    bounds: &AccelerationBounds<T>,
    u_r: T,
    pace: Pace<T>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
    policy: &SigmaPolicy,
) -> PathAcceleration<T> {
    // Above the scaled nominal the path must slow down at least as ψ asks (the trap guard);
    // below it, a forced acceleration only catches up and is allowed. Above the look-ahead's
    // cap only, the path slows down as hard as (47) allows with the whole feedback, and where
    // (47) forces it to speed up it speeds up as little as (47) allows: the cap is a forecast
    // with the horizon's time to act on it, and braking harder than (47) allows, or not
    // speeding up where (47) says the torque needs it, would give up the path now for it.
    let cap = match pace {
        _ if !policy.trap_guard => unbounded::<T>(),
        Pace::Within => unbounded::<T>(),
        Pace::AboveForecast(guard) => guard.larger(bounds.lower),
        Pace::AboveScaled(guard) => guard,
    };
    let empty = bounds.is_empty();
    let trapped = !empty && bounds.lower > cap;
    if !(trapped || empty) {
        let s = saturate(u_r, bounds.lower, bounds.upper);
        return PathAcceleration {
            sigma_ddot: s,
            saturated: s != u_r,
            feedback_scale: T::one(),
            bounds_empty: false,
            feedback_rule: false,
        };
    }
    if empty && policy.empty_bounds == EmptyBoundsRule::LeastViolation {
        // The plain rule: least worst violation, every joint clipped on its own.
        let s = least_violation(law, lower, upper).smaller(cap);
        return PathAcceleration {
            sigma_ddot: s,
            saturated: true,
            feedback_scale: T::one(),
            bounds_empty: true,
            feedback_rule: false,
        };
    }
    match feasible_feedback_scale(law, lower, upper, cap) {
        Some(lambda) => {
            *law = law.with_feedback_scale(lambda);
            let b = acceleration_bounds(law, lower, upper);
            let hi = b.upper.smaller(cap).larger(b.lower.smaller(cap));
            PathAcceleration {
                sigma_ddot: saturate(u_r, b.lower.smaller(hi), hi),
                saturated: true,
                feedback_scale: lambda,
                bounds_empty: empty,
                feedback_rule: true,
            }
        }
        None => {
            // Even the feedforward does not fit: no feedback, the σ̈ of least violation,
            // never faster than the cap; τ is clipped by the caller.
            *law = law.with_feedback_scale(T::zero());
            let s = least_violation(law, lower, upper).smaller(cap);
            PathAcceleration {
                sigma_ddot: s,
                saturated: true,
                feedback_scale: T::zero(),
                bounds_empty: empty,
                feedback_rule: true,
            }
        }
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
            let gains = Gains { kp, kv };
            let state = JointState { q, qd };
            let reference = Reference { q: q_r, qd: qd_r, qdd: qdd_r };
            let direct = computed_torque(&model, &state, &reference, &gains);
            let point = PathPoint { f: q_r, df, ddf };
            let p = parametrise(&model, &state, &point, sigma_dot, &V3::from(perp), &gains);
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
    fn above_the_look_aheads_cap_only_the_path_brakes_within_47() {
        // τ_i = σ̈ + 5 − 5λ on both joints, limits ±10: with the whole feedback (λ = 1),
        // σ̈ ∈ [−10, 10]. ψ asks for u_r = −12.
        let law = Parametrisation {
            beta1: Vector2::new(1.0, 1.0),
            beta2: Vector2::new(0.0, 0.0),
            feedback: Vector2::new(-5.0f64, -5.0),
        };
        let law = Parametrisation { beta2: Vector2::repeat(5.0) + law.feedback, ..law };
        let (lo, hi) = (Vector2::repeat(-10.0), Vector2::repeat(10.0));
        let policy = SigmaPolicy {
            empty_bounds: EmptyBoundsRule::ScaleFeedback,
            trap_guard: true,
            forward_only: true,
            state_scaled_braking: true,
        };
        let choose = |pace| {
            let mut l = law;
            let b = acceleration_bounds(&l, &lo, &hi);
            (path_acceleration(&mut l, &b, -12.0, pace, &lo, &hi, &policy), l)
        };
        // Above the scaled nominal of (48): ψ's braking, the feedback shrunk to λ = 0.6 so
        // that it fits.
        let (scaled, l) = choose(Pace::AboveScaled(-12.0));
        assert!((scaled.sigma_ddot + 12.0).abs() < 1e-12 && (scaled.feedback_scale - 0.6).abs() < 1e-12);
        assert!(l.torque(scaled.sigma_ddot).amax() <= 10.0 + 1e-12);
        // Above the look-ahead's cap only: as hard as (47) allows with the whole feedback.
        let (forecast, _) = choose(Pace::AboveForecast(-12.0));
        assert_eq!((forecast.sigma_ddot, forecast.feedback_scale), (-10.0, 1.0));
        // Where (47) forces the path to speed up (σ̈ ∈ [10, 30] here), it speeds up as little
        // as (47) allows, with the whole feedback, and the torque stays within the limits:
        // a forecast does not give up the path now. (Held at σ̈ ≤ 0 instead, τ was clipped at
        // the limit and gen-4-0222-1 left the path by 11.9 mm against PVC's 1.9.)
        let forced = Parametrisation { beta2: Vector2::repeat(-15.0) + law.feedback, ..law };
        let mut l = forced;
        let b = acceleration_bounds(&l, &lo, &hi);
        assert!(b.lower > 0.0);
        let r = path_acceleration(&mut l, &b, -12.0, Pace::AboveForecast(-12.0), &lo, &hi, &policy);
        assert_eq!((r.sigma_ddot, r.feedback_scale), (b.lower, 1.0));
        assert!(l.torque(r.sigma_ddot).amax() <= 10.0 + 1e-12);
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
        // Faster than the nominal while it brakes: its braking scaled by (σ̇/ṡ)², so that σ̇
        // comes to rest where ṡ does; the trap guard's bound stays the paper's u_r.
        assert_eq!(
            desired_acceleration(1.0, 2.0, -3.0, 2.5, 10.0),
            velocity_feedback(1.0, 2.0, 2.5, 10.0) - 3.0 * (2.5f64 / 2.0).powi(2)
        );
        assert_eq!(
            paper_acceleration(1.0, 2.0, -3.0, 2.5, 10.0),
            velocity_feedback(1.0, 2.0, 2.5, 10.0) - 3.0
        );
        // Where the nominal speeds up, the paper's law.
        assert_eq!(
            desired_acceleration(0.9, 2.0, 3.0, 2.5, 10.0),
            paper_acceleration(0.9, 2.0, 3.0, 2.5, 10.0)
        );
    }

    #[test]
    fn braking_scaled_below_the_nominal_only_is_the_paper_s_law_above_it() {
        // Below γṡ on a braking interval both rules scale the braking by (σ̇/ṡ)²; above it the
        // switched-off rule is the paper's u_r, the default scales it there too.
        let (gamma, s_dot, s_ddot, xi_fb) = (0.9f64, 2.0, -3.0, 10.0);
        for sigma_dot in [0.0, 0.5, 1.7] {
            assert_eq!(
                desired_acceleration_below_nominal(gamma, s_dot, s_ddot, sigma_dot, xi_fb),
                desired_acceleration(gamma, s_dot, s_ddot, sigma_dot, xi_fb)
            );
        }
        for sigma_dot in [1.8, 2.0, 2.5] {
            let paper = paper_acceleration(gamma, s_dot, s_ddot, sigma_dot, xi_fb);
            assert_eq!(desired_acceleration_below_nominal(gamma, s_dot, s_ddot, sigma_dot, xi_fb), paper);
            // Equal at σ̇ = γṡ (continuous there), braking harder above it.
            let scaled = desired_acceleration(gamma, s_dot, s_ddot, sigma_dot, xi_fb);
            if sigma_dot > gamma * s_dot {
                assert!(scaled < paper, "{sigma_dot}: {scaled} vs {paper}");
            } else {
                assert!((scaled - paper).abs() <= 1e-12, "{sigma_dot}: {scaled} vs {paper}");
            }
        }
    }

    #[test]
    fn braking_ahead_of_the_nominal_comes_to_rest_at_its_end() {
        // The nominal brakes at a constant a to rest at s_f: b(σ) = 2a(s_f − σ). A state 20%
        // above it in speed, integrated along σ with u_r of (49) (no limits), comes to rest at
        // s_f with the state-scaled braking; with the paper's ρ = γ² it reaches s_f still
        // moving. (d(β)/dσ = 2σ̈, in steps of σ; the ratio β/b follows
        // d(β/b)/dσ = ξ_fb (1 − β/b) and is bounded, so β → 0 with b.)
        let (a, s_f, xi_fb) = (3.0f64, 0.5, 10.0);
        let arrive = |u: &dyn Fn(f64, f64, f64, f64, f64) -> f64| {
            let n = 100_000;
            let ds = s_f / n as f64;
            let mut beta = 1.2f64.powi(2) * 2.0 * a * s_f;
            for k in 0..n {
                let b = 2.0 * a * (s_f - k as f64 * ds);
                beta = (beta + 2.0 * u(1.0, b.sqrt(), -a, beta.sqrt(), xi_fb) * ds).max(0.0);
            }
            beta.sqrt()
        };
        let scaled = arrive(&desired_acceleration);
        let paper = arrive(&paper_acceleration);
        assert!(scaled < 1e-3, "at rest at s_f: σ̇ = {scaled}");
        // The paper's law: d(β − b)/dσ = ξ_fb (b − β), so β − b decays as e^(−ξ_fb σ) from
        // 0.44·2a s_f and σ̇(s_f) = √(0.44·2a s_f e^(−ξ_fb s_f)) ≈ 0.094.
        let expected = (0.44 * 2.0 * a * s_f * (-xi_fb * s_f).exp()).sqrt();
        assert!((paper / expected - 1.0).abs() < 1e-3, "σ̇(s_f) = {paper}, expected {expected}");
    }

    #[test]
    fn the_transversal_term_is_bounded_far_from_the_path() {
        let robot = Planar2::<f64>::paper();
        let q = Vector2::new(0.3, 1.4);
        let (fr, anchor) = circle_frame();
        let gains = test_gains(10.0, 0.05, 1.0);
        let far = robot.tool_position(&q) + V3::new(0.0, 3.0, 0.0);
        let jac = robot.position_jacobian(&q);
        let target = TransversalTarget::of(&fr, &anchor, gains.kappa_low, || anchor);
        let qd = transversal_velocity(&far, &jac, &target, None, &gains);
        assert!((qd.amax() - 1.0).abs() < 1e-12, "scaled to the bound: {qd}");
        let near = anchor + V3::new(0.0, 0.01, 0.0);
        let small = transversal_velocity(&near, &jac, &target, None, &gains);
        let unbounded = TransversalGains { max_correction_rate: f64::MAX, ..gains };
        assert_eq!(
            small,
            transversal_velocity(&near, &jac, &target, None, &unbounded),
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

    proptest! {
        #[test]
        fn a_held_torque_s_feedback_shrinks_as_a_whole_into_the_limits(
            held in prop::array::uniform3(-50.0f64..50.0),
            fb in prop::array::uniform3(-80.0f64..80.0),
        ) {
            let (held, fb) = (V3::from(held), V3::from(fb));
            let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
            let (tau, lambda) = scale_feedback_into(&held, &fb, &lo, &hi);
            prop_assert!((0.0..=1.0).contains(&lambda));
            prop_assert!((tau - (held + fb * lambda)).norm() < 1e-12, "the direction is kept");
            let inside = |i: usize| held[i] >= lo[i] && held[i] <= hi[i];
            for i in (0..3).filter(|&i| inside(i)) {
                prop_assert!(tau[i] >= lo[i] - 1e-9 && tau[i] <= hi[i] + 1e-9, "joint {i}: {tau}");
            }
            // The largest such λ: it is 1, or some joint that can be held sits at a limit.
            let at_limit = (0..3).any(|i| inside(i) && fb[i] != 0.0
                && ((tau[i] - hi[i]).abs() < 1e-9 || (tau[i] - lo[i]).abs() < 1e-9));
            prop_assert!(lambda == 1.0 || at_limit, "λ {lambda}");
        }
    }

    #[test]
    fn a_joint_that_cannot_hold_leaves_the_others_their_feedback() {
        let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
        // Joint 0 needs 45 N m to hold on its own: no λ helps it, the others keep all of it.
        let (tau, lambda) =
            scale_feedback_into(&V3::new(45.0, 10.0, 0.0), &V3::new(5.0, 20.0, -30.0), &lo, &hi);
        assert_eq!((lambda, tau), (1.0, V3::new(50.0, 30.0, -30.0)));
        // Joint 1 would leave its limit at 40: everything shrinks to 3/4.
        let (tau, lambda) =
            scale_feedback_into(&V3::new(0.0, 10.0, 0.0), &V3::new(8.0, 40.0, -4.0), &lo, &hi);
        assert_eq!((lambda, tau), (0.75, V3::new(6.0, 40.0, -3.0)));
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
            let v = TransversalTarget::of(&fr, &anchor, 0.05, || anchor).direction(&x);
            let outward = (x - center).normalize();
            assert!(sign * v.dot(&outward) > 0.0, "toward the circle from {x}");
            let r = (x - center).norm();
            assert!((v.norm() - (1.0 - r * r).abs() * r).abs() < 1e-12, "(R² − r²) n_op");
        }
        let on = V3::new(0.5 + 0.6, 1.5 + 0.8, 0.0);
        assert!(
            TransversalTarget::of(&fr, &anchor, 0.05, || anchor).direction(&on).norm() < 1e-12,
            "zero on the path"
        );
        let above = V3::new(0.5, 0.5, 0.2);
        let v = TransversalTarget::of(&fr, &anchor, 0.05, || anchor).direction(&above);
        assert!((v - V3::new(0.0, 0.0, -0.2)).norm() < 1e-12, "binormal term −((x − x_o)·b) b");
    }

    #[test]
    fn transversal_42_on_straight_pieces() {
        let fr = NaturalFrame { tangent: V3::x(), normal: V3::y(), binormal: V3::z(), curvature: 0.0 };
        let x_r = V3::new(1.0, 2.0, 0.0);
        let v = TransversalTarget::of(&fr, &x_r, 0.05, || x_r).direction(&V3::new(1.3, 2.1, -0.05));
        assert!((v - V3::new(0.0, -0.1, 0.05)).norm() < 1e-12, "tangential offset ignored");
    }

    /// A six-joint arm with a spherical wrist: base yaw, shoulder and elbow pitch, then roll,
    /// pitch, roll at the wrist.
    /// K_⊥ = `k` I, κ_l = 0.05, the damped inverse from manipulability `dls_threshold` with
    /// λ_max = 0.05, and the rate bound `rate`.
    fn test_gains<const N: usize>(k: f64, dls_threshold: f64, rate: f64) -> TransversalGains<f64, N> {
        TransversalGains {
            k_perp: JointVector::repeat(k),
            kappa_low: 0.05,
            dls_threshold,
            dls_damping: 0.05,
            max_correction_rate: rate,
        }
    }

    fn six_joint_arm() -> crate::robot::SerialChain<f64, 6> {
        use crate::robot::{ChainJoint, SerialChain};
        use nalgebra::Matrix3;
        let joint = |t: [f64; 3], axis: V3<f64>| ChainJoint {
            rotation: Matrix3::identity(),
            translation: V3::from(t),
            axis,
            mass: 1.0,
            com: V3::new(0.1, 0.0, 0.0),
            inertia: Matrix3::identity() * 0.01,
        };
        SerialChain::new(
            [
                joint([0.0, 0.0, 0.0], V3::z()),
                joint([0.0, 0.0, 0.3], V3::y()),
                joint([0.4, 0.0, 0.0], V3::y()),
                joint([0.3, 0.0, 0.0], V3::x()),
                joint([0.05, 0.0, 0.0], V3::y()),
                joint([0.05, 0.0, 0.0], V3::x()),
            ],
            Matrix3::identity(),
            V3::new(0.1, 0.0, 0.0),
            V3::new(0.0, 0.0, -9.81),
        )
        .expect("a valid chain")
    }

    #[test]
    fn orientation_error_is_the_rotation_to_the_reference() {
        use nalgebra::Rotation3;
        let r = *Rotation3::from_euler_angles(0.3, -0.2, 1.1).matrix();
        assert!(orientation_error(&r, &r).amax() < 1e-15);
        for (axis, angle) in [(V3::new(1.0, 2.0, -0.5).normalize(), 0.01f64), (V3::z(), 1.0)] {
            let reference = Rotation3::from_scaled_axis(axis * angle).matrix() * r;
            let e = orientation_error(&reference, &r);
            assert!((e - axis * angle.sin()).amax() < 1e-12, "sin θ · k");
        }
    }

    /// The joint-space law steers toward the nearest point of the path: inside it only the
    /// part of e across the tangent; at a held end also the part beyond that end, and then
    /// all of it; continuous where e·π_q = 0.
    #[test]
    fn at_an_end_the_joint_law_steers_back_to_the_end_point_from_beyond_it() {
        let gains = test_gains(10.0, 1e-9, f64::MAX);
        let point =
            PathPoint { f: Vector2::new(0.3, -0.2), df: Vector2::new(2.0, 0.0), ddf: Vector2::zeros() };
        let law = |e: Vector2<f64>, at| joint_transversal_velocity(&(point.f + e), &point, at, &gains);
        let (ahead, behind) = (Vector2::new(0.01, 0.02), Vector2::new(-0.01, 0.02));
        let across = Vector2::new(0.0, -0.2);
        // Equal up to rounding (the products of e with π_q and K_⊥).
        let same = |a: Vector2<f64>, b: Vector2<f64>| (a - b).amax() < 1e-15;
        // Inside the path: the tangential part is the nominal's, never steered.
        assert!(same(law(ahead, PathEnd::Inside), across));
        assert!(same(law(behind, PathEnd::Inside), across));
        // Holding the start: the path lies ahead; from behind it, all of e goes.
        assert!(same(law(ahead, PathEnd::Start), across));
        assert!(same(law(behind, PathEnd::Start), -behind * 10.0));
        // Holding the end: the path lies behind; from beyond it, all of e goes.
        assert!(same(law(behind, PathEnd::End), across));
        assert!(same(law(ahead, PathEnd::End), -ahead * 10.0));
        // On the normal through the end point the forms agree.
        let normal = Vector2::new(0.0, 0.02);
        for at in [PathEnd::Inside, PathEnd::Start, PathEnd::End] {
            assert!(same(law(normal, at), -normal * 10.0));
        }
    }

    /// The lead rule measures the lead along the path on both kinds of path and takes back a
    /// lead only, along f′, bounded like (41)/(42).
    #[test]
    fn the_lead_rule_takes_back_a_lead_along_the_path_and_leaves_a_lag() {
        // A circle of radius 0.4 m about the origin, frame taken at (0.4, 0, 0); f(σ) lies
        // 0.01 m further along. A tool 2 mm further still, and 1 mm outside the circle.
        let r = 0.4f64;
        let frame =
            NaturalFrame { tangent: V3::y(), normal: -V3::x(), binormal: V3::z(), curvature: 1.0 / r };
        let anchor = V3::new(r, 0.0, 0.0);
        let at =
            |s: f64, radial: f64| V3::new((r + radial) * (s / r).cos(), (r + radial) * (s / r).sin(), 0.0);
        let ahead = lead_along(&at(0.012, 1e-3), &frame, &anchor, 0.01);
        // 2 mm along the arc, to the second order of the frame (doc of point_ahead) and the
        // chord (≈ 2 mm · (1 mm / R)).
        assert!((ahead - 2e-3).abs() < 1e-5, "{ahead}");
        assert!(lead_along(&at(0.008, 0.0), &frame, &anchor, 0.01) < -1.9e-3, "behind: negative");
        // A joint path with f′ = (2, 0): 0.01 rad ahead in q1 is 0.005 in s; across is 0.
        let point =
            PathPoint { f: Vector2::new(0.3f64, -0.2), df: Vector2::new(2.0, 0.0), ddf: Vector2::zeros() };
        assert!((joint_lead_along(&(point.f + Vector2::new(0.01, 0.03)), &point) - 0.005).abs() < 1e-15);
        let standing = PathPoint { df: Vector2::zeros(), ..point };
        assert_eq!(joint_lead_along(&(point.f + Vector2::new(0.01, 0.0)), &standing), 0.0);
        // −K_⊥ f′ · ahead for a lead, 0 for a lag, bounded as a whole.
        let gains = test_gains(10.0, 1e-9, 1.0);
        let df = Vector2::new(2.0, -1.0);
        assert!((lead_velocity(&df, 0.01, &gains) - Vector2::new(-0.2, 0.1)).amax() < 1e-15);
        assert_eq!(lead_velocity(&df, -0.01, &gains), Vector2::zeros());
        let bounded = lead_velocity(&df, 1.0, &gains);
        assert!((bounded - Vector2::new(-1.0, 0.5)).amax() < 1e-15, "{bounded}");
    }

    proptest! {
        /// The lead's share keeps every joint inside its limits whichever way it turns, is
        /// 0 at a limit, and grows from there without a step.
        #[test]
        fn the_leads_share_fits_either_way_and_starts_from_zero_at_a_limit(
            tau in prop::array::uniform3(-45.0f64..45.0),
            extra in prop::array::uniform3(-20.0f64..20.0),
        ) {
            let (tau, extra) = (V3::from(tau), V3::from(extra));
            let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
            let share = headroom_share(&tau, &extra, &lo, &hi);
            prop_assert!((0.0..=1.0).contains(&share));
            for sign in [1.0, -1.0] {
                let turned = tau + extra * (sign * share);
                if share > 0.0 {
                    prop_assert!(turned.iter().zip(lo.iter().zip(hi.iter())).all(|(t, (l, h))| t >= &(l - 1e-9) && t <= &(h + 1e-9)));
                }
            }
            if tau.iter().any(|t| t.abs() >= 40.0) {
                prop_assert_eq!(share, 0.0);
            }
            // Continuity: a joint 1e-6 N m inside a limit admits a share of at most
            // 1e-6 / |extra_i|.
            let mut edge = tau;
            edge[0] = 40.0 - 1e-6;
            let near = headroom_share(&edge, &extra, &lo, &hi);
            prop_assert!(near * extra[0].abs() <= 1e-6 + 1e-12);
        }
    }

    #[test]
    fn at_a_held_end_the_cartesian_laws_steer_back_to_the_end_point_from_beyond_it() {
        // A straight end along x at x_e = (1, 2, 0.5), n = y, b = z; (42) steers the y and z
        // parts of the error, the held end the part along x beyond the end.
        let frame = NaturalFrame { tangent: V3::x(), normal: V3::y(), binormal: V3::z(), curvature: 0.0 };
        let x_e = V3::new(1.0, 2.0, 0.5);
        let line = TransversalTarget::of(&frame, &x_e, 0.05, || x_e);
        let held = |at| HeldEnd { point: x_e, tangent: V3::x(), at };
        let (past, short) = (V3::new(0.03, -0.01, 0.02), V3::new(-0.03, -0.01, 0.02));
        let across = V3::new(0.0, 0.01, -0.02);
        let total = |e: V3<f64>, at| line.direction(&(x_e + e)) + held(at).beyond(&(x_e + e));
        let same = |a: V3<f64>, b: V3<f64>| (a - b).amax() < 1e-15;
        // Inside, and on the path's side of either end: (42) alone.
        for e in [past, short] {
            assert!(same(total(e, PathEnd::Inside), across));
        }
        assert!(same(total(past, PathEnd::Start), across));
        assert!(same(total(short, PathEnd::End), across));
        // Beyond the end, or behind the start: all of the error, toward the end point.
        assert!(same(total(past, PathEnd::End), -past));
        assert!(same(total(short, PathEnd::Start), -short));
        // On the normal plane through the end point the forms agree (continuity).
        let normal = V3::new(0.0, -0.01, 0.02);
        for at in [PathEnd::Inside, PathEnd::Start, PathEnd::End] {
            assert!(same(total(normal, at), -normal));
        }
        // Through the Jacobian: with J = I (a point robot), K_⊥ times the direction.
        let gains = test_gains(10.0, 1e-9, f64::MAX);
        let qd = transversal_velocity(
            &(x_e + past),
            &Matrix3::identity(),
            &line,
            Some(&held(PathEnd::End)),
            &gains,
        );
        assert!((qd + past * 10.0).amax() < 1e-12, "{qd}");
    }

    #[test]
    fn the_6d_correction_turns_the_tool_and_leaves_its_point() {
        use nalgebra::Rotation3;
        let arm = six_joint_arm();
        let q = nalgebra::SVector::<f64, 6>::from([0.2, -0.4, 0.9, 0.3, -0.6, 0.4]);
        let tool = arm.tool_frame(&q).unwrap();
        let gains = test_gains(1.0, 1e-9, 1e9);
        // On the line through the tool point: no position correction.
        let fr = NaturalFrame { tangent: V3::x(), normal: V3::y(), binormal: V3::z(), curvature: 0.0 };
        let line = TransversalTarget::of(&fr, &tool.position, 0.05, || tool.position);
        let turn = V3::new(0.02, -0.01, 0.03);
        let reference = Rotation3::from_scaled_axis(turn).matrix() * tool.rotation;
        let qd = pose_transversal_velocity(&tool, &reference, &line, None, &gains);
        let twist = tool.jacobian * qd;
        let e = orientation_error(&reference, &tool.rotation);
        assert!(twist.fixed_rows::<3>(0).amax() < 1e-12, "the tool point stays: {twist}");
        assert!((twist.fixed_rows::<3>(3) - e).amax() < 1e-12, "ω = K_⊥ e_R");
        // Off the line, with no orientation error: the point moves back, the tool does not turn.
        let off = V3::new(0.0, 0.01, -0.02);
        let line = TransversalTarget::of(&fr, &(tool.position + off), 0.05, || tool.position + off);
        let twist = tool.jacobian * pose_transversal_velocity(&tool, &tool.rotation, &line, None, &gains);
        assert!((twist.fixed_rows::<3>(0) - off).amax() < 1e-12, "(42) across the line");
        assert!(twist.fixed_rows::<3>(3).amax() < 1e-12, "no turn");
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

    #[test]
    fn a_joint_left_out_of_the_jacobian_gets_no_share_and_the_others_the_least_squares_one() {
        let robot = Anthropomorphic3::<f64>::paper();
        let jac = robot.position_jacobian(&V3::new(0.2, 0.4, -0.9));
        let v = V3::new(0.01, -0.02, 0.03);
        let reduced = without_joints(&jac, 0b010);
        let u = damped_inverse_apply(&reduced, &v, 0.05, 0.05);
        assert_eq!(u[1], 0.0);
        // The normal equations of joints 0 and 2 alone: the residual is ⟂ their columns.
        let r = jac * u - v;
        for i in [0, 2] {
            assert!(jac.column(i).dot(&r).abs() < 1e-12, "column {i}: {}", jac.column(i).dot(&r));
        }
        // Nothing left out: the plain inverse.
        let whole = damped_inverse_apply(&without_joints(&jac, 0), &v, 0.05, 0.05);
        assert!((jac * whole - v).amax() < 1e-12);
    }

    #[test]
    fn joints_short_of_feedback_are_those_at_or_beyond_a_limit_pushed_further_out() {
        let (lo, hi) = (V3::repeat(-40.0), V3::repeat(40.0));
        // Joint 0 beyond its upper limit pushed up, joint 1 at its lower one pulled back in,
        // joint 2 at its lower one (within rounding's margin) pushed down.
        let base = V3::new(41.0, -40.0, -39.999);
        let push = V3::new(2.0, 3.0, -1.0);
        assert_eq!(joints_short_of_feedback(&base, &push, &lo, &hi), 0b101);
        // Inside the limits no joint is short, whatever the push.
        assert_eq!(joints_short_of_feedback(&V3::new(39.0, 0.0, -39.0), &push, &lo, &hi), 0);
    }
}
