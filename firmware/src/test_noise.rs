//! Deterministic noise for the unit tests: no test depends on a random crate or a clock.

/// A unit-variance, zero-mean, approximately normal sequence: the sum of 12 uniforms from an
/// xorshift64 generator seeded with `seed` (non-zero), minus 6.
pub(crate) fn normal(seed: u64) -> impl FnMut() -> f32 {
    let mut rng = seed;
    move || {
        let mut s = 0.0f32;
        for _ in 0..12 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            s += (rng >> 40) as f32 / (1u64 << 24) as f32;
        }
        s - 6.0
    }
}
