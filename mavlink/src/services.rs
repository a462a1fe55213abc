//! Small services clients probe at connection: MAVLink FTP answered with NAK (no file is
//! served, so MAVProxy, QGC and MAVSDK fall back to PARAM_* and MISSION_* at once instead of
//! timing out), and TIMESYNC (PX4's reply: our boot time in `tc1`, the request's `ts1` echoed).
//!
//! Both are decoded raw (fixed offsets of the wire layout), so the typed dialect's parsers for
//! them stay out of the firmware.

use crate::endpoint::{Endpoint, Link, Peer};
use mavlink::MessageData;
use mavlink::dialects::common as mav;
use plumb_hal::Instant;

/// FILE_TRANSFER_PROTOCOL message id.
pub(crate) const FTP_ID: u32 = mav::FILE_TRANSFER_PROTOCOL_DATA::ID;
/// TIMESYNC message id.
pub(crate) const TIMESYNC_ID: u32 = mav::TIMESYNC_DATA::ID;

/// FTP payload: network, system, component (0..3), then the FTP header and data (251 B).
const FTP_PAYLOAD_LEN: usize = 254;
/// Offsets in the FTP payload after the 3 target bytes: seq u16 (0), session (2), opcode (3),
/// size (4), req_opcode (5), burst_complete (6), padding (7), offset u32 (8), data (12..).
const FTP_HDR: usize = 3;

/// FTP opcodes (MAVLink FTP protocol).
mod op {
    pub const TERMINATE_SESSION: u8 = 1;
    pub const RESET_SESSIONS: u8 = 2;
    pub const LIST_DIRECTORY: u8 = 3;
    pub const OPEN_FILE_RO: u8 = 4;
    pub const CREATE_FILE: u8 = 6;
    pub const REMOVE_FILE: u8 = 8;
    pub const CREATE_DIRECTORY: u8 = 9;
    pub const REMOVE_DIRECTORY: u8 = 10;
    pub const OPEN_FILE_WO: u8 = 11;
    pub const RENAME: u8 = 13;
    pub const CALC_FILE_CRC32: u8 = 14;
    pub const ACK: u8 = 128;
    pub const NAK: u8 = 129;
}

/// FTP NAK error codes.
mod err {
    pub const INVALID_SESSION: u8 = 4;
    pub const UNKNOWN_COMMAND: u8 = 7;
    pub const FILE_NOT_FOUND: u8 = 10;
}

/// The reply to an FTP request: ACK for session resets (nothing is open), NAK "file not found"
/// for anything naming a path, NAK "invalid session" for reads and writes (no session can be
/// open), NAK "unknown command" otherwise. `None` for our own ACK/NAK echoed back.
fn ftp_reply(opcode: u8) -> Option<(u8, Option<u8>)> {
    Some(match opcode {
        op::ACK | op::NAK => return None,
        op::TERMINATE_SESSION | op::RESET_SESSIONS => (op::ACK, None),
        op::LIST_DIRECTORY
        | op::OPEN_FILE_RO
        | op::CREATE_FILE
        | op::REMOVE_FILE
        | op::CREATE_DIRECTORY
        | op::REMOVE_DIRECTORY
        | op::OPEN_FILE_WO
        | op::RENAME
        | op::CALC_FILE_CRC32 => (op::NAK, Some(err::FILE_NOT_FOUND)),
        5 | 7 | 12 | 15 => (op::NAK, Some(err::INVALID_SESSION)),
        _ => (op::NAK, Some(err::UNKNOWN_COMMAND)),
    })
}

fn byte(p: &[u8], i: usize) -> u8 {
    p.get(i).copied().unwrap_or(0)
}

impl Endpoint {
    /// FILE_TRANSFER_PROTOCOL addressed to us: answer at once (see [`ftp_reply`]).
    pub(crate) fn on_ftp(&mut self, link: Link, src: Peer, payload: &[u8]) {
        if !self.for_us(byte(payload, 1), byte(payload, 2)) {
            self.count_ignored(link);
            return;
        }
        let h = |i| byte(payload, FTP_HDR + i);
        let Some((opcode, error)) = ftp_reply(h(3)) else { return };
        let seq = u16::from_le_bytes([h(0), h(1)]).wrapping_add(1);
        let mut out = [0u8; FTP_PAYLOAD_LEN];
        let [s0, s1] = seq.to_le_bytes();
        let header =
            [0, src.system_id, src.component_id, s0, s1, h(2), opcode, u8::from(error.is_some()), h(3)];
        for (o, b) in out.iter_mut().zip(header) {
            *o = b;
        }
        if let (Some(e), Some(slot)) = (error, out.get_mut(FTP_HDR + 12)) {
            *slot = e;
        }
        self.link_mut(link).push_raw(FTP_ID, mav::FILE_TRANSFER_PROTOCOL_DATA::EXTRA_CRC, &out);
    }

    /// TIMESYNC: a request (`tc1` = 0) gets `tc1` = our time since boot \[ns\], `ts1` echoed.
    pub(crate) fn on_timesync(&mut self, link: Link, src: Peer, payload: &[u8], now: Instant) {
        let field = |at: usize| {
            let mut b = [0u8; 8];
            for (i, d) in b.iter_mut().enumerate() {
                *d = byte(payload, at + i);
            }
            i64::from_le_bytes(b)
        };
        let (tc1, ts1) = (field(0), field(8));
        if tc1 != 0 {
            return; // a reply to someone else's request
        }
        let ours = i64::try_from(now.as_micros().saturating_mul(1000)).unwrap_or(i64::MAX);
        let mut out = [0u8; 18];
        for (o, b) in out.iter_mut().zip(ours.to_le_bytes().into_iter().chain(ts1.to_le_bytes())) {
            *o = b;
        }
        if let Some(t) = out.get_mut(16..18) {
            t.copy_from_slice(&[src.system_id, src.component_id]);
        }
        self.link_mut(link).push_raw(TIMESYNC_ID, mav::TIMESYNC_DATA::EXTRA_CRC, &out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ftp_requests_get_an_immediate_answer_and_replies_none() {
        assert_eq!(ftp_reply(op::OPEN_FILE_RO), Some((op::NAK, Some(err::FILE_NOT_FOUND))));
        assert_eq!(ftp_reply(op::RESET_SESSIONS), Some((op::ACK, None)));
        assert_eq!(ftp_reply(5), Some((op::NAK, Some(err::INVALID_SESSION))));
        assert_eq!(ftp_reply(99), Some((op::NAK, Some(err::UNKNOWN_COMMAND))));
        assert_eq!(ftp_reply(op::NAK), None);
    }
}
