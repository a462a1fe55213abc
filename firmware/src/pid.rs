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
}
