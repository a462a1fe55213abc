//! The SOGP's O(N²) row loops over slices, not generic over the budget N.
//!
//! Why this split exists (flash): Rust compiles a generic function in the crate that
//! instantiates it, at that crate's opt-level, and `Sogp<N, D, S>` (like the flight core and the
//! autopilot around it) is instantiated by the image for its budget. These loops take the factor
//! array flattened (`tri`, `nn × nn`, `nn` = N, the length of the vectors passed with it) and the
//! row count at run time instead, and the [`Scalar`] impls of f32 and f64 call them, so their f32
//! instances are compiled here, at plumb-firmware's opt-level (3 on the board,
//! `bench/m4/Cargo.toml`), while an image builds its generic glue for size. They are the step's hot loops (the M4 profile: `forward`,
//! `backward` and the Kalman rotation are about two thirds of a SOGP step). The arithmetic and its
//! order are those of the loops they replace: the results are bit-identical.
//!
//! The inner loops are unrolled by hand, four elements at a time in the same order: with fat LTO,
//! LLVM's loop unrolling runs once over the whole image after linking, with the options of the
//! image's own opt-level (rustc turns unrolling off for "s" and "z"), whatever the opt-level of the
//! crate a function comes from, so a size-optimised image would otherwise run these loops rolled.
//!
//! Layout (see [`super::Sogp`]): row i of `M` is `tri[i][..=i]`, row i of `L` reversed is
//! `tri[nn−1−i][nn−i..]`.

use super::Scalar;

/// Row `r` of the `nn × nn` array.
#[inline(always)]
fn row<S>(tri: &[S], nn: usize, r: usize) -> &[S] {
    &tri[r * nn..(r + 1) * nn]
}

/// `w = L⁻¹ b` over rows `from..rows` (`w[..from]` already zero).
pub(super) fn forward<S: Scalar>(tri: &[S], ldiag: &[S], b: &[S], from: usize, rows: usize, w: &mut [S]) {
    let nn = ldiag.len();
    let (ldiag, b, w) = (&ldiag[..rows], &b[..rows], &mut w[..rows]);
    for i in from..rows {
        // Row i of L reversed: lrow[t] = L_{i, i−1−t}.
        let lrow = &row(tri, nn, nn - 1 - i)[nn - i..];
        let s = sub_dot_rev(b[i], &lrow[..i - from], &w[from..i]);
        w[i] = s / ldiag[i];
    }
}

/// `x ← L⁻ᵀ x` over rows `0..rows`.
pub(super) fn backward<S: Scalar>(tri: &[S], ldiag: &[S], rows: usize, x: &mut [S]) {
    let nn = ldiag.len();
    let (ldiag, x) = (&ldiag[..rows], &mut x[..rows]);
    for k in (0..rows).rev() {
        let xk = x[k] / ldiag[k];
        x[k] = xk;
        let lrow = &row(tri, nn, nn - 1 - k)[nn - k..];
        let (l4, lr) = lrow.as_chunks::<4>();
        let (xr, x4) = x[..k].as_rchunks_mut::<4>();
        for (l, xi) in l4.iter().zip(x4.iter_mut().rev()) {
            xi[3] -= l[0] * xk;
            xi[2] -= l[1] * xk;
            xi[1] -= l[2] * xk;
            xi[0] -= l[3] * xk;
        }
        for (l, xi) in lr.iter().zip(xr.iter_mut().rev()) {
            *xi -= *l * xk;
        }
    }
}

/// `v = Mᵀ h` over rows `0..rows`.
pub(super) fn mt_mul<S: Scalar>(tri: &[S], rows: usize, h: &[S], v: &mut [S]) {
    let nn = h.len();
    let (h, v) = (&h[..rows], &mut v[..rows]);
    for x in v.iter_mut() {
        *x = S::ZERO;
    }
    for (i, hi) in h.iter().enumerate() {
        let (v4, vr) = v[..=i].as_chunks_mut::<4>();
        let (m4, mr) = row(tri, nn, i)[..=i].as_chunks::<4>();
        for (vj, m) in v4.iter_mut().zip(m4.iter()) {
            vj[0] += m[0] * *hi;
            vj[1] += m[1] * *hi;
            vj[2] += m[2] * *hi;
            vj[3] += m[3] * *hi;
        }
        for (vj, m) in vr.iter_mut().zip(mr.iter()) {
            *vj += *m * *hi;
        }
    }
}

/// The Kalman update's rotations of `M` (rows `0..rows`) by `(c, s)`, and `μ += g · scale`.
pub(super) fn rotate_m<S: Scalar>(tri: &mut [S], rows: usize, c: &[S], s: &[S], mu: &mut [S], scale: S) {
    let nn = c.len();
    for (i, (r, mu)) in tri.chunks_exact_mut(nn).zip(mu.iter_mut()).take(rows).enumerate() {
        // From column i down to 0: the chunks from the end first, then the remainder at the start.
        let (mr, m4) = r[..=i].as_rchunks_mut::<4>();
        let (cr, c4) = c[..=i].as_rchunks::<4>();
        let (sr, s4) = s[..=i].as_rchunks::<4>();
        let mut g = S::ZERO;
        for ((m, cj), sj) in m4.iter_mut().rev().zip(c4.iter().rev()).zip(s4.iter().rev()) {
            for k in (0..4).rev() {
                let mv = m[k];
                m[k] = cj[k] * mv - sj[k] * g;
                g = cj[k] * g + sj[k] * mv;
            }
        }
        for ((m, cj), sj) in mr.iter_mut().rev().zip(cr.iter().rev()).zip(sr.iter().rev()) {
            let mv = *m;
            *m = *cj * mv - *sj * g;
            g = *cj * g + *sj * mv;
        }
        *mu += g * scale;
    }
}

/// One row of a factor whose row j was dropped: `row` holds columns 0..=i of the old row i+1
/// and `d_old` its diagonal (column i+1). Apply the rotations r = j..i−1 already defined (by the
/// rows above) to columns (r, r+1), then define rotation i, which zeroes column i+1; return the
/// new diagonal (column i). `row[..i]` is the new row's strict part.
pub(super) fn rotate_row<S: Scalar>(
    row: &mut [S],
    d_old: S,
    j: usize,
    i: usize,
    c: &mut [S],
    s: &mut [S],
) -> S {
    if i >= row.len() || i >= c.len() || i >= s.len() {
        return S::ZERO;
    }
    let mut carry = row[j];
    for r in j..i {
        let b = row[r + 1];
        row[r] = c[r] * carry + s[r] * b;
        carry = c[r] * b - s[r] * carry;
    }
    let rho2 = carry * carry + d_old * d_old;
    if rho2 >= S::TINY {
        let inv = rho2.rsqrt();
        c[i] = carry * inv;
        s[i] = d_old * inv;
        rho2 * inv
    } else {
        c[i] = S::ONE;
        s[i] = S::ZERO;
        carry
    }
}

/// `s − Σ_t a[t] · b[len−1−t]`, subtracted in the order t = 0, 1, …; `a` and `b` of one length.
#[inline(always)]
fn sub_dot_rev<S: Scalar>(mut s: S, a: &[S], b: &[S]) -> S {
    let (a4, ar) = a.as_chunks::<4>();
    let (br, b4) = b.as_rchunks::<4>();
    for (x, y) in a4.iter().zip(b4.iter().rev()) {
        s -= x[0] * y[3];
        s -= x[1] * y[2];
        s -= x[2] * y[1];
        s -= x[3] * y[0];
    }
    for (x, y) in ar.iter().zip(br.iter().rev()) {
        s -= *x * *y;
    }
    s
}
