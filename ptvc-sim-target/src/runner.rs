//! One run of the simulated board, start to end: the board assembled around a tracker and a
//! plant (ideal or fixed-point I/O), the fault schedule (limit drop reported to the tracker,
//! impulse, stuck encoder, sensor noise and delay), and the measures every experiment uses —
//! torque violations against the limits of the moment, saturation share, empty-bound and
//! clipped ticks, when the path and the robot finished, why a run stopped early. What the
//! caller measures against its own desired curve it does in `observe`.

use crate::board::{Board, TickRecord};
use crate::controller::Controller;
use crate::faults::{Fault, FaultySensors, IMPULSE_DURATION_S};
use crate::io::{Encoders, IdealTorque, JointActuators, PwmTorque, SharedPlant, SimDelay, SimPwm};
use crate::plant::Plant;
use nalgebra::{SVector, Vector3};
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::Robot;
use ptvc_core::tracker::Status;
use ptvc_core::Real;
use std::cell::RefCell;
use std::fmt;
use std::rc::Rc;

/// Everything about a run but the tracker.
#[derive(Clone, Debug)]
pub struct RunSetup<P, const N: usize> {
    /// The true robot (model errors and a payload already applied).
    pub truth: P,
    /// The true actuator limits (the plant saturates at them).
    pub limits: TorqueLimits<f64, N>,
    /// RK4 sub-steps of the plant per control period.
    pub substeps: usize,
    /// Control period (ns).
    pub period_ns: u32,
    /// Give up after this many periods.
    pub max_ticks: u64,
    /// Quantise encoders (16.16) and duty cycles (0.16) like the firmware's I/O.
    pub quantised_io: bool,
    /// "At rest": every |q̇_i| below this (rad/s).
    pub rest_tolerance: f64,
    /// "Finished": at rest *and* the tool within this distance of the path's end point (the
    /// last table row's p) (m); ∞ to ask only for rest.
    pub end_tolerance: f64,
    /// How long after σ reached s_f the robot may take to settle there (s); a run that has not
    /// finished by then ends unfinished.
    pub settle_time: f64,
    /// Faults to inject. `Payload` is a change of the true robot: apply it to `truth`.
    pub faults: Vec<Fault>,
    /// When the timed faults strike (s).
    pub fault_time: f64,
}

/// Why a run ended before the robot finished the path.
#[derive(Clone, Debug, PartialEq)]
pub enum Stop {
    /// New limits blocked the path: the tracker braked and stopped at rest short of s_f.
    Blocked {
        /// When the robot was at rest (s).
        t: f64,
        /// σ there (m).
        sigma: f64,
        /// The s the new limits cannot hold (m).
        blocked_at: f64,
    },
    /// A latched fault: the tracker held the robot, now at rest.
    Fault {
        /// When the robot was at rest (s).
        t: f64,
        /// σ there (m).
        sigma: f64,
        /// The fault.
        fault: ptvc_core::tracker::TickFault,
    },
}

impl fmt::Display for Stop {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Stop::Blocked { t, sigma, blocked_at } => write!(
                f,
                "stopped at rest at t = {t:.3} s, σ = {sigma:.3} m: the new limits cannot hold the robot at s = {blocked_at:.3} m"
            ),
            Stop::Fault { t, sigma, fault } => {
                write!(f, "stopped at rest at t = {t:.3} s, σ = {sigma:.3} m: {fault}")
            }
        }
    }
}

/// What one period looked like from outside the tracker.
#[derive(Clone, Copy, Debug)]
pub struct Sample<'r, T: Real, const N: usize> {
    /// Time at the start of the period (s).
    pub t: f64,
    /// The board's record: measurement, command, fault, wall time.
    pub record: &'r TickRecord<T, N>,
    /// True joint positions (rad).
    pub q: SVector<f64, N>,
    /// True joint velocities (rad/s).
    pub qd: SVector<f64, N>,
    /// True tool position (m).
    pub x: Vector3<f64>,
    /// The true upper limit of each joint at this state (N m).
    pub upper_limit: SVector<f64, N>,
}

/// The measures of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Periods run.
    pub ticks: u64,
    /// When σ reached s_f and every joint was at rest (s); `None` if never.
    pub finished_at: Option<f64>,
    /// When σ reached s_f (s), at rest or not.
    pub path_done_at: Option<f64>,
    /// Why the run ended early, if it did.
    pub stopped: Option<Stop>,
    /// Ticks whose commanded torque lay outside that tick's true limits.
    pub torque_violations: u64,
    /// Ticks with some joint at ≥ 95% of its limit.
    pub saturated_ticks: u64,
    /// Ticks whose σ̈ bounds (47) were empty.
    pub empty_bound_ticks: u64,
    /// Ticks whose commanded torque was clipped to a limit.
    pub clipped_ticks: u64,
    /// Ticks the tracker refused its input (safe command applied).
    pub refused_ticks: u64,
    /// Wall time of every tick call (ns).
    pub tick_ns: Vec<u64>,
}

impl Outcome {
    /// The median wall time of a tick (ns).
    pub fn tick_median_ns(&self) -> u64 {
        let mut t = self.tick_ns.clone();
        t.sort_unstable();
        t.get(t.len() / 2).copied().unwrap_or(0)
    }
}

/// A board on `plant` with the I/O of `setup`: encoders behind the sensor faults, ideal or
/// PWM torque actuators, the plant's timer.
pub type SimBoard<P, T, const N: usize> =
    Board<FaultySensors<Encoders<P, N>, T, N>, Box<dyn JointActuators<T, N>>, SimDelay<P, N>>;

/// Assembles the board of `setup` around a fresh plant at rest at `start`.
pub fn assemble<T: Real, P: Robot<f64, N> + Clone + 'static, const N: usize>(
    setup: &RunSetup<P, N>,
    start: SVector<f64, N>,
) -> (SimBoard<P, T, N>, SharedPlant<P, N>) {
    let plant = Rc::new(RefCell::new(Plant::new(setup.truth.clone(), setup.limits, start, setup.substeps)));
    let actuators: Box<dyn JointActuators<T, N>> = if setup.quantised_io {
        let (_, hi) = setup.limits.at(&SVector::zeros());
        let channels: [SimPwm<P, N>; N] = std::array::from_fn(|i| SimPwm::new(plant.clone(), i, hi[i]));
        Box::new(PwmTorque::new(channels, std::array::from_fn(|i| hi[i])))
    } else {
        Box::new(IdealTorque::new(plant.clone()))
    };
    let board = Board {
        sensors: FaultySensors::new(Encoders::new(plant.clone(), setup.quantised_io), &setup.faults),
        actuators,
        delay: SimDelay::new(plant.clone()),
        period_ns: setup.period_ns,
    };
    (board, plant)
}

/// Runs `tracker` on the board of `setup` until the robot is at rest at the end of the path,
/// or stopped at rest, or `max_ticks`; `observe` sees every period. Returns the measures.
pub fn run<T, C, P, const N: usize>(
    tracker: &mut C,
    setup: &RunSetup<P, N>,
    mut observe: impl FnMut(&Sample<'_, T, N>),
) -> Outcome
where
    T: Real,
    C: Controller<T, N>,
    P: Robot<f64, N> + Clone + 'static,
{
    let start = tracker.table().row(0).map_or(SVector::zeros(), |r| r.f.map(|x| x.to_f64()));
    let (mut board, plant) = assemble::<T, P, N>(setup, start);
    let dt = f64::from(setup.period_ns) * 1e-9;
    let mut out = Outcome {
        ticks: setup.max_ticks,
        finished_at: None,
        path_done_at: None,
        stopped: None,
        torque_violations: 0,
        saturated_ticks: 0,
        empty_bound_ticks: 0,
        clipped_ticks: 0,
        refused_ticks: 0,
        tick_ns: Vec::new(),
    };
    let mut limits_dropped = false;
    let mut blocked = None::<f64>;
    let table = tracker.table();
    let end_point = table.row(table.rows() - 1).map_or(Vector3::zeros(), |r| r.p.map(|x| x.to_f64()));
    for tick in 0..setup.max_ticks {
        let t = tick as f64 * dt;
        let struck = t >= setup.fault_time;
        for f in &setup.faults {
            match *f {
                Fault::LimitDrop { factor } if struck && !limits_dropped => {
                    // The drive derates and reports it; the firmware passes it on.
                    plant.borrow_mut().limits = setup.limits.scaled(factor);
                    let new = tracker.config().limits.scaled(T::of(factor));
                    blocked = tracker.set_limits(new).ok().flatten().map(|s| s.to_f64());
                    limits_dropped = true;
                }
                Fault::Impulse { force } => {
                    let on = struck && t < setup.fault_time + IMPULSE_DURATION_S;
                    let external = if on {
                        tool_force_torque(&plant.borrow(), tracker, force)
                    } else {
                        SVector::zeros()
                    };
                    plant.borrow_mut().external = external;
                }
                Fault::StuckEncoder { .. } => board.sensors.stuck_now = struck,
                _ => {}
            }
        }
        let rec = board.step(tracker, tick);
        let go_on = {
            let p = plant.borrow();
            let tau = rec.command.torque.map(|x| x.to_f64());
            // Against the limits the actuators have now (a limit drop changes them).
            let (lo, hi) = p.limits.at(&p.qd);
            let slack = 1e-5;
            let violated = (0..N).any(|i| {
                tau[i] > hi[i] + slack * hi[i].abs().max(1.0) || tau[i] < lo[i] - slack * lo[i].abs().max(1.0)
            });
            out.torque_violations += u64::from(violated);
            out.saturated_ticks +=
                u64::from((0..N).any(|i| tau[i].abs() >= 0.95 * hi[i].abs().max(lo[i].abs())));
            let d = rec.command.diagnostics;
            out.empty_bound_ticks += u64::from(d.bounds_empty);
            out.clipped_ticks += u64::from(d.torque_clipped);
            out.refused_ticks += u64::from(rec.fault.is_some());
            out.tick_ns.push(rec.tick_ns);
            observe(&Sample {
                t,
                record: &rec,
                q: p.q,
                qd: p.qd,
                x: setup.truth.tool_position(&p.q),
                upper_limit: hi,
            });
            if rec.command.status == Status::Finished {
                out.path_done_at = Some(t + dt);
            }
            let at_rest = p.qd.iter().all(|v| v.abs() < setup.rest_tolerance);
            let sigma = d.sigma.to_f64();
            let settled = (s_x(&setup.truth, &p.q) - end_point).norm() <= setup.end_tolerance;
            let late = out.path_done_at.is_some_and(|done| t >= done + setup.settle_time);
            match rec.command.status {
                Status::Finished | Status::Holding if at_rest && settled => {
                    out.finished_at = Some(t);
                    false
                }
                Status::Finished | Status::Holding if late => false,
                Status::Stopped if at_rest => {
                    out.stopped = Some(Stop::Blocked { t, sigma, blocked_at: blocked.unwrap_or(f64::NAN) });
                    false
                }
                _ => match tracker.latched_fault() {
                    Some(fault) if at_rest => {
                        out.stopped = Some(Stop::Fault { t, sigma, fault });
                        false
                    }
                    _ => true,
                },
            }
        };
        board.wait();
        if !go_on {
            out.ticks = tick + 1;
            break;
        }
    }
    out
}

fn s_x<P: Robot<f64, N>, const N: usize>(robot: &P, q: &SVector<f64, N>) -> Vector3<f64> {
    robot.tool_position(q)
}

/// Joint torque Jᵀ F of a force `force` (N) on the tool along the path normal at the
/// tracker's σ (the normal of the row at or before σ).
fn tool_force_torque<T: Real, C: Controller<T, N>, P: Robot<f64, N>, const N: usize>(
    plant: &Plant<P, N>,
    tracker: &C,
    force: f64,
) -> SVector<f64, N> {
    let table = tracker.table();
    let sigma = tracker.sigma();
    let k = (0..table.rows()).take_while(|&k| table.s(k).is_some_and(|s| s <= sigma)).last().unwrap_or(0);
    let normal = table.row(k).map_or(Vector3::z(), |r| r.frame.normal.map(|x| x.to_f64()));
    plant.robot.position_jacobian(&plant.q).transpose() * (normal * force)
}
