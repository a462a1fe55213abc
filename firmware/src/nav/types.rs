//! The navigator's inputs, outputs, events and refusals.

use heapless::Vec;
use nalgebra::{UnitQuaternion, Vector3};
use plumb_hal::{Instant, NavSample};

use crate::flight::Setpoint;
use crate::math::{GRAVITY_M_S2, finite3};

use super::failsafe::{BatteryLevel, Reaction};
use super::fence::{FenceAction, FenceViolation};
use super::mission::MissionProgress;
use super::mode::{FlightMode, LandedState};

/// Events one step can report (the commands since the last step included).
///
/// 16: a step reports at most about six events (a mode change, a touchdown, a disarm, a landed
/// state, an item reached, the next item), and a burst of commands between two steps adds one
/// or two each. Events past the capacity are dropped and counted in
/// [`NavStats::events_dropped`](super::NavStats).
pub const NAV_EVENT_CAPACITY: usize = 16;

/// The events of one step, oldest first.
pub type NavEvents = Vec<NavEvent, NAV_EVENT_CAPACITY>;

/// The vehicle state the navigator sees each period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    /// When the navigation sample was valid.
    pub t_valid: Instant,
    /// Position \[m, local NED about home\].
    pub pos_ned_m: Vector3<f32>,
    /// Velocity \[m/s, NED\].
    pub vel_ned_m_s: Vector3<f32>,
    /// Attitude, body FRD to NED.
    pub q_frd_to_ned: UnitQuaternion<f32>,
    /// Achieved thrust over the hover thrust of the assumed mass, `T̂₀ / (m̂ g)` (1 in hover
    /// without payload); NaN if unknown (the land detector then relies on the setpoint).
    pub thrust_hover_frac: f32,
}

impl VehicleState {
    /// From a navigation sample and the core's achieved thrust estimate `thrust_0_n` \[N\]
    /// (`Telemetry::thrust_0_n` of the previous step) for the assumed mass `mass_kg` \[kg\]
    /// (`PLB_MASS`).
    pub fn from_nav(nav: &NavSample, thrust_0_n: f32, mass_kg: f32) -> Self {
        let hover_n = mass_kg * GRAVITY_M_S2;
        let frac = if hover_n > 0.0 { thrust_0_n / hover_n } else { f32::NAN };
        Self {
            t_valid: nav.t_valid,
            pos_ned_m: nav.pos_ned_m,
            vel_ned_m_s: nav.vel_ned_m_s,
            q_frd_to_ned: nav.q_frd_to_ned,
            thrust_hover_frac: frac,
        }
    }

    /// Position, velocity and attitude are finite (the thrust may be NaN).
    pub fn is_finite(&self) -> bool {
        finite3(&self.pos_ned_m)
            && finite3(&self.vel_ned_m_s)
            && self.q_frd_to_ned.quaternion().coords.iter().all(|c| c.is_finite())
    }
}

/// One offboard setpoint (SET_POSITION_TARGET_LOCAL_NED after the type mask): at least a
/// position or a velocity.
///
/// A position alone is shaped like any target, within the vehicle's maxima (`MPC_XY_VEL_MAX`,
/// `PLB_VZ_MAX`); a velocity alone moves the shaped path at that velocity; a position with a
/// velocity or acceleration is a trajectory the sender has shaped, and is passed through as
/// given.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OffboardSetpoint {
    /// Position \[m, NED\].
    pub pos_ned_m: Option<Vector3<f32>>,
    /// Velocity \[m/s, NED\].
    pub vel_ned_m_s: Option<Vector3<f32>>,
    /// Acceleration \[m/s², NED\] (used only with a position).
    pub acc_ned_m_s2: Option<Vector3<f32>>,
    /// Yaw \[rad\]; `None`: keep.
    pub yaw_rad: Option<f32>,
}

impl OffboardSetpoint {
    /// A position setpoint.
    pub fn position(pos_ned_m: Vector3<f32>) -> Self {
        Self { pos_ned_m: Some(pos_ned_m), ..Self::default() }
    }

    /// A velocity setpoint.
    pub fn velocity(vel_ned_m_s: Vector3<f32>) -> Self {
        Self { vel_ned_m_s: Some(vel_ned_m_s), ..Self::default() }
    }

    /// A position or a velocity is given, and everything given is finite.
    pub fn is_valid(&self) -> bool {
        let ok = |v: &Option<Vector3<f32>>| v.as_ref().is_none_or(finite3);
        (self.pos_ned_m.is_some() || self.vel_ned_m_s.is_some())
            && ok(&self.pos_ned_m)
            && ok(&self.vel_ned_m_s)
            && ok(&self.acc_ned_m_s2)
            && self.yaw_rad.is_none_or(f32::is_finite)
    }
}

/// A failsafe condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Failsafe {
    /// Offboard setpoints stopped for `COM_OF_LOSS_T`; the vehicle went to Hold.
    OffboardLoss,
    /// Navigation invalid or stale for [`NAV_LOSS_FAILSAFE_US`](super::NAV_LOSS_FAILSAFE_US)
    /// in the air; the vehicle went to Land.
    NavigationLoss,
    /// Raised by the integrating layer (battery, data link, geofence); it chooses the reaction.
    External,
    /// No ground-station heartbeat for `COM_DL_LOSS_T` in the air; `NAV_DLL_ACT` reacted.
    DatalinkLoss(Reaction),
    /// The battery fell below `BAT_LOW_THR`, `BAT_CRIT_THR` or `BAT_EMERGEN_THR`;
    /// `COM_LOW_BAT_ACT` reacted (Low only warns and is never in force).
    Battery(BatteryLevel, Reaction),
}

/// Why the motors were disarmed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DisarmReason {
    /// A disarm command on the ground.
    Command,
    /// A forced disarm (kill), in the air or not.
    Forced,
    /// `COM_DISARM_LAND` after landing.
    Landed,
    /// `COM_DISARM_PRFLT` after arming without taking off.
    Preflight,
}

/// Something that happened, for STATUSTEXT, HEARTBEAT-on-change and mission messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NavEvent {
    /// Armed.
    Armed,
    /// Disarmed.
    Disarmed(DisarmReason),
    /// The mode changed (send a HEARTBEAT now).
    ModeChanged(FlightMode),
    /// The landed state changed (EXTENDED_SYS_STATE).
    LandedStateChanged(LandedState),
    /// The land detector saw a liftoff.
    Liftoff,
    /// The land detector saw a touchdown.
    Touchdown,
    /// AUTO.TAKEOFF reached its altitude and switched to Hold.
    TakeoffComplete,
    /// A reposition reached its point.
    RepositionReached,
    /// The current mission item changed (MISSION_CURRENT).
    MissionCurrent(u16),
    /// A navigation item was reached (MISSION_ITEM_REACHED).
    MissionItemReached(u16),
    /// The last mission item is done.
    MissionComplete,
    /// A failsafe was raised.
    Failsafe(Failsafe),
    /// Ground-station heartbeats came back after a datalink failsafe (its reaction stays).
    DatalinkRegained,
    /// The vehicle left the geofence in the air; `action` (`GF_ACTION`) was taken.
    GeofenceBreach(FenceViolation, FenceAction),
}

/// What the navigator produces each period.
#[derive(Debug, Clone, PartialEq)]
pub struct NavOutput {
    /// The setpoint for [`FlightCore::set_setpoint`](crate::flight::FlightCore::set_setpoint);
    /// always finite.
    pub setpoint: Setpoint,
    /// Motors armed: the caller makes the core follow (`arm`/`disarm`).
    pub armed: bool,
    /// Flight mode (HEARTBEAT `custom_mode`).
    pub mode: FlightMode,
    /// Landed state (EXTENDED_SYS_STATE).
    pub landed_state: LandedState,
    /// Mission progress (MISSION_CURRENT).
    pub mission: MissionProgress,
    /// A failsafe in force.
    pub failsafe: Option<Failsafe>,
    /// The sprayer's output ([`Navigator::spray_on`](crate::nav::Navigator::spray_on)); the
    /// board applies it.
    pub spray_on: bool,
    /// Events since the last step.
    pub events: NavEvents,
}

/// Why a command was refused; [`reason`](Self::reason) is the STATUSTEXT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NavRefusal {
    /// No navigation sample, or a non-finite one.
    NoNavigation,
    /// The navigation sample is stale.
    NavigationStale,
    /// Tilted more than `PLB_ARM_TILT`.
    NotLevel,
    /// A failsafe is in force.
    FailsafeActive,
    /// The mode does not allow arming (RTL, Land).
    ModeNotArmable,
    /// Mission mode without a mission.
    NoMission,
    /// Offboard without recent setpoints.
    NoOffboardSetpoint,
    /// RTL before a home position was set (at the first arming).
    NoHome,
    /// The command needs the motors armed.
    NotArmed,
    /// The command needs the vehicle in the air.
    NotInAir,
    /// Disarm in the air without force.
    InAir,
    /// A parameter was not finite or out of range.
    InvalidArgument,
    /// A position setpoint below home (the ground).
    BelowGround,
    /// The vehicle is outside the geofence (pre-arm, with `GF_ACTION` not 0).
    OutsideFence(FenceViolation),
    /// The target (reposition, takeoff, offboard position, mission item) is outside the fence.
    TargetOutsideFence(FenceViolation),
}

impl NavRefusal {
    /// Short reason for STATUSTEXT (≤ 50 characters).
    // Not inlined: two callers (issue 10).
    #[inline(never)]
    pub const fn reason(self) -> &'static str {
        match self {
            NavRefusal::NoNavigation => "PreArm: no navigation",
            NavRefusal::NavigationStale => "PreArm: navigation stale",
            NavRefusal::NotLevel => "PreArm: attitude not level",
            NavRefusal::FailsafeActive => "PreArm: failsafe active",
            NavRefusal::ModeNotArmable => "PreArm: mode does not allow arming",
            NavRefusal::NoMission => "Mission: no valid mission",
            NavRefusal::NoOffboardSetpoint => "Offboard: no recent setpoint",
            NavRefusal::NoHome => "RTL: no home position",
            NavRefusal::NotArmed => "Denied: not armed",
            NavRefusal::NotInAir => "Denied: not in air",
            NavRefusal::InAir => "Disarm: vehicle in air",
            NavRefusal::InvalidArgument => "Denied: invalid argument",
            NavRefusal::BelowGround => "Denied: position below the ground",
            NavRefusal::OutsideFence(v) => match v {
                FenceViolation::OutsideInclusion => "PreArm: vehicle outside geofence",
                FenceViolation::InsideExclusion => "PreArm: vehicle in an exclusion fence",
                FenceViolation::MaxHorizontal => "PreArm: vehicle beyond GF_MAX_HOR_DIST",
                FenceViolation::MaxVertical => "PreArm: vehicle above GF_MAX_VER_DIST",
            },
            NavRefusal::TargetOutsideFence(v) => match v {
                FenceViolation::OutsideInclusion => "Geofence: target outside the fence",
                FenceViolation::InsideExclusion => "Geofence: target in an exclusion fence",
                FenceViolation::MaxHorizontal => "Geofence: target beyond GF_MAX_HOR_DIST",
                FenceViolation::MaxVertical => "Geofence: target above GF_MAX_VER_DIST",
            },
        }
    }

    /// A pre-arm check failed (the command failed), as opposed to a command refused in this
    /// state.
    pub const fn is_prearm(self) -> bool {
        matches!(
            self,
            NavRefusal::NoNavigation
                | NavRefusal::NavigationStale
                | NavRefusal::NotLevel
                | NavRefusal::FailsafeActive
                | NavRefusal::ModeNotArmable
                | NavRefusal::OutsideFence(_)
        )
    }
}
