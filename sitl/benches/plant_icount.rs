//! Deterministic instruction count of one plant RK4 step on the host, under callgrind (see
//! `firmware/benches/icount.rs` for the method): `plant_icount plant/rk4_step` prints the number
//! of measured calls; callgrind's "Collected" divided by it is the count per step.

mod common;

use std::hint::black_box;

/// Measured calls (each one RK4 step).
const CALLS: u64 = 1000;

/// The one function callgrind counts in.
#[inline(never)]
fn plumb_icount_region(f: &mut dyn FnMut()) {
    f();
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    match args.first().map(String::as_str) {
        None => {
            println!("plant_icount: run under callgrind by bench/run.sh; `plant_icount list` names the case")
        }
        Some("list") => println!("plant/rk4_step"),
        Some("plant/rk4_step") => {
            let (mut plant, u) = common::hover_plant();
            for _ in 0..CALLS {
                plumb_icount_region(&mut || {
                    plant.step(black_box(&u), common::H_S);
                    black_box(&plant.state);
                });
            }
            println!("{{\"case\": \"plant/rk4_step\", \"calls\": {CALLS}}}");
        }
        Some(other) => {
            eprintln!("plant_icount: unknown case {other:?}");
            std::process::exit(2);
        }
    }
}
