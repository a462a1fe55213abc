//! Vehicle-side MAVLink services for the Plumb flight core (filled in by the MAVLink issue).
#![no_std]
#![forbid(unsafe_code)]
