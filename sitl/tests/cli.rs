//! The command line, through the real binary.

use std::process::Command;

fn sitl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_plumb-sitl")).args(args).output().expect("binary runs")
}

#[test]
fn list_names_every_scenario_and_controller() {
    let out = sitl(&["list"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for name in
        ["step-x", "step-y", "step-z", "payload-step-x", "payload-step-y", "payload-step-z", "spraying"]
    {
        assert!(text.lines().any(|l| l.trim_start().starts_with(name)), "{name} missing");
    }
    for name in ["pid", "pid-sogp", "ibs", "ibs-sogp", "ibks", "ibks-sogp"] {
        assert!(text.lines().any(|l| l.split_whitespace().next() == Some(name)), "{name} missing");
    }
}

#[test]
fn run_json_prints_exactly_one_object_with_the_documented_fields() {
    let out = sitl(&["run", "--scenario", "payload-step-z", "--controller", "pid-sogp", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    for key in ["scenario", "controller", "sim_time_s", "realtime_factor", "axes", "swing", "sogp"] {
        assert!(v.get(key).is_some(), "{key} missing");
    }
    for axis in ["x", "y", "z"] {
        let a = &v["axes"][axis];
        for key in [
            "rms_m",
            "error_rms_m",
            "iae_m_s",
            "overshoot_pct",
            "undershoot_pct",
            "rise_time_s",
            "settling_time_s",
        ] {
            assert!(a.get(key).is_some(), "axes.{axis}.{key} missing");
        }
    }
    // Only z was commanded to move: the step metrics of x and y are null.
    assert!(v["axes"]["x"]["overshoot_pct"].is_null() && !v["axes"]["z"]["rise_time_s"].is_null());
    for key in ["peak_deg", "residual_deg", "max_deg", "final_deg"] {
        assert!(v["swing"][key].is_number(), "swing.{key} missing");
    }
    // The aliases: max is the peak, final is the residual (largest over the last 2 s).
    assert_eq!(v["swing"]["max_deg"], v["swing"]["peak_deg"]);
    assert_eq!(v["swing"]["final_deg"], v["swing"]["residual_deg"]);
    assert!(v["swing"]["residual_deg"].as_f64() <= v["swing"]["peak_deg"].as_f64());
    for key in ["tilt_max_deg", "attitude_pp_last2s_deg"] {
        assert!(v[key].is_number(), "{key} missing");
    }
    assert!(
        v["final_pos_error_m"]["horizontal"].is_number() && v["final_pos_error_m"]["vertical"].is_number()
    );
    // Arrival on the commanded axis only.
    assert!(v["axes"]["z"].get("arrival_s").is_some() && v["axes"]["x"]["arrival_s"].is_null());
    assert!(v["sogp"]["updates"].as_u64().unwrap() > 0);
    assert_eq!(v["scenario"], "payload-step-z");
}

fn fails_with(args: &[&str], needle: &str) {
    let out = sitl(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(err.contains(needle), "{args:?}: stderr {err:?} lacks {needle:?}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

#[test]
fn bad_arguments_get_a_clear_error_and_a_non_zero_exit() {
    fails_with(&["run", "--scenario", "nope", "--controller", "pid"], "invalid value 'nope'");
    fails_with(&["run", "--scenario", "step-x", "--controller", "lqr"], "invalid value 'lqr'");
    fails_with(
        &["run", "--scenario", "payload-step-x", "--controller", "pid", "--payload-kg", "-1"],
        "payload_kg",
    );
    fails_with(&["run", "--scenario", "payload-step-x", "--controller", "pid", "--cable-m", "0"], "cable_m");
    fails_with(&["run", "--scenario", "step-x", "--controller", "pid", "--dropout", "2"], "dropout_prob");
    fails_with(&["run", "--scenario", "step-x", "--controller", "pid", "--wind", "3,x"], "--wind");
    fails_with(&["run", "--scenario", "step-x", "--controller", "pid", "--gust", "-1"], "--gust");
    fails_with(&["compare", "--scenario", "step-x", "--param", "PLB_NOPE=1"], "PLB_NOPE");
    fails_with(
        &["run", "--scenario", "step-x", "--controller", "pid", "--param", "PLB_GP_KXY=3"],
        "PLB_GP_KXY",
    );
    fails_with(&["run", "--scenario", "step-x", "--controller", "pid", "--param", "PLB_CTRL=1"], "PLB_CTRL");
    fails_with(
        &["run", "--scenario", "step-x", "--controller", "pid", "--param", "PLB_GP_KXY"],
        "NAME=VALUE",
    );
    // A directory inside a regular file cannot be created.
    let file = std::env::temp_dir().join(format!("plumb-cli-test-{}", std::process::id()));
    std::fs::write(&file, b"x").unwrap();
    let bad = file.join("out");
    fails_with(
        &["run", "--scenario", "step-x", "--controller", "pid", "--out", bad.to_str().unwrap()],
        "--out",
    );
    let _ = std::fs::remove_file(file);
}

#[test]
fn run_out_writes_the_step_log_and_the_plots() {
    let dir = std::env::temp_dir().join(format!("plumb-cli-out-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out =
        sitl(&["run", "--scenario", "payload-step-y", "--controller", "ibs", "--out", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(dir.join("payload-step-y-ibs.csv")).unwrap();
    // `#` metadata lines, a header and one row per 10 ms of the 16 s run.
    let meta = csv.lines().take_while(|l| l.starts_with('#')).count();
    assert!(csv.contains("# controller: ibs\n") && csv.contains("PLB_CTRL=2"), "{}", &csv[..300]);
    assert_eq!(csv.lines().count(), meta + 1 + 1600);
    assert!(csv.lines().nth(meta).unwrap().contains("alpha_rad"));
    let ulog = std::fs::read(dir.join("payload-step-y-ibs.ulg")).unwrap();
    assert!(ulog.starts_with(b"ULog\x01\x12\x35"));
    for png in ["position", "attitude", "motors", "swing"].map(|f| format!("payload-step-y-ibs-{f}.png")) {
        let bytes = std::fs::read(dir.join(&png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 10_000, "{png}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn wind_gusts_and_params_change_the_run_and_repeat_with_the_seed() {
    let json = |extra: &[&str]| -> serde_json::Value {
        let mut args = vec!["run", "--scenario", "payload-step-y", "--controller", "pid-sogp", "--json"];
        args.extend_from_slice(extra);
        let out = sitl(&args);
        assert!(out.status.success(), "{extra:?}: {}", String::from_utf8_lossy(&out.stderr));
        let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v.as_object_mut().unwrap().remove("realtime_factor");
        v
    };
    let calm = json(&[]);
    let windy = json(&["--wind", "8,90", "--gust", "2", "--seed", "5"]);
    assert_ne!(calm["axes"], windy["axes"]);
    assert_eq!(windy, json(&["--wind", "8,90", "--gust", "2", "--seed", "5"]));
    assert_ne!(windy, json(&["--wind", "8,90", "--gust", "2", "--seed", "6"]));
    let tuned = json(&["--param", "PLB_GP_KXY=0.5", "--param", "PLB_PID_D_XY=3.0"]);
    assert_ne!(calm["axes"], tuned["axes"]);
}

#[test]
fn serve_refuses_implausible_figures_in_one_line_before_printing_or_binding_anything() {
    /// Arguments, environment variables and what the error must name.
    type Case<'a> = (&'a [&'a str], &'a [(&'a str, &'a str)], &'a str);
    let cases: [Case; 7] = [
        (&["--payload-kg", "1e9"], &[], "--payload-kg"),
        (&["--payload-kg", "-1"], &[], "--payload-kg"),
        (&["--wind", "100,720"], &[], "--wind"),
        (&["--wind", "100,90"], &[], "--wind"),
        (&["--speed", "0"], &[], "--speed"),
        (&["--instance", "300"], &[], "--instance"),
        (&[], &[("PX4_HOME_LAT", "garbage")], "PX4_HOME_LAT"),
    ];
    for (args, env, what) in cases {
        let out = Command::new(env!("CARGO_BIN_EXE_plumb-sitl"))
            .args(args)
            .env_remove("PX4_HOME_LAT")
            .env_remove("PX4_HOME_LON")
            .env_remove("PX4_HOME_ALT")
            .envs(env.iter().copied())
            .output()
            .expect("binary runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} {env:?} accepted");
        assert!(out.stdout.is_empty(), "{args:?}: printed {}", String::from_utf8_lossy(&out.stdout));
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(what), "{args:?}: {err}");
    }
}
