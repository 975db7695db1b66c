//! The generic serial chain against Pinocchio's golden vectors for three URDF arms (UR5, Panda
//! with its fingers locked at 0, SO-ARM101 with its gripper locked at 0): τ, M, G, C q̇, the
//! tool frame's position and rotation and its 6 × N Jacobian on 24 states each, to 1e-9. The
//! URDFs and vectors are copies of `../shared/urdf` and `../shared/reference` (checked equal
//! when that folder sits beside the checkout); the conventions are in each file's
//! `convention` field.

use nalgebra::{DMatrix, DVector, SVector};
use ptvc_core::robot::{Robot, SerialChain};
use ptvc_host::urdf;
use serde_json::Value;

const TOLERANCE: f64 = 1e-9;

fn read(relative: &str, shared: &str) -> String {
    let here = format!("{}/golden/{relative}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&here).unwrap_or_else(|e| panic!("{here}: {e}"));
    let original = format!("{}/../../shared/{shared}", env!("CARGO_MANIFEST_DIR"));
    if let Ok(o) = std::fs::read_to_string(&original) {
        assert_eq!(o, text, "tests/golden/{relative} differs from shared/{shared}");
    }
    text
}

fn vector(v: &Value) -> DVector<f64> {
    DVector::from_vec(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<DVector<f64>> = v.as_array().unwrap().iter().map(vector).collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Largest error over all states: (τ, M, G, C q̇, position, rotation, Jacobian).
fn check<const N: usize>(name: &str, tool: &str, locked: &[(&str, f64)]) -> [f64; 7] {
    let json: Value =
        serde_json::from_str(&read(&format!("{name}.json"), &format!("reference/{name}.json"))).unwrap();
    let path = format!("{}/golden/urdf/{name}.urdf", env!("CARGO_MANIFEST_DIR"));
    read(&format!("urdf/{name}.urdf"), &format!("urdf/{name}.urdf"));
    let arm = urdf::load::<N>(std::path::Path::new(&path), None, tool, locked).unwrap();
    let chain: SerialChain<f64, N> = arm.chain;
    let expected_names: Vec<String> =
        json["joints"].as_array().unwrap().iter().map(|j| j.as_str().unwrap().to_string()).collect();
    assert_eq!(arm.joint_names, expected_names, "{name}: the chain's joints");
    let mut worst = [0.0f64; 7];
    let states = json["vectors"].as_array().unwrap();
    assert_eq!(states.len(), 24);
    let s = |d: &DVector<f64>| SVector::<f64, N>::from_iterator(d.iter().copied());
    for v in states {
        let (q, qd, qdd) = (s(&vector(&v["q"])), s(&vector(&v["qd"])), s(&vector(&v["qdd"])));
        let dynamics = chain.dynamics(&q, &qd);
        let g = chain.gravity(&q);
        let (rotation, position) = chain.tool_pose(&q);
        let jac = chain.jacobian(&q);
        let err = |a: &[f64], b: &DVector<f64>| {
            a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
        };
        let errm = |a: &[f64], rows: usize, b: &DMatrix<f64>| {
            // a column-major (nalgebra), b rows × cols.
            (0..b.len())
                .map(|k| {
                    (a[(k % b.ncols()) * rows + k / b.ncols()] - b[(k / b.ncols(), k % b.ncols())]).abs()
                })
                .fold(0.0, f64::max)
        };
        let e = [
            err(chain.torques(&q, &qd, &qdd).as_slice(), &vector(&v["tau"])),
            errm(dynamics.mass.as_slice(), N, &matrix(&v["mass_matrix"])),
            err(g.as_slice(), &vector(&v["gravity"])),
            err((dynamics.bias - g).as_slice(), &vector(&v["coriolis_times_qd"])),
            err(position.as_slice(), &vector(&v["position"])),
            errm(rotation.as_slice(), 3, &matrix(&v["rotation"])),
            errm(jac.as_slice(), 6, &matrix(&v["jacobian"])),
        ];
        for k in 0..7 {
            worst[k] = worst[k].max(e[k]);
        }
        // The Christoffel C(q, q̇) agrees with RNEA's C q̇.
        let cqd = chain.coriolis_matrix(&q, &qd) * qd;
        assert!((cqd - (dynamics.bias - g)).amax() < TOLERANCE, "{name}: C(q, q̇) q̇ against RNEA");
    }
    // The comparison can fail: 1% more mass on the last link moves τ far beyond the tolerance.
    let heavier = chain.with_joints(|j| j[N - 1].mass *= 1.01).unwrap();
    let moved = states.iter().any(|v| {
        let (q, qd, qdd) = (s(&vector(&v["q"])), s(&vector(&v["qd"])), s(&vector(&v["qdd"])));
        (heavier.torques(&q, &qd, &qdd) - chain.torques(&q, &qd, &qdd)).amax() > 1e3 * TOLERANCE
    });
    assert!(moved, "{name}: a 1% mass change is not seen by the check");
    println!("{name}: worst |error| τ {:.1e}, M {:.1e}, G {:.1e}, C q̇ {:.1e}, position {:.1e}, rotation {:.1e}, Jacobian {:.1e}", worst[0], worst[1], worst[2], worst[3], worst[4], worst[5], worst[6]);
    for (k, what) in ["τ", "M", "G", "C q̇", "position", "rotation", "Jacobian"].iter().enumerate() {
        assert!(worst[k] <= TOLERANCE, "{name}: {what} off by {:e}", worst[k]);
    }
    worst
}

#[test]
fn ur5_matches_pinocchio() {
    check::<6>("ur5_robot", "tool0", &[]);
}

#[test]
fn panda_with_its_fingers_locked_matches_pinocchio() {
    check::<7>("panda", "panda_hand_tcp", &[("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)]);
}

#[test]
fn so101_with_its_gripper_locked_matches_pinocchio() {
    check::<5>("so101", "gripper_frame_link", &[("gripper", 0.0)]);
}
