//! Runs one scenario × mode × scalar on the simulated board, for counting the instructions of
//! `Tracker::tick` under callgrind (`scripts/tick-instructions`); prints the number of ticks.
//! First `tick_count --plan DIR` writes the tables, so that planning stays out of the count;
//! then `tick_count DIR s1-circle ptvc f32`. The mode `floor` runs PTVC and, at every tick's
//! measurement, also calls [`floor_law`]: the computed-torque law (36) alone, M, C q̇ + G and
//! the matrix-vector work, which is what the tick is compared with. The modes `worst-*` tick
//! one adversarial state many times (see [`Case`]), each time from the same tracker state,
//! through [`counted_tick`].
//!
//! With a fifth argument `qemu` the same runs and states go to the firmware on the emulated
//! Cortex-M4F (`ptvc_sim_target::qemu`, the ELF `scripts/firmware build` wrote), which
//! measures every tick itself; the example then prints the instructions per tick
//! (`scripts/firmware cycles`).

use nalgebra::SVector;
use ptvc_core::control::{computed_torque, Gains, Reference};
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Tracker};
use ptvc_core::Real;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::experiment::{run_setup, table_time, tracker_config, true_robot, Controller, REPLAN_ROWS};
use ptvc_host::pipeline;
use ptvc_host::scenario::{RobotKind, Scenario};
use ptvc_sim_target::qemu::{default_firmware, QemuOptions, Remote};
use ptvc_sim_target::runner::{self, RunSetup};
use ptvc_sim_target::Controller as _;
use std::path::Path;

fn scenario(name: &str) -> Scenario {
    Scenario::load(Path::new(&format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR")))).unwrap()
}

/// The floor: dynamics and (36) at one measured state, the references taken as the measured
/// ones. Never inlined, so that callgrind can count it on its own.
#[inline(never)]
fn floor_law<T: Real, R: Robot<T, N>, const N: usize>(model: &R, m: &Measurement<T, N>) -> SVector<T, N> {
    let gains = Gains::critically_damped(T::of(8.0));
    let d = model.dynamics(&m.q, &m.qd);
    computed_torque(&d, m, &Reference { q: m.q, qd: m.qd, qdd: m.qd }, &gains)
}

/// The adversarial states of the worst-case search, each built from a state in the middle of
/// a real PTVC run.
#[derive(Clone, Copy, PartialEq)]
enum Case {
    /// The state as measured.
    Typical,
    /// A long period (dt such that σ moves over 8 rows): the cursor walks its 4 rows, then
    /// bisects, and builds a new interval.
    CursorJump,
    /// Joint speeds at 90% of the plausibility bound against the path: the feedback cannot
    /// fit, (47) is empty, the exact LP of the feedback scale runs and fails, and the
    /// least-violation rule decides.
    Saturated,
    /// The last joint at 1e-4 rad (elbow stretched): the Jacobian is singular and the damped
    /// least-squares inverse is active.
    Singular,
    /// All three at once.
    All,
}

/// The board setup of the scenario's own runs (`ptvc simulate`): its true robot, its true
/// limits (trajectory tracking's margin included), its I/O.
fn setup<T: Real, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: &A,
    table: &Table<'_, T, N>,
    c: Controller,
) -> RunSetup<A, N> {
    run_setup(sc, &true_robot(sc, arm), c, &[], table_time(table))
}

/// One counted tick (never inlined, so callgrind counts only these calls).
#[inline(never)]
fn counted_tick<T: Real, R: Robot<T, N>, const N: usize, const P: usize>(
    tracker: &mut Tracker<'_, T, R, N, P>,
    m: &Measurement<T, N>,
    dt: T,
) -> bool {
    tracker.tick(m, dt).is_ok()
}

const REPS: u64 = 200;

/// The tracker configuration of the worst-case search: the scenario's PTVC, with the sensor
/// consistency check running (and counted) but not latching on the adversarial states, whose
/// q and q̇ are deliberately unrelated, and likewise the following-error check (the singular
/// case moves q far from the path).
fn worst_config<T: Real, const N: usize>(sc: &Scenario) -> ptvc_core::tracker::TrackerConfig<T, N> {
    let mut cfg = tracker_config::<T, N>(sc, Controller::Ptvc);
    cfg.supervision.consistency_ticks = u32::MAX;
    cfg.supervision.max_following_error = Some(T::of(1e9));
    cfg
}

/// Runs `tracker` on the scenario's board to 40% of the path, then builds the adversarial
/// state of `case` from the last measurement and ticks it once (uncounted, so that the
/// plausibility check's jump test against the previous sample passes for the counted ones).
/// Returns the state and its period.
fn adversarial<T: Real, C: ptvc_sim_target::Controller<T, N>, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: &A,
    tracker: &mut C,
    case: Case,
) -> (Measurement<T, N>, T) {
    let table = tracker.table();
    let (rows, length, df) = (table.rows(), table.path_length(), table.row(0).unwrap().df);
    let setup = setup(sc, arm, &table, Controller::Ptvc);
    let start = table.row(0).map(|r| r.f.map(|x| x.to_f64())).unwrap();
    let (mut board, _plant) = runner::assemble::<T, A, N>(&setup, start);
    let half = length * T::of(0.4);
    let mut last = None;
    let mut tick = 0;
    while tracker.sigma() < half {
        let r = board.step(tracker, tick);
        board.wait();
        tick += 1;
        last = Some(r.measurement);
        assert!(r.fault.is_none() && tick < 20_000, "the run ended before 40% of the path");
    }
    let mut m = last.unwrap();
    let mut dt = T::of(1e-3);
    let vmax = tracker.config().supervision.max_joint_speed;
    let spacing = length / T::of((rows - 1) as f64);
    if matches!(case, Case::CursorJump | Case::All) {
        dt = spacing * T::of(8.0) / tracker.sigma_dot();
    }
    if matches!(case, Case::Saturated | Case::All) {
        m.qd = SVector::from_fn(|i, _| if df[i] >= T::zero() { -vmax } else { vmax } * T::of(0.9));
    }
    if matches!(case, Case::Singular | Case::All) {
        m.q[N - 1] = T::of(1e-4);
    }
    let before = tracker.sigma();
    let _ = tracker.tick(&m, dt);
    if std::env::var_os("TICK_COUNT_DEBUG").is_some() {
        eprintln!(
            "σ {before:?} -> {:?} ({:?} rows), dt {dt:?}",
            tracker.sigma(),
            (tracker.sigma() - before) / spacing
        );
    }
    (m, dt)
}

/// Ticks the adversarial state of `case` `REPS` times from the same tracker state; returns
/// the number of counted ticks. Fails if the state was refused (then the worst case was not
/// reached).
fn worst<T: Real, R: Robot<T, N> + Clone, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: A,
    model: R,
    bytes: &[u8],
    case: Case,
) -> u64 {
    let table = Table::<T, N>::from_bytes(bytes).unwrap();
    let mut tracker =
        Tracker::<T, R, N, REPLAN_ROWS>::with_replanning(model, table, worst_config::<T, N>(sc)).unwrap();
    let (m, dt) = adversarial(sc, &arm, &mut tracker, case);
    let mut ticks = 0;
    for _ in 0..REPS {
        let mut t = tracker.clone();
        assert!(counted_tick(&mut t, std::hint::black_box(&m), dt), "adversarial state refused");
        ticks += 1;
    }
    ticks
}

/// A whole run of the scenario's setup; returns the ticks counted and whether the robot
/// finished the path at rest (a run that does not finish is not a figure to budget).
fn run<T: Real, R: Robot<T, N> + Clone, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: A,
    model: R,
    bytes: &[u8],
    c: Controller,
    floor: bool,
) -> (u64, bool) {
    let floor_model = model.clone();
    let table = Table::<T, N>::from_bytes(bytes).unwrap();
    let mut tracker =
        Tracker::<T, R, N, REPLAN_ROWS>::with_replanning(model, table, tracker_config::<T, N>(sc, c))
            .unwrap();
    let outcome = runner::run(&mut tracker, &setup(sc, &arm, &table, c), |s| {
        if floor {
            std::hint::black_box(floor_law(&floor_model, std::hint::black_box(&s.record.measurement)));
        }
    });
    (outcome.ticks, outcome.finished_at.is_some())
}

fn write_tables<A: Arm<N>, const N: usize>(sc: &Scenario, arm: A, dir: &Path) {
    let planned = pipeline::plan(sc, arm, None).unwrap();
    let stem = dir.join(&sc.name);
    std::fs::write(stem.with_extension("f32.ptvc"), planned.table::<f32>(arm.fingerprint()).unwrap())
        .unwrap();
    std::fs::write(stem.with_extension("f64.ptvc"), planned.table::<f64>(arm.fingerprint()).unwrap())
        .unwrap();
}

/// What one invocation runs and prints, for one scalar and joint count.
fn go<T, R, A, const N: usize>(sc: &Scenario, arm: A, model: R, bytes: &[u8], mode: &str, qemu: bool)
where
    T: Real + serde::Serialize + serde::de::DeserializeOwned,
    R: Robot<T, N> + Clone,
    A: Arm<N>,
{
    let case = match mode {
        "worst-typical" => Some(Case::Typical),
        "worst-cursor" => Some(Case::CursorJump),
        "worst-saturated" => Some(Case::Saturated),
        "worst-singular" => Some(Case::Singular),
        "worst-all" => Some(Case::All),
        _ => None,
    };
    let c = match mode {
        "ptvc" | "floor" => Controller::Ptvc,
        "pvc" => Controller::Pvc,
        "tt" => Controller::Tt,
        _ if case.is_some() => Controller::Ptvc,
        other => panic!("mode {other}: ptvc, pvc, tt, floor or worst-*"),
    };
    if qemu {
        let table = Table::<T, N>::from_bytes(bytes).unwrap();
        let cfg = if case.is_some() { worst_config::<T, N>(sc) } else { tracker_config::<T, N>(sc, c) };
        let scalar = if T::BYTES == 4 { "f32" } else { "f64" };
        let options = QemuOptions {
            firmware: default_firmware(A::NAME, scalar),
            defmt_log: None,
            corrupt_every: None,
            model_image: None,
        };
        let mut remote = Remote::launch(&options, bytes, table, cfg).unwrap_or_else(|e| panic!("{e}"));
        let counted = match case {
            Some(case) => {
                let (m, dt) = adversarial(sc, &arm, &mut remote, case);
                remote.checkpoint().unwrap();
                for _ in 0..REPS {
                    remote.rewind().unwrap();
                    assert!(remote.tick(&m, dt).is_ok(), "adversarial state refused");
                }
                REPS as usize
            }
            None => {
                let outcome = runner::run(&mut remote, &setup(sc, &arm, &table, c), |_| {});
                println!("finished: {}", outcome.finished_at.is_some());
                remote.costs().len()
            }
        };
        let all = remote.instructions();
        let mut counts = all[all.len() - counted..].to_vec();
        let report = remote.finish().unwrap_or_else(|e| panic!("{e}"));
        counts.sort_by(f64::total_cmp);
        let mean = counts.iter().sum::<f64>() / counts.len().max(1) as f64;
        println!("ticks: {}", counts.len());
        println!("instructions_mean: {mean:.0}");
        println!("instructions_median: {:.0}", counts[counts.len() / 2]);
        println!("instructions_max: {:.0}", counts.last().copied().unwrap_or(0.0));
        println!("stack_bytes: {}", report.stack_bytes);
        if report.background_cost > 0 {
            // The work between ticks (the estimator's fit, the look-ahead row, the
            // re-planning rows), outside the tick's count.
            let per_count = Remote::<T, N>::instructions_per_count();
            let total = f64::from(report.background_cost) * per_count;
            println!("background_rows: {}", report.background_rows);
            println!("background_deferred_periods: {}", report.background_deferred);
            println!("background_instructions_per_period_mean: {:.0}", total / counts.len().max(1) as f64);
            println!(
                "background_instructions_max_period: {:.0}",
                f64::from(report.background_max) * per_count
            );
        }
        return;
    }
    if let Some(case) = case {
        println!("ticks: {}", worst::<T, R, A, N>(sc, arm, model, bytes, case));
        return;
    }
    let (ticks, finished) = run::<T, R, A, N>(sc, arm, model, bytes, c, mode == "floor");
    println!("ticks: {ticks}");
    println!("finished: {finished}");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let arg = |i: usize| args.get(i).cloned().unwrap_or_default();
    if arg(0) == "--plan" {
        let dir = Path::new(&args[1]);
        std::fs::create_dir_all(dir).unwrap();
        for name in ["s1-circle", "s3-3d-arcs"] {
            let sc = scenario(name);
            match sc.robot.kind {
                RobotKind::Planar2 => write_tables(&sc, planar2(&sc.robot).unwrap(), dir),
                RobotKind::Anthropomorphic3 => write_tables(&sc, anthropomorphic3(&sc.robot).unwrap(), dir),
                RobotKind::Urdf | RobotKind::Dh => unreachable!("s1 and s3 are the paper's robots"),
            }
        }
        return;
    }
    let (dir, name, mode, scalar) = (arg(0), arg(1), arg(2), arg(3));
    // `…-adaptive`: with this project's defaults, adaptation, the look-ahead, re-planning and
    // the lead rule (the paper's scenarios run its law). The worst-case search is of the paper's
    // law; with them, a tick adds one stage of the estimator's stride, one look-ahead row, the
    // re-planned nominal's lookup and the lead's measure and share, all fixed work (the re-planning itself runs between ticks,
    // `Tracker::background`, and is not counted).
    let adaptive = mode.ends_with("-adaptive");
    let mode = mode.trim_end_matches("-adaptive").to_string();
    let qemu = arg(4) == "qemu";
    let mut sc = scenario(&name);
    if adaptive {
        let defaults = ptvc_host::scenario::ControllerSpec::default();
        sc.controller.adaptation = defaults.adaptation;
        sc.controller.lookahead = defaults.lookahead;
        sc.controller.replan = defaults.replan;
        sc.controller.correct_lead = defaults.correct_lead;
        sc.controller.mid_tick_feedforward = defaults.mid_tick_feedforward;
        sc.controller.transversal_rate = defaults.transversal_rate;
    }
    let bytes = std::fs::read(Path::new(&dir).join(format!("{name}.{scalar}.ptvc"))).unwrap();
    match (sc.robot.kind, scalar.as_str()) {
        (RobotKind::Planar2, "f32") => {
            let a = planar2(&sc.robot).unwrap();
            go::<f32, _, _, 2>(&sc, a, a.to_f32(), &bytes, &mode, qemu)
        }
        (RobotKind::Planar2, _) => {
            let a = planar2(&sc.robot).unwrap();
            go::<f64, _, _, 2>(&sc, a, a, &bytes, &mode, qemu)
        }
        (_, "f32") => {
            let a = anthropomorphic3(&sc.robot).unwrap();
            go::<f32, _, _, 3>(&sc, a, a.to_f32(), &bytes, &mode, qemu)
        }
        _ => {
            let a = anthropomorphic3(&sc.robot).unwrap();
            go::<f64, _, _, 3>(&sc, a, a, &bytes, &mode, qemu)
        }
    }
}
