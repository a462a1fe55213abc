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
use plumb_sitl::log::csv_header;
use plumb_sitl::plot;
use plumb_sitl::report::{compare_table, run_summary};
use plumb_sitl::runner::{RunOutput, RunSpec, run};
use plumb_sitl::scenario::ScenarioName;
use plumb_sitl::sensors::SensorConfig;
use plumb_sitl::serve::{ServeConfig, banner, serve};

/// Parse a controller name (one of `Controller::ALL`'s names).
fn controller_parser() -> impl clap::builder::TypedValueParser<Value = Controller> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(
        Controller::ALL.map(|c| clap::builder::PossibleValue::new(c.name()).help(c.description())),
    )
    // The parser only lets the six names through.
    .map(|s: String| Controller::from_name(&s).unwrap_or(Controller::IbksSogp))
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
    /// PX4 instance i: GCS link on UDP 18570+i → 14550, API link on 14580+i → 14540+i, system id i+1 (0..9)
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
    /// Write the per-step CSV log into this directory (flushed at Ctrl-C)
    #[arg(long)]
    log: Option<PathBuf>,
    /// Stop after this much simulated time [s] (default: run until Ctrl-C)
    #[arg(long)]
    duration: Option<f64>,
    /// Print the loop timing (lateness against the deadlines) as JSON when stopping
    #[arg(long)]
    stats: bool,
    /// MAVLink 2 signing: FILE holds the 32-byte key as 64 hex digits; frames must then be
    /// signed on every link (except --signing-trusted-link), and the vehicle signs its own
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// With --signing-key: the link that also takes unsigned frames (e.g. `api` for MAVSDK,
    /// which has no signing)
    #[arg(long, value_enum, requires = "signing_key")]
    signing_trusted_link: Option<TrustedLink>,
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
    /// Seed of the sensor noise
    #[arg(long, default_value_t = 0)]
    seed: u64,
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
        /// Write the per-step CSV log and plots into this directory
        #[arg(long)]
        out: Option<PathBuf>,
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
        /// Print one JSON array of the six summaries instead of the table
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
}

fn spec(scenario: ScenarioName, controller: Controller, v: &VehicleArgs) -> RunSpec {
    let mut s = RunSpec::new(scenario, controller);
    if let Some(m) = v.payload_kg {
        s.plant.payload_kg = m;
        s.plant.payload_min_kg = s.plant.payload_min_kg.min(m.max(0.0));
    }
    if let Some(l) = v.cable_m {
        s.plant.cable_m = l;
    }
    s.seed = v.seed;
    s.sensors = v.sensors.into();
    s.sensors.delay_steps = v.sensor_delay;
    s.sensors.dropout_prob = v.dropout;
    s
}

/// Create `dir` and check that it takes a file.
fn writable_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create --out {}: {e}", dir.display()))?;
    let probe = dir.join(".plumb-write-test");
    std::fs::write(&probe, b"").map_err(|e| format!("cannot write into --out {}: {e}", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

fn write_csv(path: &Path, out: &RunOutput) -> Result<(), String> {
    let f = std::fs::File::create(path).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let mut emit = || -> std::io::Result<()> {
        writeln!(w, "{}", csv_header())?;
        for r in &out.rows {
            writeln!(w, "{}", r.csv_line())?;
        }
        w.flush()
    };
    emit().map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The paper's figures for a comparison: position against command (Fig. 8/9), swing and mass
/// (Fig. 14), and the X–Y path for spraying (Fig. 11).
fn compare_plots(dir: &Path, scenario: ScenarioName, results: &[RunOutput]) -> Result<(), String> {
    let series: Vec<plot::Series> =
        results.iter().map(|r| plot::Series { label: r.summary.controller, rows: &r.rows }).collect();
    let name = scenario.name();
    let e = |e: plot::PlotError| e.to_string();
    plot::position_vs_command(
        &dir.join(format!("{name}-position.png")),
        &format!("{name}: position"),
        &series,
    )
    .map_err(e)?;
    if scenario.payload_kg() > 0.0 {
        plot::swing_and_mass(&dir.join(format!("{name}-swing.png")), &format!("{name}: payload"), &series)
            .map_err(e)?;
    }
    if scenario.smoothed() {
        plot::xy_path(&dir.join(format!("{name}-xy.png")), &format!("{name}: X-Y path"), &series)
            .map_err(e)?;
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("plumb-sitl: error: {msg}");
            ExitCode::from(2)
        }
    }
}

fn execute(cli: Cli) -> Result<(), String> {
    match cli.command {
        None => serve_mode(&cli.serve),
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
        Some(Command::Run { scenario, controller, json, out, vehicle }) => {
            if let Some(dir) = &out {
                writable_dir(dir)?;
            }
            let s = spec(scenario, controller, &vehicle);
            let result = run(&s).map_err(|e| e.to_string())?;
            if let Some(dir) = &out {
                write_csv(&dir.join(format!("{}-{}.csv", scenario.name(), s.controller.name())), &result)?;
                let title = format!("{} / {}", scenario.name(), s.controller.name());
                plot::single_run(dir, &title, s.controller.name(), &result.rows)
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
        Some(Command::Compare { scenario, out, json, vehicle }) => {
            if let Some(dir) = &out {
                writable_dir(dir)?;
            }
            let bar = if json { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(6) };
            bar.set_style(
                indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            let mut results = Vec::new();
            for c in Controller::ALL {
                bar.set_message(c.name());
                let s = spec(scenario, c, &vehicle);
                let r = run(&s).map_err(|e| e.to_string())?;
                if let Some(dir) = &out {
                    write_csv(&dir.join(format!("{}-{}.csv", scenario.name(), c.name())), &r)?;
                }
                results.push(r);
                bar.inc(1);
            }
            bar.finish_and_clear();
            if let Some(dir) = &out {
                compare_plots(dir, scenario, &results)?;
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

/// PX4's default home (Zurich), as `PX4_HOME_LAT/LON/ALT`.
const DEFAULT_HOME: (f64, f64, f32) = (47.397742, 8.545594, 488.0);

fn parse_home(arg: Option<&str>) -> Result<(f64, f64, f32), String> {
    let text = match arg {
        Some(t) => t.to_string(),
        None => match (
            std::env::var("PX4_HOME_LAT"),
            std::env::var("PX4_HOME_LON"),
            std::env::var("PX4_HOME_ALT"),
        ) {
            (Ok(a), Ok(b), c) => format!("{a},{b},{}", c.unwrap_or_else(|_| DEFAULT_HOME.2.to_string())),
            _ => return Ok(DEFAULT_HOME),
        },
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

fn parse_wind(arg: Option<&str>) -> Result<[f64; 3], String> {
    let Some(text) = arg else { return Ok([0.0; 3]) };
    let bad = || format!("--wind {text:?}: expected SPEED[,FROM] in m/s and degrees, e.g. 3,270");
    let parts: Vec<f64> =
        text.split(',').map(|p| p.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| bad())?;
    let (speed, from_deg) = match parts.as_slice() {
        [s] => (*s, 0.0),
        [s, d] => (*s, *d),
        _ => return Err(bad()),
    };
    if !(speed.is_finite() && speed >= 0.0 && from_deg.is_finite()) {
        return Err(bad());
    }
    // The air moves toward the opposite of where it comes from.
    let to = (from_deg + 180.0).to_radians();
    Ok([speed * to.cos(), speed * to.sin(), 0.0])
}

fn serve_mode(a: &ServeArgs) -> Result<(), String> {
    let plant = plumb_sitl::plant::PlantParams {
        payload_kg: a.payload_kg,
        payload_min_kg: plumb_sitl::scenario::SPRAY_RESIDUAL_KG.min(a.payload_kg.max(0.0)),
        cable_m: a.cable_m,
        ..Default::default()
    };
    let cfg = ServeConfig {
        instance: a.instance,
        speed: a.speed,
        home: parse_home(a.home.as_deref())?,
        plant,
        controller: a.controller,
        wind_ned_m_s: parse_wind(a.wind.as_deref())?,
        sensors: a.sensors.into(),
        log_dir: a.log.clone(),
        duration_s: a.duration,
        status_line: std::io::stdout().is_terminal(),
        signing_key: a.signing_key.as_deref().map(read_signing_key).transpose()?,
        signing_trusted_link: a.signing_trusted_link.map(|l| match l {
            TrustedLink::Gcs => plumb_mavlink::Link::Gcs,
            TrustedLink::Api => plumb_mavlink::Link::Api,
        }),
    };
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
    if a.stats {
        println!("{}", serde_json::to_string(&summary).map_err(|e| format!("JSON: {e}"))?);
    }
    Ok(())
}
