//! Latencies counted in bounded memory, however long the run: an HDR histogram of
//! microseconds (3 significant digits, up to an hour), read as percentiles in milliseconds; and
//! the median, p99 and maximum the reports print ([`LatencyMs`]).

/// Percentiles of a latency, ms.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Percentiles {
    /// Latencies counted.
    pub count: u64,
    /// Median, ms.
    pub p50: f64,
    /// 99th percentile, ms.
    pub p99: f64,
    /// 99.9th percentile, ms.
    pub p999: f64,
    /// Largest, ms.
    pub max: f64,
}

/// Latencies counted in bounded memory (microseconds, 3 significant digits, to an hour).
#[derive(Debug)]
pub struct Histogram(hdrhistogram::Histogram<u64>);

impl Histogram {
    /// An empty histogram.
    pub fn new() -> Self {
        Self(
            hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000, 3)
                .expect("valid histogram bounds"),
        )
    }

    /// Counts one latency, ns.
    pub fn add(&mut self, ns: u64) {
        self.0.saturating_record((ns / 1_000).max(1));
    }

    /// The percentiles of what it counted, ms; none when it is empty.
    pub fn percentiles(&self) -> Option<Percentiles> {
        let h = &self.0;
        let ms = |us: u64| us as f64 * 1e-3;
        (!h.is_empty()).then(|| Percentiles {
            count: h.len(),
            p50: ms(h.value_at_quantile(0.5)),
            p99: ms(h.value_at_quantile(0.99)),
            p999: ms(h.value_at_quantile(0.999)),
            max: ms(h.max()),
        })
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Latency percentiles over received messages, in ms.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct LatencyMs {
    /// Median, ms.
    pub median: f64,
    /// 99th percentile, ms.
    pub p99: f64,
    /// Largest, ms.
    pub max: f64,
}

impl LatencyMs {
    /// From a histogram of the run's latencies (bounded memory however long it records).
    pub fn of_histogram(h: &Histogram) -> Option<Self> {
        h.percentiles().map(|p| Self {
            median: p.p50,
            p99: p.p99,
            max: p.max,
        })
    }

    /// From the latencies themselves, ms (nearest rank); none when there are none.
    pub fn of(mut samples: Vec<f64>) -> Option<Self> {
        if samples.is_empty() {
            return None;
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Some(Self {
            median: at(0.5),
            p99: at(0.99),
            max: at(1.0),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_hold_to_three_digits_in_fixed_memory() {
        let mut h = Histogram::new();
        // 1 … 100 000 µs, once each: the median 50 ms, p99 99 ms.
        for us in 1..=100_000u64 {
            h.add(us * 1_000);
        }
        let p = h.percentiles().expect("counted");
        assert_eq!(p.count, 100_000);
        assert!((p.p50 - 50.0).abs() < 0.1, "{p:?}");
        assert!((p.p99 - 99.0).abs() < 0.1, "{p:?}");
        assert!((p.max - 100.0).abs() < 0.1, "{p:?}");
        assert!(Histogram::new().percentiles().is_none());
    }
}
