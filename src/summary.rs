//! Summary statistics shared by the commands and the benchmarks.
//!
//! The median of `n` sorted values is the middle one for odd `n` and the mean of the two
//! middle ones for even `n`; NaN for none.
//!
//! ```
//! use facemirror::summary::median;
//! assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
//! assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
//! assert!(median(&mut []).is_nan());
//! ```

/// The median of `xs` (sorted in place, NaNs last).
pub fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => xs[n / 2],
        _ => (xs[n / 2 - 1] + xs[n / 2]) / 2.0,
    }
}
