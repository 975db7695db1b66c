//! Denavit–Hartenberg tables as serial chains: the same [`ChainDescription`] a URDF gives.
//!
//! - **Standard** DH (Denavit–Hartenberg; Siciliano et al. §2.8.2): link frame i follows frame
//!   i − 1 by Rot_z(θ_i + q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(α_i). The chain's joint i turns
//!   about its frame's z first, so Rot_z(θ_i) Trans_z(d_i) Trans_x(a_i) Rot_x(α_i) is the
//!   origin of joint i + 1 (of the tool frame after the last joint), and link i's inertia, given
//!   in DH frame i, moves into the chain's link frame by that transform.
//! - **Modified** DH (Craig): frame i follows frame i − 1 by Rot_x(α_{i−1}) Trans_x(a_{i−1})
//!   Rot_z(θ_i + q_i) Trans_z(d_i); a row holds α_{i−1}, a_{i−1}, θ_i, d_i. Trans_z(d_i)
//!   commutes with the joint's rotation, so joint i's origin is Rot_x(α) Trans_x(a) Trans_z(d)
//!   Rot_z(θ), and DH frame i is the chain's link frame i.
//!
//! The tool frame is given in the last DH frame.

use crate::scenario::{DhConvention, DhRow, ToolPose};
use crate::urdf::ChainDescription;
use nalgebra::{Matrix3, Rotation3, Vector3};
use ptvc_core::robot::ChainJoint;

fn rot_x(angle: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), angle).matrix()
}

fn rot_z(angle: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::z_axis(), angle).matrix()
}

/// The inertia tensor of a row (about the centre of mass, in the row's DH frame).
fn inertia(row: &DhRow) -> Matrix3<f64> {
    let [xx, yy, zz, xy, xz, yz] = row.inertia;
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

/// The chain of a DH table with a tool frame in the last DH frame.
pub fn chain(convention: DhConvention, rows: &[DhRow], tool: &ToolPose) -> Result<ChainDescription, String> {
    if rows.is_empty() || rows.len() > 7 {
        return Err(format!("robot.dh has {} rows; the model takes 1 to 7 joints", rows.len()));
    }
    let tool_rotation = crate::ik::rpy(&tool.rpy);
    let tool_translation = Vector3::from(tool.xyz);
    let mut joints = Vec::with_capacity(rows.len());
    let (mut origin_rotation, mut origin_translation) = (Matrix3::identity(), Vector3::zeros());
    for (i, row) in rows.iter().enumerate() {
        if row.mass.is_nan() || row.mass < 0.0 {
            return Err(format!("robot.dh[{i}].mass must be ≥ 0"));
        }
        let com = Vector3::from(row.com);
        let joint = |rotation, translation, com, inertia| ChainJoint {
            rotation,
            translation,
            axis: Vector3::z(),
            mass: row.mass,
            com,
            inertia,
        };
        match convention {
            DhConvention::Standard => {
                // After joint i's rotation: F = Rot_z(θ) Trans_z(d) Trans_x(a) Rot_x(α).
                let r = rot_z(row.theta) * rot_x(row.alpha);
                let t = rot_z(row.theta) * Vector3::new(row.a, 0.0, row.d);
                joints.push(joint(
                    origin_rotation,
                    origin_translation,
                    r * com + t,
                    r * inertia(row) * r.transpose(),
                ));
                (origin_rotation, origin_translation) = (r, t);
            }
            DhConvention::Modified => {
                let r = rot_x(row.alpha) * rot_z(row.theta);
                let t = Vector3::new(row.a, 0.0, 0.0) + rot_x(row.alpha) * Vector3::new(0.0, 0.0, row.d);
                joints.push(joint(r, t, com, inertia(row)));
                (origin_rotation, origin_translation) = (Matrix3::identity(), Vector3::zeros());
            }
        }
    }
    Ok(ChainDescription {
        joints,
        joint_names: (1..=rows.len()).map(|i| format!("joint {i}")).collect(),
        limits: rows
            .iter()
            .map(|r| {
                [
                    r.lower.unwrap_or(f64::NEG_INFINITY),
                    r.upper.unwrap_or(f64::INFINITY),
                    r.velocity.unwrap_or(f64::INFINITY),
                    r.effort.unwrap_or(f64::NAN),
                ]
            })
            .collect(),
        tool_rotation: origin_rotation * tool_rotation,
        tool_translation: origin_translation + origin_rotation * tool_translation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SVector;
    use ptvc_core::robot::{Anthropomorphic3, Robot};

    fn row(a: f64, alpha: f64, d: f64, mass: f64, com: [f64; 3], inertia: [f64; 3]) -> DhRow {
        DhRow {
            a,
            alpha,
            d,
            theta: 0.0,
            mass,
            com,
            inertia: [inertia[0], inertia[1], inertia[2], 0.0, 0.0, 0.0],
            lower: None,
            upper: None,
            velocity: None,
            effort: None,
        }
    }

    /// The anthropomorphic arm (Siciliano §2.9.4) from its standard DH table, and the same
    /// arm in modified DH, equal the closed form to 1e-12.
    #[test]
    fn the_anthropomorphic_arm_from_dh_tables_equals_its_closed_form() {
        let r = Anthropomorphic3 {
            a2: 1.7,
            a3: 2.3,
            m2: 1.4,
            m3: 0.8,
            c2: 0.6,
            c3: 1.3,
            inertia1: [0.3, 0.9, 0.2],
            inertia2: [0.5, 0.7, 1.1],
            inertia3: [0.4, 0.6, 0.8],
            ..Anthropomorphic3::<f64>::paper()
        };
        let half_pi = std::f64::consts::FRAC_PI_2;
        // Standard DH: the CoMs lie at −(a − c) along x of each DH frame (the frame sits at
        // the link's distal end).
        let standard = [
            row(0.0, half_pi, 0.0, 0.0, [0.0; 3], r.inertia1),
            row(r.a2, 0.0, 0.0, r.m2, [r.c2 - r.a2, 0.0, 0.0], r.inertia2),
            row(r.a3, 0.0, 0.0, r.m3, [r.c3 - r.a3, 0.0, 0.0], r.inertia3),
        ];
        let none = ToolPose::default();
        let std_chain = chain(DhConvention::Standard, &standard, &none).unwrap().arm::<3>(r.g).unwrap().chain;
        // Modified DH: α_{i−1}, a_{i−1} in row i; the frames at the joints, the tool a3 along x.
        let modified = [
            row(0.0, 0.0, 0.0, 0.0, [0.0; 3], r.inertia1),
            row(0.0, half_pi, 0.0, r.m2, [r.c2, 0.0, 0.0], r.inertia2),
            row(r.a2, 0.0, 0.0, r.m3, [r.c3, 0.0, 0.0], r.inertia3),
        ];
        let tool = ToolPose { xyz: [r.a3, 0.0, 0.0], rpy: [0.0; 3] };
        let mod_chain = chain(DhConvention::Modified, &modified, &tool).unwrap().arm::<3>(r.g).unwrap().chain;
        // Link 1's inertia is given in standard DH frame 1, Rot_x(π/2) from the modified one.
        let a1 = rot_x(half_pi);
        let mod_chain = mod_chain.with_joints(|j| j[0].inertia = a1 * j[0].inertia * a1.transpose()).unwrap();
        for (q, qd) in [
            (SVector::from([0.4, -1.1, 0.7]), SVector::from([0.7, -0.3, 1.2])),
            (SVector::from([-2.0, 2.5, -0.3]), SVector::from([-1.5, 2.0, -0.8])),
        ] {
            for (name, c) in [("standard", &std_chain), ("modified", &mod_chain)] {
                assert!((c.mass_matrix(&q) - r.mass_matrix(&q)).amax() < 1e-12, "{name}: M");
                assert!((c.gravity(&q) - r.gravity(&q)).amax() < 1e-12, "{name}: G");
                let (cq, rq) = (c.coriolis_matrix(&q, &qd), r.coriolis_matrix(&q, &qd));
                assert!((cq - rq).amax() < 1e-12, "{name}: C");
                assert!((c.tool_position(&q) - r.tool_position(&q)).amax() < 1e-12, "{name}: tool");
                assert!((c.position_jacobian(&q) - r.position_jacobian(&q)).amax() < 1e-12, "{name}: J");
            }
        }
    }
}
