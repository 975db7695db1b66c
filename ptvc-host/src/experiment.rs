//! Simulated runs of the paper's experiments (Section 7) and their measures (DESIGN §7):
//! the core ticks on the simulated board against the true robot, and every run is measured
//! against the exact Cartesian curve.

use crate::arm::Arm;
use crate::joint_path::Curve;
use crate::pipeline::{plan, plan_with_law, Planned};
use crate::planner::travel_time;
use crate::scenario::{AdaptationSpec, EmptyBounds, LimitLaw, ScalarKind, Scenario};
use crate::{Error, Result};
use nalgebra::SVector;
use ptvc_core::adaptation::Adaptation;
use ptvc_core::control::{EmptyBoundsRule, Gains, SigmaPolicy, TransversalGains};
use ptvc_core::limits::TorqueLimits;
use ptvc_core::replan::ReplanConfig;
use ptvc_core::robot::Robot;
use ptvc_core::supervision::SupervisionConfig;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Mode, Tracker, TrackerConfig};
use ptvc_core::Real;
use ptvc_sim_target::faults::Fault;
use ptvc_sim_target::RunSetup;
use serde::Serialize;
use std::path::Path;

/// The controller of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Controller {
    /// Path-tracking velocity control.
    Ptvc,
    /// Path-velocity control.
    Pvc,
    /// Trajectory tracking.
    Tt,
}

impl Controller {
    /// All three, in the order of the paper's comparisons.
    pub const ALL: [Controller; 3] = [Controller::Ptvc, Controller::Pvc, Controller::Tt];

    /// The core's mode.
    pub fn mode(self) -> Mode {
        match self {
            Controller::Ptvc => Mode::Ptvc,
            Controller::Pvc => Mode::Pvc,
            Controller::Tt => Mode::TrajectoryTracking,
        }
    }

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Controller::Ptvc => "ptvc",
            Controller::Pvc => "pvc",
            Controller::Tt => "tt",
        }
    }

    /// Name as in the paper.
    pub fn label(self) -> &'static str {
        match self {
            Controller::Ptvc => "PTVC",
            Controller::Pvc => "PVC",
            Controller::Tt => "trajectory tracking",
        }
    }
}

/// One control period of a run.
#[derive(Clone, Debug, Serialize)]
pub struct LogRow {
    /// Time (s).
    pub t: f64,
    /// σ (m).
    pub sigma: f64,
    /// σ̇ (m/s).
    pub sigma_dot: f64,
    /// σ̈ chosen (m/s²).
    pub sigma_ddot: f64,
    /// σ̈_min of (47) (m/s²).
    pub sigma_ddot_min: f64,
    /// σ̈_max of (47) (m/s²).
    pub sigma_ddot_max: f64,
    /// Nominal ṡ(σ) (m/s).
    pub s_dot_nominal: f64,
    /// γ.
    pub gamma: f64,
    /// True joint positions (rad).
    pub q: Vec<f64>,
    /// True joint velocities (rad/s).
    pub qd: Vec<f64>,
    /// Commanded torque (N m).
    pub tau: Vec<f64>,
    /// True actuator limit at this tick (N m, symmetric).
    pub tau_limit: Vec<f64>,
    /// True tool position (m).
    pub x: [f64; 3],
    /// Distance of the tool to the path (m).
    pub path_error: f64,
    /// The tool's orientation error (rad), where the path fixes the orientation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub orientation_error: Option<f64>,
    /// The σ̈ bounds of (47) were empty.
    pub bounds_empty: bool,
}

/// Measures of one run.
#[derive(Clone, Debug, Serialize)]
pub struct RunSummary {
    /// Scenario name.
    pub scenario: String,
    /// Controller.
    pub controller: Controller,
    /// A variant of the scenario, e.g. "plan at 90%" for a torque reserve.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,

    /// Scalar of the core.
    pub scalar: String,
    /// σ reached s_f and the robot came to rest.
    pub finished: bool,
    /// Time until σ reached s_f and every joint was at rest within the scenario's tolerance
    /// (s): the path traversed by the robot, not only by its reference.
    pub traversal_time_s: f64,
    /// Time until σ reached s_f (s); the robot may still be catching up.
    pub path_time_s: f64,
    /// Planned optimal time T with the nominal model (s).
    pub planned_time_s: f64,
    /// t*_true (s): the optimal time of the true robot under the true actuators' limit law
    /// (constant or velocity dependent), planned on the scenario's grid.
    pub true_optimal_time_s: f64,
    /// Largest distance of the tool to the path (m).
    pub max_path_error_m: f64,
    /// Largest orientation error of the tool (degrees), where the path fixes the orientation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_orientation_error_deg: Option<f64>,
    /// RMS orientation error of the tool (degrees), where the path fixes the orientation.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_orientation_error_deg: Option<f64>,
    /// Distance of the tool from the path's end point when the run ended (m).
    pub end_error_m: f64,
    /// RMS distance of the tool to the path (m).
    pub rms_path_error_m: f64,
    /// Ticks whose commanded torque lay outside that tick's true limits.
    pub torque_violations: u64,
    /// Ticks whose σ̈ bounds (47) were empty (PVC and PTVC only).
    pub empty_bound_ticks: u64,
    /// Ticks whose commanded torque was clipped to a limit.
    pub clipped_ticks: u64,
    /// Share of ticks with some joint at ≥ 95% of its limit.
    pub saturated_share: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Median wall time of one tick (ns), on this machine.
    pub tick_median_ns: u64,
    /// Faults injected (`NAME:PARAM`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<String>,
    /// Why the tracker stopped the robot before the end of the path, if it did (a latched
    /// fault), and when.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
    /// What the board reported, when the core ran as firmware in QEMU.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub board: Option<BoardFigures>,
    /// With adaptation: the parameters learnt, against the model's and the true robot's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adaptation: Option<ParameterEstimate>,
}

/// A run's figures from the firmware on the emulated Cortex-M4F.
#[derive(Clone, Debug, Serialize)]
pub struct BoardFigures {
    /// Median retired instructions of a tick on the board.
    pub tick_instructions_median: f64,
    /// Largest.
    pub tick_instructions_max: f64,
    /// Samples lost or corrupt on the link (each a missing sample for the core).
    pub missing_samples: u32,
    /// Deepest stack since reset (bytes).
    pub stack_bytes: u32,
    /// Work of re-planning done between ticks (rows, as `Tracker::background` counts them).
    pub replan_rows: u32,
    /// Periods whose re-planning the board's deadline cut short.
    pub replan_deferred: u32,
}

/// A run: its measures and its log.
#[derive(Clone, Debug)]
pub struct Run {
    /// Measures.
    pub summary: RunSummary,
    /// One row per tick.
    pub log: Vec<LogRow>,
}

/// The plans a scenario's runs share: nominal table and the true-model optimum.
#[derive(Clone, Debug)]
pub struct Prepared<A, const N: usize> {
    /// The scenario.
    pub scenario: Scenario,
    /// Nominal model.
    pub model: A,
    /// True robot.
    pub truth: A,
    /// Plan with the nominal model.
    pub planned: Planned<A, N>,
    /// t*_true.
    pub true_optimal_time: f64,
    /// The desired Cartesian curve, for measuring deviations.
    pub curve: Curve,
}

/// The true robot of a scenario: its links, masses and payload as the scenario says.
pub fn true_robot<A: Arm<N>, const N: usize>(scenario: &Scenario, model: &A) -> A {
    let tr = &scenario.true_robot;
    let base = match &tr.links {
        Some(links) => {
            let spec = crate::scenario::RobotSpec { links: links.clone(), ..scenario.robot.clone() };
            A::from_spec(&spec).unwrap_or(*model)
        }
        None => *model,
    };
    let base = match &tr.masses {
        Some(m) => base.with_masses(m),
        None => base,
    };
    // The scenario check refuses a payload for models that cannot carry one.
    match &tr.payload {
        Some(p) => base.with_payload(p.mass, &nalgebra::Vector3::from(p.offset)).unwrap_or(base),
        None => base,
    }
}

/// Plans a scenario with the nominal and with the true model.
pub fn prepare<A: Arm<N>, const N: usize>(scenario: &Scenario, model: A) -> Result<Prepared<A, N>> {
    let truth = true_robot(scenario, &model);
    let planned = plan(scenario, model, None)?;
    // t*_true: the optimum of the true robot under the true actuators' limit law (velocity
    // dependent ones by the sequential convex scheme), without a planning reserve.
    let mut physical = scenario.clone();
    physical.limits.plan_reserve = 1.0;
    let true_optimal_time = plan_with_law(&physical, truth, None, &scenario.limits.actuator)
        .map(|p| p.plan.time)
        .unwrap_or(f64::NAN);
    let curve = planned.path.curve(4000)?;
    Ok(Prepared { scenario: scenario.clone(), model, truth, planned, true_optimal_time, curve })
}

fn limit_law<T: Real, const N: usize>(law: &LimitLaw, factor: f64) -> TorqueLimits<T, N> {
    let v = |x: &[f64]| SVector::<T, N>::from_fn(|i, _| T::of(x[i] * factor));
    match law {
        LimitLaw::Constant { max } => TorqueLimits::Constant { lower: -v(max), upper: v(max) },
        LimitLaw::BackEmf { stall, slope } => TorqueLimits::BackEmf { stall: v(stall), slope: v(slope) },
    }
}

/// The actuators' limit law of a scenario (without trajectory tracking's margin).
pub fn actuator_limits<T: Real, const N: usize>(scenario: &Scenario) -> TorqueLimits<T, N> {
    limit_law(&scenario.limits.actuator, 1.0)
}

/// Rows the host's trackers can re-plan (`ptvc_core::Tracker`'s `P`): grids up to 4 095
/// intervals.
pub const REPLAN_ROWS: usize = 4096;

/// Tracker configuration of a scenario for a controller.
pub fn tracker_config<T: Real, const N: usize>(
    scenario: &Scenario,
    controller: Controller,
) -> TrackerConfig<T, N> {
    let c = &scenario.controller;
    let margin = if controller == Controller::Tt { scenario.limits.trajectory_tracking_margin } else { 1.0 };
    let mut cfg = TrackerConfig::paper(
        controller.mode(),
        T::of(c.k_perp),
        limit_law(&scenario.limits.actuator, margin),
    );
    cfg.gains = Gains::critically_damped(T::of(c.omega0));
    cfg.path_velocity.xi_sc = T::of(c.xi_sc);
    cfg.path_velocity.xi_fb = T::of(c.xi_fb);
    cfg.extensions.sigma = SigmaPolicy {
        empty_bounds: match c.empty_bounds {
            EmptyBounds::LeastViolation => EmptyBoundsRule::LeastViolation,
            EmptyBounds::ScaleFeedback => EmptyBoundsRule::ScaleFeedback,
        },
        trap_guard: c.trap_guard,
        forward_only: c.forward_only,
        state_scaled_braking: c.state_scaled_braking,
    };
    let sup = &scenario.supervision;
    let off_if_zero = |x: f64| (x > 0.0).then(|| T::of(x));
    cfg.extensions.disturbance_observer = off_if_zero(c.disturbance_observer);
    cfg.extensions.observer_in_tracking = c.observer_in_tracking;
    cfg.extensions.joint_space_transversal = c.joint_space_transversal;
    cfg.extensions.lookahead = off_if_zero(c.lookahead_horizon());
    cfg.extensions.brake_past_end = c.brake_past_end;
    cfg.extensions.hold_scaled_feedback = c.hold_scaled_feedback;
    cfg.extensions.correct_with_free_joints = c.correct_with_free_joints;
    cfg.extensions.identify_at_start = off_if_zero(c.identify_at_start);
    cfg.extensions.start_when_holding_known = c.ends_hold_when_holding_known();
    cfg.extensions.correct_lead = c.correct_lead;
    cfg.extensions.mid_tick_feedforward = c.mid_tick_feedforward;
    cfg.extensions.transversal_rate = c.transversal_rate;
    cfg.extensions.replan = c.replan.then(|| ReplanConfig {
        max_speedup: T::of(c.replan_speedup),
        reserve: T::of(c.replan_reserve),
        rows_per_period: c.replan_rows,
        uncertainty: T::of(c.replan_uncertainty),
    });
    cfg.extensions.adaptation.mode = match c.adaptation {
        AdaptationSpec::Off => Adaptation::Off,
        AdaptationSpec::Payload => Adaptation::Payload,
        AdaptationSpec::Full => Adaptation::Full,
    };
    cfg.supervision = SupervisionConfig {
        max_joint_speed: T::of(sup.max_joint_speed),
        consistency_tolerance: off_if_zero(sup.consistency_tolerance),
        consistency_ticks: sup.consistency_ticks,
        max_following_error: off_if_zero(sup.max_following_error),
        max_missing_samples: sup.max_missing_samples,
    };
    cfg.transversal = TransversalGains {
        k_perp: SVector::repeat(T::of(c.k_perp)),
        kappa_low: T::of(c.kappa_low),
        dls_threshold: T::of(c.dls_threshold),
        dls_damping: T::of(c.dls_damping),
        max_correction_rate: T::of(c.max_correction_rate),
    };
    cfg
}

/// Options of a run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Scalar of the core (the scenario's unless given).
    pub scalar: Option<ScalarKind>,
    /// Table bytes to track instead of the freshly planned table.
    pub table: Option<Vec<u8>>,
    /// Faults to inject, on top of the scenario's.
    pub faults: Vec<Fault>,
    /// Run the core as firmware on the emulated Cortex-M4F (QEMU), the plant over its UART,
    /// instead of in this process.
    pub board: Option<ptvc_sim_target::qemu::QemuOptions>,
}

/// The model's parameters θ (`ptvc_core::robot::Parameters`) as adaptation left them at the
/// end of a run, with the model's and the true robot's.
#[derive(Clone, Debug, Serialize)]
pub struct ParameterEstimate {
    /// θ̂ at the end of the run.
    pub estimate: Vec<f64>,
    /// θ of the model the run started from.
    pub model: Vec<f64>,
    /// θ of the true robot (with the run's payload fault).
    pub truth: Vec<f64>,
    /// The scale of each parameter (its unit of error).
    pub scales: Vec<f64>,
    /// Bit j set: θ_j belongs to the last link.
    pub last_link: u16,
    /// Rows of data used.
    pub updates: u32,
}

impl ParameterEstimate {
    /// Largest |θ̂_j − θ_j| / |θ_j| over the parameters in `mask` (true values not 0).
    pub fn relative_error(&self, mask: u16) -> f64 {
        (0..self.truth.len())
            .filter(|&j| mask & (1 << j) != 0 && self.truth[j] != 0.0)
            .map(|j| ((self.estimate[j] - self.truth[j]) / self.truth[j]).abs())
            .fold(0.0, f64::max)
    }
}

/// Simulates one controller on a prepared scenario.
pub fn simulate<A: Arm<N>, const N: usize>(
    prep: &Prepared<A, N>,
    controller: Controller,
    options: &RunOptions,
) -> Result<Run>
where
    A::F32: Robot<f32, N>,
{
    match options.scalar.unwrap_or(prep.scenario.simulation.scalar) {
        ScalarKind::F32 => {
            run_with::<f32, A::F32, A, N>(prep, prep.model.to_f32(), controller, options, "f32")
        }
        ScalarKind::F64 => run_with::<f64, A, A, N>(prep, prep.model, controller, options, "f64"),
    }
}

/// The board setup of a scenario's run: the true robot (with a payload fault applied), the
/// true limits (with trajectory tracking's margin), the scenario's rates, I/O and faults.
pub fn run_setup<A: Arm<N>, const N: usize>(
    scenario: &Scenario,
    truth: &A,
    controller: Controller,
    faults: &[Fault],
    planned_time: f64,
) -> RunSetup<A, N> {
    let sim = &scenario.simulation;
    let margin = if controller == Controller::Tt { scenario.limits.trajectory_tracking_margin } else { 1.0 };
    let mut truth = *truth;
    for f in faults {
        if let Fault::Payload { factor } = *f {
            let mut m = truth.masses();
            if let Some(last) = m.last_mut() {
                *last *= factor;
            }
            truth = truth.with_masses(&m);
        }
    }
    let period_ns = (1e9 / sim.control_rate_hz).round() as u32;
    RunSetup {
        truth,
        limits: limit_law::<f64, N>(&scenario.limits.actuator, margin),
        substeps: sim.substeps,
        period_ns,
        max_ticks: (sim.max_time_s / (f64::from(period_ns) * 1e-9)).ceil() as u64,
        quantised_io: sim.quantised_io,
        rest_tolerance: sim.rest_tolerance,
        end_tolerance: sim.end_tolerance,
        settle_time: sim.settle_time,
        faults: faults.to_vec(),
        // Timed faults strike at half the planned time.
        fault_time: 0.5 * planned_time,
    }
}

fn run_with<T, R, A, const N: usize>(
    prep: &Prepared<A, N>,
    model: R,
    controller: Controller,
    options: &RunOptions,
    scalar: &str,
) -> Result<Run>
where
    T: Real + serde::Serialize + serde::de::DeserializeOwned,
    R: Robot<T, N>,
    A: Arm<N>,
{
    let sc = &prep.scenario;
    let bytes = match &options.table {
        Some(b) => b.clone(),
        None => prep.planned.table::<T>(model.fingerprint())?,
    };
    let table = Table::<T, N>::from_bytes(&bytes).map_err(|e| Error::Table(format!("table refused: {e}")))?;
    let planned_time = table_time(&table);
    let cfg = tracker_config::<T, N>(sc, controller);
    let faults: Vec<Fault> = sc.simulation.faults.iter().chain(&options.faults).copied().collect();
    let setup = run_setup(sc, &prep.truth, controller, &faults, planned_time);
    let mut log = Vec::new();
    let observe = |s: &ptvc_sim_target::runner::Sample<'_, T, N>| {
        let d = s.record.command.diagnostics;
        log.push(LogRow {
            t: s.t,
            sigma: d.sigma.to_f64(),
            sigma_dot: d.sigma_dot.to_f64(),
            sigma_ddot: d.sigma_ddot.to_f64(),
            sigma_ddot_min: d.bounds.lower.to_f64().max(-1e9),
            sigma_ddot_max: d.bounds.upper.to_f64().min(1e9),
            s_dot_nominal: d.s_dot_nominal.to_f64(),
            gamma: d.gamma.to_f64(),
            q: s.q.iter().copied().collect(),
            qd: s.qd.iter().copied().collect(),
            tau: s.record.command.torque.iter().map(|x| x.to_f64()).collect(),
            tau_limit: s.upper_limit.iter().copied().collect(),
            x: [s.x.x, s.x.y, s.x.z],
            path_error: prep.curve.distance(&s.x),
            orientation_error: prep.planned.path.orientation_error(&s.q),
            bounds_empty: d.bounds_empty,
        });
    };
    let mut adaptation = None;
    let (outcome, board) = match &options.board {
        None => {
            let mut tracker = Tracker::<T, R, N, REPLAN_ROWS>::with_replanning(model, table, cfg)
                .map_err(|e| Error::Table(e.to_string()))?;
            let outcome = ptvc_sim_target::run(&mut tracker, &setup, observe);
            adaptation = tracker.estimator().map(|e| {
                let v = |p: &ptvc_core::robot::Parameters<T>| {
                    p.values[..p.len].iter().map(|x| x.to_f64()).collect()
                };
                let truth = setup.truth.parameters();
                ParameterEstimate {
                    estimate: v(e.estimate()),
                    model: v(e.nominal()),
                    truth: truth.values[..truth.len].to_vec(),
                    scales: e.nominal().scales[..e.nominal().len].iter().map(|x| x.to_f64()).collect(),
                    last_link: e.nominal().last_link,
                    updates: e.updates(),
                }
            });
            (outcome, None)
        }
        Some(board) => {
            let qemu = |e: ptvc_sim_target::qemu::QemuError| Error::Input(e.to_string());
            let mut board = board.clone();
            if board.model_image.is_none() {
                board.model_image = prep.model.board_image();
            }
            let mut remote =
                ptvc_sim_target::qemu::Remote::launch(&board, &bytes, table, cfg).map_err(qemu)?;
            let outcome = ptvc_sim_target::run(&mut remote, &setup, observe);
            let mut counts = remote.instructions();
            counts.sort_by(f64::total_cmp);
            let report = remote.finish().map_err(qemu)?;
            let figures = BoardFigures {
                tick_instructions_median: counts.get(counts.len() / 2).copied().unwrap_or(0.0),
                tick_instructions_max: counts.last().copied().unwrap_or(0.0),
                missing_samples: report.missing,
                stack_bytes: report.stack_bytes,
                replan_rows: report.background_rows,
                replan_deferred: report.background_deferred,
            };
            (outcome, Some(figures))
        }
    };
    let n = log.len().max(1) as f64;
    let max_err = log.iter().map(|r| r.path_error).fold(0.0, f64::max);
    let end_point = prep.curve.points(1).last().copied().unwrap_or_default();
    let end_error = log.last().map_or(f64::NAN, |r| (nalgebra::Vector3::from(r.x) - end_point).norm());
    let rms_err = (log.iter().map(|r| r.path_error * r.path_error).sum::<f64>() / n).sqrt();
    let angles: Vec<f64> = log.iter().filter_map(|r| r.orientation_error).collect();
    let orientation = (!angles.is_empty()).then(|| {
        let max = angles.iter().copied().fold(0.0, f64::max);
        (max, (angles.iter().map(|a| a * a).sum::<f64>() / angles.len() as f64).sqrt())
    });
    let summary = RunSummary {
        scenario: sc.name.clone(),
        controller,
        variant: (sc.limits.plan_reserve < 1.0)
            .then(|| format!("plan at {:.0}%", sc.limits.plan_reserve * 100.0)),
        scalar: scalar.to_string(),
        finished: outcome.finished_at.is_some(),
        traversal_time_s: outcome.finished_at.unwrap_or(f64::NAN),
        path_time_s: outcome.path_done_at.unwrap_or(f64::NAN),
        planned_time_s: planned_time,
        true_optimal_time_s: prep.true_optimal_time,
        max_path_error_m: max_err,
        max_orientation_error_deg: orientation.map(|(max, _)| max.to_degrees()),
        rms_orientation_error_deg: orientation.map(|(_, rms)| rms.to_degrees()),
        end_error_m: end_error,
        rms_path_error_m: rms_err,
        torque_violations: outcome.torque_violations,
        empty_bound_ticks: outcome.empty_bound_ticks,
        clipped_ticks: outcome.clipped_ticks,
        saturated_share: outcome.saturated_ticks as f64 / n,
        ticks: outcome.ticks,
        tick_median_ns: outcome.tick_median_ns(),
        faults: faults.iter().map(|f| f.to_string()).collect(),
        stopped: outcome.stopped.as_ref().map(|s| s.to_string()),
        board,
        adaptation,
    };
    Ok(Run { summary, log })
}

/// The planned time of a table: Σ 2Δs/(√b_k + √b_k+1).
pub fn table_time<T: Real, const N: usize>(table: &Table<'_, T, N>) -> f64 {
    let s: Vec<f64> = (0..table.rows()).filter_map(|k| table.s(k)).map(|x| x.to_f64()).collect();
    let b: Vec<f64> = (0..table.rows()).filter_map(|k| table.row(k)).map(|r| r.b.to_f64()).collect();
    travel_time(&s, &b)
}

/// The nominal time law of a plan: (t_k, s_k, ṡ_k) at the grid points (35).
pub fn nominal_time_law(planned_s: &[f64], b: &[f64]) -> Vec<(f64, f64, f64)> {
    let mut t = 0.0;
    let mut out = vec![(0.0, planned_s[0], b[0].max(0.0).sqrt())];
    for k in 0..planned_s.len() - 1 {
        let v = b[k].max(0.0).sqrt() + b[k + 1].max(0.0).sqrt();
        t += if v > 0.0 { 2.0 * (planned_s[k + 1] - planned_s[k]) / v } else { 0.0 };
        out.push((t, planned_s[k + 1], b[k + 1].max(0.0).sqrt()));
    }
    out
}

/// Writes a run's log as CSV.
pub fn write_log_csv(path: &Path, log: &[LogRow]) -> Result<()> {
    let mut text = String::new();
    let n = log.first().map_or(0, |r| r.q.len());
    text += "t,sigma,sigma_dot,sigma_ddot,sigma_ddot_min,sigma_ddot_max,s_dot_nominal,gamma";
    for name in ["q", "qd", "tau", "tau_limit"] {
        for i in 0..n {
            text += &format!(",{name}{}", i + 1);
        }
    }
    text += ",x1,x2,x3,path_error,bounds_empty\n";
    for r in log {
        let mut v = vec![
            r.t,
            r.sigma,
            r.sigma_dot,
            r.sigma_ddot,
            r.sigma_ddot_min,
            r.sigma_ddot_max,
            r.s_dot_nominal,
            r.gamma,
        ];
        v.extend(r.q.iter().chain(&r.qd).chain(&r.tau).chain(&r.tau_limit));
        v.extend(r.x);
        v.push(r.path_error);
        text += &v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(",");
        text += if r.bounds_empty { ",1\n" } else { ",0\n" };
    }
    std::fs::write(path, text).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}
