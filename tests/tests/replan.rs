//! Re-planning on the way (`ptvc_core::replan`) against the host's planner: the same problem
//! (32)–(34) solved by reachability in the core and by the convex program on the host.

use ptvc_core::limits::TorqueLimits;
use ptvc_core::replan::{ReplanConfig, Replanner, MAX_ROW_WORK};
use ptvc_core::robot::Robot;
use ptvc_core::table::Table;
use ptvc_host::experiment::{actuator_limits, prepare, REPLAN_ROWS};
use ptvc_host::pipeline::plan_with_law;
use ptvc_host::planner::travel_time;
use ptvc_host::scenario::Scenario;
use ptvc_host::with_paper_arm;

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(std::path::Path::new(&path)).unwrap()
}

/// The profile re-planned from the start (`first` = 0, as while the start is held) with model
/// `robot` for `table` under `limits`, as (s_k, β̂_k).
fn replanned<R: Robot<f64, N>, const N: usize>(
    robot: R,
    table: Table<'_, f64, N>,
    limits: TorqueLimits<f64, N>,
    reserve: f64,
) -> (Vec<f64>, Vec<f64>) {
    let config = ReplanConfig { max_speedup: 1e3, reserve, rows_per_period: 1, uncertainty: 0.0 };
    let mut replanner = Replanner::<f64, N, REPLAN_ROWS>::new(&table).unwrap();
    let rows = table.rows();
    // Both passes, each row counting up to MAX_ROW_WORK.
    let done = replanner.run(&robot, &table, &limits, &config, None, 0, 2 * MAX_ROW_WORK * rows, || true);
    assert!(done > 0 && !replanner.busy() && replanner.plans() == 1, "{done} rows");
    let s = (0..rows).map(|k| table.s(k).unwrap()).collect();
    let b = (0..rows).map(|k| replanner.beta(k).unwrap()).collect();
    (s, b)
}

/// Torque (29) of a profile at row k (α constant on [s_k, s_k+1]), inside `limits` at the
/// row's joint speed f′ṡ, using at most `reserve` of each joint's headroom beyond the holding
/// torque G where there is headroom.
fn within_limits<R: Robot<f64, N>, const N: usize>(
    robot: &R,
    table: &Table<'_, f64, N>,
    limits: &TorqueLimits<f64, N>,
    s: &[f64],
    b: &[f64],
    reserve: f64,
) -> Result<(), String> {
    // Each interval's α at both of its ends, as the discretisation of (34) has it.
    for (k, end) in (0..s.len() - 1).flat_map(|k| [(k, k), (k, k + 1)]) {
        let row = table.row(end).unwrap();
        let alpha = (b[k + 1] - b[k]) / (2.0 * (s[k + 1] - s[k]));
        let s_dot = b[end].max(0.0).sqrt();
        let qd = row.df * s_dot;
        let qdd = row.df * alpha + row.ddf * b[end];
        let tau = robot.inverse_dynamics(&row.f, &qd, &qdd);
        let (lo, hi) = limits.at(&qd);
        let g = robot.gravity(&row.f);
        let up = |limit: f64, g: f64| if limit > g { g + reserve * (limit - g) } else { limit };
        let down = |limit: f64, g: f64| if limit < g { g + reserve * (limit - g) } else { limit };
        let (lo, hi) = (lo.zip_map(&g, down), hi.zip_map(&g, up));
        for i in 0..N {
            // Round-off of the elimination: 1e-9 of the torque range.
            let slack = 1e-9 * (hi[i] - lo[i]);
            if tau[i] > hi[i] + slack || tau[i] < lo[i] - slack {
                return Err(format!(
                    "interval {k} at row {end}, joint {i}: τ = {} outside [{}, {}]; β {:?}",
                    tau[i],
                    lo[i],
                    hi[i],
                    &b[k.saturating_sub(3)..(k + 4).min(b.len())]
                ));
            }
        }
    }
    Ok(())
}

/// With the model the table was planned for and the planner's constant limits, the re-plan
/// is the plan: both solve the same discretisation of (32)–(34) on the same grid (limits at
/// both ends of every interval), the planner by a convex program, the core by reachability.
/// They may differ by the planner's tightening where its dense check found an O(Δs²)
/// excess and by its solver's tolerance: within 0.1% of the time. The re-planned profile is
/// within the limits at every row.
#[test]
fn with_the_planning_model_the_replan_is_the_plan() {
    for name in ["s1-circle", "s3-3d-arcs", "s4-joint-waypoints"] {
        let sc = scenario(name);
        let result = (|| -> ptvc_host::Result<(f64, f64)> {
            with_paper_arm!(&sc, arm => {
                let prep = prepare(&sc, arm)?;
                let bytes = prep.planned.table::<f64>(prep.model.fingerprint())?;
                let table = Table::<f64, _>::from_bytes(&bytes).unwrap();
                let limits = TorqueLimits::Constant {
                    lower: -nalgebra::SVector::from_column_slice(&sc.limits.plan),
                    upper: nalgebra::SVector::from_column_slice(&sc.limits.plan),
                };
                let (s, b) = replanned(prep.model, table, limits, 1.0);
                within_limits(&prep.model, &table, &limits, &s, &b, 1.0).map_err(ptvc_host::Error::Plan)?;
                Ok((travel_time(&s, &b), prep.planned.plan.time))
            })
        })();
        let (replanned, planned) = result.unwrap();
        println!("{name}: re-planned {replanned:.4} s, planned {planned:.4} s");
        assert!((replanned - planned).abs() <= planned * 1e-3, "{name}: {replanned} vs {planned}");
    }
}

/// The true robot's re-plan from the start for `sc` (its table planned for the model, re-planned
/// with the true robot and its limit law, all of the headroom), checked within the limits at
/// both ends of every interval, as (s_k, β̂_k), and t*_true, the planner's time for the true
/// robot.
fn replanned_with_the_truth(sc: &Scenario) -> (Vec<f64>, Vec<f64>, f64) {
    let result = (|| -> ptvc_host::Result<(Vec<f64>, Vec<f64>, f64)> {
        with_paper_arm!(sc, arm => {
            let prep = prepare(sc, arm)?;
            let truth = prep.truth;
            let bytes = prep.planned.table::<f64>(truth.fingerprint())?;
            let table = Table::<f64, _>::from_bytes(&bytes).unwrap();
            let limits = actuator_limits::<f64, _>(sc);
            let (s, b) = replanned(truth, table, limits, 1.0);
            within_limits(&truth, &table, &limits, &s, &b, 1.0).map_err(ptvc_host::Error::Plan)?;
            let mut physical = sc.clone();
            physical.limits.plan_reserve = 1.0;
            let t_true = plan_with_law(&physical, truth, None, &sc.limits.actuator)?.plan.time;
            Ok((s, b, t_true))
        })
    })();
    result.unwrap()
}

/// With the true robot and its limit law, the re-plan from the start finds what the planner
/// finds for the true robot (t*_true), though the table was planned for the model: within
/// 0.1% either way, the solver's tolerance, as above. With back-EMF limits (s2) the passes
/// take the tangent of √β again at the β they reach (the backward pass at its bound, the
/// forward pass at β_k and at the β_k+1 it reaches), where it is exact; the planner's
/// sequential convex scheme ends with its tangents at its own profile. Measured: s2 1.8822 s
/// both (before 2026-12-22, with the forward pass's tangent at the backward bound alone,
/// 1.8798 s from row MARGIN on). Never outside the limits.
#[test]
fn with_the_true_robot_the_replan_finds_t_star_true() {
    for name in ["s1-circle", "s2-arcs-line", "s3-3d-arcs"] {
        let mut sc = scenario(name);
        // A heavier robot than the model: every link 1.4×.
        sc.true_robot.masses = Some(sc.robot.links.iter().map(|l| l.mass * 1.4).collect());
        let (s, b, t_true) = replanned_with_the_truth(&sc);
        let replanned = travel_time(&s, &b);
        println!("{name}: re-planned {replanned:.4} s, t*_true {t_true:.4} s");
        assert!(replanned >= t_true * (1.0 - 1e-3), "{name}: {replanned} faster than {t_true}");
        assert!(replanned <= t_true * (1.0 + 1e-3), "{name}: {replanned} vs {t_true}");
    }
}

/// With a reserve r the re-plan spends at most r of each joint's headroom beyond the holding
/// torque, G + r (limit − G), and keeps the rest for the feedback; the profile is slower than
/// with all of it, and not slower than with the limits themselves scaled by r (which would
/// also cut the torque that holds the arm up).
#[test]
fn a_reserve_keeps_that_share_of_the_headroom_beyond_gravity() {
    let sc = scenario("s3-3d-arcs");
    let times = (|| -> ptvc_host::Result<(f64, f64, f64)> {
        with_paper_arm!(&sc, arm => {
            let prep = prepare(&sc, arm)?;
            let bytes = prep.planned.table::<f64>(prep.model.fingerprint())?;
            let table = Table::<f64, _>::from_bytes(&bytes).unwrap();
            let plan = nalgebra::SVector::from_column_slice(&sc.limits.plan);
            let limits = TorqueLimits::Constant { lower: -plan, upper: plan };
            let (s, all) = replanned(prep.model, table, limits, 1.0);
            let (_, kept) = replanned(prep.model, table, limits, 0.8);
            within_limits(&prep.model, &table, &limits, &s, &kept, 0.8).map_err(ptvc_host::Error::Plan)?;
            let scaled = TorqueLimits::Constant { lower: -plan * 0.8, upper: plan * 0.8 };
            let (_, cut) = replanned(prep.model, table, scaled, 1.0);
            Ok((travel_time(&s, &all), travel_time(&s, &kept), travel_time(&s, &cut)))
        })
    })();
    let (t_all, t_kept, t_cut) = times.unwrap();
    println!("all the headroom {t_all:.4} s, 80% of it {t_kept:.4} s, 80% of the limits {t_cut:.4} s");
    assert!(t_kept > t_all && t_kept <= t_cut, "{t_all} {t_kept} {t_cut}");
}

/// gen-2-0257-0 (seed 2): anthropomorphic3 on back-EMF limits, a Cartesian path whose arc
/// takes joint 2's holding torque to 39.16 of its 40 N m stall torque, so that speed there
/// costs torque through the back-EMF loss and the path can only be crossed slowly. The
/// forward pass linearised the √β terms at the backward pass's bound alone; far below it that
/// tangent overstated the loss by more than the headroom, so the pass, once it had slowed
/// down to rest there, could not speed up again: the plan stopped at σ = 1.79 m for good,
/// and so did the tracker. Asserted: with the true robot and its law the re-plan never comes
/// to rest before the end, stays within the limits, and finds t*_true within 0.1% either way,
/// as above (measured 1.6264 s against 1.6268 s; 1.7839 s, 9.7% slower, before the backward
/// pass took its tangents again at the lower end of each row's set, `ptvc_core::replan`).
#[test]
fn where_the_holding_torque_nearly_uses_a_back_emf_limit_the_replan_does_not_stop() {
    let path = format!("{}/cases/back-emf-replan/gen-2-0257-0.toml", env!("CARGO_MANIFEST_DIR"));
    let sc = Scenario::load(std::path::Path::new(&path)).unwrap();
    let (s, b, t_true) = replanned_with_the_truth(&sc);
    let replanned = travel_time(&s, &b);
    println!("re-planned {replanned:.4} s, t*_true {t_true:.4} s");
    let stop = (1..b.len() - 1).find(|&k| b[k] <= 0.0);
    assert_eq!(stop, None, "the re-plan comes to rest at row {stop:?}");
    assert!(replanned >= t_true * (1.0 - 1e-3), "{replanned} faster than {t_true}");
    assert!(replanned <= t_true * (1.0 + 1e-3), "{replanned} vs {t_true}");
}
