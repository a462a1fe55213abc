//! Vehicle-side MAVLink services for the Plumb flight core: a vehicle that QGroundControl,
//! MAVProxy, pymavlink and MAVSDK 4.1 fly without configuration, like PX4 SITL.
//!
//! `#![no_std]`, no heap, on the `mavlink` crate (common dialect, MAVLink 2 out, v1 and v2 in).
//! The wire behaviour follows the project's MAVSDK checklist (`shared/notes/mavsdk.md`).
//!
//! - [`frame`]: a resynchronising frame reader and a MAVLink 2 encoder.
//! - [`Vehicle`]: what the endpoint asks of the vehicle (status, telemetry, commands,
//!   parameters, missions, offboard setpoints, events), with plain SI data types;
//!   [`autopilot`] implements it over the flight core and the navigator.
//! - [`Endpoint`]: the services, for [`LINK_COUNT`] links: HEARTBEAT (PX4 custom modes),
//!   telemetry streams with per-link rates, commands with exactly one COMMAND_ACK each
//!   (MAV_RESULT 0–6 only), parameters (v1, PX4 bytewise), missions (MISSION_ITEM_INT),
//!   offboard setpoints and vehicle events.
//!
//! ```
//! use plumb_firmware::{Params, tick::Stack};
//! use plumb_hal::{Instant, NavSample, Readings};
//! use plumb_mavlink::{Autopilot, Home, Link};
//! # let (datagram, now): (&[u8], _) = (&[], Instant::from_micros(0));
//! # let nav = NavSample::at_rest(now, 9.80665);
//! let home = Home { lat_e7: 473_977_420, lon_e7: 85_455_940, alt_amsl_m: 488.0 };
//! let mut ap = Box::new(Autopilot::<8>::new(Params::new(), 1, home));
//! // Every tick (`plumb_firmware::tick::BoardLoop` does this over the hal traits):
//! ap.begin(now);
//! ap.receive(Link::Api.index(), datagram); // what each link received
//! let out = ap.step(&Readings::nav(nav)); // out.motors to the ESCs
//! ap.transmit(&mut |link, frame| {
//!     let _ = (link, frame); // write `frame` to link `Link::ALL[link]`'s socket or UART
//! });
//! # let _ = out;
//! ```
//!
//! # Budgets
//!
//! | what | size | why |
//! |---|---|---|
//! | [`OUTBOX_BYTES`] per link | 2 KiB | streams, STATUSTEXT and events of one tick; 350 ms of a 57600-baud UART |
//! | [`REPLY_BYTES`] per link | 2 KiB | replies a client waits on (ACKs, mission protocol, parameter answers), [`REPLY_QUOTA_BYTES`] per sender and tick |
//! | receive buffer per link | 280 B | one signed v2 frame with a full payload ([`frame::MAX_RX_FRAME_LEN`]) |
//! | [`MISSION_CAPACITY`] | 64 items × 32 B | upload staging; see the constant |
//! | [`fence::FENCE_ITEMS_MAX`] | 72 items × 32 B | fence and rally upload staging (see [`fence`]) |
//! | [`EVENT_QUEUE_LEN`] | 16 events | the vehicle's queue, drained [`EVENTS_PER_POLL`] per poll |
//! | streams | [`STREAM_COUNT`] per link | the default set of mavsdk.md §11 |
//!
//! The whole [`Endpoint`] is about 14 KiB of RAM. Only the ~15 messages it receives and the
//! ~21 it sends are parsed and serialised, so the firmware does not link the whole dialect:
//! a monomorphised endpoint is ~35 KB of Cortex-M4 code (opt-level "s", LTO).
//!
//! # Known limits
//!
//! FTP (every request gets a NAK at once), PARAM_EXT and SET_ATTITUDE_TARGET are not served;
//! one mission, fence or rally upload at a time ([`fence`]: mission types 1 and 2); STATUSTEXT is cut at 50 bytes (not
//! chunked). Signing ([`signing`], policy `MAV_SIGN_CFG`) persists its key and time through the
//! hal's [`plumb_hal::KeyStore`] when the board calls [`Autopilot::load_signing_key`] at boot
//! and [`Autopilot::sync_key_store`] each tick; the stream table itself is not persisted (after
//! a reboot, the spec's 60 s window against the stored time is what refuses old frames).
#![no_std]
// Nothing on the loop path may panic: no unwrap/expect/panic!, no unchecked indexing (tests may).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing)
)]
#![forbid(unsafe_code)]

pub mod autopilot;
mod commands;
mod dialect;
mod endpoint;
pub mod fence;
// The frame parser indexes its buffer at offsets checked against the frame length first
// (left as it is: the resynchronising reader is proptested and the decode path is timed).
#[allow(clippy::indexing_slicing)]
pub mod frame;
pub mod geo;
mod mission;
mod offboard;
mod params;
pub mod px4;
mod services;
pub mod signing;
mod streams;
mod vehicle;
mod wire;

#[cfg(test)]
mod tests;

pub use autopilot::{Autopilot, AutopilotVehicle};
pub use commands::*;
pub use endpoint::{Config, Endpoint, FIRMWARE_VERSION_TYPE_DEV, Framing, Link, LinkStats, Peer, sw_version};
pub use geo::{GlobalPosition, Home};
pub use mission::mission_result_code;
pub use params::{int_to_wire, wire_to_int};
pub use px4::Px4Mode;
pub use streams::{
    NAME_PAYLOAD_MASS, NAME_SWING_ALPHA, NAME_SWING_BETA, STREAM_COUNT, STREAMS, StreamDefault, capabilities,
};
pub use vehicle::*;
pub use wire::RawMissionItem;

/// Our component id: the autopilot (QGC ignores a vehicle whose HEARTBEAT is not from
/// component 1, and MAVSDK matches ACKs on it).
pub const COMP_ID: u8 = 1;

/// Number of links: GCS and API, as PX4 SITL has.
pub const LINK_COUNT: usize = 2;

/// Outbox per link \[bytes\]: replies queued by [`Endpoint::handle`] until the next
/// [`Endpoint::poll`] (see the budget table above). A full outbox drops the frame and counts it.
pub const OUTBOX_BYTES: usize = 2048;

/// Reply queue per link \[bytes\]: COMMAND_ACK, the mission protocol and parameter answers,
/// apart from the outbox so that streams never crowd them out, flushed first.
/// [`REPLY_PEERS`] shares of [`REPLY_QUOTA_BYTES`] (each ~20 ACKs or ~13 PARAM_VALUEs a tick).
pub const REPLY_BYTES: usize = REPLY_PEERS * REPLY_QUOTA_BYTES;

/// Senders whose replies are accounted apart in one tick; the senders past them share the last
/// share, so a flood from other systems cannot take the share of the one already answered.
pub const REPLY_PEERS: usize = 4;

/// Reply bytes one sender may have queued per tick \[bytes\] (issue 11: 800 reads and a
/// command in one tick lost the ACK).
pub const REPLY_QUOTA_BYTES: usize = 512;

/// Pending PARAM_REQUEST_READ answers sent per link and poll (100 Hz: 3,200 values/s at most,
/// ~1.2 KB a tick).
pub const PARAM_READS_PER_POLL: usize = 32;

/// Vehicle events drained per poll: bounded so a chatty vehicle cannot starve the streams.
pub const EVENTS_PER_POLL: usize = 8;

/// Shortest stream interval \[µs\]: the 100 Hz loop polls every 10 ms, so anything faster
/// would just repeat the same sample.
pub const MIN_STREAM_INTERVAL_US: u32 = 10_000;

/// Time before a mission item is re-requested \[µs\]. MAVSDK resends an item each time it is
/// asked again and gives up ~2 s after the last activity, so 0.3 s leaves room for retries.
pub const MISSION_RETRY_US: u64 = 300_000;

/// Re-requests of one mission item before the upload is given up (1.5 s in all, inside
/// MAVSDK's 2–2.5 s and its 5 resends per item).
pub const MISSION_MAX_RETRIES: u8 = 4;

/// Pacing of PARAM_REQUEST_LIST \[µs per value\]: 100 values/s (~3.7 KB/s), a full table
/// within a second, and the link still carries the streams.
pub const PARAM_LIST_PERIOD_US: u64 = 10_000;

/// Most parameter values sent in one poll when polls are slower than the pacing.
pub const PARAMS_PER_POLL_MAX: usize = 4;
