//! Raw payload layouts for the messages whose typed form cannot carry every value we must
//! answer: the dialect's enums reject command ids and frames it does not know, yet an unknown
//! command still needs a COMMAND_ACK (UNSUPPORTED) and an unknown mission command a
//! MISSION_ACK (UNSUPPORTED). Layouts are MAVLink's wire order (base fields sorted by size,
//! then the extension fields in declaration order).
//!
//! The `mavlink` crate also generates MAVLink 2 extension fields only with its
//! `mav2-message-extensions` feature, and in 0.21 that feature pulls its std-only code
//! generator in as a normal dependency, which breaks the no_std build. The extension fields
//! Plumb needs (`mission_type` of the mission messages, MISSION_CURRENT `total` and
//! `mission_state`, COMMAND_ACK `target_*`) are therefore read and written here, raw.

use crate::frame::Frame;
use crate::vehicle::{Command, IntPosition};
use mavlink::MessageData;
use mavlink::dialects::common as mav;
use mavlink::error::ParserError;

/// COMMAND_INT message id.
pub(crate) const COMMAND_INT_ID: u32 = mav::COMMAND_INT_DATA::ID;
/// COMMAND_LONG message id.
pub(crate) const COMMAND_LONG_ID: u32 = mav::COMMAND_LONG_DATA::ID;
/// COMMAND_ACK message id.
pub(crate) const COMMAND_ACK_ID: u32 = mav::COMMAND_ACK_DATA::ID;
/// COMMAND_ACK CRC_EXTRA.
pub(crate) const COMMAND_ACK_EXTRA_CRC: u8 = mav::COMMAND_ACK_DATA::EXTRA_CRC;
/// PARAM_SET message id.
pub(crate) const PARAM_SET_ID: u32 = mav::PARAM_SET_DATA::ID;
/// MISSION_ITEM_INT message id.
pub(crate) const MISSION_ITEM_INT_ID: u32 = mav::MISSION_ITEM_INT_DATA::ID;

/// MAV_MISSION_TYPE_MISSION.
pub(crate) const MISSION_TYPE_MISSION: u8 = mav::MavMissionType::MAV_MISSION_TYPE_MISSION as u8;
/// MAV_MISSION_TYPE_FENCE.
pub(crate) const MISSION_TYPE_FENCE: u8 = mav::MavMissionType::MAV_MISSION_TYPE_FENCE as u8;
/// MAV_MISSION_TYPE_RALLY.
pub(crate) const MISSION_TYPE_RALLY: u8 = mav::MavMissionType::MAV_MISSION_TYPE_RALLY as u8;
/// MAV_MISSION_TYPE_ALL.
pub(crate) const MISSION_TYPE_ALL: u8 = mav::MavMissionType::MAV_MISSION_TYPE_ALL as u8;

/// The `mission_type` extension field of a mission-protocol message (0, MISSION, when absent
/// or truncated, as MAVLink 2 defines).
pub(crate) fn mission_type(frame: &Frame) -> u8 {
    // Offset = size of the base fields.
    #[allow(deprecated)] // MISSION_REQUEST: still sent by old ground stations
    let legacy_request = mav::MISSION_REQUEST_DATA::ID;
    let at = match frame.msg_id {
        mav::MISSION_REQUEST_LIST_DATA::ID | mav::MISSION_CLEAR_ALL_DATA::ID => 2,
        mav::MISSION_ACK_DATA::ID => 3,
        mav::MISSION_COUNT_DATA::ID | mav::MISSION_REQUEST_INT_DATA::ID => 4,
        id if id == legacy_request => 4,
        _ => return MISSION_TYPE_MISSION,
    };
    frame.payload().get(at).copied().unwrap_or(MISSION_TYPE_MISSION)
}

/// MISSION_ACK payload: target sys/comp (0, 1), type (2), mission_type (3), opaque_id (4..8).
pub(crate) fn mission_ack(target_system: u8, target_component: u8, result: u8, mission_type: u8) -> [u8; 8] {
    [target_system, target_component, result, mission_type, 0, 0, 0, 0]
}

/// MISSION_COUNT payload: count (0), target sys/comp (2, 3), mission_type (4), opaque_id (5..9).
pub(crate) fn mission_count(
    count: u16,
    target_system: u8,
    target_component: u8,
    mission_type: u8,
) -> [u8; 9] {
    let c = count.to_le_bytes();
    [c[0], c[1], target_system, target_component, mission_type, 0, 0, 0, 0]
}

/// MISSION_CURRENT payload: seq (0), total (2), mission_state (4), mission_mode (5), then
/// mission_id, fence_id, rally_points_id (unused, 0).
pub(crate) fn mission_current(seq: u16, total: u16, mission_state: u8, mission_mode: u8) -> [u8; 18] {
    let (s, t) = (seq.to_le_bytes(), total.to_le_bytes());
    let mut p = [0u8; 18];
    p[..6].copy_from_slice(&[s[0], s[1], t[0], t[1], mission_state, mission_mode]);
    p
}

/// The `N` bytes at `at` (zeros past the end: payloads are zero-padded on the wire anyway).
fn bytes_at<const N: usize>(p: &[u8], at: usize) -> [u8; N] {
    p.get(at..at.saturating_add(N)).and_then(|b| b.try_into().ok()).unwrap_or([0; N])
}

fn f32_at(p: &[u8], at: usize) -> f32 {
    f32::from_le_bytes(bytes_at(p, at))
}

fn i32_at(p: &[u8], at: usize) -> i32 {
    i32::from_le_bytes(bytes_at(p, at))
}

fn u16_at(p: &[u8], at: usize) -> u16 {
    u16::from_le_bytes(bytes_at(p, at))
}

/// Decode a frame if the endpoint handles its message (`None` otherwise).
///
/// Only these messages are parsed, so the firmware links their decoders and not the whole
/// dialect's (`MavMessage::parse` over every common message is ~70 KB of Cortex-M4 code).
pub(crate) fn decode_handled(frame: &Frame) -> Option<Result<mav::MavMessage, ParserError>> {
    macro_rules! decode {
        ($($data:ident => $variant:ident),+ $(,)?) => {
            match frame.msg_id {
                $(mav::$data::ID => {
                    Some(mav::$data::deser(frame.version, frame.payload()).map(mav::MavMessage::$variant))
                })+
                _ => None,
            }
        };
    }
    #[allow(deprecated)]
    // PING, MISSION_REQUEST, MISSION_SET_CURRENT: still in use (MISSION_ITEM: raw, mission_item_legacy)
    let decoded = decode!(
        PING_DATA => PING,
        PARAM_REQUEST_LIST_DATA => PARAM_REQUEST_LIST,
        PARAM_REQUEST_READ_DATA => PARAM_REQUEST_READ,
        PARAM_SET_DATA => PARAM_SET,
        MISSION_COUNT_DATA => MISSION_COUNT,
        MISSION_REQUEST_LIST_DATA => MISSION_REQUEST_LIST,
        MISSION_REQUEST_INT_DATA => MISSION_REQUEST_INT,
        MISSION_REQUEST_DATA => MISSION_REQUEST,
        MISSION_ACK_DATA => MISSION_ACK,
        MISSION_CLEAR_ALL_DATA => MISSION_CLEAR_ALL,
        MISSION_SET_CURRENT_DATA => MISSION_SET_CURRENT,
        SET_POSITION_TARGET_LOCAL_NED_DATA => SET_POSITION_TARGET_LOCAL_NED,
        SET_POSITION_TARGET_GLOBAL_INT_DATA => SET_POSITION_TARGET_GLOBAL_INT,
    );
    decoded
}

/// HEARTBEAT message id.
pub(crate) const HEARTBEAT_ID: u32 = mav::HEARTBEAT_DATA::ID;

/// The sender's MAV_TYPE of a HEARTBEAT's payload (at 4), or `None` where the dialect's decoder
/// refuses it: a type (4), autopilot (5) or system status (7) the common dialect does not know
/// (each enum is 0 to its last value, every one; the tests check all three against the decoder).
/// Decoded raw, as the only field the endpoint reads (issue 10: the dialect's decoder builds the
/// whole message).
pub(crate) fn heartbeat_type(payload: &[u8]) -> Option<u8> {
    let at = |i: usize| payload.get(i).copied().unwrap_or(0);
    (at(4) <= MAV_TYPE_MAX && at(5) <= MAV_AUTOPILOT_MAX && at(7) <= MAV_STATE_MAX).then_some(at(4))
}

/// The largest MAV_TYPE, MAV_AUTOPILOT and MAV_STATE of the common dialect.
const MAV_TYPE_MAX: u8 = 49;
const MAV_AUTOPILOT_MAX: u8 = 20;
const MAV_STATE_MAX: u8 = 8;

/// MAV_TYPE_GCS.
pub(crate) const MAV_TYPE_GCS: u8 = mav::MavType::MAV_TYPE_GCS as u8;

/// MISSION_ITEM (the legacy float-coordinate item) message id.
#[allow(deprecated)] // still sent by old ground stations
pub(crate) const MISSION_ITEM_ID: u32 = mav::MISSION_ITEM_DATA::ID;

/// The target of a legacy MISSION_ITEM's payload (target sys/comp at 32, 33), or `None` where
/// the dialect's decoder refuses it: a command (30) that is not a `MavCmd` of the common dialect
/// or a frame (34) that is not a `MavFrame`. The only fields the endpoint reads (it ends an
/// upload that sends one as UNSUPPORTED), decoded raw: the dialect's decoder validates the
/// command through `MavCmd::from_u16`, a match over every command id (1.8 KB of the M4 image,
/// issue 10), where [`MAV_CMDS`] is 342 bytes. The tests check both against the dialect's decoder.
pub(crate) fn mission_item_legacy(payload: &[u8]) -> Option<(u8, u8)> {
    // Zero-extended to the message's 37 bytes (v2 truncation), longer payloads cut.
    let mut p = [0u8; 37];
    for (d, s) in p.iter_mut().zip(payload) {
        *d = *s;
    }
    let known = MAV_CMDS.binary_search(&u16_at(&p, 30)).is_ok() && p[34] <= MAV_FRAME_MAX;
    known.then_some((p[32], p[33]))
}

/// The largest `MavFrame` of the common dialect (its frames are 0 to this, every one).
const MAV_FRAME_MAX: u8 = mav::MavFrame::MAV_FRAME_LOCAL_FLU as u8;

/// The command ids of the common dialect's `MavCmd`, ascending.
const MAV_CMDS: [u16; 171] = [
    16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 30, 31, 32, 33, 34, 35, 36, 80, 81, 82, 84, 85, 92, 93, 94, 95,
    112, 113, 114, 115, 159, 176, 177, 178, 179, 180, 181, 182, 183, 184, 185, 186, 187, 188, 189, 190, 191,
    192, 193, 194, 195, 196, 197, 198, 200, 201, 202, 203, 204, 205, 206, 207, 208, 209, 210, 211, 212, 213,
    214, 220, 221, 222, 223, 224, 240, 241, 242, 243, 245, 246, 252, 260, 262, 300, 310, 311, 400, 401, 405,
    406, 410, 420, 500, 510, 511, 512, 519, 520, 521, 522, 525, 526, 527, 528, 529, 530, 531, 532, 533, 534,
    600, 601, 611, 1000, 1001, 2000, 2001, 2002, 2003, 2004, 2005, 2010, 2500, 2501, 2502, 2503, 2504, 2505,
    2510, 2511, 2520, 2600, 2800, 3000, 3001, 4000, 4001, 4501, 5000, 5001, 5002, 5003, 5004, 5100, 5200,
    5300, 10001, 30001, 30002, 31000, 31001, 31002, 31003, 31004, 31005, 31006, 31007, 31008, 31009, 31010,
    31011, 31012, 31013, 31014, 32000, 42006, 42600, 43000, 43001, 43002, 43003,
];

/// A command with its addressing.
pub(crate) struct RawCommand {
    pub cmd: Command,
    pub target_system: u8,
    pub target_component: u8,
}

/// COMMAND_LONG: param1..7 (0..28), command (28), target sys/comp (30, 31), confirmation (32).
pub(crate) fn command_long(frame: &Frame) -> RawCommand {
    let p: [u8; 33] = frame.payload_padded();
    let mut params = [0.0; 7];
    for (i, v) in params.iter_mut().enumerate() {
        *v = f32_at(&p, 4 * i);
    }
    RawCommand {
        cmd: Command { command: u16_at(&p, 28), params, int_position: None },
        target_system: p[30],
        target_component: p[31],
    }
}

/// COMMAND_INT: param1..4 (0..16), x, y (16, 20), z (24), command (28), target sys/comp
/// (30, 31), frame (32), current (33), autocontinue (34).
pub(crate) fn command_int(frame: &Frame) -> RawCommand {
    let p: [u8; 35] = frame.payload_padded();
    let (x, y) = (i32_at(&p, 16), i32_at(&p, 20));
    let params =
        [f32_at(&p, 0), f32_at(&p, 4), f32_at(&p, 8), f32_at(&p, 12), x as f32, y as f32, f32_at(&p, 24)];
    RawCommand {
        cmd: Command {
            command: u16_at(&p, 28),
            params,
            int_position: Some(IntPosition { frame: p[32], x, y }),
        },
        target_system: p[30],
        target_component: p[31],
    }
}

/// COMMAND_ACK payload: command (0), result (2), progress (3), result_param2 (4), target
/// sys/comp (8, 9).
pub(crate) fn command_ack(command: u16, result: u8, target_system: u8, target_component: u8) -> [u8; 10] {
    let c = command.to_le_bytes();
    [c[0], c[1], result, 0, 0, 0, 0, 0, target_system, target_component]
}

/// MISSION_ITEM_INT fields, raw: what an upload carries, and what a mission file's item is
/// turned into before the same checks ([`crate::Autopilot::load_mission`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RawMissionItem {
    /// param1..param4, as the command defines them.
    pub params: [f32; 4],
    /// Latitude \[degE7\] (or param5 as an integer).
    pub x: i32,
    /// Longitude \[degE7\] (or param6 as an integer).
    pub y: i32,
    /// Altitude \[m\] (or param7).
    pub z: f32,
    /// Index in the list.
    pub seq: u16,
    /// MAV_CMD.
    pub command: u16,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
    /// MAV_FRAME.
    pub frame: u8,
    /// Continue to the next item when done (0 or 1).
    pub autocontinue: u8,
    /// MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally).
    pub mission_type: u8,
}

/// MISSION_ITEM_INT: param1..4 (0..16), x, y (16, 20), z (24), seq (28), command (30),
/// target sys/comp (32, 33), frame (34), current (35), autocontinue (36), mission_type (37).
pub(crate) fn mission_item_int(frame: &Frame) -> RawMissionItem {
    let p: [u8; 38] = frame.payload_padded();
    RawMissionItem {
        params: [f32_at(&p, 0), f32_at(&p, 4), f32_at(&p, 8), f32_at(&p, 12)],
        x: i32_at(&p, 16),
        y: i32_at(&p, 20),
        z: f32_at(&p, 24),
        seq: u16_at(&p, 28),
        command: u16_at(&p, 30),
        target_system: p[32],
        target_component: p[33],
        frame: p[34],
        autocontinue: p[36],
        mission_type: p[37],
    }
}

/// MISSION_ITEM_INT payload with `mission_type` (the dialect's struct has no extensions).
pub(crate) fn mission_item_int_payload(item: &RawMissionItem, current: u8) -> [u8; 38] {
    let mut p = [0u8; 38];
    let mut put = |at: usize, b: &[u8]| {
        if let Some(d) = p.get_mut(at..at + b.len()) {
            d.copy_from_slice(b);
        }
    };
    for (k, v) in item.params.iter().enumerate() {
        put(4 * k, &v.to_le_bytes());
    }
    put(16, &item.x.to_le_bytes());
    put(20, &item.y.to_le_bytes());
    put(24, &item.z.to_le_bytes());
    put(28, &item.seq.to_le_bytes());
    put(30, &item.command.to_le_bytes());
    put(
        32,
        &[
            item.target_system,
            item.target_component,
            item.frame,
            current,
            item.autocontinue,
            item.mission_type,
        ],
    );
    p
}

/// MISSION_REQUEST_INT payload: seq (0), target sys/comp (2, 3), mission_type (4).
pub(crate) fn mission_request_int(
    seq: u16,
    target_system: u8,
    target_component: u8,
    mission_type: u8,
) -> [u8; 5] {
    let s = seq.to_le_bytes();
    [s[0], s[1], target_system, target_component, mission_type]
}

/// PARAM_SET fields, raw (`param_type` as sent, which the dialect's enum may not know).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RawParamSet {
    pub param_value: f32,
    pub target_system: u8,
    pub target_component: u8,
    pub param_id: mavlink::types::CharArray<16>,
    pub param_type: u8,
}

/// PARAM_SET: param_value (0), target sys/comp (4, 5), param_id (6..22), param_type (22).
pub(crate) fn param_set(frame: &Frame) -> RawParamSet {
    let p: [u8; 23] = frame.payload_padded();
    RawParamSet {
        param_value: f32_at(&p, 0),
        target_system: p[4],
        target_component: p[5],
        param_id: bytes_at::<16>(&p, 6).into(),
        param_type: p[22],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::MavlinkVersion;

    /// A legacy MISSION_ITEM payload with `command` and `frame`, the other bytes arbitrary.
    fn legacy_item(command: u16, frame: u8) -> [u8; 38] {
        let mut p = [0u8; 38];
        for (i, b) in p.iter_mut().enumerate() {
            *b = (i as u8).wrapping_mul(37).wrapping_add(11);
        }
        p[30..32].copy_from_slice(&command.to_le_bytes());
        p[34] = frame;
        p
    }

    #[allow(deprecated)]
    fn typed(p: &[u8]) -> Option<(u8, u8)> {
        mav::MISSION_ITEM_DATA::deser(MavlinkVersion::V2, p)
            .ok()
            .map(|m| (m.target_system, m.target_component))
    }

    /// A HEARTBEAT decodes raw exactly when the dialect's decoder accepts it, with its type, for
    /// every value of each checked field and truncated payloads.
    #[test]
    fn the_heartbeat_decodes_as_the_dialect_does() {
        let typed =
            |p: &[u8]| mav::HEARTBEAT_DATA::deser(MavlinkVersion::V2, p).ok().map(|h| h.mavtype as u8);
        let base = [7u8, 1, 0, 0, 6, 12, 0x81, 4, 3];
        for field in [4, 5, 6, 7, 8] {
            for v in 0..=u8::MAX {
                let mut p = base;
                p[field] = v;
                for len in [9, 8, 7, 5, 4, 0] {
                    assert_eq!(
                        heartbeat_type(&p[..len]),
                        typed(&p[..len]),
                        "byte {field} = {v}, {len} bytes"
                    );
                }
            }
        }
    }

    /// Every command id and every frame: known to the table exactly when the dialect's decoder
    /// accepts it.
    #[test]
    fn the_command_and_frame_tables_are_the_dialects() {
        assert!(MAV_CMDS.windows(2).all(|w| w[0] < w[1]));
        for v in 0..=u16::MAX {
            assert_eq!(
                MAV_CMDS.binary_search(&v).is_ok(),
                typed(&legacy_item(v, 0)).is_some(),
                "command {v}"
            );
        }
        for v in 0..=u8::MAX {
            assert_eq!(v <= MAV_FRAME_MAX, typed(&legacy_item(16, v)).is_some(), "frame {v}");
        }
    }

    /// The raw decode of a legacy MISSION_ITEM accepts what the dialect's decoder accepts, with
    /// the same target, over command ids, frames and truncated payloads.
    #[test]
    fn the_legacy_mission_item_decodes_as_the_dialect_does() {
        for cmd in (0..=u16::MAX).step_by(7).chain(MAV_CMDS) {
            for (fr, len) in
                [(0u8, 37usize), (21, 38), (22, 37), (200, 36), (3, 33), (3, 31), (6, 20), (0, 0)]
            {
                let p = legacy_item(cmd, fr);
                assert_eq!(
                    mission_item_legacy(&p[..len]),
                    typed(&p[..len]),
                    "command {cmd}, frame {fr}, {len} bytes"
                );
            }
        }
    }
}
