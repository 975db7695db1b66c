//! The paper's figures (PNG and SVG): tool path, torques with limits, path velocity against
//! the nominal, and the deviation over time. The experiments that produce the runs are in
//! [`crate::comparison`].
//!
//! Text is drawn with plotters' pure-Rust `ab_glyph` path from a TrueType font found at run
//! time in the usual system folders (or `PTVC_FONT`); without one the plots are still written,
//! without labels.

use crate::arm::Arm;
use crate::experiment::{self, Controller, LogRow, Prepared, Run};
use crate::scenario::RobotKind;
use crate::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// True once a font is registered for plot text.
pub(crate) fn fonts_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let mut candidates: Vec<PathBuf> =
            std::env::var_os("PTVC_FONT").map(PathBuf::from).into_iter().collect();
        for dir in [
            "/usr/share/fonts",
            "/usr/local/share/fonts",
            "/Library/Fonts",
            "/System/Library/Fonts",
            "C:\\Windows\\Fonts",
        ] {
            collect_fonts(Path::new(dir), 0, &mut candidates);
        }
        // Prefer a plain sans face.
        candidates.sort_by_key(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().to_lowercase()).unwrap_or_default();
            let plain = name.contains("sans")
                && !name.contains("bold")
                && !name.contains("oblique")
                && !name.contains("italic")
                && !name.contains("mono");
            (!name.starts_with("dejavusans.") && !plain, name.len())
        });
        for path in candidates {
            if let Ok(bytes) = std::fs::read(&path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

fn collect_fonts(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() && depth < 4 {
            collect_fonts(&p, depth + 1, out);
        } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ttf")) {
            out.push(p);
        }
    }
}

/// One line of a chart.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

/// One panel: title, axes and lines.
pub struct Panel {
    /// Title.
    pub title: String,
    /// x-axis label.
    pub x_label: String,
    /// y-axis label.
    pub y_label: String,
    /// Lines.
    pub series: Vec<Series>,
    /// Equal scale on both axes (for paths in the plane).
    pub equal_axes: bool,
}

const PTVC_COLOR: RGBColor = RGBColor(200, 30, 30);
const PVC_COLOR: RGBColor = RGBColor(30, 90, 200);
const TT_COLOR: RGBColor = RGBColor(230, 150, 20);
const REF_COLOR: RGBColor = RGBColor(0, 0, 0);
const LIMIT_COLOR: RGBColor = RGBColor(20, 150, 60);

fn color_of(c: Controller) -> RGBColor {
    match c {
        Controller::Ptvc => PTVC_COLOR,
        Controller::Pvc => PVC_COLOR,
        Controller::Tt => TT_COLOR,
    }
}

fn bounds(panel: &Panel) -> (f64, f64, f64, f64) {
    let pts =
        panel.series.iter().flat_map(|s| s.points.iter()).filter(|p| p.0.is_finite() && p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        let d = (b - a).abs().max(1e-6) * 0.05;
        (a - d, b + d)
    };
    let (mut x0, mut x1) = pad(x0, x1);
    let (mut y0, mut y1) = pad(y0, y1);
    if panel.equal_axes {
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let half = (x1 - x0).max(y1 - y0) / 2.0;
        (x0, x1, y0, y1) = (cx - half, cx + half, cy - half, cy + half);
    }
    (x0, x1, y0, y1)
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> std::result::Result<(), String> {
    let (x0, x1, y0, y1) = bounds(panel);
    let text = fonts_available();
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if text {
        builder.caption(&panel.title, ("sans-serif", 18)).x_label_area_size(36).y_label_area_size(56);
    } else {
        builder.x_label_area_size(0).y_label_area_size(0);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|e| e.to_string())?;
    let mut mesh = chart.configure_mesh();
    mesh.light_line_style(RGBColor(235, 235, 235));
    if text {
        mesh.x_desc(&panel.x_label).y_desc(&panel.y_label).label_style(("sans-serif", 13));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(|e| e.to_string())?;
    for s in &panel.series {
        // One-pixel solid lines only: plotters draws stray segments for steep thick or
        // dashed lines (one-tick torque jumps are steep).
        let style = ShapeStyle::from(&s.color).stroke_width(1);
        let pts: Vec<(f64, f64)> =
            s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite()).collect();
        let color = s.color;
        let drawn = chart.draw_series(LineSeries::new(pts, style)).map_err(|e| e.to_string())?;
        if !s.label.is_empty() {
            drawn.label(s.label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], ShapeStyle::from(&color).stroke_width(2))
            });
        }
    }
    if text {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    panels: &[Panel],
) -> std::result::Result<(), String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(|e| e.to_string())
}

/// Writes stacked panels as `stem.png` and `stem.svg`.
pub fn write_figure(stem: &Path, panels: &[Panel], width: u32, height_per_panel: u32) -> Result<()> {
    let size = (width, height_per_panel * panels.len() as u32);
    let png = stem.with_extension("png");
    let svg = stem.with_extension("svg");
    let fail = |p: &Path, e: String| Error::Io(format!("{}: {e}", p.display()));
    draw_all(BitMapBackend::new(&png, size).into_drawing_area(), panels).map_err(|e| fail(&png, e))?;
    draw_all(SVGBackend::new(&svg, size).into_drawing_area(), panels).map_err(|e| fail(&svg, e))?;
    Ok(())
}

fn tool_series(run: &Run, a: usize, b: usize) -> Vec<(f64, f64)> {
    run.log.iter().map(|r| (r.x[a], r.x[b])).collect()
}

/// The paper's three figures for a scenario, plus the path deviation over time.
pub fn figures<A: Arm<N>, const N: usize>(prep: &Prepared<A, N>, runs: &[Run], dir: &Path) -> Result<()> {
    let sc = &prep.scenario;
    // The desired Cartesian path, sampled densely.
    let desired: Vec<[f64; 3]> = prep.curve.points(2000).iter().map(|p| [p.x, p.y, p.z]).collect();

    let planar = sc.robot.kind == RobotKind::Planar2;
    let projections: &[(usize, usize)] = if planar { &[(0, 1)] } else { &[(0, 1), (0, 2), (1, 2)] };
    let mut panels = Vec::new();
    for &(a, b) in projections {
        let mut series = vec![Series {
            label: "desired".into(),
            color: REF_COLOR,
            points: desired.iter().map(|p| (p[a], p[b])).collect(),
        }];
        for run in runs {
            series.push(Series {
                label: run.summary.controller.label().into(),
                color: color_of(run.summary.controller),
                points: tool_series(run, a, b),
            });
        }
        panels.push(Panel {
            title: format!("{}: tool position, desired vs actual (x{} vs x{})", sc.name, a + 1, b + 1),
            x_label: format!("x{} (m)", a + 1),
            y_label: format!("x{} (m)", b + 1),
            series,
            equal_axes: true,
        });
    }
    write_figure(&dir.join("path"), &panels, 760, if planar { 700 } else { 520 })?;

    // Torques with the true limits, per joint (Figures 6, 9, 12).
    let mut panels = Vec::new();
    for i in 0..N {
        let mut series = Vec::new();
        for run in runs.iter().filter(|r| r.summary.controller != Controller::Tt) {
            let c = run.summary.controller;
            series.push(Series {
                label: format!("τ{} {}", i + 1, c.label()),
                color: color_of(c),
                points: run.log.iter().map(|r| (r.t, r.tau[i])).collect(),
            });
        }
        if let Some(run) = runs.iter().find(|r| r.summary.controller == Controller::Ptvc) {
            let lim: Vec<(f64, f64)> = run.log.iter().map(|r| (r.t, r.tau_limit[i])).collect();
            series.push(Series {
                label: "true limit (PTVC run)".into(),
                color: LIMIT_COLOR,
                points: lim.clone(),
            });
            series.push(Series {
                label: String::new(),
                color: LIMIT_COLOR,
                points: lim.iter().map(|&(t, l)| (t, -l)).collect(),
            });
        }
        let plan = sc.limits.plan[i] * sc.limits.plan_reserve;
        let t_end = runs.iter().filter_map(|r| r.log.last()).map(|r| r.t).fold(0.0, f64::max);
        series.push(Series {
            label: "planned limit".into(),
            color: RGBColor(120, 120, 120),
            points: vec![(0.0, plan), (t_end, plan)],
        });
        series.push(Series {
            label: String::new(),
            color: RGBColor(120, 120, 120),
            points: vec![(0.0, -plan), (t_end, -plan)],
        });
        panels.push(Panel {
            title: format!("{}: joint {} torque", sc.name, i + 1),
            x_label: "t (s)".into(),
            y_label: "τ (N m)".into(),
            series,
            equal_axes: false,
        });
    }
    write_figure(&dir.join("torques"), &panels, 900, 330)?;

    // Path velocity against the nominal (Figures 7, 10, 13).
    let law = experiment::nominal_time_law(&prep.planned.plan.s, &prep.planned.plan.b);
    let velocity_panel = |title: &str, x_label: &str, nominal: Vec<(f64, f64)>, x: fn(&LogRow) -> f64| {
        let mut series =
            vec![Series { label: "nominal ṡ (time optimal)".into(), color: REF_COLOR, points: nominal }];
        for run in runs.iter().filter(|r| r.summary.controller != Controller::Tt) {
            let c = run.summary.controller;
            let points = run.log.iter().map(|r| (x(r), r.sigma_dot)).collect();
            series.push(Series { label: format!("σ̇ {}", c.label()), color: color_of(c), points });
        }
        Panel {
            title: format!("{}: {title}", sc.name),
            x_label: x_label.into(),
            y_label: "σ̇ (m/s)".into(),
            series,
            equal_axes: false,
        }
    };
    let velocity = velocity_panel(
        "path velocity over time",
        "t (s)",
        law.iter().map(|&(t, _, v)| (t, v)).collect(),
        |r| r.t,
    );
    let along = velocity_panel(
        "path velocity along the path",
        "σ (m)",
        law.iter().map(|&(_, s, v)| (s, v)).collect(),
        |r| r.sigma,
    );
    let mut series = Vec::new();
    for run in runs {
        let c = run.summary.controller;
        series.push(Series {
            label: c.label().into(),
            color: color_of(c),
            points: run.log.iter().map(|r| (r.t, r.path_error * 1e3)).collect(),
        });
    }
    let deviation = Panel {
        title: format!("{}: distance of the tool to the path", sc.name),
        x_label: "t (s)".into(),
        y_label: "deviation (mm)".into(),
        series,
        equal_axes: false,
    };
    write_figure(&dir.join("velocity"), &[velocity, along], 900, 380)?;
    // Where the path fixes the tool's orientation, its error under the position's.
    let orientation: Vec<Series> = runs
        .iter()
        .filter(|r| r.log.iter().any(|row| row.orientation_error.is_some()))
        .map(|run| Series {
            label: run.summary.controller.label().into(),
            color: color_of(run.summary.controller),
            points: run
                .log
                .iter()
                .filter_map(|r| r.orientation_error.map(|e| (r.t, e.to_degrees())))
                .collect(),
        })
        .collect();
    if orientation.is_empty() {
        write_figure(&dir.join("deviation"), &[deviation], 900, 380)?;
    } else {
        let angles = Panel {
            title: format!("{}: orientation error of the tool", sc.name),
            x_label: "t (s)".into(),
            y_label: "orientation error (°)".into(),
            series: orientation,
            equal_axes: false,
        };
        write_figure(&dir.join("deviation"), &[deviation, angles], 900, 380)?;
    }
    Ok(())
}
