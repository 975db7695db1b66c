//! Runs one scenario × mode × scalar on the simulated board, for counting the instructions of
//! `Tracker::tick` under callgrind (`scripts/tick-instructions`); prints the number of ticks.
//! First `tick_count --plan DIR` writes the tables, so that planning stays out of the count;
//! then `tick_count DIR s1-circle ptvc f32`. The mode `floor` runs PTVC and, at every tick's
//! measurement, also calls [`floor_law`]: the computed-torque law (36) alone, M, C q̇ + G and
//! the matrix-vector work, which is what the tick is compared with. The modes `worst-*` tick
//! one adversarial state many times (see [`Case`]), each time from the same tracker state,
//! through [`counted_tick`].

use nalgebra::SVector;
use ptvc_core::control::{computed_torque, Gains, Reference};
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Tracker};
use ptvc_core::Real;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::experiment::{run_setup, table_time, tracker_config, true_robot, Controller};
use ptvc_host::pipeline;
use ptvc_host::scenario::{RobotKind, Scenario};
use ptvc_sim_target::runner::{self, RunSetup};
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
fn counted_tick<T: Real, R: Robot<T, N>, const N: usize>(
    tracker: &mut Tracker<'_, T, R, N>,
    m: &Measurement<T, N>,
    dt: T,
) -> bool {
    tracker.tick(m, dt).is_ok()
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
    const REPS: u64 = 200;
    let table = Table::<T, N>::from_bytes(bytes).unwrap();
    let mut cfg = tracker_config::<T, N>(sc, Controller::Ptvc);
    // The sensor consistency check runs (and is counted) but does not latch on the
    // adversarial states, whose q and q̇ are deliberately unrelated.
    cfg.supervision.consistency_ticks = u32::MAX;
    // Likewise the following-error check (the singular case moves q far from the path).
    cfg.supervision.max_following_error = Some(T::of(1e9));
    let mut tracker = Tracker::new(model, table, cfg).unwrap();
    let setup = setup(sc, &arm, &table, Controller::Ptvc);
    let start = table.row(0).map(|r| r.f.map(|x| x.to_f64())).unwrap();
    let (mut board, _plant) = runner::assemble::<T, A, N>(&setup, start);
    let half = table.path_length() * T::of(0.4);
    let mut last = None;
    let mut tick = 0;
    while tracker.sigma() < half {
        let r = board.step(&mut tracker, tick);
        board.wait();
        tick += 1;
        last = Some(r.measurement);
        assert!(r.fault.is_none() && tick < 20_000, "the run ended before 40% of the path");
    }
    let mut m = last.unwrap();
    let mut dt = T::of(1e-3);
    let vmax = cfg.supervision.max_joint_speed;
    if matches!(case, Case::CursorJump | Case::All) {
        let spacing = table.path_length() / T::of((table.rows() - 1) as f64);
        dt = spacing * T::of(8.0) / tracker.sigma_dot();
    }
    if matches!(case, Case::Saturated | Case::All) {
        let df = table.row(0).unwrap().df;
        m.qd = SVector::from_fn(|i, _| if df[i] >= T::zero() { -vmax } else { vmax } * T::of(0.9));
    }
    if matches!(case, Case::Singular | Case::All) {
        m.q[N - 1] = T::of(1e-4);
    }
    // One uncounted tick at the adversarial measurement, so that the plausibility check's
    // jump test (against the previous sample) passes for the counted ones.
    let before = tracker.sigma();
    let _ = tracker.tick(&m, dt);
    if std::env::var_os("TICK_COUNT_DEBUG").is_some() {
        let spacing = table.path_length() / T::of((table.rows() - 1) as f64);
        eprintln!(
            "σ {:?} -> {:?} ({:?} rows), dt {:?}",
            before,
            tracker.sigma(),
            (tracker.sigma() - before) / spacing,
            dt
        );
    }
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
    let mut tracker = Tracker::new(model, table, tracker_config::<T, N>(sc, c)).unwrap();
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
            }
        }
        return;
    }
    let (dir, name, mode, scalar) = (arg(0), arg(1), arg(2), arg(3));
    let sc = scenario(&name);
    let case = match mode.as_str() {
        "worst-typical" => Some(Case::Typical),
        "worst-cursor" => Some(Case::CursorJump),
        "worst-saturated" => Some(Case::Saturated),
        "worst-singular" => Some(Case::Singular),
        "worst-all" => Some(Case::All),
        _ => None,
    };
    if let Some(case) = case {
        let bytes = std::fs::read(Path::new(&dir).join(format!("{name}.{scalar}.ptvc"))).unwrap();
        let ticks = match (sc.robot.kind, scalar.as_str()) {
            (RobotKind::Planar2, "f32") => {
                let a = planar2(&sc.robot).unwrap();
                worst::<f32, _, _, 2>(&sc, a, a.to_f32(), &bytes, case)
            }
            (RobotKind::Planar2, _) => {
                let a = planar2(&sc.robot).unwrap();
                worst::<f64, _, _, 2>(&sc, a, a, &bytes, case)
            }
            (_, "f32") => {
                let a = anthropomorphic3(&sc.robot).unwrap();
                worst::<f32, _, _, 3>(&sc, a, a.to_f32(), &bytes, case)
            }
            _ => {
                let a = anthropomorphic3(&sc.robot).unwrap();
                worst::<f64, _, _, 3>(&sc, a, a, &bytes, case)
            }
        };
        println!("ticks: {ticks}");
        return;
    }
    let c = match mode.as_str() {
        "ptvc" | "floor" => Controller::Ptvc,
        "pvc" => Controller::Pvc,
        "tt" => Controller::Tt,
        other => panic!("mode {other}: ptvc, pvc, tt or floor"),
    };
    let floor = mode == "floor";
    let bytes = std::fs::read(Path::new(&dir).join(format!("{name}.{scalar}.ptvc"))).unwrap();
    let (ticks, finished) = match (sc.robot.kind, scalar.as_str()) {
        (RobotKind::Planar2, "f32") => {
            let a = planar2(&sc.robot).unwrap();
            run::<f32, _, _, 2>(&sc, a, a.to_f32(), &bytes, c, floor)
        }
        (RobotKind::Planar2, _) => {
            let a = planar2(&sc.robot).unwrap();
            run::<f64, _, _, 2>(&sc, a, a, &bytes, c, floor)
        }
        (_, "f32") => {
            let a = anthropomorphic3(&sc.robot).unwrap();
            run::<f32, _, _, 3>(&sc, a, a.to_f32(), &bytes, c, floor)
        }
        _ => {
            let a = anthropomorphic3(&sc.robot).unwrap();
            run::<f64, _, _, 3>(&sc, a, a, &bytes, c, floor)
        }
    };
    println!("ticks: {ticks}");
    println!("finished: {finished}");
}
