//! Specific-thrust command to thrust, roll and pitch, with the tilt limit and yaw.
//!
//! Sheet (2.20)–(2.24), replacing the use of paper eq. 31–34. In: the specific-thrust command
//! `f_d` (NED, m/s², the acceleration the rotors must produce: hover is `-g e3`), the yaw command
//! ψ_d and the measured `R33 = cos φ cos θ`. Out: total thrust `T_d` \[N\] and Euler angles
//! `[φ_d, θ_d, ψ_d]` \[rad\], with `R_d e3 = -f_d / |f_d|` before the tilt limit.

use nalgebra::Vector3;

use crate::math::{GRAVITY_M_S2, clamp, finite3, fmax, fmin, sat, sin_cos};

/// Limits of the conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustAttLimits {
    /// Mass the controllers assume, m_hat \[kg\].
    pub mass_kg: f32,
    /// Tilt limit of the thrust from the vertical \[rad\] (PX4's MPC_TILTMAX_AIR: the whole
    /// tilt; the paper's ±30° was per axis).
    pub tilt_max_rad: f32,
    /// `tan(tilt_max_rad)`, computed once where the limits are set (it bounds the horizontal
    /// specific thrust against the vertical each step).
    pub tan_tilt_max: f32,
    /// Smallest total thrust \[N\] (4 f_min).
    pub thrust_min_n: f32,
    /// Largest total thrust \[N\] (0.9 · 4 f_max, keeping attitude headroom).
    pub thrust_max_n: f32,
}

/// Result of the conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustAttCmd {
    /// Total thrust command \[N\].
    pub thrust_n: f32,
    /// Attitude command `[φ_d, θ_d, ψ_d]` \[rad\].
    pub euler_rad: Vector3<f32>,
    /// The tilt limit cut roll or pitch.
    pub tilt_limited: bool,
    /// The thrust limits cut the thrust.
    pub thrust_limited: bool,
}

/// Smallest upward specific thrust (2.20): `f_d,z ≤ -0.2 g` keeps the thrust vector pointing up.
const MIN_UP_SPECIFIC_THRUST_M_S2: f32 = 0.2 * GRAVITY_M_S2;
/// Smallest `R33` used to tilt-compensate the thrust (2.24): `cos 45°`.
const MIN_TILT_COMPENSATION: f32 = core::f32::consts::FRAC_1_SQRT_2;

/// Convert `f_d` into thrust and attitude, (2.20)–(2.24).
///
/// Non-finite `f_d` or `yaw_rad` gives hover thrust, level attitude and both limit flags set.
pub fn thrust_attitude(
    f_d_ned_m_s2: &Vector3<f32>,
    yaw_rad: f32,
    r33_measured: f32,
    lim: &ThrustAttLimits,
) -> ThrustAttCmd {
    if !(finite3(f_d_ned_m_s2) && yaw_rad.is_finite()) {
        return ThrustAttCmd {
            thrust_n: clamp(lim.mass_kg * GRAVITY_M_S2, lim.thrust_min_n, lim.thrust_max_n),
            euler_rad: Vector3::zeros(),
            tilt_limited: true,
            thrust_limited: true,
        };
    }
    // (2.20) force upward thrust.
    let mut f =
        Vector3::new(f_d_ned_m_s2.x, f_d_ned_m_s2.y, fmin(f_d_ned_m_s2.z, -MIN_UP_SPECIFIC_THRUST_M_S2));
    // (2.23) the tilt limit, on the thrust's whole tilt from the vertical as PX4's
    // MPC_TILTMAX_AIR: the horizontal part is shortened, its direction and the vertical part
    // kept (altitude first). The paper's per-axis ±30° let a diagonal command tilt to 39°.
    let f_h2 = f.xy().norm_squared();
    let f_h_max = -f.z * lim.tan_tilt_max;
    let tilt_limited = f_h2 > f_h_max * f_h_max;
    if tilt_limited {
        let k = f_h_max / crate::math::sqrt(f_h2);
        f.x *= k;
        f.y *= k;
    }
    // (2.21) into the yaw frame.
    let (s_psi, c_psi) = sin_cos(yaw_rad);
    let fx = c_psi * f.x + s_psi * f.y;
    let fy = -s_psi * f.x + c_psi * f.y;
    let norm = f.norm();
    // (2.22) |f| ≥ 0.2 g > 0 here, so the division is safe.
    let phi = libm::asinf(clamp(fy / norm, -1.0, 1.0));
    let theta = libm::atan2f(-fx, -f.z);
    // Each angle is within the whole tilt; the bound only guards rounding.
    let phi_c = sat(phi, lim.tilt_max_rad);
    let theta_c = sat(theta, lim.tilt_max_rad);
    // (2.24) altitude priority: compensate the measured tilt, bounded at 45°.
    let r33 = if r33_measured.is_finite() { r33_measured } else { 1.0 };
    let thrust = lim.mass_kg * (-f.z) / fmax(r33, MIN_TILT_COMPENSATION);
    let thrust_c = clamp(thrust, lim.thrust_min_n, lim.thrust_max_n);
    ThrustAttCmd {
        thrust_n: thrust_c,
        euler_rad: Vector3::new(phi_c, theta_c, yaw_rad),
        tilt_limited,
        thrust_limited: thrust_c != thrust,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{e3, quat_from_euler};
    use nalgebra::Vector2;

    const LIM: ThrustAttLimits = ThrustAttLimits {
        mass_kg: 17.0,
        tilt_max_rad: 30.0 * core::f32::consts::PI / 180.0,
        tan_tilt_max: 0.577_350_26,
        thrust_min_n: 4.0 * 6.6,
        thrust_max_n: 0.9 * 4.0 * 132.4,
    };

    #[test]
    fn hover_gives_level_attitude_and_weight_thrust() {
        let c = thrust_attitude(&(-GRAVITY_M_S2 * e3()), 0.0, 1.0, &LIM);
        assert!(c.euler_rad.norm() < 1e-6);
        assert!((c.thrust_n - 17.0 * GRAVITY_M_S2).abs() < 1e-3);
        assert!(!c.tilt_limited && !c.thrust_limited);
    }

    #[test]
    fn forward_acceleration_pitches_nose_down_and_right_acceleration_rolls_right() {
        let fwd = thrust_attitude(&Vector3::new(2.0, 0.0, -GRAVITY_M_S2), 0.0, 1.0, &LIM);
        assert!(fwd.euler_rad.y < 0.0 && fwd.euler_rad.x.abs() < 1e-6);
        let right = thrust_attitude(&Vector3::new(0.0, 2.0, -GRAVITY_M_S2), 0.0, 1.0, &LIM);
        assert!(right.euler_rad.x > 0.0 && right.euler_rad.y.abs() < 1e-6);
    }

    #[test]
    fn commanded_attitude_points_thrust_along_minus_f_d_with_yaw() {
        let f = Vector3::new(1.5, -2.0, -9.0);
        for yaw in [0.0_f32, 0.7, -2.5] {
            let c = thrust_attitude(&f, yaw, 1.0, &LIM);
            let body_up_ned = quat_from_euler(&c.euler_rad) * (-e3());
            // Thrust acts along -z_B, so the body's up axis must point along f_d.
            let err = (body_up_ned - f / f.norm()).norm();
            assert!(err < 1e-5, "yaw {yaw}: {err}");
        }
    }

    #[test]
    fn tilt_limit_holds_for_any_command() {
        for (x, y) in [(50.0, 0.0), (0.0, -50.0), (-30.0, 40.0), (1e6, 1e6)] {
            let c = thrust_attitude(&Vector3::new(x, y, -1.0), 0.3, 1.0, &LIM);
            assert!(c.euler_rad.x.abs() <= LIM.tilt_max_rad + 1e-6);
            assert!(c.euler_rad.y.abs() <= LIM.tilt_max_rad + 1e-6);
            assert!(c.tilt_limited);
            assert!(c.thrust_n >= LIM.thrust_min_n && c.thrust_n <= LIM.thrust_max_n);
        }
    }

    /// The whole tilt, not each angle, is bounded: a diagonal command at 45° of heading is cut
    /// to the limit along its own direction (roll and pitch each 30° made 39° of tilt); a
    /// command inside the limit passes unchanged.
    #[test]
    fn the_tilt_limit_bounds_the_whole_tilt_along_the_commands_direction() {
        for (x, y, yaw) in [(20.0f32, 20.0f32, 0.0f32), (-15.0, 30.0, 0.4), (1e5, -1e5, -2.0)] {
            let c = thrust_attitude(&Vector3::new(x, y, -GRAVITY_M_S2), yaw, 1.0, &LIM);
            let up = quat_from_euler(&c.euler_rad) * (-e3());
            let tilt = libm::acosf(clamp(-up.z, -1.0, 1.0));
            assert!(c.tilt_limited && (tilt - LIM.tilt_max_rad).abs() < 1e-4, "tilt {tilt}");
            // Same horizontal direction as the command.
            let dir = Vector2::new(x, y).normalize();
            assert!((Vector2::new(up.x, up.y).normalize() - dir).norm() < 1e-4);
        }
        let inside = Vector3::new(3.0, -3.0, -GRAVITY_M_S2);
        let c = thrust_attitude(&inside, 0.0, 1.0, &LIM);
        let up = quat_from_euler(&c.euler_rad) * (-e3());
        assert!(!c.tilt_limited && (up - inside / inside.norm()).norm() < 1e-5);
    }

    #[test]
    fn downward_or_non_finite_commands_stay_safe() {
        let c = thrust_attitude(&Vector3::new(0.0, 0.0, 20.0), 0.0, 1.0, &LIM);
        assert!((c.thrust_n - (17.0 * 0.2 * GRAVITY_M_S2).max(LIM.thrust_min_n)).abs() < 1e-3);
        let n = thrust_attitude(&Vector3::new(f32::NAN, 0.0, -9.0), 0.0, 1.0, &LIM);
        assert!(n.thrust_n.is_finite() && n.euler_rad.norm() == 0.0 && n.tilt_limited);
    }
}
