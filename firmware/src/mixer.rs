//! Quad-X mixer with saturation priority: sheet §1.6, equations (1.20)–(1.23).
//!
//! Rotor numbering and spin (PX4 quad-X), positions in FRD body axes, `d = L_arm/√2` \[m\]:
//!
//! | i | position    | (x_i, y_i) | spin | s_i |
//! |---|-------------|------------|------|-----|
//! | 1 | front-right | (+d, +d)   | CCW  | +1  |
//! | 2 | rear-left   | (−d, −d)   | CCW  | +1  |
//! | 3 | front-left  | (+d, −d)   | CW   | −1  |
//! | 4 | rear-right  | (−d, +d)   | CW   | −1  |
//!
//! Sign convention: thrust acts along `−z_B`, so rotor i gives `τ = r_i × (−f_i e3) =
//! (−y_i f_i, x_i f_i, 0)`; a CCW rotor (seen from above) gives a positive yaw reaction torque
//! `s_i c_m f_i` on the FRD body (PX4 `CA_ROTOR_KM > 0`). Hence (1.21):
//!
//! ```text
//! \[T, τ_x, τ_y, τ_z\]ᵀ = B f,   B = [\[  1,   1,    1,    1  \],
//!                                   \[ −d,   d,    d,   −d  \],
//!                                   \[  d,  −d,    d,   −d  \],
//!                                   \[ c_m, c_m, −c_m, −c_m \]]
//! ```
//!
//! with `T` \[N\] the total thrust, `τ` \[N m\] the body torque (FRD) and `f_i` \[N\] the rotor thrusts.
//! (1.22) is `f = B⁻¹ u`; (1.23) turns a thrust into a speed command `ω_cmd = √(f/k_f)`, reported
//! normalised as `ω_cmd/ω_max = √(f/f_max)`.
//!
//! Saturation priority (sheet §1.6, "drop yaw first"): roll/pitch torque before thrust before yaw
//! torque. See [`mix`].

use nalgebra::Vector3;

use crate::math::{clamp, fmax, fmin};

/// Yaw-torque sign `s_i` of rotor i: +1 for CCW (rotors 1, 2), −1 for CW (rotors 3, 4).
const SPIN: [f32; 4] = [1.0, 1.0, -1.0, -1.0];
/// Roll-torque row of B divided by d: `−y_i/d`.
const ROLL_ROW: [f32; 4] = [-1.0, 1.0, 1.0, -1.0];
/// Pitch-torque row of B divided by d: `x_i/d`.
const PITCH_ROW: [f32; 4] = [1.0, -1.0, 1.0, -1.0];

/// Airframe constants of the mixer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Airframe {
    /// Rotor offset `d = L_arm/√2` along each body axis \[m\].
    pub arm_d_m: f32,
    /// Torque-to-thrust ratio `c_m = k_m/k_f` \[m\] (1.20).
    pub c_m_m: f32,
    /// Thrust coefficient `k_f` in `f = k_f ω²` \[N/(rad/s)²\] (1.20).
    pub k_f: f32,
    /// Minimum (idle) rotor thrust \[N\].
    pub f_min_n: f32,
    /// Maximum rotor thrust \[N\].
    pub f_max_n: f32,
}

/// Why an [`Airframe`] was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AirframeError {
    /// `arm_d_m` is not finite and positive.
    Arm,
    /// `c_m_m` is not finite and positive.
    TorqueRatio,
    /// `k_f` is not finite and positive.
    ThrustCoefficient,
    /// Not `0 ≤ f_min_n < f_max_n < ∞`.
    ThrustRange,
}

impl Airframe {
    /// The paper's 27 kg spraying drone (sheet §1.7): L_arm = 0.89 m (d = 0.629 m),
    /// c_m = 0.035 m, k_f = 1.046e-3 N/(rad/s)², f_max = 132.4 N (T/W = 2 at 27 kg),
    /// f_min = 6.6 N (5 % idle).
    pub const PAPER: Airframe =
        Airframe { arm_d_m: 0.629, c_m_m: 0.035, k_f: 1.046e-3, f_min_n: 6.6, f_max_n: 132.4 };

    /// Rotor speed at `f_max_n`, `ω_max = √(f_max/k_f)` \[rad/s\] (356 rad/s for [`Self::PAPER`]).
    pub fn omega_max_rad_s(&self) -> f32 {
        crate::math::sqrt(self.f_max_n / self.k_f)
    }

    /// Checks the ranges documented on the fields. [`mix`] assumes a valid airframe; call this
    /// when parameters are loaded.
    pub fn validate(&self) -> Result<(), AirframeError> {
        let positive = |x: f32| x.is_finite() && x > 0.0;
        if !positive(self.arm_d_m) {
            return Err(AirframeError::Arm);
        }
        if !positive(self.c_m_m) {
            return Err(AirframeError::TorqueRatio);
        }
        if !positive(self.k_f) {
            return Err(AirframeError::ThrustCoefficient);
        }
        if !(self.f_min_n >= 0.0 && self.f_max_n.is_finite() && self.f_min_n < self.f_max_n) {
            return Err(AirframeError::ThrustRange);
        }
        Ok(())
    }
}

/// Wrench: total thrust `T` \[N, along −z_B, positive up for a level vehicle\] and body torque
/// `τ` \[N m, FRD: roll, pitch, yaw\].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wrench {
    /// Total thrust T \[N\].
    pub thrust_n: f32,
    /// Body torque τ \[N m\], FRD.
    pub torque_frd_nm: Vector3<f32>,
}

/// Which parts of the commanded wrench the mixer could not deliver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Saturation {
    /// Yaw torque reduced (λ < 1).
    pub yaw: bool,
    /// Total thrust shifted to fit the rotor limits.
    pub thrust: bool,
    /// Roll/pitch torque scaled down (its spread alone exceeded `f_max − f_min`).
    pub roll_pitch: bool,
}

impl Saturation {
    /// True if any part of the wrench was not delivered.
    pub fn any(&self) -> bool {
        self.yaw || self.thrust || self.roll_pitch
    }
}

/// Result of [`mix`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MixOutput {
    /// Rotor thrusts f_i \[N\], each in `[f_min_n, f_max_n]`.
    pub thrust_n: [f32; 4],
    /// Normalised speed commands `ω_cmd,i/ω_max = √(f_i/f_max)` in `[0, 1]` (1.23).
    pub speed_cmd: [f32; 4],
    /// Wrench of the final thrusts, `B f` (1.21).
    pub achieved: Wrench,
    /// What was given up.
    pub saturated: Saturation,
}

/// `B f` (1.21): the wrench produced by rotor thrusts `f` \[N\].
pub fn effect(f: &[f32; 4], a: &Airframe) -> Wrench {
    let mut w = Wrench { thrust_n: 0.0, torque_frd_nm: Vector3::zeros() };
    for (((&fi, roll), pitch), spin) in f.iter().zip(ROLL_ROW).zip(PITCH_ROW).zip(SPIN) {
        w.thrust_n += fi;
        w.torque_frd_nm.x += a.arm_d_m * roll * fi;
        w.torque_frd_nm.y += a.arm_d_m * pitch * fi;
        w.torque_frd_nm.z += a.c_m_m * spin * fi;
    }
    w
}

/// Per-rotor parts of `B⁻¹ u` (1.22): (thrust, roll/pitch, yaw), each \[N\].
fn split(w: &Wrench, a: &Airframe) -> ([f32; 4], [f32; 4], [f32; 4]) {
    let t = 0.25 * w.thrust_n;
    let tx = 0.25 * w.torque_frd_nm.x / a.arm_d_m;
    let ty = 0.25 * w.torque_frd_nm.y / a.arm_d_m;
    let tz = 0.25 * w.torque_frd_nm.z / a.c_m_m;
    let rp = per_rotor(&ROLL_ROW, &PITCH_ROW, |roll, pitch| roll * tx + pitch * ty);
    ([t; 4], rp, SPIN.map(|spin| spin * tz))
}

/// `[op(a_i, b_i)]` for the four rotors.
fn per_rotor(a: &[f32; 4], b: &[f32; 4], op: impl Fn(f32, f32) -> f32) -> [f32; 4] {
    let mut out = [0.0; 4];
    for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
        *o = op(x, y);
    }
    out
}

/// `B⁻¹ u` (1.22), unsaturated: rotor thrusts \[N\] that produce `w` exactly (they may lie outside
/// the rotor limits or be negative). Non-finite input gives non-finite output; use [`mix`] for
/// commands.
pub fn allocate(w: &Wrench, a: &Airframe) -> [f32; 4] {
    let (t, rp, yaw) = split(w, a);
    per_rotor(&per_rotor(&t, &rp, |a, b| a + b), &yaw, |a, b| a + b)
}

fn max4(x: &[f32; 4]) -> f32 {
    x.iter().copied().fold(f32::NEG_INFINITY, fmax)
}

fn min4(x: &[f32; 4]) -> f32 {
    x.iter().copied().fold(f32::INFINITY, fmin)
}

/// Rotor thrusts and speed commands for the wrench `w`, with saturation priority
/// roll/pitch > thrust > yaw (sheet §1.6):
///
/// 1. `f = T/4 + roll/pitch part of B⁻¹ u` (1.22), without τ_z.
/// 2. If the roll/pitch spread `max − min` exceeds `f_max − f_min`, scale the roll/pitch part down
///    to fit (direction of `(τ_x, τ_y)` kept; flag `roll_pitch`).
/// 3. Shift all f_i by one common offset to fit `[f_min, f_max]`: T is given up, τ_x, τ_y are not
///    (flag `thrust`).
/// 4. Add the largest fraction `λ ∈ [0, 1]` of the yaw part that keeps every f_i in the limits
///    (flag `yaw` if λ < 1). Thrust is not traded for yaw.
/// 5. Clip to `[f_min, f_max]` as a last resort (rounding only, after steps 2–4).
///
/// `achieved` is `B f` of the final thrusts. Non-finite wrench input: all rotors at `f_min`
/// (idle, not off, so the vehicle keeps attitude authority on the next valid command) with every
/// flag set. An airframe that fails [`Airframe::validate`] gives all-zero thrusts and speed
/// commands with every flag set. Never panics.
pub fn mix(w: &Wrench, a: &Airframe) -> MixOutput {
    let all = Saturation { yaw: true, thrust: true, roll_pitch: true };
    if a.validate().is_err() {
        return MixOutput {
            thrust_n: [0.0; 4],
            speed_cmd: [0.0; 4],
            achieved: Wrench { thrust_n: 0.0, torque_frd_nm: Vector3::zeros() },
            saturated: all,
        };
    }
    let (f_min, f_max) = (a.f_min_n, a.f_max_n);
    let finite = w.thrust_n.is_finite() && w.torque_frd_nm.iter().all(|x| x.is_finite());
    let (f, saturated) = if finite { allocate_prioritised(w, a) } else { ([f_min; 4], all) };
    // Step 5: last-resort clip (NaN is impossible here, but the pattern cannot panic anyway).
    let f = f.map(|x| clamp(x, f_min, f_max));
    MixOutput {
        thrust_n: f,
        speed_cmd: f.map(|x| fmin(crate::math::sqrt(fmax(x / f_max, 0.0)), 1.0)),
        achieved: effect(&f, a),
        saturated,
    }
}

/// Steps 1–4 of [`mix`], for a finite wrench and a valid airframe.
fn allocate_prioritised(w: &Wrench, a: &Airframe) -> ([f32; 4], Saturation) {
    let (f_min, f_max) = (a.f_min_n, a.f_max_n);
    let range = f_max - f_min;
    let mut sat = Saturation::default();
    let (t, mut rp, yaw) = split(w, a);

    // Step 2: roll/pitch alone must fit in the rotor range.
    let spread = max4(&rp) - min4(&rp);
    if spread > range {
        let scale = range / spread;
        rp = rp.map(|x| x * scale);
        sat.roll_pitch = true;
    }

    // Step 3: common offset (spread ≤ range, so at most one side can be violated).
    let mut f = per_rotor(&t, &rp, |a, b| a + b);
    let (hi, lo) = (max4(&f), min4(&f));
    let offset = if hi > f_max {
        f_max - hi
    } else if lo < f_min {
        f_min - lo
    } else {
        0.0
    };
    if offset != 0.0 {
        f = f.map(|x| x + offset);
        sat.thrust = true;
    }

    // Step 4: largest λ ∈ [0, 1] with f_min ≤ f_i + λ yaw_i ≤ f_max for every rotor.
    let mut lambda: f32 = 1.0;
    for (&y, &fi) in yaw.iter().zip(&f) {
        let room = if y > 0.0 { f_max - fi } else { fi - f_min };
        let need = y.abs();
        if need > room {
            lambda = fmin(lambda, fmax(room, 0.0) / need);
        }
    }
    if lambda < 1.0 {
        sat.yaw = true;
    }
    for (fi, &y) in f.iter_mut().zip(&yaw) {
        *fi += lambda * y;
    }
    (f, sat)
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use proptest::prelude::*;

    const A: Airframe = Airframe::PAPER;
    /// Standard gravity \[m/s²\] (sheet §0).
    const G_M_S2: f32 = 9.80665;
    /// Vehicle plus payload at take-off \[kg\] (sheet §1.7: 17 kg + 10 kg).
    const MASS_KG: f32 = 27.0;
    const HOVER_T_N: f32 = MASS_KG * G_M_S2;

    fn wrench(t: f32, tx: f32, ty: f32, tz: f32) -> Wrench {
        Wrench { thrust_n: t, torque_frd_nm: Vector3::new(tx, ty, tz) }
    }

    fn rel_err(a: &Wrench, b: &Wrench) -> f32 {
        let scale = b.thrust_n.abs().max(b.torque_frd_nm.norm()).max(1.0);
        let d = (a.thrust_n - b.thrust_n).abs().max((a.torque_frd_nm - b.torque_frd_nm).norm());
        d / scale
    }

    #[test]
    fn allocate_then_effect_is_identity() {
        for w in [
            wrench(HOVER_T_N, 0.0, 0.0, 0.0),
            wrench(HOVER_T_N, 20.0, -30.0, 4.0),
            wrench(-50.0, 1000.0, 2.0, -40.0),
            wrench(0.0, 0.0, 0.0, 1.0),
        ] {
            let back = effect(&allocate(&w, &A), &A);
            assert!(rel_err(&back, &w) < 1.0e-4, "{w:?} -> {back:?}");
        }
    }

    #[test]
    fn effect_then_allocate_is_identity() {
        // B⁻¹ B = I on the rotor side as well.
        let f = [10.0, 70.0, 33.0, 120.0];
        let back = allocate(&effect(&f, &A), &A);
        for i in 0..4 {
            assert!((back[i] - f[i]).abs() < 1.0e-4 * f[i], "{back:?}");
        }
    }

    #[test]
    fn unsaturated_mix_returns_commanded_wrench() {
        let w = wrench(HOVER_T_N, 15.0, -10.0, 3.0);
        let out = mix(&w, &A);
        assert_eq!(out.saturated, Saturation::default());
        assert!(!out.saturated.any());
        assert!(rel_err(&out.achieved, &w) < 1.0e-5, "{:?}", out.achieved);
        let f = allocate(&w, &A);
        assert_eq!(out.thrust_n, f);
    }

    #[test]
    fn motor_1_alone_rolls_left_pitches_up_yaws_right() {
        // Front-right CCW rotor: τ_x = −d f < 0, τ_y = d f > 0, τ_z = c_m f > 0.
        let w = effect(&[1.0, 0.0, 0.0, 0.0], &A);
        assert!(w.torque_frd_nm.x < 0.0 && w.torque_frd_nm.y > 0.0 && w.torque_frd_nm.z > 0.0);
        assert_eq!(w.thrust_n, 1.0);
        assert!((w.torque_frd_nm.x + A.arm_d_m).abs() < 1.0e-7);
        assert!((w.torque_frd_nm.z - A.c_m_m).abs() < 1.0e-7);
    }

    #[test]
    fn each_motor_torque_signs_follow_position_and_spin() {
        // (sign τ_x, sign τ_y, sign τ_z): τ_x = −y f, τ_y = x f, τ_z = s c_m f.
        let expected = [(-1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, -1.0), (-1.0, -1.0, -1.0)];
        for (i, e) in expected.iter().enumerate() {
            let mut f = [0.0; 4];
            f[i] = 1.0;
            let t = effect(&f, &A).torque_frd_nm;
            assert_eq!((t.x.signum(), t.y.signum(), t.z.signum()), *e, "motor {}", i + 1);
        }
    }

    /// Left/right mirror (y → −y): rotors 1 ↔ 3 and 2 ↔ 4 swap, spin flips, so τ_x and τ_z
    /// change sign. Front/back mirror (x → −x): 1 ↔ 4, 2 ↔ 3, τ_y and τ_z change sign.
    fn assert_mirrored(w: &Wrench, mirror: &Wrench, perm: [usize; 4]) {
        let a = mix(w, &A);
        let b = mix(mirror, &A);
        for (i, &j) in perm.iter().enumerate() {
            assert!(
                (a.thrust_n[i] - b.thrust_n[j]).abs() < 1.0e-4,
                "{w:?}: {:?} vs {:?}",
                a.thrust_n,
                b.thrust_n
            );
        }
        assert_eq!(a.saturated, b.saturated);
    }

    #[test]
    fn mirrored_torques_give_mirrored_motor_sets() {
        for (t, tx, ty, tz) in [
            (HOVER_T_N, 20.0, 5.0, 2.0),
            (HOVER_T_N, 300.0, 40.0, 20.0), // roll/pitch and yaw saturated
            (500.0, 60.0, -10.0, -5.0),     // thrust saturated
        ] {
            let w = wrench(t, tx, ty, tz);
            assert_mirrored(&w, &wrench(t, -tx, ty, -tz), [2, 3, 0, 1]);
            assert_mirrored(&w, &wrench(t, tx, -ty, -tz), [3, 2, 1, 0]);
        }
        // Pure roll: ±τ_x gives the left and right pairs swapped.
        let p = mix(&wrench(HOVER_T_N, 30.0, 0.0, 0.0), &A).thrust_n;
        let m = mix(&wrench(HOVER_T_N, -30.0, 0.0, 0.0), &A).thrust_n;
        assert_eq!([p[0], p[1], p[2], p[3]], [m[2], m[3], m[0], m[1]]);
        assert!(p[0] < p[2], "positive roll (right wing down) lowers the right rotors");
    }

    #[test]
    fn large_yaw_with_roll_keeps_roll_pitch_and_thrust() {
        // Yaw authority at a 27 kg hover is about ±9 N m (sheet §1.7); ask for much more.
        let w = wrench(HOVER_T_N, 40.0, -15.0, 30.0);
        let out = mix(&w, &A);
        assert!(out.saturated.yaw);
        assert!(!out.saturated.thrust && !out.saturated.roll_pitch);
        let got = out.achieved;
        assert!((got.thrust_n - w.thrust_n).abs() < 1.0e-4 * w.thrust_n);
        assert!((got.torque_frd_nm.x - 40.0).abs() < 1.0e-3);
        assert!((got.torque_frd_nm.y + 15.0).abs() < 1.0e-3);
        assert!(got.torque_frd_nm.z > 0.0 && got.torque_frd_nm.z < 30.0);
        // λ is the largest feasible fraction: some rotor sits on a limit.
        let on_limit =
            out.thrust_n.iter().any(|&f| (f - A.f_max_n).abs() < 1.0e-3 || (f - A.f_min_n).abs() < 1.0e-3);
        assert!(on_limit, "{:?}", out.thrust_n);
    }

    #[test]
    fn excess_thrust_with_roll_keeps_roll_and_reduces_thrust() {
        let w = wrench(4.0 * A.f_max_n, 60.0, 0.0, 0.0);
        let out = mix(&w, &A);
        assert!(out.saturated.thrust && !out.saturated.roll_pitch && !out.saturated.yaw);
        assert!((out.achieved.torque_frd_nm.x - 60.0).abs() < 1.0e-3);
        assert!(out.achieved.torque_frd_nm.yz().norm() < 1.0e-3);
        // Shift by the roll spread: T = 4 f_max − 4 · τ_x/(4 d).
        let expected_t = 4.0 * A.f_max_n - 60.0 / A.arm_d_m;
        assert!((out.achieved.thrust_n - expected_t).abs() < 1.0e-3 * expected_t);
        assert!(out.achieved.thrust_n < w.thrust_n);
    }

    #[test]
    fn low_thrust_raises_collective_to_keep_torque() {
        let w = wrench(0.0, -20.0, 10.0, 0.0);
        let out = mix(&w, &A);
        assert!(out.saturated.thrust && !out.saturated.roll_pitch);
        assert!((out.achieved.torque_frd_nm - w.torque_frd_nm).norm() < 1.0e-3);
        assert!(out.achieved.thrust_n > 4.0 * A.f_min_n);
    }

    #[test]
    fn excess_roll_pitch_is_scaled_keeping_direction() {
        let w = wrench(HOVER_T_N, 600.0, -300.0, 5.0);
        let out = mix(&w, &A);
        assert!(out.saturated.roll_pitch);
        let t = out.achieved.torque_frd_nm;
        assert!((t.x / t.y - (-2.0)).abs() < 1.0e-4, "{t:?}");
        // The full range is used: max and min rotor at the limits.
        let f = out.thrust_n;
        assert!((max4(&f) - A.f_max_n).abs() < 1.0e-3 && (min4(&f) - A.f_min_n).abs() < 1.0e-3);
    }

    #[test]
    fn non_finite_wrench_idles_all_motors() {
        for bad in [
            wrench(f32::NAN, 0.0, 0.0, 0.0),
            wrench(HOVER_T_N, f32::INFINITY, 0.0, 0.0),
            wrench(HOVER_T_N, 0.0, 0.0, f32::NAN),
        ] {
            let out = mix(&bad, &A);
            assert_eq!(out.thrust_n, [A.f_min_n; 4]);
            assert!(out.saturated.yaw && out.saturated.thrust && out.saturated.roll_pitch);
            assert!(out.speed_cmd.iter().all(|s| s.is_finite()));
        }
        let broken = Airframe { k_f: f32::NAN, ..A };
        assert_eq!(broken.validate(), Err(AirframeError::ThrustCoefficient));
        assert_eq!(mix(&wrench(HOVER_T_N, 0.0, 0.0, 0.0), &broken).thrust_n, [0.0; 4]);
    }

    #[test]
    fn hover_at_27_kg_needs_about_252_rad_s_per_motor() {
        let out = mix(&wrench(HOVER_T_N, 0.0, 0.0, 0.0), &A);
        let omega_max = A.omega_max_rad_s();
        assert!((omega_max - 356.0).abs() < 1.0, "ω_max {omega_max}");
        for i in 0..4 {
            assert!((out.thrust_n[i] - 66.2).abs() < 0.05);
            let omega = out.speed_cmd[i] * omega_max;
            assert!((omega - 252.0).abs() < 1.0, "ω {omega}");
            assert!((libm::sqrtf(out.thrust_n[i] / A.k_f) - omega).abs() < 1.0e-2);
        }
        assert_eq!(A.validate(), Ok(()));
    }

    #[test]
    fn validate_rejects_bad_airframes() {
        let cases = [
            (Airframe { arm_d_m: 0.0, ..A }, AirframeError::Arm),
            (Airframe { c_m_m: -0.02, ..A }, AirframeError::TorqueRatio),
            (Airframe { k_f: 0.0, ..A }, AirframeError::ThrustCoefficient),
            (Airframe { f_min_n: -1.0, ..A }, AirframeError::ThrustRange),
            (Airframe { f_min_n: 200.0, ..A }, AirframeError::ThrustRange),
            (Airframe { f_max_n: f32::INFINITY, ..A }, AirframeError::ThrustRange),
        ];
        for (a, e) in cases {
            assert_eq!(a.validate(), Err(e), "{a:?}");
        }
    }

    fn arb_value(scale: f32) -> impl Strategy<Value = f32> {
        prop_oneof![
            8 => -scale..scale,
            1 => -1.0e30f32..1.0e30,
            1 => proptest::num::f32::ANY,
        ]
    }

    fn arb_wrench() -> impl Strategy<Value = Wrench> {
        (arb_value(800.0), arb_value(400.0), arb_value(400.0), arb_value(40.0))
            .prop_map(|(t, x, y, z)| wrench(t, x, y, z))
    }

    fn arb_airframe() -> impl Strategy<Value = Airframe> {
        (0.05f32..1.5, 0.005f32..0.1, 1.0e-6f32..1.0e-2, 0.0f32..20.0, 1.0f32..300.0).prop_map(
            |(arm_d_m, c_m_m, k_f, f_min_n, span)| Airframe {
                arm_d_m,
                c_m_m,
                k_f,
                f_min_n,
                f_max_n: f_min_n + span,
            },
        )
    }

    proptest! {
        #[test]
        fn mix_outputs_stay_within_rotor_limits(w in arb_wrench(), a in arb_airframe()) {
            let out = mix(&w, &a);
            for i in 0..4 {
                prop_assert!(out.thrust_n[i] >= a.f_min_n && out.thrust_n[i] <= a.f_max_n, "{:?}", out);
                prop_assert!(out.speed_cmd[i] >= 0.0 && out.speed_cmd[i] <= 1.0, "{:?}", out);
            }
            prop_assert!(out.achieved.thrust_n.is_finite());
            prop_assert!(out.achieved.torque_frd_nm.iter().all(|x| x.is_finite()));
        }

        #[test]
        fn mix_keeps_priority_order(
            t in 0.0f32..800.0, tx in -400.0f32..400.0, ty in -400.0f32..400.0, tz in -40.0f32..40.0,
        ) {
            let w = wrench(t, tx, ty, tz);
            let out = mix(&w, &A);
            let got = out.achieved;
            // Unless roll/pitch was scaled, τ_x and τ_y are delivered exactly.
            if !out.saturated.roll_pitch {
                prop_assert!((got.torque_frd_nm.xy() - w.torque_frd_nm.xy()).norm() < 1.0e-3 * (1.0 + w.torque_frd_nm.xy().norm()));
            }
            // Unless thrust was shifted, T is delivered.
            if !out.saturated.thrust {
                prop_assert!((got.thrust_n - t).abs() < 1.0e-3 * (1.0 + t));
            }
            // Yaw is never reversed nor amplified.
            prop_assert!(got.torque_frd_nm.z * tz >= -1.0e-4);
            prop_assert!(got.torque_frd_nm.z.abs() <= tz.abs() + 1.0e-3);
            if !out.saturated.any() {
                prop_assert!(rel_err(&got, &w) < 1.0e-4);
            }
        }

        #[test]
        fn allocate_then_effect_round_trips(
            t in -1.0e3f32..1.0e3, tx in -1.0e3f32..1.0e3, ty in -1.0e3f32..1.0e3, tz in -1.0e2f32..1.0e2,
            a in arb_airframe(),
        ) {
            let w = wrench(t, tx, ty, tz);
            prop_assert!(rel_err(&effect(&allocate(&w, &a), &a), &w) < 1.0e-4);
        }
    }
}
