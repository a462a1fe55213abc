//! `plumb-sitl sweep` through the real binary, and the committed grids.

use std::path::{Path, PathBuf};
use std::process::Command;

use plumb_firmware::params::ParamId;
use plumb_sitl::sweep::{FACTORS, Grid, Plan, design_points};

fn sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_plumb-sitl")).args(args).output().expect("binary runs")
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("plumb-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Two short payload steps, pid and pid-sogp: four runs of 3 s.
fn tiny(limits: &str) -> String {
    format!(
        "duration_s = 3.0\n[matrix]\nscenarios = [\"payload-step-x\"]\ncontrollers = [\"pid\", \"pid-sogp\"]\n\
         cable_m = [0.5, 1.0]\n[limits]\nall_finite = true\n{limits}\n"
    )
}

fn sweep(dir: &Path, grid: &str, jobs: &str) -> std::process::Output {
    let file = dir.join("grid.toml");
    std::fs::write(&file, grid).unwrap();
    let out = dir.join(format!("out-{jobs}"));
    sitl(&["sweep", "--grid", file.to_str().unwrap(), "--jobs", jobs, "--out", out.to_str().unwrap()])
}

#[test]
fn a_sweep_that_meets_its_limits_exits_0_and_writes_a_row_per_run_independent_of_jobs() {
    let dir = temp("pass");
    let grid = tiny("residual_swing_deg_max = 90.0\nsogp_iae_vs_base_max_pct = 1000.0");
    let one = sweep(&dir, &grid, "1");
    assert!(one.status.success(), "{}", String::from_utf8_lossy(&one.stderr));
    let two = sweep(&dir, &grid, "2");
    assert!(two.status.success());
    assert!(String::from_utf8_lossy(&one.stdout).contains("4 pass, 0 fail"));
    for f in ["runs.csv", "runs.jsonl", "summary.txt"] {
        let a = std::fs::read(dir.join("out-1").join(f)).unwrap();
        let b = std::fs::read(dir.join("out-2").join(f)).unwrap();
        assert!(a == b, "{f} differs between --jobs 1 and --jobs 2");
    }
    let csv = std::fs::read_to_string(dir.join("out-1/runs.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4);
    let jsonl = std::fs::read_to_string(dir.join("out-1/runs.jsonl")).unwrap();
    let rows: Vec<serde_json::Value> = jsonl.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 4);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r["case"]["index"], i);
        assert_eq!(r["pass"], true);
        assert!(r["summary"]["swing"]["residual_deg"].is_number());
        assert!(r["summary"].get("realtime_factor").is_none(), "wall-clock figures stay out");
    }
    assert!(rows[1]["iae_vs_base_pct"].is_number() && rows[0]["iae_vs_base_pct"].is_null());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_sweep_with_a_failed_limit_exits_1_and_names_the_limit() {
    let dir = temp("fail");
    // No payload step of 3 s keeps its swing below 0.01°.
    let out = sweep(&dir, &tiny("peak_swing_deg_max = 0.01"), "2");
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("0 pass, 4 fail") && text.contains("peak_swing_deg_max"), "{text}");
    let csv = std::fs::read_to_string(dir.join("out-2/runs.csv")).unwrap();
    assert!(csv.lines().skip(1).all(|l| l.contains(",false,peak_swing_deg_max=")), "{csv}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_bad_grid_exits_2_before_any_run() {
    let dir = temp("bad");
    let out = sweep(&dir, &tiny("residual_swing_max = 1.0"), "1");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("residual_swing_max"));
    assert!(!dir.join("out-1/runs.csv").exists());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_committed_grids_load() {
    let grids = concat!(env!("CARGO_MANIFEST_DIR"), "/grids");
    let nominal = Plan::load(&Path::new(grids).join("nominal.toml")).unwrap();
    assert_eq!(nominal.cases.len(), 4 * 6);
    let tune = Plan::load(&Path::new(grids).join("tune-pid.toml")).unwrap();
    assert_eq!(tune.cases.len(), 1, "tools/ray/tune.py's grid: one configuration, one case");
    for name in ["ranges.toml", "holdout.toml"] {
        let plan = Plan::load(&Path::new(grids).join(name));
        match ParamId::from_name("PLB_SW_L") {
            Some(_) => assert_eq!(plan.unwrap().cases.len(), 360 * 4 * 6, "{name}"),
            None => assert!(plan.unwrap_err().contains("PLB_SW_L"), "{name}"),
        }
    }
}

#[test]
fn the_ranges_design_balances_every_factor_and_covers_every_pair_of_levels() {
    balanced_with_every_pair(concat!(env!("CARGO_MANIFEST_DIR"), "/grids/ranges.toml"));
}

/// The hold-out grid: the same design rules, at levels the ranges grid never flies, and the same
/// limits (what is tuned on one is checked on the other).
#[test]
fn the_holdout_grid_is_balanced_flies_other_levels_and_keeps_the_ranges_limits() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/grids/");
    balanced_with_every_pair(&format!("{dir}holdout.toml"));
    let read = |name: &str| -> Grid {
        toml::from_str(&std::fs::read_to_string(format!("{dir}{name}")).unwrap()).unwrap()
    };
    let (ranges, holdout) = (read("ranges.toml"), read("holdout.toml"));
    assert_eq!(ranges.limits, holdout.limits);
    let (r, h) = (&ranges.matrix, &holdout.matrix);
    assert!(h.payload_kg.iter().all(|x| !r.payload_kg.contains(x)), "payloads");
    assert!(h.cable_m.iter().all(|x| !r.cable_m.contains(x)), "cables");
    assert!(h.seeds.iter().all(|x| !r.seeds.contains(x)), "seeds");
}

fn balanced_with_every_pair(path: &str) {
    let text = std::fs::read_to_string(path).unwrap();
    let grid: Grid = toml::from_str(&text).unwrap();
    let m = &grid.matrix;
    let levels = m.levels();
    let points = design_points(&levels, &grid.design).unwrap();
    let n = points.len();
    for (f, &k) in levels.iter().enumerate() {
        for level in 0..k {
            let count = points.iter().filter(|p| p[f] == level).count();
            assert_eq!(count, n / k, "{} level {level}", FACTORS[f]);
        }
    }
    let mut fewest = usize::MAX;
    for a in 0..FACTORS.len() {
        for b in a + 1..FACTORS.len() {
            for la in 0..levels[a] {
                for lb in 0..levels[b] {
                    let c = points.iter().filter(|p| p[a] == la && p[b] == lb).count();
                    fewest = fewest.min(c);
                }
            }
        }
    }
    println!("fewest points per pair of levels: {fewest}");
    assert!(fewest >= MIN_PAIR_POINTS, "a pair of levels has only {fewest} points");
}

/// Every pair of levels of any two factors of ranges.toml is flown in at least this many points
/// (the grid's comment says so).
const MIN_PAIR_POINTS: usize = 8;

/// What tools/ray/sweep.py does, without Ray: list the cases, fly each in its own process with
/// `--case K` (in reverse order, as tasks may finish), and write the outputs with `--results`.
#[test]
fn cases_flown_one_process_each_give_the_local_sweep_s_files() {
    let dir = temp("cases");
    let grid = tiny("residual_swing_deg_max = 1.0\nsogp_iae_vs_base_max_pct = 2.0");
    let local = sweep(&dir, &grid, "2");
    let file = dir.join("grid.toml");
    let g = file.to_str().unwrap();
    let list = sitl(&["sweep", "--grid", g, "--list-cases"]);
    assert!(list.status.success());
    let cases: Vec<serde_json::Value> = serde_json::from_slice(&list.stdout).unwrap();
    assert_eq!(cases.len(), 4);
    assert_eq!(
        (cases[1]["controller"].as_str(), cases[2]["cable_m"].as_f64()),
        (Some("pid-sogp"), Some(1.0))
    );
    let mut lines = String::new();
    for k in (0..cases.len()).rev() {
        let one = sitl(&["sweep", "--grid", g, "--case", &k.to_string()]);
        assert!(one.status.success(), "{}", String::from_utf8_lossy(&one.stderr));
        let text = String::from_utf8(one.stdout).unwrap();
        assert_eq!(text.lines().count(), 1, "one JSON line: {text}");
        lines.push_str(&text);
    }
    let results = dir.join("results.jsonl");
    std::fs::write(&results, &lines).unwrap();
    let out = dir.join("out-results");
    let merged =
        sitl(&["sweep", "--grid", g, "--results", results.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(merged.status.code(), local.status.code(), "{}", String::from_utf8_lossy(&merged.stderr));
    assert_eq!(merged.stdout, local.stdout);
    for f in ["runs.csv", "runs.jsonl", "summary.txt"] {
        let a = std::fs::read(dir.join("out-2").join(f)).unwrap();
        let b = std::fs::read(out.join(f)).unwrap();
        assert!(a == b, "{f} differs between the local sweep and --results");
    }
    // A case the grid does not have, and an incomplete result file, are errors (exit 2).
    let bad = sitl(&["sweep", "--grid", g, "--case", "4"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--case 4"));
    std::fs::write(&results, lines.lines().next().unwrap()).unwrap();
    let short =
        sitl(&["sweep", "--grid", g, "--results", results.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(short.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&short.stderr).contains("no result for case"));
    // --param reaches every case and its row.
    let p = sitl(&["sweep", "--grid", g, "--list-cases", "--param", "PLB_PID_P_XY=2.0"]);
    let cases: Vec<serde_json::Value> = serde_json::from_slice(&p.stdout).unwrap();
    assert!(cases.iter().all(|c| c["params"]["PLB_PID_P_XY"] == 2.0));
    let _ = std::fs::remove_dir_all(&dir);
}
