//! Re-planning the rest of the path on the way: the time-optimal problem (32)–(34) solved
//! again from the current row to the end, with the model the tracker has now (adapted, see
//! [`crate::adaptation`]) and the actuators' own limit law, so that the nominal ṡ(s) itself
//! fits the robot instead of being scaled down by (48) after it saturates.
//!
//! The method is reachability on the table's grid, with the discretisation of (34) the host's
//! planner uses: β linear and α = s̈ constant on each interval, the torque (29) within the
//! limits at *both* ends of every interval (where α jumps), so that with the same model and
//! limits the re-plan is the plan:
//!
//! - **Backward pass**, from the end (β = 0) towards σ: the set of β_k from which the end can
//!   still be reached within the limits is an interval [lo_k, hi_k]. Given [lo_k+1, hi_k+1],
//!   it is the projection onto β of the polygon in (α, β) cut out by the 4N torque constraints
//!   (29)–(31) at s_k (with β_k) and at s_k+1 (with β_k + 2Δ_k α), and
//!   lo_k+1 ≤ β + 2Δ_k α ≤ hi_k+1 — found exactly by eliminating α (Fourier–Motzkin: every
//!   pair of an upper and a lower bound on α gives one bound on β). Only hi_k is stored, in
//!   the profile buffer; lo_k+1 and row k+1's constraints are carried along.
//! - **Forward pass**, from a row just ahead of σ: the largest α both ends' limits allow at
//!   β_k, capped so that β_k+1 ≤ hi_k+1. It overwrites hi_k+1 with the new β_k+1.
//!
//! Each row costs one evaluation of the model's dynamics and gravity (each row's constraints
//! serve two intervals) and O(N²) arithmetic; with the model's error, three evaluations of
//! the momentum regressor and 2N quadratic forms in the P parameters more, and twice the
//! constraints to eliminate α from.
//! The work is done a few rows at a time outside the control tick
//! ([`crate::Tracker::background`]), in the time the firmware's idle loop has between ticks;
//! the tick only reads the profile, two scalars per interval.
//!
//! Velocity-dependent limits (the back-EMF law of Section 7.2) and a model's viscous friction
//! D f′ṡ (31) enter the torque through √β, which makes (34) non-convex. They are linearised
//! conservatively: where √β enters a constraint with a positive coefficient it is replaced by
//! its tangent at a reference β_r, which lies above √β everywhere; where the coefficient is
//! negative the term is dropped (it only helps). The backward pass starts from β_r = the
//! previous plan's β (at least the table's) and, where the row's bound comes out well away
//! from it, takes the tangent again at that bound (see `Replanner::backward`); the bound it
//! stores is that tangent's point. The lower end of each row's set is found again with both
//! rows' tangents at the lower ends. The forward pass takes row k's tangent at β_k, and row
//! k+1's at the stored bound and then again at the β_k+1 it reaches (`Replanner::forward`).
//! Every tangent is on the safe side, so the plan is exact for constant limits without
//! friction, exact where the passes' tangent points are the profile, and on the safe side
//! otherwise.
//!
//! With adaptation the model is an estimate, and what the data have not shown yet (the
//! inertias while the load is identified at rest, a parameter the poses so far hardly load)
//! is still the prior's guess. The plan then keeps clear of that error
//! ([`ReplanConfig::uncertainty`], [`ModelError`]): the motion's coefficients Γ1 and Γ2 of
//! (30)–(31) are taken at their worst within k standard deviations of the estimate, each
//! deviation √(yᵀ P y) from its regressor row y and the estimator's covariance P, so that
//! Γ1 α becomes Γ1 α ± k σ(Γ1) |α| (two linear constraints, one per sign of α) and Γ2 β becomes
//! (Γ2 ± k σ(Γ2)) β. Both vanish at rest: a row the model can hold stays one the plan can
//! pass. As the estimate is learnt the deviations shrink and the plan speeds up again.

use crate::adaptation::Estimator;
use crate::limits::TorqueLimits;
use crate::robot::{JointVector, Robot, MAX_PARAMETERS};
use crate::scalar::Real;
use crate::table::{Row, Table};
use nalgebra::SMatrix;

/// Rows between σ's interval and the first row a new plan changes: the forward pass must
/// be ahead of σ before the tracker reaches the rows it rewrites.
pub const MARGIN: usize = 4;

/// Most re-linearisations of a row's √β terms in the backward pass (see `Replanner::backward`).
const TANGENT_STEPS: usize = 3;

/// Most re-linearisations at the lower end of a row's set in the backward pass. Each step can
/// only lower it (its set holds, being a tangent's), and the second takes the tangent at the
/// lower end the first found. Not derived as TANGENT_STEPS is: on gen-2-0257-0 one step gives
/// the same plan (1.6264 s, `tests/tests/replan.rs`).
const LOWER_STEPS: usize = 2;

/// Most work one row of the backward pass counts against [`Replanner::run`]'s budget: its
/// elimination, three more with the tangent taken again, one at the bound, and either one for
/// each tangent taken again at the set's lower end or one with the row's own limits where the
/// end cannot be reached. A period's work, and so its time, stays bounded by the budget; such
/// a plan only takes more periods.
pub const MAX_ROW_WORK: usize = TANGENT_STEPS + 2 + LOWER_STEPS;

/// How the rest of the path is re-planned ([`crate::tracker::Extensions::replan`]).
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ReplanConfig<T> {
    /// Largest ratio of the re-planned path speed to the table's at any row. 1: never faster
    /// than the plan, which may carry speed limits (joint speeds, the process) that the table
    /// does not record; above 1 a lighter robot than the model may go faster than planned.
    pub max_speedup: T,
    /// Fraction of each joint's torque headroom — its limit beyond the holding torque G(f(s)),
    /// the part the motion may spend — that the re-plan uses; the rest is left to the
    /// feedback of (36). 1: all of it, as the paper's plan does, leaving the saturation to
    /// (47) and (48). Where G itself is beyond a limit (a point the arm cannot hold) there is
    /// no headroom to keep, and that limit is used as it is, so no reserve makes a path the
    /// model can follow infeasible.
    pub reserve: T,
    /// Rows a board re-plans per control period, between ticks ([`crate::Tracker::background`]
    /// is called with it by the simulated board and the firmware): a plan of the rest of the
    /// path takes about 2 × rows left / rows_per_period periods. A row whose speed-dependent
    /// limits are linearised again counts as several ([`MAX_ROW_WORK`] at most), so that a
    /// period's work stays within rows_per_period + [`MAX_ROW_WORK`] − 1 rows' worth.
    pub rows_per_period: u32,
    /// Standard deviations of the model's error the re-plan keeps clear of the limits, with
    /// adaptation ([`ModelError`]): the motion's coefficients of a row's torque (29), Γ1 and
    /// Γ2, are taken at their worst within this many of their deviations (G is not: a margin
    /// that stays at rest would stop the plan wherever the arm holds little less than a
    /// limit). The parameters the data have not yet shown (the inertias at rest) keep their
    /// prior's deviation, and the plan keeps that torque free until they are learnt. With a
    /// margin each elimination pairs about four times the constraints: the work of a row
    /// (what `rows_per_period` counts) costs about three times the instructions.
    /// 0: plan with the estimate as if it were exact.
    pub uncertainty: T,
}

impl<T: Real> ReplanConfig<T> {
    /// Never faster than the table, all of the torque, 16 rows per period, the model taken as
    /// exact (no uncertainty margin).
    pub fn standard() -> Self {
        ReplanConfig { max_speedup: T::one(), reserve: T::one(), rows_per_period: 16, uncertainty: T::zero() }
    }

    /// True when the numbers are usable: max_speedup finite and positive, reserve in (0, 1],
    /// uncertainty finite and not negative.
    pub fn is_valid(&self) -> bool {
        self.max_speedup.finite()
            && self.max_speedup > T::zero()
            && self.reserve.finite()
            && self.reserve > T::zero()
            && self.reserve <= T::one()
            && self.uncertainty.finite()
            && self.uncertainty >= T::zero()
    }
}

/// What the re-plan knows of the error of the model it plans with: the adaptation's estimator
/// (its covariance and the part of its estimate the model has not taken) and its trust
/// ([`Estimator::model_deviation`]).
#[derive(Clone, Copy, Debug)]
pub struct ModelError<'e, T: Real, const N: usize> {
    /// The estimator whose estimate the model is.
    pub estimator: &'e Estimator<T, N>,
    /// How far the model has taken the estimate ([`Estimator::trust`]).
    pub trust: T,
}

impl<T: Real, const N: usize> ModelError<'_, T, N> {
    /// Deviations of (Γ1, Γ2) of (30)–(31) at a row of the path, per joint, from their
    /// regressor rows ([`path_regressors`]).
    fn deviations<R: Robot<T, N>>(&self, robot: &R, row: &Row<T, N>) -> [JointVector<T, N>; 2] {
        let deviation = |y: &SMatrix<T, N, MAX_PARAMETERS>| {
            JointVector::from_fn(|i, _| self.estimator.model_deviation(&y.row(i).transpose(), self.trust))
        };
        let [ya, yb] = path_regressors(robot, row);
        [deviation(&ya), deviation(&yb)]
    }
}

/// The regressors of Γ1 = M f′ and Γ2 = M f″ + C(f, f′) f′ of (30)–(31) at a row, column j
/// for θ_j ([`Robot::parameters`]), from the momentum regressor
/// ([`crate::robot::MomentumRegressor`]):
/// M f′ is the momentum at q̇ = f′, and Γ2 = d(M f′)/ds − ½ f′ᵀ (∂M/∂q_i) f′, the derivative
/// along the path a difference over h (a hundredth of a radian of the fastest joint) and the
/// second term the drift at f′ less the drift at rest. Three evaluations of the regressor.
fn path_regressors<R: Robot<T, N>, T: Real, const N: usize>(
    robot: &R,
    row: &Row<T, N>,
) -> [SMatrix<T, N, MAX_PARAMETERS>; 2] {
    let h = T::of(1e-2) / row.df.amax().larger(T::of(1e-6));
    let at = robot.momentum_regressor(&row.f, &row.df);
    let ahead = robot.momentum_regressor(&(row.f + row.df * h), &(row.df + row.ddf * h));
    let rest = robot.momentum_regressor(&row.f, &JointVector::zeros());
    let gamma2 = (ahead.momentum - at.momentum) / h - (at.drift - rest.drift);
    [at.momentum, gamma2]
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase<T> {
    /// Nothing to do until the model or the limits change.
    Idle,
    /// Row `k` is next; [lo, hi] is row k+1's set.
    Backward { k: usize, lo: T, hi: T },
    /// Row `k` holds the new β_k; β_k+1 is next.
    Forward { k: usize },
}

/// The re-planned profile β̂_k = ṡ² at the table's rows (at most `P` of them) and the state of
/// the re-plan under way. `P = 0` holds nothing: re-planning is then unavailable.
#[derive(Clone, Copy, Debug)]
pub struct Replanner<T: Real, const N: usize, const P: usize> {
    /// β̂_k for rows below `valid_to`; hi_k of the backward pass under way above it.
    profile: [T; P],
    /// Rows `0..valid_to` hold a profile the tracker may follow.
    valid_to: usize,
    phase: Phase<T>,
    /// The constraints of the row next to the pass's (k+1 backward, k forward), if known.
    carried: Option<RowConstraints<T, N>>,
    /// The model or the limits changed since the last plan started.
    dirty: bool,
    plans: u32,
    /// Backward passes completed: from then on a plan's forward pass is under way, and the
    /// rows below `valid_to` hold its profile.
    backward_passes: u32,
    infeasible_rows: u32,
}

impl<T: Real, const N: usize, const P: usize> Replanner<T, N, P> {
    /// A replanner that holds no profile (the tracker follows the table).
    pub fn unused() -> Self {
        Replanner {
            profile: [T::zero(); P],
            valid_to: 0,
            phase: Phase::Idle,
            carried: None,
            dirty: false,
            plans: 0,
            backward_passes: 0,
            infeasible_rows: 0,
        }
    }

    /// A replanner holding the table's own profile, a first plan due; `None` if the table
    /// has more rows than `P` (or cannot be read).
    pub fn new(table: &Table<'_, T, N>) -> Option<Self> {
        let mut r = Self::unused();
        r.start_from(table).then_some(r)
    }

    /// Takes the table's own profile, in place, a first plan due; false (and unused) if the
    /// table has more rows than `P` (or cannot be read).
    pub fn start_from(&mut self, table: &Table<'_, T, N>) -> bool {
        // Everything but the profile, which is overwritten below.
        self.valid_to = 0;
        self.phase = Phase::Idle;
        self.carried = None;
        self.dirty = false;
        self.plans = 0;
        self.backward_passes = 0;
        self.infeasible_rows = 0;
        let rows = table.rows();
        if rows > P {
            return false;
        }
        for k in 0..rows {
            let (Some(row), Some(slot)) = (table.row(k), self.profile.get_mut(k)) else {
                self.valid_to = 0;
                return false;
            };
            *slot = row.b.larger(T::zero());
        }
        self.valid_to = rows;
        self.dirty = true;
        true
    }

    /// True when the replanner holds a profile ([`Replanner::new`], [`Replanner::start_from`]);
    /// [`Replanner::run`] does nothing otherwise.
    pub fn in_use(&self) -> bool {
        self.valid_to > 0 || self.phase != Phase::Idle
    }
    /// True while a plan is under way.
    pub fn busy(&self) -> bool {
        self.phase != Phase::Idle
    }
    /// Completed plans.
    pub fn plans(&self) -> u32 {
        self.plans
    }
    /// Backward passes completed: a plan begun after the count was n covers the rows its
    /// forward pass has reached once it is n + 1, the forward pass then running ahead from
    /// the first row it changes.
    pub fn backward_passes(&self) -> u32 {
        self.backward_passes
    }
    /// Rows where the model could not reach the end from any speed within its limits; the
    /// plan keeps to the row's own limits there.
    pub fn infeasible_rows(&self) -> u32 {
        self.infeasible_rows
    }
    /// The model or the limits changed: the next [`Replanner::run`] after the plan under way
    /// starts a new one.
    pub fn invalidate(&mut self) {
        self.dirty = true;
    }

    /// Abandons the plan under way and starts a new one at the next [`Replanner::run`]: for a
    /// tracker holding still at the start, which follows no row yet (the rows a backward pass
    /// has reached hold its bounds, not a profile, until the new plan's forward pass).
    pub fn restart(&mut self) {
        self.phase = Phase::Idle;
        self.carried = None;
        self.dirty = true;
    }

    /// β̂_k, if the profile covers row k.
    pub fn beta(&self, k: usize) -> Option<T> {
        if k < self.valid_to {
            self.profile.get(k).copied()
        } else {
            None
        }
    }

    /// (s_k, β̂_k, s̈ = (β̂_k+1 − β̂_k) / 2Δ_k) of interval `k`, if the profile covers it.
    #[inline]
    pub fn interval(&self, table: &Table<'_, T, N>, k: usize) -> Option<(T, T, T)> {
        if k + 1 >= self.valid_to {
            return None;
        }
        let (b0, b1) = (*self.profile.get(k)?, *self.profile.get(k + 1)?);
        let (s0, s1) = (table.s(k)?, table.s(k + 1)?);
        let h = s1 - s0;
        if !(h > T::zero()) {
            return None;
        }
        Some((s0, b0, (b1 - b0) / (T::of(2.0) * h)))
    }

    /// The nominal (ṡ, s̈) at σ in interval `k` ((35): β linear on the interval), if the
    /// profile covers it.
    #[inline]
    pub fn nominal(&self, table: &Table<'_, T, N>, k: usize, sigma: T) -> Option<(T, T)> {
        let (s0, b0, a) = self.interval(table, k)?;
        let b = (b0 + T::of(2.0) * a * (sigma - s0)).larger(T::zero());
        Some((b.square_root(), a))
    }

    /// Up to `budget` rows of re-planning with `robot` and `limits`; rows up to `first` keep
    /// the last plan (the tracker, in interval `here`, passes `here + MARGIN`; holding at
    /// rest at the start, 0). A row of the backward pass whose speed-dependent limits are
    /// linearised again counts once per elimination (at most [`MAX_ROW_WORK`]), so the budget
    /// bounds the work, not only the rows. Before each row it asks `more` whether there is
    /// time for it (`|| true` for none): a caller with a deadline (the firmware, within its
    /// period) stops the work there, and the next call goes on where this one stopped.
    /// Returns the work done. A new plan starts when the last one is complete and the model
    /// or the limits changed since it started.
    #[allow(clippy::too_many_arguments)]
    pub fn run<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        table: &Table<'_, T, N>,
        limits: &TorqueLimits<T, N>,
        config: &ReplanConfig<T>,
        error: Option<ModelError<'_, T, N>>,
        first: usize,
        budget: usize,
        mut more: impl FnMut() -> bool,
    ) -> usize {
        let uncertain = error.map(|e| (e, config.uncertainty));
        let rows = table.rows();
        if !self.in_use() {
            return 0;
        }
        let mut done = 0;
        while done < budget && more() {
            match self.phase {
                Phase::Idle => {
                    // Nothing left to plan if σ is within the margin of the end.
                    if !self.dirty || first + 1 >= rows {
                        break;
                    }
                    self.dirty = false;
                    let last = rows - 1;
                    if let Some(b) = self.profile.get_mut(last) {
                        *b = T::zero();
                    }
                    self.carried = table.row(last).map(|row| {
                        RowConstraints::new(robot, limits, &row, T::zero(), config.reserve, uncertain)
                    });
                    self.phase = Phase::Backward { k: last - 1, lo: T::zero(), hi: T::zero() };
                }
                Phase::Backward { k, lo, hi } => {
                    done += self.backward(robot, table, limits, config, uncertain, first, k, lo, hi);
                }
                Phase::Forward { k } => {
                    done += self.forward(robot, table, limits, config, uncertain, k);
                }
            }
        }
        done
    }

    /// One row of the backward pass; returns its work, the eliminations it did (one, and up to
    /// [`MAX_ROW_WORK`] where the row is linearised again).
    #[allow(clippy::too_many_arguments)]
    fn backward<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        table: &Table<'_, T, N>,
        limits: &TorqueLimits<T, N>,
        config: &ReplanConfig<T>,
        uncertain: Option<(ModelError<'_, T, N>, T)>,
        first: usize,
        k: usize,
        lo_next: T,
        hi_next: T,
    ) -> usize {
        let (Some(row), Some(s_next), Some(&old), Some(next)) =
            (table.row(k), table.s(k + 1), self.profile.get(k), self.carried)
        else {
            // An unreadable table: give up this plan, keep what was valid.
            self.phase = Phase::Idle;
            return 1;
        };
        let delta = s_next - row.s;
        let b_table = row.b.larger(T::zero());
        let cap = config.max_speedup * config.max_speedup * b_table;
        let mut this =
            RowConstraints::new(robot, limits, &row, old.larger(b_table), config.reserve, uncertain);
        let two_delta = T::of(2.0) * delta;
        let reach = Some((lo_next, hi_next));
        let mut range = Interval { this: &this, next: &next, two_delta }.beta_range(reach, cap);
        let mut work = 1;
        if !this.is_linear() {
            // The tangent at β_r overstates the √β terms by loss (√β_r − √β)² / (2 √β_r) at
            // β, which near rest is loss √β_r / 2. Where the row's bound lies well below β_r
            // (an arm heavier than the model, a drive weaker than the plan's), that alone can
            // leave no headroom to move off rest, and a plan that stops short of the end would
            // stay that way, every new plan linearised about the same β_r. So the tangent is
            // taken again at the bound found (or nearer rest if there is none): exact there,
            // so every β_k feasible before stays feasible and the bound only rises. Where the
            // bound came out well above the tangent's point, the tangent overstates √β there
            // too and the bound is low by that; it is taken again at the new bound, and the
            // bound rises again, as Newton's steps on a concave function do (on gen-2-0257-0,
            // before the lower ends below, a tracker's re-plan at σ = 0 went from 1.7806 to
            // 1.7790 s). A few
            // steps, none of them a new model evaluation. Within 0.9 β_r … β_r / 0.9: there
            // the tangent's excess at the bound, loss (√β_r − √β)² / (2 √β_r), is under 0.15%
            // of loss √β_r, nothing to gain. At most 16× nearer rest a step (√β_r 4× smaller), so
            // TANGENT_STEPS = 3 bring the excess near rest from loss √β_r / 2 to 1/64 of it.
            for _ in 0..TANGENT_STEPS {
                let (beta_ref, hi) = (this.beta_ref, range.map_or(T::zero(), |(_, hi)| hi));
                let near = hi >= T::of(0.9) * beta_ref && T::of(0.9) * hi <= beta_ref;
                if near || beta_ref <= T::of(1e-6) {
                    break;
                }
                this = this.about(if hi > beta_ref { hi } else { hi.larger(beta_ref * T::of(1.0 / 16.0)) });
                range = Interval { this: &this, next: &next, two_delta }.beta_range(reach, cap);
                work += 1;
            }
            // The forward pass linearises row k at the bound stored for it; the bound is made
            // that linearisation's point, so that both passes see the same constraints (the
            // bound from any other tangent would not be one the forward pass can keep to).
            if let Some((_, hi)) = range.filter(|&(_, hi)| hi != this.beta_ref) {
                this = this.about(hi);
                range = Interval { this: &this, next: &next, two_delta }
                    .beta_range(reach, cap)
                    .map(|(lo, top)| (lo.smaller(hi), top.smaller(hi)));
                work += 1;
            }
        }
        // The set's lower end, the least speed from which the end can still be reached: both
        // rows' tangents, at their bounds, overstate the √β terms at lower speeds and so raise
        // it. On gen-2-0257-0 the rows after the line meets the arc came to need β ≥ 4.4 where
        // the planner's profile crosses at 1.5, the row before them found no β at all, and the
        // plan kept to that row's own limits with its tangent near rest: a bound of 0.37 and
        // a plan 9.7% slower than t*_true. So both tangents are taken again at the lower ends
        // (this row's, and the next row's lo_k+1). Each set holds, being a tangent's, and
        // where they overlap every β_k in their union is feasible, so the lower end is kept
        // from the new set only then. The bound and its tangent are unchanged.
        if !(this.is_linear() && next.is_linear()) {
            let low_next = next.about(lo_next.larger(T::zero()));
            for _ in 0..LOWER_STEPS {
                let Some((lo, hi)) = range else { break };
                if !(lo > T::zero()) {
                    break;
                }
                let low = this.about(lo);
                work += 1;
                let pair = Interval { this: &low, next: &low_next, two_delta };
                match pair.beta_range(reach, cap) {
                    Some((lower, top)) if top >= lo && lower < lo => range = Some((lower, hi)),
                    _ => break,
                }
            }
        }
        let (lo, hi) = match range {
            Some(range) => range,
            None => {
                // The model cannot reach the end from this row within its limits: keep to
                // the interval's own limits (the law's (47) and (48) take what follows).
                self.infeasible_rows = self.infeasible_rows.saturating_add(1);
                work += 1;
                Interval { this: &this, next: &next, two_delta }
                    .beta_range(None, cap)
                    .unwrap_or((T::zero(), cap))
            }
        };
        let start = k <= first;
        let value = if start { old.smaller(hi) } else { hi };
        if let Some(b) = self.profile.get_mut(k) {
            *b = value;
        }
        if start {
            // Rows below k keep the last plan; the forward pass continues from β_k.
            self.valid_to = k + 1;
            // Linearised at the speed the forward pass leaves from, where it is then exact.
            self.carried = Some(this.about(value));
            self.phase = Phase::Forward { k };
            self.backward_passes = self.backward_passes.saturating_add(1);
        } else {
            self.valid_to = k;
            self.carried = Some(this);
            self.phase = Phase::Backward { k: k - 1, lo, hi };
        }
        work
    }

    /// One row of the forward pass: β_k+1 from β_k. Returns its work: one, and one more for
    /// each tangent taken again.
    fn forward<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        table: &Table<'_, T, N>,
        limits: &TorqueLimits<T, N>,
        config: &ReplanConfig<T>,
        uncertain: Option<(ModelError<'_, T, N>, T)>,
        k: usize,
    ) -> usize {
        let rows = table.rows();
        let (Some(s_k), Some(next_row), Some(&b), Some(&hi_next), Some(this)) =
            (table.s(k), table.row(k + 1), self.profile.get(k), self.profile.get(k + 1), self.carried)
        else {
            self.phase = Phase::Idle;
            return 1;
        };
        let two_delta = T::of(2.0) * (next_row.s - s_k);
        // Row k's limits are met at β_k alone: linearised there, they are exact.
        let this = this.about(b);
        // Row k+1's at the backward pass's bound first, where both passes then see the same
        // constraints; β_k+1 does not exceed it.
        let mut next = RowConstraints::new(robot, limits, &next_row, hi_next, config.reserve, uncertain);
        let reach = (hi_next - b) / two_delta;
        let mut alpha = Interval { this: &this, next: &next, two_delta }.alpha_max(b).smaller(reach);
        let mut work = 1;
        // Far below the bound that tangent overstates the √β terms by loss (√β_r − √β)² / (2 √β_r)
        // at the β_k+1 reached, up to loss √β_r / 2 near rest: on a stretch where the limits
        // leave little beyond holding the arm, enough to forbid any speed-up, and a pass that
        // came down to rest there would stay at rest for good (a plan the tracker stops in).
        // The tangent at the β_k+1 reached is exact there, so the α found stays feasible and
        // the next α, the largest under that tangent, is no smaller; every tangent lies above
        // √β, so each α is safe. Below 0.9 β_r, at most TANGENT_STEPS times, as the backward
        // pass does.
        if !next.is_linear() {
            for _ in 0..TANGENT_STEPS {
                let reached = (b + two_delta * alpha).larger(T::zero());
                if reached >= T::of(0.9) * next.beta_ref {
                    break;
                }
                let closer = next.about(reached);
                let better = Interval { this: &this, next: &closer, two_delta }.alpha_max(b).smaller(reach);
                work += 1;
                if !(better > alpha) {
                    break;
                }
                (alpha, next) = (better, closer);
            }
        }
        let last = k + 2 >= rows;
        let value = if last { T::zero() } else { (b + two_delta * alpha).larger(T::zero()) };
        if let Some(slot) = self.profile.get_mut(k + 1) {
            *slot = value;
        }
        self.carried = Some(next);
        if last {
            self.valid_to = rows;
            self.plans = self.plans.saturating_add(1);
            self.phase = Phase::Idle;
        } else {
            self.valid_to = k + 2;
            self.phase = Phase::Forward { k: k + 1 };
        }
        work
    }
}

/// One row's torque limits as constraints on (α, β) there: for joint i,
/// `alpha[i] α + upper_beta[i] β ≤ upper_rhs[i]` and `−alpha[i] α + lower_beta[i] β ≤ lower_rhs[i]`,
/// with the √β terms replaced by their tangent at `beta_ref`; the terms before that
/// replacement are kept, so that the row can be linearised again ([`RowConstraints::about`])
/// without evaluating the model again.
#[derive(Clone, Copy, Debug)]
struct RowConstraints<T: Real, const N: usize> {
    alpha: JointVector<T, N>,
    upper_beta: JointVector<T, N>,
    upper_rhs: JointVector<T, N>,
    lower_beta: JointVector<T, N>,
    lower_rhs: JointVector<T, N>,
    /// The β coefficient Γ2 of (31) and the headroom left on each side, before the tangent.
    gamma2: JointVector<T, N>,
    upper_room: JointVector<T, N>,
    lower_room: JointVector<T, N>,
    /// The coefficients of √β on each side (friction and the limits' speed loss), ≥ 0.
    up: JointVector<T, N>,
    down: JointVector<T, N>,
    /// k σ(Γ1) and k σ(Γ2) on the upper and the lower side: the α and β coefficients' worst
    /// errors within the [`ReplanConfig::uncertainty`], ≥ 0 (0 on a side without headroom).
    /// With a spread in α each side's constraint is two, one for either sign of α
    /// ([`Self::count`]).
    alpha_spread: [JointVector<T, N>; 2],
    spread: [JointVector<T, N>; 2],
    /// 2N, or 4N with a spread in α ([`Self::count`]).
    count: usize,
    beta_ref: T,
}

impl<T: Real, const N: usize> RowConstraints<T, N> {
    /// (29)–(31) at the row, with the limits' speed dependence and the model's friction
    /// linearised in β about `beta_ref` (see the module documentation).
    ///
    /// With a model's error and k = `uncertain.1` standard deviations, the motion's
    /// coefficients are taken at their worst within k of their deviations: Γ2 β + k σ(Γ2) β and
    /// Γ1 α + k σ(Γ1) |α| on either side — two linear constraints, one per sign of α. The
    /// holding torque G is the estimate's: its error does not vanish at rest, and a margin
    /// for it would stop the plan wherever the arm holds little less than a limit (on
    /// gen-1-0239-0 joint 2 holds 39.81 of 40 N m, 0.19 N m below its limit where G's
    /// deviation was 0.3 N m, and the arm stopped there sagged 2 m off the path). So a row
    /// the model can pass at some speed stays one the plan passes.
    fn new<R: Robot<T, N>>(
        robot: &R,
        limits: &TorqueLimits<T, N>,
        row: &Row<T, N>,
        beta_ref: T,
        headroom: T,
        uncertain: Option<(ModelError<'_, T, N>, T)>,
    ) -> Self {
        let d = robot.dynamics(&row.f, &row.df);
        let g = robot.gravity(&row.f);
        let friction = robot.friction_matrix(&row.f) * row.df;
        // Γ1 = M f′ (30); the β coefficient of Γ2 (31): M f″ + C(f, f′) f′.
        let gamma1 = d.mass * row.df;
        let gamma2 = d.mass * row.ddf + (d.bias - g - friction);
        let (lower, upper, loss) = limits.along_path(&row.df);
        // The share `headroom` of what the limit leaves beyond G; none to keep where G is beyond it.
        let keep = |h: T| if h > T::zero() { h * headroom } else { h };
        let (upper_room, lower_room) = ((upper - g).map(keep), (g - lower).map(keep));
        // Nor any uncertainty: there the arm passes only by its motion's torque, as the model
        // has it, and a plan kept off it would stop where the arm cannot be held.
        let (mut alpha_spread, mut spread) = ([JointVector::zeros(); 2], [JointVector::zeros(); 2]);
        if let Some((error, k)) = uncertain.filter(|&(_, k)| k > T::zero()) {
            let [da, db] = error.deviations(robot, row);
            for (side, room) in [upper_room, lower_room].iter().enumerate() {
                let held = room.map(|h| if h > T::zero() { k } else { T::zero() });
                alpha_spread[side] = da.component_mul(&held);
                spread[side] = db.component_mul(&held);
            }
        }
        // τ_i ≤ upper_i − loss_i √β:  Γ1 α + Γ2 β + (F_i + loss_i) √β ≤ upper_i − G_i, and
        // τ_i ≥ lower_i + loss_i √β:  −Γ1 α − Γ2 β + (loss_i − F_i) √β ≤ G_i − lower_i; a
        // negative coefficient of √β only helps and is dropped.
        let positive = |x: T| x.larger(T::zero());
        let linear = RowConstraints {
            alpha: gamma1,
            upper_beta: gamma2 + spread[0],
            upper_rhs: upper_room,
            lower_beta: spread[1] - gamma2,
            lower_rhs: lower_room,
            gamma2,
            upper_room,
            lower_room,
            up: (friction + loss).map(positive),
            down: (loss - friction).map(positive),
            alpha_spread,
            spread,
            count: if alpha_spread.iter().flat_map(|side| side.iter()).any(|&x| x > T::zero()) {
                4 * N
            } else {
                2 * N
            },
            beta_ref: T::zero(),
        };
        linear.about(beta_ref)
    }

    /// The same row linearised about `beta_ref` instead: √β ≤ √β_r / 2 + β / (2 √β_r), the
    /// tangent at β_r (kept off zero), which lies above √β and touches it at β_r.
    fn about(&self, beta_ref: T) -> Self {
        let beta_ref = beta_ref.larger(T::of(1e-6));
        let root = beta_ref.square_root();
        let (t0, t1) = (root * T::of(0.5), T::of(0.5) / root);
        RowConstraints {
            upper_beta: self.gamma2 + self.spread[0] + self.up * t1,
            upper_rhs: self.upper_room - self.up * t0,
            lower_beta: self.spread[1] - self.gamma2 + self.down * t1,
            lower_rhs: self.lower_room - self.down * t0,
            beta_ref,
            ..*self
        }
    }

    /// True when no constraint has a √β term: the row is exact whatever `beta_ref`.
    fn is_linear(&self) -> bool {
        self.up.iter().chain(self.down.iter()).all(|&x| x == T::zero())
    }

    /// The row's constraints: 2N, or 4N with a spread in α (each side once per sign of α).
    #[inline]
    fn count(&self) -> usize {
        self.count
    }

    /// The row's constraints N at a time, as vectors (c_α, c_β, rhs) of c_α α + c_β β' ≤ rhs at
    /// the row's β': group 0 the upper limits, 1 the lower ones, 2 and 3 both again with the
    /// spread in α of the other sign ([`Self::count`] / N groups).
    #[inline]
    fn group(&self, g: usize) -> (JointVector<T, N>, JointVector<T, N>, JointVector<T, N>) {
        let side = g % 2;
        let spread = if g < 2 { self.alpha_spread[side] } else { -self.alpha_spread[side] };
        if side == 0 {
            (self.alpha + spread, self.upper_beta, self.upper_rhs)
        } else {
            (spread - self.alpha, self.lower_beta, self.lower_rhs)
        }
    }

    /// Constraint `j` of [`Self::count`], entry j mod N of [`Self::group`] j / N (for the tests).
    #[cfg(test)]
    fn get(&self, j: usize) -> (T, T, T) {
        let (a, b, d) = self.group(j / N);
        let i = j % N;
        (a[i], b[i], d[i])
    }
}

/// The constraints of one interval [s_k, s_k+1] on (α, β_k): both rows' torque limits, row
/// k+1's at β_k+1 = β_k + 2Δα.
struct Interval<'c, T: Real, const N: usize> {
    this: &'c RowConstraints<T, N>,
    next: &'c RowConstraints<T, N>,
    two_delta: T,
}

/// An interval's constraints laid out once for the eliminations: both rows' groups of N
/// ([`RowConstraints::group`], row k+1's in terms of β_k; at most four a row) and the two
/// reach bounds.
struct Laid<T: Real, const N: usize> {
    groups: [(JointVector<T, N>, JointVector<T, N>, JointVector<T, N>); 8],
    len: usize,
    reach: [(T, T, T); 2],
    reach_len: usize,
}

impl<T: Real, const N: usize> Laid<T, N> {
    /// `f(c_α, c_β, rhs)` for every constraint c_α α + c_β β ≤ rhs.
    #[inline(always)]
    fn each(&self, mut f: impl FnMut(T, T, T)) {
        for (a, b, d) in self.groups.iter().take(self.len) {
            for i in 0..N {
                f(a[i], b[i], d[i]);
            }
        }
        for &(a, b, d) in self.reach.iter().take(self.reach_len) {
            f(a, b, d);
        }
    }
}

impl<T: Real, const N: usize> Interval<'_, T, N> {
    /// Both rows' torque limits at (α, β_k), row k+1's at β_k+1 = β_k + 2Δα, and with
    /// `reach = (lo, hi)` two more, lo ≤ β_k + 2Δα ≤ hi, laid out once ([`Laid`]).
    fn laid(&self, reach: Option<(T, T)>) -> Laid<T, N> {
        let zero = JointVector::zeros();
        let mut laid = Laid {
            groups: [(zero, zero, zero); 8],
            len: 0,
            reach: [(T::zero(), T::zero(), T::zero()); 2],
            reach_len: 0,
        };
        for (row, shifted) in [(self.this, false), (self.next, true)] {
            for g in 0..row.count() / N {
                let (a, b, d) = row.group(g);
                // c_α α + c_β (β + 2Δα) ≤ rhs for row k+1.
                let a = if shifted { a + b * self.two_delta } else { a };
                if let Some(slot) = laid.groups.get_mut(laid.len) {
                    *slot = (a, b, d);
                    laid.len += 1;
                }
            }
        }
        if let Some((lo, hi)) = reach {
            laid.reach = [(self.two_delta, T::one(), hi), (-self.two_delta, -T::one(), -lo)];
            laid.reach_len = 2;
        }
        laid
    }

    /// The β_k for which some α satisfies the constraints, 0 ≤ β_k ≤ `cap`, and with
    /// `reach = (lo, hi)` also lo ≤ β_k + 2Δα ≤ hi: α eliminated pairwise (Fourier–Motzkin).
    /// `None` if empty.
    fn beta_range(&self, reach: Option<(T, T)>, cap: T) -> Option<(T, T)> {
        let laid = self.laid(reach);
        let (mut lo, mut hi) = (T::zero(), cap);
        let tol = T::of(1e-5);
        let mut bound = |coef: T, rhs: T, scale: T| {
            if coef > tol * scale {
                hi = hi.smaller(rhs / coef);
            } else if coef < -tol * scale {
                lo = lo.larger(rhs / coef);
            } else if rhs < -tol * scale {
                // 0·β ≤ rhs < 0: empty.
                hi = -T::one();
            }
        };
        laid.each(|ap, bp, dp| {
            if ap == T::zero() {
                bound(bp, dp, bp.abs() + dp.abs());
            } else if ap > T::zero() {
                laid.each(|aq, bq, dq| {
                    if aq < T::zero() {
                        // ap α ≤ dp − bp β and aq α ≤ dq − bq β with aq < 0 meet iff
                        // (ap bq − aq bp) β ≤ ap dq − aq dp.
                        let coef = ap * bq - aq * bp;
                        let rhs = ap * dq - aq * dp;
                        bound(
                            coef,
                            rhs,
                            (ap * bq).abs() + (aq * bp).abs() + (ap * dq).abs() + (aq * dp).abs(),
                        );
                    }
                });
            }
        });
        (lo <= hi + tol * hi.abs().larger(T::one())).then(|| (lo, hi.larger(lo)))
    }

    /// The largest α both rows' torque limits allow at β_k (−∞-like if none bounds it above).
    fn alpha_max(&self, beta: T) -> T {
        let mut hi = T::of(1e30);
        self.laid(None).each(|a, b, d| {
            if a > T::zero() {
                hi = hi.smaller((d - b * beta) / a);
            }
        });
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::NaturalFrame;
    use crate::robot::Planar2;
    use nalgebra::{Vector2, Vector3};

    fn row() -> Row<f64, 2> {
        Row {
            s: 0.3,
            b: 2.0,
            a: 0.0,
            f: Vector2::new(0.4, 1.1),
            df: Vector2::new(0.8, -0.5),
            ddf: Vector2::new(0.3, 0.2),
            p: Vector3::zeros(),
            frame: NaturalFrame {
                tangent: Vector3::x(),
                normal: Vector3::y(),
                binormal: Vector3::z(),
                curvature: 0.0,
            },
        }
    }

    /// A row linearised again ([`RowConstraints::about`]) is the row linearised there from the
    /// start, bit for bit; and at every β its constraints are the true ones, with √β, or
    /// tighter — by exactly the tangent's excess loss (√β_r/2 + β/(2√β_r) − √β) ≥ 0, which is
    /// 0 at β_r.
    #[test]
    fn a_row_linearised_again_is_exact_at_its_point_and_conservative_elsewhere() {
        let robot = Planar2::<f64>::paper();
        let limits = TorqueLimits::BackEmf { stall: Vector2::new(45.0, 45.0), slope: Vector2::new(5.0, 5.0) };
        let r = row();
        let at_table = RowConstraints::new(&robot, &limits, &r, r.b, 0.95, None);
        assert!(!at_table.is_linear());
        for beta_ref in [1e-3, 0.1, 0.7, 2.0, 5.0] {
            let again = at_table.about(beta_ref);
            let fresh = RowConstraints::new(&robot, &limits, &r, beta_ref, 0.95, None);
            for j in 0..4 {
                assert_eq!(again.get(j), fresh.get(j), "β_r {beta_ref}, constraint {j}");
            }
            for beta in [0.0, 1e-4, 0.05, 0.5, 1.0, 3.0, 8.0] {
                let alpha = 0.7;
                let excess = (beta_ref.sqrt() / 2.0 + beta / (2.0 * beta_ref.sqrt()) - beta.sqrt()).max(0.0);
                for j in 0..4 {
                    let (ca, cb, rhs) = again.get(j);
                    let linear_slack = rhs - ca * alpha - cb * beta;
                    // The true constraint j: ±(Γ1 α + Γ2 β) + c √β ≤ room.
                    let i = j % 2;
                    let (sign, c, room) = if j < 2 {
                        (1.0, again.up[i], again.upper_room[i])
                    } else {
                        (-1.0, again.down[i], again.lower_room[i])
                    };
                    let true_slack =
                        room - sign * (again.alpha[i] * alpha + again.gamma2[i] * beta) - c * beta.sqrt();
                    let gap = true_slack - linear_slack;
                    assert!(gap >= -1e-12, "β_r {beta_ref}, β {beta}, constraint {j}: {gap}");
                    assert!((gap - c * excess).abs() <= 1e-9 * (1.0 + c * excess), "{gap} vs {}", c * excess);
                }
            }
        }
    }
    /// The regressors reproduce the row's coefficients with the model's own parameters: M f′
    /// exactly, and M f″ + C(f, f′) f′ within the difference quotient's first-order error over
    /// h, a hundredth of a radian of the fastest joint: about 1% of the terms for revolute
    /// arms, whose dynamics vary as sines and cosines of q (the tolerance, 2%).
    #[test]
    fn the_path_regressors_give_the_rows_coefficients() {
        let arm = crate::robot::Anthropomorphic3::<f64>::paper();
        let theta = arm.parameters();
        let predicted = |y: &SMatrix<f64, 3, MAX_PARAMETERS>| {
            JointVector::<f64, 3>::from_fn(|i, _| (0..theta.len).map(|j| y[(i, j)] * theta.values[j]).sum())
        };
        for (f, df, ddf) in [
            ([0.3, 0.8, -1.2], [0.9, -0.4, 0.6], [0.2, 0.5, -0.3]),
            ([-1.1, 1.9, 0.4], [0.1, 0.7, -1.3], [-0.8, 0.0, 0.4]),
            ([2.4, -0.6, 2.0], [-0.5, -0.5, 0.2], [0.0, 1.1, 0.9]),
        ] {
            let row = Row {
                s: 0.0,
                b: 1.0,
                a: 0.0,
                f: f.into(),
                df: df.into(),
                ddf: ddf.into(),
                p: Vector3::zeros(),
                frame: row().frame,
            };
            let d = arm.dynamics(&row.f, &row.df);
            let g = arm.gravity(&row.f);
            let friction = arm.friction_matrix(&row.f) * row.df;
            let gamma1 = d.mass * row.df;
            let gamma2 = d.mass * row.ddf + (d.bias - g - friction);
            let [ya, yb] = path_regressors(&arm, &row);
            let (y1, y2) = (predicted(&ya), predicted(&yb));
            let scale = gamma1.amax().max(gamma2.amax()).max(1.0);
            for i in 0..3 {
                assert!((gamma1[i] - y1[i]).abs() <= 1e-12 * scale, "Γ1_{i}: {} vs {}", gamma1[i], y1[i]);
                assert!((gamma2[i] - y2[i]).abs() <= 0.02 * scale, "Γ2_{i}: {} vs {}", gamma2[i], y2[i]);
            }
        }
    }

    /// With an estimator, each side's constraints are the model's with Γ1 α and Γ2 β taken at
    /// their worst within k deviations: every (α, β) they allow the model's allow too, and
    /// the model's own headroom at rest (α = β = 0) is unchanged, so no row the model can
    /// hold is made one the plan stops on. On a side with no headroom (G beyond the limit)
    /// nothing is kept.
    #[test]
    fn the_uncertain_rows_constraints_lie_inside_the_models() {
        let robot = Planar2::<f64>::paper();
        let limits = TorqueLimits::BackEmf { stall: Vector2::new(45.0, 45.0), slope: Vector2::new(5.0, 5.0) };
        let mut config = crate::adaptation::AdaptationConfig::off();
        config.mode = crate::adaptation::Adaptation::Full;
        let estimator = Estimator::<f64, 2>::new(config, robot.parameters()).unwrap();
        let error = ModelError { estimator: &estimator, trust: 1.0 };
        let r = row();
        let model = RowConstraints::new(&robot, &limits, &r, r.b, 0.95, None);
        let uncertain = RowConstraints::new(&robot, &limits, &r, r.b, 0.95, Some((error, 1.0)));
        assert_eq!(model.count(), 4);
        assert_eq!(uncertain.count(), 8);
        for j in 0..4 {
            assert_eq!(model.get(j).2, uncertain.get(j).2, "headroom of constraint {j}");
        }
        for alpha in [-8.0, -1.0, -0.1, 0.0, 0.1, 1.0, 8.0] {
            for beta in [0.0, 0.1, 1.0, 4.0] {
                let holds = |c: &RowConstraints<f64, 2>| {
                    (0..c.count()).all(|j| {
                        let (a, b, d) = c.get(j);
                        a * alpha + b * beta <= d
                    })
                };
                if holds(&uncertain) {
                    assert!(holds(&model), "α {alpha}, β {beta}");
                }
            }
        }
        // Some speed the model allows is beyond what the uncertain row allows.
        let slack = |c: &RowConstraints<f64, 2>| {
            (0..c.count())
                .map(|j| {
                    let (_, b, d) = c.get(j);
                    d - b * 2.0
                })
                .fold(f64::MAX, f64::min)
        };
        assert!(slack(&uncertain) < slack(&model));
    }
}
