//! The whole step, closed around a small 6-DOF rigid-body quadrotor (no payload) written here
//! from the sheet's (1.1)–(1.8) and (1.19)–(1.21): rotor lag, quad-X geometry, thrust `−T R e3`.
//! It is deliberately independent of the core's own mixer and motor model, so that a sign error
//! anywhere in the chain (mixer, attitude, conversion, position) makes the vehicle diverge.

use nalgebra::{UnitQuaternion, Vector3};
use plumb_hal::{Instant, MotorCommands, NavSample};

use crate::flight::{FlightCore, Inputs, MAX_PREDICTED, Setpoint};
use crate::gains::Controller;
use crate::math::{GRAVITY_M_S2, e3};
use crate::params::{ParamId, Params};
use crate::pos_ibks::PosRef;
use crate::timing::{DT_S, PERIOD_US};

const MASS_KG: f32 = 17.0;
const J_KG_M2: [f32; 3] = [2.2, 2.2, 4.0];
const ARM_D_M: f32 = 0.629;
const C_M_M: f32 = 0.035;
const K_F: f32 = 1.046e-3;
const F_MAX_N: f32 = 132.4;
const TAU_M_S: f32 = 0.05;
const SUBSTEPS: usize = 10;

struct Quad {
    p: Vector3<f32>,
    v: Vector3<f32>,
    q: UnitQuaternion<f32>,
    w: Vector3<f32>,
    rotor: [f32; 4],
    last_acc: Vector3<f32>,
}

impl Quad {
    fn hover() -> Self {
        let w_hover = libm::sqrtf(MASS_KG * GRAVITY_M_S2 / 4.0 / K_F);
        Self {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            w: Vector3::zeros(),
            rotor: [w_hover; 4],
            last_acc: Vector3::zeros(),
        }
    }

    fn wrench(&self) -> (f32, Vector3<f32>) {
        let f = self.rotor.map(|w| K_F * w * w);
        // PX4 quad-X: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW, 4 rear-right CW.
        let pos = [(ARM_D_M, ARM_D_M), (-ARM_D_M, -ARM_D_M), (ARM_D_M, -ARM_D_M), (-ARM_D_M, ARM_D_M)];
        let spin = [1.0, 1.0, -1.0, -1.0];
        let mut tau = Vector3::zeros();
        for i in 0..4 {
            tau.x -= pos[i].1 * f[i];
            tau.y += pos[i].0 * f[i];
            tau.z += spin[i] * C_M_M * f[i];
        }
        (f.iter().sum(), tau)
    }

    fn advance(&mut self, cmd: &MotorCommands) {
        let h = DT_S / SUBSTEPS as f32;
        let w_max = libm::sqrtf(F_MAX_N / K_F);
        let j = Vector3::from(J_KG_M2);
        for _ in 0..SUBSTEPS {
            for (w, c) in self.rotor.iter_mut().zip(cmd.speed) {
                let wc = c * w_max;
                *w = wc + (*w - wc) * libm::expf(-h / TAU_M_S);
            }
            let (t, tau) = self.wrench();
            let acc = GRAVITY_M_S2 * e3() - (t / MASS_KG) * (self.q * e3());
            let wdot = (tau - self.w.cross(&j.component_mul(&self.w))).component_div(&j);
            self.v += acc * h;
            self.p += self.v * h;
            let w_mid = self.w + 0.5 * h * wdot;
            self.w += wdot * h;
            self.q *= UnitQuaternion::from_scaled_axis(w_mid * h);
            self.last_acc = acc;
        }
    }

    fn sample(&self, t: Instant) -> NavSample {
        NavSample {
            t_valid: t,
            pos_ned_m: self.p,
            vel_ned_m_s: self.v,
            q_frd_to_ned: self.q,
            gyro_frd_rad_s: self.w,
            accel_frd_m_s2: self.q.inverse() * (self.last_acc - GRAVITY_M_S2 * e3()),
        }
    }
}

fn core_for(c: Controller) -> FlightCore<16> {
    let mut p = Params::new();
    p.set(ParamId::PLB_CTRL, c.param_value()).unwrap();
    FlightCore::new(p)
}

/// Fly `c` from hover toward `target` for `seconds`; returns the track and the largest tilt.
fn fly(c: Controller, target: Vector3<f32>, seconds: f32) -> (std::vec::Vec<Vector3<f32>>, f32) {
    let mut core = core_for(c);
    let mut quad = Quad::hover();
    quad.last_acc = Vector3::zeros();
    core.arm_in_hover();
    core.set_setpoint(Setpoint { pos: PosRef { pos_ned_m: target, ..Default::default() }, yaw_rad: 0.0 })
        .unwrap();
    let mut track = std::vec::Vec::new();
    let mut tilt: f32 = 0.0;
    for k in 0..(seconds / DT_S) as u64 {
        let now = Instant::from_micros(k * PERIOD_US);
        let out = core.step(&Inputs { nav: quad.sample(now) }, now);
        quad.advance(&out.motors);
        let up = quad.q * (-e3());
        tilt = tilt.max(libm::acosf(up.dot(&(-e3())).min(1.0)));
        track.push(quad.p);
    }
    (track, tilt)
}

#[test]
fn every_configuration_flies_a_5_m_step_on_each_axis() {
    for c in Controller::ALL {
        for axis in 0..3 {
            let mut target = Vector3::zeros();
            target[axis] = if axis == 2 { -5.0 } else { 5.0 };
            let (track, tilt) = fly(c, target, 15.0);
            let last = track.last().copied().unwrap_or_default();
            assert!((last - target).norm() < 0.15, "{} axis {axis}: ended at {last:?}", c.name());
            // Per-axis ±30° on roll and pitch: on a single-axis step the total tilt is one of them.
            assert!(
                tilt <= 30.0_f32.to_radians(),
                "{} axis {axis}: tilt {} deg",
                c.name(),
                tilt.to_degrees()
            );
        }
    }
}

#[test]
fn two_runs_of_ten_thousand_steps_are_bit_identical() {
    // An open-loop input sequence that excites everything (pseudo-random but fixed), SOGP on.
    fn run() -> std::vec::Vec<[u32; 4]> {
        let mut core: FlightCore<16> = core_for(Controller::PidSogp);
        core.arm_in_hover();
        let mut out = std::vec::Vec::with_capacity(10_000);
        let mut s: u32 = 12345;
        let mut rnd = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s as f32 / u32::MAX as f32) - 0.5
        };
        for k in 0..10_000u64 {
            let now = Instant::from_micros(k * PERIOD_US);
            let mut nav = NavSample::at_rest(now, GRAVITY_M_S2);
            nav.pos_ned_m = Vector3::new(rnd(), rnd(), rnd()) * 2.0;
            nav.vel_ned_m_s = Vector3::new(rnd(), rnd(), rnd());
            nav.q_frd_to_ned = UnitQuaternion::from_euler_angles(rnd() * 0.3, rnd() * 0.3, rnd());
            nav.gyro_frd_rad_s = Vector3::new(rnd(), rnd(), rnd()) * 0.5;
            nav.accel_frd_m_s2 += Vector3::new(rnd(), rnd(), rnd());
            let o = core.step(&Inputs { nav }, now);
            out.push(o.motors.speed.map(f32::to_bits));
        }
        out
    }
    let (a, b) = (run(), run());
    assert_eq!(a.len(), 10_000);
    assert!(a == b, "runs differ");
    // And the sequence really varies (a constant output would pass trivially).
    assert!(a.windows(2).filter(|w| w[0] != w[1]).count() > 9_000);
}

#[test]
fn refused_samples_hold_the_previous_commands_and_are_counted() {
    let mut core: FlightCore<16> = core_for(Controller::Ibks);
    core.arm_in_hover();
    let now = Instant::from_micros(PERIOD_US);
    let good = core.step(&Inputs { nav: NavSample::at_rest(now, GRAVITY_M_S2) }, now);
    let mut bad = NavSample::at_rest(now, GRAVITY_M_S2);
    bad.gyro_frd_rad_s.x = f32::NAN;
    let held = core.step(&Inputs { nav: bad }, now.add_micros(PERIOD_US));
    assert_eq!(held.motors, good.motors);
    assert!(held.telemetry.nav_refused);
    // A sample older than the timeout is stale (an earlier one than the last: a repeat of
    // the last would be flown on a prediction while that is young enough).
    let late = now.add_micros(10 * PERIOD_US);
    let old = NavSample::at_rest(Instant::from_micros(0), GRAVITY_M_S2);
    let stale = core.step(&Inputs { nav: old }, late);
    assert!(stale.telemetry.nav_refused);
    assert_eq!((core.stats().nav_non_finite, core.stats().nav_stale), (1, 1));
}

#[test]
fn disarmed_core_commands_motors_off_and_non_finite_setpoints_are_refused() {
    let mut core: FlightCore<16> = core_for(Controller::IbksSogp);
    let now = Instant::from_micros(0);
    let out = core.step(&Inputs { nav: NavSample::at_rest(now, GRAVITY_M_S2) }, now);
    assert_eq!(out.motors, MotorCommands::OFF);
    let mut sp = Setpoint::default();
    sp.pos.pos_ned_m.x = f32::INFINITY;
    assert!(core.set_setpoint(sp).is_err());
    assert_eq!(core.setpoint(), &Setpoint::default());
    assert_eq!(core.stats().setpoint_refused, 1);
}

#[test]
fn switching_configuration_by_parameter_takes_effect_at_the_next_step() {
    let mut core: FlightCore<16> = core_for(Controller::Pid);
    core.arm_in_hover();
    let mut now = Instant::from_micros(0);
    let nav = NavSample::at_rest(now, GRAVITY_M_S2);
    assert_eq!(core.step(&Inputs { nav }, now).telemetry.controller, Controller::Pid);
    for c in Controller::ALL {
        core.set_param(ParamId::PLB_CTRL, c.param_value()).unwrap();
        now = now.add_micros(PERIOD_US);
        let nav = NavSample::at_rest(now, GRAVITY_M_S2);
        assert_eq!(core.step(&Inputs { nav }, now).telemetry.controller, c);
    }
}

#[test]
fn a_repeated_sample_is_flown_on_a_prediction_and_the_next_difference_spans_one_period() {
    // Constant roll acceleration of 1 rad/s² in the samples: the repeated sample is replaced
    // by the model's prediction, so the step after it differences one period, not two (two
    // periods divided by one would double ω̇₀: 1.47 N m of torque jump here).
    let run = |gap: bool| {
        let mut core: FlightCore<16> = core_for(Controller::Ibks);
        core.arm_in_hover();
        let mut torques = std::vec::Vec::new();
        for k in 0..40u64 {
            let t = if gap && k == 20 { 19 } else { k };
            let now = Instant::from_micros(k * PERIOD_US);
            let mut nav = NavSample::at_rest(Instant::from_micros(t * PERIOD_US), GRAVITY_M_S2);
            nav.gyro_frd_rad_s.x = t as f32 * DT_S;
            let out = core.step(&Inputs { nav }, now);
            assert!(!out.telemetry.nav_refused, "step {k} refused");
            torques.push(out.telemetry.att.torque_frd_nm.x);
        }
        (torques, core.stats())
    };
    let (smooth, _) = run(false);
    let (gapped, stats) = run(true);
    assert_eq!((stats.nav_repeated, stats.nav_predicted), (1, 1));
    let scale = smooth.iter().fold(0.0_f32, |m, v| m.max(v.abs())).max(1.0);
    let worst = (22..40).map(|k| (gapped[k] - smooth[k]).abs()).fold(0.0_f32, f32::max);
    std::println!(
        "torque scale {scale:.2} N m, worst deviation from two periods after the gap {worst:.3} N m"
    );
    // These samples ignore the torque (no plant behind them), so the prediction, which adds
    // the torque's change to ω̇₀, is off by J⁻¹ Δτ for the one period and the loop settles back;
    // a doubled ω̇₀ would leave the 1.47 N m jump.
    assert!(worst < 1.0, "worst deviation {worst} N m");
}

#[test]
fn a_run_of_repeated_samples_is_predicted_as_long_as_a_sample_may_be_old_then_held() {
    let mut core: FlightCore<16> = core_for(Controller::Ibks);
    core.arm_in_hover();
    let nav = NavSample::at_rest(Instant::from_micros(0), GRAVITY_M_S2);
    let mut refused = std::vec::Vec::new();
    for k in 0..6u64 {
        let out = core.step(&Inputs { nav }, Instant::from_micros(k * PERIOD_US));
        refused.push(out.telemetry.nav_refused);
    }
    let n = MAX_PREDICTED as usize;
    assert!(refused[..=n].iter().all(|r| !r), "{refused:?}");
    assert!(refused[n + 1..].iter().all(|r| *r), "{refused:?}");
    let st = core.stats();
    assert_eq!((st.nav_repeated, st.nav_predicted), (5, MAX_PREDICTED as u32));
}

/// The effectiveness GP (`ibks-sogp`) does not train in the first [`EFF_WARMUP_PERIODS`] after
/// engaging (the engage transient is not effectiveness), then does on the step's increments; the
/// residual GP (`pid-sogp`) trains from the start.
#[test]
fn the_effectiveness_gp_waits_out_the_engage_transient_and_the_residual_gp_does_not() {
    use crate::flight::EFF_WARMUP_PERIODS;
    let updates_by = |c: Controller| {
        let mut core = core_for(c);
        let mut quad = Quad::hover();
        core.arm_in_hover();
        let target = Vector3::new(5.0, 0.0, -1.0);
        core.set_setpoint(Setpoint { pos: PosRef { pos_ned_m: target, ..Default::default() }, yaw_rad: 0.0 })
            .unwrap();
        let mut by = std::vec::Vec::new();
        for k in 0..400u64 {
            let now = Instant::from_micros(k * PERIOD_US);
            let out = core.step(&Inputs { nav: quad.sample(now) }, now);
            quad.advance(&out.motors);
            by.push(out.telemetry.gp.updates);
        }
        by
    };
    let w = usize::from(EFF_WARMUP_PERIODS);
    let eff = updates_by(Controller::IbksSogp);
    assert_eq!(eff[w - 1], 0, "trained during the warm-up");
    assert!(eff[399] > 0, "never trained after it");
    let res = updates_by(Controller::PidSogp);
    assert!(res[w - 1] > 0, "the residual GP waited");
}
