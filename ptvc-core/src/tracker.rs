//! The tick: one control period of path-tracking velocity control (Section 5.7, Figure 2).
//!
//! Each [`Tracker::tick`] samples the path at σ, builds the references (43)–(45) — with the
//! transversal term (41)/(42) in [`Mode::Ptvc`] — writes the computed-torque law (36) as
//! τ = β1σ̈ + β2 (46), bounds σ̈ by the torque limits of this tick (47), picks σ̈ from the
//! nominal s̈, the scaling γ (48), the feedback ψ (49) and the saturation (50), and integrates
//! σ and σ̇ over the tick. Sensor supervision is in [`crate::supervision`], the law in
//! [`crate::control`].

use crate::adaptation::{Adaptation, AdaptationConfig, Estimator};
use crate::control::{
    acceleration_bounds, any_at_a_limit, computed_torque, desired_acceleration,
    desired_acceleration_below_nominal, headroom_share, joint_lead_along, joint_transversal_velocity,
    joints_short_of_feedback, lead_along, lead_velocity, paper_acceleration, parametrise, path_acceleration,
    pose_transversal_velocity, scale_feedback_into, scaling_rate, transversal_velocity, without_joints,
    AccelerationBounds, EmptyBoundsRule, Gains, HeldEnd, JointState, Pace, PathAcceleration, PathEnd,
    PathPoint, Reference, SigmaPolicy, TransversalGains, TransversalTarget,
};
use crate::limits::TorqueLimits;
use crate::observer::MomentumObserver;
use crate::replan::{ModelError, ReplanConfig, Replanner};
use crate::robot::{JointVector, Robot};
use crate::sample::{Cursor, PathSample};
use crate::scalar::Real;
use crate::supervision::{SupervisionConfig, Supervisor};
use crate::table::{Table, JOINT_SPACE_PATH, TOOL_ORIENTATION};
use core::fmt;

pub use crate::supervision::TickFault;

/// One sample of the robot's joint sensors: q (rad) and q̇ (rad/s).
pub type Measurement<T, const N: usize> = JointState<T, N>;

/// How σ is driven: the paper's PTVC and its two baselines, on the same machinery.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// Path-tracking velocity control: tangential PVC plus the transversal control (41)–(42).
    Ptvc,
    /// Path-velocity control alone (the paper's baseline, its reference \[32\]): q̇_r,⊥ = 0.
    Pvc,
    /// Trajectory tracking: σ follows the planned time law (σ̈ = s̈(σ)), no scaling, no
    /// transversal term; the torque is only clipped to the limits.
    TrajectoryTracking,
}

/// Where the tracker is along the path.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Status {
    /// Moving along the path.
    Tracking,
    /// σ reached s_f on this tick.
    Finished,
    /// Holding the end point (every tick after `Finished`).
    Holding,
    /// Holding the start point before the reference starts, while the load is identified
    /// ([`Extensions::identify_at_start`]).
    Starting,
    /// Stopped short of s_f at [`Tracker::stop_point`], because the limits set by
    /// [`Tracker::set_limits`] cannot hold the robot on the path further on; holding there.
    Stopped,
    /// A latched fault ([`Tracker::latched_fault`]): the robot is held where the fault was
    /// caught until [`Tracker::clear_fault`].
    Faulted,
}

/// The path-velocity part of the law: (48) and (49).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PathVelocityGains<T> {
    /// ξ_sc of the scaling law (48).
    pub xi_sc: T,
    /// ξ_fb of the velocity feedback (49) (1/m).
    pub xi_fb: T,
    /// Lower bound on γ, so that the scaled nominal never vanishes (not in the paper).
    pub gamma_min: T,
}

/// The path sample `beyond` past the end of the path along its end tangent in joint space
/// ([`Extensions::brake_past_end`]): f(s_f) + f′(s_f)·beyond, f″ = 0, a straight line (κ = 0)
/// for the transversal law, no nominal speed.
fn past_end<T: Real, const N: usize>(end: PathSample<T, N>, beyond: T) -> PathSample<T, N> {
    PathSample {
        f: end.f + end.df * beyond,
        offset: end.offset + beyond,
        ddf: JointVector::zeros(),
        s_dot: T::zero(),
        s_ddot: T::zero(),
        frame: crate::frame::NaturalFrame { curvature: T::zero(), ..end.frame },
        ..end
    }
}

/// Rules of this implementation beyond the paper's law (each documented where it acts).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Extensions<T> {
    /// How σ̈ is chosen where (47) is empty or traps the path ([`crate::control::path_acceleration`]).
    pub sigma: SigmaPolicy,
    /// σ within this distance of s_f counts as the end (m).
    pub end_tolerance: T,
    /// Deceleration of the nominal profile towards a stop point (m/s²), see
    /// [`Tracker::set_limits`].
    pub stop_deceleration: T,
    /// PVC and PTVC: when σ reaches s_f still moving (the nominal's last braking is shorter
    /// than a period, or the true arm brakes less than the model said and σ̈ was held by
    /// (47)), the reference does not stop dead. Stopped dead, it leaves the PD part of (36)
    /// to stop an arm that moves at f′σ̇: it brakes at ≈ K_v f′σ̇ and runs past the end point
    /// by ≈ ‖f′σ̇‖/(ω0 e) before it comes back. Instead σ carries on past s_f along the
    /// path's end tangent in joint space, f(s_f) + f′(s_f)(σ − s_f), with σ̈ the strongest
    /// braking (47) allows (u_r = −σ̇/Δt into (50)), and the end is reached where σ̇ = 0:
    /// the hold then pulls the arm back the short way, σ̇²/(2|σ̈|). Only where (47) allows
    /// no braking at all (σ̈_min ≥ 0) does the reference stop dead as before: the PD part
    /// brakes within the same limits, so any braking (47) allows is at least as strong, and
    /// along the path. (An earlier rule also stopped dead below a braking of
    /// [`Extensions::stop_deceleration`]: at 4.97 m/s² against 5 it left 9 mm of overshoot
    /// on a generated joint path, `tests/cases`.)
    pub brake_past_end: bool,
    /// In the holds (the start while the load is identified, the end, a stop point), a
    /// torque outside the limits is brought inside by shrinking the whole feedback part of
    /// (36) ([`crate::control::scale_feedback_into`]), as [`EmptyBoundsRule::ScaleFeedback`]
    /// does along the path, instead of clipping each joint on its own. A heavier arm than the
    /// model saturates a joint there while it sags; clipped, the other joints' torques are
    /// still those of an acceleration the saturated joint does not make (the inertia
    /// coupling), and with PTVC's stiffer transversal term the hold rang against its limits.
    pub hold_scaled_feedback: bool,
    /// On a Cartesian path, PTVC maps the transversal correction (41)/(42) through J without
    /// the joints that cannot carry their share of it: those that the last command's torque
    /// without its transversal part M̂ K_v q̇_r,⊥ put at or beyond a limit that the transversal
    /// part pushes further into ([`crate::control::joints_short_of_feedback`]). The other
    /// joints then make the least-squares best of the correction among themselves. Through
    /// the full J⁻¹ each joint's share is right only together with the others': a heavier arm
    /// sagging with its shoulder at its limit had its other joints make their shares alone,
    /// which moved the tool along the path instead of back to it and ran it 118 mm past the
    /// end (PVC: 52 mm; generated case `tests/cases/solved/gen-4-0049-0.toml`).
    pub correct_with_free_joints: bool,
    /// Bandwidth K_o (1/s) of the momentum disturbance observer ([`crate::observer`]), or
    /// `None` for the paper's law. With it, PVC and PTVC command (36) minus the torque the
    /// model misses, and (47) bounds σ̈ with that torque included, so that the admissible set
    /// the law works with is the true robot's, not the model's: a heavier arm is slowed down
    /// by (47) and (48) before it saturates, instead of being driven along the model's
    /// maximum-velocity curve that it cannot hold.
    pub disturbance_observer: Option<T>,
    /// Apply the observer's correction along the path too, not only while holding the end
    /// point. The estimate runs either way; holding the end point, the correction is the
    /// integral action the paper's PD law lacks (a heavier arm sags by ≈ ΔG/(M̂ K_p)).
    pub observer_in_tracking: bool,
    /// On a path given in joint space (the table's [`JOINT_SPACE_PATH`] flag), PTVC steers
    /// back in joint space ([`joint_transversal_velocity`]) instead of through (41)/(42) on
    /// the FK curve, whose frames degenerate where the tool stands still.
    pub joint_space_transversal: bool,
    /// Online adaptation of the model's parameters ([`crate::adaptation`]): in PVC and PTVC
    /// the estimate replaces the model in (36) and (47) along the path; it is frozen at the
    /// end point.
    pub adaptation: AdaptationConfig<T>,
    /// Horizon (s of nominal motion ahead of σ) of the viability look-ahead, or `None` for
    /// the paper's law: γ (48) learns that the scaled nominal is too fast only once σ̈
    /// saturates, and then the state may already be one the true robot cannot brake from.
    /// Once per period, between ticks ([`Tracker::background`]), the look-ahead checks a row
    /// ahead of σ (every second row), sweeping the rows within the horizon: at row k the
    /// scaled nominal needs τ = γ² A_k + G(f_k) with A_k = M (f′ s̈ + f″ ṡ²) + C(f, f′ṡ) f′ṡ,
    /// so the model and the limits give the largest γ_k that the row allows. The smallest over the last sweep caps γ in (49), before the
    /// robot gets there. It acts wherever the model or the limits differ from the plan's:
    /// with adaptation, with new limits from [`Tracker::set_limits`], or with
    /// velocity-dependent actuator limits the plan did not use. The horizon should cover
    /// the time the law needs to take a new speed: the settling of the position loop (36),
    /// a few 1/ω0.
    pub lookahead: Option<T>,
    /// Re-planning the rest of the path with the tracker's model (adapted, with adaptation)
    /// and its limit law ([`crate::replan`]), or `None` to follow the table's nominal ṡ(s)
    /// throughout. It needs a tracker with room for the table's rows (`P` ≥ rows) and calls
    /// of [`Tracker::background`] between ticks; PVC and PTVC only.
    pub replan: Option<ReplanConfig<T>>,
    /// PVC and PTVC with adaptation: identify the load at rest before moving, holding the
    /// start point at most this long (s), or `None` to start at once (the paper's law). A
    /// heavier arm than the model is driven from the first tick along the model's plan,
    /// which may accelerate where the true arm cannot brake again (a joint whose gravity
    /// torque is near its limit has almost nothing left to stop a motion that gravity helps):
    /// by the time the estimate has settled in motion (5/λ) the state may be one no control
    /// recovers. At rest the momentum relation of [`crate::adaptation`] is the holding
    /// torque τ = G(q; θ): every gravity parameter is observed at once. The tracker holds
    /// f(0) with (36) ([`Status::Starting`]) until the estimate is usable (the estimator's
    /// filter has settled, or with [`Extensions::start_when_holding_known`] the holding
    /// torque is known) and, with
    /// [`Extensions::replan`], a plan with that estimate has its forward pass under
    /// way from the start (its backward pass has covered the whole path); then the reference
    /// starts. Without an estimator it starts at once.
    pub identify_at_start: Option<T>,
    /// With [`Extensions::identify_at_start`]: end the hold's identification once the
    /// estimate's holding torque at f(0) is known as well as one settled row of data tells a
    /// torque ([`crate::adaptation::Estimator::note_holding`]), instead of after the filter's
    /// settling time 5/λ. At rest the filtered relation is exact from the first sample, and
    /// the settling time only adds rows; the estimate then is usable from then on (its
    /// trust no longer waits for 5/λ). On the generated benchmark it cut the hold from 0.154
    /// to ≈ 0.09 s and the median traversal from 1.157 to 1.128 t*_true; it is the host's
    /// default (BENCHMARKS.md §4). Off in [`TrackerConfig::paper`].
    pub start_when_holding_known: bool,
    /// PTVC: take back a lead along the path, a tool ahead of the reference f(σ), with the
    /// torque the limits leave after the rest of the law ([`crate::control::lead_velocity`],
    /// [`crate::control::headroom_share`]); a tool behind f(σ) is left to the PD of (36), as
    /// in the paper. The paper's law leaves the whole error along the path to the PD, and a
    /// lead made while the transversal correction works reaches the end point, where it is
    /// path error. About 20 + N² + 3N operations per tick, no kinematics.
    ///
    /// Off in the host's defaults since 2026-12-23's fourth session: the lead it was written
    /// for (s3, the model exact) was mostly the f32 samples' f″ noise and the held torque's lag
    /// ([`crate::sample::Quintic::from_derivatives`], [`Extensions::mid_tick_feedforward`]),
    /// and like the transversal law without [`Extensions::transversal_rate`] it stiffens an
    /// error (here the one along the path) without damping it: on seed 5 of the generated
    /// benchmark it put PTVC's maximum at 1.67× PVC's (gen-5-0032-0, 0.25 against 0.15 mm;
    /// 0.13 without it).
    pub correct_lead: bool,
    /// Evaluate the law's feed-forward β1, β2 − feedback (46) at the middle of the tick,
    /// where the held torque acts on average, instead of at its start: each is carried on by
    /// half a tick at the rate it changed over the last tick, β(t + dt/2) ≈ β(t) +
    /// (β(t) − β(t − dt_last))·dt/(2 dt_last). The paper's law is continuous; a torque held
    /// over a tick lags it by dt/2, and where the feed-forward changes fast (braking on a
    /// curve: f″σ̇² falls at 2f″σ̇σ̈) that lag is an error the PD of (36) takes up at ω0
    /// only. 4N multiply-adds and 2N stored values per tick; the feedback is left as it is
    /// (differencing measured velocities would feed their noise through). Where the
    /// feed-forward steps between two ticks (f″ jumps where an arc meets a line), half of the
    /// step is carried on for that one tick too. Off in [`TrackerConfig::paper`].
    pub mid_tick_feedforward: bool,
    /// PTVC on a joint path: the reference acceleration q̈_r (45) gains the rate of the
    /// transversal velocity reference, d/dt q̇_r,⊥ (its change over the last tick), so that q̈_r is the derivative of
    /// the q̇_r (44) it goes with. The paper keeps q̈_r along the nominal path. Then (36) with an
    /// exact model leaves the error across the path e_⊥ to ë_⊥ + K_v ė_⊥ + (K_p + K_v K_⊥) e_⊥ =
    /// d (for the joint-space law and (42); (41) alike with its in-plane gain): stiffer than
    /// PVC's ë + K_v ė + K_p e = d but no better damped (ζ = K_v / 2√(K_p + K_v K_⊥) = 0.53
    /// at ω0 = 8, K_⊥ = 10; 0.27 at K_⊥ = 50), so a disturbance d above √(K_p + K_v K_⊥/2)
    /// (12 rad/s at K_⊥ = 10) moves PTVC's tool across the path by more than PVC's, up to
    /// 1.27× (K_⊥ = 10) or 2.0× (K_⊥ = 50). With the rate the
    /// damping grows too, ë_⊥ + (K_v + K_⊥) ė_⊥ + (K_p + K_v K_⊥) e_⊥ = d, and the response
    /// is below PVC's at every frequency: |k′ − ω² + ic′ω|² − |k − ω² + icω|² =
    /// K_v K_⊥ (k′ + k) + K_⊥² ω² > 0.
    ///
    /// On joint paths only, as the backward difference of q̇_r,⊥ over the last tick (a
    /// function of positions; no kinematics, N stored values, 3N operations per tick): there
    /// the law is smooth along the path. On Cartesian paths (41)/(42) change from one
    /// interval's circle or line to the next and with the columns of the free-joint rule, and
    /// the difference steps there; on seed 4 of the generated benchmark 11 runs of the
    /// three-joint arm diverged with it. The law's own derivative along the motion (this
    /// tick's frame and J, at the tool a tick on) did not diverge but raised gen-4-0049-0 from
    /// 93 to 115 mm (PVC 85). Off in [`TrackerConfig::paper`].
    pub transversal_rate: bool,
}

/// Controller parameters: the paper's gains, this implementation's extensions, and the
/// sensor supervision.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerConfig<T: Real, const N: usize> {
    /// Which controller.
    pub mode: Mode,
    /// K_p, K_v of (36).
    pub gains: Gains<T, N>,
    /// ξ_sc, ξ_fb of (48)–(49).
    pub path_velocity: PathVelocityGains<T>,
    /// Transversal control (41)–(42).
    pub transversal: TransversalGains<T, N>,
    /// The actuators' torque limits, evaluated each tick for (47).
    pub limits: TorqueLimits<T, N>,
    /// Rules beyond the paper.
    pub extensions: Extensions<T>,
    /// Sensor supervision thresholds.
    pub supervision: SupervisionConfig<T>,
}

impl<T: Real, const N: usize> TrackerConfig<T, N> {
    /// The paper's basic controller (Section 7): ω0 = 8 rad/s, K_v = 2ω0 I, K_p = ω0² I,
    /// ξ_sc = 2, ξ_fb = 10, with K_⊥ = `k_perp` I and torque limits `limits`.
    pub fn paper(mode: Mode, k_perp: T, limits: TorqueLimits<T, N>) -> Self {
        TrackerConfig {
            mode,
            gains: Gains::critically_damped(T::of(8.0)),
            path_velocity: PathVelocityGains {
                xi_sc: T::of(2.0),
                xi_fb: T::of(10.0),
                gamma_min: T::of(0.05),
            },
            transversal: TransversalGains {
                k_perp: JointVector::repeat(k_perp),
                kappa_low: T::of(0.05),
                dls_threshold: T::of(0.05),
                dls_damping: T::of(0.05),
                max_correction_rate: T::of(1.0),
            },
            limits,
            extensions: Extensions {
                sigma: SigmaPolicy {
                    empty_bounds: EmptyBoundsRule::ScaleFeedback,
                    trap_guard: true,
                    forward_only: true,
                    state_scaled_braking: true,
                },
                end_tolerance: T::of(1e-6),
                stop_deceleration: T::of(5.0),
                brake_past_end: false,
                hold_scaled_feedback: false,
                correct_with_free_joints: false,
                disturbance_observer: None,
                observer_in_tracking: false,
                joint_space_transversal: true,
                adaptation: AdaptationConfig::off(),
                lookahead: None,
                replan: None,
                identify_at_start: None,
                start_when_holding_known: false,
                correct_lead: false,
                mid_tick_feedforward: false,
                transversal_rate: false,
            },
            supervision: SupervisionConfig::standard(),
        }
    }

    /// True when every gain and threshold is usable (finite, and positive or non-negative as
    /// each requires).
    pub fn is_valid(&self) -> bool {
        let tg = &self.transversal;
        let nonneg = |v: &JointVector<T, N>| v.iter().all(|x| x.finite() && *x >= T::zero());
        let ok_scalar = |x: T| x.finite() && x >= T::zero();
        let pv = &self.path_velocity;
        let ext = &self.extensions;
        nonneg(&self.gains.kp)
            && nonneg(&self.gains.kv)
            && nonneg(&tg.k_perp)
            && [
                pv.xi_sc,
                pv.xi_fb,
                tg.kappa_low,
                tg.dls_threshold,
                tg.dls_damping,
                tg.max_correction_rate,
                ext.end_tolerance,
            ]
            .into_iter()
            .all(ok_scalar)
            && pv.gamma_min > T::zero()
            && pv.gamma_min <= T::one()
            && self.limits.is_valid()
            && ext.stop_deceleration.finite()
            && ext.stop_deceleration > T::zero()
            && ext.disturbance_observer.is_none_or(|k| k.finite() && k > T::zero())
            && ext.adaptation.is_valid()
            && ext.lookahead.is_none_or(|h| h.finite() && h > T::zero())
            && ext.replan.is_none_or(|r| r.is_valid())
            && ext.identify_at_start.is_none_or(|t| t.finite() && t >= T::zero())
            && self.supervision.is_valid()
    }
}

/// What the tick computed, for logs and plots.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diagnostics<T: Real, const N: usize> {
    /// σ used in this tick (m).
    pub sigma: T,
    /// σ̇ used in this tick (m/s).
    pub sigma_dot: T,
    /// σ̈ chosen (m/s²).
    pub sigma_ddot: T,
    /// Trajectory scaling γ after this tick, capped by the look-ahead (the γ that (49) uses).
    pub gamma: T,
    /// Nominal path velocity ṡ(σ).
    pub s_dot_nominal: T,
    /// Bounds of (47) at this tick.
    pub bounds: AccelerationBounds<T>,
    /// (47) had no admissible σ̈ this tick.
    pub bounds_empty: bool,
    /// Some joint's torque was clipped to its limit.
    pub torque_clipped: bool,
    /// q̇_r,⊥ of (41)/(42) (zero unless PTVC).
    pub transversal: JointVector<T, N>,
    /// Scale λ ∈ [0, 1] applied to the feedback part of the law this tick (1 unless the
    /// bounds were empty or forced the path to speed up; see
    /// [`crate::control::feasible_feedback_scale`]).
    pub feedback_scale: T,
    /// Ticks so far whose (47) bounds were empty.
    pub empty_bound_ticks: u32,
    /// Ticks so far whose feedback was scaled down.
    pub feedback_scaled_ticks: u32,
}

/// The torque to apply this tick.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command<T: Real, const N: usize> {
    /// Joint torques, finite and inside this tick's limits (N m).
    pub torque: JointVector<T, N>,
    /// Progress along the path.
    pub status: Status,
    /// What the law computed.
    pub diagnostics: Diagnostics<T, N>,
}

/// A tick that could not run the law, with the safe command to apply instead: σ is held, the
/// reference stops (σ̇ = 0), and the torque holds the robot (see [`Tracker::tick`]), inside
/// the limits.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickError<T: Real, const N: usize> {
    /// What was wrong.
    pub fault: TickFault,
    /// The command to apply this tick.
    pub safe: Command<T, N>,
}

impl<T: Real, const N: usize> fmt::Display for TickError<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "tick refused: {}; safe command applied", self.fault)
    }
}

impl<T: Real, const N: usize> core::error::Error for TickError<T, N> {}

/// Why a tracker could not be built.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum ConfigError {
    /// The table was planned for another robot model (fingerprints differ).
    RobotMismatch {
        /// Fingerprint of the robot given.
        robot: u32,
        /// Fingerprint in the table.
        table: u32,
    },
    /// A gain or limit is negative, not finite, or otherwise unusable.
    InvalidParameter,
    /// Adaptation was asked for, but the model exposes no parameters
    /// ([`Robot::parameters`]).
    NotAdaptable,
    /// The table's path fixes the tool's orientation ([`TOOL_ORIENTATION`]), but the model
    /// has no tool frame ([`Robot::tool_frame`]).
    NoToolFrame,
    /// Re-planning was asked for, but the tracker has room for fewer rows than the table has.
    ReplanCapacity {
        /// Rows of the table.
        rows: usize,
        /// Rows the tracker can re-plan (its `P`).
        capacity: usize,
    },
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ConfigError::RobotMismatch { robot, table } => {
                write!(f, "table was planned for robot {table:#010x}, this robot is {robot:#010x}")
            }
            ConfigError::InvalidParameter => f.write_str("a gain or limit is negative or not finite"),
            ConfigError::NotAdaptable => {
                f.write_str("adaptation asked for, but the model has no parameters to adapt")
            }
            ConfigError::NoToolFrame => {
                f.write_str("the table's path fixes the tool orientation, but the model has no tool frame")
            }
            ConfigError::ReplanCapacity { rows, capacity } => write!(
                f,
                "re-planning asked for, but the tracker holds {capacity} rows and the table has {rows}"
            ),
        }
    }
}

impl core::error::Error for ConfigError {}

#[cfg(feature = "defmt")]
mod log_formats {
    //! `defmt::Format` for the types a firmware logs (nalgebra's vectors have no derive).
    use super::*;

    impl<T: Real + defmt::Format, const N: usize> defmt::Format for JointState<T, N> {
        fn format(&self, f: defmt::Formatter<'_>) {
            defmt::write!(f, "q={=[?]} qd={=[?]}", self.q.as_slice(), self.qd.as_slice())
        }
    }

    impl<T: Real + defmt::Format, const N: usize> defmt::Format for Diagnostics<T, N> {
        fn format(&self, f: defmt::Formatter<'_>) {
            defmt::write!(
                f,
                "σ={} σ̇={} σ̈={} γ={} ṡ={} bounds={} empty={} clipped={} q̇⊥={=[?]} λ={}",
                self.sigma,
                self.sigma_dot,
                self.sigma_ddot,
                self.gamma,
                self.s_dot_nominal,
                self.bounds,
                self.bounds_empty,
                self.torque_clipped,
                self.transversal.as_slice(),
                self.feedback_scale
            )
        }
    }

    impl<T: Real + defmt::Format, const N: usize> defmt::Format for Command<T, N> {
        fn format(&self, f: defmt::Formatter<'_>) {
            defmt::write!(f, "τ={=[?]} {} {}", self.torque.as_slice(), self.status, self.diagnostics)
        }
    }

    impl<T: Real + defmt::Format, const N: usize> defmt::Format for TickError<T, N> {
        fn format(&self, f: defmt::Formatter<'_>) {
            defmt::write!(f, "refused: {}; safe {}", self.fault, self.safe)
        }
    }
}

/// Rows the look-ahead advances per check (one check per period, [`Tracker::background`]):
/// every second row, two rows a period.
const LOOKAHEAD_STEP: usize = 2;

/// The state of the viability look-ahead ([`Extensions::lookahead`]).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Lookahead<T> {
    /// The row checked next.
    row: usize,
    /// Nominal time from σ to that row (s).
    ahead: T,
    /// √b of the row checked last (for the time of the interval up to the next).
    last_s_dot: T,
    /// The smallest γ_hi of the sweep so far.
    sweep: T,
    /// The largest γ_lo of the sweep so far.
    floor: T,
    /// The smallest γ_k of the last complete sweep: the cap on γ.
    cap: T,
}

impl<T: Real> Lookahead<T> {
    fn new() -> Self {
        Lookahead {
            row: 0,
            ahead: T::zero(),
            last_s_dot: T::zero(),
            sweep: T::one(),
            floor: T::zero(),
            cap: T::one(),
        }
    }
}

/// The hold at the start ([`Extensions::identify_at_start`]).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Start<T> {
    /// The reference has not started yet.
    holding: bool,
    /// Time held (s).
    held: T,
    /// Backward passes the replanner had completed when the estimate became usable.
    passes_when_usable: Option<u32>,
}

/// The tracker: a validated table, the model, the gains and the state (σ, σ̇, γ).
///
/// Its size is fixed by `T`, `N`, `R` and `P`; it never allocates. Cloning it snapshots the
/// state (`clone_from` in place, field by field: no copy of it on the stack).
#[derive(Debug)]
// Laid out in this order (the state the tick touches first, the estimator's kilobyte last): on
// a Cortex-M4F a float load reaches 1 020 bytes from its base register, and the tick's fields
// behind the estimator cost an address computation each (≈ 120 instructions per tick).
#[repr(C)]
pub struct Tracker<'a, T: Real, R: Robot<T, N>, const N: usize, const P: usize = 0> {
    sigma: T,
    sigma_dot: T,
    gamma: T,
    finished: bool,
    /// Where the path must end early (see [`Tracker::set_limits`]).
    stop_at: Option<T>,
    /// σ passed s_f still moving and brakes along the end tangent
    /// ([`Extensions::brake_past_end`]).
    overrun: bool,
    empty_bound_ticks: u32,
    feedback_scaled_ticks: u32,
    /// The joints left out of the next tick's transversal correction, a bit each: those the
    /// last command could not give their share of it ([`Extensions::correct_with_free_joints`]).
    short_joints: u8,
    /// The period of the last tick that sampled the estimator.
    last_dt: T,
    /// The hold at the start of [`Extensions::identify_at_start`].
    start: Start<T>,
    /// The viability look-ahead of [`Extensions::lookahead`].
    lookahead: Lookahead<T>,
    robot: R,
    table: Table<'a, T, N>,
    cursor: Cursor<T, N>,
    config: TrackerConfig<T, N>,
    supervisor: Supervisor<T, N>,
    /// The momentum observer of [`Extensions::disturbance_observer`].
    observer: Option<MomentumObserver<T, N>>,
    /// The parameter estimator of [`Extensions::adaptation`].
    estimator: Option<Estimator<T, N>>,
    /// The re-planned profile of [`Extensions::replan`] (`P` rows).
    replan: Replanner<T, N, P>,
    /// The last tracking tick's feed-forward β1, β2 − feedback and its period, for
    /// [`Extensions::mid_tick_feedforward`]; `None` after any tick that did not run the law.
    feedforward_last: Option<(JointVector<T, N>, JointVector<T, N>, T)>,
    /// PTVC's last q̇_r,⊥ on a joint path and its tick's period, for
    /// [`Extensions::transversal_rate`]; `None` after any tick that did not run the law.
    transversal_last: Option<(JointVector<T, N>, T)>,
}

impl<T: Real, R: Robot<T, N> + Clone, const N: usize, const P: usize> Clone for Tracker<'_, T, R, N, P> {
    fn clone(&self) -> Self {
        Tracker {
            sigma: self.sigma,
            sigma_dot: self.sigma_dot,
            gamma: self.gamma,
            finished: self.finished,
            stop_at: self.stop_at,
            overrun: self.overrun,
            empty_bound_ticks: self.empty_bound_ticks,
            feedback_scaled_ticks: self.feedback_scaled_ticks,
            short_joints: self.short_joints,
            last_dt: self.last_dt,
            start: self.start,
            lookahead: self.lookahead,
            robot: self.robot.clone(),
            table: self.table,
            cursor: self.cursor,
            config: self.config,
            supervisor: self.supervisor,
            observer: self.observer,
            estimator: self.estimator,
            replan: self.replan,
            feedforward_last: self.feedforward_last,
            transversal_last: self.transversal_last,
        }
    }
    fn clone_from(&mut self, source: &Self) {
        // In place: the tracker is kilobytes (the estimator, the re-planned profile), and a
        // firmware's checkpoint must not build a copy of it on the stack.
        self.sigma = source.sigma;
        self.sigma_dot = source.sigma_dot;
        self.gamma = source.gamma;
        self.finished = source.finished;
        self.stop_at = source.stop_at;
        self.overrun = source.overrun;
        self.empty_bound_ticks = source.empty_bound_ticks;
        self.feedback_scaled_ticks = source.feedback_scaled_ticks;
        self.short_joints = source.short_joints;
        self.last_dt = source.last_dt;
        self.start = source.start;
        self.lookahead = source.lookahead;
        self.robot.clone_from(&source.robot);
        self.table = source.table;
        self.cursor = source.cursor;
        self.config = source.config;
        self.supervisor = source.supervisor;
        self.observer = source.observer;
        self.estimator = source.estimator;
        self.replan = source.replan;
        self.feedforward_last = source.feedforward_last;
        self.transversal_last = source.transversal_last;
    }
}

impl<'a, T: Real, R: Robot<T, N>, const N: usize> Tracker<'a, T, R, N> {
    /// Builds a tracker at σ = 0 at rest, refusing a table planned for another robot or
    /// unusable gains. It holds no re-planned profile: with [`Extensions::replan`] set, build
    /// it with [`Tracker::with_replanning`].
    pub fn new(robot: R, table: Table<'a, T, N>, config: TrackerConfig<T, N>) -> Result<Self, ConfigError> {
        Self::with_replanning(robot, table, config)
    }
}

impl<'a, T: Real, R: Robot<T, N>, const N: usize, const P: usize> Tracker<'a, T, R, N, P> {
    /// [`Tracker::new`] with room for a re-planned profile of `P` rows
    /// ([`Extensions::replan`]; `P` ≥ the table's rows, else
    /// [`ConfigError::ReplanCapacity`]): `Tracker::<T, R, N, 1024>::with_replanning(…)`.
    pub fn with_replanning(
        robot: R,
        table: Table<'a, T, N>,
        config: TrackerConfig<T, N>,
    ) -> Result<Self, ConfigError> {
        let mut slot = None;
        Self::build_into(&mut slot, robot, table, config)?;
        slot.ok_or(ConfigError::InvalidParameter)
    }

    /// [`Tracker::with_replanning`] into `slot`, for firmware that keeps the tracker in a
    /// static: the re-planned profile is filled where it stays, not built on the stack and
    /// moved. On an error `slot` is `None`.
    pub fn build_into(
        slot: &mut Option<Self>,
        robot: R,
        table: Table<'a, T, N>,
        config: TrackerConfig<T, N>,
    ) -> Result<(), ConfigError> {
        const { assert!(N > 0) };
        *slot = None;
        if robot.fingerprint() != table.fingerprint() {
            return Err(ConfigError::RobotMismatch {
                robot: robot.fingerprint(),
                table: table.fingerprint(),
            });
        }
        if !config.is_valid() {
            return Err(ConfigError::InvalidParameter);
        }
        let replanning = config.extensions.replan.is_some() && config.mode != Mode::TrajectoryTracking;
        if replanning && table.rows() > P {
            return Err(ConfigError::ReplanCapacity { rows: table.rows(), capacity: P });
        }
        let start = table.row(0).map_or(JointVector::zeros(), |r| r.f);
        if table.header().flags & TOOL_ORIENTATION != 0 && robot.tool_frame(&start).is_none() {
            return Err(ConfigError::NoToolFrame);
        }
        let adaptation = config.extensions.adaptation;
        let estimator = Estimator::new(adaptation, robot.parameters());
        if adaptation.mode != Adaptation::Off && estimator.is_none() {
            return Err(ConfigError::NotAdaptable);
        }
        let tracker = slot.insert(Tracker {
            robot,
            table,
            config,
            sigma: T::zero(),
            sigma_dot: T::zero(),
            gamma: T::one(),
            cursor: Cursor::new(),
            finished: false,
            supervisor: Supervisor::new(config.supervision, start),
            observer: config.extensions.disturbance_observer.map(|k| {
                // Holding the start point to identify the load, the observer watches the
                // momentum the estimator's filter watches, at rest: it runs at that filter's
                // bandwidth λ, so that the model's gravity error is taken up within ≈ 1/λ
                // instead of 1/K_o and the arm sags less while the estimate settles.
                let identifying = estimator.is_some() && config.extensions.identify_at_start.is_some();
                MomentumObserver::new(if identifying {
                    k.larger(config.extensions.adaptation.filter_bandwidth)
                } else {
                    k
                })
            }),
            estimator,
            replan: Replanner::unused(),
            feedforward_last: None,
            transversal_last: None,
            lookahead: Lookahead::new(),
            stop_at: None,
            overrun: false,
            empty_bound_ticks: 0,
            feedback_scaled_ticks: 0,
            short_joints: 0,
            last_dt: T::zero(),
            start: Start {
                holding: config.extensions.identify_at_start.is_some()
                    && config.mode != Mode::TrajectoryTracking,
                held: T::zero(),
                passes_when_usable: None,
            },
        });
        if replanning && !tracker.replan.start_from(&table) {
            *slot = None;
            return Err(ConfigError::ReplanCapacity { rows: table.rows(), capacity: P });
        }
        Ok(())
    }

    /// Path parameter σ (m).
    pub fn sigma(&self) -> T {
        self.sigma
    }
    /// Path velocity σ̇ (m/s).
    pub fn sigma_dot(&self) -> T {
        self.sigma_dot
    }
    /// Trajectory scaling γ.
    pub fn gamma(&self) -> T {
        self.gamma
    }
    /// The table being tracked.
    pub fn table(&self) -> &Table<'a, T, N> {
        &self.table
    }
    /// The model used by the law (with adaptation, the adapted one).
    pub fn robot(&self) -> &R {
        &self.robot
    }
    /// The parameter estimator, when adaptation is on.
    pub fn estimator(&self) -> Option<&Estimator<T, N>> {
        self.estimator.as_ref()
    }
    /// The configuration.
    pub fn config(&self) -> &TrackerConfig<T, N> {
        &self.config
    }
    /// True once σ reached s_f.
    pub fn is_finished(&self) -> bool {
        self.finished
    }
    /// The latched fault, if any (see [`TickFault::latches`]).
    pub fn latched_fault(&self) -> Option<TickFault> {
        self.supervisor.latched()
    }
    /// Clears a latched fault once its cause is fixed: tracking resumes from the held σ at
    /// rest, and the consistency check starts afresh.
    pub fn clear_fault(&mut self) {
        self.supervisor.clear();
    }
    /// New actuator limits from this tick on (a drive derating, a supply change). Refused,
    /// and the old ones kept, unless every lower bound is below its upper bound.
    ///
    /// The rest of the path is then checked statically: at the first row ahead where the new
    /// limits at rest cannot hold gravity, G(f(s_k)) ∉ [τ_min, τ_max], the path is blocked.
    /// The tracker then ends the path early: its nominal speed is capped by
    /// √(2 a_stop (s_stop − σ)) ([`Extensions::stop_deceleration`]) towards the last
    /// holdable row before it, s_stop, where it stops and holds ([`Status::Stopped`]).
    /// Returns the blocked s, if any. O(rows) work: call it when the limits change, not
    /// every tick.
    pub fn set_limits(&mut self, limits: TorqueLimits<T, N>) -> Result<Option<T>, ConfigError> {
        if !limits.is_valid() {
            return Err(ConfigError::InvalidParameter);
        }
        self.config.limits = limits;
        self.replan.invalidate();
        let (lower, upper) = limits.at(&JointVector::zeros());
        let first = self.cursor.locate(&self.table, self.sigma);
        let mut holdable = self.sigma;
        for k in first..self.table.rows() {
            let Some(row) = self.table.row(k) else { break };
            let g = self.robot.gravity(&row.f);
            let fits = (0..N).all(|i| g[i] >= lower[i] && g[i] <= upper[i]);
            if !fits {
                self.stop_at = Some(holdable.larger(self.sigma));
                return Ok(Some(row.s));
            }
            holdable = row.s;
        }
        self.stop_at = None;
        Ok(None)
    }
    /// Where the tracker stops short of s_f, if new limits block the path.
    pub fn stop_point(&self) -> Option<T> {
        self.stop_at
    }

    /// Background work between ticks, in PVC and PTVC along the path: the estimator's fit of
    /// the row its last sample left ([`Extensions::adaptation`]), one row of the look-ahead
    /// ([`Extensions::lookahead`]), and up to `rows` rows of re-planning the rest of the path
    /// ([`Extensions::replan`], [`crate::replan`]). Returns the rows of re-planning done (0
    /// also when the path is finished, a fault latched, or the model and the limits did not
    /// change since the last plan). Each re-planning row costs about one evaluation of the
    /// model's dynamics and one elimination; a row whose speed-dependent limits are linearised
    /// again counts once per elimination ([`crate::replan::MAX_ROW_WORK`] at most). Call it once per control period after the command is out (the
    /// firmware's idle share of the period), with as many rows as the time to the next tick
    /// allows ([`Self::background_while`] stops at a deadline instead). The law never depends
    /// on it for safety: without it the model is not adapted, γ is not capped ahead, and the
    /// nominal stays the last plan's (at first, the table's).
    // Never inlined, as `tick`: its cost is measured on its own (`scripts/tick-instructions`).
    #[inline(never)]
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn background(&mut self, rows: usize) -> usize {
        self.background_while(rows, || true)
    }

    /// [`Self::background`] with a deadline: before each re-planning row it asks `more`
    /// whether there is time for one more (a firmware passes a check of its cycle counter
    /// against the time left in the period and the largest row it has seen). The fit and the
    /// look-ahead, one row each, run first in any case. A row's work is bounded (one model
    /// evaluation and at most [`crate::replan::MAX_ROW_WORK`] eliminations), so the deadline
    /// is kept to within one row. Returns the rows of re-planning done.
    // Never inlined either: the firmware's control interrupt would otherwise carry the
    // re-plan's frame in every period (2.6 KB more stack on the planar arm in f32).
    #[inline(never)]
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn background_while(&mut self, rows: usize, more: impl FnMut() -> bool) -> usize {
        let idle = self.finished || self.supervisor.latched().is_some();
        if idle || self.config.mode == Mode::TrajectoryTracking {
            return 0;
        }
        if let Some(e) = self.estimator.as_mut() {
            // The row the last sample left; once per round of the N joints' rows the
            // estimate moves into the model, as far as it is trusted.
            let fitted = e.fit_pending(&self.robot);
            if fitted && self.start.holding && self.config.extensions.start_when_holding_known {
                // Held at the start point: is its holding torque known yet?
                if let Some(start) = self.table.row(0) {
                    e.note_holding(&self.robot, &start.f);
                }
            }
            if fitted && e.round_complete() {
                self.robot.set_parameters(&e.blended(self.last_dt));
                self.replan.invalidate();
            }
        }
        // One row of the look-ahead.
        self.look_ahead();
        let Some(config) = self.config.extensions.replan else { return 0 };
        // At rest at the start nothing follows the profile yet: the plan may change every row.
        let first = if self.start.holding {
            0
        } else {
            self.cursor.locate(&self.table, self.sigma) + crate::replan::MARGIN
        };
        // With adaptation the plan keeps clear of the model's error as far as the estimator
        // has not yet pinned it down.
        let error =
            self.estimator.as_ref().map(|e| ModelError { estimator: e, trust: e.trust(self.last_dt) });
        self.replan.run(&self.robot, &self.table, &self.config.limits, &config, error, first, rows, more)
    }

    /// The re-planned profile ([`Extensions::replan`]).
    pub fn replanner(&self) -> &Replanner<T, N, P> {
        &self.replan
    }

    /// One control period: measurement in, torque out.
    ///
    /// Bounded work: one cursor step (≤ 4 rows walked, else a bisection of ⌈log₂ rows⌉ steps),
    /// one evaluation of the model's dynamics, kinematics and Jacobian, one N×N inverse, and
    /// O(N³) arithmetic for (47) and the empty-bounds rule. No allocation, no panic. The
    /// returned torque is finite and inside this tick's limits. On bad input an error carries
    /// the safe command: for a refused sample, gravity compensation at the last good position
    /// minus K_v q̇; while a fault is latched, (36) holding the position where it was caught
    /// ([`Status::Faulted`]), after a following error less the disturbance observer's
    /// estimate.
    // Never inlined: it is called once per control period, so inlining gains nothing, and as a
    // function of its own its cost can be measured (`scripts/tick-instructions`).
    #[inline(never)]
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>> {
        let result = self.run_tick(m, dt);
        if let Some(o) = self.observer.as_mut() {
            match &result {
                Ok(c) => o.applied(&c.torque),
                // Holding after a following error, on sound samples (`latched_hold`).
                Err(e) if e.fault == TickFault::FollowingError => o.applied(&e.safe.torque),
                // The sample (or the sensors) are not to be trusted: start afresh.
                Err(_) => o.reset(),
            }
        }
        if let Some(e) = self.estimator.as_mut() {
            match &result {
                Ok(c) => e.applied(&c.torque),
                Err(_) => e.restart(),
            }
        }
        result
    }

    /// The tick of a period whose sample did not arrive, or arrived and failed its integrity
    /// check (a lost or corrupt frame on a sensor link). Always an error,
    /// [`TickFault::MissingSample`], counted as a sensor fault; its command is:
    /// - while no more than [`SupervisionConfig::max_missing_samples`] are missing in a row,
    ///   the law itself at the state dead-reckoned from the last good sample (q + q̇ dt, q̇
    ///   held), so a lost frame at speed does not stop the reference;
    /// - after that, or with a fault latched, the safe command of a refused sample (σ held,
    ///   gravity compensation at the last good position minus K_v q̇, or the latched hold).
    ///
    /// The observer starts afresh either way. The next good sample resumes the law.
    ///
    /// [`SupervisionConfig::max_missing_samples`]: crate::supervision::SupervisionConfig::max_missing_samples
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn sample_missing(&mut self, dt: T) -> TickError<T, N> {
        let good_dt = dt.finite() && dt > T::zero();
        let predicted = if good_dt { self.supervisor.missing_sample(dt) } else { None };
        let missing = self.supervisor.missing_samples();
        if let Some(e) = self.estimator.as_mut() {
            // A dead-reckoned state is no data to learn from.
            e.restart();
        }
        if let Some(state) = predicted {
            // Through `tick` (not its inlined body again: one copy of the law in flash).
            let result = self.tick(&state, dt);
            self.supervisor.set_missing_samples(missing);
            if let Some(o) = self.observer.as_mut() {
                o.reset();
            }
            if let Some(e) = self.estimator.as_mut() {
                e.restart();
            }
            return match result {
                Ok(safe) => TickError { fault: TickFault::MissingSample, safe },
                Err(e) => e,
            };
        }
        if let Some(fault) = self.supervisor.latched() {
            // Hold as the latched fault demands, at the last good state.
            let last = *self.supervisor.last_good();
            let mut e = self.latched_hold(fault, &last, T::zero());
            e.fault = TickFault::MissingSample;
            if let Some(o) = self.observer.as_mut() {
                o.reset();
            }
            return e;
        }
        if let Some(o) = self.observer.as_mut() {
            o.reset();
        }
        self.refuse(TickFault::MissingSample, None)
    }

    /// The estimate of the torque the model misses at this measurement (zero without the
    /// observer); see [`crate::observer`].
    fn model_error(
        &mut self,
        m: &Measurement<T, N>,
        mass: &crate::robot::JointMatrix<T, N>,
        dt: T,
    ) -> JointVector<T, N> {
        // The correction applies while holding the end point (in every mode: the hold is not
        // part of what the modes compare), while holding the start point to identify the load
        // (it is reset when the reference starts), and, if configured, along the path in PVC
        // and PTVC. The estimate runs only where it is applied: from the end of the path it
        // converges within ≈ 3/K_o, well inside the settling time, and the tick pays for it
        // only there.
        let along =
            self.config.extensions.observer_in_tracking && self.config.mode != Mode::TrajectoryTracking;
        match self.observer.as_mut() {
            Some(o) if self.finished || self.start.holding || along => {
                o.update(&self.robot, &m.q, &m.qd, mass, dt)
            }
            _ => JointVector::zeros(),
        }
    }

    /// One row of the viability look-ahead ([`Extensions::lookahead`]); the cap on γ it
    /// keeps is `self.lookahead.cap` (1 when off).
    fn look_ahead(&mut self) {
        let Some(horizon) = self.config.extensions.lookahead else { return };
        let here = self.cursor.locate(&self.table, self.sigma);
        let la = &mut self.lookahead;
        if la.row <= here {
            // σ passed the sweep (or it starts): restart it at the next row.
            *la = Lookahead { row: here + 1, ahead: T::zero(), last_s_dot: self.sigma_dot, ..*la };
        }
        let Some(mut row) = self.table.row(la.row) else { return };
        // With re-planning, the rows the plan under way is rewriting hold no profile: they
        // are skipped (the new plan fits the model there by construction).
        let covered = match self.replan.interval(&self.table, la.row) {
            Some((_, b, a)) => {
                (row.b, row.a) = (b, a);
                true
            }
            None => !self.replan.in_use(),
        };
        let range = if covered {
            row_gamma(&self.robot, &self.config.limits, &row, la.cap.smaller(self.gamma))
        } else {
            None
        };
        let la = &mut self.lookahead;
        // A row that no scaling passes, or only one below γ_min, is left to (47) and (48):
        // capping γ for it would stop the path.
        if let Some((lo, hi)) = range.filter(|&(_, hi)| hi >= self.config.path_velocity.gamma_min) {
            la.sweep = la.sweep.smaller(hi);
            la.floor = la.floor.larger(lo);
        }
        // Nominal time of the interval up to this row: 2 Δs / (ṡ_k−1 + ṡ_k).
        let s_dot = row.b.larger(T::zero()).square_root();
        let ds = row.s - self.table.s(la.row.saturating_sub(LOOKAHEAD_STEP)).unwrap_or(row.s);
        let v = la.last_s_dot + s_dot;
        la.ahead += if v > T::zero() { T::of(2.0) * ds / v } else { horizon };
        la.last_s_dot = s_dot;
        if la.ahead >= horizon || la.row + LOOKAHEAD_STEP >= self.table.rows() {
            // One scaling for the whole horizon, if there is one: where a row ahead needs
            // more speed (γ_lo) than another allows (γ_hi), no uniform scaling passes them
            // both, and capping γ would only take the speed the first one needs.
            la.cap = if la.floor <= la.sweep { la.sweep } else { T::one() };
            *la = Lookahead {
                row: here + 1,
                ahead: T::zero(),
                last_s_dot: self.sigma_dot,
                sweep: T::one(),
                floor: T::zero(),
                ..*la
            };
        } else {
            la.row += LOOKAHEAD_STEP;
        }
    }

    /// One sample into the parameter estimator (PVC and PTVC along the path); its fit and
    /// the estimate's way into the model run between ticks ([`Tracker::background`]).
    fn adapt(&mut self, m: &Measurement<T, N>, range: &JointVector<T, N>, dt: T) {
        if self.config.mode == Mode::TrajectoryTracking {
            return;
        }
        if let Some(e) = self.estimator.as_mut() {
            e.update(&self.robot, &m.q, &m.qd, dt, range);
            self.last_dt = dt;
        }
    }

    // Inlined into `tick`, so that its result is written in place, not copied out.
    #[inline(always)]
    fn run_tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>> {
        // Taken here, so that every tick that returns before the law leaves it unset.
        let feedforward_last = self.feedforward_last.take();
        let transversal_last = self.transversal_last.take();
        let finite = m.q.iter().chain(m.qd.iter()).all(|x| x.finite());
        if !finite {
            return Err(self.refuse(TickFault::NonFiniteMeasurement, Some(&m.qd)));
        }
        if !(dt.finite() && dt > T::zero()) {
            return Err(self.refuse(TickFault::BadTimeStep, Some(&m.qd)));
        }
        if let Some(fault) = self.supervisor.latched() {
            return Err(self.latched_hold(fault, m, dt));
        }
        match self.supervisor.admit(m, dt) {
            Ok(()) => {}
            Err(TickFault::InconsistentSensors) => {
                return Err(self.latched_hold(TickFault::InconsistentSensors, m, T::zero()))
            }
            Err(fault) => return Err(self.refuse(fault, Some(&m.qd))),
        }
        let (lower, upper) = self.config.limits.at(&m.qd);
        if self.finished {
            let end = self.stop_at.unwrap_or(self.table.path_length());
            return Ok(self.hold(m, end, &lower, &upper, dt));
        }
        self.adapt(m, &(upper - lower), dt);
        if self.start.holding && !self.ready_to_start(dt) {
            return Ok(self.hold(m, T::zero(), &lower, &upper, dt));
        }
        // The parts of the configuration the law reads (not the whole of it: a copy per tick).
        let (mode, gains, pv, sigma_policy) =
            (self.config.mode, self.config.gains, self.config.path_velocity, self.config.extensions.sigma);
        let s_f = self.table.path_length();
        let sampled = if self.overrun {
            self.cursor.sample(&self.table, s_f).map(|end| past_end(end, self.sigma - s_f))
        } else {
            self.cursor.sample(&self.table, self.sigma)
        };
        let Some(mut path) = sampled else {
            return Err(self.refuse(TickFault::TableUnreadable, Some(&m.qd)));
        };
        if self.supervisor.check_following(m, &path.f).is_err() {
            if let Some(o) = self.observer.as_mut() {
                // It holds from here on what the model misses at the point caught.
                o.reset();
            }
            return Err(self.latched_hold(TickFault::FollowingError, m, T::zero()));
        }
        let replanned =
            if self.overrun { None } else { self.replan.nominal(&self.table, path.interval, self.sigma) };
        if let Some((s_dot, s_ddot)) = replanned {
            // The re-planned nominal where it covers σ (else the table's).
            path.s_dot = s_dot;
            path.s_ddot = s_ddot;
        }
        if let Some(stop) = self.stop_at {
            // Ending early: the nominal brakes at a_stop to rest at the stop point.
            let a_stop = self.config.extensions.stop_deceleration;
            let cap = (T::of(2.0) * a_stop * (stop - self.sigma).larger(T::zero())).square_root();
            if cap < path.s_dot {
                path.s_dot = cap;
                path.s_ddot = -a_stop;
            }
        }
        // References (43)–(45), with the transversal term (41)/(42) in PTVC.
        let point = PathPoint { f: path.f, df: path.df, ddf: path.ddf };
        let (model, transversal, ahead) = self.model_and_transversal(m, Some(&path), PathEnd::Inside);
        let mut law = parametrise(&model, m, &point, self.sigma_dot, &transversal, &gains);
        if self.config.extensions.mid_tick_feedforward {
            let feedforward = law.beta2 - law.feedback;
            self.feedforward_last = Some((law.beta1, feedforward, dt));
            if let Some((beta1, last, dt_last)) = feedforward_last {
                let w = dt / (T::of(2.0) * dt_last);
                law.beta1 += (law.beta1 - beta1) * w;
                law.beta2 += (feedforward - last) * w;
            }
        }
        if mode == Mode::Ptvc && self.config.extensions.transversal_rate && self.joint_space_law() {
            // q̈_r gains q̇_r,⊥'s change over the last tick; it is feedback (shrunk with the rest).
            self.transversal_last = Some((transversal, dt));
            if let Some((last, dt_last)) = transversal_last {
                let rate = model.mass * ((transversal - last) / dt_last);
                law.beta2 += rate;
                law.feedback += rate;
            }
        }
        // τ = (36) − r̂: the torque the model misses enters the law and (47) alike.
        law.beta2 -= self.model_error(m, &model.mass, dt);

        // σ̈ from (47)–(50).
        let bounds = acceleration_bounds(&law, &lower, &upper);
        let full_feedback = law.feedback;
        let mut choice = match mode {
            Mode::TrajectoryTracking => PathAcceleration {
                sigma_ddot: path.s_ddot,
                saturated: false,
                feedback_scale: T::one(),
                bounds_empty: false,
                feedback_rule: false,
            },
            Mode::Ptvc | Mode::Pvc => {
                let gamma = self.gamma.smaller(self.lookahead.cap);
                let u_r = if self.overrun {
                    // Past the end: brake as hard as (47) allows, at most to rest in one tick.
                    -self.sigma_dot / dt
                } else {
                    let (s_dot, s_ddot, sigma_dot) = (path.s_dot, path.s_ddot, self.sigma_dot);
                    if sigma_policy.state_scaled_braking {
                        desired_acceleration(gamma, s_dot, s_ddot, sigma_dot, pv.xi_fb)
                    } else {
                        desired_acceleration_below_nominal(gamma, s_dot, s_ddot, sigma_dot, pv.xi_fb)
                    }
                };
                // Past the end u_r asks for more braking than (47) allows, on purpose: (50)
                // saturates it there, and the trap guard (which would follow u_r and clip the
                // torque) stays out of it.
                let pace = if self.overrun || self.sigma_dot <= gamma * path.s_dot {
                    Pace::Within
                } else {
                    let guard = paper_acceleration(gamma, path.s_dot, path.s_ddot, self.sigma_dot, pv.xi_fb);
                    if self.sigma_dot <= self.gamma * path.s_dot {
                        Pace::AboveForecast(guard)
                    } else {
                        Pace::AboveScaled(guard)
                    }
                };
                path_acceleration(&mut law, &bounds, u_r, pace, &lower, &upper, &sigma_policy)
            }
        };
        if choice.bounds_empty {
            self.empty_bound_ticks = self.empty_bound_ticks.saturating_add(1);
        }
        if choice.feedback_rule {
            self.feedback_scaled_ticks = self.feedback_scaled_ticks.saturating_add(1);
        }
        if sigma_policy.forward_only {
            choice.sigma_ddot = choice.sigma_ddot.larger(-self.sigma_dot / dt);
        }
        let mut tau = law.torque(choice.sigma_ddot);
        if ahead > T::zero() {
            // The lead rule: q̇_r (44) gains λ·q̇_lead, which (36) turns into λ·M̂ K_v q̇_lead, with
            // λ the largest share the limits leave after the rest of the law (outside (47)).
            let lead = model.mass
                * lead_velocity(&path.df, ahead, &self.config.transversal).component_mul(&gains.kv);
            tau += lead * headroom_share(&tau, &lead, &lower, &upper);
        }
        let (torque, torque_clipped) = clip(&tau, &lower, &upper);
        if self.free_joint_law() {
            // The law's torque with its whole feedback, before any shrinking or clipping.
            let full = law.torque(choice.sigma_ddot) - law.feedback + full_feedback;
            self.note_short_joints(&full, &model.mass, &transversal, &lower, &upper);
        }

        // γ (48), then σ̇, σ over the tick (σ̈ held, σ̇ ≥ 0).
        let gamma_rate = scaling_rate(self.gamma, path.s_dot, self.sigma_dot, choice.saturated, pv.xi_sc);
        self.gamma = (self.gamma + gamma_rate * dt).larger(pv.gamma_min).smaller(T::one());
        let diagnostics = Diagnostics {
            sigma: self.sigma,
            sigma_dot: self.sigma_dot,
            sigma_ddot: choice.sigma_ddot,
            gamma: self.gamma.smaller(self.lookahead.cap),
            s_dot_nominal: path.s_dot,
            bounds,
            bounds_empty: choice.bounds_empty,
            torque_clipped,
            transversal,
            feedback_scale: choice.feedback_scale,
            empty_bound_ticks: self.empty_bound_ticks,
            feedback_scaled_ticks: self.feedback_scaled_ticks,
        };
        let status = self.advance(choice.sigma_ddot, dt);
        Ok(Command { torque, status, diagnostics })
    }

    /// The model's dynamics at the measurement and, in PTVC with a path sample, the transversal
    /// reference q̇_r,⊥: (41)/(42) through the Jacobian, or the joint-space law on a joint path
    /// (which needs no kinematics); zero otherwise. Third, inside the path with
    /// [`Extensions::correct_lead`], how far (in s) the arm is ahead of f(σ) (else 0).
    fn model_and_transversal(
        &self,
        m: &Measurement<T, N>,
        path: Option<&PathSample<T, N>>,
        at: PathEnd,
    ) -> (crate::robot::Dynamics<T, N>, JointVector<T, N>, T) {
        let gains = &self.config.transversal;
        let lead = at == PathEnd::Inside && self.config.extensions.correct_lead;
        let ahead = |x: &nalgebra::Vector3<T>, p: &PathSample<T, N>| {
            if lead {
                lead_along(x, &p.frame, &p.anchor, p.offset)
            } else {
                T::zero()
            }
        };
        match path {
            Some(p) if self.config.mode == Mode::Ptvc && self.joint_space_law() => {
                let point = PathPoint { f: p.f, df: p.df, ddf: p.ddf };
                let ahead = if lead { joint_lead_along(&m.q, &point) } else { T::zero() };
                (self.robot.dynamics(&m.q, &m.qd), joint_transversal_velocity(&m.q, &point, at, gains), ahead)
            }
            Some(p) if self.config.mode == Mode::Ptvc && self.orientation_law() => {
                // A 6D path (Section 8.4): the reference orientation is the tool's at f(σ).
                // `build_into` refused models without a tool frame, so the fallback is never
                // taken; it keeps the tick panic-free.
                match (self.robot.dynamics_and_tool_frame(&m.q, &m.qd), self.robot.tool_orientation(&p.f)) {
                    (Some((model, mut tool)), Some(reference)) => {
                        let target = self.transversal_target(p);
                        let held = self.held_end(p, at);
                        if self.short_joints != 0 {
                            tool.jacobian = without_joints(&tool.jacobian, self.short_joints);
                        }
                        let qd = pose_transversal_velocity(&tool, &reference, &target, held.as_ref(), gains);
                        (model, qd, ahead(&tool.position, p))
                    }
                    _ => (self.robot.dynamics(&m.q, &m.qd), JointVector::zeros(), T::zero()),
                }
            }
            Some(p) if self.config.mode == Mode::Ptvc => {
                let (model, x, jac) = self.robot.dynamics_and_kinematics(&m.q, &m.qd);
                let jac = if self.short_joints == 0 { jac } else { without_joints(&jac, self.short_joints) };
                let held = self.held_end(p, at);
                let qd = transversal_velocity(&x, &jac, &self.transversal_target(p), held.as_ref(), gains);
                (model, qd, ahead(&x, p))
            }
            _ => (self.robot.dynamics(&m.q, &m.qd), JointVector::zeros(), T::zero()),
        }
    }

    /// The table's path fixes the tool's orientation ([`TOOL_ORIENTATION`]); PTVC steers the
    /// orientation back too.
    fn orientation_law(&self) -> bool {
        self.table.header().flags & TOOL_ORIENTATION != 0
    }

    /// PTVC's transversal law works in joint space (see [`Extensions::joint_space_transversal`]).
    fn joint_space_law(&self) -> bool {
        self.config.extensions.joint_space_transversal && self.table.header().flags & JOINT_SPACE_PATH != 0
    }

    /// The held end of a Cartesian path for (41)/(42) ([`HeldEnd`]), `None` along the path;
    /// one more FK, in the holds only.
    fn held_end(&self, path: &PathSample<T, N>, at: PathEnd) -> Option<HeldEnd<T>> {
        (at != PathEnd::Inside).then(|| HeldEnd {
            point: self.robot.tool_position(&path.f),
            tangent: path.frame.tangent,
            at,
        })
    }

    /// What (41)/(42) steers toward on the interval of `path`: decided once, from κ.
    fn transversal_target(&self, path: &PathSample<T, N>) -> TransversalTarget<T> {
        let kappa_low = self.config.transversal.kappa_low;
        TransversalTarget::of(&path.frame, &path.anchor, kappa_low, || self.robot.tool_position(&path.f))
    }

    fn advance(&mut self, sigma_ddot: T, dt: T) -> Status {
        let half = T::of(0.5);
        let next_dot = (self.sigma_dot + sigma_ddot * dt).larger(T::zero());
        let next = self.sigma + half * (self.sigma_dot + next_dot) * dt;
        let s_f = self.table.path_length();
        if next >= s_f - self.config.extensions.end_tolerance {
            // Braking past the end (PVC and PTVC) while (47) lets σ̈ brake at all; else, or
            // once at rest, the end.
            let braking = self.config.mode != Mode::TrajectoryTracking;
            let brakes_enough = !self.overrun || sigma_ddot < T::zero();
            if self.config.extensions.brake_past_end && braking && brakes_enough && next_dot > T::zero() {
                self.overrun = true;
                self.sigma = next.larger(s_f);
                self.sigma_dot = next_dot;
                return Status::Tracking;
            }
            self.overrun = false;
            self.sigma = s_f;
            self.sigma_dot = T::zero();
            self.finished = true;
            return Status::Finished;
        }
        if let Some(stop) = self.stop_at {
            // An early end is an emergency stop: within 1 mm counts.
            if next >= stop - T::of(1e-3).larger(self.config.extensions.end_tolerance) {
                self.sigma = stop;
                self.sigma_dot = T::zero();
                self.finished = true;
                return Status::Stopped;
            }
        }
        self.sigma = next.larger(T::zero());
        self.sigma_dot = next_dot;
        if self.config.mode == Mode::TrajectoryTracking {
            // The planned time law exactly: ṡ = √b(σ) with b linear per interval (35); the
            // step above only moves σ. (At σ = 0, b = 0 and the step starts the motion.)
            if let Some(p) = self.cursor.sample(&self.table, self.sigma) {
                if p.s_dot > T::zero() {
                    self.sigma_dot = p.s_dot;
                }
            }
        }
        Status::Tracking
    }

    /// Whether the hold at the start ([`Extensions::identify_at_start`]) is over, or else one
    /// more period `dt` of it: the estimate is usable ([`Estimator::usable`]: the filter
    /// settled, or the holding torque known) and, with re-planning, a plan begun
    /// then has its forward pass under way (the one under way when it became usable, with an
    /// older estimate, is abandoned); or the longest hold has passed. The forward pass covers the
    /// rows from the start on, `rows_per_period` rows' work a period and at most four a row,
    /// ahead of a reference leaving rest; were σ to reach a row it has not, the tracker would
    /// follow the table's nominal there, as it does wherever a plan is under way.
    fn ready_to_start(&mut self, dt: T) -> bool {
        let longest = self.config.extensions.identify_at_start.unwrap_or(T::zero());
        let ready = match self.estimator.as_ref() {
            None => true,
            Some(_) if self.start.held >= longest => true,
            Some(e) if !e.usable(dt) => false,
            Some(_) if !self.replan.in_use() => true,
            Some(_) => {
                let passes = self.replan.backward_passes();
                let usable_at = match self.start.passes_when_usable {
                    Some(n) => n,
                    None => {
                        // The plan under way uses an older estimate: start one with this.
                        self.replan.restart();
                        *self.start.passes_when_usable.insert(passes)
                    }
                };
                passes > usable_at
            }
        };
        self.start.holding = !ready;
        if !ready {
            self.start.held += dt;
        } else if let Some(k) = self.config.extensions.disturbance_observer {
            // Its estimate is of the start point's hold; it next runs at the end, at K_o.
            self.observer = Some(MomentumObserver::new(k));
        }
        ready
    }

    /// Computed torque (36) to f(s_hold) with q̇_r = q̈_r = 0: after the end (the end or the
    /// stop point), and at the start while the load is identified
    /// ([`Extensions::identify_at_start`], s_hold = 0).
    fn hold(
        &mut self,
        m: &Measurement<T, N>,
        s_hold: T,
        lower: &JointVector<T, N>,
        upper: &JointVector<T, N>,
        dt: T,
    ) -> Command<T, N> {
        let end = self.cursor.sample(&self.table, s_hold);
        let q_end = end.map_or(m.q, |p| p.f);
        // PTVC keeps steering back to the path while it holds an end of it; the path lies on
        // one side of that point only. (An early stop point lies inside the path.)
        let at = match (self.finished, self.stop_at) {
            (false, _) => PathEnd::Start,
            (true, None) => PathEnd::End,
            (true, Some(_)) => PathEnd::Inside,
        };
        let (model, qd_r, _) = self.model_and_transversal(m, end.as_ref(), at);
        let reference = Reference { q: q_end, qd: qd_r, qdd: JointVector::zeros() };
        let correction = self.model_error(m, &model.mass, dt);
        let tau = computed_torque(&model, m, &reference, &self.config.gains) - correction;
        if self.free_joint_law() {
            self.note_short_joints(&tau, &model.mass, &qd_r, lower, upper);
        }
        let tau = if self.config.extensions.hold_scaled_feedback {
            // (36) with q̈_r = 0 is the holding torque Ĉq̇ + Ĝ (less the observer's estimate)
            // plus M̂ times the PD part, which carries the transversal term.
            let held = model.bias - correction;
            scale_feedback_into(&held, &(tau - held), lower, upper).0
        } else {
            tau
        };
        let (torque, torque_clipped) = clip(&tau, lower, upper);
        let status = match (self.finished, self.stop_at) {
            (false, _) => Status::Starting,
            (true, Some(_)) => Status::Stopped,
            (true, None) => Status::Holding,
        };
        Command { torque, status, diagnostics: self.idle_diagnostics(torque_clipped) }
    }

    /// PTVC with [`Extensions::correct_with_free_joints`] on a path whose correction goes
    /// through J (not the joint-space law); `short_joints` stays 0 otherwise.
    fn free_joint_law(&self) -> bool {
        self.config.extensions.correct_with_free_joints
            && self.config.mode == Mode::Ptvc
            && !self.joint_space_law()
    }

    /// Which joints the next tick's transversal correction leaves out
    /// ([`Extensions::correct_with_free_joints`]): from the law's torque `full` (its whole
    /// feedback, before any shrinking or clipping) and its transversal part M̂ K_v q̇_r,⊥, those
    /// already at or beyond a limit without the transversal part, which pushes them further
    /// out ([`joints_short_of_feedback`]). That holds whatever the correction asks of the
    /// other joints, so leaving a joint out does not bring it back in the next tick.
    fn note_short_joints(
        &mut self,
        full: &JointVector<T, N>,
        mass: &nalgebra::SMatrix<T, N, N>,
        transversal: &JointVector<T, N>,
        lower: &JointVector<T, N>,
        upper: &JointVector<T, N>,
    ) {
        // Only a joint whose whole torque is at or beyond a limit can be short (the part pushes
        // out, so without it the torque is further in): most ticks end here.
        self.short_joints = if any_at_a_limit(full, lower, upper) {
            let steer = mass * self.config.gains.kv.component_mul(transversal);
            joints_short_of_feedback(&(full - steer), &steer, lower, upper)
        } else {
            0
        };
    }

    fn idle_diagnostics(&self, torque_clipped: bool) -> Diagnostics<T, N> {
        Diagnostics {
            sigma: self.sigma,
            sigma_dot: self.sigma_dot,
            sigma_ddot: T::zero(),
            gamma: self.gamma,
            s_dot_nominal: T::zero(),
            bounds: AccelerationBounds {
                lower: T::zero(),
                upper: T::zero(),
                lower_joint: None,
                upper_joint: None,
            },
            bounds_empty: false,
            torque_clipped,
            transversal: JointVector::zeros(),
            feedback_scale: T::one(),
            empty_bound_ticks: self.empty_bound_ticks,
            feedback_scaled_ticks: self.feedback_scaled_ticks,
        }
    }

    /// The status of a command that is not the law's: holding after the end, faulted while
    /// latched, else still tracking (σ held for this tick).
    fn idle_status(&self) -> Status {
        if self.supervisor.latched().is_some() {
            Status::Faulted
        } else if self.finished {
            Status::Holding
        } else {
            Status::Tracking
        }
    }

    /// The safe command on bad input: hold σ, stop the reference, gravity compensation at the
    /// last good position with velocity damping K_v of the velocity `measured` (as far as it
    /// can be used, [`Supervisor::damping_velocity`]; the last good one without a sample),
    /// clipped to the limits.
    fn refuse(&mut self, fault: TickFault, measured: Option<&JointVector<T, N>>) -> TickError<T, N> {
        let qd = match measured {
            Some(qd) => self.supervisor.damping_velocity(qd),
            None => self.supervisor.last_good().qd,
        };
        self.safe_command(fault, &qd)
    }

    /// The refusal while a fault is latched: the computed-torque law (36) holds the position
    /// where the fault was caught, at the supervisor's state estimate, so the arm brakes and
    /// stays; after a following error (the samples sound) less the disturbance observer's
    /// estimate, which [`Tracker::tick`] keeps running on the held torque. Without a usable
    /// q̇, the plain safe command.
    fn latched_hold(&mut self, fault: TickFault, m: &Measurement<T, N>, dt: T) -> TickError<T, N> {
        let Some((state, hold_q)) = self.supervisor.hold_estimate(m, dt) else {
            let qd = self.supervisor.damping_velocity(&m.qd);
            return self.safe_command(fault, &qd);
        };
        self.sigma_dot = T::zero();
        let model = self.robot.dynamics(&state.q, &state.qd);
        let reference = Reference { q: hold_q, qd: JointVector::zeros(), qdd: JointVector::zeros() };
        let mut tau = computed_torque(&model, &state, &reference, &self.config.gains);
        if fault == TickFault::FollowingError {
            // The sensors are sound (the fault is the motion's): the observer's estimate of
            // the torque the model misses is the integral action of the hold, as at the end
            // point. Without it an arm heavier than the model sags by ≈ ΔG/(M̂ K_p) from the
            // point caught: 0.75 rad on an SO-ARM101 1.5× heavier than its URDF, K_p = 64.
            if let Some(o) = self.observer.as_mut() {
                tau -= o.update(&self.robot, &state.q, &state.qd, &model.mass, dt);
            }
        }
        let (lower, upper) = self.config.limits.at(&state.qd);
        let (torque, torque_clipped) = clip(&tau, &lower, &upper);
        let safe = Command {
            torque,
            status: self.idle_status(),
            diagnostics: self.idle_diagnostics(torque_clipped),
        };
        TickError { fault, safe }
    }

    /// The safe command: σ held with σ̇ = 0, gravity compensation at the last good position
    /// and the deceleration −K_v q̇ through the model's inertia, G − M K_v q̇ (the velocity term
    /// of (36) alone), clipped into the limits. Through M, as in (36), the damping is the
    /// loop's own on every joint: K_v as a torque per rad/s would be 10³ times what a light
    /// wrist joint can take in a tick and chatter between its limits.
    fn safe_command(&mut self, fault: TickFault, qd: &JointVector<T, N>) -> TickError<T, N> {
        self.sigma_dot = T::zero();
        let at_rest = self.robot.dynamics(&self.supervisor.last_good().q, &JointVector::zeros());
        let tau = at_rest.bias - at_rest.mass * self.config.gains.kv.component_mul(qd);
        let (lower, upper) = self.config.limits.at(qd);
        let (torque, torque_clipped) = clip(&tau, &lower, &upper);
        let safe = Command {
            torque,
            status: self.idle_status(),
            diagnostics: self.idle_diagnostics(torque_clipped),
        };
        TickError { fault, safe }
    }
}

/// Clips τ into [lower, upper] per joint with `max`/`min` (NaN-free for finite bounds); also
/// replaces a non-finite τ_i by 0 clipped. Returns whether anything changed.
/// The range [γ_lo, γ_hi] ⊂ [0, 1] of scalings for which row `row`'s nominal, scaled by γ
/// (ṡ → γṡ, s̈ → γ²s̈), fits the torque limits on the model `robot`: τ = γ² A + G(f) with
/// A = M(f)(f′ s̈ + f″ ṡ²) + C(f, f′ṡ) f′ṡ, the limits taken at the joint speed f′ṡ γ_guess.
/// γ_lo > 0 where the row cannot be held at low speed; `None` when no γ fits.
fn row_gamma<T: Real, R: Robot<T, N>, const N: usize>(
    robot: &R,
    limits: &TorqueLimits<T, N>,
    row: &crate::table::Row<T, N>,
    gamma_guess: T,
) -> Option<(T, T)> {
    let b = row.b.larger(T::zero());
    let qd = row.df * b.square_root();
    let d = robot.dynamics(&row.f, &qd);
    let g = robot.gravity(&row.f);
    let a = d.mass * (row.df * row.a + row.ddf * b) + d.bias - g;
    let (lower, upper) = limits.at(&(qd * gamma_guess));
    // γ² ∈ [lo, hi] per joint from lower ≤ γ² a_i + g_i ≤ upper.
    let (mut lo, mut hi) = (T::zero(), T::one());
    for i in 0..N {
        let (from, to) = (lower[i] - g[i], upper[i] - g[i]);
        if a[i] > T::zero() {
            hi = hi.smaller(to / a[i]);
            lo = lo.larger(from / a[i]);
        } else if a[i] < T::zero() {
            hi = hi.smaller(from / a[i]);
            lo = lo.larger(to / a[i]);
        } else if !(from <= T::zero() && to >= T::zero()) {
            return None; // G alone is outside the limits and no motion changes it.
        }
    }
    (hi >= lo && hi > T::zero()).then(|| (lo.square_root(), hi.square_root()))
}

fn clip<T: Real, const N: usize>(
    tau: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> (JointVector<T, N>, bool) {
    let mut clipped = false;
    let out = JointVector::from_fn(|i, _| {
        let t = if tau[i].finite() { tau[i] } else { T::zero() };
        let c = t.larger(lower[i]).smaller(upper[i]);
        clipped |= c != tau[i];
        c
    });
    (out, clipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::NaturalFrame;
    use crate::robot::Planar2;
    use crate::table::{table_bytes, write_table, Row};
    use nalgebra::{Vector2, Vector3};
    use proptest::prelude::*;
    use std::vec::Vec;

    /// Joint 1 sweeps 0.4 rad with q2 = 1.2, triangular speed profile, 41 rows, in T.
    #[test]
    fn a_stuck_encoder_is_caught_latched_and_braked() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        // Joint 0 turns at 1 rad/s, its encoder honest for 50 ticks, then stuck.
        let dt = 1e-3;
        let at = |k: usize, stuck: bool| {
            let reading = if stuck { 0.3 + 50.0 * dt } else { 0.3 + k as f64 * dt };
            Measurement { q: Vector2::new(reading, 1.2), qd: Vector2::new(1.0, 0.0) }
        };
        for k in 0..50 {
            tracker.tick(&at(k, false), dt).unwrap();
        }
        let mut caught = None;
        for k in 50..70 {
            if let Err(e) = tracker.tick(&at(k, true), dt) {
                caught = Some((k, e));
                break;
            }
        }
        let (k, e) = caught.expect("the stuck encoder is caught");
        assert!(k <= 56, "caught {} ticks after it stuck", k - 50);
        assert_eq!(e.fault, TickFault::InconsistentSensors);
        assert_eq!(tracker.latched_fault(), Some(TickFault::InconsistentSensors));
        // Latched: even a consistent sample is refused. The hold brakes joint 0, which the
        // live q̇ says still turns forward: less torque than gravity needs at rest there.
        let still = Measurement { q: Vector2::new(0.35, 1.2), qd: Vector2::new(0.5, 0.0) };
        let e = tracker.tick(&still, dt).unwrap_err();
        assert_eq!(e.fault, TickFault::InconsistentSensors);
        assert_eq!(e.safe.status, Status::Faulted, "a latched hold is not tracking");
        let last_good = at(49, false);
        assert!(e.safe.torque.iter().all(|t| t.is_finite() && t.abs() <= 40.0));
        assert!(e.safe.torque[0] < robot.gravity(&last_good.q)[0] - 1.0, "brakes: {}", e.safe.torque);
        assert_eq!(tracker.sigma_dot(), 0.0);
        tracker.clear_fault();
        let resting = Measurement { q: Vector2::new(0.35, 1.2), qd: Vector2::zeros() };
        assert!(tracker.tick(&resting, dt).is_ok(), "tracking resumes once cleared");
    }

    #[test]
    fn encoder_noise_does_not_trip_the_consistency_check() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut cfg = TrackerConfig::paper(Mode::Pvc, 10.0, TorqueLimits::symmetric(40.0));
        // The measured motion is not the path's: only the consistency check is under test.
        cfg.supervision.max_following_error = None;
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        // A joint swinging at up to 2 rad/s and 40 rad/s², read with Gaussian noise of
        // σ = 1e-4 rad on q and 1e-2 rad/s on q̇ (Box–Muller over a fixed LCG).
        let mut state = 12345u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 1.0) / (1u64 << 53) as f64
        };
        let mut normal =
            move || (-2.0 * uniform().ln()).sqrt() * (2.0 * core::f64::consts::PI * uniform()).cos();
        let dt = 1e-3;
        for k in 0..10_000 {
            let t = k as f64 * dt;
            let q = Vector2::new(0.3 + 0.05 * (20.0 * t).sin() + 1e-4 * normal(), 1.2 + 1e-4 * normal());
            let qd = Vector2::new((20.0 * t).cos() + 1e-2 * normal(), 1e-2 * normal());
            let r = tracker.tick(&Measurement { q, qd }, dt);
            assert!(r.is_ok() || tracker.latched_fault().is_none(), "tripped at tick {k}");
        }
        assert_eq!(tracker.latched_fault(), None);
    }

    #[test]
    fn limits_change_at_run_time() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let m = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
        tracker.tick(&m, 1e-3).unwrap();
        tracker.set_limits(TorqueLimits::symmetric(5.0)).unwrap();
        for _ in 0..50 {
            let cmd = tracker.tick(&m, 1e-3).unwrap();
            assert!(cmd.torque.amax() <= 5.0, "inside the new limits: {}", cmd.torque);
        }
        let bad = TorqueLimits::Constant { lower: Vector2::repeat(1.0), upper: Vector2::repeat(-1.0) };
        assert_eq!(tracker.set_limits(bad), Err(ConfigError::InvalidParameter));
        assert_eq!(tracker.config().limits, TorqueLimits::symmetric(5.0), "the old limits are kept");
    }

    /// Row of the line q = (0.3 + s, 1.2) (joint 1 alone) with b = ṡ², a = s̈.
    fn joint1_row<T: Real>(robot: &Planar2<T>, s: f64, b: f64, a: f64) -> Row<T, 2> {
        let q = Vector2::new(T::of(0.3 + s), T::of(1.2));
        Row {
            s: T::of(s),
            b: T::of(b),
            a: T::of(a),
            f: q,
            df: Vector2::new(T::one(), T::zero()),
            ddf: Vector2::zeros(),
            p: robot.tool_position(&q),
            frame: NaturalFrame {
                tangent: Vector3::x(),
                normal: Vector3::y(),
                binormal: Vector3::z(),
                curvature: T::zero(),
            },
        }
    }

    fn table_bytes_in<T: Real>(robot: &Planar2<T>) -> Vec<u8> {
        let n = 41;
        let len = 0.4;
        let peak_b = 0.4; // b at the middle, a = ±peak_b / len
        let rows: Vec<Row<T, 2>> = (0..n)
            .map(|k| {
                let s = len * k as f64 / (n - 1) as f64;
                let (b, a) = if s < len / 2.0 {
                    (2.0 * peak_b / len * s, peak_b / len)
                } else {
                    (2.0 * peak_b / len * (len - s), -peak_b / len)
                };
                let (b, a) = if k == n - 1 { (0.0, 0.0) } else { (b, a) };
                joint1_row(robot, s, b, a)
            })
            .collect();
        let mut out = std::vec![0u8; table_bytes(n, 2, T::BYTES)];
        write_table(&mut out, robot.fingerprint(), &rows).unwrap();
        out
    }

    fn run_perfect_plant<T: Real>(mode: Mode) -> (bool, usize) {
        let robot = Planar2::<T>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<T, 2>::from_bytes(&bytes).unwrap();
        let mut tracker = Tracker::new(
            robot,
            table,
            TrackerConfig::paper(mode, T::of(10.0), TorqueLimits::symmetric(T::of(40.0))),
        )
        .unwrap();
        let mut m = Measurement { q: Vector2::new(T::of(0.3), T::of(1.2)), qd: Vector2::zeros() };
        let dt = T::of(1e-3);
        for k in 0..10_000 {
            let cmd = tracker.tick(&m, dt).unwrap();
            assert!(cmd.torque.iter().all(|t| t.finite() && t.abs() <= T::of(40.0)));
            let d = cmd.diagnostics;
            assert!(d.transversal.amax() < T::of(1e-3), "on the path there is no transversal correction");
            m.q = Vector2::new(T::of(0.3) + tracker.sigma(), T::of(1.2));
            m.qd = Vector2::new(tracker.sigma_dot(), T::zero());
            if cmd.status == Status::Finished {
                let hold = tracker.tick(&m, dt).unwrap();
                assert_eq!(hold.status, Status::Holding);
                return (true, k);
            }
        }
        (false, 10_000)
    }

    #[test]
    fn reaches_the_end_in_every_mode_and_scalar() {
        // Nominal time of the triangular profile: 2 · len / (peak speed / 2) = 2·0.4/√0.4 ≈ 1.26 s.
        for mode in [Mode::Ptvc, Mode::Pvc, Mode::TrajectoryTracking] {
            let (done, ticks) = run_perfect_plant::<f64>(mode);
            assert!(done, "{mode:?} f64 finished");
            assert!((1200..1400).contains(&ticks), "{mode:?}: {ticks} ticks");
            let (done, ticks32) = run_perfect_plant::<f32>(mode);
            assert!(done, "{mode:?} f32 finished");
            assert!((ticks32 as i64 - ticks as i64).abs() < 5, "f32 {ticks32} vs f64 {ticks}");
        }
    }

    /// A line in joint 1, up to ṡ = 0.5 m/s in 5 cm, whose last interval (0.2 mm) brakes to
    /// rest at 625 m/s², within less than a tick and far beyond what 400 N m give (≈ 70 m/s²
    /// along the line); the arm is
    /// the model itself, integrated. Returns how far joint 1 ran past its end
    /// value, whether σ went past s_f, and the ticks to the end.
    fn stop_from_speed(brake_past_end: bool, stop_deceleration: f64) -> (f64, bool, usize) {
        let robot = Planar2::<f64>::paper();
        let rows: Vec<Row<f64, 2>> = [0.0, 0.05, 0.1, 0.2, 0.3, 0.3998, 0.4]
            .iter()
            .map(|&s| {
                let (b, a) = match s {
                    0.0 => (0.0, 2.5),
                    0.4 => (0.0, 0.0),
                    0.3998 => (0.25, -625.0),
                    _ => (0.25, 0.0),
                };
                joint1_row(&robot, s, b, a)
            })
            .collect();
        let mut bytes = std::vec![0u8; table_bytes(rows.len(), 2, 8)];
        write_table(&mut bytes, robot.fingerprint(), &rows).unwrap();
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut cfg = TrackerConfig::paper(Mode::Pvc, 10.0, TorqueLimits::symmetric(400.0));
        cfg.extensions.brake_past_end = brake_past_end;
        cfg.extensions.stop_deceleration = stop_deceleration;
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let mut m = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
        let (dt, end) = (1e-3, 0.7);
        let (mut past, mut overran) = (0.0f64, false);
        for k in 0..5000 {
            let cmd = tracker.tick(&m, dt).unwrap();
            assert!(cmd.torque.iter().all(|t| t.abs() <= 400.0 + 1e-9));
            overran |= cmd.status == Status::Tracking && tracker.sigma() > 0.4;
            for _ in 0..10 {
                let d = robot.dynamics(&m.q, &m.qd);
                let qdd = d.mass.try_inverse().unwrap() * (cmd.torque - d.bias);
                m.qd += qdd * (dt / 10.0);
                m.q += m.qd * (dt / 10.0);
            }
            past = past.max(m.q[0] - end);
            if tracker.is_finished() && m.qd.amax() < 1e-3 {
                return (past, overran, k);
            }
        }
        (past, overran, 5000)
    }

    #[test]
    fn a_reference_that_reaches_the_end_moving_brakes_past_it() {
        let (dead, overran_dead, _) = stop_from_speed(false, 5.0);
        let (braked, overran, ticks) = stop_from_speed(true, 5.0);
        assert!(!overran_dead && overran, "σ goes past s_f only with the rule");
        assert!(ticks < 5000, "comes to rest");
        // Stopped dead, the PD of (36) stops the arm: it runs past by ≈ v/(ω0 e) = 23 mm at
        // 0.5 rad/s, ω0 = 8. Braking along the tangent at what 400 N m give (≈ 70 rad/s²)
        // stops it within ≈ v²/(2·70) = 1.8 mm of the end, plus the lag of the position loop.
        assert!(dead > 0.015, "stopped dead: {dead}");
        assert!(braked < 0.5 * dead, "braked: {braked} vs {dead}");
    }

    /// Ticks of a tracker at rest at the start point (an arm the model matches, held still)
    /// before its reference starts, and σ over them.
    fn ticks_before_the_start(adaptation: Adaptation, longest: Option<f64>, known: bool) -> (usize, f64) {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        cfg.extensions.adaptation.mode = adaptation;
        cfg.extensions.identify_at_start = longest;
        cfg.extensions.start_when_holding_known = known;
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let m = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
        let mut sigma_max = 0.0f64;
        for k in 0..2000 {
            let usable = tracker.estimator.as_ref().is_some_and(|e| e.usable(1e-3));
            let cmd = tracker.tick(&m, 1e-3).unwrap();
            tracker.background(16);
            if cmd.status != Status::Starting {
                return (k, sigma_max);
            }
            // Without re-planning nothing but the estimate holds the start.
            assert!(!usable, "held at {k} although the estimate was usable");
            // Holding f(0) at rest: the torque is the model's gravity there.
            let g = robot.gravity(&m.q);
            assert!((cmd.torque - g).amax() < 1e-9, "{:?} vs {g:?}", cmd.torque);
            sigma_max = sigma_max.max(tracker.sigma());
        }
        (2000, sigma_max)
    }

    /// One 1 ms period of the true planar arm under a held torque: ten explicit Euler
    /// substeps of 0.1 ms.
    fn true_arm_period(
        truth: &Planar2<f64>,
        mut q: Vector2<f64>,
        mut qd: Vector2<f64>,
        torque: &Vector2<f64>,
    ) -> (Vector2<f64>, Vector2<f64>) {
        for _ in 0..10 {
            let d = truth.dynamics(&q, &qd);
            let qdd = d.mass.try_inverse().unwrap() * (torque - d.bias);
            qd += qdd * 1e-4;
            q += qd * 1e-4;
        }
        (q, qd)
    }

    /// The static sag at q of the PD loop (36) with stiffness K_p = `kp` under the gravity
    /// error of `truth` against `model`, |M̂⁻¹ ΔG| / K_p.
    fn static_sag(model: &Planar2<f64>, truth: &Planar2<f64>, q: &Vector2<f64>, kp: f64) -> f64 {
        let gravity_error = truth.gravity(q) - model.gravity(q);
        (model.mass_matrix(q).try_inverse().unwrap() * gravity_error).norm() / kp
    }

    /// The largest joint-space sag while the start is held for identification, on a true arm
    /// whose second link is 30% heavier than the model, and the static sag of the PD loop
    /// (36) alone under that gravity error, |M̂⁻¹ ΔG| / ω0².
    fn sag_while_identifying(observer: f64) -> (f64, f64) {
        let model = Planar2::<f64>::paper();
        let truth = Planar2 { m2: 1.3 * model.m2, ..model };
        let bytes = table_bytes_in(&model);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(400.0));
        cfg.extensions.adaptation.mode = Adaptation::Full;
        cfg.extensions.identify_at_start = Some(0.5);
        cfg.extensions.disturbance_observer = Some(observer);
        let mut tracker = Tracker::new(model, table, cfg).unwrap();
        let q0 = Vector2::new(0.3, 1.2);
        let (mut q, mut qd) = (q0, Vector2::zeros());
        let mut sag = 0.0f64;
        for _ in 0..2000 {
            let cmd = tracker.tick(&Measurement { q, qd }, 1e-3).unwrap();
            tracker.background(16);
            if cmd.status != Status::Starting {
                break;
            }
            (q, qd) = true_arm_period(&truth, q, qd, &cmd.torque);
            sag = sag.max((q - q0).norm());
        }
        (sag, static_sag(&model, &truth, &q0, cfg.gains.kp[0]))
    }

    #[test]
    fn holding_the_start_takes_up_the_gravity_error_at_the_estimators_bandwidth() {
        // The observer runs at λ = 40 rad/s while the start is held: a residual decaying as
        // e^(−λt) drives the critically damped PD loop (ω0 = 8 rad/s) to a peak of 0.072 of
        // the static sag; at its own K_o = 8 rad/s it would reach 0.27 (e^(−ω0 t) into the
        // loop: 2/e²). The bound, 0.1, leaves room for the coupling of the two joints and
        // is far below the slow observer's peak (this run gives 0.149 at K_o).
        let (sag, static_sag) = sag_while_identifying(8.0);
        assert!(sag < 0.1 * static_sag, "sag {sag} rad against a static {static_sag} rad");
    }

    /// The distance after 3 s of the latched hold from the point where a following error
    /// latched, on a true arm whose second link is 30% heavier than the model, and the static
    /// sag of the PD loop (36) alone under that gravity error, |M̂⁻¹ ΔG| / ω0².
    fn drift_after_a_following_error(observer: Option<f64>) -> (f64, f64) {
        let model = Planar2::<f64>::paper();
        let truth = Planar2 { m2: 1.3 * model.m2, ..model };
        let bytes = table_bytes_in(&model);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let mut cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(400.0));
        cfg.extensions.disturbance_observer = observer;
        cfg.supervision.max_following_error = Some(0.1);
        let mut tracker = Tracker::new(model, table, cfg).unwrap();
        // 0.2 rad from f(0) = (0.3, 1.2), at rest: the first tick latches there.
        let caught = Vector2::new(0.3, 1.4);
        let (mut q, mut qd) = (caught, Vector2::zeros());
        let mut drift = 0.0;
        for _ in 0..3000 {
            let e = tracker.tick(&Measurement { q, qd }, 1e-3).unwrap_err();
            assert_eq!(e.fault, TickFault::FollowingError);
            (q, qd) = true_arm_period(&truth, q, qd, &e.safe.torque);
            drift = (q - caught).norm();
        }
        (drift, static_sag(&model, &truth, &caught, cfg.gains.kp[0]))
    }

    #[test]
    fn the_hold_after_a_following_error_takes_up_the_gravity_error() {
        // Without the observer (36) settles at the static sag. With it (K_o = 8 1/s, the
        // host's default) the estimate of the torque the model misses is integral action: the
        // sag decays as e^(−8t) (K_o and the loop's ω0) times a polynomial in t, to a few
        // 1e-7 of the static sag after 3 s (3.1e-7 in this run). A sag that stays would be of
        // the static sag's order; 1% tells the two apart with room for the joints' coupling.
        // Without it the arm settles where (36) balances the error, which the linear formula,
        // taken at the point caught, gives to within the change of G and M̂ over that sag
        // (0.025 rad): 5%.
        let (without, static_sag) = drift_after_a_following_error(None);
        let (with, _) = drift_after_a_following_error(Some(8.0));
        assert!((without - static_sag).abs() < 0.05 * static_sag, "{without} vs {static_sag}");
        assert!(with < 0.01 * static_sag, "held {with} rad from the point caught (static sag {static_sag})");
    }

    #[test]
    fn braking_past_the_end_takes_any_braking_the_limits_allow() {
        // 400 N m brake the arm at ≈ 70 rad/s², less than a stop deceleration of 200: the
        // reference still brakes past the end (a rule that stopped it dead below the stop
        // deceleration overshot a generated joint path by 9 mm, gen-2-0175-0).
        let (dead, _, _) = stop_from_speed(false, 200.0);
        let (braked, overran, ticks) = stop_from_speed(true, 200.0);
        assert!(overran && ticks < 5000);
        assert!(braked < 0.5 * dead, "braked: {braked} vs {dead}");
    }

    #[test]
    fn the_start_is_held_until_the_estimate_has_settled() {
        // The estimator settles after 5/λ = 125 ms of samples (λ = 40 rad/s); it takes one
        // sample per STRIDE = 4 ticks, the first once a stride has a predecessor, so up to
        // two strides more.
        let (held, sigma) = ticks_before_the_start(Adaptation::Full, Some(0.5), false);
        assert!((125..=130).contains(&held), "held {held} ticks");
        assert_eq!(sigma, 0.0, "σ stays at 0 while held");
        // With `start_when_holding_known`, until the holding torque at f(0) is known to
        // within a row's noise (`Estimator::note_holding`): sooner, and not before.
        let (held, sigma) = ticks_before_the_start(Adaptation::Full, Some(0.5), true);
        assert!(held > 0 && held < 125, "held {held} ticks");
        assert_eq!(sigma, 0.0);
        // Never longer than the bound, and not at all without an estimator or without the rule.
        // (50 periods of 1 ms, summed in floating point: 50 or 51 ticks.)
        assert!((50..=51).contains(&ticks_before_the_start(Adaptation::Full, Some(0.05), true).0));
        assert_eq!(ticks_before_the_start(Adaptation::Off, Some(0.5), true).0, 0);
        assert_eq!(ticks_before_the_start(Adaptation::Full, None, true).0, 0);
    }

    #[test]
    fn a_plan_cut_by_deadlines_is_the_plan_made_at_once() {
        // What a firmware does with `background_while`: at most three rows a period, by its
        // deadline. The plan goes on where each call stopped and comes out the same, bit for
        // bit, with the same work, and no call runs past its deadline.
        use crate::replan::{ReplanConfig, Replanner, MAX_ROW_WORK};
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let limits = TorqueLimits::symmetric(30.0);
        let config = ReplanConfig::standard();
        let mut whole = Replanner::<f64, 2, 64>::new(&table).unwrap();
        let mut cut = whole;
        let all = whole.run(&robot, &table, &limits, &config, None, 0, usize::MAX, || true);
        assert!(whole.plans() == 1 && all > table.rows(), "{all}");
        let (mut done, mut calls) = (0, 0);
        while cut.plans() == 0 && calls < 1000 {
            let mut rows_left = 3;
            let work = cut.run(&robot, &table, &limits, &config, None, 0, usize::MAX, || {
                let more = rows_left > 0;
                rows_left -= usize::from(more);
                more
            });
            assert!(work <= 3 * MAX_ROW_WORK, "{work} in one call");
            done += work;
            calls += 1;
        }
        assert_eq!((cut.plans(), done), (1, all));
        assert!(calls >= all / (3 * MAX_ROW_WORK));
        for k in 0..table.rows() {
            assert_eq!(cut.beta(k), whole.beta(k), "row {k}");
        }
    }

    #[test]
    fn refuses_a_table_for_another_robot_and_bad_gains() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let heavier = Planar2 { m2: 1.1, ..robot };
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        assert!(matches!(Tracker::new(heavier, table, cfg), Err(ConfigError::RobotMismatch { .. })));
        let mut bad = cfg;
        bad.path_velocity.xi_fb = f64::NAN;
        assert!(matches!(Tracker::new(robot, table, bad), Err(ConfigError::InvalidParameter)));
        let mut bad = cfg;
        bad.limits = TorqueLimits::Constant { lower: Vector2::repeat(1.0), upper: Vector2::repeat(-1.0) };
        assert!(matches!(Tracker::new(robot, table, bad), Err(ConfigError::InvalidParameter)));
    }

    #[test]
    fn missing_samples_are_bridged_then_get_the_safe_command_and_the_next_good_one_resumes() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        let bridged = cfg.supervision.max_missing_samples;
        assert!(bridged > 0);
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let dt = 1e-3;
        // An ideal plant: the robot on the reference.
        let mut m = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
        let step = |t: &mut Tracker<'_, f64, Planar2<f64>, 2>, m: &mut Measurement<f64, 2>| {
            let d = t.tick(m, dt).unwrap().diagnostics;
            m.q = Vector2::new(0.3 + d.sigma, 1.2);
            m.qd = Vector2::new(d.sigma_dot, 0.0);
        };
        for _ in 0..200 {
            step(&mut tracker, &mut m);
        }
        let speed = tracker.sigma_dot();
        assert!(speed > 0.05, "moving: σ̇ = {speed}");
        // Bridged: the law runs on the dead-reckoned state, σ goes on at speed.
        for k in 0..bridged {
            let sigma = tracker.sigma();
            let e = tracker.sample_missing(dt);
            assert_eq!(e.fault, TickFault::MissingSample);
            assert!(e.safe.torque.iter().all(|t| t.is_finite() && t.abs() <= 40.0));
            assert!(
                tracker.sigma() > sigma && tracker.sigma_dot() > 0.9 * speed,
                "missing sample {k} bridged"
            );
        }
        // One more: the safe command, σ held.
        let sigma = tracker.sigma();
        let e = tracker.sample_missing(dt);
        assert_eq!(e.fault, TickFault::MissingSample);
        assert_eq!((tracker.sigma(), tracker.sigma_dot()), (sigma, 0.0), "σ held");
        assert_eq!(tracker.latched_fault(), None, "lost frames do not latch");
        // A good sample resumes the law, and the bridge is available again.
        m.q = Vector2::new(0.3 + sigma, 1.2);
        assert_eq!(tracker.tick(&m, dt).unwrap().status, Status::Tracking);
        let before = tracker.sigma();
        let _ = tracker.sample_missing(dt);
        assert!(tracker.sigma() > before, "bridged again after a good sample");
    }

    #[test]
    fn bad_input_gives_an_error_and_a_safe_command_then_recovers() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let good = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
        for _ in 0..100 {
            tracker.tick(&good, 1e-3).unwrap();
        }
        let sigma = tracker.sigma();
        for (m, dt, fault) in [
            (
                Measurement { q: Vector2::new(f64::NAN, 1.2), qd: Vector2::zeros() },
                1e-3,
                TickFault::NonFiniteMeasurement,
            ),
            (
                Measurement { q: good.q, qd: Vector2::new(0.0, f64::INFINITY) },
                1e-3,
                TickFault::NonFiniteMeasurement,
            ),
            (good, 0.0, TickFault::BadTimeStep),
            (good, f64::NAN, TickFault::BadTimeStep),
        ] {
            let e = tracker.tick(&m, dt).unwrap_err();
            assert_eq!(e.fault, fault);
            assert!(e.safe.torque.iter().all(|t| t.is_finite() && t.abs() <= 40.0));
            assert!((e.safe.torque - robot.gravity(&good.q)).amax() < 1e-9, "gravity compensation at rest");
            assert_eq!(tracker.sigma(), sigma, "σ held");
            assert_eq!(tracker.sigma_dot(), 0.0);
        }
        let again = tracker.tick(&good, 1e-3).unwrap();
        assert_eq!(again.status, Status::Tracking);
        for _ in 0..100 {
            tracker.tick(&good, 1e-3).unwrap();
        }
        assert!(tracker.sigma() > sigma, "tracking resumes");
    }

    #[test]
    fn implausible_samples_are_refused_and_tracking_resumes() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let at = |q1: f64| Measurement { q: Vector2::new(q1, 1.2), qd: Vector2::zeros() };
        for _ in 0..50 {
            tracker.tick(&at(0.3), 1e-3).unwrap();
        }
        // A one-tick glitch of 0.5 rad (20 rad/s allows 0.04 rad in 1 ms): refused, and so is
        // the way back; then tracking resumes.
        assert_eq!(tracker.tick(&at(0.8), 1e-3).unwrap_err().fault, TickFault::ImplausibleMeasurement);
        assert_eq!(tracker.tick(&at(0.3), 1e-3).unwrap_err().fault, TickFault::ImplausibleMeasurement);
        assert!(tracker.tick(&at(0.3), 1e-3).is_ok());
        // An absurd speed.
        let fast = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::new(0.0, 1e3) };
        let e = tracker.tick(&fast, 1e-3).unwrap_err();
        assert_eq!(e.fault, TickFault::ImplausibleMeasurement);
        assert!(e.safe.torque.iter().all(|t| t.abs() <= 40.0));
        assert!(tracker.tick(&at(0.3), 1e-3).is_ok());
        // A lasting offset (a re-zeroed encoder) is accepted after one refused tick.
        assert!(tracker.tick(&at(0.5), 1e-3).is_err());
        assert!(tracker.tick(&at(0.5), 1e-3).is_ok());
    }

    /// An arm that really runs faster than the speed bound (a runaway) is braked: every such
    /// sample is refused as implausible, and the safe command damps the measured velocity
    /// (clipped to the bound) through the model's inertia, G − M K_v q̇. It used to damp the
    /// last good sample's velocity, which a refused sample never updates: the command stayed
    /// what it was when the bound was crossed, and on a generated Panda case (gen-urdf-1-0118-0
    /// with adaptation off, after a following error) it drove the wrist to 2·10⁴ rad/s.
    #[test]
    fn an_arm_faster_than_the_speed_bound_is_braked() {
        let robot = Planar2::<f64>::paper();
        let bytes = table_bytes_in(&robot);
        let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
        // Limits wide enough that the brake is not clipped (M K_v v_max ≈ 10³ N m here).
        let cfg = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(1e4));
        let kv = cfg.gains.kv;
        let mut tracker = Tracker::new(robot, table, cfg).unwrap();
        let q = Vector2::new(0.3, 1.2);
        for _ in 0..50 {
            tracker.tick(&Measurement { q, qd: Vector2::zeros() }, 1e-3).unwrap();
        }
        let last = tracker.supervisor.last_good().q;
        let vmax = SupervisionConfig::<f64>::standard().max_joint_speed;
        for speed in [1.5 * vmax, 3.0 * vmax, -50.0 * vmax] {
            let fast = Measurement { q, qd: Vector2::new(0.0, speed) };
            let e = tracker.tick(&fast, 1e-3).unwrap_err();
            assert_eq!(e.fault, TickFault::ImplausibleMeasurement);
            let damped = Vector2::new(0.0, speed.clamp(-vmax, vmax));
            let want = robot.gravity(&last) - robot.mass_matrix(&last) * kv.component_mul(&damped);
            assert!((e.safe.torque - want).amax() < 1e-9, "{} vs {want}", e.safe.torque);
            assert!(e.safe.torque[1] * speed < robot.gravity(&last)[1] * speed, "opposes the motion");
        }
    }

    proptest! {
        #[test]
        fn torque_is_always_finite_and_inside_the_limits(
            q in prop::array::uniform2(-1e3..1e3f64), qd in prop::array::uniform2(-1e3..1e3f64),
            kperp in 0.0..1e3f64, stall in 0.0..100.0f64, slope in 0.0..20.0f64, ticks in 1usize..50,
            mode in prop::sample::select(std::vec![Mode::Ptvc, Mode::Pvc, Mode::TrajectoryTracking]),
        ) {
            let robot = Planar2::<f64>::paper();
            let bytes = table_bytes_in(&robot);
            let table = Table::<f64, 2>::from_bytes(&bytes).unwrap();
            let limits = TorqueLimits::BackEmf { stall: Vector2::repeat(stall), slope: Vector2::repeat(slope) };
            let mut tracker = Tracker::new(robot, table, TrackerConfig::paper(mode, kperp, limits)).unwrap();
            let m = Measurement { q: Vector2::from(q), qd: Vector2::from(qd) };
            for _ in 0..ticks {
                // A refused tick's safe command respects the limits at the last plausible
                // velocity (here, as every sample is the same, at rest).
                let (cmd, (lo, hi)) = match tracker.tick(&m, 1e-3) {
                    Ok(c) => (c, limits.at(&m.qd)),
                    Err(e) => (e.safe, limits.at(&Vector2::zeros())),
                };
                for i in 0..2 {
                    prop_assert!(cmd.torque[i].is_finite() && cmd.torque[i] >= lo[i] && cmd.torque[i] <= hi[i]);
                }
                prop_assert!(tracker.sigma().is_finite() && tracker.sigma_dot() >= 0.0 && tracker.gamma() > 0.0);
            }
        }
    }
}
