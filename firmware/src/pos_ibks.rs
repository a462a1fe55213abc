//! Command-filtered incremental backstepping position loop.
//!
//! Paper eq. 44–46 as corrected by the sheet, (2.10)–(2.15). The "actuator" of the translational
//! loop is the achieved specific-thrust vector `a_T = −(T/m̂) R e3` (the paper's "pitch is the
//! actuator for X", for all three axes and any yaw). With `v̇ = g e3 + a_T + d` the increment is
//! `v̇ ≈ a₀ + (a_T − a_T,0)`, so the command is the achieved `a_T,0` plus an increment, and the
//! measured acceleration `a₀` closes the loop on every disturbance, payload included.
//!
//! In: position and velocity \[m, m/s, NED\], measured acceleration `a₀ = R f_B + g e3` and achieved
//! specific thrust `a_T,0` \[m/s², NED\], the position reference. Out: specific-thrust command `f_d`
//! \[m/s², NED\], for [`crate::thrust_att`].
//!
//! What the paper got wrong (sheet §2.3): eq. 45 has the wrong sign for NED and lacks `c_θ`;
//! eq. 44 lacks `1/c_φ`; the cosines on the position errors are spurious; yaw is ignored.

use nalgebra::Vector3;

use crate::cmd_filter::{CommandFilter3, Compensator3, FilterConfig};
use crate::math::finite3;

/// Gains and limits of the position loop (sheet §2.7).
#[derive(Debug, Clone, Copy)]
pub struct PosIbksGains {
    /// K_p \[1/s\] per NED axis.
    pub k_p: Vector3<f32>,
    /// K_v \[1/s\] per NED axis.
    pub k_v: Vector3<f32>,
    /// Γ \[1/s²\], weight of the compensated position error in (2.14).
    pub gamma: f32,
    /// Velocity command filter (magnitude: velocity limit; rate: acceleration limit).
    pub vel_cf: [FilterConfig; 3],
}

/// What the position loops measure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosEstimate {
    /// Position \[m, NED\].
    pub pos_ned_m: Vector3<f32>,
    /// Velocity \[m/s, NED\].
    pub vel_ned_m_s: Vector3<f32>,
    /// Measured acceleration a₀ = R f_B + g e3 \[m/s², NED\].
    pub acc_ned_m_s2: Vector3<f32>,
    /// Achieved specific thrust a_T,0 = −(T̂₀/m̂) R e3 \[m/s², NED\].
    pub spec_thrust_0_ned_m_s2: Vector3<f32>,
}

/// The position reference of all position laws.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PosRef {
    /// Commanded position p_c \[m, NED\].
    pub pos_ned_m: Vector3<f32>,
    /// Feed-forward velocity ṗ_c \[m/s, NED\] (0 for raw steps).
    pub vel_ned_m_s: Vector3<f32>,
    /// Feed-forward acceleration p̈_c \[m/s², NED\] (0 for raw steps; PID and IBS use it, IBKS
    /// gets it through the derivative of its velocity command filter).
    pub acc_ned_m_s2: Vector3<f32>,
}

/// One step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosIbksOutput {
    /// Specific-thrust command f_d \[m/s², NED\].
    pub spec_thrust_cmd_ned_m_s2: Vector3<f32>,
    /// Desired acceleration ν_v \[m/s², NED\].
    pub nu_ned_m_s2: Vector3<f32>,
    /// Filtered velocity command v_c \[m/s, NED\].
    pub vel_cmd_ned_m_s: Vector3<f32>,
}

/// State of the position loop: the velocity command filter and the compensation signal ξ_p.
#[derive(Debug, Clone)]
pub struct PositionIbks {
    vel_cf: CommandFilter3,
    xi_p: Compensator3,
}

impl PositionIbks {
    /// A loop whose velocity filter starts at `vel_ned_m_s`.
    pub fn new(vel_ned_m_s: &Vector3<f32>) -> Self {
        Self { vel_cf: CommandFilter3::new(*vel_ned_m_s), xi_p: Compensator3::new() }
    }

    /// Restart at the measured velocity.
    pub fn reset(&mut self, vel_ned_m_s: &Vector3<f32>) {
        self.vel_cf.reset(*vel_ned_m_s);
        self.xi_p.reset();
    }

    /// One period: (2.10)–(2.15). `effectiveness_inv` divides the increment per axis: ones for
    /// the nominal law, `Ĝ⁻¹` when the SOGP learns the control effectiveness (sheet (3.14)).
    pub fn step(
        &mut self,
        est: &PosEstimate,
        r: &PosRef,
        g: &PosIbksGains,
        effectiveness_inv: &Vector3<f32>,
        dt_s: f32,
    ) -> PosIbksOutput {
        // (2.10)
        let z_p = est.pos_ned_m - r.pos_ned_m;
        // (2.11)
        let v_c0 = r.vel_ned_m_s - g.k_p.component_mul(&z_p);
        let vel = self.vel_cf.step(&v_c0, &g.vel_cf, dt_s);
        // (2.12)
        let xi = self.xi_p.step(&g.k_p, &(vel.value - v_c0), dt_s);
        let z_bar_p = z_p - xi;
        // (2.13), (2.14)
        let z_v = est.vel_ned_m_s - vel.value;
        // v̇_c already carries the reference's acceleration (the filter differentiates v_c⁰ ∋ ṗ_c).
        let nu = vel.rate - g.k_v.component_mul(&z_v) - g.gamma * z_bar_p;
        // (2.15) incremental law.
        let inc = (nu - est.acc_ned_m_s2).component_mul(effectiveness_inv);
        let f_d = est.spec_thrust_0_ned_m_s2 + inc;
        let f_d = if finite3(&f_d) { f_d } else { est.spec_thrust_0_ned_m_s2 };
        PosIbksOutput { spec_thrust_cmd_ned_m_s2: f_d, nu_ned_m_s2: nu, vel_cmd_ned_m_s: vel.value }
    }
}
