//! The joint path f(s) = IK(p(s)) with f′, f″ from differential kinematics (paper Section 4.2).

use crate::arm::{jacobian_conditioning, joint_derivatives, Arm};
use crate::geometry::{CartesianPath, PathPoint};
use crate::scenario::IkConfig;
use crate::Error;
use nalgebra::SVector;

/// Smallest singular value of J accepted on a path (m).
pub const SINGULAR_TOLERANCE: f64 = 1e-3;

/// f, f′, f″ and the Cartesian point at one s.
#[derive(Clone, Copy, Debug)]
pub struct JointSample<const N: usize> {
    /// s (m).
    pub s: f64,
    /// f(s).
    pub q: SVector<f64, N>,
    /// f′(s).
    pub df: SVector<f64, N>,
    /// f″(s).
    pub ddf: SVector<f64, N>,
    /// The Cartesian point and frame.
    pub point: PathPoint,
}

/// A Cartesian path seen through a robot's inverse kinematics.
#[derive(Clone, Debug)]
pub struct JointPath<A, const N: usize> {
    /// The robot.
    pub arm: A,
    /// The Cartesian path.
    pub path: CartesianPath,
    /// IK branch.
    pub ik: IkConfig,
}

fn unwrap_near<const N: usize>(q: &mut SVector<f64, N>, near: &SVector<f64, N>) {
    use std::f64::consts::TAU;
    for i in 0..N {
        q[i] -= ((q[i] - near[i]) / TAU).round() * TAU;
    }
}

impl<A: Arm<N>, const N: usize> JointPath<A, N> {
    /// Samples the path at s; angles unwrapped to lie within π of `near`.
    pub fn sample(&self, s: f64, near: Option<&SVector<f64, N>>) -> Result<JointSample<N>, Error> {
        let point = self.path.at(s);
        let mut q = self.arm.inverse_kinematics(&point.p, &self.ik).ok_or_else(|| {
            Error::Plan(format!("path point {:?} at s = {s:.4} m is out of reach", point.p.as_slice()))
        })?;
        if let Some(n) = near {
            unwrap_near(&mut q, n);
        }
        if jacobian_conditioning(&self.arm, &q) < SINGULAR_TOLERANCE {
            return Err(Error::Plan(format!(
                "the path passes through a kinematic singularity at s = {s:.4} m"
            )));
        }
        let (df, ddf) = joint_derivatives(&self.arm, &q, &point.d1, &point.d2)
            .ok_or_else(|| Error::Plan(format!("the Jacobian is singular at s = {s:.4} m")))?;
        Ok(JointSample { s, q, df, ddf, point })
    }

    /// Samples every s of a grid in order, unwrapping angles continuously.
    pub fn sample_grid(&self, grid: &[f64]) -> Result<Vec<JointSample<N>>, Error> {
        let mut out: Vec<JointSample<N>> = Vec::with_capacity(grid.len());
        for &s in grid {
            let near = out.last().map(|p| p.q);
            let sample = self.sample(s, near.as_ref())?;
            if let Some(prev) = out.last() {
                // A jump much larger than f′ allows means the IK switched branch.
                let step = (sample.q - prev.q).amax();
                let allowed = 10.0 * (s - prev.s) * prev.df.amax().max(sample.df.amax()) + 1e-6;
                if step > allowed {
                    return Err(Error::Plan(format!(
                        "the inverse kinematics jumps by {step:.3} rad near s = {s:.4} m (branch change or singularity)"
                    )));
                }
            }
            out.push(sample);
        }
        Ok(out)
    }
}

/// A grid of `intervals` intervals over [0, length], uniform except that the point nearest to
/// each junction is moved onto it (so no interval straddles a change of segment).
pub fn grid_with_junctions(length: f64, intervals: usize, junctions: &[f64]) -> Vec<f64> {
    let mut grid: Vec<f64> = (0..=intervals).map(|k| length * k as f64 / intervals as f64).collect();
    for &j in junctions {
        let k = ((j / length) * intervals as f64).round() as usize;
        let k = k.clamp(1, intervals - 1);
        grid[k] = j;
    }
    grid.sort_by(f64::total_cmp);
    grid.dedup_by(|a, b| (*a - *b).abs() < 1e-12);
    grid
}
