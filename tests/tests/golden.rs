//! The robot models against golden vectors computed by an independent toolbox
//! (roboticstoolbox-python 1.5, recursive Newton–Euler): τ, M, C q̇, G, position and
//! position Jacobian, to 1e-9 in f64.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};
use serde_json::Value;

const TOLERANCE: f64 = 1e-9;

fn load(name: &str) -> Value {
    let golden = format!("{}/golden/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&golden).unwrap_or_else(|e| panic!("{golden}: {e}"));
    // When the project's shared folder sits beside the checkout, the copy here must match it.
    let shared = format!("{}/../../shared/reference/{name}.json", env!("CARGO_MANIFEST_DIR"));
    if let Ok(original) = std::fs::read_to_string(&shared) {
        assert_eq!(original, text, "tests/golden/{name}.json differs from shared/reference");
    }
    serde_json::from_str(&text).unwrap()
}

fn vector(v: &Value) -> DVector<f64> {
    DVector::from_iterator(
        v.as_array().unwrap().len(),
        v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()),
    )
}

fn matrix(v: &Value) -> DMatrix<f64> {
    let rows: Vec<DVector<f64>> = v.as_array().unwrap().iter().map(vector).collect();
    DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j])
}

/// Largest difference over all vectors and quantities, asserting each is within tolerance.
fn compare<R: Robot<f64, N>, const N: usize>(robot: &R, file: &Value) -> f64 {
    let mut worst = 0.0f64;
    let vectors = file["vectors"].as_array().unwrap();
    assert!(vectors.len() >= 20, "expected the full set of golden vectors");
    for (k, v) in vectors.iter().enumerate() {
        let q = SVector::<f64, N>::from_iterator(vector(&v["q"]).iter().copied());
        let qd = SVector::<f64, N>::from_iterator(vector(&v["qd"]).iter().copied());
        let qdd = SVector::<f64, N>::from_iterator(vector(&v["qdd"]).iter().copied());
        let ours: [(&str, DMatrix<f64>); 6] = [
            ("tau", DMatrix::from_column_slice(N, 1, robot.inverse_dynamics(&q, &qd, &qdd).as_slice())),
            ("mass_matrix", DMatrix::from_column_slice(N, N, robot.mass_matrix(&q).as_slice())),
            (
                "coriolis_times_qd",
                DMatrix::from_column_slice(N, 1, (robot.coriolis_matrix(&q, &qd) * qd).as_slice()),
            ),
            ("gravity", DMatrix::from_column_slice(N, 1, robot.gravity(&q).as_slice())),
            ("position", DMatrix::from_column_slice(3, 1, robot.tool_position(&q).as_slice())),
            ("jacobian_position", {
                let j: SMatrix<f64, 3, N> = robot.position_jacobian(&q);
                DMatrix::from_column_slice(3, N, j.as_slice())
            }),
        ];
        for (key, value) in ours {
            let expected = if value.ncols() == 1 {
                DMatrix::from_column_slice(value.nrows(), 1, vector(&v[key]).as_slice())
            } else {
                matrix(&v[key])
            };
            let diff = (&value - &expected).amax();
            assert!(diff <= TOLERANCE, "vector {k}, {key}: ours {value} expected {expected} (diff {diff:e})");
            worst = worst.max(diff);
        }
    }
    worst
}

#[test]
fn planar2_matches_golden_vectors() {
    let file = load("planar2");
    let p = &file["parameters"];
    let f = |k: &str| p[k].as_f64().unwrap();
    let robot = Planar2 {
        l1: f("l1"),
        l2: f("l2"),
        m1: f("m1"),
        m2: f("m2"),
        c1: f("c1"),
        c2: f("c2"),
        i1: f("i1"),
        i2: f("i2"),
        g: 9.81,
    };
    let worst = compare(&robot, &file);
    println!("planar2: worst difference to the golden vectors {worst:e}");
}

#[test]
fn anthropomorphic3_matches_golden_vectors() {
    let file = load("anthropomorphic3");
    let p = &file["parameters"];
    let m = vector(&p["m"]);
    let inertia = |i: usize| {
        let row = vector(&p["I"][i]);
        assert!(row.rows(3, 3).iter().all(|x| *x == 0.0), "model takes diagonal inertia");
        [row[0], row[1], row[2]]
    };
    let robot = Anthropomorphic3 {
        a2: p["a2"].as_f64().unwrap(),
        a3: p["a3"].as_f64().unwrap(),
        m2: m[1],
        m3: m[2],
        c2: p["c2"].as_f64().unwrap(),
        c3: p["c3"].as_f64().unwrap(),
        inertia1: inertia(0),
        inertia2: inertia(1),
        inertia3: inertia(2),
        g: 9.81,
    };
    let worst = compare(&robot, &file);
    println!("anthropomorphic3: worst difference to the golden vectors {worst:e}");
}
