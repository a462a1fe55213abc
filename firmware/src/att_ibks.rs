//! Command-filtered incremental backstepping attitude loop.
//!
//! Paper eq. 35–43 as corrected by the sheet, (2.4)–(2.9): a two-step backstepping design on
//! `η̇ = E(η) ω`, `ω̇ = J⁻¹(τ − ω × Jω) + d`, with command filters (2.1) on the angle and body-rate
//! commands and the compensated errors (2.2)–(2.3) of Farrell et al. The second step is
//! incremental (Acquatella, van Kampen, Chu 2013): `ω̇ ≈ ω̇₀ + J⁻¹(τ − τ₀)`, so the torque command
//! is the achieved torque τ₀ plus an increment; the control effectiveness is the inertia `Ĵ`.
//!
//! The gyroscopic torque `ω × Jω` is not dropped from the increment: ω̇₀ and τ₀ describe the
//! interval mean (see [`AttEstimate`]), so the change of `ω × Jω` from that mean to now is added.
//!
//! In: Euler angles η = \[φ, θ, ψ\] \[rad\], body rate ω \[rad/s, FRD\], ω̇₀ \[rad/s², FRD\], τ₀ \[N m, FRD\]
//! and the raw attitude command. Out: torque command τ_cmd \[N m, FRD\].
//!
//! What the paper got wrong (sheet §2.2): eq. 41–43 keep only the diagonal of `Eᵀ z_η`, divide
//! roll/pitch by the arm length but not yaw by c_m, and call the rate error an angular
//! acceleration error.

use nalgebra::Vector3;

use crate::cmd_filter::{CommandFilter3, Compensator3, FilterConfig};
use crate::math::{body_rate_matrix, euler_rate_matrix, finite3, wrap_pi};

/// Gains and limits of the attitude loop (sheet §2.7).
#[derive(Debug, Clone, Copy)]
pub struct AttGains {
    /// K_η \[1/s\], per Euler angle.
    pub k_eta: Vector3<f32>,
    /// K_ω \[1/s\], per body axis.
    pub k_omega: Vector3<f32>,
    /// Ĵ, the diagonal of the assumed inertia \[kg m²\].
    pub inertia_kg_m2: Vector3<f32>,
    /// Angle command filter (magnitude: the tilt limit; yaw unlimited), per Euler angle.
    pub angle_cf: [FilterConfig; 3],
    /// Body-rate command filter, per body axis.
    pub rate_cf: [FilterConfig; 3],
}

/// What the attitude loop measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttEstimate {
    /// Euler angles \[φ, θ, ψ\] (ZYX) \[rad\].
    pub euler_rad: Vector3<f32>,
    /// Body rate ω now \[rad/s, FRD\].
    pub omega_frd_rad_s: Vector3<f32>,
    /// Measured angular acceleration ω̇₀ \[rad/s², FRD\].
    pub omega_dot_frd_rad_s2: Vector3<f32>,
    /// Achieved torque τ₀ at the same instant as ω̇₀ \[N m, FRD\].
    pub torque_0_frd_nm: Vector3<f32>,
    /// Body rate at the instant of ω̇₀ and τ₀ \[rad/s, FRD\] (for the gyroscopic increment).
    pub omega_0_frd_rad_s: Vector3<f32>,
}

/// One step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttOutput {
    /// Torque command τ_cmd \[N m, FRD\].
    pub torque_frd_nm: Vector3<f32>,
    /// Filtered attitude command η_c \[rad\].
    pub euler_cmd_rad: Vector3<f32>,
    /// Filtered body-rate command ω_c \[rad/s\].
    pub rate_cmd_rad_s: Vector3<f32>,
    /// Desired angular acceleration ν_ω \[rad/s²\].
    pub nu_rad_s2: Vector3<f32>,
}

/// State of the attitude loop: two command filters and the compensation signal ξ_η.
#[derive(Debug, Clone)]
pub struct AttitudeIbks {
    angle_cf: CommandFilter3,
    rate_cf: CommandFilter3,
    xi_eta: Compensator3,
}

impl AttitudeIbks {
    /// A loop whose filters start at attitude `euler_rad` and zero rate.
    pub fn new(euler_rad: &Vector3<f32>) -> Self {
        Self {
            angle_cf: CommandFilter3::new(*euler_rad),
            rate_cf: CommandFilter3::new(Vector3::zeros()),
            xi_eta: Compensator3::new(),
        }
    }

    /// Restart the filters at the measured attitude and rate (bumpless: no initial error).
    pub fn reset(&mut self, est: &AttEstimate) {
        self.angle_cf.reset(est.euler_rad);
        self.rate_cf.reset(est.omega_frd_rad_s);
        self.xi_eta.reset();
    }

    /// One period: (2.4)–(2.9).
    pub fn step(
        &mut self,
        est: &AttEstimate,
        euler_cmd_raw: &Vector3<f32>,
        g: &AttGains,
        dt_s: f32,
    ) -> AttOutput {
        let eta = est.euler_rad;
        // Yaw takes the short way round: feed the filter the raw command unwrapped about its state.
        let yaw_state = self.angle_cf.value().z;
        let raw =
            Vector3::new(euler_cmd_raw.x, euler_cmd_raw.y, yaw_state + wrap_pi(euler_cmd_raw.z - yaw_state));
        let ang = self.angle_cf.step(&raw, &g.angle_cf, dt_s);
        // (2.4) attitude error, yaw wrapped.
        let mut z_eta = eta - ang.value;
        z_eta.z = wrap_pi(z_eta.z);
        // (2.5) virtual body rate.
        let e = euler_rate_matrix(&eta);
        let w = body_rate_matrix(&eta);
        let omega_c0 = w * (ang.rate - g.k_eta.component_mul(&z_eta));
        // (2.6) rate command filter and compensation of its limits and lag.
        let rate = self.rate_cf.step(&omega_c0, &g.rate_cf, dt_s);
        let xi = self.xi_eta.step(&g.k_eta, &(e * (rate.value - omega_c0)), dt_s);
        let z_bar_eta = z_eta - xi;
        // (2.7) body-rate error.
        let z_omega = est.omega_frd_rad_s - rate.value;
        // (2.8) desired angular acceleration.
        let nu = rate.rate - g.k_omega.component_mul(&z_omega) - e.transpose() * z_bar_eta;
        // (2.9) incremental torque, plus the change of the gyroscopic torque since ω̇₀.
        let j = g.inertia_kg_m2;
        let gyro_now = est.omega_frd_rad_s.cross(&j.component_mul(&est.omega_frd_rad_s));
        let gyro_0 = est.omega_0_frd_rad_s.cross(&j.component_mul(&est.omega_0_frd_rad_s));
        let torque =
            est.torque_0_frd_nm + j.component_mul(&(nu - est.omega_dot_frd_rad_s2)) + (gyro_now - gyro_0);
        let torque = if finite3(&torque) { torque } else { est.torque_0_frd_nm };
        AttOutput {
            torque_frd_nm: torque,
            euler_cmd_rad: ang.value,
            rate_cmd_rad_s: rate.value,
            nu_rad_s2: nu,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{euler_zyx, quat_from_euler};
    use crate::params::Params;
    use crate::timing::DT_S;
    use nalgebra::UnitQuaternion;

    /// A rigid body with the sheet's inertia, torque through a first-order actuator lag, RK4 at 1 kHz.
    struct RigidBody {
        q: UnitQuaternion<f32>,
        omega: Vector3<f32>,
        torque: Vector3<f32>,
        j: Vector3<f32>,
    }

    const TAU_ACT_S: f32 = 0.05;
    const SUBSTEPS: usize = 10;

    impl RigidBody {
        fn omega_dot(&self, w: &Vector3<f32>, tau: &Vector3<f32>) -> Vector3<f32> {
            (tau - w.cross(&self.j.component_mul(w))).component_div(&self.j)
        }
        /// One control period with torque command `cmd`; returns the mean torque and ω̇ over it.
        fn advance(&mut self, cmd: &Vector3<f32>) -> (Vector3<f32>, Vector3<f32>) {
            let h = DT_S / SUBSTEPS as f32;
            let w0 = self.omega;
            let mut tau_sum = Vector3::zeros();
            for _ in 0..SUBSTEPS {
                let a = 1.0 - libm::expf(-h / TAU_ACT_S);
                let tau_prev = self.torque;
                self.torque += (cmd - self.torque) * a;
                let tau = 0.5 * (tau_prev + self.torque);
                tau_sum += tau;
                let k1 = self.omega_dot(&self.omega, &tau);
                let k2 = self.omega_dot(&(self.omega + 0.5 * h * k1), &tau);
                let k3 = self.omega_dot(&(self.omega + 0.5 * h * k2), &tau);
                let k4 = self.omega_dot(&(self.omega + h * k3), &tau);
                let w_mid = self.omega + 0.5 * h * k1;
                self.omega += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                self.q *= UnitQuaternion::from_scaled_axis(w_mid * h);
            }
            (tau_sum / SUBSTEPS as f32, (self.omega - w0) / DT_S)
        }
    }

    fn gains() -> AttGains {
        crate::gains::Gains::from_params(&Params::new()).att
    }

    /// Fly the body from `eta0` toward `cmd` for `steps`, calling `check` with the attitude each step.
    fn fly(eta0: Vector3<f32>, cmd: Vector3<f32>, steps: usize, mut check: impl FnMut(usize, Vector3<f32>)) {
        let g = gains();
        let mut body = RigidBody {
            q: quat_from_euler(&eta0),
            omega: Vector3::zeros(),
            torque: Vector3::zeros(),
            j: g.inertia_kg_m2,
        };
        let mut ctl = AttitudeIbks::new(&eta0);
        let (mut tau_mean, mut wdot, mut w_mid) = (Vector3::zeros(), Vector3::zeros(), Vector3::zeros());
        for k in 0..steps {
            let est = AttEstimate {
                euler_rad: euler_zyx(&body.q),
                omega_frd_rad_s: body.omega,
                omega_dot_frd_rad_s2: wdot,
                torque_0_frd_nm: tau_mean,
                omega_0_frd_rad_s: w_mid,
            };
            let out = ctl.step(&est, &cmd, &g, DT_S);
            let w_before = body.omega;
            (tau_mean, wdot) = body.advance(&out.torque_frd_nm);
            w_mid = 0.5 * (w_before + body.omega);
            check(k, euler_zyx(&body.q));
        }
    }

    #[test]
    fn stabilises_a_rigid_body_from_20_degrees_roll_within_one_second() {
        let deg = core::f32::consts::PI / 180.0;
        let steps_1s = (1.0 / DT_S) as usize;
        let mut worst_after_1s: f32 = 0.0;
        let mut overshoot: f32 = 0.0;
        let mut settled_at = 0.0;
        fly(Vector3::new(20.0 * deg, 0.0, 0.0), Vector3::zeros(), 3 * steps_1s, |k, eta| {
            overshoot = overshoot.max(-eta.x);
            if k >= steps_1s {
                worst_after_1s = worst_after_1s.max(eta.norm());
            }
            if eta.norm() > 2.0 * deg {
                settled_at = (k + 1) as f32 * DT_S;
            }
        });
        std::println!(
            "attitude from 20° roll: inside 2° from {settled_at:.2} s, overshoot {:.2}°",
            overshoot / deg
        );
        // Within 1 s the attitude is inside 10 % of the initial error (2°) and stays there.
        assert!(worst_after_1s < 2.0 * deg, "after 1 s: {} deg", worst_after_1s / deg);
        assert!(overshoot < 2.0 * deg, "overshoot {} deg", overshoot / deg);
    }

    #[test]
    fn roll_and_pitch_steps_are_mirror_symmetric() {
        let deg = core::f32::consts::PI / 180.0;
        let mut pos = [0.0_f32; 150];
        let mut neg = [0.0_f32; 150];
        fly(Vector3::zeros(), Vector3::new(10.0 * deg, 0.0, 0.0), 150, |k, eta| pos[k] = eta.x);
        fly(Vector3::zeros(), Vector3::new(-10.0 * deg, 0.0, 0.0), 150, |k, eta| neg[k] = eta.x);
        for (p, n) in pos.iter().zip(&neg) {
            assert!((p + n).abs() < 1e-4, "{p} vs {n}");
        }
        assert!((pos[149] - 10.0 * deg).abs() < 0.5 * deg, "roll reached {}", pos[149] / deg);
        let mut pitch = 0.0;
        fly(Vector3::zeros(), Vector3::new(0.0, 10.0 * deg, 0.0), 150, |_, eta| pitch = eta.y);
        assert!((pitch - 10.0 * deg).abs() < 0.5 * deg);
    }

    #[test]
    fn yaw_command_across_pi_takes_the_short_way() {
        let deg = core::f32::consts::PI / 180.0;
        let mut max_dev: f32 = 0.0;
        let mut last = 0.0;
        fly(Vector3::new(0.0, 0.0, 170.0 * deg), Vector3::new(0.0, 0.0, -170.0 * deg), 600, |_, eta| {
            // Going the short way, |ψ| stays ≥ 170°; the long way would pass through 0.
            max_dev = max_dev.max(180.0 * deg - eta.z.abs());
            last = eta.z;
        });
        // The long way would pass through 0 (a deviation of 180°); allow 10 % overshoot on the 20° turn.
        assert!(max_dev <= 12.0 * deg, "went the long way: {} deg", max_dev / deg);
        assert!((wrap_pi(last + 170.0 * deg)).abs() < 1.0 * deg, "yaw ended at {}", last / deg);
    }

    #[test]
    fn tilt_command_beyond_the_limit_is_held_at_the_limit() {
        let deg = core::f32::consts::PI / 180.0;
        let mut worst: f32 = 0.0;
        let mut last = Vector3::zeros();
        fly(Vector3::zeros(), Vector3::new(80.0 * deg, -80.0 * deg, 0.0), 300, |_, eta| {
            worst = worst.max(eta.x.abs()).max(eta.y.abs());
            last = eta;
        });
        // The command stops PLB_TILT_MARGIN inside MPC_TILTMAX_AIR; the body's overshoot stays inside the limit.
        let p = Params::new();
        let limit = p.get(crate::params::ParamId::MPC_TILTMAX_AIR) * deg;
        let cmd = limit - p.get(crate::params::ParamId::PLB_TILT_MARGIN) * deg;
        assert!(worst <= limit, "tilt reached {} deg", worst / deg);
        assert!((last.x - cmd).abs() < 0.3 * deg && (last.y + cmd).abs() < 0.3 * deg, "{last:?}");
    }
}
