//! The fit's uncertainty: interval half-widths of the corner log-ratios (the jackknife's and the
//! information's), their covariance, the mass response, the residual dispersion and the modes'
//! spread.

use super::*;
use crate::stats::mean_and_variance;

/// Per corner parameter (springs, dampers, tires, FL … RR) the half-width of its log-ratio's
/// interval at `level`: the larger of the jackknife's over `replicates` (Student's t; their
/// variance scaled by `variance_factor`) and the information's (the normal quantile × √ of
/// `covariance`'s diagonal); infinite for those the fit `held`.
pub(super) fn log_ratio_half_widths(
    held: &[bool; 12],
    nominal: &FullCar,
    p: &[f64],
    replicates: &[FullCar],
    variance_factor: f64,
    covariance: Option<&DMatrix<f64>>,
    level: f64,
) -> [f64; 12] {
    let log_ratios = |car: &FullCar| -> [f64; 12] {
        std::array::from_fn(|i| {
            let (c, n) = (&car.corners[i % 4], &nominal.corners[i % 4]);
            match i / 4 {
                0 => (c.spring_n_per_m / n.spring_n_per_m).ln(),
                1 => (c.damper_n_s_per_m / n.damper_n_s_per_m).ln(),
                _ => (c.tire_n_per_m / n.tire_n_per_m).ln(),
            }
        })
    };
    let reps: Vec<[f64; 12]> = replicates.iter().map(log_ratios).collect();
    let g = reps.len() as f64;
    std::array::from_fn(|i| {
        if held[i] {
            return f64::INFINITY;
        }
        let jackknife = if reps.len() < 3 {
            0.0
        } else {
            let mean = reps.iter().map(|r| r[i]).sum::<f64>() / g;
            let d = reps.iter().map(|r| (r[i] - mean).powi(2)).sum::<f64>();
            student_t(reps.len(), level) * ((g - 1.0) / g * d * variance_factor).sqrt()
        };
        let information =
            covariance.map_or(0.0, |c| normal_quantile(level) * c[(i, i)].max(0.0).sqrt());
        // Where the information is missing and the jackknife too, nothing is known.
        let w = jackknife.max(information);
        if w > 0.0 || p[i].is_nan() {
            w
        } else {
            f64::INFINITY
        }
    })
}

/// [`CornerRatios::log_covariance`] from the 95 % half-widths and the information's covariance
/// (whose correlations it keeps).
pub(super) fn log_ratio_covariance(
    half: &[f64; 12],
    information: Option<&DMatrix<f64>>,
) -> [[f64; 12]; 12] {
    let sd: [f64; 12] = std::array::from_fn(|i| half[i] / 1.96);
    let correlation = |i: usize, j: usize| {
        if i == j {
            return 1.0;
        }
        information.map_or(0.0, |c| {
            let scale = (c[(i, i)] * c[(j, j)]).sqrt();
            if scale > 0.0 && scale.is_finite() {
                (c[(i, j)] / scale).clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
    };
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let r = correlation(i, j);
            if r == 0.0 { 0.0 } else { r * sd[i] * sd[j] }
        })
    })
}

/// The parameters' covariance from the unit Fisher information `fisher` on `spectra`: the
/// pseudo-inverse of the information the Welch estimate holds.
pub(super) fn covariance_of(fisher: DMatrix<f64>, spectra: &Spectra) -> Option<DMatrix<f64>> {
    let fisher = fisher * spectra.information_per_bin();
    let scale = fisher.diagonal().amax().max(1e-300);
    fisher.pseudo_inverse(1e-12 * scale).ok()
}

/// [`CornerRatios::mass_response`] at the fitted `p` (model `current`), with the parameters'
/// `covariance` (the inverse of the information, `information_per_bin` times the unit one).
pub(super) fn mass_response(
    problem: &Problem,
    p: &[f64],
    current: &Evaluation,
    covariance: &DMatrix<f64>,
    information_per_bin: f64,
) -> [[f64; 6]; 12] {
    let (l, n) = (problem.channels(), problem.parameters());
    let parameters = parameter_derivatives(problem, p, current);
    let body = problem.nominal.mass_matrix();
    let entries: Vec<Vec<C>> = MASS_ENTRIES
        .iter()
        .map(|&(a, b)| {
            // A step of a millionth of the entry's scale.
            let step = 1e-6 * (body[(a, a)] * body[(b, b)]).sqrt();
            let mut extra = SMatrix::<f64, 3, 3>::zeros();
            extra[(a, b)] = step;
            extra[(b, a)] = step;
            let changed = problem.estimate.expected(&problem.density_with(p, &extra));
            relative_change(&changed, current, l, step)
        })
        .collect();
    // I₍p,m₎ = Σ_bins tr(S⁻¹∂_pS·S⁻¹∂_mS), scaled as the covariance is.
    let cross = DMatrix::from_fn(n, MASS_ENTRIES.len(), |i, e| {
        information_per_bin
            * parameters[i]
                .chunks(l * l)
                .zip(entries[e].chunks(l * l))
                .map(|(a, b)| trace_of_product(a, b, l))
                .sum::<f64>()
    });
    let shift = covariance * cross;
    std::array::from_fn(|i| std::array::from_fn(|e| shift[(i, e)]))
}

/// [`RoadModelFit::residual_dispersion`] of the model evaluated in `e`.
pub(super) fn dispersion(e: &Evaluation, l: usize, spectra: &Spectra) -> f64 {
    let (_, variance) = mean_and_variance(e.traces.iter().map(|t| t / l as f64));
    let windows = spectra.windows as f64 / spectra.jackknife_variance_factor();
    variance * l as f64 * windows
}

/// Standard errors of the fitted car's modal frequencies and damping ratios from the
/// parameters' covariance I⁺ (the pseudo-inverse of their information): gᵀ·I⁺·g with g the
/// modes' derivatives in the corner parameters. The pseudo-inverse gives directions the spectra do not see (a low-pass corner far above the
/// band, a noise level far below the signal) no variance; they do not move the modes either.
pub(super) fn model_spread(
    problem: &Problem,
    p: &[f64],
    base: &[Mode],
    covariance: &DMatrix<f64>,
) -> Vec<(ModeLabel, f64, f64)> {
    let h = 1e-5;
    let shifted: Vec<Option<Vec<Mode>>> = (0..12)
        .map(|i| {
            let mut q = p.to_vec();
            q[i] += h;
            problem.car(&q).try_modes()
        })
        .collect();
    base.iter()
        .filter_map(|m| {
            let mut gf = nalgebra::DVector::zeros(12);
            let mut gz = nalgebra::DVector::zeros(12);
            for (i, modes) in shifted.iter().enumerate() {
                let r = modes.as_ref()?.iter().find(|r| r.label == m.label)?;
                gf[i] = (r.frequency_hz - m.frequency_hz) / h;
                gz[i] = (r.damping_ratio - m.damping_ratio) / h;
            }
            let c = covariance.view((0, 0), (12, 12));
            let var = |g: &nalgebra::DVector<f64>| (g.transpose() * c * g)[(0, 0)].max(0.0);
            Some((m.label, var(&gf).sqrt(), var(&gz).sqrt()))
        })
        .collect()
}

/// A fitted mode with its spread ([`modes_with_spread`]).
#[derive(Debug, Clone)]
pub struct ModeSpread {
    /// The fitted car's mode.
    pub mode: Mode,
    /// Standard error of its frequency, Hz: the larger of the jackknife's and the information's.
    pub frequency_std_hz: f64,
    /// Standard error of its damping ratio, the same way.
    pub damping_std: f64,
    /// Jackknife replicates that have the mode.
    pub replicates: usize,
    /// Half-widths of the frequency's intervals at [`LEVELS`] (95 %, 99.9 %).
    pub frequency_half_widths_hz: [f64; 2],
}

/// The fitted car's modes with standard errors of frequency and damping, the number of
/// jackknife replicates and the half-widths of the frequency's intervals (matched by label).
/// Each error is the larger of the jackknife's (NaN where fewer than three replicates have the
/// mode; its intervals use Student's t) and the information's ([`RoadModelFit::model_spread`],
/// the normal's quantiles): the jackknife over a few windows scatters
/// (docs/results/2026-12-22-constants.md#the-modes-spread), and no estimate from these spectra
/// can do better than their information allows.
pub fn modes_with_spread(fit: &RoadModelFit) -> Vec<ModeSpread> {
    // Replicates that wandered to an over-damped car hold no mode.
    let replicate_modes: Vec<Vec<Mode>> = fit
        .replicates
        .iter()
        .map(|c| c.try_modes().unwrap_or_default())
        .collect();
    fit.car
        .modes()
        .into_iter()
        .map(|m| {
            let reps: Vec<(f64, f64)> = replicate_modes
                .iter()
                .filter_map(|ms| ms.iter().find(|r| r.label == m.label))
                .map(|r| (r.frequency_hz, r.damping_ratio))
                .collect();
            let g = reps.len() as f64;
            let (jf, jz) = if reps.len() < 3 {
                (f64::NAN, f64::NAN)
            } else {
                let mean_f = reps.iter().map(|r| r.0).sum::<f64>() / g;
                let mean_z = reps.iter().map(|r| r.1).sum::<f64>() / g;
                let spread = |d: f64| ((g - 1.0) / g * d * fit.variance_factor).sqrt();
                (
                    spread(reps.iter().map(|r| (r.0 - mean_f).powi(2)).sum::<f64>()),
                    spread(reps.iter().map(|r| (r.1 - mean_z).powi(2)).sum::<f64>()),
                )
            };
            let (mf, mz) = fit
                .model_spread
                .iter()
                .find(|s| s.0 == m.label)
                .map_or((f64::NAN, f64::NAN), |s| (s.1, s.2));
            let frequency_half_widths_hz = LEVELS
                .map(|level| (student_t(reps.len(), level) * jf).max(normal_quantile(level) * mf));
            ModeSpread {
                mode: m,
                frequency_std_hz: jf.max(mf),
                damping_std: jz.max(mz),
                replicates: reps.len(),
                frequency_half_widths_hz,
            }
        })
        .collect()
}
