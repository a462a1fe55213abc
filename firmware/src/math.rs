//! Frames, angles and small numeric helpers shared by the control laws.
//!
//! Conventions (sheet §0): world NED, body FRD, `v_ned = R v_frd` with `R = R(q_frd_to_ned)`.
//! Euler angles: ZYX intrinsic (yaw ψ, pitch θ, roll φ), `R = Rz(ψ) Ry(θ) Rx(φ)`, as in MAVLink
//! ATTITUDE; stored as `Vector3 [φ, θ, ψ]`.

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

/// Standard gravity \[m/s^2\].
pub const GRAVITY_M_S2: f32 = 9.80665;

/// `e3 = [0, 0, 1]`: points down in NED.
pub fn e3() -> Vector3<f32> {
    Vector3::new(0.0, 0.0, 1.0)
}

/// `max(a, b)` with IEEE maxNum semantics (a NaN operand is ignored: `fmax(NaN, b) = b`), as
/// `f32::max`, but written as compare and select. On the Cortex-M4 (FPv4-SP, no `vmaxnm`)
/// `f32::max` is a call into `fmaxf`; this is `vcmp` + a conditional move, inline.
#[inline(always)]
pub fn fmax(a: f32, b: f32) -> f32 {
    if a < b || a.is_nan() { b } else { a }
}

/// `min(a, b)` with IEEE minNum semantics (a NaN operand is ignored), as `f32::min`, in compare
/// and select (see [`fmax`]).
#[inline(always)]
pub fn fmin(a: f32, b: f32) -> f32 {
    if a > b || a.is_nan() { b } else { a }
}

/// Clamp `x` to `[-a, a]`. A NaN `x` gives `-a` (NaN operands are ignored, as by `f32::max`), so
/// check finiteness before clamping where NaN must be seen; never panics (unlike `f32::clamp`).
#[inline(always)]
pub fn sat(x: f32, a: f32) -> f32 {
    fmin(fmax(x, -a), a)
}

/// Clamp `x` to `[lo, hi]` without the panic of `f32::clamp` when `lo > hi` or a bound is NaN:
/// the same result as `x.max(lo).min(hi)`, in compare and select ([`fmax`], [`fmin`]).
#[inline(always)]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    fmin(fmax(x, lo), hi)
}

/// `(sin x, cos x)` in f32, without libm's `sinf`/`cosf` (which compute in f64: software
/// floating point on the Cortex-M4).
///
/// Reduction `x = q π/2 + r`, `|r| ≤ π/4`, with π/2 split in three parts (Cody–Waite; the
/// first two products are exact for `|q| < 2¹²`), then Cephes' `sinf`/`cosf` minimax polynomials
/// on `r` and the quadrant's signs. Error against the exact values, tested over
/// `|x| ≤ SIN_COS_MAX_ARG` (dense grid, against f64): at most [`SIN_COS_MAX_ERR`] absolute.
/// Beyond that range the error grows with `|x|` (reduction by a rounded π/2); a non-finite `x`
/// gives NaN.
pub fn sin_cos(x: f32) -> (f32, f32) {
    // π/2 = P1 + P2 + P3; P1 and P2 have few significant bits, so q·P1 and q·P2 are exact.
    const P1: f32 = 1.570_312_5;
    const P2: f32 = 4.837_513e-4;
    const P3: f32 = 7.549_79e-8;
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let t = x * core::f32::consts::FRAC_2_PI;
    // Round to nearest (`as` truncates toward zero and saturates, so it never panics).
    let q = if t >= 0.0 { (t + 0.5) as i32 } else { (t - 0.5) as i32 };
    let qf = q as f32;
    let r = ((x - qf * P1) - qf * P2) - qf * P3;
    let z = r * r;
    let s = ((-1.951_529_6e-4 * z + 8.332_161e-3) * z - 1.666_665_5e-1) * z * r + r;
    let c = ((2.443_315_7e-5 * z - 1.388_731_6e-3) * z + 4.166_664_6e-2) * z * z - 0.5 * z + 1.0;
    match q & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `|x|` up to which [`sin_cos`] keeps [`SIN_COS_MAX_ERR`] (radians).
pub const SIN_COS_MAX_ARG: f32 = 6000.0;
/// The tested absolute error bound of [`sin_cos`] over `|x| ≤ SIN_COS_MAX_ARG`.
pub const SIN_COS_MAX_ERR: f32 = 1.5e-7;

/// `e^x` in f32, without libm.
///
/// `x = n ln 2 + r`, `|r| ≤ ln 2 / 2` (ln 2 in two parts), Cephes' `expf` minimax polynomial on
/// `r`, and `2^n` built from its bits. Relative error at most [`EXP_MAX_REL_ERR`] over
/// `[-87.3, 88.7]` (tested on a dense grid against f64). Below −87.3 the result is 0 (the exact
/// value is below the smallest normal f32, 1.2e-38); above 88.72 it is +∞; NaN gives NaN.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    if x.is_nan() {
        return x;
    }
    if x < -87.3 {
        return 0.0;
    }
    if x > 88.72 {
        return f32::INFINITY;
    }
    let t = x * core::f32::consts::LOG2_E;
    let n = if t >= 0.0 { (t + 0.5) as i32 } else { (t - 0.5) as i32 };
    let nf = n as f32;
    let r = (x - nf * LN2_HI) - nf * LN2_LO;
    let z = r * r;
    let p = ((((1.987_569_1e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
        + 1.666_666_5e-1)
        * r
        + 0.5;
    let er = p * z + r + 1.0;
    // 2^n for n in [-126, 128]: the exponent field n + 127 (n = 128 as 2^127 · 2).
    let (n, extra) = if n > 127 { (127, 2.0) } else { (n, 1.0) };
    let bits = ((n + 127).max(1) as u32) << 23;
    er * f32::from_bits(bits) * extra
}

/// The tested relative error bound of [`exp`] over `[-87.3, 88.7]`.
pub const EXP_MAX_REL_ERR: f32 = 1.5e-7;

/// `√x` in f32, correctly rounded as IEEE 754 requires (so bit-identical on every target);
/// NaN for `x < 0`. On the Cortex-M4F/M7 (`thumbv7em-none-eabihf`, an FPU) it is the single
/// instruction `vsqrt.f32` (14 cycles, with two `vmov`s around it); libm's `sqrtf` has no Arm path and computes it in
/// integer software (~60 instructions). Elsewhere it is libm's `sqrtf`, which the host test
/// and the M4 image's self-check (`bench/m4`) compare against, bit for bit.
#[inline]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    {
        let r: u32;
        // The crate's one `unsafe`: an FPU instruction on registers. rustc gives `asm!` the
        // FPU's register class only with the double-precision `vfp2` feature, which the
        // Cortex-M4F lacks, so the operands pass through core registers and s14 is named as
        // clobbered (LLVM then keeps nothing live in it; the `vmov`s cost 1 cycle each).
        // SAFETY: `vmov`/`vsqrt.f32` read and write registers only (no memory, no stack); the
        // eabihf targets always have the single-precision FPU they need; s14 is declared
        // clobbered, and only the FPSCR's cumulative exception bits change besides.
        #[allow(unsafe_code)]
        unsafe {
            core::arch::asm!(
                "vmov s14, {x}",
                "vsqrt.f32 s14, s14",
                "vmov {r}, s14",
                x = in(reg) x.to_bits(),
                r = lateout(reg) r,
                out("s14") _,
                options(pure, nomem, nostack),
            );
        }
        f32::from_bits(r)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    {
        libm::sqrtf(x)
    }
}

/// `1/√x` in f32 for normal `x > 0`: the bit-level initial guess (magic constant 0x5f375a86)
/// and three Newton steps, relative error at most [`RSQRT_MAX_REL_ERR`] (tested over
/// `[1e-30, 1e30]`): about 15 instructions and no division, where [`sqrt`] and a divide
/// would take two 14-cycle FPU instructions. Zero, negative, subnormal or non-finite `x` give garbage:
/// callers guard.
#[inline]
pub fn rsqrt(x: f32) -> f32 {
    let mut y = f32::from_bits(0x5f37_5a86u32.wrapping_sub(x.to_bits() >> 1));
    let hx = 0.5 * x;
    y *= 1.5 - hx * y * y;
    y *= 1.5 - hx * y * y;
    y *= 1.5 - hx * y * y;
    y
}

/// The tested relative error bound of [`rsqrt`].
pub const RSQRT_MAX_REL_ERR: f32 = 2e-7;

/// `|v|`, as nalgebra's `norm()` computes it (`√` of `norm_squared()`, the same sum of squares)
/// but with [`sqrt`]: the same bits (both square roots are correctly rounded), and on the
/// Cortex-M4F `vsqrt.f32` instead of a call into libm's integer `sqrtf` (nalgebra's `norm()`
/// goes through simba to libm). For the norms on the flight core's path.
#[inline]
pub fn norm<const D: usize>(v: &SVector<f32, D>) -> f32 {
    sqrt(v.norm_squared())
}

/// True if every component is finite. Not inlined: one copy for its thirty-odd call sites (flash;
/// a call costs a few instructions).
#[inline(never)]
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
    let (sp, cp) = sin_cos(eta.x);
    let (st, ct) = sin_cos(eta.y);
    let ct = guard_cos(ct);
    let tt = st / ct;
    Matrix3::new(1.0, sp * tt, cp * tt, 0.0, cp, -sp, 0.0, sp / ct, cp / ct)
}

/// `W(η) = E(η)^-1`: `ω = W(η) η̇` (sheet (1.4)).
pub fn body_rate_matrix(eta: &Vector3<f32>) -> Matrix3<f32> {
    let (sp, cp) = sin_cos(eta.x);
    let (st, ct) = sin_cos(eta.y);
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

    /// `sqrt` is correctly rounded: equal, bit for bit, to libm's `sqrtf`, to std's, and to
    /// the f64 square root rounded to f32 (exact: f64 carries more than 2·24 + 2 bits), over
    /// one in 127 of every non-negative f32 bit pattern and the special values.
    #[test]
    fn sqrt_is_correctly_rounded() {
        let check = |x: f32| {
            let r = sqrt(x);
            let want = (f64::from(x)).sqrt() as f32;
            if want.is_nan() {
                assert!(r.is_nan() && libm::sqrtf(x).is_nan(), "sqrt({x:e}) = {r:e}");
            } else {
                assert_eq!(r.to_bits(), want.to_bits(), "sqrt({x:e}) = {r:e}, want {want:e}");
                assert_eq!(r.to_bits(), libm::sqrtf(x).to_bits(), "libm, {x:e}");
                assert_eq!(r.to_bits(), x.sqrt().to_bits(), "std, {x:e}");
            }
        };
        for bits in (0..=0x7f80_0000u32).step_by(127) {
            check(f32::from_bits(bits));
        }
        for x in [0.0, -0.0, f32::MIN_POSITIVE, 1e-45, 1.0, 2.0, 4.0, f32::MAX, f32::INFINITY, -1.0, f32::NAN]
        {
            check(x);
        }
        assert_eq!(sqrt(-0.0).to_bits(), (-0.0f32).to_bits());
    }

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
    fn sin_cos_error_is_within_its_bound() {
        let mut worst: f64 = 0.0;
        let steps = 2_000_000;
        for i in 0..=steps {
            let x = -SIN_COS_MAX_ARG + 2.0 * SIN_COS_MAX_ARG * (i as f32 / steps as f32);
            let (s, c) = sin_cos(x);
            let xd = f64::from(x);
            worst = worst.max((f64::from(s) - libm::sin(xd)).abs()).max((f64::from(c) - libm::cos(xd)).abs());
        }
        // Small arguments, where the cascade's angles live, on a finer grid.
        for i in 0..=200_000 {
            let x = -4.0 + 8.0 * (i as f32 / 200_000.0);
            let (s, c) = sin_cos(x);
            let xd = f64::from(x);
            worst = worst.max((f64::from(s) - libm::sin(xd)).abs()).max((f64::from(c) - libm::cos(xd)).abs());
        }
        std::println!("sin_cos: worst absolute error {worst:.3e}");
        assert!(worst <= f64::from(SIN_COS_MAX_ERR), "{worst}");
        assert!(sin_cos(f32::NAN).0.is_nan() && sin_cos(f32::INFINITY).1.is_nan());
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }

    #[test]
    fn exp_error_is_within_its_bound() {
        let mut worst: f64 = 0.0;
        let steps = 2_000_000;
        for i in 0..=steps {
            let x = -87.3 + (88.7 + 87.3) * (i as f32 / steps as f32);
            let e = libm::exp(f64::from(x));
            worst = worst.max((f64::from(exp(x)) - e).abs() / e);
        }
        for i in 0..=200_000 {
            let x = -20.0 * (i as f32 / 200_000.0);
            let e = libm::exp(f64::from(x));
            worst = worst.max((f64::from(exp(x)) - e).abs() / e);
        }
        std::println!("exp: worst relative error {worst:.3e}");
        assert!(worst <= f64::from(EXP_MAX_REL_ERR), "{worst}");
        assert_eq!(exp(-100.0), 0.0);
        assert_eq!(exp(f32::NEG_INFINITY), 0.0);
        assert_eq!(exp(100.0), f32::INFINITY);
        assert!(exp(f32::NAN).is_nan());
        assert_eq!(exp(0.0), 1.0);
    }

    #[test]
    fn rsqrt_error_is_within_its_bound() {
        let mut worst: f64 = 0.0;
        let mut x = 1e-30f32;
        while x < 1e30 {
            let r = 1.0 / f64::from(x).sqrt();
            worst = worst.max((f64::from(rsqrt(x)) - r).abs() / r);
            x *= 1.000_37;
        }
        std::println!("rsqrt: worst relative error {worst:.3e}");
        assert!(worst <= f64::from(RSQRT_MAX_REL_ERR), "{worst}");
    }

    #[test]
    fn compare_select_min_max_match_the_ieee_ones() {
        let v = [f32::NAN, f32::NEG_INFINITY, -3.5, -0.0, 0.0, 1.0, 2.5, f32::INFINITY];
        for &a in &v {
            for &b in &v {
                let (mx, mn) = (fmax(a, b), fmin(a, b));
                let (emx, emn) = (a.max(b), a.min(b));
                assert!(mx == emx || (mx.is_nan() && emx.is_nan()), "max {a} {b}");
                assert!(mn == emn || (mn.is_nan() && emn.is_nan()), "min {a} {b}");
                for &c in &v {
                    let (x, y) = (clamp(a, b, c), a.max(b).min(c));
                    assert!(x == y || (x.is_nan() && y.is_nan()), "clamp {a} {b} {c}");
                }
            }
        }
    }

    #[test]
    fn sat_never_panics_on_nan() {
        assert!(sat(f32::NAN, 1.0).is_nan() || sat(f32::NAN, 1.0).abs() <= 1.0);
        assert_eq!(clamp(5.0, 2.0, 1.0), 1.0);
        assert_eq!(sat(-3.0, 2.0), -2.0);
    }
}
