//! Second-order command filter with magnitude, rate and derivative output, and the
//! compensation signal of command-filtered backstepping.
//!
//! Replaces eq. 47–48 of the paper ("Sparse Online Gaussian Process Adaptive Control of Unmanned
//! Aerial Vehicle with Slung Payload") with equation (2.1) of the Plumb equation sheet:
//!
//! ```text
//! (2.1)  q̇1 = q2
//!        q̇2 = 2 ζ ω_n \[ S_R( (ω_n / (2ζ)) (S_M(x_c^0) − q1) ) − q2 \]
//!        outputs: x_c = q1,  ẋ_c = q2
//! ```
//!
//! `S_M` clamps to `±mag_limit` and `S_R` to `±rate_limit`. Without active limits the filter is
//! `ω_n² / (s² + 2ζω_n s + ω_n²)` with unit DC gain.
//!
//! What is wrong in the paper: eq. 48 repeats the output vector `[x_c, ẋ_c]` on its left-hand
//! side; it must be the state derivative `[q̇1, q̇2]` (eq. 47 is the output map). The paper's
//! `ω_n² / (2ξω_n)` is `ω_n / (2ζ)`, and its damping symbol ξ collides with other states, so here the
//! damping ratio is `zeta` and ξ is kept for the compensation signal.
//!
//! The compensation signal [`Compensator3`] is (2.2) of the sheet (Farrell, Polycarpou, Sharma,
//! Dong, "Command filtered backstepping", IEEE TAC 2009):
//!
//! ```text
//! (2.2)  ξ̇ = −K ξ + g (x_c − x_c^0)
//! (2.3)  z̄ = z − ξ        (compensated tracking error, formed by the caller)
//! ```
//!
//! Units: the filter is unit-agnostic. `x_raw`, `value` and `mag_limit` share the unit of the
//! command (`u`, e.g. rad or m/s); `rate` and `rate_limit` are in `u/s`; `wn_rad_s` is in rad/s,
//! `zeta` is dimensionless and `dt_s` is in seconds.
//!
//! Numerics: no function here panics. Non-finite inputs hold the state (see [`CommandFilter::step`]
//! and [`Compensator3::step`]), so NaN never enters the state.

use nalgebra::Vector3;

// `sat` cannot panic (`f32::clamp` panics on NaN bounds) and is compare and select, not calls.
use crate::math::sat;

/// Largest `ω_n h` (h = sub-step length) accepted by [`FilterConfig::validate_for_dt`]: the sheet's
/// accuracy bound for semi-implicit Euler (§2.1).
pub const MAX_WN_SUBSTEP: f32 = 0.1;

/// Parameters of one command filter (2.1).
#[derive(Clone, Copy, Debug)]
pub struct FilterConfig {
    /// Natural frequency ω_n \[rad/s\]; finite and > 0.
    pub wn_rad_s: f32,
    /// Damping ratio ζ \[-\]; finite and > 0. Use ζ ≥ 0.9 so that the unclamped response stays
    /// inside `mag_limit` (the output is clamped anyway).
    pub zeta: f32,
    /// Magnitude limit M of `S_M` \[u\]; > 0, may be `f32::INFINITY`.
    pub mag_limit: f32,
    /// Rate limit R of `S_R` \[u/s\]; > 0, may be `f32::INFINITY`.
    pub rate_limit: f32,
    /// Semi-implicit Euler sub-steps per control period; ≥ 1.
    pub substeps: u8,
}

/// Why a [`FilterConfig`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterConfigError {
    /// `wn_rad_s` is not finite and positive.
    NaturalFrequency,
    /// `zeta` is not finite and positive.
    Damping,
    /// `mag_limit` is not positive (NaN or ≤ 0).
    MagLimit,
    /// `rate_limit` is not positive (NaN or ≤ 0).
    RateLimit,
    /// `substeps` is 0.
    Substeps,
    /// `dt_s` is not finite and positive, or `ω_n dt_s / substeps` exceeds [`MAX_WN_SUBSTEP`].
    StepTooCoarse,
}

impl FilterConfig {
    /// The fewest sub-steps that keep `ω_n h ≤ MAX_WN_SUBSTEP` over a control period `dt_s` \[s\]
    /// (1 to 255).
    pub fn substeps_for(wn_rad_s: f32, dt_s: f32) -> u8 {
        libm::ceilf(wn_rad_s * dt_s / MAX_WN_SUBSTEP).max(1.0).min(f32::from(u8::MAX)) as u8
    }

    /// Checks the ranges documented on the fields.
    pub fn validate(&self) -> Result<(), FilterConfigError> {
        if !(self.wn_rad_s.is_finite() && self.wn_rad_s > 0.0) {
            return Err(FilterConfigError::NaturalFrequency);
        }
        if !(self.zeta.is_finite() && self.zeta > 0.0) {
            return Err(FilterConfigError::Damping);
        }
        // NaN is rejected explicitly; +inf is allowed (limit off).
        if self.mag_limit.is_nan() || self.mag_limit <= 0.0 {
            return Err(FilterConfigError::MagLimit);
        }
        if self.rate_limit.is_nan() || self.rate_limit <= 0.0 {
            return Err(FilterConfigError::RateLimit);
        }
        if self.substeps == 0 {
            return Err(FilterConfigError::Substeps);
        }
        Ok(())
    }

    /// [`validate`](Self::validate), plus the sheet's discretisation bound
    /// `ω_n · dt_s / substeps ≤ MAX_WN_SUBSTEP` for a control period `dt_s` \[s\].
    pub fn validate_for_dt(&self, dt_s: f32) -> Result<(), FilterConfigError> {
        self.validate()?;
        let h_s = dt_s / f32::from(self.substeps);
        if !(h_s.is_finite() && h_s > 0.0 && self.wn_rad_s * h_s <= MAX_WN_SUBSTEP) {
            return Err(FilterConfigError::StepTooCoarse);
        }
        Ok(())
    }
}

/// Output of one [`CommandFilter::step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Filtered {
    /// Filtered command x_c = q1 \[u\], always within `±mag_limit`.
    pub value: f32,
    /// Its derivative ẋ_c = q2 \[u/s\], always within `±rate_limit`.
    pub rate: f32,
    /// The raw input after the magnitude limit, `S_M(x_c^0)` \[u\]. Equal to `value` when the
    /// input was not finite (so a compensation drive `x_c − raw` is then zero).
    pub raw: f32,
}

/// One command filter (2.1): state `q1` \[u\] and `q2` \[u/s\].
#[derive(Clone, Copy, Debug, Default)]
pub struct CommandFilter {
    q1: f32,
    q2: f32,
}

impl CommandFilter {
    /// A filter at rest at `x0` \[u\]: `q1 = x0`, `q2 = 0` (sheet §2.1). A non-finite `x0` starts
    /// at 0.
    pub fn new(x0: f32) -> Self {
        let mut f = Self::default();
        f.reset(x0);
        f
    }

    /// Puts the filter at rest at `x0` \[u\] (`q2 = 0`); a non-finite `x0` resets to 0.
    pub fn reset(&mut self, x0: f32) {
        self.q1 = if x0.is_finite() { x0 } else { 0.0 };
        self.q2 = 0.0;
    }

    /// Current filtered value `q1` \[u\] (the state; within `±mag_limit` after any valid step).
    pub fn value(&self) -> f32 {
        self.q1
    }

    /// Current rate `q2` \[u/s\] (the state; within `±rate_limit` after any valid step).
    pub fn rate(&self) -> f32 {
        self.q2
    }

    /// Current state as an output, limited to `cfg`.
    fn output(&self, cfg: &FilterConfig, raw: Option<f32>) -> Filtered {
        let value = sat(self.q1, cfg.mag_limit);
        Filtered { value, rate: sat(self.q2, cfg.rate_limit), raw: raw.unwrap_or(value) }
    }

    /// Advances (2.1) by one control period `dt_s` \[s\] for the raw command `x_raw` \[u\] (the
    /// paper's `x_d`, the sheet's `x_c^0`), held constant over the period.
    ///
    /// The period is split into `cfg.substeps` semi-implicit Euler sub-steps `h = dt_s/substeps`:
    /// `q2` first, then `q1` with the new `q2`. Guards, applied every sub-step: `q2` is clamped to
    /// `±rate_limit` (needed when `2ζω_n h > 1`), and `q1` to `±mag_limit`; when `q1` is pinned at
    /// the limit, an outward `q2` is zeroed so the rate output matches the held value.
    ///
    /// Non-finite input: if `x_raw` or `dt_s` is not finite (or `dt_s ≤ 0`), or `cfg` fails
    /// [`FilterConfig::validate`], the state is held and the current state is returned
    /// (`raw = value`). If the update would overflow (possible only with infinite limits and
    /// inputs near `f32::MAX`), the state is held likewise. NaN is never stored.
    pub fn step(&mut self, x_raw: f32, cfg: &FilterConfig, dt_s: f32) -> Filtered {
        if !(x_raw.is_finite() && dt_s.is_finite() && dt_s > 0.0) || cfg.validate().is_err() {
            return self.output(cfg, None);
        }
        let n = cfg.substeps;
        let h_s = dt_s / f32::from(n);
        let raw = sat(x_raw, cfg.mag_limit);
        let two_zeta_wn = 2.0 * cfg.zeta * cfg.wn_rad_s; // [1/s]
        let k_per_s = cfg.wn_rad_s / (2.0 * cfg.zeta); // ω_n²/(2ζω_n) [1/s]
        let (mut q1, mut q2) = (self.q1, self.q2);
        for _ in 0..n {
            // ±inf is handled by `sat`; NaN cannot arise here because q1, raw and the gains are
            // finite. Each unclamped update is checked before `sat`, which would map NaN to −a.
            let rate_demand = sat(k_per_s * (raw - q1), cfg.rate_limit);
            let q2_next = q2 + h_s * two_zeta_wn * (rate_demand - q2);
            if !q2_next.is_finite() {
                return self.output(cfg, None);
            }
            q2 = sat(q2_next, cfg.rate_limit);
            let q1_next = q1 + h_s * q2;
            if !q1_next.is_finite() {
                return self.output(cfg, None);
            }
            q1 = sat(q1_next, cfg.mag_limit);
            if q1 != q1_next && q2 * q1 > 0.0 {
                // Pinned at ±M: keep only an inward rate.
                q2 = 0.0;
            }
        }
        self.q1 = q1;
        self.q2 = q2;
        self.output(cfg, Some(raw))
    }
}

/// Output of one [`CommandFilter3::step`], per axis as in [`Filtered`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Filtered3 {
    /// Filtered commands x_c \[u\].
    pub value: Vector3<f32>,
    /// Their derivatives ẋ_c \[u/s\].
    pub rate: Vector3<f32>,
    /// Magnitude-limited raw inputs `S_M(x_c^0)` \[u\].
    pub raw: Vector3<f32>,
}

/// Three independent command filters (2.1), one per axis, each with its own [`FilterConfig`].
#[derive(Clone, Copy, Debug, Default)]
pub struct CommandFilter3 {
    axes: [CommandFilter; 3],
}

impl CommandFilter3 {
    /// Three filters at rest at `x0` \[u\].
    pub fn new(x0: Vector3<f32>) -> Self {
        Self { axes: [CommandFilter::new(x0.x), CommandFilter::new(x0.y), CommandFilter::new(x0.z)] }
    }

    /// Puts all three filters at rest at `x0` \[u\].
    // Not inlined: five callers (the laws' engage and rebuild, the navigator's shaper; issue 10).
    #[inline(never)]
    pub fn reset(&mut self, x0: Vector3<f32>) {
        for (f, &x) in self.axes.iter_mut().zip(x0.iter()) {
            f.reset(x);
        }
    }

    /// Current filtered values `q1` \[u\], per axis ([`CommandFilter::value`]).
    pub fn value(&self) -> Vector3<f32> {
        Vector3::new(self.axes[0].q1, self.axes[1].q1, self.axes[2].q1)
    }

    /// Current rates `q2` \[u/s\], per axis ([`CommandFilter::rate`]).
    pub fn rate(&self) -> Vector3<f32> {
        Vector3::new(self.axes[0].q2, self.axes[1].q2, self.axes[2].q2)
    }

    /// [`CommandFilter::step`] on each axis `i` with `cfg[i]`, over one period `dt_s` \[s\].
    pub fn step(&mut self, x_raw: &Vector3<f32>, cfg: &[FilterConfig; 3], dt_s: f32) -> Filtered3 {
        let [a0, a1, a2] = &mut self.axes;
        let [c0, c1, c2] = cfg;
        let o = [a0.step(x_raw.x, c0, dt_s), a1.step(x_raw.y, c1, dt_s), a2.step(x_raw.z, c2, dt_s)];
        Filtered3 {
            value: Vector3::new(o[0].value, o[1].value, o[2].value),
            rate: Vector3::new(o[0].rate, o[1].rate, o[2].rate),
            raw: Vector3::new(o[0].raw, o[1].raw, o[2].raw),
        }
    }
}

/// Compensation signal ξ of command-filtered backstepping, (2.2), for three axes:
/// `ξ̇ = −K ξ + u` with the drive `u = g (x_c − x_c^0)` formed by the caller.
///
/// The caller subtracts ξ from the tracking error, `z̄ = z − ξ` (2.3). ξ has the unit of the
/// tracking error z; K is in 1/s; the drive in (unit of z)/s.
#[derive(Clone, Copy, Debug, Default)]
pub struct Compensator3 {
    xi: Vector3<f32>,
}

impl Compensator3 {
    /// ξ = 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets ξ back to 0.
    pub fn reset(&mut self) {
        self.xi = Vector3::zeros();
    }

    /// Current ξ.
    pub fn xi(&self) -> Vector3<f32> {
        self.xi
    }

    /// Advances (2.2) by `dt_s` \[s\], exactly for a drive held constant over the period:
    /// `ξ ← e^{−K dt} ξ + (1 − e^{−K dt})/K · u`, with the K → 0 limit `ξ ← ξ + dt · u`.
    ///
    /// `k_per_s` is the per-axis gain K \[1/s\]; negative values are treated as 0 (a negative K
    /// would make ξ grow without bound). An axis whose K or drive is not finite holds its ξ, as
    /// does every axis when `dt_s` is not finite and positive, or when the update would overflow.
    /// Returns the new ξ.
    pub fn step(&mut self, k_per_s: &Vector3<f32>, drive: &Vector3<f32>, dt_s: f32) -> Vector3<f32> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return self.xi;
        }
        for ((xi, &k), &u) in self.xi.iter_mut().zip(k_per_s.iter()).zip(drive.iter()) {
            let k = crate::math::fmax(k, 0.0);
            if !(k.is_finite() && u.is_finite()) {
                continue;
            }
            let x = k * dt_s;
            let decay = libm::expf(-x);
            // (1 − e^{−x})/K: expm1 keeps it accurate for small x; the series covers K → 0.
            let gain_s = if x > 1.0e-6 { -libm::expm1f(-x) / k } else { dt_s * (1.0 - 0.5 * x) };
            let next = decay * *xi + gain_s * u;
            if next.is_finite() {
                *xi = next;
            }
        }
        self.xi
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use crate::timing::DT_S;
    use proptest::prelude::*;
    use std::vec::Vec;

    /// Step amplitude small enough that no limit of [`linear_cfg`] is reached.
    const SMALL_STEP: f32 = 0.1;
    /// Natural frequency of the step tests \[rad/s\]: slow enough that 100 Hz samples resolve the
    /// settling time to about 1 %.
    const STEP_WN_RAD_S: f32 = 5.0;

    fn linear_cfg(zeta: f32) -> FilterConfig {
        FilterConfig {
            wn_rad_s: STEP_WN_RAD_S,
            zeta,
            mag_limit: 10.0 * SMALL_STEP,
            rate_limit: 100.0 * SMALL_STEP * STEP_WN_RAD_S,
            substeps: 4,
        }
    }

    /// Response of a filter at rest at 0 to a step of `amp`, sampled every DT_S for `t_end_s`.
    fn step_response(cfg: &FilterConfig, amp: f32, t_end_s: f32) -> Vec<Filtered> {
        let mut f = CommandFilter::new(0.0);
        let n = (t_end_s / DT_S) as usize;
        (0..n).map(|_| f.step(amp, cfg, DT_S)).collect()
    }

    fn analytic_overshoot_pct(zeta: f64) -> f64 {
        100.0 * (-core::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
    }

    /// Continuous unit-step response of ω_n²/(s² + 2ζω_n s + ω_n²), ζ < 1.
    fn analytic_step(zeta: f64, wn: f64, t: f64) -> f64 {
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
    }

    /// Exact 2 % settling time of the continuous response, by a fine scan (f64).
    fn analytic_settling_s(zeta: f64, wn: f64) -> f64 {
        let dt = 1.0e-5;
        let mut last_out = 0.0;
        let mut t = 0.0;
        while t < 20.0 / (zeta * wn) {
            if (analytic_step(zeta, wn, t) - 1.0).abs() > 0.02 {
                last_out = t;
            }
            t += dt;
        }
        last_out
    }

    /// 2 % settling time of a sampled response: first sample after the last one outside the band.
    fn measured_settling_s(y: &[f32], target: f32) -> f32 {
        let last_out = y.iter().rposition(|v| (v - target).abs() > 0.02 * target.abs()).map_or(0, |i| i + 1);
        (last_out + 1) as f32 * DT_S
    }

    fn check_second_order_step(zeta: f32) {
        let cfg = linear_cfg(zeta);
        let y: Vec<f32> = step_response(&cfg, SMALL_STEP, 8.0).iter().map(|o| o.value).collect();
        let peak = y.iter().copied().fold(f32::MIN, f32::max);
        let os_pct = f64::from(100.0 * (peak - SMALL_STEP) / SMALL_STEP);
        let os_ref = analytic_overshoot_pct(f64::from(zeta));
        assert!(
            (os_pct - os_ref).abs() < 1.0,
            "zeta {zeta}: overshoot {os_pct:.3} % vs analytic {os_ref:.3} %"
        );
        let ts = f64::from(measured_settling_s(&y, SMALL_STEP));
        let ts_ref = analytic_settling_s(f64::from(zeta), f64::from(STEP_WN_RAD_S));
        assert!(
            (ts - ts_ref).abs() < 0.05 * ts_ref,
            "zeta {zeta}: settling {ts:.3} s vs exact continuous {ts_ref:.3} s"
        );
        // Envelope estimate −ln(0.02 √(1−ζ²))/(ζ ω_n), the usual textbook figure.
        let z = f64::from(zeta);
        let ts_env = -(0.02 * (1.0 - z * z).sqrt()).ln() / (z * f64::from(STEP_WN_RAD_S));
        assert!(
            (ts - ts_env).abs() < 0.15 * ts_env,
            "zeta {zeta}: settling {ts:.3} s vs envelope {ts_env:.3} s"
        );
        let last = *y.last().unwrap_or(&0.0);
        assert!((last - SMALL_STEP).abs() < 1.0e-5 * SMALL_STEP, "DC gain: {last}");
        std::println!(
            "zeta {zeta}: overshoot {os_pct:.3} % (analytic {os_ref:.3} %), settling {ts:.3} s \
             (exact {ts_ref:.3} s, envelope {ts_env:.3} s)"
        );
    }

    #[test]
    fn small_step_overshoot_and_settling_match_second_order_zeta_0_5() {
        check_second_order_step(0.5);
    }

    #[test]
    fn small_step_overshoot_and_settling_match_second_order_zeta_0_7() {
        check_second_order_step(0.7);
    }

    #[test]
    fn small_step_has_unit_dc_gain() {
        for amp in [SMALL_STEP, -SMALL_STEP, 0.5 * SMALL_STEP] {
            let y = step_response(&linear_cfg(0.9), amp, 10.0);
            let last = y[y.len() - 1];
            assert!((last.value - amp).abs() < 1.0e-6, "{last:?}");
            assert!(last.rate.abs() < 1.0e-6, "{last:?}");
        }
    }

    #[test]
    fn no_overshoot_for_zeta_at_least_one() {
        for zeta in [1.0, 1.5, 3.0] {
            for substeps in [1, 4] {
                let cfg = FilterConfig { substeps, ..linear_cfg(zeta) };
                let y = step_response(&cfg, SMALL_STEP, 20.0);
                let peak = y.iter().map(|o| o.value).fold(f32::MIN, f32::max);
                assert!(peak <= SMALL_STEP * (1.0 + 1.0e-6), "zeta {zeta}, substeps {substeps}: peak {peak}");
                assert!((y[y.len() - 1].value - SMALL_STEP).abs() < 1.0e-5);
            }
        }
    }

    #[test]
    fn rate_output_is_derivative_of_value() {
        let cfg = FilterConfig { wn_rad_s: 12.0, zeta: 0.9, mag_limit: 0.5, rate_limit: 1.0, substeps: 4 };
        let mut f = CommandFilter::new(0.0);
        let n = (6.0 / DT_S) as usize;
        let out: Vec<Filtered> = (0..n)
            .map(|k| {
                let t = k as f32 * DT_S;
                // A sine, then a large step that drives both limits.
                let x = if t < 3.0 { 0.3 * libm::sinf(2.0 * t) } else { 2.0 };
                f.step(x, &cfg, DT_S)
            })
            .collect();
        let peak_rate = out.iter().map(|o| o.rate.abs()).fold(0.0, f32::max);
        // Over one period, q1 integrates q2: Δvalue/dt ≈ mean of the rates at both ends (the
        // trapezoid error peaks at the input step, where q̇2 jumps).
        for k in 1..n {
            let diff = (out[k].value - out[k - 1].value) / DT_S;
            let mean_rate = 0.5 * (out[k].rate + out[k - 1].rate);
            assert!(
                (diff - mean_rate).abs() < 0.02 * peak_rate,
                "k {k}: finite difference {diff} vs rate {mean_rate}"
            );
        }
    }

    #[test]
    fn rate_limit_turns_large_step_into_ramp() {
        let cfg = FilterConfig {
            wn_rad_s: 12.0,
            zeta: 0.9,
            mag_limit: f32::INFINITY,
            rate_limit: 0.5,
            substeps: 4,
        };
        let target = 2.0;
        let out = step_response(&cfg, target, 6.0);
        // Ramp phase: after the rate transient (a few 1/(2ζω_n)) and before the approach, which
        // starts when (ω_n/2ζ)(target − q1) < R, i.e. about 2ζR/ω_n before the target.
        let k0 = (0.5 / DT_S) as usize;
        let k1 = (3.0 / DT_S) as usize;
        let slope = (out[k1].value - out[k0].value) / ((k1 - k0) as f32 * DT_S);
        assert!((slope - cfg.rate_limit).abs() < 1.0e-3 * cfg.rate_limit, "slope {slope}");
        for o in &out[k0..=k1] {
            assert!((o.rate - cfg.rate_limit).abs() < 1.0e-4, "{o:?}");
        }
        assert!(out.iter().all(|o| o.rate <= cfg.rate_limit));
        assert!((out[out.len() - 1].value - target).abs() < 1.0e-4);
    }

    #[test]
    fn magnitude_limit_caps_value_and_raw() {
        // ζ = 0.3: the unclamped response would overshoot M by about 37 %.
        let cfg = linear_cfg(0.3);
        let out = step_response(&cfg, 5.0 * cfg.mag_limit, 10.0);
        assert!(out.iter().all(|o| o.value.abs() <= cfg.mag_limit));
        assert!(out.iter().all(|o| o.raw == cfg.mag_limit));
        assert!((out[out.len() - 1].value - cfg.mag_limit).abs() < 1.0e-5);
    }

    #[test]
    fn nan_input_holds_state() {
        let cfg = linear_cfg(0.7);
        let mut f = CommandFilter::new(0.0);
        let mut last = f.step(SMALL_STEP, &cfg, DT_S);
        for _ in 0..10 {
            last = f.step(SMALL_STEP, &cfg, DT_S);
        }
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let held = f.step(bad, &cfg, DT_S);
            assert_eq!(held.value, last.value);
            assert_eq!(held.rate, last.rate);
            assert_eq!(held.raw, held.value);
        }
        let held = f.step(SMALL_STEP, &cfg, f32::NAN);
        assert_eq!(held.value, last.value);
        // The filter resumes from the held state.
        let next = f.step(SMALL_STEP, &cfg, DT_S);
        assert!(next.value.is_finite() && next.value != last.value);
    }

    #[test]
    fn invalid_config_never_stores_nan() {
        let bad = FilterConfig { wn_rad_s: f32::NAN, ..linear_cfg(0.7) };
        let mut f = CommandFilter::new(0.2);
        let o = f.step(1.0, &bad, DT_S);
        assert_eq!(o.value, 0.2);
        assert_eq!(o.rate, 0.0);
        assert!(bad.validate().is_err());
    }

    #[test]
    fn validate_checks_ranges() {
        let good = linear_cfg(0.9);
        assert_eq!(good.validate(), Ok(()));
        let unlimited = FilterConfig { mag_limit: f32::INFINITY, rate_limit: f32::INFINITY, ..good };
        assert_eq!(unlimited.validate(), Ok(()));
        let cases = [
            (FilterConfig { wn_rad_s: 0.0, ..good }, FilterConfigError::NaturalFrequency),
            (FilterConfig { wn_rad_s: f32::INFINITY, ..good }, FilterConfigError::NaturalFrequency),
            (FilterConfig { zeta: -1.0, ..good }, FilterConfigError::Damping),
            (FilterConfig { zeta: f32::NAN, ..good }, FilterConfigError::Damping),
            (FilterConfig { mag_limit: 0.0, ..good }, FilterConfigError::MagLimit),
            (FilterConfig { mag_limit: f32::NAN, ..good }, FilterConfigError::MagLimit),
            (FilterConfig { rate_limit: -2.0, ..good }, FilterConfigError::RateLimit),
            (FilterConfig { substeps: 0, ..good }, FilterConfigError::Substeps),
        ];
        for (cfg, err) in cases {
            assert_eq!(cfg.validate(), Err(err), "{cfg:?}");
        }
        // ω_n h = 5 · DT_S / 4 is fine; 60 rad/s in one sub-step is not.
        assert_eq!(good.validate_for_dt(DT_S), Ok(()));
        let coarse = FilterConfig { wn_rad_s: 60.0, substeps: 1, ..good };
        assert_eq!(coarse.validate_for_dt(DT_S), Err(FilterConfigError::StepTooCoarse));
        assert_eq!(good.validate_for_dt(-DT_S), Err(FilterConfigError::StepTooCoarse));
    }

    #[test]
    fn three_axis_filter_uses_each_axis_config() {
        let cfg = [
            linear_cfg(0.9),
            FilterConfig { rate_limit: 0.2, ..linear_cfg(0.9) },
            FilterConfig { mag_limit: 0.05, ..linear_cfg(0.9) },
        ];
        let mut f3 = CommandFilter3::new(Vector3::zeros());
        let mut singles = [CommandFilter::new(0.0), CommandFilter::new(0.0), CommandFilter::new(0.0)];
        let x = Vector3::new(SMALL_STEP, 2.0 * SMALL_STEP, -SMALL_STEP);
        for _ in 0..200 {
            let o3 = f3.step(&x, &cfg, DT_S);
            for i in 0..3 {
                let o = singles[i].step(x[i], &cfg[i], DT_S);
                assert_eq!(o3.value[i], o.value);
                assert_eq!(o3.rate[i], o.rate);
                assert_eq!(o3.raw[i], o.raw);
            }
        }
        for (i, f) in singles.iter().enumerate() {
            assert_eq!(f3.value()[i], f.value());
            assert_eq!(f3.rate()[i], f.rate());
        }
        let x0 = Vector3::new(0.5, -0.2, 0.03);
        f3.reset(x0);
        assert_eq!((f3.value(), f3.rate()), (x0, Vector3::zeros()));
        let o = f3.step(&x0, &cfg, DT_S);
        assert_eq!(o.rate, Vector3::zeros());
        assert_eq!(o.value, x0);
    }

    #[test]
    fn compensator_decays_exponentially_without_drive() {
        let k = Vector3::new(0.5, 2.0, 8.0);
        let mut c = Compensator3::new();
        // Load ξ = u · 1 s through the K = 0 (pure integrator) limit.
        c.step(&Vector3::zeros(), &Vector3::new(1.0, -2.0, 3.0), 1.0);
        let xi0 = c.xi();
        let n = 150;
        for _ in 0..n {
            c.step(&k, &Vector3::zeros(), DT_S);
        }
        let t = n as f32 * DT_S;
        for i in 0..3 {
            let expected = xi0[i] * libm::expf(-k[i] * t);
            assert!(
                (c.xi()[i] - expected).abs() < 1.0e-5 * xi0[i].abs(),
                "axis {i}: {} vs {expected}",
                c.xi()[i]
            );
        }
        c.reset();
        assert_eq!(c.xi(), Vector3::zeros());
    }

    #[test]
    fn compensator_settles_at_drive_over_k() {
        let k = Vector3::new(1.0, 4.0, 10.0);
        let u = Vector3::new(0.3, -1.2, 2.0);
        let mut c = Compensator3::new();
        let n = (2.0 / DT_S) as usize;
        for _ in 0..n {
            c.step(&k, &u, DT_S);
        }
        // Exact for a held drive: ξ(t) = u/K (1 − e^{−Kt}).
        let t = n as f32 * DT_S;
        for i in 0..3 {
            let exact = u[i] / k[i] * (1.0 - libm::expf(-k[i] * t));
            assert!((c.xi()[i] - exact).abs() < 1.0e-5, "axis {i}");
        }
        for _ in 0..(20.0 / DT_S) as usize {
            c.step(&k, &u, DT_S);
        }
        for i in 0..3 {
            assert!((c.xi()[i] - u[i] / k[i]).abs() < 1.0e-5, "axis {i}");
        }
    }

    #[test]
    fn compensator_with_zero_gain_integrates_and_ignores_nan() {
        let mut c = Compensator3::new();
        let u = Vector3::new(1.0, -1.0, 0.5);
        let n = 100;
        for _ in 0..n {
            c.step(&Vector3::zeros(), &u, DT_S);
        }
        let t = n as f32 * DT_S;
        assert!((c.xi() - u * t).norm() < 1.0e-5);
        let before = c.xi();
        c.step(&Vector3::new(f32::NAN, 1.0, 1.0), &Vector3::new(0.0, f32::NAN, 0.0), DT_S);
        assert_eq!(c.xi()[0], before[0]);
        assert_eq!(c.xi()[1], before[1]);
        assert!(c.xi()[2].is_finite() && c.xi()[2] != before[2]);
        assert_eq!(c.step(&Vector3::zeros(), &u, f32::NAN), c.xi());
    }

    fn arb_limit() -> impl Strategy<Value = f32> {
        prop_oneof![3 => 1.0e-3f32..1.0e3, 1 => Just(f32::INFINITY)]
    }

    fn arb_cfg() -> impl Strategy<Value = FilterConfig> {
        (0.1f32..80.0, 0.05f32..4.0, arb_limit(), arb_limit(), 1u8..=8).prop_map(
            |(wn_rad_s, zeta, mag_limit, rate_limit, substeps)| FilterConfig {
                wn_rad_s,
                zeta,
                mag_limit,
                rate_limit,
                substeps,
            },
        )
    }

    fn arb_input() -> impl Strategy<Value = f32> {
        prop_oneof![
            6 => -10.0f32..10.0,
            2 => -1.0e30f32..1.0e30,
            1 => proptest::num::f32::ANY,
            1 => Just(f32::NAN),
            1 => Just(f32::INFINITY),
            1 => Just(f32::NEG_INFINITY),
        ]
    }

    proptest! {
        #[test]
        fn output_stays_within_magnitude_and_rate_limits(
            cfg in arb_cfg(),
            x0 in arb_input(),
            // Each input is held for a random number of periods.
            inputs in proptest::collection::vec((arb_input(), 1usize..50), 1..40),
        ) {
            let mut f = CommandFilter::new(x0);
            for (x, hold) in inputs {
                for _ in 0..hold {
                    let o = f.step(x, &cfg, DT_S);
                    prop_assert!(o.value.is_finite() && o.rate.is_finite() && o.raw.is_finite());
                    prop_assert!(o.value.abs() <= cfg.mag_limit, "{:?} {:?}", o, cfg);
                    prop_assert!(o.rate.abs() <= cfg.rate_limit, "{:?} {:?}", o, cfg);
                    prop_assert!(o.raw.abs() <= cfg.mag_limit, "{:?} {:?}", o, cfg);
                }
            }
        }
    }
}
