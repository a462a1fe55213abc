//! Host wall-clock benchmarks of the flight core (criterion): the full 100 Hz step of the six
//! configurations, the SOGP at budgets 16–100 and each law of the cascade (the MAVLink
//! encode/decode cases are `plumb-mavlink`'s: `mavlink/benches/mavlink.rs`).
//!
//! `cargo bench -p plumb-firmware --bench core`; `bench/run.sh --full` runs it and tabulates the
//! medians. Every figure is to be read against the 10 ms period (`timing::PERIOD_US`). The same
//! cases, counted in instructions, are in `benches/icount.rs`.

mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, BenchmarkId, Criterion, criterion_group, criterion_main};
use plumb_firmware::Controller;
use plumb_firmware::cmd_filter::CommandFilter3;
use plumb_firmware::ibs::ibs_accel;
use plumb_firmware::mixer::{Wrench, mix};
use plumb_firmware::pid::Pid;
use plumb_firmware::pos_ibks::PositionIbks;
use plumb_firmware::thrust_att::thrust_attitude;
use plumb_firmware::timing::DT_S;

use common::{armed_core, att_case, canned, flight_inputs, full_sogp, pos_case};

/// Time `iters` steps of the canned flight flown by `c` (replayed open loop, so only the step is
/// timed; a fresh core starts each pass over the flight, outside the timed region).
fn time_steps<const N: usize>(c: Controller, inputs: &[plumb_firmware::Inputs], iters: u64) -> Duration {
    let mut total = Duration::ZERO;
    let mut left = iters;
    while left > 0 {
        let mut core = armed_core::<N>(c);
        let n = left.min(inputs.len() as u64) as usize;
        let t = Instant::now();
        for (k, i) in inputs[..n].iter().enumerate() {
            let _ = core.set_setpoint(canned::setpoint(k));
            black_box(core.step(black_box(i), canned::time(k)));
        }
        total += t.elapsed();
        left -= n as u64;
    }
    total
}

fn step(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("step");
    for c in Controller::ALL {
        let inputs = flight_inputs::<50>(c);
        g.bench_function(BenchmarkId::new("n50", c.name()), |b| {
            b.iter_custom(|iters| time_steps::<50>(c, &inputs, iters))
        });
    }
    let c = Controller::IbksSogp;
    let i16 = flight_inputs::<16>(c);
    g.bench_function(BenchmarkId::new("n16", c.name()), |b| {
        b.iter_custom(|it| time_steps::<16>(c, &i16, it))
    });
    let i32 = flight_inputs::<32>(c);
    g.bench_function(BenchmarkId::new("n32", c.name()), |b| {
        b.iter_custom(|it| time_steps::<32>(c, &i32, it))
    });
    let i100 = flight_inputs::<100>(c);
    g.bench_function(BenchmarkId::new("n100", c.name()), |b| {
        b.iter_custom(|it| time_steps::<100>(c, &i100, it))
    });
    g.finish();
}

fn sogp_at<const N: usize>(cr: &mut Criterion) {
    let full = full_sogp::<N>();
    let id = format!("n{N}");
    cr.benchmark_group("sogp_predict")
        .bench_function(&id, |b| b.iter(|| black_box(full.gp.predict(black_box(&full.x)))));
    cr.benchmark_group("sogp_update_worst").bench_function(&id, |b| {
        b.iter_batched_ref(
            || full.gp.clone(),
            |gp| black_box(gp.update(black_box(&full.x), full.y)),
            BatchSize::LargeInput,
        )
    });
}

fn sogp(cr: &mut Criterion) {
    sogp_at::<16>(cr);
    sogp_at::<32>(cr);
    sogp_at::<50>(cr);
    sogp_at::<100>(cr);
}

fn laws(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("law");
    let (mut att, est_att, cmd, ag) = att_case();
    let mut f = CommandFilter3::new(est_att.omega_frd_rad_s);
    let x = nalgebra::Vector3::new(0.4, -0.3, 0.1);
    g.bench_function("cmd_filter", |b| b.iter(|| black_box(f.step(black_box(&x), &ag.rate_cf, DT_S))));
    g.bench_function("att_ibks", |b| b.iter(|| black_box(att.step(black_box(&est_att), &cmd, &ag, DT_S))));
    let (est, r, gains) = pos_case();
    let mut p = PositionIbks::new(&est.vel_ned_m_s);
    let one = nalgebra::Vector3::repeat(1.0);
    g.bench_function("pos_ibks", |b| {
        b.iter(|| black_box(p.step(black_box(&est), &r, &gains.ibks, &one, DT_S)))
    });
    let mut pid = Pid::new();
    g.bench_function("pid", |b| b.iter(|| black_box(pid.step(black_box(&est), &r, &gains.pid, false, DT_S))));
    g.bench_function("ibs", |b| b.iter(|| black_box(ibs_accel(black_box(&est), &r, &gains.ibs))));
    let f_d = nalgebra::Vector3::new(1.5, -0.8, -10.5);
    let r33 = common::tilted().to_rotation_matrix()[(2, 2)];
    g.bench_function("thrust_att", |b| {
        b.iter(|| black_box(thrust_attitude(black_box(&f_d), 0.1, r33, &gains.thrust)))
    });
    let w = Wrench { thrust_n: 180.0, torque_frd_nm: nalgebra::Vector3::new(6.0, -4.0, 1.0) };
    g.bench_function("mixer", |b| b.iter(|| black_box(mix(black_box(&w), &gains.airframe))));
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = step, sogp, laws
}
criterion_main!(benches);
