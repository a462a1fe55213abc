//! The position laws against a 27 kg point mass with thrust (issue: "position IBKS, PID and IBS
//! each bring a 27 kg point-mass-with-thrust model to a 5 m step with the tilt limit respected").
//!
//! The model: `v̇ = g e3 − (T/m) R(η) e3` with the attitude following the angle command filter
//! of the attitude loop (an ideal inner loop) and the thrust following its command through the
//! rotor lag τ_m. The controllers assume m̂ (17 kg, the paper's mismatch, unless stated).

use nalgebra::Vector3;

use crate::cmd_filter::CommandFilter3;
use crate::gains::Gains;
use crate::ibs::ibs_accel;
use crate::math::{GRAVITY_M_S2, e3, quat_from_euler};
use crate::params::{ParamId, Params};
use crate::pid::Pid;
use crate::pos_ibks::{PosEstimate, PosRef, PositionIbks};
use crate::thrust_att::thrust_attitude;
use crate::timing::DT_S;

const TRUE_MASS_KG: f32 = 27.0;
const TAU_THRUST_S: f32 = 0.05;
const STEP_M: f32 = 5.0;

#[derive(Clone, Copy, Debug)]
enum Law {
    Ibks,
    Pid,
    Ibs,
}

struct Run {
    pos: std::vec::Vec<Vector3<f32>>,
    max_tilt_rad: f32,
}

/// Fly `law` toward `target` for `seconds` from hover at the origin, with the controllers
/// assuming `m_hat_kg`.
fn fly(law: Law, target: Vector3<f32>, m_hat_kg: f32, seconds: f32) -> Run {
    let mut p = Params::new();
    p.set(ParamId::PLB_MASS, m_hat_kg).unwrap();
    let g = Gains::from_params(&p);
    let mut angle_cf = CommandFilter3::new(Vector3::zeros());
    let mut ibks = PositionIbks::new(&Vector3::zeros());
    let mut pid = Pid::new();
    let (mut pos, mut vel) = (Vector3::<f32>::zeros(), Vector3::<f32>::zeros());
    // Start at the trim the controller believes in: thrust m̂ g.
    let mut thrust = m_hat_kg * GRAVITY_M_S2;
    let mut euler = Vector3::<f32>::zeros();
    let accel = |thrust: f32, euler: &Vector3<f32>| {
        GRAVITY_M_S2 * e3() - (thrust / TRUE_MASS_KG) * (quat_from_euler(euler) * e3())
    };
    let r = PosRef { pos_ned_m: target, ..Default::default() };
    let mut run = Run { pos: std::vec::Vec::new(), max_tilt_rad: 0.0 };
    let mut limited = false;
    for _ in 0..(seconds / DT_S) as usize {
        let a0 = accel(thrust, &euler);
        let at0 = -(thrust / m_hat_kg) * (quat_from_euler(&euler) * e3());
        let est =
            PosEstimate { pos_ned_m: pos, vel_ned_m_s: vel, acc_ned_m_s2: a0, spec_thrust_0_ned_m_s2: at0 };
        let f_d = match law {
            Law::Ibks => ibks.step(&est, &r, &g.ibks, &Vector3::repeat(1.0), DT_S).spec_thrust_cmd_ned_m_s2,
            Law::Pid => pid.step(&est, &r, &g.pid, limited, DT_S) - GRAVITY_M_S2 * e3(),
            Law::Ibs => ibs_accel(&est, &r, &g.ibs) - GRAVITY_M_S2 * e3(),
        };
        let r33 = (quat_from_euler(&euler) * e3()).z;
        let cmd = thrust_attitude(&f_d, 0.0, r33, &g.thrust);
        limited = cmd.tilt_limited || cmd.thrust_limited;
        // Ideal attitude loop: the attitude is the output of its angle command filter.
        euler = angle_cf.step(&cmd.euler_rad, &g.att.angle_cf, DT_S).value;
        run.max_tilt_rad = run
            .max_tilt_rad
            .max(euler.x.abs())
            .max(euler.y.abs())
            .max(cmd.euler_rad.x.abs())
            .max(cmd.euler_rad.y.abs());
        // Exact first-order thrust lag and semi-implicit Euler for the point mass.
        const SUB: usize = 10;
        let h = DT_S / SUB as f32;
        for _ in 0..SUB {
            thrust = cmd.thrust_n + (thrust - cmd.thrust_n) * libm::expf(-h / TAU_THRUST_S);
            vel += accel(thrust, &euler) * h;
            pos += vel * h;
        }
        run.pos.push(pos);
    }
    run
}

fn check_step(law: Law, axis: usize, m_hat_kg: f32, seconds: f32, tol_m: f32) {
    let mut target = Vector3::zeros();
    // z is down: a 5 m climb is z = −5.
    target[axis] = if axis == 2 { -STEP_M } else { STEP_M };
    let run = fly(law, target, m_hat_kg, seconds);
    let tilt_max = 30.0_f32.to_radians();
    assert!(run.max_tilt_rad <= tilt_max + 1e-5, "tilt {} deg", run.max_tilt_rad.to_degrees());
    let last = run.pos.last().copied().unwrap_or_default();
    let within = run.pos.iter().rposition(|p| (p - target).norm() > 0.02 * STEP_M).map_or(0, |i| i + 1);
    std::println!(
        "{:?} axis {axis} m_hat {m_hat_kg} kg: final error {:.3} m, inside 2 % from {:.2} s, max tilt {:.2}°",
        law,
        (last - target).norm(),
        within as f32 * DT_S,
        run.max_tilt_rad.to_degrees()
    );
    assert!((last - target).norm() < tol_m, "axis {axis}: ended at {last:?}, target {target:?}");
    let peak = run.pos.iter().map(|p| p[axis] * target[axis].signum()).fold(f32::MIN, f32::max);
    assert!(peak < 1.5 * STEP_M, "axis {axis}: peak {peak}");
}

#[test]
fn position_ibks_brings_27_kg_point_mass_to_5_m_steps_with_the_mass_mismatch() {
    for axis in 0..3 {
        check_step(Law::Ibks, axis, 17.0, 12.0, 0.05);
    }
}

#[test]
fn pid_brings_27_kg_point_mass_to_5_m_steps() {
    for axis in 0..2 {
        check_step(Law::Pid, axis, 27.0, 12.0, 0.1);
    }
    // With m̂ = 17 kg the vertical integrator must find the missing 10 kg, which takes longer.
    check_step(Law::Pid, 2, 17.0, 40.0, 0.1);
}

#[test]
fn ibs_brings_27_kg_point_mass_to_5_m_steps_when_it_knows_the_mass() {
    for axis in 0..3 {
        check_step(Law::Ibs, axis, 27.0, 12.0, 0.05);
    }
}

#[test]
fn ibs_without_integral_action_sags_by_the_predicted_bias() {
    // Sheet §2.5: the unknown 10 kg leaves a bias of (m_L/m̂) g / (1 + k_p k_s) below the target.
    let run = fly(Law::Ibs, Vector3::new(0.0, 0.0, -STEP_M), 17.0, 20.0);
    let (k_p, k_s) = (1.5, 3.0);
    let expected = (10.0 / 17.0) * GRAVITY_M_S2 / (1.0 + k_p * k_s);
    let z = run.pos.last().map(|p| p.z).unwrap_or(0.0);
    let sag = z - (-STEP_M);
    assert!((sag - expected).abs() < 0.02, "sag {sag} m, expected {expected} m");
}
