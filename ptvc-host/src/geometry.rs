//! Cartesian paths: lines and circular arcs in 3D, joined end to end, parametrised by arc
//! length s, with their natural coordinates (paper Section 3) in closed form per segment.

use crate::scenario::{PathSpec, SegmentSpec};
use crate::Error;
use nalgebra::Vector3;
use ptvc_core::frame::NaturalFrame;

/// Largest position gap (m) and tangent jump (rad) accepted at a junction.
pub const JUNCTION_GAP: f64 = 1e-9;
/// Largest tangent jump accepted at a junction (rad).
pub const JUNCTION_ANGLE: f64 = 1e-6;

/// One segment of the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Segment {
    /// p(s) = start + s·direction, s ∈ [0, length].
    Line {
        /// Start point.
        start: Vector3<f64>,
        /// Unit direction.
        direction: Vector3<f64>,
        /// Length (m).
        length: f64,
        /// Normal chosen ⟂ direction (the binormal is direction × normal).
        normal: Vector3<f64>,
    },
    /// p(φ) = center + R(cos φ u + sin φ w), φ = s/R ∈ [0, sweep], w = axis × u.
    Arc {
        /// Center.
        center: Vector3<f64>,
        /// Unit vector from the center to the start.
        u: Vector3<f64>,
        /// axis × u.
        w: Vector3<f64>,
        /// Unit rotation axis = binormal.
        axis: Vector3<f64>,
        /// Radius (m).
        radius: f64,
        /// Swept angle (rad, > 0).
        sweep: f64,
    },
}

/// A point of the path: position, its s-derivatives and the natural frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    /// p(s).
    pub p: Vector3<f64>,
    /// p′(s) = π.
    pub d1: Vector3<f64>,
    /// p″(s) = κ n.
    pub d2: Vector3<f64>,
    /// (π, n, b, κ).
    pub frame: NaturalFrame<f64>,
}

impl Segment {
    /// Arc length (m).
    pub fn length(&self) -> f64 {
        match *self {
            Segment::Line { length, .. } => length,
            Segment::Arc { radius, sweep, .. } => radius * sweep,
        }
    }

    /// The point at arc length `s` from the segment's start.
    pub fn at(&self, s: f64) -> PathPoint {
        match *self {
            Segment::Line { start, direction, normal, .. } => PathPoint {
                p: start + direction * s,
                d1: direction,
                d2: Vector3::zeros(),
                frame: NaturalFrame {
                    tangent: direction,
                    normal,
                    binormal: direction.cross(&normal),
                    curvature: 0.0,
                },
            },
            Segment::Arc { center, u, w, axis, radius, .. } => {
                let (sn, cs) = (s / radius).sin_cos();
                let radial = u * cs + w * sn;
                let tangent = w * cs - u * sn;
                PathPoint {
                    p: center + radial * radius,
                    d1: tangent,
                    d2: -radial / radius,
                    frame: NaturalFrame { tangent, normal: -radial, binormal: axis, curvature: 1.0 / radius },
                }
            }
        }
    }
}

/// A path: segments joined end to end, position and tangent continuous.
#[derive(Clone, Debug, PartialEq)]
pub struct CartesianPath {
    segments: Vec<Segment>,
    /// s at the start of each segment, and the total length last.
    starts: Vec<f64>,
}

fn vec3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// A unit normal ⟂ `t` for straight pieces: in the plane z = const when possible (so that
/// planar paths get b = z), else along x.
fn line_normal(t: &Vector3<f64>) -> Vector3<f64> {
    Vector3::z().cross(t).try_normalize(1e-9).unwrap_or_else(|| t.cross(&Vector3::x()).normalize().cross(t))
}

impl CartesianPath {
    /// Builds the path of a scenario, refusing gaps and corners with the junction and angle.
    pub fn from_spec(spec: &PathSpec) -> Result<Self, Error> {
        let start = spec.start.ok_or_else(|| Error::Input("a Cartesian path needs path.start".into()))?;
        if spec.segments.is_empty() {
            return Err(Error::Input("path.segments is empty".into()));
        }
        let mut p = vec3(start);

        let mut tangent: Option<Vector3<f64>> = match spec.start_tangent {
            Some(t) => Some(
                vec3(t)
                    .try_normalize(1e-12)
                    .ok_or_else(|| Error::Input("path.start_tangent is zero".into()))?,
            ),
            None => None,
        };
        let mut segments = Vec::new();
        for (i, seg) in spec.segments.iter().enumerate() {
            let at = |msg: String| Error::Input(format!("path.segments[{i}]: {msg}"));
            let from = match seg {
                SegmentSpec::Line { from, .. } | SegmentSpec::Arc { from, .. } => *from,
            };
            if let Some(f) = from {
                let gap = (vec3(f) - p).norm();
                if gap > JUNCTION_GAP {
                    return Err(at(format!(
                        "position gap of {gap:.3e} m to the end of the previous segment"
                    )));
                }
            }
            let s = match *seg {
                SegmentSpec::Line { to, length, .. } => {
                    let (direction, length) = match (to, length) {
                        (Some(to), None) => {
                            let d = vec3(to) - p;
                            let l = d.norm();
                            (d.try_normalize(1e-12).ok_or_else(|| at("zero-length line".into()))?, l)
                        }
                        (None, Some(l)) => (
                            tangent.ok_or_else(|| {
                                at("a line given by length needs a tangent to continue".into())
                            })?,
                            l,
                        ),
                        _ => return Err(at("a line needs exactly one of `to` and `length`".into())),
                    };
                    if !(length > 0.0 && length.is_finite()) {
                        return Err(at("zero-length or non-finite line".into()));
                    }
                    Segment::Line { start: p, direction, length, normal: line_normal(&direction) }
                }
                SegmentSpec::Arc { center, radius, axis, sweep_deg, .. } => {
                    let axis =
                        vec3(axis).try_normalize(1e-12).ok_or_else(|| at("arc axis is zero".into()))?;
                    if !(sweep_deg > 0.0 && sweep_deg.is_finite()) {
                        return Err(at("sweep_deg must be > 0".into()));
                    }
                    let center = match (center, radius) {
                        (Some(c), None) => vec3(c),
                        (None, Some(r)) => {
                            let t = tangent
                                .ok_or_else(|| at("a tangential arc needs a tangent to continue".into()))?;
                            if !(r > 0.0 && r.is_finite()) {
                                return Err(at("radius must be > 0".into()));
                            }
                            if t.dot(&axis).abs() > 1e-9 {
                                return Err(at("arc axis is not perpendicular to the tangent".into()));
                            }
                            p + axis.cross(&t) * r
                        }
                        _ => return Err(at("an arc needs exactly one of `center` and `radius`".into())),
                    };
                    let offset = p - center;
                    if offset.dot(&axis).abs() > 1e-9 {
                        return Err(at(
                            "the start point is not in the arc's plane (⟂ axis through center)".into()
                        ));
                    }
                    let radius = offset.norm();
                    if radius < 1e-9 {
                        return Err(at("degenerate arc: the start point is its center".into()));
                    }
                    let u = offset / radius;
                    Segment::Arc { center, u, w: axis.cross(&u), axis, radius, sweep: sweep_deg.to_radians() }
                }
            };
            let start_tangent = s.at(0.0).d1;
            let mut s = s;
            if let Some(t) = tangent {
                let angle = t.dot(&start_tangent).clamp(-1.0, 1.0).acos();
                if angle > JUNCTION_ANGLE {
                    let junction = if i == 0 {
                        "the path start".to_string()
                    } else {
                        format!("junction {i} (after segment {})", i - 1)
                    };
                    let Some(radius) = spec.blend_radius.filter(|_| i > 0) else {
                        return Err(Error::Input(format!(
                            "path.segments[{i}]: corner at {junction}: the tangent turns by {:.3}°; the path must be tangent continuous (or set path.blend_radius to round line–line corners)",
                            angle.to_degrees()
                        )));
                    };
                    let (before, after) = blend_corner(segments.pop(), s, radius, angle).map_err(|m| {
                        Error::Input(format!(
                            "path.segments[{i}]: cannot round the corner at {junction}: {m}"
                        ))
                    })?;
                    segments.extend(before);
                    s = after;
                }
            }
            let end = s.at(s.length());

            p = end.p;
            tangent = Some(end.d1);
            segments.push(s);
        }
        let mut starts = Vec::with_capacity(segments.len() + 1);
        let mut acc = 0.0;
        for s in &segments {
            starts.push(acc);
            acc += s.length();
        }
        starts.push(acc);
        Ok(CartesianPath { segments, starts })
    }

    /// Total length s_f (m).
    pub fn length(&self) -> f64 {
        *self.starts.last().unwrap_or(&0.0)
    }

    /// s of every junction between segments.
    pub fn junctions(&self) -> &[f64] {
        &self.starts[1..self.starts.len() - 1]
    }

    /// The segments.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    fn segment_index(&self, s: f64) -> usize {
        // Segment k covers [starts[k], starts[k+1]); the end belongs to the last one.
        let k = self.starts.partition_point(|&x| x <= s);
        k.saturating_sub(1).min(self.segments.len() - 1)
    }

    /// The point at arc length s (clamped to [0, s_f]). At a junction, the segment that
    /// starts there.
    pub fn at(&self, s: f64) -> PathPoint {
        let s = s.clamp(0.0, self.length());
        let k = self.segment_index(s);
        self.segments[k].at(s - self.starts[k])
    }

    /// Distance from `x` to the nearest point of the curve (exact per segment).
    pub fn distance(&self, x: &Vector3<f64>) -> f64 {
        self.closest(x).0
    }

    /// The nearest point of the curve to `x`: its distance and its s.
    pub fn closest(&self, x: &Vector3<f64>) -> (f64, f64) {
        self.segments
            .iter()
            .zip(&self.starts)
            .map(|(seg, start)| {
                let (d, local) = segment_closest(seg, x);
                (d, start + local)
            })
            .fold((f64::INFINITY, 0.0), |best, c| if c.0 < best.0 { c } else { best })
    }
}

/// Distance from `x` to a segment and the arc length of its nearest point on it.
fn segment_closest(seg: &Segment, x: &Vector3<f64>) -> (f64, f64) {
    match *seg {
        Segment::Line { start, direction, length, .. } => {
            let t = (x - start).dot(&direction).clamp(0.0, length);
            ((x - (start + direction * t)).norm(), t)
        }
        Segment::Arc { center, u, w, axis, radius, sweep } => {
            let d = x - center;
            let height = d.dot(&axis);
            let inplane = d - axis * height;
            let phi = inplane.dot(&w).atan2(inplane.dot(&u));
            let phi = if phi < 0.0 { phi + std::f64::consts::TAU } else { phi };
            if phi <= sweep {
                let radial = inplane.norm() - radius;
                ((radial * radial + height * height).sqrt(), phi * radius)
            } else {
                // Nearest end point.
                let a = (x - seg.at(0.0).p).norm();
                let b = (x - seg.at(seg.length()).p).norm();
                if a <= b {
                    (a, 0.0)
                } else {
                    (b, seg.length())
                }
            }
        }
    }
}

/// Rounds the corner between a line ending at the corner and a line leaving it by an arc of
/// `radius` tangent to both (paper §8.1): both lines are shortened by R·tan(θ/2). Returns the
/// shortened first line with the arc, and the shortened second line.
fn blend_corner(
    previous: Option<Segment>,
    next: Segment,
    radius: f64,
    angle: f64,
) -> Result<(Vec<Segment>, Segment), String> {
    let (
        Some(Segment::Line { start, direction: d0, length: l0, normal: n0 }),
        Segment::Line { direction: d1, length: l1, .. },
    ) = (previous, next)
    else {
        return Err("blending rounds corners between two lines only".into());
    };
    if !(radius > 0.0 && radius.is_finite()) {
        return Err("path.blend_radius must be > 0".into());
    }
    if angle > std::f64::consts::PI - 1e-6 {
        return Err("the path reverses".into());
    }
    let cut = radius * (angle / 2.0).tan();
    if cut >= l0 || cut >= l1 {
        return Err(format!("a blend of radius {radius} m needs {cut:.4} m of both lines"));
    }
    let corner = start + d0 * l0;
    let axis = d0.cross(&d1).normalize();
    let arc_start = corner - d0 * cut;
    let center = arc_start + axis.cross(&d0) * radius;
    let u = (arc_start - center) / radius;
    let arc = Segment::Arc { center, u, w: axis.cross(&u), axis, radius, sweep: angle };
    let first = Segment::Line { start, direction: d0, length: l0 - cut, normal: n0 };
    let second =
        Segment::Line { start: corner + d1 * cut, direction: d1, length: l1 - cut, normal: line_normal(&d1) };
    Ok((vec![first, arc], second))
}
