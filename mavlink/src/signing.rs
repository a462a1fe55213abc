//! MAVLink 2 message signing in the no_std core: a signer and a verifier over `sha2` (no
//! default features, no heap), time as an argument.
//!
//! Signature = the first 6 bytes of SHA-256(key ‖ header ‖ payload ‖ CRC ‖ link id ‖ timestamp),
//! a keyed hash (not HMAC), the header including the STX and the incompatibility flags with the
//! signed bit set. Timestamps count 10 µs since 2015-01-01 00:00 GMT in 48 bits. A stream is
//! (system, component, link id): its timestamps must grow (`<=` the stream's last is a replay,
//! as the C library and rust-mavlink reject), and a stream seen for the first time must be no
//! more than 60 s behind local time. The stream table is fixed ([`STREAMS`] slots, shared by
//! every link so a frame cannot be replayed on another link); a new stream is refused while
//! the table is full, never evicts one. Local time advances only from a correctly signed frame.
//!
//! The `mavlink` crate's own signing needs std (its clock is `SystemTime::now`, its table an
//! unbounded `HashMap`), hence this module. The messages accepted unsigned while signing is
//! required are listed once, in [`UNSIGNED_ALLOWED`].

use sha2::{Digest, Sha256};

/// Signed-frame trailer: link id (1), timestamp (6), signature (6).
pub const TRAILER_LEN: usize = 13;
/// Signature bytes (SHA-256 truncated to 48 bits).
pub const SIGNATURE_LEN: usize = 6;
/// Incompatibility flag of a signed frame.
pub const IFLAG_SIGNED: u8 = 0x01;
/// Timestamp units per second (10 µs).
pub const TICKS_PER_S: u64 = 100_000;
/// How far behind local time a new stream may start: 60 s (the spec's window).
pub const NEW_STREAM_WINDOW: u64 = 60 * TICKS_PER_S;
/// Unix time of the signing epoch, 2015-01-01 00:00:00 GMT \[s\].
pub const EPOCH_UNIX_S: u64 = 1_420_070_400;
/// Stream table size (the C library's 16).
pub const STREAMS: usize = 16;
/// Largest timestamp (48 bits).
pub const TIMESTAMP_MAX: u64 = (1 << 48) - 1;

/// Messages accepted unsigned while signing is required, the one list: RADIO_STATUS (the spec's
/// example: radios inject it), and HEARTBEAT so a ground station without the key still sees who
/// is there (PX4 PR #25284 allows HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE and COLLISION; the last
/// two are ignored by Plumb anyway). Nothing here changes the vehicle's state: a HEARTBEAT from
/// an unauthenticated sender is not taken as the ground station's.
pub const UNSIGNED_ALLOWED: [u32; 2] = [0, 109];

/// The signing policy parameter (PX4 1.15-1.17's `MAV_SIGN_CFG`, its values; PX4 1.18 replaced
/// it by "signing on while a key is stored").
pub const SIGN_CFG_NAME: &str = "MAV_SIGN_CFG";

/// Where signing is required: `MAV_SIGN_CFG` 0, 1, 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignPolicy {
    /// 0: not required; nothing is signed or checked.
    Off,
    /// 1: required on every link but the board's trusted link (PX4: "except USB").
    ExceptTrusted,
    /// 2: required on every link.
    Always,
}

impl SignPolicy {
    /// From the parameter's value (the table keeps it in 0..=2; anything else is the strictest).
    pub fn from_param(v: f32) -> Self {
        if v == 0.0 {
            Self::Off
        } else if v == 1.0 {
            Self::ExceptTrusted
        } else {
            Self::Always
        }
    }

    /// The parameter's value.
    pub const fn param_value(self) -> f32 {
        match self {
            Self::Off => 0.0,
            Self::ExceptTrusted => 1.0,
            Self::Always => 2.0,
        }
    }
}

/// Why a frame was refused while signing is required (the counters' index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Unsigned (or MAVLink 1) and not in [`UNSIGNED_ALLOWED`].
    Unsigned = 0,
    /// A signature that does not match (wrong key, altered bytes), or a key is missing.
    BadSignature = 1,
    /// Correctly signed but not newer than its stream (a replay), a new stream more than 60 s
    /// behind local time (stale), or a new stream with the stream table full.
    Replay = 2,
}

impl Refusal {
    /// Every reason, in counter order.
    pub const ALL: [Refusal; 3] = [Refusal::Unsigned, Refusal::BadSignature, Refusal::Replay];

    /// The reason in a STATUSTEXT.
    pub const fn text(self) -> &'static str {
        match self {
            Refusal::Unsigned => "unsigned",
            Refusal::BadSignature => "bad signature",
            Refusal::Replay => "replay/stale",
        }
    }
}

/// NAMED_VALUE_INT names of the refusal counters, in [`Refusal::ALL`] order (10 characters at
/// most): unsigned, bad signature, replay or stale timestamp.
pub const REFUSAL_NAMES: [&str; 3] = ["SIGN_REJ_U", "SIGN_REJ_S", "SIGN_REJ_R"];

/// A 32-byte signing key (never sent, logged or exposed as a parameter).
#[derive(Clone, PartialEq, Eq)]
pub struct SecretKey(pub [u8; 32]);

impl core::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("SecretKey(..)")
    }
}

/// What the verifier decided about one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Correctly signed, newer than its stream: accept.
    Ok,
    /// No signature.
    Unsigned,
    /// The signature does not match (wrong key, or altered bytes).
    BadSignature,
    /// Not newer than the stream's last timestamp.
    Replay,
    /// A new stream more than [`NEW_STREAM_WINDOW`] behind local time.
    Stale,
    /// A new stream, and the table is full.
    TableFull,
}

/// The 6-byte signature of `header ‖ payload ‖ crc ‖ link_id ‖ timestamp` under `key`.
pub fn signature(
    key: &SecretKey,
    header: &[u8],
    payload: &[u8],
    crc: [u8; 2],
    link_id: u8,
    timestamp: u64,
) -> [u8; 6] {
    let mut h = Sha256::new();
    h.update(key.0);
    h.update(header);
    h.update(payload);
    h.update(crc);
    h.update([link_id]);
    h.update(timestamp48(timestamp));
    let d = h.finalize();
    let mut out = [0u8; 6];
    for (o, b) in out.iter_mut().zip(d.iter()) {
        *o = *b;
    }
    out
}

fn timestamp48(t: u64) -> [u8; 6] {
    let b = t.to_le_bytes();
    [b[0], b[1], b[2], b[3], b[4], b[5]]
}

/// The timestamp of a trailer's bytes 1..7.
pub fn trailer_timestamp(trailer: &[u8; TRAILER_LEN]) -> u64 {
    let mut b = [0u8; 8];
    for (o, t) in b.iter_mut().zip(trailer.iter().skip(1).take(6)) {
        *o = *t;
    }
    u64::from_le_bytes(b)
}

/// The signing state of a vehicle: key, local time, stream table, and its own outgoing
/// timestamp.
#[derive(Debug, Clone)]
pub struct Signing {
    key: SecretKey,
    /// Local time \[10 µs since 2015\]: max(clock, newest correctly signed frame).
    local: u64,
    /// Last timestamp this side signed with (each frame takes a new one).
    sent: u64,
    streams: [Option<(u8, u8, u8, u64)>; STREAMS],
}

impl Signing {
    /// Signing with `key`, local time starting at `timestamp` (stored time or a clock; never
    /// below a timestamp this key already used).
    pub const fn new(key: SecretKey, timestamp: u64) -> Self {
        Self { key, local: timestamp, sent: timestamp, streams: [None; STREAMS] }
    }

    /// The key.
    pub fn key(&self) -> &SecretKey {
        &self.key
    }

    /// The newest signing time, sent or received \[10 µs since 2015\]: what a key store keeps,
    /// so that after a reboot local time starts no lower (and a new stream more than 60 s older
    /// is refused as stale, even without a clock).
    pub fn timestamp(&self) -> u64 {
        self.local.max(self.sent)
    }

    /// Local time now \[10 µs since 2015\].
    pub fn local_time(&self) -> u64 {
        self.local
    }

    /// The clock says `timestamp`: local time never goes back.
    pub fn advance_clock(&mut self, timestamp: u64) {
        self.local = self.local.max(timestamp.min(TIMESTAMP_MAX));
    }

    /// Verify a frame: its v2 `header` (10 bytes, STX first), `payload`, `crc` and `trailer`
    /// (`None`: unsigned). Only an [`Verdict::Ok`] frame updates the stream and local time.
    pub fn verify(
        &mut self,
        header: &[u8],
        payload: &[u8],
        crc: [u8; 2],
        trailer: Option<&[u8; TRAILER_LEN]>,
    ) -> Verdict {
        let Some(trailer) = trailer else { return Verdict::Unsigned };
        let link_id = trailer[0];
        let ts = trailer_timestamp(trailer);
        let sig = signature(&self.key, header, payload, crc, link_id, ts);
        // The signature first (as the C library): a forged frame learns nothing about the table.
        if trailer.get(7..) != Some(&sig[..]) {
            return Verdict::BadSignature;
        }
        let (sysid, compid) = (header.get(5).copied().unwrap_or(0), header.get(6).copied().unwrap_or(0));
        let slot = self
            .streams
            .iter()
            .position(|s| s.is_some_and(|(a, b, l, _)| (a, b, l) == (sysid, compid, link_id)));
        match slot.and_then(|i| self.streams.get_mut(i)) {
            Some(Some(stream)) => {
                if ts <= stream.3 {
                    return Verdict::Replay;
                }
                stream.3 = ts;
            }
            _ => {
                if ts.saturating_add(NEW_STREAM_WINDOW) < self.local {
                    return Verdict::Stale;
                }
                let Some(free) = self.streams.iter_mut().find(|s| s.is_none()) else {
                    return Verdict::TableFull;
                };
                *free = Some((sysid, compid, link_id, ts));
            }
        }
        self.local = self.local.max(ts);
        Verdict::Ok
    }

    /// The trailer for an outgoing frame on link `link_id`: `header` must already carry
    /// [`IFLAG_SIGNED`] and `crc` be computed over it. Each frame gets a timestamp above the
    /// last one sent and at least local time.
    pub fn sign(&mut self, header: &[u8], payload: &[u8], crc: [u8; 2], link_id: u8) -> [u8; TRAILER_LEN] {
        let ts = (self.sent + 1).max(self.local).min(TIMESTAMP_MAX);
        self.sent = ts;
        let sig = signature(&self.key, header, payload, crc, link_id, ts);
        let mut t = [0u8; TRAILER_LEN];
        t[0] = link_id;
        t[1..7].copy_from_slice(&timestamp48(ts));
        t[7..].copy_from_slice(&sig);
        t
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    const KEY: SecretKey = SecretKey([7; 32]);
    const HEADER: [u8; 10] = [0xFD, 9, IFLAG_SIGNED, 0, 0, 245, 190, 0, 0, 0];
    const PAYLOAD: [u8; 9] = [0, 0, 0, 0, 6, 8, 0, 0, 3];
    const CRC: [u8; 2] = [0x12, 0x34];
    const NOW: u64 = 1_000 * TICKS_PER_S;

    fn signed_by(key: &SecretKey, ts: u64, link_id: u8) -> [u8; TRAILER_LEN] {
        Signing::new(key.clone(), ts - 1).sign(&HEADER, &PAYLOAD, CRC, link_id)
    }

    #[test]
    fn the_signature_is_the_first_six_bytes_of_sha256_over_key_header_payload_crc_link_and_time() {
        let mut input = std::vec::Vec::new();
        input.extend_from_slice(&KEY.0);
        input.extend_from_slice(&HEADER);
        input.extend_from_slice(&PAYLOAD);
        input.extend_from_slice(&CRC);
        input.push(3);
        input.extend_from_slice(&NOW.to_le_bytes()[..6]);
        let d = Sha256::digest(&input);
        assert_eq!(signature(&KEY, &HEADER, &PAYLOAD, CRC, 3, NOW), d[..6]);
    }

    #[test]
    fn good_frames_pass_once_and_replays_forgeries_and_stale_streams_are_refused() {
        let mut v = Signing::new(KEY, NOW);
        let t = signed_by(&KEY, NOW + 1, 0);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&t)), Verdict::Ok);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&t)), Verdict::Replay);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, None), Verdict::Unsigned);
        let forged = signed_by(&SecretKey([8; 32]), NOW + 5, 0);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&forged)), Verdict::BadSignature);
        let mut flipped = signed_by(&KEY, NOW + 6, 0);
        flipped[12] ^= 1;
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&flipped)), Verdict::BadSignature);
        // A bad signature never moves local time.
        assert_eq!(v.local_time(), NOW + 1);
        // A new stream (link 1) more than 60 s behind local time.
        let stale = signed_by(&KEY, NOW - NEW_STREAM_WINDOW - 1, 1);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&stale)), Verdict::Stale);
        let recent = signed_by(&KEY, NOW - 10, 1);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&recent)), Verdict::Ok);
    }

    #[test]
    fn a_full_stream_table_refuses_new_streams_and_keeps_the_old_ones() {
        let mut v = Signing::new(KEY, NOW);
        for link in 0..STREAMS as u8 {
            assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&signed_by(&KEY, NOW + 1, link))), Verdict::Ok);
        }
        let extra = signed_by(&KEY, NOW + 2, 200);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&extra)), Verdict::TableFull);
        assert_eq!(v.verify(&HEADER, &PAYLOAD, CRC, Some(&signed_by(&KEY, NOW + 3, 0))), Verdict::Ok);
    }

    #[test]
    fn what_we_sign_verifies_and_every_frame_takes_a_new_timestamp() {
        let mut tx = Signing::new(KEY, NOW);
        let mut rx = Signing::new(KEY, NOW);
        for _ in 0..1000 {
            let t = tx.sign(&HEADER, &PAYLOAD, CRC, 4);
            assert_eq!(rx.verify(&HEADER, &PAYLOAD, CRC, Some(&t)), Verdict::Ok);
        }
        assert_eq!(tx.local_time(), NOW);
    }
}
