//! `ptvc-board`: runs a table file (as flashed) on the simulated board against one of the
//! paper's robots, its link masses scaled to model the true robot, and prints what the
//! firmware loop saw. The robot is the one the table's fingerprint names. The core runs in
//! this process (`--target native`) or as firmware on an emulated Cortex-M4F in QEMU, over
//! a serial link to the plant here (`--target qemu`); the summary line is the same. For
//! scenario files, plots and comparisons use the host's `ptvc`.

use clap::{Parser, ValueEnum};
use nalgebra::Vector3;
use ptvc_core::limits::TorqueLimits;
use ptvc_core::robot::{Anthropomorphic3, Planar2, Robot};
use ptvc_core::table::{Header, Table};
use ptvc_core::tracker::{Mode, Tracker, TrackerConfig};
use ptvc_sim_target::qemu::{default_firmware, QemuOptions, Remote};
use ptvc_sim_target::runner::{run, RunSetup};

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum Target {
    /// The core in this process.
    Native,
    /// The firmware in `qemu-system-arm -machine mps2-an386`, the plant over its UART.
    Qemu,
}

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
    /// Table file written by `ptvc plan --scalar f32` for the paper's planar2 or
    /// anthropomorphic3 robot.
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
    /// Where the core runs.
    #[arg(long, value_enum, default_value = "native")]
    target: Target,
    /// The firmware ELF for `--target qemu` (default: the one `scripts/firmware build` wrote
    /// for the table's robot, f32).
    #[arg(long)]
    firmware: Option<std::path::PathBuf>,
    /// With `--target qemu`: corrupt one bit of every k-th sample frame (the board must count
    /// each as a missing sample and go on).
    #[arg(long)]
    corrupt_every: Option<u32>,
    /// With `--target qemu`: write the board's defmt log here (read it with `defmt-print -e
    /// <firmware>`).
    #[arg(long)]
    defmt_log: Option<std::path::PathBuf>,
}

fn main() {
    let args = Args::parse();
    let name = args.table.display().to_string();
    let bytes = std::fs::read(&args.table).unwrap_or_else(|e| fail(&format!("{name}: {e}")));
    let header = Header::parse(&bytes).unwrap_or_else(|e| fail(&format!("{name}: {e}")));
    if header.scalar_bytes != 4 {
        fail(&format!("{name}: the board runs f32 tables (plan with --scalar f32)"));
    }
    let planar = Planar2::<f32>::paper();
    let spatial = Anthropomorphic3::<f32>::paper();
    let s = args.mass_scale;
    if header.fingerprint == planar.fingerprint() {
        let paper = Planar2::<f64>::paper();
        let truth = Planar2 { m1: paper.m1 * s, m2: paper.m2 * s, ..paper };
        run_on(&args, &bytes, planar, truth, "planar2");
    } else if header.fingerprint == spatial.fingerprint() {
        let paper = Anthropomorphic3::<f64>::paper();
        let truth = Anthropomorphic3 { m2: paper.m2 * s, m3: paper.m3 * s, ..paper };
        run_on(&args, &bytes, spatial, truth, "anthropomorphic3");
    } else {
        fail(&format!(
            "{name}: planned for robot {:#010x}, which is neither of the paper's robots (planar2 {:#010x}, anthropomorphic3 {:#010x})",
            header.fingerprint,
            planar.fingerprint(),
            spatial.fingerprint()
        ));
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("error: {msg}");
    std::process::exit(2)
}

fn run_on<R: Robot<f32, N>, P: Robot<f64, N> + Clone + 'static, const N: usize>(
    args: &Args,
    bytes: &[u8],
    model: R,
    truth: P,
    robot: &str,
) {
    let name = args.table.display().to_string();
    let table = Table::<f32, N>::from_bytes(bytes).unwrap_or_else(|e| fail(&format!("{name}: {e}")));
    let mode = match args.controller {
        Controller::Ptvc => Mode::Ptvc,
        Controller::Pvc => Mode::Pvc,
        Controller::Tt => Mode::TrajectoryTracking,
    };
    let config = TrackerConfig::paper(mode, args.k_perp as f32, TorqueLimits::symmetric(args.limit as f32));
    let points: Vec<Vector3<f64>> =
        (0..table.rows()).filter_map(|k| table.row(k)).map(|r| r.p.cast::<f64>()).collect();
    let setup = RunSetup {
        truth,
        limits: TorqueLimits::symmetric(args.limit),
        substeps: 10,
        period_ns: 1_000_000_000 / args.rate_hz.max(1),
        max_ticks: (args.max_time * f64::from(args.rate_hz)) as u64,
        quantised_io: true,
        rest_tolerance: 1e-2,
        end_tolerance: f64::INFINITY,
        settle_time: 2.0,
        faults: Vec::new(),
        fault_time: f64::INFINITY,
    };
    let mut worst = 0.0f64;
    // FNV-1a over the bits of every commanded torque: equal digests mean the two targets
    // commanded the same torques to the bit.
    let mut digest: u64 = 0xcbf2_9ce4_8422_2325;
    let mut observe = |s: &ptvc_sim_target::runner::Sample<'_, f32, N>| {
        let d = points.windows(2).map(|w| segment_distance(&s.x, &w[0], &w[1])).fold(f64::INFINITY, f64::min);
        worst = worst.max(d);
        for t in s.record.command.torque.iter() {
            for b in t.to_bits().to_le_bytes() {
                digest = (digest ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    };
    let (outcome, cost) = match args.target {
        Target::Native => {
            let mut tracker =
                Tracker::new(model, table, config).unwrap_or_else(|e| fail(&format!("{name}: {e}")));
            let outcome = run(&mut tracker, &setup, &mut observe);
            let ns: Vec<f64> = outcome.tick_ns.iter().map(|&t| t as f64).collect();
            let cost = format!("tick wall time {} ns", spread(&ns));
            (outcome, cost)
        }
        Target::Qemu => {
            let options = QemuOptions {
                firmware: args.firmware.clone().unwrap_or_else(|| default_firmware(robot, "f32")),
                defmt_log: args.defmt_log.clone(),
                corrupt_every: args.corrupt_every,
                model_image: None,
            };
            let mut remote = Remote::launch(&options, bytes, table, config)
                .unwrap_or_else(|e| fail(&format!("{name}: {e}")));
            let outcome = run(&mut remote, &setup, &mut observe);
            let instructions = remote.instructions();
            let corrupted = remote.corrupted();
            let report = remote.finish().unwrap_or_else(|e| fail(&format!("{name}: {e}")));
            let cost = format!(
                "tick instructions on the Cortex-M4F {}, samples lost on the link {} ({} corrupted on purpose), stack {} B",
                spread(&instructions),
                report.missing,
                corrupted,
                report.stack_bytes
            );
            (outcome, cost)
        }
    };
    let end = match (&outcome.stopped, outcome.finished_at) {
        (Some(why), _) => why.to_string(),
        (None, Some(t)) => format!("finished at rest after {t:.3} s"),
        (None, None) => format!("not finished after {:.1} s", args.max_time),
    };
    println!(
        "{} ticks, {end}, path done: {}, max distance to the table's polyline {:.3} mm, refused ticks {}, clipped ticks {}, torque digest {digest:016x}, {cost}",
        outcome.ticks,
        outcome.path_done_at.map_or("no".to_string(), |t| format!("after {t:.3} s")),
        worst * 1e3,
        outcome.refused_ticks,
        outcome.clipped_ticks,
    );
}

/// "median m, p99 p, max x" of a sample.
fn spread(values: &[f64]) -> String {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pick = |q: f64| v.get(((v.len() as f64 - 1.0) * q).round() as usize).copied().unwrap_or(0.0);
    format!("median {:.0}, p99 {:.0}, max {:.0}", pick(0.5), pick(0.99), v.last().copied().unwrap_or(0.0))
}

fn segment_distance(x: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let ab = b - a;
    let t = ((x - a).dot(&ab) / ab.norm_squared().max(1e-18)).clamp(0.0, 1.0);
    (x - (a + ab * t)).norm()
}
