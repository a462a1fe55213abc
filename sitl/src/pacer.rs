//! Real-time pacing for serve mode: drift-free deadlines (`deadline += period`, never
//! `now + period`) and the lateness of every tick against its deadline.

use std::time::{Duration, Instant};

/// Paces a loop at a fixed wall-clock period and records how late each tick woke.
#[derive(Debug)]
pub struct Pacer {
    period: Duration,
    deadline: Instant,
    lateness_us: Vec<u32>,
    missed: u64,
}

/// Lateness statistics over a run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LatenessStats {
    /// Ticks measured.
    pub ticks: u64,
    /// Median lateness \[µs\].
    pub p50_us: u32,
    /// 99th percentile lateness \[µs\].
    pub p99_us: u32,
    /// Largest lateness \[µs\].
    pub max_us: u32,
    /// Ticks whose work ended after their deadline (the next tick started late).
    pub missed_deadlines: u64,
}

/// Keep at most this many lateness samples (10 min at 100 Hz; older ones are dropped).
const MAX_SAMPLES: usize = 60_000;

impl Pacer {
    /// Start now with `period` between ticks.
    pub fn new(period: Duration) -> Self {
        Self { period, deadline: Instant::now(), lateness_us: Vec::new(), missed: 0 }
    }

    /// Call after a tick's work: counts an overrun, sleeps to the next deadline and records how
    /// late the wake-up was.
    pub fn wait(&mut self) {
        self.deadline += self.period;
        let now = Instant::now();
        if now > self.deadline {
            self.missed += 1;
        } else {
            std::thread::sleep(self.deadline - now);
        }
        let late = Instant::now().saturating_duration_since(self.deadline);
        if self.lateness_us.len() == MAX_SAMPLES {
            self.lateness_us.remove(0);
        }
        self.lateness_us.push(u32::try_from(late.as_micros()).unwrap_or(u32::MAX));
    }

    /// The deadline of the last tick.
    pub fn deadline(&self) -> Instant {
        self.deadline
    }

    /// Statistics so far.
    pub fn stats(&self) -> LatenessStats {
        let mut v = self.lateness_us.clone();
        v.sort_unstable();
        let pct = |p: f64| -> u32 {
            if v.is_empty() {
                return 0;
            }
            let i = ((v.len() - 1) as f64 * p).round() as usize;
            v.get(i).copied().unwrap_or(0)
        };
        LatenessStats {
            ticks: self.lateness_us.len() as u64,
            p50_us: pct(0.5),
            p99_us: pct(0.99),
            max_us: v.last().copied().unwrap_or(0),
            missed_deadlines: self.missed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let s = p.stats();
        assert_eq!(s.ticks, 20);
        assert!(s.p50_us <= s.p99_us && s.p99_us <= s.max_us);
    }
}
