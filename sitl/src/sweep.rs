//! `plumb-sitl sweep --grid FILE.toml`: a matrix of runs, checked against limits given in the
//! same file, with one CSV row and one JSON line per run and the pass/fail tables.
//!
//! # The grid file
//!
//! ```toml
//! duration_s = 16.0              # optional: shorten every run (clamped to the scenario's length)
//! cable_param = "PLB_SW_L"       # optional: the core parameter cable_setting_factor sets
//!
//! [matrix]                       # every list is a factor; defaults in brackets
//! scenarios = ["payload-step-x", "spraying"]
//! controllers = ["all"]          # or names: "pid", "pid-sogp", ...
//! payload_kg = [0, 2, 10]        # [the scenario's own]
//! cable_m = [0.5, 1.5]           # [0.5]
//! sensors = ["ideal", "realistic"]   # ["ideal"]
//! sensor_delay = [0, 3]          # control periods [0]
//! dropout = [0.0, 0.2]           # [0.0]
//! wind = [[0, 0], [8, 270]]      # [speed m/s, from deg] [[0, 0]]
//! gust = [0, 2]                  # gust RMS m/s [0]
//! seeds = [1, 2]                 # [0]
//! params = [{}, { PLB_GP_KXY = 0.5 }]   # override sets [{}]
//! cable_setting_factor = [1.0, 0.5]     # cable_param = factor × cable_m [not set]
//!
//! [design]
//! kind = "latin"                 # "full" (default) or "latin"
//! samples = 240                  # latin: points of the factors other than scenario × controller
//! seed = 1
//!
//! [limits]                       # each optional; a run passes if value ≤ max for every one
//! residual_swing_deg_max = 3.0   # swing.residual_deg
//! attitude_pp_deg_max = 2.0      # attitude_pp_last2s_deg
//! final_pos_error_h_m_max = 0.2  # final_pos_error_m.horizontal
//! final_pos_error_v_m_max = 0.2  # final_pos_error_m.vertical (not for exempt_vertical)
//! tilt_max_deg_max = 32.0        # tilt_max_deg
//! peak_swing_deg_max = 30.0      # swing.peak_deg
//! arrival_s_max = 4.0            # axes.x/y.arrival_s of every commanded horizontal axis (null fails)
//! arrival_z_s_max = 4.0          # axes.z.arrival_s if altitude is commanded
//! all_finite = true
//! exempt_vertical = ["ibs"]      # controllers whose vertical error is not checked
//! sogp_iae_vs_base_max_pct = 2.0 # total IAE of each SOGP run vs its base on the same case
//! [limits.scenario.spraying]     # per-scenario overrides of any of the above
//! arrival_s_max = 6.0
//! ```
//!
//! Every name and value is checked when the file is loaded (unknown keys, scenarios,
//! controllers, sensor presets and parameters, values outside the parameter table's range, a
//! `cable_param` the core does not have, invalid plant, sensor or wind figures): a bad grid
//! fails before the first run, with the offending name in the message.
//!
//! # Design
//!
//! Scenarios × controllers are always crossed, so that every SOGP configuration meets its base
//! on the same case. The other factors form the *points*: `full` is their whole product (the
//! first factor above varies slowest), `latin` is `samples` points of a balanced Latin design:
//! for each factor with k levels, a column in which every level appears ⌊N/k⌋ or ⌈N/k⌉ times,
//! shuffled by its own seeded stream (SplitMix64 from `design.seed` and the factor's position).
//! Each factor's levels are then spread evenly over the points and combinations of factors are
//! sampled, not enumerated; with N a multiple of every level count each level appears exactly
//! N/k times.
//!
//! # Determinism
//!
//! A case is built from the file alone, each run is bit-reproducible (see [`crate::runner`]),
//! workers only pick the next case off a shared counter, and the outputs are sorted by case
//! index: the files do not depend on `--jobs`. The wall-clock `realtime_factor` is left out.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use plumb_firmware::Controller;
use plumb_firmware::params::{ParamError, ParamId};
use serde::Deserialize;

use crate::runner::{RunSpec, Summary, run};
use crate::scenario::ScenarioName;
use crate::sensors::{SensorConfig, SplitMix64};
use crate::wind::WindConfig;

/// A core parameter override `NAME = VALUE`, checked against the parameter table. `PLB_CTRL` is
/// refused: the controller is its own axis (`--controller`, `controllers = [...]`).
pub fn param_override(name: &str, value: &str) -> Result<(ParamId, f32), String> {
    let v: f32 = value.parse().map_err(|_| format!("{name} = {value:?}: not a number"))?;
    param_value(name, v)
}

fn param_value(name: &str, v: f32) -> Result<(ParamId, f32), String> {
    let id = ParamId::from_name(name).ok_or_else(|| format!("no core parameter is named {name:?}"))?;
    if id == ParamId::PLB_CTRL {
        return Err("PLB_CTRL is set by the controller, not by a parameter override".into());
    }
    check_param(id, v)?;
    Ok((id, v))
}

/// `value` against `id`'s row of the table, with the range in the message.
pub fn check_param(id: ParamId, value: f32) -> Result<(), String> {
    let info = id.info();
    info.check(value).map_err(|e| {
        let why = match e {
            ParamError::OutOfRange => {
                format!("outside [{}, {}] {}", info.min, info.max, id.unit()).trim_end().to_string()
            }
            ParamError::NotInteger => "must be an integer".into(),
            ParamError::NotFinite => "must be finite".into(),
            other => format!("{other:?}"),
        };
        format!("{} = {value}: {why}", info.name)
    })
}

/// The grid file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    /// Shorten every run to this many simulated seconds (clamped to the scenario's length).
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// The core parameter that `cable_setting_factor` sets to `factor × cable_m`.
    #[serde(default)]
    pub cable_param: Option<String>,
    /// The factors.
    pub matrix: Matrix,
    /// How the points are chosen.
    #[serde(default)]
    pub design: Design,
    /// What every run must satisfy.
    #[serde(default)]
    pub limits: LimitSet,
}

/// The factors of a grid; see the module docs for the defaults.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Matrix {
    /// Scenario names.
    pub scenarios: Vec<String>,
    /// Controller names, or `"all"`.
    pub controllers: Vec<String>,
    /// Payload masses \[kg\]; empty: the scenario's own.
    #[serde(default)]
    pub payload_kg: Vec<f64>,
    /// Cable lengths \[m\].
    #[serde(default = "default_cable")]
    pub cable_m: Vec<f64>,
    /// Sensor presets: `"ideal"`, `"realistic"`.
    #[serde(default = "default_sensors")]
    pub sensors: Vec<String>,
    /// Sensor delays \[control periods\].
    #[serde(default = "default_delay")]
    pub sensor_delay: Vec<usize>,
    /// Dropout probabilities.
    #[serde(default = "default_zero")]
    pub dropout: Vec<f64>,
    /// Steady winds `[speed m/s, from deg]`.
    #[serde(default = "default_wind")]
    pub wind: Vec<[f64; 2]>,
    /// Gust RMS \[m/s\].
    #[serde(default = "default_zero")]
    pub gust: Vec<f64>,
    /// Seeds of the sensor noise and gusts.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// Sets of parameter overrides.
    #[serde(default = "default_params")]
    pub params: Vec<BTreeMap<String, f64>>,
    /// Factors of the cable-length setting; empty: not set.
    #[serde(default)]
    pub cable_setting_factor: Vec<f64>,
}

impl Matrix {
    /// The number of levels of each crossed factor, in the order of the design's columns:
    /// payload, cable, sensors, delay, dropout, wind, gust, seed, parameter set, cable-setting
    /// factor. An empty payload or cable-setting list is one level (the scenario's payload, the
    /// setting unset).
    pub fn levels(&self) -> [usize; 10] {
        [
            self.payload_kg.len().max(1),
            self.cable_m.len(),
            self.sensors.len(),
            self.sensor_delay.len(),
            self.dropout.len(),
            self.wind.len(),
            self.gust.len(),
            self.seeds.len(),
            self.params.len(),
            self.cable_setting_factor.len().max(1),
        ]
    }
}

fn default_cable() -> Vec<f64> {
    vec![crate::scenario::CABLE_M]
}
fn default_sensors() -> Vec<String> {
    vec!["ideal".into()]
}
fn default_delay() -> Vec<usize> {
    vec![0]
}
fn default_zero() -> Vec<f64> {
    vec![0.0]
}
fn default_wind() -> Vec<[f64; 2]> {
    vec![[0.0, 0.0]]
}
fn default_seeds() -> Vec<u64> {
    vec![0]
}
fn default_params() -> Vec<BTreeMap<String, f64>> {
    vec![BTreeMap::new()]
}

/// Full product or a balanced Latin subset of the points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DesignKind {
    /// Every combination.
    #[default]
    Full,
    /// `samples` points, each factor's levels balanced.
    Latin,
}

/// The `[design]` table.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    /// Full or Latin.
    #[serde(default)]
    pub kind: DesignKind,
    /// Latin: number of points.
    #[serde(default)]
    pub samples: Option<usize>,
    /// Latin: seed of the shuffles.
    #[serde(default)]
    pub seed: u64,
}

/// The `[limits]` table; every limit is optional, and `scenario.<name>` overrides any of them
/// for one scenario.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitSet {
    /// `swing.residual_deg` ≤ this \[deg\].
    pub residual_swing_deg_max: Option<f64>,
    /// `attitude_pp_last2s_deg` ≤ this \[deg\].
    pub attitude_pp_deg_max: Option<f64>,
    /// `final_pos_error_m.horizontal` ≤ this \[m\].
    pub final_pos_error_h_m_max: Option<f64>,
    /// `final_pos_error_m.vertical` ≤ this \[m\], except for `exempt_vertical`.
    pub final_pos_error_v_m_max: Option<f64>,
    /// `tilt_max_deg` ≤ this \[deg\].
    pub tilt_max_deg_max: Option<f64>,
    /// `swing.peak_deg` ≤ this \[deg\].
    pub peak_swing_deg_max: Option<f64>,
    /// `arrival_s` of each commanded horizontal axis ≤ this \[s\]; never arriving fails.
    pub arrival_s_max: Option<f64>,
    /// `axes.z.arrival_s` ≤ this \[s\] where altitude is commanded.
    pub arrival_z_s_max: Option<f64>,
    /// Every logged value finite.
    pub all_finite: Option<bool>,
    /// Controllers whose vertical error is not checked (the base `ibs` sags by design).
    pub exempt_vertical: Option<Vec<String>>,
    /// Each SOGP run's total IAE against its base's on the same case, ≤ +this \[%\].
    pub sogp_iae_vs_base_max_pct: Option<f64>,
    /// Per-scenario overrides.
    #[serde(default)]
    pub scenario: BTreeMap<String, LimitSet>,
}

impl LimitSet {
    /// The limits of `scenario`: its overrides over the global ones.
    pub fn for_scenario(&self, scenario: &str) -> LimitSet {
        let Some(o) = self.scenario.get(scenario) else {
            return LimitSet { scenario: BTreeMap::new(), ..self.clone() };
        };
        LimitSet {
            residual_swing_deg_max: o.residual_swing_deg_max.or(self.residual_swing_deg_max),
            attitude_pp_deg_max: o.attitude_pp_deg_max.or(self.attitude_pp_deg_max),
            final_pos_error_h_m_max: o.final_pos_error_h_m_max.or(self.final_pos_error_h_m_max),
            final_pos_error_v_m_max: o.final_pos_error_v_m_max.or(self.final_pos_error_v_m_max),
            tilt_max_deg_max: o.tilt_max_deg_max.or(self.tilt_max_deg_max),
            peak_swing_deg_max: o.peak_swing_deg_max.or(self.peak_swing_deg_max),
            arrival_s_max: o.arrival_s_max.or(self.arrival_s_max),
            arrival_z_s_max: o.arrival_z_s_max.or(self.arrival_z_s_max),
            all_finite: o.all_finite.or(self.all_finite),
            exempt_vertical: o.exempt_vertical.clone().or_else(|| self.exempt_vertical.clone()),
            sogp_iae_vs_base_max_pct: o.sogp_iae_vs_base_max_pct.or(self.sogp_iae_vs_base_max_pct),
            scenario: BTreeMap::new(),
        }
    }
}

/// One limit a run did not meet: `value` (NaN or ∞ where the measure is missing) against `max`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Failure {
    /// The limit's key in the grid, with the axis for the arrival limits, e.g. `arrival_s_max(x)`.
    pub limit: String,
    /// The measured value.
    pub value: f64,
    /// The limit.
    pub max: f64,
}

/// `value ≤ max`; false for NaN, so that a diverged or missing measure fails.
pub fn within(value: f64, max: f64) -> bool {
    value <= max
}

/// The limit checks of one run that need no other run. A value passes if `value ≤ max`; NaN
/// (a diverged or missing measure) fails every limit it is checked against.
pub fn check_run(s: &Summary, scenario: ScenarioName, lim: &LimitSet) -> Vec<Failure> {
    let mut out = Vec::new();
    let mut le = |limit: &str, value: f64, max: Option<f64>| {
        if let Some(max) = max
            && !within(value, max)
        {
            out.push(Failure { limit: limit.to_string(), value, max });
        }
    };
    le("residual_swing_deg_max", s.swing.residual_deg, lim.residual_swing_deg_max);
    le("attitude_pp_deg_max", s.attitude_pp_last2s_deg, lim.attitude_pp_deg_max);
    le("final_pos_error_h_m_max", s.final_pos_error_m.horizontal, lim.final_pos_error_h_m_max);
    let exempt = lim.exempt_vertical.as_ref().is_some_and(|v| v.iter().any(|c| c == s.controller));
    if !exempt {
        le("final_pos_error_v_m_max", s.final_pos_error_m.vertical, lim.final_pos_error_v_m_max);
    }
    le("tilt_max_deg_max", s.tilt_max_deg, lim.tilt_max_deg_max);
    le("peak_swing_deg_max", s.swing.peak_deg, lim.peak_swing_deg_max);
    let windows = scenario.windows();
    let axes = [&s.axes.x, &s.axes.y, &s.axes.z];
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        if windows[i].is_none() {
            continue;
        }
        let max = if i == 2 { lim.arrival_z_s_max } else { lim.arrival_s_max };
        let key = if i == 2 { "arrival_z_s_max" } else { "arrival_s_max" };
        le(&format!("{key}({name})"), axes[i].arrival_s.unwrap_or(f64::INFINITY), max);
    }
    if lim.all_finite == Some(true) && !s.all_finite {
        out.push(Failure { limit: "all_finite".into(), value: 0.0, max: 1.0 });
    }
    out
}

/// Total IAE (x + y + z) \[m s\].
pub fn total_iae(s: &Summary) -> f64 {
    s.axes.x.iae_m_s + s.axes.y.iae_m_s + s.axes.z.iae_m_s
}

/// `100 (IAE_sogp − IAE_base) / IAE_base`: how much worse (positive) or better (negative) the
/// SOGP configuration tracks than its base on the same case \[%\]. NaN if either is not finite
/// or the base's is 0.
pub fn iae_vs_base_pct(sogp: &Summary, base: &Summary) -> f64 {
    let (a, b) = (total_iae(sogp), total_iae(base));
    if a.is_finite() && b.is_finite() && b > 0.0 { 100.0 * (a - b) / b } else { f64::NAN }
}

/// The base configuration of a SOGP one (`pid-sogp` → `pid`), `None` for a base.
pub fn base_of(c: Controller) -> Option<Controller> {
    if !c.sogp() {
        return None;
    }
    Controller::ALL.iter().copied().find(|b| b.law() == c.law() && !b.sogp())
}

/// Names of the point factors, in `full` order (first slowest).
pub const FACTORS: [&str; 10] = [
    "payload_kg",
    "cable_m",
    "sensors",
    "sensor_delay",
    "dropout",
    "wind",
    "gust",
    "seeds",
    "params",
    "cable_setting_factor",
];

/// One run of the sweep: a scenario, a controller and one level of every factor.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// Position in the outputs.
    pub index: usize,
    /// The point (combination of the non-crossed factors) it belongs to.
    pub point: usize,
    /// Scenario.
    pub scenario: ScenarioName,
    /// Controller.
    pub controller: Controller,
    /// Payload \[kg\]; `None`: the scenario's.
    pub payload_kg: Option<f64>,
    /// Cable \[m\].
    pub cable_m: f64,
    /// Sensor preset name.
    pub sensors: String,
    /// Sensor delay \[periods\].
    pub sensor_delay: usize,
    /// Dropout probability.
    pub dropout: f64,
    /// Wind speed \[m/s\].
    pub wind_m_s: f64,
    /// Where the wind blows from \[deg\].
    pub wind_from_deg: f64,
    /// Gust RMS \[m/s\].
    pub gust_m_s: f64,
    /// Seed.
    pub seed: u64,
    /// Which override set of `matrix.params`.
    pub params_set: usize,
    /// The core parameter overrides, the cable setting last.
    pub params: Vec<(ParamId, f32)>,
    /// Factor of the cable-length setting, if set.
    pub cable_setting_factor: Option<f64>,
}

fn sensor_preset(name: &str) -> Option<SensorConfig> {
    match name {
        "ideal" => Some(SensorConfig::default()),
        "realistic" => Some(SensorConfig::realistic()),
        _ => None,
    }
}

impl Case {
    /// The run.
    pub fn spec(&self, duration_s: Option<f64>) -> RunSpec {
        let mut s = RunSpec::new(self.scenario, self.controller);
        if let Some(m) = self.payload_kg {
            s.set_payload_kg(m);
        }
        s.plant.cable_m = self.cable_m;
        s.sensors = sensor_preset(&self.sensors).unwrap_or_default();
        s.sensors.delay_steps = self.sensor_delay;
        s.sensors.dropout_prob = self.dropout;
        s.wind = WindConfig::from_speed_dir(self.wind_m_s, self.wind_from_deg, self.gust_m_s);
        s.seed = self.seed;
        s.params = self.params.clone();
        s.duration_s = duration_s;
        s
    }

    /// The case's factors as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        let params: serde_json::Map<String, serde_json::Value> =
            self.params.iter().map(|(id, v)| (id.info().name.to_string(), serde_json::json!(v))).collect();
        serde_json::json!({
            "index": self.index,
            "point": self.point,
            "scenario": self.scenario.name(),
            "controller": self.controller.name(),
            "payload_kg": self.payload_kg,
            "cable_m": self.cable_m,
            "sensors": self.sensors,
            "sensor_delay": self.sensor_delay,
            "dropout": self.dropout,
            "wind_m_s": self.wind_m_s,
            "wind_from_deg": self.wind_from_deg,
            "gust_m_s": self.gust_m_s,
            "seed": self.seed,
            "params_set": self.params_set,
            "params": params,
            "cable_setting_factor": self.cable_setting_factor,
        })
    }

    fn params_text(&self) -> String {
        let p: Vec<String> = self.params.iter().map(|(id, v)| format!("{}={v}", id.info().name)).collect();
        p.join(";")
    }
}

/// A loaded grid: the file and every case it defines, checked.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The file.
    pub grid: Grid,
    /// Scenarios, in file order.
    pub scenarios: Vec<ScenarioName>,
    /// Controllers, in file order.
    pub controllers: Vec<Controller>,
    /// Number of points.
    pub points: usize,
    /// Every run, in output order.
    pub cases: Vec<Case>,
}

/// A balanced column of `n` entries over `k` levels, shuffled by `rng` (Fisher–Yates).
fn balanced_column(n: usize, k: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut col: Vec<usize> = (0..n).map(|j| j % k.max(1)).collect();
    for i in (1..n).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        col.swap(i, j);
    }
    col
}

/// The points of a design: the level index of each of the ten [`FACTORS`], per point, given the
/// number of levels of each.
pub fn design_points(levels: &[usize; 10], design: &Design) -> Result<Vec<[usize; 10]>, String> {
    match design.kind {
        DesignKind::Full => {
            let total: usize = levels.iter().product();
            Ok((0..total)
                .map(|mut p| {
                    let mut point = [0; 10];
                    for (f, &k) in levels.iter().enumerate().rev() {
                        point[f] = p % k;
                        p /= k;
                    }
                    point
                })
                .collect())
        }
        DesignKind::Latin => {
            let n = design
                .samples
                .filter(|&n| n > 0)
                .ok_or("design.samples: a Latin design needs samples > 0")?;
            let cols: Vec<Vec<usize>> = levels
                .iter()
                .enumerate()
                .map(|(f, &k)| {
                    let mut rng =
                        SplitMix64::new(design.seed ^ (0xD1B5_4A32_D192_ED03_u64.wrapping_mul(f as u64 + 1)));
                    balanced_column(n, k, &mut rng)
                })
                .collect();
            Ok((0..n).map(|p| std::array::from_fn(|f| cols[f][p])).collect())
        }
    }
}

fn nonempty<T>(name: &str, v: &[T]) -> Result<(), String> {
    if v.is_empty() { Err(format!("matrix.{name} is empty")) } else { Ok(()) }
}

impl Plan {
    /// Parse and check a grid; `Err` names the first bad entry.
    pub fn from_toml(text: &str) -> Result<Plan, String> {
        let grid: Grid = toml::from_str(text).map_err(|e| e.to_string())?;
        Plan::new(grid)
    }

    /// Read, parse and check a grid file.
    pub fn load(path: &Path) -> Result<Plan, String> {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Plan::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Check a grid and enumerate its cases.
    pub fn new(grid: Grid) -> Result<Plan, String> {
        let m = &grid.matrix;
        nonempty("scenarios", &m.scenarios)?;
        nonempty("controllers", &m.controllers)?;
        let scenarios = m
            .scenarios
            .iter()
            .map(|n| {
                ScenarioName::ALL.iter().copied().find(|s| s.name() == n).ok_or_else(|| {
                    format!("matrix.scenarios: no scenario is named {n:?} (see `plumb-sitl list`)")
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut controllers = Vec::new();
        for n in &m.controllers {
            if n == "all" {
                controllers.extend(Controller::ALL);
            } else {
                controllers.push(Controller::from_name(n).ok_or_else(|| {
                    format!("matrix.controllers: no controller is named {n:?} (see `plumb-sitl list`)")
                })?);
            }
        }
        for (name, v) in [("cable_m", &m.cable_m), ("dropout", &m.dropout), ("gust", &m.gust)] {
            nonempty(name, v)?;
        }
        nonempty("sensors", &m.sensors)?;
        nonempty("sensor_delay", &m.sensor_delay)?;
        nonempty("wind", &m.wind)?;
        nonempty("seeds", &m.seeds)?;
        nonempty("params", &m.params)?;
        for s in &m.sensors {
            if sensor_preset(s).is_none() {
                return Err(format!("matrix.sensors: no preset is named {s:?} (ideal, realistic)"));
            }
        }
        let param_sets = m
            .params
            .iter()
            .map(|set| set.iter().map(|(k, v)| param_value(k, *v as f32)).collect::<Result<Vec<_>, _>>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| format!("matrix.params: {e}"))?;
        let cable_id = match &grid.cable_param {
            Some(name) => Some(ParamId::from_name(name).ok_or_else(|| {
                format!(
                    "cable_param {name:?}: the core has no parameter of that name (yet); \
                     remove cable_param and cable_setting_factor, or build a core that has it"
                )
            })?),
            None => None,
        };
        if cable_id.is_none() && !m.cable_setting_factor.is_empty() {
            return Err("matrix.cable_setting_factor needs cable_param (the parameter it sets)".into());
        }
        for name in grid.limits.scenario.keys() {
            if !scenarios.iter().any(|s| s.name() == name) {
                return Err(format!("limits.scenario.{name}: not a scenario of this grid"));
            }
        }
        for o in grid.limits.scenario.values() {
            if !o.scenario.is_empty() {
                return Err("limits.scenario.*: overrides cannot nest".into());
            }
        }
        let exempts = grid
            .limits
            .exempt_vertical
            .iter()
            .chain(grid.limits.scenario.values().flat_map(|o| &o.exempt_vertical));
        for c in exempts.flatten() {
            if Controller::from_name(c).is_none() {
                return Err(format!("limits.exempt_vertical: no controller is named {c:?}"));
            }
        }
        if let Some(d) = grid.duration_s
            && !(d.is_finite() && d > 0.0)
        {
            return Err(format!("duration_s = {d}: must be finite and > 0"));
        }

        let payloads: Vec<Option<f64>> = if m.payload_kg.is_empty() {
            vec![None]
        } else {
            m.payload_kg.iter().copied().map(Some).collect()
        };
        let factors: Vec<Option<f64>> = if m.cable_setting_factor.is_empty() {
            vec![None]
        } else {
            m.cable_setting_factor.iter().copied().map(Some).collect()
        };
        let levels = m.levels();
        let points = design_points(&levels, &grid.design)?;
        let mut cases = Vec::with_capacity(points.len() * scenarios.len() * controllers.len());
        for (p, lv) in points.iter().enumerate() {
            for &scenario in &scenarios {
                for &controller in &controllers {
                    let cable_m = m.cable_m[lv[1]];
                    let factor = factors[lv[9]];
                    let mut params = param_sets[lv[8]].clone();
                    if let (Some(id), Some(f)) = (cable_id, factor) {
                        let v = (f * cable_m) as f32;
                        check_param(id, v)
                            .map_err(|e| format!("cable_setting_factor {f} × cable_m {cable_m}: {e}"))?;
                        params.push((id, v));
                    }
                    let [speed, from] = m.wind[lv[5]];
                    let case = Case {
                        index: cases.len(),
                        point: p,
                        scenario,
                        controller,
                        payload_kg: payloads[lv[0]],
                        cable_m,
                        sensors: m.sensors[lv[2]].clone(),
                        sensor_delay: m.sensor_delay[lv[3]],
                        dropout: m.dropout[lv[4]],
                        wind_m_s: speed,
                        wind_from_deg: from,
                        gust_m_s: m.gust[lv[6]],
                        seed: m.seeds[lv[7]],
                        params_set: lv[8],
                        params,
                        cable_setting_factor: factor,
                    };
                    check_case(&case)
                        .map_err(|e| format!("case {} ({}): {e}", case.index, case_label(&case)))?;
                    cases.push(case);
                }
            }
        }
        Ok(Plan { grid, scenarios, controllers, points: points.len(), cases })
    }
}

impl Plan {
    /// Append `overrides` (e.g. `sweep --param NAME=VALUE`) to every case's parameters: they
    /// apply after the grid's own set and the cable setting, so the command line wins.
    pub fn add_overrides(&mut self, overrides: &[(ParamId, f32)]) {
        for c in &mut self.cases {
            c.params.extend_from_slice(overrides);
        }
    }
}

/// The checks `run` makes before it starts, so that a bad grid fails at load.
fn check_case(c: &Case) -> Result<(), String> {
    let s = c.spec(None);
    s.plant.validate().map_err(|e| e.to_string())?;
    s.sensors.validate()?;
    if !(c.wind_m_s.is_finite() && c.wind_m_s >= 0.0 && c.wind_from_deg.is_finite()) {
        return Err(format!("wind [{}, {}]: speed must be finite and >= 0", c.wind_m_s, c.wind_from_deg));
    }
    s.wind.validate()
}

fn case_label(c: &Case) -> String {
    format!(
        "{} {} payload {} cable {} {} delay {} dropout {} wind {}@{} gust {} seed {} params {}",
        c.scenario.name(),
        c.controller.name(),
        c.payload_kg.map_or("scenario".into(), |m| m.to_string()),
        c.cable_m,
        c.sensors,
        c.sensor_delay,
        c.dropout,
        c.wind_m_s,
        c.wind_from_deg,
        c.gust_m_s,
        c.seed,
        c.params_text()
    )
}

/// Fly every case on `jobs` worker threads (each takes the next case off a shared counter) and
/// return the summaries in case order.
pub fn run_all(plan: &Plan, jobs: usize, bar: &indicatif::ProgressBar) -> Vec<Result<Summary, String>> {
    let n = plan.cases.len();
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<Result<Summary, String>>>> = Mutex::new(vec![None; n]);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, n.max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(case) = plan.cases.get(i) else { break };
                    let r =
                        run(&case.spec(plan.grid.duration_s)).map(|o| o.summary).map_err(|e| e.to_string());
                    // A poisoned lock means another worker panicked; the scope re-raises that.
                    if let Ok(mut s) = slots.lock()
                        && let Some(slot) = s.get_mut(i)
                    {
                        *slot = Some(r);
                    }
                    bar.inc(1);
                }
            });
        }
    });
    let slots = slots.into_inner().unwrap_or_else(|e| e.into_inner());
    slots.into_iter().map(|r| r.unwrap_or_else(|| Err("not run".into()))).collect()
}

/// One run's result against the limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The case.
    pub case: Case,
    /// Its summary, if it ran.
    pub summary: Option<Summary>,
    /// Why it did not run.
    pub error: Option<String>,
    /// SOGP configurations: total IAE against the base's on the same case \[%\].
    pub iae_vs_base_pct: Option<f64>,
    /// The limits it did not meet.
    pub failures: Vec<Failure>,
}

impl Outcome {
    /// Ran and met every limit.
    pub fn pass(&self) -> bool {
        self.error.is_none() && self.failures.is_empty()
    }
}

/// Check every run against the limits, including the SOGP-vs-base comparison. Pure: the same
/// summaries give the same outcomes.
pub fn evaluate(plan: &Plan, results: &[Result<Summary, String>]) -> Vec<Outcome> {
    let index: HashMap<(usize, ScenarioName, Controller), usize> =
        plan.cases.iter().map(|c| ((c.point, c.scenario, c.controller), c.index)).collect();
    plan.cases
        .iter()
        .zip(results)
        .map(|(case, r)| {
            let lim = plan.grid.limits.for_scenario(case.scenario.name());
            match r {
                Err(e) => Outcome {
                    case: case.clone(),
                    summary: None,
                    error: Some(e.clone()),
                    iae_vs_base_pct: None,
                    failures: vec![Failure { limit: "run".into(), value: f64::NAN, max: f64::NAN }],
                },
                Ok(s) => {
                    let mut failures = check_run(s, case.scenario, &lim);
                    let base = base_of(case.controller)
                        .and_then(|b| index.get(&(case.point, case.scenario, b)))
                        .and_then(|&i| results.get(i))
                        .and_then(|r| r.as_ref().ok());
                    let pct = base.map(|b| iae_vs_base_pct(s, b));
                    if let (Some(p), Some(max)) = (pct, lim.sogp_iae_vs_base_max_pct)
                        && !within(p, max)
                    {
                        failures.push(Failure { limit: "sogp_iae_vs_base_max_pct".into(), value: p, max });
                    }
                    Outcome {
                        case: case.clone(),
                        summary: Some(s.clone()),
                        error: None,
                        iae_vs_base_pct: pct,
                        failures,
                    }
                }
            }
        })
        .collect()
}

/// One case's result as one JSON line, for a sweep run case by case in separate processes
/// (`plumb-sitl sweep --case K`, e.g. as Ray tasks): `{"index": K, "summary": {...}}` or
/// `{"index": K, "error": "..."}`. [`parse_case_result`] reads it back; the summary keeps its
/// wall-clock `realtime_factor` (no row shows it). JSON has no NaN: a non-finite metric is
/// written as `null` and reads back as NaN (an optional metric as missing), as the rows show a
/// diverged run.
pub fn case_result_json(index: usize, r: &Result<Summary, String>) -> String {
    let v = match r {
        Ok(s) => serde_json::json!({ "index": index, "summary": s }),
        Err(e) => serde_json::json!({ "index": index, "error": e }),
    };
    v.to_string()
}

/// A number, `null` (a non-finite value in the writer) as NaN.
fn json_f64(v: &serde_json::Value, key: &str) -> Result<f64, String> {
    match v.get(key) {
        Some(serde_json::Value::Null) => Ok(f64::NAN),
        Some(x) => x.as_f64().ok_or_else(|| format!("{key}: not a number")),
        None => Err(format!("{key}: missing")),
    }
}

fn json_opt_f64(v: &serde_json::Value, key: &str) -> Result<Option<f64>, String> {
    match v.get(key) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(x) => x.as_f64().map(Some).ok_or_else(|| format!("{key}: not a number")),
    }
}

fn json_u64(v: &serde_json::Value, key: &str) -> Result<u64, String> {
    v.get(key).and_then(serde_json::Value::as_u64).ok_or_else(|| format!("{key}: not an integer"))
}

fn json_obj<'a>(v: &'a serde_json::Value, key: &str) -> Result<&'a serde_json::Value, String> {
    v.get(key).filter(|x| x.is_object()).ok_or_else(|| format!("{key}: not an object"))
}

fn axis_from_json(v: &serde_json::Value) -> Result<crate::metrics::AxisMetrics, String> {
    Ok(crate::metrics::AxisMetrics {
        rms_m: json_f64(v, "rms_m")?,
        error_rms_m: json_f64(v, "error_rms_m")?,
        iae_m_s: json_f64(v, "iae_m_s")?,
        overshoot_pct: json_opt_f64(v, "overshoot_pct")?,
        undershoot_pct: json_opt_f64(v, "undershoot_pct")?,
        rise_time_s: json_opt_f64(v, "rise_time_s")?,
        settling_time_s: json_opt_f64(v, "settling_time_s")?,
        arrival_s: json_opt_f64(v, "arrival_s")?,
    })
}

/// The [`Summary`] that `run --json` and [`case_result_json`] print, read back (serde_json
/// with `float_roundtrip`: every finite number is the same f64, bit for bit).
pub fn summary_from_json(v: &serde_json::Value) -> Result<Summary, String> {
    use crate::runner::{Axes, PosError, SogpSummary, Swing};
    let name = |key: &str| v.get(key).and_then(serde_json::Value::as_str).ok_or(format!("{key}: not text"));
    let scenario_name = name("scenario")?;
    let scenario = ScenarioName::ALL
        .iter()
        .find(|s| s.name() == scenario_name)
        .ok_or_else(|| format!("scenario {scenario_name:?}: unknown"))?
        .name();
    let controller_name = name("controller")?;
    let controller = Controller::from_name(controller_name)
        .ok_or_else(|| format!("controller {controller_name:?}: unknown"))?
        .name();
    let axes = json_obj(v, "axes")?;
    let swing = json_obj(v, "swing")?;
    let pos = json_obj(v, "final_pos_error_m")?;
    let sogp = match v.get("sogp") {
        None | Some(serde_json::Value::Null) => None,
        Some(g) => {
            let basis = g
                .get("basis_vectors")
                .and_then(serde_json::Value::as_array)
                .filter(|a| a.len() == 3)
                .ok_or("sogp.basis_vectors: not 3 integers")?;
            let mut basis_vectors = [0u16; 3];
            for (b, x) in basis_vectors.iter_mut().zip(basis) {
                *b = x.as_u64().and_then(|n| u16::try_from(n).ok()).ok_or("sogp.basis_vectors: not u16")?;
            }
            let u32_of = |key: &str| {
                json_u64(g, key).and_then(|n| u32::try_from(n).map_err(|_| format!("sogp.{key}: too large")))
            };
            Some(SogpSummary {
                budget: usize::try_from(json_u64(g, "budget")?).map_err(|_| "sogp.budget: too large")?,
                basis_vectors,
                updates: u32_of("updates")?,
                rejects: u32_of("rejects")?,
                resets: u32_of("resets")?,
            })
        }
    };
    Ok(Summary {
        scenario,
        controller,
        seed: json_u64(v, "seed")?,
        sim_time_s: json_f64(v, "sim_time_s")?,
        realtime_factor: json_f64(v, "realtime_factor")?,
        axes: Axes {
            x: axis_from_json(json_obj(axes, "x")?)?,
            y: axis_from_json(json_obj(axes, "y")?)?,
            z: axis_from_json(json_obj(axes, "z")?)?,
        },
        swing: Swing {
            peak_deg: json_f64(swing, "peak_deg")?,
            residual_deg: json_f64(swing, "residual_deg")?,
            steady_deg: json_f64(swing, "steady_deg")?,
        },
        sogp,
        tilt_max_deg: json_f64(v, "tilt_max_deg")?,
        roll_pitch_max_deg: json_f64(v, "roll_pitch_max_deg")?,
        attitude_pp_last2s_deg: json_f64(v, "attitude_pp_last2s_deg")?,
        final_pos_error_m: PosError {
            horizontal: json_f64(pos, "horizontal")?,
            vertical: json_f64(pos, "vertical")?,
        },
        all_finite: v
            .get("all_finite")
            .and_then(serde_json::Value::as_bool)
            .ok_or("all_finite: not a bool")?,
        slack_steps: json_u64(v, "slack_steps")?,
        final_payload_kg: json_f64(v, "final_payload_kg")?,
    })
}

/// One line of [`case_result_json`], read back.
pub fn parse_case_result(line: &str) -> Result<(usize, Result<Summary, String>), String> {
    let v: serde_json::Value = serde_json::from_str(line).map_err(|e| e.to_string())?;
    let index = usize::try_from(json_u64(&v, "index")?).map_err(|_| "index: too large".to_string())?;
    let r = match (v.get("summary"), v.get("error").and_then(serde_json::Value::as_str)) {
        (Some(s), _) if !s.is_null() => Ok(summary_from_json(s).map_err(|e| format!("case {index}: {e}"))?),
        (_, Some(e)) => Err(e.to_string()),
        _ => return Err(format!("case {index}: neither summary nor error")),
    };
    Ok((index, r))
}

/// The results of every case of `plan`, in case order, from [`case_result_json`] lines (any
/// order; blank lines skipped). A case missing or given twice is an error.
pub fn collect_case_results(plan: &Plan, text: &str) -> Result<Vec<Result<Summary, String>>, String> {
    let mut slots: Vec<Option<Result<Summary, String>>> = vec![None; plan.cases.len()];
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let (i, r) = parse_case_result(line).map_err(|e| format!("line {}: {e}", n + 1))?;
        let slot = slots.get_mut(i).ok_or_else(|| format!("line {}: no case {i} in this grid", n + 1))?;
        if slot.replace(r).is_some() {
            return Err(format!("line {}: case {i} given twice", n + 1));
        }
    }
    slots.into_iter().enumerate().map(|(i, r)| r.ok_or_else(|| format!("no result for case {i}"))).collect()
}

/// Columns of `runs.csv`.
pub const CSV_HEADER: &str = "case,point,scenario,controller,payload_kg,cable_m,sensors,sensor_delay,dropout,\
wind_m_s,wind_from_deg,gust_m_s,seed,params,cable_setting_factor,pass,failures,peak_swing_deg,\
residual_swing_deg,attitude_pp_deg,tilt_max_deg,roll_pitch_max_deg,final_pos_error_h_m,\
final_pos_error_v_m,arrival_x_s,arrival_y_s,arrival_z_s,overshoot_x_pct,overshoot_y_pct,\
overshoot_z_pct,iae_x_m_s,iae_y_m_s,iae_z_m_s,iae_total_m_s,iae_vs_base_pct,all_finite,error";

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// One line of `runs.csv` (no quoting is needed: no field holds a comma or a quote).
pub fn csv_row(o: &Outcome) -> String {
    let c = &o.case;
    let failures: Vec<String> =
        o.failures.iter().map(|f| format!("{}={}>{}", f.limit, f.value, f.max)).collect();
    let mut row = vec![
        c.index.to_string(),
        c.point.to_string(),
        c.scenario.name().into(),
        c.controller.name().into(),
        opt(c.payload_kg),
        c.cable_m.to_string(),
        c.sensors.clone(),
        c.sensor_delay.to_string(),
        c.dropout.to_string(),
        c.wind_m_s.to_string(),
        c.wind_from_deg.to_string(),
        c.gust_m_s.to_string(),
        c.seed.to_string(),
        c.params_text(),
        opt(c.cable_setting_factor),
        o.pass().to_string(),
        failures.join(";"),
    ];
    match &o.summary {
        Some(s) => row.extend([
            s.swing.peak_deg.to_string(),
            s.swing.residual_deg.to_string(),
            s.attitude_pp_last2s_deg.to_string(),
            s.tilt_max_deg.to_string(),
            s.roll_pitch_max_deg.to_string(),
            s.final_pos_error_m.horizontal.to_string(),
            s.final_pos_error_m.vertical.to_string(),
            opt(s.axes.x.arrival_s),
            opt(s.axes.y.arrival_s),
            opt(s.axes.z.arrival_s),
            opt(s.axes.x.overshoot_pct),
            opt(s.axes.y.overshoot_pct),
            opt(s.axes.z.overshoot_pct),
            s.axes.x.iae_m_s.to_string(),
            s.axes.y.iae_m_s.to_string(),
            s.axes.z.iae_m_s.to_string(),
            total_iae(s).to_string(),
            opt(o.iae_vs_base_pct),
            s.all_finite.to_string(),
            String::new(),
        ]),
        None => {
            row.extend(std::iter::repeat_n(String::new(), 19));
            row.push(o.error.clone().unwrap_or_default().replace([',', '\n'], " "));
        }
    }
    row.join(",")
}

/// One line of `runs.jsonl`: the case, the summary (without the wall-clock real-time factor),
/// the SOGP comparison, pass and the failed limits.
pub fn json_line(o: &Outcome) -> String {
    let summary = o.summary.as_ref().and_then(|s| serde_json::to_value(s).ok()).map(|mut v| {
        if let Some(m) = v.as_object_mut() {
            m.remove("realtime_factor");
        }
        v
    });
    let v = serde_json::json!({
        "case": o.case.to_json(),
        "pass": o.pass(),
        "failures": o.failures,
        "iae_vs_base_pct": o.iae_vs_base_pct,
        "summary": summary,
        "error": o.error,
    });
    v.to_string()
}

/// Write `runs.csv` and `runs.jsonl` into `dir`.
pub fn write_outputs(dir: &Path, outcomes: &[Outcome]) -> Result<(), String> {
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    let mut jsonl = String::new();
    for o in outcomes {
        csv.push_str(&csv_row(o));
        csv.push('\n');
        jsonl.push_str(&json_line(o));
        jsonl.push('\n');
    }
    for (name, text) in [("runs.csv", &csv), ("runs.jsonl", &jsonl)] {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    Ok(())
}

fn num(x: f64, digits: usize) -> String {
    if x.is_finite() { format!("{x:.digits$}") } else { format!("{x}") }
}

/// NaN-propagating maximum.
fn worst(xs: impl Iterator<Item = f64>) -> f64 {
    xs.fold(f64::NEG_INFINITY, |a, x| if a.is_nan() || x.is_nan() { f64::NAN } else { a.max(x) })
}

/// The level of one factor in a case, as text.
type LevelOf = fn(&Case) -> String;

/// The text tables: totals, failures per limit, passes per controller and scenario, the worst
/// values per controller, and the SOGP-vs-base comparison.
pub fn summary_table(plan: &Plan, outcomes: &[Outcome]) -> String {
    let mut o = String::new();
    let pass = outcomes.iter().filter(|x| x.pass()).count();
    let _ = writeln!(
        o,
        "sweep: {} runs = {} points × {} scenarios × {} controllers ({:?} design): {} pass, {} fail",
        outcomes.len(),
        plan.points,
        plan.scenarios.len(),
        plan.controllers.len(),
        plan.grid.design.kind,
        pass,
        outcomes.len() - pass
    );

    // Failures per limit.
    let mut by_limit: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    for f in outcomes.iter().flat_map(|x| &x.failures) {
        let key = f.limit.split('(').next().unwrap_or(&f.limit).to_string();
        let e = by_limit.entry(key).or_insert((0, f64::NEG_INFINITY, f.max));
        e.0 += 1;
        e.1 = worst([e.1, f.value].into_iter());
    }
    if !by_limit.is_empty() {
        let _ = writeln!(o, "\n{:<28} {:>7} {:>10} {:>8}", "failed limit", "runs", "worst", "limit");
        for (k, (n, w, max)) in &by_limit {
            let _ = writeln!(o, "{k:<28} {n:>7} {:>10} {:>8}", num(*w, 2), num(*max, 2));
        }
    }

    // Passes per controller × scenario.
    let _ = write!(o, "\n{:<11}", "pass");
    for s in &plan.scenarios {
        let _ = write!(o, " {:>15}", s.name());
    }
    let _ = writeln!(o, " {:>11}", "all");
    for c in &plan.controllers {
        let _ = write!(o, "{:<11}", c.name());
        let cell = |f: &dyn Fn(&Outcome) -> bool| {
            let runs: Vec<&Outcome> = outcomes.iter().filter(|x| x.case.controller == *c && f(x)).collect();
            format!("{}/{}", runs.iter().filter(|x| x.pass()).count(), runs.len())
        };
        for s in &plan.scenarios {
            let _ = write!(o, " {:>15}", cell(&|x: &Outcome| x.case.scenario == *s));
        }
        let _ = writeln!(o, " {:>11}", cell(&|_| true));
    }

    // Worst values per controller.
    let _ = writeln!(
        o,
        "\n{:<11} {:>9} {:>10} {:>8} {:>8} {:>8} {:>8} {:>9}",
        "worst", "peak°", "residual°", "att pp°", "tilt°", "pos h m", "pos v m", "arrival s"
    );
    for c in &plan.controllers {
        let ss: Vec<&Summary> =
            outcomes.iter().filter(|x| x.case.controller == *c).filter_map(|x| x.summary.as_ref()).collect();
        let arrival = |s: &Summary| {
            let w = ScenarioName::ALL.iter().find(|n| n.name() == s.scenario).map(|n| n.windows());
            let axes = [&s.axes.x, &s.axes.y];
            (0..2)
                .filter(|&i| w.is_some_and(|w| w[i].is_some()))
                .map(|i| axes[i].arrival_s.unwrap_or(f64::INFINITY))
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let _ = writeln!(
            o,
            "{:<11} {:>9} {:>10} {:>8} {:>8} {:>8} {:>8} {:>9}",
            c.name(),
            num(worst(ss.iter().map(|s| s.swing.peak_deg)), 1),
            num(worst(ss.iter().map(|s| s.swing.residual_deg)), 2),
            num(worst(ss.iter().map(|s| s.attitude_pp_last2s_deg)), 2),
            num(worst(ss.iter().map(|s| s.tilt_max_deg)), 1),
            num(worst(ss.iter().map(|s| s.final_pos_error_m.horizontal)), 3),
            num(worst(ss.iter().map(|s| s.final_pos_error_m.vertical)), 3),
            num(worst(ss.iter().map(|s| arrival(s))), 2),
        );
    }

    // Passes per level of every factor that varies: where in the ranges the failures are.
    let levels: [(&str, LevelOf); 10] = [
        ("payload_kg", |c| c.payload_kg.map_or("scenario".into(), |m| m.to_string())),
        ("cable_m", |c| c.cable_m.to_string()),
        ("sensors", |c| c.sensors.clone()),
        ("sensor_delay", |c| c.sensor_delay.to_string()),
        ("dropout", |c| c.dropout.to_string()),
        ("wind", |c| format!("{}@{}", c.wind_m_s, c.wind_from_deg)),
        ("gust", |c| c.gust_m_s.to_string()),
        ("seed", |c| c.seed.to_string()),
        ("params", |c| c.params_set.to_string()),
        ("cable_factor", |c| c.cable_setting_factor.map_or("-".into(), |f| f.to_string())),
    ];
    let mut header = false;
    for (name, level) in levels {
        let mut by: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        for x in outcomes {
            let e = by.entry(level(&x.case)).or_default();
            e.0 += usize::from(x.pass());
            e.1 += 1;
        }
        if by.len() < 2 {
            continue;
        }
        if !header {
            let _ = writeln!(
                o,
                "
pass by factor level"
            );
            header = true;
        }
        let cells: Vec<String> = by.iter().map(|(k, (p, n))| format!("{k}: {p}/{n}")).collect();
        let _ = writeln!(o, "{name:<13} {}", cells.join("  "));
    }

    // SOGP against base.
    let limit = plan.grid.limits.sogp_iae_vs_base_max_pct;
    let mut header = false;
    for c in &plan.controllers {
        let Some(b) = base_of(*c) else { continue };
        let mut pct: Vec<f64> =
            outcomes.iter().filter(|x| x.case.controller == *c).filter_map(|x| x.iae_vs_base_pct).collect();
        if pct.is_empty() {
            continue;
        }
        if !header {
            let lim = limit.map_or("none".into(), |l| format!("+{l} %"));
            let _ = writeln!(
                o,
                "\ntotal IAE of each SOGP configuration vs its base on the same case (limit {lim})"
            );
            let _ = writeln!(
                o,
                "{:<10} {:<5} {:>6} {:>9} {:>9} {:>9} {:>11}",
                "config", "vs", "cases", "best %", "median %", "worst %", "over limit"
            );
            header = true;
        }
        let over = limit.map_or(0, |l| pct.iter().filter(|p| !within(**p, l)).count());
        pct.sort_by(f64::total_cmp);
        let median = pct[pct.len() / 2];
        let _ = writeln!(
            o,
            "{:<10} {:<5} {:>6} {:>+9.1} {:>+9.1} {:>+9.1} {:>11}",
            c.name(),
            b.name(),
            pct.len(),
            pct[0],
            median,
            pct[pct.len() - 1],
            over
        );
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::RunSpec;

    const TINY: &str = r#"
duration_s = 3.0
[matrix]
scenarios = ["payload-step-x"]
controllers = ["pid", "pid-sogp"]
cable_m = [0.5, 1.0]
[limits]
residual_swing_deg_max = 1000.0
all_finite = true
"#;

    fn summary() -> Summary {
        run(&RunSpec { duration_s: Some(3.0), ..RunSpec::new(ScenarioName::PayloadStepX, Controller::Pid) })
            .unwrap()
            .summary
    }

    #[test]
    fn each_limit_fails_only_above_its_maximum_and_nan_always_fails() {
        let s = summary();
        let sc = ScenarioName::PayloadStepX;
        assert!(check_run(&s, sc, &LimitSet::default()).is_empty(), "no limit, no failure");
        let at = |v: f64| Some(v);
        let exact = LimitSet {
            residual_swing_deg_max: at(s.swing.residual_deg),
            attitude_pp_deg_max: at(s.attitude_pp_last2s_deg),
            final_pos_error_h_m_max: at(s.final_pos_error_m.horizontal),
            final_pos_error_v_m_max: at(s.final_pos_error_m.vertical),
            tilt_max_deg_max: at(s.tilt_max_deg),
            peak_swing_deg_max: at(s.swing.peak_deg),
            all_finite: Some(true),
            ..LimitSet::default()
        };
        assert!(check_run(&s, sc, &exact).is_empty(), "value == max passes");
        let below = |v: f64| Some(v - 1e-9);
        let tight = LimitSet {
            residual_swing_deg_max: below(s.swing.residual_deg),
            attitude_pp_deg_max: below(s.attitude_pp_last2s_deg),
            final_pos_error_h_m_max: below(s.final_pos_error_m.horizontal),
            final_pos_error_v_m_max: below(s.final_pos_error_m.vertical),
            tilt_max_deg_max: below(s.tilt_max_deg),
            peak_swing_deg_max: below(s.swing.peak_deg),
            ..LimitSet::default()
        };
        let names: Vec<String> = check_run(&s, sc, &tight).into_iter().map(|f| f.limit).collect();
        assert_eq!(
            names,
            [
                "residual_swing_deg_max",
                "attitude_pp_deg_max",
                "final_pos_error_h_m_max",
                "final_pos_error_v_m_max",
                "tilt_max_deg_max",
                "peak_swing_deg_max"
            ]
        );
        // The vertical exemption names the controller.
        let exempt = LimitSet { exempt_vertical: Some(vec!["pid".into()]), ..tight.clone() };
        assert!(!check_run(&s, sc, &exempt).iter().any(|f| f.limit == "final_pos_error_v_m_max"));
        // NaN (a diverged measure) fails, and a non-finite run fails all_finite.
        let mut bad = s.clone();
        bad.swing.residual_deg = f64::NAN;
        bad.all_finite = false;
        let f = check_run(&bad, sc, &LimitSet { all_finite: Some(true), ..exact.clone() });
        assert_eq!(
            f.iter().map(|f| f.limit.as_str()).collect::<Vec<_>>(),
            ["residual_swing_deg_max", "all_finite"]
        );
    }

    #[test]
    fn arrival_limits_apply_to_the_commanded_axes_and_never_arriving_fails() {
        let mut s = summary();
        let lim = LimitSet { arrival_s_max: Some(4.0), arrival_z_s_max: Some(4.0), ..LimitSet::default() };
        s.axes.x.arrival_s = Some(3.9);
        s.axes.y.arrival_s = None; // not commanded in payload-step-x: not checked
        assert!(check_run(&s, ScenarioName::PayloadStepX, &lim).is_empty());
        s.axes.x.arrival_s = None;
        let f = check_run(&s, ScenarioName::PayloadStepX, &lim);
        assert_eq!(f, [Failure { limit: "arrival_s_max(x)".into(), value: f64::INFINITY, max: 4.0 }]);
        // Spraying commands all three axes; z has its own limit.
        s.axes.x.arrival_s = Some(1.0);
        s.axes.y.arrival_s = Some(5.0);
        s.axes.z.arrival_s = Some(4.5);
        let f: Vec<String> =
            check_run(&s, ScenarioName::Spraying, &lim).into_iter().map(|f| f.limit).collect();
        assert_eq!(f, ["arrival_s_max(y)", "arrival_z_s_max(z)"]);
    }

    #[test]
    fn scenario_overrides_replace_only_the_limits_they_name() {
        let grid: Grid = toml::from_str(
            r#"
[matrix]
scenarios = ["spraying", "payload-step-x"]
controllers = ["ibs"]
[limits]
arrival_s_max = 4.0
residual_swing_deg_max = 1.0
exempt_vertical = ["ibs"]
[limits.scenario.spraying]
arrival_s_max = 6.0
"#,
        )
        .unwrap();
        let sp = grid.limits.for_scenario("spraying");
        assert_eq!((sp.arrival_s_max, sp.residual_swing_deg_max), (Some(6.0), Some(1.0)));
        assert_eq!(sp.exempt_vertical, Some(vec!["ibs".to_string()]));
        assert_eq!(grid.limits.for_scenario("payload-step-x").arrival_s_max, Some(4.0));
    }

    #[test]
    fn sogp_comparison_is_relative_total_iae_against_the_base() {
        let base = summary();
        let mut sogp = base.clone();
        sogp.axes.z.iae_m_s += 0.03 * total_iae(&base);
        assert!((iae_vs_base_pct(&sogp, &base) - 3.0).abs() < 1e-9);
        sogp.axes.x.iae_m_s = f64::NAN;
        assert!(iae_vs_base_pct(&sogp, &base).is_nan());
        assert_eq!(base_of(Controller::IbksSogp), Some(Controller::Ibks));
        assert_eq!(base_of(Controller::PidSogp), Some(Controller::Pid));
        assert_eq!(base_of(Controller::Ibs), None);
    }

    #[test]
    fn bad_grids_are_refused_at_load_naming_the_entry() {
        let bad = |patch: &str, needle: &str| {
            let text = format!("{patch}\n{TINY}");
            let e = Plan::from_toml(&text).err().unwrap_or_else(|| panic!("{patch:?} loaded"));
            assert!(e.contains(needle), "{patch:?}: {e:?} lacks {needle:?}");
        };
        bad("cable_param = \"PLB_NO_SUCH\"", "PLB_NO_SUCH");
        bad("typo = 1", "typo");
        let with = |k: &str, v: &str| TINY.replace("[limits]", &format!("{k} = {v}\n[limits]"));
        let e = |text: String| Plan::from_toml(&text).unwrap_err();
        assert!(e(with("cable_setting_factor", "[1.0]")).contains("cable_param"));
        assert!(e(with("params", "[{ PLB_GP_KXY = 5.0 }]")).contains("PLB_GP_KXY"));
        assert!(e(with("params", "[{ PLB_BOGUS = 1.0 }]")).contains("PLB_BOGUS"));
        assert!(e(with("params", "[{ PLB_CTRL = 1.0 }]")).contains("PLB_CTRL"));
        assert!(e(with("sensors", "[\"perfect\"]")).contains("perfect"));
        assert!(e(with("dropout", "[1.5]")).contains("dropout_prob"));
        assert!(e(with("payload_kg", "[-1]")).contains("payload_kg"));
        assert!(e(with("gust", "[]")).contains("gust"));
        assert!(e(TINY.replace("pid-sogp", "lqr")).contains("lqr"));
        assert!(e(TINY.replace("payload-step-x", "nope")).contains("nope"));
        assert!(
            e(TINY.replace("all_finite = true", "[limits.scenario.spraying]\narrival_s_max = 1.0"))
                .contains("spraying")
        );
    }

    #[test]
    fn latin_design_balances_every_factor_and_full_design_enumerates_the_product() {
        let levels = [5, 5, 2, 2, 2, 2, 2, 1, 1, 3];
        let design = Design { kind: DesignKind::Latin, samples: Some(60), seed: 4 };
        let pts = design_points(&levels, &design).unwrap();
        assert_eq!(pts.len(), 60);
        for (f, &k) in levels.iter().enumerate() {
            for level in 0..k {
                assert_eq!(pts.iter().filter(|p| p[f] == level).count(), 60 / k, "factor {f} level {level}");
            }
        }
        assert_eq!(pts, design_points(&levels, &design).unwrap(), "seeded: repeatable");
        let full = design_points(&[2, 3, 1, 1, 1, 1, 1, 1, 1, 1], &Design::default()).unwrap();
        assert_eq!(full.len(), 6);
        assert_eq!(full[1][1], 1, "the last factor varies fastest");
        assert_eq!(full[3][0], 1);
    }

    #[test]
    fn case_results_read_back_bit_for_bit_and_give_the_local_rows() {
        let plan = Plan::from_toml(TINY).unwrap();
        let hidden = indicatif::ProgressBar::hidden();
        let local = run_all(&plan, 2, &hidden);
        // Lines in any order, as tasks finish.
        let text: String =
            local.iter().enumerate().rev().map(|(i, r)| case_result_json(i, r) + "\n").collect();
        let back = collect_case_results(&plan, &text).unwrap();
        assert_eq!(back, local, "every field, every bit (PartialEq on f64)");
        let lines = |o: &[Outcome]| o.iter().map(|x| (csv_row(x), json_line(x))).collect::<Vec<_>>();
        assert_eq!(lines(&evaluate(&plan, &back)), lines(&evaluate(&plan, &local)));
        // A non-finite metric travels as null and comes back NaN; an error as an error.
        let mut s = local[0].clone().unwrap();
        s.swing.residual_deg = f64::NAN;
        s.axes.x.iae_m_s = f64::INFINITY;
        let (_, r) = parse_case_result(&case_result_json(0, &Ok(s))).unwrap();
        let r = r.unwrap();
        assert!(r.swing.residual_deg.is_nan() && r.axes.x.iae_m_s.is_nan());
        let (i, r) = parse_case_result(&case_result_json(3, &Err("diverged".into()))).unwrap();
        assert_eq!((i, r), (3, Err("diverged".to_string())));
        // Missing, duplicate and foreign cases are refused.
        let first = case_result_json(0, &local[0]);
        assert!(collect_case_results(&plan, &first).unwrap_err().contains("no result for case 1"));
        let twice = format!("{text}{first}\n");
        assert!(collect_case_results(&plan, &twice).unwrap_err().contains("twice"));
        let foreign = format!("{text}{}\n", case_result_json(9, &local[0]));
        assert!(collect_case_results(&plan, &foreign).unwrap_err().contains("no case 9"));
    }

    #[test]
    fn overrides_apply_to_every_case_after_the_grid_s_own() {
        let mut plan =
            Plan::from_toml(&TINY.replace("[limits]", "params = [{ PLB_GP_KXY = 0.5 }]\n[limits]")).unwrap();
        let (id, v) = param_override("PLB_GP_KXY", "0.25").unwrap();
        plan.add_overrides(&[(id, v)]);
        for c in &plan.cases {
            assert_eq!(c.params, [(id, 0.5), (id, 0.25)]);
            assert_eq!(c.params_text(), "PLB_GP_KXY=0.5;PLB_GP_KXY=0.25");
        }
    }

    #[test]
    fn tiny_sweep_gives_the_same_outcomes_on_one_and_two_workers() {
        let plan = Plan::from_toml(TINY).unwrap();
        assert_eq!((plan.points, plan.cases.len()), (2, 4));
        let hidden = indicatif::ProgressBar::hidden();
        let one = evaluate(&plan, &run_all(&plan, 1, &hidden));
        let two = evaluate(&plan, &run_all(&plan, 2, &hidden));
        let lines = |o: &[Outcome]| o.iter().map(|x| (csv_row(x), json_line(x))).collect::<Vec<_>>();
        assert_eq!(lines(&one), lines(&two));
        assert!(
            one.iter().all(Outcome::pass),
            "loose limits: {:?}",
            one.iter().map(|o| &o.failures).collect::<Vec<_>>()
        );
        assert_eq!(one[1].case.controller, Controller::PidSogp);
        assert!(one[1].iae_vs_base_pct.is_some() && one[0].iae_vs_base_pct.is_none());
        let table = summary_table(&plan, &one);
        assert!(table.contains("4 pass, 0 fail"), "{table}");
    }
}
