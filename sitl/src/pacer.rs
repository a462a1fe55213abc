//! Real-time pacing for serve mode: drift-free deadlines (`deadline += period`, never
//! `now + period`) and the lateness of every tick against its deadline.
//!
//! The pacer reads time only through an injected [`Clock`]: [`HostClock`] (the host's monotonic
//! clock) in serve mode, a simulated one in the tests.

use std::collections::VecDeque;
use std::time::Duration;

use plumb_hal::{Clock, Instant};

/// The host's monotonic clock, microseconds since it was created.
#[derive(Debug, Clone, Copy)]
pub struct HostClock {
    start: std::time::Instant,
}

impl Default for HostClock {
    /// A clock that reads 0 now.
    fn default() -> Self {
        Self { start: std::time::Instant::now() }
    }
}

impl Clock for HostClock {
    fn now(&self) -> Instant {
        Instant::from_micros(u64::try_from(self.start.elapsed().as_micros()).unwrap_or(u64::MAX))
    }

    fn wait_until(&mut self, deadline: Instant) {
        let wait_us = deadline.micros_since(self.now());
        if wait_us > 0 {
            std::thread::sleep(Duration::from_micros(wait_us));
        }
    }
}

/// Paces a loop at a fixed period of `clock` and records how late each tick woke.
#[derive(Debug)]
pub struct Pacer<C: Clock> {
    clock: C,
    period_ns: u64,
    /// The current deadline \[ns of `clock`\]: nanoseconds, so that a period that is not a whole
    /// number of microseconds (`--speed 3`) does not drift.
    deadline_ns: u64,
    lateness_us: VecDeque<u32>,
    ticks: u64,
    missed: u64,
    stalls: u64,
}

/// Lateness statistics over a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LatenessStats {
    /// Ticks paced.
    pub ticks: u64,
    /// Median lateness \[µs\].
    pub p50_us: u32,
    /// 99th percentile lateness \[µs\].
    pub p99_us: u32,
    /// Largest lateness \[µs\].
    pub max_us: u32,
    /// Ticks whose work ended after their deadline (the next tick started late).
    pub missed_deadlines: u64,
    /// Times the loop fell more than `MAX_BEHIND` periods behind (a host stall) and restarted
    /// its deadlines from now instead of running the missed ticks back to back.
    pub stalls: u64,
}

/// Falling further behind than this many periods is a stall: the deadlines restart from now, so
/// simulated time does not race ahead of the ground station's wall clock to catch up.
pub const MAX_BEHIND: u32 = 10;

/// Keep at most this many lateness samples for the percentiles (10 min at 100 Hz; older ones
/// are dropped, oldest first).
const MAX_SAMPLES: usize = 60_000;

impl<C: Clock> Pacer<C> {
    /// Start now with `period` between ticks.
    pub fn new(clock: C, period: Duration) -> Self {
        let deadline_ns = clock.now().as_micros().saturating_mul(1000);
        Self {
            clock,
            period_ns: u64::try_from(period.as_nanos()).unwrap_or(u64::MAX),
            deadline_ns,
            lateness_us: VecDeque::new(),
            ticks: 0,
            missed: 0,
            stalls: 0,
        }
    }

    /// Call after a tick's work: counts an overrun, waits for the next deadline and records how
    /// late the wake-up was.
    pub fn wait(&mut self) {
        self.deadline_ns = self.deadline_ns.saturating_add(self.period_ns);
        self.ticks += 1;
        let now = self.clock.now();
        if now > self.deadline() {
            self.missed += 1;
            if now.micros_since(self.deadline()).saturating_mul(1000) > self.period_ns * u64::from(MAX_BEHIND)
            {
                self.stalls += 1;
                self.deadline_ns = now.as_micros().saturating_mul(1000);
            }
        } else {
            self.clock.wait_until(self.deadline());
        }
        let late_us = self.clock.now().micros_since(self.deadline());
        if self.lateness_us.len() == MAX_SAMPLES {
            self.lateness_us.pop_front();
        }
        self.lateness_us.push_back(u32::try_from(late_us).unwrap_or(u32::MAX));
    }

    /// The clock it paces by.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// The deadline of the last tick (rounded up to the clock's microsecond).
    pub fn deadline(&self) -> Instant {
        Instant::from_micros(self.deadline_ns.div_ceil(1000))
    }

    /// Statistics so far.
    pub fn stats(&self) -> LatenessStats {
        let mut v: Vec<u32> = self.lateness_us.iter().copied().collect();
        v.sort_unstable();
        let pct = |p: f64| -> u32 {
            if v.is_empty() {
                return 0;
            }
            let i = ((v.len() - 1) as f64 * p).round() as usize;
            v.get(i).copied().unwrap_or(0)
        };
        LatenessStats {
            ticks: self.ticks,
            p50_us: pct(0.5),
            p99_us: pct(0.99),
            max_us: v.last().copied().unwrap_or(0),
            missed_deadlines: self.missed,
            stalls: self.stalls,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Simulated time: waiting jumps to the deadline, `work` advances it.
    #[derive(Debug, Default)]
    struct SimClock(std::rc::Rc<std::cell::Cell<u64>>);

    impl SimClock {
        fn work(&self, us: u64) {
            self.0.set(self.0.get() + us);
        }
    }

    impl Clock for SimClock {
        fn now(&self) -> Instant {
            Instant::from_micros(self.0.get())
        }

        fn wait_until(&mut self, deadline: Instant) {
            self.0.set(self.0.get().max(deadline.as_micros()));
        }
    }

    fn pacer(period_us: u64) -> (Pacer<SimClock>, SimClock) {
        let clock = SimClock::default();
        let handle = SimClock(clock.0.clone());
        (Pacer::new(clock, Duration::from_micros(period_us)), handle)
    }

    #[test]
    fn a_stall_restarts_the_deadlines_instead_of_racing_to_catch_up() {
        let (mut p, clock) = pacer(1000);
        clock.work(1000 * 2 * u64::from(MAX_BEHIND));
        p.wait();
        let s = p.stats();
        assert_eq!((s.ticks, s.missed_deadlines, s.stalls), (1, 1, 1));
        // The next deadline is one period after the stall, not 19 periods in the past.
        p.wait();
        assert_eq!(p.deadline(), Instant::from_micros(21_000));
        assert_eq!(p.stats().stalls, 1);
    }

    #[test]
    fn deadlines_do_not_drift_with_the_work_time_or_a_fractional_period() {
        let (mut p, clock) = pacer(5000);
        for _ in 0..20 {
            clock.work(2000);
            p.wait();
        }
        assert_eq!(p.deadline(), Instant::from_micros(20 * 5000));
        assert_eq!(clock.now(), Instant::from_micros(20 * 5000));
        let s = p.stats();
        assert_eq!((s.ticks, s.stalls, s.missed_deadlines, s.max_us), (20, 0, 0, 0));
        // 10/3 ms (`--speed 3`): the k-th deadline stays within a microsecond of k · 10/3 ms.
        let clock = SimClock::default();
        let mut p = Pacer::new(SimClock(clock.0.clone()), Duration::from_nanos(3_333_333));
        for _ in 0..3000 {
            p.wait();
        }
        assert_eq!(p.deadline(), Instant::from_micros(9_999_999)); // 3000 · 3 333 333 ns
    }
}
