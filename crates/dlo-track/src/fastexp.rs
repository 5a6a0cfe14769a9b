//! `exp(-t)` for the E-step's Gaussian weights, faster than `f64::exp` and with a
//! relative error below 1e-8 on the range the E-step uses (far below what a
//! posterior needs).
//!
//! `e^{-t} = 2^k · e^{y}` with `k = round(-t / ln 2)` and `|y| <= ln2 / 2`; `e^y` by
//! its Taylor polynomial of degree 7 (remainder < 0.35^8 / 8! ≈ 6e-9), evaluated
//! by Estrin's scheme, `2^k` by writing the exponent bits. Plain arithmetic: the
//! same bits on every CPU.

/// `exp(-t)` for `t >= 0`; 0 for `t > 700` (below f64's normal range) and for NaN.
#[inline]
pub(crate) fn exp_neg(t: f64) -> f64 {
    if !(t <= 700.0) {
        return 0.0;
    }
    let t = t.max(0.0);
    // round(-t log2 e) for t >= 0 by truncation (inline, no libm call).
    let k = -(((t * std::f64::consts::LOG2_E) + 0.5) as i64 as f64);
    let y = -t - k * std::f64::consts::LN_2;
    // Degree 7 by Estrin's scheme: short dependency chains (no FMA is assumed).
    let y2 = y * y;
    let y4 = y2 * y2;
    let low = (1.0 + y) + y2 * (0.5 + y * (1.0 / 6.0));
    let high = (1.0 / 24.0 + y * (1.0 / 120.0)) + y2 * (1.0 / 720.0 + y * (1.0 / 5040.0));
    let p = low + y4 * high;
    // k is in [-1010, 0]: a normal exponent.
    let bits = ((k as i64 + 1023) as u64) << 52;
    p * f64::from_bits(bits)
}

#[cfg(test)]
mod tests {
    use super::exp_neg;

    #[test]
    fn matches_std_exp_on_the_e_step_range() {
        let mut worst = 0.0_f64;
        for i in 0..=100_000 {
            let t = f64::from(i) * 1e-3 * 50.0 / 100.0;
            let rel = (exp_neg(t) - (-t).exp()).abs() / (-t).exp();
            worst = worst.max(rel);
        }
        assert!(worst < 1e-8, "worst relative error {worst:e}");
        assert_eq!(exp_neg(0.0), 1.0);
        assert_eq!(exp_neg(f64::NAN), 0.0);
        assert_eq!(exp_neg(1e9), 0.0);
    }
}
