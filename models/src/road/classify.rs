//! A profile classified per ISO 8608: each track's displacement PSD (Welch: Hann windows, half
//! overlapping, each detrended), averaged into bins a sixth of an octave wide over the band the
//! record resolves, and fitted in log–log as Gd(n) = Gd(n0)·(n/n0)^−w — the level at
//! n0 = 0.1 cycles/m gives the class, the slope the waviness. Where one slope does not fit (an
//! F-test at 1 % on the bins' residuals), two slopes meeting at n0 are fitted as well.

use std::f64::consts::PI;

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use serde::Serialize;

use super::{BAND_CYCLES_PER_M, N0_CYCLES_PER_M, RoadClass};

/// Bins per octave of the averaged PSD.
const BINS_PER_OCTAVE: f64 = 6.0;
/// Longest Welch segment, samples (the band's lower edge needs about 91 m).
const MAX_SEGMENT: usize = 1 << 14;
/// Segments a record is cut into at least, so each bin averages several.
const MIN_SEGMENTS: usize = 4;
/// Bins a fit needs at least.
const MIN_BINS: usize = 6;

/// One bin of the averaged PSD.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PsdBin {
    /// Its centre (geometric), cycles/m.
    pub n_cycles_per_m: f64,
    /// The mean displacement PSD over it, m³.
    pub gd_m3: f64,
    /// Spectral lines averaged into it (its weight in the fit).
    pub lines: usize,
}

/// A fitted slope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Slopes {
    /// Gd(n0), m³.
    pub gd_n0_m3: f64,
    /// Waviness (above n0 when there are two).
    pub waviness: f64,
    /// Waviness below n0, with two slopes.
    pub waviness_low: Option<f64>,
    /// RMS of the log residuals (natural log).
    pub residual_rms: f64,
}

/// One track classified.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrackClass {
    /// The class of its Gd(n0).
    pub class: RoadClass,
    /// One slope over the band.
    pub fit: Slopes,
    /// Two slopes meeting at n0, where one does not fit.
    pub two_slopes: Option<Slopes>,
    /// The band fitted, cycles/m.
    pub band_cycles_per_m: [f64; 2],
    /// The averaged PSD.
    pub psd: Vec<PsdBin>,
}

impl TrackClass {
    /// The fit reported: two slopes where the data asked for them, else one.
    pub fn reported(&self) -> &Slopes {
        self.two_slopes.as_ref().unwrap_or(&self.fit)
    }
}

/// Why a profile could not be classified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClassifyError {
    /// Too short a record, or too coarse a spacing, for the ISO band.
    #[error("{0}")]
    TooLittle(String),
}

/// The class whose band (its Gd(n0) within a factor 2 of the class's) holds `gd_n0_m3`.
pub fn class_of(gd_n0_m3: f64) -> RoadClass {
    let k = ((gd_n0_m3 / 16e-6).ln() / 4f64.ln()).round();
    RoadClass::ALL[k.clamp(0.0, 7.0) as usize]
}

/// `heights` (m, every `step_m`) classified.
pub fn classify(heights: &[f64], step_m: f64) -> Result<TrackClass, ClassifyError> {
    let (segment, psd) = welch(heights, step_m)?;
    let resolved = 2.0 / (segment as f64 * step_m);
    let lo = BAND_CYCLES_PER_M.0.max(resolved);
    // The sampling's Nyquist frequency, a quarter below it kept clear of aliasing.
    let hi = BAND_CYCLES_PER_M.1.min(0.25 / step_m);
    let bins = average(&psd, lo, hi);
    if bins.len() < MIN_BINS {
        return Err(ClassifyError::TooLittle(format!(
            "{} bins of the PSD between {lo:.3} and {hi:.3} cycles/m: the record ({:.0} m at {} m) \
             resolves too little of ISO 8608's band",
            bins.len(),
            heights.len() as f64 * step_m,
            step_m
        )));
    }
    let fit = fit(&bins, false);
    let split = fit_two(&bins);
    Ok(TrackClass {
        class: class_of(split.as_ref().unwrap_or(&fit).gd_n0_m3),
        fit,
        two_slopes: split,
        band_cycles_per_m: [lo, hi],
        psd: bins,
    })
}

/// The one-sided displacement PSD by Welch's method: (segment length, [(n, G(n))]).
fn welch(h: &[f64], step_m: f64) -> Result<(usize, Vec<(f64, f64)>), ClassifyError> {
    let mut segment = MAX_SEGMENT;
    while segment > 64 && segment * (MIN_SEGMENTS + 1) / 2 > h.len() {
        segment /= 2;
    }
    if segment * (MIN_SEGMENTS + 1) / 2 > h.len() {
        return Err(ClassifyError::TooLittle(format!(
            "{} samples: a profile needs at least {} to classify",
            h.len(),
            segment * (MIN_SEGMENTS + 1) / 2
        )));
    }
    let window: Vec<f64> = (0..segment)
        .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / segment as f64).cos())
        .collect();
    let power = window.iter().map(|w| w * w).sum::<f64>() / segment as f64;
    let fft = FftPlanner::new().plan_fft_forward(segment);
    let mut sum = vec![0.0; segment / 2 + 1];
    let mut count = 0;
    let mut start = 0;
    while start + segment <= h.len() {
        let x = detrend(&h[start..start + segment]);
        let mut buf: Vec<Complex<f64>> = x
            .iter()
            .zip(&window)
            .map(|(v, w)| Complex::new(v * w, 0.0))
            .collect();
        fft.process(&mut buf);
        for (k, s) in sum.iter_mut().enumerate() {
            *s += buf[k].norm_sqr();
        }
        count += 1;
        start += segment / 2;
    }
    let scale = 2.0 * step_m / (segment as f64 * power * count as f64);
    let df = 1.0 / (segment as f64 * step_m);
    Ok((
        segment,
        sum.iter()
            .enumerate()
            .skip(1)
            .map(|(k, s)| (k as f64 * df, s * scale))
            .collect(),
    ))
}

/// `x` less its least-squares line.
fn detrend(x: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let mean_i = (n - 1.0) / 2.0;
    let mean_x = x.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let d = i as f64 - mean_i;
        sxy += d * (v - mean_x);
        sxx += d * d;
    }
    let slope = sxy / sxx;
    x.iter()
        .enumerate()
        .map(|(i, v)| v - mean_x - slope * (i as f64 - mean_i))
        .collect()
}

/// The PSD averaged in bins a sixth of an octave wide between `lo` and `hi`.
fn average(psd: &[(f64, f64)], lo: f64, hi: f64) -> Vec<PsdBin> {
    let edges = (hi / lo).log2() * BINS_PER_OCTAVE;
    (0..edges.floor() as usize)
        .filter_map(|b| {
            let (a, z) = (
                lo * 2f64.powf(b as f64 / BINS_PER_OCTAVE),
                lo * 2f64.powf((b + 1) as f64 / BINS_PER_OCTAVE),
            );
            let inside: Vec<f64> = psd
                .iter()
                .filter(|(n, _)| *n >= a && *n < z)
                .map(|(_, g)| *g)
                .collect();
            (!inside.is_empty()).then(|| PsdBin {
                n_cycles_per_m: (a * z).sqrt(),
                gd_m3: inside.iter().sum::<f64>() / inside.len() as f64,
                lines: inside.len(),
            })
        })
        .collect()
}

/// Least squares of ln G on ln(n/n0), each bin weighted by its lines (the variance of a bin's
/// log mean falls as the lines averaged grow): one slope, or (`two`) a slope each side of n0
/// through a common level there.
fn fit(bins: &[PsdBin], two: bool) -> Slopes {
    // Columns: 1, ln(n/n0) below n0, ln(n/n0) above (the same column with one slope).
    let rows: Vec<([f64; 3], f64, f64)> = bins
        .iter()
        .map(|b| {
            let u = (b.n_cycles_per_m / N0_CYCLES_PER_M).ln();
            let (below, above) = if two && u < 0.0 { (u, 0.0) } else { (0.0, u) };
            ([1.0, below, above], b.gd_m3.ln(), (b.lines as f64).sqrt())
        })
        .collect();
    let k = if two { 3 } else { 2 };
    let design = |r: &[f64; 3]| -> Vec<f64> {
        if two {
            r.to_vec()
        } else {
            vec![r[0], r[1] + r[2]]
        }
    };
    let mut a = nalgebra::DMatrix::<f64>::zeros(rows.len(), k);
    let mut y = nalgebra::DVector::<f64>::zeros(rows.len());
    for (i, (r, v, weight)) in rows.iter().enumerate() {
        for (j, x) in design(r).into_iter().enumerate() {
            a[(i, j)] = x * weight;
        }
        y[i] = v * weight;
    }
    let total: f64 = rows.iter().map(|r| r.2 * r.2).sum();
    let beta = a
        .clone()
        .svd(true, true)
        .solve(&y, 1e-12)
        .unwrap_or_else(|_| nalgebra::DVector::zeros(k));
    let residual = &y - &a * &beta;
    // The weighted mean square, per line.
    let rms = (residual.norm_squared() / total).sqrt();
    Slopes {
        gd_n0_m3: beta[0].exp(),
        waviness: -beta[k - 1],
        waviness_low: two.then(|| -beta[1]),
        residual_rms: rms,
    }
}

/// Two slopes, where the data ask for them: bins on both sides of n0, and the F-test of the
/// second slope at 1 %.
fn fit_two(bins: &[PsdBin]) -> Option<Slopes> {
    let below = bins
        .iter()
        .filter(|b| b.n_cycles_per_m < N0_CYCLES_PER_M)
        .count();
    if below < 3 || bins.len() - below < 3 {
        return None;
    }
    let (one, two) = (fit(bins, false), fit(bins, true));
    let m = bins.len() as f64;
    let (rss1, rss2) = (one.residual_rms.powi(2), two.residual_rms.powi(2));
    let f = (rss1 - rss2) / (rss2 / (m - 3.0)).max(1e-300);
    use statrs::distribution::{ContinuousCDF, FisherSnedecor};
    let critical = FisherSnedecor::new(1.0, m - 3.0).ok()?.inverse_cdf(0.99);
    (f > critical).then_some(two)
}

#[cfg(test)]
mod tests {
    use super::super::{RandomProfile, RoadSpectrum, Track};
    use super::*;

    fn track(p: &RandomProfile, t: Track) -> Vec<f64> {
        match t {
            Track::Left => p.left_m.clone(),
            Track::Right => p.right_m.clone(),
        }
    }

    #[test]
    fn generated_roads_come_out_of_their_class_and_waviness() {
        // (ISO's own waviness 2 is drawn by the AR(1) generator, whose corner at 0.011 cycles/m
        // flattens the lowest octaves: a second, flatter slope below n0 may be found there.)
        for (class, w, seed) in [
            (RoadClass::A, 2.0, 1),
            (RoadClass::B, 2.0, 2),
            (RoadClass::C, 2.0, 3),
            (RoadClass::B, 2.0, 12),
            (RoadClass::B, 2.5, 4),
            (RoadClass::C, 3.0, 5),
            (RoadClass::D, 1.5, 6),
        ] {
            let spectrum = RoadSpectrum {
                waviness: w,
                ..RoadSpectrum::default()
            };
            let p = RandomProfile::generate_shaped(class, spectrum, seed, 0.0, 2000.0, 0.05);
            for t in [Track::Left, Track::Right] {
                let c = classify(&track(&p, t), p.step_m).expect("classified");
                let fitted = c.reported();
                assert_eq!(c.class, class, "{class:?} w {w}: {fitted:?}");
                assert!(
                    (fitted.waviness - w).abs() <= 0.1,
                    "{class:?} w {w}: fitted {fitted:?}"
                );
                if w != 2.0 {
                    assert!(
                        c.two_slopes.is_none(),
                        "{class:?} w {w}: {:?}",
                        c.two_slopes
                    );
                }
            }
        }
    }

    #[test]
    fn a_road_of_two_slopes_is_fitted_with_both() {
        let spectrum = RoadSpectrum {
            waviness: 1.5,
            waviness_low: Some(3.0),
            ..RoadSpectrum::default()
        };
        let p = RandomProfile::generate_shaped(RoadClass::B, spectrum, 7, 0.0, 3000.0, 0.05);
        let c = classify(&p.left_m, p.step_m).expect("classified");
        let two = c.two_slopes.expect("two slopes asked for");
        assert_eq!(c.class, RoadClass::B, "{two:?}");
        assert!((two.waviness - 1.5).abs() <= 0.15, "{two:?}");
        assert!((two.waviness_low.unwrap() - 3.0).abs() <= 0.3, "{two:?}");
    }

    #[test]
    fn too_short_a_record_is_refused_saying_why() {
        let e = classify(&[0.0; 100], 0.05).expect_err("5 m");
        assert!(e.to_string().contains("100 samples"), "{e}");
    }

    #[test]
    fn class_bounds_sit_halfway_between_the_classes_in_log() {
        assert_eq!(class_of(16e-6), RoadClass::A);
        assert_eq!(class_of(31e-6), RoadClass::A);
        assert_eq!(class_of(33e-6), RoadClass::B);
        assert_eq!(class_of(1e-9), RoadClass::A);
        assert_eq!(class_of(1.0), RoadClass::H);
    }
}
