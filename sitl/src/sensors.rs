//! The sensors between the plant and the core: ideal by default (the paper's assumption), with
//! options for white noise, constant bias, delay and dropout (the paper's future work).
//!
//! Noise comes from a seeded SplitMix64 generator and a Box–Muller transform, so the same seed
//! gives the same samples bit for bit.

use std::collections::VecDeque;

use nalgebra::{UnitQuaternion, Vector3};
use plumb_hal::{Instant, NavSample};

use crate::plant::{Plant, PlantInputs};

/// Sensor imperfections. All zero (the default) is the ideal sensor.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct SensorConfig {
    /// Position noise, 1σ \[m\].
    pub pos_noise_m: f64,
    /// Velocity noise, 1σ \[m/s\].
    pub vel_noise_m_s: f64,
    /// Attitude noise per axis, 1σ \[rad\].
    pub att_noise_rad: f64,
    /// Gyro noise, 1σ \[rad/s\].
    pub gyro_noise_rad_s: f64,
    /// Accelerometer noise, 1σ \[m/s²\].
    pub accel_noise_m_s2: f64,
    /// Constant gyro bias \[rad/s, FRD\].
    pub gyro_bias_rad_s: [f64; 3],
    /// Constant accelerometer bias \[m/s², FRD\].
    pub accel_bias_m_s2: [f64; 3],
    /// Delay of every sample, in control periods.
    pub delay_steps: usize,
    /// Probability that a period's sample is lost (the core then gets the previous one).
    pub dropout_prob: f64,
}

impl SensorConfig {
    /// A preset with the noise of a good small-drone IMU and GNSS/RTK position.
    pub fn realistic() -> Self {
        Self {
            pos_noise_m: 0.02,
            vel_noise_m_s: 0.02,
            att_noise_rad: 0.002,
            gyro_noise_rad_s: 0.005,
            accel_noise_m_s2: 0.05,
            gyro_bias_rad_s: [0.002, -0.001, 0.0005],
            accel_bias_m_s2: [0.02, -0.01, 0.03],
            delay_steps: 0,
            dropout_prob: 0.0,
        }
    }

    /// Check the figures; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let nonneg = [
            ("pos_noise_m", self.pos_noise_m),
            ("vel_noise_m_s", self.vel_noise_m_s),
            ("att_noise_rad", self.att_noise_rad),
            ("gyro_noise_rad_s", self.gyro_noise_rad_s),
            ("accel_noise_m_s2", self.accel_noise_m_s2),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("sensor {name} = {v}: must be finite and >= 0"));
            }
        }
        if !(0.0..=1.0).contains(&self.dropout_prob) {
            return Err(format!("sensor dropout_prob = {}: must be in [0, 1]", self.dropout_prob));
        }
        if self.delay_steps > MAX_DELAY_STEPS {
            return Err(format!("sensor delay_steps = {}: at most {MAX_DELAY_STEPS}", self.delay_steps));
        }
        Ok(())
    }
}

/// Longest sensor delay \[periods\]: the core refuses samples older than `NAV_TIMEOUT_US`
/// (three periods), so a longer delay would only freeze it.
pub const MAX_DELAY_STEPS: usize =
    (plumb_firmware::flight::NAV_TIMEOUT_US / plumb_firmware::timing::PERIOD_US) as usize;

/// SplitMix64 (Steele, Lea, Flood 2014): small, fast, and good enough for sensor noise.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// Seeded generator.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// The sensor model of one run.
#[derive(Debug, Clone)]
pub struct Sensors {
    cfg: SensorConfig,
    rng: SplitMix64,
    queue: VecDeque<NavSample>,
    last: Option<NavSample>,
}

impl Sensors {
    /// A sensor model with this configuration and seed.
    pub fn new(cfg: SensorConfig, seed: u64) -> Self {
        Self { cfg, rng: SplitMix64::new(seed), queue: VecDeque::new(), last: None }
    }

    fn noise3(&mut self, sigma: f64) -> Vector3<f64> {
        if sigma == 0.0 {
            return Vector3::zeros();
        }
        Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal()) * sigma
    }

    /// The sample the core receives at `now`, from the plant's state with inputs `u` applied.
    /// `on_ground`: the vehicle rests on the ground, so the accelerometer reads the contact
    /// force (`-g` on body z when level) instead of the free acceleration.
    pub fn sample(&mut self, plant: &Plant, u: &PlantInputs, now: Instant, on_ground: bool) -> NavSample {
        let s = &plant.state;
        let mut acc = plant.accelerations(u);
        if on_ground {
            let g_ned = plant.params.gravity_m_s2 * Vector3::z();
            acc.specific_force_frd_m_s2 = s.q_frd_to_ned.inverse() * (-g_ned);
        }
        let c = self.cfg;
        let pos = s.pos_ned_m + self.noise3(c.pos_noise_m);
        let vel = s.vel_ned_m_s + self.noise3(c.vel_noise_m_s);
        let att_err = self.noise3(c.att_noise_rad);
        let q = s.q_frd_to_ned * UnitQuaternion::from_scaled_axis(att_err);
        let gyro = s.omega_frd_rad_s + Vector3::from(c.gyro_bias_rad_s) + self.noise3(c.gyro_noise_rad_s);
        let accel =
            acc.specific_force_frd_m_s2 + Vector3::from(c.accel_bias_m_s2) + self.noise3(c.accel_noise_m_s2);
        let fresh = NavSample {
            t_valid: now,
            pos_ned_m: pos.cast::<f32>(),
            vel_ned_m_s: vel.cast::<f32>(),
            q_frd_to_ned: UnitQuaternion::new_normalize(q.into_inner().cast::<f32>()),
            gyro_frd_rad_s: gyro.cast::<f32>(),
            accel_frd_m_s2: accel.cast::<f32>(),
        };
        self.queue.push_back(fresh);
        let delayed = if self.queue.len() > c.delay_steps { self.queue.pop_front() } else { None };
        let dropped = c.dropout_prob > 0.0 && self.rng.uniform() <= c.dropout_prob;
        let out = match (delayed, dropped, self.last) {
            (Some(d), false, _) => d,
            (_, _, Some(prev)) => prev,
            // Nothing delivered yet: the oldest sample queued (a board would wait for it).
            (d, _, None) => d.or_else(|| self.queue.front().copied()).unwrap_or(fresh),
        };
        self.last = Some(out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_generator_has_zero_mean_and_unit_variance_and_repeats_with_the_seed() {
        let mut r = SplitMix64::new(7);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.02, "mean {mean} var {var}");
        let mut r2 = SplitMix64::new(7);
        assert_eq!(xs[..10], (0..10).map(|_| r2.normal()).collect::<Vec<_>>()[..]);
    }

    #[test]
    fn bad_configs_are_refused_with_the_field_name() {
        let c = SensorConfig { dropout_prob: 1.5, ..Default::default() };
        assert!(c.validate().unwrap_err().contains("dropout_prob"));
        let c = SensorConfig { gyro_noise_rad_s: -1.0, ..Default::default() };
        assert!(c.validate().unwrap_err().contains("gyro_noise_rad_s"));
        assert!(SensorConfig::realistic().validate().is_ok());
    }
}
