//! The SOGP disturbance observer of the position loop: one GP per NED axis.
//!
//! Paper eq. 52–56 as resolved by the sheet, §3.5. Each axis has its own [`Sogp`] over the
//! paper's five inputs (eq. 56), translated from the attitude loop to the position loop:
//!
//! | eq. 56 | here, for axis j | scale |
//! |---|---|---|
//! | u₀, actual input | achieved specific thrust a_T,0,j (z: offset by −g) | 5 m/s² |
//! | e_angle, state error | position error p_j − p_c,j | 5 m |
//! | e_drate, derivative of the rate error | acceleration error (f_d,prev + g e3 − a₀)_j | 5 m/s² |
//! | x_ζ, actual state | velocity v_j | 5 m/s |
//! | x_r, actual rate state | attitude: pitch θ (x), roll φ (y), tilt acos R33 (z) | 0.5 rad |
//!
//! Absolute position is deliberately not an input: it would not generalise along a spraying lane.
//!
//! Two targets, chosen by `PLB_GP_TARGET`:
//! - **Residual** (sheet (3.9)–(3.12)): `y = a₀ − (g e3 + a_T,0)`, the acceleration the nominal
//!   model does not explain (cable pull, mass mismatch, wind). The correction is subtracted from
//!   the specific-thrust command, `f_d ← f_d − K_GP ŷ`, `K_GP = diag(k_xy, k_xy, 1)`: this is
//!   eq. 54 (`u = u₀ + y_GP`) expressed before the thrust/attitude conversion.
//! - **Effectiveness** (paper eq. 52–53, sheet (3.13)–(3.14)): `ζ = Δa₀/Δa_T,0`, the increments
//!   taken over `PLB_GP_ESPAN` periods (not one: see [`EFF_SPAN_MAX`]), accepted only when `|Δa_T,0| > ε_u`
//!   (eq. 53 with the absolute value) and `ζ` lies within what the GP may predict. The GP learns `ζ − 1` (so that its
//!   zero prior is the nominal effectiveness) and `Ĝ = 1 + μ`, clamped to `[0.3, 3]`, divides the
//!   increment of the IBKS law or the command of PID/IBS. For IBKS this is the GP's proper role:
//!   the incremental law already cancels the residual through `a₀`, so a residual correction on
//!   top of it would count the disturbance twice (sheet §2.3, §3.5).
//!
//! Each step predicts at `x_k` with the state of step k−1, then trains. Every output is bounded;
//! a non-finite value gives a zero correction (nominal effectiveness) for that step, and a
//! numerical failure resets the GP, so the cascade falls back to its base law at once.
//!
//! # Training schedule: one quantum of work per step
//!
//! A 100 Hz loop is sized for its worst step, so training is spread out: each step does at most
//! one SOGP *work quantum*, of about the same cost (O(N²): 2.5 N² multiply-adds and N²/2 rotation
//! elements, sheet §3.4), never two:
//!
//! 1. if an axis's GP has a deletion pending (its set was full and took a novel input as the
//!    N+1-th vector, [`Sogp::update_deferred`]), complete it ([`Sogp::complete_pending`]);
//! 2. otherwise train the next axis, in round-robin order x → y → z, that has a queued sample;
//! 3. otherwise (nothing to learn: hover without novelty, training off) a maintenance quantum:
//!    recompute a few entries of one GP's diag Q exactly from its Cholesky factor
//!    ([`Sogp::refresh_qdiag`]), which bounds the drift of the only recursively kept quantity.
//!
//! On the flight controller (bare-metal builds, [`crate::sogp::PAD_ROWS`]) the SOGP's O(N²)
//! kernels run over the whole budget N whatever the number of basis vectors in use (inert
//! padding rows, bit-identical results), so a quantum costs the same with 5 vectors as with 50,
//! and every period does about the same work: the worst period is what the loop is sized for,
//! and it is close to the mean (see README, Loop timing). The SITL skips the padding rows and
//! gets the same results bit for bit, faster.
//!
//! Each axis queues its latest accepted sample `(x_k, y_k)`; a newer one replaces an older one
//! not yet learned (the freshest data wins). Predictions always use every vector held, the
//! pending N+1-th included.
//!
//! * **Training rate**: at most one update per period over the three axes, 100 updates/s in all:
//!   33 Hz per axis when all three train and their inputs are not novel, down to 17 Hz per axis
//!   while every update is novel on a full set (an update and a deletion, two periods). One
//!   axis alone trains at up to 100 Hz (50 Hz with deletions). The sheet's §3.3 item 9 recommends
//!   20–50 Hz training for the non-stationary spraying case anyway.
//! * **Latency**: a sample is learned at most 5 periods (50 ms) after it was taken (the other
//!   two axes' updates and up to three pending deletions first), or replaced by a fresher one.
//! * When training is off (on the ground, saturated, landing) the queue is emptied; a pending
//!   deletion is still completed, so the model is never left half-updated.

use heapless::HistoryBuf;
use nalgebra::Vector3;

use crate::math::{GRAVITY_M_S2, clamp, sat};
use crate::sogp::{Reject, Scalar, Sogp, SogpConfig};

/// The SOGP scalar of the flight core: f32 on every target, host included, so that the SITL
/// flies what the board flies. The `sogp-f64` feature builds the f64 oracle instead (for the
/// f32-against-f64 flight comparison; an M7 with a double-precision FPU could also use it).
#[cfg(not(feature = "sogp-f64"))]
pub type GpScalar = f32;
/// The SOGP scalar of the flight core (f64: the `sogp-f64` feature is on).
#[cfg(feature = "sogp-f64")]
pub type GpScalar = f64;

/// Input dimension of each axis's GP (eq. 56).
pub const GP_INPUTS: usize = 5;

/// Inputs of the three GPs, one row per NED axis.
pub type GpFeatures = [[f32; GP_INPUTS]; 3];

/// What the GPs learn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GpTarget {
    /// Acceleration residual (sheet (3.10)).
    Residual,
    /// Control effectiveness (paper eq. 52).
    Effectiveness,
}

/// Configuration of the observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpConfig {
    /// Training target.
    pub target: GpTarget,
    /// RBF length scale ℓ in normalised units.
    pub length_scale: f32,
    /// σ_f² of the residual target \[(m/s²)²\].
    pub signal_var: f32,
    /// σ₀² of the residual target \[(m/s²)²\].
    pub noise_var: f32,
    /// σ_f² of the effectiveness target \[-\].
    pub eff_signal_var: f32,
    /// σ₀² of the effectiveness target \[-\].
    pub eff_noise_var: f32,
    /// Novelty tolerance ε_tol relative to σ_f².
    pub novelty_tol: f32,
    /// Horizontal gain k_xy of the residual correction.
    pub k_xy: f32,
    /// Bound of |ŷ| per axis \[m/s²\].
    pub y_max_m_s2: Vector3<f32>,
    /// Smallest |Δa_T,0| of an effectiveness sample \[m/s²\] (over its span).
    pub eps_u_m_s2: f32,
    /// Periods an effectiveness sample's increments span, 1..=[`EFF_SPAN_MAX`].
    pub eff_span: usize,
}

/// Counters of the observer, for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GpStats {
    /// Accepted training updates, all axes.
    pub updates: u32,
    /// Refused training samples (non-finite, outlier), all axes.
    pub rejects: u32,
    /// Numerical resets, all axes.
    pub resets: u32,
    /// Steps whose prediction was not usable (non-finite), all axes.
    pub fallbacks: u32,
    /// Basis vectors in use per axis.
    pub basis: [u16; 3],
}

/// Longest span of an effectiveness sample's increments \[periods\] (`PLB_GP_ESPAN`, default 5):
/// `ζ = (a₀,k − a₀,k−S) / (a_T,0,k − a_T,0,k−S)`. Over one period the increments of a point
/// hold are the loop's answer to sensor noise, and the command of step k answers the noise of
/// sample k−1, which `a₀,k − a₀,k−1` also holds: the ratio is biased upward (realistic sensors
/// in wind taught North 1.2–2.0, true 1, and `ibks-sogp` did up to 8 % worse than `ibks`).
/// Over S periods a commanded change grows S-fold while the accelerometer's noise in `Δa₀`
/// does not, and the noise sample shared with the command is one of S; a longer span lets more
/// of a disturbance's own change in (the ranges sweep: 5 periods best, 10 worse). The ring of
/// past pairs holds this many: 10 × 24 bytes.
pub const EFF_SPAN_MAX: usize = 10;

/// Smallest and largest learned effectiveness relative to nominal (sheet (3.14)).
const EFF_MIN: f32 = 0.3;
const EFF_MAX: f32 = 3.0;
/// Reject an update whose innovation exceeds this many predictive standard deviations (§3.3 item 5).
const OUTLIER_SIGMAS: f64 = 5.0;

/// Entries of diag Q a maintenance quantum recomputes: six forward solves of N²/2
/// multiply-adds, about the work of one update (module doc).
const MAINTENANCE_ROWS: usize = 6;

/// Input normalisation x̃ = (x − offset)/scale (fixed, never running statistics: sheet (3.1)).
fn input_offset(axis: usize) -> [f32; GP_INPUTS] {
    let u0 = if axis == 2 { -GRAVITY_M_S2 } else { 0.0 };
    [u0, 0.0, 0.0, 0.0, 0.0]
}
const INPUT_SCALE: [f32; GP_INPUTS] = [5.0, 5.0, 5.0, 5.0, 0.5];

/// The SOGP hyperparameters of one axis.
// Not inlined: cold, three callers (issue 10).
#[inline(never)]
fn sogp_config(cfg: &GpConfig, axis: usize) -> SogpConfig<GP_INPUTS> {
    let (sf2, sn2) = match cfg.target {
        GpTarget::Residual => (cfg.signal_var, cfg.noise_var),
        GpTarget::Effectiveness => (cfg.eff_signal_var, cfg.eff_noise_var),
    };
    SogpConfig {
        length_scale: f64::from(cfg.length_scale),
        signal_var: f64::from(sf2),
        noise_var: f64::from(sn2),
        novelty_tol: f64::from(cfg.novelty_tol),
        outlier_sigmas: OUTLIER_SIGMAS,
        offset: input_offset(axis),
        scale: INPUT_SCALE,
    }
}

/// The observer: three GPs of budget `N`.
#[derive(Debug, Clone)]
pub struct GpObserver<const N: usize> {
    gps: [Sogp<N, GP_INPUTS, GpScalar>; 3],
    cfg: GpConfig,
    /// The last [`EFF_SPAN_MAX`] `(a₀, a_T,0)` pairs.
    prev: HistoryBuf<(Vector3<f32>, Vector3<f32>), EFF_SPAN_MAX>,
    stats: GpStats,
    /// The latest accepted sample of each axis, not yet learned (see the module doc).
    queued: [Option<([f32; GP_INPUTS], f32)>; 3],
    /// The axis whose turn is next.
    turn: usize,
    /// The axis whose diag Q a maintenance quantum refreshes next.
    maint_turn: usize,
}

/// The GP configuration could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpConfigError;

impl<const N: usize> GpObserver<N> {
    /// An empty observer.
    pub fn new(cfg: &GpConfig) -> Result<Self, GpConfigError> {
        let mk = |axis: usize| Sogp::new(sogp_config(cfg, axis)).map_err(|_| GpConfigError);
        Ok(Self {
            gps: [mk(0)?, mk(1)?, mk(2)?],
            cfg: *cfg,
            prev: HistoryBuf::new(),
            stats: GpStats::default(),
            queued: [None; 3],
            turn: 0,
            maint_turn: 0,
        })
    }

    /// Take a new configuration in place and forget what was learned; on an invalid
    /// configuration nothing changes.
    pub fn reconfigure(&mut self, cfg: &GpConfig) -> Result<(), GpConfigError> {
        for axis in 0..3 {
            sogp_config(cfg, axis).validate().map_err(|_| GpConfigError)?;
        }
        for (axis, gp) in self.gps.iter_mut().enumerate() {
            gp.reconfigure(sogp_config(cfg, axis)).map_err(|_| GpConfigError)?;
        }
        self.cfg = *cfg;
        self.prev.clear();
        self.queued = [None; 3];
        self.turn = 0;
        self.stats.basis = [0; 3];
        Ok(())
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }

    /// Forget everything learned.
    pub fn reset(&mut self) {
        for gp in &mut self.gps {
            gp.reset();
        }
        self.prev.clear();
        self.queued = [None; 3];
        self.turn = 0;
        self.stats.basis = [0; 3];
    }

    /// Counters.
    pub fn stats(&self) -> GpStats {
        self.stats
    }

    fn predict(&mut self, axis: usize, x: &[f32; GP_INPUTS]) -> Option<f32> {
        let gp = self.gps.get(axis)?;
        // Only the mean is used: the O(N) path, not the O(N²) variance.
        match gp.predict_mean(x) {
            Ok(mean) => Some(mean.to_f32()),
            _ => {
                self.stats.fallbacks = self.stats.fallbacks.wrapping_add(1);
                None
            }
        }
    }

    /// Queue the sample of `axis` (replacing one not yet learned).
    fn queue(&mut self, axis: usize, x: &[f32; GP_INPUTS], y: f32) {
        if let Some(q) = self.queued.get_mut(axis) {
            *q = Some((*x, y));
        }
    }

    /// One work quantum (module doc): complete a pending deletion, else learn the next queued
    /// sample in round-robin order. With `train` off the queue is emptied first.
    fn work(&mut self, train: bool) {
        if !train {
            self.queued = [None; 3];
        }
        if let Some(axis) = self.gps.iter().position(|gp| gp.has_pending()) {
            let r = self.gps[axis].complete_pending();
            if let Some(r) = r {
                self.count(axis, r.map(|_| ()));
            }
            return;
        }
        for k in 0..3 {
            let axis = (self.turn + k) % 3;
            if let Some((x, y)) = self.queued[axis].take() {
                self.turn = (axis + 1) % 3;
                let r = self.gps[axis].update_deferred(&x, y).map(|_| ());
                if r.is_ok() {
                    self.stats.updates = self.stats.updates.wrapping_add(1);
                }
                self.count(axis, r);
                return;
            }
        }
        // Nothing to learn: a maintenance quantum of about the same cost (module doc).
        let axis = self.maint_turn % 3;
        self.maint_turn = (axis + 1) % 3;
        if let Some(gp) = self.gps.get_mut(axis) {
            gp.refresh_qdiag(MAINTENANCE_ROWS);
        }
    }

    /// Count an outcome's failure and refresh the basis size of `axis`.
    fn count(&mut self, axis: usize, r: Result<(), Reject>) {
        match r {
            Ok(()) => {}
            Err(Reject::Numerical) => self.stats.resets = self.stats.resets.wrapping_add(1),
            Err(_) => self.stats.rejects = self.stats.rejects.wrapping_add(1),
        }
        if let (Some(b), Some(gp)) = (self.stats.basis.get_mut(axis), self.gps.get(axis)) {
            *b = gp.len() as u16;
        }
    }

    /// Residual target: the correction `K_GP ŷ(x_k)` \[m/s², NED\] to subtract from `f_d`, then
    /// queue `y_k = a₀ − (g e3 + a_T,0)` if `train` and do one training quantum (module doc).
    pub fn residual_step(
        &mut self,
        x: &GpFeatures,
        a0: &Vector3<f32>,
        at0: &Vector3<f32>,
        train: bool,
    ) -> Vector3<f32> {
        let y = a0 - (at0 + Vector3::new(0.0, 0.0, GRAVITY_M_S2));
        let k = Vector3::new(self.cfg.k_xy, self.cfg.k_xy, 1.0);
        let mut corr = Vector3::zeros();
        for (axis, xa) in x.iter().enumerate() {
            let y_hat = self.predict(axis, xa).unwrap_or(0.0);
            corr[axis] = k[axis] * sat(y_hat, self.cfg.y_max_m_s2[axis]);
            if train {
                self.queue(axis, xa, y[axis]);
            }
        }
        self.work(train);
        if corr.iter().all(|c| c.is_finite()) { corr } else { Vector3::zeros() }
    }

    /// Effectiveness target: `Ĝ(x_k)` per axis (1 = nominal), then train on
    /// `ζ − 1 = Δa₀/Δa_T,0 − 1` for the axes where `|Δa_T,0| > ε_u`, if `train`: queued, and
    /// one training quantum per step (module doc).
    pub fn effectiveness_step(
        &mut self,
        x: &GpFeatures,
        a0: &Vector3<f32>,
        at0: &Vector3<f32>,
        train: bool,
    ) -> Vector3<f32> {
        let mut g = Vector3::repeat(1.0);
        for (axis, xa) in x.iter().enumerate() {
            let mu = self.predict(axis, xa).unwrap_or(0.0);
            g[axis] = clamp(1.0 + mu, EFF_MIN, EFF_MAX);
        }
        // The pair `span` periods back.
        let span = self.cfg.eff_span.clamp(1, EFF_SPAN_MAX);
        // The differences read the pair in place: a copy of it out of the history was a
        // memmove (LLVM could not prove the two apart), which linked compiler-builtins' 1.5 KB
        // `memmove` into the image for 24 bytes.
        let diffs = self
            .prev
            .oldest_ordered()
            .rev()
            .nth(span - 1)
            .map(|(a_prev, u_prev)| (a0 - a_prev, at0 - u_prev));
        if let (true, Some((da, du))) = (train, diffs) {
            for (axis, xa) in x.iter().enumerate() {
                if du[axis].abs() > self.cfg.eps_u_m_s2 {
                    let zeta = da[axis] / du[axis];
                    // A ratio outside what the GP may predict measures a disturbance's change
                    // or noise, not the effectiveness: refused (clamped, it pulled the GP to
                    // the bounds).
                    if (EFF_MIN..=EFF_MAX).contains(&zeta) {
                        self.queue(axis, xa, zeta - 1.0);
                    }
                }
            }
        }
        self.work(train);
        self.prev.write((*a0, *at0));
        if g.iter().all(|v| v.is_finite()) { g } else { Vector3::repeat(1.0) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::Gains;
    use crate::params::{ParamId, Params};

    fn config(target: f32) -> GpConfig {
        let mut p = Params::new();
        p.set(ParamId::PLB_GP_TARGET, target).unwrap();
        Gains::from_params(&p).gp
    }

    #[test]
    fn residual_observer_learns_a_constant_payload_pull_and_bounds_its_output() {
        let mut obs = GpObserver::<16>::new(&config(1.0)).unwrap();
        // Hover with a 10 kg payload under m_hat = 17 kg: a0 = 0, a_T0 = -g 27/17.
        let at0 = Vector3::new(0.0, 0.0, -GRAVITY_M_S2 * 27.0 / 17.0);
        let x: GpFeatures = [[0.0; GP_INPUTS], [0.0; GP_INPUTS], [at0.z, 0.0, 0.0, 0.0, 0.0]];
        let mut corr = Vector3::zeros();
        for _ in 0..200 {
            corr = obs.residual_step(&x, &Vector3::zeros(), &at0, true);
        }
        // y_z = -g + 27/17 g = +(10/17) g: positive is an extra downward disturbance.
        let expected = GRAVITY_M_S2 * 10.0 / 17.0;
        assert!((corr.z - expected).abs() < 0.1, "{corr:?} vs {expected}");
        // k_xy = 0 by default: no horizontal correction.
        assert_eq!((corr.x, corr.y), (0.0, 0.0));
        assert!(obs.stats().updates > 0 && obs.stats().basis[2] >= 1);
    }

    #[test]
    fn effectiveness_observer_learns_a_heavier_vehicle() {
        let mut obs = GpObserver::<16>::new(&config(2.0)).unwrap();
        // True mass 27 kg, m_hat 17: an increment of a_T,0 gives 17/27 of it in a0.
        let ratio = 17.0 / 27.0;
        let mut g = Vector3::repeat(1.0);
        for k in 0..400 {
            let u = libm::sinf(k as f32 * 0.3) * 2.0;
            let at0 = Vector3::new(u, -u, -GRAVITY_M_S2 / ratio + u);
            let a0 = Vector3::new(u * ratio, -u * ratio, u * ratio);
            let x: GpFeatures = [[0.0; GP_INPUTS]; 3];
            g = obs.effectiveness_step(&x, &a0, &at0, true);
        }
        for axis in 0..3 {
            assert!((g[axis] - ratio).abs() < 0.05, "axis {axis}: {}", g[axis]);
        }
    }

    /// The effectiveness a point hold teaches, with a noisy accelerometer under an incremental
    /// law (the command cancels the measured acceleration, through a first-order motor), over
    /// increments of `span` periods, with a threshold ε_u both spans pass (0.02 m/s²: the
    /// hold's one-period increments are about 0.03). The true effectiveness is 1.
    fn hold_teaches(span: usize) -> f32 {
        let mut cfg = config(2.0);
        cfg.eff_span = span;
        cfg.eps_u_m_s2 = 0.02;
        let mut obs = GpObserver::<16>::new(&cfg).unwrap();
        let mut normal = crate::test_noise::normal(0x2545_f491_4f6c_dd1d);
        let mut noise = || 0.1 * normal();
        let (mut u, mut cmd) = (0.0f32, 0.0f32);
        let mut g = Vector3::repeat(1.0);
        for _ in 0..3000 {
            // Motor lag 50 ms at 10 ms; the achieved thrust is what the core's model knows.
            u += (cmd - u) * 0.2;
            let a = u + noise();
            let at0 = Vector3::new(u, 0.0, -GRAVITY_M_S2);
            g = obs.effectiveness_step(&[[0.0; GP_INPUTS]; 3], &Vector3::new(a, 0.0, 0.0), &at0, true);
            // Incremental hold: cancel the measured acceleration.
            cmd = u - a;
        }
        assert!(obs.stats().basis[0] >= 1, "span {span}: it learned something on x");
        g.x
    }

    /// Every thrust increment of a point hold answers noise the acceleration increment also
    /// holds, so `ζ` is biased upward. For this loop (`u_k = ρ u_k−1 − α n_k−1`, `ρ = 1 − α`)
    /// the bias of the S-period slope is, in closed form, `ρ^(S−1) (1 − ρ²) / (2α (1 − ρ^S))`:
    /// 4.5 over one period, 0.55 over five. The GP averages ratios and refuses those outside
    /// [0.3, 3], which caps the one-period bias near 1; over the default span it must be above
    /// zero (the analysis's sign), within the closed form's 0.55 and under half the one-period
    /// figure. (A high ε_u selects the largest noise answers and raises it: 1.1 at 0.1 m/s².)
    #[test]
    fn effectiveness_of_a_noisy_hold_is_less_biased_over_a_longer_span() {
        let rho = 0.8f32;
        let bias = |s: i32| rho.powi(s - 1) * (1.0 - rho * rho) / (2.0 * 0.2 * (1.0 - rho.powi(s)));
        assert!((bias(1) - 4.5).abs() < 1e-3 && (bias(5) - 0.548).abs() < 1e-3);
        let span = config(2.0).eff_span;
        assert_eq!(span, 5, "the default span");
        let (one, long) = (hold_teaches(1) - 1.0, hold_teaches(span) - 1.0);
        assert!(one > 0.0 && long > 0.0, "biased upward: {one}, {long}");
        assert!(long <= bias(5) + 0.05 && long < one / 2.0, "over {span} periods {long}, over one {one}");
    }

    #[test]
    fn reconfiguring_in_place_forgets_and_takes_the_new_hyperparameters() {
        let mut obs = GpObserver::<16>::new(&config(1.0)).unwrap();
        let at0 = Vector3::new(0.0, 0.0, -GRAVITY_M_S2 * 27.0 / 17.0);
        let x: GpFeatures = [[0.0; GP_INPUTS], [0.0; GP_INPUTS], [at0.z, 0.0, 0.0, 0.0, 0.0]];
        for _ in 0..50 {
            obs.residual_step(&x, &Vector3::zeros(), &at0, true);
        }
        assert!(obs.stats().basis[2] > 0);
        let mut cfg = config(1.0);
        cfg.length_scale = 2.0;
        obs.reconfigure(&cfg).unwrap();
        assert_eq!(obs.stats().basis, [0; 3]);
        assert_eq!(obs.config().length_scale, 2.0);
        // Forgotten: the correction starts from the prior again.
        assert_eq!(obs.residual_step(&x, &Vector3::zeros(), &at0, false), Vector3::zeros());
        let mut bad = cfg;
        bad.noise_var = -1.0;
        assert!(obs.reconfigure(&bad).is_err());
        assert_eq!(obs.config().length_scale, 2.0, "a refused config changes nothing");
    }

    #[test]
    fn one_training_quantum_per_step_round_robin() {
        let mut obs = GpObserver::<4>::new(&config(1.0)).unwrap();
        let at0 = Vector3::new(0.3, -0.2, -GRAVITY_M_S2 * 27.0 / 17.0);
        let mut pending_steps = 0;
        for k in 0..60 {
            // Novel inputs on every axis: the sets fill, then every update leaves a deletion.
            let v = k as f32 * 0.7;
            let x: GpFeatures = [[v, 0.0, 0.0, 0.0, 0.0], [0.0, v, 0.0, 0.0, 0.0], [at0.z, 0.0, v, 0.0, 0.0]];
            let before = (obs.stats().updates, obs.gps.iter().filter(|g| g.has_pending()).count());
            obs.residual_step(&x, &Vector3::zeros(), &at0, true);
            let after = (obs.stats().updates, obs.gps.iter().filter(|g| g.has_pending()).count());
            // Never two quanta in one step: an update, or a completed deletion, not both.
            assert!(after.0 - before.0 <= 1, "step {k}: {before:?} → {after:?}");
            assert!(after.1 <= 1, "step {k}: two pending deletions");
            if before.1 == 1 {
                assert_eq!(after.0, before.0, "step {k}: a deletion step also trained");
                pending_steps += 1;
            }
        }
        assert!(pending_steps > 10, "{pending_steps}");
        assert!(obs.stats().basis.iter().all(|&b| b as usize <= 5));
        assert_eq!(obs.stats().resets, 0);
    }

    #[test]
    fn non_finite_samples_give_the_nominal_law() {
        let mut obs = GpObserver::<16>::new(&config(1.0)).unwrap();
        let x: GpFeatures = [[f32::NAN; GP_INPUTS]; 3];
        // One training quantum per step: three steps try all three axes' samples.
        for _ in 0..3 {
            let corr = obs.residual_step(&x, &Vector3::zeros(), &Vector3::new(0.0, 0.0, -GRAVITY_M_S2), true);
            assert_eq!(corr, Vector3::zeros());
        }
        assert!(obs.stats().rejects >= 3);
        let g = obs.effectiveness_step(&x, &Vector3::repeat(f32::NAN), &Vector3::zeros(), true);
        assert_eq!(g, Vector3::repeat(1.0));
    }
}
