//! The `ptvc` command line. Every command has `--help`; bad input prints one line on stderr
//! and exits with status 2.

use crate::arm::Arm;
use crate::experiment::{self, Controller, RunOptions};
use crate::joint_path::{JointCurve, SplineEnds};
use crate::pipeline::{self, DENSE_POINTS};
use crate::planner::{self, JointBounds};
use crate::scenario::Solver;
use crate::scenario::{AdaptationSpec, ScalarKind, Scenario};
use crate::{with_arm, Error, Result};
use clap::{Parser, Subcommand};
use nalgebra::SVector;
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::Real;
use ptvc_sim_target::faults::Fault;
use serde_json::json;
use std::path::{Path, PathBuf};

use crate::output::{emit, out, outln};

/// Path-tracking velocity control: plan time-optimal tables, inspect them, and simulate PTVC
/// against PVC and trajectory tracking on the paper's robots.
#[derive(Parser, Debug)]
#[command(name = "ptvc", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plan the time-optimal speed profile of a scenario and write its table.
    Plan {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Write the table here.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Grid intervals (default: the scenario's).
        #[arg(long)]
        grid: Option<usize>,
        /// Scalar type of the table.
        #[arg(long, value_enum, default_value = "f32")]
        scalar: ScalarArg,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Validate a table and summarise it, or export its rows as CSV.
    Inspect {
        /// Table file.
        table: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Write the rows as CSV here.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Print τ, M, C q̇, G, the tool position and its Jacobian for one state of a scenario's robot.
    Dynamics {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Joint positions, comma separated (rad).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true, required = true)]
        q: Vec<f64>,
        /// Joint velocities (rad/s).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        qd: Option<Vec<f64>>,
        /// Joint accelerations (rad/s²).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        qdd: Option<Vec<f64>>,
        /// Use the true robot (the scenario's model errors) instead of the model.
        #[arg(long)]
        true_model: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Simulate one controller on a scenario.
    Simulate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Controller.
        #[arg(long, value_enum, default_value = "ptvc")]
        controller: Controller,
        /// Track this table instead of planning one.
        #[arg(long)]
        table: Option<PathBuf>,
        /// Scalar of the core (default: the scenario's).
        #[arg(long, value_enum)]
        scalar: Option<ScalarArg>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Write the per-tick log as CSV here.
        #[arg(long)]
        log: Option<PathBuf>,
        /// Inject a plant or sensor fault, NAME[:PARAM] (repeatable): limit-drop[:0.6],
        /// payload[:1.5], impulse[:50 N], noise[:1e-4 rad], delay[:1 tick], stuck-encoder[:joint 0].
        #[arg(long = "fault", value_name = "NAME[:PARAM]")]
        faults: Vec<Fault>,
        /// Where the core runs: here, or as firmware on the emulated Cortex-M4F (QEMU's
        /// mps2-an386, the plant over its UART; `scripts/firmware build` first).
        #[arg(long, value_enum, default_value = "native")]
        target: Target,
        /// With `--target qemu`: the firmware ELF (default: the one built for the scenario's
        /// robot and scalar).
        #[arg(long)]
        firmware: Option<PathBuf>,
        /// Online adaptation of the model in PVC and PTVC (`controller.adaptation`; default:
        /// the scenario's).
        #[arg(long, value_enum)]
        adaptation: Option<AdaptationSpec>,
        /// Re-planning on the way in PVC and PTVC (`controller.replan`; default: the
        /// scenario's).
        #[arg(long, action = clap::ArgAction::Set)]
        replan: Option<bool>,
        /// Horizon (s) of the viability look-ahead in PVC and PTVC (`controller.lookahead`;
        /// 0 = off; default: the scenario's).
        #[arg(long)]
        lookahead: Option<f64>,
        /// Longest hold at the start to identify the load (s, 0 = off;
        /// `controller.identify_at_start`; default: the scenario's).
        #[arg(long)]
        identify_at_start: Option<f64>,
        /// Share of the torque headroom the re-plan uses (`controller.replan_reserve`;
        /// default: the scenario's).
        #[arg(long)]
        replan_reserve: Option<f64>,
        /// With `--target qemu`: corrupt one bit of every k-th sample frame on the link.
        #[arg(long)]
        corrupt_every: Option<u32>,
    },
    /// Run PTVC, PVC and trajectory tracking on a scenario; write a summary and the plots.
    Compare {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Instead of the controller comparison: run PTVC and PVC under each fault and write
        /// the fault table (`all`, or a comma-separated list of NAME[:PARAM]).
        #[arg(long, value_name = "all|LIST")]
        faults: Option<String>,
    },
    /// The paper's analyses: `transversal` simulates (53) for Figures 3 and 4 and checks (56), (57).
    Analyze {
        /// What to analyse.
        #[arg(value_enum)]
        what: Analysis,
        /// Output folder.
        #[arg(long, default_value = "out/analysis")]
        out: PathBuf,
        /// Scenarios for `deviation` (repeatable; default scenarios/s2-arcs-line.toml and
        /// scenarios/s3-3d-arcs.toml).
        #[arg(long)]
        scenario: Vec<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Retime a joint-space path as toppra does: kinematics only (joint velocity and
    /// acceleration limits, no robot dynamics), any number of joints up to 7.
    ///
    /// The path is a CSV of waypoints, one per line, q1,…,qN (rad); a header line and `#`
    /// comments are allowed; `-` reads standard input. A cubic spline (--spline) runs through
    /// them at the path parameters --ss (default evenly spaced on [0, 1]). The output (-o, or
    /// --json) is the profile at the grid points: s, ṡ, s̈ on the interval, t.
    Retime {
        /// Waypoint CSV file, or `-` for standard input.
        waypoints: PathBuf,
        /// s of the waypoints: two values (first and last; the rest evenly spaced) or one per
        /// waypoint.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        ss: Option<Vec<f64>>,
        /// End conditions of the cubic spline.
        #[arg(long, value_enum, default_value = "clamped")]
        spline: SplineArg,
        /// Joint velocity limits (rad/s): one value for every joint, or one per joint; each
        /// value V means ±V, LO:HI an asymmetric range.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        vlim: Option<Vec<String>>,
        /// Joint acceleration limits (rad/s²), as --vlim.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        alim: Option<Vec<String>>,
        /// Grid points (evenly spaced, the ends included); or give --intervals.
        #[arg(long, conflicts_with = "intervals")]
        points: Option<usize>,
        /// Grid intervals (points − 1).
        #[arg(long)]
        intervals: Option<usize>,
        /// Take exactly this long (s) instead of the time optimum; refused when shorter.
        #[arg(long)]
        duration: Option<f64>,
        /// Solver.
        #[arg(long, value_enum, default_value = "reachability")]
        solver: Solver,
        /// Write the profile here as CSV.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Benchmarks on generated cases: `tracking` runs PTVC, PVC and trajectory tracking on
    /// `--count` random scenarios of `--seed` (paths, model errors, limit laws; see
    /// `ptvc_host::generate`) in parallel and writes results.json, summary.md, the CDF and
    /// ratio plots and every scenario as TOML to `--out`.
    Bench {
        /// What to benchmark.
        #[arg(value_enum)]
        what: BenchKind,
        /// Seed of the generator.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Scenarios.
        #[arg(long, default_value_t = 300)]
        count: usize,
        /// Output folder.
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
        /// The robots drawn: the paper's two (with the paper's parameters as the model), or
        /// the URDF arms of tests/golden/urdf (UR5, Panda, SO-ARM101, their URDFs as the model).
        #[arg(long, value_enum, default_value = "paper")]
        arms: crate::generate::Arms,
        /// The disturbance observer in every scenario: off, at the end point only (the
        /// default), or always.
        #[arg(long, value_enum, default_value = "end")]
        observer: crate::batch::Observer,
        /// Turn the forward-only rule off in every scenario (`controller.forward_only = false`).
        #[arg(long)]
        no_forward_only: bool,
        /// Brake above the scaled nominal at its own rate, as before 2026-12-22, in every
        /// scenario (`controller.state_scaled_braking = false`).
        #[arg(long)]
        no_state_scaled_braking: bool,
        /// PTVC on joint-space paths through (41)/(42) on the FK curve
        /// (`controller.joint_space_transversal = false`).
        #[arg(long)]
        no_joint_space_transversal: bool,
        /// Online adaptation of the model in PVC and PTVC in every scenario
        /// (`controller.adaptation`; default: the controller's default).
        #[arg(long, value_enum)]
        adaptation: Option<AdaptationSpec>,
        /// Horizon (s) of the viability look-ahead in every scenario (`controller.lookahead`;
        /// 0 = off; default: the controller's default).
        #[arg(long)]
        lookahead: Option<f64>,
        /// Re-planning on the way in every scenario (`controller.replan`; default: the
        /// controller's default).
        #[arg(long, action = clap::ArgAction::Set)]
        replan: Option<bool>,
        /// Largest re-planned speed over the table's in every scenario
        /// (`controller.replan_speedup`; default: the controller's default).
        #[arg(long)]
        replan_speedup: Option<f64>,
        /// Braking past the end of the path in every scenario (`controller.brake_past_end`;
        /// default: the controller's default).
        #[arg(long, action = clap::ArgAction::Set)]
        brake_past_end: Option<bool>,
        /// Clip each joint's torque on its own in the holds at the start and the end, in every
        /// scenario, instead of shrinking the whole feedback (`controller.hold_scaled_feedback
        /// = false`).
        #[arg(long)]
        no_hold_scaled_feedback: bool,
        /// Map PTVC's transversal correction through the whole J in every scenario, also
        /// through joints that cannot carry their share of it (at or beyond a torque limit
        /// without it) (`controller.correct_with_free_joints = false`).
        #[arg(long)]
        no_free_joint_correction: bool,
        /// End the hold at the start once the estimate's holding torque there is known to
        /// within one settled row's noise (true), or after the estimator's settling time
        /// (false), in every scenario (`controller.start_when_holding_known`; default: the
        /// controller's default, true).
        #[arg(long, action = clap::ArgAction::Set)]
        start_when_holding_known: Option<bool>,
        /// Steer a tool that runs ahead of the reference point back along the path (true) or
        /// leave the error along the path to the PD of (36), as the paper does (false), in
        /// every scenario (`controller.correct_lead`; default: the controller's default, false).
        #[arg(long, action = clap::ArgAction::Set)]
        lead_correction: Option<bool>,
        /// Evaluate the feed-forward of (46) at the start of each tick, as the paper's
        /// continuous law reads, in every scenario and controller
        /// (`controller.mid_tick_feedforward = false`).
        #[arg(long)]
        no_mid_tick_feedforward: bool,
        /// Keep PTVC's reference acceleration along the nominal path, as the paper does, in
        /// every scenario (`controller.transversal_rate = false`).
        #[arg(long)]
        no_transversal_rate: bool,
        /// K_⊥ = k I of (41)–(42) for both robots (`controller.k_perp`; default: the paper's
        /// gain for each, 10 for the planar arm and 50 for the three-joint one).
        #[arg(long)]
        k_perp: Option<f64>,
        /// Longest hold at the start to identify the load, in every scenario (s, 0 = off;
        /// `controller.identify_at_start`; default: the controller's default).
        #[arg(long)]
        identify_at_start: Option<f64>,
        /// Share of the torque headroom the re-plan uses, in every scenario
        /// (`controller.replan_reserve`; default: the controller's default).
        #[arg(long)]
        replan_reserve: Option<f64>,
        /// Standard deviations of the estimated model error the re-plan keeps clear of the
        /// limits, in every scenario (`controller.replan_uncertainty`; 0 = off; default: the
        /// controller's default).
        #[arg(long)]
        replan_uncertainty: Option<f64>,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The main job: the paper's three scenarios and the URDF arms' s5–s7, all controllers,
    /// summary and plots.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
}

/// An analysis of the paper.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Analysis {
    /// The n-transversal convergence of Section 6: Figures 3 and 4, (56), (57).
    Transversal,
    /// Deviation-aware planning (Section 6.4): PTVC's max deviation and time against δmax
    /// on the board, for `--scenario` (default s2 and s3).
    Deviation,
}

/// A benchmark.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum BenchKind {
    /// Path tracking on generated scenarios.
    Tracking,
}

/// Spline end conditions on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum SplineArg {
    /// Zero first derivative at both ends (toppra's choice).
    Clamped,
    /// Zero second derivative at both ends.
    Natural,
    /// Third derivative continuous at the second and second-to-last waypoints.
    NotAKnot,
}

/// Scalar choice on the command line.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ScalarArg {
    /// f32.
    F32,
    /// f64.
    F64,
}

impl From<ScalarArg> for ScalarKind {
    fn from(s: ScalarArg) -> Self {
        match s {
            ScalarArg::F32 => ScalarKind::F32,
            ScalarArg::F64 => ScalarKind::F64,
        }
    }
}

/// Entry point; returns the process exit status: 0, or [`Error::exit_status`] (2 bad input,
/// 3 infeasible, 4 solver failure). With `--json` the error is also printed on stdout as
/// `{"error": {"kind", "message", "exit_status"}}`.
pub fn main() -> i32 {
    let cli = Cli::parse();
    let json = cli.command.json();
    match run(cli) {
        Ok(()) | Err(Error::BrokenPipe) => 0,
        Err(e) => {
            eprintln!("error: {e}");
            if json {
                let v = json!({"error": {"kind": e.kind(), "message": e.to_string(), "exit_status": e.exit_status()}});
                let _ = emit(&format!("{v:#}\n"));
            }
            e.exit_status()
        }
    }
}

impl Command {
    /// The command's `--json` flag.
    fn json(&self) -> bool {
        match self {
            Command::Plan { json, .. }
            | Command::Inspect { json, .. }
            | Command::Dynamics { json, .. }
            | Command::Simulate { json, .. }
            | Command::Compare { json, .. }
            | Command::Analyze { json, .. }
            | Command::Demo { json, .. }
            | Command::Retime { json, .. }
            | Command::Bench { json, .. } => *json,
        }
    }
}

/// Names the scenario file in an error raised after the file was read.
fn in_file<T>(path: &Path, r: Result<T>) -> Result<T> {
    let file = path.display().to_string();
    r.map_err(|e| match e {
        Error::Input(m) if m.starts_with(&file) => Error::Input(m),
        Error::Input(m) => Error::Input(format!("{file}: {m}")),
        Error::Plan(m) => Error::Plan(format!("{file}: {m}")),
        Error::Planner(p @ (planner::PlanError::Solver(_) | planner::PlanError::Check { .. })) => {
            Error::Solver(format!("{file}: {p}"))
        }
        Error::Planner(p) => Error::Plan(format!("{file}: {p}")),
        other => other,
    })
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Plan { scenario, output, grid, scalar, json } => {
            in_file(&scenario, plan_cmd(&scenario, output.as_deref(), grid, scalar.into(), json))
        }
        Command::Inspect { table, json, csv } => inspect_cmd(&table, json, csv.as_deref()),
        Command::Dynamics { scenario, q, qd, qdd, true_model, json } => {
            in_file(&scenario, dynamics_cmd(&scenario, &q, qd, qdd, true_model, json))
        }
        Command::Simulate {
            scenario,
            controller,
            table,
            scalar,
            json,
            log,
            faults,
            target,
            firmware,
            adaptation,
            replan,
            lookahead,
            identify_at_start,
            replan_reserve,
            corrupt_every,
        } => {
            let board = (target == Target::Qemu).then_some(BoardChoice { firmware, corrupt_every });
            in_file(
                &scenario,
                simulate_cmd(
                    &scenario,
                    controller,
                    table.as_deref(),
                    scalar.map(Into::into),
                    json,
                    log.as_deref(),
                    faults,
                    board,
                    Overrides { adaptation, replan, lookahead, identify_at_start, replan_reserve },
                ),
            )
        }
        Command::Compare { scenario, out, json, faults } => {
            let sc = Scenario::load(&scenario)?;
            let (report, written) = match faults {
                Some(list) => {
                    let faults = parse_fault_list(&list)?;
                    let report = in_file(&scenario, crate::comparison::fault_table(&sc, &out, &faults))?;
                    (
                        report,
                        format!("fault table written to {}", out.join(&sc.name).join("faults.md").display()),
                    )
                }
                None => {
                    let report = in_file(&scenario, crate::comparison::compare(&sc, &out, None))?;
                    (report, format!("plots and summary written to {}", out.display()))
                }
            };
            if json {
                outln!(
                    "{}",
                    serde_json::to_string_pretty(&report.summaries).map_err(|e| Error::Io(e.to_string()))?
                );
            } else {
                out!("{}", report.markdown);
                outln!("{written}");
            }
            Ok(())
        }
        Command::Demo { out, json } => crate::comparison::demo(&out, json),
        Command::Bench {
            what: BenchKind::Tracking,
            seed,
            count,
            out,
            arms,
            observer,
            no_forward_only,
            no_state_scaled_braking,
            no_joint_space_transversal,
            adaptation,
            lookahead,
            replan,
            replan_speedup,
            brake_past_end,
            no_hold_scaled_feedback,
            no_free_joint_correction,
            start_when_holding_known,
            lead_correction,
            no_mid_tick_feedforward,
            no_transversal_rate,
            k_perp,
            identify_at_start,
            replan_reserve,
            replan_uncertainty,
            json,
        } => {
            let settings = crate::batch::Settings {
                arms,
                observer,
                forward_only: !no_forward_only,
                state_scaled_braking: !no_state_scaled_braking,
                joint_space_transversal: !no_joint_space_transversal,
                adaptation: adaptation.unwrap_or(crate::batch::Settings::default().adaptation),
                lookahead,
                replan: replan.unwrap_or(crate::batch::Settings::default().replan),
                replan_speedup,
                brake_past_end: brake_past_end.unwrap_or(crate::batch::Settings::default().brake_past_end),
                hold_scaled_feedback: !no_hold_scaled_feedback,
                correct_with_free_joints: !no_free_joint_correction,
                start_when_holding_known,
                correct_lead: lead_correction.unwrap_or(crate::batch::Settings::default().correct_lead),
                mid_tick_feedforward: !no_mid_tick_feedforward,
                transversal_rate: !no_transversal_rate,
                k_perp,
                identify_at_start: identify_at_start
                    .unwrap_or(crate::batch::Settings::default().identify_at_start),
                replan_reserve: replan_reserve.unwrap_or(crate::batch::Settings::default().replan_reserve),
                replan_uncertainty: replan_uncertainty
                    .unwrap_or(crate::batch::Settings::default().replan_uncertainty),
            };
            let (_, figures) = crate::batch::tracking(seed, count, settings, &out, !json)?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&figures).map_err(|e| Error::Io(e.to_string()))?);
            } else {
                out!("{}", figures.markdown());
                outln!("results, plots and scenario files written to {}", out.display());
            }
            Ok(())
        }
        Command::Retime {
            waypoints,
            ss,
            spline,
            vlim,
            alim,
            points,
            intervals,
            duration,
            solver,
            output,
            json,
        } => {
            let ends = match spline {
                SplineArg::Clamped => SplineEnds::Clamped,
                SplineArg::Natural => SplineEnds::Natural,
                SplineArg::NotAKnot => SplineEnds::NotAKnot,
            };
            let args = RetimeArgs { ss, ends, vlim, alim, points, intervals, duration, solver, output, json };
            retime_cmd(&waypoints, &args)
        }
        Command::Analyze { what: Analysis::Deviation, out, json, scenario } => {
            let paths = if scenario.is_empty() {
                vec![PathBuf::from("scenarios/s2-arcs-line.toml"), PathBuf::from("scenarios/s3-3d-arcs.toml")]
            } else {
                scenario
            };
            let scenarios = paths.iter().map(|p| Scenario::load(p)).collect::<Result<Vec<_>>>()?;
            let rows = crate::analysis::deviation_tradeoff(&scenarios, &out)?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&rows).map_err(|e| Error::Io(e.to_string()))?);
            } else {
                out!("{}", std::fs::read_to_string(out.join("tradeoff.md")).unwrap_or_default());
                outln!("table and plot written to {}", out.display());
            }
            Ok(())
        }
        Command::Analyze { what: Analysis::Transversal, out, json, .. } => {
            let r = crate::analysis::transversal(&out)?;
            if json {
                outln!("{}", serde_json::to_string_pretty(&r).map_err(|e| Error::Io(e.to_string()))?);
            } else {
                outln!("(56) against (53): largest difference {:.2e} m", r.eq56_max_error);
                outln!(
                    "(57) against (56): {:.2}% of max |δ| for a small deviation, {:.0}% for a large one",
                    r.eq57_small_relative_error * 100.0,
                    r.eq57_large_relative_error * 100.0
                );
                for (omega, d) in &r.figure3_late_deviation {
                    outln!("Figure 3, ω = {omega} rad/s: |r − R| ≤ {d:.4} over t ∈ [5, 10] s");
                }
                outln!("figure3, figure4 (PNG, SVG) and transversal.json written to {}", out.display());
            }
            Ok(())
        }
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

fn plan_cmd(
    path: &Path,
    output: Option<&Path>,
    grid: Option<usize>,
    scalar: ScalarKind,
    json: bool,
) -> Result<()> {
    let sc = Scenario::load(path)?;
    with_arm!(sc, arm => {
        let planned = pipeline::plan(&sc, arm, grid)?;
        let bytes = match scalar {
            ScalarKind::F32 => planned.table::<f32>(arm.fingerprint())?,
            ScalarKind::F64 => planned.table::<f64>(arm.fingerprint())?,
        };
        if let Some(o) = output {
            write_file(o, &bytes)?;
        }
        let p = &planned.plan;
        let peak_joint_speed: Vec<f64> = (0..sc.joints())
            .map(|i| planned.samples.iter().zip(&p.b).map(|(x, b)| (x.df[i] * b.max(0.0).sqrt()).abs()).fold(0.0, f64::max))
            .collect();
        let static_ratio = planned
            .samples
            .iter()
            .map(|x| {
                let g = arm.gravity(&x.q);
                (0..sc.joints()).map(|i| g[i].abs() / planned.limits.upper[i]).fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if json {
            let v = json!({
                "scenario": sc.name,
                "peak_gravity_torque_ratio": static_ratio,
                "planned_time_s": p.time,
                "grid_points": p.s.len(),
                "solve_time_ms": p.solve_seconds * 1e3,
                "iterations": p.iterations,
                "status": p.status,
                "max_dense_torque_ratio": planned.check.torque.ratio,
                "check": planned.check,
                "check_tolerance": pipeline::DENSE_TOLERANCE,
                "peak_joint_speed_rad_s": peak_joint_speed,
                "dense_points_per_interval": DENSE_POINTS,
                "tightenings": planned.tightenings,
                "variables": p.variables,
                "constraints": p.constraints,
                "path_length_m": planned.path.length(),
                "table_bytes": bytes.len(),
                "fingerprint": format!("{:#010x}", arm.fingerprint()),
                "table": output.map(|o| o.display().to_string()),
            });
            outln!("{v:#}");
        } else {
            outln!(
                "{}: planned time T = {:.4} s over s_f = {:.4} m ({} grid points, {} iterations, {:.1} ms, {}; worst dense |τ|/limit = {:.4})",
                sc.name,
                p.time,
                planned.path.length(),
                p.s.len(),
                p.iterations,
                p.solve_seconds * 1e3,
                p.status,
                planned.check.torque.ratio
            );
            if let Some(o) = output {
                outln!("table written to {} ({} bytes)", o.display(), bytes.len());
            }
        }
        Ok(())
    })
}

fn inspect_cmd(path: &Path, json: bool, csv: Option<&Path>) -> Result<()> {
    let bytes = std::fs::read(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    let fail = |e: ptvc_core::table::TableError| Error::Table(format!("{}: {e}", path.display()));
    let header = ptvc_core::table::Header::parse(&bytes).map_err(fail)?;
    let summary = match (header.scalar_bytes, header.joints) {
        (4, 2) => inspect_as::<f32, 2>(&bytes, csv).map_err(|e| e.map_table(fail))?,
        (8, 2) => inspect_as::<f64, 2>(&bytes, csv).map_err(|e| e.map_table(fail))?,
        (4, 3) => inspect_as::<f32, 3>(&bytes, csv).map_err(|e| e.map_table(fail))?,
        (8, 3) => inspect_as::<f64, 3>(&bytes, csv).map_err(|e| e.map_table(fail))?,
        _ => {
            // Let the validator say precisely what is wrong.
            let e =
                Table::<f32, 2>::from_bytes(&bytes).err().unwrap_or(ptvc_core::table::TableError::BadMagic);
            return Err(fail(e));
        }
    };
    if json {
        outln!("{summary:#}");
    } else {
        outln!(
            "{}: valid PTVC table, {} rows, {} joints, {}-byte scalars, s_f = {:.4} m, planned time {:.4} s, max ṡ {:.4} m/s, robot fingerprint {}",
            path.display(),
            summary["rows"],
            summary["joints"],
            summary["scalar_bytes"],
            summary["path_length_m"].as_f64().unwrap_or(f64::NAN),
            summary["planned_time_s"].as_f64().unwrap_or(f64::NAN),
            summary["max_s_dot"].as_f64().unwrap_or(f64::NAN),
            summary["fingerprint"].as_str().unwrap_or("?")
        );
        if let Some(c) = csv {
            outln!("rows written to {}", c.display());
        }
    }
    Ok(())
}

enum InspectError {
    Table(ptvc_core::table::TableError),
    Other(Error),
}

impl InspectError {
    fn map_table(self, f: impl FnOnce(ptvc_core::table::TableError) -> Error) -> Error {
        match self {
            InspectError::Table(t) => f(t),
            InspectError::Other(e) => e,
        }
    }
}

fn inspect_as<T: Real, const N: usize>(
    bytes: &[u8],
    csv: Option<&Path>,
) -> std::result::Result<serde_json::Value, InspectError> {
    let table = Table::<T, N>::from_bytes(bytes).map_err(InspectError::Table)?;
    let rows: Vec<_> = (0..table.rows()).filter_map(|k| table.row(k)).collect();
    let max_s_dot = rows.iter().map(|r| r.b.to_f64().sqrt()).fold(0.0, f64::max);
    if let Some(path) = csv {
        let mut text = String::from("s,b,a");
        for name in ["f", "df", "ddf"] {
            for i in 0..N {
                text += &format!(",{name}{}", i + 1);
            }
        }
        text += ",px,py,pz,tx,ty,tz,nx,ny,nz,bx,by,bz,kappa\n";
        for r in &rows {
            let mut vals: Vec<f64> = vec![r.s.to_f64(), r.b.to_f64(), r.a.to_f64()];
            vals.extend(r.f.iter().chain(r.df.iter()).chain(r.ddf.iter()).map(|x| x.to_f64()));
            let fr = &r.frame;
            vals.extend(
                r.p.iter()
                    .chain(fr.tangent.iter())
                    .chain(fr.normal.iter())
                    .chain(fr.binormal.iter())
                    .map(|x| x.to_f64()),
            );
            vals.push(fr.curvature.to_f64());
            text += &vals.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(",");
            text.push('\n');
        }
        write_file(path, text.as_bytes()).map_err(InspectError::Other)?;
    }
    Ok(json!({
        "valid": true,
        "rows": table.rows(),
        "joints": N,
        "scalar_bytes": T::BYTES,
        "path_length_m": table.path_length().to_f64(),
        "planned_time_s": experiment::table_time(&table),
        "max_s_dot": max_s_dot,
        "fingerprint": format!("{:#010x}", table.fingerprint()),
    }))
}

fn dynamics_cmd(
    path: &Path,
    q: &[f64],
    qd: Option<Vec<f64>>,
    qdd: Option<Vec<f64>>,
    true_model: bool,
    json: bool,
) -> Result<()> {
    let sc = Scenario::load(path)?;
    let n = sc.joints();
    let zeros = vec![0.0; n];
    let qd = qd.unwrap_or_else(|| zeros.clone());
    let qdd = qdd.unwrap_or(zeros);
    for (name, v) in [("--q", q), ("--qd", &qd[..]), ("--qdd", &qdd[..])] {
        if v.len() != n {
            return Err(Error::Input(format!(
                "{name} needs {n} values for a {:?}, got {}",
                sc.robot.kind,
                v.len()
            )));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::Input(format!("{name} has a value that is not finite")));
        }
    }
    let value = with_arm!(sc, arm => {
        let arm = if true_model { experiment::true_robot(&sc, &arm) } else { arm };
        dynamics_json(&arm, q, &qd, &qdd)
    });
    if json {
        outln!("{value:#}");
    } else {
        for key in ["tau", "mass_matrix", "coriolis_times_qd", "gravity", "position", "jacobian_position"] {
            outln!("{key:>18}: {}", value[key]);
        }
    }
    Ok(())
}

fn dynamics_json<A: Arm<N>, const N: usize>(
    arm: &A,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> serde_json::Value {
    let v = |x: &[f64]| SVector::<f64, N>::from_fn(|i, _| x[i]);
    let (q, qd, qdd) = (v(q), v(qd), v(qdd));
    let rows = |m: &dyn Fn(usize, usize) -> f64, r: usize, c: usize| -> Vec<Vec<f64>> {
        (0..r).map(|i| (0..c).map(|j| m(i, j)).collect()).collect()
    };
    let mass = arm.mass_matrix(&q);
    let jac = arm.position_jacobian(&q);
    json!({
        "q": q.as_slice(), "qd": qd.as_slice(), "qdd": qdd.as_slice(),
        "tau": arm.inverse_dynamics(&q, &qd, &qdd).as_slice(),
        "mass_matrix": rows(&|i, j| mass[(i, j)], N, N),
        "coriolis_times_qd": (arm.coriolis_matrix(&q, &qd) * qd).as_slice(),
        "gravity": arm.gravity(&q).as_slice(),
        "position": arm.tool_position(&q).as_slice(),
        "jacobian_position": rows(&|i, j| jac[(i, j)], 3, N),
    })
}

/// `all` or a comma-separated list of faults.
fn parse_fault_list(list: &str) -> Result<Vec<Fault>> {
    if list.trim() == "all" {
        return Ok(Fault::ALL.to_vec());
    }
    list.split(',').map(|f| f.parse::<Fault>().map_err(|e| Error::Input(e.to_string()))).collect()
}

/// Where `ptvc simulate` runs the core.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Target {
    /// In this process.
    Native,
    /// As firmware in QEMU (mps2-an386, Cortex-M4F), the plant over the board's UART.
    Qemu,
}

/// The board options of `ptvc simulate --target qemu`.
struct BoardChoice {
    firmware: Option<PathBuf>,
    corrupt_every: Option<u32>,
}

/// The `[controller]` keys `ptvc simulate` may override, each `None` to keep the scenario's.
struct Overrides {
    adaptation: Option<AdaptationSpec>,
    replan: Option<bool>,
    lookahead: Option<f64>,
    identify_at_start: Option<f64>,
    replan_reserve: Option<f64>,
}

impl Overrides {
    /// Sets the keys given, then checks the scenario as its file is checked (a hold < 0 or a
    /// reserve outside (0, 1] is refused with the key's name, as in the file).
    fn apply(&self, sc: &mut Scenario) -> Result<()> {
        let c = &mut sc.controller;
        if let Some(a) = self.adaptation {
            c.adaptation = a;
        }
        if let Some(r) = self.replan {
            c.replan = r;
        }
        if let Some(h) = self.lookahead {
            c.lookahead = Some(h);
        }
        if let Some(h) = self.identify_at_start {
            c.identify_at_start = h;
        }
        if let Some(r) = self.replan_reserve {
            c.replan_reserve = r;
        }
        sc.check().map_err(Error::Input)
    }
}

#[allow(clippy::too_many_arguments)]
fn simulate_cmd(
    path: &Path,
    controller: Controller,
    table: Option<&Path>,
    scalar: Option<ScalarKind>,
    json: bool,
    log: Option<&Path>,
    faults: Vec<Fault>,
    board: Option<BoardChoice>,
    overrides: Overrides,
) -> Result<()> {
    let mut sc = Scenario::load(path)?;
    overrides.apply(&mut sc)?;
    let table = match table {
        Some(t) => Some(std::fs::read(t).map_err(|e| Error::Io(format!("{}: {e}", t.display())))?),
        None => None,
    };
    let mut options = RunOptions { scalar, table, faults, board: None };
    if let Some(bytes) = &options.table {
        // A table fixes the scalar: follow it unless told otherwise.
        if options.scalar.is_none() {
            let header = ptvc_core::table::Header::parse(bytes)
                .map_err(|e| Error::Table(format!("table refused: {e}")))?;
            options.scalar = Some(if header.scalar_bytes == 8 { ScalarKind::F64 } else { ScalarKind::F32 });
        }
    }
    if let Some(b) = board {
        let scalar = match options.scalar.unwrap_or(sc.simulation.scalar) {
            ScalarKind::F32 => "f32",
            ScalarKind::F64 => "f64",
        };
        let robot = match sc.robot.kind {
            crate::scenario::RobotKind::Planar2 => "planar2".to_string(),
            crate::scenario::RobotKind::Anthropomorphic3 => "anthropomorphic3".to_string(),
            // A chain's board reads its model from the model sector (the experiment writes
            // the chain's image there); `scripts/firmware build` builds 5, 6 and 7 joints.
            crate::scenario::RobotKind::Urdf | crate::scenario::RobotKind::Dh => match sc.joints() {
                n @ 5..=7 => format!("chain{n}"),
                n => {
                    return Err(Error::Input(format!(
                        "the emulated board's firmware is built for chains of 5 to 7 joints, not {n}"
                    )))
                }
            },
        };
        options.board = Some(ptvc_sim_target::qemu::QemuOptions {
            firmware: b.firmware.unwrap_or_else(|| ptvc_sim_target::qemu::default_firmware(&robot, scalar)),
            defmt_log: None,
            corrupt_every: b.corrupt_every,
            model_image: None,
        });
    }
    let run = with_arm!(sc, arm => {
        let prep = experiment::prepare(&sc, arm)?;
        experiment::simulate(&prep, controller, &options)?
    });
    if let Some(l) = log {
        crate::experiment::write_log_csv(l, &run.log)?;
    }
    let s = &run.summary;
    if json {
        outln!("{}", serde_json::to_string_pretty(s).map_err(|e| Error::Io(e.to_string()))?);
    } else {
        outln!(
            "{} {}: finished {}, traversal {:.3} s (σ at s_f after {:.3} s; T = {:.3} s, t*_true = {:.3} s), path error max {:.2} mm rms {:.2} mm, torque violations {}, empty-bound ticks {}, clipped ticks {}, saturated {:.1}%",
            s.scenario,
            controller.label(),
            s.finished,
            s.traversal_time_s,
            s.path_time_s,
            s.planned_time_s,
            s.true_optimal_time_s,
            s.max_path_error_m * 1e3,
            s.rms_path_error_m * 1e3,
            s.torque_violations,
            s.empty_bound_ticks,
            s.clipped_ticks,
            s.saturated_share * 100.0
        );
        if !s.faults.is_empty() {
            outln!("faults: {}", s.faults.join(", "));
        }
        if let Some(why) = &s.stopped {
            outln!("{why}");
        }
        if let Some(b) = &s.board {
            outln!(
                "on the Cortex-M4F (QEMU): tick instructions median {:.0}, max {:.0}; samples lost on the link {}; stack {} B; re-planned rows {}, periods cut short by the deadline {}",
                b.tick_instructions_median,
                b.tick_instructions_max,
                b.missing_samples,
                b.stack_bytes,
                b.replan_rows,
                b.replan_deferred
            );
            if b.replan_rows == 0 && b.replan_deferred > 0 {
                outln!(
                    "warning: no re-planning row fit the board's deadline between ticks; it followed the table's nominal"
                );
            }
        }
    }
    Ok(())
}

/// The options of `ptvc retime`.
struct RetimeArgs {
    ss: Option<Vec<f64>>,
    ends: SplineEnds,
    vlim: Option<Vec<String>>,
    alim: Option<Vec<String>>,
    points: Option<usize>,
    intervals: Option<usize>,
    duration: Option<f64>,
    solver: Solver,
    output: Option<PathBuf>,
    json: bool,
}

/// Waypoint rows of a CSV (q1,…,qN per line; a header and `#` comments allowed).
fn read_waypoints(path: &Path) -> Result<Vec<Vec<f64>>> {
    let name = path.display().to_string();
    let text = if name == "-" {
        let mut t = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut t)
            .map_err(|e| Error::Io(format!("standard input: {e}")))?;
        t
    } else {
        std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{name}: {e}")))?
    };
    let mut rows = Vec::new();
    let mut header_allowed = true;
    for (no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first = std::mem::replace(&mut header_allowed, false);
        let values: std::result::Result<Vec<f64>, _> =
            line.split(',').map(|f| f.trim().parse::<f64>()).collect();
        match values {
            Ok(v) if v.iter().all(|x| x.is_finite()) => rows.push(v),
            Ok(_) => return Err(Error::Input(format!("{name}:{}: a value is not finite", no + 1))),
            Err(_) if first => {} // a header line
            Err(_) => return Err(Error::Input(format!("{name}:{}: not a number in `{line}`", no + 1))),
        }
    }
    let n = rows.first().map_or(0, Vec::len);
    if rows.len() < 2 || n == 0 {
        return Err(Error::Input(format!("{name}: needs at least 2 waypoints")));
    }
    if let Some(i) = rows.iter().position(|r| r.len() != n) {
        return Err(Error::Input(format!(
            "{name}: waypoint {} has {} joints, the first has {n}",
            i + 1,
            rows[i].len()
        )));
    }
    Ok(rows)
}

/// `V` → ±V and `LO:HI` → [LO, HI] per joint; one entry applies to every joint.
fn joint_bounds<const N: usize>(what: &str, spec: &[String]) -> Result<JointBounds<N>> {
    if spec.len() != 1 && spec.len() != N {
        return Err(Error::Input(format!("--{what} needs 1 or {N} values, has {}", spec.len())));
    }
    let parse = |t: &str| {
        t.trim().parse::<f64>().map_err(|_| Error::Input(format!("--{what}: `{t}` is not a number")))
    };
    let mut b = JointBounds { lower: SVector::zeros(), upper: SVector::zeros() };
    for i in 0..N {
        let item = &spec[if spec.len() == 1 { 0 } else { i }];
        let (lo, hi) = match item.split_once(':') {
            Some((lo, hi)) => (parse(lo)?, parse(hi)?),
            None => {
                let v = parse(item)?;
                (-v, v)
            }
        };
        if !(lo < 0.0 && hi > 0.0 && lo.is_finite() && hi.is_finite()) {
            return Err(Error::Input(format!(
                "--{what}: joint {} needs a range with lower < 0 < upper, got [{lo}, {hi}]",
                i + 1
            )));
        }
        b.lower[i] = lo;
        b.upper[i] = hi;
    }
    Ok(b)
}

fn retime_cmd(path: &Path, args: &RetimeArgs) -> Result<()> {
    let rows = read_waypoints(path)?;
    match rows[0].len() {
        1 => retime_n::<1>(path, &rows, args),
        2 => retime_n::<2>(path, &rows, args),
        3 => retime_n::<3>(path, &rows, args),
        4 => retime_n::<4>(path, &rows, args),
        5 => retime_n::<5>(path, &rows, args),
        6 => retime_n::<6>(path, &rows, args),
        7 => retime_n::<7>(path, &rows, args),
        n => Err(Error::Input(format!("{}: {n} joints; ptvc retimes up to 7", path.display()))),
    }
}

fn retime_n<const N: usize>(path: &Path, rows: &[Vec<f64>], args: &RetimeArgs) -> Result<()> {
    let name = path.display().to_string();
    let waypoints: Vec<SVector<f64, N>> = rows.iter().map(|r| SVector::from_column_slice(r)).collect();
    let n = waypoints.len();
    let ss = args.ss.clone().unwrap_or_else(|| vec![0.0, 1.0]);
    let s: Vec<f64> = match ss.len() {
        2 => (0..n).map(|i| ss[0] + (ss[1] - ss[0]) * i as f64 / (n - 1) as f64).collect(),
        k if k == n => ss.clone(),
        k => return Err(Error::Input(format!("--ss needs 2 values or one per waypoint ({n}), has {k}"))),
    };
    if s[0] != 0.0 {
        return Err(Error::Input(format!("--ss must start at 0, not {}", s[0])));
    }
    let curve =
        JointCurve::spline(&waypoints, &s, args.ends).map_err(|e| Error::Input(format!("{name}: {e}")))?;
    let intervals = match (args.points, args.intervals) {
        (Some(p), None) if p >= 2 => p - 1,
        (None, Some(k)) if k >= 1 => k,
        (None, None) => 100,
        _ => return Err(Error::Input("--points needs at least 2, --intervals at least 1".into())),
    };
    let grid: Vec<f64> = (0..=intervals).map(|k| curve.length() * k as f64 / intervals as f64).collect();
    let vlim = args.vlim.as_deref().map(|v| joint_bounds::<N>("vlim", v)).transpose()?;
    let alim = args.alim.as_deref().map(|v| joint_bounds::<N>("alim", v)).transpose()?;
    let r = pipeline::retime(&curve, &grid, vlim, alim, args.solver, args.duration).map_err(|e| match e {
        Error::Planner(p @ (planner::PlanError::Solver(_) | planner::PlanError::Check { .. })) => {
            Error::Solver(format!("{name}: {p}"))
        }
        Error::Planner(p) => Error::Plan(format!("{name}: {p}")),
        other => other,
    })?;
    let p = &r.plan;
    let mut t = 0.0;
    let mut csv = String::from("s,s_dot,s_ddot,t\n");
    let mut table = Vec::new();
    for k in 0..p.s.len() {
        if k > 0 {
            let v = p.b[k - 1].max(0.0).sqrt() + p.b[k].max(0.0).sqrt();
            t += if v > 0.0 { 2.0 * (p.s[k] - p.s[k - 1]) / v } else { 0.0 };
        }
        let a = p.a.get(k).copied().unwrap_or(0.0);
        csv += &format!("{:.17e},{:.17e},{:.17e},{:.17e}\n", p.s[k], p.b[k].max(0.0).sqrt(), a, t);
        table.push([p.s[k], p.b[k].max(0.0).sqrt(), a, t]);
    }
    if let Some(o) = &args.output {
        write_file(o, csv.as_bytes())?;
    }
    if args.json {
        let v = json!({
            "duration_s": p.time,
            "optimal_duration_s": r.optimal_time,
            "joints": N,
            "grid_points": p.s.len(),
            "solver": format!("{:?}", args.solver),
            "status": p.status,
            "solve_time_ms": p.solve_seconds * 1e3,
            "check": r.check,
            "check_tolerance": pipeline::DENSE_TOLERANCE,
            "tightenings": r.tightenings,
            "profile": table,
        });
        outln!("{v:#}");
    } else {
        outln!(
            "{name}: T = {:.9e} s ({} joints, {} grid points, {}; optimum {:.9e} s; worst limit ratio {:.7} on the dense check, {:.2} ms)",
            p.time,
            N,
            p.s.len(),
            p.status,
            r.optimal_time,
            r.check.worst().ratio,
            p.solve_seconds * 1e3
        );
        if let Some(o) = &args.output {
            outln!("profile written to {}", o.display());
        }
    }
    Ok(())
}
