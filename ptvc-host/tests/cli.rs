//! The `ptvc` command as a user meets it: help on every command, plan → inspect → a corrupted
//! copy refused, bad inputs answered with one line and exit status 2 (never a panic).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ptvc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ptvc")).args(args).output().expect("run ptvc")
}

fn repo(p: &str) -> String {
    format!("{}/../{p}", env!("CARGO_MANIFEST_DIR"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ptvc-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn every_command_has_help() {
    for cmd in ["plan", "inspect", "dynamics", "simulate", "compare", "analyze", "retime", "demo"] {
        let o = ptvc(&[cmd, "--help"]);
        assert!(o.status.success(), "{cmd} --help");
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage: ptvc"), "{cmd} --help prints usage");
    }
    assert_eq!(ptvc(&["no-such-command"]).status.code(), Some(2));
    assert_eq!(ptvc(&["plan"]).status.code(), Some(2), "missing scenario");
}

#[test]
fn plan_then_inspect_then_a_corrupted_copy_is_refused() {
    let dir = temp_dir("plan");
    let table = dir.join("s1.ptvc");
    let o = ptvc(&["plan", &repo("scenarios/s1-circle.toml"), "-o", table.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in
        ["planned_time_s", "grid_points", "solve_time_ms", "iterations", "status", "max_dense_torque_ratio"]
    {
        assert!(v.get(key).is_some(), "plan --json has {key}");
    }
    assert!((v["planned_time_s"].as_f64().unwrap() - 2.33).abs() < 0.01);
    let o = ptvc(&[
        "inspect",
        table.to_str().unwrap(),
        "--json",
        "--csv",
        dir.join("rows.csv").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["rows"], 1001);
    let csv = std::fs::read_to_string(dir.join("rows.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1002);
    let mut bytes = std::fs::read(&table).unwrap();
    bytes[5000] ^= 0x10;
    let bad = dir.join("bad.ptvc");
    std::fs::write(&bad, &bytes).unwrap();
    let o = ptvc(&["inspect", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    // Byte 5000 lies in row (5000 − 36) / 92 = 53.
    assert!(e.contains("bad.ptvc: row 53: CRC mismatch") && e.lines().count() == 1, "{e}");
    // A table planned for the planar arm is refused by the anthropomorphic scenario.
    let o = ptvc(&["simulate", &repo("scenarios/s3-3d-arcs.toml"), "--table", table.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("table refused"), "{}", stderr(&o));
    // And by a planar scenario whose model differs (another fingerprint). (s2 has the same
    // nominal robot as s1, so a table of s1 is a valid table for it.)
    let other = dir.join("heavier-model.toml");
    let text = std::fs::read_to_string(repo("scenarios/s1-circle.toml")).unwrap();
    std::fs::write(&other, text.replacen("mass = 1.0", "mass = 1.2", 1)).unwrap();
    let o = ptvc(&["simulate", other.to_str().unwrap(), "--table", table.to_str().unwrap()]);

    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("planned for robot"), "{}", stderr(&o));
}

#[test]
fn bad_inputs_get_one_clear_line_and_their_status() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad");
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    for (file, message) in expected.as_object().unwrap() {
        let o = ptvc(&["plan", dir.join(file).to_str().unwrap()]);
        let e = stderr(&o);
        // Status 3: a path that cannot be executed (out of reach, or gravity beyond the
        // limits); 2: bad input.
        let status = if ["unreachable.toml", "below-gravity.toml"].contains(&file.as_str()) { 3 } else { 2 };
        assert_eq!(o.status.code(), Some(status), "{file}: {e}");
        assert_eq!(e.lines().count(), 1, "{file}: one line, got {e}");
        assert!(e.contains(message.as_str().unwrap()), "{file}: {e}");
    }
    let o = ptvc(&["plan", "no/such/file.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no/such/file.toml"));
    let o = ptvc(&["dynamics", &repo("scenarios/s1-circle.toml"), "--q", "0.1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--q needs 2 values"));
}

#[test]
fn dynamics_reproduces_a_golden_vector() {
    let golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(repo("tests/golden/planar2.json")).unwrap()).unwrap();
    let v = &golden["vectors"][0];
    let join = |k: &str| v[k].as_array().unwrap().iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",");
    let o = ptvc(&[
        "dynamics",
        &repo("scenarios/s1-circle.toml"),
        "--q",
        &join("q"),
        "--qd",
        &join("qd"),
        "--qdd",
        &join("qdd"),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (i, t) in v["tau"].as_array().unwrap().iter().enumerate() {
        assert!((out["tau"][i].as_f64().unwrap() - t.as_f64().unwrap()).abs() < 1e-9);
    }
    let o = ptvc(&["dynamics", &repo("scenarios/s1-circle.toml"), "--q", "0,0", "--true-model", "--json"]);
    let out: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // True links are 10% heavier: G1 at q = 0 is (1.1/2 + 1.1)·9.81·2 + 1.1·9.81 = 43.164 N m.
    assert!((out["gravity"][0].as_f64().unwrap() - 43.164).abs() < 1e-9);
}

#[test]
fn simulate_reports_the_measures_as_json() {
    let o = ptvc(&["simulate", &repo("scenarios/s1-circle.toml"), "--controller", "pvc", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for key in [
        "controller",
        "finished",
        "traversal_time_s",
        "planned_time_s",
        "true_optimal_time_s",
        "max_path_error_m",
        "rms_path_error_m",
        "torque_violations",
        "clipped_ticks",
        "saturated_share",
        "ticks",
    ] {
        assert!(v.get(key).is_some(), "simulate --json has {key}");
    }
    assert_eq!(v["controller"], "pvc");
    assert_eq!(v["finished"], true);
}

#[test]
fn retime_plans_a_waypoint_csv_and_says_why_it_cannot() {
    let dir = temp_dir("retime");
    let csv = dir.join("w.csv");
    // toppra's two_points_1: joint 2 moves 1 rad, clamped spline, 51 grid points.
    std::fs::write(&csv, "# q1, q2, q3 (rad)\nq1,q2,q3\n0,0,0\n0,1,0\n").unwrap();
    let path = csv.to_str().unwrap();
    let o = ptvc(&["retime", path, "--vlim", "100", "--alim", "100", "--points", "51", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = v["duration_s"].as_f64().unwrap();
    // toppra gives 0.217951 s on this grid; the bang-bang optimum of the motion is 0.2 s.
    assert!((t - 0.217951).abs() / 0.217951 < 5e-3 && t > 0.2, "T = {t}");
    assert!(v["check"]["acceleration"]["ratio"].as_f64().unwrap() <= 1.0 + 1e-6);
    assert_eq!(v["profile"].as_array().unwrap().len(), 51);
    // Fixed duration; from standard input; the profile as CSV.
    let out = dir.join("profile.csv");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ptvc"))
        .args(["retime", "-", "--vlim", "100", "--alim", "-50:100", "--intervals", "50", "--duration", "1.5"])
        .args(["-o", out.to_str().unwrap()])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    use std::io::Write;
    child.stdin.take().unwrap().write_all(b"0,0,0\n0,1,0\n").unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    let last = std::fs::read_to_string(&out).unwrap().lines().last().unwrap().to_string();
    let t_end: f64 = last.split(',').nth(3).unwrap().parse().unwrap();
    assert!((t_end - 1.5).abs() < 1e-9, "{last}");
    // Exit statuses: 3 for a duration below the optimum, with a JSON error; 2 for bad input.
    let o = ptvc(&["retime", path, "--vlim", "100", "--alim", "100", "--duration", "0.1", "--json"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["error"]["kind"], "infeasible");
    assert!(v["error"]["message"].as_str().unwrap().contains("shorter than the optimum"));
    assert_eq!(ptvc(&["retime", path]).status.code(), Some(2), "no limits");
    assert_eq!(ptvc(&["retime", path, "--vlim", "1,2"]).status.code(), Some(2), "wrong count");
    assert_eq!(ptvc(&["retime", path, "--alim", "5:-3"]).status.code(), Some(2), "empty range");
}

/// The `[controller]` keys `simulate` and `bench` override are checked as the file's are: a bad
/// value is refused with the key's name and exit status 2, and a good one is the run's.
#[test]
fn simulate_overrides_are_checked_like_the_file() {
    let s1 = repo("scenarios/s1-circle.toml");
    for (flag, key) in [
        ("--replan-reserve=1.5", "controller.replan_reserve"),
        ("--identify-at-start=-0.5", "controller.identify_at_start"),
        ("--lookahead=-1", "controller.lookahead"),
    ] {
        let o = ptvc(&["simulate", &s1, flag]);
        assert_eq!(o.status.code(), Some(2), "{flag}: {}", stderr(&o));
        assert!(stderr(&o).contains(key), "{flag}: {}", stderr(&o));
    }
    // The bench's settings are checked the same way (a negative hold was read as "off").
    let o = ptvc(&["bench", "tracking", "--count", "1", "--identify-at-start=-0.5"]);
    assert_eq!(o.status.code(), Some(2), "bench: {}", stderr(&o));
    assert!(stderr(&o).contains("controller.identify_at_start"), "bench: {}", stderr(&o));
    let run = |extra: &[&str]| {
        let mut args = vec!["simulate", s1.as_str(), "--controller", "pvc", "--json"];
        args.extend_from_slice(extra);
        let o = ptvc(&args);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    // s1 keeps the paper's law; a re-plan that spends 80% of the headroom beyond gravity is
    // slower than the table at every row, so σ reaches s_f later.
    let paper = run(&[]);
    let reserved = run(&["--replan", "true", "--replan-reserve", "0.8"]);
    let time = |v: &serde_json::Value| v["path_time_s"].as_f64().unwrap();
    assert!(time(&reserved) > time(&paper), "{} vs {}", time(&reserved), time(&paper));
}
