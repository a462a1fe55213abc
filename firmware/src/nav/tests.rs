//! The navigator closed around a simple kinematic vehicle: velocity follows the setpoint's
//! position error and feed-forward through a first-order lag, the thrust is what that
//! acceleration needs, and the ground at z = 0 stops it (with friction).

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use plumb_hal::Instant;
use proptest::prelude::*;
use std::vec;
use std::vec::Vec;

use super::*;
use crate::math::GRAVITY_M_S2;
use crate::params::{ParamId, Params};
use crate::timing::{DT_S, PERIOD_US};

/// Position error to velocity command \[s\].
const TAU_P_S: f32 = 0.5;
/// Velocity lag \[s\].
const TAU_V_S: f32 = 0.2;
/// Largest acceleration of the model \[m/s²\].
const A_MAX_M_S2: f32 = 8.0;

mod failsafes;

struct Sim {
    nav: Navigator,
    p: Vector3<f32>,
    v: Vector3<f32>,
    q: UnitQuaternion<f32>,
    thrust: f32,
    t_us: u64,
    /// Age of the navigation sample given to the navigator \[µs\].
    nav_age_us: u64,
    events: Vec<(f32, NavEvent)>,
    outputs: Vec<NavOutput>,
}

impl Sim {
    fn new(cfg: NavConfig) -> Self {
        Sim {
            nav: Navigator::new(cfg),
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            thrust: 0.0,
            t_us: 1_000_000,
            nav_age_us: 0,
            events: Vec::new(),
            outputs: Vec::new(),
        }
    }

    fn with_params(set: &[(ParamId, f32)]) -> Self {
        let mut p = Params::new();
        for &(id, v) in set {
            assert_eq!(p.set(id, v), Ok(()), "{id:?}");
        }
        Sim::new(NavConfig::from_params(&p))
    }

    fn now(&self) -> Instant {
        Instant::from_micros(self.t_us)
    }

    fn t_s(&self) -> f32 {
        self.t_us as f32 * 1e-6
    }

    fn state(&self) -> VehicleState {
        VehicleState {
            t_valid: Instant::from_micros(self.t_us - self.nav_age_us),
            pos_ned_m: self.p,
            vel_ned_m_s: self.v,
            q_frd_to_ned: self.q,
            thrust_hover_frac: self.thrust,
        }
    }

    fn alt_m(&self) -> f32 {
        -self.p.z
    }

    fn step(&mut self) -> NavOutput {
        let now = self.now();
        let out = self.nav.step(&self.state(), now);
        let t = self.t_s();
        self.events.extend(out.events.iter().map(|e| (t, *e)));
        self.advance(&out);
        self.t_us += PERIOD_US;
        self.outputs.push(out.clone());
        out
    }

    /// The vehicle model over one period.
    fn advance(&mut self, out: &NavOutput) {
        let sp = out.setpoint.pos;
        let a = if out.armed {
            let v_cmd = sp.vel_ned_m_s + (sp.pos_ned_m - self.p) / TAU_P_S;
            let a = (v_cmd - self.v) / TAU_V_S + sp.acc_ned_m_s2;
            let n = a.norm();
            if n > A_MAX_M_S2 { a * (A_MAX_M_S2 / n) } else { a }
        } else {
            GRAVITY_M_S2 * Vector3::z()
        };
        self.thrust = if out.armed { (1.0 - a.z / GRAVITY_M_S2).clamp(0.05, 2.0) } else { 0.0 };
        if self.p.z >= 0.0 && a.z >= 0.0 {
            // On the ground, pressed down: it holds the vehicle, friction stops it.
            self.p.z = 0.0;
            self.v = Vector3::zeros();
            return;
        }
        self.v += a * DT_S;
        self.p += self.v * DT_S;
        if self.p.z > 0.0 {
            self.p.z = 0.0;
            self.v = Vector3::zeros();
        }
    }

    fn run_until(&mut self, max_s: f32, mut done: impl FnMut(&Sim, &NavOutput) -> bool) -> Option<NavOutput> {
        for _ in 0..(max_s / DT_S) as usize {
            let out = self.step();
            if done(self, &out) {
                return Some(out);
            }
        }
        None
    }

    fn run_for(&mut self, s: f32) -> NavOutput {
        let mut last = self.step();
        for _ in 1..(s / DT_S) as usize {
            last = self.step();
        }
        last
    }

    fn event_time(&self, e: NavEvent) -> Option<f32> {
        self.events.iter().find(|(_, x)| *x == e).map(|(t, _)| *t)
    }

    fn reached(&self) -> Vec<u16> {
        self.events
            .iter()
            .filter_map(|(_, e)| match e {
                NavEvent::MissionItemReached(i) => Some(*i),
                _ => None,
            })
            .collect()
    }

    fn arm(&mut self) {
        self.step();
        assert_eq!(self.nav.arm(self.now()), Ok(()));
    }

    /// Arm, take off to `alt_m` and settle in Hold.
    fn airborne_at(&mut self, alt_m: f32) {
        self.arm();
        assert_eq!(self.nav.takeoff(Some(alt_m)), Ok(()));
        let out = self.run_until(60.0, |_, o| o.mode == FlightMode::Hold);
        assert!(out.is_some(), "takeoff did not finish");
        self.run_for(5.0);
    }
}

fn wp(x: f32, y: f32, alt: f32) -> MissionItem {
    MissionItem::Waypoint {
        pos_ned_m: Vector3::new(x, y, -alt),
        hold_s: 0.0,
        accept_radius_m: None,
        yaw_rad: None,
    }
}

fn mission(items: &[MissionItem]) -> Mission {
    let m = Mission::from_items(items);
    assert!(m.is_ok(), "{m:?}");
    m.unwrap_or_default()
}

// ----- pre-arm ---------------------------------------------------------------------------

#[test]
fn arm_is_refused_with_a_reason_until_the_checks_pass() {
    let mut sim = Sim::new(NavConfig::default());
    let r = sim.nav.arm(sim.now());
    assert_eq!(r, Err(NavRefusal::NoNavigation));
    assert_eq!(r.map_err(NavRefusal::reason), Err("PreArm: no navigation"));

    sim.step();
    let late = sim.now().add_micros(1_000_000);
    assert_eq!(sim.nav.arm(late), Err(NavRefusal::NavigationStale));

    sim.q = UnitQuaternion::from_euler_angles(0.0, 30f32.to_radians(), 0.0);
    sim.step();
    let r = sim.nav.arm(sim.now());
    assert_eq!(r.map_err(NavRefusal::reason), Err("PreArm: attitude not level"));
    sim.q = UnitQuaternion::from_euler_angles(0.05, -0.05, 2.0);
    sim.step();

    sim.nav.set_external_failsafe(true);
    assert_eq!(sim.nav.arm(sim.now()), Err(NavRefusal::FailsafeActive));
    sim.nav.set_external_failsafe(false);

    sim.nav.land();
    assert_eq!(sim.nav.arm(sim.now()), Err(NavRefusal::ModeNotArmable));
    assert!(NavRefusal::ModeNotArmable.is_prearm());
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Err(NavRefusal::NoMission));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Err(NavRefusal::NoOffboardSetpoint));
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Err(NavRefusal::NoHome));
    assert_eq!(sim.nav.takeoff(None), Err(NavRefusal::NotArmed));
    assert_eq!(sim.nav.mode(), FlightMode::Land);
    assert!(!sim.nav.is_armed());

    // Hold is always accepted on the ground; then arming passes.
    assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()));
    assert_eq!(sim.nav.arm(sim.now()), Ok(()));
    assert_eq!(sim.nav.arm(sim.now()), Ok(()), "arming twice is accepted");
    let out = sim.run_for(1.0);
    assert!(out.armed);
    assert_eq!(out.mode, FlightMode::Hold);
    assert_eq!(out.landed_state, LandedState::OnGround);
    assert!(sim.event_time(NavEvent::Armed).is_some());
    // Idle on the ground: the setpoint is below the vehicle, the vehicle does not move.
    assert!(out.setpoint.pos.pos_ned_m.z > sim.p.z + 1.0);
    assert_eq!(sim.p, Vector3::zeros());
    assert!((out.setpoint.yaw_rad - 2.0).abs() < 1e-3, "yaw kept at arming");
}

#[test]
fn armed_on_the_ground_without_takeoff_disarms_after_com_disarm_prflt() {
    let mut sim = Sim::new(NavConfig::default());
    sim.arm();
    let t_arm = sim.t_s();
    let out = sim.run_until(20.0, |_, o| !o.armed);
    assert!(out.is_some());
    let t = sim.event_time(NavEvent::Disarmed(DisarmReason::Preflight)).unwrap_or(f32::NAN);
    assert!((t - t_arm - 10.0).abs() < 0.03, "disarmed {} s after arming", t - t_arm);
    assert_eq!(sim.nav.mode(), FlightMode::Hold);
}

// ----- takeoff, land, RTL ----------------------------------------------------------------

#[test]
fn arm_then_takeoff_reaches_the_altitude_then_holds() {
    let mut sim = Sim::new(NavConfig::default());
    sim.arm();
    assert_eq!(sim.nav.takeoff(None), Ok(()), "NaN altitude: MIS_TAKEOFF_ALT");
    let mut states = Vec::new();
    let out = sim.run_until(30.0, |s, o| {
        if states.last() != Some(&o.landed_state) {
            states.push(o.landed_state);
        }
        assert!(-o.setpoint.pos.vel_ned_m_s.z <= s.nav.config().takeoff_speed_m_s * (1.0 + 1e-4));
        o.mode == FlightMode::Hold
    });
    assert!(out.is_some(), "no Hold after takeoff");
    assert_eq!(states, [LandedState::OnGround, LandedState::Takeoff, LandedState::InAir]);
    assert!(sim.event_time(NavEvent::Liftoff).is_some());
    assert!(sim.event_time(NavEvent::TakeoffComplete).is_some());
    let out = sim.run_for(10.0);
    assert_eq!(out.mode, FlightMode::Hold);
    assert_eq!(out.landed_state, LandedState::InAir);
    assert!((sim.alt_m() - 2.5).abs() < 0.02, "altitude {}", sim.alt_m());
    assert!(sim.p.xy().norm() < 1e-3);
    assert!(sim.v.norm() < 1e-3);
}

#[test]
fn land_detects_touchdown_then_disarms_after_com_disarm_land() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(4.0);
    assert_eq!(sim.nav.disarm(false), Err(NavRefusal::InAir));
    sim.nav.land();
    let mut saw_landing = false;
    let out = sim.run_until(60.0, |s, o| {
        saw_landing |= o.landed_state == LandedState::Landing;
        if o.landed_state == LandedState::Landing && s.alt_m() < s.nav.config().land_alt2_m {
            assert!(o.setpoint.pos.vel_ned_m_s.z <= s.nav.config().land_speed_m_s * (1.0 + 1e-4));
        }
        !o.armed
    });
    assert!(out.is_some(), "never disarmed");
    assert!(saw_landing);
    let t_down = sim.event_time(NavEvent::Touchdown).unwrap_or(f32::NAN);
    let t_off = sim.event_time(NavEvent::Disarmed(DisarmReason::Landed)).unwrap_or(f32::NAN);
    assert!((t_off - t_down - 2.0).abs() < 0.015, "disarmed {} s after touchdown", t_off - t_down);
    assert_eq!(sim.alt_m(), 0.0);
    let out = sim.run_for(0.5);
    assert_eq!(out.mode, FlightMode::Hold, "waits in Hold after the landing");
    assert_eq!(out.landed_state, LandedState::OnGround);
}

#[test]
fn rtl_climbs_returns_lands_and_disarms() {
    let mut sim = Sim::with_params(&[(ParamId::RTL_RETURN_ALT, 12.0)]);
    sim.airborne_at(4.0);
    let far = Vector3::new(25.0, -15.0, -4.0);
    assert_eq!(sim.nav.reposition(far, None), Ok(()));
    sim.run_for(40.0);
    assert!(sim.event_time(NavEvent::RepositionReached).is_some(), "reposition not reached");
    assert!((sim.p - far).norm() < 0.05);
    assert_eq!(sim.nav.mode(), FlightMode::Hold);

    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    let d0 = sim.p.xy().norm();
    let mut max_alt: f32 = 0.0;
    let out = sim.run_until(150.0, |s, _| {
        max_alt = max_alt.max(s.alt_m());
        // Home-ward only once at the return altitude.
        if s.p.xy().norm() < d0 - 1.0 && s.p.xy().norm() > 2.0 {
            assert!(s.alt_m() > 12.0 - 0.8 - 0.1, "returning at {} m", s.alt_m());
        }
        !s.nav.is_armed()
    });
    assert!(out.is_some(), "RTL did not end disarmed");
    assert!((max_alt - 12.0).abs() < 0.2, "max altitude {max_alt}");
    assert!(sim.p.xy().norm() < 0.1, "landed {} m from home", sim.p.xy().norm());
    assert!(sim.event_time(NavEvent::Disarmed(DisarmReason::Landed)).is_some());
    sim.step();
    assert_eq!(sim.nav.mode(), FlightMode::Hold);
}

#[test]
fn rtl_from_16_m_away_at_8_m_climbs_only_to_the_cone_and_lands_at_home() {
    // PX4 defaults: RTL_RETURN_ALT 60 m, RTL_CONE_ANG 45°: the cone is 16 m high 16 m out.
    let mut sim = Sim::with_params(&[]);
    sim.airborne_at(8.0);
    assert_eq!(sim.nav.reposition(Vector3::new(16.0, 0.0, -8.0), None), Ok(()));
    sim.run_for(20.0);
    assert!((sim.p.xy().norm() - 16.0).abs() < 0.1);
    let cone_alt_m = 16.0 / (45.0f32).to_radians().tan();
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    let mut max_alt: f32 = 0.0;
    let out = sim.run_until(120.0, |s, _| {
        max_alt = max_alt.max(s.alt_m());
        !s.nav.is_armed()
    });
    assert!(out.is_some(), "RTL did not end disarmed");
    assert!(max_alt <= cone_alt_m + 0.2 && max_alt > cone_alt_m - 0.5, "climbed to {max_alt} m");
    assert!(sim.p.xy().norm() < 0.1);
}

#[test]
fn rtl_from_high_up_comes_down_to_the_descend_altitude_before_landing() {
    let mut sim = Sim::with_params(&[(ParamId::RTL_DESCEND_ALT, 5.0)]);
    sim.airborne_at(12.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    // Over home, at 12 m: down to 5 m in the Return phase, then the landing.
    let mut saw_landing_above: Option<f32> = None;
    let out = sim.run_until(120.0, |s, o| {
        if o.landed_state == LandedState::Landing && saw_landing_above.is_none() {
            saw_landing_above = Some(s.alt_m());
        }
        !s.nav.is_armed()
    });
    assert!(out.is_some());
    let at = saw_landing_above.expect("no landing phase");
    assert!(at < 5.0 + 0.8, "landing started at {at} m");
}

#[test]
fn rtl_above_the_return_altitude_returns_at_the_current_altitude() {
    let mut sim = Sim::with_params(&[(ParamId::RTL_RETURN_ALT, 3.0)]);
    sim.airborne_at(6.0);
    assert_eq!(sim.nav.reposition(Vector3::new(10.0, 0.0, -6.0), None), Ok(()));
    sim.run_for(20.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    // Level all the way home, until the landing starts within NAV_ACC_RAD.
    sim.run_until(8.0, |s, _| {
        assert!((s.alt_m() - 6.0).abs() < 0.01, "{}", s.alt_m());
        s.p.xy().norm() < s.nav.config().accept_radius_m + 0.5
    });
}

// ----- hold, reposition, shaping ---------------------------------------------------------

#[test]
fn hold_brakes_smoothly_from_cruise_and_stays() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(5.0);
    assert_eq!(sim.nav.reposition(Vector3::new(200.0, 0.0, -5.0), None), Ok(()));
    sim.run_for(20.0);
    let cruise = sim.nav.cruise_speed_m_s();
    assert!((sim.v.x - cruise).abs() < 0.01, "at cruise: {}", sim.v.x);
    let before = sim.nav.setpoint().pos;
    assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()));
    let out = sim.step();
    assert!((out.setpoint.pos.acc_ned_m_s2 - before.acc_ned_m_s2).norm() < 0.05, "acceleration jump");
    let acc_max = sim.nav.config().acc_xy_m_s2;
    let mut prev_vx = out.setpoint.pos.vel_ned_m_s.x;
    sim.run_until(20.0, |_, o| {
        let r = o.setpoint.pos;
        assert!(r.acc_ned_m_s2.xy().norm() <= acc_max * (1.0 + 1e-3), "{:?}", r.acc_ned_m_s2);
        assert!(r.vel_ned_m_s.x <= prev_vx + 1e-5, "speeds up while braking");
        prev_vx = r.vel_ned_m_s.x;
        false
    });
    let x_stop = sim.p.x;
    let out = sim.run_for(10.0);
    assert!((sim.p.x - x_stop).abs() < 1e-3 && out.setpoint.pos.vel_ned_m_s.norm() < 1e-4);
    // Stopping distance: the setpoint filter's lag plus v²/2a.
    let expected = cruise * 2.0 / sim.nav.config().shaper_wn_rad_s + cruise * cruise / (2.0 * acc_max);
    assert!(
        (x_stop - before.pos_ned_m.x - expected).abs() < 0.5,
        "stopped {} m on",
        x_stop - before.pos_ned_m.x
    );
}

#[test]
fn shaped_setpoint_never_exceeds_cruise_and_its_feed_forward_is_consistent() {
    let mut sim = Sim::new(NavConfig::default());
    let items = [
        wp(15.0, 0.0, 5.0),
        wp(15.0, 15.0, 8.0),
        wp(-5.0, 5.0, 3.0),
        MissionItem::ChangeSpeed { speed_m_s: 1.2 },
        wp(0.0, 0.0, 3.0),
    ];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    let cfg = *sim.nav.config();
    let done = sim.run_until(200.0, |_, o| o.mission.state == MissionState::Complete);
    assert!(done.is_some());
    let change_at = sim.reached().contains(&2);
    assert!(change_at);
    let mut slow = false;
    for w in sim.outputs.windows(2) {
        let (a, b) = (w[0].setpoint.pos, w[1].setpoint.pos);
        let cruise = if slow { 1.2 } else { cfg.xy_cruise_m_s };
        assert!(
            b.vel_ned_m_s.xy().norm() <= cruise * (1.0 + 1e-4),
            "{} > {cruise}",
            b.vel_ned_m_s.xy().norm()
        );
        assert!(-b.vel_ned_m_s.z <= cfg.takeoff_speed_m_s.max(cfg.z_up_auto_m_s) * (1.0 + 1e-4));
        assert!(b.vel_ned_m_s.z <= cfg.z_dn_auto_m_s * (1.0 + 1e-4) + 1e-4);
        assert!(b.acc_ned_m_s2.xy().norm() <= cfg.acc_xy_m_s2 * (1.0 + 1e-3));
        // Semi-implicit Euler: the position difference is the velocity, the velocity
        // difference the acceleration (up to f32 rounding of positions of tens of metres).
        let v_fd = (b.pos_ned_m - a.pos_ned_m) / DT_S;
        assert!((v_fd - b.vel_ned_m_s).norm() < 2e-3, "{v_fd:?} vs {:?}", b.vel_ned_m_s);
        let a_fd = (b.vel_ned_m_s - a.vel_ned_m_s) / DT_S;
        assert!((a_fd - b.acc_ned_m_s2).norm() < 1e-3, "{a_fd:?} vs {:?}", b.acc_ned_m_s2);
        // Jerk: a step Δa ≤ 2 a_max of the path point becomes at most Δa·ω_n/e.
        let jerk_xy = ((b.acc_ned_m_s2 - a.acc_ned_m_s2) / DT_S).xy().norm();
        assert!(
            jerk_xy <= 2.0 * cfg.acc_xy_m_s2 * cfg.shaper_wn_rad_s / core::f32::consts::E * 1.05,
            "jerk {jerk_xy}"
        );
        // Speed changes once the ChangeSpeed item has passed and the path has slowed.
        if w[1].mission.current >= 4 && b.vel_ned_m_s.xy().norm() <= 1.2 {
            slow = true;
        }
    }
}

// ----- missions --------------------------------------------------------------------------

#[test]
fn mission_of_waypoints_is_flown_in_order_and_ends_holding() {
    let mut sim = Sim::new(NavConfig::default());
    let items = [
        wp(10.0, 0.0, 4.0),
        MissionItem::Waypoint {
            pos_ned_m: Vector3::new(10.0, 10.0, -6.0),
            hold_s: 2.0,
            accept_radius_m: Some(0.5),
            yaw_rad: Some(1.0),
        },
        wp(0.0, 10.0, 6.0),
    ];
    sim.nav.load_mission(&mission(&items));
    sim.step();
    assert_eq!(sim.nav.mission_progress().state, MissionState::NotStarted);
    sim.arm();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    let mut closest = [f32::INFINITY; 3];
    let mut saw_takeoff = false;
    let out = sim.run_until(120.0, |s, o| {
        for (c, it) in closest.iter_mut().zip(&items) {
            if let MissionItem::Waypoint { pos_ned_m, .. } = it {
                *c = c.min((s.p - pos_ned_m).norm());
            }
        }
        saw_takeoff |= o.landed_state == LandedState::Takeoff;
        o.mission.state == MissionState::Complete
    });
    assert!(out.is_some(), "mission did not complete");
    assert!(saw_takeoff, "started on the ground: takes off first");
    assert_eq!(sim.reached(), [0, 1, 2]);
    let currents: Vec<u16> = sim
        .events
        .iter()
        .filter_map(|(_, e)| if let NavEvent::MissionCurrent(i) = e { Some(*i) } else { None })
        .collect();
    assert_eq!(currents, [0, 0, 1, 2]);
    assert!(closest[1] < 0.5 + 0.8, "waypoint 1 missed by {}", closest[1]);
    // The hold at item 1: item 2 becomes current at least 2 s after item 1 is reached.
    let t1 = sim.event_time(NavEvent::MissionItemReached(1)).unwrap_or(f32::NAN);
    let t2 = sim.event_time(NavEvent::MissionCurrent(2)).unwrap_or(f32::NAN);
    assert!(t2 - t1 >= 2.0 - 1e-3, "held {} s", t2 - t1);
    assert!(sim.event_time(NavEvent::MissionComplete).is_some());
    // Then it loiters at the last point, armed, in AUTO.MISSION with state COMPLETE (as PX4).
    let out = sim.run_for(15.0);
    assert!(out.armed);
    assert_eq!(out.mode, FlightMode::Mission);
    assert_eq!(out.mission, MissionProgress { current: 2, total: 3, state: MissionState::Complete });
    assert!((sim.p - Vector3::new(0.0, 10.0, -6.0)).norm() < 0.05, "{:?}", sim.p);
    assert!((out.setpoint.yaw_rad - 1.0).abs() < 1e-6);
    let p = sim.p;
    sim.run_for(5.0);
    assert!((sim.p - p).norm() < 1e-3, "drifts while holding");
}

#[test]
fn mission_ending_in_land_ends_disarmed() {
    let mut sim = Sim::new(NavConfig::default());
    let items = [
        MissionItem::Takeoff { alt_m: 5.0 },
        wp(8.0, 4.0, 5.0),
        MissionItem::LoiterTime { time_s: 1.0, pos_ned_m: None },
        MissionItem::Land { ne_m: Some(Vector2::new(8.0, 0.0)) },
    ];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    let out = sim.run_until(120.0, |_, o| !o.armed);
    assert!(out.is_some(), "mission did not end disarmed");
    assert_eq!(sim.reached(), [0, 1, 2, 3]);
    assert!((sim.p.xy() - Vector2::new(8.0, 0.0)).norm() < 0.1);
    assert!(sim.event_time(NavEvent::Disarmed(DisarmReason::Landed)).is_some());
    let out = sim.run_for(1.0);
    assert_eq!(out.mission.state, MissionState::Complete);
    assert_eq!(out.mode, FlightMode::Hold);
    // Starting it again on the ground restarts it from item 0.
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    assert_eq!(sim.nav.mission_progress().current, 0);
    assert_eq!(sim.nav.mission_progress().state, MissionState::NotStarted);
}

#[test]
fn mission_return_to_launch_item_hands_over_to_rtl() {
    let mut sim = Sim::with_params(&[(ParamId::RTL_RETURN_ALT, 5.0)]);
    let items = [wp(6.0, 0.0, 4.0), MissionItem::ReturnToLaunch];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    let out = sim.run_until(60.0, |_, o| o.mode == FlightMode::Rtl);
    assert!(out.is_some());
    assert_eq!(sim.nav.mission_progress().state, MissionState::Complete);
    assert!(sim.run_until(120.0, |_, o| !o.armed).is_some());
    assert!(sim.p.xy().norm() < 0.1);
    assert_eq!(sim.reached(), [0]);
}

#[test]
fn leaving_a_mission_pauses_it_and_mission_mode_resumes_it() {
    let mut sim = Sim::new(NavConfig::default());
    let items = [wp(30.0, 0.0, 4.0), wp(30.0, 10.0, 4.0)];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    sim.run_for(10.0);
    assert_eq!(sim.nav.mission_progress().state, MissionState::Active);
    assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()));
    sim.run_for(10.0);
    assert_eq!(sim.nav.mission_progress().state, MissionState::Paused);
    assert_eq!(sim.reached(), Vec::<u16>::new());
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    assert!(sim.run_until(90.0, |_, o| o.mission.state == MissionState::Complete).is_some());
    assert_eq!(sim.reached(), [0, 1]);
    assert_eq!(sim.nav.set_current_mission_item(2), Err(ItemError::Sequence));
}

#[test]
fn hold_is_always_accepted_while_landed_and_disarmed() {
    let mut sim = Sim::new(NavConfig::default());
    sim.nav.load_mission(&mission(&[wp(1.0, 0.0, 2.0)]));
    sim.arm();
    assert_eq!(sim.nav.disarm(false), Ok(()));
    sim.step();
    for mode in [FlightMode::Mission, FlightMode::Rtl, FlightMode::Land, FlightMode::Takeoff] {
        assert_eq!(sim.nav.set_mode(mode, sim.now()), Ok(()), "{mode:?}");
        sim.step();
        assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()), "Hold from {mode:?}");
        assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()), "again");
        sim.step();
        assert_eq!(sim.nav.mode(), FlightMode::Hold);
    }
}

// ----- offboard --------------------------------------------------------------------------

#[test]
fn offboard_is_refused_without_setpoints_accepted_with_them_and_falls_back_to_hold_on_loss() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(3.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Err(NavRefusal::NoOffboardSetpoint));
    let bad = OffboardSetpoint::position(Vector3::new(f32::NAN, 0.0, -3.0));
    assert_eq!(sim.nav.set_offboard_setpoint(bad, sim.now()), Err(NavRefusal::InvalidArgument));
    assert_eq!(
        sim.nav.set_offboard_setpoint(OffboardSetpoint::default(), sim.now()),
        Err(NavRefusal::InvalidArgument)
    );

    // A stream at 20 Hz of a position 4 m north.
    let target = Vector3::new(4.0, 0.0, -3.0);
    let sp = OffboardSetpoint::position(target);
    assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Ok(()));
    sim.run_for(0.6);
    assert_eq!(
        sim.nav.set_mode(FlightMode::Offboard, sim.now()),
        Err(NavRefusal::NoOffboardSetpoint),
        "stale"
    );
    assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Ok(()));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Ok(()));
    for _ in 0..200 {
        if sim.t_us.is_multiple_of(50_000) {
            assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Ok(()));
        }
        let out = sim.step();
        assert_eq!(out.mode, FlightMode::Offboard);
    }
    for _ in 0..1000 {
        if sim.t_us.is_multiple_of(50_000) {
            let _ = sim.nav.set_offboard_setpoint(sp, sim.now());
        }
        sim.step();
    }
    assert!((sim.p - target).norm() < 0.01, "{:?}", sim.p);

    // A velocity setpoint, then the stream stops.
    let vel = OffboardSetpoint::velocity(Vector3::new(0.0, 1.0, 0.0));
    assert_eq!(sim.nav.set_offboard_setpoint(vel, sim.now()), Ok(()));
    let t_last = sim.t_s();
    let out = sim.run_until(5.0, |_, o| o.mode == FlightMode::Hold);
    assert!(out.is_some(), "no fallback to Hold");
    let t_hold = sim.event_time(NavEvent::Failsafe(Failsafe::OffboardLoss)).unwrap_or(f32::NAN);
    assert!((t_hold - t_last - 1.0).abs() < 0.015, "fell back after {} s", t_hold - t_last);
    assert_eq!(sim.nav.failsafe(), Some(Failsafe::OffboardLoss));
    assert!(sim.v.y > 0.2, "was flying east at the loss: {}", sim.v.y);
    // Hold stops it smoothly; choosing a mode clears the failsafe.
    sim.run_for(10.0);
    assert!(sim.v.norm() < 1e-3);
    assert_eq!(sim.nav.set_mode(FlightMode::Land, sim.now()), Ok(()));
    assert_eq!(sim.nav.failsafe(), None);
}

#[test]
fn offboard_trajectory_with_feed_forward_is_passed_through() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(3.0);
    let sp = OffboardSetpoint {
        pos_ned_m: Some(Vector3::new(1.0, 2.0, -3.0)),
        vel_ned_m_s: Some(Vector3::new(0.5, 0.0, 0.0)),
        acc_ned_m_s2: None,
        yaw_rad: Some(0.5),
    };
    assert_eq!(sim.nav.set_offboard_setpoint(sp, sim.now()), Ok(()));
    assert_eq!(sim.nav.set_mode(FlightMode::Offboard, sim.now()), Ok(()));
    let out = sim.step();
    assert_eq!(out.setpoint.pos.pos_ned_m, Vector3::new(1.0, 2.0, -3.0));
    assert_eq!(out.setpoint.pos.vel_ned_m_s, Vector3::new(0.5, 0.0, 0.0));
    assert_eq!(out.setpoint.yaw_rad, 0.5);
}

#[test]
fn repeated_mode_requests_do_not_restart_the_mode() {
    // Away from home (over home RTL does not climb) and without the cone: RTL climbs to 8 m.
    let mut sim = Sim::with_params(&[(ParamId::RTL_RETURN_ALT, 8.0), (ParamId::RTL_CONE_ANG, 0.0)]);
    sim.airborne_at(3.0);
    assert_eq!(sim.nav.reposition(Vector3::new(10.0, 0.0, -3.0), None), Ok(()));
    sim.run_for(15.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
    sim.run_for(3.0);
    let alt = sim.alt_m();
    // MAVSDK sends DO_SET_MODE up to four times.
    for _ in 0..4 {
        assert_eq!(sim.nav.set_mode(FlightMode::Rtl, sim.now()), Ok(()));
        sim.step();
    }
    sim.run_for(1.0);
    assert!(sim.alt_m() > alt, "still climbing: {} then {}", alt, sim.alt_m());
    let changes = sim.events.iter().filter(|(_, e)| *e == NavEvent::ModeChanged(FlightMode::Rtl)).count();
    assert_eq!(changes, 1);
}

#[test]
fn navigation_loss_in_the_air_raises_a_failsafe_and_lands() {
    let mut sim = Sim::new(NavConfig::default());
    sim.airborne_at(3.0);
    let held = *sim.nav.setpoint();
    sim.nav_age_us = 200_000;
    let out = sim.run_for(0.4);
    assert_eq!(out.setpoint, held, "the setpoint is held while navigation is invalid");
    assert_eq!(out.mode, FlightMode::Hold);
    let out = sim.run_for(0.2);
    assert_eq!(out.mode, FlightMode::Land);
    assert_eq!(out.failsafe, Some(Failsafe::NavigationLoss));
    assert!(sim.nav.stats().nav_invalid >= 60);
    // Navigation back: the landing goes on and ends disarmed; arming is then possible again.
    sim.nav_age_us = 0;
    assert!(sim.run_until(30.0, |_, o| !o.armed).is_some());
    assert_eq!(sim.nav.failsafe(), None);
    sim.step();
    assert_eq!(sim.nav.arm(sim.now()), Ok(()));
}

// ----- determinism and robustness --------------------------------------------------------

fn scripted_flight() -> Vec<NavOutput> {
    let mut sim = Sim::new(NavConfig::default());
    let items =
        [wp(5.0, 5.0, 3.0), MissionItem::LoiterTime { time_s: 1.0, pos_ned_m: None }, wp(0.0, 5.0, 3.0)];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    let _ = sim.nav.start_mission(0, sim.now());
    sim.run_for(30.0);
    sim.nav.land();
    sim.run_for(20.0);
    sim.outputs
}

#[test]
fn same_inputs_give_identical_outputs() {
    let a = scripted_flight();
    let b = scripted_flight();
    assert_eq!(a.len(), b.len());
    assert!(a == b, "two runs differ");
    assert!(a.iter().any(|o| o.landed_state == LandedState::InAir));
}

#[derive(Debug, Clone)]
enum Op {
    Step { pos: [f32; 3], vel: [f32; 3], q: [f32; 4], thrust: f32, age_us: u64, dt_us: u64 },
    Arm,
    Disarm(bool),
    Mode(usize),
    Takeoff(Option<f32>),
    Land,
    Reposition([f32; 3], Option<f32>),
    Speed(Option<f32>),
    Offboard([Option<[f32; 3]>; 3], Option<f32>),
    StartMission(u16),
    SetCurrent(u16),
    Load(Vec<MissionItem>),
}

fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        6 => -20.0f32..20.0,
        1 => proptest::num::f32::ANY,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(-1.0e30f32),
    ]
}

fn any_v3() -> impl Strategy<Value = [f32; 3]> {
    [any_f32(), any_f32(), any_f32()]
}

fn any_item() -> impl Strategy<Value = MissionItem> {
    prop_oneof![
        (any_v3(), any_f32()).prop_map(|(p, h)| MissionItem::Waypoint {
            pos_ned_m: Vector3::from(p),
            hold_s: h,
            accept_radius_m: None,
            yaw_rad: None
        }),
        any_f32().prop_map(|a| MissionItem::Takeoff { alt_m: a }),
        Just(MissionItem::Land { ne_m: None }),
        Just(MissionItem::ReturnToLaunch),
        any_f32().prop_map(|s| MissionItem::ChangeSpeed { speed_m_s: s }),
        (any_f32(), proptest::option::of(any_v3()))
            .prop_map(|(t, p)| MissionItem::LoiterTime { time_s: t, pos_ned_m: p.map(Vector3::from) }),
    ]
}

fn any_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        12 => (any_v3(), any_v3(), [any_f32(), any_f32(), any_f32(), any_f32()], any_f32(), 0u64..50_000, 0u64..2_000_000)
            .prop_map(|(pos, vel, q, thrust, age_us, dt_us)| Op::Step { pos, vel, q, thrust, age_us, dt_us: dt_us % 40_000 }),
        1 => Just(Op::Arm),
        1 => any::<bool>().prop_map(Op::Disarm),
        1 => (0usize..6).prop_map(Op::Mode),
        1 => proptest::option::of(any_f32()).prop_map(Op::Takeoff),
        1 => Just(Op::Land),
        1 => (any_v3(), proptest::option::of(any_f32())).prop_map(|(p, y)| Op::Reposition(p, y)),
        1 => proptest::option::of(any_f32()).prop_map(Op::Speed),
        1 => ([proptest::option::of(any_v3()), proptest::option::of(any_v3()), proptest::option::of(any_v3())],
              proptest::option::of(any_f32())).prop_map(|(v, y)| Op::Offboard(v, y)),
        1 => (0u16..8).prop_map(Op::StartMission),
        1 => (0u16..8).prop_map(Op::SetCurrent),
        1 => proptest::collection::vec(any_item(), 0..6).prop_map(Op::Load),
    ]
}

proptest! {
    #[test]
    fn arbitrary_inputs_never_panic_and_the_setpoint_stays_finite(
        ops in proptest::collection::vec(any_op(), 1..300),
    ) {
        let mut nav = Navigator::default();
        let mut t_us: u64 = 1_000_000;
        for op in ops {
            let now = Instant::from_micros(t_us);
            match op {
                Op::Step { pos, vel, q, thrust, age_us, dt_us } => {
                    let quat = nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]);
                    let vs = VehicleState {
                        t_valid: Instant::from_micros(t_us.saturating_sub(age_us)),
                        pos_ned_m: Vector3::from(pos),
                        vel_ned_m_s: Vector3::from(vel),
                        q_frd_to_ned: UnitQuaternion::new_unchecked(quat),
                        thrust_hover_frac: thrust,
                    };
                    let out = nav.step(&vs, now);
                    let r = out.setpoint.pos;
                    prop_assert!(r.pos_ned_m.iter().chain(r.vel_ned_m_s.iter()).chain(r.acc_ned_m_s2.iter())
                        .all(|x| x.is_finite()), "{:?}", out.setpoint);
                    prop_assert!(out.setpoint.yaw_rad.is_finite());
                    t_us += PERIOD_US + dt_us;
                }
                Op::Arm => { let _ = nav.arm(now); }
                Op::Disarm(f) => { let _ = nav.disarm(f); }
                Op::Mode(i) => { let _ = nav.set_mode(FlightMode::ALL[i], now); }
                Op::Takeoff(a) => { let _ = nav.takeoff(a); }
                Op::Land => nav.land(),
                Op::Reposition(p, y) => { let _ = nav.reposition(Vector3::from(p), y); }
                Op::Speed(s) => { let _ = nav.change_speed(s); }
                Op::Offboard([p, v, a], y) => {
                    let sp = OffboardSetpoint {
                        pos_ned_m: p.map(Vector3::from),
                        vel_ned_m_s: v.map(Vector3::from),
                        acc_ned_m_s2: a.map(Vector3::from),
                        yaw_rad: y,
                    };
                    let _ = nav.set_offboard_setpoint(sp, now);
                }
                Op::StartMission(k) => { let _ = nav.start_mission(k, now); }
                Op::SetCurrent(k) => { let _ = nav.set_current_mission_item(k); }
                Op::Load(items) => {
                    let mut m = Mission::new();
                    for it in items {
                        let _ = m.push(it);
                    }
                    nav.load_mission(&m);
                }
            }
            let p = nav.mission_progress();
            prop_assert!(p.total as usize <= MISSION_CAPACITY);
            prop_assert!(p.total == 0 || p.current < p.total);
        }
    }
}

/// The geofence and the rally points in flight (`tests/fence.rs`).
mod fence;
// ----- sprayer and jumps -----------------------------------------------------------------

#[test]
fn spray_is_on_only_between_its_on_and_off_items_in_the_air() {
    let mut sim = Sim::new(NavConfig::default());
    // Leg 1 (0,0)→(10,0) dry, leg 2 (10,0)→(10,10) sprayed, leg 3 back to (0,10) dry.
    let items = [
        wp(10.0, 0.0, 4.0),
        MissionItem::Spray { on: true },
        wp(10.0, 10.0, 4.0),
        MissionItem::Spray { on: false },
        wp(0.0, 10.0, 4.0),
    ];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert!(!sim.nav.spray_on(), "armed on the ground");
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    let done = sim.run_until(150.0, |_, o| o.mission.state == MissionState::Complete);
    assert!(done.is_some(), "mission did not complete");
    // Whenever the sprayer was on, item 2 (the end of leg 2) was the current item.
    let cfg = NavConfig::default();
    let sprayed: Vec<&NavOutput> = sim.outputs.iter().filter(|o| o.spray_on).collect();
    assert!(!sprayed.is_empty(), "never sprayed");
    for o in &sprayed {
        assert_eq!(o.mission.current, 2, "sprayed on item {}", o.mission.current);
        assert!(o.armed && o.mode == FlightMode::Mission);
    }
    // On from item 1 (reached (10,0)) until item 3 (reached (10,10)): the time it took to fly
    // 10 m at no more than the cruise speed.
    let on_s = sprayed.len() as f32 * DT_S;
    assert!(on_s >= 10.0 / cfg.xy_cruise_m_s - 2.0 * cfg.accept_radius_m / cfg.xy_cruise_m_s, "{on_s}");
    let last = sim.outputs.last().map(|o| o.spray_on);
    assert_eq!(last, Some(false));
}

#[test]
fn spray_stops_when_the_mission_is_left_and_resumes_with_it() {
    let mut sim = Sim::new(NavConfig::default());
    let items = [MissionItem::Spray { on: true }, wp(30.0, 0.0, 4.0), MissionItem::Spray { on: false }];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    // The implicit takeoff: the spray item is passed, but on the ground nothing sprays.
    let first = sim.run_until(20.0, |_, o| o.spray_on);
    assert!(
        first.is_some_and(|o| o.landed_state == LandedState::InAir || o.landed_state == LandedState::Takeoff)
    );
    assert!(sim.alt_m() > 0.0);
    assert_eq!(sim.nav.set_mode(FlightMode::Hold, sim.now()), Ok(()));
    assert!(!sim.step().spray_on, "Hold sprays");
    assert_eq!(sim.nav.set_mode(FlightMode::Mission, sim.now()), Ok(()));
    assert!(sim.step().spray_on, "the resumed mission does not spray");
    assert!(sim.run_until(60.0, |_, o| o.mission.state == MissionState::Complete).is_some());
    assert!(!sim.step().spray_on);
}

#[test]
fn jump_repeats_the_items_from_its_target_then_continues() {
    let mut sim = Sim::new(NavConfig::default());
    // 0: A, 1: B, 2: jump to 0 twice, 3: C  →  A B A B A B C, as PX4 flies DO_JUMP.
    let items =
        [wp(5.0, 0.0, 3.0), wp(5.0, 5.0, 3.0), MissionItem::Jump { target: 0, repeat: 2 }, wp(0.0, 5.0, 3.0)];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    assert!(sim.run_until(200.0, |_, o| o.mission.state == MissionState::Complete).is_some());
    assert_eq!(sim.reached(), [0, 1, 0, 1, 0, 1, 3]);
    // A restart (after landing or a reload) starts with fresh counters.
    sim.nav.load_mission(&mission(&items));
    sim.events.clear();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    assert!(sim.run_until(200.0, |_, o| o.mission.state == MissionState::Complete).is_some());
    assert_eq!(sim.reached(), [0, 1, 0, 1, 0, 1, 3]);
}

#[test]
fn jumps_between_do_items_only_end_without_flying() {
    // Two jumps chasing each other over no navigation item: bounded by their counters, and
    // done across periods without a runaway loop.
    let mut sim = Sim::new(NavConfig::default());
    let items = [
        MissionItem::Jump { target: 1, repeat: 1000 },
        MissionItem::Jump { target: 0, repeat: 1000 },
        wp(0.0, 0.0, 2.0),
    ];
    sim.nav.load_mission(&mission(&items));
    sim.arm();
    assert_eq!(sim.nav.start_mission(0, sim.now()), Ok(()));
    assert!(sim.run_until(60.0, |_, o| o.mission.state == MissionState::Complete).is_some());
    assert_eq!(sim.reached(), [2]);
}

#[test]
fn jumps_are_refused_beyond_the_mission_onto_themselves_or_too_many() {
    let a = wp(1.0, 0.0, 2.0);
    let j = |target, repeat| MissionItem::Jump { target, repeat };
    assert_eq!(Mission::from_items(&[a, j(2, 1)]).err(), Some((1, ItemError::JumpTarget)));
    assert_eq!(Mission::from_items(&[a, j(1, 1)]).err(), Some((1, ItemError::JumpTarget)));
    assert_eq!(Mission::from_items(&[a, j(0, MAX_JUMP_REPEAT + 1)]).err(), Some((1, ItemError::JumpRepeat)));
    let mut many = vec![a];
    many.extend(core::iter::repeat_n(j(0, 1), MAX_JUMPS + 1));
    assert_eq!(Mission::from_items(&many).err(), Some((MAX_JUMPS + 1, ItemError::TooManyJumps)));
    assert!(Mission::from_items(&many[..=MAX_JUMPS]).is_ok());
}
