//! The cases shared by the criterion benchmarks (`benches/mavlink.rs`) and the callgrind
//! instruction counts (`benches/icount.rs`) of the MAVLink endpoint: the same inputs, so the two
//! tables describe the same work. [`TelemetrySet`] and [`telemetry_bytes`] encode and decode the
//! autopilot's default telemetry.
#![allow(dead_code)] // Each bench target uses a subset.

use plumb_firmware::Params;
use plumb_firmware::math::GRAVITY_M_S2;
use plumb_firmware::tick::Stack;
use plumb_firmware::timing::{LOOP_RATE_HZ, PERIOD_US};
use plumb_hal::{Instant, NavSample, PayloadSample, Readings};
use plumb_mavlink::Autopilot;
use plumb_mavlink::frame::{FrameReader, ReaderStats, STX_V1, STX_V2};
use plumb_mavlink::{Home, LINK_COUNT, STREAMS};

#[path = "../../../bench/canned.rs"]
pub mod canned;

/// Home of the MAVLink cases (PX4 SITL's default, Zürich).
const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };

/// Simulated time the autopilot of the MAVLink cases runs before the first set \[s\]: 100 Hz
/// periods of step then transmit, as `plumb-sitl` serves (the start-up messages are sent then).
pub const TELEMETRY_WARMUP_S: u64 = 3;

/// The longest default stream interval \[µs\] (HOME_POSITION's 2 s): a transmit this long after
/// the previous one finds every default stream due.
pub fn longest_stream_interval_us() -> u64 {
    STREAMS.iter().map(|s| u64::from(s.interval_us)).max().unwrap_or(0)
}

/// The payload sample of the MAVLink cases: the canned flight's 10 kg payload, swinging a little.
fn payload(now: Instant) -> PayloadSample {
    PayloadSample { t_valid: now, swing_alpha_rad: 0.05, swing_beta_rad: 1.2, mass_kg: canned::PAYLOAD_KG }
}

/// What the board of the MAVLink cases reads: at rest, with the payload sample.
fn readings(now: Instant) -> Readings {
    Readings { payload: Some(payload(now)), ..Readings::nav(NavSample::at_rest(now, GRAVITY_M_S2)) }
}

/// An autopilot (default parameters, `Autopilot<DEFAULT_GP_BUDGET>`) disarmed on the ground at
/// home, at rest, whose next [`TelemetrySet::transmit`] sends the whole default stream set
/// ([`STREAMS`]: 13 streams, 15 messages with the three NAMED_VALUE_FLOATs) on both links.
pub struct TelemetrySet {
    ap: Box<Autopilot>,
    now: Instant,
}

impl TelemetrySet {
    /// [`TELEMETRY_WARMUP_S`] of 100 Hz periods (step with [`NavSample::at_rest`], transmit),
    /// then [`TelemetrySet::advance`].
    pub fn new() -> Self {
        let mut ap = Box::new(Autopilot::new(Params::new(), 1, HOME));
        let mut now = Instant::default();
        for k in 0..TELEMETRY_WARMUP_S * u64::from(LOOP_RATE_HZ) {
            now = Instant::from_micros(k * PERIOD_US);
            ap.begin(now);
            ap.step(&readings(now));
            ap.transmit(&mut |_, _| {});
        }
        let mut set = Self { ap, now };
        set.advance();
        set
    }

    /// One step at [`longest_stream_interval_us`] after the last transmit, with no transmit
    /// between: every stream's deadline is at most its interval after the last transmit, so the
    /// next transmit sends the whole set. (Polled every 10 ms, the streams whose period restarts
    /// on a change, HEARTBEAT and EXTENDED_SYS_STATE, need not fall due with the others.)
    pub fn advance(&mut self) {
        self.now = self.now.add_micros(longest_stream_interval_us());
        let now = self.now;
        self.ap.begin(now);
        self.ap.step(&readings(now));
    }

    /// The encode work: [`Autopilot::transmit`] at the current instant, every frame to `sink`.
    pub fn transmit(&mut self, sink: &mut impl FnMut(usize, &[u8])) {
        self.ap.transmit(sink);
    }
}

/// The bytes of one telemetry set as the links sent them (the GCS link's frames, then the API
/// link's), and what they hold.
pub struct TelemetryBytes {
    /// Every frame, in the order sent.
    pub bytes: Vec<u8>,
    /// Frames.
    pub frames: usize,
    /// Bytes per link ([`plumb_mavlink::Link::index`] order).
    pub link_bytes: [usize; LINK_COUNT],
    /// Message ids in the order sent, per link.
    pub link_ids: [Vec<u32>; LINK_COUNT],
}

/// The bytes of the first set of a [`TelemetrySet`]: the input of the decode cases.
///
/// Panics unless every default stream is on every link, so the cases measure what they claim.
pub fn telemetry_bytes() -> TelemetryBytes {
    let mut set = TelemetrySet::new();
    let mut out = TelemetryBytes {
        bytes: Vec::new(),
        frames: 0,
        link_bytes: [0; LINK_COUNT],
        link_ids: Default::default(),
    };
    set.transmit(&mut |link, frame| {
        out.bytes.extend_from_slice(frame);
        out.frames += 1;
        out.link_bytes[link] += frame.len();
        // A v2 frame: the message id is bytes 7..10.
        out.link_ids[link].push(u32::from_le_bytes([frame[7], frame[8], frame[9], 0]));
    });
    for (l, ids) in out.link_ids.iter().enumerate() {
        for s in STREAMS {
            assert!(ids.contains(&s.msg_id), "link {l}: stream {} missing from the set {ids:?}", s.msg_id);
        }
    }
    out
}

/// Garbage before the set in the resynchronisation case \[bytes\].
pub const GARBAGE_LEN: usize = 100;

/// [`GARBAGE_LEN`] bytes of noise (xorshift32, fixed seed) in which every tenth byte is a start
/// marker, alternately v2 and v1: ten false candidates for the reader to reject, each as far as
/// its header allows (flags, message id, CRC), before the first real frame.
pub fn garbage() -> Vec<u8> {
    let mut x: u32 = 0x2545_f491;
    (0..GARBAGE_LEN)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            match i % 20 {
                0 => STX_V2,
                10 => STX_V1,
                _ => x.to_le_bytes()[0],
            }
        })
        .collect()
}

/// The decode work: `reader` takes every frame of `bytes` (as one chunk) and each is decoded
/// into a typed message; returns the frames decoded without error.
pub fn decode_all(reader: &mut FrameReader, bytes: &[u8]) -> usize {
    let mut input = bytes;
    let mut decoded = 0;
    while let Some(frame) = reader.next_frame(&mut input) {
        if std::hint::black_box(frame.decode()).is_ok() {
            decoded += 1;
        }
    }
    decoded
}

/// [`decode_all`] on a fresh reader, with the reader's counters: a check of the decode cases.
pub fn decode_stats(bytes: &[u8]) -> (usize, ReaderStats) {
    let mut r = FrameReader::new();
    let n = decode_all(&mut r, bytes);
    (n, r.stats())
}
