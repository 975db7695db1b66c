//! Sensor supervision: what the tick checks about its measurement before it runs the law,
//! and the latched faults it holds the robot for (not in the paper; see [`Supervisor`]).

use crate::control::JointState;
use crate::robot::JointVector;
use crate::scalar::Real;
use core::fmt;

/// Thresholds of the sensor supervision. Every one is settable from a scenario file.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SupervisionConfig<T> {
    /// Plausibility bound on joint speed (rad/s): a measured |q̇_i| above it, or a jump of q_i
    /// since the previous sample larger than twice what it allows (plus 1 mrad), is refused.
    pub max_joint_speed: T,
    /// Sensor consistency check: positions must move as the measured velocities say. The
    /// residual r ← 0.9 r + Δq − ½(q̇_prev + q̇) dt over consecutive accepted samples is
    /// compared with this bound (rad); `None` turns the check off. A stuck encoder on a
    /// joint moving at v rad/s drives |r| towards 10 v dt.
    pub consistency_tolerance: Option<T>,
    /// Consecutive ticks with the residual over its bound before the tracker latches
    /// [`TickFault::InconsistentSensors`].
    pub consistency_ticks: u32,
    /// Following-error limit: when some |q_i − f_i(σ)| exceeds it (rad) the robot has lost
    /// the path and the tracker latches [`TickFault::FollowingError`], then holds where it
    /// is (with the disturbance observer's integral action, if it has one). `None` turns it
    /// off.
    pub max_following_error: Option<T>,
    /// Consecutive missing samples (lost or corrupt sensor frames) bridged by dead reckoning
    /// from the last good one — q + q̇ dt with q̇ held, through the normal law — before the
    /// tracker falls back to the safe command. Over k periods the prediction is off by
    /// ≈ ½ q̈ (k dt)², a few µrad for k = 5 at 1 kHz; a drive that stopped on every lost
    /// frame would throw the arm off the path at speed. 0: every missing sample gets the
    /// safe command.
    pub max_missing_samples: u32,
}

impl<T: Real> SupervisionConfig<T> {
    /// The defaults: 20 rad/s, a residual of 2 mrad for 3 ticks, 0.25 rad following error, 5
    /// missing samples bridged.
    pub fn standard() -> Self {
        SupervisionConfig {
            max_joint_speed: T::of(20.0),
            consistency_tolerance: Some(T::of(2e-3)),
            consistency_ticks: 3,
            max_following_error: Some(T::of(0.25)),
            max_missing_samples: 5,
        }
    }

    /// True when every threshold is finite and positive.
    pub fn is_valid(&self) -> bool {
        let positive = |x: T| x.finite() && x > T::zero();
        positive(self.max_joint_speed)
            && self.consistency_tolerance.is_none_or(positive)
            && self.max_following_error.is_none_or(positive)
    }
}

/// What was wrong with a tick's input.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum TickFault {
    /// q or q̇ contains NaN or ±∞.
    NonFiniteMeasurement,
    /// dt ≤ 0 or not finite.
    BadTimeStep,
    /// A joint speed above the plausibility bound, or a position jump no joint can make in one
    /// tick (a glitch, a dropped encoder count).
    ImplausibleMeasurement,
    /// A table row could not be read (cannot happen for a table that passed validation).
    TableUnreadable,
    /// Positions and velocities disagree for [`SupervisionConfig::consistency_ticks`] ticks (a
    /// stuck or slipping encoder). Latched: every later tick refuses with this fault and the
    /// safe command until [`crate::Tracker::clear_fault`].
    InconsistentSensors,
    /// The robot is further from the path than [`SupervisionConfig::max_following_error`]: it
    /// has lost the path (a torque deficit, a collision). Latched like
    /// [`TickFault::InconsistentSensors`]; the tracker holds the position where it was caught.
    FollowingError,
    /// The sample did not arrive, or arrived and failed its integrity check (a lost or
    /// corrupt sensor frame; see [`crate::Tracker::sample_missing`]).
    MissingSample,
}

impl TickFault {
    /// True for the faults that latch until cleared.
    pub fn latches(self) -> bool {
        matches!(self, TickFault::InconsistentSensors | TickFault::FollowingError)
    }
}

impl fmt::Display for TickFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TickFault::NonFiniteMeasurement => "measurement is not finite",
            TickFault::BadTimeStep => "time step is not positive and finite",
            TickFault::ImplausibleMeasurement => "measurement is not physically plausible",
            TickFault::TableUnreadable => "a table row could not be read",
            TickFault::InconsistentSensors => {
                "joint positions and velocities disagree (stuck or slipping encoder); latched"
            }
            TickFault::FollowingError => "the robot is further from the path than allowed; latched",
            TickFault::MissingSample => "the sensor sample was lost or corrupt",
        })
    }
}

impl core::error::Error for TickFault {}

/// The supervision state: the last accepted sample, the previous raw one, the consistency
/// residual and a latched fault with the position the robot is held at.
///
/// Per tick: O(N) work, no allocation, no panic.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor<T: Real, const N: usize> {
    config: SupervisionConfig<T>,
    last_good: JointState<T, N>,
    /// The previous raw sample, for the jump test (accepted or not).
    previous: Option<JointVector<T, N>>,
    /// The previous tick's sample was accepted (it is `last_good`).
    previous_accepted: bool,
    /// Leaky residual of the consistency check.
    residual: JointVector<T, N>,
    /// Consecutive ticks with the residual over its bound.
    inconsistent_ticks: u32,
    latched: Option<TickFault>,
    /// While latched: q estimated from the last good sample and the measured q̇ since (after a
    /// sensor fault), or measured (after a following error), and the q̇ of the previous tick.
    estimate: JointState<T, N>,
    /// The position held while latched.
    hold_q: JointVector<T, N>,
    /// Consecutive missing samples.
    missing: u32,
}

impl<T: Real, const N: usize> Supervisor<T, N> {
    /// Supervision of a robot at rest at `start`.
    pub fn new(config: SupervisionConfig<T>, start: JointVector<T, N>) -> Self {
        let rest = JointState { q: start, qd: JointVector::zeros() };
        Supervisor {
            config,
            last_good: rest,
            previous: None,
            previous_accepted: false,
            residual: JointVector::zeros(),
            inconsistent_ticks: 0,
            latched: None,
            missing: 0,
            estimate: rest,
            hold_q: start,
        }
    }

    /// The thresholds.
    pub fn config(&self) -> &SupervisionConfig<T> {
        &self.config
    }

    /// The last accepted measurement.
    pub fn last_good(&self) -> &JointState<T, N> {
        &self.last_good
    }

    /// The velocity a safe command damps, from the measured `qd`: each finite component
    /// clipped to ±[`SupervisionConfig::max_joint_speed`], the last good sample's where it is
    /// not finite. A reading above the bound is refused as implausible, but an arm that really
    /// runs that fast has to be braked, not driven on by a command made for the last good
    /// sample (which, refused every tick, would never change); clipped, a glitch damps no
    /// harder than a plausible reading could.
    pub fn damping_velocity(&self, qd: &JointVector<T, N>) -> JointVector<T, N> {
        let vmax = self.config.max_joint_speed;
        JointVector::from_fn(|i, _| {
            let v = qd[i];
            if v.finite() {
                v.larger(-vmax).smaller(vmax)
            } else {
                self.last_good.qd[i]
            }
        })
    }

    /// The latched fault, if any.
    pub fn latched(&self) -> Option<TickFault> {
        self.latched
    }

    /// Checks a finite measurement: plausibility (speed bound, and no jump larger than twice
    /// what that speed allows since the previous raw sample, so a one-tick glitch is refused
    /// on the way in and on the way back and a lasting offset is accepted after one tick),
    /// then consistency. Latches [`TickFault::InconsistentSensors`]; accepts the sample as
    /// the last good one when it passes.
    pub fn admit(&mut self, m: &JointState<T, N>, dt: T) -> Result<(), TickFault> {
        let vmax = self.config.max_joint_speed;
        let jump_bound = vmax * dt * T::of(2.0) + T::of(1e-3);
        let jumped = self.previous.is_some_and(|p| (m.q - p).amax() > jump_bound);
        self.previous = Some(m.q);
        if m.qd.amax() > vmax || jumped {
            self.previous_accepted = false;
            return Err(TickFault::ImplausibleMeasurement);
        }
        if self.inconsistent(m, dt) {
            self.latch(TickFault::InconsistentSensors, self.last_good);
            return Err(TickFault::InconsistentSensors);
        }
        self.previous_accepted = true;
        self.last_good = *m;
        self.missing = 0;
        Ok(())
    }

    /// Counts a missing sample; the state to tick with in its place, dead-reckoned from the
    /// last good sample over `dt`, while no more than
    /// [`SupervisionConfig::max_missing_samples`] are missing in a row and nothing is
    /// latched.
    pub fn missing_sample(&mut self, dt: T) -> Option<JointState<T, N>> {
        self.missing = self.missing.saturating_add(1);
        let bridged = self.latched.is_none() && self.missing <= self.config.max_missing_samples;
        let last = self.last_good;
        bridged.then(|| JointState { q: last.q + last.qd * dt, qd: last.qd })
    }

    /// Consecutive missing samples so far.
    pub fn missing_samples(&self) -> u32 {
        self.missing
    }

    /// Restores the count of consecutive missing samples (after a predicted sample went
    /// through [`Supervisor::admit`], which resets it).
    pub(crate) fn set_missing_samples(&mut self, missing: u32) {
        self.missing = missing;
    }

    /// Checks the following error against the path point `f`; latches
    /// [`TickFault::FollowingError`] at the measured position when it is exceeded.
    pub fn check_following(&mut self, m: &JointState<T, N>, f: &JointVector<T, N>) -> Result<(), TickFault> {
        if self.config.max_following_error.is_some_and(|limit| (m.q - f).amax() > limit) {
            self.latch(TickFault::FollowingError, *m);
            return Err(TickFault::FollowingError);
        }
        Ok(())
    }

    fn latch(&mut self, fault: TickFault, at: JointState<T, N>) {
        self.latched = Some(fault);
        self.estimate = at;
        self.hold_q = at.q;
    }

    /// Clears a latched fault: the consistency check starts afresh.
    pub fn clear(&mut self) {
        self.latched = None;
        self.residual = JointVector::zeros();
        self.inconsistent_ticks = 0;
        self.previous_accepted = false;
    }

    /// While latched: the state estimate for the hold and the position to hold. After a
    /// sensor fault the positions cannot be trusted but the velocities can: q is integrated
    /// from the measured q̇ (trapezoidal, over `dt`); after a following error the measured
    /// position is the estimate. `None` without a usable q̇.
    pub fn hold_estimate(
        &mut self,
        m: &JointState<T, N>,
        dt: T,
    ) -> Option<(JointState<T, N>, JointVector<T, N>)> {
        let live = m.qd.iter().all(|v| v.finite()) && m.qd.amax() <= self.config.max_joint_speed;
        if !live {
            return None;
        }
        if self.latched == Some(TickFault::InconsistentSensors) {
            self.estimate.q += (self.estimate.qd + m.qd) * (T::of(0.5) * dt);
        } else if m.q.iter().all(|x| x.finite()) {
            self.estimate.q = m.q;
        }
        self.estimate.qd = m.qd;
        Some((JointState { q: self.estimate.q, qd: m.qd }, self.hold_q))
    }

    /// The consistency check: updates the leaky residual of Δq against the trapezoidal
    /// integral of q̇ since the previous accepted sample, and says whether it has been over
    /// its bound for [`SupervisionConfig::consistency_ticks`] ticks in a row.
    fn inconsistent(&mut self, m: &JointState<T, N>, dt: T) -> bool {
        let Some(tolerance) = self.config.consistency_tolerance else { return false };
        if !self.previous_accepted {
            self.residual = JointVector::zeros();
            self.inconsistent_ticks = 0;
            return false;
        }
        let good = &self.last_good;
        let step = (m.q - good.q) - (m.qd + good.qd) * (T::of(0.5) * dt);
        self.residual = self.residual * T::of(0.9) + step;
        if self.residual.amax() > tolerance {
            self.inconsistent_ticks = self.inconsistent_ticks.saturating_add(1);
        } else {
            self.inconsistent_ticks = 0;
        }
        self.inconsistent_ticks >= self.config.consistency_ticks.max(1)
    }
}
