//! PID baselines: PD(+I) on X and Y, P-PID on Z.
//!
//! Paper eq. 20–21 and Table 1 as interpreted by the sheet, (2.17). Horizontal, per axis:
//! `a_d = K_P e + K_I ∫e dt + K_D (ṗ_c − v) + p̈_c` with `e = p_c − p`. Vertical (NED), an outer
//! P on position and an inner PID on velocity: `w_c = K_Po (z_c − z) + ż_c`, `e_w = w_c − v_z`,
//! `a_d,z = K_Pw e_w + K_Iw ∫e_w dt + K_Dw ė_w`. The cascade forms `f_d = a_d − g e3`.
//!
//! Anti-windup: each integral term is bounded (`|K_I ∫| ≤ a_I,max`) and integration is frozen
//! while the tilt or thrust limit is active, or it would wind up against a limit it cannot move;
//! the horizontal one only integrates within [`I_BAND_XY_M`] of the target.
//!
//! Hover-thrust estimate ([`HoverThrustEstimate`], `PLB_PID_HTE`): Table 1's Z
//! gains put a closed-loop pole at −0.124 1/s — `s³ + K_Pw s² + (K_Pw K_Po + K_Iw) s + K_Iw K_Po`
//! with (3.12, 1.61, 0.417) — so the velocity integrator takes ~8 s per e-fold to pick up an
//! unknown payload's weight: with 15 kg under 17 kg the vehicle sagged 1.2 m and was still
//! 0.36 m low 7 s after the step, and the loop, its gain cut to m̂/m, rang. The mass the vehicle
//! flies is estimated from the vertical acceleration its thrust gives and the Z command scaled
//! by it, as PX4 scales its thrust by its hover-thrust estimate; the integrator keeps only what
//! the estimate misses. Without a payload the ratio is 1 and the law is the paper's.
//!
//! What the paper got wrong (sheet §2.4): X/Y are called PD but carry an I gain; the gains have
//! no units; one "X&Y" sign cannot hold for both roll and pitch in NED; the I sign is opposite to
//! P. Table 1's Z gains are taken as printed, with the NED thrust sign; the X/Y defaults are the
//! sheet's recommendation for this vehicle.

use nalgebra::Vector3;

use crate::math::sat;
use crate::pos_ibks::{PosEstimate, PosRef};

/// Horizontal position errors beyond this do not integrate \[m\] (integration band).
pub const I_BAND_XY_M: f32 = 1.0;

/// PID gains.
#[derive(Debug, Clone, Copy)]
pub struct PidGains {
    /// K_P horizontal \[1/s²\].
    pub kp_xy: f32,
    /// K_I horizontal \[1/s³\].
    pub ki_xy: f32,
    /// K_D horizontal \[1/s\].
    pub kd_xy: f32,
    /// K_Po vertical outer position gain \[1/s\].
    pub kpo_z: f32,
    /// K_Pw vertical velocity gain \[1/s\].
    pub kp_z: f32,
    /// K_Iw vertical velocity integral gain \[1/s²\].
    pub ki_z: f32,
    /// K_Dw vertical velocity derivative gain \[-\].
    pub kd_z: f32,
    /// Bound of |K_I ∫e| horizontal \[m/s²\].
    pub i_max_xy_m_s2: f32,
    /// Bound of |K_Iw ∫e_w| vertical \[m/s²\].
    pub i_max_z_m_s2: f32,
    /// The hover-thrust estimate scales the Z command ([`HoverThrustEstimate`]).
    pub hte: bool,
}

/// Time constant of [`HoverThrustEstimate`]'s low-pass \[s\]: far below the P-PID's 8 s pole,
/// far above the sensors' delay (≤ 3 periods). With the airframe's thrust model right the ratio
/// it reads does not depend on the command, so it closes no fast loop. It attenuates the cable's
/// vertical pull, which swings at twice the pendulum frequency (0.7–1.8 Hz over 2–0.3 m of
/// cable), 1.7–3.5 times.
pub const HOVER_EST_TAU_S: f32 = 0.3;
/// Bounds of the estimated mass ratio m/m̂ \[-\]: from a vehicle lighter than assumed by a
/// third up to a payload 1.5 times the vehicle.
pub const HOVER_EST_RATIO_MIN: f32 = 0.67;
/// See [`HOVER_EST_RATIO_MIN`].
pub const HOVER_EST_RATIO_MAX: f32 = 2.5;
/// The ratio is read only while the nominal vertical specific thrust is at least this fraction
/// of g (upward): below it the quotient is noise over a small number.
pub const HOVER_EST_MIN_THRUST_G: f32 = 0.3;

/// P-PID's hover-thrust estimate (`PLB_PID_HTE`), of the kind PX4's estimator is: the ratio
/// `κ = m/m̂` of the mass the vehicle flies to the mass the cascade assumes, read from the
/// vertical acceleration the nominal thrust gives, `a₀,z − g = a_T0,z / κ`, through a
/// first-order low-pass of [`HOVER_EST_TAU_S`] on `1/κ` (its denominator `a_T0,z` is bounded
/// away from 0, `a₀,z − g` is not). The Z command is scaled by `κ`, which gives the vertical loop
/// its design gain back at every frequency; an additive feed-forward of the missing weight
/// corrects only the steady state and, with the loop's gain halved by 15 kg, left it ringing.
/// Only Z: a thrust along `f_d` that holds the altitude gives the horizontal acceleration
/// `g tan θ` whatever the mass, which a scaled X–Y would overdrive above the pendulum frequency,
/// where the payload is not part of the vehicle's horizontal inertia.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverThrustEstimate {
    inv_ratio: f32,
}

impl Default for HoverThrustEstimate {
    fn default() -> Self {
        Self { inv_ratio: 1.0 }
    }
}

impl HoverThrustEstimate {
    /// The mass assumed (ratio 1).
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget (engage, disarm).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The estimated ratio `κ = m/m̂` \[-\].
    pub fn ratio(&self) -> f32 {
        1.0 / self.inv_ratio
    }

    /// One period: `learn` (airborne, a fresh sample) moves the estimate toward
    /// `(a₀,z − g)/a_T0,z` (NED), if the nominal thrust is upward enough and both are finite.
    /// Returns the ratio.
    pub fn step(&mut self, acc_z_m_s2: f32, spec_thrust_0_z_m_s2: f32, learn: bool, dt_s: f32) -> f32 {
        let g = crate::math::GRAVITY_M_S2;
        if learn && spec_thrust_0_z_m_s2 <= -HOVER_EST_MIN_THRUST_G * g {
            let meas = (acc_z_m_s2 - g) / spec_thrust_0_z_m_s2;
            if meas.is_finite() {
                let k = dt_s / (HOVER_EST_TAU_S + dt_s);
                let x = self.inv_ratio + k * (meas - self.inv_ratio);
                self.inv_ratio = x.clamp(1.0 / HOVER_EST_RATIO_MAX, 1.0 / HOVER_EST_RATIO_MIN);
            }
        }
        self.ratio()
    }
}

/// Integrator state of the PID laws.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pid {
    /// Integral terms `K_I ∫e` (x, y) and `K_Iw ∫e_w` (z) \[m/s²\]. Kept as the scaled term so
    /// that a gain change does not make the output jump.
    i_term_m_s2: Vector3<f32>,
    e_w_prev: Option<f32>,
}

impl Pid {
    /// Zero integrators.
    pub fn new() -> Self {
        Self::default()
    }

    /// Zero the integrators.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The integral terms \[m/s², NED\].
    pub fn integral_m_s2(&self) -> Vector3<f32> {
        self.i_term_m_s2
    }

    /// One period of (2.17). `freeze` stops integration (a limit was active last step).
    pub fn step(
        &mut self,
        est: &PosEstimate,
        r: &PosRef,
        g: &PidGains,
        freeze: bool,
        dt_s: f32,
    ) -> Vector3<f32> {
        let e = r.pos_ned_m - est.pos_ned_m;
        let e_v = r.vel_ned_m_s - est.vel_ned_m_s;
        let w_c = g.kpo_z * e.z + r.vel_ned_m_s.z;
        let e_w = w_c - est.vel_ned_m_s.z;
        if !freeze {
            // The horizontal integral only learns near the target (a steady push, wind): during
            // a move its error is the move itself, and integrating it is windup.
            let near = |x: f32| if x.abs() <= I_BAND_XY_M { x } else { 0.0 };
            let inc = Vector3::new(g.ki_xy * near(e.x), g.ki_xy * near(e.y), g.ki_z * e_w) * dt_s;
            if inc.iter().all(|v| v.is_finite()) {
                self.i_term_m_s2 += inc;
            }
        }
        self.i_term_m_s2 = Vector3::new(
            sat(self.i_term_m_s2.x, g.i_max_xy_m_s2),
            sat(self.i_term_m_s2.y, g.i_max_xy_m_s2),
            sat(self.i_term_m_s2.z, g.i_max_z_m_s2),
        );
        let e_w_dot = match self.e_w_prev {
            Some(prev) => (e_w - prev) / dt_s,
            None => 0.0,
        };
        self.e_w_prev = if e_w.is_finite() { Some(e_w) } else { None };
        let a_xy = g.kp_xy * e.xy() + g.kd_xy * e_v.xy() + self.i_term_m_s2.xy() + r.acc_ned_m_s2.xy();
        let a_z = g.kp_z * e_w + self.i_term_m_s2.z + g.kd_z * e_w_dot + r.acc_ned_m_s2.z;
        Vector3::new(a_xy.x, a_xy.y, a_z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: PidGains = PidGains {
        kp_xy: 2.4,
        ki_xy: 0.05,
        kd_xy: 2.6,
        kpo_z: 1.61057,
        kp_z: 3.11757,
        ki_z: 0.4174,
        kd_z: 0.0,
        i_max_xy_m_s2: 2.0,
        i_max_z_m_s2: 7.8,
        hte: false,
    };

    fn est_at(pos: Vector3<f32>) -> PosEstimate {
        PosEstimate {
            pos_ned_m: pos,
            vel_ned_m_s: Vector3::zeros(),
            acc_ned_m_s2: Vector3::zeros(),
            spec_thrust_0_ned_m_s2: Vector3::zeros(),
        }
    }

    #[test]
    fn error_toward_the_target_commands_acceleration_toward_it() {
        let mut pid = Pid::new();
        // Target 5 m North, 5 m up (z = -5 in NED).
        let r = PosRef { pos_ned_m: Vector3::new(5.0, -5.0, -5.0), ..Default::default() };
        let a = pid.step(&est_at(Vector3::zeros()), &r, &G, false, crate::timing::DT_S);
        assert!(a.x > 0.0 && a.y < 0.0 && a.z < 0.0, "{a:?}");
    }

    #[test]
    fn integrators_are_bounded_and_freeze_while_limited() {
        let mut pid = Pid::new();
        // Horizontal: 0.8 m off (inside the integration band), vertical far off.
        let r = PosRef { pos_ned_m: Vector3::new(0.8, 0.0, -100.0), ..Default::default() };
        let est = est_at(Vector3::zeros());
        for _ in 0..100_000 {
            pid.step(&est, &r, &G, false, crate::timing::DT_S);
        }
        assert!((pid.integral_m_s2().x - G.i_max_xy_m_s2).abs() < 1e-5);
        // Outside the band the horizontal error does not integrate (a move, not a push).
        let mut far = Pid::new();
        let r_far = PosRef { pos_ned_m: Vector3::new(100.0, 0.0, 0.0), ..Default::default() };
        for _ in 0..1000 {
            far.step(&est, &r_far, &G, false, crate::timing::DT_S);
        }
        assert_eq!(far.integral_m_s2().x, 0.0);
        assert!((pid.integral_m_s2().z + G.i_max_z_m_s2).abs() < 1e-5);
        let mut frozen = Pid::new();
        for _ in 0..1000 {
            frozen.step(&est, &r, &G, true, crate::timing::DT_S);
        }
        assert_eq!(frozen.integral_m_s2(), Vector3::zeros());
    }

    /// The vertical loop of a vehicle whose controller assumes 17 kg and carries 32 (15 kg of
    /// payload, hanging rigidly), held at its point from t = 0: the peak altitude error, the
    /// error 7 s and 15 s on. Thrust as the cascade forms it, `T = −m̂ κ̂ f_z`.
    fn hold_with_unknown_weight(hte_on: bool) -> (f32, f32, f32) {
        let (m_hat, m_true) = (17.0_f32, 32.0_f32);
        let (dt, g) = (crate::timing::DT_S, crate::math::GRAVITY_M_S2);
        let mut pid = Pid::new();
        let mut hte = HoverThrustEstimate::new();
        let r = PosRef::default();
        let (mut z, mut w, mut acc, mut at0) = (0.0_f32, 0.0_f32, 0.0_f32, -g);
        let (mut peak, mut at_7s, mut at_15s) = (0.0_f32, 0.0, 0.0);
        for k in 0..1500 {
            let ratio = if hte_on { hte.step(acc, at0, true, dt) } else { 1.0 };
            let mut est = est_at(Vector3::new(0.0, 0.0, z));
            est.vel_ned_m_s.z = w;
            let a_d = pid.step(&est, &r, &G, false, dt);
            let thrust = -m_hat * ratio * (a_d.z - g);
            at0 = -thrust / m_hat;
            acc = g - thrust / m_true;
            w += acc * dt;
            z += w * dt;
            peak = peak.max(z.abs());
            if k == 700 {
                at_7s = z.abs();
            }
            at_15s = z.abs();
        }
        (peak, at_7s, at_15s)
    }

    #[test]
    fn table_1_gains_alone_leave_a_heavy_payload_sagging_for_seconds() {
        // The slow pole −0.124 1/s (module docs), slower still with the loop's gain cut to
        // m̂/m: 7 s on the error is still a large part of its peak, and not gone by 15 s.
        let (peak, at_7s, at_15s) = hold_with_unknown_weight(false);
        assert!(peak > 1.0, "peak {peak}");
        assert!(at_7s > 0.3 * peak && at_15s > 0.1, "{peak} {at_7s} {at_15s}");
    }

    #[test]
    fn the_hover_thrust_estimate_takes_the_unknown_weight_out() {
        // The estimate reaches 1 − e^(−1) of the ratio in its 0.3 s time constant: the sag
        // stays a fraction of the law's own. What the integrator picked up meanwhile it gives
        // back through the slow pole (centimetres, against 0.3 m and more without).
        let (peak_off, _, _) = hold_with_unknown_weight(false);
        let (peak, at_7s, at_15s) = hold_with_unknown_weight(true);
        assert!(peak < 0.35 * peak_off, "{peak} vs {peak_off}");
        assert!(at_7s < 0.05 && at_15s < 0.02, "{at_7s} {at_15s}");
        // What it learned is the mass ratio: 32/17.
        let mut hte = HoverThrustEstimate::new();
        let g = crate::math::GRAVITY_M_S2;
        for _ in 0..500 {
            hte.step(0.0, -g * 32.0 / 17.0, true, crate::timing::DT_S);
        }
        assert!((hte.ratio() - 32.0 / 17.0).abs() < 1e-4, "{}", hte.ratio());
    }

    #[test]
    fn the_hover_thrust_estimate_holds_what_it_has_when_it_must_not_learn() {
        let g = crate::math::GRAVITY_M_S2;
        let dt = crate::timing::DT_S;
        let mut hte = HoverThrustEstimate::new();
        // Without a payload the nominal thrust explains the acceleration: exactly 1.
        assert_eq!(hte.step(0.0, -g, true, dt), 1.0);
        for _ in 0..500 {
            hte.step(0.0, -1.5 * g, true, dt);
        }
        let v = hte.ratio();
        assert_eq!(hte.step(-50.0, -g, false, dt), v);
        assert_eq!(hte.step(f32::NAN, -g, true, dt), v);
        // Too little thrust to read it from (a descent at low throttle): held.
        assert_eq!(hte.step(3.0, -0.2 * g, true, dt), v);
        for _ in 0..5000 {
            hte.step(-1e3, -g, true, dt);
        }
        assert!((hte.ratio() - HOVER_EST_RATIO_MIN).abs() < 1e-5, "{}", hte.ratio());
        for _ in 0..5000 {
            hte.step(g, -g, true, dt);
        }
        assert!((hte.ratio() - HOVER_EST_RATIO_MAX).abs() < 1e-4, "{}", hte.ratio());
    }
}
