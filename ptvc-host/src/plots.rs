//! Plots, comparisons and the demo.

use crate::experiment::LogRow;
use crate::scenario::Scenario;
use crate::{Error, Result};
use std::path::Path;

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
        text += &v
            .iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(",");
        text += if r.bounds_empty { ",1\n" } else { ",0\n" };
    }
    std::fs::write(path, text).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}

/// A comparison's output.
pub struct CompareReport {
    /// Summaries of the runs.
    pub summaries: Vec<crate::experiment::RunSummary>,
    /// Markdown table.
    pub markdown: String,
}

/// Runs all controllers on a scenario; writes summary and plots to `out`.
pub fn compare(
    _scenario: &Scenario,
    _out: &Path,
    _progress: Option<&indicatif::ProgressBar>,
) -> Result<CompareReport> {
    Err(Error::Input("compare: not built yet".into()))
}

/// The demo.
pub fn demo(_out: &Path, _json: bool) -> Result<()> {
    Err(Error::Input("demo: not built yet".into()))
}
