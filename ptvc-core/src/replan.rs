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
//! serve two intervals) and O(N²) arithmetic.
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

use crate::limits::TorqueLimits;
use crate::robot::{JointVector, Robot};
use crate::scalar::Real;
use crate::table::{Row, Table};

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
}

impl<T: Real> ReplanConfig<T> {
    /// Never faster than the table, all of the torque, 16 rows per period.
    pub fn standard() -> Self {
        ReplanConfig { max_speedup: T::one(), reserve: T::one(), rows_per_period: 16 }
    }

    /// True when both numbers are usable: max_speedup finite and positive, reserve in (0, 1].
    pub fn is_valid(&self) -> bool {
        self.max_speedup.finite()
            && self.max_speedup > T::zero()
            && self.reserve.finite()
            && self.reserve > T::zero()
            && self.reserve <= T::one()
    }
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
    /// bounds the work, not only the rows. Returns the work done. A new plan starts when the
    /// last one is complete and the model or the limits changed since it started.
    pub fn run<R: Robot<T, N>>(
        &mut self,
        robot: &R,
        table: &Table<'_, T, N>,
        limits: &TorqueLimits<T, N>,
        config: &ReplanConfig<T>,
        first: usize,
        budget: usize,
    ) -> usize {
        let rows = table.rows();
        if !self.in_use() {
            return 0;
        }
        let mut done = 0;
        while done < budget {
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
                    self.carried = table
                        .row(last)
                        .map(|row| RowConstraints::new(robot, limits, &row, T::zero(), config.reserve));
                    self.phase = Phase::Backward { k: last - 1, lo: T::zero(), hi: T::zero() };
                }
                Phase::Backward { k, lo, hi } => {
                    done += self.backward(robot, table, limits, config, first, k, lo, hi);
                }
                Phase::Forward { k } => {
                    done += self.forward(robot, table, limits, config, k);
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
        let mut this = RowConstraints::new(robot, limits, &row, old.larger(b_table), config.reserve);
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
        let mut next = RowConstraints::new(robot, limits, &next_row, hi_next, config.reserve);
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
    beta_ref: T,
}

impl<T: Real, const N: usize> RowConstraints<T, N> {
    /// (29)–(31) at the row, with the limits' speed dependence and the model's friction
    /// linearised in β about `beta_ref` (see the module documentation).
    fn new<R: Robot<T, N>>(
        robot: &R,
        limits: &TorqueLimits<T, N>,
        row: &Row<T, N>,
        beta_ref: T,
        headroom: T,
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
        // τ_i ≤ upper_i − loss_i √β:  Γ1 α + Γ2 β + (F_i + loss_i) √β ≤ upper_i − G_i, and
        // τ_i ≥ lower_i + loss_i √β:  −Γ1 α − Γ2 β + (loss_i − F_i) √β ≤ G_i − lower_i; a
        // negative coefficient of √β only helps and is dropped.
        let positive = |x: T| x.larger(T::zero());
        let linear = RowConstraints {
            alpha: gamma1,
            upper_beta: gamma2,
            upper_rhs: (upper - g).map(keep),
            lower_beta: -gamma2,
            lower_rhs: (g - lower).map(keep),
            gamma2,
            upper_room: (upper - g).map(keep),
            lower_room: (g - lower).map(keep),
            up: (friction + loss).map(positive),
            down: (loss - friction).map(positive),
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
            upper_beta: self.gamma2 + self.up * t1,
            upper_rhs: self.upper_room - self.up * t0,
            lower_beta: -self.gamma2 + self.down * t1,
            lower_rhs: self.lower_room - self.down * t0,
            beta_ref,
            ..*self
        }
    }

    /// True when no constraint has a √β term: the row is exact whatever `beta_ref`.
    fn is_linear(&self) -> bool {
        self.up.iter().chain(self.down.iter()).all(|&x| x == T::zero())
    }

    /// Constraint `j` of the row's 2N as (c_α, c_β, rhs) of c_α α + c_β β' ≤ rhs at the row's β'.
    #[inline]
    fn get(&self, j: usize) -> (T, T, T) {
        if j < N {
            (self.alpha[j], self.upper_beta[j], self.upper_rhs[j])
        } else {
            let i = j - N;
            (-self.alpha[i], self.lower_beta[i], self.lower_rhs[i])
        }
    }
}

/// The constraints of one interval [s_k, s_k+1] on (α, β_k): both rows' torque limits, row
/// k+1's at β_k+1 = β_k + 2Δα.
struct Interval<'c, T: Real, const N: usize> {
    this: &'c RowConstraints<T, N>,
    next: &'c RowConstraints<T, N>,
    two_delta: T,
}

impl<T: Real, const N: usize> Interval<'_, T, N> {
    /// Constraint `j` of 4N (and, with `reach = (lo, hi)`, two more: lo ≤ β + 2Δα ≤ hi) as
    /// (c_α, c_β, rhs) of c_α α + c_β β ≤ rhs.
    #[inline]
    fn get(&self, j: usize, reach: Option<(T, T)>) -> (T, T, T) {
        if j < 2 * N {
            self.this.get(j)
        } else if j < 4 * N {
            // c_α α + c_β (β + 2Δα) ≤ rhs.
            let (a, b, d) = self.next.get(j - 2 * N);
            (a + b * self.two_delta, b, d)
        } else {
            let (lo, hi) = reach.unwrap_or((T::zero(), T::zero()));
            if j == 4 * N {
                (self.two_delta, T::one(), hi)
            } else {
                (-self.two_delta, -T::one(), -lo)
            }
        }
    }

    /// The β_k for which some α satisfies the constraints, 0 ≤ β_k ≤ `cap`, and with
    /// `reach = (lo, hi)` also lo ≤ β_k + 2Δα ≤ hi: α eliminated pairwise (Fourier–Motzkin).
    /// `None` if empty.
    fn beta_range(&self, reach: Option<(T, T)>, cap: T) -> Option<(T, T)> {
        let m = if reach.is_some() { 4 * N + 2 } else { 4 * N };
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
        for p in 0..m {
            let (ap, bp, dp) = self.get(p, reach);
            if ap == T::zero() {
                bound(bp, dp, bp.abs() + dp.abs());
                continue;
            }
            if ap < T::zero() {
                continue;
            }
            for q in 0..m {
                let (aq, bq, dq) = self.get(q, reach);
                if aq < T::zero() {
                    // ap α ≤ dp − bp β and aq α ≤ dq − bq β with aq < 0 meet iff
                    // (ap bq − aq bp) β ≤ ap dq − aq dp.
                    let coef = ap * bq - aq * bp;
                    let rhs = ap * dq - aq * dp;
                    bound(coef, rhs, (ap * bq).abs() + (aq * bp).abs() + (ap * dq).abs() + (aq * dp).abs());
                }
            }
        }
        (lo <= hi + tol * hi.abs().larger(T::one())).then(|| (lo, hi.larger(lo)))
    }

    /// The largest α both rows' torque limits allow at β_k (−∞-like if none bounds it above).
    fn alpha_max(&self, beta: T) -> T {
        let mut hi = T::of(1e30);
        for j in 0..4 * N {
            let (a, b, d) = self.get(j, None);
            if a > T::zero() {
                hi = hi.smaller((d - b * beta) / a);
            }
        }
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
        let at_table = RowConstraints::new(&robot, &limits, &r, r.b, 0.95);
        assert!(!at_table.is_linear());
        for beta_ref in [1e-3, 0.1, 0.7, 2.0, 5.0] {
            let again = at_table.about(beta_ref);
            let fresh = RowConstraints::new(&robot, &limits, &r, beta_ref, 0.95);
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
}
