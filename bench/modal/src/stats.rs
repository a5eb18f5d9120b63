//! The statistics the bench reports with: mean, standard deviations, median, and the quantiles
//! its intervals are built from.

use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// The two interval levels the identification reports: 95 % (what it prints) and 99.9 % (what
/// "no seed outside its own interval" is checked against).
pub const LEVELS: [f64; 2] = [0.95, 0.999];

/// Two-sided `level` quantile of Student's t for a jackknife over `replicates` (replicates − 1
/// degrees of freedom); NaN below two replicates. Few replicates have heavy tails: with four,
/// 3.18 at 95 % but 12.9 at 99.9 % (the normal's 1.96 and 3.29).
pub fn student_t(replicates: usize, level: f64) -> f64 {
    if replicates < 2 {
        return f64::NAN;
    }
    StudentsT::new(0.0, 1.0, (replicates - 1) as f64)
        .map_or(f64::NAN, |t| t.inverse_cdf(0.5 + level / 2.0))
}

/// Two-sided `level` quantile of the normal distribution (1.96 at 95 %).
pub fn normal_quantile(level: f64) -> f64 {
    Normal::standard().inverse_cdf(0.5 + level / 2.0)
}

/// [`student_t`] at 95 %.
pub fn t95(replicates: usize) -> f64 {
    student_t(replicates, LEVELS[0])
}

/// The mean of `values`; 0 for none.
///
/// ```
/// assert_eq!(bumpstop_modal::stats::mean(&[1.0, 2.0, 6.0]), 3.0);
/// ```
pub fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// The mean and the population variance (divided by n) of `values`; zeros for none.
pub fn mean_and_variance(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let values: Vec<f64> = values.into_iter().collect();
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, variance)
}

/// The mean and the population standard deviation (divided by n) of `values`; zeros for none.
pub fn mean_and_sd(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (mean, variance) = mean_and_variance(values);
    (mean, variance.sqrt())
}

/// The sample standard deviation (divided by n − 1) of `values`; for one value, its distance
/// from itself (0).
pub fn sample_sd(values: &[f64]) -> f64 {
    let m = values.iter().sum::<f64>() / values.len() as f64;
    (values.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (values.len().max(2) - 1) as f64).sqrt()
}

/// The median of `values` (the mean of the middle two for an even count); NaN for none.
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The quantiles the intervals are built with: Student's t's tail grows with the level far
    /// faster than the normal's for a jackknife of few replicates, so a 99.9 % interval is not
    /// the 95 % one × 3.29/1.96 (published t tables: 3.182 and 12.924 for 3 degrees of freedom,
    /// 2.201 and 4.437 for 11).
    #[test]
    fn intervals_take_each_level_from_its_own_quantile() {
        assert!((student_t(4, 0.95) - 3.182).abs() < 1e-3);
        assert!((student_t(4, 0.999) - 12.924).abs() < 1e-3);
        assert!((student_t(12, 0.95) - 2.201).abs() < 1e-3);
        assert!((student_t(12, 0.999) - 4.437).abs() < 1e-3);
        assert!((normal_quantile(0.95) - 1.960).abs() < 1e-3);
        assert!((normal_quantile(0.999) - 3.291).abs() < 1e-3);
        assert!(student_t(1, 0.95).is_nan());
    }

    #[test]
    fn moments_and_median_of_a_known_set() {
        let v = [2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        assert_eq!(mean_and_sd(v), (5.0, 2.0));
        assert!((sample_sd(&v) - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(median(v.to_vec()), 4.5);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert!(median(Vec::new()).is_nan());
        assert_eq!(mean_and_sd(Vec::new()), (0.0, 0.0));
    }
}
