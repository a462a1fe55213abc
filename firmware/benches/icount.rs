//! Deterministic instruction counts of the flight core on the host, under valgrind's callgrind.
//!
//! `icount list` names the cases (`icount flight` describes the canned flight of each
//! configuration, `icount telemetry` the MAVLink telemetry set); `icount CASE` sets the case up
//! outside any measured region, then runs its work inside [`plumb_icount_region`] a known number
//! of times and prints `{"case": …, "calls": …}` (the MAVLink cases add the `bytes` and `frames`
//! of one call). Run it as
//!
//! ```sh
//! valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*plumb_icount_region*' \
//!     target/release/deps/icount-… step/n50/ibks-sogp
//! ```
//!
//! and divide callgrind's "Collected" count by `calls`: instructions (Ir) per call, the same on
//! every run of the same binary whatever the machine's load. `bench/run.sh` does this for every
//! case; `tests/run.sh` checks every case against `bench/baseline/host-icount.json`.
//!
//! Without valgrind the program still runs (the region is an ordinary call), which keeps it
//! testable.

mod common;

use std::hint::black_box;

use plumb_firmware::Controller;
use plumb_firmware::cmd_filter::CommandFilter3;
use plumb_firmware::ibs::ibs_accel;
use plumb_firmware::mixer::{Wrench, mix};
use plumb_firmware::pid::Pid;
use plumb_firmware::pos_ibks::PositionIbks;
use plumb_firmware::thrust_att::thrust_attitude;
use plumb_firmware::timing::DT_S;

use common::{TelemetrySet, armed_core, att_case, flight_inputs, full_sogp, pos_case, replay};
use plumb_mavlink::frame::FrameReader;

/// Calls of the single-kernel cases (each call is one kernel step).
const KERNEL_CALLS: u64 = 1000;
/// Calls of the SOGP cases (each on a fresh copy of the full model).
const SOGP_CALLS: u64 = 10;
/// Telemetry sets encoded by `mavlink_encode_telemetry` (one transmit each).
const ENCODE_CALLS: u64 = 20;
/// Decodes of the telemetry set by the decode cases (each with a fresh reader).
const DECODE_CALLS: u64 = 100;

/// Stack of the thread a case runs on (the N = 100 SOGP cases hold several copies of the model).
const CASE_STACK_BYTES: usize = 64 << 20;

/// The one function callgrind counts in (inclusive of everything it calls).
#[inline(never)]
fn plumb_icount_region(f: &mut dyn FnMut()) {
    f();
}

/// Every case, by name.
fn cases() -> Vec<String> {
    let mut v: Vec<String> = Controller::ALL.iter().map(|c| format!("step/n50/{}", c.name())).collect();
    for n in [16, 32, 100] {
        v.push(format!("step/n{n}/ibks-sogp"));
    }
    for n in [16, 32, 50, 100] {
        v.push(format!("sogp_predict/n{n}"));
        v.push(format!("sogp_update_worst/n{n}"));
    }
    for k in ["cmd_filter", "att_ibks", "pos_ibks", "pid", "ibs", "thrust_att", "mixer"] {
        v.push(k.to_string());
    }
    for k in ["mavlink_encode_telemetry", "mavlink_decode_telemetry", "mavlink_decode_telemetry_resync"] {
        v.push(k.to_string());
    }
    v
}

fn step_case<const N: usize>(c: Controller) -> u64 {
    let inputs = flight_inputs::<N>(c);
    let mut core = armed_core::<N>(c);
    let mut calls = 0;
    replay(&mut core, &inputs, |f| {
        plumb_icount_region(f);
        calls += 1;
    });
    calls
}

fn sogp_case<const N: usize>(update: bool) -> u64 {
    let full = full_sogp::<N>();
    for _ in 0..SOGP_CALLS {
        let mut gp = full.gp.clone();
        if update {
            plumb_icount_region(&mut || {
                let _ = black_box(gp.update(black_box(&full.x), full.y));
            });
        } else {
            plumb_icount_region(&mut || {
                let _ = black_box(gp.predict(black_box(&full.x)));
            });
        }
    }
    SOGP_CALLS
}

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

fn kernel(f: &mut dyn FnMut()) -> u64 {
    for _ in 0..KERNEL_CALLS {
        plumb_icount_region(f);
    }
    KERNEL_CALLS
}

/// Calls of `case`, and the bytes and frames of one call for the MAVLink cases.
fn run(case: &str) -> Option<(u64, Option<(usize, usize)>)> {
    let ctrl = |name: &str| Controller::ALL.into_iter().find(|c| c.name() == name);
    let (est, r, g) = pos_case();
    if let Some(kind) = case.strip_prefix("mavlink_") {
        let set = common::telemetry_bytes();
        let calls = match kind {
            "encode_telemetry" => encode_case(),
            "decode_telemetry" => decode_case(&set.bytes),
            "decode_telemetry_resync" => {
                let mut bytes = common::garbage();
                bytes.extend_from_slice(&set.bytes);
                let calls = decode_case(&bytes);
                return Some((calls, Some((bytes.len(), set.frames))));
            }
            _ => return None,
        };
        return Some((calls, Some((set.bytes.len(), set.frames))));
    }
    let calls = match case.split('/').collect::<Vec<_>>().as_slice() {
        ["step", "n50", c] => step_case::<50>(ctrl(c)?),
        ["step", "n16", "ibks-sogp"] => step_case::<16>(Controller::IbksSogp),
        ["step", "n32", "ibks-sogp"] => step_case::<32>(Controller::IbksSogp),
        ["step", "n100", "ibks-sogp"] => step_case::<100>(Controller::IbksSogp),
        [kind @ ("sogp_predict" | "sogp_update_worst"), n] => {
            let update = *kind == "sogp_update_worst";
            match *n {
                "n16" => sogp_case::<16>(update),
                "n32" => sogp_case::<32>(update),
                "n50" => sogp_case::<50>(update),
                "n100" => sogp_case::<100>(update),
                _ => return None,
            }
        }
        ["cmd_filter"] => {
            let (_, est, _, ag) = att_case();
            let mut f = CommandFilter3::new(est.omega_frd_rad_s);
            let x = black_box(nalgebra::Vector3::new(0.4, -0.3, 0.1));
            kernel(&mut || {
                black_box(f.step(&x, &ag.rate_cf, DT_S));
            })
        }
        ["att_ibks"] => {
            let (mut att, est, cmd, ag) = att_case();
            kernel(&mut || {
                black_box(att.step(black_box(&est), &cmd, &ag, DT_S));
            })
        }
        ["pos_ibks"] => {
            let mut p = PositionIbks::new(&est.vel_ned_m_s);
            let one = nalgebra::Vector3::repeat(1.0);
            kernel(&mut || {
                black_box(p.step(black_box(&est), &r, &g.ibks, &one, DT_S));
            })
        }
        ["pid"] => {
            let mut p = Pid::new();
            kernel(&mut || {
                black_box(p.step(black_box(&est), &r, &g.pid, false, DT_S));
            })
        }
        ["ibs"] => kernel(&mut || {
            black_box(ibs_accel(black_box(&est), &r, &g.ibs));
        }),
        ["thrust_att"] => {
            let f_d = nalgebra::Vector3::new(1.5, -0.8, -10.5);
            let r33 = common::tilted().to_rotation_matrix()[(2, 2)];
            kernel(&mut || {
                black_box(thrust_attitude(black_box(&f_d), 0.1, r33, &g.thrust));
            })
        }
        ["mixer"] => {
            let w = Wrench { thrust_n: 180.0, torque_frd_nm: nalgebra::Vector3::new(6.0, -4.0, 1.0) };
            kernel(&mut || {
                black_box(mix(black_box(&w), &g.airframe));
            })
        }
        _ => return None,
    };
    Some((calls, None))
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

/// One line about the canned flight flown by `c` at budget `N`.
fn flight_line<const N: usize>(c: Controller) {
    let (_, gp, err) = common::fly::<N>(c);
    println!(
        "n{N} {:<10} basis {:?} updates {} rejects {} resets {} max |p - p_c| {err:.2} m",
        c.name(),
        gp.basis,
        gp.updates,
        gp.rejects,
        gp.resets
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    match args.first().map(String::as_str) {
        None => {
            // `cargo bench` runs every bench target: say what this one is for, and pass.
            println!("icount: run under callgrind by bench/run.sh; `icount list` names the cases");
        }
        Some("flight") => {
            // The canned flight of each configuration: GP counters at the end, tracking sanity.
            for c in Controller::ALL {
                flight_line::<50>(c);
            }
            flight_line::<16>(Controller::IbksSogp);
            flight_line::<32>(Controller::IbksSogp);
            flight_line::<100>(Controller::IbksSogp);
        }
        Some("telemetry") => telemetry_lines(),
        Some("list") => {
            for c in cases() {
                println!("{c}");
            }
        }
        // On a thread of its own: its stack is a fresh mapping, so where the case's locals fall
        // (and with that the path glibc's memcpy takes, which counts differently with the
        // alignment) does not move with the length of the environment or of the program's path.
        Some(case) => match std::thread::Builder::new()
            .stack_size(CASE_STACK_BYTES)
            .spawn({
                let case = case.to_string();
                move || run(&case)
            })
            .ok()
            .and_then(|t| t.join().ok())
            .flatten()
        {
            Some((calls, None)) => println!("{{\"case\": \"{case}\", \"calls\": {calls}}}"),
            Some((calls, Some((bytes, frames)))) => println!(
                "{{\"case\": \"{case}\", \"calls\": {calls}, \"bytes\": {bytes}, \"frames\": {frames}}}"
            ),
            None => {
                eprintln!("icount: unknown case {case:?} (try `icount list`)");
                std::process::exit(2);
            }
        },
    }
}
