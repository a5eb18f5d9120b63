//! Cross-spectral density matrices of a record, for the road-model fit ([`super::road_model`]):
//! Welch's method — Hann windows of `segment` samples, each starting half a window after the
//! previous one — accumulated window by window into jackknife groups (window k into group
//! k mod G), so memory does not grow with the record.
//!
//! Displacement and angle channels carry most of their power far below the band (the body follows
//! the road); through a window's side lobes it would leak into the band and bias the estimate.
//! They are differenced twice before windowing, and the estimate divided by the differencing
//! filter's response afterwards: the leak falls by (ω·Δt)⁴ where the power is.
//!
//! A window's bin is not the spectrum at its centre but a weighted mean over its neighbours
//! (for Hann, exactly 1/6, 2/3, 1/6 of the bins below, at and above it, asymptotically in the
//! window's length). On the diagonal that hardly matters for a smooth spectrum; but a car's body
//! channels are driven by two road tracks, so their spectral matrix has rank two plus noise, and
//! the rear wheels' delay turns that rank-two subspace from bin to bin. The mean over three bins
//! then has power in the direction the model keeps for noise alone — at the body modes, several
//! times the noise. [`Spectra::expected`] gives what an estimate of a model spectrum should read.

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::Complex;
use rustfft::{Fft, FftPlanner};

/// How many times a channel is differenced before windowing.
pub fn differences_for(role: bumpstop_models::channels::ChannelRole) -> usize {
    use bumpstop_models::channels::ChannelRole;
    match role {
        ChannelRole::CornerAcceleration(_) | ChannelRole::Other => 0,
        ChannelRole::PitchRate | ChannelRole::RollRate => 1,
        ChannelRole::CameraZ | ChannelRole::Pitch | ChannelRole::Roll => 2,
    }
}

/// Estimated spectra: per band bin an l×l Hermitian matrix, per jackknife group.
#[derive(Debug, Clone)]
pub struct Spectra {
    /// Number of channels l.
    pub channels: usize,
    /// Frequencies of the bins, Hz.
    pub frequencies_hz: Vec<f64>,
    /// Per group: Σ over its windows of X·Xᴴ at `[(bin·l + a)·l + b]`, already scaled and
    /// corrected for the differencing.
    groups: Vec<Vec<Complex<f64>>>,
    counts: Vec<usize>,
    /// Windows accumulated, over all groups.
    pub windows: usize,
    /// Correlation of the periodograms of two neighbouring (half-overlapping) windows, ρ =
    /// (Σ w(n)·w(n + N/2) / Σ w²)² (Welch 1967): 1/36 for Hann.
    pub neighbour_correlation: f64,
    /// 1 + 2·Σ_j c_j² for the correlation c_j of one window's transform at bins j apart, on a
    /// white spectrum (c_j = Σ w²·cos(2πjn/N) / Σ w²: −2/3 and 1/6 for Hann, so 1.944).
    pub bin_correlation_factor: f64,
    /// Weight of the bins j = −J … J around a bin in its expectation: |W_j|² / Σ|W_j|² for the
    /// window's transform W at whole bins (Hann: 1/6, 2/3, 1/6).
    kernel: Vec<f64>,
    /// Per channel, the differencing filter's response D = (1 − e^{−iω·Δt})^d at the bins of
    /// [`Spectra::model_frequencies_hz`], `[bin·l + a]`.
    filters: Vec<Complex<f64>>,
}

impl Spectra {
    /// What a jackknife over the groups, which takes them as independent, misses of the
    /// variance: neighbouring windows fall in different groups and share half their samples, so
    /// the variance of the average is larger by 1 + 2ρ·(K − 1)/K for K windows.
    pub fn jackknife_variance_factor(&self) -> f64 {
        let k = self.windows.max(1) as f64;
        1.0 + 2.0 * self.neighbour_correlation * (k - 1.0) / k
    }

    /// How many independent Fourier frequencies' worth of information one bin of the estimate
    /// holds: the windows' number, less what their overlap shares, over what neighbouring bins of
    /// one window share. What Whittle's Fisher information per bin is multiplied by.
    pub fn information_per_bin(&self) -> f64 {
        self.windows as f64 / self.jackknife_variance_factor() / self.bin_correlation_factor
    }

    /// Where a model must be evaluated for [`Spectra::expected`]: the bins and J more on either
    /// side.
    pub fn model_frequencies_hz(&self) -> Vec<f64> {
        let half = (self.kernel.len() / 2) as f64;
        let first = self.frequencies_hz[0];
        let step = self.frequencies_hz.get(1).map_or(0.0, |f| f - first);
        (0..self.frequencies_hz.len() + self.kernel.len() - 1)
            .map(|i| first + (i as f64 - half) * step)
            .collect()
    }

    /// What the estimate of spectra `model` reads at each bin (`model` at
    /// [`Spectra::model_frequencies_hz`], indexed `[(bin·l + a)·l + b]`): the kernel's mean over
    /// the neighbouring bins, taken where the estimate is taken — after differencing — and
    /// corrected as the estimate is.
    pub fn expected(&self, model: &[Complex<f64>]) -> Vec<Complex<f64>> {
        let l = self.channels;
        let bins = self.frequencies_hz.len();
        let mut out = Vec::with_capacity(bins * l * l);
        for k in 0..bins {
            let centre = k + self.kernel.len() / 2;
            for a in 0..l {
                for b in 0..l {
                    let response =
                        |i: usize| self.filters[i * l + a] * self.filters[i * l + b].conj();
                    let sum: Complex<f64> = self
                        .kernel
                        .iter()
                        .enumerate()
                        .map(|(j, w)| model[((k + j) * l + a) * l + b] * response(k + j) * *w)
                        .sum();
                    out.push(sum / response(centre));
                }
            }
        }
        out
    }

    /// Groups that hold at least one window.
    pub fn filled_groups(&self) -> usize {
        self.counts.iter().filter(|&&c| c > 0).count()
    }

    /// The averaged estimate over every window but those of group `left_out`.
    pub fn estimate(&self, left_out: Option<usize>) -> Vec<Complex<f64>> {
        let mut out = vec![Complex::new(0.0, 0.0); self.groups[0].len()];
        let mut n = 0;
        for (g, (sums, &count)) in self.groups.iter().zip(&self.counts).enumerate() {
            if Some(g) == left_out || count == 0 {
                continue;
            }
            out.iter_mut().zip(sums).for_each(|(o, s)| *o += s);
            n += count;
        }
        let inv = 1.0 / n.max(1) as f64;
        out.iter_mut().for_each(|o| *o *= inv);
        out
    }
}

/// Takes samples one at a time; emits a window every `segment / 2` samples once full.
#[allow(missing_debug_implementations)]
pub struct SpectralAccumulator {
    segment: usize,
    differences: Vec<usize>,
    previous: Vec<[f64; 2]>,
    seen: usize,
    buffer: Vec<VecDeque<f64>>,
    fft: Arc<dyn Fft<f64>>,
    window: Vec<f64>,
    first_bin: usize,
    last_bin: usize,
    spectra: Spectra,
    scratch: Vec<Complex<f64>>,
    transformed: Vec<Vec<Complex<f64>>>,
    /// Per bin and channel pair: the one-sided density scale 2 / (fs · Σw²) over the
    /// differencing filters' response D_a·conj(D_b), D = (1 − e^{−iω·Δt})^d.
    correction: Vec<Complex<f64>>,
}

impl SpectralAccumulator {
    /// `differences[a]` for each channel (see [`differences_for`]); bins inside `band_hz`.
    pub fn new(
        rate_hz: f64,
        segment: usize,
        differences: Vec<usize>,
        band_hz: (f64, f64),
        groups: usize,
    ) -> Self {
        let l = differences.len();
        let resolution = rate_hz / segment as f64;
        let first_bin = ((band_hz.0 / resolution).ceil() as usize).max(1);
        let last_bin = ((band_hz.1.min(0.45 * rate_hz) / resolution).floor() as usize)
            .min(segment / 2)
            .max(first_bin);
        let window = hann_window(segment);
        let neighbour_correlation = neighbour_correlation(&window, segment);
        let bin_correlation_factor = bin_correlation_factor(&window, segment);
        let kernel = leakage_kernel(&window, segment);
        let reach = kernel.len() / 2;
        let bins = last_bin - first_bin + 1;
        let filters: Vec<Complex<f64>> = (first_bin as i64 - reach as i64
            ..=last_bin as i64 + reach as i64)
            .flat_map(|bin| differencing_response(&differences, segment, bin))
            .collect();
        let correction = density_correction(
            rate_hz,
            &window,
            &differences,
            segment,
            first_bin..=last_bin,
        );
        Self {
            segment,
            previous: vec![[0.0; 2]; l],
            seen: 0,
            buffer: vec![VecDeque::with_capacity(segment + 1); l],
            fft: FftPlanner::new().plan_fft_forward(segment),
            window,
            first_bin,
            last_bin,
            spectra: Spectra {
                channels: l,
                frequencies_hz: (first_bin..=last_bin)
                    .map(|k| k as f64 * resolution)
                    .collect(),
                groups: vec![vec![Complex::new(0.0, 0.0); bins * l * l]; groups.max(1)],
                counts: vec![0; groups.max(1)],
                windows: 0,
                neighbour_correlation,
                bin_correlation_factor,
                kernel,
                filters,
            },
            differences,
            scratch: vec![Complex::new(0.0, 0.0); segment],
            correction,
            transformed: vec![Vec::with_capacity(bins); l],
        }
    }

    /// Adds one sample of every channel. The differences of the first two samples take the
    /// record as flat before it starts (under the Hann taper's zero).
    pub fn push(&mut self, sample: &[f64]) {
        for (a, &y) in sample.iter().enumerate() {
            let [p1, p2] = match self.seen {
                0 => [y, y],
                1 => [self.previous[a][0], self.previous[a][0]],
                _ => self.previous[a],
            };
            let v = match self.differences[a] {
                0 => y,
                1 => y - p1,
                _ => y - 2.0 * p1 + p2,
            };
            let b = &mut self.buffer[a];
            b.push_back(v);
            if b.len() > self.segment {
                b.pop_front();
            }
            self.previous[a] = [y, p1];
        }
        self.seen += 1;
        if self.seen >= self.segment && (self.seen - self.segment).is_multiple_of(self.segment / 2)
        {
            self.window();
        }
    }

    fn window(&mut self) {
        let l = self.buffer.len();
        let n = self.segment;
        for a in 0..l {
            let mean = self.buffer[a].iter().sum::<f64>() / n as f64;
            for (k, (s, v)) in self.scratch.iter_mut().zip(&self.buffer[a]).enumerate() {
                *s = Complex::new((v - mean) * self.window[k], 0.0);
            }
            self.fft.process(&mut self.scratch);
            self.transformed[a].clear();
            self.transformed[a].extend_from_slice(&self.scratch[self.first_bin..=self.last_bin]);
        }
        let g = self.spectra.windows % self.spectra.groups.len();
        let sums = &mut self.spectra.groups[g];
        for k in 0..self.last_bin - self.first_bin + 1 {
            for a in 0..l {
                for b in 0..l {
                    let i = (k * l + a) * l + b;
                    let x = self.transformed[a][k] * self.transformed[b][k].conj();
                    sums[i] += x * self.correction[i];
                }
            }
        }
        self.spectra.counts[g] += 1;
        self.spectra.windows += 1;
    }

    /// The spectra of the whole windows pushed.
    pub fn finish(self) -> Spectra {
        self.spectra
    }
}

/// The Hann window of `segment` samples, sin²(π·k/N).
fn hann_window(segment: usize) -> Vec<f64> {
    (0..segment)
        .map(|k| {
            let s = (std::f64::consts::PI * k as f64 / segment as f64).sin();
            s * s
        })
        .collect()
}

/// [`Spectra::neighbour_correlation`] of `window`: (Σ w(n)·w(n + N/2) / Σ w²)², the correlation
/// of two half-overlapping windows' periodograms.
fn neighbour_correlation(window: &[f64], segment: usize) -> f64 {
    let half = segment / 2;
    let shared: f64 = (0..segment - half)
        .map(|k| window[k] * window[k + half])
        .sum();
    (shared / window.iter().map(|w| w * w).sum::<f64>()).powi(2)
}

/// [`Spectra::bin_correlation_factor`] of `window`: 1 + 2·Σ_j c_j² over the correlations c_j of
/// one window's transform at bins j = 1 … 8 apart on a white spectrum.
fn bin_correlation_factor(window: &[f64], segment: usize) -> f64 {
    let power: f64 = window.iter().map(|w| w * w).sum();
    1.0 + 2.0
        * (1..=8)
            .map(|j| {
                let c: f64 = window
                    .iter()
                    .enumerate()
                    .map(|(n, w)| {
                        w * w * (2.0 * std::f64::consts::PI * (j * n) as f64 / segment as f64).cos()
                    })
                    .sum();
                (c / power).powi(2)
            })
            .sum::<f64>()
}

/// The weights |W_j|² / Σ|W_j|² of the window's transform at whole bins j = −J … J, kept while
/// above 1e-9 of the centre's (Hann: exactly three): what a bin of the estimate averages over
/// its neighbours ([`Spectra::expected`]).
fn leakage_kernel(window: &[f64], segment: usize) -> Vec<f64> {
    let at = |j: i64| {
        window
            .iter()
            .enumerate()
            .map(|(n, w)| {
                Complex::from_polar(
                    *w,
                    -2.0 * std::f64::consts::PI * (j * n as i64) as f64 / segment as f64,
                )
            })
            .sum::<Complex<f64>>()
            .norm_sqr()
    };
    let centre = at(0);
    let reach = (1..=8).take_while(|&j| at(j) > 1e-9 * centre).count() as i64;
    let weights: Vec<f64> = (-reach..=reach).map(at).collect();
    let total: f64 = weights.iter().sum();
    weights.iter().map(|w| w / total).collect::<Vec<f64>>()
}

/// Per channel, the response D = (1 − e^{−iω·Δt})^d of its differencing filter (d at most 2)
/// at FFT bin `bin` of a `segment`-sample window.
fn differencing_response(differences: &[usize], segment: usize, bin: i64) -> Vec<Complex<f64>> {
    let w = 2.0 * std::f64::consts::PI * bin as f64 / segment as f64;
    let d = Complex::new(1.0 - w.cos(), w.sin());
    differences
        .iter()
        .map(|&m| d.powi(m.min(2) as i32))
        .collect()
}

/// [`SpectralAccumulator`]'s correction per bin of `bins` and channel pair: the one-sided
/// density scale 2 / (fs·Σw²) over the differencing filters' response D_a·conj(D_b), which
/// turns a window's X·Xᴴ into its share of the density of the undifferenced channels.
fn density_correction(
    rate_hz: f64,
    window: &[f64],
    differences: &[usize],
    segment: usize,
    bins: std::ops::RangeInclusive<usize>,
) -> Vec<Complex<f64>> {
    let l = differences.len();
    let scale = 2.0 / (rate_hz * window.iter().map(|w| w * w).sum::<f64>());
    let mut correction = Vec::with_capacity(bins.clone().count() * l * l);
    for bin in bins {
        let filter = differencing_response(differences, segment, bin as i64);
        for fa in &filter {
            for fb in &filter {
                correction.push(scale / (fa * fb.conj()));
            }
        }
    }
    correction
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_has_its_variance_spread_flat_and_differencing_is_undone() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let rate = 100.0;
        // Channel 0 white; channel 1 its running sum twice (a random walk of a random walk):
        // its second difference is channel 0 again, so after the correction the cross-spectrum
        // equals channel 0's spectrum divided by the double integration.
        let mut acc = SpectralAccumulator::new(rate, 1000, vec![0, 2], (1.0, 40.0), 3);
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..200_000 {
            let x: f64 = rng.random::<f64>() - 0.5;
            s1 += x;
            s2 += s1;
            acc.push(&[x, s2]);
        }
        let spectra = acc.finish();
        assert_eq!(spectra.filled_groups(), 3);
        // Hann at half overlap: Σ over the shared half of sin²·cos², over Σ sin⁴: (N/16)/(3N/8)
        // = 1/6, squared.
        assert!((spectra.neighbour_correlation - 1.0 / 36.0).abs() < 1e-9);
        // Bins one and two apart: (2/3)² and (1/6)².
        assert!(
            (spectra.bin_correlation_factor - (1.0 + 2.0 * (4.0 / 9.0 + 1.0 / 36.0))).abs() < 1e-9
        );
        let est = spectra.estimate(None);
        // Uniform on (−½, ½): variance 1/12, one-sided density 2·σ²/fs.
        let expected = 2.0 / 12.0 / rate;
        let l = 2;
        let bins = spectra.frequencies_hz.len();
        let mean: f64 = (0..bins).map(|k| est[k * l * l].re).sum::<f64>() / bins as f64;
        assert!((mean / expected - 1.0).abs() < 0.02, "{mean} vs {expected}");
        for k in (0..bins).step_by(50) {
            let w = 2.0 * std::f64::consts::PI * spectra.frequencies_hz[k] / rate;
            let d2 = (2.0 - 2.0 * w.cos()).powi(2);
            let ratio = est[(k * l + 1) * l + 1].re * d2 / est[k * l * l].re;
            assert!((ratio - 1.0).abs() < 0.05, "bin {k}: {ratio}");
        }
    }

    #[test]
    fn a_delayed_copy_reads_as_the_kernel_says_not_as_fully_coherent() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        // Channel 1 is channel 0 twenty samples later: coherence one at every frequency, the
        // cross-spectrum's phase turning by 2π·20/200 from one 200-sample bin to the next.
        let (rate, segment, delay) = (100.0, 200, 20);
        let mut acc = SpectralAccumulator::new(rate, segment, vec![0, 0], (1.0, 40.0), 1);
        let x: Vec<f64> = (0..80_000).map(|_| rng.random::<f64>() - 0.5).collect();
        for n in delay..x.len() {
            acc.push(&[x[n], x[n - delay]]);
        }
        let spectra = acc.finish();
        assert_eq!(spectra.kernel.len(), 3);
        assert!((spectra.kernel[0] - 1.0 / 6.0).abs() < 1e-12);
        assert!((spectra.kernel[1] - 2.0 / 3.0).abs() < 1e-12);
        let density = 2.0 / 12.0 / rate;
        let model: Vec<Complex<f64>> = spectra
            .model_frequencies_hz()
            .iter()
            .flat_map(|f| {
                let cross = Complex::from_polar(
                    density,
                    -2.0 * std::f64::consts::PI * f * delay as f64 / rate,
                );
                [
                    Complex::new(density, 0.0),
                    cross,
                    cross.conj(),
                    Complex::new(density, 0.0),
                ]
            })
            .collect();
        let coherence = |s: &[Complex<f64>], k: usize| {
            s[k * 4 + 1].norm_sqr() / (s[k * 4].re * s[k * 4 + 3].re)
        };
        let expected = spectra.expected(&model);
        let measured = spectra.estimate(None);
        let bins = spectra.frequencies_hz.len();
        let mean =
            |s: &[Complex<f64>]| (0..bins).map(|k| coherence(s, k)).sum::<f64>() / bins as f64;
        // (2/3 + 1/3·cos 0.2π)² = 0.877 for every bin.
        let exact = (2.0 / 3.0 + (0.2 * std::f64::consts::PI).cos() / 3.0).powi(2);
        assert!(
            (mean(&expected) - exact).abs() < 1e-9,
            "{}",
            mean(&expected)
        );
        assert!(
            (mean(&measured) - exact).abs() < 0.01,
            "{} vs {exact}",
            mean(&measured)
        );
        assert!(mean(&measured) < 0.9);
    }
}
