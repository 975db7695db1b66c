//! Scenario → planned speed profile → table bytes.

use crate::arm::Arm;
use crate::joint_path::{grid_with_junctions, JointCurve, JointPath, JointSample};
use crate::planner::{self, Check, GridPoint, JointBounds, PathTerms, Plan, PlanError, PlanLimits};
use crate::scenario::{LimitLaw, Scenario, Solver};
use crate::{Error, Result};
use nalgebra::{SVector, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::table::{table_bytes, write_table_with_flags, Row};
use ptvc_core::Real;

/// Points per interval of the dense check (plus one).
pub const DENSE_POINTS: usize = 10;
/// The guarantee of every written plan: on the dense check no torque, joint velocity or
/// joint acceleration exceeds its limit by more than this fraction. Where a plan exceeds it
/// between grid points (the limits are imposed at both ends of every interval, so the excess
/// is O(Δs²)), the limits at the offending interval's ends are tightened by the excess and
/// the plan solved again; a plan that still fails after [`MAX_TIGHTENINGS`] is refused.
pub const DENSE_TOLERANCE: f64 = 1e-6;
/// Rounds of tightening before a plan that fails its check is refused.
pub const MAX_TIGHTENINGS: usize = 12;
/// Rounds of the sequential convex scheme for velocity-dependent limits; it stops earlier
/// when T changes by less than [`SCP_TOLERANCE`].
pub const MAX_SCP_ROUNDS: usize = 30;
/// Relative change of T that ends the sequential convex scheme.
pub const SCP_TOLERANCE: f64 = 1e-7;

/// A planned scenario: path, samples, plan and its dense check.
#[derive(Clone, Debug)]
pub struct Planned<A, const N: usize> {
    /// The joint path.
    pub path: JointPath<A, N>,
    /// Samples at the grid points.
    pub samples: Vec<JointSample<N>>,
    /// The solved profile.
    pub plan: Plan,
    /// Limits the plan was made for (after the reserve).
    pub limits: PlanLimits<N>,
    /// The independent check of the plan that was written.
    pub check: Check,
    /// Rounds of tightening the limits where the dense check found an excess.
    pub tightenings: usize,
    /// Rounds of the sequential convex scheme (1 for constant limits).
    pub scp_rounds: usize,
}

/// The path quantities of (30)–(31) at one sample: m = M f′, c = M f″ + C(f, f′) f′, g = G.
pub fn grid_point<A: Arm<N>, const N: usize>(arm: &A, p: &JointSample<N>) -> GridPoint<N> {
    let m = arm.mass_matrix(&p.q);
    let c = m * p.ddf + arm.coriolis_matrix(&p.q, &p.df) * p.df;
    GridPoint::new(p.s, m * p.df, c, arm.gravity(&p.q), p.df, p.ddf)
}

/// Deviation-aware planning (Section 6.4; the bounds are this project's, not the paper's):
/// per grid point, the largest b = ṡ² that keeps the predicted transversal deviation below
/// δmax.
///
/// - Where the radius of curvature R = 1/κ varies, (57) with Ṙ = R′ṡ and the transversal
///   gain K⊥ gives the quasi-steady deviation δ ≈ |R′| ṡ / (2 K⊥ R²), so
///   b ≤ (2 K⊥ R² δmax / |R′|)² (linear in b). R′ comes from central differences inside a
///   segment. Lines (κ below the controller's κ_low) and arcs (R′ = 0) are not limited.
/// - At a junction the center of curvature jumps together with R, and (57)'s fixed-center
///   picture does not apply. What deviates there is the step of the reference acceleration,
///   Δ(κn) ṡ², which a model wrong by a fraction ε turns into a torque error; the PD loop of
///   (36) with K_p = ω0² holds such a step error at about ε |Δ(κn)| ṡ² / ω0². So
///   b ≤ δmax ω0² / (ε |Δ(κn)|) at the junction's grid point.
pub fn deviation_caps<A: Arm<N>, const N: usize>(
    scenario: &Scenario,
    path: &JointPath<A, N>,
    samples: &[JointSample<N>],
) -> Result<Vec<f64>> {
    let mut caps = vec![f64::INFINITY; samples.len()];
    let Some(delta) = scenario.planner.deviation_bound else { return Ok(caps) };
    if !(delta.is_finite() && delta > 0.0) {
        return Err(Error::Input(format!(
            "planner.deviation_bound = {delta}: must be a positive length (m)"
        )));
    }
    let eps = scenario.planner.deviation_model_error;
    if !(eps.is_finite() && eps > 0.0) {
        return Err(Error::Input(format!("planner.deviation_model_error = {eps}: must be positive")));
    }
    let c = &scenario.controller;
    let junctions = path.junctions();
    let across_junction = |a: f64, b: f64| junctions.iter().any(|&j| j > a + 1e-12 && j < b - 1e-12);
    for k in 1..samples.len().saturating_sub(1) {
        let (prev, here, next) = (&samples[k - 1], &samples[k], &samples[k + 1]);
        let kappa = [prev, here, next].map(|p| p.point.frame.curvature);
        if kappa.iter().any(|&x| x < c.kappa_low) || across_junction(prev.s, next.s) {
            continue;
        }
        let radius = kappa.map(|x| 1.0 / x);
        let dr = (radius[2] - radius[0]) / (next.s - prev.s);
        if dr.abs() > 1e-9 {
            caps[k] = (2.0 * c.k_perp * radius[1] * radius[1] * delta / dr.abs()).powi(2);
        }
    }
    for &j in junctions {
        let Some(k) = samples.iter().position(|p| (p.s - j).abs() < 1e-9) else { continue };
        let h = 1e-7;
        let before = path.sample(j - h, Some(&samples[k].q))?;
        let after = path.sample(j + h, Some(&samples[k].q))?;
        let step = (after.point.d2 - before.point.d2).norm();
        if step > 1e-9 {
            caps[k] = caps[k].min(delta * c.omega0 * c.omega0 / (eps * step));
        }
    }
    Ok(caps)
}

fn vector<const N: usize>(v: &[f64]) -> SVector<f64, N> {
    SVector::from_fn(|i, _| v[i])
}

/// Plans a scenario for `arm` (the nominal model, or the true one for t*_true) on `grid`
/// intervals (the scenario's unless given), with the scenario's planning limits.
pub fn plan<A: Arm<N>, const N: usize>(
    scenario: &Scenario,
    arm: A,
    grid: Option<usize>,
) -> Result<Planned<A, N>> {
    let law = LimitLaw::Constant { max: scenario.limits.plan.clone() };
    plan_with_law(scenario, arm, grid, &law)
}

/// Plans a scenario with the torque-limit law `law` (times the scenario's planning reserve):
/// constant limits in one solve, velocity-dependent (back-EMF) ones by the sequential convex
/// scheme of [`PlanLimits::torque_slope`]. Every plan returned has passed its dense check
/// within [`DENSE_TOLERANCE`].
pub fn plan_with_law<A: Arm<N>, const N: usize>(
    scenario: &Scenario,
    arm: A,
    grid: Option<usize>,
    law: &LimitLaw,
) -> Result<Planned<A, N>> {
    let path = JointPath::from_scenario(scenario, arm)?;
    let intervals = grid.unwrap_or(scenario.planner.grid);
    if intervals < 2 {
        return Err(Error::Input("the grid needs at least 2 intervals".into()));
    }
    let reserve = scenario.limits.plan_reserve;
    let (upper, torque_slope): (SVector<f64, N>, _) = match law {
        LimitLaw::Constant { max } => (vector(max) * reserve, None),
        LimitLaw::BackEmf { stall, slope } => (vector(stall) * reserve, Some(vector(slope) * reserve)),
    };
    let limits = PlanLimits {
        lower: -upper,
        upper,
        torque_slope,
        velocity: scenario.planner.joint_velocity_limit.as_deref().map(|v| JointBounds::symmetric(vector(v))),
        acceleration: scenario
            .planner
            .joint_acceleration_limit
            .as_deref()
            .map(|v| JointBounds::symmetric(vector(v))),
    };
    let grid = grid_with_junctions(path.length(), intervals, path.junctions());
    let samples = path.sample_grid(&grid)?;
    let caps = deviation_caps(scenario, &path, &samples)?;
    let mut points: Vec<GridPoint<N>> =
        samples.iter().zip(&caps).map(|(p, &b_max)| GridPoint { b_max, ..grid_point(&arm, p) }).collect();
    // The exact path quantities at any s, for the check (near the interval's samples, so
    // that the inverse kinematics stays on the branch).
    let terms = |s: f64, k: usize| -> PathTerms<N> {
        let p = path
            .sample(s, Some(&samples[k].q))
            .map(|p| grid_point(&arm, &p))
            .unwrap_or_else(|_| grid_point(&arm, &samples[k]));
        PathTerms { m: p.m, c: p.c, g: p.g, df: p.df, ddf: p.ddf }
    };
    let mut scp_rounds = 0;
    let mut tightenings = 0;
    let mut previous_time = f64::INFINITY;
    loop {
        scp_rounds += 1;
        let unit = match path.source {
            crate::joint_path::PathSource::Joint(_) => " rad",
            crate::joint_path::PathSource::Cartesian { .. } => " m",
        };
        let (plan, check, rounds) = solve_checked(&mut points, &limits, scenario.planner.solver, &terms)
            .map_err(|e| match e {
                Error::Planner(p) => Error::Planner(p.in_unit(unit)),
                other => other,
            })?;
        tightenings += rounds;
        let converged = limits.torque_slope.is_none()
            || (previous_time - plan.time).abs() <= SCP_TOLERANCE * plan.time
            || scp_rounds >= MAX_SCP_ROUNDS;
        if converged {
            return Ok(Planned { path, samples, plan, limits, check, tightenings, scp_rounds });
        }
        // Next round: the tangents of √b at this plan (conservative at any tangent point, so
        // every round's plan holds the true law, and T does not grow from round to round).
        previous_time = plan.time;
        for (p, b) in points.iter_mut().zip(&plan.b) {
            p.sqrt_b_tangent = b.max(0.0).sqrt();
        }
    }
}

/// A kinematics-only plan of a joint-space curve (no robot dynamics).
#[derive(Clone, Debug)]
pub struct Retimed {
    /// The profile (stretched to the desired duration, if one was asked).
    pub plan: Plan,
    /// Its independent check.
    pub check: Check,
    /// The time-optimal T on this grid (s).
    pub optimal_time: f64,
    /// Rounds of tightening.
    pub tightenings: usize,
}

/// Retimes the joint-space curve `curve` on the grid `grid` (s values, first 0, last the
/// curve's length) under joint velocity and acceleration bounds, as toppra does: no
/// dynamics, any N. With `duration` the profile is the optimum slowed down uniformly to take
/// exactly that long; a duration below the optimum is refused. Every plan returned has
/// passed its dense check within [`DENSE_TOLERANCE`].
pub fn retime<const N: usize>(
    curve: &JointCurve<N>,
    grid: &[f64],
    velocity: Option<JointBounds<N>>,
    acceleration: Option<JointBounds<N>>,
    solver: Solver,
    duration: Option<f64>,
) -> Result<Retimed> {
    if velocity.is_none() && acceleration.is_none() {
        return Err(Error::Input("kinematic planning needs joint velocity or acceleration limits".into()));
    }
    for b in velocity.iter().chain(&acceleration) {
        let ok = (0..N).all(|i| {
            b.lower[i] < 0.0 && b.upper[i] > 0.0 && b.lower[i].is_finite() && b.upper[i].is_finite()
        });
        if !ok {
            return Err(Error::Input("joint limits need lower < 0 < upper, finite".into()));
        }
    }
    if grid.len() < 2
        || grid[0] != 0.0
        || (grid[grid.len() - 1] - curve.length()).abs() > 1e-12 * curve.length().max(1.0)
    {
        return Err(Error::Input(
            "the grid must run from 0 to the curve's length in at least one interval".into(),
        ));
    }
    let infinite = SVector::<f64, N>::repeat(f64::INFINITY);
    let limits = PlanLimits { lower: -infinite, upper: infinite, torque_slope: None, velocity, acceleration };
    let zero = SVector::<f64, N>::zeros();
    let terms = |s: f64, _k: usize| {
        let (_, df, ddf) = curve.at(s);
        PathTerms { m: zero, c: zero, g: zero, df, ddf }
    };
    let mut points: Vec<GridPoint<N>> = grid
        .iter()
        .map(|&s| {
            let t = terms(s, 0);
            GridPoint::new(s, zero, zero, zero, t.df, t.ddf)
        })
        .collect();
    let (plan, check, tightenings) = solve_checked(&mut points, &limits, solver, &terms)?;
    let optimal_time = plan.time;
    let plan = match duration {
        None => plan,
        Some(d) if d.is_finite() && d >= optimal_time => plan.stretched(d),
        Some(d) => {
            return Err(Error::Plan(format!(
                "the desired duration {d} s is shorter than the optimum {optimal_time} s on this grid"
            )))
        }
    };
    let check = if duration.is_some() { plan.check(DENSE_POINTS, &limits, terms) } else { check };
    if !check.passes(DENSE_TOLERANCE) {
        let w = check.worst();
        return Err(PlanError::Check {
            unit: "",
            what: "a joint limit",
            ratio: w.ratio,
            joint: w.joint + 1,
            s: w.s,
        }
        .into());
    }
    Ok(Retimed { plan, check, optimal_time, tightenings })
}

/// Solves on `points`, checks the plan densely, and where it exceeds a limit by more than
/// [`DENSE_TOLERANCE`] tightens the limits at both ends of the offending intervals by the
/// excess and solves again. Returns the plan, its check and the rounds of tightening.
pub fn solve_checked<const N: usize>(
    points: &mut [GridPoint<N>],
    limits: &PlanLimits<N>,
    solver: Solver,
    terms: &impl Fn(f64, usize) -> PathTerms<N>,
) -> Result<(Plan, Check, usize)> {
    let mut rounds = 0;
    loop {
        let plan = match solver {
            Solver::Reachability => crate::reachability::solve(points, limits)?.plan,
            Solver::Socp => {
                // The interior-point solve is cross-checked by the reachability profile of the
                // same constraints, which is feasible: a solve that stopped short of the
                // optimum (AlmostSolved, an iteration cap) shows as a longer T, and the shorter
                // of the two is kept.
                // In the unit of the reachability profile's largest b (the optimum's scale).
                let reach = crate::reachability::solve(points, limits);
                let unit = reach.as_ref().ok().map(|r| r.plan.b.iter().copied().fold(0.0, f64::max));
                let socp = planner::solve_in_unit(points, limits, unit)?;
                match reach {
                    Ok(r) if r.plan.time < socp.time * (1.0 - 1e-6) => Plan {
                        status: format!(
                            "{} (the SOCP's {} gave T = {} s)",
                            r.plan.status, socp.status, socp.time
                        ),
                        ..r.plan
                    },
                    _ => socp,
                }
            }
        };
        let check = plan.check(DENSE_POINTS, limits, terms);
        if check.passes(DENSE_TOLERANCE) {
            return Ok((plan, check, rounds));
        }
        let worst = check.worst();
        if !check.speed_sane || rounds >= MAX_TIGHTENINGS || !worst.ratio.is_finite() {
            let what = if !check.speed_sane {
                "the speed profile (b finite, ≥ 0, 0 at both ends)"
            } else if worst == check.torque {
                "torque"
            } else if worst == check.velocity {
                "joint velocity"
            } else {
                "joint acceleration"
            };
            return Err(PlanError::Check {
                unit: "",
                what,
                ratio: worst.ratio,
                joint: worst.joint + 1,
                s: worst.s,
            }
            .into());
        }
        // Every interval over the tolerance: scale its end points' limits down by its excess.
        let per_interval = plan.interval_ratios(DENSE_POINTS, limits, terms);
        for (k, excess) in per_interval.iter().enumerate() {
            if *excess > 1.0 + DENSE_TOLERANCE {
                for p in [k, k + 1] {
                    points[p].limit_scale /= excess;
                }
            }
        }
        rounds += 1;
    }
}

impl<A: Arm<N>, const N: usize> Planned<A, N> {
    /// The table rows in scalar T.
    pub fn rows<T: Real>(&self) -> Vec<Row<T, N>> {
        let t = |x: f64| T::of(x);
        let v3 = |v: &Vector3<f64>| Vector3::new(t(v.x), t(v.y), t(v.z));
        let vn = |v: &SVector<f64, N>| SVector::<T, N>::from_fn(|i, _| t(v[i]));
        let last = self.samples.len() - 1;
        self.samples
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let fr = &p.point.frame;
                Row {
                    s: t(p.s),
                    b: t(self.plan.b[k]),
                    a: if k < last { t(self.plan.a[k]) } else { T::zero() },
                    f: vn(&p.q),
                    df: vn(&p.df),
                    ddf: vn(&p.ddf),
                    p: v3(&p.point.p),
                    frame: NaturalFrame {
                        tangent: v3(&fr.tangent),
                        normal: v3(&fr.normal),
                        binormal: v3(&fr.binormal),
                        curvature: t(fr.curvature),
                    },
                }
            })
            .collect()
    }

    /// The table bytes in scalar T, sealed for the model `fingerprint`.
    pub fn table<T: Real>(&self, fingerprint: u32) -> Result<Vec<u8>> {
        let rows = self.rows::<T>();
        let mut out = vec![0u8; table_bytes(rows.len(), N, T::BYTES)];
        let flags = match self.path.source {
            crate::joint_path::PathSource::Joint(_) => ptvc_core::table::JOINT_SPACE_PATH,
            crate::joint_path::PathSource::Cartesian { ref orientation, .. } if orientation.is_pose() => {
                ptvc_core::table::TOOL_ORIENTATION
            }
            crate::joint_path::PathSource::Cartesian { .. } => 0,
        };
        write_table_with_flags(&mut out, fingerprint, flags, &rows)
            .map_err(|e| Error::Table(e.to_string()))?;
        Ok(out)
    }
}
