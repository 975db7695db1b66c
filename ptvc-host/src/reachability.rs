//! The time-optimal profile by reachability analysis (after Pham & Pham, *A new approach to
//! time-optimal path parameterization based on reachability analysis*, IEEE T-RO 2018), on
//! the same discretisation and the same constraints as the SOCP of [`crate::planner`]: every
//! constraint of interval k involves only its end speeds (b_k, b_k+1) ([`planner::Row`]).
//!
//! A backward pass computes the controllable sets K_k = [lo_k, hi_k] — the b_k from which the
//! rest of the path can still be traversed to rest — by two 2-variable LPs per interval; a
//! forward pass then takes at every interval the largest b_k+1 ∈ K_k+1 that the interval
//! allows from b_k. O(K·r) work for r rows per interval, against the interior-point solve of
//! the SOCP.
//!
//! Optimality. The travel time decreases in every b_k. When every row has coefficients of
//! opposite signs or one of them zero (α·β ≤ 0, a "lattice" row), the feasible set is closed
//! under the componentwise maximum, so it has a greatest element, which is the optimum of
//! any such objective and exactly what the greedy forward pass constructs. Rows with α, β > 0
//! (the velocity term c b outweighs m/(2Δs), near points where some M f′ vanishes) break
//! this; then the profile is feasible but may not be optimal, and [`solve`] says so
//! ([`Reachability::lattice`]) so that the caller can polish it with the SOCP.

// `!(a > b)` is used on purpose: it is true for NaN, which must fail every check.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::planner::{self, b_unit, constraints, GridPoint, Plan, PlanError, PlanLimits, Row};
use std::time::Instant;

/// b above this many units (of [`planner::b_unit`]) counts as unbounded: the cap toppra
/// calls "sd² cap", for grid points where no constraint bounds the speed.
pub const B_CAP_UNITS: f64 = 1e9;

/// A profile from reachability analysis.
#[derive(Clone, Debug)]
pub struct Reachability {
    /// The profile.
    pub plan: Plan,
    /// Every row was a lattice row: the profile is the optimum of the discretisation.
    pub lattice: bool,
    /// Some b reached [`B_CAP_UNITS`].
    pub capped: bool,
}

/// A half-plane a·(x, y) ≤ c.
#[derive(Clone, Copy, Debug)]
struct Half {
    a: f64,
    b: f64,
    c: f64,
}

/// The time-optimal profile by reachability analysis (see the module documentation).
pub fn solve<const N: usize>(
    points: &[GridPoint<N>],
    limits: &PlanLimits<N>,
) -> Result<Reachability, PlanError> {
    let started = Instant::now();
    let k_int = points.len() - 1;
    planner::check_ends(points, limits)?;
    let (rows, caps) = constraints(points, limits);
    let unit = b_unit(points, &rows, &caps);
    let cap: Vec<f64> = caps.iter().map(|c| (c / unit).min(B_CAP_UNITS)).collect();
    // Rows per interval, normalised to unit largest coefficient, b in `unit`s.
    let mut per: Vec<Vec<Half>> = vec![Vec::new(); k_int];
    let mut lattice = true;
    for r in &rows {
        let Row { k, alpha, beta, gamma } = *r;
        let (a, b) = (alpha * unit, beta * unit);
        let scale = a.abs().max(b.abs());
        if !(scale > 0.0) {
            if gamma < -1e-12 * gamma.abs().max(1.0) {
                let (joint, s, torque) = tightest(points, limits);
                return Err(PlanError::Infeasible {
                    unit: "",
                    status: "a constraint independent of the speed is violated".into(),
                    joint,
                    s,
                    torque,
                });
            }
            continue;
        }
        let h = Half { a: a / scale, b: b / scale, c: gamma / scale };
        lattice &= !(h.a > 1e-12 && h.b > 1e-12);
        per[k].push(h);
    }
    // Backward: controllable sets.
    let mut lo = vec![0.0; k_int + 1];
    let mut hi = vec![0.0; k_int + 1];
    for k in (0..k_int).rev() {
        let area = Area { x: (0.0, cap[k]), y: (lo[k + 1], hi[k + 1]) };
        let best = lp2(&per[k], area, (1.0, 0.0));
        let least = lp2(&per[k], area, (-1.0, 0.0));
        match (best, least) {
            (Some(b), Some(l)) => {
                hi[k] = b.0;
                lo[k] = l.0.max(0.0).min(b.0);
            }
            _ => {
                let (joint, s, torque) = tightest(points, limits);
                return Err(PlanError::Infeasible {
                    unit: "",
                    status: format!("no speed at s = {} can be brought to rest at the end", points[k].s),
                    joint,
                    s,
                    torque,
                });
            }
        }
    }
    if lo[0] > 1e-9 {
        let (joint, s, torque) = tightest(points, limits);
        return Err(PlanError::Infeasible {
            unit: "",
            status: "the path cannot start from rest".into(),
            joint,
            s,
            torque,
        });
    }
    // Forward: the largest reachable speed in every controllable set.
    let mut x = vec![0.0; k_int + 1];
    for k in 0..k_int {
        let (mut y_lo, mut y_hi) = (lo[k + 1], hi[k + 1]);
        for h in &per[k] {
            let rest = h.c - h.a * x[k];
            if h.b > 1e-15 {
                y_hi = y_hi.min(rest / h.b);
            } else if h.b < -1e-15 {
                y_lo = y_lo.max(rest / h.b);
            }
        }
        // K_k guarantees y_lo ≤ y_hi up to rounding; keep the largest admissible value.
        x[k + 1] = if k + 1 == k_int { 0.0 } else { y_hi.max(y_lo).max(0.0) };
    }
    let capped = x.iter().any(|v| *v >= B_CAP_UNITS * (1.0 - 1e-9));
    let b: Vec<f64> = x.iter().map(|v| v * unit).collect();
    let status = if lattice { "Solved (reachability, exact)" } else { "Solved (reachability)" };
    let n_rows = rows.len();
    let plan = planner::profile(points, b, 0, status.into(), k_int + 1, n_rows, started);
    Ok(Reachability { plan, lattice, capped })
}

fn tightest<const N: usize>(points: &[GridPoint<N>], limits: &PlanLimits<N>) -> (usize, f64, f64) {
    planner::tightest_static_point(points, limits)
}

/// The box [x.0, x.1] × [y.0, y.1] of a 2-variable LP.
#[derive(Clone, Copy, Debug)]
struct Area {
    x: (f64, f64),
    y: (f64, f64),
}

/// max obj·(x, y) over the half-planes inside `area`, by Seidel's incremental algorithm in
/// a fixed order (O(r²) at worst for r rows); `None` when empty.
fn lp2(rows: &[Half], area: Area, obj: (f64, f64)) -> Option<(f64, f64)> {
    let boxed = [
        Half { a: 1.0, b: 0.0, c: area.x.1 },
        Half { a: -1.0, b: 0.0, c: -area.x.0 },
        Half { a: 0.0, b: 1.0, c: area.y.1 },
        Half { a: 0.0, b: -1.0, c: -area.y.0 },
    ];
    if area.x.0 > area.x.1 + tol(area.x.1) || area.y.0 > area.y.1 + tol(area.y.1) {
        return None;
    }
    let mut v =
        (if obj.0 >= 0.0 { area.x.1 } else { area.x.0 }, if obj.1 >= 0.0 { area.y.1 } else { area.y.0 });
    for (j, h) in rows.iter().enumerate() {
        if h.a * v.0 + h.b * v.1 <= h.c + tol(h.c) {
            continue;
        }
        // The optimum moves onto the line a·v = c: v = p + t d.
        let n2 = h.a * h.a + h.b * h.b;
        let p = (h.a * h.c / n2, h.b * h.c / n2);
        let norm = n2.sqrt();
        let d = (-h.b / norm, h.a / norm);
        let (mut t_lo, mut t_hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for g in boxed.iter().chain(&rows[..j]) {
            let slope = g.a * d.0 + g.b * d.1;
            let room = g.c - (g.a * p.0 + g.b * p.1);
            if slope.abs() < 1e-14 {
                if room < -tol(g.c) {
                    return None; // parallel and outside
                }
            } else if slope > 0.0 {
                t_hi = t_hi.min(room / slope);
            } else {
                t_lo = t_lo.max(room / slope);
            }
        }
        if t_lo > t_hi + tol(t_hi) {
            return None;
        }
        let gain = obj.0 * d.0 + obj.1 * d.1;
        let t = if gain > 0.0 {
            t_hi
        } else if gain < 0.0 {
            t_lo
        } else {
            t_lo.max(t_hi.min(0.0))
        };
        let t = if t.is_finite() {
            t
        } else if t_lo.is_finite() {
            t_lo
        } else {
            t_hi
        };
        v = (p.0 + t * d.0, p.1 + t * d.1);
    }
    Some(v)
}

fn tol(x: f64) -> f64 {
    1e-9 * (1.0 + x.abs())
}
