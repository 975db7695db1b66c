//! The experiments: PTVC, PVC and trajectory tracking compared on a scenario (with the plots
//! and the summary table), the fault table, and the demo over the paper's scenarios.

use crate::experiment::{self, Controller, RunOptions, RunSummary};
use crate::output::{out, outln};
use crate::scenario::Scenario;
use crate::{with_arm, Error, Result};
use ptvc_sim_target::faults::Fault;
use std::path::Path;

/// A comparison's output.
pub struct CompareReport {
    /// Summaries of the runs.
    pub summaries: Vec<RunSummary>,
    /// Markdown table.
    pub markdown: String,
}

/// The Markdown table of a set of runs.
pub fn markdown_table(summaries: &[RunSummary]) -> String {
    let mut md = String::from(
        "| scenario | controller | max dev (mm) | RMS dev (mm) | max / RMS orient. (°) | traversal (s) | σ at s_f (s) | T (s) | t*_true (s) | violations | empty-bound ticks | saturated |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for s in summaries {
        let orientation = match (s.max_orientation_error_deg, s.rms_orientation_error_deg) {
            (Some(max), Some(rms)) => format!("{max:.2} / {rms:.2}"),
            _ => "–".to_string(),
        };
        md += &format!(
            "| {} | {} | {:.1} | {:.1} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {} | {:.0}% |\n",
            s.scenario,
            match &s.variant {
                Some(v) => format!("{}, {v}", s.controller.label()),
                None => s.controller.label().to_string(),
            },
            s.max_path_error_m * 1e3,
            s.rms_path_error_m * 1e3,
            orientation,
            s.traversal_time_s,
            s.path_time_s,
            s.planned_time_s,
            s.true_optimal_time_s,
            s.torque_violations,
            s.empty_bound_ticks,
            s.saturated_share * 100.0
        );
    }
    md
}

/// The fault table: PTVC and PVC without faults and under each of `faults`, one run each;
/// writes `out/<scenario>/faults.{md,json}`.
pub fn fault_table(scenario: &Scenario, out: &Path, faults: &[Fault]) -> Result<CompareReport> {
    let dir = out.join(&scenario.name);
    std::fs::create_dir_all(&dir).map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
    let cases: Vec<Option<Fault>> = std::iter::once(None).chain(faults.iter().copied().map(Some)).collect();
    let summaries = with_arm!(scenario, arm => {
        let prep = experiment::prepare(scenario, arm)?;
        let mut summaries = Vec::new();
        for case in &cases {
            for c in [Controller::Ptvc, Controller::Pvc] {
                let options = RunOptions { faults: case.iter().copied().collect(), ..RunOptions::default() };
                summaries.push(experiment::simulate(&prep, c, &options)?.summary);
            }
        }
        summaries
    });
    let mut md = String::from(
        "| scenario | fault | controller | outcome | max dev (mm) | RMS dev (mm) | time (s) | violations |\n\
         |---|---|---|---|---:|---:|---:|---:|\n",
    );
    for s in &summaries {
        let outcome = match (&s.stopped, s.finished) {
            (Some(why), _) => why.clone(),
            (None, true) => "completed at rest".to_string(),
            (None, false) => "did not finish in the time allowed".to_string(),
        };
        let time = if s.finished {
            s.traversal_time_s
        } else {
            s.ticks as f64 / scenario.simulation.control_rate_hz
        };
        md += &format!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {:.3} | {} |\n",
            s.scenario,
            s.faults.first().map_or("none", String::as_str),
            s.controller.label(),
            outcome,
            s.max_path_error_m * 1e3,
            s.rms_path_error_m * 1e3,
            time,
            s.torque_violations,
        );
    }
    write_report(&dir, "faults", &md, &summaries)?;
    Ok(CompareReport { summaries, markdown: md })
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

/// Writes a result twice: `dir/stem.md` (the Markdown table) and `dir/stem.json` (the data).
pub(crate) fn write_report(
    dir: &Path,
    stem: &str,
    markdown: &str,
    data: &impl serde::Serialize,
) -> Result<()> {
    write_text(&dir.join(format!("{stem}.md")), markdown)?;
    let json = serde_json::to_string_pretty(data).map_err(|e| Error::Io(e.to_string()))?;
    write_text(&dir.join(format!("{stem}.json")), &json)
}

/// Runs all controllers on a scenario; writes `summary.json`, `summary.md` and the plots to
/// `out/<scenario>/`.
pub fn compare(
    scenario: &Scenario,
    out: &Path,
    progress: Option<&indicatif::ProgressBar>,
) -> Result<CompareReport> {
    let dir = out.join(&scenario.name);
    std::fs::create_dir_all(&dir).map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
    let mut notes = Vec::new();
    let runs = with_arm!(scenario, arm => {
        let prep = experiment::prepare(scenario, arm)?;
        let mut runs = Vec::new();
        for c in Controller::ALL {
            if let Some(p) = progress {
                p.set_message(format!("{} {}", scenario.name, c.label()));
            }
            runs.push(experiment::simulate(&prep, c, &RunOptions::default())?);
            if let Some(p) = progress {
                p.inc(1);
            }
        }
        crate::plots::figures(&prep, &runs, &dir)?;
        // What a planning torque reserve buys (standard practice in PVC; the paper plans with
        // 100%): PTVC on a plan made with 90% of the limits.
        if scenario.limits.plan_reserve >= 1.0 {
            let mut reserved = scenario.clone();
            reserved.limits.plan_reserve = 0.9;
            let floor = prep.true_optimal_time;
            match experiment::prepare(&reserved, arm) {
                Ok(mut prep) => {
                    prep.true_optimal_time = floor; // the physical floor is with the full limits
                    runs.push(experiment::simulate(&prep, Controller::Ptvc, &RunOptions::default())?);
                }
                // The comparison stands without this extra row; say why it is missing.
                Err(e) => notes.push(format!(
                    "{}: PTVC on a plan at 90% of the torque limits not run: that plan failed: {e}",
                    scenario.name
                )),
            }
            if let Some(p) = progress {
                p.inc(1);
            }
        }
        runs
    });

    let summaries: Vec<RunSummary> = runs.iter().map(|r| r.summary.clone()).collect();
    let mut markdown = markdown_table(&summaries);
    for note in &notes {
        markdown += &format!("\n{note}\n");
    }
    write_report(&dir, "summary", &markdown, &summaries)?;
    Ok(CompareReport { summaries, markdown })
}

/// The paper's scenarios, built into the binary.
pub const BUILT_IN_SCENARIOS: [(&str, &str); 3] = [
    ("s1-circle.toml", include_str!("../../scenarios/s1-circle.toml")),
    ("s2-arcs-line.toml", include_str!("../../scenarios/s2-arcs-line.toml")),
    ("s3-3d-arcs.toml", include_str!("../../scenarios/s3-3d-arcs.toml")),
];

/// The URDF arms' scenarios (issue 14), built into the binary with their URDFs.
pub const BUILT_IN_URDF_SCENARIOS: [(&str, &str, &str); 3] = [
    (
        "s5-ur5.toml",
        include_str!("../../scenarios/s5-ur5.toml"),
        include_str!("../../tests/golden/urdf/ur5_robot.urdf"),
    ),
    (
        "s6-panda.toml",
        include_str!("../../scenarios/s6-panda.toml"),
        include_str!("../../tests/golden/urdf/panda.urdf"),
    ),
    (
        "s7-so101.toml",
        include_str!("../../scenarios/s7-so101.toml"),
        include_str!("../../tests/golden/urdf/so101.urdf"),
    ),
];

/// Every built-in scenario, parsed.
pub fn built_in_scenarios() -> Result<Vec<Scenario>> {
    let paper = BUILT_IN_SCENARIOS.iter().map(|(file, text)| Scenario::parse(text, file));
    let urdf =
        BUILT_IN_URDF_SCENARIOS.iter().map(|(file, text, urdf)| Scenario::parse_with_urdf(text, file, urdf));
    paper.chain(urdf).collect()
}

/// The demo: every built-in scenario, all controllers, summary and plots in `out`.
pub fn demo(out: &Path, json: bool) -> Result<()> {
    let started = std::time::Instant::now();
    std::fs::create_dir_all(out).map_err(|e| Error::Io(format!("{}: {e}", out.display())))?;
    let scenarios = built_in_scenarios()?;
    let bar = indicatif::ProgressBar::new((scenarios.len() * (Controller::ALL.len() + 1)) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut all = Vec::new();
    for sc in &scenarios {
        bar.set_message(format!("planning {}", sc.name));
        let report = compare(sc, out, Some(&bar))?;
        all.extend(report.summaries);
    }
    bar.finish_and_clear();
    let markdown = markdown_table(&all);
    write_report(out, "summary", &markdown, &all)?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&all).map_err(|e| Error::Io(e.to_string()))?);
    } else {
        out!("{markdown}");
        outln!(
            "\nplots (PNG, SVG) and summaries written to {}/ in {:.1} s{}",
            out.display(),
            started.elapsed().as_secs_f64(),
            if crate::plots::fonts_available() {
                ""
            } else {
                " (no TrueType font found: plots have no labels; set PTVC_FONT)"
            }
        );
    }
    Ok(())
}
