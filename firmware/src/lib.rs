//! Plumb flight core: a command-filtered incremental backstepping (IBKS) cascade for a
//! multirotor with a slung payload, the paper's PID and IBS position baselines, and a
//! fixed-budget sparse online Gaussian process (SOGP) that learns the payload's disturbance.
//!
//! The paper is "Sparse Online Gaussian Process Adaptive Control of Unmanned Aerial Vehicle with
//! Slung Payload"; equation numbers in the docs are the paper's ("eq. 41") and those of the
//! project's corrected equation sheet ("(2.9)", `shared/notes/math.md`).
//!
//! `#![no_std]`, no allocation, no panics on the loop path. A board runs [`tick::BoardLoop::tick`]
//! every 10 ms; at its heart is [`flight::FlightCore::step`]: a deterministic 100 Hz step, sensors
//! in, motor commands out, time passed in. Each law is a pure module: state, command and gains in, output out.
//!
//! Frames: world NED, body FRD; SI units and radians inside.
#![no_std]
// Nothing on the loop path may panic: no unwrap/expect/panic!, no unchecked indexing (tests may).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)
)]
// One audited exception: `math::sqrt`, the FPU's square-root instruction on Arm.
#![deny(unsafe_code)]

#[cfg(test)]
extern crate std;

pub mod actuator;
pub mod att_ibks;
pub mod cmd_filter;
#[allow(clippy::indexing_slicing)] // Indexes by axis and basis slot; left to the owners' rewrites.
pub mod flight;
pub mod gains;
#[allow(clippy::indexing_slicing)] // Indexes by axis and basis slot; left to the owners' rewrites.
pub mod gp_obs;
pub mod ibs;
pub mod math;
pub mod mixer;
pub mod nav;
pub mod params;
pub mod pid;
pub mod pos_ibks;
#[allow(clippy::indexing_slicing)] // Indexes by axis and basis slot; left to the owners' rewrites.
pub mod sogp;
pub mod swing;
pub mod thrust_att;
pub mod tick;
pub mod timing;
pub mod ulog;

#[cfg(test)]
mod flight_tests;
#[cfg(test)]
mod position_tests;
#[cfg(test)]
mod test_noise;

pub use flight::{FlightCore, Inputs, Outputs, Setpoint, Telemetry};
pub use gains::Controller;
pub use params::{PARAM_TABLE, ParamError, ParamId, Params};
