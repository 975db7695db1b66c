//! The tracking benchmark: many generated scenarios ([`crate::generate`]) run with PTVC, PVC
//! and trajectory tracking in parallel, measured and compared against the targets of the
//! robustness issue. `ptvc bench tracking --seed S --count N --out DIR` writes
//! `DIR/results.json`, `DIR/summary.md`, the distributions as `DIR/cdf.{png,svg}` and
//! `DIR/ratios.{png,svg}`, and every scenario as `DIR/scenarios/NAME.toml` (so that a bad
//! case becomes a regression test).

use crate::experiment::{prepare, simulate, Controller, RunOptions, RunSummary};
use crate::generate::{self, PathKind};
use crate::plots::{write_figure, Panel, Series};
use crate::scenario::{AdaptationSpec, ControllerSpec, RobotKind, Scenario};
use crate::{with_arm, Error, Result};
use plotters::style::RGBColor;
use rayon::prelude::*;
use serde::Serialize;
use std::path::Path;

/// "Finished": at rest and within this distance of the path's end point (m).
pub const END_TOLERANCE_M: f64 = 2e-3;
/// Draws of a scenario before it is given up. A draw is valid when both the nominal robot and
/// the true one (with its true limit law) can traverse the path within their limits, i.e.
/// when the nominal plan and t*_true exist; otherwise no controller could finish it, and it is
/// drawn again.
pub const ATTEMPTS: u64 = 50;

/// How the disturbance observer is set in every scenario of a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
pub enum Observer {
    /// `disturbance_observer = 0`: the paper's law everywhere.
    Off,
    /// The scenario defaults: the observer corrects the law while holding the end point.
    End,
    /// `observer_in_tracking = true`: along the path too.
    Always,
}

impl Observer {
    fn apply(self, sc: &mut Scenario) {
        match self {
            Observer::Off => sc.controller.disturbance_observer = 0.0,
            Observer::End => sc.controller.observer_in_tracking = false,
            Observer::Always => sc.controller.observer_in_tracking = true,
        }
    }
}

/// One generated scenario and its runs.
#[derive(Clone, Debug, Serialize)]
pub struct Case {
    /// The scenario's name (its TOML is `scenarios/NAME.toml`).
    pub name: String,
    /// Robot.
    pub robot: RobotKind,
    /// Path kind.
    pub path: PathKind,
    /// PTVC, PVC and trajectory tracking, in that order.
    pub runs: Vec<RunSummary>,
    /// The true robot can hold every grid point of the path at rest within its limits. Where
    /// it cannot, the path is passable only in motion: a controller that slows down there
    /// (as PVC and PTVC do when they learn that the robot is heavier) sags off it.
    pub held_at_rest: bool,
}

impl Case {
    /// The run of controller `c`.
    pub fn run(&self, c: Controller) -> &RunSummary {
        &self.runs[Controller::ALL.iter().position(|x| *x == c).unwrap_or(0)]
    }
}

/// Whether a run finished the path: at rest and within [`END_TOLERANCE_M`] of its end.
pub fn finished(r: &RunSummary) -> bool {
    r.finished && r.end_error_m <= END_TOLERANCE_M
}

/// The figures the robustness issue sets targets on.
#[derive(Clone, Debug, Serialize)]
pub struct Figures {
    /// Scenarios.
    pub scenarios: usize,
    /// Finished share per controller (PTVC, PVC, TT).
    pub finished_share: [f64; 3],
    /// Scenarios PVC finished and PTVC did not.
    pub ptvc_unfinished_where_pvc_finished: usize,
    /// Share of scenarios with PTVC max ≤ PVC max.
    pub ptvc_max_at_most_pvc_share: f64,
    /// Largest PTVC max / PVC max.
    pub worst_max_ratio: f64,
    /// Median PTVC RMS / PVC RMS.
    pub median_rms_ratio: f64,
    /// Median max deviation per controller (m).
    pub median_max_m: [f64; 3],
    /// Median PTVC traversal / t*_true (over finished runs).
    pub median_ptvc_time_ratio: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl Figures {
    /// The figures of a set of cases.
    pub fn of(cases: &[Case]) -> Figures {
        let n = cases.len().max(1) as f64;
        let share = |c: Controller| cases.iter().filter(|k| finished(k.run(c))).count() as f64 / n;
        let ratio = |k: &Case, f: fn(&RunSummary) -> f64| {
            f(k.run(Controller::Ptvc)) / f(k.run(Controller::Pvc)).max(1e-12)
        };
        Figures {
            scenarios: cases.len(),
            finished_share: Controller::ALL.map(share),
            ptvc_unfinished_where_pvc_finished: cases
                .iter()
                .filter(|k| finished(k.run(Controller::Pvc)) && !finished(k.run(Controller::Ptvc)))
                .count(),
            ptvc_max_at_most_pvc_share: cases
                .iter()
                .filter(|k| ratio(k, |r| r.max_path_error_m) <= 1.0)
                .count() as f64
                / n,
            worst_max_ratio: cases.iter().map(|k| ratio(k, |r| r.max_path_error_m)).fold(0.0, f64::max),
            median_rms_ratio: median(cases.iter().map(|k| ratio(k, |r| r.rms_path_error_m)).collect()),
            median_max_m: Controller::ALL
                .map(|c| median(cases.iter().map(|k| k.run(c).max_path_error_m).collect())),
            median_ptvc_time_ratio: median(
                cases
                    .iter()
                    .map(|k| k.run(Controller::Ptvc))
                    .filter(|r| finished(r))
                    .map(|r| r.traversal_time_s / r.true_optimal_time_s)
                    .collect(),
            ),
        }
    }

    /// The Markdown table of the figures against the targets.
    pub fn markdown(&self) -> String {
        let pct = |x: f64| format!("{:.1}%", 100.0 * x);
        let mm = |x: f64| format!("{:.1} mm", 1e3 * x);
        let rows = [
            ("scenarios", self.scenarios.to_string(), "≥ 300 (full run)".to_string()),
            ("PTVC finished (at rest, ≤ 2 mm from the end)", pct(self.finished_share[0]), "≥ 99%".into()),
            ("PVC finished", pct(self.finished_share[1]), String::new()),
            ("trajectory tracking finished", pct(self.finished_share[2]), String::new()),
            ("PVC finished, PTVC not", self.ptvc_unfinished_where_pvc_finished.to_string(), "0".into()),
            ("PTVC max ≤ PVC max", pct(self.ptvc_max_at_most_pvc_share), "≥ 95%".into()),
            ("worst PTVC max / PVC max", format!("{:.2}", self.worst_max_ratio), "≤ 1.25".into()),
            ("median PTVC RMS / PVC RMS", format!("{:.2}", self.median_rms_ratio), "≤ 0.5".into()),
            (
                "median max: PTVC / PVC / TT",
                format!(
                    "{} / {} / {}",
                    mm(self.median_max_m[0]),
                    mm(self.median_max_m[1]),
                    mm(self.median_max_m[2])
                ),
                "PTVC ≤ TT".into(),
            ),
            (
                "median PTVC traversal / t*_true",
                format!("{:.3}", self.median_ptvc_time_ratio),
                "≤ 1.15".into(),
            ),
        ];
        let mut md = String::from("| measure | value | target |\n|---|---:|---|\n");
        for (what, value, target) in rows {
            md += &format!("| {what} | {value} | {target} |\n");
        }
        md
    }
}

/// Controller settings a batch applies to every scenario (to measure what each rule buys).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Settings {
    /// The robots the scenarios are drawn for.
    pub arms: generate::Arms,
    /// The disturbance observer.
    pub observer: Observer,
    /// `controller.forward_only`.
    pub forward_only: bool,
    /// `controller.state_scaled_braking`.
    pub state_scaled_braking: bool,
    /// `controller.joint_space_transversal`.
    pub joint_space_transversal: bool,
    /// `controller.adaptation`.
    pub adaptation: AdaptationSpec,
    /// `controller.lookahead` (s; `None`: the scenario's default).
    pub lookahead: Option<f64>,
    /// `controller.replan`.
    pub replan: bool,
    /// `controller.replan_speedup` (`None`: the scenario's default).
    pub replan_speedup: Option<f64>,
    /// `controller.brake_past_end`.
    pub brake_past_end: bool,
    /// `controller.hold_scaled_feedback`.
    pub hold_scaled_feedback: bool,
    /// `controller.correct_with_free_joints`.
    pub correct_with_free_joints: bool,
    /// `controller.k_perp` for every robot (`None`: the paper's gain for each of its robots,
    /// as the generator writes it).
    pub k_perp: Option<f64>,
    /// `controller.identify_at_start` (s; 0 = off).
    pub identify_at_start: f64,
    /// `controller.start_when_holding_known` (`None`: the scenario's, by default on).
    pub start_when_holding_known: Option<bool>,
    /// `controller.correct_lead`.
    pub correct_lead: bool,
    /// `controller.mid_tick_feedforward`.
    pub mid_tick_feedforward: bool,
    /// `controller.transversal_rate`.
    pub transversal_rate: bool,
    /// `controller.replan_reserve`.
    pub replan_reserve: f64,
    /// `controller.replan_uncertainty`.
    pub replan_uncertainty: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            arms: generate::Arms::Paper,
            observer: Observer::End,
            forward_only: true,
            state_scaled_braking: true,
            joint_space_transversal: true,
            adaptation: ControllerSpec::default().adaptation,
            lookahead: ControllerSpec::default().lookahead,
            replan: ControllerSpec::default().replan,
            replan_speedup: None,
            brake_past_end: ControllerSpec::default().brake_past_end,
            hold_scaled_feedback: ControllerSpec::default().hold_scaled_feedback,
            correct_with_free_joints: ControllerSpec::default().correct_with_free_joints,
            k_perp: None,
            identify_at_start: ControllerSpec::default().identify_at_start,
            start_when_holding_known: ControllerSpec::default().start_when_holding_known,
            correct_lead: ControllerSpec::default().correct_lead,
            mid_tick_feedforward: ControllerSpec::default().mid_tick_feedforward,
            transversal_rate: ControllerSpec::default().transversal_rate,
            replan_reserve: ControllerSpec::default().replan_reserve,
            replan_uncertainty: ControllerSpec::default().replan_uncertainty,
        }
    }
}

fn run_case(seed: u64, index: usize, settings: Settings, out: Option<&Path>) -> Result<Case> {
    let mut last = None;
    for attempt in 0..ATTEMPTS {
        // A draw that cannot be made (a URDF that does not load, a path the IK cannot follow)
        // is drawn again; if none can, the last reason is the error.
        let mut sc = match generate::scenario_of(settings.arms, seed, index, attempt) {
            Ok(sc) => sc,
            Err(e) => {
                last = Some(e);
                continue;
            }
        };
        settings.observer.apply(&mut sc);
        sc.controller.forward_only = settings.forward_only;
        sc.controller.state_scaled_braking = settings.state_scaled_braking;
        sc.controller.joint_space_transversal = settings.joint_space_transversal;
        sc.controller.adaptation = settings.adaptation;
        if settings.lookahead.is_some() {
            sc.controller.lookahead = settings.lookahead;
        }
        sc.controller.replan = settings.replan;
        sc.controller.brake_past_end = settings.brake_past_end;
        sc.controller.hold_scaled_feedback = settings.hold_scaled_feedback;
        sc.controller.correct_with_free_joints = settings.correct_with_free_joints;
        if let Some(k) = settings.k_perp {
            sc.controller.k_perp = k;
        }
        sc.controller.identify_at_start = settings.identify_at_start;
        if settings.start_when_holding_known.is_some() {
            sc.controller.start_when_holding_known = settings.start_when_holding_known;
        }
        sc.controller.correct_lead = settings.correct_lead;
        sc.controller.mid_tick_feedforward = settings.mid_tick_feedforward;
        sc.controller.transversal_rate = settings.transversal_rate;
        sc.controller.replan_reserve = settings.replan_reserve;
        sc.controller.replan_uncertainty = settings.replan_uncertainty;
        if let Some(x) = settings.replan_speedup {
            sc.controller.replan_speedup = x;
        }
        // The settings are the user's: checked as a scenario file's keys are, by name.
        sc.check().map_err(|e| Error::Input(format!("bench settings: {e}")))?;
        match run_scenario(&sc).and_then(|runs| Ok((runs, held_at_rest(&sc)?))) {
            Ok((runs, held_at_rest)) => {
                if let Some(dir) = out {
                    let text = toml::to_string(&sc).map_err(|e| Error::Io(e.to_string()))?;
                    let file = dir.join(format!("{}.toml", sc.name));
                    std::fs::write(&file, text).map_err(|e| Error::Io(format!("{}: {e}", file.display())))?;
                }
                let path =
                    if sc.path.joint_waypoints.is_some() { PathKind::Joint } else { PathKind::Cartesian };
                return Ok(Case { name: sc.name.clone(), robot: sc.robot.kind, path, runs, held_at_rest });
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| Error::Plan("no draw could be planned".into())))
}

/// Whether the true robot of `sc` holds every grid point of the planned path at rest:
/// G_true(f(s_k)) within the actuator limits at q̇ = 0.
pub fn held_at_rest(sc: &Scenario) -> Result<bool> {
    fn holds<A: crate::arm::Arm<N>, const N: usize>(prep: &crate::experiment::Prepared<A, N>) -> bool {
        let limits = crate::experiment::actuator_limits::<f64, N>(&prep.scenario);
        let (lower, upper) = limits.at(&nalgebra::SVector::zeros());
        prep.planned.samples.iter().all(|p| {
            let g = prep.truth.gravity(&p.q);
            (0..N).all(|i| g[i] >= lower[i] && g[i] <= upper[i])
        })
    }
    with_arm!(sc, arm => Ok(holds(&prepare(sc, arm)?)))
}

/// PTVC, PVC and trajectory tracking on one scenario.
pub fn run_scenario(sc: &Scenario) -> Result<Vec<RunSummary>> {
    with_arm!(sc, arm => {
        let prep = prepare(sc, arm)?;
        if !prep.true_optimal_time.is_finite() {
            return Err(Error::Plan(format!("{}: the true robot cannot traverse the path within its limits", sc.name)));
        }
        Controller::ALL
            .iter()
            .map(|&c| simulate(&prep, c, &RunOptions::default()).map(|r| r.summary))
            .collect::<Result<Vec<_>>>()
    })
}

/// Runs `count` generated scenarios of `seed` in parallel; writes the results, the summary,
/// the plots and the scenario files to `out`. Returns the cases and their figures.
pub fn tracking(
    seed: u64,
    count: usize,
    settings: Settings,
    out: &Path,
    progress: bool,
) -> Result<(Vec<Case>, Figures)> {
    let scenarios = out.join("scenarios");
    std::fs::create_dir_all(&scenarios).map_err(|e| Error::Io(format!("{}: {e}", scenarios.display())))?;
    let bar =
        if progress { indicatif::ProgressBar::new(count as u64) } else { indicatif::ProgressBar::hidden() };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} scenarios",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let cases: Vec<Result<Case>> = (0..count)
        .into_par_iter()
        .map(|i| {
            let c = run_case(seed, i, settings, Some(&scenarios));
            bar.inc(1);
            c
        })
        .collect();
    bar.finish_and_clear();
    let cases: Vec<Case> = cases.into_iter().collect::<Result<_>>()?;
    let figures = Figures::of(&cases);
    let mut md = format!("# Tracking benchmark: seed {seed}, {count} scenarios, {settings:?}\n\n");
    md += &figures.markdown();
    md += "\n| scenario | robot | path | PTVC max / RMS (mm) | PVC max / RMS (mm) | TT max (mm) | PTVC finished | PTVC time / t*_true |\n|---|---|---|---:|---:|---:|---|---:|\n";
    for k in &cases {
        let (p, v, t) = (k.run(Controller::Ptvc), k.run(Controller::Pvc), k.run(Controller::Tt));
        md += &format!(
            "| {} | {:?} | {:?} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} | {} | {:.2} |\n",
            k.name,
            k.robot,
            k.path,
            p.max_path_error_m * 1e3,
            p.rms_path_error_m * 1e3,
            v.max_path_error_m * 1e3,
            v.rms_path_error_m * 1e3,
            t.max_path_error_m * 1e3,
            if finished(p) {
                "yes".to_string()
            } else {
                p.stopped
                    .clone()
                    .unwrap_or_else(|| format!("no ({:.1} mm from the end)", p.end_error_m * 1e3))
            },
            p.traversal_time_s / p.true_optimal_time_s
        );
    }
    crate::comparison::write_report(
        out,
        "summary",
        &md,
        &serde_json::json!({"figures": figures, "cases": cases}),
    )?;
    plots(&cases, out)?;
    Ok((cases, figures))
}

const COLORS: [RGBColor; 3] = [RGBColor(200, 30, 30), RGBColor(30, 90, 200), RGBColor(230, 150, 20)];

/// The CDFs of max and RMS deviation per controller, and the sorted PTVC/PVC ratios.
fn plots(cases: &[Case], out: &Path) -> Result<()> {
    // Deviations span four decades (a millimetre to metres): the x axis is log10 of mm.
    let cdf = |f: fn(&RunSummary) -> f64, c: Controller| -> Vec<(f64, f64)> {
        let mut v: Vec<f64> =
            cases.iter().map(|k| (f(k.run(c)) * 1e3).max(1e-2).log10()).filter(|x| x.is_finite()).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len().max(1) as f64;
        v.iter().enumerate().map(|(i, x)| (*x, (i + 1) as f64 / n)).collect()
    };
    let panel = |title: &str, f: fn(&RunSummary) -> f64| Panel {
        title: title.into(),
        x_label: "log10 of the deviation in mm (1 = 10 mm, 2 = 100 mm)".into(),
        y_label: "share of scenarios".into(),
        series: Controller::ALL
            .iter()
            .zip(COLORS)
            .map(|(&c, color)| Series { label: c.label().into(), color, points: cdf(f, c) })
            .collect(),
        equal_axes: false,
    };
    write_figure(
        &out.join("cdf"),
        &[
            panel("max deviation, CDF", |r| r.max_path_error_m),
            panel("RMS deviation, CDF", |r| r.rms_path_error_m),
        ],
        900,
        380,
    )?;
    let sorted = |f: fn(&RunSummary) -> f64| -> Vec<(f64, f64)> {
        let mut v: Vec<f64> =
            cases.iter().map(|k| f(k.run(Controller::Ptvc)) / f(k.run(Controller::Pvc)).max(1e-12)).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len().max(1) as f64;
        v.iter().enumerate().map(|(i, x)| ((i + 1) as f64 / n, *x)).collect()
    };
    let ratios = Panel {
        title: "PTVC / PVC per scenario, sorted".into(),
        x_label: "share of scenarios".into(),
        y_label: "ratio".into(),
        series: vec![
            Series {
                label: "max deviation".into(),
                color: COLORS[0],
                points: sorted(|r| r.max_path_error_m),
            },
            Series {
                label: "RMS deviation".into(),
                color: COLORS[1],
                points: sorted(|r| r.rms_path_error_m),
            },
            Series {
                label: "ratio 1".into(),
                color: RGBColor(0, 0, 0),
                points: vec![(0.0, 1.0), (1.0, 1.0)],
            },
        ],
        equal_axes: false,
    };
    write_figure(&out.join("ratios"), &[ratios], 900, 420)
}
