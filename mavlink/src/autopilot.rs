//! The autopilot: the flight core, the navigator and the MAVLink endpoint in one 100 Hz step.
//!
//! A board (or the SITL) does three things per period: hands over the bytes each link received
//! ([`Autopilot::receive`]), runs [`Autopilot::step`] with the navigation sample (motor commands
//! out), and sends what [`Autopilot::transmit`] produces. Everything here is glue: the
//! navigator decides modes, missions and setpoints ([`plumb_firmware::nav`]), the core flies the setpoint
//! ([`plumb_firmware::flight`]), and the endpoint speaks the protocol; this module maps between
//! their types and units (MAVLink global positions ↔ local NED about home, PX4 modes ↔ flight
//! modes).
//!
//! Switching the controller configuration (`PLB_CTRL`, and the `PLB_GP_*` settings of the SOGP)
//! is accepted while disarmed, or in the air in Hold when hovering (speed below
//! [`SWITCH_MAX_SPEED_M_S`], fresh navigation): the new
//! law starts from the measured state with empty integrators and filters, which is a small step
//! in a hover and a jerk on the payload in a manoeuvre.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use plumb_firmware::flight::{DEFAULT_GP_BUDGET, FlightCore, Inputs, Outputs, nav_is_fresh};
use plumb_firmware::math::{e3, euler_zyx};
use plumb_firmware::nav::{
    self, FlightMode, ItemError, LandedState, NavConfig, NavEvent, NavRefusal, Navigator, OffboardSetpoint,
    VehicleState,
};
use plumb_firmware::params::{ChangeWhen, PARAM_COUNT, ParamError, ParamId, Params};
use plumb_firmware::tick::Stack;
use plumb_hal::{
    Error as _, ErrorKind, GpsFix, GpsStatus, Instant, KeyStore, MOTOR_COUNT, NavSample, Readings,
    SensorHealth,
};

use crate::fence::{self, PlanItem, PlanKind, PlanList, PlanRefusal};
use crate::geo::check_lat_lon;
use crate::{
    self as mav, Endpoint, Event, EventQueue, Framing, Home, Link, MissionCommand, MissionError, MissionList,
    Outcome, Px4Mode, Reposition, Severity, SpeedKind, StatusText, Vehicle, VehicleStatus,
};

/// `PLB_CTRL` may change while armed only in Hold below this speed \[m/s\].
pub const SWITCH_MAX_SPEED_M_S: f32 = 0.5;

/// DO_CHANGE_SPEED's "return to the default speed" value.
const DEFAULT_SPEED: f32 = -2.0;

/// The vehicle side of the MAVLink endpoint: the core and the navigator.
#[derive(Debug, Clone)]
pub struct AutopilotVehicle<const N: usize> {
    core: FlightCore<N>,
    navigator: Navigator,
    home: Home,
    /// The accepted mission as uploaded, for download (one navigator item per MAVLink item).
    mission: MissionList,
    /// The accepted fence and rally items as uploaded, for download.
    fence_items: PlanList,
    rally_items: PlanList,
    /// When the last "offboard setpoint outside the fence" STATUSTEXT went out (one a second).
    fence_text_at: Option<Instant>,
    last_sample: Option<NavSample>,
    /// The board's last readings besides navigation (payload, battery, GPS, health).
    board: Readings,
    thrust_0_n: f32,
    status: VehicleStatus,
    events: EventQueue,
    now: Instant,
}

/// The autopilot of one vehicle.
pub struct Autopilot<const N: usize = DEFAULT_GP_BUDGET> {
    endpoint: Endpoint,
    vehicle: AutopilotVehicle<N>,
    /// When the signing time last went to the key store.
    key_saved_at: Option<Instant>,
}

/// How often the signing time goes to the key store while a key is set: the spec asks for at
/// least once a minute; ArduPilot saves every 30 s (a flash page lasts ~10⁵ writes: 35 days of
/// flight at this rate). A key change is stored at once.
pub const KEY_SAVE_PERIOD_US: u64 = 30_000_000;

fn refusal(r: NavRefusal) -> Outcome {
    // Pre-arm failures are FAILED and critical, as PX4 and ArduPilot send them.
    if r.is_prearm() { Outcome::failed(r.reason()) } else { Outcome::denied(r.reason()) }
}

fn outcome(r: Result<(), NavRefusal>) -> Outcome {
    r.map_or_else(refusal, |()| Outcome::ACCEPTED)
}

fn item_error(e: ItemError) -> MissionError {
    MissionError::Item(e)
}

/// Which outputs are the sprayer (`PLB_SPRAY_SERVO`, `PLB_SPRAY_ACT`).
#[derive(Debug, Clone, Copy)]
struct Sprayer {
    servo: f32,
    /// Index of the DO_SET_ACTUATOR parameter (0 for param1).
    actuator: usize,
}

impl Sprayer {
    fn from_params(p: &Params) -> Self {
        let act = p.get(ParamId::PLB_SPRAY_ACT);
        Self { servo: p.get(ParamId::PLB_SPRAY_SERVO), actuator: (act.max(1.0) as usize).saturating_sub(1) }
    }
}

/// PWM above this switches the sprayer on \[µs\]: the midpoint of the 1000–2000 µs range.
const SPRAY_ON_PWM_US: f32 = 1500.0;
/// An actuator value above this switches the sprayer on (of −1..1).
const SPRAY_ON_ACTUATOR: f32 = 0.5;

/// A whole, non-negative number in a float parameter (DO_JUMP's target and count).
// Not inlined: several callers (issue 10).
#[inline(never)]
fn whole(v: f32) -> Option<u16> {
    (v.is_finite() && v >= 0.0 && v <= f32::from(u16::MAX) && libm::truncf(v) == v).then_some(v as u16)
}

/// The STATUSTEXT of a navigator event, if it has one.
fn event_text(e: NavEvent) -> Option<(Severity, &'static str)> {
    use nav::{BatteryLevel as Lv, DisarmReason as Why, Failsafe as Fs, Reaction as Re};
    Some(match e {
        NavEvent::Armed => (Severity::Info, "Armed"),
        NavEvent::Disarmed(Why::Command) => (Severity::Info, "Disarmed"),
        NavEvent::Disarmed(Why::Forced) => (Severity::Info, "Disarmed (forced)"),
        NavEvent::Disarmed(Why::Landed) => (Severity::Info, "Disarmed after landing"),
        NavEvent::Disarmed(Why::Preflight) => (Severity::Info, "Disarmed: no takeoff"),
        NavEvent::Liftoff => (Severity::Info, "Takeoff detected"),
        NavEvent::Touchdown => (Severity::Info, "Landing detected"),
        NavEvent::TakeoffComplete => (Severity::Info, "Takeoff complete"),
        NavEvent::MissionComplete => (Severity::Info, "Mission finished"),
        NavEvent::Failsafe(Fs::OffboardLoss) => (Severity::Critical, "Failsafe: offboard lost, holding"),
        NavEvent::Failsafe(Fs::NavigationLoss) => (Severity::Critical, "Failsafe: navigation lost, landing"),
        NavEvent::Failsafe(Fs::External) => (Severity::Critical, "Failsafe"),
        NavEvent::Failsafe(Fs::DatalinkLoss(r)) => (
            Severity::Critical,
            match r {
                Re::Hold => "Failsafe: data link lost, holding",
                Re::Rtl => "Failsafe: data link lost, returning",
                Re::Land => "Failsafe: data link lost, landing",
                Re::Warn | Re::Continue => "Failsafe: data link lost",
            },
        ),
        NavEvent::DatalinkRegained => (Severity::Info, "Data link regained"),
        // PX4's battery texts and severities (warning, critical, emergency).
        NavEvent::Failsafe(Fs::Battery(level, r)) => match (level, r) {
            (Lv::Ok | Lv::Low, _) => (Severity::Warning, "Low battery level! Return advised"),
            (Lv::Critical, Re::Rtl) => (Severity::Critical, "Critical battery level! Returning"),
            (Lv::Critical, Re::Land) => (Severity::Critical, "Critical battery level! Landing"),
            (Lv::Critical, _) => (Severity::Critical, "Critical battery level! Land now"),
            (Lv::Emergency, Re::Rtl) => (Severity::Emergency, "Emergency battery level! Returning"),
            (Lv::Emergency, Re::Land) => (Severity::Emergency, "Emergency battery level! Landing"),
            (Lv::Emergency, _) => (Severity::Emergency, "Emergency battery level! Land now"),
        },
        NavEvent::ModeChanged(_)
        | NavEvent::GeofenceBreach(..)
        | NavEvent::LandedStateChanged(_)
        | NavEvent::MissionItemReached(_)
        | NavEvent::RepositionReached
        | NavEvent::MissionCurrent(_) => return None,
    })
}

/// "Mission item 3: outside the inclusion fence".
fn mission_fence_text(index: usize, v: nav::FenceViolation) -> StatusText {
    let mut s = crate::vehicle::Text::<80>::new();
    s.s("Mission item ").u(index as u32).s(": ").s(v.reason());
    StatusText::new(Severity::Warning, s.as_str())
}

/// "Fence breach: outside the inclusion fence, hold" (≤ 50 bytes for every reason and action).
fn breach_text(v: nav::FenceViolation, action: nav::FenceAction) -> Option<StatusText> {
    use nav::FenceAction as A;
    let what = match action {
        A::None => return None,
        A::Warning => "",
        A::Hold => ", hold",
        A::Rtl => ", RTL",
        A::Land => ", land",
    };
    let mut s = crate::vehicle::Text::<80>::new();
    s.s("Fence breach: ").s(v.reason()).s(what);
    Some(StatusText::new(Severity::Critical, s.as_str()))
}

fn finite_or_none(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

/// An item's position \[m, NED about home\].
// Not inlined: five item kinds have one (issue 10).
#[inline(never)]
fn item_pos(item: &mav::MissionItem, home: &Home) -> Result<Vector3<f32>, MissionError> {
    check_lat_lon(item.lat_e7, item.lon_e7)?;
    item.pos_ned_m(home).map(Vector3::from).ok_or(MissionError::UnsupportedFrame)
}

/// The navigator's item for a MAVLink item (one to one, so sequence numbers agree).
fn nav_item(
    item: &mav::MissionItem,
    home: &Home,
    sprayer: Sprayer,
) -> Result<nav::MissionItem, MissionError> {
    let p = item.params;
    let pos = || item_pos(item, home);
    let out = match item.command {
        MissionCommand::Waypoint => nav::MissionItem::Waypoint {
            pos_ned_m: pos()?,
            hold_s: finite_or_none(p[0]).unwrap_or(0.0),
            accept_radius_m: finite_or_none(p[1]).filter(|r| *r > 0.0),
            yaw_rad: finite_or_none(p[3]).map(f32::to_radians),
        },
        MissionCommand::Takeoff => nav::MissionItem::Takeoff { alt_m: -pos()?.z },
        MissionCommand::Land => {
            let here = item.lat_e7 == 0 && item.lon_e7 == 0;
            nav::MissionItem::Land { ne_m: if here { None } else { Some(pos()?.xy()) } }
        }
        MissionCommand::ReturnToLaunch => nav::MissionItem::ReturnToLaunch,
        MissionCommand::ChangeSpeed => nav::MissionItem::ChangeSpeed { speed_m_s: p[1] },
        MissionCommand::LoiterTime => nav::MissionItem::LoiterTime { time_s: p[0], pos_ned_m: Some(pos()?) },
        MissionCommand::Delay => nav::MissionItem::LoiterTime { time_s: p[0], pos_ned_m: None },
        MissionCommand::Jump => nav::MissionItem::Jump {
            target: whole(p[0]).ok_or(MissionError::Item(ItemError::JumpTarget))?,
            repeat: whole(p[1]).ok_or(MissionError::Item(ItemError::JumpRepeat))?,
        },
        MissionCommand::SetServo => {
            if p[0] != sprayer.servo {
                return Err(MissionError::Item(ItemError::Servo));
            }
            let (lo, hi) = nav::SERVO_PWM_RANGE_US;
            if !(p[1].is_finite() && (lo..=hi).contains(&p[1])) {
                return Err(MissionError::Item(ItemError::Pwm));
            }
            nav::MissionItem::Spray { on: p[1] > SPRAY_ON_PWM_US }
        }
        MissionCommand::SetActuator => {
            // param7 (z) offsets the sets (PX4: 1 makes set 1 set 7): only 0 is served.
            let v = p.get(sprayer.actuator).copied().unwrap_or(f32::NAN);
            if !(item.alt_m == 0.0 || item.alt_m.is_nan()) || v.is_infinite() || v.abs() > 1.0 {
                return Err(MissionError::Item(ItemError::Actuator));
            }
            // NaN: the sprayer's set stays as it is (other sets: this vehicle has none).
            if v.is_nan() {
                nav::MissionItem::Ignored
            } else {
                nav::MissionItem::Spray { on: v > SPRAY_ON_ACTUATOR }
            }
        }
        MissionCommand::LandStart => nav::MissionItem::LandStart,
        MissionCommand::DigicamControl
        | MissionCommand::CamTriggerDistance
        | MissionCommand::ImageStartCapture
        | MissionCommand::ImageStopCapture => nav::MissionItem::Ignored,
    };
    out.validate().map_err(item_error)?;
    Ok(out)
}

impl<const N: usize> AutopilotVehicle<N> {
    /// Replace the mission with `items` (each already checked), or say which item is refused.
    fn accept_mission(&mut self, items: &[mav::MissionItem]) -> Result<(), mav::MissionRefusal> {
        let refusal = |seq: usize, error| mav::MissionRefusal {
            seq: seq as u16,
            command: items.get(seq).map_or(0, |i| i.command.id()),
            error,
        };
        if self.navigator.is_armed()
            && self.navigator.mode() == FlightMode::Mission
            && !self.navigator.is_landed()
        {
            return Err(refusal(0, MissionError::Denied));
        }
        let sprayer = Sprayer::from_params(self.core.params());
        let mut mission = nav::Mission::default();
        for (seq, item) in items.iter().enumerate() {
            let it = nav_item(item, &self.home, sprayer).map_err(|e| refusal(seq, e))?;
            mission.push(it).map_err(|e| refusal(seq, item_error(e)))?;
        }
        mission.check().map_err(|(seq, e)| refusal(seq, item_error(e)))?;
        let mut copy = MissionList::new();
        for (seq, item) in items.iter().enumerate() {
            copy.push(*item).map_err(|_| refusal(seq, MissionError::NoSpace))?;
        }
        // PX4 refuses a mission with an item outside the geofence.
        if let Err((i, v)) = self.navigator.check_mission_fence(&mission) {
            self.push(Event::StatusText(mission_fence_text(i, v)));
            return Err(refusal(i, MissionError::Denied));
        }
        self.navigator.load_mission(&mission);
        self.mission = copy;
        // Camera items fly as nothing: say so once per kind.
        for (i, item) in items.iter().enumerate() {
            let c = item.command;
            if c.is_camera() && !items.iter().take(i).any(|x| x.command == c) {
                let mut s = crate::vehicle::Text::<64>::new();
                s.s("Mission: ").s(c.name()).s(" ignored (no camera)");
                self.text(Severity::Info, s.as_str());
            }
        }
        Ok(())
    }

    fn push(&mut self, e: Event) {
        // A full queue drops the oldest: the newest state matters more.
        if self.events.is_full() {
            self.events.pop_front();
        }
        let _ = self.events.push_back(e);
    }

    fn text(&mut self, severity: Severity, text: &str) {
        self.push(Event::StatusText(StatusText::new(severity, text)));
    }

    fn refresh_status(&mut self) {
        let armed = self.navigator.is_armed();
        // PX4's HEARTBEAT: CRITICAL while armed with a failsafe in force; EMERGENCY at the
        // battery's emergency level.
        // A geofence breach in the air is a failsafe too: MAV_STATE_CRITICAL, as PX4.
        let state = match self.navigator.failsafe() {
            _ if !armed => mav::SystemState::Standby,
            Some(nav::Failsafe::Battery(nav::BatteryLevel::Emergency, _)) => mav::SystemState::Emergency,
            Some(_) => mav::SystemState::Critical,
            None if self.navigator.fence_breach().is_some() => mav::SystemState::Critical,
            None => mav::SystemState::Active,
        };
        self.status = VehicleStatus {
            armed,
            mode: self.navigator.mode().into(),
            landed: self.navigator.landed_state(),
            state,
        };
    }

    /// Validate and store a whole fence or rally list (uploads and plan files alike); on a
    /// refusal a STATUSTEXT names the item and the old list stays.
    fn accept_plan(&mut self, kind: PlanKind, items: &[PlanItem]) -> Result<(), PlanRefusal> {
        let r = self.store_plan(kind, items);
        if let Err(e) = &r {
            self.push(Event::StatusText(fence::refusal_text(kind, e.index, e.reason)));
        }
        r
    }

    fn store_plan(&mut self, kind: PlanKind, items: &[PlanItem]) -> Result<(), PlanRefusal> {
        let no_space = PlanRefusal { index: 0, error: MissionError::NoSpace, reason: "too many items" };
        let mut copy = PlanList::new();
        if items.len() > kind.capacity() || copy.extend_from_slice(items).is_err() {
            return Err(no_space);
        }
        match kind {
            PlanKind::Fence => {
                let f = fence::fence_from_items(items, &self.home)?;
                self.navigator.load_fence(&f);
                self.fence_items = copy;
                // PX4 re-checks the mission against a new fence; it cannot start while outside.
                if let Err((i, v)) = self.navigator.check_mission_fence(self.navigator.mission()) {
                    let t = mission_fence_text(i, v);
                    self.push(Event::StatusText(t));
                }
            }
            PlanKind::Rally => {
                let r = fence::rally_from_items(items, &self.home)?;
                self.navigator.load_rally(&r);
                self.rally_items = copy;
            }
        }
        Ok(())
    }

    /// In the air in Hold, slower than [`SWITCH_MAX_SPEED_M_S`], with a fresh sample.
    fn hovering(&self) -> bool {
        self.navigator.mode() == FlightMode::Hold
            && !self.navigator.is_landed()
            && self.nav_fresh()
            && self.last_sample.is_some_and(|n| n.vel_ned_m_s.norm() < SWITCH_MAX_SPEED_M_S)
    }

    fn nav_fresh(&self) -> bool {
        self.last_sample.is_some_and(|n| nav_is_fresh(&n, self.now))
    }
}

impl<const N: usize> Vehicle for AutopilotVehicle<N> {
    fn status(&self) -> VehicleStatus {
        self.status
    }

    fn telemetry(&self) -> mav::Telemetry {
        let mut t = mav::Telemetry { home: Some(self.home), ..mav::Telemetry::default() };
        if let Some(n) = &self.last_sample {
            let q = n.q_frd_to_ned.quaternion();
            t.pos_ned_m = n.pos_ned_m.into();
            t.vel_ned_m_s = n.vel_ned_m_s.into();
            t.q_frd_to_ned = [q.w, q.i, q.j, q.k];
            t.rates_frd_rad_s = n.gyro_frd_rad_s.into();
        }
        // The board says what its sensors are worth; a stale estimate makes them all unusable.
        let ok = self.nav_fresh();
        let h = self.board.status.health.unwrap_or_default();
        let sensors = SensorHealth {
            gyro: ok && h.gyro,
            accel: ok && h.accel,
            mag: ok && h.mag,
            baro: ok && h.baro,
            gps: ok && h.gps,
            ahrs: ok && h.ahrs,
            // As PX4's battery check: unhealthy at the critical level and below.
            battery: h.battery && self.navigator.battery_level() < nav::BatteryLevel::Critical,
            ..h
        };
        let geofence = self.navigator.fence_active().then(|| self.navigator.fence_breach().is_none());
        t.health = mav::Health { sensors, rc: None, prearm: ok && !self.navigator.is_armed(), geofence };
        let gps = self.board.status.gps.unwrap_or_default();
        t.gps = if ok { gps } else { GpsStatus { fix: GpsFix::NoFix, satellites: 0, ..gps } };
        t.battery = self.board.status.battery.unwrap_or_default();
        let progress = self.navigator.mission_progress();
        t.mission_current = progress.current;
        t.mission_state = progress.state;
        t.payload = self.board.payload.unwrap_or_default();
        let max_n = MOTOR_COUNT as f32 * self.core.gains().airframe.f_max_n;
        t.throttle = if max_n > 0.0 { self.thrust_0_n / max_n } else { 0.0 };
        t
    }

    fn arm(&mut self, arm: bool, force: bool) -> Outcome {
        let r = if arm { self.navigator.arm(self.now) } else { self.navigator.disarm(force) };
        outcome(r)
    }

    fn takeoff(&mut self, alt_amsl_m: Option<f32>) -> Outcome {
        // PX4 reads param7 as AMSL; ArduPilot tools (MAVProxy's `takeoff 3`) send it above home.
        // An AMSL altitude at or below home cannot be meant: take it as above home, and say so.
        let alt = alt_amsl_m.map(|a| {
            let above_home = a - self.home.alt_amsl_m;
            if above_home <= 0.0 && a > 0.0 {
                self.text(Severity::Notice, "Takeoff: altitude below home taken as above home");
                a
            } else {
                above_home
            }
        });
        // PX4 (Takeoff::set_takeoff_position): in the air, a takeoff never goes down. A NaN
        // altitude is MIS_TAKEOFF_ALT, which a hover at 5 m would otherwise descend to.
        let here_m = self.last_sample.filter(|_| !self.navigator.is_landed()).map(|n| -n.pos_ned_m.z);
        let alt = match (alt, here_m) {
            (target, Some(here)) if here.is_finite() => {
                let target = target.unwrap_or(self.core.params().get(ParamId::MIS_TAKEOFF_ALT));
                if target < here {
                    self.text(Severity::Notice, "Takeoff: already higher than takeoff altitude");
                    Some(here)
                } else {
                    Some(target)
                }
            }
            (target, _) => target,
        };
        outcome(self.navigator.takeoff(alt))
    }

    fn land(&mut self) -> Outcome {
        if !self.navigator.is_armed() {
            return refusal(NavRefusal::NotArmed);
        }
        self.navigator.land();
        Outcome::ACCEPTED
    }

    fn return_to_launch(&mut self) -> Outcome {
        outcome(self.navigator.set_mode(FlightMode::Rtl, self.now))
    }

    fn set_mode(&mut self, mode: Px4Mode) -> Outcome {
        let Some(m) = mode.flight_mode() else {
            return Outcome::denied("Mode not available on Plumb");
        };
        let r = self.navigator.set_mode(m, self.now);
        self.refresh_status();
        outcome(r)
    }

    fn mission_start(&mut self, first: u16, _last: Option<u16>) -> Outcome {
        outcome(self.navigator.start_mission(first, self.now))
    }

    fn reposition(&mut self, target: &Reposition) -> Outcome {
        let sp = self.navigator.setpoint().pos.pos_ned_m;
        let ne = target.north_east_m.map_or(sp.xy(), Vector2::from);
        let down = target.down_m.unwrap_or(sp.z);
        if let Err(r) = self.navigator.reposition(Vector3::new(ne.x, ne.y, down), target.yaw_rad) {
            return refusal(r);
        }
        // The speed changes only once the reposition is accepted.
        match target.ground_speed_m_s {
            Some(v) => outcome(self.navigator.change_speed(Some(v))),
            None => Outcome::ACCEPTED,
        }
    }

    fn change_speed(&mut self, kind: SpeedKind, speed_m_s: Option<f32>) -> Outcome {
        match (kind, speed_m_s) {
            (_, None) => Outcome::ACCEPTED,
            // DEFAULT_SPEED on the wire: back to the default cruise speed.
            (SpeedKind::Air | SpeedKind::Ground, Some(v)) => {
                outcome(self.navigator.change_speed(if v == DEFAULT_SPEED { None } else { Some(v) }))
            }
            _ => Outcome::UNSUPPORTED,
        }
    }

    fn param_count(&self) -> u16 {
        PARAM_COUNT as u16
    }

    fn param(&self, index: u16) -> Option<mav::Param<'_>> {
        let id = ParamId::from_index(usize::from(index))?;
        let info = id.info();
        Some(mav::Param { name: info.name, kind: info.kind, value: self.core.params().get(id) })
    }

    fn param_set(&mut self, index: u16, value: f32) -> Result<(), mav::ParamSetError> {
        let id = ParamId::from_index(usize::from(index)).ok_or(mav::ParamSetError::DoesNotExist)?;
        // The table says when each value may change (issue 11: PLB_FMAX=0.1 in a hover dropped
        // the vehicle): airframe and model only disarmed, the laws' gains and limits disarmed or
        // in a steady hover in Hold. An unchanged value is always accepted (QGC re-sends).
        let armed = self.navigator.is_armed();
        let refusal = match id.info().change {
            _ if !armed || self.core.params().get(id) == value => None,
            ChangeWhen::Always => None,
            ChangeWhen::SteadyHover if self.hovering() => None,
            ChangeWhen::SteadyHover => Some("Param: change it disarmed or hovering in Hold"),
            ChangeWhen::Disarmed => Some("Param: airframe values change only disarmed"),
        };
        if let Some(why) = refusal {
            self.text(Severity::Warning, why);
            return Err(mav::ParamSetError::PermissionDenied);
        }
        self.core.set_param(id, value).map_err(|e| match e {
            ParamError::UnknownName | ParamError::UnknownIndex => mav::ParamSetError::DoesNotExist,
            ParamError::NotFinite => mav::ParamSetError::NotFinite,
            ParamError::OutOfRange => mav::ParamSetError::OutOfRange,
            ParamError::NotInteger => mav::ParamSetError::NotInteger,
        })?;
        self.navigator.set_config(NavConfig::from_params(self.core.params()));
        Ok(())
    }

    fn mission_check_item(&self, _seq: u16, item: &mav::MissionItem) -> Result<(), MissionError> {
        nav_item(item, &self.home, Sprayer::from_params(self.core.params())).map(|_| ())
    }

    fn mission_accept(&mut self, items: &[mav::MissionItem]) -> Result<(), MissionError> {
        self.accept_mission(items).map_err(|r| {
            // The endpoint names the items it refuses one by one; this is the whole list's.
            if r.error != MissionError::Denied {
                self.push(Event::StatusText(r.text()));
            }
            r.error
        })
    }

    fn mission_count(&self) -> u16 {
        self.mission.len() as u16
    }

    fn mission_item(&self, seq: u16) -> Option<mav::MissionItem> {
        self.mission.get(usize::from(seq)).copied()
    }

    fn mission_set_current(&mut self, seq: u16) -> Result<(), MissionError> {
        self.navigator.set_current_mission_item(seq).map_err(item_error)
    }

    fn mission_clear(&mut self) -> Result<(), MissionError> {
        if self.navigator.is_armed()
            && self.navigator.mode() == FlightMode::Mission
            && !self.navigator.is_landed()
        {
            return Err(MissionError::Denied);
        }
        self.navigator.clear_mission();
        self.mission.clear();
        Ok(())
    }

    fn offboard_setpoint(&mut self, sp: &mav::OffboardSetpoint) {
        let all = |v: &[Option<f32>; 3]| match v {
            [Some(x), Some(y), Some(z)] => Some(Vector3::new(*x, *y, *z)),
            _ => None,
        };
        let (pos, mut vel, acc) = (all(&sp.pos_m), all(&sp.vel_m_s), all(&sp.acc_m_s2));
        let here = self.last_sample.map(|n| (n.pos_ned_m, euler_zyx(&n.q_frd_to_ned).z));
        let (mut acc, mut pos) = (acc, pos);
        match (sp.frame, here) {
            (mav::SetpointFrame::LocalNed, _) => {}
            (mav::SetpointFrame::LocalOffsetNed, Some((p, _))) => pos = pos.map(|d| p + d),
            (mav::SetpointFrame::BodyNed | mav::SetpointFrame::BodyOffsetNed, Some((p, yaw))) => {
                // Velocity and acceleration along the heading; a BODY_NED position is LOCAL_NED
                // (MAV_FRAME_BODY_NED's definition), a BODY_OFFSET_NED one an offset along the heading.
                let r = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
                vel = vel.map(|v| r * v);
                acc = acc.map(|a| r * a);
                if sp.frame == mav::SetpointFrame::BodyOffsetNed {
                    pos = pos.map(|d| p + r * d);
                }
            }
            _ => return,
        }
        let acc = if sp.accel_is_force { None } else { acc };
        let o = OffboardSetpoint { pos_ned_m: pos, vel_ned_m_s: vel, acc_ned_m_s2: acc, yaw_rad: sp.yaw_rad };
        // A refused setpoint (non-finite, neither position nor velocity, or outside the fence)
        // is dropped and counted; outside the fence it is also said, once a second.
        if let Err(r @ NavRefusal::TargetOutsideFence(_)) =
            self.navigator.set_offboard_setpoint(o, sp.t_received)
        {
            let due = self.fence_text_at.is_none_or(|t| self.now.micros_since(t) >= 1_000_000);
            if due {
                self.fence_text_at = Some(self.now);
                self.text(Severity::Warning, r.reason());
            }
        }
    }

    fn plans_supported(&self) -> bool {
        true
    }

    fn plan_accept(&mut self, kind: PlanKind, items: &[PlanItem]) -> Result<(), MissionError> {
        self.accept_plan(kind, items).map_err(|e| e.error)
    }

    fn plan_count(&self, kind: PlanKind) -> u16 {
        match kind {
            PlanKind::Fence => self.fence_items.len() as u16,
            PlanKind::Rally => self.rally_items.len() as u16,
        }
    }

    fn plan_item(&self, kind: PlanKind, seq: u16) -> Option<PlanItem> {
        let list = match kind {
            PlanKind::Fence => &self.fence_items,
            PlanKind::Rally => &self.rally_items,
        };
        list.get(usize::from(seq)).copied()
    }

    fn next_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }
}

impl<const N: usize> Autopilot<N> {
    /// A disarmed autopilot with system id `system_id`, home at `home`.
    pub fn new(params: Params, system_id: u8, home: Home) -> Self {
        let navigator = Navigator::new(NavConfig::from_params(&params));
        let mut vehicle = AutopilotVehicle {
            core: FlightCore::new(params),
            navigator,
            home,
            mission: MissionList::new(),
            fence_items: PlanList::new(),
            rally_items: PlanList::new(),
            fence_text_at: None,
            last_sample: None,
            board: Readings::nav(NavSample::at_rest(Instant::default(), 0.0)),
            thrust_0_n: 0.0,
            status: VehicleStatus {
                armed: false,
                mode: Px4Mode::AutoLoiter,
                landed: LandedState::OnGround,
                state: mav::SystemState::Standby,
            },
            events: EventQueue::new(),
            now: Instant::default(),
        };
        vehicle.refresh_status();
        Self { endpoint: Endpoint::new(mav::Config::new(system_id)), vehicle, key_saved_at: None }
    }

    /// Load a whole mission as an upload would (a mission file at start, `plumb-sitl mission
    /// check`): every item through the upload's checks, then the vehicle's acceptance. On a
    /// refusal the old mission stays, and the STATUSTEXT naming the item is queued.
    pub fn load_mission(&mut self, items: &[mav::RawMissionItem]) -> Result<(), mav::MissionRefusal> {
        let r = self.stage_mission(items).and_then(|list| self.vehicle.accept_mission(&list));
        if let Err(r) = &r {
            self.vehicle.push(Event::StatusText(r.text()));
        }
        r
    }

    fn stage_mission(&self, items: &[mav::RawMissionItem]) -> Result<MissionList, mav::MissionRefusal> {
        let mut list = MissionList::new();
        for (seq, raw) in items.iter().enumerate() {
            let raw = mav::RawMissionItem { seq: seq as u16, ..*raw };
            let item = crate::mission::check_item(&raw, &self.vehicle)?;
            list.push(item).map_err(|_| mav::MissionRefusal {
                seq: raw.seq,
                command: raw.command,
                error: MissionError::NoSpace,
            })?;
        }
        Ok(list)
    }

    /// The sprayer's output, for the board to apply ([`Navigator::spray_on`]).
    pub fn spray_on(&self) -> bool {
        self.vehicle.navigator.spray_on()
    }

    /// The flight core.
    pub fn core(&self) -> &FlightCore<N> {
        &self.vehicle.core
    }

    /// The navigator.
    pub fn navigator(&self) -> &Navigator {
        &self.vehicle.navigator
    }

    /// Home.
    pub fn home(&self) -> &Home {
        &self.vehicle.home
    }

    /// The MAVLink endpoint (link statistics).
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// MAVLink 2 signing: see [`Endpoint::set_signing`].
    pub fn set_signing(
        &mut self,
        key: Option<crate::signing::SecretKey>,
        timestamp: u64,
        unsigned_link: Option<Link>,
    ) {
        self.endpoint.set_signing(key, timestamp, unsigned_link);
        self.set_signing_policy(self.endpoint.signing_policy());
    }

    /// `MAV_SIGN_CFG` (e.g. from the command line at start; a PARAM_SET later changes it).
    pub fn set_signing_policy(&mut self, policy: crate::signing::SignPolicy) {
        // In range by construction (0..=2).
        let _ = self.vehicle.core.set_param(ParamId::MAV_SIGN_CFG, policy.param_value());
        self.endpoint.set_signing_policy(policy);
    }

    /// The board's trusted link (PX4: USB): see [`Endpoint::set_trusted_link`].
    pub fn set_trusted_link(&mut self, link: Option<Link>) {
        self.endpoint.set_trusted_link(link);
    }

    /// At boot: the key of `store`, if one is stored, with signing time max(`clock`, stored
    /// time) (so a frame signed more than 60 s before the stored time is refused as stale, even
    /// without a clock). The policy is `MAV_SIGN_CFG`'s. Returns whether a key was found.
    pub fn load_signing_key<S: KeyStore>(&mut self, store: &mut S, clock: u64) -> Result<bool, ErrorKind> {
        let record = store.load().map_err(|e| e.kind())?;
        if let Some(r) = record {
            let key = crate::signing::SecretKey(r.key);
            self.endpoint.set_signing_key(Some(key), r.timestamp.max(clock));
        }
        Ok(record.is_some())
    }

    /// Keep `store` current, once per tick: a key that SETUP_SIGNING changed (or removed) at
    /// once, and the newest signing time every [`KEY_SAVE_PERIOD_US`]. Returns whether it
    /// wrote; a failed write is retried at the next period.
    pub fn sync_key_store<S: KeyStore>(&mut self, store: &mut S, now: Instant) -> Result<bool, ErrorKind> {
        let dirty = self.endpoint.take_key_dirty();
        let record = self.endpoint.key_record();
        let due =
            record.is_some() && self.key_saved_at.is_none_or(|t| now.micros_since(t) >= KEY_SAVE_PERIOD_US);
        if !(dirty || due) {
            return Ok(false);
        }
        self.key_saved_at = Some(now);
        store.store(record.as_ref()).map_err(|e| e.kind())?;
        Ok(true)
    }

    /// Signing time from the board's clock: see [`Endpoint::signing_clock`].
    pub fn signing_clock(&mut self, timestamp: u64) {
        self.endpoint.signing_clock(timestamp);
    }

    /// How `link` delivers bytes: UDP links are [`Framing::Datagram`] (each datagram parsed on
    /// its own).
    pub fn set_framing(&mut self, link: Link, framing: Framing) {
        self.endpoint.set_framing(link, framing);
    }

    /// Altitude above home of the last sample \[m\].
    pub fn altitude_m(&self) -> f32 {
        self.vehicle.last_sample.map_or(0.0, |n| -(n.pos_ned_m.dot(&e3())))
    }

    /// Give SYSTEM_TIME the Unix time at boot \[µs\] (a GPS or RTC time; the SITL's host clock).
    pub fn set_unix_time_at_boot_us(&mut self, us: u64) {
        self.endpoint.cfg.unix_time_at_boot_us = us;
    }

    /// Load a geofence from its items (mission type FENCE: polygon vertices 5001/5002 with
    /// param1 the vertex count, circles 5003/5004 with param1 the radius), through the same
    /// validation as an upload: on a refusal the old fence stays, a STATUSTEXT names the item
    /// and the reason, and the [`PlanRefusal`] says the same. An empty list clears the fence.
    /// For plan files (QGC `.plan` geofence sections) loaded at start.
    pub fn load_fence_items(&mut self, items: &[PlanItem]) -> Result<(), PlanRefusal> {
        self.vehicle.accept_plan(PlanKind::Fence, items)
    }

    /// Load the rally points (NAV_RALLY_POINT 5100 items), as [`load_fence_items`](Self::load_fence_items).
    pub fn load_rally_items(&mut self, items: &[PlanItem]) -> Result<(), PlanRefusal> {
        self.vehicle.accept_plan(PlanKind::Rally, items)
    }

    /// The last navigation sample the core accepted: what the telemetry reports (for logs).
    pub fn last_sample(&self) -> Option<&NavSample> {
        self.vehicle.last_sample.as_ref()
    }
}

/// The autopilot as the board tick runs it; links by their index in [`Link::ALL`].
impl<const N: usize> Stack for Autopilot<N> {
    /// The only place the autopilot learns the time: every call until the next `begin` is at
    /// this `now`.
    fn begin(&mut self, now: Instant) {
        self.vehicle.now = now;
    }

    fn receive(&mut self, link: usize, bytes: &[u8]) -> bool {
        Link::ALL
            .get(link)
            .is_some_and(|&l| self.endpoint.handle(l, bytes, self.vehicle.now, &mut self.vehicle))
    }

    /// One control period: the navigator, then the core.
    fn step(&mut self, readings: &Readings) -> Outputs {
        let v = &mut self.vehicle;
        let now = v.now;
        let nav_sample = &readings.nav;
        v.board = *readings;
        if nav_sample.is_finite() {
            v.last_sample = Some(*nav_sample);
        }
        let mass = v.core.gains().mass_kg;
        // The failsafes' inputs: the ground station's last heartbeat, the board's battery.
        if let Some(t) = self.endpoint.gcs_heartbeat() {
            v.navigator.gcs_heartbeat(t);
        }
        v.navigator.set_battery_remaining(readings.status.battery.and_then(|b| b.remaining));
        let state = VehicleState::from_nav(nav_sample, v.thrust_0_n, mass);
        let out = v.navigator.step(&state, now);
        if out.armed && !v.core.is_armed() {
            v.core.arm();
        } else if !out.armed && v.core.is_armed() {
            v.core.disarm();
        }
        // Also while landing: near the ground the ground reaction is not a disturbance to learn.
        v.core.set_on_ground(matches!(out.landed_state, LandedState::OnGround | LandedState::Landing));
        // The navigator's setpoint is always finite, so the core never refuses it.
        let _ = v.core.set_setpoint(out.setpoint);
        let o = v.core.step(&Inputs { nav: *nav_sample }, now);
        v.thrust_0_n = o.telemetry.thrust_0_n;
        for e in &out.events {
            match *e {
                NavEvent::ModeChanged(_) | NavEvent::LandedStateChanged(_) => v.push(Event::StateChanged),
                NavEvent::GeofenceBreach(why, action) => {
                    if let Some(t) = breach_text(why, action) {
                        v.push(Event::StatusText(t));
                    }
                    v.push(Event::StateChanged);
                }
                NavEvent::MissionItemReached(seq) => v.push(Event::MissionItemReached(seq)),
                e => {
                    if let Some((severity, text)) = event_text(e) {
                        v.text(severity, text);
                    }
                }
            }
        }
        v.refresh_status();
        o
    }

    fn reply(&mut self, link: usize, sink: &mut dyn FnMut(&[u8])) {
        if let Some(&l) = Link::ALL.get(link) {
            self.endpoint.flush_replies(l, &mut |bytes| sink(bytes));
        }
    }

    fn transmit(&mut self, sink: &mut dyn FnMut(usize, &[u8])) {
        self.endpoint.poll(self.vehicle.now, &mut self.vehicle, &mut |l, bytes| sink(l.index(), bytes));
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::CmdResult;
    use plumb_firmware::math::GRAVITY_M_S2;
    use plumb_firmware::timing::PERIOD_US;

    const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

    fn ready() -> (Autopilot<8>, Instant) {
        let mut ap = Autopilot::<8>::new(Params::new(), 1, HOME);
        let mut now = Instant::default();
        for _ in 0..10 {
            now = now.add_micros(PERIOD_US);
            ap.begin(now);
            ap.step(&Readings::nav(NavSample::at_rest(now, GRAVITY_M_S2)));
        }
        (ap, now)
    }

    fn raw(command: u16, params: [f32; 4]) -> mav::RawMissionItem {
        mav::RawMissionItem { command, params, frame: 2, autocontinue: 1, ..mav::RawMissionItem::default() }
    }

    fn raw_wp(north_e7: i32, alt_m: f32) -> mav::RawMissionItem {
        mav::RawMissionItem {
            command: 16,
            frame: 3,
            x: HOME.lat_e7 + north_e7,
            y: HOME.lon_e7,
            z: alt_m,
            autocontinue: 1,
            ..mav::RawMissionItem::default()
        }
    }

    fn texts<const N: usize>(ap: &mut Autopilot<N>) -> std::vec::Vec<std::string::String> {
        let mut out = std::vec::Vec::new();
        while let Some(e) = ap.vehicle.next_event() {
            if let Event::StatusText(t) = e {
                out.push(std::string::String::from(t.text.as_str()));
            }
        }
        out
    }

    #[test]
    fn sprayer_items_map_to_spray_on_and_off_by_servo_pwm_and_actuator_value() {
        let (mut ap, _) = ready();
        let servo = ap.core().params().get(ParamId::PLB_SPRAY_SERVO);
        let nan = f32::NAN;
        let items = [
            raw_wp(1000, 5.0),
            raw(183, [servo, 1900.0, 0.0, 0.0]),
            raw(183, [servo, 1100.0, 0.0, 0.0]),
            raw(187, [0.8, nan, nan, nan]),
            raw(187, [-1.0, nan, nan, nan]),
            raw(187, [nan, 1.0, nan, nan]),
            raw(189, [0.0; 4]),
        ];
        assert_eq!(ap.load_mission(&items), Ok(()));
        let got: std::vec::Vec<_> = ap.navigator().mission().items().iter().skip(1).copied().collect();
        use nav::MissionItem as I;
        let want = [
            I::Spray { on: true },
            I::Spray { on: false },
            I::Spray { on: true },
            I::Spray { on: false },
            // Only actuator set 1 is the sprayer: set 2 changes nothing here.
            I::Ignored,
            I::LandStart,
        ];
        assert_eq!(got, want);
        assert_eq!(ap.vehicle.mission_count(), 7, "the MAVLink copy for download");
    }

    #[test]
    fn refused_items_name_the_item_and_the_reason_and_keep_the_old_mission() {
        let (mut ap, _) = ready();
        let servo = ap.core().params().get(ParamId::PLB_SPRAY_SERVO);
        assert_eq!(ap.load_mission(&[raw_wp(1000, 5.0)]), Ok(()));
        let _ = texts(&mut ap);
        let cases = [
            (
                raw(183, [servo + 1.0, 1900.0, 0.0, 0.0]),
                ItemError::Servo,
                "DO_SET_SERVO: not PLB_SPRAY_SERVO",
            ),
            (raw(183, [servo, 3000.0, 0.0, 0.0]), ItemError::Pwm, "DO_SET_SERVO: PWM not in 800..2200 us"),
            (
                raw(187, [2.0, 0.0, 0.0, 0.0]),
                ItemError::Actuator,
                "DO_SET_ACTUATOR: sprayer value not in -1..1",
            ),
            (raw(177, [0.5, 1.0, 0.0, 0.0]), ItemError::JumpTarget, "DO_JUMP: jump target not in mission"),
            (raw(177, [0.0, -1.0, 0.0, 0.0]), ItemError::JumpRepeat, "DO_JUMP: repeat not in 0..1000"),
            // Beyond the list: found once the whole list is there.
            (raw(177, [9.0, 1.0, 0.0, 0.0]), ItemError::JumpTarget, "DO_JUMP: jump target not in mission"),
        ];
        for (bad, err, text) in cases {
            let r = ap.load_mission(&[raw_wp(2000, 5.0), bad]);
            assert_eq!(
                r,
                Err(mav::MissionRefusal { seq: 1, command: bad.command, error: MissionError::Item(err) })
            );
            assert_eq!(texts(&mut ap), [std::format!("Item 1 {text}")]);
            assert_eq!(ap.navigator().mission().len(), 1, "old mission kept");
        }
        // A far-away waypoint: the reason says how (issue 12: "137 km from home").
        let r = ap.load_mission(&[raw_wp(1_370_000_000 / 111, 5.0)]).map_err(|r| r.error);
        assert_eq!(r, Err(MissionError::Item(ItemError::North)));
        assert_eq!(texts(&mut ap), ["Item 0 NAV_WAYPOINT: latitude too far from home"]);
        // An unknown command, by number.
        let r = ap.load_mission(&[raw(31_000, [0.0; 4])]);
        assert_eq!(r.map_err(|r| r.error), Err(MissionError::Unsupported));
        assert_eq!(texts(&mut ap), ["Item 0 cmd 31000: unsupported command"]);
        assert_eq!(crate::mission_result_code(MissionError::Item(ItemError::Servo)), 6, "INVALID_PARAM1");
        assert_eq!(crate::mission_result_code(MissionError::Item(ItemError::Pwm)), 7, "INVALID_PARAM2");
    }

    #[test]
    fn camera_items_are_accepted_with_one_text_per_kind() {
        let (mut ap, _) = ready();
        let items = [
            raw_wp(1000, 5.0),
            raw(206, [25.0, 0.0, 1.0, 0.0]),
            raw(178, [1.0, 4.0, -1.0, 0.0]),
            raw(2000, [0.0, 0.0, 0.0, 0.0]),
            raw_wp(2000, 5.0),
            raw(206, [0.0, 0.0, 1.0, 0.0]),
            raw(2001, [0.0; 4]),
            raw(203, [0.0; 4]),
        ];
        assert_eq!(ap.load_mission(&items), Ok(()));
        assert_eq!(
            texts(&mut ap),
            [
                "Mission: DO_SET_CAM_TRIGG_DIST ignored (no camera)",
                "Mission: IMAGE_START_CAPTURE ignored (no camera)",
                "Mission: IMAGE_STOP_CAPTURE ignored (no camera)",
                "Mission: DO_DIGICAM_CONTROL ignored (no camera)",
            ]
        );
        assert_eq!(ap.navigator().mission().get(2), Some(&nav::MissionItem::ChangeSpeed { speed_m_s: 4.0 }));
    }

    #[test]
    fn takeoff_altitude_is_amsl_as_px4_and_below_home_is_taken_as_above_home() {
        for (param7, expected_alt) in [(491.0_f32, 3.0_f32), (3.0, 3.0)] {
            let (mut ap, mut now) = ready();
            assert_eq!(ap.vehicle.arm(true, false).result, CmdResult::Accepted);
            assert_eq!(ap.vehicle.takeoff(Some(param7)).result, CmdResult::Accepted);
            assert_eq!(ap.navigator().mode(), FlightMode::Takeoff);
            // The shaped setpoint climbs to the takeoff altitude (the vehicle here stays put).
            for _ in 0..3000 {
                now = now.add_micros(PERIOD_US);
                ap.begin(now);
                ap.step(&Readings::nav(NavSample::at_rest(now, GRAVITY_M_S2)));
            }
            let z = ap.navigator().setpoint().pos.pos_ned_m.z;
            assert!((-z - expected_alt).abs() < 0.05, "param7 {param7}: setpoint at {} m", -z);
        }
    }

    #[test]
    fn controller_switch_is_refused_while_manoeuvring_and_accepted_disarmed() {
        let (mut ap, now) = ready();
        let idx = ParamId::PLB_CTRL.index() as u16;
        assert!(ap.vehicle.param_set(idx, 0.0).is_ok(), "disarmed");
        assert_eq!(ap.vehicle.arm(true, false).result, CmdResult::Accepted);
        // Armed, in the air (10 m up, climbing) and moving at 2 m/s: refused, the old value stays.
        assert_eq!(ap.vehicle.takeoff(None).result, CmdResult::Accepted);
        let mut s = NavSample::at_rest(now, GRAVITY_M_S2);
        s.pos_ned_m.z = -10.0;
        s.vel_ned_m_s = Vector3::new(2.0, 0.0, -1.0);
        let mut t = now;
        for _ in 0..200 {
            t = t.add_micros(PERIOD_US);
            s.t_valid = t;
            ap.begin(t);
            ap.step(&Readings::nav(s));
        }
        assert!(!ap.navigator().is_landed());
        assert_eq!(ap.vehicle.param_set(idx, 4.0), Err(mav::ParamSetError::PermissionDenied));
        assert_eq!(ap.core().params().get(ParamId::PLB_CTRL), 0.0);
    }

    /// A hover as the test samples give it: a slow climb (below SWITCH_MAX_SPEED_M_S) keeps the
    /// land detector (LNDMC_Z_VEL_MAX) from seeing the samples' zero thrust as a landing.
    const HOVER_M_S: Vector3<f32> = Vector3::new(0.0, 0.0, -0.3);

    /// Armed, taken off and flying `vel` at `alt_m` above home for 2 s of samples, in Hold.
    fn airborne(alt_m: f32, vel: Vector3<f32>) -> (Autopilot<8>, Instant) {
        let (mut ap, now) = ready();
        assert_eq!(ap.vehicle.arm(true, false).result, CmdResult::Accepted);
        assert_eq!(ap.vehicle.takeoff(None).result, CmdResult::Accepted);
        let mut s = NavSample::at_rest(now, GRAVITY_M_S2);
        s.pos_ned_m.z = -alt_m;
        s.vel_ned_m_s = vel;
        let mut t = now;
        for k in 0..200 {
            t = t.add_micros(PERIOD_US);
            s.t_valid = t;
            ap.begin(t);
            if k == 100 {
                assert_eq!(ap.vehicle.set_mode(Px4Mode::AutoLoiter).result, CmdResult::Accepted);
            }
            ap.step(&Readings::nav(s));
        }
        assert!(!ap.navigator().is_landed());
        (ap, t)
    }

    #[test]
    fn airframe_parameters_are_refused_in_flight_and_gains_only_in_a_steady_hover() {
        // Issue 11.1: PLB_FMAX=0.1, PLB_FMIN=1000 and PLB_MASS=200 in a hover were accepted.
        let (mut ap, _) = airborne(5.0, HOVER_M_S);
        assert_eq!(ap.navigator().mode(), FlightMode::Hold);
        for (id, v) in [(ParamId::PLB_FMAX, 0.1), (ParamId::PLB_FMIN, 1000.0), (ParamId::PLB_MASS, 200.0)] {
            let old = ap.core().params().get(id);
            assert_eq!(ap.vehicle.param_set(id.index() as u16, v), Err(mav::ParamSetError::PermissionDenied));
            assert_eq!(ap.core().params().get(id), old, "{id:?}");
        }
        // A refusal says why.
        let said_why = core::iter::from_fn(|| ap.vehicle.next_event())
            .any(|e| matches!(e, Event::StatusText(t) if t.text.contains("disarmed")));
        assert!(said_why);
        // Gains in a steady hover: accepted; any-time values: accepted.
        assert_eq!(ap.vehicle.param_set(ParamId::PLB_ATT_WN.index() as u16, 10.0), Ok(()));
        assert_eq!(ap.vehicle.param_set(ParamId::MPC_XY_CRUISE.index() as u16, 3.0), Ok(()));
        // Moving: gains refused, any-time values still accepted.
        let (mut ap, _) = airborne(5.0, Vector3::new(2.0, 0.0, HOVER_M_S.z));
        let wn = ParamId::PLB_ATT_WN.index() as u16;
        assert_eq!(ap.vehicle.param_set(wn, 10.0), Err(mav::ParamSetError::PermissionDenied));
        assert_eq!(ap.vehicle.param_set(ParamId::MPC_XY_CRUISE.index() as u16, 3.0), Ok(()));
        // Disarmed: everything within range.
        let (mut ap, _) = ready();
        assert_eq!(ap.vehicle.param_set(ParamId::PLB_MASS.index() as u16, 20.0), Ok(()));
    }

    #[test]
    fn only_ground_station_heartbeats_keep_the_datalink_and_its_loss_shows_in_heartbeat() {
        use crate::frame::FrameWriter;
        use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage, MavType};
        let hb = |w: &mut FrameWriter, mavtype: MavType| {
            let mut buf = [0u8; 64];
            let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA { mavtype, ..HEARTBEAT_DATA::default() });
            let n = w.encode(&msg, &mut buf).unwrap_or(0);
            buf[..n].to_vec()
        };
        let (mut ap, mut t) = airborne(5.0, HOVER_M_S);
        let mut gcs = FrameWriter::new(245, 190);
        let mut other = FrameWriter::new(42, 1);
        assert!(ap.receive(0, &hb(&mut gcs, MavType::MAV_TYPE_GCS)));
        assert_eq!(ap.endpoint().gcs_heartbeat(), Some(t));
        let mut s = NavSample::at_rest(t, GRAVITY_M_S2);
        s.pos_ned_m.z = -5.0;
        s.vel_ned_m_s = HOVER_M_S;
        // 11 s of another vehicle's and a companion computer's heartbeats: not a ground station.
        for k in 0..1100 {
            t = t.add_micros(PERIOD_US);
            s.t_valid = t;
            ap.begin(t);
            if k % 100 == 0 {
                assert!(ap.receive(0, &hb(&mut other, MavType::MAV_TYPE_QUADROTOR)));
                assert!(ap.receive(1, &hb(&mut other, MavType::MAV_TYPE_ONBOARD_CONTROLLER)));
            }
            ap.step(&Readings::nav(s));
        }
        assert_eq!(ap.navigator().mode(), FlightMode::Rtl, "NAV_DLL_ACT 2 (RTL)");
        assert_eq!(ap.vehicle.status().state, mav::SystemState::Critical);
        let said = core::iter::from_fn(|| ap.vehicle.next_event()).any(
            |e| matches!(e, Event::StatusText(t) if t.text.as_str() == "Failsafe: data link lost, returning"),
        );
        assert!(said);
    }

    /// Frames from a ground station (245/190), unsigned or signed with `sig` on link id 0.
    fn gcs_frame(
        w: &mut crate::frame::FrameWriter,
        msg: &mavlink::dialects::common::MavMessage,
        sig: Option<&mut crate::signing::Signing>,
    ) -> std::vec::Vec<u8> {
        let mut buf = [0u8; crate::frame::MAX_RX_FRAME_LEN];
        let n = w.encode(msg, &mut buf).unwrap_or(0);
        match sig {
            None => buf[..n].to_vec(),
            Some(sig) => {
                let mut out = [0u8; crate::frame::MAX_RX_FRAME_LEN];
                let m = crate::frame::sign_frame(&buf[..n], sig, 0, &mut out).unwrap_or(0);
                out[..m].to_vec()
            }
        }
    }

    fn sign_cfg(value: f32) -> mavlink::dialects::common::MavMessage {
        use mavlink::dialects::common::{MavMessage, MavParamType, PARAM_SET_DATA};
        // PX4's bytewise integer encoding: the int's bits in the float field.
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: f32::from_bits(value as u32),
            target_system: 1,
            target_component: crate::COMP_ID,
            param_id: "MAV_SIGN_CFG".into(),
            param_type: MavParamType::MAV_PARAM_TYPE_INT32,
        })
    }

    fn hold_cmd() -> mavlink::dialects::common::MavMessage {
        use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage};
        // An unknown user command: answered UNSUPPORTED, changes nothing.
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: crate::COMP_ID,
            command: MavCmd::MAV_CMD_WAYPOINT_USER_1,
            ..COMMAND_LONG_DATA::default()
        })
    }

    #[test]
    fn the_signing_policy_is_mav_sign_cfg_and_changes_only_over_a_signed_link_without_restart() {
        use crate::signing::{Refusal, SecretKey, SignPolicy, Signing, TICKS_PER_S};
        let (mut ap, now) = ready();
        let t0 = 380_000_000 * TICKS_PER_S;
        let key = SecretKey([0x42; 32]);
        let cfg = |ap: &Autopilot<8>| ap.core().params().get(ParamId::MAV_SIGN_CFG);
        assert_eq!(cfg(&ap), 0.0, "PX4's default: off");
        ap.set_trusted_link(Some(Link::Api));
        ap.set_signing(Some(key.clone()), t0, None);
        assert_eq!(cfg(&ap), 2.0, "a key from the command line: required everywhere");
        let mut w = crate::frame::FrameWriter::new(245, 190);
        let mut gcs = Signing::new(key.clone(), t0);
        ap.begin(now);
        // 2: unsigned refused on both links, the trusted one too.
        assert!(!ap.receive(1, &gcs_frame(&mut w, &hold_cmd(), None)));
        assert!(!ap.receive(0, &gcs_frame(&mut w, &sign_cfg(0.0), None)));
        assert_eq!(ap.endpoint().signing_refused_for(Refusal::Unsigned), 2);
        assert_eq!(cfg(&ap), 2.0, "an unsigned PARAM_SET cannot turn signing off");
        // A signed PARAM_SET to 1: the trusted link takes unsigned frames at the next frame.
        assert!(ap.receive(0, &gcs_frame(&mut w, &sign_cfg(1.0), Some(&mut gcs))));
        assert_eq!(cfg(&ap), 1.0);
        assert!(ap.receive(1, &gcs_frame(&mut w, &hold_cmd(), None)));
        assert!(!ap.receive(0, &gcs_frame(&mut w, &hold_cmd(), None)));
        // Over the unsigned trusted link the policy itself does not change.
        assert!(ap.receive(1, &gcs_frame(&mut w, &sign_cfg(0.0), None)));
        assert_eq!(cfg(&ap), 1.0, "the trusted link is not authenticated");
        // Signed over the trusted link: verified, so it may.
        assert!(ap.receive(1, &gcs_frame(&mut w, &sign_cfg(2.0), Some(&mut gcs))));
        assert_eq!(cfg(&ap), 2.0);
        assert!(ap.receive(0, &gcs_frame(&mut w, &sign_cfg(1.0), Some(&mut gcs))));
        // A forged one over the trusted link: taken as unsigned, so not for the policy.
        let mut forger = Signing::new(SecretKey([0x43; 32]), t0 + 1_000_000);
        assert!(ap.receive(1, &gcs_frame(&mut w, &sign_cfg(0.0), Some(&mut forger))));
        assert_eq!(cfg(&ap), 1.0);
        // Signed, to 0: everything accepted as without signing.
        assert!(ap.receive(0, &gcs_frame(&mut w, &sign_cfg(0.0), Some(&mut gcs))));
        assert_eq!(ap.endpoint().signing_policy(), SignPolicy::Off);
        assert!(ap.receive(0, &gcs_frame(&mut w, &hold_cmd(), None)));
        // Off: anyone may turn it back on (as PARAM_SET of any other value), disarmed only.
        assert!(ap.receive(0, &gcs_frame(&mut w, &sign_cfg(2.0), None)));
        assert_eq!(ap.endpoint().signing_policy(), SignPolicy::Always);
        assert!(!ap.receive(0, &gcs_frame(&mut w, &hold_cmd(), None)));
        // The key is not a parameter: no row of the table holds it.
        assert!(ap.vehicle.param_index("MAV_SIGN_KEY").is_none());
    }

    #[test]
    fn the_key_and_its_time_persist_through_the_key_store_and_old_frames_stay_refused_after_a_reboot() {
        use crate::signing::{NEW_STREAM_WINDOW, Refusal, SecretKey, Signing, TICKS_PER_S};
        use plumb_hal::RamKeyStore;
        let (mut ap, now) = ready();
        let t0 = 380_000_000 * TICKS_PER_S;
        let key = SecretKey([0x17; 32]);
        let mut store = RamKeyStore::default();
        ap.set_signing(Some(key.clone()), t0, None);
        assert_eq!(ap.sync_key_store(&mut store, now), Ok(true), "a new key is stored at once");
        assert_eq!(ap.sync_key_store(&mut store, now.add_micros(1_000_000)), Ok(false));
        // The ground station's frames move signing time on; the next periodic save keeps it.
        let mut w = crate::frame::FrameWriter::new(245, 190);
        let late = t0 + 600 * TICKS_PER_S;
        let mut gcs = Signing::new(key.clone(), late);
        ap.begin(now);
        assert!(ap.receive(0, &gcs_frame(&mut w, &hold_cmd(), Some(&mut gcs))));
        assert_eq!(ap.sync_key_store(&mut store, now.add_micros(KEY_SAVE_PERIOD_US)), Ok(true));
        let rec = store.record.unwrap();
        assert_eq!(rec.key, key.0);
        assert!(rec.timestamp > late, "the stored time is the newest seen");
        // Reboot without a clock (0): the stored time is local time.
        let (mut ap2, now2) = ready();
        assert_eq!(ap2.load_signing_key(&mut store, 0), Ok(true));
        ap2.set_signing_policy(crate::signing::SignPolicy::Always);
        ap2.begin(now2);
        let mut old = Signing::new(key.clone(), rec.timestamp - NEW_STREAM_WINDOW - 2);
        assert!(!ap2.receive(0, &gcs_frame(&mut w, &hold_cmd(), Some(&mut old))));
        assert_eq!(ap2.endpoint().signing_refused_for(Refusal::Replay), 1);
        assert!(ap2.receive(0, &gcs_frame(&mut w, &hold_cmd(), Some(&mut gcs))));
        // SETUP_SIGNING with a new key: stored at once; an all-zero key erases it.
        let setup = |k: [u8; 32], ts: u64| {
            use mavlink::dialects::common::{MavMessage, SETUP_SIGNING_DATA};
            MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
                initial_timestamp: ts,
                target_system: 1,
                target_component: crate::COMP_ID,
                secret_key: k,
            })
        };
        ap2.receive(0, &gcs_frame(&mut w, &setup([0x99; 32], late), Some(&mut gcs)));
        assert_eq!(ap2.sync_key_store(&mut store, now2), Ok(true));
        assert_eq!(store.record.map(|r| r.key), Some([0x99; 32]));
        let mut gcs2 = Signing::new(SecretKey([0x99; 32]), late + 10 * TICKS_PER_S);
        ap2.receive(0, &gcs_frame(&mut w, &setup([0; 32], 0), Some(&mut gcs2)));
        assert_eq!(ap2.sync_key_store(&mut store, now2), Ok(true));
        assert_eq!(store.record, None);
        assert_eq!(ap2.core().params().get(ParamId::MAV_SIGN_CFG), 0.0, "no key: signing off");
    }

    #[test]
    fn battery_levels_show_in_heartbeat_and_sys_status_health_as_px4() {
        use plumb_hal::{BatteryStatus, BoardStatus};
        let (mut ap, mut t) = airborne(5.0, HOVER_M_S);
        let mut s = NavSample::at_rest(t, GRAVITY_M_S2);
        s.pos_ned_m.z = -5.0;
        s.vel_ned_m_s = HOVER_M_S;
        let mut fly = |ap: &mut Autopilot<8>, remaining: f32| {
            t = t.add_micros(PERIOD_US);
            s.t_valid = t;
            ap.begin(t);
            let battery =
                BatteryStatus { voltage_v: 44.0, remaining: Some(remaining), ..BatteryStatus::default() };
            let status =
                BoardStatus { battery: Some(battery), health: Some(SensorHealth::ALL_OK), gps: None };
            ap.step(&Readings { nav: s, payload: None, status });
            (ap.vehicle.status().state, ap.vehicle.telemetry().health.sensors.battery)
        };
        // Low: a warning only; Critical: RTL, CRITICAL and unhealthy; Emergency: EMERGENCY.
        assert_eq!(fly(&mut ap, 0.12), (mav::SystemState::Active, true));
        assert_eq!(ap.navigator().mode(), FlightMode::Hold);
        assert_eq!(fly(&mut ap, 0.06), (mav::SystemState::Critical, false));
        assert_eq!(ap.navigator().mode(), FlightMode::Rtl);
        assert_eq!(fly(&mut ap, 0.04), (mav::SystemState::Emergency, false));
        assert_eq!(ap.navigator().mode(), FlightMode::Land);
        let texts: heapless::Vec<_, 16> = core::iter::from_fn(|| ap.vehicle.next_event())
            .filter_map(|e| match e {
                Event::StatusText(t) => Some((t.severity, t.text)),
                _ => None,
            })
            .collect();
        let has = |sev: Severity, txt: &str| texts.iter().any(|(s, t)| *s == sev && t.as_str() == txt);
        assert!(has(Severity::Warning, "Low battery level! Return advised"), "{texts:?}");
        assert!(has(Severity::Critical, "Critical battery level! Returning"), "{texts:?}");
        assert!(has(Severity::Emergency, "Emergency battery level! Landing"), "{texts:?}");
    }

    #[test]
    fn every_breach_text_fits_a_statustext() {
        use nav::{FenceAction as A, FenceViolation as V};
        for v in [V::OutsideInclusion, V::InsideExclusion, V::MaxHorizontal, V::MaxVertical] {
            for a in [A::Warning, A::Hold, A::Rtl, A::Land] {
                let full = breach_text(v, a).map(|t| t.text.len());
                assert!(full.is_some_and(|n| n < crate::STATUSTEXT_LEN), "{v:?} {a:?}: cut");
            }
            assert_eq!(breach_text(v, A::None), None);
            assert!(nav::NavRefusal::TargetOutsideFence(v).reason().len() <= crate::STATUSTEXT_LEN);
            assert!(nav::NavRefusal::OutsideFence(v).reason().len() <= crate::STATUSTEXT_LEN);
        }
    }

    fn fence_item(cmd: fence::PlanCommand, p1: f32, north: f32, east: f32) -> PlanItem {
        let g = HOME.local_to_global([north, east, 0.0]);
        PlanItem {
            command: cmd,
            frame: mav::MissionFrame::GlobalInt,
            params: [p1, 0.0, 0.0, 0.0],
            lat_e7: g.lat_e7,
            lon_e7: g.lon_e7,
            alt_m: 0.0,
        }
    }

    #[test]
    fn fence_and_rally_lists_load_in_process_through_the_upload_validation() {
        use fence::PlanCommand as C;
        let (mut ap, _) = ready();
        let square: [PlanItem; 4] = [(-30.0, -30.0), (30.0, -30.0), (30.0, 30.0), (-30.0, 30.0)]
            .map(|(n, e)| fence_item(C::PolygonInclusion, 4.0, n, e));
        assert_eq!(ap.load_fence_items(&square), Ok(()));
        assert_eq!(ap.navigator().fence().shapes().len(), 1);
        assert_eq!(ap.vehicle.plan_count(PlanKind::Fence), 4);
        assert_eq!(ap.vehicle.plan_item(PlanKind::Fence, 2), Some(square[2]));
        // A refusal names the item, keeps the old fence and says why.
        let mut bad = square;
        bad[1].params[0] = 5.0;
        let r = ap.load_fence_items(&bad);
        assert_eq!(r.map_err(|e| (e.index, e.error)), Err((1, MissionError::InvalidParam(1))));
        assert_eq!(ap.vehicle.plan_count(PlanKind::Fence), 4);
        let said = core::iter::from_fn(|| ap.vehicle.next_event())
            .any(|e| matches!(e, Event::StatusText(t) if t.text.starts_with("Fence item 1:")));
        assert!(said);
        // Rally: one point 20 m north; a fence command there is refused.
        let rally = [fence_item(C::RallyPoint, 0.0, 20.0, 0.0)];
        assert_eq!(ap.load_rally_items(&rally), Ok(()));
        assert!((ap.navigator().rally_points().points()[0].x - 20.0).abs() < 0.05);
        assert!(ap.load_rally_items(&square[..1]).is_err());
        // SYS_STATUS: the geofence is present and healthy (not breached, on the ground).
        assert_eq!(ap.vehicle.telemetry().health.geofence, Some(true));
        // A mission outside is refused with a text naming the item.
        let wp = mav::MissionItem {
            command: MissionCommand::Waypoint,
            frame: mav::MissionFrame::GlobalRelativeAltInt,
            params: [0.0; 4],
            lat_e7: fence_item(C::RallyPoint, 0.0, 40.0, 0.0).lat_e7,
            lon_e7: HOME.lon_e7,
            alt_m: 5.0,
            autocontinue: true,
        };
        assert_eq!(ap.vehicle.mission_accept(&[wp]), Err(MissionError::Denied));
        let said = core::iter::from_fn(|| ap.vehicle.next_event())
            .any(|e| matches!(e, Event::StatusText(t) if t.text.starts_with("Mission item 0: outside")));
        assert!(said);
        // An empty list clears the fence.
        assert_eq!(ap.load_fence_items(&[]), Ok(()));
        assert!(ap.navigator().fence().is_empty());
        assert_eq!(ap.vehicle.telemetry().health.geofence, None);
    }

    #[test]
    fn a_nan_takeoff_while_hovering_does_not_descend() {
        // Issue 11.6: a NaN takeoff at 5 m went down to MIS_TAKEOFF_ALT (2.5 m).
        let (mut ap, mut t) = airborne(5.0, HOVER_M_S);
        let mut s = NavSample::at_rest(t, GRAVITY_M_S2);
        s.pos_ned_m.z = -5.0;
        s.vel_ned_m_s = HOVER_M_S;
        let mut fly = |ap: &mut Autopilot<8>, ticks: usize| {
            for _ in 0..ticks {
                t = t.add_micros(PERIOD_US);
                s.t_valid = t;
                ap.begin(t);
                ap.step(&Readings::nav(s));
            }
            -ap.navigator().setpoint().pos.pos_ned_m.z
        };
        // Reposition to 5 m above home, the vehicle (the samples) already there.
        let to_5_m = Reposition {
            north_east_m: None,
            down_m: Some(-5.0),
            yaw_rad: None,
            ground_speed_m_s: None,
            change_mode: true,
        };
        assert_eq!(ap.vehicle.reposition(&to_5_m).result, CmdResult::Accepted);
        let before = fly(&mut ap, 1500);
        assert!((before - 5.0).abs() < 0.1, "hold at {before} m");
        assert_eq!(ap.vehicle.takeoff(None).result, CmdResult::Accepted);
        let after = fly(&mut ap, 1000);
        assert!(after > 4.9, "the setpoint went down to {after} m");
    }
}
