//! Deterministic instruction counts of the flight core on the host, under valgrind's callgrind.
//!
//! `icount list` names the cases (`icount flight` describes the canned flight of each
//! configuration); `icount CASE` sets the case up outside any measured region, then runs its
//! work inside [`plumb_icount_region`] a known number of times and prints
//! `{"case": …, "calls": …}`. (The MAVLink endpoint's cases, `mavlink_*`, are `plumb-mavlink`'s
//! own: `mavlink/benches/icount.rs`, the same protocol.) Run it as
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
#[path = "../../bench/icount_common.rs"]
mod icount_common;

use std::hint::black_box;

use icount_common::{on_case_thread, plumb_icount_region};

use plumb_firmware::Controller;
use plumb_firmware::cmd_filter::CommandFilter3;
use plumb_firmware::ibs::ibs_accel;
use plumb_firmware::mixer::{Wrench, mix};
use plumb_firmware::pid::Pid;
use plumb_firmware::pos_ibks::PositionIbks;
use plumb_firmware::thrust_att::thrust_attitude;
use plumb_firmware::timing::DT_S;

use common::{armed_core, att_case, flight_inputs, full_sogp, pos_case, replay};

/// Calls of the single-kernel cases (each call is one kernel step).
const KERNEL_CALLS: u64 = 1000;
/// Calls of the SOGP cases (each on a fresh copy of the full model).
const SOGP_CALLS: u64 = 10;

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

fn kernel(f: &mut dyn FnMut()) -> u64 {
    for _ in 0..KERNEL_CALLS {
        plumb_icount_region(f);
    }
    KERNEL_CALLS
}

/// Calls of `case`.
fn run(case: &str) -> Option<u64> {
    let ctrl = |name: &str| Controller::ALL.into_iter().find(|c| c.name() == name);
    let (est, r, g) = pos_case();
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
    Some(calls)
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
        Some("list") => {
            for c in cases() {
                println!("{c}");
            }
        }
        // On a thread of its own (see `on_case_thread`).
        Some(case) => match on_case_thread(case, run) {
            Some(calls) => println!("{{\"case\": \"{case}\", \"calls\": {calls}}}"),
            None => {
                eprintln!("icount: unknown case {case:?} (try `icount list`)");
                std::process::exit(2);
            }
        },
    }
}
