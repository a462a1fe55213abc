//! Plant-level check that the swing damping adds damping: the vehicle holds its position while
//! the payload starts 15° out, and the pendulum's energy must decay at no less than a stated
//! rate with the damping on. The pendulum's own damping is zero in the plant (no drag by
//! default); without the damping IBKS leaves it swinging (its increment cancels the cable's
//! pull), while PID/IBS damp some through the vehicle's compliance (with a heavy payload on a
//! long cable more than with the damping: 1.31 against 0.92 1/s at 2 m, 15 kg; both far above
//! the bound).

use plumb_firmware::params::{ParamId, Params};
use plumb_firmware::{Controller, FlightCore, Inputs, Setpoint};
use plumb_hal::{Instant, Motors as _, NavSource as _};
use plumb_sitl::board::SimBoard;
use plumb_sitl::plant::{Plant, PlantParams};
use plumb_sitl::runner::{PERIOD_S, PLANT_SUBSTEPS};
use plumb_sitl::sensors::{SensorConfig, Sensors};

/// The payload's swing energy about the vehicle, per unit mass: ½ L² |q̇|² + g L (1 − cos α)
/// \[J/kg\].
fn swing_energy(plant: &Plant) -> f64 {
    let s = &plant.state;
    let l = plant.params.cable_m;
    let q_dot = s.cable_omega_ned_rad_s.cross(&s.cable_dir_ned);
    0.5 * l * l * q_dot.norm_squared() + 9.80665 * l * (1.0 - s.cable_dir_ned.z)
}

/// Hover with the payload started 15° out; returns the swing energy's e-folding rate \[1/s\]
/// fitted between the mean energy of the first and of the last of eight one-period windows.
fn decay_rate(controller: Controller, cable_m: f64, payload_kg: f64, damping: bool) -> f64 {
    decay_rate_with(controller, cable_m, payload_kg, damping, SensorConfig::default())
}

/// [`decay_rate`] with these sensors.
fn decay_rate_with(
    controller: Controller,
    cable_m: f64,
    payload_kg: f64,
    damping: bool,
    sensors: SensorConfig,
) -> f64 {
    let plant_params = PlantParams { payload_kg, cable_m, ..PlantParams::default() };
    let mut initial = Plant::hover_state(&plant_params, true);
    let a = 15f64.to_radians();
    initial.cable_dir_ned = nalgebra::Vector3::new(a.sin(), 0.0, a.cos());
    let plant = Plant::new(plant_params, initial).expect("valid plant");
    let mut params = Params::new();
    params.set(ParamId::PLB_CTRL, controller.param_value()).expect("controller");
    params.set(ParamId::PLB_SW_L, cable_m as f32).expect("cable");
    params.set(ParamId::PLB_SW_DAMP, if damping { 1.0 } else { 0.0 }).expect("damping");
    let mut core: Box<FlightCore> = Box::new(FlightCore::new(params));
    core.arm_in_hover();
    let mut board = SimBoard::new(plant, Sensors::new(sensors, 0));
    let period = 2.0 * std::f64::consts::PI / (9.80665 / cable_m).sqrt();
    let windows = 8;
    let steps = ((windows as f64 * period) / PERIOD_S).ceil() as u64;
    let per_window = steps / windows;
    let mut energy = vec![0.0; windows as usize];
    for k in 0..steps {
        let now = Instant::from_micros(k * 10_000);
        let _ = core.set_setpoint(Setpoint::default());
        board.set_time(now);
        let nav = board.read().expect("sim sensors");
        let out = core.step(&Inputs { nav }, now);
        board.write(&out.motors).expect("finite motor commands");
        board.advance(PLANT_SUBSTEPS, PERIOD_S / PLANT_SUBSTEPS as f64);
        let w = ((k / per_window) as usize).min(windows as usize - 1);
        energy[w] += swing_energy(&board.plant) / per_window as f64;
    }
    let span = (windows - 1) as f64 * period;
    (energy[0] / energy[windows as usize - 1]).ln() / span
}

#[test]
fn the_damping_takes_energy_out_of_the_pendulum_for_every_law() {
    // Stated rate: the swing energy falls by e at least every 2.2 pendulum periods (0.45 per
    // period; amplitude halves in about 3.1 periods) with damping, over 0.3–2 m cables and
    // 2–15 kg. With the ranges-grid gains (PLB_SW_KQ 0.6, PLB_SW_KR 0.07) the slowest is IBKS on
    // 0.3 m with 2 kg (0.56 per period; 0.54 with k_r 0.1): there IBKS alone damps the fast
    // pendulum faster (1.29 1/s without the damper, which stops its increment cancelling the
    // cable's pull), a case the damper gives away for the long cables it is needed on
    // (2 m: 1.9 per period against none). With 0.7/0.2 the slowest was IBKS on 2 m, 2 kg (0.47).
    for controller in [Controller::Pid, Controller::Ibs, Controller::Ibks, Controller::IbksSogp] {
        for (cable_m, payload_kg) in
            [(0.3, 2.0), (0.5, 10.0), (1.0, 5.0), (1.0, 15.0), (2.0, 2.0), (2.0, 15.0)]
        {
            let on = decay_rate(controller, cable_m, payload_kg, true);
            let off = decay_rate(controller, cable_m, payload_kg, false);
            let period = 2.0 * std::f64::consts::PI / (9.80665 / cable_m).sqrt();
            println!(
                "{:9} L {cable_m:.1} m, {payload_kg:4.1} kg: energy decay {on:.3} 1/s with damping ({:.2} per period), {off:.3} 1/s without",
                controller.name(),
                on * period,
            );
            assert!(on * period >= 0.45, "{controller:?} L {cable_m}: {on} 1/s");
            // IBKS damps nothing by itself once the cable is long (its increment cancels the
            // pull): there the damping must add at least 0.45 e-fold per period.
            if controller.law() == plumb_firmware::gains::PositionLaw::Ibks && cable_m >= 1.0 {
                assert!(on > off + 0.45 / period, "{controller:?} L {cable_m}: {on} vs {off}");
            }
        }
    }
}

#[test]
fn the_damping_still_damps_a_short_heavy_pendulum_through_three_periods_of_sensor_delay() {
    // 0.3 m and 15 kg: the fastest pendulum of the range (√(g/L) = 5.7 rad/s, faster with the
    // vehicle's own motion). 30 ms of delay on every sample put the rate term's push late
    // enough to pump energy in (17° of sustained swing on a 5 m step before the damper acted
    // on the swing carried forward by the sample's age: 0.15 e-fold per period for IBS then).
    // Stated rate: as without delay.
    let sensors = SensorConfig { delay_steps: 3, ..SensorConfig::default() };
    for controller in [Controller::Pid, Controller::Ibs, Controller::Ibks] {
        let on = decay_rate_with(controller, 0.3, 15.0, true, sensors);
        let period = 2.0 * std::f64::consts::PI / (9.80665f64 / 0.3).sqrt();
        println!(
            "{:9} 0.3 m, 15 kg, 30 ms delay: energy decay {on:.3} 1/s ({:.2} per period)",
            controller.name(),
            on * period
        );
        assert!(on * period >= 0.45, "{controller:?}: {on} 1/s");
    }
}
