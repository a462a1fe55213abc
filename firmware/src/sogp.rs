//! Fixed-budget sparse online Gaussian process (SOGP) regression with a single output.
//!
//! Csató & Opper, "Sparse on-line Gaussian processes", Neural Computation 14(3), 2002. This
//! module implements the equation sheet's (3.1)–(3.8), which replace the paper's eq. 49–51:
//! the posterior mean `μ(x) = k_xᵀ α` (eq. 49), the posterior covariance
//! `K0(x, x') + k_xᵀ C k_x'` (eq. 50, with `k_xᵀ` for the printed `k_x^t` and the sum over the
//! basis-vector set BV only), and the squared-exponential kernel (eq. 51) with the signal
//! variance σ_f² that eq. 51 leaves out.
//!
//! * In: `x` in the caller's units, normalised per dimension as `x̃ = (x − offset) / scale`
//!   with fixed scales (sheet (3.1): running statistics would silently move the stored BVs);
//!   `y` in the caller's units, for which σ_f² and σ0² are given.
//! * Out: [`Prediction`] with the posterior mean and the variance of the latent `f(x)` (no σ0²).
//!
//! # State, budget and memory
//!
//! `N` basis vectors of dimension `D`: BV `[[f64; D]; N]` (normalised inputs), `α: [f64; N]`,
//! `C, Q: [[f64; N]; N]` (`Q = K_BV⁻¹`), and the active count `n ≤ N`; every routine works on the
//! leading `n × n` block. Memory is `8·(2N² + N·D + N)` bytes: N = 50, D = 6 gives
//! 2·50²·8 B = 40 KB for C and Q, about 42.8 KB in all. There is no rollback copy (it would double
//! that): the scalars (γ, σ², η, r) are validated before an update is applied and the result
//! (finite, `Q_ii > 0`, `−Q_ii ≤ C_ii ≤ 0` up to rounding) is checked after it; on failure the
//! model resets and [`Reject::Numerical`] is returned. An update costs about 5–7 N² flops
//! (sheet §3.4), a prediction about 2 N² (the variance needs `Q k` and `C k`).
//!
//! # Why f64
//!
//! The recursion state (α, C, Q) and the kernel are f64. The sheet's §3.3 item 1 reports that the
//! pure-f32 recursion diverged within about 100 updates (posterior covariance indefinite, entries
//! reaching 1e30) for every ε_tol ≤ 0.01 at σ0²/σ_f² = 0.0025, while f64 never diverged. The
//! Cortex-M7 has a double-precision FPU, but `thumbv7em-none-eabihf` assumes a single-precision
//! one: build with `-C target-cpu=cortex-m7`, or every f64 operation becomes a soft-float call.
//!
//! # Safeguards (sheet §3.3)
//!
//! * Cancellation-free variance (3.3): `γ = clamp(k* − kᵀQk, 0, k*)`,
//!   `σ² = γ + max(0, kᵀ(ê + Ck))`, clamped to `[γ, k*]`; so `η ≥ 1` is finite and
//!   `r ∈ [−1/σ0², −1/(σ0² + k*)]`.
//! * C and Q are updated on one triangle and mirrored, so they stay exactly symmetric.
//! * Non-finite `x` or `y` is refused before any state is touched; so is an outlier
//!   `|y − m| > outlier_sigmas · sqrt(σ0² + σ²)`.
//! * Deletion uses score (3.7a) `ε_i = |α_i| / Q_ii` and the downdates (3.8); when the set is
//!   full, a novel input is added to a virtual `N + 1` set (never stored) and the lowest-score
//!   vector of that set is deleted, which may be the new one; the new vector takes the deleted
//!   slot (swap-remove).
//! * The sheet's rollback (§3.3 item 4) is replaced by a reset, to keep the memory at one copy.
//! * Conditioning: ε_tol bounds γ from below and so bounds cond(K_BV). In a 1e5-update drifting
//!   stream (N = 50, D = 3, σ0²/σ_f² = 0.0025) ε_tol = 1e-2 kept `|Q K − I| ≤ 3.1e-8`; at
//!   ε_tol = 1e-3 it reached 3e-4 to 2e-3 while the set filled with near-duplicates (Q still
//!   SPD, no reset), against about 1e-12 for a freshly computed inverse: the bordering step of
//!   (3.5) amplifies rounding by about `1/γ`. Prefer ε_tol ≥ 1e-2 (the sheet suggests 0.02).
#![allow(clippy::needless_range_loop)] // Matrix code: explicit indices read like the equations.

use libm::{exp, fabs, sqrt};

/// Hyperparameters of the SOGP (sheet (3.1), §3.5 for starting values).
///
/// Inputs are normalised as `x̃ = (x − offset) / scale` per dimension, with fixed scales (never
/// running statistics). Changing any field online requires a reset (sheet §3.3 item 8), so the
/// config is fixed at construction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SogpConfig<const D: usize> {
    /// Kernel length scale ℓ, in normalised units.
    pub length_scale: f64,
    /// Signal variance σ_f² (= `k* = K0(x, x)`), in output units squared.
    pub signal_var: f64,
    /// Observation-noise variance σ0², in output units squared.
    pub noise_var: f64,
    /// Novelty threshold ε_tol relative to `k*`: `γ > ε_tol · k*` adds a basis vector. In (0, 1).
    pub novelty_tol: f64,
    /// Outlier gate: an update is refused if `|y − m| > outlier_sigmas · sqrt(σ0² + σ²)`.
    /// `f64::INFINITY` disables the gate.
    pub outlier_sigmas: f64,
    /// Per-dimension input offset, in input units.
    pub offset: [f32; D],
    /// Per-dimension input scale, in input units; must be finite and > 0.
    pub scale: [f32; D],
}

/// Why a [`SogpConfig`] (or budget) was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigError {
    /// `length_scale` not finite and > 0, or `1/(2ℓ²)` not representable.
    LengthScale,
    /// `signal_var` not finite and > 0.
    SignalVar,
    /// `noise_var` not finite and > 0, or `noise_var + signal_var` overflows.
    NoiseVar,
    /// `novelty_tol` not in the open interval (0, 1).
    NoveltyTol,
    /// `outlier_sigmas` NaN or ≤ 0 (`f64::INFINITY` is allowed).
    OutlierSigmas,
    /// `offset[dim]` not finite.
    Offset {
        /// Offending input dimension.
        dim: usize,
    },
    /// `scale[dim]` not finite and > 0.
    Scale {
        /// Offending input dimension.
        dim: usize,
    },
    /// The budget `N` is zero.
    ZeroBudget,
}

impl<const D: usize> SogpConfig<D> {
    /// Check every hyperparameter; `Ok` means [`Sogp::new`] accepts the config (for `N ≥ 1`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.length_scale) || !pos(0.5 / (self.length_scale * self.length_scale)) {
            return Err(ConfigError::LengthScale);
        }
        if !pos(self.signal_var) {
            return Err(ConfigError::SignalVar);
        }
        if !pos(self.noise_var) || !(self.noise_var + self.signal_var).is_finite() {
            return Err(ConfigError::NoiseVar);
        }
        if !(self.novelty_tol > 0.0 && self.novelty_tol < 1.0) {
            return Err(ConfigError::NoveltyTol);
        }
        // +∞ passes and disables the gate.
        if self.outlier_sigmas.is_nan() || self.outlier_sigmas <= 0.0 {
            return Err(ConfigError::OutlierSigmas);
        }
        for (dim, o) in self.offset.iter().enumerate() {
            if !o.is_finite() {
                return Err(ConfigError::Offset { dim });
            }
        }
        for (dim, s) in self.scale.iter().enumerate() {
            if !(s.is_finite() && *s > 0.0) {
                return Err(ConfigError::Scale { dim });
            }
        }
        Ok(())
    }
}

/// Posterior of the latent function at one input (sheet (3.2)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prediction {
    /// Posterior mean `μ(x) = k_xᵀ α`, in output units.
    pub mean: f64,
    /// Posterior variance of `f(x)` (without σ0²), in `[0, σ_f²]`, output units squared.
    pub var: f64,
}

/// What an accepted update did to the basis-vector set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Update {
    /// Novel input (3.5): added as a new basis vector.
    Added,
    /// Not novel (3.6): projected on the current BV set; BV and Q unchanged.
    Projected,
    /// Set full and input novel: added to a virtual `N + 1` set, then the lowest-score vector
    /// (3.7a) was deleted by (3.8). `deleted < N` is the slot that was removed; the new vector now
    /// occupies it. `deleted == N` means the new vector itself scored lowest and was dropped (the
    /// BV set is unchanged; α and C received the `η = 1` projection of the input).
    AddedAndDeleted {
        /// Slot of the removed vector, or `N` for the incoming one.
        deleted: usize,
    },
}

/// Why an update (or prediction) was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reject {
    /// An input component, or its normalised value, is not finite. State untouched.
    NonFiniteInput,
    /// The target is not finite. State untouched.
    NonFiniteTarget,
    /// `|y − m| > outlier_sigmas · sqrt(σ0² + σ²)`. State untouched.
    Outlier,
    /// From [`Sogp::update`]: a scalar or the updated state failed its check; the model was reset
    /// (empty BV set). From [`Sogp::predict`]: the result was not finite (cannot happen while the
    /// state invariants hold); nothing was changed.
    Numerical,
}

/// Diagnostics of the stored state, from [`Sogp::health`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Health {
    /// Active basis vectors.
    pub n: usize,
    /// Every entry of α, C and Q (leading `n × n` block) is finite.
    pub finite: bool,
    /// `max_ij |(Q K_BV − I)_ij|`: how far Q is from `K_BV⁻¹`.
    pub inverse_err: f64,
    /// `max_ij |C_ij − C_ji|`.
    pub c_asym: f64,
    /// `max_ij |Q_ij − Q_ji|`.
    pub q_asym: f64,
    /// Q has a Cholesky factor without jitter (symmetric positive definite).
    pub q_spd: bool,
    /// The posterior covariance at the BVs, `K + K C K`, has a Cholesky factor after adding
    /// [`Health::JITTER_REL`]`· k*` to its diagonal (positive semidefinite up to rounding).
    pub post_cov_psd: bool,
    /// `min_i (K + K C K)_ii`: the smallest posterior variance at a BV (`k*` when empty).
    pub min_post_var: f64,
}

impl Health {
    /// Diagonal jitter for the PSD test of `K + K C K`, relative to `k*`.
    pub const JITTER_REL: f64 = 1e-9;
}

/// Relative tolerance of the post-update diagonal check `−Q_ii ≤ C_ii ≤ 0`. In exact arithmetic
/// `C ⪯ 0` (posterior variance ≤ prior) and `Q + C ⪰ 0` (posterior variance ≥ 0) hold after
/// (3.5), (3.6) and (3.8); rounding moves the bounds by about machine epsilon times `Q_ii`.
const DIAG_TOL_REL: f64 = 1e-6;

/// The `N + 1` state after the full update (3.5) of a full set, read entry by entry without
/// being stored. Extended index `N` is the incoming input.
struct Grown<const N: usize> {
    /// `C k` over the stored BVs.
    ck: [f64; N],
    /// `ê = Q k` over the stored BVs.
    e: [f64; N],
    /// `q` of (3.4).
    q: f64,
    /// `r` of (3.4).
    r: f64,
    /// `γ` of (3.3), > ε_tol k*.
    gamma: f64,
    /// `1/γ`.
    inv_gamma: f64,
}

impl<const N: usize> Grown<N> {
    /// `α'_a = α_a + (Ck)_a q`, and `q` for the new vector.
    fn alpha(&self, alpha: &[f64; N], a: usize) -> f64 {
        match (alpha.get(a), self.ck.get(a)) {
            (Some(al), Some(ck)) => al + ck * self.q,
            _ => self.q,
        }
    }

    /// `C' = [[C + r Ck Ckᵀ, r Ck], [r Ckᵀ, r]]`, symmetric by construction.
    fn c(&self, c: &[[f64; N]; N], a: usize, b: usize) -> f64 {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        match (self.ck.get(lo), self.ck.get(hi)) {
            (Some(cl), Some(ch)) => c[lo][hi] + self.r * cl * ch,
            (Some(cl), None) => self.r * cl,
            _ => self.r,
        }
    }

    /// `Q' = [[Q + ê êᵀ/γ, −ê/γ], [−êᵀ/γ, 1/γ]]`, symmetric by construction.
    fn qm(&self, qm: &[[f64; N]; N], a: usize, b: usize) -> f64 {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        match (self.e.get(lo), self.e.get(hi)) {
            (Some(el), Some(eh)) => qm[lo][hi] + el * eh * self.inv_gamma,
            (Some(el), None) => -el * self.inv_gamma,
            _ => self.inv_gamma,
        }
    }
}

/// Kernel vector and the moments of (3.3) at one input.
struct Moments {
    /// `m = kᵀα`.
    mean: f64,
    /// `γ = clamp(k* − kᵀQk, 0, k*)`.
    gamma: f64,
    /// `σ² = γ + max(0, kᵀ(ê + Ck))`, clamped to `[γ, k*]`.
    var: f64,
}

/// Fixed-budget sparse online GP: at most `N` basis vectors of input dimension `D`, one output.
///
/// Memory: `8·(2N² + N·D + N)` bytes (N = 50, D = 6: 40 KB for C and Q, 42.8 KB in all). No heap.
/// [`Sogp::health`] needs a further `2N²·8` bytes of stack (40 KB at N = 50).
#[derive(Clone, Debug)]
pub struct Sogp<const N: usize, const D: usize> {
    cfg: SogpConfig<D>,
    /// `1 / (2ℓ²)`.
    inv_two_l2: f64,
    /// Basis vectors, normalised inputs `x̃`.
    bv: [[f64; D]; N],
    /// Mean coefficients α of (3.2).
    alpha: [f64; N],
    /// Covariance coefficients C of (3.2); symmetric.
    c: [[f64; N]; N],
    /// Inverse Gram matrix `Q = K_BV⁻¹`; symmetric positive definite.
    q: [[f64; N]; N],
    /// Active basis vectors, `n ≤ N`.
    n: usize,
    updates: u32,
    resets: u32,
    rejects: u32,
}

impl<const N: usize, const D: usize> Sogp<N, D> {
    /// The budget: the most basis vectors the model holds.
    pub const BUDGET: usize = N;

    /// An empty model (prior `GP(0, K0)`), if the config is valid and `N ≥ 1`.
    pub fn new(cfg: SogpConfig<D>) -> Result<Self, ConfigError> {
        if N == 0 {
            return Err(ConfigError::ZeroBudget);
        }
        cfg.validate()?;
        Ok(Self {
            cfg,
            inv_two_l2: 0.5 / (cfg.length_scale * cfg.length_scale),
            bv: [[0.0; D]; N],
            alpha: [0.0; N],
            c: [[0.0; N]; N],
            q: [[0.0; N]; N],
            n: 0,
            updates: 0,
            resets: 0,
            rejects: 0,
        })
    }

    /// Take new hyperparameters in place (no second copy of the state on the stack) and empty
    /// the BV set: ℓ, σ_f² or the scales change the kernel, so what was learned no longer holds
    /// (sheet §3.3 item 8). On an invalid config nothing changes.
    pub fn reconfigure(&mut self, cfg: SogpConfig<D>) -> Result<(), ConfigError> {
        cfg.validate()?;
        self.cfg = cfg;
        self.inv_two_l2 = 0.5 / (cfg.length_scale * cfg.length_scale);
        self.reset();
        Ok(())
    }

    /// Empty the BV set (back to the prior). Keeps the config and the counters.
    pub fn reset(&mut self) {
        self.bv = [[0.0; D]; N];
        self.alpha = [0.0; N];
        self.c = [[0.0; N]; N];
        self.q = [[0.0; N]; N];
        self.n = 0;
    }

    /// The config the model was built with.
    pub fn config(&self) -> &SogpConfig<D> {
        &self.cfg
    }

    /// Active basis vectors.
    pub fn len(&self) -> usize {
        self.n
    }

    /// No basis vectors: predictions are the prior.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Prior variance σ_f² (= `k*`), the upper bound of [`Prediction::var`].
    pub fn prior_var(&self) -> f64 {
        self.cfg.signal_var
    }

    /// Accepted updates (saturating).
    pub fn updates(&self) -> u32 {
        self.updates
    }

    /// Automatic resets after a numerical failure (saturating). [`Sogp::reset`] does not count.
    pub fn resets(&self) -> u32 {
        self.resets
    }

    /// Refused updates of any [`Reject`] kind, including numerical resets (saturating).
    pub fn rejects(&self) -> u32 {
        self.rejects
    }

    /// Posterior mean and latent variance at `x` (sheet (3.2), (3.3); paper eq. 49–50).
    pub fn predict(&self, x: &[f32; D]) -> Result<Prediction, Reject> {
        let xt = self.normalise(x).ok_or(Reject::NonFiniteInput)?;
        let mut k = [0.0; N];
        let mut e = [0.0; N];
        let mut ck = [0.0; N];
        let m = self.moments(&xt, &mut k, &mut e, &mut ck).ok_or(Reject::Numerical)?;
        Ok(Prediction { mean: m.mean, var: m.var })
    }

    /// The posterior mean `μ(x) = k_xᵀ α` alone (3.2): O(N·D), against O(N²) for
    /// [`Sogp::predict`], which also needs `Q k` and `C k` for the variance. Bit-identical to
    /// `predict(x)?.mean` (the same sum in the same order).
    pub fn predict_mean(&self, x: &[f32; D]) -> Result<f64, Reject> {
        let xt = self.normalise(x).ok_or(Reject::NonFiniteInput)?;
        let n = self.n.min(N);
        let mut mean = 0.0;
        for i in 0..n {
            mean += self.kernel(&self.bv[i], &xt) * self.alpha[i];
        }
        if mean.is_finite() { Ok(mean) } else { Err(Reject::Numerical) }
    }

    /// Learn one sample `(x, y)` by (3.3)–(3.8).
    ///
    /// Non-finite data and outliers are refused with the model state unchanged (only
    /// [`Sogp::rejects`] counts them). [`Reject::Numerical`] means the model was reset.
    pub fn update(&mut self, x: &[f32; D], y: f32) -> Result<Update, Reject> {
        let Some(xt) = self.normalise(x) else {
            return Err(self.refuse(Reject::NonFiniteInput));
        };
        if !y.is_finite() {
            return Err(self.refuse(Reject::NonFiniteTarget));
        }
        let y = f64::from(y);
        let kstar = self.cfg.signal_var;

        // (3.3)
        let mut k = [0.0; N];
        let mut e = [0.0; N];
        let mut ck = [0.0; N];
        let Some(mo) = self.moments(&xt, &mut k, &mut e, &mut ck) else {
            return Err(self.fail());
        };

        // (3.4); σ0² + σ² ≥ σ0² > 0 because σ² ≥ γ ≥ 0.
        let s0 = self.cfg.noise_var + mo.var;
        let resid = y - mo.mean;
        if fabs(resid) > self.cfg.outlier_sigmas * sqrt(s0) {
            return Err(self.refuse(Reject::Outlier));
        }
        let q = resid / s0;
        let r = -1.0 / s0;
        if !(q.is_finite() && r.is_finite() && s0 > 0.0) {
            return Err(self.fail());
        }

        let n = self.n.min(N);
        let novel = mo.gamma > self.cfg.novelty_tol * kstar;
        let outcome = if !novel {
            // (3.6): η = (σ0² + σ²)/(σ0² + σ² − γ); the denominator is ≥ σ0² > 0.
            let eta = s0 / (s0 - mo.gamma);
            if !(eta.is_finite() && eta >= 1.0) {
                return Err(self.fail());
            }
            self.project(n, &ck, &e, eta * q, eta * r);
            Update::Projected
        } else {
            // γ > ε_tol k* > 0, so 1/γ ≤ 1/(ε_tol k*).
            let inv_gamma = 1.0 / mo.gamma;
            if !inv_gamma.is_finite() {
                return Err(self.fail());
            }
            if n < N {
                self.add(n, &xt, &ck, &e, q, r, inv_gamma);
                Update::Added
            } else {
                let g = Grown { ck, e, q, r, gamma: mo.gamma, inv_gamma };
                match self.add_and_delete(&xt, &g) {
                    Some(deleted) => Update::AddedAndDeleted { deleted },
                    None => return Err(self.fail()),
                }
            }
        };

        if !self.state_ok() {
            return Err(self.fail());
        }
        self.updates = self.updates.saturating_add(1);
        Ok(outcome)
    }

    /// Diagnostics (tests, ground checks; O(N³), and 2N²·8 bytes of stack): the inverse error of
    /// Q, the symmetry of C and Q, Q SPD, and `K + K C K` PSD (Cholesky with a tiny jitter).
    pub fn health(&self) -> Health {
        let n = self.n.min(N);
        let kstar = self.cfg.signal_var;
        let mut kb = [[0.0; N]; N];
        for i in 0..n {
            for j in i..n {
                let v = self.kernel(&self.bv[i], &self.bv[j]);
                kb[i][j] = v;
                kb[j][i] = v;
            }
        }

        let mut finite = true;
        let mut c_asym: f64 = 0.0;
        let mut q_asym: f64 = 0.0;
        let mut inverse_err: f64 = 0.0;
        for i in 0..n {
            finite &= self.alpha[i].is_finite();
            for j in 0..n {
                finite &= self.c[i][j].is_finite() && self.q[i][j].is_finite();
                c_asym = c_asym.max(fabs(self.c[i][j] - self.c[j][i]));
                q_asym = q_asym.max(fabs(self.q[i][j] - self.q[j][i]));
                let mut s = 0.0;
                for l in 0..n {
                    s += self.q[i][l] * kb[l][j];
                }
                let id = if i == j { 1.0 } else { 0.0 };
                // NaN-propagating max: a NaN entry must not hide behind `f64::max`.
                let d = fabs(s - id);
                inverse_err = if d.is_nan() { d } else { inverse_err.max(d) };
            }
        }

        let mut m = [[0.0; N]; N];
        for i in 0..n {
            m[i][..n].copy_from_slice(&self.q[i][..n]);
        }
        let q_spd = cholesky_in_place(&mut m, n);

        // M = K + K C K, row by row: t = (K C)_i, M_ij = K_ij + t · K_j.
        let mut min_post_var = kstar;
        for i in 0..n {
            let mut t = [0.0; N];
            for l in 0..n {
                let mut s = 0.0;
                for p in 0..n {
                    s += kb[i][p] * self.c[p][l];
                }
                t[l] = s;
            }
            for j in 0..n {
                let mut s = kb[i][j];
                for l in 0..n {
                    s += t[l] * kb[l][j];
                }
                m[i][j] = s;
            }
        }
        for i in 0..n {
            for j in (i + 1)..n {
                let v = 0.5 * (m[i][j] + m[j][i]);
                m[i][j] = v;
                m[j][i] = v;
            }
            min_post_var = min_post_var.min(m[i][i]);
            m[i][i] += Health::JITTER_REL * kstar;
        }
        let post_cov_psd = cholesky_in_place(&mut m, n);

        Health { n, finite, inverse_err, c_asym, q_asym, q_spd, post_cov_psd, min_post_var }
    }

    /// `x̃ = (x − offset) / scale` in f64; `None` if any component is not finite.
    fn normalise(&self, x: &[f32; D]) -> Option<[f64; D]> {
        let mut xt = [0.0; D];
        for d in 0..D {
            let v = (f64::from(x[d]) - f64::from(self.cfg.offset[d])) / f64::from(self.cfg.scale[d]);
            if !v.is_finite() {
                return None;
            }
            xt[d] = v;
        }
        Some(xt)
    }

    /// (3.1): `K0(a, b) = σ_f² exp(−|a − b|² / (2ℓ²))` on normalised inputs.
    fn kernel(&self, a: &[f64; D], b: &[f64; D]) -> f64 {
        let mut d2 = 0.0;
        for d in 0..D {
            let t = a[d] - b[d];
            d2 += t * t;
        }
        // d2 may be +∞ for far inputs: exp(−∞) = 0, still finite.
        self.cfg.signal_var * exp(-d2 * self.inv_two_l2)
    }

    /// (3.3): fill `k`, `ê = Q k`, `C k` (leading n) and return `m`, `γ`, `σ²`; `None` if a sum
    /// is not finite (the clamps below would otherwise hide a NaN).
    fn moments(
        &self,
        xt: &[f64; D],
        k: &mut [f64; N],
        e: &mut [f64; N],
        ck: &mut [f64; N],
    ) -> Option<Moments> {
        let n = self.n.min(N);
        let kstar = self.cfg.signal_var;
        for i in 0..n {
            k[i] = self.kernel(&self.bv[i], xt);
        }
        let mut mean = 0.0;
        let mut kqk = 0.0;
        let mut kpk = 0.0; // kᵀ(ê + Ck)
        for i in 0..n {
            let mut ei = 0.0;
            let mut ci = 0.0;
            for j in 0..n {
                ei += self.q[i][j] * k[j];
                ci += self.c[i][j] * k[j];
            }
            e[i] = ei;
            ck[i] = ci;
            mean += k[i] * self.alpha[i];
            kqk += k[i] * ei;
            kpk += k[i] * (ei + ci);
        }
        if !(mean.is_finite() && kqk.is_finite() && kpk.is_finite()) {
            return None;
        }
        let gamma = (kstar - kqk).max(0.0).min(kstar);
        let var = (gamma + kpk.max(0.0)).min(kstar).max(gamma);
        Some(Moments { mean, gamma, var })
    }

    /// (3.6): `s = Ck + ê`, `α += s (η q)`, `C += (η r) s sᵀ` on the upper triangle, mirrored.
    fn project(&mut self, n: usize, ck: &[f64; N], e: &[f64; N], eq: f64, er: f64) {
        let n = n.min(N);
        let mut s = [0.0; N];
        for i in 0..n {
            s[i] = ck[i] + e[i];
            self.alpha[i] += s[i] * eq;
        }
        for i in 0..n {
            let ri = er * s[i];
            for j in i..n {
                let v = self.c[i][j] + ri * s[j];
                self.c[i][j] = v;
                self.c[j][i] = v;
            }
        }
    }

    /// (3.5) into the free slot `n < N`: `s = [Ck; 1]`, `α ← [α; 0] + s q`,
    /// `C ← [[C, 0], [0, 0]] + r s sᵀ`, `Q ← [[Q, 0], [0, 0]] + [ê; −1][ê; −1]ᵀ/γ`.
    #[allow(clippy::too_many_arguments)]
    fn add(&mut self, n: usize, xt: &[f64; D], ck: &[f64; N], e: &[f64; N], q: f64, r: f64, inv_gamma: f64) {
        if n >= N {
            return;
        }
        for i in 0..n {
            self.alpha[i] += ck[i] * q;
            let ri = r * ck[i];
            let ei = e[i] * inv_gamma;
            for j in i..n {
                let cv = self.c[i][j] + ri * ck[j];
                self.c[i][j] = cv;
                self.c[j][i] = cv;
                let qv = self.q[i][j] + ei * e[j];
                self.q[i][j] = qv;
                self.q[j][i] = qv;
            }
            self.c[i][n] = ri;
            self.c[n][i] = ri;
            self.q[i][n] = -ei;
            self.q[n][i] = -ei;
        }
        self.alpha[n] = q;
        self.c[n][n] = r;
        self.q[n][n] = inv_gamma;
        self.bv[n] = *xt;
        self.n = n + 1;
    }

    /// Full set, novel input: (3.5) into the virtual `N + 1` set `g`, then delete
    /// `j = argmin ε_i = |α_i|/Q'_ii` (3.7a) by (3.8). With `α* = α'_j, c* = C'_jj, q* = Q'_jj`,
    /// `Q* = Q'_{·j}`, `C* = C'_{·j}` over the remaining vectors:
    /// `α ← α' − Q* α*/q*`, `C ← C' + c* Q*Q*ᵀ/q*² − (Q*C*ᵀ + C*Q*ᵀ)/q*`, `Q ← Q' − Q*Q*ᵀ/q*`.
    /// The new vector (extended index N) takes slot j (swap-remove). Returns j, or `None` if a
    /// pivot is not positive.
    ///
    /// Q is computed in the equivalent order "delete j from Q, then add the new vector", because
    /// in `Q' − Q*Q*ᵀ/q*` the `ê êᵀ/γ` terms, of size `1/γ`, would cancel. Both orders give
    /// `K_BV⁻¹` of the final set in exact arithmetic.
    fn add_and_delete(&mut self, xt: &[f64; D], g: &Grown<N>) -> Option<usize> {
        let n = N;
        let mut j = n;
        let mut best = f64::INFINITY;
        for a in 0..=n {
            let qa = g.qm(&self.q, a, a);
            if !(qa > 0.0 && qa.is_finite()) {
                return None;
            }
            let score = fabs(g.alpha(&self.alpha, a)) / qa;
            if score < best {
                best = score;
                j = a;
            }
        }
        let j = if j < N {
            j
        } else {
            // Deleting the vector just added gives exactly (3.6) with η = 1 and Q unchanged;
            // applying it directly avoids the 1/γ cancellation in Q.
            self.project(n, &g.ck, &g.e, g.q, g.r);
            return Some(n);
        };

        let a_star = g.alpha(&self.alpha, j);
        let c_star = g.c(&self.c, j, j);
        let q_star = g.qm(&self.q, j, j);
        let inv_q = 1.0 / q_star;
        let qjj = self.q[j][j];
        let inv_qjj = 1.0 / qjj;
        let ej = g.e[j];
        // Novelty of the new vector against the set without j: γ_r = γ + ê_j²/Q_jj ≥ γ.
        let gamma_r = g.gamma + ej * ej * inv_qjj;
        let inv_gr = 1.0 / gamma_r;
        if !(inv_q.is_finite() && qjj > 0.0 && inv_qjj.is_finite() && inv_gr.is_finite()) {
            return None;
        }
        // Final slots 0..N: slot j holds the new vector (extended index N), the others keep theirs.
        let ext = |s: usize| if s == j { n } else { s };

        // Column j of the extended Q' and C', indexed by final slot; stored column j of Q; and
        // ê_r = Q_r k_r = ê − Q_{·j} ê_j/Q_jj, the projection on the set without j.
        let mut qs = [0.0; N];
        let mut cs = [0.0; N];
        let mut qcol = [0.0; N];
        let mut er = [0.0; N];
        for s in 0..N {
            qs[s] = g.qm(&self.q, ext(s), j);
            cs[s] = g.c(&self.c, ext(s), j);
        }
        for a in 0..N {
            if a == j {
                continue;
            }
            qcol[a] = self.q[a][j];
            er[a] = g.e[a] - qcol[a] * ej * inv_qjj;
        }

        // α and C by (3.8) on the extended state. Each remaining pair reads its own extended
        // entry (a stored entry away from row j, or one not stored at all) before writing, so
        // the update is in place.
        for sa in 0..N {
            let qa = qs[sa] * inv_q;
            for sb in sa..N {
                let cv = g.c(&self.c, ext(sa), ext(sb)) + c_star * qa * (qs[sb] * inv_q)
                    - (qs[sa] * cs[sb] + cs[sa] * qs[sb]) * inv_q;
                self.c[sa][sb] = cv;
                self.c[sb][sa] = cv;
            }
        }
        for s in 0..N {
            self.alpha[s] = g.alpha(&self.alpha, ext(s)) - qs[s] * a_star * inv_q;
        }

        // Q: Q_r = Q^(r) − Q_{·j}Q_{j·}/Q_jj, then (3.5) with ê_r, γ_r into slot j.
        for a in 0..N {
            if a == j {
                continue;
            }
            let qa = qcol[a] * inv_qjj;
            let ea = er[a] * inv_gr;
            for b in a..N {
                if b == j {
                    continue;
                }
                let v = self.q[a][b] - qa * qcol[b] + ea * er[b];
                self.q[a][b] = v;
                self.q[b][a] = v;
            }
            self.q[a][j] = -ea;
            self.q[j][a] = -ea;
        }
        self.q[j][j] = inv_gr;
        self.bv[j] = *xt;
        Some(j)
    }

    /// Post-update check: α, C, Q finite; `Q_ii > 0`; `−Q_ii ≤ C_ii ≤ 0` within rounding.
    fn state_ok(&self) -> bool {
        let n = self.n.min(N);
        for i in 0..n {
            if !self.alpha[i].is_finite() {
                return false;
            }
            for j in 0..n {
                if !(self.c[i][j].is_finite() && self.q[i][j].is_finite()) {
                    return false;
                }
            }
            let qii = self.q[i][i];
            let cii = self.c[i][i];
            if !(qii > 0.0 && cii <= DIAG_TOL_REL * qii && cii >= -(1.0 + DIAG_TOL_REL) * qii) {
                return false;
            }
        }
        true
    }

    /// Count a refusal that leaves the model untouched.
    fn refuse(&mut self, why: Reject) -> Reject {
        self.rejects = self.rejects.saturating_add(1);
        why
    }

    /// Numerical failure: reset, count, and report.
    fn fail(&mut self) -> Reject {
        self.reset();
        self.resets = self.resets.saturating_add(1);
        self.refuse(Reject::Numerical)
    }
}

/// In-place Cholesky of the leading `n × n` block (lower triangle); true if every pivot is > 0.
fn cholesky_in_place<const N: usize>(a: &mut [[f64; N]; N], n: usize) -> bool {
    let n = n.min(N);
    for j in 0..n {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let l = sqrt(d);
        a[j][j] = l;
        for i in (j + 1)..n {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / l;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use std::vec::Vec;

    /// xorshift64* pseudo-random numbers (no rand crate).
    struct Rng(u64);

    impl Rng {
        fn new(seed: u64) -> Self {
            Self(seed.max(1))
        }
        fn next_u64(&mut self) -> u64 {
            let mut x = self.0;
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            self.0 = x;
            x.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in [lo, hi).
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            let u = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
            lo + (hi - lo) * u
        }
        fn point<const D: usize>(&mut self, lo: f64, hi: f64) -> [f32; D] {
            let mut x = [0.0f32; D];
            for v in x.iter_mut() {
                *v = self.uniform(lo, hi) as f32;
            }
            x
        }
    }

    fn cfg<const D: usize>(ls: f64, sf2: f64, s02: f64, tol: f64) -> SogpConfig<D> {
        SogpConfig {
            length_scale: ls,
            signal_var: sf2,
            noise_var: s02,
            novelty_tol: tol,
            outlier_sigmas: f64::INFINITY,
            offset: [0.0; D],
            scale: [1.0; D],
        }
    }

    fn f5(x: &[f32; 5]) -> f64 {
        let x: [f64; 5] = x.map(f64::from);
        libm::sin(x[0]) + 0.5 * libm::cos(x[1] * x[2]) + 0.3 * x[3] - 0.2 * x[4] * x[4]
    }

    /// Solve `A z = b` (dense, partial pivoting) for the exact-GP reference.
    fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for col in 0..n {
            let p = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs())).unwrap_or(col);
            a.swap(col, p);
            b.swap(col, p);
            for row in (col + 1)..n {
                let f = a[row][col] / a[col][col];
                for k in col..n {
                    a[row][k] -= f * a[col][k];
                }
                b[row] -= f * b[col];
            }
        }
        let mut z = std::vec![0.0; n];
        for row in (0..n).rev() {
            let mut s = b[row];
            for k in (row + 1)..n {
                s -= a[row][k] * z[k];
            }
            z[row] = s / a[row][row];
        }
        z
    }

    /// Exact full-GP posterior (mean, latent var) at `xs` from data `(x_i, y_i)`, 1-D kernel.
    fn exact_gp(c: &SogpConfig<1>, xd: &[f64], yd: &[f64], xs: f64) -> (f64, f64) {
        let kern = |a: f64, b: f64| {
            let t = (a - b) / f64::from(c.scale[0]);
            c.signal_var * (-t * t / (2.0 * c.length_scale * c.length_scale)).exp()
        };
        let n = xd.len();
        let mut a = std::vec![std::vec![0.0; n]; n];
        for i in 0..n {
            for j in 0..n {
                a[i][j] = kern(xd[i], xd[j]) + if i == j { c.noise_var } else { 0.0 };
            }
        }
        let k: Vec<f64> = xd.iter().map(|&xi| kern(xi, xs)).collect();
        let w = solve(a.clone(), yd.to_vec());
        let v = solve(a, k.clone());
        let mean = k.iter().zip(&w).map(|(a, b)| a * b).sum();
        let var = c.signal_var - k.iter().zip(&v).map(|(a, b)| a * b).sum::<f64>();
        (mean, var)
    }

    fn state_bits<const N: usize, const D: usize>(g: &Sogp<N, D>) -> Vec<u64> {
        let mut v = Vec::new();
        v.extend(g.alpha.iter().map(|a| a.to_bits()));
        v.extend(g.c.iter().flatten().map(|a| a.to_bits()));
        v.extend(g.q.iter().flatten().map(|a| a.to_bits()));
        v.extend(g.bv.iter().flatten().map(|a| a.to_bits()));
        v.push(g.n as u64);
        v.push(u64::from(g.updates));
        v.push(u64::from(g.resets));
        v
    }

    #[test]
    fn learns_smooth_5d_function_within_budget() {
        const N: usize = 50;
        let mut c = cfg::<5>(1.0, 1.0, 1e-3, 1e-3);
        c.scale = [1.5; 5];
        let mut gp = Sogp::<N, 5>::new(c).expect("valid config");
        let mut rng = Rng::new(0x5eed_0001);
        for _ in 0..5000 {
            let x = rng.point::<5>(-1.5, 1.5);
            let y = f5(&x) + rng.uniform(-0.05, 0.05);
            assert!(gp.update(&x, y as f32).is_ok());
        }
        assert_eq!(gp.len(), N);
        let mut test = Rng::new(0xfeed_0002);
        let (mut se, mut sf, mut sm) = (0.0, 0.0, 0.0);
        let m = 2000;
        let mut mean_f = 0.0;
        let mut ys = Vec::new();
        for _ in 0..m {
            let x = test.point::<5>(-1.5, 1.5);
            let f = f5(&x);
            let p = gp.predict(&x).expect("finite");
            se += (p.mean - f) * (p.mean - f);
            sf += f * f;
            mean_f += f;
            ys.push(f);
        }
        mean_f /= m as f64;
        for f in &ys {
            sm += (f - mean_f) * (f - mean_f);
        }
        let rms = (se / m as f64).sqrt();
        let f_rms = (sf / m as f64).sqrt();
        let f_std = (sm / m as f64).sqrt();
        std::println!("5-D: held-out RMS error {rms:.4}, RMS(f) {f_rms:.4}, std(f) {f_std:.4}");
        assert!(
            rms < 0.15 && rms < 0.2 * f_rms,
            "held-out RMS error {rms} (limit 0.15) vs RMS of f {f_rms} (std {f_std})"
        );
    }

    #[test]
    fn never_holds_more_than_budget_and_fills_it() {
        const N: usize = 20;
        let mut gp = Sogp::<N, 2>::new(cfg(0.3, 1.0, 1e-2, 1e-2)).expect("valid config");
        let mut rng = Rng::new(11);
        let mut deletions = 0;
        let mut max_len = 0;
        for _ in 0..5000 {
            let x = rng.point::<2>(-3.0, 3.0);
            let y = libm::sin(f64::from(x[0])) * libm::cos(f64::from(x[1]));
            if let Ok(Update::AddedAndDeleted { deleted }) = gp.update(&x, y as f32) {
                assert!(deleted <= N, "deleted slot {deleted} outside 0..=N");
                deletions += 1;
            }
            assert!(gp.len() <= Sogp::<N, 2>::BUDGET, "len {} > budget {N}", gp.len());
            max_len = max_len.max(gp.len());
        }
        assert_eq!(max_len, N, "the set never filled");
        assert!(deletions > 100, "only {deletions} deletions");
        assert_eq!(gp.resets(), 0);
    }

    #[test]
    fn drifting_stream_of_1e5_updates_stays_healthy() {
        const N: usize = 50;
        // σ0²/σ_f² = 0.0025: the ratio at which the sheet's f32 recursion diverged (§3.3 item 1).
        let mut gp = Sogp::<N, 3>::new(cfg(0.5, 1.0, 2.5e-3, 1e-2)).expect("valid config");
        let mut rng = Rng::new(7);
        let mut x = [0.0f64; 3];
        let (mut added, mut projected, mut del_old, mut del_new) = (0u32, 0u32, 0u32, 0u32);
        let mut worst_inverse: f64 = 0.0;
        let mut min_post_var = f64::INFINITY;
        for t in 0..100_000u32 {
            // Mean-reverting random walk (stationary std ≈ 0.4) and a target drifting in time.
            for v in x.iter_mut() {
                *v = 0.999 * *v + rng.uniform(-0.03, 0.03);
            }
            let f = libm::sin(2.0 * x[0] + 0.0005 * f64::from(t)) + 0.5 * libm::cos(1.5 * x[1]) + 0.3 * x[2];
            let y = f + rng.uniform(-0.05, 0.05);
            match gp.update(&x.map(|v| v as f32), y as f32) {
                Ok(Update::Added) => added += 1,
                Ok(Update::Projected) => projected += 1,
                Ok(Update::AddedAndDeleted { deleted }) if deleted == N => del_new += 1,
                Ok(Update::AddedAndDeleted { .. }) => del_old += 1,
                Err(e) => panic!("update {t} refused: {e:?}"),
            }
            assert!(gp.len() <= N);
            if t % 1000 == 999 {
                let h = gp.health();
                assert!(h.finite, "t {t}: non-finite state");
                assert!(h.q_spd, "t {t}: Q not SPD");
                assert!(h.post_cov_psd, "t {t}: K + K C K not PSD: {h:?}");
                assert!(h.c_asym == 0.0 && h.q_asym == 0.0, "t {t}: asymmetry {h:?}");
                assert!(h.inverse_err < 1e-6, "t {t}: |Q K - I| = {}", h.inverse_err);
                worst_inverse = worst_inverse.max(h.inverse_err);
                min_post_var = min_post_var.min(h.min_post_var);
            }
        }
        std::println!(
            "drift: added {added}, projected {projected}, deleted old {del_old}, dropped new \
             {del_new}; worst |QK-I| {worst_inverse:.3e}; min posterior var at BVs \
             {min_post_var:.3e}; resets {}",
            gp.resets()
        );
        assert_eq!(gp.resets(), 0, "numerical reset");
        assert_eq!(gp.rejects(), 0);
        assert_eq!(gp.updates(), 100_000);
        assert!(del_old > 500 && del_old + del_new > 5000, "too few deletions: {del_old}, {del_new}");
        assert!(min_post_var >= 0.0);
    }

    #[test]
    fn non_finite_input_or_target_is_refused_without_state_change() {
        let mut gp = Sogp::<16, 2>::new(cfg(0.5, 1.0, 1e-2, 1e-2)).expect("valid config");
        let mut rng = Rng::new(3);
        for _ in 0..300 {
            let x = rng.point::<2>(-2.0, 2.0);
            gp.update(&x, x[0] * x[1]).expect("finite data accepted");
        }
        let probes = [[0.0f32, 0.0], [0.5, -1.0], [1.7, 1.2], [-3.0, 0.4]];
        let before: Vec<(u64, u64)> = probes
            .iter()
            .map(|p| {
                let q = gp.predict(p).expect("finite");
                (q.mean.to_bits(), q.var.to_bits())
            })
            .collect();
        let bits = state_bits(&gp);
        let (len, updates, rejects) = (gp.len(), gp.updates(), gp.rejects());

        let bad_x = [[f32::NAN, 0.0], [0.0, f32::INFINITY], [f32::NEG_INFINITY, 1.0]];
        for x in &bad_x {
            assert_eq!(gp.update(x, 0.5), Err(Reject::NonFiniteInput));
            assert_eq!(gp.predict(x), Err(Reject::NonFiniteInput));
        }
        for y in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(gp.update(&[0.1, 0.2], y), Err(Reject::NonFiniteTarget));
        }

        assert_eq!(state_bits(&gp), bits, "state changed");
        assert_eq!((gp.len(), gp.updates()), (len, updates));
        assert_eq!(gp.rejects(), rejects + 6, "refusals are counted");
        let after: Vec<(u64, u64)> = probes
            .iter()
            .map(|p| {
                let q = gp.predict(p).expect("finite");
                (q.mean.to_bits(), q.var.to_bits())
            })
            .collect();
        assert_eq!(before, after);
    }

    fn trained_2d() -> &'static Sogp<30, 2> {
        static GP: std::sync::OnceLock<Sogp<30, 2>> = std::sync::OnceLock::new();
        GP.get_or_init(|| {
            let mut gp = Sogp::<30, 2>::new(cfg(0.4, 2.0, 1e-3, 1e-3)).expect("valid config");
            let mut rng = Rng::new(5);
            for _ in 0..3000 {
                let x = rng.point::<2>(-2.0, 2.0);
                let y = 1.2 * libm::sin(2.0 * f64::from(x[0])) + 0.5 * f64::from(x[1]);
                gp.update(&x, y as f32).expect("accepted");
            }
            gp
        })
    }

    #[test]
    fn variance_stays_within_zero_and_prior_before_and_after_training() {
        let empty = Sogp::<30, 2>::new(cfg(0.4, 2.0, 1e-3, 1e-3)).expect("valid config");
        let gp = trained_2d();
        assert_eq!(gp.len(), 30);
        let mut rng = Rng::new(99);
        for _ in 0..20_000 {
            let x = rng.point::<2>(-4.0, 4.0);
            let p0 = empty.predict(&x).expect("finite");
            assert_eq!((p0.mean, p0.var), (0.0, empty.prior_var()), "empty model is the prior");
            let p = gp.predict(&x).expect("finite");
            assert!(p.var >= 0.0 && p.var <= gp.prior_var(), "var {} at {x:?}", p.var);
        }
    }

    proptest::proptest! {
        #[test]
        fn prop_variance_within_zero_and_prior(x0 in -1e3f32..1e3, x1 in -1e3f32..1e3) {
            let gp = trained_2d();
            let p = gp.predict(&[x0, x1]).expect("finite");
            proptest::prop_assert!(p.mean.is_finite());
            proptest::prop_assert!(p.var >= 0.0 && p.var <= gp.prior_var());
        }
    }

    #[test]
    fn variance_at_a_trained_point_falls_well_below_prior() {
        let mut gp = Sogp::<10, 2>::new(cfg(0.5, 1.0, 1e-2, 1e-2)).expect("valid config");
        let x = [0.3f32, -0.7];
        let far = [5.0f32, 5.0];
        let prior = gp.prior_var();
        for _ in 0..20 {
            gp.update(&x, 0.8).expect("accepted");
        }
        let p = gp.predict(&x).expect("finite");
        // 20 observations with σ0² = 0.01: exact posterior variance ≈ σ0²/20 = 5e-4.
        assert!(p.var < 1e-3 * prior, "var {} vs prior {prior}", p.var);
        assert!((p.mean - 0.8).abs() < 0.01, "mean {}", p.mean);
        let pf = gp.predict(&far).expect("finite");
        assert!(pf.var > 0.999 * prior && pf.mean.abs() < 1e-6, "far away is the prior");
    }

    #[test]
    fn outlier_gate_refuses_large_residual_and_can_be_disabled() {
        let mut c = cfg::<2>(0.5, 1.0, 1e-2, 1e-2);
        c.outlier_sigmas = 5.0;
        let mut gated = Sogp::<16, 2>::new(c).expect("valid config");
        let mut open = Sogp::<16, 2>::new(cfg(0.5, 1.0, 1e-2, 1e-2)).expect("valid config");
        let mut rng = Rng::new(21);
        for _ in 0..200 {
            let x = rng.point::<2>(-1.0, 1.0);
            gated.update(&x, 0.1).expect("inlier");
            open.update(&x, 0.1).expect("inlier");
        }
        let x = [0.2f32, 0.1];
        let p = gated.predict(&x).expect("finite");
        let sd = (c.noise_var + p.var).sqrt();
        let bits = state_bits(&gated);
        let rejects = gated.rejects();
        // 6 predictive standard deviations off: refused, state untouched.
        let y_out = (p.mean + 6.0 * sd) as f32;
        assert_eq!(gated.update(&x, y_out), Err(Reject::Outlier));
        assert_eq!(state_bits(&gated), bits);
        assert_eq!(gated.rejects(), rejects + 1);
        // 4 standard deviations: accepted.
        let y_in = (p.mean + 4.0 * sd) as f32;
        assert!(gated.update(&x, y_in).is_ok());
        // Gate disabled with +∞: the outlier is learned.
        assert!(open.update(&x, y_out).is_ok());
        assert_eq!(open.rejects(), 0);
    }

    #[test]
    fn config_validation_rejects_bad_hyperparameters() {
        let good = cfg::<2>(0.5, 1.0, 1e-2, 1e-2);
        assert_eq!(good.validate(), Ok(()));
        let with = |f: &dyn Fn(&mut SogpConfig<2>)| {
            let mut c = good;
            f(&mut c);
            c.validate()
        };
        use ConfigError as E;
        for v in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-200] {
            assert_eq!(with(&|c| c.length_scale = v), Err(E::LengthScale), "ℓ = {v}");
        }
        for v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(with(&|c| c.signal_var = v), Err(E::SignalVar), "σ_f² = {v}");
            assert_eq!(with(&|c| c.noise_var = v), Err(E::NoiseVar), "σ0² = {v}");
        }
        assert_eq!(
            with(&|c| {
                c.signal_var = f64::MAX;
                c.noise_var = f64::MAX;
            }),
            Err(E::NoiseVar)
        );
        for v in [0.0, 1.0, 2.0, -0.1, f64::NAN, f64::INFINITY] {
            assert_eq!(with(&|c| c.novelty_tol = v), Err(E::NoveltyTol), "ε_tol = {v}");
        }
        for v in [0.0, -1.0, f64::NAN, f64::NEG_INFINITY] {
            assert_eq!(with(&|c| c.outlier_sigmas = v), Err(E::OutlierSigmas), "gate {v}");
        }
        assert_eq!(with(&|c| c.outlier_sigmas = f64::INFINITY), Ok(()));
        assert_eq!(with(&|c| c.offset[1] = f32::NAN), Err(E::Offset { dim: 1 }));
        assert_eq!(with(&|c| c.offset[0] = f32::INFINITY), Err(E::Offset { dim: 0 }));
        for v in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(with(&|c| c.scale[1] = v), Err(E::Scale { dim: 1 }), "scale {v}");
        }
        let mut bad = good;
        bad.scale[0] = 0.0;
        assert_eq!(Sogp::<8, 2>::new(bad).err(), Some(E::Scale { dim: 0 }));
        assert_eq!(Sogp::<0, 2>::new(good).err(), Some(E::ZeroBudget));
    }

    #[test]
    fn mean_only_prediction_equals_the_full_prediction_bit_for_bit() {
        let mut gp = Sogp::<16, 2>::new(SogpConfig {
            length_scale: 0.7,
            signal_var: 1.0,
            noise_var: 1e-2,
            novelty_tol: 1e-2,
            outlier_sigmas: f64::INFINITY,
            offset: [0.0; 2],
            scale: [1.0; 2],
        })
        .unwrap();
        for t in 0..200 {
            let x = [libm::sinf(t as f32 * 0.37) * 2.0, libm::cosf(t as f32 * 0.11) * 2.0];
            let _ = gp.update(&x, libm::sinf(x[0]) * x[1]);
            let probe = [libm::cosf(t as f32), 0.3];
            let full = gp.predict(&probe).unwrap().mean;
            assert_eq!(gp.predict_mean(&probe).unwrap().to_bits(), full.to_bits());
        }
        assert!(gp.predict_mean(&[f32::NAN, 0.0]).is_err());
    }

    #[test]
    fn identical_streams_give_bit_identical_predictions() {
        let c = cfg::<4>(0.6, 1.0, 1e-2, 1e-2);
        let mut a = Sogp::<24, 4>::new(c).expect("valid config");
        let mut b = Sogp::<24, 4>::new(c).expect("valid config");
        let mut rng = Rng::new(1234);
        for _ in 0..4000 {
            let x = rng.point::<4>(-2.0, 2.0);
            let y = libm::sin(f64::from(x[0] + x[1])) * f64::from(x[2]) - f64::from(x[3]);
            assert_eq!(a.update(&x, y as f32), b.update(&x, y as f32));
        }
        assert_eq!(state_bits(&a), state_bits(&b));
        let mut probe = Rng::new(77);
        for _ in 0..200 {
            let x = probe.point::<4>(-3.0, 3.0);
            let (pa, pb) = (a.predict(&x).expect("finite"), b.predict(&x).expect("finite"));
            assert_eq!(pa.mean.to_bits(), pb.mean.to_bits());
            assert_eq!(pa.var.to_bits(), pb.var.to_bits());
        }
    }

    /// 1-D config with a non-trivial offset and scale, so the normalisation is exercised.
    fn cfg_1d(tol: f64) -> SogpConfig<1> {
        SogpConfig {
            length_scale: 0.6,
            signal_var: 1.3,
            noise_var: 0.01,
            novelty_tol: tol,
            outlier_sigmas: f64::INFINITY,
            offset: [0.2],
            scale: [1.5],
        }
    }

    #[test]
    fn few_points_match_exact_full_gp_posterior() {
        let c = cfg_1d(1e-9);
        let mut gp = Sogp::<8, 1>::new(c).expect("valid config");
        let xd = [-2.0f32, -1.1, -0.3, 0.4, 1.2, 2.1];
        let yd = [0.5f32, -0.7, 0.9, 1.4, -0.2, 0.3];
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let mut worst: f64 = 0.0;
        for (&x, &y) in xd.iter().zip(&yd) {
            assert_eq!(gp.update(&[x], y), Ok(Update::Added));
            xs.push(f64::from(x));
            ys.push(f64::from(y));
            for i in 0..=60 {
                let t = -3.0 + 0.1 * f64::from(i);
                let p = gp.predict(&[t as f32]).expect("finite");
                let (m, v) = exact_gp(&c, &xs, &ys, f64::from(t as f32));
                worst = worst.max((p.mean - m).abs()).max((p.var - v).abs());
            }
        }
        std::println!("exact GP: worst |Δmean|, |Δvar| = {worst:.3e}");
        assert!(worst < 1e-9, "SOGP vs exact GP: {worst}");
    }

    #[test]
    fn repeated_input_is_projected_and_matches_exact_gp() {
        let c = cfg_1d(1e-6);
        let mut gp = Sogp::<8, 1>::new(c).expect("valid config");
        let mut xs = std::vec![-1.0, 0.0, 1.0];
        // Targets exactly representable in f32, so the reference sees what the model sees.
        let mut ys = std::vec![0.375, -0.5, 0.8125];
        for (&x, &y) in xs.iter().zip(&ys) {
            assert_eq!(gp.update(&[x as f32], y as f32), Ok(Update::Added));
        }
        for y in [-0.1f32, 0.05] {
            assert_eq!(gp.update(&[0.0], y), Ok(Update::Projected));
            xs.push(0.0);
            ys.push(f64::from(y));
        }
        assert_eq!(gp.len(), 3);
        for i in 0..=40 {
            let t = -2.0 + 0.1 * f64::from(i);
            let p = gp.predict(&[t as f32]).expect("finite");
            let (m, v) = exact_gp(&c, &xs, &ys, f64::from(t as f32));
            assert!((p.mean - m).abs() < 1e-9 && (p.var - v).abs() < 1e-9, "at {t}: {p:?} vs {m}, {v}");
        }
    }

    /// Dense inverse (for references).
    fn inverse(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = a.len();
        let mut inv = std::vec![std::vec![0.0; n]; n];
        for j in 0..n {
            let mut e = std::vec![0.0; n];
            e[j] = 1.0;
            let z = solve(a.to_vec(), e);
            for i in 0..n {
                inv[i][j] = z[i];
            }
        }
        inv
    }

    #[test]
    fn non_novel_input_is_projected_with_eta_scaling() {
        // ε_tol = 0.5: well-separated BVs are added, a point 0.3ℓ from one is projected (γ ≈ 0.09 k*,
        // so η = (σ0² + σ²)/(σ0² + σ² − γ) is far from 1).
        let c = cfg_1d(0.5);
        let mut gp = Sogp::<8, 1>::new(c).expect("valid config");
        let xb = [-1.5f32, -0.1, 1.3];
        let yb = [0.4f32, -0.6, 0.9];
        for (&x, &y) in xb.iter().zip(&yb) {
            assert_eq!(gp.update(&[x], y), Ok(Update::Added));
        }
        let xp = -0.1 + 0.3 * 0.6 * 1.5; // 0.3ℓ from the middle BV, in input units
        let yp = 0.7f32;
        assert_eq!(gp.update(&[xp as f32], yp), Ok(Update::Projected));

        // Reference: exact posterior of f_BV from the three points, then a Kalman update with the
        // observation y = êᵀ f_BV + noise(σ0²) of the projected input.
        let kern = |a: f64, b: f64| {
            let t = (a - b) / 1.5;
            c.signal_var * (-t * t / (2.0 * 0.36)).exp()
        };
        let xbv: Vec<f64> = xb.iter().map(|&v| f64::from(v)).collect();
        let ybv: Vec<f64> = yb.iter().map(|&v| f64::from(v)).collect();
        let n = 3;
        let kb: Vec<Vec<f64>> = (0..n).map(|i| (0..n).map(|j| kern(xbv[i], xbv[j])).collect()).collect();
        let kinv = inverse(&kb);
        let mut mu = std::vec![0.0; n];
        let mut sig = std::vec![std::vec![0.0; n]; n];
        for i in 0..n {
            let (m, v) = exact_gp(&c, &xbv, &ybv, xbv[i]);
            mu[i] = m;
            sig[i][i] = v;
            for j in 0..n {
                if i != j {
                    // Posterior covariance: K - K (K + σ0² I)⁻¹ K.
                    let mut a = kb.clone();
                    for (d, row) in a.iter_mut().enumerate() {
                        row[d] += c.noise_var;
                    }
                    let z = solve(a, kb[j].clone());
                    sig[i][j] = kb[i][j] - (0..n).map(|l| kb[i][l] * z[l]).sum::<f64>();
                }
            }
        }
        let xpf = f64::from(xp as f32);
        let kx: Vec<f64> = xbv.iter().map(|&b| kern(b, xpf)).collect();
        let e: Vec<f64> = (0..n).map(|i| (0..n).map(|j| kinv[i][j] * kx[j]).sum()).collect();
        let se: Vec<f64> = (0..n).map(|i| (0..n).map(|j| sig[i][j] * e[j]).sum()).collect();
        let s = c.noise_var + (0..n).map(|i| e[i] * se[i]).sum::<f64>();
        let innov = f64::from(yp) - (0..n).map(|i| e[i] * mu[i]).sum::<f64>();
        let mu2: Vec<f64> = (0..n).map(|i| mu[i] + se[i] * innov / s).collect();
        let sig2: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| sig[i][j] - se[i] * se[j] / s).collect()).collect();
        for i in 0..=40 {
            let t = f64::from((-2.5 + 0.125 * f64::from(i)) as f32);
            let kt: Vec<f64> = xbv.iter().map(|&b| kern(b, t)).collect();
            let w: Vec<f64> = (0..n).map(|a| (0..n).map(|b| kinv[a][b] * kt[b]).sum()).collect();
            let m_ref: f64 = (0..n).map(|a| w[a] * mu2[a]).sum();
            let v_ref = c.signal_var - (0..n).map(|a| w[a] * kt[a]).sum::<f64>()
                + (0..n).map(|a| (0..n).map(|b| w[a] * sig2[a][b] * w[b]).sum::<f64>()).sum::<f64>();
            let p = gp.predict(&[t as f32]).expect("finite");
            assert!(
                (p.mean - m_ref).abs() < 1e-9 && (p.var - v_ref).abs() < 1e-9,
                "at {t}: {p:?} vs {m_ref}, {v_ref}"
            );
        }
    }

    #[test]
    fn deletion_replaces_the_removed_vector_by_its_projection() {
        // Budget 6 against a budget-7 twin that keeps every vector: after the 7th novel input the
        // small model must equal the twin with BV j replaced by its projection on the others, (3.8).
        let c = cfg_1d(1e-6);
        let mut small = Sogp::<6, 1>::new(c).expect("valid config");
        let mut twin = Sogp::<7, 1>::new(c).expect("valid config");
        let xd = [-2.4f32, -1.5, -0.6, 0.3, 1.2, 2.1, 0.75];
        let yd = [0.9f32, -0.8, 0.02, 1.1, -1.0, 0.7, 0.6];
        for (&x, &y) in xd.iter().zip(&yd) {
            assert_eq!(twin.update(&[x], y), Ok(Update::Added));
        }
        for (&x, &y) in xd.iter().zip(&yd).take(6) {
            assert_eq!(small.update(&[x], y), Ok(Update::Added));
        }
        // The twin's lowest score |α_i|/Q_ii (3.7a) picks the deleted vector.
        let score = |i: usize| twin.alpha[i].abs() / twin.q[i][i];
        let j = (0..7).min_by(|&a, &b| score(a).total_cmp(&score(b))).unwrap_or(0);
        assert!(j < 6, "test data should delete an old vector, got {j}");
        assert_eq!(small.update(&[xd[6]], yd[6]), Ok(Update::AddedAndDeleted { deleted: j }));
        let h = small.health();
        assert!(h.q_spd && h.post_cov_psd && h.inverse_err < 1e-9, "{h:?}");

        // Projection coefficients p = K_R⁻¹ k_{R,j} of BV j on the remaining set R.
        let xt: Vec<f64> = (0..7).map(|i| twin.bv[i][0]).collect();
        let rest: Vec<usize> = (0..7).filter(|&i| i != j).collect();
        let kern = |a: f64, b: f64| c.signal_var * (-(a - b) * (a - b) / (2.0 * 0.36)).exp();
        let kr: Vec<Vec<f64>> =
            rest.iter().map(|&a| rest.iter().map(|&b| kern(xt[a], xt[b])).collect()).collect();
        let krj: Vec<f64> = rest.iter().map(|&a| kern(xt[a], xt[j])).collect();
        let p = solve(kr, krj);
        for i in 0..=40 {
            let t = -3.0 + 0.15 * f64::from(i);
            let tt = (f64::from(t as f32) - f64::from(c.offset[0])) / f64::from(c.scale[0]);
            let mut kt: Vec<f64> = xt.iter().map(|&b| kern(b, tt)).collect();
            kt[j] = rest.iter().zip(&p).map(|(&a, pa)| pa * kt[a]).sum();
            let m_ref: f64 = (0..7).map(|a| twin.alpha[a] * kt[a]).sum();
            let v_ref = c.signal_var
                + (0..7).map(|a| (0..7).map(|b| kt[a] * twin.c[a][b] * kt[b]).sum::<f64>()).sum::<f64>();
            let q = small.predict(&[t as f32]).expect("finite");
            assert!(
                (q.mean - m_ref).abs() < 1e-9 && (q.var - v_ref).abs() < 1e-9,
                "at {t}: {q:?} vs {m_ref}, {v_ref}"
            );
        }
    }

    #[test]
    fn uninformative_novel_input_on_a_full_set_is_dropped() {
        let c = cfg_1d(1e-6);
        let mut gp = Sogp::<4, 1>::new(c).expect("valid config");
        for (&x, &y) in [-2.0f32, -0.7, 0.6, 1.9].iter().zip(&[1.0f32, -1.0, 1.0, -1.0]) {
            assert_eq!(gp.update(&[x], y), Ok(Update::Added));
        }
        let x = [3.5f32];
        let y = gp.predict(&x).expect("finite").mean as f32; // zero residual: score ≈ 0
        let bv = gp.bv;
        let q = gp.q;
        assert_eq!(gp.update(&x, y), Ok(Update::AddedAndDeleted { deleted: 4 }));
        assert_eq!(gp.len(), 4);
        assert_eq!(gp.bv.map(|r| r.map(f64::to_bits)), bv.map(|r| r.map(f64::to_bits)));
        assert_eq!(gp.q.map(|r| r.map(f64::to_bits)), q.map(|r| r.map(f64::to_bits)));
        let h = gp.health();
        assert!(h.q_spd && h.post_cov_psd && h.inverse_err < 1e-9, "{h:?}");
    }

    #[test]
    fn corrupted_state_is_reset_with_numerical_reject() {
        let mut gp = Sogp::<8, 1>::new(cfg_1d(1e-3)).expect("valid config");
        for x in [-1.0f32, 0.0, 1.0] {
            gp.update(&[x], x).expect("accepted");
        }
        gp.c[1][1] = f64::NAN;
        assert_eq!(gp.update(&[0.5], 0.2), Err(Reject::Numerical));
        assert!(gp.is_empty());
        assert_eq!((gp.resets(), gp.rejects()), (1, 1));
        let p = gp.predict(&[0.5]).expect("finite");
        assert_eq!((p.mean, p.var), (0.0, gp.prior_var()));
        assert_eq!(gp.update(&[0.5], 0.2), Ok(Update::Added), "learns again after the reset");
    }

    #[test]
    fn reset_empties_the_model_and_keeps_config() {
        let mut gp = Sogp::<8, 1>::new(cfg_1d(1e-3)).expect("valid config");
        for x in [-1.0f32, 0.0, 1.0] {
            gp.update(&[x], x).expect("accepted");
        }
        let c = *gp.config();
        gp.reset();
        assert!(gp.is_empty());
        assert_eq!(gp.len(), 0);
        assert_eq!(*gp.config(), c);
        assert_eq!(gp.updates(), 3, "counters survive a manual reset");
        assert_eq!(gp.resets(), 0, "a manual reset is not counted");
        let p = gp.predict(&[0.0]).expect("finite");
        assert_eq!((p.mean, p.var), (0.0, gp.prior_var()));
        assert_eq!(gp.health().n, 0);
    }
}
