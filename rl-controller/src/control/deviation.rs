//! How far from its deadline each control period starts, in real time: a histogram of µs
//! (1 µs to 1 h, 3 significant digits), so that months of periods take the same few kB.

use hdrhistogram::Histogram;
use run_record::PeriodDeviation;

/// Deviations recorded so far.
#[derive(Debug)]
pub struct Deviations {
    late_us: Histogram<u64>,
}

impl Default for Deviations {
    fn default() -> Self {
        Self::new()
    }
}

impl Deviations {
    /// Empty.
    pub fn new() -> Self {
        Self {
            // Bounds that are always valid: 1 µs ≤ 1 h, 3 significant digits.
            late_us: Histogram::new_with_bounds(1, 3_600_000_000, 3)
                .unwrap_or_else(|_| unreachable!("valid histogram bounds")),
        }
    }

    /// One period started `late` after its deadline (saturating at the histogram's hour).
    pub fn record(&mut self, late: std::time::Duration) {
        let us = u64::try_from(late.as_micros()).unwrap_or(u64::MAX);
        self.late_us.saturating_record(us);
    }

    /// The summary (None before any period).
    pub fn summary(&self) -> Option<PeriodDeviation> {
        let h = &self.late_us;
        (!h.is_empty()).then(|| PeriodDeviation {
            periods: h.len(),
            p50_ms: h.value_at_quantile(0.50) as f64 / 1e3,
            p99_ms: h.value_at_quantile(0.99) as f64 / 1e3,
            max_ms: h.max() as f64 / 1e3,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn percentiles_of_the_recorded_deviations() {
        let mut d = Deviations::new();
        assert_eq!(d.summary(), None);
        for us in 1..=1000u64 {
            d.record(Duration::from_micros(us));
        }
        d.record(Duration::from_millis(250));
        let s = d.summary().unwrap();
        assert_eq!(s.periods, 1001);
        assert!((s.p50_ms - 0.5).abs() < 0.002, "{s:?}");
        assert!((s.p99_ms - 0.991).abs() < 0.002, "{s:?}");
        assert!((s.max_ms - 250.0).abs() < 0.25, "{s:?}");
    }
}
