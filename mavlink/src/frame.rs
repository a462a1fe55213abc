//! MAVLink framing: a resynchronising byte-stream reader and a MAVLink 2 encoder.
//!
//! The `mavlink` crate's own frame decoder is private and rejects bad candidates silently, so
//! the reader here does the frame-boundary work itself (using the crate's CRC and its dialect
//! tables) and counts every kind of rejection. In: v1 (0xFE) and v2 (0xFD) frames; a signed
//! frame keeps its trailer, which the endpoint verifies when signing is on
//! ([`crate::signing`]). Out: unsigned v2 (the endpoint signs them when signing is on).

use mavlink::dialects::common::MavMessage;
use mavlink::error::ParserError;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// Largest MAVLink payload.
pub const MAX_PAYLOAD_LEN: usize = 255;
/// Marker of a MAVLink 1 frame.
pub const STX_V1: u8 = 0xFE;
/// Marker of a MAVLink 2 frame.
pub const STX_V2: u8 = 0xFD;
/// v1 header including the marker: STX, len, seq, sysid, compid, msgid.
const V1_HEADER_LEN: usize = 6;
/// v2 header including the marker: STX, len, incompat, compat, seq, sysid, compid, msgid (3 bytes).
pub const V2_HEADER_LEN: usize = 10;
/// Checksum length.
pub const CRC_LEN: usize = 2;
/// Signature trailer of a signed v2 frame (link id, 48-bit timestamp, 48-bit signature).
const SIGNATURE_LEN: usize = 13;
/// Incompatibility flag of a signed v2 frame; the only one accepted (32-bit sysids are refused,
/// because every reply would then need a target we cannot address with 8 bits).
const IFLAG_SIGNED: u8 = 0x01;

/// Largest frame the reader must hold: a signed v2 frame with a full payload (280 bytes).
/// The reader's buffer is exactly this, so any frame fits and nothing else is buffered.
pub const MAX_RX_FRAME_LEN: usize = V2_HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN + SIGNATURE_LEN;
/// Largest frame the encoder writes: an unsigned v2 frame with a full payload (267 bytes).
pub const MAX_TX_FRAME_LEN: usize = V2_HEADER_LEN + MAX_PAYLOAD_LEN + CRC_LEN;

/// What a signature covers: header, payload, CRC, and the trailer if signed.
pub type SignedParts<'a> =
    (&'a [u8; V2_HEADER_LEN], &'a [u8], [u8; CRC_LEN], Option<&'a [u8; SIGNATURE_LEN]>);

/// The MAVLink checksum of `data` (a frame from its length byte to the end of the payload)
/// followed by the message's CRC_EXTRA: the same value as `mavlink::calculate_crc`
/// (CRC-16/MCRF4XX: X.25's polynomial 0x1021, reflected), in a register loop (the crate's
/// runs through its generic digest: a busy tick checks and signs ~1.5 KB). Without a table:
/// MAVLink's own `crc_accumulate`, a few shifts a byte, instead of a 512-byte table lookup
/// (issue 10: the table was 0.5 KB of the M4 image, for ~3 instructions a byte).
pub fn crc(data: &[u8], extra_crc: u8) -> u16 {
    let step = |c: u16, b: u8| {
        let t = b ^ c as u8;
        let t = u16::from(t ^ (t << 4));
        (c >> 8) ^ (t << 8) ^ (t << 3) ^ (t >> 4)
    };
    step(data.iter().fold(0xFFFF, |c, &b| step(c, b)), extra_crc)
}

/// One CRC-checked frame, copied out of the reader (owned, so handlers can borrow freely).
#[derive(Clone, Debug)]
pub struct Frame {
    /// Wire version the frame arrived in.
    pub version: MavlinkVersion,
    /// Sender system/component id and sequence number.
    pub header: MavHeader,
    /// Message id.
    pub msg_id: u32,
    /// True if the frame carried a signature (checked by the endpoint when signing is on).
    pub signed: bool,
    payload: [u8; MAX_PAYLOAD_LEN],
    payload_len: u8,
    /// The v2 header as received (zeros for v1): the signature covers it.
    header_raw: [u8; V2_HEADER_LEN],
    crc: [u8; CRC_LEN],
    trailer: Option<[u8; SIGNATURE_LEN]>,
}

impl Frame {
    /// An empty frame (a v1 frame of id 0, no payload), for [`FrameReader::next_frame_into`]
    /// to fill.
    pub const fn empty() -> Self {
        Self {
            version: MavlinkVersion::V1,
            header: MavHeader { system_id: 0, component_id: 0, sequence: 0 },
            msg_id: 0,
            signed: false,
            payload: [0; MAX_PAYLOAD_LEN],
            payload_len: 0,
            header_raw: [0; V2_HEADER_LEN],
            crc: [0; CRC_LEN],
            trailer: None,
        }
    }

    /// The payload as received (v2 payloads may be truncated of trailing zeros).
    pub fn payload(&self) -> &[u8] {
        &self.payload[..usize::from(self.payload_len)]
    }

    /// The payload zero-extended to `N` bytes (undoes v2 truncation; longer payloads are cut).
    pub fn payload_padded<const N: usize>(&self) -> [u8; N] {
        let mut out = [0u8; N];
        let p = self.payload();
        let n = p.len().min(N);
        out[..n].copy_from_slice(&p[..n]);
        out
    }

    /// What a signature covers: the v2 header, the payload, the CRC, and the trailer
    /// (`None` for an unsigned or v1 frame).
    pub fn signed_parts(&self) -> SignedParts<'_> {
        (&self.header_raw, self.payload(), self.crc, self.trailer.as_ref())
    }

    /// Sender system id (always 8-bit: frames with 32-bit sysids are refused by the reader).
    pub fn system_id(&self) -> u8 {
        u8::try_from(self.header.system_id).unwrap_or(0)
    }

    /// Sender component id.
    pub fn component_id(&self) -> u8 {
        self.header.component_id
    }

    /// Decode the payload into a typed message of the common dialect.
    ///
    /// Fails (without panicking) on field values the dialect cannot represent, e.g. an
    /// enumeration value it does not know.
    pub fn decode(&self) -> Result<MavMessage, ParserError> {
        MavMessage::parse(self.version, self.msg_id, self.payload())
    }
}

/// Counters of a [`FrameReader`]; all saturate instead of wrapping.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReaderStats {
    /// Bytes fed in.
    pub bytes: u32,
    /// Frames that passed the CRC.
    pub frames: u32,
    /// Complete candidates of a known message id whose CRC did not match.
    pub crc_errors: u32,
    /// Complete candidates whose message id the dialect does not know (the CRC cannot be
    /// checked without the id's CRC_EXTRA, so these are treated as noise).
    pub unknown_ids: u32,
    /// v2 candidates with unsupported incompatibility flags.
    pub bad_flags: u32,
    /// Bytes discarded while resynchronising (noise, and the first byte of each rejected
    /// candidate).
    pub dropped_bytes: u32,
}

impl ReaderStats {
    /// All counters at zero (for `const` constructors, where `Default` cannot be called).
    pub const ZERO: ReaderStats =
        ReaderStats { bytes: 0, frames: 0, crc_errors: 0, unknown_ids: 0, bad_flags: 0, dropped_bytes: 0 };
}

fn bump(counter: &mut u32, by: usize) {
    *counter = counter.saturating_add(u32::try_from(by).unwrap_or(u32::MAX));
}

/// CRC_EXTRA of a message id of the common dialect, or `None` if the dialect does not know it
/// (a sorted table, [`crate::dialect`]).
pub(crate) use crate::dialect::extra_crc;

/// A byte-stream reader that yields CRC-checked frames from arbitrary chunks.
///
/// Chunks may split frames anywhere or hold several frames (a UDP datagram). Bytes before a
/// start marker are dropped; a candidate that fails (bad flags, unknown id, bad CRC) is
/// dropped one byte at a time, so a valid frame that starts inside it is still found.
pub struct FrameReader {
    buf: [u8; MAX_RX_FRAME_LEN],
    start: usize,
    end: usize,
    stats: ReaderStats,
}

impl Default for FrameReader {
    fn default() -> Self {
        Self::new()
    }
}

/// What the bytes at an STX position are.
enum Candidate {
    /// A complete, CRC-valid frame of this length.
    Valid { len: usize, header_len: usize },
    /// Too few bytes yet.
    Incomplete,
    /// Unsupported incompatibility flags.
    BadFlags,
    /// A message id the dialect does not know.
    UnknownId,
    /// CRC mismatch.
    BadCrc,
}

/// Most later start markers [`FrameReader`] tries when salvaging (bounds the work per chunk on
/// adversarial input: each try is one CRC over at most one frame).
const SALVAGE_MAX_TRIES: usize = 32;

impl FrameReader {
    /// An empty reader.
    pub const fn new() -> Self {
        Self { buf: [0; MAX_RX_FRAME_LEN], start: 0, end: 0, stats: ReaderStats::ZERO }
    }

    /// The counters so far.
    pub fn stats(&self) -> ReaderStats {
        self.stats
    }

    /// The next frame, taking bytes from the front of `input` as needed.
    ///
    /// Returns `None` once `input` is used up and no complete frame is buffered; a partial
    /// frame stays buffered for the next call. When `input` runs out while the candidate at
    /// the head is incomplete, a complete CRC-valid frame further on is taken and the
    /// candidate dropped as noise: on a datagram link (where frames never span datagrams)
    /// this keeps the valid frame that follows garbage; on a byte stream it could only cost a
    /// real frame whose payload happens to contain a whole CRC-valid frame.
    pub fn next_frame(&mut self, input: &mut &[u8]) -> Option<Frame> {
        let mut frame = Frame::empty();
        self.next_frame_into(input, &mut frame).then_some(frame)
    }

    /// [`next_frame`](Self::next_frame) into `frame`: true if a frame was read (`frame` is
    /// then that frame; otherwise it is unchanged). The endpoint reads every frame of a chunk
    /// into one `Frame`: returning ~300 bytes by value, and zeroing a whole payload for each,
    /// cost a third of the receive (issue 10).
    pub fn next_frame_into(&mut self, input: &mut &[u8], frame: &mut Frame) -> bool {
        loop {
            if self.parse(frame) {
                return true;
            }
            if input.is_empty() {
                return self.salvage(frame);
            }
            self.compact();
            // parse() left less than one maximal frame buffered, so there is room.
            let n = (self.buf.len() - self.end).min(input.len());
            self.buf[self.end..self.end + n].copy_from_slice(&input[..n]);
            self.end += n;
            *input = &input[n..];
            bump(&mut self.stats.bytes, n);
        }
    }

    /// Drop whatever is buffered (counted as dropped bytes): the end of a datagram, after which
    /// a partial frame can never complete (issue 11: a lone `0xFD`, or a frame flagged signed
    /// without its trailer, took the first bytes of the next datagram, from anyone).
    pub fn discard(&mut self) {
        bump(&mut self.stats.dropped_bytes, self.end - self.start);
        self.start = 0;
        self.end = 0;
    }

    fn compact(&mut self) {
        if self.start > 0 {
            // Not `copy_within`: that is the image's only memmove, 1.5 KB of compiler_builtins
            // for at most one partial frame here (issue 10). When the bytes kept do not overlap
            // their new place (the usual case: less is kept than was consumed), one memcpy;
            // otherwise a forward byte loop (the destination is below the source, so no byte
            // is overwritten before it is read), its index through `black_box` so that LLVM
            // does not turn it back into a memmove call.
            let n = self.end - self.start;
            if n <= self.start {
                let (dst, src) = self.buf.split_at_mut(self.start);
                dst[..n].copy_from_slice(&src[..n]);
            } else {
                for i in 0..n {
                    let i = core::hint::black_box(i);
                    self.buf[i] = self.buf[self.start + i];
                }
            }
            self.end -= self.start;
            self.start = 0;
        }
    }

    /// Classify the bytes at `pos` (an STX) without consuming anything.
    fn candidate_at(&self, pos: usize) -> Candidate {
        let c = self.buf.get(pos..self.end).unwrap_or_default();
        if c.len() < 3 {
            return Candidate::Incomplete;
        }
        let v2 = c[0] == STX_V2;
        let payload_len = usize::from(c[1]);
        let (header_len, signature_len) = if v2 {
            let flags = c[2];
            if flags & !IFLAG_SIGNED != 0 {
                return Candidate::BadFlags;
            }
            (V2_HEADER_LEN, if flags & IFLAG_SIGNED != 0 { SIGNATURE_LEN } else { 0 })
        } else {
            (V1_HEADER_LEN, 0)
        };
        let len = header_len + payload_len + CRC_LEN + signature_len;
        let Some(c) = c.get(..len) else { return Candidate::Incomplete };
        let Some(extra) = extra_crc(msg_id_of(c, v2)) else { return Candidate::UnknownId };
        let crc_at = header_len + payload_len;
        let (Some(body), Some(&[lo, hi])) = (c.get(1..crc_at), c.get(crc_at..crc_at + CRC_LEN)) else {
            return Candidate::Incomplete;
        };
        if crc(body, extra) != u16::from_le_bytes([lo, hi]) {
            return Candidate::BadCrc;
        }
        Candidate::Valid { len, header_len }
    }

    /// Drop bytes before the next start marker; false if there is none.
    fn seek_marker(&mut self) -> bool {
        let avail = self.buf.get(self.start..self.end).unwrap_or_default();
        match avail.iter().position(|&b| b == STX_V1 || b == STX_V2) {
            None => {
                bump(&mut self.stats.dropped_bytes, avail.len());
                self.start = 0;
                self.end = 0;
                false
            }
            Some(skip) => {
                bump(&mut self.stats.dropped_bytes, skip);
                self.start += skip;
                true
            }
        }
    }

    fn parse(&mut self, frame: &mut Frame) -> bool {
        while self.seek_marker() {
            let counter = match self.candidate_at(self.start) {
                Candidate::Valid { len, header_len } => {
                    self.take(len, header_len, frame);
                    return true;
                }
                Candidate::Incomplete => return false,
                Candidate::BadFlags => &mut self.stats.bad_flags,
                Candidate::UnknownId => &mut self.stats.unknown_ids,
                Candidate::BadCrc => &mut self.stats.crc_errors,
            };
            bump(counter, 1);
            // Retry from the next byte: a valid frame may start inside this candidate.
            self.start += 1;
            bump(&mut self.stats.dropped_bytes, 1);
        }
        false
    }

    /// The head candidate is incomplete and no more bytes are at hand: look for a complete
    /// valid frame after it.
    fn salvage(&mut self, frame: &mut Frame) -> bool {
        let markers = (self.start + 1..self.end)
            .filter(|&p| self.buf.get(p).is_some_and(|&b| b == STX_V1 || b == STX_V2));
        let Some(found) = markers
            .take(SALVAGE_MAX_TRIES)
            .find(|&p| matches!(self.candidate_at(p), Candidate::Valid { .. }))
        else {
            return false;
        };
        bump(&mut self.stats.dropped_bytes, found - self.start);
        self.start = found;
        self.parse(frame)
    }

    /// Copy the valid frame of `len` bytes at the head into `frame` and consume it. Only the
    /// payload's own bytes are written: [`Frame::payload`] never shows the rest.
    /// Every read goes through `get` ([`Self::candidate_at`] has measured the frame, so none
    /// fails): no panic branches on the per-frame path (flash).
    fn take(&mut self, len: usize, header_len: usize, frame: &mut Frame) {
        let c = self.buf.get(self.start..self.start + len).unwrap_or_default();
        // The header, zero-padded (a v1 frame may be shorter than a v2 header).
        let mut h = [0u8; V2_HEADER_LEN];
        for (d, s) in h.iter_mut().zip(c) {
            *d = *s;
        }
        let v2 = h[0] == STX_V2;
        let payload_len = usize::from(h[1]);
        let (sequence, system_id, component_id) = if v2 { (h[4], h[5], h[6]) } else { (h[2], h[3], h[4]) };
        if let Some(p) = c.get(header_len..header_len + payload_len) {
            frame.payload[..payload_len].copy_from_slice(p);
        }
        frame.payload_len = h[1];
        let crc_at = header_len + payload_len;
        let signed = v2 && h[2] & IFLAG_SIGNED != 0;
        frame.header_raw = if v2 { h } else { [0; V2_HEADER_LEN] };
        frame.trailer = if signed {
            c.get(crc_at + CRC_LEN..).and_then(|t| t.first_chunk::<SIGNATURE_LEN>()).copied()
        } else {
            None
        };
        frame.crc = match c.get(crc_at..crc_at + CRC_LEN) {
            Some(&[lo, hi]) => [lo, hi],
            _ => [0; CRC_LEN],
        };
        frame.version = if v2 { MavlinkVersion::V2 } else { MavlinkVersion::V1 };
        frame.header = MavHeader { system_id: u32::from(system_id), component_id, sequence };
        frame.msg_id = msg_id_of(c, v2);
        frame.signed = signed;
        self.start += len;
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
        bump(&mut self.stats.frames, 1);
    }
}

/// Why [`FrameWriter::encode_onto`] queued nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unsent {
    /// A payload over 255 bytes once truncated, or an id over 24 bits: no frame, no sequence
    /// number used.
    Invalid,
    /// The queue has no room for the frame; its sequence number is used all the same, as for
    /// a frame lost on the wire.
    Full,
}

/// A MAVLink 2 encoder for one sender on one link: fixed sysid/compid, its own sequence counter.
#[derive(Debug, Clone)]
pub struct FrameWriter {
    system_id: u8,
    component_id: u8,
    sequence: u8,
}

impl FrameWriter {
    /// An encoder sending as `system_id`/`component_id`, starting at sequence 0.
    pub const fn new(system_id: u8, component_id: u8) -> Self {
        Self { system_id, component_id, sequence: 0 }
    }

    /// The sequence number the next frame will carry.
    pub fn sequence(&self) -> u8 {
        self.sequence
    }

    /// Encode `msg` as a v2 frame into `out`; returns the frame length, or `None` (and no
    /// sequence number used) if `out` is shorter than the frame.
    pub fn encode(&mut self, msg: &MavMessage, out: &mut [u8]) -> Option<usize> {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        // `ser` panics only on a buffer shorter than the message; no message exceeds 255 bytes.
        let len = msg.ser(MavlinkVersion::V2, &mut payload);
        let id = msg.message_id();
        self.encode_raw(id, MavMessage::extra_crc(id), &payload[..len], out)
    }

    /// Use a sequence number without sending a frame (one the queue had no room for).
    pub fn skip(&mut self) {
        self.sequence = self.sequence.wrapping_add(1);
    }

    /// The v2 header of the next frame, for a payload of `len` ≤ 255 bytes (truncated) and an
    /// id of 24 bits (both checked by the callers).
    fn header(&self, msg_id: u32, len: usize) -> [u8; V2_HEADER_LEN] {
        let id = msg_id.to_le_bytes();
        [STX_V2, len as u8, 0, 0, self.sequence, self.system_id, self.component_id, id[0], id[1], id[2]]
    }

    /// Append the v2 frame of a raw payload to `queue`, as [`encode_raw`](Self::encode_raw)
    /// writes it (in place: no frame buffer to zero and copy over); its length.
    pub fn encode_onto<const C: usize>(
        &mut self,
        msg_id: u32,
        extra_crc: u8,
        payload: &[u8],
        queue: &mut heapless::Vec<u8, C>,
    ) -> Result<usize, Unsent> {
        let len = truncated_len(payload);
        if len > MAX_PAYLOAD_LEN || msg_id > 0x00FF_FFFF {
            return Err(Unsent::Invalid);
        }
        let at = queue.len();
        let total = V2_HEADER_LEN + len + CRC_LEN;
        let header = self.header(msg_id, len);
        self.sequence = self.sequence.wrapping_add(1);
        if queue.capacity() - at < total {
            return Err(Unsent::Full);
        }
        // Room checked above: the three pushes fit.
        let _ = queue.extend_from_slice(&header);
        let _ = queue.extend_from_slice(&payload[..len]);
        let crc = crc(&queue[at + 1..], extra_crc);
        let _ = queue.extend_from_slice(&crc.to_le_bytes());
        Ok(total)
    }

    /// Encode a raw payload (trailing zeros are truncated, as MAVLink 2 requires); for messages
    /// whose fields the typed dialect cannot express (e.g. a COMMAND_ACK for a command id it
    /// does not know).
    pub fn encode_raw(
        &mut self,
        msg_id: u32,
        extra_crc: u8,
        payload: &[u8],
        out: &mut [u8],
    ) -> Option<usize> {
        let len = truncated_len(payload);
        if len > MAX_PAYLOAD_LEN || msg_id > 0x00FF_FFFF {
            return None;
        }
        let total = V2_HEADER_LEN + len + CRC_LEN;
        let out = out.get_mut(..total)?;
        out[..V2_HEADER_LEN].copy_from_slice(&self.header(msg_id, len));
        out[V2_HEADER_LEN..V2_HEADER_LEN + len].copy_from_slice(&payload[..len]);
        let crc = crc(&out[1..V2_HEADER_LEN + len], extra_crc);
        out[V2_HEADER_LEN + len..].copy_from_slice(&crc.to_le_bytes());
        self.sequence = self.sequence.wrapping_add(1);
        Some(total)
    }
}

/// The message id in the header of frame `c` (its version `v2`); 0 if `c` is shorter than the
/// header (never, for a frame [`FrameReader`] has measured). Indexing through `get`, as the rest
/// of the reader's header reads, keeps panic branches out of the per-frame path (flash).
fn msg_id_of(c: &[u8], v2: bool) -> u32 {
    if v2 {
        c.get(7..10).map_or(0, |b| u32::from(b[0]) | u32::from(b[1]) << 8 | u32::from(b[2]) << 16)
    } else {
        c.get(5).map_or(0, |&b| u32::from(b))
    }
}

/// Length of `payload` with its trailing zeros truncated (MAVLink 2 keeps at least one byte).
fn truncated_len(payload: &[u8]) -> usize {
    let mut len = payload.len();
    while len > 1 && payload.get(len - 1) == Some(&0) {
        len -= 1;
    }
    len
}

/// Length of the v2 frame starting at `bytes[0]` (as written by [`FrameWriter`]), if complete.
/// Sign the unsigned v2 frame `frame` into `out`: the signed flag set, the CRC recomputed over
/// it, the trailer appended. Returns the signed length, or `None` for anything else.
pub(crate) fn sign_frame(
    frame: &[u8],
    signing: &mut crate::signing::Signing,
    link_id: u8,
    out: &mut [u8; MAX_RX_FRAME_LEN],
) -> Option<usize> {
    let n = v2_frame_len(frame)?;
    if frame.first() != Some(&STX_V2) || frame.get(2).is_some_and(|f| *f != 0) {
        return None;
    }
    let body = n - CRC_LEN;
    out.get_mut(..body)?.copy_from_slice(frame.get(..body)?);
    out[2] = IFLAG_SIGNED;
    let msg_id = u32::from_le_bytes([out[7], out[8], out[9], 0]);
    let crc = crc(out.get(1..body)?, extra_crc(msg_id)?).to_le_bytes();
    out.get_mut(body..n)?.copy_from_slice(&crc);
    let trailer = signing.sign(out.get(..V2_HEADER_LEN)?, out.get(V2_HEADER_LEN..body)?, crc, link_id);
    out.get_mut(n..n + SIGNATURE_LEN)?.copy_from_slice(&trailer);
    Some(n + SIGNATURE_LEN)
}

pub(crate) fn v2_frame_len(bytes: &[u8]) -> Option<usize> {
    let len = V2_HEADER_LEN + usize::from(*bytes.get(1)?) + CRC_LEN;
    (bytes.len() >= len).then_some(len)
}

#[cfg(test)]
#[allow(deprecated)] // PING: a small message id that v1 can carry
mod tests {
    extern crate std;
    use super::*;
    use mavlink::calculate_crc;
    use mavlink::dialects::common::{
        HEARTBEAT_DATA, MavAutopilot, MavModeFlag, MavState, MavType, PING_DATA,
    };
    use std::vec::Vec;

    #[test]
    fn crc_is_the_crates_checksum() {
        // Every length to 300 over a byte pattern that visits all 256 values, every CRC_EXTRA.
        let data: Vec<u8> = (0..300u32).map(|i| (i.wrapping_mul(151) ^ (i >> 3)) as u8).collect();
        for n in 0..data.len() {
            for extra in [0u8, 1, 50, 152, 255] {
                assert_eq!(crc(&data[..n], extra), calculate_crc(&data[..n], extra), "n {n} extra {extra}");
            }
        }
        for b in 0..=255u8 {
            assert_eq!(crc(&[b], b), calculate_crc(&[b], b));
        }
    }

    fn heartbeat(custom_mode: u32) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn encode(w: &mut FrameWriter, msg: &MavMessage) -> Vec<u8> {
        let mut buf = [0u8; MAX_TX_FRAME_LEN];
        let n = w.encode(msg, &mut buf).unwrap();
        buf[..n].to_vec()
    }

    fn read_all(r: &mut FrameReader, bytes: &[u8]) -> Vec<Frame> {
        let mut input = bytes;
        let mut out = Vec::new();
        while let Some(f) = r.next_frame(&mut input) {
            out.push(f);
        }
        out
    }

    #[test]
    fn encoder_writes_v2_with_header_and_counts_sequence() {
        let mut w = FrameWriter::new(7, 1);
        let a = encode(&mut w, &heartbeat(5));
        let b = encode(&mut w, &heartbeat(5));
        assert_eq!(a[0], STX_V2);
        assert_eq!((a[4], a[5], a[6]), (0, 7, 1));
        assert_eq!(b[4], 1);
        let frames = read_all(&mut FrameReader::new(), &a);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].header.system_id, 7);
        match frames[0].decode().unwrap() {
            MavMessage::HEARTBEAT(h) => assert_eq!(h.custom_mode, 5),
            m => panic!("{m:?}"),
        }
    }

    #[test]
    fn garbage_before_a_valid_frame_is_skipped_and_the_frame_kept() {
        let mut w = FrameWriter::new(9, 1);
        let frame = encode(&mut w, &heartbeat(42));
        // Noise with start markers and a truncated frame head before the real frame.
        let mut chunk = std::vec![0x00, 0xFD, 0x09, 0x00, 0x55, 0xFE, 0x03, 0xFD];
        chunk.extend_from_slice(&frame);
        let mut r = FrameReader::new();
        let frames = read_all(&mut r, &chunk);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].header.system_id, 9);
        assert_eq!(r.stats().frames, 1);
        assert!(r.stats().dropped_bytes >= 8);
    }

    #[test]
    fn a_long_partial_candidate_before_a_valid_frame_does_not_hide_it() {
        let mut w = FrameWriter::new(9, 1);
        let frame = encode(&mut w, &heartbeat(42));
        // 0xFD with length 200: a candidate that would need 212 bytes, far more than follow.
        let mut chunk = std::vec![0xFD, 200, 0x00, 0x01];
        chunk.extend_from_slice(&frame);
        let mut r = FrameReader::new();
        let frames = read_all(&mut r, &chunk);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].header.system_id, 9);
        assert_eq!(r.stats().dropped_bytes, 4);
        // And the reader is clean afterwards: the next frame alone decodes.
        assert_eq!(read_all(&mut r, &frame).len(), 1);
    }

    #[test]
    fn several_frames_in_one_chunk_and_frames_split_across_chunks() {
        let mut w = FrameWriter::new(3, 1);
        let mut stream = Vec::new();
        for i in 0..5 {
            stream.extend(encode(&mut w, &heartbeat(i)));
        }
        assert_eq!(read_all(&mut FrameReader::new(), &stream).len(), 5);
        for chunk in [1, 2, 7, 13, 64] {
            let mut r = FrameReader::new();
            let n: usize = stream.chunks(chunk).map(|c| read_all(&mut r, c).len()).sum();
            assert_eq!(n, 5, "chunk size {chunk}");
        }
    }

    #[test]
    fn bad_crc_is_counted_and_the_next_frame_still_decodes() {
        let mut w = FrameWriter::new(3, 1);
        let mut bad = encode(&mut w, &heartbeat(1));
        let last = bad.len() - 1;
        bad[last] ^= 0xFF;
        let good = encode(&mut w, &heartbeat(2));
        bad.extend_from_slice(&good);
        let mut r = FrameReader::new();
        let frames = read_all(&mut r, &bad);
        assert_eq!(frames.len(), 1);
        assert_eq!(r.stats().crc_errors, 1);
    }

    #[test]
    fn v1_frames_are_accepted() {
        let msg =
            MavMessage::PING(PING_DATA { time_usec: 77, seq: 3, target_system: 0, target_component: 0 });
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let len = msg.ser(MavlinkVersion::V1, &mut payload);
        let mut f = std::vec![STX_V1, len as u8, 11, 200, 5, 4];
        f.extend_from_slice(&payload[..len]);
        let crc = calculate_crc(&f[1..], MavMessage::extra_crc(4));
        f.extend_from_slice(&crc.to_le_bytes());
        let frames = read_all(&mut FrameReader::new(), &f);
        assert_eq!(frames.len(), 1);
        assert_eq!(frames[0].version, MavlinkVersion::V1);
        assert_eq!(frames[0].header.sequence, 11);
        assert!(matches!(frames[0].decode(), Ok(MavMessage::PING(p)) if p.time_usec == 77));
    }

    #[test]
    fn signed_frames_are_accepted_and_32bit_sysid_frames_refused() {
        let mut w = FrameWriter::new(3, 1);
        let mut f = encode(&mut w, &heartbeat(1));
        f[2] = IFLAG_SIGNED;
        let n = f.len();
        let crc = calculate_crc(&f[1..n - 2], MavMessage::extra_crc(0));
        f[n - 2..].copy_from_slice(&crc.to_le_bytes());
        f.extend_from_slice(&[0u8; SIGNATURE_LEN]);
        let frames = read_all(&mut FrameReader::new(), &f);
        assert_eq!(frames.len(), 1);
        assert!(frames[0].signed);

        let mut g = encode(&mut w, &heartbeat(1));
        g[2] = 0x02;
        let mut r = FrameReader::new();
        assert!(read_all(&mut r, &g).is_empty());
        assert_eq!(r.stats().bad_flags, 1);
    }

    #[test]
    fn raw_encoding_truncates_trailing_zeros_but_keeps_one_byte() {
        let mut w = FrameWriter::new(1, 1);
        let mut out = [0u8; MAX_TX_FRAME_LEN];
        let n = w.encode_raw(0, 50, &[0, 0, 0], &mut out).unwrap();
        assert_eq!(out[1], 1);
        assert_eq!(n, V2_HEADER_LEN + 1 + CRC_LEN);
        assert_eq!(v2_frame_len(&out[..n]), Some(n));
        assert!(w.encode_raw(0, 50, &[1; 10], &mut out[..12]).is_none());
        assert_eq!(w.sequence(), 1, "a frame that did not fit used no sequence number");
    }
}
