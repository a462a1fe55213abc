//! The loop rate and the one control period derived from it.
//!
//! Every law is discretised with [`DT_S`]; a literal period appears nowhere else.

/// Rate of the flight core's step \[Hz\].
pub const LOOP_RATE_HZ: u32 = 100;
/// The control period in microseconds (10 000 µs at 100 Hz).
pub const PERIOD_US: u64 = 1_000_000 / LOOP_RATE_HZ as u64;
/// The control period \[s\].
pub const DT_S: f32 = 1.0 / LOOP_RATE_HZ as f32;
