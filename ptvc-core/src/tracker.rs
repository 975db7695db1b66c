//! The tick: one control period of path-tracking velocity control (Section 5.7, Figure 2).
//!
//! Each [`Tracker::tick`] samples the path at σ, builds the references (43)–(45) — with the
//! transversal term (41)/(42) in [`Mode::Ptvc`] — writes the computed-torque law (36) as
//! τ = β1σ̈ + β2 (46), bounds σ̈ by the torque limits of this tick (47), picks σ̈ from the
//! nominal s̈, the scaling γ (48), the feedback ψ (49) and the saturation (50), and integrates
//! σ and σ̇ over the tick.

use crate::control::{
    acceleration_bounds, least_violation, parametrise, saturate, scaling_rate,
    transversal_velocity, velocity_feedback, AccelerationBounds, TransversalGains,
};
use crate::limits::TorqueLimits;
use crate::robot::{JointVector, Robot};
use crate::sample::Cursor;
use crate::scalar::Real;
use crate::table::Table;
use core::fmt;
use core::marker::PhantomData;

/// How σ is driven: the paper's PTVC and its two baselines, on the same machinery.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Mode {
    /// Path-tracking velocity control: tangential PVC plus the transversal control (41)–(42).
    Ptvc,
    /// Path-velocity control alone (the paper's baseline [32]): q̇_r,⊥ = 0.
    Pvc,
    /// Trajectory tracking: σ follows the planned time law (σ̈ = s̈(σ)), no scaling, no
    /// transversal term; the torque is only clipped to the limits.
    TrajectoryTracking,
}

/// Where the tracker is along the path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Status {
    /// Moving along the path.
    Tracking,
    /// σ reached s_f on this tick.
    Finished,
    /// Holding the end point (every tick after `Finished`).
    Holding,
}

/// Controller parameters. All gains are diagonals of the paper's matrices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackerConfig<T: Real, const N: usize> {
    /// Which controller.
    pub mode: Mode,
    /// Diagonal of K_p in (36) (1/s²).
    pub kp: JointVector<T, N>,
    /// Diagonal of K_v in (36) (1/s).
    pub kv: JointVector<T, N>,
    /// ξ_sc of the scaling law (48).
    pub xi_sc: T,
    /// ξ_fb of the velocity feedback (49) (1/m).
    pub xi_fb: T,
    /// Transversal control (41)–(42).
    pub transversal: TransversalGains<T, N>,
    /// The actuators' torque limits, evaluated each tick for (47).
    pub limits: TorqueLimits<T, N>,
    /// Lower bound on γ, so that the scaled nominal never vanishes.
    pub gamma_min: T,
    /// σ within this distance of s_f counts as the end (m).
    pub end_tolerance: T,
}

impl<T: Real, const N: usize> TrackerConfig<T, N> {
    /// The paper's basic controller (Section 7): ω0 = 8 rad/s, K_v = 2ω0 I, K_p = ω0² I,
    /// ξ_sc = 2, ξ_fb = 10, with K_⊥ = `k_perp` I and torque limits `limits`.
    pub fn paper(mode: Mode, k_perp: T, limits: TorqueLimits<T, N>) -> Self {
        let omega0 = T::of(8.0);
        TrackerConfig {
            mode,
            kp: JointVector::repeat(omega0 * omega0),
            kv: JointVector::repeat(T::of(2.0) * omega0),
            xi_sc: T::of(2.0),
            xi_fb: T::of(10.0),
            transversal: TransversalGains {
                k_perp: JointVector::repeat(k_perp),
                kappa_low: T::of(0.05),
                dls_threshold: T::of(0.05),
                dls_damping: T::of(0.05),
            },
            limits,
            gamma_min: T::of(0.05),
            end_tolerance: T::of(1e-6),
        }
    }
}

/// One sample of the robot's joint sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement<T: Real, const N: usize> {
    /// Joint positions q (rad).
    pub q: JointVector<T, N>,
    /// Joint velocities q̇ (rad/s).
    pub qd: JointVector<T, N>,
}

/// What the tick computed, for logs and plots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diagnostics<T: Real, const N: usize> {
    /// σ used in this tick (m).
    pub sigma: T,
    /// σ̇ used in this tick (m/s).
    pub sigma_dot: T,
    /// σ̈ chosen (m/s²).
    pub sigma_ddot: T,
    /// Trajectory scaling γ after this tick.
    pub gamma: T,
    /// Nominal path velocity ṡ(σ).
    pub s_dot_nominal: T,
    /// Bounds of (47) at this tick.
    pub bounds: AccelerationBounds<T>,
    /// (47) had no admissible σ̈: σ̈ minimised the worst violation and τ was clipped.
    pub bounds_empty: bool,
    /// Some joint's torque was clipped to its limit.
    pub torque_clipped: bool,
    /// q̇_r,⊥ of (41)/(42) (zero unless PTVC).
    pub transversal: JointVector<T, N>,
    /// Ticks so far whose (47) bounds were empty.
    pub empty_bound_ticks: u32,
}

/// The torque to apply this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command<T: Real, const N: usize> {
    /// Joint torques, finite and inside this tick's limits (N m).
    pub torque: JointVector<T, N>,
    /// Progress along the path.
    pub status: Status,
    /// What the law computed.
    pub diagnostics: Diagnostics<T, N>,
}

/// What was wrong with a tick's input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum TickFault {
    /// q or q̇ contains NaN or ±∞.
    NonFiniteMeasurement,
    /// dt ≤ 0 or not finite.
    BadTimeStep,
}

impl fmt::Display for TickFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            TickFault::NonFiniteMeasurement => "measurement is not finite",
            TickFault::BadTimeStep => "time step is not positive and finite",
        })
    }
}

/// A tick that could not run the law, with the safe command to apply instead: σ is held, the
/// reference stops (σ̇ = 0), and the torque is gravity compensation with velocity damping at
/// the last good measurement, inside the limits.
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

/// Why a tracker could not be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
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
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ConfigError::RobotMismatch { robot, table } => write!(
                f,
                "table was planned for robot {table:#010x}, this robot is {robot:#010x}"
            ),
            ConfigError::InvalidParameter => {
                f.write_str("a gain or limit is negative or not finite")
            }
        }
    }
}

/// The tracker: a validated table, the model, the gains and the state (σ, σ̇, γ).
///
/// Its size is fixed by `T`, `N` and `R`; it never allocates.
pub struct Tracker<'a, T: Real, R: Robot<T, N>, const N: usize> {
    robot: R,
    table: Table<'a, T, N>,
    config: TrackerConfig<T, N>,
    sigma: T,
    sigma_dot: T,
    gamma: T,
    cursor: Cursor,
    finished: bool,
    last_good: Measurement<T, N>,
    empty_bound_ticks: u32,
    _scalar: PhantomData<T>,
}

impl<'a, T: Real, R: Robot<T, N>, const N: usize> Tracker<'a, T, R, N> {
    /// Builds a tracker at σ = 0 at rest, refusing a table planned for another robot or
    /// unusable gains.
    pub fn new(
        robot: R,
        table: Table<'a, T, N>,
        config: TrackerConfig<T, N>,
    ) -> Result<Self, ConfigError> {
        const { assert!(N > 0) };
        if robot.fingerprint() != table.fingerprint() {
            return Err(ConfigError::RobotMismatch {
                robot: robot.fingerprint(),
                table: table.fingerprint(),
            });
        }
        let tg = &config.transversal;
        let nonneg = |v: &JointVector<T, N>| v.iter().all(|x| x.finite() && *x >= T::zero());
        let ok_scalar = |x: T| x.finite() && x >= T::zero();
        let valid = nonneg(&config.kp)
            && nonneg(&config.kv)
            && nonneg(&tg.k_perp)
            && [
                config.xi_sc,
                config.xi_fb,
                tg.kappa_low,
                tg.dls_threshold,
                tg.dls_damping,
                config.end_tolerance,
            ]
            .into_iter()
            .all(ok_scalar)
            && config.gamma_min > T::zero()
            && config.gamma_min <= T::one()
            && config.limits.is_valid();
        if !valid {
            return Err(ConfigError::InvalidParameter);
        }
        let start = table.row(0).map_or(JointVector::zeros(), |r| r.f);
        Ok(Tracker {
            robot,
            table,
            config,
            sigma: T::zero(),
            sigma_dot: T::zero(),
            gamma: T::one(),
            cursor: Cursor::new(),
            finished: false,
            last_good: Measurement {
                q: start,
                qd: JointVector::zeros(),
            },
            empty_bound_ticks: 0,
            _scalar: PhantomData,
        })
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
    /// The model used by the law.
    pub fn robot(&self) -> &R {
        &self.robot
    }
    /// The configuration.
    pub fn config(&self) -> &TrackerConfig<T, N> {
        &self.config
    }
    /// True once σ reached s_f.
    pub fn is_finished(&self) -> bool {
        self.finished
    }

    /// One control period: measurement in, torque out.
    ///
    /// Bounded work: one cursor step (≤ 4 rows walked, else a bisection of ⌈log₂ rows⌉ steps),
    /// one evaluation of the model's dynamics, kinematics and Jacobian, one N×N inverse, and
    /// O(N³) arithmetic for (47) and the empty-bounds rule. No allocation, no panic. The
    /// returned torque is finite and inside this tick's limits; on bad input an error carries
    /// the safe command (see [`TickError`]).
    pub fn tick(&mut self, m: &Measurement<T, N>, dt: T) -> Result<Command<T, N>, TickError<T, N>> {
        let finite = m.q.iter().chain(m.qd.iter()).all(|x| x.finite());
        if !finite {
            return Err(self.refuse(TickFault::NonFiniteMeasurement));
        }
        if !(dt.finite() && dt > T::zero()) {
            return Err(self.refuse(TickFault::BadTimeStep));
        }
        self.last_good = *m;
        let (lower, upper) = self.config.limits.at(&m.qd);
        if self.finished {
            return Ok(self.hold(m, &lower, &upper));
        }
        let cfg = self.config;
        let Some(path) = self.cursor.sample(&self.table, self.sigma) else {
            return Err(self.refuse(TickFault::NonFiniteMeasurement));
        };
        let model = self.robot.dynamics(&m.q, &m.qd);

        // References (43)–(45), with the transversal term (41)/(42) in PTVC.
        let transversal = if cfg.mode == Mode::Ptvc {
            let x = self.robot.tool_position(&m.q);
            let jac = self.robot.position_jacobian(&m.q);
            let x_r = if path.frame.curvature < cfg.transversal.kappa_low {
                self.robot.tool_position(&path.f)
            } else {
                path.anchor
            };
            transversal_velocity(&x, &jac, &path.frame, &path.anchor, &x_r, &cfg.transversal)
        } else {
            JointVector::zeros()
        };
        let qd_r = path.df * self.sigma_dot + transversal;
        let law = parametrise(
            &model,
            &path.df,
            &path.ddf,
            self.sigma_dot,
            &m.q,
            &m.qd,
            &path.f,
            &qd_r,
            &cfg.kp,
            &cfg.kv,
        );

        // σ̈ from (47)–(50).
        let bounds = acceleration_bounds(&law, &lower, &upper);
        let mut bounds_empty = false;
        let (sigma_ddot, saturated) = match cfg.mode {
            Mode::TrajectoryTracking => (path.s_ddot, false),
            Mode::Ptvc | Mode::Pvc => {
                let g2 = self.gamma * self.gamma;
                let u_r = velocity_feedback(self.gamma, path.s_dot, self.sigma_dot, cfg.xi_fb)
                    + g2 * path.s_ddot;
                if bounds.is_empty() {
                    bounds_empty = true;
                    self.empty_bound_ticks = self.empty_bound_ticks.saturating_add(1);
                    (least_violation(&law, &lower, &upper), true)
                } else {
                    let s = saturate(u_r, bounds.lower, bounds.upper);
                    (s, s != u_r)
                }
            }
        };
        let (torque, torque_clipped) = clip(&law.torque(sigma_ddot), &lower, &upper);

        // γ (48), then σ̇, σ over the tick (σ̈ held, σ̇ ≥ 0).
        let gamma_rate = scaling_rate(self.gamma, path.s_dot, self.sigma_dot, saturated, cfg.xi_sc);
        self.gamma = (self.gamma + gamma_rate * dt)
            .max(cfg.gamma_min)
            .min(T::one());
        let diagnostics = Diagnostics {
            sigma: self.sigma,
            sigma_dot: self.sigma_dot,
            sigma_ddot,
            gamma: self.gamma,
            s_dot_nominal: path.s_dot,
            bounds,
            bounds_empty,
            torque_clipped,
            transversal,
            empty_bound_ticks: self.empty_bound_ticks,
        };
        let status = self.advance(sigma_ddot, dt);
        Ok(Command {
            torque,
            status,
            diagnostics,
        })
    }

    fn advance(&mut self, sigma_ddot: T, dt: T) -> Status {
        let half = T::of(0.5);
        let next_dot = (self.sigma_dot + sigma_ddot * dt).max(T::zero());
        let next = self.sigma + half * (self.sigma_dot + next_dot) * dt;
        let s_f = self.table.path_length();
        if next >= s_f - self.config.end_tolerance {
            self.sigma = s_f;
            self.sigma_dot = T::zero();
            self.finished = true;
            Status::Finished
        } else {
            self.sigma = next.max(T::zero());
            self.sigma_dot = next_dot;
            Status::Tracking
        }
    }

    /// After the end: computed torque (36) to the end point f(s_f) with q̇_r = q̈_r = 0.
    fn hold(
        &mut self,
        m: &Measurement<T, N>,
        lower: &JointVector<T, N>,
        upper: &JointVector<T, N>,
    ) -> Command<T, N> {
        let end = self.table.row(self.table.rows() - 1).map_or(m.q, |r| r.f);
        let model = self.robot.dynamics(&m.q, &m.qd);
        let zero = JointVector::zeros();
        let cfg = &self.config;
        let tau = crate::control::computed_torque(
            &model, &m.q, &m.qd, &end, &zero, &zero, &cfg.kp, &cfg.kv,
        );
        let (torque, torque_clipped) = clip(&tau, lower, upper);
        Command {
            torque,
            status: Status::Holding,
            diagnostics: self.idle_diagnostics(torque_clipped),
        }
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
            empty_bound_ticks: self.empty_bound_ticks,
        }
    }

    /// The safe command on bad input: hold σ, stop the reference, gravity compensation with
    /// velocity damping K_v at the last good measurement, clipped to the limits at rest.
    fn refuse(&mut self, fault: TickFault) -> TickError<T, N> {
        self.sigma_dot = T::zero();
        let good = self.last_good;
        let gravity = self.robot.gravity(&good.q);
        let tau = gravity - self.config.kv.component_mul(&good.qd);
        let (lower, upper) = self.config.limits.at(&good.qd);
        let (torque, torque_clipped) = clip(&tau, &lower, &upper);
        let status = if self.finished {
            Status::Holding
        } else {
            Status::Tracking
        };
        TickError {
            fault,
            safe: Command {
                torque,
                status,
                diagnostics: self.idle_diagnostics(torque_clipped),
            },
        }
    }
}

/// Clips τ into [lower, upper] per joint with `max`/`min` (NaN-free for finite bounds); also
/// replaces a non-finite τ_i by 0 clipped. Returns whether anything changed.
fn clip<T: Real, const N: usize>(
    tau: &JointVector<T, N>,
    lower: &JointVector<T, N>,
    upper: &JointVector<T, N>,
) -> (JointVector<T, N>, bool) {
    let mut clipped = false;
    let out = JointVector::from_fn(|i, _| {
        let t = if tau[i].finite() { tau[i] } else { T::zero() };
        let c = t.max(lower[i]).min(upper[i]);
        clipped |= c != tau[i];
        c
    });
    (out, clipped)
}
