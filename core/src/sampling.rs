//! Uniform draws from a caller's generator, the only source of randomness in the core.

/// A uniform integer in `[0, n)`, `n > 0`: Lemire's multiply-shift with rejection. Each draw
/// is rejected with probability below n / 2⁶⁴, so the bound of 64 draws is never reached in
/// practice; past it the last draw is used.
pub fn uniform_below(rng: &mut impl rand_core::RngCore, n: usize) -> usize {
    let n = n.max(1) as u64;
    let threshold = n.wrapping_neg() % n;
    let mut m = 0u128;
    for _ in 0..64 {
        m = (rng.next_u64() as u128) * (n as u128);
        if (m as u64) >= threshold {
            break;
        }
    }
    (m >> 64) as usize
}
