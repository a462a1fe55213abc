//! The vehicle-side MAVLink endpoint: receive, dispatch to services, and send.
//!
//! [`Endpoint::handle`] takes received bytes and queues the replies in the receiving link's
//! outbox (each service replies to whoever talked to it, on the link it came from);
//! [`Endpoint::poll`] flushes the outboxes and sends what is due (heartbeats, streams, paced
//! parameter lists, mission re-requests, vehicle events) on every link.

// MAVSDK 4.1, QGC and pymavlink still use PING, MISSION_SET_CURRENT, BODY_NED and the *_INT
// frames, which the dialect marks deprecated; a vehicle must keep answering them.
#![allow(deprecated)]

use crate::frame::{
    Frame, FrameReader, FrameWriter, MAX_RX_FRAME_LEN, ReaderStats, Unsent, sign_frame, v2_frame_len,
};
use crate::services;
use crate::signing::{
    REFUSAL_NAMES, Refusal, SIGN_CFG_NAME, SecretKey, SignPolicy, Signing, UNSIGNED_ALLOWED, Verdict,
};
use crate::streams::{self, Emit, STREAM_COUNT, STREAMS, Snapshot};
use crate::vehicle::{
    Event, MissionList, MissionState, OffboardSetpoint, StatusText, Vehicle, VehicleStatus,
};
use crate::{
    COMP_ID, EVENTS_PER_POLL, LINK_COUNT, OUTBOX_BYTES, REPLY_BYTES, REPLY_PEERS, REPLY_QUOTA_BYTES,
    mission::Upload, offboard, params::ParamCursor, wire,
};
use mavlink::dialects::common::{self as mav, MavMessage};
use mavlink::{MavlinkVersion, MessageData};
use plumb_hal::{Instant, KeyRecord};

/// MAVLink FIRMWARE_VERSION_TYPE_DEV.
pub const FIRMWARE_VERSION_TYPE_DEV: u8 = 0;

/// AUTOPILOT_VERSION `flight_sw_version`: `major << 24 | minor << 16 | patch << 8 | type`.
pub const fn sw_version(major: u8, minor: u8, patch: u8, version_type: u8) -> u32 {
    ((major as u32) << 24) | ((minor as u32) << 16) | ((patch as u32) << 8) | version_type as u32
}

/// Identity of the vehicle on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// MAVLink system id (1..=254, not 245 or 255, which MAVSDK and QGC use).
    pub system_id: u8,
    /// AUTOPILOT_VERSION `flight_sw_version` (see [`sw_version`]).
    pub flight_sw_version: u32,
    /// AUTOPILOT_VERSION vendor id.
    pub vendor_id: u16,
    /// AUTOPILOT_VERSION product id.
    pub product_id: u16,
    /// AUTOPILOT_VERSION uid (unique per vehicle).
    pub uid: u64,
    /// Unix time at boot \[µs\] for SYSTEM_TIME (0: unknown, as MAVLink's 0; a board with a
    /// GPS or RTC time sets it).
    pub unix_time_at_boot_us: u64,
}

impl Config {
    /// Defaults for `system_id`: version 0.1.0 dev, vendor/product 0, uid = system id.
    pub const fn new(system_id: u8) -> Self {
        Self {
            system_id,
            flight_sw_version: sw_version(0, 1, 0, FIRMWARE_VERSION_TYPE_DEV),
            vendor_id: 0,
            product_id: 0,
            uid: system_id as u64,
            unix_time_at_boot_us: 0,
        }
    }
}

/// One of the endpoint's links (PX4 layout: a GCS link and an API/offboard link).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Link {
    /// Ground control station (QGC, pymavlink), PX4's UDP 18570+i → 14550.
    Gcs,
    /// API / offboard (MAVSDK, MAVROS), PX4's UDP 14580+i → 14540+i.
    Api,
}

impl Link {
    /// Every link, in index order.
    pub const ALL: [Link; LINK_COUNT] = [Link::Gcs, Link::Api];

    /// Index `0..LINK_COUNT`.
    pub const fn index(self) -> usize {
        match self {
            Link::Gcs => 0,
            Link::Api => 1,
        }
    }
}

/// How a link delivers bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Framing {
    /// A byte stream (UART, TCP): a frame may span several reads.
    #[default]
    Stream,
    /// Datagrams (UDP): each read is one datagram, parsed on its own; a frame never spans two,
    /// so whatever is left over at the end of a datagram is dropped.
    Datagram,
}

/// A MAVLink sender: system and component id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    /// System id.
    pub system_id: u8,
    /// Component id.
    pub component_id: u8,
}

/// Counters of one link; all saturate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Framing counters.
    pub rx: ReaderStats,
    /// Frames not addressed to us, or from our own system id.
    pub ignored: u32,
    /// Frames addressed to us that no service handles.
    pub unhandled: u32,
    /// CRC-valid frames whose fields the dialect cannot decode.
    pub parse_errors: u32,
    /// Messages refused for invalid content (e.g. a NaN in a setpoint field in use).
    pub rejected: u32,
    /// Frames queued for sending.
    pub tx_frames: u32,
    /// Bytes queued for sending.
    pub tx_bytes: u32,
    /// Frames dropped because the outbox was full.
    pub tx_dropped: u32,
    /// Frames refused while signing is required: unsigned (or MAVLink 1) and not in
    /// [`UNSIGNED_ALLOWED`].
    pub rx_unsigned: u32,
    /// Frames refused for a signature that does not match (wrong key, altered bytes).
    pub rx_bad_signature: u32,
    /// Correctly signed frames refused as replays, stale new streams, or a full stream table.
    pub rx_replay: u32,
    /// Replies (ACKs, mission protocol, parameter answers) dropped because their sender used
    /// up its share of the reply queue in one tick ([`crate::REPLY_QUOTA_BYTES`]).
    pub reply_dropped: u32,
}

pub(crate) fn bump(counter: &mut u32) {
    *counter = counter.saturating_add(1);
}

/// Serialise one of the messages the endpoint sends: `(id, CRC_EXTRA, payload length)`, and
/// [`MAX_SENT_LEN`], the largest of their payloads (the buffer `push` serialises into: zeroing
/// 255 bytes for each message sent was a tenth of a busy tick's transmit).
///
/// Matching only these (rather than `MavMessage::ser` over the whole dialect) keeps the other
/// ~200 serialisers out of the firmware (~14 KB of Cortex-M4 code). `None` for anything else,
/// which the endpoint never builds.
macro_rules! sent_messages {
    ($($variant:ident => $data:ident),+ $(,)?) => {
        /// The largest payload of the messages [`serialize_sent`] writes \[bytes\].
        const MAX_SENT_LEN: usize = {
            let mut m = 0;
            $(if mav::$data::ENCODED_LEN > m {
                m = mav::$data::ENCODED_LEN;
            })+
            m
        };

        fn serialize_sent(msg: &MavMessage, payload: &mut [u8; MAX_SENT_LEN]) -> Option<(u32, u8, usize)> {
            // `ser` panics only on a buffer shorter than its message: none is longer than
            // MAX_SENT_LEN.
            match msg {
                $(MavMessage::$variant(d) => {
                    Some((mav::$data::ID, mav::$data::EXTRA_CRC, d.ser(MavlinkVersion::V2, payload)))
                })+
                _ => None,
            }
        }
    };
}

sent_messages!(
    HEARTBEAT => HEARTBEAT_DATA,
    SYS_STATUS => SYS_STATUS_DATA,
    EXTENDED_SYS_STATE => EXTENDED_SYS_STATE_DATA,
    ATTITUDE => ATTITUDE_DATA,
    ATTITUDE_QUATERNION => ATTITUDE_QUATERNION_DATA,
    LOCAL_POSITION_NED => LOCAL_POSITION_NED_DATA,
    GLOBAL_POSITION_INT => GLOBAL_POSITION_INT_DATA,
    GPS_RAW_INT => GPS_RAW_INT_DATA,
    HOME_POSITION => HOME_POSITION_DATA,
    BATTERY_STATUS => BATTERY_STATUS_DATA,
    VFR_HUD => VFR_HUD_DATA,
    NAMED_VALUE_FLOAT => NAMED_VALUE_FLOAT_DATA,
    NAMED_VALUE_INT => NAMED_VALUE_INT_DATA,
    AUTOPILOT_VERSION => AUTOPILOT_VERSION_DATA,
    PROTOCOL_VERSION => PROTOCOL_VERSION_DATA,
    STATUSTEXT => STATUSTEXT_DATA,
    MISSION_ITEM_REACHED => MISSION_ITEM_REACHED_DATA,
    MISSION_ITEM_INT => MISSION_ITEM_INT_DATA,
    MISSION_REQUEST_INT => MISSION_REQUEST_INT_DATA,
    PARAM_VALUE => PARAM_VALUE_DATA,
    PARAM_ERROR => PARAM_ERROR_DATA,
    PING => PING_DATA,
    SYSTEM_TIME => SYSTEM_TIME_DATA,
);

/// A stream's state on one link.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slot {
    /// `None` = disabled.
    pub(crate) interval_us: Option<u32>,
    pub(crate) due: Instant,
}

const HEARTBEAT_SLOT: usize = streams::slot(mav::HEARTBEAT_DATA::ID);
const EXTENDED_SYS_STATE_SLOT: usize = streams::slot(mav::EXTENDED_SYS_STATE_DATA::ID);
const MISSION_CURRENT_SLOT: usize = streams::slot(mav::MISSION_CURRENT_DATA::ID);

/// Message ids a client waits on: they go to the reply queue, never behind the streams.
const REPLY_IDS: [u32; 7] = [
    wire::COMMAND_ACK_ID,
    mav::MISSION_ACK_DATA::ID,
    mav::MISSION_COUNT_DATA::ID,
    mav::MISSION_REQUEST_INT_DATA::ID,
    mav::MISSION_ITEM_INT_DATA::ID,
    mav::PARAM_VALUE_DATA::ID,
    mav::PARAM_ERROR_DATA::ID,
];

/// Parameters whose pending reads a link holds as bits (more are answered at once).
pub(crate) const PARAM_READ_BITS: usize = 256;

/// Per-link state: framing, sequence numbers, outbox, stream rates and the parameter list.
pub(crate) struct LinkState {
    reader: FrameReader,
    framing: Framing,
    writer: FrameWriter,
    outbox: heapless::Vec<u8, OUTBOX_BYTES>,
    /// Replies a client waits on, flushed before the outbox: streams never crowd them out.
    replies: heapless::Vec<u8, REPLY_BYTES>,
    /// The sender of the frame being handled: its replies are charged to its quota.
    reply_src: Option<Peer>,
    /// Reply bytes queued per sender since the last flush; senders past the table share the
    /// last bucket.
    reply_use: [(Option<Peer>, u16); REPLY_PEERS],
    /// PARAM_REQUEST_READs pending, one bit per parameter index: a burst of reads costs at
    /// most one answer per parameter, whoever asked.
    pub(crate) param_reads: [u32; PARAM_READ_BITS / 32],
    pub(crate) streams: [Slot; STREAM_COUNT],
    pub(crate) param_cursor: Option<ParamCursor>,
    peer: Option<(Peer, Instant)>,
    pub(crate) stats: LinkStats,
}

impl LinkState {
    // A const loop over two arrays of STREAM_COUNT slots: the index is always in range.
    #[allow(clippy::indexing_slicing)]
    const fn new(system_id: u8) -> Self {
        let mut streams = [Slot { interval_us: None, due: Instant::from_micros(0) }; STREAM_COUNT];
        let mut i = 0;
        while i < STREAM_COUNT {
            streams[i].interval_us = Some(STREAMS[i].interval_us);
            i += 1;
        }
        Self {
            reader: FrameReader::new(),
            framing: Framing::Stream,
            writer: FrameWriter::new(system_id, COMP_ID),
            outbox: heapless::Vec::new(),
            replies: heapless::Vec::new(),
            reply_src: None,
            reply_use: [(None, 0); REPLY_PEERS],
            param_reads: [0; PARAM_READ_BITS / 32],
            streams,
            param_cursor: None,
            peer: None,
            stats: LinkStats {
                rx: ReaderStats::ZERO,
                ignored: 0,
                unhandled: 0,
                parse_errors: 0,
                rejected: 0,
                tx_frames: 0,
                tx_bytes: 0,
                tx_dropped: 0,
                rx_unsigned: 0,
                rx_bad_signature: 0,
                rx_replay: 0,
                reply_dropped: 0,
            },
        }
    }

    /// Queue a typed message.
    pub(crate) fn push(&mut self, msg: &MavMessage) {
        let mut payload = [0u8; MAX_SENT_LEN];
        match serialize_sent(msg, &mut payload) {
            Some((msg_id, extra_crc, len)) if let Some(p) = payload.get(..len) => {
                self.push_raw(msg_id, extra_crc, p)
            }
            _ => bump(&mut self.stats.tx_dropped),
        }
    }

    /// Queue a raw payload: encoded in place at the end of its queue (no frame buffer to
    /// zero and then copy over: a tenth of a busy tick's transmit).
    pub(crate) fn push_raw(&mut self, msg_id: u32, extra_crc: u8, payload: &[u8]) {
        let reply = REPLY_IDS.contains(&msg_id);
        if reply && !self.charge_reply(V2_MAX_OVERHEAD + payload.len()) {
            return bump(&mut self.stats.reply_dropped);
        }
        let sent = if reply {
            self.writer.encode_onto(msg_id, extra_crc, payload, &mut self.replies)
        } else {
            self.writer.encode_onto(msg_id, extra_crc, payload, &mut self.outbox)
        };
        match sent {
            Ok(n) => {
                bump(&mut self.stats.tx_frames);
                self.stats.tx_bytes = self.stats.tx_bytes.saturating_add(n as u32);
            }
            Err(Unsent::Full) if reply => bump(&mut self.stats.reply_dropped),
            Err(_) => bump(&mut self.stats.tx_dropped),
        }
    }

    /// Charge `n` reply bytes to the sender being answered; false if that exceeds its share.
    /// Replies to nobody in particular (broadcast ACKs of finished commands) are not charged.
    fn charge_reply(&mut self, n: usize) -> bool {
        let Some(src) = self.reply_src else { return true };
        // The first share is the ground station's (the last HEARTBEAT sender on this link),
        // whoever else floods in the same tick; the others go first come, first served, and
        // the senders past the table share the last one.
        let gcs = self.peer.map(|(p, _)| p);
        let slot = if gcs == Some(src) {
            0
        } else {
            match self.reply_use.iter().skip(1).position(|(p, _)| *p == Some(src)) {
                Some(i) => i + 1,
                None => match self.reply_use.iter().skip(1).position(|(p, _)| p.is_none()) {
                    Some(i) if i + 2 < REPLY_PEERS => i + 1,
                    _ => REPLY_PEERS - 1,
                },
            }
        };
        let Some(entry) = self.reply_use.get_mut(slot) else { return false };
        if entry.0.is_none() && slot > 0 && slot + 1 < REPLY_PEERS {
            entry.0 = Some(src);
        }
        let used = usize::from(entry.1) + n;
        if used > REPLY_QUOTA_BYTES {
            return false;
        }
        entry.1 = used as u16;
        true
    }

    /// Queue a typed or raw message.
    pub(crate) fn emit(&mut self, e: Emit<'_>) {
        match e {
            Emit::Msg(msg) => self.push(msg),
            Emit::Raw { msg_id, extra_crc, payload } => self.push_raw(msg_id, extra_crc, payload),
        }
    }

    /// Queue a stream's message now (an on-change send) and restart its period.
    fn push_stream_now(&mut self, slot: usize, now: Instant, msg: Emit<'_>) {
        self.emit(msg);
        if let Some(s) = self.streams.get_mut(slot)
            && let Some(interval) = s.interval_us
        {
            s.due = now.add_micros(u64::from(interval));
        }
    }

    fn run_streams(&mut self, now: Instant, snap: &Snapshot) {
        for (i, def) in STREAMS.iter().enumerate() {
            let Some(slot) = self.streams.get_mut(i) else { continue };
            let Some(interval) = slot.interval_us else { continue };
            if now < slot.due {
                continue;
            }
            // deadline += period keeps the rate exact; resynchronise after a pause instead of
            // sending a burst.
            let mut due = slot.due.add_micros(u64::from(interval));
            if due <= now {
                due = now.add_micros(u64::from(interval));
            }
            slot.due = due;
            streams::build(def.msg_id, snap, self);
        }
    }
}

/// Pass each frame of `queue` to `sink`, signed for `link` if `signing` is given.
fn send_frames(queue: &[u8], link: Link, signing: Option<&mut Signing>, sink: &mut impl FnMut(&[u8])) {
    let mut rest = queue;
    let Some(sig) = signing else {
        while let Some(n) = v2_frame_len(rest)
            && let Some((frame, tail)) = rest.split_at_checked(n)
        {
            sink(frame);
            rest = tail;
        }
        return;
    };
    // Only a signed link needs the buffer (zeroing it on every flush of an unsigned link cost
    // more than the flush).
    let mut signed = [0u8; MAX_RX_FRAME_LEN];
    while let Some(n) = v2_frame_len(rest)
        && let Some((frame, tail)) = rest.split_at_checked(n)
    {
        // One link id per link (the spec: it stops cross-link replay).
        if let Some(m) = sign_frame(frame, sig, link.index() as u8, &mut signed)
            && let Some(f) = signed.get(..m)
        {
            sink(f);
        }
        rest = tail;
    }
}

/// SETUP_SIGNING message id.
const SETUP_SIGNING_ID: u32 = mav::SETUP_SIGNING_DATA::ID;

/// A v2 frame's bytes besides its payload (header, CRC), for charging a reply before encoding.
const V2_MAX_OVERHEAD: usize = crate::frame::V2_HEADER_LEN + crate::frame::CRC_LEN;

/// The vehicle-side MAVLink endpoint for [`LINK_COUNT`] links.
///
/// Budget: about 14 KiB, mostly the per-link outbox ([`OUTBOX_BYTES`]), reply queue
/// ([`REPLY_BYTES`]) and receive buffer
/// (280 B), the mission upload staging list ([`crate::MISSION_CAPACITY`] × 32 B) and the fence
/// and rally staging list ([`crate::fence::FENCE_ITEMS_MAX`] × 32 B); no heap.
/// `new` is `const`, so the firmware can hold it in a `static`.
pub struct Endpoint {
    pub(crate) cfg: Config,
    pub(crate) links: [LinkState; LINK_COUNT],
    pub(crate) upload: Option<Upload>,
    pub(crate) staging: MissionList,
    /// Fence and rally upload staging ([`crate::fence::FENCE_ITEMS_MAX`] × 32 B).
    pub(crate) plan_staging: crate::fence::PlanList,
    sent_status: Option<VehicleStatus>,
    sent_mission: Option<(u16, u16, MissionState)>,
    /// The key and signing time (`None`: no key).
    signing: Option<Signing>,
    /// Where signing is required (`MAV_SIGN_CFG` when the vehicle has it).
    policy: SignPolicy,
    /// The board's trusted link (PX4: USB), unsigned under [`SignPolicy::ExceptTrusted`].
    trusted_link: Option<Link>,
    /// Index of `MAV_SIGN_CFG` in the vehicle's table, once looked up (`Some(None)`: none).
    sign_cfg_index: Option<Option<u16>>,
    /// Frames refused by signing, per [`Refusal`], the newest refusal's reason, and the total
    /// the last STATUSTEXT reported, when.
    sig_refused: [u32; 3],
    sig_last: Refusal,
    sig_reported: (u32, Option<Instant>),
    /// When the refusal counters last went out as NAMED_VALUE_INTs.
    sig_counters_sent: Option<Instant>,
    /// The key changed (SETUP_SIGNING) and is not in the key store yet.
    key_dirty: bool,
    /// The frame being handled was correctly signed with the key.
    frame_authenticated: bool,
    /// When a ground station's (MAV_TYPE_GCS) HEARTBEAT was last received on any link.
    gcs_heartbeat: Option<Instant>,
}

impl Endpoint {
    /// An endpoint for `cfg`, with the default streams on every link.
    pub const fn new(cfg: Config) -> Self {
        Self {
            cfg,
            links: [LinkState::new(cfg.system_id), LinkState::new(cfg.system_id)],
            upload: None,
            staging: heapless::Vec::new(),
            plan_staging: heapless::Vec::new(),
            sent_status: None,
            sent_mission: None,
            signing: None,
            policy: SignPolicy::Off,
            trusted_link: None,
            sign_cfg_index: None,
            sig_refused: [0; 3],
            sig_last: Refusal::Unsigned,
            sig_reported: (0, None),
            sig_counters_sent: None,
            key_dirty: false,
            frame_authenticated: false,
            gcs_heartbeat: None,
        }
    }

    /// Signing with `key` (`None`: none), and the policy: off without a key, else required on
    /// every link except `unsigned_link` (which becomes the trusted link; e.g. localhost MAVSDK,
    /// which has no signing). `timestamp` is the signing time now \[10 µs since 2015\]: the
    /// stored time or a clock, never below what the key already used. Outgoing frames are
    /// signed on the links where signing is required. A vehicle with `MAV_SIGN_CFG` takes the
    /// policy from that parameter at the next frame: set it too
    /// ([`crate::Autopilot::set_signing`] does).
    pub fn set_signing(&mut self, key: Option<SecretKey>, timestamp: u64, unsigned_link: Option<Link>) {
        self.policy = match (&key, unsigned_link) {
            (None, _) => SignPolicy::Off,
            (Some(_), None) => SignPolicy::Always,
            (Some(_), Some(_)) => SignPolicy::ExceptTrusted,
        };
        if unsigned_link.is_some() {
            self.trusted_link = unsigned_link;
        }
        self.signing = key.map(|k| Signing::new(k, timestamp));
    }

    /// The key alone (from the key store at boot), the policy unchanged.
    pub fn set_signing_key(&mut self, key: Option<SecretKey>, timestamp: u64) {
        self.signing = key.map(|k| Signing::new(k, timestamp));
    }

    /// Where signing is required. A vehicle with `MAV_SIGN_CFG` overrides it at the next frame.
    pub fn set_signing_policy(&mut self, policy: SignPolicy) {
        self.policy = policy;
    }

    /// The policy in force.
    pub fn signing_policy(&self) -> SignPolicy {
        self.policy
    }

    /// The board's trusted link (PX4: USB): unsigned frames pass there under
    /// [`SignPolicy::ExceptTrusted`]. `None`: no such link (the policy then requires signing
    /// everywhere).
    pub fn set_trusted_link(&mut self, link: Option<Link>) {
        self.trusted_link = link;
    }

    /// Signing is required on `link` now.
    pub fn signing_required(&self, link: Link) -> bool {
        match self.policy {
            SignPolicy::Off => false,
            SignPolicy::Always => true,
            SignPolicy::ExceptTrusted => self.trusted_link != Some(link),
        }
    }

    /// What a key store should hold now: the key and the newest signing time.
    pub fn key_record(&self) -> Option<KeyRecord> {
        self.signing.as_ref().map(|s| KeyRecord { key: s.key().0, timestamp: s.timestamp() })
    }

    /// The key changed since the last [`take_key_dirty`](Self::take_key_dirty): store it now.
    pub fn take_key_dirty(&mut self) -> bool {
        core::mem::take(&mut self.key_dirty)
    }

    /// The board's real-time clock (or GPS time) says `timestamp` \[10 µs since 2015\]: signing
    /// time never goes back. Signing time is wall time, not the loop's `now`: a SITL faster than
    /// real time must not run ahead of its ground station's clock.
    pub fn signing_clock(&mut self, timestamp: u64) {
        if let Some(sig) = self.signing.as_mut() {
            sig.advance_clock(timestamp);
        }
    }

    /// Frames refused by signing so far (all links, every reason).
    pub fn signing_refused(&self) -> u32 {
        self.sig_refused.iter().fold(0u32, |a, b| a.saturating_add(*b))
    }

    /// Frames refused by signing so far for `reason` (all links).
    pub fn signing_refused_for(&self, reason: Refusal) -> u32 {
        self.sig_refused.get(reason as usize).copied().unwrap_or(0)
    }

    /// The policy from the vehicle's `MAV_SIGN_CFG`, if it has one (the one parameter table
    /// is the authority: a PARAM_SET takes effect at the next frame, no restart).
    fn sync_policy(&mut self, vehicle: &impl Vehicle) {
        let index = *self.sign_cfg_index.get_or_insert_with(|| vehicle.param_index(SIGN_CFG_NAME));
        if let Some(p) = index.and_then(|i| vehicle.param(i)) {
            self.policy = SignPolicy::from_param(p.value);
        }
    }

    /// Signing is required on `link`, and the frame passes: a correct signature, newer than its
    /// stream. Refusals are counted; allowlisted unsigned messages are let through unrefused but
    /// still false (they change nothing). Required without a key: nothing but the allowlist
    /// passes (fails closed, unlike PX4 #26813).
    fn authenticated(&mut self, link: Link, frame: &Frame) -> bool {
        self.frame_authenticated = false;
        if !self.signing_required(link) {
            // Taken either way; a signed frame that verifies is authenticated (it may change
            // the signing policy or key), anything else is not.
            if let Some(sig) = self.signing.as_mut().filter(|_| self.policy != SignPolicy::Off)
                && frame.signed
            {
                let (header, payload, crc, trailer) = frame.signed_parts();
                self.frame_authenticated = sig.verify(header, payload, crc, trailer) == Verdict::Ok;
            }
            return true;
        }
        let verdict = if frame.version == MavlinkVersion::V1 {
            // MAVLink 1 cannot be signed: accepting it would be the downgrade (CVE-2020-10283).
            Verdict::Unsigned
        } else {
            let (header, payload, crc, trailer) = frame.signed_parts();
            match self.signing.as_mut() {
                Some(sig) => sig.verify(header, payload, crc, trailer),
                None if trailer.is_none() => Verdict::Unsigned,
                None => Verdict::BadSignature,
            }
        };
        let stats = &mut self.link_mut(link).stats;
        let reason = match verdict {
            Verdict::Ok => {
                self.frame_authenticated = true;
                return true;
            }
            Verdict::Unsigned if UNSIGNED_ALLOWED.contains(&frame.msg_id) => return false,
            Verdict::Unsigned => {
                bump(&mut stats.rx_unsigned);
                Refusal::Unsigned
            }
            Verdict::BadSignature => {
                bump(&mut stats.rx_bad_signature);
                Refusal::BadSignature
            }
            Verdict::Replay | Verdict::Stale | Verdict::TableFull => {
                bump(&mut stats.rx_replay);
                Refusal::Replay
            }
        };
        if let Some(c) = self.sig_refused.get_mut(reason as usize) {
            bump(c);
        }
        self.sig_last = reason;
        false
    }

    /// A change of `MAV_SIGN_CFG` by PARAM_SET: any time signing is off, else only from the
    /// frame being handled if it was authenticated (correctly signed with the key, on any
    /// link), never an unsigned one over the trusted link.
    pub(crate) fn may_change_signing(&self) -> bool {
        self.policy == SignPolicy::Off || self.frame_authenticated
    }

    /// SETUP_SIGNING (256): initial_timestamp (0..8), target sys/comp (8, 9), secret_key
    /// (10..42). Taken only while disarmed (PX4) and when signing is off, or there is no key
    /// yet (provisioning over the trusted link), or the frame was correctly signed with the
    /// current key (on any link): never unsigned over the trusted link while a key is set. A zero key and timestamp removes the key and sets `MAV_SIGN_CFG` 0; a key
    /// while signing is off sets it 2 (required everywhere; 1 stays 1). No ACK exists for it; a
    /// STATUSTEXT says what happened (the key is never echoed). The key store gets the change.
    fn on_setup_signing(&mut self, link: Link, frame: &Frame, vehicle: &mut impl Vehicle) {
        let p: [u8; 42] = frame.payload_padded();
        let (Some(&ts), Some(&target_system), Some(&target_component), Some(key)) =
            (p.first_chunk::<8>(), p.get(8), p.get(9), p.get(10..42))
        else {
            return;
        };
        if !(target_system == self.cfg.system_id && (target_component == 0 || target_component == COMP_ID)) {
            // Addressed only: never a broadcast.
            return self.count_ignored(link);
        }
        let authenticated =
            self.policy == SignPolicy::Off || self.signing.is_none() || self.frame_authenticated;
        let text = if vehicle.status().armed {
            "Signing: not changed while armed"
        } else if !authenticated {
            "Signing: change the key over a signed link"
        } else {
            let ts = u64::from_le_bytes(ts);
            let mut k = [0u8; 32];
            k.copy_from_slice(key);
            let (policy, text) = if ts == 0 && k == [0; 32] {
                self.signing = None;
                (SignPolicy::Off, "Signing: off")
            } else {
                let now = self.signing.as_ref().map_or(0, Signing::timestamp);
                self.signing = Some(Signing::new(SecretKey(k), ts.max(now)));
                let policy = if self.policy == SignPolicy::Off { SignPolicy::Always } else { self.policy };
                (policy, "Signing: key set")
            };
            self.key_dirty = true;
            self.policy = policy;
            if let Some(i) = vehicle.param_index(SIGN_CFG_NAME) {
                // Disarmed (checked above), in range: the table takes it.
                let _ = vehicle.param_set(i, policy.param_value());
            }
            text
        };
        self.queue_text_all(&StatusText::new(crate::vehicle::Severity::Notice, text));
    }

    /// At most once a second, a STATUSTEXT with the count of frames signing refused and the
    /// newest refusal's reason; and, once a second while signing is on or anything was
    /// refused, the counters per reason as NAMED_VALUE_INTs ([`REFUSAL_NAMES`]).
    fn report_signing(&mut self, now: Instant) {
        let total = self.signing_refused();
        let (reported, at) = self.sig_reported;
        if total != reported && at.is_none_or(|t| now.micros_since(t) >= 1_000_000) {
            self.sig_reported = (total, Some(now));
            let last = self.sig_last;
            let mut text = crate::vehicle::Text::<50>::new();
            text.s("Signing: ")
                .u(total)
                .s(" refused, ")
                .s(last.text())
                .s(" ")
                .u(self.signing_refused_for(last));
            self.queue_text_all(&StatusText::new(crate::vehicle::Severity::Warning, text.as_str()));
        }
        let due = self.sig_counters_sent.is_none_or(|t| now.micros_since(t) >= 1_000_000);
        if due && (self.policy != SignPolicy::Off || total > 0) {
            self.sig_counters_sent = Some(now);
            let time_boot_ms = (now.as_micros() / 1000) as u32;
            for (reason, name) in Refusal::ALL.into_iter().zip(REFUSAL_NAMES) {
                let mut n = [0u8; 10];
                for (o, c) in n.iter_mut().zip(name.bytes()) {
                    *o = c;
                }
                let msg = MavMessage::NAMED_VALUE_INT(mav::NAMED_VALUE_INT_DATA {
                    time_boot_ms,
                    value: i32::try_from(self.signing_refused_for(reason)).unwrap_or(i32::MAX),
                    name: n.into(),
                });
                self.queue_all(&msg);
            }
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The state of `link`.
    pub(crate) fn link(&self, link: Link) -> &LinkState {
        let [gcs, api] = &self.links;
        match link {
            Link::Gcs => gcs,
            Link::Api => api,
        }
    }

    /// The state of `link`, to change.
    pub(crate) fn link_mut(&mut self, link: Link) -> &mut LinkState {
        let [gcs, api] = &mut self.links;
        match link {
            Link::Gcs => gcs,
            Link::Api => api,
        }
    }

    /// Counters of `link`.
    pub fn stats(&self, link: Link) -> LinkStats {
        let l = self.link(link);
        LinkStats { rx: l.reader.stats(), ..l.stats }
    }

    /// The last peer heard sending a HEARTBEAT on `link`, and when (for a datalink-loss
    /// failsafe).
    pub fn peer(&self, link: Link) -> Option<(Peer, Instant)> {
        self.link(link).peer
    }

    /// When a ground station's HEARTBEAT (MAV_TYPE_GCS, as PX4's datalink check counts them) was
    /// last received on any link; with signing on, only an authenticated one counts.
    pub fn gcs_heartbeat(&self) -> Option<Instant> {
        self.gcs_heartbeat
    }

    /// The interval \[µs\] of stream `msg_id` on `link`; `None` if disabled or not a stream.
    pub fn stream_interval_us(&self, link: Link, msg_id: u32) -> Option<u32> {
        streams::stream_index(msg_id).and_then(|i| self.link(link).streams.get(i)?.interval_us)
    }

    /// How `link` delivers bytes (default [`Framing::Stream`]; UDP links are
    /// [`Framing::Datagram`]).
    pub fn set_framing(&mut self, link: Link, framing: Framing) {
        let l = self.link_mut(link);
        l.framing = framing;
        l.reader.discard();
    }

    /// True while a mission upload is in progress.
    pub fn upload_in_progress(&self) -> bool {
        self.upload.is_some()
    }

    /// Take bytes received on `link` (on a [`Framing::Stream`] link any chunking; on a
    /// [`Framing::Datagram`] link one datagram). Replies are queued and go out on the next
    /// [`poll`](Self::poll).
    ///
    /// Returns true if the bytes held at least one complete, CRC-valid frame from another
    /// system: only then may a datagram link make the sender its reply address.
    pub fn handle(&mut self, link: Link, bytes: &[u8], now: Instant, vehicle: &mut impl Vehicle) -> bool {
        self.sync_policy(vehicle);
        let mut input = bytes;
        let mut accepted = false;
        // One frame for the whole chunk, filled in place (see `FrameReader::next_frame_into`).
        let mut frame = Frame::empty();
        while self.link_mut(link).reader.next_frame_into(&mut input, &mut frame) {
            if !self.authenticated(link, &frame) {
                continue;
            }
            accepted |= frame.system_id() != self.cfg.system_id;
            self.on_frame(link, &frame, now, vehicle);
            // A PARAM_SET of MAV_SIGN_CFG applies from the next frame on.
            self.sync_policy(vehicle);
            self.link_mut(link).reply_src = None;
            // A command may have changed mode or arm state: heartbeat right after its ACK.
            self.check_status(now, vehicle.status(), false);
        }
        let l = self.link_mut(link);
        if l.framing == Framing::Datagram {
            l.reader.discard();
        }
        accepted
    }

    /// Send everything due at `now`: queued replies, vehicle events, on-change heartbeat and
    /// MISSION_CURRENT, mission re-requests, paced parameter lists and the streams. Each frame
    /// is passed to `sink` with its link.
    pub fn poll(&mut self, now: Instant, vehicle: &mut impl Vehicle, sink: &mut impl FnMut(Link, &[u8])) {
        self.sync_policy(vehicle);
        self.report_signing(now);
        self.flush(sink);
        for _ in 0..EVENTS_PER_POLL {
            let Some(event) = vehicle.next_event() else { break };
            self.on_event(event, now, vehicle.status());
        }
        let snap = self.snapshot(now, vehicle);
        self.check_status(now, snap.status, false);
        let mission = (snap.telem.mission_current, snap.mission_count, snap.telem.mission_state);
        if self.sent_mission != Some(mission) {
            self.send_mission_current(now, mission, &snap.status);
        }
        self.run_mission_timeouts(now);
        self.run_param_reads(vehicle);
        self.run_param_lists(now, vehicle);
        for l in &mut self.links {
            l.run_streams(now, &snap);
        }
        self.flush(sink);
    }

    /// MISSION_CURRENT on every link now, restarting its period.
    pub(crate) fn send_mission_current(
        &mut self,
        now: Instant,
        mission: (u16, u16, MissionState),
        status: &VehicleStatus,
    ) {
        self.sent_mission = Some(mission);
        let payload = streams::mission_current(mission.0, mission.1, mission.2, status);
        for l in &mut self.links {
            let msg = Emit::Raw {
                msg_id: mav::MISSION_CURRENT_DATA::ID,
                extra_crc: mav::MISSION_CURRENT_DATA::EXTRA_CRC,
                payload: &payload,
            };
            l.push_stream_now(MISSION_CURRENT_SLOT, now, msg);
        }
    }

    fn flush(&mut self, sink: &mut impl FnMut(Link, &[u8])) {
        let required = Link::ALL.map(|l| self.signing_required(l));
        for ((l, link), required) in self.links.iter_mut().zip(Link::ALL).zip(required) {
            let mut signing = self.signing.as_mut().filter(|_| required);
            // Replies first: a client waiting on an ACK gets it before the streams.
            for queue in [&l.replies[..], &l.outbox[..]] {
                send_frames(queue, link, signing.as_deref_mut(), &mut |f| sink(link, f));
            }
            l.replies.clear();
            l.outbox.clear();
            l.reply_use = [(None, 0); REPLY_PEERS];
        }
    }

    /// Send the replies [`handle`](Self::handle) queued on `link` now, to `sink`: a datagram
    /// link sends them to the sender of the datagram just handled (issue 11: the replies to 20
    /// other senders went to the ground station's address, whose socket overflowed and lost its
    /// COMMAND_ACK). The per-sender shares still run to the next [`poll`](Self::poll).
    pub fn flush_replies(&mut self, link: Link, sink: &mut impl FnMut(&[u8])) {
        let required = self.signing_required(link);
        let signing = self.signing.as_mut().filter(|_| required);
        let [gcs, api] = &mut self.links;
        let l = match link {
            Link::Gcs => gcs,
            Link::Api => api,
        };
        send_frames(&l.replies, link, signing, sink);
        l.replies.clear();
    }

    pub(crate) fn snapshot(&self, now: Instant, vehicle: &impl Vehicle) -> Snapshot {
        let rx_errors =
            self.links.iter().map(|l| l.reader.stats().crc_errors).fold(0u32, |a, b| a.saturating_add(b));
        Snapshot {
            now_us: now.as_micros(),
            status: vehicle.status(),
            telem: vehicle.telemetry(),
            mission_count: vehicle.mission_count(),
            cfg: self.cfg,
            rx_errors,
        }
    }

    /// Queue on `link`.
    pub(crate) fn queue(&mut self, link: Link, msg: &MavMessage) {
        self.link_mut(link).push(msg);
    }

    /// Queue on every link.
    pub(crate) fn queue_all(&mut self, msg: &MavMessage) {
        for l in &mut self.links {
            l.push(msg);
        }
    }

    /// Queue a STATUSTEXT on every link (the operator on the GCS sees why the API was refused).
    pub(crate) fn queue_text_all(&mut self, text: &StatusText) {
        self.queue_all(&streams::status_text(text));
    }

    /// Messages addressed to us: our system (or broadcast) and our component (or broadcast).
    // Not inlined: sixteen handlers ask (0.4 KB of the M4 image inlined, issue 10).
    #[inline(never)]
    pub(crate) fn for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.cfg.system_id)
            && (target_component == 0 || target_component == COMP_ID)
    }

    pub(crate) fn count_ignored(&mut self, link: Link) {
        bump(&mut self.link_mut(link).stats.ignored);
    }

    fn check_status(&mut self, now: Instant, status: VehicleStatus, force: bool) {
        let prev = self.sent_status;
        if !force && prev == Some(status) {
            return;
        }
        self.sent_status = Some(status);
        let heartbeat = streams::heartbeat(&status);
        let landed_changed = prev.is_none_or(|p| p.landed != status.landed);
        let ess = streams::extended_sys_state(status.landed);
        for l in &mut self.links {
            l.push_stream_now(HEARTBEAT_SLOT, now, Emit::Msg(&heartbeat));
            if landed_changed {
                l.push_stream_now(EXTENDED_SYS_STATE_SLOT, now, Emit::Msg(&ess));
            }
        }
    }

    fn on_event(&mut self, event: Event, now: Instant, status: VehicleStatus) {
        match event {
            Event::StatusText(text) => self.queue_text_all(&text),
            Event::MissionItemReached(seq) => {
                self.queue_all(&MavMessage::MISSION_ITEM_REACHED(mav::MISSION_ITEM_REACHED_DATA { seq }))
            }
            Event::StateChanged => self.check_status(now, status, true),
            Event::CommandDone { command, result } => {
                let ack = wire::command_ack(command, result.mav_result(), 0, 0);
                for l in &mut self.links {
                    l.push_raw(wire::COMMAND_ACK_ID, wire::COMMAND_ACK_EXTRA_CRC, &ack);
                }
            }
        }
    }

    fn on_frame(&mut self, link: Link, frame: &Frame, now: Instant, vehicle: &mut impl Vehicle) {
        let src = Peer { system_id: frame.system_id(), component_id: frame.component_id() };
        if src.system_id == self.cfg.system_id {
            // Our own frames echoed back (e.g. a broadcast loop), or a clash of system ids.
            self.count_ignored(link);
            return;
        }
        self.link_mut(link).reply_src = Some(src);
        match frame.msg_id {
            SETUP_SIGNING_ID => self.on_setup_signing(link, frame, vehicle),
            wire::PARAM_SET_ID => {
                // Raw: the dialect refuses an unknown param_type, which must still get an answer.
                let m = wire::param_set(frame);
                if self.for_us(m.target_system, m.target_component) {
                    self.on_param_set(link, src, &m, vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            wire::COMMAND_LONG_ID | wire::COMMAND_INT_ID => {
                let raw = if frame.msg_id == wire::COMMAND_LONG_ID {
                    wire::command_long(frame)
                } else {
                    wire::command_int(frame)
                };
                if self.for_us(raw.target_system, raw.target_component) {
                    self.on_command(link, src, &raw.cmd, now, vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            wire::HEARTBEAT_ID => match wire::heartbeat_type(frame.payload()) {
                Some(mavtype) => {
                    self.link_mut(link).peer = Some((src, now));
                    if mavtype == wire::MAV_TYPE_GCS {
                        self.gcs_heartbeat = Some(now);
                    }
                }
                None => bump(&mut self.link_mut(link).stats.parse_errors),
            },
            wire::MISSION_ITEM_ID => match wire::mission_item_legacy(frame.payload()) {
                Some((target_system, target_component)) => {
                    self.on_mission_item_legacy(link, src, target_system, target_component)
                }
                None => bump(&mut self.link_mut(link).stats.parse_errors),
            },
            wire::MISSION_ITEM_INT_ID => {
                let item = wire::mission_item_int(frame);
                if self.for_us(item.target_system, item.target_component) {
                    self.on_mission_item(link, src, &item, now, vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            services::FTP_ID => self.on_ftp(link, src, frame.payload()),
            services::TIMESYNC_ID => self.on_timesync(link, src, frame.payload(), now),
            _ => match wire::decode_handled(frame) {
                Some(Ok(msg)) => self.on_message(link, src, &msg, wire::mission_type(frame), now, vehicle),
                Some(Err(_)) => bump(&mut self.link_mut(link).stats.parse_errors),
                None => bump(&mut self.link_mut(link).stats.unhandled),
            },
        }
    }

    fn on_message(
        &mut self,
        link: Link,
        src: Peer,
        msg: &MavMessage,
        mission_type: u8,
        now: Instant,
        vehicle: &mut impl Vehicle,
    ) {
        match msg {
            MavMessage::PING(p) => {
                // A request targets 0/0; a PING with a target is a reply to someone's request.
                if p.target_system == 0 && p.target_component == 0 {
                    self.queue(
                        link,
                        &MavMessage::PING(mav::PING_DATA {
                            time_usec: p.time_usec,
                            seq: p.seq,
                            target_system: src.system_id,
                            target_component: src.component_id,
                        }),
                    );
                }
            }
            MavMessage::PARAM_REQUEST_LIST(m) => {
                if self.for_us(m.target_system, m.target_component) {
                    self.on_param_request_list(link, now);
                } else {
                    self.count_ignored(link);
                }
            }
            MavMessage::PARAM_REQUEST_READ(m) => {
                if self.for_us(m.target_system, m.target_component) {
                    self.on_param_request_read(link, src, m, vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            MavMessage::MISSION_COUNT(m) => self.on_mission_count(link, src, m, mission_type, now, vehicle),
            MavMessage::MISSION_REQUEST_LIST(m) => {
                self.on_mission_request_list(link, src, m, mission_type, vehicle)
            }
            MavMessage::MISSION_REQUEST_INT(m) => {
                self.on_mission_request_int(link, src, m, mission_type, vehicle)
            }
            MavMessage::MISSION_REQUEST(m) => self.on_mission_request_legacy(link, src, m, mission_type),
            MavMessage::MISSION_ACK(m) => self.on_mission_ack(link, src, m),
            MavMessage::MISSION_CLEAR_ALL(m) => {
                self.on_mission_clear_all(link, src, m, mission_type, vehicle)
            }
            MavMessage::MISSION_SET_CURRENT(m) => self.on_mission_set_current(link, m, now, vehicle),
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => {
                if self.for_us(m.target_system, m.target_component) {
                    self.on_setpoint(link, offboard::local_ned(m, now), vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) => {
                if self.for_us(m.target_system, m.target_component) {
                    let sp = offboard::global_int(m, vehicle.telemetry().home, now);
                    self.on_setpoint(link, sp, vehicle);
                } else {
                    self.count_ignored(link);
                }
            }
            _ => bump(&mut self.link_mut(link).stats.unhandled),
        }
    }

    fn on_setpoint(&mut self, link: Link, sp: Option<OffboardSetpoint>, vehicle: &mut impl Vehicle) {
        match sp {
            Some(sp) => vehicle.offboard_setpoint(&sp),
            None => bump(&mut self.link_mut(link).stats.rejected),
        }
    }
}
