//! Telemetry streams: the default set and rates, and the builders from [`Telemetry`] to
//! MAVLink messages (the only place MAVLink units — mm, cm/s, cdeg, mV, % — appear).

use crate::geo::Home;
use crate::vehicle::{
    LandedState, MissionState, Severity, StatusText, SystemState, Telemetry, VehicleStatus,
};
use crate::{Config, px4::Px4Mode};
use mavlink::MessageData;
use mavlink::dialects::common::*;
use nalgebra::{Quaternion, UnitQuaternion};
use plumb_firmware::math::euler_zyx;
use plumb_hal::{BatteryStatus, GpsFix};

/// A stream of the default set: message id and default interval.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamDefault {
    /// Message id.
    pub msg_id: u32,
    /// Default interval \[µs\].
    pub interval_us: u32,
}

const fn every(msg_id: u32, interval_us: u32) -> StreamDefault {
    StreamDefault { msg_id, interval_us }
}

/// Number of streams in [`STREAMS`].
pub const STREAM_COUNT: usize = 14;

/// Name of the NAMED_VALUE_FLOAT carrying the swing angle α \[rad\].
pub const NAME_SWING_ALPHA: &str = "SWING_A";
/// Name of the NAMED_VALUE_FLOAT carrying the swing angle β \[rad\].
pub const NAME_SWING_BETA: &str = "SWING_B";
/// Name of the NAMED_VALUE_FLOAT carrying the payload mass \[kg\].
pub const NAME_PAYLOAD_MASS: &str = "PAYLOAD";

/// The streams sent on every link without being asked (MAVSDK requests nothing by itself),
/// at the rates of mavsdk.md §11. Each link's rates can be changed with
/// MAV_CMD_SET_MESSAGE_INTERVAL; at these defaults a link carries about 2.5 KB/s.
pub const STREAMS: [StreamDefault; STREAM_COUNT] = [
    every(HEARTBEAT_DATA::ID, 1_000_000),
    every(SYS_STATUS_DATA::ID, 1_000_000),
    every(EXTENDED_SYS_STATE_DATA::ID, 1_000_000),
    every(ATTITUDE_DATA::ID, 100_000),
    every(ATTITUDE_QUATERNION_DATA::ID, 100_000),
    every(LOCAL_POSITION_NED_DATA::ID, 100_000),
    every(GLOBAL_POSITION_INT_DATA::ID, 100_000),
    every(GPS_RAW_INT_DATA::ID, 500_000),
    every(HOME_POSITION_DATA::ID, 2_000_000),
    every(BATTERY_STATUS_DATA::ID, 1_000_000),
    every(VFR_HUD_DATA::ID, 250_000),
    every(MISSION_CURRENT_DATA::ID, 1_000_000),
    // α, β and mass: three NAMED_VALUE_FLOATs per period.
    every(NAMED_VALUE_FLOAT_DATA::ID, 200_000),
    // PX4 streams it at 1 Hz; MAVSDK's unix_epoch_time reads it.
    every(SYSTEM_TIME_DATA::ID, 1_000_000),
];

/// Index of `msg_id` in [`STREAMS`].
pub(crate) fn stream_index(msg_id: u32) -> Option<usize> {
    STREAMS.iter().position(|s| s.msg_id == msg_id)
}

/// Index of `msg_id` in [`STREAMS`], for constants (fails to compile if it is not there).
#[allow(clippy::indexing_slicing, clippy::panic)] // Evaluated at compile time only.
pub(crate) const fn slot(msg_id: u32) -> usize {
    let mut i = 0;
    while i < STREAM_COUNT {
        if STREAMS[i].msg_id == msg_id {
            return i;
        }
        i += 1;
    }
    panic!("not a stream")
}

/// A message to send: typed, or a raw payload (for fields the typed dialect lacks).
pub(crate) enum Emit<'a> {
    /// A typed message.
    Msg(&'a MavMessage),
    /// A raw payload with its id and CRC_EXTRA.
    Raw { msg_id: u32, extra_crc: u8, payload: &'a [u8] },
}

/// Everything a message builder reads, copied out of the vehicle once per poll.
pub(crate) struct Snapshot {
    pub now_us: u64,
    pub status: VehicleStatus,
    pub telem: Telemetry,
    pub mission_count: u16,
    pub cfg: Config,
    pub rx_errors: u32,
}

impl Snapshot {
    fn time_boot_ms(&self) -> u32 {
        // Wraps after 49 days, as MAVLink's u32 milliseconds do.
        (self.now_us / 1000) as u32
    }
}

/// Whether a message needs home (and cannot be built before it is known).
pub(crate) fn needs_home(msg_id: u32) -> bool {
    msg_id == HOME_POSITION_DATA::ID || msg_id == GLOBAL_POSITION_INT_DATA::ID
}

/// Whether [`build`] knows `msg_id` (streams, plus AUTOPILOT_VERSION and PROTOCOL_VERSION on
/// request).
#[allow(deprecated)] // PROTOCOL_VERSION: deprecated 2025-11, still asked for by older QGC
pub(crate) fn can_build(msg_id: u32) -> bool {
    stream_index(msg_id).is_some()
        || msg_id == AUTOPILOT_VERSION_DATA::ID
        || msg_id == PROTOCOL_VERSION_DATA::ID
}

/// Build message `msg_id` from `s`, queueing each message (one, or three for
/// NAMED_VALUE_FLOAT) on `out`. Queues nothing for unknown ids, or when home is needed but
/// unknown.
///
/// Not generic and not inlined: the streams' pacing and a command's follow-up (REQUEST_MESSAGE)
/// share one copy (issue 10: inlined into both, the M4 image held two, 1 KB each).
#[allow(deprecated)] // PROTOCOL_VERSION, see can_build
#[inline(never)]
pub(crate) fn build(msg_id: u32, s: &Snapshot, out: &mut crate::endpoint::LinkState) {
    let t = &s.telem;
    let msg = match msg_id {
        HEARTBEAT_DATA::ID => heartbeat(&s.status),
        SYSTEM_TIME_DATA::ID => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: match s.cfg.unix_time_at_boot_us {
                0 => 0,
                boot => boot.saturating_add(s.now_us),
            },
            time_boot_ms: s.time_boot_ms(),
        }),
        SYS_STATUS_DATA::ID => sys_status(t, s.rx_errors),
        EXTENDED_SYS_STATE_DATA::ID => extended_sys_state(s.status.landed),
        ATTITUDE_DATA::ID => {
            let [roll, pitch, yaw] = euler(t.q_frd_to_ned);
            let [p, q, r] = t.rates_frd_rad_s;
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: s.time_boot_ms(),
                roll,
                pitch,
                yaw,
                rollspeed: p,
                pitchspeed: q,
                yawspeed: r,
            })
        }
        ATTITUDE_QUATERNION_DATA::ID => {
            let [w, x, y, z] = t.q_frd_to_ned;
            let [p, q, r] = t.rates_frd_rad_s;
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: s.time_boot_ms(),
                q1: w,
                q2: x,
                q3: y,
                q4: z,
                rollspeed: p,
                pitchspeed: q,
                yawspeed: r,
            })
        }
        LOCAL_POSITION_NED_DATA::ID => {
            let ([x, y, z], [vx, vy, vz]) = (t.pos_ned_m, t.vel_ned_m_s);
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: s.time_boot_ms(),
                x,
                y,
                z,
                vx,
                vy,
                vz,
            })
        }
        GLOBAL_POSITION_INT_DATA::ID => {
            let Some(home) = t.home else { return };
            global_position_int(&home, t, s.time_boot_ms())
        }
        GPS_RAW_INT_DATA::ID => gps_raw_int(t, s.now_us),
        HOME_POSITION_DATA::ID => {
            let Some(home) = t.home else { return };
            home_position(&home)
        }
        BATTERY_STATUS_DATA::ID => battery_status(&t.battery),
        VFR_HUD_DATA::ID => vfr_hud(t),
        MISSION_CURRENT_DATA::ID => {
            let payload = mission_current(t.mission_current, s.mission_count, t.mission_state, &s.status);
            return out.emit(Emit::Raw {
                msg_id: MISSION_CURRENT_DATA::ID,
                extra_crc: MISSION_CURRENT_DATA::EXTRA_CRC,
                payload: &payload,
            });
        }
        NAMED_VALUE_FLOAT_DATA::ID => {
            let p = &t.payload;
            for (name, value) in [
                (NAME_SWING_ALPHA, p.swing_alpha_rad),
                (NAME_SWING_BETA, p.swing_beta_rad),
                (NAME_PAYLOAD_MASS, p.mass_kg),
            ] {
                out.emit(Emit::Msg(&MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: s.time_boot_ms(),
                    value,
                    name: name.into(),
                })));
            }
            return;
        }
        AUTOPILOT_VERSION_DATA::ID => autopilot_version(&s.cfg),
        // MAVLink 2 only out, v1 and v2 in (the handshake QGC starts with).
        PROTOCOL_VERSION_DATA::ID => MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
            version: 200,
            min_version: 100,
            max_version: 200,
            spec_version_hash: [0; 8],
            library_version_hash: [0; 8],
        }),
        _ => return,
    };
    out.emit(Emit::Msg(&msg));
}

/// The capabilities advertised in AUTOPILOT_VERSION: only what is implemented. MISSION_INT is
/// the one MAVSDK needs for any mission transfer; PARAM_ENCODE_BYTEWISE tells QGC and MAVSDK how
/// integer parameters travel.
pub fn capabilities() -> MavProtocolCapability {
    MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
}

/// Euler angles `[roll, pitch, yaw]` \[rad\] of `q = [w, x, y, z]` (body FRD → NED), with the
/// flight core's conversion (ZYX, as in MAVLink ATTITUDE).
fn euler(q: [f32; 4]) -> [f32; 3] {
    let [w, x, y, z] = q;
    euler_zyx(&UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z))).into()
}

/// Heading in `[0, 360)` degrees from a yaw \[rad\].
fn heading_deg(yaw_rad: f32) -> f32 {
    let d = yaw_rad.to_degrees() % 360.0;
    if d < 0.0 { d + 360.0 } else { d }
}

/// A dilution of precision as GPS_RAW_INT carries it (× 100), u16::MAX when unknown.
fn dop(d: Option<f32>) -> u16 {
    d.filter(|d| d.is_finite() && *d >= 0.0).map_or(u16::MAX, |d| (d * 100.0).min(65534.0) as u16)
}

fn horizontal_speed(v: [f32; 3]) -> f32 {
    libm::sqrtf(v[0] * v[0] + v[1] * v[1])
}

pub(crate) fn heartbeat(status: &VehicleStatus) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if status.armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: status.mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status: match status.state {
            SystemState::Boot => MavState::MAV_STATE_BOOT,
            SystemState::Calibrating => MavState::MAV_STATE_CALIBRATING,
            SystemState::Standby => MavState::MAV_STATE_STANDBY,
            SystemState::Active => MavState::MAV_STATE_ACTIVE,
            SystemState::Critical => MavState::MAV_STATE_CRITICAL,
            SystemState::Emergency => MavState::MAV_STATE_EMERGENCY,
            SystemState::FlightTermination => MavState::MAV_STATE_FLIGHT_TERMINATION,
        },
        mavlink_version: 3,
    })
}

fn sys_status(t: &Telemetry, rx_errors: u32) -> MavMessage {
    use MavSysStatusSensor as S;
    let h = &t.health.sensors;
    let mut present = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | S::MAV_SYS_STATUS_SENSOR_3D_MAG
        | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | S::MAV_SYS_STATUS_SENSOR_GPS
        | S::MAV_SYS_STATUS_AHRS
        | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | S::MAV_SYS_STATUS_SENSOR_BATTERY
        | S::MAV_SYS_STATUS_PREARM_CHECK;
    let mut health = S::empty();
    for (ok, bit) in [
        (h.gyro, S::MAV_SYS_STATUS_SENSOR_3D_GYRO),
        (h.accel, S::MAV_SYS_STATUS_SENSOR_3D_ACCEL),
        (h.mag, S::MAV_SYS_STATUS_SENSOR_3D_MAG),
        (h.baro, S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE),
        (h.gps, S::MAV_SYS_STATUS_SENSOR_GPS),
        (h.ahrs, S::MAV_SYS_STATUS_AHRS),
        (h.motors, S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS),
        (h.battery, S::MAV_SYS_STATUS_SENSOR_BATTERY),
        (t.health.prearm, S::MAV_SYS_STATUS_PREARM_CHECK),
    ] {
        if ok {
            health |= bit;
        }
    }
    // PX4: the geofence bit is present and enabled while a fence is in force, healthy unless breached.
    if let Some(fence_ok) = t.health.geofence {
        present |= S::MAV_SYS_STATUS_GEOFENCE;
        if fence_ok {
            health |= S::MAV_SYS_STATUS_GEOFENCE;
        }
    }
    if let Some(rc_ok) = t.health.rc {
        present |= S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
        if rc_ok {
            health |= S::MAV_SYS_STATUS_SENSOR_RC_RECEIVER;
        }
    }
    let b = &t.battery;
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: health,
        load: 0,
        voltage_battery: battery_mv(b.voltage_v),
        current_battery: b.current_a.map_or(-1, |a| (a * 100.0) as i16),
        drop_rate_comm: 0,
        errors_comm: u16::try_from(rx_errors).unwrap_or(u16::MAX),
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: battery_percent(b),
    })
}

/// Pack voltage \[mV\]; u16::MAX (unknown) for non-finite or out-of-range values.
fn battery_mv(v: f32) -> u16 {
    let mv = v * 1000.0;
    if mv.is_finite() && (0.0..65535.0).contains(&mv) { mv as u16 } else { u16::MAX }
}

fn battery_percent(b: &BatteryStatus) -> i8 {
    b.remaining.filter(|r| r.is_finite()).map_or(-1, |r| (r * 100.0).clamp(0.0, 100.0) as i8)
}

pub(crate) fn extended_sys_state(landed: LandedState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        // A multicopter: MAVSDK refuses VTOL transitions while this is UNDEFINED.
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: match landed {
            LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
            LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
            LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
            LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
        },
    })
}

fn global_position_int(home: &Home, t: &Telemetry, time_boot_ms: u32) -> MavMessage {
    let g = home.local_to_global(t.pos_ned_m);
    let [vn, ve, vd] = t.vel_ned_m_s;
    let yaw = euler(t.q_frd_to_ned)[2];
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms,
        lat: g.lat_e7,
        lon: g.lon_e7,
        // `as` saturates (and maps NaN to 0): no panics on any input.
        alt: (g.alt_amsl_m * 1000.0) as i32,
        relative_alt: (-t.pos_ned_m[2] * 1000.0) as i32,
        vx: (vn * 100.0) as i16,
        vy: (ve * 100.0) as i16,
        vz: (vd * 100.0) as i16,
        hdg: ((heading_deg(yaw) * 100.0) as u16) % 36000,
    })
}

fn gps_raw_int(t: &Telemetry, now_us: u64) -> MavMessage {
    let g = t.home.map(|h| h.local_to_global(t.pos_ned_m)).unwrap_or_default();
    let speed = horizontal_speed(t.vel_ned_m_s);
    let cog = libm::atan2f(t.vel_ned_m_s[1], t.vel_ned_m_s[0]);
    let fix = match t.gps.fix {
        GpsFix::NoGps => GpsFixType::GPS_FIX_TYPE_NO_GPS,
        GpsFix::NoFix => GpsFixType::GPS_FIX_TYPE_NO_FIX,
        GpsFix::Fix2d => GpsFixType::GPS_FIX_TYPE_2D_FIX,
        GpsFix::Fix3d => GpsFixType::GPS_FIX_TYPE_3D_FIX,
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: now_us,
        lat: g.lat_e7,
        lon: g.lon_e7,
        alt: (g.alt_amsl_m * 1000.0) as i32,
        // Dilution of precision × 100, u16::MAX if unknown.
        eph: dop(t.gps.hdop),
        epv: dop(t.gps.vdop),
        vel: (speed * 100.0) as u16,
        // Course over ground is undefined at rest.
        cog: if speed > 0.1 { ((heading_deg(cog) * 100.0) as u16) % 36000 } else { u16::MAX },
        fix_type: fix,
        satellites_visible: t.gps.satellites,
    })
}

pub(crate) fn home_position(home: &Home) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: home.lat_e7,
        longitude: home.lon_e7,
        altitude: (home.alt_amsl_m * 1000.0) as i32,
        // Home is the origin of the local frame.
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
    })
}

fn battery_status(b: &BatteryStatus) -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    // Cell count unknown: the whole pack in the first cell, as PX4 does.
    voltages[0] = battery_mv(b.voltage_v);
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: b.consumed_ah.map_or(-1, |ah| (ah * 1000.0) as i32),
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: b.current_a.map_or(-1, |a| (a * 100.0) as i16),
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: battery_percent(b),
    })
}

fn vfr_hud(t: &Telemetry) -> MavMessage {
    let speed = horizontal_speed(t.vel_ned_m_s);
    let alt = t.home.map_or(0.0, |h| h.alt_amsl_m) - t.pos_ned_m[2];
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        // No wind estimate: airspeed is ground speed.
        airspeed: speed,
        groundspeed: speed,
        alt,
        climb: -t.vel_ned_m_s[2],
        heading: heading_deg(euler(t.q_frd_to_ned)[2]) as i16,
        throttle: (t.throttle * 100.0).clamp(0.0, 100.0) as u16,
    })
}

/// MISSION_CURRENT, raw: its `total` and `mission_state` are extension fields, which the
/// `mavlink` crate only generates with a feature that breaks no_std builds (0.21's
/// `mav2-message-extensions` turns on its std-only code generator as a dependency).
pub(crate) fn mission_current(seq: u16, total: u16, state: MissionState, status: &VehicleStatus) -> [u8; 18] {
    let state = match state {
        MissionState::NoMission => mavlink::dialects::common::MissionState::MISSION_STATE_NO_MISSION,
        MissionState::NotStarted => mavlink::dialects::common::MissionState::MISSION_STATE_NOT_STARTED,
        MissionState::Active => mavlink::dialects::common::MissionState::MISSION_STATE_ACTIVE,
        MissionState::Paused => mavlink::dialects::common::MissionState::MISSION_STATE_PAUSED,
        MissionState::Complete => mavlink::dialects::common::MissionState::MISSION_STATE_COMPLETE,
    };
    // 1: in mission mode, 2: suspended (not in mission mode).
    let mode = if status.mode == Px4Mode::AutoMission { 1 } else { 2 };
    crate::wire::mission_current(seq, total, state as u8, mode)
}

fn autopilot_version(cfg: &Config) -> MavMessage {
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: capabilities(),
        uid: cfg.uid,
        flight_sw_version: cfg.flight_sw_version,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: cfg.vendor_id,
        product_id: cfg.product_id,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
    })
}

// Not inlined: three callers (issue 10).
#[inline(never)]
pub(crate) fn status_text(t: &StatusText) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: match t.severity {
            Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
            Severity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
            Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
            Severity::Error => MavSeverity::MAV_SEVERITY_ERROR,
            Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
            Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
            Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
            Severity::Debug => MavSeverity::MAV_SEVERITY_DEBUG,
        },
        text: t.text.as_str().into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q_from_euler(roll: f32, pitch: f32, yaw: f32) -> [f32; 4] {
        let (sr, cr) = (libm::sinf(roll / 2.0), libm::cosf(roll / 2.0));
        let (sp, cp) = (libm::sinf(pitch / 2.0), libm::cosf(pitch / 2.0));
        let (sy, cy) = (libm::sinf(yaw / 2.0), libm::cosf(yaw / 2.0));
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    }

    #[test]
    fn euler_of_a_zyx_quaternion_gives_back_the_angles() {
        for (r, p, y) in [(0.1, -0.2, 0.3), (-0.5, 0.4, -2.5), (0.0, 0.0, 3.0)] {
            let e = euler(q_from_euler(r, p, y));
            assert!((e[0] - r).abs() < 1e-5 && (e[1] - p).abs() < 1e-5 && (e[2] - y).abs() < 1e-5, "{e:?}");
        }
    }

    #[test]
    fn heading_is_in_0_to_360() {
        assert!((heading_deg(-core::f32::consts::FRAC_PI_2) - 270.0).abs() < 1e-3);
        assert!((heading_deg(core::f32::consts::FRAC_PI_2) - 90.0).abs() < 1e-3);
        assert_eq!(heading_deg(0.0), 0.0);
    }

    #[test]
    fn stream_table_ids_are_unique_and_count_matches() {
        for (i, s) in STREAMS.iter().enumerate() {
            assert_eq!(stream_index(s.msg_id), Some(i));
            assert!(s.interval_us >= crate::MIN_STREAM_INTERVAL_US);
        }
    }
}
