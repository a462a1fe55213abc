//! Host wall-clock benchmarks of the MAVLink endpoint (criterion): the encode and decode of the
//! autopilot's default telemetry set.
//!
//! `cargo bench -p plumb-mavlink --bench mavlink`; `bench/run.sh --full` runs it with the flight
//! core's (`firmware/benches/core.rs`) and tabulates the medians. The same cases, counted in
//! instructions, are in `benches/icount.rs`.

mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use plumb_mavlink::frame::FrameReader;

use common::TelemetrySet;

/// The telemetry set: `mavlink_encode_telemetry` times one transmit at an instant the whole
/// default set is due (the step that leads there is outside the timed region); the decode cases
/// read and decode its bytes with a fresh reader, alone and after [`common::GARBAGE_LEN`] bytes
/// of garbage.
fn mavlink(cr: &mut Criterion) {
    let mut set = TelemetrySet::new();
    let mut first = true;
    cr.bench_function("mavlink_encode_telemetry", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                if !first {
                    set.advance();
                }
                first = false;
                let t = Instant::now();
                set.transmit(&mut |link, frame| {
                    black_box((link, frame));
                });
                total += t.elapsed();
            }
            total
        })
    });
    let bytes = common::telemetry_bytes().bytes;
    let mut noisy = common::garbage();
    noisy.extend_from_slice(&bytes);
    for (id, input) in [("mavlink_decode_telemetry", &bytes), ("mavlink_decode_telemetry_resync", &noisy)] {
        cr.bench_function(id, |b| {
            b.iter_batched_ref(
                FrameReader::new,
                |r| black_box(common::decode_all(r, black_box(input))),
                BatchSize::SmallInput,
            )
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(Duration::from_secs(1)).measurement_time(Duration::from_secs(3));
    targets = mavlink
}
criterion_main!(benches);
