//! # ptvc-sim-target
//!
//! The simulated PTVC board: a firmware-shaped control loop ([`board`]) over small
//! sensor/actuator traits with embedded-hal 1.0 adapters and fixed-point I/O ([`io`]), driving
//! a software robot whose true masses and limits differ from the controller's model
//! ([`plant`]), with plant and sensor faults to inject ([`faults`]); [`runner`] runs a whole
//! experiment on it: board assembly, fault schedule and the measures. The table comes in as
//! bytes, as from flash; the core runs in f32 or f64.

pub mod board;
pub mod controller;
pub mod faults;
pub mod io;
pub mod plant;
pub mod qemu;
pub mod runner;

pub use board::{Board, TickRecord};
pub use controller::Controller;
pub use plant::Plant;
pub use runner::{run, Outcome, RunSetup, Stop};
