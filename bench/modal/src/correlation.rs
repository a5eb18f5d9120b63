//! Output correlations, the raw material of covariance-driven SSI. ACS-SSI (averaged correlation
//! signals, paper §3.1) estimates them per segment and averages, which both tames the variance
//! and lets several records (e.g. several runs or speeds) feed one identification.

use std::ops::Range;

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// Correlation matrices R_k = E[y(t + k)·y(t)ᵀ] for lags k = 0..=max_lag of l channels,
/// accumulated over one or more segments (each segment's mean removed first).
#[derive(Debug, Clone, PartialEq)]
pub struct Correlations {
    /// Number of channels l.
    pub channels: usize,
    /// The largest lag held, samples.
    pub max_lag: usize,
    /// Σ over segments of Σ_t y_a(t + k)·y_b(t), at `sums[(k·l + a)·l + b]`.
    sums: Vec<f64>,
    /// Number of products in each lag's sums.
    counts: Vec<f64>,
}

impl Correlations {
    /// An empty accumulation of `channels` channels to lag `max_lag` (no products yet).
    pub fn zero(channels: usize, max_lag: usize) -> Self {
        Self {
            channels,
            max_lag,
            sums: vec![0.0; (max_lag + 1) * channels * channels],
            counts: vec![0.0; max_lag + 1],
        }
    }

    /// Correlations of one segment `range` of channel-major `data`.
    ///
    /// Each centred channel is followed by `max_lag` zeros, so that the n × (max_lag + 1) matrix
    /// Z_a whose column k is y_a(k … k + n − 1) is a view of that buffer with unit column
    /// stride; then one product Z_aᵀ·Y (Y the n × l segment) holds Σ_t y_a(t + k)·y_b(t) for
    /// every lag k and channel b, each over its n − k products.
    pub fn of_segment(data: &[Vec<f64>], range: Range<usize>, max_lag: usize) -> Self {
        let l = data.len();
        let n = range.len();
        assert!(n > max_lag, "a segment must be longer than the largest lag");
        let stride = n + max_lag;
        let mut padded = vec![0.0; l * stride];
        for (c, out) in data.iter().zip(padded.chunks_exact_mut(stride)) {
            let s = &c[range.clone()];
            let mean = s.iter().sum::<f64>() / n as f64;
            out.iter_mut().zip(s).for_each(|(o, v)| *o = v - mean);
        }
        let y = MatRef::from_column_major_slice_with_stride(&padded, n, l, stride);
        let mut product = Mat::<f64>::zeros(max_lag + 1, l);
        let mut out = Self::zero(l, max_lag);
        for a in 0..l {
            let z = MatRef::from_column_major_slice_with_stride(
                &padded[a * stride..],
                n,
                max_lag + 1,
                1,
            );
            matmul(
                product.as_mut(),
                Accum::Replace,
                z.transpose(),
                y,
                1.0,
                Par::Seq,
            );
            for k in 0..=max_lag {
                for b in 0..l {
                    out.sums[(k * l + a) * l + b] = product[(k, b)];
                }
            }
        }
        clear_upper_vector_state();
        for (k, count) in out.counts.iter_mut().enumerate() {
            *count = (n - k) as f64;
        }
        out
    }

    /// Adds another accumulation (same channels and lags).
    pub fn add(&mut self, other: &Correlations) {
        assert_eq!(
            (self.channels, self.max_lag),
            (other.channels, other.max_lag)
        );
        self.sums
            .iter_mut()
            .zip(&other.sums)
            .for_each(|(a, b)| *a += b);
        self.counts
            .iter_mut()
            .zip(&other.counts)
            .for_each(|(a, b)| *a += b);
    }

    /// Correlations given exactly (R_k as l×l matrices, k = 0..=max_lag), e.g. from a model.
    pub fn set_exact(&mut self, lags: &[nalgebra::DMatrix<f64>]) {
        let l = self.channels;
        for (k, m) in lags.iter().enumerate().take(self.max_lag + 1) {
            for a in 0..l {
                for b in 0..l {
                    self.sums[(k * l + a) * l + b] = m[(a, b)];
                }
            }
            self.counts[k] = 1.0;
        }
    }

    /// Entry (a, b) of R_k, the average over all accumulated products.
    pub fn at(&self, k: usize, a: usize, b: usize) -> f64 {
        self.sums[(k * self.channels + a) * self.channels + b] / self.counts[k]
    }
}

/// Correlations of a record kept per jackknife group of segments (segment k joins group
/// k mod G), so that memory does not grow with the record's length: G · (lags + 1) · l² sums.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentedCorrelations {
    /// One accumulation per jackknife group.
    pub groups: Vec<Correlations>,
    /// Segments added so far.
    pub segments: usize,
}

impl SegmentedCorrelations {
    /// Empty accumulations in `groups` groups (at least one).
    pub fn new(channels: usize, max_lag: usize, groups: usize) -> Self {
        Self {
            groups: vec![Correlations::zero(channels, max_lag); groups.max(1)],
            segments: 0,
        }
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.groups[0].channels
    }

    /// The largest lag held, samples.
    pub fn max_lag(&self) -> usize {
        self.groups[0].max_lag
    }

    /// Adds one segment (channel-major, every channel the same length).
    pub fn add_segment(&mut self, segment: &[Vec<f64>]) {
        let n = segment[0].len();
        let g = self.segments % self.groups.len();
        let c = Correlations::of_segment(segment, 0..n, self.max_lag());
        self.groups[g].add(&c);
        self.segments += 1;
    }

    /// Groups that hold at least one segment.
    pub fn filled_groups(&self) -> usize {
        self.segments.min(self.groups.len())
    }

    /// All segments, averaged.
    pub fn total(&self) -> Correlations {
        self.without(None)
    }

    /// All segments but those of group `left_out`, averaged.
    pub fn without(&self, left_out: Option<usize>) -> Correlations {
        let mut all = Correlations::zero(self.channels(), self.max_lag());
        for (g, c) in self.groups.iter().enumerate().take(self.filled_groups()) {
            if Some(g) != left_out {
                all.add(c);
            }
        }
        all
    }
}

/// faer's products of this shape run in hand-written AVX kernels (private-gemm-x86 0.1) that
/// return with the upper halves of the vector registers dirty; until something clears them, every
/// SSE instruction after pays a merge penalty (the road-model fit that follows an
/// identification is slowed markedly: docs/results/2026-12-22-constants.md#the-eigensolver).
/// Compiled AVX code clears them on exit; this does the same.
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the processor has AVX (checked just above), all that vzeroupper needs; it
        // leaves the lower 128 bits, all that non-AVX code uses, untouched.
        unsafe { std::arch::x86_64::_mm256_zeroupper() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_direct_sum_and_averages_by_product_count() {
        let a: Vec<f64> = (0..50).map(|i| ((i * 7) % 11) as f64).collect();
        let b: Vec<f64> = (0..50).map(|i| ((i * 3) % 5) as f64 - 1.0).collect();
        let data = vec![a.clone(), b.clone()];
        let c = Correlations::of_segment(&data, 0..50, 3);
        let (ma, mb) = (a.iter().sum::<f64>() / 50.0, b.iter().sum::<f64>() / 50.0);
        let direct: f64 = (0..47).map(|t| (a[t + 3] - ma) * (b[t] - mb)).sum::<f64>() / 47.0;
        assert!((c.at(3, 0, 1) - direct).abs() < 1e-12);
        let mut two = c.clone();
        two.add(&c);
        assert!(
            (two.at(3, 0, 1) - direct).abs() < 1e-12,
            "averaging equal parts changes nothing"
        );
    }

    #[test]
    fn segments_go_round_robin_into_groups_and_a_group_can_be_left_out() {
        let seg = |k: usize| -> Vec<Vec<f64>> {
            vec![
                (0..40).map(|i| ((i * (k + 3)) % 7) as f64).collect(),
                (0..40).map(|i| ((i + k) % 5) as f64).collect(),
            ]
        };
        let mut grouped = SegmentedCorrelations::new(2, 4, 3);
        let mut all = Correlations::zero(2, 4);
        let mut without_1 = Correlations::zero(2, 4);
        for k in 0..7 {
            grouped.add_segment(&seg(k));
            let c = Correlations::of_segment(&seg(k), 0..40, 4);
            all.add(&c);
            if k % 3 != 1 {
                without_1.add(&c);
            }
        }
        let close = |a: &Correlations, b: &Correlations| {
            (0..=4).all(|k| {
                (0..2).all(|i| (0..2).all(|j| (a.at(k, i, j) - b.at(k, i, j)).abs() < 1e-12))
            })
        };
        assert_eq!(grouped.segments, 7);
        assert!(close(&grouped.total(), &all));
        assert!(close(&grouped.without(Some(1)), &without_1));
        assert!(!close(&grouped.without(Some(0)), &without_1));
        assert_eq!(SegmentedCorrelations::new(2, 4, 12).filled_groups(), 0);
    }
}
