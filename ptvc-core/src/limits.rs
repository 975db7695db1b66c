//! Actuator torque limits τ_min(q̇) ≤ τ ≤ τ_max(q̇), constant or state dependent (Section 7.2).

use crate::robot::JointVector;
use crate::scalar::Real;

/// The torque-limit law of the actuators, evaluated afresh every tick for (47).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TorqueLimits<T: Real, const N: usize> {
    /// Constant limits per joint: `lower ≤ τ ≤ upper`.
    Constant {
        /// τ_min per joint (N m).
        lower: JointVector<T, N>,
        /// τ_max per joint (N m).
        upper: JointVector<T, N>,
    },
    /// Back-EMF law of Section 7.2: τ_max,i = stall_i − slope_i |q̇_i|, τ_min,i = −τ_max,i,
    /// never below zero.
    BackEmf {
        /// Torque at rest per joint (N m), 45 in the paper.
        stall: JointVector<T, N>,
        /// Loss per unit joint speed (N m s/rad), 5 in the paper.
        slope: JointVector<T, N>,
    },
}

impl<T: Real, const N: usize> TorqueLimits<T, N> {
    /// Symmetric constant limits ±`max` on every joint.
    pub fn symmetric(max: T) -> Self {
        TorqueLimits::Constant { lower: JointVector::repeat(-max), upper: JointVector::repeat(max) }
    }

    /// The limits at joint velocity `qd`: `(lower, upper)`. Constant work, no panics.
    pub fn at(&self, qd: &JointVector<T, N>) -> (JointVector<T, N>, JointVector<T, N>) {
        match self {
            TorqueLimits::Constant { lower, upper } => (*lower, *upper),
            TorqueLimits::BackEmf { stall, slope } => {
                let upper =
                    JointVector::from_fn(|i, _| (stall[i] - slope[i] * qd[i].abs()).larger(T::zero()));
                (-upper, upper)
            }
        }
    }

    /// The law along a path with tangent f′, as (lower, upper, loss): at path speed ṡ the
    /// limits are lower_i + loss_i ṡ ≤ τ_i ≤ upper_i − loss_i ṡ (loss = 0 for constant limits;
    /// slope_i |f′_i| for back-EMF, whose q̇_i = f′_i ṡ).
    pub fn along_path(
        &self,
        df: &JointVector<T, N>,
    ) -> (JointVector<T, N>, JointVector<T, N>, JointVector<T, N>) {
        match self {
            TorqueLimits::Constant { lower, upper } => (*lower, *upper, JointVector::zeros()),
            TorqueLimits::BackEmf { stall, slope } => {
                (-*stall, *stall, JointVector::from_fn(|i, _| slope[i] * df[i].abs()))
            }
        }
    }

    /// The same law with every torque multiplied by `factor` (e.g. 1.05 for the trajectory
    /// tracking margin, 0.9 for a planning reserve).
    pub fn scaled(&self, factor: T) -> Self {
        match *self {
            TorqueLimits::Constant { lower, upper } => {
                TorqueLimits::Constant { lower: lower * factor, upper: upper * factor }
            }
            TorqueLimits::BackEmf { stall, slope } => {
                TorqueLimits::BackEmf { stall: stall * factor, slope: slope * factor }
            }
        }
    }

    /// True when every bound is finite and lower ≤ upper at rest.
    pub fn is_valid(&self) -> bool {
        let (lo, hi) = self.at(&JointVector::zeros());
        let finite = |v: &JointVector<T, N>| v.iter().all(|x| x.finite());
        let slopes_ok = match self {
            TorqueLimits::BackEmf { slope, .. } => finite(slope) && slope.iter().all(|s| *s >= T::zero()),
            TorqueLimits::Constant { .. } => true,
        };
        finite(&lo) && finite(&hi) && lo.iter().zip(hi.iter()).all(|(l, h)| l <= h) && slopes_ok
    }
}
