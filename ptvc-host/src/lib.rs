//! # ptvc-host
//!
//! The host side of PTVC: scenario files, Cartesian path geometry, inverse kinematics, the
//! convex time-optimal planner (Clarabel), the table writer, the simulations and plots, and the
//! `ptvc` command line.
//!
//! | module | concept |
//! |---|---|
//! | [`analysis`] | the convergence analysis of Sections 2.1 and 6 (Figures 3, 4) |
//! | [`scenario`] | TOML scenario files |
//! | [`geometry`] | lines and arcs in 3D, natural coordinates, distance to the curve |
//! | [`arm`] | robots from scenarios, closed-form IK, differential IK |
//! | [`joint_path`] | f(s), f′, f″ along a Cartesian path; the planning grid |
//! | [`planner`] | the SOCP of (32)–(34), its constraints and the independent check of a plan |
//! | [`reachability`] | the same problem by reachability analysis (TOPP-RA) |
//! | [`pipeline`] | scenario → plan → table |
//! | [`experiment`] | one simulated run of PTVC, PVC or trajectory tracking, and its measures |
//! | [`comparison`] | the experiments: controllers compared, the fault table, the demo |
//! | [`generate`] | random scenarios for the tracking benchmark |
//! | [`batch`] | the tracking benchmark: many generated scenarios, run in parallel |
//! | [`plots`] | the paper's figures as PNG and SVG |
//! | [`cli`] | the `ptvc` command |

pub mod analysis;
pub mod arm;
pub mod batch;
pub mod cli;
pub mod comparison;
pub mod dh;
pub mod experiment;
pub mod generate;
pub mod geometry;
pub mod ik;
pub mod joint_path;
mod output;
pub mod pipeline;
pub mod planner;
pub mod plots;
pub mod reachability;
pub mod scenario;
pub mod urdf;

/// Errors of the host. The CLI prints them as one line and exits with status 2.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A bad file, argument or scenario value.
    #[error("{0}")]
    Input(String),
    /// The path cannot be planned (unreachable, singular, …).
    #[error("{0}")]
    Plan(String),
    /// The optimisation failed.
    #[error(transparent)]
    Planner(#[from] planner::PlanError),
    /// The solver failed, or its plan failed the independent check (with context).
    #[error("{0}")]
    Solver(String),
    /// A table was refused.
    #[error("{0}")]
    Table(String),
    /// Reading or writing files.
    #[error("{0}")]
    Io(String),
    /// Standard output was closed by its reader (`ptvc … | head`): not a failure.
    #[error("standard output closed")]
    BrokenPipe,
}

impl Error {
    /// The CLI's exit status: 2 bad input (files, arguments, scenario values, tables), 3 a
    /// path that cannot be executed within its limits (or reached), 4 a solver failure or a
    /// plan that failed its check.
    pub fn exit_status(&self) -> i32 {
        use planner::PlanError as P;
        match self {
            Error::Plan(_) | Error::Planner(P::GravityExceedsLimits { .. } | P::Infeasible { .. }) => 3,
            Error::Solver(_) | Error::Planner(_) => 4,
            Error::BrokenPipe => 0,
            Error::Input(_) | Error::Table(_) | Error::Io(_) => 2,
        }
    }

    /// A short name of the kind of error, for `--json`.
    pub fn kind(&self) -> &'static str {
        match self.exit_status() {
            3 => "infeasible",
            4 => "solver",
            _ => "input",
        }
    }
}

/// Result with the host's error.
pub type Result<T> = std::result::Result<T, Error>;
