//! Integrator backstepping (IBS) position baseline.
//!
//! Paper eq. 23–34 as corrected by the sheet, (2.18)–(2.19). Per axis, on the double integrator
//! `p̈ = a`: `e1 = p_c − p`, `v_d = ṗ_c + k_p e1`, `e2 = v_d − v`, and
//! `a_d = p̈_c + (1 − k_p²) e1 + (k_p + k_s) e2`, which gives `V = ½e1² + ½e2²` with
//! `V̇ = −k_p e1² − k_s e2²`. Model-based: the thrust follows from `m̂`, there is no integral
//! action, so a payload the model does not know leaves a vertical bias of
//! `(m_L/m̂) g / (1 + k_p k_s)` (the paper's "biased output", sheet §2.5).
//!
//! In: position, velocity \[NED\] and the reference. Out: desired acceleration `a_d` \[m/s², NED\];
//! the cascade forms `f_d = a_d − g e3`.
//!
//! What the paper got wrong (sheet §5 items 12–16): eq. 26 "≤ V_a" should be "≤ −W"; eq. 28–29
//! carry the wrong sign on `(∂V/∂x) g`; eq. 30 leaves the sign of ε_s unstated and drops p̈_d;
//! eq. 32–34 mix ε names, misplace a bracket and flip the sign of a_d,z for z-down.

use nalgebra::Vector3;

use crate::pos_ibks::{PosEstimate, PosRef};

/// IBS gains per NED axis.
#[derive(Debug, Clone, Copy)]
pub struct IbsGains {
    /// k_p \[1/s\].
    pub k_p: Vector3<f32>,
    /// k_s \[1/s\].
    pub k_s: Vector3<f32>,
}

/// Desired acceleration of the IBS law, (2.19). Stateless.
pub fn ibs_accel(est: &PosEstimate, r: &PosRef, g: &IbsGains) -> Vector3<f32> {
    let e1 = r.pos_ned_m - est.pos_ned_m;
    let v_d = r.vel_ned_m_s + g.k_p.component_mul(&e1);
    let e2 = v_d - est.vel_ned_m_s;
    let one = Vector3::repeat(1.0);
    r.acc_ned_m_s2
        + (one - g.k_p.component_mul(&g.k_p)).component_mul(&e1)
        + (g.k_p + g.k_s).component_mul(&e2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lyapunov_derivative_is_negative_definite() {
        // For the double integrator driven by a_d, V̇ = −k_p e1² − k_s e2² exactly.
        let g = IbsGains { k_p: Vector3::new(1.0, 1.0, 1.5), k_s: Vector3::new(2.0, 2.0, 3.0) };
        let r = PosRef { pos_ned_m: Vector3::new(5.0, -2.0, -3.0), ..Default::default() };
        let est = PosEstimate {
            pos_ned_m: Vector3::new(1.0, 0.5, 0.2),
            vel_ned_m_s: Vector3::new(-0.3, 0.7, 1.1),
            acc_ned_m_s2: Vector3::zeros(),
            spec_thrust_0_ned_m_s2: Vector3::zeros(),
        };
        let a = ibs_accel(&est, &r, &g);
        for i in 0..3 {
            let e1 = r.pos_ned_m[i] - est.pos_ned_m[i];
            let e2 = g.k_p[i] * e1 - est.vel_ned_m_s[i];
            let e1_dot = -est.vel_ned_m_s[i];
            let e2_dot = g.k_p[i] * e1_dot - a[i];
            let v_dot = e1 * e1_dot + e2 * e2_dot;
            let expected = -g.k_p[i] * e1 * e1 - g.k_s[i] * e2 * e2;
            assert!((v_dot - expected).abs() < 1e-4, "axis {i}: {v_dot} vs {expected}");
        }
    }
}
