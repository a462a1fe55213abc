//! Frames, angles and small numeric helpers shared by the control laws.
//!
//! Conventions (sheet §0): world NED, body FRD, `v_ned = R v_frd` with `R = R(q_frd_to_ned)`.
//! Euler angles: ZYX intrinsic (yaw ψ, pitch θ, roll φ), `R = Rz(ψ) Ry(θ) Rx(φ)`, as in MAVLink
//! ATTITUDE; stored as `Vector3 [φ, θ, ψ]`.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// Standard gravity \[m/s^2\].
pub const GRAVITY_M_S2: f32 = 9.80665;

/// `e3 = [0, 0, 1]`: points down in NED.
pub fn e3() -> Vector3<f32> {
    Vector3::new(0.0, 0.0, 1.0)
}

/// Clamp `x` to `[-a, a]`. A NaN `x` gives `-a` (`f32::max` ignores NaN), so check
/// finiteness before clamping where NaN must be seen; never panics (unlike `f32::clamp`).
pub fn sat(x: f32, a: f32) -> f32 {
    x.max(-a).min(a)
}

/// Clamp `x` to `[lo, hi]` without the panic of `f32::clamp` when `lo > hi` or a bound is NaN.
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    x.max(lo).min(hi)
}

/// True if every component is finite.
pub fn finite3(v: &Vector3<f32>) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Map an angle into `(-π, π]`.
pub fn wrap_pi(a: f32) -> f32 {
    use core::f32::consts::PI;
    if !a.is_finite() {
        return a;
    }
    let mut w = libm::fmodf(a + PI, 2.0 * PI);
    if w < 0.0 {
        w += 2.0 * PI;
    }
    let w = w - PI;
    if w <= -PI { w + 2.0 * PI } else { w }
}

/// Euler angles `[φ, θ, ψ]` (ZYX) of `q_frd_to_ned`, sheet (1.4).
pub fn euler_zyx(q_frd_to_ned: &UnitQuaternion<f32>) -> Vector3<f32> {
    let r = q_frd_to_ned.to_rotation_matrix();
    let m = r.matrix();
    let phi = libm::atan2f(m[(2, 1)], m[(2, 2)]);
    let theta = -libm::asinf(clamp(m[(2, 0)], -1.0, 1.0));
    let psi = libm::atan2f(m[(1, 0)], m[(0, 0)]);
    Vector3::new(phi, theta, psi)
}

/// The attitude with Euler angles `[φ, θ, ψ]` (ZYX).
pub fn quat_from_euler(eta: &Vector3<f32>) -> UnitQuaternion<f32> {
    // nalgebra's from_euler_angles(roll, pitch, yaw) is R = Rz(yaw) Ry(pitch) Rx(roll).
    UnitQuaternion::from_euler_angles(eta.x, eta.y, eta.z)
}

/// `E(η)`: `η̇ = E(η) ω` (sheet (1.4)). Singular at θ = ±90°, far outside the ±30° envelope.
pub fn euler_rate_matrix(eta: &Vector3<f32>) -> Matrix3<f32> {
    let (sp, cp) = (libm::sinf(eta.x), libm::cosf(eta.x));
    let ct = guard_cos(libm::cosf(eta.y));
    let tt = libm::sinf(eta.y) / ct;
    Matrix3::new(1.0, sp * tt, cp * tt, 0.0, cp, -sp, 0.0, sp / ct, cp / ct)
}

/// `W(η) = E(η)^-1`: `ω = W(η) η̇` (sheet (1.4)).
pub fn body_rate_matrix(eta: &Vector3<f32>) -> Matrix3<f32> {
    let (sp, cp) = (libm::sinf(eta.x), libm::cosf(eta.x));
    let (st, ct) = (libm::sinf(eta.y), libm::cosf(eta.y));
    Matrix3::new(1.0, 0.0, -st, 0.0, cp, sp * ct, 0.0, -sp, cp * ct)
}

/// Keep |cos θ| away from zero so that `E(η)` stays finite (θ = ±89.4° at most).
fn guard_cos(c: f32) -> f32 {
    const MIN_ABS_COS: f32 = 0.01;
    if c.abs() < MIN_ABS_COS { if c < 0.0 { -MIN_ABS_COS } else { MIN_ABS_COS } } else { c }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn euler_round_trip_and_sign_conventions() {
        let eta = Vector3::new(0.3, -0.2, 1.1);
        let back = euler_zyx(&quat_from_euler(&eta));
        assert!((back - eta).norm() < 1e-5, "{back:?}");
        // Positive roll puts the right wing (+y body) down (+z NED).
        let q = quat_from_euler(&Vector3::new(0.2, 0.0, 0.0));
        assert!((q * Vector3::y()).z > 0.0);
        // Positive pitch puts the nose (+x body) up (-z NED).
        let q = quat_from_euler(&Vector3::new(0.0, 0.2, 0.0));
        assert!((q * Vector3::x()).z < 0.0);
        // Positive yaw turns the nose from North toward East.
        let q = quat_from_euler(&Vector3::new(0.0, 0.0, 0.2));
        assert!((q * Vector3::x()).y > 0.0);
    }

    #[test]
    fn rate_matrices_are_inverse_and_match_finite_differences() {
        let eta = Vector3::new(0.4, -0.3, 0.7);
        let prod = euler_rate_matrix(&eta) * body_rate_matrix(&eta);
        assert!((prod - Matrix3::identity()).norm() < 1e-5);
        // Integrate the quaternion with body rate ω for a tiny time; Euler angles move by E ω dt.
        let omega = Vector3::new(0.5, -0.2, 0.3);
        let h = 1e-3;
        let q0 = quat_from_euler(&eta);
        let q1 = q0 * UnitQuaternion::from_scaled_axis(omega * h);
        let d_eta = (euler_zyx(&q1) - eta) / h;
        assert!((d_eta - euler_rate_matrix(&eta) * omega).norm() < 2e-2, "{d_eta:?}");
    }

    #[test]
    fn wrap_maps_into_half_open_interval() {
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-5);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-5);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-6);
        assert!((wrap_pi(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-5);
    }

    #[test]
    fn sat_never_panics_on_nan() {
        assert!(sat(f32::NAN, 1.0).is_nan() || sat(f32::NAN, 1.0).abs() <= 1.0);
        assert_eq!(clamp(5.0, 2.0, 1.0), 1.0);
        assert_eq!(sat(-3.0, 2.0), -2.0);
    }
}
