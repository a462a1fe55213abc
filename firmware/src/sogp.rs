//! Fixed-budget sparse online Gaussian process (SOGP) regression with a single output, in a
//! square-root (Cholesky) form that runs in f32.
//!
//! Csató & Opper, "Sparse on-line Gaussian processes", Neural Computation 14(3), 2002. This
//! module implements the equation sheet's (3.1)–(3.8), which replace the paper's eq. 49–51:
//! the posterior mean `μ(x) = k_xᵀ α` (eq. 49), the posterior covariance
//! `K0(x, x') + k_xᵀ C k_x'` (eq. 50, with `k_xᵀ` for the printed `k_x^t` and the sum over the
//! basis-vector set BV only), and the squared-exponential kernel (eq. 51) with the signal
//! variance σ_f² that eq. 51 leaves out. The algorithm is the sheet's: novelty test (3.3), full
//! update (3.5), projection with Csató's η scaling (3.6), deletion of the lowest score
//! `ε_i = |α_i| / Q_ii` (3.7a) by (3.8). Only the representation of its state differs.
//!
//! * In: `x` in the caller's units, normalised per dimension as `x̃ = (x − offset) / scale`
//!   with fixed scales (sheet (3.1): running statistics would silently move the stored BVs);
//!   `y` in the caller's units, for which σ_f² and σ0² are given.
//! * Out: [`Prediction`] with the posterior mean and the variance of the latent `f(x)` (no σ0²).
//!
//! # Representation: factors, not inverses
//!
//! The sheet's recursion keeps `Q = K_BV⁻¹` and `C` explicitly; in f32 it diverged within about
//! 100 updates (sheet §3.3 item 1: the bordering of Q amplifies rounding by `1/γ`, and `C` loses
//! its definiteness to cancellation). As Csató's thesis recommends (§3.3 there: keep a Cholesky
//! factor of the Gram matrix instead of its inverse), this module keeps
//!
//! * `L`, the lower Cholesky factor of `K_BV + δ I` (`δ`: jitter, below);
//! * `M`, a lower-triangular square root of the posterior covariance of the latent values at the
//!   BVs, `Σ = M Mᵀ` (`Σ = K + K C K`, so `C = Q Σ Q − Q`), and their posterior mean `μ = K α`;
//! * `α = Q μ` (recomputed by two triangular solves after every update, so it never drifts from
//!   `L` and `μ`: the flight path needs only `μ(x) = k_xᵀα`, O(N·D)), and `diag(Q)` for the
//!   deletion score.
//!
//! Every step is a triangular solve or an orthogonal (Givens) rotation:
//!
//! * (3.3): `w = L⁻¹ k`, `γ = k* − |w|²`, `ê = L⁻ᵀ w = Q k`, `u = Mᵀ ê`, and the
//!   cancellation-free variance `σ² = γ + |u|²` (= `k* + kᵀ C k`; it cannot go negative).
//! * (3.5)/(3.6) are one Kalman measurement update of `(μ, Σ)`: the projection (3.6) observes
//!   `y = êᵀ f_BV + noise(σ0²)`, which is exactly Csató's η-scaled update; a novel input first
//!   borders `L` with `[wᵀ, √(γ+δ)]` and `M` with `[uᵀ, √(γ+δ)]` (the prior of `f(x)` given
//!   `f_BV`), then observes `y = f(x) + noise(σ0²)`. The update of `M` is the array
//!   (square-root covariance filter) form: `[σ0, (Mᵀh)ᵀ; 0, M]` is brought to lower-triangular
//!   form by N Givens rotations, O(N²), so `Σ` stays symmetric positive semidefinite by
//!   construction, with no symmetrisation step and no rollback copy.
//! * (3.8) is, in `(μ, Σ)`, the marginal over the remaining BVs: μ and the rows of `M` and `L` of
//!   the deleted vector are dropped, and both factors are re-triangularised by Givens rotations,
//!   O(N²), as mgcv's `choldrop`. `α` and `diag Q` follow from (3.8) directly.
//!
//! When the set is full, a novel input is first added as an (N+1)-th vector held in a separate
//! row (never more than one), and the lowest-score vector of that N+1 set is deleted, which may be
//! the new one: the sheet's virtual N+1 set. The deletion can run in the same call
//! ([`Sogp::update`]) or be left pending for the next one ([`Sogp::update_deferred`],
//! [`Sogp::complete_pending`]), so that a 100 Hz loop never pays for both in one period; the
//! results are bit-identical either way.
//!
//! # Safeguards, and why
//!
//! * Jitter `δ = JITTER_REL · k*` on the diagonal of the Gram matrix (KRLS-T, Van Vaerenbergh
//!   et al. 2012), with the reduced (projection) update whenever the novelty is below
//!   `ε_tol k*`: no diagonal of `L` is below `√(ε_tol k* + δ)` when written, and a deletion only
//!   increases the remaining ones, so `L` stays the factor of a positive definite matrix. For
//!   f32, δ = 1e-7 k*, the size of the rounding of one kernel value (6e-8 k*). It is kept that
//!   small on purpose: δ changes the model, and on the drifting stream of the tests a jitter of
//!   1e-5 k* moved the predictions by 18 % of σ_f from the f64 oracle (through the
//!   ill-conditioned directions of `K_BV` that ε_tol still allows), against 0.3 % at 1e-7.
//!   Definiteness comes from the factored form and the novelty floor, not from the jitter.
//! * The novelty `γ` is clamped to `[0, k*]` and `σ²` to `[γ, k*]` (variance floors, as the f32
//!   EKFs of PX4 and ArduPilot floor their variances), so `η ≥ 1` is finite; `diag Q` is floored
//!   at `1/(k* + δ)`, a true lower bound of `(K + δI)⁻¹_ii`.
//! * Non-finite `x` or `y` is refused before any state is touched; so is an outlier
//!   `|y − m| > outlier_sigmas · sqrt(σ0² + σ²)` (sheet §3.3 item 5).
//! * After an update, the rotation norms, the gain and `μ`, `α`, `diag Q` are checked finite (a
//!   rotation cannot make a finite factor non-finite); a failure resets the model (empty BV set)
//!   and returns [`Reject::Numerical`]. In the 10⁶-update drifting stream of the tests
//!   (σ0²/σ_f² = 0.0025, ε_tol = 0.01, N = 50, the case where the sheet's f32 recursion diverged)
//!   this never happens: no reset, `|L Lᵀ − K − δI| ≤ 1.6e-6 k*`, diag Q within 3e-4 of
//!   `(L Lᵀ)⁻¹`, α within 1e-6 of `Q μ`, every diagonal of `L` ≥ 0.1 (positive definite), every
//!   posterior variance at the BVs in `[4.6e-7, 0.0021] k*`.
//! * The kernel uses [`Scalar::exp_neg`]: for f32 the polynomial [`crate::math::exp`] (relative
//!   error ≤ 1.5e-7), not libm's `expf`, and square roots use [`crate::math::rsqrt`].
//!
//! # Scalar type, budget and memory
//!
//! `Sogp<N, D, S>`: `N` basis vectors of dimension `D`, scalar `S` = `f32` (the default: what
//! the flight core runs on every target, host included, so the SITL flies what the board flies)
//! or `f64` (the oracle of the tests, or an M7 with a double-precision FPU). Both factors share
//! one `N × N` array (`M` in the lower triangle with its diagonal, `L` reversed in the upper
//! one), so the state is `S·(N² + N·(D + 6) + D + 4)` bytes: N = 50, D = 5, f32 gives
//! about 12.3 KB (the f64 explicit-inverse form needed 42.8 KB). An update costs about
//! 2.5 N² multiply-adds and N²/2 rotations; one that completes a deletion at slot j adds
//! `N²/2 + (N−j)²/2` multiply-adds and `(N−j)²` rotation elements. The mean alone
//! ([`Sogp::predict_mean`]) is O(N·D); the variance needs `w`, `ê` and `u`, O(N²).
#![allow(clippy::needless_range_loop)] // Matrix code: explicit indices read like the equations.

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

mod rows;

/// The scalar of a [`Sogp`]: `f32` (flight) or `f64` (oracle).
pub trait Scalar:
    Copy
    + Default
    + PartialOrd
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + 'static
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Jitter δ on the Gram diagonal, relative to `k*` (see the module doc).
    const JITTER_REL: Self;
    /// Smallest squared norm a rotation is computed from; below it the rotation is the identity.
    const TINY: Self;
    /// From a configuration value.
    fn from_f64(v: f64) -> Self;
    /// From an input or target value.
    fn from_f32(v: f32) -> Self;
    /// To f64 (reports, tests).
    fn to_f64(self) -> f64;
    /// To f32 (the flight core's outputs).
    fn to_f32(self) -> f32;
    /// `1/√x` for `x ≥ TINY`.
    fn rsqrt(self) -> Self;
    /// `e^{−x}` for `x ≥ 0` (+∞ gives 0).
    fn exp_neg(self) -> Self;
    /// `|x|`.
    fn abs(self) -> Self;
    /// Neither NaN nor infinite.
    fn is_finite(self) -> bool;
    /// The bit pattern (determinism tests).
    fn bits(self) -> u64;
    /// The O(N²) row loops (the module `sogp::rows`, which documents them; the factor array `tri` flattened):
    /// methods of each scalar's impl, so that their f32 instances are compiled in this crate,
    /// not in the image that instantiates `Sogp<N, ..>`.
    fn forward_rows(tri: &[Self], ld: &[Self], b: &[Self], from: usize, n: usize, w: &mut [Self]);
    /// See [`Scalar::forward_rows`].
    fn backward_rows(tri: &[Self], ld: &[Self], n: usize, x: &mut [Self]);
    /// See [`Scalar::forward_rows`].
    fn mt_mul_rows(tri: &[Self], n: usize, h: &[Self], v: &mut [Self]);
    /// See [`Scalar::forward_rows`].
    fn rotate_m_rows(tri: &mut [Self], n: usize, c: &[Self], s: &[Self], mu: &mut [Self], scale: Self);
    /// See [`Scalar::forward_rows`].
    fn rotate_row(r: &mut [Self], d: Self, j: usize, i: usize, c: &mut [Self], s: &mut [Self]) -> Self;
    /// `√x` for `x ≥ 0` (0 below `TINY`).
    fn sqrt(self) -> Self {
        if self >= Self::TINY { self * self.rsqrt() } else { Self::ZERO }
    }
}

/// The [`Scalar`] row-loop methods of one scalar type: calls of `sogp::rows`, instantiated here.
macro_rules! row_loops {
    () => {
        fn forward_rows(tri: &[Self], ld: &[Self], b: &[Self], from: usize, n: usize, w: &mut [Self]) {
            rows::forward(tri, ld, b, from, n, w)
        }
        fn backward_rows(tri: &[Self], ld: &[Self], n: usize, x: &mut [Self]) {
            rows::backward(tri, ld, n, x)
        }
        fn mt_mul_rows(tri: &[Self], n: usize, h: &[Self], v: &mut [Self]) {
            rows::mt_mul(tri, n, h, v)
        }
        fn rotate_m_rows(tri: &mut [Self], n: usize, c: &[Self], s: &[Self], mu: &mut [Self], scale: Self) {
            rows::rotate_m(tri, n, c, s, mu, scale)
        }
        fn rotate_row(r: &mut [Self], d: Self, j: usize, i: usize, c: &mut [Self], s: &mut [Self]) -> Self {
            rows::rotate_row(r, d, j, i, c, s)
        }
    };
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const JITTER_REL: Self = 1e-7;
    const TINY: Self = 1e-30;
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn from_f32(v: f32) -> Self {
        v
    }
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn to_f32(self) -> f32 {
        self
    }
    fn rsqrt(self) -> Self {
        crate::math::rsqrt(self)
    }
    // The kernel's exp, once per basis vector: inlined whatever the image's inline threshold.
    #[inline(always)]
    fn exp_neg(self) -> Self {
        crate::math::exp(-self)
    }
    fn abs(self) -> Self {
        f32::abs(self)
    }
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
    fn bits(self) -> u64 {
        u64::from(self.to_bits())
    }
    row_loops!();
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const JITTER_REL: Self = 1e-12;
    const TINY: Self = 1e-200;
    fn from_f64(v: f64) -> Self {
        v
    }
    fn from_f32(v: f32) -> Self {
        f64::from(v)
    }
    fn to_f64(self) -> f64 {
        self
    }
    fn to_f32(self) -> f32 {
        self as f32
    }
    fn rsqrt(self) -> Self {
        1.0 / libm::sqrt(self)
    }
    fn exp_neg(self) -> Self {
        libm::exp(-self)
    }
    fn abs(self) -> Self {
        f64::abs(self)
    }
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    fn bits(self) -> u64 {
        self.to_bits()
    }
    row_loops!();
}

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

/// `v` finite and positive.
// Not inlined: four hyperparameters, each an f64 comparison in software on the M4 (issue 10).
#[inline(never)]
fn positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

impl<const D: usize> SogpConfig<D> {
    /// Check every hyperparameter; `Ok` means [`Sogp::new`] accepts the config (for `N ≥ 1`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let pos = positive;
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
pub struct Prediction<S = f32> {
    /// Posterior mean `μ(x) = k_xᵀ α`, in output units.
    pub mean: S,
    /// Posterior variance of `f(x)` (without σ0²), in `[0, σ_f²]`, output units squared.
    pub var: S,
}

/// What an accepted update did to the basis-vector set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Update {
    /// Novel input (3.5): added as a new basis vector (the last slot).
    Added,
    /// Not novel (3.6): projected on the current BV set; BV and `L` unchanged.
    Projected,
    /// Set full and input novel: added to the N + 1 set, then the lowest-score vector (3.7a) was
    /// deleted by (3.8). `deleted < N`: that slot was removed, the vectors after it moved down one
    /// slot and the new one is last. `deleted == N`: the new vector itself scored lowest and was
    /// dropped (the BV set is unchanged; the result is the projection (3.6) with `η = 1`).
    AddedAndDeleted {
        /// Slot of the removed vector, or `N` for the incoming one.
        deleted: usize,
    },
    /// From [`Sogp::update_deferred`] only: the input was added as the (N+1)-th vector and the
    /// deletion waits for [`Sogp::complete_pending`] (or the next update, which completes it
    /// first). Predictions meanwhile use all N + 1 vectors.
    DeletionPending,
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
    /// From an update: a scalar or the updated state failed its check; the model was reset
    /// (empty BV set). From [`Sogp::predict`]: the result was not finite (cannot happen while the
    /// state invariants hold); nothing was changed.
    Numerical,
}

/// Diagnostics of the stored state, from [`Sogp::health`] (O(N³); tests and ground checks).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Health {
    /// Active basis vectors (a pending (N+1)-th one is not included in the checks).
    pub n: usize,
    /// Every stored entry is finite.
    pub finite: bool,
    /// Smallest diagonal entry of `L`; > 0 means `K_BV + δI = L Lᵀ` is positive definite.
    pub min_l_diag: f64,
    /// `max_ij |(L Lᵀ − K_BV − δI)_ij| / k*`: how far the factor is from the Gram matrix.
    pub chol_err: f64,
    /// `max_i |q_i − Q_ii| / Q_ii` of the kept `diag Q` against `Q = (L Lᵀ)⁻¹`.
    pub qdiag_err: f64,
    /// `max_i |α_i − (Q μ)_i| / max_i |(Q μ)_i|`: α against the factor and μ.
    pub alpha_err: f64,
    /// `min_i Σ_ii`: the smallest posterior variance at a BV (`k*` when empty); ≥ 0 by
    /// construction (`Σ = M Mᵀ`).
    pub min_post_var: f64,
    /// `max_i Σ_ii / K_ii`: posterior over prior variance at the BVs (≤ 1 up to rounding).
    pub max_post_ratio: f64,
}

/// Whether the O(N²) kernels run over the whole budget (constant time) rather than the basis
/// vectors in use: on bare-metal targets (`target_os = "none"`, the flight controller), not on a
/// hosted build (the SITL), which gets bit-identical results faster.
pub const PAD_ROWS: bool = cfg!(target_os = "none");

/// The pending (N+1)-th vector of a full set: row N of `L` and of `M` and its coefficients.
#[derive(Clone, Copy, Debug)]
struct Extra<const N: usize, const D: usize, S> {
    bv: [S; D],
    /// `L_Nj`, j < N.
    l: [S; N],
    /// `L_NN`.
    ld: S,
    /// `M_Nj`, j < N.
    m: [S; N],
    /// `M_NN`.
    md: S,
    /// `ê` of the input against the N set: `Q' = [[Q + ê êᵀ/d², −ê/d²], [−êᵀ/d², 1/d²]]`.
    e: [S; N],
    /// `1/d² = 1/(γ + δ)`.
    inv_d2: S,
    mu: S,
    alpha: S,
}

impl<const N: usize, const D: usize, S: Scalar> Extra<N, D, S> {
    const ZERO: Self = Self {
        bv: [S::ZERO; D],
        l: [S::ZERO; N],
        ld: S::ZERO,
        m: [S::ZERO; N],
        md: S::ZERO,
        e: [S::ZERO; N],
        inv_d2: S::ZERO,
        mu: S::ZERO,
        alpha: S::ZERO,
    };
}

/// Kernel vector and the vectors of (3.3) at one input; `_x` is the pending extra vector's entry.
struct Work<const N: usize, S> {
    k: [S; N],
    k_x: S,
    w: [S; N],
    w_x: S,
    e: [S; N],
    e_x: S,
    u: [S; N],
    u_x: S,
}

impl<const N: usize, S: Scalar> Work<N, S> {
    fn new() -> Self {
        let z = [S::ZERO; N];
        Self { k: z, k_x: S::ZERO, w: z, w_x: S::ZERO, e: z, e_x: S::ZERO, u: z, u_x: S::ZERO }
    }
}

/// The moments of (3.3).
#[derive(Clone, Copy)]
struct Moments<S> {
    /// `m = kᵀα`.
    mean: S,
    /// `γ = clamp(k* − |w|², 0, k*)`.
    gamma: S,
    /// `σ² = γ + |u|²`, clamped to `[γ, k*]`.
    var: S,
}

/// Test hook: the decisions of another model's update, imposed on this one.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Policy {
    /// The model's own novelty test and scores.
    Own,
    /// Novel or not, and the slot to delete when full.
    #[cfg_attr(not(test), allow(dead_code))]
    Forced { novel: bool, deleted: usize },
}

/// Fixed-budget sparse online GP: at most `N` basis vectors of input dimension `D`, one output,
/// scalar `S` (f32 by default; see the module doc for the representation and the memory).
#[derive(Clone, Debug)]
pub struct Sogp<const N: usize, const D: usize, S: Scalar = f32> {
    cfg: SogpConfig<D>,
    /// `k* = σ_f²`.
    kstar: S,
    /// σ0².
    noise: S,
    /// `1 / (2ℓ²)`.
    inv_two_l2: S,
    /// `ε_tol k*`.
    novel_min: S,
    /// δ.
    jitter: S,
    /// `1/(k* + δ)`, the floor of `diag Q`.
    qdiag_floor: S,
    outlier_sigmas: S,
    offset: [S; D],
    scale: [S; D],
    /// Basis vectors, normalised inputs `x̃`.
    bv: [[S; D]; N],
    /// Posterior mean of the latent values at the BVs, `μ = K α`.
    mu: [S; N],
    /// Mean coefficients α of (3.2), `α = Q μ`.
    alpha: [S; N],
    /// `diag Q`, `Q = (K_BV + δI)⁻¹`, for the score (3.7a).
    qdiag: [S; N],
    /// Diagonal of `L`.
    ldiag: [S; N],
    /// `M` (lower triangle with its diagonal: `tri[i][j] = M_ij`, `j ≤ i`) and the strict lower
    /// triangle of `L`, row i reversed in the upper triangle: `tri[N−1−i][N−1−j] = L_ij`, `j < i`.
    /// Every row of either factor is contiguous.
    tri: [[S; N]; N],
    extra: Extra<N, D, S>,
    pending: bool,
    /// Next entry of diag Q that [`Sogp::refresh_qdiag`] recomputes.
    qdiag_cursor: usize,
    /// Tests only: [`PAD_ROWS`] for this model, so both paths can be compared in one build.
    #[cfg(test)]
    pad_rows: bool,
    /// Active basis vectors in the main storage, `n ≤ N` (the pending one is extra).
    n: usize,
    updates: u32,
    resets: u32,
    rejects: u32,
}

impl<const N: usize, const D: usize, S: Scalar> Sogp<N, D, S> {
    /// The budget: the most basis vectors the model holds after a completed update.
    pub const BUDGET: usize = N;

    /// An empty model (prior `GP(0, K0)`), if the config is valid and `N ≥ 1`.
    pub fn new(cfg: SogpConfig<D>) -> Result<Self, ConfigError> {
        if N == 0 {
            return Err(ConfigError::ZeroBudget);
        }
        cfg.validate()?;
        let mut s = Self {
            cfg,
            kstar: S::ZERO,
            noise: S::ZERO,
            inv_two_l2: S::ZERO,
            novel_min: S::ZERO,
            jitter: S::ZERO,
            qdiag_floor: S::ZERO,
            outlier_sigmas: S::ZERO,
            offset: [S::ZERO; D],
            scale: [S::ONE; D],
            bv: [[S::ZERO; D]; N],
            mu: [S::ZERO; N],
            alpha: [S::ZERO; N],
            qdiag: [S::ZERO; N],
            ldiag: [S::ONE; N],
            tri: [[S::ZERO; N]; N],
            extra: Extra::ZERO,
            pending: false,
            qdiag_cursor: 0,
            #[cfg(test)]
            pad_rows: PAD_ROWS,
            n: 0,
            updates: 0,
            resets: 0,
            rejects: 0,
        };
        s.take_config(cfg);
        Ok(s)
    }

    fn take_config(&mut self, cfg: SogpConfig<D>) {
        self.cfg = cfg;
        self.kstar = S::from_f64(cfg.signal_var);
        self.noise = S::from_f64(cfg.noise_var);
        self.inv_two_l2 = S::from_f64(0.5 / (cfg.length_scale * cfg.length_scale));
        self.novel_min = S::from_f64(cfg.novelty_tol * cfg.signal_var);
        self.jitter = S::JITTER_REL * self.kstar;
        self.qdiag_floor = S::ONE / (self.kstar + self.jitter);
        self.outlier_sigmas = S::from_f64(cfg.outlier_sigmas);
        self.offset = cfg.offset.map(S::from_f32);
        self.scale = cfg.scale.map(S::from_f32);
    }

    /// Take new hyperparameters in place (no second copy of the state on the stack) and empty
    /// the BV set: ℓ, σ_f² or the scales change the kernel, so what was learned no longer holds
    /// (sheet §3.3 item 8). On an invalid config nothing changes.
    pub fn reconfigure(&mut self, cfg: SogpConfig<D>) -> Result<(), ConfigError> {
        cfg.validate()?;
        self.take_config(cfg);
        self.reset();
        Ok(())
    }

    /// Empty the BV set (back to the prior). Keeps the config and the counters.
    // Not inlined: cold, two callers (issue 10).
    #[inline(never)]
    pub fn reset(&mut self) {
        self.bv = [[S::ZERO; D]; N];
        self.mu = [S::ZERO; N];
        self.alpha = [S::ZERO; N];
        self.qdiag = [S::ZERO; N];
        // Unit diagonal past n: the inert rows of the constant-time kernels (see `forward`).
        self.ldiag = [S::ONE; N];
        self.tri = [[S::ZERO; N]; N];
        self.extra = Extra::ZERO;
        self.pending = false;
        self.n = 0;
    }

    /// The config the model was built with.
    pub fn config(&self) -> &SogpConfig<D> {
        &self.cfg
    }

    /// Basis vectors in use (N + 1 while a deletion is pending).
    pub fn len(&self) -> usize {
        self.n + usize::from(self.pending)
    }

    /// No basis vectors: predictions are the prior.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A deletion waits for [`Sogp::complete_pending`].
    pub fn has_pending(&self) -> bool {
        self.pending
    }

    /// Prior variance σ_f² (= `k*`), the upper bound of [`Prediction::var`].
    pub fn prior_var(&self) -> S {
        self.kstar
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
    pub fn predict(&self, x: &[f32; D]) -> Result<Prediction<S>, Reject> {
        let xt = self.normalise(x).ok_or(Reject::NonFiniteInput)?;
        let mut wk = Work::new();
        let m = self.moments(&xt, &mut wk).ok_or(Reject::Numerical)?;
        Ok(Prediction { mean: m.mean, var: m.var })
    }

    /// The posterior mean `μ(x) = k_xᵀ α` alone (3.2): O(N·D), against O(N²) for
    /// [`Sogp::predict`], which also needs `w`, `ê` and `u` for the variance. Bit-identical to
    /// `predict(x)?.mean` (the same sum in the same order).
    pub fn predict_mean(&self, x: &[f32; D]) -> Result<S, Reject> {
        let xt = self.normalise(x).ok_or(Reject::NonFiniteInput)?;
        let n = self.n.min(N);
        let mut mean = S::ZERO;
        for i in 0..n {
            mean += self.kernel(&self.bv[i], &xt) * self.alpha[i];
        }
        if self.pending {
            mean += self.kernel_extra(&xt) * self.extra.alpha;
        }
        if mean.is_finite() { Ok(mean) } else { Err(Reject::Numerical) }
    }

    /// Learn one sample `(x, y)` by (3.3)–(3.8), deletion included.
    ///
    /// Non-finite data and outliers are refused with the model state unchanged (only
    /// [`Sogp::rejects`] counts them; a deletion left pending by [`Sogp::update_deferred`] is
    /// completed first in any case). [`Reject::Numerical`] means the model was reset.
    pub fn update(&mut self, x: &[f32; D], y: f32) -> Result<Update, Reject> {
        match self.update_inner(x, y, Policy::Own)? {
            Update::DeletionPending => self.complete_inner(Policy::Own),
            u => Ok(u),
        }
    }

    /// As [`Sogp::update`], but when the set is full and the input novel, stop after adding it as
    /// the (N+1)-th vector and return [`Update::DeletionPending`]; [`Sogp::complete_pending`]
    /// then deletes, at about the cost of one update. A pending deletion is completed first.
    pub fn update_deferred(&mut self, x: &[f32; D], y: f32) -> Result<Update, Reject> {
        self.update_inner(x, y, Policy::Own)
    }

    /// Complete a pending deletion (3.7a), (3.8); `None` if there is none.
    pub fn complete_pending(&mut self) -> Option<Result<Update, Reject>> {
        if self.pending { Some(self.complete_inner(Policy::Own)) } else { None }
    }

    /// A maintenance quantum: recompute `rows` entries of diag Q exactly from the factor,
    /// `Q_ii = |L⁻¹ e_i|²` (one forward solve each), in round-robin order. diag Q is the one
    /// quantity kept by recursion (the downdate of (3.8)) rather than recomputed from `L`, so this
    /// bounds its drift; the flight core runs it in the periods that have no sample to learn, so
    /// that every period does about the same work. Constant time (each solve runs over the whole
    /// budget); nothing to do while a deletion is pending.
    pub fn refresh_qdiag(&mut self, rows: usize) {
        if self.pending {
            return;
        }
        let n = self.n.min(N);
        for _ in 0..rows {
            let i = self.qdiag_cursor % N;
            self.qdiag_cursor = (i + 1) % n.max(1);
            let mut ei = [S::ZERO; N];
            ei[i] = S::ONE;
            let mut w = [S::ZERO; N];
            self.forward(&ei, S::ZERO, 0, &mut w);
            let mut q = S::ZERO;
            for v in w.iter() {
                q += *v * *v;
            }
            if i < n && q.is_finite() {
                self.qdiag[i] = if q > self.qdiag_floor { q } else { self.qdiag_floor };
            }
        }
    }

    /// The update with the novelty decision and deleted slot imposed (tests: the basis set of
    /// an f32 model held equal to the f64 oracle's).
    #[cfg(test)]
    fn update_forced(&mut self, x: &[f32; D], y: f32, oracle: Update) -> Result<Update, Reject> {
        let p = match oracle {
            Update::Projected => Policy::Forced { novel: false, deleted: N },
            Update::Added | Update::DeletionPending => Policy::Forced { novel: true, deleted: N },
            Update::AddedAndDeleted { deleted } => Policy::Forced { novel: true, deleted },
        };
        match self.update_inner(x, y, p)? {
            Update::DeletionPending => self.complete_inner(p),
            u => Ok(u),
        }
    }

    fn update_inner(&mut self, x: &[f32; D], y: f32, policy: Policy) -> Result<Update, Reject> {
        if self.pending {
            self.complete_inner(Policy::Own)?;
        }
        let Some(xt) = self.normalise(x) else {
            return Err(self.refuse(Reject::NonFiniteInput));
        };
        if !y.is_finite() {
            return Err(self.refuse(Reject::NonFiniteTarget));
        }
        let y = S::from_f32(y);

        // (3.3)
        let mut wk = Work::new();
        let Some(mo) = self.moments(&xt, &mut wk) else {
            return Err(self.fail());
        };

        // (3.4) gate; σ0² + σ² ≥ σ0² > 0 because σ² ≥ γ ≥ 0.
        let s0 = self.noise + mo.var;
        if (y - mo.mean).abs() > self.outlier_sigmas * s0.sqrt() {
            return Err(self.refuse(Reject::Outlier));
        }

        let n = self.n.min(N);
        let novel = match policy {
            Policy::Own => mo.gamma > self.novel_min,
            Policy::Forced { novel, .. } => novel,
        };
        // Prior mean of f(x) given f_BV: êᵀμ (= kᵀα in exact arithmetic).
        let mut m_bv = S::ZERO;
        for i in 0..n {
            m_bv += wk.e[i] * self.mu[i];
        }
        let outcome = if !novel {
            // (3.6): observe y = êᵀ f_BV + noise(σ0²); v = Mᵀ ê = u.
            if !self.kalman(&wk.u, S::ZERO, self.noise, y - m_bv) {
                return Err(self.fail());
            }
            Update::Projected
        } else {
            // (3.5): border L and M with the prior of f(x) given f_BV, then observe it.
            let d2 = mo.gamma + self.jitter;
            let d = d2.sqrt();
            let inv_d2 = S::ONE / d2;
            if !(d > S::ZERO && inv_d2.is_finite()) {
                return Err(self.fail());
            }
            if n < N {
                {
                    let lrow = &mut self.tri[N - 1 - n][N - n..];
                    for (t, l) in lrow.iter_mut().enumerate() {
                        *l = wk.w[n - 1 - t];
                    }
                }
                self.ldiag[n] = d;
                self.tri[n][..n].copy_from_slice(&wk.u[..n]);
                self.tri[n][n] = d;
                for i in 0..n {
                    self.qdiag[i] += wk.e[i] * wk.e[i] * inv_d2;
                }
                self.qdiag[n] = inv_d2;
                self.bv[n] = xt;
                self.mu[n] = m_bv;
                self.n = n + 1;
                // v = Mᵀ e_n = row n of M.
                let mut v = wk.u;
                v[n] = d;
                if !self.kalman(&v, S::ZERO, self.noise, y - m_bv) {
                    return Err(self.fail());
                }
                Update::Added
            } else {
                self.extra = Extra {
                    bv: xt,
                    l: wk.w,
                    ld: d,
                    m: wk.u,
                    md: d,
                    e: wk.e,
                    inv_d2,
                    mu: m_bv,
                    alpha: S::ZERO,
                };
                self.pending = true;
                if !self.kalman(&wk.u, d, self.noise, y - m_bv) {
                    return Err(self.fail());
                }
                Update::DeletionPending
            }
        };
        self.refresh_alpha();
        if !self.vectors_ok() {
            return Err(self.fail());
        }
        self.updates = self.updates.saturating_add(1);
        Ok(outcome)
    }

    /// (3.7a) on the N + 1 set, then (3.8).
    fn complete_inner(&mut self, policy: Policy) -> Result<Update, Reject> {
        if !self.pending {
            return Ok(Update::Projected);
        }
        let inv_d2 = self.extra.inv_d2;
        let j = match policy {
            Policy::Forced { deleted, .. } => deleted.min(N),
            Policy::Own => {
                // Q'_ii = Q_ii + ê_i²/d² (i < N), Q'_NN = 1/d²; ties go to the lower slot.
                let mut j = N;
                let mut best = S::ZERO;
                for i in 0..=N {
                    let (a, q) = if i < N {
                        let e = self.extra.e[i];
                        (self.alpha[i], self.qdiag[i] + e * e * inv_d2)
                    } else {
                        (self.extra.alpha, inv_d2)
                    };
                    let score = a.abs() / q;
                    if !score.is_finite() {
                        return Err(self.fail());
                    }
                    if i == 0 || score < best {
                        best = score;
                        j = i;
                    }
                }
                j
            }
        };
        self.pending = false;
        if j >= N {
            // The new vector scored lowest: its marginal is dropped, which leaves L, M and μ of
            // the N set as they are; (3.8) with `−Q'_{·N}/Q'_NN = ê` gives α.
            let a_new = self.extra.alpha;
            for i in 0..N {
                self.alpha[i] += self.extra.e[i] * a_new;
            }
            self.extra = Extra::ZERO;
            return if self.vectors_ok() {
                Ok(Update::AddedAndDeleted { deleted: N })
            } else {
                Err(self.fail())
            };
        }

        // Column j of Q (the N set), then of Q'.
        let mut ej = [S::ZERO; N];
        ej[j] = S::ONE;
        let mut qc = [S::ZERO; N];
        self.forward(&ej, S::ZERO, j, &mut qc);
        let mut unused = S::ZERO;
        self.backward(&mut qc, &mut unused);
        let ejj = self.extra.e[j];
        let qjj = qc[j] + ejj * ejj * inv_d2;
        if !(qjj > S::ZERO && qjj.is_finite()) {
            return Err(self.fail());
        }
        // (3.8): α ← α' − Q'_{·j} α'_j / Q'_jj, diag Q ← diag Q' − Q'_{·j}² / Q'_jj.
        let aj = self.alpha[j] / qjj;
        for i in 0..N {
            if i == j {
                continue;
            }
            let e = self.extra.e[i];
            let qij = qc[i] + e * ejj * inv_d2;
            self.alpha[i] -= qij * aj;
            let qd = self.qdiag[i] + e * e * inv_d2 - qij * qij / qjj;
            self.qdiag[i] = if qd > self.qdiag_floor { qd } else { self.qdiag_floor };
        }
        let qnj = -ejj * inv_d2;
        let alpha_new = self.extra.alpha - qnj * aj;
        let qd_new = inv_d2 - qnj * qnj / qjj;
        let qd_new = if qd_new > self.qdiag_floor { qd_new } else { self.qdiag_floor };

        // Marginal over the remaining vectors: drop row j of L' and M', re-triangularise.
        if !self.drop_l(j) {
            return Err(self.fail());
        }
        self.drop_m(j);
        for i in j..N - 1 {
            self.bv[i] = self.bv[i + 1];
            self.mu[i] = self.mu[i + 1];
            self.alpha[i] = self.alpha[i + 1];
            self.qdiag[i] = self.qdiag[i + 1];
        }
        self.bv[N - 1] = self.extra.bv;
        self.mu[N - 1] = self.extra.mu;
        self.alpha[N - 1] = alpha_new;
        self.qdiag[N - 1] = qd_new;
        self.extra = Extra::ZERO;
        if self.vectors_ok() { Ok(Update::AddedAndDeleted { deleted: j }) } else { Err(self.fail()) }
    }

    /// Diagnostics (tests, ground checks; O(N³) and a few N×N arrays of stack).
    pub fn health(&self) -> Health {
        let n = self.n.min(N);
        let kstar = self.kstar.to_f64();
        let l = |i: usize, j: usize| -> f64 {
            if j == i {
                self.ldiag[i].to_f64()
            } else if j < i {
                self.tri[N - 1 - i][N - 1 - j].to_f64()
            } else {
                0.0
            }
        };
        let mut finite = true;
        let mut min_l_diag = f64::INFINITY;
        let mut chol_err: f64 = 0.0;
        let mut min_post_var = kstar;
        let mut max_post_ratio: f64 = 0.0;
        for i in 0..n {
            finite &= self.mu[i].is_finite() && self.alpha[i].is_finite() && self.qdiag[i].is_finite();
            finite &= self.ldiag[i].is_finite();
            for j in 0..=i {
                finite &= self.tri[i][j].is_finite();
            }
            for j in 0..i {
                finite &= self.tri[N - 1 - i][N - 1 - j].is_finite();
            }
            min_l_diag = min_l_diag.min(l(i, i));
            for j in 0..=i {
                let mut s = 0.0;
                for t in 0..=j {
                    s += l(i, t) * l(j, t);
                }
                let kij = self.kernel(&self.bv[i], &self.bv[j]).to_f64()
                    + if i == j { self.jitter.to_f64() } else { 0.0 };
                chol_err = chol_err.max(libm::fabs(s - kij) / kstar);
            }
            let sii: f64 = (0..=i).map(|t| self.tri[i][t].to_f64() * self.tri[i][t].to_f64()).sum();
            min_post_var = min_post_var.min(sii);
            max_post_ratio = max_post_ratio.max(sii / kstar);
        }
        // Q = L⁻ᵀ L⁻¹ column by column in f64 from the stored factor.
        let mut qdiag_err: f64 = 0.0;
        let mut qmu = [0.0f64; N];
        let mut inv = [[0.0f64; N]; N]; // inv[c] = L⁻¹ e_c
        for c in 0..n {
            for i in 0..n {
                let mut s = if i == c { 1.0 } else { 0.0 };
                for t in 0..i {
                    s -= l(i, t) * inv[c][t];
                }
                inv[c][i] = s / l(i, i);
            }
        }
        for c in 0..n {
            let qcc: f64 = (0..n).map(|t| inv[c][t] * inv[c][t]).sum();
            qdiag_err = qdiag_err.max(libm::fabs(self.qdiag[c].to_f64() - qcc) / qcc);
            // (Q μ)_c = Σ_t (L⁻¹ e_c)_t (L⁻¹ μ)_t
            let mut s = 0.0;
            for t in 0..n {
                let lmu_t: f64 = (0..n).map(|b| inv[b][t] * self.mu[b].to_f64()).sum();
                s += inv[c][t] * lmu_t;
            }
            qmu[c] = s;
        }
        let scale = qmu[..n].iter().fold(0.0f64, |a, v| a.max(libm::fabs(*v))).max(1e-30);
        let alpha_err =
            (0..n).map(|i| libm::fabs(self.alpha[i].to_f64() - qmu[i]) / scale).fold(0.0, f64::max);
        Health { n, finite, min_l_diag, chol_err, qdiag_err, alpha_err, min_post_var, max_post_ratio }
    }

    /// `x̃ = (x − offset) / scale`; `None` if any component is not finite.
    fn normalise(&self, x: &[f32; D]) -> Option<[S; D]> {
        let mut xt = [S::ZERO; D];
        for d in 0..D {
            let v = (S::from_f32(x[d]) - self.offset[d]) / self.scale[d];
            if !v.is_finite() {
                return None;
            }
            xt[d] = v;
        }
        Some(xt)
    }

    /// (3.1): `K0(a, b) = σ_f² exp(−|a − b|² / (2ℓ²))` on normalised inputs.
    #[inline(always)]
    fn kernel(&self, a: &[S; D], b: &[S; D]) -> S {
        let mut d2 = S::ZERO;
        for d in 0..D {
            let t = a[d] - b[d];
            d2 += t * t;
        }
        // d2 may be +∞ for far inputs: exp(−∞) = 0, still finite.
        self.kstar * (d2 * self.inv_two_l2).exp_neg()
    }

    /// [`Sogp::kernel`] against the pending extra vector: the same function, not inlined. One
    /// vector, only while a deletion is pending, so the call costs nothing that shows, and each
    /// caller (the moments, the mean prediction) holds one inlined kernel instead of two
    /// (0.5 KB of the M4 image, issue 10).
    #[inline(never)]
    fn kernel_extra(&self, xt: &[S; D]) -> S {
        self.kernel(&self.extra.bv, xt)
    }

    /// (3.3): fill `k`, `w = L⁻¹k`, `ê = L⁻ᵀw`, `u = Mᵀê` and return `m`, `γ`, `σ²`; `None` if a
    /// sum is not finite (the clamps below would otherwise hide a NaN).
    fn moments(&self, xt: &[S; D], wk: &mut Work<N, S>) -> Option<Moments<S>> {
        let n = self.n.min(N);
        let kstar = self.kstar;
        for i in 0..n {
            wk.k[i] = self.kernel(&self.bv[i], xt);
        }
        let mut mean = S::ZERO;
        for i in 0..n {
            mean += wk.k[i] * self.alpha[i];
        }
        if self.pending {
            wk.k_x = self.kernel_extra(xt);
            mean += wk.k_x * self.extra.alpha;
        }
        wk.w_x = self.forward(&wk.k, wk.k_x, 0, &mut wk.w);
        let mut ww = wk.w_x * wk.w_x;
        for i in 0..n {
            ww += wk.w[i] * wk.w[i];
        }
        wk.e = wk.w;
        wk.e_x = wk.w_x;
        self.backward(&mut wk.e, &mut wk.e_x);
        wk.u_x = self.mt_mul(&wk.e, wk.e_x, &mut wk.u);
        let mut uu = wk.u_x * wk.u_x;
        for i in 0..n {
            uu += wk.u[i] * wk.u[i];
        }
        if !(mean.is_finite() && ww.is_finite() && uu.is_finite()) {
            return None;
        }
        let g = kstar - ww;
        let gamma = if g < S::ZERO {
            S::ZERO
        } else if g > kstar {
            kstar
        } else {
            g
        };
        let v = gamma + uu;
        let var = if v > kstar { kstar } else { v };
        let var = if var < gamma { gamma } else { var };
        Some(Moments { mean, gamma, var })
    }

    /// `w = L⁻¹ b` over the main rows, where `b` (and so `w`) is zero below row `from`; returns
    /// the pending extra row's entry (0 without one).
    ///
    /// Constant time on the target: this and the other O(N²) kernels ([`Sogp::backward`],
    /// [`Sogp::mt_mul`], [`Sogp::kalman`]) run over [`Sogp::rows`], all N rows of the budget, not
    /// just the n in use. The rows past n are inert (zero factor rows, unit diagonal of `L`,
    /// zero `b`, identity rotations), so they add exact zeros and the results are bit-identical
    /// to loops over n; the cost of a step then does not depend on how full the set is, which is
    /// what a 100 Hz slot is sized for.
    fn forward(&self, b: &[S; N], b_x: S, from: usize, w: &mut [S; N]) -> S {
        let n = self.rows();
        let from = from.min(n);
        for v in w[..from].iter_mut() {
            *v = S::ZERO;
        }
        S::forward_rows(self.tri.as_flattened(), &self.ldiag, b, from, n, w);
        if self.pending {
            let mut s = b_x;
            for j in from..n {
                s -= self.extra.l[j] * w[j];
            }
            s / self.extra.ld
        } else {
            S::ZERO
        }
    }

    /// `x ← L⁻ᵀ x` in place (the pending extra row's entry in `x_x`).
    fn backward(&self, x: &mut [S; N], x_x: &mut S) {
        let n = self.rows();
        if self.pending {
            let xe = *x_x / self.extra.ld;
            *x_x = xe;
            for j in 0..n {
                x[j] -= self.extra.l[j] * xe;
            }
        }
        S::backward_rows(self.tri.as_flattened(), &self.ldiag, n, x);
    }

    /// `v = Mᵀ h`; returns the pending extra column's entry.
    fn mt_mul(&self, h: &[S; N], h_x: S, v: &mut [S; N]) -> S {
        let n = self.rows();
        S::mt_mul_rows(self.tri.as_flattened(), n, h, v);
        if self.pending {
            for j in 0..n {
                v[j] += self.extra.m[j] * h_x;
            }
            self.extra.md * h_x
        } else {
            S::ZERO
        }
    }

    /// Kalman measurement update of `(μ, Σ = M Mᵀ)` by an observation of row `h` with variance
    /// `noise` and innovation `nu`, given `v = Mᵀ h` (`v_x` for the pending row). Array form: the
    /// pre-array `[√noise, vᵀ; 0, M]` is rotated to `[√(noise + |v|²), 0; g, M']`, with
    /// `M' M'ᵀ = Σ − g gᵀ` and `μ ← μ + g ν / √(noise + |v|²)`. False if not finite.
    fn kalman(&mut self, v: &[S; N], v_x: S, noise: S, nu: S) -> bool {
        let n = self.n.min(N);
        // Identity rotations for the inert rows past n (see `forward`).
        let mut c = [S::ONE; N];
        let mut s = [S::ZERO; N];
        let mut a2 = noise;
        let mut a = noise.sqrt();
        let (mut cx, mut sx) = (S::ONE, S::ZERO);
        if self.pending {
            a2 += v_x * v_x;
            let inv = a2.rsqrt();
            cx = a * inv;
            sx = v_x * inv;
            a = a2 * inv;
        }
        for j in (0..n).rev() {
            a2 += v[j] * v[j];
            let inv = a2.rsqrt();
            c[j] = a * inv;
            s[j] = v[j] * inv;
            a = a2 * inv;
        }
        if !(a.is_finite() && a > S::ZERO) {
            return false;
        }
        let scale = nu / a;
        let rows = self.rows();
        S::rotate_m_rows(self.tri.as_flattened_mut(), rows, &c, &s, &mut self.mu, scale);
        if self.pending {
            let ex = &mut self.extra;
            let mv = ex.md;
            ex.md = cx * mv;
            let mut g = sx * mv;
            for j in (0..n).rev() {
                let mv = ex.m[j];
                ex.m[j] = c[j] * mv - s[j] * g;
                g = c[j] * g + s[j] * mv;
            }
            ex.mu += g * scale;
        }
        scale.is_finite()
    }

    /// Rows the O(N²) kernels run over: the whole budget N on a bare-metal target (constant
    /// time), the n in use on a hosted one (the SITL: faster, and bit-identical, because the
    /// padding rows add exact zeros; a test checks it).
    fn rows(&self) -> usize {
        // A constant outside the tests: a run-time flag would cost the M4 about 10 % (the row
        // loops' bounds would no longer be known at compile time).
        #[cfg(test)]
        let pad = self.pad_rows;
        #[cfg(not(test))]
        let pad = PAD_ROWS;
        if pad { N } else { self.n.min(N) }
    }

    /// `α = Q μ = L⁻ᵀ L⁻¹ μ` (the pending vector included).
    fn refresh_alpha(&mut self) {
        let mut w = [S::ZERO; N];
        let mut w_x = self.forward(&self.mu, self.extra.mu, 0, &mut w);
        self.backward(&mut w, &mut w_x);
        let n = self.n.min(N);
        self.alpha[..n].copy_from_slice(&w[..n]);
        if self.pending {
            self.extra.alpha = w_x;
        }
    }

    /// Drop row j of the (N+1)-row `L'` (rows 0..N, row N the pending one) and re-triangularise
    /// by Givens rotations of columns (r, r+1), r = j..N−1 (mgcv `choldrop`); false if a new
    /// diagonal is not positive.
    fn drop_l(&mut self, j: usize) -> bool {
        let mut c = [S::ZERO; N];
        let mut s = [S::ZERO; N];
        let mut buf = [S::ZERO; N];
        for i in j..N {
            // Old row i+1 (columns 0..=i strict, diagonal at i+1) into buf, natural order.
            let d_old = if i + 1 == N {
                buf.copy_from_slice(&self.extra.l);
                self.extra.ld
            } else {
                let r = i + 1;
                let lrow = &self.tri[N - 1 - r][N - r..];
                for (t, l) in lrow.iter().enumerate() {
                    buf[r - 1 - t] = *l;
                }
                self.ldiag[r]
            };
            let d_new = S::rotate_row(&mut buf[..=i], d_old, j, i, &mut c, &mut s);
            if !(d_new > S::ZERO && d_new.is_finite()) {
                return false;
            }
            let lrow = &mut self.tri[N - 1 - i][N - i..];
            for (t, l) in lrow.iter_mut().enumerate() {
                *l = buf[i - 1 - t];
            }
            self.ldiag[i] = d_new;
        }
        true
    }

    /// As [`Sogp::drop_l`], for `M'`.
    fn drop_m(&mut self, j: usize) {
        let mut c = [S::ZERO; N];
        let mut s = [S::ZERO; N];
        let mut buf = [S::ZERO; N];
        for i in j..N {
            let d_old = if i + 1 == N {
                buf.copy_from_slice(&self.extra.m);
                self.extra.md
            } else {
                buf[..=i].copy_from_slice(&self.tri[i + 1][..=i]);
                self.tri[i + 1][i + 1]
            };
            let d_new = S::rotate_row(&mut buf[..=i], d_old, j, i, &mut c, &mut s);
            self.tri[i][..i].copy_from_slice(&buf[..i]);
            self.tri[i][i] = d_new;
        }
    }

    /// μ, α, diag Q (and the pending row) finite, diag Q > 0.
    fn vectors_ok(&self) -> bool {
        let n = self.n.min(N);
        let mut ok = true;
        for i in 0..n {
            ok &= self.mu[i].is_finite() && self.alpha[i].is_finite() && self.qdiag[i] > S::ZERO;
            ok &= self.qdiag[i].is_finite() && self.ldiag[i] > S::ZERO;
        }
        if self.pending {
            ok &= self.extra.mu.is_finite() && self.extra.alpha.is_finite() && self.extra.md.is_finite();
        }
        ok
    }

    /// Count a refusal that leaves the model untouched.
    fn refuse(&mut self, why: Reject) -> Reject {
        self.rejects = self.rejects.saturating_add(1);
        why
    }

    /// Numerical failure: reset, count, and report. Cold and not inlined: one copy for its
    /// fourteen call sites (flash).
    #[cold]
    #[inline(never)]
    fn fail(&mut self) -> Reject {
        self.reset();
        self.resets = self.resets.saturating_add(1);
        self.refuse(Reject::Numerical)
    }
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

    fn state_bits<const N: usize, const D: usize, S: Scalar>(g: &Sogp<N, D, S>) -> Vec<u64> {
        let mut v = Vec::new();
        v.extend(g.alpha.iter().map(|a| a.bits()));
        v.extend(g.mu.iter().map(|a| a.bits()));
        v.extend(g.qdiag.iter().map(|a| a.bits()));
        v.extend(g.ldiag.iter().map(|a| a.bits()));
        v.extend(g.tri.iter().flatten().map(|a| a.bits()));
        v.extend(g.bv.iter().flatten().map(|a| a.bits()));
        v.push(g.n as u64);
        v.push(u64::from(g.pending));
        v.push(u64::from(g.updates));
        v.push(u64::from(g.resets));
        v
    }

    /// Dense `Q = (K + δI)⁻¹` and `C = Q Σ Q − Q` of an f64 model (references of (3.8)).
    fn dense_q_c<const N: usize, const D: usize>(g: &Sogp<N, D, f64>) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let n = g.n;
        let k: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n).map(|j| g.kernel(&g.bv[i], &g.bv[j]) + if i == j { g.jitter } else { 0.0 }).collect()
            })
            .collect();
        let q = inverse(&k);
        let sig: Vec<Vec<f64>> = (0..n)
            .map(|i| (0..n).map(|j| (0..=i.min(j)).map(|t| g.tri[i][t] * g.tri[j][t]).sum()).collect())
            .collect();
        let qs: Vec<Vec<f64>> =
            (0..n).map(|i| (0..n).map(|j| (0..n).map(|t| q[i][t] * sig[t][j]).sum()).collect()).collect();
        let c = (0..n)
            .map(|i| (0..n).map(|j| (0..n).map(|t| qs[i][t] * q[t][j]).sum::<f64>() - q[i][j]).collect())
            .collect();
        (q, c)
    }

    /// Held-out RMS error of a budget-50 model of `f5` after 5000 noisy samples.
    fn smooth_5d_rms<S: Scalar>() -> (f64, f64) {
        const N: usize = 50;
        let mut c = cfg::<5>(1.0, 1.0, 1e-3, 1e-3);
        c.scale = [1.5; 5];
        let mut gp = Sogp::<N, 5, S>::new(c).expect("valid config");
        let mut rng = Rng::new(0x5eed_0001);
        for _ in 0..5000 {
            let x = rng.point::<5>(-1.5, 1.5);
            let y = f5(&x) + rng.uniform(-0.05, 0.05);
            assert!(gp.update(&x, y as f32).is_ok());
        }
        assert_eq!(gp.len(), N);
        assert_eq!(gp.resets(), 0);
        let mut test = Rng::new(0xfeed_0002);
        let (mut se, mut sf) = (0.0, 0.0);
        let m = 2000;
        for _ in 0..m {
            let x = test.point::<5>(-1.5, 1.5);
            let f = f5(&x);
            let p = gp.predict(&x).expect("finite");
            se += (p.mean.to_f64() - f) * (p.mean.to_f64() - f);
            sf += f * f;
        }
        ((se / m as f64).sqrt(), (sf / m as f64).sqrt())
    }

    #[test]
    fn learns_smooth_5d_function_within_budget() {
        let (rms64, f_rms) = smooth_5d_rms::<f64>();
        let (rms32, _) = smooth_5d_rms::<f32>();
        std::println!("5-D: held-out RMS error f32 {rms32:.4}, f64 {rms64:.4}, RMS(f) {f_rms:.4}");
        assert!(rms64 < 0.15 && rms64 < 0.2 * f_rms, "f64 held-out RMS error {rms64}");
        assert!(rms32 <= 1.1 * rms64, "f32 {rms32} against f64 {rms64}: more than 10 % worse");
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

    /// The drifting stream of the long-run tests: a mean-reverting random walk input (stationary
    /// std ≈ 0.4) and a target drifting in time. Returns (x, noisy y, true f) of update t.
    struct Drift {
        rng: Rng,
        x: [f64; 3],
    }

    impl Drift {
        fn new() -> Self {
            Self { rng: Rng::new(7), x: [0.0; 3] }
        }
        fn next(&mut self, t: u32) -> ([f32; 3], f32, f64) {
            for v in self.x.iter_mut() {
                *v = 0.999 * *v + self.rng.uniform(-0.03, 0.03);
            }
            let x = self.x;
            let f = libm::sin(2.0 * x[0] + 0.0005 * f64::from(t)) + 0.5 * libm::cos(1.5 * x[1]) + 0.3 * x[2];
            let y = f + self.rng.uniform(-0.05, 0.05);
            (x.map(|v| v as f32), y as f32, f)
        }
    }

    /// σ0²/σ_f² = 0.0025: the ratio at which the sheet's f32 recursion diverged (§3.3 item 1).
    fn drift_cfg() -> SogpConfig<3> {
        cfg(0.5, 1.0, 2.5e-3, 1e-2)
    }

    fn drift_run(updates: u32) {
        const N: usize = 50;
        let mut gp = Sogp::<N, 3>::new(drift_cfg()).expect("valid config");
        let mut stream = Drift::new();
        let (mut added, mut projected, mut del_old, mut del_new) = (0u32, 0u32, 0u32, 0u32);
        let (mut worst_chol, mut worst_qdiag, mut worst_alpha): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let mut min_l = f64::INFINITY;
        let mut min_post_var = f64::INFINITY;
        let mut max_ratio: f64 = 0.0;
        let every = (updates / 100).max(1);
        for t in 0..updates {
            let (x, y, _) = stream.next(t);
            match gp.update(&x, y) {
                Ok(Update::Added) => added += 1,
                Ok(Update::Projected) => projected += 1,
                Ok(Update::AddedAndDeleted { deleted }) if deleted == N => del_new += 1,
                Ok(Update::AddedAndDeleted { .. }) => del_old += 1,
                other => panic!("update {t}: {other:?}"),
            }
            assert!(gp.len() <= N);
            if t % every == every - 1 {
                let h = gp.health();
                assert!(h.finite, "t {t}: non-finite state");
                assert!(h.min_l_diag > 0.0, "t {t}: Gram factor not positive definite: {h:?}");
                assert!(h.chol_err < 1e-4, "t {t}: |L Lᵀ − K| = {}", h.chol_err);
                assert!(h.qdiag_err < 1e-2, "t {t}: diag Q drift {}", h.qdiag_err);
                assert!(h.alpha_err < 1e-2, "t {t}: α drift {}", h.alpha_err);
                assert!(h.max_post_ratio <= 1.0 + 1e-4, "t {t}: posterior above prior {h:?}");
                worst_chol = worst_chol.max(h.chol_err);
                worst_qdiag = worst_qdiag.max(h.qdiag_err);
                worst_alpha = worst_alpha.max(h.alpha_err);
                min_l = min_l.min(h.min_l_diag);
                min_post_var = min_post_var.min(h.min_post_var);
                max_ratio = max_ratio.max(h.max_post_ratio);
            }
        }
        std::println!(
            "drift f32, {updates} updates: added {added}, projected {projected}, deleted old {del_old}, \
             dropped new {del_new}; worst |LLᵀ−K|/k* {worst_chol:.3e}, diag Q {worst_qdiag:.3e}, \
             α {worst_alpha:.3e}; min L_ii {min_l:.3e}; posterior var at BVs in [{min_post_var:.3e}, \
             {max_ratio:.4} k*]; resets {}",
            gp.resets()
        );
        assert_eq!(gp.resets(), 0, "numerical reset");
        assert_eq!(gp.rejects(), 0);
        assert_eq!(gp.updates(), updates);
        assert!(
            del_old > updates / 200 && del_old + del_new > updates / 20,
            "too few deletions: {del_old}, {del_new}"
        );
        assert!(min_post_var >= 0.0);
    }

    #[test]
    fn drifting_stream_of_1e5_updates_stays_healthy() {
        drift_run(100_000);
    }

    /// The 10⁶-update run of issue 10 (about 10 s in release): `cargo test --release -p
    /// plumb-firmware -- --ignored drifting_stream_of_1e6`.
    #[test]
    #[ignore]
    fn drifting_stream_of_1e6_updates_stays_healthy() {
        drift_run(1_000_000);
    }

    /// f32 against the f64 oracle on the drifting stream, (a) with the oracle's novelty and
    /// deletion decisions imposed (the same basis set): predictions within 1 % of σ_f; (b) each
    /// choosing its own set: RMS error against the true function within 10 % of the oracle's.
    #[test]
    fn f32_model_tracks_the_f64_oracle_on_a_drifting_stream() {
        const N: usize = 50;
        let c = drift_cfg();
        let sigma_f = c.signal_var.sqrt();
        let mut oracle = Sogp::<N, 3, f64>::new(c).expect("valid config");
        let mut forced = Sogp::<N, 3, f32>::new(c).expect("valid config");
        let mut own = Sogp::<N, 3, f32>::new(c).expect("valid config");
        let mut stream = Drift::new();
        let mut probe = Rng::new(99);
        let (mut worst_forced, mut se64, mut se32, mut count) = (0.0f64, 0.0f64, 0.0f64, 0u32);
        for t in 0..30_000u32 {
            let (x, y, _) = stream.next(t);
            let u = oracle.update(&x, y).expect("oracle accepts");
            forced.update_forced(&x, y, u).expect("forced accepts");
            own.update(&x, y).expect("own accepts");
            assert_eq!(forced.bv, oracle.bv.map(|r| r.map(|v| v as f32)), "t {t}: basis sets differ");
            if t % 10 == 0 {
                // Probes near the current input (where the model has data) and the truth there.
                let (_, _, _) = (0, 0, 0);
                for _ in 0..4 {
                    let xp: [f32; 3] = core::array::from_fn(|d| x[d] + probe.uniform(-0.1, 0.1) as f32);
                    let p64 = oracle.predict(&xp).expect("finite").mean;
                    let p32 = forced.predict(&xp).expect("finite").mean;
                    worst_forced = worst_forced.max((f64::from(p32) - p64).abs());
                    let xd = xp.map(f64::from);
                    let f = libm::sin(2.0 * xd[0] + 0.0005 * f64::from(t))
                        + 0.5 * libm::cos(1.5 * xd[1])
                        + 0.3 * xd[2];
                    let po = f64::from(own.predict(&xp).expect("finite").mean);
                    se64 += (p64 - f) * (p64 - f);
                    se32 += (po - f) * (po - f);
                    count += 1;
                }
            }
        }
        let (rms64, rms32) = ((se64 / f64::from(count)).sqrt(), (se32 / f64::from(count)).sqrt());
        std::println!(
            "f32 vs f64 oracle: same basis set, worst |Δmean| {:.3e} σ_f; own set RMS f32 {rms32:.4}, f64 {rms64:.4}",
            worst_forced / sigma_f
        );
        assert!(worst_forced <= 0.01 * sigma_f, "forced-basis f32 off by {worst_forced}");
        assert!(rms32 <= 1.1 * rms64, "own-set f32 RMS {rms32} against f64 {rms64}");
    }

    #[test]
    fn constant_time_padding_gives_bit_identical_results() {
        let mut padded = Sogp::<24, 3>::new(drift_cfg()).expect("valid config");
        let mut plain = Sogp::<24, 3>::new(drift_cfg()).expect("valid config");
        padded.pad_rows = true;
        plain.pad_rows = false;
        let mut stream = Drift::new();
        for t in 0..6000u32 {
            let (x, y, _) = stream.next(t);
            let (a, b) = (padded.update_deferred(&x, y), plain.update_deferred(&x, y));
            assert_eq!(a, b, "t {t}");
            if t % 7 == 0 {
                assert_eq!(padded.complete_pending(), plain.complete_pending(), "t {t}");
                padded.refresh_qdiag(3);
                plain.refresh_qdiag(3);
            }
            let (pa, pb) = (padded.predict(&x).expect("finite"), plain.predict(&x).expect("finite"));
            assert_eq!((pa.mean.to_bits(), pa.var.to_bits()), (pb.mean.to_bits(), pb.var.to_bits()), "t {t}");
            assert_eq!(state_bits(&padded), state_bits(&plain), "t {t}");
            if t == 3000 {
                // From empty again, so the set fills (n < N) a second time.
                padded.reset();
                plain.reset();
            }
        }
    }

    #[test]
    fn deferred_deletion_gives_bit_identical_results() {
        let mut whole = Sogp::<20, 3>::new(drift_cfg()).expect("valid config");
        let mut split = Sogp::<20, 3>::new(drift_cfg()).expect("valid config");
        let mut stream = Drift::new();
        let mut pending_seen = 0;
        for t in 0..5000u32 {
            let (x, y, _) = stream.next(t);
            let a = whole.update(&x, y).expect("accepted");
            let b = split.update_deferred(&x, y).expect("accepted");
            if b == Update::DeletionPending {
                pending_seen += 1;
                assert_eq!(split.len(), 21);
                // Predictions meanwhile use the N + 1 set: finite, within the prior.
                let p = split.predict(&x).expect("finite");
                assert!(p.var >= 0.0 && p.var <= split.prior_var());
                assert_eq!(split.predict_mean(&x).expect("finite").to_bits(), p.mean.to_bits());
                assert_eq!(split.complete_pending(), Some(Ok(a)));
            } else {
                assert_eq!(a, b);
            }
            assert_eq!(split.complete_pending(), None);
            assert_eq!(state_bits(&whole), state_bits(&split), "t {t}");
        }
        assert!(pending_seen > 100, "{pending_seen}");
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
        let before: Vec<(u32, u32)> = probes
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
        let after: Vec<(u32, u32)> = probes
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
        let sd = (c.noise_var as f32 + p.var).sqrt();
        let bits = state_bits(&gated);
        let rejects = gated.rejects();
        // 6 predictive standard deviations off: refused, state untouched.
        let y_out = p.mean + 6.0 * sd;
        assert_eq!(gated.update(&x, y_out), Err(Reject::Outlier));
        assert_eq!(state_bits(&gated), bits);
        assert_eq!(gated.rejects(), rejects + 1);
        // 4 standard deviations: accepted.
        let y_in = p.mean + 4.0 * sd;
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
        let mut gp = Sogp::<8, 1, f64>::new(c).expect("valid config");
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
        let mut gp = Sogp::<8, 1, f64>::new(c).expect("valid config");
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
        let mut gp = Sogp::<8, 1, f64>::new(c).expect("valid config");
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
        let mut small = Sogp::<6, 1, f64>::new(c).expect("valid config");
        let mut twin = Sogp::<7, 1, f64>::new(c).expect("valid config");
        let xd = [-2.4f32, -1.5, -0.6, 0.3, 1.2, 2.1, 0.75];
        let yd = [0.9f32, -0.8, 0.02, 1.1, -1.0, 0.7, 0.6];
        for (&x, &y) in xd.iter().zip(&yd) {
            assert_eq!(twin.update(&[x], y), Ok(Update::Added));
        }
        for (&x, &y) in xd.iter().zip(&yd).take(6) {
            assert_eq!(small.update(&[x], y), Ok(Update::Added));
        }
        // The twin's lowest score |α_i|/Q_ii (3.7a) picks the deleted vector.
        let score = |i: usize| twin.alpha[i].abs() / twin.qdiag[i];
        let (_, twin_c) = dense_q_c(&twin);
        let j = (0..7).min_by(|&a, &b| score(a).total_cmp(&score(b))).unwrap_or(0);
        assert!(j < 6, "test data should delete an old vector, got {j}");
        assert_eq!(small.update(&[xd[6]], yd[6]), Ok(Update::AddedAndDeleted { deleted: j }));
        let h = small.health();
        assert!(h.min_l_diag > 0.0 && h.chol_err < 1e-12 && h.qdiag_err < 1e-9, "{h:?}");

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
                + (0..7).map(|a| (0..7).map(|b| kt[a] * twin_c[a][b] * kt[b]).sum::<f64>()).sum::<f64>();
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
        let mut gp = Sogp::<4, 1, f64>::new(c).expect("valid config");
        for (&x, &y) in [-2.0f32, -0.7, 0.6, 1.9].iter().zip(&[1.0f32, -1.0, 1.0, -1.0]) {
            assert_eq!(gp.update(&[x], y), Ok(Update::Added));
        }
        let x = [3.5f32];
        let y = gp.predict(&x).expect("finite").mean as f32; // zero residual: score ≈ 0
        let bv = gp.bv;
        let (ldiag, qdiag) = (gp.ldiag, gp.qdiag);
        assert_eq!(gp.update(&x, y), Ok(Update::AddedAndDeleted { deleted: 4 }));
        assert_eq!(gp.len(), 4);
        assert_eq!(gp.bv.map(|r| r.map(f64::to_bits)), bv.map(|r| r.map(f64::to_bits)));
        assert_eq!(gp.ldiag.map(f64::to_bits), ldiag.map(f64::to_bits), "L unchanged");
        assert_eq!(gp.qdiag.map(f64::to_bits), qdiag.map(f64::to_bits), "diag Q unchanged");
        let h = gp.health();
        assert!(h.min_l_diag > 0.0 && h.chol_err < 1e-12 && h.qdiag_err < 1e-9, "{h:?}");
    }

    #[test]
    fn corrupted_state_is_reset_with_numerical_reject() {
        let mut gp = Sogp::<8, 1>::new(cfg_1d(1e-3)).expect("valid config");
        for x in [-1.0f32, 0.0, 1.0] {
            gp.update(&[x], x).expect("accepted");
        }
        gp.alpha[1] = f32::NAN;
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
