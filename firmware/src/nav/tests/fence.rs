//! The geofence checked on every target and on the vehicle's state, and RTL to the rally points.

use super::*;
use crate::nav::fence::{Fence, FenceKind, FenceViolation, RallyPoints};

/// A 40 m × 40 m inclusion square about home with a 5 m exclusion circle at (10, 10).
fn square_with_hole() -> Fence {
    let v = |n: f32, e: f32| Vector2::new(n, e);
    let mut f = Fence::new();
    f.push_polygon(FenceKind::Inclusion, &[v(-20.0, -20.0), v(20.0, -20.0), v(20.0, 20.0), v(-20.0, 20.0)])
        .unwrap();
    f.push_circle(FenceKind::Exclusion, v(10.0, 10.0), 5.0).unwrap();
    f
}

fn fenced(set: &[(ParamId, f32)]) -> Sim {
    let mut sim = Sim::with_params(set);
    sim.nav.load_fence(&square_with_hole());
    sim
}

#[test]
fn targets_outside_the_fence_are_refused_and_counted() {
    let mut sim = fenced(&[]);
    sim.airborne_at(5.0);
    let out = |v| Err(NavRefusal::TargetOutsideFence(v));
    assert_eq!(
        sim.nav.reposition(Vector3::new(30.0, 0.0, -5.0), None),
        out(FenceViolation::OutsideInclusion)
    );
    assert_eq!(
        sim.nav.reposition(Vector3::new(10.0, 12.0, -5.0), None),
        out(FenceViolation::InsideExclusion)
    );
    assert_eq!(sim.nav.reposition(Vector3::new(15.0, -15.0, -5.0), None), Ok(()));
    // Offboard positions: refused; velocities are bounded by the breach check instead.
    let sp = OffboardSetpoint::position(Vector3::new(0.0, 25.0, -5.0));
    assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), out(FenceViolation::OutsideInclusion));
    assert_eq!(sim.nav.set_offboard_setpoint(OffboardSetpoint::velocity(Vector3::x()), sim.now()), Ok(()));
    assert_eq!(sim.nav.stats().fence_refused, 3);
    // The refused setpoint did not become the offboard target.
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Ok(()));
    let o = sim.run_for(0.2);
    assert_eq!(o.mode, FlightMode::Offboard);

    // GF_MAX_HOR_DIST = 100 m and GF_MAX_VER_DIST = 50 m: a reposition 5 km away and a climb to
    // 200 m (issue 11) are refused; a takeoff above 50 m too.
    let mut sim = Sim::with_params(&[(ParamId::GF_MAX_HOR_DIST, 100.0), (ParamId::GF_MAX_VER_DIST, 50.0)]);
    sim.airborne_at(5.0);
    assert_eq!(sim.nav.reposition(Vector3::new(5000.0, 0.0, -5.0), None), out(FenceViolation::MaxHorizontal));
    assert_eq!(sim.nav.reposition(Vector3::new(0.0, 0.0, -200.0), None), out(FenceViolation::MaxVertical));
    assert_eq!(sim.nav.takeoff(Some(60.0)), out(FenceViolation::MaxVertical));
    assert_eq!(sim.nav.takeoff(Some(40.0)), Ok(()));
    assert_eq!(sim.nav.reposition(Vector3::new(99.0, 0.0, -49.0), None), Ok(()));
}

#[test]
fn a_mission_with_an_item_outside_is_refused_naming_the_item() {
    let mut sim = fenced(&[]);
    let inside = mission(&[MissionItem::Takeoff { alt_m: 5.0 }, wp(15.0, 0.0, 5.0), wp(0.0, -15.0, 5.0)]);
    assert_eq!(sim.nav.check_mission_fence(&inside), Ok(()));
    let outside = mission(&[MissionItem::Takeoff { alt_m: 5.0 }, wp(15.0, 0.0, 5.0), wp(0.0, 35.0, 5.0)]);
    assert_eq!(sim.nav.check_mission_fence(&outside), Err((2, FenceViolation::OutsideInclusion)));
    let land_in_hole = mission(&[MissionItem::Land { ne_m: Some(Vector2::new(10.0, 10.0)) }]);
    assert_eq!(sim.nav.check_mission_fence(&land_in_hole), Err((0, FenceViolation::InsideExclusion)));
    // A mission loaded before the fence cannot start.
    sim.nav.load_fence(&Fence::new());
    sim.nav.load_mission(&outside);
    sim.nav.load_fence(&square_with_hole());
    assert_eq!(
        sim.nav.set_mode(FlightMode::Mission, sim.now()),
        Err(NavRefusal::TargetOutsideFence(FenceViolation::OutsideInclusion))
    );
}

#[test]
fn arming_outside_the_fence_is_refused_unless_gf_action_is_none() {
    let mut sim = fenced(&[]);
    sim.p = Vector3::new(30.0, 0.0, 0.0);
    sim.step();
    assert_eq!(sim.nav.arm(sim.now()), Err(NavRefusal::OutsideFence(FenceViolation::OutsideInclusion)));
    assert!(NavRefusal::OutsideFence(FenceViolation::OutsideInclusion).is_prearm());
    let mut sim = fenced(&[(ParamId::GF_ACTION, 0.0)]);
    sim.p = Vector3::new(30.0, 0.0, 0.0);
    sim.step();
    assert_eq!(sim.nav.arm(sim.now()), Ok(()));
}

/// Fly offboard at `speed` m/s north from hover at 5 m toward the fence's north edge (20 m),
/// and return the time from the first state outside to the breach event and the mode then.
fn breach_reaction(set: &[(ParamId, f32)]) -> (f32, f32, FlightMode, Sim) {
    let mut sim = fenced(set);
    sim.airborne_at(5.0);
    let sp = OffboardSetpoint::velocity(Vector3::new(3.0, 0.0, 0.0));
    assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Ok(()));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Ok(()));
    let mut first_out = None;
    let mut breach = None;
    for _ in 0..2000 {
        if sim.t_us.is_multiple_of(50_000) {
            let _ = sim.nav.set_offboard_setpoint(sp, sim.now());
        }
        let t = sim.t_s();
        if first_out.is_none() && sim.p.x > 20.0 {
            first_out = Some(t);
        }
        let out = sim.step();
        if let Some(NavEvent::GeofenceBreach(v, _)) =
            out.events.iter().find(|e| matches!(e, NavEvent::GeofenceBreach(..)))
        {
            assert_eq!(*v, FenceViolation::OutsideInclusion);
            breach = Some((t, out.mode));
            break;
        }
    }
    let (t_breach, mode) = breach.expect("no breach");
    let t_out = first_out.expect("never left the fence");
    (t_out, t_breach, mode, sim)
}

#[test]
fn a_breach_is_acted_on_within_one_second_with_gf_action() {
    // GF_ACTION 2 (default): Hold in the same step that sees the vehicle outside.
    let (t_out, t_breach, mode, mut sim) = breach_reaction(&[]);
    std::println!("breach seen {:.3} s after the first state outside", t_breach - t_out);
    assert!(t_breach - t_out <= 1.0 && t_breach >= t_out, "reaction {} s", t_breach - t_out);
    assert!(t_breach - t_out < 0.011, "checked every step: {} s", t_breach - t_out);
    assert_eq!(mode, FlightMode::Hold);
    assert_eq!(sim.nav.fence_breach(), Some(FenceViolation::OutsideInclusion));
    // It stops near the edge (the stop point at 3 m/s, 1 m/s² is 4.5 m on, plus the vehicle's
    // lag behind the shaped stop: about 1 s at 3 m/s) and the breach is raised once.
    sim.run_for(10.0);
    assert!(sim.p.x < 20.0 + 4.5 + 3.5 && sim.v.norm() < 0.05, "stopped at {:?}", sim.p);
    let n = sim.events.iter().filter(|(_, e)| matches!(e, NavEvent::GeofenceBreach(..))).count();
    assert_eq!(n, 1);
    // Back inside clears it.
    assert_eq!(sim.nav.reposition(Vector3::new(10.0, -10.0, -5.0), None), Ok(()));
    sim.run_for(20.0);
    assert_eq!(sim.nav.fence_breach(), None);

    for (action, expected) in [(3.0, FlightMode::Rtl), (5.0, FlightMode::Land), (4.0, FlightMode::Land)] {
        let (t_out, t_breach, mode, _) = breach_reaction(&[(ParamId::GF_ACTION, action)]);
        assert!(t_breach - t_out <= 1.0, "GF_ACTION {action}: {} s", t_breach - t_out);
        assert_eq!(mode, expected, "GF_ACTION {action}");
    }
    let (_, _, mode, _) = breach_reaction(&[(ParamId::GF_ACTION, 1.0)]);
    assert_eq!(mode, FlightMode::Offboard, "warning only");
}

#[test]
fn a_gf_action_rtl_breach_lands_at_the_closest_rally_point() {
    let mut sim = fenced(&[(ParamId::GF_ACTION, 3.0)]);
    let mut rally = RallyPoints::new();
    rally.push(Vector3::new(15.0, -15.0, -5.0)).unwrap();
    rally.push(Vector3::new(-15.0, 15.0, -5.0)).unwrap();
    sim.nav.load_rally(&rally);
    sim.airborne_at(5.0);
    assert_eq!(sim.nav.reposition(Vector3::new(18.0, -5.0, -5.0), None), Ok(()));
    sim.run_for(20.0);
    let north = OffboardSetpoint::velocity(Vector3::x());
    assert_eq!(sim.nav.set_offboard_setpoint(north, sim.now()), Ok(()));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Ok(()));
    let mut rtl = false;
    for _ in 0..1000 {
        let _ = sim.nav.set_offboard_setpoint(north, sim.now());
        if sim.step().mode == FlightMode::Rtl {
            rtl = true;
            break;
        }
    }
    assert!(rtl, "no RTL on the breach");
    let out = sim.run_until(200.0, |s, _| !s.nav.is_armed());
    assert!(out.is_some(), "RTL did not land and disarm");
    let d = (sim.p.xy() - Vector2::new(15.0, -15.0)).norm();
    assert!(d < 0.2, "landed {d} m from the rally point, at {:?}", sim.p);
}

#[test]
fn rtl_lands_at_home_when_home_is_closer_than_every_rally_point() {
    let mut sim = Sim::with_params(&[]);
    let mut rally = RallyPoints::new();
    rally.push(Vector3::new(40.0, 0.0, -5.0)).unwrap();
    sim.nav.load_rally(&rally);
    sim.airborne_at(5.0);
    assert_eq!(sim.nav.reposition(Vector3::new(0.0, 15.0, -5.0), None), Ok(()));
    sim.run_for(20.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    assert!(sim.run_until(200.0, |s, _| !s.nav.is_armed()).is_some());
    assert!(sim.p.xy().norm() < 0.2, "landed at {:?}", sim.p);
    // From 30 m north the rally point (10 m away) is the closer: RTL lands there.
    let mut sim = Sim::with_params(&[]);
    sim.nav.load_rally(&rally);
    sim.airborne_at(5.0);
    assert_eq!(sim.nav.reposition(Vector3::new(30.0, 0.0, -5.0), None), Ok(()));
    sim.run_for(30.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    let mut max_alt: f32 = 0.0;
    assert!(
        sim.run_until(200.0, |s, _| {
            max_alt = max_alt.max(s.alt_m());
            !s.nav.is_armed()
        })
        .is_some()
    );
    assert!((sim.p.xy() - Vector2::new(40.0, 0.0)).norm() < 0.2, "landed at {:?}", sim.p);
    // The cone is about the destination: 10 m out at 45° is 10 m high.
    assert!(max_alt < 10.0 + 0.5, "climbed to {max_alt} m");
}
