//! Simulated runs of the paper's experiments (Section 7) and their measures (DESIGN §7):
//! the core ticks on the simulated board against the true robot, and every run is measured
//! against the exact Cartesian curve.

use crate::arm::Arm;
use crate::joint_path::Curve;
use crate::pipeline::{plan, Planned};
use crate::planner::travel_time;
use crate::scenario::{EmptyBounds, LimitLaw, ScalarKind, Scenario};
use crate::{Error, Result};
use nalgebra::SVector;
use ptvc_core::control::TransversalGains;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::tracker::{EmptyBoundsRule, Mode, Status, Tracker, TrackerConfig};
use ptvc_core::Real;
use ptvc_sim_target::faults::{Fault, FaultySensors, IMPULSE_DURATION_S};
use ptvc_sim_target::io::{Encoders, IdealTorque, JointActuators, PwmTorque, SimDelay, SimPwm};
use ptvc_sim_target::{Board, Plant, TickRecord};
use serde::Serialize;
use std::cell::RefCell;
use std::rc::Rc;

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
    /// Optimal time with the true model, t*_true (s).
    pub true_optimal_time_s: f64,
    /// Largest distance of the tool to the path (m).
    pub max_path_error_m: f64,
    /// RMS distance of the tool to the path (m).
    pub rms_path_error_m: f64,
    /// Ticks whose commanded torque lay outside that tick's true limits.
    pub torque_violations: u64,
    /// Ticks whose σ̈ bounds (47) were empty, so τ was clipped.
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

/// The true robot of a scenario (its masses replaced).
pub fn true_robot<A: Arm<N>, const N: usize>(scenario: &Scenario, model: &A) -> A {
    match &scenario.true_robot.masses {
        Some(m) => model.with_masses(m),
        None => *model,
    }
}

/// Plans a scenario with the nominal and with the true model.
pub fn prepare<A: Arm<N>, const N: usize>(scenario: &Scenario, model: A) -> Result<Prepared<A, N>> {
    let truth = true_robot(scenario, &model);
    let planned = plan(scenario, model, None)?;
    let true_optimal_time = plan(scenario, truth, None).map(|p| p.plan.time).unwrap_or(f64::NAN);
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
    cfg.kp = SVector::repeat(T::of(c.omega0 * c.omega0));
    cfg.kv = SVector::repeat(T::of(2.0 * c.omega0));
    cfg.xi_sc = T::of(c.xi_sc);
    cfg.xi_fb = T::of(c.xi_fb);
    cfg.empty_bounds = match c.empty_bounds {
        EmptyBounds::LeastViolation => EmptyBoundsRule::LeastViolation,
        EmptyBounds::ScaleFeedback => EmptyBoundsRule::ScaleFeedback,
    };
    cfg.trap_guard = c.trap_guard;
    cfg.max_joint_speed = T::of(c.max_joint_speed);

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

fn run_with<T: Real, R: Robot<T, N>, A: Arm<N>, const N: usize>(
    prep: &Prepared<A, N>,
    model: R,
    controller: Controller,
    options: &RunOptions,
    scalar: &str,
) -> Result<Run> {
    let sc = &prep.scenario;
    let bytes = match &options.table {
        Some(b) => b.clone(),
        None => prep.planned.table::<T>(model.fingerprint())?,
    };
    let table = Table::<T, N>::from_bytes(&bytes).map_err(|e| Error::Table(format!("table refused: {e}")))?;
    let planned_time = table_time(&table);
    let start = table
        .row(0)
        .map(|r| SVector::<f64, N>::from_fn(|i, _| r.f[i].to_f64()))
        .unwrap_or_else(SVector::zeros);
    let cfg = tracker_config::<T, N>(sc, controller);
    let mut tracker = Tracker::new(model, table, cfg).map_err(|e| Error::Table(e.to_string()))?;

    let faults: Vec<Fault> = sc.simulation.faults.iter().chain(&options.faults).copied().collect();
    let margin = if controller == Controller::Tt { sc.limits.trajectory_tracking_margin } else { 1.0 };
    let true_limits = limit_law::<f64, N>(&sc.limits.actuator, margin);
    let mut truth = prep.truth;
    for f in &faults {
        if let Fault::Payload { factor } = *f {
            let mut m = truth.masses();
            if let Some(last) = m.last_mut() {
                *last *= factor;
            }
            truth = truth.with_masses(&m);
        }
    }
    let plant = Rc::new(RefCell::new(Plant::new(truth, true_limits, start, sc.simulation.substeps)));
    let period_ns = (1e9 / sc.simulation.control_rate_hz).round() as u32;
    let quantised = sc.simulation.quantised_io;
    let actuators: Box<dyn JointActuators<T, N>> = if quantised {
        let (_, hi) = true_limits.at(&SVector::zeros());
        let channels: [SimPwm<A, N>; N] = std::array::from_fn(|i| SimPwm::new(plant.clone(), i, hi[i]));
        Box::new(PwmTorque::new(channels, std::array::from_fn(|i| hi[i])))
    } else {
        Box::new(IdealTorque::new(plant.clone()))
    };
    let mut board = Board {
        sensors: FaultySensors::new(Encoders::new(plant.clone(), quantised), &faults),
        actuators: BoxedActuators(actuators),
        delay: SimDelay::new(plant.clone()),
        period_ns,
    };
    let dt = f64::from(period_ns) * 1e-9;
    let max_ticks = (sc.simulation.max_time_s / dt).ceil() as u64;
    let mut log = Vec::new();
    let mut violations = 0u64;
    let mut saturated = 0u64;
    let mut tick_ns = Vec::new();
    let mut finished_at: Option<f64> = None;
    let mut path_done_at: Option<f64> = None;
    let rest = sc.simulation.rest_tolerance;
    // Faults strike at half the planned time.
    let fault_time = 0.5 * planned_time;
    let mut stopped = None;
    let blocked = std::cell::Cell::new(None::<f64>);
    let mut observe = |rec: &TickRecord<T, N>, tracker: &Tracker<'_, T, R, N>| -> bool {
        let p = plant.borrow();
        let t = rec.tick as f64 * dt;
        let tau: Vec<f64> = rec.command.torque.iter().map(|x| x.to_f64()).collect();
        // Against the limits the actuators have now (a limit drop changes them).
        let (lo, hi) = p.limits.at(&p.qd);
        let slack = 1e-5;
        let violated = (0..N).any(|i| {
            tau[i] > hi[i] + slack * hi[i].abs().max(1.0) || tau[i] < lo[i] - slack * lo[i].abs().max(1.0)
        });
        violations += u64::from(violated);
        saturated += u64::from((0..N).any(|i| tau[i].abs() >= 0.95 * hi[i].abs().max(lo[i].abs())));
        tick_ns.push(rec.tick_ns);
        let x = prep.truth.tool_position(&p.q);
        let d = rec.command.diagnostics;
        log.push(LogRow {
            t,
            sigma: d.sigma.to_f64(),
            sigma_dot: d.sigma_dot.to_f64(),
            sigma_ddot: d.sigma_ddot.to_f64(),
            sigma_ddot_min: d.bounds.lower.to_f64().max(-1e9),
            sigma_ddot_max: d.bounds.upper.to_f64().min(1e9),
            s_dot_nominal: d.s_dot_nominal.to_f64(),
            gamma: d.gamma.to_f64(),
            q: p.q.iter().copied().collect(),
            qd: p.qd.iter().copied().collect(),
            tau,
            tau_limit: hi.iter().copied().collect(),
            x: [x.x, x.y, x.z],
            path_error: prep.curve.distance(&x),
            bounds_empty: d.bounds_empty,
        });
        if rec.command.status == Status::Finished {
            path_done_at = Some(t + dt);
        }
        let at_rest = p.qd.iter().all(|v| v.abs() < rest);
        if matches!(rec.command.status, Status::Finished | Status::Holding) && at_rest {
            finished_at = Some(t);
            return false;
        }
        if rec.command.status == Status::Stopped && at_rest {
            stopped = Some(format!(
                "stopped at rest at t = {t:.3} s, σ = {:.3} m: the new limits cannot hold the robot at s = {:.3} m",
                d.sigma.to_f64(),
                blocked.get().unwrap_or(f64::NAN)
            ));
            return false;
        }
        if let (Some(fault), true) = (tracker.latched_fault(), at_rest) {
            stopped =
                Some(format!("stopped at rest at t = {t:.3} s, σ = {:.3} m: {fault}", d.sigma.to_f64()));
            return false;
        }
        true
    };
    let mut limits_dropped = false;
    let mut ticks = max_ticks;
    for tick in 0..max_ticks {
        let t = tick as f64 * dt;
        let struck = t >= fault_time;
        for f in &faults {
            match *f {
                Fault::LimitDrop { factor } if struck && !limits_dropped => {
                    // The drive derates and reports it; the firmware passes it on.
                    plant.borrow_mut().limits = true_limits.scaled(factor);
                    let stop = tracker
                        .set_limits(cfg.limits.scaled(T::of(factor)))
                        .map_err(|e| Error::Input(format!("limit drop refused: {e}")))?;
                    blocked.set(stop.map(|s| s.to_f64()));
                    limits_dropped = true;
                }
                Fault::Impulse { force } => {
                    let on = struck && t < fault_time + IMPULSE_DURATION_S;
                    let external = if on {
                        tool_force_torque(&*plant.borrow(), &tracker, force)
                    } else {
                        SVector::zeros()
                    };
                    plant.borrow_mut().external = external;
                }
                Fault::StuckEncoder { .. } => board.sensors.stuck_now = struck,
                _ => {}
            }
        }
        let rec = board.step(&mut tracker, tick);
        let go_on = observe(&rec, &tracker);
        board.wait();
        if !go_on {
            ticks = tick + 1;
            break;
        }
    }
    let n = log.len().max(1) as f64;
    let max_err = log.iter().map(|r| r.path_error).fold(0.0, f64::max);
    let rms_err = (log.iter().map(|r| r.path_error * r.path_error).sum::<f64>() / n).sqrt();
    tick_ns.sort_unstable();
    let summary = RunSummary {
        scenario: sc.name.clone(),
        controller,
        variant: (sc.limits.plan_reserve < 1.0)
            .then(|| format!("plan at {:.0}%", sc.limits.plan_reserve * 100.0)),

        scalar: scalar.to_string(),
        finished: finished_at.is_some(),
        traversal_time_s: finished_at.unwrap_or(f64::NAN),
        path_time_s: path_done_at.unwrap_or(f64::NAN),
        planned_time_s: planned_time,
        true_optimal_time_s: prep.true_optimal_time,
        max_path_error_m: max_err,
        rms_path_error_m: rms_err,
        torque_violations: violations,
        // (Only PVC and PTVC decide σ̈ from (47); trajectory tracking never reports empty bounds.)
        clipped_ticks: log.iter().filter(|r| r.bounds_empty).count() as u64,
        saturated_share: saturated as f64 / n,
        ticks,
        tick_median_ns: tick_ns.get(tick_ns.len() / 2).copied().unwrap_or(0),
        faults: faults.iter().map(|f| f.to_string()).collect(),
        stopped,
    };
    Ok(Run { summary, log })
}

/// Joint torque Jᵀ F of a force `force` (N) on the tool along the path normal at the
/// tracker's σ (the first row's normal at or before σ).
fn tool_force_torque<T: Real, R: Robot<T, N>, A: Robot<f64, N>, const N: usize>(
    plant: &Plant<A, N>,
    tracker: &Tracker<'_, T, R, N>,
    force: f64,
) -> SVector<f64, N> {
    let table = tracker.table();
    let sigma = tracker.sigma();
    let k = (0..table.rows()).take_while(|&k| table.s(k).is_some_and(|s| s <= sigma)).last().unwrap_or(0);
    let normal = table.row(k).map_or(nalgebra::Vector3::z(), |r| {
        let n = r.frame.normal;
        nalgebra::Vector3::new(n.x.to_f64(), n.y.to_f64(), n.z.to_f64())
    });
    plant.robot.position_jacobian(&plant.q).transpose() * (normal * force)
}

struct BoxedActuators<T: Real, const N: usize>(Box<dyn JointActuators<T, N>>);

impl<T: Real, const N: usize> JointActuators<T, N> for BoxedActuators<T, N> {
    fn apply(&mut self, torque: &SVector<T, N>) {
        self.0.apply(torque)
    }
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
