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

/// An independent recursive Newton–Euler algorithm (Siciliano et al. §7.5, frames at the
/// link ends, standard DH, f64, any N) for τ = M q̈ + C q̇ + G, used to check both closed
/// forms at asymmetric parameters, where the toolbox's golden vectors (equal links) cannot
/// catch a swapped l1/l2, m1/m2 or c1/c2.
mod rnea {
    use nalgebra::{Matrix3, Vector3};

    /// One link: DH (a, α, d) with θ = q, mass, CoM relative to the origin of its DH frame
    /// (in that frame), inertia about the CoM in that frame.
    pub struct Link {
        pub a: f64,
        pub alpha: f64,
        pub d: f64,
        pub mass: f64,
        pub com: Vector3<f64>,
        pub inertia: Matrix3<f64>,
    }

    /// R_i: the orientation of frame i in frame i−1.
    fn rotation(l: &Link, theta: f64) -> Matrix3<f64> {
        let (st, ct) = theta.sin_cos();
        let (sa, ca) = l.alpha.sin_cos();
        Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca)
    }

    /// τ at (q, q̇, q̈) with the gravity vector `gravity` in the base frame (7.107).
    pub fn torque(links: &[Link], q: &[f64], qd: &[f64], qdd: &[f64], gravity: Vector3<f64>) -> Vec<f64> {
        let z0 = Vector3::z();
        let (mut w, mut wd, mut acc) = (Vector3::zeros(), Vector3::zeros(), -gravity);
        let mut state = Vec::new();
        for (i, l) in links.iter().enumerate() {
            let rt = rotation(l, q[i]).transpose();
            // r_{i−1,i}: origin of frame i from origin i−1, in frame i.
            let r = Vector3::new(l.a, l.d * l.alpha.sin(), l.d * l.alpha.cos());
            let wd_next = rt * (wd + z0 * qdd[i] + w.cross(&z0) * qd[i]);
            let w_next = rt * (w + z0 * qd[i]);
            acc = rt * acc + wd_next.cross(&r) + w_next.cross(&w_next.cross(&r));
            let acc_c = acc + wd_next.cross(&l.com) + w_next.cross(&w_next.cross(&l.com));
            state.push((w_next, wd_next, acc_c, r, rt));
            (w, wd) = (w_next, wd_next);
        }
        let mut tau = vec![0.0; links.len()];
        let (mut f_next, mut mu_next, mut r_next) = (Vector3::zeros(), Vector3::zeros(), Matrix3::identity());
        for i in (0..links.len()).rev() {
            let l = &links[i];
            let (w, wd, acc_c, r, rt) = state[i];
            let f_in = r_next * f_next;
            let f = f_in + acc_c * l.mass;
            let mu = -f.cross(&(r + l.com))
                + r_next * mu_next
                + f_in.cross(&l.com)
                + l.inertia * wd
                + w.cross(&(l.inertia * w));
            tau[i] = mu.dot(&(rt * z0));
            (f_next, mu_next, r_next) = (f, mu, rt.transpose());
        }
        tau
    }

    /// Origin of the last frame in the base frame.
    pub fn tool(links: &[Link], q: &[f64]) -> Vector3<f64> {
        let (mut rot, mut p) = (Matrix3::identity(), Vector3::zeros());
        for (i, l) in links.iter().enumerate() {
            let (st, ct) = q[i].sin_cos();
            p += rot * Vector3::new(l.a * ct, l.a * st, l.d);
            rot *= rotation(l, q[i]);
        }
        p
    }
}

/// The worst difference of the closed form to the independent RNEA over 50 random states.
fn against_rnea<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    links: &[rnea::Link],
    gravity: nalgebra::Vector3<f64>,
) -> f64 {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move |lo: f64, hi: f64| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        lo + (hi - lo) * (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut worst = 0.0f64;
    for _ in 0..50 {
        let q = SVector::<f64, N>::from_fn(|_, _| uniform(-3.0, 3.0));
        let qd = SVector::<f64, N>::from_fn(|_, _| uniform(-2.0, 2.0));
        let qdd = SVector::<f64, N>::from_fn(|_, _| uniform(-5.0, 5.0));
        let zero = [0.0; N];
        let ref_tau = rnea::torque(links, q.as_slice(), qd.as_slice(), qdd.as_slice(), gravity);
        let ref_g = rnea::torque(links, q.as_slice(), &zero, &zero, gravity);
        let ref_cqd = rnea::torque(links, q.as_slice(), qd.as_slice(), &zero, gravity);
        let m = robot.mass_matrix(&q);
        for j in 0..N {
            let mut e = [0.0; N];
            e[j] = 1.0;
            let col = rnea::torque(links, q.as_slice(), &zero, &e, nalgebra::Vector3::zeros());
            for i in 0..N {
                worst = worst.max((m[(i, j)] - col[i]).abs());
            }
        }
        let tau = robot.inverse_dynamics(&q, &qd, &qdd);
        let g = robot.gravity(&q);
        let cqd = robot.coriolis_matrix(&q, &qd) * qd;
        for i in 0..N {
            worst = worst.max((tau[i] - ref_tau[i]).abs());
            worst = worst.max((g[i] - ref_g[i]).abs());
            worst = worst.max((cqd[i] - (ref_cqd[i] - ref_g[i])).abs());
        }
        worst = worst.max((robot.tool_position(&q) - rnea::tool(links, q.as_slice())).amax());
    }
    worst
}

#[test]
fn planar2_matches_newton_euler_at_asymmetric_parameters() {
    let r = Planar2 { l1: 1.3, l2: 0.7, m1: 2.1, m2: 0.6, c1: 0.5, c2: 0.4, i1: 0.3, i2: 0.05, g: 9.81 };
    let link = |a: f64, m: f64, c: f64, i: f64| rnea::Link {
        a,
        alpha: 0.0,
        d: 0.0,
        mass: m,
        com: nalgebra::Vector3::new(c - a, 0.0, 0.0),
        inertia: nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(i, i, i)),
    };
    let links = [link(r.l1, r.m1, r.c1, r.i1), link(r.l2, r.m2, r.c2, r.i2)];
    // The planar arm's gravity acts along −x2 (the base frame's y).
    let worst = against_rnea(&r, &links, nalgebra::Vector3::new(0.0, -r.g, 0.0));
    println!("planar2 vs Newton–Euler, asymmetric links: worst difference {worst:e}");
    assert!(worst <= TOLERANCE, "{worst:e}");
}

#[test]
fn anthropomorphic3_matches_newton_euler_at_asymmetric_parameters() {
    let r = Anthropomorphic3 {
        a2: 1.1,
        a3: 0.8,
        m2: 2.0,
        m3: 1.3,
        c2: 0.45,
        c3: 0.3,
        inertia1: [0.2, 0.7, 0.4],
        inertia2: [0.1, 0.3, 0.25],
        inertia3: [0.05, 0.2, 0.15],
        g: 9.81,
    };
    let diag = |v: [f64; 3]| nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::from(v));
    let links = [
        rnea::Link {
            a: 0.0,
            alpha: std::f64::consts::FRAC_PI_2,
            d: 0.0,
            mass: 1.7,
            com: nalgebra::Vector3::zeros(),
            inertia: diag(r.inertia1),
        },
        rnea::Link {
            a: r.a2,
            alpha: 0.0,
            d: 0.0,
            mass: r.m2,
            com: nalgebra::Vector3::new(r.c2 - r.a2, 0.0, 0.0),
            inertia: diag(r.inertia2),
        },
        rnea::Link {
            a: r.a3,
            alpha: 0.0,
            d: 0.0,
            mass: r.m3,
            com: nalgebra::Vector3::new(r.c3 - r.a3, 0.0, 0.0),
            inertia: diag(r.inertia3),
        },
    ];
    let worst = against_rnea(&r, &links, nalgebra::Vector3::new(0.0, 0.0, -r.g));
    println!("anthropomorphic3 vs Newton–Euler, asymmetric links: worst difference {worst:e}");
    assert!(worst <= TOLERANCE, "{worst:e}");
}
