//! The datalink-loss and battery failsafes in the closed loop of [`Sim`].

use super::*;
use crate::nav::failsafe::{BatteryLevel, Reaction};

const DLL_T_S: f32 = 10.0; // COM_DL_LOSS_T default (PX4)

/// Heartbeat once a second for `s` seconds; returns the time of the last heartbeat \[s\].
fn heartbeats(sim: &mut Sim, s: f32) -> f32 {
    let mut last = sim.t_s();
    for _ in 0..(s / DT_S) as usize {
        if sim.t_us.is_multiple_of(1_000_000) {
            sim.nav.gcs_heartbeat(sim.now());
            last = sim.t_s();
        }
        sim.step();
    }
    last
}

fn dll_event(sim: &Sim) -> Option<(f32, Failsafe)> {
    sim.events.iter().find_map(|(t, e)| match e {
        NavEvent::Failsafe(f @ Failsafe::DatalinkLoss(_)) => Some((*t, *f)),
        _ => None,
    })
}

#[test]
fn datalink_loss_in_hold_returns_within_com_dl_loss_t_and_regaining_it_does_not_undo_it() {
    let mut sim = Sim::new(NavConfig::default());
    sim.nav.gcs_heartbeat(sim.now());
    sim.airborne_at(3.0);
    let last = heartbeats(&mut sim, 5.0);
    sim.run_for(DLL_T_S - 0.1 - (sim.t_s() - last));
    assert_eq!(dll_event(&sim), None, "acted before COM_DL_LOSS_T");
    assert_eq!(sim.nav.mode(), FlightMode::Hold);
    sim.run_for(0.6);
    let (t, f) = dll_event(&sim).expect("no datalink failsafe");
    assert!(
        t - last >= DLL_T_S && t - last <= DLL_T_S + 0.5,
        "acted {} s after the last heartbeat",
        t - last
    );
    assert_eq!(f, Failsafe::DatalinkLoss(Reaction::Rtl));
    assert_eq!(sim.nav.mode(), FlightMode::Rtl);
    assert!(sim.nav.failsafe().is_some());
    assert_eq!(sim.nav.arm(sim.now()), Ok(()), "arming twice is still accepted");
    // Back: reported once, the vehicle keeps returning; the operator's mode change ends it.
    heartbeats(&mut sim, 2.0);
    let regained = sim.events.iter().filter(|(_, e)| *e == NavEvent::DatalinkRegained).count();
    assert_eq!(regained, 1);
    assert_eq!(sim.nav.mode(), FlightMode::Rtl);
    assert!(sim.nav.failsafe().is_some());
    assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()));
    assert_eq!(sim.nav.failsafe(), None);
    // One loss, one action.
    assert_eq!(sim.events.iter().filter(|(_, e)| matches!(e, NavEvent::Failsafe(_))).count(), 1);
}

#[test]
fn datalink_loss_is_ignored_when_disabled_excepted_on_the_ground_or_never_heard() {
    // NAV_DLL_ACT 0.
    let mut sim = Sim::with_params(&[(ParamId::NAV_DLL_ACT, 0.0)]);
    sim.nav.gcs_heartbeat(sim.now());
    sim.airborne_at(3.0);
    sim.run_for(2.0 * DLL_T_S);
    assert_eq!(dll_event(&sim), None);
    assert_eq!(sim.nav.mode(), FlightMode::Hold);
    // Hold excepted (COM_DLL_EXCEPT bit 1).
    let mut sim = Sim::with_params(&[(ParamId::COM_DLL_EXCEPT, 2.0)]);
    sim.nav.gcs_heartbeat(sim.now());
    sim.airborne_at(3.0);
    sim.run_for(2.0 * DLL_T_S);
    assert_eq!(dll_event(&sim), None);
    // ...but not Takeoff: a climb after the loss is acted on at once.
    assert_eq!(sim.nav.takeoff(Some(6.0)), Ok(()));
    sim.run_for(0.05);
    assert!(matches!(dll_event(&sim), Some((_, Failsafe::DatalinkLoss(Reaction::Rtl)))));
    // Armed on the ground and disarmed: never.
    let mut sim = Sim::with_params(&[(ParamId::COM_DISARM_PRFLT, -1.0)]);
    sim.nav.gcs_heartbeat(sim.now());
    sim.run_for(2.0 * DLL_T_S);
    sim.arm();
    sim.run_for(2.0 * DLL_T_S);
    assert!(sim.nav.is_armed() && sim.nav.is_landed());
    assert_eq!(dll_event(&sim), None);
    assert!(sim.nav.datalink_lost());
    // Never heard: never lost.
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(3.0);
    sim.run_for(2.0 * DLL_T_S);
    assert_eq!(dll_event(&sim), None);
    assert!(!sim.nav.datalink_lost());
}

#[test]
fn datalink_loss_in_a_mission_lands_with_nav_dll_act_land_unless_mission_is_excepted() {
    let items = [wp(0.0, 0.0, 5.0), wp(200.0, 0.0, 5.0)];
    for (except, acts) in [(0.0, true), (1.0, false)] {
        let mut sim = Sim::with_params(&[(ParamId::NAV_DLL_ACT, 3.0), (ParamId::COM_DLL_EXCEPT, except)]);
        sim.nav.load_mission(&mission(&items));
        sim.nav.gcs_heartbeat(sim.now());
        sim.arm();
        assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
        let last = heartbeats(&mut sim, 8.0);
        sim.run_for(DLL_T_S + 0.5 - (sim.t_s() - last));
        if acts {
            let (t, f) = dll_event(&sim).expect("no datalink failsafe in the mission");
            assert!(t - last <= DLL_T_S + 0.5);
            assert_eq!(f, Failsafe::DatalinkLoss(Reaction::Land));
            assert_eq!(sim.nav.mode(), FlightMode::Land);
        } else {
            assert_eq!(dll_event(&sim), None);
            assert_eq!(sim.nav.mode(), FlightMode::Mission);
        }
    }
}

/// Fly in Hold while the remaining fraction falls by `per_step` each period from `from`;
/// returns the fraction given at each battery event's step.
fn drain(sim: &mut Sim, from: f32, per_step: f32, steps: usize) -> Vec<(f32, Failsafe)> {
    let mut out = Vec::new();
    for k in 0..steps {
        let r = from - per_step * k as f32;
        sim.nav.set_battery_remaining(Some(r));
        let o = sim.step();
        for e in &o.events {
            if let NavEvent::Failsafe(f @ Failsafe::Battery(..)) = e {
                out.push((r, *f));
            }
        }
    }
    out
}

#[test]
fn battery_thresholds_warn_return_and_land_exactly_where_the_fraction_crosses_them() {
    let mut sim = Sim::new(NavConfig::default());
    sim.nav.set_battery_remaining(Some(0.30));
    sim.airborne_at(3.0);
    let fired = drain(&mut sim, 0.20, 0.0005, 360);
    let by_level =
        |l: BatteryLevel| fired.iter().find(|(_, f)| matches!(f, Failsafe::Battery(x, _) if *x == l));
    let (r_low, f_low) = *by_level(BatteryLevel::Low).expect("no low warning");
    let (r_crit, f_crit) = *by_level(BatteryLevel::Critical).expect("no critical");
    let (r_em, f_em) = *by_level(BatteryLevel::Emergency).expect("no emergency");
    // The first fraction below each threshold (steps of 0.0005).
    assert!((0.15 - 0.0005 - 1e-6..0.15).contains(&r_low), "{r_low}");
    assert!((0.07 - 0.0005 - 1e-6..0.07).contains(&r_crit), "{r_crit}");
    assert!((0.05 - 0.0005 - 1e-6..0.05).contains(&r_em), "{r_em}");
    // COM_LOW_BAT_ACT 3: warn, return at critical, land at emergency.
    assert_eq!(f_low, Failsafe::Battery(BatteryLevel::Low, Reaction::Warn));
    assert_eq!(f_crit, Failsafe::Battery(BatteryLevel::Critical, Reaction::Rtl));
    assert_eq!(f_em, Failsafe::Battery(BatteryLevel::Emergency, Reaction::Land));
    assert_eq!(fired.len(), 3, "each level once: {fired:?}");
    assert_eq!(sim.nav.mode(), FlightMode::Land);
    // In flight the level does not recover with the fraction (sag, estimate noise).
    sim.nav.set_battery_remaining(Some(0.5));
    sim.step();
    assert_eq!(sim.nav.battery_level(), BatteryLevel::Emergency);
}

#[test]
fn low_battery_only_warns_and_critical_lands_with_com_low_bat_act_land() {
    let mut sim = Sim::with_params(&[(ParamId::COM_LOW_BAT_ACT, 2.0)]);
    sim.airborne_at(3.0);
    let fired = drain(&mut sim, 0.16, 0.0005, 60);
    assert_eq!(fired.len(), 1);
    assert_eq!(sim.nav.mode(), FlightMode::Hold, "a warning changes nothing");
    assert_eq!(sim.nav.failsafe(), None, "low is not a failsafe in force");
    let fired = drain(&mut sim, 0.0701, 0.0002, 3);
    assert_eq!(fired, vec![(0.0699, Failsafe::Battery(BatteryLevel::Critical, Reaction::Land))]);
    assert_eq!(sim.nav.mode(), FlightMode::Land);
    // COM_LOW_BAT_ACT 0: warnings only, at every level.
    let mut sim = Sim::with_params(&[(ParamId::COM_LOW_BAT_ACT, 0.0)]);
    sim.airborne_at(3.0);
    let fired = drain(&mut sim, 0.16, 0.001, 150);
    assert_eq!(fired.len(), 3);
    assert!(fired.iter().all(|(_, f)| matches!(f, Failsafe::Battery(_, Reaction::Warn))));
    assert_eq!(sim.nav.mode(), FlightMode::Hold);
}

#[test]
fn a_critical_battery_refuses_arming_and_raises_nothing_on_the_ground() {
    let mut sim = Sim::new(NavConfig::default());
    sim.nav.set_battery_remaining(Some(0.06));
    sim.step();
    assert_eq!(sim.nav.battery_level(), BatteryLevel::Critical);
    assert_eq!(sim.nav.arm(sim.now()), Err(NavRefusal::FailsafeActive));
    assert!(sim.events.iter().all(|(_, e)| !matches!(e, NavEvent::Failsafe(_))));
    // A fresh pack: the level follows it while disarmed, and arming works.
    sim.nav.set_battery_remaining(Some(0.95));
    sim.step();
    assert_eq!(sim.nav.battery_level(), BatteryLevel::Ok);
    assert_eq!(sim.nav.arm(sim.now()), Ok(()));
}

#[test]
fn offboard_positions_below_home_are_refused_and_at_home_level_accepted() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(3.0);
    for z in [1e6, 5.0, 0.01] {
        let sp = OffboardSetpoint::position(Vector3::new(0.0, 0.0, z));
        assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Err(NavRefusal::BelowGround), "{z}");
    }
    let traj = OffboardSetpoint {
        vel_ned_m_s: Some(Vector3::new(0.0, 0.0, 1.0)),
        ..OffboardSetpoint::position(Vector3::new(0.0, 0.0, 2.0))
    };
    assert_eq!(sim.nav.set_offboard_setpoint(traj, sim.now()), Err(NavRefusal::BelowGround));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Err(NavRefusal::NoOffboardSetpoint));
    let ground = OffboardSetpoint::position(Vector3::new(0.0, 0.0, 0.0));
    assert_eq!(sim.nav.set_offboard_setpoint(ground, sim.now()), Ok(()));
    let down = OffboardSetpoint::velocity(Vector3::new(0.0, 0.0, 1.0));
    assert_eq!(sim.nav.set_offboard_setpoint(down, sim.now()), Ok(()), "a velocity is not a position");
    assert_eq!(sim.nav.stats().setpoints_refused, 4);
}
