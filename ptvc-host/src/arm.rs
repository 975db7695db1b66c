//! The host's view of a robot: the core model (f64) plus closed-form inverse kinematics, the
//! f32 copy the firmware runs, and the building of models from a scenario.

use crate::scenario::{Elbow, IkConfig, LinkSpec, RobotKind, RobotSpec, Shoulder};
use crate::Error;
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};

/// Runs `$body` with `$arm` bound to the nominal robot of a scenario, whatever its kind and
/// joint count: the one dispatcher over robot kinds (`with_arm!(scenario, arm => …)`). The
/// body's value is the macro's; `?` in it returns from the enclosing function.
#[macro_export]
macro_rules! with_arm {
    ($scenario:expr, $arm:ident => $body:expr) => {
        match $scenario.robot.kind {
            $crate::scenario::RobotKind::Planar2 => {
                let $arm = $crate::arm::planar2(&$scenario.robot)?;
                $body
            }
            $crate::scenario::RobotKind::Anthropomorphic3 => {
                let $arm = $crate::arm::anthropomorphic3(&$scenario.robot)?;
                $body
            }
        }
    };
}

/// A robot the host can plan for.
pub trait Arm<const N: usize>: Robot<f64, N> + Copy + Send + Sync + 'static {
    /// The kind's name, as scenarios and the firmware's features spell it.
    const NAME: &'static str;
    /// The same model in f32, as the firmware runs it.
    type F32: Robot<f32, N> + Copy;
    /// The f32 copy.
    fn to_f32(&self) -> Self::F32;
    /// Closed-form inverse kinematics of the tool point; `None` out of reach.
    fn inverse_kinematics(&self, p: &Vector3<f64>, config: &IkConfig) -> Option<SVector<f64, N>>;
    /// The model with other link masses (the "true" robot).
    fn with_masses(&self, masses: &[f64]) -> Self;
    /// The model of a scenario's robot section.
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error>;
    /// Link masses.
    fn masses(&self) -> Vec<f64>;
}

/// Angles of a two-link planar chain (lengths a, b) reaching (x, y): (θ1, θ2), θ2 with the
/// elbow's sign.
fn two_link(x: f64, y: f64, a: f64, b: f64, elbow: Elbow) -> Option<(f64, f64)> {
    let c2 = (x * x + y * y - a * a - b * b) / (2.0 * a * b);
    if !(-1.0 - 1e-12..=1.0 + 1e-12).contains(&c2) {
        return None;
    }
    let c2 = c2.clamp(-1.0, 1.0);
    let s2 = (1.0 - c2 * c2).sqrt() * if elbow == Elbow::Positive { 1.0 } else { -1.0 };
    let t2 = s2.atan2(c2);
    let t1 = y.atan2(x) - (b * s2).atan2(a + b * c2);
    Some((t1, t2))
}

impl Arm<2> for Planar2<f64> {
    const NAME: &'static str = "planar2";
    type F32 = Planar2<f32>;
    fn to_f32(&self) -> Planar2<f32> {
        self.cast()
    }
    fn inverse_kinematics(&self, p: &Vector3<f64>, config: &IkConfig) -> Option<SVector<f64, 2>> {
        if p.z.abs() > 1e-9 {
            return None;
        }
        two_link(p.x, p.y, self.l1, self.l2, config.elbow).map(|(a, b)| Vector2::new(a, b))
    }
    fn with_masses(&self, m: &[f64]) -> Self {
        Planar2 { m1: m[0], m2: m[1], ..*self }
    }
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error> {
        planar2(spec)
    }
    fn masses(&self) -> Vec<f64> {
        vec![self.m1, self.m2]
    }
}

impl Arm<3> for Anthropomorphic3<f64> {
    const NAME: &'static str = "anthropomorphic3";
    type F32 = Anthropomorphic3<f32>;
    fn to_f32(&self) -> Anthropomorphic3<f32> {
        self.cast()
    }
    fn inverse_kinematics(&self, p: &Vector3<f64>, config: &IkConfig) -> Option<SVector<f64, 3>> {
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        if rho < 1e-9 {
            return None; // on the shoulder axis: q1 undefined
        }
        let (q1, rho) = match config.shoulder {
            Shoulder::Front => (p.y.atan2(p.x), rho),
            Shoulder::Back => ((-p.y).atan2(-p.x), -rho),
        };
        two_link(rho, p.z, self.a2, self.a3, config.elbow).map(|(q2, q3)| Vector3::new(q1, q2, q3))
    }
    fn with_masses(&self, m: &[f64]) -> Self {
        Anthropomorphic3 { m2: m[1], m3: m[2], ..*self }
    }
    fn from_spec(spec: &RobotSpec) -> Result<Self, Error> {
        anthropomorphic3(spec)
    }
    fn masses(&self) -> Vec<f64> {
        vec![0.0, self.m2, self.m3]
    }
}

/// Builds the planar model from a scenario's robot section.
pub fn planar2(spec: &RobotSpec) -> Result<Planar2<f64>, Error> {
    if spec.kind != RobotKind::Planar2 || spec.links.len() != 2 {
        return Err(Error::Input("robot is not a planar2 with 2 links".into()));
    }
    let (a, b) = (&spec.links[0], &spec.links[1]);
    Ok(Planar2 {
        l1: a.length,
        l2: b.length,
        m1: a.mass,
        m2: b.mass,
        c1: a.com,
        c2: b.com,
        i1: inertia1(a),
        i2: inertia1(b),
        g: spec.gravity,
    })
}

fn inertia1(l: &LinkSpec) -> f64 {
    l.inertia.first().copied().unwrap_or(0.0)
}

fn inertia3(l: &LinkSpec) -> [f64; 3] {
    [0, 1, 2].map(|i| l.inertia.get(i).copied().unwrap_or(0.0))
}

/// Builds the anthropomorphic model from a scenario's robot section.
pub fn anthropomorphic3(spec: &RobotSpec) -> Result<Anthropomorphic3<f64>, Error> {
    if spec.kind != RobotKind::Anthropomorphic3 || spec.links.len() != 3 {
        return Err(Error::Input("robot is not an anthropomorphic3 with 3 links".into()));
    }
    let (l1, l2, l3) = (&spec.links[0], &spec.links[1], &spec.links[2]);
    Ok(Anthropomorphic3 {
        a2: l2.length,
        a3: l3.length,
        m2: l2.mass,
        m3: l3.mass,
        c2: l2.com,
        c3: l3.com,
        inertia1: inertia3(l1),
        inertia2: inertia3(l2),
        inertia3: inertia3(l3),
        g: spec.gravity,
    })
}

/// Smallest singular value of J(q) (m): how far the arm is from a singularity.
pub fn jacobian_conditioning<R: Robot<f64, N>, const N: usize>(robot: &R, q: &SVector<f64, N>) -> f64 {
    let j: SMatrix<f64, 3, N> = robot.position_jacobian(q);
    let jd = nalgebra::DMatrix::from_column_slice(3, N, j.as_slice());
    jd.singular_values().iter().copied().take(N.min(3)).fold(f64::INFINITY, f64::min)
}

/// Differential inverse kinematics along a path: f′ = J⁺ p′ and f″ = J⁺(p″ − J̇ f′), with
/// J⁺ = (JᵀJ)⁻¹Jᵀ and J̇ f′ = (d/ds J) f′ by a central difference along f′.
pub fn joint_derivatives<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    q: &SVector<f64, N>,
    d1: &Vector3<f64>,
    d2: &Vector3<f64>,
) -> Option<(SVector<f64, N>, SVector<f64, N>)> {
    let j = robot.position_jacobian(q);
    let jtj = nalgebra::DMatrix::from_column_slice(N, N, (j.transpose() * j).as_slice());
    let inv = jtj.try_inverse()?;
    let pinv = |v: &Vector3<f64>| -> SVector<f64, N> {
        let r = j.transpose() * v;
        let rd = nalgebra::DVector::from_column_slice(r.as_slice());
        SVector::<f64, N>::from_column_slice((&inv * rd).as_slice())
    };
    let df = pinv(d1);
    let h = 1e-6;
    let jdot = (robot.position_jacobian(&(q + df * h)) - robot.position_jacobian(&(q - df * h))) / (2.0 * h);
    let ddf = pinv(&(d2 - jdot * df));
    Some((df, ddf))
}
