//! Wind at the vehicle and the payload: a steady mean plus seeded, deterministic turbulence.
//!
//! # Gust model
//! Each NED axis carries a first-order Gauss–Markov process, the form of the Dryden model's
//! longitudinal component (MIL-F-8785C; transfer function `σ √(2τ) / (1 + τ s)` on white noise):
//!
//! ```text
//!   g_{k+1} = a g_k + σ_i √(1 − a²) n_k,   a = exp(−Δt/τ),   n_k ~ N(0, 1)
//! ```
//!
//! integrated exactly at the control period (the wind is held over the plant's substeps), and
//! started from its stationary distribution (`g_0 = σ_i n`), so the statistics are the same from
//! t = 0 on. `σ_N = σ_E = σ` is the gust figure given on the command line (`--gust SPEED`, the
//! RMS of the gust velocity per horizontal axis) and `σ_D = GUST_VERTICAL_FRAC σ` (Dryden at low
//! altitude: `σ_w = 0.1 W₂₀` and `σ_u = σ_w / (0.177 + 0.000823 h)^0.4 ≈ 2 σ_w` near the ground).
//! The correlation time [`GUST_TAU_S`] puts the gust energy around and below the pendulum's
//! 0.35–0.9 Hz, where it excites the swing.
//!
//! The noise comes from its own SplitMix64 stream, seeded from the run's seed mixed with
//! [`GUST_SEED_SALT`]: the same seed gives the same gusts for every controller (a fair
//! comparison), independent of the sensor noise, and no draws happen without gusts.
//!
//! # Drag
//! The wind acts only through the plant's quadratic drag, which the paper's vehicle has not
//! (`c_DQ = c_DL = 0`). A run with wind or gusts therefore uses the sheet's drag figures
//! (`notes/math.md` §1.7: [`WIND_DRAG_VEHICLE`], [`WIND_DRAG_PAYLOAD`]) unless the plant already
//! has drag: see [`WindConfig::apply_drag`].

use nalgebra::Vector3;

use crate::plant::PlantParams;
use crate::sensors::SplitMix64;

/// Correlation time of the gusts \[s\].
pub const GUST_TAU_S: f64 = 2.0;
/// Vertical gust RMS as a fraction of the horizontal one.
pub const GUST_VERTICAL_FRAC: f64 = 0.5;
/// Mixed into the run's seed for the gust stream, so that it differs from the sensor noise's.
pub const GUST_SEED_SALT: u64 = 0x5749_4E44_4755_5354;
/// Vehicle drag `c_DQ` used when there is wind \[N/(m/s)²\] (sheet §1.7).
pub const WIND_DRAG_VEHICLE: f64 = 0.2;
/// Payload drag `c_DL` used when there is wind \[N/(m/s)²\] (sheet §1.7).
pub const WIND_DRAG_PAYLOAD: f64 = 0.05;

/// The wind of a run: steady mean and gust RMS. The default is still air.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct WindConfig {
    /// Steady wind, the velocity of the air \[m/s, NED\].
    pub mean_ned_m_s: [f64; 3],
    /// Gust RMS per horizontal axis, σ \[m/s\] (0: none).
    pub gust_m_s: f64,
}

impl WindConfig {
    /// Steady wind of `speed_m_s` blowing *from* `from_deg` (degrees from North, clockwise, as
    /// PX4's `SIM_WIND_DIR`), with gusts of RMS `gust_m_s`.
    pub fn from_speed_dir(speed_m_s: f64, from_deg: f64, gust_m_s: f64) -> Self {
        // The air moves toward the opposite of where it comes from.
        let to = (from_deg + 180.0).to_radians();
        Self { mean_ned_m_s: [speed_m_s * to.cos(), speed_m_s * to.sin(), 0.0], gust_m_s }
    }

    /// True for still air.
    pub fn is_calm(&self) -> bool {
        self.gust_m_s == 0.0 && self.mean_ned_m_s.iter().all(|&w| w == 0.0)
    }

    /// Check the figures; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !self.mean_ned_m_s.iter().all(|w| w.is_finite()) {
            return Err(format!("wind {:?}: must be finite", self.mean_ned_m_s));
        }
        if !(self.gust_m_s.is_finite() && self.gust_m_s >= 0.0) {
            return Err(format!("gust = {}: must be finite and >= 0", self.gust_m_s));
        }
        Ok(())
    }

    /// Give the plant the sheet's drag if there is wind and it has none, so that the wind acts.
    pub fn apply_drag(&self, plant: &mut PlantParams) {
        if !self.is_calm() && plant.drag_vehicle == 0.0 && plant.drag_payload == 0.0 {
            plant.drag_vehicle = WIND_DRAG_VEHICLE;
            plant.drag_payload = WIND_DRAG_PAYLOAD;
        }
    }
}

/// The wind of one run over time, sampled once per control period.
#[derive(Debug, Clone)]
pub struct Wind {
    cfg: WindConfig,
    rng: SplitMix64,
    gust_ned_m_s: Vector3<f64>,
    started: bool,
}

impl Wind {
    /// The wind of `cfg`, gusts seeded from the run's `seed`.
    pub fn new(cfg: WindConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: SplitMix64::new(seed ^ GUST_SEED_SALT),
            gust_ned_m_s: Vector3::zeros(),
            started: false,
        }
    }

    fn sigma(&self) -> Vector3<f64> {
        let s = self.cfg.gust_m_s;
        Vector3::new(s, s, GUST_VERTICAL_FRAC * s)
    }

    fn normal3(&mut self) -> Vector3<f64> {
        Vector3::new(self.rng.normal(), self.rng.normal(), self.rng.normal())
    }

    /// The wind for the next `dt_s` \[m/s, NED\]: the first call gives the start, each further
    /// call advances the gusts by `dt_s`.
    pub fn next(&mut self, dt_s: f64) -> Vector3<f64> {
        let mean = Vector3::from(self.cfg.mean_ned_m_s);
        if self.cfg.gust_m_s == 0.0 {
            return mean;
        }
        let sigma = self.sigma();
        if self.started {
            let a = (-dt_s / GUST_TAU_S).exp();
            let n = self.normal3();
            self.gust_ned_m_s = self.gust_ned_m_s * a + sigma.component_mul(&n) * (1.0 - a * a).sqrt();
        } else {
            self.gust_ned_m_s = sigma.component_mul(&self.normal3());
            self.started = true;
        }
        mean + self.gust_ned_m_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runner::PERIOD_S;

    #[test]
    fn calm_air_is_zero_and_steady_wind_is_its_mean_with_no_draws() {
        let mut w = Wind::new(WindConfig::default(), 3);
        assert!((0..10).all(|_| w.next(PERIOD_S) == Vector3::zeros()));
        let cfg = WindConfig::from_speed_dir(8.0, 270.0, 0.0);
        // From the West: the air moves East.
        assert!((cfg.mean_ned_m_s[0]).abs() < 1e-12 && (cfg.mean_ned_m_s[1] - 8.0).abs() < 1e-12);
        let mut w = Wind::new(cfg, 3);
        assert!((0..10).all(|_| w.next(PERIOD_S) == Vector3::from(cfg.mean_ned_m_s)));
    }

    #[test]
    fn gusts_have_the_stated_rms_and_correlation_time_and_repeat_with_the_seed() {
        let sigma = 2.0;
        let cfg = WindConfig { mean_ned_m_s: [1.0, 0.0, 0.0], gust_m_s: sigma };
        let mut w = Wind::new(cfg, 11);
        let n = 400_000;
        let g: Vec<Vector3<f64>> = (0..n).map(|_| w.next(PERIOD_S) - Vector3::x()).collect();
        let var = |i: usize| g.iter().map(|v| v[i] * v[i]).sum::<f64>() / n as f64;
        // 4000 s is 2000 correlation times: the sample variance is within a few percent.
        assert!((var(0).sqrt() - sigma).abs() < 0.08 * sigma, "north rms {}", var(0).sqrt());
        assert!((var(1).sqrt() - sigma).abs() < 0.08 * sigma, "east rms {}", var(1).sqrt());
        let down = GUST_VERTICAL_FRAC * sigma;
        assert!((var(2).sqrt() - down).abs() < 0.08 * down, "down rms {}", var(2).sqrt());
        // Autocorrelation at one τ: e^{-1}.
        let lag = (GUST_TAU_S / PERIOD_S).round() as usize;
        let cov = g.iter().zip(&g[lag..]).map(|(a, b)| a[0] * b[0]).sum::<f64>() / (n - lag) as f64;
        let rho = cov / var(0);
        assert!((rho - (-1.0_f64).exp()).abs() < 0.05, "rho(τ) {rho}");
        let mut a = Wind::new(cfg, 11);
        let mut b = Wind::new(cfg, 11);
        let mut c = Wind::new(cfg, 12);
        let sa: Vec<_> = (0..50).map(|_| a.next(PERIOD_S)).collect();
        assert_eq!(sa, (0..50).map(|_| b.next(PERIOD_S)).collect::<Vec<_>>());
        assert_ne!(sa, (0..50).map(|_| c.next(PERIOD_S)).collect::<Vec<_>>());
    }

    #[test]
    fn wind_brings_the_sheet_drag_unless_the_plant_has_its_own() {
        let mut p = PlantParams::default();
        WindConfig::default().apply_drag(&mut p);
        assert_eq!((p.drag_vehicle, p.drag_payload), (0.0, 0.0));
        WindConfig { gust_m_s: 1.0, ..Default::default() }.apply_drag(&mut p);
        assert_eq!((p.drag_vehicle, p.drag_payload), (WIND_DRAG_VEHICLE, WIND_DRAG_PAYLOAD));
        let mut own = PlantParams { drag_vehicle: 0.5, ..Default::default() };
        WindConfig::from_speed_dir(3.0, 0.0, 0.0).apply_drag(&mut own);
        assert_eq!((own.drag_vehicle, own.drag_payload), (0.5, 0.0));
        assert!(WindConfig { gust_m_s: -1.0, ..Default::default() }.validate().unwrap_err().contains("gust"));
    }
}
