//! The [`Navigator`]: the mode machine and the auto-disarm timers around the land detector and
//! the shaper; the mission runner ([`mission_run`]) and the land/RTL phases ([`land`]) are its
//! own files. See the [module docs](super) for the transition table.

mod failsafes;
mod geofence;
mod land;
mod mission_run;

use nalgebra::Vector3;
use plumb_hal::Instant;

use crate::flight::{Setpoint, valid_at};
use crate::math::{clamp, e3, euler_zyx, finite3, wrap_pi};
use crate::pos_ibks::PosRef;
use crate::timing::DT_S;

use super::config::NavConfig;
use super::failsafe::FailsafeMonitor;
use super::fence::Geofence;
use super::land_detector::{LandDetector, LandDetectorInput, LandTransition};
use super::mission::{
    ItemError, MAX_ITEM_ALT_M, MAX_ITEM_DISTANCE_M, Mission, MissionProgress, MissionState,
};
use super::mode::{FlightMode, LandedState};
use super::shaper::{Shaper, ShaperLimits, ShaperTarget};
use super::types::{
    DisarmReason, Failsafe, NavEvent, NavEvents, NavOutput, NavRefusal, OffboardSetpoint, VehicleState,
};
use land::{LandPhase, RtlPhase};
use mission_run::{ItemPhase, MissionExec};

/// On the ground and armed, the setpoint sits this far below the vehicle \[m\], so that the
/// position law asks for well under hover thrust and the motors run near idle (`PLB_FMIN`):
/// the vertical P-PID chain `K_Po·K_Pw` ≈ 5 /s² turns 2 m into ≈ 10 m/s² less than hover, and
/// IBKS (`K_p·K_v` = 4.5 /s²) about the same. A landing descent stops its path this far below
/// the vehicle too, so that touchdown hands over to the ground setpoint without a jump.
pub const GROUND_PUSH_M: f32 = 2.0;

/// A target this far above a landed vehicle \[m\] makes it take off.
pub const LIFTOFF_INTENT_M: f32 = 0.5;

/// OFFBOARD is accepted only if a setpoint arrived this recently \[µs\] (PX4 checks ≈ 0.5 s;
/// MAVSDK streams at 20 Hz), or within `COM_OF_LOSS_T` if that is shorter.
pub const OFFBOARD_ACCEPT_US: u64 = 500_000;

/// Navigation invalid this long in the air raises [`Failsafe::NavigationLoss`] and lands \[µs\].
pub const NAV_LOSS_FAILSAFE_US: u64 = 500_000;

/// Counters, for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NavStats {
    /// Steps run.
    pub steps: u64,
    /// Steps with an invalid (non-finite or stale) vehicle state; the setpoint was held.
    pub nav_invalid: u32,
    /// Events dropped because the step's queue was full.
    pub events_dropped: u32,
    /// Offboard setpoints refused (non-finite, or neither position nor velocity).
    pub setpoints_refused: u32,
    /// Steps whose new setpoint was not finite (the previous one was kept).
    pub setpoint_non_finite: u32,
    /// Targets refused because they lie outside the geofence (offboard setpoints included).
    pub fence_refused: u32,
}

/// What the mode asks of the shaper this period.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Guidance {
    /// Stay on the ground, motors near idle.
    GroundIdle,
    /// Shape toward a target.
    Shaped(ShaperTarget, ShaperLimits),
    /// Pass an offboard trajectory through.
    Follow(PosRef),
}

/// The mode and what it is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum ModeState {
    Hold { target: Option<Vector3<f32>>, reposition: bool },
    Takeoff { alt_m: f32, target: Option<Vector3<f32>> },
    Mission,
    Rtl(RtlPhase),
    Land(LandPhase),
    Offboard,
}

impl ModeState {
    fn mode(&self) -> FlightMode {
        match self {
            ModeState::Hold { .. } => FlightMode::Hold,
            ModeState::Takeoff { .. } => FlightMode::Takeoff,
            ModeState::Mission => FlightMode::Mission,
            ModeState::Rtl(_) => FlightMode::Rtl,
            ModeState::Land(_) => FlightMode::Land,
            ModeState::Offboard => FlightMode::Offboard,
        }
    }
}

/// The navigator: modes, missions, land detection and setpoint shaping. Pure logic: each
/// [`step`](Self::step) takes the vehicle state and `now`, and returns the setpoint, the arm
/// state and the events; commands take effect at once and are reported at the next step.
#[derive(Debug, Clone)]
pub struct Navigator {
    cfg: NavConfig,
    armed: bool,
    took_off: bool,
    mode: ModeState,
    mission: Mission,
    exec: MissionExec,
    speed_override_m_s: Option<f32>,
    home_ned_m: Option<Vector3<f32>>,
    yaw_rad: f32,
    last_state: Option<VehicleState>,
    nav_bad_since: Option<Instant>,
    detector: LandDetector,
    shaper: Shaper,
    setpoint: Setpoint,
    ground_idle_since: Option<Instant>,
    offboard: Option<(OffboardSetpoint, Instant)>,
    failsafe: Option<Failsafe>,
    external_failsafe: bool,
    failsafes: FailsafeMonitor,
    landed_state: LandedState,
    pending: NavEvents,
    stats: NavStats,
    geofence: Geofence,
}

impl Default for Navigator {
    fn default() -> Self {
        Self::new(NavConfig::default())
    }
}

impl Navigator {
    /// A disarmed navigator in Hold, landed, with no mission.
    pub fn new(cfg: NavConfig) -> Self {
        Self {
            cfg,
            armed: false,
            took_off: false,
            mode: ModeState::Hold { target: None, reposition: false },
            mission: Mission::new(),
            exec: MissionExec::new(),
            speed_override_m_s: None,
            home_ned_m: None,
            yaw_rad: 0.0,
            last_state: None,
            nav_bad_since: None,
            detector: LandDetector::new(),
            shaper: Shaper::new(Vector3::zeros()),
            setpoint: Setpoint::default(),
            ground_idle_since: None,
            offboard: None,
            failsafe: None,
            external_failsafe: false,
            failsafes: FailsafeMonitor::new(),
            landed_state: LandedState::OnGround,
            pending: NavEvents::new(),
            stats: NavStats::default(),
            geofence: Geofence::default(),
        }
    }

    // ----- queries -------------------------------------------------------------------------

    /// The configuration in force.
    pub fn config(&self) -> &NavConfig {
        &self.cfg
    }

    /// Replace the configuration (after a parameter change); flight continues.
    pub fn set_config(&mut self, cfg: NavConfig) {
        self.cfg = cfg;
    }

    /// The flight mode.
    pub fn mode(&self) -> FlightMode {
        self.mode.mode()
    }

    /// Motors armed.
    pub fn is_armed(&self) -> bool {
        self.armed
    }

    /// On the ground, per the land detector (always while disarmed).
    pub fn is_landed(&self) -> bool {
        self.detector.landed()
    }

    /// The landed state of the last step.
    pub fn landed_state(&self) -> LandedState {
        self.landed_state
    }

    /// Home \[m, NED\]: the position at the last arming.
    pub fn home_ned_m(&self) -> Option<Vector3<f32>> {
        self.home_ned_m
    }

    /// The last setpoint.
    pub fn setpoint(&self) -> &Setpoint {
        &self.setpoint
    }

    /// The mission.
    pub fn mission(&self) -> &Mission {
        &self.mission
    }

    /// The failsafe in force, if any (a datalink or battery failsafe in force carries
    /// [`Reaction::Continue`](super::failsafe::Reaction): its reaction was reported when raised).
    pub fn failsafe(&self) -> Option<Failsafe> {
        self.failsafe.or_else(|| self.monitor_failsafe()).or(if self.external_failsafe {
            Some(Failsafe::External)
        } else {
            None
        })
    }

    /// Counters.
    pub fn stats(&self) -> NavStats {
        self.stats
    }

    /// The horizontal cruise speed in force \[m/s\] (a speed change, else `MPC_XY_CRUISE`).
    pub fn cruise_speed_m_s(&self) -> f32 {
        self.speed_override_m_s.unwrap_or(self.cfg.xy_cruise_m_s)
    }

    /// The sprayer's output: on while the mission's last Spray item left it on and the
    /// vehicle is armed, in the air and flying the mission (not yet complete). Leaving Mission
    /// (Hold, RTL, Land) stops it; coming back resumes it, as the item still stands. (PX4 has no
    /// sprayer; ArduPilot's also stops outside Auto.)
    pub fn spray_on(&self) -> bool {
        self.exec.spray
            && self.armed
            && !self.detector.landed()
            && self.mode() == FlightMode::Mission
            && !self.exec.complete
    }

    /// Mission progress (MISSION_CURRENT): once complete, `current` stays on the last item.
    pub fn mission_progress(&self) -> MissionProgress {
        let total = self.mission.len() as u16;
        let state = if self.mission.is_empty() {
            MissionState::NoMission
        } else if self.exec.complete {
            MissionState::Complete
        } else if self.armed && self.mode() == FlightMode::Mission {
            MissionState::Active
        } else if self.exec.started {
            MissionState::Paused
        } else {
            MissionState::NotStarted
        };
        let current = self.exec.current.min(total.saturating_sub(1));
        MissionProgress { current, total, state }
    }

    // ----- commands ------------------------------------------------------------------------

    /// Arm after the pre-arm checks: navigation valid and recent, attitude within
    /// `PLB_ARM_TILT`, no failsafe, a mode that allows arming (Hold, Takeoff, Mission with a
    /// mission, Offboard with recent setpoints). Sets home here. Arming twice is accepted.
    pub fn arm(&mut self, now: Instant) -> Result<(), NavRefusal> {
        if self.armed {
            return Ok(());
        }
        let vs = self.prearm_check(now)?;
        self.armed = true;
        self.took_off = false;
        self.ground_idle_since = None;
        self.home_ned_m = Some(vs.pos_ned_m);
        self.track_yaw(&vs);
        if self.mode() == FlightMode::Mission {
            self.mission_enter();
        }
        self.emit(NavEvent::Armed);
        Ok(())
    }

    /// Disarm. Refused in the air unless `force` (kill). Disarming twice is accepted.
    pub fn disarm(&mut self, force: bool) -> Result<(), NavRefusal> {
        if !self.armed {
            return Ok(());
        }
        if !force && !self.detector.landed() {
            return Err(NavRefusal::InAir);
        }
        self.do_disarm(if force { DisarmReason::Forced } else { DisarmReason::Command });
        Ok(())
    }

    /// Switch mode (DO_SET_MODE). Hold is always accepted; Mission needs a mission, RTL a
    /// home, Offboard a setpoint within [`OFFBOARD_ACCEPT_US`]. Asking for the current mode is
    /// accepted and changes nothing (MAVSDK retransmits), except that Hold ends a reposition.
    pub fn set_mode(&mut self, mode: FlightMode, now: Instant) -> Result<(), NavRefusal> {
        if mode == self.mode() {
            // Hold during a reposition stops there (MAVSDK `hold()` after `goto_location()`).
            if let ModeState::Hold { target, reposition } = &mut self.mode
                && *reposition
            {
                *target = None;
                *reposition = false;
            }
            return Ok(());
        }
        match mode {
            FlightMode::Mission if self.mission.is_empty() => return Err(NavRefusal::NoMission),
            FlightMode::Mission => {
                self.check_mission_fence(&self.mission).map_err(|(_, v)| NavRefusal::TargetOutsideFence(v))?
            }
            FlightMode::Rtl if self.home_ned_m.is_none() => return Err(NavRefusal::NoHome),
            FlightMode::Offboard
                if !self.offboard_recent(now, OFFBOARD_ACCEPT_US.min(self.cfg.offboard_loss_us)) =>
            {
                return Err(NavRefusal::NoOffboardSetpoint);
            }
            _ => {}
        }
        self.operator_took_over();
        self.enter_mode(mode);
        Ok(())
    }

    /// Take off (NAV_TAKEOFF) to `alt_m` above home, `None` for `MIS_TAKEOFF_ALT`, then Hold.
    /// Needs the motors armed.
    pub fn takeoff(&mut self, alt_m: Option<f32>) -> Result<(), NavRefusal> {
        if !self.armed {
            return Err(NavRefusal::NotArmed);
        }
        let alt_m = match alt_m {
            None => self.cfg.takeoff_alt_m,
            Some(a) if a.is_finite() && a > 0.0 && a <= MAX_ITEM_ALT_M => a,
            Some(_) => return Err(NavRefusal::InvalidArgument),
        };
        let here = self.last_state.map_or_else(|| self.home_ned_m.unwrap_or_default(), |s| s.pos_ned_m);
        self.fence_target(&Vector3::new(here.x, here.y, self.home_z() - alt_m))?;
        self.operator_took_over();
        match self.mode {
            ModeState::Takeoff { alt_m: a, .. } if a == alt_m => {}
            _ => {
                if self.mode() != FlightMode::Takeoff {
                    self.emit(NavEvent::ModeChanged(FlightMode::Takeoff));
                }
                self.mode = ModeState::Takeoff { alt_m, target: None };
            }
        }
        Ok(())
    }

    /// Land here (NAV_LAND).
    pub fn land(&mut self) {
        self.operator_took_over();
        if self.mode() != FlightMode::Land {
            self.enter_mode(FlightMode::Land);
        }
    }

    /// Go to `pos_ned_m`, then Hold there (DO_REPOSITION; the mode becomes Hold). `yaw_rad`
    /// `None` keeps the yaw. Needs the vehicle armed and in the air. DO_REPOSITION's NaN
    /// ("keep") components are the caller's to fill, e.g. from [`setpoint`](Self::setpoint).
    pub fn reposition(&mut self, pos_ned_m: Vector3<f32>, yaw_rad: Option<f32>) -> Result<(), NavRefusal> {
        if !self.armed {
            return Err(NavRefusal::NotArmed);
        }
        if self.detector.landed() {
            return Err(NavRefusal::NotInAir);
        }
        let home_z = self.home_ned_m.map_or(0.0, |h| h.z);
        let ok = finite3(&pos_ned_m)
            && pos_ned_m.xy().norm() <= MAX_ITEM_DISTANCE_M
            && home_z - pos_ned_m.z >= 0.0
            && home_z - pos_ned_m.z <= MAX_ITEM_ALT_M
            && yaw_rad.is_none_or(f32::is_finite);
        if !ok {
            return Err(NavRefusal::InvalidArgument);
        }
        self.fence_target(&pos_ned_m)?;
        self.operator_took_over();
        if self.mode() != FlightMode::Hold {
            self.emit(NavEvent::ModeChanged(FlightMode::Hold));
        }
        self.mode = ModeState::Hold { target: Some(pos_ned_m), reposition: true };
        if let Some(y) = yaw_rad {
            self.yaw_rad = y;
        }
        Ok(())
    }

    /// Change the horizontal cruise speed (DO_CHANGE_SPEED) \[m/s\], capped at
    /// `MPC_XY_VEL_MAX`; `None` returns to `MPC_XY_CRUISE` (DO_CHANGE_SPEED −2; the MAVLink
    /// layer skips −1, "no change"). It applies to missions, RTL and repositions, and lasts
    /// until a mission is loaded or restarts from its first item.
    pub fn change_speed(&mut self, speed_m_s: Option<f32>) -> Result<(), NavRefusal> {
        match speed_m_s {
            None => self.speed_override_m_s = None,
            Some(v) if v.is_finite() && v > 0.0 => {
                self.speed_override_m_s = Some(v.min(self.cfg.xy_vel_max_m_s))
            }
            Some(_) => return Err(NavRefusal::InvalidArgument),
        }
        Ok(())
    }

    /// An offboard setpoint received at `now`. Kept in every mode (its time makes OFFBOARD
    /// acceptable), followed only in Offboard.
    pub fn set_offboard_setpoint(&mut self, sp: OffboardSetpoint, now: Instant) -> Result<(), NavRefusal> {
        if !sp.is_valid() {
            self.stats.setpoints_refused = self.stats.setpoints_refused.wrapping_add(1);
            return Err(NavRefusal::InvalidArgument);
        }
        // Issue 11: a position 1e6 m down drove the vehicle into the ground. Home level is the
        // only ground the navigator knows; a position at it (a landing) is accepted.
        if sp.pos_ned_m.is_some_and(|p| p.z > self.home_z()) {
            self.stats.setpoints_refused = self.stats.setpoints_refused.wrapping_add(1);
            return Err(NavRefusal::BelowGround);
        }
        if let Some(p) = &sp.pos_ned_m {
            self.fence_target(p)?;
        }
        self.offboard = Some((sp, now));
        Ok(())
    }

    /// Replace the mission (after an upload). In Mission mode and armed, the new mission is
    /// flown from its first item; an empty one leaves Mission for Hold.
    pub fn load_mission(&mut self, mission: &Mission) {
        self.mission = mission.clone();
        self.exec = MissionExec::new();
        self.speed_override_m_s = None;
        if self.mode() == FlightMode::Mission {
            if self.mission.is_empty() {
                self.enter_mode(FlightMode::Hold);
            } else if self.armed {
                self.exec.started = true;
            }
        }
        if !self.mission.is_empty() {
            self.emit(NavEvent::MissionCurrent(0));
        }
    }

    /// Remove the mission (MISSION_CLEAR_ALL).
    pub fn clear_mission(&mut self) {
        self.load_mission(&Mission::new());
    }

    /// Make item `seq` current (MISSION_SET_CURRENT): the mission continues or starts there.
    pub fn set_current_mission_item(&mut self, seq: u16) -> Result<(), ItemError> {
        if usize::from(seq) >= self.mission.len() {
            return Err(ItemError::Sequence);
        }
        self.exec.current = seq;
        self.exec.phase = ItemPhase::Start;
        self.exec.complete = false;
        self.exec.hold = None;
        self.emit(NavEvent::MissionCurrent(seq));
        Ok(())
    }

    /// Start the mission at item `first` (MISSION_START, or DO_SET_MODE AUTO.MISSION after
    /// MISSION_SET_CURRENT).
    pub fn start_mission(&mut self, first: u16, now: Instant) -> Result<(), NavRefusal> {
        if self.mission.is_empty() {
            return Err(NavRefusal::NoMission);
        }
        self.set_current_mission_item(first).map_err(|_| NavRefusal::InvalidArgument)?;
        self.set_mode(FlightMode::Mission, now)
    }

    /// Raise or clear the failsafe of the integrating layer (battery, link, fence). It blocks
    /// arming; the reaction (e.g. [`set_mode`](Self::set_mode) RTL) is the caller's.
    pub fn set_external_failsafe(&mut self, active: bool) {
        if active && !self.external_failsafe {
            self.emit(NavEvent::Failsafe(Failsafe::External));
        }
        self.external_failsafe = active;
    }

    // ----- the step ------------------------------------------------------------------------

    /// One period at `now` with the vehicle state `vs`.
    pub fn step(&mut self, vs: &VehicleState, now: Instant) -> NavOutput {
        self.stats.steps = self.stats.steps.wrapping_add(1);
        self.last_state = Some(*vs);
        if self.fresh_state(now).is_err() {
            self.stats.nav_invalid = self.stats.nav_invalid.wrapping_add(1);
            let since = *self.nav_bad_since.get_or_insert(now);
            if self.armed
                && !self.detector.landed()
                && now.micros_since(since) >= NAV_LOSS_FAILSAFE_US
                && self.failsafe != Some(Failsafe::NavigationLoss)
            {
                self.failsafe = Some(Failsafe::NavigationLoss);
                self.emit(NavEvent::Failsafe(Failsafe::NavigationLoss));
                if self.mode() != FlightMode::Land {
                    self.enter_mode(FlightMode::Land);
                }
            }
            // The setpoint is held; the core refuses the same sample and holds its commands.
            return self.output();
        }
        self.nav_bad_since = None;
        if self.failsafe == Some(Failsafe::NavigationLoss) {
            self.failsafe = None;
        }

        self.detect_landing(vs, now);
        self.fence_step(vs);

        if self.mode() == FlightMode::Offboard && !self.offboard_recent(now, self.cfg.offboard_loss_us) {
            self.failsafe = Some(Failsafe::OffboardLoss);
            self.emit(NavEvent::Failsafe(Failsafe::OffboardLoss));
            self.enter_mode(FlightMode::Hold);
        }
        self.run_failsafes(now);

        let mut g = if self.armed { self.guidance(vs, now) } else { Guidance::GroundIdle };
        if self.detector.landed() && !self.wants_liftoff(&g, vs) {
            g = Guidance::GroundIdle;
        }
        self.auto_disarm(&g, now);

        let r = match g {
            Guidance::GroundIdle => {
                let p = vs.pos_ned_m + GROUND_PUSH_M * e3();
                if self.armed {
                    // At the landing speed, so that a touchdown continues the descent as it was.
                    let lim = ShaperLimits {
                        dn_m_s: self.cfg.land_speed_m_s,
                        ..self.cfg.auto_limits(self.cfg.xy_cruise_m_s)
                    };
                    self.shaper.step(&ShaperTarget::Position(p), &lim, self.cfg.shaper_wn_rad_s, DT_S)
                } else {
                    self.shaper.reset(p);
                    *self.shaper.output()
                }
            }
            Guidance::Shaped(t, lim) => self.shaper.step(&t, &lim, self.cfg.shaper_wn_rad_s, DT_S),
            Guidance::Follow(r) => self.shaper.follow(&r),
        };
        if !self.armed {
            self.track_yaw(vs);
        }
        let sp = Setpoint { pos: r, yaw_rad: wrap_pi(self.yaw_rad) };
        if finite3(&sp.pos.pos_ned_m)
            && finite3(&sp.pos.vel_ned_m_s)
            && finite3(&sp.pos.acc_ned_m_s2)
            && sp.yaw_rad.is_finite()
        {
            self.setpoint = sp;
        } else {
            self.stats.setpoint_non_finite = self.stats.setpoint_non_finite.wrapping_add(1);
        }

        let ls = self.compute_landed_state();
        if ls != self.landed_state {
            self.landed_state = ls;
            self.emit(NavEvent::LandedStateChanged(ls));
        }
        self.output()
    }

    // ----- internals -----------------------------------------------------------------------

    fn output(&mut self) -> NavOutput {
        NavOutput {
            setpoint: self.setpoint,
            armed: self.armed,
            mode: self.mode(),
            landed_state: self.landed_state,
            mission: self.mission_progress(),
            failsafe: self.failsafe(),
            spray_on: self.spray_on(),
            events: core::mem::take(&mut self.pending),
        }
    }

    // Not inlined: one copy for its thirty-odd call sites (flash).
    #[inline(never)]
    fn emit(&mut self, e: NavEvent) {
        if self.pending.push(e).is_err() {
            self.stats.events_dropped = self.stats.events_dropped.wrapping_add(1);
        }
    }

    /// The last state, if finite and fresh at `now`.
    fn fresh_state(&self, now: Instant) -> Result<VehicleState, NavRefusal> {
        let vs = self.last_state.ok_or(NavRefusal::NoNavigation)?;
        if !vs.is_finite() {
            return Err(NavRefusal::NoNavigation);
        }
        if !valid_at(vs.t_valid, now) {
            return Err(NavRefusal::NavigationStale);
        }
        Ok(vs)
    }

    fn prearm_check(&self, now: Instant) -> Result<VehicleState, NavRefusal> {
        let vs = self.fresh_state(now)?;
        // cos(tilt) = R33 = 1 − 2(q_x² + q_y²).
        let r33 = vs.q_frd_to_ned.to_rotation_matrix().matrix()[(2, 2)];
        if libm::acosf(clamp(r33, -1.0, 1.0)) > self.cfg.arm_tilt_max_rad {
            return Err(NavRefusal::NotLevel);
        }
        if self.failsafe().is_some() {
            return Err(NavRefusal::FailsafeActive);
        }
        self.fence_prearm(&vs)?;
        match self.mode() {
            FlightMode::Hold | FlightMode::Takeoff => Ok(vs),
            FlightMode::Mission if self.mission.is_empty() => Err(NavRefusal::NoMission),
            FlightMode::Mission => Ok(vs),
            FlightMode::Offboard if !self.offboard_recent(now, self.cfg.offboard_loss_us) => {
                Err(NavRefusal::NoOffboardSetpoint)
            }
            FlightMode::Offboard => Ok(vs),
            FlightMode::Rtl | FlightMode::Land => Err(NavRefusal::ModeNotArmable),
        }
    }

    fn offboard_recent(&self, now: Instant, window_us: u64) -> bool {
        self.offboard.is_some_and(|(_, t)| now.micros_since(t) <= window_us)
    }

    /// Take the vehicle's yaw as the yaw setpoint (a degenerate attitude keeps the old one).
    fn track_yaw(&mut self, vs: &VehicleState) {
        let yaw = euler_zyx(&vs.q_frd_to_ned).z;
        if yaw.is_finite() {
            self.yaw_rad = yaw;
        }
    }

    /// An operator's mode command ends the offboard-loss failsafe (its reaction is over).
    fn operator_took_over(&mut self) {
        self.failsafes.operator_took_over();
        if self.failsafe == Some(Failsafe::OffboardLoss) {
            self.failsafe = None;
        }
    }

    fn do_disarm(&mut self, reason: DisarmReason) {
        self.armed = false;
        self.ground_idle_since = None;
        if self.failsafe == Some(Failsafe::OffboardLoss) {
            self.failsafe = None;
        }
        self.emit(NavEvent::Disarmed(reason));
    }

    fn enter_mode(&mut self, mode: FlightMode) {
        self.mode = match mode {
            FlightMode::Hold => ModeState::Hold { target: None, reposition: false },
            FlightMode::Takeoff => ModeState::Takeoff { alt_m: self.cfg.takeoff_alt_m, target: None },
            FlightMode::Mission => {
                self.mission_enter();
                ModeState::Mission
            }
            FlightMode::Rtl => ModeState::Rtl(RtlPhase::Start),
            FlightMode::Land => ModeState::Land(LandPhase::Start { ne: None }),
            FlightMode::Offboard => ModeState::Offboard,
        };
        self.emit(NavEvent::ModeChanged(mode));
    }

    fn detect_landing(&mut self, vs: &VehicleState, now: Instant) {
        let sp = &self.setpoint.pos;
        let commanded_down = sp.vel_ned_m_s.z > self.cfg.land.z_vel_max_m_s
            || sp.pos_ned_m.z - vs.pos_ned_m.z > 0.5 * GROUND_PUSH_M;
        let input = LandDetectorInput {
            z_ned_m: vs.pos_ned_m.z,
            vz_m_s: vs.vel_ned_m_s.z,
            speed_xy_m_s: vs.vel_ned_m_s.xy().norm(),
            thrust_hover_frac: vs.thrust_hover_frac,
            commanded_down,
            armed: self.armed,
        };
        match self.detector.step(&input, &self.cfg.land, now) {
            Some(LandTransition::Touchdown) => {
                self.emit(NavEvent::Touchdown);
                // A hold that touched down stays down.
                if let ModeState::Hold { target, reposition } = &mut self.mode {
                    *target = None;
                    *reposition = false;
                }
                self.exec.hold = None;
            }
            Some(LandTransition::Liftoff) => {
                self.took_off = true;
                self.emit(NavEvent::Liftoff);
            }
            None => {}
        }
    }

    fn wants_liftoff(&self, g: &Guidance, vs: &VehicleState) -> bool {
        let z = vs.pos_ned_m.z;
        let up = -self.cfg.land.z_vel_max_m_s;
        match g {
            Guidance::GroundIdle | Guidance::Shaped(ShaperTarget::Descend { .. }, _) => false,
            Guidance::Shaped(ShaperTarget::Position(t), _) => t.z < z - LIFTOFF_INTENT_M,
            Guidance::Shaped(ShaperTarget::Velocity(v), _) => v.z < up,
            Guidance::Follow(r) => r.pos_ned_m.z < z - LIFTOFF_INTENT_M || r.vel_ned_m_s.z < up,
        }
    }

    /// COM_DISARM_LAND after a landing, COM_DISARM_PRFLT when armed without taking off, both
    /// counted while the vehicle idles on the ground (not while a mission is still running).
    fn auto_disarm(&mut self, g: &Guidance, now: Instant) {
        let mission_running = self.mode() == FlightMode::Mission && !self.exec.complete;
        let idle = self.armed && self.detector.landed() && *g == Guidance::GroundIdle && !mission_running;
        if !idle {
            self.ground_idle_since = None;
            return;
        }
        let since = *self.ground_idle_since.get_or_insert(now);
        let (delay, reason) = if self.took_off {
            (self.cfg.disarm_land_us, DisarmReason::Landed)
        } else {
            (self.cfg.disarm_preflight_us, DisarmReason::Preflight)
        };
        if let Some(d) = delay
            && now.micros_since(since) >= d
        {
            self.do_disarm(reason);
            // After a landing the vehicle waits in Hold (MAVSDK arms from Hold; see mavsdk.md §4.3).
            if reason == DisarmReason::Landed && self.mode() != FlightMode::Hold {
                self.enter_mode(FlightMode::Hold);
            }
        }
    }

    fn compute_landed_state(&self) -> LandedState {
        if !self.armed || self.detector.landed() {
            return LandedState::OnGround;
        }
        let descending = |p: &LandPhase| matches!(p, LandPhase::Descend { .. });
        match &self.mode {
            ModeState::Takeoff { .. } => LandedState::Takeoff,
            ModeState::Mission => match &self.exec.phase {
                _ if self.exec.complete => LandedState::InAir,
                ItemPhase::ImplicitTakeoff { .. } | ItemPhase::Takeoff { .. } => LandedState::Takeoff,
                ItemPhase::Land(p) if descending(p) => LandedState::Landing,
                _ => LandedState::InAir,
            },
            ModeState::Land(p) | ModeState::Rtl(RtlPhase::Land(p)) if descending(p) => LandedState::Landing,
            _ => LandedState::InAir,
        }
    }

    fn home_z(&self) -> f32 {
        self.home_ned_m.map_or(0.0, |h| h.z)
    }

    fn alt_reached(&self, target_z: f32, vs: &VehicleState) -> bool {
        (vs.pos_ned_m.z - target_z).abs() <= self.cfg.alt_accept_m
    }

    fn xy_reached(target: &Vector3<f32>, vs: &VehicleState, radius_m: f32) -> bool {
        (target.xy() - vs.pos_ned_m.xy()).norm() <= radius_m
    }

    fn point_reached(&self, target: &Vector3<f32>, vs: &VehicleState, radius_m: f32) -> bool {
        Self::xy_reached(target, vs, radius_m) && self.alt_reached(target.z, vs)
    }

    /// What the mode asks for (armed).
    fn guidance(&mut self, vs: &VehicleState, now: Instant) -> Guidance {
        let auto = self.cfg.auto_limits(self.cruise_speed_m_s());
        let landed = self.detector.landed();
        match self.mode {
            ModeState::Hold { target, reposition } => {
                let t = target
                    .unwrap_or_else(|| if landed { vs.pos_ned_m } else { self.shaper.stop_point(&auto) });
                let mut reposition = reposition;
                if reposition && !landed && self.point_reached(&t, vs, self.cfg.accept_radius_m) {
                    reposition = false;
                    self.emit(NavEvent::RepositionReached);
                }
                self.mode = ModeState::Hold { target: Some(t), reposition };
                Guidance::Shaped(ShaperTarget::Position(t), auto)
            }
            ModeState::Takeoff { alt_m, target } => {
                let t = target.unwrap_or_else(|| {
                    let base = if landed { vs.pos_ned_m } else { self.shaper.stop_point(&auto) };
                    Vector3::new(base.x, base.y, self.home_z() - alt_m)
                });
                if !landed && self.alt_reached(t.z, vs) {
                    self.emit(NavEvent::TakeoffComplete);
                    self.enter_mode(FlightMode::Hold);
                    self.mode = ModeState::Hold { target: Some(t), reposition: false };
                    return Guidance::Shaped(ShaperTarget::Position(t), auto);
                }
                self.mode = ModeState::Takeoff { alt_m, target: Some(t) };
                Guidance::Shaped(ShaperTarget::Position(t), self.cfg.takeoff_limits())
            }
            ModeState::Land(phase) => {
                let (g, p) = self.land_step(phase, vs);
                self.mode = ModeState::Land(p);
                g
            }
            ModeState::Rtl(phase) => self.rtl_step(phase, vs),
            ModeState::Mission => self.mission_step(vs, now),
            ModeState::Offboard => self.offboard_guidance(vs),
        }
    }

    fn offboard_guidance(&mut self, vs: &VehicleState) -> Guidance {
        let lim = self.cfg.offboard_limits();
        let Some((sp, _)) = self.offboard else {
            return Guidance::Shaped(ShaperTarget::Position(vs.pos_ned_m), lim);
        };
        if let Some(y) = sp.yaw_rad {
            self.yaw_rad = y;
        }
        match (sp.pos_ned_m, sp.vel_ned_m_s, sp.acc_ned_m_s2) {
            (Some(p), None, None) => Guidance::Shaped(ShaperTarget::Position(p), lim),
            (Some(p), v, a) => Guidance::Follow(PosRef {
                pos_ned_m: p,
                vel_ned_m_s: v.unwrap_or_else(Vector3::zeros),
                acc_ned_m_s2: a.unwrap_or_else(Vector3::zeros),
            }),
            (None, Some(v), _) => Guidance::Shaped(ShaperTarget::Velocity(v), lim),
            (None, None, _) => Guidance::Shaped(ShaperTarget::Position(self.shaper.stop_point(&lim)), lim),
        }
    }
}
