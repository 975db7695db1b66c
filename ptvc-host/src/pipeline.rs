//! Scenario → planned speed profile → table bytes.

use crate::arm::Arm;
use crate::joint_path::{grid_with_junctions, JointPath, JointSample};
use crate::planner::{self, GridPoint, Plan, PlanLimits};
use crate::scenario::Scenario;
use crate::{Error, Result};
use nalgebra::{SVector, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::table::{table_bytes, write_table, Row};
use ptvc_core::Real;

/// Points per interval of the dense torque check.
pub const DENSE_POINTS: usize = 10;
/// Largest accepted dense torque ratio.
pub const DENSE_RATIO_LIMIT: f64 = 1.005;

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
    /// Worst |τ|/limit over the dense resampling.
    pub dense_torque_ratio: f64,
    /// Grid refinements made to bring the dense ratio under the limit.
    pub refinements: usize,
}

/// The path quantities of (30)–(31) at one sample: m = M f′, c = M f″ + C(f, f′) f′, g = G.
pub fn grid_point<A: Arm<N>, const N: usize>(arm: &A, p: &JointSample<N>) -> GridPoint<N> {
    let m = arm.mass_matrix(&p.q);
    let c = m * p.ddf + arm.coriolis_matrix(&p.q, &p.df) * p.df;
    GridPoint { s: p.s, m: m * p.df, c, g: arm.gravity(&p.q), df: p.df, ddf: p.ddf, b_max: f64::INFINITY }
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
/// intervals (the scenario's unless given).
pub fn plan<A: Arm<N>, const N: usize>(
    scenario: &Scenario,
    arm: A,
    grid: Option<usize>,
) -> Result<Planned<A, N>> {
    let path = JointPath::from_scenario(scenario, arm)?;
    let intervals = grid.unwrap_or(scenario.planner.grid);
    if intervals < 2 {
        return Err(Error::Input("the grid needs at least 2 intervals".into()));
    }
    let upper: SVector<f64, N> = vector(&scenario.limits.plan) * scenario.limits.plan_reserve;
    let limits = PlanLimits {
        lower: -upper,
        upper,
        velocity: scenario.planner.joint_velocity_limit.as_deref().map(vector),
        acceleration: scenario.planner.joint_acceleration_limit.as_deref().map(vector),
    };
    let mut grid = grid_with_junctions(path.length(), intervals, path.junctions());
    let mut refinements = 0;
    loop {
        let samples = path.sample_grid(&grid)?;
        let caps = deviation_caps(scenario, &path, &samples)?;
        let points: Vec<GridPoint<N>> =
            samples.iter().zip(&caps).map(|(p, &b_max)| GridPoint { b_max, ..grid_point(&arm, p) }).collect();
        let plan = planner::solve(&points, &limits)?;
        let (ratio, worst) = plan.dense_torque_ratio(DENSE_POINTS, &limits, |s, k| {
            let near = samples[k].q;
            let p = path.sample(s, Some(&near)).map(|p| grid_point(&arm, &p)).unwrap_or(points[k]);
            (p.m, p.c, p.g)
        });
        if ratio <= DENSE_RATIO_LIMIT || refinements >= 4 {
            return Ok(Planned { path, samples, plan, limits, dense_torque_ratio: ratio, refinements });
        }
        // Refine around the worst interval and solve again.
        let lo = worst.saturating_sub(2);
        let hi = (worst + 3).min(grid.len() - 1);
        let extra: Vec<f64> = (lo..hi).map(|k| 0.5 * (grid[k] + grid[k + 1])).collect();
        grid.extend(extra);
        grid.sort_by(f64::total_cmp);
        refinements += 1;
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
        write_table(&mut out, fingerprint, &rows).map_err(|e| Error::Table(e.to_string()))?;
        Ok(out)
    }
}
