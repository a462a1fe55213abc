//! Host wall-clock benchmark of one plant RK4 step (criterion): `cargo bench -p plumb-sitl --bench
//! plant`. The runner takes ten of them per 10 ms control period.

mod common;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

fn plant(c: &mut Criterion) {
    let (mut plant, u) = common::hover_plant();
    c.benchmark_group("plant").bench_function("rk4_step", |b| {
        b.iter(|| {
            plant.step(black_box(&u), common::H_S);
            black_box(&plant.state);
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = plant
}
criterion_main!(benches);
