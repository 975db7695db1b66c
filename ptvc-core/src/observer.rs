//! A generalized-momentum disturbance observer (De Luca & Mattone, ICRA 2003): the torque
//! that the model does not explain, estimated without q̈, so that the law and its σ̈ bounds
//! (47) work with the torque the *true* robot needs (not in the paper; see
//! [`crate::tracker::Extensions::disturbance_observer`]).
//!
//! Let r = M̂ q̈ + Ĉ q̇ + Ĝ − τ be what the model misses: its inverse dynamics along the actual
//! motion minus the applied torque (a heavier arm accelerates less than the model predicts; a
//! gravity error shows at rest). With the model's momentum p = M̂(q) q̇ and Ṁ̂ = Ĉ + Ĉᵀ,
//! ṗ = τ + Ĉᵀ(q, q̇) q̇ − Ĝ(q) + r, so the observer
//!
//!   r̂_k = K_o (p_k − p_0 − Σ_j (τ_j + Ĉᵀq̇_j − Ĝ_j + r̂_j) Δt)
//!
//! is a first-order filter of r with bandwidth K_o (1/s) and needs no acceleration. The law
//! then commands τ = (36) − r: the torque the model asks for, corrected by what it missed. For
//! a mass error the correction converges as long as the true mass is not less than half the
//! model's (the loop gain is 1 − m̂/m).
//!
//! Per tick: O(N²) arithmetic (Ĉᵀq̇ from the model's C), no allocation, no panic.

use crate::robot::{JointVector, Robot};
use crate::scalar::Real;

/// The observer's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumObserver<T: Real, const N: usize> {
    /// Bandwidth K_o (1/s).
    gain: T,
    /// p_0 + Σ (τ + Ĉᵀq̇ − Ĝ + r̂) Δt, so that r̂ = K_o (p − reference).
    reference: JointVector<T, N>,
    /// The estimate r (N m).
    residual: JointVector<T, N>,
    /// τ_j + Ĉᵀq̇_j − Ĝ_j of the previous tick, waiting for its Δt.
    pending: Option<JointVector<T, N>>,
    started: bool,
}

impl<T: Real, const N: usize> MomentumObserver<T, N> {
    /// An observer of bandwidth `gain` (1/s), at rest, estimating r = 0.
    pub fn new(gain: T) -> Self {
        MomentumObserver {
            gain,
            reference: JointVector::zeros(),
            residual: JointVector::zeros(),
            pending: None,
            started: false,
        }
    }

    /// The current estimate r (N m): subtract it from the law's torque.
    pub fn residual(&self) -> &JointVector<T, N> {
        &self.residual
    }

    /// Updates r with the measured state (q, q̇) `dt` after the previous update; `mass` is
    /// M̂(q). Returns the new r. The torque applied over the next period must then be given to
    /// [`MomentumObserver::applied`].
    pub fn update<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        q: &JointVector<T, N>,
        qd: &JointVector<T, N>,
        mass: &crate::robot::JointMatrix<T, N>,
        dt: T,
    ) -> JointVector<T, N> {
        let p = mass * qd;
        if !self.started {
            self.started = true;
            self.reference = p;
            self.residual = JointVector::zeros();
        } else if let Some(drive) = self.pending.take() {
            // ∫ (τ + Ĉᵀq̇ − Ĝ + r̂) dt over the last period (Euler): dr̂/dt = K_o (r − r̂).
            self.reference += (drive + self.residual) * dt;
            self.residual = (p - self.reference) * self.gain;
        }
        // Ĉᵀq̇ − Ĝ at this state, for the next period.
        self.pending = Some(robot.momentum_drift(q, qd));
        if !self.residual.iter().all(|x| x.finite()) {
            self.reset();
        }
        self.residual
    }

    /// The torque applied from this tick on (completes the pending term).
    pub fn applied(&mut self, torque: &JointVector<T, N>) {
        if let Some(d) = self.pending.as_mut() {
            *d += torque;
        }
    }

    /// Forgets everything (after a refused sample or a latched fault the momentum history no
    /// longer matches the torque applied).
    pub fn reset(&mut self) {
        *self = Self::new(self.gain);
    }
}
