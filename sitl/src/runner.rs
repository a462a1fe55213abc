//! The lockstep runner: the plant integrated with RK4 at 1 kHz, the flight core stepped every
//! 10 ms of simulated time, motor commands held in between (zero-order hold).
//!
//! The runner drives the core only through what a board would: navigation samples in, motor
//! commands out, and the setpoint input that offboard control uses. Nothing reads a wall clock
//! except the measurement of the real-time factor, which never feeds back into the simulation,
//! so the same configuration and seed give a bit-identical log at any speed.

use std::time::Instant as WallClock;

use plumb_firmware::params::ParamId;
use plumb_firmware::pos_ibks::PosRef;
use plumb_firmware::tick::{BoardLoop, Stack};
use plumb_firmware::timing::{LOOP_RATE_HZ, PERIOD_US};
use plumb_firmware::{Controller, FlightCore, Inputs, Outputs, Params, Setpoint};
use plumb_hal::{Instant, Readings};

use crate::board::SimBoard;
use crate::log::Row;
use crate::metrics::{
    ARRIVAL_POS_TOL_M, ARRIVAL_SWING_MAX_RAD, AxisMetrics, AxisTrace, RESIDUAL_WINDOW_S, StepWindow,
    arrival_time, axis_metrics, tail_peak_to_peak, tail_swing,
};
use crate::plant::{Plant, PlantParams};
use crate::scenario::{Prefilter, SPRAY_PREFILTER_WN, SPRAY_RESIDUAL_KG, ScenarioName};
use crate::sensors::{SensorConfig, Sensors};
use crate::udp::UdpLink;
use crate::wind::{Wind, WindConfig};

/// Plant integration steps per control period: 10 → RK4 at 1 kHz (sheet §0: 1–2 ms).
pub const PLANT_SUBSTEPS: u32 = 10;
/// The control period in f64 seconds, exact (`DT_S` is its f32 rounding).
pub const PERIOD_S: f64 = PERIOD_US as f64 / 1e6;
/// The SOGP budget flown by the simulator (the flight core's default).
pub const GP_BUDGET: usize = plumb_firmware::flight::DEFAULT_GP_BUDGET;

/// Everything that defines a run.
#[derive(Debug, Clone)]
pub struct RunSpec {
    /// Which experiment.
    pub scenario: ScenarioName,
    /// Which of the six configurations.
    pub controller: Controller,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Sensor imperfections (ideal by default).
    pub sensors: SensorConfig,
    /// The vehicle; its payload is the scenario's unless overridden.
    pub plant: PlantParams,
    /// Parameter overrides for the core, applied after `PLB_CTRL`.
    pub params: Vec<(ParamId, f32)>,
    /// Stop after this much simulated time instead of the scenario's length \[s\].
    pub duration_s: Option<f64>,
    /// Steady wind and gusts (still air by default); wind brings drag, see [`crate::wind`].
    pub wind: WindConfig,
}

impl RunSpec {
    /// The scenario with the paper's vehicle, ideal sensors and seed 0.
    pub fn new(scenario: ScenarioName, controller: Controller) -> Self {
        let plant = PlantParams {
            payload_kg: scenario.payload_kg(),
            payload_min_kg: SPRAY_RESIDUAL_KG.min(scenario.payload_kg()),
            ..PlantParams::default()
        };
        Self {
            scenario,
            controller,
            seed: 0,
            sensors: SensorConfig::default(),
            plant,
            params: Vec::new(),
            duration_s: None,
            wind: WindConfig::default(),
        }
    }

    /// Fly `kg` of payload instead of the scenario's (0: none); the spraying floor follows it.
    pub fn set_payload_kg(&mut self, kg: f64) {
        self.plant.payload_kg = kg;
        self.plant.payload_min_kg = self.plant.payload_min_kg.min(kg.max(0.0));
    }
}

/// Why a run could not start.
#[derive(Debug, Clone, PartialEq)]
pub enum RunError {
    /// A plant figure is invalid.
    Plant(String),
    /// A sensor figure is invalid.
    Sensors(String),
    /// A wind figure is invalid.
    Wind(String),
    /// A core parameter was refused.
    Param(String),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Plant(m) | RunError::Sensors(m) | RunError::Wind(m) | RunError::Param(m) => {
                f.write_str(m)
            }
        }
    }
}

impl std::error::Error for RunError {}

/// Metrics of the three axes (x North, y East, z as altitude h = −z, as in the paper's tables).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Axes {
    /// North.
    pub x: AxisMetrics,
    /// East.
    pub y: AxisMetrics,
    /// Altitude.
    pub z: AxisMetrics,
}

/// Payload swing α (the cable's angle from the vertical) over the run.
///
/// In JSON, `max_deg` and `final_deg` are kept as aliases of `peak_deg` and `residual_deg`:
/// `final_deg` used to be the last sample, which reads near 0 whenever a planar swing passes
/// the vertical, and now means the residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Swing {
    /// Largest α over the whole run \[deg\].
    pub peak_deg: f64,
    /// Residual swing: the largest angle between the cable and its mean direction over the
    /// last [`RESIDUAL_WINDOW_S`] of the run \[deg\] (in still air, the largest α there).
    pub residual_deg: f64,
    /// The mean direction's angle from the vertical over that window \[deg\]: a steady
    /// deflection (wind drag on the payload), not swing.
    pub steady_deg: f64,
}

impl serde::Serialize for Swing {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct as _;
        let mut m = s.serialize_struct("Swing", 5)?;
        m.serialize_field("peak_deg", &self.peak_deg)?;
        m.serialize_field("residual_deg", &self.residual_deg)?;
        m.serialize_field("steady_deg", &self.steady_deg)?;
        m.serialize_field("max_deg", &self.peak_deg)?;
        m.serialize_field("final_deg", &self.residual_deg)?;
        m.end()
    }
}

/// Position error against the raw waypoint at the end of the run \[m\].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PosError {
    /// Horizontal distance (North, East).
    pub horizontal: f64,
    /// Vertical distance.
    pub vertical: f64,
}

/// The SOGP at the end of the run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SogpSummary {
    /// Budget per axis.
    pub budget: usize,
    /// Basis vectors in use per axis (x, y, z).
    pub basis_vectors: [u16; 3],
    /// Accepted training updates, all axes.
    pub updates: u32,
    /// Refused training samples, all axes.
    pub rejects: u32,
    /// Numerical resets, all axes.
    pub resets: u32,
}

/// The result of one run, as `run --json` prints it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: &'static str,
    /// Controller name.
    pub controller: &'static str,
    /// Seed.
    pub seed: u64,
    /// Simulated time \[s\].
    pub sim_time_s: f64,
    /// Simulated seconds per wall second (measurement only).
    pub realtime_factor: f64,
    /// Per-axis metrics.
    pub axes: Axes,
    /// Payload swing.
    pub swing: Swing,
    /// SOGP state, for the SOGP configurations.
    pub sogp: Option<SogpSummary>,
    /// Largest tilt of the body from level \[deg\].
    pub tilt_max_deg: f64,
    /// Largest |roll| and |pitch| \[deg\] (the paper's per-axis limit is 30°).
    pub roll_pitch_max_deg: f64,
    /// Attitude oscillation: peak-to-peak roll and pitch over the last [`RESIDUAL_WINDOW_S`],
    /// the larger of the two \[deg\].
    pub attitude_pp_last2s_deg: f64,
    /// Position error against the raw waypoint at the last sample \[m\].
    pub final_pos_error_m: PosError,
    /// Every logged value was finite.
    pub all_finite: bool,
    /// Plant steps with a slack cable (tension < 0).
    pub slack_steps: u64,
    /// Payload mass at the end \[kg\].
    pub final_payload_kg: f64,
}

/// A run's log and summary.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// One row per control step.
    pub rows: Vec<Row>,
    /// Metrics.
    pub summary: Summary,
}

/// An f32 vector as f64 components.
pub fn v3(v: &nalgebra::Vector3<f32>) -> [f64; 3] {
    [v.x as f64, v.y as f64, v.z as f64]
}

/// The flight core alone, as the headless runs fly it: the runner sets the setpoint (the
/// offboard path), and there are no links.
struct Headless {
    core: Box<FlightCore<GP_BUDGET>>,
    now: Instant,
}

impl Stack for Headless {
    fn begin(&mut self, now: Instant) {
        self.now = now;
    }

    fn step(&mut self, readings: &Readings) -> Outputs {
        self.core.step(&Inputs { nav: readings.nav }, self.now)
    }
}

/// Run one experiment headless, as fast as the machine allows.
pub fn run(spec: &RunSpec) -> Result<RunOutput, RunError> {
    spec.plant.validate().map_err(|e| RunError::Plant(e.to_string()))?;
    spec.sensors.validate().map_err(RunError::Sensors)?;
    spec.wind.validate().map_err(RunError::Wind)?;
    let mut plant_params = spec.plant;
    spec.wind.apply_drag(&mut plant_params);
    let mut params = Params::new();
    params
        .set(ParamId::PLB_CTRL, spec.controller.param_value())
        .map_err(|e| RunError::Param(format!("PLB_CTRL: {e:?}")))?;
    for (id, v) in &spec.params {
        params.set(*id, *v).map_err(|e| RunError::Param(format!("{} = {v}: {e:?}", id.info().name)))?;
    }
    // The vehicle starts at its no-payload trim: the controllers do not know the payload.
    let initial = Plant::hover_state(&plant_params, false);
    let plant = Plant::new(plant_params, initial).map_err(|e| RunError::Plant(e.to_string()))?;
    let mut stack = Headless { core: Box::new(FlightCore::new(params)), now: Instant::default() };
    stack.core.arm_in_hover();
    let mut board_loop = BoardLoop::<0>::default();
    let mut no_links: [UdpLink; 0] = [];
    let mut board = SimBoard::new(plant, Sensors::new(spec.sensors, spec.seed));
    let mut wind = Wind::new(spec.wind, spec.seed);

    let sc = spec.scenario;
    let duration_s = spec.duration_s.unwrap_or(sc.duration_s()).clamp(0.0, sc.duration_s());
    let steps = (duration_s * LOOP_RATE_HZ as f64).round() as u64;
    let h = PERIOD_S / PLANT_SUBSTEPS as f64;
    let w0 = sc.waypoint_ned_m(0.0);
    let mut pre = [Prefilter::new(SPRAY_PREFILTER_WN, w0[0]), Prefilter::new(SPRAY_PREFILTER_WN, w0[1])];
    let mut rows = Vec::with_capacity(steps as usize);
    let mut gp_last = None;
    let wall = WallClock::now();
    for k in 0..steps {
        let now = Instant::from_micros(k * PERIOD_US);
        let t = now.as_secs_f64();
        // Setpoint: the raw waypoint, through the prefilter on X/Y where the scenario smooths.
        let wp = sc.waypoint_ned_m(t);
        let mut sp = PosRef {
            pos_ned_m: nalgebra::Vector3::new(wp[0] as f32, wp[1] as f32, wp[2] as f32),
            ..Default::default()
        };
        if sc.smoothed() {
            for (axis, f) in pre.iter_mut().enumerate() {
                let (x, v, a) = f.step(wp[axis], PERIOD_S);
                sp.pos_ned_m[axis] = x as f32;
                sp.vel_ned_m_s[axis] = v as f32;
                sp.acc_ned_m_s2[axis] = a as f32;
            }
        }
        // A finite setpoint is never refused; a refusal would keep the previous one.
        let _ = stack.core.set_setpoint(Setpoint { pos: sp, yaw_rad: 0.0 });
        board.set_time(now);
        board.inputs.wind_ned_m_s = wind.next(PERIOD_S);
        let out = board_loop.tick(&mut board, &mut no_links, &mut stack, now);
        if spec.controller.sogp() {
            gp_last = Some(out.telemetry.gp);
        }
        rows.push(log_row(t, &board, wp, v3(&sp.pos_ned_m), &out));
        board.inputs.flow_kg_s = sc.flow_kg_s(t);
        board.advance(PLANT_SUBSTEPS, h);
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let sim_time_s = Instant::from_micros(steps * PERIOD_US).as_secs_f64();
    let summary = summarise(spec, &rows, sim_time_s, wall_s, gp_last, &board.plant);
    Ok(RunOutput { rows, summary })
}

/// The log row of one control step: the plant's state at `t` and what the core commanded.
pub fn log_row(
    t_s: f64,
    board: &SimBoard,
    cmd_ned_m: [f64; 3],
    setpoint_ned_m: [f64; 3],
    out: &Outputs,
) -> Row {
    let plant = &board.plant;
    let s = &plant.state;
    let tel = &out.telemetry;
    let euler = s.q_frd_to_ned.euler_angles();
    let (alpha, beta) = plant.swing_angles();
    Row {
        t_s,
        pos_ned_m: s.pos_ned_m.into(),
        vel_ned_m_s: s.vel_ned_m_s.into(),
        euler_rad: [euler.0, euler.1, euler.2],
        omega_frd_rad_s: s.omega_frd_rad_s.into(),
        cmd_ned_m,
        // What the position law tracked: the setpoint after the core's swing shaper.
        setpoint_ned_m: if tel.armed { v3(&tel.ref_pos_ned_m) } else { setpoint_ned_m },
        thrust_cmd_n: tel.thrust_cmd_n as f64,
        euler_cmd_rad: v3(&tel.att.euler_cmd_rad),
        motor_cmd: out.motors.speed.map(f64::from),
        rotor_rad_s: s.rotor_omega_rad_s,
        alpha_rad: alpha,
        beta_rad: beta,
        payload_kg: if s.payload_attached { s.payload_kg } else { 0.0 },
        tension_n: plant.cable_tension_n(&board.inputs),
        gp_corr_m_s2: v3(&tel.gp_correction_m_s2),
        gp_eff: v3(&tel.gp_effectiveness),
        gp_basis: tel.gp.basis,
        swing_q: [tel.swing.q.x as f64, tel.swing.q.y as f64],
        swing_q_ref: [tel.swing.q_ref.x as f64, tel.swing.q_ref.y as f64],
        swing_acc_m_s2: [tel.swing_acc_m_s2.x as f64, tel.swing_acc_m_s2.y as f64],
        swing_cable_m: tel.swing_cable_m as f64,
    }
}

fn summarise(
    spec: &RunSpec,
    rows: &[Row],
    sim_time_s: f64,
    wall_s: f64,
    gp: Option<plumb_firmware::gp_obs::GpStats>,
    plant: &Plant,
) -> Summary {
    let t: Vec<f64> = rows.iter().map(|r| r.t_s).collect();
    let alpha: Vec<f64> = rows.iter().map(|r| r.alpha_rad).collect();
    let beta: Vec<f64> = rows.iter().map(|r| r.beta_rad).collect();
    let (residual, steady) = tail_swing(&t, &alpha, &beta, RESIDUAL_WINDOW_S).unwrap_or((0.0, 0.0));
    let windows = spec.scenario.windows();
    let axis = |i: usize| {
        // Altitude is up: the paper's Z values are positive.
        let sign = if i == 2 { -1.0 } else { 1.0 };
        let y: Vec<f64> = rows.iter().map(|r| sign * r.pos_ned_m[i]).collect();
        let c: Vec<f64> = rows.iter().map(|r| sign * r.cmd_ned_m[i]).collect();
        let trace = AxisTrace { t_s: &t, y: &y, r: &c };
        // A non-finite signal has no metrics: report NaN (JSON null) and let all_finite say why.
        let mut m = axis_metrics(&trace, windows[i].as_ref()).unwrap_or(AxisMetrics {
            rms_m: f64::NAN,
            error_rms_m: f64::NAN,
            iae_m_s: f64::NAN,
            overshoot_pct: None,
            undershoot_pct: None,
            rise_time_s: None,
            settling_time_s: None,
            arrival_s: None,
        });
        // The hold of a waypoint ends with the step's window or at the next change of the raw
        // waypoint on any axis, whichever is first: spraying's X hold at 5 m ends when the lane
        // change starts at 24 s, and that manoeuvre's swing belongs to Y's arrival.
        m.arrival_s = windows[i].as_ref().and_then(|w| {
            let k_on = t.partition_point(|&tk| tk < w.t_on_s - 0.5 * PERIOD_S);
            let cmd_on = rows.get(k_on)?.cmd_ned_m;
            let next = rows[k_on..].iter().find(|r| r.cmd_ned_m != cmd_on).map_or(f64::INFINITY, |r| r.t_s);
            let hold = StepWindow { t_off_s: w.t_off_s.min(next), ..*w };
            arrival_time(&t, &y, &alpha, &hold, ARRIVAL_POS_TOL_M, ARRIVAL_SWING_MAX_RAD)
        });
        m
    };
    let all_finite = rows.iter().all(|r| r.values().iter().all(|v| v.is_finite()));
    let deg = |r: f64| r.to_degrees();
    let tilt_max = rows
        .iter()
        .map(|r| (r.euler_rad[0].cos() * r.euler_rad[1].cos()).clamp(-1.0, 1.0).acos())
        .fold(0.0, f64::max);
    let rp_max = rows.iter().map(|r| r.euler_rad[0].abs().max(r.euler_rad[1].abs())).fold(0.0, f64::max);
    let tail_pp = |i: usize| {
        let xs: Vec<f64> = rows.iter().map(|r| r.euler_rad[i]).collect();
        tail_peak_to_peak(&t, &xs, RESIDUAL_WINDOW_S).unwrap_or(0.0)
    };
    // NaN-propagating max: a diverged attitude must not read as a calm one.
    let (pp_roll, pp_pitch) = (tail_pp(0), tail_pp(1));
    let attitude_pp = if pp_roll.is_nan() || pp_pitch.is_nan() { f64::NAN } else { pp_roll.max(pp_pitch) };
    let final_pos_error_m = match rows.last() {
        Some(r) => {
            let d = |i: usize| r.pos_ned_m[i] - r.cmd_ned_m[i];
            PosError { horizontal: d(0).hypot(d(1)), vertical: d(2).abs() }
        }
        None => PosError { horizontal: 0.0, vertical: 0.0 },
    };
    let peak =
        if alpha.iter().any(|a| a.is_nan()) { f64::NAN } else { alpha.iter().copied().fold(0.0, f64::max) };
    Summary {
        scenario: spec.scenario.name(),
        controller: spec.controller.name(),
        seed: spec.seed,
        sim_time_s,
        realtime_factor: if wall_s > 0.0 { sim_time_s / wall_s } else { f64::INFINITY },
        axes: Axes { x: axis(0), y: axis(1), z: axis(2) },
        swing: Swing { peak_deg: deg(peak), residual_deg: deg(residual), steady_deg: deg(steady) },
        sogp: gp.map(|g| SogpSummary {
            budget: GP_BUDGET,
            basis_vectors: g.basis,
            updates: g.updates,
            rejects: g.rejects,
            resets: g.resets,
        }),
        tilt_max_deg: deg(tilt_max),
        roll_pitch_max_deg: deg(rp_max),
        attitude_pp_last2s_deg: deg(attitude_pp),
        final_pos_error_m,
        all_finite,
        slack_steps: plant.slack_steps,
        final_payload_kg: if plant.state.payload_attached { plant.state.payload_kg } else { 0.0 },
    }
}
