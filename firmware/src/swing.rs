//! Payload-swing control: the part of the cascade that knows the vehicle carries a pendulum.
//!
//! Three separately switchable pieces, each with its own parameters in the one table
//! (`PLB_SW_*`), in front of and beside the unchanged base laws (PID, IBS, IBKS):
//!
//! 1. [`SwingObserver`], the swing from the IMU alone. The acceleration residual the SOGP
//!    already uses, `y = a₀ − (g e3 + a_T,0)`, is the cable's pull on the vehicle divided by its
//!    mass, `(T_c/m_Q) q` (sheet §3.5, `swing.md`), plus whatever else the nominal model misses
//!    (wind, drag, thrust error). Its direction is the cable's: `q_m = y_h/|y|` needs neither
//!    the payload's mass nor the cable's length. A pendulum model per horizontal axis,
//!    `q̈ = −(g_eff/L) q − a_h/L` (small angles, suspension point accelerating with the
//!    measured `a_h`, `g_eff = g − a_z`), corrected by `q_m` (a Luenberger observer with poles at
//!    `PLB_SW_OBS_K · ω₀`), gives the swing rate `q̇` without differencing a noisy signal. `L` is
//!    the setting `PLB_SW_L`, corrected online by [`CableEstimator`] from the swing itself
//!    (`PLB_SW_L_EST`); `ω₀ = √(g/L)`. With no payload (`y_z` below `Y_GATE_LO`) the
//!    observer and everything it drives fade out. The gate reads the vertical pull y_z (a cable
//!    pulls down; wind drag on the vehicle pulls sideways).
//! 2. [`damping`], the swing-rate feedback: `Δa_h = g (k_q q̂ + k_r q̂̇/ω₀)`, added to the
//!    horizontal specific-thrust command of every law. For a suspension point that follows its
//!    acceleration command (`ẍ = a`), `L q̈ + g q = −a`: with `a ∋ g k_r q̇/ω₀` the pendulum gets
//!    the damping ratio `k_r/2` (at `ω₀`). The position loop and the actuator lag shift it. The
//!    defaults (`k_q` 0.6, `k_r` 0.07) are chosen over the ranges grid (`sitl/grids/ranges.toml`,
//!    8,640 runs: 0.7/0.2 passed 6,998, 0.6/0.1 7,267; a larger `k_r` turns the noise of the
//!    rate estimate and the gusts' forcing into attitude oscillation, 0.4 passed 6,043 and 0.8
//!    3,444, and 0 leaves long cables swinging, 6,951), with the nominal grid's arrival ≤ 4 s
//!    holding (0.5/0.1 passed 7,279 on the ranges but arrived in 4.03 s with `ibs-sogp`). With
//!    the cable estimate unbiased (noise and gusts, [`CableEstimator`]) the rate term was
//!    scanned again: 0.1 passed 7,598, 0.07 7,635, 0.05 7,645 and 0.15 7,489; `k_q` 0.5 or 0.55
//!    with 0.07 passed more (7,675, 7,657) but arrived late on 2–4 nominal steps, 0.05 on one.
//!    `k_q > 0` moves the vehicle toward the payload's offset (ArduPilot's idea), which keeps
//!    long cables damped when the pendulum and the position loop share a frequency.
//! 3. [`RefShaper`], the reference the laws track on X–Y: a rate- and acceleration-limited
//!    second-order generator (so no law is handed a step it can only follow by saturating the
//!    tilt, which no shaper survives), then an input shaper (ZV, ZVD or EI, `Singer & Seering
//!    1990`, `Singhose`) at `ω₀`, whose impulses cancel the swing the motion would leave.
//!
//! Why IBKS needs this most: its increment closes on the measured acceleration `a₀`, so it
//! cancels the cable's pull on the vehicle as a disturbance. The vehicle then moves as its
//! command says whatever the payload does: nothing takes energy out of the pendulum (the
//! vehicle's compliance is what damps it under PID/IBS), and with the actuator lag the
//! cancellation arrives late, in phase with the payload's velocity, which pumps energy in. The
//! damping term puts back, on purpose and with the right phase, what that cancellation removed.
//!
//! Every output is finite and bounded (`PLB_SW_ACC_MAX`); a non-finite input resets the state.

use nalgebra::{Vector2, Vector3};

use crate::math::{GRAVITY_M_S2, clamp, fmax, norm, sqrt};
use crate::timing::DT_S;

/// Below this downward pull y_z \[m/s²\] there is no payload to observe (≈ 0.5 kg under
/// 17 kg): the swing terms are off. Full strength from [`Y_GATE_HI`].
pub const Y_GATE_LO: f32 = 0.3;
/// Downward pull y_z from which the swing terms act fully \[m/s²\] (≈ 1.4 kg under 17 kg).
pub const Y_GATE_HI: f32 = 0.8;
/// Longest shaper span the history holds \[periods\]: one period of a 3.2 m pendulum
/// (2π √(3.2/g) = 3.59 s), above the 3 m the `PLB_SW_L` range allows. 6 floats each: 8.6 KiB.
pub const SHAPER_HISTORY: usize = 360;

/// Damping ratio of the reference pendulum ([`SwingEstimate::q_ref`]): small, so it follows a
/// shaped move as the payload does, and nonzero, so nothing stays in it once the move is over.
const REF_PENDULUM_ZETA: f32 = 0.1;

/// Which input shaper.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShaperKind {
    /// No shaping: the generator's output only.
    Off,
    /// Zero vibration: 2 impulses over half a period.
    Zv,
    /// Zero vibration and derivative: 3 impulses over a period; ≤ 5 % residual within ±20 %.
    Zvd,
    /// Extra insensitive (V = 5 %): 3 impulses over a period, wider tolerance than ZVD.
    Ei,
}

impl ShaperKind {
    /// From the parameter value (0 off, 1 ZV, 2 ZVD, 3 EI).
    pub fn from_param(v: f32) -> ShaperKind {
        match v as u8 {
            1 => ShaperKind::Zv,
            2 => ShaperKind::Zvd,
            3 => ShaperKind::Ei,
            _ => ShaperKind::Off,
        }
    }

    /// The impulses `(time as a fraction of the period 2π/ω, amplitude)`; the amplitudes sum
    /// to 1. Undamped design (the pendulum's own damping is negligible).
    pub fn impulses(self) -> ([(f32, f32); 3], usize) {
        /// Tolerated residual vibration of the EI shaper at its design frequency.
        const EI_V: f32 = 0.05;
        match self {
            ShaperKind::Off => ([(0.0, 1.0), (0.0, 0.0), (0.0, 0.0)], 1),
            ShaperKind::Zv => ([(0.0, 0.5), (0.5, 0.5), (0.0, 0.0)], 2),
            ShaperKind::Zvd => ([(0.0, 0.25), (0.5, 0.5), (1.0, 0.25)], 3),
            ShaperKind::Ei => {
                ([(0.0, (1.0 + EI_V) / 4.0), (0.5, (1.0 - EI_V) / 2.0), (1.0, (1.0 + EI_V) / 4.0)], 3)
            }
        }
    }

    /// Closed-form residual vibration of an undamped mode at `omega` for a shaper designed at
    /// `omega_design`: `|Σ A_i e^{jω t_i}|` (1 without shaping).
    pub fn residual_vibration(self, omega: f32, omega_design: f32) -> f32 {
        let (imp, n) = self.impulses();
        let period = 2.0 * core::f32::consts::PI / omega_design;
        let (mut c, mut s) = (0.0f32, 0.0f32);
        for (frac, a) in imp.iter().take(n) {
            let phase = omega * frac * period;
            c += a * libm::cosf(phase);
            s += a * libm::sinf(phase);
        }
        sqrt(c * c + s * s)
    }
}

/// Gains and switches of the swing part (sheet-free: Plumb's own; see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingGains {
    /// Swing-rate feedback on.
    pub damping: bool,
    /// Input shaper of the X–Y reference.
    pub shaper: ShaperKind,
    /// Reference generator on (rate/acceleration limits before the shaper).
    pub generator: bool,
    /// Cable length the observer and the shaper assume \[m\] (the setting, or the
    /// [`CableEstimator`]'s blend of it with what the swing shows).
    pub cable_m: f32,
    /// Estimate the cable length online ([`CableEstimator`]).
    pub estimate_cable: bool,
    /// Angle gain k_q \[-\].
    pub k_angle: f32,
    /// Rate gain k_r \[-\] (twice the damping ratio it gives an ideal acceleration source).
    pub k_rate: f32,
    /// Payload-offset gain k_o \[-\]: the reference moves by k_o L times the swing deviation.
    pub k_offset: f32,
    /// The vehicle's drag coefficient per unit mass, `c/m_Q` \[1/m\] ([`DragCorrection`]; 0 off).
    pub drag_per_kg: f32,
    /// Feed the hold's steady horizontal residual forward into the laws that cannot cancel a
    /// steady force ([`DragCorrection::steady_h`]; `PLB_SW_STEADY_FF`).
    pub steady_ff: bool,
    /// Observer poles at this multiple of ω₀ \[-\].
    pub obs_factor: f32,
    /// Bound of |Δa_h| \[m/s²\].
    pub acc_max_m_s2: f32,
    /// Generator final-approach rate k \[1/s\] (the square-root law's linear part).
    pub ref_wn_rad_s: f32,
    /// Generator horizontal speed limit \[m/s\].
    pub ref_vel_max_m_s: f32,
    /// Generator horizontal acceleration limit \[m/s²\].
    pub ref_acc_max_m_s2: f32,
    /// How far the shaped position and velocity run behind its acceleration \[s\], with a
    /// payload seen (gate 1).
    pub ref_lag_s: f32,
    /// The same with no payload seen (gate 0): the bare vehicle's shorter acceleration lag.
    pub ref_lag_bare_s: f32,
    /// How far ahead of the sample's age the damper looks \[s\] (its actuation lag).
    pub lead_s: f32,
}

impl SwingGains {
    /// The reference lag for a payload gate `gate` (0..1): [`Self::ref_lag_bare_s`] at 0,
    /// [`Self::ref_lag_s`] at 1 (exactly), linear between.
    pub fn ref_lag_for_gate(&self, gate: f32) -> f32 {
        let gate = clamp(gate, 0.0, 1.0);
        self.ref_lag_s * gate + self.ref_lag_bare_s * (1.0 - gate)
    }

    /// ω₀ = √(g/L) \[rad/s\].
    pub fn omega0(&self) -> f32 {
        sqrt(GRAVITY_M_S2 / fmax(self.cable_m, 0.05))
    }
}

/// The observer's estimate, world-horizontal (North, East).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SwingEstimate {
    /// Horizontal components of the cable's unit vector q (≈ swing angle per axis) \[-\].
    pub q: Vector2<f32>,
    /// Their rate \[1/s\].
    pub q_dot: Vector2<f32>,
    /// The measured cable direction this step, from the hold's steady residual: what the
    /// cable estimator reads \[-\].
    pub q_rel: Vector2<f32>,
    /// 0..1: how much a payload is seen (|y| between the gates).
    pub gate: f32,
    /// |y| this step: the cable's pull per unit vehicle mass, T_c/m_Q \[m/s²\].
    pub pull_m_s2: f32,
    /// The swing the reference itself asks for: the same pendulum driven by the shaped
    /// reference's acceleration instead of the measured one \[-\]. A shaped move swings the
    /// payload on purpose and leaves it at rest; damping that swing would fight the move.
    pub q_ref: Vector2<f32>,
    /// Its rate \[1/s\].
    pub q_dot_ref: Vector2<f32>,
    /// The slow part of `q − q_ref` (low-pass over one period): steady angles (wind, drag).
    pub dev_slow: Vector2<f32>,
    /// The steady angle: `q` through a low-pass of [`STEADY_ANGLE_S`], too slow to hold any
    /// swing (a payload hanging off the vertical in wind), learned while the reference holds.
    pub q_steady: Vector2<f32>,
    /// The reference pendulum swings (amplitude at or above [`REF_AT_REST`]): a shaped move is
    /// under way or its swing has not died out. False at rest and with no payload seen.
    pub ref_swinging: bool,
}

impl SwingEstimate {
    /// The swinging part of the cable's pull on the vehicle \[m/s², North, East\]: all of it
    /// but its steady part (wind, drag), the swing a move asks for included. What the GP must
    /// not learn (module doc).
    pub fn swing_pull(&self) -> Vector2<f32> {
        (self.q - self.dev_slow) * (self.pull_m_s2 * self.gate)
    }

    /// The whole horizontal pull of the cable as the observer explains it \[m/s², North, East\].
    pub fn cable_pull(&self) -> Vector2<f32> {
        self.q * (self.pull_m_s2 * self.gate)
    }

    /// The cable's pull but its steady part [`Self::q_steady`] \[m/s², North, East\]: what an
    /// incremental law must not cancel (it would cancel the damping), while it keeps cancelling
    /// a steady pull like any steady force.
    pub fn unsteady_pull(&self) -> Vector2<f32> {
        (self.q - self.q_steady) * (self.pull_m_s2 * self.gate)
    }

    /// The reference pendulum is at rest: the reference holds a point (no shaped move under way).
    pub fn holding(&self) -> bool {
        !self.ref_swinging
    }

    /// The swing the damper acts on: angle and rate apart from what the reference asks for
    /// and from the steady angles (`q − q_ref − dev_slow`, `q̇ − q̇_ref`) \[-, 1/s\].
    pub fn deviation(&self) -> (Vector2<f32>, Vector2<f32>) {
        (self.q - self.q_ref - self.dev_slow, self.q_dot - self.q_dot_ref)
    }

    /// The estimate with its deviation carried `ahead_s` forward along the free pendulum at
    /// `w` \[rad/s\]: a rotation by `w·ahead_s` in the phase plane. The observer sees the swing
    /// through the sample's age (sensor delay); the damper must push on the swing of *now*, or
    /// at short cables its rate term arrives late enough to pump (0.3 m, 15 kg, 30 ms of delay
    /// sustained 17° of swing before this). Ages are at most three periods (stale samples
    /// are refused), so the rotation stays small (≤ 0.3 rad at 0.3 m).
    pub fn ahead(&self, ahead_s: f32, w: f32) -> SwingEstimate {
        if !ahead_s.is_finite() || !w.is_finite() || ahead_s <= 0.0 || w <= 0.0 {
            return *self;
        }
        let (dq, dq_dot) = self.deviation();
        let (sn, cs) = crate::math::sin_cos(w * ahead_s);
        let dq_new = dq * cs + dq_dot * (sn / w);
        let dq_dot_new = dq_dot * cs - dq * (w * sn);
        SwingEstimate { q: self.q_ref + self.dev_slow + dq_new, q_dot: self.q_dot_ref + dq_dot_new, ..*self }
    }
}

/// Pendulum observer of the swing from the acceleration residual (module doc, part 1).
#[derive(Debug, Clone, Copy, Default)]
pub struct SwingObserver {
    est: SwingEstimate,
}

impl SwingObserver {
    /// At rest, no payload seen.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the swing (engage, disarm, a bad sample).
    pub fn reset(&mut self) {
        self.est = SwingEstimate::default();
    }

    /// The current estimate.
    pub fn estimate(&self) -> &SwingEstimate {
        &self.est
    }

    /// One period: `residual` is `y = a₀ − (g e3 + a_T,0)`, `acc` the measured `a₀` \[m/s²,
    /// NED\], `acc_ref` the horizontal acceleration of the reference the laws track.
    /// `airborne` false (on the ground, idling) holds the estimate at zero. `correct` false
    /// (a predicted sample, no new measurement) propagates the model without the correction.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        residual: &Vector3<f32>,
        steady_h: &Vector2<f32>,
        acc: &Vector3<f32>,
        acc_ref: &Vector2<f32>,
        g: &SwingGains,
        airborne: bool,
        correct: bool,
        dt_s: f32,
    ) {
        let finite = residual.iter().chain(acc.iter()).chain(acc_ref.iter()).all(|x| x.is_finite());
        if !finite || !airborne {
            self.reset();
            return;
        }
        // The cable pulls down (y_z > 0 in NED); wind drag on the vehicle pulls sideways. Only
        // a downward pull says a payload hangs there.
        let gate = clamp((residual.z - Y_GATE_LO) / (Y_GATE_HI - Y_GATE_LO), 0.0, 1.0);
        if gate <= 0.0 {
            self.reset();
            return;
        }
        let norm = norm(residual);
        let q_meas = Vector2::new(residual.x, residual.y) / norm;
        // For the cable estimator, the cable's angle from the hold's steady residual over the
        // vertical pull: tan = (y_h − ȳ_h)/y_z. Not y_h/|y|: the vehicle's steady drag in |y|
        // shrinks every swing's reading (by 21 % with 2 kg in 8 m/s) while the estimator's
        // equation adds the vehicle's acceleration at full scale, and the length came out long
        // (3.8° of swing left instead of 0.8° in 8 m/s with 2 kg on 1.5 m). The observer keeps
        // y_h/|y| with |y| as the pull: its products with the pull are forces, exact either way.
        let t = (Vector2::new(residual.x, residual.y) - steady_h) / residual.z;
        let q_rel = t / sqrt(1.0 + t.norm_squared());
        let l = fmax(g.cable_m, 0.05);
        // Effective gravity of the pendulum: the suspension point's vertical acceleration adds.
        let w0_sq = effective_gravity(acc.z) / l;
        let w0 = sqrt(w0_sq);
        let wo = g.obs_factor * w0;
        // s² + l1 s + (ω₀² + l2) = s² + 2ζ ω_o s + ω_o², ζ = 0.7.
        let l1 = 1.4 * wo;
        let l2 = wo * wo - w0_sq;
        let a_h = Vector2::new(acc.x, acc.y);
        let e = if correct { q_meas - self.est.q } else { Vector2::zeros() };
        // Semi-implicit Euler: rate first, then angle with the new rate (stable for ω dt < 2).
        // The model's equilibrium is the steady angle, not the vertical: held at 0, a payload
        // hanging off the vertical in wind was balanced by a rate estimate of −l₁ (q_m − q), on
        // which the damper pushed without end (a steady push of 0.7 m/s² with 2 kg in 8 m/s).
        let q_dot = self.est.q_dot + dt_s * (-w0_sq * (self.est.q - self.est.q_steady) - a_h / l + l2 * e);
        let q = self.est.q + dt_s * (q_dot + l1 * e);
        // One-pole low-pass with a time constant of one pendulum period.
        let tau = 2.0 * core::f32::consts::PI / w0;
        let lp = dt_s / (tau + dt_s);
        // The reference pendulum: the same model at the shaper's frequency (so a shaped move
        // leaves it at rest), driven by the reference's acceleration; lightly damped
        // (`REF_PENDULUM_ZETA`) so what a changing cable estimate leaves in it dies out.
        let wr = g.omega0();
        let q_dot_ref = self.est.q_dot_ref
            + dt_s
                * (-wr * wr * self.est.q_ref
                    - 2.0 * REF_PENDULUM_ZETA * wr * self.est.q_dot_ref
                    - acc_ref / l);
        let q_ref = self.est.q_ref + dt_s * q_dot_ref;
        let dev_slow = self.est.dev_slow + lp * (q - q_ref - self.est.dev_slow);
        // Learned only while the reference holds (its pendulum at rest): a move's trailing
        // angle is not a steady one.
        let holding = reference_at_rest(&q_ref, &q_dot_ref, wr);
        let q_steady = if holding {
            self.est.q_steady + (q - self.est.q_steady) * (dt_s / (STEADY_ANGLE_S + dt_s))
        } else {
            self.est.q_steady
        };
        let est = SwingEstimate {
            q,
            q_dot,
            q_rel,
            gate,
            pull_m_s2: norm,
            q_ref,
            q_dot_ref,
            dev_slow,
            q_steady,
            ref_swinging: !holding,
        };
        if [q, q_dot, q_ref, q_dot_ref, dev_slow, q_steady].iter().all(|v| v.iter().all(|x| x.is_finite())) {
            self.est = est;
        } else {
            self.reset();
        }
    }
}

/// Time constant of [`SwingEstimate::q_steady`] \[s\]: above the longest pendulum period
/// the core flies (3.6 s at 3.2 m), so a swing barely shows in it.
pub const STEADY_ANGLE_S: f32 = 5.0;
/// The reference pendulum is at rest below this amplitude \[-\] (1.1°), `√(|q|² + |q̇/ω|²)`.
/// A shaped 5 m move leaves it ringing at ~0.015 (0.9°, the shaper's residual at the
/// reference pendulum's damping, decaying over seconds); with the angle and the rate each held
/// below 0.01 (the rate in 1/s, ω times the amplitude) it was "moving" through whole holds, the
/// steady angle in wind was never learned, and IBKS sat 0.16 m off its point with 10 kg on 1 m in
/// 8 m/s (the increment left the unlearned steady pull uncancelled). A ringing that small averages
/// out of the 5 s steady angle; a move's trailing angle (0.2 rad on a 5 m step) does not.
pub const REF_AT_REST: f32 = 0.02;

/// Floor of the frequency [`reference_at_rest`] scales the rate by \[rad/s\]: below every
/// pendulum the `PLB_SW_L` range allows (√(g/3 m) = 1.8 rad/s), it only keeps the division finite.
const REF_AT_REST_MIN_W: f32 = 0.1;

/// The reference pendulum's amplitude at `w` \[rad/s\] is below [`REF_AT_REST`].
fn reference_at_rest(q_ref: &Vector2<f32>, q_dot_ref: &Vector2<f32>, w: f32) -> bool {
    let r = q_dot_ref / fmax(w, REF_AT_REST_MIN_W);
    q_ref.norm_squared() + r.norm_squared() < REF_AT_REST * REF_AT_REST
}

/// Natural frequency and damping of the state-variable filter of [`CableEstimator`] \[rad/s\]:
/// above every pendulum it must see (√(g/0.1 m) = 9.9 rad/s), and as low as that allows, for the
/// noise of `q̈_f` grows as `ω_n^2.5` (12 rad/s before the noise compensation; with it, 8 and 10
/// passed 7,530 and 7,540 of the ranges grid's 8,640, 6 7,501).
const SVF_WN: f32 = 10.0;
const SVF_ZETA: f32 = 0.7;
/// Memory of the cable-length estimate \[s\] (exponential forgetting): a cable does not change
/// length in flight, so long (20 s passed 7,587 of the ranges grid's 8,640, 40 s 7,598).
const CABLE_MEMORY_S: f32 = 40.0;
/// Excitation Σu² \[(m/s²)²\] at which the estimate and the setting weigh equally (about one
/// period of a 4° swing); below it the setting `PLB_SW_L` dominates.
const CABLE_TRUST: f32 = 50.0;
/// Weight of the noise's share of `Σ u_f²` against the estimate \[-\]: the compensation removes
/// white noise's bias, not what the closed loop makes of that noise (the vehicle moving on its
/// noisy measurements correlates them with `a_h`), so an estimate mostly made of noise is trusted
/// less. 1 kg on 1.2 m, realistic sensors, the setting right: the estimate drifted to 0.82 m and
/// left 3.6° swinging with 0 (2.2° with 3, 0.9° with 10). Scanned again once the attitude
/// increment was filtered (`PLB_ATT_LPF_TAU`), with the hold-out grid's 1 kg payloads: ranges /
/// hold-out grids 7,739 / 7,583 of 8,640 each with 3, 7,738 / 7,627 with 10, 7,746 / 7,614 with
/// 20, 7,756 / 7,606 with 30 (1 kg on 1.8 m, the setting right: 4.1° of residual swing with 3,
/// 2.5° with 10, 1.9° with 30, 1.8° with the estimator off). What it costs: a light payload
/// corrects a wrong setting more slowly (most of the hold-out's 1 kg fails in still air have it
/// 40 % short; with 40 s of a 5° swing and 1 kg's noise the length flown moves 41-73 % of the
/// way from a setting 50 % off to the cable at 10, 21 % at 30), which is why 10 and not 30.
const CABLE_NOISE_DISTRUST: f32 = 10.0;
/// Time constant of the high-pass in front of the estimator \[s\]: its corner (1 rad/s) below the
/// slowest pendulum (√(g/3 m) = 1.8 rad/s), above most of the gusts' power (Dryden, τ 2 s). The
/// gusts' drag on the vehicle reads as a slow made-up swing that no pendulum explains and that
/// pulled the estimate long: 3 s passed 7,541 of the ranges grid's 8,640, 1 s 7,587 (0.5 s 7,578;
/// a second stage 7,599 with 40 s of memory, against 7,598 without).
const HIGH_PASS_S: f32 = 1.0;

/// The stationary moments of the estimator's filters (as [`CableEstimator::step`] runs them:
/// the high-pass, then the semi-implicit Euler state-variable filter, at [`DT_S`]) driven by
/// unit-variance white noise, one sample per period: `(E[x_f²], E[ẍ_f x_f])`, with `x_f` after
/// the update and `ẍ_f` before it, as the sums take them. From the discrete Lyapunov equation
/// `P = A P Aᵀ + B Bᵀ` of the state `(mean, x, ẋ)`, iterated at compile time. (The continuous
/// `dt ω_n/(4ζ)` and `−dt ω_n³/(4ζ)` are off by 10 % in `E[ẍ x]`, as the noise sample of now
/// reaches both, and by 14 % in `E[x²]` behind the 1 s high-pass, which takes the noise's low
/// frequencies.)
// Indexing in a const fn evaluated for a const: out of bounds would fail the build, not the loop.
#[allow(clippy::indexing_slicing)]
const fn svf_noise_moments(w: f32, zeta: f32, dt: f32, high_pass_s: f32) -> (f32, f32) {
    let k = dt / (high_pass_s + dt);
    // ẍ = c·s + c_n n; rows of A and B: mean, x (after ẋ), ẋ.
    let c = [-w * w * (1.0 - k), -w * w, -2.0 * zeta * w];
    let c_n = w * w * (1.0 - k);
    let a2 = [dt * c[0], dt * c[1], 1.0 + dt * c[2]];
    let a1 = [dt * a2[0], 1.0 + dt * a2[1], dt * a2[2]];
    let a = [[1.0 - k, 0.0, 0.0], a1, a2];
    let b = [k, dt * dt * c_n, dt * c_n];
    let mut p = [[0.0f32; 3]; 3];
    let mut it = 0;
    while it < 6000 {
        // P ← A P Aᵀ + B Bᵀ (row i of A P Aᵀ, column j: a_i P a_jᵀ).
        let mut next = [[0.0f32; 3]; 3];
        let mut i = 0;
        while i < 3 {
            let mut j = 0;
            while j < 3 {
                next[i][j] = quad3(b[i] * b[j], &a[i], &p, &a[j]);
                j += 1;
            }
            i += 1;
        }
        p = next;
        it += 1;
    }
    // E[x⁺²] = a1 P a1ᵀ + b1², E[ẍ x⁺] = c P a1ᵀ + c_n b1 (summed element by element, in the
    // order the tuned constants were computed in).
    let (mut e_xx, mut e_ddx) = (b[1] * b[1], c_n * b[1]);
    let mut i = 0;
    while i < 3 {
        let mut j = 0;
        while j < 3 {
            e_xx += a1[i] * p[i][j] * a1[j];
            e_ddx += c[i] * p[i][j] * a1[j];
            j += 1;
        }
        i += 1;
    }
    (e_xx, e_ddx)
}

/// `init + u P vᵀ` for 3-vectors and a 3 × 3 matrix, summed as `Σ_m (Σ_k u_k P_km) v_m` (const:
/// [`svf_noise_moments`] runs at build time).
#[allow(clippy::indexing_slicing)]
const fn quad3(init: f32, u: &[f32; 3], p: &[[f32; 3]; 3], v: &[f32; 3]) -> f32 {
    let mut sum = init;
    let mut m = 0;
    while m < 3 {
        let mut up = 0.0;
        let mut k = 0;
        while k < 3 {
            up += u[k] * p[k][m];
            k += 1;
        }
        sum += up * v[m];
        m += 1;
    }
    sum
}

/// [`svf_noise_moments`] of the estimator's filter.
const SVF_NOISE: (f32, f32) = svf_noise_moments(SVF_WN, SVF_ZETA, DT_S, HIGH_PASS_S);

/// The cable length from the swing itself: least squares on the pendulum `L q̈ = −u`,
/// `u = g_eff q + a_h`, written as `q̈ = −θ u`, `θ = 1/L`. Both sides pass the same
/// state-variable filter (a linear filter commutes with the equation), which gives q̈ without
/// differencing.
///
/// The measured angle carries the accelerometer's noise over the cable's pull (0.09 rad per
/// sample for 1 kg under 17 kg with the realistic preset), in the regressor `u` and, twice
/// differentiated, in `q̈`. Plain least squares read that noise as a pendulum at the filter's
/// own frequency (`g/ω_n²`) and pulled a swinging 1.5 m payload's estimate to 0.72 m. So the
/// sums are bias-compensated: the noise's variance and covariance per sample are read from the
/// differences of consecutive samples (`E[Δn²] = 2σ²`; the swing moves q by ω q dt, far less),
/// and what white noise of that size gives the filtered products (`SVF_NOISE`) is taken out.
///
/// The estimate is blended with the setting by how much swing has been seen (the compensated
/// Σu_f²) and by how much of it was noise, so a wrong `PLB_SW_L` is corrected by the first swing
/// and a still payload keeps the setting.
#[derive(Debug, Clone, Copy, Default)]
pub struct CableEstimator {
    /// Per axis: filtered q and its rate.
    svf_q: [Vector2<f32>; 2],
    /// Per axis: filtered u and its rate.
    svf_u: [Vector2<f32>; 2],
    /// Slow means of q and of the acceleration, removed first (steady wind drag, steady
    /// cable angles: not pendulum motion, and they would bias θ).
    q_mean: Vector2<f32>,
    a_mean: Vector2<f32>,
    /// Last period's high-passed q and u per axis (for the differences).
    last_q: Vector2<f32>,
    last_u: Vector2<f32>,
    /// Σ −q̈_f u_f and Σ u_f², forgetting.
    num: f32,
    den: f32,
    /// Σ Δq Δu / 2 and Σ Δu² / 2: the noise's covariance and variance, summed alike.
    noise_qu: f32,
    noise_uu: f32,
}

impl CableEstimator {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget everything (a new flight, a new payload).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// One period with the measured cable direction `q_meas` (horizontal), the vehicle's
    /// horizontal acceleration and the pendulum's effective gravity; `gate` 0 holds it. One
    /// call per control period ([`DT_S`]: the noise compensation is computed for it).
    pub fn step(&mut self, q_meas: &Vector2<f32>, a_h: &Vector2<f32>, g_eff: f32, gate: f32) {
        if gate <= 0.0 {
            return;
        }
        let (w, dt_s) = (SVF_WN, DT_S);
        let forget = 1.0 - dt_s / CABLE_MEMORY_S;
        // High-pass both sides alike (a linear filter keeps the equation): τ = HIGH_PASS_S.
        let k = dt_s / (HIGH_PASS_S + dt_s);
        self.q_mean += (q_meas - self.q_mean) * k;
        self.a_mean += (a_h - self.a_mean) * k;
        let (q_meas, a_h) = (q_meas - self.q_mean, a_h - self.a_mean);
        let (mut num, mut den) = (self.num * forget, self.den * forget);
        let (mut n_qu, mut n_uu) = (self.noise_qu * forget, self.noise_uu * forget);
        let filters = self.svf_q.iter_mut().zip(self.svf_u.iter_mut());
        let last = self.last_q.iter_mut().zip(self.last_u.iter_mut());
        for (((sq, su), (lq, lu)), (&qm, &ah)) in filters.zip(last).zip(q_meas.iter().zip(a_h.iter())) {
            let u_in = g_eff * qm + ah;
            let q_dd = w * w * (qm - sq.x) - 2.0 * SVF_ZETA * w * sq.y;
            sq.y += dt_s * q_dd;
            sq.x += dt_s * sq.y;
            let u_dd = w * w * (u_in - su.x) - 2.0 * SVF_ZETA * w * su.y;
            su.y += dt_s * u_dd;
            su.x += dt_s * su.y;
            num -= gate * q_dd * su.x;
            den += gate * su.x * su.x;
            let (dq, du) = (qm - *lq, u_in - *lu);
            n_qu += gate * 0.5 * dq * du;
            n_uu += gate * 0.5 * du * du;
            (*lq, *lu) = (qm, u_in);
        }
        if [num, den, n_qu, n_uu].iter().all(|v| v.is_finite()) {
            self.num = num;
            self.den = den;
            self.noise_qu = n_qu;
            self.noise_uu = n_uu;
        } else {
            self.reset();
        }
    }

    /// The noise-compensated sums `(Σ −q̈_f u_f, Σ u_f²)` and the noise's share of the second.
    fn compensated(&self) -> (f32, f32, f32) {
        let (e_xx, e_ddx) = SVF_NOISE;
        let noise = self.noise_uu * e_xx;
        (self.num + self.noise_qu * e_ddx, self.den - noise, noise)
    }

    /// The cable length the swing shows \[m\], within the parameter's range; `None` before any
    /// swing has been seen.
    pub fn estimate_m(&self) -> Option<f32> {
        let (num, den, _) = self.compensated();
        Self::length(num, den)
    }

    /// `L̂ = Σu_f² / Σ −q̈_f u_f` from the compensated sums, if both are positive.
    fn length(num: f32, den: f32) -> Option<f32> {
        (den > 0.0 && num > 0.0).then(|| clamp(den / num, 0.1, 3.0))
    }

    /// The cable length to fly with \[m\]: the estimate weighed against `setting_m` by the
    /// excitation seen (`CABLE_TRUST`) and by how much of the sums the noise was
    /// (`CABLE_NOISE_DISTRUST`).
    pub fn cable_m(&self, setting_m: f32) -> f32 {
        let (num, den, noise) = self.compensated();
        let Some(l_hat) = Self::length(num, den) else { return setting_m };
        let c = den / (den + CABLE_TRUST + CABLE_NOISE_DISTRUST * noise);
        let l = c * l_hat + (1.0 - c) * setting_m;
        if l.is_finite() { l } else { setting_m }
    }
}

/// The change of the vehicle's own drag with its speed, taken out of the residual before the
/// swing observer reads it.
///
/// In wind the residual holds the vehicle's drag `−κ|v_a| v_a` (`κ = c/m_Q`, `v_a = v − w`).
/// Its steady part the observer leaves to its steady angles; its change with the vehicle's
/// speed it would read as swing: about the drag's slope over the cable's pull, 9° per m/s for
/// 2 kg under 17 kg at 8 m/s. Linearised about the hold (`v̄`, `ȳ`, learned while the
/// reference holds), the drag changes by `−√(κ|ȳ|) (I + ŵŵᵀ)(v − v̄)`: `|ȳ| = κ|v_a|²` gives the
/// airspeed without a wind estimate, `ŵ = ȳ/|ȳ|` its direction. The steady residual also holds
/// the payload's own drag (its cable's steady angle), so the slope comes out somewhat high (12 %
/// with 2 kg in 8 m/s in `plumb-sitl`); in still air `ȳ ≈ 0` and so is the correction, as the
/// quadratic drag's slope is.
#[derive(Debug, Clone, Copy, Default)]
pub struct DragCorrection {
    /// Steady horizontal residual \[m/s²\] and velocity \[m/s\], through a low-pass of
    /// [`STEADY_ANGLE_S`].
    y_bar: Vector2<f32>,
    v_bar: Vector3<f32>,
    /// A hold sample has been seen since the reset.
    primed: bool,
}

impl DragCorrection {
    /// Nothing learned: no correction.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forget the hold (engage, disarm).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The steady horizontal residual of the hold \[m/s², North, East\]: the vehicle's steady
    /// drag and the cable's steady angle together, which the swing observer measures from.
    pub fn steady_h(&self) -> Vector2<f32> {
        self.y_bar
    }

    /// The residual with the drag's change since the hold taken out \[m/s², NED\]. `learn`
    /// (the reference holds, a fresh sample) updates the hold's steady residual and velocity.
    /// `drag_per_kg` 0 or anything non-finite returns `residual` unchanged.
    pub fn corrected(
        &mut self,
        residual: &Vector3<f32>,
        vel: &Vector3<f32>,
        drag_per_kg: f32,
        learn: bool,
        dt_s: f32,
    ) -> Vector3<f32> {
        if !residual.iter().chain(vel.iter()).all(|x| x.is_finite()) {
            return *residual;
        }
        if learn {
            // The first hold sample primes the means: no 5 s ramp after takeoff.
            let k = if self.primed { dt_s / (STEADY_ANGLE_S + dt_s) } else { 1.0 };
            self.y_bar += (residual.xy() - self.y_bar) * k;
            self.v_bar += (vel - self.v_bar) * k;
            self.primed = true;
        }
        if !drag_per_kg.is_finite() || drag_per_kg <= 0.0 {
            return *residual;
        }
        let n = norm(&self.y_bar);
        if !n.is_finite() || n <= 0.0 {
            return *residual;
        }
        let slope = sqrt(drag_per_kg * n);
        let w = Vector3::new(self.y_bar.x / n, self.y_bar.y / n, 0.0);
        let dv = vel - self.v_bar;
        let c = residual + (dv + w * w.dot(&dv)) * slope;
        if c.iter().all(|x| x.is_finite()) { c } else { *residual }
    }
}

/// The pendulum's effective gravity `g − a_z` \[m/s²\] for a suspension point accelerating by
/// `acc_down_m_s2` (NED, down positive), kept within 0.3–2 g (a free fall or a hard climb would
/// otherwise stop or race the model).
pub fn effective_gravity(acc_down_m_s2: f32) -> f32 {
    clamp(GRAVITY_M_S2 - acc_down_m_s2, 0.3 * GRAVITY_M_S2, 2.0 * GRAVITY_M_S2)
}

/// The swing-damping acceleration Δa_h \[m/s², North, East\] (module doc, part 2): the
/// feed-forward of the pull the reference's own swing will exert (`−|y| q_ref`, so a shaped move
/// is flown as planned with the payload on), plus feedback on the swing apart from it.
pub fn damping(est: &SwingEstimate, g: &SwingGains) -> Vector2<f32> {
    if !g.damping {
        return Vector2::zeros();
    }
    let w0 = g.omega0();
    let (dq, dq_dot) = est.deviation();
    let fb = -g.k_angle * est.pull_m_s2 * est.gate * dq + GRAVITY_M_S2 * g.k_rate * est.gate * dq_dot / w0;
    let ff = -est.pull_m_s2 * est.gate * est.q_ref;
    bounded(fb, g.acc_max_m_s2) + bounded(ff, g.acc_max_m_s2)
}

/// `a` scaled down to at most `max` in norm; zero if not finite.
fn bounded(a: Vector2<f32>, max: f32) -> Vector2<f32> {
    let n = norm(&a);
    if !n.is_finite() {
        Vector2::zeros()
    } else if n > max {
        a * (max / n)
    } else {
        a
    }
}

/// The payload-offset term \[m, North, East\]: the X–Y reference moves by `k_o L (q − q_ref − q̄)` (q̄ the steady part),
/// toward where the payload swings out (ArduPilot's slung-payload idea). Through the position
/// law's own stiffness this lets the vehicle follow a slow pendulum, which is where the
/// acceleration terms of [`damping`] are weakest (long cables, light payloads).
pub fn reference_offset(est: &SwingEstimate, g: &SwingGains) -> Vector2<f32> {
    if !g.damping {
        return Vector2::zeros();
    }
    let o = est.deviation().0 * (g.k_offset * g.cable_m * est.gate);
    if o.iter().all(|x| x.is_finite()) { o } else { Vector2::zeros() }
}

/// Horizontal reference: position, velocity, acceleration \[m, m/s, m/s², North, East\].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefXy {
    /// Position.
    pub pos: Vector2<f32>,
    /// Velocity.
    pub vel: Vector2<f32>,
    /// Acceleration.
    pub acc: Vector2<f32>,
}

impl RefXy {
    fn to_array(self) -> [f32; 6] {
        [self.pos.x, self.pos.y, self.vel.x, self.vel.y, self.acc.x, self.acc.y]
    }

    fn from_array(a: &[f32; 6]) -> Self {
        let [px, py, vx, vy, ax, ay] = *a;
        RefXy { pos: Vector2::new(px, py), vel: Vector2::new(vx, vy), acc: Vector2::new(ax, ay) }
    }
}

/// The X–Y reference shaper (module doc, part 3): generator, then input shaper.
#[derive(Debug, Clone)]
pub struct RefShaper {
    gen_state: RefXy,
    hist: [[f32; 6]; SHAPER_HISTORY],
    /// Index of the newest entry of `hist`.
    head: usize,
    /// Entries written since the reset, at most `SHAPER_HISTORY − 1`. A reset writes one entry,
    /// not the whole history (360 entries: 3 k instructions on the engage step at opt-level
    /// "s"); [`Self::at`] reads that entry for anything older, as if the history were full of it.
    since_reset: usize,
}

impl RefShaper {
    /// At rest at `pos`.
    pub fn new(pos: &Vector2<f32>) -> Self {
        let mut s =
            Self { gen_state: RefXy::default(), hist: [[0.0; 6]; SHAPER_HISTORY], head: 0, since_reset: 0 };
        s.reset(pos, &Vector2::zeros());
        s
    }

    /// Restart at the measured position and velocity (bumpless engage).
    pub fn reset(&mut self, pos: &Vector2<f32>, vel: &Vector2<f32>) {
        self.gen_state = RefXy { pos: *pos, vel: *vel, acc: Vector2::zeros() };
        self.head = 0;
        self.since_reset = 0;
        if let Some(slot) = self.hist.get_mut(self.head) {
            *slot = self.gen_state.to_array();
        }
    }

    /// The generator: track `sp` (with its feed-forward) within the limits; a feasible smooth
    /// setpoint passes unchanged once the errors are zero.
    ///
    /// Time-optimal within the limits, so a move *ends*: the speed toward the setpoint is
    /// ArduPilot's square-root law of the distance `d` left, `√(2 a_b (d − d_l/2))` (the speed
    /// from which braking at `a_b` stops exactly there) down to `d_l = a_b/k²` and `k d` below
    /// (`k` = `PLB_SW_REF_WN`), capped at the speed limit, and the acceleration brings the
    /// velocity onto it at the rate 10k within the acceleration limit. A step becomes the
    /// trapezoidal velocity profile of minimum time plus a short exponential tail at rate `k`
    /// (d_l = 11 cm at the defaults), where a linear second-order filter's tail would leave
    /// the payload following a slowly decaying acceleration for seconds. `a_b` is 90 % of the
    /// limit so that braking along the curve never needs more than the limit in discrete time.
    fn generate(&mut self, sp: &RefXy, g: &SwingGains, dt_s: f32) -> RefXy {
        if !g.generator {
            return *sp;
        }
        let s = self.gen_state;
        let a_max = g.ref_acc_max_m_s2;
        let e = sp.pos - s.pos;
        let d = norm(&e);
        let a_b = 0.9 * a_max;
        let k = g.ref_wn_rad_s;
        let d_lin = a_b / (k * k);
        let speed = if d > d_lin { sqrt(2.0 * a_b * (d - 0.5 * d_lin)) } else { k * d };
        let toward = if d > 1e-9 { e * (speed.min(g.ref_vel_max_m_s) / d) } else { Vector2::zeros() };
        // The setpoint's own motion passes through; the approach rides on it. The velocity
        // follows at the rate 10k: near the one-period response a move wants, overdamped with
        // the linear part (poles at 1.1k and 8.9k), and a small position error does not become
        // an acceleration spike as a one-period (dead-beat) response would make it.
        let v_goal = sp.vel + toward;
        let mut a = sp.acc + 10.0 * k * (v_goal - s.vel);
        let an = norm(&a);
        if an > a_max {
            a *= a_max / an;
        }
        let mut v = s.vel + dt_s * a;
        let vn = norm(&v);
        if vn > g.ref_vel_max_m_s {
            v *= g.ref_vel_max_m_s / vn;
            a = (v - s.vel) / dt_s;
        }
        let p = s.pos + dt_s * 0.5 * (s.vel + v);
        self.gen_state = RefXy { pos: p, vel: v, acc: a };
        self.gen_state
    }

    /// The entry `delay_s` ago, interpolated between periods (0: the newest).
    fn at(&self, delay_s: f32, dt_s: f32) -> [f32; 6] {
        let k = clamp(delay_s / dt_s, 0.0, (SHAPER_HISTORY - 1) as f32);
        let k0 = libm::floorf(k);
        let frac = k - k0;
        let k0 = k0 as usize;
        let idx = |back: usize| (self.head + SHAPER_HISTORY - back.min(self.since_reset)) % SHAPER_HISTORY;
        let a = self.hist.get(idx(k0)).copied().unwrap_or_default();
        let b = self.hist.get(idx(k0 + 1)).copied().unwrap_or(a);
        let mut out = [0.0; 6];
        for ((o, x), y) in out.iter_mut().zip(a.iter()).zip(b.iter()) {
            *o = x + frac * (y - x);
        }
        out
    }

    /// One period: the shaped reference for the setpoint `sp`. A non-finite setpoint keeps the
    /// previous reference (the core refuses those before they get here).
    pub fn step(&mut self, sp: &RefXy, g: &SwingGains, dt_s: f32) -> RefXy {
        let finite = sp.to_array().iter().all(|x| x.is_finite());
        let r = if finite { self.generate(sp, g, dt_s) } else { self.gen_state };
        self.head = (self.head + 1) % SHAPER_HISTORY;
        self.since_reset = (self.since_reset + 1).min(SHAPER_HISTORY - 1);
        if let Some(slot) = self.hist.get_mut(self.head) {
            *slot = r.to_array();
        }
        let (imp, n) = g.shaper.impulses();
        let period = if n <= 1 { 0.0 } else { 2.0 * core::f32::consts::PI / g.omega0() };
        let lag = g.ref_lag_s;
        if n <= 1 && lag <= 0.0 {
            return r;
        }
        // Position and velocity `lag` behind the acceleration: the vehicle's acceleration follows
        // its command that late (tilt dynamics), and a feedback that compares with an on-time
        // position makes it catch up later with an acceleration the shaper never planned.
        let mut out = [0.0f32; 6];
        for (frac, amp) in imp.iter().take(n.max(1)) {
            let t = if n <= 1 { 0.0 } else { frac * period };
            let e = self.at(t + lag, dt_s);
            let e_acc = self.at(t, dt_s);
            for (k, o) in out.iter_mut().enumerate() {
                let x = if k >= 4 { e_acc.get(k) } else { e.get(k) };
                *o += amp * x.copied().unwrap_or_default();
            }
        }
        RefXy::from_array(&out)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::println;

    use super::*;

    #[test]
    fn the_reference_lag_is_the_payloads_at_full_gate_and_the_bare_vehicles_at_none() {
        let g = SwingGains { ref_lag_s: 0.25, ref_lag_bare_s: 0.15, ..gains(0.5) };
        // Exactly the parameter at either end (a steady gate must fly the tuned value).
        assert_eq!(g.ref_lag_for_gate(1.0), 0.25);
        assert_eq!(g.ref_lag_for_gate(0.0), 0.15);
        assert!((g.ref_lag_for_gate(0.5) - 0.2).abs() < 1e-6);
        assert_eq!(g.ref_lag_for_gate(7.0), 0.25);
        assert_eq!(g.ref_lag_for_gate(-1.0), 0.15);
    }

    const DT: f32 = 0.01;

    fn gains(l: f32) -> SwingGains {
        SwingGains {
            damping: true,
            shaper: ShaperKind::Zvd,
            generator: false,
            cable_m: l,
            estimate_cable: false,
            k_angle: 0.0,
            k_rate: 0.6,
            obs_factor: 2.0,
            acc_max_m_s2: 5.0,
            ref_wn_rad_s: 2.5,
            ref_vel_max_m_s: 3.0,
            ref_acc_max_m_s2: 4.0,
            ref_lag_s: 0.0,
            ref_lag_bare_s: 0.0,
            lead_s: 0.0,
            k_offset: 0.3,
            drag_per_kg: 0.0,
            steady_ff: false,
        }
    }

    /// A planar pendulum (exact, not small-angle) under a suspension point with acceleration
    /// a(t); returns (angle, rate). θ is the cable's angle from the vertical toward +x.
    /// One control period of [`pendulum`] in ten RK4 sub-steps.
    fn pendulum_period(mut theta: f64, mut rate: f64, a: f64, l: f64) -> (f64, f64) {
        for _ in 0..10 {
            (theta, rate) = pendulum(theta, rate, a, l, DT as f64 / 10.0);
        }
        (theta, rate)
    }

    fn pendulum(theta: f64, rate: f64, a: f64, l: f64, h: f64) -> (f64, f64) {
        // L θ̈ = −g sin θ − a cos θ; RK4.
        let g = GRAVITY_M_S2 as f64;
        let f = |th: f64, _w: f64| (-g * th.sin() - a * th.cos()) / l;
        let (k1t, k1w) = (rate, f(theta, rate));
        let (k2t, k2w) = (rate + 0.5 * h * k1w, f(theta + 0.5 * h * k1t, rate + 0.5 * h * k1w));
        let (k3t, k3w) = (rate + 0.5 * h * k2w, f(theta + 0.5 * h * k2t, rate + 0.5 * h * k2w));
        let (k4t, k4w) = (rate + h * k3w, f(theta + h * k3t, rate + h * k3w));
        (
            theta + h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t),
            rate + h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w),
        )
    }

    /// The observer, fed only the residual a vehicle of mass m_q would measure, recovers the
    /// angle and rate of a swinging payload; with accelerometer noise the error stays bounded.
    fn observe(noise: f32, l_setting: f32) -> (f32, f32) {
        let (l, m_q, m_l) = (1.0f64, 17.0f64, 10.0f64);
        let g = GRAVITY_M_S2 as f64;
        let gains = gains(l_setting);
        let mut obs = SwingObserver::new();
        let (mut th, mut w) = (0.35f64, 0.0f64);
        let mut normal = crate::test_noise::normal(0x9e37_79b9_7f4a_7c15);
        let (mut worst_q, mut worst_rate) = (0.0f32, 0.0f32);
        for k in 0..1500 {
            let t = k as f64 * DT as f64;
            // The vehicle weaves: a ±1 m/s² acceleration at 0.7 rad/s.
            let a = 1.0 * (0.7 * t).sin();
            (th, w) = pendulum_period(th, w, a, l);
            // Tension of a pendulum under an accelerating point (planar): m_L (g cos θ − a sin θ + L θ̇²).
            let tension = m_l * (g * th.cos() - a * th.sin() + l * w * w);
            let y = Vector3::new(
                (tension * th.sin() / m_q) as f32 + noise * normal(),
                noise * normal(),
                (tension * th.cos() / m_q) as f32 + noise * normal(),
            );
            let acc = Vector3::new(a as f32, 0.0, 0.0);
            obs.step(&y, &Vector2::zeros(), &acc, &Vector2::zeros(), &gains, true, true, DT);
            if t > 3.0 {
                let e = obs.estimate();
                worst_q = worst_q.max((e.q.x - th.sin() as f32).abs());
                worst_rate = worst_rate.max((e.q_dot.x - (th.cos() * w) as f32).abs());
            }
        }
        (worst_q, worst_rate)
    }

    #[test]
    fn observer_recovers_angle_and_rate_from_the_residual_alone() {
        // 20° of swing, ω ≈ 3.1 rad/s: q̇ peaks near 1.1 /s.
        let (q, r) = observe(0.0, 1.0);
        println!("ideal: |q − sin θ| ≤ {q:.4}, |q̇ − d/dt sin θ| ≤ {r:.4} 1/s");
        // Bound: 0.02 in q (≈ 1.1°, the small-angle model against a 20° swing) and 0.2 1/s.
        // The rate's bound is set by the model's equilibrium, the steady angle (a 5 s low-pass
        // of q): the weave's forced swing (1/(L(ω₀² − 0.7²)) ≈ 0.11 rad at 0.7 rad/s) passes
        // it at 27 %, ≈ 0.03 rad of equilibrium error, ω₀² · 0.03 ≈ 0.3 rad/s² of model error
        // against l₂ ≈ 3 ω₀²: 0.08 1/s with the equilibrium held at 0, 0.17 with it learned.
        assert!(q < 0.02 && r < 0.2, "ideal sensors: {q} {r}");
        // 0.05 m/s² white noise per sample (the realistic IMU preset).
        let (q, r) = observe(0.05, 1.0);
        println!("noisy: |q − sin θ| ≤ {q:.4}, |q̇ − d/dt sin θ| ≤ {r:.4} 1/s");
        assert!(q < 0.03 && r < 0.25, "noisy sensors: {q} {r}");
        // Cable setting 50 % off: the measurement still pins the angle.
        let (q, r) = observe(0.0, 0.5);
        println!("L setting 50 % short: {q:.4}, {r:.4}");
        assert!(q < 0.06 && r < 0.8, "L off: {q} {r}");
    }

    #[test]
    fn a_steady_angle_is_no_swing_rate_and_no_push() {
        // A payload hanging 10° off the vertical (2 kg under 17 kg, the payload's drag in
        // wind), the vehicle holding still: the model's equilibrium follows the steady angle,
        // so after it has learned it the rate estimate and the damper's push are zero. (With the
        // equilibrium held at 0 the observer balanced the measurement with a rate of
        // −l₁ (q_m − q), 0.4 1/s here, and the damper pushed on it without end.)
        let g = SwingGains { k_angle: 0.7, k_rate: 0.2, ..gains(1.0) };
        let pull = 2.0 * GRAVITY_M_S2 / 17.0;
        let th = 10f32.to_radians();
        let y = Vector3::new(pull * th.sin(), 0.0, pull * th.cos());
        let mut obs = SwingObserver::new();
        for _ in 0..6000 {
            obs.step(&y, &Vector2::zeros(), &Vector3::zeros(), &Vector2::zeros(), &g, true, true, DT);
        }
        let e = obs.estimate();
        assert!((e.q.x - th.sin()).abs() < 1e-3, "q {}", e.q.x);
        assert!(e.q_dot.norm() < 1e-3, "q̇ {}", e.q_dot);
        let push = damping(e, &g);
        assert!(push.norm() < 1e-3, "push {push}");
    }

    #[test]
    fn cable_length_is_estimated_from_the_swing() {
        // A 1.5 m pendulum swinging under a weaving vehicle, the setting 50 % off either way.
        for (l, setting) in [(1.5f64, 0.75f32), (1.5, 2.25), (0.3, 0.15), (0.5, 0.75)] {
            let mut est = CableEstimator::new();
            assert_eq!(est.cable_m(setting), setting, "nothing seen: the setting");
            let (mut th, mut w) = (0.2f64, 0.0f64);
            for k in 0..3000 {
                let t = k as f64 * DT as f64;
                let a = 0.8 * (0.9 * t).sin();
                (th, w) = pendulum_period(th, w, a, l);
                let q = Vector2::new(th.sin() as f32, 0.0);
                est.step(&q, &Vector2::new(a as f32, 0.0), GRAVITY_M_S2, 1.0);
            }
            let got = est.cable_m(setting);
            println!("L {l} m, setting {setting} m: estimate {got:.3} m");
            assert!((got as f64 - l).abs() < 0.08 * l, "L {l}: {got} (setting {setting})");
        }
    }

    /// The estimate after 40 s of a light payload (1 kg under 17 kg: a 0.58 m/s² pull) on
    /// `l` m, swinging from `theta0` under a vehicle weaving with `weave` m/s² at 0.9 rad/s,
    /// measured through an accelerometer with `noise` m/s² of white noise per sample: the
    /// angle is read as `y_h/|y|`, so the same noise sample enters it divided by the pull and
    /// the acceleration as it is (the realistic preset: 0.05).
    /// Returns `(the estimate, the length flown)`.
    fn estimate_noisy(l: f64, setting: f32, theta0: f64, weave: f64, noise: f32, seed: u64) -> (f32, f32) {
        let pull = (GRAVITY_M_S2 / 17.0) as f64;
        let mut est = CableEstimator::new();
        let mut normal = crate::test_noise::normal(seed);
        let (mut th, mut w) = (theta0, 0.0f64);
        for k in 0..4000 {
            let a = weave * (0.9 * k as f64 * DT as f64).sin();
            (th, w) = pendulum_period(th, w, a, l);
            let n = noise * normal();
            let q = Vector2::new(th.sin() as f32 + n / pull as f32, 0.0);
            est.step(&q, &Vector2::new(a as f32 + n, 0.0), GRAVITY_M_S2, 1.0);
        }
        (est.estimate_m().unwrap_or(setting), est.cable_m(setting))
    }

    #[test]
    fn the_noise_compensation_takes_out_what_white_noise_alone_puts_in_the_sums() {
        // Pure white noise as the measured angle (no pendulum, no motion): the filtered sums
        // then hold only the noise's products, and the compensation computed from the filter's
        // discrete moments (SVF_NOISE) must take them out. One 20 s memory of noise leaves
        // ±12 % in the sums; the mean over 100 of them must be within 3 % of zero.
        let mut est = CableEstimator::new();
        let mut normal = crate::test_noise::normal(0x5851_f42d_4c95_7f2d);
        let (e_xx, e_ddx) = SVF_NOISE;
        let (mut num_rel, mut den_rel) = (0.0f64, 0.0f64);
        for k in 1..=202_000 {
            let q = Vector2::new(0.1 * normal(), 0.1 * normal());
            est.step(&q, &Vector2::zeros(), 1.0, 1.0);
            if k > 2000 && k % 2000 == 0 {
                num_rel += ((est.num + est.noise_qu * e_ddx) / est.num) as f64 / 100.0;
                den_rel += ((est.den - est.noise_uu * e_xx) / est.den) as f64 / 100.0;
            }
        }
        println!("left of the noise's sums: num {num_rel:.4}, den {den_rel:.4}");
        assert!(num_rel.abs() < 0.03 && den_rel.abs() < 0.03, "num {num_rel}, den {den_rel}");
        // The moments are the discrete filter's, not the continuous formula's.
        let (w, z) = (SVF_WN, SVF_ZETA);
        assert!((e_xx - DT_S * w / (4.0 * z)).abs() > 0.02 * e_xx, "E[x²] {e_xx}");
        assert!((e_ddx + DT_S * w * w * w / (4.0 * z)).abs() > 0.05 * e_ddx.abs(), "E[ẍx] {e_ddx}");
    }

    #[test]
    fn the_cable_estimate_of_a_light_payload_is_not_pulled_by_the_accelerometers_noise() {
        // The noise of the measured angle (0.05 / 0.58 = 0.09 rad per sample) sits in the
        // regressor u = g q + a_h and, differentiated by the filter, in q̈: plain least squares
        // read it as a pendulum at the filter's own frequency and pulled a 1.5 m payload's
        // estimate to 0.72 m in 40 s (mean of the four). Compensated, the
        // estimate is unbiased: over four noise sequences its mean is within 8 % of the cable;
        // each one is within 25 % (the spread 40 s of this noise leaves with a 5° swing).
        let seeds =
            [0x2545_f491_4f6c_dd1d, 0x9e37_79b9_7f4a_7c15, 0xd1b5_4a32_d192_ed03, 0x8cb9_2ba7_2f3d_8dd7];
        for (l, setting) in [(1.5f64, 0.75f32), (1.5, 2.25), (2.0, 1.0), (0.5, 0.75), (0.3, 0.15)] {
            let runs = seeds.map(|seed| estimate_noisy(l, setting, 5f64.to_radians(), 0.3, 0.05, seed));
            let got = runs.map(|(raw, _)| raw as f64);
            let mean = got.iter().sum::<f64>() / got.len() as f64;
            println!("L {l} m, setting {setting} m, 5° swing: {got:.3?} (mean {mean:.3})");
            assert!((mean - l).abs() < 0.08 * l, "L {l}: mean {mean} (setting {setting})");
            assert!(got.iter().all(|g| (g - l).abs() < 0.25 * l), "L {l}: {got:?}");
            // What it flies with has moved from the setting at least a third of the way to the
            // cable (41-73 % here; half-way or more when the noise weighed 3 instead of 10:
            // `CABLE_NOISE_DISTRUST` trades this for the closed loop's short bias).
            for (_, flown) in runs {
                let (flown, set) = (flown as f64, setting as f64);
                println!(
                    "  flies {flown:.3}, {:.0} % of the way",
                    100.0 * (1.0 - (flown - l).abs() / (set - l).abs())
                );
                assert!(
                    (flown - l).abs() < 2.0 / 3.0 * (set - l).abs(),
                    "L {l}: flies {flown} (setting {set})"
                );
            }
            // Still payload, still vehicle: noise only; the estimate stays near the setting (the
            // compensated sums of pure noise are zero-mean, not zero: what is left of them earns
            // a little trust, up to 11 % here over 40 s).
            for seed in seeds {
                let (_, still) = estimate_noisy(l, setting, 0.0, 0.0, 0.05, seed);
                println!("  still, seed {seed:x}: {still:.3} m");
                assert!(
                    (still - setting).abs() < 0.15 * setting,
                    "still, L {l}: {still} (setting {setting})"
                );
            }
        }
    }

    #[test]
    fn the_cable_estimator_reads_the_swing_at_full_scale_under_the_vehicles_drag() {
        // 2 kg under 17 kg, 8 m/s of wind: the vehicle's drag (0.2 kg/m · 64 m²/s² / 17 kg =
        // 0.75 m/s²) sits in the horizontal residual beside a 10° swing. Measured from the
        // hold's steady residual over the vertical pull, the reading is sin 10° to the
        // small-angle model; over |y| it would be 21 % short (0.79 = y_z/|y| at rest).
        let g = gains(1.5);
        let (pull, drag) = (2.0 * GRAVITY_M_S2 / 17.0, 0.2 * 64.0 / 17.0);
        let th = 10f32.to_radians();
        let y = Vector3::new(drag + pull * th.sin(), 0.0, pull * th.cos());
        let mut obs = SwingObserver::new();
        obs.step(&y, &Vector2::new(drag, 0.0), &Vector3::zeros(), &Vector2::zeros(), &g, true, true, DT);
        let q = obs.estimate().q_rel.x;
        assert!((q - th.sin()).abs() < 1e-4, "q_rel {q}, sin θ {}", th.sin());
        // Without the steady residual it reads the drag as swing and the swing short.
        let mut bare = SwingObserver::new();
        bare.step(&y, &Vector2::zeros(), &Vector3::zeros(), &Vector2::zeros(), &g, true, true, DT);
        assert!((bare.estimate().q_rel.x - th.sin()).abs() > 0.3, "{}", bare.estimate().q_rel.x);
    }

    /// The residual of a vehicle with quadratic drag `κ` in wind `w`, moving at `v`, under a
    /// still payload pulling `pull` straight down \[m/s², NED\].
    fn drag_residual(kappa: f32, w: &Vector3<f32>, v: &Vector3<f32>, pull: f32) -> Vector3<f32> {
        let va = v - w;
        Vector3::new(0.0, 0.0, pull) - va * (kappa * va.norm())
    }

    #[test]
    fn drag_correction_takes_the_vehicles_drag_change_out_of_the_residual() {
        // 17 kg with c = 0.2 kg/m in 8 m/s from the south-west, a still 2 kg payload: after a
        // hold, the vehicle oscillates at 0.5 m/s along North, then East, then diagonally. The
        // drag's slope (0.094 m/s² per m/s across the wind, twice that along it) would read as
        // 4.7-9.4° of swing; what the correction leaves is the quadratic remainder,
        // κ|Δv|² ≤ 0.003 m/s², under 10 % of the linear change.
        let kappa = 0.2 / 17.0;
        let pull = 2.0 * GRAVITY_M_S2 / 17.0;
        for w in [Vector3::new(5.657, 5.657, 0.0), Vector3::new(-8.0, 0.0, 0.0)] {
            for dir in
                [Vector3::new(1.0f32, 0.0, 0.0), Vector3::new(0.0, 1.0, 0.0), Vector3::new(0.6, 0.8, 0.0)]
            {
                let mut d = DragCorrection::new();
                let hover = drag_residual(kappa, &w, &Vector3::zeros(), pull);
                for _ in 0..3000 {
                    let c = d.corrected(&hover, &Vector3::zeros(), kappa, true, DT);
                    assert!((c - hover).norm() < 1e-6);
                }
                let (mut raw_max, mut left_max) = (0.0f32, 0.0f32);
                for k in 0..400 {
                    let v = dir * (0.5 * libm::sinf(2.0 * k as f32 * DT));
                    let y = drag_residual(kappa, &w, &v, pull);
                    let c = d.corrected(&y, &v, kappa, false, DT);
                    raw_max = raw_max.max((y - hover).norm());
                    left_max = left_max.max((c - hover).norm());
                }
                assert!(raw_max > 0.04, "the drag changes: {raw_max}");
                assert!(left_max < 0.1 * raw_max, "{w:?} {dir:?}: {left_max} of {raw_max} left");
            }
        }
        // Still air: the steady residual is the payload's pull alone, and nothing is corrected.
        let mut d = DragCorrection::new();
        let y = Vector3::new(0.0, 0.0, pull);
        for _ in 0..1000 {
            d.corrected(&y, &Vector3::zeros(), kappa, true, DT);
        }
        assert_eq!(d.corrected(&y, &Vector3::new(1.0, -1.0, 0.0), kappa, true, DT), y);
        // Off, or a bad input: the residual unchanged.
        let bad = Vector3::new(f32::NAN, 0.0, 0.0);
        assert_eq!(d.corrected(&y, &bad, kappa, true, DT), y);
        assert_eq!(DragCorrection::new().corrected(&y, &Vector3::x(), 0.0, true, DT), y);
    }

    #[test]
    fn no_payload_means_no_swing_terms() {
        let g = gains(0.5);
        let mut obs = SwingObserver::new();
        // A residual of noise only (0.1 m/s²): below the gate.
        let still = |obs: &mut SwingObserver, y: Vector3<f32>| {
            obs.step(&y, &Vector2::zeros(), &Vector3::zeros(), &Vector2::zeros(), &g, true, true, DT)
        };
        for k in 0..100 {
            let s = if k % 2 == 0 { 0.1 } else { -0.1 };
            still(&mut obs, Vector3::new(s, -s, 0.05));
            assert_eq!(damping(obs.estimate(), &g), Vector2::zeros());
        }
        still(&mut obs, Vector3::new(f32::NAN, 0.0, 5.0));
        assert_eq!(*obs.estimate(), SwingEstimate::default());
    }

    #[test]
    fn damping_pushes_along_the_swing_rate_and_is_bounded() {
        let g = gains(0.5);
        let est =
            SwingEstimate { q_dot: Vector2::new(0.5, -0.2), gate: 1.0, pull_m_s2: 5.0, ..Default::default() };
        let a = damping(&est, &g);
        assert!(a.x > 0.0 && a.y < 0.0, "{a:?}");
        let big = SwingEstimate { q_dot: Vector2::new(50.0, 0.0), ..est };
        assert!((damping(&big, &g).norm() - g.acc_max_m_s2).abs() < 1e-4);
        let off = SwingGains { damping: false, ..g };
        assert_eq!(damping(&est, &off), Vector2::zeros());
    }

    /// Residual swing of an undamped pendulum after a shaped unit-velocity move, against the
    /// closed form |Σ A_i e^{jω t_i}| times the unshaped residual.
    fn residual_after_move(kind: ShaperKind, omega: f32, omega_design: f32) -> (f32, f32) {
        let l_design = GRAVITY_M_S2 / (omega_design * omega_design);
        let g = SwingGains { shaper: kind, generator: false, cable_m: l_design, ..gains(l_design) };
        let mut shaper = RefShaper::new(&Vector2::zeros());
        // The pendulum (linear, true frequency ω) driven by the shaped acceleration of a
        // reference that steps its velocity 0 → 1 m/s at t = 0 (acceleration impulse of 1/dt).
        let (mut th, mut w) = (0.0f32, 0.0f32);
        let mut prev_v = 0.0f32;
        let l = GRAVITY_M_S2 / (omega * omega);
        let mut peak = 0.0f32;
        for k in 0..1200 {
            let v_sp = if k >= 1 { 1.0 } else { 0.0 };
            let sp = RefXy { pos: Vector2::zeros(), vel: Vector2::new(v_sp, 0.0), acc: Vector2::zeros() };
            let r = shaper.step(&sp, &g, DT);
            let a = (r.vel.x - prev_v) / DT;
            prev_v = r.vel.x;
            // Exact ZOH of θ̈ = −ω² θ − a/L over one period.
            let (c, s) = (libm::cosf(omega * DT), libm::sinf(omega * DT));
            let th_eq = -a / (l * omega * omega);
            let (d, dd) = (th - th_eq, w);
            th = th_eq + d * c + dd / omega * s;
            w = -d * omega * s + dd * c;
            if k as f32 * DT > 4.0 {
                peak = peak.max(libm::sqrtf(th * th + (w / omega) * (w / omega)));
            }
        }
        // Unshaped: a velocity step Δv gives the amplitude Δv ω/(g) ... = Δv/(L ω).
        let unshaped = 1.0 / (l * omega);
        (peak / unshaped, kind.residual_vibration(omega, omega_design))
    }

    #[test]
    fn shapers_leave_the_closed_form_residual_at_and_around_their_frequency() {
        let wd = 4.43;
        for kind in [ShaperKind::Zv, ShaperKind::Zvd, ShaperKind::Ei] {
            for f in [0.8f32, 1.0, 1.2] {
                let (sim, closed) = residual_after_move(kind, wd * f, wd);
                println!("{kind:?} at {f:.1} ω_d: simulated {sim:.4}, closed form {closed:.4}");
                assert!((sim - closed).abs() < 0.01, "{kind:?} {f}: {sim} vs {closed}");
            }
        }
        // The textbook figures: ZV leaves 0 at ω_d and cos(0.4π) = 0.309 at ±20 %; ZVD 0.0955.
        assert!(ShaperKind::Zv.residual_vibration(4.43, 4.43) < 1e-3);
        assert!((ShaperKind::Zv.residual_vibration(1.2 * 4.43, 4.43) - 0.309).abs() < 2e-3);
        assert!((ShaperKind::Zvd.residual_vibration(0.8 * 4.43, 4.43) - 0.0955).abs() < 2e-3);
        assert!((ShaperKind::Ei.residual_vibration(4.43, 4.43) - 0.05).abs() < 2e-3);
        assert!((ShaperKind::Off.residual_vibration(3.0, 4.43) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn ahead_carries_the_swing_along_the_free_pendulum() {
        // The deviation carried 60 ms ahead at ω equals the free pendulum integrated over those
        // 60 ms (RK4 here), and keeps its energy; the reference and steady parts stay put.
        let w = 5.7f32;
        let est = SwingEstimate {
            q: Vector2::new(0.12, -0.05),
            q_dot: Vector2::new(-0.3, 0.4),
            q_ref: Vector2::new(0.02, 0.0),
            q_dot_ref: Vector2::new(0.05, 0.0),
            dev_slow: Vector2::new(0.01, 0.01),
            gate: 1.0,
            pull_m_s2: 5.0,
            ..Default::default()
        };
        let (dq, dqd) = est.deviation();
        let ahead = est.ahead(0.06, w);
        let (aq, aqd) = ahead.deviation();
        for axis in 0..2 {
            let (mut x, mut v) = (f64::from(dq[axis]), f64::from(dqd[axis]));
            let (wf, h) = (f64::from(w), 0.0006f64);
            for _ in 0..100 {
                let f = |x: f64, v: f64| (v, -wf * wf * x);
                let (k1x, k1v) = f(x, v);
                let (k2x, k2v) = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
                let (k3x, k3v) = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
                let (k4x, k4v) = f(x + h * k3x, v + h * k3v);
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            }
            assert!((f64::from(aq[axis]) - x).abs() < 1e-5, "axis {axis}: {} vs {x}", aq[axis]);
            assert!((f64::from(aqd[axis]) - v).abs() < 1e-4, "axis {axis}: {} vs {v}", aqd[axis]);
            let e0 = dqd[axis].powi(2) + (w * dq[axis]).powi(2);
            let e1 = aqd[axis].powi(2) + (w * aq[axis]).powi(2);
            assert!((e1 - e0).abs() < 1e-5 * e0.max(1e-6), "energy {e0} -> {e1}");
        }
        assert_eq!((ahead.q_ref, ahead.q_dot_ref, ahead.dev_slow), (est.q_ref, est.q_dot_ref, est.dev_slow));
        // Nothing to carry: no time, or no frequency.
        assert_eq!(est.ahead(0.0, w), est);
        assert_eq!(est.ahead(0.05, 0.0), est);
    }

    #[test]
    fn generator_flies_a_step_in_near_minimum_time_without_overshoot() {
        // Minimum time of a rest-to-rest move of D within v and a: D/v + v/a (v reached), or
        // 2 sqrt(D/a) (triangle). The generator brakes at 0.9 a and ends on a short linear
        // tail, so it may take a little longer, never less, and must not pass the target.
        for (d, v, a) in [(5.0f32, 5.0f32, 4.0f32), (5.0, 2.5, 4.0), (1.0, 5.0, 2.0), (20.0, 3.0, 4.0)] {
            let g = SwingGains {
                shaper: ShaperKind::Off,
                generator: true,
                ref_vel_max_m_s: v,
                ref_acc_max_m_s2: a,
                ref_wn_rad_s: 3.0,
                ..gains(0.5)
            };
            let t_min = if v * v / a < d { d / v + v / a } else { 2.0 * libm::sqrtf(d / a) };
            let mut s = RefShaper::new(&Vector2::zeros());
            let sp = RefXy { pos: Vector2::new(d, 0.0), ..Default::default() };
            let mut arrive = None;
            let mut max_x = 0.0f32;
            for k in 1..3000 {
                let r = s.step(&sp, &g, DT);
                max_x = max_x.max(r.pos.x);
                if arrive.is_none() && d - r.pos.x <= 0.01 * d {
                    arrive = Some(k as f32 * DT);
                }
            }
            let t = arrive.unwrap_or(f32::INFINITY);
            println!("D {d} v {v} a {a}: 99 % at {t:.2} s, minimum {t_min:.2} s, max {max_x:.4}");
            assert!(t >= 0.95 * t_min && t <= 1.15 * t_min + 0.3, "D {d}: {t} vs {t_min}");
            assert!(max_x <= d + 1e-3, "overshoot {max_x}");
        }
    }

    #[test]
    fn reference_pendulum_ends_at_rest_after_a_shaped_move() {
        // The same pendulum the damper compares with, driven by the ZVD-shaped reference's
        // acceleration: the shaper cancels the swing at its design frequency, so q_ref swings
        // during the move (about a/g) and is back at rest once the move is over.
        let g = SwingGains { generator: true, ref_vel_max_m_s: 5.0, ..gains(0.5) };
        let mut s = RefShaper::new(&Vector2::zeros());
        let mut obs = SwingObserver::new();
        let sp = RefXy { pos: Vector2::new(5.0, 0.0), ..Default::default() };
        let hanging = Vector3::new(0.0, 0.0, 5.0);
        let mut peak = 0.0f32;
        let mut tail = 0.0f32;
        for k in 0..800 {
            let r = s.step(&sp, &g, DT);
            obs.step(&hanging, &Vector2::zeros(), &Vector3::zeros(), &r.acc, &g, true, true, DT);
            let q = obs.estimate().q_ref.x;
            peak = peak.max(q.abs());
            if k >= 600 {
                tail = tail.max(q.abs());
            }
        }
        // Its own light damping (ζ 0.1) detunes the shaper a little: what is left is ≤ 2 % of
        // the swing during the move (unshaped, a bang-bang move would leave most of it).
        println!("q_ref peak {peak:.4}, after the move {tail:.5}");
        assert!(tail < 0.02 * peak, "tail {tail} vs peak {peak}");
        // a 4 m/s² reference swings a pendulum to about atan(a/g), less after the shaper.
        assert!(peak > 0.1 && peak < 0.45, "peak {peak}");
    }

    #[test]
    fn generator_respects_its_limits_and_passes_a_feasible_setpoint() {
        let g = SwingGains { shaper: ShaperKind::Off, generator: true, ..gains(0.5) };
        let mut s = RefShaper::new(&Vector2::zeros());
        let sp = RefXy { pos: Vector2::new(5.0, 5.0), ..Default::default() };
        let mut last = RefXy::default();
        for _ in 0..1000 {
            last = s.step(&sp, &g, DT);
            assert!(last.vel.norm() <= g.ref_vel_max_m_s + 1e-4);
            assert!(last.acc.norm() <= g.ref_acc_max_m_s2 + 1e-3);
        }
        assert!((last.pos - sp.pos).norm() < 1e-3, "{last:?}");
        // A slow ramp within the limits is followed without lag once started on it.
        let mut s = RefShaper::new(&Vector2::zeros());
        s.reset(&Vector2::zeros(), &Vector2::new(1.0, 0.0));
        for k in 1..500 {
            let t = k as f32 * DT;
            let sp = RefXy { pos: Vector2::new(t, 0.0), vel: Vector2::new(1.0, 0.0), acc: Vector2::zeros() };
            let r = s.step(&sp, &g, DT);
            // Within one period's travel (the generator integrates toward this step's setpoint).
            assert!((r.pos.x - t).abs() < 0.011, "t {t}: {}", r.pos.x);
            // The one-period offset kicks the first steps (≤ 10k · k · v dt); then it is smooth.
            let acc_max = if k <= 10 { 1.0 } else { 0.05 };
            assert!(r.acc.norm() < acc_max, "t {t}: {:?}", r.acc);
        }
    }

    #[test]
    fn the_reference_pendulum_is_at_rest_by_its_amplitude() {
        let w = 3.13; // 1 m
        // A shaped move's leftover ringing (0.015 amplitude), seen at its zero crossing (all
        // rate, 0.047 1/s) and at its turning point: at rest either way.
        assert!(reference_at_rest(&Vector2::zeros(), &Vector2::new(0.015 * w, 0.0), w));
        assert!(reference_at_rest(&Vector2::new(0.0, 0.015), &Vector2::zeros(), w));
        // A move's trailing angle, or the same ringing at 0.025: not at rest.
        assert!(!reference_at_rest(&Vector2::new(0.2, 0.0), &Vector2::zeros(), w));
        assert!(!reference_at_rest(&Vector2::new(0.015, 0.0), &Vector2::new(0.0, 0.02 * w), w));
    }
}
