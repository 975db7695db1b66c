//! The paper's convergence analysis as tools: the conceptual example of Section 2.1, the
//! fundamental path-convergence equation ṙ = r(R² − r²) (53), the n-transversal error dynamics
//! δ̇ = −Ṙ − δ(2R² + 3Rδ + δ²) (56) and its linearisation δ̇ = −Ṙ − 2R²δ (57).

use crate::plots::{write_figure, Panel, Series};
use crate::with_arm;
use crate::{Error, Result};
use plotters::style::RGBColor;
use serde::Serialize;
use std::path::Path;

/// One classic RK4 step of ẏ = f(t, y).
fn rk4<const D: usize>(f: &impl Fn(f64, &[f64; D]) -> [f64; D], t: f64, y: &[f64; D], h: f64) -> [f64; D] {
    let add = |a: &[f64; D], b: &[f64; D], s: f64| std::array::from_fn(|i| a[i] + s * b[i]);
    let k1 = f(t, y);
    let k2 = f(t + h / 2.0, &add(y, &k1, h / 2.0));
    let k3 = f(t + h / 2.0, &add(y, &k2, h / 2.0));
    let k4 = f(t + h, &add(y, &k3, h));
    std::array::from_fn(|i| y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

/// Integrates ẏ = f(t, y) from y0 over [0, t_end] with step h; returns (t, y) samples.
pub fn integrate<const D: usize>(
    f: impl Fn(f64, &[f64; D]) -> [f64; D],
    y0: [f64; D],
    t_end: f64,
    h: f64,
) -> Vec<(f64, [f64; D])> {
    let steps = (t_end / h).ceil() as usize;
    let mut out = Vec::with_capacity(steps + 1);
    let mut y = y0;
    out.push((0.0, y));
    for k in 0..steps {
        y = rk4(&f, k as f64 * h, &y, h);
        out.push(((k + 1) as f64 * h, y));
    }
    out
}

/// The conceptual example (8)–(9): the circle x1² + x2² = R² traversed at angular rate ω with
/// the path-stability term (7).
pub fn conceptual_example(radius: f64, omega: f64, x0: [f64; 2], t_end: f64, h: f64) -> Vec<(f64, [f64; 2])> {
    integrate(
        |_, x| {
            let stab = radius * radius - (x[0] * x[0] + x[1] * x[1]);
            [omega * x[1] + x[0] * stab, -omega * x[0] + x[1] * stab]
        },
        x0,
        t_end,
        h,
    )
}

/// The closed form (12): r(t) = R / √(1 + k e^(−2R²t)), k = R²/r(0)² − 1.
pub fn closed_form_radius(radius: f64, r0: f64, t: f64) -> f64 {
    let k = radius * radius / (r0 * r0) - 1.0;
    radius / (1.0 + k * (-2.0 * radius * radius * t).exp()).sqrt()
}

/// (53): ṙ = r(R(t)² − r²).
pub fn radius_response(r_of_t: impl Fn(f64) -> f64, r0: f64, t_end: f64, h: f64) -> Vec<(f64, f64)> {
    integrate(|t, r| [r[0] * (r_of_t(t).powi(2) - r[0] * r[0])], [r0], t_end, h)
        .into_iter()
        .map(|(t, r)| (t, r[0]))
        .collect()
}

/// (56), or with `linear` (57): the deviation δ = r − R driven by Ṙ.
pub fn deviation_response(
    r_of_t: impl Fn(f64) -> f64,
    r_dot: impl Fn(f64) -> f64,
    delta0: f64,
    linear: bool,
    t_end: f64,
    h: f64,
) -> Vec<(f64, f64)> {
    integrate(
        |t, d| {
            let (big_r, d) = (r_of_t(t), d[0]);
            let damping =
                if linear { 2.0 * big_r * big_r } else { 2.0 * big_r * big_r + 3.0 * big_r * d + d * d };
            [-r_dot(t) - d * damping]
        },
        [delta0],
        t_end,
        h,
    )
    .into_iter()
    .map(|(t, d)| (t, d[0]))
    .collect()
}

/// What `ptvc analyze transversal` measured.
#[derive(Clone, Debug, Serialize)]
pub struct TransversalReport {
    /// Largest |δ_(56) − (r − R)_(53)| over the Figure 4 cases: (56) is (53) rewritten.
    pub eq56_max_error: f64,
    /// Small deviation (|δ| ≤ 0.01 m): largest |δ_(57) − δ_(56)| relative to max |δ|.
    pub eq57_small_relative_error: f64,
    /// Large deviation (r(0) = 3 for R(0) = 1): the same, where (57) no longer holds.
    pub eq57_large_relative_error: f64,
    /// Largest |r − R| over the last half of each Figure 3 run, per ω (rad/s).
    pub figure3_late_deviation: Vec<(f64, f64)>,
}

const COLORS: [RGBColor; 4] =
    [RGBColor(200, 30, 30), RGBColor(30, 90, 200), RGBColor(20, 150, 60), RGBColor(230, 150, 20)];

/// The lighter shade used for a reference R(t) next to its response r(t).
fn light(c: RGBColor) -> RGBColor {
    RGBColor(c.0 / 2 + 128, c.1 / 2 + 128, c.2 / 2 + 128)
}

/// Figures 3 and 4 and the numerical checks of (56) and (57); plots into `out`.
pub fn transversal(out: &Path) -> Result<TransversalReport> {
    std::fs::create_dir_all(out).map_err(|e| Error::Io(format!("{}: {e}", out.display())))?;
    let h = 1e-3;
    // Figure 3: R(t) = 2 + sin(ωt), from r(0) = R(0) = 2.
    let mut series = Vec::new();
    let mut late = Vec::new();
    for (i, omega) in [0.0, 0.5, 1.0, 2.0].into_iter().enumerate() {
        let big_r = move |t: f64| 2.0 + (omega * t).sin();
        let r = radius_response(big_r, 2.0, 10.0, h);
        let worst =
            r.iter().filter(|(t, _)| *t >= 5.0).map(|(t, r)| (r - big_r(*t)).abs()).fold(0.0, f64::max);
        late.push((omega, worst));
        series.push(Series {
            label: format!("R(t), ω = {omega}"),
            color: light(COLORS[i]),
            points: r.iter().map(|(t, _)| (*t, big_r(*t))).collect(),
        });
        series.push(Series { label: format!("r(t), ω = {omega}"), color: COLORS[i], points: r });
    }
    let fig3 = Panel {
        title: "Figure 3: ṙ = r(R² − r²) for R(t) = 2 + sin(ωt)".into(),
        x_label: "t (s)".into(),
        y_label: "r, R".into(),
        series,
        equal_axes: false,
    };
    write_figure(&out.join("figure3"), &[fig3], 900, 480)?;

    // Figure 4: R(t) = 2 ± e^(−t) and 2 ± 1/log(e + t), r(0) = 3 where R(0) = 1 and back.
    type Law = (&'static str, fn(f64) -> f64, fn(f64) -> f64, f64);
    let laws: [Law; 4] = [
        ("2 + e^−t", |t| 2.0 + (-t).exp(), |t| -(-t).exp(), 1.0),
        ("2 − e^−t", |t| 2.0 - (-t).exp(), |t| (-t).exp(), 3.0),
        (
            "2 + 1/log(e+t)",
            |t| 2.0 + 1.0 / (std::f64::consts::E + t).ln(),
            |t| -1.0 / ((std::f64::consts::E + t) * (std::f64::consts::E + t).ln().powi(2)),
            1.0,
        ),
        (
            "2 − 1/log(e+t)",
            |t| 2.0 - 1.0 / (std::f64::consts::E + t).ln(),
            |t| 1.0 / ((std::f64::consts::E + t) * (std::f64::consts::E + t).ln().powi(2)),
            3.0,
        ),
    ];
    let mut series = Vec::new();
    let mut eq56 = 0.0f64;
    for (i, (name, big_r, r_dot, r0)) in laws.into_iter().enumerate() {
        let r = radius_response(big_r, r0, 6.0, h);
        let delta = deviation_response(big_r, r_dot, r0 - big_r(0.0), false, 6.0, h);
        for ((t, r), (_, d)) in r.iter().zip(&delta) {
            eq56 = eq56.max((d - (r - big_r(*t))).abs());
        }
        series.push(Series {
            label: format!("R = {name}"),
            color: light(COLORS[i]),
            points: r.iter().map(|(t, _)| (*t, big_r(*t))).collect(),
        });
        series.push(Series { label: format!("r, r(0) = {r0}"), color: COLORS[i], points: r });
    }
    let fig4 = Panel {
        title: "Figure 4: convergence of r(t) for time-varying R(t)".into(),
        x_label: "t (s)".into(),
        y_label: "r, R".into(),
        series,
        equal_axes: false,
    };
    write_figure(&out.join("figure4"), &[fig4], 900, 480)?;

    // (57) against (56): a small deviation on a slowly varying R, and a large one.
    let compare = |big_r: fn(f64) -> f64, r_dot: fn(f64) -> f64, d0: f64| {
        let exact = deviation_response(big_r, r_dot, d0, false, 8.0, h);
        let lin = deviation_response(big_r, r_dot, d0, true, 8.0, h);
        let scale = exact.iter().map(|(_, d)| d.abs()).fold(0.0, f64::max);
        exact.iter().zip(&lin).map(|((_, a), (_, b))| (a - b).abs()).fold(0.0, f64::max) / scale
    };
    let small = compare(|t| 2.0 + 0.1 * (0.5 * t).sin(), |t| 0.05 * (0.5 * t).cos(), 0.01);
    let large = compare(|t| 2.0 - (-t).exp(), |t| (-t).exp(), 2.0);
    let report = TransversalReport {
        eq56_max_error: eq56,
        eq57_small_relative_error: small,
        eq57_large_relative_error: large,
        figure3_late_deviation: late,
    };
    std::fs::write(out.join("transversal.json"), serde_json::to_string_pretty(&report).unwrap_or_default())
        .map_err(|e| Error::Io(format!("{}: {e}", out.display())))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_conceptual_example_converges_as_the_closed_form_12_at_rate_2r2() {
        // (8)–(9) from r(0) = 2 ≠ R = 1.5, with ω free: (10) decouples r from θ.
        for omega in [0.0, 1.3, -4.0] {
            let (big_r, r0) = (1.5, 2.0);
            let run = conceptual_example(big_r, omega, [r0, 0.0], 3.0, 1e-4);
            for (t, x) in run.iter().step_by(500) {
                let r = (x[0] * x[0] + x[1] * x[1]).sqrt();
                assert!(
                    (r - closed_form_radius(big_r, r0, *t)).abs() < 1e-9,
                    "ω = {omega}, t = {t}: r = {r}"
                );
            }
            // (11): the angle turns at −ω whatever r does.
            let (t, x) = run[20_000];
            let theta = x[1].atan2(x[0]);
            let expected = (-omega * t).rem_euclid(std::f64::consts::TAU);
            let diff = (theta.rem_euclid(std::f64::consts::TAU) - expected).abs();
            assert!(diff.min(std::f64::consts::TAU - diff) < 1e-6, "θ̇ = −ω");
            // R − r = O(e^(−2R²t)): the late log-slope is −2R².
            let e = |k: usize| {
                let x = run[k].1;
                ((x[0] * x[0] + x[1] * x[1]).sqrt() - big_r).abs().ln()
            };
            let slope = (e(25_000) - e(15_000)) / (run[25_000].0 - run[15_000].0);
            assert!((slope + 2.0 * big_r * big_r).abs() < 1e-3, "rate {slope} vs {}", -2.0 * big_r * big_r);
        }
    }

    #[test]
    fn error_dynamics_56_is_exact_and_57_holds_for_small_deviations() {
        let dir = std::env::temp_dir().join(format!("ptvc-analysis-{}", std::process::id()));
        let report = transversal(&dir).unwrap();
        assert!(report.eq56_max_error < 1e-8, "(56) = (53) rewritten: {}", report.eq56_max_error);
        assert!(
            report.eq57_small_relative_error < 0.05,
            "(57) for small δ: {}",
            report.eq57_small_relative_error
        );
        assert!(
            report.eq57_large_relative_error > 0.2,
            "(57) fails for large δ: {}",
            report.eq57_large_relative_error
        );
        // Figure 3: the faster R varies, the larger the deviation (Section 6.2).
        let late: Vec<f64> = report.figure3_late_deviation.iter().map(|(_, d)| *d).collect();
        assert!(late[0] < 1e-6 && late.windows(2).all(|w| w[0] < w[1]), "{late:?}");
        assert!(dir.join("figure3.png").exists() && dir.join("figure4.svg").exists());
    }
}

/// One row of the deviation-aware planning trade-off.
#[derive(Clone, Debug, Serialize)]
pub struct TradeoffRow {
    /// Scenario.
    pub scenario: String,
    /// δmax (m); `None` for the plan without the deviation rule.
    pub deviation_bound_m: Option<f64>,
    /// Planned time T (s).
    pub planned_time_s: f64,
    /// PTVC traversal time on the board (σ at s_f and at rest) (s).
    pub traversal_time_s: f64,
    /// PTVC max and RMS distance to the path (m).
    pub max_path_error_m: f64,
    /// RMS distance (m).
    pub rms_path_error_m: f64,
    /// The run finished at rest.
    pub finished: bool,
}

/// The δmax values of the trade-off study (m).
pub const TRADEOFF_BOUNDS: [f64; 5] = [0.05, 0.02, 0.01, 0.005, 0.002];

/// Deviation-aware planning on the board: for each scenario, PTVC on the plain plan and on
/// plans with each δmax of [`TRADEOFF_BOUNDS`] (see [`crate::pipeline::deviation_caps`]);
/// writes `out/tradeoff.{md,json}` and a plot of max deviation against traversal time.
pub fn deviation_tradeoff(scenarios: &[crate::scenario::Scenario], out: &Path) -> Result<Vec<TradeoffRow>> {
    use crate::experiment::{prepare, simulate, Controller, RunOptions};
    std::fs::create_dir_all(out).map_err(|e| Error::Io(format!("{}: {e}", out.display())))?;
    let mut rows = Vec::new();
    for sc in scenarios {
        for bound in std::iter::once(None).chain(TRADEOFF_BOUNDS.iter().copied().map(Some)) {
            let mut variant = sc.clone();
            variant.planner.deviation_bound = bound;
            let run = with_arm!(variant, arm => {
                let prep = prepare(&variant, arm)?;
                simulate(&prep, Controller::Ptvc, &RunOptions::default())?
            });
            let s = run.summary;
            rows.push(TradeoffRow {
                scenario: sc.name.clone(),
                deviation_bound_m: bound,
                planned_time_s: s.planned_time_s,
                traversal_time_s: s.traversal_time_s,
                max_path_error_m: s.max_path_error_m,
                rms_path_error_m: s.rms_path_error_m,
                finished: s.finished,
            });
        }
    }
    let mut md = String::from(
        "| scenario | δmax (mm) | T (s) | traversal (s) | max dev (mm) | RMS dev (mm) |\n|---|---:|---:|---:|---:|---:|\n",
    );
    for r in &rows {
        md += &format!(
            "| {} | {} | {:.3} | {:.3} | {:.1} | {:.1} |\n",
            r.scenario,
            r.deviation_bound_m.map_or("none".to_string(), |d| format!("{:.0}", d * 1e3)),
            r.planned_time_s,
            r.traversal_time_s,
            r.max_path_error_m * 1e3,
            r.rms_path_error_m * 1e3
        );
    }
    crate::comparison::write_report(out, "tradeoff", &md, &rows)?;
    // One panel per scenario, max and RMS deviation against T; left to right the plain plan
    // and δmax = 50 … 2 mm.
    let panels: Vec<Panel> = scenarios
        .iter()
        .map(|sc| {
            let mine: Vec<&TradeoffRow> = rows.iter().filter(|r| r.scenario == sc.name).collect();
            let line = |label: &str, color, f: fn(&TradeoffRow) -> f64| Series {
                label: label.into(),
                color,
                points: mine.iter().map(|r| (r.planned_time_s, f(r) * 1e3)).collect(),
            };
            Panel {
                title: format!(
                    "{}: PTVC on the board, plans without and with δmax = 50, 20, 10, 5, 2 mm",
                    sc.name
                ),
                x_label: "planned time T (s)".into(),
                y_label: "deviation (mm)".into(),
                series: vec![
                    line("max deviation", COLORS[0], |r| r.max_path_error_m),
                    line("RMS deviation", COLORS[1], |r| r.rms_path_error_m),
                ],
                equal_axes: false,
            }
        })
        .collect();
    write_figure(&out.join("tradeoff"), &panels, 900, 360)?;
    Ok(rows)
}
