//! One board tick over the `plumb-hal` traits, the same for every board: the SITL's headless
//! runner and serve mode, and a Cortex-M board's timer loop.
//!
//! ```text
//! begin(now) → receive (every link, bounded) → read the board → step → write motors → transmit
//! ```
//!
//! The caller owns the clock and the pacing (`deadline += period`): it passes `now` in and waits
//! for the next deadline after [`BoardLoop::tick`] returns. What runs on the board is a
//! [`Stack`]: the flight core alone, or the autopilot of `plumb-mavlink` with its links.

use plumb_hal::{ByteLink, Instant, Motors, NavSample, NavSource, PayloadSensor, Readings, StatusSource};

use crate::flight::Outputs;
use crate::math::GRAVITY_M_S2;

/// Reads per link and tick: far above what a ground station sends in 10 ms, and bounded so that
/// a flood cannot stall the loop.
pub const MAX_READS_PER_TICK: usize = 64;

/// The flight software a board ticks. Every call between two [`Stack::begin`]s happens at the
/// `now` that `begin` was given.
pub trait Stack {
    /// A tick starts at `now`.
    fn begin(&mut self, now: Instant);
    /// Bytes received on link `link` (the index in the board's link slice): one read, which on
    /// a datagram link is one datagram. Returns true if they held a complete, valid (and, with
    /// signing, authenticated) frame, so that the link may reply to their sender.
    fn receive(&mut self, _link: usize, _bytes: &[u8]) -> bool {
        false
    }
    /// The replies to the bytes just received on link `link`, to `sink` (sent to their sender
    /// at once, before the next read: replies never wait behind other senders').
    fn reply(&mut self, _link: usize, _sink: &mut dyn FnMut(&[u8])) {}
    /// One control period with what the board read.
    fn step(&mut self, readings: &Readings) -> Outputs;
    /// What is due on the links now, to `sink(link, bytes)`.
    fn transmit(&mut self, _sink: &mut dyn FnMut(usize, &[u8])) {}
}

/// What a board offers the tick: the navigation source and the motors, and the optional sensors
/// (a board without one returns an error from its read, and the stack sees `None`).
pub trait Board: NavSource + Motors + PayloadSensor + StatusSource {}

impl<B: NavSource + Motors + PayloadSensor + StatusSource> Board for B {}

/// Failed HAL calls, counted (the tick never stops for one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickStats {
    /// Navigation reads that failed (the previous sample was used again).
    pub nav_errors: u64,
    /// Motor writes the board refused (it keeps the previous command).
    pub motor_errors: u64,
    /// Link reads or writes that failed.
    pub link_errors: u64,
}

/// The tick's state: a receive buffer of `RX` bytes, the last navigation sample and the counters.
#[derive(Debug, Clone)]
pub struct BoardLoop<const RX: usize> {
    rx: [u8; RX],
    last_sample: NavSample,
    stats: TickStats,
}

impl<const RX: usize> Default for BoardLoop<RX> {
    /// A loop whose first failed navigation read would give a vehicle at rest at time 0.
    fn default() -> Self {
        Self {
            rx: [0; RX],
            last_sample: NavSample::at_rest(Instant::default(), GRAVITY_M_S2),
            stats: TickStats::default(),
        }
    }
}

impl<const RX: usize> BoardLoop<RX> {
    /// Counters so far.
    pub fn stats(&self) -> TickStats {
        self.stats
    }

    /// One tick at `now`: returns what the stack's step produced (the motors are already written).
    pub fn tick<B: Board, L: ByteLink, S: Stack + ?Sized>(
        &mut self,
        board: &mut B,
        links: &mut [L],
        stack: &mut S,
        now: Instant,
    ) -> Outputs {
        stack.begin(now);
        for (i, link) in links.iter_mut().enumerate() {
            for _ in 0..MAX_READS_PER_TICK {
                match link.read(&mut self.rx) {
                    Ok(0) => break,
                    Ok(n) => {
                        if stack.receive(i, self.rx.get(..n).unwrap_or(&[])) {
                            link.accept_sender();
                        }
                        let mut errors = 0;
                        stack.reply(i, &mut |bytes| {
                            if link.reply(bytes).is_err() {
                                errors += 1;
                            }
                        });
                        self.stats.link_errors += errors;
                    }
                    Err(_) => {
                        self.stats.link_errors += 1;
                        break;
                    }
                }
            }
        }
        // A failed read hands the previous sample over again; the core refuses it once stale.
        let nav = NavSource::read(board).unwrap_or_else(|_| {
            self.stats.nav_errors += 1;
            self.last_sample
        });
        self.last_sample = nav;
        let readings = Readings {
            nav,
            payload: PayloadSensor::read(board).ok(),
            status: board.status().unwrap_or_default(),
        };
        let out = stack.step(&readings);
        if board.write(&out.motors).is_err() {
            self.stats.motor_errors += 1;
        }
        let mut errors = 0;
        stack.transmit(&mut |i, bytes| {
            if links.get_mut(i).is_some_and(|l| l.write(bytes).is_err()) {
                errors += 1;
            }
        });
        self.stats.link_errors += errors;
        out
    }
}
