//! `ptvc-board`: runs a table file (as flashed) on the simulated board against one of the
//! paper's robots, its link masses scaled to model the true robot, and prints what the
//! firmware loop saw. For scenario files, plots and comparisons use the host's `ptvc`.

use clap::{Parser, ValueEnum};
use nalgebra::SVector;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};
use ptvc_core::table::Table;
use ptvc_core::tracker::{Mode, Status, Tracker, TrackerConfig};
use ptvc_core::Real;
use ptvc_sim_target::io::{Encoders, PwmTorque, SimDelay, SimPwm};
use ptvc_sim_target::{Board, Plant};
use std::cell::RefCell;
use std::rc::Rc;

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Controller {
    Ptvc,
    Pvc,
    Tt,
}

/// Run a PTVC table on the simulated board (paper robots, f32 core, fixed-point I/O).
#[derive(Parser, Debug)]
#[command(name = "ptvc-board", version, about)]
struct Args {
    /// Table file written by `ptvc plan` for the paper's planar2 or anthropomorphic3 robot.
    table: std::path::PathBuf,
    /// Controller mode.
    #[arg(long, value_enum, default_value = "ptvc")]
    controller: Controller,
    /// True link masses = model masses × this factor.
    #[arg(long, default_value_t = 1.1)]
    mass_scale: f64,
    /// Actuator limit ±τ (N m), for the controller and the plant.
    #[arg(long, default_value_t = 40.0)]
    limit: f64,
    /// K_⊥ of (41)–(42).
    #[arg(long, default_value_t = 10.0)]
    k_perp: f64,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 1000)]
    rate_hz: u32,
    /// Give up after this many seconds of simulated time.
    #[arg(long, default_value_t = 20.0)]
    max_time: f64,
}

fn main() {
    let args = Args::parse();
    let bytes = match std::fs::read(&args.table) {
        Ok(b) => b,
        Err(e) => fail(&format!("{}: {e}", args.table.display())),
    };
    if bytes.get(6) != Some(&4) {
        fail(&format!("{}: the board runs f32 tables (plan with --scalar f32)", args.table.display()));
    }
    match bytes.get(7) {
        Some(2) => {
            let model = Planar2::<f32>::paper();
            let truth = Planar2 {
                m1: model.m1 * args.mass_scale as f32,
                m2: model.m2 * args.mass_scale as f32,
                ..model
            };
            run(&args, &bytes, model, widen_planar(&truth));
        }
        Some(3) => {
            let model = Anthropomorphic3::<f32>::paper();
            let s = args.mass_scale as f32;
            let truth = Anthropomorphic3 { m2: model.m2 * s, m3: model.m3 * s, ..model };
            run(&args, &bytes, model, widen_spatial(&truth));
        }
        _ => fail(&format!("{}: not a table for 2 or 3 joints", args.table.display())),
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("error: {msg}");
    std::process::exit(2)
}

fn widen_planar(r: &Planar2<f32>) -> Planar2<f64> {
    let w = |x: f32| f64::from(x);
    Planar2 {
        l1: w(r.l1),
        l2: w(r.l2),
        m1: w(r.m1),
        m2: w(r.m2),
        c1: w(r.c1),
        c2: w(r.c2),
        i1: w(r.i1),
        i2: w(r.i2),
        g: w(r.g),
    }
}

fn widen_spatial(r: &Anthropomorphic3<f32>) -> Anthropomorphic3<f64> {
    let w = |x: f32| f64::from(x);
    let i = |v: [f32; 3]| v.map(w);
    Anthropomorphic3 {
        a2: w(r.a2),
        a3: w(r.a3),
        m2: w(r.m2),
        m3: w(r.m3),
        c2: w(r.c2),
        c3: w(r.c3),
        inertia1: i(r.inertia1),
        inertia2: i(r.inertia2),
        inertia3: i(r.inertia3),
        g: w(r.g),
    }
}

fn run<R: Robot<f32, N>, P: Robot<f64, N> + Clone, const N: usize>(
    args: &Args,
    bytes: &[u8],
    model: R,
    truth: P,
) {
    let table = Table::<f32, N>::from_bytes(bytes)
        .unwrap_or_else(|e| fail(&format!("{}: {e}", args.table.display())));
    let mode = match args.controller {
        Controller::Ptvc => Mode::Ptvc,
        Controller::Pvc => Mode::Pvc,
        Controller::Tt => Mode::TrajectoryTracking,
    };
    let limit = args.limit as f32;
    let config = TrackerConfig::paper(mode, args.k_perp as f32, TorqueLimits::symmetric(limit));
    let mut tracker = Tracker::new(model, table, config)
        .unwrap_or_else(|e| fail(&format!("{}: {e}", args.table.display())));
    let start = table
        .row(0)
        .map(|r| SVector::<f64, N>::from_fn(|i, _| r.f[i].to_f64()))
        .unwrap_or_else(SVector::zeros);
    let plant =
        Rc::new(RefCell::new(Plant::new(truth.clone(), TorqueLimits::symmetric(args.limit), start, 10)));
    let channels: [SimPwm<P, N>; N] = std::array::from_fn(|i| SimPwm::new(plant.clone(), i, args.limit));
    let mut board = Board {
        sensors: Encoders::new(plant.clone(), true),
        actuators: PwmTorque::new(channels, [args.limit; N]),
        delay: SimDelay::new(plant.clone()),
        period_ns: 1_000_000_000 / args.rate_hz.max(1),
    };
    let points: Vec<_> = (0..table.rows()).filter_map(|k| table.row(k)).map(|r| r.p.cast::<f64>()).collect();
    let mut worst = 0.0f64;
    let mut ticks_ns = Vec::new();
    let mut faults = 0u64;
    let mut done_at = None;
    let max_ticks = (args.max_time * f64::from(args.rate_hz)) as u64;
    let ticks = board.run(&mut tracker, max_ticks, |rec| {
        ticks_ns.push(rec.tick_ns);
        faults += u64::from(rec.fault.is_some());
        let x = truth.tool_position(&plant.borrow().q);
        let d = points.windows(2).map(|w| segment_distance(&x, &w[0], &w[1])).fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
        if rec.command.status == Status::Finished {
            done_at = Some(rec.tick as f64 / f64::from(args.rate_hz));
        }
        rec.command.status != Status::Holding || plant.borrow().qd.amax() > 1e-2
    });
    ticks_ns.sort_unstable();
    let pick = |q: f64| ticks_ns.get(((ticks_ns.len() as f64 - 1.0) * q) as usize).copied().unwrap_or(0);
    println!(
        "{} ticks, path done: {}, max distance to the table's polyline {:.1} mm, refused ticks {}, tick wall time median {} ns, p99 {} ns, max {} ns",
        ticks,
        done_at.map_or("no".to_string(), |t| format!("after {t:.3} s")),
        worst * 1e3,
        faults,
        pick(0.5),
        pick(0.99),
        ticks_ns.last().copied().unwrap_or(0)
    );
}

fn segment_distance(
    x: &nalgebra::Vector3<f64>,
    a: &nalgebra::Vector3<f64>,
    b: &nalgebra::Vector3<f64>,
) -> f64 {
    let ab = b - a;
    let t = ((x - a).dot(&ab) / ab.norm_squared().max(1e-18)).clamp(0.0, 1.0);
    (x - (a + ab * t)).norm()
}
