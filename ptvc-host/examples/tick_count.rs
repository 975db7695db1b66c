//! Runs one scenario × mode × scalar on the simulated board, for counting the instructions of
//! `Tracker::tick` under callgrind (`scripts/tick-instructions`); prints the number of ticks.
//! First `tick_count --plan DIR` writes the tables, so that planning stays out of the count;
//! then `tick_count DIR s1-circle ptvc f32`. The mode `floor` runs PTVC and, at every tick's
//! measurement, also calls [`floor_law`]: the computed-torque law (36) alone, M, C q̇ + G and
//! the matrix-vector work, which is what the tick is compared with. The modes `worst-*` tick
//! one adversarial state many times (see [`Case`]), each time from the same tracker state,
//! through [`counted_tick`].

use nalgebra::SVector;
use ptvc_core::control::computed_torque;
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_core::tracker::{Measurement, Status, Tracker};
use ptvc_core::Real;
use ptvc_host::arm::{anthropomorphic3, planar2, Arm};
use ptvc_host::experiment::{tracker_config, true_robot, Controller};
use ptvc_host::pipeline;
use ptvc_host::scenario::{RobotKind, Scenario};
use ptvc_sim_target::io::{Encoders, IdealTorque, SimDelay};
use ptvc_sim_target::{Board, Plant};
use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

fn scenario(name: &str) -> Scenario {
    Scenario::load(Path::new(&format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR")))).unwrap()
}

/// The floor: dynamics and (36) at one measured state, the references taken as the measured
/// ones. Never inlined, so that callgrind can count it on its own.
#[inline(never)]
fn floor_law<T: Real, R: Robot<T, N>, const N: usize>(model: &R, m: &Measurement<T, N>) -> SVector<T, N> {
    let (kp, kv) = (SVector::<T, N>::repeat(T::of(64.0)), SVector::<T, N>::repeat(T::of(16.0)));
    let d = model.dynamics(&m.q, &m.qd);
    computed_torque(&d, &m.q, &m.qd, &m.q, &m.qd, &m.qd, &kp, &kv)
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

/// The board the runs use: the true robot at the table's start, ideal I/O, 1 kHz.
type SimBoard<A, const N: usize> = Board<Encoders<A, N>, IdealTorque<A, N>, SimDelay<A, N>>;

fn board<T: Real, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: &A,
    table: &Table<'_, T, N>,
) -> SimBoard<A, N> {
    let start = table.row(0).map(|r| SVector::<f64, N>::from_fn(|i, _| r.f[i].to_f64())).unwrap();
    let limits = ptvc_core::limits::TorqueLimits::symmetric(40.0);
    let plant = Rc::new(RefCell::new(Plant::new(true_robot(sc, arm), limits, start, 10)));
    Board {
        sensors: Encoders::new(plant.clone(), false),
        actuators: IdealTorque::new(plant.clone()),
        delay: SimDelay::new(plant),
        period_ns: 1_000_000,
    }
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
    cfg.consistency_ticks = u32::MAX;
    // Likewise the following-error check (the singular case moves q far from the path).
    cfg.max_following_error = Some(T::of(1e9));
    let mut tracker = Tracker::new(model, table, cfg).unwrap();
    let mut board = board(sc, &arm, &table);
    let half = table.path_length() * T::of(0.4);
    let mut last = None;
    board.run(&mut tracker, 20_000, |r| {
        last = Some(r.measurement);
        false
    });
    while tracker.sigma() < half {
        let mut stop = false;
        board.run(&mut tracker, 1, |r| {
            last = Some(r.measurement);
            stop = r.command.status != Status::Tracking;
            true
        });
        assert!(!stop, "the run ended before 40% of the path");
    }
    let mut m = last.unwrap();
    let mut dt = T::of(1e-3);
    let vmax = cfg.max_joint_speed;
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

fn run<T: Real, R: Robot<T, N> + Clone, A: Arm<N>, const N: usize>(
    sc: &Scenario,
    arm: A,
    model: R,
    bytes: &[u8],
    c: Controller,
    floor: bool,
) -> u64 {
    let floor_model = model.clone();
    let table = Table::<T, N>::from_bytes(bytes).unwrap();
    let mut tracker = Tracker::new(model, table, tracker_config::<T, N>(sc, c)).unwrap();
    let mut board = board(sc, &arm, &table);
    board.run(&mut tracker, 20_000, |r| {
        if floor {
            std::hint::black_box(floor_law(&floor_model, std::hint::black_box(&r.measurement)));
        }
        r.command.status != Status::Holding
    })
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
    let ticks = match (sc.robot.kind, scalar.as_str()) {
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
}
