//! The time-optimal speed profile (paper (32)–(34)) as a second-order cone program, after
//! Verscheure et al., *Time-optimal path tracking for robots: a convex optimization approach*
//! (IEEE TAC 2009), solved with Clarabel.
//!
//! With b = ṡ² and a = s̈, the torque (29)–(31) along the path is linear in (a, b):
//! τ(s) = m(s) a + c(s) b + g(s) with m = M f′, c = M f″ + C(f, f′) f′, g = G (D = 0 keeps it
//! convex). On a grid s_0 < … < s_K, b is linear and a = (b_k+1 − b_k)/(2Δs_k) constant on each
//! interval (34), so a is eliminated and b_0 = b_K = 0 are fixed: the only free variables are
//! b_1 … b_K−1, plus c_k ≤ √b_k and d_k ≥ 1/(c_k + c_k+1) that express the travel time
//! Σ 2Δs_k/(√b_k + √b_k+1) with two 3-dimensional cones per interval.
//!
//! The torque limits are imposed at *both* ends of every interval (where a jumps), not only
//! at the midpoint, so that the torque between grid points — which varies smoothly with s —
//! overshoots its limit only by O(Δs²); [`Plan::check`] measures it, and
//! [`crate::pipeline`] tightens the limits where it exceeds them. The constraints come from
//! [`constraints`], which `reachability` solves too; b is scaled to a unit (`solve_in_unit`) so
//! that the program is conditioned alike whatever the units of s.

// `!(a <= b)` is used on purpose in the check: it is true for NaN, which must count as a
// violation.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::SVector;
use std::time::Instant;

/// The path quantities of (30)–(31) at one grid point.
#[derive(Clone, Copy, Debug)]
pub struct GridPoint<const N: usize> {
    /// s (m).
    pub s: f64,
    /// m = M(f) f′.
    pub m: SVector<f64, N>,
    /// c = M(f) f″ + C(f, f′) f′.
    pub c: SVector<f64, N>,
    /// g = G(f).
    pub g: SVector<f64, N>,
    /// f′ (for joint velocity and acceleration limits).
    pub df: SVector<f64, N>,
    /// f″.
    pub ddf: SVector<f64, N>,
    /// Upper bound on b = ṡ² here (m²/s²), from deviation-aware planning; ∞ for none.
    pub b_max: f64,
    /// Fraction of the limits usable at this point (1 unless the dense check tightened it).
    pub limit_scale: f64,
    /// √b₀ of the tangent √b ≤ (b + b₀)/(2√b₀) that linearises velocity-dependent torque
    /// limits here ([`PlanLimits::torque_slope`]); ignored without them.
    pub sqrt_b_tangent: f64,
}

impl<const N: usize> GridPoint<N> {
    /// A point with no extra bound, full limits, and the tangent of √b at b₀ = 1.
    pub fn new(
        s: f64,
        m: SVector<f64, N>,
        c: SVector<f64, N>,
        g: SVector<f64, N>,
        df: SVector<f64, N>,
        ddf: SVector<f64, N>,
    ) -> Self {
        GridPoint { s, m, c, g, df, ddf, b_max: f64::INFINITY, limit_scale: 1.0, sqrt_b_tangent: 1.0 }
    }
}

/// Per-joint bounds lower_i ≤ x_i ≤ upper_i (lower ≤ 0 ≤ upper), e.g. on q̇ or q̈.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointBounds<const N: usize> {
    /// Lower bounds (≤ 0).
    pub lower: SVector<f64, N>,
    /// Upper bounds (≥ 0).
    pub upper: SVector<f64, N>,
}

impl<const N: usize> JointBounds<N> {
    /// |x_i| ≤ limit_i.
    pub fn symmetric(limit: SVector<f64, N>) -> Self {
        JointBounds { lower: -limit, upper: limit }
    }

    /// The bound that x_i = d_i·y with y ≥ 0 meets first: upper_i/d_i for d_i > 0,
    /// lower_i/d_i for d_i < 0, ∞ for d_i = 0.
    pub fn along(&self, i: usize, d: f64) -> f64 {
        if d > 0.0 {
            self.upper[i] / d
        } else if d < 0.0 {
            self.lower[i] / d
        } else {
            f64::INFINITY
        }
    }

    /// |x_i| as a fraction of the bound on its side.
    pub fn ratio(&self, i: usize, x: f64) -> f64 {
        if x >= 0.0 {
            x / self.upper[i]
        } else {
            x / self.lower[i]
        }
    }
}

/// Limits of the program.
#[derive(Clone, Debug)]
pub struct PlanLimits<const N: usize> {
    /// τ ≥ lower (at rest, with [`PlanLimits::torque_slope`]).
    pub lower: SVector<f64, N>,
    /// τ ≤ upper (at rest, with [`PlanLimits::torque_slope`]).
    pub upper: SVector<f64, N>,
    /// Velocity-dependent torque limits (back-EMF, Section 7.2): the limits shrink by
    /// slope_i |q̇_i| = slope_i |f′_i| √b. Not convex in b: each solve linearises √b at the
    /// grid points' tangents (conservative, since √b lies below its tangent), and
    /// [`crate::pipeline`] iterates the tangents to convergence.
    pub torque_slope: Option<SVector<f64, N>>,
    /// |q̇_i| ≤ v_i.
    pub velocity: Option<JointBounds<N>>,
    /// |q̈_i| ≤ a_i.
    pub acceleration: Option<JointBounds<N>>,
}

/// A solved speed profile.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Grid s_k.
    pub s: Vec<f64>,
    /// b_k = ṡ².
    pub b: Vec<f64>,
    /// a_k = s̈ on [s_k, s_k+1] (K values).
    pub a: Vec<f64>,
    /// Optimal traversal time T (s).
    pub time: f64,
    /// Wall time of building and solving the program (s).
    pub solve_seconds: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Solver status.
    pub status: String,
    /// Variables of the program.
    pub variables: usize,
    /// Constraint rows of the program.
    pub constraints: usize,
}

/// Why no plan came out.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The path cannot be held even at rest somewhere.
    #[error("path not executable within the torque limits: needs {torque:.1} N m on joint {joint} at s = {s:.6}{unit} to hold the path at rest (limit {limit:.1} N m)")]
    GravityExceedsLimits {
        /// The unit of s, with a leading space (" m", " rad"), or "".
        unit: &'static str,
        /// Joint (1-based).
        joint: usize,
        /// s (m).
        s: f64,
        /// Torque needed (N m).
        torque: f64,
        /// The limit (N m).
        limit: f64,
    },
    /// The solver proved the program infeasible.
    #[error("path not executable within its limits (solver: {status}); tightest static point: joint {joint} at s = {s:.6e}{unit} needs {torque:.1} N m at rest")]
    Infeasible {
        /// The unit of s, with a leading space, or "".
        unit: &'static str,
        /// Solver status.
        status: String,
        /// Joint (1-based) of the tightest static point.
        joint: usize,
        /// Its s.
        s: f64,
        /// Its static torque.
        torque: f64,
    },
    /// The solver stopped without a solution.
    #[error("the planner did not converge: {0}")]
    Solver(String),
    /// The plan failed its independent check and could not be brought within the limits.
    #[error(
        "the plan fails its check: {what} reaches {ratio:.6} of its limit on joint {joint} at s = {s:.6e}{unit} between grid points, and tightening the limits there did not help: the grid is too coarse for the path there (use more points)"
    )]
    Check {
        /// The unit of s, with a leading space, or "".
        unit: &'static str,
        /// Which limit: torque, joint velocity, joint acceleration, or the speed profile.
        what: &'static str,
        /// Worst ratio.
        ratio: f64,
        /// Joint (1-based).
        joint: usize,
        /// Where.
        s: f64,
    },
}

/// Solves (32)–(34) on the grid of `points`.
pub fn solve<const N: usize>(points: &[GridPoint<N>], limits: &PlanLimits<N>) -> Result<Plan, PlanError> {
    solve_in_unit(points, limits, None)
}

/// [`solve`] with b in units of `unit` (m²/s², or whatever the units of s make it): the scale
/// of the optimum, e.g. the largest b of the reachability profile, which conditions the
/// program alike for a 1e-4 rad move and a 4 m circle; `None` takes [`b_unit`]'s static
/// estimate.
pub fn solve_in_unit<const N: usize>(
    points: &[GridPoint<N>],
    limits: &PlanLimits<N>,
    unit: Option<f64>,
) -> Result<Plan, PlanError> {
    let started = Instant::now();
    let k_int = points.len() - 1;
    check_ends(points, limits)?;
    // Variable layout: b_1..b_{K−1}, c_1..c_{K−1}, d_0..d_{K−1}.
    let nb = k_int - 1;
    let bi = |k: usize| -> Option<usize> { (k >= 1 && k < k_int).then(|| k - 1) };
    let ci = |k: usize| -> Option<usize> { (k >= 1 && k < k_int).then(|| nb + k - 1) };
    let di = |k: usize| 2 * nb + k;
    let n_var = 2 * nb + k_int;

    let (rows, caps) = constraints(points, limits);
    let unit = unit.filter(|u| u.is_finite() && *u > 0.0).unwrap_or_else(|| b_unit(points, &rows, &caps));
    let mut t = Triplets::default();
    // Linear inequalities (nonnegative cone: rhs − A x ≥ 0), b in units of `unit`.
    linear_rows(&rows, &caps, unit, bi, &mut t);
    let n_linear = t.row;
    let mut cones: Vec<SupportedConeT<f64>> = vec![SupportedConeT::NonnegativeConeT(n_linear)];
    push_time_cones(1..k_int, k_int, bi, ci, di, &mut t, &mut cones);
    let n_rows = t.row;
    // Healthy solves take 18–26 iterations; a stall beyond 80 falls back to the plain form.
    let solver = minimise_time(points, n_var, t, &cones, di, 80)?;
    let status = solver.solution.status;
    let status_text = format!("{status:?}");
    match status {
        SolverStatus::Solved => {}
        SolverStatus::AlmostSolved | SolverStatus::MaxIterations => {
            // The reduced program can be ill-conditioned on fine grids (s3 at N = 2000 stalls,
            // 0.13% above the optimum after 200 iterations); the plain form is not.
            if let Ok(mut plan) = solve_unreduced_in_unit(points, limits, unit) {
                if plan.status.starts_with("Solved") || status == SolverStatus::MaxIterations {
                    plan.solve_seconds = started.elapsed().as_secs_f64();
                    return Ok(plan);
                }
            }
            if status == SolverStatus::MaxIterations {
                return Err(PlanError::Solver(status_text));
            }
        }
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            let (joint, s, torque) = tightest_static_point(points, limits);
            return Err(PlanError::Infeasible { unit: "", status: status_text, joint, s, torque });
        }
        _ => return Err(PlanError::Solver(status_text)),
    }
    let x = &solver.solution.x;
    let b = (0..=k_int).map(|k| bi(k).map_or(0.0, |i| x[i] * unit)).collect();
    Ok(profile(points, b, solver.solution.iterations, status_text, n_var, n_rows, started))
}

/// One linear constraint of interval k in its end speeds: α b_k + β b_k+1 ≤ γ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// The interval.
    pub k: usize,
    /// Coefficient of b_k.
    pub alpha: f64,
    /// Coefficient of b_k+1.
    pub beta: f64,
    /// Right-hand side.
    pub gamma: f64,
}

/// Every constraint of the program, in the b variables: the torque limits (with the tangent
/// of velocity-dependent ones) and the joint acceleration limits at both ends of every
/// interval as [`Row`]s, and per grid point the cap on b from the joint velocity limits and
/// [`GridPoint::b_max`] (∞ for none). Both solvers and both forms of the program impose
/// exactly these. Joints without torque limits (±∞, kinematics-only planning) add no rows.
pub fn constraints<const N: usize>(points: &[GridPoint<N>], limits: &PlanLimits<N>) -> (Vec<Row>, Vec<f64>) {
    let k_int = points.len() - 1;
    let mut rows = Vec::with_capacity(k_int * N * 8);
    for k in 0..k_int {
        let ds = points[k + 1].s - points[k].s;
        let inv = 1.0 / (2.0 * ds);
        for (end, p) in [(k, &points[k]), (k + 1, &points[k + 1])] {
            let at_start = end == k;
            for i in 0..N {
                let torque_limited = limits.upper[i].is_finite() || limits.lower[i].is_finite();
                if torque_limited {
                    // τ_i = m_i (b_k+1 − b_k)/(2Δs) + c_i b_end + g_i within
                    // [lower, upper] scaled; with velocity-dependent limits |τ_i| ≤ U − w√b
                    // (w = k|f′_i|) and √b ≤ (b + b₀)/(2√b₀), the limits lose w√b₀/2 and
                    // each side gains w/(2√b₀) b_end.
                    let (mut upper, mut lower) =
                        (limits.upper[i] * p.limit_scale, limits.lower[i] * p.limit_scale);
                    let mut extra = 0.0;
                    if let Some(slope) = &limits.torque_slope {
                        let w = slope[i] * p.df[i].abs();
                        let r = p.sqrt_b_tangent.max(1e-9);
                        upper -= w * r / 2.0;
                        lower += w * r / 2.0;
                        extra = w / (2.0 * r);
                    }
                    let ck = -p.m[i] * inv + if at_start { p.c[i] } else { 0.0 };
                    let ck1 = p.m[i] * inv + if at_start { 0.0 } else { p.c[i] };
                    let (ek, ek1) = if at_start { (extra, 0.0) } else { (0.0, extra) };
                    if upper.is_finite() {
                        rows.push(Row { k, alpha: ck + ek, beta: ck1 + ek1, gamma: upper - p.g[i] });
                    }
                    if lower.is_finite() {
                        rows.push(Row { k, alpha: -ck + ek, beta: -ck1 + ek1, gamma: p.g[i] - lower });
                    }
                }
                if let Some(acc) = &limits.acceleration {
                    // lower ≤ q̈_i = f′_i a + f″_i b_end ≤ upper
                    let ak = -p.df[i] * inv + if at_start { p.ddf[i] } else { 0.0 };
                    let ak1 = p.df[i] * inv + if at_start { 0.0 } else { p.ddf[i] };
                    rows.push(Row { k, alpha: ak, beta: ak1, gamma: acc.upper[i] * p.limit_scale });
                    rows.push(Row { k, alpha: -ak, beta: -ak1, gamma: -acc.lower[i] * p.limit_scale });
                }
            }
        }
    }
    let caps = points
        .iter()
        .map(|p| {
            let mut bound = p.b_max.max(0.0);
            if let Some(v) = &limits.velocity {
                // lower_i ≤ f′_i √b ≤ upper_i
                for i in 0..N {
                    bound = bound.min((v.along(i, p.df[i]) * p.limit_scale).powi(2));
                }
            }
            bound
        })
        .collect();
    (rows, caps)
}

/// The constraints of [`constraints`] as rows of the program (`b` maps a grid point to its
/// variable; `None` where b is fixed at 0), each row scaled to unit largest coefficient, with
/// b in units of `b_unit`.
fn linear_rows(
    rows: &[Row],
    caps: &[f64],
    b_unit: f64,
    b: impl Fn(usize) -> Option<usize>,
    t: &mut Triplets,
) {
    for r in rows {
        let (alpha, beta) = (r.alpha * b_unit, r.beta * b_unit);
        let scale = alpha.abs().max(beta.abs());
        if !(scale > 0.0) {
            continue; // 0 ≤ γ: checked statically by the callers
        }
        t.put(t.row, b(r.k), alpha / scale);
        t.put(t.row, b(r.k + 1), beta / scale);
        t.rhs.push(r.gamma / scale);
        t.row += 1;
    }
    for (k, cap) in caps.iter().enumerate() {
        if let (Some(var), true) = (b(k), cap.is_finite()) {
            t.put(t.row, Some(var), 1.0);
            t.rhs.push(cap / b_unit);
            t.row += 1;
        }
    }
}

/// A unit for b in which the program is well scaled whatever the units of s: the median over
/// the grid points of the largest b each allows on its own at zero path acceleration (its
/// caps, and each row with a positive b coefficient); 1 if none is finite.
pub fn b_unit<const N: usize>(points: &[GridPoint<N>], rows: &[Row], caps: &[f64]) -> f64 {
    let mut node = caps.to_vec();
    for r in rows {
        // At a = 0 both ends have b = x: (α + β) x ≤ γ.
        let coef = r.alpha + r.beta;
        if coef > 0.0 && r.gamma > 0.0 {
            for k in [r.k, r.k + 1] {
                node[k] = node[k].min(r.gamma / coef);
            }
        }
    }
    let mut finite: Vec<f64> = node.into_iter().filter(|x| x.is_finite() && *x > 0.0).collect();
    let _ = points;
    if finite.is_empty() {
        return 1.0;
    }
    finite.sort_by(f64::total_cmp);
    finite[finite.len() / 2]
}

/// Static feasibility at the ends: the path starts and ends at rest, so gravity must be held
/// there within the torque limits.
pub fn check_ends<const N: usize>(points: &[GridPoint<N>], limits: &PlanLimits<N>) -> Result<(), PlanError> {
    for p in [points.first(), points.last()].into_iter().flatten() {
        for i in 0..N {
            if p.g[i] > limits.upper[i] || p.g[i] < limits.lower[i] {
                let limit = if p.g[i] > 0.0 { limits.upper[i] } else { limits.lower[i] };
                return Err(PlanError::GravityExceedsLimits {
                    unit: "",
                    joint: i + 1,
                    s: p.s,
                    torque: p.g[i],
                    limit,
                });
            }
        }
    }
    Ok(())
}

/// Minimises the travel time Σ 2Δs_k d_k (`d` maps interval k to its variable) subject to the
/// rows of `t` in `cones`, with Clarabel; returns the solver after solving.
fn minimise_time<const N: usize>(
    points: &[GridPoint<N>],
    n_var: usize,
    t: Triplets,
    cones: &[SupportedConeT<f64>],
    d: impl Fn(usize) -> usize,
    max_iter: u32,
) -> Result<DefaultSolver<f64>, PlanError> {
    // Σ 2Δs_k d_k, divided by the path length so that the objective is O(1) in any unit.
    let length = points.last().map_or(1.0, |p| p.s) - points.first().map_or(0.0, |p| p.s);
    let mut q = vec![0.0; n_var];
    for (k, w) in points.windows(2).enumerate() {
        q[d(k)] = 2.0 * (w[1].s - w[0].s) / length;
    }
    let a = CscMatrix::new_from_triplets(t.row, n_var, t.rows, t.cols, t.vals);
    let p = CscMatrix::zeros((n_var, n_var));
    // Iterative refinement of the KKT solves is off: on these banded programs it took ~40% of
    // the solve time and changed neither the iterations nor T in six digits (s1–s3, N = 1000),
    // and with it on the reduced s3 program stalled at N = 2000 (44 iterations and the plain
    // fallback, against 25 without).
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(max_iter)
        .iterative_refinement_enable(false)
        .build()
        .map_err(|e| PlanError::Solver(format!("{e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &t.rhs, cones, settings)
        .map_err(|e| PlanError::Solver(format!("{e:?}")))?;
    solver.solve();
    Ok(solver)
}

/// The plan of solved b values: b ≥ 0 and 0 at both ends, a_k = (b_k+1 − b_k)/(2Δs_k) (34), T (35).
pub(crate) fn profile<const N: usize>(
    points: &[GridPoint<N>],
    mut b: Vec<f64>,
    iterations: u32,
    status: String,
    variables: usize,
    constraints: usize,
    started: Instant,
) -> Plan {
    let last = b.len() - 1;
    b.iter_mut().for_each(|x| *x = x.max(0.0));
    (b[0], b[last]) = (0.0, 0.0);
    let s: Vec<f64> = points.iter().map(|p| p.s).collect();
    let a = (0..last).map(|k| (b[k + 1] - b[k]) / (2.0 * (s[k + 1] - s[k]))).collect();
    Plan {
        time: travel_time(&s, &b),
        s,
        b,
        a,
        solve_seconds: started.elapsed().as_secs_f64(),
        iterations,
        status,
        variables,
        constraints,
    }
}

/// T = Σ 2Δs_k/(√b_k + √b_k+1): exact for constant acceleration on each interval (35).
pub fn travel_time(s: &[f64], b: &[f64]) -> f64 {
    (0..s.len() - 1)
        .map(|k| {
            let v = b[k].max(0.0).sqrt() + b[k + 1].max(0.0).sqrt();
            if v > 0.0 {
                2.0 * (s[k + 1] - s[k]) / v
            } else {
                f64::INFINITY
            }
        })
        .sum()
}

pub(crate) fn tightest_static_point<const N: usize>(
    points: &[GridPoint<N>],
    limits: &PlanLimits<N>,
) -> (usize, f64, f64) {
    let mut best = (1, points[0].s, 0.0, f64::NEG_INFINITY);
    for p in points {
        for i in 0..N {
            let limit = if p.g[i] >= 0.0 { limits.upper[i] } else { -limits.lower[i] };
            let ratio = p.g[i].abs() / limit.max(1e-12);
            if ratio > best.3 {
                best = (i + 1, p.s, p.g[i], ratio);
            }
        }
    }
    (best.0, best.1, best.2)
}

impl PlanError {
    /// The error with s in `unit` (" m" for Cartesian paths, " rad" for joint paths whose s is
    /// the joint-space chord length).
    pub fn in_unit(mut self, new: &'static str) -> Self {
        if let PlanError::GravityExceedsLimits { unit, .. }
        | PlanError::Infeasible { unit, .. }
        | PlanError::Check { unit, .. } = &mut self
        {
            *unit = new;
        }
        self
    }
}

impl Plan {
    /// The same profile slowed down uniformly to take `duration` (≥ T): b × (T/duration)²,
    /// a × (T/duration)². Joint velocities scale by T/duration, accelerations and the dynamic
    /// part of the torque by its square, so every limit the plan kept it keeps (the torque
    /// becomes a convex combination of the plan's and the static torque at rest, which the
    /// planner checked at the ends, and every grid point of a feasible plan can hold).
    pub fn stretched(&self, duration: f64) -> Plan {
        let ratio = (self.time / duration).powi(2);
        let b: Vec<f64> = self.b.iter().map(|x| x * ratio).collect();
        Plan {
            time: travel_time(&self.s, &b),
            b,
            a: self.a.iter().map(|x| x * ratio).collect(),
            status: format!("{} (stretched to {duration} s)", self.status),
            ..self.clone()
        }
    }

    /// Nominal ṡ at s (b linear per interval).
    pub fn s_dot(&self, s: f64) -> f64 {
        let k = self.s.partition_point(|&x| x <= s).saturating_sub(1).min(self.a.len() - 1);
        (self.b[k] + 2.0 * self.a[k] * (s - self.s[k])).max(0.0).sqrt()
    }

    /// The independent check of a plan against the exact path: at `per_interval` + 1 evenly
    /// spaced points of every interval, with b linear and a constant on the interval as the
    /// tracker samples them and the path quantities `eval(s, near_interval)` → (m, c, g, f′,
    /// f″) computed afresh at each point, the worst ratio of |τ_i| to its limit (velocity
    /// dependent ones included), of |q̇_i| and of |q̈_i| to theirs, and the sanity of b (finite,
    /// ≥ 0, 0 at both ends). Ratios ≤ 1 mean no limit is exceeded anywhere sampled.
    pub fn check<const N: usize>(
        &self,
        per_interval: usize,
        limits: &PlanLimits<N>,
        eval: impl FnMut(f64, usize) -> PathTerms<N>,
    ) -> Check {
        let mut c = Check {
            torque: Worst::default(),
            velocity: Worst::default(),
            acceleration: Worst::default(),
            speed_sane: self.b.iter().all(|b| b.is_finite() && *b >= 0.0)
                && self.b.first() == Some(&0.0)
                && self.b.last() == Some(&0.0)
                && self.time.is_finite()
                && self.time > 0.0,
            per_interval,
        };
        self.scan(per_interval, limits, eval, |kind, ratio, s, k, i| match kind {
            Limit::Torque => c.torque.update(ratio, s, k, i),
            Limit::Velocity => c.velocity.update(ratio, s, k, i),
            Limit::Acceleration => c.acceleration.update(ratio, s, k, i),
        });
        c
    }

    /// The worst limit ratio within each interval, on the points of [`Plan::check`].
    pub fn interval_ratios<const N: usize>(
        &self,
        per_interval: usize,
        limits: &PlanLimits<N>,
        eval: impl FnMut(f64, usize) -> PathTerms<N>,
    ) -> Vec<f64> {
        let mut worst = vec![0.0f64; self.a.len()];
        self.scan(per_interval, limits, eval, |_, ratio, _, k, _| {
            if !(ratio <= worst[k]) {
                worst[k] = ratio;
            }
        });
        worst
    }

    /// Every limit ratio at the dense points: `seen(kind, ratio, s, interval, joint)`.
    fn scan<const N: usize>(
        &self,
        per_interval: usize,
        limits: &PlanLimits<N>,
        mut eval: impl FnMut(f64, usize) -> PathTerms<N>,
        mut seen: impl FnMut(Limit, f64, f64, usize, usize),
    ) {
        for k in 0..self.a.len() {
            for j in 0..=per_interval {
                let s = self.s[k] + (self.s[k + 1] - self.s[k]) * j as f64 / per_interval as f64;
                let b = (self.b[k] + 2.0 * self.a[k] * (s - self.s[k])).max(0.0);
                let p = eval(s, k);
                let tau = p.m * self.a[k] + p.c * b + p.g;
                for i in 0..N {
                    let loss = limits.torque_slope.as_ref().map_or(0.0, |w| w[i] * p.df[i].abs() * b.sqrt());
                    let (hi, lo) = (limits.upper[i] - loss, limits.lower[i] + loss);
                    let r = if hi < 0.0 || lo > 0.0 {
                        f64::INFINITY
                    } else if tau[i] >= 0.0 {
                        tau[i] / hi.max(1e-300)
                    } else {
                        tau[i] / lo.min(-1e-300)
                    };
                    seen(Limit::Torque, r, s, k, i);
                    if let Some(v) = &limits.velocity {
                        seen(Limit::Velocity, v.ratio(i, p.df[i] * b.sqrt()), s, k, i);
                    }
                    if let Some(acc) = &limits.acceleration {
                        seen(Limit::Acceleration, acc.ratio(i, p.df[i] * self.a[k] + p.ddf[i] * b), s, k, i);
                    }
                }
            }
        }
    }
}

#[derive(Clone, Copy)]
enum Limit {
    Torque,
    Velocity,
    Acceleration,
}

/// The path quantities at one s for [`Plan::check`]: (30)–(31)'s m = M f′, c = M f″ + C f′,
/// g = G, and f′, f″.
#[derive(Clone, Copy, Debug)]
pub struct PathTerms<const N: usize> {
    /// M f′.
    pub m: SVector<f64, N>,
    /// M f″ + C(f, f′) f′.
    pub c: SVector<f64, N>,
    /// G.
    pub g: SVector<f64, N>,
    /// f′.
    pub df: SVector<f64, N>,
    /// f″.
    pub ddf: SVector<f64, N>,
}

/// The worst ratio of one kind of limit, and where.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Worst {
    /// The ratio (≤ 1: within the limit).
    pub ratio: f64,
    /// s where it occurs.
    pub s: f64,
    /// Its interval.
    pub interval: usize,
    /// The joint (0-based).
    pub joint: usize,
}

impl Worst {
    fn update(&mut self, ratio: f64, s: f64, interval: usize, joint: usize) {
        if !(ratio <= self.ratio) {
            *self = Worst { ratio, s, interval, joint };
        }
    }
}

/// The result of [`Plan::check`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Check {
    /// Worst torque ratio.
    pub torque: Worst,
    /// Worst joint velocity ratio (0 without velocity limits).
    pub velocity: Worst,
    /// Worst joint acceleration ratio (0 without acceleration limits).
    pub acceleration: Worst,
    /// b finite, ≥ 0 and 0 at both ends, T finite and > 0.
    pub speed_sane: bool,
    /// Points per interval checked (plus one).
    pub per_interval: usize,
}

impl Check {
    /// The worst of the three ratios.
    pub fn worst(&self) -> Worst {
        [self.torque, self.velocity, self.acceleration].into_iter().fold(Worst::default(), |a, b| {
            if !(b.ratio <= a.ratio) {
                b
            } else {
                a
            }
        })
    }

    /// True when every limit holds within `tolerance` (relative) and the speeds are sane.
    pub fn passes(&self, tolerance: f64) -> bool {
        self.speed_sane && self.worst().ratio <= 1.0 + tolerance
    }
}

/// The same program in the plain form of Verscheure et al.: b_0…b_K, a_0…a_K−1 and the
/// torques at both ends of every interval are all variables, tied by the equalities
/// b_k+1 − b_k = 2a_kΔs_k and τ = m a + c b + g (a zero cone), with box constraints on τ, and
/// every other row of the reduced form in the b variables. It has the optimum of [`solve`],
/// which falls back to it when the reduced program does not converge fully;
/// `cargo bench -p ptvc-host --bench planner` shows what eliminating a and τ buys.
pub fn solve_unreduced<const N: usize>(
    points: &[GridPoint<N>],
    limits: &PlanLimits<N>,
) -> Result<Plan, PlanError> {
    let (rows, caps) = constraints(points, limits);
    solve_unreduced_in_unit(points, limits, b_unit(points, &rows, &caps))
}

fn solve_unreduced_in_unit<const N: usize>(
    points: &[GridPoint<N>],
    limits: &PlanLimits<N>,
    unit: f64,
) -> Result<Plan, PlanError> {
    let started = Instant::now();
    let k_int = points.len() - 1;
    let (rows, caps) = constraints(points, limits);
    // Layout: b_0..b_K, a_0..a_{K−1}, τ_start (K·N), τ_end (K·N), c_0..c_K, d_0..d_{K−1}.
    let b = |k: usize| k;
    let a = |k: usize| k_int + 1 + k;
    let tau = |end: usize, k: usize, i: usize| 2 * k_int + 1 + (end * k_int + k) * N + i;
    let c = |k: usize| 2 * k_int + 1 + 2 * k_int * N + k;
    let d = |k: usize| 3 * k_int + 2 + 2 * k_int * N + k;
    let n_var = 4 * k_int + 2 + 2 * k_int * N;
    let mut t = Triplets::default();
    // Zero cone: b_0 = b_K = 0, (34), and the torque equalities.
    t.put(t.row, Some(b(0)), 1.0);
    t.rhs.push(0.0);
    t.put(t.row + 1, Some(b(k_int)), 1.0);
    t.rhs.push(0.0);
    t.row += 2;
    for k in 0..k_int {
        let ds = points[k + 1].s - points[k].s;
        t.put(t.row, Some(b(k + 1)), 1.0);
        t.put(t.row, Some(b(k)), -1.0);
        t.put(t.row, Some(a(k)), -2.0 * ds);
        t.rhs.push(0.0);
        t.row += 1;
        for (end, node) in [(0, k), (1, k + 1)] {
            let p = &points[node];
            for i in 0..N {
                // τ − m a − c b = g
                t.put(t.row, Some(tau(end, k, i)), 1.0);
                t.put(t.row, Some(a(k)), -p.m[i] * unit);
                t.put(t.row, Some(b(node)), -p.c[i] * unit);
                t.rhs.push(p.g[i]);
                t.row += 1;
            }
        }
    }
    let n_zero = t.row;
    // Nonnegative cone: torque boxes.
    for k in 0..k_int {
        for end in 0..2 {
            for i in (0..N).filter(|&i| limits.upper[i].is_finite() && limits.lower[i].is_finite()) {
                t.put(t.row, Some(tau(end, k, i)), 1.0);
                t.rhs.push(limits.upper[i]);
                t.put(t.row + 1, Some(tau(end, k, i)), -1.0);
                t.rhs.push(-limits.lower[i]);
                t.row += 2;
            }
        }
    }
    // Every constraint of the reduced form too (joint velocity and acceleration limits, caps
    // on b, tightened and velocity-dependent limits), in the b variables: both forms impose
    // exactly the same set.
    linear_rows(&rows, &caps, unit, |k| Some(b(k)), &mut t);
    let n_nonneg = t.row - n_zero;
    let mut cones = vec![SupportedConeT::ZeroConeT(n_zero), SupportedConeT::NonnegativeConeT(n_nonneg)];
    push_time_cones(0..k_int + 1, k_int, |k| Some(b(k)), |k| Some(c(k)), d, &mut t, &mut cones);
    let constraints = t.row;
    let solver = minimise_time(points, n_var, t, &cones, d, 200)?;
    let status = solver.solution.status;
    if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
        return Err(PlanError::Solver(format!("{status:?}")));
    }
    let x = &solver.solution.x;
    let bs = (0..=k_int).map(|k| x[b(k)] * unit).collect();
    let status = format!("{status:?} (plain form)");
    Ok(profile(points, bs, solver.solution.iterations, status, n_var, constraints, started))
}

/// Sparse constraint rows under construction: A as triplets, the right-hand side, the row count.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    rhs: Vec<f64>,
    row: usize,
}

impl Triplets {
    /// A_{r,c} = v, skipped for an eliminated variable (`None`) or a zero.
    fn put(&mut self, r: usize, c: Option<usize>, v: f64) {
        if let Some(c) = c {
            if v != 0.0 {
                self.rows.push(r);
                self.cols.push(c);
                self.vals.push(v);
            }
        }
    }
}

/// The cones of the travel time Σ 2Δs_k d_k (35): c_k² ≤ b_k, i.e. (b_k + 1, 2c_k, b_k − 1) ∈ SOC,
/// for the nodes in `nodes`, and d_k (c_k + c_k+1) ≥ 1, i.e. (d_k + e, 2, d_k − e) ∈ SOC with
/// e = c_k + c_k+1, for every interval. `b`, `c`, `d` map to variable indices (`None` where the
/// form has eliminated the variable).
fn push_time_cones(
    nodes: std::ops::Range<usize>,
    k_int: usize,
    b: impl Fn(usize) -> Option<usize>,
    c: impl Fn(usize) -> Option<usize>,
    d: impl Fn(usize) -> usize,
    t: &mut Triplets,
    cones: &mut Vec<SupportedConeT<f64>>,
) {
    for k in nodes {
        t.put(t.row, b(k), -1.0);
        t.put(t.row + 1, c(k), -2.0);
        t.put(t.row + 2, b(k), -1.0);
        t.rhs.extend([1.0, 0.0, -1.0]);
        t.row += 3;
        cones.push(SupportedConeT::SecondOrderConeT(3));
    }
    for k in 0..k_int {
        t.put(t.row, Some(d(k)), -1.0);
        t.put(t.row, c(k), -1.0);
        t.put(t.row, c(k + 1), -1.0);
        t.put(t.row + 2, Some(d(k)), -1.0);
        t.put(t.row + 2, c(k), 1.0);
        t.put(t.row + 2, c(k + 1), 1.0);
        t.rhs.extend([0.0, 2.0, 0.0]);
        t.row += 3;
        cones.push(SupportedConeT::SecondOrderConeT(3));
    }
}
