//! Step-response and tracking metrics of the paper's Tables 2 and 4: equation sheet
//! (`shared/notes/math.md`) §4.1, definitions (4.1)–(4.5).
//!
//! In: one axis of a run (x, y or altitude h = −z, so that the paper's Z values are positive),
//! sampled at a fixed period: time `t_s` \[s\], measured `y` and commanded `r` in the same units
//! (m for the paper's axes). Out: [`AxisMetrics`].
//!
//! # The paper's "RMS" is the RMS of the signal, not of the error
//!
//! (4.1) is `sqrt((1/N) Σ y_k²)` of the measured position itself. A 5 m pulse held 7 s in a 16 s
//! run has a reference RMS of `5 sqrt(7/16) = 3.307`, and the paper reports 3.10–3.38; the IBS Z
//! run, which never reached its target, has the *lowest* value (2.286), impossible for an error
//! RMS (sheet §4.1). A slower or biased response therefore has a lower "RMS", and the paper's
//! "lower RMS = better tracking" does not hold. [`AxisMetrics::error_rms_m`] (4.2) and
//! [`AxisMetrics::iae_m_s`] are reported beside it and are the tracking measures.
//!
//! # Conventions
//!
//! * **Sampling.** `t_s` must increase by a fixed period `h = (t_{N−1} − t_0)/(N − 1)`, every
//!   step within [`SAMPLE_PERIOD_REL_TOL`] of `h` (this catches dropped or repeated samples).
//!   Each sample stands for one period, so a run of N samples covers `N h` (16 s at 100 Hz is
//!   1600 samples, t = 0 … 15.99 s): RMS values are plain means over the N samples and the IAE is
//!   the left-rectangle rule `h Σ_k |r_k − y_k|`.
//! * **Step window.** The step metrics use the samples of `[t_on, t_off)`, each bound snapped to
//!   the nearest sample (half a period of tolerance), so that a logged 0.999 999 999 s counts as
//!   the 1 s step sample. Rise and settling times are measured from the first window sample.
//! * **Direction.** With `A = target − y0`, every step metric is computed from the progress
//!   `p = (y − y0)/A` and the normalised error `e = (y − target)/A`. Overshoot is "beyond the
//!   target in the direction of A" and a negative step mirrors a positive one bit for bit.
//! * **Commanded target.** Overshoot, undershoot and settling are against the commanded
//!   [`StepWindow::target`], not the final value, and are signed (sheet (4.3): Table 4 has
//!   negative overshoots). For a prefiltered reference (the spraying case, sheet §4.3) the
//!   caller passes the raw waypoint as the target.
//! * **Crossing times** (t_10, t_90, t_98) are the first window sample with `p ≥ level`, linearly
//!   interpolated with the sample before it; a level already reached at the first window sample
//!   is crossed at that sample.
//! * **No panics, no NaN.** Every function returns a [`MetricsError`] for empty or mismatched
//!   slices, non-finite inputs, irregular sampling or a degenerate step; every returned number is
//!   finite.

use core::fmt;

use serde::Serialize;

/// Lower rise-time level, as a fraction of the step amplitude |A| (sheet (4.5)).
pub const RISE_LO_FRAC: f64 = 0.1;
/// Upper rise-time level, as a fraction of |A| (sheet (4.5)).
pub const RISE_HI_FRAC: f64 = 0.9;
/// Level whose first crossing t_98 opens the undershoot window, as a fraction of |A| (sheet (4.4)).
pub const UNDERSHOOT_ENTRY_FRAC: f64 = 0.98;
/// Settling band half-width around the commanded target, as a fraction of |A|.
pub const SETTLING_BAND_FRAC: f64 = 0.02;
/// Largest relative deviation of one sampling step from the mean period. Loose enough for f32
/// time stamps of long runs (ulp(64 s) / 10 ms ≈ 8e-4), tight enough to catch a dropped sample.
pub const SAMPLE_PERIOD_REL_TOL: f64 = 0.01;

/// One axis's signal over a run, sampled at a fixed period: time `t_s` \[s\], measured `y` and
/// reference `r` (the raw commanded value, in the units of `y`).
#[derive(Clone, Copy, Debug)]
pub struct AxisTrace<'a> {
    /// Sample times \[s\], increasing by a fixed period.
    pub t_s: &'a [f64],
    /// Measured signal (m for the paper's axes; altitude as h = −z).
    pub y: &'a [f64],
    /// Commanded reference, same units as `y`.
    pub r: &'a [f64],
}

/// The window of the first commanded transition: from `y0` to `target`, commanded at `t_on_s`,
/// held until `t_off_s` (exclusive). The step amplitude is `A = target − y0`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StepWindow {
    /// Time the transition is commanded \[s\].
    pub t_on_s: f64,
    /// Time the hold ends \[s\], exclusive; `f64::INFINITY` means "to the end of the run".
    pub t_off_s: f64,
    /// Start value of the step (units of `y`).
    pub y0: f64,
    /// Commanded target (units of `y`); for a prefiltered reference, the raw waypoint.
    pub target: f64,
}

impl StepWindow {
    /// Step amplitude `A = target − y0` (signed).
    pub fn amplitude(&self) -> f64 {
        self.target - self.y0
    }
}

/// Metrics of one axis over one run (sheet §4.1). Field units are those of the trace: m and
/// m·s for the paper's axes, s for times, % of |A| for the percentages.
#[derive(Serialize, Clone, Debug, PartialEq)]
pub struct AxisMetrics {
    /// (4.1) RMS of the measured signal itself over the whole run: the paper's "RMS". Not a
    /// tracking error; see the module docs.
    pub rms_m: f64,
    /// (4.2) RMS of `r − y` over the whole run.
    pub error_rms_m: f64,
    /// Integral of `|r − y|` over the whole run, left-rectangle rule `h Σ_k |r_k − y_k|` with the
    /// sample period `h`.
    pub iae_m_s: f64,
    /// (4.3) `100 max_{[t_on,t_off)} (y − target)/A`: signed, negative when the peak stays short
    /// of the commanded target. `None` without a step window.
    pub overshoot_pct: Option<f64>,
    /// (4.4) `100 max_{[t_98,t_off)} (target − y)/A`, t_98 the first crossing of
    /// `y0 + 0.98 A`. For a response that does not dip back this is the entry sample itself
    /// (≈ 2 %). `None` (the paper's "—") if 98 % is never reached, or without a step window.
    pub undershoot_pct: Option<f64>,
    /// (4.5) `t_90 − t_10` \[s\], first crossings of `y0 + 0.1 A` and `y0 + 0.9 A`. `None` if
    /// 90 % is never reached, or without a step window.
    pub rise_time_s: Option<f64>,
    /// Time \[s\] from t_on until y enters, and then stays within, `target ± 0.02 |A|` up to
    /// t_off (entry interpolated between samples; 0 if it is within the band from the first
    /// window sample). `None` if the last window sample is outside the band, or without a step
    /// window.
    pub settling_time_s: Option<f64>,
    /// Time \[s\] from t_on until `|y − target| ≤` [`ARRIVAL_POS_TOL_M`] *and* the payload swing
    /// α ≤ [`ARRIVAL_SWING_MAX_RAD`] for every remaining sample of the hold `[t_on, t_off)` (see
    /// [`arrival_time`]). `None` if that never happens, or without a step window. The swing is
    /// not part of an [`AxisTrace`]: [`axis_metrics`] leaves this `None` and the runner fills it,
    /// ending the hold early at the next change of the raw waypoint on any axis.
    pub arrival_s: Option<f64>,
}

/// Why a metric could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MetricsError {
    /// [`rms`] of an empty slice.
    Empty,
    /// `t_s`, `y` and `r` have different lengths.
    LengthMismatch {
        /// Length of `t_s`.
        t: usize,
        /// Length of `y`.
        y: usize,
        /// Length of `r`.
        r: usize,
    },
    /// Fewer than two samples: the sample period is undefined.
    TooFewSamples {
        /// Number of samples given.
        n: usize,
    },
    /// A NaN or infinite input value.
    NonFinite {
        /// Which input: `"t_s"`, `"y"`, `"r"` or `"xs"`.
        signal: &'static str,
        /// Index of the first offending sample.
        index: usize,
    },
    /// `t_s` does not increase by a fixed period: the step into sample `index` is not within
    /// [`SAMPLE_PERIOD_REL_TOL`] of the mean period (or the mean period is not positive).
    IrregularSampling {
        /// Index of the first sample whose step is off.
        index: usize,
    },
    /// A step window with non-finite fields (only `t_off_s` may be `+∞`) or `t_off_s ≤ t_on_s`.
    InvalidStep,
    /// A step window with `target == y0` (or |A| below the smallest normal f64).
    ZeroAmplitude,
    /// No sample falls in the step window `[t_on, t_off)`.
    EmptyWindow,
    /// A detection tolerance that is negative or not finite.
    InvalidTolerance,
    /// A result overflowed f64 (inputs near f64::MAX, or |A| tiny against the signal).
    Overflow,
}

impl fmt::Display for MetricsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "RMS of an empty slice"),
            Self::LengthMismatch { t, y, r } => {
                write!(f, "trace lengths differ: t_s {t}, y {y}, r {r}")
            }
            Self::TooFewSamples { n } => {
                write!(f, "{n} sample(s): at least 2 are needed for a sample period")
            }
            Self::NonFinite { signal, index } => {
                write!(f, "non-finite value in {signal} at index {index}")
            }
            Self::IrregularSampling { index } => {
                write!(f, "t_s does not increase by a fixed period (step into index {index})")
            }
            Self::InvalidStep => write!(f, "step window is not finite or has t_off <= t_on"),
            Self::ZeroAmplitude => write!(f, "step window has zero amplitude (target == y0)"),
            Self::EmptyWindow => write!(f, "no sample falls in the step window [t_on, t_off)"),
            Self::InvalidTolerance => write!(f, "tolerance must be finite and non-negative"),
            Self::Overflow => write!(f, "a metric overflowed f64"),
        }
    }
}

impl std::error::Error for MetricsError {}

/// Root mean square `sqrt((1/N) Σ x_k²)` of a slice: sheet (4.1) applied to any signal.
///
/// Scaled by `max |x_k|` so that large values cannot overflow the sum of squares; a constant
/// slice gives `|c|` exactly.
pub fn rms(xs: &[f64]) -> Result<f64, MetricsError> {
    if xs.is_empty() {
        return Err(MetricsError::Empty);
    }
    if let Some(index) = xs.iter().position(|x| !x.is_finite()) {
        return Err(MetricsError::NonFinite { signal: "xs", index });
    }
    Ok(rms_of_finite(xs.iter().copied(), xs.len()))
}

/// RMS of `n ≥ 1` finite values given as a re-iterable iterator (two passes: scale, then sum).
fn rms_of_finite<I: Iterator<Item = f64> + Clone>(xs: I, n: usize) -> f64 {
    let scale = xs.clone().fold(0.0_f64, |m, x| m.max(x.abs()));
    if scale == 0.0 {
        return 0.0;
    }
    let sum_sq: f64 = xs.map(|x| (x / scale) * (x / scale)).sum();
    (sum_sq / n as f64).sqrt() * scale
}

/// Checks a trace (equal lengths, ≥ 2 samples, finite, fixed period) and returns its sample
/// period `h` \[s\].
fn sample_period_s(trace: &AxisTrace) -> Result<f64, MetricsError> {
    let n = trace.t_s.len();
    if trace.y.len() != n || trace.r.len() != n {
        return Err(MetricsError::LengthMismatch { t: n, y: trace.y.len(), r: trace.r.len() });
    }
    if n < 2 {
        return Err(MetricsError::TooFewSamples { n });
    }
    for (signal, xs) in [("t_s", trace.t_s), ("y", trace.y), ("r", trace.r)] {
        if let Some(index) = xs.iter().position(|x| !x.is_finite()) {
            return Err(MetricsError::NonFinite { signal, index });
        }
    }
    let (t_first, t_last) = (trace.t_s[0], trace.t_s[n - 1]);
    let h = (t_last - t_first) / (n - 1) as f64;
    if !(h.is_finite() && h > 0.0) {
        return Err(MetricsError::IrregularSampling { index: 1 });
    }
    let tol = SAMPLE_PERIOD_REL_TOL * h;
    // Finite t_s and h: a step that overflows gives +inf here, never NaN.
    if let Some(i) = trace.t_s.windows(2).position(|w| (w[1] - w[0] - h).abs() > tol) {
        return Err(MetricsError::IrregularSampling { index: i + 1 });
    }
    Ok(h)
}

/// Metrics of one axis over one run: (4.1), (4.2) and the IAE over the whole trace, and, when a
/// step window is given, (4.3)–(4.5) and the settling time over that window. `step = None`
/// (axis not commanded to move) leaves the step-based fields `None`.
///
/// See the module docs for the sampling, window and direction conventions.
pub fn axis_metrics(trace: &AxisTrace, step: Option<&StepWindow>) -> Result<AxisMetrics, MetricsError> {
    let h = sample_period_s(trace)?;
    let n = trace.y.len();
    let rms_m = rms_of_finite(trace.y.iter().copied(), n);

    let err = trace.r.iter().zip(trace.y).map(|(r, y)| r - y);
    if err.clone().any(|e| !e.is_finite()) {
        return Err(MetricsError::Overflow);
    }
    let error_rms_m = rms_of_finite(err.clone(), n);
    let iae_m_s = h * err.map(f64::abs).sum::<f64>();

    let s = match step {
        Some(w) => step_metrics(trace, h, w)?,
        None => StepMetrics::default(),
    };
    let m = AxisMetrics {
        rms_m,
        error_rms_m,
        iae_m_s,
        overshoot_pct: s.overshoot_pct,
        undershoot_pct: s.undershoot_pct,
        rise_time_s: s.rise_time_s,
        settling_time_s: s.settling_time_s,
        arrival_s: None,
    };
    let all_finite = [m.rms_m, m.error_rms_m, m.iae_m_s]
        .into_iter()
        .chain(m.overshoot_pct)
        .chain(m.undershoot_pct)
        .chain(m.rise_time_s)
        .chain(m.settling_time_s)
        .all(f64::is_finite);
    if all_finite { Ok(m) } else { Err(MetricsError::Overflow) }
}

#[derive(Default)]
struct StepMetrics {
    overshoot_pct: Option<f64>,
    undershoot_pct: Option<f64>,
    rise_time_s: Option<f64>,
    settling_time_s: Option<f64>,
}

fn step_metrics(trace: &AxisTrace, h: f64, w: &StepWindow) -> Result<StepMetrics, MetricsError> {
    let finite = w.t_on_s.is_finite() && w.y0.is_finite() && w.target.is_finite();
    let t_off_ok = w.t_off_s.is_finite() || w.t_off_s == f64::INFINITY;
    if !(finite && t_off_ok && w.t_off_s > w.t_on_s) {
        return Err(MetricsError::InvalidStep);
    }
    let a = w.amplitude();
    if !a.is_finite() {
        return Err(MetricsError::Overflow);
    }
    if a.abs() < f64::MIN_POSITIVE {
        return Err(MetricsError::ZeroAmplitude);
    }

    // Snap both bounds to the nearest sample; t_s is strictly increasing (checked).
    let half = 0.5 * h;
    let k_on = trace.t_s.partition_point(|&t| t < w.t_on_s - half);
    let k_end = if w.t_off_s == f64::INFINITY {
        trace.t_s.len()
    } else {
        trace.t_s.partition_point(|&t| t < w.t_off_s - half)
    };
    if k_end <= k_on {
        return Err(MetricsError::EmptyWindow);
    }
    let ts = &trace.t_s[k_on..k_end];
    let ys = &trace.y[k_on..k_end];
    // Progress p and normalised error e (see module docs): dividing by the signed A makes every
    // metric direction-free, and a mirrored trace gives bit-identical p and e.
    let progress = |y: f64| (y - w.y0) / a;
    let norm_err = |y: f64| (y - w.target) / a;

    // (4.3)
    let overshoot_pct = ys.iter().map(|&y| norm_err(y)).fold(f64::NEG_INFINITY, f64::max) * 100.0;

    // (4.5)
    let t_10 = first_crossing(ts, ys, progress, RISE_LO_FRAC);
    let t_90 = first_crossing(ts, ys, progress, RISE_HI_FRAC);
    let rise_time_s = t_10.zip(t_90).map(|(lo, hi)| hi - lo);

    // (4.4): the window [t_98, t_off) starts at the first sample at or past 98 %, the entry
    // sample itself, so a non-oscillating response gives ≈ 2 %.
    let undershoot_pct = ys
        .iter()
        .position(|&y| progress(y) >= UNDERSHOOT_ENTRY_FRAC)
        .map(|k98| ys[k98..].iter().map(|&y| -norm_err(y)).fold(f64::NEG_INFINITY, f64::max) * 100.0);

    // Settling: after the last sample outside the band, y enters it between that sample and
    // the next one, crossing the band edge on the side it came from.
    let outside = |y: f64| norm_err(y).abs() > SETTLING_BAND_FRAC;
    let settling_time_s = match ys.iter().rposition(|&y| outside(y)) {
        None => Some(0.0),
        Some(j) if j + 1 == ys.len() => None,
        Some(j) => {
            let (e_a, e_b) = (norm_err(ys[j]), norm_err(ys[j + 1]));
            let edge = SETTLING_BAND_FRAC.copysign(e_a);
            Some(interpolate(ts[j], ts[j + 1], e_a, e_b, edge) - ts[0])
        }
    };

    Ok(StepMetrics { overshoot_pct: Some(overshoot_pct), undershoot_pct, rise_time_s, settling_time_s })
}

/// First time `value(y) ≥ level` in the window, interpolated linearly with the sample before;
/// the first sample's time if the level is already reached there.
fn first_crossing(ts: &[f64], ys: &[f64], value: impl Fn(f64) -> f64, level: f64) -> Option<f64> {
    let k = ys.iter().position(|&y| value(y) >= level)?;
    if k == 0 {
        return ts.first().copied();
    }
    Some(interpolate(ts[k - 1], ts[k], value(ys[k - 1]), value(ys[k]), level))
}

/// Time at which the line through `(t_a, v_a)` and `(t_b, v_b)` reaches `level`, clamped to
/// `[t_a, t_b]`; `t_b` if the slope overflows.
fn interpolate(t_a: f64, t_b: f64, v_a: f64, v_b: f64, level: f64) -> f64 {
    let frac = (level - v_a) / (v_b - v_a);
    let frac = if frac.is_finite() { frac.clamp(0.0, 1.0) } else { 1.0 };
    t_a + frac * (t_b - t_a)
}

/// Detects the first transition of a raw (piecewise-constant) reference: the first sample
/// `k_on` where `|r_k − r_0| > tol` starts it, with `t_on = t_{k_on}`, `target = r_{k_on}` and
/// `y0 = r_0`; it is held until the first later sample with `|r_k − target| > tol`
/// (`t_off` = that sample's time), or to the end of the run (`t_off = t_{N−1} + h`).
/// Returns `Ok(None)` if `r` never leaves `r_0 ± tol`.
///
/// `y0` is the *commanded* start, so A is the commanded amplitude (5 m in the step scenarios)
/// even when the vehicle has sagged before t_on (payload runs, sheet §4.2). For a prefiltered
/// reference, which changes on every sample, build the [`StepWindow`] from the waypoint
/// schedule instead, with the raw waypoint as the target (sheet §4.3).
pub fn first_step(trace: &AxisTrace, tol: f64) -> Result<Option<StepWindow>, MetricsError> {
    if !(tol.is_finite() && tol >= 0.0) {
        return Err(MetricsError::InvalidTolerance);
    }
    let h = sample_period_s(trace)?;
    let (t, r) = (trace.t_s, trace.r);
    let r0 = r[0];
    let Some(k_on) = r.iter().position(|&x| (x - r0).abs() > tol) else {
        return Ok(None);
    };
    let target = r[k_on];
    let t_off_s = match r[k_on..].iter().position(|&x| (x - target).abs() > tol) {
        Some(j) => t[k_on + j],
        None => t[t.len() - 1] + h,
    };
    Ok(Some(StepWindow { t_on_s: t[k_on], t_off_s, y0: r0, target }))
}

/// Length of the end-of-run window of the residual swing and of the attitude oscillation \[s\]
/// (`notes/swing.md`, "Measuring it honestly": a planar swing passes the vertical twice per
/// period, so one sample says nothing; the largest value over the last 2 s does).
pub const RESIDUAL_WINDOW_S: f64 = 2.0;
/// Arrival: half-width of the position band around the commanded target \[m\].
pub const ARRIVAL_POS_TOL_M: f64 = 0.1;
/// Arrival: largest payload swing α \[rad\] (2°).
pub const ARRIVAL_SWING_MAX_RAD: f64 = 2.0 * core::f64::consts::PI / 180.0;

/// Index of the first sample of the last `window_s` of a run. Each sample stands for one period
/// `h` (module docs), so the run covers `[t_0, t_{N−1} + h)` and the window is the samples with
/// `t_k ≥ t_{N−1} + h − window_s`, snapped by half a period: the last 2 s of a 100 Hz run are its
/// last 200 samples. Fewer than two samples: the window is all of them.
pub fn tail_start(t_s: &[f64], window_s: f64) -> usize {
    let n = t_s.len();
    if n < 2 {
        return 0;
    }
    let h = (t_s[n - 1] - t_s[0]) / (n - 1) as f64;
    let from = t_s[n - 1] + h - window_s - 0.5 * h;
    t_s.partition_point(|&t| t < from)
}

/// The swing over the last `window_s` of the run: the largest angle between the cable's
/// direction and the centre of its motion over that window \[rad\], and the centre's angle
/// from the vertical \[rad\]. The centre is the midpoint of the extremes of the cable's North
/// and East components (a mean would be biased by a window that is not a whole number of
/// periods). In still air the centre is vertical and the first is the largest α; in wind the
/// payload's drag holds the cable at a steady angle, which is not swing. NaN if a value is not
/// finite, `None` for no samples.
pub fn tail_swing(t_s: &[f64], alpha_rad: &[f64], beta_rad: &[f64], window_s: f64) -> Option<(f64, f64)> {
    let k = tail_start(t_s, window_s);
    let a = alpha_rad.get(k..)?;
    let b = beta_rad.get(k..)?;
    if a.is_empty() || a.len() != b.len() {
        return None;
    }
    if a.iter().chain(b.iter()).any(|x| !x.is_finite()) {
        return Some((f64::NAN, f64::NAN));
    }
    let q = |(al, be): (&f64, &f64)| [al.sin() * be.cos(), al.sin() * be.sin(), al.cos()];
    let mid = |i: usize| {
        let (lo, hi) = a
            .iter()
            .zip(b.iter())
            .map(q)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v[i]), hi.max(v[i])));
        0.5 * (lo + hi)
    };
    let (cn, ce) = (mid(0), mid(1));
    let cd = (1.0 - cn * cn - ce * ce).max(0.0).sqrt();
    let dev = a
        .iter()
        .zip(b.iter())
        .map(q)
        .map(|v| (v[0] * cn + v[1] * ce + v[2] * cd).clamp(-1.0, 1.0).acos())
        .fold(0.0, f64::max);
    Some((dev, cd.clamp(-1.0, 1.0).acos()))
}

/// Largest value of `xs` over the last `window_s` of the run (see [`tail_start`]); NaN if a value
/// there is not finite (a diverged run must not read as a small one), `None` for no samples.
pub fn tail_max(t_s: &[f64], xs: &[f64], window_s: f64) -> Option<f64> {
    let tail = xs.get(tail_start(t_s, window_s)..)?;
    if tail.is_empty() {
        return None;
    }
    if tail.iter().any(|x| !x.is_finite()) {
        return Some(f64::NAN);
    }
    Some(tail.iter().copied().fold(f64::NEG_INFINITY, f64::max))
}

/// Peak-to-peak `max − min` of `xs` over the last `window_s` of the run; NaN if a value there is
/// not finite, `None` for no samples.
pub fn tail_peak_to_peak(t_s: &[f64], xs: &[f64], window_s: f64) -> Option<f64> {
    let tail = xs.get(tail_start(t_s, window_s)..)?;
    let hi = tail_max(t_s, xs, window_s)?;
    let lo = tail.iter().copied().fold(f64::INFINITY, f64::min);
    Some(hi - lo)
}

/// Arrival time of one commanded axis: the time from `w.t_on_s` to the first sample of the
/// window `[t_on, t_off)` (bounds snapped as in [`axis_metrics`]) from which on, to the end of
/// the window, every sample has `|y − target| ≤ pos_tol` and `swing_rad ≤ swing_tol_rad`
/// ("arrived" = in position *and* the payload calm, for the rest of the hold). 0 if that holds
/// from the first window sample; `None` if the last window sample breaks it, a value is not
/// finite, the window is empty or the inputs are inconsistent. Sample resolution, no
/// interpolation: the result is late by less than one period.
pub fn arrival_time(
    t_s: &[f64],
    y: &[f64],
    swing_rad: &[f64],
    w: &StepWindow,
    pos_tol: f64,
    swing_tol_rad: f64,
) -> Option<f64> {
    let n = t_s.len();
    if y.len() != n || swing_rad.len() != n || n < 2 || !w.t_on_s.is_finite() || !w.target.is_finite() {
        return None;
    }
    let h = (t_s[n - 1] - t_s[0]) / (n - 1) as f64;
    let half = 0.5 * h;
    let k_on = t_s.partition_point(|&t| t < w.t_on_s - half);
    let k_end = if w.t_off_s == f64::INFINITY { n } else { t_s.partition_point(|&t| t < w.t_off_s - half) };
    if k_end <= k_on {
        return None;
    }
    // NaN compares false: a non-finite sample counts as "not arrived".
    let ok = |k: usize| (y[k] - w.target).abs() <= pos_tol && swing_rad[k] <= swing_tol_rad;
    match (k_on..k_end).rev().find(|&k| !ok(k)) {
        None => Some((t_s[k_on] - w.t_on_s).max(0.0)),
        Some(j) if j + 1 == k_end => None,
        Some(j) => Some(t_s[j + 1] - w.t_on_s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const RATE_HZ: f64 = 100.0;
    const FAST_RATE_HZ: f64 = 1000.0;
    /// Validation-scenario timing (sheet §4.2): 5 m on [1, 8) s, run to 16 s.
    const PULSE_M: f64 = 5.0;
    const T_ON_S: f64 = 1.0;
    const T_OFF_S: f64 = 8.0;
    const T_END_S: f64 = 16.0;

    /// Sample times `k / rate`, k = 0 … N − 1, covering `[0, t_end)`.
    fn times(rate_hz: f64, t_end_s: f64) -> Vec<f64> {
        let n = (t_end_s * rate_hz).round() as usize;
        (0..n).map(|k| k as f64 / rate_hz).collect()
    }

    /// Index of the sample at time `t_s` on a grid of `rate_hz`.
    fn idx(t_s: f64, rate_hz: f64) -> usize {
        (t_s * rate_hz).round() as usize
    }

    /// First-order unit step response `1 − e^{−t/τ}` (0 for t < 0).
    fn first_order(t: f64, tau: f64) -> f64 {
        if t < 0.0 { 0.0 } else { 1.0 - (-t / tau).exp() }
    }

    /// Second-order underdamped unit step response (0 for t < 0).
    fn second_order(t: f64, zeta: f64, wn: f64) -> f64 {
        if t < 0.0 {
            return 0.0;
        }
        let root = (1.0 - zeta * zeta).sqrt();
        let wd = wn * root;
        1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta / root * (wd * t).sin())
    }

    /// Critically damped second-order unit step response `1 − (1 + ω t) e^{−ω t}`.
    fn critically_damped(t: f64, wn: f64) -> f64 {
        if t < 0.0 { 0.0 } else { 1.0 - (1.0 + wn * t) * (-wn * t).exp() }
    }

    /// Root of `f(t) = level` on \[lo, hi\] for f increasing there, by bisection.
    fn bisect(f: impl Fn(f64) -> f64, level: f64, mut lo: f64, mut hi: f64) -> f64 {
        assert!(f(lo) < level && f(hi) >= level, "bracket");
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) < level { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    }

    fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
        assert!(
            (got - want).abs() <= tol,
            "{what}: got {got}, want {want} ± {tol} (off by {})",
            (got - want).abs()
        );
    }

    const ZETA: f64 = 0.5;
    const WN_RAD_S: f64 = 2.0;
    const TAU_S: f64 = 0.8;

    /// A pulse of `amp` from `y0` on [T_ON_S, T_OFF_S) tracked by the unit response `unit`
    /// (superposition of the up and down steps), sampled at `rate_hz` to T_END_S.
    struct Pulse {
        t: Vec<f64>,
        y: Vec<f64>,
        r: Vec<f64>,
        step: StepWindow,
    }

    fn pulse(rate_hz: f64, y0: f64, amp: f64, unit: impl Fn(f64) -> f64) -> Pulse {
        let t = times(rate_hz, T_END_S);
        let (k_on, k_off) = (idx(T_ON_S, rate_hz), idx(T_OFF_S, rate_hz));
        let r = (0..t.len()).map(|k| if (k_on..k_off).contains(&k) { y0 + amp } else { y0 }).collect();
        let y = t.iter().map(|&tk| y0 + amp * (unit(tk - T_ON_S) - unit(tk - T_OFF_S))).collect();
        let step = StepWindow { t_on_s: T_ON_S, t_off_s: T_OFF_S, y0, target: y0 + amp };
        Pulse { t, y, r, step }
    }

    impl Pulse {
        fn trace(&self) -> AxisTrace<'_> {
            AxisTrace { t_s: &self.t, y: &self.y, r: &self.r }
        }
        fn metrics(&self) -> AxisMetrics {
            axis_metrics(&self.trace(), Some(&self.step)).expect("valid trace")
        }
    }

    fn so(t: f64) -> f64 {
        second_order(t, ZETA, WN_RAD_S)
    }

    #[test]
    fn rms_of_constant_is_its_magnitude() {
        for c in [3.25, -7.5, 0.0, 1e-300, -1e300] {
            assert_eq!(rms(&[c; 37]), Ok(c.abs()));
        }
    }

    #[test]
    fn rms_rejects_empty_and_non_finite() {
        assert_eq!(rms(&[]), Err(MetricsError::Empty));
        assert_eq!(rms(&[1.0, f64::NAN]), Err(MetricsError::NonFinite { signal: "xs", index: 1 }));
    }

    #[test]
    fn perfectly_tracked_pulse_has_signal_rms_5_sqrt_7_over_16_and_zero_error() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| if t < 0.0 { 0.0 } else { 1.0 });
        assert_eq!(p.y, p.r);
        let m = p.metrics();
        // 700 of 1600 samples at 5 m: exact up to rounding.
        assert_close(m.rms_m, PULSE_M * (7.0_f64 / 16.0).sqrt(), 1e-12, "RMS");
        assert_close(m.rms_m, 3.307, 5e-4, "RMS vs paper value");
        assert_eq!(m.error_rms_m, 0.0);
        assert_eq!(m.iae_m_s, 0.0);
        assert_eq!(m.overshoot_pct, Some(0.0));
        // Jumps from 0 to 100 % between the sample before t_on and t_on, but only the window
        // is searched: both crossings sit at the first window sample.
        assert_eq!(m.rise_time_s, Some(0.0));
        assert_eq!(m.undershoot_pct, Some(0.0));
        assert_eq!(m.settling_time_s, Some(0.0));
    }

    #[test]
    fn first_order_step_has_textbook_rise_settling_and_iae() {
        let t = times(RATE_HZ, T_END_S);
        let k_on = idx(T_ON_S, RATE_HZ);
        let r: Vec<f64> = (0..t.len()).map(|k| if k >= k_on { PULSE_M } else { 0.0 }).collect();
        let y: Vec<f64> = t.iter().map(|&tk| PULSE_M * first_order(tk - T_ON_S, TAU_S)).collect();
        let trace = AxisTrace { t_s: &t, y: &y, r: &r };
        let step = first_step(&trace, 1e-9).unwrap().expect("a step");
        assert_eq!((step.t_on_s, step.y0, step.target), (T_ON_S, 0.0, PULSE_M));
        assert_close(step.t_off_s, T_END_S, 1e-9, "held to the end: t_last + h");
        let m = axis_metrics(&trace, Some(&step)).unwrap();

        // Rise τ ln 9, settling τ ln 50; linear interpolation of an exponential over one
        // 10 ms sample is off by < y''h²/(8y') = h²/(8τ) ≈ 1.6e-5 s.
        let h = 1.0 / RATE_HZ;
        let interp_tol = h * h / (8.0 * TAU_S);
        assert_close(m.rise_time_s.unwrap(), TAU_S * 9.0_f64.ln(), 2.0 * interp_tol, "rise");
        assert_close(m.rise_time_s.unwrap(), 2.197 * TAU_S, 1e-3, "rise ≈ 2.197 τ");
        assert_close(m.settling_time_s.unwrap(), TAU_S * 50.0_f64.ln(), interp_tol, "settling");

        // Overshoot: never beyond the target; the signed value is the last sample's shortfall,
        // −100 e^{−(t_last − t_on)/τ} ≈ −7e-7 %.
        let y_last = *y.last().unwrap();
        let os = m.overshoot_pct.unwrap();
        assert_close(os, 100.0 * (y_last - PULSE_M) / PULSE_M, 1e-15, "overshoot");
        let t_last = *t.last().unwrap();
        assert_close(os, -100.0 * (-(t_last - T_ON_S) / TAU_S).exp(), 1e-12, "overshoot");
        assert!(os < 0.0 && os > -1e-5);

        // Undershoot (4.4): the entry sample, first k with 1 − q^j ≥ 0.98, j = k − k_on.
        let k98 =
            (k_on..t.len()).find(|&k| first_order(t[k] - T_ON_S, TAU_S) >= UNDERSHOOT_ENTRY_FRAC).unwrap();
        let y98 = y[k98];
        let us = m.undershoot_pct.unwrap();
        assert_close(us, 100.0 * (PULSE_M - y98) / PULSE_M, 1e-12, "undershoot");
        assert!(us <= 2.0 && us > 2.0 * (-h / TAU_S).exp(), "undershoot {us}");

        // IAE: left-rectangle geometric sum h A Σ q^j, and ≈ A τ (+ A h / 2 rectangle bias).
        let q = (-h / TAU_S).exp();
        let n_after = (t.len() - k_on) as i32;
        let iae_rect = h * PULSE_M * (1.0 - q.powi(n_after)) / (1.0 - q);
        assert_close(m.iae_m_s, iae_rect, 1e-9, "IAE rectangle rule");
        assert_close(m.iae_m_s, PULSE_M * TAU_S, PULSE_M * h, "IAE ≈ A τ");
    }

    #[test]
    fn underdamped_step_matches_closed_form_overshoot_undershoot_and_rise() {
        let p = pulse(FAST_RATE_HZ, 0.0, PULSE_M, so);
        let m = p.metrics();
        let root = (1.0 - ZETA * ZETA).sqrt();
        let wd = WN_RAD_S * root;

        let os_want = 100.0 * (-std::f64::consts::PI * ZETA / root).exp();
        assert_close(os_want, 16.3, 0.01, "closed form 16.3 %");
        assert_close(m.overshoot_pct.unwrap(), os_want, 1e-4, "overshoot");

        // First dip after t_98: the minimum at t = 2π/ω_d.
        let us_want = 100.0 * (-2.0 * std::f64::consts::PI * ZETA / root).exp();
        assert_close(us_want, 100.0 * (1.0 - so(2.0 * std::f64::consts::PI / wd)), 1e-9, "dip");
        assert_close(m.undershoot_pct.unwrap(), us_want, 1e-4, "undershoot");

        // Rise against the exact crossings of the closed form (monotone up to the first peak).
        let t_peak = std::f64::consts::PI / wd;
        let t10 = bisect(so, RISE_LO_FRAC, 0.0, t_peak);
        let t90 = bisect(so, RISE_HI_FRAC, 0.0, t_peak);
        assert_close(m.rise_time_s.unwrap(), t90 - t10, 1e-6, "rise");

        // Settling: the last entry into ±2 % is on the way up from the 2.66 % dip, before the
        // next peak at 3π/ω_d (0.43 %, inside the band).
        let t_set = bisect(so, 1.0 - SETTLING_BAND_FRAC, 2.0 * t_peak, 3.0 * t_peak);
        assert_close(m.settling_time_s.unwrap(), t_set, 1e-6, "settling");
    }

    #[test]
    fn response_short_of_90_pct_has_no_rise_undershoot_or_settling() {
        let gain = 0.8; // biased: settles at 0.8 A
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| gain * first_order(t, TAU_S));
        let m = p.metrics();
        assert_eq!(m.rise_time_s, None);
        assert_eq!(m.undershoot_pct, None); // the paper's "—"
        assert_eq!(m.settling_time_s, None);
        // Signed against the commanded target: −20 %, less the unfinished rise at the last
        // window sample, 0.8 (1 − e^{−6.99/τ}) − 1.
        let t_last = T_OFF_S - 1.0 / RATE_HZ - T_ON_S;
        let want = 100.0 * (gain * first_order(t_last, TAU_S) - 1.0);
        assert_close(m.overshoot_pct.unwrap(), want, 1e-9, "biased overshoot");
        assert_close(m.overshoot_pct.unwrap(), -20.0, 0.02, "≈ −20 %");
        assert!(m.error_rms_m > 0.0 && m.rms_m < PULSE_M * (7.0_f64 / 16.0).sqrt());
    }

    #[test]
    fn response_short_of_98_pct_has_rise_but_no_undershoot() {
        let gain = 0.95;
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| gain * first_order(t, TAU_S));
        let m = p.metrics();
        // p = 0.95 (1 − e^{−t/τ}) ⇒ t_90 − t_10 = τ ln((1 − 0.1/0.95)/(1 − 0.9/0.95)) = τ ln 17.
        let h = 1.0 / RATE_HZ;
        assert_close(m.rise_time_s.unwrap(), TAU_S * 17.0_f64.ln(), h * h, "rise");
        assert_eq!(m.undershoot_pct, None);
        assert_eq!(m.settling_time_s, None);
        let t_last = T_OFF_S - h - T_ON_S;
        let want = 100.0 * (gain * first_order(t_last, TAU_S) - 1.0);
        assert_close(m.overshoot_pct.unwrap(), want, 1e-9, "overshoot");
        assert_close(m.overshoot_pct.unwrap(), -5.0, 0.02, "≈ −5 %");
    }

    #[test]
    fn oscillation_that_never_settles_has_no_settling_time() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| if t < 0.0 { 0.0 } else { 1.0 - (WN_RAD_S * t).cos() });
        let m = p.metrics();
        assert_eq!(m.settling_time_s, None);
        assert_close(m.overshoot_pct.unwrap(), 100.0, 1e-2, "undamped overshoot");
        assert_close(m.undershoot_pct.unwrap(), 100.0, 1e-2, "undamped undershoot");
    }

    #[test]
    fn negative_step_mirrors_positive_step_exactly() {
        let up = pulse(RATE_HZ, 1.5, PULSE_M, so);
        let down = pulse(RATE_HZ, -1.5, -PULSE_M, so);
        assert!(up.y.iter().zip(&down.y).all(|(a, b)| *a == -*b));
        assert_eq!(up.metrics(), down.metrics());
        let d = down.metrics();
        assert!(d.overshoot_pct.unwrap() > 16.0, "overshoot is beyond target along A");
    }

    #[test]
    fn axis_without_step_has_no_step_metrics() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, so);
        let m = axis_metrics(&p.trace(), None).unwrap();
        assert_eq!(
            (m.overshoot_pct, m.undershoot_pct, m.rise_time_s, m.settling_time_s),
            (None, None, None, None)
        );
        assert_eq!(m.rms_m, p.metrics().rms_m);
    }

    #[test]
    fn first_step_detects_pulse_window_and_target() {
        for amp in [PULSE_M, -PULSE_M] {
            let p = pulse(RATE_HZ, 0.0, amp, so);
            let w = first_step(&p.trace(), 1e-6).unwrap().expect("a step");
            assert_eq!(w, p.step);
        }
    }

    #[test]
    fn first_step_is_none_for_constant_reference() {
        let t = times(RATE_HZ, T_END_S);
        let r = vec![2.0; t.len()];
        let trace = AxisTrace { t_s: &t, y: &r, r: &r };
        assert_eq!(first_step(&trace, 0.0), Ok(None));
        assert_eq!(first_step(&trace, f64::NAN), Err(MetricsError::InvalidTolerance));
    }

    #[test]
    fn metrics_agree_between_100_hz_and_1_khz_sampling() {
        let slow = pulse(RATE_HZ, 0.0, PULSE_M, so).metrics();
        let fast = pulse(FAST_RATE_HZ, 0.0, PULSE_M, so).metrics();
        let h = 1.0 / RATE_HZ;
        assert_close(slow.rms_m, fast.rms_m, 1e-3, "rms");
        assert_close(slow.error_rms_m, fast.error_rms_m, 1e-2, "error rms");
        // The rectangle rule's bias is A h / 2 per jump of r (two jumps).
        assert_close(slow.iae_m_s, fast.iae_m_s, PULSE_M * h, "iae");
        let pairs = [
            (slow.overshoot_pct, fast.overshoot_pct, 1e-2, "overshoot"),
            (slow.undershoot_pct, fast.undershoot_pct, 1e-2, "undershoot"),
            (slow.rise_time_s, fast.rise_time_s, 1e-4, "rise"),
            (slow.settling_time_s, fast.settling_time_s, 1e-4, "settling"),
        ];
        for (s, f, tol, what) in pairs {
            assert_close(s.unwrap(), f.unwrap(), tol, what);
        }
    }

    #[test]
    fn prefiltered_reference_is_measured_against_the_raw_waypoint() {
        // Spraying-case style (sheet §4.3): r is the prefiltered waypoint, y tracks it
        // perfectly, and the window carries the raw waypoint as the target.
        let wn_prefilter = 1.2;
        let t = times(RATE_HZ, T_END_S);
        let r: Vec<f64> =
            t.iter().map(|&tk| PULSE_M * critically_damped(tk - T_ON_S, wn_prefilter)).collect();
        let trace = AxisTrace { t_s: &t, y: &r, r: &r };
        let step = StepWindow { t_on_s: T_ON_S, t_off_s: f64::INFINITY, y0: 0.0, target: PULSE_M };
        let m = axis_metrics(&trace, Some(&step)).unwrap();
        assert_eq!((m.error_rms_m, m.iae_m_s), (0.0, 0.0));
        let cd = |t: f64| critically_damped(t, wn_prefilter);
        let want = bisect(cd, RISE_HI_FRAC, 0.0, 10.0) - bisect(cd, RISE_LO_FRAC, 0.0, 10.0);
        assert_close(want, 2.8, 0.01, "sheet's 10–90 % ≈ 2.8 s");
        assert_close(m.rise_time_s.unwrap(), want, 1e-4, "rise");
        assert!(m.overshoot_pct.unwrap() <= 0.0);
    }

    #[test]
    fn window_bounds_snap_to_the_nearest_sample() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, so);
        let jitter = 1e-9;
        let shifted = StepWindow { t_on_s: T_ON_S + jitter, t_off_s: T_OFF_S - jitter, ..p.step };
        let m = axis_metrics(&p.trace(), Some(&shifted)).unwrap();
        assert_eq!(m, p.metrics());
    }

    #[test]
    fn bad_inputs_are_errors_not_panics() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, so);
        let tr = |t: &'static [f64], y: &'static [f64], r: &'static [f64]| AxisTrace { t_s: t, y, r };
        assert_eq!(axis_metrics(&tr(&[], &[], &[]), None), Err(MetricsError::TooFewSamples { n: 0 }));
        assert_eq!(
            axis_metrics(&tr(&[0.0, 1.0], &[0.0], &[0.0, 1.0]), None),
            Err(MetricsError::LengthMismatch { t: 2, y: 1, r: 2 })
        );
        assert_eq!(
            axis_metrics(&tr(&[0.0, 1.0], &[0.0, f64::INFINITY], &[0.0, 1.0]), None),
            Err(MetricsError::NonFinite { signal: "y", index: 1 })
        );
        // A dropped sample: 0, 1, …, 49, 51, …, 200 (the mean period is then 0.5 % long).
        let t_drop: Vec<f64> = (0..=200).filter(|&k| k != 50).map(f64::from).collect();
        let zeros = vec![0.0; t_drop.len()];
        let dropped = AxisTrace { t_s: &t_drop, y: &zeros, r: &zeros };
        assert_eq!(axis_metrics(&dropped, None), Err(MetricsError::IrregularSampling { index: 50 }));
        assert_eq!(
            axis_metrics(&tr(&[1.0, 1.0], &[0.0; 2], &[0.0; 2]), None),
            Err(MetricsError::IrregularSampling { index: 1 })
        );
        let step = |t_on_s, t_off_s, y0, target| StepWindow { t_on_s, t_off_s, y0, target };
        let cases = [
            (step(1.0, 1.0, 0.0, 5.0), MetricsError::InvalidStep),
            (step(f64::NAN, 8.0, 0.0, 5.0), MetricsError::InvalidStep),
            (step(1.0, 8.0, 0.0, f64::INFINITY), MetricsError::InvalidStep),
            (step(1.0, 8.0, 2.0, 2.0), MetricsError::ZeroAmplitude),
            (step(100.0, 200.0, 0.0, 5.0), MetricsError::EmptyWindow),
            (step(1.0, 8.0, -1e308, 1e308), MetricsError::Overflow),
        ];
        for (w, e) in cases {
            assert_eq!(axis_metrics(&p.trace(), Some(&w)), Err(e), "{w:?}");
        }
        assert!(!MetricsError::EmptyWindow.to_string().is_empty());
    }

    /// Decaying swing `α0 e^{−σ t} |cos ω t|` after `T_ON_S` (a planar pendulum released at its
    /// largest angle, seen as the angle from the vertical).
    fn decaying_swing(t: f64, alpha0: f64, sigma: f64, w: f64) -> f64 {
        let s = (t - T_ON_S).max(0.0);
        alpha0 * (-sigma * s).exp() * (w * s).cos().abs()
    }

    #[test]
    fn residual_swing_is_measured_about_the_steady_cable_angle() {
        // A 3° planar swing about a 20° steady deflection (a payload held out by wind drag).
        let t: Vec<f64> = (0..1000).map(|k| k as f64 * 0.01).collect();
        let w = 4.43;
        let (steady, amp) = (20f64.to_radians(), 3f64.to_radians());
        let alpha: Vec<f64> = t.iter().map(|t| steady + amp * (w * t).sin()).collect();
        let beta = vec![0.3; t.len()];
        let (dev, mean) = tail_swing(&t, &alpha, &beta, RESIDUAL_WINDOW_S).unwrap();
        assert_close(dev, amp, 2e-3, "swing about the mean");
        assert_close(mean, steady, 2e-3, "steady deflection");
        // Still air, a planar swing through the vertical (β flips by π): the amplitude.
        let alpha: Vec<f64> = t.iter().map(|t| (amp * (w * t).sin()).abs()).collect();
        let beta: Vec<f64> =
            t.iter().map(|t| if (w * t).sin() >= 0.0 { 0.0 } else { core::f64::consts::PI }).collect();
        let (dev, mean) = tail_swing(&t, &alpha, &beta, RESIDUAL_WINDOW_S).unwrap();
        assert_close(dev, amp, 2e-3, "planar swing");
        assert!(mean < 2e-3, "{mean}");
    }

    #[test]
    fn residual_swing_is_the_amplitude_when_the_last_sample_passes_the_vertical() {
        // A 1 s planar swing of 6°: |sin| peaks at 0.25 s + k·0.5 s, on the 100 Hz grid, and
        // the last sample (15.99 s… shifted to 16 s − h) is near the vertical.
        let amp = 6.0_f64.to_radians();
        let t = times(RATE_HZ, T_END_S);
        let alpha: Vec<f64> =
            t.iter().map(|&tk| amp * (std::f64::consts::TAU * (tk + 0.01)).sin().abs()).collect();
        let last = *alpha.last().unwrap();
        assert!(last < 0.01 * amp, "the last sample reads near 0: {last}");
        assert_eq!(tail_start(&t, RESIDUAL_WINDOW_S), t.len() - 200);
        assert_close(tail_max(&t, &alpha, RESIDUAL_WINDOW_S).unwrap(), amp, 1e-12, "residual");
        assert_close(tail_peak_to_peak(&t, &alpha, RESIDUAL_WINDOW_S).unwrap(), amp, 1e-12, "pp");
        // A swing that died before the window does not count.
        let early: Vec<f64> = t.iter().map(|&tk| if tk < 13.0 { amp } else { 0.0 }).collect();
        assert_eq!(tail_max(&t, &early, RESIDUAL_WINDOW_S), Some(0.0));
        let mut bad = alpha.clone();
        bad[t.len() - 3] = f64::NAN;
        assert!(tail_max(&t, &bad, RESIDUAL_WINDOW_S).unwrap().is_nan());
        assert_eq!(tail_max(&[], &[], RESIDUAL_WINDOW_S), None);
    }

    #[test]
    fn arrival_waits_for_the_decaying_swing_and_matches_its_analytic_time() {
        // Position: first-order, in the 0.1 m band after τ ln(A/0.1) = 0.8 ln 50 = 3.13 s.
        // Swing: 20° decaying at σ = 0.8/s with ω = 4.43 rad/s; it stays below 2° after the
        // last lobe crossing, found on the analytic signal by bisection.
        let (alpha0, sigma, w) = (20.0_f64.to_radians(), 0.8, 4.43);
        let swing = |t: f64| decaying_swing(t, alpha0, sigma, w);
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| first_order(t, TAU_S));
        let alpha: Vec<f64> = p.t.iter().map(|&tk| swing(tk)).collect();
        let tol = ARRIVAL_SWING_MAX_RAD;
        // The envelope meets 2° at ln(10)/σ = 2.88 s; the last lobe above 2° is the one of the
        // last peak s = nπ/ω with envelope > tol; its falling crossing is the arrival.
        let n_last = ((10.0_f64.ln() / sigma) * w / std::f64::consts::PI).floor();
        let peak = T_ON_S + n_last * std::f64::consts::PI / w;
        let falling = |t: f64| -swing(t);
        let t_swing = bisect(falling, -tol, peak, peak + 0.5 * std::f64::consts::PI / w);
        let t_pos = T_ON_S + TAU_S * (PULSE_M / ARRIVAL_POS_TOL_M).ln();
        // Both conditions must hold: the later of the two times binds.
        let got = arrival_time(&p.t, &p.y, &alpha, &p.step, ARRIVAL_POS_TOL_M, tol).unwrap();
        let want = t_pos.max(t_swing) - T_ON_S;
        assert!(got >= want - 1e-9 && got < want + 1.0 / RATE_HZ, "got {got}, want {want}");
        // A slower swing (σ = 0.4/s) makes the swing the binding condition.
        let slow = |t: f64| decaying_swing(t, alpha0, 0.4, w);
        let alpha_slow: Vec<f64> = p.t.iter().map(|&tk| slow(tk)).collect();
        let n_last = ((10.0_f64.ln() / 0.4) * w / std::f64::consts::PI).floor();
        let peak = T_ON_S + n_last * std::f64::consts::PI / w;
        let t_slow = bisect(|t| -slow(t), -tol, peak, peak + 0.5 * std::f64::consts::PI / w);
        assert!(t_slow > t_pos, "swing binds: {t_slow} vs {t_pos}");
        let got = arrival_time(&p.t, &p.y, &alpha_slow, &p.step, ARRIVAL_POS_TOL_M, tol).unwrap();
        let want = t_slow - T_ON_S;
        assert!(got >= want - 1e-9 && got < want + 1.0 / RATE_HZ, "got {got}, want {want}");
    }

    #[test]
    fn arrival_is_none_when_the_swing_or_the_error_is_still_out_at_the_end_of_the_hold() {
        let p = pulse(RATE_HZ, 0.0, PULSE_M, |t| first_order(t, TAU_S));
        let calm = vec![0.0; p.t.len()];
        let got = arrival_time(&p.t, &p.y, &calm, &p.step, ARRIVAL_POS_TOL_M, ARRIVAL_SWING_MAX_RAD);
        assert!(got.is_some());
        // A swing of 3° on the last hold sample only.
        let mut late = calm.clone();
        late[idx(T_OFF_S, RATE_HZ) - 1] = 3.0_f64.to_radians();
        assert_eq!(arrival_time(&p.t, &p.y, &late, &p.step, ARRIVAL_POS_TOL_M, ARRIVAL_SWING_MAX_RAD), None);
        // After the hold (the way back) nothing counts.
        let mut after = calm.clone();
        after[idx(T_OFF_S, RATE_HZ)] = 1.0;
        assert_eq!(arrival_time(&p.t, &p.y, &after, &p.step, ARRIVAL_POS_TOL_M, ARRIVAL_SWING_MAX_RAD), got);
        // A response short of the band never arrives; a NaN never counts as arrived.
        let short = pulse(RATE_HZ, 0.0, PULSE_M, |t| 0.9 * first_order(t, TAU_S));
        assert_eq!(arrival_time(&short.t, &short.y, &calm, &short.step, ARRIVAL_POS_TOL_M, 1.0), None);
        let mut nan = calm.clone();
        nan[idx(T_OFF_S, RATE_HZ) - 1] = f64::NAN;
        assert_eq!(arrival_time(&p.t, &p.y, &nan, &p.step, ARRIVAL_POS_TOL_M, 1.0), None);
        // Already there at t_on: 0.
        let there = vec![PULSE_M; p.t.len()];
        assert_eq!(arrival_time(&p.t, &there, &calm, &p.step, ARRIVAL_POS_TOL_M, 1.0), Some(0.0));
        assert_eq!(arrival_time(&p.t, &p.y[1..], &calm, &p.step, ARRIVAL_POS_TOL_M, 1.0), None);
    }

    /// Arbitrary traces on a 100 Hz grid with a random step window.
    fn arb_case() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, StepWindow)> {
        (2usize..300).prop_flat_map(|n| {
            (
                prop::collection::vec(-1e3..1e3_f64, n),
                prop::collection::vec(-1e3..1e3_f64, n),
                0.0..3.0_f64,
                0.01..3.0_f64,
                -10.0..10.0_f64,
                prop_oneof![-10.0..-1e-3_f64, 1e-3..10.0_f64],
            )
                .prop_map(|(y, r, t_on_s, len_s, y0, a)| {
                    let w = StepWindow { t_on_s, t_off_s: t_on_s + len_s, y0, target: y0 + a };
                    (y, r, w)
                })
        })
    }

    proptest! {
        #[test]
        fn metrics_are_finite_bounded_and_mirror_symmetric((y, r, w) in arb_case()) {
            let t: Vec<f64> = (0..y.len()).map(|k| k as f64 / RATE_HZ).collect();
            let trace = AxisTrace { t_s: &t, y: &y, r: &r };
            match axis_metrics(&trace, Some(&w)) {
                Err(e) => prop_assert_eq!(e, MetricsError::EmptyWindow),
                Ok(m) => {
                    let window_s = w.t_off_s - w.t_on_s + 1.0 / RATE_HZ;
                    for d in [m.rise_time_s, m.settling_time_s].into_iter().flatten() {
                        prop_assert!((0.0..=window_s).contains(&d), "duration {}", d);
                    }
                    prop_assert!(m.rms_m >= 0.0 && m.error_rms_m >= 0.0 && m.iae_m_s >= 0.0);
                    if let (Some(os), Some(us)) = (m.overshoot_pct, m.undershoot_pct) {
                        prop_assert!(os + us >= 0.0);
                    }
                    let neg = |v: &[f64]| v.iter().map(|x| -x).collect::<Vec<_>>();
                    let (ym, rm) = (neg(&y), neg(&r));
                    let wm = StepWindow { y0: -w.y0, target: -w.target, ..w };
                    let mirrored = AxisTrace { t_s: &t, y: &ym, r: &rm };
                    prop_assert_eq!(axis_metrics(&mirrored, Some(&wm)), Ok(m));
                }
            }
        }

        #[test]
        fn arbitrary_input_never_panics(
            t in prop::collection::vec(prop::num::f64::ANY, 0..8),
            y in prop::collection::vec(prop::num::f64::ANY, 0..8),
            r in prop::collection::vec(prop::num::f64::ANY, 0..8),
            w in (prop::num::f64::ANY, prop::num::f64::ANY, prop::num::f64::ANY, prop::num::f64::ANY),
            tol in prop::num::f64::ANY,
        ) {
            let trace = AxisTrace { t_s: &t, y: &y, r: &r };
            let step = StepWindow { t_on_s: w.0, t_off_s: w.1, y0: w.2, target: w.3 };
            if let Ok(m) = axis_metrics(&trace, Some(&step)) {
                prop_assert!(m.rms_m.is_finite() && m.error_rms_m.is_finite());
            }
            let _ = first_step(&trace, tol);
            let _ = rms(&y);
        }

        #[test]
        fn uniformly_sampled_special_values_never_panic(
            yr in prop::collection::vec((prop::num::f64::ANY, prop::num::f64::ANY), 2..40),
            w in (-1.0..1.0_f64, 0.0..1.0_f64, prop::num::f64::ANY, prop::num::f64::ANY),
            tol in prop::num::f64::ANY,
        ) {
            let t: Vec<f64> = (0..yr.len()).map(|k| k as f64 / RATE_HZ).collect();
            let (y, r): (Vec<f64>, Vec<f64>) = yr.into_iter().unzip();
            let trace = AxisTrace { t_s: &t, y: &y, r: &r };
            let step = StepWindow { t_on_s: w.0, t_off_s: w.0 + w.1, y0: w.2, target: w.3 };
            for s in [None, Some(&step)] {
                if let Ok(m) = axis_metrics(&trace, s) {
                    let all = [m.rms_m, m.error_rms_m, m.iae_m_s].into_iter()
                        .chain(m.overshoot_pct).chain(m.undershoot_pct)
                        .chain(m.rise_time_s).chain(m.settling_time_s);
                    for v in all { prop_assert!(v.is_finite()); }
                }
            }
            if let Ok(Some(w)) = first_step(&trace, tol) {
                prop_assert!(w.t_on_s < w.t_off_s && w.y0 != w.target);
            }
        }

        #[test]
        fn rms_scales_with_absolute_gain(
            xs in prop::collection::vec(-1e6..1e6_f64, 1..50),
            c in -1e3..1e3_f64,
        ) {
            let scaled: Vec<f64> = xs.iter().map(|x| c * x).collect();
            let (a, b) = (rms(&scaled).unwrap(), c.abs() * rms(&xs).unwrap());
            prop_assert!((a - b).abs() <= 1e-12 * b.max(1e-300));
        }
    }
}
