//! The 100 Hz step: sensors in, motor commands out, time passed in.
//!
//! [`FlightCore::step`] composes the pure laws in the order of sheet §2.0:
//!
//! 1. read the navigation sample; derive `a₀ = R f_B + g e3` and `ω̇₀` (backward difference of
//!    the gyro over the last period);
//! 2. propagate the motor model with the commands sent ([`crate::actuator`]) to get the achieved
//!    thrust `T̂₀`, torque `τ̂₀` and specific thrust `a_T,0 = −(T̂₀/m̂) R e3`;
//! 3. the position law (PID | IBS | IBKS) with the SOGP observer when configured gives `f_d`;
//! 4. [`crate::thrust_att`] turns `f_d` into thrust and an attitude command;
//! 5. the attitude IBKS gives the torque; the mixer gives the four motor commands.
//!
//! Synchronisation (sheet §2.0): `ω̇₀ = (ω_k − ω_{k−1})/dt` is the mean angular acceleration
//! over the last period, so it is paired with the mean achieved torque over the same period,
//! `½(τ̂_{k−1} + τ̂_k)`, and with the body rate at the middle of the period. `a₀` and `a_T,0` are
//! both taken at sample k.
//!
//! Nothing here reads a clock: `now` is an argument, and `dt` is [`DT_S`]. The same inputs give
//! bit-identical outputs. Bad input never panics: a non-finite or stale sample is refused and
//! counted, and the previous motor commands are held for that step.

use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use plumb_hal::{Instant, MotorCommands, NavSample};

use crate::actuator::MotorModel;
use crate::att_ibks::{AttEstimate, AttOutput, AttitudeIbks};
use crate::gains::{Controller, Gains, NavPrediction, PositionLaw};
use crate::gp_obs::{GP_INPUTS, GpConfig, GpFeatures, GpObserver, GpStats, GpTarget};
use crate::ibs::ibs_accel;
use crate::math::{GRAVITY_M_S2, clamp, e3, euler_zyx, finite3};
use crate::mixer::{Wrench, mix};
use crate::params::{ParamError, ParamId, Params};
use crate::pid::{HoverThrustEstimate, Pid};
use crate::pos_ibks::{PosEstimate, PosRef, PositionIbks};
use crate::swing::{
    CableEstimator, DragCorrection, RefShaper, RefXy, ShaperKind, SwingEstimate, SwingGains, SwingObserver,
    damping, effective_gravity, reference_offset,
};
use crate::thrust_att::thrust_attitude;
use crate::timing::{DT_S, PERIOD_US};

/// Default SOGP budget per axis. N = 50: three f32 GPs of about 12.3 KB each (two Cholesky
/// factors in one 50 × 50 array) and one O(N²) work quantum per step; see [`crate::sogp`] and
/// [`crate::gp_obs`].
pub const DEFAULT_GP_BUDGET: usize = 50;

/// Longest interval between accepted samples over which the increments (ω̇₀, and the GP's
/// Δa₀/Δa_T,0) are still differenced \[µs\]; after a longer gap they restart.
const MAX_GAP_US: u64 = 5 * PERIOD_US;

/// A sample older than this is stale and refused \[µs\] (three periods).
pub const NAV_TIMEOUT_US: u64 = 3 * PERIOD_US;

/// Achieved wrenches kept for synchronising with a delayed sample: every age a fresh sample
/// can have (0 to `NAV_TIMEOUT_US`, in periods), and one older, the time of validity of the
/// sample a lost one's prediction starts from (a clamped age there gave the prediction the
/// wrench of one period later: a made-up residual that set light payloads swinging).
const WRENCH_HISTORY: usize = (NAV_TIMEOUT_US / PERIOD_US) as usize + 2;

/// Train the GP only with at least this fraction of hover thrust (airborne, not idling on the ground).
const GP_TRAIN_MIN_THRUST_FRACTION: f32 = 0.5;

/// What the core receives each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// The navigation/IMU sample.
    pub nav: NavSample,
}

/// The position setpoint (the offboard/guided path; missions feed it too).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    /// Position and its feed-forward derivatives \[NED\].
    pub pos: PosRef,
    /// Yaw \[rad\].
    pub yaw_rad: f32,
}

/// A refused setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointError {
    /// A component was NaN or infinite.
    NotFinite,
}

/// Signals of one step, for logs and telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Configuration that flew this step.
    pub controller: Controller,
    /// Armed.
    pub armed: bool,
    /// The sample was refused (non-finite or stale) and the previous commands held.
    pub nav_refused: bool,
    /// Specific-thrust command f_d \[m/s², NED\] (after the GP).
    pub spec_thrust_cmd_ned_m_s2: Vector3<f32>,
    /// Total thrust command \[N\].
    pub thrust_cmd_n: f32,
    /// Raw attitude command \[φ, θ, ψ\] \[rad\].
    pub euler_cmd_raw_rad: Vector3<f32>,
    /// Attitude loop signals.
    pub att: AttOutput,
    /// Achieved thrust estimate T̂₀ \[N\].
    pub thrust_0_n: f32,
    /// Measured acceleration a₀ \[m/s², NED\].
    pub acc_ned_m_s2: Vector3<f32>,
    /// GP residual correction subtracted from f_d \[m/s², NED\] (zero if off).
    pub gp_correction_m_s2: Vector3<f32>,
    /// GP effectiveness Ĝ per axis (ones if off).
    pub gp_effectiveness: Vector3<f32>,
    /// GP counters.
    pub gp: GpStats,
    /// The tilt limit cut the attitude command.
    pub tilt_limited: bool,
    /// The thrust limits cut the thrust command.
    pub thrust_limited: bool,
    /// The mixer gave up thrust, roll/pitch or yaw.
    pub mixer_saturated: bool,
    /// The reference the position law tracked (the setpoint after the swing shaper) \[m, NED\].
    pub ref_pos_ned_m: Vector3<f32>,
    /// The swing observer's estimate.
    pub swing: SwingEstimate,
    /// Swing-damping acceleration added to f_d \[m/s², North, East\].
    pub swing_acc_m_s2: Vector2<f32>,
    /// The cable length the swing part flies with \[m\]: `PLB_SW_L`, or its blend with the
    /// online estimate (`PLB_SW_L_EST`).
    pub swing_cable_m: f32,
}

/// What the core returns each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs {
    /// Motor commands to apply until the next step.
    pub motors: MotorCommands,
    /// Signals of this step.
    pub telemetry: Telemetry,
}

/// Counters of refused input, for telemetry and STATUSTEXT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreStats {
    /// Steps run.
    pub steps: u64,
    /// Navigation samples refused because a value was not finite.
    pub nav_non_finite: u32,
    /// Navigation samples refused because they were stale or from the future.
    pub nav_stale: u32,
    /// Navigation samples that repeated the previous one (same time of validity, a sensor
    /// dropout); each was replaced by a prediction (see [`MAX_PREDICTED`]) or, past that, refused.
    pub nav_repeated: u32,
    /// Periods flown on a predicted sample (a repeated one carried forward by the model).
    pub nav_predicted: u32,
    /// Setpoints refused.
    pub setpoint_refused: u32,
}

/// State carried from one step to the next for the increments.
#[derive(Debug, Clone, Copy)]
struct Previous {
    torque_0_frd_nm: Vector3<f32>,
    spec_thrust_cmd_ned_m_s2: Vector3<f32>,
    /// The sample the step flew on (received or predicted): its time of validity and gyro
    /// are what the next increments difference against.
    nav: NavSample,
    /// The increment pair of that step: ω̇₀ and the torque it was measured with.
    omega_dot_frd_rad_s2: Vector3<f32>,
    torque_mid_frd_nm: Vector3<f32>,
}

/// How fast the shaper's reference lag moves toward the one for the payload gate \[s/s\]. The
/// reference shifts by the speed times the lag's change: a payload picked up or dropped
/// mid-move makes the reference at most 0.2 × 5 m/s = 1 m/s faster or slower than planned,
/// for the 0.5 s the defaults' change of 0.1 s takes. From engage the lag starts at the bare
/// vehicle's and reaches the payload's within 0.5 s.
pub const REF_LAG_SLEW_S_PER_S: f32 = 0.2;

/// Consecutive periods a repeated sample may be replaced by a prediction \[periods\]: as long
/// as a stale sample is tolerated ([`NAV_TIMEOUT_US`]); past that the commands are held.
pub const MAX_PREDICTED: u8 = (NAV_TIMEOUT_US / PERIOD_US) as u8;

/// Periods after engaging in which the effectiveness GP does not train: the engage transient
/// (the trim, a payload's weight and the wind taking hold) changes the disturbance within the
/// ratio's span, and its ratio read as effectiveness (0.72 on North from one sample, kept for
/// the rest of the run: nothing later on that axis corrects it).
pub const EFF_WARMUP_PERIODS: u16 = 100;

/// The flight core, with SOGP budget `N` per axis.
#[derive(Debug, Clone)]
pub struct FlightCore<const N: usize = DEFAULT_GP_BUDGET> {
    params: Params,
    gains: Gains,
    gains_generation: u32,
    armed: bool,
    engaged: bool,
    setpoint: Setpoint,
    att: AttitudeIbks,
    ibks: PositionIbks,
    pid: Pid,
    gp: Option<GpObserver<N>>,
    swing_obs: SwingObserver,
    cable_est: CableEstimator,
    drag: DragCorrection,
    hte: HoverThrustEstimate,
    /// The attitude increment's low-passed pair (measured ω̇, achieved torque), `PLB_ATT_LPF_TAU`.
    att_lp: (Vector3<f32>, Vector3<f32>),
    wrench_hist: [Wrench; WRENCH_HISTORY],
    wrench_head: usize,
    shaper: RefShaper,
    motors: MotorModel,
    prev: Option<Previous>,
    last_t_valid: Option<Instant>,
    /// Predicted periods in a row (reset by a received sample).
    predicted_run: u8,
    /// Periods since the cascade engaged (saturating).
    engaged_periods: u16,
    /// The shaper's reference lag in force \[s\]: follows the payload gate (see
    /// [`REF_LAG_SLEW_S_PER_S`]).
    ref_lag_s: f32,
    limited: bool,
    on_ground: bool,
    last: Outputs,
    stats: CoreStats,
}

impl<const N: usize> Default for FlightCore<N> {
    fn default() -> Self {
        Self::new(Params::new())
    }
}

fn idle_telemetry(controller: Controller) -> Telemetry {
    Telemetry {
        controller,
        armed: false,
        nav_refused: false,
        spec_thrust_cmd_ned_m_s2: -GRAVITY_M_S2 * e3(),
        thrust_cmd_n: 0.0,
        euler_cmd_raw_rad: Vector3::zeros(),
        att: AttOutput {
            torque_frd_nm: Vector3::zeros(),
            euler_cmd_rad: Vector3::zeros(),
            rate_cmd_rad_s: Vector3::zeros(),
            nu_rad_s2: Vector3::zeros(),
        },
        thrust_0_n: 0.0,
        acc_ned_m_s2: Vector3::zeros(),
        gp_correction_m_s2: Vector3::zeros(),
        gp_effectiveness: Vector3::repeat(1.0),
        gp: GpStats::default(),
        tilt_limited: false,
        thrust_limited: false,
        mixer_saturated: false,
        ref_pos_ned_m: Vector3::zeros(),
        swing: SwingEstimate::default(),
        swing_acc_m_s2: Vector2::zeros(),
        swing_cable_m: 0.0,
    }
}

impl<const N: usize> FlightCore<N> {
    /// A disarmed core with these parameters.
    pub fn new(params: Params) -> Self {
        let gains = Gains::from_params(&params);
        let gp = GpObserver::new(&gains.gp).ok();
        Self {
            gains_generation: params.generation(),
            params,
            gains,
            armed: false,
            engaged: false,
            setpoint: Setpoint::default(),
            att: AttitudeIbks::new(&Vector3::zeros()),
            ibks: PositionIbks::new(&Vector3::zeros()),
            pid: Pid::new(),
            gp,
            swing_obs: SwingObserver::new(),
            cable_est: CableEstimator::new(),
            drag: DragCorrection::new(),
            hte: HoverThrustEstimate::new(),
            att_lp: (Vector3::zeros(), Vector3::zeros()),
            wrench_hist: [Wrench { thrust_n: 0.0, torque_frd_nm: Vector3::zeros() }; WRENCH_HISTORY],
            wrench_head: 0,
            shaper: RefShaper::new(&Vector2::zeros()),
            motors: MotorModel::new(),
            prev: None,
            last_t_valid: None,
            predicted_run: 0,
            engaged_periods: 0,
            ref_lag_s: 0.0,
            limited: false,
            on_ground: false,
            last: Outputs { motors: MotorCommands::OFF, telemetry: idle_telemetry(gains.controller) },
            stats: CoreStats::default(),
        }
    }

    /// The parameter values.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Set one parameter; refused values leave the old one in place.
    pub fn set_param(&mut self, id: ParamId, value: f32) -> Result<(), ParamError> {
        self.params.set(id, value)
    }

    /// The gains in force.
    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// Counters.
    pub fn stats(&self) -> CoreStats {
        self.stats
    }

    /// Armed.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// Arm: the next step engages the cascade at the measured state.
    pub fn arm(&mut self) {
        if !self.armed {
            self.armed = true;
            self.engaged = false;
        }
    }

    /// Disarm: motors off from the next step.
    pub fn disarm(&mut self) {
        self.armed = false;
        self.engaged = false;
    }

    /// Arm in flight, as when a simulation starts in hover: the motor model starts at the hover
    /// speed for m̂ (the "no-payload trim" of sheet §4.2), integrators at zero.
    pub fn arm_in_hover(&mut self) {
        let a = self.gains.airframe;
        let hover_f = self.gains.mass_kg * GRAVITY_M_S2 / 4.0;
        let speed = clamp(crate::math::sqrt(hover_f / a.k_f) / a.omega_max_rad_s(), 0.0, 1.0);
        self.motors.set_all(speed, &a);
        self.armed = true;
        self.engaged = false;
    }

    /// Tell the core whether the vehicle rests on the ground (from the land detector). On the
    /// ground the PID integrators hold and the GP does not train: the ground, not the law, is
    /// holding the vehicle, and what either would learn there is wrong in the air.
    pub fn set_on_ground(&mut self, on_ground: bool) {
        self.on_ground = on_ground;
    }

    /// The setpoint in force.
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// Replace the setpoint; a non-finite one is refused and the old one kept.
    pub fn set_setpoint(&mut self, sp: Setpoint) -> Result<(), SetpointError> {
        let ok = finite3(&sp.pos.pos_ned_m)
            && finite3(&sp.pos.vel_ned_m_s)
            && finite3(&sp.pos.acc_ned_m_s2)
            && sp.yaw_rad.is_finite();
        if ok {
            self.setpoint = sp;
            Ok(())
        } else {
            self.stats.setpoint_refused = self.stats.setpoint_refused.wrapping_add(1);
            Err(SetpointError::NotFinite)
        }
    }

    /// Rebuild the gains after a parameter change; reset what a change invalidates.
    fn refresh_gains(&mut self) {
        if self.params.generation() == self.gains_generation {
            return;
        }
        let old = self.gains;
        self.gains = Gains::from_params(&self.params);
        self.gains_generation = self.params.generation();
        if old.controller.law() != self.gains.controller.law() {
            // A different law takes over: it starts from the measured state.
            self.engaged = false;
        }
        if old.gp != self.gains.gp {
            self.rebuild_gp();
        }
    }

    /// The new GP settings, in place (a fresh observer would need its size again in the step's
    /// stack). The parameter ranges always give a valid configuration; were one invalid, the
    /// observer would keep the old one.
    #[cold]
    fn rebuild_gp(&mut self) {
        if let Some(gp) = self.gp.as_mut() {
            let _ = gp.reconfigure(&self.gains.gp);
        }
    }

    fn gp_config(&self) -> Option<GpConfig> {
        self.gp.as_ref().map(|g| *g.config())
    }

    /// One control period at time `now`.
    pub fn step(&mut self, inputs: &Inputs, now: Instant) -> Outputs {
        self.stats.steps = self.stats.steps.wrapping_add(1);
        self.refresh_gains();
        let g = self.gains;

        // 2. achieved actuator state: the rotors turn whatever the sensors say.
        self.motors.propagate(&g.airframe, g.motor_tau_s, g.motor_delay, DT_S);
        let w_now = self.motors.wrench(&g.airframe);
        self.wrench_head = (self.wrench_head + 1) % WRENCH_HISTORY;
        if let Some(slot) = self.wrench_hist.get_mut(self.wrench_head) {
            *slot = w_now;
        }

        if !inputs.nav.is_finite() {
            self.stats.nav_non_finite = self.stats.nav_non_finite.wrapping_add(1);
            return self.hold();
        }
        // A sample seen before (a sensor dropout repeats the last one) is no new information:
        // differencing it would give ω̇₀ = 0 now and twice the truth next period, and skipping
        // the period would stop every filter's clock (the shaped reference, the swing
        // observer, the command filters) for it. The model carries the last sample forward
        // one period instead, and the step flies on that.
        let predicted = self.last_t_valid == Some(inputs.nav.t_valid);
        let nav = if predicted {
            self.stats.nav_repeated = self.stats.nav_repeated.wrapping_add(1);
            match self.predicted_sample(&g, now) {
                Some(p) => {
                    self.predicted_run = self.predicted_run.saturating_add(1);
                    self.stats.nav_predicted = self.stats.nav_predicted.wrapping_add(1);
                    p
                }
                None => return self.hold(),
            }
        } else {
            if !nav_is_fresh(&inputs.nav, now) {
                self.stats.nav_stale = self.stats.nav_stale.wrapping_add(1);
                return self.hold();
            }
            self.last_t_valid = Some(inputs.nav.t_valid);
            self.predicted_run = 0;
            inputs.nav
        };
        let nav = &nav;
        // The achieved wrench at the sample's time of validity: a delayed sample's acceleration
        // was made by the thrust of then, not of now (the increments difference the two).
        if !self.engaged {
            // Nothing older than this step is known when the cascade engages.
            self.wrench_hist = [w_now; WRENCH_HISTORY];
        }
        let w0 = self.wrench_at(nav.t_valid, now).unwrap_or(w_now);

        if !self.armed {
            self.prev = None;
            self.motors.sent(&MotorCommands::OFF.speed);
            self.last = Outputs { motors: MotorCommands::OFF, telemetry: idle_telemetry(g.controller) };
            return self.last;
        }

        // 1. measurements.
        let eta = euler_zyx(&nav.q_frd_to_ned);
        let rot = nav.q_frd_to_ned.to_rotation_matrix();
        let r_e3 = rot * e3();
        let a0 = rot * nav.accel_frd_m_s2 + GRAVITY_M_S2 * e3();
        let at0 = -(w0.thrust_n / g.mass_kg) * r_e3;
        let omega = nav.gyro_frd_rad_s;

        if !self.engaged {
            self.engage(nav, &eta, &w0.torque_frd_nm);
        }
        // The difference spans the real interval since the last accepted sample (one period, or
        // more after refused samples); beyond MAX_GAP_US the increments restart.
        let gap_us = self.prev.map_or(0, |p| nav.t_valid.micros_since(p.nav.t_valid));
        let prev = self.prev.filter(|_| gap_us > 0 && gap_us <= MAX_GAP_US);
        let (omega_dot, torque_0, omega_0, f_d_prev) = match prev {
            Some(p) => (
                (omega - p.nav.gyro_frd_rad_s) / (gap_us as f32 * 1e-6),
                0.5 * (p.torque_0_frd_nm + w0.torque_frd_nm),
                0.5 * (p.nav.gyro_frd_rad_s + omega),
                p.spec_thrust_cmd_ned_m_s2,
            ),
            None => (Vector3::zeros(), w0.torque_frd_nm, omega, at0),
        };

        // The feedback acts on the state of now: a delayed sample is carried forward by its
        // age (whole periods, within the wrench history) with the same model; the increments
        // and the GP keep the sample's own time, at which their pairs were measured.
        let age_us = now.micros_since(nav.t_valid);
        let age_periods = ((age_us + PERIOD_US / 2) / PERIOD_US).min(NAV_TIMEOUT_US / PERIOD_US);
        let carried = match g.nav_pred {
            NavPrediction::LostAndLate if age_periods > 0 => {
                self.carried(nav, &omega_dot, &torque_0, age_periods, &g, now)
            }
            _ => None,
        };
        let (fb, eta_fb, r_e3_fb) = match carried {
            Some(c) => (c, euler_zyx(&c.q_frd_to_ned), c.q_frd_to_ned.to_rotation_matrix() * e3()),
            None => (*nav, eta, r_e3),
        };

        // 3. position law and GP.
        let est_fb = PosEstimate {
            pos_ned_m: fb.pos_ned_m,
            vel_ned_m_s: fb.vel_ned_m_s,
            acc_ned_m_s2: a0,
            spec_thrust_0_ned_m_s2: at0,
        };
        let est = PosEstimate {
            pos_ned_m: nav.pos_ned_m,
            vel_ned_m_s: nav.vel_ned_m_s,
            acc_ned_m_s2: a0,
            spec_thrust_0_ned_m_s2: at0,
        };
        // The swing: observed from the residual, damped through f_d, avoided by shaping the reference.
        let residual = a0 - GRAVITY_M_S2 * e3() - at0;
        let airborne =
            w0.thrust_n >= GP_TRAIN_MIN_THRUST_FRACTION * g.mass_kg * GRAVITY_M_S2 && !self.on_ground;
        let sw = if g.swing.estimate_cable {
            SwingGains { cable_m: self.cable_est.cable_m(g.swing.cable_m), ..g.swing }
        } else {
            g.swing
        };
        let mut g = g;
        g.swing = sw;
        // The reference lag follows the payload gate of the last estimate (rate-limited; it
        // reaches its target exactly, so a steady gate gives the parameter's value).
        let lag_target = g.swing.ref_lag_for_gate(self.swing_obs.estimate().gate);
        let max_step = REF_LAG_SLEW_S_PER_S * DT_S;
        let d_lag = lag_target - self.ref_lag_s;
        self.ref_lag_s = if d_lag.abs() <= max_step {
            lag_target
        } else {
            self.ref_lag_s + if d_lag > 0.0 { max_step } else { -max_step }
        };
        g.swing.ref_lag_s = self.ref_lag_s;
        let mut r = self.shaped_reference(&g);
        // A predicted sample carries no new measurement: the observer only propagates. The
        // cable estimator runs on it as on a held measurement: its filters must see the period
        // pass (skipping a fifth of the periods biased its length and detuned the shaper).
        // The vehicle's own drag change with its speed is not swing (`DragCorrection`).
        let learn_hold = airborne && !predicted && self.swing_obs.estimate().holding();
        let residual_sw = self.drag.corrected(&residual, &nav.vel_ned_m_s, sw.drag_per_kg, learn_hold, DT_S);
        self.swing_obs.step(
            &residual_sw,
            &self.drag.steady_h(),
            &a0,
            &r.acc_ned_m_s2.xy(),
            &sw,
            airborne,
            !predicted,
            DT_S,
        );
        let swing = *self.swing_obs.estimate();
        if g.swing.estimate_cable && airborne {
            self.cable_est.step(&swing.q_rel, &a0.xy(), effective_gravity(a0.z), swing.gate);
        }
        // The damper acts on the swing of now, not of the sample's time of validity.
        let age_s = age_us as f32 * 1e-6;
        // The acceleration terms also look ahead by their own actuation lag; the reference
        // offset acts through the position loop, whose lag it is designed around.
        let w_sw = g.swing.omega0();
        let swing_acc = damping(&swing.ahead(age_s + g.swing.lead_s, w_sw), &g.swing);
        let offset = reference_offset(&swing.ahead(age_s, w_sw), &g.swing);
        r.pos_ned_m.x += offset.x;
        r.pos_ned_m.y += offset.y;
        let features = gp_features(&est, &r, &eta, r_e3.z, &f_d_prev);
        let hover_n = g.mass_kg * GRAVITY_M_S2;
        let train = w0.thrust_n >= GP_TRAIN_MIN_THRUST_FRACTION * hover_n
            && !self.limited
            && !self.on_ground
            && !predicted;
        let mut gp_corr = Vector3::zeros();
        let mut gp_eff = Vector3::repeat(1.0);
        let gp_target = self.gp_config().map(|c| c.target);
        // The GP learns what remains after the swing model (issue: the SOGP on X–Y): the
        // oscillating part of the cable's pull is the damper's, and cancelling it would cancel
        // the damping the vehicle gives the pendulum (sheet §3.5). Steady forces (wind, drag, a
        // steady cable angle) stay in the target.
        let a0_gp = if g.swing.damping {
            let p = swing.swing_pull();
            a0 - Vector3::new(p.x, p.y, 0.0)
        } else {
            a0
        };
        // IBS's steady-force feed-forward (`PLB_SW_STEADY_FF`; the other laws cancel a steady
        // force themselves). What it cancels is out of the GP's target too, or IBS-SOGP would
        // cancel it twice.
        let steady_ff = match (g.swing.steady_ff, g.controller.law()) {
            (true, PositionLaw::Ibs) => {
                let y = self.drag.steady_h();
                Vector3::new(y.x, y.y, 0.0)
            }
            _ => Vector3::zeros(),
        };
        // P-PID's hover-thrust estimate (`PLB_PID_HTE`): its Table 1 gains take ~8 s per e-fold
        // to pick up an unknown payload (`pid` module docs). The Z command is scaled by the
        // mass ratio; the GP's target is what the scaled model misses. Only PID runs it: a law
        // switch re-engages, which resets it.
        let mass_scale = match (g.pid.hte, g.controller.law()) {
            (true, PositionLaw::Pid) => self.hte.step(a0.z, at0.z, airborne && !predicted, DT_S),
            _ => 1.0,
        };
        let at0_gp = Vector3::new(at0.x, at0.y, at0.z / mass_scale);
        let a0_gp = a0_gp - steady_ff;
        if let (true, Some(gp)) = (g.controller.sogp(), self.gp.as_mut()) {
            match gp_target {
                Some(GpTarget::Residual) => gp_corr = gp.residual_step(&features, &a0_gp, &at0_gp, train),
                Some(GpTarget::Effectiveness) => {
                    let settled = self.engaged_periods >= EFF_WARMUP_PERIODS;
                    gp_eff = gp.effectiveness_step(&features, &a0_gp, &at0, train && settled)
                }
                None => {}
            }
        }
        self.engaged_periods = self.engaged_periods.saturating_add(1);
        let gp_stats = self.gp.as_ref().map(|gp| gp.stats()).unwrap_or_default();
        let eff_inv = Vector3::repeat(1.0).component_div(&gp_eff);
        let f_d = match g.controller.law() {
            PositionLaw::Ibks => {
                // The increment must not cancel the swinging part of the cable's pull (see
                // `swing`): that cancellation is what leaves IBKS's payload swinging. Its
                // steady part (a payload hanging off the vertical in wind) it cancels like any
                // steady force; left in, it held the vehicle 0.18–0.22 m off its point in
                // 8 m/s of wind with 15 kg. (The one-period `swing_pull` is too quick: it let
                // the increment cancel the last swing, 0.8° left after a step instead of 0.1°.)
                let mut est_i = est_fb;
                if g.swing.damping {
                    let p = swing.unsteady_pull();
                    est_i.acc_ned_m_s2 -= Vector3::new(p.x, p.y, 0.0);
                }
                // The generator knows its acceleration: hand IBKS the reference velocity advanced
                // by its velocity command filter's lag (2ζ/ω_n), so the filtered command arrives
                // on time instead of 0.25 s late (which made IBKS overshoot the shaped move).
                let mut r_i = r;
                if g.swing.generator {
                    for (axis, cf) in g.ibks.vel_cf.iter().enumerate().take(2) {
                        r_i.vel_ned_m_s[axis] += 2.0 * cf.zeta / cf.wn_rad_s * r.acc_ned_m_s2[axis];
                    }
                }
                self.ibks.step(&est_i, &r_i, &g.ibks, &eff_inv, DT_S).spec_thrust_cmd_ned_m_s2
            }
            PositionLaw::Pid => {
                let a_d = self.pid.step(&est_fb, &r, &g.pid, self.limited || self.on_ground, DT_S);
                (a_d - GRAVITY_M_S2 * e3()).component_mul(&eff_inv)
            }
            PositionLaw::Ibs => {
                // IBS alone has nothing that cancels a steady force: in 8 m/s of wind it held the
                // vehicle 0.3 m off its point. The hold's steady residual is fed forward (the
                // GP learns what remains, above).
                (ibs_accel(&est_fb, &r, &g.ibs) - GRAVITY_M_S2 * e3() - steady_ff).component_mul(&eff_inv)
            }
        } - gp_corr;
        let f_d =
            Vector3::new(f_d.x, f_d.y, f_d.z * mass_scale) + Vector3::new(swing_acc.x, swing_acc.y, 0.0);

        // 4. thrust and attitude command.
        let cmd = thrust_attitude(&f_d, self.setpoint.yaw_rad, r_e3_fb.z, &g.thrust);

        // 5. attitude loop and mixer.
        let k = g.att_lpf_k;
        let lp = &mut self.att_lp;
        lp.0 += (omega_dot - lp.0) * k;
        lp.1 += (torque_0 - lp.1) * k;
        // The torque is the model's (finite: the mixer's clamped thrusts); the rate change a
        // difference of validated samples, which only an overflow could make non-finite.
        if !finite3(&lp.0) {
            lp.0 = omega_dot;
        }
        let (omega_dot_i, torque_0_i) = *lp;
        let att_est = AttEstimate {
            euler_rad: eta_fb,
            omega_frd_rad_s: fb.gyro_frd_rad_s,
            omega_dot_frd_rad_s2: omega_dot_i,
            torque_0_frd_nm: torque_0_i,
            omega_0_frd_rad_s: omega_0,
        };
        let att = self.att.step(&att_est, &cmd.euler_rad, &g.att, DT_S);
        let mixed = mix(&Wrench { thrust_n: cmd.thrust_n, torque_frd_nm: att.torque_frd_nm }, &g.airframe);
        let sat = mixed.saturated;
        let mixer_saturated = sat.thrust || sat.roll_pitch || sat.yaw;
        self.limited = cmd.tilt_limited || cmd.thrust_limited || sat.thrust || sat.roll_pitch;

        self.motors.sent(&mixed.speed_cmd);
        self.prev = Some(Previous {
            torque_0_frd_nm: w0.torque_frd_nm,
            spec_thrust_cmd_ned_m_s2: f_d,
            nav: *nav,
            omega_dot_frd_rad_s2: omega_dot,
            torque_mid_frd_nm: torque_0,
        });
        self.last = Outputs {
            motors: MotorCommands { speed: mixed.speed_cmd },
            telemetry: Telemetry {
                controller: g.controller,
                armed: true,
                nav_refused: false,
                spec_thrust_cmd_ned_m_s2: f_d,
                thrust_cmd_n: cmd.thrust_n,
                euler_cmd_raw_rad: cmd.euler_rad,
                att,
                thrust_0_n: w0.thrust_n,
                acc_ned_m_s2: a0,
                gp_correction_m_s2: gp_corr,
                gp_effectiveness: gp_eff,
                gp: gp_stats,
                tilt_limited: cmd.tilt_limited,
                thrust_limited: cmd.thrust_limited,
                mixer_saturated,
                ref_pos_ned_m: r.pos_ned_m,
                swing,
                swing_acc_m_s2: swing_acc,
                swing_cable_m: g.swing.cable_m,
            },
        };
        self.last
    }

    /// The achieved wrench `now − t_valid` ago, to the nearest period (within the history).
    // Not inlined: three callers, each with a 64-bit division (issue 10).
    #[inline(never)]
    fn wrench_at(&self, t_valid: Instant, now: Instant) -> Option<Wrench> {
        let age = ((now.micros_since(t_valid) + PERIOD_US / 2) / PERIOD_US) as usize;
        let age = age.min(WRENCH_HISTORY - 1);
        self.wrench_hist.get((self.wrench_head + WRENCH_HISTORY - age) % WRENCH_HISTORY).copied()
    }

    /// The setpoint through the swing shaper on X–Y (unchanged when shaping is off).
    fn shaped_reference(&mut self, g: &Gains) -> PosRef {
        let mut r = self.setpoint.pos;
        if !g.swing.generator && g.swing.shaper == ShaperKind::Off {
            return r;
        }
        let sp = RefXy { pos: r.pos_ned_m.xy(), vel: r.vel_ned_m_s.xy(), acc: r.acc_ned_m_s2.xy() };
        let x = self.shaper.step(&sp, &g.swing, DT_S);
        r.pos_ned_m.x = x.pos.x;
        r.pos_ned_m.y = x.pos.y;
        r.vel_ned_m_s.x = x.vel.x;
        r.vel_ned_m_s.y = x.vel.y;
        r.acc_ned_m_s2.x = x.acc.x;
        r.acc_ned_m_s2.y = x.acc.y;
        r
    }

    /// Start the cascade at the measured state (bumpless: no filter starts with an error).
    fn engage(&mut self, nav: &NavSample, eta: &Vector3<f32>, torque_0: &Vector3<f32>) {
        self.att.reset(&AttEstimate {
            euler_rad: *eta,
            omega_frd_rad_s: nav.gyro_frd_rad_s,
            omega_dot_frd_rad_s2: Vector3::zeros(),
            torque_0_frd_nm: *torque_0,
            omega_0_frd_rad_s: nav.gyro_frd_rad_s,
        });
        self.ibks.reset(&nav.vel_ned_m_s);
        self.shaper.reset(&nav.pos_ned_m.xy(), &nav.vel_ned_m_s.xy());
        self.swing_obs.reset();
        self.cable_est.reset();
        self.drag.reset();
        self.hte.reset();
        // What the first step differences: no rate change yet, the torque of now.
        self.att_lp = (Vector3::zeros(), *torque_0);
        self.ref_lag_s = self.gains.swing.ref_lag_bare_s;
        self.pid.reset();
        self.engaged_periods = 0;
        self.prev = None;
        self.limited = false;
        self.engaged = true;
    }

    /// The last sample carried forward one period by [`Self::carried`] (a repeated sample,
    /// `predicted_run` below [`MAX_PREDICTED`], armed and engaged; else `None`).
    fn predicted_sample(&self, g: &Gains, now: Instant) -> Option<NavSample> {
        if g.nav_pred == NavPrediction::Off
            || !self.armed
            || !self.engaged
            || self.predicted_run >= MAX_PREDICTED
        {
            return None;
        }
        let p = self.prev?;
        if !valid_at(p.nav.t_valid.add_micros(PERIOD_US), now) {
            return None;
        }
        self.carried(&p.nav, &p.omega_dot_frd_rad_s2, &p.torque_mid_frd_nm, 1, g, now)
    }

    /// `sample` carried forward `periods` periods by the incremental model, the one the laws
    /// close on: the angular acceleration is the measured ω̇₀ (with the torque `torque_mid`
    /// it was measured with) plus `J⁻¹` times the change of the achieved torque since (from
    /// the history, so only within it), the linear acceleration the sample's `a₀` plus the
    /// change of the achieved specific thrust; integrated period by period (trapezoidal,
    /// first order in the rotation: ≤ 0.05 rad per period at 5 rad/s, no trigonometry). The
    /// accelerometer of the result reads the same residual `a₀ − g e3 − a_T` as the sample's,
    /// so nothing downstream sees a disturbance the model made up. `None` if not finite.
    fn carried(
        &self,
        sample: &NavSample,
        omega_dot_0: &Vector3<f32>,
        torque_mid_0: &Vector3<f32>,
        periods: u64,
        g: &Gains,
        now: Instant,
    ) -> Option<NavSample> {
        let mut s = *sample;
        for _ in 0..periods {
            let t_to = s.t_valid.add_micros(PERIOD_US);
            let w_from = self.wrench_at(s.t_valid, now)?;
            let w_to = self.wrench_at(t_to, now)?;
            let torque_mid = 0.5 * (w_from.torque_frd_nm + w_to.torque_frd_nm);
            let omega_dot = omega_dot_0 + (torque_mid - torque_mid_0).component_div(&g.att.inertia_kg_m2);
            let omega = s.gyro_frd_rad_s + DT_S * omega_dot;
            let h = (0.25 * DT_S) * (s.gyro_frd_rad_s + omega);
            let q = UnitQuaternion::new_normalize(
                s.q_frd_to_ned.into_inner() * Quaternion::new(1.0, h.x, h.y, h.z),
            );
            let rot_from = s.q_frd_to_ned.to_rotation_matrix();
            let a0_from = rot_from * s.accel_frd_m_s2 + GRAVITY_M_S2 * e3();
            let at0_from = -(w_from.thrust_n / g.mass_kg) * (rot_from * e3());
            let rot = q.to_rotation_matrix();
            let at0 = -(w_to.thrust_n / g.mass_kg) * (rot * e3());
            let a0 = a0_from + (at0 - at0_from);
            s = NavSample {
                t_valid: t_to,
                pos_ned_m: s.pos_ned_m + DT_S * s.vel_ned_m_s + (0.5 * DT_S * DT_S) * a0_from,
                vel_ned_m_s: s.vel_ned_m_s + (0.5 * DT_S) * (a0_from + a0),
                q_frd_to_ned: q,
                gyro_frd_rad_s: omega,
                accel_frd_m_s2: rot.transpose() * (a0 - GRAVITY_M_S2 * e3()),
            };
        }
        s.is_finite().then_some(s)
    }

    /// Refuse this step's input: hold the previous commands, flag it. The next accepted sample
    /// differences over the whole gap (see `MAX_GAP_US`).
    fn hold(&mut self) -> Outputs {
        let motors = if self.armed { self.last.motors } else { MotorCommands::OFF };
        self.motors.sent(&motors.speed);
        self.last.motors = motors;
        self.last.telemetry.nav_refused = true;
        self.last
    }
}

/// A sample is fresh at `now` if it is not from the future and at most [`NAV_TIMEOUT_US`] old.
pub fn nav_is_fresh(nav: &NavSample, now: Instant) -> bool {
    valid_at(nav.t_valid, now)
}

/// A time of validity `t_valid` is usable at `now`: not in the future, at most
/// [`NAV_TIMEOUT_US`] old.
pub fn valid_at(t_valid: Instant, now: Instant) -> bool {
    t_valid <= now && now.micros_since(t_valid) <= NAV_TIMEOUT_US
}

/// The eq. 56 inputs of the three GPs (see [`crate::gp_obs`] for the table).
fn gp_features(
    est: &PosEstimate,
    r: &PosRef,
    eta: &Vector3<f32>,
    r33: f32,
    f_d_prev: &Vector3<f32>,
) -> GpFeatures {
    let e_p = est.pos_ned_m - r.pos_ned_m;
    let e_a = f_d_prev + GRAVITY_M_S2 * e3() - est.acc_ned_m_s2;
    let u0 = est.spec_thrust_0_ned_m_s2;
    let v = est.vel_ned_m_s;
    let tilt = libm::acosf(clamp(r33, -1.0, 1.0));
    let att = [eta.y, eta.x, tilt];
    let mut x = [[0.0; GP_INPUTS]; 3];
    for (axis, row) in x.iter_mut().enumerate() {
        *row = [u0[axis], e_p[axis], e_a[axis], v[axis], att[axis]];
    }
    x
}
