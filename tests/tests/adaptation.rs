//! Online adaptation on the simulated board (issue 16): the payload is learnt on the paper's
//! paths, a wrong model never makes a run fail that succeeds without adaptation, and sensor
//! noise and latency do not make the estimate diverge.

use ptvc_host::experiment::{prepare, simulate, Controller, ParameterEstimate, RunOptions, RunSummary};
use ptvc_host::scenario::{AdaptationSpec, Scenario};
use ptvc_host::with_paper_arm;
use ptvc_sim_target::faults::Fault;

fn scenario(name: &str) -> Scenario {
    let path = format!("{}/../scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    Scenario::load(std::path::Path::new(&path)).unwrap()
}

fn run(sc: &Scenario, c: Controller, faults: &[Fault]) -> RunSummary {
    (|| -> ptvc_host::Result<RunSummary> {
        with_paper_arm!(sc, arm => {
            let prep = prepare(sc, arm)?;
            let options = RunOptions { faults: faults.to_vec(), ..RunOptions::default() };
            Ok(simulate(&prep, c, &options)?.summary)
        })
    })()
    .unwrap()
}

/// Requirement (issue 16): the estimate of the payload within 5% of the true one. With only
/// the last link adapted, its mass and first moment are the payload's; the true robot is the
/// model but for a last link 1.5× heavier (`payload:1.5`).
#[test]
fn the_payload_is_learnt_within_five_percent_on_s1_and_s3() {
    for name in ["s1-circle", "s3-3d-arcs"] {
        let mut sc = scenario(name);
        sc.true_robot.masses = Some(sc.robot.links.iter().map(|l| l.mass).collect());
        sc.controller.adaptation = AdaptationSpec::Payload;
        for c in [Controller::Ptvc, Controller::Pvc] {
            let r = run(&sc, c, &[Fault::Payload { factor: 1.5 }]);
            assert!(r.finished, "{name} {}: {:?}", c.label(), r.stopped);
            let e: ParameterEstimate = r.adaptation.clone().expect("adaptation on");
            // The last link's mass and first moment: the first two of its parameters.
            let last: Vec<usize> = (0..e.truth.len()).filter(|&j| e.last_link & (1 << j) != 0).collect();
            let mass_and_moment = (1 << last[0]) | (1 << last[1]);
            let err = e.relative_error(mass_and_moment);
            println!(
                "{name} {}: payload parameters within {:.2}% ({} rows)",
                c.label(),
                err * 100.0,
                e.updates
            );
            assert!(err <= 0.05, "{name} {}: {:?} against {:?}", c.label(), e.estimate, e.truth);
        }
    }
}

/// A wrong model (the scenario's true robot, the payload fault, sensor faults) never makes a
/// run fail that succeeds without adaptation, and the estimate stays finite and in range.
#[test]
fn adaptation_never_fails_a_run_that_succeeds_without_it() {
    let faults: [&[Fault]; 4] = [
        &[],
        &[Fault::Payload { factor: 1.5 }],
        &[Fault::Noise { sigma: 1e-4 }],
        &[Fault::Delay { ticks: 1 }],
    ];
    for name in ["s1-circle", "s2-arcs-line", "s3-3d-arcs"] {
        for f in faults {
            for c in [Controller::Ptvc, Controller::Pvc] {
                let mut off = scenario(name);
                off.controller.adaptation = AdaptationSpec::Off;
                let mut on = off.clone();
                on.controller.adaptation = AdaptationSpec::Full;
                let (a, b) = (run(&off, c, f), run(&on, c, f));
                let what = format!("{name} {} {f:?}", c.label());
                println!(
                    "{what}: max {:.1} → {:.1} mm, time {:.3} → {:.3} s",
                    a.max_path_error_m * 1e3,
                    b.max_path_error_m * 1e3,
                    a.traversal_time_s,
                    b.traversal_time_s
                );
                assert!(!a.finished || b.finished, "{what}: finished without adaptation, not with it");
                // (s2's back-EMF limits at a noisy q̇ differ from the true ones: there the
                // tracker's clipping at the measured speed already lets some through.)
                if a.torque_violations == 0 {
                    assert_eq!(b.torque_violations, 0, "{what}: torque outside the true limits");
                }
                let e = b.adaptation.expect("adaptation on");
                for (j, v) in e.estimate.iter().enumerate() {
                    let (m, s) = (e.model[j], e.scales[j]);
                    assert!(v.is_finite(), "{what}: θ_{j} not finite");
                    // The configured range, ¼ to 4 times the model's, in units of the scale.
                    assert!(*v >= m - 0.75 * s - 1e-9 && *v <= m + 3.0 * s + 1e-9, "{what}: θ_{j} = {v}");
                }
            }
        }
    }
}
