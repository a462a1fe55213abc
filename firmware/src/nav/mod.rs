//! The navigator: flight modes, missions, land detection and setpoint shaping, as PX4 users
//! (QGroundControl, MAVSDK) expect them.
//!
//! Pure logic, like the control laws: [`Navigator::step`] takes the vehicle state and `now`
//! each 100 Hz period and returns a [`NavOutput`]: the position [`Setpoint`](crate::Setpoint)
//! for [`FlightCore::set_setpoint`](crate::FlightCore::set_setpoint), whether the motors are
//! armed, the mode, the landed state, the mission progress and the events. Commands (arm, mode,
//! takeoff, mission, offboard setpoints) are methods that answer at once with `Ok` or a
//! [`NavRefusal`] whose [`reason`](NavRefusal::reason) is the STATUSTEXT. No I/O, no clock, no
//! heap, no panics; nothing here knows MAVLink or PX4's numbers (`plumb-mavlink` maps them).
//!
//! Frames and units: local NED about home level, metres, m/s, radians; altitudes are above home
//! (`z_ned = home_z − alt`); times are [`plumb_hal::Instant`] microseconds. Parameters are read
//! once into [`NavConfig`]; nothing below reads [`Params`](crate::Params).
//!
//! # Modes
//!
//! [`FlightMode`]: PX4's AUTO.TAKEOFF, AUTO.LOITER (Hold), AUTO.MISSION, AUTO.RTL, AUTO.LAND
//! and OFFBOARD. The vehicle boots disarmed in Hold.
//!
//! | Mode | In the air | On the ground, armed |
//! |---|---|---|
//! | Hold | brake to the stop point and hold it; or fly to a reposition point | idle |
//! | Takeoff | climb to the takeoff altitude, then Hold | take off |
//! | Mission | fly the items in order; after the last, loiter (state COMPLETE) | take off first, unless the item is Land |
//! | RTL | climb to the `RTL_CONE_ANG` cone (at most `RTL_RETURN_ALT`) if lower, fly home, down to `RTL_DESCEND_ALT`, land | idle |
//! | Land | descend here at the landing speeds | idle |
//! | Offboard | follow the setpoints | take off if a setpoint is above |
//!
//! "Idle" on the ground: the setpoint sits [`GROUND_PUSH_M`] below the vehicle (motors near idle)
//! and the auto-disarm timers run.
//!
//! # Transitions
//!
//! | From | Command or event | To |
//! |---|---|---|
//! | any | `set_mode(Hold)` | Hold, always accepted (also landed and disarmed in Mission or RTL) |
//! | any | `set_mode(Mission)`, `start_mission(k)` | Mission, if a mission is loaded (refused otherwise) |
//! | any | `set_mode(Rtl)` | RTL, if home is set (at the first arming) |
//! | any | `set_mode(Land)`, `land()` | Land |
//! | any | `set_mode(Offboard)` | Offboard, if a setpoint is ≤ [`OFFBOARD_ACCEPT_US`] old (positions below home are refused) |
//! | armed | `takeoff(alt)` | Takeoff to `alt` or `MIS_TAKEOFF_ALT` |
//! | armed, in air | `reposition(p)` | Hold, flying to `p` |
//! | disarmed | `arm()` passing the pre-arm checks | armed, same mode (Hold, Takeoff, Mission, Offboard) |
//! | Takeoff | altitude within `NAV_MC_ALT_RAD` | Hold |
//! | Mission | ReturnToLaunch item | RTL (mission COMPLETE) |
//! | Offboard | no setpoint for `COM_OF_LOSS_T` | Hold (failsafe) |
//! | armed, in air | navigation invalid for [`NAV_LOSS_FAILSAFE_US`] | Land (failsafe) |
//! | armed, in air | no ground-station heartbeat for `COM_DL_LOSS_T` (after one) | `NAV_DLL_ACT`: Hold, RTL or Land (failsafe; [`failsafe`]) |
//! | armed | battery below `BAT_LOW_THR` | warning only |
//! | armed, in air | battery below `BAT_CRIT_THR`, `BAT_EMERGEN_THR` | `COM_LOW_BAT_ACT`: RTL or Land (failsafe) |
//! | armed, idle on ground | `COM_DISARM_LAND` after a landing | disarmed, Hold |
//! | armed, idle on ground | `COM_DISARM_PRFLT` without a takeoff | disarmed, same mode |
//! | armed, in air | `disarm(false)` | refused; `disarm(true)` kills |
//!
//! Pre-arm checks, in order: navigation present and finite, recent ([`crate::flight::NAV_TIMEOUT_US`]),
//! tilt ≤ `PLB_ARM_TILT`, no failsafe (a critical battery is one), a mode that allows arming (RTL and Land do not, as
//! PX4; Mission needs items, Offboard recent setpoints).
//!
//! # Landed state
//!
//! [`LandedState`] for EXTENDED_SYS_STATE: ON_GROUND when disarmed or landed (see
//! [`land_detector`]); in the air TAKEOFF while climbing in a takeoff, LANDING while descending
//! in a landing, IN_AIR otherwise.
//!
//! # Setpoints
//!
//! Every target goes through the [`shaper`]: an acceleration-limited path point and a ζ = 1
//! command filter, so that the setpoint never exceeds the cruise speed, its velocity and
//! acceleration feed-forward are its exact derivatives, and the payload sees bounded jerk.
//! The only exception is an offboard position sent with its own velocity or acceleration, which
//! is a trajectory its sender has shaped and is passed through.

pub mod config;
pub mod failsafe;
pub mod fence;
pub mod land_detector;
pub mod mission;
pub mod mode;
mod navigator;
pub mod shaper;
mod types;

#[cfg(test)]
mod tests;

pub use config::NavConfig;
pub use failsafe::{BatteryLevel, FailsafeConfig, Reaction};
pub use fence::{
    FENCE_MAX_SHAPES, FENCE_MAX_VERTICES, Fence, FenceAction, FenceConfig, FenceError, FenceKind, FenceShape,
    FenceViolation, RALLY_CAPACITY, RallyPoints,
};
pub use mission::{
    ItemError, MAX_JUMP_REPEAT, MAX_JUMPS, MISSION_CAPACITY, Mission, MissionItem, MissionProgress,
    MissionState, SERVO_PWM_RANGE_US,
};
pub use mode::{FlightMode, LandedState};
pub use navigator::{
    GROUND_PUSH_M, LIFTOFF_INTENT_M, NAV_LOSS_FAILSAFE_US, NavStats, Navigator, OFFBOARD_ACCEPT_US,
};
pub use types::{
    DisarmReason, Failsafe, NAV_EVENT_CAPACITY, NavEvent, NavEvents, NavOutput, NavRefusal, OffboardSetpoint,
    VehicleState,
};
