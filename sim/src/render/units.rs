//! Round steps (1, 2, 2.5, 5 × 10^k) for pose spacing, distance marks, the clock and the
//! scale bar, and the text of times, distances and costs.

/// The smallest of 1, 2, 2.5, 5 × 10^k that is at least `v` (`v` > 0 and finite).
pub(super) fn nice_at_least(v: f64) -> f64 {
    let base = 10f64.powf(v.log10().floor());
    for m in [1.0, 2.0, 2.5, 5.0, 10.0] {
        // The tolerance keeps an exact nice value (0.5) from rounding up to the next one.
        if m * base >= v * (1.0 - 1e-9) {
            return m * base;
        }
    }
    10.0 * base
}

/// The largest of 1, 2, 2.5, 5 × 10^k that is at most `v` (`v` > 0 and finite).
pub(super) fn nice_at_most(v: f64) -> f64 {
    let base = 10f64.powf(v.log10().floor());
    for m in [10.0, 5.0, 2.5, 2.0, 1.0] {
        if m * base <= v * (1.0 + 1e-9) {
            return m * base;
        }
    }
    base
}

/// A number with at most `decimals` decimals and no trailing zeros: 1.5, 10, 0.25.
pub(super) fn plain(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { &s };
    if s == "-0" { "0".into() } else { s.into() }
}

/// A time, s: "0 s", "1.5 s", "0.25 s".
pub(super) fn seconds(t: f64) -> String {
    format!("{} s", plain(t, 2))
}

/// A distance, m: "0 m", "2 m", "0.5 m".
pub(super) fn metres(d: f64) -> String {
    format!("{} m", plain(d, 2))
}

/// A cost: one decimal below 10^5, scientific above (a failed rollout's 10^12).
pub(super) fn cost(c: f64) -> String {
    if c.abs() < 1e5 { format!("cost {c:.1}") } else { format!("cost {c:.2e}") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_steps_round_to_one_two_two_and_a_half_five() {
        assert_eq!(nice_at_least(0.33), 0.5);
        assert_eq!(nice_at_least(0.5), 0.5);
        assert_eq!(nice_at_least(1.2), 2.0);
        assert_eq!(nice_at_least(2.1), 2.5);
        assert_eq!(nice_at_least(7.0), 10.0);
        assert_eq!(nice_at_most(0.9), 0.5);
        assert_eq!(nice_at_most(3.0), 2.5);
        assert_eq!(nice_at_most(1.0), 1.0);
    }

    #[test]
    fn labels_drop_trailing_zeros() {
        assert_eq!(seconds(1.5), "1.5 s");
        assert_eq!(seconds(2.0), "2 s");
        assert_eq!(seconds(0.25), "0.25 s");
        assert_eq!(metres(-0.0), "0 m");
        assert_eq!(cost(172.34), "cost 172.3");
    }
}
