//! The cases shared by the criterion benchmarks (`benches/core.rs`) and the callgrind
//! instruction counts (`benches/icount.rs`): the same inputs, so the two tables describe the same
//! work. The flight core's cases fly the canned flight ([`canned`]). (The MAVLink endpoint's
//! cases are `plumb-mavlink`'s own: `mavlink/benches`.)
#![allow(dead_code)] // Each bench target uses a subset.

#[path = "../../../bench/canned.rs"]
pub mod canned;

use nalgebra::{UnitQuaternion, Vector3};
use plumb_firmware::att_ibks::{AttEstimate, AttGains, AttitudeIbks};
use plumb_firmware::gains::Gains;
use plumb_firmware::gp_obs::{GP_INPUTS, GpStats};
use plumb_firmware::math::GRAVITY_M_S2;
use plumb_firmware::pos_ibks::{PosEstimate, PosRef};
use plumb_firmware::{Controller, FlightCore, Inputs, Params};

use canned::{CannedFlight, FullSogp};

/// A core of budget `N` for `c`, armed in hover, on the heap (three N = 100 GPs are ~480 KB).
pub fn armed_core<const N: usize>(c: Controller) -> Box<FlightCore<N>> {
    let mut core = Box::new(FlightCore::<N>::new(canned::params(c)));
    core.arm_in_hover();
    core
}

/// The canned flight flown by `c` in closed loop: the inputs of every period, in order. Replaying
/// them open loop into a fresh [`armed_core`] repeats the flight exactly (the step is
/// deterministic), so the benchmarks time the step alone, not the model.
pub fn flight_inputs<const N: usize>(c: Controller) -> Vec<Inputs> {
    fly::<N>(c).0
}

/// [`flight_inputs`], with the GP counters at the end of the flight and the largest position
/// error after the first setpoint step \[m\] (a sanity check that the flight is a flight).
pub fn fly<const N: usize>(c: Controller) -> (Vec<Inputs>, GpStats, f32) {
    let mut core = armed_core::<N>(c);
    let mut sim = CannedFlight::new(core.gains());
    let mut out = Vec::with_capacity(canned::STEPS);
    let mut gp = GpStats::default();
    let mut worst_err_m: f32 = 0.0;
    for k in 0..canned::STEPS {
        let sp = canned::setpoint(k);
        let _ = core.set_setpoint(sp);
        let inputs = sim.inputs();
        let o = core.step(&inputs, canned::time(k));
        gp = o.telemetry.gp;
        worst_err_m = worst_err_m.max((sim.pos_ned_m() - sp.pos.pos_ned_m).norm());
        out.push(inputs);
        sim.advance(&o.motors);
    }
    (out, gp, worst_err_m)
}

/// Fly `inputs` (from [`flight_inputs`]) on `core`, calling `each` around every step.
pub fn replay<const N: usize>(
    core: &mut FlightCore<N>,
    inputs: &[Inputs],
    mut each: impl FnMut(&mut dyn FnMut()),
) {
    for (k, i) in inputs.iter().enumerate() {
        let _ = core.set_setpoint(canned::setpoint(k));
        each(&mut || {
            std::hint::black_box(core.step(std::hint::black_box(i), canned::time(k)));
        });
    }
}

/// A full SOGP of budget `N` and its worst-case sample (see [`canned::fill_sogp`]).
pub fn full_sogp<const N: usize>() -> FullSogp<N> {
    let mut full = FullSogp { gp: canned::empty_sogp::<N>(), x: [0.0; GP_INPUTS], y: 0.0 };
    let mut scratch = canned::empty_sogp::<N>();
    canned::fill_sogp(&mut full, &mut scratch);
    full
}

/// Inputs of the attitude law at a moderate manoeuvre.
pub fn att_case() -> (AttitudeIbks, AttEstimate, Vector3<f32>, AttGains) {
    let g = Gains::from_params(&Params::new());
    let est = AttEstimate {
        euler_rad: Vector3::new(0.05, -0.08, 0.1),
        omega_frd_rad_s: Vector3::new(0.2, -0.1, 0.05),
        omega_dot_frd_rad_s2: Vector3::new(0.5, 0.3, -0.1),
        torque_0_frd_nm: Vector3::new(1.0, -2.0, 0.3),
        omega_0_frd_rad_s: Vector3::new(0.19, -0.11, 0.05),
    };
    let att = AttitudeIbks::new(&est.euler_rad);
    (att, est, Vector3::new(0.15, -0.2, 0.0), g.att)
}

/// Inputs of the position laws: 1 m off the setpoint, moving.
pub fn pos_case() -> (PosEstimate, PosRef, Gains) {
    let g = Gains::from_params(&Params::new());
    let est = PosEstimate {
        pos_ned_m: Vector3::new(1.0, -0.5, -0.2),
        vel_ned_m_s: Vector3::new(0.5, 0.1, -0.2),
        acc_ned_m_s2: Vector3::new(0.3, -0.1, 0.2),
        spec_thrust_0_ned_m_s2: Vector3::new(-0.4, 0.2, -GRAVITY_M_S2),
    };
    (est, PosRef::default(), g)
}

/// A tilted attitude, for the thrust/attitude conversion.
pub fn tilted() -> UnitQuaternion<f32> {
    UnitQuaternion::from_euler_angles(0.1, -0.05, 0.0)
}
