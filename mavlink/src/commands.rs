//! The command service: COMMAND_LONG and COMMAND_INT, each answered by exactly one
//! COMMAND_ACK (from our sysid/compid 1, `command` echoed, target = the sender), with result
//! MAV_RESULT 0–6 only. NaN in an unused parameter means "not set" (MAVSDK sends NaN).

use crate::endpoint::{Endpoint, Link, Peer};
use crate::geo::{Home, lat_ok, lon_ok};
use crate::px4::Px4Mode;
use crate::streams::{self, STREAMS};
use crate::vehicle::{CmdResult, Command, Outcome, Reposition, SpeedKind, Vehicle};
use crate::{MIN_STREAM_INTERVAL_US, wire};
use mavlink::MessageData;
use mavlink::dialects::common as mav;
use plumb_hal::Instant;

/// MAV_CMD_NAV_RETURN_TO_LAUNCH.
pub const CMD_NAV_RETURN_TO_LAUNCH: u16 = 20;
/// MAV_CMD_NAV_LAND.
pub const CMD_NAV_LAND: u16 = 21;
/// MAV_CMD_NAV_TAKEOFF.
pub const CMD_NAV_TAKEOFF: u16 = 22;
/// MAV_CMD_DO_SET_MODE.
pub const CMD_DO_SET_MODE: u16 = 176;
/// MAV_CMD_DO_CHANGE_SPEED.
pub const CMD_DO_CHANGE_SPEED: u16 = 178;
/// MAV_CMD_DO_REPOSITION.
pub const CMD_DO_REPOSITION: u16 = 192;
/// MAV_CMD_MISSION_START.
pub const CMD_MISSION_START: u16 = 300;
/// MAV_CMD_COMPONENT_ARM_DISARM.
pub const CMD_COMPONENT_ARM_DISARM: u16 = 400;
/// MAV_CMD_SET_MESSAGE_INTERVAL.
pub const CMD_SET_MESSAGE_INTERVAL: u16 = 511;
/// MAV_CMD_REQUEST_MESSAGE.
pub const CMD_REQUEST_MESSAGE: u16 = 512;
/// MAV_CMD_REQUEST_PROTOCOL_VERSION.
pub const CMD_REQUEST_PROTOCOL_VERSION: u16 = 519;
/// MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES.
pub const CMD_REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
/// MAV_CMD_DO_LAND_START (MAVProxy's `land`).
pub const CMD_DO_LAND_START: u16 = 189;
/// MAV_CMD_GET_HOME_POSITION (deprecated for REQUEST_MESSAGE(242), still sent by MAVProxy and old QGC).
pub const CMD_GET_HOME_POSITION: u16 = 410;
/// ARM_DISARM param2 that forces arming or disarming.
pub const ARM_FORCE_MAGIC: f32 = 21196.0;

/// `Some(v)` if finite.
fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

/// A parameter holding a small non-negative integer (a mode number).
#[inline(never)]
fn u8_param(v: f32) -> Option<u8> {
    (v.is_finite() && (0.0..=255.0).contains(&v)).then_some(v as u8)
}

/// A parameter holding an item index; `None` for NaN, negative (-1 = "default") or too large.
fn index_param(v: f32) -> Option<u16> {
    (v.is_finite() && (0.0..=65535.0).contains(&v)).then_some(v as u16)
}

/// A parameter holding a message id (24 bits).
fn msg_id_param(v: f32) -> Option<u32> {
    (v.is_finite() && (0.0..=16_777_215.0).contains(&v)).then_some(v as u32)
}

impl Endpoint {
    #[allow(deprecated)] // PROTOCOL_VERSION: deprecated 2025-11, still asked for by older QGC
    pub(crate) fn on_command(
        &mut self,
        link: Link,
        src: Peer,
        cmd: &Command,
        now: Instant,
        vehicle: &mut impl Vehicle,
    ) {
        let p = cmd.params;
        let mut follow_up = None;
        let outcome = match cmd.command {
            CMD_COMPONENT_ARM_DISARM => {
                let force = p[1] == ARM_FORCE_MAGIC;
                // One call for both (the vehicle's arm and disarm are inlined here).
                if p[0] == 1.0 || p[0] == 0.0 {
                    vehicle.arm(p[0] == 1.0, force)
                } else {
                    Outcome::denied("Arm: param1 must be 0 or 1")
                }
            }
            CMD_NAV_TAKEOFF => vehicle.takeoff(finite(p[6])),
            CMD_NAV_LAND => vehicle.land(),
            CMD_NAV_RETURN_TO_LAUNCH => vehicle.return_to_launch(),
            CMD_DO_SET_MODE => set_mode(&p, vehicle),
            CMD_MISSION_START => {
                let first = index_param(p[0]).unwrap_or(0);
                let last = index_param(p[1]).filter(|&l| l > 0);
                vehicle.mission_start(first, last)
            }
            CMD_DO_REPOSITION => match reposition(cmd, vehicle.telemetry().home) {
                Ok(r) => vehicle.reposition(&r),
                Err(o) => o,
            },
            CMD_DO_CHANGE_SPEED => {
                let kind = match u8_param(p[0]) {
                    Some(0) => Some(SpeedKind::Air),
                    Some(1) => Some(SpeedKind::Ground),
                    Some(2) => Some(SpeedKind::Climb),
                    Some(3) => Some(SpeedKind::Descent),
                    _ => None,
                };
                match kind {
                    // -1 or NaN: no speed change; -2 (back to the default) is passed on as -2.
                    Some(kind) => vehicle.change_speed(kind, finite(p[1]).filter(|&v| v >= 0.0 || v == -2.0)),
                    None => Outcome::denied("Speed: unknown speed type"),
                }
            }
            CMD_SET_MESSAGE_INTERVAL => self.set_message_interval(link, &p, now),
            CMD_REQUEST_MESSAGE => {
                let (outcome, msg_id) = request_message(p[0], vehicle.telemetry().home.is_some());
                follow_up = msg_id;
                outcome
            }
            CMD_GET_HOME_POSITION => {
                let (outcome, msg_id) =
                    request_message(mav::HOME_POSITION_DATA::ID as f32, vehicle.telemetry().home.is_some());
                follow_up = msg_id;
                outcome
            }
            // Plumb's missions have no landing sequence yet: land where the vehicle is (PX4
            // would jump to the mission's DO_LAND_START item).
            CMD_DO_LAND_START => vehicle.land(),
            CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                follow_up = Some(mav::AUTOPILOT_VERSION_DATA::ID);
                Outcome::ACCEPTED
            }
            CMD_REQUEST_PROTOCOL_VERSION => {
                follow_up = Some(mav::PROTOCOL_VERSION_DATA::ID);
                Outcome::ACCEPTED
            }
            _ => vehicle.command(cmd),
        };
        self.send_ack(link, src, cmd.command, outcome.result);
        if let Some(text) = &outcome.text {
            self.queue_text_all(text);
        }
        if let Some(msg_id) = follow_up {
            // After the ACK, from compid 1, on the asking link (MAVSDK matches msgid + compid).
            let snap = self.snapshot(now, vehicle);
            streams::build(msg_id, &snap, self.link_mut(link));
        }
    }

    /// The one COMMAND_ACK of a command, built raw so that command ids the dialect does not
    /// know can be answered too.
    fn send_ack(&mut self, link: Link, to: Peer, command: u16, result: CmdResult) {
        let ack = wire::command_ack(command, result.mav_result(), to.system_id, to.component_id);
        self.link_mut(link).push_raw(wire::COMMAND_ACK_ID, wire::COMMAND_ACK_EXTRA_CRC, &ack);
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL on `link`: p1 message id, p2 interval \[µs\] (-1 disable,
    /// 0 default, else at least [`MIN_STREAM_INTERVAL_US`]).
    fn set_message_interval(&mut self, link: Link, p: &[f32; 7], now: Instant) -> Outcome {
        let Some(msg_id) = msg_id_param(p[0]) else { return Outcome::new(CmdResult::Denied) };
        let Some(i) = streams::stream_index(msg_id) else { return Outcome::new(CmdResult::Unsupported) };
        let interval = p[1];
        if !interval.is_finite() {
            return Outcome::new(CmdResult::Denied);
        }
        let new = if interval < 0.0 {
            if msg_id == mav::HEARTBEAT_DATA::ID {
                // Without heartbeats every GCS declares the vehicle lost.
                return Outcome::denied("HEARTBEAT cannot be disabled");
            }
            None
        } else if interval == 0.0 {
            STREAMS.get(i).map(|s| s.interval_us)
        } else {
            // `as` saturates at u32::MAX (~71 min).
            Some((interval as u32).max(MIN_STREAM_INTERVAL_US))
        };
        let Some(slot) = self.link_mut(link).streams.get_mut(i) else {
            return Outcome::new(CmdResult::Unsupported);
        };
        slot.interval_us = new;
        slot.due = now;
        Outcome::ACCEPTED
    }
}

/// MAV_CMD_REQUEST_MESSAGE p1: the outcome and the message to send after the ACK.
fn request_message(p1: f32, have_home: bool) -> (Outcome, Option<u32>) {
    let Some(msg_id) = msg_id_param(p1) else { return (Outcome::new(CmdResult::Denied), None) };
    if !streams::can_build(msg_id) {
        return (Outcome::new(CmdResult::Unsupported), None);
    }
    if streams::needs_home(msg_id) && !have_home {
        return (Outcome::new(CmdResult::TemporarilyRejected), None);
    }
    (Outcome::ACCEPTED, Some(msg_id))
}

/// MAV_CMD_DO_SET_MODE: p1 base mode (only bit 0, custom mode, is used: never arm from here),
/// p2 PX4 main mode, p3 sub mode (ignored unless main is AUTO).
fn set_mode(p: &[f32; 7], vehicle: &mut impl Vehicle) -> Outcome {
    let custom = p[0].is_finite() && p[0] >= 0.0 && (p[0] as u32) & 1 != 0;
    if !custom {
        return Outcome::denied("Mode: only PX4 custom modes");
    }
    let sub = u8_param(p[2]).unwrap_or(0);
    match u8_param(p[1]).and_then(|main| Px4Mode::from_main_sub(main, sub)) {
        Some(mode) => vehicle.set_mode(mode),
        None => Outcome::denied("Mode: unknown PX4 mode"),
    }
}

/// MAV_CMD_DO_REPOSITION to local coordinates. p1 ground speed (-1 default), p2 flags (bit 0:
/// change mode), p4 yaw \[rad\] (NaN keep). COMMAND_INT: x/y degE7 (0/0 or INT32_MAX keep), z
/// in the frame (0/5 AMSL, 3/6 above home, 10/11 terrain taken as above home); COMMAND_LONG:
/// p5/p6 degrees, p7 AMSL.
fn reposition(cmd: &Command, home: Option<Home>) -> Result<Reposition, Outcome> {
    let p = cmd.params;
    let (lat_lon, amsl) = match cmd.int_position {
        Some(ip) => {
            let amsl = match ip.frame {
                0 | 5 => true,
                3 | 6 | 10 | 11 => false,
                _ => return Err(Outcome::denied("Reposition: unsupported frame")),
            };
            let unset = (ip.x == 0 && ip.y == 0) || ip.x == i32::MAX || ip.y == i32::MAX;
            ((!unset).then_some((ip.x, ip.y)), amsl)
        }
        None => {
            let set = p[4].is_finite() && p[5].is_finite() && !(p[4] == 0.0 && p[5] == 0.0);
            // f64 for the degE7 conversion (f32 has 24 bits); rare, so soft f64 on the M4 is fine.
            let e7 = |deg: f32| libm::round(f64::from(deg) * 1e7) as i32;
            (set.then(|| (e7(p[4]), e7(p[5]))), true)
        }
    };
    let alt = finite(p[6]);
    if let Some((lat, lon)) = lat_lon
        && !(lat_ok(lat) && lon_ok(lon))
    {
        return Err(Outcome::denied("Reposition: invalid latitude/longitude"));
    }
    let needs_home = lat_lon.is_some() || (alt.is_some() && amsl);
    let home = match home {
        Some(h) => h,
        None if needs_home => return Err(Outcome::temporarily_rejected("Reposition: no home position")),
        None => Home::default(),
    };
    Ok(Reposition {
        north_east_m: lat_lon.map(|(lat, lon)| home.north_east_m(lat, lon)),
        down_m: alt.map(|a| if amsl { home.alt_amsl_m - a } else { -a }),
        yaw_rad: finite(p[3]),
        ground_speed_m_s: finite(p[0]).filter(|&v| v > 0.0),
        change_mode: p[1].is_finite() && p[1] >= 0.0 && (p[1] as u32) & 1 != 0,
    })
}
