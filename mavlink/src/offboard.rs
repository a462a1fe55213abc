//! Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED and SET_POSITION_TARGET_GLOBAL_INT to an
//! [`OffboardSetpoint`], following the type mask (bits 0-2 position, 3-5 velocity, 6-8
//! acceleration, 9 force, 10 yaw, 11 yaw rate; a set bit means "ignore").

// MAVSDK's set_velocity_body uses MAV_FRAME_BODY_NED, which the dialect marks deprecated.
#![allow(deprecated)]

use crate::geo::Home;
use crate::vehicle::{OffboardSetpoint, SetpointFrame};
use mavlink::dialects::common::{self as mav, MavFrame, PositionTargetTypemask as T};
use plumb_hal::Instant;

const POS: [T; 3] = [
    T::POSITION_TARGET_TYPEMASK_X_IGNORE,
    T::POSITION_TARGET_TYPEMASK_Y_IGNORE,
    T::POSITION_TARGET_TYPEMASK_Z_IGNORE,
];
const VEL: [T; 3] = [
    T::POSITION_TARGET_TYPEMASK_VX_IGNORE,
    T::POSITION_TARGET_TYPEMASK_VY_IGNORE,
    T::POSITION_TARGET_TYPEMASK_VZ_IGNORE,
];
const ACC: [T; 3] = [
    T::POSITION_TARGET_TYPEMASK_AX_IGNORE,
    T::POSITION_TARGET_TYPEMASK_AY_IGNORE,
    T::POSITION_TARGET_TYPEMASK_AZ_IGNORE,
];

/// The fields of either message, in local NED.
struct Fields {
    frame: SetpointFrame,
    mask: T,
    pos: [f32; 3],
    vel: [f32; 3],
    acc: [f32; 3],
    yaw: f32,
    yaw_rate: f32,
}

/// `None` if a field the mask uses is not finite (a malformed setpoint is dropped, not flown).
fn build(f: &Fields, now: Instant) -> Option<OffboardSetpoint> {
    let pick = |ignore: T, v: f32| pick(f.mask, ignore, v);
    let v3 =
        |bits: [T; 3], v: [f32; 3]| Some([pick(bits[0], v[0])?, pick(bits[1], v[1])?, pick(bits[2], v[2])?]);
    Some(OffboardSetpoint {
        t_received: now,
        frame: f.frame,
        pos_m: v3(POS, f.pos)?,
        vel_m_s: v3(VEL, f.vel)?,
        acc_m_s2: v3(ACC, f.acc)?,
        accel_is_force: f.mask.contains(T::POSITION_TARGET_TYPEMASK_FORCE_SET),
        yaw_rad: pick(T::POSITION_TARGET_TYPEMASK_YAW_IGNORE, f.yaw)?,
        yaw_rate_rad_s: pick(T::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE, f.yaw_rate)?,
    })
}

/// One field: `Some(None)` if the mask ignores it, `None` if it is used and not finite.
// Not inlined: eleven fields (issue 10).
#[inline(never)]
fn pick(mask: T, ignore: T, v: f32) -> Option<Option<f32>> {
    if mask.contains(ignore) { Some(None) } else { v.is_finite().then_some(Some(v)) }
}

/// SET_POSITION_TARGET_LOCAL_NED; `None` for an unsupported frame or a bad value.
pub(crate) fn local_ned(
    m: &mav::SET_POSITION_TARGET_LOCAL_NED_DATA,
    now: Instant,
) -> Option<OffboardSetpoint> {
    let frame = match m.coordinate_frame {
        MavFrame::MAV_FRAME_LOCAL_NED => SetpointFrame::LocalNed,
        MavFrame::MAV_FRAME_LOCAL_OFFSET_NED => SetpointFrame::LocalOffsetNed,
        MavFrame::MAV_FRAME_BODY_NED => SetpointFrame::BodyNed,
        MavFrame::MAV_FRAME_BODY_OFFSET_NED => SetpointFrame::BodyOffsetNed,
        _ => return None,
    };
    let f = Fields {
        frame,
        mask: m.type_mask,
        pos: [m.x, m.y, m.z],
        vel: [m.vx, m.vy, m.vz],
        acc: [m.afx, m.afy, m.afz],
        yaw: m.yaw,
        yaw_rate: m.yaw_rate,
    };
    build(&f, now)
}

/// SET_POSITION_TARGET_GLOBAL_INT (MAVSDK `set_position_global`), projected to local NED about
/// `home`: frames 0/5 AMSL, 3/6 above home, 10/11 terrain taken as above home. `None` without
/// home, for another frame, for latitude without longitude, or for a bad value.
pub(crate) fn global_int(
    m: &mav::SET_POSITION_TARGET_GLOBAL_INT_DATA,
    home: Option<Home>,
    now: Instant,
) -> Option<OffboardSetpoint> {
    use MavFrame as F;
    let amsl = match m.coordinate_frame {
        F::MAV_FRAME_GLOBAL | F::MAV_FRAME_GLOBAL_INT => true,
        F::MAV_FRAME_GLOBAL_RELATIVE_ALT
        | F::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        | F::MAV_FRAME_GLOBAL_TERRAIN_ALT
        | F::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => false,
        _ => return None,
    };
    let mask = m.type_mask;
    let uses = |bit: T| !mask.contains(bit);
    let (uses_lat, uses_lon, uses_alt) = (uses(POS[0]), uses(POS[1]), uses(POS[2]));
    if uses_lat != uses_lon {
        return None;
    }
    let home = if uses_lat || uses_alt { home? } else { home.unwrap_or_default() };
    let [north, east] = home.north_east_m(m.lat_int, m.lon_int);
    let down = if amsl { home.alt_amsl_m - m.alt } else { -m.alt };
    let f = Fields {
        frame: SetpointFrame::LocalNed,
        mask,
        pos: [north, east, down],
        vel: [m.vx, m.vy, m.vz],
        acc: [m.afx, m.afy, m.afz],
        yaw: m.yaw,
        yaw_rate: m.yaw_rate,
    };
    build(&f, now)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

    fn global(mask: u16, frame: MavFrame, lat: i32, alt: f32) -> mav::SET_POSITION_TARGET_GLOBAL_INT_DATA {
        mav::SET_POSITION_TARGET_GLOBAL_INT_DATA {
            time_boot_ms: 0,
            lat_int: lat,
            lon_int: HOME.lon_e7,
            alt,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            afx: 0.0,
            afy: 0.0,
            afz: 0.0,
            yaw: 1.0,
            yaw_rate: 0.0,
            type_mask: T::from_bits_retain(mask),
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
        }
    }

    #[test]
    fn global_setpoints_become_local_about_home() {
        let now = Instant::from_micros(5);
        // MAVSDK set_position_global with REL_HOME: frame 6, mask 2552 (position + yaw).
        let sp = global_int(&global(2552, F6, HOME.lat_e7 + 900, 10.0), Some(HOME), now).unwrap();
        assert_eq!(sp.frame, SetpointFrame::LocalNed);
        let [n, e, d] = sp.pos_m.map(Option::unwrap);
        assert!((n - 10.0).abs() < 0.05 && e.abs() < 0.01 && (d + 10.0).abs() < 1e-4, "{n} {e} {d}");
        assert_eq!(sp.vel_m_s, [None; 3]);
        assert_eq!(sp.yaw_rad, Some(1.0));
        // AMSL altitude.
        let sp =
            global_int(&global(2552, MavFrame::MAV_FRAME_GLOBAL_INT, HOME.lat_e7, 498.0), Some(HOME), now);
        assert_eq!(sp.unwrap().pos_m[2], Some(-10.0));
        // No home: a position cannot be placed.
        assert!(global_int(&global(2552, F6, HOME.lat_e7, 10.0), None, now).is_none());
        // A local frame is not a global setpoint.
        assert!(
            global_int(&global(2552, MavFrame::MAV_FRAME_LOCAL_NED, HOME.lat_e7, 10.0), Some(HOME), now)
                .is_none()
        );
    }

    const F6: MavFrame = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
}
