//! `plumb-sitl`: the Plumb software-in-the-loop simulator.
//!
//! `plumb-sitl list` names the scenarios and controllers; `plumb-sitl run` flies one headless;
//! `plumb-sitl compare` flies all six controllers on one scenario and prints the paper's tables.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use plumb_firmware::Controller;
use plumb_sitl::log::csv_header;
use plumb_sitl::plot;
use plumb_sitl::report::{compare_table, run_summary};
use plumb_sitl::runner::{RunOutput, RunSpec, run};
use plumb_sitl::scenario::ScenarioName;
use plumb_sitl::sensors::SensorConfig;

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

#[derive(Parser, Debug)]
#[command(
    name = "plumb-sitl",
    version,
    about = "Plumb SITL: a quadrotor with a slung payload, flown by the Plumb flight core"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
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
    s.sensors = match v.sensors {
        SensorPreset::Ideal => SensorConfig::default(),
        SensorPreset::Realistic => SensorConfig::realistic(),
    };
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
        None => {
            println!("plumb-sitl: the Plumb flight core flying a quadrotor with a slung payload.\n");
            println!("  plumb-sitl list                                     scenarios and controllers");
            println!("  plumb-sitl run --scenario spraying --controller ibks-sogp");
            println!("  plumb-sitl compare --scenario payload-step-z        the paper's Table 2/4 layout\n");
            println!("Real-time serving to QGroundControl/MAVSDK arrives with the MAVLink services.");
            println!("Try `plumb-sitl --help`.");
            Ok(())
        }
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
