//! URDF import: the revolute serial chain from the root (or a named base link) to a named tool
//! link, as a [`SerialChain`] of the core.
//!
//! - Fixed joints, and joints the caller locks at a value (fingers, grippers), are folded into
//!   the next joint's origin (or into the tool frame after the last joint).
//! - Every link rigidly attached to a moving link — along the chain or hanging off it through
//!   fixed or locked joints — has its inertia merged into that link's body; links fixed to the
//!   root do not move and are dropped.
//! - The joints' position, velocity and effort limits come along for planning and the actuator
//!   model.
//!
//! Refused, with the joint or link named: a prismatic (or planar, floating) joint on the chain
//! that is not locked, a continuous joint without limits, a link below a moving joint that is
//! not on the chain (a branch the model cannot carry), a tool that is not below the base, or a
//! joint count other than N.

use crate::Error;
use nalgebra::{Matrix3, Rotation3, SVector, Unit, Vector3};
use ptvc_core::frame::NaturalFrame;
use ptvc_core::robot::Robot;
use ptvc_core::robot::{ChainJoint, SerialChain};
use ptvc_core::table::{table_bytes, write_table, Row};
use ptvc_core::Real;
use std::collections::HashMap;
use std::path::Path;
use urdf_rs::{Joint, JointType};

/// A rigid transform: orientation and origin of a frame in its parent.
#[derive(Clone, Copy, Debug)]
struct Pose {
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
}

impl Pose {
    fn identity() -> Self {
        Pose { rotation: Matrix3::identity(), translation: Vector3::zeros() }
    }
    fn of(p: &urdf_rs::Pose) -> Self {
        let [roll, pitch, yaw] = *p.rpy;
        Pose {
            // URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
            rotation: *Rotation3::from_euler_angles(roll, pitch, yaw).matrix(),
            translation: Vector3::from(*p.xyz),
        }
    }
    /// self ∘ child: the child's pose, given in this frame, in this frame's parent.
    fn then(&self, child: &Pose) -> Pose {
        Pose {
            rotation: self.rotation * child.rotation,
            translation: self.translation + self.rotation * child.translation,
        }
    }
}

/// An arm read from a URDF.
#[derive(Clone, Debug)]
pub struct UrdfArm<const N: usize> {
    /// The dynamics and kinematics model.
    pub chain: SerialChain<f64, N>,
    /// The moving joints' names, root first.
    pub joint_names: Vec<String>,
    /// Position limits (rad).
    pub lower: SVector<f64, N>,
    /// Position limits (rad).
    pub upper: SVector<f64, N>,
    /// Speed limits (rad/s).
    pub velocity: SVector<f64, N>,
    /// Effort limits (N m).
    pub effort: SVector<f64, N>,
}

/// An arm read from a URDF before its joint count is fixed at compile time: what a scenario
/// loads to learn N, then turns into a [`UrdfArm`] with [`ChainDescription::arm`].
#[derive(Clone, Debug, PartialEq)]
pub struct ChainDescription {
    /// The moving joints, root first.
    pub joints: Vec<ChainJoint<f64>>,
    /// The moving joints' names, root first.
    pub joint_names: Vec<String>,
    /// Per joint: position limits lower, upper (rad), speed limit (rad/s), effort (N m).
    pub limits: Vec<[f64; 4]>,
    /// Orientation of the tool frame in the last link's frame.
    pub tool_rotation: Matrix3<f64>,
    /// Origin of the tool frame in the last link's frame (m).
    pub tool_translation: Vector3<f64>,
}

impl ChainDescription {
    /// Moving joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// No moving joint.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The arm with N joints, gravity (0, 0, −`gravity`) along the base's z; an error if the
    /// chain has another joint count.
    pub fn arm<const N: usize>(&self, gravity: f64) -> Result<UrdfArm<N>, String> {
        if self.joints.len() != N {
            return Err(format!("the chain has {} moving joints, not {N}", self.joints.len()));
        }
        let limit = |k: usize| SVector::<f64, N>::from_fn(|i, _| self.limits[i][k]);
        Ok(UrdfArm {
            chain: SerialChain::new(
                std::array::from_fn(|i| self.joints[i]),
                self.tool_rotation,
                self.tool_translation,
                Vector3::new(0.0, 0.0, -gravity),
            )
            .map_err(|e| e.to_string())?,
            joint_names: self.joint_names.clone(),
            lower: limit(0),
            upper: limit(1),
            velocity: limit(2),
            effort: limit(3),
        })
    }
}

/// Reads the chain from `base` (the URDF's root if `None`) to the link `tool`, with the joints
/// in `locked` held at their values (rad or m).
pub fn load<const N: usize>(
    path: &Path,
    base: Option<&str>,
    tool: &str,
    locked: &[(&str, f64)],
) -> Result<UrdfArm<N>, Error> {
    let name = path.display().to_string();
    describe(path, base, tool, locked)?.arm(9.81).map_err(|e| Error::Input(format!("{name}: {e}")))
}

/// As [`load`], for any joint count.
pub fn describe(
    path: &Path,
    base: Option<&str>,
    tool: &str,
    locked: &[(&str, f64)],
) -> Result<ChainDescription, Error> {
    let name = path.display().to_string();
    let robot = urdf_rs::read_file(path).map_err(|e| Error::Input(format!("{name}: {e}")))?;
    describe_robot(&robot, base, tool, locked).map_err(|e| Error::Input(format!("{name}: {e}")))
}

/// As [`describe`], from the URDF's text; `origin` names it in errors.
pub fn describe_text(
    text: &str,
    origin: &str,
    base: Option<&str>,
    tool: &str,
    locked: &[(&str, f64)],
) -> Result<ChainDescription, Error> {
    let robot = urdf_rs::read_from_string(text).map_err(|e| Error::Input(format!("{origin}: {e}")))?;
    describe_robot(&robot, base, tool, locked).map_err(|e| Error::Input(format!("{origin}: {e}")))
}

/// As [`load`], from a parsed URDF.
pub fn from_robot<const N: usize>(
    robot: &urdf_rs::Robot,
    base: Option<&str>,
    tool: &str,
    locked: &[(&str, f64)],
) -> Result<UrdfArm<N>, String> {
    describe_robot(robot, base, tool, locked)?.arm(9.81)
}

/// As [`describe`], from a parsed URDF.
pub fn describe_robot(
    robot: &urdf_rs::Robot,
    base: Option<&str>,
    tool: &str,
    locked: &[(&str, f64)],
) -> Result<ChainDescription, String> {
    let parent_joint: HashMap<&str, &Joint> =
        robot.joints.iter().map(|j| (j.child.link.as_str(), j)).collect();
    let links: HashMap<&str, &urdf_rs::Link> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
    let locked: HashMap<&str, f64> = locked.iter().copied().collect();
    for name in locked.keys() {
        if !robot.joints.iter().any(|j| j.name == *name) {
            return Err(format!("no joint '{name}' to lock"));
        }
    }
    let base = match base {
        Some(b) => b.to_string(),
        None => {
            let roots: Vec<&str> = robot
                .links
                .iter()
                .map(|l| l.name.as_str())
                .filter(|l| !parent_joint.contains_key(l))
                .collect();
            match roots.as_slice() {
                [root] => root.to_string(),
                _ => {
                    return Err(format!("the URDF has {} root links ({roots:?}); name the base", roots.len()))
                }
            }
        }
    };
    if !links.contains_key(tool) {
        return Err(format!("no link '{tool}'"));
    }
    // The joints from the base down to the tool.
    let mut path: Vec<&Joint> = Vec::new();
    let mut link = tool;
    while link != base {
        let Some(j) = parent_joint.get(link) else {
            return Err(format!("the tool link '{tool}' is not below the base '{base}'"));
        };
        path.push(j);
        link = j.parent.link.as_str();
    }
    path.reverse();
    let moves =
        |j: &Joint| !matches!(j.joint_type, JointType::Fixed) && !locked.contains_key(j.name.as_str());

    // The chain's joints, their frames with the fixed and locked joints before them folded in.
    let mut joints: Vec<(Pose, Vector3<f64>, &Joint)> = Vec::new();
    let mut pending = Pose::identity();
    for j in &path {
        let origin = pending.then(&Pose::of(&j.origin));
        if !moves(j) {
            pending = origin.then(&locked_motion(j, locked.get(j.name.as_str()).copied().unwrap_or(0.0))?);
            continue;
        }
        match j.joint_type {
            JointType::Revolute => {}
            JointType::Continuous if j.limit.upper > j.limit.lower => {}
            JointType::Continuous => {
                return Err(format!("joint '{}' is continuous without position limits", j.name))
            }
            ref other => {
                return Err(format!(
                    "joint '{}' is {other:?}: the chain model has revolute joints only (lock it)",
                    j.name
                ))
            }
        }
        joints.push((origin, axis_of(j)?, j));
        pending = Pose::identity();
    }
    if joints.is_empty() || joints.len() > 7 {
        return Err(format!(
            "the chain from '{base}' to '{tool}' has {} moving joints; the model takes 1 to 7",
            joints.len()
        ));
    }
    let n = joints.len();
    let tool_pose = pending;

    // Every link's body: its owner (the moving joint it rides on) and its pose in the owner's
    // link frame; merged as mass, first moment and inertia about the owner frame's origin.
    let chain_index: HashMap<&str, usize> =
        joints.iter().enumerate().map(|(i, (_, _, j))| (j.name.as_str(), i)).collect();
    let mut mass = vec![0.0f64; n];
    let mut moment = vec![Vector3::zeros(); n];
    let mut about_origin = vec![Matrix3::zeros(); n];
    for l in &robot.links {
        let Some((owner, pose)) = owner_of(l.name.as_str(), &parent_joint, &chain_index, &locked, &base)?
        else {
            continue; // Fixed to the base.
        };
        let inertial = &l.inertial;
        let m = inertial.mass.value;
        if !(m.is_finite() && m >= 0.0) {
            return Err(format!("link '{}' has mass {m}", l.name));
        }
        if m == 0.0 {
            continue;
        }
        let frame = pose.then(&Pose::of(&inertial.origin));
        let i = &inertial.inertia;
        let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        let c = frame.translation;
        let about_c = frame.rotation * local * frame.rotation.transpose();
        mass[owner] += m;
        moment[owner] += c * m;
        about_origin[owner] += about_c + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    }

    let chain_joints: Vec<ChainJoint<f64>> = (0..n)
        .map(|i| {
            let (origin, axis, _) = &joints[i];
            let m = mass[i];
            let com = if m > 0.0 { moment[i] / m } else { Vector3::zeros() };
            let inertia =
                about_origin[i] - (Matrix3::identity() * com.norm_squared() - com * com.transpose()) * m;
            ChainJoint {
                rotation: origin.rotation,
                translation: origin.translation,
                axis: *axis,
                mass: m,
                com,
                inertia,
            }
        })
        .collect();
    Ok(ChainDescription {
        joints: chain_joints,
        joint_names: joints.iter().map(|(_, _, j)| j.name.clone()).collect(),
        limits: joints
            .iter()
            .map(|(_, _, j)| [j.limit.lower, j.limit.upper, j.limit.velocity, j.limit.effort])
            .collect(),
        tool_rotation: tool_pose.rotation,
        tool_translation: tool_pose.translation,
    })
}

/// A test and benchmark table for any chain: q(s) = q0 + s d with the unit joint-space
/// direction d ∝ (1, −½, 1, −½, …) (every joint moves), s ∈ [0, 0.6] rad over 201 rows, a
/// trapezoidal ṡ(s) (0.5 rad/s², 0.4 rad/s), the tool curve's points and natural frames from
/// FK (a Cartesian table: the tick does FK, the Jacobian and (41)/(42)). Not a plan: no
/// dynamics, no limits.
pub fn straight_move_table<T: Real, const N: usize>(
    robot: &SerialChain<f64, N>,
    q0: &SVector<f64, N>,
) -> Vec<u8> {
    let d = &SVector::<f64, N>::from_fn(|i, _| if i % 2 == 0 { 1.0 } else { -0.5 }).normalize();
    const ROWS: usize = 201;
    let length = 0.6;
    let (a, vmax) = (0.5f64, 0.4f64);
    let b_at = |s: f64| (2.0 * a * s).min(vmax * vmax).min(2.0 * a * (length - s)).max(0.0);
    let tool = |s: f64| robot.tool_position(&(q0 + d * s));
    let h = 1e-4;
    let rows: Vec<Row<T, N>> = (0..ROWS)
        .map(|k| {
            let s = length * k as f64 / (ROWS - 1) as f64;
            let (lo, hi) = ((s - h).max(0.0), (s + h).min(length));
            let d1 = (tool(hi) - tool(lo)) / (hi - lo);
            let mid = 0.5 * (lo + hi);
            let d2 = (tool(hi) - tool(mid) * 2.0 + tool(lo)) / ((hi - mid) * (mid - lo));
            let frame = NaturalFrame::from_derivatives(&d1, &d2, 1e-6, &Vector3::z()).unwrap();
            let b = b_at(s);
            // s̈ on the interval to the next row: (b_{k+1} − b_k) / (2 Δs), 0 on the last.
            let step = length / (ROWS - 1) as f64;
            let accel = if k + 1 < ROWS { (b_at(s + step) - b) / (2.0 * step) } else { 0.0 };
            let c = |x: f64| T::of(x);
            Row {
                s: c(s),
                b: c(b),
                a: c(accel),
                f: (q0 + d * s).map(c),
                df: d.map(c),
                ddf: SVector::zeros(),
                p: tool(s).map(c),
                frame: NaturalFrame {
                    tangent: frame.tangent.map(c),
                    normal: frame.normal.map(c),
                    binormal: frame.binormal.map(c),
                    curvature: c(frame.curvature),
                },
            }
        })
        .collect();
    let model: SerialChain<T, N> = robot.cast();
    let mut bytes = vec![0u8; table_bytes(ROWS, N, T::BYTES)];
    write_table(&mut bytes, model.fingerprint(), &rows).unwrap();
    bytes
}

fn axis_of(j: &Joint) -> Result<Vector3<f64>, String> {
    Unit::try_new(Vector3::from(*j.axis.xyz), 1e-12)
        .map(|u| u.into_inner())
        .ok_or_else(|| format!("joint '{}' has a zero axis", j.name))
}

/// The motion of a fixed joint (none) or of a locked one held at `value`.
fn locked_motion(j: &Joint, value: f64) -> Result<Pose, String> {
    Ok(match j.joint_type {
        JointType::Fixed => Pose::identity(),
        JointType::Revolute | JointType::Continuous => Pose {
            rotation: *Rotation3::from_axis_angle(&Unit::new_normalize(axis_of(j)?), value).matrix(),
            translation: Vector3::zeros(),
        },
        JointType::Prismatic => Pose { rotation: Matrix3::identity(), translation: axis_of(j)? * value },
        ref other => return Err(format!("joint '{}' is {other:?}; it cannot be locked", j.name)),
    })
}

/// The chain joint a link rides on, and the link's pose in that joint's link frame; `None`
/// for a link fixed to the base. A link below a moving joint that is not on the chain is an
/// error (a branch).
fn owner_of(
    link: &str,
    parent_joint: &HashMap<&str, &Joint>,
    chain_index: &HashMap<&str, usize>,
    locked: &HashMap<&str, f64>,
    base: &str,
) -> Result<Option<(usize, Pose)>, String> {
    let mut pose = Pose::identity();
    let mut at = link;
    // The first moving joint off the chain met on the way up, if any.
    let mut branch: Option<&str> = None;
    loop {
        let Some(j) = parent_joint.get(at).filter(|_| at != base) else {
            // The base, another root, or above the base: not carried by the chain.
            return Ok(None);
        };
        if let Some(&i) = chain_index.get(j.name.as_str()) {
            return match branch {
                None => Ok(Some((i, pose))),
                Some(joint) => Err(format!(
                    "link '{link}' hangs off the chain through the moving joint '{joint}': lock it or choose another tool"
                )),
            };
        }
        let motion = match (&j.joint_type, locked.get(j.name.as_str())) {
            (JointType::Fixed, _) => Pose::identity(),
            (_, Some(&value)) => locked_motion(j, value)?,
            _ => {
                branch.get_or_insert(j.name.as_str());
                Pose::identity()
            }
        };
        pose = Pose::of(&j.origin).then(&motion).then(&pose);
        at = j.parent.link.as_str();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A two-link arm on a base link, then a tool; `extra` goes inside <robot>.
    fn urdf(second: &str, extra: &str) -> urdf_rs::Robot {
        let inertial = r#"<inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/>
            <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial>"#;
        let text = format!(
            r#"<robot name="two">
              <link name="base"/>
              <link name="l1">{inertial}</link>
              <link name="l2">{inertial}</link>
              <link name="tool"/>
              <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
                <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
                <limit lower="-3" upper="3" effort="40" velocity="2"/></joint>
              <joint name="j2" type="{second}"><parent link="l1"/><child link="l2"/>
                <origin xyz="1 0 0" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
                <limit lower="-2" upper="2" effort="30" velocity="3"/></joint>
              <joint name="tool_joint" type="fixed"><parent link="l2"/><child link="tool"/>
                <origin xyz="0.8 0 0" rpy="0 0 0"/></joint>
              {extra}
            </robot>"#
        );
        urdf_rs::read_from_string(&text).unwrap()
    }

    #[test]
    fn reads_the_chain_its_limits_and_folds_fixed_joints() {
        let arm = from_robot::<2>(&urdf("revolute", ""), None, "tool", &[]).unwrap();
        assert_eq!(arm.joint_names, ["j1", "j2"]);
        assert_eq!((arm.lower[1], arm.upper[1], arm.velocity[1], arm.effort[0]), (-2.0, 2.0, 3.0, 40.0));
        assert_eq!(*arm.chain.tool_translation(), Vector3::new(0.8, 0.0, 0.0));
        // At q = 0 the tool is 0.5 up, 1 + 0.8 along x.
        let (_, x) = arm.chain.tool_pose(&SVector::zeros());
        assert!((x - Vector3::new(1.8, 0.0, 0.5)).norm() < 1e-12);
    }

    #[test]
    fn a_link_fixed_to_a_moving_link_is_merged_into_it() {
        let extra = r#"<link name="weight"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="2.0"/>
            <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
            <joint name="w" type="fixed"><parent link="l2"/><child link="weight"/><origin xyz="0.4 0 0" rpy="0 0 0"/></joint>"#;
        let arm = from_robot::<2>(&urdf("revolute", extra), None, "tool", &[]).unwrap();
        let body = &arm.chain.joints()[1];
        assert!((body.mass - 3.0).abs() < 1e-12);
        // (1 kg at 0.1 + 2 kg at 0.4) / 3 kg.
        assert!((body.com - Vector3::new(0.3, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn refuses_what_the_model_cannot_carry() {
        let err = |r: Result<UrdfArm<2>, String>| r.unwrap_err();
        assert!(err(from_robot(&urdf("prismatic", ""), None, "tool", &[])).contains("'j2' is Prismatic"));
        assert!(err(from_robot(&urdf("continuous", "").clone_without_limits(), None, "tool", &[]))
            .contains("continuous without position limits"));
        assert!(err(from_robot(&urdf("revolute", ""), None, "nowhere", &[])).contains("no link 'nowhere'"));
        assert!(err(from_robot(&urdf("revolute", ""), Some("l2"), "l1", &[])).contains("not below the base"));
        assert!(from_robot::<3>(&urdf("revolute", ""), None, "tool", &[])
            .unwrap_err()
            .contains("has 2 moving joints, not 3"));
        let branch = r#"<link name="finger"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.1"/>
            <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
            <joint name="f" type="revolute"><parent link="l2"/><child link="finger"/><origin xyz="0 0 0" rpy="0 0 0"/>
            <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#;
        assert!(err(from_robot(&urdf("revolute", branch), None, "tool", &[])).contains("hangs off the chain"));
        // Locked, the branch is a rigid part of link 2.
        let locked = from_robot::<2>(&urdf("revolute", branch), None, "tool", &[("f", 0.3)]).unwrap();
        assert!((locked.chain.joints()[1].mass - 1.1).abs() < 1e-12);
        let negative = r#"<link name="bad"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="-1.0"/>
            <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
            <joint name="b" type="fixed"><parent link="l2"/><child link="bad"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>"#;
        assert!(err(from_robot(&urdf("revolute", negative), None, "tool", &[]))
            .contains("link 'bad' has mass -1"));
        // A prismatic joint locked is folded too: the chain has one joint left.
        let one = from_robot::<1>(&urdf("prismatic", ""), None, "tool", &[("j2", 0.2)]).unwrap();
        assert_eq!(one.joint_names, ["j1"]);
    }

    trait WithoutLimits {
        fn clone_without_limits(&self) -> Self;
    }
    impl WithoutLimits for urdf_rs::Robot {
        fn clone_without_limits(&self) -> Self {
            let mut r = self.clone();
            for j in &mut r.joints {
                if j.joint_type == JointType::Continuous {
                    j.limit = urdf_rs::JointLimit::default();
                }
            }
            r
        }
    }
}
