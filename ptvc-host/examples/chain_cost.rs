//! The cost of the model the tick evaluates — M, C q̇ + G, the tool point and the 3 × N
//! Jacobian at one state (`Robot::dynamics_and_kinematics`) — for the paper robots' closed
//! forms, the generic serial chain built from the same parameters, and the chains of the UR5
//! (N = 6) and the Panda (N = 7) read from their URDFs. Counted by callgrind in
//! `scripts/chain-instructions`; `chain_cost MODEL SCALAR` runs 1 000 evaluations.
//!
//! `chain_cost ur5-tick|panda-tick SCALAR` runs whole PTVC runs instead: the straight
//! joint-space move of `ptvc_host::urdf::straight_move_table`, the robot on its reference,
//! so that callgrind can count `Tracker::tick` per tick; `ur5-6d-tick|panda-6d-tick` the same
//! with the table's `TOOL_ORIENTATION` flag, so that the tick runs the 6D transversal law;
//! `ur5-adaptive-tick|panda-adaptive-tick` the 3D run with adaptation of every parameter
//! (the chain's N + 3), whose tick adds the momentum regressor every `STRIDE`-th period.

use nalgebra::SVector;
use ptvc_core::adaptation::Adaptation;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::{Anthropomorphic3, Dynamics, Planar2, PositionJacobian, Robot, SerialChain};
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Mode, Tracker, TrackerConfig};
use ptvc_core::Real;
use std::hint::black_box;
use std::path::Path;

const EVALUATIONS: usize = 1000;
/// Start configurations of the tick runs (inside the joint limits, away from singularities).
const UR5_START: [f64; 6] = [0.3, -1.2, 1.4, -1.6, -1.5, 0.2];
const PANDA_START: [f64; 7] = [0.1, -0.4, 0.2, -2.0, 0.1, 1.8, 0.6];

/// One evaluation (never inlined, so that callgrind counts only these calls).
#[inline(never)]
fn evaluate<T: Real, R: Robot<T, N>, const N: usize>(
    robot: &R,
    q: &SVector<T, N>,
    qd: &SVector<T, N>,
) -> (Dynamics<T, N>, nalgebra::Vector3<T>, PositionJacobian<T, N>) {
    robot.dynamics_and_kinematics(q, qd)
}

fn run<T: Real, R: Robot<T, N>, const N: usize>(robot: R) {
    // Deterministic states spread over ±2 rad and ±2 rad/s.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        T::of((seed >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0)
    };
    let mut sink = T::zero();
    for _ in 0..EVALUATIONS {
        let q = SVector::<T, N>::from_fn(|_, _| next());
        let qd = SVector::<T, N>::from_fn(|_, _| next());
        let (d, x, _) = evaluate(black_box(&robot), black_box(&q), black_box(&qd));
        sink += d.mass[(0, 0)] + d.bias[0] + x[0];
    }
    println!("evaluations: {EVALUATIONS} ({sink:?})");
}

/// A whole PTVC run of the straight move with the robot on its reference; prints the ticks.
/// `six_d`: the table says the path fixes the tool's orientation too (the 6D law of Section
/// 8.4, `TOOL_ORIENTATION`; the straight move's orientation is R(f(s)) by construction).
fn tick_run<T: Real, const N: usize>(
    chain: &SerialChain<f64, N>,
    q0: &[f64],
    limit: f64,
    six_d: bool,
    adaptive: bool,
) {
    let q0 = SVector::<f64, N>::from_column_slice(q0);
    let mut bytes = ptvc_host::urdf::straight_move_table::<T, N>(chain, &q0);
    if six_d {
        bytes[20..24].copy_from_slice(&ptvc_core::table::TOOL_ORIENTATION.to_le_bytes());
        ptvc_core::table::reseal(&mut bytes);
    }
    let table = Table::<T, N>::from_bytes(&bytes).unwrap();
    let mut cfg = TrackerConfig::paper(Mode::Ptvc, T::of(10.0), TorqueLimits::symmetric(T::of(limit)));
    if adaptive {
        cfg.extensions.adaptation.mode = Adaptation::Full;
    }
    let mut tracker = Tracker::new(chain.cast::<T>(), table, cfg).unwrap();
    let row0 = table.row(0).unwrap();
    let mut m = Measurement { q: row0.f, qd: SVector::zeros() };
    let mut ticks = 0;
    while !tracker.is_finished() && ticks < 20_000 {
        let d = tracker.tick(black_box(&m), T::of(1e-3)).unwrap().diagnostics;
        black_box(tracker.background(64));
        m.q = row0.f + row0.df * d.sigma;
        m.qd = row0.df * d.sigma_dot;
        ticks += 1;
    }
    assert!(tracker.is_finished(), "the run must finish");
    println!("ticks: {ticks}");
}

fn urdf<const N: usize>(name: &str, tool: &str, locked: &[(&str, f64)]) -> SerialChain<f64, N> {
    let path = format!("{}/../tests/golden/urdf/{name}.urdf", env!("CARGO_MANIFEST_DIR"));
    ptvc_host::urdf::load::<N>(Path::new(&path), None, tool, locked).unwrap().chain
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (model, scalar) =
        (args.first().map_or("", String::as_str), args.get(1).map_or("f64", String::as_str));
    let planar = Planar2::<f64>::paper();
    let spatial = Anthropomorphic3::<f64>::paper();
    let panda_locked = [("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)];
    match (model, scalar) {
        ("planar2-closed", "f32") => run::<f32, _, 2>(planar.cast::<f32>()),
        ("planar2-closed", _) => run::<f64, _, 2>(planar),
        ("planar2-chain", "f32") => run::<f32, _, 2>(SerialChain::planar2(&planar).cast::<f32>()),
        ("planar2-chain", _) => run::<f64, _, 2>(SerialChain::planar2(&planar)),
        ("anthropomorphic3-closed", "f32") => run::<f32, _, 3>(spatial.cast::<f32>()),
        ("anthropomorphic3-closed", _) => run::<f64, _, 3>(spatial),
        ("anthropomorphic3-chain", "f32") => {
            run::<f32, _, 3>(SerialChain::anthropomorphic3(&spatial).cast::<f32>())
        }
        ("anthropomorphic3-chain", _) => run::<f64, _, 3>(SerialChain::anthropomorphic3(&spatial)),
        ("ur5-chain", "f32") => run::<f32, _, 6>(urdf::<6>("ur5_robot", "tool0", &[]).cast::<f32>()),
        ("ur5-chain", _) => run::<f64, _, 6>(urdf::<6>("ur5_robot", "tool0", &[])),
        ("panda-chain", "f32") => {
            run::<f32, _, 7>(urdf::<7>("panda", "panda_hand_tcp", &panda_locked).cast::<f32>())
        }
        ("panda-chain", _) => run::<f64, _, 7>(urdf::<7>("panda", "panda_hand_tcp", &panda_locked)),
        ("ur5-tick" | "ur5-6d-tick" | "ur5-adaptive-tick", scalar) => {
            let chain = urdf::<6>("ur5_robot", "tool0", &[]);
            let (six_d, adaptive) = (model.contains("6d"), model.contains("adaptive"));
            match scalar {
                "f32" => tick_run::<f32, 6>(&chain, &UR5_START, 150.0, six_d, adaptive),
                _ => tick_run::<f64, 6>(&chain, &UR5_START, 150.0, six_d, adaptive),
            }
        }
        ("panda-tick" | "panda-6d-tick" | "panda-adaptive-tick", scalar) => {
            let chain = urdf::<7>("panda", "panda_hand_tcp", &panda_locked);
            let (six_d, adaptive) = (model.contains("6d"), model.contains("adaptive"));
            match scalar {
                "f32" => tick_run::<f32, 7>(&chain, &PANDA_START, 87.0, six_d, adaptive),
                _ => tick_run::<f64, 7>(&chain, &PANDA_START, 87.0, six_d, adaptive),
            }
        }
        _ => {
            eprintln!("usage: chain_cost planar2-closed|planar2-chain|anthropomorphic3-closed|anthropomorphic3-chain|ur5-chain|panda-chain|ur5-tick|panda-tick|ur5-6d-tick|panda-6d-tick|ur5-adaptive-tick|panda-adaptive-tick f32|f64");
            std::process::exit(2);
        }
    }
}
