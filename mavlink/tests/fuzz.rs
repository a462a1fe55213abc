//! In-process fuzzer of the receive path: the frame reader, the endpoint and the autopilot, as
//! the board tick drives them (`Stack::receive`, `step`, `transmit`), with a fixed seed.
//!
//! Input: random bytes; CRC-valid frames of every common message id with random payloads
//! (NaN, ±inf, extremes and small integers mixed in) and random lengths (truncations); v1
//! frames; frames flagged signed with a random (bad) signature; from several systems and on
//! both links. Invariants: no panic; no parameter outside its range or non-finite; every probe
//! command gets exactly one ACK; with signing required, nothing that is not correctly signed
//! changes any state (parameters, arming, mode) or is answered.
//!
//! `cargo test -p plumb-mavlink --test fuzz` runs 20,000 frames; `tests/run.sh` runs 10⁶
//! (`PLUMB_FUZZ_FRAMES=1000000`, release); the long run is
//! `PLUMB_FUZZ_FRAMES=100000000 cargo test --release -p plumb-mavlink --test fuzz -- --nocapture`
//! (`PLUMB_FUZZ_SEED` picks another seed).

use mavlink::dialects::common::MavMessage;
use mavlink::{Message, calculate_crc};
use plumb_firmware::params::{PARAM_TABLE, Params};
use plumb_firmware::tick::Stack;
use plumb_hal::{Instant, NavSample, Readings};
use plumb_mavlink::signing::{SecretKey, TICKS_PER_S};
use plumb_mavlink::{Autopilot, Framing, Home, Link};

const SYSID: u8 = 1;
const HOME: Home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };
const PERIOD_US: u64 = 10_000;
const PROBE_CMD: u16 = 31_000; // MAV_CMD_WAYPOINT_USER_1: UNSUPPORTED, changes nothing
const FRAMES_PER_TICK: u64 = 20;

/// xorshift64*: deterministic, no dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
}

fn known_ids() -> Vec<u32> {
    (0..=65_535u32).filter(|&id| MavMessage::default_message_from_id(id).is_some()).collect()
}

/// A random payload: random bytes with NaN/inf/extremes as f32 words, and 0/1 bytes (targets,
/// small enums), so that frames get past the handlers' first checks.
fn payload(rng: &mut Rng, len: usize) -> Vec<u8> {
    let mut p = Vec::with_capacity(len + 4);
    while p.len() < len {
        match rng.below(8) {
            0 => p.extend_from_slice(&f32::NAN.to_le_bytes()),
            1 => p.extend_from_slice(
                &[f32::INFINITY, f32::NEG_INFINITY, f32::MAX, f32::MIN][rng.below(4) as usize].to_le_bytes(),
            ),
            2 => p.push(0),
            3 => p.push(SYSID),
            4 => p.extend_from_slice(&(rng.below(1000) as f32).to_le_bytes()),
            _ => p.push(rng.byte()),
        }
    }
    p.truncate(len);
    p
}

fn frame(rng: &mut Rng, v1: bool, signed: bool, sysid: u8, msg_id: u32, payload: &[u8]) -> Vec<u8> {
    let extra = MavMessage::extra_crc(msg_id);
    let mut f = if v1 {
        vec![0xFE, payload.len() as u8, rng.byte(), sysid, rng.byte(), msg_id as u8]
    } else {
        let id = msg_id.to_le_bytes();
        vec![
            0xFD,
            payload.len() as u8,
            u8::from(signed),
            0,
            rng.byte(),
            sysid,
            rng.byte(),
            id[0],
            id[1],
            id[2],
        ]
    };
    f.extend_from_slice(payload);
    let crc = calculate_crc(&f[1..], extra);
    f.extend_from_slice(&crc.to_le_bytes());
    if signed {
        f.extend((0..13).map(|_| rng.byte()));
    }
    f
}

fn probe(rng: &mut Rng, sysid: u8) -> Vec<u8> {
    let mut p = Vec::new();
    for _ in 0..7 {
        p.extend_from_slice(&0f32.to_le_bytes());
    }
    p.extend_from_slice(&PROBE_CMD.to_le_bytes());
    p.extend_from_slice(&[SYSID, 1, 0]);
    frame(rng, false, false, sysid, 76, &p)
}

/// One fuzzed datagram.
fn fuzzed(rng: &mut Rng, ids: &[u32], signed_only_bad: bool) -> Vec<u8> {
    let sysid = [42u8, 245, 255, 7, SYSID][rng.below(5) as usize];
    let id = ids[rng.below(ids.len() as u64) as usize];
    let max = MavMessage::default_message_from_id(id).map_or(0, |_| 255);
    let len = rng.below(max + 1) as usize;
    let p = payload(rng, len);
    match rng.below(10) {
        0 => (0..rng.below(300)).map(|_| rng.byte()).collect(),
        1 if id < 256 => frame(rng, true, false, sysid, id, &p),
        2 => {
            // A truncation.
            let mut f = frame(rng, false, false, sysid, id, &p);
            f.truncate(rng.below(f.len() as u64) as usize);
            f
        }
        3 | 4 => frame(rng, false, true, sysid, id, &p),
        _ => frame(rng, false, signed_only_bad, sysid, id, &p),
    }
}

fn frames() -> u64 {
    std::env::var("PLUMB_FUZZ_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(20_000)
}

fn seed() -> u64 {
    std::env::var("PLUMB_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0x5EED_0011)
}

fn new_autopilot() -> Box<Autopilot<8>> {
    let mut ap = Box::new(Autopilot::<8>::new(Params::new(), SYSID, HOME));
    for l in Link::ALL {
        ap.set_framing(l, Framing::Datagram);
    }
    ap
}

/// ACKs of PROBE_CMD in what `transmit` sent.
fn probe_acks(ap: &mut Autopilot<8>) -> usize {
    let mut n = 0;
    ap.transmit(&mut |_, bytes| {
        // COMMAND_ACK (77): command in the first two payload bytes.
        let id = u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]);
        if id == 77 && bytes.len() > 11 && u16::from_le_bytes([bytes[10], bytes[11]]) == PROBE_CMD {
            n += 1;
        }
    });
    n
}

fn params_in_range(ap: &Autopilot<8>) {
    for (i, info) in PARAM_TABLE.iter().enumerate() {
        let id = plumb_firmware::params::ParamId::from_index(i).unwrap();
        let v = ap.core().params().get(id);
        assert!(v.is_finite() && info.min <= v && v <= info.max, "{} = {v}", info.name);
    }
}

#[test]
fn fuzzed_frames_never_panic_keep_parameters_in_range_and_get_one_ack_per_probe() {
    // Not SETUP_SIGNING (256): with signing off it is taken, and a random key would then
    // (rightly) refuse the unsigned probes.
    let ids: Vec<u32> = known_ids().into_iter().filter(|&id| id != 256).collect();
    let mut rng = Rng(seed());
    let mut ap = new_autopilot();
    let (total, mut now_us, mut probes, mut acks) = (frames(), 0u64, 0usize, 0usize);
    let mut sent = 0u64;
    while sent < total {
        now_us += PERIOD_US;
        let now = Instant::from_micros(now_us);
        ap.begin(now);
        for _ in 0..FRAMES_PER_TICK {
            let link = rng.below(2) as usize;
            let d = fuzzed(&mut rng, &ids, false);
            ap.receive(link, &d);
            sent += 1;
        }
        ap.step(&Readings::nav(NavSample::at_rest(now, 9.80665)));
        // ACKs of probes sent by the noise itself are not counted against the invariant.
        let _ = probe_acks(&mut ap);
        // A probe from the ground station in the next tick, answered in that tick's transmit.
        now_us += PERIOD_US;
        let now = Instant::from_micros(now_us);
        ap.begin(now);
        let p = probe(&mut rng, 245);
        ap.receive(0, &p);
        probes += 1;
        ap.step(&Readings::nav(NavSample::at_rest(now, 9.80665)));
        acks += probe_acks(&mut ap);
        if sent % 10_000 < FRAMES_PER_TICK {
            params_in_range(&ap);
        }
    }
    params_in_range(&ap);
    println!("fuzz (signing off): {sent} frames, {probes} probes, {acks} ACKs");
    assert_eq!(acks, probes, "exactly one ACK per probe command");
}

#[test]
fn with_signing_required_unauthenticated_frames_change_nothing_and_get_no_answer() {
    let ids = known_ids();
    let mut rng = Rng(seed() ^ 0xA5A5);
    let mut ap = new_autopilot();
    ap.set_signing(Some(SecretKey([0x33; 32])), 380_000_000 * TICKS_PER_S, None);
    let params0 = ap.core().params().clone();
    let (mode0, armed0) = (ap.navigator().mode(), ap.navigator().is_armed());
    let (total, mut now_us, mut sent, mut acks) = (frames() / 2, 0u64, 0u64, 0usize);
    while sent < total {
        now_us += PERIOD_US;
        let now = Instant::from_micros(now_us);
        ap.begin(now);
        for _ in 0..FRAMES_PER_TICK {
            let d = fuzzed(&mut rng, &ids, true);
            ap.receive(rng.below(2) as usize, &d);
            sent += 1;
        }
        let p = probe(&mut rng, 245);
        ap.receive(0, &p);
        ap.step(&Readings::nav(NavSample::at_rest(now, 9.80665)));
        acks += probe_acks(&mut ap);
    }
    println!("fuzz (signing on): {sent} frames, {} refused", ap.endpoint().signing_refused());
    assert_eq!(acks, 0, "an unsigned probe was answered");
    assert_eq!(ap.core().params(), &params0, "parameters changed");
    assert_eq!((ap.navigator().mode(), ap.navigator().is_armed()), (mode0, armed0));
    assert!(ap.endpoint().signing_refused() > 0);
}
