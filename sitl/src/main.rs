//! `plumb-sitl`: the Plumb software-in-the-loop simulator.
//!
//! `plumb-sitl list` names the scenarios and controllers; `plumb-sitl run` flies one headless;
//! `plumb-sitl compare` flies all six controllers on one scenario and prints the paper's tables.

use std::io::{IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::{Parser, Subcommand, ValueEnum};
use plumb_firmware::Controller;
use plumb_firmware::Params;
use plumb_firmware::params::ParamId;
use plumb_sitl::flightlog::{LogMeta, write_run_ulog};
use plumb_sitl::log::{csv_header, csv_metadata};
use plumb_sitl::plot;
use plumb_sitl::report::{compare_table, run_summary};
use plumb_sitl::runner::{RunOutput, RunSpec, run};
use plumb_sitl::scenario::ScenarioName;
use plumb_sitl::sensors::SensorConfig;
use plumb_sitl::serve::{ServeConfig, banner, serve};
use plumb_sitl::wind::WindConfig;

/// Parse a controller name (one of `Controller::ALL`'s names).
fn controller_parser() -> impl clap::builder::TypedValueParser<Value = Controller> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(
        Controller::ALL.map(|c| clap::builder::PossibleValue::new(c.name()).help(c.description())),
    )
    // The parser only lets the six names through.
    .map(|s: String| Controller::from_name(&s).unwrap_or(Controller::IbksSogp))
}

/// Figure file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PlotFormat {
    /// Bitmap
    Png,
    /// Vector (scales, and a browser shows it)
    Svg,
}

impl PlotFormat {
    fn ext(self) -> &'static str {
        match self {
            PlotFormat::Png => "png",
            PlotFormat::Svg => "svg",
        }
    }
}

/// Sensor presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SensorPreset {
    /// Perfect sensors (the paper's assumption)
    Ideal,
    /// Small-drone IMU noise and bias, RTK-grade position
    Realistic,
}

impl From<SensorPreset> for SensorConfig {
    fn from(p: SensorPreset) -> Self {
        match p {
            SensorPreset::Ideal => SensorConfig::default(),
            SensorPreset::Realistic => SensorConfig::realistic(),
        }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "plumb-sitl",
    version,
    about = "Plumb SITL: a quadrotor with a slung payload, flown by the Plumb flight core",
    long_about = "Plumb SITL: a quadrotor with a slung payload, flown by the Plumb flight core.\n\n\
                  Without a subcommand it serves the vehicle in real time over MAVLink/UDP with PX4's \
                  SITL port layout, for QGroundControl, MAVProxy, pymavlink and MAVSDK.",
    args_conflicts_with_subcommands = true,
    allow_negative_numbers = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    serve: ServeArgs,
}

/// Options of serve mode (no subcommand).
#[derive(clap::Args, Debug)]
struct ServeArgs {
    /// PX4 instance i: GCS link on UDP 18570+i → 14550, API link on 14580+i → 14540+i (14549 past 9), system id i+1 (0..243)
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Simulated seconds per wall second (e.g. 5 runs five times faster than real time)
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Home as LAT,LON,ALT [deg, deg, m AMSL]; PX4_HOME_LAT/LON/ALT are read if it is not given
    #[arg(long)]
    home: Option<String>,
    /// Payload mass [kg] (0: none)
    #[arg(long, default_value_t = 10.0)]
    payload_kg: f64,
    /// Cable length [m]
    #[arg(long, default_value_t = 0.5)]
    cable_m: f64,
    /// Controller configuration at boot (the parameter PLB_CTRL)
    #[arg(long, value_parser = controller_parser(), default_value = "ibks-sogp")]
    controller: Controller,
    /// Steady wind as SPEED[,FROM] [m/s, deg from North the wind blows from, as PX4's SIM_WIND_DIR]
    #[arg(long)]
    wind: Option<String>,
    /// Sensor model
    #[arg(long, value_enum, default_value_t = SensorPreset::Ideal)]
    sensors: SensorPreset,
    /// Write the per-step CSV log and one ULog per arming (as PX4) into this directory
    #[arg(long)]
    log: Option<PathBuf>,
    /// Write every MAVLink frame sent and received into this tlog (mavlogdump.py, MAVExplorer)
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Stop after this much simulated time [s] (default: run until Ctrl-C)
    #[arg(long)]
    duration: Option<f64>,
    /// Print the loop timing (lateness against the deadlines) as JSON when stopping
    #[arg(long)]
    stats: bool,
    /// MAVLink 2 signing: FILE holds the 32-byte key as 64 hex digits. It replaces the stored
    /// key and sets MAV_SIGN_CFG=2 at start (frames must be signed on every link, and the
    /// vehicle signs its own); MAV_SIGN_CFG and SETUP_SIGNING change it afterwards
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// The trusted link (PX4: USB) that takes unsigned frames under MAV_SIGN_CFG=1 (default
    /// `api`, for MAVSDK, which has no signing); given with a key, the start policy is 1
    #[arg(long, value_enum)]
    signing_trusted_link: Option<TrustedLink>,
    /// The key store: the signing key and its last timestamp, kept across restarts (default
    /// plumb-sitl-<i>.signing in the working directory; written only once a key is set)
    #[arg(long, value_name = "FILE")]
    signing_store: Option<PathBuf>,
    /// Flight battery capacity [mAh] (a 12S LiPo; 22000 by default)
    #[arg(long, default_value_t = plumb_sitl::battery::DEFAULT_CAPACITY_MAH)]
    battery_mah: f64,
    /// Flight battery charge at boot [%] (e.g. 17 to try the low-battery failsafe)
    #[arg(long, default_value_t = 100.0, value_name = "PCT")]
    battery_start: f64,
    /// Load this mission at start: a QGroundControl .plan or a QGC WPL 110 file (checked as an
    /// upload is; `plumb-sitl mission check FILE` shows what it flies)
    #[arg(long, value_name = "FILE")]
    mission: Option<PathBuf>,
    /// Sprayer flow while the mission sprays [kg/s] (the tank empties only then, down to 1 kg)
    #[arg(long, default_value_t = plumb_sitl::scenario::SPRAY_FLOW_KG_S)]
    spray_flow_kg_s: f64,
}

/// A link that may stay unsigned while signing is on.
#[derive(clap::ValueEnum, Debug, Clone, Copy)]
enum TrustedLink {
    /// The GCS link (18570+i → 14550).
    Gcs,
    /// The API link (14580+i → 14540+i).
    Api,
}

/// The 32-byte key of `--signing-key FILE` (64 hex digits, surrounding whitespace ignored).
fn read_signing_key(path: &std::path::Path) -> Result<[u8; 32], String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("--signing-key {}: {e}", path.display()))?;
    let hex = text.trim();
    let bad = || format!("--signing-key {}: expected 64 hex digits (a 32-byte key)", path.display());
    if hex.len() != 64 || !hex.is_ascii() {
        return Err(bad());
    }
    let mut key = [0u8; 32];
    for (k, pair) in key.iter_mut().zip(hex.as_bytes().chunks(2)) {
        let s = std::str::from_utf8(pair).map_err(|_| bad())?;
        *k = u8::from_str_radix(s, 16).map_err(|_| bad())?;
    }
    Ok(key)
}

#[derive(clap::Args, Debug)]
struct VehicleArgs {
    /// Payload mass [kg] (default: the scenario's, 10 kg with a payload, 0 without)
    #[arg(long)]
    payload_kg: Option<f64>,
    /// Cable length [m] (default 0.5)
    #[arg(long)]
    cable_m: Option<f64>,
    /// Sensor model
    #[arg(long, value_enum, default_value_t = SensorPreset::Ideal)]
    sensors: SensorPreset,
    /// Sensor delay [control periods of 10 ms]
    #[arg(long, default_value_t = 0)]
    sensor_delay: usize,
    /// Probability that a sensor sample is lost [0..1]
    #[arg(long, default_value_t = 0.0)]
    dropout: f64,
    /// Seed of the sensor noise and of the gusts
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Steady wind as SPEED[,FROM] [m/s, deg from North the wind blows from, as PX4's SIM_WIND_DIR]
    #[arg(long)]
    wind: Option<String>,
    /// Gust RMS per horizontal axis [m/s]: seeded Dryden-like turbulence (README "Wind and gusts")
    #[arg(long, default_value_t = 0.0)]
    gust: f64,
    /// Override a core parameter, NAME=VALUE (repeatable), e.g. --param PLB_GP_KXY=0.5
    #[arg(long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// List the scenarios and controllers, one line each
    List,
    /// Fly one scenario with one controller, headless, as fast as the machine allows
    #[command(allow_negative_numbers = true)]
    Run {
        /// Scenario (see `list`)
        #[arg(long, value_enum)]
        scenario: ScenarioName,
        /// Controller (see `list`)
        #[arg(long, value_parser = controller_parser())]
        controller: Controller,
        /// Print exactly one JSON object on stdout
        #[arg(long)]
        json: bool,
        /// Write the per-step CSV log, the ULog and plots into this directory
        #[arg(long)]
        out: Option<PathBuf>,
        /// Figure format
        #[arg(long, value_enum, default_value_t = PlotFormat::Png)]
        format: PlotFormat,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Fly one scenario with all six controllers and print the paper's table
    #[command(allow_negative_numbers = true)]
    Compare {
        /// Scenario (see `list`)
        #[arg(long, value_enum)]
        scenario: ScenarioName,
        /// Write the logs and plots into this directory
        #[arg(long)]
        out: Option<PathBuf>,
        /// Figure format
        #[arg(long, value_enum, default_value_t = PlotFormat::Png)]
        format: PlotFormat,
        /// Print one JSON array of the six summaries instead of the table
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Mission files (QGroundControl .plan, QGC WPL 110)
    #[command(subcommand)]
    Mission(MissionCommand),
    /// Fly a grid of cases on all cores and check them against the grid's limits
    ///
    /// Writes runs.csv and runs.jsonl (one row per run) and summary.txt into --out, prints the
    /// pass/fail tables, and exits with 1 if any run fails its limits (README "Sweeps").
    Sweep {
        /// The grid: factors, design and limits (see sitl/grids/)
        #[arg(long)]
        grid: PathBuf,
        /// Worker threads (default: the available parallelism)
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory (default: sweep-<grid name>)
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a core parameter in every case, NAME=VALUE (repeatable; after the grid's own)
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
        /// Print the grid's cases as one JSON array and exit (for runners that fly them
        /// elsewhere, e.g. tools/ray/sweep.py)
        #[arg(long, conflicts_with_all = ["case", "results"])]
        list_cases: bool,
        /// Fly only case K and print its result as one JSON line (for --results)
        #[arg(long, value_name = "K", conflicts_with = "results")]
        case: Option<usize>,
        /// Write the outputs from the JSON lines of `--case` runs in FILE (every case once, any
        /// order) instead of flying the grid: the same runs.csv, runs.jsonl and summary.txt
        #[arg(long, value_name = "FILE")]
        results: Option<PathBuf>,
    },
}

#[derive(Subcommand, Debug)]
enum MissionCommand {
    /// Check a mission file against the vehicle's rules and print what it would fly
    ///
    /// One line per item (seq, command, position from home in NED and lat/lon, sprayer), then
    /// the path length and an estimated time; or the refused item and why, with exit code 1.
    #[command(allow_negative_numbers = true)]
    Check {
        /// The .plan or WPL 110 file
        file: PathBuf,
        /// Home as LAT,LON,ALT [deg, deg, m AMSL], as serve mode takes it (PX4_HOME_LAT/LON/ALT
        /// if not given)
        #[arg(long)]
        home: Option<String>,
        /// Override a core parameter, NAME=VALUE (repeatable), e.g. --param PLB_SPRAY_SERVO=10
        #[arg(long = "param", value_name = "NAME=VALUE")]
        params: Vec<String>,
    },
}

/// Read and parse a mission file; the error names the file.
fn read_mission(path: &Path) -> Result<plumb_sitl::mission_file::MissionFile, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("--mission {}: {e}", path.display()))?;
    plumb_sitl::mission_file::parse(&text).map(|(_, m)| m).map_err(|e| format!("{}: {e}", path.display()))
}

/// `mission check`: Ok(true) if the vehicle takes the file.
fn mission_check(file: &Path, home: Option<&str>, params: &[String]) -> Result<bool, String> {
    let home = parse_home(home)?;
    validate_home(home)?;
    let mut p = Params::new();
    for text in params {
        let (id, v) = parse_param(text)?;
        p.set(id, v).map_err(|e| format!("--param {text}: {e:?}"))?;
    }
    let m = read_mission(file)?;
    match plumb_sitl::mission_file::check(&m, home, p) {
        Ok(report) => {
            print!("{report}");
            Ok(true)
        }
        Err(e) => {
            eprintln!("plumb-sitl: {}: {e}", file.display());
            Ok(false)
        }
    }
}

use plumb_sitl::serve::validate_home;

fn spec(scenario: ScenarioName, controller: Controller, v: &VehicleArgs) -> Result<RunSpec, String> {
    let mut s = RunSpec::new(scenario, controller);
    if let Some(m) = v.payload_kg {
        s.set_payload_kg(m);
    }
    if let Some(l) = v.cable_m {
        s.plant.cable_m = l;
    }
    s.seed = v.seed;
    s.sensors = v.sensors.into();
    s.sensors.delay_steps = v.sensor_delay;
    s.sensors.dropout_prob = v.dropout;
    let (speed, from_deg) = parse_wind(v.wind.as_deref())?;
    if !(v.gust.is_finite() && v.gust >= 0.0) {
        return Err(format!("--gust {}: expected a gust RMS in m/s, >= 0", v.gust));
    }
    s.wind = WindConfig::from_speed_dir(speed, from_deg, v.gust);
    s.params = v.params.iter().map(|p| parse_param(p)).collect::<Result<_, _>>()?;
    Ok(s)
}

/// One `--param NAME=VALUE`: the name must be a core parameter other than `PLB_CTRL` (which
/// `--controller` sets) and the value must pass the table's range check.
fn parse_param(text: &str) -> Result<(ParamId, f32), String> {
    let Some((name, value)) = text.split_once('=') else {
        return Err(format!("--param {text:?}: expected NAME=VALUE, e.g. PLB_GP_KXY=0.5"));
    };
    let (name, value) = (name.trim(), value.trim());
    plumb_sitl::sweep::param_override(name, value).map_err(|e| format!("--param {text:?}: {e}"))
}

/// Create `dir` and check that it takes a file.
fn writable_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create --out {}: {e}", dir.display()))?;
    let probe = dir.join(".plumb-write-test");
    std::fs::write(&probe, b"").map_err(|e| format!("cannot write into --out {}: {e}", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// The core's parameters of a run (as the runner sets them).
fn run_params(s: &RunSpec) -> Result<Params, String> {
    let mut params = Params::new();
    params.set(ParamId::PLB_CTRL, s.controller.param_value()).map_err(|e| format!("PLB_CTRL: {e:?}"))?;
    for (id, v) in &s.params {
        params.set(*id, *v).map_err(|e| format!("{} = {v}: {e:?}", id.info().name))?;
    }
    Ok(params)
}

fn log_meta(s: &RunSpec) -> LogMeta {
    LogMeta { scenario: s.scenario.name().into(), controller: s.controller.name().into(), seed: s.seed }
}

fn write_csv(path: &Path, s: &RunSpec, out: &RunOutput) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let params = run_params(s)?;
    let mut emit = || -> std::io::Result<()> {
        write!(w, "{}", csv_metadata(&log_meta(s), &params))?;
        writeln!(w, "{}", csv_header())?;
        for r in &out.rows {
            writeln!(w, "{}", r.csv_line_compact())?;
        }
        w.flush()
    };
    emit().map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The paper's figures for a comparison: position against command (Fig. 8/9), swing and mass
/// (Fig. 14), and the X–Y path for spraying (Fig. 11).
fn compare_plots(dir: &Path, scenario: ScenarioName, ext: &str, results: &[RunOutput]) -> Result<(), String> {
    let series: Vec<plot::Series> =
        results.iter().map(|r| plot::Series { label: r.summary.controller, rows: &r.rows }).collect();
    let name = scenario.name();
    let e = |e: plot::PlotError| e.to_string();
    plot::position_vs_command(
        &dir.join(format!("{name}-compare-position.{ext}")),
        &format!("{name}: position"),
        &series,
    )
    .map_err(e)?;
    if scenario.payload_kg() > 0.0 {
        plot::swing_and_mass(
            &dir.join(format!("{name}-compare-swing.{ext}")),
            &format!("{name}: payload"),
            &series,
        )
        .map_err(e)?;
    }
    if scenario.smoothed() {
        plot::xy_path(&dir.join(format!("{name}-compare-xy.{ext}")), &format!("{name}: X-Y path"), &series)
            .map_err(e)?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(Command::Sweep { grid, jobs, out, params, list_cases, case, results }) = &cli.command {
        let how = SweepMode { params, list_cases: *list_cases, case: *case, results: results.as_deref() };
        return match sweep(grid, *jobs, out.as_deref(), &how) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(msg) => {
                eprintln!("plumb-sitl: error: {msg}");
                ExitCode::from(2)
            }
        };
    }
    if let Some(Command::Mission(MissionCommand::Check { file, home, params })) = &cli.command {
        return match mission_check(file, home.as_deref(), params) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(msg) => {
                eprintln!("plumb-sitl: error: {msg}");
                ExitCode::from(2)
            }
        };
    }
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("plumb-sitl: error: {msg}");
            ExitCode::from(2)
        }
    }
}

/// What `sweep` does besides flying the whole grid.
struct SweepMode<'a> {
    params: &'a [String],
    list_cases: bool,
    case: Option<usize>,
    results: Option<&'a Path>,
}

/// `sweep`: Ok(true) if every run met its limits.
fn sweep(grid: &Path, jobs: Option<usize>, out: Option<&Path>, how: &SweepMode) -> Result<bool, String> {
    use plumb_sitl::sweep::{
        Plan, case_result_json, collect_case_results, evaluate, run_all, summary_table, write_outputs,
    };
    let mut plan = Plan::load(grid)?;
    let overrides: Vec<(ParamId, f32)> =
        how.params.iter().map(|p| parse_param(p)).collect::<Result<_, _>>()?;
    plan.add_overrides(&overrides);
    if how.list_cases {
        let cases: Vec<serde_json::Value> = plan.cases.iter().map(|c| c.to_json()).collect();
        println!("{}", serde_json::Value::Array(cases));
        return Ok(true);
    }
    if let Some(k) = how.case {
        let case = plan.cases.get(k).ok_or_else(|| {
            format!("--case {k}: the grid has {} cases (0..{})", plan.cases.len(), plan.cases.len())
        })?;
        let r = run(&case.spec(plan.grid.duration_s)).map(|o| o.summary).map_err(|e| e.to_string());
        println!("{}", case_result_json(k, &r));
        return Ok(true);
    }
    let dir = match out {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from(format!(
            "sweep-{}",
            grid.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "grid".into())
        )),
    };
    writable_dir(&dir)?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let source = how.results.map_or(format!("on {jobs} workers"), |f| format!("from {}", f.display()));
    eprintln!(
        "plumb-sitl: sweep {}: {} runs {source} into {}",
        grid.display(),
        plan.cases.len(),
        dir.display()
    );
    // Drawn on stderr, and only on a terminal.
    let bar = indicatif::ProgressBar::new(plan.cases.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, ETA {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let results = match how.results {
        Some(file) => {
            let text =
                std::fs::read_to_string(file).map_err(|e| format!("--results {}: {e}", file.display()))?;
            collect_case_results(&plan, &text).map_err(|e| format!("--results {}: {e}", file.display()))?
        }
        None => run_all(&plan, jobs, &bar),
    };
    bar.finish_and_clear();
    let outcomes = evaluate(&plan, &results);
    write_outputs(&dir, &outcomes)?;
    let table = summary_table(&plan, &outcomes);
    let path = dir.join("summary.txt");
    std::fs::write(&path, &table).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    print!("{table}");
    Ok(outcomes.iter().all(|o| o.pass()))
}

fn execute(cli: Cli) -> Result<(), String> {
    match cli.command {
        None => serve_mode(&cli.serve),
        Some(Command::Sweep { .. }) => Err("sweep is handled before execute".into()),
        Some(Command::Mission(_)) => Err("mission is handled before execute".into()),
        Some(Command::List) => {
            println!("scenarios:");
            for s in ScenarioName::ALL {
                println!("  {:<16} {}", s.name(), s.description());
            }
            println!("controllers:");
            for c in Controller::ALL {
                println!("  {:<16} {}", c.name(), c.description());
            }
            Ok(())
        }
        Some(Command::Run { scenario, controller, json, out, format, vehicle }) => {
            if let Some(dir) = &out {
                writable_dir(dir)?;
            }
            let s = spec(scenario, controller, &vehicle)?;
            let result = run(&s).map_err(|e| e.to_string())?;
            if let Some(dir) = &out {
                let stem = format!("{}-{}", scenario.name(), s.controller.name());
                write_csv(&dir.join(format!("{stem}.csv")), &s, &result)?;
                write_run_ulog(
                    &dir.join(format!("{stem}.ulg")),
                    &result.rows,
                    &log_meta(&s),
                    &run_params(&s)?,
                )?;
                let title = format!("{} / {}", scenario.name(), s.controller.name());
                let limits = plot::RunLimits {
                    tilt_max_deg: f64::from(run_params(&s)?.get(ParamId::MPC_TILTMAX_AIR)),
                    omega_max_rad_s: s.plant.omega_max_rad_s,
                };
                plot::single_run(
                    dir,
                    &stem,
                    format.ext(),
                    &title,
                    s.controller.name(),
                    &result.rows,
                    &limits,
                )
                .map_err(|e| e.to_string())?;
            }
            if json {
                let text = serde_json::to_string(&result.summary).map_err(|e| format!("JSON: {e}"))?;
                println!("{text}");
            } else {
                print!("{}", run_summary(&result.summary));
            }
            Ok(())
        }
        Some(Command::Compare { scenario, out, json, format, vehicle }) => {
            if let Some(dir) = &out {
                writable_dir(dir)?;
            }
            // Check the arguments before the first run.
            spec(scenario, Controller::Pid, &vehicle)?;
            let bar = if json { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(6) };
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let mut results = Vec::new();
            for c in Controller::ALL {
                bar.set_message(c.name());
                let s = spec(scenario, c, &vehicle)?;
                let r = run(&s).map_err(|e| e.to_string())?;
                if let Some(dir) = &out {
                    write_csv(&dir.join(format!("{}-{}.csv", scenario.name(), c.name())), &s, &r)?;
                }
                results.push(r);
                bar.inc(1);
            }
            bar.finish_and_clear();
            if let Some(dir) = &out {
                compare_plots(dir, scenario, format.ext(), &results)?;
            }
            let summaries: Vec<_> = results.iter().map(|r| r.summary.clone()).collect();
            if json {
                println!("{}", serde_json::to_string(&summaries).map_err(|e| format!("JSON: {e}"))?);
            } else {
                print!("{}", compare_table(scenario.name(), &summaries));
            }
            Ok(())
        }
    }
}

use plumb_sitl::serve::DEFAULT_HOME;

fn parse_home(arg: Option<&str>) -> Result<(f64, f64, f32), String> {
    let text = match arg {
        Some(t) => t.to_string(),
        None => {
            let var = |name: &str| match std::env::var(name) {
                Ok(v) => Ok(Some(v)),
                Err(std::env::VarError::NotPresent) => Ok(None),
                Err(_) => Err(format!("{name}: not valid text")),
            };
            let (lat, lon, alt) = (var("PX4_HOME_LAT")?, var("PX4_HOME_LON")?, var("PX4_HOME_ALT")?);
            if lat.is_none() && lon.is_none() && alt.is_none() {
                return Ok(DEFAULT_HOME);
            }
            // Each variable on its own, as PX4 reads them: a missing one keeps the default.
            let num = |name: &str, v: Option<String>, default: f64| -> Result<f64, String> {
                match v {
                    None => Ok(default),
                    Some(t) => t
                        .trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| format!("{name}={t:?}: expected a number")),
                }
            };
            let la = num("PX4_HOME_LAT", lat, DEFAULT_HOME.0)?;
            let lo = num("PX4_HOME_LON", lon, DEFAULT_HOME.1)?;
            let al = num("PX4_HOME_ALT", alt, f64::from(DEFAULT_HOME.2))?;
            format!("{la},{lo},{al}")
        }
    };
    let bad = || {
        format!("--home {text:?}: expected LAT,LON,ALT in degrees and metres, e.g. 47.397742,8.545594,488")
    };
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [la, lo, al] = parts.as_slice() else { return Err(bad()) };
    match (la.parse::<f64>(), lo.parse::<f64>(), al.parse::<f32>()) {
        (Ok(a), Ok(b), Ok(c)) => Ok((a, b, c)),
        _ => Err(bad()),
    }
}

/// `--wind SPEED[,FROM]` as (speed \[m/s\], from \[deg\]); no argument is still air. The one
/// parser of serve mode, `run` and `compare`.
fn parse_wind(arg: Option<&str>) -> Result<(f64, f64), String> {
    let Some(text) = arg else { return Ok((0.0, 0.0)) };
    let bad = || format!("--wind {text:?}: expected SPEED[,FROM] in m/s and degrees 0..360, e.g. 3,270");
    let parts: Vec<f64> =
        text.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    let (speed, from_deg) = match parts.as_slice() {
        [s] => (*s, 0.0),
        [s, d] => (*s, *d),
        _ => return Err(bad()),
    };
    if !(speed.is_finite() && speed >= 0.0 && from_deg.is_finite() && (0.0..=360.0).contains(&from_deg)) {
        return Err(bad());
    }
    Ok((speed, from_deg))
}

fn serve_mode(a: &ServeArgs) -> Result<(), String> {
    let (speed, from_deg) = parse_wind(a.wind.as_deref())?;
    let wind = WindConfig::from_speed_dir(speed, from_deg, 0.0);
    let mut plant = plumb_sitl::plant::PlantParams {
        payload_kg: a.payload_kg,
        payload_min_kg: plumb_sitl::scenario::SPRAY_RESIDUAL_KG.min(a.payload_kg.max(0.0)),
        cable_m: a.cable_m,
        ..Default::default()
    };
    // Without drag the wind would not act on the vehicle (plant docs).
    wind.apply_drag(&mut plant);
    let cfg = ServeConfig {
        instance: a.instance,
        speed: a.speed,
        home: parse_home(a.home.as_deref())?,
        plant,
        controller: a.controller,
        wind_ned_m_s: wind.mean_ned_m_s,
        sensors: a.sensors.into(),
        log_dir: a.log.clone(),
        tlog: a.tlog.clone(),
        duration_s: a.duration,
        status_line: std::io::stdout().is_terminal(),
        signing_key: a.signing_key.as_deref().map(read_signing_key).transpose()?,
        signing_trusted_link: a.signing_trusted_link.map(|l| match l {
            TrustedLink::Gcs => plumb_mavlink::Link::Gcs,
            TrustedLink::Api => plumb_mavlink::Link::Api,
        }),
        signing_store: a
            .signing_store
            .clone()
            .unwrap_or_else(|| plumb_sitl::keystore::default_path(a.instance)),
        battery_mah: a.battery_mah,
        battery_start_pct: a.battery_start,
        mission: a.mission.as_deref().map(read_mission).transpose()?,
        spray_flow_kg_s: a.spray_flow_kg_s,
    };
    cfg.validate()?;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .map_err(|e| format!("cannot catch Ctrl-C: {e}"))?;
    println!("{}", banner(&cfg));
    let _ = std::io::stdout().flush();
    let summary = serve(&cfg, stop)?;
    let t = summary.timing;
    println!(
        "plumb-sitl: stopped after {:.1} s simulated; tick lateness p50 {} µs, p99 {} µs, max {} µs, {} missed deadlines of {} ticks, {} stalls",
        summary.sim_time_s, t.p50_us, t.p99_us, t.max_us, t.missed_deadlines, t.ticks, t.stalls
    );
    for (link, l) in plumb_mavlink::Link::ALL.iter().zip(summary.links) {
        let name = match link {
            plumb_mavlink::Link::Gcs => "GCS",
            plumb_mavlink::Link::Api => "API",
        };
        println!(
            "plumb-sitl: {name} link: {} frames in, {} refused by signing, {} replies dropped (sender over its share of a tick), {} frames dropped (outbox full)",
            l.rx_frames, l.rx_refused, l.reply_dropped, l.tx_dropped
        );
    }
    if a.stats {
        println!("{}", serde_json::to_string(&summary).map_err(|e| format!("JSON: {e}"))?);
    }
    Ok(())
}
