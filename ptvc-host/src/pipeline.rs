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
    GridPoint { s: p.s, m: m * p.df, c, g: arm.gravity(&p.q), df: p.df, ddf: p.ddf }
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
        let points: Vec<GridPoint<N>> = samples.iter().map(|p| grid_point(&arm, p)).collect();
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
