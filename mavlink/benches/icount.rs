//! Deterministic instruction counts of the MAVLink endpoint on the host, under valgrind's
//! callgrind: the encode and decode of the autopilot's default telemetry set.
//!
//! The same protocol as the flight core's `firmware/benches/icount.rs` (which `bench/run.sh`
//! runs first): `icount list` names the cases, `icount telemetry` describes the set, and
//! `icount CASE` sets the case up outside any measured region, then runs its work inside
//! [`plumb_icount_region`] a known number of times and prints
//! `{"case": …, "calls": …, "bytes": …, "frames": …}` (the bytes and frames of one call).
//! callgrind's "Collected" count divided by `calls` is the instructions (Ir) per call;
//! `tests/run.sh` checks every case against `bench/baseline/host-icount.json`.

mod common;
#[path = "../../bench/icount_common.rs"]
mod icount_common;

use std::hint::black_box;

use icount_common::{on_case_thread, plumb_icount_region};

use common::TelemetrySet;
use plumb_mavlink::frame::FrameReader;

/// Telemetry sets encoded by `mavlink_encode_telemetry` (one transmit each).
const ENCODE_CALLS: u64 = 20;
/// Decodes of the telemetry set by the decode cases (each with a fresh reader).
const DECODE_CALLS: u64 = 100;

/// Every case, by name.
const CASES: [&str; 3] =
    ["mavlink_encode_telemetry", "mavlink_decode_telemetry", "mavlink_decode_telemetry_resync"];

/// `mavlink_encode_telemetry`: one [`TelemetrySet::transmit`] per call, each at an instant the
/// whole default set is due (the step that leads there is outside the region).
fn encode_case() -> u64 {
    let mut set = TelemetrySet::new();
    for k in 0..ENCODE_CALLS {
        if k > 0 {
            set.advance();
        }
        plumb_icount_region(&mut || {
            set.transmit(&mut |link, frame| {
                black_box((link, frame));
            })
        });
    }
    ENCODE_CALLS
}

/// The decode cases: every frame of `bytes` read and decoded, a fresh reader per call (made
/// outside the region).
fn decode_case(bytes: &[u8]) -> u64 {
    for _ in 0..DECODE_CALLS {
        let mut reader = FrameReader::new();
        plumb_icount_region(&mut || {
            black_box(common::decode_all(&mut reader, black_box(bytes)));
        });
    }
    DECODE_CALLS
}

/// Calls of `case`, and the bytes and frames of one call.
fn run(case: &str) -> Option<(u64, (usize, usize))> {
    let kind = case.strip_prefix("mavlink_")?;
    let set = common::telemetry_bytes();
    Some(match kind {
        "encode_telemetry" => (encode_case(), (set.bytes.len(), set.frames)),
        "decode_telemetry" => (decode_case(&set.bytes), (set.bytes.len(), set.frames)),
        "decode_telemetry_resync" => {
            let mut bytes = common::garbage();
            bytes.extend_from_slice(&set.bytes);
            (decode_case(&bytes), (bytes.len(), set.frames))
        }
        _ => return None,
    })
}

/// What the MAVLink cases encode and decode: the set per link, and the decoder's counters.
fn telemetry_lines() {
    let set = common::telemetry_bytes();
    println!(
        "telemetry set: {} frames, {} bytes, after {} s at rest on the ground (streams due at most {} ms apart)",
        set.frames,
        set.bytes.len(),
        common::TELEMETRY_WARMUP_S,
        common::longest_stream_interval_us() / 1000
    );
    for link in plumb_mavlink::Link::ALL {
        let ids = &set.link_ids[link.index()];
        println!(
            "  {link:?}: {} frames, {} bytes, message ids {ids:?}",
            ids.len(),
            set.link_bytes[link.index()]
        );
    }
    let mut later = common::TelemetrySet::new();
    let sizes: Vec<usize> = (0..ENCODE_CALLS)
        .map(|k| {
            if k > 0 {
                later.advance();
            }
            let mut n = 0;
            later.transmit(&mut |_, f| n += f.len());
            n
        })
        .collect();
    println!("bytes of the {ENCODE_CALLS} sets of mavlink_encode_telemetry: {sizes:?}");
    let (n, st) = common::decode_stats(&set.bytes);
    println!("decode: {n} of {} frames decoded; reader {st:?}", set.frames);
    let mut noisy = common::garbage();
    noisy.extend_from_slice(&set.bytes);
    let (n, st) = common::decode_stats(&noisy);
    println!("decode after {} bytes of garbage: {n} frames decoded; reader {st:?}", common::GARBAGE_LEN);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    match args.first().map(String::as_str) {
        None => {
            // `cargo bench` runs every bench target: say what this one is for, and pass.
            println!("icount: run under callgrind by bench/run.sh; `icount list` names the cases");
        }
        Some("telemetry") => telemetry_lines(),
        Some("list") => {
            for c in CASES {
                println!("{c}");
            }
        }
        // On a thread of its own (see `on_case_thread`).
        Some(case) => match on_case_thread(case, run) {
            Some((calls, (bytes, frames))) => println!(
                "{{\"case\": \"{case}\", \"calls\": {calls}, \"bytes\": {bytes}, \"frames\": {frames}}}"
            ),
            None => {
                eprintln!("icount: unknown case {case:?} (try `icount list`)");
                std::process::exit(2);
            }
        },
    }
}
