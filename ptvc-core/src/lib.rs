//! # ptvc-core
//!
//! The firmware core of path-tracking velocity control (PTVC) for robot manipulators with
//! actuator constraints, after Olofsson & Nielsen, *Path-Tracking Velocity Control for Robot
//! Manipulators with Actuator Constraints* (equation numbers below are the paper's).
//!
//! `#![no_std]`, no allocation, no `unsafe` but one FPU instruction; generic over the scalar (`f32`, `f64`) and the
//! joint count `N`.
//!
//! ## Map
//!
//! | module | concept |
//! |---|---|
//! | [`robot`] | the [`Robot`](robot::Robot) trait (M, C, D, G, FK, J) and the paper's two arms |
//! | [`frame`] | natural coordinates π, n, b, κ and the center of curvature (Section 3) |
//! | [`table`] | the binary trajectory table: writer, and a validated read-in-place view |
//! | [`sample`] | quintic Hermite sampling of the table at σ, with an O(1) cursor |
//! | [`control`] | the law, one function per equation: (36), (41)–(50) |
//! | [`limits`] | torque limits, constant or velocity dependent (Section 7.2) |
//! | [`linalg`] | fixed-work Cholesky for the small SPD systems |
//! | [`math`] | single-precision sin, cos and √ that an FPU-only-f32 target computes in hardware |
//! | [`observer`] | the momentum observer of the torque the model misses |
//! | [`adaptation`] | online estimation of the model's parameters (payload, link masses) |
//! | [`supervision`] | sensor checks and latched faults |
//! | [`tracker`] | the tick: measurement in, torque out (Figure 2) |
//! | [`scalar`] | the [`Real`] scalar trait (f32 / f64 and their byte encoding) |
//!
//! Offline, a host plans the time-optimal ṡ(s) of (32)–(34) and writes a table. Online,
//! every tick, [`Tracker::tick`] scales σ̇ so that no torque limit is exceeded and steers
//! back toward the path along n and b.
//!
//! ## The loop
//!
//! A table for a short straight move of the planar arm, built in a buffer, validated, and
//! tracked to the end (a firmware would read the table from flash and the measurement from
//! its encoders):
//!
//! ```
//! use nalgebra::{Vector2, Vector3};
//! use ptvc_core::{
//!     frame::NaturalFrame, limits::TorqueLimits, robot::{Planar2, Robot},
//!     table::{table_bytes, write_table, Row, Table},
//!     tracker::{Measurement, Mode, Status, Tracker, TrackerConfig},
//! };
//!
//! // Joint 1 turns by 0.2 rad with q2 fixed: a bang-bang speed profile over s ∈ [0, 0.2].
//! let robot = Planar2::<f64>::paper();
//! let row = |s: f64, b: f64, a: f64| Row {
//!     s, b, a,
//!     f: Vector2::new(0.3 + s, 1.2), df: Vector2::new(1.0, 0.0), ddf: Vector2::zeros(),
//!     p: robot.tool_position(&Vector2::new(0.3 + s, 1.2)),
//!     frame: NaturalFrame { tangent: Vector3::x(), normal: Vector3::y(), binormal: Vector3::z(), curvature: 0.0 },
//! };
//! let rows = [row(0.0, 0.0, 0.5), row(0.1, 0.1, -0.5), row(0.2, 0.0, 0.0)];
//! let mut buffer = [0u8; table_bytes(3, 2, 8)];
//! write_table(&mut buffer, robot.fingerprint(), &rows).unwrap();
//!
//! let table = Table::<f64, 2>::from_bytes(&buffer).unwrap();
//! let config = TrackerConfig::paper(Mode::Ptvc, 10.0, TorqueLimits::symmetric(40.0));
//! let mut tracker = Tracker::new(robot, table, config).unwrap();
//!
//! // A perfect plant: here the "robot" is the reference itself.
//! let mut m = Measurement { q: Vector2::new(0.3, 1.2), qd: Vector2::zeros() };
//! let dt = 1e-3;
//! for _ in 0..5_000 {
//!     let cmd = tracker.tick(&m, dt).unwrap();
//!     assert!(cmd.torque.iter().all(|t| t.abs() <= 40.0));
//!     let d = cmd.diagnostics;
//!     m.q = Vector2::new(0.3 + d.sigma, 1.2);
//!     m.qd = Vector2::new(d.sigma_dot, 0.0);
//!     if cmd.status == Status::Finished { break; }
//! }
//! assert!(tracker.is_finished());
//! ```
// no_std for firmware; unit tests run on the host with std (the freestanding link check in
// tests/nostd-check proves that the real build needs neither std nor alloc).
#![cfg_attr(not(test), no_std)]
// One `unsafe` block in the crate: the `vsqrt.f32` instruction in `math::sqrt` on ARM.
#![deny(unsafe_code)]
#![warn(missing_docs)]
// `!(a > b)` is used on purpose: it is true for NaN, which must fail every check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod adaptation;
pub mod control;
pub mod frame;
pub mod limits;
pub mod linalg;
pub mod math;
pub mod observer;
pub mod replan;
pub mod robot;
pub mod sample;
pub mod scalar;
pub mod supervision;
pub mod table;
pub mod tracker;

pub use scalar::Real;
pub use tracker::Tracker;
