//! Dimension specialization of the kernels: a runtime dimension turned into a constant.

/// Calls `$f::<N>` with the runtime dimension `$n` turned into the constant `N` when it is
/// 1–8 (the action dimensions of the tasks), and `$f::<0>` (dimension read at run time)
/// otherwise. With a constant dimension the kernels' short loops unroll and vectorize; the
/// arithmetic and its order are the same, so the results are bitwise the same.
macro_rules! with_dim {
    ($n:expr, $f:ident($($arg:expr),* $(,)?)) => {
        match $n {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            5 => $f::<5>($($arg),*),
            6 => $f::<6>($($arg),*),
            7 => $f::<7>($($arg),*),
            8 => $f::<8>($($arg),*),
            _ => $f::<0>($($arg),*),
        }
    };
}
pub(super) use with_dim;

/// The dimension a kernel specialized by [`with_dim`] works with: `N`, or `n` when `N` is 0.
#[inline(always)]
pub(super) fn dim<const N: usize>(n: usize) -> usize {
    debug_assert!(N == 0 || N == n);
    if N == 0 { n } else { N }
}
