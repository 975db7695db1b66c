//! The joint path f(s) and its derivatives (paper Section 4.2), from either source:
//! a Cartesian path through the inverse kinematics (f′ = J⁺p′, f″ = J⁺(p″ − J̇f′)), or a path
//! given in joint space — waypoints (natural cubic spline) or a CSV of s, q, q′, q″ — whose
//! Cartesian curve is FK(f(s)) with p′ = J f′ and p″ = J f″ + J̇ f′.

use crate::arm::Arm;
use crate::geometry::{CartesianPath, PathPoint};
use crate::ik::OrientationLaw;
use crate::scenario::{IkConfig, Scenario};
use crate::Error;
use nalgebra::{Matrix3, SVector, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::sample::{hermite5_knots, Knot};
use std::path::Path;

/// Smallest singular value of J accepted on a path (m).
pub const SINGULAR_TOLERANCE: f64 = 1e-3;

/// f, f′, f″ and the Cartesian point at one s.
#[derive(Clone, Copy, Debug)]
pub struct JointSample<const N: usize> {
    /// s.
    pub s: f64,
    /// f(s).
    pub q: SVector<f64, N>,
    /// f′(s).
    pub df: SVector<f64, N>,
    /// f″(s).
    pub ddf: SVector<f64, N>,
    /// The Cartesian point, its s-derivatives and frame.
    pub point: PathPoint,
}

/// A joint-space curve: knots with f, f′, f″, quintic Hermite pieces between them.
#[derive(Clone, Debug)]
pub struct JointCurve<const N: usize> {
    knots: Vec<Knot<f64, N>>,
}

impl<const N: usize> JointCurve<N> {
    /// From knots with strictly increasing s and finite values.
    pub fn new(knots: Vec<Knot<f64, N>>) -> Result<Self, Error> {
        if knots.len() < 2 {
            return Err(Error::Input("a joint path needs at least 2 points".into()));
        }
        if knots[0].s != 0.0 {
            return Err(Error::Input(format!("a joint path starts at s = 0, not {}", knots[0].s)));
        }
        for (i, k) in knots.iter().enumerate() {
            let finite = k.f.iter().chain(k.df.iter()).chain(k.ddf.iter()).all(|x| x.is_finite());
            if !finite || !k.s.is_finite() {
                return Err(Error::Input(format!("joint path point {i} (s = {}) is not finite", k.s)));
            }
            if i > 0 && k.s <= knots[i - 1].s {
                return Err(Error::Input(format!("joint path point {i}: s = {} does not increase", k.s)));
            }
        }
        Ok(JointCurve { knots })
    }

    /// Natural cubic spline (C², zero curvature at the ends) through waypoints, with s the
    /// cumulative joint-space chord length (rad).
    pub fn through_waypoints(points: &[SVector<f64, N>]) -> Result<Self, Error> {
        let mut s = vec![0.0; points.len()];
        for i in 1..points.len() {
            let chord = (points[i] - points[i - 1]).norm();
            if chord < 1e-12 {
                return Err(Error::Input(format!("joint waypoints {} and {i} coincide", i - 1)));
            }
            s[i] = s[i - 1] + chord;
        }
        Self::spline(points, &s, SplineEnds::Natural)
    }

    /// The C² cubic spline through `points` at the parameters `s` (strictly increasing, from
    /// 0), with the given end conditions, as quintic Hermite knots that reproduce it exactly.
    pub fn spline(points: &[SVector<f64, N>], s: &[f64], ends: SplineEnds) -> Result<Self, Error> {
        let n = points.len();
        if n < 2 || s.len() != n {
            return Err(Error::Input(format!(
                "a spline needs at least 2 waypoints and one s per waypoint ({n} waypoints, {} s)",
                s.len()
            )));
        }
        if let Some(i) = (1..n).find(|&i| s[i] <= s[i - 1] || s[i].is_nan()) {
            return Err(Error::Input(format!("spline parameter s[{i}] = {} does not increase", s[i])));
        }
        let h: Vec<f64> = (0..n - 1).map(|i| s[i + 1] - s[i]).collect();
        let slope = |i: usize| (points[i + 1] - points[i]) / h[i];
        // Second derivatives m_i at the knots from the n×n system of the end conditions and
        // C² continuity inside; solved per joint.
        let mut m = vec![SVector::<f64, N>::zeros(); n];
        let parabola = ends == SplineEnds::NotAKnot && n == 3;
        if parabola {
            // Not-a-knot through three points is the parabola through them.
            let second = (slope(1) - slope(0)) * (2.0 / (h[0] + h[1]));
            m.iter_mut().for_each(|x| *x = second);
        } else if !(n == 2 && ends != SplineEnds::Clamped) {
            let mut a = nalgebra::DMatrix::<f64>::zeros(n, n);
            let mut rhs = nalgebra::DMatrix::<f64>::zeros(n, N);
            for i in 1..n - 1 {
                a[(i, i - 1)] = h[i - 1];
                a[(i, i)] = 2.0 * (h[i - 1] + h[i]);
                a[(i, i + 1)] = h[i];
                let r = (slope(i) - slope(i - 1)) * 6.0;
                rhs.row_mut(i).copy_from(&r.transpose());
            }
            match ends {
                SplineEnds::Natural => {
                    a[(0, 0)] = 1.0;
                    a[(n - 1, n - 1)] = 1.0;
                }
                SplineEnds::Clamped => {
                    // f′ = 0 at both ends.
                    a[(0, 0)] = 2.0 * h[0];
                    a[(0, 1)] = h[0];
                    rhs.row_mut(0).copy_from(&(slope(0) * 6.0).transpose());
                    a[(n - 1, n - 2)] = h[n - 2];
                    a[(n - 1, n - 1)] = 2.0 * h[n - 2];
                    rhs.row_mut(n - 1).copy_from(&(slope(n - 2) * -6.0).transpose());
                }
                SplineEnds::NotAKnot => {
                    // f‴ continuous at the second and the second-to-last knot.
                    a[(0, 0)] = h[1];
                    a[(0, 1)] = -(h[0] + h[1]);
                    a[(0, 2)] = h[0];
                    a[(n - 1, n - 3)] = h[n - 2];
                    a[(n - 1, n - 2)] = -(h[n - 3] + h[n - 2]);
                    a[(n - 1, n - 1)] = h[n - 3];
                }
            }
            let sol =
                a.lu().solve(&rhs).ok_or_else(|| Error::Input("the spline system is singular".into()))?;
            for (i, mi) in m.iter_mut().enumerate() {
                *mi = SVector::from_fn(|j, _| sol[(i, j)]);
            }
        }
        let knots = (0..n)
            .map(|i| {
                let df = if i < n - 1 {
                    slope(i) - (m[i] * 2.0 + m[i + 1]) * (h[i] / 6.0)
                } else {
                    slope(i - 1) + (m[i - 1] + m[i] * 2.0) * (h[i - 1] / 6.0)
                };
                Knot { s: s[i], f: points[i], df, ddf: m[i] }
            })
            .collect();
        JointCurve::new(knots)
    }

    /// Reads a CSV of s, q1…qN, q1′…qN′, q1″…qN″ (a header line and `#` comments allowed).
    pub fn from_csv(path: &Path) -> Result<Self, Error> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
        let mut knots = Vec::new();
        for (line_no, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let at = |m: String| Error::Input(format!("{}:{}: {m}", path.display(), line_no + 1));
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let values: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
            let Ok(values) = values else {
                if knots.is_empty() && line_no == 0 {
                    continue; // header
                }
                return Err(at(format!("not a number in `{line}`")));
            };
            if values.len() != 1 + 3 * N {
                return Err(at(format!(
                    "needs {} columns (s, q, q′, q″ for {N} joints), has {}",
                    1 + 3 * N,
                    values.len()
                )));
            }
            let v = |k: usize| SVector::<f64, N>::from_fn(|i, _| values[1 + k * N + i]);
            knots.push(Knot { s: values[0], f: v(0), df: v(1), ddf: v(2) });
        }
        JointCurve::new(knots).map_err(|e| Error::Input(format!("{}: {e}", path.display())))
    }

    /// Parameter length s_f.
    pub fn length(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.s)
    }

    /// f, f′, f″ at s (clamped to [0, s_f]).
    pub fn at(&self, s: f64) -> (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>) {
        let s = s.clamp(0.0, self.length());
        let k = self.knots.partition_point(|x| x.s <= s).saturating_sub(1).min(self.knots.len() - 2);
        hermite5_knots(&self.knots[k], &self.knots[k + 1], s)
    }
}

/// End conditions of a cubic spline through waypoints.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SplineEnds {
    /// Zero second derivative at both ends.
    #[default]
    Natural,
    /// Zero first derivative at both ends (the robot starts and ends at rest whatever ṡ).
    Clamped,
    /// Third derivative continuous at the second and second-to-last waypoints.
    NotAKnot,
}

/// Where the joint path comes from.
#[derive(Clone, Debug)]
pub enum PathSource<const N: usize> {
    /// A Cartesian path through the inverse kinematics.
    Cartesian {
        /// The path.
        path: CartesianPath,
        /// IK branch.
        ik: IkConfig,
        /// The tool's orientation along it.
        orientation: OrientationLaw,
    },
    /// A path in joint space.
    Joint(JointCurve<N>),
}

/// A path for a robot, sampled as f(s), f′, f″ with its Cartesian point and frame.
#[derive(Clone, Debug)]
pub struct JointPath<A, const N: usize> {
    /// The robot.
    pub arm: A,
    /// The path.
    pub source: PathSource<N>,
}

impl<A: Arm<N>, const N: usize> JointPath<A, N> {
    /// The path of a scenario for `arm`.
    pub fn from_scenario(scenario: &Scenario, arm: A) -> Result<Self, Error> {
        let p = &scenario.path;
        let source = if let Some(w) = &p.joint_waypoints {
            let points: Vec<SVector<f64, N>> = w.iter().map(|q| SVector::from_fn(|i, _| q[i])).collect();
            PathSource::Joint(JointCurve::through_waypoints(&points)?)
        } else if let Some(csv) = &p.joint_csv {
            let file = scenario.base_dir.as_deref().map_or(csv.clone(), |d| d.join(csv));
            PathSource::Joint(JointCurve::from_csv(&file)?)
        } else {
            let path = CartesianPath::from_spec(p)?;
            let seed = scenario.ik.seed.as_ref().map(|q| SVector::<f64, N>::from_fn(|i, _| q[i]));
            let start = seed.and_then(|q| arm.tool_frame(&q)).map_or(Matrix3::identity(), |t| t.rotation);
            let orientation = OrientationLaw::new(&p.orientation, path.length(), &start);
            PathSource::Cartesian { path, ik: scenario.ik.clone(), orientation }
        };
        Ok(JointPath { arm, source })
    }

    /// Path length s_f (m for Cartesian paths, the spline parameter for joint paths).
    pub fn length(&self) -> f64 {
        match &self.source {
            PathSource::Cartesian { path, .. } => path.length(),
            PathSource::Joint(c) => c.length(),
        }
    }

    /// s of the junctions between Cartesian segments (none for joint paths).
    pub fn junctions(&self) -> &[f64] {
        match &self.source {
            PathSource::Cartesian { path, .. } => path.junctions(),
            PathSource::Joint(_) => &[],
        }
    }

    /// Samples the path at s; IK angles unwrapped to lie within π of `near`.
    pub fn sample(&self, s: f64, near: Option<&SVector<f64, N>>) -> Result<JointSample<N>, Error> {
        match &self.source {
            PathSource::Cartesian { path, ik, orientation } => {
                let target = |x: f64| crate::ik::target_at(path, orientation, x);
                let (q, df, ddf) = self.arm.path_point(&target, s, path.length(), ik, near)?;
                Ok(JointSample { s, q, df, ddf, point: path.at(s) })
            }
            PathSource::Joint(curve) => {
                let (q, df, ddf) = curve.at(s);
                // A joint path needs no Jacobian inverse: planning only uses f, f′, f″, and a
                // stretched elbow or a point where the tool stands still (clamped ends,
                // turnarounds) is an ordinary point of it. The Cartesian frame (for the
                // transversal law and the plots) falls back to the direction of p″ where p′ = 0,
                // and to a fixed frame where the tool does not move at all.
                let jac = self.arm.position_jacobian(&q);
                let h = 1e-6;
                let jdot = (self.arm.position_jacobian(&(q + df * h))
                    - self.arm.position_jacobian(&(q - df * h)))
                    / (2.0 * h);
                let (d1, d2) = (jac * df, jac * ddf + jdot * df);
                let frame = NaturalFrame::from_derivatives(&d1, &d2, 1e-9, &Vector3::z())
                    .or_else(|| NaturalFrame::from_derivatives(&d1, &d2, 1e-9, &Vector3::x()))
                    .or_else(|| NaturalFrame::from_derivatives(&d2, &Vector3::zeros(), 1e-9, &Vector3::z()))
                    .or_else(|| NaturalFrame::from_derivatives(&d2, &Vector3::zeros(), 1e-9, &Vector3::x()))
                    .unwrap_or(NaturalFrame {
                        tangent: Vector3::x(),
                        normal: Vector3::y(),
                        binormal: Vector3::z(),
                        curvature: 0.0,
                    });
                Ok(JointSample {
                    s,
                    q,
                    df,
                    ddf,
                    point: PathPoint { p: self.arm.tool_position(&q), d1, d2, frame },
                })
            }
        }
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

    /// The tool's orientation error at joint angles `q` (rad), where the path fixes the
    /// orientation: the angle of the rotation from the tool frame to the orientation the path
    /// asks at its point nearest to the tool, or for a pitch law the error of the pitch.
    /// `None` where the orientation is free.
    pub fn orientation_error(&self, q: &SVector<f64, N>) -> Option<f64> {
        let PathSource::Cartesian { path, orientation, .. } = &self.source else {
            return None;
        };
        let tool = self.arm.tool_frame(q)?;
        match orientation.at(path.closest(&tool.position).1) {
            crate::ik::Orientation::Free => None,
            crate::ik::Orientation::Pose { rotation, .. } => {
                Some(crate::ik::rotation_vector(&(rotation * tool.rotation.transpose())).norm())
            }
            crate::ik::Orientation::Pitch { axis, sine } => {
                Some((tool.rotation[(2, axis)].clamp(-1.0, 1.0).asin() - sine.asin()).abs())
            }
        }
    }

    /// The Cartesian curve for measuring deviations: exact for Cartesian paths, a polyline of
    /// `points` samples of FK(f(s)) for joint paths.
    pub fn curve(&self, points: usize) -> Result<Curve, Error> {
        match &self.source {
            PathSource::Cartesian { path, .. } => Ok(Curve::Exact(path.clone())),
            PathSource::Joint(c) => {
                let pts = (0..=points)
                    .map(|k| self.arm.tool_position(&c.at(c.length() * k as f64 / points as f64).0))
                    .collect();
                Ok(Curve::Polyline(pts))
            }
        }
    }
}

/// The desired Cartesian curve of a run.
#[derive(Clone, Debug)]
pub enum Curve {
    /// Lines and arcs, evaluated exactly.
    Exact(CartesianPath),
    /// A dense polyline of FK(f(s)).
    Polyline(Vec<Vector3<f64>>),
}

impl Curve {
    /// Distance from `x` to the curve.
    pub fn distance(&self, x: &Vector3<f64>) -> f64 {
        match self {
            Curve::Exact(p) => p.distance(x),
            Curve::Polyline(pts) => pts
                .windows(2)
                .map(|w| {
                    let ab = w[1] - w[0];
                    let t = ((x - w[0]).dot(&ab) / ab.norm_squared().max(1e-18)).clamp(0.0, 1.0);
                    (x - (w[0] + ab * t)).norm()
                })
                .fold(f64::INFINITY, f64::min),
        }
    }

    /// `n + 1` points along the curve, for plots.
    pub fn points(&self, n: usize) -> Vec<Vector3<f64>> {
        match self {
            Curve::Exact(p) => (0..=n).map(|k| p.at(p.length() * k as f64 / n as f64).p).collect(),
            Curve::Polyline(pts) => pts.clone(),
        }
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
