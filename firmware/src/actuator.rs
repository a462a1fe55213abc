//! Estimate of the achieved actuator state u₀ (rotor speeds, hence thrust and torque).
//!
//! Sheet §2.0 step 2: the incremental laws need the actuator state that produced the measured
//! acceleration. With 30-inch props the rotor lag (τ_m ≈ 50 ms) is not small against the 10 ms
//! period, so the paper's "u₀ = the command delayed by one period" is not good enough; the core
//! propagates the motor model (1.19) with the commands it sent, exactly (zero-order hold):
//! `ω ← ω_cmd + (ω − ω_cmd) e^(−dt/τ_m)`. With `τ_m = 0` it reduces to the paper's delayed
//! command. Commands pass through a delay line of `PLB_MOT_DELAY` periods first (bus/ESC latency).

use heapless::HistoryBuf;
use plumb_hal::MOTOR_COUNT;

use crate::math::clamp;
use crate::mixer::{Airframe, Wrench, effect};

/// Longest modelled command delay, in periods (the delay line's size).
pub const MOTOR_DELAY_MAX: usize = 4;

/// Motor model of the core.
#[derive(Debug, Clone)]
pub struct MotorModel {
    omega_rad_s: [f32; MOTOR_COUNT],
    /// The last `MOTOR_DELAY_MAX + 1` speed commands sent, newest last.
    sent: HistoryBuf<[f32; MOTOR_COUNT], { MOTOR_DELAY_MAX + 1 }>,
}

impl Default for MotorModel {
    fn default() -> Self {
        Self::new()
    }
}

impl MotorModel {
    /// Rotors stopped.
    pub fn new() -> Self {
        Self { omega_rad_s: [0.0; MOTOR_COUNT], sent: HistoryBuf::new() }
    }

    /// Rotors (and the delay line) at `speed` (fraction of ω_max) on all motors.
    pub fn set_all(&mut self, speed: f32, a: &Airframe) {
        let w = speed * a.omega_max_rad_s();
        self.omega_rad_s = [w; MOTOR_COUNT];
        self.sent.clear();
        for _ in 0..self.sent.capacity() {
            self.sent.write([speed; MOTOR_COUNT]);
        }
    }

    /// Record the command sent this period.
    pub fn sent(&mut self, speed_cmd: &[f32; MOTOR_COUNT]) {
        self.sent.write(*speed_cmd);
    }

    /// Advance the model by one period `dt_s` with the command sent `delay` periods before the last.
    pub fn propagate(&mut self, a: &Airframe, tau_s: f32, delay: usize, dt_s: f32) {
        let n = self.sent.len();
        // Before anything was sent the motors were stopped.
        let cmd = n
            .checked_sub(1 + delay.min(MOTOR_DELAY_MAX))
            .and_then(|i| self.sent.oldest_ordered().nth(i).copied())
            .unwrap_or([0.0; MOTOR_COUNT]);
        let decay = if tau_s > 0.0 { libm::expf(-dt_s / tau_s) } else { 0.0 };
        let w_max = a.omega_max_rad_s();
        for (w, c) in self.omega_rad_s.iter_mut().zip(cmd) {
            let w_cmd = clamp(c, 0.0, 1.0) * w_max;
            *w = w_cmd + (*w - w_cmd) * decay;
        }
    }

    /// Estimated rotor thrusts \[N\] (1.20).
    pub fn thrusts_n(&self, a: &Airframe) -> [f32; MOTOR_COUNT] {
        self.omega_rad_s.map(|w| a.k_f * w * w)
    }

    /// Estimated wrench (1.21).
    pub fn wrench(&self, a: &Airframe) -> Wrench {
        effect(&self.thrusts_n(a), a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::DT_S;

    #[test]
    fn reaches_63_percent_after_one_time_constant_and_honours_the_delay() {
        let a = Airframe::PAPER;
        let tau = 0.05;
        let mut m = MotorModel::new();
        m.sent(&[1.0; MOTOR_COUNT]);
        let steps = (tau / DT_S).round() as usize;
        for _ in 0..steps {
            m.propagate(&a, tau, 0, DT_S);
        }
        let frac = m.omega_rad_s[0] / a.omega_max_rad_s();
        assert!((frac - (1.0 - (-1.0_f32).exp())).abs() < 1e-3, "{frac}");

        let mut d = MotorModel::new();
        d.sent(&[1.0; MOTOR_COUNT]);
        d.propagate(&a, 0.0, 1, DT_S);
        assert_eq!(d.omega_rad_s[0], 0.0, "a one-period delay holds the old command");
        d.sent(&[1.0; MOTOR_COUNT]);
        d.propagate(&a, 0.0, 1, DT_S);
        assert!((d.omega_rad_s[0] - a.omega_max_rad_s()).abs() < 1e-3);
    }
}
