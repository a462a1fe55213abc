//! Real-time pacing for serve mode: drift-free deadlines (`deadline += period`, never
//! `now + period`) and the lateness of every tick against its deadline.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Paces a loop at a fixed wall-clock period and records how late each tick woke.
#[derive(Debug)]
pub struct Pacer {
    period: Duration,
    deadline: Instant,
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

impl Pacer {
    /// Start now with `period` between ticks.
    pub fn new(period: Duration) -> Self {
        Self {
            period,
            deadline: Instant::now(),
            lateness_us: VecDeque::new(),
            ticks: 0,
            missed: 0,
            stalls: 0,
        }
    }

    /// Call after a tick's work: counts an overrun, sleeps to the next deadline and records how
    /// late the wake-up was.
    pub fn wait(&mut self) {
        self.deadline += self.period;
        self.ticks += 1;
        let now = Instant::now();
        if now > self.deadline {
            self.missed += 1;
            if now.duration_since(self.deadline) > self.period * MAX_BEHIND {
                self.stalls += 1;
                self.deadline = now;
            }
        } else {
            std::thread::sleep(self.deadline - now);
        }
        let late = Instant::now().saturating_duration_since(self.deadline);
        if self.lateness_us.len() == MAX_SAMPLES {
            self.lateness_us.pop_front();
        }
        self.lateness_us.push_back(u32::try_from(late.as_micros()).unwrap_or(u32::MAX));
    }

    /// The deadline of the last tick.
    pub fn deadline(&self) -> Instant {
        self.deadline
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

    #[test]
    fn a_stall_restarts_the_deadlines_instead_of_racing_to_catch_up() {
        let period = Duration::from_millis(1);
        let mut p = Pacer::new(period);
        std::thread::sleep(period * (2 * MAX_BEHIND));
        p.wait();
        let s = p.stats();
        assert_eq!((s.ticks, s.missed_deadlines, s.stalls), (1, 1, 1));
        // The next deadline is one period after the stall, not 19 periods in the past.
        assert!(p.deadline() + period > Instant::now() - period);
    }

    #[test]
    fn deadlines_do_not_drift_with_the_work_time() {
        // The k-th deadline is start + k periods whatever the work took (no wall-time bound is
        // asserted: the machine may be loaded).
        let period = Duration::from_millis(5);
        let mut p = Pacer::new(period);
        let start = p.deadline();
        for _ in 0..20 {
            std::thread::sleep(Duration::from_millis(2));
            p.wait();
        }
        assert_eq!(p.deadline(), start + 20 * period);
        assert!(Instant::now() >= start + 20 * period);
        assert_eq!(p.stats().stalls, 0);
        let s = p.stats();
        assert_eq!(s.ticks, 20);
        assert!(s.p50_us <= s.p99_us && s.p99_us <= s.max_us);
    }
}
